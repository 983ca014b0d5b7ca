//! Fitting real modules to a backbone curve (paper 000 §2.3.2, paper 001 Eq 26-30) and tunnel slithering
//! (paper 001 §3-4), checked against closed forms, independent computations and finite differences.
//!
//! `CONTINUUM_WRITE_PLOTS=1 cargo test --release --test backbone_fit_tunnel paper_figure` also writes the paper's
//! slithering figure data to `$CARGO_TARGET_DIR/plots/tunnel.json` (default `target/plots/`), which
//! `launch_scripts/plot_tunnel.py` turns into a PNG.

use continuum_control::model::backbone::fit::{
    truss_forward, truss_leg_lengths, truss_leg_lengths_parallel, truss_module_legs,
    truss_module_top_frame, ChainFit, ChainFitOptions, FitError,
};
use continuum_control::model::backbone::tunnel::{
    exterior_amplitude, Tunnel, TunnelConfig, TunnelError, TunnelShape,
};
use continuum_control::model::pool::WorkerPool;
use continuum_control::model::special::j0;
use nalgebra::{Isometry2, Vector2, Vector3};
use proptest::prelude::*;
use std::f64::consts::PI;

const H: f64 = 0.4;
const L: f64 = 0.2;
const FIGURE_S1: [f64; 6] = [1.00, 0.94, 0.83, 0.68, 0.54, 0.44];

fn paper_tunnel() -> Tunnel {
    Tunnel::new(&TunnelConfig::paper_example(H, L)).unwrap()
}

/// Inextensible arc θ = κs (closed form), point and angle at s.
fn arc(kappa: f64) -> impl Fn(f64) -> (Vector2<f64>, f64) {
    move |s: f64| {
        let t = kappa * s;
        (Vector2::new(t.sin() / kappa, (1.0 - t.cos()) / kappa), t)
    }
}

fn frames_of<C: Fn(f64) -> (Vector2<f64>, f64)>(curve: C, n: usize) -> Vec<Isometry2<f64>> {
    (0..=n)
        .map(|i| {
            let (x, th) = curve(i as f64 / n as f64);
            Isometry2::new(x, th)
        })
        .collect()
}

fn frame_distance(a: &Isometry2<f64>, b: &Isometry2<f64>) -> f64 {
    (a.translation.vector - b.translation.vector)
        .norm()
        .max(a.rotation.angle_to(&b.rotation).abs())
}

// ---------------------------------------------------------------- §2 truss

#[test]
fn truss_legs_of_a_straight_module() {
    let (ell, w) = (0.1, 0.05);
    let h0 = Isometry2::new(Vector2::new(0.3, 0.0), 0.0);
    let h1 = Isometry2::new(Vector2::new(0.3 + ell, 0.0), 0.0);
    let l = truss_module_legs(&h0, &h1, w);
    assert!(
        (l - Vector3::new(ell, ell, (ell * ell + w * w).sqrt())).norm() < 1e-15,
        "{l}"
    );
}

#[test]
fn truss_legs_of_an_arc_match_the_closed_form() {
    // Arc of curvature κ: vertices A lie on the circle of radius R − w/2 about the centre (0, R), B on R + w/2;
    // each module subtends κ/n: chords 2ρ sin(κ/2n), diagonal by the law of cosines.
    let (kappa, n, w) = (2.5, 12, 0.06);
    let frames = frames_of(arc(kappa), n);
    let mut legs = vec![0.0; 3 * n];
    truss_leg_lengths(&frames, w, &mut legs).unwrap();
    let r = 1.0 / kappa;
    let (ra, rb, dphi) = (r - w / 2.0, r + w / 2.0, kappa / n as f64);
    let expect = [
        2.0 * ra * (dphi / 2.0).sin(),
        2.0 * rb * (dphi / 2.0).sin(),
        (ra * ra + rb * rb - 2.0 * ra * rb * dphi.cos()).sqrt(),
    ];
    let mut worst = 0.0f64;
    for i in 0..n {
        for k in 0..3 {
            worst = worst.max((legs[3 * i + k] - expect[k]).abs());
        }
    }
    println!("truss legs vs arc closed form: max |Δl| = {worst:.2e}");
    assert!(worst < 1e-14);
}

