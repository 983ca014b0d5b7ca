//! Backbone curves of continuum and hyper-redundant robots (paper 000 Eq 8-13, paper 001 §2, paper 002 §2.1-2.2).
//!
//! Planar frame (DESIGN.md): base at the origin, home direction +x, angles counter-clockwise, tangent
//! t = (cos θ, sin θ), normal n = (−sin θ, cos θ), curve parameter s ∈ [0, 1] (the undeformed length is 1, so
//! positions are in backbone lengths, metres for a 1 m robot). Papers 000 and 001 measure θ clockwise from their x2
//! axis with tangent (sin θ, cos θ) in (x1, x2): the single conversion is ours (x, y) = paper (x2, x1) with the same
//! θ; it is applied in the rustdoc of [`arc`] and [`bessel`], nowhere else.
//!
//! * [`PlanarBackbone`]: θ(s; a), l(s; a) = 1 + ε, x(s) = ∫₀ˢ l (cos θ, sin θ) dσ, frames, module boundaries, the
//!   analytic tip Jacobian and exact time derivatives (ẋ, ẍ) along a coefficient trajectory (a, ȧ, ä).
//! * [`arc::Arc`], [`bessel::Bessel`], [`modal::Modal`]: the parametrizations, each with its IK.
//! * [`spatial::SpatialModal`]: R(s) ∈ SO(3), R′ = R[ω]×, x′ = (1 + ε) R e1, order-4 Magnus on SE(3).
//! * [`helix::Helix`]: the spatial arc, constant twist ((1 + ε) e1, ω), g(s) = exp(s ξ̂) in closed form.
//! * [`fit`]: real modules fitted to the curve — planar variable-geometry truss legs (paper 000 §2.3.2) and the
//!   n-link revolute chain (paper 001 Eq 26-30).
//! * [`tunnel`]: tunnel slithering (paper 001 §3-4): the exterior segment that keeps the entrance fixed, the
//!   tunnel centre line, the s1(t) schedule and the velocity of every backbone point (Eq 14).

pub mod arc;
pub mod bessel;
pub mod error;
pub mod fit;
pub mod helix;
pub mod helix_path;
pub mod ik;
pub mod jet;
pub mod modal;
pub mod quadrature;
pub mod slither;
pub mod spatial;
pub mod trajectory;
pub mod tunnel;

pub use error::BackboneError;
pub use jet::Jet2;
pub use quadrature::Quadrature;

use nalgebra::{Isometry2, SMatrix, SVector, Vector2};

/// A planar vector (m, or m/s, m/s² for rates), in the planar base frame.
pub type Vec2 = Vector2<f64>;
/// The 2 × K tip Jacobian ∂x(1)/∂a (m per unit coefficient), planar base frame.
pub type TipJacobian<const K: usize> = SMatrix<f64, 2, K>;

/// A planar backbone frame H(s) (paper 000 Eq 8-13): the point x(s) (m, base frame) and the tangent angle θ(s)
/// (rad, CCW from +x).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Frame2 {
    /// x(s) (m), base frame.
    pub position: Vec2,
    /// θ(s) (rad), CCW from +x.
    pub theta: f64,
}

impl Frame2 {
    /// H(s) as a rigid transform: rotation θ, translation x(s) (base frame).
    pub fn isometry(&self) -> Isometry2<f64> {
        Isometry2::new(self.position, self.theta)
    }
}

/// A backbone point and angle with their exact first and second time derivatives along a coefficient trajectory
/// (a(t), ȧ(t), ä(t)): ẋ = ∂x/∂a·ȧ, ẍ = ∂x/∂a·ä + ȧᵀ ∂²x/∂a² ȧ (m/s, m/s²), θ̇, θ̈ (rad/s, rad/s²). Base frame.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FrameJet {
    /// x(s) (m).
    pub position: Vec2,
    /// ẋ(s) (m/s).
    pub velocity: Vec2,
    /// ẍ(s) (m/s²).
    pub acceleration: Vec2,
    /// θ(s), θ̇(s), θ̈(s) (rad, rad/s, rad/s²).
    pub theta: Jet2,
}

/// Local values of a parametrization at one s: θ (rad), l = 1 + ε (unitless stretch) and their gradients in a.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Local<const K: usize> {
    /// θ(s; a) (rad).
    pub theta: f64,
    /// l(s; a) (unitless).
    pub ext: f64,
    /// ∂θ/∂a (rad per unit coefficient).
    pub dtheta: SVector<f64, K>,
    /// ∂l/∂a (per unit coefficient).
    pub dext: SVector<f64, K>,
}

/// A planar backbone reference set (paper 000 Eq 8-13) parametrized by K coefficients a.
///
/// Required: [`local`](Self::local) (θ, l and their gradients at s) and [`quadrature`](Self::quadrature).
/// Everything else is provided by composite Gauss–Legendre quadrature of x′ = l (cos θ, sin θ); closed forms
/// override where they exist. Nothing here allocates.
pub trait PlanarBackbone<const K: usize> {
    /// θ(s; a), l(s; a) and their gradients ∂/∂a at s ∈ [0, 1].
    fn local(&self, s: f64, a: &SVector<f64, K>) -> Local<K>;

