//! The spatial form (paper 002 §2.3.2: d/dt ∫_{i/n}^1 ρ ẋ ds = F_i + ∫ b ds and its moment counterpart) for
//! [`SpatialModal`] backbones, by quadrature, and its projection onto the six legs of a Stewart-platform module.
//!
//! Convention as in [`super`]: (F_i, N_i) ∈ ℝ³ × ℝ³ is what the proximal part exerts on everything distal of cut
//! i (σ = i/n), N about x(σ); F_i = ∫ (ρ ẍ − b) ds + F_p, N_i = ∫ (x − x_σ) × (ρ ẍ − b) ds + (x(1) − x_σ) × F_p,
//! b = ρ g + b_ext, payload mass m_p at x(1) (F_p = m_p (ẍ(1) − g); no payload rotary inertia in 3-D yet).
//!
//! ẍ is exact (issue 4 §1: ẍ = ∂x/∂a·ä + ȧᵀ ∂²x/∂a² ȧ, no finite differences): the order-4 Magnus integration
//! of the backbone is differentiated in forward mode with second-order time jets
//! ([`SpatialModal::module_frame_jets`], [`SpatialModal::transport_jet`]): the twist is linear in a, the Magnus
//! twist bilinear in the node twists, and the SE(3) exponential is differentiated through its Rodrigues
//! coefficients, so ẍ is the exact second time derivative of the integrator's x(s; a(t)) (the same O(h⁴)
//! discretisation of the curve as the positions). One jet pass per call, O(n·q). Positions and accelerations at the
//! quadrature nodes are transported from their module's base frame jet by the same integrator, the last Magnus step
//! position-only ([`SpatialModal::transport_position_jet`]: the nodes need x and ẍ, not R — about a quarter of a
//! full jet step).
//! [`SpatialDynamics::compute_finite_difference`] keeps the previous central-difference ẍ as a reference. The sweep is the same as [`super::quadrature`] (parallel-axis shifts from the tip down).
//!
//! # Stewart module
//! Module i + 1's base face is the backbone frame g(i/n) and its top face g((i+1)/n), the faces normal to the
//! tangent e1. Base joints b_k = x + R (0, r_b cos φ_k, r_b sin φ_k), top joints t_k likewise with r_t, ψ_k:
//! legs 2j and 2j+1 (j = 0, 1, 2) have φ = 120°·j ∓ β_b and ψ = 120°·j ∓ (60° − β_t) — the usual 6-6 zig-zag.
//! With e_k = (t_k − b_k)/|t_k − b_k| and f_k > 0 in compression, F = Σ f_k e_k, N = Σ (b_k − x_σ) × f_k e_k,
//! i.e. A f = ξ with 6 × 6 A (moment rows divided by r_b), conditioning and saturation exactly as the planar truss
//! ([`super::truss`]).

use nalgebra::{Matrix6, SVector, Vector6};

use super::pool::{self, WorkerPool};
use super::{range, CutStatus, Density, DynamicsError};
use crate::math::Vec3;
use crate::model::backbone::spatial::{SpatialFrame, SpatialFrameJet, SpatialModal};
use crate::model::backbone::Quadrature;

/// A spatial cut wrench (DESIGN.md convention): force (N) and moment about x(i/n) (N·m), base frame.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SpatialCutWrench {
    /// F_i (N).
    pub force: Vec3,
    /// N_i (N·m) about x(i/n).
    pub moment: Vec3,
}

/// Mass model of a spatial continuum robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialMassModel {
    /// ρ(s), kg per unit s.
    pub density: Density,
    /// Tip payload mass (kg) at x(1).
    pub payload_mass: f64,
    /// g (m/s²), base frame.
    pub gravity: Vec3,
    /// Uniform external load density (N per unit s), base frame.
    pub external_load: Vec3,
}