#[test]
fn truss_parallel_is_bitwise_identical_to_serial() {
    let n = 10_007;
    let shape_tunnel = paper_tunnel();
    let shape = shape_tunnel.shape(0.68).unwrap();
    // cheap but non-trivial frames: the tunnel backbone at n + 1 points (quadrature on the exterior)
    let frames = frames_of(|s| shape.pose(s), n);
    let w = 0.03;
    let mut serial = vec![0.0; 3 * n];
    truss_leg_lengths(&frames, w, &mut serial).unwrap();
    for workers in [1, 2, 6, 15] {
        let pool = WorkerPool::new(workers);
        let threads = pool.threads();
        let mut par = vec![f64::NAN; 3 * n];
        truss_leg_lengths_parallel(&frames, w, &mut par, &pool).unwrap();
        assert!(
            serial
                .iter()
                .zip(&par)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "threads = {threads}"
        );
    }
}

#[test]
fn parallel_module_frames_are_bitwise_the_cumulative_serial_ones() {
    use continuum_control::model::backbone::bessel::Bessel;
    use continuum_control::model::backbone::fit::module_frames_parallel;
    use continuum_control::model::backbone::{Frame2, PlanarBackbone, Vec2};
    let b = Bessel::new();
    let a = nalgebra::Vector2::new(0.9, 0.4);
    for n in [1usize, 7, 1000] {
        let mut serial = vec![Frame2::default(); n + 1];
        b.module_frames(&a, &mut serial).unwrap();
        for workers in [1, 3] {
            let pool = WorkerPool::new(workers);
            let mut par = vec![Frame2::default(); n + 1];
            let mut seg = vec![Vec2::zeros(); n];
            module_frames_parallel(&b, &a, &mut par, &mut seg, &pool).unwrap();
            assert_eq!(serial, par, "n = {n}, {} threads", pool.threads());
        }
    }
}

#[test]
fn truss_round_trip_frames_legs_frames() {
    let tunnel = paper_tunnel();
    let mut worst = 0.0f64;
    for &s1 in &FIGURE_S1 {
        let shape = tunnel.shape(s1).unwrap();
        let n = 40;
        let frames = frames_of(|s| shape.pose(s), n);
        let w = 0.02;
        let mut legs = vec![0.0; 3 * n];
        truss_leg_lengths(&frames, w, &mut legs).unwrap();
        let mut back = vec![Isometry2::identity(); n + 1];
        truss_forward(&frames[0], &legs, w, &mut back).unwrap();
        for (a, b) in frames.iter().zip(&back) {
            worst = worst.max(frame_distance(a, b));
        }
    }
    println!(
        "truss FK(IK(frames)) over the figure's tunnel shapes, 40 modules: max error {worst:.2e}"
    );
    assert!(worst < 1e-12);
}

#[test]
fn truss_refuses_unreachable_legs_and_bad_inputs() {
    let h0 = Isometry2::identity();
    let err = truss_module_top_frame(&h0, &Vector3::new(0.1, 0.1, 0.5), 0.05, 3).unwrap_err();
    assert!(
        matches!(err, FitError::UnreachableLegs { module: 3, .. }),
        "{err}"
    );
    println!("{err}");
    let err = truss_module_top_frame(&h0, &Vector3::new(0.1, 0.5, 0.1), 0.05, 1).unwrap_err();
    assert!(matches!(err, FitError::UnreachableLegs { .. }), "{err}");
    let frames = [Isometry2::identity(); 3];
    assert_eq!(
        truss_leg_lengths(&frames, 0.0, &mut [0.0; 6]),
        Err(FitError::BadWidth { w: 0.0 })
    );
    assert!(matches!(
        truss_leg_lengths(&frames, 0.1, &mut [0.0; 5]),
        Err(FitError::BufferSize {
            got: 5,
            expected: 6,
            ..
        })
    ));
}

