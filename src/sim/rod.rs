//! Fake hardware for the planar continuum backbone: the large-deflection rod of [`crate::model::rod`]
//! driven at its tip by the cable/motor boundary (paper 003, Eq 4-11), integrated by the implicit midpoint
//! rule.
//!
//! # Integrator and why
//! The spring-steel strip is extremely stiff axially and in shear compared with bending:
//! `EA = 2.1e6 N` gives a lumped-mass step limit `h/c ≈ 2.5 µs` at N = 50, and the tiny rotary inertia
//! `ρj = 4.5e-9 kg·m` against `GA ≈ 8e5 N` puts the section-rotation frequency near 10⁷ rad/s (an explicit
//! step below 0.2 µs). An explicit symplectic scheme would need ~10⁶–10⁷ steps per simulated second, far
//! from real time. We therefore use the **implicit midpoint rule**, `q⁺ = q + Δt v̄`, `M (v⁺ − v)/Δt =
//! −∇PE(q̄) + f_ext − C v̄` with `q̄ = (q + q⁺)/2`, `v̄ = (v + v⁺)/2`: symplectic and A-stable, so it runs at
//! any step with a bounded energy error (no drift), conserving quadratic invariants exactly. All buffers are
//! allocated once in [`RodSim::new`]; a step does not allocate, the sub-stepping retry of [`RodSim::step`]
//! included (`tests/no_alloc.rs`).
//!
//! **Energy-exact elastic force (discrete gradient).** The plain midpoint gradient `∇U(q̄)` conserves only
//! quadratic energies; with the rod's nonlinear strains and its ~10⁵–10⁷ rad/s stiff modes (hΔt ≫ 1 for
//! them, where backward error analysis gives no bound) the free rod's energy crept: max |ΔE|/E 7.2e-4 after
//! 1 s, 3.0e-3 after 2 s, 5.1e-3 after 4 s at 100 µs, identical with Newton tolerance 1e-11 and 1e-14 — the
//! scheme, not the solver. The elastic force is therefore Gonzalez's discrete gradient per element,
//! `∇̄U = ∇U(q̄) + [(U(q⁺) − U(q) − ∇U(q̄)·Δq)/|Δq|²] Δq`, with the energy difference taken from strain
//! differences (no cancellation; one fused kernel, [`element_discrete_gradient`], tested against
//! `element_energy` and `element_energy_difference`). Then `∇̄U·Δq = U(q⁺) − U(q)` exactly and each step obeys
//! the discrete power balance `ΔE = −Δt v̄ᵀC v̄ + f·Δq` to the Newton tolerance (measured below).
//!
//! **Newton.** The step equations are solved for `Δq = q⁺ − q` by a modified Newton iteration on the matrix
//! `2M/Δt² + C/Δt + ½K(q̄)` (exact element Hessians; the discrete gradient correction's derivative is left out,
//! so even full Newton converges linearly, at ≈ 0.05 per iteration at 1 ms and ≈ 1e-3 at 0.25 ms):
//! - the predictor extrapolates the mean velocity `v̄ = Δq/Δt` of the last two steps linearly to the new
//!   step's midpoint (first corrections ≈ 3e-5 in the closed loop at 0.25 ms, 1e-3 m or rad with `Δt·v`);
//! - the matrix is factored once per step, at the predictor, and kept for that step's iterations unless a
//!   correction shrinks by less than [`RodSimConfig::refactor_ratio`] (0 = full Newton). A factor carried over
//!   from the previous step contracted at only ≈ 0.05 (the stiff axial and shear strains in ½K(q̄) change from
//!   step to step), so it is not reused across steps;
//! - a step is accepted when the correction's ∞-norm is ≤ `newton_tol`, or when the contraction estimate
//!   `ρ/(1 − ρ)·|δ|` (ρ the ratio of the last two corrections, < 0.1) puts the new iterate within `tol/100`,
//!   or (fresh factor only) when the iteration stalls within 10× the tolerance: the discrete gradient's quotient
//!   leaves a rounding floor of a few 1e-12. The correction norm is NaN-aware: a diverged iterate is an error,
//!   never a converged step;
//! - the matrix is block tridiagonal in 3×3 node blocks (half-bandwidth 5 with the node-wise DOF order
//!   `x_i, y_i, θ_i`); its LDLᵀ runs node by node with the solve's coupling blocks precomputed (`BlockLdl`).
//!
//! In the sampled closed loop at N = 50 this takes ≈ 3.0 iterations and 1 factorisation per 0.25 ms step
//! (previously ≈ 3 full Newton iterations per 0.1 ms step in this loop, 5.8 in the free-rod run, each with a
//! factorisation); the element loop
//! runs as structure of arrays with a polynomial `sin_cos` of the half angle increment so that it vectorises.
//! `cargo bench --bench rod_rtf`, same run on a loaded 2-core machine, N = 50: previous code 0.99–1.18× real
//! time; previous configuration (0.1 ms, full Newton) on this code 4.7×; default 13.1× (76 µs of CPU per
//! simulated ms there). On the idle machine the previous code ran 2.25–2.33× real time.
//!
//! **The step, measured.** The step is accuracy-limited, not stability-limited, but the accuracy that matters
//! is that of the sampled closed loop, not only of the first bending mode (ω1 ≈ 10.7 rad/s): implicit midpoint
//! damps a mode of frequency ω by a factor that tends to 1 for ωΔt ≫ 1, so the bending modes above ≈ 2/Δt lose
//! the damping the motor friction gives them at a fine step; after a transient they ring, show in the load-cell
//! tension the damper feeds back (kc) and make Newton fail under saturation. Eq 26 oracle (N = 30, α = 5, 1 kHz
//! sampling, θd = 90°, 6 s), relative error of the final tip angle, peak-to-peak tension over the last second,
//! steps that needed sub-stepping:
//!
//! | Δt | kp 0.15, kc = kd = 0 | kp 1, kd 0.002, kc·r/b = 3, unfiltered |
//! |---|---|---|
//! | 0.1 ms | 2.0e-7, 1.9e-4 N, 0 | 1.4e-7, 2.2e-3 N, 0 |
//! | 0.25 ms (default) | 2.0e-7, 5.8e-4 N, 0 | 7.2e-7, 3.8e-3 N, 0 |
//! | 1/3 ms | 2.0e-7, 1.0e-3 N, 0 | 6.9e-7, 8.4e-3 N, 0 |
//! | 0.5 ms | 2.0e-7, 1.9e-3 N, 0 | 9.6e-4, 2.3 N, 2326 |
//! | 1 ms | 6.3e-4, 1.9 N, 295 | 2.2e-3, 5.2 N, 4316 |
//!
//! (and the free rod released from 90°: 14 iterations per step and most steps retried at 1 ms). So the default
//! is 0.25 ms, 4 steps per 1 kHz period and 2 per 0.5 ms: the coarsest tried that keeps every oracle's figure;
//! the kHz axial modes are carried with phase error but no growth (their oracle runs at 2 µs). Measured at the
//! default (`tests/rod_physics.rs`): max |ΔE|/E of the free rod over 8 s 4.5e-11 (8.8e-12 over 4 s at 0.1 ms
//! with full Newton; 5.1e-3 before the discrete gradient), the Eq 17 balance per step 2e-12·V0 and over 2 s
//! 6e-12·V0, first bending frequency −0.011 % (decoupled) and −0.013 % (with the motor), arc and Eq 26 as
//! before.
//!
//! # Boundary at the tip
//! - [`TipDrive::Motor`] (default): the motor of Eq 9-11 rigidly coupled through the cable, commanded by
//!   [`RodSim::set_motor_torque`] (held constant over a step): tip inertia `ρj h/2 + J g²`, damping `B g²`,
//!   moment `g τm`; the load cell reads `F = (r/b)(τm − g (J θ̈ + B θ̇))` averaged over the step (over its
//!   sub-steps when it was retried).
//! - [`TipDrive::IdealDamper`]: the continuous-time closed loop of Eq 13-15 (the controller with no
//!   sampling delay): tip inertia `Jeff`, damper `Kd`, spring `Kp` about θd, `aF = −Jeff θ̈ − Kd θ̇ − Kp θ̃`.
//!   Used by the Lyapunov oracle (Eq 16-17), which only holds in continuous time.
//!
//! Optional structural damping: mass-proportional, `C = α M` on the rod's own masses
//! ([`RodSimConfig::structural_damping`], 1/s, default 0 = conservative). It damps the low bending modes
//! most (modal ratio ζ = α/(2ω)), as cable-guide friction does on the real testbed; it does not damp the
//! kHz axial modes appreciably.

use crate::control::damper::{
    DamperConfig, DamperController, DamperGains, DamperInput, DamperOutput, EffectiveGains,
};
use crate::model::rod::{
    element_discrete_gradient, element_discrete_gradient_sc, element_energy,
    element_midpoint_hessian, sin_cos_poly, sin_cos_small, DriveParams, ElementStart, RodError,
    RodParams,
};
use crate::model::shoulder::check_range;

/// Half-bandwidth of the iteration matrix (two nodes × 3 DOFs − 1).
const BAND: usize = 5;
/// Entries per row of the lower band (`A[i][i − k]`, k = 0..=BAND).
const W: usize = BAND + 1;

/// What acts on the tip angle θ(L).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum TipDrive {
    /// The motor of Eq 9-11, torque commanded by [`RodSim::set_motor_torque`].
    Motor,
    /// The continuous closed loop of Eq 15 with these boundary gains and setpoint.
    IdealDamper {
        /// Effective gains Kp, Kd, Jeff (Eq 14) and the controller gains they came from.
        gains: EffectiveGains,
        /// Setpoint θd [rad].
        theta_d: f64,
    },
}

