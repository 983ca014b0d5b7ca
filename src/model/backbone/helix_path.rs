//! Time-parametrized helix setpoints for the spatial snake: 3-D tip paths with exact rates mapped to helix
//! coefficient jets (a(t), ȧ(t), ä(t)), the spatial counterpart of [`super::trajectory`] (paper 000 §4 needs ȧ and ä
//! exactly: ẍ = ∂x/∂a·ä + ȧᵀ ∂²x/∂a² ȧ; paper 002 §2.2 for the spatial backbone).
//!
//! # Fixed torsion: a square tip map
//! The helix has four coefficients a = (ω1, ω2, ω3, ε) ([`Helix`]) and a tip point has three coordinates: the
//! tip IK is redundant. A redundant IK regularised toward a fixed reference (as [`Helix::ik_tip`]) has a solution map
//! whose time derivative is *not* J⁺ṗ (the null-space direction turns with a), so the coefficients and the rates the
//! torque node differentiates would disagree. Here the torsion ω1 is a fixed parameter (`torsion`, rad per unit s;
//! 0 = the torsion-free constant-curvature arc in a turning plane, the usual continuum-robot model) and the tip map
//! of (ω2, ω3, ε) is square: a = IK(p) by Newton's method (warm-started from the previous setpoint, backtracking),
//! ȧ = J₃⁻¹ṗ, ä = J₃⁻¹(p̈ − c) with c = ẍ(1) of the jet (a, ȧ, 0) — the exact derivatives of the solution map, so
//! a(t) and (ȧ, ä) are one consistent trajectory. With torsion 0 and a tip path in the x–y plane this is exactly
//! the planar arc's tip map (ω3 = a1, 1 + ε = a2; tested against [`super::trajectory::coeffs_from_tip`]).
//!
//! # Sources
//! [`TipPath3`]: a line (quintic timing), a circle in any plane (its normal given; the angular rate ramps up like the
//! planar circle), waypoints (rest-to-rest quintic pieces), a static coefficient set, and external tip goals reached
//! by a quintic from the current tip jet to rest ([`Quintic3`]). An infeasible evaluation never produces NaN: the
//! last feasible setpoint is held with zero rates and the reason reported ([`HelixGenerator::status`]), as the planar
//! generator does.

use super::helix::{Helix, HelixCoeffs, HelixJet, TipJet3};
use super::trajectory::{
    goal_walk_times, plan_goal, GoalTiming, Quintic2, TipJet, TipPath, MIN_TIP_CONDITIONING,
};
use super::{check_target, BackboneError, Vec2};
use crate::math::Vec3;
use nalgebra::Matrix3;

/// Newton iterations of the tip IK (a warm start converges in 1-3).
const IK_ITERATIONS: usize = 60;
/// Longest stretch of path time (s) the IK is continued over in one go ([`HelixGenerator::step`]).
const MAX_IK_STEP: f64 = 2e-3;
/// Tip residual (m) at which the IK has converged.
const IK_TOLERANCE: f64 = 1e-12;
/// Stretch margin of a goal's feasibility walk: the walk samples the path every 10 ms at most and the run-time
/// continuation every 2 ms, so a sampled path must keep this far inside the stroke (the stretch between samples
/// exceeds the sampled values by ≲ h²·|ε̈|/8 ≈ 1e-4 for the transitions of the spatial circle).
const GOAL_STRETCH_MARGIN: f64 = 1e-3;

/// A 3-D tip path with exact rates (m, s; base frame).
#[derive(Clone, Debug, PartialEq)]
pub enum TipPath3 {
    /// Straight line `from` → `to`, rest to rest in `duration` s (quintic timing), then held.
    Line {
        /// Start (m).
        from: Vec3,
        /// End (m).
        to: Vec3,
        /// Duration (s, > 0).
        duration: f64,
    },
    /// Circle of `radius` about `centre` in the plane normal to `normal`, counter-clockwise about `normal` once per
    /// `period` s from angle `phase`; angle 0 is the in-plane axis u = normal × e_z normalised (normal × e_x when the
    /// normal is within 6° of z), v = n × u. The angular rate ramps up over `ramp` s as the planar circle's.
    Circle {
        /// Centre (m).
        centre: Vec3,
        /// Radius (m, > 0).
        radius: f64,
        /// Plane normal (any length > 0).
        normal: Vec3,
        /// Period (s, ≠ 0; negative goes clockwise about the normal).
        period: f64,
        /// Start angle (rad).
        phase: f64,
        /// Ramp-up time (s, ≥ 0).
        ramp: f64,
    },
    /// Rest-to-rest quintic pieces through `points` at the cumulative `times` (as the planar waypoints).
    Waypoints {
        /// Points (m), ≥ 2.
        points: Vec<Vec3>,
        /// Arrival time of each point (s), strictly increasing, first ≥ 0.
        times: Vec<f64>,
        /// Repeat the closed path forever (the last point must equal the first).
        repeat: bool,
    },
}

