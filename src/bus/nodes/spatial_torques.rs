//! Node `spatial_torques`: projected continuum torques for every Stewart module of the spatial snake at the control
//! rate ([`SpatialLoop`]: paper 000 §3-4 in the spatial form of paper 002 §2.3.2; the helix in closed form,
//! [`crate::model::dynamics::helix`]), read → update → write on the loop thread.
//!
//! - subscribes `spatial/backbone_setpoint` (`continuum_msgs/SpatialSetpoint`: parametrization helix or
//!   spatial_modal, coefficients with exact rates and accelerations; its `module_count` and Stewart geometry must
//!   equal this node's, else it is dropped and counted) and `spatial/actuator_states` (JointState `leg_1`..`leg_6n`:
//!   lengths m, rates m/s, measured forces N);
//! - publishes `spatial/actuator_commands` (JointState efforts N = continuum feed-forward + PD on the 6n leg length
//!   and rate errors, stamped with the leg state it answers; `feedforward: false` for PD alone) and
//!   `spatial/module_wrenches` (per cut F, N, the model's leg forces, desired legs, flags, error, compute time);
//! - safety through the runner's guard, as `continuum_torques`: no command before the first setpoint and state
//!   (MODE_WAITING: the hardware keeps its brake); stale leg states or `enabled = false` → the static gravity load of
//!   the last setpoint pose without feedback (MODE_SAFE / MODE_DISABLED); a stale setpoint → its last pose held
//!   still with PD (MODE_HOLD); every command finite and within ±`force_limit`.
//!
//! `use_sim_time: true`: one cycle per step of the lock-step fake hardware, on the leg states **and** the setpoint
//! stamped with that step's sim time.

use crate::bus::declared::NamedEnum;
use crate::bus::msgs::{
    JointState, SpatialModuleWrenches, SpatialSetpoint as SetpointMsg, Vector3,
};
use crate::bus::node::Throttle;
use crate::bus::nodes::continuum_torques::FfModel;
use crate::bus::nodes::spatial_common::{
    spatial_leg_names, spatial_topics as topics, StewartParams,
};
use crate::bus::runner::{
    set_text, AnswerStamp, Cycle, DynInput, DynJoints, ErrorGauge, Io, Latest, Need, NodeLogic,
    Role,
};
use crate::bus::topic::Pub;
use crate::bus::validate::{Fields, NameIndex};
use crate::control::spatial::{
    spatial_coeff_count, SpatialControllerConfig, SpatialJet, SpatialLoop, SpatialLoopInput,
    SpatialLoopMode, SpatialLoopOutput, SpatialSetpoint,
};
use crate::math::Vec3;
use crate::model::dynamics::spatial::StewartConfig;
use crate::{declare_params, node_modes};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

declare_params! {
    /// Parameters of `spatial_torques` (besides the runner's `rate_hz`, `enabled`, `state_timeout`, ...). Mass
    /// defaults are those of the spatial fake hardware.
    pub struct SpatialTorquesParams {
        #[ro] modules: usize [1, 10000] = 20, "number of modules n (6n legs)";
        #[ro] plate_mass: f64 [0.0, 1e4] = crate::sim::spatial::SpatialPlantConfig::default().plate_mass, "mass of each plate, kg (ρ = n·m per unit s)";
        #[ro] payload_mass: f64 [0.0, 1e4] = 0.0, "tip payload mass, kg";
        #[ro] gravity: [f64; 3] [-1e3, 1e3] = [0.0, 0.0, -9.81], "gravity in the base frame, m/s²";
        #[ro] force_limit: f64 [1e-6, 1e7] = 1000.0, "leg force limit ±, N";
        feedforward: bool = true, "continuum feed-forward on (false = PD alone, for comparison)";
        model: FfModel = FfModel::Continuum, "feed-forward model: continuum (closed form for helix), quadrature, newton_euler (point-mass plates)";
        kp: f64 [0.0, 1e7] = 2000.0, "leg-length stiffness, N/m";
        kd: f64 [0.0, 1e6] = 15.0, "leg-rate damping, N·s/m";
        setpoint_timeout: f64 [0.001, 10.0] = 0.1, "age of the setpoint after which its last pose is held still, s";
    }
    groups { stewart: StewartParams }
}

node_modes!(SpatialLoopMode {
    Waiting = (0, "waiting", OK, "waiting"),
    Active = (1, "active", OK, "active"),
    Hold = (2, "hold", WARN, "hold"),
    Safe = (3, "safe", WARN, "safe", fault),
    Disabled = (4, "disabled", OK, "disabled"),
});

