//! Time-parametrized backbone setpoints: coefficient trajectories (a(t), ȧ(t), ä(t)) with exact derivatives, for the
//! `backbone_setpoints` node and for the torque computation that consumes them (paper 000 §4 needs ä and ȧ exactly:
//! ẍ = ∂x/∂a·ä + ȧᵀ ∂²x/∂a² ȧ).
//!
//! Sources ([`Source`]):
//! * a static setpoint (ȧ = ä = 0);
//! * a tip path ([`TipPath`]: line, circle, waypoints) with quintic timing, mapped to coefficients by the
//!   parametrization's tip IK and the exact rate maps ȧ = J⁻¹ṗ, ä = J⁻¹(p̈ − ȧᵀ ∂²x(1)/∂a² ȧ) — the curvature term is
//!   the tip acceleration of the jets with ä = 0 ([`PlanarBackbone::point_rates`]), so nothing is differenced;
//! * a tunnel manoeuvre (paper 001 §4): the s1(t) schedule of [`super::tunnel::S1Schedule`] as the coefficient of
//!   [`Slither`];
//! * an external tip goal, reached by a quintic from the current tip position, velocity and acceleration to rest at
//!   the goal ([`Quintic2`]: continuous in position, velocity and acceleration at the switch).
//!
//! Infeasible requests never produce NaN: [`Generator::step`] holds the last feasible setpoint (rates zero) and
//! reports why ([`Generator::status`]); goals are checked before they are accepted ([`Generator::set_goal`]).

use super::arc::Arc;
use super::bessel::Bessel;
use super::slither::Slither;
use super::tunnel::S1Schedule;
use super::{BackboneError, Frame2, FrameJet, PlanarBackbone, Vec2};
use nalgebra::{SVector, Vector1, Vector2};
use std::f64::consts::TAU;

/// A planar tip position with its exact first and second time derivatives (m, m/s, m/s²; base frame).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TipJet {
    /// x(1) (m).
    pub p: Vec2,
    /// ẋ(1) (m/s).
    pub v: Vec2,
    /// ẍ(1) (m/s²).
    pub a: Vec2,
}

/// Rest-to-rest quintic σ(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] with σ′, σ″ (clamped outside).
pub fn quintic_blend(tau: f64) -> (f64, f64, f64) {
    if tau <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    if tau >= 1.0 {
        return (1.0, 0.0, 0.0);
    }
    let t2 = tau * tau;
    (
        t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2),
        30.0 * t2 * (1.0 - 2.0 * tau + t2),
        60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2),
    )
}

/// A planar quintic from (p0, v0, a0) at t = 0 to (p1, v1, a1) at t = T, per axis (the unique quintic with these six
/// boundary values); evaluated with exact rates. Beyond T it returns the end state (p1, v1, a1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quintic2 {
    c: [Vec2; 6],
    duration: f64,
    end: TipJet,
}

impl Quintic2 {
    /// Quintic Hermite from `start` to `end` over `duration` s (> 0, finite).
    pub fn new(start: TipJet, end: TipJet, duration: f64) -> Result<Self, BackboneError> {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(BackboneError::Config {
                field: "duration",
                value: duration,
                allowed: "> 0 s, finite",
            });
        }
        let t = duration;
        let d = end.p - start.p;
        let (v0, v1) = (start.v * t, end.v * t);
        let (a0, a1) = (start.a * (t * t), end.a * (t * t));
        let c = [
            start.p,
            v0,
            a0 * 0.5,
            d * 10.0 - v0 * 6.0 - v1 * 4.0 - a0 * 1.5 + a1 * 0.5,
            d * -15.0 + v0 * 8.0 + v1 * 7.0 + a0 * 1.5 - a1,
            d * 6.0 - (v0 + v1) * 3.0 - a0 * 0.5 + a1 * 0.5,
        ];
        Ok(Self { c, duration, end })
    }

    /// Duration T (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// p(t), ṗ(t), p̈(t).
    pub fn eval(&self, t: f64) -> TipJet {
        if t >= self.duration {
            return self.end;
        }
        let tau = (t / self.duration).max(0.0);
        let c = &self.c;
        let p = c[0] + (c[1] + (c[2] + (c[3] + (c[4] + c[5] * tau) * tau) * tau) * tau) * tau;
        let dp = c[1]
            + (c[2] * 2.0 + (c[3] * 3.0 + (c[4] * 4.0 + c[5] * (5.0 * tau)) * tau) * tau) * tau;
        let ddp = c[2] * 2.0 + (c[3] * 6.0 + (c[4] * 12.0 + c[5] * (20.0 * tau)) * tau) * tau;
        TipJet {
            p,
            v: dp / self.duration,
            a: ddp / (self.duration * self.duration),
        }
    }
}

