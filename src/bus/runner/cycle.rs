//! What a node's cycle gets from the runner ([`Cycle`]): the tick, the lifecycle state, the guard of a
//! controller ([`Cycle::control`]: watchdog, `enabled`, the last check of a command) and the command timeout of
//! a plant ([`Cycle::plant`]), the stamp of what the cycle publishes and the length of its period.

use crate::bus::msgs::Time;
use crate::control::guard::{Guard, GuardMode};
use crate::control::{Controller, SafeReason};
use crate::named_enum;
use crate::rt::Tick;
use crate::sim::{Plant, PlantError};
use std::time::{Duration, Instant};

named_enum! {
    /// The ROS 2 managed-node states (REP 2002 primary states).
    pub enum Lifecycle {
        /// Parameters read, topics being created; no loop yet.
        Unconfigured = "unconfigured",
        /// The loop runs; a controller writes its safe command, a plant applies no command.
        Inactive = "inactive",
        /// Normal operation.
        Active = "active",
        /// The loop has ended.
        Finalized = "finalized",
    }
}

/// The stamp of what the cycle of `tick` publishes: the sim time of the step, else the system clock (read once,
/// at the start of the cycle).
pub(super) fn stamp_of(tick: &Tick) -> Time {
    match tick.sim_ns {
        Some(ns) => Time::from_nanos(ns),
        None => Time::now(),
    }
}

/// What a cycle gets from the runner.
pub struct Cycle<'a> {
    /// Cycle index, times, the wall-clock instant (sim instant under sim time) and whether it is a re-send.
    pub tick: Tick,
    /// The node's lifecycle state this cycle (inactive on the last cycle before shutdown).
    pub lifecycle: Lifecycle,
    pub(super) guard: &'a mut Guard,
    pub(super) enabled: bool,
    pub(super) command_timeout: Duration,
    /// Plant: publish no state this cycle (`simulate_disconnect`).
    pub disconnect: bool,
    /// Plant: integrate this period (false on lock-step step 0, which publishes the initial state).
    pub integrate: bool,
    pub(super) stamp: Time,
    /// The length of this period, s (see [`control`](Self::control) and [`plant`](Self::plant)).
    pub(super) period_dt: f64,
}

impl Cycle<'_> {
    /// Active (not inactive/shutting down).
    pub fn active(&self) -> bool {
        self.lifecycle == Lifecycle::Active
    }
    /// Controller: what to do this cycle, from the arrival of the latest state (watchdog), `enabled` and the
    /// lifecycle state. A transition from fresh to stale counts one watchdog trip.
    pub fn guard(&mut self, state_at: Option<Instant>) -> GuardMode {
        self.guard.check_late(
            self.tick.now,
            self.tick.late,
            state_at,
            self.enabled && self.active(),
        )
    }
    /// Controller: the last check before a command is written (non-finite → `safe`, saturate to `[lo, hi]`).
    pub fn finalize(&mut self, cmd: &mut [f64], safe: &[f64], lo: f64, hi: f64) -> bool {
        self.guard.finalize_slice(cmd, safe, lo, hi)
    }
    /// Controller: one period of `ctl` — the law when the guard says active (state fresh, enabled, node active),
    /// its safe command otherwise — then the last check of the command before it is written: a non-finite entry
    /// replaces it by the safe command (counted), every entry saturated to the controller's limits.
    ///
    /// The law's `dt` (what its clocks — an internal trajectory, a blend — advance by) is the length of this
    /// period: the time the cycle's clock ([`Tick::clock_ns`]) moved since the previous cycle's — the deadlines
    /// that passed on the timer (and the time the host held the thread), the plant's stamps on `on_state` (a lost
    /// state: the next period is two plant periods long, so the trajectory stays on the plant's time instead of
    /// falling behind by one period per lost state), the sim time under sim time. At most the state timeout (a
    /// longer gap is a pause the clocks do not jump over); the nominal period on the first cycle, or when the clock
    /// is not known or went back.
    pub fn control<C: Controller>(
        &mut self,
        ctl: &mut C,
        state_at: Option<Instant>,
        input: &C::Input,
        out: &mut C::Output,
    ) -> C::Mode {
        let (t, dt) = (self.tick.t, self.period_dt);
        let mut mode = match self.guard(state_at) {
            GuardMode::Active => ctl.update(t, dt, input, out),
            GuardMode::Disabled => ctl.safe(Some(input), out, SafeReason::Disabled),
            GuardMode::Stale => ctl.safe(Some(input), out, SafeReason::Stale),
        };
        if C::command(out).iter().any(|v| !v.is_finite()) {
            self.guard.count_rejected();
            mode = ctl.safe(Some(input), out, SafeReason::Invalid);
        }
        let (lo, hi) = ctl.limits();
        Guard::saturate(C::command(out), lo, hi);
        mode
    }
    /// Plant: one period of `plant` — integrate with `cmd` if it is fresh (`command_timeout`, node active), with
    /// the zero command otherwise (nothing is integrated on lock-step step 0), then measure into `out`. The
    /// period's length is that of [`control`](Self::control): the nominal one, and on the timer also the time
    /// the host held the thread (at most 20 ms): a plant's physics does not stop while its computer does, so
    /// the states stamped after a stall show the motion of the whole stall.
    pub fn plant<P: Plant>(
        &mut self,
        plant: &mut P,
        cmd: Option<(&P::Command, Instant)>,
        out: &mut P::Measurement,
    ) -> Result<(), PlantError> {
        let dt = if self.integrate { self.period_dt } else { 0.0 };
        let cmd = cmd.and_then(|(c, at)| self.command_fresh(Some(at)).then_some(c));
        plant.update(self.tick.t, dt, cmd, out)
    }
    /// Plant: whether a command that arrived at `at` may still be applied (`command_timeout`, active).
    pub fn command_fresh(&self, at: Option<Instant>) -> bool {
        self.active()
            && at
                .is_some_and(|a| self.tick.now.saturating_duration_since(a) <= self.command_timeout)
    }
    /// The stamp of what this cycle publishes: its sim time, or the system clock read once at its start.
    pub fn stamp(&self) -> Time {
        self.stamp
    }
}
