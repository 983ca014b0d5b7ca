//! Fake hardware for the planar variable-geometry-truss snake: n + 1 rigid plates (plate 0 = the fixed base)
//! joined by 3n force-controlled prismatic legs, each plate integrated as a free planar rigid body.
//!
//! # Geometry (paper 000 §2.3.2, Eq 14-25; DESIGN.md)
//! Plate i (0..n) is the face of the backbone frame H(i/n): centre x_i (m, planar base frame), angle θ_i (rad, CCW
//! from +x), normal n_i = (−sin θ_i, cos θ_i), vertices A_i = x_i + (w/2)·n_i and B_i = x_i − (w/2)·n_i. Module i
//! (1..n) has legs 3i−2: A(i−1)→A(i), 3i−1: B(i−1)→B(i), 3i: B(i−1)→A(i) (Eq 22-25), stored 0-based at
//! 3(i−1), 3(i−1)+1, 3(i−1)+2. The initial pose is the extensible arc of paper 000 Eq 20-21 (`initial_coeffs`),
//! scaled by `length`, so every leg starts at [`crate::model::backbone::fit::truss_module_legs`] of that curve.
//!
//! # Dynamics
//! Every leg is a force element between its two vertices: with d = Q − P (P on the proximal plate, Q on the distal
//! one), l = |d|, u = d/l, l̇ = u·(v_Q − v_P), its axial force (positive in compression: it pushes the faces apart)
//! is
//! `f = f_a(t) − c·l̇ + k_p·(l_rest − l) + f_stop(l, l̇)`, acting +f·u on Q and −f·u on P, where
//! - `f_a` is the actuator force, a first-order lag `ḟ_a = (f_cmd − f_a)/τ` of the saturated command
//!   (|f_cmd| ≤ `force_limit`), integrated exactly for the zero-order-held command:
//!   `f_a(t0 + s) = f_cmd + (f_a(t0) − f_cmd)·e^(−s/τ)` (τ = 0: an ideal force source);
//! - `c` = `leg_damping`, passive viscous damping along the leg;
//! - `k_p` = `leg_stiffness`, an optional passive parallel spring about the initial length (default 0; it makes the
//!   structure conservative for the energy tests);
//! - `f_stop` the stroke end stops, stiff one-sided springs with damping (Hunt–Crossley-style clipping so a stop
//!   pushes but never pulls): below `l_min`, `max(0, k_s (l_min − l) − c_s l̇)`; above `l_max`,
//!   `−max(0, k_s (l − l_max) + c_s l̇)`. The limits are `stroke_min`/`stroke_max` × the leg's straight-backbone
//!   length (L/n for the side legs, √((L/n)² + w²) for the diagonals).
//!
//! Each moving plate (mass m, rotational inertia J about its centre, which is its centre of mass) then obeys the
//! planar Newton–Euler equations `m ẍ_i = Σ F + m g`, `J θ̈_i = Σ (r × F)` with r = ±(w/2)·n_i the vertex offsets
//! (planar bodies have no gyroscopic term). There is no constraint solver: the legs' forces are all there is.
//!
//! # Integrator and step
//! Classic RK4 on the plates' (x, y, θ, ẋ, ẏ, θ̇) at a fixed substep h = period / ceil(period / `step`), the actuator
//! forces evaluated exactly at each stage time (so the lag is exact and RK4 keeps its fourth order). Why RK4:
//! the stiff parts are linear-ish (damping, end stops, geometric stiffness f/l of loaded legs), so an explicit
//! method is stable if h·|s| stays inside its stability region, and RK4's region contains the left half-disc of
//! radius 2.5 (checked: |R(z)| ≤ 1 there) — a larger region per force evaluation than symplectic Euler's, at
//! fourth order. [`SnakePlantConfig::validate`] bounds the fastest eigenvalue of the linearised chain:
//! with μ = 1/m + (w/2)²/J (a vertex's mobility) and at most 6 legs per plate, the Gershgorin-type bound of
//! M^(−1/2)·C·M^(−1/2) is λ_c = 12·μ·(c + c_s) and of the stiffness ω² = 12·μ·(k_p + k_s + F_max/l_min)
//! (F_max/l_min the largest geometric stiffness of a loaded leg); the eigenvalues of s² + λ_c s + ω² obey
//! |s| ≤ (λ_c + √(λ_c² + 4ω²))/2 and the step must satisfy h·|s| ≤ 2.5 ([`SnakePlantConfig::stability_bound`]).
//! The defaults (m = 0.2 kg, J = 1.7e-4 kg·m², w = 0.1 m, c = 20 N·s/m, k_s = 2e4 N/m, c_s = 20 N·s/m,
//! F_max = 1000 N, L/n = 0.1 m) give |s| ≤ 1.04e4 1/s, so h ≤ 0.24 ms; the default 0.2 ms (5 substeps per 1 ms
//! control period, 20 force evaluations) leaves margin. (The passive leg damping was 5 N·s/m with a 0.25 ms step
//! before; 20 N·s/m is delay-free damping that keeps a 1 kHz loop with 1-2 periods of transport delay stable, see
//! `tests/snake_closed_loop.rs`.) The damping term dominates the bound at the defaults (λ_c = 9.6e3 vs
//! ω = 3.0e3 1/s).
//!
//! Module length and the bound: only L/n enters (through F_max/l_min; the width cancels when J = m w²/12, since
//! then (w/2)²/J = 3/m). On the 1 m backbone the setpoint and torque nodes assume: n = 100 → |s| ≤ 1.30e4 1/s,
//! h ≤ 0.19 ms (6 substeps); n = 1000 (1 mm modules) → |s| ≤ 2.55e4 1/s, h ≤ 98 µs (11 substeps, 44 force
//! evaluations per period). 0.1 m modules keep the default step valid at any n.
//!
//! Cost: O(n) per force evaluation. Each RK4 stage is one kernel (`fused_stage_body`) in three
//! structure-of-arrays passes (vertices; branch-free leg forces, vectorised — AVX when the CPU has it, picked at
//! run time, bitwise-identical to the SSE2 build; per-plate wrench, acceleration and RK4 update), ≈ 31 ns per
//! module and evaluation at n = 1000 with AVX. `benches/snake_sim.rs` (criterion, same run, loaded 2-core box,
//! medians per 1 ms period at 0.1 m modules, before → after): n = 10 11.8 → 10.7 µs, n = 100 112 → 65 µs,
//! n = 1000 1.15 → 0.66 ms (1.7×). On the 1 m backbone at the bound's step n = 1000 costs 1.31 ms per period —
//! not real time.
//!
//! # Outputs
//! Leg lengths (m), rates (m/s) and actuator forces (N) — the true values ([`SnakePlant::leg_lengths`],
//! [`SnakePlant::leg_rates`], [`SnakePlant::actuator_forces`]) and the sensor readings with Gaussian noise from a
//! seeded SplitMix64 ([`SnakePlant::measure`], deterministic for a seed) — and the plate poses
//! ([`SnakePlant::plate_poses`]). Nothing allocates after [`SnakePlant::new`].
//!
//! Guards: non-finite commands keep the last finite command of that leg; a substep that produces a non-finite
//! state is rejected (state kept, velocities zeroed, counted in [`SnakePlant::guard_trips`]).

use crate::model::backbone::arc::Arc;
use crate::model::backbone::{BackboneError, Frame2, PlanarBackbone};
use crate::sim::shoulder::SplitMix64;
use nalgebra::{Vector2, Vector3};
use thiserror::Error;

