//! The loop-thread state of a running node (`Looper`): one cycle at a tick — live parameters taken between
//! cycles, a lifecycle `configure` / `activate` starting the node over ([`NodeLogic::reset`]), the lifecycle
//! state of the cycle, the length of its period (measured on the cycle's clock), the node's cycle, its mode into
//! the counters — and a lock-step re-send (the same outputs again).

use super::cycle::{stamp_of, Cycle, Lifecycle};
use super::io::Published;
use super::logic::NodeLogic;
use super::mode::Mode;
use super::std_params::Std;
use crate::bus::diagnostics::NodeCounters;
use crate::bus::lifecycle::{LoopState, Machine};
use crate::bus::msgs::plant_mode;
use crate::bus::topic::Republish;
use crate::control::guard::Guard;
use crate::rt::{LoopStats, Tick};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Parameters read after an accepted set, waiting for the loop thread.
pub(super) type Live<P> = Mutex<Option<(Std, P)>>;

/// The loop-thread state of a running node.
pub(super) struct Looper<L: NodeLogic> {
    pub(super) logic: L,
    pub(super) std: Std,
    pub(super) guard: Guard,
    pub(super) live: Arc<Live<L::Params>>,
    pub(super) live_dirty: Arc<AtomicBool>,
    pub(super) counters: Arc<NodeCounters>,
    pub(super) republish: Vec<Arc<dyn Republish>>,
    pub(super) cycle_no: Arc<AtomicU64>,
    pub(super) stats: Arc<LoopStats>,
    pub(super) shutdown: Arc<AtomicBool>,
    pub(super) safe_cycles: Arc<AtomicU64>,
    pub(super) lifecycle: Lifecycle,
    /// The node's lifecycle state machine (its services change it; the loop reads it each cycle).
    pub(super) machine: Arc<Machine>,
    /// [`Machine::restarts`] the loop has acted on.
    pub(super) restarts_seen: u64,
    pub(super) last_cycle: u64,
    pub(super) prev_wake: Option<Instant>,
    /// [`Tick::clock_ns`] of the previous cycle.
    pub(super) prev_clock_ns: Option<u64>,
    pub(super) published: Arc<Published>,
}

impl<L: NodeLogic> Looper<L> {
    /// One cycle at `tick`, timed into the loop statistics (the event-driven runners); see [`run`](Self::run).
    pub(super) fn step(&mut self, tick: Tick) -> bool {
        let t0 = Instant::now();
        let m = if tick.repeat { None } else { self.measured(t0) };
        let done = self.run(tick);
        self.stats.record(m, t0.elapsed());
        done
    }

    /// One cycle at `tick`; returns whether the loop must stop after it (the last, inactive cycle ran).
    pub(super) fn run(&mut self, tick: Tick) -> bool {
        if tick.repeat {
            // a lock-step step re-sent (our reply was lost): the same outputs again, nothing advances
            for r in &self.republish {
                r.republish(self.last_cycle);
            }
            return false;
        }
        if self.live_dirty.swap(false, Ordering::AcqRel) {
            match self.live.try_lock().map(|mut g| g.take()) {
                Ok(Some((std, p))) => {
                    if let Std::Controller(c) = &std {
                        self.guard
                            .set_timeout(Duration::from_secs_f64(c.state_timeout));
                    }
                    self.std = std;
                    self.logic.reconfigure(&p);
                }
                Ok(None) => {}
                Err(_) => self.live_dirty.store(true, Ordering::Release),
            }
        }
        // the state first, then the restart count: `Machine::change` counts the restart before it stores the goal
        // state (Release), so a cycle that sees `active` also sees the restart of that `activate`
        let managed = self.machine.mode();
        let restarts = self.machine.restarts();
        if restarts != self.restarts_seen {
            // lifecycle `configure` / `activate`: start over from here
            self.restarts_seen = restarts;
            self.logic.reset();
            self.guard.reset();
        }
        self.lifecycle = match managed {
            LoopState::Active => Lifecycle::Active,
            LoopState::Inactive => Lifecycle::Inactive,
            LoopState::Finalized => Lifecycle::Finalized,
        };
        let stopping = self.shutdown.load(Ordering::Acquire) || managed == LoopState::Finalized;
        if stopping || self.lifecycle != Lifecycle::Active {
            self.lifecycle = Lifecycle::Inactive;
        }
        if self.lifecycle != Lifecycle::Active && matches!(self.std, Std::Source(_)) {
            // an inactive source publishes nothing (its controllers keep their own trajectories)
            return stopping;
        }
        self.last_cycle += 1;
        self.cycle_no.store(self.last_cycle, Ordering::Relaxed);
        let (enabled, command_timeout, disconnect) = match &self.std {
            Std::Controller(c) => (c.enabled, Duration::ZERO, false),
            Std::Plant(p) => (
                true,
                Duration::from_secs_f64(p.command_timeout),
                p.simulate_disconnect,
            ),
            Std::Source(_) => (true, Duration::ZERO, false),
        };
        let period_dt = self.period_dt(&tick);
        let braked = self.lifecycle != Lifecycle::Active && matches!(self.std, Std::Plant(_));
        let mut c = Cycle {
            // an inactive plant holds its brake: nothing is integrated, its sensors still read
            integrate: tick.sim_ns != Some(0) && !braked,
            period_dt,
            stamp: stamp_of(&tick),
            tick,
            lifecycle: self.lifecycle,
            guard: &mut self.guard,
            enabled,
            command_timeout,
            disconnect,
        };
        let mut mode = self.logic.cycle(&mut c);
        if braked && !c.disconnect {
            if let Some(b) = L::Mode::from_code(plant_mode::BRAKED) {
                mode = b;
            }
        }
        if !c.disconnect {
            // a plant's state went out with this stamp: the commands that answer it carry it back
            self.published.note(c.stamp);
        }
        self.counters.mode.store(mode.code(), Ordering::Relaxed);
        self.counters
            .watchdog_trips
            .store(self.guard.trips(), Ordering::Relaxed);
        self.counters
            .stalls_excused
            .store(self.guard.stalls_excused(), Ordering::Relaxed);
        if mode.is_fault() {
            self.safe_cycles.fetch_add(1, Ordering::Relaxed);
        }
        stopping
    }