/// Geometry of the Stewart-platform module (see the module docs) and its force saturation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StewartConfig {
    /// Base hexagon radius r_b > 0 (m).
    pub base_radius: f64,
    /// Top hexagon radius r_t > 0 (m).
    pub top_radius: f64,
    /// Half-separation β_b of a base joint pair (rad), in (0, π/3).
    pub base_half_angle: f64,
    /// Half-separation β_t of a top joint pair (rad), in (0, π/3).
    pub top_half_angle: f64,
    /// |f_k| ≤ force_limit (N).
    pub force_limit: f64,
    /// Hadamard-ratio threshold in (0, 1).
    pub min_conditioning: f64,
}

impl Default for StewartConfig {
    /// r_b = r_t = 0.05 m, β_b = β_t = 15°, 1e6 N, 1e-8.
    fn default() -> Self {
        Self {
            base_radius: 0.05,
            top_radius: 0.05,
            base_half_angle: 15f64.to_radians(),
            top_half_angle: 15f64.to_radians(),
            force_limit: 1e6,
            min_conditioning: 1e-8,
        }
    }
}

impl StewartConfig {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        for (f, v) in [
            ("stewart.base_radius", self.base_radius),
            ("stewart.top_radius", self.top_radius),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(range(f, v, "finite, > 0 m"));
            }
        }
        let third = std::f64::consts::FRAC_PI_3;
        for (f, v) in [
            ("stewart.base_half_angle", self.base_half_angle),
            ("stewart.top_half_angle", self.top_half_angle),
        ] {
            if !(v > 0.0 && v < third) {
                return Err(range(f, v, "(0, pi/3) rad"));
            }
        }
        if !(self.force_limit.is_finite() && self.force_limit > 0.0) {
            return Err(range(
                "stewart.force_limit",
                self.force_limit,
                "finite, > 0 N",
            ));
        }
        if !(self.min_conditioning > 0.0 && self.min_conditioning < 1.0) {
            return Err(range(
                "stewart.min_conditioning",
                self.min_conditioning,
                "(0, 1)",
            ));
        }
        Ok(())
    }

    /// Joint angles (φ_k, ψ_k) of leg k = 0..5 (rad).
    pub fn angles(&self, k: usize) -> (f64, f64) {
        let c = (k / 2) as f64 * 2.0 * std::f64::consts::FRAC_PI_3;
        let sgn = if k.is_multiple_of(2) { -1.0 } else { 1.0 };
        (
            c + sgn * self.base_half_angle,
            c + sgn * (std::f64::consts::FRAC_PI_3 - self.top_half_angle),
        )
    }

    /// The joints' unit body directions (0, cos φ_k, sin φ_k) and (0, cos ψ_k, sin ψ_k), computed once: a
    /// per-cut projection then needs no trigonometry ([`legs_with`](Self::legs_with)).
    pub fn joints(&self) -> StewartJoints {
        let mut j = StewartJoints {
            base: [Vec3::zeros(); 6],
            top: [Vec3::zeros(); 6],
        };
        for k in 0..6 {
            let (phi, psi) = self.angles(k);
            j.base[k] = Vec3::new(0.0, phi.cos(), phi.sin());
            j.top[k] = Vec3::new(0.0, psi.cos(), psi.sin());
        }
        j
    }

    /// The leg vectors t_k − b_k and base joints b_k − x(σ) of the module between `base` and `top`.
    pub fn legs(&self, base: &SpatialFrame, top: &SpatialFrame) -> [(Vec3, Vec3); 6] {
        self.legs_with(&self.joints(), base, top)
    }

    /// [`legs`](Self::legs) with the joint directions of [`joints`](Self::joints) (the same bits).
    #[inline]
    pub fn legs_with(
        &self,
        joints: &StewartJoints,
        base: &SpatialFrame,
        top: &SpatialFrame,
    ) -> [(Vec3, Vec3); 6] {
        let mut out = [(Vec3::zeros(), Vec3::zeros()); 6];
        for (k, o) in out.iter_mut().enumerate() {
            let bl = base.rotation * joints.base[k] * self.base_radius;
            let tl = top.rotation * joints.top[k] * self.top_radius;
            *o = (top.position + tl - base.position - bl, bl);
        }
        out
    }

    /// Leg forces of the module between `base` = g(i/n) and `top` = g((i+1)/n) carrying `cut`.
    pub fn project(
        &self,
        base: &SpatialFrame,
        top: &SpatialFrame,
        cut: &SpatialCutWrench,
    ) -> ([f64; 6], CutStatus) {
        self.project_with(&self.joints(), base, top, cut)
    }

    /// [`project`](Self::project) with the joint directions of [`joints`](Self::joints) (the same bits).
    pub fn project_with(
        &self,
        joints: &StewartJoints,
        base: &SpatialFrame,
        top: &SpatialFrame,
        cut: &SpatialCutWrench,
    ) -> ([f64; 6], CutStatus) {
        let r = self.base_radius;
        let mut a = Matrix6::<f64>::zeros();
        for (k, (v, arm)) in self.legs_with(joints, base, top).iter().enumerate() {
            let len = v.norm();
            let e = if len > 0.0 { v / len } else { Vec3::zeros() };
            let m = (arm / r).cross(&e);
            for j in 0..3 {
                a[(j, k)] = e[j];
                a[(j + 3, k)] = m[j];
            }
        }
        let xi = Vector6::new(
            cut.force.x,
            cut.force.y,
            cut.force.z,
            cut.moment.x / r,
            cut.moment.y / r,
            cut.moment.z / r,
        );
        let lu = a.lu();
        let det = lu.determinant();
        let norms: f64 = (0..6).map(|k| a.column(k).norm()).product();
        let cond = if norms > 0.0 {
            (det.abs() / norms).min(1.0)
        } else {
            0.0
        };
        let singular = cond.is_nan() || cond < self.min_conditioning;
        let f = if singular {
            let m = a * a.transpose() + Matrix6::identity() * self.min_conditioning;
            m.try_inverse()
                .map(|mi| a.transpose() * (mi * xi))
                .unwrap_or_else(Vector6::zeros)
        } else {
            lu.solve(&xi).unwrap_or_else(Vector6::zeros)
        };
        let mut out = [0.0; 6];
        let mut saturated = false;
        for k in 0..6 {
            let v = if f[k].is_nan() { 0.0 } else { f[k] };
            let c = v.clamp(-self.force_limit, self.force_limit);
            saturated |= c != f[k];
            out[k] = c;
        }
        (
            out,
            CutStatus {
                conditioning: cond,
                singular,
                saturated,
            },
        )
    }
}

