//! The reference: exact inverse dynamics of the real chain the continuum approximates — n rigid plates, plate k
//! (1..n) posed at the module frame H(k/n) = (x(k/n), θ(k/n)) of the same curve and moving with its exact
//! velocity and acceleration ([`PlanarBackbone::module_rates`](crate::model::backbone::PlanarBackbone::module_rates)),
//! with lumped mass m_k = ∫_{(k−1)/n}^{k/n} ρ ds (so total mass equals the continuum's), rotational inertia
//! J_k = j/n about its own centre x(k/n), lumped external load b_ext/n, and the payload added to plate n.
//!
//! Newton–Euler backward sweep (Pinocchio's rnea backward pass, planar, gravity as a base acceleration):
//! with φ_k = m_k (ẍ_k − g) − b_ext/n and τ_k = J_k θ̈_k, starting from F_n = M_n = 0 beyond the tip,
//! F_{k−1} = F_k + φ_k and M_{k−1} = M_k + (x_k − x_{k−1}) × (F_k + φ_k) + τ_k (about x_{k−1}): the wrench
//! the proximal part exerts on plates k..n at cut k − 1, the same convention as the continuum ([`super`]).
//! Lumping each module's mass at its distal face moves it by up to 1/n of the module along the curve, so the
//! continuum differs from this chain by O(1/n) (measured in tests/dynamics.rs).

use super::{CutWrench, MassModel};
use crate::model::backbone::{FrameJet, Vec2};

#[inline]
fn cross(a: &Vec2, b: &Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// The sweep over the n + 1 module-boundary jets `rates` into `cuts` (n).
pub fn sweep(rates: &[FrameJet], mass: &MassModel, cuts: &mut [CutWrench]) {
    let n = cuts.len();
    let nf = n as f64;
    let mut f = Vec2::zeros();
    let mut mom = 0.0;
    for k in (1..=n).rev() {
        let (s0, s1) = ((k - 1) as f64 / nf, k as f64 / nf);
        let mut mk = mass.density.mass(s0, s1);
        let mut jk = mass.rotary_inertia / nf;
        if k == n {
            mk += mass.payload.mass;
            jk += mass.payload.inertia;
        }
        let r = &rates[k];
        let phi = (r.acceleration - mass.gravity) * mk - mass.external_load / nf;
        f += phi;
        mom += cross(&(r.position - rates[k - 1].position), &f) + jk * r.theta.dd;
        cuts[k - 1] = CutWrench {
            force: f,
            moment: mom,
        };
    }
}
