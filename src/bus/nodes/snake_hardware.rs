//! The `snake` plant of `fake_hardware` (`plant: snake`): the planar variable-geometry-truss snake of paper 000
//! §2.3.2 simulated in real time ([`SnakePlant`]: n free rigid plates on 3n force-controlled legs, RK4).
//!
//! - subscribes `snake/actuator_commands` (JointState, names `leg_1`..`leg_3n`, any order or empty = that order,
//!   `effort` = commanded leg forces N, positive in compression); messages with non-finite values, the wrong size or
//!   unknown/repeated names are dropped and counted (`inputs_dropped` in `/diagnostics`); a command older than
//!   `command_timeout` is replaced by zero force (passive legs);
//! - advances the plant by one control period per loop cycle and publishes `snake/actuator_states` (JointState at the
//!   control rate, frame `snake_base`): position = leg length m, velocity = length rate m/s, effort = measured
//!   actuator force N, each with the configured sensor noise;
//! - publishes the plate centres as `snake/shape_marker` (`visualization_msgs/Marker` LINE_STRIP, base first, frame
//!   `snake_base`, m) at ~30 Hz;
//! - `snake.brake_until_command` (default true): the legs are braked (plates held at the initial pose, nothing
//!   integrated) until the first valid command arrives; the force loops are then taken as settled on that command
//!   (they pressurised against the brake), so a gravity-balancing first command holds the pose. Without it the
//!   passive snake sags under gravity from the first cycle;
//! - `simulate_disconnect` stops publishing states.
//!
//! The command hand-over is a mutex the loop thread only `try_lock`s (it keeps the previous command when the
//! subscription holds the lock), as ros2_control's realtime buffer: n is a run-time size, so the fixed-size
//! `Latest` slot does not fit. Publishing a 3n-entry JointState allocates its three value vectors each cycle
//! (ros2-client publishes by value); the 3n names are shared (`SharedNames`: one reference count, not 3n string
//! copies); the plant step itself does not allocate.

use crate::bus::diagnostics::{self, NodeCounters};
use crate::bus::msgs::{marker, ColorRGBA, JointStateOut, Marker, Point, SharedNames, Vector3};
use crate::bus::node::{LiveParams, RosNode};
use crate::bus::nodes::fake_hardware::{
    lockstep_settings, lockstep_values, spawn_plant_loop, COMMAND_INPUT,
};
use crate::bus::nodes::{snake_leg_names, snake_topics as topics, spawn_joint_input_dyn_timed};
use crate::bus::params::{ParamSpec, ParamTable};
use crate::bus::rt::{LoopConfig, Tick};
use crate::bus::validate::{Fields, NameIndex};
use crate::sim::snake::{SnakePlant, SnakePlantConfig};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Snake-plant parameters of `fake_hardware` (prefix `snake.`), defaults from [`SnakePlantConfig::default`]. The
/// ranges here are coarse; [`SnakePlantConfig::validate`] checks the physics (e.g. the step's stability) at start.
pub fn param_specs() -> Vec<ParamSpec> {
    let d = SnakePlantConfig::default();
    let dbl = |name: &str, v: f64, r: std::ops::RangeInclusive<f64>, what: &str| {
        ParamSpec::double(name, v, r, what).read_only()
    };
    vec![
        ParamSpec::int(
            "snake.modules",
            d.modules as i64,
            1..=10000,
            "truss modules n (3n legs)",
        )
        .read_only(),
        dbl(
            "snake.length",
            d.length,
            1e-3..=1e5,
            "backbone length L at stretch 1, m",
        ),
        dbl("snake.width", d.width, 1e-4..=100.0, "face width w, m"),
        dbl(
            "snake.plate_mass",
            d.plate_mass,
            1e-6..=1e4,
            "plate mass, kg",
        ),
        dbl(
            "snake.plate_inertia",
            d.plate_inertia,
            1e-12..=1e4,
            "plate inertia about its centre, kg·m²",
        ),
        ParamSpec::double_array(
            "snake.gravity",
            d.gravity.to_vec(),
            Some(2),
            -100.0..=100.0,
            "gravity in the snake's plane, m/s²",
        )
        .read_only(),
        dbl(
            "snake.force_lag",
            d.force_time_constant,
            0.0..=10.0,
            "actuator force-loop time constant, s (0 = ideal)",
        ),
        dbl(
            "snake.leg_damping",
            d.leg_damping,
            0.0..=1e6,
            "passive leg damping, N·s/m",
        ),
        dbl(
            "snake.leg_stiffness",
            d.leg_stiffness,
            0.0..=1e9,
            "passive parallel spring about the initial length, N/m",
        ),
        dbl(
            "snake.stroke_min",
            d.stroke_min,
            0.01..=1.0,
            "stroke minimum × straight leg length",
        ),
        dbl(
            "snake.stroke_max",
            d.stroke_max,
            1.0..=100.0,
            "stroke maximum × straight leg length",
        ),
        dbl(
            "snake.stop_stiffness",
            d.stop_stiffness,
            0.0..=1e9,
            "end-stop stiffness, N/m",
        ),
        dbl(
            "snake.stop_damping",
            d.stop_damping,
            0.0..=1e6,
            "end-stop damping, N·s/m",
        ),
        dbl(
            "snake.force_limit",
            d.force_limit,
            0.0..=1e7,
            "actuator capability ±, N",
        ),
        dbl(
            "snake.length_noise",
            d.length_noise,
            0.0..=1.0,
            "leg-length sensor noise σ, m",
        ),
        dbl(
            "snake.rate_noise",
            d.rate_noise,
            0.0..=100.0,
            "leg-rate noise σ, m/s",
        ),
        dbl(
            "snake.force_noise",
            d.force_noise,
            0.0..=1e5,
            "force-sensor noise σ, N",
        ),
        ParamSpec::int("snake.seed", d.seed as i64, 0..=i64::MAX, "noise seed").read_only(),
        dbl(
            "snake.step",
            d.step,
            1e-7..=1e-2,
            "RK4 substep, s (checked against the stability bound)",
        ),
        ParamSpec::double_array(
            "snake.initial_coeffs",
            d.initial_coeffs.to_vec(),
            Some(2),
            -10.0..=10.0,
            "initial arc [a1 rad, a2 stretch] (paper 000 Eq 20-21)",
        )
        .read_only(),
        ParamSpec::bool(
            "snake.brake_until_command",
            true,
            "hold the plates until the first valid command",
        )
        .read_only(),
    ]
}

