//! The live status of `continuum launch`: one line per system (loop rate, tracking error, mode).
//!
//! The launcher joins the DDS domain itself (a [`crate::bus::observer::Observer`]: `ROS_DOMAIN_ID`, the same
//! discovery range as our nodes) with one node, `/continuum_launch` (no rosout), and reads **only
//! `/diagnostics`** (every node, 1 Hz): `rate_hz` and `mode` of each node of the plan, and from each controller
//! its tracking error (`tracking_error_max`: the largest over the last second — shoulder: |θd − θ̂| rad, snake:
//! the leg-length RMS m, rod: |θ(L) − θd| rad) and `safe_cycles` (cycles spent in the safe state since start).
//! It never subscribes a 1 kHz topic: a status line costs the control graph nothing (no node writes a sample to
//! DDS because of it).
//!
//! Its reader is **best effort, keep-last 64**, polled ten times a second: a reliable writer never waits for
//! this reader's acknowledgements, so a slow terminal can never slow a node down.
//!
//! A system is shown when its controller node is in the plan (by launch-file node name: `shoulder_controller`,
//! `continuum_torques`, `boundary_damper`); its *rate* is the controller's `rate_hz`, and `min` is the lowest
//! `rate_hz` over the system's nodes in the plan. A value older than [`STALE`] shows as `-`.
//!
//! Output (see [`super::output`]): on a terminal the block of lines is redrawn in place (ANSI cursor-up and
//! clear); otherwise a plain line per system every `--status-interval` seconds, on stdout:
//! `[status] shoulder rate_hz=1000.0 min_rate_hz=999.9 nodes=2/2 error=2.13e-04 error_unit=rad mode=computed_torque`
//! (`-` for a value not known yet).
//!
//! At shutdown (after every node has exited) the status node stops its spinner and is dropped with its DDS
//! participant, so peers see it leave instead of waiting for its lease to expire.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::file::Plan;
use super::output::{OutputTx, StatusText};
use crate::bus::msgs::DiagnosticArray;
use crate::bus::observer::Observer;

/// A value older than this is shown as unknown.
pub const STALE: Duration = Duration::from_secs(3);

/// How often the readers are polled.
const POLL: Duration = Duration::from_millis(100);

/// What the status knows about a system of ours.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SystemSpec {
    /// System name (`continuum launch <name>`).
    pub name: &'static str,
    /// Launch-file name of its controller node (its `rate_hz` and `mode` are the system's).
    pub controller: &'static str,
    /// Launch-file names of all its nodes.
    pub nodes: &'static [&'static str],
    /// Unit of the error.
    pub error_unit: &'static str,
}

/// The four systems.
pub const SYSTEMS: [SystemSpec; 4] = [
    SystemSpec {
        name: "shoulder",
        controller: "shoulder_controller",
        nodes: &["shoulder_hardware", "shoulder_controller"],
        error_unit: "rad",
    },
    SystemSpec {
        name: "snake",
        controller: "continuum_torques",
        nodes: &["backbone_setpoints", "snake_hardware", "continuum_torques"],
        error_unit: "m",
    },
    SystemSpec {
        name: "rod",
        controller: "boundary_damper",
        nodes: &["rod_hardware", "boundary_damper"],
        error_unit: "rad",
    },
    SystemSpec {
        name: "spatial",
        controller: "spatial_torques",
        nodes: &["spatial_setpoints", "spatial_hardware", "spatial_torques"],
        error_unit: "m",
    },
];

/// The systems of `plan` that get a status line, with the names of their nodes present in the plan.
pub fn systems_in(plan: &Plan) -> Vec<(SystemSpec, Vec<String>)> {
    let names: Vec<&str> = plan.node_names();
    SYSTEMS
        .iter()
        .filter(|s| names.contains(&s.controller))
        .map(|s| {
            let present = s
                .nodes
                .iter()
                .filter(|n| names.contains(n))
                .map(|n| n.to_string())
                .collect();
            (*s, present)
        })
        .collect()
}

/// The latest `/diagnostics` of one node.
#[derive(Debug, Clone)]
pub struct NodeReport {
    /// `rate_hz`.
    pub rate_hz: Option<f64>,
    /// `mode`.
    pub mode: Option<String>,
    /// `tracking_error_max` (controllers): the largest tracking error since the previous report.
    pub error: Option<f64>,
    /// `safe_cycles`: cycles in the safe state since start.
    pub safe_cycles: Option<u64>,
    /// `latency_p99_us` (plants): sensor → actuator latency, p99 over the last second, µs.
    pub latency_p99_us: Option<f64>,
    /// When it arrived.
    pub at: Instant,
}

/// Everything the monitor has received, by launch-file node name.
#[derive(Debug, Default, Clone)]
pub struct Board {
    /// Node name (last segment of the diagnostic status name) → report.
    pub nodes: HashMap<String, NodeReport>,
}

