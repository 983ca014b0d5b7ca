//! Node `backbone_setpoints`: time-varying backbone curves at the control rate (papers 000 §2-4, 001 §3-4, 002 §2.1),
//! with the real modules fitted to them.
//!
//! - publishes `snake/backbone_setpoint` (`continuum_msgs/BackboneSetpoint`) every period: parametrization,
//!   coefficients with their exact rates and accelerations (the torque node's input), the source and its status,
//!   the tip jet, the n + 1 module-boundary frames and the 3n truss leg lengths (paper 000 §2.3.2, DESIGN.md
//!   numbering);
//! - publishes `snake/backbone_marker` (`visualization_msgs/Marker`, LINE_STRIP of the curve, frame `snake_base`,
//!   `marker_rate_hz`, default 30 Hz) for RViz;
//! - subscribes `snake/tip_goal` (`geometry_msgs/PointStamped`, x and y in m, z ignored): each new goal starts a
//!   quintic transition from the current tip position, velocity and acceleration to rest at the goal (refused —
//!   counted and reported, the setpoint unchanged — if the goal is unreachable for the parametrization, or for
//!   `tunnel`); non-finite goals are dropped and counted;
//! - sources (`source`): `static` (`static_coeffs`), `line`, `circle`, `waypoints` (tip paths for `arc` and
//!   `bessel`), `tunnel` (the s1(t) schedule of paper 001 §4 for parametrization `tunnel`);
//! - an infeasible evaluation never publishes NaN: the last feasible setpoint is held with zero rates, `status` =
//!   HOLDING and `status_message` gives the reason (diagnostics WARN).
//!
//! `use_sim_time: true`: one setpoint per step of `/clock` (the lock-step fake hardware), evaluated at and stamped
//! with that sim time, so `continuum_torques` can pair it with the leg states of the same step.

use crate::bus::diagnostics::{self, Extra, NodeCounters};
use crate::bus::msgs::{
    backbone_status, diag_level, marker, BackboneSetpoint, Clock, ColorRGBA, Marker, Point,
    PointStamped, Vector3,
};
use crate::bus::node::{NodeSpec, RosNode, Throttle};
use crate::bus::nodes::snake_topics as topics;
use crate::bus::params::{ParamError, ParamSpec, ParamTable};
use crate::bus::rt::{Latest, LoopConfig};
use crate::bus::sim_time::{Cycles, SimClock, CLOCK_TOPIC};
use crate::model::backbone::arc::Arc;
use crate::model::backbone::bessel::Bessel;
use crate::model::backbone::fit::truss_leg_lengths;
use crate::model::backbone::slither::Slither;
use crate::model::backbone::trajectory::{Generator, GoalTiming, Shape, Source, TipPath};
use crate::model::backbone::tunnel::{Tunnel, TunnelConfig, TunnelSegment};
use crate::model::backbone::{Frame2, Quadrature, Vec2};
use nalgebra::Isometry2;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc as Shared;
use std::time::Duration;

