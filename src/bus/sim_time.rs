//! Sim time and lock-step simulation: where a node's cycles come from when the wall clock is not the time base.
//!
//! Two runners beside the wall-clock [`spawn_loop`]; all three hand the body the same [`Tick`], so a node's
//! read → update → write body is written once ([`Cycles`] picks the runner from the node's parameters):
//!
//! - [`spawn_lockstep`] (the fake hardware with `lockstep: true`, the source of sim time): step k publishes
//!   `/clock` = t_k = k·period and the states stamped t_k, then **waits** for the command stamped t_k, and only then
//!   integrates one period with it. If no such command comes within `lockstep_timeout` (wall clock) it keeps waiting —
//!   sim time does not advance — counts a timeout and re-sends `/clock` and the same state message (a reply lost
//!   before discovery completed is asked for again).
//! - [`Cycles::SimTime`] (controllers with `use_sim_time: true`): event-driven, one cycle per step of sim time.
//!   A cycle at t runs when every required input has delivered a message stamped t (the controllers: the state;
//!   `continuum_torques`: the state **and** the setpoint of the same step; `backbone_setpoints`: `/clock`), so the
//!   result never depends on the order in which the inputs arrived. Everything published is stamped t, so a command
//!   carries the stamp of the state it answers. An input re-sent with the stamp already answered gives a `repeat`
//!   tick: the body re-publishes what it published for that step without advancing anything.
//!
//! Code written against `Instant` (the [`Guard`](crate::control::guard::Guard) watchdog, input ages) runs unchanged
//! under sim time: [`SimClock::instant`] maps sim time t onto `epoch + t` for a fixed epoch, so every difference
//! of two such instants is the exact difference of the sim times, and timeouts are applied in sim time. With a seeded
//! plant and a deterministic controller, a closed-loop run is then a function of its parameters alone: the command
//! streams of two runs are bit-identical, whatever the machine load (`tests/lockstep.rs`).
//!
//! `/clock` is absolute (not namespaced, ROS convention), `rosgraph_msgs/Clock`, with our QoS (reliable, volatile,
//! keep-last 10), which rclpy's default `/clock` subscription (`use_sim_time: true`) matches.

use crate::bus::msgs::Time;
use crate::bus::rt::{spawn_loop, LoopConfig, LoopHandle, LoopStats, Tick};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The simulation clock topic (absolute: ROS convention, not moved by a namespace).
pub const CLOCK_TOPIC: &str = "/clock";

/// Inputs a [`SimClock`] tracks (indices `0..MAX_INPUTS`).
pub const MAX_INPUTS: usize = 4;

/// The input a controller's `/clock` goes to ([`Cycles::watch_clock`]).
pub const WATCH_INPUT: usize = MAX_INPUTS - 1;

/// Sim time may run this many periods ahead of the last step before a watched runner ticks on `/clock` alone.
pub const WATCH_LEAD_PERIODS: u64 = 5;

/// How often a waiting runner looks at its stop flags.
const POLL: Duration = Duration::from_millis(20);

#[derive(Clone, Copy, Debug, Default)]
struct Input {
    /// Stamp of the latest message, ns of sim time.
    stamp: Option<u64>,
    /// Messages so far.
    arrivals: u64,
}

/// The sim-time view of a node: the latest stamp of each of its inputs, and the mapping of sim time onto `Instant`.
///
/// Subscription callbacks call [`arrive`](Self::arrive) for every valid message; the runners wait on it.
#[derive(Debug)]
pub struct SimClock {
    epoch: Instant,
    inputs: Mutex<[Input; MAX_INPUTS]>,
    changed: Condvar,
}

/// What a follower's wait found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Event {
    /// Every required input is at this new stamp.
    Step(u64),
    /// The stamp already answered was delivered again.
    Repeat,
}

impl SimClock {
    /// A clock with no input seen yet.
    pub fn new() -> Arc<SimClock> {
        Arc::new(SimClock {
            epoch: Instant::now(),
            inputs: Mutex::new([Input::default(); MAX_INPUTS]),
            changed: Condvar::new(),
        })
    }

    /// The instant standing for sim time `ns` (`epoch + ns`: differences are exact).
    pub fn instant(&self, ns: u64) -> Instant {
        self.epoch + Duration::from_nanos(ns)
    }

