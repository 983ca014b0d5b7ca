//! The truss-snake fake hardware at n = 1000 modules over real DDS on loopback: the loop's own figures from
//! `/diagnostics` (measured rate, compute time per cycle = plant step + sensor sample + the 3000-entry JointState
//! publish) once the brake is released and the plant integrates. Gravity off and zero commands, so the snake
//! stays at rest (the stage kernel is branch-free: its cost does not depend on the state). Timing is taken as
//! medians over several diagnostics windows, never maxima.
//! - 0.1 m modules (length 100 m): the default 0.2 ms substep is inside the stability bound, 5 substeps per
//!   period (measured on the loaded 2-core box: loop 928 Hz, compute p50 ≈ 1.0 ms — not yet 1 kHz).
//! - the 1 m backbone the setpoint and torque nodes assume (1 mm modules): the stability bound demands a
//!   ≤ 98 µs substep (11 per period, see `SnakePlantConfig::stability_bound`) (measured: loop 500 Hz, compute
//!   p50 ≈ 1.7 ms).
//!
//! Both are `#[ignore]`d reports (`cargo test --release --test snake_hardware_large -- --ignored --nocapture`).

mod common;
use common::*;
use continuum_control::bus::msgs::{DiagnosticArray, JointState};
use std::time::Duration;

const HW: &str = env!("CARGO_BIN_EXE_fake_hardware");
const N: usize = 1000;

fn diag_value(d: &DiagnosticArray, key: &str) -> Option<f64> {
    d.status
        .iter()
        .find(|s| s.name.contains("snake_hardware"))?
        .values
        .iter()
        .find(|kv| kv.key == key)?
        .value
        .parse()
        .ok()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs the node with `length` and `step`, releases the brake, and returns the medians over the diagnostics
/// windows of (rate Hz, compute p50 µs, state messages seen per second).
fn run(length: f64, step: f64) -> (f64, f64, f64) {
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let cfg = config("snake.yaml");
    let (modules, length_p, step_p) = (
        format!("snake.modules:={N}"),
        format!("snake.length:={length}"),
        format!("snake.step:={step}"),
    );
    procs.spawn(
        "snake_hardware",
        HW,
        &[
            "--ros-args",
            "-r",
            "__node:=snake_hardware",
            "--params-file",
            &cfg,
            "-p",
            &modules,
            "-p",
            &length_p,
            "-p",
            &step_p,
            "-p",
            "snake.initial_coeffs:=[0.0, 1.0]",
            "-p",
            "snake.gravity:=[0.0, 0.0]",
            "-p",
            "command_timeout:=10.0",
        ],
    );
    let mut node = test_node(domain, "snake_large_test");
    let states = subscribe::<JointState>(&mut node, "/snake/actuator_states");
    let diags = subscribe::<DiagnosticArray>(&mut node, "/diagnostics");
    let cmd_pub = publisher::<JointState>(&mut node, "/snake/actuator_commands");
    let mut first = None;
    assert!(
        take_until(&states, Duration::from_secs(60), |m| {
            first = Some(m);
            true
        }),
        "no actuator states"
    );
    procs.assert_alive();
    let m = first.unwrap();
    assert_eq!(m.position.len(), 3 * N);
    // release the brake: zero forces (passive legs; no gravity, so the snake stays at rest) — sent a few times
    let zero = JointState {
        effort: vec![0.0; 3 * N],
        ..Default::default()
    };
    for _ in 0..5 {
        cmd_pub.publish(zero.clone()).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    let released = take_until(&diags, Duration::from_secs(10), |d| {
        d.status.iter().any(|s| {
            s.name.contains("snake_hardware")
                && s.values
                    .iter()
                    .any(|kv| kv.key == "braked" && kv.value == "false")
        })
    });
    assert!(released, "brake not released");
    // let the loop statistics window fill with integrating cycles (the zero command stays fresh for the 10 s
    // command_timeout), then collect a few windows
    std::thread::sleep(Duration::from_secs(2));
    while diags.take().ok().flatten().is_some() {}
    let (mut rate, mut compute) = (vec![], vec![]);
    take_until(&diags, Duration::from_secs(6), |d| {
        if let (Some(r), Some(c)) = (diag_value(&d, "rate_hz"), diag_value(&d, "compute_p50_us")) {
            rate.push(r);
            compute.push(c);
        }
        rate.len() >= 4
    });
    assert!(!rate.is_empty(), "no diagnostics");
    let t0 = std::time::Instant::now();
    let mut seen = 0usize;
    take_until(&states, Duration::from_secs(2), |_| {
        seen += 1;
        false
    });
    let state_rate = seen as f64 / t0.elapsed().as_secs_f64();
    procs.assert_alive();
    let out = (median(&mut rate), median(&mut compute), state_rate);
    println!(
        "snake_hardware n = {N}, length {length}, step {step}: loop rate median {:.0} Hz, compute p50 median \
         {:.0} µs, {:.0} states/s reach the test",
        out.0, out.1, out.2
    );
    out
}

#[test]
#[ignore = "reports only: the n = 1000 cycle (plant ≈ 0.65 ms + 9000 noise draws + a 3000-leg JointState) is \
            still ≈ 1 ms on the loaded 2-core box, so a 1 kHz assertion would flake"]
fn snake_hardware_1000_modules_of_0_1_m() {
    let (rate, _, states) = run(0.1 * N as f64, 2e-4);
    assert!(rate > 0.0 && states > 0.0);
}

#[test]
#[ignore = "reports only: at 1 mm modules the stability bound makes n = 1000 too slow for 1 kHz on a 2-core box"]
fn snake_hardware_1000_modules_on_the_unit_backbone() {
    let (rate, _, states) = run(1.0, 9.8e-5);
    assert!(rate > 0.0 && states > 0.0);
}
