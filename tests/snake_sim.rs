//! Physics of the truss-snake fake hardware (`sim::snake`): statics against a hand-written equilibrium of every
//! distal part (paper 000 Eq 31), momentum and energy conservation, a single plate against Newton–Euler in closed
//! form, the force lag against 1 − e^(−t/τ), the end stops, and the integrator's order by step halving.
//! Expected values are written here from the physics (geometry of DESIGN.md, by hand), never taken from the plant.

use continuum_control::model::backbone::arc::Arc;
use continuum_control::model::backbone::fit::truss_leg_lengths;
use continuum_control::model::backbone::{Frame2, PlanarBackbone};
use continuum_control::model::range::RangeError;
use continuum_control::sim::snake::{Pose, SnakeError, SnakePlant, SnakePlantConfig};
use nalgebra::{Isometry2, Matrix3, Vector2, Vector3};

type V2 = Vector2<f64>;

fn quiet(cfg: SnakePlantConfig) -> SnakePlantConfig {
    SnakePlantConfig {
        length_noise: 0.0,
        rate_noise: 0.0,
        force_noise: 0.0,
        ..cfg
    }
}

/// Plate i of an arc θ(s) = a1 s, stretch a2, length L, written out by hand (paper 000 Eq 20 in our axes):
/// x(s) = L a2 (sin a1 s, 1 − cos a1 s)/a1.
fn arc_plate(l: f64, a1: f64, a2: f64, s: f64) -> (V2, f64) {
    let th = a1 * s;
    (V2::new(th.sin(), 1.0 - th.cos()) * (l * a2 / a1), th)
}

/// Vertices A = x + (w/2) n, B = x − (w/2) n, n = (−sin θ, cos θ) (DESIGN.md).
fn vertices(x: V2, th: f64, w: f64) -> (V2, V2) {
    let n = V2::new(-th.sin(), th.cos()) * (0.5 * w);
    (x + n, x - n)
}

fn sci(v: &[f64]) -> String {
    let s: Vec<String> = v.iter().map(|x| format!("{x:.3e}")).collect();
    format!("[{}]", s.join(", "))
}

