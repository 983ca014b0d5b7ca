//! Faults under `continuum launch`, as a user would meet them: every node kind is killed with SIGKILL (no orderly
//! exit, no safe command from it) while its system is in control. The launcher restarts it; while a plant is gone
//! its controller is in its safe state; the system is back in control within 2 s of the kill, judged by the header
//! stamps of the controller's own state messages (the system clock of the node, so this test's discovery of a
//! restarted node does not count). The container of `launch all` is killed as a whole (its seven nodes restart
//! together).

mod common;
use common::*;
use continuum_control::bus::msgs::{
    rod_mode, shoulder_mode, snake_mode, ModuleWrenches, RodControllerState,
    ShoulderControllerState, Time,
};
use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_continuum");

/// The launcher and everything it started, killed when dropped.
struct Launch {
    child: Child,
    err: Arc<Mutex<String>>,
}

impl Launch {
    fn start(system: &str, domain: u16) -> Launch {
        let mut child = Command::new(BIN)
            .args(["launch", system, "--no-status"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env_remove("CONTINUUM_CONFIG_DIR")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .expect("spawn continuum");
        let err = Arc::new(Mutex::new(String::new()));
        let e = err.clone();
        let r = BufReader::new(child.stderr.take().unwrap());
        std::thread::spawn(move || {
            for l in r.lines().map_while(Result::ok) {
                let mut s = e.lock().unwrap();
                s.push_str(&l);
                s.push('\n');
            }
        });
        Launch { child, err }
    }

    /// The pid of the child process running launch-file node (or container) `name`.
    fn pid_of(&self, name: &str) -> Option<u32> {
        let me = self.child.id();
        std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
            let p: u32 = e.file_name().to_string_lossy().parse().ok()?;
            let stat = std::fs::read_to_string(format!("/proc/{p}/stat")).ok()?;
            let ppid: u32 = stat
                .rsplit(')')
                .next()?
                .split_whitespace()
                .nth(1)?
                .parse()
                .ok()?;
            let cmd = std::fs::read(format!("/proc/{p}/cmdline")).ok()?;
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            let ours = cmd.contains(&format!("__node:={name} "))
                || cmd.ends_with(&format!("__node:={name}"));
            let container = name == "container" && cmd.contains("continuum_container");
            (ppid == me && (ours || container)).then_some(p)
        })
    }

    /// SIGKILLs the process of `name` and waits until it is dead; returns its pid and the system-clock time of
    /// its death (s).
    fn sigkill(&self, name: &str) -> (u32, f64) {
        let pid = self
            .pid_of(name)
            .unwrap_or_else(|| panic!("no process for {name}:\n{}", self.err.lock().unwrap()));
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        let t0 = Instant::now();
        while !dead(pid) {
            assert!(
                t0.elapsed() < Duration::from_secs(5),
                "{name} survived SIGKILL"
            );
            std::thread::sleep(Duration::from_micros(200));
        }
        (pid, Time::now().as_secs_f64())
    }
}

/// Gone, or a zombie waiting to be reaped.
fn dead(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        Ok(st) => st
            .rsplit(')')
            .next()
            .is_some_and(|s| s.trim_start().starts_with('Z')),
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        let pid = self.child.id() as i32;
        unsafe { libc::kill(-pid, libc::SIGINT) };
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(15) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        unsafe { libc::kill(-pid, libc::SIGKILL) };
        let _ = self.child.wait();
    }
}

/// A controller state message reduced to what the test judges: its header stamp (s, system clock), whether it
/// is the law running, whether it is the safe state.
trait Judge: continuum_control::bus::msgs::RosMessage {
    fn judge(&self) -> (f64, bool, bool);
}

impl Judge for ShoulderControllerState {
    fn judge(&self) -> (f64, bool, bool) {
        (
            self.header.stamp.as_secs_f64(),
            self.mode == shoulder_mode::COMPUTED_TORQUE,
            self.mode == shoulder_mode::SAFE,
        )
    }
}
impl Judge for RodControllerState {
    fn judge(&self) -> (f64, bool, bool) {
        (
            self.header.stamp.as_secs_f64(),
            self.mode == rod_mode::ACTIVE,
            self.mode == rod_mode::SAFE,
        )
    }
}
impl Judge for ModuleWrenches {
    fn judge(&self) -> (f64, bool, bool) {
        (
            self.header.stamp.as_secs_f64(),
            self.mode == snake_mode::ACTIVE,
            self.mode == snake_mode::SAFE || self.mode == snake_mode::HOLD,
        )
    }
}

/// Waits (≤ `timeout`) for a message in control stamped after `after` (s) — with `safe_first`, only one after
/// a safe (or hold) message (a controller that lost its plant still runs its law on the last state until it is
/// `state_timeout` old); returns its stamp and whether a safe message was seen before it.
fn back_in_control<M: Judge>(
    sub: &ros2_client::Subscription<M>,
    after: f64,
    timeout: Duration,
    safe_first: bool,
) -> Option<(f64, bool)> {
    let t0 = Instant::now();
    let mut safe_seen = false;
    while t0.elapsed() < timeout {
        match sub.take() {
            Ok(Some((m, _))) => {
                let (t, active, safe) = m.judge();
                if t <= after {
                    continue;
                }
                safe_seen |= safe;
                if active && (safe_seen || !safe_first) {
                    return Some((t, safe_seen));
                }
            }
            _ => std::thread::sleep(Duration::from_micros(500)),
        }
    }
    None
}