/// Simulator configuration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RodSimConfig {
    /// Rod material and geometry.
    pub rod: RodParams,
    /// Cable drive.
    pub drive: DriveParams,
    /// Number of elements N (≥ 2).
    pub elements: usize,
    /// Integration step Δt [s].
    pub step: f64,
    /// Mass-proportional structural damping α [1/s] (0 = none).
    pub structural_damping: f64,
    /// Newton tolerance on the ∞-norm of the correction [m, rad].
    pub newton_tol: f64,
    /// Newton iteration limit.
    pub newton_max_iter: u32,
    /// Modified Newton: the factor of the iteration matrix is kept across iterations and steps and refreshed at
    /// the current iterate when a correction shrinks by less than this factor (`|δ_k| > ratio·|δ_{k−1}|`), or
    /// when Δt or the tip boundary changed. 0 = refactor every iteration (full Newton).
    #[serde(default = "default_refactor_ratio")]
    pub refactor_ratio: f64,
}

fn default_refactor_ratio() -> f64 {
    RodSimConfig::default().refactor_ratio
}

impl Default for RodSimConfig {
    /// Paper testbed, default drive, N = 50, Δt = 0.25 ms (4 steps per 1 kHz control period), no structural
    /// damping, tol 1e-11, 30 iterations, refactor ratio 0.1.
    fn default() -> Self {
        Self {
            rod: RodParams::default(),
            drive: DriveParams::default(),
            elements: 50,
            step: 2.5e-4,
            structural_damping: 0.0,
            newton_tol: 1e-11,
            newton_max_iter: 30,
            refactor_ratio: 0.1,
        }
    }
}

impl RodSimConfig {
    /// Validate every field (names the field, value and range on error).
    pub fn validate(&self) -> Result<(), RodError> {
        self.rod.validate()?;
        self.drive.validate()?;
        check_range("elements", self.elements as f64, 2.0, 2000.0)?;
        check_range("step", self.step, 1e-9, 1e-2)?;
        check_range("structural_damping", self.structural_damping, 0.0, 1e4)?;
        check_range("newton_tol", self.newton_tol, 1e-16, 1e-3)?;
        check_range("newton_max_iter", self.newton_max_iter as f64, 1.0, 1000.0)?;
        check_range("refactor_ratio", self.refactor_ratio, 0.0, 1.0)?;
        Ok(())
    }
}

/// The rod simulator: state, workspace and the last step's boundary readings.
#[derive(Debug, Clone)]
pub struct RodSim {
    cfg: RodSimConfig,
    n_dof: usize,
    h: f64,
    stiff: (f64, f64, f64),
    drive: TipDrive,
    motor_torque: f64,
    /// Nodal positions/angles of nodes 1..N, `[x1, y1, θ1, x2, ...]`.
    q: Vec<f64>,
    v: Vec<f64>,
    /// Rod lumped mass per DOF (without the tip drive inertia).
    mass: Vec<f64>,
    /// Newton unknown Δq = q⁺ − q.
    dq: Vec<f64>,
    /// Residual, then the Newton correction.
    res: Vec<f64>,
    /// Lower band of the iteration matrix (`band[i][k] = A[i][i − k]`).
    band: Vec<[f64; W]>,
    /// Its LDLᵀ factor.
    factor: BlockLdl,
    /// Element workspace (start strains, per-node Δq, element forces).
    elements: Elements,
    /// Mean velocities of the last accepted steps (the Newton predictor).
    history: History,
    /// State saved by the sub-stepping retry of [`RodSim::step`] (allocated once).
    saved: Saved,
    time: f64,
    readout: Readout,
    newton_iters: u32,
    retries: u64,
    stats: NewtonStats,
}

/// The boundary readings of the last accepted step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Readout {
    tip_accel: f64,
    tip_rate_mid: f64,
    tension: f64,
    applied_torque: f64,
    dissipation: f64,
}

/// What the sub-stepping retry restores when it fails.
#[derive(Debug, Clone, Default)]
struct Saved {
    q: Vec<f64>,
    v: Vec<f64>,
    history: History,
    time: f64,
    readout: Readout,
}

/// The element loop's workspace, as structure of arrays so that the loop over elements vectorises.
#[derive(Debug, Clone)]
struct Elements {
    /// Start strains per element, the fields of [`ElementStart`]: d, (cos φ, sin φ), γ, κ.
    d: [Vec<f64>; 2],
    cs: [Vec<f64>; 2],
    gamma: [Vec<f64>; 2],
    kappa: Vec<f64>,
    /// Δq per node, the clamped node 0 first (always 0): x, y, θ; N + 1 entries.
    node_dq: [Vec<f64>; 3],
    /// Discrete-gradient force of each element on its first (a) and second (b) node: x, y, θ (`fa` has one
    /// more entry, always 0: node N is no element's first node).
    fa: [Vec<f64>; 3],
    fb: [Vec<f64>; 3],
}

impl Elements {
    fn new(n: usize) -> Self {
        let v = || vec![0.0; n];
        Self {
            d: [v(), v()],
            cs: [v(), v()],
            gamma: [v(), v()],
            kappa: v(),
            node_dq: [vec![0.0; n + 1], vec![0.0; n + 1], vec![0.0; n + 1]],
            fa: [vec![0.0; n + 1], vec![0.0; n + 1], vec![0.0; n + 1]],
            fb: [v(), v(), v()],
        }
    }

    /// Start strains at the nodal vector `q`.
    fn set_start(&mut self, q: &[f64], h: f64) {
        for el in 0..self.kappa.len() {
            let st = ElementStart::new(&element_dofs(q, el), h);
            self.d[0][el] = st.d[0];
            self.d[1][el] = st.d[1];
            self.cs[0][el] = st.cs[0];
            self.cs[1][el] = st.cs[1];
            self.gamma[0][el] = st.gamma[0];
            self.gamma[1][el] = st.gamma[1];
            self.kappa[el] = st.kappa;
        }
    }

    #[inline(always)]
    fn start(&self, el: usize) -> ElementStart {
        ElementStart {
            d: [self.d[0][el], self.d[1][el]],
            cs: [self.cs[0][el], self.cs[1][el]],
            gamma: [self.gamma[0][el], self.gamma[1][el]],
            kappa: self.kappa[el],
        }
    }

    /// Element DOF increments of element `el` from `node_dq`.
    #[inline(always)]
    fn dq(&self, el: usize) -> [f64; 6] {
        let [x, y, t] = &self.node_dq;
        [x[el], y[el], t[el], x[el + 1], y[el + 1], t[el + 1]]
    }

    /// Add ½ of every element's midpoint Hessian ([`element_midpoint_hessian`]) at the increment last given to
    /// [`Elements::gradients`] to the lower band (`band[i][k] = A[i][i − k]`, node 0 clamped).
    fn add_half_hessians(&self, band: &mut [[f64; W]], h: f64, stiff: (f64, f64, f64)) {
        let n = self.kappa.len();
        let mut hm = [[0.0; 6]; 6];
        // node 0 is clamped: element 0's local DOFs 3..6 are global 0..3
        {
            let dqe = self.dq(0);
            let sc = sin_cos_small(0.25 * (dqe[2] + dqe[5]));
            element_midpoint_hessian(&self.start(0), &dqe, sc, h, stiff, &mut hm);
            let rows: &mut [[f64; W]; 3] = (&mut band[0..3]).try_into().expect("3 rows");
            for a in 0..3 {
                for b in 0..=a {
                    rows[a][a - b] += 0.5 * hm[3 + a][3 + b];
                }
            }
        }
        // element e = i + 1 ≥ 1: local DOF a is global 3i + a (slices cut to n − 1: no bounds checks below)
        let m = n - 1;
        let (d0, d1) = (&self.d[0][1..n], &self.d[1][1..n]);
        let (c, sn) = (&self.cs[0][1..n], &self.cs[1][1..n]);
        let (g1, g2) = (&self.gamma[0][1..n], &self.gamma[1][1..n]);
        let kap = &self.kappa[1..n];
        let [x, y, t] = &self.node_dq;
        let (xa, ya, ta) = (&x[1..n], &y[1..n], &t[1..n]);
        let (xb, yb, tb) = (&x[2..n + 1], &y[2..n + 1], &t[2..n + 1]);
        let band = &mut band[..3 * m + 3];
        for i in 0..m {
            let st = ElementStart {
                d: [d0[i], d1[i]],
                cs: [c[i], sn[i]],
                gamma: [g1[i], g2[i]],
                kappa: kap[i],
            };
            let dqe = [xa[i], ya[i], ta[i], xb[i], yb[i], tb[i]];
            let sc = sin_cos_small(0.25 * (dqe[2] + dqe[5]));
            element_midpoint_hessian(&st, &dqe, sc, h, stiff, &mut hm);
            let rows: &mut [[f64; W]; 6] =
                (&mut band[3 * i..3 * i + 6]).try_into().expect("6 rows");
            for a in 0..6 {
                for b in 0..=a {
                    rows[a][a - b] += 0.5 * hm[a][b];
                }
            }
        }
    }

