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

use crate::bus::msgs::{backbone_status, BackboneSetpoint, ColorRGBA, Marker, PointStamped};
use crate::bus::node::Throttle;
use crate::bus::nodes::{line_strip, snake_topics as topics};
use crate::bus::params::ParamError;
use crate::bus::runner::{set_text, Cycle, Io, Latest, Need, NodeLogic, Role};
use crate::bus::topic::Pub;
use crate::model::backbone::arc::Arc;
use crate::model::backbone::bessel::Bessel;
use crate::model::backbone::fit::truss_leg_lengths;
use crate::model::backbone::slither::Slither;
use crate::model::backbone::trajectory::{Generator, GoalTiming, Shape, Source, TipPath};
use crate::model::backbone::tunnel::{Tunnel, TunnelConfig, TunnelSegment};
use crate::model::backbone::{Frame2, Quadrature, Vec2};
use crate::{declare_params, named_enum, node_modes};
use nalgebra::Isometry2;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc as Shared;
use std::time::{Duration, Instant};

named_enum! {
    /// Backbone parametrization (`parametrization` parameter).
    pub enum Parametrization { Arc = "arc", Bessel = "bessel", Tunnel = "tunnel" }
}

named_enum! {
    /// Setpoint source until a tip goal arrives (`source` parameter).
    pub enum SourceKind {
        /// `static_coeffs`.
        Static = "static",
        /// A tip line.
        Line = "line",
        /// A tip circle.
        Circle = "circle",
        /// Tip waypoints.
        Waypoints = "waypoints",
        /// The s1(t) schedule of paper 001 §4.
        Tunnel = "tunnel",
    }
}

const K: f64 = PI / 0.2;

declare_params! {
    /// Parameters of `backbone_setpoints` (besides the runner's `rate_hz`, `use_sim_time`).
    pub struct BackboneSetpointsParams {
        #[ro] parametrization: Parametrization = Parametrization::Arc, "backbone parametrization";
        #[ro] source: SourceKind = SourceKind::Circle, "setpoint source until a tip goal arrives";
        #[ro] modules: usize [1, 10000] = 10, "number of modules n";
        #[ro] module_width: f64 [1e-6, 10.0] = 0.1, "truss face width w, m";
        #[ro] static_coeffs: Vec<f64> [-100.0, 100.0] = vec![1.0, 1.0], "coefficients of source `static` (arc: a1 rad, a2; bessel: a1, a2 rad; tunnel: s1)";
        #[ro] line_from: [f64; 2] [-100.0, 100.0] = [0.8, 0.3], "line start (x, y), m";
        #[ro] line_to: [f64; 2] [-100.0, 100.0] = [0.6, -0.3], "line end (x, y), m";
        #[ro] line_duration: f64 [1e-3, 1e6] = 3.0, "line duration, s";
        #[ro] circle_centre: [f64; 2] [-100.0, 100.0] = [0.75, 0.25], "circle centre (x, y), m";
        #[ro] circle_radius: f64 [1e-6, 10.0] = 0.1, "circle radius, m";
        #[ro] circle_period: f64 [-1e6, 1e6] = 1.0, "circle period, s (negative: clockwise)";
        #[ro] circle_phase: f64 [-10.0, 10.0] = 0.0, "circle start angle, rad";
        #[ro] circle_ramp: f64 [0.0, 1e6] = 1.0, "ramp-up of the angular rate, s";
        #[ro] waypoints_x: Vec<f64> [-100.0, 100.0] = vec![0.8, 0.6, 0.6, 0.8], "waypoint x, m";
        #[ro] waypoints_y: Vec<f64> [-100.0, 100.0] = vec![0.0, 0.3, -0.3, 0.0], "waypoint y, m";
        #[ro] waypoints_times: Vec<f64> [0.0, 1e6] = vec![0.0, 1.5, 3.5, 5.0], "arrival time of each waypoint, s (strictly increasing)";
        #[ro] waypoints_repeat: bool = true, "repeat the waypoint path (it must end where it starts)";
        #[ro] tunnel_h: f64 [1e-6, 1.0] = 0.4, "tunnel entrance distance h along +x, m";
        #[ro] tunnel_segment_lengths: Vec<f64> [1e-9, 100.0] = vec![0.2, 0.2, 0.2], "tunnel centre-line piece lengths, m (paper 001 §4: three semicircles)";
        #[ro] tunnel_segment_curvatures: Vec<f64> [-1e6, 1e6] = vec![-K, K, -K], "tunnel centre-line piece curvatures, 1/m (0 = straight)";
        #[ro] tunnel_times: Vec<f64> [0.0, 1e6] = vec![0.0, 6.0, 8.0, 14.0], "s1 schedule times, s";
        #[ro] tunnel_s1: Vec<f64> [0.0, 1.0] = vec![1.0, 0.44, 0.44, 1.0], "s1 schedule values (exterior length; h < s1 <= 1)";
        goal_speed: f64 [1e-6, 100.0] = 0.2, "peak tip speed toward a goal, m/s";
        goal_min_time: f64 [1e-3, 1e3] = 0.5, "shortest goal transition, s";
        #[ro] marker_rate_hz: f64 [0.1, 1000.0] = 30.0, "backbone marker rate, Hz";
        #[ro] marker_samples: usize [2, 10001] = 101, "points of the marker line strip";
    }
    check = check;
}

