//! The inextensible two-mode "Bessel" backbone (paper 002 §2.1): κ(s) = a1·2π cos 2πs + a2·2π sin 2πs, l = 1, so
//! θ(s) = a1 sin 2πs + a2(1 − cos 2πs) and the tip is J0(ρ)·(cos a2, sin a2), ρ = √(a1² + a2²).
//!
//! Derivation in our frame (tangent (cos θ, sin θ)): with φ = 2πs, a1 sin φ − a2 cos φ = ρ sin(φ − β), so
//! ∫₀¹ e^{iθ} ds = e^{i a2}·(1/2π)∫ e^{iρ sin ψ} dψ = e^{i a2} J0(ρ). Paper 002 prints (x_ee, y_ee) =
//! (cos a2, sin a2)·J0(ρ) with the same pairing, which is therefore already in our axes; the test suite checks it
//! against quadrature of x(1).

use std::f64::consts::PI;

use nalgebra::{SVector, Vector2};

use super::{check_target, BackboneError, Local, PlanarBackbone, Quadrature, Vec2};
use crate::model::special::{j0, j0_inverse};

/// Bessel coefficients (a1, a2), rad.
pub type BesselCoeffs = SVector<f64, 2>;

/// The Bessel parametrization (paper 002 §2.1). x(s) for s < 1 by quadrature, the tip in closed form.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Bessel {
    quad: Quadrature,
}

impl Bessel {
    /// A model with the default quadrature (8 panels × 8 points).
    pub fn new() -> Self {
        Self::default()
    }

    /// A model with a given quadrature for x(s).
    pub fn with_quadrature(quad: Quadrature) -> Self {
        Self { quad }
    }

    /// IK by the restricted inverse of J0 (paper 002 §2.1): ρ = J0⁻¹(|x|) ∈ [0, j₀,₁], a2 = atan2(y, x),
    /// a1 = +√(ρ² − a2²). Of the family (±a1, and the other J0 branches) this returns a1 ≥ 0 on the first branch,
    /// so IK(FK(a)) = a for a1 ≥ 0, ρ ≤ j₀,₁ (= 2.4048). Errors: |x| > 1 ([`BackboneError::BeyondLength`]),
    /// |atan2(y, x)| > ρ ([`BackboneError::BesselBranch`]: the target is not on this branch), non-finite.
    pub fn ik_tip(&self, target: &Vec2) -> Result<BesselCoeffs, BackboneError> {
        check_target(target.as_slice())?;
        let r = target.norm();
        let rho = j0_inverse(r).ok_or(BackboneError::BeyondLength {
            distance: r,
            length: 1.0,
        })?;
        let a2 = target.y.atan2(target.x);
        let d = rho * rho - a2 * a2;
        if d < 0.0 {
            return Err(BackboneError::BesselBranch {
                angle: a2.abs(),
                rho,
            });
        }
        Ok(Vector2::new(d.sqrt(), a2))
    }
}

impl PlanarBackbone<2> for Bessel {
    fn local(&self, s: f64, a: &BesselCoeffs) -> Local<2> {
        let sn = (2.0 * PI * s).sin();
        let one_minus_cos = 2.0 * (PI * s).sin().powi(2);
        Local {
            theta: a[0] * sn + a[1] * one_minus_cos,
            ext: 1.0,
            dtheta: Vector2::new(sn, one_minus_cos),
            dext: Vector2::zeros(),
        }
    }

    fn quadrature(&self) -> &Quadrature {
        &self.quad
    }

    /// Closed form J0(ρ)(cos a2, sin a2) (paper 002 §2.1).
    fn tip(&self, a: &BesselCoeffs) -> Vec2 {
        let rho = a[0].hypot(a[1]);
        let (sn, cs) = a[1].sin_cos();
        Vector2::new(cs, sn) * j0(rho)
    }
}
