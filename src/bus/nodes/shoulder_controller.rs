//! Node `shoulder_controller`: computed-torque control of the hydraulic shoulder (paper 004 Eq 16-21,
//! [`ShoulderLoop`]) at the control rate, read → update → write on the loop thread.
//!
//! - subscribes `shoulder/actuator_states` (JointState leg1..leg4: lengths m, rates m/s, forces N) and
//!   `shoulder/setpoint` (ShoulderSetpoint from another node: once one arrives the controller follows it, and
//!   holds its last angles if it goes stale for `setpoint_timeout`);
//! - publishes `shoulder/actuator_commands` (JointState, effort = leg forces N, stamped with the state it
//!   answers), `shoulder/controller_state`, and — while no outside setpoint has been received — its internal
//!   trajectory on `shoulder/setpoint`;
//! - safety through the runner's guard (see [`crate::bus::runner`]): a state older than `state_timeout` or
//!   `enabled = false` gives the safe command (static gravity hold plus preload, no feedback); every command is
//!   finite and within [`force_min`, `force_max`]; the last command written at shutdown is the safe one.

use crate::bus::declared::NamedEnum;
use crate::bus::msgs::{JointState, ShoulderControllerState, ShoulderSetpoint, Time};
use crate::bus::nodes::shoulder_common::{ShoulderInertiaParams, ShoulderModelParams};
use crate::bus::nodes::{shoulder_topics as topics, SHOULDER_LEGS};
use crate::bus::params::ParamError;
use crate::bus::runner::{
    set_text, AnswerStamp, Cycle, ErrorGauge, Io, Latest, Need, NodeLogic, Role,
};
use crate::bus::topic::Pub;
use crate::bus::validate::{self, Fields, JointArrays};
use crate::control::shoulder::{
    SetpointSource, ShoulderControllerConfig, ShoulderLoop, ShoulderLoopConfig, ShoulderLoopInput,
    ShoulderLoopMode, ShoulderLoopOutput, ShoulderMeasurement, ShoulderMode,
    ShoulderSetpoint as Sp,
};
use crate::math::{Vec3, Vec4};
use crate::{declare_params, named_enum, node_modes};
use std::sync::Arc;
use std::time::Duration;

named_enum! {
    /// The control law (`mode` parameter).
    pub enum Law { ComputedTorque = "computed_torque", Pd = "pd" }
}

named_enum! {
    /// Which setpoints the controller follows (`setpoint_source` parameter).
    pub enum SourcePolicy {
        /// An outside setpoint once one appears, the internal trajectory before.
        Auto = "auto",
        /// The internal trajectory only.
        Internal = "internal",
    }
}

declare_params! {
    /// `trajectory.*`.
    pub struct TrajectoryParams {
        time_scale: f64 [0.0, 2.0] = 1.0, "speed of the internal trajectory (1 = default multi-sine; accelerations scale with its square)";
    }
}

fn d() -> ShoulderControllerConfig {
    ShoulderControllerConfig::default()
}

fn force_range(p: &ShoulderControllerParams) -> Result<(), ParamError> {
    if p.force_min < p.force_max {
        Ok(())
    } else {
        Err(ParamError::Check {
            reason: format!(
                "force_min ({} N) must be below force_max ({} N)",
                p.force_min, p.force_max
            ),
        })
    }
}

declare_params! {
    /// Parameters of `shoulder_controller` (besides the runner's `rate_hz`, `enabled`, `state_timeout`, ...).
    pub struct ShoulderControllerParams {
        mode: Law = Law::ComputedTorque, "control law";
        kp: f64 [0.0, 1e6] = d().kp, "position gain kp of M0·Kp = kp·I (paper 004 Eq 42), N·m/rad";
        kv: f64 [0.0, 1e5] = d().kv, "velocity gain kv of M0·Kv = kv·I (paper 004 Eq 42), N·m·s/rad";
        preload: f64 [0.0, 1e5] = d().preload[0], "null-space preload per leg, N (keeps the legs loaded)";
        force_min: f64 [-1e6, 1e6] = d().force_min, "leg force lower limit, N (negative = pull)";
        force_max: f64 [-1e6, 1e6] = d().force_max, "leg force upper limit, N";
        fk_fault_threshold: f64 [0.0, 0.1] = d().fk_fault_threshold, "FK residual flagging an LVDT fault, m";
        setpoint_timeout: f64 [0.001, 10.0] = 0.1, "age of an outside setpoint after which it is held, s";
        setpoint_source: SourcePolicy = SourcePolicy::Auto, "auto: follow an outside setpoint when one appears; internal: ignore outside setpoints";
        recovery_time: f64 [0.0, 10.0] = 0.5, "on (re-)entering active control the setpoint blends from the measured pose into the commanded one over this time, s";
    }
    groups { trajectory: TrajectoryParams, nominal: ShoulderInertiaParams }
    flatten { model: ShoulderModelParams }
    check = force_range;
}

