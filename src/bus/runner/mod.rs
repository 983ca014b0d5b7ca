//! The node runner: one runtime for every node of ours, as ros2_control's controller manager is one for every
//! controller. A node file implements [`NodeLogic`] — its parameter struct, its topics ([`NodeLogic::build`]) and
//! its read → update → write cycle ([`NodeLogic::cycle`]) — and the runner does everything else:
//!
//! - **start-up**: parses `--ros-args`, declares the node's parameters (its [`DeclaredParams`] struct plus the
//!   standard ones of its [`Role`], each name written once) and serves them through the parameter services;
//! - **live re-reads**: an accepted set is read into the typed struct on the tokio thread and handed to the loop
//!   thread, which calls [`NodeLogic::reconfigure`] (no allocation, no lock held by the loop);
//! - **the guard** of a controller (watchdog on its state input, `enabled`, the last check of every command) and
//!   the command timeout of a plant;
//! - **the clock**, through one thread runner ([`Trigger`]): the wall-clock timer (absolute deadlines, overrun
//!   skipping), `on_state` (a cycle per fresh state, the timer kept as a watchdog), sim time (one cycle per step of
//!   the lock-step hardware) and lock-step (a plant that is the source of sim time and publishes `/clock`);
//! - **the repeat cache** (a lock-step step re-sent: the node's outputs of that step published again);
//! - **publish counting** (every publish counted, every failure counted, [`crate::bus::topic`]);
//! - **diagnostics** once a second (loop statistics, counters, the node's mode, its own values);
//! - **lifecycle and shutdown**: the ROS 2 managed-node states — unconfigured (parameters read, topics being
//!   made) → inactive (configured; in the loop a controller writes its safe command, a plant applies no command)
//!   → active (→ finalized). Nodes autostart: the loop starts active; on SIGINT/SIGTERM a node runs one last
//!   inactive cycle, so the last command it writes is the safe one, then leaves the domain.
//!
//! A process runs one node ([`run_main`]) or several ([`container`]), each on its own loop thread.
//!
//! The pieces: [`std_params`] (the standard parameters by role), [`mode`] (a node's modes), [`logic`] (the
//! [`NodeLogic`] trait), [`io`] (topics, inputs, figures), [`cycle`] (what a cycle gets), [`looper`] (one cycle on
//! the loop thread), [`threads`] (the loop threads and a container's shared loop), [`wake`] (`on_state`
//! wake-ups), [`diagnostics`] (the `/diagnostics` status); here: building ([`build`]) and starting ([`start`]) a
//! node, a process of one node or of several.

pub mod cycle;
pub mod diagnostics;
pub mod io;
pub mod logic;
pub mod looper;
pub mod mode;
pub mod std_params;
#[cfg(test)]
mod testing;
pub mod threads;
pub mod wake;

pub use cycle::{Cycle, Lifecycle};
pub use diagnostics::ErrorGauge;
pub use io::{AnswerStamp, DynInput, DynJoints, Io, Need, Published};
pub use logic::{set_text, specs_of, NodeLogic};
pub use mode::Mode;
pub use std_params::{ControllerStd, PlantStd, Role, SourceStd, Std, Trigger};
pub use threads::{CONTAINER_LOOP_ENV, SHARED_LOOP_THREAD};
pub use wake::Wake;

// compatibility re-exports for the [robots] merge; removed when it lands: `Latest` is `crate::rt`'s
pub use crate::rt::Latest;

use crate::bus::lifecycle::Machine;
use crate::bus::msgs::Clock;
use crate::bus::node::{control_qos, NodeCore};
use crate::bus::process::Process;
use crate::bus::sim_time::{SimClock, CLOCK_TOPIC, WATCH_INPUT};
use crate::config::{DeclaredParams, NamedEnum, ParamError};
use crate::control::guard::Guard;
use crate::rt::{LoopConfig, LoopStats, Tick};
use anyhow::anyhow;
use diagnostics::{spawn_diagnostics, Figures};
use logic::full_check;
use looper::Looper;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use threads::Clocking;

