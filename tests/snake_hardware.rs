//! The truss-snake fake hardware over real DDS on loopback (`fake_hardware` with `plant: snake`, config/snake.yaml:
//! n = 10 straight 0.1 m × 0.1 m modules, cantilevered along +x under gravity −y). The test process sees 3n leg
//! states at the control rate, its bad commands dropped and counted, the gravity-balancing leg forces (written here
//! by hand from the statics of every distal part, paper 000 Eq 31) holding the legs at their lengths, and the legs
//! going passive (the snake sags) when the commands stop.

mod common;
use common::*;
use continuum_control::bus::msgs::{DiagnosticArray, JointState, Marker};
use nalgebra::{Matrix3, Vector2, Vector3};
use std::time::{Duration, Instant};

const HW: &str = env!("CARGO_BIN_EXE_fake_hardware");
const N: usize = 10;
const L: f64 = 1.0;
const W: f64 = 0.1;
const MASS: f64 = 0.2;

type V2 = Vector2<f64>;

fn cross(a: &V2, b: &V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Straight backbone: plate i at (i L/n, 0), θ = 0, vertices A = (x, w/2), B = (x, −w/2). Returns the leg lengths
/// (side L/n, diagonal √((L/n)² + w²)) and the leg forces holding every distal part against gravity: for module i,
/// Σ f_k u_k = −Σ_{j ≥ i} m g and Σ (Q_k − x_i) × f_k u_k = −Σ_{j ≥ i} (x_j − x_i) × m g.
fn straight_statics() -> (Vec<f64>, Vec<f64>) {
    let g = V2::new(0.0, -9.81);
    let x = |i: usize| V2::new(i as f64 * L / N as f64, 0.0);
    let (a, b) = (
        |i| x(i) + V2::new(0.0, W / 2.0),
        |i| x(i) - V2::new(0.0, W / 2.0),
    );
    let (mut lengths, mut forces) = (vec![], vec![]);
    for i in 1..=N {
        let legs = [(a(i - 1), a(i)), (b(i - 1), b(i)), (b(i - 1), a(i))];
        let mut m = Matrix3::zeros();
        for (k, (p, q)) in legs.iter().enumerate() {
            let u = (q - p).normalize();
            m[(0, k)] = u.x;
            m[(1, k)] = u.y;
            m[(2, k)] = cross(&(q - x(i)), &u);
            lengths.push((q - p).norm());
        }
        let mut rhs = Vector3::zeros();
        for j in i..=N {
            let wj = g * MASS;
            rhs -= Vector3::new(wj.x, wj.y, cross(&(x(j) - x(i)), &wj));
        }
        forces.extend(m.lu().solve(&rhs).unwrap().iter());
    }
    (lengths, forces)
}

fn names() -> Vec<String> {
    (1..=3 * N).map(|k| format!("leg_{k}")).collect()
}

fn command(name: Vec<String>, effort: Vec<f64>) -> JointState {
    JointState {
        name,
        effort,
        ..Default::default()
    }
}

fn diag_value(d: &DiagnosticArray, key: &str) -> Option<f64> {
    d.status
        .iter()
        .find(|s| s.name.contains("snake_hardware"))?
        .values
        .iter()
        .find(|kv| kv.key == key)?
        .value
        .parse()
        .ok()
}

/// Mean leg lengths over `samples` state messages.
fn mean_lengths(sub: &ros2_client::Subscription<JointState>, samples: usize) -> Vec<f64> {
    let mut sum = vec![0.0; 3 * N];
    let mut count = 0;
    take_until(sub, Duration::from_secs(10), |m| {
        for (s, l) in sum.iter_mut().zip(&m.position) {
            *s += l;
        }
        count += 1;
        count >= samples
    });
    assert_eq!(count, samples, "too few states");
    sum.iter().map(|s| s / count as f64).collect()
}

fn max_dev(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Starts the snake fake hardware of config/snake.yaml braked at the straight pose (the statics above).
fn spawn_straight_hardware(procs: &mut Procs, cfg: &str) {
    procs.spawn(
        "snake_hardware",
        HW,
        &[
            "--ros-args",
            "-r",
            "__node:=snake_hardware",
            "--params-file",
            cfg,
            "-p",
            "snake.initial_coeffs:=[0.0, 1.0]",
        ],
    );
}

/// The DDS tests of this file run one after the other (each starts real-time processes; 2 cores).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn snake_states_commands_statics_and_passive_legs_over_dds() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let cfg = config("snake.yaml");
    spawn_straight_hardware(&mut procs, &cfg);
    let mut node = test_node(domain, "snake_test");
    let states = subscribe::<JointState>(&mut node, "/snake/actuator_states");
    let diags = subscribe::<DiagnosticArray>(&mut node, "/diagnostics");
    let shape = subscribe::<Marker>(&mut node, "/snake/shape_marker");
    let cmd_pub = publisher::<JointState>(&mut node, "/snake/actuator_commands");
    let (l0, balance) = straight_statics();

    // 1. states: 3n named legs at the control rate; braked at the straight pose
    let mut first = None;
    assert!(
        take_until(&states, Duration::from_secs(30), |m| {
            first = Some(m);
            true
        }),
        "no actuator states"
    );
    procs.assert_alive();
    let m = first.unwrap();
    assert_eq!(m.name, names());
    assert_eq!(
        (m.position.len(), m.velocity.len(), m.effort.len()),
        (3 * N, 3 * N, 3 * N)
    );
    let mut stamps = vec![];
    take_until(&states, Duration::from_secs(5), |m| {
        stamps.push(m.header.stamp.as_secs_f64());
        stamps.len() >= 1000
    });
    let rate = (stamps.len() - 1) as f64 / (stamps[stamps.len() - 1] - stamps[0]);
    let braked = mean_lengths(&states, 200);
    println!(
        "snake over DDS: {} legs at {rate:.0} Hz (stamps); braked legs off the straight geometry by {:.1e} m",
        m.name.len(),
        max_dev(&braked, &l0)
    );
    // what reaches the test process (a loaded 2-core CI box loses some samples to scheduling) ...
    assert!((700.0..=1100.0).contains(&rate), "state rate {rate:.0} Hz");
    assert!(max_dev(&braked, &l0) < 1e-5, "braked pose");

    // 2. bad commands: dropped and counted, and they do not release the brake
    let mut good = balance.clone();
    good[0] = f64::NAN;
    let mut unknown = names();
    unknown[5] = "leg_31".into();
    let mut repeated = names();
    repeated[1] = "leg_1".into();
    let bad = [
        command(names(), good),
        command(names(), vec![1.0; 3 * N - 1]),
        command(unknown, vec![1.0; 3 * N]),
        command(repeated, vec![1.0; 3 * N]),
        command(names()[..29].to_vec(), vec![1.0; 29]),
    ];
    for m in &bad {
        cmd_pub.publish(m.clone()).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    let (mut dropped, mut loop_rate, mut reports) = (0, 0.0, 0);
    take_until(&diags, Duration::from_secs(8), |d| {
        dropped = diag_value(&d, "inputs_dropped").map_or(dropped, |v| v as u64);
        loop_rate = diag_value(&d, "rate_hz").unwrap_or(loop_rate);
        reports += 1;
        dropped >= bad.len() as u64 && reports >= 3
    });
    println!("plant loop rate from /diagnostics: {loop_rate:.1} Hz");
    // ... and the plant's own loop rate
    assert!(
        (900.0..=1050.0).contains(&loop_rate),
        "loop rate {loop_rate} Hz"
    );
    let still = mean_lengths(&states, 100);
    println!(
        "bad commands: {dropped} of {} dropped; legs after them off the straight geometry by {:.1e} m",
        bad.len(),
        max_dev(&still, &l0)
    );
    assert_eq!(dropped, bad.len() as u64, "every bad command counted");
    assert!(
        max_dev(&still, &l0) < 1e-5,
        "bad commands must not move the plant"
    );

    // 3. the hand-computed gravity-balancing forces, sent at 100 Hz (in shuffled name order, to exercise the
    //    reordering): the legs hold their lengths
    let order: Vec<usize> = (0..3 * N).rev().collect();
    let send = |f: &[f64]| {
        let m = command(
            order.iter().map(|&k| format!("leg_{}", k + 1)).collect(),
            order.iter().map(|&k| f[k]).collect(),
        );
        cmd_pub.publish(m).unwrap();
    };
    let t0 = Instant::now();
    let mut next = Instant::now();
    let mut held = vec![];
    let mut measured_force = vec![0.0; 3 * N];
    let mut samples = 0;
    while t0.elapsed() < Duration::from_secs(2) {
        if Instant::now() >= next {
            send(&balance);
            next += Duration::from_millis(10);
        }
        while let Ok(Some((m, _))) = states.take() {
            if t0.elapsed() > Duration::from_millis(1500) {
                held.push(max_dev(&m.position, &l0));
                for (s, f) in measured_force.iter_mut().zip(&m.effort) {
                    *s += f;
                }
                samples += 1;
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    procs.assert_alive();
    assert!(samples > 100, "states while holding: {samples}");
    let worst_hold = held.iter().fold(0.0f64, |a, b| a.max(*b));
    let force_err = measured_force
        .iter()
        .zip(&balance)
        .map(|(s, f)| (s / samples as f64 - f).abs())
        .fold(0.0, f64::max);
    let fmax = balance.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    println!(
        "balancing forces (largest {fmax:.1} N): legs within {worst_hold:.1e} m of their lengths over the last \
         0.5 s of 2 s; mean measured force off the command by {force_err:.2} N"
    );
    // single samples carry σ = 10 µm of sensor noise: 6σ
    assert!(worst_hold < 6e-5, "legs moved by {worst_hold:e} m");
    assert!(force_err < 0.5, "measured forces {force_err} N off");

    // the shape marker: base + 10 plate centres on the straight line, ~30 Hz
    let mut mstamps = vec![];
    let mut last = None;
    take_until(&shape, Duration::from_secs(5), |m| {
        mstamps.push(m.header.stamp.as_secs_f64());
        last = Some(m);
        mstamps.len() >= 31
    });
    let m = last.expect("no shape marker");
    assert_eq!(m.points.len(), N + 1);
    let tip = m.points[N];
    let mrate = (mstamps.len() - 1) as f64 / (mstamps[mstamps.len() - 1] - mstamps[0]);
    println!(
        "shape marker: {mrate:.1} Hz, tip at ({:.5}, {:.5}) m",
        tip.x, tip.y
    );
    assert!(
        (tip.x - L).abs() < 1e-4 && tip.y.abs() < 1e-4,
        "tip {tip:?}"
    );
    assert!((25.0..=36.0).contains(&mrate), "marker rate {mrate:.1} Hz");

    // 4. stale commands → passive legs: the unsupported snake sags onto its end stops. Judged on the states
    //    themselves (until the legs have given way and the tip has dropped, at most 10 s), not after a fixed time.
    let t_stale = Instant::now();
    let (sagged, tip) = loop {
        let sagged = mean_lengths(&states, 50);
        while let Ok(Some(_)) = shape.take() {} // the markers queued meanwhile: only a fresh one counts
        let mut tip = None;
        take_until(&shape, Duration::from_secs(2), |m| {
            tip = Some(m.points[N]);
            true
        });
        let tip = tip.expect("no shape marker while the legs are passive");
        if (max_dev(&sagged, &l0) > 0.01 && tip.y < -0.1)
            || t_stale.elapsed() > Duration::from_secs(10)
        {
            break (sagged, tip);
        }
    };
    println!(
        "{:.2} s after the last command: legs up to {:.3} m off their lengths, tip at ({:.3}, {:.3}) m",
        t_stale.elapsed().as_secs_f64(),
        max_dev(&sagged, &l0),
        tip.x,
        tip.y
    );
    assert!(
        max_dev(&sagged, &l0) > 0.01,
        "passive legs did not give way"
    );
    assert!(tip.y < -0.1, "the passive snake did not sag: tip {tip:?}");
    assert_eq!(
        procs.interrupt("snake_hardware"),
        Some(0),
        "clean exit on SIGINT"
    );
}

/// `continuum_torques` against the snake hardware, fed by setpoints from this test (the straight arc a = (0, 1)):
/// no command before the first setpoint (MODE_WAITING, the hardware stays braked); ACTIVE with setpoints; a setpoint
/// its model refuses (arc a2 < 0) dropped and counted while the loop goes on; HOLD when setpoints stop; SAFE when the
/// leg states stop (hardware stopped), where the command is the static gravity load of the last pose without
/// feedback — with `model: newton_euler` exactly the hand-computed balancing forces of the lumped plates.
#[test]
fn torques_modes_refused_setpoints_and_the_safe_gravity_command_over_dds() {
    use continuum_control::bus::msgs::{snake_mode, BackboneSetpoint, Header, ModuleWrenches};
    const TQ: &str = env!("CARGO_BIN_EXE_continuum_torques");
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let domain = private_domain();
    let mut procs = Procs::new(domain);
    let cfg = config("snake.yaml");
    spawn_straight_hardware(&mut procs, &cfg);
    procs.spawn(
        "continuum_torques",
        TQ,
        &[
            "--ros-args",
            "-r",
            "__node:=continuum_torques",
            "--params-file",
            &cfg,
            "-p",
            "model:=newton_euler",
        ],
    );
    let mut node = test_node(domain, "torques_test");
    let wrenches = subscribe::<ModuleWrenches>(&mut node, "/snake/module_wrenches");
    let commands = subscribe::<JointState>(&mut node, "/snake/actuator_commands");
    let diags = subscribe::<DiagnosticArray>(&mut node, "/diagnostics");
    let sp_pub = publisher::<BackboneSetpoint>(&mut node, "/snake/backbone_setpoint");
    let (_, balance) = straight_statics();
    let setpoint = |a2: f64| BackboneSetpoint {
        header: Header::now("snake_base"),
        parametrization: 0,
        parametrization_name: "arc".into(),
        coefficients: vec![0.0, a2],
        rates: vec![0.0, 0.0],
        accelerations: vec![0.0, 0.0],
        module_count: N as u32,
        module_width: W,
        ..Default::default()
    };
    let mode_is =
        |want: u8, secs: u64| take_until(&wrenches, Duration::from_secs(secs), |m| m.mode == want);
    // 1. no setpoint yet: waiting, and no command at all
    assert!(
        mode_is(snake_mode::WAITING, 20),
        "MODE_WAITING before the first setpoint"
    );
    while let Ok(Some(_)) = commands.take() {}
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        matches!(commands.take(), Ok(None)),
        "no command may be written before a setpoint"
    );
    // 2. setpoints at 200 Hz (with 5 refused ones among them): active
    let t0 = Instant::now();
    let mut sent_bad = 0;
    let mut k = 0u64;
    while t0.elapsed() < Duration::from_secs(3) {
        let bad = k % 50 == 25 && sent_bad < 5;
        sp_pub
            .publish(setpoint(if bad { -1.0 } else { 1.0 }))
            .unwrap();
        sent_bad += u64::from(bad) as i32;
        k += 1;
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(mode_is(snake_mode::ACTIVE, 2), "MODE_ACTIVE with setpoints");
    let mut dropped = 0.0;
    let counted = take_until(&diags, Duration::from_secs(5), |d| {
        dropped = d
            .status
            .iter()
            .find(|s| s.name.contains("continuum_torques"))
            .and_then(|s| s.values.iter().find(|kv| kv.key == "inputs_dropped"))
            .and_then(|kv| kv.value.parse().ok())
            .unwrap_or(0.0);
        dropped >= 5.0
    });
    assert!(counted, "5 refused setpoints counted (got {dropped})");
    // 3. setpoints stop: the last pose is held (after setpoint_timeout = 0.1 s)
    assert!(
        mode_is(snake_mode::HOLD, 3),
        "MODE_HOLD when the setpoints stop"
    );
    // 4. the hardware stops: states go stale → SAFE, command = static load of the last pose, no feedback
    procs.interrupt("snake_hardware");
    assert!(
        mode_is(snake_mode::SAFE, 5),
        "MODE_SAFE when the leg states stop"
    );
    while let Ok(Some(_)) = commands.take() {}
    let mut worst = f64::INFINITY;
    take_until(&commands, Duration::from_secs(3), |m| {
        worst = m
            .effort
            .iter()
            .zip(&balance)
            .map(|(c, b)| (c - b).abs())
            .fold(0.0, f64::max);
        true
    });
    let scale = balance.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    println!("torques over DDS: {dropped} refused setpoints counted; SAFE command vs hand statics: {worst:.2e} N (of {scale:.1} N)");
    assert!(
        worst < 1e-9 * scale,
        "SAFE command {worst:e} N off the gravity load"
    );
    procs.interrupt("continuum_torques");
}
