//! Lock-step simulation over real DDS on loopback (`fake_hardware` with `lockstep: true`, controllers with
//! `use_sim_time: true`, separate processes): the fake hardware advances one period only on the command stamped with
//! the current step, so a closed-loop run is a function of its parameters alone.
//!
//! - determinism: the same scenario run twice — the second time with both cores loaded by busy threads — gives
//!   bit-identical command streams (every effort compared by `f64::to_bits`, stamps equal), for the snake system
//!   (three nodes, the torques waiting for the state and the setpoint of each step) and the shoulder;
//! - the snake's paper 000 §4 comparison (continuum feed-forward vs PD alone, same gains) in lock-step, where no
//!   sample is lost to a watchdog trip or a late setpoint;
//! - a stale state while sim time runs on (the shoulder goes SAFE after its `state_timeout` of sim time);
//! - a lock-step hardware SIGKILLed mid-run and started again (sim time restarts at 0 while the controllers go on):
//!   every node that follows sim time starts over, and the new run's command stream equals the first run's bit for
//!   bit — for the shoulder, the rod (boundary damper) and the snake (setpoints and torques), one implementation.
//!
//! The machine load changes how fast sim time runs (steps per wall second, printed), never what is computed.

mod common;
use common::*;
use continuum_control::bus::msgs::{
    snake_mode, Clock, JointState, ModuleWrenches, SpatialModuleWrenches,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const HW: &str = env!("CARGO_BIN_EXE_fake_hardware");
const CTL: &str = env!("CARGO_BIN_EXE_shoulder_controller");
const SETPOINTS: &str = env!("CARGO_BIN_EXE_backbone_setpoints");
const TORQUES: &str = env!("CARGO_BIN_EXE_continuum_torques");
const DAMPER: &str = env!("CARGO_BIN_EXE_boundary_damper");
const SPATIAL_SETPOINTS: &str = env!("CARGO_BIN_EXE_spatial_setpoints");
const SPATIAL_TORQUES: &str = env!("CARGO_BIN_EXE_spatial_torques");

/// Runs of several processes each: one at a time (two lock-step graphs would load each other's cores too).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Busy threads on every core until dropped.
struct Load {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<u64>>,
}

impl Load {
    fn start(threads: usize) -> Load {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..threads)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 1u64;
                    while !stop.load(Ordering::Relaxed) {
                        for _ in 0..10_000 {
                            x = std::hint::black_box(
                                x.wrapping_mul(6364136223846793005).wrapping_add(1),
                            );
                        }
                    }
                    x
                })
            })
            .collect();
        Load { stop, threads }
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

const NS_PER_STEP: u64 = 1_000_000;

/// One recorded run: the command of every step (stamp ns → effort bits) and how fast sim time ran.
struct Recording {
    /// (stamp ns, efforts as bits), in stamp order, one per step.
    commands: Vec<(u64, Vec<u64>)>,
    /// Repeated commands (a step re-sent after a lost reply): they must equal the first.
    repeats: usize,
    /// Steps per wall-clock second over the recorded steps.
    steps_per_s: f64,
    /// The last `/clock` seen, ns.
    last_clock: u64,
}

