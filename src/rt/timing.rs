//! The fixed-rate loop: absolute deadlines `start + k·period` (never drifting), the overrun policy (an overrun is
//! counted; a cycle late by a whole period or more skips to the next future deadline instead of bursting), the
//! [`Tick`] each cycle gets, and a loop on its own thread ([`spawn_loop`]).
//!
//! This is the read → update → write loop of ros2_control's `ros2_control_node`, with the same overrun policy.

use super::stats::LoopStats;
use super::thread::{setup_loop_thread, LoopOptions};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Loop name (the thread name, truncated to 15 bytes by Linux) and rate.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopConfig {
    /// Thread and diagnostics name.
    pub name: String,
    /// Rate in Hz, 1 ..= 10 000.
    pub rate_hz: f64,
}

/// An invalid [`LoopConfig`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopConfigError {
    /// The rate is outside `[1, 10000]` Hz or not finite.
    #[error("loop `{name}`: rate_hz = {rate_hz} is outside the allowed range [1, 10000]")]
    Rate {
        /// Loop name.
        name: String,
        /// The offending rate.
        rate_hz: f64,
    },
    /// The name is empty or contains a NUL byte.
    #[error("loop name {name:?} must be non-empty and contain no NUL byte")]
    Name {
        /// The offending name.
        name: String,
    },
}

impl LoopConfig {
    /// A config; see [`validate`](Self::validate).
    pub fn new(name: impl Into<String>, rate_hz: f64) -> Self {
        LoopConfig {
            name: name.into(),
            rate_hz,
        }
    }

    /// Checks the rate (1 ..= 10 000 Hz) and the name, and returns the period rounded to whole nanoseconds.
    pub fn validate(&self) -> Result<Duration, LoopConfigError> {
        if self.name.is_empty() || self.name.contains('\0') {
            return Err(LoopConfigError::Name {
                name: self.name.clone(),
            });
        }
        if !(1.0..=10_000.0).contains(&self.rate_hz) {
            return Err(LoopConfigError::Rate {
                name: self.name.clone(),
                rate_hz: self.rate_hz,
            });
        }
        Ok(Duration::from_nanos((1e9 / self.rate_hz).round() as u64))
    }
}

/// The deadline arithmetic of the loop, separate from any clock so it can be tested exactly.
///
/// Deadline `k` is `k·period_ns` after the start; `period_ns` is an integer, so deadlines never drift.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Schedule {
    /// Period in ns.
    pub period_ns: u64,
}

/// What the loop does after a cycle; see [`Schedule::after_cycle`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NextCycle {
    /// Index of the next cycle to run (its deadline is `index·period`).
    pub index: u64,
    /// The cycle ended after its successor's deadline.
    pub overrun: bool,
    /// Deadlines skipped (0 unless late by a whole period or more).
    pub skipped: u64,
}

impl Schedule {
    /// Deadline of cycle `k`, in ns since the start.
    pub fn deadline_ns(&self, k: u64) -> u64 {
        k.saturating_mul(self.period_ns)
    }

    /// Cycle `k` ended `elapsed_ns` after the start. Next is `k+1`; if `k+1`'s deadline has passed that is an
    /// overrun, and `k+1` runs at once if it is late by less than a period; otherwise the loop skips to the first
    /// deadline strictly in the future (no burst of catch-up cycles).
    pub fn after_cycle(&self, k: u64, elapsed_ns: u64) -> NextCycle {
        let next = k + 1;
        let d = self.deadline_ns(next);
        if elapsed_ns <= d {
            return NextCycle {
                index: next,
                overrun: false,
                skipped: 0,
            };
        }
        if elapsed_ns - d < self.period_ns {
            return NextCycle {
                index: next,
                overrun: true,
                skipped: 0,
            };
        }
        let first_future = elapsed_ns / self.period_ns + 1;
        NextCycle {
            index: first_future,
            overrun: true,
            skipped: first_future - next,
        }
    }
}