/// The plant configuration from the `snake.*` parameters.
pub fn sim_config(t: &ParamTable) -> anyhow::Result<SnakePlantConfig> {
    let g = t.get_f64_array("snake.gravity")?;
    let a = t.get_f64_array("snake.initial_coeffs")?;
    Ok(SnakePlantConfig {
        modules: t.get_i64("snake.modules")? as usize,
        length: t.get_f64("snake.length")?,
        width: t.get_f64("snake.width")?,
        plate_mass: t.get_f64("snake.plate_mass")?,
        plate_inertia: t.get_f64("snake.plate_inertia")?,
        gravity: [g[0], g[1]],
        force_time_constant: t.get_f64("snake.force_lag")?,
        leg_damping: t.get_f64("snake.leg_damping")?,
        leg_stiffness: t.get_f64("snake.leg_stiffness")?,
        stroke_min: t.get_f64("snake.stroke_min")?,
        stroke_max: t.get_f64("snake.stroke_max")?,
        stop_stiffness: t.get_f64("snake.stop_stiffness")?,
        stop_damping: t.get_f64("snake.stop_damping")?,
        force_limit: t.get_f64("snake.force_limit")?,
        length_noise: t.get_f64("snake.length_noise")?,
        rate_noise: t.get_f64("snake.rate_noise")?,
        force_noise: t.get_f64("snake.force_noise")?,
        seed: t.get_i64("snake.seed")? as u64,
        step: t.get_f64("snake.step")?,
        initial_coeffs: [a[0], a[1]],
    })
}

