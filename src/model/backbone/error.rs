//! Typed errors of the backbone models: unreachable targets, infeasible coefficients, bad configuration.

/// Why a backbone evaluation or inverse kinematics refused (every variant names the numbers involved).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackboneError {
    /// Target farther from the base than an inextensible backbone of length `length` (m, unit length) reaches.
    #[error("|tip| = {distance} exceeds the inextensible length {length}")]
    BeyondLength {
        /// |target| (m, backbone lengths).
        distance: f64,
        /// Arc length of the backbone (m, backbone lengths).
        length: f64,
    },
    /// Arc IK (paper 000 Eq 36-41): a target on the negative x axis would need a1 = ±2π and an infinite length.
    #[error("tip target ({x}, {y}) is on the negative x axis: the arc would need a1 = ±2π and an infinite length")]
    ArcBehindBase {
        /// Target x (m).
        x: f64,
        /// Target y (m).
        y: f64,
    },
    /// Arc IK: the target is the base itself (a zero-length backbone).
    #[error("tip target at the base (|tip| = {distance}): the arc would have zero length")]
    ArcAtBase {
        /// |target| (m).
        distance: f64,
    },
    /// Bessel IK (paper 002 §2.1): on the restricted branch ρ = J0⁻¹(|tip|) ∈ [0, j₀,₁] the direction a2 = atan2(y, x)
    /// must satisfy |a2| ≤ ρ (a1² = ρ² − a2² ≥ 0).
    #[error("bessel IK: direction |atan2(y, x)| = {angle} rad exceeds rho = J0^-1(|tip|) = {rho} on the restricted branch")]
    BesselBranch {
        /// |atan2(y, x)| (rad).
        angle: f64,
        /// J0⁻¹(|tip|) (rad).
        rho: f64,
    },
    /// A coefficient is NaN or infinite.
    #[error("coefficient a[{index}] = {value} is not finite")]
    NonFiniteCoefficient {
        /// Index into the coefficient vector.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A target component is NaN or infinite.
    #[error("target component {index} = {value} is not finite")]
    NonFiniteTarget {
        /// 0 = x, 1 = y, 2 = z.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The extension l(s) = 1 + ε(s) must stay positive (the backbone cannot fold back on its own length).
    #[error("extension l(s = {s}) = {value} is not positive")]
    NonPositiveExtension {
        /// Curve parameter where it fails (unitless, [0, 1]).
        s: f64,
        /// l(s) (unitless stretch).
        value: f64,
    },
    /// Damped least squares did not reach the tolerance.
    #[error("IK did not converge: residual {residual} after {iterations} iterations (tolerance {tolerance})")]
    NotConverged {
        /// Final |target − tip| (m).
        residual: f64,
        /// Iterations used.
        iterations: usize,
        /// Requested tolerance (m).
        tolerance: f64,
    },
    /// A configuration value outside its allowed range.
    #[error("bad configuration: {field} = {value}, allowed {allowed}")]
    Config {
        /// Field name.
        field: &'static str,
        /// Value given.
        value: f64,
        /// Allowed range, in words.
        allowed: &'static str,
    },
    /// A tunnel-manoeuvre coefficient is infeasible for its tunnel ([`super::slither::Slither`]).
    #[error(transparent)]
    Tunnel(#[from] super::tunnel::TunnelError),
    /// The tip Jacobian is singular: tip rates cannot be mapped to coefficient rates here.
    #[error("tip Jacobian is singular (|det| = {det:e}): the tip cannot move in every direction at this shape")]
    SingularJacobian {
        /// |det J| (m² per unit coefficient²).
        det: f64,
    },
    /// Module frame buffer too short.
    #[error("module buffer length {len}: need n + 1 >= 2 entries for n modules")]
    Buffer {
        /// Length given.
        len: usize,
    },
}
