//! Node `spatial_setpoints`: time-varying helix setpoints of the spatial snake at the control rate (paper 000 §4,
//! paper 002 §2.2; [`crate::model::backbone::helix_path`]), with the real Stewart modules fitted to them.
//!
//! - publishes `spatial/backbone_setpoint` (`continuum_msgs/SpatialSetpoint`) every period: the helix coefficients
//!   a = (ω1, ω2, ω3, ε) with their exact rates and accelerations (the torque node's input), the source and its
//!   status, the tip jet, the n + 1 module-boundary frames as poses and the 6n leg lengths (DESIGN.md numbering);
//! - publishes `spatial/backbone_marker` (LINE_STRIP of the curve in 3-D, frame `spatial_base`, `marker_rate_hz`);
//! - subscribes `spatial/tip_goal` (`geometry_msgs/PointStamped`, x, y, z m): each new goal starts a quintic
//!   transition from the current tip jet to rest at the goal (refused — counted and reported, the setpoint
//!   unchanged — when no helix of the configured torsion reaches it within the stretch limits); non-finite goals
//!   are dropped and counted;
//! - `parametrization`: `helix` (the torque node's closed form) or `spatial_modal` (the same setpoints as the
//!   spatial modal backbone's coefficients (ω1, 0, ω2, 0, ω3, 0, ε, 0), exact: the torque node then runs the modal
//!   quadrature — the general spatial path — at the control rate);
//! - sources (`source`): `static` (`static_coeffs`, all four coefficients), `line`, `circle` (any plane, given its
//!   normal), `waypoints` (3-D tip paths with torsion ω1 = `torsion` fixed: the tip map of (ω2, ω3, ε) is square, so
//!   the rates are the exact derivatives of the coefficients);
//! - an infeasible evaluation never publishes NaN: the last feasible setpoint is held with zero rates, `status` =
//!   HOLDING and `status_message` gives the reason (diagnostics WARN).
//!
//! `use_sim_time: true`: one setpoint per step of `/clock` (the lock-step fake hardware), stamped with that sim time.

use crate::bus::declared::NamedEnum;
use crate::bus::msgs::{
    backbone_status, spatial_param, ColorRGBA, Marker, PointStamped, Pose, SpatialSetpoint,
};
use crate::bus::node::Throttle;
use crate::bus::nodes::line_strip;
use crate::bus::nodes::spatial_common::{spatial_topics as topics, StewartParams};
use crate::bus::params::ParamError;
use crate::bus::runner::{set_text, Cycle, Io, Latest, Need, NodeLogic, Role};
use crate::bus::topic::Pub;
use crate::math::Vec3;
use crate::model::backbone::helix::{Helix, HelixCoeffs};
use crate::model::backbone::helix_path::{HelixGenerator, Source3, TipPath3};
use crate::model::backbone::spatial::SpatialFrame;
use crate::model::backbone::trajectory::GoalTiming;
use crate::model::dynamics::spatial::StewartConfig;
use crate::{declare_params, named_enum, node_modes};
use nalgebra::{Rotation3, UnitQuaternion};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc as Shared;
use std::time::{Duration, Instant};

named_enum! {
    /// Backbone parametrization of the published setpoint (`parametrization` parameter).
    pub enum SpatialParametrization {
        /// The helix a = (ω1, ω2, ω3, ε): the torque node's closed form.
        Helix = "helix",
        /// The same helix setpoints in the coefficients of the spatial modal backbone (ω1, 0, ω2, 0, ω3, 0, ε, 0),
        /// exact: the torque node then runs its modal quadrature, the general spatial path.
        SpatialModal = "spatial_modal",
    }
}

named_enum! {
    /// Setpoint source until a tip goal arrives (`source` parameter).
    pub enum SpatialSource {
        /// `static_coeffs`.
        Static = "static",
        /// A 3-D tip line.
        Line = "line",
        /// A tip circle in the plane normal to `circle_normal`.
        Circle = "circle",
        /// 3-D tip waypoints.
        Waypoints = "waypoints",
    }
}

