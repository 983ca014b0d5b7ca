//! Snake plant step time: one 1 ms control period at n = 10, 100, 1000 modules, single core, default plates,
//! gravity, a constant command.
//! - `snake_step_1ms`: 0.1 m modules (length 0.1·n), the default 0.2 ms RK4 substep (5 substeps, 20 force
//!   evaluations). The goal is ≤ 0.5 ms at n = 1000. `step+measure` adds the noisy sensor sample (3 Gaussian
//!   draws per leg).
//! - `snake_step_1ms_unit_length`: the 1 m backbone the setpoint and torque nodes assume, with the largest step
//!   the stability bound allows (capped at the default): the shorter modules shrink it (n = 1000: 98 µs, 11
//!   substeps, 44 force evaluations) — what `fake_hardware` costs at that n.

use continuum_control::sim::snake::{SnakePlant, SnakePlantConfig};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::hint::black_box;

fn step(c: &mut Criterion) {
    let mut g = c.benchmark_group("snake_step_1ms");
    for n in [10usize, 100, 1000] {
        let cfg = SnakePlantConfig {
            modules: n,
            length: 0.1 * n as f64,
            ..Default::default()
        };
        let mut p = SnakePlant::new(cfg).unwrap();
        let cmd: Vec<f64> = (0..3 * n).map(|k| (k as f64).sin()).collect();
        g.bench_with_input(BenchmarkId::new("step", n), &n, |b, _| {
            b.iter(|| p.step(1e-3, black_box(&cmd)).unwrap())
        });
        g.bench_with_input(BenchmarkId::new("step+measure", n), &n, |b, _| {
            b.iter(|| {
                p.step(1e-3, black_box(&cmd)).unwrap();
                black_box(p.measure().lengths[0])
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("snake_step_1ms_unit_length");
    for n in [10usize, 100, 1000] {
        let mut cfg = SnakePlantConfig {
            modules: n,
            ..Default::default()
        };
        cfg.step = cfg.step.min(cfg.max_stable_step());
        let mut p = SnakePlant::new(cfg).unwrap();
        let cmd: Vec<f64> = (0..3 * n).map(|k| (k as f64).sin()).collect();
        g.bench_with_input(BenchmarkId::new("step", n), &n, |b, _| {
            b.iter(|| p.step(1e-3, black_box(&cmd)).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