/// A tip path with exact rates (m, s; base frame).
#[derive(Clone, Debug, PartialEq)]
pub enum TipPath {
    /// Straight line `from` → `to`, rest to rest in `duration` s (quintic timing), then held.
    Line {
        /// Start (m).
        from: Vec2,
        /// End (m).
        to: Vec2,
        /// Duration (s, > 0).
        duration: f64,
    },
    /// Circle of `radius` about `centre`, starting at angle `phase` (rad) and going counter-clockwise once per
    /// `period` s; the angular rate ramps up from rest over `ramp` s (quintic in φ̇, so ṗ and p̈ start at zero).
    Circle {
        /// Centre (m).
        centre: Vec2,
        /// Radius (m, > 0).
        radius: f64,
        /// Period of one revolution (s, > 0; negative goes clockwise).
        period: f64,
        /// Start angle (rad).
        phase: f64,
        /// Ramp-up time of the angular rate (s, ≥ 0).
        ramp: f64,
    },
    /// Rest-to-rest quintic pieces through `points` reached at the cumulative `times` (s, strictly increasing,
    /// `times[0]` is when the path starts at `points[0]`); held at the last point, or repeated from the start when
    /// `repeat` (then the last point must equal the first).
    Waypoints {
        /// Points (m), ≥ 2.
        points: Vec<Vec2>,
        /// Arrival time of each point (s).
        times: Vec<f64>,
        /// Repeat the closed path forever.
        repeat: bool,
    },
}

impl TipPath {
    /// Checks the numbers (finite, positive durations, increasing times, closed path when repeating).
    pub fn validate(&self) -> Result<(), BackboneError> {
        let bad = |field, value, allowed| {
            Err(BackboneError::Config {
                field,
                value,
                allowed,
            })
        };
        let finite = |v: &Vec2| v.x.is_finite() && v.y.is_finite();
        match self {
            TipPath::Line { from, to, duration } => {
                if !(finite(from) && finite(to)) {
                    return bad("line.from/to", f64::NAN, "finite");
                }
                if !(duration.is_finite() && *duration > 0.0) {
                    return bad("line.duration", *duration, "> 0 s");
                }
            }
            TipPath::Circle {
                centre,
                radius,
                period,
                phase,
                ramp,
            } => {
                if !(finite(centre) && phase.is_finite()) {
                    return bad("circle.centre/phase", f64::NAN, "finite");
                }
                if !(radius.is_finite() && *radius > 0.0) {
                    return bad("circle.radius", *radius, "> 0 m");
                }
                if !(period.is_finite() && *period != 0.0) {
                    return bad("circle.period", *period, "finite, != 0 s");
                }
                if !(ramp.is_finite() && *ramp >= 0.0) {
                    return bad("circle.ramp", *ramp, ">= 0 s");
                }
            }
            TipPath::Waypoints {
                points,
                times,
                repeat,
            } => {
                if points.len() < 2 || points.len() != times.len() {
                    return bad(
                        "waypoints",
                        points.len() as f64,
                        ">= 2 points, as many times as points",
                    );
                }
                if !points.iter().all(finite) {
                    return bad("waypoints.points", f64::NAN, "finite");
                }
                for w in times.windows(2) {
                    if !(w[0].is_finite() && w[1].is_finite() && w[1] > w[0]) {
                        return bad("waypoints.times", w[1], "finite, strictly increasing");
                    }
                }
                if times[0] < 0.0 {
                    return bad("waypoints.times", times[0], "first time >= 0 s");
                }
                if *repeat && (points[0] - points[points.len() - 1]).norm() > 1e-12 {
                    return bad(
                        "waypoints.repeat",
                        (points[0] - points[points.len() - 1]).norm(),
                        "a repeated path must end where it starts (distance 0)",
                    );
                }
            }
        }
        Ok(())
    }

    /// p(t), ṗ(t), p̈(t) at path time t (s, from the start of the path).
    pub fn eval(&self, t: f64) -> TipJet {
        match self {
            TipPath::Line { from, to, duration } => {
                let (s, ds, dds) = quintic_blend(t / duration);
                let d = to - from;
                TipJet {
                    p: from + d * s,
                    v: d * (ds / duration),
                    a: d * (dds / (duration * duration)),
                }
            }
            TipPath::Circle {
                centre,
                radius,
                period,
                phase,
                ramp,
            } => {
                let w = TAU / period;
                // φ̇ = ω σ(t/ramp) during the ramp: φ = ω·ramp·Σ(τ), Σ(τ) = ∫σ = 2.5τ⁴ − 3τ⁵ + τ⁶, Σ(1) = ½.
                let (phi, dphi, ddphi) = if *ramp > 0.0 && t < *ramp {
                    let tau = t.max(0.0) / ramp;
                    let t4 = tau.powi(4);
                    let big = t4 * (2.5 - 3.0 * tau + tau * tau);
                    let (s, ds, _) = quintic_blend(tau);
                    (phase + w * ramp * big, w * s, w * ds / ramp)
                } else {
                    (phase + w * (0.5 * ramp + (t - ramp)), w, 0.0)
                };
                let (sn, cs) = phi.sin_cos();
                let r = *radius;
                TipJet {
                    p: centre + Vector2::new(cs, sn) * r,
                    v: Vector2::new(-sn, cs) * (r * dphi),
                    a: Vector2::new(-sn, cs) * (r * ddphi)
                        - Vector2::new(cs, sn) * (r * dphi * dphi),
                }
            }
            TipPath::Waypoints {
                points,
                times,
                repeat,
            } => {
                let (t0, tn) = (times[0], times[times.len() - 1]);
                let mut t = t;
                if *repeat && t > tn {
                    t = t0 + (t - t0).rem_euclid(tn - t0);
                }
                if t <= t0 {
                    return TipJet {
                        p: points[0],
                        ..TipJet::default()
                    };
                }
                if t >= tn {
                    return TipJet {
                        p: points[points.len() - 1],
                        ..TipJet::default()
                    };
                }
                let i = times.partition_point(|&ti| ti <= t) - 1;
                let dt = times[i + 1] - times[i];
                let (s, ds, dds) = quintic_blend((t - times[i]) / dt);
                let d = points[i + 1] - points[i];
                TipJet {
                    p: points[i] + d * s,
                    v: d * (ds / dt),
                    a: d * (dds / (dt * dt)),
                }
            }
        }
    }
}

