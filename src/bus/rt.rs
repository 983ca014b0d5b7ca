//! The fixed-rate loop runner and the lock-free handover into it.
//!
//! - [`spawn_loop`] runs a body on a dedicated, named thread at a fixed rate, sleeping to absolute deadlines
//!   `start + k·period` (never drifting). If a cycle ends past its successor's deadline it counts an overrun; if it
//!   is late by a whole period or more it skips to the next future deadline instead of bursting. The thread
//!   measures its real period and the body's compute time into [`LoopStats`] without locking or allocating; the
//!   diagnostics task reads [`LoopStats::snapshot`] once a second.
//! - [`Latest`] hands the newest value from subscription callbacks (tokio) to the loop thread: a triple buffer,
//!   wait-free for the loop thread.
//! - [`Counter`] counts dropped inputs and similar events from any thread.
//!
//! This is the read → update → write loop of ros2_control's `ros2_control_node`, with the same overrun policy.

use std::cell::UnsafeCell;
use std::sync::atomic::{fence, AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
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

/// How the loop thread sleeps and which OS real-time features it tries. [`Default`] is what [`spawn_loop`] uses.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopOptions {
    /// Wake this long before each deadline and yield-spin (`sched_yield`) the rest. Zero sleeps all the way.
    pub spin: Duration,
    /// Try `SCHED_FIFO` at this priority (1..=99) for the loop thread; silently stay `SCHED_OTHER` if refused.
    pub fifo_priority: Option<i32>,
    /// Try `mlockall(MCL_CURRENT | MCL_FUTURE)` (process-wide, once) when it cannot make later allocations fail:
    /// only as root or with an unlimited `RLIMIT_MEMLOCK`.
    pub lock_memory: bool,
}

impl Default for LoopOptions {
    /// SCHED_FIFO 50 where permitted, memory locked where it cannot make allocations fail, **no yield-spin**.
    /// Measured (`benches/loop_jitter.rs`, 1 kHz, 2 × 20 s, 2-core VM, root so FIFO was granted): period jitter
    /// p50/p99 0.07–0.08 / 0.3–24 µs with FIFO + 50 µs yield-spin, 1.6–1.7 / 38–52 µs with FIFO and no spin,
    /// 1.1–1.3 / 270–540 µs with neither, against 62 / 87–3200 µs for a naive `sleep(period)` loop. The spin
    /// costs ~5 % of a core per 1 kHz loop (≈ 1 % without): seven such loops spent a third of a core spinning, so
    /// the default is FIFO without spin (tens of µs of jitter, far below the 1 ms period); `spin` buys sub-µs
    /// jitter for one loop that needs it.
    fn default() -> Self {
        LoopOptions {
            spin: Duration::ZERO,
            fifo_priority: Some(50),
            lock_memory: true,
        }
    }
}

/// The yield-spin margin the jitter benchmark compares (not the default: see [`LoopOptions::default`]).
pub const BENCH_SPIN: Duration = Duration::from_micros(50);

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
    /// Sim time of this cycle, ns (`None` on the wall-clock runner). Under sim time ([`crate::bus::sim_time`])
    /// `index`, `t` and `now` are derived from it: `index = sim_ns / period`, `t = sim_ns·1e-9`, and `now` is the
    /// sim clock's instant for it, so timeouts computed from `now` are in sim time.
    pub sim_ns: Option<u64>,
    /// Where this cycle stands on the clock its period is measured on, ns (`None`: not known). The timer: the
    /// deadline `index·period` after the loop start, or the wake-up when the thread woke a period or more late
    /// (the host held it: that time passed for a plant's physics and a controller's trajectory too); sim time:
    /// the sim time; the `on_state` trigger: the header stamp of the actuator state that ran the cycle (the
    /// plant's own clock, so the period after a lost state spans two plant periods). The length of a period
    /// (a controller's and a plant's `dt`) is its difference to the previous cycle's
    /// ([`crate::bus::runner::Cycle::control`], [`crate::bus::runner::Cycle::plant`]).
    pub clock_ns: Option<u64>,
    /// Sim time only: the same step again (an input was re-sent, e.g. after a lost reply). The body must not
    /// advance anything; it re-publishes what it published for this step.
    pub repeat: bool,
}

