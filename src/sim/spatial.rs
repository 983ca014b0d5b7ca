//! Fake hardware for the spatial continuum robot: n + 1 rigid plates (plate 0 = the fixed base) joined by n 6-6
//! Stewart-platform modules of force-controlled prismatic legs (6n legs), each moving plate integrated as a free
//! rigid body in SE(3). The 3-D counterpart of [`crate::sim::snake`]; written for clarity, not SIMD (n ≈ 20).
//!
//! # Geometry (paper 002 §2.3.2; DESIGN.md "Spatial conventions")
//! Plate i (0..n) has the pose g_i = (R_i, x_i) ∈ SE(3) (base frame, z up); its centre of mass is x_i, the
//! backbone point at s = i/n, and its body x axis is the backbone tangent. Module i (1..n) is the Stewart platform
//! of [`StewartConfig`] between plate i − 1 (base face) and plate i (top face): base joints
//! b_k = x_{i−1} + R_{i−1}(0, r_b cos φ_k, r_b sin φ_k), top joints t_k = x_i + R_i(0, r_t cos ψ_k, r_t sin ψ_k),
//! (φ_k, ψ_k) = [`StewartConfig::angles`]`(k)`, leg index 6(i − 1) + k, k = 0..5 (`leg_1..leg_6n` on the wire),
//! exactly the legs of [`StewartConfig::legs`] and of the cut-wrench projection in
//! [`crate::model::dynamics::spatial`]. The plate chain is the discrete counterpart of the continuum of paper 002
//! §2.3.2: its statics are those of [`crate::model::dynamics::helix::HelixDynamics::compute_newton_euler`]
//! (n point masses at g(k/n)) to rounding — the first unit test. The initial pose is the helix
//! [`Helix`] with `initial_coeffs` a = (ω1, ω2, ω3, ε) (unit length at ε = 0, s ∈ [0, 1] in metres), at rest, and
//! every leg's rest length is its initial length.
//!
//! # Dynamics
//! Each leg is a massless axial force element: d = t − b, l = |d|, u = d/l, l̇ = u·(v_t − v_b) (joint velocities
//! v + ω_world × (joint − x)), with the axial force (positive in compression: it pushes the faces apart)
//! `f = f_a(t) − c·l̇ + k_p·(l_rest − l) + f_stop(l, l̇)`, acting +f·u on the top plate at t and −f·u on the base
//! plate at b, where
//! - `f_a` is the actuator force, a first-order lag `ḟ_a = (f_cmd − f_a)/τ` of the saturated command
//!   (|f_cmd| ≤ `stewart.force_limit`), integrated exactly for the zero-order-held command:
//!   `f_a(t0 + s) = f_cmd + (f_a(t0) − f_cmd)·e^(−s/τ)` (τ = `force_time_constant`; 0 = ideal force source);
//! - `c` = `leg_damping`, passive viscous damping along the leg;
//! - `k_p` = `leg_stiffness`, an optional parallel spring about the initial length (default 0);
//! - `f_stop` the stroke end stops, one-sided Hunt–Crossley-clipped springs (push, never pull): below `l_min`,
//!   `max(0, k_s (l_min − l) − c_s l̇)`; above `l_max`, `−max(0, k_s (l − l_max) + c_s l̇)`, with
//!   l_min, l_max = `stroke_min`, `stroke_max` × the straight-backbone leg length (a = 0; all six legs of a module
//!   have the same one by the zig-zag's symmetry, [`SpatialPlantConfig::straight_leg_length`]).
//!
//! Each moving plate (mass m, body inertia J = diag(J_axial, J_t, J_t) about its centre) obeys the Newton–Euler
//! equations, translation in the base frame and rotation in the body frame:
//! `m ẍ = Σ F + m g`, `J ω̇ = τ − ω × (J ω)`, `τ = Rᵀ Σ (r × F)`, r = joint − x, with the orientation a unit
//! quaternion, `q̇ = ½ q ⊗ (0, ω)`, ω in the body frame. No constraint solver: the legs' forces are all there is.
//!
//! # Integrator and step
//! Classic RK4 on the plates' (x, q, v, ω) at a fixed substep h = period / ceil(period / `step`), the actuator
//! forces evaluated exactly at each stage time (so the lag is exact and RK4 keeps its fourth order). The stage
//! rotation is that of the normalised stage quaternion (a smooth extension of the vector field off the unit
//! sphere, whose flow from a unit quaternion is the true one) and every substep's quaternions are renormalised (a
//! projection, O(h⁵) per substep), so RK4 stays fourth order — checked by the energy test (error ratio ≥ 8 when
//! the step halves). Why RK4: as for the snake, the fast parts are linear-ish (damping, stops, geometric
//! stiffness), and RK4's stability region holds the left half-disc of radius 2.5 ([`RK4_STABLE_RADIUS`]).
//!
//! The step is checked at start-up ([`SpatialPlant::new`]) against the spectral radius of the chain linearised at
//! the initial pose, worst case over the forces: every end stop engaged (k_s, c_s added to every leg) and every leg
//! at ±`force_limit` ([`SpatialPlant::spectral_radius`]: central differences of the integrator's own right-hand
//! side, the eigenvalues of the 12n × 12n matrix), with a margin [`STEP_MARGIN`] = 1.25 for other poses:
//! `step ≤ 2.5 / (1.25 ρ)`. The defaults give ρ = 9.54e3 1/s at the straight pose (the largest of the poses tried:
//! there the 12 legs of a plate are most nearly parallel; 9.18e3 on the circle's start helix; without the stops
//! 7.02e3, all eigenvalues real to rounding — the leg damping dominates), so step ≤ 210 µs; the default 200 µs
//! (5 substeps, 20 force evaluations per 1 ms period) is inside it. `tests::the_linearised_radius_is_rk4s_stability_boundary`
//! checks the radius against the integrator: stable at 0.9×, unstable at 1.15× RK4's real-axis limit 2.785/ρ.
//!
//! [`SpatialPlantConfig::stability_bound`] is the configuration-independent alternative (Gershgorin on
//! the Gram matrix of the mass-normalised leg Jacobians): with the joint mobility μ = 1/m + r²/J_min
//! (r = max(r_b, r_t), J_min = min(J_axial, J_t)) and 12 legs on a plate (six per neighbouring module), a leg's row
//! sum is ≤ 2·12·μ, so the damping gives λ_c = 24 μ (c + c_s) and the stiffness
//! ω² = 24 μ (k_p + k_s + F_max/l_min) + 12 F_max r / J_min; the roots of s² + λ_c s + ω² obey
//! |s| ≤ (λ_c + √(λ_c² + 4ω²))/2 = 4.56e4 1/s for the defaults (h ≤ 54.9 µs): 4.8× the linearisation's
//! radius, because it aligns all 12 legs of a plate in every direction at once. It is the check beyond
//! [`LINEARISED_CHECK_MAX_MODULES`] modules.
//!
//! Cost: O(n) per force evaluation (one pass over the plates, one over the modules' six independent legs),
//! ≈ 36 ns per leg and evaluation, scalar: at n = 20 (120 legs) the 50 µs step of the Gershgorin bound (80
//! evaluations per 1 ms period) cost 344 µs per period (`cargo bench --bench spatial_sim`), the default 200 µs
//! step a quarter of that.
//!
//! # Outputs
//! Leg lengths (m), rates (m/s) and actuator forces (N) — the true values ([`SpatialPlant::leg_lengths`],
//! [`SpatialPlant::leg_rates`], [`SpatialPlant::actuator_forces`]) and the sensor readings with Gaussian noise
//! from a seeded SplitMix64 ([`SpatialPlant::measure`], deterministic for a seed) — and the plate frames
//! ([`SpatialPlant::plate_frames`]) and velocities ([`SpatialPlant::plate_velocities`]). Nothing allocates after
//! [`SpatialPlant::new`].
//!
//! Guards: non-finite commands keep the last finite command of that leg; a substep that produces a non-finite
//! state is rejected (state kept, velocities zeroed, counted in [`SpatialPlant::guard_trips`]).

use crate::math::{Mat3, Vec3};
use crate::model::backbone::helix::{Helix, HelixCoeffs};
use crate::model::backbone::spatial::SpatialFrame;
use crate::model::backbone::BackboneError;
use crate::model::dynamics::spatial::StewartConfig;
use crate::model::range::{check_range, RangeError};
use crate::sim::shoulder::SplitMix64;
use crate::sim::snake::RK4_STABLE_RADIUS;
use nalgebra::{Quaternion, Rotation3, UnitQuaternion};
use thiserror::Error;

/// Legs per module.
pub const LEGS_PER_MODULE: usize = 6;

/// Margin of the start-up step check over the linearised spectral radius at the initial pose
/// ([`SpatialPlant::max_stable_step`]): other poses change the legs' directions, hence the chain's eigenvalues.
pub const STEP_MARGIN: f64 = 1.25;

