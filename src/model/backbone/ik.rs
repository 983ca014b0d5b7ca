//! Damped least squares toward a reference shape, shared by the planar modal and the spatial tip IK
//! (paper 002 §2.1-2.2: the modal problem is redundant, so the solution nearest a reference is returned).

use nalgebra::{SMatrix, SVector};

use super::{BackboneError, DlsOptions, IkSolution};

/// Solves M y = b for a small fixed-size M by Gaussian elimination with partial pivoting (None if singular).
pub fn solve_small<const D: usize>(mut m: SMatrix<f64, D, D>, mut b: SVector<f64, D>) -> Option<SVector<f64, D>> {
    for c in 0..D {
        let p = (c..D).max_by(|&i, &j| m[(i, c)].abs().total_cmp(&m[(j, c)].abs()))?;
        if !(m[(p, c)].abs() > 0.0) {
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
/// Each iteration, with e = target − tip(a), J = ∂tip/∂a, μ = λ²·min(|e|, 1):
/// a⁺ = a_ref + Jᵀ (J Jᵀ + μ I)⁻¹ (e + J (a − a_ref)) — the Gauss–Newton step of min |a − a_ref|² subject to the
/// linearised constraint; the step is capped at `max_step` and halved until the residual decreases. `fk` returns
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
            return Ok(IkSolution { coeffs: a, residual: r, iterations: it });
        }
        let e = target - x;
        let mu = opts.damping * opts.damping * r.min(1.0);
        let m = j * j.transpose() + SMatrix::<f64, D, D>::identity() * mu;
        let Some(y) = solve_small(m, e + j * (a - reference)) else {
            break;
        };
        let mut step = reference + j.transpose() * y - a;
        let sn = step.norm();
        if sn > opts.max_step {
            step *= opts.max_step / sn;
        }
        let mut accepted = false;
        for _ in 0..40 {
            let cand = a + step;
            if let Ok((xc, jc)) = fk(&cand) {
                let rc = (target - xc).norm();
                if rc < r {
                    a = cand;
                    x = xc;
                    j = jc;
                    r = rc;
                    accepted = true;
                    break;
                }
            }
            step *= 0.5;
        }
        if !accepted {
            break;
        }
    }
    if r < opts.tolerance {
        return Ok(IkSolution { coeffs: a, residual: r, iterations: opts.max_iterations });
    }
    Err(BackboneError::NotConverged { residual: r, iterations: opts.max_iterations, tolerance: opts.tolerance })
}
