//! Proves that the real-time paths allocate nothing: a counting global allocator that counts only on threads
//! that opted in (a thread-local flag), so the test harness and other threads do not disturb the count.
//!
//! To check another hot path (a controller's `update()`), build and warm it up outside, then wrap one or more
//! calls in [`assert_no_alloc`]:
//! ```ignore
//! let mut ctrl = Controller::new(cfg)?;
//! ctrl.update(0.0, dt, &input, &mut out)?;          // warm-up may allocate lazily
//! assert_no_alloc(|| ctrl.update(dt, dt, &input, &mut out)).unwrap();
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use continuum_control::bus::rt::{spawn_loop, Latest, LoopConfig};

struct CountingAlloc;

thread_local! {
    static TRACKING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

thread_local! {
    static IN_TRACE: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    // `try_with`: the thread-locals may already be gone while a thread exits.
    let _ = TRACKING.try_with(|t| {
        if t.get() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
            // NO_ALLOC_TRACE=1: print where the first allocations come from (debugging a failure)
            if !IN_TRACE.with(|x| x.replace(true)) {
                if COUNT.with(|c| c.get()) <= 3 && std::env::var_os("NO_ALLOC_TRACE").is_some() {
                    eprintln!(
                        "allocation:\n{}",
                        std::backtrace::Backtrace::force_capture()
                    );
                }
                IN_TRACE.with(|x| x.set(false));
            }
        }
    });
}

// SAFETY: forwards to the system allocator; the bookkeeping uses const-initialised thread-locals without destructors,
// which never allocate.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// Starts counting allocations on the current thread.
fn start_counting() {
    COUNT.with(|c| c.set(0));
    TRACKING.with(|t| t.set(true));
}

/// Stops counting on the current thread and returns the number of allocations since [`start_counting`].
fn stop_counting() -> u64 {
    TRACKING.with(|t| t.set(false));
    COUNT.with(|c| c.get())
}

/// Runs `f` and returns its result, or an error naming how many allocations (alloc, alloc_zeroed, realloc) it made
/// on this thread.
fn assert_no_alloc<R>(f: impl FnOnce() -> R) -> Result<R, String> {
    start_counting();
    let r = f();
    let n = stop_counting();
    if n == 0 {
        Ok(r)
    } else {
        Err(format!("{n} allocation(s) where none are allowed"))
    }
}

#[test]
fn the_counter_counts_this_thread_only() {
    // the instrument itself: an allocation on this thread is seen...
    let e = assert_no_alloc(|| std::hint::black_box(vec![1u8; 16])).unwrap_err();
    assert!(e.starts_with("1 allocation"), "{e}");
    // ...and one on another thread while this one counts is not
    let go = Arc::new(AtomicBool::new(false));
    let done = Arc::new(AtomicBool::new(false));
    let (g, d) = (go.clone(), done.clone());
    let child = std::thread::spawn(move || {
        while !g.load(Ordering::Acquire) {
            std::hint::spin_loop();
        }
        std::hint::black_box(vec![0u8; 64]);
        d.store(true, Ordering::Release);
    });
    assert_no_alloc(|| {
        go.store(true, Ordering::Release);
        while !done.load(Ordering::Acquire) {
            std::hint::spin_loop();
        }
    })
    .unwrap();
    child.join().unwrap();
}

#[test]
fn latest_store_and_load_do_not_allocate() {
    let l = Latest::<[f64; 8]>::new();
    l.store([0.0; 8]); // warm-up
    let _ = l.load();
    assert_no_alloc(|| {
        for k in 0..10_000 {
            l.store([k as f64; 8]);
            let s = l.load().unwrap();
            assert_eq!(s.value[0], k as f64);
        }
    })
    .unwrap();
}

