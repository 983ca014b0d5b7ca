//! `continuum launch --lifecycle manual|ordered`: our nodes as managed (lifecycle) nodes
//! ([`crate::bus::lifecycle`]).
//!
//! - `auto` (default): nothing changes; nodes come up active (`autostart` true in their parameter files).
//! - `manual`: every node of ours gets `-p autostart:=false`: it comes up **unconfigured** (a controller writes
//!   its safe command, a plant is braked, a source is silent) and waits for `ros2 lifecycle set` or a user's
//!   lifecycle manager.
//! - `ordered`: as `manual`, and the launcher is the lifecycle manager ([`Manager`]): it configures every node,
//!   activates the **hardware** first, then — once every plant is active — the **controllers**, then the
//!   **setpoint sources**; a node that comes back unconfigured (the supervisor restarted it) is brought up again
//!   the same way. On Ctrl-C it takes the graph down in reverse before any process is signalled: deactivate the
//!   sources, the controllers (their safe command), the hardware (its brake), then shut them down in the same
//!   order; only then does the usual SIGINT wave stop the processes. A second signal skips the takedown.
//!
//! Nodes of ours are recognised by executable (plain nodes and the `--node EXE` sections of a container); their
//! ROS names come from `-r __node:=` / `-r __ns:=` in their arguments (else the launch-file name).

use super::file::{NodePlan, Plan};
use super::output::OutputTx;
use crate::bus::lifecycle::{
    state_label, ChangeStateRequest, ChangeStateResponse, EmptyRequest, GetStateResponse,
    Transition,
};
use crate::bus::msgs::lifecycle_state as state;
use crate::bus::observer::Observer;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// How `continuum launch` treats the lifecycle of our nodes (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LifecycleMode {
    /// Nodes come up active (their `autostart`).
    Auto,
    /// Nodes come up unconfigured; someone else moves them.
    Manual,
    /// The launcher brings them up in order (hardware, controllers, sources) and takes them down in reverse.
    Ordered,
}

/// The node executables of ours that run on the node runner (and so have `autostart` and lifecycle services),
/// with their bring-up rank: 0 hardware, 1 controllers, 2 setpoint sources.
pub const RUNNER_EXECUTABLES: [(&str, u8); 7] = [
    ("fake_hardware", 0),
    ("shoulder_controller", 1),
    ("boundary_damper", 1),
    ("continuum_torques", 1),
    ("spatial_torques", 1),
    ("backbone_setpoints", 2),
    ("spatial_setpoints", 2),
];

fn rank_of(executable: &str) -> Option<u8> {
    let base = executable.rsplit('/').next().unwrap_or(executable);
    RUNNER_EXECUTABLES
        .iter()
        .find(|(e, _)| *e == base)
        .map(|(_, r)| *r)
}

/// A managed node of a plan.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Managed {
    /// Fully qualified ROS node name (`/shoulder_controller`).
    pub fqn: String,
    /// 0 hardware, 1 controller, 2 setpoint source.
    pub rank: u8,
    /// The system it belongs to (namespace and system of [`super::status::SYSTEMS`], else the namespace): ranks
    /// are ordered within a group — a controller waits for its own hardware, not for another system's.
    pub group: String,
}

/// The (executable, args) sections of a process: one for a plain node, one per `--node EXE` of a container.
fn sections(n: &NodePlan) -> Vec<(String, Vec<String>)> {
    if n.hosts.is_empty() {
        return vec![(n.executable.clone(), n.args.clone())];
    }
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    let mut it = n.args.iter();
    while let Some(a) = it.next() {
        if a == "--node" {
            if let Some(exe) = it.next() {
                out.push((exe.clone(), Vec::new()));
            }
        } else if let Some(last) = out.last_mut() {
            last.1.push(a.clone());
        }
    }
    out
}

