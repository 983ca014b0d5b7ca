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

use crate::model::shoulder::{check_range, ShoulderModelError};

/// Errors of the rod model and its simulator (bad parameters, failed implicit solve).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RodError {
    /// A parameter is non-finite or out of range (field, value and allowed range named).
    #[error("invalid rod parameter: {0}")]
    Config(#[from] ShoulderModelError),
    /// An input (command, initial state) is NaN or infinite.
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
    pub fn validate(&self) -> Result<(), RodError> {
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
    pub fn validate(&self) -> Result<(), RodError> {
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
        // d = (x_b − x_a)/h, φ = (θa + θb)/2, U = h u(d, φ) + bending.
        let dd = [[hxx, hxy], [hxy, hyy]];
        let dp = [hxp, hyp];
        let sx = [-1.0, 1.0]; // sign of node a/b in d
        for (na, &sa) in sx.iter().enumerate() {
            for (nb, &sb) in sx.iter().enumerate() {
                for i in 0..2 {
                    for j in 0..2 {
                        hm[3 * na + i][3 * nb + j] = sa * sb * dd[i][j] / h;
                    }
                    // ∂²U/∂x_{na,i}∂θ_nb = h · (sa/h) · H_dφ · ½
                    hm[3 * na + i][3 * nb + 2] = 0.5 * sa * dp[i];
                    hm[3 * nb + 2][3 * na + i] = 0.5 * sa * dp[i];
                }
                hm[3 * na + 2][3 * nb + 2] = 0.25 * h * hpp + sa * sb * ei / h;
            }
        }
    }
    energy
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
