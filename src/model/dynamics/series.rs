//! The sinc-like functions of the arc closed form (module [`super::arc`]), each with its first two derivatives,
//! without the 0/0 at u = 0 and without cancellation near it:
//!
//! * S(u) = sin u / u,
//! * C(u) = (1 − cos u)/u² = Σ_{m≥0} (−1)^m u^{2m}/(2m+2)!,
//! * D(u) = (u − sin u)/u³ = Σ_{m≥0} (−1)^m u^{2m}/(2m+3)!,
//! * K(u) = (u²/2 + 1 − cos u − u sin u)/u⁴ = Σ_{m≥0} (−1)^m (2m+3) u^{2m}/(2m+4)!.
//!
//! For |u| < 1 the even power series (two Horner tails in v = u², the rest by exact recurrences, truncation < 1e-22); beyond, the closed forms
//! and their exact derivatives (one `sin_cos`). Derivatives of an even series f = P(v): f′ = 2u P′(v),
//! f″ = 2P′(v) + 4v P″(v).

use crate::model::backbone::Jet2;

const fn fact(k: usize) -> f64 {
    let mut f = 1.0;
    let mut i = 2;
    while i <= k {
        f *= i as f64;
        i += 1;
    }
    f
}

/// A value with its first two derivatives in u: (f, f′, f″).
pub type D2 = [f64; 3];

/// Terms of the two tail series F₇, F₈ below (first dropped term < 1/23! < 4e-23 for v < 1).
const TAIL_TERMS: usize = 8;

const fn tail(j: usize) -> [f64; TAIL_TERMS] {
    let mut c = [0.0; TAIL_TERMS];
    let mut m = 0;
    while m < TAIL_TERMS {
        let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
        c[m] = sign / fact(2 * m + j);
        m += 1;
    }
    c
}

const F7: [f64; TAIL_TERMS] = tail(7);
const F8: [f64; TAIL_TERMS] = tail(8);

/// (C, D, K) as (f, f′, f″) in u for |u| < 1, from F_j(v) = Σ_m (−v)^m/(2m+j)!, v = u² (C = F₂, D = F₃,
/// K = F₃ − F₄, S = F₁). Only F₇ and F₈ are summed (Horner); the rest follow from F_j = 1/j! − v F_{j+2}
/// (each step subtracts at most 1/12 of the value: no cancellation), and the v-derivatives from
/// F_j′ = (j F_{j+2} − F_{j+1})/2 (from d/du[u^j F_j(u²)] = u^{j−1} F_{j−1}), hence
/// F_j″ = (F_{j+2} − (2j+1) F_{j+3} + j(j+2) F_{j+4})/4. Then f′ = 2u P′(v), f″ = 2P′(v) + 4v P″(v).
#[inline]
fn even_series3(u: f64) -> [D2; 3] {
    let v = u * u;
    let (mut f7, mut f8) = (0.0, 0.0);
    for k in (0..TAIL_TERMS).rev() {
        f7 = f7 * v + F7[k];
        f8 = f8 * v + F8[k];
    }
    series_from_tails(u, v, f7, f8)
}

#[inline(always)]
fn series_from_tails(u: f64, v: f64, f7: f64, f8: f64) -> [D2; 3] {
    let f6 = 1.0 / 720.0 - v * f8;
    let f5 = 1.0 / 120.0 - v * f7;
    let f4 = 1.0 / 24.0 - v * f6;
    let f3 = 1.0 / 6.0 - v * f5;
    let f2 = 0.5 - v * f4;
    // v-derivatives (P′, P″) of F₂, F₃, F₄
    let d2 = (2.0 * f4 - f3) * 0.5;
    let d3 = (3.0 * f5 - f4) * 0.5;
    let d4 = (4.0 * f6 - f5) * 0.5;
    let e2 = (f4 - 5.0 * f5 + 8.0 * f6) * 0.25;
    let e3 = (f5 - 7.0 * f6 + 15.0 * f7) * 0.25;
    let e4 = (f6 - 9.0 * f7 + 24.0 * f8) * 0.25;
    let d = |p: f64, p1: f64, p2: f64| [p, 2.0 * u * p1, 2.0 * p1 + 4.0 * v * p2];
    [d(f2, d2, e2), d(f3, d3, e3), d(f3 - f4, d3 - d4, e3 - e4)]
}

/// C, D, K with derivatives and S (value) at u; see the module docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArcFns {
    /// (1 − cos u)/u² and derivatives.
    pub c: D2,
    /// (u − sin u)/u³ and derivatives.
    pub d: D2,
    /// (u²/2 + 1 − cos u − u sin u)/u⁴ and derivatives.
    pub k: D2,
    /// sin u / u.
    pub s: f64,
}

