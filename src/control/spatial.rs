//! Projected continuum loads for the spatial Stewart snake (paper 000 §3-4 in the spatial form of paper 002
//! §2.3.2): per cycle, the wrench each module cut must carry for the backbone setpoint (mass smeared along the
//! backbone) projected onto the six legs of the module, as a feed-forward, plus PD on leg length and rate errors:
//!
//! f_k = f_ff,k + kp (l_d,k − l_k) + kd (l̇_d,k − l̇_k)   (N, positive in compression, clamped to ±force_limit),
//!
//! leg index 6(i−1) + k for leg k = 0..5 of module i = 1..n (the numbering of [`crate::model::dynamics::spatial`],
//! DESIGN.md "Spatial conventions"). A leg shorter than desired is pushed (compression positive).
//!
//! # Desired legs
//! Module i is the 6-6 Stewart platform between the backbone frames g((i−1)/n) (base face) and g(i/n) (top face).
//! With the joint offsets in the body frames p_b,k = r_b (0, cos φ_k, sin φ_k), p_t,k = r_t (0, cos ψ_k, sin ψ_k)
//! ([`StewartConfig::angles`]), the leg vector is v_k = x_top + R_top p_t,k − x_base − R_base p_b,k, so
//! l_d,k = |v_k| and, exactly from the frame jets (nothing differenced),
//! l̇_d,k = u_k · (ẋ_top + Ṙ_top p_t,k − ẋ_base − Ṙ_base p_b,k), u_k = v_k/|v_k| ([`module_leg_jets`]).
//!
//! # Backbones (the setpoint's parametrization code)
//! * [`SPATIAL_PARAM_HELIX`] = 0: the helix ([`Helix`], the spatial arc), a = (ω1, ω2, ω3, ε), constant body twist
//!   ((1 + ε) e1, ω); exact closed-form frame jets.
//! * [`SPATIAL_PARAM_MODAL`] = 1: the spatial modal backbone ([`SpatialModal`]) with [`SPATIAL_MODAL_K`] = 8
//!   coefficients a = (ωx,0, ωx,1, ωy,0, ωy,1, ωz,0, ωz,1, ε_0, ε_1) on shifted Legendre modes P_0 = 1, P_1 = 2s − 1
//!   ([`SPATIAL_MODAL_MODES_PER_AXIS`] = 2 per axis, 2 extension modes): ω(s) = Σ_k ω_·,k P_k(2s − 1),
//!   ε(s) = ε_0 + ε_1 (2s − 1), order-4 Magnus with [`SPATIAL_MODAL_STEPS`] = 64 steps per unit s (exact for
//!   constant twists: the helix (ω1, ω2, ω3, ε) is the modal (ω1, 0, ω2, 0, ω3, 0, ε, 0)).
//!
//! # Feed-forward ([`FeedforwardModel`])
//! The plant's plates are rigid bodies of mass `plate_mass` centred at the module frames g(i/n), i = 1..n (the
//! payload on plate n): the continuum carries the same mass smeared uniformly, ρ = n · plate_mass per unit s, and
//! the payload at x(1). A plate's rotary inertia is not modelled (the spatial mass model has none), so the
//! feed-forward misses its share of the dynamic moments; static loads are unaffected. Gravity and the
//! accelerations enter through the cut wrenches of paper 002 §2.3.2
//! (F_i = ∫_σ^1 (ρẍ − ρg) ds + m_p(ẍ(1) − g), N_i its moment about x(σ)), projected onto the legs of module i + 1.
//! * `Continuum`: the helix in closed form ([`HelixDynamics::compute`], module congruence); the modal backbone by
//!   quadrature ([`SpatialDynamics::compute`], exact ẍ).
//! * `Quadrature`: [`SpatialDynamics`] for both (the helix as the modal backbone of one constant mode per axis),
//!   Gauss–Legendre [`SPATIAL_QUADRATURE`] = 8 panels × 8 points per unit s (at least one panel per module).
//! * `NewtonEuler`: the discrete reference — the point-mass plates at g(i/n) with their exact accelerations, one
//!   backward Newton–Euler sweep, the general Stewart projection ([`HelixDynamics::compute_newton_euler`] for the
//!   helix, the same sweep here for the modal backbone). The continuum differs from it by O(1/n).
//!
//! Feed-forward can be switched off (PD alone, same gains: the comparison of paper 000). The projection saturates
//! at `force_limit` (it replaces `stewart.force_limit`). Suggested node defaults: kp = 2000 N/m, kd = 5 N·s/m.
//! Nothing here allocates after `new`.

pub use super::snake::FeedforwardModel;
use crate::math::Vec3;
use crate::model::backbone::helix::{Helix, HelixCoeffs};
use crate::model::backbone::modal::ModeFamily;
use crate::model::backbone::spatial::{SpatialFrameJet, SpatialModal};
use crate::model::backbone::{BackboneError, Quadrature};
use crate::model::dynamics::helix::{HelixDynamics, HelixDynamicsConfig};
use crate::model::dynamics::spatial::{
    SpatialCutWrench, SpatialDynamics, SpatialDynamicsConfig, SpatialMassModel, StewartConfig,
};
use crate::model::dynamics::{CutStatus, Density, DynamicsError};
use nalgebra::SVector;

/// Parametrization code of the helix: a = (ω1, ω2, ω3, ε) in `a[0..4]` (the rest ignored).
pub const SPATIAL_PARAM_HELIX: u8 = 0;
/// Parametrization code of the spatial modal backbone (module docs): all [`SPATIAL_MODAL_K`] entries.
pub const SPATIAL_PARAM_MODAL: u8 = 1;
/// Coefficients of the modal backbone: 3 axes × [`SPATIAL_MODAL_MODES_PER_AXIS`] + 2 extension modes.
pub const SPATIAL_MODAL_K: usize = 8;
/// Shifted Legendre modes P_0, P_1 per ω axis.
pub const SPATIAL_MODAL_MODES_PER_AXIS: usize = 2;
/// Mode family of ω and ε of the modal backbone.
pub const SPATIAL_MODAL_FAMILY: ModeFamily = ModeFamily::Legendre;
/// Magnus steps per unit s of the modal backbone.
pub const SPATIAL_MODAL_STEPS: usize = 64;
/// Quadrature of the continuum integrals: (panels per unit s, Gauss points per panel).
pub const SPATIAL_QUADRATURE: (usize, usize) = (8, 8);
/// Size of the coefficient arrays of a setpoint (the largest K).
pub const SPATIAL_MAX_COEFFS: usize = SPATIAL_MODAL_K;

/// Number of coefficients of parametrization `code` (None: unknown code).
pub fn spatial_coeff_count(code: u8) -> Option<usize> {
    match code {
        SPATIAL_PARAM_HELIX => Some(4),
        SPATIAL_PARAM_MODAL => Some(SPATIAL_MODAL_K),
        _ => None,
    }
}

/// The modal backbone of [`SPATIAL_PARAM_MODAL`] (module docs).
pub fn spatial_modal_backbone() -> SpatialModal<SPATIAL_MODAL_K> {
    SpatialModal::new(
        SPATIAL_MODAL_FAMILY,
        SPATIAL_MODAL_MODES_PER_AXIS,
        SPATIAL_MODAL_FAMILY,
        SPATIAL_MODAL_STEPS,
    )
    .expect("valid modal backbone")
}

/// Coefficients with their exact rates and accelerations (units of a, per s, per s²); entries past the
/// parametrization's count are ignored.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpatialJet {
    /// a.
    pub a: [f64; SPATIAL_MAX_COEFFS],
    /// ȧ (1/s).
    pub ad: [f64; SPATIAL_MAX_COEFFS],
    /// ä (1/s²).
    pub add: [f64; SPATIAL_MAX_COEFFS],
}

impl SpatialJet {
    /// The same pose held still (ȧ = ä = 0).
    pub fn still(&self) -> Self {
        SpatialJet {
            a: self.a,
            ..Self::default()
        }
    }
}

/// A validated backbone setpoint: its parametrization code and coefficient jet.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpatialSetpoint {
    /// [`SPATIAL_PARAM_HELIX`] or [`SPATIAL_PARAM_MODAL`].
    pub code: u8,
    /// Coefficients with their exact rates and accelerations.
    pub jet: SpatialJet,
}

