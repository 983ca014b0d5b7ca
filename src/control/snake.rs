//! Projected continuum torques for the planar truss snake (paper 000 §3-4): per cycle, the loads each module cut
//! must carry for the backbone setpoint (mass smeared along the backbone, Eq 27-30, 42-47) projected onto the three
//! legs of the module (Eq 31), as a feed-forward, plus PD on leg length and rate errors:
//!
//! f_k = f_ff,k + kp (l_d,k − l_k) + kd (l̇_d,k − l̇_k)   (N, positive in compression, DESIGN.md numbering),
//!
//! with the desired lengths l_d and rates l̇_d from the same module-boundary jets the dynamics evaluated (legs between
//! the face vertices A = x + (w/2)n, B = x − (w/2)n of consecutive boundaries; l̇ = e·(v_distal − v_proximal),
//! vertex velocity ẋ ∓ (w/2)θ̇ t). A leg shorter than desired is pushed (compression positive).
//!
//! The feed-forward model is selectable: the continuum closed form (`arc`, uniform density), the continuum by
//! quadrature (any parametrization), or the Newton–Euler sweep of the lumped plates (exact for a plant whose
//! plates sit at the module boundaries — the reference the continuum approximates). Feed-forward can be switched
//! off for the comparison of the paper (PD alone, same gains). Nothing here allocates after `new`.

use crate::model::backbone::trajectory::{SetpointJet, Shape};
use crate::model::backbone::{FrameJet, Vec2};
use crate::model::dynamics::truss::CutStatus;
use crate::model::dynamics::{
    CutWrench, DynamicsConfig, DynamicsError, MassModel, Payload, PlanarDynamics, TrussConfig,
};
use nalgebra::{SVector, Vector1};

/// Which model computes the feed-forward.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FeedforwardModel {
    /// Continuum: closed form for `arc` with uniform density, quadrature otherwise.
    Continuum,
    /// Continuum by quadrature for every parametrization.
    Quadrature,
    /// Newton–Euler sweep of the lumped plates at the module boundaries (the reference).
    NewtonEuler,
}

impl FeedforwardModel {
    /// `continuum`, `quadrature`, `newton_euler`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "continuum" => Some(Self::Continuum),
            "quadrature" => Some(Self::Quadrature),
            "newton_euler" => Some(Self::NewtonEuler),
            _ => None,
        }
    }
}

/// Configuration of [`SnakeController`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SnakeControllerConfig {
    /// Modules n.
    pub modules: usize,
    /// Face width w (m).
    pub width: f64,
    /// Mass of each moving plate (kg), at the module boundaries s = i/n, i = 1..n: density ρ = n·m per unit s.
    pub plate_mass: f64,
    /// Rotational inertia of each plate about its centre (kg·m²): j = n·I per unit s.
    pub plate_inertia: f64,
    /// Tip payload.
    pub payload: Payload,
    /// Gravity (m/s²), base frame.
    pub gravity: Vec2,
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
    /// Threads for the per-cut work (1 = serial).
    pub threads: usize,
    /// Time constant τ of the actuators' first-order force lag (s, ≥ 0): the feed-forward is led by
    /// f + τ·ḟ (ḟ by the difference over one control period of the model forces), which the lag turns back
    /// into f; 0 = no lead. Only for a setpoint that advances every control period (in process, lock-step):
    /// over DDS the setpoint arrives asynchronously and the difference would turn arrival jitter into force
    /// spikes amplified by τ/period — the node's default is 0.
    pub actuator_lag: f64,
    /// Control period (s, > 0), for the lead.
    pub period: f64,
}

/// Why the controller refused a cycle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SnakeControlError {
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
    #[error("{what} has {got} entries, expected 3n = {want}")]
    Size {
        /// Which buffer.
        what: &'static str,
        /// Entries given.
        got: usize,
        /// 3n.
        want: usize,
    },
    /// The dynamics refused the setpoint.
    #[error("dynamics: {0}")]
    Dynamics(#[from] DynamicsError),
}

