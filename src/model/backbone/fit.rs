//! Fitting real modules to a backbone curve.
//!
//! Frame and units (DESIGN.md): planar base frame, base at the origin, backbone home direction +x, angles in
//! radians counter-clockwise, tangent (cos θ, sin θ), normal n = (−sin θ, cos θ); lengths in metres (or in units of
//! the backbone length when the curve is normalised, s ∈ [0, 1]). Papers 000/001 measure θ clockwise from their x2
//! axis; the conversion is done once, in [`crate::model::backbone::tunnel`], and nothing here depends on it.
//!
//! - **Planar variable-geometry truss** (paper 000 §2.3.2, Eq 14-25): module i (1..n) spans s ∈ [(i−1)/n, i/n];
//!   its base and top faces coincide with the backbone frames H((i−1)/n) and H(i/n) (Eq 15); face vertices
//!   A = x + (w/2)·n, B = x − (w/2)·n; legs 3i−2: A(i−1)→A(i), 3i−1: B(i−1)→B(i), 3i: B(i−1)→A(i) (Eq 22-25).
//!   [`truss_module_legs`] is the pure per-module inverse kinematics, [`truss_leg_lengths`] and
//!   [`truss_leg_lengths_parallel`] apply it to n modules (bitwise identical results), and
//!   [`truss_module_top_frame`] / [`truss_forward`] are the closed-form forward kinematics (legs → frames).
//! - **n-link revolute chain** (paper 001 Eq 26-30): [`ChainFit`] computes joint angles from the curve's angle
//!   differences (Eq 29) and n fitting corrections by linearised least squares on the squared joint-to-curve
//!   distances (Eq 30), iterated (Gauss–Newton) to convergence, and reports the fit error ([`ChainFitReport`]).

use super::{module_count, BackboneError, Frame2, PlanarBackbone, Vec2};
use crate::model::pool::{SharedMut, WorkerPool};
use nalgebra::{Isometry2, Matrix2, SVector, Vector2, Vector3};
use thiserror::Error;

/// Errors of the fitting routines; every variant names the offending field and its value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FitError {
    /// The truss face width must be finite and positive (metres).
    #[error("truss face width w = {w} must be finite and > 0")]
    BadWidth {
        /// The rejected width.
        w: f64,
    },
    /// n modules need n + 1 boundary frames, n ≥ 1.
    #[error("{frames} module-boundary frames given: need n + 1 ≥ 2 frames for n ≥ 1 modules")]
    TooFewFrames {
        /// Number of frames given.
        frames: usize,
    },
    /// A caller-provided buffer has the wrong length.
    #[error("buffer `{what}` has length {got}, expected {expected}")]
    BufferSize {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The required length.
        expected: usize,
    },
    /// The three leg lengths of a module cannot be assembled with face width w (a triangle inequality fails).
    #[error(
        "module {module}: legs (l1, l2, l3) = ({l1}, {l2}, {l3}) cannot close with face width w = {w} \
         (triangle {triangle} violates the triangle inequality); legs must be finite and > 0"
    )]
    UnreachableLegs {
        /// Module index, 1..n.
        module: usize,
        /// Leg 3i−2, A(i−1)→A(i).
        l1: f64,
        /// Leg 3i−1, B(i−1)→B(i).
        l2: f64,
        /// Leg 3i, B(i−1)→A(i).
        l3: f64,
        /// Face width.
        w: f64,
        /// Which triangle failed: "A(i−1) B(i−1) A(i)" or "B(i−1) A(i) B(i)".
        triangle: &'static str,
    },
    /// A chain needs at least one link.
    #[error("revolute chain with n = {n} links: n must be ≥ 1")]
    NoLinks {
        /// The rejected link count.
        n: usize,
    },
    /// The chain's link length must be finite and positive.
    #[error("link length = {link_length} must be finite and > 0")]
    BadLinkLength {
        /// The rejected length.
        link_length: f64,
    },
    /// The curve returned a non-finite point or angle.
    #[error("the curve returned a non-finite pose at s = {s}")]
    NonFiniteCurve {
        /// Curve parameter where it happened.
        s: f64,
    },
}

/// Normal n = (−sin θ, cos θ) of a frame (DESIGN.md): the frame's rotated +y axis.
#[inline]
fn normal(h: &Isometry2<f64>) -> Vector2<f64> {
    let c = h.rotation.cos_angle();
    let s = h.rotation.sin_angle();
    Vector2::new(-s, c)
}