    /// The discrete gradient of every element at the increment `dq` (nodal layout) into `fa`, `fb`: one
    /// vectorisable pass with the polynomial `sin_cos` of Δφ/2, then the rare element with |Δφ/2| > 1/8 again
    /// with `f64::sin_cos` ([`element_discrete_gradient`], bit-identical otherwise).
    fn gradients(&mut self, dq: &[f64], h: f64, stiff: (f64, f64, f64)) {
        let n = self.kappa.len();
        for (k, nd) in self.node_dq.iter_mut().enumerate() {
            nd[0] = 0.0;
            for (x, d) in nd[1..].iter_mut().zip(dq.iter().skip(k).step_by(3)) {
                *x = *d;
            }
        }
        {
            // every slice cut to n, so that the indexing below needs no bounds checks and the loop vectorises
            let (d0, d1) = (&self.d[0][..n], &self.d[1][..n]);
            let (c, sn) = (&self.cs[0][..n], &self.cs[1][..n]);
            let (g1, g2) = (&self.gamma[0][..n], &self.gamma[1][..n]);
            let kap = &self.kappa[..n];
            let [x, y, t] = &self.node_dq;
            let (xa, ya, ta) = (&x[..n], &y[..n], &t[..n]);
            let (xb, yb, tb) = (&x[1..n + 1], &y[1..n + 1], &t[1..n + 1]);
            let [fa0, fa1, fa2] = &mut self.fa;
            let (fa0, fa1, fa2) = (&mut fa0[..n], &mut fa1[..n], &mut fa2[..n]);
            let [fb0, fb1, fb2] = &mut self.fb;
            let (fb0, fb1, fb2) = (&mut fb0[..n], &mut fb1[..n], &mut fb2[..n]);
            for el in 0..n {
                let st = ElementStart {
                    d: [d0[el], d1[el]],
                    cs: [c[el], sn[el]],
                    gamma: [g1[el], g2[el]],
                    kappa: kap[el],
                };
                let dqe = [xa[el], ya[el], ta[el], xb[el], yb[el], tb[el]];
                let mut g = [0.0; 6];
                let sc = sin_cos_poly(0.25 * (dqe[2] + dqe[5]));
                element_discrete_gradient_sc(&st, &dqe, sc, h, stiff, &mut g, None);
                (fa0[el], fa1[el], fa2[el]) = (g[0], g[1], g[2]);
                (fb0[el], fb1[el], fb2[el]) = (g[3], g[4], g[5]);
            }
        }
        for el in 0..n {
            let dqe = self.dq(el);
            if (0.25 * (dqe[2] + dqe[5])).abs() > 0.125 {
                let mut g = [0.0; 6];
                element_discrete_gradient(&self.start(el), &dqe, h, stiff, &mut g, None);
                for k in 0..3 {
                    self.fa[k][el] = g[k];
                    self.fb[k][el] = g[3 + k];
                }
            }
        }
    }
}

/// Mean velocities `v̄ = Δq/Δt` of the last two accepted steps and their step sizes: the Newton predictor
/// extrapolates them linearly to the midpoint of the next step.
#[derive(Debug, Clone, Default)]
struct History {
    /// The last step's v̄.
    last: Vec<f64>,
    /// The step before's v̄.
    before: Vec<f64>,
    /// Their step sizes [s].
    dt: [f64; 2],
    /// How many of them are valid (0..=2).
    len: u8,
}

impl History {
    fn new(n: usize) -> Self {
        Self {
            last: vec![0.0; n],
            before: vec![0.0; n],
            ..Default::default()
        }
    }
    /// Copy without allocating (same sizes).
    fn copy_from(&mut self, o: &History) {
        self.last.copy_from_slice(&o.last);
        self.before.copy_from_slice(&o.before);
        self.dt = o.dt;
        self.len = o.len;
    }
    /// Record an accepted step Δq of size `dt`.
    fn push(&mut self, dq: &[f64], dt: f64) {
        std::mem::swap(&mut self.last, &mut self.before);
        for (w, d) in self.last.iter_mut().zip(dq) {
            *w = d / dt;
        }
        self.dt = [dt, self.dt[0]];
        self.len = (self.len + 1).min(2);
    }
    /// Predicted Δq of a step of size `dt` from the state velocity `v`: `Δt·v` without history, `Δt·v̄` after one
    /// step, then the linear extrapolation of v̄ to the new step's midpoint (second order in Δt for the smooth
    /// modes).
    fn predict(&self, v: &[f64], dt: f64, dq: &mut [f64]) {
        match self.len {
            0 => dq.iter_mut().zip(v).for_each(|(d, w)| *d = dt * w),
            1 => dq.iter_mut().zip(&self.last).for_each(|(d, w)| *d = dt * w),
            _ => {
                // v̄ of step n sits at t_n − Δt_n/2, of step n−1 at t_n − Δt_n − Δt_{n−1}/2
                let s = (self.dt[0] + dt) / (self.dt[0] + self.dt[1]);
                for ((d, a), b) in dq.iter_mut().zip(&self.last).zip(&self.before) {
                    *d = dt * (a + s * (a - b));
                }
            }
        }
    }
}

/// Work of the implicit solver since [`RodSim::new`] (every attempt, failed ones and retries included).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct NewtonStats {
    /// Accepted steps (a retried step counts each accepted sub-step).
    pub steps: u64,
    /// Newton iterations (residual evaluations and solves).
    pub iterations: u64,
    /// Factorisations of the iteration matrix.
    pub factorizations: u64,
}

/// Boundary tip quantities (what the encoder and load cell see).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct TipReadout {
    /// θ(L) [rad].
    pub angle: f64,
    /// θ̇(L) [rad/s] at the end of the last step.
    pub rate: f64,
    /// Differential cable tension F [N] over the last step.
    pub tension: f64,
    /// Motor torque τm [N·m] acting over the last step (commanded, or the ideal damper's Eq 12 value).
    pub motor_torque: f64,
    /// Tip position x(L) [m].
    pub position: [f64; 2],
}

/// Energy split [J].
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct RodEnergy {
    /// Rod kinetic energy ½∫(ρm|ẋ|² + ρj θ̇²) (Eq 5, lumped).
    pub kinetic: f64,
    /// Rod potential energy ½∫(EAγ1² + GAγ2² + EIθ′²) (Eq 4).
    pub potential: f64,
    /// Kinetic energy of the tip drive: ½ J g² θ̇(L)² (motor) or ½ Jeff θ̇(L)² (ideal damper).
    pub drive_kinetic: f64,
    /// Virtual spring ½ Kp θ̃(L)² (ideal damper; 0 for the motor).
    pub drive_spring: f64,
}

impl RodEnergy {
    /// Sum of all terms: the total energy (motor), or the Lyapunov functional V of Eq 16 (ideal damper).
    pub fn total(&self) -> f64 {
        self.kinetic + self.potential + self.drive_kinetic + self.drive_spring
    }
}

