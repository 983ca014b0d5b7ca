//! Physics oracles for the large-deflection rod and the boundary damper (paper 003).
//!
//! Every test prints its measured figures (`cargo test --release --test rod_physics -- --nocapture`).

use continuum_control::control::damper::{
    DamperConfig, DamperController, DamperGains, EffectiveGains,
};
use continuum_control::model::rod::{DriveParams, RodParams};
use continuum_control::sim::rod::{
    run_closed_loop, run_experiment, ExperimentConfig, RodSim, RodSimConfig, TipDrive,
};
use std::f64::consts::PI;

/// Straight-rod state bent into the arc θ = κ s (Eq 23-25) at rest.
fn arc_state(n: usize, l: f64, kappa: f64) -> Vec<f64> {
    let h = l / n as f64;
    let mut q = vec![0.0; 3 * n];
    for i in 1..=n {
        let s = i as f64 * h;
        let th = kappa * s;
        let (x, y) = if kappa.abs() < 1e-12 {
            (s, 0.0)
        } else {
            (th.sin() / kappa, (1.0 - th.cos()) / kappa)
        };
        q[3 * i - 3] = x;
        q[3 * i - 2] = y;
        q[3 * i - 1] = th;
    }
    q
}

/// Peak frequency [rad/s] of `x` (sampled at `dt`) in [w_lo, w_hi]: Hann window, DFT on a grid, refined by
/// golden-section search on |X(ω)|.
fn peak_frequency(x: &[f64], dt: f64, w_lo: f64, w_hi: f64) -> f64 {
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n as f64;
    let xw: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, v)| (v - mean) * (0.5 - 0.5 * (2.0 * PI * i as f64 / (n - 1) as f64).cos()))
        .collect();
    let mag = |w: f64| {
        let (mut re, mut im) = (0.0, 0.0);
        for (i, v) in xw.iter().enumerate() {
            let (s, c) = (w * i as f64 * dt).sin_cos();
            re += v * c;
            im -= v * s;
        }
        re * re + im * im
    };
    let m = 400;
    let mut best = (w_lo, 0.0);
    for k in 0..=m {
        let w = w_lo + (w_hi - w_lo) * k as f64 / m as f64;
        let v = mag(w);
        if v > best.1 {
            best = (w, v);
        }
    }
    let d = (w_hi - w_lo) / m as f64;
    let (mut a, mut b) = (best.0 - d, best.0 + d);
    let gr = 0.618_033_988_75;
    for _ in 0..60 {
        let c = b - gr * (b - a);
        let e = a + gr * (b - a);
        if mag(c) > mag(e) {
            b = e;
        } else {
            a = c;
        }
    }
    0.5 * (a + b)
}

/// Free motor (τm = 0), no friction, no structural damping, released at rest from a 90° arc; returns
/// (E0, max |E − E0|/E0 over the run). `refactor_ratio` 0 is full Newton.
fn energy_run(step: f64, refactor_ratio: f64, duration: f64) -> (f64, f64) {
    let cfg = RodSimConfig {
        drive: DriveParams {
            friction: 0.0,
            ..Default::default()
        },
        step,
        refactor_ratio,
        ..Default::default()
    };
    let mut sim = RodSim::new(cfg).unwrap();
    let q = arc_state(cfg.elements, cfg.rod.length, PI / 2.0 / cfg.rod.length);
    sim.set_state(&q, &vec![0.0; q.len()]).unwrap();
    let e0 = sim.energy().total();
    let mut max_dev = 0.0f64;
    let steps = (duration / step).round() as usize;
    let mut motor_ke = 0.0f64;
    for _ in 0..steps {
        sim.step().unwrap();
        let e = sim.energy();
        motor_ke = motor_ke.max(e.drive_kinetic);
        max_dev = max_dev.max((e.total() - e0).abs());
    }
    assert!(
        motor_ke > 1e-2 * e0,
        "the motor must take part in the motion"
    );
    (e0, max_dev / e0)
}

