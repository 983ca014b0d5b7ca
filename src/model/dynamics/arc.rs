//! Closed-form cut wrenches of the extensible arc θ(s) = a1 s, l = a2 with uniform ρ (paper 000 Eq 42-47,
//! extended from the paper's inextensible, fixed-a2 example to a2(t) with ȧ2, ä2, and made exact at a1 → 0).
//!
//! # Derivation
//! Write x(s) = a2 x̂(s; a1), x̂ = (sin a1 s, 1 − cos a1 s)/a1 = s (S(u), u C(u)), u = a1 s (functions in
//! [`super::series`]). With ρ uniform and the limits of ∫_σ^1 fixed in s, time derivatives commute with the
//! integral, so everything reduces to two closed-form integrals and their time jets:
//!
//! 1. **First moment** P(σ) = ∫_σ^1 x ds = a2 [Π(1) − Π(σ)], Π(s) = ∫_0^s x̂ = s² (C(a1 s), a1 s D(a1 s)).
//!    The inertial force is ∫ ρ ẍ ds = ρ P̈ (paper Eq 42), P̈ from the jets of a1, a2 (exact chain rule).
//! 2. **Angular momentum about the origin** L(σ) = ∫_σ^1 x × ẋ ds. Since ∂x/∂a2 = x/a2 is parallel to x, only
//!    ȧ1 contributes: L = ȧ1 a2² g(σ), with x̂ × ∂x̂/∂a1 = s³ C(a1 s) (the cross product of
//!    E(u) = (e^{iu} − 1)/(iu) with E′ simplifies to (1 − cos u)/u²) and
//!    g(σ) = ∫_σ^1 s³ C(a1 s) ds = K(a1) − σ⁴ K(a1 σ). Then ∫ x × ẍ ds = L̇ = ä1 G + ȧ1 Ġ, G = a2² g
//!    (paper Eq 43-44 for this extensible case).
//! 3. **Shift to the cut point** (the identity d/dt[(x − x_σ) × ẋ] = (x − x_σ) × ẍ − ẋ_σ × ẋ, integrated):
//!    ∫ (x − x_σ) × ρ ẍ ds = ρ (L̇ − x_σ × P̈).
//! 4. **Body forces** b = ρ g + b_ext uniform (paper Eq 45-46): ∫ b = (1 − σ) b,
//!    ∫ (x − x_σ) × b = (P − (1 − σ) x_σ) × b.
//! 5. Rotary inertia j: ∫_σ^1 j θ̈ ds = j ä1 (1 − σ²)/2; payload m_p, J_p at x(1): F_p = m_p (ẍ(1) − g),
//!    moment (x(1) − x_σ) × F_p + J_p ä1.
//!
//! So F_i = ρ P̈ − (1 − σ) b + F_p and M_i = ρ (L̇ − x_σ × P̈) − (P − (1 − σ) x_σ) × b + j ä1 (1 − σ²)/2 +
//! (x(1) − x_σ) × F_p + J_p ä1, σ = i/n (sign convention: [`super`]). Every function of u is evaluated by its
//! even power series for |u| < 1, so a1 = 0 (straight extensible backbone) is exact and there is no 0/0.
//! Rounding: the moment at distal cuts is a difference of O(|x|²|ẍ|ρ) terms, absolute error ~1e-16 of that scale.

use nalgebra::SVector;

use super::series::{arc_fns, arc_fns2, compose, ArcFns};
use super::{CutWrench, MassModel};
use crate::model::backbone::arc::Arc;
use crate::model::backbone::{jets_to_frame, FrameJet, Jet2, Vec2};