proptest! {
    /// One module: FK(IK(h0, h1)) = h1 for random base frames and random, physically sensible relative poses.
    #[test]
    fn truss_module_round_trip(
        x in -2.0..2.0f64, y in -2.0..2.0f64, th in -7.0..7.0f64,
        ell in 0.02..0.2f64, bend in -0.8..0.8f64, lateral in -0.3..0.3f64, w in 0.02..0.1f64,
    ) {
        // a real module: bending radius ell/|bend| larger than the face width (else the faces' vertices cross)
        prop_assume!(bend.abs() * w < ell);
        let h0 = Isometry2::new(Vector2::new(x, y), th);
        let rel = Isometry2::new(Vector2::new(ell, lateral * ell), bend);
        let h1 = h0 * rel;
        let legs = truss_module_legs(&h0, &h1, w);
        let back = truss_module_top_frame(&h0, &legs, w, 1).unwrap();
        prop_assert!(frame_distance(&h1, &back) < 1e-12, "{h1} vs {back}");
    }
}

// ---------------------------------------------------------------- §2 revolute chain

#[test]
fn chain_on_arc_with_chord_links_is_exact() {
    for &(kappa, n) in &[(2.0, 8usize), (5.0, 3), (-3.0, 25), (0.5, 1)] {
        let chord = 2.0 * (kappa / (2.0 * n as f64)).sin() / kappa;
        let mut fit = ChainFit::new(n).unwrap();
        let opts = ChainFitOptions {
            link_length: Some(chord),
            ..Default::default()
        };
        let rep = fit.fit(arc(kappa), &opts).unwrap();
        println!("arc κ = {kappa}, n = {n}, chord links: {rep:?}");
        assert!(rep.converged && rep.max_error < 1e-14, "{rep:?}");
        let phi = fit.joint_angles();
        assert!((phi[0] - kappa / (2.0 * n as f64)).abs() < 1e-13);
        for p in &phi[1..] {
            assert!((p - kappa / n as f64).abs() < 1e-13, "{p}");
        }
    }
}

/// Joints recomputed independently from the joint angles (paper 001 Eq 26-28).
fn joints_from_angles(
    base: Vector2<f64>,
    base_angle: f64,
    phi: &[f64],
    ell: f64,
) -> Vec<Vector2<f64>> {
    let mut cum = base_angle;
    let mut p = base;
    phi.iter()
        .map(|a| {
            cum += a;
            p += ell * Vector2::new(cum.cos(), cum.sin());
            p
        })
        .collect()
}

/// Distance from p to the curve near s0 (golden-section search of |p − x(s)| on [s0 − δ, s0 + δ] ∩ [0, 1]).
fn distance_to_curve(shape: &TunnelShape<'_>, p: Vector2<f64>, s0: f64, delta: f64) -> f64 {
    let f = |s: f64| (shape.point(s) - p).norm();
    let (mut a, mut b) = ((s0 - delta).max(0.0), (s0 + delta).min(1.0));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..100 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if f(c) < f(d) {
            b = d;
        } else {
            a = c;
        }
    }
    f(0.5 * (a + b))
}

#[test]
fn chain_joints_lie_on_the_curve() {
    let tunnel = paper_tunnel();
    for &s1 in &FIGURE_S1 {
        let shape = tunnel.shape(s1).unwrap();
        let n = 100;
        let mut fit = ChainFit::new(n).unwrap();
        let rep = fit
            .fit(|s| shape.pose(s), &ChainFitOptions::default())
            .unwrap();
        assert!(rep.converged, "{rep:?}");
        assert!(rep.max_error <= rep.initial_max_error);
        let joints = joints_from_angles(Vector2::zeros(), 0.0, fit.joint_angles(), 1.0 / n as f64);
        let mut worst_curve = 0.0f64;
        for (i, p) in joints.iter().enumerate() {
            let s = (i + 1) as f64 / n as f64;
            let d_corr = (p - shape.point(s)).norm();
            assert!(
                d_corr <= rep.max_error + 1e-15,
                "joint {i}: {d_corr} > {}",
                rep.max_error
            );
            let d_curve = distance_to_curve(&shape, *p, s, 2.0 / n as f64);
            worst_curve = worst_curve.max(d_curve);
        }
        println!(
            "s1 = {s1}: n = {n}, {} iterations, max |p_i − x(i/n)| = {:.3e} (initial {:.3e}), rms {:.3e}, \
             max distance to curve {worst_curve:.3e}, max correction {:.2e} rad",
            rep.iterations, rep.max_error, rep.initial_max_error, rep.rms_error, rep.max_correction
        );
        assert!(worst_curve <= rep.max_error + 1e-15);
        assert!(rep.max_error < 2e-4, "{rep:?}");
    }
}