    /// Records a message stamped `stamp` on input `k` (< [`MAX_INPUTS`]) and wakes the runner. Returns the instant
    /// to store it with, or `None` for a stamp that is no sim time (negative, or `nanosec` ≥ 1e9): the caller
    /// drops and counts that message.
    pub fn arrive(&self, k: usize, stamp: &Time) -> Option<Instant> {
        let ns = stamp.as_nanos()?;
        let mut g = self.inputs.lock().unwrap_or_else(|e| e.into_inner());
        let i = &mut g[k.min(MAX_INPUTS - 1)];
        i.stamp = Some(ns);
        i.arrivals += 1;
        drop(g);
        self.changed.notify_all();
        Some(self.instant(ns))
    }

    /// The latest stamp of input `k`, ns.
    pub fn latest(&self, k: usize) -> Option<u64> {
        self.inputs.lock().unwrap_or_else(|e| e.into_inner())[k.min(MAX_INPUTS - 1)].stamp
    }

    /// Waits up to `timeout` until input `k` holds a stamp ≥ `ns`; returns whether it does.
    pub fn wait_stamp(&self, k: usize, ns: u64, timeout: Duration) -> bool {
        let g = self.inputs.lock().unwrap_or_else(|e| e.into_inner());
        let (g, _) = self
            .changed
            .wait_timeout_while(g, timeout, |i| i[k].stamp.is_none_or(|s| s < ns))
            .unwrap_or_else(|e| e.into_inner());
        g[k].stamp.is_some_and(|s| s >= ns)
    }

    /// The follower's condition: every input of `req` at one stamp s ≠ `last` → `Step(s)`; every input at `last`
    /// and `req[0]` delivered again since (`arrivals` ≠ `seen`) → `Repeat`. Waits up to `timeout`.
    fn wait_event(
        &self,
        req: &[usize],
        last: Option<u64>,
        seen: &mut u64,
        timeout: Duration,
    ) -> Option<Event> {
        let decide = |i: &[Input; MAX_INPUTS]| -> Option<Event> {
            let s = i[req[0]].stamp?;
            if req.iter().any(|&k| i[k].stamp != Some(s)) {
                return None;
            }
            if Some(s) != last {
                Some(Event::Step(s))
            } else if i[req[0]].arrivals != *seen {
                Some(Event::Repeat)
            } else {
                None
            }
        };
        let g = self.inputs.lock().unwrap_or_else(|e| e.into_inner());
        let (g, _) = self
            .changed
            .wait_timeout_while(g, timeout, |i| decide(i).is_none())
            .unwrap_or_else(|e| e.into_inner());
        let ev = decide(&g);
        if ev.is_some() {
            *seen = g[req[0]].arrivals;
        }
        ev
    }
}

/// Where a node's cycles come from; see the module docs.
pub enum Cycles {
    /// The fixed-rate wall-clock runner ([`spawn_loop`]): the default, real-time mode.
    RealTime,
    /// One cycle per step of sim time, when every input in `inputs` (indices into `clock`) is at the same stamp.
    SimTime {
        /// The node's inputs.
        clock: Arc<SimClock>,
        /// The inputs a step waits for (non-empty); `inputs[0]` re-sent gives a repeat tick.
        inputs: Vec<usize>,
        /// The node's shutdown request: while it is set the body is called every 20 ms (at the last sim time) so
        /// it can write its safe command and set the loop's stop flag, as under the wall-clock runner.
        node_shutdown: Arc<AtomicBool>,
        /// `/clock` on this input ([`Cycles::watch_clock`]): when sim time runs more than
        /// [`WATCH_LEAD_PERIODS`] periods past the last step without the inputs of a step (the hardware stopped
        /// sending states, e.g. `simulate_disconnect`), the body runs at the `/clock` time, so its watchdog sees the
        /// inputs age in sim time and the node reaches its safe state as under the wall clock.
        watch: Option<usize>,
    },
}

