//! Planar large-deflection Cosserat rod with bending, shear and axial strain, and its cable/motor drive
//! (paper 003, Gravagne, Rahn & Walker, *Large deflection dynamics and control for planar continuum robots*).
//!
//! Pure physics: parameters, the element energy with its exact gradient and Hessian, and the drive
//! kinematics. The integrator lives in [`crate::sim::rod`].
//!
//! # Continuum model (Eq 4-8, re-derived; the OCR of Eq 4 carries a spurious inner ½)
//! Configuration: centreline `x(s) ∈ ℝ²` and section angle `θ(s)` for `s ∈ [0, L]`, material frame
//! `Q(θ) = [q1 q2]`, `q1 = (cos θ, sin θ)`, `q2 = (−sin θ, cos θ)` (DESIGN.md planar conventions; angles
//! counter-clockwise from the home direction +x). Strain `v = x′ − q1`; in the material frame
//! `γ = Qᵀ x′ − e1 = (x′·q1 − 1, x′·q2)` (axial, shear).
//! - `PE = ½ ∫ (vᵀ Q C Qᵀ v + EI θ′²) ds = ½ ∫ (EA γ1² + GA γ2² + EI θ′²) ds`, `C = diag(EA, GA)`;
//! - `KE = ½ ∫ (ρm |ẋ|² + ρj θ̇²) ds`;
//! - clamped at `s = 0` (`x = 0`, `θ = 0`), free of force at `s = L`, cable moment `τ = a F` at the tip (Eq 6-7).
//!
//! Shear stiffness `GA = k_s · G · A` with `G = E / (2(1 + ν))` and the shear coefficient `k_s`
//! ([`RodParams::shear_coefficient`]). The paper assumes "the effective shear area equals the
//! cross-sectional area", i.e. `k_s = 1`, which is the default; Timoshenko's value for a thin rectangle
//! is 5/6. For the spring-steel strip (L/thickness = 800) shear barely matters for bending.
//!
//! # Discretisation (linear finite elements, one-point quadrature, lumped mass)
//! `N` equal elements of length `h = L/N`, nodes `i = 0..N` at `s_i = i h` carrying `(x_i, y_i, θ_i)`;
//! node 0 is clamped. On element `e` (nodes `a = e`, `b = e + 1`): `x′ ≈ d = (x_b − x_a)/h`,
//! `θ′ ≈ (θ_b − θ_a)/h`, and the strains `γ` are evaluated once at the element midpoint with
//! `φ = (θ_a + θ_b)/2` (reduced integration: the standard cure for shear locking of linear
//! Timoshenko/Reissner elements — full integration would make the thin strip absurdly stiff in bending).
//! Element energy `U_e = h (½ EA γ1² + ½ GA γ2²) + EI (θ_b − θ_a)² / (2h)`; [`element_energy`] returns it
//! with its exact gradient and Hessian in the 6 element DOFs `(x_a, y_a, θ_a, x_b, y_b, θ_b)`.
//! Mass is lumped: `ρm h` and `ρj h` per interior node, half at the tip. Under a pure end moment the
//! discrete equilibrium is exactly `θ_i = κ s_i` (Eq 23) and the nodes lie on chords of the arc (Eq 25) to
//! O(h²).
//!
//! # Cable drive (Eq 9-11)
//! Motor `J θ̈m + B θ̇m + (b/r) F = τm` with `θm = r θp = (r a / b) θ(L) = g θ(L)`, `g = r a / b`
//! ([`DriveParams::ratio`]): pulley radius `b`, gear ratio `r`, cable offset `a`. The cable is taken as
//! inextensible, so motor and tip move together: the tip carries the reflected inertia `J g²`, friction
//! `B g²` and the motor torque `g τm`; the differential tension follows from the motor equation,
//! `F = (r/b)(τm − g (J θ̈(L) + B θ̇(L)))` (what the load cell measures).

use crate::model::range::{check_range, RangeError};

/// Errors of the rod model and its simulator (bad parameters, failed implicit solve).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RodError {
    /// A parameter is non-finite or out of range (field, value and allowed range named).
    #[error("invalid rod parameter: {0}")]
    Range(#[from] RangeError),
    /// An input (command, initial state) is NaN or infinite, or a step's result would be (the step is then
    /// refused and the state left as it was).
    #[error("{field} is not finite")]
    NonFinite {
        /// The input's name, e.g. `motor_torque`.
        field: &'static str,
    },
    /// The implicit step's Newton iteration did not converge (state left unchanged).
    #[error("implicit step did not converge: {iterations} Newton iterations, last correction {correction}")]
    NotConverged {
        /// Iterations spent.
        iterations: u32,
        /// ∞-norm of the last Newton correction [m or rad].
        correction: f64,
    },
    /// The banded factorisation hit a non-positive pivot (the step is too long for a buckled state).
    #[error("singular iteration matrix at DOF {dof} (pivot {pivot})")]
    Singular {
        /// Global DOF index of the pivot.
        dof: usize,
        /// The pivot value.
        pivot: f64,
    },
}

