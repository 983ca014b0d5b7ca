//! Closed-loop physics checks of the hydraulic shoulder (paper 004 §VII): controller + plant in process
//! at 1 kHz with 2 ms hydraulic force lag and LVDT noise, the default multi-sine trajectory, same gains.

use continuum_control::control::shoulder::{
    ShoulderController, ShoulderControllerConfig, ShoulderMode, ShoulderOutput,
};
use continuum_control::math::Vec4;
use continuum_control::sim::shoulder::{ShoulderPlant, ShoulderPlantConfig};

struct Run {
    rms: f64,
    max: f64,
    faults: usize,
    saturated: usize,
}

/// Run `duration` s at 1 kHz; RMS/max of the *true* orientation error |θd − θ| after the 1 s ramp.
fn run(mode: ShoulderMode, plant_cfg: ShoulderPlantConfig, duration: f64) -> Run {
    let cfg = ShoulderControllerConfig {
        mode,
        ..Default::default()
    };
    let mut ctl = ShoulderController::new(cfg).unwrap();
    let mut plant = ShoulderPlant::new(plant_cfg).unwrap();
    let dt = 1e-3;
    let n = (duration / dt).round() as usize;
    let mut out = ShoulderOutput::default();
    let (mut sum2, mut count, mut max) = (0.0, 0usize, 0.0f64);
    let (mut faults, mut saturated) = (0, 0);
    for k in 0..n {
        let t = k as f64 * dt;
        let meas = plant.measure();
        ctl.update_from_trajectory(t, &meas, &mut out).unwrap();
        faults += out.lvdt_fault as usize;
        saturated += out.saturated as usize;
        let sp = cfg.trajectory.setpoint(t);
        if t >= 1.0 {
            let e = (sp.angles - plant.angles()).norm();
            sum2 += e * e;
            count += 1;
            max = max.max(e);
        }
        plant.step(dt, &out.forces);
        assert!(plant.angles().iter().all(|x| x.is_finite()));
    }
    Run {
        rms: (sum2 / count as f64).sqrt(),
        max,
        faults,
        saturated,
    }
}

#[test]
fn computed_torque_beats_pd_by_5x() {
    let plant = ShoulderPlantConfig::default();
    let ct = run(ShoulderMode::ComputedTorque, plant, 10.0);
    let pd = run(ShoulderMode::Pd, plant, 10.0);
    eprintln!(
        "nominal plant: CT rms {:.3e} rad (max {:.3e}), PD rms {:.3e} rad (max {:.3e}), ratio {:.1}; faults {}/{}, saturated {}/{}",
        ct.rms, ct.max, pd.rms, pd.max, pd.rms / ct.rms, ct.faults, pd.faults, ct.saturated, pd.saturated
    );
    assert_eq!(ct.faults + pd.faults, 0, "false LVDT fault alarms");
    assert!(pd.rms > 5.0 * ct.rms, "CT {} vs PD {}", ct.rms, pd.rms);
}

#[test]
fn computed_torque_bounded_under_mass_mismatch_and_damping() {
    let plant = ShoulderPlantConfig {
        mass_scale: 1.2,
        ..Default::default()
    };
    let ct = run(ShoulderMode::ComputedTorque, plant, 10.0);
    let pd = run(ShoulderMode::Pd, plant, 10.0);
    eprintln!(
        "mass x1.2: CT rms {:.3e} rad (max {:.3e}), PD rms {:.3e} rad, ratio {:.1}",
        ct.rms,
        ct.max,
        pd.rms,
        pd.rms / ct.rms
    );
    // Uniformly ultimately bounded (Theorem, Eq 43): the error stays small relative to the motion
    // amplitude (0.4 rad) and below PD's.
    assert!(ct.max < 0.05, "CT max error {}", ct.max);
    assert!(ct.rms < pd.rms);
    let plant = ShoulderPlantConfig {
        mass_scale: 1.2,
        leg_damping: 20.0,
        ..Default::default()
    };
    let ct = run(ShoulderMode::ComputedTorque, plant, 10.0);
    eprintln!(
        "mass x1.2 + 20 N·s/m leg damping: CT rms {:.3e} rad (max {:.3e})",
        ct.rms, ct.max
    );
    assert!(ct.max < 0.05);
}

#[test]
fn lvdt_offset_raises_fault_in_closed_loop() {
    let plant = ShoulderPlantConfig {
        length_offset: Vec4::new(0.0, 3e-3, 0.0, 0.0),
        ..Default::default()
    };
    let cfg = ShoulderControllerConfig::default();
    let mut ctl = ShoulderController::new(cfg).unwrap();
    let mut p = ShoulderPlant::new(plant).unwrap();
    let mut out = ShoulderOutput::default();
    let mut faults = 0;
    for k in 0..500 {
        let meas = p.measure();
        ctl.update_from_trajectory(k as f64 * 1e-3, &meas, &mut out)
            .unwrap();
        faults += out.lvdt_fault as usize;
        p.step(1e-3, &out.forces);
    }
    assert!(faults > 450, "only {faults}/500 periods flagged");
}

#[test]
fn closed_loop_is_deterministic() {
    let a = run(
        ShoulderMode::ComputedTorque,
        ShoulderPlantConfig::default(),
        2.0,
    );
    let b = run(
        ShoulderMode::ComputedTorque,
        ShoulderPlantConfig::default(),
        2.0,
    );
    assert_eq!(a.rms.to_bits(), b.rms.to_bits());
}
