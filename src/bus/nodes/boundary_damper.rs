//! Node `boundary_damper`: the tension-coupled boundary damper of paper 003 (Eq 12) at the control rate,
//! read → update → write on the loop thread.
//!
//! - subscribes `rod/actuator_states` (JointState: `motor` θm rad, θ̇m rad/s, τm N·m; `cable_tension` effort F N)
//!   and `rod/setpoint` (`std_msgs/Float64`, θd rad — once one arrives the damper follows it);
//! - setpoints otherwise from the step-sequence generator: the paper's §IX staircase 22.5°, 45°, 67.5°, 90°, then
//!   45°, 0°, each held `step_hold` s, then holding 0;
//! - publishes `rod/actuator_commands` (JointState `motor`, effort τm N·m) and `rod/controller_state`
//!   (`continuum_msgs/RodControllerState`: tip angle and rate, setpoint, error, tension, gains and Eq 14 effective
//!   gains, the lumped part of the Lyapunov functional Eq 16, the Eq 26 prediction, mode);
//! - safety through [`Guard`] like every controller: invalid inputs dropped and counted, stale states (older than
//!   `state_timeout`) or `enabled = false` → the safe command (zero torque: the rod relaxes passively), every torque
//!   finite and within ±`torque_limit`, and the safe command is the last one written at shutdown.
//!
//! Default gains are the coupled run of the §IX reproduction (kp = 0.15 N·m/rad, tip-level damping g·kd = 0.025,
//! coupling kc·r/b = 2 with a 5 Hz tension low-pass): the paper's kc·r/b = 6 is unstable with a controller sampled
//! at 1 kHz (see `control::damper`).
//!
//! `use_sim_time: true`: one cycle per actuator state of the lock-step fake hardware ([`Cycles::SimTime`]); the
//! staircase, the watchdog and every stamp run on the states' sim time.

use crate::bus::diagnostics::{self, Extra, NodeCounters};
use crate::bus::msgs::{diag_level, rod_mode, Float64, JointState, RodControllerState};
use crate::bus::node::{NodeSpec, RosNode};
use crate::bus::nodes::{
    rod_topics as topics, spawn_joint_input_timed, ROD_COMMAND_JOINTS, ROD_STATE_JOINTS,
};
use crate::bus::params::{ParamSpec, ParamTable};
use crate::bus::rt::{Latest, LoopConfig};
use crate::bus::sim_time::SimClock;
use crate::bus::validate::{Fields, JointArrays};
use crate::control::damper::{
    DamperConfig, DamperController, DamperGains, DamperInput, DamperOutput,
};
use crate::control::guard::{Guard, GuardMode};
use crate::model::rod::{DriveParams, RodParams};
use crate::sim::rod::{paper_coupled_gains, PAPER_STEPS};
use nalgebra::Vector1;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Parameters of the node.
pub fn param_specs() -> Vec<ParamSpec> {
    let g = paper_coupled_gains(0.15, &DriveParams::default());
    vec![
        ParamSpec::double("rate_hz", 1000.0, 1.0..=10000.0, "control rate, Hz").read_only(),
        ParamSpec::bool("enabled", true, "false = zero torque (the safe command)"),
        ParamSpec::double("kp", g.kp, 0.0..=1e3, "Eq 12 kp, N·m/rad"),
        ParamSpec::double("kd", g.kd, 0.0..=1e2, "Eq 12 kd, N·m·s/rad"),
        ParamSpec::double("kc", g.kc, 0.0..=1e2, "Eq 12 kc (tension coupling), m"),
        ParamSpec::double("torque_limit", 0.1, 1e-6..=1e3, "motor torque limit ±, N·m"),
        ParamSpec::double(
            "tension_filter_hz",
            5.0,
            0.0..=1e4,
            "low-pass on the load cell before the kc term, Hz (0 = off)",
        )
        .read_only(),
        ParamSpec::double(
            "state_timeout",
            0.02,
            0.001..=1.0,
            "age of actuator states that trips the watchdog, s",
        ),
        ParamSpec::double(
            "step_hold",
            5.0,
            0.1..=600.0,
            "hold time of each step of the internal staircase, s",
        ),
        crate::bus::nodes::use_sim_time_param(),
    ]
}

