//! Continuum inverse dynamics of hyper-redundant robots (paper 000 §3-4, Eq 26-31, 42-47; spatial form paper 002
//! §2.3.2), its projection onto the actuators of each module, and the exact Newton–Euler reference of the real
//! chain it approximates.
//!
//! # Convention (DESIGN.md) and why the signs are what they are
//! Planar base frame, s ∈ [0, 1], module i (1..n) spans [(i−1)/n, i/n], cut i (0..n−1) at σ = i/n. The cut
//! wrench (F_i, M_i) is **what the proximal part exerts on everything distal of the cut**, the moment taken about
//! the backbone point x(σ). Newton's second law for the distal part s ∈ [σ, 1] (paper 000 Eq 27, 29; paper 002
//! §2.3.2) with body-force density b = ρ g + b_ext (N per unit s, gravity included) reads
//! d/dt ∫_σ^1 ρ ẋ ds = F(σ) + ∫_σ^1 b ds, and the moment balance about x(σ) reads
//! ∫_σ^1 (x − x(σ)) × ρ ẍ ds = M(σ) + ∫_σ^1 (x − x(σ)) × b ds (the angular form of the particle law holds about
//! any point because it is the moment of the force balance of every particle). Hence
//!
//! * F_i = ∫_σ^1 ρ ẍ ds − ∫_σ^1 b ds + F_payload,
//! * M_i = ∫_σ^1 (x − x(σ)) × (ρ ẍ − b) ds + ∫_σ^1 j θ̈ ds + (x(1) − x(σ)) × F_payload + J_p θ̈(1),
//!
//! with ρ (kg per unit s, so mass is conserved as modules extend, Eq 26), j the rotary inertia per unit s
//! (kg·m², 0 in the paper), and a tip payload (mass m_p at x(1), inertia J_p) whose load is
//! F_payload = m_p (ẍ(1) − g). The paper's F(σ, t) is "the internal force transmitted to the distal end by the
//! lower end": the same sign. In statics F_i = −(weight of everything distal) (points up under gravity −y) and
//! M_i = −(moment of that weight about x(σ)).
//!
//! # Pieces
//! * [`PlanarDynamics`]: the pre-sized workspace (Pinocchio's Model/Data split: configuration fixed at `new`,
//!   buffers sized once). [`PlanarDynamics::compute_arc`] (closed form, [`arc`]),
//!   [`PlanarDynamics::compute`] (quadrature for any [`PlanarBackbone`], [`quadrature`]),
//!   [`PlanarDynamics::compute_newton_euler`] (the reference, [`newton_euler`]); each also projects onto the
//!   planar truss ([`truss`], Eq 31). None allocates.
//! * [`spatial::SpatialDynamics`]: the 3-D form for [`SpatialModal`](crate::model::backbone::spatial::SpatialModal)
//!   backbones and the Stewart-platform projection.
//! * [`helix::HelixDynamics`]: the exact O(1)-per-cut form for the helix (the spatial arc) with one congruent
//!   Stewart projection per cycle, and its 3-D point-mass plate-chain Newton–Euler reference.
//! * [`pool::WorkerPool`]: a persistent worker pool for evaluating cuts in parallel (bitwise identical to serial).
//!
//! A 1 kHz node builds one [`PlanarDynamics`] at start-up and per cycle calls
//! `let cuts = dynamics.compute_arc(&arc, &a, &ad, &add)?; let legs = dynamics.member_forces();`.

pub mod arc;
pub mod helix;
pub mod newton_euler;
pub use crate::model::pool;
pub mod quadrature;
pub mod series;
pub mod spatial;
pub mod truss;

use nalgebra::SVector;

use crate::model::backbone::arc::Arc;
use crate::model::backbone::{BackboneError, FrameJet, PlanarBackbone, Quadrature, Vec2};
use pool::WorkerPool;
pub use truss::{CutStatus, TrussConfig};

/// The closed form runs on the pool only from this many cuts (below, one core is faster).
pub const ARC_MIN_PARALLEL: usize = 2048;

/// Largest number of pieces of a piecewise-constant density.
pub const MAX_PIECES: usize = 16;

