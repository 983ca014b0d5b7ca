//! The `snake` plant of `fake_hardware` (`plant: snake`): the planar variable-geometry-truss snake of paper 000
//! §2.3.2 simulated in real time ([`SnakePlant`]: n free rigid plates on 3n force-controlled legs, RK4).
//!
//! - subscribes `snake/actuator_commands` (JointState, names `leg_1`..`leg_3n`, any order or empty = that order,
//!   `effort` = commanded leg forces N, positive in compression); messages with non-finite values, the wrong size or
//!   unknown/repeated names are dropped and counted; a command older than `command_timeout` is replaced by zero
//!   force (passive legs);
//! - advances the plant by one control period per cycle and publishes `snake/actuator_states` (JointState at the
//!   control rate, frame `snake_base`): position = leg length m, velocity = length rate m/s, effort = measured
//!   actuator force N, each with the configured sensor noise;
//! - publishes the plate centres as `snake/shape_marker` (LINE_STRIP, base first, frame `snake_base`) at ~30 Hz;
//! - `snake.brake_until_command` (default true): the legs are braked (plates held at the initial pose, nothing
//!   integrated) until the first valid command arrives; the force loops are then taken as settled on that command
//!   (they pressurised against the brake), so a gravity-balancing first command holds the pose.

use crate::bus::msgs::{ColorRGBA, JointState, Marker};
use crate::bus::nodes::{line_strip, publish_state, snake_leg_names, snake_topics as topics};
use crate::bus::runner::{Cycle, DynInput, DynJoints, Io, Need, NodeLogic, Role};
use crate::bus::topic::Pub;
use crate::bus::validate::{Fields, NameIndex};
use crate::declare_params;
use crate::sim::snake::{SnakePlant, SnakePlantConfig, SnakeReadout};
use crate::sim::PlantMode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

fn d() -> SnakePlantConfig {
    SnakePlantConfig::default()
}

declare_params! {
    /// `snake.*`: the simulated truss snake (defaults [`SnakePlantConfig::default`]; the ranges are coarse,
    /// [`SnakePlantConfig::validate`] checks the physics, e.g. the step's stability, at start-up).
    pub struct SnakeSimParams {
        #[ro] modules: usize [1, 10000] = d().modules, "truss modules n (3n legs)";
        #[ro] length: f64 [1e-3, 1e5] = d().length, "backbone length L at stretch 1, m";
        #[ro] width: f64 [1e-4, 100.0] = d().width, "face width w, m";
        #[ro] plate_mass: f64 [1e-6, 1e4] = d().plate_mass, "plate mass, kg";
        #[ro] plate_inertia: f64 [1e-12, 1e4] = d().plate_inertia, "plate inertia about its centre, kg·m²";
        #[ro] gravity: [f64; 2] [-100.0, 100.0] = d().gravity, "gravity in the snake's plane, m/s²";
        #[ro] force_lag: f64 [0.0, 10.0] = d().force_time_constant, "actuator force-loop time constant, s (0 = ideal)";
        #[ro] leg_damping: f64 [0.0, 1e6] = d().leg_damping, "passive leg damping, N·s/m";
        #[ro] leg_stiffness: f64 [0.0, 1e9] = d().leg_stiffness, "passive parallel spring about the initial length, N/m";
        #[ro] stroke_min: f64 [0.01, 1.0] = d().stroke_min, "stroke minimum × straight leg length";
        #[ro] stroke_max: f64 [1.0, 100.0] = d().stroke_max, "stroke maximum × straight leg length";
        #[ro] stop_stiffness: f64 [0.0, 1e9] = d().stop_stiffness, "end-stop stiffness, N/m";
        #[ro] stop_damping: f64 [0.0, 1e6] = d().stop_damping, "end-stop damping, N·s/m";
        #[ro] force_limit: f64 [0.0, 1e7] = d().force_limit, "actuator capability ±, N";
        #[ro] length_noise: f64 [0.0, 1.0] = d().length_noise, "leg-length sensor noise σ, m";
        #[ro] rate_noise: f64 [0.0, 100.0] = d().rate_noise, "leg-rate noise σ, m/s";
        #[ro] force_noise: f64 [0.0, 1e5] = d().force_noise, "force-sensor noise σ, N";
        #[ro] seed: u64 = d().seed, "noise seed";
        #[ro] step: f64 [1e-7, 1e-2] = d().step, "RK4 substep, s (checked against the stability bound)";
        #[ro] initial_coeffs: [f64; 2] [-10.0, 10.0] = d().initial_coeffs, "initial arc [a1 rad, a2 stretch] (paper 000 Eq 20-21)";
        #[ro] brake_until_command: bool = true, "hold the plates until the first valid command";
    }
}

impl SnakeSimParams {
    /// The plant configuration.
    pub fn config(&self) -> SnakePlantConfig {
        SnakePlantConfig {
            modules: self.modules,
            length: self.length,
            width: self.width,
            plate_mass: self.plate_mass,
            plate_inertia: self.plate_inertia,
            gravity: self.gravity,
            force_time_constant: self.force_lag,
            leg_damping: self.leg_damping,
            leg_stiffness: self.leg_stiffness,
            stroke_min: self.stroke_min,
            stroke_max: self.stroke_max,
            stop_stiffness: self.stop_stiffness,
            stop_damping: self.stop_damping,
            force_limit: self.force_limit,
            length_noise: self.length_noise,
            rate_noise: self.rate_noise,
            force_noise: self.force_noise,
            seed: self.seed,
            step: self.step,
            initial_coeffs: self.initial_coeffs,
        }
    }
}

