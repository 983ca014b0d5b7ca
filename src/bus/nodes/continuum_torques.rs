//! Node `continuum_torques`: projected continuum torques for every module of the truss snake at the control rate
//! (paper 000 §3-4, [`SnakeLoop`]), read → update → write on the loop thread.
//!
//! - subscribes `snake/backbone_setpoint` (`continuum_msgs/BackboneSetpoint`: parametrization, coefficients with
//!   exact rates and accelerations; its `module_count` must equal `modules`, else it is dropped and counted) and
//!   `snake/actuator_states` (JointState `leg_1`..`leg_3n`: lengths m, rates m/s, measured forces N);
//! - publishes `snake/actuator_commands` (JointState efforts N = continuum feed-forward + PD on leg length and rate
//!   errors, stamped with the leg state it answers; `feedforward: false` for PD alone) and `snake/module_wrenches`
//!   (per cut F, M, the model's leg forces, desired legs, conditioning flags, tracking error, compute time, mode);
//! - safety through the runner's guard: no command before the first setpoint and state (MODE_WAITING: the
//!   hardware keeps its brake); stale leg states or `enabled = false` → the static gravity load of the last
//!   setpoint pose without feedback (MODE_SAFE / MODE_DISABLED); a stale setpoint (older than `setpoint_timeout`)
//!   → its last pose held still with PD (MODE_HOLD); every command finite and within ±`force_limit`.
//!
//! `use_sim_time: true`: one cycle per step of the lock-step fake hardware, when the leg states **and** the setpoint
//! stamped with the same sim time have both arrived (so the command never depends on which came first).

use crate::bus::declared::NamedEnum;
use crate::bus::msgs::{BackboneSetpoint, JointState, ModuleWrenches};
use crate::bus::node::Throttle;
use crate::bus::nodes::{snake_leg_names, snake_topics as topics};
use crate::bus::runner::{
    set_text, AnswerStamp, Cycle, DynInput, DynJoints, ErrorGauge, Io, Latest, Need, NodeLogic,
    Role,
};
use crate::bus::topic::Pub;
use crate::bus::validate::{Fields, NameIndex};
use crate::control::snake::{
    FeedforwardModel, SnakeControllerConfig, SnakeLoop, SnakeLoopInput, SnakeLoopMode,
    SnakeLoopOutput, SnakeSetpoint,
};
use crate::model::backbone::arc::Arc as ArcCurve;
use crate::model::backbone::bessel::Bessel;
use crate::model::backbone::slither::Slither;
use crate::model::backbone::trajectory::{param_code, SetpointJet, Shape};
use crate::model::backbone::tunnel::{Tunnel, TunnelConfig, TunnelSegment};
use crate::model::backbone::{Quadrature, Vec2};
use crate::model::dynamics::Payload;
use crate::sim::snake::SnakePlantConfig;
use crate::{declare_params, named_enum, node_modes};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

named_enum! {
    /// The feed-forward model (`model` parameter).
    pub enum FfModel {
        /// Continuum: closed form for arc, quadrature otherwise.
        Continuum = "continuum",
        /// Continuum by quadrature.
        Quadrature = "quadrature",
        /// Newton–Euler of the lumped plates.
        NewtonEuler = "newton_euler",
    }
}

impl From<FfModel> for FeedforwardModel {
    fn from(m: FfModel) -> Self {
        match m {
            FfModel::Continuum => FeedforwardModel::Continuum,
            FfModel::Quadrature => FeedforwardModel::Quadrature,
            FfModel::NewtonEuler => FeedforwardModel::NewtonEuler,
        }
    }
}

fn d() -> SnakePlantConfig {
    SnakePlantConfig::default()
}