/// A node running on its loop thread; dropping it (after [`join`](Self::join)) leaves the domain.
pub struct Running {
    thread: Option<std::thread::JoinHandle<()>>,
    core: Option<NodeCore>,
}

impl Running {
    /// The node's fully qualified name.
    pub fn name(&self) -> &str {
        self.core.as_ref().map(NodeCore::name).unwrap_or("?")
    }
    /// Waits for the loop thread to end (it ends after shutdown was requested); `Err` if it panicked.
    pub fn join(&mut self) -> anyhow::Result<()> {
        if let Some(t) = self.thread.take() {
            t.join()
                .map_err(|_| anyhow!("the loop thread of {} panicked", self.name()))?;
        }
        Ok(())
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.join();
        }
        drop(self.core.take());
    }
}

/// Starts node `L` in `process` with `argv` (its `--ros-args`): parameters, topics, diagnostics, loop thread (or,
/// in a container with a shared loop, a place in that loop: [`container`]).
pub fn start<L: NodeLogic>(process: &Arc<Process>, argv: Vec<String>) -> anyhow::Result<Running> {
    let b = build::<L>(process, argv)?;
    let name = b.core.name().to_string();
    let stop_node = b.core.stop_flag().clone();
    let period = b.period;
    let Some((looper, clocking)) =
        threads::join_shared_loop(b.looper, b.clocking, period, &stop_node)
    else {
        // a member of the container's shared loop ([`container`])
        return Ok(Running {
            thread: None,
            core: Some(b.core),
        });
    };
    let thread = std::thread::Builder::new()
        .name(L::THREAD.into())
        .spawn(move || threads::thread_main(looper, clocking, period, stop_node))
        .map_err(|e| anyhow!("node {name}: loop thread: {e}"))?;
    Ok(Running {
        thread: Some(thread),
        core: Some(b.core),
    })
}

/// A node built but not running: its cycles are run by the caller ([`Built::cycle`]), on the caller's thread.
/// For tests (allocation counting of a whole cycle, write path included) and tools.
pub struct Built<L: NodeLogic> {
    looper: Looper<L>,
    clocking: Clocking,
    period: Duration,
    core: NodeCore,
}

impl<L: NodeLogic> Built<L> {
    /// Runs one cycle at `tick` as the loop thread would (parameters, guard, the node's cycle, its outputs).
    pub fn cycle(&mut self, tick: Tick) -> L::Mode {
        self.looper.run(tick);
        L::Mode::from_code(self.looper.counters.mode.load(Ordering::Relaxed))
            .unwrap_or(L::Mode::ALL[0])
    }
    /// The node.
    pub fn logic(&self) -> &L {
        &self.looper.logic
    }
    /// The node's core (name, parameters, counters).
    pub fn core(&self) -> &NodeCore {
        &self.core
    }
    /// Whether its clock is sim time.
    pub fn sim_time(&self) -> bool {
        matches!(
            self.clocking,
            Clocking::Follow { .. } | Clocking::Lockstep { .. }
        )
    }
    /// The loop period.
    pub fn period(&self) -> Duration {
        self.period
    }
}