/// Largest n whose start-up step check linearises the chain (beyond: the Gershgorin bound).
pub const LINEARISED_CHECK_MAX_MODULES: usize = 64;

/// Legs acting on one moving plate (its proximal and distal modules), in the stability bound.
pub const LEGS_PER_PLATE: usize = 2 * LEGS_PER_MODULE;

/// Errors of the spatial plant; each names the field, value and allowed range.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SpatialPlantError {
    /// A configuration value or input is outside its range (or not finite).
    #[error("{0}")]
    Range(#[from] RangeError),
    /// `stroke_min` must be below `stroke_max`.
    #[error("`spatial.stroke_min` = {min} must be < `spatial.stroke_max` = {max}")]
    StrokeOrder {
        /// stroke_min.
        min: f64,
        /// stroke_max.
        max: f64,
    },
    /// The principal inertias violate the rigid-body triangle inequality J_axial ≤ 2 J_t.
    #[error(
        "`spatial.plate_inertia` = [{axial}, {transverse}] kg·m² is not a rigid body: the axial inertia must be \
         in (0, 2 × transverse]"
    )]
    Inertia {
        /// J_axial (kg·m²).
        axial: f64,
        /// J_t (kg·m²).
        transverse: f64,
    },
    /// The integration step is outside RK4's stability region for these parameters.
    #[error(
        "`spatial.step` = {step} s is outside [1e-7, {max}] s: RK4 needs step·|s| ≤ {radius} and the fastest \
         eigenvalue of the plate chain is |s| ≈ {bound:.4e} 1/s (spectral radius of the linearised chain at the \
         initial pose with every end stop engaged and every leg at ±force_limit, × 1.25 for other poses; from \
         plate_mass, plate_inertia, stewart radii and force_limit, leg_damping, leg_stiffness, stop_stiffness, \
         stop_damping)"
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
        "initial pose `spatial.initial_coeffs` = {coeffs:?}: leg_{leg} length {length} m is outside its stroke \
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
        /// The helix coefficients (ω1, ω2, ω3, ε).
        coeffs: [f64; 4],
    },
    /// The initial backbone is invalid.
    #[error("initial pose `spatial.initial_coeffs`: {0}")]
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
    /// A value passed in is not finite (or a zero quaternion).
    #[error("`{field}[{index}]` is not finite (or is a zero quaternion)")]
    NonFinite {
        /// Which argument.
        field: &'static str,
        /// Index of the first bad entry.
        index: usize,
    },
}

/// Spatial plant parameters (SI units, base frame z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialPlantConfig {
    /// Number of Stewart modules n (1..=10000); n moving plates and 6n legs. Module length 1/n m (ε = 0).
    pub modules: usize,
    /// Mass m of each moving plate (kg), centre of mass at the backbone point.
    pub plate_mass: f64,
    /// Body principal inertias [J_axial (about the tangent, body x), J_t (body y and z)] about the centre (kg·m²).
    pub plate_inertia: [f64; 2],
    /// Module geometry (joint radii and angles, paper 002 §2.3.2); `force_limit` is the actuators' capability:
    /// commands are clipped to ±force_limit (N). `min_conditioning` is not used by the plant.
    pub stewart: StewartConfig,
    /// Gravity g (m/s²), base frame.
    pub gravity: [f64; 3],
    /// Actuator force-loop time constant τ (s); 0 = ideal force source.
    pub force_time_constant: f64,
    /// Passive viscous damping c along each leg (N·s/m).
    pub leg_damping: f64,
    /// Passive parallel spring k_p of each leg about its initial length (N/m); 0 = none.
    pub leg_stiffness: f64,
    /// Stroke minimum as a fraction of the straight-backbone leg length.
    pub stroke_min: f64,
    /// Stroke maximum as a fraction of the straight-backbone leg length.
    pub stroke_max: f64,
    /// End-stop stiffness k_s (N/m).
    pub stop_stiffness: f64,
    /// End-stop damping c_s (N·s/m), active only while in contact.
    pub stop_damping: f64,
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
    /// Initial helix coefficients [ω1, ω2, ω3 (rad per unit s, body frame), ε (stretch − 1)], at rest.
    pub initial_coeffs: [f64; 4],
}

impl Default for SpatialPlantConfig {
    /// n = 20 modules on the 1 m backbone (50 mm modules); 50 g plates, each a thin disc of radius 85 mm (it
    /// carries the 80 mm joint circle): J_axial = m R²/2 = 1.81e-4, J_t = m R²/4 = 9.03e-5 kg·m²; Stewart r_b =
    /// r_t = 80 mm (with 40 mm circles the loaded cantilever under PD kp = 2000 N/m buckles: the compressed legs'
    /// geometric softening f/l beats the PD stiffness of the chain's soft mode; leg forces ∝ 1/r, stiffness ∝ r²), β_b = β_t = 15°, ±1000 N; gravity (0, 0, −9.81) (cantilevered along +x, z up); τ = 2 ms;
    /// c = 15 N·s/m (delay-free damping: with 5 N·s/m — the snake's c/m — the loop under PD kp 2000, kd 5 lost
    /// control with 4 periods of transport delay; with 15 and kd 15 it keeps its tracking up to 6); no parallel
    /// spring; stroke 0.5..1.8 × straight; k_s = 5e3 N/m, c_s = 5 N·s/m (the snake's scaled by mass: the same stop
    /// frequencies); σ = 1 µm / 0.1 mm/s / 0.01 N; seed 1; 0.2 ms RK4 substep (start-up check: ≤ 210 µs, module docs);
    /// straight initial pose.
    fn default() -> Self {
        let (m, radius) = (0.05, 0.085);
        Self {
            modules: 20,
            plate_mass: m,
            plate_inertia: [m * radius * radius / 2.0, m * radius * radius / 4.0],
            stewart: StewartConfig {
                base_radius: 0.08,
                top_radius: 0.08,
                base_half_angle: 15f64.to_radians(),
                top_half_angle: 15f64.to_radians(),
                force_limit: 1000.0,
                min_conditioning: 1e-8,
            },
            gravity: [0.0, 0.0, -9.81],
            force_time_constant: 2e-3,
            leg_damping: 15.0,
            leg_stiffness: 0.0,
            stroke_min: 0.5,
            stroke_max: 1.8,
            stop_stiffness: 5e3,
            stop_damping: 5.0,
            length_noise: 1e-6,
            rate_noise: 1e-4,
            force_noise: 0.01,
            seed: 1,
            step: 2e-4,
            initial_coeffs: [0.0; 4],
        }
    }
}

/// (y, z) body-frame offsets of the six base joints and the six top joints of a module (m).
fn joint_offsets(s: &StewartConfig) -> ([[f64; 2]; 6], [[f64; 2]; 6]) {
    let mut base = [[0.0; 2]; 6];
    let mut top = [[0.0; 2]; 6];
    for k in 0..LEGS_PER_MODULE {
        let (phi, psi) = s.angles(k);
        base[k] = [s.base_radius * phi.cos(), s.base_radius * phi.sin()];
        top[k] = [s.top_radius * psi.cos(), s.top_radius * psi.sin()];
    }
    (base, top)
}

impl SpatialPlantConfig {
    /// Length (m) of every leg on the straight backbone a = 0 (module length 1/n): the leg length of
    /// [`StewartConfig::legs`] between the identity and g(1/n) = (I, (1/n, 0, 0)).
    pub fn straight_leg_length(&self) -> f64 {
        let top = SpatialFrame {
            rotation: Mat3::identity(),
            position: Vec3::new(1.0 / self.modules.max(1) as f64, 0.0, 0.0),
        };
        self.stewart.legs(&SpatialFrame::identity(), &top)[0]
            .0
            .norm()
    }

    /// A configuration-independent bound on the fastest eigenvalue |s| (1/s) of the linearised plate chain
    /// (Gershgorin, module docs): RK4 is stable for `step ≤ RK4_STABLE_RADIUS / stability_bound()` in every pose
    /// and at every force — and 4.8× more conservative than the linearisation the start-up check uses
    /// ([`SpatialPlant::spectral_radius`]).
    pub fn stability_bound(&self) -> f64 {
        let r = self.stewart.base_radius.max(self.stewart.top_radius);
        let j_min = self.plate_inertia[0].min(self.plate_inertia[1]);
        let mu = 1.0 / self.plate_mass + r * r / j_min;
        let l_min = (self.stroke_min * self.straight_leg_length()).max(1e-12);
        let legs = LEGS_PER_PLATE as f64;
        let f_max = self.stewart.force_limit;
        let lc = 2.0 * legs * mu * (self.leg_damping + self.stop_damping);
        let w2 = 2.0 * legs * mu * (self.leg_stiffness + self.stop_stiffness + f_max / l_min)
            + legs * f_max * r / j_min;
        0.5 * (lc + (lc * lc + 4.0 * w2).sqrt())
    }