/// The in-plane axes (u, v) of a circle with normal `n` (see [`TipPath3::Circle`]).
pub fn circle_axes(n: &Vec3) -> Option<(Vec3, Vec3)> {
    let len = n.norm();
    if !(len.is_finite() && len > 0.0) {
        return None;
    }
    let n = n / len;
    let z = Vec3::z();
    let u = if n.cross(&z).norm() > 0.1 {
        n.cross(&z).normalize()
    } else {
        n.cross(&Vec3::x()).normalize()
    };
    Some((u, n.cross(&u)))
}

fn bad<T>(field: &'static str, value: f64, allowed: &'static str) -> Result<T, BackboneError> {
    Err(BackboneError::Config {
        field,
        value,
        allowed,
    })
}

fn xy(v: &Vec3) -> Vec2 {
    Vec2::new(v.x, v.y)
}

/// The planar path of the (x, y) or (z, ·) coordinates of a line or waypoint path: those are linear in their
/// points per piece, so each coordinate pair is a planar path with the same timing.
fn planar(p: &TipPath3, z: bool) -> TipPath {
    let pick = |v: &Vec3| if z { Vec2::new(v.z, 0.0) } else { xy(v) };
    match p {
        TipPath3::Line { from, to, duration } => TipPath::Line {
            from: pick(from),
            to: pick(to),
            duration: *duration,
        },
        TipPath3::Waypoints {
            points,
            times,
            repeat,
        } => TipPath::Waypoints {
            points: points.iter().map(pick).collect(),
            times: times.clone(),
            repeat: *repeat,
        },
        TipPath3::Circle {
            radius,
            period,
            phase,
            ramp,
            ..
        } => TipPath::Circle {
            centre: Vec2::zeros(),
            radius: *radius,
            period: *period,
            phase: *phase,
            ramp: *ramp,
        },
    }
}

impl TipPath3 {
    /// Checks the numbers (finite, positive durations, increasing times, closed path when repeating, a normal).
    pub fn validate(&self) -> Result<(), BackboneError> {
        let finite = |v: &Vec3| v.iter().all(|x| x.is_finite());
        match self {
            TipPath3::Line { from, to, .. } if !(finite(from) && finite(to)) => {
                return bad("line_from/line_to", f64::NAN, "finite");
            }
            TipPath3::Circle { centre, normal, .. } => {
                if !finite(centre) {
                    return bad("circle_centre", f64::NAN, "finite");
                }
                if circle_axes(normal).is_none() {
                    return bad("circle_normal", normal.norm(), "finite, nonzero");
                }
            }
            TipPath3::Waypoints {
                points,
                repeat: true,
                ..
            } if points.len() >= 2 && (points[0] - points[points.len() - 1]).norm() > 1e-12 => {
                return bad(
                    "waypoints_repeat",
                    (points[0] - points[points.len() - 1]).norm(),
                    "a repeated path must end where it starts (distance 0)",
                );
            }
            TipPath3::Waypoints { points, .. } if !points.iter().all(finite) => {
                return bad("waypoints", f64::NAN, "finite");
            }
            _ => {}
        }
        planar(self, false).validate()
    }