declare_params! {
    /// Parameters of `continuum_torques` (besides the runner's `rate_hz`, `enabled`, `state_timeout`, ...). Mass
    /// and geometry defaults are those of the truss-snake fake hardware.
    pub struct ContinuumTorquesParams {
        #[ro] modules: usize [1, 10000] = d().modules, "number of modules n";
        #[ro] module_width: f64 [1e-6, 10.0] = d().width, "truss face width w, m";
        #[ro] plate_mass: f64 [0.0, 1e4] = d().plate_mass, "mass of each plate, kg (ρ = n·m per unit s)";
        #[ro] plate_inertia: f64 [0.0, 1e4] = d().plate_inertia, "plate inertia about its centre, kg·m²";
        #[ro] payload_mass: f64 [0.0, 1e4] = 0.0, "tip payload mass, kg";
        #[ro] payload_inertia: f64 [0.0, 1e4] = 0.0, "tip payload inertia, kg·m²";
        #[ro] gravity: [f64; 2] [-1e3, 1e3] = d().gravity, "gravity in the snake's plane (x, y), m/s²";
        #[ro] force_limit: f64 [1e-6, 1e7] = d().force_limit, "leg force limit ±, N";
        #[ro] threads: usize [1, 64] = 1, "threads for the per-cut work (1 = serial)";
        feedforward: bool = true, "continuum feed-forward on (false = PD alone, for comparison)";
        model: FfModel = FfModel::Continuum, "feed-forward model: continuum (closed form for arc), quadrature, newton_euler (lumped plates)";
        kp: f64 [0.0, 1e7] = 4000.0, "leg-length stiffness, N/m";
        kd: f64 [0.0, 1e6] = 20.0, "leg-rate damping, N·s/m";
        #[ro] actuator_lag: f64 [0.0, 1.0] = 0.0, "actuator force-lag time constant the feed-forward leads, s (0 = off: over DDS the setpoint arrives asynchronously and the lead's difference turns its jitter into force spikes)";
        setpoint_timeout: f64 [0.001, 10.0] = 0.1, "age of the setpoint after which its last pose is held still, s";
    }
}

node_modes!(SnakeLoopMode {
    Waiting = (0, "waiting", OK, "waiting"),
    Active = (1, "active", OK, "active"),
    Hold = (2, "hold", WARN, "hold"),
    Safe = (3, "safe", WARN, "safe", fault),
    Disabled = (4, "disabled", OK, "disabled"),
});

/// The tunnel geometry of the latest tunnel setpoint (rebuilt by the subscription only when it changes).
#[derive(Default)]
struct TunnelBox {
    version: u64,
    key: Vec<f64>,
    shape: Option<Shape>,
}

/// Validates a setpoint for `n` modules of width `width` (and keeps the tunnel shape of a tunnel setpoint).
fn check_setpoint(
    m: &BackboneSetpoint,
    n: usize,
    width: f64,
    tb: &Mutex<TunnelBox>,
) -> Result<SnakeSetpoint, String> {
    let k = match m.parametrization {
        param_code::ARC | param_code::BESSEL => 2,
        param_code::TUNNEL => 1,
        other => return Err(format!("unknown parametrization {other}")),
    };
    if m.module_count as usize != n {
        return Err(format!(
            "module_count {} differs from this node's `modules` {n}",
            m.module_count
        ));
    }
    if (m.module_width - width).abs() > 1e-9 * width {
        return Err(format!(
            "module_width {} m differs from this node's `module_width` {width} m",
            m.module_width
        ));
    }
    let mut jet = SetpointJet::default();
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
    let shape_check = |s: &Shape| s.validate(&jet.a).map_err(|e| e.to_string());
    match m.parametrization {
        param_code::ARC => shape_check(&Shape::Arc(ArcCurve::new()))?,
        param_code::BESSEL => shape_check(&Shape::Bessel(Bessel::new()))?,
        _ => {
            let mut b = tb.lock().map_err(|_| "tunnel box poisoned".to_string())?;
            let same = b.key.first() == Some(&m.tunnel_h)
                && b.key[1..].iter().eq(m
                    .tunnel_segment_lengths
                    .iter()
                    .chain(&m.tunnel_segment_curvatures));
            if !same {
                if m.tunnel_segment_lengths.len() != m.tunnel_segment_curvatures.len() {
                    return Err("tunnel segment lengths and curvatures differ in count".into());
                }
                let cfg = TunnelConfig {
                    h: m.tunnel_h,
                    segments: m
                        .tunnel_segment_lengths
                        .iter()
                        .zip(&m.tunnel_segment_curvatures)
                        .map(|(&length, &curvature)| TunnelSegment { length, curvature })
                        .collect(),
                };
                let t = Tunnel::new(&cfg).map_err(|e| e.to_string())?;
                let q = Quadrature::new(64, 8).expect("static rule");
                b.shape = Some(Shape::Slither(Slither::new(t, q)));
                b.key = std::iter::once(m.tunnel_h)
                    .chain(m.tunnel_segment_lengths.iter().copied())
                    .chain(m.tunnel_segment_curvatures.iter().copied())
                    .collect();
                b.version += 1;
            }
            if let Some(sh) = &b.shape {
                shape_check(sh)?;
            }
        }
    }
    Ok(SnakeSetpoint {
        code: m.parametrization,
        jet,
    })
}