declare_params! {
    /// Parameters of the snake plant (besides the runner's `rate_hz`, `command_timeout`, `lockstep`, ...).
    pub struct SnakeHardwareParams {}
    groups { snake: SnakeSimParams }
}

/// The node (see the module docs).
pub struct SnakeHardwareNode {
    plant: SnakePlant,
    cmd_in: Arc<DynInput>,
    cmd: DynJoints,
    state_pub: Pub<JointState>,
    marker_pub: Pub<Marker>,
    msg: JointState,
    marker: Marker,
    marker_every: u64,
    readout: SnakeReadout,
    braked: bool,
    lockstep: bool,
    guard_trips: Arc<AtomicU64>,
    braked_diag: Arc<AtomicU64>,
}

impl NodeLogic for SnakeHardwareNode {
    type Params = SnakeHardwareParams;
    type Mode = PlantMode;
    const NAME: &'static str = "fake_hardware";
    const THREAD: &'static str = "snake_hw";
    const ROLE: Role = Role::Plant("snake");

    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self> {
        let cfg = p.snake.config();
        let plant = SnakePlant::new(cfg).map_err(|e| anyhow::anyhow!("snake plant: {e}"))?;
        let legs = plant.legs();
        let names = snake_leg_names(cfg.modules);
        let cmd_in = io.joint_input_dyn(
            topics::ACTUATOR_COMMANDS,
            Need::Primary,
            NameIndex::new(names.clone()),
            Fields::EFFORT,
        )?;
        let mut msg = JointState {
            name: names,
            position: vec![0.0; legs],
            velocity: vec![0.0; legs],
            effort: vec![0.0; legs],
            ..JointState::default()
        };
        msg.header.frame_id = "snake_base".into();
        let color = ColorRGBA {
            r: 0.9,
            g: 0.5,
            b: 0.1,
            a: 1.0,
        };
        io.diag_counter("modules")
            .store(cfg.modules as u64, Ordering::Relaxed);
        io.diag_counter("legs")
            .store(legs as u64, Ordering::Relaxed);
        let braked_diag = io.diag_counter("braked");
        braked_diag.store(u64::from(p.snake.brake_until_command), Ordering::Relaxed);
        Ok(SnakeHardwareNode {
            marker: line_strip("snake_base", "snake", 0.01, color, cfg.modules + 1),
            marker_every: (1.0 / (30.0 * io.period())).round().max(1.0) as u64,
            cmd_in,
            cmd: DynJoints {
                position: vec![0.0; legs],
                velocity: vec![0.0; legs],
                effort: vec![0.0; legs],
                ..Default::default()
            },
            state_pub: io.reply_publisher(topics::ACTUATOR_STATES)?,
            marker_pub: io.publisher(topics::SHAPE_MARKER)?,
            msg,
            readout: SnakeReadout::new(legs),
            braked: p.snake.brake_until_command,
            lockstep: io.sim_time(),
            guard_trips: io.diag_counter("guard_trips"),
            braked_diag,
            plant,
        })
    }

    fn cycle(&mut self, c: &mut Cycle) -> PlantMode {
        // under lock-step the command of the previous step is in the box (the runner waited for it): wait for the
        // lock rather than keep an older command
        self.cmd_in.read_into(&mut self.cmd, self.lockstep);
        if self.braked && self.cmd.stamp.is_some() {
            // brake released on the first valid command; the force loops settled on it against the brake
            let _ = self.plant.set_actuator_forces(&self.cmd.effort);
            self.braked = false;
            self.braked_diag.store(0, Ordering::Relaxed);
        }
        let mut mode = if self.braked {
            // held: nothing integrated, the sensors still read
            c.integrate = false;
            PlantMode::Braked
        } else {
            PlantMode::Running
        };
        let cmd = self.cmd.stamp.map(|at| (&self.cmd.effort[..], at));
        if c.plant(&mut self.plant, cmd, &mut self.readout).is_err() {
            mode = PlantMode::StepFailed;
        }
        self.guard_trips
            .store(self.plant.guard_trips(), Ordering::Relaxed);
        if c.disconnect {
            return PlantMode::Disconnected;
        }
        if c.tick.index.is_multiple_of(self.marker_every) {
            self.marker.header.stamp = c.stamp();
            for (pt, q) in self.marker.points.iter_mut().zip(self.plant.plate_poses()) {
                pt.x = q.x;
                pt.y = q.y;
            }
            self.marker_pub.publish(&self.marker);
        }
        let r = &self.readout;
        self.msg.header.stamp = c.stamp();
        self.msg.position.copy_from_slice(&r.lengths);
        self.msg.velocity.copy_from_slice(&r.rates);
        self.msg.effort.copy_from_slice(&r.forces);
        if !publish_state(&self.state_pub, &self.msg) {
            mode = PlantMode::StepFailed;
        }
        mode
    }
}