#[test]
fn chain_fit_error_shrinks_as_one_over_n_squared() {
    let tunnel = paper_tunnel();
    let shape = tunnel.shape(0.68).unwrap();
    let arc25 = arc(2.5);
    type Curve<'a> = Box<dyn Fn(f64) -> (Vector2<f64>, f64) + 'a>;
    let curves: [(&str, Curve); 2] = [
        ("tunnel s1 = 0.68", Box::new(|s| shape.pose(s))),
        ("arc κ = 2.5, unit length", Box::new(arc25)),
    ];
    for (name, curve) in curves.iter() {
        let mut prev: Option<(f64, f64)> = None;
        for n in [10usize, 20, 40, 80, 160, 320, 640] {
            let mut fit = ChainFit::new(n).unwrap();
            let rep = fit.fit(curve, &ChainFitOptions::default()).unwrap();
            assert!(rep.converged, "{rep:?}");
            let rates = prev.map(|(m, r)| ((m / rep.max_error).log2(), (r / rep.rms_error).log2()));
            println!(
                "{name}: n = {n:4}: max {:.4e}, rms {:.4e}, iterations {}, rate (max, rms) {:?}",
                rep.max_error, rep.rms_error, rep.iterations, rates
            );
            if let Some((rmax, rrms)) = rates {
                if n >= 40 {
                    assert!(
                        (1.8..2.2).contains(&rmax),
                        "{name}: max-error rate {rmax} at n = {n}"
                    );
                    assert!(
                        (1.8..2.2).contains(&rrms),
                        "{name}: rms-error rate {rrms} at n = {n}"
                    );
                }
            }
            prev = Some((rep.max_error, rep.rms_error));
        }
    }
}

#[test]
fn chain_refuses_bad_inputs() {
    assert_eq!(ChainFit::new(0).unwrap_err(), FitError::NoLinks { n: 0 });
    let mut fit = ChainFit::new(4).unwrap();
    let opts = ChainFitOptions {
        link_length: Some(-1.0),
        ..Default::default()
    };
    assert!(matches!(
        fit.fit(arc(1.0), &opts),
        Err(FitError::BadLinkLength { .. })
    ));
    let nan = |s: f64| (Vector2::new(s, f64::NAN), 0.0);
    assert!(matches!(
        fit.fit(nan, &ChainFitOptions::default()),
        Err(FitError::NonFiniteCurve { .. })
    ));
}

// ---------------------------------------------------------------- §3 tunnel

#[test]
fn entrance_point_stays_fixed_as_s1_varies() {
    let tunnel = paper_tunnel();
    let mut worst = 0.0f64;
    for k in 0..=600 {
        let s1 = 0.401 + 0.599 * k as f64 / 600.0;
        let shape = tunnel.shape(s1).unwrap();
        let (x, th) = shape.pose(s1);
        worst = worst.max((x - Vector2::new(H, 0.0)).norm());
        assert!(th.abs() < 1e-12);
        // the closed form of Eq 20: x2(s1) = s1·J0(a s1/2π)
        assert!((s1 * j0(shape.a() * s1 / (2.0 * PI)) - H).abs() < 1e-14);
    }
    println!("entrance point x(s1) over s1 ∈ [0.401, 1]: max |x(s1) − (h, 0)| = {worst:.2e}");
    assert!(worst < 1e-9);
}