    /// p(t), ṗ(t), p̈(t) at path time t (s).
    pub fn eval(&self, t: f64) -> TipJet3 {
        match self {
            TipPath3::Circle { centre, normal, .. } => {
                // the planar circle about the origin (its angle law), mapped linearly into the plane: jets map too
                let j = planar(self, false).eval(t);
                let (u, v) = circle_axes(normal).unwrap_or((Vec3::y(), Vec3::z()));
                let map = |q: Vec2| u * q.x + v * q.y;
                TipJet3 {
                    p: centre + map(j.p),
                    v: map(j.v),
                    a: map(j.a),
                }
            }
            TipPath3::Waypoints {
                points,
                times,
                repeat,
            } => {
                // directly in 3-D (the planar conversion would copy the points every cycle: no allocation here)
                let (t0, tn) = (times[0], times[times.len() - 1]);
                let mut t = t;
                if *repeat && t > tn {
                    t = t0 + (t - t0).rem_euclid(tn - t0);
                }
                let still = |p: Vec3| TipJet3 {
                    p,
                    ..TipJet3::default()
                };
                if t <= t0 {
                    return still(points[0]);
                }
                if t >= tn {
                    return still(points[points.len() - 1]);
                }
                let i = times.partition_point(|&ti| ti <= t) - 1;
                let dt = times[i + 1] - times[i];
                let (s, ds, dds) = super::trajectory::quintic_blend((t - times[i]) / dt);
                let d = points[i + 1] - points[i];
                TipJet3 {
                    p: points[i] + d * s,
                    v: d * (ds / dt),
                    a: d * (dds / (dt * dt)),
                }
            }
            TipPath3::Line { .. } => {
                let (a, b) = (planar(self, false).eval(t), planar(self, true).eval(t));
                let v3 = |p: Vec2, z: Vec2| Vec3::new(p.x, p.y, z.x);
                TipJet3 {
                    p: v3(a.p, b.p),
                    v: v3(a.v, b.v),
                    a: v3(a.a, b.a),
                }
            }
        }
    }
}

/// A 3-D quintic from one tip jet to another over `duration` s, per axis (two planar [`Quintic2`] on (x, y) and
/// (z, 0): the unique quintic with these boundary values is per axis). Beyond the duration: the end jet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quintic3 {
    xy: Quintic2,
    z: Quintic2,
}

impl Quintic3 {
    /// Quintic Hermite from `start` to `end` over `duration` s (> 0, finite).
    pub fn new(start: TipJet3, end: TipJet3, duration: f64) -> Result<Self, BackboneError> {
        let split = |j: &TipJet3| {
            (
                TipJet {
                    p: xy(&j.p),
                    v: xy(&j.v),
                    a: xy(&j.a),
                },
                TipJet {
                    p: Vec2::new(j.p.z, 0.0),
                    v: Vec2::new(j.v.z, 0.0),
                    a: Vec2::new(j.a.z, 0.0),
                },
            )
        };
        let ((s1, s2), (e1, e2)) = (split(&start), split(&end));
        Ok(Self {
            xy: Quintic2::new(s1, e1, duration)?,
            z: Quintic2::new(s2, e2, duration)?,
        })
    }

    /// Duration (s).
    pub fn duration(&self) -> f64 {
        self.xy.duration()
    }

    /// p(t), ṗ(t), p̈(t).
    pub fn eval(&self, t: f64) -> TipJet3 {
        let (a, b) = (self.xy.eval(t), self.z.eval(t));
        let v3 = |p: Vec2, z: Vec2| Vec3::new(p.x, p.y, z.x);
        TipJet3 {
            p: v3(a.p, b.p),
            v: v3(a.v, b.v),
            a: v3(a.a, b.a),
        }
    }
}

/// Where the helix setpoint comes from.
#[derive(Clone, Debug, PartialEq)]
#[allow(clippy::large_enum_variant)] // one per generator, never copied in the loop
pub enum Source3 {
    /// Fixed coefficients (all four, ω1 included), rates zero.
    Static(HelixCoeffs),
    /// A tip path.
    Tip(TipPath3),
    /// A transition to an external tip goal.
    Goal(Quintic3),
}

impl Source3 {
    /// `BackboneSetpoint`-style source code (0 static, 1 tip path, 3 goal — the planar codes).
    pub fn code(&self) -> u8 {
        match self {
            Source3::Static(_) => super::trajectory::source_code::STATIC,
            Source3::Tip(_) => super::trajectory::source_code::TIP_PATH,
            Source3::Goal(_) => super::trajectory::source_code::GOAL,
        }
    }
    /// The source's name.
    pub fn name(&self) -> &'static str {
        match self {
            Source3::Static(_) => "static",
            Source3::Tip(TipPath3::Line { .. }) => "line",
            Source3::Tip(TipPath3::Circle { .. }) => "circle",
            Source3::Tip(TipPath3::Waypoints { .. }) => "waypoints",
            Source3::Goal(_) => "goal",
        }
    }
}

/// The tip jet (x(1), ẋ(1), ẍ(1)) of a helix coefficient jet.
pub fn tip_jet(j: &HelixJet) -> TipJet3 {
    let f = Helix.frame_jet(1.0, &j.a, &j.ad, &j.add);
    TipJet3 {
        p: f.position.v,
        v: f.position.d,
        a: f.position.dd,
    }
}