impl SpatialSetpoint {
    /// A helix setpoint (a, ȧ, ä).
    pub fn helix(a: &HelixCoeffs, ad: &HelixCoeffs, add: &HelixCoeffs) -> Self {
        let pad = |c: &HelixCoeffs| {
            let mut o = [0.0; SPATIAL_MAX_COEFFS];
            o[..4].copy_from_slice(c.as_slice());
            o
        };
        SpatialSetpoint {
            code: SPATIAL_PARAM_HELIX,
            jet: SpatialJet {
                a: pad(a),
                ad: pad(ad),
                add: pad(add),
            },
        }
    }

    /// A modal setpoint (a, ȧ, ä), layout of the module docs.
    pub fn modal(
        a: &SVector<f64, SPATIAL_MODAL_K>,
        ad: &SVector<f64, SPATIAL_MODAL_K>,
        add: &SVector<f64, SPATIAL_MODAL_K>,
    ) -> Self {
        SpatialSetpoint {
            code: SPATIAL_PARAM_MODAL,
            jet: SpatialJet {
                a: (*a).into(),
                ad: (*ad).into(),
                add: (*add).into(),
            },
        }
    }
}

/// Configuration of [`SpatialController`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialControllerConfig {
    /// Modules n (1..=100000).
    pub modules: usize,
    /// Stewart module geometry (its `force_limit` is replaced by [`force_limit`](Self::force_limit)).
    pub stewart: StewartConfig,
    /// Mass of each moving plate (kg, ≥ 0), a point mass at the module frame g(i/n), i = 1..n: density
    /// ρ = n · plate_mass per unit s.
    pub plate_mass: f64,
    /// Tip payload mass (kg, ≥ 0) at x(1).
    pub payload_mass: f64,
    /// Gravity (m/s², base frame).
    pub gravity: Vec3,
    /// Leg-length stiffness kp (N/m), ≥ 0.
    pub kp: f64,
    /// Leg-rate damping kd (N·s/m), ≥ 0.
    pub kd: f64,
    /// Command limit ±force_limit (N), > 0.
    pub force_limit: f64,
    /// Feed-forward on.
    pub feedforward: bool,
    /// Feed-forward model.
    pub model: FeedforwardModel,
}

/// Why the controller refused a configuration or a cycle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpatialControlError {
    /// A configuration value outside its range.
    #[error("{field} = {value} is outside the allowed range {allowed}")]
    Config {
        /// Field.
        field: &'static str,
        /// Value.
        value: f64,
        /// Allowed range in words.
        allowed: &'static str,
    },
    /// Measured or command buffer of the wrong size.
    #[error("{what} has {got} entries, expected 6n = {want}")]
    Size {
        /// Which buffer.
        what: &'static str,
        /// Entries given.
        got: usize,
        /// 6n.
        want: usize,
    },
    /// The setpoint's parametrization code is not one of ours.
    #[error("parametrization code {code} is outside the allowed range 0 (helix) or 1 (modal)")]
    UnknownParam {
        /// The code given.
        code: u8,
    },
    /// The backbone or the dynamics refused the setpoint.
    #[error("model: {0}")]
    Model(#[from] DynamicsError),
}

impl From<BackboneError> for SpatialControlError {
    fn from(e: BackboneError) -> Self {
        SpatialControlError::Model(DynamicsError::Backbone(e))
    }
}

/// What one update produced besides the commands.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SpatialUpdate {
    /// RMS of l_d − l over the legs (m).
    pub length_error_rms: f64,
    /// max |l_d − l| (m).
    pub length_error_max: f64,
    /// Cuts whose Stewart matrix was singular (damped solution).
    pub singular_cuts: u32,
    /// Cuts with a saturated feed-forward leg force.
    pub saturated_cuts: u32,
}

/// Joint offsets (p_b,k, p_t,k) in the body frames of the base and top faces (m).
#[derive(Clone, Copy, Debug)]
struct Joints {
    base: [Vec3; 6],
    top: [Vec3; 6],
}

impl Joints {
    fn new(s: &StewartConfig) -> Self {
        let mut j = Joints {
            base: [Vec3::zeros(); 6],
            top: [Vec3::zeros(); 6],
        };
        for k in 0..6 {
            let (phi, psi) = s.angles(k);
            j.base[k] = Vec3::new(0.0, phi.cos(), phi.sin()) * s.base_radius;
            j.top[k] = Vec3::new(0.0, psi.cos(), psi.sin()) * s.top_radius;
        }
        j
    }

    #[inline]
    fn leg_jets(&self, base: &SpatialFrameJet, top: &SpatialFrameJet) -> ([f64; 6], [f64; 6]) {
        let (mut l, mut r) = ([0.0; 6], [0.0; 6]);
        for k in 0..6 {
            let (pb, pt) = (&self.base[k], &self.top[k]);
            let v = top.position.v + top.rotation.v * pt - base.position.v - base.rotation.v * pb;
            let vd = top.position.d + top.rotation.d * pt - base.position.d - base.rotation.d * pb;
            let len = v.norm();
            l[k] = len;
            // a zero-length leg (a degenerate setpoint) has no direction: rate 0 instead of 0/0
            r[k] = if len > 0.0 { v.dot(&vd) / len } else { 0.0 };
        }
        (l, r)
    }
}

/// Leg lengths l_k = |t_k − b_k| (m) and their exact rates l̇_k = u_k·(d/dt)(t_k − b_k) (m/s) of the Stewart module
/// between the frame jets `base` = g((i−1)/n) and `top` = g(i/n) (module docs), legs k = 0..5 in the order of
/// [`StewartConfig::angles`].
pub fn module_leg_jets(
    base: &SpatialFrameJet,
    top: &SpatialFrameJet,
    stewart: &StewartConfig,
) -> ([f64; 6], [f64; 6]) {
    Joints::new(stewart).leg_jets(base, top)
}

/// Which workspace holds the last evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Source {
    None,
    Helix,
    HelixQuadrature,
    Modal,
    Plates,
}

/// The controller: the dynamics workspaces of both parametrizations plus the desired-leg buffers, sized once.
pub struct SpatialController {
    cfg: SpatialControllerConfig,
    stewart: StewartConfig,
    joints: Joints,
    helix: HelixDynamics,
    helix_quad: SpatialDynamics<4>,
    helix_modal: SpatialModal<4>,
    modal: SpatialDynamics<SPATIAL_MODAL_K>,
    modal_backbone: SpatialModal<SPATIAL_MODAL_K>,
    jets: Vec<SpatialFrameJet>,
    /// Cut wrenches of the quadrature and plate-chain evaluations (`SpatialDynamics` returns them from
    /// `compute` only).
    cuts: Vec<SpatialCutWrench>,
    plate_legs: Vec<f64>,
    plate_status: Vec<CutStatus>,
    source: Source,
    desired: Vec<f64>,
    desired_rate: Vec<f64>,
    /// Leg-space hand-over ([`SpatialController::start_blend`]): the lengths at entry, time into it, duration.
    blend_from: Vec<f64>,
    blend_t: f64,
    blend_duration: f64,
}

impl std::fmt::Debug for SpatialController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpatialController")
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

fn check(
    field: &'static str,
    v: f64,
    ok: bool,
    allowed: &'static str,
) -> Result<(), SpatialControlError> {
    if ok && v.is_finite() {
        Ok(())
    } else {
        Err(SpatialControlError::Config {
            field,
            value: v,
            allowed,
        })
    }
}

fn check_finite_jet<const K: usize>(
    a: &SVector<f64, K>,
    ad: &SVector<f64, K>,
    add: &SVector<f64, K>,
) -> Result<(), DynamicsError> {
    for (field, v) in [("a", a), ("rates", ad), ("accels", add)] {
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(DynamicsError::Range {
                field,
                value: *x,
                allowed: "finite",
            });
        }
    }
    Ok(())
}