fn config(t: &ParamTable, rate_hz: f64) -> anyhow::Result<DamperConfig> {
    let c = DamperConfig {
        gains: DamperGains {
            kp: t.get_f64("kp")?,
            kd: t.get_f64("kd")?,
            kc: t.get_f64("kc")?,
        },
        drive: DriveParams::default(),
        torque_limit: t.get_f64("torque_limit")?,
        tension_filter_hz: t.get_f64("tension_filter_hz")?,
        period: 1.0 / rate_hz,
    };
    c.validate()
        .map_err(|e| anyhow::anyhow!("parameters: {e}"))?;
    Ok(c)
}

/// Run the node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    let spec = NodeSpec {
        default_name: "boundary_damper",
        params: param_specs(),
        check: None,
    };
    let mut node = RosNode::start(spec, argv)?;
    let rate_hz = node.params.read(|t| t.get_f64("rate_hz"))?;
    let cfg = node.params.read(|t| config(t, rate_hz))?;
    let mut ctl = DamperController::new(cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
    let rod = RodParams::default();
    let (length, ei) = (rod.length, rod.ei());

    let counters = Arc::new(NodeCounters::default());
    let state_slot = Arc::new(Latest::<JointArrays<2>>::new());
    let sp_slot = Arc::new(Latest::<f64>::new());
    let cmd_pub = node.publisher::<JointState>(topics::ACTUATOR_COMMANDS)?;
    let cs_pub = node.publisher::<RodControllerState>(topics::CONTROLLER_STATE)?;
    let use_sim_time = node.params.read(|t| t.get_bool("use_sim_time"))?;
    let sim_clock = SimClock::new();
    spawn_joint_input_timed(
        &mut node,
        topics::ACTUATOR_STATES,
        ROD_STATE_JOINTS,
        Fields::STATE,
        state_slot.clone(),
        counters.clone(),
        use_sim_time.then(|| (sim_clock.clone(), 0)),
    )?;
    {
        let (slot, counters) = (sp_slot.clone(), counters.clone());
        node.spawn_subscription::<Float64, _>(topics::SETPOINT, move |m, _| {
            if m.data.is_finite() && m.data.abs() <= std::f64::consts::PI {
                slot.store(m.data)
            } else {
                counters.drop_input()
            }
        })?;
    }
    let params = node.params.clone();
    let shutdown = node.shutdown.clone();
    let loop_stop = Arc::new(AtomicBool::new(false));
    let loop_stop_w = loop_stop.clone();
    let lc = counters.clone();
    let mut gen = params.generation();
    let mut enabled = params.read(|t| t.get_bool("enabled"))?;
    let timeout = Duration::from_secs_f64(params.read(|t| t.get_f64("state_timeout"))?);
    let mut hold = params.read(|t| t.get_f64("step_hold"))?;
    let mut guard = Guard::new(timeout);
    let mut out = DamperOutput::default();
    let mut seq_t = 0.0f64;
    let names: Vec<String> = ROD_COMMAND_JOINTS.iter().map(|s| s.to_string()).collect();
    let mut last_cmd: Option<JointState> = None;
    let body = move |tick: &crate::bus::rt::Tick| {
        if tick.repeat {
            // sim time: a state already answered came again (our command was lost): the same command
            if let Some(c) = &last_cmd {
                lc.record_publish(cmd_pub.publish(c.clone()).is_ok());
            }
            return;
        }
        let gnow = params.generation();
        if gnow != gen {
            let read = |t: &ParamTable| -> anyhow::Result<(DamperConfig, bool, f64, f64)> {
                Ok((
                    config(t, rate_hz)?,
                    t.get_bool("enabled")?,
                    t.get_f64("state_timeout")?,
                    t.get_f64("step_hold")?,
                ))
            };
            if let Some(Ok((c, en, to, h))) = params.try_read(read) {
                let _ = ctl.set_gains(c.gains);
                enabled = en;
                guard.set_timeout(Duration::from_secs_f64(to));
                hold = h;
                gen = gnow;
            }
        }
        let stopping = shutdown.load(Ordering::Relaxed);
        let state = state_slot.load();
        let gm = guard.check(
            tick.now,
            state.as_ref().map(|s| s.stamp),
            enabled && !stopping,
        );
        let ext = sp_slot.load();
        let theta_d = match ext {
            Some(e) => e.value,
            None => {
                let k = ((seq_t / hold) as usize).min(PAPER_STEPS.len() - 1);
                PAPER_STEPS[k]
            }
        };
        let mode = match (gm, state) {
            (GuardMode::Active, Some(s)) => {
                let inp = DamperInput {
                    motor_angle: s.value.position[0],
                    motor_rate: s.value.velocity[0],
                    tension: s.value.effort[1],
                    theta_d,
                };
                match ctl.update(&inp, &mut out) {
                    Ok(()) => {
                        seq_t += tick.dt;
                        rod_mode::ACTIVE
                    }
                    Err(_) => rod_mode::SAFE,
                }
            }
            (GuardMode::Disabled, _) => {
                out.motor_torque = ctl.safe_command();
                rod_mode::DISABLED
            }
            _ => {
                out.motor_torque = ctl.safe_command();
                rod_mode::SAFE
            }
        };
        let mut cmd = Vector1::new(out.motor_torque);
        let lim = ctl.config().torque_limit;
        guard.finalize(&mut cmd, &Vector1::new(ctl.safe_command()), -lim, lim);
        lc.mode.store(mode, Ordering::Relaxed);
        lc.watchdog_trips.store(guard.trips(), Ordering::Relaxed);
        let header = tick.header("rod_base");
        let msg = JointState {
            header: header.clone(),
            name: names.clone(),
            position: vec![],
            velocity: vec![],
            effort: vec![cmd[0]],
        };
        if use_sim_time {
            last_cmd = Some(msg.clone());
        }
        let mut sent = 0;
        if cmd_pub.publish(msg).is_ok() {
            sent += 1;
        } else {
            lc.publish_failures.fetch_add(1, Ordering::Relaxed);
        }
        let eff = ctl.effective_gains();
        let cs = RodControllerState {
            header,
            tip_angle: out.tip_angle,
            tip_rate: out.tip_rate,
            setpoint: theta_d,
            error: out.error,
            tension: state.map(|s| s.value.effort[1]).unwrap_or(0.0),
            motor_torque: cmd[0],
            kp: eff.kp,
            kd: eff.kd,
            kc: eff.kc,
            kp_eff: eff.kp_eff,
            kd_eff: eff.kd_eff,
            jeff: eff.jeff,
            lyapunov_lumped: out.lumped_energy,
            predicted_tip_angle: theta_d + eff.steady_state_error(theta_d, length, ei),
            mode,
            mode_name: match mode {
                rod_mode::ACTIVE => "active",
                rod_mode::DISABLED => "disabled",
                _ => "safe",
            }
            .to_string(),
            setpoint_source: if ext.is_some() {
                "external"
            } else {
                "internal"
            }
            .to_string(),
        };
        if cs_pub.publish(cs).is_ok() {
            sent += 1;
        }
        lc.published.fetch_add(sent, Ordering::Relaxed);
        if stopping {
            loop_stop_w.store(true, Ordering::SeqCst);
        }
    };
    let handle = super::controller_cycles(&mut node, use_sim_time, &sim_clock, &[0], &counters)?
        .spawn(
            LoopConfig {
                name: "rod_damper".into(),
                rate_hz,
            },
            loop_stop,
            body,
        )?;
    {
        let counters = counters.clone();
        diagnostics::spawn(
            &mut node,
            handle.stats.clone(),
            counters.clone(),
            move || {
                let mode = counters.mode.load(Ordering::Relaxed);
                let name = match mode {
                    rod_mode::ACTIVE => "active",
                    rod_mode::DISABLED => "disabled",
                    _ => "safe",
                };
                Extra {
                    level: if mode == rod_mode::SAFE {
                        diag_level::WARN
                    } else {
                        diag_level::OK
                    },
                    message: name.into(),
                    mode: name.into(),
                    values: vec![],
                }
            },
        )?;
    }
    node.wait_for_shutdown();
    let _ = handle.join();
    drop(node);
    Ok(())
}