/// Waits until the system has been in control for `span` of its own (stamped) time: past the launcher's start-up
/// grace (2 s), a kill is a crash to restart, not a failed start.
fn in_control_for<M: Judge>(sub: &ros2_client::Subscription<M>, span: f64) -> bool {
    let Some((first, _)) = back_in_control(sub, 0.0, Duration::from_secs(60), false) else {
        return false;
    };
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        match sub.take() {
            Ok(Some((m, _))) => {
                let (t, active, _) = m.judge();
                if active && t >= first + span {
                    return true;
                }
            }
            _ => std::thread::sleep(Duration::from_micros(500)),
        }
    }
    false
}

fn drain<M: Judge>(sub: &ros2_client::Subscription<M>) {
    while let Ok(Some(_)) = sub.take() {}
}

/// Kills `victim` of launch `l` and measures the recovery of the system whose controller publishes on `sub`;
/// `expect_safe`: the controller must have been in its safe state meanwhile (a plant was killed).
fn kill_and_recover<M: Judge>(
    l: &Launch,
    sub: &ros2_client::Subscription<M>,
    victim: &str,
    expect_safe: bool,
) -> f64 {
    // in control, and for longer than the launcher's start-up grace of the node restarted last
    assert!(
        in_control_for(sub, 2.5),
        "{victim}: the system was never in control for 2.5 s:\n{}",
        l.err.lock().unwrap()
    );
    drain(sub);
    let (old, t_kill) = l.sigkill(victim);
    let r = back_in_control(sub, t_kill, Duration::from_secs(20), expect_safe);
    let Some((t_back, safe_seen)) = r else {
        panic!(
            "{victim}: not back in control within 20 s:\n{}",
            l.err.lock().unwrap()
        );
    };
    let dt = t_back - t_kill;
    // the launcher restarted it (a new process)
    let t0 = Instant::now();
    let new = loop {
        match l.pid_of(victim) {
            Some(p) if p != old => break p,
            _ if t0.elapsed() > Duration::from_secs(10) => {
                panic!("{victim} was not restarted:\n{}", l.err.lock().unwrap())
            }
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    };
    println!(
        "SIGKILL {victim} (pid {old} → {new}): back in control {:.3} s after the kill{}",
        dt,
        if safe_seen {
            ", safe state meanwhile"
        } else {
            ""
        }
    );
    assert!(
        dt <= 2.0,
        "{victim}: back in control only {dt:.3} s after the kill"
    );
    dt
}

#[test]
fn sigkill_of_each_shoulder_node_recovers_within_2_s() {
    let domain = private_domain();
    let l = Launch::start("shoulder", domain);
    let mut node = test_node(domain, "faults_shoulder");
    let sub = subscribe::<ShoulderControllerState>(&mut node, "/shoulder/controller_state");
    kill_and_recover(&l, &sub, "shoulder_hardware", true);
    kill_and_recover(&l, &sub, "shoulder_controller", false);
}

#[test]
fn sigkill_of_each_rod_node_recovers_within_2_s() {
    let domain = private_domain();
    let l = Launch::start("rod", domain);
    let mut node = test_node(domain, "faults_rod");
    let sub = subscribe::<RodControllerState>(&mut node, "/rod/controller_state");
    kill_and_recover(&l, &sub, "rod_hardware", true);
    kill_and_recover(&l, &sub, "boundary_damper", false);
}

#[test]
fn sigkill_of_each_snake_node_recovers_within_2_s() {
    let domain = private_domain();
    let l = Launch::start("snake", domain);
    let mut node = test_node(domain, "faults_snake");
    let sub = subscribe::<ModuleWrenches>(&mut node, "/snake/module_wrenches");
    kill_and_recover(&l, &sub, "snake_hardware", true);
    kill_and_recover(&l, &sub, "continuum_torques", false);
    // a lost setpoint source: the torques hold the last pose (HOLD), then follow again
    kill_and_recover(&l, &sub, "backbone_setpoints", true);
}

#[test]
fn sigkill_of_the_container_restarts_all_seven_nodes_within_2_s() {
    let domain = private_domain();
    let l = Launch::start("all", domain);
    let mut node = test_node(domain, "faults_all");
    let shoulder = subscribe::<ShoulderControllerState>(&mut node, "/shoulder/controller_state");
    let rod = subscribe::<RodControllerState>(&mut node, "/rod/controller_state");
    let snake = subscribe::<ModuleWrenches>(&mut node, "/snake/module_wrenches");
    for (what, ok) in [
        ("shoulder", in_control_for(&shoulder, 2.5)),
        ("rod", in_control_for(&rod, 2.5)),
        ("snake", in_control_for(&snake, 2.5)),
    ] {
        assert!(ok, "{what} never in control:\n{}", l.err.lock().unwrap());
    }
    drain(&shoulder);
    drain(&rod);
    drain(&snake);
    let (old, t_kill) = l.sigkill("container");
    for (what, r) in [
        (
            "shoulder",
            back_in_control(&shoulder, t_kill, Duration::from_secs(20), false),
        ),
        (
            "rod",
            back_in_control(&rod, t_kill, Duration::from_secs(20), false),
        ),
        (
            "snake",
            back_in_control(&snake, t_kill, Duration::from_secs(20), false),
        ),
    ] {
        let (t, _) =
            r.unwrap_or_else(|| panic!("{what}: not back within 20 s:\n{}", l.err.lock().unwrap()));
        println!(
            "SIGKILL container (pid {old}): {what} back in control {:.3} s after the kill",
            t - t_kill
        );
        assert!(
            t - t_kill <= 2.0,
            "{what}: back in control only {:.3} s after the kill",
            t - t_kill
        );
    }
    assert!(
        l.pid_of("container").is_some_and(|p| p != old),
        "the container was not restarted"
    );
}
