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

/// Tracking error of [`ShoulderLoop`] (the node's whole period: the internal trajectory's clock, the blend, the
/// law) in closed loop, with `loss` % of the states lost at random (a lost state: no period of the loop, the plant
/// holds the previous command, as over a lossy network with the `on_state` trigger). `elapsed_dt`: the loop gets
/// the time since its previous period (what the runner passes: the states' stamps), else the nominal period.
/// RMS of |θd − θ| over the periods that ran, after the 0.5 s blend and the first second.
fn lossy_loop_rms(loss: u64, elapsed_dt: bool) -> f64 {
    use continuum_control::control::shoulder::{
        ShoulderLoop, ShoulderLoopConfig, ShoulderLoopInput, ShoulderLoopOutput,
    };
    use continuum_control::control::Controller;
    let mut ctl = ShoulderLoop::new(ShoulderLoopConfig {
        controller: ShoulderControllerConfig::default(),
        time_scale: 1.0,
        recovery_time: 0.5,
    })
    .unwrap();
    let mut plant = ShoulderPlant::new(ShoulderPlantConfig::default()).unwrap();
    let dt = 1e-3;
    let mut input = ShoulderLoopInput::default();
    let mut out = ShoulderLoopOutput::default();
    let mut rng: u64 = 0x2545_f491_4f6c_dd1d;
    let (mut sum2, mut count, mut since) = (0.0, 0usize, 1u64);
    for k in 0..10_000u64 {
        rng = rng
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let lost = k > 0 && (rng >> 33) % 100 < loss;
        let meas = plant.measure();
        if !lost {
            input.measurement = meas;
            let period = if elapsed_dt { since as f64 * dt } else { dt };
            ctl.update(k as f64 * dt, period, &input, &mut out);
            since = 0;
            if k >= 1000 {
                let e = (out.tracked.angles - plant.angles()).norm();
                sum2 += e * e;
                count += 1;
            }
        }
        since += 1;
        plant.step(dt, &out.control.forces);
    }
    (sum2 / count as f64).sqrt()
}

#[test]
fn lost_states_keep_the_trajectory_on_the_plants_time() {
    let clean = lossy_loop_rms(0, true);
    let lossy = lossy_loop_rms(10, true);
    let nominal_dt = lossy_loop_rms(10, false);
    eprintln!(
        "10 % states lost: RMS {lossy:.3e} rad with the elapsed time per period, {nominal_dt:.3e} with the nominal \
         period; no loss {clean:.3e}"
    );
    // a lost state only delays one command by a period: tracking stays as good as without loss
    assert!(lossy <= 1.5 * clean, "lossy {lossy} vs clean {clean}");
    // the failure this guards against: a trajectory clock that advances one period per period run falls behind
    // the plant by one period per lost state, and the setpoint's rates no longer match its motion
    assert!(
        nominal_dt > 2.0 * lossy,
        "nominal dt {nominal_dt} vs {lossy}"
    );
}