fn cross(a: &V2, b: &V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Leg forces (compression positive) that hold plates 1..n of an arc at rest under gravity: for every module i,
/// the equilibrium of everything distal of cut i−1 (plates i..n): Σ f_k u_k = −Σ m g and
/// Σ (Q_k − x_i) × f_k u_k = −Σ (x_j − x_i) × m g (paper 000 Eq 31, A_i f_i = ξ_i), solved as a 3 × 3 system.
fn gravity_balancing_forces(n: usize, l: f64, w: f64, a: (f64, f64), m: f64, g: V2) -> Vec<f64> {
    let plates: Vec<(V2, f64)> = (0..=n)
        .map(|i| arc_plate(l, a.0, a.1, i as f64 / n as f64))
        .collect();
    let mut f = vec![0.0; 3 * n];
    for i in 1..=n {
        let (x0, t0) = plates[i - 1];
        let (x1, t1) = plates[i];
        let (a0, b0) = vertices(x0, t0, w);
        let (a1, b1) = vertices(x1, t1, w);
        let legs = [(a0, a1), (b0, b1), (b0, a1)];
        let mut mat = Matrix3::zeros();
        for (k, (p, q)) in legs.iter().enumerate() {
            let u = (q - p).normalize();
            mat[(0, k)] = u.x;
            mat[(1, k)] = u.y;
            mat[(2, k)] = cross(&(q - x1), &u);
        }
        let mut rhs = Vector3::zeros();
        for (xj, _) in &plates[i..] {
            let wj = g * m;
            rhs -= Vector3::new(wj.x, wj.y, cross(&(xj - x1), &wj));
        }
        let sol = mat.lu().solve(&rhs).expect("truss module is not singular");
        f[3 * (i - 1)..3 * i].copy_from_slice(sol.as_slice());
    }
    f
}

fn max_plate_drift(p: &SnakePlant, start: &[Pose]) -> f64 {
    p.plate_poses()
        .iter()
        .zip(start)
        .map(|(a, b)| (a - b).amax())
        .fold(
            0.0,
            |m: f64, x| if x.is_nan() { f64::NAN } else { m.max(x) },
        )
}

#[test]
fn initial_legs_are_the_truss_fit_of_the_arc() {
    // the plant's legs on its initial arc against model::backbone::fit (an independent computation of Eq 22-25)
    let cfg = SnakePlantConfig {
        modules: 8,
        length: 0.8,
        initial_coeffs: [1.2, 1.05],
        ..Default::default()
    };
    let p = SnakePlant::new(cfg).unwrap();
    let mut frames = vec![Frame2::default(); 9];
    Arc::new()
        .module_frames(&Vector2::new(1.2, 1.05), &mut frames)
        .unwrap();
    let iso: Vec<Isometry2<f64>> = frames
        .iter()
        .map(|f| Isometry2::new(f.position * 0.8, f.theta))
        .collect();
    let mut legs = vec![0.0; 24];
    truss_leg_lengths(&iso, cfg.width, &mut legs).unwrap();
    for (k, (a, b)) in p.leg_lengths().iter().zip(&legs).enumerate() {
        assert!((a - b).abs() < 1e-14, "leg_{} {a} vs fit {b}", k + 1);
    }
    // and the plates sit on the curve written by hand
    for (i, q) in p.plate_poses().iter().enumerate() {
        let (x, th) = arc_plate(0.8, 1.2, 1.05, i as f64 / 8.0);
        assert!((V2::new(q.x, q.y) - x).norm() < 1e-14 && (q.z - th).abs() < 1e-14);
    }
}

#[test]
fn statics_gravity_balancing_forces_hold_the_arc() {
    let (n, a) = (6usize, (0.9, 1.0));
    let g = V2::new(0.0, -9.81);
    let cfg = quiet(SnakePlantConfig {
        modules: n,
        length: 0.1 * n as f64,
        initial_coeffs: [a.0, a.1],
        ..Default::default()
    });
    let f = gravity_balancing_forces(n, cfg.length, cfg.width, a, cfg.plate_mass, g);
    let weight = cfg.plate_mass * 9.81;
    assert!(
        f.iter().any(|x| x.abs() > 10.0 * weight),
        "the test loads the truss"
    );
    // (the default step and its half: with the 20 N·s/m passive damping 0.25 ms is outside the stability bound)
    for step in [2e-4, 1e-4] {
        let mut p = SnakePlant::new(SnakePlantConfig { step, ..cfg }).unwrap();
        p.set_actuator_forces(&f).unwrap();
        // the residual: every plate's Newton–Euler acceleration with the hand-computed forces
        let mut acc = vec![Pose::zeros(); n + 1];
        p.accelerations(&mut acc).unwrap();
        let worst = acc.iter().map(|a| a.amax()).fold(0.0, f64::max);
        let start = p.plate_poses().to_vec();
        let mut drift = vec![];
        for k in 1..=2000 {
            p.step(1e-3, &f).unwrap();
            if k % 500 == 0 {
                drift.push(max_plate_drift(&p, &start));
            }
        }
        println!(
            "statics n = {n}, step {step:e} s: max |acceleration| at rest {worst:.2e} (m/s², rad/s²); max \
             plate drift at 0.5/1/1.5/2 s {} (m, rad); largest leg force {:.1} N",
            sci(&drift),
            f.iter().fold(0.0f64, |m, x| m.max(x.abs()))
        );
        assert_eq!(p.guard_trips(), 0);
        assert!(worst < 1e-9 * 9.81, "acceleration at rest {worst:e}");
        // the balanced pose is an exact equilibrium of the discrete scheme too: only the roundoff residual above
        // acts, and the leg damping turns it into a creep of ~residual/c — far below a nanometre in 2 s
        assert!(drift[3] < 1e-9, "plates drifted by {:e} in 2 s", drift[3]);
    }
}

#[test]
fn internal_forces_conserve_linear_and_angular_momentum() {
    // zero gravity, no damping, no springs: module 1's legs carry no force (zero command), so plates 1..n form an
    // isolated system whose only forces are the constant internal leg forces of modules 2..n — central forces
    // along each leg, so linear and angular momentum are conserved (angular only to the integrator's order).
    let n = 5;
    let base = quiet(SnakePlantConfig {
        modules: n,
        length: 0.5,
        gravity: [0.0, 0.0],
        leg_damping: 0.0,
        force_time_constant: 0.0,
        initial_coeffs: [0.6, 1.0],
        ..Default::default()
    });
    let mut cmd = vec![0.0; 3 * n];
    for (k, c) in cmd.iter_mut().enumerate().skip(3) {
        *c = 0.002 * ((k as f64 * 1.7).sin());
    }
    let rates: Vec<Pose> = (0..n)
        .map(|i| {
            Pose::new(
                0.01 * (i as f64).cos(),
                0.015 * (0.5 * i as f64).sin(),
                0.05,
            )
        })
        .collect();
    let mut results = vec![];
    for step in [2.5e-4, 1.25e-4] {
        let mut p = SnakePlant::new(SnakePlantConfig { step, ..base }).unwrap();
        let poses = p.plate_poses()[1..].to_vec();
        p.set_state(&poses, &rates).unwrap();
        p.set_actuator_forces(&cmd).unwrap();
        let (p0, l0) = p.momentum();
        let (mut dp, mut dl) = (0.0f64, 0.0f64);
        for _ in 0..500 {
            p.step(1e-3, &cmd).unwrap();
            assert_eq!(p.energy().stops, 0.0, "an end stop engaged: test invalid");
            let (pp, ll) = p.momentum();
            dp = dp.max((pp - p0).norm());
            dl = dl.max((ll - l0).abs());
        }
        let moved = max_plate_drift(&p, &{
            let mut s = vec![Pose::zeros()];
            s.extend(poses.iter());
            s
        });
        results.push((step, dp, dl, p0.norm(), l0.abs(), moved));
    }
    for (step, dp, dl, p0, l0, moved) in &results {
        println!(
            "momentum, step {step:e} s over 0.5 s: |ΔP| {dp:.2e} of {p0:.2e} kg·m/s, |ΔL| {dl:.2e} of {l0:.2e} \
             kg·m²/s; plates moved up to {moved:.3} m"
        );
        assert!(*moved > 1e-3, "the test moves the plates");
        assert!(
            *dp < 1e-14 * p0.max(1e-3),
            "linear momentum (a linear invariant, kept by RK4)"
        );
        assert!(*dl < 1e-9 * l0, "angular momentum");
    }
    // angular momentum is quadratic: RK4 keeps it to O(h⁴) at worst (here the error is already at roundoff)
    let ratio = results[0].2 / results[1].2;
    println!("angular momentum error ratio on halving the step: {ratio:.1}");
    assert!(ratio > 8.0 || results[0].2 < 1e-16, "ratio {ratio}");
}

#[test]
fn conservative_legs_conserve_energy_to_fourth_order() {
    // parallel springs only (no damping, no actuator force), gravity on: E = T + V_g + V_springs is conserved;
    // RK4's error over a fixed time is O(h⁴)
    let n = 6;
    let base = quiet(SnakePlantConfig {
        modules: n,
        length: 0.6,
        leg_damping: 0.0,
        leg_stiffness: 2000.0,
        force_time_constant: 0.0,
        initial_coeffs: [0.5, 1.0],
        ..Default::default()
    });
    let zero = vec![0.0; 3 * n];
    let mut errs = vec![];
    for step in [2.5e-4, 1.25e-4, 6.25e-5] {
        let mut p = SnakePlant::new(SnakePlantConfig { step, ..base }).unwrap();
        let e0 = p.energy().total();
        let (mut de, mut swing) = (0.0f64, 0.0f64);
        for _ in 0..1000 {
            p.step(1e-3, &zero).unwrap();
            let e = p.energy();
            assert_eq!(e.stops, 0.0, "an end stop engaged: test invalid");
            de = de.max((e.total() - e0).abs());
            swing = swing.max(e.kinetic);
        }
        println!(
            "energy, step {step:e} s over 1 s: max |ΔE| {de:.2e} J, kinetic energy up to {swing:.3e} J"
        );
        assert!(swing > 1e-3, "the chain swings");
        assert!(de < 1e-4 * swing, "energy error {de:e} J");
        errs.push(de);
    }
    let orders: Vec<f64> = errs.windows(2).map(|e| (e[0] / e[1]).log2()).collect();
    println!("energy error order on halving: {orders:.2?}");
    assert!(orders.iter().all(|p| *p > 3.5), "orders {orders:?}");
}

#[test]
fn single_plate_newton_euler_in_closed_form() {
    // one module, plate 1 placed off the arc by hand, given leg forces: a = ΣF/m + g, α = Σ r×F / J exactly
    let cfg = quiet(SnakePlantConfig {
        modules: 1,
        length: 0.1,
        gravity: [1.5, -9.81],
        force_time_constant: 0.0,
        // no passive damping: the ½at² check below is for the given forces alone (with the default 20 N·s/m the
        // damping force −c·l̇ of the moving legs is itself ~2 % of the acceleration after 0.1 ms)
        leg_damping: 0.0,
        ..Default::default()
    });
    let mut p = SnakePlant::new(cfg).unwrap();
    let (x1, th1) = (V2::new(0.095, 0.012), 0.15);
    p.set_state(&[Pose::new(x1.x, x1.y, th1)], &[Pose::zeros()])
        .unwrap();
    let f = [30.0, -20.0, 12.5];
    p.set_actuator_forces(&f).unwrap();
    let w = cfg.width;
    let (a0, b0) = vertices(V2::zeros(), 0.0, w);
    let (a1, b1) = vertices(x1, th1, w);
    let mut force = V2::new(1.5, -9.81) * cfg.plate_mass;
    let mut moment = 0.0;
    for ((p0, q1), fk) in [(a0, a1), (b0, b1), (b0, a1)].iter().zip(f) {
        let fv = (q1 - p0).normalize() * fk;
        force += fv;
        moment += cross(&(q1 - x1), &fv);
    }
    let expected = Pose::new(
        force.x / cfg.plate_mass,
        force.y / cfg.plate_mass,
        moment / cfg.plate_inertia,
    );
    let mut acc = vec![Pose::zeros(); 2];
    p.accelerations(&mut acc).unwrap();
    println!("single plate: a = {:?}, expected {:?}", acc[1], expected);
    assert_eq!(acc[0], Pose::zeros(), "the base does not move");
    assert!(
        (acc[1] - expected).amax() < 1e-12 * expected.amax(),
        "{:?} vs {:?}",
        acc[1],
        expected
    );
    // over a short time the plate moves by ½ a t² (the leg directions barely change)
    let t = 1e-4;
    p.step(t, &f).unwrap();
    let moved = p.plate_poses()[1] - Pose::new(x1.x, x1.y, th1);
    let err = (moved - expected * (0.5 * t * t)).amax() / (expected.amax() * 0.5 * t * t);
    println!("displacement after {t} s vs ½at²: relative error {err:.2e}");
    assert!(err < 1e-2, "{err}");
}

#[test]
fn free_plate_falls_and_spins_exactly() {
    // zero leg force, no damping: plate 1 is a free body; x(t) = x0 + v0 t + ½ g t², θ(t) = θ0 + ω t
    let cfg = quiet(SnakePlantConfig {
        modules: 1,
        length: 0.1,
        leg_damping: 0.0,
        force_time_constant: 0.0,
        ..Default::default()
    });
    let mut p = SnakePlant::new(cfg).unwrap();
    let (v0, w0) = (V2::new(0.05, 0.1), 0.4);
    p.set_state(&[Pose::new(0.1, 0.0, 0.0)], &[Pose::new(v0.x, v0.y, w0)])
        .unwrap();
    let zero = [0.0; 3];
    for _ in 0..50 {
        p.step(1e-3, &zero).unwrap();
        assert_eq!(p.energy().stops, 0.0, "hit a stop: test invalid");
    }
    let t = 0.05;
    let x = V2::new(0.1, 0.0) + v0 * t + V2::new(0.0, -9.81) * (0.5 * t * t);
    let q = p.plate_poses()[1];
    println!(
        "free fall after {t} s: plate at {q:?}, expected ({}, {}, {})",
        x.x,
        x.y,
        w0 * t
    );
    assert!((V2::new(q.x, q.y) - x).norm() < 1e-14 && (q.z - w0 * t).abs() < 1e-14);
}

#[test]
fn force_lag_is_first_order() {
    let tau = 5e-3;
    let cfg = quiet(SnakePlantConfig {
        modules: 2,
        length: 0.2,
        gravity: [0.0, 0.0],
        force_time_constant: tau,
        ..Default::default()
    });
    let mut p = SnakePlant::new(cfg).unwrap();
    let cmd = [8.0, -6.0, 4.0, 2.0, 5.0, -3.0];
    for k in 1..=20 {
        p.step(1e-3, &cmd).unwrap();
        let t = k as f64 * 1e-3;
        for (f, c) in p.actuator_forces().iter().zip(cmd) {
            let expected = c * (1.0 - (-t / tau).exp());
            assert!(
                (f - expected).abs() < 1e-12 * c.abs(),
                "t = {t}: {f} vs {expected}"
            );
        }
    }
    // saturation: a command beyond the limit settles at ±force_limit
    let mut p = SnakePlant::new(cfg).unwrap();
    let big = [5000.0, -5000.0, 0.0, 0.0, 0.0, 0.0];
    p.step(tau, &big).unwrap();
    let lim = cfg.force_limit;
    let expected = lim * (1.0 - (-1.0f64).exp());
    assert!((p.actuator_forces()[0] - expected).abs() < 1e-9 * lim);
    assert!((p.actuator_forces()[1] + expected).abs() < 1e-9 * lim);
    // a non-finite command keeps the previous one
    p.step(1e-3, &[f64::NAN, f64::INFINITY, 0.0, 0.0, 0.0, 0.0])
        .unwrap();
    let t = tau + 1e-3;
    assert!((p.actuator_forces()[0] - lim * (1.0 - (-t / tau).exp())).abs() < 1e-9 * lim);
}

#[test]
fn end_stops_hold_the_legs_inside_their_stroke() {
    // one module, no gravity: the side legs push (then pull) with f; the diagonal is passive. The plate runs into
    // the stops; at rest each side leg sits f/k_s beyond its limit (the stop spring alone balances the actuator),
    // and at no time further than the energy bound ½ k_s δ² ≤ f (2Δ + 2δ) (work of both actuators).
    for f in [50.0f64, -50.0] {
        let cfg = quiet(SnakePlantConfig {
            modules: 1,
            length: 0.1,
            gravity: [0.0, 0.0],
            force_time_constant: 0.0,
            ..Default::default()
        });
        let mut p = SnakePlant::new(cfg).unwrap();
        let (lo, hi) = p.limits(0);
        let limit = if f > 0.0 { hi } else { lo };
        let travel = (limit - p.leg_lengths()[0]).abs();
        let k = cfg.stop_stiffness;
        let bound = (2.0 * f.abs() + (4.0 * f * f + 4.0 * k * f.abs() * travel).sqrt()) / k;
        let cmd = [f, f, 0.0];
        let mut worst = 0.0f64;
        for _ in 0..3000 {
            p.step(1e-3, &cmd).unwrap();
            for j in 0..2 {
                worst = worst.max((p.leg_lengths()[j] - limit) * f.signum());
            }
        }
        let settled: Vec<f64> = (0..2)
            .map(|j| (p.leg_lengths()[j] - limit) * f.signum())
            .collect();
        println!(
            "end stop, f = {f} N: beyond the limit by at most {worst:.3e} m (energy bound {bound:.3e} m), at rest \
             {} m (f/k_s = {:.6e} m), diagonal {:.4} m within [{:.4}, {:.4}]",
            sci(&settled),
            f.abs() / k,
            p.leg_lengths()[2],
            p.limits(2).0,
            p.limits(2).1
        );
        assert!(
            worst > 0.0 && worst <= bound,
            "overshoot {worst} vs bound {bound}"
        );
        for s in settled {
            assert!(
                (s - f.abs() / k).abs() < 1e-4 * f.abs() / k,
                "rest penetration {s}"
            );
        }
        assert!(p.plate_rates()[1].amax() < 1e-3, "came to rest");
    }
}

#[test]
fn integrator_is_fourth_order_by_step_halving() {
    // a loaded, damped, lagged, gravity-driven chain on parallel springs (no stops): the state after 0.2 s at
    // steps h, h/2, h/4, h/8 — differences shrink by 2^p
    let n = 5;
    let base = quiet(SnakePlantConfig {
        modules: n,
        length: 0.5,
        leg_stiffness: 400.0,
        leg_damping: 2.0,
        initial_coeffs: [0.7, 1.0],
        ..Default::default()
    });
    let cmd: Vec<f64> = (0..3 * n).map(|k| 3.0 * (k as f64 * 0.9).cos()).collect();
    let run = |step: f64| {
        let mut p = SnakePlant::new(SnakePlantConfig { step, ..base }).unwrap();
        for _ in 0..200 {
            p.step(1e-3, &cmd).unwrap();
            assert_eq!(p.energy().stops, 0.0, "an end stop engaged: test invalid");
        }
        let mut s: Vec<f64> = p
            .plate_poses()
            .iter()
            .flat_map(|q| q.iter().copied())
            .collect();
        s.extend(p.plate_rates().iter().flat_map(|q| q.iter().copied()));
        s
    };
    let states: Vec<Vec<f64>> = [2.5e-4, 1.25e-4, 6.25e-5, 3.125e-5]
        .iter()
        .map(|&h| run(h))
        .collect();
    let diff: Vec<f64> = states
        .windows(2)
        .map(|w| {
            w[0].iter()
                .zip(&w[1])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        })
        .collect();
    let orders: Vec<f64> = diff.windows(2).map(|d| (d[0] / d[1]).log2()).collect();
    println!(
        "step halving: max state differences {}, observed orders {orders:.2?}",
        sci(&diff)
    );
    assert!(
        orders.iter().all(|p| (3.5..4.6).contains(p)),
        "orders {orders:?}"
    );
}

#[test]
fn config_errors_name_the_field_and_range() {
    let bad = SnakePlantConfig {
        plate_mass: -1.0,
        ..Default::default()
    };
    let e = SnakePlant::new(bad).unwrap_err();
    assert!(
        matches!(
            e,
            SnakeError::Range(RangeError {
                field: "plate_mass",
                ..
            })
        ),
        "{e}"
    );
    assert!(e.to_string().contains("plate_mass") && e.to_string().contains("-1"));
    let e = SnakePlant::new(SnakePlantConfig {
        step: 1e-3,
        ..Default::default()
    })
    .unwrap_err();
    assert!(matches!(e, SnakeError::UnstableStep { .. }), "{e}");
    assert!(e.to_string().contains("`step`"), "{e}");
    // a bend too sharp for the stroke
    let e = SnakePlant::new(SnakePlantConfig {
        initial_coeffs: [9.0, 1.0],
        ..Default::default()
    })
    .unwrap_err();
    assert!(
        matches!(e, SnakeError::InitialLegOutsideStroke { .. }),
        "{e}"
    );
    let mut p = SnakePlant::new(SnakePlantConfig::default()).unwrap();
    assert!(matches!(
        p.step(1e-3, &[0.0; 5]),
        Err(SnakeError::Length {
            got: 5,
            expected: 30,
            ..
        })
    ));
}

#[test]
fn noise_is_seeded_and_deterministic() {
    let cfg = SnakePlantConfig {
        modules: 3,
        length: 0.3,
        ..Default::default()
    };
    let mut a = SnakePlant::new(cfg).unwrap();
    let mut b = SnakePlant::new(cfg).unwrap();
    let cmd = [1.0; 9];
    let (mut sum, mut sum2, mut count) = (0.0, 0.0, 0);
    for _ in 0..2000 {
        a.step(1e-3, &cmd).unwrap();
        b.step(1e-3, &cmd).unwrap();
        let truth: Vec<f64> = a.leg_lengths().to_vec();
        let ma = a.measure().lengths.to_vec();
        let mb = b.measure().lengths.to_vec();
        assert_eq!(ma, mb, "same seed, same readings");
        for (m, t) in ma.iter().zip(&truth) {
            let e = (m - t) / cfg.length_noise;
            sum += e;
            sum2 += e * e;
            count += 1;
        }
    }
    let mean = sum / count as f64;
    let sigma = (sum2 / count as f64 - mean * mean).sqrt();
    println!("length noise: mean {mean:.3} σ, σ {sigma:.3} of the configured");
    assert!(mean.abs() < 0.05 && (sigma - 1.0).abs() < 0.05);
}
