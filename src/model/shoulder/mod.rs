//! The hydraulic shoulder: a 3-DOF spherical parallel manipulator driven by four hydraulic legs
//! (paper 004, *Robust position control of a 3-DOF actuator-redundant spherical parallel manipulator*).
//!
//! Pure physics, fixed-size nalgebra types, no allocation, no I/O.
//!
//! # Frames and conventions
//! - Base frame {A}: origin at the rotation centre C (the passive spherical joint), `z` normal to the plane
//!   of the four base points A1..A4 (which contains C), `x` along the bisector of the angle A1-C-A4
//!   (paper §III, Fig. 2).
//! - Platform frame {B}: attached to the platform, axes aligned with {A} at θ = 0. Its centre P sits at
//!   `R·(0, 0, h)` with `h = platform_offset` (papers README), i.e. the platform rotates about C.
//! - Generalized coordinates θ = (θx, θy, θz) [rad], `R = Rx(θx)·Ry(θy)·Rz(θz)` (paper Eq 2), each limited
//!   to ±π/6 ([`ANGLE_LIMIT`]).
//! - Leg i (1..4) runs from base point A_i to platform point B_i; length `l_i = |R·b_i − a_i|` [m].
//!   Leg forces are positive in compression (the leg pushes the platform away from the base), so
//!   the generalized torque is `τ = Jᵀ f` with `J = ∂l/∂θ` (virtual work, see [`dynamics`]).
//!
//! # Submodules
//! - [`kinematics`]: rotation, leg lengths (Eq 4-7), the 4x3 Jacobian (Eq 8), forward kinematics.
//! - [`dynamics`]: Lagrangian dynamics in θ (Eq 9-15): M, Coriolis C (Christoffel), G, N.
//! - [`forces`]: minimum 2-norm force distribution and its null-space projector (Eq 16-21).

pub mod dynamics;
pub mod forces;
pub mod kinematics;

pub use dynamics::*;
pub use forces::*;
pub use kinematics::*;

use crate::math::{Mat3, Vec3};

/// Orientation limit of each Euler angle [rad]: the workspace is |θ_j| ≤ π/6 (paper §II).
pub const ANGLE_LIMIT: f64 = std::f64::consts::FRAC_PI_6;

/// Errors of the shoulder model: bad parameters and forward-kinematics failures.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ShoulderModelError {
    /// A parameter is non-finite or outside its allowed range.
    #[error("{0}")]
    Range(#[from] RangeError),
    /// An input vector has a NaN or infinite component.
    #[error("{field} has a non-finite component")]
    NonFinite {
        /// Input name (e.g. `lengths`).
        field: &'static str,
    },
    /// Gauss–Newton forward kinematics did not converge.
    #[error("forward kinematics did not converge after {iterations} iterations (last step {step} rad, residual {residual} m)")]
    FkNotConverged {
        /// Iterations spent.
        iterations: u32,
        /// Norm of the last Gauss–Newton step [rad].
        step: f64,
        /// Residual norm |l(θ) − l_meas| at the last iterate [m].
        residual: f64,
    },
    /// The forward-kinematics solution lies outside ±(π/6 + margin).
    #[error(
        "forward kinematics left the workspace: angle[{axis}] = {value} rad outside ±{limit} rad"
    )]
    FkOutOfWorkspace {
        /// Axis index (0 = x, 1 = y, 2 = z).
        axis: usize,
        /// The solved angle [rad].
        value: f64,
        /// The allowed bound π/6 + margin [rad].
        limit: f64,
    },
    /// JᵀJ is not invertible (kinematic singularity).
    #[error("the leg Jacobian is singular (det JᵀJ = {det})")]
    Singular {
        /// Determinant of JᵀJ [m⁶/rad⁶].
        det: f64,
    },
}

pub use crate::model::range::{check_range, RangeError};

