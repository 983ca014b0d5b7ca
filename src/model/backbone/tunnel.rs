//! Tunnel slithering of an inextensible planar backbone (paper 001 §3-4, Eq 1-14, 19-25).
//!
//! **Convention (converted here, once).** Paper 001 writes the backbone as x1 = ∫ sin θ, x2 = ∫ cos θ with θ
//! measured *clockwise from its x2 axis* (Eq 2-3). Our planar frame (DESIGN.md) has the base at the origin, home
//! direction +x, θ counter-clockwise, tangent (cos θ, sin θ). The map (x, y) = (x2, x1) — a reflection that swaps
//! the paper's axes — turns "clockwise from x2" into "counter-clockwise from x", so **θ, κ = ∂θ/∂s and every
//! coefficient keep the paper's numbers and formulas**: only the axes are relabelled. The base/tunnel axis is +x;
//! the tunnel entrance is at (h, 0) (the paper's [0, h]ᵀ). A picture in our frame is the paper's figure mirrored
//! about its diagonal (the paper's "clockwise" semicircle turns counter-clockwise here).
//!
//! **Backbone.** Unit length, s ∈ [0, 1] is arc length; composite curvature with window functions (Eq 7, 24):
//! κ(s, t) = κ1(s, t)·W(s, 0, s1) + κ2(s, t)·W(s, s1, 1), W(s, a, b) = H(s − a) − H(s − b).
//! - Exterior segment [0, s1] (Eq 19-22): κ1 = a(t)·cos(2πs/s1(t)), θ1 = b·sin(2πs/s1) with b = a·s1/(2π), so
//!   x(s1) = (s1·J0(b), 0) and θ(s1) = 0. Keeping the point s1 at the entrance h gives b = J0⁻¹(h/s1),
//!   a = (2π/s1)·J0⁻¹(h/s1) (Eq 21), feasible only for 0 < h/s1 < 1 ([`TunnelError::Infeasible`]).
//! - Interior segment (s1, 1] (Eq 8, 23): a travelling wave κ2(s, t) = κ_c(s − s1(t)) that follows the tunnel
//!   centre line, a sequence of arcs and straight lines ([`TunnelSegment`], given in config); past the last segment
//!   the centre line continues straight. Points: x(s) = c(s − s1) with c the centre line from the entrance.
//! - Velocity of every point (Eq 14): v(s) = ∂x/∂t = ∫₀ˢ (−sin θ, cos θ)·∂θ/∂t dσ; for s ≤ s1,
//!   ∂θ/∂t = ṡ1·[b′(s1)·sin(2πσ/s1) − b·(2πσ/s1²)·cos(2πσ/s1)] with b′ = dJ0⁻¹(h/s1)/ds1 = h/(s1²·J1(b))
//!   (chain rule, dJ0⁻¹/dy = −1/J1(J0⁻¹(y))); for s > s1, v = −ṡ1·c′(s − s1) (the interior slides along the tunnel).
//! - [`S1Schedule`]: a smooth schedule s1(t), quintic rest-to-rest between given values, with exact ṡ1, s̈1.
//!
//! Exterior points and velocities are integrated by composite 8-point Gauss–Legendre quadrature on panels of width
//! ≤ s1/32 (the integrand's Fourier content beyond the 20th harmonic of 2π/s1 is below 1e-17 for b ≤ 2.405, so the
//! quadrature is exact to rounding, ≈ 1e-15).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};
use thiserror::Error;

use super::quadrature::Quadrature;
use crate::model::special::{j0_inverse, j1};

