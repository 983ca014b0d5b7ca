//! The spatial snake in closed loop, in process (deterministic): the helix setpoint generator (a 3-D tip circle),
//! the projected continuum torques (control::spatial: helix closed form + PD on the 6n leg lengths) and the spatial
//! plant (sim::spatial: n free 6-DOF plates on 6n force-lagged legs), stepped at 1 kHz with one period of
//! transport delay (the command computed from the state of step k acts over step k + 1, as over DDS). Paper 000 §4
//! promises, and this checks in 3-D: with the continuum feed-forward the leg-length tracking of a dynamic manoeuvre
//! under gravity is much better than PD alone with the same gains. The Newton–Euler feed-forward of the point-mass
//! plates runs beside it (the exact model of this plant but for the plates' rotary inertia).

use continuum_control::control::spatial::{
    FeedforwardModel, SpatialController, SpatialControllerConfig, SpatialSetpoint,
};
use continuum_control::math::Vec3;
use continuum_control::model::backbone::helix_path::{HelixGenerator, Source3, TipPath3};
use continuum_control::model::backbone::trajectory::GoalTiming;
use continuum_control::sim::spatial::{SpatialPlant, SpatialPlantConfig};

const KP: f64 = 2000.0;
const KD: f64 = 15.0;

/// The default circle of config/spatial.yaml: the tip circles the +x axis at 0.25 m, one turn per `period` s.
fn circle(period: f64) -> Source3 {
    Source3::Tip(TipPath3::Circle {
        centre: Vec3::new(0.9, 0.0, 0.0),
        radius: 0.25,
        normal: Vec3::x(),
        period,
        phase: 0.0,
        ramp: 1.0,
    })
}

/// Runs `secs` of closed loop; returns the RMS of l_d − l (true lengths) over t ≥ `from` and the number of
/// saturated or singular cuts seen.
fn run(
    source: Source3,
    feedforward: bool,
    model: FeedforwardModel,
    secs: f64,
    from: f64,
) -> (f64, u32) {
    let (rms, flags, _) = run_tip(source, feedforward, model, secs, from);
    (rms, flags)
}

/// [`run`] and the largest distance of the last plate's centre from the setpoint tip over t ≥ `from` (m).
fn run_tip(
    source: Source3,
    feedforward: bool,
    model: FeedforwardModel,
    secs: f64,
    from: f64,
) -> (f64, u32, f64) {
    let mut gen = HelixGenerator::new(0.0, [-0.3, 0.3], source, GoalTiming::default()).unwrap();
    let a0 = gen.current().a;
    let pc = SpatialPlantConfig {
        initial_coeffs: [a0[0], a0[1], a0[2], a0[3]],
        length_noise: 0.0,
        rate_noise: 0.0,
        force_noise: 0.0,
        ..SpatialPlantConfig::default()
    };
    let n = pc.modules;
    let mut plant = SpatialPlant::new(pc).unwrap();
    let mut ctl = SpatialController::new(SpatialControllerConfig {
        modules: n,
        stewart: pc.stewart,
        plate_mass: pc.plate_mass,
        payload_mass: 0.0,
        gravity: Vec3::from(pc.gravity),
        kp: KP,
        kd: KD,
        force_limit: pc.stewart.force_limit,
        feedforward,
        model,
    })
    .unwrap();
    let dt = 1e-3;
    let mut cmd = vec![0.0; 6 * n];
    let mut applied = vec![0.0; 6 * n];
    let (mut sq, mut cnt, mut flags, mut tip) = (0.0, 0usize, 0u32, 0.0f64);
    let steps = (secs / dt).round() as usize;
    for k in 0..steps {
        let j = *gen.step(if k == 0 { 0.0 } else { dt });
        let sp = SpatialSetpoint::helix(&j.a, &j.ad, &j.add);
        let (l, r) = (plant.leg_lengths().to_vec(), plant.leg_rates().to_vec());
        let info = ctl.update(&sp, &l, &r, &mut cmd).unwrap();
        flags += info.saturated_cuts + info.singular_cuts;
        if k == 0 {
            // the hardware holds its brake until the first command and starts its force loops on it
            plant.set_actuator_forces(&cmd).unwrap();
            applied.copy_from_slice(&cmd);
        }
        if k as f64 * dt >= from {
            sq += info.length_error_rms * info.length_error_rms;
            cnt += 1;
            let want = continuum_control::model::backbone::helix::Helix.tip(&j.a);
            tip = tip.max((plant.plate_frames()[n].position - want).norm());
        }
        // one period of transport delay: this step runs on the previous command
        plant.step(dt, &applied).unwrap();
        applied.copy_from_slice(&cmd);
    }
    ((sq / cnt as f64).sqrt(), flags, tip)
}

#[test]
fn feedforward_beats_pd_alone_on_a_3d_circle_under_gravity() {
    let (ff, f1, ff_tip) = run_tip(circle(2.0), true, FeedforwardModel::Continuum, 4.0, 1.5);
    let (ne, _, ne_tip) = run_tip(circle(2.0), true, FeedforwardModel::NewtonEuler, 4.0, 1.5);
    let (pd, f2, pd_tip) = run_tip(circle(2.0), false, FeedforwardModel::Continuum, 4.0, 1.5);
    println!(
        "spatial closed loop: largest tip error continuum FF {ff_tip:.3e} m, Newton–Euler FF {ne_tip:.3e} m, PD alone \
         {pd_tip:.3e} m"
    );
    println!(
        "spatial closed loop (3-D tip circle r 0.25 m, 2 s period, gravity −z, kp {KP} kd {KD}): leg-length RMS \
         continuum FF {ff:.3e} m, Newton–Euler FF {ne:.3e} m, PD alone {pd:.3e} m ({:.1}× better with the continuum FF)",
        pd / ff
    );
    assert_eq!((f1, f2), (0, 0), "saturated or singular cuts");
    assert!(
        pd > 3.0 * ff,
        "PD alone {pd:.3e} m vs feed-forward {ff:.3e} m"
    );
    // the point-mass plates are this plant's own model (but for the plates' rotary inertia): it bounds what a
    // feed-forward can do; the continuum differs from it by O(1/n) (its mass starts at the base, the plates' at 1/n)
    assert!(ne < ff, "Newton–Euler {ne:.3e} vs continuum {ff:.3e}");
}

/// The static sag under gravity: holding a bent pose, PD alone leaves the leg error kp⁻¹ × (gravity load); the
/// continuum feed-forward removes all but its O(1/n) difference from the plates (n = 20: the continuum's load
/// moment is ~5 % off the plates', so ≥ 5× less sag), the plate model (exact in statics) all of it.
#[test]
fn static_sag_is_removed_by_the_feedforward() {
    let pose = Source3::Static(nalgebra::Vector4::new(0.0, 0.4, -0.5, 0.0));
    let (ff, _) = run(pose.clone(), true, FeedforwardModel::Continuum, 1.5, 1.0);
    let (ne, _) = run(pose.clone(), true, FeedforwardModel::NewtonEuler, 1.5, 1.0);
    let (pd, _) = run(pose, false, FeedforwardModel::Continuum, 1.5, 1.0);
    println!(
        "spatial static hold: leg-length RMS continuum FF {ff:.3e} m, Newton–Euler FF {ne:.3e} m, PD alone {pd:.3e} m"
    );
    assert!(pd > 1e-4, "PD alone sags {pd:.3e} m");
    assert!(ff < pd / 5.0, "FF {ff:.3e} vs PD {pd:.3e}");
    assert!(
        ne < pd * 1e-3,
        "the plates' exact static load leaves {ne:.3e} m"
    );
}
