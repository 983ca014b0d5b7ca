//! Node `shoulder_controller`: computed-torque control of the hydraulic shoulder (paper 004 Eq 16-21) at the
//! control rate, read → update → write on the loop thread.
//!
//! - subscribes `shoulder/actuator_states` (JointState leg1..leg4: lengths m, rates m/s, forces N) and
//!   `shoulder/setpoint` (ShoulderSetpoint from another node: once one arrives the controller follows it, and
//!   holds its last angles if it goes stale for `setpoint_timeout`);
//! - publishes `shoulder/actuator_commands` (JointState, effort = leg forces N), `shoulder/controller_state`,
//!   and — while no outside setpoint has been received — its internal trajectory on `shoulder/setpoint`;
//! - safety through [`Guard`]: invalid inputs are dropped and counted; a state older than `state_timeout`
//!   switches the command to the controller's safe command on the first cycle after the timeout (watchdog trip),
//!   back when fresh state returns; `enabled = false` sends the safe command; every command is checked for
//!   finiteness and saturated to the force limits right before it is written; on SIGINT/SIGTERM the last command
//!   written is the safe one.
//!
//! The internal trajectory's clock only advances while the controller is active, so a run that starts in the
//! safe state (hardware not up yet) still starts the trajectory from rest. On every (re-)entry into active
//! control the tracked setpoint starts at the measured pose and blends into the commanded one over
//! `recovery_time` ([`Blend`]): after a watchdog trip the platform may have drifted far from the setpoint, and the
//! control law must not see that as a step. `controller_state.desired_*` report the tracked (blended) setpoint.
//!
//! `use_sim_time: true`: one cycle per actuator state of the lock-step fake hardware ([`Cycles::SimTime`]), time
//! and timeouts from the state stamps, every message stamped with the state's stamp.

use crate::bus::diagnostics::{self, Extra, NodeCounters};
use crate::bus::msgs::{
    diag_level, shoulder_mode, JointState, ShoulderControllerState, ShoulderSetpoint,
};
use crate::bus::node::{NodeSpec, RosNode, Throttle};
use crate::bus::nodes::shoulder_common::{model_from_params, model_params};
use crate::bus::nodes::{shoulder_topics as topics, spawn_joint_input_timed, SHOULDER_LEGS};
use crate::bus::params::{ParamError, ParamSpec, ParamTable};
use crate::bus::rt::{Latest, LoopConfig};
use crate::bus::sim_time::SimClock;
use crate::bus::validate::{self, Fields};
use crate::control::blend::Blend;
use crate::control::guard::{Guard, GuardMode};
use crate::control::shoulder::{
    ShoulderController, ShoulderControllerConfig, ShoulderMeasurement, ShoulderMode,
    ShoulderOutput, ShoulderSetpoint as Sp,
};
use crate::math::{Vec3, Vec4};
use crate::model::shoulder::forward_kinematics;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Parameters of the node (all served through the standard parameter services).
pub fn param_specs() -> Vec<ParamSpec> {
    let d = ShoulderControllerConfig::default();
    let mut p = vec![
        ParamSpec::double("rate_hz", 1000.0, 1.0..=10000.0, "control rate, Hz").read_only(),
        ParamSpec::bool("enabled", true, "false = send the safe command"),
        ParamSpec::string("mode", "computed_torque", &["computed_torque", "pd"], "control law"),
        ParamSpec::double("kp", d.kp, 0.0..=1e6, "position gain kp of M0·Kp = kp·I (paper 004 Eq 42), N·m/rad"),
        ParamSpec::double("kv", d.kv, 0.0..=1e5, "velocity gain kv of M0·Kv = kv·I (paper 004 Eq 42), N·m·s/rad"),
        ParamSpec::double("preload", d.preload[0], 0.0..=1e5, "null-space preload per leg, N (keeps the legs loaded)"),
        ParamSpec::double("force_min", d.force_min, -1e6..=1e6, "leg force lower limit, N (negative = pull)"),
        ParamSpec::double("force_max", d.force_max, -1e6..=1e6, "leg force upper limit, N"),
        ParamSpec::double("fk_fault_threshold", d.fk_fault_threshold, 0.0..=0.1, "FK residual flagging an LVDT fault, m"),
        ParamSpec::double("state_timeout", 0.02, 0.001..=1.0, "age of actuator states that trips the watchdog, s"),
        ParamSpec::double("setpoint_timeout", 0.1, 0.001..=10.0, "age of an outside setpoint after which it is held, s"),
        ParamSpec::string(
            "setpoint_source",
            "auto",
            &["auto", "internal"],
            "auto: follow an outside setpoint when one appears; internal: ignore outside setpoints",
        ),
        ParamSpec::double(
            "recovery_time",
            0.5,
            0.0..=10.0,
            "on (re-)entering active control the setpoint blends from the measured pose into the commanded one \
             over this time, s (0 = no blend)",
        ),
        ParamSpec::double(
            "trajectory.time_scale",
            1.0,
            0.0..=2.0,
            "speed of the internal trajectory (1 = default multi-sine; accelerations scale with its square)",
        ),
    ];
    p.extend(model_params("nominal"));
    p.push(crate::bus::nodes::use_sim_time_param());
    p
}

