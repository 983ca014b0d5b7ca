//! Rod real-time factor (simulated seconds per second, one core) at N = 25, 50, 100 with the paper's stiffness:
//! the sampled closed loop at 1 kHz under the damper, a 0.5 rad step from straight, 2 s simulated, for the default
//! configuration (Δt = 0.25 ms, modified Newton) and, as a reference row, the previous default (Δt = 0.1 ms, full
//! Newton: `refactor_ratio` 0). Median of 3 runs each; the wall-clock figure and the thread's CPU time (the CPU
//! figure is the one that does not move when other processes share the core). Goal: RTF ≥ 20 at N = 50, i.e.
//! ≤ 50 µs of CPU per simulated millisecond. Also the damper's update time (median of many calls).

use continuum_control::control::damper::{
    DamperConfig, DamperController, DamperGains, DamperInput, DamperOutput,
};
use continuum_control::sim::rod::{run_closed_loop, RodSim, RodSimConfig};
use std::hint::black_box;
use std::time::Instant;

/// CPU time of this thread [s].
fn thread_cpu() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given; CLOCK_THREAD_CPUTIME_ID exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

struct Run {
    rtf_wall: f64,
    rtf_cpu: f64,
    iters_per_step: f64,
    factors_per_step: f64,
    retries: u64,
}

fn run(cfg: RodSimConfig, sim_seconds: f64) -> Run {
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
    let (t0, c0) = (Instant::now(), thread_cpu());
    run_closed_loop(&mut sim, &mut ctrl, 1e-3, sim_seconds, |_| 0.5, |_| {}).unwrap();
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), thread_cpu() - c0);
    let st = sim.newton_stats();
    Run {
        rtf_wall: sim.time() / wall,
        rtf_cpu: sim.time() / cpu,
        iters_per_step: st.iterations as f64 / st.steps as f64,
        factors_per_step: st.factorizations as f64 / st.steps as f64,
        retries: sim.retried_steps(),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let d = RodSimConfig::default();
    println!(
        "rod_rtf: 1 kHz sampled damper, θd = 0.5 rad from straight, 2 s simulated, median of 3 runs, one core"
    );
    println!(
        "  {:<44} {:>5} {:>9} {:>9} {:>13} {:>8} {:>9} {:>7}",
        "configuration",
        "N",
        "RTF wall",
        "RTF CPU",
        "CPU µs per ms",
        "it/step",
        "fact/step",
        "retries"
    );
    let rows = [
        (
            "Δt = 0.1 ms, full Newton (previous default)",
            RodSimConfig {
                step: 1e-4,
                refactor_ratio: 0.0,
                ..d
            },
        ),
        ("Δt = 0.25 ms, modified Newton (default)", d),
    ];
    for n in [25usize, 50, 100] {
        for (name, cfg) in rows {
            let cfg = RodSimConfig { elements: n, ..cfg };
            let runs: Vec<Run> = (0..3).map(|_| run(cfg, 2.0)).collect();
            let rtf_wall = median(runs.iter().map(|r| r.rtf_wall).collect());
            let rtf_cpu = median(runs.iter().map(|r| r.rtf_cpu).collect());
            let r = &runs[0];
            println!(
                "  {name:<44} {n:>5} {rtf_wall:>9.2} {rtf_cpu:>9.2} {:>13.1} {:>8.2} {:>9.2} {:>7}",
                1e3 / rtf_cpu,
                r.iters_per_step,
                r.factors_per_step,
                r.retries
            );
        }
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