/// Errors of the tunnel model; each names the fields, their values and the allowed range.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TunnelError {
    /// The exterior segment cannot keep s1 at the entrance: needs 0 < h < s1 (paper 001 Eq 21).
    #[error(
        "infeasible tunnel request: entrance distance h = {h} and exterior length s1 = {s1} must satisfy \
         0 < h < s1 (a = (2π/s1)·J0⁻¹(h/s1) needs 0 < h/s1 < 1)"
    )]
    Infeasible {
        /// Distance from the base to the tunnel entrance along the base axis (+x), units of the backbone length.
        h: f64,
        /// Length of the exterior segment (curve parameter of the entrance point).
        s1: f64,
    },
    /// s1 must lie in (0, 1]: the backbone has unit length.
    #[error(
        "exterior length s1 = {s1} must be finite and lie in (0, 1] (the backbone has unit length)"
    )]
    S1OutOfRange {
        /// The rejected s1.
        s1: f64,
    },
    /// The entrance distance must be finite and positive.
    #[error("tunnel entrance distance h = {h} must be finite and > 0")]
    BadEntrance {
        /// The rejected h.
        h: f64,
    },
    /// A tunnel segment needs a finite positive length and a finite curvature.
    #[error(
        "tunnel segment {index}: length = {length} must be finite and > 0, curvature = {curvature} must be finite"
    )]
    BadSegment {
        /// Segment index (0-based, from the entrance).
        index: usize,
        /// Its arc length.
        length: f64,
        /// Its signed curvature (1/length unit, CCW positive in our frame).
        curvature: f64,
    },
    /// The s1 schedule is malformed.
    #[error("s1 schedule, entry {index}: {reason}")]
    BadSchedule {
        /// Entry index.
        index: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A caller-provided buffer has the wrong length.
    #[error("buffer `{what}` has length {got}, expected at least {expected}")]
    BufferSize {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The required length.
        expected: usize,
    },
}

/// One piece of the tunnel centre line: a circular arc of signed curvature `curvature` (1/length; positive =
/// counter-clockwise in our frame, which is the paper's sign, see the module docs) or a straight line
/// (`curvature` = 0), of arc length `length` (units of the backbone length). Paper 001 Eq 8, 23.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TunnelSegment {
    /// Arc length of the piece (> 0).
    pub length: f64,
    /// Signed curvature κ (0 for a straight line); radius 1/|κ|.
    pub curvature: f64,
}

impl TunnelSegment {
    /// A straight piece of the given length.
    pub fn straight(length: f64) -> Self {
        Self {
            length,
            curvature: 0.0,
        }
    }

    /// A circular arc of the given length and signed curvature.
    pub fn arc(length: f64, curvature: f64) -> Self {
        Self { length, curvature }
    }
}

/// Configuration of a tunnel (serde, for the parameter YAML): entrance distance `h` along the base axis (+x) and
/// the centre line as a sequence of arcs and straight lines from the entrance (paper 001 §3.1, §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TunnelConfig {
    /// Distance from the base to the tunnel entrance along +x (units of the backbone length), > 0.
    pub h: f64,
    /// Centre-line pieces from the entrance; the entrance tangent is +x.
    pub segments: Vec<TunnelSegment>,
}

impl TunnelConfig {
    /// The paper's example (paper 001 §4, Eq 23): three consecutive semicircles of arc length `l` and radius l/π,
    /// turning with curvature −π/l, +π/l, −π/l (the paper's signs; the figure uses h = 0.4, l = 0.2).
    pub fn paper_example(h: f64, l: f64) -> Self {
        let k = PI / l;
        Self {
            h,
            segments: vec![
                TunnelSegment::arc(l, -k),
                TunnelSegment::arc(l, k),
                TunnelSegment::arc(l, -k),
            ],
        }
    }
}

/// A tunnel: entrance at (h, 0) with tangent +x, centre line c(u) at arc length u ≥ 0 from the entrance
/// (paper 001 §3.1). Built once from a [`TunnelConfig`]; each piece's start point and angle are precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct Tunnel {
    h: f64,
    segments: Vec<TunnelSegment>,
    /// (arc length at start, start point, start angle) of each piece, then of the straight continuation.
    starts: Vec<(f64, Vector2<f64>, f64)>,
}

