//! The rod system over real DDS on loopback (paper 003): `fake_hardware` with `plant: rod` and `boundary_damper` as
//! separate processes. After the first step of the §IX staircase (22.5°) the tip angle settles at the Eq 26
//! steady state θd·(Kp L/EI)/(1 + Kp L/EI) (in lock-step simulation: every sample a controlled step, the same
//! figure on every run); in real time, the shape marker for RViz, a stopped plant puts the damper in its safe
//! state (zero torque), and the loop runs at 2 kHz.

mod common;
use common::*;
use continuum_control::bus::msgs::{rod_mode, Marker, RodControllerState};
use std::time::Duration;

const HW: &str = env!("CARGO_BIN_EXE_fake_hardware");
const DAMPER: &str = env!("CARGO_BIN_EXE_boundary_damper");

/// The two real-time DDS tests of this file run one after the other: each starts two 1-2 kHz processes, and four
/// of them on a 2-core machine starve each other's loops (the watchdog then trips and the rate test judges a
/// machine, not our nodes).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn rod_settles_at_the_eq26_steady_state_in_lockstep() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let cfg = config("rod.yaml");
    procs.spawn(
        "rod_hardware",
        HW,
        &[
            "--ros-args",
            "-r",
            "__node:=rod_hardware",
            "--params-file",
            &cfg,
            "-p",
            "lockstep:=true",
        ],
    );
    procs.spawn(
        "boundary_damper",
        DAMPER,
        &[
            "--ros-args",
            "--params-file",
            &cfg,
            "-p",
            "step_hold:=6.0",
            "-p",
            "use_sim_time:=true",
        ],
    );
    let mut node = test_node(domain, "rod_test");
    let sub = subscribe::<RodControllerState>(&mut node, "/rod/controller_state");
    // the first step for 5 s of sim time (stamps from 0), the mean of [4.5, 5) s compared with Eq 26
    let mut last = vec![];
    let mut predicted = f64::NAN;
    let mut theta_d = f64::NAN;
    let mut not_active = 0;
    let done = take_until(&sub, Duration::from_secs(120), |m| {
        let t = m.header.stamp.as_secs_f64();
        assert!(
            m.motor_torque.is_finite() && m.motor_torque.abs() <= 0.1 + 1e-12,
            "torque {}",
            m.motor_torque
        );
        if m.mode != rod_mode::ACTIVE {
            not_active += 1;
        }
        if (4.5..5.0).contains(&t) {
            last.push(m.tip_angle);
            predicted = m.predicted_tip_angle;
            theta_d = m.setpoint;
        }
        t >= 5.0
    });
    procs.assert_alive();
    assert!(done, "the lock-step run did not reach 5 s of sim time");
    assert_eq!(not_active, 0, "a lock-step run left MODE_ACTIVE");
    assert_eq!(last.len(), 500, "one sample per step of [4.5, 5) s");
    let mean = last.iter().sum::<f64>() / last.len() as f64;
    let eq26 = eq26(theta_d);
    assert!(
        (predicted - eq26).abs() < 1e-12,
        "node's Eq 26 {predicted} vs the paper's formula {eq26}"
    );
    let rel = (mean - eq26).abs() / theta_d.abs();
    println!(
        "rod over DDS, lock-step: θd {:.4} rad, tip {:.6} rad (mean of [4.5, 5) s), Eq 26 {:.6} rad, \
         |error|/θd = {:.3e}",
        theta_d, mean, predicted, rel
    );
    assert!(
        (theta_d - 22.5f64.to_radians()).abs() < 1e-12,
        "first step of the staircase: {theta_d}"
    );
    // the rod still rings a little after 5 s at 1 kHz sampling; Eq 26 itself is checked to 2e-7 in-process
    assert!(rel < 0.03, "tip angle {mean} vs Eq 26 {eq26}");
}

/// Eq 26 written out from the paper's testbed numbers (papers README) and config/rod.yaml, not from our code:
/// Kp = a·kp/(kc + b/r) (Eq 14), θ(L) = θd·(Kp L/EI)/(1 + Kp L/EI).
fn eq26(theta_d: f64) -> f64 {
    let (l, e, i, a) = (0.64, 2e11, 6.05e-13, 0.0127);
    let (b, r, kp, kc) = (0.01, 20.0, 0.15, 0.001); // documented drive (model::rod::DriveParams) and gains
    let kp_tip = a * kp / (kc + b / r);
    let x = kp_tip * l / (e * i);
    theta_d * x / (1.0 + x)
}

