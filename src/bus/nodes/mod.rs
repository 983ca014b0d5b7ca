//! The nodes: wiring of a controller or plant to its topics, parameters and the loop runner.
//! Each `src/bin/*.rs` main calls one `run(argv)` here.

pub mod backbone_setpoints;
pub mod boundary_damper;
pub mod continuum_torques;
pub mod fake_hardware;
pub mod rod_hardware;
pub mod shoulder_common;
pub mod shoulder_controller;
pub mod snake_hardware;

/// `use_sim_time` (the standard ROS parameter) of our controllers: start-up only.
pub fn use_sim_time_param() -> crate::bus::params::ParamSpec {
    crate::bus::params::ParamSpec::bool(
        "use_sim_time",
        false,
        "follow the lock-step fake hardware's sim time: one cycle per received step, stamps and timeouts in sim \
         time (start-up only)",
    )
    .read_only()
}

/// Actuator names of the hydraulic shoulder (`sensor_msgs/JointState.name`).
pub const SHOULDER_LEGS: [&str; 4] = ["leg1", "leg2", "leg3", "leg4"];

/// Actuator names of the rod's cable drive in its state messages: the motor (encoder angle, rate, torque) and the
/// load cell (differential cable tension in `effort`).
pub const ROD_STATE_JOINTS: [&str; 2] = ["motor", "cable_tension"];
/// Actuator names of the rod's commands (`effort` = motor torque N·m).
pub const ROD_COMMAND_JOINTS: [&str; 1] = ["motor"];

/// Topics of the rod system (paper 003), relative like the shoulder's.
pub mod rod_topics {
    /// `sensor_msgs/JointState`, fake hardware → damper: `motor` (θm rad, θ̇m rad/s, τm N·m), `cable_tension` (F N).
    pub const ACTUATOR_STATES: &str = "rod/actuator_states";
    /// `sensor_msgs/JointState`, damper → hardware: `motor` effort = τm N·m.
    pub const ACTUATOR_COMMANDS: &str = "rod/actuator_commands";
    /// `std_msgs/Float64`: tip-angle setpoint θd rad from outside (the damper's step sequence otherwise).
    pub const SETPOINT: &str = "rod/setpoint";
    /// `continuum_msgs/RodControllerState`.
    pub const CONTROLLER_STATE: &str = "rod/controller_state";
    /// `visualization_msgs/Marker`: the rod shape (LINE_STRIP), ~30 Hz.
    pub const SHAPE_MARKER: &str = "rod/shape_marker";
}

/// Topics of the snake (truss / continuum backbone) system, relative like the others.
pub mod snake_topics {
    /// `continuum_msgs/BackboneSetpoint`, backbone_setpoints → torques: the setpoint every control period.
    pub const BACKBONE_SETPOINT: &str = "snake/backbone_setpoint";
    /// `visualization_msgs/Marker`: the setpoint curve (LINE_STRIP), ~30 Hz.
    pub const BACKBONE_MARKER: &str = "snake/backbone_marker";
    /// `geometry_msgs/PointStamped`: an external tip goal (x, y m; z ignored).
    pub const TIP_GOAL: &str = "snake/tip_goal";
    /// `continuum_msgs/ModuleWrenches`, continuum_torques: per cut F, M, leg forces, compute time.
    pub const MODULE_WRENCHES: &str = "snake/module_wrenches";
    /// `sensor_msgs/JointState`, fake hardware → controller: `leg_1`..`leg_3n` (DESIGN.md numbering), position =
    /// leg length m, velocity = length rate m/s, effort = measured actuator force N (positive in compression).
    pub const ACTUATOR_STATES: &str = "snake/actuator_states";
    /// `sensor_msgs/JointState`, controller → hardware: `effort` = commanded leg forces N by name.
    pub const ACTUATOR_COMMANDS: &str = "snake/actuator_commands";
    /// `visualization_msgs/Marker`: LINE_STRIP through the plate centres (base first), frame `snake_base`, ~30 Hz.
    pub const SHAPE_MARKER: &str = "snake/shape_marker";
}

/// Actuator names of the truss snake's 3n legs, `leg_1`..`leg_3n` (DESIGN.md numbering: legs 3i−2, 3i−1, 3i belong
/// to module i).
pub fn snake_leg_names(modules: usize) -> Vec<String> {
    (1..=3 * modules).map(|k| format!("leg_{k}")).collect()
}

