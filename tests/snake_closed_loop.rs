//! The truss snake in closed loop, in process (deterministic): the backbone setpoint generator, the projected
//! continuum torques (control::snake) and the truss-snake plant (sim::snake: n free plates, 3n force-lagged legs),
//! stepped at 1 kHz. What paper 000 promises (§4): with the continuum feed-forward the leg-length tracking on a
//! dynamic manoeuvre under gravity is much better than PD alone with the same gains, and the static sag under
//! gravity is essentially removed. The Newton–Euler feed-forward of the lumped plates (the exact model of this
//! plant) is run beside the continuum one: it bounds what any feed-forward can do here.

use continuum_control::control::snake::{FeedforwardModel, SnakeController, SnakeControllerConfig};
use continuum_control::model::backbone::arc::Arc;
use continuum_control::model::backbone::trajectory::{
    Generator, GoalTiming, Shape, Source, TipPath,
};
use continuum_control::model::backbone::Vec2;
use continuum_control::model::dynamics::Payload;
use continuum_control::sim::snake::{SnakePlant, SnakePlantConfig};

const KP: f64 = 4000.0;
const KD: f64 = 20.0;

fn controller(n: usize, feedforward: bool, model: FeedforwardModel) -> SnakeController {
    let p = SnakePlantConfig::default();
    SnakeController::new(SnakeControllerConfig {
        modules: n,
        width: p.width,
        plate_mass: p.plate_mass * 10.0 / n as f64,
        plate_inertia: p.plate_inertia * 10.0 / n as f64,
        payload: Payload::default(),
        gravity: Vec2::new(p.gravity[0], p.gravity[1]),
        kp: KP,
        kd: KD,
        force_limit: 1000.0,
        feedforward,
        model,
        threads: 1,
        actuator_lag: p.force_time_constant,
        period: 1e-3,
    })
    .unwrap()
}

/// Runs `secs` of closed loop from the generator's start pose; returns (RMS, max) of l_d − l (true lengths) over
/// t ≥ `from`, and the final per-leg errors.
fn run(
    n: usize,
    source: Source,
    feedforward: bool,
    model: FeedforwardModel,
    secs: f64,
    from: f64,
) -> (f64, f64, Vec<f64>) {
    let shape = Shape::Arc(Arc::new());
    let mut gen = Generator::new(shape.clone(), source, GoalTiming::default()).unwrap();
    let a0 = gen.current().a;
    let mut plant = SnakePlant::new(SnakePlantConfig {
        modules: n,
        initial_coeffs: a0,
        step: 2e-4 * (10.0 / n as f64).min(1.0),
        // the same robot (2 kg in plates) cut into n modules
        plate_mass: SnakePlantConfig::default().plate_mass * 10.0 / n as f64,
        plate_inertia: SnakePlantConfig::default().plate_inertia * 10.0 / n as f64,
        length_noise: 0.0,
        rate_noise: 0.0,
        force_noise: 0.0,
        ..SnakePlantConfig::default()
    })
    .unwrap();
    let mut ctl = controller(n, feedforward, model);
    let mut cmd = vec![0.0; 3 * n];
    let (mut sq, mut cnt, mut mx) = (0.0, 0usize, 0.0f64);
    let dt = 1e-3;
    let steps = (secs / dt).round() as usize;
    let mut last = vec![];
    for k in 0..steps {
        let sp = *gen.step(if k == 0 { 0.0 } else { dt });
        let m = plant.measure();
        let (l, r) = (m.lengths.to_vec(), m.rates.to_vec());
        ctl.update(gen.shape(), &sp, &l, &r, &mut cmd).unwrap();
        if k == 0 {
            // the hardware holds its brake until the first command and starts its force loops on it
            plant.set_actuator_forces(&cmd).unwrap();
        }
        let t = k as f64 * dt;
        if t >= from {
            let e: Vec<f64> = ctl
                .desired_lengths()
                .iter()
                .zip(plant.leg_lengths())
                .map(|(d, l)| d - l)
                .collect();
            for v in &e {
                sq += v * v;
                mx = mx.max(v.abs());
            }
            cnt += e.len();
            last = e;
        }
        plant.step(dt, &cmd).unwrap();
    }
    ((sq / cnt as f64).sqrt(), mx, last)
}