impl Board {
    /// Record a `/diagnostics` message.
    pub fn diagnostics(&mut self, msg: &DiagnosticArray, at: Instant) {
        for st in &msg.status {
            let name = st.name.rsplit('/').next().unwrap_or(&st.name).to_string();
            let get = |k: &str| {
                st.values
                    .iter()
                    .find(|v| v.key == k)
                    .map(|v| v.value.clone())
            };
            self.nodes.insert(
                name,
                NodeReport {
                    rate_hz: get("rate_hz").and_then(|v| v.parse().ok()),
                    mode: get("mode"),
                    error: get("tracking_error_max").and_then(|v| v.parse().ok()),
                    safe_cycles: get("safe_cycles").and_then(|v| v.parse().ok()),
                    latency_p99_us: get("latency_p99_us").and_then(|v| v.parse().ok()),
                    at,
                },
            );
        }
    }
}

/// One system's figures at `now`, `None` where unknown or stale.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// System name.
    pub system: &'static str,
    /// The controller's loop rate, Hz.
    pub rate_hz: Option<f64>,
    /// The lowest loop rate over the system's nodes that reported, Hz.
    pub min_rate_hz: Option<f64>,
    /// Nodes of the system with a fresh report / nodes in the plan.
    pub nodes_up: (usize, usize),
    /// Tracking error: the controller's largest over its last report.
    pub error: Option<f64>,
    /// Unit of `error`.
    pub error_unit: &'static str,
    /// Mode: the controller's `/diagnostics` `mode`.
    pub mode: Option<String>,
    /// The controller's cycles in the safe state since start.
    pub safe_cycles: Option<u64>,
    /// Sensor → actuator latency p99 at the system's hardware (from a state's stamp to the command computed from
    /// it arriving there), µs.
    pub latency_p99_us: Option<f64>,
}

/// The figures of `system` (with `nodes` in the plan) on `board` at `now`.
pub fn line(system: &SystemSpec, nodes: &[String], board: &Board, now: Instant) -> Line {
    let fresh = |at: Instant| now.saturating_duration_since(at) <= STALE;
    let reports: Vec<&NodeReport> = nodes
        .iter()
        .filter_map(|n| board.nodes.get(n))
        .filter(|r| fresh(r.at))
        .collect();
    let controller = board.nodes.get(system.controller).filter(|r| fresh(r.at));
    Line {
        system: system.name,
        rate_hz: controller.and_then(|c| c.rate_hz),
        min_rate_hz: reports
            .iter()
            .filter_map(|r| r.rate_hz)
            .min_by(|a, b| a.total_cmp(b)),
        nodes_up: (reports.len(), nodes.len()),
        error: controller.and_then(|c| c.error),
        error_unit: system.error_unit,
        mode: controller.and_then(|c| c.mode.clone()),
        safe_cycles: controller.and_then(|c| c.safe_cycles),
        latency_p99_us: reports.iter().find_map(|r| r.latency_p99_us),
    }
}

fn opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map(f).unwrap_or_else(|| "-".into())
}

impl Line {
    /// The plain form (without the `[status] ` prefix): `key=value` fields, `-` when unknown.
    pub fn plain(&self) -> String {
        format!(
            "{} rate_hz={} min_rate_hz={} nodes={}/{} error={} error_unit={} mode={} safe_cycles={} \
             latency_p99_us={}",
            self.system,
            opt(self.rate_hz, |r| format!("{r:.1}")),
            opt(self.min_rate_hz, |r| format!("{r:.1}")),
            self.nodes_up.0,
            self.nodes_up.1,
            opt(self.error, |e| format!("{e:.3e}")),
            self.error_unit,
            self.mode.as_deref().unwrap_or("-"),
            self.safe_cycles
                .map(|c| c.to_string())
                .unwrap_or_else(|| "-".into()),
            opt(self.latency_p99_us, |l| format!("{l:.0}")),
        )
    }

    /// The terminal form: aligned columns.
    pub fn pretty(&self) -> String {
        format!(
            "{:<9} {:>8} Hz  min {:>8} Hz ({}/{} nodes)  error {:>10} {:<3}  latency p99 {:>5} µs  mode {} ({} \
             safe cycles)",
            self.system,
            opt(self.rate_hz, |r| format!("{r:.1}")),
            opt(self.min_rate_hz, |r| format!("{r:.1}")),
            self.nodes_up.0,
            self.nodes_up.1,
            opt(self.error, |e| format!("{e:.3e}")),
            self.error_unit,
            opt(self.latency_p99_us, |l| format!("{l:.0}")),
            self.mode.as_deref().unwrap_or("-"),
            self.safe_cycles
                .map(|c| c.to_string())
                .unwrap_or_else(|| "-".into()),
        )
    }
}