fn check(t: &ParamTable) -> Result<(), ParamError> {
    let (lo, hi) = (t.get_f64("force_min")?, t.get_f64("force_max")?);
    if lo >= hi {
        return Err(ParamError::Check {
            reason: format!("force_min ({lo} N) must be below force_max ({hi} N)"),
        });
    }
    Ok(())
}

/// Everything the loop reads from the parameters, re-read when a set is accepted.
#[derive(Clone, Copy)]
struct LoopParams {
    cfg: ShoulderControllerConfig,
    enabled: bool,
    state_timeout: Duration,
    setpoint_timeout: Duration,
    internal_only: bool,
    time_scale: f64,
    recovery_time: f64,
}

fn loop_params(t: &ParamTable) -> anyhow::Result<LoopParams> {
    let mut c = ShoulderControllerConfig {
        kp: t.get_f64("kp")?,
        kv: t.get_f64("kv")?,
        preload: Vec4::repeat(t.get_f64("preload")?),
        force_min: t.get_f64("force_min")?,
        force_max: t.get_f64("force_max")?,
        fk_fault_threshold: t.get_f64("fk_fault_threshold")?,
        mode: if t.get_str("mode")? == "pd" {
            ShoulderMode::Pd
        } else {
            ShoulderMode::ComputedTorque
        },
        ..ShoulderControllerConfig::default()
    };
    c.nominal = model_from_params(t, "nominal")?;
    Ok(LoopParams {
        cfg: c,
        enabled: t.get_bool("enabled")?,
        state_timeout: Duration::from_secs_f64(t.get_f64("state_timeout")?),
        setpoint_timeout: Duration::from_secs_f64(t.get_f64("setpoint_timeout")?),
        internal_only: t.get_str("setpoint_source")? == "internal",
        time_scale: t.get_f64("trajectory.time_scale")?,
        recovery_time: t.get_f64("recovery_time")?,
    })
}

