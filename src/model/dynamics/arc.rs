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

pub use super::series::LANES;
use super::series::{arc_fns, arc_fns2, arc_fns_lanes, compose, ArcFns, Lanes};
use super::truss::{saturate3, CongruentProjector, CutStatus};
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

/// A [`Jet2`] per lane, with the operations of [`Jet2`] written in the same order (the same bits per lane).
#[derive(Clone, Copy)]
struct JetL {
    v: Lanes,
    d: Lanes,
    dd: Lanes,
}

impl JetL {
    #[inline(always)]
    fn splat(j: Jet2) -> Self {
        Self {
            v: Lanes::splat(j.v),
            d: Lanes::splat(j.d),
            dd: Lanes::splat(j.dd),
        }
    }
    /// Jet2 × Jet2.
    #[inline(always)]
    fn mul(self, o: JetL) -> JetL {
        JetL {
            v: self.v * o.v,
            d: self.d * o.v + self.v * o.d,
            dd: self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd,
        }
    }
    /// Jet2 × f64 (per lane).
    #[inline(always)]
    fn scale(self, k: Lanes) -> JetL {
        JetL {
            v: self.v * k,
            d: self.d * k,
            dd: self.dd * k,
        }
    }
    #[inline(always)]
    fn sub(self, o: JetL) -> JetL {
        JetL {
            v: self.v - o.v,
            d: self.d - o.d,
            dd: self.dd - o.dd,
        }
    }
    /// f(u) from (f, f′, f″), as [`Jet2::compose`].
    #[inline(always)]
    fn compose(self, f: &[Lanes; 3]) -> JetL {
        JetL {
            v: f[0],
            d: f[1] * self.d,
            dd: f[1] * self.dd + f[2] * self.d * self.d,
        }
    }
}

/// Output slices of one block of cuts (cut k of the block at index k).
pub struct BlockOut<'a> {
    /// Cut wrenches.
    pub cuts: &'a mut [CutWrench],
    /// Module-boundary jets at the cuts.
    pub rates: &'a mut [FrameJet],
    /// 3 leg forces per cut.
    pub legs: &'a mut [f64],
    /// Projection flags per cut.
    pub status: &'a mut [CutStatus],
}