/// A planar vector (m, m/s or N), planar base frame.
pub type V2 = Vector2<f64>;
/// A plate pose (x m, y m, θ rad) or its rate (m/s, m/s, rad/s) or acceleration, planar base frame.
pub type Pose = Vector3<f64>;

/// Radius of the left half-disc inside RK4's stability region used by the step check.
pub const RK4_STABLE_RADIUS: f64 = 2.5;

/// Errors of the snake plant; each names the field, value and allowed range.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SnakeError {
    /// A configuration value is outside its range (or not finite).
    #[error("{0}")]
    Range(#[from] RangeError),
    /// `stroke_min` must be below `stroke_max`.
    #[error("`stroke_min` = {min} must be < `stroke_max` = {max}")]
    StrokeOrder {
        /// stroke_min.
        min: f64,
        /// stroke_max.
        max: f64,
    },
    /// The integration step is outside RK4's stability region for these parameters.
    #[error(
        "`step` = {step} s is outside [1e-7, {max}] s: RK4 needs step·|s| ≤ {radius} and the fastest \
         eigenvalue of the chain is bounded by |s| ≤ {bound:.4e} 1/s (from plate_mass, plate_inertia, width, \
         leg_damping, leg_stiffness, stop_stiffness, stop_damping, force_limit, stroke_min)"
    )]
    UnstableStep {
        /// The configured step (s).
        step: f64,
        /// The largest stable step (s).
        max: f64,
        /// The eigenvalue bound (1/s).
        bound: f64,
        /// RK4 radius used.
        radius: f64,
    },
    /// An initial leg length lies outside its stroke.
    #[error(
        "initial pose `initial_coeffs` = [{a1}, {a2}]: leg_{leg} length {length} m is outside its stroke \
         [{min}, {max}] m"
    )]
    InitialLegOutsideStroke {
        /// 1-based leg number (DESIGN.md numbering).
        leg: usize,
        /// Its initial length (m).
        length: f64,
        /// Stroke minimum (m).
        min: f64,
        /// Stroke maximum (m).
        max: f64,
        /// Arc bending angle (rad).
        a1: f64,
        /// Arc stretch.
        a2: f64,
    },
    /// The initial backbone is invalid.
    #[error("initial pose `initial_coeffs`: {0}")]
    Backbone(#[from] BackboneError),
    /// A buffer passed in has the wrong length.
    #[error("`{field}` has {got} entries, expected {expected}")]
    Length {
        /// Which argument.
        field: &'static str,
        /// Its length.
        got: usize,
        /// Required length.
        expected: usize,
    },
    /// A value passed in is not finite.
    #[error("`{field}[{index}]` is not finite")]
    NonFinite {
        /// Which argument.
        field: &'static str,
        /// Index of the first bad entry.
        index: usize,
    },
}

use crate::model::range::{check_range, RangeError};

/// Snake plant parameters (SI units, planar base frame).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SnakePlantConfig {
    /// Number of truss modules n (1..=10000); there are n moving plates and 3n legs.
    pub modules: usize,
    /// Backbone length L (m) at stretch a2 = 1: the curve's s ∈ [0, 1] positions are scaled by L.
    pub length: f64,
    /// Face width w (m): vertices at ±w/2 along the plate normal.
    pub width: f64,
    /// Mass m of each moving plate (kg), lumped at the plate centre.
    pub plate_mass: f64,
    /// Rotational inertia J of each plate about its centre (kg·m²).
    pub plate_inertia: f64,
    /// Gravity g (m/s²), planar base frame.
    pub gravity: [f64; 2],
    /// Actuator force-loop time constant τ (s); 0 = ideal force source.
    pub force_time_constant: f64,
    /// Passive viscous damping c along each leg (N·s/m).
    pub leg_damping: f64,
    /// Passive parallel spring k_p of each leg about its initial length (N/m); 0 = none.
    pub leg_stiffness: f64,
    /// Stroke minimum as a fraction of each leg's straight-backbone length.
    pub stroke_min: f64,
    /// Stroke maximum as a fraction of each leg's straight-backbone length.
    pub stroke_max: f64,
    /// End-stop stiffness k_s (N/m).
    pub stop_stiffness: f64,
    /// End-stop damping c_s (N·s/m), active only while in contact.
    pub stop_damping: f64,
    /// Actuator capability: commands clipped to ±force_limit (N).
    pub force_limit: f64,
    /// Leg-length sensor noise σ (m).
    pub length_noise: f64,
    /// Leg-rate sensor noise σ (m/s).
    pub rate_noise: f64,
    /// Force sensor noise σ (N).
    pub force_noise: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// RK4 substep (s); each period is split into ceil(period/step) equal substeps.
    pub step: f64,
    /// Initial arc coefficients [a1 rad (total bending angle), a2 (stretch)] (paper 000 Eq 20-21), at rest.
    pub initial_coeffs: [f64; 2],
}

impl Default for SnakePlantConfig {
    /// n = 10 modules on a 1 m backbone (modules 0.1 m long, 0.1 m wide), 0.2 kg aluminium-ish plates with
    /// J = m w²/12, gravity (0, −9.81) (the snake lies in a vertical plane, cantilevered along +x), τ = 5 ms
    /// (a 30 Hz electric force loop), c = 20 N·s/m, no parallel spring, stroke 0.6..1.4 × straight, k_s = 2e4 N/m,
    /// c_s = 20 N·s/m, ±1000 N, σ = 10 µm / 1 mm/s / 0.5 N, seed 1, 0.2 ms RK4 substep, straight initial pose.
    fn default() -> Self {
        Self {
            modules: 10,
            length: 1.0,
            width: 0.1,
            plate_mass: 0.2,
            plate_inertia: 0.2 * 0.1 * 0.1 / 12.0,
            gravity: [0.0, -9.81],
            force_time_constant: 5e-3,
            leg_damping: 20.0,
            leg_stiffness: 0.0,
            stroke_min: 0.6,
            stroke_max: 1.4,
            stop_stiffness: 2e4,
            stop_damping: 20.0,
            force_limit: 1000.0,
            length_noise: 1e-5,
            rate_noise: 1e-3,
            force_noise: 0.5,
            seed: 1,
            step: 2e-4,
            initial_coeffs: [0.0, 1.0],
        }
    }
}

impl SnakePlantConfig {
    /// Straight-backbone lengths (m) of a side leg (L/n) and of a diagonal (√((L/n)² + w²)).
    pub fn straight_leg_lengths(&self) -> (f64, f64) {
        let ell = self.length / self.modules as f64;
        (ell, ell.hypot(self.width))
    }

    /// The bound on the fastest eigenvalue |s| (1/s) of the linearised chain (see the module docs): RK4 is stable
    /// for `step ≤ RK4_STABLE_RADIUS / stability_bound()`.
    pub fn stability_bound(&self) -> f64 {
        let half = 0.5 * self.width;
        let mu = 1.0 / self.plate_mass + half * half / self.plate_inertia;
        let (side, _) = self.straight_leg_lengths();
        let l_min = self.stroke_min * side;
        let lc = 12.0 * mu * (self.leg_damping + self.stop_damping);
        let w2 = 12.0
            * mu
            * (self.leg_stiffness + self.stop_stiffness + self.force_limit / l_min.max(1e-12));
        0.5 * (lc + (lc * lc + 4.0 * w2).sqrt())
    }

