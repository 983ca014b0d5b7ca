//! Closed loop over real DDS on loopback: `fake_hardware` and `shoulder_controller` as separate processes,
//! observed from this test process. Checks the paper 004 §VII claim (computed torque tracks far better than PD
//! with the same gains) and robustness to a +20 % mass mismatch (Eq 22-44: error stays bounded) in lock-step
//! simulation (`lockstep` / `use_sim_time`: every sample a controlled step, the figures the same on every run and
//! machine load), and in real time the watchdog (safe state within two periods of stale input, back when it
//! returns) and the clean shutdown.

mod common;
use common::*;
use continuum_control::bus::msgs::{shoulder_mode, JointState, ShoulderControllerState};
use std::time::Duration;

const HW: &str = env!("CARGO_BIN_EXE_fake_hardware");
const CTL: &str = env!("CARGO_BIN_EXE_shoulder_controller");

/// The tests of this file run one after the other: lock-step runs as fast as the cores allow, which would starve
/// the real-time watchdog test's loops.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

struct Run {
    rms: f64,
    max: f64,
    samples: usize,
    inactive: usize,
}

/// Start the pair with extra `-p` overrides, wait for the controller to be active in `want_mode`, skip
/// `warmup` seconds, then collect `secs` seconds of tracking error. `lockstep`: the pair in lock-step simulation,
/// the window in absolute sim time [warmup, warmup + secs).
fn run(
    ctl_params: &[&str],
    hw_params: &[&str],
    want_mode: u8,
    warmup: f64,
    secs: f64,
    lockstep: bool,
) -> Run {
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let cfg = config("shoulder.yaml");
    let mut hw_args = vec![
        "--ros-args",
        "-r",
        "__node:=shoulder_hardware",
        "--params-file",
        &cfg,
    ];
    for p in hw_params {
        hw_args.extend(["-p", p]);
    }
    let mut ctl_args = vec!["--ros-args", "--params-file", &cfg];
    for p in ctl_params {
        ctl_args.extend(["-p", p]);
    }
    if lockstep {
        hw_args.extend(["-p", "lockstep:=true"]);
        ctl_args.extend(["-p", "use_sim_time:=true"]);
    }
    procs.spawn("shoulder_hardware", HW, &hw_args);
    procs.spawn("shoulder_controller", CTL, &ctl_args);
    let mut node = test_node(domain, "closed_loop_test");
    let sub = subscribe::<ShoulderControllerState>(&mut node, "/shoulder/controller_state");
    let active = take_until(&sub, Duration::from_secs(30), |m| m.mode == want_mode);
    procs.assert_alive();
    assert!(active, "controller never reached mode {want_mode}");
    // warm-up, then measure; time from the message stamps (system clock), not the receive loop
    let mut t0 = lockstep.then_some(0.0);
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
    let mut inactive = 0usize;
    let mut last_inactive = f64::NEG_INFINITY;
    let mut seen_inactive: Vec<String> = Vec::new();
    take_until(&sub, Duration::from_secs_f64(60.0 + warmup + secs), |m| {
        let t = m.header.stamp.as_secs_f64();
        let start = *t0.get_or_insert(t);
        assert!(
            m.commanded_forces.iter().all(|f| f.is_finite()),
            "non-finite command"
        );
        if t - start < warmup {
            return false;
        }
        // A watchdog trip (the state stream stalled > state_timeout, e.g. an overloaded machine) makes the
        // controller send its safe command — correct behaviour, but those samples and the recovery blend after
        // them (recovery_time 0.5 s) say nothing about tracking: they are counted, not judged.
        if m.mode != want_mode {
            last_inactive = t;
            if lockstep && seen_inactive.len() < 5 {
                seen_inactive.push(format!("t {t:.3} mode {}", m.mode));
            }
        }
        if t - last_inactive < 0.6 {
            inactive += 1;
            return t - start >= warmup + secs;
        }
        let e2: f64 = m.tracking_error.iter().map(|e| e * e).sum();
        sum += e2;
        max = max.max(e2.sqrt());
        n += 1;
        t - start >= warmup + secs
    });
    procs.assert_alive();
    assert!(
        n as f64 > 0.5 * secs * 1000.0,
        "too few samples: {n} in {secs} s"
    );
    assert!(
        inactive * 4 <= n,
        "controller left mode {want_mode} for {inactive} of {} samples (watchdog trips)",
        n + inactive
    );
    if lockstep {
        // no watchdog trip can happen in lock-step: each cycle answers a fresh state, and sim time waits for it
        assert_eq!(
            inactive, 0,
            "lock-step run left mode {want_mode}: {seen_inactive:?}"
        );
        assert!(
            n as f64 >= 0.99 * secs * 1000.0,
            "{n} samples in {secs} s of sim time"
        );
    }
    Run {
        rms: (sum / n as f64).sqrt(),
        max,
        samples: n,
        inactive,
    }
}