impl Tick {
    /// The stamp of what this cycle publishes: the sim time of the step, else the system clock.
    pub fn stamp(&self) -> crate::bus::msgs::Time {
        match self.sim_ns {
            Some(ns) => crate::bus::msgs::Time::from_nanos(ns),
            None => crate::bus::msgs::Time::now(),
        }
    }
    /// A header with [`stamp`](Self::stamp).
    pub fn header(&self, frame_id: &str) -> crate::bus::msgs::Header {
        crate::bus::msgs::Header {
            stamp: self.stamp(),
            frame_id: frame_id.to_string(),
        }
    }
}

/// Number of samples [`LoopStats`] keeps (≥ 1.6 s at 10 kHz).
pub const STATS_CAPACITY: usize = 16384;

/// One ring slot: a per-slot seqlock over a single packed word (all atomics, so no data race).
struct Slot {
    /// `sample index + 1` when valid, `0` while being written.
    tag: AtomicU64,
    /// `period_ns << 32 | compute_ns`, each saturated to `u32::MAX - 1`; period `u32::MAX` = none.
    data: AtomicU64,
}

const NO_PERIOD: u64 = u32::MAX as u64;

/// Loop statistics written by the loop thread (wait-free, no allocation) and read by a diagnostics task.
pub struct LoopStats {
    name: String,
    period_ns: u64,
    cycles: AtomicU64,
    overruns: AtomicU64,
    skipped: AtomicU64,
    head: AtomicU64,
    cursor: AtomicU64,
    ring: Box<[Slot]>,
    realtime: AtomicBool,
    memory_locked: AtomicBool,
}