/// The node (see the module docs).
pub struct ContinuumTorquesNode {
    ctl: SnakeLoop,
    cfg: SnakeControllerConfig,
    p: ContinuumTorquesParams,
    states: Arc<DynInput>,
    st: DynJoints,
    setpoint: Arc<Latest<(SnakeSetpoint, u64)>>,
    tunnel: Arc<Mutex<TunnelBox>>,
    cmd_pub: Pub<JointState>,
    mw_pub: Pub<ModuleWrenches>,
    cmd: JointState,
    mw: ModuleWrenches,
    input: SnakeLoopInput,
    out: SnakeLoopOutput,
    sim: bool,
    error: Arc<ErrorGauge>,
    answer: AnswerStamp,
    singular: Arc<AtomicU64>,
    refusals: Arc<AtomicU64>,
    warn: Throttle,
}

impl ContinuumTorquesNode {
    /// The shape of the setpoint's parametrization, built (or taken from the tunnel box) when it changed.
    fn update_shape(&mut self, code: u8, tunnel_version: u64) {
        let version = if code == param_code::TUNNEL {
            tunnel_version
        } else {
            0
        };
        if self.ctl.shape_key() == Some((code, version)) {
            return;
        }
        let shape = match code {
            param_code::ARC => Some(Shape::Arc(ArcCurve::new())),
            param_code::BESSEL => Some(Shape::Bessel(Bessel::new())),
            _ => self.tunnel.try_lock().ok().and_then(|b| b.shape.clone()),
        };
        if let Some(s) = shape {
            self.ctl.set_shape(code, version, s);
        }
    }
}