/// What one update produced besides the commands.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SnakeUpdate {
    /// RMS of l_d − l over the legs (m).
    pub length_error_rms: f64,
    /// max |l_d − l| (m).
    pub length_error_max: f64,
    /// Cuts whose truss was singular (damped solution).
    pub singular_cuts: u32,
    /// Cuts with a saturated member force.
    pub saturated_cuts: u32,
}

/// The controller: the dynamics workspace plus the desired-leg buffers, sized once.
pub struct SnakeController {
    cfg: SnakeControllerConfig,
    dynamics: PlanarDynamics,
    desired: Vec<f64>,
    desired_rate: Vec<f64>,
    ff_prev: Vec<f64>,
    have_prev: bool,
}

impl std::fmt::Debug for SnakeController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SnakeController")
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

fn check(
    field: &'static str,
    v: f64,
    ok: bool,
    allowed: &'static str,
) -> Result<(), SnakeControlError> {
    if ok && v.is_finite() {
        Ok(())
    } else {
        Err(SnakeControlError::Config {
            field,
            value: v,
            allowed,
        })
    }
}

/// Leg lengths and rates of the module between boundary jets `p` (proximal) and `d` (distal), DESIGN.md order.
#[inline]
pub fn module_leg_jets(p: &FrameJet, d: &FrameJet, w: f64) -> ([f64; 3], [f64; 3]) {
    let vert = |f: &FrameJet, sign: f64| {
        let (sn, cs) = f.theta.v.sin_cos();
        let n = Vec2::new(-sn, cs);
        let t = Vec2::new(cs, sn);
        (
            f.position + n * (sign * 0.5 * w),
            f.velocity - t * (sign * 0.5 * w * f.theta.d),
        )
    };
    let (a0, b0, a1, b1) = (vert(p, 1.0), vert(p, -1.0), vert(d, 1.0), vert(d, -1.0));
    let leg = |from: (Vec2, Vec2), to: (Vec2, Vec2)| {
        let r = to.0 - from.0;
        let l = r.norm();
        // a zero-length leg (a degenerate setpoint) has no direction: rate 0 instead of 0/0
        let rate = if l > 0.0 {
            r.dot(&(to.1 - from.1)) / l
        } else {
            0.0
        };
        (l, rate)
    };
    let (l1, r1) = leg(a0, a1);
    let (l2, r2) = leg(b0, b1);
    let (l3, r3) = leg(b0, a1);
    ([l1, l2, l3], [r1, r2, r3])
}