impl std::fmt::Debug for LoopStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoopStats")
            .field("name", &self.name)
            .field("period_ns", &self.period_ns)
            .field("cycles", &self.cycles.load(Ordering::Relaxed))
            .field("overruns", &self.overruns.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

/// p50, p99 and max of a set of samples (nearest-rank percentiles), all zero for an empty set.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

impl Percentiles {
    /// Sorts `samples` (NaN last) and takes nearest-rank percentiles: `p`-th = the `⌈p/100·n⌉`-th smallest.
    pub fn of(samples: &mut [f64]) -> Self {
        if samples.is_empty() {
            return Percentiles::default();
        }
        samples.sort_unstable_by(f64::total_cmp);
        let n = samples.len();
        let rank = |p: f64| samples[((p / 100.0 * n as f64).ceil() as usize).clamp(1, n) - 1];
        Percentiles {
            p50: rank(50.0),
            p99: rank(99.0),
            max: samples[n - 1],
        }
    }
}

/// A reading of [`LoopStats`]; the window is the samples recorded since the previous snapshot (at most
/// [`STATS_CAPACITY`], the most recent).
#[derive(Debug, Clone, PartialEq)]
pub struct LoopStatsSnapshot {
    /// Loop name.
    pub name: String,
    /// Cycles run since start.
    pub cycles: u64,
    /// Cycles that ended after the next deadline, since start.
    pub overruns: u64,
    /// Deadlines skipped after overruns, since start.
    pub skipped: u64,
    /// Measured rate over the window: period samples / sum of measured periods, Hz (0 if none).
    pub rate_hz: f64,
    /// |measured period − nominal period| over the window, µs.
    pub period_jitter_us: Percentiles,
    /// Body compute time over the window, µs.
    pub compute_us: Percentiles,
    /// Samples in the window.
    pub window_samples: usize,
    /// Samples overwritten before this reader saw them (reader too slow).
    pub lost_samples: u64,
    /// The loop thread runs `SCHED_FIFO`.
    pub realtime: bool,
    /// `mlockall` succeeded.
    pub memory_locked: bool,
}

fn sat32(d: Duration) -> u64 {
    (d.as_nanos() as u64).min(NO_PERIOD - 1)
}

impl LoopStats {
    /// Empty statistics for a loop of the given nominal period (allocates the sample ring once).
    pub fn new(name: &str, period: Duration) -> Self {
        LoopStats {
            name: name.to_string(),
            period_ns: period.as_nanos() as u64,
            cycles: AtomicU64::new(0),
            overruns: AtomicU64::new(0),
            skipped: AtomicU64::new(0),
            head: AtomicU64::new(0),
            cursor: AtomicU64::new(0),
            ring: (0..STATS_CAPACITY)
                .map(|_| Slot {
                    tag: AtomicU64::new(0),
                    data: AtomicU64::new(0),
                })
                .collect(),
            realtime: AtomicBool::new(false),
            memory_locked: AtomicBool::new(false),
        }
    }

    /// Records one cycle. Single writer (the loop thread); wait-free, no allocation.
    pub fn record(&self, period: Option<Duration>, compute: Duration) {
        let i = self.head.load(Ordering::Relaxed);
        let slot = &self.ring[(i % STATS_CAPACITY as u64) as usize];
        let word = (period.map_or(NO_PERIOD, sat32) << 32) | sat32(compute);
        slot.tag.store(0, Ordering::Relaxed);
        fence(Ordering::Release);
        slot.data.store(word, Ordering::Relaxed);
        slot.tag.store(i + 1, Ordering::Release);
        self.head.store(i + 1, Ordering::Release);
        self.cycles.fetch_add(1, Ordering::Relaxed);
    }

    /// Notes whether the loop thread got SCHED_FIFO and locked memory ([`setup_loop_thread`]).
    pub fn set_flags(&self, (realtime, memory_locked): (bool, bool)) {
        self.realtime.store(realtime, Ordering::Relaxed);
        self.memory_locked.store(memory_locked, Ordering::Relaxed);
    }

    /// Adds an overrun and `skipped` skipped deadlines.
    pub fn record_overrun(&self, skipped: u64) {
        self.overruns.fetch_add(1, Ordering::Relaxed);
        self.skipped.fetch_add(skipped, Ordering::Relaxed);
    }

    /// Adds `overruns` overruns and `skipped` skipped deadlines (a shared loop's, forwarded to its members).
    pub fn add_overruns(&self, overruns: u64, skipped: u64) {
        self.overruns.fetch_add(overruns, Ordering::Relaxed);
        self.skipped.fetch_add(skipped, Ordering::Relaxed);
    }

    /// Skipped deadlines so far.
    pub fn skipped(&self) -> u64 {
        self.skipped.load(Ordering::Relaxed)
    }

    /// Nominal period.
    pub fn period(&self) -> Duration {
        Duration::from_nanos(self.period_ns)
    }

    /// Cycles run so far.
    pub fn cycles(&self) -> u64 {
        self.cycles.load(Ordering::Relaxed)
    }

    /// Overruns so far.
    pub fn overruns(&self) -> u64 {
        self.overruns.load(Ordering::Relaxed)
    }

    /// Reads the samples recorded since the previous snapshot (allocates; meant for a once-a-second reader; with
    /// several readers each sample goes to one of them).
    pub fn snapshot(&self) -> LoopStatsSnapshot {
        let head = self.head.load(Ordering::Acquire);
        let prev = self.cursor.swap(head, Ordering::AcqRel).min(head);
        let from = prev.max(head.saturating_sub(STATS_CAPACITY as u64));
        let mut lost = from - prev;
        let n = (head - from) as usize;
        let mut jitter = Vec::with_capacity(n);
        let mut compute = Vec::with_capacity(n);
        let mut period_sum_ns: u128 = 0;
        for j in from..head {
            let slot = &self.ring[(j % STATS_CAPACITY as u64) as usize];
            let t1 = slot.tag.load(Ordering::Acquire);
            let word = slot.data.load(Ordering::Relaxed);
            fence(Ordering::Acquire);
            let t2 = slot.tag.load(Ordering::Relaxed);
            if t1 != j + 1 || t2 != j + 1 {
                lost += 1; // overwritten by a newer sample meanwhile
                continue;
            }
            let period = word >> 32;
            compute.push((word & 0xffff_ffff) as f64 * 1e-3);
            if period != NO_PERIOD {
                period_sum_ns += period as u128;
                jitter.push((period as f64 - self.period_ns as f64).abs() * 1e-3);
            }
        }
        let rate_hz = if period_sum_ns > 0 {
            jitter.len() as f64 / (period_sum_ns as f64 * 1e-9)
        } else {
            0.0
        };
        LoopStatsSnapshot {
            name: self.name.clone(),
            cycles: self.cycles.load(Ordering::Relaxed),
            overruns: self.overruns.load(Ordering::Relaxed),
            skipped: self.skipped.load(Ordering::Relaxed),
            rate_hz,
            window_samples: compute.len(),
            period_jitter_us: Percentiles::of(&mut jitter),
            compute_us: Percentiles::of(&mut compute),
            lost_samples: lost,
            realtime: self.realtime.load(Ordering::Relaxed),
            memory_locked: self.memory_locked.load(Ordering::Relaxed),
        }
    }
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

/// Makes the calling thread a loop thread: minimal timer slack, SCHED_FIFO at `opts.fifo_priority` if permitted,
/// memory locked if `opts.lock_memory` (and it cannot make allocations fail). Returns (FIFO on, memory locked).
pub fn setup_loop_thread(opts: &LoopOptions) -> (bool, bool) {
    let fifo = os::setup_thread(opts.fifo_priority);
    let locked = opts.lock_memory && os::lock_memory_once();
    (fifo, locked)
}

/// A `SCHED_FIFO` priority for a node process's I/O threads (the DDS participant's threads, the tokio runtime, the
/// DDS writer thread) to set with [`IO_PRIORITY_ENV`]: below the loop threads' [`LoopOptions::default`] 50, above
/// every `SCHED_OTHER` process (the one measured below).
///
/// By default the I/O threads stay `SCHED_OTHER`. FIFO I/O helps a control pair on a machine loaded by *other*
/// work (measured with `launch_scripts/two_hosts.py`, shoulder controller and hardware on two hosts, at 10 % loss
/// each way: `SCHED_OTHER` I/O 27 SAFE cycles in 10 s and a sensor → actuator latency p99 of 2.7 ms, FIFO I/O
/// 1 SAFE cycle and 0.8 ms), but with every control process's I/O threads FIFO on a 2-core machine the
/// `SCHED_OTHER` rest of the graph — a user's rclpy nodes, a recorder, our own test probes — waits behind them
/// (a fresh-clone CI run with FIFO I/O everywhere failed on starved rclpy tests), so it is opt-in.
pub const IO_FIFO_PRIORITY: i32 = 40;

/// Environment variable setting a node process's I/O thread policy: a `SCHED_FIFO` priority 1 ..= 49, or 0 / unset
/// for `SCHED_OTHER` (the default).
pub const IO_PRIORITY_ENV: &str = "CONTINUUM_IO_PRIORITY";

/// The I/O thread priority of this process: [`IO_PRIORITY_ENV`] if set to 1 ..= 49, else `None` (`SCHED_OTHER`).
pub fn io_priority() -> Option<i32> {
    match std::env::var(IO_PRIORITY_ENV) {
        Ok(v) => match v.trim().parse::<i32>() {
            Ok(0) => None,
            Ok(p) if (1..=49).contains(&p) => Some(p),
            _ => {
                eprintln!(
                    "{IO_PRIORITY_ENV} = {v:?} ignored: allowed are 0 (SCHED_OTHER, the default) or a SCHED_FIFO \
                     priority in [1, 49]; the I/O threads stay SCHED_OTHER"
                );
                None
            }
        },
        Err(_) => None,
    }
}

/// While alive, the calling thread runs `SCHED_FIFO` at a priority, so the threads it spawns inherit it (glibc's
/// default `PTHREAD_INHERIT_SCHED`); dropping it gives the calling thread its previous policy back.
pub struct InheritedFifo {
    prio: Option<i32>,
    #[cfg(target_os = "linux")]
    prev: Option<(libc::c_int, libc::sched_param)>,
}

impl InheritedFifo {
    /// `SCHED_FIFO` `prio` (1..=99) for the calling thread if permitted (root or `RLIMIT_RTPRIO`), else nothing.
    pub fn new(prio: Option<i32>) -> InheritedFifo {
        #[cfg(target_os = "linux")]
        {
            let Some(prio) = prio else {
                return InheritedFifo {
                    prio: None,
                    prev: None,
                };
            };
            // SAFETY: plain scheduling syscalls on the calling thread with valid arguments.
            unsafe {
                let mut policy: libc::c_int = 0;
                let mut param = libc::sched_param { sched_priority: 0 };
                if libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) != 0 {
                    return InheritedFifo {
                        prio: None,
                        prev: None,
                    };
                }
                let fifo = libc::sched_param {
                    sched_priority: prio.clamp(1, 99),
                };
                if libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &fifo) == 0 {
                    InheritedFifo {
                        prio: Some(fifo.sched_priority),
                        prev: Some((policy, param)),
                    }
                } else {
                    InheritedFifo {
                        prio: None,
                        prev: None,
                    }
                }
            }
        }
        #[cfg(not(target_os = "linux"))]
        {
            let _ = prio;
            InheritedFifo { prio: None }
        }
    }

    /// The priority granted, `None` if refused or not asked for.
    pub fn priority(&self) -> Option<i32> {
        self.prio
    }
}

