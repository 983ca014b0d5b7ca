//! The tunnel-slithering shape of paper 001 (§3-4, Eq 21-25) as a [`PlanarBackbone<1>`] whose one coefficient is
//! the exterior length a = (s1): the backbone setpoint of a tunnel manoeuvre carries (s1, ṡ1, s̈1) like any other
//! parametrization carries (a, ȧ, ä), and the torque computation gets exact ẋ, ẍ from the same trait.
//!
//! θ(s; s1) = b(s1)·sin(2πs/s1) on the exterior s ≤ s1 with b = J0⁻¹(h/s1) (Eq 22, 25), and the centre-line angle
//! ψ(s − s1) inside the tunnel (Eq 23-25); inextensible (l = 1). θ is nonlinear in s1, so [`local_jet`] is
//! overridden with the exact second-order chain rule: b(s1(t)) through J0⁻¹ with
//! dJ0⁻¹/dy = −1/J1(b) and d²J0⁻¹/dy² = −J1′(b)/J1(b)³, J1′(b) = J0(b) − J1(b)/b (A&S 9.1.27), y = h/s1.
//! Inside the tunnel a material point slides along the centre line: x(s) = c(s − s1), so ẋ = −ṡ1·t(ψ) and
//! ẍ = ṡ1²·κ_c·n(ψ) − s̈1·t(ψ) (Eq 14 and its time derivative), in closed form. Quadrature is used only on the
//! exterior and never across s = s1 (where the curvature jumps), so its convergence order is that of the rule.
//!
//! [`local_jet`]: PlanarBackbone::local_jet

use super::jet::Jet2;
use super::tunnel::{exterior_amplitude, Tunnel, TunnelError};
use super::{jets_to_frame, FrameJet, Local, PlanarBackbone, Quadrature, TipJacobian, Vec2};
use crate::model::backbone::BackboneError;
use crate::model::special::{j0, j1};
use nalgebra::{SVector, Vector1};
use std::f64::consts::TAU;

/// The coefficient vector of [`Slither`]: (s1), the exterior length (curve parameter of the entrance point).
pub type SlitherCoeffs = SVector<f64, 1>;

/// A tunnel manoeuvre's backbone: [`Tunnel`] geometry plus the exterior quadrature; coefficient a = (s1).
#[derive(Debug, Clone, PartialEq)]
pub struct Slither {
    tunnel: Tunnel,
    quad: Quadrature,
}

impl Slither {
    /// The shape family of `tunnel`, with `quad` for the exterior integral (it oscillates once per s1: 64 panels
    /// per unit length of 8 points give 1e-15).
    pub fn new(tunnel: Tunnel, quad: Quadrature) -> Self {
        Self { tunnel, quad }
    }

    /// The tunnel geometry.
    pub fn tunnel(&self) -> &Tunnel {
        &self.tunnel
    }

    /// b(s1(t)) = J0⁻¹(h/s1) as a jet along s1(t) (see the module docs for the chain rule). Refuses infeasible s1.
    pub fn amplitude_jet(&self, s1: Jet2) -> Result<Jet2, TunnelError> {
        let h = self.tunnel.h();
        let b = exterior_amplitude(h, s1.v)?;
        let v = s1.v;
        let y = s1.compose(h / v, -h / (v * v), 2.0 * h / (v * v * v));
        let (j0b, j1b) = (j0(b), j1(b));
        let g1 = -1.0 / j1b;
        let g2 = -(j0b - j1b / b) / (j1b * j1b * j1b);
        Ok(y.compose(b, g1, g2))
    }

    /// θ(s) as a jet, given the jets of s1 and of b(s1).
    #[inline]
    fn theta_jet(&self, s: f64, s1: Jet2, b: Jet2) -> Jet2 {
        if s <= s1.v {
            let v = s1.v;
            let w = s1.compose(TAU * s / v, -TAU * s / (v * v), 2.0 * TAU * s / (v * v * v));
            b * w.sin()
        } else {
            let u = s - s1.v;
            let psi = self.tunnel.centre_line(u).1;
            let k = self.tunnel.centre_curvature(u);
            // θ = ψ(s − s1), κ_c piecewise constant: θ̇ = −κ_c ṡ1, θ̈ = −κ_c s̈1
            Jet2::new(psi, -k * s1.d, -k * s1.dd)
        }
    }

    /// Centre-line point at material s > s1 as jets (x, y): c(u), u = s − s1, u̇ = −ṡ1, ü = −s̈1.
    #[inline]
    fn interior_jet(&self, s: f64, s1: Jet2) -> (Jet2, Jet2) {
        let u = s - s1.v;
        let (p, psi) = self.tunnel.centre_line(u);
        let k = self.tunnel.centre_curvature(u);
        let (sn, cs) = psi.sin_cos();
        let (ud, udd) = (-s1.d, -s1.dd);
        // ċ = t u̇, c̈ = κ n u̇² + t ü, t = (cos ψ, sin ψ), n = (−sin ψ, cos ψ)
        (
            Jet2::new(p.x, cs * ud, -k * sn * ud * ud + cs * udd),
            Jet2::new(p.y, sn * ud, k * cs * ud * ud + sn * udd),
        )
    }