#[test]
fn energy_is_conserved_with_free_motor_and_no_damping() {
    // Total energy = rod KE + PE + motor KE. The integrator's discrete gradient makes ΔE = ∇̄U·Δq + ΔKE = 0
    // per step exactly (Gonzalez), so over a long run the energy must stay at its initial value to the Newton
    // tolerance — no creep (plain implicit midpoint drifted to 5.1e-3 after 4 s at 100 µs). Checked with the
    // default configuration (the real-time node's: 250 µs, modified Newton) and the previous one (100 µs, full
    // Newton).
    let d = RodSimConfig::default();
    for (step, ratio, duration) in [(d.step, d.refactor_ratio, 8.0), (1e-4, 0.0, 4.0)] {
        let (e0, dev) = energy_run(step, ratio, duration);
        eprintln!(
            "energy: E0 = {e0:.6e} J; max |E−E0|/E0 over {duration} s at Δt = {:.0} µs (refactor ratio {ratio}): {dev:.3e}",
            step * 1e6
        );
        assert!(
            dev < 1e-9,
            "energy deviation {dev} over {duration} s at {step} s"
        );
    }
    // Accuracy (as opposed to conservation) is checked by the frequency and equilibrium oracles below.
}

#[test]
fn constant_tip_moment_settles_to_the_circular_arc() {
    // Constant motor torque → tip moment M = g τm; with structural damping the rod comes to rest on the
    // arc θ = κ s, κ = M/EI (Eq 23-25). 90° at the tip. Default step (the real-time node's).
    let cfg = RodSimConfig {
        structural_damping: 25.0,
        ..Default::default()
    };
    let mut sim = RodSim::new(cfg).unwrap();
    let ei = cfg.rod.ei();
    let l = cfg.rod.length;
    let kappa = PI / 2.0 / l;
    let m = ei * kappa;
    sim.set_motor_torque(m / cfg.drive.ratio()).unwrap();
    sim.advance((4.0 / cfg.step).round() as usize).unwrap(); // 4 s
    let q = sim.positions();
    let h = l / cfg.elements as f64;
    let (mut eth, mut ex) = (0.0f64, 0.0f64);
    for i in 1..=cfg.elements {
        let s = i as f64 * h;
        let th = kappa * s;
        eth = eth.max((q[3 * i - 1] - th).abs());
        let dx = q[3 * i - 3] - th.sin() / kappa;
        let dy = q[3 * i - 2] - (1.0 - th.cos()) / kappa;
        ex = ex.max(dx.hypot(dy));
    }
    let t = sim.tip();
    eprintln!(
        "arc: κ = {kappa:.5} 1/m, max |θ_i − κ s_i| = {eth:.3e} rad, max |x_i − x̄(s_i)| = {ex:.3e} m (h = {h:.4} m, h²κ²L/24 = {:.2e}), tip rate {:.2e}, F = {:.5} N vs M/a = {:.5} N",
        h * h * kappa * kappa * l / 24.0,
        t.rate,
        t.tension,
        m / cfg.drive.cable_offset
    );
    assert!(eth < 1e-4 * PI / 2.0, "θ error {eth}");
    assert!(ex < 1e-4 * l, "position error {ex}");
    assert!((t.tension - m / cfg.drive.cable_offset).abs() < 1e-3 * m / cfg.drive.cable_offset);
}