    /// The largest stable RK4 step (s) for these parameters.
    pub fn max_stable_step(&self) -> f64 {
        RK4_STABLE_RADIUS / self.stability_bound()
    }

    /// Validate every field (names the field, value and allowed range on error), then the step's stability.
    pub fn validate(&self) -> Result<(), SnakeError> {
        check_range("modules", self.modules as f64, 1.0, 10000.0)?;
        check_range("length", self.length, 1e-3, 1e5)?;
        check_range("width", self.width, 1e-4, 100.0)?;
        check_range("plate_mass", self.plate_mass, 1e-6, 1e4)?;
        check_range("plate_inertia", self.plate_inertia, 1e-12, 1e4)?;
        check_range("gravity[0]", self.gravity[0], -100.0, 100.0)?;
        check_range("gravity[1]", self.gravity[1], -100.0, 100.0)?;
        check_range("force_time_constant", self.force_time_constant, 0.0, 10.0)?;
        check_range("leg_damping", self.leg_damping, 0.0, 1e6)?;
        check_range("leg_stiffness", self.leg_stiffness, 0.0, 1e9)?;
        check_range("stroke_min", self.stroke_min, 0.01, 1.0)?;
        check_range("stroke_max", self.stroke_max, 1.0, 100.0)?;
        if self.stroke_min >= self.stroke_max {
            return Err(SnakeError::StrokeOrder {
                min: self.stroke_min,
                max: self.stroke_max,
            });
        }
        check_range("stop_stiffness", self.stop_stiffness, 0.0, 1e9)?;
        check_range("stop_damping", self.stop_damping, 0.0, 1e6)?;
        check_range("force_limit", self.force_limit, 0.0, 1e7)?;
        check_range("length_noise", self.length_noise, 0.0, 1.0)?;
        check_range("rate_noise", self.rate_noise, 0.0, 100.0)?;
        check_range("force_noise", self.force_noise, 0.0, 1e5)?;
        check_range("initial_coeffs[0]", self.initial_coeffs[0], -10.0, 10.0)?;
        check_range("initial_coeffs[1]", self.initial_coeffs[1], 0.1, 10.0)?;
        let max = self.max_stable_step();
        if !(self.step.is_finite() && self.step >= 1e-7 && self.step <= max) {
            return Err(SnakeError::UnstableStep {
                step: self.step,
                max,
                bound: self.stability_bound(),
                radius: RK4_STABLE_RADIUS,
            });
        }
        Ok(())
    }
}

/// Sensor readings of one sample (slices of 3n entries, DESIGN.md leg order), borrowed from the plant.
#[derive(Debug, Clone, Copy)]
pub struct SnakeMeasurement<'a> {
    /// Leg lengths (m) + noise.
    pub lengths: &'a [f64],
    /// Leg length rates (m/s) + noise.
    pub rates: &'a [f64],
    /// Actuator forces (N, positive in compression) + noise.
    pub forces: &'a [f64],
}

/// Energy split (J) of the mechanical system (plates 1..n).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SnakeEnergy {
    /// Σ ½ m |ẋ|² + ½ J θ̇².
    pub kinetic: f64,
    /// −Σ m g·x (zero at the base).
    pub gravity: f64,
    /// Σ ½ k_p (l − l_rest)² of the parallel springs.
    pub springs: f64,
    /// Σ ½ k_s δ² of engaged end stops.
    pub stops: f64,
}

impl SnakeEnergy {
    /// Total mechanical energy.
    pub fn total(&self) -> f64 {
        self.kinetic + self.gravity + self.springs + self.stops
    }
}

/// Vertices and their velocities of one plate.
#[derive(Clone, Copy)]
struct Verts {
    a: V2,
    b: V2,
    va: V2,
    vb: V2,
    /// Offset of A from the centre, (w/2)·n (B is at −r).
    r: V2,
}

#[inline(always)]
fn verts(q: &Pose, v: &Pose, half: f64) -> Verts {
    let (s, c) = q.z.sin_cos();
    verts_sc(q, v, V2::new(s, c), half)
}

/// [`verts`] with (sin θ, cos θ) given.
#[inline(always)]
fn verts_sc(q: &Pose, v: &Pose, sc: V2, half: f64) -> Verts {
    let r = V2::new(-sc.x * half, sc.y * half);
    let x = V2::new(q.x, q.y);
    let vc = V2::new(v.x, v.y);
    let wr = V2::new(-r.y, r.x) * v.z; // ω × r
    Verts {
        a: x + r,
        b: x - r,
        va: vc + wr,
        vb: vc - wr,
        r,
    }
}

/// (sin, cos) of θ0 + δ from (sin θ0, cos θ0): rotation by a Taylor series of δ (exact to roundoff for
/// |δ| ≤ 0.05 — the stage increments h·θ̇ are far smaller), else `sin_cos`. Saves three of the four `sin_cos` per
/// plate and RK4 substep.
#[inline(always)]
fn rotate_sc(sc0: V2, theta: f64, delta: f64) -> V2 {
    if delta.abs() > 0.05 {
        let (s, c) = theta.sin_cos();
        return V2::new(s, c);
    }
    let d2 = delta * delta;
    // (reciprocals as constants: a division is ~5× a multiplication and these were a fifth of a stage)
    let sd =
        delta * (1.0 - d2 * (1.0 / 6.0) * (1.0 - d2 * (1.0 / 20.0) * (1.0 - d2 * (1.0 / 42.0))));
    let cd = 1.0
        - d2 * 0.5
            * (1.0 - d2 * (1.0 / 12.0) * (1.0 - d2 * (1.0 / 30.0) * (1.0 - d2 * (1.0 / 56.0))));
    V2::new(sc0.x * cd + sc0.y * sd, sc0.y * cd - sc0.x * sd)
}

#[inline(always)]
fn cross(r: &V2, f: &V2) -> f64 {
    r.x * f.y - r.y * f.x
}

/// Per-leg constants of the force law.
#[derive(Debug, Clone, Copy)]
struct Law {
    damping: f64,
    spring: f64,
    stop_k: f64,
    stop_c: f64,
}

/// Leg P→Q: (force on Q = f·u, l, l̇).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn leg(p: V2, q: V2, vp: V2, vq: V2, fa: f64, rest: f64, lim: (f64, f64), law: &Law) -> V2 {
    let d = q - p;
    let l = d.norm();
    let u = d * (1.0 / l);
    let ld = u.dot(&(vq - vp));
    let f = fa - law.damping * ld + law.spring * (rest - l);
    // the stops as selects, not branches (whether a leg touches a stop is data-dependent and mispredicts): f + 0
    // and f − 0 are f, so this is the branchy `if l < l_min { if s > 0 { f += s } } else if …` to the bit
    let lo = law.stop_k * (lim.0 - l) - law.stop_c * ld;
    let hi = law.stop_k * (l - lim.1) + law.stop_c * ld;
    let push = if l < lim.0 && lo > 0.0 { lo } else { 0.0 };
    let pull = if l > lim.1 && hi > 0.0 { hi } else { 0.0 };
    u * (f + push - pull)
}

/// DESIGN.md leg order (3i + t) → leg-type-major (t·n + i).
fn transpose_legs(src: &[f64], dst: &mut [f64]) {
    let n = src.len() / 3;
    for (i, c) in src.chunks_exact(3).enumerate() {
        for (t, &x) in c.iter().enumerate() {
            dst[t * n + i] = x;
        }
    }
}