/// The value of remap `key:=` (`__node`, `__ns`) in `args`, if any.
fn remap<'a>(args: &'a [String], key: &str) -> Option<&'a str> {
    args.windows(2)
        .filter(|w| w[0] == "-r" || w[0] == "--remap")
        .filter_map(|w| w[1].strip_prefix(key)?.strip_prefix(":="))
        .next_back()
}

/// Our managed nodes of `plan`, in launch order.
pub fn managed_nodes(plan: &Plan) -> Vec<Managed> {
    let mut v = Vec::new();
    for n in &plan.nodes {
        let names: Vec<&str> = if n.hosts.is_empty() {
            vec![n.name.as_str()]
        } else {
            n.hosts.iter().map(String::as_str).collect()
        };
        for (k, (exe, args)) in sections(n).iter().enumerate() {
            let Some(rank) = rank_of(exe) else { continue };
            // a node not renamed has its executable's name (every runner node's default `NAME`)
            let base = exe.rsplit('/').next().unwrap_or(exe);
            let name = remap(args, "__node").unwrap_or(base);
            let ns = remap(args, "__ns").unwrap_or("/").trim_end_matches('/');
            let launch_name = names.get(k).copied().unwrap_or(&n.name);
            let group = super::status::SYSTEMS
                .iter()
                .find(|s| s.nodes.contains(&launch_name) || s.nodes.contains(&name))
                .map_or_else(|| format!("{ns}/"), |s| format!("{ns}/:{}", s.name));
            v.push(Managed {
                fqn: format!("{ns}/{name}"),
                rank,
                group,
            });
        }
    }
    v
}

/// Appends `-p autostart:=false` to the ROS arguments of every node of ours in `plan`.
pub fn disable_autostart(plan: &mut Plan) {
    fn add(args: &mut Vec<String>) {
        let in_ros_args = args
            .iter()
            .rposition(|a| a == "--ros-args")
            .is_some_and(|i| !args[i..].iter().any(|a| a == "--"));
        if !in_ros_args {
            args.push("--ros-args".into());
        }
        args.push("-p".into());
        args.push("autostart:=false".into());
    }
    for n in &mut plan.nodes {
        if n.hosts.is_empty() {
            if rank_of(&n.executable).is_some() {
                add(&mut n.args);
            }
            continue;
        }
        let mut args = Vec::new();
        for (exe, mut a) in sections(n) {
            if rank_of(&exe).is_some() {
                add(&mut a);
            }
            args.push("--node".to_string());
            args.push(exe);
            args.extend(a);
        }
        n.args = args;
    }
}

/// One service call attempt's timeout.
const CALL_TIMEOUT: Duration = Duration::from_secs(1);
/// Between two looks at the graph when nothing is left to do.
const IDLE: Duration = Duration::from_millis(500);

type ChangeClient = ros2_client::Client<ChangeStateRequest, ChangeStateResponse>;
type StateClient = ros2_client::Client<EmptyRequest, GetStateResponse>;

/// The launcher's lifecycle manager (`--lifecycle ordered`), on its own thread and DDS participant.
pub struct Manager {
    stop: Arc<AtomicBool>,
    takedown: tokio::sync::mpsc::UnboundedSender<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Manager {
    /// Starts managing `nodes` (bring-up in rank order, then keeping them active); reports go to `out`.
    pub fn start(nodes: Vec<Managed>, out: OutputTx) -> anyhow::Result<Manager> {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
        let s = stop.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("continuum-lifecycle".into())
            .spawn(move || {
                if let Err(e) = run(nodes, &out, &s, rx, &ready_tx) {
                    let _ = ready_tx.send(Err(format!("{e:#}")));
                    out.notice(None, format!("lifecycle: {e:#}"));
                }
            })?;
        // without a manager every node would stay unconfigured: that is a failed launch, not a quiet one
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => anyhow::bail!("the lifecycle manager cannot join the domain: {e}"),
            Err(_) => anyhow::bail!("the lifecycle manager stopped at start-up"),
        }
        Ok(Manager {
            stop,
            takedown: tx,
            thread: Some(thread),
        })
    }