/// Independent integration of Eq 25's θ(s) by composite 3-point Gauss–Legendre with breakpoints at the windows.
fn integrate_theta(shape: &TunnelShape<'_>, s: f64) -> Vector2<f64> {
    let s1 = shape.s1();
    let mut breaks = vec![0.0];
    for b in [s1, s1 + L, s1 + 2.0 * L, s1 + 3.0 * L] {
        if b < s {
            breaks.push(b);
        }
    }
    breaks.push(s);
    let (xg, wg) = (
        [-(0.6f64).sqrt(), 0.0, (0.6f64).sqrt()],
        [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0],
    );
    let mut acc = Vector2::zeros();
    for w in breaks.windows(2) {
        let m = 400;
        let dw = (w[1] - w[0]) / m as f64;
        for k in 0..m {
            let mid = w[0] + (k as f64 + 0.5) * dw;
            for (x, wt) in xg.iter().zip(&wg) {
                let th = shape.theta(mid + 0.5 * dw * x);
                acc += 0.5 * dw * wt * Vector2::new(th.cos(), th.sin());
            }
        }
    }
    acc
}

#[test]
fn interior_points_lie_on_the_tunnel_centre_line() {
    // Geometry of the paper's example in our frame, by hand: entrance (h, 0) heading +x; semicircles of radius
    // r = L/π turning right (κ = −π/L), left, right ⇒ centres (h, −r), (h, −3r), (h, −5r).
    let tunnel = paper_tunnel();
    let r = L / PI;
    let centres = [-r, -3.0 * r, -5.0 * r].map(|cy| Vector2::new(H, cy));
    let (mut worst, mut worst_q) = (0.0f64, 0.0f64);
    for &s1 in &FIGURE_S1 {
        let shape = tunnel.shape(s1).unwrap();
        for j in 1..=200 {
            let s = s1 + (1.0 - s1) * j as f64 / 200.0;
            let k = (((s - s1) / L).ceil() as usize).clamp(1, 3) - 1;
            let x = shape.point(s);
            worst = worst.max(((x - centres[k]).norm() - r).abs());
            // the half-plane of each semicircle: x ≥ h for the 1st and 3rd (turning right from +x), x ≤ h for the 2nd
            let side = if k == 1 { H - x.x } else { x.x - H };
            assert!(side > -1e-12, "s = {s}: {x}");
            if j % 20 == 0 {
                worst_q = worst_q.max((integrate_theta(&shape, s) - x).norm());
            }
        }
    }
    println!(
        "interior points: max ||x − c_k| − r| = {worst:.2e}; points vs independent quadrature of Eq 25: {worst_q:.2e}"
    );
    assert!(worst < 1e-9);
    assert!(worst_q < 1e-9);
}

#[test]
fn exterior_segment_is_the_quadrature_of_eq_25_and_ends_along_the_axis() {
    let tunnel = paper_tunnel();
    for &s1 in &FIGURE_S1 {
        let shape = tunnel.shape(s1).unwrap();
        let mut worst = 0.0f64;
        for j in 0..=20 {
            let s = s1 * j as f64 / 20.0;
            worst = worst.max((integrate_theta(&shape, s) - shape.point(s)).norm());
        }
        assert!(worst < 1e-12, "s1 = {s1}: {worst}");
        // end tangent from the points (one-sided, 4th order) along +x
        let d = 2e-4;
        let p = |k: f64| shape.point(s1 - k * d);
        let t = (25.0 * p(0.0) - 48.0 * p(1.0) + 36.0 * p(2.0) - 16.0 * p(3.0) + 3.0 * p(4.0))
            / (12.0 * d);
        assert!(
            (t - Vector2::new(1.0, 0.0)).norm() < 1e-9,
            "s1 = {s1}: tangent {t}"
        );
        assert!(shape.theta(s1).abs() < 1e-12);
        // base: at the origin heading +x with curvature a
        assert!(shape.point(0.0).norm() == 0.0 && shape.theta(0.0) == 0.0);
    }
}

