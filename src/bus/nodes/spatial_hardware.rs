//! The `spatial` plant of `fake_hardware` (`plant: spatial`): the spatial Stewart snake simulated in real time
//! ([`SpatialPlant`]: n rigid plates with six degrees of freedom each, joined by six force-controlled legs per module
//! in the 6-6 zig-zag of [`crate::model::dynamics::spatial`], gravity, force lag, leg end stops, RK4 with the step
//! bound checked at start-up).
//!
//! - subscribes `spatial/actuator_commands` (JointState, names `leg_1`..`leg_6n`, any order or empty = that order,
//!   `effort` = commanded leg forces N, positive in compression); messages with non-finite values, the wrong size or
//!   unknown/repeated names are dropped and counted; a command older than `command_timeout` is replaced by zero
//!   force (passive legs);
//! - advances the plant by one control period per cycle and publishes `spatial/actuator_states` (JointState at the
//!   control rate, frame `spatial_base`): position = leg length m, velocity = length rate m/s, effort = measured
//!   actuator force N, each with the configured sensor noise;
//! - publishes at ~30 Hz `spatial/shape_marker` (LINE_STRIP through the plate centres, base first) and
//!   `spatial/legs_marker` (LINE_LIST: every leg joint to joint, and each plate's joint hexagon), frame
//!   `spatial_base`;
//! - `spatial.brake_until_command` (default true): the plates are held at the initial pose until the first valid
//!   command; the force loops are then taken as settled on that command (as the planar snake's hardware).

use crate::bus::msgs::{marker, ColorRGBA, JointState, Marker, Point, Vector3};
use crate::bus::nodes::spatial_common::{
    spatial_leg_names, spatial_topics as topics, StewartParams,
};
use crate::bus::nodes::{line_strip, publish_state};
use crate::bus::runner::{Cycle, DynInput, DynJoints, Io, Need, NodeLogic, Role};
use crate::bus::topic::Pub;
use crate::bus::validate::{Fields, NameIndex};
use crate::declare_params;
use crate::math::Vec3;
use crate::sim::spatial::{SpatialPlant, SpatialPlantConfig, SpatialReadout};
use crate::sim::PlantMode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

fn d() -> SpatialPlantConfig {
    SpatialPlantConfig::default()
}

declare_params! {
    /// `spatial.*`: the simulated spatial snake (defaults [`SpatialPlantConfig::default`]; the ranges are coarse,
    /// [`SpatialPlantConfig::validate`] checks the physics, e.g. the step's stability, at start-up).
    pub struct SpatialSimParams {
        #[ro] modules: usize [1, 10000] = d().modules, "Stewart modules n (6n legs), module length 1/n m";
        #[ro] plate_mass: f64 [1e-6, 1e4] = d().plate_mass, "plate mass, kg";
        #[ro] plate_inertia: [f64; 2] [1e-12, 1e4] = d().plate_inertia, "plate inertia [axial, transverse] about its centre, kg·m²";
        #[ro] gravity: [f64; 3] [-100.0, 100.0] = d().gravity, "gravity in the base frame, m/s²";
        #[ro] force_lag: f64 [0.0, 10.0] = d().force_time_constant, "actuator force-loop time constant, s (0 = ideal)";
        #[ro] leg_damping: f64 [0.0, 1e6] = d().leg_damping, "passive leg damping, N·s/m";
        #[ro] leg_stiffness: f64 [0.0, 1e9] = d().leg_stiffness, "passive parallel spring about the initial length, N/m";
        #[ro] stroke_min: f64 [0.01, 1.0] = d().stroke_min, "stroke minimum × straight leg length";
        #[ro] stroke_max: f64 [1.0, 100.0] = d().stroke_max, "stroke maximum × straight leg length";
        #[ro] stop_stiffness: f64 [0.0, 1e9] = d().stop_stiffness, "end-stop stiffness, N/m";
        #[ro] stop_damping: f64 [0.0, 1e6] = d().stop_damping, "end-stop damping, N·s/m";
        #[ro] force_limit: f64 [0.0, 1e7] = d().stewart.force_limit, "actuator capability ±, N";
        #[ro] length_noise: f64 [0.0, 1.0] = d().length_noise, "leg-length sensor noise σ, m";
        #[ro] rate_noise: f64 [0.0, 100.0] = d().rate_noise, "leg-rate noise σ, m/s";
        #[ro] force_noise: f64 [0.0, 1e5] = d().force_noise, "force-sensor noise σ, N";
        #[ro] seed: u64 = d().seed, "noise seed";
        #[ro] step: f64 [1e-7, 1e-2] = d().step, "RK4 substep, s (checked against the stability bound)";
        #[ro] initial_coeffs: [f64; 4] [-100.0, 100.0] = d().initial_coeffs, "initial helix [ω1, ω2, ω3 rad, ε]";
        #[ro] brake_until_command: bool = true, "hold the plates until the first valid command";
    }
}