/// Validates a setpoint message for `n` modules of geometry `st`.
fn check_setpoint(
    m: &SetpointMsg,
    n: usize,
    st: &StewartConfig,
) -> Result<SpatialSetpoint, String> {
    let k = spatial_coeff_count(m.parametrization)
        .ok_or_else(|| format!("unknown parametrization {}", m.parametrization))?;
    if m.module_count as usize != n {
        return Err(format!(
            "module_count {} differs from this node's `modules` {n}",
            m.module_count
        ));
    }
    for (field, got, want) in [
        ("base_radius", m.base_radius, st.base_radius),
        ("top_radius", m.top_radius, st.top_radius),
        ("base_half_angle", m.base_half_angle, st.base_half_angle),
        ("top_half_angle", m.top_half_angle, st.top_half_angle),
    ] {
        if (got - want).abs() > 1e-9 * want.abs() || got.is_nan() {
            return Err(format!(
                "{field} {got} differs from this node's `stewart.{field}` {want}"
            ));
        }
    }
    let mut jet = SpatialJet::default();
    for (name, src, dst) in [
        ("coefficients", &m.coefficients, &mut jet.a),
        ("rates", &m.rates, &mut jet.ad),
        ("accelerations", &m.accelerations, &mut jet.add),
    ] {
        if src.len() != k {
            return Err(format!("`{name}` has {} entries, expected {k}", src.len()));
        }
        if let Some(v) = src.iter().find(|v| !v.is_finite()) {
            return Err(format!("`{name}` holds a non-finite value {v}"));
        }
        dst[..k].copy_from_slice(src);
    }
    Ok(SpatialSetpoint {
        code: m.parametrization,
        jet,
    })
}

/// The node (see the module docs).
pub struct SpatialTorquesNode {
    ctl: SpatialLoop,
    cfg: SpatialControllerConfig,
    p: SpatialTorquesParams,
    states: Arc<DynInput>,
    st: DynJoints,
    setpoint: Arc<Latest<SpatialSetpoint>>,
    cmd_pub: Pub<JointState>,
    mw_pub: Pub<SpatialModuleWrenches>,
    cmd: JointState,
    mw: SpatialModuleWrenches,
    input: SpatialLoopInput,
    out: SpatialLoopOutput,
    sim: bool,
    error: Arc<ErrorGauge>,
    answer: AnswerStamp,
    singular: Arc<AtomicU64>,
    refusals: Arc<AtomicU64>,
    warn: Throttle,
}

impl NodeLogic for SpatialTorquesNode {
    type Params = SpatialTorquesParams;
    type Mode = SpatialLoopMode;
    const NAME: &'static str = "spatial_torques";
    const THREAD: &'static str = "spatial_tq";
    const ROLE: Role = Role::Controller;

    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self> {
        let n = p.modules;
        let stewart = p.stewart.config(p.force_limit);
        let cfg = SpatialControllerConfig {
            modules: n,
            stewart,
            plate_mass: p.plate_mass,
            payload_mass: p.payload_mass,
            gravity: Vec3::from(p.gravity),
            kp: p.kp,
            kd: p.kd,
            force_limit: p.force_limit,
            feedforward: p.feedforward,
            model: p.model.into(),
        };
        let ctl = SpatialLoop::new(cfg).map_err(|e| anyhow::anyhow!("parameters: {e}"))?;
        let names = spatial_leg_names(n);
        let states = io.joint_input_dyn(
            topics::ACTUATOR_STATES,
            Need::Primary,
            NameIndex::new(names.clone()),
            Fields::STATE,
        )?;
        let setpoint = io.input(
            topics::BACKBONE_SETPOINT,
            Need::Step,
            move |m: &SetpointMsg| check_setpoint(m, n, &stewart),
        )?;
        let legs = 6 * n;
        let mut cmd = JointState {
            name: names,
            effort: vec![0.0; legs],
            ..JointState::default()
        };
        cmd.header.frame_id = "spatial_base".into();
        let mut mw = SpatialModuleWrenches {
            module_count: n as u32,
            force: vec![Vector3::default(); n],
            moment: vec![Vector3::default(); n],
            leg_forces: vec![0.0; legs],
            desired_lengths: vec![0.0; legs],
            desired_rates: vec![0.0; legs],
            cut_status: vec![0; n],
            ..SpatialModuleWrenches::default()
        };
        mw.header.frame_id = "spatial_base".into();
        Ok(SpatialTorquesNode {
            ctl,
            cfg,
            p: p.clone(),
            states,
            st: DynJoints {
                position: vec![0.0; legs],
                velocity: vec![0.0; legs],
                effort: vec![0.0; legs],
                ..Default::default()
            },
            setpoint,
            cmd_pub: io.reply_publisher(topics::ACTUATOR_COMMANDS)?,
            mw_pub: io.publisher(topics::MODULE_WRENCHES)?,
            cmd,
            mw,
            input: SpatialLoopInput::new(n),
            out: SpatialLoopOutput::new(n),
            sim: io.sim_time(),
            answer: AnswerStamp::default(),
            error: io.error_gauge("m"),
            singular: io.diag_counter("singular_cuts"),
            refusals: io.diag_counter("setpoints_refused_by_model"),
            warn: Throttle::new(Duration::from_secs(2)),
        })
    }