/// Material and geometry of the rod. SI units. Default: the paper's spring-steel testbed (§VIII, papers README).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RodParams {
    /// Rest length L [m].
    pub length: f64,
    /// Young's modulus E [Pa].
    pub youngs_modulus: f64,
    /// Poisson's ratio ν [-] (G = E / (2(1 + ν))).
    pub poisson_ratio: f64,
    /// Cross-section area A [m²].
    pub area: f64,
    /// Second moment of area I [m⁴].
    pub second_moment: f64,
    /// Mass per length ρm [kg/m].
    pub mass_density: f64,
    /// Rotary inertia per length ρj [kg·m].
    pub rotary_density: f64,
    /// Shear coefficient k_s [-]: GA = k_s G A (paper: 1, "effective shear area equals the area").
    pub shear_coefficient: f64,
}

impl Default for RodParams {
    /// L = 0.64 m, E = 2e11 Pa, ν = 0.3, A = 10.5e-6 m², I = 6.05e-13 m⁴, ρm = 0.0781 kg/m,
    /// ρj = 4.485e-9 kg·m, k_s = 1 (paper 003 §VIII).
    fn default() -> Self {
        Self {
            length: 0.64,
            youngs_modulus: 2e11,
            poisson_ratio: 0.3,
            area: 10.5e-6,
            second_moment: 6.05e-13,
            mass_density: 0.0781,
            rotary_density: 4.485e-9,
            shear_coefficient: 1.0,
        }
    }
}

impl RodParams {
    /// Check every field (names field, value and range on error).
    pub fn validate(&self) -> Result<(), RangeError> {
        check_range("rod.length", self.length, 1e-3, 100.0)?;
        check_range("rod.youngs_modulus", self.youngs_modulus, 1e3, 1e13)?;
        check_range("rod.poisson_ratio", self.poisson_ratio, -0.99, 0.5)?;
        check_range("rod.area", self.area, 1e-12, 1.0)?;
        check_range("rod.second_moment", self.second_moment, 1e-24, 1.0)?;
        check_range("rod.mass_density", self.mass_density, 1e-9, 1e4)?;
        check_range("rod.rotary_density", self.rotary_density, 1e-18, 1e3)?;
        check_range("rod.shear_coefficient", self.shear_coefficient, 0.1, 2.0)?;
        Ok(())
    }
    /// Bending stiffness EI [N·m²].
    pub fn ei(&self) -> f64 {
        self.youngs_modulus * self.second_moment
    }
    /// Axial stiffness EA [N].
    pub fn ea(&self) -> f64 {
        self.youngs_modulus * self.area
    }
    /// Shear stiffness GA = k_s E A / (2(1 + ν)) [N].
    pub fn ga(&self) -> f64 {
        self.shear_coefficient * self.youngs_modulus * self.area
            / (2.0 * (1.0 + self.poisson_ratio))
    }
    /// Axial natural frequencies of the clamped–free bar, `ω_n = (2n+1) π/(2L) √(EA/ρm)` [rad/s].
    ///
    /// The paper's Eq 41 prints `(2n+1)π/L`, i.e. twice this: the wave equation with `x(0) = 0`,
    /// `x′(L) = 0` has modes `sin((2n+1)π s/(2L))` (a quarter wave for n = 0), so the factor 2 is a
    /// misprint (papers README). The simulator is tested against this value.
    pub fn axial_frequency(&self, n: u32) -> f64 {
        (2 * n + 1) as f64 * std::f64::consts::PI / (2.0 * self.length)
            * (self.ea() / self.mass_density).sqrt()
    }
    /// First cantilever bending frequency (Euler–Bernoulli, no tip inertia),
    /// `ω1 = 1.8751² √(EI/(ρm L⁴))` [rad/s].
    pub fn cantilever_frequency(&self) -> f64 {
        1.875_104_068_711_961_f64.powi(2)
            * (self.ei() / (self.mass_density * self.length.powi(4))).sqrt()
    }
}

