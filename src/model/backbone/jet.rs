//! Second-order forward-mode jets in time: a value with its exact first and second time derivatives.
//!
//! A [`Jet2`] carries (f, ḟ, f̈) of a scalar f(t) at one instant. Arithmetic and elementary functions follow the
//! chain rule exactly, so pushing the coefficient trajectory (a, ȧ, ä) through θ(s; a), l(s; a) and the quadrature
//! of paper 000 Eq 8-13 yields ẋ and ẍ without finite differences. Unitless container: the units are those of f
//! and f per second, per second².

use std::ops::{Add, AddAssign, Mul, Neg, Sub};

/// (value, first time derivative, second time derivative) of a scalar: f, ḟ = df/dt, f̈ = d²f/dt².
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Jet2 {
    /// f(t).
    pub v: f64,
    /// ḟ(t) (units of f per second).
    pub d: f64,
    /// f̈(t) (units of f per second²).
    pub dd: f64,
}

impl Jet2 {
    /// A jet from its three parts.
    pub const fn new(v: f64, d: f64, dd: f64) -> Self {
        Self { v, d, dd }
    }

    /// A constant (zero derivatives).
    pub const fn constant(v: f64) -> Self {
        Self { v, d: 0.0, dd: 0.0 }
    }

    /// f(u(t)) given f(u), f′(u), f″(u) at u = self.v: (f, f′u̇, f′ü + f″u̇²).
    pub fn compose(self, f: f64, f1: f64, f2: f64) -> Self {
        Self {
            v: f,
            d: f1 * self.d,
            dd: f1 * self.dd + f2 * self.d * self.d,
        }
    }

    /// sin of a jet.
    pub fn sin(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.compose(s, c, -s)
    }

    /// cos of a jet.
    pub fn cos(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.compose(c, -s, -c)
    }

    /// (sin, cos) of a jet, sharing one `sin_cos`.
    pub fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.v.sin_cos();
        (self.compose(s, c, -s), self.compose(c, -s, -c))
    }
}

impl Add for Jet2 {
    type Output = Jet2;
    fn add(self, o: Jet2) -> Jet2 {
        Jet2::new(self.v + o.v, self.d + o.d, self.dd + o.dd)
    }
}

impl AddAssign for Jet2 {
    fn add_assign(&mut self, o: Jet2) {
        *self = *self + o;
    }
}

impl Sub for Jet2 {
    type Output = Jet2;
    fn sub(self, o: Jet2) -> Jet2 {
        Jet2::new(self.v - o.v, self.d - o.d, self.dd - o.dd)
    }
}

impl Neg for Jet2 {
    type Output = Jet2;
    fn neg(self) -> Jet2 {
        Jet2::new(-self.v, -self.d, -self.dd)
    }
}

impl Mul for Jet2 {
    type Output = Jet2;
    fn mul(self, o: Jet2) -> Jet2 {
        Jet2::new(
            self.v * o.v,
            self.d * o.v + self.v * o.d,
            self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd,
        )
    }
}

impl Mul<f64> for Jet2 {
    type Output = Jet2;
    fn mul(self, k: f64) -> Jet2 {
        Jet2::new(self.v * k, self.d * k, self.dd * k)
    }
}

/// sinc(u) = sin(u)/u and its first two derivatives, accurate to a few ulp for every u, including u → 0
/// (Taylor series for |u| < 1, closed forms beyond). Used by the arc closed forms (paper 000 Eq 20-21, 36-41).
pub fn sinc_d2(u: f64) -> (f64, f64, f64) {
    if u.abs() < 1.0 {
        // sinc = Σ c_k u^{2k}, c_k = (−1)^k / (2k+1)!
        let u2 = u * u;
        let (mut f, mut f1, mut f2) = (1.0, 0.0, 0.0);
        let mut c = 1.0;
        let mut p = 1.0; // u^{2k-2}
        for k in 1..=12 {
            let kf = k as f64;
            c = -c / ((2.0 * kf) * (2.0 * kf + 1.0));
            f2 += c * 2.0 * kf * (2.0 * kf - 1.0) * p;
            f1 += c * 2.0 * kf * p * u;
            p *= u2;
            f += c * p;
        }
        (f, f1, f2)
    } else {
        let (s, c) = u.sin_cos();
        let u2 = u * u;
        (
            s / u,
            (u * c - s) / u2,
            ((2.0 - u2) * s - 2.0 * u * c) / (u2 * u),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sinc_series_meets_closed_form_at_the_switch() {
        for &u in &[0.999_999_999, -0.999_999_999, 1.0, 0.5, 1e-8] {
            let (f, f1, f2) = sinc_d2(u);
            let (s, c) = u.sin_cos();
            assert!((f - s / u).abs() < 1e-15, "{u}");
            if u.abs() > 0.4 {
                assert!((f1 - (u * c - s) / (u * u)).abs() < 1e-14, "{u}");
                assert!(
                    (f2 - ((2.0 - u * u) * s - 2.0 * u * c) / u.powi(3)).abs() < 1e-13,
                    "{u}"
                );
            }
        }
        let (f, f1, f2) = sinc_d2(0.0);
        assert_eq!((f, f1, f2), (1.0, 0.0, -1.0 / 3.0));
    }

    #[test]
    fn jet_product_rule_matches_polynomial() {
        // f(t) = t² · sin t at t = 0.7: ḟ = 2t sin t + t² cos t, f̈ = 2 sin t + 4t cos t − t² sin t
        let t = 0.7;
        let tj = Jet2::new(t, 1.0, 0.0);
        let f = tj * tj * tj.sin();
        assert!((f.d - (2.0 * t * t.sin() + t * t * t.cos())).abs() < 1e-15);
        assert!((f.dd - (2.0 * t.sin() + 4.0 * t * t.cos() - t * t * t.sin())).abs() < 1e-14);
    }
}
