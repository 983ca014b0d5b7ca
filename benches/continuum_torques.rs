//! Per-cycle time of the continuum cut wrenches + truss projection (issue 4 §5) for n = 10, 100, 1000, 10000:
//! arc closed form serial, closed form on the persistent pool (2 threads = this machine's cores), generic
//! quadrature (same arc, 8×8 rule per unit s, ≥ 1 panel per module), and the Newton–Euler reference. Criterion
//! measures each case; a summary table (medians of `CONTINUUM_BENCH_REPS` timed repetitions, default 200) then
//! prints ns per module, the ratios continuum/Newton–Euler and serial/parallel, and the continuum-vs-chain error;
//! then the spatial form (paper 002 §2.3.2: a 4-coefficient modal SE(3) backbone, exact jets, Stewart projection)
//! against its finite-difference reference (five frame passes), same run.

use continuum_control::model::backbone::arc::Arc;
use continuum_control::model::dynamics::{DynamicsConfig, MassModel, Payload, PlanarDynamics};
use criterion::{BenchmarkId, Criterion};
use nalgebra::{SVector, Vector2};
use std::hint::black_box;
use std::time::{Duration, Instant};

type V2 = SVector<f64, 2>;
const NS: [usize; 4] = [10, 100, 1000, 10_000];

fn workspace(n: usize, threads: usize) -> PlanarDynamics {
    let mut mass = MassModel::uniform(2.0, Vector2::new(0.0, -9.81)).unwrap();
    mass.payload = Payload {
        mass: 0.2,
        inertia: 0.001,
    };
    let mut cfg = DynamicsConfig::new(n, mass);
    cfg.threads = threads;
    PlanarDynamics::new(cfg).unwrap()
}

fn setpoint(k: usize) -> (V2, V2, V2) {
    (
        V2::new(1.3 + 1e-6 * k as f64, 1.1),
        V2::new(0.7, -0.4),
        V2::new(2.0, 1.5),
    )
}

#[derive(Clone, Copy)]
enum Case {
    ClosedSerial,
    ClosedParallel,
    Quadrature,
    NewtonEuler,
}

fn step(d: &mut PlanarDynamics, arc: &Arc, case: Case, k: usize) {
    let (a, ad, add) = setpoint(k);
    let r = match case {
        Case::ClosedSerial | Case::ClosedParallel => d.compute_arc(arc, &a, &ad, &add),
        Case::Quadrature => d.compute(arc, &a, &ad, &add),
        Case::NewtonEuler => d.compute_newton_euler(arc, &a, &ad, &add),
    };
    black_box(r.unwrap());
}