/// The wrench at one cut (DESIGN.md): what the proximal part exerts on everything distal of cut i (σ = i/n).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct CutWrench {
    /// F_i (N), planar base frame.
    pub force: Vec2,
    /// M_i (N·m, CCW positive) about the backbone point x(i/n).
    pub moment: f64,
}

/// Errors of the dynamics models; every variant names the field, its value and the allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// A configuration or input value outside its allowed range.
    #[error("{field} = {value} is outside the allowed range {allowed}")]
    Range {
        /// Field name.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// The allowed range, in words.
        allowed: &'static str,
    },
    /// A method needs a uniform density but the configured one is piecewise.
    #[error(
        "{method} needs a uniform density; the configured density has {pieces} pieces (allowed: 1)"
    )]
    NonUniformDensity {
        /// The method that refused.
        method: &'static str,
        /// Number of pieces configured.
        pieces: usize,
    },
    /// The backbone refused the coefficients.
    #[error("backbone: {0}")]
    Backbone(#[from] BackboneError),
}

fn range(field: &'static str, value: f64, allowed: &'static str) -> DynamicsError {
    DynamicsError::Range {
        field,
        value,
        allowed,
    }
}

/// Mass density ρ(s) per unit curve parameter (kg per unit s; paper 000 Eq 26): piecewise constant with at most
/// [`MAX_PIECES`] pieces. Piece k covers (s_{k−1}, s_k] with s_0 = 0 and the last s_k = 1. Because it is per unit
/// s, the mass ∫ρ ds is conserved however the modules extend.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Density {
    ends: [f64; MAX_PIECES],
    values: [f64; MAX_PIECES],
    pieces: usize,
}

impl Density {
    /// Uniform ρ ≥ 0 (kg per unit s): total mass ρ.
    pub fn uniform(rho: f64) -> Result<Self, DynamicsError> {
        Self::piecewise(&[(1.0, rho)])
    }

    /// Piecewise constant from (end s_k, ρ_k) pairs, s_k strictly increasing in (0, 1], the last = 1, ρ_k ≥ 0.
    pub fn piecewise(pieces: &[(f64, f64)]) -> Result<Self, DynamicsError> {
        if pieces.is_empty() || pieces.len() > MAX_PIECES {
            return Err(range("density.pieces", pieces.len() as f64, "1..=16"));
        }
        let mut d = Self {
            ends: [1.0; MAX_PIECES],
            values: [0.0; MAX_PIECES],
            pieces: pieces.len(),
        };
        let mut prev = 0.0;
        for (k, &(end, rho)) in pieces.iter().enumerate() {
            if !(end > prev && end <= 1.0) {
                return Err(range("density.end", end, "strictly increasing in (0, 1]"));
            }
            if !(rho.is_finite() && rho >= 0.0) {
                return Err(range("density.rho", rho, "finite, >= 0 kg per unit s"));
            }
            d.ends[k] = end;
            d.values[k] = rho;
            prev = end;
        }
        if prev != 1.0 {
            return Err(range("density.end", prev, "the last end must be 1"));
        }
        Ok(d)
    }

    /// Number of pieces.
    pub fn pieces(&self) -> usize {
        self.pieces
    }

    /// ρ of a uniform density, `None` if piecewise.
    pub fn uniform_value(&self) -> Option<f64> {
        (self.pieces == 1).then_some(self.values[0])
    }

    /// ρ(s) (right-continuous at breakpoints: the piece whose interval (s_{k−1}, s_k] contains s; ρ(0) = ρ_1).
    pub fn at(&self, s: f64) -> f64 {
        for k in 0..self.pieces {
            if s <= self.ends[k] {
                return self.values[k];
            }
        }
        self.values[self.pieces - 1]
    }

    /// Calls `f(s0, s1, ρ)` for every piece of [s0, s1] on which ρ is constant.
    pub fn for_pieces(&self, s0: f64, s1: f64, mut f: impl FnMut(f64, f64, f64)) {
        let mut lo = 0.0f64;
        for k in 0..self.pieces {
            let hi = self.ends[k];
            let (a, b) = (lo.max(s0), hi.min(s1));
            if b > a {
                f(a, b, self.values[k]);
            }
            lo = hi;
        }
    }

