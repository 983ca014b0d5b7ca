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

#[cfg(test)]
mod tests {
    use super::super::testing::TestMode;
    use super::*;
    use crate::bus::lifecycle::Transition;
    use crate::bus::msgs::diag_level;

    fn value<'a>(st: &'a DiagnosticStatus, key: &str) -> Option<&'a str> {
        st.values
            .iter()
            .find(|kv| kv.key == key)
            .map(|kv| kv.value.as_str())
    }

    struct Node {
        f: Figures,
        counters: NodeCounters,
        sent: SentCounters,
        goals: Arc<AtomicU64>,
        source: Arc<Mutex<String>>,
        error: Arc<ErrorGauge>,
    }

    fn node(lockstep: bool) -> Node {
        let goals = Arc::new(AtomicU64::new(0));
        let source = Arc::new(Mutex::new(String::new()));
        let error = Arc::new(ErrorGauge::new("rad"));
        let f = Figures {
            stats: Arc::new(LoopStats::new("fake", Duration::from_millis(1))),
            latency: Arc::new(LoopStats::new("latency", Duration::from_millis(1))),
            extra: vec![
                ("goals".into(), DiagValue::U64(goals.clone())),
                ("source".into(), DiagValue::Text(source.clone())),
                ("tracking_error".into(), DiagValue::Error(error.clone())),
            ],
            safe_cycles: Arc::new(AtomicU64::new(0)),
            lockstep: lockstep.then(|| (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)))),
            trigger: "on_state",
            machine: Arc::new(Machine::new(false)),
        };
        Node {
            f,
            counters: NodeCounters::default(),
            sent: SentCounters::default(),
            goals,
            source,
            error,
        }
    }

    /// The status reports what the loop and the node counted — cycles, overruns, fault cycles, the mode of the
    /// latest cycle with its level and message, the lifecycle state, the node's own counters and texts, the
    /// messages sent per topic — under the keys the launcher and the tests read.
    #[test]
    fn the_status_reports_what_the_loop_counted() {
        let n = node(false);
        for _ in 0..5 {
            n.f.stats
                .record(Some(Duration::from_millis(1)), Duration::from_micros(20));
        }
        n.f.stats.record_overrun(0);
        n.f.stats.record_overrun(2);
        n.f.safe_cycles.store(4, Ordering::Relaxed);
        n.counters
            .mode
            .store(TestMode::Fault.code(), Ordering::Relaxed);
        n.goals.store(3, Ordering::Relaxed);
        *n.source.lock().unwrap() = "goal".into();
        n.sent.register("/x").fetch_add(9, Ordering::Relaxed);
        let st =
            n.f.status::<TestMode>("/fake", Role::Controller, &n.counters, &n.sent);
        assert_eq!(st.name, "/fake");
        assert_eq!(value(&st, "cycles"), Some("5"));
        assert_eq!(value(&st, "overruns"), Some("2"));
        assert_eq!(value(&st, "safe_cycles"), Some("4"));
        assert_eq!(value(&st, "mode"), Some("fault"));
        assert_eq!(
            (st.level, st.message.as_str()),
            (diag_level::WARN, "a fault")
        );
        assert_eq!(value(&st, "trigger"), Some("on_state"));
        assert_eq!(value(&st, "lifecycle"), Some("unconfigured"));
        assert_eq!(value(&st, "goals"), Some("3"));
        assert_eq!(value(&st, "source"), Some("goal"));
        assert_eq!(value(&st, "sent:/x"), Some("9"));
        // a controller has no plant figures, a node off lock-step no lock-step figures
        for key in ["plant", "latency_p99_us", "lockstep", "lockstep_steps"] {
            assert_eq!(value(&st, key), None, "{key}");
        }
        // the lifecycle state is read when the status is made
        assert!(n.f.machine.change(
            &Transition {
                id: 0,
                label: "configure".into()
            },
            |_| {}
        ));
        let st =
            n.f.status::<TestMode>("/fake", Role::Controller, &n.counters, &n.sent);
        assert_eq!(value(&st, "lifecycle"), Some("inactive"));
    }

    /// Before its first cycle a node is `starting`.
    #[test]
    fn a_node_that_has_not_cycled_is_starting() {
        let n = node(false);
        n.counters.mode.store(200, Ordering::Relaxed); // no mode has this code
        let st =
            n.f.status::<TestMode>("/fake", Role::Controller, &n.counters, &n.sent);
        assert_eq!(value(&st, "mode"), Some("starting"));
        assert_eq!(st.message, "starting");
    }

    /// The tracking error: the latest value and the largest since the previous status (each status starts a
    /// new window); a non-finite error counts as infinite.
    #[test]
    fn the_tracking_error_reports_the_latest_and_the_windows_largest() {
        let n = node(false);
        for e in [0.1, -0.5, 0.2] {
            n.error.record(e);
        }
        let st =
            n.f.status::<TestMode>("/fake", Role::Controller, &n.counters, &n.sent);
        let num = |st: &DiagnosticStatus, k| value(st, k).unwrap().parse::<f64>().unwrap();
        assert_eq!(num(&st, "tracking_error"), 0.2);
        assert_eq!(num(&st, "tracking_error_max"), 0.5);
        assert_eq!(value(&st, "error_unit"), Some("rad"));
        n.error.record(0.05);
        let st =
            n.f.status::<TestMode>("/fake", Role::Controller, &n.counters, &n.sent);
        assert_eq!(num(&st, "tracking_error_max"), 0.05, "a new window");
        n.error.record(f64::NAN);
        let st =
            n.f.status::<TestMode>("/fake", Role::Controller, &n.counters, &n.sent);
        assert_eq!(num(&st, "tracking_error"), f64::INFINITY);
    }

    /// A plant reports its name and, when commands answered its states in the window, the sensor → actuator
    /// latency of those; a lock-step plant its steps and timeouts.
    #[test]
    fn a_plant_reports_its_latency_and_lock_step_figures() {
        let n = node(true);
        for us in [200, 250, 300] {
            n.f.latency.record(None, Duration::from_micros(us));
        }
        let (steps, timeouts) = n.f.lockstep.clone().unwrap();
        steps.store(42, Ordering::Relaxed);
        timeouts.store(1, Ordering::Relaxed);
        let role = Role::Plant("snake");
        let st = n.f.status::<TestMode>("/hw", role, &n.counters, &n.sent);
        assert_eq!(value(&st, "plant"), Some("snake"));
        assert_eq!(value(&st, "latency_samples"), Some("3"));
        assert_eq!(value(&st, "latency_p50_us"), Some("250.0"));
        assert_eq!(value(&st, "latency_max_us"), Some("300.0"));
        assert_eq!(value(&st, "lockstep"), Some("true"));
        assert_eq!(value(&st, "lockstep_steps"), Some("42"));
        assert_eq!(value(&st, "lockstep_timeouts"), Some("1"));
        // no command answered a state since: no latency figures in this window
        let st = n.f.status::<TestMode>("/hw", role, &n.counters, &n.sent);
        assert_eq!(value(&st, "latency_samples"), None);
        assert_eq!(value(&st, "plant"), Some("snake"));
    }
}