/// Starts the controllers first (so this test's subscription has matched their command writers before the first
/// step), then the lock-step hardware, and records `/{topic}` until the command of step `steps − 1`.
fn record(
    ctl: &[(&str, &str, Vec<String>)],
    hw_args: Vec<String>,
    topic: &str,
    steps: u64,
) -> Recording {
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let (ctx, mut node) = test_node_ctx(domain, "lockstep_test");
    let sub = subscribe_every::<JointState>(&mut node, topic);
    let clock = subscribe::<Clock>(&mut node, "/clock");
    for (name, bin, args) in ctl {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        procs.spawn(name, bin, &a);
    }
    // a condition, not a clock: the controller's writer of `topic` is discovered (so matched to our reader)
    // before the hardware takes its first step
    assert!(
        wait_for_writer(&ctx, topic, Duration::from_secs(30)),
        "the controller's writer of {topic} was never discovered"
    );
    let a: Vec<&str> = hw_args.iter().map(String::as_str).collect();
    procs.spawn("hardware", HW, &a);
    let mut commands: Vec<(u64, Vec<u64>)> = Vec::with_capacity(steps as usize);
    let mut repeats = 0;
    let (mut t_first, mut t_last) = (None, Instant::now());
    let mut last_clock = 0;
    let t0 = Instant::now();
    let last_stamp = (steps - 1) * NS_PER_STEP;
    while t0.elapsed() < Duration::from_secs(120) {
        while let Ok(Some((c, _))) = clock.take() {
            last_clock = last_clock.max(c.clock.as_nanos().unwrap());
        }
        match sub.take() {
            Ok(Some((m, _))) => {
                let ns = m.header.stamp.as_nanos().expect("sim-time stamp");
                let bits: Vec<u64> = m.effort.iter().map(|f| f.to_bits()).collect();
                assert!(m.effort.iter().all(|f| f.is_finite()), "non-finite command");
                match commands.last() {
                    Some((s, b)) if *s == ns => {
                        assert_eq!(*b, bits, "a repeated command of step {ns} ns differs");
                        repeats += 1;
                        continue;
                    }
                    Some((s, _)) => assert!(ns > *s, "stamps went back: {s} → {ns}"),
                    None => {}
                }
                commands.push((ns, bits));
                t_first.get_or_insert_with(Instant::now);
                t_last = Instant::now();
                if ns >= last_stamp {
                    break;
                }
            }
            _ => std::thread::yield_now(),
        }
    }
    // The clock of the last step was published before its command was computed, but it travels in its own
    // reader: drain `/clock` until it has arrived too (a condition, not a sleep; bounded by the run's deadline).
    let clock_deadline = Instant::now() + Duration::from_secs(10);
    while last_clock < last_stamp && Instant::now() < clock_deadline {
        match clock.take() {
            Ok(Some((c, _))) => last_clock = last_clock.max(c.clock.as_nanos().unwrap()),
            _ => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    procs.assert_alive();
    let n = commands.len();
    assert!(
        commands.last().is_some_and(|c| c.0 >= last_stamp),
        "the run stopped after {n} commands (last stamp {:?} ns)",
        commands.last().map(|c| c.0)
    );
    let elapsed = t_last - t_first.unwrap();
    Recording {
        steps_per_s: (n - 1) as f64 / elapsed.as_secs_f64(),
        commands,
        repeats,
        last_clock,
    }
}

/// The two runs agree bit for bit: every step from the first either recorded to the last, one command per step
/// (sim time advances by exactly one period per step), identical stamps and efforts.
fn assert_identical(what: &str, a: &Recording, b: &Recording, steps: u64) {
    for (r, name) in [(a, "unloaded"), (b, "loaded")] {
        let first = r.commands[0].0;
        // the first commands may be missed if this test's subscription matched the controller late; never a gap
        assert!(
            first <= 100 * NS_PER_STEP,
            "{what} {name}: first recorded command at {first} ns"
        );
        for w in r.commands.windows(2) {
            assert_eq!(
                w[1].0 - w[0].0,
                NS_PER_STEP,
                "{what} {name}: gap in the command stream"
            );
        }
        assert!(r.last_clock >= (steps - 1) * NS_PER_STEP);
    }
    let from = a.commands[0].0.max(b.commands[0].0);
    let pick = |r: &Recording| -> Vec<(u64, Vec<u64>)> {
        r.commands
            .iter()
            .filter(|c| c.0 >= from && c.0 < steps * NS_PER_STEP)
            .cloned()
            .collect()
    };
    let (ca, cb) = (pick(a), pick(b));
    assert_eq!(ca.len(), cb.len());
    let mut differ = 0;
    for (x, y) in ca.iter().zip(&cb) {
        assert_eq!(x.0, y.0);
        if x.1 != y.1 {
            differ += 1;
        }
    }
    let first_diff = ca.iter().zip(&cb).position(|(x, y)| x.1 != y.1);
    println!(
        "{what}: {} steps compared (from {} ms), {differ} differ (first at {first_diff:?}); lock-step rate \
         unloaded {:.0} steps/s, loaded {:.0} steps/s (real time: 1000); repeated commands {} / {}",
        ca.len(),
        from / NS_PER_STEP,
        a.steps_per_s,
        b.steps_per_s,
        a.repeats,
        b.repeats
    );
    assert_eq!(differ, 0, "{what}: the command streams differ");
    assert!(
        ca.len() as u64 >= steps - 100,
        "{what}: only {} steps",
        ca.len()
    );
    // the commands carry information: they are not all the same (a stream of zeros would also be "identical")
    assert!(
        ca.iter().any(|c| c.1 != ca[0].1),
        "{what}: constant command stream"
    );
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

fn snake_args(node: &str, extra: &[&str]) -> Vec<String> {
    let cfg = config("snake.yaml");
    let mut a = s(&[
        "--ros-args",
        "-r",
        &format!("__node:={node}"),
        "--params-file",
        &cfg,
    ]);
    a.extend(extra.iter().flat_map(|p| ["-p".to_string(), p.to_string()]));
    a
}

fn snake_run(steps: u64, ctl_extra: &[&str]) -> Recording {
    let sys = snake_system(ctl_extra);
    record(&sys.ctl, sys.hw, sys.commands, steps)
}

#[test]
fn snake_lockstep_commands_are_bit_identical_with_and_without_load() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    const STEPS: u64 = 2000;
    let a = snake_run(STEPS, &[]);
    let b = {
        let _load = Load::start(2);
        snake_run(STEPS, &[])
    };
    assert_identical("snake (3 nodes)", &a, &b, STEPS);
}

fn shoulder_run(steps: u64) -> Recording {
    let sys = shoulder_system();
    record(&sys.ctl, sys.hw, sys.commands, steps)
}

#[test]
fn shoulder_lockstep_commands_are_bit_identical_with_and_without_load() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    const STEPS: u64 = 2000;
    let a = shoulder_run(STEPS);
    let b = {
        let _load = Load::start(2);
        shoulder_run(STEPS)
    };
    assert_identical("shoulder", &a, &b, STEPS);
}

/// Leg-length tracking RMS (the torque node's `length_error_rms`, measured lengths) over sim time [from, to) s.
fn snake_tracking(feedforward: bool, from: f64, to: f64) -> (f64, usize, usize) {
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let sim = ["use_sim_time:=true"];
    let ff = format!("feedforward:={feedforward}");
    let a = snake_args("backbone_setpoints", &sim);
    let b = snake_args("continuum_torques", &["use_sim_time:=true", &ff]);
    let c = snake_args("snake_hardware", &["lockstep:=true"]);
    let mut node = test_node(domain, "lockstep_tracking");
    let sub = subscribe::<ModuleWrenches>(&mut node, "/snake/module_wrenches");
    for (name, bin, args) in [
        ("backbone_setpoints", SETPOINTS, &a),
        ("continuum_torques", TORQUES, &b),
        ("snake_hardware", HW, &c),
    ] {
        let v: Vec<&str> = args.iter().map(String::as_str).collect();
        procs.spawn(name, bin, &v);
    }
    let (mut sq, mut n, mut other) = (0.0, 0usize, 0usize);
    let done = take_until(&sub, Duration::from_secs(120), |m| {
        let t = m.header.stamp.as_secs_f64();
        if t >= from && t < to {
            if m.mode == snake_mode::ACTIVE {
                sq += m.length_error_rms * m.length_error_rms;
                n += 1;
            } else {
                other += 1;
            }
        }
        t >= to
    });
    procs.assert_alive();
    assert!(done, "the lock-step run did not reach t = {to} s");
    ((sq / n as f64).sqrt(), n, other)
}

#[test]
fn snake_feedforward_beats_pd_alone_in_lockstep() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // the default circle (r = 0.1 m, 1 s period, tip speed 0.63 m/s) under gravity, judged over t = 2 … 5 s
    let (ff, ff_n, ff_other) = snake_tracking(true, 2.0, 5.0);
    let (pd, pd_n, pd_other) = snake_tracking(false, 2.0, 5.0);
    println!(
        "snake lock-step: leg-length RMS continuum FF {ff:.3e} m vs PD alone {pd:.3e} m ({:.1}×); active samples \
         {ff_n} / {pd_n}, other modes {ff_other} / {pd_other}",
        pd / ff
    );
    // every step of the window is a controlled step in lock-step: no watchdog trip, no stale setpoint
    assert_eq!(
        (ff_other, pd_other),
        (0, 0),
        "a lock-step run left MODE_ACTIVE"
    );
    assert!(
        ff_n >= 2900 && pd_n >= 2900,
        "samples {ff_n}, {pd_n} of 3000"
    );
    assert!(ff < 5e-3, "tracking RMS with feed-forward {ff:.3e} m");
    assert!(
        pd > 3.0 * ff,
        "PD alone {pd:.3e} m vs feed-forward {ff:.3e} m"
    );
}