/// (a, ȧ, ä) of K coefficients (units of a, per s, per s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoeffJet<const K: usize> {
    /// a.
    pub a: SVector<f64, K>,
    /// ȧ.
    pub ad: SVector<f64, K>,
    /// ä.
    pub add: SVector<f64, K>,
}

/// A parametrization with two coefficients and a tip IK (the square case: ȧ = J⁻¹ṗ).
pub trait TipSolver: PlanarBackbone<2> {
    /// Coefficients placing the tip at `target` (closed form where one exists; `guess` for iterative ones).
    fn solve_tip(
        &self,
        target: &Vec2,
        guess: &SVector<f64, 2>,
    ) -> Result<SVector<f64, 2>, BackboneError>;
}

impl TipSolver for Arc {
    fn solve_tip(&self, t: &Vec2, _: &SVector<f64, 2>) -> Result<SVector<f64, 2>, BackboneError> {
        self.ik_tip(t)
    }
}

impl TipSolver for Bessel {
    fn solve_tip(&self, t: &Vec2, _: &SVector<f64, 2>) -> Result<SVector<f64, 2>, BackboneError> {
        self.ik_tip(t)
    }
}

/// Smallest singular value of J over the largest below which [`coeffs_from_tip`] refuses: near a singular shape
/// (the straight inextensible backbone, |tip| → 1) ȧ = J⁻¹ṗ grows without bound, and such rates must not reach a
/// feed-forward.
pub const MIN_TIP_CONDITIONING: f64 = 1e-3;

/// Coefficients and their exact rates for a tip jet: a = IK(p), ȧ = J⁻¹ṗ, ä = J⁻¹(p̈ − ȧᵀ∂²x(1)/∂a²ȧ).
/// A J with σ_min/σ_max < [`MIN_TIP_CONDITIONING`] is refused ([`BackboneError::SingularJacobian`]).
pub fn coeffs_from_tip<B: TipSolver>(
    bb: &B,
    tip: &TipJet,
    guess: &SVector<f64, 2>,
) -> Result<CoeffJet<2>, BackboneError> {
    let a = bb.solve_tip(&tip.p, guess)?;
    bb.validate(&a)?;
    let j = bb.tip_jacobian(&a);
    let det = j.determinant();
    // σ² are the eigenvalues of JᵀJ: tr/2 ± √((tr/2)² − det²)
    let half = 0.5 * j.norm_squared();
    let root = (half * half - det * det).max(0.0).sqrt();
    let (smax2, smin2) = (half + root, (half - root).max(0.0));
    if det.is_nan() || smin2.is_nan() || smin2 < MIN_TIP_CONDITIONING * MIN_TIP_CONDITIONING * smax2
    {
        return Err(BackboneError::SingularJacobian { det: det.abs() });
    }
    let ji = j
        .try_inverse()
        .ok_or(BackboneError::SingularJacobian { det: det.abs() })?;
    let ad = ji * tip.v;
    let curv = bb
        .point_rates(1.0, &a, &ad, &SVector::<f64, 2>::zeros())
        .acceleration;
    let add = ji * (tip.a - curv);
    Ok(CoeffJet { a, ad, add })
}

/// The parametrizations the setpoint node serves.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// `arc` (paper 000 Eq 20-21): a = (a1, a2).
    Arc(Arc),
    /// `bessel` (paper 002 §2.1): a = (a1, a2).
    Bessel(Bessel),
    /// The tunnel manoeuvre (paper 001 §3-4): a = (s1).
    Slither(Slither),
}

/// Parametrization codes (the `parametrization` field of `continuum_msgs/BackboneSetpoint`).
pub mod param_code {
    /// θ = a1 s, l = a2.
    pub const ARC: u8 = 0;
    /// κ = 2π(a1 cos 2πs + a2 sin 2πs), inextensible.
    pub const BESSEL: u8 = 1;
    /// Tunnel slithering, coefficient s1.
    pub const TUNNEL: u8 = 2;
}

impl Shape {
    /// Number of coefficients K.
    pub fn len(&self) -> usize {
        match self {
            Shape::Slither(_) => 1,
            _ => 2,
        }
    }

