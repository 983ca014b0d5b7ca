//! Node `continuum_torques`: projected continuum torques for every module of the truss snake at the control rate
//! (paper 000 §3-4), read → update → write on the loop thread ([`SnakeController`]).
//!
//! - subscribes `snake/backbone_setpoint` (`continuum_msgs/BackboneSetpoint`: parametrization, coefficients with
//!   exact rates and accelerations; its `module_count` must equal `modules`, else it is dropped and counted) and
//!   `snake/actuator_states` (JointState `leg_1`..`leg_3n`: lengths m, rates m/s, measured forces N);
//! - publishes `snake/actuator_commands` (JointState efforts N = continuum feed-forward + PD on leg length and rate
//!   errors; `feedforward: false` for PD alone) and `snake/module_wrenches` (`continuum_msgs/ModuleWrenches`: per
//!   cut F, M, the model's leg forces, desired legs, conditioning flags, tracking error, compute time, mode);
//! - safety through [`Guard`] like every controller: invalid inputs dropped and counted; no command before the
//!   first setpoint and state (MODE_WAITING: the hardware keeps its brake); stale leg states (older than
//!   `state_timeout`) or `enabled = false` → the static gravity load of the last setpoint pose without feedback
//!   (MODE_SAFE / MODE_DISABLED); a stale setpoint (older than `setpoint_timeout`) → its last pose held still with
//!   PD (MODE_HOLD); every command finite and within ±`force_limit`; the safe command is the last one written at
//!   shutdown.
//!
//! `use_sim_time: true`: one cycle per step of the lock-step fake hardware, when the leg states **and** the setpoint
//! stamped with the same sim time have both arrived (so the command never depends on which came first); the
//! command carries that stamp and the timeouts run in sim time.

use crate::bus::diagnostics::{self, Extra, NodeCounters};
use crate::bus::msgs::{
    diag_level, snake_mode, BackboneSetpoint, JointStateOut, ModuleWrenches, SharedNames,
};
use crate::bus::node::{NodeSpec, RosNode, Throttle};
use crate::bus::nodes::{snake_leg_names, snake_topics as topics, spawn_joint_input_dyn_timed};
use crate::bus::params::{ParamError, ParamSpec, ParamTable};
use crate::bus::rt::{Latest, LoopConfig};
use crate::bus::sim_time::SimClock;
use crate::bus::validate::{Fields, NameIndex};
use crate::control::guard::{Guard, GuardMode};
use crate::control::snake::{FeedforwardModel, SnakeController, SnakeControllerConfig};
use crate::model::backbone::arc::Arc as ArcCurve;
use crate::model::backbone::bessel::Bessel;
use crate::model::backbone::slither::Slither;
use crate::model::backbone::trajectory::{param_code, SetpointJet, Shape};
use crate::model::backbone::tunnel::{Tunnel, TunnelConfig, TunnelSegment};
use crate::model::backbone::{Quadrature, Vec2};
use crate::model::dynamics::Payload;
use crate::sim::snake::SnakePlantConfig;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Parameters of the node. Mass and geometry defaults are those of the truss-snake fake hardware.
pub fn param_specs() -> Vec<ParamSpec> {
    let p = SnakePlantConfig::default();
    vec![
        ParamSpec::double("rate_hz", 1000.0, 1.0..=10000.0, "control rate, Hz").read_only(),
        ParamSpec::int("modules", p.modules as i64, 1..=10000, "number of modules n").read_only(),
        ParamSpec::double("module_width", p.width, 1e-6..=10.0, "truss face width w, m").read_only(),
        ParamSpec::double("plate_mass", p.plate_mass, 0.0..=1e4, "mass of each plate, kg (ρ = n·m per unit s)")
            .read_only(),
        ParamSpec::double(
            "plate_inertia",
            p.plate_inertia,
            0.0..=1e4,
            "plate inertia about its centre, kg·m²",
        )
        .read_only(),
        ParamSpec::double("payload_mass", 0.0, 0.0..=1e4, "tip payload mass, kg").read_only(),
        ParamSpec::double("payload_inertia", 0.0, 0.0..=1e4, "tip payload inertia, kg·m²").read_only(),
        ParamSpec::double_array(
            "gravity",
            p.gravity.to_vec(),
            Some(2),
            -1e3..=1e3,
            "gravity in the snake's plane (x, y), m/s²",
        )
        .read_only(),
        ParamSpec::double("force_limit", p.force_limit, 1e-6..=1e7, "leg force limit ±, N").read_only(),
        ParamSpec::int("threads", 1, 1..=64, "threads for the per-cut work (1 = serial)").read_only(),
        ParamSpec::bool("enabled", true, "false = the safe command (static gravity load, no feedback)"),
        ParamSpec::bool("feedforward", true, "continuum feed-forward on (false = PD alone, for comparison)"),
        ParamSpec::string(
            "model",
            "continuum",
            &["continuum", "quadrature", "newton_euler"],
            "feed-forward model: continuum (closed form for arc), quadrature, newton_euler (lumped plates)",
        ),
        ParamSpec::double("kp", 4000.0, 0.0..=1e7, "leg-length stiffness, N/m"),
        ParamSpec::double("kd", 20.0, 0.0..=1e6, "leg-rate damping, N·s/m"),
        ParamSpec::double(
            "actuator_lag",
            0.0,
            0.0..=1.0,
            "actuator force-lag time constant the feed-forward leads, s (0 = off: over DDS the setpoint arrives \
             asynchronously and the lead's difference turns its jitter into force spikes)",
        ),
        ParamSpec::double("state_timeout", 0.02, 0.001..=1.0, "age of leg states that trips the watchdog, s"),
        ParamSpec::double(
            "setpoint_timeout",
            0.1,
            0.001..=10.0,
            "age of the setpoint after which its last pose is held still, s",
        ),
        crate::bus::nodes::use_sim_time_param(),
    ]
}