#[test]
fn computed_torque_beats_pd_and_is_robust_to_mass_mismatch_in_lockstep() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let ct = run(&[], &[], shoulder_mode::COMPUTED_TORQUE, 1.0, 6.0, true);
    let pd = run(&["mode:=pd"], &[], shoulder_mode::PD, 1.0, 6.0, true);
    let mm = run(
        &[],
        &["mass_scale:=1.2"],
        shoulder_mode::COMPUTED_TORQUE,
        1.0,
        6.0,
        true,
    );
    let ratio = pd.rms / ct.rms;
    println!(
        "DDS closed loop, lock-step: CT rms {:.3e} rad (max {:.3e}, {} samples), PD rms {:.3e} rad (max {:.3e}), PD/CT = {ratio:.1}; \
         CT with +20 % mass: rms {:.3e} rad (max {:.3e}); samples in the safe state (watchdog trips): {}, {}, {}",
        ct.rms, ct.max, ct.samples, pd.rms, pd.max, mm.rms, mm.max, ct.inactive, pd.inactive, mm.inactive
    );
    assert!(
        ratio >= 5.0,
        "computed torque must track ≥5× better than PD (paper 004 §VII): ratio {ratio:.2}"
    );
    // Robust stability (paper 004 §VI): bounded and still far better than PD.
    assert!(
        mm.max < 0.05,
        "CT with +20 % mass mismatch not bounded: max error {:.3e} rad",
        mm.max
    );
    assert!(
        mm.rms < pd.rms / 2.0,
        "CT with mismatch should still beat PD: {:.3e} vs {:.3e}",
        mm.rms,
        pd.rms
    );
}

#[test]
fn watchdog_safe_state_and_recovery_over_dds() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let cfg = config("shoulder.yaml");
    procs.spawn(
        "shoulder_hardware",
        HW,
        &[
            "--ros-args",
            "-r",
            "__node:=shoulder_hardware",
            "--params-file",
            &cfg,
        ],
    );
    procs.spawn(
        "shoulder_controller",
        CTL,
        &["--ros-args", "--params-file", &cfg],
    );
    let mut node = test_node(domain, "watchdog_test");
    let sub = subscribe::<ShoulderControllerState>(&mut node, "/shoulder/controller_state");
    let states = subscribe::<JointState>(&mut node, "/shoulder/actuator_states");
    assert!(
        take_until(&sub, Duration::from_secs(30), |m| m.mode
            == shoulder_mode::COMPUTED_TORQUE),
        "controller never became active"
    );
    // kill the hardware: states stop; the controller must switch to SAFE within state_timeout + 2 periods.
    // Both streams are drained in one loop so the last actuator state's stamp is known.
    let mut last_state = 0.0f64;
    let mut seen = 0;
    take_until(&states, Duration::from_secs(10), |m| {
        last_state = last_state.max(m.header.stamp.as_secs_f64());
        seen += 1;
        seen >= 200
    });
    assert!(seen >= 200, "the test saw only {seen} actuator states");
    // not `interrupt`, which waits for the exit: the hardware lingers on exit while the controller's state
    // messages (keep-last 10 here) would overwrite the first SAFE ones
    procs.interrupt_nowait("shoulder_hardware");
    let mut first_safe_stamp = None;
    let t0 = std::time::Instant::now();
    while first_safe_stamp.is_none() && t0.elapsed() < Duration::from_secs(10) {
        let mut idle = true;
        while let Ok(Some((m, _))) = states.take() {
            last_state = last_state.max(m.header.stamp.as_secs_f64());
            idle = false;
        }
        if let Ok(Some((m, _))) = sub.take() {
            idle = false;
            if m.mode == shoulder_mode::SAFE {
                first_safe_stamp = Some(m.header.stamp.as_secs_f64());
            }
        }
        if idle {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    let safe_at = first_safe_stamp
        .expect("controller never entered the safe state after the hardware stopped");
    let delay = safe_at - last_state;
    println!(
        "watchdog: safe state {:.1} ms after the last actuator state (state_timeout 20 ms)",
        delay * 1e3
    );
    // state_timeout (20 ms) + two periods (2 ms) + DDS delivery of the last state (a few ms; up to ~20 ms on a
    // loaded 2-core machine). The exact "first cycle after the timeout" property is unit-tested on
    // `control::guard::Guard` with a synthetic clock; this checks the wiring end to end.
    assert!(
        last_state > 0.0 && delay <= 0.020 + 0.002 + 0.020,
        "safe state too late: {:.1} ms",
        delay * 1e3
    );
    assert!(
        delay >= 0.018,
        "safe state before the timeout: {:.1} ms",
        delay * 1e3
    );
    // the safe command is finite and within the limits (checked on the next messages)
    let mut checked = 0;
    take_until(&sub, Duration::from_secs(5), |m| {
        assert_eq!(m.mode, shoulder_mode::SAFE);
        assert!(m.commanded_forces.iter().all(|f| f.is_finite()));
        checked += 1;
        checked > 100
    });
    assert!(checked > 100, "controller_state stopped in the safe state");
    // bring the hardware back: the controller must return to normal
    procs.spawn(
        "shoulder_hardware",
        HW,
        &[
            "--ros-args",
            "-r",
            "__node:=shoulder_hardware",
            "--params-file",
            &cfg,
        ],
    );
    assert!(
        take_until(&sub, Duration::from_secs(30), |m| m.mode
            == shoulder_mode::COMPUTED_TORQUE),
        "controller did not recover when fresh state returned"
    );
    // clean shutdown: SIGINT → exit code 0
    assert_eq!(
        procs.interrupt("shoulder_controller"),
        Some(0),
        "controller did not exit cleanly on SIGINT"
    );
}
