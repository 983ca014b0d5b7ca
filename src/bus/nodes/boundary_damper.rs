//! Node `boundary_damper`: the tension-coupled boundary damper of paper 003 (Eq 12, [`DamperLoop`]) at the control
//! rate, read → update → write on the loop thread.
//!
//! - subscribes `rod/actuator_states` (JointState: `motor` θm rad, θ̇m rad/s, τm N·m; `cable_tension` effort F N)
//!   and `rod/setpoint` (`std_msgs/Float64`, θd rad — once one arrives the damper follows it);
//! - setpoints otherwise from the paper's §IX staircase 22.5°, 45°, 67.5°, 90°, then 45°, 0°, each held
//!   `step_hold` s, then holding 0;
//! - publishes `rod/actuator_commands` (JointState `motor`, effort τm N·m, stamped with the state it answers) and
//!   `rod/controller_state` (tip angle and rate, setpoint, error, tension, gains and Eq 14 effective gains, the
//!   lumped part of the Lyapunov functional Eq 16, the Eq 26 prediction, mode);
//! - safety through the runner's guard: stale states or `enabled = false` → zero torque (the rod relaxes
//!   passively), every torque finite and within ±`torque_limit`, the safe command written last at shutdown.
//!
//! Default gains are the coupled run of the §IX reproduction (kp = 0.15 N·m/rad, tip-level damping g·kd = 0.025,
//! coupling kc·r/b = 2 with a 5 Hz tension low-pass): the paper's kc·r/b = 6 is unstable with a controller sampled
//! at 1 kHz (see `control::damper`).

use crate::bus::declared::NamedEnum;
use crate::bus::msgs::{Float64, JointState, RodControllerState, Time};
use crate::bus::nodes::{rod_topics as topics, ROD_COMMAND_JOINTS, ROD_STATE_JOINTS};
use crate::bus::runner::{
    set_text, AnswerStamp, Cycle, ErrorGauge, Io, Latest, Need, NodeLogic, Role,
};
use crate::bus::topic::Pub;
use crate::bus::validate::{self, Fields, JointArrays};
use crate::control::damper::{
    DamperConfig, DamperGains, DamperLoop, DamperLoopConfig, DamperLoopInput, DamperLoopMode,
    DamperLoopOutput,
};
use crate::model::rod::{DriveParams, RodParams};
use crate::sim::rod::{paper_coupled_gains, PAPER_STEPS};
use crate::{declare_params, node_modes};
use std::sync::Arc;

fn g() -> DamperGains {
    paper_coupled_gains(0.15, &DriveParams::default())
}

declare_params! {
    /// Parameters of `boundary_damper` (besides the runner's `rate_hz`, `enabled`, `state_timeout`, ...).
    pub struct BoundaryDamperParams {
        kp: f64 [0.0, 1e3] = g().kp, "Eq 12 kp, N·m/rad";
        kd: f64 [0.0, 1e2] = g().kd, "Eq 12 kd, N·m·s/rad";
        kc: f64 [0.0, 1e2] = g().kc, "Eq 12 kc (tension coupling), m";
        torque_limit: f64 [1e-6, 1e3] = 0.1, "motor torque limit ±, N·m";
        #[ro] tension_filter_hz: f64 [0.0, 1e4] = 5.0, "low-pass on the load cell before the kc term, Hz (0 = off)";
        step_hold: f64 [0.1, 600.0] = 5.0, "hold time of each step of the internal staircase, s";
    }
}

impl BoundaryDamperParams {
    fn config(&self, period: f64) -> DamperLoopConfig {
        let rod = RodParams::default();
        DamperLoopConfig {
            damper: DamperConfig {
                gains: DamperGains {
                    kp: self.kp,
                    kd: self.kd,
                    kc: self.kc,
                },
                drive: DriveParams::default(),
                torque_limit: self.torque_limit,
                tension_filter_hz: self.tension_filter_hz,
                period,
            },
            steps: PAPER_STEPS,
            step_hold: self.step_hold,
            length: rod.length,
            ei: rod.ei(),
        }
    }
}

node_modes!(DamperLoopMode {
    Disabled = (0, "disabled", OK, "disabled"),
    Active = (1, "active", OK, "active"),
    Safe = (3, "safe", WARN, "safe", fault),
});

/// The node (see the module docs).
pub struct BoundaryDamperNode {
    ctl: DamperLoop,
    cfg: DamperLoopConfig,
    period: f64,
    state: Arc<Latest<(JointArrays<2>, Time)>>,
    setpoint: Arc<Latest<f64>>,
    cmd_pub: Pub<JointState>,
    cs_pub: Pub<RodControllerState>,
    cmd: JointState,
    cs: RodControllerState,
    input: DamperLoopInput,
    out: DamperLoopOutput,
    error: Arc<ErrorGauge>,
    answer: AnswerStamp,
}