#[test]
fn amplitude_derivative_matches_finite_differences() {
    let tunnel = paper_tunnel();
    for &s1 in &[0.45, 0.6, 0.83, 0.99] {
        let sh = tunnel.shape(s1).unwrap();
        let d = 1e-5;
        let b = |s: f64| exterior_amplitude(H, s).unwrap();
        let a = |s: f64| tunnel.shape(s).unwrap().a();
        let fd_b = (b(s1 + d) - b(s1 - d)) / (2.0 * d);
        let fd_a = (a(s1 + d) - a(s1 - d)) / (2.0 * d);
        assert!(
            (fd_b - sh.db_ds1()).abs() < 1e-7 * sh.db_ds1().abs().max(1.0),
            "{fd_b} vs {}",
            sh.db_ds1()
        );
        assert!(
            (fd_a - sh.da_ds1()).abs() < 1e-7 * sh.da_ds1().abs().max(1.0),
            "{fd_a} vs {}",
            sh.da_ds1()
        );
    }
}

#[test]
fn backbone_velocity_matches_finite_differences_in_time() {
    let tunnel = paper_tunnel();
    let times = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
    let sched = tunnel.schedule(&times, &FIGURE_S1).unwrap();
    let x_at = |s: f64, t: f64| tunnel.shape(sched.eval(t).s1).unwrap().point(s);
    let dt = 1e-3;
    let (mut worst, mut scale) = (0.0f64, 0.0f64);
    let mut checked = 0;
    for &t in &[0.3, 0.5, 1.37, 2.5, 3.81, 4.6] {
        let st = sched.eval(t);
        let shape = tunnel.shape(st.s1).unwrap();
        // ṡ1, s̈1 against finite differences of the schedule
        let fd1 = (sched.eval(t + dt).s1 - sched.eval(t - dt).s1) / (2.0 * dt);
        let fd2 = (sched.eval(t + dt).s1 - 2.0 * st.s1 + sched.eval(t - dt).s1) / (dt * dt);
        assert!((fd1 - st.s1_dot).abs() < 1e-5 && (fd2 - st.s1_ddot).abs() < 1e-4);
        for j in 0..=50 {
            let s = j as f64 / 50.0;
            if (s - st.s1).abs() < 0.02 {
                continue; // the window boundary: x(s, t) is C¹ but not C² in t there
            }
            let v = shape.velocity(s, st.s1_dot);
            let fd = (-x_at(s, t + 2.0 * dt) + 8.0 * x_at(s, t + dt) - 8.0 * x_at(s, t - dt)
                + x_at(s, t - 2.0 * dt))
                / (12.0 * dt);
            worst = worst.max((v - fd).norm());
            scale = scale.max(v.norm());
            checked += 1;
        }
        // Eq 14 at s = s1: the entrance is fixed, so ∂x/∂t(s1) = −ṡ1·(1, 0) — the exterior quadrature must agree
        let v1 = shape.velocity(st.s1, st.s1_dot);
        assert!(
            (v1 + st.s1_dot * Vector2::new(1.0, 0.0)).norm() < 1e-12,
            "{v1}"
        );
    }
    println!("velocity (Eq 14) vs 4th-order FD in time over {checked} points: max |Δv| = {worst:.2e} (max |v| = {scale:.2})");
    assert!(worst < 1e-8);
}

#[test]
fn infeasible_requests_are_refused_with_h_and_s1() {
    let tunnel = paper_tunnel();
    let err = tunnel.shape(0.38).unwrap_err();
    assert_eq!(err, TunnelError::Infeasible { h: 0.4, s1: 0.38 });
    let msg = err.to_string();
    println!("{msg}");
    assert!(
        msg.contains("h = 0.4") && msg.contains("s1 = 0.38"),
        "{msg}"
    );
    assert!(matches!(
        tunnel.shape(0.4),
        Err(TunnelError::Infeasible { .. })
    ));
    assert_eq!(
        exterior_amplitude(0.0, 0.5),
        Err(TunnelError::Infeasible { h: 0.0, s1: 0.5 })
    );
    assert!(matches!(
        exterior_amplitude(-0.1, 0.5),
        Err(TunnelError::Infeasible { .. })
    ));
    assert!(matches!(
        tunnel.shape(1.2),
        Err(TunnelError::S1OutOfRange { .. })
    ));
    assert!(matches!(
        tunnel.shape(f64::NAN),
        Err(TunnelError::S1OutOfRange { .. })
    ));
    assert!(matches!(
        Tunnel::new(&TunnelConfig::paper_example(0.0, L)),
        Err(TunnelError::BadEntrance { .. })
    ));
    assert!(matches!(
        Tunnel::new(&TunnelConfig::paper_example(H, 0.0)),
        Err(TunnelError::BadSegment { index: 0, .. })
    ));
    assert!(matches!(
        tunnel.schedule(&[0.0, 1.0], &[1.0, 0.3]),
        Err(TunnelError::Infeasible { .. })
    ));
    assert!(matches!(
        tunnel.schedule(&[0.0, 0.0], &[1.0, 0.5]),
        Err(TunnelError::BadSchedule { index: 1, .. })
    ));
}