impl RodSim {
    /// A straight rod at rest, motor drive with zero torque.
    pub fn new(cfg: RodSimConfig) -> Result<Self, RodError> {
        cfg.validate()?;
        let n = cfg.elements;
        let n_dof = 3 * n;
        let h = cfg.rod.length / n as f64;
        let mut q = vec![0.0; n_dof];
        let mut mass = vec![0.0; n_dof];
        for i in 1..=n {
            let k = 3 * (i - 1);
            q[k] = i as f64 * h;
            let w = if i == n { 0.5 } else { 1.0 };
            mass[k] = w * cfg.rod.mass_density * h;
            mass[k + 1] = w * cfg.rod.mass_density * h;
            mass[k + 2] = w * cfg.rod.rotary_density * h;
        }
        Ok(Self {
            n_dof,
            h,
            stiff: (cfg.rod.ea(), cfg.rod.ga(), cfg.rod.ei()),
            drive: TipDrive::Motor,
            motor_torque: 0.0,
            v: vec![0.0; n_dof],
            dq: vec![0.0; n_dof],
            res: vec![0.0; n_dof],
            band: vec![[0.0; W]; n_dof],
            factor: BlockLdl::new(n),
            elements: Elements::new(n),
            history: History::new(n_dof),
            saved: Saved {
                q: vec![0.0; n_dof],
                v: vec![0.0; n_dof],
                history: History::new(n_dof),
                ..Default::default()
            },
            q,
            mass,
            cfg,
            time: 0.0,
            readout: Readout::default(),
            newton_iters: 0,
            retries: 0,
            stats: NewtonStats::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &RodSimConfig {
        &self.cfg
    }
    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Number of elements N.
    pub fn elements(&self) -> usize {
        self.cfg.elements
    }
    /// Newton iterations of the last step.
    pub fn last_newton_iterations(&self) -> u32 {
        self.newton_iters
    }
    /// Solver work so far (steps, Newton iterations, factorisations).
    pub fn newton_stats(&self) -> NewtonStats {
        self.stats
    }
    /// Select the tip boundary.
    pub fn set_drive(&mut self, drive: TipDrive) {
        self.drive = drive;
    }
    /// Set the motor torque τm [N·m] applied from the next step on (ZOH). Non-finite is rejected.
    pub fn set_motor_torque(&mut self, tau: f64) -> Result<(), RodError> {
        if !tau.is_finite() {
            return Err(RodError::NonFinite {
                field: "motor_torque",
            });
        }
        self.motor_torque = tau;
        Ok(())
    }
    /// Change the structural damping α [1/s].
    pub fn set_structural_damping(&mut self, alpha: f64) -> Result<(), RodError> {
        check_range("structural_damping", alpha, 0.0, 1e4)?;
        self.cfg.structural_damping = alpha;
        Ok(())
    }
    /// Nodal positions/angles of nodes 1..N, `[x1, y1, θ1, ...]` (node 0 is clamped at the origin).
    pub fn positions(&self) -> &[f64] {
        &self.q
    }
    /// Nodal velocities, same layout as [`RodSim::positions`].
    pub fn velocities(&self) -> &[f64] {
        &self.v
    }
    /// Overwrite the state (same layout; length 3N). Rejects non-finite values and wrong lengths.
    pub fn set_state(&mut self, q: &[f64], v: &[f64]) -> Result<(), RodError> {
        if q.len() != self.n_dof || v.len() != self.n_dof {
            return Err(RodError::Range(crate::model::range::RangeError {
                field: "state length",
                value: q.len().min(v.len()) as f64,
                min: self.n_dof as f64,
                max: self.n_dof as f64,
            }));
        }
        if !q.iter().chain(v).all(|x| x.is_finite()) {
            return Err(RodError::NonFinite { field: "state" });
        }
        self.q.copy_from_slice(q);
        self.v.copy_from_slice(v);
        // the predictor's history belonged to the old state
        self.history.len = 0;
        Ok(())
    }

    /// Tip readout (encoder-equivalent angle, rate, load-cell tension).
    pub fn tip(&self) -> TipReadout {
        let k = self.n_dof - 3;
        TipReadout {
            angle: self.q[k + 2],
            rate: self.v[k + 2],
            tension: self.readout.tension,
            motor_torque: self.readout.applied_torque,
            position: [self.q[k], self.q[k + 1]],
        }
    }

    /// What the motor encoder and load cell deliver to the controller: θm = g θ(L), θ̇m, F.
    pub fn measurement(&self, theta_d: f64) -> DamperInput {
        let g = self.cfg.drive.ratio();
        let t = self.tip();
        DamperInput {
            motor_angle: g * t.angle,
            motor_rate: g * t.rate,
            tension: t.tension,
            theta_d,
        }
    }

    fn tip_terms(&self) -> (f64, f64, f64, f64, f64) {
        // (extra inertia, damping, spring, spring setpoint, external moment)
        match self.drive {
            TipDrive::Motor => {
                let d = &self.cfg.drive;
                (
                    d.reflected_inertia(),
                    d.reflected_friction(),
                    0.0,
                    0.0,
                    d.ratio() * self.motor_torque,
                )
            }
            TipDrive::IdealDamper { gains, theta_d } => {
                (gains.jeff, gains.kd_eff, gains.kp_eff, theta_d, 0.0)
            }
        }
    }

    /// Energies at the current state (see [`RodEnergy`]).
    pub fn energy(&self) -> RodEnergy {
        let mut e = RodEnergy::default();
        for (m, v) in self.mass.iter().zip(&self.v) {
            e.kinetic += 0.5 * m * v * v;
        }
        let mut g = [0.0; 6];
        for el in 0..self.cfg.elements {
            let qe = self.element_dofs(&self.q, el);
            e.potential += element_energy(&qe, self.h, self.stiff, &mut g, None);
        }
        let (ji, _, k, thd, _) = self.tip_terms();
        let t = self.tip();
        e.drive_kinetic = 0.5 * ji * t.rate * t.rate;
        e.drive_spring = 0.5 * k * (t.angle - thd).powi(2);
        e
    }

    /// Power dissipated by the tip damping over the last step, `c θ̇(L)²` with `c = B g²` (motor) or `Kd` (ideal
    /// damper) at the step's midpoint rate [W] (averaged over the sub-steps of a retried step), so that the
    /// discrete Eq 17 is `ΔV = −Δt · tip_dissipation()` with no structural damping.
    pub fn tip_dissipation(&self) -> f64 {
        self.readout.dissipation
    }

    /// Tip rate at the midpoint of the last step, θ̇(L) averaged over it, `(θ⁺ − θ)/Δt` [rad/s].
    pub fn last_midpoint_tip_rate(&self) -> f64 {
        self.readout.tip_rate_mid
    }

    #[inline]
    fn element_dofs(&self, q: &[f64], el: usize) -> [f64; 6] {
        element_dofs(q, el)
    }

    /// Advance by one step Δt (implicit midpoint, modified Newton). If Newton fails (a violent transient), the
    /// step is retried as 2, 4, ... 16 sub-steps (the readings are then over the whole step: tension, torque and
    /// dissipation averaged over the sub-steps, rate and acceleration from the end points); if that fails too,
    /// the error is returned and the state, the time and the readings ([`RodSim::tip`]) are those of the last
    /// accepted step: finite, never a diverged iterate. Does not allocate.
    pub fn step(&mut self) -> Result<(), RodError> {
        let dt = self.cfg.step;
        let first = match self.step_dt(dt) {
            Ok(()) => return Ok(()),
            Err(e) => e,
        };
        self.save();
        let tip = self.n_dof - 1;
        for split in [2usize, 4, 8, 16] {
            let mut ok = true;
            let mut sum = Readout::default();
            for _ in 0..split {
                if self.step_dt(dt / split as f64).is_err() {
                    ok = false;
                    break;
                }
                sum.tension += self.readout.tension;
                sum.applied_torque += self.readout.applied_torque;
                sum.dissipation += self.readout.dissipation;
            }
            if ok {
                let k = split as f64;
                self.readout = Readout {
                    tip_accel: (self.v[tip] - self.saved.v[tip]) / dt,
                    tip_rate_mid: (self.q[tip] - self.saved.q[tip]) / dt,
                    tension: sum.tension / k,
                    applied_torque: sum.applied_torque / k,
                    dissipation: sum.dissipation / k,
                };
                self.retries += 1;
                return Ok(());
            }
            self.restore();
        }
        Err(first)
    }

    fn save(&mut self) {
        let s = &mut self.saved;
        s.q.copy_from_slice(&self.q);
        s.v.copy_from_slice(&self.v);
        s.history.copy_from(&self.history);
        s.time = self.time;
        s.readout = self.readout;
    }

    fn restore(&mut self) {
        let s = &self.saved;
        self.q.copy_from_slice(&s.q);
        self.v.copy_from_slice(&s.v);
        self.history.copy_from(&s.history);
        self.time = s.time;
        self.readout = s.readout;
    }

    /// Steps that needed sub-stepping so far (see [`RodSim::step`]).
    pub fn retried_steps(&self) -> u64 {
        self.retries
    }

    /// Minus the residual of the step equations at the current Δq into `res` (the right-hand side of the Newton
    /// correction), and, if `MATRIX`, the iteration matrix `2M/Δt² + C/Δt + ½K(q̄)` (plus the tip terms) into
    /// `band`.
    fn assemble<const MATRIX: bool>(&mut self, dt: f64, tip: (f64, f64, f64, f64, f64)) {
        let n = self.n_dof;
        let alpha = self.cfg.structural_damping;
        let (ji, ct, kt, thd, mext) = tip;
        let (h, stiff) = (self.h, self.stiff);
        // elastic terms: the discrete gradient (Gonzalez 1996), ∇̄U·Δq = U(q⁺) − U(q) exactly
        self.elements.gradients(&self.dq, h, stiff);
        let (dq, q, v, mass, res) = (&self.dq, &self.q, &self.v, &self.mass, &mut self.res);
        let el = &self.elements;
        // inertia and damping (diagonal): M(v⁺ − v)/Δt + C v̄ with v⁺ = 2Δq/Δt − v, v̄ = Δq/Δt; node i + 1 gets
        // the force of element i (as its node b) and of element i + 1 (as its node a)
        let (idt, idt2) = (1.0 / dt, 2.0 / (dt * dt));
        let (ca, cb) = (idt2 + alpha * idt, 2.0 * idt);
        let (fa, fb) = (&el.fa, &el.fb);
        for (i, (((r, m), d), w)) in res
            .chunks_exact_mut(3)
            .zip(mass.chunks_exact(3))
            .zip(dq.chunks_exact(3))
            .zip(v.chunks_exact(3))
            .enumerate()
        {
            for k in 0..3 {
                r[k] = -(m[k] * (ca * d[k] - cb * w[k]) + fb[k][i] + fa[k][i + 1]);
            }
        }
        // the tip drive: inertia, damping, spring about θd and the external moment
        let t = n - 1;
        res[t] -= (idt2 * ji + ct * idt) * dq[t]
            - 2.0 * ji * idt * v[t]
            - (mext - kt * (q[t] + 0.5 * dq[t] - thd));
        if MATRIX {
            for (row, m) in self.band.iter_mut().zip(mass) {
                *row = [(idt2 + alpha * idt) * m, 0.0, 0.0, 0.0, 0.0, 0.0];
            }
            self.band[t][0] += idt2 * ji + ct * idt + 0.5 * kt;
            // ½K(q̄) (the discrete gradient correction's derivative is left out)
            el.add_half_hessians(&mut self.band, h, stiff);
        }
    }

    /// One implicit-midpoint step of size `dt`: on success the state, time, history and readings advance; on
    /// error nothing observable changes.
    fn step_dt(&mut self, dt: f64) -> Result<(), RodError> {
        let n = self.n_dof;
        let tip_terms = self.tip_terms();
        let ratio = self.cfg.refactor_ratio;
        let tol = self.cfg.newton_tol;
        self.elements.set_start(&self.q, self.h);
        self.history.predict(&self.v, dt, &mut self.dq);
        // Modified Newton: factor at the predictor, keep the factor while the corrections contract by `ratio` or
        // better (a factor carried over from the previous step contracted at only ≈ 0.05 — the stiff axial and
        // shear strains in ½K(q̄) change sign from step to step — so every step starts with a fresh one).
        let mut refactor = true;
        let mut iters = 0;
        let mut corr = f64::INFINITY;
        let mut accept = tol;
        while iters < self.cfg.newton_max_iter {
            iters += 1;
            let prev = corr;
            let fresh = refactor;
            if refactor {
                self.assemble::<true>(dt, tip_terms);
                self.stats.factorizations += 1;
                self.factor.factor(&self.band)?;
            } else {
                self.assemble::<false>(dt, tip_terms);
            }
            self.factor.solve(&mut self.res);
            // ∞-norm of the correction; NaN-aware (f64::max would drop a NaN and call a diverged iterate converged)
            corr = 0.0;
            for (d, r) in self.dq.iter_mut().zip(&self.res) {
                *d += r;
                let a = r.abs();
                if a > corr || a.is_nan() {
                    corr = a;
                }
            }
            if !corr.is_finite() || corr <= tol {
                break;
            }
            // Contraction estimate (Hairer & Wanner, Solving ODEs II, §IV.8): at the rate ρ = |δ_k|/|δ_{k−1}| the
            // iterate after this correction is within ρ/(1 − ρ)·|δ_k| of the solution; accept when that is below
            // tol/100 (and ρ < 0.1), i.e. well inside the tolerance, without spending a solve to confirm it.
            let rho = corr / prev;
            if iters >= 2 && rho < 0.1 && rho / (1.0 - rho) * corr <= 0.01 * tol {
                accept = corr;
                break;
            }
            // Rounding floor: with a fresh factor the iteration stopped contracting within 10× the tolerance (the
            // discrete gradient's quotient leaves a noise floor of a few 1e-12 at the paper's stiffness).
            if fresh && corr <= 10.0 * tol && corr > 0.5 * prev {
                accept = 10.0 * tol;
                break;
            }
            refactor = ratio == 0.0 || corr > ratio * prev;
        }
        self.newton_iters = iters;
        self.stats.iterations += u64::from(iters);
        if corr.is_nan() || corr > accept {
            return Err(RodError::NotConverged {
                iterations: iters,
                correction: corr,
            });
        }
        // readings of the step, checked before anything is committed
        let tip = n - 1;
        let w_old = self.v[tip];
        let w_new = 2.0 * self.dq[tip] / dt - w_old;
        let tip_accel = (w_new - w_old) / dt;
        let tip_rate_mid = self.dq[tip] / dt;
        let theta_mid = self.q[tip] + 0.5 * self.dq[tip];
        let (tension, applied_torque) = match self.drive {
            TipDrive::Motor => (
                self.cfg
                    .drive
                    .tension(self.motor_torque, tip_rate_mid, tip_accel),
                self.motor_torque,
            ),
            TipDrive::IdealDamper { gains, theta_d } => {
                let tt = theta_mid - theta_d;
                let f = (-gains.jeff * tip_accel - gains.kd_eff * tip_rate_mid - gains.kp_eff * tt)
                    / self.cfg.drive.cable_offset;
                (f, -gains.kp * tt - gains.kd * tip_rate_mid - gains.kc * f)
            }
        };
        let dissipation = tip_terms.1 * tip_rate_mid * tip_rate_mid;
        let finite = self
            .q
            .iter()
            .zip(&self.v)
            .zip(&self.dq)
            .all(|((q, v), d)| (q + d).is_finite() && (2.0 * d / dt - v).is_finite())
            && [tip_accel, tension, applied_torque, dissipation]
                .iter()
                .all(|x| x.is_finite());
        if !finite {
            return Err(RodError::NonFinite { field: "rod state" });
        }
        for ((q, v), d) in self.q.iter_mut().zip(&mut self.v).zip(&self.dq) {
            *q += d;
            *v = 2.0 * d / dt - *v;
        }
        self.history.push(&self.dq, dt);
        self.readout = Readout {
            tip_accel,
            tip_rate_mid,
            tension,
            applied_torque,
            dissipation,
        };
        self.time += dt;
        self.stats.steps += 1;
        Ok(())
    }

    /// Advance by `steps` steps.
    pub fn advance(&mut self, steps: usize) -> Result<(), RodError> {
        for _ in 0..steps {
            self.step()?;
        }
        Ok(())
    }
}

/// The element DOFs `(x_a, y_a, θ_a, x_b, y_b, θ_b)` of element `el` from the nodal vector (node 0 clamped: 0).
#[inline]
fn element_dofs(q: &[f64], el: usize) -> [f64; 6] {
    if el == 0 {
        [0.0, 0.0, 0.0, q[0], q[1], q[2]]
    } else {
        let b = 3 * el - 3;
        let e: &[f64; 6] = q[b..b + 6].try_into().expect("6 DOFs");
        *e
    }
}

/// LDLᵀ factor of the iteration matrix, node by node, with what the solve needs precomputed.
///
/// With node-wise DOFs a node couples only to itself and the previous node: the matrix is block tridiagonal
/// with 3×3 blocks inside the band, and LDLᵀ fills nothing outside that envelope. So `L` is block lower
/// bidiagonal with unit-lower diagonal blocks `L_ii`: for node i, `L_{i,i−1} = A_{i,i−1} L_{i−1,i−1}⁻ᵀ D_{i−1}⁻¹`
/// and `L_ii D_i L_iiᵀ = A_ii − L_{i,i−1} D_{i−1} L_{i,i−1}ᵀ` — the scalar band LDLᵀ in fixed 3×3 blocks (same
/// result to rounding). The solve runs `y_i = L_ii⁻¹ b_i − G_i y_{i−1}`, `z = D⁻¹ y`,
/// `x_i = L_ii⁻ᵀ z_i − H_i x_{i+1}` with `G_i = L_ii⁻¹ L_{i,i−1}` and `H_i = L_ii⁻ᵀ L_{i+1,i}ᵀ` stored, so each
/// node waits on the previous one for one 3×3 product only (the substitutions are latency-bound).
#[derive(Debug, Clone)]
struct BlockLdl {
    /// `(l10, l20, l21)` of each `L_ii`.
    l: Vec<[f64; 3]>,
    /// `D_i⁻¹`.
    dinv: Vec<[f64; 3]>,
    /// `G_i` (zero for node 0).
    g: Vec<[[f64; 3]; 3]>,
    /// `H_i` (zero for the last node).
    h: Vec<[[f64; 3]; 3]>,
}

impl BlockLdl {
    fn new(nodes: usize) -> Self {
        Self {
            l: vec![[0.0; 3]; nodes],
            dinv: vec![[0.0; 3]; nodes],
            g: vec![[[0.0; 3]; 3]; nodes],
            h: vec![[[0.0; 3]; 3]; nodes],
        }
    }

    /// Factor the matrix given by its lower band (`band[i][k] = A[i][i−k]`, 3 rows per node). A zero or
    /// non-finite pivot is an error (negative pivots are fine: the iteration matrix may be indefinite in a
    /// buckled state).
    fn factor(&mut self, band: &[[f64; W]]) -> Result<(), RodError> {
        let nodes = self.l.len();
        for i in 0..nodes {
            let r = 3 * i;
            let blk: &[[f64; W]; 3] = band[r..r + 3].try_into().expect("3 rows");
            // S = A_ii (lower), then minus the previous node's contribution
            let mut s = [
                [blk[0][0], 0.0, 0.0],
                [blk[1][1], blk[1][0], 0.0],
                [blk[2][2], blk[2][1], blk[2][0]],
            ];
            // L_{i,i−1} (row c, column c'), and X = L_{i,i−1} D_{i−1}
            let mut lo = [[0.0f64; 3]; 3];
            if i > 0 {
                let [p10, p20, p21] = self.l[i - 1];
                let inv = self.dinv[i - 1];
                let mut x = [[0.0f64; 3]; 3];
                for c in 0..3 {
                    // row c of A_{i,i−1}: A[r + c][r − 3 + c'] at band offset 3 + c − c'; X = A L⁻ᵀ
                    let a0 = blk[c][3 + c];
                    let x1 = blk[c][2 + c] - p10 * a0;
                    let x2 = blk[c][1 + c] - p20 * a0 - p21 * x1;
                    x[c] = [a0, x1, x2];
                    lo[c] = [a0 * inv[0], x1 * inv[1], x2 * inv[2]];
                }
                for c in 0..3 {
                    for d in 0..=c {
                        s[c][d] -= lo[c][0] * x[d][0] + lo[c][1] * x[d][1] + lo[c][2] * x[d][2];
                    }
                }
            }
            // 3×3 LDLᵀ of S
            let pivot = |k: usize, d: f64| {
                if d == 0.0 || !d.is_finite() {
                    Err(RodError::Singular {
                        dof: r + k,
                        pivot: d,
                    })
                } else {
                    Ok(d)
                }
            };
            let d0 = pivot(0, s[0][0])?;
            let i0 = 1.0 / d0;
            let l10 = s[1][0] * i0;
            let l20 = s[2][0] * i0;
            let d1 = pivot(1, s[1][1] - l10 * s[1][0])?;
            let i1 = 1.0 / d1;
            let t21 = s[2][1] - l20 * s[1][0];
            let l21 = t21 * i1;
            let d2 = pivot(2, s[2][2] - l20 * s[2][0] - l21 * t21)?;
            self.l[i] = [l10, l20, l21];
            self.dinv[i] = [i0, i1, 1.0 / d2];
            if i > 0 {
                // G_i = L_ii⁻¹ L_{i,i−1} (column by column)
                let mut g = [[0.0f64; 3]; 3];
                for c in 0..3 {
                    let y0 = lo[0][c];
                    let y1 = lo[1][c] - l10 * y0;
                    let y2 = lo[2][c] - l20 * y0 - l21 * y1;
                    (g[0][c], g[1][c], g[2][c]) = (y0, y1, y2);
                }
                self.g[i] = g;
                // H_{i−1} = L_{i−1,i−1}⁻ᵀ L_{i,i−1}ᵀ: column c is L_{i−1,i−1}⁻ᵀ (row c of L_{i,i−1})
                let [p10, p20, p21] = self.l[i - 1];
                let mut hm = [[0.0f64; 3]; 3];
                for c in 0..3 {
                    let u2 = lo[c][2];
                    let u1 = lo[c][1] - p21 * u2;
                    let u0 = lo[c][0] - p10 * u1 - p20 * u2;
                    (hm[0][c], hm[1][c], hm[2][c]) = (u0, u1, u2);
                }
                self.h[i - 1] = hm;
            }
        }
        if let Some(last) = self.h.last_mut() {
            *last = [[0.0; 3]; 3];
        }
        Ok(())
    }

    /// Solve `L D Lᵀ x = b` in place.
    fn solve(&self, b: &mut [f64]) {
        // L y = b: y_i = L_ii⁻¹ b_i − G_i y_{i−1}; then z = D⁻¹ y
        let mut prev = [0.0f64; 3];
        for (((x, l), g), dinv) in b
            .chunks_exact_mut(3)
            .zip(&self.l)
            .zip(&self.g)
            .zip(&self.dinv)
        {
            let [l10, l20, l21] = *l;
            let c0 = x[0];
            let c1 = x[1] - l10 * c0;
            let c2 = x[2] - l20 * c0 - l21 * c1;
            let mv = |k: usize| g[k][0] * prev[0] + g[k][1] * prev[1] + g[k][2] * prev[2];
            let y = [c0 - mv(0), c1 - mv(1), c2 - mv(2)];
            prev = y;
            x[0] = y[0] * dinv[0];
            x[1] = y[1] * dinv[1];
            x[2] = y[2] * dinv[2];
        }
        // Lᵀ x = z: x_i = L_ii⁻ᵀ z_i − H_i x_{i+1}
        let mut next = [0.0f64; 3];
        for ((x, l), hm) in b.chunks_exact_mut(3).zip(&self.l).zip(&self.h).rev() {
            let [l10, l20, l21] = *l;
            let w2 = x[2];
            let w1 = x[1] - l21 * w2;
            let w0 = x[0] - l10 * w1 - l20 * w2;
            let mv = |k: usize| hm[k][0] * next[0] + hm[k][1] * next[1] + hm[k][2] * next[2];
            let y = [w0 - mv(0), w1 - mv(1), w2 - mv(2)];
            next = y;
            x.copy_from_slice(&y);
        }
    }
}

/// One recorded sample of a closed-loop run.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Sample {
    /// Time t [s].
    pub t: f64,
    /// Tip angle θ(L) [rad].
    pub tip_angle: f64,
    /// Setpoint θd [rad].
    pub theta_d: f64,
    /// Differential cable tension F [N] (load cell).
    pub tension: f64,
    /// Motor torque τm [N·m] commanded.
    pub motor_torque: f64,
}

/// Run the sampled closed loop: every `control_period` the controller reads the encoder and load cell and
/// its torque is held (ZOH) over the next period (an integer number of simulator steps).
/// `setpoint(t)` gives θd. Calls `record` once per control period after the update.
pub fn run_closed_loop(
    sim: &mut RodSim,
    ctrl: &mut DamperController,
    control_period: f64,
    duration: f64,
    mut setpoint: impl FnMut(f64) -> f64,
    mut record: impl FnMut(&Sample),
) -> Result<(), RodError> {
    let sub = ((control_period / sim.config().step).round() as usize).max(1);
    let periods = (duration / (sub as f64 * sim.config().step)).round() as usize;
    sim.set_drive(TipDrive::Motor);
    let mut out = DamperOutput::default();
    let mut tension = sim.tip().tension;
    for _ in 0..periods {
        let t = sim.time();
        let thd = setpoint(t);
        let mut inp = sim.measurement(thd);
        inp.tension = tension;
        if ctrl.update(&inp, &mut out).is_err() {
            out.motor_torque = ctrl.safe_command();
        }
        sim.set_motor_torque(out.motor_torque)?;
        record(&Sample {
            t,
            tip_angle: sim.tip().angle,
            theta_d: thd,
            tension: inp.tension,
            motor_torque: out.motor_torque,
        });
        let mut f_sum = 0.0;
        for _ in 0..sub {
            sim.step()?;
            f_sum += sim.tip().tension;
        }
        // The load cell delivers the tension averaged over the control period (its integrating
        // front end is the anti-aliasing filter); the encoder delivers the instantaneous angle.
        tension = f_sum / sub as f64;
    }
    Ok(())
}

/// The §IX experiment: setpoint staircase, gains and timing.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExperimentConfig {
    /// Plant (rod, drive, N, step, structural damping).
    pub sim: RodSimConfig,
    /// Controller gains.
    pub gains: DamperGains,
    /// Motor torque limit [N·m].
    pub torque_limit: f64,
    /// Control period [s] (1 kHz default).
    pub control_period: f64,
    /// Load-cell low-pass in the controller [Hz] (see [`DamperConfig::tension_filter_hz`]).
    pub tension_filter_hz: f64,
    /// Time each setpoint is held [s].
    pub hold: f64,
    /// The setpoint staircase θd [rad], each held for `hold` from t = k·hold (paper: 22.5°, 45°, 67.5°,
    /// 90°, then 45°, 0°).
    pub setpoints: [f64; 6],
}

/// Paper §IX staircase in radians.
pub const PAPER_STEPS: [f64; 6] = [
    22.5 * std::f64::consts::PI / 180.0,
    45.0 * std::f64::consts::PI / 180.0,
    67.5 * std::f64::consts::PI / 180.0,
    90.0 * std::f64::consts::PI / 180.0,
    45.0 * std::f64::consts::PI / 180.0,
    0.0,
];

impl ExperimentConfig {
    /// The experiment with the given gains: default plant with N elements, 1 kHz control, ±0.1 N·m,
    /// `hold` seconds per step, the paper's staircase.
    pub fn paper(gains: DamperGains, elements: usize, hold: f64) -> Self {
        Self {
            sim: RodSimConfig {
                elements,
                ..Default::default()
            },
            gains,
            torque_limit: 0.1,
            control_period: 1e-3,
            tension_filter_hz: 5.0,
            hold,
            setpoints: PAPER_STEPS,
        }
    }
}

/// Per-step figures of an experiment run.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct StepMetrics {
    /// Step time [s].
    pub t_step: f64,
    /// Setpoint before [rad].
    pub from: f64,
    /// Setpoint after [rad].
    pub to: f64,
    /// Tip angle at the end of the hold [rad].
    pub final_angle: f64,
    /// RMS over the hold of the flexural part of the tension, `F − F_qs` with the quasi-static arc
    /// tension `F_qs = EI θ(L) / (L a)` (Eq 23-25: the tension that would hold the current tip angle at rest) [N].
    pub tension_rms: f64,
    /// Same RMS over the second half of the hold only [N].
    pub tension_rms_late: f64,
    /// Time after the step until |F − F_qs| stays below 10 % of its peak in this step [s].
    pub tension_decay_time: f64,
    /// 10 %→90 % rise time of θ(L) towards `final_angle` [s].
    pub rise_time: f64,
    /// 5 % settling time of θ(L) about `final_angle` (relative to the step size) [s].
    pub settling_time: f64,
}

