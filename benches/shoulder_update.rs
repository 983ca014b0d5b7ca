//! One shoulder controller update: FK (warm-started Gauss–Newton) + dynamics + force distribution.

use continuum_control::control::shoulder::{
    ShoulderController, ShoulderControllerConfig, ShoulderMeasurement, ShoulderMode, ShoulderOutput,
};
use continuum_control::math::Vec3;
use continuum_control::model::shoulder::{lengths_and_jacobian, ShoulderModel};
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn bench(c: &mut Criterion) {
    let cfg = ShoulderControllerConfig::default();
    let model = ShoulderModel::default();
    let sp = cfg.trajectory.setpoint(2.3);
    // Measurement slightly off the setpoint (a typical tracking error), noise-free.
    // Two consecutive 1 ms samples, alternated, so FK is warm-started one period back as in the loop.
    let meas_at = |th: Vec3| {
        let (l, j) = lengths_and_jacobian(&model, &th);
        ShoulderMeasurement {
            lengths: l,
            rates: j * sp.rates,
            forces: Default::default(),
        }
    };
    let th = sp.angles + Vec3::new(1e-3, -2e-3, 1.5e-3);
    let meas = [meas_at(th), meas_at(th + sp.rates * 1e-3)];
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

criterion_group!(benches, bench);
criterion_main!(benches);