    /// The step every pose and force is stable at, `RK4_STABLE_RADIUS / stability_bound()` (s).
    pub fn conservative_stable_step(&self) -> f64 {
        RK4_STABLE_RADIUS / self.stability_bound()
    }

    /// Validate every field (names the field, value and allowed range on error), then the step's stability.
    pub fn validate(&self) -> Result<(), SpatialPlantError> {
        let third = std::f64::consts::FRAC_PI_3;
        check_range("spatial.modules", self.modules as f64, 1.0, 10000.0)?;
        check_range("spatial.plate_mass", self.plate_mass, 1e-6, 1e4)?;
        check_range(
            "spatial.plate_inertia[0]",
            self.plate_inertia[0],
            1e-12,
            1e4,
        )?;
        check_range(
            "spatial.plate_inertia[1]",
            self.plate_inertia[1],
            1e-12,
            1e4,
        )?;
        let [axial, transverse] = self.plate_inertia;
        if axial > 2.0 * transverse * (1.0 + 1e-12) {
            return Err(SpatialPlantError::Inertia { axial, transverse });
        }
        let s = &self.stewart;
        check_range("spatial.stewart.base_radius", s.base_radius, 1e-5, 100.0)?;
        check_range("spatial.stewart.top_radius", s.top_radius, 1e-5, 100.0)?;
        // (0, π/3) open: a joint pair must not merge nor meet its neighbour
        check_range(
            "spatial.stewart.base_half_angle",
            s.base_half_angle,
            1e-6,
            third - 1e-6,
        )?;
        check_range(
            "spatial.stewart.top_half_angle",
            s.top_half_angle,
            1e-6,
            third - 1e-6,
        )?;
        check_range("spatial.stewart.force_limit", s.force_limit, 1e-9, 1e7)?;
        check_range(
            "spatial.stewart.min_conditioning",
            s.min_conditioning,
            1e-300,
            1.0 - 1e-12,
        )?;
        for (field, g) in [
            ("spatial.gravity[0]", self.gravity[0]),
            ("spatial.gravity[1]", self.gravity[1]),
            ("spatial.gravity[2]", self.gravity[2]),
        ] {
            check_range(field, g, -100.0, 100.0)?;
        }
        check_range(
            "spatial.force_time_constant",
            self.force_time_constant,
            0.0,
            10.0,
        )?;
        check_range("spatial.leg_damping", self.leg_damping, 0.0, 1e6)?;
        check_range("spatial.leg_stiffness", self.leg_stiffness, 0.0, 1e9)?;
        check_range("spatial.stroke_min", self.stroke_min, 0.01, 1.0)?;
        check_range("spatial.stroke_max", self.stroke_max, 1.0, 100.0)?;
        if self.stroke_min >= self.stroke_max {
            return Err(SpatialPlantError::StrokeOrder {
                min: self.stroke_min,
                max: self.stroke_max,
            });
        }
        check_range("spatial.stop_stiffness", self.stop_stiffness, 0.0, 1e9)?;
        check_range("spatial.stop_damping", self.stop_damping, 0.0, 1e6)?;
        check_range("spatial.length_noise", self.length_noise, 0.0, 1.0)?;
        check_range("spatial.rate_noise", self.rate_noise, 0.0, 100.0)?;
        check_range("spatial.force_noise", self.force_noise, 0.0, 1e5)?;
        for (field, w) in [
            ("spatial.initial_coeffs[0]", self.initial_coeffs[0]),
            ("spatial.initial_coeffs[1]", self.initial_coeffs[1]),
            ("spatial.initial_coeffs[2]", self.initial_coeffs[2]),
        ] {
            check_range(field, w, -100.0, 100.0)?;
        }
        check_range(
            "spatial.initial_coeffs[3]",
            self.initial_coeffs[3],
            -0.9,
            9.0,
        )?;
        // (the step's stability needs the geometry: checked by `SpatialPlant::new`)
        if !(self.step.is_finite() && self.step >= 1e-7 && self.step <= 1e-2) {
            return Err(SpatialPlantError::UnstableStep {
                step: self.step,
                max: 1e-2,
                bound: f64::NAN,
                radius: RK4_STABLE_RADIUS,
            });
        }
        Ok(())
    }
}

/// One moving plate's state: pose and velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlateState {
    /// Centre x (m, base frame).
    pub position: Vec3,
    /// Orientation R (body → base frame) as a unit quaternion.
    pub orientation: UnitQuaternion<f64>,
    /// ẋ (m/s, base frame).
    pub velocity: Vec3,
    /// ω (rad/s, body frame).
    pub angular_velocity: Vec3,
}

/// A plate's velocity: ẋ (m/s, base frame) and ω (rad/s, body frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlateVelocity {
    /// ẋ (m/s, base frame).
    pub linear: Vec3,
    /// ω (rad/s, body frame).
    pub angular: Vec3,
}

/// A plate's acceleration: ẍ (m/s², base frame) and ω̇ (rad/s², body frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlateAcceleration {
    /// ẍ (m/s², base frame).
    pub linear: Vec3,
    /// ω̇ (rad/s², body frame).
    pub angular: Vec3,
}

/// Sensor readings of one sample (slices of 6n entries, DESIGN.md leg order), borrowed from the plant.
#[derive(Debug, Clone, Copy)]
pub struct SpatialMeasurement<'a> {
    /// Leg lengths (m) + noise.
    pub lengths: &'a [f64],
    /// Leg length rates (m/s) + noise.
    pub rates: &'a [f64],
    /// Actuator forces (N, positive in compression) + noise.
    pub forces: &'a [f64],
}

/// Energy split (J) of the mechanical system (plates 1..n).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpatialEnergy {
    /// Σ ½ m |ẋ|² + ½ ωᵀ J ω.
    pub kinetic: f64,
    /// −Σ m g·x (zero at the base).
    pub gravity: f64,
    /// Σ ½ k_p (l − l_rest)² of the parallel springs.
    pub springs: f64,
    /// Σ ½ k_s δ² of engaged end stops.
    pub stops: f64,
}

impl SpatialEnergy {
    /// Total mechanical energy.
    pub fn total(&self) -> f64 {
        self.kinetic + self.gravity + self.springs + self.stops
    }
}

/// The integrator's state of one plate (x, q, v, ω) — or its time derivative (ẋ, q̇, v̇, ω̇), same shape.
/// Stage quaternions need not be unit.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Body {
    x: Vec3,
    q: Quaternion<f64>,
    v: Vec3,
    w: Vec3,
}

impl Body {
    fn rest(x: Vec3, q: Quaternion<f64>) -> Self {
        Self {
            x,
            q,
            v: Vec3::zeros(),
            w: Vec3::zeros(),
        }
    }

    fn zero() -> Self {
        Self::rest(Vec3::zeros(), Quaternion::new(0.0, 0.0, 0.0, 0.0))
    }

    /// self + c·d.
    #[inline(always)]
    fn add_scaled(&self, d: &Body, c: f64) -> Body {
        Body {
            x: self.x + d.x * c,
            q: self.q + d.q * c,
            v: self.v + d.v * c,
            w: self.w + d.w * c,
        }
    }

    fn is_finite(&self) -> bool {
        self.x
            .iter()
            .chain(self.q.coords.iter())
            .chain(self.v.iter())
            .chain(self.w.iter())
            .all(|x| x.is_finite())
    }
}

/// Rotation matrix of the normalised quaternion q.
#[inline(always)]
fn rotation(q: &Quaternion<f64>) -> Mat3 {
    UnitQuaternion::new_normalize(*q)
        .to_rotation_matrix()
        .into_inner()
}

/// R·(0, y, z): a joint's offset from the plate centre in the base frame.
#[inline(always)]
fn arm(r: &Mat3, p: &[f64; 2]) -> Vec3 {
    r.column(1) * p[0] + r.column(2) * p[1]
}

/// Constants of the leg force law.
#[derive(Debug, Clone, Copy)]
struct Law {
    damping: f64,
    spring: f64,
    stop_k: f64,
    stop_c: f64,
    /// Stroke limits (m), the same for every leg.
    lo: f64,
    hi: f64,
}

impl Law {
    /// Axial force (N, positive in compression) of a leg of length `l` and rate `ld` with actuator force `fa`.
    #[inline(always)]
    fn force(&self, l: f64, ld: f64, fa: f64, rest: f64) -> f64 {
        let mut f = fa - self.damping * ld + self.spring * (rest - l);
        if l < self.lo {
            f += (self.stop_k * (self.lo - l) - self.stop_c * ld).max(0.0);
        } else if l > self.hi {
            f -= (self.stop_k * (l - self.hi) + self.stop_c * ld).max(0.0);
        }
        f
    }
}

/// Everything a force evaluation reads that does not change during a step.
#[derive(Debug, Clone, Copy)]
struct Model {
    /// (y, z) body offsets of the base joints (on plate i − 1) and the top joints (on plate i) of a module.
    base: [[f64; 2]; 6],
    top: [[f64; 2]; 6],
    law: Law,
    mass: f64,
    /// Body inertia diagonal (J_axial, J_t, J_t).
    inertia: Vec3,
    gravity: Vec3,
}

