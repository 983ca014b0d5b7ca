//! Spatial modal backbone (paper 001 §2.2, paper 002 §2.2): g(s) = (R(s), x(s)) ∈ SE(3) with
//! R′ = R·[ω(s)]×, x′ = (1 + ε(s))·R e1, g(0) = identity, ω(s) = Σ a_k Φ_k(s) in the body frame (rad per unit s),
//! ε(s) = Σ α_k ψ_k(s). Base frame: base at the origin, home direction +x (e1); planar motion is the x–y plane
//! with ω about z.
//!
//! Integration: order-4 Magnus (Munthe-Kaas) on SE(3) on a fixed grid: with body twists ξ = (v, w) =
//! ((1 + ε) e1, ω) at the Gauss nodes c = ½ ∓ √3/6 of each step h, g_{n+1} = g_n·exp(h/2 (ξ1 + ξ2) +
//! (√3/12) h² [ξ1, ξ2]), [ξ1, ξ2] = (w1 × v2 − w2 × v1, w1 × w2) (the right-multiplied form of Iserles' Ω⁴). Exact
//! for constant twists (helices); R stays orthonormal to rounding because each factor is a Rodrigues rotation.
//!
//! Exact time jets (issue 4 §1, ẍ = ∂x/∂a·ä + ȧᵀ ∂²x/∂a² ȧ): [`SpatialModal::module_frame_jets`] pushes
//! second-order jets ([`TimeJet`]: value, first and second time derivative) through the same integration — ω and ε
//! are linear in a, the Magnus twist is bilinear in the node twists (Leibniz rule), and the exponential is
//! differentiated through its Rodrigues coefficients A, B, C as functions of |w|² ([`se3_exp_jet`]) — so R, Ṙ, R̈,
//! x, ẋ, ẍ are the exact derivatives of the integrator's output (values bitwise those of `module_frames`).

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