/// Parameters of the node.
pub fn param_specs() -> Vec<ParamSpec> {
    let xy = |name: &str, d: [f64; 2], what: &str| {
        ParamSpec::double_array(name, d.to_vec(), Some(2), -100.0..=100.0, what).read_only()
    };
    let k = PI / 0.2;
    vec![
        ParamSpec::double("rate_hz", 1000.0, 1.0..=10000.0, "control rate, Hz").read_only(),
        ParamSpec::string(
            "parametrization",
            "arc",
            &["arc", "bessel", "tunnel"],
            "backbone parametrization",
        )
        .read_only(),
        ParamSpec::string(
            "source",
            "circle",
            &["static", "line", "circle", "waypoints", "tunnel"],
            "setpoint source until a tip goal arrives",
        )
        .read_only(),
        ParamSpec::int("modules", 10, 1..=10000, "number of modules n").read_only(),
        ParamSpec::double("module_width", 0.1, 1e-6..=10.0, "truss face width w, m").read_only(),
        ParamSpec::double_array(
            "static_coeffs",
            vec![1.0, 1.0],
            None,
            -100.0..=100.0,
            "coefficients of source `static` (arc: a1 rad, a2; bessel: a1, a2 rad; tunnel: s1)",
        )
        .read_only(),
        xy("line_from", [0.8, 0.3], "line start (x, y), m"),
        xy("line_to", [0.6, -0.3], "line end (x, y), m"),
        ParamSpec::double("line_duration", 3.0, 1e-3..=1e6, "line duration, s").read_only(),
        xy("circle_centre", [0.75, 0.25], "circle centre (x, y), m"),
        ParamSpec::double("circle_radius", 0.1, 1e-6..=10.0, "circle radius, m").read_only(),
        ParamSpec::double(
            "circle_period",
            1.0,
            -1e6..=1e6,
            "circle period, s (negative: clockwise)",
        )
        .read_only(),
        ParamSpec::double("circle_phase", 0.0, -10.0..=10.0, "circle start angle, rad").read_only(),
        ParamSpec::double(
            "circle_ramp",
            1.0,
            0.0..=1e6,
            "ramp-up of the angular rate, s",
        )
        .read_only(),
        ParamSpec::double_array(
            "waypoints_x",
            vec![0.8, 0.6, 0.6, 0.8],
            None,
            -100.0..=100.0,
            "waypoint x, m",
        )
        .read_only(),
        ParamSpec::double_array(
            "waypoints_y",
            vec![0.0, 0.3, -0.3, 0.0],
            None,
            -100.0..=100.0,
            "waypoint y, m",
        )
        .read_only(),
        ParamSpec::double_array(
            "waypoints_times",
            vec![0.0, 1.5, 3.5, 5.0],
            None,
            0.0..=1e6,
            "arrival time of each waypoint, s (strictly increasing)",
        )
        .read_only(),
        ParamSpec::bool(
            "waypoints_repeat",
            true,
            "repeat the waypoint path (it must end where it starts)",
        )
        .read_only(),
        ParamSpec::double(
            "tunnel_h",
            0.4,
            1e-6..=1.0,
            "tunnel entrance distance h along +x, m",
        )
        .read_only(),
        ParamSpec::double_array(
            "tunnel_segment_lengths",
            vec![0.2, 0.2, 0.2],
            None,
            1e-9..=100.0,
            "tunnel centre-line piece lengths, m (paper 001 §4: three semicircles)",
        )
        .read_only(),
        ParamSpec::double_array(
            "tunnel_segment_curvatures",
            vec![-k, k, -k],
            None,
            -1e6..=1e6,
            "tunnel centre-line piece curvatures, 1/m (0 = straight)",
        )
        .read_only(),
        ParamSpec::double_array(
            "tunnel_times",
            vec![0.0, 6.0, 8.0, 14.0],
            None,
            0.0..=1e6,
            "s1 schedule times, s",
        )
        .read_only(),
        ParamSpec::double_array(
            "tunnel_s1",
            vec![1.0, 0.44, 0.44, 1.0],
            None,
            0.0..=1.0,
            "s1 schedule values (exterior length; h < s1 <= 1)",
        )
        .read_only(),
        ParamSpec::double(
            "goal_speed",
            0.2,
            1e-6..=100.0,
            "peak tip speed toward a goal, m/s",
        ),
        ParamSpec::double(
            "goal_min_time",
            0.5,
            1e-3..=1e3,
            "shortest goal transition, s",
        ),
        ParamSpec::double(
            "marker_rate_hz",
            30.0,
            0.1..=1000.0,
            "backbone marker rate, Hz",
        )
        .read_only(),
        ParamSpec::int(
            "marker_samples",
            101,
            2..=10001,
            "points of the marker line strip",
        )
        .read_only(),
        crate::bus::nodes::use_sim_time_param(),
    ]
}

fn xy(t: &ParamTable, name: &str) -> Result<Vec2, ParamError> {
    let v = t.get_f64_array(name)?;
    Ok(Vec2::new(v[0], v[1]))
}

fn check_reason(field: &str, e: impl std::fmt::Display) -> ParamError {
    ParamError::Check {
        reason: format!("{field}: {e}"),
    }
}