/// The cable drive (paper Eq 9-11, Fig. 5). Motor values are not in the paper: the defaults are a small
/// DC gearmotor, documented on [`Default`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DriveParams {
    /// Motor-side inertia J [kg·m²] (rotor + gearhead, referred to the motor shaft).
    pub inertia: f64,
    /// Motor-side viscous friction B [N·m·s/rad].
    pub friction: f64,
    /// Gear ratio r [-] (θm = r θp).
    pub gear_ratio: f64,
    /// Pulley radius b [m].
    pub pulley_radius: f64,
    /// Cable offset from the centreline a [m] (paper: 1.27 cm).
    pub cable_offset: f64,
}

impl Default for DriveParams {
    /// A 25 mm-class DC gearmotor driven by a voltage amplifier: J = 1.0e-6 kg·m² (rotor ≈ 0.9e-6 plus
    /// gearhead); B = 8e-5 N·m·s/rad, dominated by the back-EMF damping of voltage drive, Kt²/R with
    /// Kt = 0.02 N·m/A and R = 5 Ω, plus a little gearhead loss; r = 20, pulley b = 1 cm; a = 1.27 cm
    /// (paper §IX). Then g = r a / b = 25.4, the reflected tip inertia J g² = 6.45e-4 kg·m² and friction
    /// B g² = 0.0516 N·m·s/rad. B matters: with kd = 0 (the paper's uncoupled run, which it still calls
    /// "PD control") it is the only damping of the motor/tip mode (ζ ≈ 0.5 with the default kp), and with a
    /// much smaller B (2e-6) the 1 kHz sampled P loop goes unstable (the ZOH's half-period delay costs
    /// ≈ Kp·T/2 of damping). Bending the testbed to 90° (M = EI·π/(2L) ≈ 0.30 N·m, F ≈ 23 N) needs
    /// ≈ 12 mN·m at the motor, well inside such a motor's rating.
    fn default() -> Self {
        Self {
            inertia: 1.0e-6,
            friction: 8e-5,
            gear_ratio: 20.0,
            pulley_radius: 0.01,
            cable_offset: 0.0127,
        }
    }
}

impl DriveParams {
    /// Check every field (names field, value and range on error). J = 0 and B = 0 are allowed
    /// (a decoupled/ideal motor).
    pub fn validate(&self) -> Result<(), RangeError> {
        check_range("drive.inertia", self.inertia, 0.0, 1.0)?;
        check_range("drive.friction", self.friction, 0.0, 10.0)?;
        check_range("drive.gear_ratio", self.gear_ratio, 1e-3, 1e5)?;
        check_range("drive.pulley_radius", self.pulley_radius, 1e-5, 1.0)?;
        check_range("drive.cable_offset", self.cable_offset, 1e-5, 1.0)?;
        Ok(())
    }
    /// Transmission ratio g = θm / θ(L) = r a / b (Eq 10) [rad/rad].
    pub fn ratio(&self) -> f64 {
        self.gear_ratio * self.cable_offset / self.pulley_radius
    }
    /// Motor inertia reflected to the tip angle, J g² [kg·m²].
    pub fn reflected_inertia(&self) -> f64 {
        self.inertia * self.ratio().powi(2)
    }
    /// Motor friction reflected to the tip angle, B g² [N·m·s/rad].
    pub fn reflected_friction(&self) -> f64 {
        self.friction * self.ratio().powi(2)
    }
    /// Tip angle from the motor encoder, θ(L) = b θm / (r a) (Eq 10) [rad].
    pub fn tip_angle_from_motor(&self, motor_angle: f64) -> f64 {
        motor_angle / self.ratio()
    }
    /// Differential cable tension from the motor equation (Eq 9-11):
    /// `F = (r/b)(τm − g(J θ̈(L) + B θ̇(L)))` [N].
    pub fn tension(&self, motor_torque: f64, tip_rate: f64, tip_accel: f64) -> f64 {
        let g = self.ratio();
        self.gear_ratio / self.pulley_radius
            * (motor_torque - g * (self.inertia * tip_accel + self.friction * tip_rate))
    }
}