/// The 3 leg lengths (l_{3i−2}, l_{3i−1}, l_{3i}) of one planar truss module whose base face is the backbone
/// frame `h0` = H((i−1)/n) and whose top face is `h1` = H(i/n), face width `w` (paper 000 Eq 15, 22-25).
///
/// Frame: both frames in the planar base frame (point in metres, angle CCW from +x); the face vertices are
/// A = x + (w/2)·n, B = x − (w/2)·n with n = (−sin θ, cos θ). Returns |A1 − A0|, |B1 − B0|, |A1 − B0| (metres).
/// Computed from the relative translation x1 − x0 (Eq 14's p^i_{i−1}, expressed in the base frame), so large
/// absolute coordinates do not cost precision. Pure: no allocation, no failure (w is not checked here; see
/// [`truss_leg_lengths`]).
#[inline]
pub fn truss_module_legs(h0: &Isometry2<f64>, h1: &Isometry2<f64>, w: f64) -> Vector3<f64> {
    let half = 0.5 * w;
    let d = h1.translation.vector - h0.translation.vector;
    let n0 = normal(h0);
    let n1 = normal(h1);
    let a = d + half * (n1 - n0); // A1 − A0
    let b = d - half * (n1 - n0); // B1 − B0
    let c = d + half * (n1 + n0); // A1 − B0
    Vector3::new(a.norm(), b.norm(), c.norm())
}

fn check_legs_args(frames: &[Isometry2<f64>], w: f64, legs: &[f64]) -> Result<usize, FitError> {
    if !(w.is_finite() && w > 0.0) {
        return Err(FitError::BadWidth { w });
    }
    if frames.len() < 2 {
        return Err(FitError::TooFewFrames {
            frames: frames.len(),
        });
    }
    let n = frames.len() - 1;
    if legs.len() != 3 * n {
        return Err(FitError::BufferSize {
            what: "legs",
            got: legs.len(),
            expected: 3 * n,
        });
    }
    Ok(n)
}

#[inline]
fn fill_legs(frames: &[Isometry2<f64>], w: f64, legs: &mut [f64]) {
    for (pair, out) in frames.windows(2).zip(legs.chunks_exact_mut(3)) {
        let l = truss_module_legs(&pair[0], &pair[1], w);
        out.copy_from_slice(l.as_slice());
    }
}

/// Leg lengths of n planar truss modules from the n + 1 module-boundary frames H(i/n), i = 0..n (paper 000
/// §2.3.2, Eq 22-25), serially.
///
/// `frames[i]` is the backbone frame at s = i/n in the planar base frame; `legs` (length 3n, pre-sized by the
/// caller) receives leg 3i−2, 3i−1, 3i of module i at indices 3(i−1), 3(i−1)+1, 3(i−1)+2 (metres). Each module is
/// computed independently by [`truss_module_legs`]. No allocation.
pub fn truss_leg_lengths(
    frames: &[Isometry2<f64>],
    w: f64,
    legs: &mut [f64],
) -> Result<(), FitError> {
    check_legs_args(frames, w, legs)?;
    fill_legs(frames, w, legs);
    Ok(())
}

/// As [`truss_leg_lengths`], split over the persistent worker `pool` (paper 000 §2.3.2: the modules' inverse
/// kinematics are independent, "in parallel"), each thread handling a contiguous chunk of modules.
///
/// Bitwise identical to the serial result (the same pure per-module function on the same inputs). One dispatch
/// costs a wake-up of the pool's threads (≈10 µs here): it pays only for large n (`benches/backbone_frames.rs`).
pub fn truss_leg_lengths_parallel(
    frames: &[Isometry2<f64>],
    w: f64,
    legs: &mut [f64],
    pool: &WorkerPool,
) -> Result<(), FitError> {
    let n = check_legs_args(frames, w, legs)?;
    let out = SharedMut::new(legs);
    pool.run(n, &|lo, hi| {
        // SAFETY: the pool hands out disjoint module ranges [lo, hi); legs 3·lo .. 3·hi belong to them alone.
        let l = unsafe { out.slice(3 * lo, 3 * hi) };
        fill_legs(&frames[lo..=hi], w, l);
    });
    Ok(())
}