#[inline]
fn cross(a: &Vec2, b: &Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Per-cycle constants of the arc closed form (everything that does not depend on the cut).
#[derive(Clone, Copy, Debug)]
pub struct ArcPre {
    a1: Jet2,
    a2: Jet2,
    rho: f64,
    /// b = ρ g + b_ext.
    body: Vec2,
    pi1: (Jet2, Jet2),
    k1: Jet2,
    j: f64,
    tip: Vec2,
    payload_force: Vec2,
    payload_moment: f64,
}

/// (Π(s) jets, s⁴K(u) jet, x̂(s)/s jets = (S(u), u C(u)), (sin u, cos u)) at u = a1 s.
#[allow(clippy::type_complexity)]
#[inline(always)]
fn pi_jets(u: Jet2, s: f64) -> ((Jet2, Jet2), Jet2, (Jet2, Jet2), (f64, f64)) {
    pi_jets_with(u, s, &arc_fns(u.v))
}

#[allow(clippy::type_complexity)]
#[inline(always)]
fn pi_jets_with(u: Jet2, s: f64, f: &ArcFns) -> ((Jet2, Jet2), Jet2, (Jet2, Jet2), (f64, f64)) {
    let c = compose(u, f.c);
    let d = compose(u, f.d);
    let k = compose(u, f.k);
    let s2 = s * s;
    let ud = u * d;
    let uc = u * c;
    // S(u) = 1 − u² D(u)
    let sj = Jet2::constant(1.0) - u * ud;
    let (sin_u, cos_u) = (u.v * f.s, 1.0 - u.v * uc.v);
    ((c * s2, ud * s2), k * (s2 * s2), (sj, uc), (sin_u, cos_u))
}

impl ArcPre {
    /// Constants for coefficients (a, ȧ, ä), uniform ρ and the loads of `mass`.
    pub fn new(
        arc: &Arc,
        a: &SVector<f64, 2>,
        ad: &SVector<f64, 2>,
        add: &SVector<f64, 2>,
        rho: f64,
        mass: &MassModel,
    ) -> Self {
        let a1 = Jet2::new(a[0], ad[0], add[0]);
        let a2 = Jet2::new(a[1], ad[1], add[1]);
        let (pi1, k1, _, _) = pi_jets(a1, 1.0);
        let _ = arc;
        let tipj = Self::rates_only(a1, a2, 1.0);
        let fp = (tipj.acceleration - mass.gravity) * mass.payload.mass;
        Self {
            a1,
            a2,
            rho,
            body: mass.gravity * rho + mass.external_load,
            pi1,
            k1,
            j: mass.rotary_inertia,
            tip: tipj.position,
            payload_force: fp,
            payload_moment: mass.payload.inertia * add[0],
        }
    }

    fn rates_only(a1: Jet2, a2: Jet2, sigma: f64) -> FrameJet {
        let u = a1 * sigma;
        let (_, _, (sj, ucj), _) = pi_jets(u, sigma);
        let ls = a2 * sigma;
        let (x, y) = (ls * sj, ls * ucj);
        jets_to_frame(x, y, u)
    }

    /// The wrench at the cut σ ∈ [0, 1] (pure; see the module docs for the formula), the exact jet
    /// (x, ẋ, ẍ, θ) at σ — x = a2 σ (S(u), u C(u)) pushed through the same function values — and the normal
    /// n(σ) = (−sin a1σ, cos a1σ).
    #[inline(always)]
    pub fn cut_and_rates(&self, sigma: f64) -> (CutWrench, FrameJet, Vec2) {
        self.cut_and_rates_with(sigma, &arc_fns(self.a1.v * sigma))
    }

    /// [`cut_and_rates`](Self::cut_and_rates) at two cuts, the series of both evaluated side by side
    /// ([`arc_fns2`]); the same bits as two single calls.
    #[inline(always)]
    pub fn cut_and_rates2(&self, s0: f64, s1: f64) -> [(CutWrench, FrameJet, Vec2); 2] {
        let [f0, f1] = arc_fns2([self.a1.v * s0, self.a1.v * s1]);
        [
            self.cut_and_rates_with(s0, &f0),
            self.cut_and_rates_with(s1, &f1),
        ]
    }

    #[inline(always)]
    fn cut_and_rates_with(&self, sigma: f64, f: &ArcFns) -> (CutWrench, FrameJet, Vec2) {
        let u = self.a1 * sigma;
        let (pis, ks, (sj, ucj), (sin_u, cos_u)) = pi_jets_with(u, sigma, f);
        let ls = self.a2 * sigma;
        let jet = jets_to_frame(ls * sj, ls * ucj, u);
        let px = self.a2 * (self.pi1.0 - pis.0);
        let py = self.a2 * (self.pi1.1 - pis.1);
        let g = self.k1 - ks;
        let gg = self.a2 * self.a2 * g;
        let ldot = self.a1.dd * gg.v + self.a1.d * gg.d;
        let xs = jet.position;
        let pdd = Vec2::new(px.dd, py.dd);
        let p = Vec2::new(px.v, py.v);
        let rest = 1.0 - sigma;
        let force = pdd * self.rho - self.body * rest + self.payload_force;
        let moment = self.rho * (ldot - cross(&xs, &pdd)) - cross(&(p - xs * rest), &self.body)
            + self.j * self.a1.dd * 0.5 * (1.0 - sigma * sigma)
            + cross(&(self.tip - xs), &self.payload_force)
            + self.payload_moment;
        (CutWrench { force, moment }, jet, Vec2::new(-sin_u, cos_u))
    }

    /// The wrench at the cut σ only.
    #[inline]
    pub fn cut(&self, sigma: f64) -> CutWrench {
        self.cut_and_rates(sigma).0
    }
}