#[test]
fn loop_runner_bookkeeping_does_not_allocate() {
    const CYCLES: u64 = 200;
    let shutdown = Arc::new(AtomicBool::new(false));
    let count = Arc::new(AtomicU64::new(u64::MAX));
    let done = Arc::new(AtomicBool::new(false));
    let (sd, cnt, dn) = (shutdown.clone(), count.clone(), done.clone());
    // Counting starts in tick 0 and stops in tick CYCLES on the loop thread; everything between is the runner's
    // per-cycle bookkeeping (stats, clock reads, sleeping, overrun arithmetic) around an empty body.
    // (cycles are counted in the body: on a loaded machine the runner skips missed deadlines, so tick.index can
    // run ahead of the number of cycles)
    let mut body_cycles = 0u64;
    let h = spawn_loop(
        LoopConfig::new("no_alloc_loop", 2000.0),
        shutdown,
        move |tick| {
            body_cycles += 1;
            if tick.index == 0 {
                start_counting();
            } else if body_cycles > CYCLES && !dn.load(Ordering::Relaxed) {
                cnt.store(stop_counting(), Ordering::Relaxed);
                dn.store(true, Ordering::Relaxed);
                sd.store(true, Ordering::Release);
            }
        },
    )
    .unwrap();
    let stats = h.stats.clone();
    let t0 = std::time::Instant::now();
    while !h.is_finished() && t0.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(10));
    }
    h.join().unwrap();
    assert!(stats.cycles() > CYCLES);
    assert_eq!(
        count.load(Ordering::Relaxed),
        0,
        "allocations on the loop thread over {CYCLES} cycles"
    );
}

/// The shoulder controller's `update()` (FK + model + force distribution), its safe command and the guard's
/// watchdog and final command check allocate nothing, in both control laws, over a moving trajectory.
#[test]
fn shoulder_controller_update_does_not_allocate() {
    use continuum_control::control::guard::Guard;
    use continuum_control::control::shoulder::{
        ShoulderController, ShoulderControllerConfig, ShoulderMeasurement, ShoulderMode,
        ShoulderOutput,
    };
    use continuum_control::math::{Vec3, Vec4};
    use continuum_control::model::shoulder::{jacobian, leg_lengths, ShoulderModel};
    use std::time::Instant;

    let model = ShoulderModel::default();
    for mode in [ShoulderMode::ComputedTorque, ShoulderMode::Pd] {
        let cfg = ShoulderControllerConfig {
            mode,
            ..ShoulderControllerConfig::default()
        };
        let traj = cfg.trajectory;
        let mut ctrl = ShoulderController::new(cfg).unwrap();
        let mut guard = Guard::new(Duration::from_millis(20));
        let mut out = ShoulderOutput::default();
        let mut safe = ShoulderOutput::default();
        // measurements of a platform following the trajectory a little behind it
        let meas_at = |t: f64| {
            let q = traj.setpoint(t - 0.01).angles;
            let qd = traj.setpoint(t - 0.01).rates;
            ShoulderMeasurement {
                lengths: leg_lengths(&model, &q),
                rates: jacobian(&model, &q) * qd,
                forces: Vec4::zeros(),
            }
        };
        let m0 = meas_at(1.5);
        ctrl.update(&traj.setpoint(1.5), &m0, &mut out).unwrap(); // warm-up
        let samples: Vec<_> = (0..200)
            .map(|k| {
                (
                    traj.setpoint(1.5 + k as f64 * 1e-3),
                    meas_at(1.5 + k as f64 * 1e-3),
                )
            })
            .collect();
        let now = Instant::now();
        let n = assert_no_alloc(|| {
            let mut ok = 0;
            for (sp, m) in &samples {
                let _ = guard.check(now, Some(now), true);
                if ctrl.update(sp, m, &mut out).is_ok() {
                    ok += 1;
                }
                ctrl.safe_command(&mut safe);
                guard.finalize(&mut out.forces, &safe.forces, -500.0, 1500.0);
            }
            ok
        })
        .unwrap_or_else(|e| panic!("{mode:?}: {e}"));
        assert_eq!(n, samples.len(), "{mode:?}: every update succeeded");
        assert!(out.forces.iter().all(|f| f.is_finite()));
        let _ = Vec3::zeros();
    }
}