    /// What the supervisor runs on the first signal: asks for the ordered takedown; the receiver resolves when
    /// it is done (or the manager is gone).
    pub fn takedown_handle(&self) -> super::supervise::BeforeStop {
        let sender = self.takedown.clone();
        Box::new(move || {
            let (tx, rx) = tokio::sync::oneshot::channel();
            let _ = sender.send(tx);
            rx
        })
    }

    /// Leaves the domain (waits at most 3 s).
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let deadline = std::time::Instant::now() + Duration::from_secs(3);
            while !t.is_finished() && std::time::Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
    }
}

struct Peer {
    m: Managed,
    change: ChangeClient,
    get: StateClient,
    /// Last state seen (`None`: not answering).
    seen: Option<u8>,
    /// The manager brings this node up: from the start and whenever it comes back unconfigured (restarted); not
    /// after someone else deactivated it (then it is left inactive until it is activated again or restarts).
    ours: bool,
}

async fn get_state(p: &Peer) -> Option<u8> {
    match tokio::time::timeout(
        CALL_TIMEOUT,
        p.get.async_call_service(EmptyRequest::default()),
    )
    .await
    {
        Ok(Ok(r)) => Some(r.current_state.id),
        _ => None,
    }
}

async fn change(p: &Peer, label: &str) -> bool {
    let req = ChangeStateRequest {
        transition: Transition {
            id: 0,
            label: label.into(),
        },
    };
    matches!(
        tokio::time::timeout(CALL_TIMEOUT, p.change.async_call_service(req)).await,
        Ok(Ok(ChangeStateResponse { success: true }))
    )
}

