//! Cut wrenches of the helix ([`Helix`], the spatial arc) with uniform density, exact and O(1) per cut, and their
//! projection onto the Stewart modules (paper 002 §2.3.2 — the spatial form of paper 000 Eq 27-31 — specialised
//! the way paper 000 Eq 42-47 specialises the planar form to the arc). Conventions as in [`super`] and
//! [`super::spatial`]: (F_i, N_i) is what the proximal part exerts on everything distal of cut i (σ = i/n), N about
//! x(σ), base frame; F_i = ∫_σ^1 (ρẍ − b) ds + F_p, N_i = ∫_σ^1 (x − x_σ) × (ρẍ − b) ds + (x(1) − x_σ) × F_p,
//! b = ρg + b_ext, F_p = m_p(ẍ(1) − g).
//!
//! # Derivation
//! The helix's modules are congruent at every instant: g(σ_i + s) = g_i·h(s), h(s) = exp(s ξ̂), ξ = ξ(a(t)), so
//! x(σ_i + s) = x_i + R_i y(s) with y = h's position, and (Leibniz)
//! ẍ(σ_i + s) = ẍ_i + R̈_i y + 2Ṙ_i ẏ + R_i ÿ. Over module i + 1 (s ∈ [0, Δ], Δ = 1/n) the load about x_i is then,
//! in the body frame of g_i (R_iᵀṘ_i = \[ω\]×, R_iᵀR̈_i = \[α\]× + \[ω\]×², a = R_iᵀẍ_i, b_i = R_iᵀb):
//!
//! * f = ρ[Δ a + α × H + ω × (ω × H) + 2 ω × Ḣ + Ḧ] − Δ b_i,
//! * m = ρ[H × a + J α + ω × Jω + 2 K ω + U] − H × b_i (Euler's equations for the module about its base point),
//!
//! with the module's own moments H = ∫y, Ḣ = ∫ẏ, Ḧ = ∫ÿ, the inertia J = tr(S) I − S, S = ∫ y yᵀ, the Coriolis
//! matrix K = tr(T) I − Tᵀ, T = ∫ y ẏᵀ (from ∫ y × (ω × ẏ)), and U = ∫ y × ÿ. These depend only on (a, ȧ, ä) and
//! Δ, not on the cut: they are computed **once per cycle** from the exact jets of y ([`Helix::frame_jet`]) by
//! Gauss–Legendre on [0, Δ] (12 points per panel, panels of |ω|·length ≤ 1/2: the integrands are entire of
//! bandwidth ≤ 2|ω|, the rule's error is below 1e-20 relative — exact to rounding; not a discretisation of the
//! continuum).
//!
//! The body velocity V_i = g_i⁻¹ġ_i = (v, ω) and acceleration V̇_i = (v̇, α) of the module bases follow from the
//! same congruence by the forward pass of Newton–Euler (Pinocchio's rnea, exact): with V_h, V̇_h of h(Δ) (from
//! its jet) and u = Ad_{h⁻¹}V_i, V_{i+1} = u + V_h, V̇_{i+1} = Ad_{h⁻¹}V̇_i + ad_u V_h + V̇_h, V_0 = V̇_0 = 0;
//! a = v̇ + ω × v. The backward sweep runs in body frames too, through the constant relative transform
//! (R_h, p) = h(Δ): F_i = R_h F_{i+1} + f_i, N_i = R_h N_{i+1} + p × R_h F_{i+1} + m_i (parallel-axis shift).
//!
//! # Projection
//! In its base body frame every module is the same Stewart platform (faces at identity and h(Δ)): A_i = diag(R_i,
//! R_i)·A_0, so one 6 × 6 map W (A_0⁻¹, or the damped least squares of [`StewartConfig::project`], both
//! equivariant under the orthogonal diag(R_i, R_i)) serves every cut: f_i = W (F_i^b, N_i^b/r_b), clamped per cut.
//! Per cycle: one frame jet, one 6 × 6 inverse, 12·⌈…⌉ node jets; per cut: ~300 flops, no transcendental.
//!
//! [`HelixDynamics::compute_newton_euler`] is the discrete reference: n point-mass plates (mass ρ/n, no plate
//! inertia — the spatial mass model has no rotary inertia) posed at the module frames g(k/n) with their exact
//! accelerations, payload on plate n, one backward Newton–Euler sweep (as [`super::newton_euler`] in the plane);
//! the continuum differs from it by O(1/n).

use nalgebra::{Matrix6, Vector6};