/// Run the snake plant until SIGINT/SIGTERM (called by `fake_hardware` when `plant = snake`).
pub fn run(mut node: RosNode) -> anyhow::Result<()> {
    let cfg = node.params.read(sim_config)?;
    let brake = node
        .params
        .read(|t| t.get_bool("snake.brake_until_command"))?;
    let rate_hz = node.params.read(|t| t.get_f64("rate_hz"))?;
    let mut plant = SnakePlant::new(cfg).map_err(|e| anyhow::anyhow!("snake plant: {e}"))?;
    let legs = plant.legs();
    let names = NameIndex::new(snake_leg_names(cfg.modules));
    let lockstep = lockstep_settings(&node)?;
    let counters = Arc::new(NodeCounters::default());
    let state_pub = node.publisher::<JointStateOut>(topics::ACTUATOR_STATES)?;
    let marker_pub = node.publisher::<Marker>(topics::SHAPE_MARKER)?;
    let marker_every = (rate_hz / 30.0).round().max(1.0) as u64;
    let cmd_box = spawn_joint_input_dyn_timed(
        &mut node,
        topics::ACTUATOR_COMMANDS,
        names.clone(),
        Fields::EFFORT,
        counters.clone(),
        lockstep.as_ref().map(|l| (l.clock.clone(), COMMAND_INPUT)),
    )?;
    let params = node.params.clone();
    let loop_stop = Arc::new(AtomicBool::new(false));
    let guard_trips = Arc::new(AtomicU64::new(0));
    let braked = Arc::new(AtomicBool::new(brake));
    let lockstep_on = lockstep.is_some();
    let (handle, ls) = spawn_plant_loop(
        &mut node,
        LoopConfig {
            name: "snake_hw".into(),
            rate_hz,
        },
        loop_stop.clone(),
        lockstep,
        {
            let counters = counters.clone();
            let (guard_trips, braked) = (guard_trips.clone(), braked.clone());
            let mut live = LiveParams::new((Duration::from_millis(50), false));
            let mut command = vec![0.0; legs];
            let mut stamp: Option<Instant> = None;
            let mut seen = 0u64;
            let zero = vec![0.0; legs];
            let mut is_braked = brake;
            let names = SharedNames::new(names.names().to_vec());
            let mut last: Option<JointStateOut> = None;
            move |tick: &Tick| -> bool {
                if let Some(sent) = super::resend_on_repeat(tick, &last, &state_pub, &counters) {
                    return sent;
                }
                let (timeout, disconnect) = live.poll(&params, super::hardware_live);
                // under lock-step the command of the previous step is in the box (the runner waited for it): wait
                // for the lock rather than keep an older command
                let b = if lockstep_on {
                    cmd_box.lock().ok()
                } else {
                    cmd_box.try_lock().ok()
                };
                if let Some(b) = b {
                    if b.seq != seen {
                        seen = b.seq;
                        command.copy_from_slice(&b.effort);
                        stamp = b.stamp;
                    }
                }
                let fresh =
                    matches!(stamp, Some(s) if tick.now.saturating_duration_since(s) <= timeout);
                if is_braked && stamp.is_some() {
                    // brake released on the first valid command; the force loops settled on it against the brake
                    let _ = plant.set_actuator_forces(&command);
                    is_braked = false;
                    braked.store(false, Ordering::Relaxed);
                }
                // lock-step step 0 publishes the initial state; integration starts with the command answering it
                if !is_braked && tick.sim_ns != Some(0) {
                    let forces = if fresh { &command } else { &zero };
                    let _ = plant.step(tick.dt, forces);
                    guard_trips.store(plant.guard_trips(), Ordering::Relaxed);
                }
                counters.mode.store(u8::from(disconnect), Ordering::Relaxed);
                if disconnect {
                    return false;
                }
                if tick.index.is_multiple_of(marker_every) {
                    let points = plant
                        .plate_poses()
                        .iter()
                        .map(|q| Point {
                            x: q.x,
                            y: q.y,
                            z: 0.0,
                        })
                        .collect();
                    let m = Marker {
                        header: tick.header("snake_base"),
                        ns: "snake".into(),
                        kind: marker::LINE_STRIP,
                        action: marker::ADD,
                        scale: Vector3 {
                            x: 0.01,
                            y: 0.0,
                            z: 0.0,
                        },
                        color: ColorRGBA {
                            r: 0.9,
                            g: 0.5,
                            b: 0.1,
                            a: 1.0,
                        },
                        points,
                        ..Marker::default()
                    };
                    counters.record_publish(marker_pub.publish(m).is_ok());
                }
                let s = plant.measure();
                let msg = JointStateOut {
                    header: tick.header("snake_base"),
                    name: names.clone(),
                    position: s.lengths.to_vec(),
                    velocity: s.rates.to_vec(),
                    effort: s.forces.to_vec(),
                };
                if lockstep_on {
                    last = Some(msg.clone());
                }
                counters.record_publish(state_pub.publish(msg).is_ok());
                true
            }
        },
    )?;
    {
        let counters = counters.clone();
        let n = cfg.modules;
        diagnostics::spawn(
            &mut node,
            handle.stats.clone(),
            counters.clone(),
            move || {
                let g = guard_trips.load(Ordering::Relaxed);
                let mut values = vec![
                    ("modules".into(), n.to_string()),
                    ("legs".into(), (3 * n).to_string()),
                    ("braked".into(), braked.load(Ordering::Relaxed).to_string()),
                    ("guard_trips".into(), g.to_string()),
                ];
                values.extend(lockstep_values(&ls));
                diagnostics::hardware_status(&counters, "snake", values, g > 0)
            },
        )?;
    }
    node.wait_for_shutdown();
    loop_stop.store(true, Ordering::SeqCst);
    let _ = handle.join();
    drop(node);
    Ok(())
}