    /// ∫_{lo}^{hi} (cos θ, sin θ) ds as jets, lo ≤ hi material points.
    ///
    /// * hi ≤ s1: quadrature of the exterior integrand's jets (fixed bounds);
    /// * lo ≥ s1: x(hi) − x(lo) = c(hi − s1) − c(lo − s1), closed form;
    /// * lo < s1 < hi: split at the moving point s1(t), which sits at the entrance (h, 0) for every t:
    ///   ∫_lo^{s1(t)} f dσ by quadrature plus the Leibniz terms of its moving upper limit
    ///   (d: f ṡ1; dd: 2 f_t ṡ1 + f s̈1 + f_σ ṡ1², f = t(θ(s1⁻)), f_t = n θ̇, f_σ = n·2πb/s1), then
    ///   c(hi − s1) − (h, 0).
    fn segment_jets(&self, lo: f64, hi: f64, s1: Jet2, b: Jet2) -> (Jet2, Jet2) {
        let (mut x, mut y) = (Jet2::default(), Jet2::default());
        let ext_hi = hi.min(s1.v);
        if ext_hi > lo {
            self.quad.for_each(lo, ext_hi, |s, w| {
                let (sn, cs) = self.theta_jet(s, s1, b).sin_cos();
                x += cs * w;
                y += sn * w;
            });
        }
        if lo >= s1.v {
            let (x1, y1) = self.interior_jet(hi, s1);
            let (x0, y0) = self.interior_jet(lo, s1);
            x += x1 - x0;
            y += y1 - y0;
        } else if hi > s1.v {
            let th = self.theta_jet(s1.v, s1, b);
            let (sn, cs) = th.v.sin_cos();
            let k = TAU * b.v / s1.v;
            let (ds, dds) = (s1.d, s1.dd);
            // f = (cs, sn), n = (−sn, cs)
            x += Jet2::new(
                0.0,
                cs * ds,
                -2.0 * sn * th.d * ds + cs * dds - sn * k * ds * ds,
            );
            y += Jet2::new(
                0.0,
                sn * ds,
                2.0 * cs * th.d * ds + sn * dds + cs * k * ds * ds,
            );
            let (x1, y1) = self.interior_jet(hi, s1);
            x += x1 - Jet2::constant(self.tunnel.h());
            y += y1;
        }
        (x, y)
    }

    fn jets_of(
        &self,
        a: &SlitherCoeffs,
        ad: &SlitherCoeffs,
        add: &SlitherCoeffs,
    ) -> Option<(Jet2, Jet2)> {
        let s1 = Jet2::new(a[0], ad[0], add[0]);
        self.amplitude_jet(s1).ok().map(|b| (s1, b))
    }
}

/// NaN jets: what an infeasible s1 evaluates to in the infallible trait methods ([`PlanarBackbone::validate`]
/// refuses it first with the reason).
const NAN_JET: Jet2 = Jet2::new(f64::NAN, f64::NAN, f64::NAN);

impl PlanarBackbone<1> for Slither {
    fn local(&self, s: f64, a: &SlitherCoeffs) -> Local<1> {
        let (th, _) = self.local_jet(s, a, &Vector1::new(1.0), &Vector1::new(0.0));
        Local {
            theta: th.v,
            ext: 1.0,
            dtheta: Vector1::new(th.d),
            dext: Vector1::new(0.0),
        }
    }

    fn quadrature(&self) -> &Quadrature {
        &self.quad
    }

    /// Exact: θ is nonlinear in s1 (module docs).
    fn local_jet(
        &self,
        s: f64,
        a: &SlitherCoeffs,
        ad: &SlitherCoeffs,
        add: &SlitherCoeffs,
    ) -> (Jet2, Jet2) {
        match self.jets_of(a, ad, add) {
            Some((s1, b)) => (self.theta_jet(s, s1, b), Jet2::constant(1.0)),
            None => (NAN_JET, Jet2::constant(1.0)),
        }
    }

    /// s1 finite and feasible for this tunnel (0 < h < s1 ≤ 1).
    fn validate(&self, a: &SlitherCoeffs) -> Result<(), BackboneError> {
        super::check_finite(a)?;
        exterior_amplitude(self.tunnel.h(), a[0])
            .map(|_| ())
            .map_err(BackboneError::Tunnel)
    }

    fn segment(&self, s0: f64, s1: f64, a: &SlitherCoeffs) -> Vec2 {
        let (x, y) = self.segment_jet(s0, s1, a, &Vector1::zeros(), &Vector1::zeros());
        Vec2::new(x.v, y.v)
    }