    /// The quadrature rule for x(s) = ∫₀ˢ l (cos θ, sin θ) dσ.
    fn quadrature(&self) -> &Quadrature;

    /// (θ, l) as jets along (a, ȧ, ä). The default is exact for parametrizations linear in a (all of ours):
    /// θ̇ = ∇θ·ȧ, θ̈ = ∇θ·ä; a nonlinear parametrization must override it and add ȧᵀ∇²θ ȧ.
    fn local_jet(
        &self,
        s: f64,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> (Jet2, Jet2) {
        let l = self.local(s, a);
        (
            Jet2::new(l.theta, l.dtheta.dot(ad), l.dtheta.dot(add)),
            Jet2::new(l.ext, l.dext.dot(ad), l.dext.dot(add)),
        )
    }

    /// Checks that every coefficient is finite and l > 0 at every quadrature node of [0, 1].
    fn validate(&self, a: &SVector<f64, K>) -> Result<(), BackboneError> {
        check_finite(a)?;
        let mut bad: Option<(f64, f64)> = None;
        self.quadrature().for_each(0.0, 1.0, |s, _| {
            let l = self.local(s, a).ext;
            if bad.is_none() && (l.is_nan() || l <= 0.0) {
                bad = Some((s, l));
            }
        });
        match bad {
            Some((s, value)) => Err(BackboneError::NonPositiveExtension { s, value }),
            None => Ok(()),
        }
    }

    /// θ(s; a) (rad, CCW from +x).
    fn theta(&self, s: f64, a: &SVector<f64, K>) -> f64 {
        self.local(s, a).theta
    }

    /// l(s; a) = 1 + ε(s; a) (unitless).
    fn extension(&self, s: f64, a: &SVector<f64, K>) -> f64 {
        self.local(s, a).ext
    }

    /// ∫_{s0}^{s1} l (cos θ, sin θ) dσ (m, base frame).
    fn segment(&self, s0: f64, s1: f64, a: &SVector<f64, K>) -> Vec2 {
        let mut x = Vec2::zeros();
        self.quadrature().for_each(s0, s1, |s, w| {
            let loc = self.local(s, a);
            let (sn, cs) = loc.theta.sin_cos();
            x += Vec2::new(cs, sn) * (w * loc.ext);
        });
        x
    }

    /// x(s; a) = ∫₀ˢ l (cos θ, sin θ) dσ (m, base frame; paper 000 Eq 8).
    fn point(&self, s: f64, a: &SVector<f64, K>) -> Vec2 {
        self.segment(0.0, s, a)
    }

    /// H(s): x(s) and θ(s) (paper 000 Eq 8-13).
    fn frame(&self, s: f64, a: &SVector<f64, K>) -> Frame2 {
        Frame2 {
            position: self.point(s, a),
            theta: self.theta(s, a),
        }
    }

    /// x(1; a) (m, base frame).
    fn tip(&self, a: &SVector<f64, K>) -> Vec2 {
        self.point(1.0, a)
    }

    /// ∂x(1)/∂a = ∫₀¹ (∂l/∂a t + l ∂θ/∂a n) dσ, analytic (quadrature of the exact integrand).
    fn tip_jacobian(&self, a: &SVector<f64, K>) -> TipJacobian<K> {
        let mut j = TipJacobian::<K>::zeros();
        self.quadrature().for_each(0.0, 1.0, |s, w| {
            let loc = self.local(s, a);
            let (sn, cs) = loc.theta.sin_cos();
            let t = Vec2::new(cs, sn);
            let n = Vec2::new(-sn, cs);
            j += (t * loc.dext.transpose() + n * loc.dtheta.transpose() * loc.ext) * w;
        });
        j
    }

    /// Frames at the n + 1 module boundaries s = i/n, i = 0..n, written into `out` (n = out.len() − 1 ≥ 1); one
    /// cumulative pass, module by module.
    #[allow(clippy::needless_range_loop)] // out[i] depends on the running sum over modules 1..=i
    fn module_frames(&self, a: &SVector<f64, K>, out: &mut [Frame2]) -> Result<(), BackboneError> {
        let n = module_count(out.len())?;
        let mut x = Vec2::zeros();
        out[0] = Frame2 {
            position: x,
            theta: self.theta(0.0, a),
        };
        for i in 1..=n {
            let (s0, s1) = ((i - 1) as f64 / n as f64, i as f64 / n as f64);
            x += self.segment(s0, s1, a);
            out[i] = Frame2 {
                position: x,
                theta: self.theta(s1, a),
            };
        }
        Ok(())
    }

    /// ∫_{s0}^{s1} l (cos θ, sin θ) dσ as jets along (a, ȧ, ä): (x, y) each with exact ẋ, ẍ.
    fn segment_jet(
        &self,
        s0: f64,
        s1: f64,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> (Jet2, Jet2) {
        let (mut x, mut y) = (Jet2::default(), Jet2::default());
        self.quadrature().for_each(s0, s1, |s, w| {
            let (th, l) = self.local_jet(s, a, ad, add);
            let (sn, cs) = th.sin_cos();
            x += l * cs * w;
            y += l * sn * w;
        });
        (x, y)
    }

    /// x(s), ẋ(s), ẍ(s) and θ, θ̇, θ̈ at s along the coefficient trajectory (a, ȧ, ä); exact (forward-mode jets),
    /// m, m/s, m/s², base frame.
    fn point_rates(
        &self,
        s: f64,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> FrameJet {
        let (x, y) = self.segment_jet(0.0, s, a, ad, add);
        let (th, _) = self.local_jet(s, a, ad, add);
        jets_to_frame(x, y, th)
    }

    /// [`point_rates`](Self::point_rates) at the n + 1 module boundaries s = i/n into `out` (n = out.len() − 1).
    #[allow(clippy::needless_range_loop)] // out[i] depends on the running sum over modules 1..=i
    fn module_rates(
        &self,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
        out: &mut [FrameJet],
    ) -> Result<(), BackboneError> {
        let n = module_count(out.len())?;
        let (mut x, mut y) = (Jet2::default(), Jet2::default());
        out[0] = jets_to_frame(x, y, self.local_jet(0.0, a, ad, add).0);
        for i in 1..=n {
            let (s0, s1) = ((i - 1) as f64 / n as f64, i as f64 / n as f64);
            let (dx, dy) = self.segment_jet(s0, s1, a, ad, add);
            x += dx;
            y += dy;
            out[i] = jets_to_frame(x, y, self.local_jet(s1, a, ad, add).0);
        }
        Ok(())
    }
}

/// Packs position jets and the angle jet into a [`FrameJet`].
pub fn jets_to_frame(x: Jet2, y: Jet2, theta: Jet2) -> FrameJet {
    FrameJet {
        position: Vec2::new(x.v, y.v),
        velocity: Vec2::new(x.d, y.d),
        acceleration: Vec2::new(x.dd, y.dd),
        theta,
    }
}

/// n from a module-boundary buffer of length n + 1 (error if n < 1).
pub fn module_count(len: usize) -> Result<usize, BackboneError> {
    if len < 2 {
        Err(BackboneError::Buffer { len })
    } else {
        Ok(len - 1)
    }
}

/// Error for the first non-finite coefficient.
pub fn check_finite<const K: usize>(a: &SVector<f64, K>) -> Result<(), BackboneError> {
    match a.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, &value)) => Err(BackboneError::NonFiniteCoefficient { index, value }),
        None => Ok(()),
    }
}