/// Module-boundary frames of any planar backbone over the worker `pool`: the n segment integrals
/// ∫_{(i−1)/n}^{i/n} l (cos θ, sin θ) ds in parallel (into `segments`, n long), then their running sum and θ(i/n)
/// in one serial pass. Bitwise identical to the cumulative default of [`PlanarBackbone::module_frames`] (same
/// segments, same order of additions); a closed-form override (`arc`) differs from it by rounding only.
pub fn module_frames_parallel<B: PlanarBackbone<K> + Sync, const K: usize>(
    backbone: &B,
    a: &SVector<f64, K>,
    out: &mut [Frame2],
    segments: &mut [Vec2],
    pool: &WorkerPool,
) -> Result<(), BackboneError> {
    let n = module_count(out.len())?;
    if segments.len() != n {
        return Err(BackboneError::Buffer {
            len: segments.len() + 1,
        });
    }
    let seg = SharedMut::new(segments);
    pool.run(n, &|lo, hi| {
        // SAFETY: disjoint module ranges.
        let s = unsafe { seg.slice(lo, hi) };
        for (k, i) in (lo..hi).enumerate() {
            s[k] = backbone.segment(i as f64 / n as f64, (i + 1) as f64 / n as f64, a);
        }
    });
    let mut x = Vec2::zeros();
    out[0] = Frame2 {
        position: x,
        theta: backbone.theta(0.0, a),
    };
    for i in 1..=n {
        x += segments[i - 1];
        out[i] = Frame2 {
            position: x,
            theta: backbone.theta(i as f64 / n as f64, a),
        };
    }
    Ok(())
}

/// Forward kinematics of one planar truss module (closed form): the top-face frame H(i/n) from the base-face frame
/// `h0` = H((i−1)/n), the legs `legs` = (l_{3i−2}, l_{3i−1}, l_{3i}) and the face width `w` (paper 000 Eq 22-25
/// inverted). `module` (1..n) only labels errors.
///
/// In the base face's own frame A0 = (0, w/2), B0 = (0, −w/2). A1 is the intersection of the circles
/// |A1 − A0| = l1, |A1 − B0| = l3 on the distal side (x > 0); B1 is the intersection of |B1 − B0| = l2,
/// |B1 − A1| = w on the right of the directed diagonal B0→A1 (the convex, non-crossed quadrilateral — the branch a
/// real truss module assembles in). Then x1 = (A1 + B1)/2, n1 = (A1 − B1)/w. Frames in the planar base frame
/// (metres, angle CCW from +x). Fails with [`FitError::UnreachableLegs`] when a triangle inequality fails.
pub fn truss_module_top_frame(
    h0: &Isometry2<f64>,
    legs: &Vector3<f64>,
    w: f64,
    module: usize,
) -> Result<Isometry2<f64>, FitError> {
    let (l1, l2, l3) = (legs[0], legs[1], legs[2]);
    let bad = |triangle| FitError::UnreachableLegs {
        module,
        l1,
        l2,
        l3,
        w,
        triangle,
    };
    if !(w.is_finite() && w > 0.0) {
        return Err(FitError::BadWidth { w });
    }
    if !(l1 > 0.0 && l2 > 0.0 && l3 > 0.0 && l1.is_finite() && l2.is_finite() && l3.is_finite()) {
        return Err(bad("A(i−1) B(i−1) A(i)"));
    }
    let half = 0.5 * w;
    // A1 = (ξ, η): ξ² + (η − w/2)² = l1², ξ² + (η + w/2)² = l3² ⇒ η = (l3² − l1²)/(2w).
    let eta = (l3 * l3 - l1 * l1) / (2.0 * w);
    let xi2 = l1 * l1 - (eta - half) * (eta - half);
    if xi2 < 0.0 {
        return Err(bad("A(i−1) B(i−1) A(i)"));
    }
    let a1 = Vector2::new(xi2.sqrt(), eta);
    let b0 = Vector2::new(0.0, -half);
    // B1 = B0 + α u + β v, u = (A1 − B0)/l3, v = u rotated +90°; |B1 − B0| = l2, |B1 − A1| = w.
    let diag = a1 - b0;
    let dist = diag.norm();
    let u = diag / dist;
    let v = Vector2::new(-u.y, u.x);
    let alpha = (l2 * l2 - w * w + dist * dist) / (2.0 * dist);
    let beta2 = l2 * l2 - alpha * alpha;
    if beta2 < 0.0 {
        return Err(bad("B(i−1) A(i) B(i)"));
    }
    let b1 = b0 + alpha * u - beta2.sqrt() * v; // right of B0→A1
    let x1 = 0.5 * (a1 + b1);
    let n1 = a1 - b1;
    // n = (−sin φ, cos φ) ⇒ φ = atan2(−n.x, n.y)
    let phi = (-n1.x).atan2(n1.y);
    Ok(h0 * Isometry2::new(x1, phi))
}