/// The shape and source the parameters describe (every field checked; the error names it).
pub fn generator(t: &ParamTable) -> Result<Generator, ParamError> {
    let quad = Quadrature::new(64, 8).expect("static rule");
    let shape = match t.get_str("parametrization")? {
        "bessel" => Shape::Bessel(Bessel::new()),
        "tunnel" => {
            let (l, k) = (
                t.get_f64_array("tunnel_segment_lengths")?,
                t.get_f64_array("tunnel_segment_curvatures")?,
            );
            if l.len() != k.len() {
                return Err(check_reason(
                    "tunnel_segment_lengths / tunnel_segment_curvatures",
                    format!("have {} and {} elements; they must match", l.len(), k.len()),
                ));
            }
            let cfg = TunnelConfig {
                h: t.get_f64("tunnel_h")?,
                segments: l
                    .iter()
                    .zip(k)
                    .map(|(&length, &curvature)| TunnelSegment { length, curvature })
                    .collect(),
            };
            let tunnel = Tunnel::new(&cfg).map_err(|e| check_reason("tunnel", e))?;
            Shape::Slither(Slither::new(tunnel, quad))
        }
        _ => Shape::Arc(Arc::new()),
    };
    let source_name = t.get_str("source")?;
    let source = match source_name {
        "static" => {
            let c = t.get_f64_array("static_coeffs")?;
            if c.len() != shape.len() {
                return Err(ParamError::WrongLength {
                    name: "static_coeffs".into(),
                    len: c.len(),
                    expected: shape.len(),
                });
            }
            let mut a = [0.0; 2];
            a[..c.len()].copy_from_slice(c);
            Source::Static(a)
        }
        "line" => Source::Tip(TipPath::Line {
            from: xy(t, "line_from")?,
            to: xy(t, "line_to")?,
            duration: t.get_f64("line_duration")?,
        }),
        "circle" => Source::Tip(TipPath::Circle {
            centre: xy(t, "circle_centre")?,
            radius: t.get_f64("circle_radius")?,
            period: t.get_f64("circle_period")?,
            phase: t.get_f64("circle_phase")?,
            ramp: t.get_f64("circle_ramp")?,
        }),
        "waypoints" => {
            let (x, y) = (
                t.get_f64_array("waypoints_x")?,
                t.get_f64_array("waypoints_y")?,
            );
            if x.len() != y.len() {
                return Err(check_reason(
                    "waypoints_x / waypoints_y",
                    format!("have {} and {} elements; they must match", x.len(), y.len()),
                ));
            }
            Source::Tip(TipPath::Waypoints {
                points: x.iter().zip(y).map(|(&x, &y)| Vec2::new(x, y)).collect(),
                times: t.get_f64_array("waypoints_times")?.to_vec(),
                repeat: t.get_bool("waypoints_repeat")?,
            })
        }
        _ => {
            let Shape::Slither(sl) = &shape else {
                return Err(check_reason(
                    "source",
                    "`tunnel` needs parametrization `tunnel`",
                ));
            };
            let sch = sl
                .tunnel()
                .schedule(
                    t.get_f64_array("tunnel_times")?,
                    t.get_f64_array("tunnel_s1")?,
                )
                .map_err(|e| check_reason("tunnel_times / tunnel_s1", e))?;
            Source::Tunnel(sch)
        }
    };
    let timing = GoalTiming {
        speed: t.get_f64("goal_speed")?,
        min_time: t.get_f64("goal_min_time")?,
    };
    Generator::new(shape, source, timing).map_err(|e| {
        check_reason(
            &format!(
                "parametrization `{}` with source `{source_name}`",
                t.get_str("parametrization").unwrap_or("?")
            ),
            e,
        )
    })
}

fn check(t: &ParamTable) -> Result<(), ParamError> {
    generator(t).map(|_| ())
}

