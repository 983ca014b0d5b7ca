//! The sinc-like functions of the arc closed form (module [`super::arc`]), each with its first two derivatives,
//! without the 0/0 at u = 0 and without cancellation near it:
//!
//! * S(u) = sin u / u,
//! * C(u) = (1 − cos u)/u² = Σ_{m≥0} (−1)^m u^{2m}/(2m+2)!,
//! * D(u) = (u − sin u)/u³ = Σ_{m≥0} (−1)^m u^{2m}/(2m+3)!,
//! * K(u) = (u²/2 + 1 − cos u − u sin u)/u⁴ = Σ_{m≥0} (−1)^m (2m+3) u^{2m}/(2m+4)!.
//!
//! For |u| < 1 the even power series (Horner in v = u², 10 terms, truncation < 1e-19 in f, f′, f″); beyond, the closed forms
//! and their exact derivatives (one `sin_cos`). Derivatives of an even series f = P(v): f′ = 2u P′(v),
//! f″ = 2P′(v) + 4v P″(v).

use crate::model::backbone::Jet2;

const TERMS: usize = 10;

const fn fact(k: usize) -> f64 {
    let mut f = 1.0;
    let mut i = 2;
    while i <= k {
        f *= i as f64;
        i += 1;
    }
    f
}

const fn coeffs(kind: u8) -> [f64; TERMS] {
    let mut c = [0.0; TERMS];
    let mut m = 0;
    while m < TERMS {
        let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
        c[m] = match kind {
            0 => sign / fact(2 * m + 2),
            1 => sign / fact(2 * m + 3),
            _ => sign * (2 * m + 3) as f64 / fact(2 * m + 4),
        };
        m += 1;
    }
    c
}

const CC: [f64; TERMS] = coeffs(0);
const CD: [f64; TERMS] = coeffs(1);
const CK: [f64; TERMS] = coeffs(2);

/// A value with its first two derivatives in u: (f, f′, f″).
pub type D2 = [f64; 3];

/// Lanes of the fused Horner evaluation: P, P′, P″ of C, D, K (P′ = Σ (k+1) c_{k+1} v^k, P″ = Σ (k+2)(k+1)
/// c_{k+2} v^k, so all nine are plain Horner chains in the same v; one padding lane for pairs of SIMD lanes).
const LANES: usize = 10;

const fn lane_table() -> [[f64; LANES]; TERMS] {
    let fam = [CC, CD, CK];
    let mut t = [[0.0; LANES]; TERMS];
    let mut k = 0;
    while k < TERMS {
        let mut f = 0;
        while f < 3 {
            t[k][f] = fam[f][k];
            if k + 1 < TERMS {
                t[k][3 + f] = (k + 1) as f64 * fam[f][k + 1];
            }
            if k + 2 < TERMS {
                t[k][6 + f] = ((k + 2) * (k + 1)) as f64 * fam[f][k + 2];
            }
            f += 1;
        }
        k += 1;
    }
    t
}

const LANE_TABLE: [[f64; LANES]; TERMS] = lane_table();

/// (C, D, K) as (f, f′, f″) in u from their even series: f = P(v), f′ = 2u P′(v), f″ = 2P′(v) + 4v P″(v).
#[inline]
fn even_series3(u: f64) -> [D2; 3] {
    let v = u * u;
    let mut p = [0.0; LANES];
    for row in LANE_TABLE.iter().rev() {
        for (pj, cj) in p.iter_mut().zip(row) {
            *pj = *pj * v + cj;
        }
    }
    std::array::from_fn(|f| {
        [
            p[f],
            2.0 * u * p[3 + f],
            2.0 * p[3 + f] + 4.0 * v * p[6 + f],
        ]
    })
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
