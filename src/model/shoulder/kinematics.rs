//! Kinematics of the hydraulic shoulder (paper 004, Eq 1-8): rotation, leg lengths, the 4x3 leg
//! Jacobian ∂l/∂θ and forward kinematics from the four LVDT lengths.

use super::{ShoulderModel, ShoulderModelError, ANGLE_LIMIT};
#[cfg(test)]
use crate::math::Mat4;
use crate::math::{Mat3, Mat4x3, Vec3, Vec4};

/// Platform rotation `R = Rx(θx)·Ry(θy)·Rz(θz)` (paper Eq 2), θ in rad, maps {B} to {A}.
pub fn rotation(angles: &Vec3) -> Mat3 {
    let (sx, cx) = angles.x.sin_cos();
    let (sy, cy) = angles.y.sin_cos();
    let (sz, cz) = angles.z.sin_cos();
    let rx = Mat3::new(1.0, 0.0, 0.0, 0.0, cx, -sx, 0.0, sx, cx);
    let ry = Mat3::new(cy, 0.0, sy, 0.0, 1.0, 0.0, -sy, 0.0, cy);
    let rz = Mat3::new(cz, -sz, 0.0, sz, cz, 0.0, 0.0, 0.0, 1.0);
    rx * ry * rz
}

/// Spatial angular-velocity map E(θ): `ω_A = E(θ)·θ̇` [rad/s] in the base frame, for
/// `R = Rx·Ry·Rz`. Columns: `e_x`, `Rx·e_y`, `Rx·Ry·e_z`; `det E = cos θy` (singular only at
/// θy = ±π/2, far outside the ±π/6 workspace). Also `∂R/∂θ_j = [E_j]×·R`.
pub fn spatial_rate_map(angles: &Vec3) -> Mat3 {
    let (sx, cx) = angles.x.sin_cos();
    let (sy, cy) = angles.y.sin_cos();
    Mat3::new(1.0, 0.0, sy, 0.0, cx, -sx * cy, 0.0, sx, cx * cy)
}

/// Body angular-velocity map E_b(θ) = Rᵀ·E(θ): `ω_B = E_b(θ)·θ̇` [rad/s] in the platform frame.
/// Depends on θy, θz only:
/// `E_b = [[cy cz, sz, 0], [−cy sz, cz, 0], [sy, 0, 1]]`.
pub fn body_rate_map(angles: &Vec3) -> Mat3 {
    let (sy, cy) = angles.y.sin_cos();
    let (sz, cz) = angles.z.sin_cos();
    Mat3::new(cy * cz, sz, 0.0, -cy * sz, cz, 0.0, sy, 0.0, 1.0)
}

/// Partial derivatives ∂E_b/∂θ_j, j = x, y, z (∂/∂θx = 0).
pub fn body_rate_map_derivatives(angles: &Vec3) -> [Mat3; 3] {
    let (sy, cy) = angles.y.sin_cos();
    let (sz, cz) = angles.z.sin_cos();
    [
        Mat3::zeros(),
        Mat3::new(-sy * cz, 0.0, 0.0, sy * sz, 0.0, 0.0, cy, 0.0, 0.0),
        Mat3::new(-cy * sz, cz, 0.0, -cy * cz, -sz, 0.0, 0.0, 0.0, 0.0),
    ]
}

/// Leg vectors `l_i s_i = R·b_i − a_i` in {A} [m] (paper Eq 4), one per leg.
pub fn leg_vectors(model: &ShoulderModel, angles: &Vec3) -> [Vec3; 4] {
    let r = rotation(angles);
    let a = model.geometry.base_points();
    let b = model.geometry.platform_points();
    [
        r * b[0] - a[0],
        r * b[1] - a[1],
        r * b[2] - a[2],
        r * b[3] - a[3],
    ]
}

/// Leg lengths `l_i(θ) = |R·b_i − a_i|` [m] (inverse kinematics, paper Eq 4-7).
pub fn leg_lengths(model: &ShoulderModel, angles: &Vec3) -> Vec4 {
    let v = leg_vectors(model, angles);
    Vec4::new(v[0].norm(), v[1].norm(), v[2].norm(), v[3].norm())
}