impl ArcPre {
    /// [`cut_and_rates`](Self::cut_and_rates) and the congruent projection for the cuts i0 .. i0 + len
    /// (len ≤ [`LANES`]) of n, lane by lane: the operations of the scalar path in the same order, so each cut's
    /// bits do not depend on the block it falls in (lanes past `len` repeat the last cut and are dropped).
    #[inline(always)]
    pub fn cut_block(
        &self,
        proj: &CongruentProjector,
        i0: usize,
        len: usize,
        nf: f64,
        out: BlockOut<'_>,
    ) {
        debug_assert!((1..=LANES).contains(&len));
        let sigma = Lanes(std::array::from_fn(|l| (i0 + l.min(len - 1)) as f64 / nf));
        let a1 = JetL::splat(self.a1);
        let a2 = JetL::splat(self.a2);
        let u = a1.scale(sigma);
        let f = arc_fns_lanes(u.v);
        // pi_jets_with
        let c = u.compose(&f.c);
        let d = u.compose(&f.d);
        let k = u.compose(&f.k);
        let s2 = sigma * sigma;
        let ud = u.mul(d);
        let uc = u.mul(c);
        let one = JetL {
            v: Lanes::splat(1.0),
            d: Lanes::splat(0.0),
            dd: Lanes::splat(0.0),
        };
        let sj = one.sub(u.mul(ud));
        let sin_u = u.v * f.s;
        let cos_u = 1.0 - u.v * uc.v;
        let pis0 = c.scale(s2);
        let pis1 = ud.scale(s2);
        let ks = k.scale(s2 * s2);
        // cut_and_rates_with
        let ls = a2.scale(sigma);
        let x = ls.mul(sj);
        let y = ls.mul(uc);
        let px = a2.mul(JetL::splat(self.pi1.0).sub(pis0));
        let py = a2.mul(JetL::splat(self.pi1.1).sub(pis1));
        let g = JetL::splat(self.k1).sub(ks);
        let gg = JetL::splat(self.a2 * self.a2).mul(g);
        let ldot = self.a1.dd * gg.v + self.a1.d * gg.d;
        let rest = 1.0 - sigma;
        let fx = px.dd * self.rho - self.body.x * rest + self.payload_force.x;
        let fy = py.dd * self.rho - self.body.y * rest + self.payload_force.y;
        let cross_xs_pdd = x.v * py.dd - y.v * px.dd;
        let qx = px.v - x.v * rest;
        let qy = py.v - y.v * rest;
        let jterm = self.j * self.a1.dd * 0.5 * (1.0 - sigma * sigma);
        let tx = self.tip.x - x.v;
        let ty = self.tip.y - y.v;
        let moment = self.rho * (ldot - cross_xs_pdd) - (qx * self.body.y - qy * self.body.x)
            + jterm
            + (tx * self.payload_force.y - ty * self.payload_force.x)
            + self.payload_moment;
        // congruent projection (truss::CongruentProjector::project, same order)
        let (w, inv_h, limit, conditioning, singular) = proj.parts();
        let xi0 = cos_u * fx + sin_u * fy;
        let xi1 = cos_u * fy - sin_u * fx;
        let xi2 = moment * inv_h;
        let fr: [Lanes; 3] = std::array::from_fn(|r| w[r][0] * xi0 + w[r][1] * xi1 + w[r][2] * xi2);
        for l in 0..len {
            out.cuts[l] = CutWrench {
                force: Vec2::new(fx.0[l], fy.0[l]),
                moment: moment.0[l],
            };
            out.rates[l] = FrameJet {
                position: Vec2::new(x.v.0[l], y.v.0[l]),
                velocity: Vec2::new(x.d.0[l], y.d.0[l]),
                acceleration: Vec2::new(x.dd.0[l], y.dd.0[l]),
                theta: Jet2::new(u.v.0[l], u.d.0[l], u.dd.0[l]),
            };
            let (legs, saturated) = saturate3(&fr.map(|x| x.0[l]), limit);
            out.legs[3 * l..3 * l + 3].copy_from_slice(&legs);
            out.status[l] = CutStatus {
                conditioning,
                singular,
                saturated,
            };
        }
    }
}

/// Cuts lo .. hi in blocks of [`LANES`] ([`ArcPre::cut_block`]); outputs indexed from lo.
#[inline(always)]
fn chunk_body(
    pre: &ArcPre,
    proj: &CongruentProjector,
    lo: usize,
    hi: usize,
    nf: f64,
    out: BlockOut<'_>,
) {
    let mut k = 0;
    while k < hi - lo {
        let len = (hi - lo - k).min(LANES);
        pre.cut_block(
            proj,
            lo + k,
            len,
            nf,
            BlockOut {
                cuts: &mut out.cuts[k..k + len],
                rates: &mut out.rates[k..k + len],
                legs: &mut out.legs[3 * k..3 * (k + len)],
                status: &mut out.status[k..k + len],
            },
        );
        k += len;
    }
}

#[inline(never)]
fn chunk_base(
    pre: &ArcPre,
    proj: &CongruentProjector,
    lo: usize,
    hi: usize,
    nf: f64,
    out: BlockOut<'_>,
) {
    chunk_body(pre, proj, lo, hi, nf, out)
}

/// [`chunk_body`] compiled with AVX (four lanes in one register). AVX adds wider registers, not other
/// arithmetic: the same IEEE operations in the same order (no FMA contraction), so the bits of the baseline.
#[cfg(target_arch = "x86_64")]
#[inline(never)]
#[target_feature(enable = "avx")]
fn chunk_avx(
    pre: &ArcPre,
    proj: &CongruentProjector,
    lo: usize,
    hi: usize,
    nf: f64,
    out: BlockOut<'_>,
) {
    chunk_body(pre, proj, lo, hi, nf, out)
}

/// The cuts lo .. hi of n (closed form + congruent projection) on the widest vector unit the CPU has.
pub fn cut_chunk(
    pre: &ArcPre,
    proj: &CongruentProjector,
    lo: usize,
    hi: usize,
    nf: f64,
    out: BlockOut<'_>,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU was just found to execute AVX instructions.
        return unsafe { chunk_avx(pre, proj, lo, hi, nf, out) };
    }
    chunk_base(pre, proj, lo, hi, nf, out)
}
