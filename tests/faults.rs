//! Faults under `continuum launch`, as a user would meet them: every node kind is killed with SIGKILL (no orderly
//! exit, no safe command from it) while its system is in control. The launcher restarts it; the system is back in
//! control within 2 s of the kill, judged by the header stamps of the controller's own state messages (the system
//! clock of the node, so this test's discovery of a restarted node does not count). While an input of a controller
//! is gone its controller is in the mode the product defines for it, on every sample from the input's timeout after
//! the kill until it is back in control after the restarted process started (`/proc` start time): SAFE while a
//! plant is gone (its state is stale), HOLD while the snake's setpoint source is gone (its setpoint is stale, the
//! leg states fresh). (The ~0.2 s from the restarted process's start to its first output is not told apart: a
//! sample in control there is taken as the recovery.) The container of `launch all` is killed as a whole (its ten
//! nodes restart together). The recorder of `launch all --record` is not restarted by design
//! (`cli::launch::add_recorder`): its crash is reported and control goes on, untouched.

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
        Launch::start_with(system, domain, &[])
    }

    /// [`Launch::start`] with more arguments of `continuum launch`.
    fn start_with(system: &str, domain: u16, extra: &[&str]) -> Launch {
        let mut child = Command::new(BIN)
            .args(["launch", system, "--no-status"])
            .args(extra)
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
                // (a failing test panics while it holds the lock to print the output: keep reading)
                let mut s = e.lock().unwrap_or_else(|p| p.into_inner());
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

/// The system-clock time (s) at which process `pid` was started, rounded down to the kernel's clock tick
/// (`/proc/<pid>/stat` starttime, 10 ms): nothing the process sends can be stamped earlier.
fn started_at(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let ticks: u64 = stat
        .rsplit(')')
        .next()?
        .split_whitespace()
        .nth(19)?
        .parse()
        .ok()?;
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let clock = |id| {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        unsafe { libc::clock_gettime(id, &mut ts) };
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    };
    // the system clock at boot: starttime counts from boot (CLOCK_BOOTTIME)
    let boot = clock(libc::CLOCK_REALTIME) - clock(libc::CLOCK_BOOTTIME);
    Some(boot + ticks as f64 / hz)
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

/// A controller state message reduced to what the test judges: its header stamp (s, system clock) and its mode.
trait Judge: continuum_control::bus::msgs::RosMessage {
    /// The mode of the law running.
    const ACTIVE: u8;
    fn stamp(&self) -> f64;
    fn mode(&self) -> u8;
}

impl Judge for ShoulderControllerState {
    const ACTIVE: u8 = shoulder_mode::COMPUTED_TORQUE;
    fn stamp(&self) -> f64 {
        self.header.stamp.as_secs_f64()
    }
    fn mode(&self) -> u8 {
        self.mode
    }
}
impl Judge for RodControllerState {
    const ACTIVE: u8 = rod_mode::ACTIVE;
    fn stamp(&self) -> f64 {
        self.header.stamp.as_secs_f64()
    }
    fn mode(&self) -> u8 {
        self.mode
    }
}
impl Judge for ModuleWrenches {
    const ACTIVE: u8 = snake_mode::ACTIVE;
    fn stamp(&self) -> f64 {
        self.header.stamp.as_secs_f64()
    }
    fn mode(&self) -> u8 {
        self.mode
    }
}

/// Waits (≤ `timeout`) for a message in control stamped after `after` (s); returns its stamp.
fn back_in_control<M: Judge>(
    sub: &ros2_client::Subscription<M>,
    after: f64,
    timeout: Duration,
) -> Option<f64> {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        match sub.take() {
            Ok(Some((m, _))) => {
                if m.stamp() > after && m.mode() == M::ACTIVE {
                    return Some(m.stamp());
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
    let Some(first) = back_in_control(sub, 0.0, Duration::from_secs(60)) else {
        return false;
    };
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        match sub.take() {
            Ok(Some((m, _))) => {
                if m.mode() == M::ACTIVE && m.stamp() >= first + span {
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

/// What the controller must show while the killed node is gone.
/// How much later than the test saw the victim dead its last message may still arrive at the controller, which
/// judges an input's age from its arrival: a datagram sent just before the SIGKILL waits in a socket until the
/// controller's DDS thread runs, a few ms on a loaded 2-core machine, rarely more. 50 ms keeps a flake out and still
/// judges the 0.6-0.8 s of every episode after it.
const IN_FLIGHT: f64 = 0.05;

#[derive(Clone, Copy)]
enum Gone {
    /// The controller itself: nothing to judge until its restart is back in control.
    Controller,
    /// An input of the controller: from `grace` s after the kill (the input's timeout: the controller legitimately
    /// runs its law on the last input until it is that old) until it is back in control after the restarted
    /// process started (no output of the restarted process can be older), every sample is in `mode` (`name`),
    /// but for at most `excused` samples in control before the first of them (the state watchdog's stall excuse,
    /// `control::guard::Guard::check_late`: once per input sample, before it trips); and there are such samples
    /// before the restarted process started.
    Input {
        mode: u8,
        name: &'static str,
        grace: f64,
        excused: usize,
        /// A stricter mode also accepted in the window (the snake's SAFE while its setpoint source is gone: a leg
        /// state late past `state_timeout` on a loaded machine rightly gives SAFE, the static load without
        /// feedback, instead of HOLD); never the law running.
        also: Option<u8>,
    },
}

/// A plant (hardware) killed: its controller's state input goes stale after `state_timeout` (of the controller
/// `node` in `config/{file}`) → the safe state `safe`.
fn plant_gone(file: &str, node: &str, safe: u8) -> Gone {
    Gone::Input {
        mode: safe,
        name: "SAFE",
        grace: config_f64(file, node, "state_timeout") + IN_FLIGHT,
        excused: 1,
        also: None,
    }
}

/// Kills `victim` of launch `l` and measures the recovery of the system whose controller publishes on `sub`
/// (a [`subscribe_every`] subscription: every sample of the episode is judged); checks what `gone` says the
/// controller shows meanwhile. Returns the time from the kill to back in control (s).
fn kill_and_recover<M: Judge>(
    l: &Launch,
    sub: &ros2_client::Subscription<M>,
    victim: &str,
    gone: Gone,
) -> f64 {
    // in control, and for longer than the launcher's start-up grace of the node restarted last
    assert!(
        in_control_for(sub, 2.5),
        "{victim}: the system was never in control for 2.5 s:\n{}",
        l.err.lock().unwrap()
    );
    drain(sub);
    let (old, t_kill) = l.sigkill(victim);
    // every sample stamped after the kill, until one in control stamped after the restarted process started
    let mut samples: Vec<(f64, u8)> = vec![];
    let mut new: Option<(u32, f64)> = None;
    let mut polled: Option<Instant> = None;
    let t0 = Instant::now();
    loop {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "{victim}: not back in control within 20 s (restarted: {new:?}):\n{}",
            l.err.lock().unwrap()
        );
        if new.is_none() && polled.is_none_or(|p| p.elapsed() >= Duration::from_millis(5)) {
            polled = Some(Instant::now());
            new = l
                .pid_of(victim)
                .filter(|&p| p != old)
                .and_then(|p| Some((p, started_at(p)?)));
        }
        match sub.take() {
            Ok(Some((m, _))) => {
                if m.stamp() > t_kill {
                    samples.push((m.stamp(), m.mode()));
                }
            }
            _ => {
                let back = new.is_some_and(|(_, start)| {
                    samples.iter().any(|&(t, m)| m == M::ACTIVE && t >= start)
                });
                if back {
                    break;
                }
                std::thread::sleep(Duration::from_micros(500));
            }
        }
    }
    let (new, start) = new.unwrap();
    let t_back = samples
        .iter()
        .find(|&&(t, m)| m == M::ACTIVE && t >= start)
        .unwrap()
        .0;
    let dt = t_back - t_kill;
    let mut meanwhile = String::new();
    if let Gone::Input {
        mode,
        name,
        grace,
        excused,
        also,
    } = gone
    {
        let from = t_kill + grace;
        // the first `grace` after the kill: the law on the last input, or already `mode`
        let early: Vec<(f64, u8)> = samples
            .iter()
            .filter(|&&(t, m)| t <= from && m != M::ACTIVE && m != mode)
            .map(|&(t, m)| (t - t_kill, m))
            .collect();
        assert!(
            early.is_empty(),
            "{victim}: modes other than in control or {name} within {:.3} s of the kill: {} samples, \
             first {:?} (stamp − kill s, mode)",
            grace,
            early.len(),
            early.first()
        );
        // from the input's timeout until back in control after the restarted process started: `mode`, every
        // sample (in control before the restart would be the law on a stale input; `t_back` is the first in
        // control after it, so what comes between is judged too: no other mode)
        let window: Vec<(f64, u8)> = samples
            .iter()
            .copied()
            .filter(|&(t, _)| t > from && t < t_back)
            .collect();
        let before_restart = window
            .iter()
            .filter(|&&(t, m)| t < start && m == mode)
            .count();
        let first = window.iter().position(|&(_, m)| m == mode);
        let wrong: Vec<(f64, u8)> = window
            .iter()
            .enumerate()
            .filter(|&(i, &(_, m))| {
                m != mode && Some(m) != also && !(m == M::ACTIVE && first.is_none_or(|f| i < f))
            })
            .map(|(_, &s)| s)
            .collect();
        let late_active = window
            .iter()
            .take(first.unwrap_or(window.len()))
            .filter(|&&(_, m)| m == M::ACTIVE)
            .count();
        let n = window.len() - late_active;
        let first_fault = samples.iter().find(|&&(_, m)| m == mode).map(|s| s.0);
        let last_fault = samples
            .iter()
            .rev()
            .find(|&&(t, m)| m == mode && t < t_back)
            .map(|s| s.0);
        meanwhile = format!(
            ", {name} from {:.3} s to {:.3} s after the kill ({n} samples after the {:.0} ms timeout + in flight, {} of them \
             before the restarted process started {:.3} s after the kill{})",
            first_fault.map_or(f64::NAN, |t| t - t_kill),
            last_fault.map_or(f64::NAN, |t| t - t_kill),
            grace * 1e3,
            before_restart,
            start - t_kill,
            if late_active > 0 {
                format!(", {late_active} in control after the timeout before it")
            } else {
                String::new()
            }
        );
        assert!(
            wrong.is_empty(),
            "{victim}: not {name} between its timeout and back in control: {} of {} samples, first \
             {:?} (stamp − kill s, mode){meanwhile}",
            wrong.len(),
            window.len(),
            wrong.first().map(|&(t, m)| (t - t_kill, m))
        );
        assert!(
            late_active <= excused,
            "{victim}: {late_active} samples in control on an input older than its timeout{meanwhile}"
        );
        assert!(
            before_restart > 0,
            "{victim}: no {name} sample before the restart{meanwhile}"
        );
    }
    println!(
        "SIGKILL {victim} (pid {old} → {new}): back in control {dt:.3} s after the kill{meanwhile}"
    );
    assert!(
        dt <= 2.0,
        "{victim}: back in control only {dt:.3} s after the kill"
    );
    dt
}

/// One launch at a time: five launches at once (one of them `launch all --record`) on a 2-core machine made the
/// restarts themselves slow (the container's rod back only 2.04 s after the kill in CI) and the loops late.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn sigkill_of_each_shoulder_node_recovers_within_2_s() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let domain = private_domain();
    let l = Launch::start("shoulder", domain);
    let mut node = test_node(domain, "faults_shoulder");
    let sub = subscribe_every::<ShoulderControllerState>(&mut node, "/shoulder/controller_state");
    let plant = plant_gone("shoulder.yaml", "shoulder_controller", shoulder_mode::SAFE);
    kill_and_recover(&l, &sub, "shoulder_hardware", plant);
    kill_and_recover(&l, &sub, "shoulder_controller", Gone::Controller);
}

#[test]
fn sigkill_of_each_rod_node_recovers_within_2_s() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let domain = private_domain();
    let l = Launch::start("rod", domain);
    let mut node = test_node(domain, "faults_rod");
    let sub = subscribe_every::<RodControllerState>(&mut node, "/rod/controller_state");
    let plant = plant_gone("rod.yaml", "boundary_damper", rod_mode::SAFE);
    kill_and_recover(&l, &sub, "rod_hardware", plant);
    kill_and_recover(&l, &sub, "boundary_damper", Gone::Controller);
}

#[test]
fn sigkill_of_each_snake_node_recovers_within_2_s() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let domain = private_domain();
    let l = Launch::start("snake", domain);
    let mut node = test_node(domain, "faults_snake");
    let sub = subscribe_every::<ModuleWrenches>(&mut node, "/snake/module_wrenches");
    // the leg states stale: the static load of the last setpoint pose without feedback (SAFE), not HOLD
    let plant = plant_gone("snake.yaml", "continuum_torques", snake_mode::SAFE);
    kill_and_recover(&l, &sub, "snake_hardware", plant);
    kill_and_recover(&l, &sub, "continuum_torques", Gone::Controller);
    // a lost setpoint source (the leg states fresh): the last pose held still with PD (HOLD; SAFE only where a
    // leg state came late, never the law on the stale setpoint), once the
    // setpoint is `setpoint_timeout` old (its freshness has no stall excuse: the last setpoint may still have been
    // in flight when the test saw the source dead, IN_FLIGHT more), then the torques follow the new source
    let source = Gone::Input {
        mode: snake_mode::HOLD,
        name: "HOLD",
        grace: config_f64("snake.yaml", "continuum_torques", "setpoint_timeout") + IN_FLIGHT,
        excused: 0,
        also: Some(snake_mode::SAFE),
    };
    kill_and_recover(&l, &sub, "backbone_setpoints", source);
}

#[test]
fn sigkill_of_the_container_restarts_all_its_nodes_within_2_s() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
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
            back_in_control(&shoulder, t_kill, Duration::from_secs(20)),
        ),
        (
            "rod",
            back_in_control(&rod, t_kill, Duration::from_secs(20)),
        ),
        (
            "snake",
            back_in_control(&snake, t_kill, Duration::from_secs(20)),
        ),
    ] {
        let t =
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

/// The recorder of `launch all --record DIR` SIGKILLed while the three systems are in control. Documented
/// behaviour (`cli::launch::add_recorder`): the recorder is not restarted (a second run would find its bag
/// directory taken) and not `required` — the launcher reports the crash and control goes on. So: the launcher
/// says so, no recorder process comes back, the launch keeps running, and every sample of the three controllers
/// for 2 s of their own stamps after the kill is in control (not one SAFE — or HOLD, for the snake).
#[test]
fn sigkill_of_the_recorder_is_reported_and_control_goes_on() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let domain = private_domain();
    let dir = format!(
        "{}/faults_record_{}_{domain}",
        env!("CARGO_TARGET_TMPDIR"),
        std::process::id()
    );
    let _ = std::fs::remove_dir_all(&dir);
    let mut l = Launch::start_with("all", domain, &["--record", &dir]);
    let (ctx, mut node) = test_node_ctx(domain, "faults_recorder");
    let shoulder =
        subscribe_every::<ShoulderControllerState>(&mut node, "/shoulder/controller_state");
    let rod = subscribe_every::<RodControllerState>(&mut node, "/rod/controller_state");
    let snake = subscribe_every::<ModuleWrenches>(&mut node, "/snake/module_wrenches");
    // the recorder starts first, the others 1 s later: 2.5 s in control is past its start-up grace (2 s)
    for (what, ok) in [
        ("shoulder", in_control_for(&shoulder, 2.5)),
        ("rod", in_control_for(&rod, 2.5)),
        ("snake", in_control_for(&snake, 2.5)),
    ] {
        assert!(ok, "{what} never in control:\n{}", l.err.lock().unwrap());
    }
    // it records: its own process (not in the container), its reader of a controller state (no node of the
    // container reads one), its bag file written
    assert!(
        l.pid_of("recorder").is_some(),
        "no recorder process:\n{}",
        l.err.lock().unwrap()
    );
    assert!(
        wait_for_reader(&ctx, "/shoulder/controller_state", Duration::from_secs(10)),
        "the recorder's reader was never discovered"
    );
    let mcap = || -> u64 {
        std::fs::read_dir(&dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.path().extension().is_some_and(|x| x == "mcap"))
            .filter_map(|e| e.metadata().ok())
            .map(|m| m.len())
            .sum()
    };
    let t0 = Instant::now();
    while mcap() == 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the recorder wrote nothing to {dir}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    drain(&shoulder);
    drain(&rod);
    drain(&snake);
    let (old, t_kill) = l.sigkill("recorder");
    let bag = mcap();
    // the launcher's decision, a condition: its notice that the recorder is not restarted
    let t0 = Instant::now();
    let notice = loop {
        let err = l.err.lock().unwrap().clone();
        if let Some(line) = err.lines().find(|s| {
            s.contains("node 'recorder' was killed by signal 9") && s.contains("not restarted")
        }) {
            break line.to_string();
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "the launcher did not report the recorder's death:\n{err}"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    // control goes on: every sample of each controller, until 2 s of its stamps after the kill, in control
    let mut figures = vec![];
    fn in_control_through<M: Judge>(
        sub: &ros2_client::Subscription<M>,
        t_kill: f64,
        span: f64,
    ) -> Result<usize, String> {
        let mut n = 0;
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(30) {
            match sub.take() {
                Ok(Some((m, _))) => {
                    let t = m.stamp();
                    if t <= t_kill {
                        continue;
                    }
                    if m.mode() != M::ACTIVE {
                        return Err(format!(
                            "mode {} at {:.3} s after the kill",
                            m.mode(),
                            t - t_kill
                        ));
                    }
                    n += 1;
                    if t >= t_kill + span {
                        return Ok(n);
                    }
                }
                _ => std::thread::sleep(Duration::from_micros(500)),
            }
        }
        Err(format!("only {n} samples in 30 s"))
    }
    for (what, r) in [
        ("shoulder", in_control_through(&shoulder, t_kill, 2.0)),
        ("rod", in_control_through(&rod, t_kill, 2.0)),
        ("snake", in_control_through(&snake, t_kill, 2.0)),
    ] {
        let n = r.unwrap_or_else(|e| {
            panic!(
                "{what}: out of control after the recorder's SIGKILL: {e}:\n{}",
                l.err.lock().unwrap()
            )
        });
        figures.push(format!("{what} {n}"));
    }
    assert!(
        l.pid_of("recorder").is_none(),
        "the recorder was restarted:\n{}",
        l.err.lock().unwrap()
    );
    assert!(
        matches!(l.child.try_wait(), Ok(None)),
        "the launch stopped with its recorder:\n{}",
        l.err.lock().unwrap()
    );
    println!(
        "SIGKILL recorder (pid {old}, bag {bag} B): \"{}\"; not restarted; in control on every sample for 2 s \
         after the kill ({})",
        notice.trim(),
        figures.join(", ")
    );
    drop(l);
    let _ = std::fs::remove_dir_all(&dir);
}
