//! Node `fake_hardware`: simulated actuators that close the loop over ROS 2 topics, like ros2_control's
//! `mock_components`, but with real dynamics. Which plant it simulates comes from the `plant` parameter:
//! `shoulder` (the hydraulic shoulder of paper 004, below), `rod` (the cable-driven spring-steel rod of
//! paper 003, [`crate::bus::nodes::rod_hardware`]) or `snake` (the planar truss snake of paper 000,
//! [`crate::bus::nodes::snake_hardware`]).
//!
//! Shoulder plant: subscribes `shoulder/actuator_commands` (JointState leg1..leg4, effort = commanded leg
//! forces N), integrates the true dynamics (its own mass properties, `mass_scale` mismatch, hydraulic force
//! lag, LVDT noise) for one period per loop cycle, publishes `shoulder/actuator_states` (lengths m, rates m/s,
//! measured forces N). A command older than `command_timeout` is replaced by zero force (valves centred).
//! Fault switches: `simulate_disconnect` stops publishing (the controller must go to its safe state);
//! `lvdt_offset` adds a per-leg offset to the measured lengths (the controller must flag the FK residual).
//!
//! `lockstep: true` (every plant, start-up only): instead of the wall-clock loop, step k publishes `/clock` = t_k and
//! the states stamped t_k, waits for the command stamped t_k, then integrates one period with it
//! ([`crate::bus::sim_time`]); the sensor noise is seeded (`seed`, `snake.seed`), so a lock-step run is
//! deterministic. Controllers follow it with `use_sim_time: true`.

use crate::bus::diagnostics::{self, NodeCounters};
use crate::bus::msgs::{Clock, JointState};
use crate::bus::node::{LiveParams, NodeSpec, RosNode};
use crate::bus::nodes::shoulder_common::{model_from_params, model_params};
use crate::bus::nodes::{shoulder_topics as topics, spawn_joint_input_timed, SHOULDER_LEGS};
use crate::bus::params::{ParamSpec, ParamTable};
use crate::bus::rt::{spawn_loop, Latest, LoopConfig, LoopHandle, Tick};
use crate::bus::sim_time::{spawn_lockstep, LockstepOptions, LockstepStats, SimClock, CLOCK_TOPIC};
use crate::bus::validate::{self, Fields};
use crate::math::{Vec3, Vec4};
use crate::sim::shoulder::{ShoulderPlant, ShoulderPlantConfig};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Parameters of the node.
pub fn param_specs() -> Vec<ParamSpec> {
    let d = ShoulderPlantConfig::default();
    let mut p = vec![
        ParamSpec::string(
            "plant",
            "shoulder",
            &["shoulder", "rod", "snake"],
            "which plant to simulate",
        )
        .read_only(),
        ParamSpec::double(
            "rate_hz",
            1000.0,
            1.0..=10000.0,
            "publish rate = integration period, Hz",
        )
        .read_only(),
        ParamSpec::double(
            "mass_scale",
            d.mass_scale,
            0.1..=10.0,
            "true mass and inertia = plant.* × mass_scale (model mismatch)",
        )
        .read_only(),
        ParamSpec::double(
            "force_lag",
            d.force_time_constant,
            0.0..=1.0,
            "hydraulic force-loop time constant, s",
        )
        .read_only(),
        ParamSpec::double(
            "leg_damping",
            d.leg_damping,
            0.0..=1e6,
            "viscous damping of each leg, N·s/m",
        )
        .read_only(),
        ParamSpec::double(
            "length_noise",
            d.length_noise,
            0.0..=1e-2,
            "LVDT noise σ, m",
        )
        .read_only(),
        ParamSpec::double(
            "rate_noise",
            d.rate_noise,
            0.0..=1.0,
            "leg-rate noise σ, m/s",
        )
        .read_only(),
        ParamSpec::double(
            "force_noise",
            d.force_noise,
            0.0..=1e3,
            "force-sensor noise σ, N",
        )
        .read_only(),
        ParamSpec::double(
            "force_limit",
            d.force_limit,
            1.0..=1e6,
            "actuator capability ±, N",
        )
        .read_only(),
        ParamSpec::double(
            "substep",
            d.step,
            1e-6..=1e-2,
            "RK4 step inside each period, s",
        )
        .read_only(),
        ParamSpec::int("seed", d.seed as i64, 0..=i64::MAX, "noise seed").read_only(),
        ParamSpec::double_array(
            "initial_angles",
            vec![0.0; 3],
            Some(3),
            -0.5..=0.5,
            "initial platform angles, rad",
        )
        .read_only(),
        ParamSpec::double(
            "command_timeout",
            0.05,
            0.001..=10.0,
            "age of a command after which zero force is applied, s",
        ),
        ParamSpec::bool(
            "lockstep",
            false,
            "lock-step simulation: publish /clock, advance one period only on the command stamped with the \
             current step (controllers with use_sim_time: true follow it); false = real time",
        )
        .read_only(),
        ParamSpec::double(
            "lockstep_timeout",
            0.1,
            0.001..=60.0,
            "lock-step: wall time to wait for a step's command before re-sending the step (counted in \
             /diagnostics `lockstep_timeouts`; sim time does not advance meanwhile), s",
        )
        .read_only(),
        ParamSpec::bool(
            "simulate_disconnect",
            false,
            "stop publishing actuator states (fault injection)",
        ),
        ParamSpec::double_array(
            "lvdt_offset",
            vec![0.0; 4],
            Some(4),
            -0.1..=0.1,
            "per-leg LVDT offset, m (fault injection)",
        ),
    ];
    p.extend(model_params("plant"));
    p.extend(crate::bus::nodes::rod_hardware::param_specs());
    p.extend(crate::bus::nodes::snake_hardware::param_specs());
    p
}

