//! How a node's loop gets its cycles: its own loop thread (`thread_main`: the timer, a fresh state
//! (`on_state`, the timer kept as the watchdog), the steps of sim time, or a lock-step plant's own steps), or a
//! place in a container's **shared loop** (`Member`, `shared_pass`): one wake-up per period for all its
//! wall-clock nodes, each node's cycle run in start order, a plant's `on_state` controller in the same pass as
//! the plant's state.

use super::logic::NodeLogic;
use super::looper::Looper;
use super::wake::Wake;
use crate::bus::lifecycle::LoopState;
use crate::bus::msgs::{Clock, Time};
use crate::bus::process::Process;
use crate::bus::sim_time::{SimClock, WATCH_LEAD_PERIODS};
use crate::bus::topic::Pub;
use crate::rt::{setup_loop_thread, timer_loop, LoopOptions, LoopStats, Tick};
use anyhow::anyhow;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How the loop thread gets its cycles.
pub(super) enum Clocking {
    Timer,
    OnState(Arc<Wake>),
    Follow {
        clock: Arc<SimClock>,
        inputs: Vec<usize>,
        watch: Option<usize>,
    },
    Lockstep {
        clock: Arc<SimClock>,
        timeout: Duration,
        clock_pub: Pub<Clock>,
        steps: Arc<AtomicU64>,
        timeouts: Arc<AtomicU64>,
    },
}

/// POLL of a waiting sim-time runner for its stop flags.
const POLL: Duration = Duration::from_millis(20);

thread_local! {
    /// Set by the container (`crate::bus::runner::container`) while it starts its nodes: the wall-clock nodes of
    /// its period join its shared loop ([`Member`]) instead of getting a loop thread each.
    static SHARED_LOOP: std::cell::RefCell<Option<SharedLoop>> = const { std::cell::RefCell::new(None) };
}

/// The members a container's shared loop thread will run, in start order, and their common period.
pub(super) struct SharedLoop {
    period: Option<Duration>,
    members: Vec<Box<dyn Member>>,
}

/// From now on, the wall-clock nodes started on this thread (of the first one's period) join one shared loop
/// ([`take_shared_loop`] ends that and hands it over).
pub(super) fn open_shared_loop() {
    SHARED_LOOP.with(|s| {
        *s.borrow_mut() = Some(SharedLoop {
            period: None,
            members: Vec::new(),
        })
    });
}

/// The shared loop opened on this thread, if any (and no more joining it).
pub(super) fn take_shared_loop() -> Option<SharedLoop> {
    SHARED_LOOP.with(|s| s.borrow_mut().take())
}

/// Joins the shared loop opened on this thread, if there is one a node of this clocking and period can join (a
/// wall-clock node of its period): `None`, the loop runs the node's cycles from now on; else the node's loop
/// back, to run on a thread of its own.
pub(super) fn join_shared_loop<L: NodeLogic>(
    lp: Looper<L>,
    clocking: Clocking,
    period: Duration,
    stop_node: &Arc<AtomicBool>,
) -> Option<(Looper<L>, Clocking)> {
    let wall = matches!(clocking, Clocking::Timer | Clocking::OnState(_));
    let mut own = Some((lp, clocking));
    SHARED_LOOP.with(|s| {
        let mut s = s.borrow_mut();
        if let Some(sl) = s
            .as_mut()
            .filter(|sl| wall && sl.period.is_none_or(|p| p == period))
        {
            let (lp, clocking) = own.take().expect("set above");
            sl.period = Some(period);
            sl.members
                .push(Box::new(Shared::new(lp, clocking, period, stop_node)));
        }
    });
    own
}

impl SharedLoop {
    /// Starts the shared loop thread ([`SHARED_LOOP_THREAD`]) of these members; `None` if no node joined.
    pub(super) fn spawn(
        self,
        process: &Arc<Process>,
    ) -> anyhow::Result<Option<std::thread::JoinHandle<()>>> {
        let SharedLoop {
            period: Some(period),
            members,
        } = self
        else {
            return Ok(None);
        };
        if members.is_empty() {
            return Ok(None);
        }
        let n = members.len();
        let t = std::thread::Builder::new()
            .name(SHARED_LOOP_THREAD.into())
            .spawn({
                let process = process.clone();
                move || shared_loop_main(members, period, process)
            })
            .map_err(|e| anyhow!("container: shared loop thread: {e}"))?;
        log::info!("container: {n} nodes on one shared loop thread");
        Ok(Some(t))
    }
}