#[test]
fn rod_in_real_time_settles_shows_its_shape_and_goes_safe_without_state() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let cfg = config("rod.yaml");
    procs.spawn(
        "rod_hardware",
        HW,
        &[
            "--ros-args",
            "-r",
            "__node:=rod_hardware",
            "--params-file",
            &cfg,
        ],
    );
    procs.spawn(
        "boundary_damper",
        DAMPER,
        &["--ros-args", "--params-file", &cfg, "-p", "step_hold:=6.0"],
    );
    let mut node = test_node(domain, "rod_test");
    let sub = subscribe::<RodControllerState>(&mut node, "/rod/controller_state");
    let shape = subscribe::<Marker>(&mut node, "/rod/shape_marker");
    assert!(
        take_until(&sub, Duration::from_secs(30), |m| m.mode
            == rod_mode::ACTIVE),
        "damper never became active"
    );
    procs.assert_alive();
    // follow the first step for 5 s (stamps), then compare the mean of the last 0.5 s with Eq 26
    let (mut t0, mut last) = (None, vec![]);
    let mut predicted = f64::NAN;
    let mut theta_d = f64::NAN;
    let mut trips = 0;
    take_until(&sub, Duration::from_secs(60), |m| {
        let t = m.header.stamp.as_secs_f64();
        let start = *t0.get_or_insert(t);
        assert!(
            m.motor_torque.is_finite() && m.motor_torque.abs() <= 0.1 + 1e-12,
            "torque {}",
            m.motor_torque
        );
        if m.mode != rod_mode::ACTIVE {
            trips += 1;
        }
        if t - start > 4.5 {
            last.push(m.tip_angle);
            predicted = m.predicted_tip_angle;
            theta_d = m.setpoint;
        }
        t - start >= 5.0
    });
    procs.assert_alive();
    assert!(
        last.len() > 200,
        "too few samples in the last 0.5 s: {}",
        last.len()
    );
    let mean = last.iter().sum::<f64>() / last.len() as f64;
    let eq26 = eq26(theta_d);
    assert!(
        (predicted - eq26).abs() < 1e-12,
        "node's Eq 26 {predicted} vs the paper's formula {eq26}"
    );
    let rel = (mean - eq26).abs() / theta_d.abs();
    println!(
        "rod over DDS: θd {:.4} rad, tip {:.5} rad (mean of last 0.5 s), Eq 26 {:.5} rad, |error|/θd = {:.2e}; \
         samples not active: {trips}",
        theta_d, mean, predicted, rel
    );
    assert!(
        (theta_d - 22.5f64.to_radians()).abs() < 1e-12,
        "first step of the staircase: {theta_d}"
    );
    // the rod still rings a little after 5 s at 1 kHz sampling; Eq 26 itself is checked to 2e-7 in-process
    assert!(rel < 0.03, "tip angle {mean} vs Eq 26 {eq26}");
    // the rod shape for RViz: a line strip through the base and the 50 nodes, ~30 Hz, ending at the tip angle's
    // chord direction (the tip lies in the upper half-plane for a positive tip angle)
    let mut stamps = vec![];
    let mut last_marker = None;
    take_until(&shape, Duration::from_secs(5), |m| {
        stamps.push(m.header.stamp.as_secs_f64());
        last_marker = Some(m);
        stamps.len() >= 31
    });
    let m = last_marker.expect("no shape marker received");
    assert_eq!(m.points.len(), 51, "base + 50 nodes");
    assert_eq!((m.points[0].x, m.points[0].y), (0.0, 0.0));
    let tip = m.points[50];
    assert!(
        tip.y > 0.0 && (tip.x.powi(2) + tip.y.powi(2)).sqrt() < 0.64 + 1e-3,
        "tip {tip:?}"
    );
    let rate = (stamps.len() - 1) as f64 / (stamps[stamps.len() - 1] - stamps[0]);
    println!(
        "shape marker: {rate:.1} Hz, tip at ({:.4}, {:.4}) m",
        tip.x, tip.y
    );
    assert!((25.0..=36.0).contains(&rate), "marker rate {rate:.1} Hz");
    // stop the plant: safe state within the state timeout (+ delivery), with zero torque
    procs.interrupt("rod_hardware");
    let mut safe_torque = None;
    assert!(
        take_until(&sub, Duration::from_secs(5), |m| {
            if m.mode == rod_mode::SAFE {
                safe_torque = Some(m.motor_torque);
                true
            } else {
                false
            }
        }),
        "damper did not go safe when the plant stopped"
    );
    assert_eq!(safe_torque, Some(0.0), "safe command is zero torque");
    assert_eq!(
        procs.interrupt("boundary_damper"),
        Some(0),
        "damper did not exit cleanly on SIGINT"
    );
}

#[test]
fn rod_runs_at_2khz_by_stamps() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // rate_hz 2000 with the configured rod.step 2.5e-4 (2 sub-steps per period): the damper's state stamps advance
    // at 2 kHz (median period: tolerant of a loaded machine) and the loop stays active and within the torque
    // limit.
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let cfg = config("rod.yaml");
    let fast = ["-p", "rate_hz:=2000.0"];
    procs.spawn(
        "rod_hardware",
        HW,
        &[
            "--ros-args",
            "-r",
            "__node:=rod_hardware",
            "--params-file",
            &cfg,
            fast[0],
            fast[1],
        ],
    );
    procs.spawn(
        "boundary_damper",
        DAMPER,
        &["--ros-args", "--params-file", &cfg, fast[0], fast[1]],
    );
    let mut node = test_node(domain, "rod_test_2k");
    let sub = subscribe::<RodControllerState>(&mut node, "/rod/controller_state");
    assert!(
        take_until(&sub, Duration::from_secs(30), |m| m.mode
            == rod_mode::ACTIVE),
        "damper never became active at 2 kHz"
    );
    let mut stamps = vec![];
    let mut active = 0usize;
    take_until(&sub, Duration::from_secs(30), |m| {
        stamps.push(m.header.stamp.as_secs_f64());
        active += usize::from(m.mode == rod_mode::ACTIVE);
        assert!(m.motor_torque.is_finite() && m.motor_torque.abs() <= 0.1 + 1e-12);
        stamps.len() >= 4000
    });
    procs.assert_alive();
    let mut steps: Vec<f64> = stamps.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    println!(
        "rod at 2 kHz: median stamp period {:.1} µs ({:.0} Hz), {active} of {} samples active",
        median * 1e6,
        1.0 / median,
        stamps.len()
    );
    assert!(
        (1600.0..=2400.0).contains(&(1.0 / median)),
        "median rate {:.0} Hz",
        1.0 / median
    );
    // most samples active (a loaded machine trips the 20 ms watchdog now and then; a loop that cannot keep 2 kHz
    // would be inactive most of the time)
    assert!(
        active * 4 >= stamps.len() * 3,
        "active {active} of {}",
        stamps.len()
    );
    procs.interrupt("boundary_damper");
    procs.interrupt("rod_hardware");
}
