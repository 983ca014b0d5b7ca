//! Loop statistics written by the loop thread without locking or allocating ([`LoopStats`]) and read once a
//! second by a diagnostics task ([`LoopStats::snapshot`]): cycles, overruns, skipped deadlines, period jitter and
//! compute time percentiles.

use std::sync::atomic::{fence, AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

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

    /// Notes whether the loop thread got SCHED_FIFO and locked memory ([`crate::rt::setup_loop_thread`]).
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
