//! The extensible constant-curvature arc: θ(s) = a1·s, l = a2 (paper 000 Eq 20-21, 36-41), closed form both ways.
//!
//! Paper 000 writes the tip as a2/a1·(1 − cos a1, sin a1) in its (x1, x2) axes with θ clockwise from x2; in ours
//! ((x, y) = paper (x2, x1), same θ, see the module [`super`]) it is
//! x(s) = a2·s·(sinc(a1 s), (a1 s/2)·sinc²(a1 s/2)), sinc u = sin u / u, which is (a2/a1)(sin a1 s, 1 − cos a1 s)
//! without the 0/0 at a1 = 0 and without the cancellation in 1 − cos. The IK is a1 = 2·atan2(y, x),
//! a2 = |x|/sinc(a1/2) = a1|x|/(2 sin(a1/2)).

use nalgebra::{SVector, Vector2};

use super::jet::sinc_d2;
use super::{
    check_finite, check_target, jets_to_frame, module_count, BackboneError, Frame2, FrameJet, Jet2,
    Local, PlanarBackbone, Quadrature, TipJacobian, Vec2,
};

/// Arc coefficients (a1 = total bending angle, rad; a2 = constant stretch l, unitless; the length is a2).
pub type ArcCoeffs = SVector<f64, 2>;

/// The arc parametrization (paper 000 Eq 20-21). All evaluations are closed form; the quadrature is only used by
/// [`PlanarBackbone::validate`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Arc {
    quad: Quadrature,
}

impl Arc {
    /// A new arc model.
    pub fn new() -> Self {
        Self::default()
    }

    /// Closed-form IK to a tip target (m, base frame; paper 000 Eq 36-41): a1 = 2·atan2(y, x) ∈ (−2π, 2π),
    /// a2 = |x|/sinc(a1/2) > 0. The unique arc from the base tangent to +x through the target. Errors: the base
    /// itself ([`BackboneError::ArcAtBase`]), the negative x axis ([`BackboneError::ArcBehindBase`]), non-finite.
    pub fn ik_tip(&self, target: &Vec2) -> Result<ArcCoeffs, BackboneError> {
        check_target(target.as_slice())?;
        let r = target.norm();
        if r == 0.0 {
            return Err(BackboneError::ArcAtBase { distance: r });
        }
        if target.y == 0.0 && target.x < 0.0 {
            return Err(BackboneError::ArcBehindBase {
                x: target.x,
                y: target.y,
            });
        }
        let a1 = 2.0 * target.y.atan2(target.x);
        let a2 = r / sinc_d2(0.5 * a1).0;
        Ok(Vector2::new(a1, a2))
    }
}

fn arc_point_jet(s: f64, a1: Jet2, a2: Jet2) -> (Jet2, Jet2, Jet2) {
    let u = a1 * s;
    let (f, f1, f2) = sinc_d2(u.v);
    let sx = u.compose(f, f1, f2);
    let h = u * 0.5;
    let (g, g1, g2) = sinc_d2(h.v);
    let sy = h.compose(g, g1, g2);
    let ls = a2 * s;
    (ls * sx, ls * h * sy * sy, u)
}

impl PlanarBackbone<2> for Arc {
    fn local(&self, s: f64, a: &ArcCoeffs) -> Local<2> {
        Local {
            theta: a[0] * s,
            ext: a[1],
            dtheta: Vector2::new(s, 0.0),
            dext: Vector2::new(0.0, 1.0),
        }
    }

    fn quadrature(&self) -> &Quadrature {
        &self.quad
    }

    fn validate(&self, a: &ArcCoeffs) -> Result<(), BackboneError> {
        check_finite(a)?;
        if a[1].is_nan() || a[1] <= 0.0 {
            return Err(BackboneError::NonPositiveExtension {
                s: 0.0,
                value: a[1],
            });
        }
        Ok(())
    }

    /// ∫_{s0}^{s1}, closed form (difference of [`point`](PlanarBackbone::point)).
    fn segment(&self, s0: f64, s1: f64, a: &ArcCoeffs) -> Vec2 {
        self.point(s1, a) - self.point(s0, a)
    }

    /// x(s) = a2·s·(sinc(a1 s), (a1 s/2) sinc²(a1 s/2)), closed form.
    fn point(&self, s: f64, a: &ArcCoeffs) -> Vec2 {
        let u = a[0] * s;
        let h = 0.5 * u;
        let g = sinc_d2(h).0;
        Vector2::new(sinc_d2(u).0, h * g * g) * (a[1] * s)
    }

    /// ∂x(1)/∂a, closed form (sinc derivatives by series near 0).
    fn tip_jacobian(&self, a: &ArcCoeffs) -> TipJacobian<2> {
        let (a1, a2) = (a[0], a[1]);
        let (f, f1, _) = sinc_d2(a1);
        let v = 0.5 * a1;
        let (g, g1, _) = sinc_d2(v);
        TipJacobian::<2>::new(a2 * f1, f, a2 * (0.5 * g * g + v * g * g1), v * g * g)
    }

    fn module_frames(&self, a: &ArcCoeffs, out: &mut [Frame2]) -> Result<(), BackboneError> {
        let n = module_count(out.len())?;
        for (i, f) in out.iter_mut().enumerate() {
            let s = i as f64 / n as f64;
            *f = Frame2 {
                position: self.point(s, a),
                theta: a[0] * s,
            };
        }
        Ok(())
    }

    /// Closed form: the jets of a1, a2 pushed through the sinc expression of x(s).
    fn point_rates(&self, s: f64, a: &ArcCoeffs, ad: &ArcCoeffs, add: &ArcCoeffs) -> FrameJet {
        let (x, y, th) = arc_point_jet(
            s,
            Jet2::new(a[0], ad[0], add[0]),
            Jet2::new(a[1], ad[1], add[1]),
        );
        jets_to_frame(x, y, th)
    }

    fn module_rates(
        &self,
        a: &ArcCoeffs,
        ad: &ArcCoeffs,
        add: &ArcCoeffs,
        out: &mut [FrameJet],
    ) -> Result<(), BackboneError> {
        let n = module_count(out.len())?;
        for (i, f) in out.iter_mut().enumerate() {
            *f = self.point_rates(i as f64 / n as f64, a, ad, add);
        }
        Ok(())
    }
}
