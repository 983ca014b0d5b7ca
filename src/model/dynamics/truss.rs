//! Projection of a cut wrench onto the three legs of the planar variable-geometry truss module just distal of the
//! cut (paper 000 Eq 31, A_i f_i = ξ_i).
//!
//! Cut i (σ = i/n) is spanned by module i + 1, whose base face is H(i/n) and top face H((i+1)/n) (DESIGN.md):
//! A = x + (w/2) n, B = x − (w/2) n, legs 3(i+1)−2: A_i→A_{i+1}, 3(i+1)−1: B_i→B_{i+1}, 3(i+1): B_i→A_{i+1}.
//! With e_k the unit vector of leg k from its proximal end P_k to its distal end, a leg force f_k positive in
//! compression pushes the distal face along +e_k, so the legs exert on everything distal
//! F = Σ f_k e_k and M = Σ (P_k − x(σ)) × f_k e_k about x(σ). Matching (F, M) = (F_i, M_i) (the proximal part's
//! wrench on the distal part, [`super`]) gives the 3 × 3 system A f = ξ with columns (e_k, (P_k − x_σ) × e_k),
//! ξ = (F_x, F_y, M) — the paper's Eq 31 in our frame.
//!
//! Conditioning: the columns are made dimensionless by dividing the moment row by w/2, and the Hadamard ratio
//! h = |det A′| / Π_k |A′_k| ∈ [0, 1] (1 for orthogonal columns, 0 exactly when singular, e.g. collinear or
//! concurrent legs or a zero-length leg) is compared with `min_conditioning`. Below it the cut is flagged
//! `singular` and f is the damped least-squares solution A′ᵀ(A′A′ᵀ + λ²I)⁻¹ξ′, λ² = `min_conditioning`. Every
//! force is then clamped to ±`force_limit` (flag `saturated`). The result is always finite.

use super::{range, CutWrench, DynamicsError};
use crate::model::backbone::{FrameJet, Vec2};
use nalgebra::{Matrix3, Vector3};

/// Planar truss module geometry and the saturation of its member forces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrussConfig {
    /// Face width w > 0 (m).
    pub width: f64,
    /// |f_k| ≤ force_limit (N), > 0.
    pub force_limit: f64,
    /// Hadamard-ratio threshold in (0, 1) below which A_i is treated as singular.
    pub min_conditioning: f64,
}

impl Default for TrussConfig {
    /// w = 0.1 m, 1e6 N, 1e-6.
    fn default() -> Self {
        Self {
            width: 0.1,
            force_limit: 1e6,
            min_conditioning: 1e-6,
        }
    }
}