/// A recorded run: time series (one sample per control period) and per-step metrics.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ExperimentRun {
    /// Effective gains (Eq 14).
    pub gains: EffectiveGains,
    /// Samples (t, θ(L), θd, F, τm).
    pub samples: Vec<Sample>,
    /// One entry per setpoint change.
    pub steps: Vec<StepMetrics>,
}

/// Run the §IX staircase with the sampled controller and compute the step metrics.
pub fn run_experiment(cfg: &ExperimentConfig) -> Result<ExperimentRun, RodError> {
    let mut sim = RodSim::new(cfg.sim)?;
    let mut ctrl = DamperController::new(DamperConfig {
        gains: cfg.gains,
        drive: cfg.sim.drive,
        torque_limit: cfg.torque_limit,
        tension_filter_hz: cfg.tension_filter_hz,
        period: cfg.control_period,
    })
    .map_err(|e| match e {
        crate::control::damper::DamperError::Range(r) => RodError::Range(r),
        crate::control::damper::DamperError::NonFiniteInput { field } => {
            RodError::NonFinite { field }
        }
    })?;
    let sp = cfg.setpoints;
    let hold = cfg.hold;
    let setpoint = |t: f64| {
        let k = ((t / hold).floor() as usize).min(sp.len() - 1);
        sp[k]
    };
    let mut samples =
        Vec::with_capacity((sp.len() as f64 * hold / cfg.control_period) as usize + 2);
    run_closed_loop(
        &mut sim,
        &mut ctrl,
        cfg.control_period,
        sp.len() as f64 * hold,
        setpoint,
        |s| samples.push(*s),
    )?;
    let steps = step_metrics(cfg, &samples);
    Ok(ExperimentRun {
        gains: ctrl.effective_gains(),
        samples,
        steps,
    })
}