fn check(p: &BackboneSetpointsParams) -> Result<(), ParamError> {
    generator(p).map(|_| ())
}

fn check_reason(field: &str, e: impl std::fmt::Display) -> ParamError {
    ParamError::Check {
        reason: format!("{field}: {e}"),
    }
}

fn tunnel_config(p: &BackboneSetpointsParams) -> Result<TunnelConfig, ParamError> {
    let (l, k) = (&p.tunnel_segment_lengths, &p.tunnel_segment_curvatures);
    if l.len() != k.len() {
        return Err(check_reason(
            "tunnel_segment_lengths / tunnel_segment_curvatures",
            format!("have {} and {} elements; they must match", l.len(), k.len()),
        ));
    }
    Ok(TunnelConfig {
        h: p.tunnel_h,
        segments: l
            .iter()
            .zip(k)
            .map(|(&length, &curvature)| TunnelSegment { length, curvature })
            .collect(),
    })
}

/// The shape and source the parameters describe (every field checked; the error names it).
pub fn generator(p: &BackboneSetpointsParams) -> Result<Generator, ParamError> {
    let quad = Quadrature::new(64, 8).expect("static rule");
    let shape = match p.parametrization {
        Parametrization::Bessel => Shape::Bessel(Bessel::new()),
        Parametrization::Tunnel => {
            let tunnel = Tunnel::new(&tunnel_config(p)?).map_err(|e| check_reason("tunnel", e))?;
            Shape::Slither(Slither::new(tunnel, quad))
        }
        Parametrization::Arc => Shape::Arc(Arc::new()),
    };
    let xy = |v: [f64; 2]| Vec2::new(v[0], v[1]);
    let source = match p.source {
        SourceKind::Static => {
            let c = &p.static_coeffs;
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
        SourceKind::Line => Source::Tip(TipPath::Line {
            from: xy(p.line_from),
            to: xy(p.line_to),
            duration: p.line_duration,
        }),
        SourceKind::Circle => Source::Tip(TipPath::Circle {
            centre: xy(p.circle_centre),
            radius: p.circle_radius,
            period: p.circle_period,
            phase: p.circle_phase,
            ramp: p.circle_ramp,
        }),
        SourceKind::Waypoints => {
            let (x, y) = (&p.waypoints_x, &p.waypoints_y);
            if x.len() != y.len() {
                return Err(check_reason(
                    "waypoints_x / waypoints_y",
                    format!("have {} and {} elements; they must match", x.len(), y.len()),
                ));
            }
            Source::Tip(TipPath::Waypoints {
                points: x.iter().zip(y).map(|(&x, &y)| Vec2::new(x, y)).collect(),
                times: p.waypoints_times.clone(),
                repeat: p.waypoints_repeat,
            })
        }
        SourceKind::Tunnel => {
            let Shape::Slither(sl) = &shape else {
                return Err(check_reason(
                    "source",
                    "`tunnel` needs parametrization `tunnel`",
                ));
            };
            let sch = sl
                .tunnel()
                .schedule(&p.tunnel_times, &p.tunnel_s1)
                .map_err(|e| check_reason("tunnel_times / tunnel_s1", e))?;
            Source::Tunnel(sch)
        }
    };
    let timing = GoalTiming {
        speed: p.goal_speed,
        min_time: p.goal_min_time,
    };
    Generator::new(shape, source, timing).map_err(|e| {
        check_reason(
            &format!(
                "parametrization `{}` with source `{}`",
                p.parametrization, p.source
            ),
            e,
        )
    })
}

/// What the source did in a period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackboneMode {
    /// The setpoint of the source (or goal) is feasible.
    Ok,
    /// Infeasible: the last feasible setpoint is held (`status_message` says why).
    Holding,
}

node_modes!(BackboneMode {
    Ok = (0, "ok", OK, "ok"),
    Holding = (1, "holding", WARN, "holding the last feasible setpoint"),
});