/// Leg-type-major (t·n + i) → DESIGN.md leg order (3i + t).
fn untranspose_legs(src: &[f64], dst: &mut [f64]) {
    let n = src.len() / 3;
    for (i, c) in dst.chunks_exact_mut(3).enumerate() {
        for (t, x) in c.iter_mut().enumerate() {
            *x = src[t * n + i];
        }
    }
}

#[inline(always)]
fn sin_cos(theta: f64) -> V2 {
    let (s, c) = theta.sin_cos();
    V2::new(s, c)
}

/// Constants of one substep's force passes.
struct Kernel {
    half: f64,
    side: (f64, f64),
    diag: (f64, f64),
    law: Law,
    g: V2,
    /// 1/m, 1/J.
    im: f64,
    ij: f64,
    /// The CPU has AVX (x86-64): run the four-lane build of the stage kernel.
    avx: bool,
}

/// The substep-start state and the held inputs, read by every stage.
struct StageIo<'a> {
    q0: &'a [Pose],
    v0: &'a [Pose],
    sc0: &'a [V2],
    cmd: &'a [f64],
    rest: &'a [f64],
}

/// Which RK4 stage a fused pass evaluates.
#[derive(Clone, Copy, PartialEq)]
enum Stage {
    /// k1: starts the weighted sums.
    First,
    /// k2, k3.
    Mid,
    /// k4: writes the substep's result (and decays the lag residuals by `decay` once used).
    Last { h: f64, decay: f64 },
}

/// Structure-of-arrays scratch of a stage: per plate (n + 1) the vertices A, B, their velocities and the offset r
/// of A; per module (n) the force on the distal vertex of each of its three legs.
#[derive(Debug, Clone)]
struct Soa {
    ax: Vec<f64>,
    ay: Vec<f64>,
    bx: Vec<f64>,
    by: Vec<f64>,
    vax: Vec<f64>,
    vay: Vec<f64>,
    vbx: Vec<f64>,
    vby: Vec<f64>,
    rx: Vec<f64>,
    ry: Vec<f64>,
    /// f1x, f1y, f2x, f2y, f3x, f3y.
    f: [Vec<f64>; 6],
}

impl Soa {
    fn new(n: usize) -> Self {
        let p = || vec![0.0; n + 1];
        let m = || vec![0.0; n];
        Self {
            ax: p(),
            ay: p(),
            bx: p(),
            by: p(),
            vax: p(),
            vay: p(),
            vbx: p(),
            vby: p(),
            rx: p(),
            ry: p(),
            f: [m(), m(), m(), m(), m(), m()],
        }
    }
}

/// Leg P→Q of [`leg`] on scalars (the same operations in the same order): the force (x, y) on Q.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn leg_xy(
    (px, py, qx, qy): (f64, f64, f64, f64),
    (vpx, vpy, vqx, vqy): (f64, f64, f64, f64),
    fa: f64,
    rest: f64,
    lim: (f64, f64),
    law: &Law,
) -> (f64, f64) {
    let (dx, dy) = (qx - px, qy - py);
    let l = (dx * dx + dy * dy).sqrt();
    let inv = 1.0 / l;
    let (ux, uy) = (dx * inv, dy * inv);
    let ld = ux * (vqx - vpx) + uy * (vqy - vpy);
    let f = fa - law.damping * ld + law.spring * (rest - l);
    // the stops as selects (whether a leg touches a stop is data-dependent): f + 0 and f − 0 are f, so this is
    // `if l < l_min { if s > 0 { f += s } } else if l > l_max { … }` to the bit, and the loop stays vectorisable
    let lo = law.stop_k * (lim.0 - l) - law.stop_c * ld;
    let hi = law.stop_k * (l - lim.1) + law.stop_c * ld;
    let push = if l < lim.0 && lo > 0.0 { lo } else { 0.0 };
    let pull = if l > lim.1 && hi > 0.0 { hi } else { 0.0 };
    let f = f + push - pull;
    (ux * f, uy * f)
}