/// What the loop re-reads when a parameter set is accepted.
#[derive(Clone, Copy)]
struct Live {
    enabled: bool,
    feedforward: bool,
    model: FeedforwardModel,
    kp: f64,
    kd: f64,
    state_timeout: Duration,
    setpoint_timeout: Duration,
}

fn live(t: &ParamTable) -> Result<Live, ParamError> {
    Ok(Live {
        enabled: t.get_bool("enabled")?,
        feedforward: t.get_bool("feedforward")?,
        model: FeedforwardModel::parse(t.get_str("model")?).unwrap_or(FeedforwardModel::Continuum),
        kp: t.get_f64("kp")?,
        kd: t.get_f64("kd")?,
        state_timeout: Duration::from_secs_f64(t.get_f64("state_timeout")?),
        setpoint_timeout: Duration::from_secs_f64(t.get_f64("setpoint_timeout")?),
    })
}

fn controller_config(t: &ParamTable) -> anyhow::Result<SnakeControllerConfig> {
    let g = t.get_f64_array("gravity")?;
    let l = live(t)?;
    Ok(SnakeControllerConfig {
        modules: t.get_i64("modules")? as usize,
        width: t.get_f64("module_width")?,
        plate_mass: t.get_f64("plate_mass")?,
        plate_inertia: t.get_f64("plate_inertia")?,
        payload: Payload {
            mass: t.get_f64("payload_mass")?,
            inertia: t.get_f64("payload_inertia")?,
        },
        gravity: Vec2::new(g[0], g[1]),
        kp: l.kp,
        kd: l.kd,
        force_limit: t.get_f64("force_limit")?,
        feedforward: l.feedforward,
        model: l.model,
        threads: t.get_i64("threads")? as usize,
        actuator_lag: t.get_f64("actuator_lag")?,
        period: 1.0 / t.get_f64("rate_hz")?,
    })
}

/// A validated setpoint (everything the dynamics needs), handed to the loop.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SetpointIn {
    code: u8,
    jet: SetpointJet,
}

/// The tunnel geometry of the latest tunnel setpoint (shape rebuilt only when it changes).
#[derive(Default)]
struct TunnelBox {
    version: u64,
    key: Vec<f64>,
    shape: Option<Shape>,
}

fn check_setpoint(m: &BackboneSetpoint, n: usize) -> Result<SetpointIn, String> {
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
    Ok(SetpointIn {
        code: m.parametrization,
        jet,
    })
}

fn mode_name(mode: u8) -> &'static str {
    match mode {
        snake_mode::WAITING => "waiting",
        snake_mode::ACTIVE => "active",
        snake_mode::HOLD => "hold",
        snake_mode::SAFE => "safe",
        _ => "disabled",
    }
}

