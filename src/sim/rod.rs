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
//! any step with a bounded energy error (no drift), conserving quadratic invariants exactly. The nonlinear
//! system is solved by Newton's method on `Δq = q⁺ − q` with the exact element Hessians; the iteration
//! matrix `2M/Δt² + C/Δt + ½K(q̄)` is banded (half-bandwidth 5 with the node-wise DOF order
//! `x_i, y_i, θ_i`) and factored by an in-place banded LDLᵀ. All buffers are allocated once in
//! [`RodSim::new`]; a step does not allocate (except on the rare sub-stepping retry of [`RodSim::step`],
//! which saves the state). The step is accuracy-limited, not stability-limited: the
//! default 0.1 ms resolves the bending modes that matter to control (ω1 ≈ 10.7 rad/s) while the kHz axial
//! modes are carried with phase error but no growth.
//!
//! **Energy-exact elastic force (discrete gradient).** The plain midpoint gradient `∇U(q̄)` conserves only
//! quadratic energies; with the rod's nonlinear strains and its ~10⁵–10⁷ rad/s stiff modes (hΔt ≫ 1 for
//! them, where backward error analysis gives no bound) the free rod's energy crept: max |ΔE|/E 7.2e-4 after
//! 1 s, 3.0e-3 after 2 s, 5.1e-3 after 4 s at 100 µs, identical with Newton tolerance 1e-11 and 1e-14 — the
//! scheme, not the solver. The elastic force is therefore Gonzalez's discrete gradient per element,
//! `∇̄U = ∇U(q̄) + [(U(q⁺) − U(q) − ∇U(q̄)·Δq)/|Δq|²] Δq`, with the energy difference taken from strain
//! differences ([`element_energy_difference`], no cancellation). Then `∇̄U·Δq = U(q⁺) − U(q)` exactly and each
//! step obeys the discrete power balance `ΔE = −Δt v̄ᵀC v̄ + f·Δq` to the Newton tolerance: measured max
//! |ΔE|/E over 4 s at 100 µs 5.6e-13 (was 5.1e-3), and the Eq 17 balance per step 6e-15·V0 (was ≤ 1e-6).
//! Accuracy is unchanged (the frequency and arc oracles give the same figures). Cost: Newton needs ≈ 5.8 instead of 4.0
//! iterations per step (the matrix keeps ½K(q̄)), and the correction leaves a rounding floor of a few 1e-12
//! in the Newton correction, so an iteration that stalls within 10× the tolerance is accepted.
//!
//! # Boundary at the tip
//! - [`TipDrive::Motor`] (default): the motor of Eq 9-11 rigidly coupled through the cable, commanded by
//!   [`RodSim::set_motor_torque`] (held constant over a step): tip inertia `ρj h/2 + J g²`, damping `B g²`,
//!   moment `g τm`; the load cell reads `F = (r/b)(τm − g (J θ̈ + B θ̇))` averaged over the step.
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
    element_energy, element_energy_difference, DriveParams, RodError, RodParams,
};
use crate::model::shoulder::check_range;

/// Half-bandwidth of the iteration matrix (two nodes × 3 DOFs − 1).
const BAND: usize = 5;
/// Below this squared element increment [m², rad²] the discrete gradient is the midpoint gradient (the
/// correction's quotient would be rounding noise).
const DG_MIN_NORM2: f64 = 1e-30;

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
}

impl Default for RodSimConfig {
    /// Paper testbed, default drive, N = 50, Δt = 0.1 ms, no structural damping, tol 1e-11, 30 iterations.
    fn default() -> Self {
        Self {
            rod: RodParams::default(),
            drive: DriveParams::default(),
            elements: 50,
            step: 1e-4,
            structural_damping: 0.0,
            newton_tol: 1e-11,
            newton_max_iter: 30,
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
    dq: Vec<f64>,
    qm: Vec<f64>,
    res: Vec<f64>,
    band: Vec<f64>,
    time: f64,
    tip_accel: f64,
    tip_rate_mid: f64,
    tension: f64,
    applied_torque: f64,
    newton_iters: u32,
    retries: u64,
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
            qm: vec![0.0; n_dof],
            res: vec![0.0; n_dof],
            band: vec![0.0; n_dof * (BAND + 1)],
            q,
            mass,
            cfg,
            time: 0.0,
            tip_accel: 0.0,
            tip_rate_mid: 0.0,
            tension: 0.0,
            applied_torque: 0.0,
            newton_iters: 0,
            retries: 0,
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
            return Err(RodError::Config(
                crate::model::shoulder::ShoulderModelError::OutOfRange {
                    field: "state length",
                    value: q.len().min(v.len()) as f64,
                    min: self.n_dof as f64,
                    max: self.n_dof as f64,
                },
            ));
        }
        if !q.iter().chain(v).all(|x| x.is_finite()) {
            return Err(RodError::NonFinite { field: "state" });
        }
        self.q.copy_from_slice(q);
        self.v.copy_from_slice(v);
        Ok(())
    }

