//! `/diagnostics` (`diagnostic_msgs/DiagnosticArray`) once a second from every node (published by the runner,
//! [`crate::bus::runner`]): loop rate, period jitter and compute time percentiles, overruns, inputs dropped as
//! invalid or undecodable, watchdog trips, current mode, plus node-specific figures.

use crate::bus::msgs::{diag_level, DiagnosticStatus, KeyValue};
use crate::rt::LoopStats;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};

/// Counters every node keeps; written lock-free from the subscription tasks and the loop thread.
#[derive(Default, Debug)]
pub struct NodeCounters {
    /// Input messages dropped as invalid (non-finite, wrong size, unknown names).
    pub inputs_dropped: AtomicU64,
    /// DDS samples that could not be decoded (bad CDR) and were dropped.
    pub inputs_undecodable: AtomicU64,
    /// Transitions into the safe state because an input went stale.
    pub watchdog_trips: AtomicU64,
    /// Wake-ups of the loop so late (the host held the thread) that an input's age was excused once
    /// ([`crate::control::guard::Guard::check_late`]).
    pub stalls_excused: AtomicU64,
    /// Publishes that failed (e.g. send window full: never blocks the loop).
    pub publish_failures: AtomicU64,
    /// Messages published by the loop thread (all topics).
    pub published: AtomicU64,
    /// Current mode code (node-specific meaning, e.g. `ShoulderControllerState.MODE_*`).
    pub mode: AtomicU8,
}

impl NodeCounters {
    /// Count one publish from the loop thread: sent, or failed (never blocks).
    pub fn record_publish(&self, ok: bool) {
        if ok {
            self.published.fetch_add(1, Ordering::Relaxed);
        } else {
            self.publish_failures.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Count one dropped input.
    pub fn drop_input(&self) {
        self.inputs_dropped.fetch_add(1, Ordering::Relaxed);
    }
}

/// Node-specific part of the status: level, one-line message, extra key/values.
pub struct Extra {
    /// `diag_level::*`.
    pub level: u8,
    /// Summary.
    pub message: String,
    /// Mode as text.
    pub mode: String,
    /// More figures.
    pub values: Vec<(String, String)>,
}

fn kv(k: &str, v: impl ToString) -> KeyValue {
    KeyValue {
        key: k.to_string(),
        value: v.to_string(),
    }
}

/// Build the status of one node from its loop statistics, counters and extra figures.
pub fn status(
    name: &str,
    stats: &LoopStats,
    counters: &NodeCounters,
    extra: Extra,
) -> DiagnosticStatus {
    let s = stats.snapshot();
    let mut values = vec![
        kv("rate_hz", format!("{:.1}", s.rate_hz)),
        kv(
            "period_jitter_p50_us",
            format!("{:.1}", s.period_jitter_us.p50),
        ),
        kv(
            "period_jitter_p99_us",
            format!("{:.1}", s.period_jitter_us.p99),
        ),
        kv(
            "period_jitter_max_us",
            format!("{:.1}", s.period_jitter_us.max),
        ),
        kv("compute_p50_us", format!("{:.1}", s.compute_us.p50)),
        kv("compute_p99_us", format!("{:.1}", s.compute_us.p99)),
        kv("compute_max_us", format!("{:.1}", s.compute_us.max)),
        kv("cycles", s.cycles),
        kv("overruns", s.overruns),
        kv(
            "inputs_dropped",
            counters.inputs_dropped.load(Ordering::Relaxed),
        ),
        kv(
            "inputs_undecodable",
            counters.inputs_undecodable.load(Ordering::Relaxed),
        ),
        kv(
            "watchdog_trips",
            counters.watchdog_trips.load(Ordering::Relaxed),
        ),
        kv(
            "stalls_excused",
            counters.stalls_excused.load(Ordering::Relaxed),
        ),
        kv(
            "publish_failures",
            counters.publish_failures.load(Ordering::Relaxed),
        ),
        kv("published", counters.published.load(Ordering::Relaxed)),
        kv("mode", &extra.mode),
    ];
    values.extend(
        extra
            .values
            .into_iter()
            .map(|(k, v)| KeyValue { key: k, value: v }),
    );
    let level = if s.overruns > 0 && extra.level == diag_level::OK {
        diag_level::OK
    } else {
        extra.level
    };
    DiagnosticStatus {
        level,
        name: name.to_string(),
        message: extra.message,
        hardware_id: name.trim_start_matches('/').to_string(),
        values,
    }
}