/// Per-step metrics of a staircase run (see [`StepMetrics`]).
fn step_metrics(cfg: &ExperimentConfig, samples: &[Sample]) -> Vec<StepMetrics> {
    let sp = cfg.setpoints;
    let hold = cfg.hold;
    let qs = cfg.sim.rod.ei() / (cfg.sim.rod.length * cfg.sim.drive.cable_offset);
    let mut steps = Vec::with_capacity(sp.len());
    for (k, &to) in sp.iter().enumerate() {
        let t0 = k as f64 * hold;
        let from = if k == 0 { 0.0 } else { sp[k - 1] };
        let win: Vec<&Sample> = samples
            .iter()
            .filter(|s| s.t >= t0 - 1e-12 && s.t < t0 + hold - 1e-12)
            .collect();
        if win.is_empty() {
            continue;
        }
        let final_angle = win[win.len() - 1].tip_angle;
        let flex: Vec<f64> = win.iter().map(|s| s.tension - qs * s.tip_angle).collect();
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
        let peak = flex.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let last_big = flex.iter().rposition(|x| x.abs() > 0.1 * peak).unwrap_or(0);
        let a0 = win[0].tip_angle;
        let span = final_angle - a0;
        let frac = |s: &Sample| {
            if span.abs() > 0.0 {
                (s.tip_angle - a0) / span
            } else {
                1.0
            }
        };
        let t10 = win.iter().find(|s| frac(s) >= 0.1).map(|s| s.t);
        let t90 = win.iter().find(|s| frac(s) >= 0.9).map(|s| s.t);
        let band = 0.05 * (to - from).abs().max(1e-9);
        let last_out = win
            .iter()
            .rposition(|s| (s.tip_angle - final_angle).abs() > band)
            .map(|i| win[i].t - t0)
            .unwrap_or(0.0);
        steps.push(StepMetrics {
            t_step: t0,
            from,
            to,
            final_angle,
            tension_rms: rms(&flex),
            tension_rms_late: rms(&flex[flex.len() / 2..]),
            tension_decay_time: win[last_big].t - t0,
            rise_time: match (t10, t90) {
                (Some(a), Some(b)) => b - a,
                _ => f64::NAN,
            },
            settling_time: last_out,
        });
    }
    steps
}

