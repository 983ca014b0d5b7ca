//! Force distribution of the actuator-redundant shoulder (paper 004, Eq 14, 16-21).
//!
//! Four legs, three DOF: `Jᵀ f = τ` (Eq 14) has a one-dimensional family of solutions. The minimum
//! 2-norm one is `f = (Jᵀ)⁺ τ` with `(Jᵀ)⁺ = J (JᵀJ)⁻¹` (Eq 16); any other solution adds a null-space
//! vector `(I − (Jᵀ)⁺ Jᵀ) f0` that changes the internal (squeeze) load but not τ. For the default
//! geometry at θ = 0 the null space is `(1, 1, 1, 1)/2`: a uniform compression preload.

use super::kinematics::normal_inverse;
use super::ShoulderModelError;
use crate::math::{Mat3x4, Mat4, Mat4x3, Vec3, Vec4};

/// `(Jᵀ)⁺ = J (JᵀJ)⁻¹` [rad/m], 4x3, given `(JᵀJ)⁻¹` (Eq 16).
pub fn transpose_pinv_with(j: &Mat4x3, normal_inv: &crate::math::Mat3) -> Mat4x3 {
    j * normal_inv
}

/// `(Jᵀ)⁺ = J (JᵀJ)⁻¹` [rad/m], 4x3 (Eq 16), or a singularity error.
pub fn transpose_pinv(j: &Mat4x3) -> Result<Mat4x3, ShoulderModelError> {
    Ok(j * normal_inverse(j)?)
}

/// `J⁺ = (JᵀJ)⁻¹ Jᵀ` [rad/m], 3x4: least-squares θ̇ from leg rates, `θ̇ = J⁺ l̇`.
pub fn jacobian_pinv(j: &Mat4x3) -> Result<Mat3x4, ShoulderModelError> {
    Ok(normal_inverse(j)? * j.transpose())
}

/// Null-space projector of Jᵀ, `P = I − (Jᵀ)⁺ Jᵀ` (4x4, symmetric, idempotent, rank 1): `Jᵀ P = 0`.
pub fn null_space_projector_with(tpinv: &Mat4x3, j: &Mat4x3) -> Mat4 {
    Mat4::identity() - tpinv * j.transpose()
}

/// Minimum 2-norm leg forces `f = (Jᵀ)⁺ τ` [N] for a generalized torque τ [N·m] (Eq 16-17), plus the
/// null-space part of the preload f0 [N]: `f = (Jᵀ)⁺ τ + (I − (Jᵀ)⁺Jᵀ) f0`, so `Jᵀ f = τ` exactly.
pub fn distribute_forces(
    j: &Mat4x3,
    torque: &Vec3,
    preload: &Vec4,
) -> Result<Vec4, ShoulderModelError> {
    let tp = transpose_pinv(j)?;
    Ok(tp * torque + null_space_projector_with(&tp, j) * preload)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::shoulder::{jacobian, ShoulderModel, ANGLE_LIMIT};
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 128, .. ProptestConfig::default() })]
        #[test]
        fn minimum_norm_solves_statics_and_beats_other_solutions(
            ax in -ANGLE_LIMIT..ANGLE_LIMIT, ay in -ANGLE_LIMIT..ANGLE_LIMIT, az in -ANGLE_LIMIT..ANGLE_LIMIT,
            tx in -20.0..20.0f64, ty in -20.0..20.0f64, tz in -20.0..20.0f64,
            n in prop::array::uniform4(-500.0..500.0f64),
        ) {
            let m = ShoulderModel::default();
            let j = jacobian(&m, &Vec3::new(ax, ay, az));
            let tau = Vec3::new(tx, ty, tz);
            let f = distribute_forces(&j, &tau, &Vec4::zeros()).unwrap();
            prop_assert!((j.transpose() * f - tau).norm() < 1e-9 * (1.0 + tau.norm()));
            // Another solution: f + null-space vector. It also solves Jᵀ f = τ but has a larger norm.
            let p = null_space_projector_with(&transpose_pinv(&j).unwrap(), &j);
            let f0 = Vec4::from(n);
            let other = f + p * f0;
            prop_assert!((j.transpose() * other - tau).norm() < 1e-9 * (1.0 + tau.norm() + f0.norm()));
            let pn = (p * f0).norm();
            if pn > 1e-6 {
                prop_assert!(other.norm() > f.norm());
                // Pythagoras: f ⟂ null space.
                prop_assert!((other.norm_squared() - f.norm_squared() - pn * pn).abs() < 1e-6 * other.norm_squared());
            }
            // Preload through distribute_forces changes the forces but not τ.
            let fp = distribute_forces(&j, &tau, &f0).unwrap();
            prop_assert!((j.transpose() * fp - tau).norm() < 1e-9 * (1.0 + tau.norm() + f0.norm()));
            // Projector: symmetric, idempotent, rank 1.
            prop_assert!((p * p - p).norm() < 1e-12);
            prop_assert!((p - p.transpose()).norm() < 1e-12);
            prop_assert!((p.trace() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn home_null_space_is_uniform_compression() {
        let m = ShoulderModel::default();
        let j = jacobian(&m, &Vec3::zeros());
        let f = distribute_forces(&j, &Vec3::zeros(), &Vec4::new(100.0, 0.0, 0.0, 0.0)).unwrap();
        for i in 0..4 {
            assert!((f[i] - 25.0).abs() < 1e-9, "{f:?}");
        }
    }
}
