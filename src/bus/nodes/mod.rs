//! The nodes: what each controller and plant owns — its parameters, topics, the compute ↔ wire conversion —
//! on the node runner ([`crate::bus::runner`]). Each `src/bin/*.rs` main calls one `run(argv)` here;
//! [`starter`] gives the container its nodes by executable name.

pub mod backbone_setpoints;
pub mod boundary_damper;
pub mod continuum_torques;
pub mod fake_hardware;
pub mod rod_hardware;
pub mod shoulder_common;
pub mod shoulder_controller;
pub mod shoulder_hardware;
pub mod snake_hardware;
pub mod spatial_common;
pub mod spatial_hardware;
pub mod spatial_setpoints;
pub mod spatial_torques;

use crate::bus::msgs::{ColorRGBA, JointState, Marker, Point, Vector3};
use crate::bus::runner::{self, Starter};
use crate::bus::topic::Pub;

/// The executables a container can host, by name (as in launch files).
pub const EXECUTABLES: [&str; 7] = [
    "fake_hardware",
    "shoulder_controller",
    "boundary_damper",
    "backbone_setpoints",
    "continuum_torques",
    "spatial_setpoints",
    "spatial_torques",
];

/// How a container starts the node of executable `exe`.
pub fn starter(exe: &str) -> Option<Starter> {
    Some(match exe {
        "fake_hardware" => fake_hardware::start,
        "shoulder_controller" => runner::start::<shoulder_controller::ShoulderControllerNode>,
        "boundary_damper" => runner::start::<boundary_damper::BoundaryDamperNode>,
        "backbone_setpoints" => runner::start::<backbone_setpoints::BackboneSetpointsNode>,
        "continuum_torques" => runner::start::<continuum_torques::ContinuumTorquesNode>,
        "spatial_setpoints" => runner::start::<spatial_setpoints::SpatialSetpointsNode>,
        "spatial_torques" => runner::start::<spatial_torques::SpatialTorquesNode>,
        _ => return None,
    })
}

/// Publishes a plant's state message only if every value is finite: a plant never publishes a non-finite state
/// (the runner marks the period a failed step). Returns whether it was published.
pub fn publish_state(p: &Pub<JointState>, m: &JointState) -> bool {
    let ok = state_is_finite(m);
    if ok {
        p.publish(m);
    }
    ok
}

/// Whether every position, velocity and effort of a plant's state is finite (what [`publish_state`] requires).
pub fn state_is_finite(m: &JointState) -> bool {
    [&m.position, &m.velocity, &m.effort]
        .iter()
        .all(|v| v.iter().all(|x| x.is_finite()))
}

/// A LINE_STRIP marker for RViz with `points` preallocated points (filled in place each time it is sent).
pub fn line_strip(frame: &str, ns: &str, width: f64, color: ColorRGBA, points: usize) -> Marker {
    let mut m = Marker {
        ns: ns.into(),
        kind: crate::bus::msgs::marker::LINE_STRIP,
        action: crate::bus::msgs::marker::ADD,
        scale: Vector3 {
            x: width,
            y: 0.0,
            z: 0.0,
        },
        color,
        points: vec![Point::default(); points],
        ..Marker::default()
    };
    m.header.frame_id = frame.into();
    m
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

/// Splits a container's command line `--node EXE ARGS... --node EXE ARGS...` into (executable, its argv).
pub fn container_nodes(argv: Vec<String>) -> anyhow::Result<Vec<(String, Vec<String>)>> {
    let mut nodes: Vec<(String, Vec<String>)> = Vec::new();
    let mut it = argv.into_iter();
    while let Some(a) = it.next() {
        if a == "--node" {
            let exe = it
                .next()
                .ok_or_else(|| anyhow::anyhow!("`--node` needs an executable name"))?;
            nodes.push((exe, Vec::new()));
        } else if let Some((_, args)) = nodes.last_mut() {
            args.push(a);
        } else {
            anyhow::bail!("expected `--node EXE [ARGS...]`, got `{a}`");
        }
    }
    if nodes.is_empty() {
        anyhow::bail!("no node given: continuum_container --node EXE [ARGS...] [--node ...]");
    }
    Ok(nodes)
}

/// Runs the nodes of a container command line (see [`container_nodes`]) in one process until SIGINT/SIGTERM.
pub fn run_container(argv: Vec<String>) -> anyhow::Result<()> {
    let mut nodes = Vec::new();
    for (exe, args) in container_nodes(argv)? {
        let start = starter(&exe).ok_or_else(|| {
            anyhow::anyhow!("`{exe}` is not one of the container's executables {EXECUTABLES:?}")
        })?;
        nodes.push((start, args));
    }
    runner::container(nodes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_with_any_non_finite_value_is_refused() {
        let m = JointState {
            position: vec![0.1, 0.2],
            velocity: vec![0.0, -1.0],
            effort: vec![5.0, 6.0],
            ..JointState::default()
        };
        assert!(state_is_finite(&m));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for field in 0..3 {
                for i in 0..2 {
                    let mut b = m.clone();
                    [&mut b.position, &mut b.velocity, &mut b.effort][field][i] = bad;
                    assert!(
                        !state_is_finite(&b),
                        "{bad} in field {field} entry {i} passed"
                    );
                }
            }
        }
    }
}