fn circle() -> Source {
    // a fast tip circle: r = 0.1 m at 1 revolution per s (tip speed 0.63 m/s, 3.9 m/s²), ramped in over 1 s;
    // every leg stays inside its stroke (0.67 … 0.94 of the straight length, stroke 0.6 … 1.4)
    Source::Tip(TipPath::Circle {
        centre: Vec2::new(0.75, 0.25),
        radius: 0.1,
        period: 1.0,
        phase: 0.0,
        ramp: 1.0,
    })
}

#[test]
fn feedforward_beats_pd_alone_on_a_fast_circle_under_gravity() {
    let (ff, ff_max, _) = run(10, circle(), true, FeedforwardModel::Continuum, 5.0, 2.0);
    let (ne, _, _) = run(10, circle(), true, FeedforwardModel::NewtonEuler, 5.0, 2.0);
    let (pd, pd_max, _) = run(10, circle(), false, FeedforwardModel::Continuum, 5.0, 2.0);
    eprintln!(
        "circle: leg-length RMS  continuum FF {ff:.3e} m (max {ff_max:.3e}) · Newton–Euler FF {ne:.3e} m · \
         PD alone {pd:.3e} m (max {pd_max:.3e}) · PD/FF = {:.1}×",
        pd / ff
    );
    assert!(
        pd / ff >= 3.0,
        "feed-forward must cut the RMS tracking error ≥ 3×: {pd:.3e} vs {ff:.3e}"
    );
    assert!(
        ne < ff,
        "the exact lumped model must track better than its continuum approximation"
    );
}

#[test]
fn static_sag_is_removed_by_the_feedforward() {
    let src = || Source::Static([0.6, 0.9]);
    let (_, ff_max, ff_e) = run(10, src(), true, FeedforwardModel::Continuum, 4.0, 3.0);
    let (_, ne_max, _) = run(10, src(), true, FeedforwardModel::NewtonEuler, 4.0, 3.0);
    let (_, pd_max, _) = run(10, src(), false, FeedforwardModel::Continuum, 4.0, 3.0);
    eprintln!(
        "static sag (max |l_d − l| over the 4th second): PD alone {pd_max:.3e} m · continuum FF {ff_max:.3e} m · \
         Newton–Euler FF {ne_max:.3e} m · PD/FF = {:.0}×",
        pd_max / ff_max
    );
    // PD alone cannot hold the arm (its base stiffness kp·w²/2 = 20 N·m/rad against a 8 N·m gravity moment): it
    // sags by centimetres; the exact (Newton–Euler) feed-forward balances the plates exactly (the statics of the
    // lumped plates, checked in tests/dynamics.rs), the continuum to its O(1/n) model error
    assert!(
        pd_max > 5e-3,
        "PD alone should sag visibly, got {pd_max:.3e} m"
    );
    assert!(ne_max < 1e-9, "Newton–Euler FF sag {ne_max:.3e} m");
    assert!(
        ff_max < 0.2 * pd_max,
        "continuum FF sag {ff_max:.3e} vs PD {pd_max:.3e}"
    );
    // the continuum's residual sag is its model error (uniform ρ against plates lumped at s = i/n; the cut loads
    // converge as O(1/n), tests/dynamics.rs): the same 2 kg robot cut into twice the modules sags less
    let (_, ff20, _) = run(20, src(), true, FeedforwardModel::Continuum, 4.0, 3.0);
    eprintln!(
        "continuum FF sag n = 10: {ff_max:.3e} m, n = 20: {ff20:.3e} m (ratio {:.2})",
        ff_max / ff20
    );
    assert!(
        ff_max / ff20 > 1.3,
        "continuum sag should shrink with n: {ff_max:.3e} → {ff20:.3e}"
    );
    assert!(ff_e.iter().all(|v| v.is_finite()));
}