/// One RK4 stage (paper 000 §2.3.2 geometry, the Newton–Euler equations of the module docs) in three passes over
/// structure-of-arrays data: (0) every plate's vertices and vertex velocities; (1) the three leg forces of every
/// module — independent across modules and branch-free, so successive modules' square roots and divisions
/// overlap (and vectorise); (2) every plate's wrench from its proximal and distal modules, its acceleration and
/// its RK4 bookkeeping — accumulate `b`·(rate, acceleration), then for k1-k3 the next stage state `q0 + c·rate`,
/// `v0 + c·acc` (sin/cos by [`rotate_sc`]), for k4 the substep result `q0 + h·Σ`, `v0 + h·Σ` (sin/cos exact).
/// Actuator force = cmd + lag·`lag_factor`; `cmd`, `rest` and `lag` are leg-type-major (index t·n + i). The
/// arithmetic is that of [`SnakePlant::accelerations`] followed by the classic stage update. Returns whether the
/// result is finite (k4).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn fused_stage_body(
    k: &Kernel,
    io: &StageIo<'_>,
    stage: Stage,
    (qs, vs, sc): (&[Pose], &[Pose], &[V2]),
    (q_out, v_out, sc_out): (&mut [Pose], &mut [Pose], &mut [V2]),
    accq: &mut [Pose],
    accv: &mut [Pose],
    lag: &mut [f64],
    soa: &mut Soa,
    lag_factor: f64,
    b: f64,
    c: f64,
) -> bool {
    let n = qs.len() - 1;
    assert!(
        vs.len() == n + 1
            && sc.len() == n + 1
            && q_out.len() == n + 1
            && v_out.len() == n + 1
            && sc_out.len() == n + 1
            && accq.len() == n + 1
            && accv.len() == n + 1
            && io.q0.len() == n + 1
            && io.v0.len() == n + 1
            && io.sc0.len() == n + 1
            && io.cmd.len() == 3 * n
            && io.rest.len() == 3 * n
            && lag.len() == 3 * n
            && soa.ax.len() == n + 1
    );
    // pass 0: vertices (verts_sc)
    {
        let Soa {
            ax,
            ay,
            bx,
            by,
            vax,
            vay,
            vbx,
            vby,
            rx,
            ry,
            ..
        } = soa;
        for i in 0..=n {
            let (q, v, s) = (&qs[i], &vs[i], sc[i]);
            let (r_x, r_y) = (-s.x * k.half, s.y * k.half);
            let (wx, wy) = (-r_y * v.z, r_x * v.z);
            ax[i] = q.x + r_x;
            ay[i] = q.y + r_y;
            bx[i] = q.x - r_x;
            by[i] = q.y - r_y;
            vax[i] = v.x + wx;
            vay[i] = v.y + wy;
            vbx[i] = v.x - wx;
            vby[i] = v.y - wy;
            rx[i] = r_x;
            ry[i] = r_y;
        }
    }
    // pass 1: leg forces, module i between plates i and i + 1 (0-based)
    {
        let [f1x, f1y, f2x, f2y, f3x, f3y] = &mut soa.f;
        let (f1x, f1y, f2x, f2y) = (&mut f1x[..n], &mut f1y[..n], &mut f2x[..n], &mut f2y[..n]);
        let (f3x, f3y) = (&mut f3x[..n], &mut f3y[..n]);
        let (ax, ay, bx, by) = (&soa.ax[..], &soa.ay[..], &soa.bx[..], &soa.by[..]);
        let (vax, vay, vbx, vby) = (&soa.vax[..], &soa.vay[..], &soa.vbx[..], &soa.vby[..]);
        let (ax0, ay0, bx0, by0) = (&ax[..n], &ay[..n], &bx[..n], &by[..n]);
        let (ax1, ay1, bx1, by1) = (&ax[1..=n], &ay[1..=n], &bx[1..=n], &by[1..=n]);
        let (vax0, vay0, vbx0, vby0) = (&vax[..n], &vay[..n], &vbx[..n], &vby[..n]);
        let (vax1, vay1, vbx1, vby1) = (&vax[1..=n], &vay[1..=n], &vbx[1..=n], &vby[1..=n]);
        let (c1, c2, c3) = (&io.cmd[..n], &io.cmd[n..2 * n], &io.cmd[2 * n..3 * n]);
        let (r1, r2, r3) = (&io.rest[..n], &io.rest[n..2 * n], &io.rest[2 * n..3 * n]);
        let (l1, rest_l) = lag.split_at(n);
        let (l2, l3) = rest_l.split_at(n);
        let (l2, l3) = (&l2[..n], &l3[..n]);
        for i in 0..n {
            let g1 = leg_xy(
                (ax0[i], ay0[i], ax1[i], ay1[i]),
                (vax0[i], vay0[i], vax1[i], vay1[i]),
                c1[i] + l1[i] * lag_factor,
                r1[i],
                k.side,
                &k.law,
            );
            let g2 = leg_xy(
                (bx0[i], by0[i], bx1[i], by1[i]),
                (vbx0[i], vby0[i], vbx1[i], vby1[i]),
                c2[i] + l2[i] * lag_factor,
                r2[i],
                k.side,
                &k.law,
            );
            let g3 = leg_xy(
                (bx0[i], by0[i], ax1[i], ay1[i]),
                (vbx0[i], vby0[i], vax1[i], vay1[i]),
                c3[i] + l3[i] * lag_factor,
                r3[i],
                k.diag,
                &k.law,
            );
            f1x[i] = g1.0;
            f1y[i] = g1.1;
            f2x[i] = g2.0;
            f2y[i] = g2.1;
            f3x[i] = g3.0;
            f3y[i] = g3.1;
        }
    }
    if let Stage::Last { decay, .. } = stage {
        lag.iter_mut().for_each(|l| *l *= decay);
    }
    // pass 2: plate i (1..n) is the distal plate of module i − 1 and the proximal plate of module i (0-based)
    let (q0, v0, sc0) = (io.q0, io.v0, io.sc0);
    let [f1x, f1y, f2x, f2y, f3x, f3y] = &soa.f;
    let mut finite = true;
    for i in 1..=n {
        let r = V2::new(soa.rx[i], soa.ry[i]);
        let m = i - 1;
        let (f1, f2, f3) = (
            V2::new(f1x[m], f1y[m]),
            V2::new(f2x[m], f2y[m]),
            V2::new(f3x[m], f3y[m]),
        );
        // distal: f1 + f3 at A (offset r), f2 at B (offset −r)
        let fa_sum = f1 + f3;
        let ft = fa_sum + f2;
        let mut w = Pose::new(ft.x, ft.y, cross(&r, &fa_sum) - cross(&r, &f2));
        if i < n {
            // proximal: −f1 at A, −(f2 + f3) at B (offset −r)
            let (f1, f2, f3) = (
                V2::new(f1x[i], f1y[i]),
                V2::new(f2x[i], f2y[i]),
                V2::new(f3x[i], f3y[i]),
            );
            let fb = f2 + f3;
            let fp = -(f1 + fb);
            let mp = -cross(&r, &f1) + cross(&r, &fb);
            w += Pose::new(fp.x, fp.y, mp);
        }
        let a = Pose::new(w.x * k.im + k.g.x, w.y * k.im + k.g.y, w.z * k.ij);
        let vsi = vs[i];
        match stage {
            Stage::First => {
                accq[i] = vsi * b;
                accv[i] = a * b;
            }
            Stage::Mid => {
                accq[i] += vsi * b;
                accv[i] += a * b;
            }
            Stage::Last { h, .. } => {
                let qn = q0[i] + (accq[i] + vsi * b) * h;
                let vn = v0[i] + (accv[i] + a * b) * h;
                finite &= qn.iter().chain(vn.iter()).all(|x| x.is_finite());
                q_out[i] = qn;
                v_out[i] = vn;
                sc_out[i] = sin_cos(qn.z);
                continue;
            }
        }
        let qn = q0[i] + vsi * c;
        q_out[i] = qn;
        sc_out[i] = rotate_sc(sc0[i], qn.z, vsi.z * c);
        v_out[i] = v0[i] + a * c;
    }
    finite
}

/// [`fused_stage_body`] compiled for the baseline target (x86-64: SSE2, two lanes).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn fused_stage_base(
    k: &Kernel,
    io: &StageIo<'_>,
    stage: Stage,
    src: (&[Pose], &[Pose], &[V2]),
    dst: (&mut [Pose], &mut [Pose], &mut [V2]),
    accq: &mut [Pose],
    accv: &mut [Pose],
    lag: &mut [f64],
    soa: &mut Soa,
    lag_factor: f64,
    b: f64,
    c: f64,
) -> bool {
    fused_stage_body(
        k, io, stage, src, dst, accq, accv, lag, soa, lag_factor, b, c,
    )
}

/// [`fused_stage_body`] compiled with AVX (four lanes). AVX adds wider registers, not other arithmetic: the same
/// IEEE operations in the same order (no FMA contraction), so the results are bitwise those of the baseline.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(never)]
#[target_feature(enable = "avx")]
fn fused_stage_avx(
    k: &Kernel,
    io: &StageIo<'_>,
    stage: Stage,
    src: (&[Pose], &[Pose], &[V2]),
    dst: (&mut [Pose], &mut [Pose], &mut [V2]),
    accq: &mut [Pose],
    accv: &mut [Pose],
    lag: &mut [f64],
    soa: &mut Soa,
    lag_factor: f64,
    b: f64,
    c: f64,
) -> bool {
    fused_stage_body(
        k, io, stage, src, dst, accq, accv, lag, soa, lag_factor, b, c,
    )
}

/// One RK4 stage ([`fused_stage_body`]) on the widest vector unit the CPU has (detected once per substep).
#[allow(clippy::too_many_arguments)]
fn fused_stage(
    k: &Kernel,
    io: &StageIo<'_>,
    stage: Stage,
    src: (&[Pose], &[Pose], &[V2]),
    dst: (&mut [Pose], &mut [Pose], &mut [V2]),
    accq: &mut [Pose],
    accv: &mut [Pose],
    lag: &mut [f64],
    soa: &mut Soa,
    lag_factor: f64,
    b: f64,
    c: f64,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if k.avx {
        // SAFETY: `k.avx` is `is_x86_feature_detected!("avx")`, so the CPU executes the AVX instructions.
        return unsafe {
            fused_stage_avx(
                k, io, stage, src, dst, accq, accv, lag, soa, lag_factor, b, c,
            )
        };
    }
    fused_stage_base(
        k, io, stage, src, dst, accq, accv, lag, soa, lag_factor, b, c,
    )
}