impl Cycles {
    /// Sim time when `use_sim_time` (waiting for `inputs` of `clock`), else real time.
    pub fn new(
        use_sim_time: bool,
        clock: &Arc<SimClock>,
        inputs: &[usize],
        node_shutdown: &Arc<AtomicBool>,
    ) -> Cycles {
        if use_sim_time {
            Cycles::SimTime {
                clock: clock.clone(),
                inputs: inputs.to_vec(),
                node_shutdown: node_shutdown.clone(),
                watch: None,
            }
        } else {
            Cycles::RealTime
        }
    }

    /// Under sim time, also follow `/clock` delivered to input `k` (see the `watch` field); no-op in real time.
    pub fn watch_clock(self, k: usize) -> Cycles {
        match self {
            Cycles::SimTime {
                clock,
                inputs,
                node_shutdown,
                ..
            } => Cycles::SimTime {
                clock,
                inputs,
                node_shutdown,
                watch: Some(k.min(MAX_INPUTS - 1)),
            },
            rt => rt,
        }
    }

    /// The sim clock, under sim time.
    pub fn sim_clock(&self) -> Option<&Arc<SimClock>> {
        match self {
            Cycles::RealTime => None,
            Cycles::SimTime { clock, .. } => Some(clock),
        }
    }

    /// Runs `body` on a new thread named `cfg.name` until `stop` is set: at `cfg.rate_hz` on the wall clock, or once
    /// per step of sim time. Fails with `InvalidInput` for a bad config (or no inputs), or if the thread cannot
    /// be spawned.
    pub fn spawn<F>(
        self,
        cfg: LoopConfig,
        stop: Arc<AtomicBool>,
        mut body: F,
    ) -> std::io::Result<LoopHandle>
    where
        F: FnMut(&Tick) + Send + 'static,
    {
        let (clock, inputs, node_shutdown, watch) = match self {
            Cycles::RealTime => return spawn_loop(cfg, stop, body),
            Cycles::SimTime {
                clock,
                inputs,
                node_shutdown,
                watch,
            } => (clock, inputs, node_shutdown, watch),
        };
        let period = cfg
            .validate()
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
        if inputs.is_empty() || inputs.iter().any(|&k| k >= MAX_INPUTS) {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("loop `{}`: sim-time inputs {inputs:?}", cfg.name),
            ));
        }
        let stats = Arc::new(LoopStats::new(&cfg.name, period));
        let st = stats.clone();
        let period_ns = period.as_nanos() as u64;
        let thread = std::thread::Builder::new()
            .name(cfg.name.clone())
            .spawn(move || {
                let mut last: Option<u64> = None;
                let mut seen = 0u64;
                let mut prev: Option<Instant> = None;
                let mut watched: Option<u64> = None;
                while !stop.load(Ordering::Acquire) {
                    let (ns, repeat) = match clock.wait_event(&inputs, last, &mut seen, POLL) {
                        Some(Event::Step(ns)) => {
                            last = Some(ns);
                            (ns, false)
                        }
                        Some(Event::Repeat) => (last.unwrap_or(0), true),
                        None if node_shutdown.load(Ordering::Acquire) => (last.unwrap_or(0), false),
                        None => match watch.and_then(|w| clock.latest(w)) {
                            // sim time ran on without this node's inputs: a cycle at the /clock time
                            Some(c)
                                if c >= last.unwrap_or(0) + WATCH_LEAD_PERIODS * period_ns
                                    && watched.is_none_or(|w| c > w) =>
                            {
                                watched = Some(c);
                                (c, false)
                            }
                            _ => continue,
                        },
                    };
                    let wall = Instant::now();
                    let measured = if repeat { None } else { prev.map(|p| wall - p) };
                    body(&sim_tick(&clock, ns, period_ns, measured, repeat));
                    st.record(measured, wall.elapsed());
                    if !repeat {
                        prev = Some(wall);
                    }
                }
            })?;
        Ok(LoopHandle::from_parts(stats, thread))
    }
}

fn sim_tick(
    clock: &SimClock,
    ns: u64,
    period_ns: u64,
    measured: Option<Duration>,
    repeat: bool,
) -> Tick {
    Tick {
        index: ns / period_ns.max(1),
        t: ns as f64 * 1e-9,
        dt: period_ns as f64 * 1e-9,
        now: clock.instant(ns),
        measured_period: measured.unwrap_or(Duration::ZERO),
        sim_ns: Some(ns),
        repeat,
    }
}