/// Topics of the shoulder system (relative: `-r __ns:=/x` moves them under `/x`).
pub mod shoulder_topics {
    /// `sensor_msgs/JointState`, fake hardware → controller: leg lengths m, rates m/s, measured forces N.
    pub const ACTUATOR_STATES: &str = "shoulder/actuator_states";
    /// `sensor_msgs/JointState`, controller → hardware: commanded forces N in `effort`.
    pub const ACTUATOR_COMMANDS: &str = "shoulder/actuator_commands";
    /// `continuum_msgs/ShoulderSetpoint`: desired angles, rates, accelerations.
    pub const SETPOINT: &str = "shoulder/setpoint";
    /// `continuum_msgs/ShoulderControllerState`.
    pub const CONTROLLER_STATE: &str = "shoulder/controller_state";
}

use crate::bus::diagnostics::NodeCounters;
use crate::bus::msgs::JointState;
use crate::bus::node::{RosNode, Throttle};
use crate::bus::rt::Latest;
use crate::bus::sim_time::{Cycles, SimClock, CLOCK_TOPIC, WATCH_INPUT};
use crate::bus::validate::{self, Fields, JointArrays, NameIndex};
use std::sync::Arc;
use std::sync::Mutex;
use std::time::Instant;

/// Subscribe to a `JointState` input of the loop: validate every message against the actuator `names` and the
/// required `fields`, hand valid ones to the loop thread through `slot`, drop and count the others (with a
/// warning at most every 2 s).
pub fn spawn_joint_input<const N: usize>(
    node: &mut RosNode,
    topic: &str,
    names: [&'static str; N],
    fields: Fields,
    slot: Arc<Latest<JointArrays<N>>>,
    counters: Arc<NodeCounters>,
) -> anyhow::Result<()> {
    spawn_joint_input_timed(node, topic, names, fields, slot, counters, None)
}

/// [`spawn_joint_input`] that, under sim time (`sim` = the node's clock and this input's index), stores each
/// message at the sim instant of its header stamp and reports it to the clock (a message whose stamp is no sim
/// time is dropped and counted); `None` = wall clock (arrival time).
pub fn spawn_joint_input_timed<const N: usize>(
    node: &mut RosNode,
    topic: &str,
    names: [&'static str; N],
    fields: Fields,
    slot: Arc<Latest<JointArrays<N>>>,
    counters: Arc<NodeCounters>,
    sim: Option<(Arc<SimClock>, usize)>,
) -> anyhow::Result<()> {
    let warn = Throttle::new(std::time::Duration::from_secs(2));
    let what = topic.to_string();
    node.spawn_subscription::<JointState, _>(topic, move |m, _| {
        match validate::joint_state(&m, &names, fields) {
            Ok(j) => match &sim {
                None => slot.store(j),
                Some((clock, k)) => {
                    // stored before the clock hears of it: a runner woken by `arrive` finds the value
                    let Some(at) = m.header.stamp.as_nanos().map(|ns| clock.instant(ns)) else {
                        counters.drop_input();
                        warn.warn(|| format!("dropped a message on {what}: stamp is no sim time"));
                        return;
                    };
                    slot.store_at(j, at);
                    clock.arrive(*k, &m.header.stamp);
                }
            },
            Err(e) => {
                counters.drop_input();
                warn.warn(|| format!("dropped a message on {what}: {e}"));
            }
        }
    })
}

/// The latest valid JointState of a run-time number of actuators (ordered by the expected names), written by the
/// subscription and `try_lock`ed by the loop (which copies it out when `seq` changed).
#[derive(Debug, Clone, Default)]
pub struct DynJoints {
    /// Positions.
    pub position: Vec<f64>,
    /// Velocities.
    pub velocity: Vec<f64>,
    /// Efforts.
    pub effort: Vec<f64>,
    /// Arrival of the latest valid message.
    pub stamp: Option<Instant>,
    /// Valid messages so far.
    pub seq: u64,
}

/// [`spawn_joint_input`] for inputs whose size is known only at run time (the truss snake's 3n legs): validated
/// by [`validate::joint_state_dyn`] against `names`, valid ones copied into the returned box, the others dropped
/// and counted (warning at most every 2 s). No allocation per message after the first.
pub fn spawn_joint_input_dyn(
    node: &mut RosNode,
    topic: &str,
    names: NameIndex,
    fields: Fields,
    counters: Arc<NodeCounters>,
) -> anyhow::Result<Arc<Mutex<DynJoints>>> {
    spawn_joint_input_dyn_timed(node, topic, names, fields, counters, None)
}

/// [`spawn_joint_input_dyn`] with sim time as in [`spawn_joint_input_timed`]: `stamp` is the sim instant of the
/// header stamp, and the clock hears of the message after the box holds it.
pub fn spawn_joint_input_dyn_timed(
    node: &mut RosNode,
    topic: &str,
    names: NameIndex,
    fields: Fields,
    counters: Arc<NodeCounters>,
    sim: Option<(Arc<SimClock>, usize)>,
) -> anyhow::Result<Arc<Mutex<DynJoints>>> {
    let n = names.len();
    let slot = Arc::new(Mutex::new(DynJoints {
        position: vec![0.0; n],
        velocity: vec![0.0; n],
        effort: vec![0.0; n],
        ..DynJoints::default()
    }));
    let out = slot.clone();
    let warn = Throttle::new(std::time::Duration::from_secs(2));
    let what = topic.to_string();
    let (mut p, mut v, mut e) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut order = Vec::with_capacity(n);
    node.spawn_subscription::<JointState, _>(topic, move |m, _| {
        match validate::joint_state_dyn(&m, &names, fields, &mut p, &mut v, &mut e, &mut order) {
            Ok(()) => {
                let at = match &sim {
                    None => Instant::now(),
                    Some((clock, _)) => match m.header.stamp.as_nanos() {
                        Some(ns) => clock.instant(ns),
                        None => {
                            counters.drop_input();
                            warn.warn(|| {
                                format!("dropped a message on {what}: stamp is no sim time")
                            });
                            return;
                        }
                    },
                };
                if let Ok(mut b) = slot.lock() {
                    b.position.copy_from_slice(&p);
                    b.velocity.copy_from_slice(&v);
                    b.effort.copy_from_slice(&e);
                    b.stamp = Some(at);
                    b.seq += 1;
                }
                if let Some((clock, k)) = &sim {
                    clock.arrive(*k, &m.header.stamp);
                }
            }
            Err(err) => {
                counters.drop_input();
                warn.warn(|| format!("dropped a message on {what}: {err}"));
            }
        }
    })?;
    Ok(out)
}

/// The cycles of a controller: real time, or under `use_sim_time` one cycle per step of `inputs` of `clock` —
/// and then also `/clock` on [`WATCH_INPUT`], so that a plant that stops sending states (sim time still running)
/// puts the controller in its safe state as under the wall clock ([`Cycles::watch_clock`]).
pub fn controller_cycles(
    node: &mut RosNode,
    use_sim_time: bool,
    clock: &Arc<SimClock>,
    inputs: &[usize],
    counters: &Arc<NodeCounters>,
) -> anyhow::Result<Cycles> {
    let cycles = Cycles::new(use_sim_time, clock, inputs, &node.shutdown);
    if !use_sim_time {
        return Ok(cycles);
    }
    let (c, counters) = (clock.clone(), counters.clone());
    node.spawn_subscription::<crate::bus::msgs::Clock, _>(CLOCK_TOPIC, move |m, _| {
        if c.arrive(WATCH_INPUT, &m.clock).is_none() {
            counters.drop_input();
        }
    })?;
    Ok(cycles.watch_clock(WATCH_INPUT))
}

/// The run-time parameters every fake hardware reads each cycle: (`command_timeout`, `simulate_disconnect`).
pub fn hardware_live(
    t: &crate::bus::params::ParamTable,
) -> Result<(std::time::Duration, bool), crate::bus::params::ParamError> {
    Ok((
        std::time::Duration::from_secs_f64(t.get_f64("command_timeout")?),
        t.get_bool("simulate_disconnect")?,
    ))
}

/// Lock-step re-send of a hardware loop: on a `repeat` tick (the command of this step was lost) publish the
/// cached state of the step again — not a new measurement — and return `Some(published?)`; `None` otherwise.
pub fn resend_on_repeat<M: crate::bus::msgs::RosMessage + Clone + 'static>(
    tick: &crate::bus::rt::Tick,
    last: &Option<M>,
    publisher: &crate::bus::node::CountedPublisher<M>,
    counters: &NodeCounters,
) -> Option<bool> {
    if !tick.repeat {
        return None;
    }
    if let Some(m) = last {
        counters.record_publish(publisher.publish(m.clone()).is_ok());
    }
    Some(last.is_some())
}