/// Energy, gradient and Hessian of one element (see the module docs) at its six DOFs
/// `(x_a, y_a, θ_a, x_b, y_b, θ_b)`. `stiff = (EA, GA, EI)`, `h` the element length.
///
/// Gradient: with `n_w = Q diag(EA, GA) γ` the world-frame section force, `∂U/∂x_b = −∂U/∂x_a = n_w`,
/// `∂U/∂θ_{a,b} = (h/2) ∂u/∂φ ∓ EI (θ_b − θ_a)/h` where `∂u/∂φ = (EA − GA) γ1 γ2 − GA γ2`.
/// Returns `U`; writes the gradient into `grad` and, if given, the (symmetric) Hessian into `hess`.
#[inline]
pub fn element_energy(
    q: &[f64; 6],
    h: f64,
    stiff: (f64, f64, f64),
    grad: &mut [f64; 6],
    hess: Option<&mut [[f64; 6]; 6]>,
) -> f64 {
    let (ea, ga, ei) = stiff;
    let dx = (q[3] - q[0]) / h;
    let dy = (q[4] - q[1]) / h;
    let phi = 0.5 * (q[2] + q[5]);
    let (s, c) = phi.sin_cos();
    // tangent t = (c, s), normal n = (−s, c)
    let g1 = dx * c + dy * s - 1.0;
    let g2 = -dx * s + dy * c;
    let kappa = (q[5] - q[2]) / h;
    let energy = h * 0.5 * (ea * g1 * g1 + ga * g2 * g2) + 0.5 * ei * kappa * kappa * h;
    // ∂u/∂d = EA γ1 t + GA γ2 n
    let gdx = ea * g1 * c - ga * g2 * s;
    let gdy = ea * g1 * s + ga * g2 * c;
    let gphi = (ea - ga) * g1 * g2 - ga * g2;
    grad[0] = -gdx;
    grad[1] = -gdy;
    grad[3] = gdx;
    grad[4] = gdy;
    grad[2] = 0.5 * h * gphi - ei * kappa;
    grad[5] = 0.5 * h * gphi + ei * kappa;
    if let Some(hm) = hess {
        midpoint_hessian(g1, g2, c, s, h, stiff, hm);
    }
    energy
}

/// Hessian of the element energy (see [`element_energy`]) from the strains `γ1, γ2` and `cos φ, sin φ` at the
/// point of evaluation, into `hm` (symmetric, element DOF order).
#[inline]
fn midpoint_hessian(
    g1: f64,
    g2: f64,
    c: f64,
    s: f64,
    h: f64,
    stiff: (f64, f64, f64),
    hm: &mut [[f64; 6]; 6],
) {
    let (ea, ga, ei) = stiff;
    // u(d, φ): H_dd = EA t tᵀ + GA n nᵀ; H_dφ = (EA−GA) γ2 t + (EA γ1 − GA(1+γ1)) n;
    // H_φφ = (EA−GA)(γ2² − γ1(1+γ1)) + GA(1+γ1).
    let hxx = ea * c * c + ga * s * s;
    let hxy = (ea - ga) * c * s;
    let hyy = ea * s * s + ga * c * c;
    let a1 = (ea - ga) * g2;
    let a2 = ea * g1 - ga * (1.0 + g1);
    let hxp = a1 * c - a2 * s;
    let hyp = a1 * s + a2 * c;
    let hpp = (ea - ga) * (g2 * g2 - g1 * (1.0 + g1)) + ga * (1.0 + g1);
    // d = (x_b − x_a)/h, φ = (θa + θb)/2, U = h u(d, φ) + bending: the x-x blocks are ±H_dd/h, the x-θ
    // entries ±½H_dφ (∂²U/∂x_{na,i}∂θ_nb = h · (±1/h) · H_dφ · ½), the θ-θ entries ¼h H_φφ ± EI/h
    let ih = 1.0 / h;
    let (xx, xy, yy) = (hxx * ih, hxy * ih, hyy * ih);
    let (xp, yp) = (0.5 * hxp, 0.5 * hyp);
    let (pp, bend) = (0.25 * h * hpp, ei * ih);
    *hm = [
        [xx, xy, -xp, -xx, -xy, -xp],
        [xy, yy, -yp, -xy, -yy, -yp],
        [-xp, -yp, pp + bend, xp, yp, pp - bend],
        [-xx, -xy, xp, xx, xy, xp],
        [-xy, -yy, yp, xy, yy, yp],
        [-xp, -yp, pp - bend, xp, yp, pp + bend],
    ];
}

/// `(sin x, cos x)`; for |x| ≤ 1/8 by their Taylor polynomials through x¹¹ and x¹² ([`sin_cos_poly`]:
/// truncation below 1e-21, i.e. within rounding of `f64::sin_cos`, at a fraction of its cost), else by
/// `f64::sin_cos`. The angle increments of one step are small.
#[inline(always)]
pub fn sin_cos_small(x: f64) -> (f64, f64) {
    if x.abs() > 0.125 {
        x.sin_cos()
    } else {
        sin_cos_poly(x)
    }
}

