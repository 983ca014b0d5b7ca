//! Per-cycle time of the helix cut wrenches + Stewart projection (issue 13 goal: ≤ 100 µs at n = 1000 on one core):
//! the closed form (`HelixDynamics::compute`: module congruence, one 6 × 6 map per cycle), the spatial quadrature
//! on the same constant twist (`SpatialDynamics::compute`, SpatialModal with one constant mode per axis and one ε
//! mode, 64 Magnus steps and 8 panels × 4 Gauss points per unit s with ≥ 1 panel per module — the configuration of
//! the spatial table of `continuum_torques`), and the 3-D point-mass plate-chain Newton–Euler reference
//! (`HelixDynamics::compute_newton_euler`: a closed-form frame jet per module and a general 6 × 6 solve per
//! module). Criterion measures each case; then a table of medians of `CONTINUUM_BENCH_REPS` (default 200) timed
//! cycles per case, all in this run, with the ratios quadrature/closed and Newton–Euler/closed and the relative
//! differences of the wrenches (closed vs quadrature: rounding; closed vs chain: O(1/n)).

use continuum_control::model::backbone::helix::{Helix, HelixCoeffs};
use continuum_control::model::backbone::modal::ModeFamily;
use continuum_control::model::backbone::spatial::SpatialModal;
use continuum_control::model::backbone::Quadrature;
use continuum_control::model::dynamics::helix::{HelixDynamics, HelixDynamicsConfig};
use continuum_control::model::dynamics::spatial::{
    SpatialCutWrench, SpatialDynamics, SpatialDynamicsConfig, SpatialMassModel, StewartConfig,
};
use continuum_control::model::dynamics::Density;
use criterion::{BenchmarkId, Criterion};
use nalgebra::{Vector3, Vector4};
use std::hint::black_box;
use std::time::{Duration, Instant};

const NS: [usize; 3] = [10, 100, 1000];

fn mass() -> SpatialMassModel {
    SpatialMassModel {
        density: Density::uniform(2.0).unwrap(),
        payload_mass: 0.1,
        gravity: Vector3::new(0.0, 0.0, -9.81),
        external_load: Vector3::zeros(),
    }
}

fn setpoint(k: usize) -> (HelixCoeffs, HelixCoeffs, HelixCoeffs) {
    let v = |x: f64| Vector4::new(0.3 * x, -0.2 * x, 0.5 * x, 0.05 * x);
    (v(1.0 + 1e-6 * k as f64), v(0.5), v(2.0))
}

struct Ws {
    helix: HelixDynamics,
    quad: SpatialDynamics<4>,
    sp: SpatialModal<4>,
}

fn ws(n: usize) -> Ws {
    Ws {
        helix: HelixDynamics::new(HelixDynamicsConfig {
            modules: n,
            mass: mass(),
            stewart: StewartConfig::default(),
        })
        .unwrap(),
        quad: SpatialDynamics::<4>::new(SpatialDynamicsConfig {
            modules: n,
            mass: mass(),
            stewart: StewartConfig::default(),
            quadrature: Quadrature::new(8, 4).unwrap(),
            fd_step: 2e-3,
        })
        .unwrap(),
        sp: SpatialModal::<4>::new(ModeFamily::Legendre, 1, ModeFamily::Legendre, 64).unwrap(),
    }
}

#[derive(Clone, Copy)]
enum Case {
    Closed,
    Quadrature,
    NewtonEuler,
}

fn step(w: &mut Ws, case: Case, k: usize) {
    let (a, ad, add) = setpoint(k);
    match case {
        Case::Closed => {
            black_box(w.helix.compute(&Helix, &a, &ad, &add).unwrap());
            black_box(w.helix.member_forces());
        }
        Case::Quadrature => {
            black_box(w.quad.compute(&w.sp, &a, &ad, &add).unwrap());
            black_box(w.quad.member_forces());
        }
        Case::NewtonEuler => {
            black_box(w.helix.compute_newton_euler(&Helix, &a, &ad, &add).unwrap());
            black_box(w.helix.member_forces());
        }
    }
}

fn median_us(w: &mut Ws, case: Case, reps: usize) -> f64 {
    let mut t = Vec::with_capacity(reps);
    for k in 0..reps + 5 {
        let t0 = Instant::now();
        step(w, case, k);
        if k >= 5 {
            t.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn rel(a: &[SpatialCutWrench], b: &[SpatialCutWrench]) -> f64 {
    let s = b
        .iter()
        .map(|c| c.force.norm().max(c.moment.norm()))
        .fold(0.0, f64::max);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x.force - y.force).norm().max((x.moment - y.moment).norm()))
        .fold(0.0, f64::max)
        / s
}

fn main() {
    let cases = [
        ("closed_form", Case::Closed),
        ("quadrature", Case::Quadrature),
        ("newton_euler", Case::NewtonEuler),
    ];
    let mut c = Criterion::default()
        .configure_from_args()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_millis(1500));
    {
        let mut g = c.benchmark_group("helix_torques");
        for &n in &NS {
            for &(name, case) in &cases {
                let mut w = ws(n);
                let mut k = 0;
                g.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
                    b.iter(|| {
                        k += 1;
                        step(&mut w, case, k)
                    })
                });
            }
        }
        g.finish();
    }
    c.final_summary();

    let reps: usize = std::env::var("CONTINUUM_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    println!(
        "\nhelix: medians of {reps} cycles, µs per cycle (ns per module); cut wrenches + Stewart projection, one core"
    );
    println!(
        "{:>6} {:>20} {:>20} {:>20} {:>9} {:>9} {:>10} {:>10}",
        "n",
        "closed form",
        "quadrature",
        "newton-euler",
        "quad/cf",
        "NE/cf",
        "|cf−quad|",
        "|cf−NE|"
    );
    for &n in &NS {
        let mut w = ws(n);
        let t: Vec<f64> = cases
            .iter()
            .map(|&(_, case)| median_us(&mut w, case, reps))
            .collect();
        let (a, ad, add) = setpoint(0);
        let cf = w.helix.compute(&Helix, &a, &ad, &add).unwrap().to_vec();
        let q = w.quad.compute(&w.sp, &a, &ad, &add).unwrap().to_vec();
        let ne = w
            .helix
            .compute_newton_euler(&Helix, &a, &ad, &add)
            .unwrap()
            .to_vec();
        let per = |us: f64| format!("{us:>9.2} ({:>7.1})", us * 1e3 / n as f64);
        println!(
            "{n:>6} {:>20} {:>20} {:>20} {:>9.1} {:>9.2} {:>10.2e} {:>10.2e}",
            per(t[0]),
            per(t[1]),
            per(t[2]),
            t[1] / t[0],
            t[2] / t[0],
            rel(&cf, &q),
            rel(&cf, &ne)
        );
    }
}
