//! The `shoulder` plant of `fake_hardware` (`plant: shoulder`): simulated hydraulic legs that close the loop
//! over ROS 2 topics, like ros2_control's `mock_components`, but with real dynamics ([`ShoulderPlant`], paper 004).
//!
//! - subscribes `shoulder/actuator_commands` (JointState leg1..leg4, effort = commanded leg forces N); a command
//!   older than `command_timeout` is replaced by zero force (valves centred);
//! - integrates the true dynamics (its own mass properties, `mass_scale` mismatch, hydraulic force lag, LVDT
//!   noise) for one period per cycle and publishes `shoulder/actuator_states` (lengths m, rates m/s, measured
//!   forces N);
//! - fault switches: `simulate_disconnect` stops publishing (the controller must go to its safe state);
//!   `lvdt_offset` adds a per-leg offset to the measured lengths (the controller must flag the FK residual).

use crate::bus::msgs::JointState;
use crate::bus::nodes::shoulder_common::{ShoulderInertiaParams, ShoulderModelParams};
use crate::bus::nodes::{publish_state, shoulder_topics as topics, SHOULDER_LEGS};
use crate::bus::runner::{Cycle, Io, Latest, Need, NodeLogic, Role};
use crate::bus::topic::Pub;
use crate::bus::validate::{self, Fields};
use crate::control::shoulder::ShoulderMeasurement;
use crate::declare_params;
use crate::math::{Vec3, Vec4};
use crate::sim::shoulder::{ShoulderPlant, ShoulderPlantConfig};
use crate::sim::PlantMode;
use std::sync::Arc;

fn d() -> ShoulderPlantConfig {
    ShoulderPlantConfig::default()
}

declare_params! {
    /// Parameters of the shoulder plant (besides the runner's `rate_hz`, `command_timeout`, `lockstep`, ...).
    pub struct ShoulderHardwareParams {
        #[ro] mass_scale: f64 [0.1, 10.0] = d().mass_scale, "true mass and inertia = plant.* × mass_scale (model mismatch)";
        #[ro] force_lag: f64 [0.0, 1.0] = d().force_time_constant, "hydraulic force-loop time constant, s";
        #[ro] leg_damping: f64 [0.0, 1e6] = d().leg_damping, "viscous damping of each leg, N·s/m";
        #[ro] length_noise: f64 [0.0, 1e-2] = d().length_noise, "LVDT noise σ, m";
        #[ro] rate_noise: f64 [0.0, 1.0] = d().rate_noise, "leg-rate noise σ, m/s";
        #[ro] force_noise: f64 [0.0, 1e3] = d().force_noise, "force-sensor noise σ, N";
        #[ro] force_limit: f64 [1.0, 1e6] = d().force_limit, "actuator capability ±, N";
        #[ro] substep: f64 [1e-6, 1e-2] = d().step, "RK4 step inside each period, s";
        #[ro] seed: u64 = d().seed, "noise seed";
        #[ro] initial_angles: [f64; 3] [-0.5, 0.5] = [0.0; 3], "initial platform angles, rad";
        lvdt_offset: [f64; 4] [-0.1, 0.1] = [0.0; 4], "per-leg LVDT offset, m (fault injection)";
    }
    groups { plant: ShoulderInertiaParams }
    flatten { model: ShoulderModelParams }
}

/// The node (see the module docs).
pub struct ShoulderHardwareNode {
    plant: ShoulderPlant,
    cmd: Arc<Latest<Vec4>>,
    state_pub: Pub<JointState>,
    msg: JointState,
    meas: ShoulderMeasurement,
}

impl NodeLogic for ShoulderHardwareNode {
    type Params = ShoulderHardwareParams;
    type Mode = PlantMode;
    const NAME: &'static str = "fake_hardware";
    const THREAD: &'static str = "shoulder_hw";
    const ROLE: Role = Role::Plant("shoulder");

    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self> {
        let cfg = ShoulderPlantConfig {
            model: p.model.model(&p.plant)?,
            mass_scale: p.mass_scale,
            force_time_constant: p.force_lag,
            leg_damping: p.leg_damping,
            length_noise: p.length_noise,
            rate_noise: p.rate_noise,
            force_noise: p.force_noise,
            force_limit: p.force_limit,
            step: p.substep,
            seed: p.seed,
            initial_angles: Vec3::from(p.initial_angles),
            length_offset: Vec4::from(p.lvdt_offset),
            ..ShoulderPlantConfig::default()
        };
        let plant = ShoulderPlant::new(cfg).map_err(|e| anyhow::anyhow!("plant: {e}"))?;
        let cmd = io.input(
            topics::ACTUATOR_COMMANDS,
            Need::Primary,
            |m: &JointState| {
                validate::joint_state(m, &SHOULDER_LEGS, Fields::EFFORT)
                    .map(|j| Vec4::from(j.effort))
            },
        )?;
        let mut msg = JointState {
            name: SHOULDER_LEGS.iter().map(|s| s.to_string()).collect(),
            position: vec![0.0; 4],
            velocity: vec![0.0; 4],
            effort: vec![0.0; 4],
            ..JointState::default()
        };
        msg.header.frame_id = "shoulder_base".into();
        Ok(ShoulderHardwareNode {
            plant,
            cmd,
            state_pub: io.reply_publisher(topics::ACTUATOR_STATES)?,
            msg,
            meas: ShoulderMeasurement::default(),
        })
    }

    fn reconfigure(&mut self, p: &Self::Params) {
        self.plant.set_length_offset(Vec4::from(p.lvdt_offset));
    }

    fn cycle(&mut self, c: &mut Cycle) -> PlantMode {
        let cmd = self.cmd.load();
        let _ = c.plant(
            &mut self.plant,
            cmd.as_ref().map(|s| (&s.value, s.stamp)),
            &mut self.meas,
        );
        if c.disconnect {
            return PlantMode::Disconnected;
        }
        self.msg.header.stamp = c.stamp();
        self.msg
            .position
            .copy_from_slice(self.meas.lengths.as_slice());
        self.msg
            .velocity
            .copy_from_slice(self.meas.rates.as_slice());
        self.msg.effort.copy_from_slice(self.meas.forces.as_slice());
        // A plant never publishes a non-finite state (as the rod and snake hardware).
        if !publish_state(&self.state_pub, &self.msg) {
            return PlantMode::StepFailed;
        }
        PlantMode::Running
    }
}
