//! One shoulder controller update: FK (warm-started Gauss–Newton) + dynamics + force distribution.
//!
//! Reference in the same run: the same computed-torque update written the generic way — dynamically sized
//! matrices and SVD pseudo-inverses (`DMatrix::pseudo_inverse`) for the Gauss–Newton steps, the rate estimate
//! and the force distribution — as a library user would without our fixed-size normal-equation kernels.
//! Its forces are checked against ours before timing, so both compute the same thing.

use continuum_control::control::shoulder::{
    ShoulderController, ShoulderControllerConfig, ShoulderMeasurement, ShoulderMode, ShoulderOutput,
};
use continuum_control::math::Vec3;
use continuum_control::model::shoulder::dynamics_terms;
use continuum_control::model::shoulder::{lengths_and_jacobian, ShoulderModel};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{DMatrix, DVector};

/// The reference update (computed torque with the Eq 42 gain rule and null-space preload), generic style.
fn reference_update(
    model: &ShoulderModel,
    cfg: &ShoulderControllerConfig,
    sp: &continuum_control::control::shoulder::ShoulderSetpoint,
    meas: &ShoulderMeasurement,
    estimate: &mut Vec3,
) -> DVector<f64> {
    let mut th = *estimate;
    for _ in 0..30 {
        let (l, j) = lengths_and_jacobian(model, &th);
        let jd = DMatrix::from_column_slice(4, 3, j.as_slice());
        let r = DVector::from_column_slice((meas.lengths - l).as_slice());
        let step = jd.pseudo_inverse(1e-12).unwrap() * r;
        th += Vec3::new(step[0], step[1], step[2]);
        if step.norm() < 1e-12 {
            break;
        }
    }
    *estimate = th;
    let (_, j) = lengths_and_jacobian(model, &th);
    let jd = DMatrix::from_column_slice(4, 3, j.as_slice());
    let qd = jd.clone().pseudo_inverse(1e-12).unwrap()
        * DVector::from_column_slice(meas.rates.as_slice());
    let qd = Vec3::new(qd[0], qd[1], qd[2]);
    let t = dynamics_terms(model, &th, &qd);
    let e = sp.angles - th;
    let ed = sp.rates - qd;
    let tau = t.m * sp.accelerations + e * cfg.kp + ed * cfg.kv + t.n;
    let jt = jd.transpose();
    let jtp = jt.clone().pseudo_inverse(1e-12).unwrap();
    let p = DMatrix::identity(4, 4) - &jtp * &jt;
    let f = jtp * DVector::from_column_slice(tau.as_slice())
        + p * DVector::from_column_slice(cfg.preload.as_slice());
    f.map(|x| x.clamp(cfg.force_min, cfg.force_max))
}

/// The benchmarked input: the default trajectory at t = 2.3 s, a measurement slightly off it (a typical
/// tracking error, noise-free), as two consecutive 1 ms samples alternated so FK is warm-started one period back
/// as in the loop.
fn scenario(
    cfg: &ShoulderControllerConfig,
    model: &ShoulderModel,
) -> (
    continuum_control::control::shoulder::ShoulderSetpoint,
    [ShoulderMeasurement; 2],
) {
    let sp = cfg.trajectory.setpoint(2.3);
    let meas_at = |th: Vec3| {
        let (l, j) = lengths_and_jacobian(model, &th);
        ShoulderMeasurement {
            lengths: l,
            rates: j * sp.rates,
            forces: Default::default(),
        }
    };
    let th = sp.angles + Vec3::new(1e-3, -2e-3, 1.5e-3);
    (sp, [meas_at(th), meas_at(th + sp.rates * 1e-3)])
}

fn bench(c: &mut Criterion) {
    let cfg = ShoulderControllerConfig::default();
    let model = ShoulderModel::default();
    let (sp, meas) = scenario(&cfg, &model);
    for (name, mode) in [
        ("shoulder_update_ct", ShoulderMode::ComputedTorque),
        ("shoulder_update_pd", ShoulderMode::Pd),
    ] {
        let mut ctl = ShoulderController::new(ShoulderControllerConfig { mode, ..cfg }).unwrap();
        let mut out = ShoulderOutput::default();
        c.bench_function(name, |b| {
            let mut k = 0usize;
            b.iter(|| {
                k ^= 1;
                ctl.update(black_box(&sp), black_box(&meas[k]), &mut out)
                    .unwrap();
                black_box(out.forces)
            })
        });
    }
}

fn bench_reference(c: &mut Criterion) {
    let cfg = ShoulderControllerConfig::default();
    let model = ShoulderModel::default();
    let (sp, meas) = scenario(&cfg, &model);
    // same answer as ours first
    let mut ctl = ShoulderController::new(cfg).unwrap();
    let mut out = ShoulderOutput::default();
    let mut est = sp.angles;
    ctl.reset(sp.angles);
    ctl.update(&sp, &meas[0], &mut out).unwrap();
    let f = reference_update(&model, &cfg, &sp, &meas[0], &mut est);
    for i in 0..4 {
        assert!(
            (f[i] - out.forces[i]).abs() < 1e-6 * (1.0 + out.forces[i].abs()),
            "reference differs: {f} vs {}",
            out.forces
        );
    }
    c.bench_function("reference_update_ct_dynamic_svd", |b| {
        let mut k = 0usize;
        b.iter(|| {
            k ^= 1;
            black_box(reference_update(
                &model,
                &cfg,
                black_box(&sp),
                black_box(&meas[k]),
                &mut est,
            ))
        })
    });
}

criterion_group!(benches, bench, bench_reference);
criterion_main!(benches);
