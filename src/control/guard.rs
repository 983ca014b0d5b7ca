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
    /// The input (by arrival time) whose age was last excused by a stalled wake-up ([`Guard::check_late`]).
    excused: Option<Instant>,
    stalls_excused: u64,
}

impl Guard {
    /// A guard tripping when the state input is older than `timeout`. Starts stale (no input yet).
    pub fn new(timeout: Duration) -> Guard {
        Guard {
            timeout,
            was_stale: true,
            trips: 0,
            rejected_commands: 0,
            excused: None,
            stalls_excused: 0,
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
    /// [`check`](Self::check) for a cycle that woke `late` after its deadline. When the loop thread itself was
    /// held for more than a quarter of the timeout (the host stopped it: on a shared or virtual machine every
    /// thread of every process stops together for 10-30 ms at times, the input's producer too), an input that was
    /// fresh on the previous cycle is not declared stale on this wake-up alone: the cycle runs on it once more and
    /// the next cycle (on time, or with the producer's next sample) judges. Once per input sample, so a producer
    /// that is really gone trips the watchdog at most one cycle later; counted ([`stalls_excused`](Self::stalls_excused)).
    pub fn check_late(
        &mut self,
        now: Instant,
        late: Duration,
        last_input: Option<Instant>,
        enabled: bool,
    ) -> GuardMode {
        if let Some(at) = last_input {
            let stale = now.saturating_duration_since(at) > self.timeout;
            if stale && !self.was_stale && late > self.timeout / 4 && self.excused != Some(at) {
                self.excused = Some(at);
                self.stalls_excused += 1;
                return if enabled {
                    GuardMode::Active
                } else {
                    GuardMode::Disabled
                };
            }
        }
        self.check(now, last_input, enabled)
    }
    /// Wake-ups whose stall excused an input's age ([`check_late`](Self::check_late)).
    pub fn stalls_excused(&self) -> u64 {
        self.stalls_excused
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

    /// A host stall: the loop thread wakes 24 ms late, its input (fresh on the previous cycle) is 24 ms old. That
    /// wake-up runs on it once more; if the producer is really gone the next cycle trips (one period later), if
    /// it comes back nothing trips. A wake-up late by less than a quarter of the timeout is judged as usual, and a
    /// stale-before input is never excused.
    #[test]
    fn a_stalled_wake_up_is_excused_once_per_input() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let timeout = ms(20);
        // the producer is gone: excused once, stale on the next (on-time) cycle
        let mut g = Guard::new(timeout);
        assert_eq!(g.check(t0, Some(t0), true), GuardMode::Active);
        assert_eq!(
            g.check_late(t0 + ms(24), ms(23), Some(t0), true),
            GuardMode::Active
        );
        assert_eq!(
            g.check_late(t0 + ms(24), ms(23), Some(t0), true),
            GuardMode::Stale,
            "excused twice"
        );
        assert_eq!((g.trips(), g.stalls_excused()), (1, 1));
        // the producer comes back after the stall: no trip at all
        let mut g = Guard::new(timeout);
        assert_eq!(g.check(t0, Some(t0), true), GuardMode::Active);
        assert_eq!(
            g.check_late(t0 + ms(24), ms(23), Some(t0), true),
            GuardMode::Active
        );
        let back = t0 + ms(24) + Duration::from_micros(100);
        assert_eq!(
            g.check_late(back, Duration::ZERO, Some(back), true),
            GuardMode::Active
        );
        assert_eq!(g.trips(), 0);
        // late by less than timeout/4: judged by the age alone
        let mut g = Guard::new(timeout);
        assert_eq!(g.check(t0, Some(t0), true), GuardMode::Active);
        assert_eq!(
            g.check_late(t0 + ms(21), ms(4), Some(t0), true),
            GuardMode::Stale
        );
        // already stale before the stall: not excused; disabled stays disabled
        assert_eq!(
            g.check_late(t0 + ms(60), ms(30), Some(t0), true),
            GuardMode::Stale
        );
        let mut g = Guard::new(timeout);
        assert_eq!(g.check(t0, Some(t0), false), GuardMode::Disabled);
        assert_eq!(
            g.check_late(t0 + ms(24), ms(23), Some(t0), false),
            GuardMode::Disabled
        );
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