/// Leg lengths and the analytic Jacobian `J_ij = ∂l_i/∂θ_j` [m/rad] (paper Eq 8, written in Euler-angle
/// rates rather than ω): with the unit leg direction `s_i`, `l̇_i = s_i·(ω × R b_i) = (R b_i × s_i)·ω`
/// and `ω = E(θ) θ̇`, so row i of J is `(R b_i × s_i)ᵀ E(θ)`.
pub fn lengths_and_jacobian(model: &ShoulderModel, angles: &Vec3) -> (Vec4, Mat4x3) {
    let r = rotation(angles);
    let e = spatial_rate_map(angles);
    let a = model.geometry.base_points();
    let b = model.geometry.platform_points();
    let mut l = Vec4::zeros();
    let mut j = Mat4x3::zeros();
    for i in 0..4 {
        let rb = r * b[i];
        let v = rb - a[i];
        let li = v.norm();
        l[i] = li;
        let row = (rb.cross(&v) / li).transpose() * e;
        j.set_row(i, &row);
    }
    (l, j)
}

/// The leg Jacobian `J(θ) = ∂l/∂θ` [m/rad], 4x3 (paper Eq 8); see [`lengths_and_jacobian`].
pub fn jacobian(model: &ShoulderModel, angles: &Vec3) -> Mat4x3 {
    lengths_and_jacobian(model, angles).1
}

/// `(JᵀJ)⁻¹` [rad²/m²] or a [`ShoulderModelError::Singular`] error.
pub fn normal_inverse(j: &Mat4x3) -> Result<Mat3, ShoulderModelError> {
    let jtj = j.transpose() * j;
    let det = jtj.determinant();
    // Scale-aware threshold: det relative to (trace/3)³.
    let scale = (jtj.trace() / 3.0).powi(3);
    if !(det.is_finite() && scale > 0.0 && det > 1e-12 * scale) {
        return Err(ShoulderModelError::Singular { det });
    }
    jtj.try_inverse()
        .ok_or(ShoulderModelError::Singular { det })
}

/// Options of the Gauss–Newton forward kinematics.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FkOptions {
    /// Maximum Gauss–Newton iterations.
    pub max_iterations: u32,
    /// Convergence when the step norm falls below this [rad].
    pub step_tolerance: f64,
    /// The solution is accepted within ±(π/6 + margin) [rad] (the plant may overshoot the nominal
    /// workspace a little while the controller recovers).
    pub margin: f64,
}

impl Default for FkOptions {
    /// 30 iterations, 1e-12 rad step tolerance, 0.2 rad margin (beyond the plant's mechanical stops at
    /// π/6 + 0.15 rad, so the controller can still estimate, and recover, a platform that fell onto them).
    fn default() -> Self {
        Self {
            max_iterations: 30,
            step_tolerance: 1e-12,
            margin: 0.2,
        }
    }
}

/// Result of [`forward_kinematics`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkSolution {
    /// Least-squares orientation θ [rad].
    pub angles: Vec3,
    /// Residual norm `|l(θ) − l_meas|` [m]. Four sensors for three DOF: with consistent lengths this
    /// is ~0; a large residual flags a faulty LVDT (a single-leg offset δ shows up as
    /// `|(I − J J⁺) δ|`, ≈ |δ|/2 near θ = 0 for the default geometry).
    pub residual: f64,
    /// Gauss–Newton iterations used.
    pub iterations: u32,
    /// Leg Jacobian at the solution (reused by the controller).
    pub jacobian: Mat4x3,
    /// `(JᵀJ)⁻¹` at the solution.
    pub normal_inverse: Mat3,
}