/// What the body gets each cycle.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    /// Cycle index = deadline index (skipped deadlines leave gaps).
    pub index: u64,
    /// Nominal time since loop start, s: `index·dt`.
    pub t: f64,
    /// Nominal period, s.
    pub dt: f64,
    /// When the thread woke for this cycle.
    pub now: Instant,
    /// `now` − the previous cycle's `now` (zero on the first cycle).
    pub measured_period: Duration,
    /// How much later than its deadline the thread woke for this cycle (zero under sim time and for a cycle run
    /// by a fresh input). A large value means this thread itself was held (the host stalled it): the guard does
    /// not take an input's age from such a wake-up alone ([`crate::control::guard::Guard::check_late`]).
    pub late: Duration,
    /// Sim time of this cycle, ns (`None` on the wall-clock runner). Under sim time (the lock-step clock
    /// of the node runner) `index`, `t` and `now` are derived from it: `index = sim_ns / period`, `t = sim_ns·1e-9`, and `now` is the
    /// sim clock's instant for it, so timeouts computed from `now` are in sim time.
    pub sim_ns: Option<u64>,
    /// Where this cycle stands on the clock its period is measured on, ns (`None`: not known). The timer: the
    /// deadline `index·period` after the loop start, or the wake-up when the thread woke a period or more late
    /// (the host held it: that time passed for a plant's physics and a controller's trajectory too); sim time:
    /// the sim time; the `on_state` trigger: the header stamp of the actuator state that ran the cycle (the
    /// plant's own clock, so the period after a lost state spans two plant periods). The length of a period
    /// (a controller's and a plant's `dt`) is its difference to the previous cycle's
    /// (the node runner's `Cycle::control` and `Cycle::plant`).
    pub clock_ns: Option<u64>,
    /// Sim time only: the same step again (an input was re-sent, e.g. after a lost reply). The body must not
    /// advance anything; it re-publishes what it published for this step.
    pub repeat: bool,
}

/// A running loop.
#[derive(Debug)]
pub struct LoopHandle {
    /// Its statistics.
    pub stats: Arc<LoopStats>,
    thread: JoinHandle<()>,
}

impl LoopHandle {
    /// Waits for the thread to end (after the shutdown flag is set); `Err` carries a panic of the body.
    pub fn join(self) -> std::thread::Result<()> {
        self.thread.join()
    }

    /// The thread has ended.
    pub fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }
}

/// Runs `body` on a new thread named `cfg.name` at `cfg.rate_hz` with [`LoopOptions::default`] until `shutdown`
/// is set; see [`spawn_loop_with`].
pub fn spawn_loop<F>(
    cfg: LoopConfig,
    shutdown: Arc<AtomicBool>,
    body: F,
) -> std::io::Result<LoopHandle>
where
    F: FnMut(&Tick) + Send + 'static,
{
    spawn_loop_with(cfg, LoopOptions::default(), shutdown, body)
}

/// Runs `body` on a new thread at a fixed rate ([`timer_loop`]). The body is not called again once `shutdown`
/// is seen set. Fails with `InvalidInput` for a bad config, or if the thread cannot be spawned.
pub fn spawn_loop_with<F>(
    cfg: LoopConfig,
    opts: LoopOptions,
    shutdown: Arc<AtomicBool>,
    mut body: F,
) -> std::io::Result<LoopHandle>
where
    F: FnMut(&Tick) + Send + 'static,
{
    let period = cfg
        .validate()
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    let stats = Arc::new(LoopStats::new(&cfg.name, period));
    let st = stats.clone();
    let thread = std::thread::Builder::new()
        .name(cfg.name.clone())
        .spawn(move || {
            st.set_flags(setup_loop_thread(&opts));
            timer_loop(period, opts.spin, &shutdown, &st, |t| {
                body(t);
                false
            });
        })?;
    Ok(LoopHandle { stats, thread })
}

/// The fixed-rate loop of every wall-clock runner: cycle `k` starts at the absolute deadline `start + k·period`
/// (the first one at once), sleeping (then yield-spinning `spin`) to it; its measured period and compute time go
/// to `stats`, an overrun skips to the next future deadline ([`Schedule::after_cycle`]). Ends when `stop` is seen
/// set (checked before every cycle and at least every 100 ms while sleeping) or `body` returns true.
pub fn timer_loop(
    period: Duration,
    spin: Duration,
    stop: &AtomicBool,
    stats: &LoopStats,
    mut body: impl FnMut(&Tick) -> bool,
) {
    let sched = Schedule {
        period_ns: period.as_nanos() as u64,
    };
    let dt = sched.period_ns as f64 * 1e-9;
    let clock = os::Clock::start();
    let mut k: u64 = 0;
    let mut prev_wake: Option<Instant> = None;
    loop {
        if stop.load(Ordering::Acquire) {
            return;
        }
        if !clock.sleep_until(sched.deadline_ns(k), spin, stop) {
            return;
        }
        let now = Instant::now();
        let measured = prev_wake.map(|p| now - p);
        let deadline = sched.deadline_ns(k);
        let late = clock.elapsed_ns(now).saturating_sub(deadline);
        let tick = Tick {
            index: k,
            t: k as f64 * dt,
            dt,
            now,
            measured_period: measured.unwrap_or(Duration::ZERO),
            late: Duration::from_nanos(late),
            sim_ns: None,
            clock_ns: Some(if late >= sched.period_ns {
                deadline + late
            } else {
                deadline
            }),
            repeat: false,
        };
        let done = body(&tick);
        let end = Instant::now();
        stats.record(measured, end - now);
        if done {
            return;
        }
        prev_wake = Some(now);
        let next = sched.after_cycle(k, clock.elapsed_ns(end));
        if next.overrun {
            stats.record_overrun(next.skipped);
        }
        k = next.index;
    }
}