impl NodeLogic for BoundaryDamperNode {
    type Params = BoundaryDamperParams;
    type Mode = DamperLoopMode;
    const NAME: &'static str = "boundary_damper";
    const THREAD: &'static str = "rod_damper";
    const ROLE: Role = Role::Controller;

    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self> {
        let period = io.period();
        let cfg = p.config(period);
        let ctl = DamperLoop::new(cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
        let state = io.input(topics::ACTUATOR_STATES, Need::Primary, |m: &JointState| {
            validate::joint_state(m, &ROD_STATE_JOINTS, Fields::STATE).map(|j| (j, m.header.stamp))
        })?;
        let setpoint = io.input(topics::SETPOINT, Need::Optional, |m: &Float64| {
            if m.data.is_finite() && m.data.abs() <= std::f64::consts::PI {
                Ok(m.data)
            } else {
                Err(format!("setpoint {} rad is not finite within ±π", m.data))
            }
        })?;
        let mut cmd = JointState {
            name: ROD_COMMAND_JOINTS.iter().map(|s| s.to_string()).collect(),
            effort: vec![0.0],
            ..JointState::default()
        };
        cmd.header.frame_id = "rod_base".into();
        let mut cs = RodControllerState::default();
        cs.header.frame_id = "rod_base".into();
        Ok(BoundaryDamperNode {
            ctl,
            cfg,
            period,
            state,
            setpoint,
            cmd_pub: io.reply_publisher(topics::ACTUATOR_COMMANDS)?,
            cs_pub: io.publisher(topics::CONTROLLER_STATE)?,
            cmd,
            cs,
            input: DamperLoopInput::default(),
            out: DamperLoopOutput::default(),
            answer: AnswerStamp::default(),
            error: io.error_gauge("rad"),
        })
    }

    fn reconfigure(&mut self, p: &Self::Params) {
        if self.ctl.reconfigure(p.config(self.period)).is_ok() {
            self.cfg = p.config(self.period);
        }
    }

    fn reset(&mut self) {
        if let Ok(ctl) = DamperLoop::new(self.cfg) {
            self.ctl = ctl;
        }
        self.input = DamperLoopInput::default();
        self.out = DamperLoopOutput::default();
        self.answer = AnswerStamp::default();
    }

    fn cycle(&mut self, c: &mut Cycle) -> DamperLoopMode {
        let state = self.state.load();
        if let Some(s) = &state {
            let j = &s.value.0;
            self.input.motor_angle = j.position[0];
            self.input.motor_rate = j.velocity[0];
            self.input.tension = j.effort[1];
        }
        self.input.external = self.setpoint.load().map(|s| s.value);
        let mode = c.control(
            &mut self.ctl,
            state.map(|s| s.stamp),
            &self.input,
            &mut self.out,
        );
        let o = &self.out;
        self.error.record(o.control.error);
        self.cmd.header.stamp = self.answer.of(c, state.map(|s| (s.seq, s.value.1)));
        self.cmd.effort[0] = o.control.motor_torque;
        self.cmd_pub.publish(&self.cmd);
        let eff = self.ctl.controller().effective_gains();
        let cs = &mut self.cs;
        cs.header.stamp = c.stamp();
        cs.tip_angle = o.control.tip_angle;
        cs.tip_rate = o.control.tip_rate;
        cs.setpoint = o.theta_d;
        cs.error = o.control.error;
        cs.tension = state.map(|s| s.value.0.effort[1]).unwrap_or(0.0);
        cs.motor_torque = o.control.motor_torque;
        cs.kp = eff.kp;
        cs.kd = eff.kd;
        cs.kc = eff.kc;
        cs.kp_eff = eff.kp_eff;
        cs.kd_eff = eff.kd_eff;
        cs.jeff = eff.jeff;
        cs.lyapunov_lumped = o.control.lumped_energy;
        cs.predicted_tip_angle = o.predicted_tip_angle;
        cs.mode = crate::bus::runner::Mode::code(mode);
        set_text(&mut cs.mode_name, mode.name());
        set_text(
            &mut cs.setpoint_source,
            if o.external { "external" } else { "internal" },
        );
        self.cs_pub.publish(&self.cs);
        mode
    }
}

/// Runs the node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    crate::bus::runner::run_main::<BoundaryDamperNode>(argv)
}