use super::spatial::{SpatialCutWrench, SpatialMassModel, StewartConfig};
use super::{range, CutStatus, DynamicsError};
use crate::math::{Mat3, Vec3};
use crate::model::backbone::helix::{Helix, HelixCoeffs};
use crate::model::backbone::spatial::{SpatialFrame, SpatialFrameJet};
use crate::model::backbone::Quadrature;

/// Gauss points per panel of the per-cycle module moments.
const MODULE_POINTS: usize = 12;

/// Configuration of a [`HelixDynamics`] workspace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HelixDynamicsConfig {
    /// n ≥ 1.
    pub modules: usize,
    /// Mass model; the density must be uniform.
    pub mass: SpatialMassModel,
    /// Stewart module geometry.
    pub stewart: StewartConfig,
}

/// One Stewart projection for every module of a congruent backbone (module docs, "Projection").
#[derive(Clone, Copy, Debug)]
pub struct CongruentStewart {
    w: Matrix6<f64>,
    inv_r: f64,
    limit: f64,
    status: CutStatus,
}

impl CongruentStewart {
    /// From the module's top face `rel` = g_i⁻¹g_{i+1} in its base frame.
    pub fn new(cfg: &StewartConfig, rel: &SpatialFrame) -> Self {
        let r = cfg.base_radius;
        let mut a = Matrix6::<f64>::zeros();
        for (k, (v, arm)) in cfg.legs(&SpatialFrame::identity(), rel).iter().enumerate() {
            let len = v.norm();
            let e = if len > 0.0 { v / len } else { Vec3::zeros() };
            let m = (arm / r).cross(&e);
            for j in 0..3 {
                a[(j, k)] = e[j];
                a[(j + 3, k)] = m[j];
            }
        }
        let det = a.determinant();
        let norms: f64 = (0..6).map(|k| a.column(k).norm()).product();
        let cond = if norms > 0.0 {
            (det.abs() / norms).min(1.0)
        } else {
            0.0
        };
        let singular = cond.is_nan() || cond < cfg.min_conditioning;
        let w = if singular {
            (a * a.transpose() + Matrix6::identity() * cfg.min_conditioning)
                .try_inverse()
                .map(|mi| a.transpose() * mi)
                .unwrap_or_else(Matrix6::zeros)
        } else {
            a.try_inverse().unwrap_or_else(Matrix6::zeros)
        };
        Self {
            w,
            inv_r: 1.0 / r,
            limit: cfg.force_limit,
            status: CutStatus {
                conditioning: if cond.is_nan() { 0.0 } else { cond },
                singular,
                saturated: false,
            },
        }
    }

    /// Leg forces (N, compression > 0) for a cut wrench given in the module's base body frame.
    #[inline(always)]
    pub fn project_body(&self, force: &Vec3, moment: &Vec3) -> ([f64; 6], CutStatus) {
        let xi = Vector6::new(
            force.x,
            force.y,
            force.z,
            moment.x * self.inv_r,
            moment.y * self.inv_r,
            moment.z * self.inv_r,
        );
        let f = self.w * xi;
        let mut out = [0.0; 6];
        let mut saturated = false;
        for k in 0..6 {
            let v = if f[k].is_nan() { 0.0 } else { f[k] };
            let c = v.clamp(-self.limit, self.limit);
            saturated |= c != f[k];
            out[k] = c;
        }
        let mut st = self.status;
        st.saturated = saturated;
        (out, st)
    }
}