/// The node (see the module docs).
pub struct BackboneSetpointsNode {
    gen: Generator,
    p: BackboneSetpointsParams,
    goal: Shared<Latest<Vec2>>,
    last_goal: Option<Instant>,
    sp_pub: Pub<BackboneSetpoint>,
    marker_pub: Pub<Marker>,
    msg: BackboneSetpoint,
    marker: Marker,
    marker_every: u64,
    frames: Vec<Frame2>,
    curve: Vec<Frame2>,
    iso: Vec<Isometry2<f64>>,
    last_index: u64,
    last_err: Option<crate::model::backbone::BackboneError>,
    holding: Shared<AtomicU64>,
    goals: [Shared<AtomicU64>; 2],
    reason: Shared<std::sync::Mutex<String>>,
    /// The source's name in `/diagnostics` (`source`): a low-rate signal of where the setpoint comes from.
    source_text: Shared<std::sync::Mutex<String>>,
    source_shown: &'static str,
    warn: Throttle,
}

impl NodeLogic for BackboneSetpointsNode {
    type Params = BackboneSetpointsParams;
    type Mode = BackboneMode;
    const NAME: &'static str = "backbone_setpoints";
    const THREAD: &'static str = "backbone";
    const ROLE: Role = Role::Source;

    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self> {
        let gen = generator(p)?;
        let n = p.modules;
        let goal = io.input(topics::TIP_GOAL, Need::Optional, |m: &PointStamped| {
            let q = m.point;
            if q.x.is_finite() && q.y.is_finite() && q.z.is_finite() {
                Ok(Vec2::new(q.x, q.y))
            } else {
                Err(format!("non-finite tip goal ({}, {}, {})", q.x, q.y, q.z))
            }
        })?;
        let (h, seg_l, seg_k) = match gen.shape() {
            Shape::Slither(s) => (
                s.tunnel().h(),
                s.tunnel().segments().iter().map(|g| g.length).collect(),
                s.tunnel().segments().iter().map(|g| g.curvature).collect(),
            ),
            _ => (0.0, vec![], vec![]),
        };
        let k = gen.shape().len();
        let mut msg = BackboneSetpoint {
            coefficients: vec![0.0; k],
            rates: vec![0.0; k],
            accelerations: vec![0.0; k],
            module_count: n as u32,
            module_width: p.module_width,
            frame_x: vec![0.0; n + 1],
            frame_y: vec![0.0; n + 1],
            frame_theta: vec![0.0; n + 1],
            leg_lengths: vec![0.0; 3 * n],
            tunnel_h: h,
            tunnel_segment_lengths: seg_l,
            tunnel_segment_curvatures: seg_k,
            ..BackboneSetpoint::default()
        };
        msg.header.frame_id = "snake_base".into();
        let green = ColorRGBA {
            r: 0.1,
            g: 0.8,
            b: 0.3,
            a: 1.0,
        };
        Ok(BackboneSetpointsNode {
            p: p.clone(),
            goal,
            last_goal: None,
            sp_pub: io.reply_publisher(topics::BACKBONE_SETPOINT)?,
            marker_pub: io.publisher(topics::BACKBONE_MARKER)?,
            msg,
            marker: line_strip("snake_base", "backbone", 0.005, green, p.marker_samples),
            marker_every: (1.0 / (p.marker_rate_hz * io.period())).round().max(1.0) as u64,
            frames: vec![Frame2::default(); n + 1],
            curve: vec![Frame2::default(); p.marker_samples],
            iso: vec![Isometry2::identity(); n + 1],
            last_index: 0,
            last_err: None,
            holding: io.diag_counter("holding_count"),
            goals: [
                io.diag_counter("goals_accepted"),
                io.diag_counter("goals_rejected"),
            ],
            reason: io.diag_text("last_infeasible_reason"),
            source_text: io.diag_text("source"),
            source_shown: "",
            warn: Throttle::new(Duration::from_secs(2)),
            gen,
        })
    }

    fn reconfigure(&mut self, p: &Self::Params) {
        self.gen.set_timing(GoalTiming {
            speed: p.goal_speed,
            min_time: p.goal_min_time,
        });
        self.p = p.clone();
    }

    fn reset(&mut self) {
        if let Ok(g) = generator(&self.p) {
            self.gen = g;
        }
        self.last_index = 0;
        self.last_err = None;
        self.last_goal = self.goal.load().map(|g| g.stamp);
    }