/// The boundary damper's `update()` (Eq 12 with the tension low-pass) allocates nothing either.
#[test]
fn damper_update_does_not_allocate() {
    use continuum_control::control::damper::{
        DamperConfig, DamperController, DamperInput, DamperOutput,
    };
    let mut ctl = DamperController::new(DamperConfig {
        tension_filter_hz: 5.0,
        ..DamperConfig::default()
    })
    .unwrap();
    let mut out = DamperOutput::default();
    let inputs: Vec<DamperInput> = (0..200)
        .map(|k| DamperInput {
            motor_angle: 0.01 * k as f64,
            motor_rate: 0.1,
            tension: 3.0 + (k as f64).sin(),
            theta_d: 0.4,
        })
        .collect();
    ctl.update(&inputs[0], &mut out).unwrap(); // warm-up
    let ok = assert_no_alloc(|| {
        inputs
            .iter()
            .filter(|i| ctl.update(i, &mut out).is_ok())
            .count()
    })
    .unwrap();
    assert_eq!(ok, inputs.len());
    assert!(out.motor_torque.is_finite());
}

#[test]
fn snake_plant_step_and_measure_do_not_allocate() {
    use continuum_control::sim::snake::{SnakePlant, SnakePlantConfig};
    let mut p = SnakePlant::new(SnakePlantConfig {
        modules: 50,
        length: 5.0,
        ..Default::default()
    })
    .unwrap();
    let cmd = vec![1.0; p.legs()];
    p.step(1e-3, &cmd).unwrap(); // warm-up
    let _ = p.measure();
    assert_no_alloc(|| {
        for _ in 0..100 {
            p.step(1e-3, &cmd).unwrap();
            std::hint::black_box(p.measure().lengths[0]);
        }
    })
    .unwrap();
}

/// The rod plant's step (paper 003: implicit midpoint, modified Newton, banded factor) allocates nothing, also when
/// a step fails Newton and is retried as sub-steps (a violent transient) or fails outright (an absurd torque).
#[test]
fn rod_plant_step_does_not_allocate() {
    use continuum_control::sim::rod::{RodSim, RodSimConfig};
    let mut sim = RodSim::new(RodSimConfig::default()).unwrap();
    sim.set_motor_torque(0.1).unwrap();
    sim.advance(4).unwrap(); // warm-up
    let (ok, retried) = assert_no_alloc(|| {
        let mut ok = 0;
        // a smooth command, then the torque limit with the worst phase (pumps energy in until Newton needs
        // sub-steps)
        for k in 0..2000 {
            let tau = if k < 400 {
                0.05 * (k as f64 * 0.1).sin()
            } else {
                0.1 * sim.tip().rate.signum()
            };
            sim.set_motor_torque(tau).unwrap();
            ok += usize::from(sim.advance(4).is_ok());
        }
        sim.set_motor_torque(1e20).unwrap();
        let failed = sim.step().is_err();
        (ok, failed)
    })
    .unwrap();
    assert_eq!(ok, 2000);
    assert!(retried, "the absurd torque must fail the step");
    assert!(
        sim.retried_steps() > 0,
        "no sub-stepping retry was exercised"
    );
    assert!(sim.tip().angle.is_finite());
}