/// The plant's clock of an `on_state` node after a fresh state stamped `stamp` (ns): that stamp, or one nominal
/// period on for a state whose stamp did not move forward (none, a repeated or a stepped-back stamp).
pub(super) fn plant_clock(prev: Option<u64>, stamp: Option<u64>, period_ns: u64) -> Option<u64> {
    match (stamp, prev) {
        (Some(s), Some(c)) if s > c => Some(s),
        (Some(s), None) => Some(s),
        (_, Some(c)) => Some(c + period_ns),
        (None, None) => None,
    }
}

/// A node's own loop thread: `lp`'s cycles as `clocking` gives them, until the node stops (`stop_node`) or its
/// last, inactive cycle ran.
pub(super) fn thread_main<L: NodeLogic>(
    mut lp: Looper<L>,
    clocking: Clocking,
    period: Duration,
    stop_node: Arc<AtomicBool>,
) {
    let opts = LoopOptions::default();
    lp.stats.set_flags(setup_loop_thread(&opts));
    let period_ns = period.as_nanos() as u64;
    let dt = period_ns as f64 * 1e-9;
    match clocking {
        Clocking::Timer => {
            let stats = lp.stats.clone();
            timer_loop(period, opts.spin, &stop_node, &stats, |t| lp.run(*t));
        }
        Clocking::OnState(wake) => {
            wake.bind_to_current_thread();
            let start = Instant::now();
            let mut deadline = start;
            let mut clock_ns: Option<u64> = None;
            loop {
                // A fresh state runs the cycle at once: one cycle per state. The timer is the watchdog: it wakes
                // when the latest state turns stale (`state_timeout` after it arrived; the guard then gives the safe
                // command from that cycle on), and runs cycles at the nominal rate while it stays stale (or before
                // the first state) — never a second cycle on a state that is still fresh.
                let fresh_input = wake.wait(deadline);
                if stop_node.load(Ordering::Acquire) {
                    return;
                }
                let now = Instant::now();
                // (just past the timeout, so that cycle's guard already sees the state as stale)
                let stale_at = wake.stale_at(lp.state_timeout());
                if !fresh_input && !lp.shutdown.load(Ordering::Acquire) {
                    if let Some(s) = stale_at.filter(|s| now < *s) {
                        deadline = s;
                        continue;
                    }
                }
                let k = ((now - start).as_nanos() as u64) / period_ns.max(1);
                let late = if fresh_input {
                    Duration::ZERO
                } else {
                    now.saturating_duration_since(deadline)
                };
                // the plant's clock: the stamp of the state that ran this cycle; one nominal period for a fresh
                // state whose stamp did not move forward (none, a repeated or a stepped-back stamp)
                if fresh_input {
                    clock_ns = plant_clock(clock_ns, wake.last_stamp(), period_ns);
                }
                if lp.step(wall_tick(k, dt, now, late, clock_ns)) {
                    return;
                }
                let next_tick = Instant::now() + period;
                deadline = match stale_at {
                    Some(s) if s > next_tick => s,
                    _ => next_tick,
                };
            }
        }
        Clocking::Follow {
            clock,
            inputs,
            watch,
        } => {
            let mut last: Option<u64> = None;
            let mut seen = 0u64;
            let mut watched: Option<u64> = None;
            while !stop_node.load(Ordering::Acquire) {
                // (lifecycle shutdown: the last cycle runs without waiting for a step that may never come)
                let stopping = lp.shutdown.load(Ordering::Acquire)
                    || lp.machine.mode() == LoopState::Finalized;
                let (ns, repeat) = match clock.wait_step(&inputs, last, &mut seen, POLL) {
                    Some(Ok(ns)) => {
                        if let Some(l) = last.filter(|&l| ns < l) {
                            // the lock-step hardware started over (sim time went back): a new run
                            lp.restart(l, ns);
                            watched = None;
                        }
                        last = Some(ns);
                        (ns, false)
                    }
                    Some(Err(())) => (last.unwrap_or(0), true),
                    // shutting down with no step coming: the last (safe) cycle at the last sim time
                    None if stopping => (last.unwrap_or(0), false),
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
                if lp.step(sim_tick(&clock, ns, period_ns, repeat)) {
                    return;
                }
            }
        }
        Clocking::Lockstep {
            clock,
            timeout,
            clock_pub,
            steps,
            timeouts,
        } => {
            let mut k: u64 = 0;
            'steps: while !stop_node.load(Ordering::Acquire) && !lp.shutdown.load(Ordering::Acquire)
            {
                let ns = k * period_ns;
                let last = lp.step(sim_tick(&clock, ns, period_ns, false));
                clock_pub.publish(&Clock {
                    clock: Time::from_nanos(ns),
                });
                if last {
                    // (lifecycle shutdown: the last, braked step went out)
                    break 'steps;
                }
                if lp.std_disconnect() {
                    // no state went out: pace at the wall-clock period, so sim time runs on and the controllers'
                    // timeouts see the stale state
                    std::thread::sleep(period);
                } else {
                    let mut waited = Duration::ZERO;
                    while !clock.wait_stamp(0, ns, POLL) {
                        if stop_node.load(Ordering::Acquire) || lp.shutdown.load(Ordering::Acquire)
                        {
                            break 'steps;
                        }
                        waited += POLL;
                        if waited >= timeout {
                            waited = Duration::ZERO;
                            let n = timeouts.fetch_add(1, Ordering::Relaxed) + 1;
                            if n == 1 || n.is_multiple_of(100) {
                                log::warn!(
                                    "lock-step: no command for t = {:.3} s after {:.3} s ({n} timeouts so far): \
                                     re-sending the step",
                                    ns as f64 * 1e-9,
                                    timeout.as_secs_f64()
                                );
                            }
                            lp.step(sim_tick(&clock, ns, period_ns, true));
                            clock_pub.publish(&Clock {
                                clock: Time::from_nanos(ns),
                            });
                        }
                    }
                }
                k += 1;
                steps.store(k, Ordering::Relaxed);
            }
        }
    }
}

/// A node's loop as one member of a container's shared loop thread ([`crate::bus::runner::container`]).
pub(super) trait Member: Send {
    /// Runs the node's cycle of this tick if one is due — a timer node: every tick; an `on_state` node: a fresh
    /// state is waiting, or its latest state is stale (or none came yet), as its own loop thread would; true once
    /// it has stopped (its last, inactive cycle ran, or the node was dropped).
    fn poll(&mut self, tick: &Tick) -> bool;
    /// An `on_state` node with a fresh state waiting (published by a member later in this pass).
    fn pending(&self) -> bool;
    fn done(&self) -> bool;
    fn set_flags(&self, flags: (bool, bool));
    /// The shared loop overran: every member's cycle was late.
    fn add_overruns(&self, overruns: u64, skipped: u64);
}

pub(super) struct Shared<L: NodeLogic> {
    lp: Looper<L>,
    /// `Some` for an `on_state` node.
    wake: Option<Arc<Wake>>,
    stop_node: Arc<AtomicBool>,
    start: Instant,
    period_ns: u64,
    /// The plant's clock of an `on_state` node (as in `thread_main`).
    clock_ns: Option<u64>,
    done: bool,
}

impl<L: NodeLogic> Shared<L> {
    fn new(
        lp: Looper<L>,
        clocking: Clocking,
        period: Duration,
        stop_node: &Arc<AtomicBool>,
    ) -> Self {
        Shared {
            lp,
            wake: match clocking {
                Clocking::OnState(w) => Some(w),
                _ => None,
            },
            stop_node: stop_node.clone(),
            start: Instant::now(),
            period_ns: period.as_nanos() as u64,
            clock_ns: None,
            done: false,
        }
    }
}

impl<L: NodeLogic> Member for Shared<L> {
    fn poll(&mut self, tick: &Tick) -> bool {
        if self.done || self.stop_node.load(Ordering::Acquire) {
            self.done = true;
            return true;
        }
        let Some(wake) = &self.wake else {
            self.done = self.lp.step(*tick);
            return self.done;
        };
        let fresh = wake.take_pending();
        let now = Instant::now();
        if !fresh && !self.lp.shutdown.load(Ordering::Acquire) {
            // no new state: a cycle only once the latest one is stale (the guard's safe command), never a second
            // on a state that is still fresh (`thread_main`'s rule, checked once per shared tick)
            let stale_at = wake.stale_at(self.lp.state_timeout());
            if stale_at.is_some_and(|s| now < s) {
                return false;
            }
        }
        if fresh {
            self.clock_ns = plant_clock(self.clock_ns, wake.last_stamp(), self.period_ns);
        }
        let k = ((now - self.start).as_nanos() as u64) / self.period_ns.max(1);
        let dt = self.period_ns as f64 * 1e-9;
        let late = if fresh { Duration::ZERO } else { tick.late };
        self.done = self.lp.step(wall_tick(k, dt, now, late, self.clock_ns));
        self.done
    }
    fn pending(&self) -> bool {
        !self.done && self.wake.as_ref().is_some_and(|w| w.is_pending())
    }
    fn done(&self) -> bool {
        self.done
    }
    fn set_flags(&self, flags: (bool, bool)) {
        self.lp.stats.set_flags(flags);
    }
    fn add_overruns(&self, overruns: u64, skipped: u64) {
        self.lp.stats.add_overruns(overruns, skipped);
    }
}

/// Ends the process (the launcher restarts it) if the shared loop thread unwinds: no node of the container
/// would cycle any more.
struct ShutdownOnPanic(Arc<Process>);

impl Drop for ShutdownOnPanic {
    fn drop(&mut self) {
        if std::thread::panicking() {
            log::error!("the container's shared loop thread panicked: stopping the container");
            self.0.request_shutdown();
        }
    }
}

/// One pass of a shared loop at tick `t`: every member's cycle in start order, then (at most twice more) the
/// `on_state` members whose state arrived later in the pass (a plant started after its controller). True once
/// every member has stopped.
pub(super) fn shared_pass(members: &mut [Box<dyn Member>], t: &Tick) -> bool {
    for m in members.iter_mut() {
        m.poll(t);
    }
    // a state handed over later in the pass (a plant started after its controller): at most two more passes
    for _ in 0..2 {
        let mut ran = false;
        for m in members.iter_mut().filter(|m| m.pending()) {
            m.poll(t);
            ran = true;
        }
        if !ran {
            break;
        }
    }
    members.iter().all(|m| m.done())
}

/// A container's shared loop thread: one wake-up per period for all its wall-clock nodes, each node's cycle run
/// in start order (a plant before its controller: the controller's `on_state` cycle runs in the same pass, on
/// the state just handed over in process), then the `on_state` nodes whose state arrived later in the pass.
fn shared_loop_main(mut members: Vec<Box<dyn Member>>, period: Duration, process: Arc<Process>) {
    let _guard = ShutdownOnPanic(process);
    let opts = LoopOptions::default();
    let flags = setup_loop_thread(&opts);
    for m in &members {
        m.set_flags(flags);
    }
    let stats = LoopStats::new(SHARED_LOOP_THREAD, period);
    let never = AtomicBool::new(false);
    let mut forwarded = Forwarded::default();
    timer_loop(period, opts.spin, &never, &stats, |t| {
        forwarded.forward(&stats, &members);
        shared_pass(&mut members, t)
    });
}

/// The overruns and skipped deadlines of a shared loop already forwarded to its members.
#[derive(Debug, Default)]
struct Forwarded {
    overruns: u64,
    skipped: u64,
}

impl Forwarded {
    /// The shared loop overran since the last call (`stats`): every member's cycle was late, so each member
    /// counts those overruns and skipped deadlines as its own.
    fn forward(&mut self, stats: &LoopStats, members: &[Box<dyn Member>]) {
        let (o, s) = (stats.overruns(), stats.skipped());
        if o > self.overruns {
            for m in members {
                m.add_overruns(o - self.overruns, s - self.skipped);
            }
            (self.overruns, self.skipped) = (o, s);
        }
    }
}

/// Name of a container's shared loop thread.
pub const SHARED_LOOP_THREAD: &str = "shared_loop";

/// Environment variable: `per_node` gives every node of a container its own loop thread (default: one shared
/// loop thread for the container's wall-clock nodes, [`crate::bus::runner::container`]).
pub const CONTAINER_LOOP_ENV: &str = "CONTINUUM_CONTAINER_LOOP";

pub(super) fn wall_tick(
    k: u64,
    dt: f64,
    now: Instant,
    late: Duration,
    clock_ns: Option<u64>,
) -> Tick {
    Tick {
        index: k,
        t: k as f64 * dt,
        dt,
        now,
        measured_period: Duration::ZERO,
        late,
        sim_ns: None,
        clock_ns,
        repeat: false,
    }
}

pub(super) fn sim_tick(clock: &SimClock, ns: u64, period_ns: u64, repeat: bool) -> Tick {
    Tick {
        index: ns / period_ns.max(1),
        t: ns as f64 * 1e-9,
        dt: period_ns as f64 * 1e-9,
        now: clock.instant(ns),
        measured_period: Duration::ZERO,
        late: Duration::ZERO,
        sim_ns: Some(ns),
        clock_ns: Some(ns),
        repeat,
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{looper, tick, Ctl, Fake, Plt, TestMode};
    use super::*;
    use crate::rt::Latest;
    use std::sync::Mutex;

    const PERIOD: Duration = Duration::from_millis(1);

    /// A plant that hands the tick index over in process (a `Latest` slot and the controller's wake-up, as an
    /// in-process publish does), and an `on_state` controller that logs what it read in each of its cycles.
    struct Pair {
        plant: Box<dyn Member>,
        ctl: Box<dyn Member>,
        /// What the controller read, per cycle.
        seen: Arc<Mutex<Vec<Option<u64>>>>,
        /// Both nodes' stop flag.
        stop: Arc<AtomicBool>,
        /// The plant's and the controller's loop statistics.
        stats: [Arc<LoopStats>; 2],
    }

    fn pair() -> Pair {
        let slot = Arc::new(Latest::<u64>::new());
        let wake = Arc::new(Wake::default());
        let (s, w) = (slot.clone(), wake.clone());
        let plant = looper(
            Fake::<Plt>::new(move |c| {
                s.store(c.tick.index);
                w.notify(Some((c.tick.index + 1) * 1_000_000));
                TestMode::Running
            }),
            true,
        );
        let seen = Arc::new(Mutex::new(Vec::new()));
        let sn = seen.clone();
        let ctl = looper(
            Fake::<Ctl>::new(move |_| {
                sn.lock().unwrap().push(slot.load().map(|v| v.value));
                TestMode::Running
            }),
            true,
        );
        let stop = Arc::new(AtomicBool::new(false));
        let stats = [plant.stats.clone(), ctl.stats.clone()];
        Pair {
            plant: Box::new(Shared::new(plant, Clocking::Timer, PERIOD, &stop)),
            ctl: Box::new(Shared::new(ctl, Clocking::OnState(wake), PERIOD, &stop)),
            seen,
            stop,
            stats,
        }
    }

    /// In a container's shared loop a plant's state reaches its `on_state` controller in the same pass, one
    /// controller cycle per state, whether the plant was started before the controller or after it.
    #[test]
    fn a_plants_state_reaches_its_controller_in_the_same_pass() {
        for plant_first in [true, false] {
            let p = pair();
            let mut members = if plant_first {
                vec![p.plant, p.ctl]
            } else {
                vec![p.ctl, p.plant]
            };
            let mut per_pass = Vec::new();
            for k in 1..=20 {
                let before = p.seen.lock().unwrap().len();
                assert!(!shared_pass(&mut members, &tick(k, Some(k * 1_000_000))));
                per_pass.push(p.seen.lock().unwrap()[before..].to_vec());
            }
            // the plant's cycle of pass k handed over k; the controller read it in the same pass, once
            for (j, cycles) in per_pass.iter().enumerate().skip(1) {
                let k = j as u64 + 1;
                assert_eq!(
                    cycles.as_slice(),
                    [Some(k)],
                    "pass {k} (plant first: {plant_first}): {per_pass:?}"
                );
            }
            // the very first pass: a controller before its plant also runs once before any state (its
            // watchdog's cycle), then on the state
            let first: &[Option<u64>] = if plant_first {
                &[Some(1)]
            } else {
                &[None, Some(1)]
            };
            assert_eq!(per_pass[0].as_slice(), first, "plant first: {plant_first}");
        }
    }

    /// A pass reports the shared loop done once every member has stopped.
    #[test]
    fn the_shared_loop_ends_when_every_member_stopped() {
        let p = pair();
        let mut members = vec![p.plant, p.ctl];
        assert!(!shared_pass(&mut members, &tick(1, Some(1_000_000))));
        p.stop.store(true, Ordering::Release);
        assert!(shared_pass(&mut members, &tick(2, Some(2_000_000))));
    }

    /// When the shared loop overruns, every member counts the overruns and skipped deadlines as its own, once.
    #[test]
    fn shared_loop_overruns_are_every_members() {
        let p = pair();
        let members = vec![p.plant, p.ctl];
        let shared = LoopStats::new(SHARED_LOOP_THREAD, PERIOD);
        let mut f = Forwarded::default();
        f.forward(&shared, &members);
        shared.record_overrun(0);
        shared.record_overrun(3);
        f.forward(&shared, &members);
        f.forward(&shared, &members);
        for s in &p.stats {
            assert_eq!((s.overruns(), s.skipped()), (2, 3));
        }
    }

    /// The plant's clock of an `on_state` node is the stamp of the state that ran the cycle; a state whose stamp
    /// did not move forward (none, repeated, stepped back) moves it one nominal period.
    #[test]
    fn the_plant_clock_follows_the_states_stamps() {
        let p = 1_000_000;
        assert_eq!(plant_clock(None, Some(5 * p), p), Some(5 * p));
        assert_eq!(plant_clock(Some(5 * p), Some(7 * p), p), Some(7 * p));
        assert_eq!(plant_clock(Some(7 * p), Some(7 * p), p), Some(8 * p));
        assert_eq!(plant_clock(Some(8 * p), Some(6 * p), p), Some(9 * p));
        assert_eq!(plant_clock(Some(9 * p), None, p), Some(10 * p));
        assert_eq!(plant_clock(None, None, p), None);
    }

    /// A node's own timer loop counts an overrun, and skips the deadlines a long cycle missed instead of running
    /// them in a burst; its last, inactive cycle on shutdown ends the thread.
    #[test]
    fn a_nodes_timer_loop_counts_overruns_and_skipped_deadlines() {
        let indices = Arc::new(Mutex::new(Vec::new()));
        let ix = indices.clone();
        let shutdown = Arc::new(AtomicBool::new(false));
        let sd = shutdown.clone();
        let mut lp = looper(
            Fake::<Ctl>::new(move |c| {
                ix.lock().unwrap().push(c.tick.index);
                if c.tick.index == 5 {
                    std::thread::sleep(Duration::from_millis(35)); // 3.5 periods of 10 ms
                }
                if c.tick.index >= 12 {
                    sd.store(true, Ordering::Release);
                }
                TestMode::Running
            }),
            true,
        );
        lp.shutdown = shutdown;
        let stats = Arc::new(LoopStats::new("fake", Duration::from_millis(10)));
        lp.stats = stats.clone();
        let stop_node = Arc::new(AtomicBool::new(false));
        let t = std::thread::spawn(move || {
            thread_main(lp, Clocking::Timer, Duration::from_millis(10), stop_node)
        });
        t.join().unwrap();
        let s = stats.snapshot();
        assert!(s.overruns >= 1 && s.skipped >= 3, "{s:?}");
        let indices = indices.lock().unwrap();
        let after5 = indices[indices.iter().position(|&i| i == 5).unwrap() + 1];
        assert!(
            after5 >= 9,
            "ran {after5} after the long cycle: {indices:?}"
        );
    }
}
