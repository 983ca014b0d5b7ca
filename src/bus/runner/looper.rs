//! The loop-thread state of a running node ([`Looper`]): one cycle at a tick — live parameters taken between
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