/// The loop's clock: absolute sleeps on `CLOCK_MONOTONIC` (the clock `Instant` uses on Linux).
mod os {
    use super::*;
    /// The loop's time origin, as an `Instant` and (on Linux) the matching `CLOCK_MONOTONIC` reading, which is the
    /// clock `Instant` uses there.
    pub(super) struct Clock {
        start: Instant,
        #[cfg(target_os = "linux")]
        start_ns: u64,
    }

    #[cfg(target_os = "linux")]
    fn monotonic_ns() -> u64 {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists on Linux.
        unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }

    const CHUNK_NS: u64 = 100_000_000;

    impl Clock {
        pub(super) fn start() -> Self {
            Clock {
                #[cfg(target_os = "linux")]
                start_ns: monotonic_ns(),
                start: Instant::now(),
            }
        }

        pub(super) fn elapsed_ns(&self, t: Instant) -> u64 {
            t.saturating_duration_since(self.start).as_nanos() as u64
        }

        /// Sleeps to `deadline_ns` after start: an absolute sleep to `spin` before it, then yield-spinning.
        /// Returns false if `shutdown` was seen set.
        pub(super) fn sleep_until(
            &self,
            deadline_ns: u64,
            spin: Duration,
            shutdown: &AtomicBool,
        ) -> bool {
            let spin_ns = spin.as_nanos() as u64;
            let wake_ns = deadline_ns.saturating_sub(spin_ns);
            loop {
                let now = self.elapsed_ns(Instant::now());
                if now >= wake_ns {
                    break;
                }
                let target = wake_ns.min(now + CHUNK_NS);
                self.sleep_abs(target);
                if shutdown.load(Ordering::Acquire) {
                    return false;
                }
            }
            if spin_ns > 0 {
                let deadline = self.start + Duration::from_nanos(deadline_ns);
                while Instant::now() < deadline {
                    std::thread::yield_now();
                }
            }
            true
        }