    /// Always false (every shape has at least one coefficient); for clippy's `len` rule.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Name used in configs and messages: `arc`, `bessel`, `tunnel`.
    pub fn name(&self) -> &'static str {
        match self {
            Shape::Arc(_) => "arc",
            Shape::Bessel(_) => "bessel",
            Shape::Slither(_) => "tunnel",
        }
    }

    /// Code of [`param_code`].
    pub fn code(&self) -> u8 {
        match self {
            Shape::Arc(_) => param_code::ARC,
            Shape::Bessel(_) => param_code::BESSEL,
            Shape::Slither(_) => param_code::TUNNEL,
        }
    }

    fn v2(c: &[f64; 2]) -> SVector<f64, 2> {
        Vector2::new(c[0], c[1])
    }

    /// Validates coefficients `c[..len]`.
    pub fn validate(&self, c: &[f64; 2]) -> Result<(), BackboneError> {
        match self {
            Shape::Arc(b) => b.validate(&Self::v2(c)),
            Shape::Bessel(b) => b.validate(&Self::v2(c)),
            Shape::Slither(b) => b.validate(&Vector1::new(c[0])),
        }
    }

    /// Frames at the module boundaries s = i/n into `out` (n = out.len() − 1).
    pub fn module_frames(&self, c: &[f64; 2], out: &mut [Frame2]) -> Result<(), BackboneError> {
        match self {
            Shape::Arc(b) => b.module_frames(&Self::v2(c), out),
            Shape::Bessel(b) => b.module_frames(&Self::v2(c), out),
            Shape::Slither(b) => b.module_frames(&Vector1::new(c[0]), out),
        }
    }

    /// x(s), ẋ, ẍ, θ jets at s.
    pub fn point_rates(&self, s: f64, j: &SetpointJet) -> FrameJet {
        let (a, ad, add) = (&j.a, &j.ad, &j.add);
        match self {
            Shape::Arc(b) => b.point_rates(s, &Self::v2(a), &Self::v2(ad), &Self::v2(add)),
            Shape::Bessel(b) => b.point_rates(s, &Self::v2(a), &Self::v2(ad), &Self::v2(add)),
            Shape::Slither(b) => b.point_rates(
                s,
                &Vector1::new(a[0]),
                &Vector1::new(ad[0]),
                &Vector1::new(add[0]),
            ),
        }
    }

    /// x(s).
    pub fn point(&self, s: f64, c: &[f64; 2]) -> Vec2 {
        match self {
            Shape::Arc(b) => b.point(s, &Self::v2(c)),
            Shape::Bessel(b) => b.point(s, &Self::v2(c)),
            Shape::Slither(b) => b.point(s, &Vector1::new(c[0])),
        }
    }

    /// Coefficient jets for a tip jet (tip-solvable shapes only).
    fn solve_tip_jet(&self, tip: &TipJet, guess: &[f64; 2]) -> Result<SetpointJet, BackboneError> {
        let g = Self::v2(guess);
        let cj = match self {
            Shape::Arc(b) => coeffs_from_tip(b, tip, &g)?,
            Shape::Bessel(b) => coeffs_from_tip(b, tip, &g)?,
            Shape::Slither(_) => return Err(NOT_TIP_SOLVABLE),
        };
        Ok(SetpointJet {
            a: [cj.a[0], cj.a[1]],
            ad: [cj.ad[0], cj.ad[1]],
            add: [cj.add[0], cj.add[1]],
        })
    }
}

const NOT_TIP_SOLVABLE: BackboneError = BackboneError::Config {
    field: "parametrization",
    value: f64::NAN,
    allowed: "arc or bessel for tip paths and tip goals (tunnel is driven by its s1 schedule)",
};

/// Coefficients with rates and accelerations, up to two (`[.., unused]` is 0 for one-coefficient shapes).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SetpointJet {
    /// a.
    pub a: [f64; 2],
    /// ȧ (per s).
    pub ad: [f64; 2],
    /// ä (per s²).
    pub add: [f64; 2],
}

/// Where the setpoint comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// Fixed coefficients.
    Static([f64; 2]),
    /// A tip path (arc or bessel).
    Tip(TipPath),
    /// The tunnel manoeuvre's s1 schedule (shape `tunnel`).
    Tunnel(S1Schedule),
    /// A transition to an external goal, then held there.
    Goal(Quintic2),
}

/// Source codes (the `source` field of `continuum_msgs/BackboneSetpoint`).
pub mod source_code {
    /// Static coefficients.
    pub const STATIC: u8 = 0;
    /// Tip path.
    pub const TIP_PATH: u8 = 1;
    /// Tunnel manoeuvre.
    pub const TUNNEL: u8 = 2;
    /// External goal.
    pub const GOAL: u8 = 3;
}

impl Source {
    /// Code of [`source_code`].
    pub fn code(&self) -> u8 {
        match self {
            Source::Static(_) => source_code::STATIC,
            Source::Tip(_) => source_code::TIP_PATH,
            Source::Tunnel(_) => source_code::TUNNEL,
            Source::Goal(_) => source_code::GOAL,
        }
    }

    /// `static`, `line`, `circle`, `waypoints`, `tunnel`, `goal`.
    pub fn name(&self) -> &'static str {
        match self {
            Source::Static(_) => "static",
            Source::Tip(TipPath::Line { .. }) => "line",
            Source::Tip(TipPath::Circle { .. }) => "circle",
            Source::Tip(TipPath::Waypoints { .. }) => "waypoints",
            Source::Tunnel(_) => "tunnel",
            Source::Goal(_) => "goal",
        }
    }
}

