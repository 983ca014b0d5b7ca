//! What a node's `/diagnostics` status is made of: the loop statistics and counters every node has
//! ([`crate::bus::diagnostics::status`]), and the runner's standard figures — trigger, lifecycle state, safe
//! cycles, a plant's sensor → actuator latency, lock-step steps and timeouts, the node's own counters, texts and
//! tracking error ([`ErrorGauge`]), the messages sent per topic — published once a second.

use super::mode::Mode;
use super::std_params::Role;
use crate::bus::diagnostics::{self, NodeCounters};
use crate::bus::lifecycle::Machine;
use crate::bus::msgs::{diag_level, DiagnosticArray, DiagnosticStatus, Header, KeyValue};
use crate::bus::node::{NodeCore, SentCounters};
use crate::config::NamedEnum;
use crate::rt::LoopStats;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// One value of a node's own `/diagnostics` figures, registered at build time and set by the loop.
#[derive(Clone)]
pub(super) enum DiagValue {
    U64(Arc<AtomicU64>),
    Text(Arc<Mutex<String>>),
    Error(Arc<ErrorGauge>),
}

/// A tracking error seen by the launcher's status line: the latest value and the largest since the last
/// `/diagnostics` report (`tracking_error`, `tracking_error_max`, `error_unit`).
#[derive(Debug, Default)]
pub struct ErrorGauge {
    last: AtomicU64,
    max: AtomicU64,
    unit: &'static str,
}

impl ErrorGauge {
    /// A gauge of errors in `unit`.
    pub(super) fn new(unit: &'static str) -> Self {
        ErrorGauge {
            unit,
            ..Default::default()
        }
    }

    /// Records this cycle's error (non-negative; non-finite counts as infinite).
    pub fn record(&self, e: f64) {
        let e = if e.is_finite() {
            e.abs()
        } else {
            f64::INFINITY
        };
        self.last.store(e.to_bits(), Ordering::Relaxed);
        let _ = self
            .max
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |m| {
                (e > f64::from_bits(m)).then_some(e.to_bits())
            });
    }
    /// The latest error and the largest since the previous call (which starts a new window).
    fn take(&self) -> (f64, f64) {
        (
            f64::from_bits(self.last.load(Ordering::Relaxed)),
            f64::from_bits(self.max.swap(0, Ordering::Relaxed)),
        )
    }
}

/// What a node's `/diagnostics` status is made of (besides its core's counters).
pub(super) struct Figures {
    /// The loop's statistics.
    pub(super) stats: Arc<LoopStats>,
    /// A plant's sensor → actuator latency samples.
    pub(super) latency: Arc<LoopStats>,
    /// The node's own figures, in registration order.
    pub(super) extra: Vec<(String, DiagValue)>,
    /// Cycles in a fault mode ([`Mode::is_fault`]).
    pub(super) safe_cycles: Arc<AtomicU64>,
    /// A lock-step plant's (steps, timeouts).
    pub(super) lockstep: Option<(Arc<AtomicU64>, Arc<AtomicU64>)>,
    /// What clocks the loop (`timer`, `on_state`, `sim_time`, `lockstep`).
    pub(super) trigger: &'static str,
    /// The node's lifecycle state machine.
    pub(super) machine: Arc<Machine>,
}

fn kv(k: &str, v: String) -> KeyValue {
    KeyValue {
        key: k.to_string(),
        value: v,
    }
}

impl Figures {
    /// The status of node `name` (of `role`, its modes `M`) now: takes the loop statistics' window since the
    /// previous status and starts a new window of every tracking error's maximum.
    pub(super) fn status<M: Mode>(
        &self,
        name: &str,
        role: Role,
        counters: &NodeCounters,
        sent: &SentCounters,
    ) -> DiagnosticStatus {
        let mode = M::from_code(counters.mode.load(Ordering::Relaxed));
        let mut st = diagnostics::status(
            name,
            &self.stats,
            counters,
            diagnostics::Extra {
                level: mode.map(Mode::level).unwrap_or(diag_level::OK),
                message: mode.map(Mode::message).unwrap_or("starting").to_string(),
                mode: mode.map(NamedEnum::name).unwrap_or("starting").to_string(),
                values: vec![],
            },
        );
        st.values.push(kv("trigger", self.trigger.to_string()));
        st.values.push(kv(
            "lifecycle",
            crate::bus::lifecycle::state_label(self.machine.current()).to_string(),
        ));
        st.values.push(kv(
            "safe_cycles",
            self.safe_cycles.load(Ordering::Relaxed).to_string(),
        ));
        if let Role::Plant(p) = role {
            st.values.push(kv("plant", p.to_string()));
            let l = self.latency.snapshot();
            if l.window_samples > 0 {
                // sensor → actuator: from a state's stamp to the command computed from it arriving here
                st.values
                    .push(kv("latency_p50_us", format!("{:.1}", l.compute_us.p50)));
                st.values
                    .push(kv("latency_p99_us", format!("{:.1}", l.compute_us.p99)));
                st.values
                    .push(kv("latency_max_us", format!("{:.1}", l.compute_us.max)));
                st.values
                    .push(kv("latency_samples", l.window_samples.to_string()));
            }
        }
        if let Some((steps, timeouts)) = &self.lockstep {
            st.values.push(kv("lockstep", "true".into()));
            st.values.push(kv(
                "lockstep_steps",
                steps.load(Ordering::Relaxed).to_string(),
            ));
            st.values.push(kv(
                "lockstep_timeouts",
                timeouts.load(Ordering::Relaxed).to_string(),
            ));
        }
        for (k, v) in &self.extra {
            match v {
                DiagValue::U64(c) => st.values.push(kv(k, c.load(Ordering::Relaxed).to_string())),
                DiagValue::Text(t) => st
                    .values
                    .push(kv(k, t.lock().map(|s| s.clone()).unwrap_or_default())),
                DiagValue::Error(g) => {
                    let (last, max) = g.take();
                    st.values.push(kv("tracking_error", format!("{last:.6e}")));
                    st.values
                        .push(kv("tracking_error_max", format!("{max:.6e}")));
                    st.values.push(kv("error_unit", g.unit.to_string()));
                }
            }
        }
        st.values
            .extend(sent.snapshot().into_iter().map(|(t, c)| KeyValue {
                key: format!("sent:{t}"),
                value: c.to_string(),
            }));
        st
    }
}

/// Publishes the status of `core`'s node (of `role`, its modes `M`) on `/diagnostics` once a second (a task on the
/// process's runtime) until the node stops.
pub(super) fn spawn_diagnostics<M: Mode>(
    core: &mut NodeCore,
    role: Role,
    f: Figures,
) -> anyhow::Result<()> {
    let publisher = core.publisher::<DiagnosticArray>("/diagnostics")?;
    let name = core.name().to_string();
    let stop = core.stop_flag().clone();
    let counters = core.counters.clone();
    let sent = core.sent.clone();
    core.rt().spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_secs(1));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        tick.tick().await;
        loop {
            tick.tick().await;
            // (checked after the wait: a node that stopped meanwhile publishes nothing more, so its exit report
            // of sent counts is final)
            if stop.load(Ordering::Acquire) {
                break;
            }
            let st = f.status::<M>(&name, role, &counters, &sent);
            publisher.publish(&DiagnosticArray {
                header: Header::now(""),
                status: vec![st],
            });
        }
    });
    Ok(())
}