    fn segment_jet(
        &self,
        s0: f64,
        s1: f64,
        a: &SlitherCoeffs,
        ad: &SlitherCoeffs,
        add: &SlitherCoeffs,
    ) -> (Jet2, Jet2) {
        match self.jets_of(a, ad, add) {
            Some((e, b)) if s0 <= s1 => self.segment_jets(s0, s1, e, b),
            Some((e, b)) => {
                let (x, y) = self.segment_jets(s1, s0, e, b);
                (-x, -y)
            }
            None => (NAN_JET, NAN_JET),
        }
    }

    /// ∂x(1)/∂s1: the tip velocity for ṡ1 = 1 (Eq 14), from the split integral.
    fn tip_jacobian(&self, a: &SlitherCoeffs) -> TipJacobian<1> {
        let (x, y) = self.segment_jet(0.0, 1.0, a, &Vector1::new(1.0), &Vector1::zeros());
        TipJacobian::<1>::new(x.d, y.d)
    }

    fn point_rates(
        &self,
        s: f64,
        a: &SlitherCoeffs,
        ad: &SlitherCoeffs,
        add: &SlitherCoeffs,
    ) -> FrameJet {
        let (x, y) = self.segment_jet(0.0, s, a, ad, add);
        let (th, _) = self.local_jet(s, a, ad, add);
        jets_to_frame(x, y, th)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::backbone::tunnel::TunnelConfig;

    fn paper() -> Slither {
        let t = Tunnel::new(&TunnelConfig::paper_example(0.4, 0.2)).unwrap();
        Slither::new(t, Quadrature::new(64, 8).unwrap())
    }

    #[test]
    fn velocity_equals_eq14_of_the_tunnel_model() {
        let sl = paper();
        for &s1 in &[0.95, 0.8, 0.6, 0.45] {
            let shape = sl.tunnel().shape(s1).unwrap();
            for j in 0..=20 {
                let s = j as f64 / 20.0;
                let fr =
                    sl.point_rates(s, &Vector1::new(s1), &Vector1::new(0.3), &Vector1::zeros());
                let v14 = shape.velocity(s, 0.3);
                assert!((fr.velocity - v14).norm() < 1e-11, "s1 {s1} s {s}");
                assert!((fr.position - shape.point(s)).norm() < 1e-12);
            }
        }
    }

    #[test]
    fn acceleration_matches_finite_differences_in_time() {
        // s1(t) = 0.7 + 0.1 sin(3t): ẍ by the jets vs the second central difference of x(s; s1(t)).
        let sl = paper();
        let s1t = |t: f64| 0.7 + 0.1 * (3.0 * t).sin();
        let (t, dt) = (0.4, 1e-4);
        let s1 = Jet2::new(s1t(t), 0.3 * (3.0 * t).cos(), -0.9 * (3.0 * t).sin());
        for j in 0..=10 {
            let s = j as f64 / 10.0;
            let fr = sl.point_rates(
                s,
                &Vector1::new(s1.v),
                &Vector1::new(s1.d),
                &Vector1::new(s1.dd),
            );
            let x = |tt: f64| sl.point(s, &Vector1::new(s1t(tt)));
            let fd_v = (x(t + dt) - x(t - dt)) / (2.0 * dt);
            let fd_a = (x(t + dt) - 2.0 * x(t) + x(t - dt)) / (dt * dt);
            assert!(
                (fr.velocity - fd_v).norm() < 1e-7,
                "v at s {s}: {} vs {}",
                fr.velocity,
                fd_v
            );
            assert!(
                (fr.acceleration - fd_a).norm() < 1e-5,
                "a at s {s}: {} vs {}",
                fr.acceleration,
                fd_a
            );
            let th = |tt: f64| sl.theta(s, &Vector1::new(s1t(tt)));
            let fd_th = (th(t + dt) - 2.0 * th(t) + th(t - dt)) / (dt * dt);
            assert!((fr.theta.dd - fd_th).abs() < 1e-4, "θ̈ at s {s}");
        }
    }

    #[test]
    fn entrance_fixed_and_interior_frames_on_the_centre_line() {
        let sl = paper();
        let mut frames = [crate::model::backbone::Frame2::default(); 21];
        for &s1 in &[0.9, 0.55] {
            let a = Vector1::new(s1);
            let e = sl.point(s1, &a);
            assert!((e - Vec2::new(0.4, 0.0)).norm() < 1e-12);
            sl.module_frames(&a, &mut frames).unwrap();
            for (i, f) in frames.iter().enumerate() {
                let s = i as f64 / 20.0;
                if s > s1 {
                    let (c, psi) = sl.tunnel().centre_line(s - s1);
                    assert!((f.position - c).norm() < 1e-12 && (f.theta - psi).abs() < 1e-12);
                }
            }
        }
        assert!(matches!(
            sl.validate(&Vector1::new(0.3)),
            Err(BackboneError::Tunnel(TunnelError::Infeasible { .. }))
        ));
    }
}