fn run(
    nodes: Vec<Managed>,
    out: &OutputTx,
    stop: &AtomicBool,
    mut takedown: tokio::sync::mpsc::UnboundedReceiver<tokio::sync::oneshot::Sender<()>>,
    ready: &std::sync::mpsc::Sender<Result<(), String>>,
) -> anyhow::Result<()> {
    use futures::future::join_all;
    let mut obs = Observer::join("continuum_lifecycle")?;
    let mut peers = Vec::new();
    for m in nodes {
        let change = obs.client(
            &format!("{}/change_state", m.fqn),
            "lifecycle_msgs",
            "ChangeState",
        )?;
        let get = obs.client(
            &format!("{}/get_state", m.fqn),
            "lifecycle_msgs",
            "GetState",
        )?;
        peers.push(Peer {
            m,
            change,
            get,
            seen: None,
            ours: true,
        });
    }
    let _ = ready.send(Ok(()));
    let report =
        |p: &Peer, s: u8| out.notice(None, format!("lifecycle: {} {}", p.m.fqn, state_label(s)));
    obs.block_on(async {
        loop {
            if stop.load(Ordering::SeqCst) {
                return;
            }
            // look at every node, report what changed
            let states = join_all(peers.iter().map(get_state)).await;
            for (p, s) in peers.iter_mut().zip(states) {
                let Some(s) = s else {
                    p.seen = None;
                    continue;
                };
                if p.seen == Some(s) {
                    continue;
                }
                if p.seen == Some(state::ACTIVE) && s == state::INACTIVE {
                    // deactivated by someone else: respected
                    p.ours = false;
                    out.notice(
                        None,
                        format!("lifecycle: {} inactive (deactivated outside the launcher: left so)", p.m.fqn),
                    );
                } else {
                    if s == state::UNCONFIGURED {
                        p.ours = true; // a new start (the supervisor restarted it): bring it up again
                    }
                    report(p, s);
                }
                p.seen = Some(s);
            }
            let mut acted = false;
            // a group's higher ranks run only while its lower ranks are active: a controller whose hardware is
            // not active (restarted: unconfigured; deactivated) is deactivated, to be activated again after it
            let mut down = Vec::new();
            for (i, p) in peers.iter().enumerate() {
                let below_down = peers.iter().any(|q| {
                    q.m.group == p.m.group
                        && q.m.rank < p.m.rank
                        && q.seen.is_some_and(|s| s != state::ACTIVE)
                });
                if below_down && p.seen == Some(state::ACTIVE) {
                    down.push(i);
                }
            }
            let done = join_all(down.iter().map(|&i| change(&peers[i], "deactivate"))).await;
            for (&i, ok) in down.iter().zip(done) {
                if ok {
                    peers[i].seen = Some(state::INACTIVE);
                    peers[i].ours = true;
                    out.notice(
                        None,
                        format!(
                            "lifecycle: {} inactive (what it depends on in its system is not active)",
                            peers[i].m.fqn
                        ),
                    );
                    acted = true;
                }
            }
            // configure what is unconfigured; activate rank by rank, a node once every lower rank of its group is
            // active (a node's new state is reported in the order the calls succeeded: one thread, one channel)
            for rank in [None, Some(0u8), Some(1), Some(2)] {
                let (from, label, goal) = match rank {
                    None => (state::UNCONFIGURED, "configure", state::INACTIVE),
                    Some(_) => (state::INACTIVE, "activate", state::ACTIVE),
                };
                let todo: Vec<usize> = (0..peers.len())
                    .filter(|&i| {
                        let p = &peers[i];
                        p.ours
                            && p.seen == Some(from)
                            && rank.is_none_or(|r| p.m.rank == r)
                            && peers.iter().all(|q| {
                                rank.is_none()
                                    || q.m.group != p.m.group
                                    || q.m.rank >= p.m.rank
                                    || q.seen == Some(state::ACTIVE)
                            })
                    })
                    .collect();
                let done = join_all(todo.iter().map(|&i| change(&peers[i], label))).await;
                for (&i, ok) in todo.iter().zip(done) {
                    if ok {
                        peers[i].seen = Some(goal);
                        report(&peers[i], goal);
                        acted = true;
                    }
                }
            }
            let wait = if acted {
                Duration::from_millis(20)
            } else {
                IDLE
            };
            tokio::select! {
                Some(done) = takedown.recv() => {
                    take_down(&peers, out).await;
                    let _ = done.send(());
                    // stay in the graph (quietly) until the launcher stops us
                    while !stop.load(Ordering::SeqCst) {
                        tokio::time::sleep(Duration::from_millis(50)).await;
                    }
                    return;
                }
                () = tokio::time::sleep(wait) => {}
            }
        }
    });
    drop(peers);
    obs.leave();
    Ok(())
}