fn median_us(d: &mut PlanarDynamics, arc: &Arc, case: Case, reps: usize) -> f64 {
    let mut t = Vec::with_capacity(reps);
    for k in 0..reps + 5 {
        let t0 = Instant::now();
        step(d, arc, case, k);
        if k >= 5 {
            t.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() {
    let arc = Arc::new();
    let cases = [
        ("closed_serial", Case::ClosedSerial, 1),
        ("closed_parallel2", Case::ClosedParallel, 2),
        ("quadrature", Case::Quadrature, 1),
        ("newton_euler", Case::NewtonEuler, 1),
    ];
    let mut c = Criterion::default()
        .configure_from_args()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_millis(1500));
    {
        let mut g = c.benchmark_group("continuum_torques");
        for &n in &NS {
            for &(name, case, threads) in &cases {
                let mut d = workspace(n, threads);
                let mut k = 0;
                g.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
                    b.iter(|| {
                        k += 1;
                        step(&mut d, &arc, case, k)
                    })
                });
            }
        }
        g.finish();
    }
    c.final_summary();

    let reps = std::env::var("CONTINUUM_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    println!("\nmedians of {reps} cycles (µs per cycle; ns per module in parentheses); error = max over cuts of |continuum − chain| / max |chain|");
    println!(
        "{:>6} {:>20} {:>20} {:>20} {:>20} {:>8} {:>8} {:>8} {:>10} {:>10}",
        "n",
        "closed serial",
        "closed par(2)",
        "quadrature",
        "newton-euler",
        "cf/NE",
        "quad/NE",
        "ser/par",
        "err F",
        "err M"
    );
    for &n in &NS {
        let mut t = [0.0; 4];
        for (j, &(_, case, threads)) in cases.iter().enumerate() {
            let mut d = workspace(n, threads);
            t[j] = median_us(
                &mut d,
                &arc,
                case,
                if n >= 10_000 && j == 2 {
                    reps.min(30)
                } else {
                    reps
                },
            );
        }
        let mut d = workspace(n, 1);
        let (a, ad, add) = setpoint(0);
        let cf = d.compute_arc(&arc, &a, &ad, &add).unwrap().to_vec();
        let ne = d
            .compute_newton_euler(&arc, &a, &ad, &add)
            .unwrap()
            .to_vec();
        let (mut ef, mut em, mut sf, mut sm) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for (x, y) in cf.iter().zip(&ne) {
            ef = ef.max((x.force - y.force).norm());
            em = em.max((x.moment - y.moment).abs());
            sf = sf.max(y.force.norm());
            sm = sm.max(y.moment.abs());
        }
        let per = |us: f64| format!("{us:>9.2} ({:>7.1})", us * 1e3 / n as f64);
        println!(
            "{n:>6} {:>20} {:>20} {:>20} {:>20} {:>8.2} {:>8.2} {:>8.2} {:>10.3e} {:>10.3e}",
            per(t[0]),
            per(t[1]),
            per(t[2]),
            per(t[3]),
            t[0] / t[3],
            t[2] / t[3],
            t[0] / t[1],
            ef / sf,
            em / sm
        );
    }
    spatial_table();
}

/// Spatial dynamics per cycle: exact jets (`compute`) vs the five-pass finite-difference reference.
fn spatial_table() {
    use continuum_control::model::backbone::modal::ModeFamily;
    use continuum_control::model::backbone::spatial::SpatialModal;
    use continuum_control::model::backbone::Quadrature;
    use continuum_control::model::dynamics::spatial::{
        SpatialDynamics, SpatialDynamicsConfig, SpatialMassModel, StewartConfig,
    };
    use continuum_control::model::dynamics::Density;
    use nalgebra::Vector3;
    let reps: usize = std::env::var("CONTINUUM_BENCH_REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    println!("\nspatial (4 modal coefficients, Stewart modules): µs per cycle (ns per module)");
    println!(
        "{:>6} {:>20} {:>20} {:>8} {:>20} {:>8}",
        "n", "exact jets", "FD reference", "FD/exact", "exact, 2 threads", "ser/par"
    );
    for n in [10usize, 100, 300, 1000] {
        let sp = SpatialModal::<4>::new(ModeFamily::Legendre, 1, ModeFamily::Legendre, 64).unwrap();
        let make = || {
            SpatialDynamics::<4>::new(SpatialDynamicsConfig {
                modules: n,
                mass: SpatialMassModel {
                    density: Density::uniform(2.0).unwrap(),
                    payload_mass: 0.1,
                    gravity: Vector3::new(0.0, 0.0, -9.81),
                    external_load: Vector3::zeros(),
                },
                stewart: StewartConfig::default(),
                quadrature: Quadrature::new(8, 4).unwrap(),
                fd_step: 2e-3,
            })
            .unwrap()
        };
        let mut s = make();
        let mut sp2 = make().with_threads(2).unwrap();
        let v = |x: f64| SVector::<f64, 4>::new(0.3 * x, -0.2 * x, 0.5 * x, 0.05 * x);
        let mut time = |fd: bool| {
            let mut t = Vec::with_capacity(reps);
            for k in 0..reps + 5 {
                let a = v(1.0 + 1e-6 * k as f64);
                let t0 = Instant::now();
                if fd {
                    black_box(
                        s.compute_finite_difference(&sp, &a, &v(0.5), &v(2.0))
                            .unwrap(),
                    );
                } else {
                    black_box(s.compute(&sp, &a, &v(0.5), &v(2.0)).unwrap());
                }
                if k >= 5 {
                    t.push(t0.elapsed().as_secs_f64() * 1e6);
                }
            }
            t.sort_by(f64::total_cmp);
            t[t.len() / 2]
        };
        let (ex, fd) = (time(false), time(true));
        let par = {
            let mut t = Vec::with_capacity(reps);
            for k in 0..reps + 5 {
                let a = v(1.0 + 1e-6 * k as f64);
                let t0 = Instant::now();
                black_box(sp2.compute(&sp, &a, &v(0.5), &v(2.0)).unwrap());
                if k >= 5 {
                    t.push(t0.elapsed().as_secs_f64() * 1e6);
                }
            }
            t.sort_by(f64::total_cmp);
            t[t.len() / 2]
        };
        let per = |us: f64| format!("{us:>9.2} ({:>7.1})", us * 1e3 / n as f64);
        println!(
            "{n:>6} {:>20} {:>20} {:>8.2} {:>20} {:>8.2}",
            per(ex),
            per(fd),
            fd / ex,
            per(par),
            ex / par
        );
    }
}