/// Forward kinematics of a chain of n planar truss modules: the n + 1 module-boundary frames from the base frame
/// `base` = H(0) and the 3n leg lengths (DESIGN.md numbering), face width `w`, by [`truss_module_top_frame`]
/// module after module (paper 000 Eq 22-25 inverted). `frames` (length n + 1, pre-sized) receives H(i/n),
/// i = 0..n, in the planar base frame. No allocation.
pub fn truss_forward(
    base: &Isometry2<f64>,
    legs: &[f64],
    w: f64,
    frames: &mut [Isometry2<f64>],
) -> Result<(), FitError> {
    if frames.len() < 2 {
        return Err(FitError::TooFewFrames {
            frames: frames.len(),
        });
    }
    let n = frames.len() - 1;
    if legs.len() != 3 * n {
        return Err(FitError::BufferSize {
            what: "legs",
            got: legs.len(),
            expected: 3 * n,
        });
    }
    frames[0] = *base;
    for i in 0..n {
        let l = Vector3::new(legs[3 * i], legs[3 * i + 1], legs[3 * i + 2]);
        frames[i + 1] = truss_module_top_frame(&frames[i], &l, w, i + 1)?;
    }
    Ok(())
}

/// Options of the revolute-chain fit (paper 001 Eq 26-30).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChainFitOptions {
    /// Length of every link (metres, or units of the backbone length). `None`: 1/n (the paper's normalisation,
    /// total length 1).
    pub link_length: Option<f64>,
    /// Convergence: stop when the largest correction step |ΔΦ_j| (radians) falls below this.
    pub tolerance: f64,
    /// Maximum number of linearised least-squares (Gauss–Newton) iterations.
    pub max_iterations: usize,
}

impl Default for ChainFitOptions {
    fn default() -> Self {
        Self {
            link_length: None,
            tolerance: 1e-12,
            max_iterations: 50,
        }
    }
}

/// Result of a revolute-chain fit (paper 001 Eq 30): the fit error and the iteration count.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChainFitReport {
    /// Linearised least-squares iterations performed (0 when the initial guess, Eq 29 with c = 0, already meets
    /// the tolerance).
    pub iterations: usize,
    /// Whether the last step was below the tolerance.
    pub converged: bool,
    /// max_i |p_i − x(i/n)|: largest joint-to-curve distance after the fit (same length unit as the curve).
    pub max_error: f64,
    /// sqrt(Σ_i |p_i − x(i/n)|² / n): RMS joint-to-curve distance after the fit.
    pub rms_error: f64,
    /// Largest joint-to-curve distance of the initial guess (curve angle differences, Eq 29 with c = 0).
    pub initial_max_error: f64,
    /// Largest fitting correction |c_j| (radians) on the joint angles, Eq 29.
    pub max_correction: f64,
}