/// The translation part of [`se3_exp`] alone, p = v + B w × v + C w × (w × v) (cross products, no matrices).
#[inline]
pub fn se3_exp_position(v: &Vec3, w: &Vec3) -> Vec3 {
    let t2 = w.norm_squared();
    let [b, c] = if t2 < 1.0 {
        let m = series_terms(t2);
        let horner = |c: &[f64; EXP_TERMS]| c[..m].iter().rev().fold(0.0, |p, &ck| p * t2 + ck);
        [horner(&EXP_CB), horner(&EXP_CC)]
    } else {
        let t = t2.sqrt();
        [2.0 * (0.5 * t).sin().powi(2) / t2, (t - t.sin()) / (t2 * t)]
    };
    let wv = w.cross(v);
    v + wv * b + w.cross(&wv) * c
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
        let mut phi = [0.0; K];
        let mut psi = [0.0; K];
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

    /// The order-4 Magnus twist (v, w) of the step [s, s + h] (module docs).
    #[inline]
    fn magnus_twist(&self, s: f64, h: f64, a: &SVector<f64, K>) -> (Vec3, Vec3) {
        const C: f64 = 0.288_675_134_594_812_9; // √3/6
        let (w1, l1) = self.twist(s + (0.5 - C) * h, a);
        let (w2, l2) = self.twist(s + (0.5 + C) * h, a);
        let v1 = Vec3::x() * l1;
        let v2 = Vec3::x() * l2;
        let k = 0.5 * C * h * h; // √3/12 h²
        let v = (v1 + v2) * (0.5 * h) + (w1.cross(&v2) - w2.cross(&v1)) * k;
        let w = (w1 + w2) * (0.5 * h) + w1.cross(&w2) * k;
        (v, w)
    }

    fn step(&self, g: &SpatialFrame, s: f64, h: f64, a: &SVector<f64, K>) -> SpatialFrame {
        let (v, w) = self.magnus_twist(s, h, a);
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
        let (n, h) = self.grid(s0, s1);
        self.steps_from(g, s0, h, n, a)
    }

    /// The grid of a transport from s0 to s1: (⌈steps·(s1 − s0)⌉ ≥ 1 steps, their length).
    fn grid(&self, s0: f64, s1: f64) -> (usize, f64) {
        let n = self.n_steps(s1 - s0);
        (n, (s1 - s0) / n as f64)
    }

    /// `count` Magnus steps of length h from g(s0) = `g`.
    fn steps_from(
        &self,
        g: &SpatialFrame,
        s0: f64,
        h: f64,
        count: usize,
        a: &SVector<f64, K>,
    ) -> SpatialFrame {
        (0..count).fold(*g, |g, i| self.step(&g, s0 + i as f64 * h, h, a))
    }

    /// x(s1) from g(s0) = `g` on the grid of [`transport`](Self::transport), the last step position-only
    /// ([`se3_exp_position`]: no rotation is formed): what the quadrature nodes need. Equal to
    /// `transport(..).position` to rounding.
    pub fn transport_position(
        &self,
        g: &SpatialFrame,
        s0: f64,
        s1: f64,
        a: &SVector<f64, K>,
    ) -> Vec3 {
        let (n, h) = self.grid(s0, s1);
        let g = self.steps_from(g, s0, h, n - 1, a);
        let (v, w) = self.magnus_twist(s0 + (n - 1) as f64 * h, h, a);
        g.position + g.rotation * se3_exp_position(&v, &w)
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

// ------------------------------------------------------------------------------------------------ exact time jets

/// A second-order time jet of a value in a linear space (the vector/matrix counterpart of
/// [`Jet2`](super::Jet2)): (f, ḟ, f̈) at one instant, units of f, f per second, f per second².
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TimeJet<T> {
    /// f(t).
    pub v: T,
    /// ḟ(t).
    pub d: T,
    /// f̈(t).
    pub dd: T,
}

impl<T: Copy> TimeJet<T> {
    /// A jet from its three parts.
    pub const fn new(v: T, d: T, dd: T) -> Self {
        Self { v, d, dd }
    }

    /// The image under a linear map (applied to each part).
    #[inline]
    pub fn map<U>(&self, f: impl Fn(&T) -> U) -> TimeJet<U> {
        TimeJet {
            v: f(&self.v),
            d: f(&self.d),
            dd: f(&self.dd),
        }
    }

    /// The jet of a bilinear product f(a, b) by the Leibniz rule: (f(a,b), f(ȧ,b) + f(a,ḃ),
    /// f(ä,b) + 2 f(ȧ,ḃ) + f(a,b̈)). Exact.
    #[inline]
    pub fn bilinear<U: Copy, W>(&self, b: &TimeJet<U>, f: impl Fn(&T, &U) -> W) -> TimeJet<W>
    where
        W: std::ops::Add<Output = W> + std::ops::Mul<f64, Output = W>,
    {
        TimeJet {
            v: f(&self.v, &b.v),
            d: f(&self.d, &b.v) + f(&self.v, &b.d),
            dd: f(&self.dd, &b.v) + f(&self.d, &b.d) * 2.0 + f(&self.v, &b.dd),
        }
    }
}

impl<T: Copy + std::ops::Add<Output = T>> std::ops::Add for TimeJet<T> {
    type Output = TimeJet<T>;
    #[inline]
    fn add(self, o: Self) -> Self {
        TimeJet::new(self.v + o.v, self.d + o.d, self.dd + o.dd)
    }
}

impl<T: Copy + std::ops::Sub<Output = T>> std::ops::Sub for TimeJet<T> {
    type Output = TimeJet<T>;
    #[inline]
    fn sub(self, o: Self) -> Self {
        TimeJet::new(self.v - o.v, self.d - o.d, self.dd - o.dd)
    }
}

/// A backbone frame g(s; a(t)) with its exact first and second time derivatives (R, Ṙ, R̈; x, ẋ, ẍ), from
/// [`SpatialModal::frame_jets`] / [`SpatialModal::module_frame_jets`]: forward-mode differentiation of the
/// order-4 Magnus integration itself (the time derivatives of the integrator's output, not of a finite
/// difference; issue 4 §1: ẍ = ∂x/∂a·ä + ȧᵀ ∂²x/∂a² ȧ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialFrameJet {
    /// R(s) and its time derivatives.
    pub rotation: TimeJet<Mat3>,
    /// x(s) (m, base frame) and ẋ (m/s), ẍ (m/s²).
    pub position: TimeJet<Vec3>,
}

impl Default for SpatialFrameJet {
    fn default() -> Self {
        Self::identity()
    }
}

fn vee_skew(m: &Mat3) -> Vec3 {
    Vec3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

impl SpatialFrameJet {
    /// The base frame (constant).
    pub fn identity() -> Self {
        Self {
            rotation: TimeJet::new(Mat3::identity(), Mat3::zeros(), Mat3::zeros()),
            position: TimeJet::new(Vec3::zeros(), Vec3::zeros(), Vec3::zeros()),
        }
    }

    /// The frame value g = (R, x).
    pub fn frame(&self) -> SpatialFrame {
        SpatialFrame {
            rotation: self.rotation.v,
            position: self.position.v,
        }
    }

    /// g·h with exact jets (same value arithmetic as [`SpatialFrame::compose`]).
    #[inline]
    pub fn compose(&self, h: &SpatialFrameJet) -> SpatialFrameJet {
        SpatialFrameJet {
            rotation: self.rotation.bilinear(&h.rotation, |a, b| a * b),
            position: self.position + self.rotation.bilinear(&h.position, |a, b| a * b),
        }
    }

    /// Angular velocity ω_s = vee(Ṙ Rᵀ) (rad/s, base frame).
    pub fn angular_velocity(&self) -> Vec3 {
        vee_skew(&(self.rotation.d * self.rotation.v.transpose()))
    }

    /// Angular acceleration ω̇_s = vee(R̈ Rᵀ + Ṙ Ṙᵀ) (rad/s², base frame; d/dt of Ṙ Rᵀ).
    pub fn angular_acceleration(&self) -> Vec3 {
        let r = &self.rotation;
        vee_skew(&(r.dd * r.v.transpose() + r.d * r.d.transpose()))
    }
}

/// Horner terms of the series in q = θ² below.
const EXP_TERMS: usize = 12;

const fn exp_coeffs(offset: usize) -> [f64; EXP_TERMS] {
    let mut c = [0.0; EXP_TERMS];
    let mut m = 0;
    while m < EXP_TERMS {
        let mut f = 1.0;
        let mut i = 2;
        while i <= 2 * m + offset {
            f *= i as f64;
            i += 1;
        }
        c[m] = if m % 2 == 0 { 1.0 / f } else { -1.0 / f };
        m += 1;
    }
    c
}

/// A = Σ(−q)^m/(2m+1)!, B = Σ(−q)^m/(2m+2)!, C = Σ(−q)^m/(2m+3)!.
const EXP_CA: [f64; EXP_TERMS] = exp_coeffs(1);
const EXP_CB: [f64; EXP_TERMS] = exp_coeffs(2);
const EXP_CC: [f64; EXP_TERMS] = exp_coeffs(3);

/// Horner terms the series needs for |q| ≤ 1: the first neglected term of the second q-derivative,
/// m(m − 1) q^(m−2)/(2m + 1)!, below 1e-20 of the kept ones — 6 terms for q ≤ 1e-4, 8 for q ≤ 1e-2 (a Magnus step
/// of a finely divided backbone), else 12.
#[inline]
fn series_terms(q: f64) -> usize {
    if q <= 1e-4 {
        6
    } else if q <= 1e-2 {
        8
    } else {
        EXP_TERMS
    }
}

#[inline]
fn series_q(c: &[f64; EXP_TERMS], q: f64) -> [f64; 3] {
    let (mut p, mut p1, mut p2) = (0.0, 0.0, 0.0);
    for &ck in c[..series_terms(q)].iter().rev() {
        p2 = p2 * q + 2.0 * p1;
        p1 = p1 * q + p;
        p = p * q + ck;
    }
    [p, p1, p2]
}

/// A(q) = sin θ/θ, B(q) = (1 − cos θ)/θ², C(q) = (θ − sin θ)/θ³ of q = θ², each with its first two derivatives in
/// q: the even power series for θ < 1 (truncation < 1e-20, no cancellation), the closed forms beyond, with
/// d/dq = (1/2θ) d/dθ.
fn exp_coefficient_derivatives(q: f64) -> [[f64; 3]; 3] {
    if q < 1.0 {
        [
            series_q(&EXP_CA, q),
            series_q(&EXP_CB, q),
            series_q(&EXP_CC, q),
        ]
    } else {
        let t = q.sqrt();
        let (s, co) = t.sin_cos();
        let r = 1.0 / t;
        let a = s * r;
        let b = (1.0 - co) * r * r;
        let c = (t - s) * r * r * r;
        let at = (co - a) * r;
        let att = -a - 2.0 * at * r;
        let bt = s * r * r - 2.0 * b * r;
        let btt = co * r * r - 2.0 * s * r * r * r - 2.0 * bt * r + 2.0 * b * r * r;
        let ct = (b - 3.0 * c) * r;
        let ctt = bt * r - b * r * r - 3.0 * ct * r + 3.0 * c * r * r;
        // f_q = f_θ/(2θ), f_qq = (f_θθ − f_θ/θ)/(4θ²)
        let d = |f: f64, ft: f64, ftt: f64| [f, 0.5 * ft * r, 0.25 * (ftt - ft * r) * r * r];
        [d(a, at, att), d(b, bt, btt), d(c, ct, ctt)]
    }
}

#[inline]
fn scalar_jet(q: &TimeJet<f64>, f: [f64; 3]) -> TimeJet<f64> {
    TimeJet::new(f[0], f[1] * q.d, f[1] * q.dd + f[2] * q.d * q.d)
}

/// [`se3_exp`] of a jet-valued twist (v, w), with exact time jets: R = I + A W + B W², p = (I + B W + C W²) v with
/// A, B, C functions of q = |w|² pushed through the chain rule. The values are bitwise those of [`se3_exp`].
pub fn se3_exp_jet(v: &TimeJet<Vec3>, w: &TimeJet<Vec3>) -> SpatialFrameJet {
    let g0 = se3_exp(&v.v, &w.v);
    let q = w.bilinear(w, |a, b| a.dot(b));
    let [fa, fb, fc] = exp_coefficient_derivatives(q.v);
    let (ja, jb, jc) = (scalar_jet(&q, fa), scalar_jet(&q, fb), scalar_jet(&q, fc));
    let wh = w.map(hat);
    let w2 = wh.bilinear(&wh, |a, b| a * b);
    let id = TimeJet::new(Mat3::identity(), Mat3::zeros(), Mat3::zeros());
    let rot = id + wh.bilinear(&ja, |m, k| m * *k) + w2.bilinear(&jb, |m, k| m * *k);
    let vmat = id + wh.bilinear(&jb, |m, k| m * *k) + w2.bilinear(&jc, |m, k| m * *k);
    let mut pos = vmat.bilinear(v, |m, x| m * x);
    let mut rot = rot;
    rot.v = g0.rotation;
    pos.v = g0.position;
    SpatialFrameJet {
        rotation: rot,
        position: pos,
    }
}

/// [`se3_exp_position`] of a jet-valued twist with exact time jets (values bitwise those of
/// `se3_exp_position`): B, C of q = |w|² through the chain rule, the cross products by the Leibniz rule.
pub fn se3_exp_position_jet(v: &TimeJet<Vec3>, w: &TimeJet<Vec3>) -> TimeJet<Vec3> {
    let q = w.bilinear(w, |a, b| a.dot(b));
    let [_, fb, fc] = exp_coefficient_derivatives(q.v);
    let (jb, jc) = (scalar_jet(&q, fb), scalar_jet(&q, fc));
    let cross = |x: &Vec3, y: &Vec3| x.cross(y);
    let wv = w.bilinear(v, cross);
    let wwv = w.bilinear(&wv, cross);
    let scale = |x: &Vec3, k: &f64| x * *k;
    let mut p = *v + wv.bilinear(&jb, scale) + wwv.bilinear(&jc, scale);
    p.v = se3_exp_position(&v.v, &w.v);
    p
}

impl<const K: usize> SpatialModal<K> {
    /// (ω, l) at s along a(t) with ȧ, ä: ω and l are linear in a, so their jets are exact sums over the modes
    /// (values accumulated exactly as in [`twist`](Self::twist)).
    pub fn twist_jet(
        &self,
        s: f64,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> (TimeJet<Vec3>, TimeJet<f64>) {
        let mut phi = [0.0; K];
        let mut psi = [0.0; K];
        let m = self.m;
        self.omega.values(s, &mut phi[..m]);
        let e = self.n_ext();
        self.ext.values(s, &mut psi[..e]);
        let mut w = TimeJet::new(Vec3::zeros(), Vec3::zeros(), Vec3::zeros());
        for j in 0..3 {
            for k in 0..m {
                w.v[j] += a[j * m + k] * phi[k];
                w.d[j] += ad[j * m + k] * phi[k];
                w.dd[j] += add[j * m + k] * phi[k];
            }
        }
        let mut l = TimeJet::new(1.0, 0.0, 0.0);
        for k in 0..e {
            l.v += a[3 * m + k] * psi[k];
            l.d += ad[3 * m + k] * psi[k];
            l.dd += add[3 * m + k] * psi[k];
        }
        (w, l)
    }

    /// One Magnus step (as in the private `step`) with exact jets.
    fn step_jet(
        &self,
        g: &SpatialFrameJet,
        s: f64,
        h: f64,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> SpatialFrameJet {
        let (v, w) = self.magnus_twist_jet(s, h, a, ad, add);
        g.compose(&se3_exp_jet(&v, &w))
    }

    /// [`magnus_twist`](Self::magnus_twist) with exact jets (bilinear in the node twists: Leibniz).
    #[inline]
    fn magnus_twist_jet(
        &self,
        s: f64,
        h: f64,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> (TimeJet<Vec3>, TimeJet<Vec3>) {
        const C: f64 = 0.288_675_134_594_812_9; // √3/6
        let (w1, l1) = self.twist_jet(s + (0.5 - C) * h, a, ad, add);
        let (w2, l2) = self.twist_jet(s + (0.5 + C) * h, a, ad, add);
        let v1 = l1.map(|l| Vec3::x() * *l);
        let v2 = l2.map(|l| Vec3::x() * *l);
        let k = 0.5 * C * h * h;
        let cross = |x: &Vec3, y: &Vec3| x.cross(y);
        let v = (v1 + v2).map(|x| x * (0.5 * h))
            + (w1.bilinear(&v2, cross) - w2.bilinear(&v1, cross)).map(|x| x * k);
        let w = (w1 + w2).map(|x| x * (0.5 * h)) + w1.bilinear(&w2, cross).map(|x| x * k);
        (v, w)
    }

    /// [`transport_position`](Self::transport_position) with exact time jets: x, ẋ, ẍ at s1 (values bitwise
    /// those of `transport_position`), the last step through [`se3_exp_position_jet`] — the cheap path for the
    /// quadrature nodes, which need no rotation.
    pub fn transport_position_jet(
        &self,
        g: &SpatialFrameJet,
        s0: f64,
        s1: f64,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> TimeJet<Vec3> {
        let (n, h) = self.grid(s0, s1);
        let g = (0..n - 1).fold(*g, |g, i| {
            self.step_jet(&g, s0 + i as f64 * h, h, a, ad, add)
        });
        let (v, w) = self.magnus_twist_jet(s0 + (n - 1) as f64 * h, h, a, ad, add);
        let p = se3_exp_position_jet(&v, &w);
        let rp = g.rotation.bilinear(&p, |m, x| m * x);
        TimeJet::new(
            g.position.v + g.rotation.v * p.v,
            g.position.d + rp.d,
            g.position.dd + rp.dd,
        )
    }

    /// [`transport`](Self::transport) with exact time jets along a(t) (ȧ, ä at this instant): the same grid and
    /// the same values, plus Ṙ, R̈, ẋ, ẍ of the integrator's output.
    pub fn transport_jet(
        &self,
        g: &SpatialFrameJet,
        s0: f64,
        s1: f64,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> SpatialFrameJet {
        let (n, h) = self.grid(s0, s1);
        (0..n).fold(*g, |g, i| {
            self.step_jet(&g, s0 + i as f64 * h, h, a, ad, add)
        })
    }

    /// g(s) with exact time jets.
    pub fn frame_jet(
        &self,
        s: f64,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> SpatialFrameJet {
        self.transport_jet(&SpatialFrameJet::identity(), 0.0, s, a, ad, add)
    }

    /// [`module_frames`](Self::module_frames) with exact time jets, into `out` (n = out.len() − 1).
    pub fn module_frame_jets(
        &self,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
        out: &mut [SpatialFrameJet],
    ) -> Result<(), BackboneError> {
        let n = module_count(out.len())?;
        out[0] = SpatialFrameJet::identity();
        for i in 1..=n {
            out[i] = self.transport_jet(
                &out[i - 1],
                (i - 1) as f64 / n as f64,
                i as f64 / n as f64,
                a,
                ad,
                add,
            );
        }
        Ok(())
    }
}