/// Geometry of the hydraulic shoulder (paper Eq 5-6, Fig. 2), all lengths in metres, angles in radians.
///
/// Base points in {A} (paper Eq 5, in the plane z = 0 of the rotation centre C):
/// `a1 = ( la sinα, −lb cosα, 0)`, `a2 = (−la sinα, −lb cosα, 0)`,
/// `a3 = (−la sinα,  lb cosα, 0)`, `a4 = ( la sinα,  lb cosα, 0)`.
/// Legs 1-2 (the −y side of the base) attach to platform point 1 = `(0, −lp, −lh)` in {B}, legs 3-4
/// (the +y side) to platform point 2 = `(0, +lp, −lh)`; so no leg crosses the mid-plane y = 0 at θ = 0.
/// In the C-centred body frame the platform points are `b1,2 = (0, ∓lp, h − lh)` with
/// `h = platform_offset`.
///
/// Degeneracy: every row of the Jacobian of the legs on platform point k is orthogonal to `R·b_k`; if
/// `h = lh` the two platform points are antiparallel through C and a spin about the line through them is
/// not actuated (J loses rank). [`ShoulderGeometry::validate`] therefore requires `h − lh ≥ 0.01 m`.
/// With the README defaults `h − lh = 0.10 m = lp`, the points are 90° apart seen from C and J is
/// orthogonal-column at θ = 0 (condition number 1).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShoulderGeometry {
    /// Base half-extent along the diagonal for x (`la`, m): |a_i.x| = la·sinα.
    pub la: f64,
    /// Base half-extent along the diagonal for y (`lb`, m): |a_i.y| = lb·cosα.
    pub lb: f64,
    /// Base angle α (rad) between the y axis and C→A_i (paper Eq 5).
    pub alpha: f64,
    /// Half distance between the two platform points (`lp`, m).
    pub lp: f64,
    /// Depth of the platform points below the platform centre P, along −z_B (`lh`, m).
    pub lh: f64,
    /// Distance from C to the platform centre P along z_B (`h`, m): P = R·(0, 0, h).
    pub platform_offset: f64,
}

impl Default for ShoulderGeometry {
    /// Papers README values: la = lb = 0.20 m, α = 45°, lp = 0.10 m, lh = 0.05 m, h = 0.15 m.
    fn default() -> Self {
        Self {
            la: 0.20,
            lb: 0.20,
            alpha: std::f64::consts::FRAC_PI_4,
            lp: 0.10,
            lh: 0.05,
            platform_offset: 0.15,
        }
    }
}

impl ShoulderGeometry {
    /// Check every field: lengths in [1 mm, 10 m], α in [1°, 89°], `lh` in [0, 10 m] and
    /// `platform_offset` in [lh + 0.01 m, 10 m] (see the degeneracy note on the type).
    pub fn validate(&self) -> Result<(), RangeError> {
        check_range("geometry.la", self.la, 1e-3, 10.0)?;
        check_range("geometry.lb", self.lb, 1e-3, 10.0)?;
        check_range(
            "geometry.alpha",
            self.alpha,
            1f64.to_radians(),
            89f64.to_radians(),
        )?;
        check_range("geometry.lp", self.lp, 1e-3, 10.0)?;
        check_range("geometry.lh", self.lh, 0.0, 10.0)?;
        check_range(
            "geometry.platform_offset",
            self.platform_offset,
            self.lh + 0.01,
            10.0,
        )
    }

    /// Base points a_1..a_4 in {A} [m] (paper Eq 5), one per leg.
    pub fn base_points(&self) -> [Vec3; 4] {
        let x = self.la * self.alpha.sin();
        let y = self.lb * self.alpha.cos();
        [
            Vec3::new(x, -y, 0.0),
            Vec3::new(-x, -y, 0.0),
            Vec3::new(-x, y, 0.0),
            Vec3::new(x, y, 0.0),
        ]
    }

    /// Platform attachment point of each leg, in the platform frame but measured from C [m]:
    /// `b_i = (0, 0, h) + p_i` with `p_1 = p_2 = (0, −lp, −lh)`, `p_3 = p_4 = (0, lp, −lh)` (paper Eq 6).
    pub fn platform_points(&self) -> [Vec3; 4] {
        let z = self.platform_offset - self.lh;
        let b1 = Vec3::new(0.0, -self.lp, z);
        let b2 = Vec3::new(0.0, self.lp, z);
        [b1, b1, b2, b2]
    }

    /// Platform centre P in the platform frame, measured from C: `(0, 0, h)` [m].
    pub fn centre(&self) -> Vec3 {
        Vec3::new(0.0, 0.0, self.platform_offset)
    }
}