impl TrussConfig {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        if !(self.width.is_finite() && self.width > 0.0) {
            return Err(range("truss.width", self.width, "finite, > 0 m"));
        }
        if !(self.force_limit.is_finite() && self.force_limit > 0.0) {
            return Err(range(
                "truss.force_limit",
                self.force_limit,
                "finite, > 0 N",
            ));
        }
        if !(self.min_conditioning > 0.0 && self.min_conditioning < 1.0) {
            return Err(range(
                "truss.min_conditioning",
                self.min_conditioning,
                "(0, 1)",
            ));
        }
        Ok(())
    }

    /// Leg forces (f_{3(i+1)−2}, f_{3(i+1)−1}, f_{3(i+1)}) of the module between `base` = H(i/n) and `top` =
    /// H((i+1)/n) that carry `cut`; see the module docs. Pure, never NaN for finite inputs.
    pub fn project(
        &self,
        base: &FrameJet,
        top: &FrameJet,
        cut: &CutWrench,
    ) -> ([f64; 3], CutStatus) {
        self.project_parts(
            &base.position,
            &normal(base.theta.v),
            &top.position,
            &normal(top.theta.v),
            cut,
        )
    }

    /// [`project`](Self::project) from the face centres x0, x1 and unit normals n0, n1 directly.
    ///
    /// Fast path (same solution, fewer divisions and roots): with the unnormalised leg vectors v_k, lengths
    /// l_k and V = [(v_k, arm_k × v_k)], A′ = V·diag(1/l_k), so f = diag(l_k)·V⁻¹ξ′ (V⁻¹ by cofactors, one
    /// division) and the Hadamard ratio is |det V| / Π_k √(l_k² + (arm_k × v_k)²) (one root for the product).
    /// A zero-length leg or a ratio below `min_conditioning` falls back to [`solve3`] on A′ (damped least
    /// squares), exactly as before.
    #[inline]
    pub fn project_parts(
        &self,
        x0: &Vec2,
        n0: &Vec2,
        x1: &Vec2,
        n1: &Vec2,
        cut: &CutWrench,
    ) -> ([f64; 3], CutStatus) {
        let h = 0.5 * self.width;
        let d = x1 - x0;
        let dn = (n1 - n0) * h;
        let sn = (n1 + n0) * h;
        // columns of V: (v_k, arm_k × v_k), arm_k = (P_k − x_σ)/h = ±n0
        let v0 = d + dn;
        let v1 = d - dn;
        let v2 = d + sn;
        let m0 = n0.x * v0.y - n0.y * v0.x;
        let m1 = n0.y * v1.x - n0.x * v1.y;
        let m2 = n0.y * v2.x - n0.x * v2.y;
        let (q0, q1, q2) = (v0.norm_squared(), v1.norm_squared(), v2.norm_squared());
        // cofactors of V (rows: x, y, moment)
        let c00 = v1.y * m2 - m1 * v2.y;
        let c01 = m0 * v2.y - v0.y * m2;
        let c02 = v0.y * m1 - m0 * v1.y;
        let det = v0.x * c00 + v1.x * c01 + v2.x * c02;
        let norms2 = (q0 + m0 * m0) * (q1 + m1 * m1) * (q2 + m2 * m2);
        let mc = self.min_conditioning;
        // ratio ≥ min_conditioning without the root and the division on the branch's critical path
        if !(q0 > 0.0 && q1 > 0.0 && q2 > 0.0 && det * det >= mc * mc * norms2) {
            let (a, xi) = self.system(x0, n0, x1, n1, cut);
            return solve3(&a, &xi, self.min_conditioning, self.force_limit);
        }
        let xi = Vector3::new(cut.force.x, cut.force.y, cut.moment / h);
        let inv = 1.0 / det;
        let cond = (det.abs() / norms2.sqrt()).min(1.0);
        // V⁻¹ = adj(V)/det; adj rows = cofactor columns
        let g0 = c00 * xi.x + (v2.x * m1 - v1.x * m2) * xi.y + (v1.x * v2.y - v2.x * v1.y) * xi.z;
        let g1 = c01 * xi.x + (v0.x * m2 - v2.x * m0) * xi.y + (v2.x * v0.y - v0.x * v2.y) * xi.z;
        let g2 = c02 * xi.x + (v1.x * m0 - v0.x * m1) * xi.y + (v0.x * v1.y - v1.x * v0.y) * xi.z;
        let f = [
            g0 * inv * q0.sqrt(),
            g1 * inv * q1.sqrt(),
            g2 * inv * q2.sqrt(),
        ];
        let (out, saturated) = saturate3(&f, self.force_limit);
        (
            out,
            CutStatus {
                conditioning: cond,
                singular: false,
                saturated,
            },
        )
    }

    /// (A′, ξ′): the dimensionless system (moment row divided by w/2), from the face centres and unit normals.
    pub fn system(
        &self,
        x0: &Vec2,
        n0: &Vec2,
        x1: &Vec2,
        n1: &Vec2,
        cut: &CutWrench,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let h = 0.5 * self.width;
        let (n0, n1) = (*n0, *n1);
        let d = x1 - x0;
        let legs = [
            (n0, d + (n1 - n0) * h),  // A_i → A_{i+1}, from A_i = x0 + h n0
            (-n0, d - (n1 - n0) * h), // B_i → B_{i+1}
            (-n0, d + (n1 + n0) * h), // B_i → A_{i+1}
        ];
        let mut a = Matrix3::zeros();
        for (k, (arm, v)) in legs.iter().enumerate() {
            let len = v.norm();
            let e = if len > 0.0 { v / len } else { Vec2::zeros() };
            a[(0, k)] = e.x;
            a[(1, k)] = e.y;
            a[(2, k)] = arm.x * e.y - arm.y * e.x; // (P_k − x_σ)/h × e_k
        }
        (a, Vector3::new(cut.force.x, cut.force.y, cut.moment / h))
    }
}