/// The columns (ω2, ω3, ε) of the tip Jacobian at `a`, and the tip.
fn square_tip(a: &HelixCoeffs) -> (Vec3, Matrix3<f64>) {
    let (x, j) = Helix.tip_and_jacobian(a);
    (x, j.fixed_columns::<3>(1).into_owned())
}

/// J₃⁻¹ with the conditioning check (σ_min/σ_max ≥ [`MIN_TIP_CONDITIONING`]).
fn checked_inverse(j: &Matrix3<f64>) -> Result<Matrix3<f64>, BackboneError> {
    let sv = j.singular_values();
    let (lo, hi) = (sv.min(), sv.max());
    if lo.is_nan() || lo < MIN_TIP_CONDITIONING * hi {
        return Err(BackboneError::SingularJacobian {
            det: j.determinant().abs(),
        });
    }
    j.try_inverse()
        .ok_or(BackboneError::SingularJacobian { det: 0.0 })
}

/// Coefficient jet of the helix with torsion ω1 = `torsion` whose tip follows `tip` (module docs): Newton from
/// `guess` (its ω1 replaced by the torsion), backtracking on |r|; exact ȧ, ä. Errors: no convergence, a singular
/// tip map, or a non-positive stretch.
pub fn solve_tip(
    tip: &TipJet3,
    torsion: f64,
    guess: &HelixCoeffs,
) -> Result<HelixJet, BackboneError> {
    check_target(tip.p.as_slice())?;
    check_target(tip.v.as_slice())?;
    check_target(tip.a.as_slice())?;
    let mut a = *guess;
    a[0] = torsion;
    if Helix.validate(&a).is_err() {
        a = HelixCoeffs::new(torsion, 0.0, 0.0, 0.0);
    }
    let (mut x, mut j) = square_tip(&a);
    let mut rn = (x - tip.p).norm();
    let mut it = 0;
    while rn > IK_TOLERANCE && it < IK_ITERATIONS {
        it += 1;
        let step = j
            .try_inverse()
            .map(|ji| ji * (tip.p - x))
            .unwrap_or_else(|| j.transpose() * (tip.p - x));
        let mut lam = 1.0;
        loop {
            let mut b = a;
            for k in 0..3 {
                b[k + 1] += lam * step[k];
            }
            if Helix.validate(&b).is_ok() {
                let (xb, jb) = square_tip(&b);
                let rb = (xb - tip.p).norm();
                if rb < rn || lam < 1e-6 {
                    (a, x, j, rn) = (b, xb, jb, rb);
                    break;
                }
            }
            lam *= 0.5;
            if lam < 1e-6 {
                return Err(BackboneError::NotConverged {
                    residual: rn,
                    iterations: it,
                    tolerance: IK_TOLERANCE,
                });
            }
        }
    }
    if rn.is_nan() || rn > IK_TOLERANCE * 1e3 {
        return Err(BackboneError::NotConverged {
            residual: rn,
            iterations: it,
            tolerance: IK_TOLERANCE,
        });
    }
    Helix.validate(&a)?;
    let ji = checked_inverse(&j)?;
    let mut ad = HelixCoeffs::zeros();
    ad.fixed_rows_mut::<3>(1).copy_from(&(ji * tip.v));
    let curv = Helix
        .frame_jet(1.0, &a, &ad, &HelixCoeffs::zeros())
        .position
        .dd;
    let mut add = HelixCoeffs::zeros();
    add.fixed_rows_mut::<3>(1).copy_from(&(ji * (tip.a - curv)));
    Ok(HelixJet { a, ad, add })
}

/// The helix setpoint generator (the spatial [`super::trajectory::Generator`]): one source at a time, the last
/// feasible setpoint, goals. No allocation in [`step`](Self::step).
#[derive(Clone, Debug)]
pub struct HelixGenerator {
    torsion: f64,
    stretch: [f64; 2],
    source: Source3,
    timing: GoalTiming,
    t: f64,
    current: HelixJet,
    error: Option<BackboneError>,
    holding_ticks: u64,
    goals_accepted: u64,
    goals_rejected: u64,
}