/// Mass properties of the moving platform (the hydraulic legs' own masses are neglected: they are
/// small against the platform and mostly base-mounted; the model is the single rigid body of
/// paper Eq 10-11).
///
/// Defaults: a 5 kg aluminium disc of radius 0.12 m and thickness 0.02 m centred on P:
/// `Ixx = Iyy = m(3r² + t²)/12 = 0.01817 kg·m²`, `Izz = m r²/2 = 0.036 kg·m²`; gravity `(0, 0, −9.81)`
/// m/s² in {A} (base horizontal, platform above C, so θ = 0 is an unstable, inverted-pendulum
/// equilibrium that the legs must hold).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShoulderInertia {
    /// Platform mass [kg]; its centre of mass is the platform centre P.
    pub mass: f64,
    /// Inertia tensor about P in the platform frame {B} [kg·m²].
    pub inertia: Mat3,
    /// Gravity acceleration in the base frame {A} [m/s²].
    pub gravity: Vec3,
}

impl Default for ShoulderInertia {
    fn default() -> Self {
        let m = 5.0;
        let r: f64 = 0.12;
        let t: f64 = 0.02;
        let ixx = m * (3.0 * r * r + t * t) / 12.0;
        let izz = m * r * r / 2.0;
        Self {
            mass: m,
            inertia: Mat3::from_diagonal(&Vec3::new(ixx, ixx, izz)),
            gravity: Vec3::new(0.0, 0.0, -9.81),
        }
    }
}

impl ShoulderInertia {
    /// Check: mass in (0, 1000] kg, inertia finite, symmetric (1e-9 relative) and positive definite,
    /// gravity finite with |g| ≤ 100 m/s².
    pub fn validate(&self) -> Result<(), RangeError> {
        check_range("inertia.mass", self.mass, 1e-6, 1000.0)?;
        let scale = self.inertia.norm().max(1e-12);
        let asym = (self.inertia - self.inertia.transpose()).norm() / scale;
        check_range("inertia.inertia (asymmetry)", asym, 0.0, 1e-9)?;
        let min_eig = self.inertia.symmetric_eigenvalues().min();
        check_range("inertia.inertia (smallest eigenvalue)", min_eig, 1e-12, 1e6)?;
        check_range("inertia.gravity (norm)", self.gravity.norm(), 0.0, 100.0)
    }

    /// Return a copy with mass and inertia multiplied by `scale` (model mismatch studies).
    pub fn scaled(&self, scale: f64) -> Self {
        Self {
            mass: self.mass * scale,
            inertia: self.inertia * scale,
            gravity: self.gravity,
        }
    }
}

/// Complete shoulder model: geometry plus mass properties. `Copy`, immutable, all methods pure.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ShoulderModel {
    /// Kinematic geometry.
    pub geometry: ShoulderGeometry,
    /// Platform mass properties.
    pub inertia: ShoulderInertia,
}

impl ShoulderModel {
    /// Validate geometry and inertia.
    pub fn validate(&self) -> Result<(), RangeError> {
        self.geometry.validate()?;
        self.inertia.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate() {
        ShoulderModel::default().validate().unwrap();
    }

    #[test]
    fn validate_names_field_value_and_range() {
        let g = ShoulderGeometry {
            platform_offset: 0.05,
            ..Default::default()
        };
        let err = g.validate().unwrap_err();
        assert_eq!(err.field, "geometry.platform_offset");
        assert_eq!(err.value, 0.05);
        assert!((err.min - 0.06).abs() < 1e-12);
        let msg = err.to_string();
        assert!(msg.contains("geometry.platform_offset") && msg.contains("0.05"));
        let g = ShoulderGeometry {
            la: f64::NAN,
            ..Default::default()
        };
        assert!(g.validate().is_err());
        let i = ShoulderInertia {
            mass: -1.0,
            ..Default::default()
        };
        assert!(i.validate().is_err());
    }

    #[test]
    fn legs_one_two_share_platform_point_on_their_side() {
        let g = ShoulderGeometry::default();
        let a = g.base_points();
        let b = g.platform_points();
        for i in 0..4 {
            // Base point and platform point on the same side of the mid-plane y = 0.
            assert!(a[i].y * b[i].y > 0.0, "leg {} crosses the mid-plane", i + 1);
        }
        assert_eq!(b[0], b[1]);
        assert_eq!(b[2], b[3]);
    }
}