/// The polynomial branch of [`sin_cos_small`] alone (valid for |x| ≤ 1/8; branch-free, so a loop over elements
/// vectorises).
#[inline(always)]
pub fn sin_cos_poly(x: f64) -> (f64, f64) {
    // (−1)^k/(2k+1)! and (−1)^k/(2k)!
    const S: [f64; 5] = [
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5040.0,
        1.0 / 362_880.0,
        -1.0 / 39_916_800.0,
    ];
    const C: [f64; 6] = [
        -0.5,
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40_320.0,
        -1.0 / 3_628_800.0,
        1.0 / 479_001_600.0,
    ];
    let x2 = x * x;
    let ps = S[0] + x2 * (S[1] + x2 * (S[2] + x2 * (S[3] + x2 * S[4])));
    let pc = C[0] + x2 * (C[1] + x2 * (C[2] + x2 * (C[3] + x2 * (C[4] + x2 * C[5]))));
    (x + x * x2 * ps, 1.0 + x2 * pc)
}

/// Below this squared element increment [m², rad²] the discrete gradient is the midpoint gradient (the
/// correction's quotient would be rounding noise).
pub const DG_MIN_NORM2: f64 = 1e-30;

/// The strains of one element at the start of a step, `q` (the fixed half of [`element_discrete_gradient`],
/// computed once per step): `d = x′`, `(cos φ, sin φ)`, `γ = (γ1, γ2)` and `κ = θ′` (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ElementStart {
    /// `d = (x_b − x_a)/h` [-].
    pub d: [f64; 2],
    /// `(cos φ, sin φ)`, `φ = (θ_a + θ_b)/2`.
    pub cs: [f64; 2],
    /// `(γ1, γ2)` (axial, shear) [-].
    pub gamma: [f64; 2],
    /// `κ = (θ_b − θ_a)/h` [1/m].
    pub kappa: f64,
}

impl ElementStart {
    /// The strains at the element DOFs `q = (x_a, y_a, θ_a, x_b, y_b, θ_b)`, element length `h`.
    #[inline]
    pub fn new(q: &[f64; 6], h: f64) -> Self {
        let dx = (q[3] - q[0]) / h;
        let dy = (q[4] - q[1]) / h;
        let (s, c) = (0.5 * (q[2] + q[5])).sin_cos();
        Self {
            d: [dx, dy],
            cs: [c, s],
            gamma: [dx * c + dy * s - 1.0, -dx * s + dy * c],
            kappa: (q[5] - q[2]) / h,
        }
    }
}

/// Gonzalez's discrete gradient of one element over the step `q → q + Δq` (the energy-exact elastic force of
/// [`crate::sim::rod`]): `∇̄U = ∇U(q̄) + [(U(q + Δq) − U(q) − ∇U(q̄)·Δq)/|Δq|²] Δq` with `q̄ = q + Δq/2`, so
/// that `∇̄U·Δq = U(q + Δq) − U(q)` exactly (midpoint gradient alone when `|Δq|² ≤` [`DG_MIN_NORM2`]).
///
/// One fused evaluation of what [`element_energy`] at `q̄` and [`element_energy_difference`] compute
/// separately (tested against them): the start strains come from `start` ([`ElementStart::new`] at `q`), and
/// the only transcendental is `sin_cos(Δφ/2)`, since `φ̄ = φ + Δφ/2`. Writes `∇̄U` into `grad` and, if given,
/// the Hessian at `q̄` (not of `∇̄U`) into `hess`; returns `U(q + Δq) − U(q)` [J]. Same DOF order and stiffness
/// tuple as [`element_energy`].
#[inline(always)]
pub fn element_discrete_gradient(
    start: &ElementStart,
    dq: &[f64; 6],
    h: f64,
    stiff: (f64, f64, f64),
    grad: &mut [f64; 6],
    hess: Option<&mut [[f64; 6]; 6]>,
) -> f64 {
    let sc = sin_cos_small(0.25 * (dq[2] + dq[5]));
    element_discrete_gradient_sc(start, dq, sc, h, stiff, grad, hess)
}