impl ShoulderControllerParams {
    fn config(&self) -> Result<ShoulderLoopConfig, ParamError> {
        Ok(ShoulderLoopConfig {
            controller: ShoulderControllerConfig {
                kp: self.kp,
                kv: self.kv,
                preload: Vec4::repeat(self.preload),
                force_min: self.force_min,
                force_max: self.force_max,
                fk_fault_threshold: self.fk_fault_threshold,
                mode: match self.mode {
                    Law::Pd => ShoulderMode::Pd,
                    Law::ComputedTorque => ShoulderMode::ComputedTorque,
                },
                nominal: self.model.model(&self.nominal)?,
                ..ShoulderControllerConfig::default()
            },
            time_scale: self.trajectory.time_scale,
            recovery_time: self.recovery_time,
        })
    }
}

node_modes!(ShoulderLoopMode {
    Disabled = (0, "disabled", OK, "disabled: safe command"),
    ComputedTorque = (1, "computed_torque", OK, "tracking"),
    Pd = (2, "pd", OK, "tracking"),
    Safe = (3, "safe", WARN, "safe command: actuator states stale or invalid", fault),
});

/// The node (see the module docs).
pub struct ShoulderControllerNode {
    ctl: ShoulderLoop,
    p: ShoulderControllerParams,
    state: Arc<Latest<(JointArrays<4>, Time)>>,
    setpoint: Arc<Latest<Sp>>,
    cmd_pub: Pub<JointState>,
    cs_pub: Pub<ShoulderControllerState>,
    sp_pub: Pub<ShoulderSetpoint>,
    cmd: JointState,
    cs: ShoulderControllerState,
    sp: ShoulderSetpoint,
    input: ShoulderLoopInput,
    out: ShoulderLoopOutput,
    external_seen: bool,
    error: Arc<ErrorGauge>,
    answer: AnswerStamp,
}

/// Largest outside setpoint rate (rad/s) and acceleration (rad/s²) accepted: far beyond what the legs can follow,
/// so only garbage is refused.
const SETPOINT_RATE_MAX: f64 = 100.0;
const SETPOINT_ACCEL_MAX: f64 = 1e4;

/// An outside setpoint, validated: finite, angles inside the workspace ±π/6 (paper 004; the model's limit),
/// rates and accelerations bounded. Anything else is dropped and counted, never followed.
fn setpoint_in(m: &ShoulderSetpoint) -> Result<Sp, String> {
    validate::finite("angles", &m.angles).map_err(|e| e.to_string())?;
    validate::finite("rates", &m.rates).map_err(|e| e.to_string())?;
    validate::finite("accelerations", &m.accelerations).map_err(|e| e.to_string())?;
    let lim = crate::model::shoulder::ANGLE_LIMIT;
    for (what, v, max) in [
        ("angles", &m.angles, lim),
        ("rates", &m.rates, SETPOINT_RATE_MAX),
        ("accelerations", &m.accelerations, SETPOINT_ACCEL_MAX),
    ] {
        if let Some(x) = v.iter().find(|x| x.abs() > max) {
            return Err(format!("`{what}` holds {x}, outside ±{max}"));
        }
    }
    Ok(Sp {
        angles: Vec3::from(m.angles),
        rates: Vec3::from(m.rates),
        accelerations: Vec3::from(m.accelerations),
    })
}

impl NodeLogic for ShoulderControllerNode {
    type Params = ShoulderControllerParams;
    type Mode = ShoulderLoopMode;
    const NAME: &'static str = "shoulder_controller";
    const THREAD: &'static str = "shoulder_ctl";
    const ROLE: Role = Role::Controller;

    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self> {
        let ctl = ShoulderLoop::new(p.config()?).map_err(|e| anyhow::anyhow!("{e}"))?;
        let state = io.input(topics::ACTUATOR_STATES, Need::Primary, |m: &JointState| {
            validate::joint_state(m, &SHOULDER_LEGS, Fields::STATE).map(|j| (j, m.header.stamp))
        })?;
        let sp_pub = io.publisher(topics::SETPOINT)?;
        // our own internal trajectory comes back on the same topic: ignored
        let setpoint = io.input_not_own(topics::SETPOINT, Need::Optional, setpoint_in)?;
        let mut cmd = JointState {
            name: SHOULDER_LEGS.iter().map(|s| s.to_string()).collect(),
            effort: vec![0.0; 4],
            ..JointState::default()
        };
        cmd.header.frame_id = "shoulder_base".into();
        let mut cs = ShoulderControllerState::default();
        cs.header.frame_id = "shoulder_base".into();
        let mut sp = ShoulderSetpoint::default();
        sp.header.frame_id = "shoulder_base".into();
        Ok(ShoulderControllerNode {
            ctl,
            p: p.clone(),
            state,
            setpoint,
            cmd_pub: io.reply_publisher(topics::ACTUATOR_COMMANDS)?,
            cs_pub: io.publisher(topics::CONTROLLER_STATE)?,
            sp_pub,
            cmd,
            cs,
            sp,
            input: ShoulderLoopInput::default(),
            out: ShoulderLoopOutput::default(),
            external_seen: false,
            answer: AnswerStamp::default(),
            error: io.error_gauge("rad"),
        })
    }