/// Unit body directions of a Stewart module's joints ([`StewartConfig::joints`]): base joint k at
/// x + R·`base[k]`·r_b, top joint k at x + R·`top[k]`·r_t.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StewartJoints {
    /// (0, cos φ_k, sin φ_k).
    pub base: [Vec3; 6],
    /// (0, cos ψ_k, sin ψ_k).
    pub top: [Vec3; 6],
}

/// Configuration of a [`SpatialDynamics`] workspace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialDynamicsConfig {
    /// n ≥ 1.
    pub modules: usize,
    /// Mass model.
    pub mass: SpatialMassModel,
    /// Stewart module geometry.
    pub stewart: StewartConfig,
    /// Quadrature rule per unit s (every module ≥ 1 panel).
    pub quadrature: Quadrature,
    /// Base time step (s), in (0, 1), of the finite-difference reference only
    /// ([`SpatialDynamics::compute_finite_difference`]); default 2e-3. [`SpatialDynamics::compute`] is exact.
    pub fd_step: f64,
}

const SHIFTS: [f64; 5] = [0.0, 1.0, -1.0, 2.0, -2.0];

/// Buffers of the finite-difference reference, allocated on its first use only.
#[derive(Debug)]
struct FdBuffers {
    frames: [Vec<SpatialFrame>; 5],
    node_x: [Vec<Vec3>; 5],
}