/// The simulated truss snake. Deterministic for a seed; no allocation after [`SnakePlant::new`].
#[derive(Debug, Clone)]
pub struct SnakePlant {
    cfg: SnakePlantConfig,
    n: usize,
    half: f64,
    gravity: V2,
    /// Stroke limits (m) of side legs and of diagonals.
    side_lim: (f64, f64),
    diag_lim: (f64, f64),
    law: Law,
    /// Plate poses / rates, index 0 = the fixed base.
    q: Vec<Pose>,
    v: Vec<Pose>,
    /// (sin θ, cos θ) of `q` (kept in step with it).
    sc: Vec<V2>,
    /// Two ping-pong sets of RK4 stage states (pose, rate, sin/cos; index 0 the base, never written).
    qa: Vec<Pose>,
    va: Vec<Pose>,
    sca: Vec<V2>,
    qb: Vec<Pose>,
    vb: Vec<Pose>,
    scb: Vec<V2>,
    /// RK4 weighted sums of the stage rates and accelerations.
    accq: Vec<Pose>,
    accv: Vec<Pose>,
    /// Scratch of a stage.
    soa: Soa,
    /// Leg-type-major (index t·n + i, t = 0, 1, 2 for legs 3i+1, 3i+2, 3i+3) copies of the held commands, lag
    /// residuals (during a step) and rest lengths, for the structure-of-arrays force pass.
    cmd_t: Vec<f64>,
    lag_t: Vec<f64>,
    rest_t: Vec<f64>,
    /// Held (saturated) commands f_cmd and lag residual f_a − f_cmd per leg.
    cmd: Vec<f64>,
    lag: Vec<f64>,
    rest: Vec<f64>,
    lengths: Vec<f64>,
    rates: Vec<f64>,
    actuator: Vec<f64>,
    m_len: Vec<f64>,
    m_rate: Vec<f64>,
    m_force: Vec<f64>,
    /// The zero command (3n zeros): passive legs.
    zero_cmd: Vec<f64>,
    rng: SplitMix64,
    time: f64,
    guard_trips: u64,
}

impl SnakePlant {
    /// Build the plant at rest on the initial arc (paper 000 Eq 20-21 scaled by `length`), actuator forces 0.
    pub fn new(cfg: SnakePlantConfig) -> Result<Self, SnakeError> {
        cfg.validate()?;
        let n = cfg.modules;
        let arc = Arc::new();
        let a = nalgebra::Vector2::new(cfg.initial_coeffs[0], cfg.initial_coeffs[1]);
        arc.validate(&a)?;
        let mut frames = vec![Frame2::default(); n + 1];
        arc.module_frames(&a, &mut frames)?;
        let q: Vec<Pose> = frames
            .iter()
            .map(|f| {
                Pose::new(
                    cfg.length * f.position.x,
                    cfg.length * f.position.y,
                    f.theta,
                )
            })
            .collect();
        let (side, diag) = cfg.straight_leg_lengths();
        let mut p = Self {
            n,
            half: 0.5 * cfg.width,
            gravity: V2::new(cfg.gravity[0], cfg.gravity[1]),
            side_lim: (cfg.stroke_min * side, cfg.stroke_max * side),
            diag_lim: (cfg.stroke_min * diag, cfg.stroke_max * diag),
            law: Law {
                damping: cfg.leg_damping,
                spring: cfg.leg_stiffness,
                stop_k: cfg.stop_stiffness,
                stop_c: cfg.stop_damping,
            },
            v: vec![Pose::zeros(); n + 1],
            sc: q.iter().map(|p| sin_cos(p.z)).collect(),
            qa: q.clone(),
            va: vec![Pose::zeros(); n + 1],
            sca: q.iter().map(|p| sin_cos(p.z)).collect(),
            qb: q.clone(),
            vb: vec![Pose::zeros(); n + 1],
            scb: q.iter().map(|p| sin_cos(p.z)).collect(),
            accq: vec![Pose::zeros(); n + 1],
            accv: vec![Pose::zeros(); n + 1],
            soa: Soa::new(n),
            cmd_t: vec![0.0; 3 * n],
            lag_t: vec![0.0; 3 * n],
            rest_t: vec![0.0; 3 * n],
            q,
            cmd: vec![0.0; 3 * n],
            lag: vec![0.0; 3 * n],
            rest: vec![0.0; 3 * n],
            lengths: vec![0.0; 3 * n],
            rates: vec![0.0; 3 * n],
            actuator: vec![0.0; 3 * n],
            m_len: vec![0.0; 3 * n],
            m_rate: vec![0.0; 3 * n],
            m_force: vec![0.0; 3 * n],
            zero_cmd: vec![0.0; 3 * n],
            rng: SplitMix64::new(cfg.seed),
            time: 0.0,
            guard_trips: 0,
            cfg,
        };
        p.update_outputs();
        p.rest.copy_from_slice(&p.lengths);
        transpose_legs(&p.rest, &mut p.rest_t);
        for (k, &l) in p.lengths.iter().enumerate() {
            let (lo, hi) = p.limits(k);
            if !(lo..=hi).contains(&l) {
                return Err(SnakeError::InitialLegOutsideStroke {
                    leg: k + 1,
                    length: l,
                    min: lo,
                    max: hi,
                    a1: cfg.initial_coeffs[0],
                    a2: cfg.initial_coeffs[1],
                });
            }
        }
        Ok(p)
    }

    /// The configuration.
    pub fn config(&self) -> &SnakePlantConfig {
        &self.cfg
    }
    /// Number of modules n.
    pub fn modules(&self) -> usize {
        self.n
    }
    /// Number of legs 3n.
    pub fn legs(&self) -> usize {
        3 * self.n
    }
    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Substeps rejected as non-finite so far.
    pub fn guard_trips(&self) -> u64 {
        self.guard_trips
    }
    /// Stroke limits (min, max) of leg `k` (0-based, DESIGN.md order), m.
    pub fn limits(&self, k: usize) -> (f64, f64) {
        if k % 3 == 2 {
            self.diag_lim
        } else {
            self.side_lim
        }
    }
    /// Plate poses (x m, y m, θ rad), index 0 = the fixed base, 1..n the moving plates; planar base frame.
    pub fn plate_poses(&self) -> &[Pose] {
        &self.q
    }
    /// Plate rates (m/s, m/s, rad/s), same indexing (index 0 is always zero).
    pub fn plate_rates(&self) -> &[Pose] {
        &self.v
    }
    /// True leg lengths (m) at the current state, 3n entries in DESIGN.md order.
    pub fn leg_lengths(&self) -> &[f64] {
        &self.lengths
    }
    /// True leg length rates l̇ (m/s).
    pub fn leg_rates(&self) -> &[f64] {
        &self.rates
    }
    /// Actual (lagged) actuator forces f_a (N, positive in compression).
    pub fn actuator_forces(&self) -> &[f64] {
        &self.actuator
    }
    /// Rest lengths of the parallel springs (the initial leg lengths), m.
    pub fn rest_lengths(&self) -> &[f64] {
        &self.rest
    }