#[test]
fn axial_frequencies_match_the_clamped_free_bar() {
    // Free axial vibration from a uniform 1e-5 stretch (excites n = 0, 1, ... with amplitudes 8/(π²(2n+1)²)).
    // Theory: ω_n = (2n+1)π/(2L)·√(EA/ρm). The paper's Eq 41 prints (2n+1)π/L·√(EA/ρm), twice this (misprint).
    // The kHz axial modes need a fine step (ω0·Δt = 0.025 here); the default 250 µs (ω0·Δt ≈ 3.2) carries them with phase error
    // but no growth (implicit midpoint is A-stable), which is all control needs of them.
    let cfg = RodSimConfig {
        step: 2e-6,
        ..Default::default()
    };
    let mut sim = RodSim::new(cfg).unwrap();
    let n = cfg.elements;
    let mut q = arc_state(n, cfg.rod.length, 0.0);
    for i in 0..n {
        q[3 * i] *= 1.0 + 1e-5;
    }
    sim.set_state(&q, &vec![0.0; q.len()]).unwrap();
    let mut xs = Vec::with_capacity(8000);
    for _ in 0..8000 {
        sim.step().unwrap();
        xs.push(sim.tip().position[0] - cfg.rod.length);
    }
    let w0 = cfg.rod.axial_frequency(0);
    let w1 = cfg.rod.axial_frequency(1);
    let m0 = peak_frequency(&xs, cfg.step, 0.5 * w0, 1.5 * w0);
    let m1 = peak_frequency(&xs, cfg.step, 0.7 * w1, 1.3 * w1);
    eprintln!(
        "axial: ω0 = {m0:.1} rad/s vs {w0:.1} ({:+.3} %), ω1 = {m1:.1} vs {w1:.1} ({:+.3} %); paper's printed Eq 41 would give {:.1}",
        100.0 * (m0 / w0 - 1.0),
        100.0 * (m1 / w1 - 1.0),
        2.0 * w0
    );
    assert!((m0 / w0 - 1.0).abs() < 0.03);
    assert!((m1 / w1 - 1.0).abs() < 0.03);
}

/// First bending frequency of an Euler–Bernoulli cantilever with a rotary inertia `jt` at the free end
/// (no tip mass): w'''(L) = 0, EI w''(L) = jt ω² w'(L); root of the 2×2 determinant in βL, ω = β²√(EI/ρm).
fn cantilever_with_tip_inertia(p: &RodParams, jt: f64) -> f64 {
    let l = p.length;
    let mu = jt / (p.mass_density * l.powi(3));
    let det = |x: f64| {
        let (ch, sh, c, s) = (x.cosh(), x.sinh(), x.cos(), x.sin());
        let r2a = (ch + c) - mu * x.powi(3) * (sh + s);
        let r2b = (sh + s) - mu * x.powi(3) * (ch - c);
        (sh - s) * r2b - (ch + c) * r2a
    };
    let (mut a, mut b) = (0.5, 0.5);
    while det(a).signum() == det(b + 0.01).signum() {
        b += 0.01;
    }
    b += 0.01;
    for _ in 0..100 {
        let m = 0.5 * (a + b);
        if det(a).signum() == det(m).signum() {
            a = m;
        } else {
            b = m;
        }
    }
    let beta = 0.5 * (a + b) / l;
    beta * beta * (p.ei() / p.mass_density).sqrt()
}

/// First bending frequency from a free vibration of 6 s at the default step (the real-time node's).
fn bending_frequency(drive: DriveParams) -> f64 {
    let cfg = RodSimConfig {
        drive,
        ..Default::default()
    };
    let mut sim = RodSim::new(cfg).unwrap();
    let q = arc_state(cfg.elements, cfg.rod.length, 0.01);
    sim.set_state(&q, &vec![0.0; q.len()]).unwrap();
    let steps = (6.0 / cfg.step).round() as usize;
    let mut ys = Vec::with_capacity(steps);
    for _ in 0..steps {
        sim.step().unwrap();
        ys.push(sim.tip().position[1]);
    }
    peak_frequency(&ys, cfg.step, 3.0, 20.0)
}