/// [`arc_fns`] at two arguments at once: when both are in the series range the two evaluations run lane by lane
/// (two independent dependency chains side by side, same arithmetic and bits as [`arc_fns`]).
#[inline]
pub fn arc_fns2(u: [f64; 2]) -> [ArcFns; 2] {
    if u[0].abs() < 1.0 && u[1].abs() < 1.0 {
        let v = [u[0] * u[0], u[1] * u[1]];
        let (mut f7, mut f8) = ([0.0; 2], [0.0; 2]);
        for k in (0..TAIL_TERMS).rev() {
            for l in 0..2 {
                f7[l] = f7[l] * v[l] + F7[k];
                f8[l] = f8[l] * v[l] + F8[k];
            }
        }
        std::array::from_fn(|l| {
            let [c, d, k] = series_from_tails(u[l], v[l], f7[l], f8[l]);
            ArcFns {
                c,
                d,
                k,
                s: 1.0 - u[l] * u[l] * d[0],
            }
        })
    } else {
        [arc_fns(u[0]), arc_fns(u[1])]
    }
}

/// Evaluates [`ArcFns`] at u.
#[inline]
pub fn arc_fns(u: f64) -> ArcFns {
    if u.abs() < 1.0 {
        let [c, d, k] = even_series3(u);
        ArcFns {
            c,
            d,
            k,
            s: 1.0 - u * u * d[0], // S(u) = 1 − u² D(u)
        }
    } else {
        let (s, co) = u.sin_cos();
        let r = 1.0 / u;
        let (r2, r3) = (r * r, r * r * r);
        let (r4, r5, r6) = (r2 * r2, r2 * r3, r3 * r3);
        let omc = 1.0 - co;
        let ums = u - s;
        let nk = 0.5 * u * u + omc - u * s;
        let nk1 = u * omc;
        let nk2 = omc + u * s;
        ArcFns {
            c: [
                omc * r2,
                s * r2 - 2.0 * omc * r3,
                co * r2 - 4.0 * s * r3 + 6.0 * omc * r4,
            ],
            d: [
                ums * r3,
                omc * r3 - 3.0 * ums * r4,
                s * r3 - 6.0 * omc * r4 + 12.0 * ums * r5,
            ],
            k: [
                nk * r4,
                nk1 * r4 - 4.0 * nk * r5,
                nk2 * r4 - 8.0 * nk1 * r5 + 20.0 * nk * r6,
            ],
            s: s * r,
        }
    }
}

/// Lanes of [`arc_fns_lanes`] (and of the block kernel of [`super::arc`]).
pub const LANES: usize = 4;

/// One f64 per lane; the operators act lane by lane (plain loops that the compiler turns into vector
/// instructions: the same IEEE operations in the same order as the scalar code, so the same bits).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes(pub [f64; LANES]);

impl Lanes {
    /// Every lane = x.
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        Self([x; LANES])
    }

    /// f applied to every lane.
    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Self(std::array::from_fn(|l| f(self.0[l])))
    }
}

