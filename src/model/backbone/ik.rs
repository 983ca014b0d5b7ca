//! Damped least squares toward a reference shape, shared by the planar modal and the spatial tip IK
//! (paper 002 §2.1-2.2: the modal problem is redundant, so the solution nearest a reference is returned).

use nalgebra::{SMatrix, SVector};

use super::{BackboneError, DlsOptions, IkSolution};

/// Solves M y = b for a small fixed-size M by Gaussian elimination with partial pivoting (None if singular).
pub fn solve_small<const D: usize>(
    mut m: SMatrix<f64, D, D>,
    mut b: SVector<f64, D>,
) -> Option<SVector<f64, D>> {
    for c in 0..D {
        let p = (c..D).max_by(|&i, &j| m[(i, c)].abs().total_cmp(&m[(j, c)].abs()))?;
        if m[(p, c)].is_nan() || m[(p, c)] == 0.0 {
            return None;
        }
        m.swap_rows(c, p);
        b.swap_rows(c, p);
        for r in c + 1..D {
            let f = m[(r, c)] / m[(c, c)];
            for k in c..D {
                m[(r, k)] -= f * m[(c, k)];
            }
            b[r] -= f * b[c];
        }
    }
    for c in (0..D).rev() {
        let mut v = b[c];
        for k in c + 1..D {
            v -= m[(c, k)] * b[k];
        }
        b[c] = v / m[(c, c)];
    }
    Some(b)
}

/// Damped least squares for tip(a) = target, D = 2 (planar) or 3 (spatial), K coefficients.
///
/// Each iteration, with e = target − tip(a), J = ∂tip/∂a, M = J Jᵀ + μ I, μ = λ²·min(|e|, 1): the damped
/// min-norm correction Δ1 = Jᵀ M⁻¹ e plus the pull toward the reference projected (to first order) off the tip,
/// Δ2 = (I − Jᵀ M⁻¹ J)(a_ref − a); together they are the Gauss–Newton step of min |a − a_ref|² subject to the
/// linearised constraint. Each part is capped at `max_step`; a line search shrinks the pull first (to zero), then
/// the correction, until |e| decreases by at least a quarter of the linearised prediction (Armijo), Below `polish_below` (or after half the iterations) the pull is dropped and
/// damped Gauss–Newton polishes the residual quadratically: the result is the reference-nearest solution up to
/// that last polish. `fk` returns
/// (tip, Jacobian) or an error for infeasible coefficients (treated as a rejected step).
pub fn dls<const D: usize, const K: usize>(
    target: &SVector<f64, D>,
    start: &SVector<f64, K>,
    reference: &SVector<f64, K>,
    opts: &DlsOptions,
    mut fk: impl FnMut(&SVector<f64, K>) -> Result<(SVector<f64, D>, SMatrix<f64, D, K>), BackboneError>,
) -> Result<IkSolution<K>, BackboneError> {
    let mut a = *start;
    let (mut x, mut j) = fk(&a)?;
    let mut r = (target - x).norm();
    for it in 0..opts.max_iterations {
        if r < opts.tolerance {
            return Ok(IkSolution {
                coeffs: a,
                residual: r,
                iterations: it,
            });
        }
        let e = target - x;
        let mu = opts.damping * opts.damping * r.min(1.0);
        let m = j * j.transpose() + SMatrix::<f64, D, D>::identity() * mu;
        // Gauss–Newton correction (min-norm) and the first-order tip-neutral pull toward the reference
        let Some(y) = solve_small(m, e) else {
            break;
        };
        let d1 = j.transpose() * y;
        let pull = reference - a;
        let Some(z) = solve_small(m, j * pull) else {
            break;
        };
        let mut d2 = pull - j.transpose() * z;
        let mut d1 = d1;
        let n1 = d1.norm();
        if n1 > opts.max_step {
            d1 *= opts.max_step / n1;
        }
        let n2 = d2.norm();
        if n2 > opts.max_step {
            d2 *= opts.max_step / n2;
        }
        // line search: shrink the pull first (to zero), then the correction
        let mut accepted = false;
        // the pull stops below `polish_below` or after half the iterations: the rest is Gauss–Newton polishing
        let mut t_pull = if r > opts.polish_below && it < opts.max_iterations / 2 {
            1.0
        } else {
            0.0
        };
        let mut t_corr = 1.0;
        for _ in 0..60 {
            let step = d1 * t_corr + d2 * t_pull;
            let predicted = (e - j * step).norm();
            let cand = a + step;
            if let Ok((xc, jc)) = fk(&cand) {
                let rc = (target - xc).norm();
                // sufficient decrease (Armijo): at least a quarter of the decrease the linearisation predicts
                if rc < r && r - rc >= 0.25 * (r - predicted) {
                    a = cand;
                    x = xc;
                    j = jc;
                    r = rc;
                    accepted = true;
                    break;
                }
            }
            if t_pull > 1e-3 {
                t_pull *= 0.25;
            } else if t_pull > 0.0 {
                t_pull = 0.0;
            } else {
                t_corr *= 0.5;
            }
        }
        if !accepted {
            break;
        }
    }
    if r < opts.tolerance {
        return Ok(IkSolution {
            coeffs: a,
            residual: r,
            iterations: opts.max_iterations,
        });
    }
    Err(BackboneError::NotConverged {
        residual: r,
        iterations: opts.max_iterations,
        tolerance: opts.tolerance,
    })
}
