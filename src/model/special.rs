//! Special functions used by the backbone models: the Bessel function of the first kind J0 (and J1 = −J0′) and
//! the restricted inverse of J0 on its first decreasing branch [0, j₀,₁] (paper 002 §2.1: tip of the Bessel-mode
//! backbone; paper 001 §4: the tunnel exterior segment a = (2π/s1)·J0⁻¹(h/s1)).
//!
//! Accuracy: power series for |x| ≤ 14 (alternating terms peak near e^|x|/(2π|x|) ≈ 1e4, so absolute error
//! ≈ 1e-12 at the switch and far better below ~5), Hankel asymptotic expansion beyond, truncated at its smallest
//! term (≈ e^(−2|x|)). Checked in the tests against Abramowitz & Stegun Table 9.1 (2e-10, the table's own
//! precision), the zeros j₀,₁ and j₀,₂, continuity at the switch, and J1 = −dJ0/dx by finite differences.

/// First zero of J0: j₀,₁ = 2.404825557695773 (end of the restricted domain of [`j0_inverse`]).
pub const J0_FIRST_ZERO: f64 = 2.404_825_557_695_773;

/// Series below, asymptotic expansion above: both ≈ 1e-12 absolute at the switch.
const SWITCH: f64 = 14.0;

fn series(x: f64, order: u32) -> f64 {
    // J_n(x) = Σ_k (−1)^k (x/2)^{2k+n} / (k! (k+n)!)
    let h = 0.5 * x;
    let mut term = if order == 0 { 1.0 } else { h };
    let mut sum = term;
    let q = -h * h;
    let n = order as f64;
    for k in 1..200 {
        let kf = k as f64;
        term *= q / (kf * (kf + n));
        sum += term;
        if term.abs() < 1e-17 * sum.abs().max(1e-300) {
            break;
        }
    }
    sum
}

fn asymptotic(x: f64, order: u32) -> f64 {
    // Hankel: J_n(x) ≈ √(2/(πx)) [P cos χ − Q sin χ], χ = x − (2n+1)π/4, μ = 4n².
    let mu = 4.0 * (order as f64).powi(2);
    let z = 8.0 * x;
    let mut p = 1.0;
    let mut q = 0.0;
    let mut term = 1.0f64;
    let mut k = 1;
    let mut last = f64::INFINITY;
    // terms a_k = Π_{j=1..k} (μ − (2j−1)²) / (k! z^k)
    loop {
        let odd = (2 * k - 1) as f64;
        let next = term * (mu - odd * odd) / (k as f64 * z);
        // semi-convergent: stop at the smallest term
        if next.abs() >= last || next.abs() < 1e-17 {
            break;
        }
        term = next;
        last = term.abs();
        if k % 2 == 1 {
            q += if (k / 2) % 2 == 0 { term } else { -term };
        } else {
            p += if (k / 2) % 2 == 1 { -term } else { term };
        }
        k += 1;
    }
    let chi = x - (2.0 * order as f64 + 1.0) * std::f64::consts::FRAC_PI_4;
    (2.0 / (std::f64::consts::PI * x)).sqrt() * (p * chi.cos() - q * chi.sin())
}

/// J0(x), the Bessel function of the first kind of order 0 (even in x).
pub fn j0(x: f64) -> f64 {
    let a = x.abs();
    if a <= SWITCH {
        series(a, 0)
    } else {
        asymptotic(a, 0)
    }
}

/// J1(x) = −J0′(x) (odd in x).
pub fn j1(x: f64) -> f64 {
    let a = x.abs();
    let v = if a <= SWITCH {
        series(a, 1)
    } else {
        asymptotic(a, 1)
    };
    if x < 0.0 {
        -v
    } else {
        v
    }
}