    /// ∫_{s0}^{s1} ρ ds (kg), exact.
    pub fn mass(&self, s0: f64, s1: f64) -> f64 {
        let mut m = 0.0;
        self.for_pieces(s0, s1, |a, b, r| m += r * (b - a));
        m
    }
}

/// A rigid tip payload: mass (kg) at x(1) and inertia (kg·m²) about x(1), rotating with θ(1).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Payload {
    /// m_p ≥ 0 (kg).
    pub mass: f64,
    /// J_p ≥ 0 (kg·m²) about the tip point.
    pub inertia: f64,
}

/// The mass model and loads of a planar continuum robot (paper 000 §3.1-3.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassModel {
    /// ρ(s), kg per unit s.
    pub density: Density,
    /// j, rotary inertia per unit s (kg·m²), uniform; 0 in the paper (a line of point masses).
    pub rotary_inertia: f64,
    /// Optional tip payload.
    pub payload: Payload,
    /// g (m/s²), base frame, e.g. (0, −9.81).
    pub gravity: Vec2,
    /// b_ext: external load density (N per unit s), uniform, base frame (added to ρ g in b).
    pub external_load: Vec2,
}

impl MassModel {
    /// Uniform ρ, gravity g, no payload, no rotary inertia, no external load.
    pub fn uniform(rho: f64, gravity: Vec2) -> Result<Self, DynamicsError> {
        Ok(Self {
            density: Density::uniform(rho)?,
            rotary_inertia: 0.0,
            payload: Payload::default(),
            gravity,
            external_load: Vec2::zeros(),
        })
    }

    /// Checks every field (finite; masses and inertias ≥ 0).
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let nonneg = |field, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(range(field, v, "finite, >= 0"))
            }
        };
        nonneg("rotary_inertia", self.rotary_inertia)?;
        nonneg("payload.mass", self.payload.mass)?;
        nonneg("payload.inertia", self.payload.inertia)?;
        for (field, v) in [
            ("gravity.x", self.gravity.x),
            ("gravity.y", self.gravity.y),
            ("external_load.x", self.external_load.x),
            ("external_load.y", self.external_load.y),
        ] {
            if !v.is_finite() {
                return Err(range(field, v, "finite"));
            }
        }
        Ok(())
    }
}

/// Configuration of a [`PlanarDynamics`] workspace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DynamicsConfig {
    /// Number of modules n ≥ 1 (cuts 0..n−1).
    pub modules: usize,
    /// Mass model and loads.
    pub mass: MassModel,
    /// Truss geometry and the saturation of its member forces.
    pub truss: TrussConfig,
    /// Quadrature rule of [`PlanarDynamics::compute`] (per unit s; every module gets ≥ 1 panel).
    pub quadrature: Quadrature,
    /// Threads (≥ 1, the caller included) for the per-cut work; 1 = serial, no pool.
    pub threads: usize,
}

impl DynamicsConfig {
    /// n modules, the given mass model, default truss, 1 panel × 8 Gauss points per module floor, serial.
    pub fn new(modules: usize, mass: MassModel) -> Self {
        Self {
            modules,
            mass,
            truss: TrussConfig::default(),
            quadrature: Quadrature::new(8, 8).expect("valid rule"),
            threads: 1,
        }
    }
}

/// The pre-sized workspace of the planar continuum dynamics (Pinocchio-style Model/Data in one): built once by
/// [`new`](Self::new) for n modules, then every `compute*` call fills its buffers without allocating and returns
/// the n cut wrenches; [`member_forces`](Self::member_forces) then holds the 3n truss leg forces (DESIGN.md leg
/// numbering, positive in compression) and [`status`](Self::status) the per-cut conditioning flags.
pub struct PlanarDynamics {
    cfg: DynamicsConfig,
    rates: Vec<FrameJet>,
    cuts: Vec<CutWrench>,
    modules: Vec<CutWrench>,
    legs: Vec<f64>,
    status: Vec<CutStatus>,
    pool: Option<WorkerPool>,
}