/// Forward kinematics: the θ minimizing `|l(θ) − lengths|²`, by Gauss–Newton
/// `Δθ = (JᵀJ)⁻¹ Jᵀ (l_meas − l(θ))` warm-started at `initial` (the last estimate), with step
/// halving when the cost increases and iterates confined to ±π/3 (the Euler map is regular there).
///
/// Errors: non-finite input, singular J, no convergence in `max_iterations`, or a solution outside
/// ±(π/6 + margin).
pub fn forward_kinematics(
    model: &ShoulderModel,
    lengths: &Vec4,
    initial: &Vec3,
    opts: &FkOptions,
) -> Result<FkSolution, ShoulderModelError> {
    if !lengths.iter().all(|x| x.is_finite()) {
        return Err(ShoulderModelError::NonFinite { field: "lengths" });
    }
    let box_limit = 2.0 * ANGLE_LIMIT;
    let clamp = |v: Vec3| v.map(|x| x.clamp(-box_limit, box_limit));
    let mut theta = if initial.iter().all(|x| x.is_finite()) {
        clamp(*initial)
    } else {
        Vec3::zeros()
    };
    let (l0, mut j) = lengths_and_jacobian(model, &theta);
    let mut r = lengths - l0;
    let mut cost = r.norm_squared();
    let mut iterations = 0;
    let mut step_norm = f64::INFINITY;
    loop {
        let ninv = normal_inverse(&j)?;
        if step_norm <= opts.step_tolerance {
            let limit = ANGLE_LIMIT + opts.margin;
            for axis in 0..3 {
                if theta[axis].abs() > limit {
                    return Err(ShoulderModelError::FkOutOfWorkspace {
                        axis,
                        value: theta[axis],
                        limit,
                    });
                }
            }
            return Ok(FkSolution {
                angles: theta,
                residual: cost.sqrt(),
                iterations,
                jacobian: j,
                normal_inverse: ninv,
            });
        }
        if iterations >= opts.max_iterations {
            return Err(ShoulderModelError::FkNotConverged {
                iterations,
                step: step_norm,
                residual: cost.sqrt(),
            });
        }
        iterations += 1;
        let step = ninv * (j.transpose() * r);
        let mut scale = 1.0;
        let mut accepted = false;
        for _ in 0..8 {
            let cand = clamp(theta + step * scale);
            let (lc, jc) = lengths_and_jacobian(model, &cand);
            let rc = lengths - lc;
            let cc = rc.norm_squared();
            // Accept any non-increasing cost (equality happens at machine precision).
            if cc <= cost || !cost.is_finite() {
                step_norm = (cand - theta).norm();
                theta = cand;
                j = jc;
                r = rc;
                cost = cc;
                accepted = true;
                break;
            }
            scale *= 0.5;
        }
        if !accepted {
            // No descent possible: we are at the (noise-limited) minimum to machine precision.
            step_norm = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn grid(n: usize) -> impl Iterator<Item = Vec3> {
        let lim = ANGLE_LIMIT;
        let v = move |k: usize| -lim + 2.0 * lim * k as f64 / (n - 1) as f64;
        (0..n).flat_map(move |i| {
            (0..n).flat_map(move |j| (0..n).map(move |k| Vec3::new(v(i), v(j), v(k))))
        })
    }

    #[test]
    fn rotation_is_rx_ry_rz_and_derivative_matches_spatial_rate_map() {
        let th = Vec3::new(0.3, -0.2, 0.4);
        let r = rotation(&th);
        let rx = nalgebra::Rotation3::from_axis_angle(&Vec3::x_axis(), th.x);
        let ry = nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), th.y);
        let rz = nalgebra::Rotation3::from_axis_angle(&Vec3::z_axis(), th.z);
        assert!((r - (rx * ry * rz).into_inner()).norm() < 1e-14);
        // ∂R/∂θ_j ≈ [E_j]× R by central differences.
        let e = spatial_rate_map(&th);
        let eb = body_rate_map(&th);
        assert!((eb - r.transpose() * e).norm() < 1e-14);
        let h = 1e-6;
        for jx in 0..3 {
            let mut d = Vec3::zeros();
            d[jx] = h;
            let dr = (rotation(&(th + d)) - rotation(&(th - d))) / (2.0 * h);
            let w = dr * r.transpose();
            let skew = e.column(jx).cross_matrix();
            assert!((w - skew).norm() < 1e-8, "axis {jx}");
            let deb = (body_rate_map(&(th + d)) - body_rate_map(&(th - d))) / (2.0 * h);
            assert!((deb - body_rate_map_derivatives(&th)[jx]).norm() < 1e-8);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, .. ProptestConfig::default() })]
        #[test]
        fn jacobian_matches_central_differences(
            ax in -ANGLE_LIMIT..ANGLE_LIMIT, ay in -ANGLE_LIMIT..ANGLE_LIMIT, az in -ANGLE_LIMIT..ANGLE_LIMIT
        ) {
            let m = ShoulderModel::default();
            let th = Vec3::new(ax, ay, az);
            let j = jacobian(&m, &th);
            let h = 1e-6;
            for c in 0..3 {
                let mut d = Vec3::zeros();
                d[c] = h;
                let fd = (leg_lengths(&m, &(th + d)) - leg_lengths(&m, &(th - d))) / (2.0 * h);
                for i in 0..4 {
                    prop_assert!((fd[i] - j[(i, c)]).abs() < 1e-9, "J[{i},{c}] = {} vs fd {}", j[(i, c)], fd[i]);
                }
            }
        }
    }

    #[test]
    fn home_lengths_match_hand_computation() {
        // At θ = 0: a1 = (0.2 sin45, −0.2 cos45, 0), b1 = (0, −0.1, 0.1):
        // l² = 0.1414² + (0.1414 − 0.1)² + 0.1² = 0.031716 m².
        let m = ShoulderModel::default();
        let l = leg_lengths(&m, &Vec3::zeros());
        let s = 0.2 * std::f64::consts::FRAC_1_SQRT_2;
        let expected = (s * s + (s - 0.1).powi(2) + 0.01_f64).sqrt();
        for i in 0..4 {
            assert!((l[i] - expected).abs() < 1e-15);
        }
    }

    fn ratio(j: &Mat4x3) -> f64 {
        let sv = j.singular_values();
        sv.min() / sv.max()
    }

    #[test]
    fn angular_velocity_jacobian_well_conditioned_over_workspace() {
        // Papers README claim for the Eq 8 Jacobian (l̇ = J_ω ω): σ_min/σ_max ≥ 0.4 over ±π/6.
        let m = ShoulderModel::default();
        let mut worst = (f64::INFINITY, Vec3::zeros());
        for th in grid(13) {
            let j = jacobian(&m, &th);
            let jw = j * spatial_rate_map(&th).try_inverse().unwrap();
            let r = ratio(&jw);
            if r < worst.0 {
                worst = (r, th);
            }
        }
        eprintln!(
            "worst σmin/σmax of J_ω over ±π/6 grid: {:.4} at {:?}",
            worst.0, worst.1
        );
        assert!(worst.0 >= 0.4, "worst ratio {worst:?}");
    }

    #[test]
    fn euler_jacobian_conditioning_bounded_by_euler_map() {
        // J = J_ω E(θ), so ratio(J) ≥ ratio(J_ω)·ratio(E), and E's singular values are
        // √(1 ± sin θy) and 1: ratio(E) ≥ √((1 − sin π/6)/(1 + sin π/6)) = 1/√3. ∂l/∂θ itself falls
        // below 0.4 at the corners of the ±π/6 cube (reported, not a defect of the legs).
        let m = ShoulderModel::default();
        let mut worst = (f64::INFINITY, Vec3::zeros());
        for th in grid(13) {
            let j = jacobian(&m, &th);
            let e = spatial_rate_map(&th);
            let sve = e.singular_values();
            let re = sve.min() / sve.max();
            let sin_y = th.y.sin().abs();
            let expected_re = ((1.0 - sin_y) / (1.0 + sin_y)).sqrt();
            assert!(
                (re - expected_re).abs() < 1e-9,
                "ratio(E) {re} vs {expected_re}"
            );
            let jw = j * e.try_inverse().unwrap();
            assert!(ratio(&j) >= ratio(&jw) * re - 1e-12);
            if ratio(&j) < worst.0 {
                worst = (ratio(&j), th);
            }
        }
        eprintln!(
            "worst σmin/σmax of ∂l/∂θ over ±π/6 grid: {:.4} at {:?}",
            worst.0, worst.1
        );
        assert!(worst.0 >= 0.4 / 3f64.sqrt());
    }

    #[test]
    fn fk_inverts_ik_over_grid() {
        let m = ShoulderModel::default();
        let opts = FkOptions::default();
        let mut worst = 0.0f64;
        let mut max_iter = 0;
        for th in grid(9) {
            let l = leg_lengths(&m, &th);
            // Cold start at home and warm start near the answer.
            for start in [Vec3::zeros(), th + Vec3::new(0.01, -0.01, 0.01)] {
                let s = forward_kinematics(&m, &l, &start, &opts).unwrap();
                worst = worst.max((s.angles - th).amax());
                max_iter = max_iter.max(s.iterations);
                assert!(s.residual < 1e-12);
            }
        }
        eprintln!("FK(IK) worst error {worst:e} rad, max iterations {max_iter}");
        assert!(worst < 1e-10);
    }

    #[test]
    fn fk_residual_flags_single_leg_offset() {
        let m = ShoulderModel::default();
        let opts = FkOptions::default();
        // Small offset for the linear identity (second-order terms are ~50 m⁻¹·δ relative),
        // realistic 2 mm offset for detectability.
        let (small, fault) = (1e-4, 2e-3);
        let mut min_ratio = f64::INFINITY;
        let mut inner_min = f64::INFINITY;
        for th in grid(5) {
            let l = leg_lengths(&m, &th);
            let clean = forward_kinematics(&m, &l, &th, &opts).unwrap();
            // Linear prediction: the residual is the part of the offset outside range(J),
            // |(I − J J⁺) δ| — computed from the projector, independently of the Gauss–Newton solve.
            let j = jacobian(&m, &th);
            let p =
                Mat4::identity() - j * (j.transpose() * j).try_inverse().unwrap() * j.transpose();
            for leg in 0..4 {
                let mut delta = Vec4::zeros();
                delta[leg] = small;
                let s = forward_kinematics(&m, &(l + delta), &th, &opts).unwrap();
                let predicted = (p * delta).norm();
                assert!(
                    (s.residual - predicted).abs() < 0.02 * predicted,
                    "leg {leg} at {th:?}: residual {} vs predicted {predicted}",
                    s.residual
                );
                delta[leg] = fault;
                let s = forward_kinematics(&m, &(l + delta), &th, &opts).unwrap();
                assert!(s.residual > 1e6 * clean.residual.max(1e-15));
                if th.amax() <= 0.5 * ANGLE_LIMIT + 1e-12 {
                    inner_min = inner_min.min(s.residual / fault);
                }
                min_ratio = min_ratio.min(s.residual / fault);
            }
        }
        eprintln!(
            "residual/offset for a 2 mm single-leg offset: min {min_ratio:.3} over ±π/6, {inner_min:.3} over ±π/12"
        );
        // Detectability in the inner half of the workspace: at least 20 % of the offset. (Near the
        // corners of the ±π/6 cube the null vector of Jᵀ has a ~2 % component on one leg, so that
        // leg's offset is nearly invisible there; reported as a limitation of 4-leg redundancy.)
        assert!(inner_min > 0.2);
    }

    #[test]
    fn fk_rejects_out_of_workspace_and_non_finite() {
        let m = ShoulderModel::default();
        let opts = FkOptions::default();
        let th = Vec3::new(0.8, 0.0, 0.0);
        let l = leg_lengths(&m, &th);
        match forward_kinematics(&m, &l, &th, &opts) {
            Err(ShoulderModelError::FkOutOfWorkspace { axis: 0, .. }) => {}
            other => panic!("{other:?}"),
        }
        let l = Vec4::new(0.17, f64::NAN, 0.17, 0.17);
        assert!(matches!(
            forward_kinematics(&m, &l, &Vec3::zeros(), &opts),
            Err(ShoulderModelError::NonFinite { .. })
        ));
        let few = FkOptions {
            max_iterations: 1,
            ..opts
        };
        let l = leg_lengths(&m, &Vec3::new(0.4, -0.4, 0.4));
        assert!(matches!(
            forward_kinematics(&m, &l, &Vec3::zeros(), &few),
            Err(ShoulderModelError::FkNotConverged { .. })
        ));
    }
}
