//! Executable `fake_hardware`: simulated actuators that close the loop over ROS 2 topics, like ros2_control's
//! `mock_components`, but with real dynamics. It only dispatches: the `plant` parameter (read from its
//! `--ros-args` alone, before any node exists) picks the plant node, which declares its own parameters:
//! `shoulder` ([`shoulder_hardware`](crate::bus::nodes::shoulder_hardware), paper 004), `rod`
//! ([`rod_hardware`](crate::bus::nodes::rod_hardware), paper 003) or `snake`
//! ([`snake_hardware`](crate::bus::nodes::snake_hardware), paper 000) or `spatial`
//! ([`spatial_hardware`](crate::bus::nodes::spatial_hardware), the 6-DOF Stewart plate chain).
//!
//! Every plant runs in real time (one period per cycle of the wall clock) or, with `lockstep: true`, as the source
//! of sim time: step k publishes `/clock` = t_k and the states stamped t_k, waits for the command stamped t_k, then
//! integrates one period with it ([`crate::bus::sim_time`]); the sensor noise is seeded, so a lock-step run is
//! deterministic. Controllers follow it with `use_sim_time: true`.

use crate::bus::nodes::rod_hardware::RodHardwareNode;
use crate::bus::nodes::shoulder_hardware::ShoulderHardwareNode;
use crate::bus::nodes::snake_hardware::SnakeHardwareNode;
use crate::bus::nodes::spatial_hardware::SpatialHardwareNode;
use crate::bus::params::{load_param_file, ParamValue};
use crate::bus::process::Process;
use crate::bus::runner::{self, Running};
use anyhow::anyhow;
use std::sync::Arc;

/// The plants `fake_hardware` can simulate.
pub const PLANTS: [&str; 4] = ["shoulder", "rod", "snake", "spatial"];

/// The `plant` parameter of this node as its `--ros-args` set it (params files, then `-p`), default `shoulder`;
/// an error names a value that is not one of [`PLANTS`].
pub fn plant_of(argv: &[String]) -> anyhow::Result<String> {
    let args = crate::bus::ros_args::parse(argv.iter().cloned()).map_err(|e| anyhow!("{e}"))?;
    let fqn = args.node_fqn("fake_hardware");
    let mut plant = None;
    for f in &args.params_files {
        for (name, value, _) in load_param_file(f, &fqn).map_err(|e| anyhow!("node {fqn}: {e}"))? {
            if name == "plant" {
                plant = Some(value);
            }
        }
    }
    for (name, value) in &args.params {
        if name == "plant" {
            plant = Some(value.clone());
        }
    }
    match plant {
        None => Ok("shoulder".into()),
        Some(ParamValue::Str(s)) if PLANTS.contains(&s.as_str()) => Ok(s),
        Some(v) => Err(anyhow!(
            "node {fqn}: parameter `plant` = {v} is not one of {PLANTS:?}"
        )),
    }
}

/// Starts the plant node `argv` asks for in `process`.
pub fn start(process: &Arc<Process>, argv: Vec<String>) -> anyhow::Result<Running> {
    match plant_of(&argv)?.as_str() {
        "rod" => runner::start::<RodHardwareNode>(process, argv),
        "snake" => runner::start::<SnakeHardwareNode>(process, argv),
        "spatial" => runner::start::<SpatialHardwareNode>(process, argv),
        _ => runner::start::<ShoulderHardwareNode>(process, argv),
    }
}

/// Runs the plant node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    match plant_of(&argv)?.as_str() {
        "rod" => runner::run_main::<RodHardwareNode>(argv),
        "snake" => runner::run_main::<SnakeHardwareNode>(argv),
        "spatial" => runner::run_main::<SpatialHardwareNode>(argv),
        _ => runner::run_main::<ShoulderHardwareNode>(argv),
    }
}