/// The projection of every module of a backbone whose modules are congruent — each module's pair of faces is
/// module 1's pair rotated by R(θ_i) and translated, as for the constant-curvature arc sampled at equal steps of s
/// (x(σ + Δ) − x(σ) = R(a1σ)(x(Δ) − x(0)), n(σ) = R(a1σ) n(0)). Then A_i = diag(R_i, 1) A_0 exactly, and both
/// branches of [`solve3`] are equivariant: A_i⁻¹ = A_0⁻¹ diag(R_iᵀ, 1), and for the damped least squares
/// A_iᵀ(A_iA_iᵀ + λ²I)⁻¹ = A_0ᵀ(A_0A_0ᵀ + λ²I)⁻¹ diag(R_iᵀ, 1) (diag(R_i, 1) is orthogonal). So one 3 × 3
/// matrix W per cycle gives every cut's leg forces as f_i = W (R_iᵀF_i, M_i/h): 13 multiplications instead of a
/// 3 × 3 solve with four roots per cut. Same conditioning for every cut; saturation per cut.
#[derive(Clone, Copy, Debug)]
pub struct CongruentProjector {
    w: Matrix3<f64>,
    inv_h: f64,
    limit: f64,
    conditioning: f64,
    singular: bool,
}

impl CongruentProjector {
    /// From the faces of the first module: centres x0, x1 and unit normals n0, n1 (n0 = R(θ_0)(0, 1)).
    pub fn new(cfg: &TrussConfig, x0: &Vec2, n0: &Vec2, x1: &Vec2, n1: &Vec2) -> Self {
        // express module 1 in its own base frame so that R_i below is the absolute rotation of face i
        let (s0, c0) = (-n0.x, n0.y);
        let rt = |v: &Vec2| Vec2::new(c0 * v.x + s0 * v.y, -s0 * v.x + c0 * v.y);
        let d = rt(&(x1 - x0));
        let (a, _) = cfg.system(
            &Vec2::zeros(),
            &Vec2::new(0.0, 1.0),
            &d,
            &rt(n1),
            &CutWrench::default(),
        );
        let (w, conditioning, singular) = solve3_matrix(&a, cfg.min_conditioning);
        Self {
            w,
            inv_h: 2.0 / cfg.width,
            limit: cfg.force_limit,
            conditioning,
            singular,
        }
    }

    /// Leg forces of the module distal of the cut whose base face has normal (−sin θ_i, cos θ_i) = `normal`.
    #[inline(always)]
    pub fn project(&self, normal: &Vec2, cut: &CutWrench) -> ([f64; 3], CutStatus) {
        let (s, c) = (-normal.x, normal.y);
        let xi = Vector3::new(
            c * cut.force.x + s * cut.force.y,
            c * cut.force.y - s * cut.force.x,
            cut.moment * self.inv_h,
        );
        let w = &self.w;
        let f: [f64; 3] =
            std::array::from_fn(|r| w[(r, 0)] * xi.x + w[(r, 1)] * xi.y + w[(r, 2)] * xi.z);
        let (out, saturated) = saturate3(&f, self.limit);
        (
            out,
            CutStatus {
                conditioning: self.conditioning,
                singular: self.singular,
                saturated,
            },
        )
    }
}

impl CongruentProjector {
    /// (W by rows, 2/w, force limit, conditioning, singular) for lane-wise evaluations of [`Self::project`].
    #[inline(always)]
    pub fn parts(&self) -> ([[f64; 3]; 3], f64, f64, f64, bool) {
        let w = &self.w;
        (
            std::array::from_fn(|r| [w[(r, 0)], w[(r, 1)], w[(r, 2)]]),
            self.inv_h,
            self.limit,
            self.conditioning,
            self.singular,
        )
    }
}