/// The §IX staircase with the **continuous-time** damper ([`TipDrive::IdealDamper`]: Eq 13-15, no sampling,
/// no tension filter) and the same metrics; samples every `control_period`, `motor_torque` is the Eq 12 value
/// the ideal controller applies. This is the paper's closed loop as analysed (Eq 16-17), so it runs with the
/// paper's coupling ratio kc·r/b = 6, which the sampled loop cannot (see [`paper_coupled_gains`]).
pub fn run_experiment_ideal(cfg: &ExperimentConfig) -> Result<ExperimentRun, RodError> {
    let mut sim = RodSim::new(cfg.sim)?;
    let gains = EffectiveGains::new(&cfg.gains, &cfg.sim.drive);
    let sp = cfg.setpoints;
    let sub = ((cfg.control_period / cfg.sim.step).round() as usize).max(1);
    let per_hold = (cfg.hold / (sub as f64 * cfg.sim.step)).round() as usize;
    let mut samples = Vec::with_capacity(sp.len() * per_hold + 1);
    for &theta_d in sp.iter() {
        sim.set_drive(TipDrive::IdealDamper { gains, theta_d });
        for _ in 0..per_hold {
            let t = sim.tip();
            samples.push(Sample {
                t: sim.time(),
                tip_angle: t.angle,
                theta_d,
                tension: t.tension,
                motor_torque: t.motor_torque,
            });
            sim.advance(sub)?;
        }
    }
    let steps = step_metrics(cfg, &samples);
    Ok(ExperimentRun {
        gains,
        samples,
        steps,
    })
}

/// Gains of the coupled run (paper §IX: kc = 6, kd = 0.025) mapped to SI for this drive.
///
/// The paper's gains are in its testbed's I/O units (amplifier volts, load-cell volts), which it does not
/// give, so they cannot be used literally: in SI, kc = 6 m would make `1 + kc r/b` = 12 001 with the default
/// drive. We keep the dimensionless content instead: the coupling ratio `kc r/b` (the motor's apparent
/// inertia and stiffness are divided by `1 + kc r/b`), i.e. `kc = ratio·b/r`, and the derivative gain as the
/// tip-level damping it adds, `g kd = 0.025 N·m·s/rad`, i.e. `kd = 0.025/g`. `kp` is the same in both runs
/// (not given in the paper).
///
/// **kc decision, measured** (N = 30, kp = 0.15, g·kd = 0.025, 0.8 rad step held 3 s then 0; "ratio" = RMS
/// of the flexural tension over [5.5, 6] s ÷ over [3, 3.5] s, > 1 = growing):
/// - continuous time ([`run_experiment_ideal`], Eq 13-15): kc·r/b = 6 is stable (Eq 17) and reproduces the
///   paper: flexural-tension RMS per staircase step 2.0–4.9 N vs 4.9–12.2 N uncoupled, rise 0.046–0.053 s vs
///   0.022 s (tested: `paper_claim_with_the_paper_gain_kc6_in_continuous_time`);
/// - sampled, no tension filter: 1 kHz diverges at 6 (ratio 0.75 at 3); 2 kHz grows at 6 (1.39), decays at
///   4 (0.42); 4 kHz decays at 6 (0.33). The cause is the sampling delay of the kc·F term (ZOH + load-cell
///   averaging ≈ one period), a *positive* feedback of the tip moment with loop gain kc·r/b: where the
///   delayed term's phase passes −90°…−270° (f ≳ 0.3/T) it becomes negative damping of the high bending
///   modes, and above gain ≈ 2 the motor friction no longer covers it — the threshold scales with the rate;
/// - sampled with the 5 Hz tension low-pass: 6 survives a 6 s run at 1 kHz (0.61) and 2 kHz (0.57) but not
///   the full staircase at 1 kHz, while 2–4 decay best (0.17–0.20 at both rates).
///
/// A different reading of the paper's units cannot be checked (its I/O gains are not given); kc = 6 m in SI
/// would be kc·r/b = 12 000. So: the paper's gain is reproduced where it is valid (continuous time), and the
/// sampled default is [`PAPER_COUPLING_RATIO`] = 2 with the 5 Hz tension low-pass of [`ExperimentConfig::paper`]
/// (6 needs ≈ 4 kHz without the filter).
pub fn paper_coupled_gains(kp: f64, drive: &DriveParams) -> DamperGains {
    DamperGains {
        kp,
        kd: PAPER_KD_TIP / drive.ratio(),
        kc: PAPER_COUPLING_RATIO * drive.pulley_radius / drive.gear_ratio,
    }
}

/// The coupling ratio kc·r/b [-] used for the paper's coupled run with the sampled controller: 2, not 6 (see
/// [`paper_coupled_gains`]; 6 is used in continuous time by the tests).
pub const PAPER_COUPLING_RATIO: f64 = 2.0;
/// The paper's kd = 0.025 read as the tip-level damping g·kd [N·m·s/rad] (see [`paper_coupled_gains`]).
pub const PAPER_KD_TIP: f64 = 0.025;

#[cfg(test)]
mod tests {
    use super::*;

    fn all_finite(sim: &RodSim) -> bool {
        let t = sim.tip();
        [
            t.angle,
            t.rate,
            t.tension,
            t.motor_torque,
            t.position[0],
            t.position[1],
        ]
        .iter()
        .chain(sim.positions())
        .chain(sim.velocities())
        .all(|x| x.is_finite())
            && sim.energy().total().is_finite()
    }

    /// Everything a caller can read, to compare before and after a failed step.
    fn snapshot(sim: &RodSim) -> (Vec<f64>, Vec<f64>, f64, TipReadout) {
        (
            sim.positions().to_vec(),
            sim.velocities().to_vec(),
            sim.time(),
            sim.tip(),
        )
    }

    #[test]
    fn a_huge_motor_torque_never_yields_a_non_finite_state() {
        // A finite but absurd torque (1e3 N·m, 1e4 × the damper's limit; 1e20) diverges Newton. Before the fix the
        // diverged iterate was accepted (the correction norm was taken with f64::max, which drops NaN, so an
        // all-NaN correction measured 0 and "converged") and the rod published NaN from then on; a failed retry
        // also left a sub-step's NaN tension in the readout. Now every step either succeeds with a finite state
        // or reports its error and changes nothing.
        let mut failed = 0;
        for step in [RodSimConfig::default().step, 1e-4] {
            for tau in [1e3, 1e20] {
                let mut sim = RodSim::new(RodSimConfig {
                    step,
                    ..Default::default()
                })
                .unwrap();
                sim.set_motor_torque(tau).unwrap();
                for _ in 0..20 {
                    let before = snapshot(&sim);
                    let r = sim.step();
                    assert!(
                        all_finite(&sim),
                        "step {step}, τ {tau}: {r:?}, {:?}",
                        sim.tip()
                    );
                    if r.is_err() {
                        failed += 1;
                        assert_eq!(snapshot(&sim), before, "step {step}, τ {tau}: {r:?}");
                    }
                }
                // and it recovers once the torque is sane again
                sim.set_motor_torque(0.0).unwrap();
                let _ = sim.advance(4);
                assert!(all_finite(&sim));
            }
        }
        assert!(
            failed > 0,
            "no step failed: the failure path was not exercised"
        );
    }

