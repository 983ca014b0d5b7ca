//! The `rod` plant of `fake_hardware` (`plant: rod`): the cable-driven spring-steel rod of paper 003 simulated in
//! real time ([`RodSim`]: large-deflection Cosserat rod, implicit midpoint, the motor reflected at the tip).
//!
//! - subscribes `rod/actuator_commands` (JointState, name `motor`, `effort` = motor torque τm N·m); a command older
//!   than `command_timeout` is replaced by zero torque;
//! - advances the rod by one control period per loop cycle (`rod.step` sub-steps) and publishes
//!   `rod/actuator_states` (JointState at the control rate): `motor` — position θm rad (encoder), velocity θ̇m
//!   rad/s, effort τm N·m applied; `cable_tension` — effort F N (the load cell's differential tension), position and
//!   velocity 0.
//! - publishes the rod shape as `rod/shape_marker` (`visualization_msgs/Marker`, LINE_STRIP through the nodes, frame
//!   `rod_base`, m) at ~30 Hz for RViz;
//! - `simulate_disconnect` stops publishing (the controller must go to its safe state).

use crate::bus::diagnostics::{self, NodeCounters};
use crate::bus::msgs::{marker, ColorRGBA, JointState, Marker, Point, Vector3};
use crate::bus::node::{LiveParams, RosNode};
use crate::bus::nodes::fake_hardware::{
    lockstep_settings, lockstep_values, spawn_plant_loop, COMMAND_INPUT,
};
use crate::bus::nodes::{
    rod_topics as topics, spawn_joint_input_timed, ROD_COMMAND_JOINTS, ROD_STATE_JOINTS,
};
use crate::bus::params::{ParamSpec, ParamTable};
use crate::bus::rt::{Latest, LoopConfig, Tick};
use crate::bus::validate::{Fields, JointArrays};
use crate::sim::rod::{RodSim, RodSimConfig};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Rod-plant parameters of `fake_hardware` (prefix `rod.`; the drive and material are the paper's testbed and the
/// documented motor of `model::rod::DriveParams::default`).
pub fn param_specs() -> Vec<ParamSpec> {
    let d = RodSimConfig::default();
    vec![
        ParamSpec::int("rod.elements", d.elements as i64, 2..=400, "rod elements N").read_only(),
        ParamSpec::double(
            "rod.step",
            d.step,
            1e-6..=1e-3,
            "implicit-midpoint step, s (divides the period)",
        )
        .read_only(),
        ParamSpec::double(
            "rod.structural_damping",
            d.structural_damping,
            0.0..=1e3,
            "mass-proportional damping α, 1/s",
        )
        .read_only(),
    ]
}

fn sim_config(t: &ParamTable) -> anyhow::Result<RodSimConfig> {
    Ok(RodSimConfig {
        elements: t.get_i64("rod.elements")? as usize,
        step: t.get_f64("rod.step")?,
        structural_damping: t.get_f64("rod.structural_damping")?,
        ..RodSimConfig::default()
    })
}

/// Run the rod plant until SIGINT/SIGTERM (called by `fake_hardware` when `plant = rod`).
pub fn run(mut node: RosNode) -> anyhow::Result<()> {
    let cfg = node.params.read(sim_config)?;
    let rate_hz = node.params.read(|t| t.get_f64("rate_hz"))?;
    let period = 1.0 / rate_hz;
    let substeps = (period / cfg.step).round().max(1.0) as usize;
    if ((substeps as f64) * cfg.step - period).abs() > 1e-9 {
        anyhow::bail!(
            "parameter `rod.step` = {} must divide the control period 1/rate_hz = {period} s",
            cfg.step
        );
    }
    let mut sim = RodSim::new(cfg).map_err(|e| anyhow::anyhow!("rod plant: {e}"))?;
    let lockstep = lockstep_settings(&node)?;
    let counters = Arc::new(NodeCounters::default());
    let cmd_slot = Arc::new(Latest::<JointArrays<1>>::new());
    let state_pub = node.publisher::<JointState>(topics::ACTUATOR_STATES)?;
    let marker_pub = node.publisher::<Marker>(topics::SHAPE_MARKER)?;
    let marker_every = (rate_hz / 30.0).round().max(1.0) as u64;
    spawn_joint_input_timed(
        &mut node,
        topics::ACTUATOR_COMMANDS,
        ROD_COMMAND_JOINTS,
        Fields::EFFORT,
        cmd_slot.clone(),
        counters.clone(),
        lockstep.as_ref().map(|l| (l.clock.clone(), COMMAND_INPUT)),
    )?;
    let params = node.params.clone();
    let loop_stop = Arc::new(AtomicBool::new(false));
    let integration_errors = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let errs = integration_errors.clone();
    let keep = lockstep.is_some();
    let (handle, ls) = spawn_plant_loop(
        &mut node,
        LoopConfig {
            name: "rod_hw".into(),
            rate_hz,
        },
        loop_stop.clone(),
        lockstep,
        {
            let counters = counters.clone();
            let mut live = LiveParams::new((Duration::from_millis(50), false));
            let names: Vec<String> = ROD_STATE_JOINTS.iter().map(|s| s.to_string()).collect();
            let g = sim.config().drive.ratio();
            let mut last: Option<JointState> = None;
            move |tick: &Tick| -> bool {
                if let Some(sent) = super::resend_on_repeat(tick, &last, &state_pub, &counters) {
                    return sent;
                }
                let (timeout, disconnect) = live.poll(&params, super::hardware_live);
                let tau = match cmd_slot.load() {
                    Some(c) if tick.now.saturating_duration_since(c.stamp) <= timeout => {
                        c.value.effort[0]
                    }
                    _ => 0.0,
                };
                counters.mode.store(u8::from(disconnect), Ordering::Relaxed);
                // lock-step step 0 publishes the initial state; integration starts with the command answering it
                if tick.sim_ns != Some(0)
                    && (sim.set_motor_torque(tau).is_err() || sim.advance(substeps).is_err())
                {
                    errs.fetch_add(1, Ordering::Relaxed);
                }
                if disconnect {
                    return false;
                }
                let tip = sim.tip();
                if tick.index.is_multiple_of(marker_every) {
                    // the rod shape for RViz at ~30 Hz: the clamped base, then x, y of every nodal triple
                    let q = sim.positions();
                    let mut points = Vec::with_capacity(q.len() / 3 + 1);
                    points.push(Point::default());
                    points.extend(q.chunks_exact(3).map(|n| Point {
                        x: n[0],
                        y: n[1],
                        z: 0.0,
                    }));
                    let m = Marker {
                        header: tick.header("rod_base"),
                        ns: "rod".into(),
                        kind: marker::LINE_STRIP,
                        action: marker::ADD,
                        scale: Vector3 {
                            x: 0.004,
                            y: 0.0,
                            z: 0.0,
                        },
                        color: ColorRGBA {
                            r: 0.2,
                            g: 0.5,
                            b: 0.9,
                            a: 1.0,
                        },
                        points,
                        ..Marker::default()
                    };
                    counters.record_publish(marker_pub.publish(m).is_ok());
                }
                let msg = JointState {
                    header: tick.header("rod_base"),
                    name: names.clone(),
                    position: vec![g * tip.angle, 0.0],
                    velocity: vec![g * tip.rate, 0.0],
                    effort: vec![tip.motor_torque, tip.tension],
                };
                if keep {
                    last = Some(msg.clone());
                }
                counters.record_publish(state_pub.publish(msg).is_ok());
                true
            }
        },
    )?;
    {
        let counters = counters.clone();
        diagnostics::spawn(
            &mut node,
            handle.stats.clone(),
            counters.clone(),
            move || {
                let e = integration_errors.load(Ordering::Relaxed);
                let mut values = vec![("integration_errors".into(), e.to_string())];
                values.extend(lockstep_values(&ls));
                diagnostics::hardware_status(&counters, "rod", values, e > 0)
            },
        )?;
    }
    node.wait_for_shutdown();
    loop_stop.store(true, Ordering::SeqCst);
    let _ = handle.join();
    drop(node);
    Ok(())
}