impl HelixGenerator {
    /// Checks the source and that its start is feasible, and evaluates it at t = 0.
    /// `stretch` = [ε_min, ε_max]: setpoints with ε outside are infeasible (held; goals refused) — the legs' stroke.
    pub fn new(
        torsion: f64,
        stretch: [f64; 2],
        source: Source3,
        timing: GoalTiming,
    ) -> Result<Self, BackboneError> {
        if !torsion.is_finite() {
            return bad("torsion", torsion, "finite rad");
        }
        if !(stretch[0] > -1.0 && stretch[0] <= 0.0 && stretch[1] >= 0.0 && stretch[1].is_finite())
        {
            return bad(
                "stretch",
                stretch[0],
                "stretch[0] in (-1, 0], stretch[1] finite >= 0",
            );
        }
        if !(timing.speed.is_finite() && timing.speed > 0.0) {
            return bad("goal_speed", timing.speed, "> 0 m/s");
        }
        if !(timing.min_time.is_finite() && timing.min_time > 0.0) {
            return bad("goal_min_time", timing.min_time, "> 0 s");
        }
        match &source {
            Source3::Static(a) => Helix.validate(a)?,
            Source3::Tip(p) => p.validate()?,
            Source3::Goal(_) => {}
        }
        let z = HelixCoeffs::zeros();
        let mut g = Self {
            torsion,
            stretch,
            source,
            timing,
            t: 0.0,
            current: HelixJet {
                a: z,
                ad: z,
                add: z,
            },
            error: None,
            holding_ticks: 0,
            goals_accepted: 0,
            goals_rejected: 0,
        };
        g.current = g.evaluate(0.0, &z)?;
        Ok(g)
    }

    fn evaluate(&self, t: f64, guess: &HelixCoeffs) -> Result<HelixJet, BackboneError> {
        let z = HelixCoeffs::zeros();
        let j = match &self.source {
            Source3::Static(a) => HelixJet {
                a: *a,
                ad: z,
                add: z,
            },
            Source3::Tip(p) => solve_tip(&p.eval(t), self.torsion, guess)?,
            Source3::Goal(q) => solve_tip(&q.eval(t), self.torsion, guess)?,
        };
        self.check_stretch(&j.a)?;
        Ok(j)
    }

    fn check_stretch(&self, a: &HelixCoeffs) -> Result<(), BackboneError> {
        self.check_stretch_within(a, 0.0)
    }

    /// As [`check_stretch`](Self::check_stretch) with the range shrunk by `margin` at both ends.
    fn check_stretch_within(&self, a: &HelixCoeffs, margin: f64) -> Result<(), BackboneError> {
        if a[3] < self.stretch[0] + margin || a[3] > self.stretch[1] - margin {
            return bad(
                "stretch",
                a[3],
                "within [stretch_min, stretch_max] (the legs' stroke)",
            );
        }
        Ok(())
    }

    /// Advances by `dt` s: the new setpoint, or (infeasible) the last feasible one held with zero rates until a new
    /// goal starts a transition from it (as the planar generator).
    pub fn step(&mut self, dt: f64) -> &HelixJet {
        if self.error.is_some() {
            self.holding_ticks += 1;
            return &self.current;
        }
        // continuation: after a long period (a stalled host, skipped deadlines) the IK is warm-started along the
        // path every MAX_IK_STEP s, so Newton never leaps to another branch of the tip map
        let t0 = self.t;
        self.t += dt;
        let sub = ((dt / MAX_IK_STEP).ceil() as usize).clamp(1, 100_000);
        let mut r = Ok(self.current);
        for k in 1..=sub {
            let guess = match &r {
                Ok(j) => j.a,
                Err(_) => break,
            };
            let t = if k == sub {
                self.t
            } else {
                t0 + dt * k as f64 / sub as f64
            };
            r = self.evaluate(t, &guess);
        }
        match r {
            Ok(j) => self.current = j,
            Err(e) => {
                self.current.ad = HelixCoeffs::zeros();
                self.current.add = HelixCoeffs::zeros();
                self.holding_ticks += 1;
                self.error = Some(e);
            }
        }
        if let Source3::Goal(q) = &self.source {
            if self.t >= q.duration() && self.error.is_none() {
                self.source = Source3::Static(self.current.a);
                self.t = 0.0;
            }
        }
        &self.current
    }

    /// Changes the timing of later goals.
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
    pub fn current(&self) -> &HelixJet {
        &self.current
    }

    /// The source.
    pub fn source(&self) -> &Source3 {
        &self.source
    }

