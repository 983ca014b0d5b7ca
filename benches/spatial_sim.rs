//! Spatial plant step time (`sim::spatial`): one 1 ms control period of the default spatial snake (n = 20 Stewart
//! modules, 120 legs, the default 200 µs RK4 substep checked against the linearised chain: 5 substeps, 20 force
//! evaluations), holding the static load of its initial pose (the plate chain's exact holding forces,
//! `HelixDynamics::compute_newton_euler`), single core; `step+measure` adds the noisy sensor sample;
//! `step_gershgorin` is the same period at the configuration-independent bound's 50 µs step (the previous default,
//! 20 substeps), for the ratio in one run.

use continuum_control::math::Vec3;
use continuum_control::model::backbone::helix::{Helix, HelixCoeffs};
use continuum_control::model::dynamics::helix::{HelixDynamics, HelixDynamicsConfig};
use continuum_control::model::dynamics::spatial::SpatialMassModel;
use continuum_control::model::dynamics::Density;
use continuum_control::sim::spatial::{SpatialPlant, SpatialPlantConfig};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::hint::black_box;

fn holding(cfg: &SpatialPlantConfig) -> Vec<f64> {
    let n = cfg.modules;
    let mut d = HelixDynamics::new(HelixDynamicsConfig {
        modules: n,
        mass: SpatialMassModel {
            density: Density::uniform(n as f64 * cfg.plate_mass).unwrap(),
            payload_mass: 0.0,
            gravity: Vec3::from(cfg.gravity),
            external_load: Vec3::zeros(),
        },
        stewart: cfg.stewart,
    })
    .unwrap();
    let a = HelixCoeffs::from(cfg.initial_coeffs);
    let z = HelixCoeffs::zeros();
    d.compute_newton_euler(&Helix, &a, &z, &z).unwrap();
    d.member_forces().to_vec()
}

fn step(c: &mut Criterion) {
    let mut g = c.benchmark_group("spatial_step_1ms");
    {
        let n = 20usize;
        let cfg = SpatialPlantConfig {
            modules: n,
            initial_coeffs: [0.0, 0.2, -0.4, 0.0],
            ..Default::default()
        };
        let mut p = SpatialPlant::new(cfg).unwrap();
        let cmd = holding(&cfg);
        p.set_actuator_forces(&cmd).unwrap();
        g.bench_with_input(BenchmarkId::new("step", n), &n, |b, _| {
            b.iter(|| p.step(1e-3, black_box(&cmd)).unwrap())
        });
        let mut slow = SpatialPlant::new(SpatialPlantConfig {
            step: cfg.conservative_stable_step().min(5e-5),
            ..cfg
        })
        .unwrap();
        slow.set_actuator_forces(&cmd).unwrap();
        g.bench_with_input(BenchmarkId::new("step_gershgorin", n), &n, |b, _| {
            b.iter(|| slow.step(1e-3, black_box(&cmd)).unwrap())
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
