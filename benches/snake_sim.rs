//! Snake plant step time (one 1 ms control period = 4 RK4 substeps of 0.25 ms, 16 force evaluations) at n = 10,
//! 100, 1000 modules (0.1 m modules, default plates, gravity, a constant command), single core. The goal is a step
//! well under the 1 ms control period at n = 1000. `step+measure` adds the noisy
//! sensor sample (3 Gaussian draws per leg).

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
}

criterion_group!(benches, step);
criterion_main!(benches);