declare_params! {
    /// Parameters of `spatial_setpoints` (besides the runner's `rate_hz`, `use_sim_time`).
    pub struct SpatialSetpointsParams {
        #[ro] parametrization: SpatialParametrization = SpatialParametrization::Helix, "parametrization of the published setpoint";
        #[ro] source: SpatialSource = SpatialSource::Circle, "setpoint source until a tip goal arrives";
        #[ro] modules: usize [1, 10000] = 20, "number of modules n (6n legs)";
        #[ro] torsion: f64 [-100.0, 100.0] = 0.0, "torsion ω1 of tip-driven helices, rad per unit s (0: constant-curvature arcs)";
        #[ro] stretch_min: f64 [-0.99, 0.0] = -0.3, "smallest stretch ε a setpoint may have (the legs' stroke)";
        #[ro] stretch_max: f64 [0.0, 10.0] = 0.3, "largest stretch ε a setpoint may have";
        #[ro] static_coeffs: [f64; 4] [-100.0, 100.0] = [0.0, 0.3, -0.6, 0.0], "coefficients (ω1, ω2, ω3 rad, ε) of source `static`";
        #[ro] line_from: [f64; 3] [-100.0, 100.0] = [0.9, 0.2, 0.2], "line start (x, y, z), m";
        #[ro] line_to: [f64; 3] [-100.0, 100.0] = [0.85, -0.2, -0.25], "line end, m";
        #[ro] line_duration: f64 [1e-3, 1e6] = 3.0, "line duration, s";
        #[ro] circle_centre: [f64; 3] [-100.0, 100.0] = [0.9, 0.0, 0.0], "circle centre (x, y, z), m";
        #[ro] circle_radius: f64 [1e-6, 10.0] = 0.25, "circle radius, m";
        #[ro] circle_normal: [f64; 3] [-1.0, 1.0] = [1.0, 0.0, 0.0], "circle plane normal (counter-clockwise about it)";
        #[ro] circle_period: f64 [-1e6, 1e6] = 2.0, "circle period, s (negative: clockwise)";
        #[ro] circle_phase: f64 [-10.0, 10.0] = 0.0, "circle start angle, rad (0 at normal × z)";
        #[ro] circle_ramp: f64 [0.0, 1e6] = 1.0, "ramp-up of the angular rate, s";
        #[ro] waypoints_x: Vec<f64> [-100.0, 100.0] = vec![0.9, 0.8, 0.8, 0.9], "waypoint x, m";
        #[ro] waypoints_y: Vec<f64> [-100.0, 100.0] = vec![0.0, 0.3, -0.2, 0.0], "waypoint y, m";
        #[ro] waypoints_z: Vec<f64> [-100.0, 100.0] = vec![0.0, 0.2, -0.3, 0.0], "waypoint z, m";
        #[ro] waypoints_times: Vec<f64> [0.0, 1e6] = vec![0.0, 1.5, 3.5, 5.0], "arrival time of each waypoint, s (strictly increasing)";
        #[ro] waypoints_repeat: bool = true, "repeat the waypoint path (it must end where it starts)";
        goal_speed: f64 [1e-6, 100.0] = 0.2, "peak tip speed toward a goal, m/s";
        goal_min_time: f64 [1e-3, 1e3] = 0.5, "shortest goal transition, s";
        #[ro] marker_rate_hz: f64 [0.1, 1000.0] = 30.0, "backbone marker rate, Hz";
        #[ro] marker_samples: usize [2, 10001] = 101, "points of the marker line strip";
    }
    groups { stewart: StewartParams }
    check = check;
}

fn check(p: &SpatialSetpointsParams) -> Result<(), ParamError> {
    generator(p).map(|_| ())
}

fn check_reason(field: &str, e: impl std::fmt::Display) -> ParamError {
    ParamError::Check {
        reason: format!("{field}: {e}"),
    }
}