/// Fits an n-link planar revolute chain to a backbone curve (paper 001 Eq 26-30), with all buffers pre-sized for
/// n links at construction: [`ChainFit::fit`] does not allocate.
///
/// Frame: the planar base frame. The curve is a closure `s ↦ (x(s), θ(s))` giving the point (metres) and tangent
/// angle (radians CCW from +x, continuous — not wrapped) at s ∈ [0, 1]. The chain's base is the curve's base frame
/// (x(0), θ(0)); link j (1..n) has absolute angle Φ_j = θ(0) + Σ_{k≤j} φ_k and length ℓ; joint (link end) i is
/// p_i = x(0) + ℓ Σ_{j≤i} (cos Φ_j, sin Φ_j) (Eq 26-28) and is fitted to the curve point x(i/n).
///
/// Initial guess (Eq 29, re-derived): link j spans s ∈ [(j−1)/n, j/n] and takes the curve's angle at the middle of
/// that span, Φ⁰_j = θ((2j−1)/(2n)) — the chord direction, exact for circular arcs — so φ⁰_1 = θ(1/(2n)) − θ(0)
/// and φ⁰_j = θ((2j−1)/(2n)) − θ((2j−3)/(2n)). Corrections c_j = φ_j − φ⁰_j minimise
/// G = ½ Σ_i |p_i − x(i/n)|² (Eq 30). Each iteration linearises p_i in the link angles
/// (∂p_i/∂Φ_j = ℓ(−sin Φ_j, cos Φ_j) for j ≤ i) and solves the linear least-squares problem exactly in O(n) by a
/// backward Riccati sweep over the chain (the problem is a discrete-time LQ problem with 2-D state
/// d_i = Σ_{j≤i} ∂p_i/∂Φ_j ΔΦ_j), with step halving if G would increase; iterated until max |ΔΦ| < tolerance.
#[derive(Debug, Clone)]
pub struct ChainFit {
    n: usize,
    targets: Vec<Vector2<f64>>,
    link_angles: Vec<f64>,
    trial: Vec<f64>,
    step: Vec<f64>,
    joint_angles: Vec<f64>,
    initial: Vec<f64>,
    joints: Vec<Vector2<f64>>,
    gain: Vec<Vector2<f64>>,
    offset: Vec<f64>,
    base: Vector2<f64>,
    base_angle: f64,
}

impl ChainFit {
    /// Pre-sizes every buffer for `n` links (n ≥ 1).
    pub fn new(n: usize) -> Result<Self, FitError> {
        if n == 0 {
            return Err(FitError::NoLinks { n });
        }
        Ok(Self {
            n,
            targets: vec![Vector2::zeros(); n],
            link_angles: vec![0.0; n],
            trial: vec![0.0; n],
            step: vec![0.0; n],
            joint_angles: vec![0.0; n],
            initial: vec![0.0; n],
            joints: vec![Vector2::zeros(); n],
            gain: vec![Vector2::zeros(); n],
            offset: vec![0.0; n],
            base: Vector2::zeros(),
            base_angle: 0.0,
        })
    }

    /// Number of links n.
    pub fn links(&self) -> usize {
        self.n
    }

    /// Fitted joint angles φ_j, j = 1..n (radians, CCW; φ_1 relative to the base angle θ(0)), Eq 28-29.
    pub fn joint_angles(&self) -> &[f64] {
        &self.joint_angles
    }

    /// Initial joint angles φ⁰_j from the curve's angle differences (Eq 29 with c = 0), radians.
    pub fn initial_joint_angles(&self) -> &[f64] {
        &self.initial
    }

    /// Absolute link angles Φ_j = θ(0) + Σ_{k≤j} φ_k (radians CCW from +x in the planar base frame).
    pub fn link_angles(&self) -> &[f64] {
        &self.link_angles
    }

    /// Joint (link-end) positions p_i, i = 1..n, in the planar base frame (Eq 26-27), after the fit.
    pub fn joints(&self) -> &[Vector2<f64>] {
        &self.joints
    }

    /// The curve points x(i/n), i = 1..n, the joints were fitted to.
    pub fn targets(&self) -> &[Vector2<f64>] {
        &self.targets
    }

    /// p_i from link angles (Eq 26-27) into `joints`; returns G = ½ Σ |p_i − x_i|².
    fn chain_points(
        base: Vector2<f64>,
        ell: f64,
        phi: &[f64],
        targets: &[Vector2<f64>],
        joints: &mut [Vector2<f64>],
    ) -> f64 {
        let mut p = base;
        let mut g = 0.0;
        for ((a, x), out) in phi.iter().zip(targets).zip(joints.iter_mut()) {
            p += ell * Vector2::new(a.cos(), a.sin());
            *out = p;
            g += 0.5 * (p - x).norm_squared();
        }
        g
    }

