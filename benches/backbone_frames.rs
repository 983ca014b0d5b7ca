//! Module-boundary frames and truss leg lengths per control cycle for n = 10, 100, 1000, 10000 modules
//! (issue [backbone] §6): median time per cycle and per module, frames and legs serial and parallel (the persistent
//! worker pool with 2 threads, this machine's cores; same run), for the closed-form `arc` and the quadrature-based
//! `bessel` parametrization. Prints a table.
//! `BACKBONE_BENCH_REPS` sets the repetitions per case (default 200).

use continuum_control::model::backbone::arc::Arc;
use continuum_control::model::backbone::bessel::Bessel;
use continuum_control::model::backbone::fit::{
    module_frames_parallel, truss_leg_lengths, truss_leg_lengths_parallel,
};
use continuum_control::model::backbone::{Frame2, PlanarBackbone, Vec2};
use continuum_control::model::pool::WorkerPool;
use nalgebra::{Isometry2, SVector};
use std::hint::black_box;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn case<B: PlanarBackbone<2> + Sync>(
    name: &str,
    b: &B,
    a: SVector<f64, 2>,
    n: usize,
    reps: usize,
    pool: &WorkerPool,
) {
    let mut frames = vec![
        Frame2 {
            position: Vec2::zeros(),
            theta: 0.0
        };
        n + 1
    ];
    let mut iso = vec![Isometry2::identity(); n + 1];
    let mut legs = vec![0.0; 3 * n];
    let mut seg = vec![Vec2::zeros(); n];
    let (mut tf, mut ts, mut tp, mut tfp) = (vec![], vec![], vec![], vec![]);
    for r in 0..reps + 5 {
        let a = a + SVector::<f64, 2>::new(1e-6 * r as f64, 0.0);
        let t0 = Instant::now();
        b.module_frames(&a, &mut frames).unwrap();
        for (i, f) in frames.iter().enumerate() {
            iso[i] = f.isometry();
        }
        let t1 = Instant::now();
        truss_leg_lengths(&iso, 0.05, &mut legs).unwrap();
        let t2 = Instant::now();
        truss_leg_lengths_parallel(&iso, 0.05, &mut legs, pool).unwrap();
        let t3 = Instant::now();
        module_frames_parallel(b, &a, &mut frames, &mut seg, pool).unwrap();
        let t4 = Instant::now();
        black_box(&legs);
        black_box(&frames);
        if r >= 5 {
            tf.push((t1 - t0).as_secs_f64() * 1e6);
            ts.push((t2 - t1).as_secs_f64() * 1e6);
            tp.push((t3 - t2).as_secs_f64() * 1e6);
            tfp.push((t4 - t3).as_secs_f64() * 1e6);
        }
    }
    let (f, s, p, fp) = (median(tf), median(ts), median(tp), median(tfp));
    println!(
        "{name:<7} n={n:<6} frames {f:>10.2} µs ({:>7.1} ns/module) parallel(2) {fp:>10.2} µs ({:>5.2}×)  \
         legs {s:>9.2} µs ({:>5.1} ns/module) parallel(2) {p:>9.2} µs ({:>5.2}×)",
        f * 1e3 / n as f64,
        f / fp,
        s * 1e3 / n as f64,
        s / p
    );
}

fn main() {
    let reps = std::env::var("BACKBONE_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let pool = WorkerPool::new(1);
    for n in [10, 100, 1000, 10000] {
        case(
            "arc",
            &Arc::new(),
            SVector::<f64, 2>::new(1.3, 1.05),
            n,
            reps,
            &pool,
        );
    }
    for n in [10, 100, 1000, 10000] {
        case(
            "bessel",
            &Bessel::new(),
            SVector::<f64, 2>::new(0.9, 0.4),
            n,
            reps.min(50),
            &pool,
        );
    }
}