/// The linear map ξ ↦ f of [`solve3`] before clamping: A⁻¹, or the damped least-squares A ᵀ(AAᵀ + λ²I)⁻¹ when
/// the Hadamard ratio is below `min_cond` (zero if even that is not invertible); with the ratio and the flag.
pub fn solve3_matrix(a: &Matrix3<f64>, min_cond: f64) -> (Matrix3<f64>, f64, bool) {
    let det = a.determinant();
    let norms = a.column(0).norm() * a.column(1).norm() * a.column(2).norm();
    let cond = if norms > 0.0 {
        (det.abs() / norms).min(1.0)
    } else {
        0.0
    };
    let singular = cond.is_nan() || cond < min_cond;
    let w = if singular {
        let m = a * a.transpose() + Matrix3::identity() * min_cond;
        match m.try_inverse() {
            Some(mi) => a.transpose() * mi,
            None => Matrix3::zeros(),
        }
    } else {
        a.try_inverse().unwrap_or_else(Matrix3::zeros)
    };
    (w, if cond.is_nan() { 0.0 } else { cond }, singular)
}

fn normal(theta: f64) -> Vec2 {
    let (s, c) = theta.sin_cos();
    Vec2::new(-s, c)
}

/// Each force clamped to ±`limit` (NaN → 0), and whether any changed: the last step of every projection.
#[inline(always)]
pub fn saturate1(f: f64, limit: f64) -> (f64, bool) {
    let v = if f.is_nan() { 0.0 } else { f };
    let c = v.clamp(-limit, limit);
    (c, c != f)
}

/// [`saturate1`] of three forces.
#[inline(always)]
pub fn saturate3(f: &[f64; 3], limit: f64) -> ([f64; 3], bool) {
    let mut out = [0.0; 3];
    let mut saturated = false;
    for (o, &v) in out.iter_mut().zip(f) {
        let (c, s) = saturate1(v, limit);
        *o = c;
        saturated |= s;
    }
    (out, saturated)
}

/// Conditioning and saturation of one cut's projection.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct CutStatus {
    /// Hadamard ratio |det A′|/Π|columns| ∈ [0, 1] of the scaled A_i (0 = singular).
    pub conditioning: f64,
    /// A_i was below `min_conditioning`: damped least squares was used.
    pub singular: bool,
    /// At least one force was clamped to ±force_limit.
    pub saturated: bool,
}

/// Solves A f = ξ (3 × 3) by cofactors, or by damped least squares when the Hadamard ratio is below `min_cond`;
/// clamps to ±limit.
pub fn solve3(
    a: &Matrix3<f64>,
    xi: &Vector3<f64>,
    min_cond: f64,
    limit: f64,
) -> ([f64; 3], CutStatus) {
    let det = a.determinant();
    let norms = a.column(0).norm() * a.column(1).norm() * a.column(2).norm();
    let cond = if norms > 0.0 {
        (det.abs() / norms).min(1.0)
    } else {
        0.0
    };
    let singular = cond.is_nan() || cond < min_cond;
    let f = if singular {
        let m = a * a.transpose() + Matrix3::identity() * min_cond;
        match m.try_inverse() {
            Some(mi) => a.transpose() * (mi * xi),
            None => Vector3::zeros(),
        }
    } else {
        // A⁻¹ = adj(A)/det
        let adj = Matrix3::new(
            a[(1, 1)] * a[(2, 2)] - a[(1, 2)] * a[(2, 1)],
            a[(0, 2)] * a[(2, 1)] - a[(0, 1)] * a[(2, 2)],
            a[(0, 1)] * a[(1, 2)] - a[(0, 2)] * a[(1, 1)],
            a[(1, 2)] * a[(2, 0)] - a[(1, 0)] * a[(2, 2)],
            a[(0, 0)] * a[(2, 2)] - a[(0, 2)] * a[(2, 0)],
            a[(0, 2)] * a[(1, 0)] - a[(0, 0)] * a[(1, 2)],
            a[(1, 0)] * a[(2, 1)] - a[(1, 1)] * a[(2, 0)],
            a[(0, 1)] * a[(2, 0)] - a[(0, 0)] * a[(2, 1)],
            a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(1, 0)],
        );
        adj * xi / det
    };
    let (out, saturated) = saturate3(&[f[0], f[1], f[2]], limit);
    (
        out,
        CutStatus {
            conditioning: cond,
            singular,
            saturated,
        },
    )
}