/// Deactivate, then shut down, sources → controllers → hardware; each call tried at most twice.
async fn take_down(peers: &[Peer], out: &OutputTx) {
    use futures::future::join_all;
    out.notice(
        None,
        "lifecycle: taking the graph down (sources, controllers, hardware)".into(),
    );
    for label in ["deactivate", "shutdown"] {
        for rank in (0..=2u8).rev() {
            let group = peers.iter().filter(|p| p.m.rank == rank);
            let results = join_all(group.map(|p| async move {
                for _ in 0..2 {
                    if change(p, label).await {
                        return (p, true);
                    }
                    // refused: already past it (e.g. not active: nothing to deactivate)
                    if let Some(s) = get_state(p).await {
                        if label == "deactivate" && s != state::ACTIVE {
                            return (p, true);
                        }
                        if label == "shutdown" && s == state::FINALIZED {
                            return (p, true);
                        }
                    }
                }
                (p, false)
            }))
            .await;
            for (p, ok) in results {
                if !ok {
                    out.notice(
                        None,
                        format!("lifecycle: {} did not {label} (not answering)", p.m.fqn),
                    );
                }
            }
        }
    }
    let names = |r: u8| {
        peers
            .iter()
            .filter(|p| p.m.rank == r)
            .map(|p| p.m.fqn.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    out.notice(
        None,
        format!(
            "lifecycle: finalized in order: sources [{}], controllers [{}], hardware [{}]",
            names(2),
            names(1),
            names(0)
        ),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan_of(file: &str) -> Plan {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
        let args = crate::cli::LaunchArgs {
            system: file.into(),
            log_dir: None,
            dry_run: true,
            config_dir: Some(dir),
            record: None,
            record_topics: None,
            recorder: "recorder".into(),
            foxglove: None,
            no_status: true,
            status_interval: None,
            lifecycle: LifecycleMode::Auto,
        };
        super::super::load_plan(&args, None).expect("plan")
    }

    #[test]
    fn the_managed_nodes_of_the_launch_files_and_their_ranks() {
        let all = managed_nodes(&plan_of("all"));
        assert_eq!(all.len(), 10);
        let rank = |n: &str| all.iter().find(|m| m.fqn == n).map(|m| m.rank);
        assert_eq!(rank("/shoulder_hardware"), Some(0));
        assert_eq!(rank("/spatial_hardware"), Some(0));
        assert_eq!(rank("/shoulder_controller"), Some(1));
        assert_eq!(rank("/boundary_damper"), Some(1));
        assert_eq!(rank("/backbone_setpoints"), Some(2));
        // the same names as the plain launch file of one system
        let s: Vec<(String, u8)> = managed_nodes(&plan_of("shoulder"))
            .into_iter()
            .map(|m| (m.fqn, m.rank))
            .collect();
        assert_eq!(
            s,
            [
                ("/shoulder_hardware".to_string(), 0),
                ("/shoulder_controller".to_string(), 1)
            ]
        );
        // ranks are ordered per system: the four systems are four groups, each with its own hardware
        let group = |n: &str| all.iter().find(|m| m.fqn == n).map(|m| m.group.clone());
        assert_eq!(group("/shoulder_hardware"), group("/shoulder_controller"));
        assert_eq!(group("/snake_hardware"), group("/backbone_setpoints"));
        assert_ne!(group("/shoulder_hardware"), group("/snake_hardware"));
        assert_ne!(group("/rod_hardware"), group("/spatial_hardware"));
        for m in &all {
            assert_eq!(
                all.iter()
                    .filter(|q| q.group == m.group && q.rank == 0)
                    .count(),
                1,
                "{}: one hardware node per group",
                m.fqn
            );
        }
    }

    #[test]
    fn autostart_false_reaches_every_node_and_only_ours() {
        for f in ["all", "shoulder", "snake"] {
            let mut p = plan_of(f);
            let before = p.clone();
            disable_autostart(&mut p);
            assert_eq!(managed_nodes(&p), managed_nodes(&before), "{f}");
            for n in &p.nodes {
                let count = n.args.iter().filter(|a| *a == "autostart:=false").count();
                let ours = sections(n)
                    .iter()
                    .filter(|(e, _)| rank_of(e).is_some())
                    .count();
                assert_eq!(count, ours, "{f}: {}", n.name);
                // every one inside a --ros-args section, right after -p
                for (i, a) in n.args.iter().enumerate() {
                    if a == "autostart:=false" {
                        assert_eq!(n.args[i - 1], "-p");
                    }
                }
            }
            // the container's sections survive (same executables, in order)
            let exes = |p: &Plan| {
                p.nodes
                    .iter()
                    .flat_map(|n| sections(n).into_iter().map(|(e, _)| e))
                    .collect::<Vec<_>>()
            };
            assert_eq!(exes(&p), exes(&before));
        }
        // a plain argument list without --ros-args gets one
        let mut a = vec!["--output".to_string(), "x".into()];
        let n = NodePlan {
            args: std::mem::take(&mut a),
            ..plan_of("shoulder").nodes[0].clone()
        };
        let mut p = plan_of("shoulder");
        p.nodes = vec![n];
        disable_autostart(&mut p);
        assert_eq!(
            p.nodes[0].args,
            ["--output", "x", "--ros-args", "-p", "autostart:=false"]
        );
    }
}