impl SnakeController {
    /// Validates the configuration and sizes every buffer (and the worker pool when threads > 1).
    pub fn new(cfg: SnakeControllerConfig) -> Result<Self, SnakeControlError> {
        let n = cfg.modules;
        check(
            "modules",
            n as f64,
            (1..=100_000).contains(&n),
            "1..=100000",
        )?;
        check("width", cfg.width, cfg.width > 0.0, "> 0 m")?;
        check(
            "plate_mass",
            cfg.plate_mass,
            cfg.plate_mass >= 0.0,
            ">= 0 kg",
        )?;
        check(
            "plate_inertia",
            cfg.plate_inertia,
            cfg.plate_inertia >= 0.0,
            ">= 0 kg·m²",
        )?;
        check("kp", cfg.kp, cfg.kp >= 0.0, ">= 0 N/m")?;
        check("kd", cfg.kd, cfg.kd >= 0.0, ">= 0 N·s/m")?;
        check(
            "force_limit",
            cfg.force_limit,
            cfg.force_limit > 0.0,
            "> 0 N",
        )?;
        check(
            "actuator_lag",
            cfg.actuator_lag,
            cfg.actuator_lag >= 0.0,
            ">= 0 s",
        )?;
        check("period", cfg.period, cfg.period > 0.0, "> 0 s")?;
        let mut mass = MassModel::uniform(n as f64 * cfg.plate_mass, cfg.gravity)?;
        mass.rotary_inertia = n as f64 * cfg.plate_inertia;
        mass.payload = cfg.payload;
        let mut dc = DynamicsConfig::new(n, mass);
        dc.truss = TrussConfig {
            width: cfg.width,
            force_limit: cfg.force_limit,
            ..TrussConfig::default()
        };
        dc.threads = cfg.threads;
        Ok(Self {
            cfg,
            dynamics: PlanarDynamics::new(dc)?,
            desired: vec![0.0; 3 * n],
            desired_rate: vec![0.0; 3 * n],
            ff_prev: vec![0.0; 3 * n],
            have_prev: false,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SnakeControllerConfig {
        &self.cfg
    }

    /// Switches the feed-forward, its model and the PD gains at run time (sizes, masses fixed).
    pub fn set_gains(&mut self, kp: f64, kd: f64, feedforward: bool, model: FeedforwardModel) {
        if feedforward != self.cfg.feedforward || model != self.cfg.model {
            // the feed-forward steps: no lead across the step
            self.have_prev = false;
        }
        if kp.is_finite() && kp >= 0.0 && kd.is_finite() && kd >= 0.0 {
            self.cfg.kp = kp;
            self.cfg.kd = kd;
        }
        self.cfg.feedforward = feedforward;
        self.cfg.model = model;
    }

    /// Cut wrenches of the last evaluation (cut i at index i).
    pub fn wrenches(&self) -> &[CutWrench] {
        self.dynamics.wrenches()
    }

    /// Member forces of the model (the feed-forward) of the last evaluation, 3n.
    pub fn feedforward_forces(&self) -> &[f64] {
        self.dynamics.member_forces()
    }

    /// Per-cut conditioning flags of the last evaluation.
    pub fn cut_status(&self) -> &[CutStatus] {
        self.dynamics.status()
    }

    /// Desired leg lengths (m) of the last evaluation, 3n.
    pub fn desired_lengths(&self) -> &[f64] {
        &self.desired
    }

    /// Desired leg rates (m/s) of the last evaluation, 3n.
    pub fn desired_rates(&self) -> &[f64] {
        &self.desired_rate
    }

    /// Evaluates the model for `sp` (wrenches, member forces, module jets) and the desired legs.
    pub fn evaluate(&mut self, shape: &Shape, sp: &SetpointJet) -> Result<(), SnakeControlError> {
        let m = self.cfg.model;
        let d = &mut self.dynamics;
        let v2 = |c: &[f64; 2]| SVector::<f64, 2>::new(c[0], c[1]);
        let (a, ad, add) = (v2(&sp.a), v2(&sp.ad), v2(&sp.add));
        match shape {
            Shape::Arc(arc) => match m {
                FeedforwardModel::Continuum
                    if d.config().mass.density.uniform_value().is_some() =>
                {
                    d.compute_arc(arc, &a, &ad, &add)?;
                }
                FeedforwardModel::NewtonEuler => {
                    d.compute_newton_euler(arc, &a, &ad, &add)?;
                }
                _ => {
                    d.compute(arc, &a, &ad, &add)?;
                }
            },
            Shape::Bessel(b) => match m {
                FeedforwardModel::NewtonEuler => {
                    d.compute_newton_euler(b, &a, &ad, &add)?;
                }
                _ => {
                    d.compute(b, &a, &ad, &add)?;
                }
            },
            Shape::Slither(s) => {
                let (a, ad, add) = (
                    Vector1::new(sp.a[0]),
                    Vector1::new(sp.ad[0]),
                    Vector1::new(sp.add[0]),
                );
                match m {
                    FeedforwardModel::NewtonEuler => {
                        d.compute_newton_euler(s, &a, &ad, &add)?;
                    }
                    _ => {
                        d.compute(s, &a, &ad, &add)?;
                    }
                }
            }
        }
        let rates = d.module_rates();
        let w = self.cfg.width;
        for (i, pair) in rates.windows(2).enumerate() {
            let (l, r) = module_leg_jets(&pair[0], &pair[1], w);
            self.desired[3 * i..3 * i + 3].copy_from_slice(&l);
            self.desired_rate[3 * i..3 * i + 3].copy_from_slice(&r);
        }
        Ok(())
    }

    /// One control cycle: model for `sp`, then f = f_ff (if on) + kp (l_d − l) + kd (l̇_d − l̇), clamped to
    /// ±force_limit, into `out` (3n).
    pub fn update(
        &mut self,
        shape: &Shape,
        sp: &SetpointJet,
        length: &[f64],
        rate: &[f64],
        out: &mut [f64],
    ) -> Result<SnakeUpdate, SnakeControlError> {
        let m = 3 * self.cfg.modules;
        for (what, got) in [
            ("length", length.len()),
            ("rate", rate.len()),
            ("out", out.len()),
        ] {
            if got != m {
                return Err(SnakeControlError::Size { what, got, want: m });
            }
        }
        if let Err(e) = self.evaluate(shape, sp) {
            self.have_prev = false;
            return Err(e);
        }
        let (kp, kd, lim) = (self.cfg.kp, self.cfg.kd, self.cfg.force_limit);
        let ff_on = if self.cfg.feedforward { 1.0 } else { 0.0 };
        let lead = if self.have_prev {
            self.cfg.actuator_lag / self.cfg.period
        } else {
            0.0
        };
        let ff = self.dynamics.member_forces();
        let (mut sq, mut mx) = (0.0f64, 0.0f64);
        for k in 0..m {
            let e = self.desired[k] - length[k];
            let ed = self.desired_rate[k] - rate[k];
            sq += e * e;
            mx = mx.max(e.abs());
            let f = ff[k] + lead * (ff[k] - self.ff_prev[k]);
            self.ff_prev[k] = ff[k];
            out[k] = (ff_on * f + kp * e + kd * ed).clamp(-lim, lim);
        }
        self.have_prev = true;
        let st = self.dynamics.status();
        Ok(SnakeUpdate {
            length_error_rms: (sq / m as f64).sqrt(),
            length_error_max: mx,
            singular_cuts: st.iter().filter(|s| s.singular).count() as u32,
            saturated_cuts: st.iter().filter(|s| s.saturated).count() as u32,
        })
    }

    /// The safe command: the static load of the setpoint `sp` held still (rates and accelerations zero) — gravity
    /// compensation at the last valid pose, no feedback (used when the leg states are stale). Into `out` (3n).
    pub fn safe_command(
        &mut self,
        shape: &Shape,
        sp: &SetpointJet,
        out: &mut [f64],
    ) -> Result<(), SnakeControlError> {
        let still = SetpointJet {
            a: sp.a,
            ..SetpointJet::default()
        };
        self.evaluate(shape, &still)?;
        self.have_prev = false;
        let lim = self.cfg.force_limit;
        for (o, f) in out.iter_mut().zip(self.dynamics.member_forces()) {
            *o = f.clamp(-lim, lim);
        }
        Ok(())
    }
}

/// What the snake loop did in a period (`ModuleWrenches.mode`: WAITING 0, ACTIVE 1, HOLD 2, SAFE 3,
/// DISABLED 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SnakeLoopMode {
    /// No setpoint, shape or leg state yet: no command is sent (the hardware keeps its brake).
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

/// A validated backbone setpoint: its parametrization code (`param_code`) and coefficient jet.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SnakeSetpoint {
    /// `param_code::ARC`, `BESSEL` or `TUNNEL`.
    pub code: u8,
    /// Coefficients with their exact rates and accelerations.
    pub jet: SetpointJet,
}

/// Everything the snake loop reads in one period (buffers sized 3n once, filled in place).
#[derive(Debug, Clone, Default)]
pub struct SnakeLoopInput {
    /// Measured leg lengths (m), DESIGN.md order.
    pub lengths: Vec<f64>,
    /// Measured leg rates (m/s).
    pub rates: Vec<f64>,
    /// A leg state has arrived (ever).
    pub have_state: bool,
    /// The latest setpoint, if any arrived.
    pub setpoint: Option<SnakeSetpoint>,
    /// It is fresh (age ≤ `setpoint_timeout`); a stale one is held still.
    pub setpoint_fresh: bool,
}

/// What the snake loop writes in one period.
#[derive(Debug, Clone, Default)]
pub struct SnakeLoopOutput {
    /// Commanded leg forces (N, 3n), positive in compression.
    pub forces: Vec<f64>,
    /// Tracking figures of the period (zero when no law ran).
    pub info: SnakeUpdate,
    /// Why the model refused the setpoint this period (the command is then the hold of the last good one).
    pub refused: Option<SnakeControlError>,
}

impl SnakeLoopOutput {
    /// Sized for `modules`.
    pub fn new(modules: usize) -> Self {
        SnakeLoopOutput {
            forces: vec![0.0; 3 * modules],
            ..Default::default()
        }
    }
}

/// The snake's whole period, pure (paper 000 §3-4): the shape of the setpoint's parametrization, the guard's
/// decision carried out (ACTIVE, HOLD when the setpoint is stale, the static load of the last setpoint pose when
/// the legs are stale), and never the previous command after a refusal: the static load of the last setpoint
/// that evaluated, else zero force.
pub struct SnakeLoop {
    ctl: SnakeController,
    shape: Option<(u8, u64, Shape)>,
    last_good: Option<SnakeSetpoint>,
}

impl SnakeLoop {
    /// Sizes every buffer for `cfg.modules`.
    pub fn new(cfg: SnakeControllerConfig) -> Result<Self, SnakeControlError> {
        Ok(SnakeLoop {
            ctl: SnakeController::new(cfg)?,
            shape: None,
            last_good: None,
        })
    }
    /// The controller (model forces, wrenches, desired legs of the last evaluation).
    pub fn controller(&self) -> &SnakeController {
        &self.ctl
    }
    /// The controller, for gains.
    pub fn controller_mut(&mut self) -> &mut SnakeController {
        &mut self.ctl
    }
    /// The shape in use: (parametrization code, version).
    pub fn shape_key(&self) -> Option<(u8, u64)> {
        self.shape.as_ref().map(|(c, v, _)| (*c, *v))
    }
    /// Installs the shape of parametrization `code` (version `version`: a new tunnel geometry is a new version).
    pub fn set_shape(&mut self, code: u8, version: u64, shape: Shape) {
        self.shape = Some((code, version, shape));
    }

    fn hold_last_good(&mut self, code: u8, out: &mut [f64]) {
        let held = match (&self.shape, self.last_good) {
            (Some((_, _, sh)), Some(g)) if g.code == code => {
                self.ctl.safe_command(sh, &g.jet, out).is_ok()
            }
            _ => false,
        };
        if !held {
            out.fill(0.0);
        }
    }

    fn run(
        &mut self,
        input: &SnakeLoopInput,
        out: &mut SnakeLoopOutput,
        law: Option<SnakeLoopMode>,
    ) -> SnakeLoopMode {
        out.info = SnakeUpdate::default();
        out.refused = None;
        let (Some(sp), true) = (input.setpoint, input.have_state) else {
            return SnakeLoopMode::Waiting;
        };
        let Some((code, _, sh)) = &self.shape else {
            return SnakeLoopMode::Waiting;
        };
        if *code != sp.code {
            // the shape of this setpoint's parametrization is not built yet
            let c = sp.code;
            self.hold_last_good(c, &mut out.forces);
            return SnakeLoopMode::Safe;
        }
        let r = match law {
            Some(m) => {
                let jet = if m == SnakeLoopMode::Hold {
                    SetpointJet {
                        a: sp.jet.a,
                        ..SetpointJet::default()
                    }
                } else {
                    sp.jet
                };
                self.ctl
                    .update(sh, &jet, &input.lengths, &input.rates, &mut out.forces)
                    .map(|i| {
                        out.info = i;
                        m
                    })
            }
            None => self
                .ctl
                .safe_command(sh, &sp.jet, &mut out.forces)
                .map(|()| SnakeLoopMode::Safe),
        };
        match r {
            Ok(m) => {
                self.last_good = Some(sp);
                m
            }
            Err(e) => {
                out.refused = Some(e);
                self.hold_last_good(sp.code, &mut out.forces);
                SnakeLoopMode::Safe
            }
        }
    }
}

impl crate::control::Controller for SnakeLoop {
    type Input = SnakeLoopInput;
    type Output = SnakeLoopOutput;
    type Mode = SnakeLoopMode;

    fn update(
        &mut self,
        _t: f64,
        _dt: f64,
        input: &SnakeLoopInput,
        out: &mut SnakeLoopOutput,
    ) -> SnakeLoopMode {
        let law = if input.setpoint_fresh {
            SnakeLoopMode::Active
        } else {
            SnakeLoopMode::Hold
        };
        self.run(input, out, Some(law))
    }

    fn safe(
        &mut self,
        input: Option<&SnakeLoopInput>,
        out: &mut SnakeLoopOutput,
        reason: crate::control::SafeReason,
    ) -> SnakeLoopMode {
        let m = match input {
            Some(i) => self.run(i, out, None),
            None => SnakeLoopMode::Waiting,
        };
        match (m, reason) {
            (SnakeLoopMode::Safe, crate::control::SafeReason::Disabled) => SnakeLoopMode::Disabled,
            (SnakeLoopMode::Safe, crate::control::SafeReason::Invalid) => {
                out.forces.fill(0.0);
                SnakeLoopMode::Safe
            }
            (m, _) => m,
        }
    }

    fn command(out: &mut SnakeLoopOutput) -> &mut [f64] {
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
    use crate::model::backbone::arc::Arc;
    use crate::model::backbone::fit::truss_leg_lengths;
    use crate::model::backbone::PlanarBackbone;
    use nalgebra::{Isometry2, Vector2};

    /// The desired legs from the boundary jets equal the fitted truss of DESIGN.md (computed by `fit`, from the
    /// frames alone), and their rates equal finite differences of those lengths along a coefficient trajectory.
    #[test]
    fn module_leg_jets_are_the_truss_legs_and_their_rates() {
        let arc = Arc::new();
        let n = 7;
        let w = 0.08;
        let a = |t: f64| Vector2::new(0.9 + 0.4 * t, 0.95 - 0.1 * t * t);
        let (t, h) = (0.3, 1e-6);
        let (ad, add) = (Vector2::new(0.4, -0.2 * t), Vector2::new(0.0, -0.2));
        let mut jets = vec![FrameJet::default(); n + 1];
        arc.module_rates(&a(t), &ad, &add, &mut jets).unwrap();
        let legs_at = |tt: f64| {
            let mut f = vec![crate::model::backbone::Frame2::default(); n + 1];
            arc.module_frames(&a(tt), &mut f).unwrap();
            let iso: Vec<Isometry2<f64>> = f.iter().map(|x| x.isometry()).collect();
            let mut l = vec![0.0; 3 * n];
            truss_leg_lengths(&iso, w, &mut l).unwrap();
            l
        };
        let (l0, lm, lp) = (legs_at(t), legs_at(t - h), legs_at(t + h));
        for i in 0..n {
            let (l, r) = module_leg_jets(&jets[i], &jets[i + 1], w);
            for k in 0..3 {
                let j = 3 * i + k;
                assert!((l[k] - l0[j]).abs() < 1e-14, "length of leg {}", j + 1);
                let fd = (lp[j] - lm[j]) / (2.0 * h);
                assert!(
                    (r[k] - fd).abs() < 1e-7,
                    "rate of leg {}: {} vs {fd}",
                    j + 1,
                    r[k]
                );
            }
        }
    }
}