declare_params! {
    /// Parameters of the spatial plant (besides the runner's `rate_hz`, `command_timeout`, `lockstep`, ...).
    pub struct SpatialHardwareParams {}
    groups { spatial: SpatialSimParams, stewart: StewartParams }
}

impl SpatialHardwareParams {
    /// The plant configuration.
    pub fn config(&self) -> SpatialPlantConfig {
        let s = &self.spatial;
        SpatialPlantConfig {
            modules: s.modules,
            plate_mass: s.plate_mass,
            plate_inertia: s.plate_inertia,
            stewart: self.stewart.config(s.force_limit),
            gravity: s.gravity,
            force_time_constant: s.force_lag,
            leg_damping: s.leg_damping,
            leg_stiffness: s.leg_stiffness,
            stroke_min: s.stroke_min,
            stroke_max: s.stroke_max,
            stop_stiffness: s.stop_stiffness,
            stop_damping: s.stop_damping,
            length_noise: s.length_noise,
            rate_noise: s.rate_noise,
            force_noise: s.force_noise,
            seed: s.seed,
            step: s.step,
            initial_coeffs: s.initial_coeffs,
        }
    }
}

/// The node (see the module docs).
pub struct SpatialHardwareNode {
    plant: SpatialPlant,
    cmd_in: Arc<DynInput>,
    cmd: DynJoints,
    state_pub: Pub<JointState>,
    shape_pub: Pub<Marker>,
    legs_pub: Pub<Marker>,
    msg: JointState,
    shape: Marker,
    legs_marker: Marker,
    offsets: [(Vec3, Vec3); 6],
    marker_every: u64,
    readout: SpatialReadout,
    braked: bool,
    lockstep: bool,
    guard_trips: Arc<AtomicU64>,
    braked_diag: Arc<AtomicU64>,
}

