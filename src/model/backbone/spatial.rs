//! Spatial modal backbone (paper 001 §2.2, paper 002 §2.2): g(s) = (R(s), x(s)) ∈ SE(3) with
//! R′ = R·[ω(s)]×, x′ = (1 + ε(s))·R e1, g(0) = identity, ω(s) = Σ a_k Φ_k(s) in the body frame (rad per unit s),
//! ε(s) = Σ α_k ψ_k(s). Base frame: base at the origin, home direction +x (e1); planar motion is the x–y plane
//! with ω about z.
//!
//! Integration: order-4 Magnus (Munthe-Kaas) on SE(3) on a fixed grid: with body twists ξ = (v, w) =
//! ((1 + ε) e1, ω) at the Gauss nodes c = ½ ∓ √3/6 of each step h, g_{n+1} = g_n·exp(h/2 (ξ1 + ξ2) +
//! (√3/12) h² [ξ1, ξ2]), [ξ1, ξ2] = (w1 × v2 − w2 × v1, w1 × w2) (the right-multiplied form of Iserles' Ω⁴). Exact
//! for constant twists (helices); R stays orthonormal to rounding because each factor is a Rodrigues rotation.

use nalgebra::{Isometry3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion};

use super::ik::dls;
use super::modal::ModeFamily;
use super::{check_finite, check_target, module_count, BackboneError, DlsOptions, IkSolution};
use crate::math::{Mat3, Vec3};

/// Largest number of modes per ω axis and of ε modes (scratch buffers are fixed arrays of this size).
pub const MAX_SPATIAL_MODES: usize = 32;

/// A backbone frame g(s) = (R, x): rotation from the body (tangent e1) frame to the base frame, and the position
/// (m, base frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialFrame {
    /// R(s) ∈ SO(3); its first column is the tangent.
    pub rotation: Mat3,
    /// x(s) (m, base frame).
    pub position: Vec3,
}

impl Default for SpatialFrame {
    fn default() -> Self {
        Self::identity()
    }
}

impl SpatialFrame {
    /// The base frame g(0).
    pub fn identity() -> Self {
        Self {
            rotation: Mat3::identity(),
            position: Vec3::zeros(),
        }
    }

    /// g·h.
    pub fn compose(&self, h: &SpatialFrame) -> SpatialFrame {
        SpatialFrame {
            rotation: self.rotation * h.rotation,
            position: self.position + self.rotation * h.position,
        }
    }

    /// g⁻¹ = (Rᵀ, −Rᵀx).
    pub fn inverse(&self) -> SpatialFrame {
        let rt = self.rotation.transpose();
        SpatialFrame {
            rotation: rt,
            position: -(rt * self.position),
        }
    }

    /// As an `Isometry3` (quaternion rotation).
    pub fn isometry(&self) -> Isometry3<f64> {
        let q =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation));
        Isometry3::from_parts(Translation3::from(self.position), q)
    }
}