    fn cycle(&mut self, c: &mut Cycle) -> BackboneMode {
        if let Some(g) = self.goal.load() {
            if self.last_goal != Some(g.stamp) {
                self.last_goal = Some(g.stamp);
                if let Err(e) = self.gen.set_goal(g.value) {
                    self.warn
                        .warn(|| format!("tip goal ({}, {}) refused: {e}", g.value.x, g.value.y));
                }
            }
        }
        // advance by the deadlines that passed (the runner skips missed ones after an overrun)
        let periods = c.tick.index.saturating_sub(self.last_index).max(1) as f64;
        self.last_index = c.tick.index;
        let dt = if c.tick.index == 0 {
            0.0
        } else {
            periods * c.tick.dt
        };
        let sp = *self.gen.step(dt);
        let k = self.gen.shape().len();
        let feasible = self.gen.status().is_none();
        self.msg
            .leg_lengths
            .resize(3 * (self.frames.len() - 1), 0.0);
        let mut frames_ok = self
            .gen
            .shape()
            .module_frames(&sp.a, &mut self.frames)
            .is_ok();
        if frames_ok {
            for (h, f) in self.iso.iter_mut().zip(&self.frames) {
                *h = f.isometry();
            }
            frames_ok =
                truss_leg_lengths(&self.iso, self.msg.module_width, &mut self.msg.leg_lengths)
                    .is_ok();
        }
        if self.gen.status() != self.last_err.as_ref() {
            // the reason text changes rarely: formatted (and allocated) only then
            self.last_err = self.gen.status().cloned();
            let text = self
                .last_err
                .as_ref()
                .map(|e| e.to_string())
                .unwrap_or_default();
            if self.last_err.is_some() {
                *self.reason.lock().unwrap_or_else(|p| p.into_inner()) = text.clone();
            }
            self.msg.status_message = text;
        }
        let (acc, rej) = self.gen.goal_counts();
        let source = self.gen.source().name();
        if source != self.source_shown {
            // changes only with the source: the lock is taken (and the text copied) only then
            self.source_shown = source;
            let mut t = self.source_text.lock().unwrap_or_else(|p| p.into_inner());
            t.clear();
            t.push_str(source);
        }
        self.holding
            .store(self.gen.holding_ticks(), Ordering::Relaxed);
        self.goals[0].store(acc, Ordering::Relaxed);
        self.goals[1].store(rej, Ordering::Relaxed);
        let stamp = c.stamp();
        if c.tick.index.is_multiple_of(self.marker_every) {
            // the curve at s = j/(samples − 1) in one cumulative pass (module frames of samples − 1 pieces)
            let ok = self
                .gen
                .shape()
                .module_frames(&sp.a, &mut self.curve)
                .is_ok();
            self.marker.header.stamp = stamp;
            self.marker.color = if feasible {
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
            };
            for (pt, f) in self.marker.points.iter_mut().zip(&self.curve) {
                pt.x = if ok { f.position.x } else { 0.0 };
                pt.y = if ok { f.position.y } else { 0.0 };
            }
            self.marker_pub.publish(&self.marker);
        }
        let tip = self.gen.tip();
        let m = &mut self.msg;
        m.header.stamp = stamp;
        m.parametrization = self.gen.shape().code();
        set_text(&mut m.parametrization_name, self.gen.shape().name());
        m.coefficients.copy_from_slice(&sp.a[..k]);
        m.rates.copy_from_slice(&sp.ad[..k]);
        m.accelerations.copy_from_slice(&sp.add[..k]);
        m.source = self.gen.source().code();
        set_text(&mut m.source_name, self.gen.source().name());
        m.trajectory_time = self.gen.time();
        m.status = if feasible {
            backbone_status::OK
        } else {
            backbone_status::HOLDING
        };
        m.holding_count = self.gen.holding_ticks();
        m.goals_accepted = acc;
        m.goals_rejected = rej;
        m.tip = [tip.p.x, tip.p.y];
        m.tip_velocity = [tip.v.x, tip.v.y];
        m.tip_acceleration = [tip.a.x, tip.a.y];
        let n = self.frames.len();
        // frames and legs only when they evaluated (an empty list otherwise, as the message documents)
        m.frame_x.resize(if frames_ok { n } else { 0 }, 0.0);
        m.frame_y.resize(m.frame_x.len(), 0.0);
        m.frame_theta.resize(m.frame_x.len(), 0.0);
        for (i, f) in self.frames.iter().enumerate().take(m.frame_x.len()) {
            m.frame_x[i] = f.position.x;
            m.frame_y[i] = f.position.y;
            m.frame_theta[i] = f.theta;
        }
        if !frames_ok {
            m.leg_lengths.clear();
        }
        self.sp_pub.publish(&self.msg);
        if feasible {
            BackboneMode::Ok
        } else {
            BackboneMode::Holding
        }
    }
}

/// Runs the node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    crate::bus::runner::run_main::<BackboneSetpointsNode>(argv)
}