impl Drop for InheritedFifo {
    fn drop(&mut self) {
        #[cfg(target_os = "linux")]
        if let Some((policy, param)) = self.prev.take() {
            // SAFETY: restores the calling thread's own earlier policy (valid values read from the kernel).
            unsafe {
                libc::pthread_setschedparam(libc::pthread_self(), policy, &param);
            }
        }
    }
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

/// OS specifics: absolute sleeps, scheduling class, memory locking.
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

    /// Minimal timer slack and, if permitted, SCHED_FIFO for the calling thread. Returns whether FIFO is on.
    #[cfg(target_os = "linux")]
    pub(super) fn setup_thread(fifo_priority: Option<i32>) -> bool {
        // SAFETY: plain syscalls on the calling thread with valid arguments; failures are reported by return value.
        unsafe {
            libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
            match fifo_priority {
                Some(prio) => {
                    let param = libc::sched_param {
                        sched_priority: prio.clamp(1, 99),
                    };
                    libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0
                }
                None => false,
            }
        }
    }

    #[cfg(not(target_os = "linux"))]
    pub(super) fn setup_thread(_fifo_priority: Option<i32>) -> bool {
        false
    }

    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` once per process, only when later allocations cannot fail because of
    /// it (root, or an unlimited RLIMIT_MEMLOCK).
    #[cfg(target_os = "linux")]
    pub(super) fn lock_memory_once() -> bool {
        static LOCKED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *LOCKED.get_or_init(|| {
            // SAFETY: plain syscalls with valid arguments.
            unsafe {
                let mut lim = libc::rlimit {
                    rlim_cur: 0,
                    rlim_max: 0,
                };
                let unlimited = libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) == 0
                    && lim.rlim_cur == libc::RLIM_INFINITY;
                if libc::geteuid() != 0 && !unlimited {
                    return false;
                }
                libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) == 0
            }
        })
    }

    #[cfg(not(target_os = "linux"))]
    pub(super) fn lock_memory_once() -> bool {
        false
    }
}

/// A value with its arrival time and sequence number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped<T> {
    /// The value.
    pub value: T,
    /// When [`Latest::store`] was called.
    pub stamp: Instant,
    /// 1 for the first store, +1 per store: a changed `seq` means a new value.
    pub seq: u64,
}

impl<T> Stamped<T> {
    /// Time since arrival.
    pub fn age(&self, now: Instant) -> Duration {
        now.saturating_duration_since(self.stamp)
    }
}

const FRESH: u8 = 0b100;
const INDEX: u8 = 0b011;

/// The newest value of a stream, handed from writers (subscription callbacks) to one reader (the loop thread).
///
/// A triple buffer: the writer owns one slot, the reader one, and the third is the "back" slot, exchanged with an
/// atomic swap. Each slot is only ever touched by its current owner, so there is no data race for any `T: Copy`,
/// and [`load`](Self::load) is wait-free: it never waits for a writer. Writers serialise among themselves on a
/// mutex the reader never touches. Meant for one reader; a `load` that finds another `load` in progress returns
/// `None` and counts a [`contention`](Self::contention) miss instead of waiting.
pub struct Latest<T: Copy> {
    slots: [UnsafeCell<Option<Stamped<T>>>; 3],
    back: AtomicU8,
    writer: Mutex<u8>,
    reader: UnsafeCell<u8>,
    reading: AtomicBool,
    seq: AtomicU64,
    contention: Counter,
}

// SAFETY: slot access is partitioned by the index protocol documented on the type: the writer slot is accessed only
// under `writer`, the reader slot and `reader` only while holding `reading`, and ownership moves through `back` with
// AcqRel swaps that order the accesses. Values cross threads, hence `T: Send`.
unsafe impl<T: Copy + Send> Sync for Latest<T> {}
// SAFETY: as above; the struct owns its values.
unsafe impl<T: Copy + Send> Send for Latest<T> {}

impl<T: Copy> Default for Latest<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Copy> std::fmt::Debug for Latest<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Latest")
            .field("stores", &self.seq.load(Ordering::Relaxed))
            .field("contention", &self.contention.get())
            .finish_non_exhaustive()
    }
}

impl<T: Copy> Latest<T> {
    /// Empty: `load` returns `None` until the first `store`.
    pub fn new() -> Self {
        Latest {
            slots: [
                UnsafeCell::new(None),
                UnsafeCell::new(None),
                UnsafeCell::new(None),
            ],
            back: AtomicU8::new(1),
            writer: Mutex::new(0),
            reader: UnsafeCell::new(2),
            reading: AtomicBool::new(false),
            seq: AtomicU64::new(0),
            contention: Counter::new(),
        }
    }

    /// Publishes `value`, stamped now. Never blocks the reader; concurrent writers wait for each other briefly.
    pub fn store(&self, value: T) {
        self.store_at(value, Instant::now())
    }

    /// [`store`](Self::store) with a given stamp (under sim time: the sim clock's instant of the message's header
    /// stamp, [`crate::bus::sim_time::SimClock::arrive`]).
    pub fn store_at(&self, value: T, stamp: Instant) {
        let mut w = self.writer.lock().unwrap_or_else(|e| e.into_inner());
        let seq = self.seq.fetch_add(1, Ordering::Relaxed) + 1;
        // SAFETY: slot `*w` is owned by the writer side, and we hold the writer mutex.
        unsafe { *self.slots[*w as usize].get() = Some(Stamped { value, stamp, seq }) };
        let old = self.back.swap(*w | FRESH, Ordering::AcqRel);
        *w = old & INDEX;
    }

    /// The newest stored value (the same one again if nothing new arrived), `None` before the first store.
    /// Wait-free and allocation-free.
    pub fn load(&self) -> Option<Stamped<T>> {
        if self.reading.swap(true, Ordering::Acquire) {
            self.contention.inc();
            return None;
        }
        // SAFETY: `reading` gives exclusive access to `reader` and the reader-owned slot.
        let v = unsafe {
            let r = &mut *self.reader.get();
            if self.back.load(Ordering::Relaxed) & FRESH != 0 {
                let old = self.back.swap(*r, Ordering::AcqRel);
                *r = old & INDEX;
            }
            *self.slots[*r as usize].get()
        };
        self.reading.store(false, Ordering::Release);
        v
    }

    /// Number of stores so far.
    pub fn stores(&self) -> u64 {
        self.seq.load(Ordering::Relaxed)
    }

    /// Loads refused because another load was in progress.
    pub fn contention(&self) -> u64 {
        self.contention.get()
    }
}

/// An event counter shared between threads (dropped inputs, rejected commands, ...). Relaxed atomics.
#[derive(Debug, Default)]
pub struct Counter(AtomicU64);

impl Counter {
    /// Zero.
    pub const fn new() -> Self {
        Counter(AtomicU64::new(0))
    }

    /// Adds one.
    pub fn inc(&self) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }

    /// Adds `n`.
    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }

    /// The count.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }

    /// The count, resetting it to zero.
    pub fn take(&self) -> u64 {
        self.0.swap(0, Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    /// Deterministic pseudo-random samples, as (period, compute) in ns.
    fn samples(n: usize, seed: u64) -> Vec<(u64, u64)> {
        let mut rng = seed;
        (0..n)
            .map(|_| {
                rng = rng
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (900_000 + (rng >> 40) % 200_000, (rng >> 20) % 300_000)
            })
            .collect()
    }

    /// Nearest-rank percentile by counting: the smallest sample with at least ⌈p·n⌉ samples ≤ it.
    fn oracle(xs: &[f64], p: f64) -> f64 {
        let need = (p * xs.len() as f64).ceil() as usize;
        *xs.iter()
            .filter(|&&v| xs.iter().filter(|&&w| w <= v).count() >= need)
            .min_by(|a, b| a.total_cmp(b))
            .unwrap()
    }

    #[test]
    fn snapshot_percentiles_match_direct_computation() {
        let st = LoopStats::new("s", Duration::from_millis(1));
        let xs = samples(3000, 7);
        st.record(None, Duration::from_nanos(1234)); // first cycle: no period
        for &(p, c) in &xs {
            st.record(Some(Duration::from_nanos(p)), Duration::from_nanos(c));
        }
        let s = st.snapshot();
        assert_eq!(s.window_samples, 3001);
        assert_eq!(s.cycles, 3001);
        let jit: Vec<f64> = xs
            .iter()
            .map(|&(p, _)| (p as f64 - 1e6).abs() / 1e3)
            .collect();
        let mut comp: Vec<f64> = xs.iter().map(|&(_, c)| c as f64 / 1e3).collect();
        comp.push(1.234);
        for (got, want) in [
            (s.period_jitter_us.p50, oracle(&jit, 0.5)),
            (s.period_jitter_us.p99, oracle(&jit, 0.99)),
            (s.period_jitter_us.max, oracle(&jit, 1.0)),
            (s.compute_us.p50, oracle(&comp, 0.5)),
            (s.compute_us.p99, oracle(&comp, 0.99)),
            (s.compute_us.max, oracle(&comp, 1.0)),
        ] {
            approx::assert_relative_eq!(got, want, epsilon = 1e-9);
        }
        let mean_period_s = xs.iter().map(|&(p, _)| p as f64).sum::<f64>() / xs.len() as f64 * 1e-9;
        approx::assert_relative_eq!(s.rate_hz, 1.0 / mean_period_s, max_relative = 1e-12);

        // the next snapshot sees only what came after
        let s2 = st.snapshot();
        assert_eq!(s2.window_samples, 0);
        assert_eq!(s2.period_jitter_us, Percentiles::default());
        st.record(
            Some(Duration::from_nanos(1_000_500)),
            Duration::from_nanos(10),
        );
        let s3 = st.snapshot();
        assert_eq!(s3.window_samples, 1);
        approx::assert_relative_eq!(s3.period_jitter_us.max, 0.5, epsilon = 1e-12);
    }

    #[test]
    fn snapshot_window_is_bounded_and_counts_lost() {
        let st = LoopStats::new("s", Duration::from_millis(1));
        let extra = 1000;
        for i in 0..(STATS_CAPACITY + extra) {
            st.record(
                Some(Duration::from_nanos(1_000_000 + i as u64)),
                Duration::ZERO,
            );
        }
        let s = st.snapshot();
        assert_eq!(s.window_samples, STATS_CAPACITY);
        assert_eq!(s.lost_samples, extra as u64);
        // the newest samples were kept: the largest jitter is the last one recorded
        approx::assert_relative_eq!(
            s.period_jitter_us.max,
            (STATS_CAPACITY + extra - 1) as f64 / 1e3
        );
    }

    #[test]
    fn latest_is_never_torn_under_concurrency() {
        #[derive(Clone, Copy)]
        struct Big {
            k: i64,
            neg: [i64; 15],
        }
        let l = Arc::new(Latest::<Big>::new());
        assert!(l.load().is_none());
        const N: i64 = 200_000;
        let w = {
            let l = l.clone();
            std::thread::spawn(move || {
                for k in 1..=N {
                    l.store(Big { k, neg: [-k; 15] });
                }
            })
        };
        let mut last_seq = 0;
        let mut last_k = 0;
        let mut loads = 0u64;
        loop {
            if let Some(s) = l.load() {
                assert!(
                    s.value.neg.iter().all(|&x| x == -s.value.k),
                    "torn read at k = {}",
                    s.value.k
                );
                assert!(
                    s.seq >= last_seq && s.value.k >= last_k,
                    "went back in time"
                );
                assert_eq!(s.seq as i64, s.value.k, "seq counts stores");
                last_seq = s.seq;
                last_k = s.value.k;
                if s.value.k == N {
                    break;
                }
            }
            loads += 1;
        }
        w.join().unwrap();
        assert!(loads > 0);
        assert_eq!(l.stores(), N as u64);
        assert_eq!(
            l.load().unwrap().value.k,
            N,
            "the last value stays available"
        );
        assert_eq!(l.contention(), 0);
    }

    #[test]
    fn latest_with_two_writers() {
        let l = Arc::new(Latest::<(i64, i64)>::new());
        let ws: Vec<_> = (0..2)
            .map(|id| {
                let l = l.clone();
                std::thread::spawn(move || {
                    for k in 0..50_000i64 {
                        let v = k * 2 + id;
                        l.store((v, -v));
                    }
                })
            })
            .collect();
        while ws.iter().any(|w| !w.is_finished()) {
            if let Some(s) = l.load() {
                assert_eq!(s.value.0, -s.value.1);
            }
        }
        for w in ws {
            w.join().unwrap();
        }
        assert_eq!(l.stores(), 100_000);
    }

    #[test]
    fn counter_counts() {
        let c = Counter::new();
        c.inc();
        c.add(4);
        assert_eq!(c.get(), 5);
        assert_eq!(c.take(), 5);
        assert_eq!(c.get(), 0);
    }
}