    /// Sim time went back from `from` to `to` ns: a new lock-step run; the node starts over ([`NodeLogic::reset`]).
    pub(super) fn restart(&mut self, from: u64, to: u64) {
        log::info!(
            "sim time went back from {:.3} s to {:.3} s: a new lock-step run, the node starts over",
            from as f64 * 1e-9,
            to as f64 * 1e-9
        );
        self.logic.reset();
        self.guard.reset();
        self.prev_wake = None;
        self.prev_clock_ns = None;
    }

    /// The length of the period of `tick`, s ([`Cycle::control`]).
    fn period_dt(&mut self, tick: &Tick) -> f64 {
        let Some(now) = tick.clock_ns else {
            return tick.dt;
        };
        match self.prev_clock_ns.replace(now) {
            Some(prev) if now >= prev => {
                let cap = self.state_timeout().as_secs_f64().max(tick.dt);
                ((now - prev) as f64 * 1e-9).min(cap)
            }
            _ => tick.dt,
        }
    }

    fn measured(&mut self, now: Instant) -> Option<Duration> {
        let m = self.prev_wake.map(|p| now - p);
        self.prev_wake = Some(now);
        m
    }

    /// The age at which the primary input trips the watchdog (a controller's `state_timeout`).
    pub(super) fn state_timeout(&self) -> Duration {
        self.std.state_timeout()
    }

    /// A plant simulating a disconnect (`simulate_disconnect`): it publishes no state.
    pub(super) fn std_disconnect(&self) -> bool {
        matches!(&self.std, Std::Plant(p) if p.simulate_disconnect)
    }
}

#[cfg(test)]
mod tests {
    use super::super::std_params::ControllerStd;
    use super::super::testing::{looper, sim_tick, tick, Ctl, Fake, Plt, Src, TestMode};
    use super::*;
    use crate::bus::lifecycle::Transition;
    use crate::config::{DeclaredParams, NoParams};
    use crate::control::guard::GuardMode;

    fn by_label(l: &str) -> Transition {
        Transition {
            id: 0,
            label: l.into(),
        }
    }

    /// What each cycle saw: its lifecycle state and the guard's verdict on a state that just arrived.
    type Seen = Arc<Mutex<Vec<(Lifecycle, GuardMode)>>>;

    /// A controller that records what each of its cycles saw.
    fn recording_ctl() -> (Fake<Ctl>, Seen) {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let s = seen.clone();
        let f = Fake::<Ctl>::new(move |c| {
            let g = c.guard(Some(c.tick.now));
            s.lock().unwrap().push((c.lifecycle, g));
            TestMode::Running
        });
        (f, seen)
    }