fn plant_config(t: &ParamTable) -> anyhow::Result<ShoulderPlantConfig> {
    let a = t.get_f64_array("initial_angles")?;
    Ok(ShoulderPlantConfig {
        model: model_from_params(t, "plant")?,
        mass_scale: t.get_f64("mass_scale")?,
        force_time_constant: t.get_f64("force_lag")?,
        leg_damping: t.get_f64("leg_damping")?,
        length_noise: t.get_f64("length_noise")?,
        rate_noise: t.get_f64("rate_noise")?,
        force_noise: t.get_f64("force_noise")?,
        force_limit: t.get_f64("force_limit")?,
        step: t.get_f64("substep")?,
        seed: t.get_i64("seed")? as u64,
        initial_angles: Vec3::new(a[0], a[1], a[2]),
        ..ShoulderPlantConfig::default()
    })
}

/// Run the node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    let spec = NodeSpec {
        default_name: "fake_hardware",
        params: param_specs(),
        check: None,
    };
    let mut node = RosNode::start(spec, argv)?;
    let plant_name = node
        .params
        .read(|t| t.get_str("plant").map(str::to_string))?;
    match plant_name.as_str() {
        "rod" => return crate::bus::nodes::rod_hardware::run(node),
        "snake" => return crate::bus::nodes::snake_hardware::run(node),
        _ => {}
    }
    let cfg = node.params.read(plant_config)?;
    let mut plant = ShoulderPlant::new(cfg).map_err(|e| anyhow::anyhow!("plant: {e}"))?;
    let rate_hz = node.params.read(|t| t.get_f64("rate_hz"))?;
    let lockstep = lockstep_settings(&node)?;
    let counters = Arc::new(NodeCounters::default());
    let cmd_slot = Arc::new(Latest::<validate::JointArrays<4>>::new());
    let state_pub = node.publisher::<JointState>(topics::ACTUATOR_STATES)?;
    spawn_joint_input_timed(
        &mut node,
        topics::ACTUATOR_COMMANDS,
        SHOULDER_LEGS,
        Fields::EFFORT,
        cmd_slot.clone(),
        counters.clone(),
        lockstep.as_ref().map(|l| (l.clock.clone(), COMMAND_INPUT)),
    )?;
    let params = node.params.clone();
    let loop_stop = Arc::new(AtomicBool::new(false));
    let keep = lockstep.is_some();
    let (handle, ls) = spawn_plant_loop(
        &mut node,
        LoopConfig {
            name: "shoulder_hw".into(),
            rate_hz,
        },
        loop_stop.clone(),
        lockstep,
        {
            let counters = counters.clone();
            let mut live = LiveParams::new((Duration::from_millis(50), false, Vec4::zeros()));
            let names: Vec<String> = SHOULDER_LEGS.iter().map(|s| s.to_string()).collect();
            let mut last: Option<JointState> = None;
            move |tick: &Tick| -> bool {
                if let Some(sent) = super::resend_on_repeat(tick, &last, &state_pub, &counters) {
                    return sent;
                }
                let (timeout, disconnect, offset) = live.poll(&params, |t| {
                    let (to, dc) = super::hardware_live(t)?;
                    let o = t.get_f64_array("lvdt_offset")?;
                    Ok::<_, crate::bus::params::ParamError>((
                        to,
                        dc,
                        Vec4::new(o[0], o[1], o[2], o[3]),
                    ))
                });
                let cmd = cmd_slot.load();
                let forces = match cmd {
                    Some(c) if tick.now.saturating_duration_since(c.stamp) <= timeout => {
                        Vec4::from(c.value.effort)
                    }
                    _ => Vec4::zeros(),
                };
                counters.mode.store(u8::from(disconnect), Ordering::Relaxed);
                plant.set_length_offset(offset);
                // lock-step step 0 publishes the initial state; integration starts with the command answering it
                if tick.sim_ns != Some(0) {
                    plant.step(tick.dt, &forces);
                }
                if disconnect {
                    return false;
                }
                let m = plant.measure();
                let lengths = m.lengths;
                let msg = JointState {
                    header: tick.header("shoulder_base"),
                    name: names.clone(),
                    position: lengths.as_slice().to_vec(),
                    velocity: m.rates.as_slice().to_vec(),
                    effort: m.forces.as_slice().to_vec(),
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
                diagnostics::hardware_status(&counters, "shoulder", lockstep_values(&ls), false)
            },
        )?;
    }
    node.wait_for_shutdown();
    loop_stop.store(true, Ordering::SeqCst);
    let _ = handle.join();
    drop(node);
    Ok(())
}