/// The continuum dynamics workspace (issue 4 §1): closed form, quadrature and Newton–Euler with the truss
/// projection, serial and on the persistent pool, the spatial form with the Stewart projection, and the helix closed
/// form with its plate-chain reference, allocate nothing per cycle after construction.
#[test]
fn dynamics_workspace_compute_does_not_allocate() {
    use continuum_control::model::backbone::arc::Arc as ArcCurve;
    use continuum_control::model::backbone::bessel::Bessel;
    use continuum_control::model::backbone::modal::ModeFamily;
    use continuum_control::model::backbone::spatial::SpatialModal;
    use continuum_control::model::backbone::Quadrature;
    use continuum_control::model::dynamics::spatial::{
        SpatialDynamics, SpatialDynamicsConfig, SpatialMassModel, StewartConfig,
    };
    use continuum_control::model::dynamics::{Density, DynamicsConfig, MassModel, PlanarDynamics};
    use nalgebra::{SVector, Vector2, Vector3};
    let arc = ArcCurve::new();
    let bessel = Bessel::new();
    let (a, ad, add) = (
        SVector::<f64, 2>::new(1.2, 1.1),
        SVector::<f64, 2>::new(0.4, -0.2),
        SVector::<f64, 2>::new(1.0, 0.5),
    );
    for threads in [1usize, 2] {
        let mut cfg = DynamicsConfig::new(
            500,
            MassModel::uniform(2.0, Vector2::new(0.0, -9.81)).unwrap(),
        );
        cfg.threads = threads;
        let mut d = PlanarDynamics::new(cfg).unwrap();
        d.compute_arc(&arc, &a, &ad, &add).unwrap(); // warm-up
        assert_no_alloc(|| {
            for _ in 0..20 {
                d.compute_arc(&arc, &a, &ad, &add).unwrap();
                d.compute(&bessel, &a, &ad, &add).unwrap();
                d.compute_newton_euler(&arc, &a, &ad, &add).unwrap();
            }
        })
        .unwrap_or_else(|e| panic!("threads {threads}: {e}"));
    }
    let sp = SpatialModal::<4>::new(ModeFamily::Legendre, 1, ModeFamily::Legendre, 64).unwrap();
    let mut s = SpatialDynamics::<4>::new(SpatialDynamicsConfig {
        modules: 50,
        mass: SpatialMassModel {
            density: Density::uniform(1.0).unwrap(),
            payload_mass: 0.1,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            external_load: Vector3::zeros(),
        },
        stewart: StewartConfig::default(),
        quadrature: Quadrature::new(8, 4).unwrap(),
        fd_step: 2e-3,
    })
    .unwrap();
    let v = |x: f64| SVector::<f64, 4>::new(0.3 * x, -0.2 * x, 0.5 * x, 0.05 * x);
    s.compute(&sp, &v(1.0), &v(0.5), &v(2.0)).unwrap();
    assert_no_alloc(|| s.compute(&sp, &v(1.0), &v(0.5), &v(2.0)).map(|_| ()))
        .unwrap()
        .unwrap();
    // the helix closed form and its plate-chain reference (after the reference's first call sized its buffer)
    use continuum_control::model::backbone::helix::Helix;
    use continuum_control::model::dynamics::helix::{HelixDynamics, HelixDynamicsConfig};
    let mut h = HelixDynamics::new(HelixDynamicsConfig {
        modules: 500,
        mass: SpatialMassModel {
            density: Density::uniform(1.0).unwrap(),
            payload_mass: 0.1,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            external_load: Vector3::zeros(),
        },
        stewart: StewartConfig::default(),
    })
    .unwrap();
    h.compute_newton_euler(&Helix, &v(1.0), &v(0.5), &v(2.0))
        .unwrap();
    assert_no_alloc(|| {
        for _ in 0..20 {
            h.compute(&Helix, &v(1.0), &v(0.5), &v(2.0)).unwrap();
            h.compute_newton_euler(&Helix, &v(1.0), &v(0.5), &v(2.0))
                .unwrap();
        }
    })
    .unwrap();
}

// ---------------------------------------------------------------------------------------------------------------
// Every node's whole cycle — read (validated inputs), update (the guard, the law or the safe command), write (the
// wire messages filled in place, in-process delivery, and the copy queued for DDS while an outside subscriber
// listens) — allocates nothing on the loop thread. The nodes are built by the runner itself
// (`runner::build`), their cycles run on this thread; inputs are delivered as an in-process publisher would.

mod nodes {
    use super::assert_no_alloc;
    use continuum_control::bus::msgs::{BackboneSetpoint, Header, JointState, RosMessage, Time};
    use continuum_control::bus::process::Process;
    use continuum_control::bus::rt::Tick;
    use continuum_control::bus::runner::{self, Built, NodeLogic};
    use std::sync::{Arc, OnceLock};
    use std::time::{Duration, Instant};

