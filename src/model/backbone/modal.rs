//! The intrinsic modal backbone (paper 002 §2.1, Eq 3): κ(s) = Σ a_k φ_k(s), ε(s) = Σ α_k ψ_k(s), θ(0) = 0.
//!
//! Here κ is the curvature per unit of the reference parameter s (θ′ = κ), so the true curvature is κ/(1 + ε);
//! paper 002's θ = ∫ (1 + ε) κ dτ is the same model with its κ equal to ours divided by (1 + ε). This keeps θ linear
//! in a (as paper 000's arc θ = a1 s, l = a2 is). θ(s) = Σ a_k Φ_k(s) with the mode integrals Φ_k = ∫₀ˢ φ_k in
//! closed form; x(s) by composite Gauss–Legendre quadrature.

use std::f64::consts::PI;

use nalgebra::SVector;

use super::ik::dls;
use super::{
    check_target, BackboneError, DlsOptions, IkSolution, Local, PlanarBackbone, Quadrature, Vec2,
};

/// A family of mode shapes on s ∈ [0, 1] (unitless functions of s).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModeFamily {
    /// Shifted Legendre polynomials P_k(2s − 1), k = 0, 1, 2, … (orthogonal on [0, 1]).
    Legendre,
    /// 1, cos 2πs, sin 2πs, cos 4πs, sin 4πs, … (paper 002 §2.1's Bessel modes are the 2nd and 3rd, times 2π).
    Fourier,
}

impl ModeFamily {
    /// Writes φ_0(s) … φ_{m−1}(s) into `out` (m = out.len()).
    pub fn values(self, s: f64, out: &mut [f64]) {
        match self {
            ModeFamily::Legendre => {
                let u = 2.0 * s - 1.0;
                let (mut p0, mut p1) = (1.0, u);
                for (k, o) in out.iter_mut().enumerate() {
                    if k == 0 {
                        *o = 1.0;
                        continue;
                    }
                    if k == 1 {
                        *o = u;
                        continue;
                    }
                    let kf = (k - 1) as f64;
                    let p2 = ((2.0 * kf + 1.0) * u * p1 - kf * p0) / (kf + 1.0);
                    p0 = p1;
                    p1 = p2;
                    *o = p2;
                }
            }
            ModeFamily::Fourier => {
                for (k, o) in out.iter_mut().enumerate() {
                    let j = k.div_ceil(2) as f64;
                    *o = if k == 0 {
                        1.0
                    } else if k % 2 == 1 {
                        (2.0 * PI * j * s).cos()
                    } else {
                        (2.0 * PI * j * s).sin()
                    };
                }
            }
        }
    }

    /// Writes Φ_k(s) = ∫₀ˢ φ_k(σ) dσ, k = 0 … m−1, in closed form. Legendre: Φ_0 = s,
    /// Φ_k = (P_{k+1}(u) − P_{k−1}(u))/(2(2k + 1)), u = 2s − 1 (the constant vanishes since P_{k±1}(−1) agree).
    /// Fourier: sin(2πjs)/(2πj) and (1 − cos 2πjs)/(2πj) = sin²(πjs)/(πj).
    pub fn integrals(self, s: f64, out: &mut [f64]) {
        match self {
            ModeFamily::Legendre => {
                let u = 2.0 * s - 1.0;
                // p_prev = P_{k-1}, p = P_k
                let (mut p_prev, mut p) = (1.0, u);
                for (k, o) in out.iter_mut().enumerate() {
                    if k == 0 {
                        *o = s;
                        continue;
                    }
                    let kf = k as f64;
                    let p_next = ((2.0 * kf + 1.0) * u * p - kf * p_prev) / (kf + 1.0);
                    *o = (p_next - p_prev) / (2.0 * (2.0 * kf + 1.0));
                    p_prev = p;
                    p = p_next;
                }
            }
            ModeFamily::Fourier => {
                for (k, o) in out.iter_mut().enumerate() {
                    let j = k.div_ceil(2) as f64;
                    *o = if k == 0 {
                        s
                    } else if k % 2 == 1 {
                        (2.0 * PI * j * s).sin() / (2.0 * PI * j)
                    } else {
                        (PI * j * s).sin().powi(2) / (PI * j)
                    };
                }
            }
        }
    }
}

/// A planar modal backbone with K = `n_curv` + `n_ext` coefficients a = (a_0 … a_{n_curv−1}, α_0 … α_{n_ext−1}):
/// κ = Σ a_k φ_k (rad per unit s), ε = Σ α_k ψ_k (unitless). Paper 002 §2.1 Eq 3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Modal<const K: usize> {
    curvature: ModeFamily,
    extension: ModeFamily,
    n_curv: usize,
    quad: Quadrature,
    ext_cost: f64,
}

impl<const K: usize> Modal<K> {
    /// `n_curv` ≥ 1 curvature modes of `curvature`, the remaining K − n_curv extension modes of `extension`.
    pub fn new(
        curvature: ModeFamily,
        n_curv: usize,
        extension: ModeFamily,
        quad: Quadrature,
    ) -> Result<Self, BackboneError> {
        if n_curv == 0 || n_curv > K {
            return Err(BackboneError::Config {
                field: "n_curv",
                value: n_curv as f64,
                allowed: "1..=K",
            });
        }
        Ok(Self {
            curvature,
            extension,
            n_curv,
            quad,
            ext_cost: 10.0,
        })
    }