    /// An unconfigured controller writes its safe command (the guard is not active) until `configure` and
    /// `activate`; each of the two starts the node over (`reset`) before the next cycle, `deactivate` does not.
    #[test]
    fn configure_and_activate_start_the_node_over() {
        let (f, seen) = recording_ctl();
        let resets = f.resets.clone();
        let mut lp = looper(f, false);
        lp.run(tick(0, Some(0)));
        assert_eq!(resets.load(Ordering::Relaxed), 0);
        assert!(lp.machine.change(&by_label("configure"), |_| {}));
        lp.run(tick(1, Some(1_000_000)));
        assert_eq!(resets.load(Ordering::Relaxed), 1, "configure starts over");
        assert!(lp.machine.change(&by_label("activate"), |_| {}));
        lp.run(tick(2, Some(2_000_000)));
        assert_eq!(resets.load(Ordering::Relaxed), 2, "activate starts over");
        assert!(lp.machine.change(&by_label("deactivate"), |_| {}));
        lp.run(tick(3, Some(3_000_000)));
        lp.run(tick(4, Some(4_000_000)));
        assert_eq!(resets.load(Ordering::Relaxed), 2, "deactivate does not");
        let seen = seen.lock().unwrap();
        let states: Vec<Lifecycle> = seen.iter().map(|s| s.0).collect();
        assert_eq!(
            states,
            [
                Lifecycle::Inactive,
                Lifecycle::Inactive,
                Lifecycle::Active,
                Lifecycle::Inactive,
                Lifecycle::Inactive
            ]
        );
        // a fresh state runs the law only while active
        let active: Vec<bool> = seen.iter().map(|s| s.1 == GuardMode::Active).collect();
        assert_eq!(active, [false, false, true, false, false]);
    }

    /// SIGINT/SIGTERM: the last cycle runs inactive (the safe command) and the loop is told to stop after it.
    #[test]
    fn shutdown_runs_one_last_inactive_cycle() {
        let (f, seen) = recording_ctl();
        let mut lp = looper(f, true);
        assert!(!lp.run(tick(0, Some(0))));
        lp.shutdown.store(true, Ordering::Release);
        assert!(lp.run(tick(1, Some(1_000_000))), "the loop stops after it");
        let seen = seen.lock().unwrap();
        assert_eq!(seen[0], (Lifecycle::Active, GuardMode::Active));
        assert_eq!(seen[1].0, Lifecycle::Inactive);
        assert_ne!(seen[1].1, GuardMode::Active);
    }

    /// An inactive setpoint source publishes nothing: its cycle does not run at all.
    #[test]
    fn an_inactive_source_does_not_cycle() {
        let runs = Arc::new(AtomicU64::new(0));
        let r = runs.clone();
        let mut lp = looper(
            Fake::<Src>::new(move |_| {
                r.fetch_add(1, Ordering::Relaxed);
                TestMode::Running
            }),
            false,
        );
        for k in 0..3 {
            lp.run(tick(k, None));
        }
        assert_eq!(runs.load(Ordering::Relaxed), 0);
        assert!(lp.machine.change(&by_label("configure"), |_| {}));
        assert!(lp.machine.change(&by_label("activate"), |_| {}));
        for k in 3..6 {
            lp.run(tick(k, None));
        }
        assert_eq!(runs.load(Ordering::Relaxed), 3);
    }

    /// An inactive plant holds its brake: nothing is integrated and its mode reads `braked`, whatever its cycle
    /// returned. Active, it integrates — except on lock-step step 0, which publishes the initial state.
    #[test]
    fn an_inactive_plant_is_braked() {
        let integrate = Arc::new(Mutex::new(Vec::new()));
        let i = integrate.clone();
        let mut lp = looper(
            Fake::<Plt>::new(move |c| {
                i.lock().unwrap().push(c.integrate);
                TestMode::Running
            }),
            false,
        );
        lp.run(tick(0, Some(0)));
        assert_eq!(lp.counters.mode.load(Ordering::Relaxed), plant_mode::BRAKED);
        assert!(lp.machine.change(&by_label("configure"), |_| {}));
        assert!(lp.machine.change(&by_label("activate"), |_| {}));
        lp.run(sim_tick(0, false));
        lp.run(sim_tick(1_000_000, false));
        assert_eq!(
            lp.counters.mode.load(Ordering::Relaxed),
            plant_mode::RUNNING
        );
        assert_eq!(*integrate.lock().unwrap(), [false, false, true]);
    }

    /// Cycles in a fault mode are counted as safe cycles; the mode of the latest cycle is the node's mode.
    #[test]
    fn fault_cycles_are_counted() {
        let k = Arc::new(AtomicU64::new(0));
        let kk = k.clone();
        let mut lp = looper(
            Fake::<Ctl>::new(move |_| {
                // faults on cycles 2, 3 and 6
                match kk.fetch_add(1, Ordering::Relaxed) {
                    2 | 3 | 6 => TestMode::Fault,
                    _ => TestMode::Running,
                }
            }),
            true,
        );
        for j in 0..8 {
            lp.run(tick(j, Some(j * 1_000_000)));
        }
        assert_eq!(lp.safe_cycles.load(Ordering::Relaxed), 3);
        assert_eq!(
            TestMode::from_code(lp.counters.mode.load(Ordering::Relaxed)),
            Some(TestMode::Running)
        );
    }