#[test]
fn first_bending_frequency_matches_the_cantilever() {
    let p = RodParams::default();
    // (a) motor decoupled (J = 0, B = 0): the bare cantilever 1.8751²·√(EI/(ρm L⁴)).
    let free = DriveParams {
        inertia: 0.0,
        friction: 0.0,
        ..Default::default()
    };
    let w = bending_frequency(free);
    let w_th = p.cantilever_frequency();
    // (b) motor attached (J g² at the tip rotation, friction off): root of the tip-inertia frequency equation.
    let d = DriveParams {
        friction: 0.0,
        ..Default::default()
    };
    let wm = bending_frequency(d);
    let wm_th = cantilever_with_tip_inertia(&p, d.reflected_inertia());
    eprintln!(
        "bending: decoupled ω1 = {w:.4} rad/s vs 1.8751²√(EI/ρmL⁴) = {w_th:.4} ({:+.3} %); with motor J g² = {:.3e} kg·m²: ω1 = {wm:.4} vs {wm_th:.4} ({:+.3} %)",
        100.0 * (w / w_th - 1.0),
        d.reflected_inertia(),
        100.0 * (wm / wm_th - 1.0)
    );
    assert!((w / w_th - 1.0).abs() < 0.02);
    assert!((wm / wm_th - 1.0).abs() < 0.02);
    // the frequency equation itself reduces to 1 + cosh cos = 0 without tip inertia
    assert!((cantilever_with_tip_inertia(&p, 0.0) / w_th - 1.0).abs() < 1e-9);
}

fn steady_state_case(gains: DamperGains, theta_d: f64, elements: usize) -> (f64, f64) {
    let cfg = RodSimConfig {
        elements,
        structural_damping: 5.0, // only speeds the approach; the equilibrium does not depend on it
        ..Default::default()
    };
    let mut sim = RodSim::new(cfg).unwrap();
    let mut ctrl = DamperController::new(DamperConfig {
        gains,
        drive: cfg.drive,
        torque_limit: 1.0,
        tension_filter_hz: 0.0,
        period: 1e-3,
    })
    .unwrap();
    run_closed_loop(&mut sim, &mut ctrl, 1e-3, 6.0, |_| theta_d, |_| {}).unwrap();
    let e = ctrl.effective_gains();
    let pred = e.steady_state_error(theta_d, cfg.rod.length, cfg.rod.ei());
    (sim.tip().angle - theta_d, pred)
}

#[test]
fn steady_state_error_matches_eq26() {
    let d = DriveParams::default();
    for gains in [
        DamperGains::default(),
        DamperGains {
            kp: 1.0,
            kd: 0.002,
            kc: 3.0 * d.pulley_radius / d.gear_ratio,
        },
    ] {
        // N = 30 and the real-time node's N = 50, both at the default step (sampled at 1 kHz)
        for elements in [30, RodSimConfig::default().elements] {
            let thd = PI / 2.0;
            let (err, pred) = steady_state_case(gains, thd, elements);
            eprintln!(
                "Eq 26: N = {elements}, gains {gains:?}: θ̃(L) = {err:.6} rad, predicted {pred:.6} rad, relative error {:.3e}",
                (err - pred).abs() / pred.abs()
            );
            assert!((err - pred).abs() < 0.01 * pred.abs());
        }
    }
}

#[test]
fn lyapunov_functional_decreases_at_the_rate_of_eq17() {
    // Continuous closed loop (Eq 15): V = KE + PE + ½Kp θ̃² + ½Jeff θ̇(L)² (Eq 16), V̇ = −Kd θ̇(L)² (Eq 17).
    // Default configuration (the real-time node's step).
    let cfg = RodSimConfig::default();
    let gains = DamperGains {
        kp: 0.15,
        kd: 0.002,
        kc: 2.0 * cfg.drive.pulley_radius / cfg.drive.gear_ratio,
    };
    let eff = EffectiveGains::new(&gains, &cfg.drive);
    let mut sim = RodSim::new(cfg).unwrap();
    sim.set_drive(TipDrive::IdealDamper {
        gains: eff,
        theta_d: PI / 2.0,
    });
    let v0 = sim.energy().total();
    let mut v_prev = v0;
    let (mut max_rise, mut max_rate_err, mut dissipated) = (0.0f64, 0.0f64, 0.0);
    let steps = (2.0 / cfg.step).round() as usize;
    for _ in 0..steps {
        sim.step().unwrap();
        let v = sim.energy().total();
        let dv = v - v_prev;
        let expect = -sim.tip_dissipation() * cfg.step;
        max_rise = max_rise.max(dv);
        max_rate_err = max_rate_err.max((dv - expect).abs());
        dissipated += -expect;
        v_prev = v;
    }
    let v_end = sim.energy().total();
    let balance = (v_end - v0 + dissipated).abs() / v0;
    eprintln!(
        "Lyapunov: V0 = {v0:.5e} J, V(2 s) = {v_end:.5e} J, max per-step rise {:.2e}·V0, max per-step |ΔV + Kd θ̇² Δt| = {:.2e}·V0, |V(T) − V0 + ∫Kd θ̇²| = {balance:.2e}·V0 (Kp {:.4}, Kd {:.4e}, Jeff {:.3e})",
        max_rise / v0,
        max_rate_err / v0,
        eff.kp_eff,
        eff.kd_eff,
        eff.jeff
    );
    assert!(v_end < 0.5 * v0, "the damper must extract energy");
    assert!(max_rise < 1e-6 * v0);
    assert!(max_rate_err < 1e-6 * v0);
    assert!(balance < 1e-4);
}