    fn reconfigure(&mut self, p: &Self::Params) {
        self.ctl
            .set_gains(p.kp, p.kd, p.feedforward, p.model.into());
        self.cfg.kp = p.kp;
        self.cfg.kd = p.kd;
        self.cfg.feedforward = p.feedforward;
        self.cfg.model = p.model.into();
        self.p = p.clone();
    }

    fn reset(&mut self) {
        if let Ok(ctl) = SpatialLoop::new(self.cfg) {
            self.ctl = ctl;
        }
        self.input.setpoint = None;
        self.input.have_state = false;
        self.answer = AnswerStamp::default();
    }

    fn cycle(&mut self, c: &mut Cycle) -> SpatialLoopMode {
        let t0 = Instant::now();
        // under sim time the state of this step must be read: wait for the lock rather than skip it
        if self.states.read_into(&mut self.st, self.sim) {
            self.input.lengths.copy_from_slice(&self.st.position);
            self.input.rates.copy_from_slice(&self.st.velocity);
        }
        self.input.have_state = self.st.stamp.is_some();
        let sp = self.setpoint.load();
        if let Some(s) = &sp {
            self.input.setpoint = Some(s.value);
        }
        let timeout = Duration::from_secs_f64(self.p.setpoint_timeout);
        self.input.setpoint_fresh =
            matches!(&sp, Some(s) if c.tick.now.saturating_duration_since(s.stamp) <= timeout);
        let mode = c.control(&mut self.ctl, self.st.stamp, &self.input, &mut self.out);
        if let Some(e) = &self.out.refused {
            self.refusals.fetch_add(1, Ordering::Relaxed);
            self.warn
                .warn(|| format!("model refused the setpoint: {e}"));
        }
        let info = self.out.info;
        self.error.record(info.length_error_rms);
        self.singular
            .store(u64::from(info.singular_cuts), Ordering::Relaxed);
        if mode != SpatialLoopMode::Waiting {
            // the command carries the stamp of the leg state it answers (sensor → actuator latency)
            let st = self.st.stamp.map(|_| (self.st.seq, self.st.header_stamp));
            self.cmd.header.stamp = self.answer.of(c, st);
            self.cmd.effort.copy_from_slice(&self.out.forces);
            self.cmd_pub.publish(&self.cmd);
        }
        let ctl = &self.ctl;
        let mw = &mut self.mw;
        mw.header.stamp = c.stamp();
        mw.mode = crate::bus::runner::Mode::code(mode);
        set_text(&mut mw.mode_name, mode.name());
        for (i, w) in ctl.wrenches().iter().enumerate().take(mw.force.len()) {
            mw.force[i] = Vector3 {
                x: w.force.x,
                y: w.force.y,
                z: w.force.z,
            };
            mw.moment[i] = Vector3 {
                x: w.moment.x,
                y: w.moment.y,
                z: w.moment.z,
            };
        }
        for (s, st) in mw.cut_status.iter_mut().zip(ctl.cut_status()) {
            *s = u8::from(st.singular) | (u8::from(st.saturated) << 1);
        }
        // (empty before the model's first evaluation: the message keeps its zeros)
        for (dst, src) in [
            (&mut mw.leg_forces, ctl.feedforward_forces()),
            (&mut mw.desired_lengths, ctl.desired_lengths()),
            (&mut mw.desired_rates, ctl.desired_rates()),
        ] {
            if src.len() == dst.len() {
                dst.copy_from_slice(src);
            }
        }
        mw.singular_cuts = info.singular_cuts;
        mw.saturated_cuts = info.saturated_cuts;
        set_text(&mut mw.model, self.p.model.name());
        mw.feedforward = ctl.config().feedforward;
        mw.length_error_rms = info.length_error_rms;
        mw.length_error_max = info.length_error_max;
        mw.compute_time_us = t0.elapsed().as_secs_f64() * 1e6;
        self.mw_pub.publish(&self.mw);
        mode
    }
}

/// Runs the node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    crate::bus::runner::run_main::<SpatialTorquesNode>(argv)
}