/// Stale input in sim time: the shoulder in lock-step; after 500 steps the hardware is stopped and the test keeps
/// sim time running by publishing `/clock` itself. The controller must reach MODE_SAFE at a sim time after its
/// `state_timeout` (20 ms) has passed since the last state — as under the wall clock — and not before.
#[test]
fn lockstep_controller_goes_safe_when_states_stop_while_sim_time_runs() {
    use continuum_control::bus::msgs::{shoulder_mode, ShoulderControllerState, Time};
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = config("shoulder.yaml");
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let (ctx, mut node) = test_node_ctx(domain, "lockstep_safe_test");
    let states = subscribe::<JointState>(&mut node, "/shoulder/actuator_states");
    let ctl_state = subscribe::<ShoulderControllerState>(&mut node, "/shoulder/controller_state");
    let clock_pub = publisher::<Clock>(&mut node, "/clock");
    procs.spawn(
        "shoulder_controller",
        CTL,
        &[
            "--ros-args",
            "--params-file",
            &cfg,
            "-p",
            "use_sim_time:=true",
        ],
    );
    assert!(
        wait_for_writer(&ctx, "/shoulder/controller_state", Duration::from_secs(30)),
        "the controller's state writer was never discovered"
    );
    procs.spawn(
        "hardware",
        HW,
        &[
            "--ros-args",
            "-r",
            "__node:=shoulder_hardware",
            "--params-file",
            &cfg,
            "-p",
            "lockstep:=true",
        ],
    );
    let mut last_state = 0u64;
    let t0 = Instant::now();
    while last_state < 500 * NS_PER_STEP && t0.elapsed() < Duration::from_secs(60) {
        while let Ok(Some((m, _))) = states.take() {
            last_state = last_state.max(m.header.stamp.as_nanos().unwrap());
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(
        last_state >= 500 * NS_PER_STEP,
        "lock-step never reached step 500"
    );
    procs.interrupt_nowait("hardware");
    // the hardware has stopped stepping once it has exited (after its exit linger): wait for that, not a clock
    assert!(
        procs.wait_stopping(Duration::from_secs(20)),
        "the lock-step hardware did not exit on SIGINT"
    );
    while let Ok(Some((m, _))) = states.take() {
        last_state = last_state.max(m.header.stamp.as_nanos().unwrap());
    }
    while let Ok(Some(_)) = ctl_state.take() {}
    // sim time goes on (1 ms per wall ms), no states
    let mut t = last_state;
    let mut first_safe = None;
    let mut last_active = last_state;
    let t1 = Instant::now();
    while first_safe.is_none() && t1.elapsed() < Duration::from_secs(10) {
        t += NS_PER_STEP;
        let clock = Clock {
            clock: Time {
                sec: (t / 1_000_000_000) as i32,
                nanosec: (t % 1_000_000_000) as u32,
            },
        };
        clock_pub.publish(clock).unwrap();
        while let Ok(Some((m, _))) = ctl_state.take() {
            let ns = m.header.stamp.as_nanos().unwrap();
            if m.mode == shoulder_mode::SAFE {
                first_safe.get_or_insert(ns);
            } else {
                last_active = last_active.max(ns);
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let safe = first_safe
        .expect("the controller never entered MODE_SAFE while sim time ran without states");
    let age_ms = (safe - last_state) as f64 * 1e-6;
    println!(
        "lock-step: SAFE at sim time {:.3} s, {age_ms:.1} ms of sim time after the last state (state_timeout 20 ms)",
        safe as f64 * 1e-9
    );
    assert!(
        age_ms > 20.0 && age_ms < 80.0,
        "SAFE {age_ms} ms after the last state"
    );
    assert!(last_active < safe, "an active cycle after SAFE");
}

/// A lock-step system: its controllers (started first, in order), its lock-step hardware's arguments and the topic
/// of the commands that answer the hardware's steps.
struct LockstepSystem {
    name: &'static str,
    ctl: Vec<(&'static str, &'static str, Vec<String>)>,
    hw: Vec<String>,
    commands: &'static str,
}

fn shoulder_system() -> LockstepSystem {
    let cfg = config("shoulder.yaml");
    LockstepSystem {
        name: "shoulder",
        ctl: vec![(
            "shoulder_controller",
            CTL,
            s(&[
                "--ros-args",
                "--params-file",
                &cfg,
                "-p",
                "use_sim_time:=true",
            ]),
        )],
        hw: s(&[
            "--ros-args",
            "-r",
            "__node:=shoulder_hardware",
            "--params-file",
            &cfg,
            "-p",
            "lockstep:=true",
        ]),
        commands: "/shoulder/actuator_commands",
    }
}

fn rod_system() -> LockstepSystem {
    let cfg = config("rod.yaml");
    LockstepSystem {
        name: "rod",
        ctl: vec![(
            "boundary_damper",
            DAMPER,
            s(&[
                "--ros-args",
                "-r",
                "__node:=boundary_damper",
                "--params-file",
                &cfg,
                "-p",
                "use_sim_time:=true",
            ]),
        )],
        hw: s(&[
            "--ros-args",
            "-r",
            "__node:=rod_hardware",
            "--params-file",
            &cfg,
            "-p",
            "lockstep:=true",
        ]),
        commands: "/rod/actuator_commands",
    }
}

/// The snake: the setpoint source and the torques both follow sim time (the torques wait for the leg states and
/// the setpoint of each step); `ctl_extra`: more `-p` parameters of the torques.
fn snake_system(ctl_extra: &[&str]) -> LockstepSystem {
    let sim = ["use_sim_time:=true"];
    let mut t = sim.to_vec();
    t.extend(ctl_extra);
    LockstepSystem {
        name: "snake",
        ctl: vec![
            (
                "backbone_setpoints",
                SETPOINTS,
                snake_args("backbone_setpoints", &sim),
            ),
            (
                "continuum_torques",
                TORQUES,
                snake_args("continuum_torques", &t),
            ),
        ],
        hw: snake_args("snake_hardware", &["lockstep:=true"]),
        commands: "/snake/actuator_commands",
    }
}

/// A lock-step hardware killed mid-run and started again begins sim time at 0 anew. Defined behaviour: every node
/// that follows sim time and sees it go back starts over (`NodeLogic::reset`: trajectory clocks, blends, filters,
/// estimates — the state right after start-up), so the new run is the same function of the parameters as a fresh
/// start: its command stream equals the first run's, bit for bit (and nothing is stuck waiting for the old sim
/// time). The controllers of `sys` run on through both runs; only the hardware is SIGKILLed and started again.
fn assert_hardware_restart_starts_a_new_identical_run(sys: LockstepSystem, steps: u64) {
    let what = sys.name;
    let last = (steps - 1) * NS_PER_STEP;
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let (ctx, mut node) = test_node_ctx(domain, "lockstep_restart");
    let sub = subscribe_every::<JointState>(&mut node, sys.commands);
    for (name, bin, args) in &sys.ctl {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        procs.spawn(name, bin, &a);
    }
    // the controller's command writer is known before the hardware starts stepping (so step 0 is recorded)
    assert!(
        wait_for_writer(&ctx, sys.commands, Duration::from_secs(30)),
        "{what}: the controller's command writer was never discovered"
    );
    let hw: Vec<&str> = sys.hw.iter().map(String::as_str).collect();
    let mut runs: Vec<Vec<(u64, Vec<u64>)>> = vec![vec![], vec![]];
    for (run, cmds) in runs.iter_mut().enumerate() {
        procs.spawn(&format!("hardware_{run}"), HW, &hw);
        let t0 = Instant::now();
        let mut started = run == 0;
        while t0.elapsed() < Duration::from_secs(120) {
            match sub.take() {
                Ok(Some((m, _))) => {
                    let ns = m.header.stamp.as_nanos().expect("sim-time stamp");
                    // the second run begins where sim time goes back
                    if !started {
                        started = ns < last;
                        if !started {
                            continue;
                        }
                    }
                    let bits: Vec<u64> = m.effort.iter().map(|f| f.to_bits()).collect();
                    if cmds.last().is_some_and(|(s, _)| *s == ns) {
                        continue; // a repeated command of a re-sent step
                    }
                    cmds.push((ns, bits));
                    if ns >= last {
                        break;
                    }
                }
                _ => std::thread::sleep(Duration::from_micros(200)),
            }
        }
        assert!(
            cmds.last().is_some_and(|c| c.0 >= last),
            "{what}: run {run} stopped after {} commands",
            cmds.len()
        );
        if run == 0 {
            // SIGKILL: no orderly exit, the controllers only see the steps stop, then a new sim time
            let i = procs
                .children
                .iter()
                .position(|(n, _)| n == "hardware_0")
                .unwrap();
            let (_, mut c) = procs.children.remove(i);
            let _ = c.kill();
            let _ = c.wait();
        }
    }
    procs.assert_alive();
    let (a, b) = (&runs[0], &runs[1]);
    let first = |r: &Vec<(u64, Vec<u64>)>| r[0].0;
    assert!(
        first(b) <= 100 * NS_PER_STEP,
        "{what}: the new run was first recorded at {} ns",
        first(b)
    );
    let from = first(a).max(first(b));
    let pick = |r: &Vec<(u64, Vec<u64>)>| -> Vec<(u64, Vec<u64>)> {
        r.iter().filter(|c| c.0 >= from).cloned().collect()
    };
    let (ca, cb) = (pick(a), pick(b));
    for (r, name) in [(&ca, "first"), (&cb, "second")] {
        for w in r.windows(2) {
            assert_eq!(
                w[1].0 - w[0].0,
                NS_PER_STEP,
                "{what}: gap in the {name} run"
            );
        }
    }
    assert_eq!(ca.len(), cb.len(), "{what}: runs of different lengths");
    let differ = ca.iter().zip(&cb).filter(|(x, y)| x != y).count();
    let first_diff = ca.iter().zip(&cb).position(|(x, y)| x != y);
    println!(
        "lock-step restart, {what}: {} steps of the new run compared with the first (from {} ms): {differ} differ \
         (first at {first_diff:?})",
        ca.len(),
        from / NS_PER_STEP
    );
    assert_eq!(differ, 0, "{what}: the new run differs from the first");
    assert!(
        ca.len() as u64 >= steps - 100,
        "{what}: only {} steps",
        ca.len()
    );
    assert!(
        ca.iter().any(|c| c.1 != ca[0].1),
        "{what}: constant command stream"
    );
}

#[test]
fn lockstep_hardware_restart_starts_a_new_run_identical_to_the_first() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    assert_hardware_restart_starts_a_new_identical_run(shoulder_system(), 600);
}

#[test]
fn lockstep_rod_hardware_restart_starts_a_new_run_identical_to_the_first() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    assert_hardware_restart_starts_a_new_identical_run(rod_system(), 600);
}

#[test]
fn lockstep_snake_hardware_restart_starts_a_new_run_identical_to_the_first() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // the lead through the plant's 5 ms force lag (`snake.force_lag`) on: the torques then carry state from step to
    // step (the previous feed-forward), which the restart must clear as well as the setpoint source's trajectory
    // (in lock-step every step has its setpoint, so the lead's difference is not the jitter it is over real time)
    assert_hardware_restart_starts_a_new_identical_run(snake_system(&["actuator_lag:=0.005"]), 600);
}

fn spatial_args(node: &str, extra: &[&str]) -> Vec<String> {
    let cfg = config("spatial.yaml");
    let mut a = s(&[
        "--ros-args",
        "-r",
        &format!("__node:={node}"),
        "--params-file",
        &cfg,
    ]);
    a.extend(extra.iter().flat_map(|p| ["-p".to_string(), p.to_string()]));
    a
}

/// The spatial snake: setpoints and torques follow sim time; `ctl_extra`: more `-p` parameters of the torques.
fn spatial_system(ctl_extra: &[&str]) -> LockstepSystem {
    let sim = ["use_sim_time:=true"];
    let mut t = sim.to_vec();
    t.extend(ctl_extra);
    LockstepSystem {
        name: "spatial",
        ctl: vec![
            (
                "spatial_setpoints",
                SPATIAL_SETPOINTS,
                spatial_args("spatial_setpoints", &sim),
            ),
            (
                "spatial_torques",
                SPATIAL_TORQUES,
                spatial_args("spatial_torques", &t),
            ),
        ],
        hw: spatial_args("spatial_hardware", &["lockstep:=true"]),
        commands: "/spatial/actuator_commands",
    }
}

/// Leg-length tracking of the spatial snake in lock-step (the torque node's `length_error_rms`, measured lengths)
/// over sim time [from, to) s: (RMS, active samples, samples in other modes).
fn spatial_tracking(feedforward: bool, from: f64, to: f64) -> (f64, usize, usize) {
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let sys = spatial_system(&[&format!("feedforward:={feedforward}")]);
    let mut node = test_node(domain, "spatial_tracking");
    let sub = subscribe::<SpatialModuleWrenches>(&mut node, "/spatial/module_wrenches");
    for (name, bin, args) in &sys.ctl {
        let v: Vec<&str> = args.iter().map(String::as_str).collect();
        procs.spawn(name, bin, &v);
    }
    let v: Vec<&str> = sys.hw.iter().map(String::as_str).collect();
    procs.spawn("spatial_hardware", HW, &v);
    let (mut sq, mut n, mut other) = (0.0, 0usize, 0usize);
    let done = take_until(&sub, Duration::from_secs(180), |m| {
        let t = m.header.stamp.as_secs_f64();
        if t >= from && t < to {
            if m.mode == snake_mode::ACTIVE {
                sq += m.length_error_rms * m.length_error_rms;
                n += 1;
            } else {
                other += 1;
            }
        }
        t >= to
    });
    procs.assert_alive();
    assert!(done, "the spatial lock-step run did not reach t = {to} s");
    ((sq / n as f64).sqrt(), n, other)
}

/// Issue 13's closed-loop oracle over the real nodes: a 3-D tip circle under gravity (config/spatial.yaml: r 0.25 m
/// about the +x axis, 2 s period, gravity −z), continuum feed-forward + PD vs PD alone with the same gains, in
/// lock-step (one period of transport delay, as in `tests/spatial_closed_loop.rs`): leg-length RMS ≥ 3× better.
#[test]
fn spatial_feedforward_beats_pd_alone_in_lockstep() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (ff, ff_n, ff_other) = spatial_tracking(true, 1.5, 4.0);
    let (pd, pd_n, pd_other) = spatial_tracking(false, 1.5, 4.0);
    println!(
        "spatial lock-step: leg-length RMS continuum FF {ff:.3e} m vs PD alone {pd:.3e} m ({:.1}×); active samples \
         {ff_n} / {pd_n}, other modes {ff_other} / {pd_other}",
        pd / ff
    );
    assert_eq!(
        (ff_other, pd_other),
        (0, 0),
        "a lock-step run left MODE_ACTIVE"
    );
    assert!(
        ff_n >= 2400 && pd_n >= 2400,
        "samples {ff_n}, {pd_n} of 2500"
    );
    assert!(
        pd > 3.0 * ff,
        "PD alone {pd:.3e} m vs feed-forward {ff:.3e} m"
    );
}

#[test]
fn lockstep_spatial_hardware_restart_starts_a_new_run_identical_to_the_first() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    assert_hardware_restart_starts_a_new_identical_run(spatial_system(&[]), 600);
}