    /// The period a cycle's law integrates over is the time its clock moved: one nominal period on the first
    /// cycle, two after a lost state, the nominal period when the clock went back or is not known, and at most
    /// the state timeout (a longer gap is a pause the clocks do not jump over).
    #[test]
    fn the_period_is_measured_on_the_cycle_clock() {
        let dts = Arc::new(Mutex::new(Vec::new()));
        let d = dts.clone();
        let mut lp = looper(
            Fake::<Ctl>::new(move |c| {
                d.lock().unwrap().push(c.period_dt);
                TestMode::Running
            }),
            true,
        );
        let timeout = lp.std.state_timeout().as_secs_f64();
        let ms = 1_000_000;
        for (k, clock) in [
            Some(10 * ms),  // first: nominal
            Some(11 * ms),  // 1 ms
            Some(13 * ms),  // a lost state: 2 ms
            Some(12 * ms),  // went back: nominal
            None,           // not known: nominal
            Some(13 * ms),  // 1 ms after the last known
            Some(513 * ms), // 0.5 s: capped
        ]
        .into_iter()
        .enumerate()
        {
            lp.run(tick(k as u64, clock));
        }
        let dts = dts.lock().unwrap();
        let want = [1e-3, 1e-3, 2e-3, 1e-3, 1e-3, 1e-3, timeout];
        assert_eq!(dts.len(), want.len());
        for (got, want) in dts.iter().zip(want) {
            approx::assert_relative_eq!(*got, want, max_relative = 1e-12);
        }
    }

    /// A lock-step step re-sent: the outputs of the last cycle are published again, the node's cycle does not
    /// run and nothing advances.
    #[test]
    fn a_repeated_step_republishes_and_advances_nothing() {
        struct Log(Mutex<Vec<u64>>);
        impl Republish for Log {
            fn republish(&self, cycle: u64) {
                self.0.lock().unwrap().push(cycle);
            }
        }
        let runs = Arc::new(AtomicU64::new(0));
        let r = runs.clone();
        let mut lp = looper(
            Fake::<Ctl>::new(move |_| {
                r.fetch_add(1, Ordering::Relaxed);
                TestMode::Running
            }),
            true,
        );
        let log = Arc::new(Log(Mutex::new(Vec::new())));
        lp.republish.push(log.clone());
        lp.run(sim_tick(0, false));
        lp.run(sim_tick(1_000_000, false));
        lp.run(sim_tick(1_000_000, true));
        lp.run(sim_tick(1_000_000, true));
        assert_eq!(runs.load(Ordering::Relaxed), 2);
        assert_eq!(lp.cycle_no.load(Ordering::Relaxed), 2);
        assert_eq!(
            *log.0.lock().unwrap(),
            [2, 2],
            "the outputs of cycle 2, twice"
        );
    }

    /// Parameters accepted on the tokio side reach the node between cycles: `enabled: false` makes the guard
    /// give the safe command from the next cycle on, and the node is told to reconfigure.
    #[test]
    fn live_parameters_apply_between_cycles() {
        let (f, seen) = recording_ctl();
        let reconf = f.reconfigures.clone();
        let mut lp = looper(f, true);
        lp.run(tick(0, Some(0)));
        let mut c = ControllerStd::defaults();
        c.enabled = false;
        *lp.live.lock().unwrap() = Some((Std::Controller(c), NoParams));
        lp.live_dirty.store(true, Ordering::Release);
        lp.run(tick(1, Some(1_000_000)));
        assert_eq!(reconf.load(Ordering::Relaxed), 1);
        let seen = seen.lock().unwrap();
        assert_eq!(seen[0].1, GuardMode::Active);
        assert_eq!(seen[1].1, GuardMode::Disabled);
    }

    /// The event-driven runners time every cycle into the loop statistics: cycles counted, a measured period
    /// from the second cycle on (a repeat is not a period).
    #[test]
    fn step_times_each_cycle_into_the_statistics() {
        let mut lp = looper(Fake::<Ctl>::new(|_| TestMode::Running), true);
        for k in 0..5 {
            lp.step(sim_tick(k * 1_000_000, false));
        }
        lp.step(sim_tick(4_000_000, true));
        let s = lp.stats.snapshot();
        assert_eq!(s.cycles, 6);
        assert_eq!(s.window_samples, 6);
        assert!(s.rate_hz > 0.0, "{s:?}");
    }
}