/// The running status monitor (its own thread, DDS participant and tokio runtime).
pub struct Monitor {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Monitor {
    /// Start the monitor for the systems of `plan`; `None` when the plan has none of ours.
    ///
    /// A report every `interval` goes to `out` (terminal redraws: see [`super::output`]).
    pub fn start(plan: &Plan, out: OutputTx, interval: Duration) -> Option<Monitor> {
        let systems = systems_in(plan);
        if systems.is_empty() {
            return None;
        }
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let o = out.clone();
        let thread = std::thread::Builder::new()
            .name("continuum-status".into())
            .spawn(move || {
                if let Err(e) = run(&systems, &o, interval, &s) {
                    o.notice(None, format!("status: {e:#} (no live status)"));
                }
            });
        match thread {
            Ok(t) => Some(Monitor {
                stop,
                thread: Some(t),
            }),
            Err(e) => {
                out.notice(None, format!("status: cannot start its thread: {e}"));
                None
            }
        }
    }

    /// Leave the domain and stop the thread (waits at most 3 s for the participant to go).
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let deadline = Instant::now() + Duration::from_secs(3);
            while !t.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
    }
}

fn run(
    systems: &[(SystemSpec, Vec<String>)],
    out: &OutputTx,
    interval: Duration,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let mut obs = Observer::join("continuum_launch")?;
    let diag = obs.reader::<DiagnosticArray>("/diagnostics", 64)?;
    let mut board = Board::default();
    let mut next = Instant::now() + interval;
    obs.block_on(async {
        let mut tick = tokio::time::interval(POLL);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        while !stop.load(Ordering::SeqCst) {
            tick.tick().await;
            let now = Instant::now();
            while let Ok(Some((m, _))) = diag.take() {
                board.diagnostics(&m, now);
            }
            if now >= next {
                next = now + interval;
                let lines = systems
                    .iter()
                    .map(|(s, nodes)| {
                        let l = line(s, nodes, &board, now);
                        StatusText {
                            pretty: l.pretty(),
                            plain: l.plain(),
                        }
                    })
                    .collect();
                out.status(lines);
            }
        }
    });

    // Leave the domain: the reader first, then the node and the participant.
    drop(diag);
    obs.leave();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::msgs::{DiagnosticStatus, Header, KeyValue};

    fn diag(name: &str, rate: &str, mode: &str) -> DiagnosticArray {
        diag_with(name, rate, mode, &[])
    }

    fn diag_with(name: &str, rate: &str, mode: &str, more: &[(&str, &str)]) -> DiagnosticArray {
        DiagnosticArray {
            header: Header::default(),
            status: vec![DiagnosticStatus {
                level: 0,
                name: name.into(),
                message: String::new(),
                hardware_id: String::new(),
                values: vec![
                    KeyValue {
                        key: "rate_hz".into(),
                        value: rate.into(),
                    },
                    KeyValue {
                        key: "mode".into(),
                        value: mode.into(),
                    },
                ]
                .into_iter()
                .chain(more.iter().map(|(k, v)| KeyValue {
                    key: k.to_string(),
                    value: v.to_string(),
                }))
                .collect(),
            }],
        }
    }

    #[test]
    fn line_takes_controller_rate_min_over_nodes_and_drops_stale_values() {
        let t0 = Instant::now();
        let mut b = Board::default();
        let sys = SYSTEMS[0];
        let nodes: Vec<String> = sys.nodes.iter().map(|s| s.to_string()).collect();
        b.diagnostics(
            &diag_with(
                "/shoulder_controller",
                "1000.2",
                "computed_torque",
                &[("tracking_error_max", "2.5e-4"), ("safe_cycles", "3")],
            ),
            t0,
        );
        b.diagnostics(&diag("/arm/shoulder_hardware", "998.5", "running"), t0);
        let l = line(&sys, &nodes, &b, t0 + Duration::from_secs(1));
        assert_eq!(l.rate_hz, Some(1000.2));
        assert_eq!(l.min_rate_hz, Some(998.5));
        assert_eq!(l.nodes_up, (2, 2));
        assert_eq!(l.mode.as_deref(), Some("computed_torque"));
        assert_eq!(
            l.plain(),
            "shoulder rate_hz=1000.2 min_rate_hz=998.5 nodes=2/2 error=2.500e-4 error_unit=rad \
             mode=computed_torque safe_cycles=3 latency_p99_us=-"
        );
        // Four seconds later nothing is fresh.
        let l = line(&sys, &nodes, &b, t0 + Duration::from_secs(4));
        assert_eq!(
            l.plain(),
            "shoulder rate_hz=- min_rate_hz=- nodes=0/2 error=- error_unit=rad mode=- safe_cycles=- \
             latency_p99_us=-"
        );
    }
}
