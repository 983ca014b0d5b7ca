//! Cut wrenches by quadrature for any planar backbone (paper 000 Eq 29-30), O(n·q) in one backward sweep.
//!
//! 1. Module i + 1 (s ∈ [i/n, (i+1)/n], split at the density's breakpoints) is integrated by the configured
//!    composite Gauss–Legendre rule: f = ∫ (ρ ẍ − b) ds and m = ∫ [(x − x(i/n)) × (ρ ẍ − b) + j θ̈] ds, with
//!    b = ρ g + b_ext. The node jets (x, ẋ, ẍ) are carried from the module's base jet (exact, from
//!    [`PlanarBackbone::module_rates`]) node to node by [`PlanarBackbone::segment_jet`], so the per-module work
//!    is independent of every other module (parallel).
//! 2. Backward sweep from the tip (the payload's load F_p = m_p (ẍ(1) − g), M_p = J_p θ̈(1) about x(1)):
//!    F_i = F_{i+1} + f_{i+1}, M_i = M_{i+1} + (x((i+1)/n) − x(i/n)) × F_{i+1} + m_{i+1} — the parallel-axis
//!    shift of the moment from x((i+1)/n) to x(i/n). Each moment is accumulated about a nearby point, so there is
//!    no cancellation between large moments about the origin.

use nalgebra::SVector;

use super::{CutWrench, DynamicsConfig, MassModel};
use crate::model::backbone::{FrameJet, Jet2, PlanarBackbone, Vec2};

#[inline]
fn cross(a: &Vec2, b: &Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// ∫ over module i + 1 of (ρ ẍ − b) (as `force`) and of (x − x(i/n)) × (ρ ẍ − b) + j θ̈ (as `moment`, about
/// x(i/n)); `base` is the exact jet at s = i/n.
#[allow(clippy::too_many_arguments)]
pub fn module_integral<B: PlanarBackbone<K>, const K: usize>(
    backbone: &B,
    a: &SVector<f64, K>,
    ad: &SVector<f64, K>,
    add: &SVector<f64, K>,
    cfg: &DynamicsConfig,
    base: &FrameJet,
    i: usize,
    n: usize,
) -> CutWrench {
    let (s0, s1) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
    let m = &cfg.mass;
    let mut x = Jet2::new(base.position.x, base.velocity.x, base.acceleration.x);
    let mut y = Jet2::new(base.position.y, base.velocity.y, base.acceleration.y);
    let mut prev = s0;
    let mut f = Vec2::zeros();
    let mut mom = 0.0;
    m.density.for_pieces(s0, s1, |p0, p1, rho| {
        let b = m.gravity * rho + m.external_load;
        cfg.quadrature.for_each(p0, p1, |s, w| {
            let (dx, dy) = backbone.segment_jet(prev, s, a, ad, add);
            x += dx;
            y += dy;
            prev = s;
            let load = Vec2::new(x.dd, y.dd) * rho - b;
            let r = Vec2::new(x.v, y.v) - base.position;
            f += load * w;
            let mut q = cross(&r, &load);
            if m.rotary_inertia != 0.0 {
                q += m.rotary_inertia * backbone.local_jet(s, a, ad, add).0.dd;
            }
            mom += q * w;
        });
    });
    CutWrench {
        force: f,
        moment: mom,
    }
}

/// The backward sweep (module docs, step 2): `rates` are the n + 1 module-boundary jets, `modules[i]` the
/// integrals of module i + 1 about x(i/n), `tip_theta_dd` = θ̈(1); writes the n cut wrenches.
pub fn backward_sweep(
    rates: &[FrameJet],
    modules: &[CutWrench],
    mass: &MassModel,
    tip_theta_dd: f64,
    cuts: &mut [CutWrench],
) {
    let n = cuts.len();
    let mut f = (rates[n].acceleration - mass.gravity) * mass.payload.mass;
    let mut mom = mass.payload.inertia * tip_theta_dd;
    for i in (0..n).rev() {
        let d = rates[i + 1].position - rates[i].position;
        mom += cross(&d, &f) + modules[i].moment;
        f += modules[i].force;
        cuts[i] = CutWrench {
            force: f,
            moment: mom,
        };
    }
}