    /// One process (one DDS participant on a domain of its own) for every node of this file, and one outside
    /// participant subscribing to every topic the nodes write, so each write also takes the DDS path.
    fn process() -> &'static Arc<Process> {
        static P: OnceLock<Arc<Process>> = OnceLock::new();
        P.get_or_init(|| {
            std::env::set_var("ROS_DOMAIN_ID", (1 + std::process::id() % 100).to_string());
            Process::start().expect("process")
        })
    }

    fn cfg(file: &str) -> String {
        format!("{}/config/{file}", env!("CARGO_MANIFEST_DIR"))
    }

    fn args(node: &str, file: &str, extra: &[&str]) -> Vec<String> {
        let mut a: Vec<String> = [
            "--ros-args",
            "-r",
            &format!("__node:={node}"),
            "--params-file",
            &cfg(file),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for p in extra {
            a.push("-p".into());
            a.push(p.to_string());
        }
        a
    }

    /// An outside subscriber (its own participant) of `topics`, kept alive for the test.
    struct Outside {
        _node: ros2_client::Node,
        _subs: Vec<Box<dyn std::any::Any>>,
    }

    fn outside<M: RosMessage>(topics: &[&str]) -> Outside {
        let _ = process(); // sets ROS_DOMAIN_ID first
        let ctx = continuum_control::bus::node::dds_context(
            continuum_control::bus::process::domain_from_env().unwrap(),
        )
        .unwrap();
        let mut node = ctx
            .new_node(
                ros2_client::NodeName::new("/", &format!("outside_{}", std::process::id()))
                    .unwrap(),
                ros2_client::NodeOptions::new().enable_rosout(false),
            )
            .unwrap();
        let mut subs: Vec<Box<dyn std::any::Any>> = Vec::new();
        for t in topics {
            let topic = node
                .create_topic(
                    &ros2_client::Name::parse(t).unwrap(),
                    ros2_client::MessageTypeName::new(M::PACKAGE, M::NAME),
                    &continuum_control::bus::node::qos(),
                )
                .unwrap();
            subs.push(Box::new(
                node.create_subscription::<M>(
                    &topic,
                    Some(continuum_control::bus::node::control_qos()),
                )
                .unwrap(),
            ));
        }
        Outside {
            _node: node,
            _subs: subs,
        }
    }

    fn tick(k: u64) -> Tick {
        Tick {
            index: k,
            t: k as f64 * 1e-3,
            dt: 1e-3,
            now: Instant::now(),
            measured_period: Duration::from_millis(1),
            late: Duration::ZERO,
            sim_ns: None,
            clock_ns: Some(k * 1_000_000),
            repeat: false,
        }
    }

    fn deliver<M: RosMessage>(topic: &str, m: &M) {
        process()
            .local()
            .topic::<M>(topic)
            .unwrap()
            .deliver(m, ros2_client::Gid::ZERO);
    }

    /// Moves a prebuilt input message on to step `k` in place (no allocation: the feed runs inside the count).
    fn advance(m: &mut JointState, k: u64) {
        m.header.stamp = Time::now();
        for (i, v) in m.effort.iter_mut().enumerate() {
            *v = 10.0 + 1e-4 * (i as f64 + k as f64);
        }
    }

    fn joint(names: &[String], n: usize, k: u64, with_pv: bool) -> JointState {
        let v = |c: f64| {
            (0..n)
                .map(|i| c + 1e-4 * (i as f64 + k as f64))
                .collect::<Vec<f64>>()
        };
        JointState {
            header: Header {
                stamp: Time::now(),
                frame_id: String::new(),
            },
            name: names.to_vec(),
            position: if with_pv { v(0.0) } else { vec![] },
            velocity: if with_pv { v(0.0) } else { vec![] },
            effort: v(10.0),
        }
    }

    /// Warms `b` up, waits until its writes also go to DDS (an outside subscriber matched: `sent` grows), then
    /// counts the allocations of 200 cycles, inputs delivered before each one by `feed`.
    fn check<L: NodeLogic>(what: &str, mut b: Built<L>, mut feed: impl FnMut(u64), topic: &str) {
        let sent = |b: &Built<L>| {
            b.core()
                .sent
                .snapshot()
                .into_iter()
                .find(|(t, _)| t == topic)
                .map(|(_, c)| c)
                .unwrap_or(0)
        };
        let t0 = Instant::now();
        let mut k = 0;
        // warm-up, and until the DDS path carries our samples (the writer thread sends them)
        while k < 50 || sent(&b) == 0 {
            feed(k);
            b.cycle(tick(k));
            k += 1;
            std::thread::sleep(Duration::from_millis(1));
            if t0.elapsed() > Duration::from_secs(30) {
                use rustdds::RTPSEntity as _;
                let dp = process().context().domain_participant();
                let seen: Vec<String> = dp
                    .discovered_readers()
                    .iter()
                    .map(|r| {
                        format!(
                            "{} own={}",
                            r.subscription_topic_data.topic_name(),
                            r.reader_proxy.remote_reader_guid.prefix == dp.guid().prefix
                        )
                    })
                    .collect();
                panic!(
                    "{what}: no outside subscriber matched {topic}; discovered readers: {seen:?}"
                );
            }
        }
        let before = sent(&b);
        // every slot of the DDS ring filled at least once
        for _ in 0..(4 * continuum_control::bus::topic::RING) {
            feed(k);
            b.cycle(tick(k));
            k += 1;
            std::thread::sleep(Duration::from_micros(500));
        }
        // (paced like a loop, so the writer thread keeps up: a full ring drops samples, counted as failures)
        let r = assert_no_alloc(|| {
            for j in 0..200 {
                feed(k + j);
                b.cycle(tick(k + j));
                std::thread::sleep(Duration::from_micros(500));
            }
        });
        r.unwrap_or_else(|e| panic!("{what}: {e}"));
        // the measured cycles did write through DDS (the writer thread may still be sending the last ones)
        let t1 = Instant::now();
        while sent(&b) < before + 100 && t1.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(
            sent(&b) >= before + 100,
            "{what}: the cycles did not reach DDS ({} → {})",
            before,
            sent(&b)
        );
    }

    fn leg_names(prefix: &str, n: usize) -> Vec<String> {
        (1..=n).map(|k| format!("{prefix}{k}")).collect()
    }

    #[test]
    fn shoulder_nodes_cycles_do_not_allocate() {
        use continuum_control::bus::nodes::shoulder_controller::ShoulderControllerNode;
        use continuum_control::bus::nodes::shoulder_hardware::ShoulderHardwareNode;
        let _o = outside::<JointState>(&[
            "/nalloc/shoulder/actuator_commands",
            "/nalloc/shoulder/actuator_states",
        ]);
        let ns = ["-r", "__ns:=/nalloc"];
        let mut a = args("shoulder_controller", "shoulder.yaml", &[]);
        a.extend(ns.iter().map(|s| s.to_string()));
        let ctl = runner::build::<ShoulderControllerNode>(process(), a).unwrap();
        let legs = leg_names("leg", 4);
        // a consistent measurement: the leg lengths of the home pose
        let l0 = continuum_control::model::shoulder::leg_lengths(
            &continuum_control::model::shoulder::ShoulderModel::default(),
            &continuum_control::math::Vec3::zeros(),
        );
        let mut state = joint(&legs, 4, 0, true);
        state.position = l0.iter().copied().collect();
        check(
            "shoulder_controller",
            ctl,
            |k| {
                advance(&mut state, k);
                deliver("/nalloc/shoulder/actuator_states", &state)
            },
            "/nalloc/shoulder/actuator_commands",
        );
        let mut a = args("shoulder_hardware", "shoulder.yaml", &[]);
        a.extend(ns.iter().map(|s| s.to_string()));
        let hw = runner::build::<ShoulderHardwareNode>(process(), a).unwrap();
        let mut cmd = joint(&legs, 4, 0, false);
        check(
            "shoulder_hardware",
            hw,
            |k| {
                advance(&mut cmd, k);
                deliver("/nalloc/shoulder/actuator_commands", &cmd)
            },
            "/nalloc/shoulder/actuator_states",
        );
    }

    #[test]
    fn rod_nodes_cycles_do_not_allocate() {
        use continuum_control::bus::nodes::boundary_damper::BoundaryDamperNode;
        use continuum_control::bus::nodes::rod_hardware::RodHardwareNode;
        let _o = outside::<JointState>(&[
            "/nalloc_rod/rod/actuator_commands",
            "/nalloc_rod/rod/actuator_states",
        ]);
        let ns = ["-r", "__ns:=/nalloc_rod"];
        let mut a = args("boundary_damper", "rod.yaml", &[]);
        a.extend(ns.iter().map(|s| s.to_string()));
        let ctl = runner::build::<BoundaryDamperNode>(process(), a).unwrap();
        let names: Vec<String> = ["motor".to_string(), "cable_tension".to_string()].into();
        let mut state = joint(&names, 2, 0, true);
        check(
            "boundary_damper",
            ctl,
            |k| {
                advance(&mut state, k);
                deliver("/nalloc_rod/rod/actuator_states", &state)
            },
            "/nalloc_rod/rod/actuator_commands",
        );
        let mut a = args("rod_hardware", "rod.yaml", &[]);
        a.extend(ns.iter().map(|s| s.to_string()));
        let hw = runner::build::<RodHardwareNode>(process(), a).unwrap();
        let motor: Vec<String> = vec!["motor".into()];
        let mut cmd = joint(&motor, 1, 0, false);
        check(
            "rod_hardware",
            hw,
            |k| {
                advance(&mut cmd, k);
                cmd.effort[0] = 0.01;
                deliver("/nalloc_rod/rod/actuator_commands", &cmd)
            },
            "/nalloc_rod/rod/actuator_states",
        );
    }

    #[test]
    fn snake_nodes_cycles_do_not_allocate() {
        use continuum_control::bus::nodes::backbone_setpoints::BackboneSetpointsNode;
        use continuum_control::bus::nodes::continuum_torques::ContinuumTorquesNode;
        use continuum_control::bus::nodes::snake_hardware::SnakeHardwareNode;
        let _o = outside::<JointState>(&[
            "/nalloc_snake/snake/actuator_commands",
            "/nalloc_snake/snake/actuator_states",
        ]);
        let _o2 = outside::<BackboneSetpoint>(&["/nalloc_snake/snake/backbone_setpoint"]);
        let ns = ["-r", "__ns:=/nalloc_snake"];
        let with_ns = |mut a: Vec<String>| {
            a.extend(ns.iter().map(|s| s.to_string()));
            a
        };
        let sp = runner::build::<BackboneSetpointsNode>(
            process(),
            with_ns(args("backbone_setpoints", "snake.yaml", &[])),
        )
        .unwrap();
        check(
            "backbone_setpoints",
            sp,
            |_| {},
            "/nalloc_snake/snake/backbone_setpoint",
        );
        // the torques read the setpoints the source publishes in process: a second source feeds them here
        let mut src = runner::build::<BackboneSetpointsNode>(
            process(),
            with_ns(args("backbone_setpoints", "snake.yaml", &[])),
        )
        .unwrap();
        let tq = runner::build::<ContinuumTorquesNode>(
            process(),
            with_ns(args("continuum_torques", "snake.yaml", &[])),
        )
        .unwrap();
        let legs = leg_names("leg_", 30);
        let mut k0 = 0;
        let mut state = joint(&legs, 30, 0, true);
        for (i, l) in state.position.iter_mut().enumerate() {
            // the legs of the snake's initial arc, roughly: 0.1 m modules
            *l = if i % 3 == 2 { 0.14 } else { 0.1 };
        }
        check(
            "continuum_torques",
            tq,
            |k| {
                src.cycle(tick(k0));
                k0 += 1;
                advance(&mut state, k);
                deliver("/nalloc_snake/snake/actuator_states", &state)
            },
            "/nalloc_snake/snake/actuator_commands",
        );
        let hw = runner::build::<SnakeHardwareNode>(
            process(),
            with_ns(args("snake_hardware", "snake.yaml", &[])),
        )
        .unwrap();
        let mut cmd = joint(&legs, 30, 0, false);
        check(
            "snake_hardware",
            hw,
            |k| {
                advance(&mut cmd, k);
                deliver("/nalloc_snake/snake/actuator_commands", &cmd)
            },
            "/nalloc_snake/snake/actuator_states",
        );
    }
}