impl SpatialController {
    /// Validates the configuration (errors name the field, value and range) and sizes every buffer.
    pub fn new(cfg: SpatialControllerConfig) -> Result<Self, SpatialControlError> {
        let n = cfg.modules;
        check(
            "modules",
            n as f64,
            (1..=100_000).contains(&n),
            "1..=100000",
        )?;
        check(
            "plate_mass",
            cfg.plate_mass,
            cfg.plate_mass >= 0.0,
            ">= 0 kg",
        )?;
        check(
            "payload_mass",
            cfg.payload_mass,
            cfg.payload_mass >= 0.0,
            ">= 0 kg",
        )?;
        for (field, v) in [
            ("gravity.x", cfg.gravity.x),
            ("gravity.y", cfg.gravity.y),
            ("gravity.z", cfg.gravity.z),
        ] {
            check(field, v, true, "finite m/s²")?;
        }
        check("kp", cfg.kp, cfg.kp >= 0.0, ">= 0 N/m")?;
        check("kd", cfg.kd, cfg.kd >= 0.0, ">= 0 N·s/m")?;
        check(
            "force_limit",
            cfg.force_limit,
            cfg.force_limit > 0.0,
            "> 0 N",
        )?;
        let stewart = StewartConfig {
            force_limit: cfg.force_limit,
            ..cfg.stewart
        };
        stewart.validate().map_err(|e| match e {
            DynamicsError::Range {
                field,
                value,
                allowed,
            } => SpatialControlError::Config {
                field,
                value,
                allowed,
            },
            e => SpatialControlError::Model(e),
        })?;
        let mass = SpatialMassModel {
            density: Density::uniform(n as f64 * cfg.plate_mass)?,
            payload_mass: cfg.payload_mass,
            gravity: cfg.gravity,
            external_load: Vec3::zeros(),
        };
        let quadrature = Quadrature::new(SPATIAL_QUADRATURE.0, SPATIAL_QUADRATURE.1)?;
        let sdc = SpatialDynamicsConfig {
            modules: n,
            mass,
            stewart,
            quadrature,
            fd_step: 2e-3,
        };
        let mut helix = HelixDynamics::new(HelixDynamicsConfig {
            modules: n,
            mass,
            stewart,
        })?;
        // the plate chain allocates its jet buffer on its first call: here, not in the loop
        let z = HelixCoeffs::zeros();
        helix.compute_newton_euler(&Helix, &z, &z, &z)?;
        Ok(Self {
            cfg,
            stewart,
            joints: Joints::new(&stewart),
            helix,
            helix_quad: SpatialDynamics::new(sdc)?,
            helix_modal: SpatialModal::new(ModeFamily::Legendre, 1, ModeFamily::Legendre, 8)?,
            modal: SpatialDynamics::new(sdc)?,
            modal_backbone: spatial_modal_backbone(),
            jets: vec![SpatialFrameJet::identity(); n + 1],
            cuts: vec![SpatialCutWrench::default(); n],
            plate_legs: vec![0.0; 6 * n],
            plate_status: vec![CutStatus::default(); n],
            source: Source::None,
            desired: vec![0.0; 6 * n],
            desired_rate: vec![0.0; 6 * n],
            blend_from: vec![0.0; 6 * n],
            blend_t: f64::INFINITY,
            blend_duration: 0.0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SpatialControllerConfig {
        &self.cfg
    }

    /// Starts a hand-over in leg space (as [`crate::control::blend`] does for the shoulder's angles): for
    /// `duration` s the PD tracks l_b = l_0 + w(τ)(l_d − l_0), l̇_b = ẇ(τ)/T·(l_d − l_0) + w(τ) l̇_d from the measured
    /// `lengths` l_0, τ = t/T, w = 10τ³ − 15τ⁴ + 6τ⁵ — so entering control (start-up, after SAFE) never steps the
    /// PD by the distance the setpoint moved meanwhile (a 20-module chain that jumps can fold into the mirrored
    /// assembly of its Stewart modules). The feed-forward is the setpoint's throughout. `duration` ≤ 0: none.
    pub fn start_blend(&mut self, lengths: &[f64], duration: f64) {
        if duration > 0.0 && lengths.len() == self.blend_from.len() {
            self.blend_from.copy_from_slice(lengths);
            self.blend_t = 0.0;
            self.blend_duration = duration;
        } else {
            self.blend_t = f64::INFINITY;
        }
    }

    /// Advances the hand-over by `dt` s (after the cycle that used it).
    pub fn advance_blend(&mut self, dt: f64) {
        if self.blend_t.is_finite() && dt.is_finite() && dt > 0.0 {
            self.blend_t += dt;
        }
    }

    /// Whether a hand-over is in progress.
    pub fn blending(&self) -> bool {
        self.blend_t < self.blend_duration
    }

    /// Switches the feed-forward, its model and the PD gains at run time (sizes, masses fixed); non-finite or
    /// negative gains are ignored.
    pub fn set_gains(&mut self, kp: f64, kd: f64, feedforward: bool, model: FeedforwardModel) {
        if kp.is_finite() && kp >= 0.0 && kd.is_finite() && kd >= 0.0 {
            self.cfg.kp = kp;
            self.cfg.kd = kd;
        }
        self.cfg.feedforward = feedforward;
        self.cfg.model = model;
    }

    /// Cut wrenches of the last evaluation (cut i at index i, base frame; empty before the first).
    pub fn wrenches(&self) -> &[SpatialCutWrench] {
        match self.source {
            Source::None => &[],
            Source::Helix => self.helix.wrenches(),
            Source::HelixQuadrature | Source::Modal | Source::Plates => &self.cuts,
        }
    }

    /// Leg forces of the model (the feed-forward, N, compression > 0) of the last evaluation, 6n (empty before
    /// the first).
    pub fn feedforward_forces(&self) -> &[f64] {
        match self.source {
            Source::None => &[],
            Source::Helix => self.helix.member_forces(),
            Source::HelixQuadrature => self.helix_quad.member_forces(),
            Source::Modal => self.modal.member_forces(),
            Source::Plates => &self.plate_legs,
        }
    }

    /// Per-cut conditioning flags of the last evaluation (empty before the first).
    pub fn cut_status(&self) -> &[CutStatus] {
        match self.source {
            Source::None => &[],
            Source::Helix => self.helix.status(),
            Source::HelixQuadrature => self.helix_quad.status(),
            Source::Modal => self.modal.status(),
            Source::Plates => &self.plate_status,
        }
    }

    /// Desired leg lengths (m) of the last evaluation, 6n.
    pub fn desired_lengths(&self) -> &[f64] {
        &self.desired
    }

    /// Desired leg rates (m/s) of the last evaluation, 6n.
    pub fn desired_rates(&self) -> &[f64] {
        &self.desired_rate
    }

    /// The module-boundary frame jets g(i/n), i = 0..n, of the last evaluation.
    pub fn frame_jets(&self) -> &[SpatialFrameJet] {
        &self.jets
    }

    /// Evaluates the model for `sp` (wrenches, leg forces, module jets) and the desired legs.
    pub fn evaluate(&mut self, sp: &SpatialSetpoint) -> Result<(), SpatialControlError> {
        let j = &sp.jet;
        match sp.code {
            SPATIAL_PARAM_HELIX => {
                let h = |c: &[f64; SPATIAL_MAX_COEFFS]| HelixCoeffs::new(c[0], c[1], c[2], c[3]);
                let (a, ad, add) = (h(&j.a), h(&j.ad), h(&j.add));
                self.source = match self.cfg.model {
                    FeedforwardModel::Continuum => {
                        self.helix.compute(&Helix, &a, &ad, &add)?;
                        Source::Helix
                    }
                    FeedforwardModel::Quadrature => {
                        let c = self.helix_quad.compute(&self.helix_modal, &a, &ad, &add)?;
                        self.cuts.copy_from_slice(c);
                        Source::HelixQuadrature
                    }
                    FeedforwardModel::NewtonEuler => {
                        self.helix.compute_newton_euler(&Helix, &a, &ad, &add)?;
                        Source::Helix
                    }
                };
                Helix.module_frame_jets(&a, &ad, &add, &mut self.jets)?;
            }
            SPATIAL_PARAM_MODAL => {
                let v = |c: &[f64; SPATIAL_MAX_COEFFS]| SVector::<f64, SPATIAL_MODAL_K>::from(*c);
                let (a, ad, add) = (v(&j.a), v(&j.ad), v(&j.add));
                self.source = match self.cfg.model {
                    FeedforwardModel::NewtonEuler => {
                        check_finite_jet(&a, &ad, &add)?;
                        self.modal_backbone.validate(&a)?;
                        self.modal_backbone
                            .module_frame_jets(&a, &ad, &add, &mut self.jets)?;
                        self.plate_chain();
                        Source::Plates
                    }
                    _ => {
                        let c = self.modal.compute(&self.modal_backbone, &a, &ad, &add)?;
                        self.cuts.copy_from_slice(c);
                        self.jets.copy_from_slice(self.modal.frame_jets());
                        Source::Modal
                    }
                };
            }
            code => return Err(SpatialControlError::UnknownParam { code }),
        }
        for (i, pair) in self.jets.windows(2).enumerate() {
            let (l, r) = self.joints.leg_jets(&pair[0], &pair[1]);
            self.desired[6 * i..6 * i + 6].copy_from_slice(&l);
            self.desired_rate[6 * i..6 * i + 6].copy_from_slice(&r);
        }
        Ok(())
    }

    /// The point-mass plates at `self.jets[1..]` (payload on the last), one backward Newton–Euler sweep, the
    /// Stewart projection of every module (as [`HelixDynamics::compute_newton_euler`]).
    fn plate_chain(&mut self) {
        let n = self.cfg.modules;
        let (g, mp) = (self.cfg.gravity, self.cfg.payload_mass);
        let mk = self.cfg.plate_mass;
        let (mut f, mut mom) = (Vec3::zeros(), Vec3::zeros());
        for k in (1..=n).rev() {
            let mass = if k == n { mk + mp } else { mk };
            let jk = &self.jets[k];
            f += (jk.position.dd - g) * mass;
            mom += (jk.position.v - self.jets[k - 1].position.v).cross(&f);
            self.cuts[k - 1] = SpatialCutWrench {
                force: f,
                moment: mom,
            };
        }
        let joints = self.stewart.joints();
        for i in 0..n {
            let (l, st) = self.stewart.project_with(
                &joints,
                &self.jets[i].frame(),
                &self.jets[i + 1].frame(),
                &self.cuts[i],
            );
            self.plate_legs[6 * i..6 * i + 6].copy_from_slice(&l);
            self.plate_status[i] = st;
        }
    }

    fn check_sizes(&self, bufs: &[(&'static str, usize)]) -> Result<(), SpatialControlError> {
        let want = 6 * self.cfg.modules;
        for &(what, got) in bufs {
            if got != want {
                return Err(SpatialControlError::Size { what, got, want });
            }
        }
        Ok(())
    }

    /// One control cycle: model for `sp`, then f = f_ff (if on) + kp (l_d − l) + kd (l̇_d − l̇), clamped to
    /// ±force_limit, into `out` (6n).
    pub fn update(
        &mut self,
        sp: &SpatialSetpoint,
        length: &[f64],
        rate: &[f64],
        out: &mut [f64],
    ) -> Result<SpatialUpdate, SpatialControlError> {
        self.check_sizes(&[
            ("length", length.len()),
            ("rate", rate.len()),
            ("out", out.len()),
        ])?;
        self.evaluate(sp)?;
        let (kp, kd, lim) = (self.cfg.kp, self.cfg.kd, self.cfg.force_limit);
        let ff_on = if self.cfg.feedforward { 1.0 } else { 0.0 };
        let m = 6 * self.cfg.modules;
        let (mut sq, mut mx) = (0.0f64, 0.0f64);
        let (w, wd) = if self.blending() {
            let tau = self.blend_t / self.blend_duration;
            let (w, wd, _) = crate::model::backbone::trajectory::quintic_blend(tau);
            (w, wd / self.blend_duration)
        } else {
            (1.0, 0.0)
        };
        {
            let ff = self.feedforward_forces();
            for k in 0..m {
                let (ld, lrd) = if w < 1.0 || wd != 0.0 {
                    let d = self.desired[k] - self.blend_from[k];
                    (
                        self.blend_from[k] + w * d,
                        wd * d + w * self.desired_rate[k],
                    )
                } else {
                    (self.desired[k], self.desired_rate[k])
                };
                let e = ld - length[k];
                let ed = lrd - rate[k];
                sq += e * e;
                mx = mx.max(e.abs());
                out[k] = (ff_on * ff[k] + kp * e + kd * ed).clamp(-lim, lim);
            }
        }
        let st = self.cut_status();
        Ok(SpatialUpdate {
            length_error_rms: (sq / m as f64).sqrt(),
            length_error_max: mx,
            singular_cuts: st.iter().filter(|s| s.singular).count() as u32,
            saturated_cuts: st.iter().filter(|s| s.saturated).count() as u32,
        })
    }

    /// The safe command: the static load of the setpoint `sp` held still (rates and accelerations zero) — gravity
    /// compensation at its pose, no feedback (used when the leg states are stale). Into `out` (6n).
    pub fn safe_command(
        &mut self,
        sp: &SpatialSetpoint,
        out: &mut [f64],
    ) -> Result<(), SpatialControlError> {
        self.check_sizes(&[("out", out.len())])?;
        let still = SpatialSetpoint {
            code: sp.code,
            jet: sp.jet.still(),
        };
        self.evaluate(&still)?;
        let lim = self.cfg.force_limit;
        for (o, f) in out.iter_mut().zip(self.feedforward_forces()) {
            *o = f.clamp(-lim, lim);
        }
        Ok(())
    }
}

/// What the spatial loop did in a period (the same codes as the planar snake: WAITING 0, ACTIVE 1, HOLD 2,
/// SAFE 3, DISABLED 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpatialLoopMode {
    /// No setpoint or leg state yet: no command is sent (the hardware keeps its brake).
    Waiting,
    /// Feed-forward + PD on the setpoint.
    Active,
    /// The setpoint is stale: its last pose held still, with PD.
    Hold,
    /// The static gravity load of the last setpoint pose, no feedback: leg states stale, or the model refused.
    Safe,
    /// As `Safe`, because the controller is disabled (or inactive).
    Disabled,
}

/// Everything the spatial loop reads in one period (buffers sized 6n once, filled in place).
#[derive(Debug, Clone, Default)]
pub struct SpatialLoopInput {
    /// Measured leg lengths (m), leg 6(i−1) + k.
    pub lengths: Vec<f64>,
    /// Measured leg rates (m/s).
    pub rates: Vec<f64>,
    /// A leg state has arrived (ever).
    pub have_state: bool,
    /// The latest setpoint, if any arrived.
    pub setpoint: Option<SpatialSetpoint>,
    /// It is fresh (age ≤ the setpoint timeout); a stale one is held still.
    pub setpoint_fresh: bool,
}

impl SpatialLoopInput {
    /// Sized for `modules`, nothing arrived yet.
    pub fn new(modules: usize) -> Self {
        SpatialLoopInput {
            lengths: vec![0.0; 6 * modules],
            rates: vec![0.0; 6 * modules],
            ..Default::default()
        }
    }
}

/// What the spatial loop writes in one period.
#[derive(Debug, Clone, Default)]
pub struct SpatialLoopOutput {
    /// Commanded leg forces (N, 6n), positive in compression.
    pub forces: Vec<f64>,
    /// Tracking figures of the period (zero when no law ran).
    pub info: SpatialUpdate,
    /// Why the model refused the setpoint this period (the command is then the hold of the last good one).
    pub refused: Option<SpatialControlError>,
}

impl SpatialLoopOutput {
    /// Sized for `modules`.
    pub fn new(modules: usize) -> Self {
        SpatialLoopOutput {
            forces: vec![0.0; 6 * modules],
            ..Default::default()
        }
    }
}

/// The spatial snake's whole period, pure (paper 000 §3-4): the guard's decision carried out (ACTIVE, HOLD when
/// the setpoint is stale, the static load of the last setpoint pose when the legs are stale or the controller is
/// disabled), and never the previous command after a refusal: the static load of the last setpoint that
/// evaluated, else zero force.
#[derive(Debug)]
pub struct SpatialLoop {
    ctl: SpatialController,
    last_good: Option<SpatialSetpoint>,
    /// The previous period ran the law (ACTIVE or HOLD): entering it again starts the hand-over.
    in_control: bool,
}

/// Duration of the leg-space hand-over when the loop enters control ([`SpatialController::start_blend`]), s.
pub const SPATIAL_BLEND_TIME: f64 = 0.5;

impl SpatialLoop {
    /// Validates `cfg` and sizes every buffer for `cfg.modules`.
    pub fn new(cfg: SpatialControllerConfig) -> Result<Self, SpatialControlError> {
        Ok(SpatialLoop {
            ctl: SpatialController::new(cfg)?,
            last_good: None,
            in_control: false,
        })
    }
    /// The controller (model forces, wrenches, desired legs of the last evaluation).
    pub fn controller(&self) -> &SpatialController {
        &self.ctl
    }
    /// The controller, for gains.
    pub fn controller_mut(&mut self) -> &mut SpatialController {
        &mut self.ctl
    }
    /// The last setpoint that evaluated (what a refusal holds).
    pub fn last_good(&self) -> Option<SpatialSetpoint> {
        self.last_good
    }
    /// [`SpatialController::set_gains`].
    pub fn set_gains(&mut self, kp: f64, kd: f64, feedforward: bool, model: FeedforwardModel) {
        self.ctl.set_gains(kp, kd, feedforward, model);
    }
    /// [`SpatialController::config`].
    pub fn config(&self) -> &SpatialControllerConfig {
        self.ctl.config()
    }
    /// [`SpatialController::wrenches`].
    pub fn wrenches(&self) -> &[SpatialCutWrench] {
        self.ctl.wrenches()
    }
    /// [`SpatialController::feedforward_forces`].
    pub fn feedforward_forces(&self) -> &[f64] {
        self.ctl.feedforward_forces()
    }
    /// [`SpatialController::cut_status`].
    pub fn cut_status(&self) -> &[CutStatus] {
        self.ctl.cut_status()
    }
    /// [`SpatialController::desired_lengths`].
    pub fn desired_lengths(&self) -> &[f64] {
        self.ctl.desired_lengths()
    }
    /// [`SpatialController::desired_rates`].
    pub fn desired_rates(&self) -> &[f64] {
        self.ctl.desired_rates()
    }

    fn hold_last_good(&mut self, out: &mut [f64]) {
        let held = match self.last_good {
            Some(g) => self.ctl.safe_command(&g, out).is_ok(),
            None => false,
        };
        if !held {
            out.fill(0.0);
        }
    }

    fn run(
        &mut self,
        input: &SpatialLoopInput,
        out: &mut SpatialLoopOutput,
        law: Option<SpatialLoopMode>,
    ) -> SpatialLoopMode {
        out.info = SpatialUpdate::default();
        out.refused = None;
        let (Some(sp), true) = (input.setpoint, input.have_state) else {
            return SpatialLoopMode::Waiting;
        };
        let r = match law {
            Some(m) => {
                let jet = if m == SpatialLoopMode::Hold {
                    sp.jet.still()
                } else {
                    sp.jet
                };
                let held = SpatialSetpoint { code: sp.code, jet };
                self.ctl
                    .update(&held, &input.lengths, &input.rates, &mut out.forces)
                    .map(|i| {
                        out.info = i;
                        m
                    })
            }
            None => self
                .ctl
                .safe_command(&sp, &mut out.forces)
                .map(|()| SpatialLoopMode::Safe),
        };
        match r {
            Ok(m) => {
                self.last_good = Some(sp);
                m
            }
            Err(e) => {
                out.refused = Some(e);
                self.hold_last_good(&mut out.forces);
                SpatialLoopMode::Safe
            }
        }
    }
}

impl crate::control::Controller for SpatialLoop {
    type Input = SpatialLoopInput;
    type Output = SpatialLoopOutput;
    type Mode = SpatialLoopMode;

    fn update(
        &mut self,
        _t: f64,
        dt: f64,
        input: &SpatialLoopInput,
        out: &mut SpatialLoopOutput,
    ) -> SpatialLoopMode {
        let law = if input.setpoint_fresh {
            SpatialLoopMode::Active
        } else {
            SpatialLoopMode::Hold
        };
        if !self.in_control && input.have_state {
            self.ctl.start_blend(&input.lengths, SPATIAL_BLEND_TIME);
        }
        let m = self.run(input, out, Some(law));
        self.in_control = matches!(m, SpatialLoopMode::Active | SpatialLoopMode::Hold);
        self.ctl.advance_blend(dt);
        m
    }

    fn safe(
        &mut self,
        input: Option<&SpatialLoopInput>,
        out: &mut SpatialLoopOutput,
        reason: crate::control::SafeReason,
    ) -> SpatialLoopMode {
        self.in_control = false;
        let m = match input {
            Some(i) => self.run(i, out, None),
            None => SpatialLoopMode::Waiting,
        };
        match (m, reason) {
            (SpatialLoopMode::Safe, crate::control::SafeReason::Disabled) => {
                SpatialLoopMode::Disabled
            }
            (SpatialLoopMode::Safe, crate::control::SafeReason::Invalid) => {
                out.forces.fill(0.0);
                SpatialLoopMode::Safe
            }
            (m, _) => m,
        }
    }

    fn command(out: &mut SpatialLoopOutput) -> &mut [f64] {
        &mut out.forces
    }

    fn limits(&self) -> (f64, f64) {
        let l = self.ctl.config().force_limit;
        (-l, l)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Controller, SafeReason};
    use crate::model::backbone::spatial::SpatialFrame;
    use nalgebra::Vector4;

    const N: usize = 5;

    fn stewart() -> StewartConfig {
        StewartConfig {
            base_radius: 0.06,
            top_radius: 0.05,
            base_half_angle: 12f64.to_radians(),
            top_half_angle: 20f64.to_radians(),
            ..StewartConfig::default()
        }
    }

    fn cfg_for(model: FeedforwardModel, feedforward: bool) -> SpatialControllerConfig {
        SpatialControllerConfig {
            modules: N,
            stewart: stewart(),
            plate_mass: 0.3,
            payload_mass: 0.2,
            gravity: Vec3::new(0.0, -9.81, 0.0),
            kp: 2000.0,
            kd: 5.0,
            force_limit: 1e4,
            feedforward,
            model,
        }
    }

    /// The model on its own: the plates' mass smeared, ρ = n·m (module docs), the same Stewart geometry.
    fn reference(c: &SpatialControllerConfig) -> HelixDynamics {
        HelixDynamics::new(HelixDynamicsConfig {
            modules: c.modules,
            mass: SpatialMassModel {
                density: Density::uniform(c.modules as f64 * c.plate_mass).unwrap(),
                payload_mass: c.payload_mass,
                gravity: c.gravity,
                external_load: Vec3::zeros(),
            },
            stewart: StewartConfig {
                force_limit: c.force_limit,
                ..c.stewart
            },
        })
        .unwrap()
    }

    /// Leg lengths from the frames alone ([`StewartConfig::legs`]).
    fn legs_of(frames: &[SpatialFrame], st: &StewartConfig) -> Vec<f64> {
        frames
            .windows(2)
            .flat_map(|p| st.legs(&p[0], &p[1]).map(|(v, _)| v.norm()))
            .collect()
    }

    fn helix_legs(a: &HelixCoeffs) -> Vec<f64> {
        let mut f = vec![SpatialFrame::identity(); N + 1];
        Helix.module_frames(a, &mut f).unwrap();
        legs_of(&f, &stewart())
    }

    /// A fully spatial helix in motion.
    fn motion() -> (HelixCoeffs, HelixCoeffs, HelixCoeffs) {
        (
            Vector4::new(0.8, -0.5, 1.1, 0.15),
            Vector4::new(0.6, 0.9, -0.4, 0.2),
            Vector4::new(-1.0, 0.5, 2.0, -0.3),
        )
    }

    /// The same helix as modal coefficients: constant modes only (P_0 = 1).
    fn as_modal(h: &HelixCoeffs) -> SVector<f64, SPATIAL_MODAL_K> {
        SVector::<f64, SPATIAL_MODAL_K>::from([h[0], 0.0, h[1], 0.0, h[2], 0.0, h[3], 0.0])
    }

    fn max_abs(v: &[f64]) -> f64 {
        v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
    }

    fn max_dev(a: &[f64], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
    }

    /// A perturbation of the measured legs: e = l_d − l = δ, and the measured rates.
    fn delta(k: usize) -> (f64, f64) {
        (1e-3 * (1.0 + k as f64).sin(), 2e-2 * (k as f64).cos())
    }

    /// Lengths equal the norms of [`StewartConfig::legs`] (joints computed there independently); rates equal the
    /// central difference of those lengths along a(t) = a0 + ȧt + ½ät², with error O(h²) (checked at h and h/2),
    /// for the helix and for the modal backbone with non-constant modes.
    #[test]
    fn module_leg_jets_are_the_stewart_legs_and_their_rates() {
        let st = stewart();
        let modal = spatial_modal_backbone();
        type Jets = Box<dyn Fn(&mut [SpatialFrameJet])>;
        type Frames = Box<dyn Fn(f64, &mut [SpatialFrame])>;
        let (a0, ad, add) = motion();
        let m0 = SVector::<f64, 8>::from([0.7, 0.3, -0.4, 0.5, 1.0, -0.6, 0.1, 0.05]);
        let md = SVector::<f64, 8>::from([0.5, -0.2, 0.3, 0.4, -0.6, 0.2, 0.1, -0.1]);
        let mdd = SVector::<f64, 8>::from([-0.8, 0.4, 1.0, -0.5, 0.3, 0.6, -0.2, 0.1]);
        let cases: [(&str, Jets, Frames); 2] = [
            (
                "helix",
                Box::new(move |o| Helix.module_frame_jets(&a0, &ad, &add, o).unwrap()),
                Box::new(move |t, o| {
                    Helix
                        .module_frames(&(a0 + ad * t + add * (0.5 * t * t)), o)
                        .unwrap()
                }),
            ),
            (
                "modal",
                Box::new(move |o| modal.module_frame_jets(&m0, &md, &mdd, o).unwrap()),
                Box::new(move |t, o| {
                    modal
                        .module_frames(&(m0 + md * t + mdd * (0.5 * t * t)), o)
                        .unwrap()
                }),
            ),
        ];
        for (name, jets_of, frames_at) in &cases {
            let mut jets = vec![SpatialFrameJet::identity(); N + 1];
            jets_of(&mut jets);
            let (mut l, mut r) = (Vec::new(), Vec::new());
            for p in jets.windows(2) {
                let (li, ri) = module_leg_jets(&p[0], &p[1], &st);
                l.extend_from_slice(&li);
                r.extend_from_slice(&ri);
            }
            let at = |t: f64| {
                let mut f = vec![SpatialFrame::identity(); N + 1];
                frames_at(t, &mut f);
                legs_of(&f, &st)
            };
            let l0 = at(0.0);
            assert!(max_dev(&l, &l0) < 1e-14, "{name}: lengths");
            assert!(max_abs(&r) > 1e-2, "{name}: a moving setpoint");
            let err = |h: f64| {
                let (lp, lm) = (at(h), at(-h));
                let fd: Vec<f64> = lp
                    .iter()
                    .zip(&lm)
                    .map(|(p, m)| (p - m) / (2.0 * h))
                    .collect();
                max_dev(&r, &fd)
            };
            let (e1, e2) = (err(1e-3), err(5e-4));
            println!("{name}: rate vs central difference: h = 1e-3 {e1:.2e}, h = 5e-4 {e2:.2e}");
            assert!(e1 < 1e-5, "{name}: {e1}");
            assert!(e2 < 0.3 * e1 || e2 < 1e-11, "{name}: O(h²): {e1} → {e2}");
        }
    }

    /// On the setpoint with the measured legs equal to the desired ones (from the frames alone), the command is the
    /// model's leg load alone, for every feed-forward model (closed form, plate chain, and the quadrature, which
    /// must agree with the closed form); in motion too, with the measured rates a finite difference of the lengths.
    #[test]
    fn on_the_setpoint_the_command_is_the_model_load() {
        let (a0, ad, add) = motion();
        let z = HelixCoeffs::zeros();
        let h = 1e-5;
        let fd_rates: Vec<f64> = {
            let (lp, lm) = (
                helix_legs(&(a0 + ad * h + add * (0.5 * h * h))),
                helix_legs(&(a0 - ad * h + add * (0.5 * h * h))),
            );
            lp.iter()
                .zip(&lm)
                .map(|(p, m)| (p - m) / (2.0 * h))
                .collect()
        };
        let lengths = helix_legs(&a0);
        for model in [
            FeedforwardModel::Continuum,
            FeedforwardModel::NewtonEuler,
            FeedforwardModel::Quadrature,
        ] {
            let cfg = cfg_for(model, true);
            let mut ctl = SpatialController::new(cfg).unwrap();
            let mut r = reference(&cfg);
            for (ad, add, rates, tol) in [
                (z, z, vec![0.0; 6 * N], 1e-9),
                (ad, add, fd_rates.clone(), 1e-6),
            ] {
                let mut out = vec![0.0; 6 * N];
                let info = ctl
                    .update(
                        &SpatialSetpoint::helix(&a0, &ad, &add),
                        &lengths,
                        &rates,
                        &mut out,
                    )
                    .unwrap();
                if model == FeedforwardModel::NewtonEuler {
                    r.compute_newton_euler(&Helix, &a0, &ad, &add).unwrap();
                } else {
                    r.compute(&Helix, &a0, &ad, &add).unwrap();
                }
                let want = r.member_forces();
                let scale = max_abs(want);
                assert!(scale > 1.0, "a real load");
                let dev = max_dev(&out, want);
                assert!(
                    dev < tol * scale.max(1.0),
                    "{model:?}: {dev} (scale {scale})"
                );
                assert!(info.length_error_max < 1e-14);
                assert_eq!(info.singular_cuts, 0);
            }
        }
    }

    /// With feed-forward off the command is kp·e + kd·ė of errors we imposed; with it on, that plus the model load;
    /// the figures are those of the imposed errors; a large error saturates at ±force_limit.
    #[test]
    fn pd_on_imposed_errors() {
        let (a0, z) = (motion().0, HelixCoeffs::zeros());
        let sp = SpatialSetpoint::helix(&a0, &z, &z);
        let ld = helix_legs(&a0);
        let (mut lengths, mut rates) = (vec![0.0; 6 * N], vec![0.0; 6 * N]);
        let (mut e, mut ed) = (vec![0.0; 6 * N], vec![0.0; 6 * N]);
        for k in 0..6 * N {
            let (d, dd) = delta(k);
            (e[k], ed[k]) = (d, dd);
            lengths[k] = ld[k] - d;
            rates[k] = -dd; // desired rate 0 at rest: ė = 0 − l̇ = dd
        }
        let cfg = cfg_for(FeedforwardModel::Continuum, false);
        let (kp, kd) = (cfg.kp, cfg.kd);
        let mut r = reference(&cfg);
        r.compute(&Helix, &a0, &z, &z).unwrap();
        let pd: Vec<f64> = (0..6 * N).map(|k| kp * e[k] + kd * ed[k]).collect();
        let mut ctl = SpatialController::new(cfg).unwrap();
        let mut out = vec![0.0; 6 * N];
        let info = ctl.update(&sp, &lengths, &rates, &mut out).unwrap();
        assert!(max_dev(&out, &pd) < 1e-9, "PD alone");
        assert!((info.length_error_max - max_abs(&e)).abs() < 1e-15);
        let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
        assert!((info.length_error_rms - rms).abs() < 1e-15);
        ctl.set_gains(kp, kd, true, FeedforwardModel::Continuum);
        ctl.update(&sp, &lengths, &rates, &mut out).unwrap();
        let both: Vec<f64> = pd
            .iter()
            .zip(r.member_forces())
            .map(|(p, f)| p + f)
            .collect();
        assert!(max_dev(&out, &both) < 1e-9, "feed-forward + PD");
        // a negative gain is ignored
        ctl.set_gains(-1.0, kd, true, FeedforwardModel::Continuum);
        assert_eq!(ctl.config().kp, kp);
        // 10 m errors: |kp e| = 2e4 N > 1e4 N
        let far: Vec<f64> = (0..6 * N)
            .map(|k| ld[k] - if k % 2 == 0 { 10.0 } else { -10.0 })
            .collect();
        let still = vec![0.0; 6 * N];
        ctl.update(&sp, &far, &still, &mut out).unwrap();
        for (k, f) in out.iter().enumerate() {
            let want = if k % 2 == 0 { 1e4 } else { -1e4 };
            assert_eq!(*f, want, "leg {k} saturated");
        }
        // wrong sizes are refused
        let short = vec![0.0; 6 * N - 1];
        assert!(matches!(
            ctl.update(&sp, &short, &rates, &mut out),
            Err(SpatialControlError::Size { what: "length", got, want }) if got == 6 * N - 1 && want == 6 * N
        ));
    }

    /// Planar reduction: in x–y plane motion (ω about z) under in-plane gravity the robot is symmetric under the
    /// mirror z → −z, which maps leg 0 ↔ 1, 2 ↔ 5, 3 ↔ 4 (checked on the joint angles): mirrored legs have equal
    /// desired lengths, rates and feed-forward, and the cut wrenches are planar — for both parametrizations and
    /// every model.
    #[test]
    fn planar_motion_loads_mirrored_legs_equally() {
        let st = stewart();
        let pairs = [(0usize, 1usize), (2, 5), (3, 4)];
        for (k, m) in pairs {
            let ((pk, qk), (pm, qm)) = (st.angles(k), st.angles(m));
            for (x, y) in [(pk, pm), (qk, qm)] {
                assert!((x.cos() - y.cos()).abs() < 1e-14 && (x.sin() + y.sin()).abs() < 1e-14);
            }
        }
        let (a, ad, add) = (
            Vector4::new(0.0, 0.0, 1.3, 0.1),
            Vector4::new(0.0, 0.0, 0.7, 0.05),
            Vector4::new(0.0, 0.0, -0.4, 0.2),
        );
        let lengths = helix_legs(&a);
        let rates = vec![0.0; 6 * N];
        for sp in [
            SpatialSetpoint::helix(&a, &ad, &add),
            SpatialSetpoint::modal(&as_modal(&a), &as_modal(&ad), &as_modal(&add)),
        ] {
            for model in [
                FeedforwardModel::Continuum,
                FeedforwardModel::NewtonEuler,
                FeedforwardModel::Quadrature,
            ] {
                let mut ctl = SpatialController::new(cfg_for(model, true)).unwrap();
                let mut out = vec![0.0; 6 * N];
                ctl.update(&sp, &lengths, &rates, &mut out).unwrap();
                let ff = ctl.feedforward_forces();
                let scale = max_abs(ff);
                let (l, r) = (ctl.desired_lengths(), ctl.desired_rates());
                assert!(max_abs(r) > 1e-2, "moving");
                for i in 0..N {
                    for (k, m) in pairs {
                        let (p, q) = (6 * i + k, 6 * i + m);
                        let what = format!("code {} {model:?} legs {p}/{q}", sp.code);
                        assert!((l[p] - l[q]).abs() < 1e-14, "{what}: length");
                        assert!((r[p] - r[q]).abs() < 1e-13, "{what}: rate");
                        assert!((ff[p] - ff[q]).abs() < 1e-9 * scale, "{what}: force");
                        assert!((out[p] - out[q]).abs() < 1e-9 * scale, "{what}: command");
                    }
                }
                for c in ctl.wrenches() {
                    assert!(c.force.z.abs() < 1e-10 * scale, "F_z");
                    assert!(
                        c.moment.x.abs().max(c.moment.y.abs()) < 1e-10 * scale,
                        "M_x, M_y"
                    );
                }
            }
        }
    }

    /// The helix written as modal coefficients (constant modes) gives the same desired legs, wrenches and
    /// command through the other code path of every model (closed form vs quadrature of the Magnus backbone,
    /// library plate chain vs this module's, 4- vs 8-coefficient quadrature).
    #[test]
    fn modal_helix_equals_helix() {
        let (a, ad, add) = motion();
        let ld = helix_legs(&a);
        let lengths: Vec<f64> = (0..6 * N).map(|k| ld[k] - delta(k).0).collect();
        let rates: Vec<f64> = (0..6 * N).map(|k| delta(k).1).collect();
        let helix = SpatialSetpoint::helix(&a, &ad, &add);
        let modal = SpatialSetpoint::modal(&as_modal(&a), &as_modal(&ad), &as_modal(&add));
        for model in [
            FeedforwardModel::Continuum,
            FeedforwardModel::NewtonEuler,
            FeedforwardModel::Quadrature,
        ] {
            let mut ctl = SpatialController::new(cfg_for(model, true)).unwrap();
            let mut run = |sp: &SpatialSetpoint| {
                let mut out = vec![0.0; 6 * N];
                ctl.update(sp, &lengths, &rates, &mut out).unwrap();
                let w: Vec<f64> = ctl
                    .wrenches()
                    .iter()
                    .flat_map(|c| {
                        c.force
                            .iter()
                            .chain(c.moment.iter())
                            .copied()
                            .collect::<Vec<_>>()
                    })
                    .collect();
                (
                    out,
                    ctl.desired_lengths().to_vec(),
                    ctl.desired_rates().to_vec(),
                    w,
                )
            };
            let (oh, lh, rh, wh) = run(&helix);
            let (om, lm, rm, wm) = run(&modal);
            let scale = max_abs(&oh);
            assert!(max_dev(&lh, &lm) < 1e-13, "{model:?}: lengths");
            assert!(max_dev(&rh, &rm) < 1e-12, "{model:?}: rates");
            assert!(
                max_dev(&wh, &wm) < 1e-9 * max_abs(&wh),
                "{model:?}: wrenches"
            );
            assert!(max_dev(&oh, &om) < 1e-9 * scale, "{model:?}: command");
        }
    }

    /// The loop's modes: WAITING without state or setpoint (nothing written), ACTIVE, HOLD on a stale setpoint (PD
    /// toward the held pose with zero desired rates + its static load), SAFE on stale legs (the static load),
    /// DISABLED, the invalid-command zero, and refusals holding the static load of the last good setpoint (zero
    /// before any).
    #[test]
    fn loop_modes() {
        let cfg = cfg_for(FeedforwardModel::Continuum, true);
        let (kp, kd) = (cfg.kp, cfg.kd);
        let (a, ad, add) = motion();
        let z = HelixCoeffs::zeros();
        let mut r = reference(&cfg);
        r.compute(&Helix, &a, &z, &z).unwrap();
        let static_a = r.member_forces().to_vec();
        assert!(max_abs(&static_a) > 1.0);
        let sp = SpatialSetpoint::helix(&a, &ad, &add);
        let mut lp = SpatialLoop::new(cfg).unwrap();
        let mut out = SpatialLoopOutput::new(N);
        let mut input = SpatialLoopInput::new(N);
        out.forces.fill(7.0);
        let untouched = |o: &SpatialLoopOutput| o.forces.iter().all(|f| *f == 7.0);
        assert_eq!(
            lp.update(0.0, 1e-3, &input, &mut out),
            SpatialLoopMode::Waiting
        );
        input.setpoint = Some(sp);
        input.setpoint_fresh = true;
        assert_eq!(
            lp.update(0.0, 1e-3, &input, &mut out),
            SpatialLoopMode::Waiting
        );
        assert_eq!(
            lp.safe(None, &mut out, SafeReason::Stale),
            SpatialLoopMode::Waiting
        );
        input.have_state = true;
        input.setpoint = None;
        assert_eq!(
            lp.update(0.0, 1e-3, &input, &mut out),
            SpatialLoopMode::Waiting
        );
        assert!(untouched(&out), "no command while waiting");
        // measured legs off the setpoint pose
        let ld = helix_legs(&a);
        for (k, l) in ld.iter().enumerate() {
            input.lengths[k] = l - delta(k).0;
            input.rates[k] = delta(k).1;
        }
        input.setpoint = Some(sp);
        // entering control: the hand-over starts at the measured legs (no length error on its first cycle) ...
        assert_eq!(
            lp.update(0.0, 1.0, &input, &mut out),
            SpatialLoopMode::Active
        );
        assert!(out.refused.is_none());
        assert!(
            out.info.length_error_max < 1e-15,
            "{}",
            out.info.length_error_max
        );
        // ... and is over after SPATIAL_BLEND_TIME (the previous call advanced it by 1 s): the setpoint's legs
        assert_eq!(
            lp.update(0.0, 1e-3, &input, &mut out),
            SpatialLoopMode::Active
        );
        assert!((out.info.length_error_max - 1e-3).abs() < 2e-4);
        // stale setpoint: hold its pose still
        input.setpoint_fresh = false;
        assert_eq!(
            lp.update(0.0, 1e-3, &input, &mut out),
            SpatialLoopMode::Hold
        );
        let hold: Vec<f64> = (0..6 * N)
            .map(|k| static_a[k] + kp * delta(k).0 + kd * (0.0 - delta(k).1))
            .collect();
        assert!(max_dev(&out.forces, &hold) < 1e-9 * max_abs(&hold), "hold");
        assert!(lp.desired_rates().iter().all(|r| *r == 0.0));
        // stale legs, disabled, invalid
        assert_eq!(
            lp.safe(Some(&input), &mut out, SafeReason::Stale),
            SpatialLoopMode::Safe
        );
        assert!(
            max_dev(&out.forces, &static_a) < 1e-9 * max_abs(&static_a),
            "static load"
        );
        out.forces.fill(7.0);
        assert_eq!(
            lp.safe(Some(&input), &mut out, SafeReason::Disabled),
            SpatialLoopMode::Disabled
        );
        assert!(
            max_dev(&out.forces, &static_a) < 1e-9 * max_abs(&static_a),
            "disabled"
        );
        assert_eq!(
            lp.safe(Some(&input), &mut out, SafeReason::Invalid),
            SpatialLoopMode::Safe
        );
        assert!(out.forces.iter().all(|f| *f == 0.0));
        assert_eq!(lp.limits(), (-1e4, 1e4));

        // refusals: a fresh loop has nothing to hold
        let mut lp = SpatialLoop::new(cfg).unwrap();
        input.setpoint_fresh = true;
        let mut bad = a;
        bad[0] = f64::NAN;
        input.setpoint = Some(SpatialSetpoint::helix(&bad, &ad, &add));
        out.forces.fill(7.0);
        assert_eq!(
            lp.update(0.0, 1e-3, &input, &mut out),
            SpatialLoopMode::Safe
        );
        assert!(matches!(out.refused, Some(SpatialControlError::Model(_))));
        assert!(
            out.forces.iter().all(|f| *f == 0.0),
            "zero before any good setpoint"
        );
        // a good one, then refusals hold its static load
        input.setpoint = Some(sp);
        assert_eq!(
            lp.update(0.0, 1e-3, &input, &mut out),
            SpatialLoopMode::Active
        );
        let mut folded = a;
        folded[3] = -1.5; // l = 1 + ε < 0
        let mut nan_rate = ad;
        nan_rate[2] = f64::INFINITY;
        let mut bad_modal = as_modal(&a);
        bad_modal[6] = -2.0;
        let refusals = [
            SpatialSetpoint::helix(&folded, &ad, &add),
            SpatialSetpoint::helix(&bad, &ad, &add),
            SpatialSetpoint {
                code: 9,
                jet: sp.jet,
            },
            SpatialSetpoint::modal(&bad_modal, &as_modal(&ad), &as_modal(&add)),
        ];
        for (j, bad) in refusals.iter().enumerate() {
            input.setpoint = Some(*bad);
            for stale_setpoint in [false, true] {
                input.setpoint_fresh = !stale_setpoint;
                out.forces.fill(7.0);
                assert_eq!(
                    lp.update(0.0, 1e-3, &input, &mut out),
                    SpatialLoopMode::Safe,
                    "refusal {j}"
                );
                assert!(out.refused.is_some());
                assert!(
                    max_dev(&out.forces, &static_a) < 1e-9 * max_abs(&static_a),
                    "refusal {j}: the last good static load"
                );
            }
            out.forces.fill(7.0);
            assert_eq!(
                lp.safe(Some(&input), &mut out, SafeReason::Stale),
                SpatialLoopMode::Safe
            );
            assert!(out.refused.is_some());
            assert!(max_dev(&out.forces, &static_a) < 1e-9 * max_abs(&static_a));
        }
        input.setpoint = Some(refusals[0]);
        lp.update(0.0, 1e-3, &input, &mut out);
        assert!(matches!(
            out.refused,
            Some(SpatialControlError::Model(DynamicsError::Backbone(
                BackboneError::NonPositiveExtension { .. }
            )))
        ));
        input.setpoint = Some(refusals[2]);
        lp.update(0.0, 1e-3, &input, &mut out);
        assert_eq!(
            out.refused,
            Some(SpatialControlError::UnknownParam { code: 9 })
        );
        assert_eq!(lp.last_good(), Some(sp));
        // a non-finite rate is refused while the setpoint is fresh; held still (stale setpoint), its pose is good
        input.setpoint = Some(SpatialSetpoint::helix(&a, &nan_rate, &add));
        input.setpoint_fresh = true;
        assert_eq!(
            lp.update(0.0, 1e-3, &input, &mut out),
            SpatialLoopMode::Safe
        );
        assert!(matches!(
            out.refused,
            Some(SpatialControlError::Model(DynamicsError::Range {
                field: "rates",
                ..
            }))
        ));
        assert!(max_dev(&out.forces, &static_a) < 1e-9 * max_abs(&static_a));
        input.setpoint_fresh = false;
        // (back in control after SAFE: a new hand-over, passed over by a long first period)
        assert_eq!(lp.update(0.0, 1.0, &input, &mut out), SpatialLoopMode::Hold);
        assert_eq!(
            lp.update(0.0, 1e-3, &input, &mut out),
            SpatialLoopMode::Hold
        );
        assert!(max_dev(&out.forces, &hold) < 1e-9 * max_abs(&hold), "hold");
    }

    /// The hand-over's legs and rates are the quintic blend's (static setpoint, PD only).
    #[test]
    fn the_hand_over_blends_from_the_measured_legs_with_exact_rates() {
        // l_b(t) = l0 + w(t/T)(l_d − l0) for a static setpoint: at t = T/2, w = 1/2 and ẇ = 1.875/T
        let a = HelixCoeffs::new(0.1, -0.3, 0.5, 0.02);
        let z = HelixCoeffs::zeros();
        let sp = SpatialSetpoint::helix(&a, &z, &z);
        let mut c = SpatialController::new(cfg_for(FeedforwardModel::Continuum, false)).unwrap();
        c.evaluate(&sp).unwrap();
        let ld = c.desired_lengths().to_vec();
        let l0: Vec<f64> = ld.iter().map(|l| l - 2e-3).collect();
        c.start_blend(&l0, 0.5);
        c.advance_blend(0.25);
        let (kp, kd) = (c.config().kp, c.config().kd);
        let mut out = vec![0.0; ld.len()];
        let r = vec![0.0; ld.len()];
        c.update(&sp, &l0, &r, &mut out).unwrap();
        for f in &out {
            let want = kp * 0.5 * 2e-3 + kd * (1.875 / 0.5) * 2e-3;
            assert!((f - want).abs() < 1e-9 * want.abs(), "{f} vs {want}");
        }
        c.advance_blend(0.25);
        assert!(!c.blending());
        c.update(&sp, &l0, &r, &mut out).unwrap();
        for f in &out {
            assert!((f - kp * 2e-3).abs() < 1e-9);
        }
    }

    /// Every bad configuration value is refused with its field name.
    #[test]
    fn config_errors_name_the_field() {
        let good = cfg_for(FeedforwardModel::Continuum, true);
        let field = |c: SpatialControllerConfig| match SpatialController::new(c) {
            Err(SpatialControlError::Config { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            field(SpatialControllerConfig { modules: 0, ..good }),
            "modules"
        );
        assert_eq!(
            field(SpatialControllerConfig {
                plate_mass: -1.0,
                ..good
            }),
            "plate_mass"
        );
        assert_eq!(
            field(SpatialControllerConfig {
                payload_mass: f64::NAN,
                ..good
            }),
            "payload_mass"
        );
        assert_eq!(
            field(SpatialControllerConfig {
                gravity: Vec3::new(0.0, f64::INFINITY, 0.0),
                ..good
            }),
            "gravity.y"
        );
        assert_eq!(field(SpatialControllerConfig { kp: -1.0, ..good }), "kp");
        assert_eq!(field(SpatialControllerConfig { kd: -1.0, ..good }), "kd");
        assert_eq!(
            field(SpatialControllerConfig {
                force_limit: 0.0,
                ..good
            }),
            "force_limit"
        );
        assert_eq!(
            field(SpatialControllerConfig {
                stewart: StewartConfig {
                    top_half_angle: 1.2,
                    ..stewart()
                },
                ..good
            }),
            "stewart.top_half_angle"
        );
        let e = SpatialController::new(SpatialControllerConfig { kp: -3.0, ..good }).unwrap_err();
        assert_eq!(
            e.to_string(),
            "kp = -3 is outside the allowed range >= 0 N/m"
        );
        assert_eq!(spatial_coeff_count(SPATIAL_PARAM_HELIX), Some(4));
        assert_eq!(spatial_coeff_count(SPATIAL_PARAM_MODAL), Some(8));
        assert_eq!(spatial_coeff_count(2), None);
    }
}
