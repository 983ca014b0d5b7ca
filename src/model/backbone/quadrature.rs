//! Composite Gauss–Legendre quadrature on sub-intervals of the curve parameter s ∈ [0, 1].

use super::error::BackboneError;

/// Largest number of Gauss–Legendre points per panel.
pub const MAX_GL_POINTS: usize = 16;

/// Composite Gauss–Legendre rule: `panels` equal panels per unit of s, `points` nodes per panel (exact for
/// polynomials of degree 2·points − 1 on each panel; error O(h^{2·points}) for smooth integrands, h = 1/panels).
/// An interval [s0, s1] is split into max(1, ⌈panels·(s1 − s0)⌉) equal panels. Nodes and weights are computed once
/// (Newton on P_points) and stored in fixed arrays: evaluation never allocates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quadrature {
    panels: usize,
    points: usize,
    nodes: [f64; MAX_GL_POINTS],
    weights: [f64; MAX_GL_POINTS],
}

impl Quadrature {
    /// A rule with `panels` ≥ 1 panels per unit s and 1 ≤ `points` ≤ [`MAX_GL_POINTS`] nodes per panel.
    pub fn new(panels: usize, points: usize) -> Result<Self, BackboneError> {
        if panels == 0 {
            return Err(BackboneError::Config {
                field: "panels",
                value: 0.0,
                allowed: ">= 1",
            });
        }
        if points == 0 || points > MAX_GL_POINTS {
            return Err(BackboneError::Config {
                field: "points",
                value: points as f64,
                allowed: "1..=16",
            });
        }
        let mut nodes = [0.0; MAX_GL_POINTS];
        let mut weights = [0.0; MAX_GL_POINTS];
        let n = points;
        for i in 0..n {
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let kf = k as f64;
                    let p2 = ((2.0 * kf - 1.0) * x * p1 - (kf - 1.0) * p0) / kf;
                    p0 = p1;
                    p1 = p2;
                }
                let pn = if n == 1 { x } else { p1 };
                let pm = if n == 1 { 1.0 } else { p0 };
                dp = n as f64 * (x * pn - pm) / (x * x - 1.0);
                let dx = pn / dp;
                x -= dx;
                if dx.abs() < 1e-16 {
                    break;
                }
            }
            // map [-1, 1] → [0, 1]
            nodes[i] = 0.5 * (1.0 - x);
            weights[i] = 1.0 / ((1.0 - x * x) * dp * dp);
        }
        Ok(Self {
            panels,
            points,
            nodes,
            weights,
        })
    }

    /// Panels per unit of s.
    pub fn panels(&self) -> usize {
        self.panels
    }

    /// Nodes per panel.
    pub fn points(&self) -> usize {
        self.points
    }

    /// Calls `f(σ, w)` for every node σ ∈ [s0, s1] with weight w (Σ w = s1 − s0).
    #[inline]
    pub fn for_each(&self, s0: f64, s1: f64, mut f: impl FnMut(f64, f64)) {
        let len = s1 - s0;
        if len == 0.0 {
            return;
        }
        let m = ((self.panels as f64 * len.abs() - 1e-9).ceil() as usize).max(1);
        let h = len / m as f64;
        for j in 0..m {
            let a = s0 + j as f64 * h;
            for i in 0..self.points {
                f(a + h * self.nodes[i], h * self.weights[i]);
            }
        }
    }
}

impl Default for Quadrature {
    /// 8 panels × 8 points (degree 15 per panel).
    fn default() -> Self {
        Self::new(8, 8).expect("valid default")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_for_polynomials_up_to_degree_2p_minus_1() {
        for p in 1..=MAX_GL_POINTS {
            let q = Quadrature::new(1, p).unwrap();
            let deg = 2 * p - 1;
            let mut sum = 0.0;
            q.for_each(0.0, 1.0, |s, w| sum += w * s.powi(deg as i32));
            assert!((sum - 1.0 / (deg as f64 + 1.0)).abs() < 1e-14, "p = {p}");
        }
    }
}