/// Timing of transitions to external goals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoalTiming {
    /// Peak tip speed of the transition (m/s, > 0): T = max(`min_time`, 1.875·distance/speed) (1.875 is the peak of
    /// σ′ of the rest-to-rest quintic).
    pub speed: f64,
    /// Shortest transition (s, > 0).
    pub min_time: f64,
}

impl Default for GoalTiming {
    fn default() -> Self {
        Self {
            speed: 0.2,
            min_time: 0.5,
        }
    }
}

/// Multiples of the nominal transition time T₀ = 1.875·distance/speed a goal tries, in this order
/// ([`plan_goal`]). A transition that starts from a moving tip carries the start velocity v₀ on for a while: its
/// excursion off the straight segment grows like v₀·T, so shorter transitions are tried before longer ones (measured
/// on the spatial circle of `config/spatial.yaml`, 400 start phases: T₀ alone stays inside the stroke for 213,
/// 0.5·T₀ for all 400).
pub const GOAL_DURATION_FACTORS: [f64; 8] = [1.0, 0.75, 0.5, 0.35, 0.25, 1.5, 2.0, 3.0];

/// Longest step (s) of the feasibility walk over a candidate goal transition ([`plan_goal`]): the walk solves the
/// tip IK every `GOAL_WALK_STEP` s at most (at least 8 times), warm-started from the previous sample.
pub const GOAL_WALK_STEP: f64 = 0.01;

/// Plans the transition to a goal `distance` m away: for each duration T = max(`min_time`, T₀·f) over
/// [`GOAL_DURATION_FACTORS`] (T₀ = 1.875·distance/speed; repeats skipped), builds it with `make(T)` and walks it
/// with `walk`; the first whose whole path is feasible is returned, else the error of the last one tried. Checking
/// only the end (as before) accepted goals whose path left the workspace: the generator then held mid-way, the tip
/// stopping dead at speed (`tests/rclpy/test_spatial_system.py::test_spatial_tip_goal` caught it).
pub fn plan_goal<Q>(
    distance: f64,
    timing: &GoalTiming,
    mut make: impl FnMut(f64) -> Result<Q, BackboneError>,
    mut walk: impl FnMut(&Q, f64) -> Result<(), BackboneError>,
) -> Result<Q, BackboneError> {
    let nominal = 1.875 * distance / timing.speed;
    let mut tried = [f64::NAN; GOAL_DURATION_FACTORS.len()];
    let mut last = None;
    for (k, f) in GOAL_DURATION_FACTORS.iter().enumerate() {
        let t = timing.min_time.max(nominal * f);
        if tried[..k].contains(&t) {
            continue;
        }
        tried[k] = t;
        match make(t).and_then(|q| walk(&q, t).map(|()| q)) {
            Ok(q) => return Ok(q),
            Err(e) => last = Some(e),
        }
    }
    Err(last.expect("at least one candidate duration"))
}

/// The sample times of the feasibility walk over a transition of `duration` s: k·T/n for k = 1..=n,
/// n = max(8, ⌈T / [`GOAL_WALK_STEP`]⌉).
pub fn goal_walk_times(duration: f64) -> impl Iterator<Item = f64> {
    let n = ((duration / GOAL_WALK_STEP).ceil() as usize).clamp(8, 100_000);
    (1..=n).map(move |k| duration * k as f64 / n as f64)
}

/// The setpoint generator: one [`Shape`], one [`Source`] at a time, the last feasible setpoint. No allocation in
/// [`step`](Self::step).
#[derive(Clone, Debug)]
pub struct Generator {
    shape: Shape,
    source: Source,
    timing: GoalTiming,
    t: f64,
    current: SetpointJet,
    error: Option<BackboneError>,
    holding_ticks: u64,
    goals_accepted: u64,
    goals_rejected: u64,
}

impl Generator {
    /// Checks the source fits the shape and its start is feasible, and evaluates it at t = 0.
    pub fn new(shape: Shape, source: Source, timing: GoalTiming) -> Result<Self, BackboneError> {
        if !(timing.speed.is_finite() && timing.speed > 0.0) {
            return Err(BackboneError::Config {
                field: "goal_speed",
                value: timing.speed,
                allowed: "> 0 m/s",
            });
        }
        if !(timing.min_time.is_finite() && timing.min_time > 0.0) {
            return Err(BackboneError::Config {
                field: "goal_min_time",
                value: timing.min_time,
                allowed: "> 0 s",
            });
        }
        match (&shape, &source) {
            (_, Source::Static(c)) => shape.validate(c)?,
            (Shape::Slither(sl), Source::Tunnel(sch)) => {
                let (t0, t1) = sch.span();
                for k in 0..=100 {
                    let s1 = sch.eval(t0 + (t1 - t0) * k as f64 / 100.0).s1;
                    sl.validate(&Vector1::new(s1))?;
                }
            }
            (_, Source::Tunnel(_)) => {
                return Err(BackboneError::Config {
                    field: "source",
                    value: f64::NAN,
                    allowed: "tunnel manoeuvres need parametrization `tunnel`",
                })
            }
            (Shape::Slither(_), _) => {
                return Err(BackboneError::Config {
                    field: "source",
                    value: f64::NAN,
                    allowed: "parametrization `tunnel` is driven by source `tunnel` or `static`",
                })
            }
            (_, Source::Tip(p)) => p.validate()?,
            (_, Source::Goal(_)) => {}
        }
        let mut g = Self {
            shape,
            source,
            timing,
            t: 0.0,
            current: SetpointJet::default(),
            error: None,
            holding_ticks: 0,
            goals_accepted: 0,
            goals_rejected: 0,
        };
        g.current = g.evaluate(0.0, &SetpointJet::default())?;
        Ok(g)
    }