#[test]
fn paper_figure() {
    let tunnel = paper_tunnel();
    let fig = tunnel.figure(&FIGURE_S1, 201).unwrap();
    for c in &fig.curves {
        println!(
            "s1 = {:.2}: a = {:.6}, J0⁻¹(h/s1) = {:.6}",
            c.s1,
            c.a,
            c.a * c.s1 / (2.0 * PI)
        );
        assert_eq!(c.points[0], [0.0, 0.0]);
        let tip = c.points.last().unwrap();
        assert!(tip.iter().all(|v| v.is_finite()));
    }
    // s1 = 1: the whole backbone is exterior and ends at the entrance
    let end = fig.curves[0].points.last().unwrap();
    assert!((end[0] - H).abs() < 1e-9 && end[1].abs() < 1e-9);
    if std::env::var_os("CONTINUUM_WRITE_PLOTS").is_some() {
        let target = std::env::var("CARGO_TARGET_DIR")
            .unwrap_or_else(|_| concat!(env!("CARGO_MANIFEST_DIR"), "/target").to_string());
        let dir = std::path::Path::new(&target).join("plots");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("tunnel.json");
        std::fs::write(&path, serde_json::to_string(&fig).unwrap()).unwrap();
        println!("wrote {}", path.display());
    }
}

#[test]
fn general_tunnel_from_yaml_config() {
    // straight 0.1, quarter circle of radius 0.1 turning left (κ = +10, length π/20), straight 0.1
    let yaml = "h: 0.5\nsegments:\n  - {length: 0.1, curvature: 0.0}\n  - {length: 0.15707963267948966, curvature: 10.0}\n  - {length: 0.1, curvature: 0.0}\n";
    let cfg: TunnelConfig = yaml_serde::from_str(yaml).unwrap();
    let tunnel = Tunnel::new(&cfg).unwrap();
    let by_hand = [
        (0.05, Vector2::new(0.55, 0.0), 0.0),
        (0.1, Vector2::new(0.6, 0.0), 0.0),
        (0.1 + PI / 20.0, Vector2::new(0.7, 0.1), PI / 2.0),
        (0.2 + PI / 20.0, Vector2::new(0.7, 0.2), PI / 2.0),
        (0.3 + PI / 20.0, Vector2::new(0.7, 0.3), PI / 2.0), // straight continuation
    ];
    for (u, p, psi) in by_hand {
        let (x, a) = tunnel.centre_line(u);
        assert!(
            (x - p).norm() < 1e-15 && (a - psi).abs() < 1e-15,
            "u = {u}: {x} {a}"
        );
    }
    // a point of the quarter circle: distance 0.1 from its centre (0.6, 0.1)
    let (x, _) = tunnel.centre_line(0.1 + 0.05);
    assert!(((x - Vector2::new(0.6, 0.1)).norm() - 0.1).abs() < 1e-15);
    // the backbone through it: entrance fixed, interior point on the quarter circle, velocity slides along
    let shape = tunnel.shape(0.75).unwrap();
    assert!((shape.point(0.75) - Vector2::new(0.5, 0.0)).norm() < 1e-14);
    let x = shape.point(0.75 + 0.15);
    assert!(((x - Vector2::new(0.6, 0.1)).norm() - 0.1).abs() < 1e-15);
    let v = shape.velocity(0.75 + 0.1 + PI / 20.0 + 0.01, -0.2);
    assert!((v - Vector2::new(0.0, 0.2)).norm() < 1e-15, "{v}");
}
