//! Rod real-time factor (simulated seconds per wall second) at N = 25, 50, 100 with the paper's stiffness
//! (default 0.1 ms implicit-midpoint step, closed loop at 1 kHz under the damper, a 0.5 rad step), single
//! core, and the damper's update time (median of many calls). Prints figures; goal RTF ≥ 2 at N = 50.

use continuum_control::control::damper::{
    DamperConfig, DamperController, DamperGains, DamperInput, DamperOutput,
};
use continuum_control::sim::rod::{run_closed_loop, RodSim, RodSimConfig};
use std::hint::black_box;
use std::time::Instant;

fn rtf(n: usize, sim_seconds: f64) -> (f64, f64) {
    let cfg = RodSimConfig {
        elements: n,
        ..Default::default()
    };
    let mut sim = RodSim::new(cfg).unwrap();
    let mut ctrl = DamperController::new(DamperConfig {
        gains: DamperGains {
            kp: 0.15,
            kd: 0.001,
            kc: 1e-3,
        },
        drive: cfg.drive,
        tension_filter_hz: 5.0,
        ..Default::default()
    })
    .unwrap();
    let mut iters = 0u64;
    let t0 = Instant::now();
    run_closed_loop(
        &mut sim,
        &mut ctrl,
        1e-3,
        sim_seconds,
        |_| 0.5,
        |_| iters += 1,
    )
    .unwrap();
    let wall = t0.elapsed().as_secs_f64();
    (sim.time() / wall, wall / (sim.time() / cfg.step))
}

fn main() {
    println!(
        "rod_rtf: implicit midpoint, Δt = 100 µs, 1 kHz sampled damper, θd = 0.5 rad from straight"
    );
    for n in [25usize, 50, 100] {
        let (r, per_step) = rtf(n, 2.0);
        println!(
            "  N = {n:3}: real-time factor {r:7.2} (simulated s per wall s), {:.2} µs per step",
            per_step * 1e6
        );
    }
    let mut ctrl = DamperController::new(DamperConfig::default()).unwrap();
    let mut out = DamperOutput::default();
    let mut times = Vec::with_capacity(20_000);
    for k in 0..20_000 {
        let inp = DamperInput {
            motor_angle: 1e-4 * k as f64,
            motor_rate: 0.1,
            tension: 3.0,
            theta_d: 0.5,
        };
        let t0 = Instant::now();
        for _ in 0..100 {
            ctrl.update(black_box(&inp), &mut out).unwrap();
        }
        times.push(t0.elapsed().as_secs_f64() / 100.0);
        black_box(&out);
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!(
        "  damper update: median {:.1} ns, p99 {:.1} ns (batches of 100 calls)",
        times[times.len() / 2] * 1e9,
        times[times.len() * 99 / 100] * 1e9
    );
}