/// Point at arc length `u` ≥ 0 along a piece of curvature `k` that starts at `p0` with angle `psi0`.
#[inline]
fn along(p0: Vector2<f64>, psi0: f64, k: f64, u: f64) -> (Vector2<f64>, f64) {
    let psi = psi0 + k * u;
    let ku = k * u;
    // ∫₀ᵘ e^{i(ψ0 + kσ)} dσ = e^{iψ0}·(sin(ku)/k, (1 − cos ku)/k), with the k → 0 limit via series.
    let (fx, fy) = if ku.abs() < 1e-4 {
        let k2u2 = ku * ku;
        (
            u * (1.0 - k2u2 / 6.0 + k2u2 * k2u2 / 120.0),
            u * ku * (0.5 - k2u2 / 24.0 + k2u2 * k2u2 / 720.0),
        )
    } else {
        (ku.sin() / k, (1.0 - ku.cos()) / k)
    };
    let (s0, c0) = psi0.sin_cos();
    (p0 + Vector2::new(c0 * fx - s0 * fy, s0 * fx + c0 * fy), psi)
}

impl Tunnel {
    /// Validates the config (h > 0 finite; every piece: length > 0 finite, curvature finite) and precomputes the
    /// pieces' start frames.
    pub fn new(config: &TunnelConfig) -> Result<Self, TunnelError> {
        let h = config.h;
        if !(h.is_finite() && h > 0.0) {
            return Err(TunnelError::BadEntrance { h });
        }
        let mut starts = Vec::with_capacity(config.segments.len() + 1);
        let (mut u, mut p, mut psi) = (0.0, Vector2::new(h, 0.0), 0.0);
        for (index, seg) in config.segments.iter().enumerate() {
            if !(seg.length.is_finite() && seg.length > 0.0 && seg.curvature.is_finite()) {
                return Err(TunnelError::BadSegment {
                    index,
                    length: seg.length,
                    curvature: seg.curvature,
                });
            }
            starts.push((u, p, psi));
            (p, psi) = along(p, psi, seg.curvature, seg.length);
            u += seg.length;
        }
        starts.push((u, p, psi));
        Ok(Self {
            h,
            segments: config.segments.clone(),
            starts,
        })
    }

    /// Distance h from the base to the entrance along +x.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// The centre-line pieces.
    pub fn segments(&self) -> &[TunnelSegment] {
        &self.segments
    }

    /// Total arc length of the configured pieces (the straight continuation is not counted).
    pub fn length(&self) -> f64 {
        self.starts.last().map_or(0.0, |s| s.0)
    }

    /// Which piece holds arc length u (index == segments.len() for the straight continuation).
    #[inline]
    fn piece(&self, u: f64) -> usize {
        let k = self.segments.len();
        (0..k).find(|&i| u < self.starts[i + 1].0).unwrap_or(k)
    }

    /// Centre-line point (planar base frame) and tangent angle (radians CCW from +x) at arc length `u` from the
    /// entrance (u < 0 is clamped to 0; beyond the last piece the line continues straight). Closed form (arcs and
    /// lines), paper 001 Eq 23 integrated.
    pub fn centre_line(&self, u: f64) -> (Vector2<f64>, f64) {
        let u = u.max(0.0);
        let i = self.piece(u);
        let (u0, p0, psi0) = self.starts[i];
        let k = self.segments.get(i).map_or(0.0, |s| s.curvature);
        along(p0, psi0, k, u - u0)
    }

    /// Centre-line curvature κ_c(u) (Eq 23's local curvature; 0 on the straight continuation).
    pub fn centre_curvature(&self, u: f64) -> f64 {
        let i = self.piece(u.max(0.0));
        self.segments.get(i).map_or(0.0, |s| s.curvature)
    }

    /// The backbone shape for exterior length `s1` (paper 001 Eq 21-25), checked feasible: s1 ∈ (0, 1] and
    /// 0 < h < s1, else [`TunnelError::S1OutOfRange`] / [`TunnelError::Infeasible`].
    pub fn shape(&self, s1: f64) -> Result<TunnelShape<'_>, TunnelError> {
        let b = exterior_amplitude(self.h, s1)?;
        Ok(TunnelShape {
            tunnel: self,
            s1,
            b,
            db_ds1: self.h / (s1 * s1 * j1(b)),
            quad: Quadrature::new((PANELS_PER_PERIOD / s1).ceil() as usize, 8)
                .expect("panels >= 32, 8 points"),
        })
    }

    /// An s1 schedule checked against this tunnel: every value must be feasible (0 < h < s1 ≤ 1); the quintic
    /// pieces are monotone between their end values, so every s1(t) is then feasible too.
    pub fn schedule(&self, times: &[f64], values: &[f64]) -> Result<S1Schedule, TunnelError> {
        for &s1 in values {
            exterior_amplitude(self.h, s1)?;
        }
        S1Schedule::new(times, values)
    }
}