/// [`element_discrete_gradient`] with `sc = (sin, cos)` of half the change of φ, `(Δθ_a + Δθ_b)/4`, given (so
/// that a caller can evaluate them for many elements at once, e.g. by [`sin_cos_poly`]).
#[inline(always)]
pub fn element_discrete_gradient_sc(
    start: &ElementStart,
    dq: &[f64; 6],
    sc: (f64, f64),
    h: f64,
    stiff: (f64, f64, f64),
    grad: &mut [f64; 6],
    hess: Option<&mut [[f64; 6]; 6]>,
) -> f64 {
    let (ea, ga, ei) = stiff;
    let [dx, dy] = start.d;
    let [c0, s0] = start.cs;
    let [g10, g20] = start.gamma;
    let ih = 1.0 / h;
    let ddx = (dq[3] - dq[0]) * ih;
    let ddy = (dq[4] - dq[1]) * ih;
    let dkappa = (dq[5] - dq[2]) * ih;
    // half the change of φ; the midpoint angle is φ + half
    let (sh, ch) = sc;
    let cm = c0 * ch - s0 * sh;
    let sm = s0 * ch + c0 * sh;
    // midpoint strains and gradient (as element_energy at q̄)
    let dxm = dx + 0.5 * ddx;
    let dym = dy + 0.5 * ddy;
    let g1 = dxm * cm + dym * sm - 1.0;
    let g2 = -dxm * sm + dym * cm;
    let kappa = start.kappa + 0.5 * dkappa;
    let gdx = ea * g1 * cm - ga * g2 * sm;
    let gdy = ea * g1 * sm + ga * g2 * cm;
    let gphi = (ea - ga) * g1 * g2 - ga * g2;
    grad[0] = -gdx;
    grad[1] = -gdy;
    grad[3] = gdx;
    grad[4] = gdy;
    grad[2] = 0.5 * h * gphi - ei * kappa;
    grad[5] = 0.5 * h * gphi + ei * kappa;
    // energy difference from the strain differences (as element_energy_difference)
    let dc = -2.0 * sm * sh;
    let ds = 2.0 * cm * sh;
    let (c1, s1) = (c0 + dc, s0 + ds);
    let dg1 = ddx * c1 + dx * dc + ddy * s1 + dy * ds;
    let dg2 = -ddx * s1 - dx * ds + ddy * c1 + dy * dc;
    let du = 0.5 * h * (ea * dg1 * (2.0 * g10 + dg1) + ga * dg2 * (2.0 * g20 + dg2))
        + 0.5 * ei * h * dkappa * (2.0 * start.kappa + dkappa);
    let norm2: f64 = dq.iter().map(|d| d * d).sum();
    let lin: f64 = grad.iter().zip(dq).map(|(a, d)| a * d).sum();
    // branch-free (a select), so that loops over elements vectorise
    let k = if norm2 > DG_MIN_NORM2 {
        (du - lin) / norm2
    } else {
        0.0
    };
    for (a, d) in grad.iter_mut().zip(dq) {
        *a += k * d;
    }
    if let Some(hm) = hess {
        midpoint_hessian(g1, g2, cm, sm, h, stiff, hm);
    }
    du
}

/// The Hessian of one element (see [`element_energy`]) at the midpoint `q̄ = q + Δq/2` of a step, from the start
/// strains and `sc` as [`element_discrete_gradient_sc`] takes them (the iteration matrix of [`crate::sim::rod`]
/// keeps ½ of it). Writes the symmetric 6×6 Hessian into `hess`.
#[inline(always)]
pub fn element_midpoint_hessian(
    start: &ElementStart,
    dq: &[f64; 6],
    sc: (f64, f64),
    h: f64,
    stiff: (f64, f64, f64),
    hess: &mut [[f64; 6]; 6],
) {
    let [dx, dy] = start.d;
    let [c0, s0] = start.cs;
    let (sh, ch) = sc;
    let cm = c0 * ch - s0 * sh;
    let sm = s0 * ch + c0 * sh;
    let dxm = dx + 0.5 * (dq[3] - dq[0]) / h;
    let dym = dy + 0.5 * (dq[4] - dq[1]) / h;
    let g1 = dxm * cm + dym * sm - 1.0;
    let g2 = -dxm * sm + dym * cm;
    midpoint_hessian(g1, g2, cm, sm, h, stiff, hess);
}