/// The generator the parameters describe (every field checked; the error names it).
pub fn generator(p: &SpatialSetpointsParams) -> Result<HelixGenerator, ParamError> {
    let v3 = |v: [f64; 3]| Vec3::new(v[0], v[1], v[2]);
    let source = match p.source {
        SpatialSource::Static => Source3::Static(HelixCoeffs::from(p.static_coeffs)),
        SpatialSource::Line => Source3::Tip(TipPath3::Line {
            from: v3(p.line_from),
            to: v3(p.line_to),
            duration: p.line_duration,
        }),
        SpatialSource::Circle => Source3::Tip(TipPath3::Circle {
            centre: v3(p.circle_centre),
            radius: p.circle_radius,
            normal: v3(p.circle_normal),
            period: p.circle_period,
            phase: p.circle_phase,
            ramp: p.circle_ramp,
        }),
        SpatialSource::Waypoints => {
            let (x, y, z) = (&p.waypoints_x, &p.waypoints_y, &p.waypoints_z);
            if x.len() != y.len() || x.len() != z.len() {
                return Err(check_reason(
                    "waypoints_x / waypoints_y / waypoints_z",
                    format!(
                        "have {}, {} and {} elements; they must match",
                        x.len(),
                        y.len(),
                        z.len()
                    ),
                ));
            }
            Source3::Tip(TipPath3::Waypoints {
                points: (0..x.len()).map(|i| Vec3::new(x[i], y[i], z[i])).collect(),
                times: p.waypoints_times.clone(),
                repeat: p.waypoints_repeat,
            })
        }
    };
    let timing = GoalTiming {
        speed: p.goal_speed,
        min_time: p.goal_min_time,
    };
    HelixGenerator::new(p.torsion, [p.stretch_min, p.stretch_max], source, timing)
        .map_err(|e| check_reason(&format!("source `{}`", p.source), e))
}

/// What the source did in a period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpatialSetpointMode {
    /// The setpoint of the source (or goal) is feasible.
    Ok,
    /// Infeasible: the last feasible setpoint is held.
    Holding,
}

node_modes!(SpatialSetpointMode {
    Ok = (0, "ok", OK, "ok"),
    Holding = (1, "holding", WARN, "holding the last feasible setpoint"),
});

/// A pose message of a backbone frame.
pub fn pose_of(f: &SpatialFrame) -> Pose {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(f.rotation));
    let mut p = Pose::default();
    p.position.x = f.position.x;
    p.position.y = f.position.y;
    p.position.z = f.position.z;
    p.orientation.x = q.i;
    p.orientation.y = q.j;
    p.orientation.z = q.k;
    p.orientation.w = q.w;
    p
}

/// The 6n leg lengths of the modules between consecutive `frames` into `out`.
pub fn stewart_leg_lengths(st: &StewartConfig, frames: &[SpatialFrame], out: &mut [f64]) {
    let joints = st.joints(); // (the joint directions once per call, not 12 sines and cosines per module)
    for (i, w) in frames.windows(2).enumerate() {
        for (k, (v, _)) in st.legs_with(&joints, &w[0], &w[1]).iter().enumerate() {
            out[6 * i + k] = v.norm();
        }
    }
}