    fn reconfigure(&mut self, p: &Self::Params) {
        if let Ok(cfg) = p.config() {
            if self.ctl.reconfigure(cfg).is_ok() {
                self.p = p.clone();
            }
        }
    }

    fn reset(&mut self) {
        if let Ok(Ok(ctl)) = self.p.config().map(ShoulderLoop::new) {
            self.ctl = ctl;
        }
        self.input = ShoulderLoopInput::default();
        self.out = ShoulderLoopOutput::default();
        self.external_seen = false;
        self.answer = AnswerStamp::default();
    }

    fn cycle(&mut self, c: &mut Cycle) -> ShoulderLoopMode {
        // read
        let state = self.state.load();
        if let Some(s) = &state {
            let (j, _) = s.value;
            self.input.measurement = ShoulderMeasurement {
                lengths: j.position.into(),
                rates: j.velocity.into(),
                forces: j.effort.into(),
            };
        }
        let ext = match self.p.setpoint_source {
            SourcePolicy::Internal => None,
            SourcePolicy::Auto => self.setpoint.load(),
        };
        let timeout = Duration::from_secs_f64(self.p.setpoint_timeout);
        self.input.external = ext.map(|e| {
            (
                e.value,
                c.tick.now.saturating_duration_since(e.stamp) <= timeout,
            )
        });
        self.external_seen |= ext.is_some();
        // update (guard, law or safe command, last check)
        let mode = c.control(
            &mut self.ctl,
            state.map(|s| s.stamp),
            &self.input,
            &mut self.out,
        );
        self.error.record(self.out.control.error.norm());
        // write: the command carries the stamp of the state it answers
        let o = &self.out;
        self.cmd.header.stamp = self.answer.of(c, state.map(|s| (s.seq, s.value.1)));
        self.cmd.effort.copy_from_slice(o.control.forces.as_slice());
        self.cmd_pub.publish(&self.cmd);
        let cs = &mut self.cs;
        cs.header.stamp = c.stamp();
        cs.desired_angles = o.tracked.angles.into();
        cs.desired_rates = o.tracked.rates.into();
        cs.estimated_angles = o.control.angles.into();
        cs.estimated_rates = o.control.rates.into();
        cs.tracking_error = o.control.error.into();
        cs.fk_residual = o.control.fk_residual;
        cs.lvdt_fault = o.control.lvdt_fault;
        cs.commanded_forces = o.control.forces.into();
        cs.measured_forces = state.map(|s| s.value.0.effort).unwrap_or([0.0; 4]);
        cs.mode = crate::bus::runner::Mode::code(mode);
        set_text(&mut cs.mode_name, mode.name());
        set_text(
            &mut cs.setpoint_source,
            match o.source {
                SetpointSource::External => "external",
                SetpointSource::Internal => "internal",
            },
        );
        self.cs_pub.publish(&self.cs);
        if !self.external_seen {
            self.sp.header.stamp = c.stamp();
            self.sp.angles = o.commanded.angles.into();
            self.sp.rates = o.commanded.rates.into();
            self.sp.accelerations = o.commanded.accelerations.into();
            self.sp_pub.publish(&self.sp);
        }
        mode
    }
}

/// The parameter specs of the node (standard ones included), for tools and tests.
pub fn param_specs() -> Vec<crate::bus::params::ParamSpec> {
    crate::bus::runner::specs_of::<ShoulderControllerNode>()
}

/// Runs the node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    crate::bus::runner::run_main::<ShoulderControllerNode>(argv)
}

/// Text of a `ShoulderControllerState.mode`.
pub fn mode_name(mode: u8) -> &'static str {
    <ShoulderLoopMode as crate::bus::runner::Mode>::from_code(mode)
        .map(NamedEnum::name)
        .unwrap_or("safe")
}