/// b = J0⁻¹(h/s1), the exterior angle amplitude θ1 = b·sin(2πs/s1) (paper 001 Eq 21-22; a = 2πb/s1), for an
/// entrance at distance `h` and exterior length `s1` (units of the backbone length).
///
/// Refuses s1 ∉ (0, 1] ([`TunnelError::S1OutOfRange`]) and h ≤ 0 or h ≥ s1 ([`TunnelError::Infeasible`]):
/// the point s1 reaches at most s1 along the axis (straight, b = 0), and h/s1 must stay in the open interval where
/// J0⁻¹ is invertible with a non-zero derivative.
pub fn exterior_amplitude(h: f64, s1: f64) -> Result<f64, TunnelError> {
    if !(s1.is_finite() && s1 > 0.0 && s1 <= 1.0) {
        return Err(TunnelError::S1OutOfRange { s1 });
    }
    if !(h.is_finite() && h > 0.0 && h < s1) {
        return Err(TunnelError::Infeasible { h, s1 });
    }
    j0_inverse(h / s1).ok_or(TunnelError::Infeasible { h, s1 })
}

/// Panels per exterior period s1 (8-point Gauss–Legendre on each, [`Quadrature`]).
const PANELS_PER_PERIOD: f64 = 32.0;

/// ∫_lo^hi f with `quad` (composite Gauss–Legendre).
#[inline]
fn integrate<F: Fn(f64) -> Vector2<f64>>(
    quad: &Quadrature,
    lo: f64,
    hi: f64,
    f: F,
) -> Vector2<f64> {
    let mut acc = Vector2::zeros();
    if hi > lo {
        quad.for_each(lo, hi, |s, w| acc += f(s) * w);
    }
    acc
}

/// The backbone at one exterior length s1 (paper 001 Eq 21-25): exterior amplitude b = J0⁻¹(h/s1) and its
/// derivative, borrowing the tunnel. Planar base frame, units of the backbone length, radians CCW from +x.
#[derive(Debug, Clone, Copy)]
pub struct TunnelShape<'a> {
    tunnel: &'a Tunnel,
    s1: f64,
    b: f64,
    db_ds1: f64,
    quad: Quadrature,
}