#[test]
fn paper_experiment_coupling_trades_angle_speed_for_tension_decay() {
    let d = DriveParams::default();
    let kp = DamperGains::default().kp;
    let uncoupled = ExperimentConfig::paper(
        DamperGains {
            kp,
            kd: 0.0,
            kc: 0.0,
        },
        30,
        3.0,
    );
    let coupled = ExperimentConfig::paper(
        continuum_control::sim::rod::paper_coupled_gains(kp, &d),
        30,
        3.0,
    );
    let a = run_experiment(&uncoupled).unwrap();
    let b = run_experiment(&coupled).unwrap();
    for (name, r) in [("kc = 0, kd = 0", &a), ("coupled", &b)] {
        eprintln!("{name}: {:?}", r.gains);
        for s in &r.steps {
            eprintln!(
                "  step {:5.1}°→{:5.1}°: F_flex rms {:.4} N (late {:.4}), decay {:.3} s, rise {:.3} s, settle {:.3} s, final {:.2}°",
                s.from.to_degrees(),
                s.to.to_degrees(),
                s.tension_rms,
                s.tension_rms_late,
                s.tension_decay_time,
                s.rise_time,
                s.settling_time,
                s.final_angle.to_degrees()
            );
        }
    }
    let last_a = a.steps.last().unwrap();
    let last_b = b.steps.last().unwrap();
    assert!(last_b.tension_rms < last_a.tension_rms);
    assert!(last_b.rise_time > last_a.rise_time);
}

#[test]
fn paper_claim_with_the_paper_gain_kc6_in_continuous_time() {
    // The paper's coupled run (kc·r/b = 6, kd tip 0.025) with the continuous-time damper of Eq 13-15 (the
    // closed loop its Lyapunov proof covers), against the uncoupled PD (kc = kd = 0): coupling must damp the
    // tension oscillation faster (lower flexural RMS after each step) at the cost of a slower angle transient.
    use continuum_control::sim::rod::run_experiment_ideal;
    let d = DriveParams::default();
    let kp = DamperGains::default().kp;
    let un = ExperimentConfig::paper(
        DamperGains {
            kp,
            kd: 0.0,
            kc: 0.0,
        },
        30,
        3.0,
    );
    let co = ExperimentConfig::paper(
        DamperGains {
            kp,
            kd: 0.025 / d.ratio(),
            kc: 6.0 * d.pulley_radius / d.gear_ratio,
        },
        30,
        3.0,
    );
    let a = run_experiment_ideal(&un).unwrap();
    let b = run_experiment_ideal(&co).unwrap();
    for (sa, sb) in a.steps.iter().zip(&b.steps) {
        eprintln!(
            "kc·r/b = 6 (continuous) vs uncoupled, step {:5.1}°→{:5.1}°: F_flex rms {:.3} vs {:.3} N, rise {:.3} vs {:.3} s",
            sa.from.to_degrees(),
            sa.to.to_degrees(),
            sb.tension_rms,
            sa.tension_rms,
            sb.rise_time,
            sa.rise_time
        );
        assert!(sb.tension_rms < 0.6 * sa.tension_rms);
        assert!(sb.rise_time > 1.5 * sa.rise_time);
    }
}