/// The node (see the module docs).
pub struct SpatialSetpointsNode {
    gen: HelixGenerator,
    p: SpatialSetpointsParams,
    stewart: StewartConfig,
    goal: Shared<Latest<Vec3>>,
    last_goal: Option<Instant>,
    sp_pub: Pub<SpatialSetpoint>,
    marker_pub: Pub<Marker>,
    msg: SpatialSetpoint,
    marker: Marker,
    marker_every: u64,
    frames: Vec<SpatialFrame>,
    curve: Vec<SpatialFrame>,
    legs: Vec<f64>,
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

impl NodeLogic for SpatialSetpointsNode {
    type Params = SpatialSetpointsParams;
    type Mode = SpatialSetpointMode;
    const NAME: &'static str = "spatial_setpoints";
    const THREAD: &'static str = "spatial_sp";
    const ROLE: Role = Role::Source;

    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self> {
        let gen = generator(p)?;
        let n = p.modules;
        let stewart = p.stewart.config(1.0);
        stewart
            .validate()
            .map_err(|e| anyhow::anyhow!("parameters: {e}"))?;
        let goal = io.input(topics::TIP_GOAL, Need::Optional, |m: &PointStamped| {
            let q = m.point;
            if q.x.is_finite() && q.y.is_finite() && q.z.is_finite() {
                Ok(Vec3::new(q.x, q.y, q.z))
            } else {
                Err(format!("non-finite tip goal ({}, {}, {})", q.x, q.y, q.z))
            }
        })?;
        let (code, k) = match p.parametrization {
            SpatialParametrization::Helix => (spatial_param::HELIX, 4),
            SpatialParametrization::SpatialModal => (spatial_param::SPATIAL_MODAL, 8),
        };
        let mut msg = SpatialSetpoint {
            parametrization: code,
            parametrization_name: p.parametrization.name().into(),
            coefficients: vec![0.0; k],
            rates: vec![0.0; k],
            accelerations: vec![0.0; k],
            module_count: n as u32,
            base_radius: stewart.base_radius,
            top_radius: stewart.top_radius,
            base_half_angle: stewart.base_half_angle,
            top_half_angle: stewart.top_half_angle,
            frames: vec![Pose::default(); n + 1],
            leg_lengths: vec![0.0; 6 * n],
            ..SpatialSetpoint::default()
        };
        msg.header.frame_id = "spatial_base".into();
        let green = ColorRGBA {
            r: 0.1,
            g: 0.8,
            b: 0.3,
            a: 1.0,
        };
        Ok(SpatialSetpointsNode {
            p: p.clone(),
            stewart,
            goal,
            last_goal: None,
            sp_pub: io.reply_publisher(topics::BACKBONE_SETPOINT)?,
            marker_pub: io.publisher(topics::BACKBONE_MARKER)?,
            msg,
            marker: line_strip("spatial_base", "backbone", 0.005, green, p.marker_samples),
            marker_every: (1.0 / (p.marker_rate_hz * io.period())).round().max(1.0) as u64,
            frames: vec![SpatialFrame::identity(); n + 1],
            curve: vec![SpatialFrame::identity(); p.marker_samples],
            legs: vec![0.0; 6 * n],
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

    fn cycle(&mut self, c: &mut Cycle) -> SpatialSetpointMode {
        if let Some(g) = self.goal.load() {
            if self.last_goal != Some(g.stamp) {
                self.last_goal = Some(g.stamp);
                if let Err(e) = self.gen.set_goal(g.value) {
                    let v = g.value;
                    self.warn
                        .warn(|| format!("tip goal ({}, {}, {}) refused: {e}", v.x, v.y, v.z));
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
        let feasible = self.gen.status().is_none();
        let frames_ok = Helix.module_frames(&sp.a, &mut self.frames).is_ok();
        if frames_ok {
            stewart_leg_lengths(&self.stewart, &self.frames, &mut self.legs);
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
            let ok = Helix.module_frames(&sp.a, &mut self.curve).is_ok();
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
                let x = if ok { f.position } else { Vec3::zeros() };
                (pt.x, pt.y, pt.z) = (x.x, x.y, x.z);
            }
            self.marker_pub.publish(&self.marker);
        }
        let tip = self.gen.tip();
        let m = &mut self.msg;
        m.header.stamp = stamp;
        for (dst, src) in [
            (&mut m.coefficients, &sp.a),
            (&mut m.rates, &sp.ad),
            (&mut m.accelerations, &sp.add),
        ] {
            if dst.len() == 4 {
                dst.copy_from_slice(src.as_slice());
            } else {
                // modal layout (ωx0, ωx1, ωy0, ωy1, ωz0, ωz1, ε0, ε1): the constant modes carry the helix
                dst.fill(0.0);
                for (j, v) in src.iter().enumerate() {
                    dst[2 * j] = *v;
                }
            }
        }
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
        m.tip = [tip.p.x, tip.p.y, tip.p.z];
        m.tip_velocity = [tip.v.x, tip.v.y, tip.v.z];
        m.tip_acceleration = [tip.a.x, tip.a.y, tip.a.z];
        // frames and legs only when they evaluated (empty otherwise, as the message documents); no allocation
        // while they do: the buffers keep their capacity
        let n = self.frames.len();
        m.frames
            .resize(if frames_ok { n } else { 0 }, Pose::default());
        for (o, f) in m.frames.iter_mut().zip(&self.frames) {
            *o = pose_of(f);
        }
        m.leg_lengths.clear();
        if frames_ok {
            m.leg_lengths.extend_from_slice(&self.legs);
        }
        self.sp_pub.publish(&self.msg);
        if feasible {
            SpatialSetpointMode::Ok
        } else {
            SpatialSetpointMode::Holding
        }
    }
}

/// Runs the node until SIGINT/SIGTERM.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    crate::bus::runner::run_main::<SpatialSetpointsNode>(argv)
}