    /// Fits the chain to `curve` (see the type's docs; paper 001 Eq 26-30) and reports the fit error.
    ///
    /// `curve(s)` returns (x(s), θ(s)) in the planar base frame; it is called 2n + 1 times. No allocation.
    pub fn fit<C>(
        &mut self,
        curve: C,
        options: &ChainFitOptions,
    ) -> Result<ChainFitReport, FitError>
    where
        C: Fn(f64) -> (Vector2<f64>, f64),
    {
        let n = self.n;
        let nf = n as f64;
        let ell = options.link_length.unwrap_or(1.0 / nf);
        if !(ell.is_finite() && ell > 0.0) {
            return Err(FitError::BadLinkLength { link_length: ell });
        }
        let eval = |s: f64| -> Result<(Vector2<f64>, f64), FitError> {
            let (x, th) = curve(s);
            if x.iter().all(|v| v.is_finite()) && th.is_finite() {
                Ok((x, th))
            } else {
                Err(FitError::NonFiniteCurve { s })
            }
        };
        let (base, base_angle) = eval(0.0)?;
        self.base = base;
        self.base_angle = base_angle;
        let mut prev = base_angle;
        for j in 0..n {
            let (x, _) = eval((j + 1) as f64 / nf)?;
            self.targets[j] = x;
            let (_, th) = eval((2 * j + 1) as f64 / (2.0 * nf))?;
            self.link_angles[j] = th;
            self.initial[j] = th - prev;
            prev = th;
        }
        let mut g = Self::chain_points(
            base,
            ell,
            &self.link_angles,
            &self.targets,
            &mut self.joints,
        );
        let initial_max_error = self.max_error();
        let mut iterations = 0;
        let mut converged = false;
        while iterations < options.max_iterations {
            self.gauss_newton_step(ell);
            let max_step = self.step.iter().fold(0.0f64, |m, d| m.max(d.abs()));
            if max_step < options.tolerance {
                converged = true;
                break;
            }
            iterations += 1;
            // step halving: accept the first trial that does not increase G
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..40 {
                for j in 0..n {
                    self.trial[j] = self.link_angles[j] + alpha * self.step[j];
                }
                let gt =
                    Self::chain_points(base, ell, &self.trial, &self.targets, &mut self.joints);
                if gt <= g {
                    g = gt;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                // no descent possible at machine precision: stationary
                Self::chain_points(
                    base,
                    ell,
                    &self.link_angles,
                    &self.targets,
                    &mut self.joints,
                );
                converged = true;
                break;
            }
            std::mem::swap(&mut self.link_angles, &mut self.trial);
            if alpha * max_step < options.tolerance {
                converged = true;
                break;
            }
        }
        let mut prev = base_angle;
        let mut max_correction = 0.0f64;
        for j in 0..n {
            self.joint_angles[j] = self.link_angles[j] - prev;
            prev = self.link_angles[j];
            max_correction = max_correction.max((self.joint_angles[j] - self.initial[j]).abs());
        }
        let sum2: f64 = self
            .joints
            .iter()
            .zip(&self.targets)
            .map(|(p, x)| (p - x).norm_squared())
            .sum();
        Ok(ChainFitReport {
            iterations,
            converged,
            max_error: self.max_error(),
            rms_error: (sum2 / nf).sqrt(),
            initial_max_error,
            max_correction,
        })
    }

    fn max_error(&self) -> f64 {
        self.joints
            .iter()
            .zip(&self.targets)
            .fold(0.0f64, |m, (p, x)| m.max((p - x).norm()))
    }

    /// One linearised least-squares step ΔΦ (into `self.step`) at the current link angles and joints:
    /// minimise Σ_i |r_i + d_i|², d_i = d_{i−1} + u_i ΔΦ_i, u_i = ℓ(−sin Φ_i, cos Φ_i), r_i = p_i − x_i,
    /// by a backward Riccati sweep (value function dᵀP d + 2qᵀd) and a forward pass.
    fn gauss_newton_step(&mut self, ell: f64) {
        let n = self.n;
        let mut p = Matrix2::<f64>::zeros();
        let mut q = Vector2::<f64>::zeros();
        for i in (0..n).rev() {
            let a = self.link_angles[i];
            let u = ell * Vector2::new(-a.sin(), a.cos());
            let r = self.joints[i] - self.targets[i];
            let m = Matrix2::identity() + p;
            let mv = r + q;
            let mu = m * u;
            let den = u.dot(&mu);
            let um = u.dot(&mv);
            self.gain[i] = mu / den;
            self.offset[i] = um / den;
            p = m - mu * mu.transpose() / den;
            q = mv - mu * (um / den);
        }
        let mut d = Vector2::<f64>::zeros();
        for i in 0..n {
            let a = self.link_angles[i];
            let u = ell * Vector2::new(-a.sin(), a.cos());
            let delta = -(self.gain[i].dot(&d) + self.offset[i]);
            self.step[i] = delta;
            d += u * delta;
        }
    }
}