impl NodeLogic for SpatialHardwareNode {
    type Params = SpatialHardwareParams;
    type Mode = PlantMode;
    const NAME: &'static str = "fake_hardware";
    const THREAD: &'static str = "spatial_hw";
    const ROLE: Role = Role::Plant("spatial");

    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self> {
        let cfg = p.config();
        let plant = SpatialPlant::new(cfg).map_err(|e| anyhow::anyhow!("spatial plant: {e}"))?;
        let legs = plant.legs();
        let names = spatial_leg_names(cfg.modules);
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
        msg.header.frame_id = "spatial_base".into();
        let orange = ColorRGBA {
            r: 0.9,
            g: 0.5,
            b: 0.1,
            a: 1.0,
        };
        let grey = ColorRGBA {
            r: 0.6,
            g: 0.6,
            b: 0.7,
            a: 1.0,
        };
        // joint offsets in the plate body frames (base joint of leg k on the proximal plate, top joint on the distal)
        let st = cfg.stewart;
        let mut offsets = [(Vec3::zeros(), Vec3::zeros()); 6];
        for (k, o) in offsets.iter_mut().enumerate() {
            let (phi, psi) = st.angles(k);
            *o = (
                Vec3::new(0.0, phi.cos(), phi.sin()) * st.base_radius,
                Vec3::new(0.0, psi.cos(), psi.sin()) * st.top_radius,
            );
        }
        let n = cfg.modules;
        // 2 points per leg, 12 per plate hexagon (base plate included)
        let mut legs_marker = Marker {
            ns: "spatial_legs".into(),
            kind: marker::LINE_LIST,
            action: marker::ADD,
            scale: Vector3 {
                x: 0.002,
                y: 0.0,
                z: 0.0,
            },
            color: grey,
            points: vec![Point::default(); 2 * legs + 12 * (n + 1)],
            ..Marker::default()
        };
        legs_marker.header.frame_id = "spatial_base".into();
        io.diag_counter("modules")
            .store(n as u64, Ordering::Relaxed);
        io.diag_counter("legs")
            .store(legs as u64, Ordering::Relaxed);
        let braked_diag = io.diag_counter("braked");
        braked_diag.store(u64::from(p.spatial.brake_until_command), Ordering::Relaxed);
        Ok(SpatialHardwareNode {
            shape: line_strip("spatial_base", "spatial", 0.01, orange, n + 1),
            legs_marker,
            offsets,
            marker_every: (1.0 / (30.0 * io.period())).round().max(1.0) as u64,
            cmd_in,
            cmd: DynJoints {
                position: vec![0.0; legs],
                velocity: vec![0.0; legs],
                effort: vec![0.0; legs],
                ..Default::default()
            },
            state_pub: io.reply_publisher(topics::ACTUATOR_STATES)?,
            shape_pub: io.publisher(topics::SHAPE_MARKER)?,
            legs_pub: io.publisher(topics::LEGS_MARKER)?,
            msg,
            readout: SpatialReadout::new(legs),
            braked: p.spatial.brake_until_command,
            lockstep: io.sim_time(),
            guard_trips: io.diag_counter("guard_trips"),
            braked_diag,
            plant,
        })
    }

    fn cycle(&mut self, c: &mut Cycle) -> PlantMode {
        // under lock-step the command of the previous step is in the box (the runner waited for it)
        self.cmd_in.read_into(&mut self.cmd, self.lockstep);
        if self.braked && self.cmd.stamp.is_some() {
            // brake released on the first valid command; the force loops settled on it against the brake
            let _ = self.plant.set_actuator_forces(&self.cmd.effort);
            self.braked = false;
            self.braked_diag.store(0, Ordering::Relaxed);
        }
        let mut mode = if self.braked {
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
            self.publish_markers(c);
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

impl SpatialHardwareNode {
    fn publish_markers(&mut self, c: &Cycle) {
        let stamp = c.stamp();
        let put = |pt: &mut Point, v: Vec3| (pt.x, pt.y, pt.z) = (v.x, v.y, v.z);
        let frames = self.plant.plate_frames();
        self.shape.header.stamp = stamp;
        for (pt, f) in self.shape.points.iter_mut().zip(frames) {
            put(pt, f.position);
        }
        self.legs_marker.header.stamp = stamp;
        let pts = &mut self.legs_marker.points;
        let mut j = 0;
        for w in frames.windows(2) {
            for (pb, pt) in &self.offsets {
                put(&mut pts[j], w[0].position + w[0].rotation * pb);
                put(&mut pts[j + 1], w[1].position + w[1].rotation * pt);
                j += 2;
            }
        }
        // each plate's joint hexagon: its top joints (from the proximal module) for the moving plates, the base
        // joints for plate 0
        for (i, f) in frames.iter().enumerate() {
            for k in 0..6 {
                let (a, b) = if i == 0 {
                    (self.offsets[k].0, self.offsets[(k + 1) % 6].0)
                } else {
                    (self.offsets[k].1, self.offsets[(k + 1) % 6].1)
                };
                put(&mut pts[j], f.position + f.rotation * a);
                put(&mut pts[j + 1], f.position + f.rotation * b);
                j += 2;
            }
        }
        self.shape_pub.publish(&self.shape);
        self.legs_pub.publish(&self.legs_marker);
    }
}