    fn evaluate(&self, t: f64, guess: &SetpointJet) -> Result<SetpointJet, BackboneError> {
        match &self.source {
            Source::Static(c) => Ok(SetpointJet {
                a: *c,
                ..SetpointJet::default()
            }),
            Source::Tip(p) => self.shape.solve_tip_jet(&p.eval(t), &guess.a),
            Source::Goal(q) => self.shape.solve_tip_jet(&q.eval(t), &guess.a),
            Source::Tunnel(s) => {
                let st = s.eval(t);
                let j = SetpointJet {
                    a: [st.s1, 0.0],
                    ad: [st.s1_dot, 0.0],
                    add: [st.s1_ddot, 0.0],
                };
                self.shape.validate(&j.a)?;
                Ok(j)
            }
        }
    }

    /// Advances the source by `dt` s and returns the setpoint. An infeasible evaluation holds the last feasible
    /// coefficients with zero rates and records the reason ([`status`](Self::status)); the generator then keeps
    /// holding (the source is not evaluated again: resuming it would jump to where it has got to meanwhile) until
    /// a new goal ([`set_goal`](Self::set_goal)) starts a smooth transition from the held pose.
    pub fn step(&mut self, dt: f64) -> &SetpointJet {
        if self.error.is_some() {
            self.holding_ticks += 1;
            return &self.current;
        }
        self.t += dt;
        match self.evaluate(self.t, &self.current) {
            Ok(j) => {
                self.current = j;
                self.error = None;
            }
            Err(e) => {
                self.current.ad = [0.0; 2];
                self.current.add = [0.0; 2];
                self.holding_ticks += 1;
                self.error = Some(e);
            }
        }
        if let Source::Goal(q) = &self.source {
            if self.t >= q.duration() && self.error.is_none() {
                // arrived: hold the goal's coefficients as a static setpoint
                self.source = Source::Static(self.current.a);
                self.t = 0.0;
            }
        }
        &self.current
    }

    /// Changes the timing of later goal transitions (a running transition keeps its own).
    pub fn set_timing(&mut self, timing: GoalTiming) {
        if timing.speed.is_finite()
            && timing.speed > 0.0
            && timing.min_time.is_finite()
            && timing.min_time > 0.0
        {
            self.timing = timing;
        }
    }

    /// The current setpoint.
    pub fn current(&self) -> &SetpointJet {
        &self.current
    }

    /// The shape.
    pub fn shape(&self) -> &Shape {
        &self.shape
    }

    /// The source.
    pub fn source(&self) -> &Source {
        &self.source
    }

    /// Time since the source started (s).
    pub fn time(&self) -> f64 {
        self.t
    }

    /// `None` when the current setpoint is the source's; `Some(reason)` while holding the last feasible one.
    pub fn status(&self) -> Option<&BackboneError> {
        self.error.as_ref()
    }

    /// Ticks spent holding since start.
    pub fn holding_ticks(&self) -> u64 {
        self.holding_ticks
    }

    /// Goals accepted and rejected since start.
    pub fn goal_counts(&self) -> (u64, u64) {
        (self.goals_accepted, self.goals_rejected)
    }

    /// The tip jet of the current setpoint (x(1), ẋ(1), ẍ(1)).
    pub fn tip(&self) -> TipJet {
        let f = self.shape.point_rates(1.0, &self.current);
        TipJet {
            p: f.position,
            v: f.velocity,
            a: f.acceleration,
        }
    }