/// Pre-sized workspace of the spatial continuum dynamics: [`compute`](Self::compute) allocates nothing.
#[derive(Debug)]
pub struct SpatialDynamics<const K: usize> {
    cfg: SpatialDynamicsConfig,
    /// node s, weight·ρ, body force density per node
    nodes: Vec<(f64, f64, Vec3)>,
    node_start: Vec<usize>,
    jets: Vec<SpatialFrameJet>,
    frames: Vec<SpatialFrame>,
    /// (x, ẍ) at every quadrature node.
    node_xa: Vec<(Vec3, Vec3)>,
    fd: Option<Box<FdBuffers>>,
    cuts: Vec<SpatialCutWrench>,
    legs: Vec<f64>,
    status: Vec<CutStatus>,
    /// Per module: the integrals (∫(ρẍ − b), ∫(x − x_i) × (ρẍ − b)) over its own nodes.
    loads: Vec<(Vec3, Vec3)>,
    /// Worker pool for the per-module work ([`with_threads`](Self::with_threads)).
    pool: Option<WorkerPool>,
}

/// Modules per piece handed to the pool.
const SPATIAL_GRAIN: usize = 32;

/// Below this many modules the spatial work stays on one thread: the 2-thread pool breaks even at ~300 modules
/// (`continuum_torques` bench, 2026-12-24: 0.67× at n = 100, 1.03× at 300, 1.24× at 1000).
const SPATIAL_MIN_PARALLEL: usize = 300;

impl<const K: usize> SpatialDynamics<K> {
    /// Runs the per-module work (node transport, per-module integrals, Stewart projection) on `threads` threads
    /// (1..=256; a persistent pool, bitwise the serial result); the Magnus frame pass and the cumulative sweep stay
    /// serial.
    pub fn with_threads(mut self, threads: usize) -> Result<Self, DynamicsError> {
        if threads == 0 || threads > 256 {
            return Err(range("threads", threads as f64, "1..=256"));
        }
        self.pool = (threads > 1).then(|| WorkerPool::new(threads - 1));
        Ok(self)
    }