/// One leg's kinematics: d = t − b, its rate, the joint arms r_b = b − x_{i−1}, r_t = t − x_i (base frame).
#[derive(Debug, Clone, Copy)]
struct LegKin {
    d: Vec3,
    dv: Vec3,
    rb: Vec3,
    rt: Vec3,
}

/// Per-evaluation scratch: each plate's rotation matrix, its angular velocity in the base frame, and the total
/// force and moment about its centre (base frame) of its legs.
#[derive(Debug, Clone)]
struct Scratch {
    rot: Vec<Mat3>,
    omega: Vec<Vec3>,
    force: Vec<Vec3>,
    torque: Vec<Vec3>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        Self {
            rot: vec![Mat3::identity(); n + 1],
            omega: vec![Vec3::zeros(); n + 1],
            force: vec![Vec3::zeros(); n + 1],
            torque: vec![Vec3::zeros(); n + 1],
        }
    }

    /// Rotations and base-frame angular velocities of every plate of `y`.
    fn kinematics(&mut self, y: &[Body]) {
        for ((r, o), b) in self.rot.iter_mut().zip(&mut self.omega).zip(y) {
            *r = rotation(&b.q);
            *o = *r * b.w;
        }
    }
}

impl Model {
    /// Leg k of module i (1..n) from the plate states `y` and the rotations in `s` ([`Scratch::kinematics`]).
    #[inline(always)]
    fn leg(&self, y: &[Body], s: &Scratch, i: usize, k: usize) -> LegKin {
        let (p, q) = (&y[i - 1], &y[i]);
        let rb = arm(&s.rot[i - 1], &self.base[k]);
        let rt = arm(&s.rot[i], &self.top[k]);
        LegKin {
            d: (q.x + rt) - (p.x + rb),
            dv: (q.v + s.omega[i].cross(&rt)) - (p.v + s.omega[i - 1].cross(&rb)),
            rb,
            rt,
        }
    }

    /// The time derivative of every plate's state (module docs: leg forces, then Newton–Euler per plate) into
    /// `out` (n + 1 entries, `out[0]` = 0: the base is fixed), the actuator force of leg j being
    /// cmd[j] + lag[j]·lag_factor. No allocation.
    #[allow(clippy::too_many_arguments)]
    fn derivatives(
        &self,
        y: &[Body],
        cmd: &[f64],
        lag: &[f64],
        lag_factor: f64,
        rest: &[f64],
        s: &mut Scratch,
        out: &mut [Body],
    ) {
        let n = y.len() - 1;
        s.kinematics(y);
        s.force[0] = Vec3::zeros();
        s.torque[0] = Vec3::zeros();
        for i in 1..=n {
            // the module's six legs are independent: their square roots and divisions overlap
            // (every leg pushes +f·u on the top plate and −f·u on the base plate: one force sum, two moments)
            let (mut sum, mut tb, mut tt) = (Vec3::zeros(), Vec3::zeros(), Vec3::zeros());
            for k in 0..LEGS_PER_MODULE {
                let j = LEGS_PER_MODULE * (i - 1) + k;
                let leg = self.leg(y, s, i, k);
                let l = leg.d.norm();
                let u = leg.d * (1.0 / l);
                let f = self
                    .law
                    .force(l, u.dot(&leg.dv), cmd[j] + lag[j] * lag_factor, rest[j]);
                let fv = u * f;
                sum += fv;
                tt += leg.rt.cross(&fv);
                tb += leg.rb.cross(&fv);
            }
            s.force[i - 1] -= sum;
            s.torque[i - 1] -= tb;
            s.force[i] = sum;
            s.torque[i] = tt;
        }
        out[0] = Body::zero();
        let inv_m = 1.0 / self.mass;
        for i in 1..=n {
            let b = &y[i];
            let tau = s.rot[i].transpose() * s.torque[i];
            let jw = self.inertia.component_mul(&b.w);
            out[i] = Body {
                x: b.v,
                q: b.q * Quaternion::from_imag(b.w) * 0.5,
                v: s.force[i] * inv_m + self.gravity,
                w: (tau - b.w.cross(&jw)).component_div(&self.inertia),
            };
        }
    }
}

/// The simulated spatial continuum robot. Deterministic for a seed; no allocation after [`SpatialPlant::new`].
#[derive(Debug, Clone)]
pub struct SpatialPlant {
    cfg: SpatialPlantConfig,
    n: usize,
    model: Model,
    /// Plate states, index 0 = the fixed base (identity, at rest).
    y: Vec<Body>,
    /// RK4 stage state, current stage derivative, weighted sum of the stage derivatives.
    ys: Vec<Body>,
    k: Vec<Body>,
    acc: Vec<Body>,
    scratch: Scratch,
    /// Held (saturated) commands f_cmd and lag residual f_a − f_cmd per leg.
    cmd: Vec<f64>,
    lag: Vec<f64>,
    rest: Vec<f64>,
    frames: Vec<SpatialFrame>,
    velocities: Vec<PlateVelocity>,
    lengths: Vec<f64>,
    rates: Vec<f64>,
    actuator: Vec<f64>,
    m_len: Vec<f64>,
    m_rate: Vec<f64>,
    m_force: Vec<f64>,
    /// The zero command (6n zeros): passive legs.
    zero_cmd: Vec<f64>,
    rng: SplitMix64,
    time: f64,
    guard_trips: u64,
}