/// Builds node `L` in `process` with `argv` without starting its loop thread (see [`Built`]).
pub fn build<L: NodeLogic>(process: &Arc<Process>, argv: Vec<String>) -> anyhow::Result<Built<L>> {
    let mut core = NodeCore::start(
        process,
        L::NAME,
        specs_of::<L>(),
        Some(full_check::<L>),
        argv,
    )?;
    let name = core.name().to_string();
    let (std, p) = core.params.read(|t| -> Result<_, ParamError> {
        Ok((Std::read(L::ROLE, t)?, L::Params::read("", t)?))
    })?;
    let period = LoopConfig::new(L::THREAD, std.rate_hz())
        .validate()
        .map_err(|e| anyhow!("node {name}: {e}"))?;
    let sim = std.sim().then(SimClock::new);
    core.keep_for_repeat = sim.is_some();
    let wake = Arc::new(Wake::default());
    let mut io = Io {
        core: &mut core,
        std: std.clone(),
        sim: sim.clone(),
        wake: wake.clone(),
        next_step: 0,
        step_inputs: Vec::new(),
        has_primary: false,
        diag: Vec::new(),
        role: L::ROLE,
        latency: Arc::new(LoopStats::new("latency", period)),
        published: Arc::new(Published::default()),
    };
    let logic = L::build(&p, &mut io).map_err(|e| anyhow!("node {name}: {e:#}"))?;
    let latency = io.latency.clone();
    let published = io.published.clone();
    let (step_inputs, diag) = (io.step_inputs, io.diag);
    // the runner's own topics: /clock (sim time), the lock-step clock writer
    let mut lockstep_counts = None;
    let clocking = match (&std, &sim) {
        (Std::Controller(c), None) if c.trigger == Trigger::OnState => Clocking::OnState(wake),
        (Std::Plant(ps), Some(clock)) => {
            let clock_pub = core.publisher::<Clock>(CLOCK_TOPIC)?;
            let (steps, timeouts) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
            lockstep_counts = Some((steps.clone(), timeouts.clone()));
            log::info!(
                "{name}: lock-step simulation: /clock from 0, one period per command (re-sent after {:.3} s \
                 without one)",
                ps.lockstep_timeout
            );
            Clocking::Lockstep {
                clock: clock.clone(),
                timeout: Duration::from_secs_f64(ps.lockstep_timeout),
                clock_pub,
                steps,
                timeouts,
            }
        }
        (Std::Controller(_), Some(clock)) => {
            subscribe_clock(&mut core, clock, WATCH_INPUT)?;
            Clocking::Follow {
                clock: clock.clone(),
                inputs: step_inputs,
                watch: Some(WATCH_INPUT),
            }
        }
        (Std::Source(_), Some(clock)) => {
            subscribe_clock(&mut core, clock, 0)?;
            Clocking::Follow {
                clock: clock.clone(),
                inputs: vec![0],
                watch: None,
            }
        }
        _ => Clocking::Timer,
    };
    if let Clocking::Follow { inputs, .. } = &clocking {
        if inputs.is_empty() {
            return Err(anyhow!("node {name}: sim time needs a primary input"));
        }
    }
    // live parameters: read into the typed struct on the tokio thread, taken by the loop between cycles
    let live = Arc::new(Mutex::new(None));
    let live_dirty = Arc::new(AtomicBool::new(false));
    {
        let (live, dirty) = (live.clone(), live_dirty.clone());
        core.params.on_set(Box::new(move |t| {
            if let (Ok(s), Ok(p)) = (Std::read(L::ROLE, t), L::Params::read("", t)) {
                *live.lock().unwrap_or_else(|e| e.into_inner()) = Some((s, p));
                dirty.store(true, Ordering::Release);
            }
        }));
    }
    let stats = Arc::new(LoopStats::new(L::THREAD, period));
    let safe_cycles = Arc::new(AtomicU64::new(0));
    let autostart = std.autostart();
    let machine = Arc::new(Machine::new(autostart));
    crate::bus::lifecycle::serve(&mut core, &machine)?;
    if !autostart {
        log::info!(
            "{name}: autostart false: unconfigured until ~/change_state configure, activate"
        );
    }
    let state_timeout = std.state_timeout();
    let trigger_name = match (&std, &clocking) {
        (_, Clocking::Lockstep { .. }) => "lockstep",
        (_, Clocking::Follow { .. }) => "sim_time",
        (_, Clocking::OnState(_)) => "on_state",
        _ => "timer",
    };
    let looper = Looper::<L> {
        logic,
        std,
        guard: Guard::new(state_timeout),
        live,
        live_dirty,
        counters: core.counters.clone(),
        republish: core.republishers().to_vec(),
        cycle_no: core.cycle.clone(),
        stats: stats.clone(),
        shutdown: process.shutdown_flag().clone(),
        safe_cycles: safe_cycles.clone(),
        // configured and inactive until here; autostart: the loop starts active
        lifecycle: if autostart {
            Lifecycle::Active
        } else {
            Lifecycle::Unconfigured
        },
        machine: machine.clone(),
        restarts_seen: 0,
        published: published.clone(),
        last_cycle: 0,
        prev_wake: None,
        prev_clock_ns: None,
    };
    spawn_diagnostics::<L::Mode>(
        &mut core,
        L::ROLE,
        Figures {
            stats: stats.clone(),
            latency,
            extra: diag,
            safe_cycles,
            lockstep: lockstep_counts,
            trigger: trigger_name,
            machine: machine.clone(),
        },
    )?;
    core.go();
    Ok(Built {
        looper,
        clocking,
        period,
        core,
    })
}