/// The input index of the hardware's command in its [`SimClock`] (lock-step).
pub const COMMAND_INPUT: usize = 0;

/// Lock-step settings of a `fake_hardware` node: its sim clock and the command wait.
pub struct Lockstep {
    /// The clock its command input reports to.
    pub clock: Arc<SimClock>,
    /// `lockstep_timeout`.
    pub timeout: Duration,
}

/// `Some` when the node's `lockstep` parameter is true.
pub fn lockstep_settings(node: &RosNode) -> anyhow::Result<Option<Lockstep>> {
    let (on, to) = node.params.read(|t| -> anyhow::Result<(bool, f64)> {
        Ok((t.get_bool("lockstep")?, t.get_f64("lockstep_timeout")?))
    })?;
    Ok(on.then(|| Lockstep {
        clock: SimClock::new(),
        timeout: Duration::from_secs_f64(to),
    }))
}

/// The loop of a plant: the wall-clock runner, or with `lockstep` the lock-step runner publishing `/clock`
/// ([`spawn_lockstep`]). `body` returns whether it published a state (false while a disconnect is simulated).
pub fn spawn_plant_loop<F>(
    node: &mut RosNode,
    cfg: LoopConfig,
    stop: Arc<AtomicBool>,
    lockstep: Option<Lockstep>,
    mut body: F,
) -> anyhow::Result<(LoopHandle, Option<Arc<LockstepStats>>)>
where
    F: FnMut(&Tick) -> bool + Send + 'static,
{
    let Some(l) = lockstep else {
        return Ok((
            spawn_loop(cfg, stop, move |t| {
                body(t);
            })?,
            None,
        ));
    };
    let clock_pub = node.publisher::<Clock>(CLOCK_TOPIC)?;
    log::info!(
        "lock-step simulation: /clock from 0, one period per command (re-sent after {:.3} s without one)",
        l.timeout.as_secs_f64()
    );
    let (h, ls) = spawn_lockstep(
        cfg,
        stop,
        l.clock,
        LockstepOptions {
            timeout: l.timeout,
            command_input: COMMAND_INPUT,
        },
        move |t| {
            let _ = clock_pub.publish(Clock { clock: t });
        },
        body,
    )?;
    Ok((h, Some(ls)))
}

/// The lock-step figures for `/diagnostics` (none in real time): steps, sim time, timeouts.
pub fn lockstep_values(ls: &Option<Arc<LockstepStats>>) -> Vec<(String, String)> {
    match ls {
        None => vec![],
        Some(l) => vec![
            ("lockstep".into(), "true".into()),
            (
                "lockstep_steps".into(),
                l.steps.load(Ordering::Relaxed).to_string(),
            ),
            (
                "lockstep_timeouts".into(),
                l.timeouts.load(Ordering::Relaxed).to_string(),
            ),
        ],
    }
}