/// The restricted inverse of J0: the x ∈ [0, j₀,₁] with J0(x) = y, for y ∈ [0, 1] (J0 is strictly decreasing
/// there). `None` outside [0, 1] or for non-finite y. Newton on J0(x) − y with J0′ = −J1, started from the
/// series inversion x ≈ 2√(1 − y) near y = 1 and safeguarded by bisection; converges to ~1e-15.
pub fn j0_inverse(y: f64) -> Option<f64> {
    if !(0.0..=1.0).contains(&y) {
        return None;
    }
    if y == 1.0 {
        return Some(0.0);
    }
    if y == 0.0 {
        return Some(J0_FIRST_ZERO);
    }
    let (mut lo, mut hi) = (0.0f64, J0_FIRST_ZERO);
    // J0(x) ≈ 1 − x²/4 + x⁴/64: invert the quadratic in x² for a start value
    let d = (1.0 - y).max(0.0);
    let mut x = (8.0 - 8.0 * (1.0 - d).sqrt().max(0.0)).max(0.0).sqrt();
    if !(x > lo && x < hi && x.is_finite()) {
        x = 2.0 * d.sqrt();
    }
    x = x.clamp(1e-300, hi);
    for _ in 0..100 {
        let f = j0(x) - y;
        // bracket maintenance (J0 decreasing on the branch)
        if f > 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        let df = -j1(x);
        let mut next = if df != 0.0 {
            x - f / df
        } else {
            0.5 * (lo + hi)
        };
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - x).abs() <= 1e-16 * x.max(1.0) {
            return Some(next);
        }
        x = next;
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Abramowitz & Stegun Table 9.1 (10 significant digits) and the first zeros.
    #[test]
    fn matches_tables_and_zeros() {
        let table = [
            (0.0, 1.0, 0.0),
            (0.5, 0.938_469_807_2, 0.242_268_457_7),
            (1.0, 0.765_197_686_6, 0.440_050_585_7),
            (2.0, 0.223_890_779_1, 0.576_724_807_8),
            (2.5, -0.048_383_776_4, 0.497_094_102_5),
            (5.0, -0.177_596_771_3, -0.327_579_137_6),
            (10.0, -0.245_935_764_5, 0.043_472_746_2),
            (15.0, -0.014_224_472_8, 0.205_104_038_6),
            (20.0, 0.167_024_664_3, 0.066_833_124_2),
        ];
        for (x, j0x, j1x) in table {
            assert!((j0(x) - j0x).abs() < 2e-10, "J0({x}) = {} vs {j0x}", j0(x));
            assert!((j1(x) - j1x).abs() < 2e-10, "J1({x}) = {} vs {j1x}", j1(x));
        }
        assert!(j0(J0_FIRST_ZERO).abs() < 1e-15);
        assert!(j0(5.520_078_110_286_311).abs() < 1e-14);
        // continuity across the series/asymptotic switch
        assert!((j0(SWITCH - 1e-12) - j0(SWITCH + 1e-12)).abs() < 5e-12);
        assert!((j1(SWITCH - 1e-12) - j1(SWITCH + 1e-12)).abs() < 5e-12);
    }

    #[test]
    fn j1_is_minus_derivative_of_j0() {
        for k in 0..400 {
            let x = -20.0 + 0.1 * k as f64 + 0.013;
            // fourth-order central difference: truncation ≈ h⁴/30, round-off ≈ 1e-12/h
            let h = 1e-2;
            let fd = (j0(x - 2.0 * h) - 8.0 * j0(x - h) + 8.0 * j0(x + h) - j0(x + 2.0 * h))
                / (12.0 * h);
            assert!((fd + j1(x)).abs() < 2e-9, "x = {x}: {fd} vs {}", -j1(x));
        }
    }

    #[test]
    fn inverse_round_trips_on_the_first_branch() {
        for k in 0..=1000 {
            let y = k as f64 / 1000.0;
            let x = j0_inverse(y).unwrap();
            assert!((0.0..=J0_FIRST_ZERO).contains(&x));
            assert!((j0(x) - y).abs() < 1e-14, "y = {y}: J0({x}) = {}", j0(x));
        }
        for k in 0..=1000 {
            let x = J0_FIRST_ZERO * k as f64 / 1000.0;
            let back = j0_inverse(j0(x)).unwrap();
            // near x = 0 J0 is flat (J0 ≈ 1 − x²/4): the inverse is only as good as √ε there
            let tol = if x < 1e-3 { 1e-7 } else { 1e-11 };
            assert!((back - x).abs() < tol, "x = {x}: {back}");
        }
        assert_eq!(j0_inverse(1.5), None);
        assert_eq!(j0_inverse(-0.1), None);
        assert_eq!(j0_inverse(f64::NAN), None);
    }
}