impl TunnelShape<'_> {
    /// The exterior length s1.
    pub fn s1(&self) -> f64 {
        self.s1
    }

    /// Curvature amplitude a = (2π/s1)·J0⁻¹(h/s1) of κ1 = a·cos(2πs/s1) (Eq 21), 1/length.
    pub fn a(&self) -> f64 {
        TAU * self.b / self.s1
    }

    /// Angle amplitude b = J0⁻¹(h/s1) of θ1 = b·sin(2πs/s1) (Eq 22, 25), radians.
    pub fn b(&self) -> f64 {
        self.b
    }

    /// db/ds1 = h/(s1²·J1(b)) (chain rule through J0⁻¹: dJ0⁻¹/dy = −1/J1(J0⁻¹(y)), y = h/s1).
    pub fn db_ds1(&self) -> f64 {
        self.db_ds1
    }

    /// da/ds1 = 2π·(b′/s1 − b/s1²), so ȧ = (da/ds1)·ṡ1.
    pub fn da_ds1(&self) -> f64 {
        TAU * (self.db_ds1 / self.s1 - self.b / (self.s1 * self.s1))
    }

    /// Composite curvature κ(s) (Eq 24): a·cos(2πs/s1) for s ≤ s1, κ_c(s − s1) beyond.
    pub fn curvature(&self, s: f64) -> f64 {
        if s <= self.s1 {
            self.a() * (TAU * s / self.s1).cos()
        } else {
            self.tunnel.centre_curvature(s - self.s1)
        }
    }

    /// Tangent angle θ(s) (Eq 25), radians CCW from +x: b·sin(2πs/s1) for s ≤ s1, the centre-line angle at
    /// s − s1 beyond (continuous: both 0 at s1).
    pub fn theta(&self, s: f64) -> f64 {
        if s <= self.s1 {
            self.b * (TAU * s / self.s1).sin()
        } else {
            self.tunnel.centre_line(s - self.s1).1
        }
    }

    /// Point x(s) and angle θ(s) (Eq 2-3 with Eq 24-25): quadrature on the exterior, closed form in the tunnel.
    pub fn pose(&self, s: f64) -> (Vector2<f64>, f64) {
        if s <= self.s1 {
            let (b, w) = (self.b, TAU / self.s1);
            let x = integrate(&self.quad, 0.0, s.max(0.0), |sig| {
                let (sn, cs) = (b * (w * sig).sin()).sin_cos();
                Vector2::new(cs, sn)
            });
            (x, self.theta(s))
        } else {
            self.tunnel.centre_line(s - self.s1)
        }
    }

    /// Point x(s) (planar base frame).
    pub fn point(&self, s: f64) -> Vector2<f64> {
        self.pose(s).0
    }

    /// Velocity ∂x/∂t of the material point s (Eq 14) when the exterior length changes at rate `s1_dot`
    /// (per second): exact through the chain rule b′ = h/(s1²·J1(b)); see the module docs. Units: length/s.
    pub fn velocity(&self, s: f64, s1_dot: f64) -> Vector2<f64> {
        if s <= self.s1 {
            let (b, db, s1) = (self.b, self.db_ds1, self.s1);
            let w = TAU / s1;
            let v = integrate(&self.quad, 0.0, s.max(0.0), |sig| {
                let (sp, cp) = (w * sig).sin_cos();
                let dtheta = db * sp - b * (w * sig / s1) * cp; // ∂θ/∂s1
                let (sn, cs) = (b * sp).sin_cos();
                Vector2::new(-sn, cs) * dtheta
            });
            v * s1_dot
        } else {
            let psi = self.tunnel.centre_line(s - self.s1).1;
            -s1_dot * Vector2::new(psi.cos(), psi.sin())
        }
    }

    /// Points at s = j/(k−1), j = 0..k−1, into `out` (k = out.len() ≥ 2). No allocation.
    pub fn sample(&self, out: &mut [Vector2<f64>]) -> Result<(), TunnelError> {
        let k = out.len();
        if k < 2 {
            return Err(TunnelError::BufferSize {
                what: "out",
                got: k,
                expected: 2,
            });
        }
        for (j, p) in out.iter_mut().enumerate() {
            *p = self.point(j as f64 / (k - 1) as f64);
        }
        Ok(())
    }
}

/// s1 and its exact time derivatives at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct S1State {
    /// Exterior length s1(t).
    pub s1: f64,
    /// ṡ1 (1/s).
    pub s1_dot: f64,
    /// s̈1 (1/s²).
    pub s1_ddot: f64,
}

/// A smooth schedule s1(t) through given values at given times (seconds): quintic rest-to-rest
/// σ(τ) = 10τ³ − 15τ⁴ + 6τ⁵ between consecutive entries (zero ṡ1 and s̈1 at every entry), constant outside.
/// Exact ṡ1 and s̈1 (paper 001 §4: the slithering manoeuvre is driven by s1(t)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct S1Schedule {
    times: Vec<f64>,
    values: Vec<f64>,
}

impl S1Schedule {
    /// Times strictly increasing and finite, values finite, same length ≥ 1. Feasibility against a tunnel is
    /// checked by [`Tunnel::schedule`].
    pub fn new(times: &[f64], values: &[f64]) -> Result<Self, TunnelError> {
        if times.is_empty() || times.len() != values.len() {
            return Err(TunnelError::BadSchedule {
                index: 0,
                reason: "times and values must have the same length ≥ 1",
            });
        }
        for (i, (&t, &v)) in times.iter().zip(values).enumerate() {
            if !(t.is_finite() && v.is_finite()) {
                return Err(TunnelError::BadSchedule {
                    index: i,
                    reason: "time and value must be finite",
                });
            }
            if i > 0 && t <= times[i - 1] {
                return Err(TunnelError::BadSchedule {
                    index: i,
                    reason: "times must be strictly increasing",
                });
            }
        }
        Ok(Self {
            times: times.to_vec(),
            values: values.to_vec(),
        })
    }