impl NodeLogic for ContinuumTorquesNode {
    type Params = ContinuumTorquesParams;
    type Mode = SnakeLoopMode;
    const NAME: &'static str = "continuum_torques";
    const THREAD: &'static str = "torques";
    const ROLE: Role = Role::Controller;

    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self> {
        let n = p.modules;
        let cfg = SnakeControllerConfig {
            modules: n,
            width: p.module_width,
            plate_mass: p.plate_mass,
            plate_inertia: p.plate_inertia,
            payload: Payload {
                mass: p.payload_mass,
                inertia: p.payload_inertia,
            },
            gravity: Vec2::new(p.gravity[0], p.gravity[1]),
            kp: p.kp,
            kd: p.kd,
            force_limit: p.force_limit,
            feedforward: p.feedforward,
            model: p.model.into(),
            threads: p.threads,
            actuator_lag: p.actuator_lag,
            period: io.period(),
        };
        let ctl = SnakeLoop::new(cfg).map_err(|e| anyhow::anyhow!("parameters: {e}"))?;
        let names = snake_leg_names(n);
        // sim time: a cycle needs the leg states (primary) and the setpoint (step) of the same step
        let states = io.joint_input_dyn(
            topics::ACTUATOR_STATES,
            Need::Primary,
            NameIndex::new(names.clone()),
            Fields::STATE,
        )?;
        let tunnel = Arc::new(Mutex::new(TunnelBox::default()));
        let (tb, width) = (tunnel.clone(), p.module_width);
        let setpoint = io.input(
            topics::BACKBONE_SETPOINT,
            Need::Step,
            move |m: &BackboneSetpoint| {
                check_setpoint(m, n, width, &tb).map(|sp| {
                    let v = tb.lock().map(|b| b.version).unwrap_or(0);
                    (sp, v)
                })
            },
        )?;
        let legs = 3 * n;
        let mut cmd = JointState {
            name: names,
            effort: vec![0.0; legs],
            ..JointState::default()
        };
        cmd.header.frame_id = "snake_base".into();
        let mut mw = ModuleWrenches {
            module_count: n as u32,
            force_x: vec![0.0; n],
            force_y: vec![0.0; n],
            moment: vec![0.0; n],
            leg_forces: vec![0.0; legs],
            desired_lengths: vec![0.0; legs],
            desired_rates: vec![0.0; legs],
            cut_status: vec![0; n],
            ..ModuleWrenches::default()
        };
        mw.header.frame_id = "snake_base".into();
        Ok(ContinuumTorquesNode {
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
            tunnel,
            cmd_pub: io.reply_publisher(topics::ACTUATOR_COMMANDS)?,
            mw_pub: io.publisher(topics::MODULE_WRENCHES)?,
            cmd,
            mw,
            input: SnakeLoopInput {
                lengths: vec![0.0; legs],
                rates: vec![0.0; legs],
                ..Default::default()
            },
            out: SnakeLoopOutput::new(n),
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
            .controller_mut()
            .set_gains(p.kp, p.kd, p.feedforward, p.model.into());
        self.cfg.kp = p.kp;
        self.cfg.kd = p.kd;
        self.cfg.feedforward = p.feedforward;
        self.cfg.model = p.model.into();
        self.p = p.clone();
    }

    fn reset(&mut self) {
        if let Ok(ctl) = SnakeLoop::new(self.cfg) {
            self.ctl = ctl;
        }
        self.input.setpoint = None;
        self.input.have_state = false;
        self.answer = AnswerStamp::default();
    }

    fn cycle(&mut self, c: &mut Cycle) -> SnakeLoopMode {
        let t0 = Instant::now();
        // under sim time the state of this step must be read: wait for the lock rather than skip it
        if self.states.read_into(&mut self.st, self.sim) {
            self.input.lengths.copy_from_slice(&self.st.position);
            self.input.rates.copy_from_slice(&self.st.velocity);
        }
        self.input.have_state = self.st.stamp.is_some();
        let sp = self.setpoint.load();
        if let Some(s) = &sp {
            let (value, tunnel_version) = s.value;
            self.input.setpoint = Some(value);
            self.update_shape(value.code, tunnel_version);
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
        if mode != SnakeLoopMode::Waiting {
            // the command carries the stamp of the leg state it answers (sensor → actuator latency)
            let st = self.st.stamp.map(|_| (self.st.seq, self.st.header_stamp));
            self.cmd.header.stamp = self.answer.of(c, st);
            self.cmd.effort.copy_from_slice(&self.out.forces);
            self.cmd_pub.publish(&self.cmd);
        }
        let ctl = self.ctl.controller();
        let mw = &mut self.mw;
        mw.header.stamp = c.stamp();
        mw.mode = crate::bus::runner::Mode::code(mode);
        set_text(&mut mw.mode_name, mode.name());
        for (i, w) in ctl.wrenches().iter().enumerate() {
            mw.force_x[i] = w.force.x;
            mw.force_y[i] = w.force.y;
            mw.moment[i] = w.moment;
        }
        for (s, st) in mw.cut_status.iter_mut().zip(ctl.cut_status()) {
            *s = u8::from(st.singular) | (u8::from(st.saturated) << 1);
        }
        mw.leg_forces.copy_from_slice(ctl.feedforward_forces());
        mw.desired_lengths.copy_from_slice(ctl.desired_lengths());
        mw.desired_rates.copy_from_slice(ctl.desired_rates());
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
    crate::bus::runner::run_main::<ContinuumTorquesNode>(argv)
}