/// `U(q + dq) − U(q)` of one element (see [`element_energy`]), computed from the strain *differences* so that
/// it carries no cancellation error when `dq` is small (the discrete gradient of [`crate::sim::rod`] divides
/// this by |dq|²). Same DOF order and stiffness tuple as [`element_energy`].
#[inline]
pub fn element_energy_difference(
    q: &[f64; 6],
    dq: &[f64; 6],
    h: f64,
    stiff: (f64, f64, f64),
) -> f64 {
    let (ea, ga, ei) = stiff;
    let dx = (q[3] - q[0]) / h;
    let dy = (q[4] - q[1]) / h;
    let ddx = (dq[3] - dq[0]) / h;
    let ddy = (dq[4] - dq[1]) / h;
    let phi = 0.5 * (q[2] + q[5]);
    let dphi = 0.5 * (dq[2] + dq[5]);
    let (s, c) = phi.sin_cos();
    let (sm, cm) = (phi + 0.5 * dphi).sin_cos();
    let sh = (0.5 * dphi).sin();
    // cos(φ+Δφ) − cos φ and sin(φ+Δφ) − sin φ without cancellation
    let dc = -2.0 * sm * sh;
    let ds = 2.0 * cm * sh;
    let (c1, s1) = (c + dc, s + ds);
    let g1 = dx * c + dy * s - 1.0;
    let g2 = -dx * s + dy * c;
    let dg1 = ddx * c1 + dx * dc + ddy * s1 + dy * ds;
    let dg2 = -ddx * s1 - dx * ds + ddy * c1 + dy * dc;
    let kappa = (q[5] - q[2]) / h;
    let dkappa = (dq[5] - dq[2]) / h;
    0.5 * h * (ea * dg1 * (2.0 * g1 + dg1) + ga * dg2 * (2.0 * g2 + dg2))
        + 0.5 * ei * h * dkappa * (2.0 * kappa + dkappa)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_derived_values() {
        let p = RodParams::default();
        p.validate().unwrap();
        DriveParams::default().validate().unwrap();
        assert!((p.ea() - 2.1e6).abs() < 1.0);
        assert!((p.ei() - 0.121).abs() < 1e-9);
        assert!((DriveParams::default().ratio() - 25.4).abs() < 1e-12);
    }

    #[test]
    fn validate_names_the_field() {
        let p = RodParams {
            poisson_ratio: 0.7,
            ..Default::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("rod.poisson_ratio") && e.contains("0.7"), "{e}");
    }

    #[test]
    fn energy_difference_equals_the_difference_of_energies() {
        // Two independent computations of U(q + dq) − U(q): from the strain differences, and by subtracting two
        // element_energy values (large dq, where the subtraction loses nothing noticeable).
        let stiff = (2.1e6, 8.1e5, 0.121);
        let h = 0.0128;
        let q = [0.1, 0.02, 0.3, 0.1 + 0.0125, 0.02 + 0.004, 0.45];
        let dq = [1e-3, -2e-3, 0.05, 3e-3, 1e-3, -0.02];
        let mut g = [0.0; 6];
        let mut q1 = q;
        for (a, d) in q1.iter_mut().zip(&dq) {
            *a += d;
        }
        let direct = element_energy(&q1, h, stiff, &mut g, None)
            - element_energy(&q, h, stiff, &mut g, None);
        let diff = element_energy_difference(&q, &dq, h, stiff);
        assert!(
            (diff - direct).abs() <= 1e-12 * direct.abs().max(1.0),
            "{diff} vs {direct}"
        );
        // and for a tiny dq it matches the gradient (first order), which the subtraction cannot resolve
        let eps = 1e-9;
        let dq_small = dq.map(|d| d * eps);
        element_energy(&q, h, stiff, &mut g, None);
        let lin: f64 = g.iter().zip(&dq_small).map(|(a, d)| a * d).sum();
        let d_small = element_energy_difference(&q, &dq_small, h, stiff);
        assert!(
            (d_small - lin).abs() <= 1e-6 * lin.abs(),
            "{d_small} vs {lin}"
        );
    }

    #[test]
    fn fused_discrete_gradient_matches_its_definition() {
        // element_discrete_gradient (start strains + one sin_cos of Δφ/2) against Gonzalez's formula assembled from
        // the two reference functions: ∇U(q̄) from element_energy at q̄ = q + Δq/2 and U(q + Δq) − U(q) from
        // element_energy_difference; and its defining identity ∇̄U·Δq = U(q + Δq) − U(q). Small and large
        // increments (|Δφ/2| above 1/8 takes f64::sin_cos), the clamped first element, and Δq = 0.
        let stiff = (2.1e6, 8.1e5, 0.121);
        let h = 0.0128;
        let q = [0.1, 0.02, 0.3, 0.1 + 0.0125, 0.02 + 0.004, 0.45];
        let q_clamped = [0.0, 0.0, 0.0, 0.0128, 1e-4, 0.02];
        for (q, scale) in [
            (q, 1.0),
            (q, 1e-4),
            (q, 1e-8),
            (q, 12.0),
            (q_clamped, 1e-3),
            (q, 0.0),
        ] {
            let mut dq = [1e-3, -2e-3, 0.05, 3e-3, 1e-3, -0.02].map(|d| d * scale);
            if q == q_clamped {
                dq[0] = 0.0;
                dq[1] = 0.0;
                dq[2] = 0.0;
            }
            let start = ElementStart::new(&q, h);
            let (mut g, mut hm) = ([0.0; 6], [[0.0; 6]; 6]);
            let du = element_discrete_gradient(&start, &dq, h, stiff, &mut g, Some(&mut hm));
            // reference
            let mut qm = q;
            for (a, d) in qm.iter_mut().zip(&dq) {
                *a += 0.5 * d;
            }
            let (mut gm, mut hr) = ([0.0; 6], [[0.0; 6]; 6]);
            element_energy(&qm, h, stiff, &mut gm, Some(&mut hr));
            let du_ref = element_energy_difference(&q, &dq, h, stiff);
            let n2: f64 = dq.iter().map(|d| d * d).sum();
            if n2 > DG_MIN_NORM2 {
                let lin: f64 = gm.iter().zip(&dq).map(|(a, d)| a * d).sum();
                for (a, d) in gm.iter_mut().zip(&dq) {
                    *a += (du_ref - lin) / n2 * d;
                }
            }
            let gscale = gm.iter().fold(1.0f64, |m, a| m.max(a.abs()));
            for k in 0..6 {
                assert!(
                    (g[k] - gm[k]).abs() <= 1e-11 * gscale,
                    "scale {scale}, ∇̄U[{k}]: {} vs {}",
                    g[k],
                    gm[k]
                );
                for j in 0..6 {
                    assert!(
                        (hm[k][j] - hr[k][j]).abs() <= 1e-12 * (1.0 + hr[k][j].abs()),
                        "scale {scale}, H[{k}][{j}]: {} vs {}",
                        hm[k][j],
                        hr[k][j]
                    );
                }
            }
            assert!(
                (du - du_ref).abs() <= 1e-13 * du_ref.abs().max(1e-30),
                "scale {scale}: ΔU {du} vs {du_ref}"
            );
            let work: f64 = g.iter().zip(&dq).map(|(a, d)| a * d).sum();
            assert!(
                (work - du).abs() <= 1e-12 * du.abs().max(1e-300) || n2 <= DG_MIN_NORM2,
                "scale {scale}: ∇̄U·Δq = {work} vs ΔU = {du}"
            );
            // the midpoint Hessian alone
            let mut hh = [[0.0; 6]; 6];
            let sc = sin_cos_small(0.25 * (dq[2] + dq[5]));
            element_midpoint_hessian(&start, &dq, sc, h, stiff, &mut hh);
            for k in 0..6 {
                for j in 0..6 {
                    assert!((hh[k][j] - hr[k][j]).abs() <= 1e-12 * (1.0 + hr[k][j].abs()));
                }
            }
        }
    }

    #[test]
    fn small_angle_sin_cos_is_within_rounding_of_libm() {
        for k in -2000..=2000 {
            let x = k as f64 * (0.2 / 2000.0);
            let (s, c) = sin_cos_small(x);
            let (sr, cr) = x.sin_cos();
            assert!(
                (s - sr).abs() <= 2.0 * f64::EPSILON * sr.abs(),
                "sin {x}: {s} vs {sr}"
            );
            assert!((c - cr).abs() <= 2.0 * f64::EPSILON, "cos {x}: {c} vs {cr}");
        }
    }

    #[test]
    fn element_gradient_and_hessian_match_finite_differences() {
        let stiff = (2.1e6, 8.1e5, 0.121);
        let h = 0.0128;
        let q = [0.1, 0.02, 0.3, 0.1 + 0.0125, 0.02 + 0.004, 0.45];
        let mut g = [0.0; 6];
        let mut hm = [[0.0; 6]; 6];
        element_energy(&q, h, stiff, &mut g, Some(&mut hm));
        for k in 0..6 {
            let eps = 1e-7;
            let (mut qp, mut qm) = (q, q);
            qp[k] += eps;
            qm[k] -= eps;
            let (mut gp, mut gm) = ([0.0; 6], [0.0; 6]);
            let ep = element_energy(&qp, h, stiff, &mut gp, None);
            let em = element_energy(&qm, h, stiff, &mut gm, None);
            let fd = (ep - em) / (2.0 * eps);
            assert!(
                (fd - g[k]).abs() <= 1e-5 * (1.0 + g[k].abs()),
                "grad {k}: {fd} vs {}",
                g[k]
            );
            for j in 0..6 {
                let fdh = (gp[j] - gm[j]) / (2.0 * eps);
                assert!(
                    (fdh - hm[j][k]).abs() <= 1e-5 * (1.0 + hm[j][k].abs()),
                    "hess {j},{k}: {fdh} vs {}",
                    hm[j][k]
                );
            }
        }
    }
}