fn hat(w: &Vec3) -> Mat3 {
    Mat3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// exp of the se(3) twist (v, w) (body frame): R = I + A W + B W², p = (I + B W + C W²) v, with
/// A = sin θ/θ, B = (1 − cos θ)/θ², C = (θ − sin θ)/θ³, θ = |w| (series below 1e-3).
pub fn se3_exp(v: &Vec3, w: &Vec3) -> SpatialFrame {
    let t2 = w.norm_squared();
    let t = t2.sqrt();
    let (a, b, c) = if t < 1e-3 {
        (
            1.0 - t2 / 6.0 + t2 * t2 / 120.0,
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        let s = t.sin();
        (
            s / t,
            2.0 * (0.5 * t).sin().powi(2) / t2,
            (t - s) / (t2 * t),
        )
    };
    let wh = hat(w);
    let w2 = wh * wh;
    SpatialFrame {
        rotation: Mat3::identity() + wh * a + w2 * b,
        position: (Mat3::identity() + wh * b + w2 * c) * v,
    }
}

/// Spatial modal backbone with K = 3·m + e coefficients: a = (ωx modes 0..m, ωy modes, ωz modes, ε modes 0..e).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialModal<const K: usize> {
    omega: ModeFamily,
    m: usize,
    ext: ModeFamily,
    steps: usize,
}

impl<const K: usize> SpatialModal<K> {
    /// `m` ≥ 1 modes of `omega` per axis (3m ≤ K), K − 3m extension modes of `ext`, `steps` ≥ 1 Magnus steps per
    /// unit s.
    pub fn new(
        omega: ModeFamily,
        m: usize,
        ext: ModeFamily,
        steps: usize,
    ) -> Result<Self, BackboneError> {
        if m == 0 || 3 * m > K || m > MAX_SPATIAL_MODES || K - 3 * m > MAX_SPATIAL_MODES {
            return Err(BackboneError::Config {
                field: "modes_per_axis",
                value: m as f64,
                allowed: "1 <= 3m <= K",
            });
        }
        if steps == 0 {
            return Err(BackboneError::Config {
                field: "steps",
                value: 0.0,
                allowed: ">= 1",
            });
        }
        Ok(Self {
            omega,
            m,
            ext,
            steps,
        })
    }

    /// Number of extension modes.
    pub fn n_ext(&self) -> usize {
        K - 3 * self.m
    }

    /// ω(s; a) (rad per unit s, body frame) and l(s; a) = 1 + ε (unitless).
    pub fn twist(&self, s: f64, a: &SVector<f64, K>) -> (Vec3, f64) {
        let mut phi = [0.0; MAX_SPATIAL_MODES];
        let mut psi = [0.0; MAX_SPATIAL_MODES];
        let m = self.m;
        self.omega.values(s, &mut phi[..m]);
        let e = self.n_ext();
        self.ext.values(s, &mut psi[..e]);
        let mut w = Vec3::zeros();
        for j in 0..3 {
            for k in 0..m {
                w[j] += a[j * m + k] * phi[k];
            }
        }
        let mut l = 1.0;
        for k in 0..e {
            l += a[3 * m + k] * psi[k];
        }
        (w, l)
    }

    fn step(&self, g: &SpatialFrame, s: f64, h: f64, a: &SVector<f64, K>) -> SpatialFrame {
        const C: f64 = 0.288_675_134_594_812_9; // √3/6
        let (w1, l1) = self.twist(s + (0.5 - C) * h, a);
        let (w2, l2) = self.twist(s + (0.5 + C) * h, a);
        let v1 = Vec3::x() * l1;
        let v2 = Vec3::x() * l2;
        let k = 0.5 * C * h * h; // √3/12 h²
        let v = (v1 + v2) * (0.5 * h) + (w1.cross(&v2) - w2.cross(&v1)) * k;
        let w = (w1 + w2) * (0.5 * h) + w1.cross(&w2) * k;
        g.compose(&se3_exp(&v, &w))
    }

    fn n_steps(&self, len: f64) -> usize {
        ((self.steps as f64 * len.abs() - 1e-9).ceil() as usize).max(1)
    }

    /// g(s1) from g(s0) = `g` (⌈steps·(s1 − s0)⌉ equal Magnus steps).
    pub fn transport(
        &self,
        g: &SpatialFrame,
        s0: f64,
        s1: f64,
        a: &SVector<f64, K>,
    ) -> SpatialFrame {
        let n = self.n_steps(s1 - s0);
        let h = (s1 - s0) / n as f64;
        let mut g = *g;
        for i in 0..n {
            g = self.step(&g, s0 + i as f64 * h, h, a);
        }
        g
    }

    /// g(s), s ∈ [0, 1].
    pub fn frame(&self, s: f64, a: &SVector<f64, K>) -> SpatialFrame {
        self.transport(&SpatialFrame::identity(), 0.0, s, a)
    }

    /// x(1; a) (m, base frame).
    pub fn tip(&self, a: &SVector<f64, K>) -> Vec3 {
        self.frame(1.0, a).position
    }

    /// Frames at the n + 1 module boundaries s = i/n into `out` (n = out.len() − 1), one cumulative pass.
    pub fn module_frames(
        &self,
        a: &SVector<f64, K>,
        out: &mut [SpatialFrame],
    ) -> Result<(), BackboneError> {
        let n = module_count(out.len())?;
        out[0] = SpatialFrame::identity();
        for i in 1..=n {
            out[i] = self.transport(
                &out[i - 1],
                (i - 1) as f64 / n as f64,
                i as f64 / n as f64,
                a,
            );
        }
        Ok(())
    }

    /// Checks finiteness and l > 0 on the Magnus grid (nodes and ends).
    pub fn validate(&self, a: &SVector<f64, K>) -> Result<(), BackboneError> {
        check_finite(a)?;
        let n = self.steps * 4;
        for i in 0..=n {
            let s = i as f64 / n as f64;
            let l = self.twist(s, a).1;
            if l.is_nan() || l <= 0.0 {
                return Err(BackboneError::NonPositiveExtension { s, value: l });
            }
        }
        Ok(())
    }

    /// (tip, ∂tip/∂a). The variation δR = [ζ]×R, ζ(s) = ∫₀ˢ R δω, gives
    /// ∂x(1)/∂a_{ω,k} = ∫₀¹ R Φ_k e_j × (x(1) − x(τ)) dτ = A_k × x(1) − ∫ (R Φ_k e_j) × x dτ and
    /// ∂x(1)/∂α_k = ∫₀¹ ψ_k R e1 dτ, accumulated in the same pass by Simpson's rule on the Magnus grid (frames at
    /// the step midpoints by a half step): O(h⁴), used as the DLS Jacobian.
    pub fn tip_and_jacobian(&self, a: &SVector<f64, K>) -> (Vec3, SMatrix<f64, 3, K>) {
        let n = self.steps;
        let h = 1.0 / n as f64;
        let mut am = SMatrix::<f64, 3, K>::zeros();
        let mut bm = SMatrix::<f64, 3, K>::zeros();
        let mut g = SpatialFrame::identity();
        for i in 0..n {
            let s = i as f64 * h;
            let gm = self.step(&g, s, 0.5 * h, a);
            let g1 = self.step(&g, s, h, a);
            self.accumulate(&g, s, h / 6.0, &mut am, &mut bm);
            self.accumulate(&gm, s + 0.5 * h, 4.0 * h / 6.0, &mut am, &mut bm);
            self.accumulate(&g1, s + h, h / 6.0, &mut am, &mut bm);
            g = g1;
        }
        let tip = g.position;
        let mut j = SMatrix::<f64, 3, K>::zeros();
        for c in 0..K {
            let av: Vec3 = am.column(c).into_owned();
            let bv: Vec3 = bm.column(c).into_owned();
            j.set_column(
                c,
                &if c < 3 * self.m {
                    av.cross(&tip) - bv
                } else {
                    av
                },
            );
        }
        (tip, j)
    }

    #[allow(clippy::needless_range_loop)] // indexes phi/psi, columns and rows together
    fn accumulate(
        &self,
        g: &SpatialFrame,
        s: f64,
        w: f64,
        am: &mut SMatrix<f64, 3, K>,
        bm: &mut SMatrix<f64, 3, K>,
    ) {
        let mut phi = [0.0; MAX_SPATIAL_MODES];
        let mut psi = [0.0; MAX_SPATIAL_MODES];
        let m = self.m;
        let e = self.n_ext();
        self.omega.values(s, &mut phi[..m]);
        self.ext.values(s, &mut psi[..e]);
        for j in 0..3 {
            let col: Vec3 = g.rotation.column(j).into_owned();
            let cx = col.cross(&g.position);
            for k in 0..m {
                let idx = j * m + k;
                let f = w * phi[k];
                for r in 0..3 {
                    am[(r, idx)] += f * col[r];
                    bm[(r, idx)] += f * cx[r];
                }
            }
        }
        let t: Vec3 = g.rotation.column(0).into_owned();
        for k in 0..e {
            let idx = 3 * m + k;
            for r in 0..3 {
                am[(r, idx)] += w * psi[k] * t[r];
            }
        }
    }

    /// Tip IK by damped least squares toward `reference` (paper 002 §2.2), from `start`. Inextensible (no ε modes):
    /// |target| > 1 is refused ([`BackboneError::BeyondLength`]); non-convergence is an error.
    pub fn ik_tip(
        &self,
        target: &Vec3,
        start: &SVector<f64, K>,
        reference: &SVector<f64, K>,
        opts: &DlsOptions,
    ) -> Result<IkSolution<K>, BackboneError> {
        check_target(target.as_slice())?;
        let r = target.norm();
        if self.n_ext() == 0 && r > 1.0 {
            return Err(BackboneError::BeyondLength {
                distance: r,
                length: 1.0,
            });
        }
        dls(target, start, reference, opts, |a| {
            self.validate(a)?;
            Ok(self.tip_and_jacobian(a))
        })
    }
}

/// Relative module transforms g(s_i)⁻¹ g(s_{i+1}) (module i+1 in the frame of cut i) into `out`,
/// out.len() = frames.len() − 1.
pub fn relative_transforms(
    frames: &[SpatialFrame],
    out: &mut [SpatialFrame],
) -> Result<(), BackboneError> {
    if frames.len() < 2 || out.len() + 1 != frames.len() {
        return Err(BackboneError::Buffer { len: out.len() });
    }
    for (o, w) in out.iter_mut().zip(frames.windows(2)) {
        *o = w[0].inverse().compose(&w[1]);
    }
    Ok(())
}