    /// Overwrite the moving plates' poses and rates (n entries each, plates 1..n). Rejects wrong lengths and
    /// non-finite values.
    pub fn set_state(&mut self, poses: &[Pose], rates: &[Pose]) -> Result<(), SnakeError> {
        for (field, s) in [("poses", poses), ("rates", rates)] {
            if s.len() != self.n {
                return Err(SnakeError::Length {
                    field,
                    got: s.len(),
                    expected: self.n,
                });
            }
            if let Some(index) = s.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
                return Err(SnakeError::NonFinite { field, index });
            }
        }
        self.q[1..].copy_from_slice(poses);
        self.v[1..].copy_from_slice(rates);
        for (sc, q) in self.sc.iter_mut().zip(&self.q) {
            *sc = sin_cos(q.z);
        }
        self.update_outputs();
        Ok(())
    }

    /// Set the actuator forces (N) and the held command to `forces` (3n entries, saturated) — a plant whose force
    /// loops have already settled.
    pub fn set_actuator_forces(&mut self, forces: &[f64]) -> Result<(), SnakeError> {
        self.hold_commands(forces)?;
        self.lag.iter_mut().for_each(|x| *x = 0.0);
        self.actuator.copy_from_slice(&self.cmd);
        Ok(())
    }

    fn hold_commands(&mut self, forces: &[f64]) -> Result<(), SnakeError> {
        if forces.len() != 3 * self.n {
            return Err(SnakeError::Length {
                field: "commanded_forces",
                got: forces.len(),
                expected: 3 * self.n,
            });
        }
        let lim = self.cfg.force_limit;
        for ((&c, cmd), lag) in forces.iter().zip(&mut self.cmd).zip(&mut self.lag) {
            if c.is_finite() {
                let actual = *cmd + *lag;
                *cmd = c.clamp(-lim, lim);
                *lag = actual - *cmd;
            }
        }
        Ok(())
    }

    /// Advance by `period` (s) holding `commanded_forces` (N, 3n entries, DESIGN.md leg order, positive in
    /// compression; zero-order hold, saturated to ±force_limit, non-finite entries keep the previous command) in
    /// ceil(period/step) equal RK4 substeps. No allocation.
    pub fn step(&mut self, period: f64, commanded_forces: &[f64]) -> Result<(), SnakeError> {
        check_range("period", period, 1e-9, 10.0)?;
        self.hold_commands(commanded_forces)?;
        // (− 1e-9: a period that is an exact multiple of the step up to rounding is not split once more)
        let subs = (period / self.cfg.step - 1e-9).ceil().max(1.0) as usize;
        let h = period / subs as f64;
        let tau = self.cfg.force_time_constant;
        let e = |c: f64| if tau > 0.0 { (-c * h / tau).exp() } else { 0.0 };
        let (e_half, e_one) = (e(0.5), e(1.0));
        if tau <= 0.0 {
            self.lag.iter_mut().for_each(|x| *x = 0.0);
        }
        transpose_legs(&self.cmd, &mut self.cmd_t);
        transpose_legs(&self.lag, &mut self.lag_t);
        for _ in 0..subs {
            self.rk4(h, e_half, e_one);
        }
        untranspose_legs(&self.lag_t, &mut self.lag);
        self.time += period;
        self.update_outputs();
        Ok(())
    }

    /// One RK4 substep of length h; `e_half`, `e_one` = e^(−h/2τ), e^(−h/τ) for the exact actuator lag (the lag
    /// residuals are decayed by e_one during the last stage). Each stage is one fused pass over the modules
    /// ([`fused_stage`]): the leg forces, each plate's acceleration as soon as both of its modules are done, and at
    /// once that plate's RK4 update — the stage states ping-pong between the `a` and `b` buffers and the substep's
    /// result is swapped into `q`, `v`, `sc` if finite.
    fn rk4(&mut self, h: f64, e_half: f64, e_one: f64) {
        let k = self.kernel();
        let (q0, v0, sc0) = (&self.q[..], &self.v[..], &self.sc[..]);
        let (cmd, rest) = (&self.cmd_t[..], &self.rest_t[..]);
        let (accq, accv, lag) = (&mut self.accq[..], &mut self.accv[..], &mut self.lag_t[..]);
        let soa = &mut self.soa;
        let base = StageIo {
            q0,
            v0,
            sc0,
            cmd,
            rest,
        };
        let (qa, va, sca) = (&mut self.qa, &mut self.va, &mut self.sca);
        let (qb, vb, scb) = (&mut self.qb, &mut self.vb, &mut self.scb);
        let third = 1.0 / 6.0;
        let two = 2.0 / 6.0;
        fused_stage(
            &k,
            &base,
            Stage::First,
            (q0, v0, sc0),
            (qa, va, sca),
            accq,
            accv,
            lag,
            &mut *soa,
            1.0,
            third,
            0.5 * h,
        );
        fused_stage(
            &k,
            &base,
            Stage::Mid,
            (qa, va, sca),
            (qb, vb, scb),
            accq,
            accv,
            lag,
            &mut *soa,
            e_half,
            two,
            0.5 * h,
        );
        fused_stage(
            &k,
            &base,
            Stage::Mid,
            (qb, vb, scb),
            (qa, va, sca),
            accq,
            accv,
            lag,
            &mut *soa,
            e_half,
            two,
            h,
        );
        let last = Stage::Last { h, decay: e_one };
        let finite = fused_stage(
            &k,
            &base,
            last,
            (qa, va, sca),
            (qb, vb, scb),
            accq,
            accv,
            lag,
            &mut *soa,
            e_one,
            third,
            h,
        );
        if finite {
            std::mem::swap(&mut self.q, &mut self.qb);
            std::mem::swap(&mut self.v, &mut self.vb);
            std::mem::swap(&mut self.sc, &mut self.scb);
        } else {
            self.v.iter_mut().for_each(|x| *x = Pose::zeros());
            self.guard_trips += 1;
        }
    }

    /// The per-substep constants of the force pass.
    fn kernel(&self) -> Kernel {
        Kernel {
            half: self.half,
            side: self.side_lim,
            diag: self.diag_lim,
            law: self.law,
            g: self.gravity,
            im: 1.0 / self.cfg.plate_mass,
            ij: 1.0 / self.cfg.plate_inertia,
            #[cfg(target_arch = "x86_64")]
            avx: std::arch::is_x86_feature_detected!("avx"),
            #[cfg(not(target_arch = "x86_64"))]
            avx: false,
        }
    }

    /// The Newton–Euler accelerations of every plate (one pass over the modules): a[0] = 0 (the base), a[i] =
    /// (ΣF/m + g, Σ r×F / J) for plates 1..n, actuator force = cmd + lag·lag_factor.
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    fn accelerations_into(
        q: &[Pose],
        v: &[Pose],
        sc: &[V2],
        cmd: &[f64],
        lag: &[f64],
        lag_factor: f64,
        rest: &[f64],
        half: f64,
        side: (f64, f64),
        diag: (f64, f64),
        law: &Law,
        g: V2,
        m: f64,
        j: f64,
        out: &mut [Pose],
    ) {
        let (im, ij) = (1.0 / m, 1.0 / j);
        let mut prev = verts_sc(&q[0], &v[0], sc[0], half);
        // wrench (Fx, Fy, M) accumulated on the current plate from its proximal module; plate i−1's output is
        // written once module i has added its share (iterators, so the hot loop has no bounds checks)
        let mut pending = Pose::zeros();
        let mut pending_r = prev.r;
        let (base, moving) = out.split_first_mut().expect("n + 1 ≥ 2 outputs");
        *base = Pose::zeros();
        let finish = |w: Pose| Pose::new(w.x * im + g.x, w.y * im + g.y, w.z * ij);
        let plates = q[1..].iter().zip(&v[1..]).zip(&sc[1..]);
        let legs = cmd
            .chunks_exact(3)
            .zip(lag.chunks_exact(3))
            .zip(rest.chunks_exact(3));
        let mut last: Option<&mut Pose> = None;
        for ((((qi, vi), sci), ((c, l), r)), slot) in plates.zip(legs).zip(moving.iter_mut()) {
            let cur = verts_sc(qi, vi, *sci, half);
            let f1 = leg(
                prev.a,
                cur.a,
                prev.va,
                cur.va,
                c[0] + l[0] * lag_factor,
                r[0],
                side,
                law,
            );
            let f2 = leg(
                prev.b,
                cur.b,
                prev.vb,
                cur.vb,
                c[1] + l[1] * lag_factor,
                r[1],
                side,
                law,
            );
            let f3 = leg(
                prev.b,
                cur.a,
                prev.vb,
                cur.va,
                c[2] + l[2] * lag_factor,
                r[2],
                diag,
                law,
            );
            // proximal plate i−1 (not the base): −f1 at A, −(f2 + f3) at B (offset −r)
            if let Some(p) = last.take() {
                let fb = f2 + f3;
                let fp = -(f1 + fb);
                let mp = -cross(&pending_r, &f1) + cross(&pending_r, &fb);
                *p = finish(pending + Pose::new(fp.x, fp.y, mp));
            }
            // distal plate i: f1 + f3 at A (offset r), f2 at B (offset −r)
            let fa_sum = f1 + f3;
            let ft = fa_sum + f2;
            pending = Pose::new(ft.x, ft.y, cross(&cur.r, &fa_sum) - cross(&cur.r, &f2));
            pending_r = cur.r;
            prev = cur;
            last = Some(slot);
        }
        if let Some(p) = last {
            *p = finish(pending);
        }
    }

    /// Plate accelerations (m/s², m/s², rad/s²) at the current state and actuator forces, index 0 = the base (0);
    /// the right-hand side the integrator uses. Written into `out` (n + 1 entries). No allocation.
    pub fn accelerations(&mut self, out: &mut [Pose]) -> Result<(), SnakeError> {
        if out.len() != self.n + 1 {
            return Err(SnakeError::Length {
                field: "out",
                got: out.len(),
                expected: self.n + 1,
            });
        }
        for (sc, q) in self.sc.iter_mut().zip(&self.q) {
            let (s, c) = q.z.sin_cos();
            *sc = V2::new(s, c);
        }
        Self::accelerations_into(
            &self.q,
            &self.v,
            &self.sc,
            &self.cmd,
            &self.lag,
            1.0,
            &self.rest,
            self.half,
            self.side_lim,
            self.diag_lim,
            &self.law,
            self.gravity,
            self.cfg.plate_mass,
            self.cfg.plate_inertia,
            out,
        );
        Ok(())
    }

    /// Recompute lengths, rates and actuator forces from the state.
    fn update_outputs(&mut self) {
        let mut prev = verts(&self.q[0], &self.v[0], self.half);
        for i in 1..=self.n {
            let cur = verts(&self.q[i], &self.v[i], self.half);
            let k = 3 * (i - 1);
            for (j, (p, q, vp, vq)) in [
                (prev.a, cur.a, prev.va, cur.va),
                (prev.b, cur.b, prev.vb, cur.vb),
                (prev.b, cur.a, prev.vb, cur.va),
            ]
            .into_iter()
            .enumerate()
            {
                let d = q - p;
                let l = d.norm();
                self.lengths[k + j] = l;
                self.rates[k + j] = d.dot(&(vq - vp)) / l;
            }
            prev = cur;
        }
        for ((a, c), l) in self.actuator.iter_mut().zip(&self.cmd).zip(&self.lag) {
            *a = c + l;
        }
    }

    /// Sample the sensors: lengths, rates and actuator forces with Gaussian noise (σ from the config, seeded
    /// SplitMix64), into the plant's own buffers. No allocation.
    pub fn measure(&mut self) -> SnakeMeasurement<'_> {
        let c = &self.cfg;
        for k in 0..3 * self.n {
            self.m_len[k] = self.lengths[k] + c.length_noise * self.rng.normal();
            self.m_rate[k] = self.rates[k] + c.rate_noise * self.rng.normal();
            self.m_force[k] = self.actuator[k] + c.force_noise * self.rng.normal();
        }
        SnakeMeasurement {
            lengths: &self.m_len,
            rates: &self.m_rate,
            forces: &self.m_force,
        }
    }

    /// Mechanical energy split of plates 1..n (J).
    pub fn energy(&self) -> SnakeEnergy {
        let (m, j) = (self.cfg.plate_mass, self.cfg.plate_inertia);
        let mut e = SnakeEnergy::default();
        for i in 1..=self.n {
            let (q, v) = (&self.q[i], &self.v[i]);
            e.kinetic += 0.5 * m * (v.x * v.x + v.y * v.y) + 0.5 * j * v.z * v.z;
            e.gravity -= m * (self.gravity.x * q.x + self.gravity.y * q.y);
        }
        for (k, &l) in self.lengths.iter().enumerate() {
            let d = l - self.rest[k];
            e.springs += 0.5 * self.law.spring * d * d;
            let (lo, hi) = self.limits(k);
            let pen = (lo - l).max(0.0) + (l - hi).max(0.0);
            e.stops += 0.5 * self.law.stop_k * pen * pen;
        }
        e
    }

    /// Linear momentum Σ m ẋ (kg·m/s) and angular momentum about the base origin Σ (x × m ẋ + J θ̇) (kg·m²/s) of
    /// plates 1..n.
    pub fn momentum(&self) -> (V2, f64) {
        let (m, j) = (self.cfg.plate_mass, self.cfg.plate_inertia);
        let mut p = V2::zeros();
        let mut l = 0.0;
        for i in 1..=self.n {
            let (q, v) = (&self.q[i], &self.v[i]);
            p += V2::new(v.x, v.y) * m;
            l += m * (q.x * v.y - q.y * v.x) + j * v.z;
        }
        (p, l)
    }
}

