//! The `rod` plant of `fake_hardware` (`plant: rod`): the cable-driven spring-steel rod of paper 003 simulated in
//! real time ([`RodSim`]: large-deflection Cosserat rod, implicit midpoint, the motor reflected at the tip).
//!
//! - subscribes `rod/actuator_commands` (JointState, name `motor`, `effort` = motor torque τm N·m); a command older
//!   than `command_timeout` is replaced by zero torque;
//! - advances the rod by one control period per cycle (`rod.step` sub-steps) and publishes `rod/actuator_states`
//!   (JointState at the control rate): `motor` — position θm rad (encoder), velocity θ̇m rad/s, effort τm N·m
//!   applied; `cable_tension` — effort F N (the load cell's differential tension), position and velocity 0;
//! - publishes the rod shape as `rod/shape_marker` (`visualization_msgs/Marker`, LINE_STRIP through the nodes, frame
//!   `rod_base`, m) at ~30 Hz for RViz;
//! - a step that fails keeps the last good state (counted in `integration_errors`); a state with a non-finite
//!   value is never published.

use crate::bus::msgs::{ColorRGBA, JointState, Marker};
use crate::bus::nodes::{
    line_strip, publish_state, rod_topics as topics, ROD_COMMAND_JOINTS, ROD_STATE_JOINTS,
};
use crate::bus::runner::{Cycle, Io, Latest, Need, NodeLogic, Role};
use crate::bus::topic::Pub;
use crate::bus::validate::{self, Fields};
use crate::declare_params;
use crate::sim::rod::{RodSim, RodSimConfig};
use crate::sim::{Plant, PlantMode, RodReadout};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

fn d() -> RodSimConfig {
    RodSimConfig::default()
}

declare_params! {
    /// `rod.*`: the simulated rod (the drive and material are the paper's testbed and the documented motor of
    /// `model::rod::DriveParams::default`).
    pub struct RodSimParams {
        #[ro] elements: usize [2, 400] = d().elements, "rod elements N";
        #[ro] step: f64 [1e-6, 1e-3] = d().step, "implicit-midpoint step, s (divides the period)";
        #[ro] structural_damping: f64 [0.0, 1e3] = d().structural_damping, "mass-proportional damping α, 1/s";
    }
}

declare_params! {
    /// Parameters of the rod plant (besides the runner's `rate_hz`, `command_timeout`, `lockstep`, ...).
    pub struct RodHardwareParams {}
    groups { rod: RodSimParams }
}

/// The node (see the module docs).
pub struct RodHardwareNode {
    sim: RodSim,
    cmd: Arc<Latest<f64>>,
    state_pub: Pub<JointState>,
    marker_pub: Pub<Marker>,
    msg: JointState,
    marker: Marker,
    marker_every: u64,
    readout: RodReadout,
    integration_errors: Arc<AtomicU64>,
}

impl NodeLogic for RodHardwareNode {
    type Params = RodHardwareParams;
    type Mode = PlantMode;
    const NAME: &'static str = "fake_hardware";
    const THREAD: &'static str = "rod_hw";
    const ROLE: Role = Role::Plant("rod");

    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self> {
        let cfg = RodSimConfig {
            elements: p.rod.elements,
            step: p.rod.step,
            structural_damping: p.rod.structural_damping,
            ..RodSimConfig::default()
        };
        let period = io.period();
        let substeps = (period / cfg.step).round().max(1.0);
        if (substeps * cfg.step - period).abs() > 1e-9 {
            anyhow::bail!(
                "parameter `rod.step` = {} must divide the control period 1/rate_hz = {period} s",
                cfg.step
            );
        }
        let sim = RodSim::new(cfg).map_err(|e| anyhow::anyhow!("rod plant: {e}"))?;
        let cmd = io.input(
            topics::ACTUATOR_COMMANDS,
            Need::Primary,
            |m: &JointState| {
                validate::joint_state(m, &ROD_COMMAND_JOINTS, Fields::EFFORT).map(|j| j.effort[0])
            },
        )?;
        let mut msg = JointState {
            name: ROD_STATE_JOINTS.iter().map(|s| s.to_string()).collect(),
            position: vec![0.0; 2],
            velocity: vec![0.0; 2],
            effort: vec![0.0; 2],
            ..JointState::default()
        };
        msg.header.frame_id = "rod_base".into();
        let color = ColorRGBA {
            r: 0.2,
            g: 0.5,
            b: 0.9,
            a: 1.0,
        };
        let mut node = RodHardwareNode {
            marker: line_strip("rod_base", "rod", 0.004, color, cfg.elements + 1),
            marker_every: (1.0 / (30.0 * period)).round().max(1.0) as u64,
            sim,
            cmd,
            state_pub: io.reply_publisher(topics::ACTUATOR_STATES)?,
            marker_pub: io.publisher(topics::SHAPE_MARKER)?,
            msg,
            readout: RodReadout::default(),
            integration_errors: io.diag_counter("integration_errors"),
        };
        // the readout of the initial (straight, resting) rod
        node.sim.update(0.0, 0.0, None, &mut node.readout)?;
        Ok(node)
    }

    fn cycle(&mut self, c: &mut Cycle) -> PlantMode {
        let cmd = self.cmd.load();
        let mut mode = PlantMode::Running;
        if c.plant(
            &mut self.sim,
            cmd.as_ref().map(|s| (&s.value, s.stamp)),
            &mut self.readout,
        )
        .is_err()
        {
            self.integration_errors.fetch_add(1, Ordering::Relaxed);
            mode = PlantMode::StepFailed;
        }
        if c.disconnect {
            return PlantMode::Disconnected;
        }
        if c.tick.index.is_multiple_of(self.marker_every) {
            // the rod shape at ~30 Hz: the clamped base, then x, y of every nodal triple
            self.marker.header.stamp = c.stamp();
            for (pt, n) in self.marker.points[1..]
                .iter_mut()
                .zip(self.sim.positions().chunks_exact(3))
            {
                pt.x = n[0];
                pt.y = n[1];
            }
            self.marker_pub.publish(&self.marker);
        }
        let r = &self.readout;
        self.msg.header.stamp = c.stamp();
        self.msg.position[0] = r.motor_angle;
        self.msg.velocity[0] = r.motor_rate;
        self.msg.effort[0] = r.motor_torque;
        self.msg.effort[1] = r.tension;
        if !publish_state(&self.state_pub, &self.msg) {
            self.integration_errors.fetch_add(1, Ordering::Relaxed);
            mode = PlantMode::StepFailed;
        }
        mode
    }
}