/// Counters of a lock-step hardware loop, for `/diagnostics`.
#[derive(Debug, Default)]
pub struct LockstepStats {
    /// Steps completed (the sim time is `steps · period`).
    pub steps: AtomicU64,
    /// Waits for a command that ran past `lockstep_timeout` (the step was re-sent and the wait went on).
    pub timeouts: AtomicU64,
}

/// Settings of [`spawn_lockstep`].
#[derive(Debug, Clone, Copy)]
pub struct LockstepOptions {
    /// Wall-clock time to wait for the command of a step before re-sending the step (and counting a timeout).
    pub timeout: Duration,
    /// The command input of the hardware's [`SimClock`].
    pub command_input: usize,
}

/// The lock-step hardware loop (see the module docs). For step k = 0, 1, …: `body` runs with the tick of t_k
/// (index k; from k = 1 on it first integrates the period from t_{k−1} with the command stamped t_{k−1}), then
/// `publish_clock(t_k)`; if `body` returned true (it published a state) the loop waits for the command stamped t_k,
/// re-sending the step (`body` with `repeat`, then `/clock`) after every `timeout` without one; if it returned false
/// (a simulated disconnect: no state went out) the loop paces itself at the wall-clock period instead, so sim time
/// runs on and the controllers' timeouts see the stale state. Stops when `stop` is set.
pub fn spawn_lockstep<F, C>(
    cfg: LoopConfig,
    stop: Arc<AtomicBool>,
    clock: Arc<SimClock>,
    opts: LockstepOptions,
    mut publish_clock: C,
    mut body: F,
) -> std::io::Result<(LoopHandle, Arc<LockstepStats>)>
where
    F: FnMut(&Tick) -> bool + Send + 'static,
    C: FnMut(Time) + Send + 'static,
{
    let period = cfg
        .validate()
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    let stats = Arc::new(LoopStats::new(&cfg.name, period));
    let ls = Arc::new(LockstepStats::default());
    let (st, ls2) = (stats.clone(), ls.clone());
    let period_ns = period.as_nanos() as u64;
    let k_in = opts.command_input.min(MAX_INPUTS - 1);
    let thread = std::thread::Builder::new()
        .name(cfg.name.clone())
        .spawn(move || {
            let mut prev: Option<Instant> = None;
            let mut k: u64 = 0;
            'steps: while !stop.load(Ordering::Acquire) {
                let ns = k * period_ns;
                let wall = Instant::now();
                let measured = prev.map(|p| wall - p);
                prev = Some(wall);
                let waits = body(&sim_tick(&clock, ns, period_ns, measured, false));
                publish_clock(Time::from_nanos(ns));
                st.record(measured, wall.elapsed());
                if waits {
                    let mut waited = Duration::ZERO;
                    while !clock.wait_stamp(k_in, ns, POLL) {
                        if stop.load(Ordering::Acquire) {
                            break 'steps;
                        }
                        waited += POLL;
                        if waited >= opts.timeout {
                            waited = Duration::ZERO;
                            let n = ls2.timeouts.fetch_add(1, Ordering::Relaxed) + 1;
                            if n == 1 || n.is_multiple_of(100) {
                                log::warn!(
                                    "lock-step: no command for t = {:.3} s after {:.3} s ({n} timeouts so far): \
                                     re-sending the step",
                                    ns as f64 * 1e-9,
                                    opts.timeout.as_secs_f64()
                                );
                            }
                            body(&sim_tick(&clock, ns, period_ns, None, true));
                            publish_clock(Time::from_nanos(ns));
                        }
                    }
                } else {
                    std::thread::sleep(period.saturating_sub(wall.elapsed()));
                }
                k += 1;
                ls2.steps.store(k, Ordering::Relaxed);
            }
        })?;
    Ok((LoopHandle::from_parts(stats, thread), ls))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_nanos_round_trip_and_instants_are_exact() {
        for ns in [0u64, 1, 999_999_999, 1_000_000_000, 123_456_789_012] {
            assert_eq!(Time::from_nanos(ns).as_nanos(), Some(ns));
        }
        assert_eq!(
            Time {
                sec: -1,
                nanosec: 0
            }
            .as_nanos(),
            None
        );
        let c = SimClock::new();
        let (a, b) = (c.instant(1_000_000), c.instant(21_000_001));
        assert_eq!(b - a, Duration::from_nanos(20_000_001));
        assert_eq!(c.arrive(0, &Time::from_nanos(5)), Some(c.instant(5)));
        assert_eq!(
            c.arrive(
                0,
                &Time {
                    sec: 0,
                    nanosec: 2_000_000_000
                }
            ),
            None
        );
    }

    /// A follower waiting for two inputs runs once per stamp, only when both are at it (whatever order they came
    /// in), repeats when the first input is re-sent, and never runs for a stamp only one input has reached.
    #[test]
    fn follower_waits_for_every_input_of_a_step() {
        let clock = SimClock::new();
        let stop = Arc::new(AtomicBool::new(false));
        let node_shutdown = Arc::new(AtomicBool::new(false));
        let seen = Arc::new(Mutex::new(Vec::new()));
        let s2 = seen.clone();
        let h = Cycles::new(true, &clock, &[0, 1], &node_shutdown)
            .spawn(
                LoopConfig::new("follow_test", 1000.0),
                stop.clone(),
                move |t| {
                    s2.lock()
                        .unwrap()
                        .push((t.sim_ns.unwrap(), t.index, t.repeat));
                },
            )
            .unwrap();
        let ms = |k: u64| Time::from_nanos(k * 1_000_000);
        let settle = || std::thread::sleep(Duration::from_millis(30));
        clock.arrive(0, &ms(0));
        settle();
        assert!(seen.lock().unwrap().is_empty(), "ran on one input of two");
        clock.arrive(1, &ms(0));
        settle();
        clock.arrive(1, &ms(1)); // setpoint first this time
        settle();
        clock.arrive(0, &ms(1));
        settle();
        clock.arrive(0, &ms(1)); // the state of step 1 re-sent
        settle();
        clock.arrive(0, &ms(2));
        settle();
        stop.store(true, Ordering::SeqCst);
        h.join().unwrap();
        assert_eq!(
            *seen.lock().unwrap(),
            vec![(0, 0, false), (1_000_000, 1, false), (1_000_000, 1, true)]
        );
    }

    /// The lock-step loop does not advance without the command of the current step, re-sends the step after each
    /// timeout, and advances once per command.
    #[test]
    fn lockstep_advances_only_on_the_command_of_the_step() {
        let clock = SimClock::new();
        let stop = Arc::new(AtomicBool::new(false));
        let steps = Arc::new(Mutex::new(Vec::new()));
        let clocks = Arc::new(AtomicU64::new(0));
        let (s2, c2) = (steps.clone(), clocks.clone());
        let (h, ls) = spawn_lockstep(
            LoopConfig::new("lockstep_test", 1000.0),
            stop.clone(),
            clock.clone(),
            LockstepOptions {
                timeout: Duration::from_millis(40),
                command_input: 2,
            },
            move |_| {
                c2.fetch_add(1, Ordering::Relaxed);
            },
            move |t| {
                s2.lock().unwrap().push((t.index, t.repeat));
                true
            },
        )
        .unwrap();
        std::thread::sleep(Duration::from_millis(150));
        assert_eq!(
            ls.steps.load(Ordering::Relaxed),
            0,
            "advanced without a command"
        );
        let timeouts = ls.timeouts.load(Ordering::Relaxed);
        assert!(timeouts >= 2, "{timeouts} timeouts in 150 ms at 40 ms");
        clock.arrive(2, &Time::from_nanos(0));
        std::thread::sleep(Duration::from_millis(30));
        clock.arrive(2, &Time::from_nanos(1_000_000));
        std::thread::sleep(Duration::from_millis(30));
        assert_eq!(ls.steps.load(Ordering::Relaxed), 2);
        stop.store(true, Ordering::SeqCst);
        h.join().unwrap();
        let s = steps.lock().unwrap();
        assert_eq!(s[0], (0, false));
        assert!(s[1..].iter().take_while(|x| x.0 == 0).all(|x| x.1), "{s:?}");
        let fresh: Vec<u64> = s.iter().filter(|x| !x.1).map(|x| x.0).collect();
        assert_eq!(fresh, vec![0, 1, 2]);
        assert_eq!(clocks.load(Ordering::Relaxed) as usize, s.len());
    }
}