    /// Tip readout (encoder-equivalent angle, rate, load-cell tension).
    pub fn tip(&self) -> TipReadout {
        let k = self.n_dof - 3;
        TipReadout {
            angle: self.q[k + 2],
            rate: self.v[k + 2],
            tension: self.tension,
            motor_torque: self.applied_torque,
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

    /// Power dissipated right now by the tip damping, `c θ̇(L)²` with `c = B g²` (motor) or `Kd` (ideal
    /// damper), evaluated at the last step's midpoint rate [W].
    pub fn tip_dissipation(&self) -> f64 {
        let (_, c, _, _, _) = self.tip_terms();
        c * self.tip_rate_mid * self.tip_rate_mid
    }

    /// Tip rate at the midpoint of the last step, θ̇(L) averaged over it [rad/s].
    pub fn last_midpoint_tip_rate(&self) -> f64 {
        self.tip_rate_mid
    }

    #[inline]
    fn element_dofs(&self, q: &[f64], el: usize) -> [f64; 6] {
        let b = 3 * el;
        if el == 0 {
            [0.0, 0.0, 0.0, q[0], q[1], q[2]]
        } else {
            [q[b - 3], q[b - 2], q[b - 1], q[b], q[b + 1], q[b + 2]]
        }
    }

    /// Advance by one step Δt (implicit midpoint, Newton). If Newton fails (a violent transient), the step
    /// is retried as 2, 4, ... 16 sub-steps; if that fails too, the error is returned and the state is
    /// unchanged.
    pub fn step(&mut self) -> Result<(), RodError> {
        let dt = self.cfg.step;
        match self.step_dt(dt) {
            Ok(()) => Ok(()),
            Err(first) => {
                for split in [2usize, 4, 8, 16] {
                    let saved_q = self.q.clone();
                    let saved_v = self.v.clone();
                    let t0 = self.time;
                    let mut ok = true;
                    let mut f_sum = 0.0;
                    for _ in 0..split {
                        if self.step_dt(dt / split as f64).is_err() {
                            ok = false;
                            break;
                        }
                        f_sum += self.tension;
                    }
                    if ok {
                        self.tension = f_sum / split as f64;
                        self.retries += 1;
                        return Ok(());
                    }
                    self.q.copy_from_slice(&saved_q);
                    self.v.copy_from_slice(&saved_v);
                    self.time = t0;
                }
                Err(first)
            }
        }
    }

    /// Steps that needed sub-stepping so far (see [`RodSim::step`]).
    pub fn retried_steps(&self) -> u64 {
        self.retries
    }

    fn step_dt(&mut self, dt: f64) -> Result<(), RodError> {
        let n = self.n_dof;
        let alpha = self.cfg.structural_damping;
        let (ji, ct, kt, thd, mext) = self.tip_terms();
        for i in 0..n {
            self.dq[i] = dt * self.v[i];
        }
        let mut iters = 0;
        let mut corr = f64::INFINITY;
        let mut accept = self.cfg.newton_tol;
        while iters < self.cfg.newton_max_iter {
            iters += 1;
            let prev = corr;
            for i in 0..n {
                self.qm[i] = self.q[i] + 0.5 * self.dq[i];
            }
            // inertia, damping, external terms (diagonal)
            self.band.iter_mut().for_each(|b| *b = 0.0);
            for i in 0..n {
                let mut m = self.mass[i];
                let mut c = alpha * m;
                let mut k = 0.0;
                let mut f = 0.0;
                if i == n - 1 {
                    m += ji;
                    c += ct;
                    k = kt;
                    f = mext - kt * (self.qm[i] - thd);
                }
                self.res[i] =
                    m * (2.0 * self.dq[i] / dt - 2.0 * self.v[i]) / dt + c * self.dq[i] / dt - f;
                self.band[i * (BAND + 1)] = 2.0 * m / (dt * dt) + c / dt + 0.5 * k;
            }
            // elastic terms
            let mut g = [0.0; 6];
            let mut hm = [[0.0; 6]; 6];
            for el in 0..self.cfg.elements {
                let qe = self.element_dofs(&self.qm, el);
                element_energy(&qe, self.h, self.stiff, &mut g, Some(&mut hm));
                // Discrete gradient (Gonzalez 1996): ∇̄U = ∇U(q̄) + [(U(q⁺) − U(q) − ∇U(q̄)·Δq)/|Δq|²] Δq, so
                // that ∇̄U·Δq = U(q⁺) − U(q) exactly. The correction is O(|Δq|²); the Newton matrix keeps
                // ½K(q̄) (the correction's derivative is left out: linear, fast convergence).
                let dqe = self.element_dofs(&self.dq, el);
                let norm2: f64 = dqe.iter().map(|d| d * d).sum();
                if norm2 > DG_MIN_NORM2 {
                    let q0 = self.element_dofs(&self.q, el);
                    let du = element_energy_difference(&q0, &dqe, self.h, self.stiff);
                    let lin: f64 = g.iter().zip(&dqe).map(|(a, d)| a * d).sum();
                    let c = (du - lin) / norm2;
                    for (a, d) in g.iter_mut().zip(&dqe) {
                        *a += c * d;
                    }
                }
                // global DOF of local DOF a (0..6) is 3·el + a − 3; node 0 (el = 0, a < 3) is clamped
                let l0 = if el == 0 { 3 } else { 0 };
                for a in l0..6 {
                    let ia = 3 * el + a - 3;
                    self.res[ia] += g[a];
                    for (b, hab) in hm[a].iter().enumerate().take(a + 1).skip(l0) {
                        let ib = 3 * el + b - 3;
                        self.band[ia * (BAND + 1) + (ia - ib)] += 0.5 * hab;
                    }
                }
            }
            factor_band(&mut self.band, n)?;
            for i in 0..n {
                self.res[i] = -self.res[i];
            }
            solve_band(&self.band, n, &mut self.res);
            corr = 0.0;
            for i in 0..n {
                self.dq[i] += self.res[i];
                corr = f64::max(corr, self.res[i].abs());
            }
            if !corr.is_finite() {
                break;
            }
            if corr <= self.cfg.newton_tol {
                break;
            }
            // Rounding floor: the iteration stopped contracting within 10× the tolerance (the discrete
            // gradient's quotient leaves a noise floor of a few 1e-12 at the paper's stiffness).
            if corr <= 10.0 * self.cfg.newton_tol && corr > 0.5 * prev {
                accept = 10.0 * self.cfg.newton_tol;
                break;
            }
        }
        self.newton_iters = iters;
        if corr.is_nan() || corr > accept {
            return Err(RodError::NotConverged {
                iterations: iters,
                correction: corr,
            });
        }
        let tip = n - 1;
        let w_old = self.v[tip];
        for i in 0..n {
            let vn = 2.0 * self.dq[i] / dt - self.v[i];
            self.q[i] += self.dq[i];
            self.v[i] = vn;
        }
        self.tip_accel = (self.v[tip] - w_old) / dt;
        self.tip_rate_mid = self.dq[tip] / dt;
        let theta_mid = self.q[tip] - 0.5 * self.dq[tip];
        match self.drive {
            TipDrive::Motor => {
                self.applied_torque = self.motor_torque;
                self.tension =
                    self.cfg
                        .drive
                        .tension(self.motor_torque, self.tip_rate_mid, self.tip_accel);
            }
            TipDrive::IdealDamper { gains, theta_d } => {
                let tt = theta_mid - theta_d;
                self.tension = (-gains.jeff * self.tip_accel
                    - gains.kd_eff * self.tip_rate_mid
                    - gains.kp_eff * tt)
                    / self.cfg.drive.cable_offset;
                self.applied_torque =
                    -gains.kp * tt - gains.kd * self.tip_rate_mid - gains.kc * self.tension;
            }
        }
        self.time += dt;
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

/// In-place banded LDLᵀ of the symmetric matrix stored as its lower band, `band[i*(BAND+1) + k] = A[i][i−k]`.
fn factor_band(band: &mut [f64], n: usize) -> Result<(), RodError> {
    let w = BAND + 1;
    for j in 0..n {
        // d_j
        let mut d = band[j * w];
        let k0 = j.saturating_sub(BAND);
        for k in k0..j {
            let l = band[j * w + (j - k)];
            d -= l * l * band[k * w];
        }
        if d == 0.0 || !d.is_finite() {
            return Err(RodError::Singular { dof: j, pivot: d });
        }
        band[j * w] = d;
        let iend = (j + BAND + 1).min(n);
        for i in (j + 1)..iend {
            let mut a = band[i * w + (i - j)];
            let k0 = i.saturating_sub(BAND);
            for k in k0..j {
                a -= band[i * w + (i - k)] * band[j * w + (j - k)] * band[k * w];
            }
            band[i * w + (i - j)] = a / d;
        }
    }
    Ok(())
}

/// Solve `L D Lᵀ x = b` in place with the factor of [`factor_band`].
fn solve_band(band: &[f64], n: usize, b: &mut [f64]) {
    let w = BAND + 1;
    for i in 0..n {
        let k0 = i.saturating_sub(BAND);
        let mut s = b[i];
        for k in k0..i {
            s -= band[i * w + (i - k)] * b[k];
        }
        b[i] = s;
    }
    for i in 0..n {
        b[i] /= band[i * w];
    }
    for i in (0..n).rev() {
        let iend = (i + BAND + 1).min(n);
        let mut s = b[i];
        for k in (i + 1)..iend {
            s -= band[k * w + (k - i)] * b[k];
        }
        b[i] = s;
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
        crate::control::damper::DamperError::Config(r) => r,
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