/// Run the node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    let spec = NodeSpec {
        default_name: "continuum_torques",
        params: param_specs(),
        check: None,
    };
    let mut node = RosNode::start(spec, argv)?;
    let rate_hz = node.params.read(|t| t.get_f64("rate_hz"))?;
    let cfg = node.params.read(controller_config)?;
    let n = cfg.modules;
    let mut ctl = SnakeController::new(cfg).map_err(|e| anyhow::anyhow!("parameters: {e}"))?;

    let counters = Arc::new(NodeCounters::default());
    let names = NameIndex::new(snake_leg_names(n));
    let use_sim_time = node.params.read(|t| t.get_bool("use_sim_time"))?;
    // sim time: a cycle needs the leg states (input 0) and the setpoint (input 1) of the same step
    let sim_clock = SimClock::new();
    let sim = use_sim_time.then(|| sim_clock.clone());
    let states = spawn_joint_input_dyn_timed(
        &mut node,
        topics::ACTUATOR_STATES,
        names.clone(),
        Fields::STATE,
        counters.clone(),
        sim.clone().map(|c| (c, 0)),
    )?;
    let sp_slot = Arc::new(Latest::<SetpointIn>::new());
    let tunnel_box = Arc::new(Mutex::new(TunnelBox::default()));
    // version of the tunnel shape in the box (0 = none yet), read by the loop without locking
    let tunnel_version = Arc::new(AtomicU64::new(0));
    {
        let (slot, counters, tb) = (sp_slot.clone(), counters.clone(), tunnel_box.clone());
        let tver_w = tunnel_version.clone();
        let width = cfg.width;
        let (arc_check, bessel_check) = (Shape::Arc(ArcCurve::new()), Shape::Bessel(Bessel::new()));
        let warn = Throttle::new(Duration::from_secs(2));
        let sim = sim.clone();
        node.spawn_subscription::<BackboneSetpoint, _>(topics::BACKBONE_SETPOINT, move |m, _| {
            let checked = check_setpoint(&m, n).and_then(|sp| {
                if (m.module_width - width).abs() > 1e-9 * width {
                    return Err(format!(
                        "module_width {} m differs from this node's `module_width` {width} m",
                        m.module_width
                    ));
                }
                match sp.code {
                    param_code::ARC => arc_check.validate(&sp.jet.a).map_err(|e| e.to_string())?,
                    param_code::BESSEL => bessel_check
                        .validate(&sp.jet.a)
                        .map_err(|e| e.to_string())?,
                    _ => {}
                }
                if sp.code == param_code::TUNNEL {
                    let mut key = vec![m.tunnel_h];
                    key.extend(&m.tunnel_segment_lengths);
                    key.extend(&m.tunnel_segment_curvatures);
                    let mut b = tb.lock().map_err(|_| "tunnel box poisoned".to_string())?;
                    if b.key != key {
                        if m.tunnel_segment_lengths.len() != m.tunnel_segment_curvatures.len() {
                            return Err(
                                "tunnel segment lengths and curvatures differ in count".into()
                            );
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
                        b.key = key;
                        b.version += 1;
                        tver_w.store(b.version, Ordering::Release);
                    }
                    if let Some(sh) = &b.shape {
                        sh.validate(&sp.jet.a).map_err(|e| e.to_string())?;
                    }
                }
                Ok(sp)
            });
            let checked = match &sim {
                None => checked.map(|sp| (sp, Instant::now())),
                Some(c) => checked.and_then(|sp| {
                    let ns = m
                        .header
                        .stamp
                        .as_nanos()
                        .ok_or("header stamp is no sim time")?;
                    Ok((sp, c.instant(ns)))
                }),
            };
            match checked {
                Ok((sp, at)) => {
                    slot.store_at(sp, at);
                    if let Some(c) = &sim {
                        c.arrive(1, &m.header.stamp);
                    }
                }
                Err(e) => {
                    counters.drop_input();
                    warn.warn(|| {
                        format!("dropped a message on {}: {e}", topics::BACKBONE_SETPOINT)
                    });
                }
            }
        })?;
    }
    let cmd_pub = node.publisher::<JointStateOut>(topics::ACTUATOR_COMMANDS)?;
    let mw_pub = node.publisher::<ModuleWrenches>(topics::MODULE_WRENCHES)?;
    let params = node.params.clone();
    let shutdown = node.shutdown.clone();
    let loop_stop = Arc::new(AtomicBool::new(false));
    let singular = Arc::new(AtomicU32::new(0));
    let body = {
        let (counters, loop_stop, singular) =
            (counters.clone(), loop_stop.clone(), singular.clone());
        let mut lv = params.read(live)?;
        let mut pgen = params.generation();
        let mut guard = Guard::new(lv.state_timeout);
        let (mut len, mut rate) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
        let mut state_stamp: Option<Instant> = None;
        let mut state_seq = 0u64;
        let mut cmd = vec![0.0; 3 * n];
        let safe = vec![0.0; 3 * n];
        let mut shape: Option<(u8, u64, Shape)> = None;
        let mut last_sp: Option<SetpointIn> = None;
        let mut last_good: Option<SetpointIn> = None;
        let leg_names = SharedNames::new(names.names().to_vec());
        let mut last_cmd: Option<JointStateOut> = None;
        let warn = Throttle::new(Duration::from_secs(2));
        let model_name = |m: FeedforwardModel| match m {
            FeedforwardModel::Continuum => "continuum",
            FeedforwardModel::Quadrature => "quadrature",
            FeedforwardModel::NewtonEuler => "newton_euler",
        };
        move |tick: &crate::bus::rt::Tick| {
            if tick.repeat {
                // sim time: the step already answered came again (our command was lost): the same command
                if let Some(c) = &last_cmd {
                    counters.record_publish(cmd_pub.publish(c.clone()).is_ok());
                }
                return;
            }
            let t0 = Instant::now();
            if params.generation() != pgen {
                if let Some(Ok(l)) = params.try_read(live) {
                    lv = l;
                    ctl.set_gains(l.kp, l.kd, l.feedforward, l.model);
                    guard.set_timeout(l.state_timeout);
                    pgen = params.generation();
                }
            }
            // under sim time the state of this step must be read: wait for the lock rather than skip it
            let b = if use_sim_time {
                states.lock().ok()
            } else {
                states.try_lock().ok()
            };
            if let Some(b) = b {
                if b.seq != state_seq {
                    state_seq = b.seq;
                    len.copy_from_slice(&b.position);
                    rate.copy_from_slice(&b.velocity);
                    state_stamp = b.stamp;
                }
            }
            let sp = sp_slot.load();
            if let Some(s) = &sp {
                last_sp = Some(s.value);
                // the shape of this parametrization (tunnel: the latest geometry)
                let tver = tunnel_version.load(Ordering::Acquire);
                let stale_shape = match &shape {
                    Some((c, v, _)) => {
                        *c != s.value.code || (*c == param_code::TUNNEL && *v != tver)
                    }
                    None => true,
                };
                if stale_shape {
                    let new = match s.value.code {
                        param_code::ARC => Some(Shape::Arc(ArcCurve::new())),
                        param_code::BESSEL => Some(Shape::Bessel(Bessel::new())),
                        // (a tunnel shape is cloned out of the box only when its version changed)
                        _ if tver > 0 => tunnel_box.try_lock().ok().and_then(|b| b.shape.clone()),
                        _ => None,
                    };
                    if let Some(sh) = new {
                        shape = Some((s.value.code, tver, sh));
                    }
                }
            }
            let stopping = shutdown.load(Ordering::Relaxed);
            let gm = guard.check(tick.now, state_stamp, lv.enabled && !stopping);
            let sp_fresh = matches!(&sp, Some(s) if tick.now.saturating_duration_since(s.stamp) <= lv.setpoint_timeout);
            let mut info = Default::default();
            let mode = match (&shape, last_sp, state_stamp) {
                (Some((code, _, sh)), Some(last), Some(_)) => {
                    let run = |ctl: &mut SnakeController, jet: &SetpointJet, out: &mut [f64]| {
                        ctl.update(sh, jet, &len, &rate, out)
                    };
                    let result = if *code != last.code {
                        // the shape of this setpoint's parametrization is not built yet
                        Err(None)
                    } else {
                        match gm {
                            GuardMode::Active if sp_fresh => {
                                run(&mut ctl, &last.jet, &mut cmd).map(|i| (i, snake_mode::ACTIVE))
                            }
                            GuardMode::Active => {
                                let still = SetpointJet {
                                    a: last.jet.a,
                                    ..SetpointJet::default()
                                };
                                run(&mut ctl, &still, &mut cmd).map(|i| (i, snake_mode::HOLD))
                            }
                            g => ctl.safe_command(sh, &last.jet, &mut cmd).map(|()| {
                                (
                                    Default::default(),
                                    if g == GuardMode::Disabled {
                                        snake_mode::DISABLED
                                    } else {
                                        snake_mode::SAFE
                                    },
                                )
                            }),
                        }
                        .map_err(Some)
                    };
                    match result {
                        Ok((i, m)) => {
                            info = i;
                            last_good = Some(last);
                            m
                        }
                        Err(e) => {
                            if let Some(e) = e {
                                warn.warn(|| format!("model refused the setpoint: {e}"));
                            }
                            // never the previous command: the static load of the last setpoint that evaluated,
                            // else zero force
                            let held = match last_good {
                                Some(g) if g.code == *code => {
                                    ctl.safe_command(sh, &g.jet, &mut cmd).is_ok()
                                }
                                _ => false,
                            };
                            if !held {
                                cmd.copy_from_slice(&safe);
                            }
                            snake_mode::SAFE
                        }
                    }
                }
                _ => snake_mode::WAITING,
            };
            counters.mode.store(mode, Ordering::Relaxed);
            counters
                .watchdog_trips
                .store(guard.trips(), Ordering::Relaxed);
            singular.store(info.singular_cuts, Ordering::Relaxed);
            if mode != snake_mode::WAITING {
                // the last check: the controller clamps and its model never returns NaN for finite input, so a
                // non-finite entry here is a defect; it is replaced by zero force (passive legs) and counted
                let lim = ctl.config().force_limit;
                guard.finalize_slice(&mut cmd, &safe, -lim, lim);
                let msg = JointStateOut {
                    header: tick.header("snake_base"),
                    name: leg_names.clone(),
                    position: vec![],
                    velocity: vec![],
                    effort: cmd.clone(),
                };
                if use_sim_time {
                    last_cmd = Some(msg.clone());
                }
                counters.record_publish(cmd_pub.publish(msg).is_ok());
            }
            let w = ctl.wrenches();
            let st = ctl.cut_status();
            let mw = ModuleWrenches {
                header: tick.header("snake_base"),
                mode,
                mode_name: mode_name(mode).into(),
                module_count: n as u32,
                force_x: w.iter().map(|c| c.force.x).collect(),
                force_y: w.iter().map(|c| c.force.y).collect(),
                moment: w.iter().map(|c| c.moment).collect(),
                leg_forces: ctl.feedforward_forces().to_vec(),
                desired_lengths: ctl.desired_lengths().to_vec(),
                desired_rates: ctl.desired_rates().to_vec(),
                cut_status: st
                    .iter()
                    .map(|s| u8::from(s.singular) | (u8::from(s.saturated) << 1))
                    .collect(),
                singular_cuts: info.singular_cuts,
                saturated_cuts: info.saturated_cuts,
                model: model_name(ctl.config().model).into(),
                feedforward: ctl.config().feedforward,
                length_error_rms: info.length_error_rms,
                length_error_max: info.length_error_max,
                compute_time_us: t0.elapsed().as_secs_f64() * 1e6,
            };
            counters.record_publish(mw_pub.publish(mw).is_ok());
            if stopping {
                loop_stop.store(true, Ordering::SeqCst);
            }
        }
    };
    let handle = super::controller_cycles(&mut node, use_sim_time, &sim_clock, &[0, 1], &counters)?
        .spawn(
            LoopConfig {
                name: "torques".into(),
                rate_hz,
            },
            loop_stop,
            body,
        )?;
    {
        let counters = counters.clone();
        diagnostics::spawn(
            &mut node,
            handle.stats.clone(),
            counters.clone(),
            move || {
                let mode = counters.mode.load(Ordering::Relaxed);
                let sing = singular.load(Ordering::Relaxed);
                Extra {
                    level: if mode == snake_mode::SAFE || mode == snake_mode::HOLD || sing > 0 {
                        diag_level::WARN
                    } else {
                        diag_level::OK
                    },
                    message: if sing > 0 {
                        format!("{} ({sing} singular truss modules)", mode_name(mode))
                    } else {
                        mode_name(mode).into()
                    },
                    mode: mode_name(mode).into(),
                    values: vec![("singular_cuts".into(), sing.to_string())],
                }
            },
        )?;
    }
    node.wait_for_shutdown();
    let _ = handle.join();
    drop(node);
    Ok(())
}