/// Options of the damped-least-squares tip IK ([`modal::Modal::ik_tip`], [`spatial::SpatialModal::ik_tip`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DlsOptions {
    /// Stop when |target − tip| < tolerance (m).
    pub tolerance: f64,
    /// Iteration limit.
    pub max_iterations: usize,
    /// Damping λ: the step solves (J Jᵀ + λ²·min(|e|, 1) I) y = e + J(a − a_ref) (the damping vanishes with the
    /// residual, so the fixed point reaches the target exactly).
    pub damping: f64,
    /// Largest coefficient step per iteration (Euclidean norm); longer steps are scaled down.
    pub max_step: f64,
    /// Residual (m) below which the pull toward the reference stops and plain damped Gauss–Newton polishes.
    pub polish_below: f64,
}

impl Default for DlsOptions {
    fn default() -> Self {
        Self {
            tolerance: 1e-12,
            max_iterations: 200,
            damping: 0.1,
            max_step: 0.5,
            polish_below: 1e-4,
        }
    }
}

/// Result of a damped-least-squares IK.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution<const K: usize> {
    /// Coefficients reaching the target.
    pub coeffs: SVector<f64, K>,
    /// Final |target − tip| (m).
    pub residual: f64,
    /// Iterations used.
    pub iterations: usize,
}

/// Checks a target's components are finite.
pub fn check_target(t: &[f64]) -> Result<(), BackboneError> {
    match t.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, &value)) => Err(BackboneError::NonFiniteTarget { index, value }),
        None => Ok(()),
    }
}

/// The one conversion from papers 000/001's planar axes: their (x1, x2) with θ clockwise from x2 and tangent
/// (sin θ, cos θ) is our (x, y) = (x2, x1) with the same θ, CCW from +x, tangent (cos θ, sin θ) (DESIGN.md).
pub fn from_paper_axes(x1_x2: Vec2) -> Vec2 {
    Vec2::new(x1_x2.y, x1_x2.x)
}