macro_rules! lane_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl std::ops::$tr for Lanes {
            type Output = Lanes;
            #[inline(always)]
            fn $f(self, o: Lanes) -> Lanes {
                Lanes(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
        impl std::ops::$tr<f64> for Lanes {
            type Output = Lanes;
            #[inline(always)]
            fn $f(self, o: f64) -> Lanes {
                Lanes(std::array::from_fn(|l| self.0[l] $op o))
            }
        }
        impl std::ops::$tr<Lanes> for f64 {
            type Output = Lanes;
            #[inline(always)]
            fn $f(self, o: Lanes) -> Lanes {
                Lanes(std::array::from_fn(|l| self $op o.0[l]))
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);

/// [`ArcFns`] of [`LANES`] arguments, lane-wise.
#[derive(Clone, Copy, Debug)]
pub struct ArcFnsLanes {
    /// C and derivatives.
    pub c: [Lanes; 3],
    /// D and derivatives.
    pub d: [Lanes; 3],
    /// K and derivatives.
    pub k: [Lanes; 3],
    /// S.
    pub s: Lanes,
}

/// [`arc_fns`] at [`LANES`] arguments: when every |u| < 1 the series runs lane by lane (the operations of
/// `even_series3` in the same order: the same bits), otherwise each lane calls [`arc_fns`].
#[inline(always)]
pub fn arc_fns_lanes(u: Lanes) -> ArcFnsLanes {
    if u.0.iter().all(|x| x.abs() < 1.0) {
        let v = u * u;
        let (mut f7, mut f8) = (Lanes::splat(0.0), Lanes::splat(0.0));
        for k in (0..TAIL_TERMS).rev() {
            f7 = f7 * v + F7[k];
            f8 = f8 * v + F8[k];
        }
        let f6 = 1.0 / 720.0 - v * f8;
        let f5 = 1.0 / 120.0 - v * f7;
        let f4 = 1.0 / 24.0 - v * f6;
        let f3 = 1.0 / 6.0 - v * f5;
        let f2 = 0.5 - v * f4;
        let d2 = (2.0 * f4 - f3) * 0.5;
        let d3 = (3.0 * f5 - f4) * 0.5;
        let d4 = (4.0 * f6 - f5) * 0.5;
        let e2 = (f4 - 5.0 * f5 + 8.0 * f6) * 0.25;
        let e3 = (f5 - 7.0 * f6 + 15.0 * f7) * 0.25;
        let e4 = (f6 - 9.0 * f7 + 24.0 * f8) * 0.25;
        let d = |p: Lanes, p1: Lanes, p2: Lanes| [p, 2.0 * u * p1, 2.0 * p1 + 4.0 * v * p2];
        let dd = d(f3, d3, e3);
        ArcFnsLanes {
            c: d(f2, d2, e2),
            d: dd,
            k: d(f3 - f4, d3 - d4, e3 - e4),
            s: 1.0 - u * u * dd[0],
        }
    } else {
        let f: [ArcFns; LANES] = std::array::from_fn(|l| arc_fns(u.0[l]));
        let g = |pick: &dyn Fn(&ArcFns) -> f64| Lanes(std::array::from_fn(|l| pick(&f[l])));
        ArcFnsLanes {
            c: [g(&|a| a.c[0]), g(&|a| a.c[1]), g(&|a| a.c[2])],
            d: [g(&|a| a.d[0]), g(&|a| a.d[1]), g(&|a| a.d[2])],
            k: [g(&|a| a.k[0]), g(&|a| a.k[1]), g(&|a| a.k[2])],
            s: g(&|a| a.s),
        }
    }
}

/// f(u(t)) as a jet from (f, f′, f″) at u.
#[inline]
pub fn compose(u: Jet2, f: D2) -> Jet2 {
    u.compose(f[0], f[1], f[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed forms evaluated in long-hand at moderate u, and the two branches agree at the switch u = 1
    /// (series vs closed form, within the closed form's cancellation error).
    #[test]
    fn series_and_closed_forms_agree_and_match_the_definitions() {
        for &u in &[1.0f64 - 1e-12, -(1.0 - 1e-12)] {
            let a = arc_fns(u);
            let b = arc_fns(if u > 0.0 { 1.0 } else { -1.0 });
            for (x, y) in
                a.c.iter()
                    .chain(&a.d)
                    .chain(&a.k)
                    .zip(b.c.iter().chain(&b.d).chain(&b.k))
            {
                assert!((x - y).abs() < 1e-11, "{x} vs {y} at the switch");
            }
        }
        for &u in &[0.3f64, 0.9, 1.7, 3.0, 6.0] {
            let f = arc_fns(u);
            assert!((f.c[0] - (1.0 - u.cos()) / (u * u)).abs() < 1e-14);
            assert!((f.d[0] - (u - u.sin()) / u.powi(3)).abs() < 1e-14);
            let k = (0.5 * u * u + 1.0 - u.cos() - u * u.sin()) / u.powi(4);
            assert!((f.k[0] - k).abs() < 1e-13);
            assert!((f.s - u.sin() / u).abs() < 1e-15);
        }
        // limits at 0
        let z = arc_fns(0.0);
        assert_eq!((z.c[0], z.d[0], z.k[0], z.s), (0.5, 1.0 / 6.0, 0.125, 1.0));
    }

    /// The lane-wise evaluation gives the bits of the scalar one, whichever branch each block takes.
    #[test]
    fn lanes_equal_scalar_bitwise() {
        let us = [
            [0.0, 0.3, -0.7, 0.999],
            [0.1, 1.5, -0.2, 0.5],
            [-3.0, 2.5, 6.0, 1.0],
            [1e-9, -1e-300, 0.75, -0.999_999],
        ];
        for u in us {
            let l = arc_fns_lanes(Lanes(u));
            for (k, &uk) in u.iter().enumerate() {
                let s = arc_fns(uk);
                for j in 0..3 {
                    assert_eq!(l.c[j].0[k].to_bits(), s.c[j].to_bits(), "c{j} at {uk}");
                    assert_eq!(l.d[j].0[k].to_bits(), s.d[j].to_bits(), "d{j} at {uk}");
                    assert_eq!(l.k[j].0[k].to_bits(), s.k[j].to_bits(), "k{j} at {uk}");
                }
                assert_eq!(l.s.0[k].to_bits(), s.s.to_bits());
            }
        }
    }

    /// f′ and f″ against central differences of f (both branches).
    #[test]
    fn derivatives_match_finite_differences() {
        let h = 1e-4;
        for &u in &[0.0f64, 0.2, 0.8, 1.2, 2.5, 5.0, -3.0] {
            let (m, p, o) = (arc_fns(u - h), arc_fns(u + h), arc_fns(u));
            for (fm, fp, f0) in [(m.c, p.c, o.c), (m.d, p.d, o.d), (m.k, p.k, o.k)] {
                let d1 = (fp[0] - fm[0]) / (2.0 * h);
                let d2 = (fp[0] - 2.0 * f0[0] + fm[0]) / (h * h);
                assert!((d1 - f0[1]).abs() < 1e-8, "u {u}: f' {d1} vs {}", f0[1]);
                assert!((d2 - f0[2]).abs() < 1e-6, "u {u}: f'' {d2} vs {}", f0[2]);
            }
        }
    }
}