    /// Starts a transition to the tip `goal` (m): refused (and counted) when the shape has no tip IK, the goal is
    /// unreachable, its Jacobian is singular, or no candidate transition stays feasible all the way; otherwise a
    /// quintic from the current tip jet to rest at the goal whose whole path is feasible, of the first duration
    /// [`plan_goal`] finds (T = max(min_time, 1.875·|goal − tip|/speed) when that one is). The current setpoint is
    /// unchanged by a refusal.
    pub fn set_goal(&mut self, goal: Vec2) -> Result<(), BackboneError> {
        let check = (|| {
            super::check_target(goal.as_slice())?;
            let end = TipJet {
                p: goal,
                ..TipJet::default()
            };
            self.shape.solve_tip_jet(&end, &self.current.a)?;
            let start = self.tip();
            plan_goal(
                (goal - start.p).norm(),
                &self.timing,
                |t| Quintic2::new(start, end, t),
                |q, t| {
                    let mut guess = self.current.a;
                    for tk in goal_walk_times(t) {
                        guess = self.shape.solve_tip_jet(&q.eval(tk), &guess)?.a;
                    }
                    Ok(())
                },
            )
        })();
        match check {
            Ok(q) => {
                self.source = Source::Goal(q);
                self.t = 0.0;
                self.error = None;
                self.goals_accepted += 1;
                Ok(())
            }
            Err(e) => {
                self.goals_rejected += 1;
                Err(e)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jet_fd(f: impl Fn(f64) -> TipJet, t: f64) {
        let h = 1e-5;
        let (m, c, p) = (f(t - h), f(t), f(t + h));
        assert!(((p.p - m.p) / (2.0 * h) - c.v).norm() < 1e-6 * (1.0 + c.v.norm()));
        assert!(((p.v - m.v) / (2.0 * h) - c.a).norm() < 1e-5 * (1.0 + c.a.norm()));
    }

    #[test]
    fn quintic_hermite_meets_its_six_boundary_values() {
        let s = TipJet {
            p: Vec2::new(0.5, 0.1),
            v: Vec2::new(0.3, -0.2),
            a: Vec2::new(-1.0, 2.0),
        };
        let e = TipJet {
            p: Vec2::new(0.7, 0.4),
            v: Vec2::new(0.1, 0.0),
            a: Vec2::new(0.0, -0.5),
        };
        let q = Quintic2::new(s, e, 0.8).unwrap();
        let a = q.eval(0.0);
        let b = q.eval(0.8 - 1e-12);
        for (x, y) in [(a, s), (b, e)] {
            assert!((x.p - y.p).norm() < 1e-9 && (x.v - y.v).norm() < 1e-9);
            assert!((x.a - y.a).norm() < 1e-8);
        }
        for k in 1..8 {
            jet_fd(|t| q.eval(t), 0.1 * k as f64);
        }
    }

    #[test]
    fn paths_have_exact_rates() {
        let paths = [
            TipPath::Line {
                from: Vec2::new(0.6, 0.0),
                to: Vec2::new(0.5, 0.4),
                duration: 2.0,
            },
            TipPath::Circle {
                centre: Vec2::new(0.6, 0.2),
                radius: 0.1,
                period: 3.0,
                phase: 0.3,
                ramp: 1.0,
            },
            TipPath::Waypoints {
                points: vec![
                    Vec2::new(0.6, 0.0),
                    Vec2::new(0.5, 0.3),
                    Vec2::new(0.4, -0.2),
                    Vec2::new(0.6, 0.0),
                ],
                times: vec![0.0, 1.0, 2.5, 3.0],
                repeat: true,
            },
        ];
        for p in &paths {
            p.validate().unwrap();
            for k in 0..40 {
                jet_fd(|t| p.eval(t), 0.013 + 0.17 * k as f64);
            }
        }
        // the circle starts at rest at its phase and reaches full speed r·ω after the ramp
        let TipPath::Circle { .. } = &paths[1] else {
            unreachable!()
        };
        let c0 = paths[1].eval(0.0);
        assert!(
            (c0.p - Vec2::new(0.6 + 0.1 * 0.3f64.cos(), 0.2 + 0.1 * 0.3f64.sin())).norm() < 1e-15
        );
        assert!(c0.v.norm() == 0.0 && c0.a.norm() == 0.0);
        let c2 = paths[1].eval(2.0);
        assert!((c2.v.norm() - 0.1 * TAU / 3.0).abs() < 1e-12);
        assert!(((c2.p - Vec2::new(0.6, 0.2)).norm() - 0.1).abs() < 1e-15);
    }

    #[test]
    fn coefficient_rates_are_exact_for_arc_and_bessel() {
        // a(t) = IK(p(t)): FD of a(t) must equal ȧ, FD of ȧ(t) must equal ä; tip(a(t)) = p(t).
        let path = TipPath::Circle {
            centre: Vec2::new(0.55, 0.15),
            radius: 0.12,
            period: 2.0,
            phase: 0.0,
            ramp: 0.5,
        };
        let shapes = [Shape::Arc(Arc::new()), Shape::Bessel(Bessel::new())];
        for sh in &shapes {
            let f = |t: f64| sh.solve_tip_jet(&path.eval(t), &[0.0; 2]).unwrap();
            let h = 1e-5;
            for k in 0..20 {
                let t = 0.05 + 0.13 * k as f64;
                let (m, c, p) = (f(t - h), f(t), f(t + h));
                for i in 0..2 {
                    let fd_v = (p.a[i] - m.a[i]) / (2.0 * h);
                    let fd_a = (p.ad[i] - m.ad[i]) / (2.0 * h);
                    assert!(
                        (fd_v - c.ad[i]).abs() < 1e-6 * (1.0 + c.ad[i].abs()),
                        "{} ȧ",
                        sh.name()
                    );
                    assert!(
                        (fd_a - c.add[i]).abs() < 1e-5 * (1.0 + c.add[i].abs()),
                        "{} ä",
                        sh.name()
                    );
                }
                let fr = sh.point_rates(1.0, &c);
                let pj = path.eval(t);
                assert!((fr.position - pj.p).norm() < 1e-12);
                assert!((fr.velocity - pj.v).norm() < 1e-11);
                assert!((fr.acceleration - pj.a).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn goal_transition_is_smooth_and_infeasible_goals_are_refused() {
        let path = TipPath::Circle {
            centre: Vec2::new(0.6, 0.1),
            radius: 0.1,
            period: 2.0,
            phase: 0.0,
            ramp: 0.2,
        };
        let mut g = Generator::new(
            Shape::Bessel(Bessel::new()),
            Source::Tip(path),
            GoalTiming::default(),
        )
        .unwrap();
        let dt = 1e-3;
        for _ in 0..700 {
            g.step(dt);
        }
        let before = g.tip();
        // unreachable for an inextensible backbone: refused, setpoint unchanged, counted
        let e = g.set_goal(Vec2::new(1.2, 0.3)).unwrap_err();
        assert!(matches!(e, BackboneError::BeyondLength { .. }), "{e}");
        assert_eq!(g.goal_counts(), (0, 1));
        assert_eq!(g.tip(), before);
        g.set_goal(Vec2::new(0.5, -0.2)).unwrap();
        assert_eq!(g.source().name(), "goal");
        // continuity of the tip jet at the switch: the first step moves by ≈ v·dt
        let after = {
            g.step(dt);
            g.tip()
        };
        assert!(
            (after.p - before.p - before.v * dt).norm() < 2.0 * before.a.norm() * dt * dt + 1e-9
        );
        assert!((after.v - before.v).norm() < 50.0 * dt * (1.0 + before.a.norm()));
        for _ in 0..5000 {
            g.step(dt);
            assert!(g.current().a.iter().all(|v| v.is_finite()));
        }
        assert_eq!(g.source().name(), "static");
        assert!((g.tip().p - Vec2::new(0.5, -0.2)).norm() < 1e-12);
        assert!(g.status().is_none());
    }

    #[test]
    fn infeasible_path_holds_the_last_feasible_setpoint() {
        // a line that leaves the reachable disc of the inextensible Bessel backbone at |x| = 1
        let path = TipPath::Line {
            from: Vec2::new(0.8, 0.0),
            to: Vec2::new(1.3, 0.0),
            duration: 1.0,
        };
        let mut g = Generator::new(
            Shape::Bessel(Bessel::new()),
            Source::Tip(path),
            GoalTiming::default(),
        )
        .unwrap();
        let mut held = None;
        let mut max_rate = 0.0f64;
        for _ in 0..1000 {
            let j = *g.step(1e-3);
            assert!(j.a.iter().chain(&j.ad).chain(&j.add).all(|v| v.is_finite()));
            max_rate = max_rate.max(j.ad[0].abs()).max(j.ad[1].abs());
            if g.status().is_some() && held.is_none() {
                held = Some(j);
            }
        }
        let held = held.expect("the path becomes infeasible");
        assert_eq!(held.ad, [0.0; 2]);
        assert_eq!(g.current().a, held.a);
        assert!(g.holding_ticks() > 0);
        // held at the last feasible pose: at the reachable boundary |tip| = 1, or where J became ill-conditioned
        assert!(
            matches!(
                g.status(),
                Some(BackboneError::SingularJacobian { .. } | BackboneError::BeyondLength { .. })
            ),
            "{:?}",
            g.status()
        );
        assert!(
            max_rate < 2e3,
            "rates published before the hold stay bounded: {max_rate}"
        );
        eprintln!(
            "infeasible line: held ({:?}), max |ȧ| before {max_rate:.1}",
            g.status()
        );
        // it keeps holding (no jump back onto the path) until a goal starts a transition from the held pose
        let held_tip = g.tip();
        for _ in 0..100 {
            g.step(1e-3);
        }
        assert_eq!(g.tip(), held_tip);
        g.set_goal(Vec2::new(0.6, 0.1)).unwrap();
        assert!(g.status().is_none());
        g.step(1e-3);
        assert!((g.tip().p - held_tip.p).norm() < 1e-5);
    }

    /// The planar generator plans goals as the spatial one (`helix_path`): a goal taken while the tip circles at
    /// speed is refused or reached, never held mid-way — here near the edge of the inextensible Bessel
    /// backbone's workspace (|tip| ≤ 1), where the start velocity carries the tip outward.
    #[test]
    fn a_goal_from_a_moving_tip_is_reached_or_refused_never_held() {
        let path = TipPath::Circle {
            centre: Vec2::new(0.7, 0.1),
            radius: 0.15,
            period: 1.0,
            phase: 0.0,
            ramp: 0.2,
        };
        let mut g = Generator::new(
            Shape::Bessel(Bessel::new()),
            Source::Tip(path),
            GoalTiming::default(),
        )
        .unwrap();
        let goals = [Vec2::new(0.9, 0.3), Vec2::new(0.4, 0.6)];
        let mut reached = [0; 2];
        for k in 0..200 {
            g.step(0.01);
            for (i, goal) in goals.into_iter().enumerate() {
                let mut h = g.clone();
                if h.set_goal(goal).is_err() {
                    assert_eq!(h.source().name(), "circle");
                    continue;
                }
                for _ in 0..10_000 {
                    h.step(1e-3);
                    assert!(
                        h.status().is_none(),
                        "phase {k}, goal {goal:?}: held at t = {}: {:?}",
                        h.time(),
                        h.status()
                    );
                    if h.source().name() == "static" {
                        break;
                    }
                }
                assert_eq!(h.source().name(), "static", "phase {k}: not arrived");
                assert!((h.tip().p - goal).norm() < 1e-9);
                reached[i] += 1;
            }
        }
        assert!(
            reached.iter().all(|&r| r > 100),
            "{reached:?} of 200 reached"
        );
    }
}