    /// Weight of the extension coefficients in the IK's distance to the reference (default 10: the curvature
    /// coefficients weigh 1). Must be positive.
    pub fn with_extension_cost(mut self, cost: f64) -> Result<Self, BackboneError> {
        if !(cost > 0.0 && cost.is_finite()) {
            return Err(BackboneError::Config {
                field: "ext_cost",
                value: cost,
                allowed: "> 0, finite",
            });
        }
        self.ext_cost = cost;
        Ok(self)
    }

    /// Number of curvature modes (the rest of a are extension modes).
    pub fn n_curv(&self) -> usize {
        self.n_curv
    }

    /// True when there are no extension modes (l ≡ 1, length 1).
    pub fn inextensible(&self) -> bool {
        self.n_curv == K
    }

    /// κ(s; a) (rad per unit s).
    pub fn curvature(&self, s: f64, a: &SVector<f64, K>) -> f64 {
        let mut v = SVector::<f64, K>::zeros();
        self.curvature
            .values(s, &mut v.as_mut_slice()[..self.n_curv]);
        v.dot(a)
    }

    /// Tip IK by damped least squares on the analytic Jacobian (paper 002 §2.1), toward `reference` (the solution
    /// nearest it, locally, in the metric |Δa_curv|² + ext_cost·|Δα|²), starting from `start`. Inextensible: |target| > 1 is refused at
    /// once ([`BackboneError::BeyondLength`]); l ≤ 0 steps are rejected; non-convergence is an error.
    pub fn ik_tip(
        &self,
        target: &Vec2,
        start: &SVector<f64, K>,
        reference: &SVector<f64, K>,
        opts: &DlsOptions,
    ) -> Result<IkSolution<K>, BackboneError> {
        check_target(target.as_slice())?;
        let r = target.norm();
        if self.inextensible() && r > 1.0 {
            return Err(BackboneError::BeyondLength {
                distance: r,
                length: 1.0,
            });
        }
        // metric: extension modes cost `ext_cost` (stretching is stiff; it keeps the path away from l ≤ 0).
        // Work in b = √w ⊙ a, so the Euclidean DLS on b is the weighted one on a.
        let sw = SVector::<f64, K>::from_fn(|i, _| {
            if i < self.n_curv {
                1.0
            } else {
                self.ext_cost.sqrt()
            }
        });
        let to_a = |b: &SVector<f64, K>| b.component_div(&sw);
        let sol = dls(
            target,
            &start.component_mul(&sw),
            &reference.component_mul(&sw),
            opts,
            |b| {
                let a = to_a(b);
                self.validate(&a)?;
                let mut j = self.tip_jacobian(&a);
                for c in 0..K {
                    let s = sw[c];
                    j.column_mut(c).unscale_mut(s);
                }
                Ok((self.tip(&a), j))
            },
        )?;
        Ok(IkSolution {
            coeffs: to_a(&sol.coeffs),
            ..sol
        })
    }
}

impl<const K: usize> PlanarBackbone<K> for Modal<K> {
    fn local(&self, s: f64, a: &SVector<f64, K>) -> Local<K> {
        let mut dtheta = SVector::<f64, K>::zeros();
        let mut dext = SVector::<f64, K>::zeros();
        self.curvature
            .integrals(s, &mut dtheta.as_mut_slice()[..self.n_curv]);
        self.extension
            .values(s, &mut dext.as_mut_slice()[self.n_curv..]);
        Local {
            theta: dtheta.dot(a),
            ext: 1.0 + dext.dot(a),
            dtheta,
            dext,
        }
    }

    fn quadrature(&self) -> &Quadrature {
        &self.quad
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_integrals_differentiate_to_the_modes() {
        for fam in [ModeFamily::Legendre, ModeFamily::Fourier] {
            let (mut v, mut ip, mut im) = ([0.0; 7], [0.0; 7], [0.0; 7]);
            let h = 1e-6;
            for &s in &[0.0, 0.13, 0.5, 0.77, 1.0] {
                fam.values(s, &mut v);
                fam.integrals(s + h, &mut ip);
                fam.integrals(s - h, &mut im);
                for k in 0..7 {
                    let d = (ip[k] - im[k]) / (2.0 * h);
                    assert!(
                        (d - v[k]).abs() < 1e-8,
                        "{fam:?} k {k} s {s}: {d} vs {}",
                        v[k]
                    );
                }
            }
            fam.integrals(0.0, &mut ip);
            assert!(ip.iter().all(|x| x.abs() < 1e-15), "{fam:?} Φ(0) = {ip:?}");
        }
        // Legendre oracle: P_2(u) = (3u² − 1)/2, P_3 = (5u³ − 3u)/2
        let mut v = [0.0; 4];
        ModeFamily::Legendre.values(0.8, &mut v);
        let u: f64 = 0.6;
        assert!((v[2] - (3.0 * u * u - 1.0) / 2.0).abs() < 1e-15);
        assert!((v[3] - (5.0 * u.powi(3) - 3.0 * u) / 2.0).abs() < 1e-15);
    }
}