    #[test]
    fn pumping_at_the_torque_limit_never_yields_a_non_finite_state() {
        // τ = 0.1 N·m · sign(θ̇(L)) every millisecond: the damper's limit applied with the worst phase (what a
        // delayed, saturated loop does at start-up) pumps energy in without bound until Newton cannot follow. With
        // the previous default (0.1 ms) this produced a NaN state after ≈ 1.1 s, with a step reporting success.
        // Every readout must stay finite, and a failed step must leave the state of the last good one.
        for step in [RodSimConfig::default().step, 1e-4] {
            let mut sim = RodSim::new(RodSimConfig {
                step,
                ..Default::default()
            })
            .unwrap();
            let sub = (1e-3 / step).round() as usize;
            let mut errors = 0;
            for period in 0..1500 {
                let tau = if period == 0 {
                    0.1
                } else {
                    0.1 * sim.tip().rate.signum()
                };
                sim.set_motor_torque(tau).unwrap();
                for _ in 0..sub {
                    let before = snapshot(&sim);
                    if sim.step().is_err() {
                        errors += 1;
                        assert_eq!(snapshot(&sim), before, "a failed step moved the state");
                    }
                    assert!(
                        all_finite(&sim),
                        "step {step}: non-finite at {} s: {:?}",
                        sim.time(),
                        sim.tip()
                    );
                }
            }
            eprintln!(
                "pumped at ±0.1 N·m, Δt = {step}: {errors} failed steps, {} retried, tip rate {:.1} rad/s",
                sim.retried_steps(),
                sim.tip().rate
            );
        }
    }

    #[test]
    fn the_readout_before_any_step_is_the_straight_rod_at_rest() {
        let sim = RodSim::new(RodSimConfig::default()).unwrap();
        let t = sim.tip();
        assert!(all_finite(&sim));
        assert_eq!(
            (t.angle, t.rate, t.tension, t.motor_torque),
            (0.0, 0.0, 0.0, 0.0)
        );
        assert!((t.position[0] - RodParams::default().length).abs() < 1e-12);
    }

    #[test]
    fn a_retried_step_reports_its_readings_over_the_whole_step() {
        // The continuous damper (Eq 15) driven to 90° from straight with a 1 ms step: the first steps are too
        // violent for Newton and are retried as sub-steps. The discrete Eq 17, ΔV = −Δt·tip_dissipation(), must
        // hold for those steps too (the dissipation is averaged over the sub-steps, not the last sub-step's), and
        // the mean tip rate is the whole step's (θ⁺ − θ)/Δt.
        use crate::control::damper::{DamperGains, EffectiveGains};
        let cfg = RodSimConfig {
            step: 1e-3,
            ..Default::default()
        };
        let gains = EffectiveGains::new(
            &DamperGains {
                kp: 0.15,
                kd: 0.002,
                kc: 2.0 * cfg.drive.pulley_radius / cfg.drive.gear_ratio,
            },
            &cfg.drive,
        );
        let mut sim = RodSim::new(cfg).unwrap();
        sim.set_drive(TipDrive::IdealDamper {
            gains,
            theta_d: std::f64::consts::PI / 2.0,
        });
        let v0 = sim.energy().total();
        let mut worst = 0.0f64;
        for _ in 0..300 {
            let (v_before, th_before) = (sim.energy().total(), sim.tip().angle);
            sim.step().unwrap();
            let dv = sim.energy().total() - v_before;
            worst = worst.max((dv + cfg.step * sim.tip_dissipation()).abs());
            let rate = (sim.tip().angle - th_before) / cfg.step;
            assert!((sim.last_midpoint_tip_rate() - rate).abs() <= 1e-9 * rate.abs().max(1.0));
        }
        assert!(
            sim.retried_steps() > 0,
            "no step was retried: the test needs a violent start"
        );
        assert!(
            worst < 1e-9 * v0,
            "per-step |ΔV + Δt·D| = {worst:e} (V0 = {v0:e})"
        );
    }

    /// `A x` for the symmetric matrix given by its lower band.
    fn band_mul(band: &[[f64; W]], x: &[f64]) -> Vec<f64> {
        let n = band.len();
        let mut y = vec![0.0; n];
        for (i, row) in band.iter().enumerate() {
            for (k, a) in row.iter().enumerate().take(W.min(i + 1)) {
                let j = i - k;
                y[i] += a * x[j];
                if k > 0 {
                    y[j] += a * x[i];
                }
            }
        }
        y
    }

    #[test]
    fn the_band_is_the_assembled_element_hessians() {
        // The iteration matrix's lower band (inertia, tip terms, ½ of the element Hessians at q̄, assembled from
        // their seven distinct entries) against a dense assembly of the full 6×6 element_midpoint_hessian.
        let mut sim = RodSim::new(RodSimConfig::default()).unwrap();
        sim.set_motor_torque(0.05).unwrap();
        sim.advance(400).unwrap();
        sim.elements.set_start(&sim.q, sim.h);
        sim.history.predict(&sim.v, sim.cfg.step, &mut sim.dq);
        let dt = sim.cfg.step;
        let tip = sim.tip_terms();
        sim.assemble::<true>(dt, tip);
        let n = sim.n_dof;
        let mut dense = vec![vec![0.0; n]; n];
        for (i, m) in sim.mass.iter().enumerate() {
            dense[i][i] = 2.0 * m / (dt * dt);
        }
        dense[n - 1][n - 1] += 2.0 * tip.0 / (dt * dt) + tip.1 / dt + 0.5 * tip.2;
        for e in 0..sim.cfg.elements {
            let dqe = element_dofs(&sim.dq, e);
            let st = ElementStart::new(&element_dofs(&sim.q, e), sim.h);
            let mut hm = [[0.0; 6]; 6];
            let sc = sin_cos_small(0.25 * (dqe[2] + dqe[5]));
            element_midpoint_hessian(&st, &dqe, sc, sim.h, sim.stiff, &mut hm);
            for a in 0..6 {
                for b in 0..6 {
                    if 3 * e + a >= 3 && 3 * e + b >= 3 {
                        dense[3 * e + a - 3][3 * e + b - 3] += 0.5 * hm[a][b];
                    }
                }
            }
        }
        for i in 0..n {
            for j in 0..n {
                let k = i.abs_diff(j);
                let band = if k > BAND { 0.0 } else { sim.band[i.max(j)][k] };
                let scale = dense[i][i].abs().max(dense[j][j].abs());
                assert!(
                    (band - dense[i][j]).abs() <= 1e-14 * scale,
                    "A[{i}][{j}]: band {band} vs dense {}",
                    dense[i][j]
                );
            }
        }
    }

    #[test]
    fn block_ldl_solves_the_banded_system() {
        // The iteration matrix of a bent, moving rod (from a real step), and an indefinite one (a negative pivot
        // is legal): the node-block LDLᵀ solve must reproduce the right-hand side, checked by the band product.
        let mut sim = RodSim::new(RodSimConfig::default()).unwrap();
        sim.set_motor_torque(0.01).unwrap();
        sim.advance(200).unwrap();
        sim.elements.set_start(&sim.q, sim.h);
        sim.history.predict(&sim.v, sim.cfg.step, &mut sim.dq);
        let tip = sim.tip_terms();
        sim.assemble::<true>(sim.cfg.step, tip);
        let mut indefinite = sim.band.clone();
        for (i, row) in indefinite.iter_mut().enumerate() {
            if i % 7 == 3 {
                row[0] = -row[0];
            }
        }
        for band in [sim.band.clone(), indefinite] {
            let n = band.len();
            let b: Vec<f64> = (0..n)
                .map(|i| ((i * 37 % 11) as f64 - 5.0) * 1e-3)
                .collect();
            let mut f = BlockLdl::new(n / 3);
            f.factor(&band).unwrap();
            let mut x = b.clone();
            f.solve(&mut x);
            let ax = band_mul(&band, &x);
            let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let err = ax
                .iter()
                .zip(&b)
                .fold(0.0f64, |m, (a, c)| m.max((a - c).abs()));
            assert!(err <= 1e-9 * scale, "|Ax − b| = {err:e}");
        }
        // a zero pivot is reported with its DOF
        let mut singular = sim.band.clone();
        singular[0] = [0.0; W];
        let e = BlockLdl::new(singular.len() / 3)
            .factor(&singular)
            .unwrap_err();
        assert!(matches!(e, RodError::Singular { dof: 0, .. }), "{e:?}");
    }

    #[test]
    fn modified_newton_converges_to_the_full_newton_step() {
        // The factor kept across iterations (refactor_ratio 0.1) and the full Newton iteration (0) solve the same
        // step equations: after a second of the sampled closed loop the states agree to the Newton tolerance's
        // order, far below anything physical.
        let run = |ratio: f64| {
            let mut sim = RodSim::new(RodSimConfig {
                refactor_ratio: ratio,
                ..Default::default()
            })
            .unwrap();
            for k in 0..1000 {
                let tau = 0.05 * (k as f64 * 0.01).sin();
                sim.set_motor_torque(tau).unwrap();
                sim.advance(4).unwrap();
            }
            (sim.positions().to_vec(), sim.newton_stats())
        };
        let (a, sa) = run(0.1);
        let (b, sb) = run(0.0);
        let d = a
            .iter()
            .zip(&b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        eprintln!("modified vs full Newton: max |Δq| {d:e}; {sa:?} vs {sb:?}");
        assert!(d < 1e-8, "{d:e}");
        assert!(sa.factorizations < sb.factorizations);
    }
}
