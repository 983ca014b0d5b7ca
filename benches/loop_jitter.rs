//! Period jitter of the loop runner against a naive relative-sleep loop, both at 1 kHz, in the same run.
//!
//! `LOOP_JITTER_SECS` (default 60) seconds per variant. Variants: the naive loop (`loop { work; sleep(period) }`,
//! what one writes first), the runner with its defaults, and the runner without the yield-spin and without
//! SCHED_FIFO, to show where the improvement comes from. Jitter = |measured period − 1 ms|, measured the same way
//! for all (wake-to-wake `Instant` differences).
//!
//! Run: `LOOP_JITTER_SECS=20 cargo bench --bench loop_jitter`

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use continuum_control::bus::rt::{spawn_loop_with, LoopConfig, LoopOptions, Percentiles};

const RATE: f64 = 1000.0;

struct Result {
    label: String,
    jitter: Percentiles,
    mean_rate: f64,
    cycles: usize,
    overruns: u64,
    cpu_s: f64,
    realtime: bool,
}

fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn summarize(label: &str, periods_ns: &[u64], elapsed: Duration) -> (Percentiles, f64) {
    let nominal = 1e9 / RATE;
    let mut j: Vec<f64> = periods_ns
        .iter()
        .map(|&p| (p as f64 - nominal).abs() * 1e-3)
        .collect();
    let _ = label;
    let p = Percentiles::of(&mut j);
    (p, periods_ns.len() as f64 / elapsed.as_secs_f64())
}

fn naive(secs: f64) -> Result {
    let period = Duration::from_secs_f64(1.0 / RATE);
    let n = (secs * RATE) as usize;
    let mut periods = Vec::with_capacity(n + 1);
    let cpu0 = thread_cpu_s();
    let start = Instant::now();
    let mut prev = Instant::now();
    while start.elapsed().as_secs_f64() < secs {
        std::thread::sleep(period);
        let now = Instant::now();
        periods.push((now - prev).as_nanos() as u64);
        prev = now;
    }
    let elapsed = start.elapsed();
    let (jitter, mean_rate) = summarize("naive", &periods, elapsed);
    Result {
        label: "naive thread::sleep(period)".into(),
        jitter,
        mean_rate,
        cycles: periods.len(),
        overruns: 0,
        cpu_s: thread_cpu_s() - cpu0,
        realtime: false,
    }
}

fn runner(label: &str, opts: LoopOptions, secs: f64) -> Result {
    let n = (secs * RATE) as usize + 16;
    let periods = Arc::new(Mutex::new(Vec::<u64>::with_capacity(n)));
    let cpu = Arc::new(Mutex::new(0.0f64));
    let shutdown = Arc::new(AtomicBool::new(false));
    let (p2, c2, sd) = (periods.clone(), cpu.clone(), shutdown.clone());
    let mut buf = Vec::with_capacity(n);
    let mut cpu0 = None;
    let start = Instant::now();
    let h = spawn_loop_with(
        LoopConfig::new("jitter_bench", RATE),
        opts,
        shutdown.clone(),
        move |t| {
            if t.index == 0 {
                cpu0 = Some(thread_cpu_s());
            } else if buf.len() < buf.capacity() {
                buf.push(t.measured_period.as_nanos() as u64);
            }
            if t.t >= secs {
                *c2.lock().unwrap() = thread_cpu_s() - cpu0.unwrap_or(0.0);
                p2.lock().unwrap().extend_from_slice(&buf);
                sd.store(true, Ordering::Release);
            }
        },
    )
    .unwrap();
    let stats = h.stats.clone();
    h.join().unwrap();
    let elapsed = start.elapsed();
    let snap = stats.snapshot();
    let periods = periods.lock().unwrap();
    let (jitter, mean_rate) = summarize(label, &periods, elapsed);
    let cpu_s = *cpu.lock().unwrap();
    Result {
        label: label.into(),
        jitter,
        mean_rate,
        cycles: periods.len(),
        overruns: snap.overruns,
        cpu_s,
        realtime: snap.realtime,
    }
}

fn main() {
    // `cargo bench` passes `--bench`; ignore arguments.
    let secs: f64 = std::env::var("LOOP_JITTER_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    println!(
        "loop_jitter: 1 kHz, {secs} s per variant, {} CPUs",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    let results = vec![
        naive(secs),
        runner(
            "runner (defaults: FIFO if permitted, spin 50 us)",
            LoopOptions::default(),
            secs,
        ),
        runner(
            "runner, no spin",
            LoopOptions {
                spin: Duration::ZERO,
                ..LoopOptions::default()
            },
            secs,
        ),
        runner(
            "runner, no spin, no FIFO",
            LoopOptions {
                spin: Duration::ZERO,
                fifo_priority: None,
                lock_memory: false,
            },
            secs,
        ),
    ];
    println!(
        "{:<52} {:>9} {:>9} {:>10} {:>11} {:>8} {:>9} {:>5}",
        "variant", "p50 us", "p99 us", "max us", "rate Hz", "overrun", "cpu %", "fifo"
    );
    for r in &results {
        println!(
            "{:<52} {:>9.2} {:>9.2} {:>10.1} {:>11.3} {:>8} {:>9.2} {:>5}",
            r.label,
            r.jitter.p50,
            r.jitter.p99,
            r.jitter.max,
            r.mean_rate,
            r.overruns,
            100.0 * r.cpu_s / secs,
            r.realtime
        );
        let _ = r.cycles;
    }
    let (plain, run) = (&results[0], &results[1]);
    println!(
        "ratio plain/runner(defaults): p50 {:.1}x  p99 {:.1}x  max {:.1}x; rate error plain {:+.3} %, runner {:+.4} %",
        plain.jitter.p50 / run.jitter.p50,
        plain.jitter.p99 / run.jitter.p99,
        plain.jitter.max / run.jitter.max,
        100.0 * (plain.mean_rate / RATE - 1.0),
        100.0 * (run.mean_rate / RATE - 1.0)
    );
}