/// Run the node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    let spec = NodeSpec {
        default_name: "shoulder_controller",
        params: param_specs(),
        check: Some(check),
    };
    let mut node = RosNode::start(spec, argv)?;
    let mut lp = node.params.read(loop_params)?;
    let mut controller = ShoulderController::new(lp.cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
    let rate_hz = node.params.read(|t| t.get_f64("rate_hz"))?;
    let use_sim_time = node.params.read(|t| t.get_bool("use_sim_time"))?;
    // sim time: one cycle per actuator state (input 0), everything stamped with its stamp
    let sim_clock = SimClock::new();
    let sim = use_sim_time.then(|| sim_clock.clone());

    let counters = Arc::new(NodeCounters::default());
    // last FK residual (f64 bits) and LVDT-fault flag, for /diagnostics
    let fk_residual = Arc::new(AtomicU64::new(0));
    let lvdt_fault = Arc::new(AtomicBool::new(false));
    let state_slot = Arc::new(Latest::<validate::JointArrays<4>>::new());
    let setpoint_slot = Arc::new(Latest::<Sp>::new());

    let cmd_pub = node.publisher::<JointState>(topics::ACTUATOR_COMMANDS)?;
    let state_pub = node.publisher::<ShoulderControllerState>(topics::CONTROLLER_STATE)?;
    let sp_pub = node.publisher::<ShoulderSetpoint>(topics::SETPOINT)?;
    let own_gid = ros2_client::Gid::from(sp_pub.guid());

    spawn_joint_input_timed(
        &mut node,
        topics::ACTUATOR_STATES,
        SHOULDER_LEGS,
        Fields::STATE,
        state_slot.clone(),
        counters.clone(),
        sim.clone().map(|c| (c, 0)),
    )?;
    {
        let (slot, counters) = (setpoint_slot.clone(), counters.clone());
        let sim = sim.clone();
        let warn = Throttle::new(Duration::from_secs(2));
        node.spawn_subscription::<ShoulderSetpoint, _>(topics::SETPOINT, move |m, info| {
            if info.publisher_gid() == own_gid {
                return; // our own internal trajectory, echoed back
            }
            let ok = validate::finite("angles", &m.angles)
                .and(validate::finite("rates", &m.rates))
                .and(validate::finite("accelerations", &m.accelerations));
            // under sim time an outside setpoint's age runs from its header stamp (rclpy with use_sim_time stamps
            // from /clock)
            let at = match &sim {
                None => Some(std::time::Instant::now()),
                Some(c) => m.header.stamp.as_nanos().map(|ns| c.instant(ns)),
            };
            let ok = ok
                .map_err(|e| e.to_string())
                .and_then(|()| at.ok_or_else(|| "header stamp is no sim time".to_string()));
            match ok {
                Ok(at) => slot.store_at(
                    Sp {
                        angles: Vec3::from(m.angles),
                        rates: Vec3::from(m.rates),
                        accelerations: Vec3::from(m.accelerations),
                    },
                    at,
                ),
                Err(e) => {
                    counters.drop_input();
                    warn.warn(|| format!("dropped setpoint: {e}"));
                }
            }
        })?;
    }

    let params = node.params.clone();
    let shutdown = node.shutdown.clone();
    // The runner stops on `loop_stop`, which the body sets after it has written the safe command in reply to
    // the node's shutdown request: the last command a peer sees from us is the safe one.
    let loop_stop = Arc::new(AtomicBool::new(false));
    let loop_stop_w = loop_stop.clone();
    let loop_counters = counters.clone();
    let (fk_w, fault_w) = (fk_residual.clone(), lvdt_fault.clone());
    let mut gen = params.generation();
    let mut guard = Guard::new(lp.state_timeout);
    let mut out = ShoulderOutput::default();
    let mut safe = ShoulderOutput::default();
    let mut traj_t = 0.0f64;
    let mut external_seen = false;
    let mut was_active = false;
    let mut blend = Blend::<3>::idle();
    let names: Vec<String> = SHOULDER_LEGS.iter().map(|s| s.to_string()).collect();
    let mut last_cmd: Option<JointState> = None;
    let body = move |tick: &crate::bus::rt::Tick| {
        let counters = &loop_counters;
        if tick.repeat {
            // sim time: the state of a step already answered came again (our command was lost): the same command
            if let Some(c) = &last_cmd {
                counters.record_publish(cmd_pub.publish(c.clone()).is_ok());
            }
            return;
        }
        // parameters changed? one atomic load per cycle; the re-read never blocks the loop
        let g = params.generation();
        if g != gen {
            if let Some(Ok(p)) = params.try_read(loop_params) {
                // keep the state estimate (FK warm start) across a reconfiguration
                if let Ok(mut c) = ShoulderController::new(p.cfg) {
                    c.reset(controller.estimate());
                    controller = c;
                }
                guard.set_timeout(p.state_timeout);
                lp = p;
                gen = g;
            }
        }
        let now = tick.now;
        let stopping = shutdown.load(Ordering::Relaxed);
        // read
        let state = state_slot.load();
        let gm = guard.check(
            now,
            state.as_ref().map(|s| s.stamp),
            lp.enabled && !stopping,
        );
        let ext = if lp.internal_only {
            None
        } else {
            setpoint_slot.load()
        };
        external_seen |= ext.is_some();
        let sp = match ext {
            Some(e) if now.saturating_duration_since(e.stamp) <= lp.setpoint_timeout => e.value,
            Some(e) => Sp {
                angles: e.value.angles,
                rates: Vec3::zeros(),
                accelerations: Vec3::zeros(),
            },
            None => {
                let s = controller
                    .config()
                    .trajectory
                    .setpoint(traj_t * lp.time_scale);
                let k = lp.time_scale;
                Sp {
                    angles: s.angles,
                    rates: s.rates * k,
                    accelerations: s.accelerations * (k * k),
                }
            }
        };
        // update (`tracked` is what the control law tracks: the setpoint, blended after (re-)entry)
        let mut tracked = sp;
        let mode = match (gm, state) {
            (GuardMode::Active, Some(s)) => {
                let meas = ShoulderMeasurement {
                    lengths: s.value.position.into(),
                    rates: s.value.velocity.into(),
                    forces: s.value.effort.into(),
                };
                if !was_active {
                    // (re-)entering active control: start the setpoint at the pose the platform has now
                    let from = forward_kinematics(
                        &lp.cfg.nominal,
                        &meas.lengths,
                        &controller.estimate(),
                        &lp.cfg.fk,
                    )
                    .map(|fk| fk.angles)
                    .unwrap_or_else(|_| controller.estimate());
                    controller.reset(from);
                    blend.start(from, lp.recovery_time);
                }
                let (a, r, acc) = blend.apply((sp.angles, sp.rates, sp.accelerations), tick.dt);
                tracked = Sp {
                    angles: a,
                    rates: r,
                    accelerations: acc,
                };
                match controller.update(&tracked, &meas, &mut out) {
                    Ok(()) => {
                        if ext.is_none() {
                            traj_t += tick.dt;
                        }
                        if lp.cfg.mode == ShoulderMode::Pd {
                            shoulder_mode::PD
                        } else {
                            shoulder_mode::COMPUTED_TORQUE
                        }
                    }
                    Err(_) => shoulder_mode::SAFE, // `out` already holds the safe command
                }
            }
            (GuardMode::Disabled, _) => {
                controller.safe_command(&mut out);
                shoulder_mode::DISABLED
            }
            _ => {
                controller.safe_command(&mut out);
                shoulder_mode::SAFE
            }
        };
        was_active = matches!(mode, shoulder_mode::COMPUTED_TORQUE | shoulder_mode::PD);
        // the last check before the write: non-finite → safe command; saturate to the limits. The safe command
        // (a Jacobian, its normal inverse and gravity) is only computed when it is needed, not every cycle.
        if out.forces.iter().any(|f| !f.is_finite()) {
            controller.safe_command(&mut safe);
        }
        guard.finalize(
            &mut out.forces,
            &safe.forces,
            lp.cfg.force_min,
            lp.cfg.force_max,
        );
        counters.mode.store(mode, Ordering::Relaxed);
        fk_w.store(out.fk_residual.to_bits(), Ordering::Relaxed);
        fault_w.store(out.lvdt_fault, Ordering::Relaxed);
        counters
            .watchdog_trips
            .store(guard.trips(), Ordering::Relaxed);
        // write
        let header = tick.header("shoulder_base");
        let cmd = JointState {
            header: header.clone(),
            name: names.clone(),
            position: vec![],
            velocity: vec![],
            effort: out.forces.as_slice().to_vec(),
        };
        if use_sim_time {
            last_cmd = Some(cmd.clone());
        }
        let mut sent = 0;
        match cmd_pub.publish(cmd) {
            Ok(()) => sent += 1,
            Err(_) => {
                counters.publish_failures.fetch_add(1, Ordering::Relaxed);
            }
        }
        let cs = ShoulderControllerState {
            header: header.clone(),
            desired_angles: tracked.angles.into(),
            desired_rates: tracked.rates.into(),
            estimated_angles: out.angles.into(),
            estimated_rates: out.rates.into(),
            tracking_error: out.error.into(),
            fk_residual: out.fk_residual,
            lvdt_fault: out.lvdt_fault,
            commanded_forces: out.forces.into(),
            measured_forces: state.map(|s| s.value.effort).unwrap_or([0.0; 4]),
            mode,
            mode_name: mode_name(mode).to_string(),
            setpoint_source: if ext.is_some() {
                "external"
            } else {
                "internal"
            }
            .to_string(),
        };
        match state_pub.publish(cs) {
            Ok(()) => sent += 1,
            Err(_) => {
                counters.publish_failures.fetch_add(1, Ordering::Relaxed);
            }
        }
        if !external_seen {
            let m = ShoulderSetpoint {
                header,
                angles: sp.angles.into(),
                rates: sp.rates.into(),
                accelerations: sp.accelerations.into(),
            };
            if sp_pub.publish(m).is_ok() {
                sent += 1;
            }
        }
        counters.published.fetch_add(sent, Ordering::Relaxed);
        if stopping {
            loop_stop_w.store(true, Ordering::SeqCst);
        }
    };
    let handle = super::controller_cycles(&mut node, use_sim_time, &sim_clock, &[0], &counters)?
        .spawn(
            LoopConfig {
                name: "shoulder_ctl".into(),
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
                Extra {
                    level: if mode == shoulder_mode::SAFE {
                        diag_level::WARN
                    } else {
                        diag_level::OK
                    },
                    message: match mode {
                        shoulder_mode::SAFE => {
                            "safe command: actuator states stale or invalid".into()
                        }
                        shoulder_mode::DISABLED => "disabled: safe command".into(),
                        _ => "tracking".into(),
                    },
                    mode: mode_name(mode).to_string(),
                    values: vec![],
                }
            },
        )?;
    }

    node.wait_for_shutdown();
    let _ = handle.join();
    log::info!("safe command sent, leaving the DDS domain");
    drop(node);
    Ok(())
}

/// Text of a `ShoulderControllerState.mode`.
pub fn mode_name(mode: u8) -> &'static str {
    match mode {
        shoulder_mode::DISABLED => "disabled",
        shoulder_mode::COMPUTED_TORQUE => "computed_torque",
        shoulder_mode::PD => "pd",
        _ => "safe",
    }
}