        #[cfg(target_os = "linux")]
        fn sleep_abs(&self, target_ns: u64) {
            let abs = self.start_ns + target_ns;
            let ts = libc::timespec {
                tv_sec: (abs / 1_000_000_000) as libc::time_t,
                tv_nsec: (abs % 1_000_000_000) as libc::c_long,
            };
            // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME. EINTR just returns early and
            // the caller loops.
            unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                );
            }
        }

        #[cfg(not(target_os = "linux"))]
        fn sleep_abs(&self, target_ns: u64) {
            let target = self.start + Duration::from_nanos(target_ns);
            std::thread::sleep(target.saturating_duration_since(Instant::now()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn config_validation() {
        assert_eq!(
            LoopConfig::new("c", 1000.0).validate().unwrap(),
            Duration::from_millis(1)
        );
        assert_eq!(
            LoopConfig::new("c", 3000.0).validate().unwrap(),
            Duration::from_nanos(333_333)
        );
        assert!(LoopConfig::new("c", 0.5).validate().is_err());
        assert!(LoopConfig::new("c", 10_001.0).validate().is_err());
        assert!(LoopConfig::new("c", f64::NAN).validate().is_err());
        assert!(LoopConfig::new("", 100.0).validate().is_err());
        let e = LoopConfig::new("ctrl", 0.0)
            .validate()
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "loop `ctrl`: rate_hz = 0 is outside the allowed range [1, 10000]"
        );
        let e = spawn_loop(LoopConfig::new("x", 0.0), Arc::default(), |_| {}).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
    }

    /// Simulated clock: each cycle wakes at its deadline plus a pseudo-random latency and computes for a while
    /// (both under a period). A relative-sleep loop would accumulate the latencies; the schedule must not.
    #[test]
    fn schedule_does_not_drift() {
        let s = Schedule {
            period_ns: 1_000_000,
        };
        let mut rng: u64 = 12345;
        let mut k = 0;
        for cycle in 0..1_000_000u64 {
            assert_eq!(
                k, cycle,
                "no cycle may be skipped when every cycle fits in its period"
            );
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let latency = (rng >> 33) % 400_000;
            let compute = (rng >> 13) % 500_000;
            let end = s.deadline_ns(k) + latency + compute;
            let n = s.after_cycle(k, end);
            assert!(!n.overrun && n.skipped == 0);
            k = n.index;
        }
        // deadline of the millionth cycle is exactly 1000 s after the start: no accumulated error
        assert_eq!(s.deadline_ns(k), 1_000 * 1_000_000_000);
    }

    #[test]
    fn schedule_overrun_policy() {
        let s = Schedule { period_ns: 1000 };
        // ends exactly on the next deadline: fine
        assert_eq!(
            s.after_cycle(5, 6000),
            NextCycle {
                index: 6,
                overrun: false,
                skipped: 0
            }
        );
        // late by less than a period: overrun, run k+1 at once
        assert_eq!(
            s.after_cycle(5, 6500),
            NextCycle {
                index: 6,
                overrun: true,
                skipped: 0
            }
        );
        // late by exactly a period: skip to the first future deadline (8000 > 7000)
        assert_eq!(
            s.after_cycle(5, 7000),
            NextCycle {
                index: 8,
                overrun: true,
                skipped: 2
            }
        );
        // late by 2.5 periods: deadlines 6, 7, 8 missed, next 9
        assert_eq!(
            s.after_cycle(5, 8500),
            NextCycle {
                index: 9,
                overrun: true,
                skipped: 3
            }
        );
    }

    #[test]
    fn loop_runs_ticks_and_stops_on_shutdown() {
        let shutdown = Arc::new(AtomicBool::new(false));
        let seen = Arc::new(Mutex::new(Vec::new()));
        let (sd, sn) = (shutdown.clone(), seen.clone());
        let h = spawn_loop(LoopConfig::new("test_loop", 500.0), shutdown, move |t| {
            sn.lock()
                .unwrap()
                .push((t.index, t.t, t.dt, t.measured_period));
            if t.index == 20 {
                sd.store(true, Ordering::Release);
            }
        })
        .unwrap();
        h.stats.snapshot();
        let stats = h.stats.clone();
        h.join().unwrap();
        let seen = seen.lock().unwrap();
        // the body ran for ticks up to 20 (possibly with skips on a loaded machine), and never again afterwards
        assert_eq!(seen.last().unwrap().0, 20);
        assert_eq!(seen[0].3, Duration::ZERO);
        for w in seen.windows(2) {
            assert!(w[1].0 > w[0].0);
            // nominal time is the deadline index times the period, whatever the wake-up latency was
            assert_eq!(w[1].1, w[1].0 as f64 * 0.002);
            assert!(w[1].3 > Duration::ZERO);
        }
        assert_eq!(stats.cycles(), seen.len() as u64);
    }

    #[test]
    fn long_cycle_skips_instead_of_bursting() {
        let shutdown = Arc::new(AtomicBool::new(false));
        let seen = Arc::new(Mutex::new(Vec::new()));
        let (sd, sn) = (shutdown.clone(), seen.clone());
        let h = spawn_loop(LoopConfig::new("skip_loop", 100.0), shutdown, move |t| {
            sn.lock().unwrap().push(t.index);
            if t.index == 5 {
                std::thread::sleep(Duration::from_millis(35)); // ends ≥ 85 ms after start
            }
            if t.index >= 12 {
                sd.store(true, Ordering::Release);
            }
        })
        .unwrap();
        let stats = h.stats.clone();
        h.join().unwrap();
        let seen = seen.lock().unwrap();
        let after5 = seen[seen.iter().position(|&i| i == 5).unwrap() + 1];
        // deadlines 60, 70, 80 ms have passed when cycle 5 ends: they are skipped, not run in a burst
        assert!(after5 >= 9, "ran {after5} after the long cycle: {seen:?}");
        let s = stats.snapshot();
        assert!(s.overruns >= 1 && s.skipped >= 3, "{s:?}");
    }
}
