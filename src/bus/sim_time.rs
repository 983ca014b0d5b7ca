//! Sim time: the clock of lock-step simulation, where a node's cycles come from when the wall clock is not the
//! time base. The runner ([`crate::bus::runner`]) uses it in two ways:
//!
//! - the fake hardware with `lockstep: true` is the source of sim time: step k publishes `/clock` = t_k = k·period
//!   and the states stamped t_k, then **waits** for the command stamped t_k, and only then integrates one period
//!   with it. If no such command comes within `lockstep_timeout` (wall clock) it keeps waiting — sim time does not
//!   advance — counts a timeout and re-sends `/clock` and the same state message (a reply lost before discovery
//!   completed is asked for again);
//! - controllers with `use_sim_time: true` follow it: one cycle per step, when every required input has delivered a
//!   message stamped t (the controllers: the state; `continuum_torques`: the state **and** the setpoint of the same
//!   step; `backbone_setpoints`: `/clock`), so the result never depends on the order in which the inputs arrived.
//!   Everything published is stamped t, so a command carries the stamp of the state it answers. An input re-sent
//!   with the stamp already answered gives a `repeat` tick: the node's outputs of that step are published again
//!   without advancing anything.
//!
//! Code written against `Instant` (the [`Guard`](crate::control::guard::Guard) watchdog, input ages) runs unchanged
//! under sim time: [`SimClock::instant`] maps sim time t onto `epoch + t` for a fixed epoch, so every difference
//! of two such instants is the exact difference of the sim times, and timeouts are applied in sim time. With a seeded
//! plant and a deterministic controller, a closed-loop run is then a function of its parameters alone: the command
//! streams of two runs are bit-identical, whatever the machine load (`tests/lockstep.rs`).
//!
//! `/clock` is absolute (not namespaced, ROS convention), `rosgraph_msgs/Clock`; rclpy's default `/clock`
//! subscription (`use_sim_time: true`) matches our reliable writer.

use crate::bus::msgs::Time;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The simulation clock topic (absolute: ROS convention, not moved by a namespace).
pub const CLOCK_TOPIC: &str = "/clock";

/// Inputs a [`SimClock`] tracks (indices `0..MAX_INPUTS`).
pub const MAX_INPUTS: usize = 4;

/// The input a controller's `/clock` goes to (the runner's sim-time clocking).
pub const WATCH_INPUT: usize = MAX_INPUTS - 1;

/// Sim time may run this many periods ahead of the last step before a watched runner ticks on `/clock` alone.
pub const WATCH_LEAD_PERIODS: u64 = 5;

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

    /// [`arrive`](Self::arrive) with the stamp already in ns.
    pub fn arrive_ns(&self, k: usize, ns: u64) {
        let mut g = self.inputs.lock().unwrap_or_else(|e| e.into_inner());
        let i = &mut g[k.min(MAX_INPUTS - 1)];
        i.stamp = Some(ns);
        i.arrivals += 1;
        drop(g);
        self.changed.notify_all();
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

    /// The follower's condition: every input of `req` at one stamp s ≠ `last` → `Ok(s)` (a step); every input at
    /// `last` and `req[0]` delivered again since (`arrivals` ≠ `seen`) → `Err(())` (a repeat). Waits up to
    /// `timeout`; `None` if neither happened.
    pub fn wait_step(
        &self,
        req: &[usize],
        last: Option<u64>,
        seen: &mut u64,
        timeout: Duration,
    ) -> Option<Result<u64, ()>> {
        self.wait_event(req, last, seen, timeout).map(|e| match e {
            Event::Step(ns) => Ok(ns),
            Event::Repeat => Err(()),
        })
    }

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
}