    /// Validates and sizes every buffer.
    pub fn new(cfg: SpatialDynamicsConfig) -> Result<Self, DynamicsError> {
        let n = cfg.modules;
        if n == 0 || n > 10_000_000 {
            return Err(range("modules", n as f64, "1..=10000000"));
        }
        if !(cfg.fd_step > 0.0 && cfg.fd_step < 1.0) {
            return Err(range("fd_step", cfg.fd_step, "(0, 1) s"));
        }
        cfg.stewart.validate()?;
        let m = &cfg.mass;
        for (f, v) in [("payload_mass", m.payload_mass)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(range(f, v, "finite, >= 0 kg"));
            }
        }
        if !(m
            .gravity
            .iter()
            .chain(m.external_load.iter())
            .all(|v| v.is_finite()))
        {
            return Err(range("gravity/external_load", f64::NAN, "finite"));
        }
        let mut nodes = Vec::new();
        let mut node_start = Vec::with_capacity(n + 1);
        for i in 0..n {
            node_start.push(nodes.len());
            let (s0, s1) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
            m.density.for_pieces(s0, s1, |p0, p1, rho| {
                let b = m.gravity * rho + m.external_load;
                cfg.quadrature
                    .for_each(p0, p1, |s, w| nodes.push((s, w * rho, b * w)));
            });
        }
        node_start.push(nodes.len());
        let q = nodes.len();
        Ok(Self {
            cfg,
            nodes,
            node_start,
            jets: vec![SpatialFrameJet::identity(); n + 1],
            frames: vec![SpatialFrame::identity(); n + 1],
            node_xa: vec![(Vec3::zeros(), Vec3::zeros()); q],
            fd: None,
            cuts: vec![SpatialCutWrench::default(); n],
            legs: vec![0.0; 6 * n],
            status: vec![CutStatus::default(); n],
            loads: vec![(Vec3::zeros(), Vec3::zeros()); n],
            pool: None,
        })
    }

    /// The 6n Stewart leg forces of the last compute: index 6i + k is leg k of module i + 1 (N, compression > 0).
    pub fn member_forces(&self) -> &[f64] {
        &self.legs
    }

    /// Per-cut conditioning flags.
    pub fn status(&self) -> &[CutStatus] {
        &self.status
    }

    /// The n + 1 module-boundary frames g(i/n) of the last compute.
    pub fn frames(&self) -> &[SpatialFrame] {
        &self.frames
    }

    /// The n + 1 module-boundary frame jets (R, Ṙ, R̈, x, ẋ, ẍ at s = i/n) of the last [`compute`](Self::compute).
    pub fn frame_jets(&self) -> &[SpatialFrameJet] {
        &self.jets
    }

    fn check(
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

    /// Cut wrenches and Stewart leg forces along (a, ȧ, ä) with the exact ẍ (see the module docs): one Magnus
    /// pass with second-order time jets ([`SpatialModal::module_frame_jets`]), node positions and accelerations
    /// transported from each module's base frame jet (position-only last step). No allocation.
    #[allow(clippy::needless_range_loop)] // jets[i], node_start[i..=i+1] and the node buffers together
    pub fn compute(
        &mut self,
        backbone: &SpatialModal<K>,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> Result<&[SpatialCutWrench], DynamicsError> {
        Self::check(a, ad, add)?;
        backbone.validate(a)?;
        backbone.module_frame_jets(a, ad, add, &mut self.jets)?;
        let n = self.cfg.modules;
        {
            let (jets, nodes, starts) = (&self.jets, &self.nodes, &self.node_start);
            let xa = pool::SharedMut::new(&mut self.node_xa);
            let job = |lo: usize, hi: usize| {
                // SAFETY: module ranges [lo, hi) are disjoint, so are their node ranges.
                let out = unsafe { xa.slice(starts[lo], starts[hi]) };
                let base = starts[lo];
                for i in lo..hi {
                    let (g, s0) = (&jets[i], i as f64 / n as f64);
                    for idx in starts[i]..starts[i + 1] {
                        let x = backbone.transport_position_jet(g, s0, nodes[idx].0, a, ad, add);
                        out[idx - base] = (x.v, x.dd);
                    }
                }
            };
            pool::run_dynamic_maybe(
                self.pool.as_ref(),
                n,
                SPATIAL_GRAIN,
                SPATIAL_MIN_PARALLEL,
                &job,
            );
        }
        for (f, j) in self.frames.iter_mut().zip(&self.jets) {
            *f = j.frame();
        }
        let tip_acc = self.jets[n].position.dd;
        let xa = std::mem::take(&mut self.node_xa); // moved out and back: no allocation
        self.sweep_and_project(tip_acc, |idx| xa[idx]);
        self.node_xa = xa;
        Ok(&self.cuts)
    }

    /// The previous ẍ, kept as an independent reference for tests: the second time derivative of x(s; a(t)) along
    /// a(t) = a + ȧ t + ä t²/2 by Richardson-extrapolated central differences (4 D(h) − D(2h))/3,
    /// D(h) = (x(h) − 2x(0) + x(−h))/h², error O(h⁴) plus rounding ~ε|x|/h², h = `fd_step`/(1 + |ȧ|∞ + √|ä|∞);
    /// five Magnus passes. Allocates its buffers on the first call (not for the control loop).
    #[allow(clippy::needless_range_loop)] // frames[i], node_start[i..=i+1] and the node buffers together
    pub fn compute_finite_difference(
        &mut self,
        backbone: &SpatialModal<K>,
        a: &SVector<f64, K>,
        ad: &SVector<f64, K>,
        add: &SVector<f64, K>,
    ) -> Result<&[SpatialCutWrench], DynamicsError> {
        Self::check(a, ad, add)?;
        let n = self.cfg.modules;
        let q = self.nodes.len();
        let fd = self.fd.get_or_insert_with(|| {
            Box::new(FdBuffers {
                frames: std::array::from_fn(|_| vec![SpatialFrame::identity(); n + 1]),
                node_x: std::array::from_fn(|_| vec![Vec3::zeros(); q]),
            })
        });
        let scale = 1.0 + ad.amax() + add.amax().sqrt();
        let h = self.cfg.fd_step / scale;
        for (j, &k) in SHIFTS.iter().enumerate() {
            let t = k * h;
            let aj = a + ad * t + add * (0.5 * t * t);
            backbone.validate(&aj)?;
            backbone.module_frames(&aj, &mut fd.frames[j])?;
            let frames = &fd.frames[j];
            let xs = &mut fd.node_x[j];
            for i in 0..n {
                let (g, s0) = (&frames[i], i as f64 / n as f64);
                for idx in self.node_start[i]..self.node_start[i + 1] {
                    xs[idx] = backbone.transport_position(g, s0, self.nodes[idx].0, &aj);
                }
            }
        }
        let acc = |x: [&Vec3; 5]| -> Vec3 {
            let d1 = (x[1] - x[0] * 2.0 + x[2]) / (h * h);
            let d2 = (x[3] - x[0] * 2.0 + x[4]) / (4.0 * h * h);
            (d1 * 4.0 - d2) / 3.0
        };
        let fd = self.fd.take().expect("allocated above");
        self.frames.copy_from_slice(&fd.frames[0]);
        let tip_acc = acc(std::array::from_fn(|j| &fd.frames[j][n].position));
        let nx = &fd.node_x;
        self.sweep_and_project(tip_acc, |idx| {
            (nx[0][idx], acc(std::array::from_fn(|j| &nx[j][idx])))
        });
        self.fd = Some(fd);
        Ok(&self.cuts)
    }

    /// The backward sweep (parallel-axis shifts from the tip down) from the node positions and accelerations
    /// `node(idx) = (x, ẍ)` and the module frames in `self.frames`, then the Stewart projection.
    #[allow(clippy::needless_range_loop)] // nodes[idx] and node(idx) together
    fn sweep_and_project(&mut self, tip_acc: Vec3, node: impl Fn(usize) -> (Vec3, Vec3) + Sync) {
        let n = self.cfg.modules;
        let fr = &self.frames;
        let m = &self.cfg.mass;
        let (nodes, starts, stewart) = (&self.nodes, &self.node_start, &self.cfg.stewart);
        let joints = stewart.joints();
        // per module, its own nodes (parallel)
        {
            let loads = pool::SharedMut::new(&mut self.loads);
            let job = |lo: usize, hi: usize| {
                // SAFETY: disjoint module ranges.
                let out = unsafe { loads.slice(lo, hi) };
                for i in lo..hi {
                    let xi = fr[i].position;
                    let mut fi = Vec3::zeros();
                    let mut mi = Vec3::zeros();
                    for idx in starts[i]..starts[i + 1] {
                        let (_, wr, wb) = nodes[idx];
                        let (x, xdd) = node(idx);
                        let load = xdd * wr - wb;
                        fi += load;
                        mi += (x - xi).cross(&load);
                    }
                    out[i - lo] = (fi, mi);
                }
            };
            pool::run_dynamic_maybe(
                self.pool.as_ref(),
                n,
                SPATIAL_GRAIN,
                SPATIAL_MIN_PARALLEL,
                &job,
            );
        }
        // the cumulative sums from the tip down (serial, O(n))
        let mut f = (tip_acc - m.gravity) * m.payload_mass;
        let mut mom = Vec3::zeros();
        for i in (0..n).rev() {
            let xi = fr[i].position;
            let (fi, mi) = self.loads[i];
            mom += (fr[i + 1].position - xi).cross(&f) + mi;
            f += fi;
            self.cuts[i] = SpatialCutWrench {
                force: f,
                moment: mom,
            };
        }
        // the projection of every cut (parallel)
        {
            let cuts = &self.cuts;
            let legs = pool::SharedMut::new(&mut self.legs);
            let status = pool::SharedMut::new(&mut self.status);
            let job = |lo: usize, hi: usize| {
                // SAFETY: disjoint module ranges.
                let (l, st) = unsafe { (legs.slice(6 * lo, 6 * hi), status.slice(lo, hi)) };
                for i in lo..hi {
                    let (f, s) = stewart.project_with(&joints, &fr[i], &fr[i + 1], &cuts[i]);
                    l[6 * (i - lo)..6 * (i - lo) + 6].copy_from_slice(&f);
                    st[i - lo] = s;
                }
            };
            pool::run_dynamic_maybe(
                self.pool.as_ref(),
                n,
                SPATIAL_GRAIN,
                SPATIAL_MIN_PARALLEL,
                &job,
            );
        }
    }
}
