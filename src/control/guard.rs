//! Safety in one place for every controller (DESIGN.md, ros2_control's "NaN means no command"):
//! the watchdog on state inputs, the enable switch, and the last check of every command before it is written
//! (non-finite → safe command, everything saturated to the configured limits).
//!
//! Pure and clock-agnostic: the caller passes `now` and the arrival time of the latest input, so the same code
//! runs on the wall clock and under simulated time, and is tested with a synthetic clock.

use nalgebra::SVector;
use std::time::{Duration, Instant};

/// What the controller may do this cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GuardMode {
    /// `enabled = false`: send the safe command.
    Disabled,
    /// No state yet, or the latest is older than the timeout: send the safe command.
    Stale,
    /// Fresh state: run the control law.
    Active,
}

/// Watchdog and enable switch.
#[derive(Clone, Copy, Debug)]
pub struct Guard {
    timeout: Duration,
    was_stale: bool,
    trips: u64,
    rejected_commands: u64,
}

impl Guard {
    /// A guard tripping when the state input is older than `timeout`. Starts stale (no input yet).
    pub fn new(timeout: Duration) -> Guard {
        Guard {
            timeout,
            was_stale: true,
            trips: 0,
            rejected_commands: 0,
        }
    }
    /// Back to the start-up state (no input seen yet); the counters are kept.
    pub fn reset(&mut self) {
        self.was_stale = true;
    }
    /// Change the timeout (parameter set at run time).
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }
    /// Decide this cycle's mode from the arrival time of the latest state input. Checked every cycle, so a
    /// stale input is caught on the first cycle after `timeout`, i.e. within one period of it.
    /// A transition from active to stale counts one watchdog trip.
    pub fn check(&mut self, now: Instant, last_input: Option<Instant>, enabled: bool) -> GuardMode {
        let stale = match last_input {
            Some(at) => now.saturating_duration_since(at) > self.timeout,
            None => true,
        };
        if stale && !self.was_stale {
            self.trips += 1;
        }
        self.was_stale = stale;
        if !enabled {
            GuardMode::Disabled
        } else if stale {
            GuardMode::Stale
        } else {
            GuardMode::Active
        }
    }
    /// Watchdog trips so far.
    pub fn trips(&self) -> u64 {
        self.trips
    }
    /// Commands replaced because they were not finite.
    pub fn rejected_commands(&self) -> u64 {
        self.rejected_commands
    }
    /// The last check before a command is written: a command with any non-finite entry is replaced by
    /// `safe` (and counted); then every entry is clamped to `[lo, hi]`. Returns true if `cmd` was replaced.
    pub fn finalize<const N: usize>(
        &mut self,
        cmd: &mut SVector<f64, N>,
        safe: &SVector<f64, N>,
        lo: f64,
        hi: f64,
    ) -> bool {
        self.finalize_slice(cmd.as_mut_slice(), safe.as_slice(), lo, hi)
    }

    /// Counts one command replaced because it was not finite.
    pub fn count_rejected(&mut self) {
        self.rejected_commands += 1;
    }

    /// Saturates every entry of `cmd` to `[lo, hi]`; a non-finite entry (even of a safe command) becomes
    /// `0` clamped to `[lo, hi]`: nothing non-finite ever reaches an actuator.
    pub fn saturate(cmd: &mut [f64], lo: f64, hi: f64) {
        for v in cmd.iter_mut() {
            *v = if v.is_finite() {
                v.clamp(lo, hi)
            } else {
                0.0f64.clamp(lo, hi)
            };
        }
    }

    /// [`finalize`](Self::finalize) for commands whose size is known only at run time (`safe` as long as `cmd`).
    pub fn finalize_slice(&mut self, cmd: &mut [f64], safe: &[f64], lo: f64, hi: f64) -> bool {
        let replaced = cmd.iter().any(|v| !v.is_finite());
        if replaced {
            self.rejected_commands += 1;
            cmd.copy_from_slice(safe);
        }
        // a non-finite safe command must still never reach an actuator
        Self::saturate(cmd, lo, hi);
        replaced
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector4;

    /// Synthetic 1 kHz clock: input arrives every period until k_stop, the guard must report Stale on the
    /// first cycle whose age exceeds the timeout, i.e. no later than timeout + one period, and recover on the
    /// first fresh input.
    #[test]
    fn trips_within_one_period_of_the_timeout_and_recovers() {
        let t0 = Instant::now();
        let period = Duration::from_millis(1);
        let timeout = Duration::from_millis(20);
        let mut g = Guard::new(timeout);
        let mut last = None;
        let k_stop = 100u32;
        let mut first_stale = None;
        for k in 0..200u32 {
            let now = t0 + period * k;
            if k < k_stop || k >= 150 {
                last = Some(now);
            }
            let m = g.check(now, last, true);
            if k > 0 && k < k_stop {
                assert_eq!(m, GuardMode::Active, "cycle {k}");
            }
            if m == GuardMode::Stale && k >= k_stop && first_stale.is_none() {
                first_stale = Some(k);
            }
            if k >= 150 {
                assert_eq!(m, GuardMode::Active, "no recovery at cycle {k}");
            }
        }
        let last_input = k_stop - 1;
        let k = first_stale.expect("never stale");
        let age = period * (k - last_input);
        assert!(
            age > timeout && age <= timeout + period,
            "tripped at age {age:?}"
        );
        assert_eq!(g.trips(), 1);
    }

    #[test]
    fn starts_stale_and_disabled_wins() {
        let now = Instant::now();
        let mut g = Guard::new(Duration::from_millis(20));
        assert_eq!(g.check(now, None, true), GuardMode::Stale);
        assert_eq!(g.check(now, Some(now), false), GuardMode::Disabled);
        assert_eq!(g.check(now, Some(now), true), GuardMode::Active);
        assert_eq!(g.trips(), 0, "never having had input is not a trip");
    }

    #[test]
    fn finalize_rejects_non_finite_and_saturates() {
        let mut g = Guard::new(Duration::from_millis(20));
        let safe = Vector4::new(1.0, 2.0, 3.0, 4.0);
        let mut c = Vector4::new(f64::NAN, 0.0, 0.0, 0.0);
        assert!(g.finalize(&mut c, &safe, -10.0, 10.0));
        assert_eq!(c, safe);
        let mut c = Vector4::new(-100.0, 5.0, 100.0, f64::INFINITY);
        assert!(g.finalize(&mut c, &safe, -10.0, 10.0));
        assert_eq!(c, safe);
        let mut c = Vector4::new(-100.0, 5.0, 100.0, 0.0);
        assert!(!g.finalize(&mut c, &safe, -10.0, 10.0));
        assert_eq!(c, Vector4::new(-10.0, 5.0, 10.0, 0.0));
        let mut c = Vector4::new(f64::NAN, 0.0, 0.0, 0.0);
        let bad_safe = Vector4::new(f64::NAN, 50.0, 0.0, 0.0);
        g.finalize(&mut c, &bad_safe, -10.0, 10.0);
        assert!(c
            .iter()
            .all(|v| v.is_finite() && (-10.0..=10.0).contains(v)));
        assert_eq!(g.rejected_commands(), 3);
    }
}