    /// The fixed torsion ω1 of tip-driven setpoints (rad per unit s).
    pub fn torsion(&self) -> f64 {
        self.torsion
    }

    /// Time since the source started (s).
    pub fn time(&self) -> f64 {
        self.t
    }

    /// `None` while the setpoint is the source's; the reason while holding.
    pub fn status(&self) -> Option<&BackboneError> {
        self.error.as_ref()
    }

    /// Ticks spent holding since start.
    pub fn holding_ticks(&self) -> u64 {
        self.holding_ticks
    }

    /// Goals accepted and rejected.
    pub fn goal_counts(&self) -> (u64, u64) {
        (self.goals_accepted, self.goals_rejected)
    }

    /// The tip jet of the current setpoint.
    pub fn tip(&self) -> TipJet3 {
        tip_jet(&self.current)
    }

    /// Starts a quintic transition from the current tip jet to rest at `goal` (m) whose whole path stays feasible
    /// (inside the stroke with a margin), of the first duration [`plan_goal`] finds (T = max(min_time,
    /// 1.875·distance/speed) when that one is); refused (and counted, the setpoint unchanged) when the goal is not
    /// finite, no helix of this torsion reaches it, or every candidate transition leaves the stroke.
    pub fn set_goal(&mut self, goal: Vec3) -> Result<(), BackboneError> {
        let check = (|| {
            check_target(goal.as_slice())?;
            let end = TipJet3 {
                p: goal,
                ..TipJet3::default()
            };
            let j = solve_tip(&end, self.torsion, &self.current.a)?;
            self.check_stretch(&j.a)?;
            let start = self.tip();
            plan_goal(
                (goal - start.p).norm(),
                &self.timing,
                |t| Quintic3::new(start, end, t),
                |q, t| {
                    let mut guess = self.current.a;
                    for tk in goal_walk_times(t) {
                        let j = solve_tip(&q.eval(tk), self.torsion, &guess)?;
                        self.check_stretch_within(&j.a, GOAL_STRETCH_MARGIN)?;
                        guess = j.a;
                    }
                    Ok(())
                },
            )
        })();
        match check {
            Ok(q) => {
                self.source = Source3::Goal(q);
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
    use crate::model::backbone::arc::Arc;
    use crate::model::backbone::trajectory::coeffs_from_tip;

    fn circle(normal: Vec3) -> TipPath3 {
        TipPath3::Circle {
            centre: Vec3::new(0.85, 0.05, -0.02),
            radius: 0.3,
            normal,
            period: 1.7,
            phase: 0.4,
            ramp: 0.6,
        }
    }

    /// Every path's ṗ and p̈ are the central differences of p and ṗ (O(h²): two step sizes).
    #[test]
    fn paths_have_exact_rates() {
        let paths = [
            TipPath3::Line {
                from: Vec3::new(0.9, 0.1, 0.2),
                to: Vec3::new(0.7, -0.2, -0.3),
                duration: 1.3,
            },
            circle(Vec3::new(1.0, 0.2, -0.3)),
            circle(Vec3::z()),
            TipPath3::Waypoints {
                points: vec![
                    Vec3::new(0.8, 0.0, 0.0),
                    Vec3::new(0.7, 0.3, 0.1),
                    Vec3::new(0.6, -0.2, -0.2),
                    Vec3::new(0.8, 0.0, 0.0),
                ],
                times: vec![0.0, 0.9, 2.0, 3.0],
                repeat: true,
            },
        ];
        for p in &paths {
            p.validate().unwrap();
            for &t in &[0.1, 0.45, 0.77, 1.21, 2.5] {
                let mut errs = [0.0; 2];
                for (e, h) in errs.iter_mut().zip([1e-3, 5e-4]) {
                    let (m, c, q) = (p.eval(t - h), p.eval(t), p.eval(t + h));
                    let dv = ((q.p - m.p) / (2.0 * h) - c.v).norm();
                    let da = ((q.v - m.v) / (2.0 * h) - c.a).norm();
                    *e = dv.max(da);
                }
                assert!(
                    errs[1] < 1e-4 && (errs[1] < 1e-9 || errs[0] / errs[1] > 3.0),
                    "{p:?} at {t}: {errs:?}"
                );
            }
        }
        // the circle stays in its plane at its radius
        let n = Vec3::new(1.0, 0.2, -0.3);
        let c = circle(n);
        let TipPath3::Circle { centre, .. } = &c else {
            unreachable!()
        };
        for k in 0..20 {
            let j = c.eval(0.13 * k as f64);
            let d = j.p - centre;
            assert!((d.norm() - 0.3).abs() < 1e-14);
            assert!(d.dot(&n.normalize()).abs() < 1e-14);
        }
    }

    /// Torsion 0 and a tip in the x–y plane: the planar arc's tip map (ω3 = a1, 1 + ε = a2, rates and
    /// accelerations too), against the planar generator's independent code.
    #[test]
    fn planar_tips_give_the_arc() {
        let path = TipPath::Circle {
            centre: Vec2::new(0.7, 0.2),
            radius: 0.15,
            period: 1.3,
            phase: 0.2,
            ramp: 0.5,
        };
        let path3 = TipPath3::Circle {
            centre: Vec3::new(0.7, 0.2, 0.0),
            radius: 0.15,
            normal: Vec3::z(),
            period: 1.3,
            phase: 0.2 - std::f64::consts::FRAC_PI_2,
            ramp: 0.5,
        };
        let mut guess = HelixCoeffs::zeros();
        let mut worst = 0.0f64;
        for k in 0..40 {
            let t = 0.05 * k as f64;
            let p2 = path.eval(t);
            let p3 = path3.eval(t);
            assert!((p3.p - Vec3::new(p2.p.x, p2.p.y, 0.0)).norm() < 1e-14);
            let j2 = coeffs_from_tip(&Arc::new(), &p2, &nalgebra::Vector2::new(1.0, 1.0)).unwrap();
            let j3 = solve_tip(&p3, 0.0, &guess).unwrap();
            guess = j3.a;
            for (x3, x2) in [(&j3.a, &j2.a), (&j3.ad, &j2.ad), (&j3.add, &j2.add)] {
                let off = x3[0].abs().max(x3[1].abs());
                let e = off
                    .max((x3[2] - x2[0]).abs())
                    .max((x3[3] + if std::ptr::eq(x3, &j3.a) { 1.0 } else { 0.0 } - x2[1]).abs());
                worst = worst.max(e / (1.0 + x2.norm()));
            }
        }
        assert!(worst < 1e-9, "helix vs arc tip map: {worst:e}");
    }

    /// The coefficient jet is the exact derivative of the IK solution along the path (with torsion): central
    /// differences of a(t) and ȧ(t) match ȧ, ä to O(h²); the tip of a(t) is the path point.
    #[test]
    fn coefficient_rates_are_the_derivatives_of_the_solution() {
        for torsion in [0.0, 0.8, -1.5] {
            let path = circle(Vec3::new(1.0, 0.3, 0.2));
            let mut guess = HelixCoeffs::zeros();
            let sol = |t: f64, g: &HelixCoeffs| solve_tip(&path.eval(t), torsion, g).unwrap();
            for &t in &[0.3, 0.9, 1.6] {
                let c = sol(t, &guess);
                guess = c.a;
                assert!((Helix.tip(&c.a) - path.eval(t).p).norm() < 1e-11);
                let mut errs = [0.0; 2];
                for (e, h) in errs.iter_mut().zip([1e-3, 5e-4]) {
                    let (m, q) = (sol(t - h, &c.a), sol(t + h, &c.a));
                    let d1 = ((q.a - m.a) / (2.0 * h) - c.ad).norm();
                    let d2 = ((q.ad - m.ad) / (2.0 * h) - c.add).norm();
                    *e = d1.max(d2) / (1.0 + c.ad.norm() + c.add.norm());
                }
                assert!(
                    errs[1] < 1e-4 && errs[0] / errs[1] > 3.0,
                    "torsion {torsion} t {t}: {errs:?}"
                );
                assert_eq!(c.a[0], torsion);
                assert_eq!((c.ad[0], c.add[0]), (0.0, 0.0));
            }
        }
    }

    /// One long period (a stalled host) lands on the same branch as many short ones.
    #[test]
    fn a_long_period_stays_on_the_branch() {
        let mk = || {
            HelixGenerator::new(
                0.0,
                [-0.3, 0.3],
                Source3::Tip(circle(Vec3::x())),
                GoalTiming::default(),
            )
            .unwrap()
        };
        let (mut a, mut b) = (mk(), mk());
        for _ in 0..700 {
            a.step(1e-3);
        }
        b.step(0.7);
        assert!(
            (a.current().a - b.current().a).norm() < 1e-9,
            "{:?} vs {:?}",
            a.current(),
            b.current()
        );
    }

    /// A goal transition starts at the current tip jet (continuous p, ṗ, p̈), ends at rest on the goal; an
    /// unreachable goal is refused and changes nothing; an infeasible path holds with zero rates.
    #[test]
    fn goals_and_holding() {
        let mut g = HelixGenerator::new(
            0.3,
            [-0.3, 0.3],
            Source3::Tip(circle(Vec3::x())),
            GoalTiming::default(),
        )
        .unwrap();
        for _ in 0..300 {
            g.step(1e-3);
        }
        let before = g.tip();
        let cur = *g.current();
        assert!(g.set_goal(Vec3::new(5.0, 0.0, 0.0)).is_err(), "needs ε = 4");
        assert_eq!(*g.current(), cur);
        assert_eq!(g.goal_counts(), (0, 1));
        let goal = Vec3::new(0.6, -0.3, 0.4);
        g.set_goal(goal).unwrap();
        let after = tip_jet(g.step(0.0));
        assert!((after.p - before.p).norm() < 1e-9);
        assert!((after.v - before.v).norm() < 1e-6);
        assert!((after.a - before.a).norm() < 1e-5);
        // from rest at a static pose the transition arrives at the goal, at rest, and holds it
        let mut g = HelixGenerator::new(
            0.3,
            [-0.3, 0.3],
            Source3::Static(HelixCoeffs::new(0.3, 0.2, -0.4, 0.0)),
            GoalTiming::default(),
        )
        .unwrap();
        g.set_goal(goal).unwrap();
        for _ in 0..20000 {
            g.step(1e-3);
            if matches!(g.source(), Source3::Static(_)) {
                break;
            }
        }
        assert!(
            matches!(g.source(), Source3::Static(_)),
            "{:?} {:?}",
            g.status(),
            g.current()
        );
        let end = g.tip();
        assert!((end.p - goal).norm() < 1e-9 && end.v.norm() == 0.0);
        // a path through an unreachable point holds the last feasible setpoint with zero rates, never NaN
        let far = TipPath3::Line {
            from: Vec3::new(0.9, 0.0, 0.0),
            to: Vec3::new(-3.0, 0.0, 0.0),
            duration: 1.0,
        };
        let mut h = HelixGenerator::new(0.0, [-0.3, 0.3], Source3::Tip(far), GoalTiming::default())
            .unwrap();
        for _ in 0..1000 {
            let j = *h.step(1e-3);
            assert!(j.a.iter().chain(&j.ad).chain(&j.add).all(|v| v.is_finite()));
        }
        assert!(h.status().is_some() && h.holding_ticks() > 0);
        assert_eq!(h.current().ad, HelixCoeffs::zeros());
    }

    /// A goal taken while the tip circles at speed (config/spatial.yaml's circle: 0.79 m/s) is either refused or
    /// reached: the accepted transition never leaves the stroke mid-way (the generator would hold there, the tip
    /// stopping dead). Before the path was walked at acceptance, 187 of these 400 start phases held at 1.0-1.4 s.
    #[test]
    fn a_goal_from_a_moving_tip_is_reached_or_refused_never_held() {
        let circle = TipPath3::Circle {
            centre: Vec3::new(0.9, 0.0, 0.0),
            radius: 0.25,
            normal: Vec3::x(),
            period: 2.0,
            phase: 0.0,
            ramp: 1.0,
        };
        let mut g = HelixGenerator::new(
            0.0,
            [-0.3, 0.3],
            Source3::Tip(circle),
            GoalTiming::default(),
        )
        .unwrap();
        let goals = [Vec3::new(0.85, 0.1, 0.3), Vec3::new(0.7, -0.3, 0.1)];
        let (mut reached, mut refused) = (0, 0);
        for k in 0..200 {
            g.step(0.02); // 20 ms further along the circle: 200 start phases over two periods
            for goal in goals {
                let mut h = g.clone();
                if h.set_goal(goal).is_err() {
                    refused += 1;
                    assert!(matches!(h.source(), Source3::Tip(_)));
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
                    if matches!(h.source(), Source3::Static(_)) {
                        break;
                    }
                }
                assert!(
                    matches!(h.source(), Source3::Static(_)),
                    "phase {k}: not arrived"
                );
                assert!((h.tip().p - goal).norm() < 1e-9);
                reached += 1;
            }
        }
        // these goals are inside the workspace: a shorter transition always exists
        assert_eq!((reached, refused), (400, 0));
    }
}