fn subscribe_clock(core: &mut NodeCore, clock: &Arc<SimClock>, k: usize) -> anyhow::Result<()> {
    let (c, counters) = (clock.clone(), core.counters.clone());
    core.subscribe::<Clock>(
        CLOCK_TOPIC,
        control_qos(),
        Arc::new(move |m: &Clock, _| {
            if c.arrive(k, &m.clock).is_none() {
                counters.drop_input();
            }
        }),
    )
}

/// Runs node `L` as the whole process (a node's `main`): until SIGINT/SIGTERM, then the safe command, the exit
/// linger and an orderly leave.
pub fn run_main<L: NodeLogic>(argv: Vec<String>) -> anyhow::Result<()> {
    let process = Process::start_control()?;
    let mut node = start::<L>(&process, argv)?;
    process.wait_for_shutdown();
    node.join()?;
    drop(node);
    drop(process);
    Ok(())
}

/// A node kind a process can start by executable name.
pub type Starter = fn(&Arc<Process>, Vec<String>) -> anyhow::Result<Running>;

/// Runs several nodes in one process (a container): `nodes` = (starter, argv) per node. They start in order;
/// if one cannot start, the ones started are stopped and the error names it. Until SIGINT/SIGTERM; then every
/// node writes its safe command and leaves.
///
/// The nodes on the wall clock (`trigger: timer` or `on_state`, not sim time) of one period share **one loop
/// thread** ([`SHARED_LOOP_THREAD`]): each period it wakes once and runs their cycles in start order, a plant's
/// `on_state` controller right after the plant's state was handed over in process. On this 2-core VM every 1 kHz
/// loop thread costs ~0.01-0.02 core in wake-ups alone (`--idle-node`: a thread that only sleeps to 1 ms
/// deadlines costs 0.024 core), so ten nodes on one thread save most of that. `CONTINUUM_CONTAINER_LOOP=per_node`
/// gives every node its own loop thread instead (the behaviour before 2026-12-24).
pub fn container(nodes: Vec<(Starter, Vec<String>)>) -> anyhow::Result<()> {
    let process = Process::start_control()?;
    let shared = std::env::var(CONTAINER_LOOP_ENV).map_or(true, |v| v.trim() != "per_node");
    if shared {
        threads::open_shared_loop();
    }
    let mut running = Vec::new();
    for (start, argv) in nodes {
        match start(&process, argv) {
            Ok(r) => running.push(r),
            Err(e) => {
                process.request_shutdown();
                drop(threads::take_shared_loop()); // (their loops never ran: their nodes leave with `running`)
                drop(running);
                return Err(e);
            }
        }
    }
    let group = match threads::take_shared_loop() {
        Some(sl) => sl.spawn(&process)?,
        None => None,
    };
    log::info!(
        "container: {} nodes in one process ({})",
        running.len(),
        running
            .iter()
            .map(Running::name)
            .collect::<Vec<_>>()
            .join(", ")
    );
    process.wait_for_shutdown();
    let mut failed = None;
    if let Some(t) = group {
        if t.join().is_err() {
            failed = Some(anyhow!("the container's shared loop thread panicked"));
        }
    }
    for r in running.iter_mut() {
        if let Err(e) = r.join() {
            failed = Some(e);
        }
    }
    // leave together: each node's linger runs in parallel
    std::thread::scope(|s| {
        for r in running.drain(..) {
            s.spawn(move || drop(r));
        }
    });
    drop(process);
    failed.map_or(Ok(()), Err)
}