impl std::fmt::Debug for PlanarDynamics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlanarDynamics")
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

impl PlanarDynamics {
    /// Validates `cfg` and sizes every buffer (n + 1 frames, n cuts, 3n legs); starts threads − 1 workers.
    pub fn new(cfg: DynamicsConfig) -> Result<Self, DynamicsError> {
        let n = cfg.modules;
        if n == 0 || n > 10_000_000 {
            return Err(range("modules", n as f64, "1..=10000000"));
        }
        if cfg.threads == 0 || cfg.threads > 256 {
            return Err(range("threads", cfg.threads as f64, "1..=256"));
        }
        cfg.mass.validate()?;
        cfg.truss.validate()?;
        let pool = (cfg.threads > 1).then(|| WorkerPool::new(cfg.threads - 1));
        Ok(Self {
            cfg,
            rates: vec![FrameJet::default(); n + 1],
            cuts: vec![CutWrench::default(); n],
            modules: vec![CutWrench::default(); n],
            legs: vec![0.0; 3 * n],
            status: vec![CutStatus::default(); n],
            pool,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DynamicsConfig {
        &self.cfg
    }

    /// n.
    pub fn modules(&self) -> usize {
        self.cfg.modules
    }

    /// The cut wrenches of the last compute (cut i at index i).
    pub fn wrenches(&self) -> &[CutWrench] {
        &self.cuts
    }

    /// The 3n truss member forces of the last compute (N, positive in compression): index 3i + k is leg
    /// 3(i+1) − 2 + k of module i + 1, the module just distal of cut i (paper 000 Eq 31).
    pub fn member_forces(&self) -> &[f64] {
        &self.legs
    }

    /// Per-cut conditioning / saturation flags of the last projection.
    pub fn status(&self) -> &[CutStatus] {
        &self.status
    }

    /// The n + 1 module-boundary jets (x, ẋ, ẍ, θ, θ̇, θ̈ at s = i/n) of the last compute.
    pub fn module_rates(&self) -> &[FrameJet] {
        &self.rates
    }

    fn check_inputs<const K: usize>(
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> Result<(), DynamicsError> {
        for (field, v) in [("a", a), ("rates", ad), ("accels", add)] {
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(range(field, *x, "finite"));
            }
        }
        Ok(())
    }

    /// Closed form for the uniform-density `arc` (module [`arc`]; paper 000 Eq 42-47 extended to extensible arcs
    /// with ȧ, ä; the module jets come from the same function values, no separate kinematics pass), then the
    /// truss projection. Needs a uniform density. Parallel over cuts when threads > 1
    /// (bitwise identical). No allocation.
    pub fn compute_arc(
        &mut self,
        arc: &Arc,
        a: &SVector<f64, 2>,
        ad: &SVector<f64, 2>,
        add: &SVector<f64, 2>,
    ) -> Result<&[CutWrench], DynamicsError> {
        Self::check_inputs(a, ad, add)?;
        arc.validate(a)?;
        let rho =
            self.cfg
                .mass
                .density
                .uniform_value()
                .ok_or(DynamicsError::NonUniformDensity {
                    method: "compute_arc",
                    pieces: self.cfg.mass.density.pieces(),
                })?;
        let pre = arc::ArcPre::new(arc, a, ad, add, rho, &self.cfg.mass);
        let n = self.cfg.modules;
        let nf = n as f64;
        self.rates[n] = pre.cut_and_rates(1.0).1;
        // Every module of the arc is module 1 rotated by R(a1 σ_i) (truss::CongruentProjector): one 3 × 3 map
        // per cycle, then each cut is evaluated and projected on its own.
        let first = pre.cut_and_rates(0.0);
        let second = pre.cut_and_rates(1.0 / nf);
        let proj = truss::CongruentProjector::new(
            &self.cfg.truss,
            &first.1.position,
            &first.2,
            &second.1.position,
            &second.2,
        );
        {
            // Every value is a pure function of i, so any chunking gives the same bits.
            let cuts = pool::SharedMut::new(&mut self.cuts);
            let rates = pool::SharedMut::new(&mut self.rates[..n]);
            let legs = pool::SharedMut::new(&mut self.legs);
            let status = pool::SharedMut::new(&mut self.status);
            let job = |lo: usize, hi: usize| {
                // SAFETY: chunks [lo, hi) are disjoint across calls of one `run`.
                let (c, r, l, st) = unsafe {
                    (
                        cuts.slice(lo, hi),
                        rates.slice(lo, hi),
                        legs.slice(3 * lo, 3 * hi),
                        status.slice(lo, hi),
                    )
                };
                arc::cut_chunk(
                    &pre,
                    &proj,
                    lo,
                    hi,
                    nf,
                    arc::BlockOut {
                        cuts: c,
                        rates: r,
                        legs: l,
                        status: st,
                    },
                );
            };
            // pieces of 256 cuts from a shared counter (a late worker takes fewer); below 2048 cuts the pool's
            // wake-up costs more than the second core gains (bench `continuum_torques`)
            pool::run_dynamic_maybe(self.pool.as_ref(), n, 256, ARC_MIN_PARALLEL, &job);
        }
        Ok(&self.cuts)
    }

    /// Quadrature for any planar backbone (module [`quadrature`]): per-module integrals (parallel when
    /// threads > 1) and one backward sweep of cumulative sums with parallel-axis shifts, O(n·q); then the truss
    /// projection. Piecewise densities allowed. No allocation.
    pub fn compute<B: PlanarBackbone<K> + Sync, const K: usize>(
        &mut self,
        backbone: &B,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> Result<&[CutWrench], DynamicsError> {
        Self::check_inputs(a, ad, add)?;
        backbone.validate(a)?;
        backbone.module_rates(a, ad, add, &mut self.rates)?;
        let n = self.cfg.modules;
        {
            let out = pool::SharedMut::new(&mut self.modules);
            let rates = &self.rates;
            let cfg = &self.cfg;
            let job = |lo: usize, hi: usize| {
                // SAFETY: disjoint chunks.
                let m = unsafe { out.slice(lo, hi) };
                for (k, i) in (lo..hi).enumerate() {
                    m[k] = quadrature::module_integral(backbone, a, ad, add, cfg, &rates[i], i, n);
                }
            };
            pool::run_maybe(self.pool.as_ref(), n, &job);
        }
        let tip_theta_dd = self.rates[n].theta.dd;
        quadrature::backward_sweep(
            &self.rates,
            &self.modules,
            &self.cfg.mass,
            tip_theta_dd,
            &mut self.cuts,
        );
        self.project();
        Ok(&self.cuts)
    }

    /// The reference (module [`newton_euler`]): n rigid plates posed at the module frames x(i/n), θ(i/n) with their
    /// exact rates, lumped mass ∫ρ over the module, inertia ∫j over the module, payload on the last plate; one
    /// backward Newton–Euler sweep; then the truss projection. No allocation.
    pub fn compute_newton_euler<B: PlanarBackbone<K>, const K: usize>(
        &mut self,
        backbone: &B,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> Result<&[CutWrench], DynamicsError> {
        Self::check_inputs(a, ad, add)?;
        backbone.validate(a)?;
        backbone.module_rates(a, ad, add, &mut self.rates)?;
        newton_euler::sweep(&self.rates, &self.cfg.mass, &mut self.cuts);
        self.project();
        Ok(&self.cuts)
    }

    fn project(&mut self) {
        let legs = pool::SharedMut::new(&mut self.legs);
        let status = pool::SharedMut::new(&mut self.status);
        let (rates, cuts, truss) = (&self.rates, &self.cuts, &self.cfg.truss);
        let job = |lo: usize, hi: usize| {
            // SAFETY: disjoint chunks.
            let (l, st) = unsafe { (legs.slice(3 * lo, 3 * hi), status.slice(lo, hi)) };
            for (k, i) in (lo..hi).enumerate() {
                let (f, s) = truss.project(&rates[i], &rates[i + 1], &cuts[i]);
                l[3 * k..3 * k + 3].copy_from_slice(&f);
                st[k] = s;
            }
        };
        pool::run_maybe(self.pool.as_ref(), self.cfg.modules, &job);
    }
}