#[inline]
fn vee_skew(m: &Mat3) -> Vec3 {
    Vec3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// Per-cycle constants (module docs): the relative transform, its body velocity and acceleration, the module's
/// moments.
#[derive(Clone, Copy, Debug)]
struct Pre {
    rh: Mat3,
    rht: Mat3,
    p: Vec3,
    vh: (Vec3, Vec3),
    ah: (Vec3, Vec3),
    h: Vec3,
    hd: Vec3,
    hdd: Vec3,
    j: Mat3,
    k: Mat3,
    u: Vec3,
}

fn module_constants(
    quad: &Quadrature,
    a: &HelixCoeffs,
    ad: &HelixCoeffs,
    add: &HelixCoeffs,
    dl: f64,
) -> Pre {
    let hj = Helix.frame_jet(dl, a, ad, add);
    let rh = hj.rotation.v;
    let rht = rh.transpose();
    let vh = (rht * hj.position.d, vee_skew(&(rht * hj.rotation.d)));
    let ah = (
        hj.rotation.d.transpose() * hj.position.d + rht * hj.position.dd,
        vee_skew(&(rht * hj.rotation.dd)),
    );
    let wn = Vec3::new(a[0], a[1], a[2]).norm();
    let panels = ((2.0 * wn * dl).ceil() as usize).max(1);
    let hp = dl / panels as f64;
    let (mut h, mut hd, mut hdd, mut u) =
        (Vec3::zeros(), Vec3::zeros(), Vec3::zeros(), Vec3::zeros());
    let (mut s, mut t) = (Mat3::zeros(), Mat3::zeros());
    for m in 0..panels {
        quad.for_each(m as f64 * hp, (m + 1) as f64 * hp, |sn, w| {
            let y = Helix.frame_jet(sn, a, ad, add).position;
            h += y.v * w;
            hd += y.d * w;
            hdd += y.dd * w;
            s += y.v * y.v.transpose() * w;
            t += y.v * y.d.transpose() * w;
            u += y.v.cross(&y.dd) * w;
        });
    }
    Pre {
        rh,
        rht,
        p: hj.position.v,
        vh,
        ah,
        h,
        hd,
        hdd,
        j: Mat3::identity() * s.trace() - s,
        k: Mat3::identity() * t.trace() - t.transpose(),
        u,
    }
}

/// Pre-sized workspace of the helix closed form: [`compute`](Self::compute) allocates nothing.
#[derive(Debug)]
pub struct HelixDynamics {
    cfg: HelixDynamicsConfig,
    rho: f64,
    quad: Quadrature,
    frames: Vec<SpatialFrame>,
    jets: Vec<SpatialFrameJet>,
    loads: Vec<(Vec3, Vec3)>,
    cuts: Vec<SpatialCutWrench>,
    legs: Vec<f64>,
    status: Vec<CutStatus>,
}

impl HelixDynamics {
    /// Validates (uniform density, finite loads, Stewart ranges) and sizes every buffer.
    pub fn new(cfg: HelixDynamicsConfig) -> Result<Self, DynamicsError> {
        let n = cfg.modules;
        if n == 0 || n > 10_000_000 {
            return Err(range("modules", n as f64, "1..=10000000"));
        }
        cfg.stewart.validate()?;
        let m = &cfg.mass;
        let rho = m
            .density
            .uniform_value()
            .ok_or(DynamicsError::NonUniformDensity {
                method: "helix closed form",
                pieces: m.density.pieces(),
            })?;
        if !(m.payload_mass.is_finite() && m.payload_mass >= 0.0) {
            return Err(range("payload_mass", m.payload_mass, "finite, >= 0 kg"));
        }
        if !m
            .gravity
            .iter()
            .chain(m.external_load.iter())
            .all(|v| v.is_finite())
        {
            return Err(range("gravity/external_load", f64::NAN, "finite"));
        }
        Ok(Self {
            cfg,
            rho,
            quad: Quadrature::new(1, MODULE_POINTS).expect("valid rule"),
            frames: vec![SpatialFrame::identity(); n + 1],
            jets: Vec::new(),
            loads: vec![(Vec3::zeros(), Vec3::zeros()); n],
            cuts: vec![SpatialCutWrench::default(); n],
            legs: vec![0.0; 6 * n],
            status: vec![CutStatus::default(); n],
        })
    }

    /// The configuration.
    pub fn config(&self) -> &HelixDynamicsConfig {
        &self.cfg
    }

    /// The n cut wrenches of the last compute (base frame).
    pub fn wrenches(&self) -> &[SpatialCutWrench] {
        &self.cuts
    }

    /// The 6n leg forces of the last compute: index 6i + k is leg k of module i + 1 (N, compression > 0).
    pub fn member_forces(&self) -> &[f64] {
        &self.legs
    }

    /// Per-cut projection flags.
    pub fn status(&self) -> &[CutStatus] {
        &self.status
    }

    /// The n + 1 module-boundary frames of the last compute.
    pub fn frames(&self) -> &[SpatialFrame] {
        &self.frames
    }

    fn check(
        helix: &Helix,
        a: &HelixCoeffs,
        ad: &HelixCoeffs,
        add: &HelixCoeffs,
    ) -> Result<(), DynamicsError> {
        for (field, v) in [("a", a), ("rates", ad), ("accels", add)] {
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(range(field, *x, "finite"));
            }
        }
        helix.validate(a)?;
        Ok(())
    }

    /// The closed form (module docs) and the congruent Stewart projection. No allocation.
    pub fn compute(
        &mut self,
        helix: &Helix,
        a: &HelixCoeffs,
        ad: &HelixCoeffs,
        add: &HelixCoeffs,
    ) -> Result<&[SpatialCutWrench], DynamicsError> {
        Self::check(helix, a, ad, add)?;
        let n = self.cfg.modules;
        let dl = 1.0 / n as f64;
        let c = module_constants(&self.quad, a, ad, add, dl);
        let rho = self.rho;
        let m = &self.cfg.mass;
        let bw = m.gravity * rho + m.external_load;
        // forward pass: module-base kinematics (body frame) and each module's load about its base
        let (mut r, mut x) = (Mat3::identity(), Vec3::zeros());
        let (mut v, mut w) = (Vec3::zeros(), Vec3::zeros());
        let (mut vd, mut al) = (Vec3::zeros(), Vec3::zeros());
        let mut bb = bw;
        for i in 0..n {
            self.frames[i] = SpatialFrame {
                rotation: r,
                position: x,
            };
            let acc = vd + w.cross(&v);
            let f = (acc * dl
                + al.cross(&c.h)
                + w.cross(&w.cross(&c.h))
                + w.cross(&c.hd) * 2.0
                + c.hdd)
                * rho
                - bb * dl;
            let mo = (c.h.cross(&acc) + c.j * al + w.cross(&(c.j * w)) + c.k * w * 2.0 + c.u) * rho
                - c.h.cross(&bb);
            self.loads[i] = (f, mo);
            // advance to the next module base
            x += r * c.p;
            r *= c.rh;
            let uv = c.rht * (v + w.cross(&c.p));
            let uw = c.rht * w;
            let nvd =
                c.rht * (vd + al.cross(&c.p)) + (uw.cross(&c.vh.0) - c.vh.1.cross(&uv)) + c.ah.0;
            let nal = c.rht * al + uw.cross(&c.vh.1) + c.ah.1;
            v = uv + c.vh.0;
            w = uw + c.vh.1;
            vd = nvd;
            al = nal;
            bb = c.rht * bb;
        }
        self.frames[n] = SpatialFrame {
            rotation: r,
            position: x,
        };
        // payload at the tip, body frame of g(1)
        let acc = vd + w.cross(&v);
        let mut fb = (acc - r.transpose() * m.gravity) * m.payload_mass;
        let mut nb = Vec3::zeros();
        let proj = CongruentStewart::new(
            &self.cfg.stewart,
            &SpatialFrame {
                rotation: c.rh,
                position: c.p,
            },
        );
        for i in (0..n).rev() {
            let rf = c.rh * fb;
            let (f, mo) = self.loads[i];
            nb = c.rh * nb + c.p.cross(&rf) + mo;
            fb = rf + f;
            let (legs, st) = proj.project_body(&fb, &nb);
            self.legs[6 * i..6 * i + 6].copy_from_slice(&legs);
            self.status[i] = st;
            let ri = &self.frames[i].rotation;
            self.cuts[i] = SpatialCutWrench {
                force: ri * fb,
                moment: ri * nb,
            };
        }
        Ok(&self.cuts)
    }

    /// The discrete reference (module docs): n point-mass plates at g(k/n) with exact accelerations
    /// ([`Helix::module_frame_jets`]), one backward Newton–Euler sweep, then the general Stewart projection of
    /// every module ([`StewartConfig::project`]). Allocates its jet buffer on the first call only.
    pub fn compute_newton_euler(
        &mut self,
        helix: &Helix,
        a: &HelixCoeffs,
        ad: &HelixCoeffs,
        add: &HelixCoeffs,
    ) -> Result<&[SpatialCutWrench], DynamicsError> {
        Self::check(helix, a, ad, add)?;
        let n = self.cfg.modules;
        if self.jets.len() != n + 1 {
            self.jets = vec![SpatialFrameJet::identity(); n + 1];
        }
        helix.module_frame_jets(a, ad, add, &mut self.jets)?;
        let m = &self.cfg.mass;
        let mk = self.rho / n as f64;
        let mut f = Vec3::zeros();
        let mut mom = Vec3::zeros();
        for k in (1..=n).rev() {
            let mass = if k == n { mk + m.payload_mass } else { mk };
            let j = &self.jets[k];
            let phi = (j.position.dd - m.gravity) * mass - m.external_load / n as f64;
            f += phi;
            mom += (j.position.v - self.jets[k - 1].position.v).cross(&f);
            self.cuts[k - 1] = SpatialCutWrench {
                force: f,
                moment: mom,
            };
        }
        for (fr, j) in self.frames.iter_mut().zip(&self.jets) {
            *fr = j.frame();
        }
        let joints = self.cfg.stewart.joints();
        for i in 0..n {
            let (l, st) = self.cfg.stewart.project_with(
                &joints,
                &self.frames[i],
                &self.frames[i + 1],
                &self.cuts[i],
            );
            self.legs[6 * i..6 * i + 6].copy_from_slice(&l);
            self.status[i] = st;
        }
        Ok(&self.cuts)
    }
}