/// Run the node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    let spec = NodeSpec {
        default_name: "backbone_setpoints",
        params: param_specs(),
        check: Some(check),
    };
    let mut node = RosNode::start(spec, argv)?;
    let rate_hz = node.params.read(|t| t.get_f64("rate_hz"))?;
    let mut gen = node.params.read(generator)?;
    let n = node.params.read(|t| t.get_i64("modules"))? as usize;
    let width = node.params.read(|t| t.get_f64("module_width"))?;
    let marker_every = node
        .params
        .read(|t| t.get_f64("marker_rate_hz"))
        .map(|r| (rate_hz / r).round().max(1.0) as u64)?;
    let samples = node.params.read(|t| t.get_i64("marker_samples"))? as usize;

    let counters = Shared::new(NodeCounters::default());
    let goal_slot = Shared::new(Latest::<Vec2>::new());
    let use_sim_time = node.params.read(|t| t.get_bool("use_sim_time"))?;
    // sim time: one setpoint per step of `/clock` (input 0), stamped with it
    let sim_clock = SimClock::new();
    if use_sim_time {
        let (clock, counters) = (sim_clock.clone(), counters.clone());
        node.spawn_subscription::<Clock, _>(CLOCK_TOPIC, move |m, _| {
            if clock.arrive(0, &m.clock).is_none() {
                counters.drop_input();
            }
        })?;
    }
    let sp_pub = node.publisher::<BackboneSetpoint>(topics::BACKBONE_SETPOINT)?;
    let marker_pub = node.publisher::<Marker>(topics::BACKBONE_MARKER)?;
    {
        let (slot, counters) = (goal_slot.clone(), counters.clone());
        let warn = Throttle::new(Duration::from_secs(2));
        node.spawn_subscription::<PointStamped, _>(topics::TIP_GOAL, move |m, _| {
            let p = m.point;
            if p.x.is_finite() && p.y.is_finite() && p.z.is_finite() {
                slot.store(Vec2::new(p.x, p.y))
            } else {
                counters.drop_input();
                warn.warn(|| format!("dropped a non-finite tip goal ({}, {}, {})", p.x, p.y, p.z));
            }
        })?;
    }
    let (tunnel_h, seg_l, seg_k) = match gen.shape() {
        Shape::Slither(s) => (
            s.tunnel().h(),
            s.tunnel().segments().iter().map(|g| g.length).collect(),
            s.tunnel().segments().iter().map(|g| g.curvature).collect(),
        ),
        _ => (0.0, vec![], vec![]),
    };
    let holding = Shared::new(AtomicU64::new(0));
    let goal_stats = Shared::new([AtomicU64::new(0), AtomicU64::new(0)]);
    let status_text = Shared::new(std::sync::Mutex::new(String::new()));
    let params = node.params.clone();
    let shutdown = node.shutdown.clone();
    let loop_stop = Shared::new(AtomicBool::new(false));
    let body = {
        let (counters, holding, goal_stats, status_text) = (
            counters.clone(),
            holding.clone(),
            goal_stats.clone(),
            status_text.clone(),
        );
        let loop_stop = loop_stop.clone();
        let mut pgen = params.generation();
        let mut frames = vec![Frame2::default(); n + 1];
        let mut curve = vec![Frame2::default(); samples];
        let mut iso = vec![Isometry2::identity(); n + 1];
        let mut legs = vec![0.0; 3 * n];
        let mut last_goal = goal_slot.load().map(|g| g.stamp);
        let mut last_status = String::new();
        let mut last_index = 0u64;
        let mut last_err = None;
        let mut last_sp: Option<BackboneSetpoint> = None;
        let warn = Throttle::new(Duration::from_secs(2));
        move |tick: &crate::bus::rt::Tick| {
            if tick.repeat {
                // sim time: `/clock` re-sent for a step already served (its reply was lost): the same setpoint
                if let Some(m) = &last_sp {
                    counters.record_publish(sp_pub.publish(m.clone()).is_ok());
                }
                return;
            }
            if params.generation() != pgen {
                let read = |t: &ParamTable| -> Result<(f64, f64), ParamError> {
                    Ok((t.get_f64("goal_speed")?, t.get_f64("goal_min_time")?))
                };
                if let Some(Ok((speed, min_time))) = params.try_read(read) {
                    gen.set_timing(GoalTiming { speed, min_time });
                    pgen = params.generation();
                }
            }
            if let Some(g) = goal_slot.load() {
                if last_goal != Some(g.stamp) {
                    last_goal = Some(g.stamp);
                    if let Err(e) = gen.set_goal(g.value) {
                        warn.warn(|| {
                            format!("tip goal ({}, {}) refused: {e}", g.value.x, g.value.y)
                        });
                    }
                }
            }
            // advance by the deadlines that passed (the runner skips missed ones after an overrun)
            let periods = tick.index.saturating_sub(last_index).max(1) as f64;
            last_index = tick.index;
            let sp = *gen.step(if tick.index == 0 {
                0.0
            } else {
                periods * tick.dt
            });
            let k = gen.shape().len();
            let feasible = gen.status().is_none();
            let mut frames_ok = gen.shape().module_frames(&sp.a, &mut frames).is_ok();
            if frames_ok {
                for (h, f) in iso.iter_mut().zip(&frames) {
                    *h = f.isometry();
                }
                frames_ok = truss_leg_lengths(&iso, width, &mut legs).is_ok();
            }
            let tip = gen.tip();
            if gen.status() != last_err.as_ref() {
                last_err = gen.status().cloned();
                last_status = last_err.as_ref().map(|e| e.to_string()).unwrap_or_default();
                if last_err.is_some() {
                    *status_text.lock().unwrap_or_else(|p| p.into_inner()) = last_status.clone();
                }
            }
            let status_msg = last_status.clone();
            holding.store(gen.holding_ticks(), Ordering::Relaxed);
            let (acc, rej) = gen.goal_counts();
            goal_stats[0].store(acc, Ordering::Relaxed);
            goal_stats[1].store(rej, Ordering::Relaxed);
            counters.mode.store(u8::from(!feasible), Ordering::Relaxed);
            let header = tick.header("snake_base");
            if tick.index.is_multiple_of(marker_every) {
                // the curve at s = j/(samples − 1) in one cumulative pass (module frames of samples − 1 pieces)
                let ok = gen.shape().module_frames(&sp.a, &mut curve).is_ok();
                let points = curve
                    .iter()
                    .filter(|_| ok)
                    .map(|f| Point {
                        x: f.position.x,
                        y: f.position.y,
                        z: 0.0,
                    })
                    .collect();
                let m = Marker {
                    header: header.clone(),
                    ns: "backbone".into(),
                    kind: marker::LINE_STRIP,
                    action: marker::ADD,
                    scale: Vector3 {
                        x: 0.005,
                        y: 0.0,
                        z: 0.0,
                    },
                    color: if feasible {
                        ColorRGBA {
                            r: 0.1,
                            g: 0.8,
                            b: 0.3,
                            a: 1.0,
                        }
                    } else {
                        ColorRGBA {
                            r: 0.9,
                            g: 0.5,
                            b: 0.1,
                            a: 1.0,
                        }
                    },
                    points,
                    ..Marker::default()
                };
                counters.record_publish(marker_pub.publish(m).is_ok());
            }
            let msg = BackboneSetpoint {
                header,
                parametrization: gen.shape().code(),
                parametrization_name: gen.shape().name().into(),
                coefficients: sp.a[..k].to_vec(),
                rates: sp.ad[..k].to_vec(),
                accelerations: sp.add[..k].to_vec(),
                source: gen.source().code(),
                source_name: gen.source().name().into(),
                trajectory_time: gen.time(),
                status: if feasible {
                    backbone_status::OK
                } else {
                    backbone_status::HOLDING
                },
                status_message: status_msg,
                holding_count: gen.holding_ticks(),
                goals_accepted: acc,
                goals_rejected: rej,
                tip: [tip.p.x, tip.p.y],
                tip_velocity: [tip.v.x, tip.v.y],
                tip_acceleration: [tip.a.x, tip.a.y],
                module_count: n as u32,
                module_width: width,
                frame_x: if frames_ok {
                    frames.iter().map(|f| f.position.x).collect()
                } else {
                    vec![]
                },
                frame_y: if frames_ok {
                    frames.iter().map(|f| f.position.y).collect()
                } else {
                    vec![]
                },
                frame_theta: if frames_ok {
                    frames.iter().map(|f| f.theta).collect()
                } else {
                    vec![]
                },
                leg_lengths: if frames_ok { legs.clone() } else { vec![] },
                tunnel_h,
                tunnel_segment_lengths: seg_l.clone(),
                tunnel_segment_curvatures: seg_k.clone(),
            };
            if use_sim_time {
                last_sp = Some(msg.clone());
            }
            counters.record_publish(sp_pub.publish(msg).is_ok());
            if shutdown.load(Ordering::Relaxed) {
                loop_stop.store(true, Ordering::SeqCst);
            }
        }
    };
    let handle = Cycles::new(use_sim_time, &sim_clock, &[0], &node.shutdown).spawn(
        LoopConfig {
            name: "backbone".into(),
            rate_hz,
        },
        loop_stop,
        body,
    )?;
    {
        let counters = counters.clone();
        let source = node
            .params
            .read(|t| t.get_str("source").map(str::to_string))?;
        diagnostics::spawn(
            &mut node,
            handle.stats.clone(),
            counters.clone(),
            move || {
                let holding_now = counters.mode.load(Ordering::Relaxed) == 1;
                let text = status_text.lock().map(|s| s.clone()).unwrap_or_default();
                Extra {
                    level: if holding_now {
                        diag_level::WARN
                    } else {
                        diag_level::OK
                    },
                    message: if holding_now {
                        format!("holding the last feasible setpoint: {text}")
                    } else {
                        "ok".into()
                    },
                    mode: source.clone(),
                    values: vec![
                        (
                            "holding_count".into(),
                            holding.load(Ordering::Relaxed).to_string(),
                        ),
                        (
                            "goals_accepted".into(),
                            goal_stats[0].load(Ordering::Relaxed).to_string(),
                        ),
                        (
                            "goals_rejected".into(),
                            goal_stats[1].load(Ordering::Relaxed).to_string(),
                        ),
                        ("last_infeasible_reason".into(), text),
                    ],
                }
            },
        )?;
    }
    node.wait_for_shutdown();
    let _ = handle.join();
    drop(node);
    Ok(())
}