    /// s1(t), ṡ1(t), s̈1(t) (exact derivatives of the quintic).
    pub fn eval(&self, t: f64) -> S1State {
        let n = self.times.len();
        let hold = |v: f64| S1State {
            s1: v,
            s1_dot: 0.0,
            s1_ddot: 0.0,
        };
        if t <= self.times[0] {
            return hold(self.values[0]);
        }
        if t >= self.times[n - 1] {
            return hold(self.values[n - 1]);
        }
        let i = self.times.partition_point(|&ti| ti <= t) - 1;
        let (t0, t1) = (self.times[i], self.times[i + 1]);
        let (v0, v1) = (self.values[i], self.values[i + 1]);
        let dt = t1 - t0;
        let tau = (t - t0) / dt;
        let t2 = tau * tau;
        let sigma = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2);
        let dsigma = 30.0 * t2 * (1.0 - 2.0 * tau + t2);
        let ddsigma = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2);
        let dv = v1 - v0;
        S1State {
            s1: v0 + dv * sigma,
            s1_dot: dv * dsigma / dt,
            s1_ddot: dv * ddsigma / (dt * dt),
        }
    }

    /// First and last time of the schedule (seconds).
    pub fn span(&self) -> (f64, f64) {
        (self.times[0], self.times[self.times.len() - 1])
    }
}

/// One curve of the paper's slithering figure (paper 001 Figure 4): s1, a, and the backbone points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FigureCurve {
    /// Exterior length s1.
    pub s1: f64,
    /// Curvature amplitude a (Eq 21).
    pub a: f64,
    /// Backbone points [x, y] at s = j/(k−1) (planar base frame).
    pub points: Vec<[f64; 2]>,
}

/// Data of the slithering figure (paper 001 Figure 4): the tunnel centre line and one backbone per s1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TunnelFigure {
    /// Entrance distance h.
    pub h: f64,
    /// Tunnel centre-line points [x, y] from the entrance over its configured length.
    pub centre_line: Vec<[f64; 2]>,
    /// One backbone per requested s1.
    pub curves: Vec<FigureCurve>,
}

impl Tunnel {
    /// The figure data for the given s1 values, `samples` ≥ 2 points per backbone (allocates: offline use).
    pub fn figure(&self, s1_values: &[f64], samples: usize) -> Result<TunnelFigure, TunnelError> {
        let samples = samples.max(2);
        let mut buf = vec![Vector2::zeros(); samples];
        let mut curves = Vec::with_capacity(s1_values.len());
        for &s1 in s1_values {
            let shape = self.shape(s1)?;
            shape.sample(&mut buf)?;
            curves.push(FigureCurve {
                s1,
                a: shape.a(),
                points: buf.iter().map(|p| [p.x, p.y]).collect(),
            });
        }
        let len = self.length();
        let centre_line = (0..samples)
            .map(|j| {
                let p = self.centre_line(len * j as f64 / (samples - 1) as f64).0;
                [p.x, p.y]
            })
            .collect();
        Ok(TunnelFigure {
            h: self.h,
            centre_line,
            curves,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_limit_of_arc_piece_is_continuous() {
        let p0 = Vector2::new(0.3, -0.2);
        for &k in &[1e-3, 1e-5, 1e-7] {
            let (a, _) = along(p0, 0.7, k, 0.09);
            let (b, _) = along(p0, 0.7, k * (1.0 + 1e-9), 0.09);
            // |∂p/∂k| ≤ u²/2 = 4e-3, dk ≤ 1e-12
            assert!((a - b).norm() < 1e-14, "{}", (a - b).norm());
        }
        // series branch (ku = 0.9e-4) against the closed form (absolute error ≈ 1e-16/k there)
        let (k, u) = (0.0009, 0.1);
        let (a, _) = along(Vector2::zeros(), 0.0, k, u);
        let exact = Vector2::new((k * u).sin() / k, (1.0 - (k * u).cos()) / k);
        assert!((a - exact).norm() < 1e-12, "{a} vs {exact}");
    }
}