/// The snake's sensors, as [`crate::sim::Plant`] writes them (3n entries each, sized once).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SnakeReadout {
    /// Leg lengths (m) + noise.
    pub lengths: Vec<f64>,
    /// Leg length rates (m/s) + noise.
    pub rates: Vec<f64>,
    /// Actuator forces (N, positive in compression) + noise.
    pub forces: Vec<f64>,
}

impl SnakeReadout {
    /// Sized for `legs` legs.
    pub fn new(legs: usize) -> Self {
        SnakeReadout {
            lengths: vec![0.0; legs],
            rates: vec![0.0; legs],
            forces: vec![0.0; legs],
        }
    }
}

impl crate::sim::Plant for SnakePlant {
    type Command = [f64];
    type Measurement = SnakeReadout;
    fn update(
        &mut self,
        _t: f64,
        dt: f64,
        cmd: Option<&[f64]>,
        out: &mut SnakeReadout,
    ) -> Result<(), crate::sim::PlantError> {
        let r = if dt > 0.0 {
            let zero = std::mem::take(&mut self.zero_cmd);
            let r = self.step(dt, cmd.unwrap_or(&zero));
            self.zero_cmd = zero;
            r
        } else {
            Ok(())
        };
        let m = self.measure();
        out.lengths.copy_from_slice(m.lengths);
        out.rates.copy_from_slice(m.rates);
        out.forces.copy_from_slice(m.forces);
        r.map_err(|e| crate::sim::PlantError(e.to_string()))
    }
}