impl SpatialPlant {
    /// Build the plant at rest on the initial helix (`initial_coeffs`), actuator forces 0, rest lengths = the
    /// initial leg lengths.
    pub fn new(cfg: SpatialPlantConfig) -> Result<Self, SpatialPlantError> {
        cfg.validate()?;
        let n = cfg.modules;
        let legs = LEGS_PER_MODULE * n;
        let a = HelixCoeffs::from(cfg.initial_coeffs);
        Helix.validate(&a)?;
        let mut frames = vec![SpatialFrame::identity(); n + 1];
        Helix.module_frames(&a, &mut frames)?;
        let y: Vec<Body> = frames
            .iter()
            .map(|f| {
                let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                    f.rotation,
                ));
                Body::rest(f.position, q.into_inner())
            })
            .collect();
        let straight = cfg.straight_leg_length();
        let (base, top) = joint_offsets(&cfg.stewart);
        let model = Model {
            base,
            top,
            law: Law {
                damping: cfg.leg_damping,
                spring: cfg.leg_stiffness,
                stop_k: cfg.stop_stiffness,
                stop_c: cfg.stop_damping,
                lo: cfg.stroke_min * straight,
                hi: cfg.stroke_max * straight,
            },
            mass: cfg.plate_mass,
            inertia: Vec3::new(
                cfg.plate_inertia[0],
                cfg.plate_inertia[1],
                cfg.plate_inertia[1],
            ),
            gravity: Vec3::from(cfg.gravity),
        };
        let mut p = Self {
            cfg,
            n,
            model,
            ys: y.clone(),
            k: vec![Body::zero(); n + 1],
            acc: vec![Body::zero(); n + 1],
            y,
            scratch: Scratch::new(n),
            cmd: vec![0.0; legs],
            lag: vec![0.0; legs],
            rest: vec![0.0; legs],
            frames,
            velocities: vec![PlateVelocity::default(); n + 1],
            lengths: vec![0.0; legs],
            rates: vec![0.0; legs],
            actuator: vec![0.0; legs],
            m_len: vec![0.0; legs],
            m_rate: vec![0.0; legs],
            m_force: vec![0.0; legs],
            zero_cmd: vec![0.0; legs],
            rng: SplitMix64::new(cfg.seed),
            time: 0.0,
            guard_trips: 0,
        };
        p.update_outputs();
        p.rest.copy_from_slice(&p.lengths);
        let max = p.max_stable_step();
        if cfg.step > max {
            return Err(SpatialPlantError::UnstableStep {
                step: cfg.step,
                max,
                bound: RK4_STABLE_RADIUS / max,
                radius: RK4_STABLE_RADIUS,
            });
        }
        for (k, &l) in p.lengths.iter().enumerate() {
            let (lo, hi) = p.limits(k);
            if !(lo..=hi).contains(&l) {
                return Err(SpatialPlantError::InitialLegOutsideStroke {
                    leg: k + 1,
                    length: l,
                    min: lo,
                    max: hi,
                    coeffs: cfg.initial_coeffs,
                });
            }
        }
        Ok(p)
    }

    /// The configuration.
    pub fn config(&self) -> &SpatialPlantConfig {
        &self.cfg
    }

    /// The spectral radius (1/s) of the plate chain linearised at the current state, worst case over the
    /// forces: every end stop engaged (k_s, c_s added to every leg's spring and damper) and every leg at
    /// +`force_limit` and at −`force_limit` (the larger radius; the legs' geometric stiffness f/l and the arms'
    /// f·r). Central differences (δ = 1e-7) of the integrator's own right-hand side in (δx, δθ, δv, δω) of every
    /// moving plate, then the eigenvalues of the 12n × 12n matrix. Allocates: a start-up check, not for a loop.
    pub fn spectral_radius(&self) -> f64 {
        let mut p = self.clone();
        p.model.law.damping += p.model.law.stop_c;
        p.model.law.spring += p.model.law.stop_k;
        p.lag.iter_mut().for_each(|l| *l = 0.0);
        let lim = p.cfg.stewart.force_limit;
        [lim, -lim]
            .into_iter()
            .map(|f| {
                p.cmd.iter_mut().for_each(|c| *c = f);
                p.linearisation()
                    .complex_eigenvalues()
                    .iter()
                    .map(|z| z.norm())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max)
    }

    /// The largest RK4 substep (s) the start-up check accepts:
    /// `RK4_STABLE_RADIUS / (STEP_MARGIN · spectral_radius())` at the current state.
    /// Beyond [`LINEARISED_CHECK_MAX_MODULES`] modules (a dense 12n × 12n eigenproblem) it is the
    /// configuration-independent [`SpatialPlantConfig::conservative_stable_step`].
    pub fn max_stable_step(&self) -> f64 {
        if self.n > LINEARISED_CHECK_MAX_MODULES {
            return self.cfg.conservative_stable_step();
        }
        RK4_STABLE_RADIUS / (STEP_MARGIN * self.spectral_radius())
    }

    /// ∂(ẋ, θ̇, v̇, ω̇)/∂(x, θ, v, ω) of the moving plates at the current state and held forces (θ a body-frame
    /// rotation vector: q ← q ⊗ exp(θ/2)), by central differences of [`Model::derivatives`].
    fn linearisation(&mut self) -> nalgebra::DMatrix<f64> {
        let n = self.n;
        let dim = 12 * n;
        let mut a = nalgebra::DMatrix::<f64>::zeros(dim, dim);
        let mut out = [vec![Body::zero(); n + 1], vec![Body::zero(); n + 1]];
        let y0 = self.y.clone();
        let h = 1e-7;
        for col in 0..dim {
            let (plate, comp) = (col / 12 + 1, col % 12);
            for (side, sgn) in [1.0, -1.0].into_iter().enumerate() {
                let mut y = y0.clone();
                let (b, d) = (&mut y[plate], sgn * h);
                match comp {
                    0..=2 => b.x[comp] += d,
                    3..=5 => {
                        let mut e = Vec3::zeros();
                        e[comp - 3] = d;
                        b.q *= UnitQuaternion::from_scaled_axis(e).into_inner();
                    }
                    6..=8 => b.v[comp - 6] += d,
                    _ => b.w[comp - 9] += d,
                }
                self.model.derivatives(
                    &y,
                    &self.cmd,
                    &self.lag,
                    1.0,
                    &self.rest,
                    &mut self.scratch,
                    &mut out[side],
                );
            }
            if comp >= 6 {
                // ẋ = v, θ̇ = ω (body)
                a[(12 * (plate - 1) + comp - 6, col)] = 1.0;
            }
            for (row, (fp, fm)) in out[0][1..].iter().zip(&out[1][1..]).enumerate() {
                let r0 = 12 * row;
                for j in 0..3 {
                    a[(r0 + 6 + j, col)] = (fp.v[j] - fm.v[j]) / (2.0 * h);
                    a[(r0 + 9 + j, col)] = (fp.w[j] - fm.w[j]) / (2.0 * h);
                }
            }
        }
        a
    }
    /// Number of modules n.
    pub fn modules(&self) -> usize {
        self.n
    }
    /// Number of legs 6n.
    pub fn legs(&self) -> usize {
        LEGS_PER_MODULE * self.n
    }
    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Substeps rejected as non-finite so far.
    pub fn guard_trips(&self) -> u64 {
        self.guard_trips
    }
    /// Stroke limits (min, max) of leg `k` (0-based, DESIGN.md order), m: the same for every leg.
    pub fn limits(&self, _k: usize) -> (f64, f64) {
        (self.model.law.lo, self.model.law.hi)
    }
    /// Plate frames g_i = (R_i, x_i) (base frame), index 0 = the fixed base, 1..n the moving plates (n + 1).
    pub fn plate_frames(&self) -> &[SpatialFrame] {
        &self.frames
    }
    /// Plate velocities (ẋ base frame m/s, ω body frame rad/s), same indexing (index 0 is always zero).
    pub fn plate_velocities(&self) -> &[PlateVelocity] {
        &self.velocities
    }
    /// The full state of plate `i` (0..=n; 0 is the base).
    pub fn plate_state(&self, i: usize) -> PlateState {
        let b = &self.y[i];
        PlateState {
            position: b.x,
            orientation: UnitQuaternion::new_unchecked(b.q),
            velocity: b.v,
            angular_velocity: b.w,
        }
    }
    /// True leg lengths (m) at the current state, 6n entries in DESIGN.md order (6(i − 1) + k).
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

    /// Overwrite the moving plates' states (n entries, plates 1..n; orientations are renormalised). Rejects a
    /// wrong length and non-finite values (or a zero quaternion).
    pub fn set_state(&mut self, states: &[PlateState]) -> Result<(), SpatialPlantError> {
        if states.len() != self.n {
            return Err(SpatialPlantError::Length {
                field: "states",
                got: states.len(),
                expected: self.n,
            });
        }
        for (index, s) in states.iter().enumerate() {
            let q = s.orientation.into_inner();
            let b = Body {
                x: s.position,
                q,
                v: s.velocity,
                w: s.angular_velocity,
            };
            if !b.is_finite() || q.norm() == 0.0 {
                return Err(SpatialPlantError::NonFinite {
                    field: "states",
                    index,
                });
            }
        }
        for (b, s) in self.y[1..].iter_mut().zip(states) {
            *b = Body {
                x: s.position,
                q: s.orientation.into_inner().normalize(),
                v: s.velocity,
                w: s.angular_velocity,
            };
        }
        self.update_outputs();
        Ok(())
    }

    /// Set the actuator forces (N) and the held command to `forces` (6n entries, saturated; non-finite entries
    /// keep the previous command) — a plant whose force loops have already settled.
    pub fn set_actuator_forces(&mut self, forces: &[f64]) -> Result<(), SpatialPlantError> {
        self.hold_commands(forces)?;
        self.lag.iter_mut().for_each(|x| *x = 0.0);
        self.actuator.copy_from_slice(&self.cmd);
        Ok(())
    }

    fn hold_commands(&mut self, forces: &[f64]) -> Result<(), SpatialPlantError> {
        if forces.len() != self.legs() {
            return Err(SpatialPlantError::Length {
                field: "commanded_forces",
                got: forces.len(),
                expected: self.legs(),
            });
        }
        let lim = self.cfg.stewart.force_limit;
        for ((&c, cmd), lag) in forces.iter().zip(&mut self.cmd).zip(&mut self.lag) {
            // (re-holding the same command leaves the lag residual untouched, bit for bit)
            if c.is_finite() && c.clamp(-lim, lim) != *cmd {
                let c = c.clamp(-lim, lim);
                let actual = *cmd + *lag;
                *cmd = c;
                *lag = actual - c;
            }
        }
        Ok(())
    }

    /// Advance by `period` (s) holding `commanded_forces` (N, 6n entries, DESIGN.md leg order, positive in
    /// compression; zero-order hold, saturated to ±`stewart.force_limit`, non-finite entries keep the previous
    /// command) in ceil(period/step) equal RK4 substeps. No allocation.
    ///
    /// Cost at n = 20 with the default 5 substeps (20 force evaluations per 1 ms period): module docs.
    pub fn step(&mut self, period: f64, commanded_forces: &[f64]) -> Result<(), SpatialPlantError> {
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
        for _ in 0..subs {
            self.rk4(h, e_half, e_one);
        }
        self.time += period;
        self.update_outputs();
        Ok(())
    }

    /// One classic RK4 substep of length h; the actuator lag residual is e^(−t/τ)·lag at the stage times
    /// t = 0, h/2, h/2, h (`e_half`, `e_one`), then decayed by `e_one`. The result's quaternions are renormalised;
    /// a non-finite result is rejected (state kept, velocities zeroed, guard trip counted).
    fn rk4(&mut self, h: f64, e_half: f64, e_one: f64) {
        let stages = [
            (1.0, 0.5 * h, 1.0 / 6.0),
            (e_half, 0.5 * h, 2.0 / 6.0),
            (e_half, h, 2.0 / 6.0),
            (e_one, 0.0, 1.0 / 6.0),
        ];
        for (stage, &(lag_factor, c, b)) in stages.iter().enumerate() {
            let src = if stage == 0 { &self.y } else { &self.ys };
            self.model.derivatives(
                src,
                &self.cmd,
                &self.lag,
                lag_factor,
                &self.rest,
                &mut self.scratch,
                &mut self.k,
            );
            for i in 0..=self.n {
                let k = &self.k[i];
                self.acc[i] = if stage == 0 {
                    Body::zero().add_scaled(k, b)
                } else {
                    self.acc[i].add_scaled(k, b)
                };
                self.ys[i] = if stage == 3 {
                    self.y[i].add_scaled(&self.acc[i], h)
                } else {
                    self.y[i].add_scaled(k, c)
                };
            }
        }
        self.lag.iter_mut().for_each(|l| *l *= e_one);
        let mut finite = true;
        for b in &mut self.ys[1..] {
            let norm = b.q.norm();
            // (an overflowing quaternion has an infinite norm: its normalisation would be a finite zero)
            finite &= norm.is_finite() && norm > 0.0;
            b.q /= norm;
        }
        if finite && self.ys.iter().all(Body::is_finite) {
            std::mem::swap(&mut self.y, &mut self.ys);
        } else {
            for b in &mut self.y {
                b.v = Vec3::zeros();
                b.w = Vec3::zeros();
            }
            self.guard_trips += 1;
        }
    }

    /// Plate accelerations (ẍ base frame m/s², ω̇ body frame rad/s²) at the current state and actuator forces,
    /// index 0 = the base (0); the right-hand side the integrator uses. Written into `out` (n + 1 entries). No
    /// allocation.
    pub fn accelerations(
        &mut self,
        out: &mut [PlateAcceleration],
    ) -> Result<(), SpatialPlantError> {
        if out.len() != self.n + 1 {
            return Err(SpatialPlantError::Length {
                field: "out",
                got: out.len(),
                expected: self.n + 1,
            });
        }
        self.model.derivatives(
            &self.y,
            &self.cmd,
            &self.lag,
            1.0,
            &self.rest,
            &mut self.scratch,
            &mut self.k,
        );
        for (o, k) in out.iter_mut().zip(&self.k) {
            *o = PlateAcceleration {
                linear: k.v,
                angular: k.w,
            };
        }
        Ok(())
    }

    /// Recompute frames, velocities, lengths, rates and actuator forces from the state.
    fn update_outputs(&mut self) {
        self.scratch.kinematics(&self.y);
        for (i, b) in self.y.iter().enumerate() {
            self.frames[i] = SpatialFrame {
                rotation: self.scratch.rot[i],
                position: b.x,
            };
            self.velocities[i] = PlateVelocity {
                linear: b.v,
                angular: b.w,
            };
        }
        for i in 1..=self.n {
            for k in 0..LEGS_PER_MODULE {
                let leg = self.model.leg(&self.y, &self.scratch, i, k);
                let j = LEGS_PER_MODULE * (i - 1) + k;
                let l = leg.d.norm();
                self.lengths[j] = l;
                self.rates[j] = leg.d.dot(&leg.dv) / l;
            }
        }
        for ((a, c), l) in self.actuator.iter_mut().zip(&self.cmd).zip(&self.lag) {
            *a = c + l;
        }
    }

    /// Sample the sensors: lengths, rates and actuator forces with Gaussian noise (σ from the config, seeded
    /// SplitMix64), into the plant's own buffers. No allocation.
    pub fn measure(&mut self) -> SpatialMeasurement<'_> {
        let c = &self.cfg;
        for k in 0..self.lengths.len() {
            self.m_len[k] = self.lengths[k] + c.length_noise * self.rng.normal();
            self.m_rate[k] = self.rates[k] + c.rate_noise * self.rng.normal();
            self.m_force[k] = self.actuator[k] + c.force_noise * self.rng.normal();
        }
        SpatialMeasurement {
            lengths: &self.m_len,
            rates: &self.m_rate,
            forces: &self.m_force,
        }
    }

    /// Mechanical energy split of plates 1..n (J).
    pub fn energy(&self) -> SpatialEnergy {
        let (m, j, g, law) = (
            self.model.mass,
            self.model.inertia,
            self.model.gravity,
            self.model.law,
        );
        let mut e = SpatialEnergy::default();
        for b in &self.y[1..] {
            e.kinetic += 0.5 * m * b.v.norm_squared() + 0.5 * b.w.dot(&j.component_mul(&b.w));
            e.gravity -= m * g.dot(&b.x);
        }
        for (&l, &rest) in self.lengths.iter().zip(&self.rest) {
            let d = l - rest;
            e.springs += 0.5 * law.spring * d * d;
            let pen = (law.lo - l).max(0.0) + (l - law.hi).max(0.0);
            e.stops += 0.5 * law.stop_k * pen * pen;
        }
        e
    }
}

/// The spatial plant's sensors, as [`crate::sim::Plant`] writes them (6n entries each, sized once).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpatialReadout {
    /// Leg lengths (m) + noise.
    pub lengths: Vec<f64>,
    /// Leg length rates (m/s) + noise.
    pub rates: Vec<f64>,
    /// Actuator forces (N, positive in compression) + noise.
    pub forces: Vec<f64>,
}

impl SpatialReadout {
    /// Sized for `legs` legs.
    pub fn new(legs: usize) -> Self {
        SpatialReadout {
            lengths: vec![0.0; legs],
            rates: vec![0.0; legs],
            forces: vec![0.0; legs],
        }
    }
}

impl SpatialPlant {
    /// [`crate::sim::Plant::update`]'s body: step with `cmd` (None = the zero command, passive legs), then
    /// measure into `out`.
    pub(crate) fn update_readout(
        &mut self,
        dt: f64,
        cmd: Option<&[f64]>,
        out: &mut SpatialReadout,
    ) -> Result<(), SpatialPlantError> {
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
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::dynamics::helix::{HelixDynamics, HelixDynamicsConfig};
    use crate::model::dynamics::spatial::SpatialMassModel;
    use crate::model::dynamics::Density;
    use std::f64::consts::TAU;

    /// Leg forces (6n, N) that hold the helix `a` at rest under `cfg.gravity`, from the independent discrete
    /// reference: n point masses ρ/n = plate_mass at g(k/n), one backward Newton–Euler sweep of cut wrenches and
    /// the general Stewart projection of each cut ([`HelixDynamics::compute_newton_euler`]).
    fn holding_forces(cfg: &SpatialPlantConfig, a: [f64; 4]) -> Vec<f64> {
        let n = cfg.modules;
        let mut d = HelixDynamics::new(HelixDynamicsConfig {
            modules: n,
            mass: SpatialMassModel {
                density: Density::uniform(n as f64 * cfg.plate_mass).unwrap(),
                payload_mass: 0.0,
                gravity: Vec3::from(cfg.gravity),
                external_load: Vec3::zeros(),
            },
            stewart: cfg.stewart,
        })
        .unwrap();
        let z = HelixCoeffs::zeros();
        d.compute_newton_euler(&Helix, &HelixCoeffs::from(a), &z, &z)
            .unwrap();
        for st in d.status() {
            assert!(!st.singular && !st.saturated, "{st:?}");
        }
        d.member_forces().to_vec()
    }

    fn accelerations(p: &mut SpatialPlant) -> Vec<PlateAcceleration> {
        let mut out = vec![PlateAcceleration::default(); p.modules() + 1];
        p.accelerations(&mut out).unwrap();
        out
    }

    #[test]
    fn default_config_is_valid_and_its_step_is_inside_the_bound() {
        let cfg = SpatialPlantConfig::default();
        cfg.validate().unwrap();
        let p = SpatialPlant::new(cfg).unwrap();
        assert!(cfg.step <= p.max_stable_step());
        // the linearisation is inside the configuration-independent bound (two independent computations)
        let rho = p.spectral_radius();
        println!(
            "spectral radius {rho:.4e} 1/s, Gershgorin bound {:.4e}",
            cfg.stability_bound()
        );
        assert!(
            rho > 0.1 * cfg.stability_bound() && rho < cfg.stability_bound(),
            "{rho}"
        );
        assert_eq!(p.legs(), 120);
        assert_eq!(p.plate_frames().len(), 21);
        // the straight pose: every leg at its straight length (module 1/n along x, chord 2 r sin(30°/2))
        let chord = 2.0 * 0.08 * (15f64.to_radians()).sin();
        let straight = (0.05f64 * 0.05 + chord * chord).sqrt();
        for &l in p.leg_lengths() {
            assert!((l - straight).abs() < 1e-15, "{l} vs {straight}");
        }
    }

    /// The linearised spectral radius the start-up check uses is the integrator's true stability boundary: the
    /// free plate chain (zero commands, gravity) integrated with RK4 substeps h = k·2.785/ρ (2.785: RK4's real-axis
    /// limit; the chain's fastest eigenvalues are real, damping-dominated) stays bounded for k = 0.9 and blows up
    /// for k = 1.15. Here ρ is the radius at the actual forces and without stops (none is engaged).
    #[test]
    fn the_linearised_radius_is_rk4s_stability_boundary() {
        let cfg = SpatialPlantConfig::default();
        let p0 = SpatialPlant::new(cfg).unwrap();
        let mut lin = p0.clone();
        let ev = lin.linearisation().complex_eigenvalues();
        let rho = ev.iter().map(|z| z.norm()).fold(0.0, f64::max);
        let fastest = ev
            .iter()
            .fold(ev[0], |m, z| if z.norm() > m.norm() { *z } else { m });
        println!("free chain: spectral radius {rho:.4e} 1/s, fastest eigenvalue {fastest:.4e}");
        assert!(
            fastest.re < 0.0 && fastest.im.abs() < 1e-6 * rho,
            "{fastest}"
        );
        let run = |k: f64| {
            let mut p = p0.clone();
            let h = k * 2.785 / rho;
            let mut worst = 0.0f64;
            for _ in 0..400 {
                p.rk4(h, 0.0, 0.0);
                worst = p.y[1..].iter().map(|b| b.w.norm()).fold(worst, f64::max);
            }
            (worst, p.guard_trips())
        };
        let (stable, trips_s) = run(0.9);
        let (unstable, trips_u) = run(1.15);
        println!("max |ω| over 400 substeps: {stable:.3e} rad/s at 0.9×, {unstable:.3e} at 1.15× (guard trips {trips_u})");
        assert!(stable < 10.0 && trips_s == 0, "{stable} {trips_s}");
        assert!(unstable > 1e6 || trips_u > 0, "{unstable} {trips_u}");
    }

    /// Test 1: the plate chain held by the leg forces of the independent Newton–Euler reference is in static
    /// equilibrium (linear and angular accelerations vanish to rounding, relative to g), zero forces give free
    /// fall (|ẍ| = g), and 100 ms of holding those forces barely moves it.
    #[test]
    fn holding_forces_of_the_independent_reference_give_static_equilibrium() {
        let base = SpatialPlantConfig::default();
        let g = 9.81;
        let r = base.stewart.base_radius;
        for a in [
            [0.3, -0.5, 0.8, 0.02],
            [0.0, 0.0, 0.0, 0.0],
            [-1.0, 0.7, -1.5, -0.03],
            [0.0, 2.0, 0.0, 0.0],
        ] {
            let cfg = SpatialPlantConfig {
                initial_coeffs: a,
                ..base
            };
            let forces = holding_forces(&cfg, a);
            let fmax = forces.iter().fold(0.0f64, |m, f| m.max(f.abs()));
            assert!(fmax > 1.0, "the test needs loaded legs ({fmax} N)");
            let mut p = SpatialPlant::new(cfg).unwrap();
            // free fall first: no leg force at rest (no damping at zero rate, no spring, no stop)
            for acc in &accelerations(&mut p)[1..] {
                assert!((acc.linear - Vec3::new(0.0, 0.0, -g)).norm() < 1e-12 * g);
                assert!(acc.angular.norm() * r < 1e-12 * g);
            }
            p.set_actuator_forces(&forces).unwrap();
            // rounding: leg forces ~fmax N on 50 g plates leave ε·fmax/m ≈ 1e-12 g per plate; 1e-9 g is margin
            for (i, acc) in accelerations(&mut p).iter().enumerate() {
                assert!(
                    acc.linear.norm() < 1e-9 * g,
                    "a = {a:?}, plate {i}: ẍ = {}",
                    acc.linear
                );
                assert!(
                    acc.angular.norm() * r < 1e-9 * g,
                    "a = {a:?}, plate {i}: ω̇ = {}",
                    acc.angular
                );
            }
            // 100 ms holding the forces. With force-controlled legs alone the loaded chain is an unstable
            // equilibrium (compressed legs soften it geometrically, by ~f/l; nothing stiffens it): rounding seeds
            // of ~1e-17 m grow at ~230 1/s, to ~1e-7 m after 0.1 s — still 1e-5 of the 4.9 cm of free fall.
            // With parallel springs (k_p = 5e3 N/m > the legs' f/l ≈ 1e3 N/m) at their rest lengths, which add no
            // force at this pose, it is stable and must stay put to rounding.
            let drift = |cfg: SpatialPlantConfig| {
                let mut p = SpatialPlant::new(cfg).unwrap();
                p.set_actuator_forces(&forces).unwrap();
                let x0: Vec<Vec3> = p.plate_frames().iter().map(|f| f.position).collect();
                for _ in 0..100 {
                    p.step(1e-3, &forces).unwrap();
                }
                assert_eq!(p.guard_trips(), 0);
                p.plate_frames()
                    .iter()
                    .zip(&x0)
                    .fold(0.0f64, |m, (f, x)| m.max((f.position - x).norm()))
            };
            let free = drift(cfg);
            assert!(free < 1e-5, "a = {a:?}: drift {free} m (k_p = 0)");
            let sprung = drift(SpatialPlantConfig {
                leg_stiffness: 5e3,
                ..cfg
            });
            assert!(
                sprung < 1e-13,
                "a = {a:?}: drift {sprung} m (k_p = 5e3 N/m)"
            );
        }
    }

    /// Largest |E(t) − E(0)| over 0.5 s relative to the largest kinetic energy seen, without damping or actuation,
    /// with parallel springs (k_p = 2e4 N/m about the initial lengths) and gravity, from a perturbed velocity state.
    fn energy_error(step: f64) -> f64 {
        let cfg = SpatialPlantConfig {
            leg_damping: 0.0,
            stop_damping: 0.0,
            leg_stiffness: 2e4,
            step,
            initial_coeffs: [0.2, -0.3, 0.5, 0.0],
            ..SpatialPlantConfig::default()
        };
        let mut p = SpatialPlant::new(cfg).unwrap();
        let n = p.modules();
        let states: Vec<PlateState> = (1..=n)
            .map(|i| {
                let s = i as f64 / n as f64;
                let mut st = p.plate_state(i);
                st.velocity = Vec3::new(0.01 * (3.0 * s).sin(), 0.03 * s, -0.02 * s);
                st.angular_velocity = Vec3::new(0.5 * (2.0 * s).cos(), -0.3, 0.2 * s);
                st
            })
            .collect();
        p.set_state(&states).unwrap();
        let e0 = p.energy().total();
        let zero = vec![0.0; p.legs()];
        let (mut err, mut kin) = (0.0f64, 0.0f64);
        for _ in 0..500 {
            p.step(1e-3, &zero).unwrap();
            let e = p.energy();
            assert_eq!(
                e.stops, 0.0,
                "a stop engaged: the test wants a smooth system"
            );
            err = err.max((e.total() - e0).abs());
            kin = kin.max(e.kinetic);
        }
        assert_eq!(p.guard_trips(), 0);
        err / kin
    }

    /// Test 2: energy is conserved to RK4's accuracy, and the error falls as h⁴ (ratio ≥ 8 when h halves).
    #[test]
    fn energy_is_conserved_to_fourth_order() {
        let coarse = energy_error(1e-4);
        let fine = energy_error(5e-5);
        // (measured 9.5e-9 and 3.0e-10: ratio 31 ≈ 2⁵, the h⁵ energy drift of RK4 on an oscillator)
        assert!(coarse < 1e-7, "relative energy error {coarse}");
        assert!(
            coarse / fine >= 8.0,
            "errors {coarse:e} → {fine:e}: ratio {}",
            coarse / fine
        );
    }

    /// The leg k' whose joints are the mirror images of leg k's across the body x–y plane (z → −z: angles
    /// φ → −φ, ψ → −ψ), from [`StewartConfig::angles`].
    fn mirror_leg(s: &StewartConfig, k: usize) -> usize {
        let same = |a: f64, b: f64| ((a - b).rem_euclid(TAU) + 1e-12).rem_euclid(TAU) < 1e-9;
        let (phi, psi) = s.angles(k);
        let found: Vec<usize> = (0..6)
            .filter(|&p| {
                let (f, g) = s.angles(p);
                same(f, -phi) && same(g, -psi)
            })
            .collect();
        assert_eq!(found.len(), 1, "leg {k}: {found:?}");
        found[0]
    }

    /// Test 3: a planar helix under in-plane gravity with mirror-symmetric leg forces stays planar: z, the
    /// out-of-plane rotation and their rates stay 0 to rounding (the planar reduction of DESIGN.md).
    #[test]
    fn mirror_symmetric_forces_keep_a_planar_pose_planar() {
        let s = SpatialPlantConfig::default().stewart;
        let pair: Vec<usize> = (0..6).map(|k| mirror_leg(&s, k)).collect();
        assert_eq!(pair, [1, 0, 5, 4, 3, 2]);
        let a = [0.0, 0.0, 1.2, 0.03];
        let cfg = SpatialPlantConfig {
            initial_coeffs: a,
            gravity: [0.0, -9.81, 0.0],
            // parallel springs stiffer than the loaded legs' geometric softening (f/l ≈ 1e3 N/m) make the held
            // pose a stable equilibrium (without them it buckles out of plane, amplifying rounding at ~230 1/s)
            leg_stiffness: 5e3,
            ..SpatialPlantConfig::default()
        };
        let mut hold = holding_forces(&cfg, a);
        // exact mirror symmetry of the commands (the reference's LU solve is symmetric only to rounding)
        for m in hold.chunks_exact_mut(6) {
            for k in 0..6 {
                let avg = 0.5 * (m[k] + m[pair[k]]);
                m[k] = avg;
                m[pair[k]] = avg;
            }
        }
        let mut p = SpatialPlant::new(cfg).unwrap();
        p.set_actuator_forces(&hold).unwrap();
        // a symmetric disturbance through the force lag: pairs get the same extra force
        let mut cmd = hold.clone();
        for (i, m) in cmd.chunks_exact_mut(6).enumerate() {
            for k in 0..6 {
                let j = k.min(pair[k]);
                m[k] += 3.0 * ((i + 2 * j) as f64).sin();
            }
        }
        let x0: Vec<Vec3> = p.plate_frames().iter().map(|f| f.position).collect();
        for _ in 0..200 {
            p.step(1e-3, &cmd).unwrap();
        }
        let moved = p
            .plate_frames()
            .iter()
            .zip(&x0)
            .fold(0.0f64, |m, (f, x)| m.max((f.position - x).norm()));
        assert!(
            moved > 1e-4,
            "the disturbance must move the chain ({moved} m)"
        );
        for i in 1..=p.modules() {
            let st = p.plate_state(i);
            let q = st.orientation.into_inner();
            // rounding: asymmetries of ~1e-16 in the joint angles' sines and cosines, on a stable chain
            // (measured: ≤ 5e-16 m, 4e-15 m/s, 1e-15, 8e-14 rad/s)
            for (what, v, tol) in [
                ("z", st.position.z, 1e-13),
                ("ż", st.velocity.z, 1e-12),
                ("q.i", q.i, 1e-13),
                ("q.j", q.j, 1e-13),
                ("ω_x", st.angular_velocity.x, 1e-11),
                ("ω_y", st.angular_velocity.y, 1e-11),
            ] {
                assert!(v.abs() < tol, "plate {i}: {what} = {v:e}");
            }
        }
        assert_eq!(p.guard_trips(), 0);
    }

    /// Test 4: `validate` and the start-up check name the field for a too-large step and for bad values.
    #[test]
    fn validate_names_the_field_value_and_range() {
        let d = SpatialPlantConfig::default();
        let step = SpatialPlantConfig { step: 1e-3, ..d };
        step.validate().unwrap(); // in range; its stability needs the geometry (the plant's start-up check)
        match SpatialPlant::new(step).unwrap_err() {
            SpatialPlantError::UnstableStep { step, max, .. } => {
                assert_eq!(step, 1e-3);
                assert!(max > 1.5e-4 && max < 2.5e-4, "{max}");
            }
            e => panic!("{e}"),
        }
        let msg = SpatialPlant::new(step).unwrap_err().to_string();
        assert!(msg.contains("`spatial.step` = 0.001"), "{msg}");
        let msg = SpatialPlantConfig { step: 0.5, ..d }
            .validate()
            .unwrap_err()
            .to_string();
        assert!(msg.contains("`spatial.step` = 0.5"), "{msg}");
        let mass = SpatialPlantConfig {
            plate_mass: -1.0,
            ..d
        };
        assert_eq!(
            mass.validate().unwrap_err(),
            SpatialPlantError::Range(RangeError {
                field: "spatial.plate_mass",
                value: -1.0,
                min: 1e-6,
                max: 1e4
            })
        );
        let msg = mass.validate().unwrap_err().to_string();
        assert!(msg.contains("`spatial.plate_mass` = -1"), "{msg}");
        assert!(msg.contains("[0.000001, 10000]"), "{msg}");
        let mut angle = d;
        angle.stewart.top_half_angle = 1.1;
        assert!(angle
            .validate()
            .unwrap_err()
            .to_string()
            .contains("`spatial.stewart.top_half_angle` = 1.1"));
        let grav = SpatialPlantConfig {
            gravity: [0.0, 0.0, f64::NAN],
            ..d
        };
        assert!(grav
            .validate()
            .unwrap_err()
            .to_string()
            .contains("`spatial.gravity[2]` = NaN"));
        let stroke = SpatialPlantConfig {
            stroke_min: 1.0,
            stroke_max: 1.0,
            ..d
        };
        assert!(matches!(
            stroke.validate(),
            Err(SpatialPlantError::StrokeOrder { .. })
        ));
        let inertia = SpatialPlantConfig {
            plate_inertia: [1e-4, 1e-5],
            ..d
        };
        assert!(inertia
            .validate()
            .unwrap_err()
            .to_string()
            .contains("`spatial.plate_inertia`"));
        // a helix so bent that a leg leaves its stroke
        let bent = SpatialPlantConfig {
            initial_coeffs: [0.0, 40.0, 0.0, 0.0],
            ..d
        };
        assert!(matches!(
            SpatialPlant::new(bent),
            Err(SpatialPlantError::InitialLegOutsideStroke { .. })
        ));
    }

    /// Test 5: a non-finite command entry is ignored (that leg keeps its last finite command) and the state stays
    /// finite; a substep that overflows is rejected by the guard.
    #[test]
    fn non_finite_commands_are_ignored_and_overflow_is_guarded() {
        let cfg = SpatialPlantConfig::default();
        let mut a = SpatialPlant::new(cfg).unwrap();
        let hold = holding_forces(&cfg, cfg.initial_coeffs);
        a.set_actuator_forces(&hold).unwrap();
        let mut b = a.clone();
        let c1: Vec<f64> = hold
            .iter()
            .enumerate()
            .map(|(k, f)| f + 0.1 * k as f64)
            .collect();
        a.step(1e-3, &c1).unwrap();
        b.step(1e-3, &c1).unwrap();
        // a gets NaN / ±∞ in three legs; b gets those legs' previous commands
        let mut c2: Vec<f64> = c1.iter().map(|f| f - 0.5).collect();
        let mut c3 = c2.clone();
        for (k, bad) in [(7, f64::NAN), (40, f64::INFINITY), (119, f64::NEG_INFINITY)] {
            c2[k] = bad;
            c3[k] = c1[k];
        }
        for _ in 0..5 {
            a.step(1e-3, &c2).unwrap();
            b.step(1e-3, &c3).unwrap();
        }
        for i in 0..=a.modules() {
            assert_eq!(a.plate_state(i), b.plate_state(i), "plate {i}");
            let s = a.plate_state(i);
            assert!(s
                .position
                .iter()
                .chain(s.velocity.iter())
                .all(|x| x.is_finite()));
        }
        assert_eq!(a.actuator_forces(), b.actuator_forces());
        assert_eq!(a.guard_trips(), 0);
        // an absurd spin overflows the quaternion update: the substep is rejected, the pose kept, rates zeroed
        let mut states: Vec<PlateState> = (1..=a.modules()).map(|i| a.plate_state(i)).collect();
        states[4].angular_velocity = Vec3::new(0.0, 1e300, 0.0);
        a.set_state(&states).unwrap();
        let before = a.plate_state(5).position;
        a.step(1e-3, &c1).unwrap();
        assert!(a.guard_trips() >= 1);
        for i in 0..=a.modules() {
            let s = a.plate_state(i);
            assert!(s
                .position
                .iter()
                .chain(s.velocity.iter())
                .all(|x| x.is_finite()));
            assert!(s.angular_velocity.iter().all(|x| x.is_finite()));
        }
        assert!((a.plate_state(5).position - before).norm() < 1e-3);
        // wrong lengths are refused
        assert!(matches!(
            a.step(1e-3, &c1[..10]),
            Err(SpatialPlantError::Length { .. })
        ));
    }

    /// The [`crate::sim::Plant`] interface: `None` is the passive (zero) command, and the readout is deterministic
    /// for a seed.
    #[test]
    fn plant_interface_steps_and_measures_deterministically() {
        use crate::sim::Plant;
        let cfg = SpatialPlantConfig::default();
        let (mut a, mut b) = (
            SpatialPlant::new(cfg).unwrap(),
            SpatialPlant::new(cfg).unwrap(),
        );
        let (mut ra, mut rb) = (SpatialReadout::new(a.legs()), SpatialReadout::new(b.legs()));
        let zero = vec![0.0; a.legs()];
        for k in 0..3 {
            a.update(k as f64 * 1e-3, 1e-3, None, &mut ra).unwrap();
            b.update(k as f64 * 1e-3, 1e-3, Some(&zero), &mut rb)
                .unwrap();
            assert_eq!(ra, rb);
        }
        // passive legs: the chain falls freely at first (v = g t while no leg force has built up beyond damping)
        let noise = ra
            .lengths
            .iter()
            .zip(a.leg_lengths())
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(noise > 0.0 && noise < 10.0 * cfg.length_noise);
        assert!((a.time() - 3e-3).abs() < 1e-15);
    }
}
