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

use crate::bus::declared::{DeclaredParams, NamedEnum};
use crate::bus::diagnostics::{self, NodeCounters};
use crate::bus::lifecycle::{LoopState, Machine};
use crate::bus::msgs::{Clock, HasStamp, JointState, JointStateSeed, RosMessage, Time};
use crate::bus::node::{control_qos, qos, NodeCore};
use crate::bus::params::{ParamError, ParamSpec, ParamTable};
use crate::bus::process::{Origin, Process, Sink};
use crate::bus::rt::{LoopConfig, LoopOptions, LoopStats, Tick};
use crate::bus::sim_time::{SimClock, CLOCK_TOPIC, WATCH_INPUT, WATCH_LEAD_PERIODS};
use crate::bus::topic::{Pub, Wire};
use crate::bus::validate::{self, Fields, NameIndex};
use crate::control::guard::{Guard, GuardMode};
use crate::control::{Controller, SafeReason};
use crate::sim::{Plant, PlantError, PlantMode};
use crate::{declare_params, named_enum};
use anyhow::anyhow;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub use crate::bus::rt::Latest;

named_enum! {
    /// When a controller runs in real time.
    pub enum Trigger {
        /// On the wall-clock timer at `rate_hz`.
        Timer = "timer",
        /// When a fresh actuator state arrives: one cycle per state. The timer is kept as the watchdog: when the
        /// latest state turns stale (`state_timeout`), cycles run at `rate_hz` (the safe command).
        OnState = "on_state",
    }
}

named_enum! {
    /// The ROS 2 managed-node states (REP 2002 primary states).
    pub enum Lifecycle {
        /// Parameters read, topics being created; no loop yet.
        Unconfigured = "unconfigured",
        /// The loop runs; a controller writes its safe command, a plant applies no command.
        Inactive = "inactive",
        /// Normal operation.
        Active = "active",
        /// The loop has ended.
        Finalized = "finalized",
    }
}

declare_params! {
    /// The standard parameters of every controller (the runner's part).
    pub struct ControllerStd {
        #[ro] rate_hz: f64 [1.0, 10000.0] = 1000.0, "control rate, Hz (under sim time: the period of a step)";
        #[ro] use_sim_time: bool = false, "follow the lock-step fake hardware's sim time: one cycle per received step, stamps and timeouts in sim time (start-up only)";
        #[ro] trigger: Trigger = Trigger::OnState, "real time: `on_state` runs a cycle when a fresh actuator state arrives (the timer at rate_hz kept as a watchdog), `timer` on the timer alone";
        enabled: bool = true, "false = the safe command";
        state_timeout: f64 [0.001, 1.0] = 0.02, "age of actuator states that trips the watchdog, s";
        #[ro] autostart: bool = true, "come up active (true) or unconfigured, writing the safe command until lifecycle transitions `configure` and `activate` (~/change_state) arrive (false) (start-up only)";
    }
}

declare_params! {
    /// The standard parameters of every fake-hardware plant (the runner's part).
    pub struct PlantStd {
        #[ro] rate_hz: f64 [1.0, 10000.0] = 1000.0, "publish rate = integration period, Hz";
        command_timeout: f64 [0.001, 10.0] = 0.05, "age of a command after which the zero command is applied, s";
        #[ro] lockstep: bool = false, "lock-step simulation: publish /clock, advance one period only on the command stamped with the current step (controllers with use_sim_time: true follow it); false = real time";
        #[ro] lockstep_timeout: f64 [0.001, 60.0] = 0.1, "lock-step: wall time to wait for a step's command before re-sending the step (counted in /diagnostics `lockstep_timeouts`; sim time does not advance meanwhile), s";
        simulate_disconnect: bool = false, "stop publishing actuator states (fault injection)";
        #[ro] autostart: bool = true, "come up active (true) or unconfigured, braked until lifecycle transitions `configure` and `activate` (~/change_state) arrive (false) (start-up only)";
    }
}

declare_params! {
    /// The standard parameters of a setpoint source (the runner's part).
    pub struct SourceStd {
        #[ro] rate_hz: f64 [1.0, 10000.0] = 1000.0, "publish rate, Hz";
        #[ro] use_sim_time: bool = false, "one cycle per /clock step of the lock-step hardware, stamped with it (start-up only)";
        #[ro] autostart: bool = true, "come up active (true) or unconfigured, publishing nothing until lifecycle transitions `configure` and `activate` (~/change_state) arrive (false) (start-up only)";
    }
}

/// What a node does with its cycles, and so which standard parameters the runner declares for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// A controller: a state input with a watchdog, a command output with a safe command ([`ControllerStd`]).
    Controller,
    /// A fake-hardware plant named here (the `plant` parameter of `fake_hardware`): a command input with a
    /// timeout, states out, lock-step capable ([`PlantStd`]).
    Plant(&'static str),
    /// A setpoint source on a timer or on `/clock` ([`SourceStd`]).
    Source,
}

/// The runner's parameters of a node, by role.
#[derive(Debug, Clone, PartialEq)]
pub enum Std {
    /// See [`ControllerStd`].
    Controller(ControllerStd),
    /// See [`PlantStd`].
    Plant(PlantStd),
    /// See [`SourceStd`].
    Source(SourceStd),
}

impl Std {
    fn specs(role: Role) -> Vec<ParamSpec> {
        match role {
            Role::Controller => ControllerStd::specs(),
            Role::Plant(name) => {
                let mut v = vec![ParamSpec::string(
                    "plant",
                    name,
                    &[name],
                    "which plant this fake_hardware simulates (start-up only)",
                )
                .read_only()];
                v.extend(PlantStd::specs());
                v
            }
            Role::Source => SourceStd::specs(),
        }
    }
    fn read(role: Role, t: &ParamTable) -> Result<Std, ParamError> {
        Ok(match role {
            Role::Controller => Std::Controller(ControllerStd::read("", t)?),
            Role::Plant(_) => Std::Plant(PlantStd::read("", t)?),
            Role::Source => Std::Source(SourceStd::read("", t)?),
        })
    }
    /// The loop rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        match self {
            Std::Controller(s) => s.rate_hz,
            Std::Plant(s) => s.rate_hz,
            Std::Source(s) => s.rate_hz,
        }
    }
    /// Whether the node comes up active (`autostart`).
    pub fn autostart(&self) -> bool {
        match self {
            Std::Controller(s) => s.autostart,
            Std::Plant(s) => s.autostart,
            Std::Source(s) => s.autostart,
        }
    }
    /// Sim time: a controller or source with `use_sim_time`, a plant in lock-step.
    pub fn sim(&self) -> bool {
        match self {
            Std::Controller(s) => s.use_sim_time,
            Std::Plant(s) => s.lockstep,
            Std::Source(s) => s.use_sim_time,
        }
    }
}

/// The modes of a node: named (the wire's `mode_name`, `/diagnostics` `mode`), with a wire code and what each
/// means for the node's diagnostic level.
pub trait Mode: NamedEnum + Send + Sync {
    /// The code on the wire (`*_mode` constants of [`crate::bus::msgs`]).
    fn code(self) -> u8;
    /// The diagnostic level (`diag_level::*`) of this mode; OK by default.
    fn level(self) -> u8 {
        crate::bus::msgs::diag_level::OK
    }
    /// The one-line `/diagnostics` message of this mode; its name by default.
    fn message(self) -> &'static str {
        self.name()
    }
    /// A fault state (the safe command because of a stale or bad input): counted in `safe_cycles`.
    fn is_fault(self) -> bool {
        false
    }
    /// The mode with wire code `code`.
    fn from_code(code: u8) -> Option<Self> {
        Self::ALL.iter().copied().find(|m| m.code() == code)
    }
}

/// Implements [`NamedEnum`] and [`Mode`] for a node's mode enum (defined in `control/` or `sim/`, which know
/// nothing of the wire): per variant its wire code, name, diagnostic level (`OK`, `WARN`, `ERROR`), message, and
/// `fault` if it is a fault state (counted in `safe_cycles`).
/// ```ignore
/// node_modes!(ShoulderLoopMode {
///     Safe = (3, "safe", WARN, "safe command: actuator states stale or invalid", fault),
///     ...
/// });
/// ```
#[macro_export]
macro_rules! node_modes {
    ($t:ident { $($v:ident = ($code:expr, $name:literal, $level:ident, $msg:literal $(, $fault:ident)?)),+ $(,)? }) => {
        impl $crate::bus::declared::NamedEnum for $t {
            const ALL: &'static [Self] = &[$($t::$v),+];
            fn name(self) -> &'static str {
                match self { $($t::$v => $name),+ }
            }
        }
        impl $crate::bus::runner::Mode for $t {
            fn code(self) -> u8 {
                match self { $($t::$v => $code),+ }
            }
            fn level(self) -> u8 {
                match self { $($t::$v => $crate::bus::msgs::diag_level::$level),+ }
            }
            fn message(self) -> &'static str {
                match self { $($t::$v => $msg),+ }
            }
            fn is_fault(self) -> bool {
                match self { $($t::$v => $crate::node_modes!(@fault $($fault)?)),+ }
            }
        }
    };
    (@fault fault) => { true };
    (@fault) => { false };
}

node_modes!(PlantMode {
    Running = (0, "running", OK, "running"),
    Disconnected = (1, "disconnected", WARN, "simulating a disconnect"),
    Braked = (2, "braked", OK, "braked until the first command"),
    StepFailed = (3, "step_failed", WARN, "a plant step failed: the last good state is kept", fault),
});

/// Copies `v` into `s` without allocating once `s` has the capacity (a wire message's text field, in place).
pub fn set_text(s: &mut String, v: &str) {
    if s != v {
        s.clear();
        s.push_str(v);
    }
}

/// A node of ours: what is its own (see the module docs).
pub trait NodeLogic: Sized + Send + 'static {
    /// Its declared parameters (without the standard ones of its role).
    type Params: DeclaredParams;
    /// Its modes.
    type Mode: Mode;
    /// Default node name (`-r __node:=` overrides it).
    const NAME: &'static str;
    /// Loop thread name (at most 15 bytes are kept by Linux).
    const THREAD: &'static str;
    /// Its role.
    const ROLE: Role;
    /// Creates its topics on `io` and its controller or plant from `p`.
    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self>;
    /// Run-time parameters changed (validated): apply them. Called on the loop thread between cycles.
    fn reconfigure(&mut self, _p: &Self::Params) {}
    /// Sim time started over (a lock-step hardware was restarted: its `/clock` went back): return to the state
    /// right after [`build`](Self::build) — trajectory clocks, blends, filters, estimates — so the new run is the
    /// same function of its parameters as a fresh start. Nothing to do for a node without such state.
    fn reset(&mut self) {}
    /// One cycle: read the latest inputs, update, write the outputs; returns the mode of this cycle.
    fn cycle(&mut self, c: &mut Cycle) -> Self::Mode;
}

fn full_check<L: NodeLogic>(t: &ParamTable) -> Result<(), ParamError> {
    Std::read(L::ROLE, t)?;
    L::Params::read("", t)?.check()
}

/// Every parameter spec of node `L` (standard ones first).
pub fn specs_of<L: NodeLogic>() -> Vec<ParamSpec> {
    let mut v = Std::specs(L::ROLE);
    v.extend(L::Params::specs());
    v
}

/// Wakes an `on_state` loop thread from a subscription (a binary semaphore on the thread's park token).
pub struct Wake {
    thread: std::sync::OnceLock<std::thread::Thread>,
    pending: AtomicBool,
    epoch: Instant,
    /// Arrival of the latest input, ns after `epoch` (0: none yet).
    arrived: AtomicU64,
    /// Header stamp of the latest input, ns (0: none, or it had none).
    stamp: AtomicU64,
}

impl Default for Wake {
    fn default() -> Self {
        Wake {
            thread: std::sync::OnceLock::new(),
            pending: AtomicBool::new(false),
            epoch: Instant::now(),
            arrived: AtomicU64::new(0),
            stamp: AtomicU64::new(0),
        }
    }
}

impl Wake {
    /// A new input arrived, with this header stamp (ns; `None` if it has none).
    pub fn notify(&self, stamp_ns: Option<u64>) {
        let ns = self.epoch.elapsed().as_nanos() as u64;
        self.arrived.store(ns.max(1), Ordering::Relaxed);
        self.stamp.store(stamp_ns.unwrap_or(0), Ordering::Relaxed);
        self.pending.store(true, Ordering::Release);
        if let Some(t) = self.thread.get() {
            t.unpark();
        }
    }
    /// Waits until notified (true) or `until` (false).
    fn wait(&self, until: Instant) -> bool {
        loop {
            if self.pending.swap(false, Ordering::AcqRel) {
                return true;
            }
            let now = Instant::now();
            if now >= until {
                return false;
            }
            std::thread::park_timeout(until - now);
        }
    }
    /// When the latest input arrived (`None` before the first).
    fn last_arrival(&self) -> Option<Instant> {
        match self.arrived.load(Ordering::Relaxed) {
            0 => None,
            ns => Some(self.epoch + Duration::from_nanos(ns)),
        }
    }
    /// The header stamp of the latest input, ns (`None` before the first or if it had none).
    fn last_stamp(&self) -> Option<u64> {
        match self.stamp.load(Ordering::Relaxed) {
            0 => None,
            ns => Some(ns),
        }
    }
}

/// Which part an input plays in the node's cycles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// The node's driving input: a controller's actuator states (watchdog, `on_state` trigger, the step of sim
    /// time), a plant's commands (what lock-step waits for). At most one per node.
    Primary,
    /// Also required for a step of sim time (every required input must carry the step's stamp: the torques need
    /// the state **and** the setpoint of a step). Best effort like the primary.
    Step,
    /// Read when present, never waited for; reliable (a setpoint or goal from a user's node).
    Optional,
}

/// One value of a node's own `/diagnostics` figures, registered at build time and set by the loop.
#[derive(Clone)]
enum DiagValue {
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
    fn take(&self) -> (f64, f64) {
        (
            f64::from_bits(self.last.load(Ordering::Relaxed)),
            f64::from_bits(self.max.swap(0, Ordering::Relaxed)),
        )
    }
}

/// What [`NodeLogic::build`] creates its topics and figures with.
pub struct Io<'a> {
    core: &'a mut NodeCore,
    std: Std,
    sim: Option<Arc<SimClock>>,
    wake: Arc<Wake>,
    next_step: usize,
    step_inputs: Vec<usize>,
    has_primary: bool,
    diag: Vec<(String, DiagValue)>,
    role: Role,
    latency: Arc<LoopStats>,
    published: Arc<Published>,
}

/// The stamps of a plant's last states (a lock-free ring): a command whose stamp is one of them answers that
/// state, and its arrival minus that stamp is the sensor → actuator latency.
pub struct Published {
    ring: [AtomicU64; 64],
    next: AtomicU64,
}

impl Default for Published {
    fn default() -> Self {
        Published {
            ring: std::array::from_fn(|_| AtomicU64::new(0)),
            next: AtomicU64::new(0),
        }
    }
}

impl Published {
    fn note(&self, t: Time) {
        if let Some(ns) = t.as_nanos() {
            let i = self.next.fetch_add(1, Ordering::Relaxed);
            self.ring[(i % 64) as usize].store(ns, Ordering::Relaxed);
        }
    }
    fn contains(&self, t: &Time) -> bool {
        t.as_nanos()
            .is_some_and(|ns| self.ring.iter().any(|s| s.load(Ordering::Relaxed) == ns))
    }
}

/// The stamp of a controller's command: the stamp of the state it answers (the first command computed from a new
/// state), else the cycle's; always strictly increasing (a stamp that would not be is moved 1 ns past the last).
/// Under sim time: the step's stamp. The hardware pairs a command with the state it answers by this stamp.
#[derive(Debug, Default, Clone, Copy)]
pub struct AnswerStamp {
    seq: u64,
    last: u64,
}

impl AnswerStamp {
    /// The stamp for this cycle's command; `state` = (its store sequence number, its header stamp).
    pub fn of(&mut self, c: &Cycle, state: Option<(u64, Time)>) -> Time {
        if c.tick.sim_ns.is_some() {
            return c.stamp();
        }
        let candidate = match state {
            Some((seq, st)) if seq != self.seq => {
                self.seq = seq;
                st
            }
            _ => c.stamp(),
        };
        let ns = candidate.as_nanos().unwrap_or(0).max(self.last + 1);
        self.last = ns;
        Time::from_nanos(ns)
    }
}

impl<'a> Io<'a> {
    /// The runner's parameters of this node.
    pub fn std(&self) -> &Std {
        &self.std
    }
    /// The loop period, s.
    pub fn period(&self) -> f64 {
        1.0 / self.std.rate_hz()
    }
    /// Under sim time (lock-step).
    pub fn sim_time(&self) -> bool {
        self.sim.is_some()
    }
    /// The node's fully qualified name.
    pub fn node_name(&self) -> &str {
        self.core.name()
    }

    /// A publisher of `topic` (relative names go under the namespace).
    pub fn publisher<M: Wire>(&mut self, topic: &str) -> anyhow::Result<Pub<M>> {
        let keep = std::mem::replace(&mut self.core.keep_for_repeat, false);
        let p = self.core.publisher(topic);
        self.core.keep_for_repeat = keep;
        p
    }

    /// The publisher of the node's **reply** in a lock-step step — a controller's command, a plant's state, a
    /// source's setpoint: what the next node of the chain waits for. Under sim time it keeps its last message,
    /// and a re-sent step publishes that again ([`crate::bus::topic::Republish`]); a node's other outputs (its
    /// state messages, markers) are not repeated.
    pub fn reply_publisher<M: Wire>(&mut self, topic: &str) -> anyhow::Result<Pub<M>> {
        self.core.publisher(topic)
    }

    fn step_index(&mut self, need: Need) -> anyhow::Result<Option<usize>> {
        match need {
            Need::Optional => Ok(None),
            Need::Primary if self.has_primary => Err(anyhow!("two primary inputs")),
            Need::Primary | Need::Step => {
                self.has_primary |= need == Need::Primary;
                let k = self.next_step;
                if k >= WATCH_INPUT {
                    return Err(anyhow!("more than {WATCH_INPUT} step inputs"));
                }
                self.next_step += 1;
                self.step_inputs.push(k);
                Ok(Some(k))
            }
        }
    }

    /// A subscription whose messages `convert` validates into a fixed-size value `T` for the loop (a `Latest`
    /// slot: the newest one wins). Invalid messages are dropped and counted (`inputs_dropped`, one warning per
    /// 2 s). Under sim time the slot's stamp is the sim instant of the header stamp.
    pub fn input<M, T, E>(
        &mut self,
        topic: &str,
        need: Need,
        convert: impl Fn(&M) -> Result<T, E> + Send + Sync + 'static,
    ) -> anyhow::Result<Arc<Latest<T>>>
    where
        M: RosMessage + HasStamp,
        T: Copy + Send + 'static,
        E: std::fmt::Display,
    {
        self.input_from(topic, need, None, convert)
    }

    /// [`input`](Self::input) that ignores this node's own samples (a topic it both publishes and reads, e.g.
    /// the shoulder's setpoint: its internal trajectory, and a user's node).
    pub fn input_not_own<M, T, E>(
        &mut self,
        topic: &str,
        need: Need,
        convert: impl Fn(&M) -> Result<T, E> + Send + Sync + 'static,
    ) -> anyhow::Result<Arc<Latest<T>>>
    where
        M: RosMessage + HasStamp,
        T: Copy + Send + 'static,
        E: std::fmt::Display,
    {
        let own = self.core.own_writers();
        self.input_from(topic, need, Some(own), convert)
    }

    fn input_from<M, T, E>(
        &mut self,
        topic: &str,
        need: Need,
        not_from: Option<Arc<std::sync::RwLock<Vec<ros2_client::Gid>>>>,
        convert: impl Fn(&M) -> Result<T, E> + Send + Sync + 'static,
    ) -> anyhow::Result<Arc<Latest<T>>>
    where
        M: RosMessage + HasStamp,
        T: Copy + Send + 'static,
        E: std::fmt::Display,
    {
        let slot = Arc::new(Latest::<T>::new());
        let s = slot.clone();
        self.subscribe_with(
            topic,
            need,
            not_from,
            std::marker::PhantomData,
            move |m: &M, at| {
                convert(m)
                    .map(|v| s.store_at(v, at))
                    .map_err(|e| e.to_string())
            },
        )?;
        Ok(slot)
    }

    /// A `sensor_msgs/JointState` input of fixed size `N`, ordered by `names`, with the `fields` it needs.
    pub fn joint_input<const N: usize>(
        &mut self,
        topic: &str,
        need: Need,
        names: [&'static str; N],
        fields: Fields,
    ) -> anyhow::Result<Arc<Latest<validate::JointArrays<N>>>> {
        let slot = Arc::new(Latest::new());
        let s = slot.clone();
        self.subscribe_with(
            topic,
            need,
            None,
            JointStateSeed { max: N },
            move |m, at| {
                validate::joint_state(m, &names, fields)
                    .map(|v| s.store_at(v, at))
                    .map_err(|e| e.to_string())
            },
        )?;
        Ok(slot)
    }

    /// A `sensor_msgs/JointState` input of a run-time number of joints (the truss snake's 3n legs).
    pub fn joint_input_dyn(
        &mut self,
        topic: &str,
        need: Need,
        names: NameIndex,
        fields: Fields,
    ) -> anyhow::Result<Arc<DynInput>> {
        let n = names.len();
        let input = Arc::new(DynInput {
            latest: Mutex::new(DynJoints::zeros(n)),
            scratch: Mutex::new((DynJoints::zeros(n), Vec::with_capacity(n))),
        });
        let i = input.clone();
        self.subscribe_with(
            topic,
            need,
            None,
            JointStateSeed { max: n },
            move |m: &JointState, at| {
                let mut sc = i.scratch.lock().unwrap_or_else(|e| e.into_inner());
                let (j, order) = &mut *sc;
                validate::joint_state_dyn(
                    m,
                    &names,
                    fields,
                    &mut j.position,
                    &mut j.velocity,
                    &mut j.effort,
                    order,
                )
                .map_err(|e| e.to_string())?;
                let mut b = i.latest.lock().unwrap_or_else(|e| e.into_inner());
                b.position.copy_from_slice(&j.position);
                b.velocity.copy_from_slice(&j.velocity);
                b.effort.copy_from_slice(&j.effort);
                b.stamp = Some(at);
                b.header_stamp = m.header.stamp;
                b.seq += 1;
                Ok(())
            },
        )?;
        Ok(input)
    }

    /// The common subscription: ignore own samples if asked, validate and store (`store(m, at)`), report the
    /// step to the sim clock, wake an `on_state` loop; count and throttle-warn what is dropped.
    fn subscribe_with<M, S>(
        &mut self,
        topic: &str,
        need: Need,
        ignore: Option<Arc<std::sync::RwLock<Vec<ros2_client::Gid>>>>,
        seed: S,
        store: impl Fn(&M, Instant) -> Result<(), String> + Send + Sync + 'static,
    ) -> anyhow::Result<()>
    where
        M: RosMessage + HasStamp,
        S: for<'de> serde::de::DeserializeSeed<'de, Value = M> + Clone + Send + 'static,
    {
        let step = self.step_index(need)?;
        let sim = self.sim.clone();
        let wake = (need == Need::Primary).then(|| self.wake.clone());
        let counters = self.core.counters.clone();
        let warn = Arc::new(crate::bus::node::Throttle::new(Duration::from_secs(2)));
        let sink_warn = warn.clone();
        let what = self.core.topic_name(topic)?;
        // a plant's commands carry the stamp of the state they answer: sensor → actuator latency, wall clock
        let latency =
            (need == Need::Primary && matches!(self.role, Role::Plant(_)) && sim.is_none())
                .then(|| (self.latency.clone(), self.published.clone()));
        let sink: Sink<M> = Arc::new(move |m: &M, origin: Origin| {
            if let Some(own) = &ignore {
                if own
                    .read()
                    .unwrap_or_else(|e| e.into_inner())
                    .contains(&origin.writer)
                {
                    return;
                }
            }
            // under sim time a message is stored at the sim instant of its stamp (inputs without a header: now)
            let ns = match (&sim, m.stamp()) {
                (Some(_), Some(s)) => match s.as_nanos() {
                    Some(ns) => Some(ns),
                    None => {
                        counters.drop_input();
                        sink_warn
                            .warn(|| format!("dropped a message on {what}: stamp is no sim time"));
                        return;
                    }
                },
                _ => None,
            };
            let at = match (&sim, ns) {
                (Some(c), Some(ns)) => c.instant(ns),
                _ => Instant::now(),
            };
            match store(m, at) {
                Ok(()) => {
                    if let (Some((l, published)), Some(st)) = (&latency, m.stamp()) {
                        // only a command that answers one of our states (its stamp is that state's)
                        if published.contains(st) {
                            let age = Time::now().as_secs_f64() - st.as_secs_f64();
                            if (0.0..1.0).contains(&age) {
                                l.record(None, Duration::from_secs_f64(age));
                            }
                        }
                    }
                    if let (Some(c), Some(k), Some(ns)) = (&sim, step, ns) {
                        c.arrive_ns(k, ns);
                    }
                    if let Some(w) = &wake {
                        w.notify(m.stamp().and_then(|s| s.as_nanos()));
                    }
                }
                Err(e) => {
                    counters.drop_input();
                    sink_warn.warn(|| format!("dropped a message on {what}: {e}"));
                }
            }
        });
        let q = if need == Need::Optional {
            qos()
        } else {
            control_qos()
        };
        self.core.subscribe_seeded(topic, q, seed, sink, warn)
    }

    /// A counter of this node's own shown in `/diagnostics` under `key`.
    pub fn diag_counter(&mut self, key: &str) -> Arc<AtomicU64> {
        let v = Arc::new(AtomicU64::new(0));
        self.diag.push((key.into(), DiagValue::U64(v.clone())));
        v
    }
    /// A text shown in `/diagnostics` under `key` (written rarely: it is locked).
    pub fn diag_text(&mut self, key: &str) -> Arc<Mutex<String>> {
        let v = Arc::new(Mutex::new(String::new()));
        self.diag.push((key.into(), DiagValue::Text(v.clone())));
        v
    }
    /// The node's tracking error in `unit` (`tracking_error`, `tracking_error_max` in `/diagnostics`; the
    /// launcher's status line shows them).
    pub fn error_gauge(&mut self, unit: &'static str) -> Arc<ErrorGauge> {
        let g = Arc::new(ErrorGauge {
            unit,
            ..Default::default()
        });
        self.diag
            .push(("tracking_error".into(), DiagValue::Error(g.clone())));
        g
    }
}

/// The latest JointState of a run-time number of joints, ordered by the expected names.
#[derive(Debug, Clone, Default)]
pub struct DynJoints {
    /// Positions.
    pub position: Vec<f64>,
    /// Velocities.
    pub velocity: Vec<f64>,
    /// Efforts.
    pub effort: Vec<f64>,
    /// Arrival of the latest valid message (under sim time: the sim instant of its stamp).
    pub stamp: Option<Instant>,
    /// Its header stamp.
    pub header_stamp: Time,
    /// Valid messages so far.
    pub seq: u64,
}

impl DynJoints {
    fn zeros(n: usize) -> Self {
        DynJoints {
            position: vec![0.0; n],
            velocity: vec![0.0; n],
            effort: vec![0.0; n],
            ..Default::default()
        }
    }
}

/// A run-time sized joint input: the subscription fills it under a mutex the loop only holds to copy out (the
/// realtime box of ros2_control).
pub struct DynInput {
    latest: Mutex<DynJoints>,
    scratch: Mutex<(DynJoints, Vec<usize>)>,
}

impl DynInput {
    /// Copies the latest joints into `out` if newer than `out.seq`; `wait` blocks for the lock (sim time: the
    /// input of this step must be read), otherwise a held lock keeps `out` as it is. Returns whether it copied.
    pub fn read_into(&self, out: &mut DynJoints, wait: bool) -> bool {
        let g = if wait {
            Some(self.latest.lock().unwrap_or_else(|e| e.into_inner()))
        } else {
            self.latest.try_lock().ok()
        };
        match g {
            Some(b) if b.seq != out.seq => {
                out.position.copy_from_slice(&b.position);
                out.velocity.copy_from_slice(&b.velocity);
                out.effort.copy_from_slice(&b.effort);
                out.stamp = b.stamp;
                out.header_stamp = b.header_stamp;
                out.seq = b.seq;
                true
            }
            _ => false,
        }
    }
}

/// What a cycle gets from the runner.
pub struct Cycle<'a> {
    /// Cycle index, times, the wall-clock instant (sim instant under sim time) and whether it is a re-send.
    pub tick: Tick,
    /// The node's lifecycle state this cycle (inactive on the last cycle before shutdown).
    pub lifecycle: Lifecycle,
    guard: &'a mut Guard,
    enabled: bool,
    command_timeout: Duration,
    /// Plant: publish no state this cycle (`simulate_disconnect`).
    pub disconnect: bool,
    /// Plant: integrate this period (false on lock-step step 0, which publishes the initial state).
    pub integrate: bool,
    stamp: Time,
    /// The length of this period, s (see [`control`](Self::control) and [`plant`](Self::plant)).
    period_dt: f64,
}

impl Cycle<'_> {
    /// Active (not inactive/shutting down).
    pub fn active(&self) -> bool {
        self.lifecycle == Lifecycle::Active
    }
    /// Controller: what to do this cycle, from the arrival of the latest state (watchdog), `enabled` and the
    /// lifecycle state. A transition from fresh to stale counts one watchdog trip.
    pub fn guard(&mut self, state_at: Option<Instant>) -> GuardMode {
        self.guard.check_late(
            self.tick.now,
            self.tick.late,
            state_at,
            self.enabled && self.active(),
        )
    }
    /// Controller: the last check before a command is written (non-finite → `safe`, saturate to `[lo, hi]`).
    pub fn finalize(&mut self, cmd: &mut [f64], safe: &[f64], lo: f64, hi: f64) -> bool {
        self.guard.finalize_slice(cmd, safe, lo, hi)
    }
    /// Controller: one period of `ctl` — the law when the guard says active (state fresh, enabled, node active),
    /// its safe command otherwise — then the last check of the command before it is written: a non-finite entry
    /// replaces it by the safe command (counted), every entry saturated to the controller's limits.
    ///
    /// The law's `dt` (what its clocks — an internal trajectory, a blend — advance by) is the length of this
    /// period: the time the cycle's clock ([`Tick::clock_ns`]) moved since the previous cycle's — the deadlines
    /// that passed on the timer (and the time the host held the thread), the plant's stamps on `on_state` (a lost
    /// state: the next period is two plant periods long, so the trajectory stays on the plant's time instead of
    /// falling behind by one period per lost state), the sim time under sim time. At most the state timeout (a
    /// longer gap is a pause the clocks do not jump over); the nominal period on the first cycle, or when the clock
    /// is not known or went back.
    pub fn control<C: Controller>(
        &mut self,
        ctl: &mut C,
        state_at: Option<Instant>,
        input: &C::Input,
        out: &mut C::Output,
    ) -> C::Mode {
        let (t, dt) = (self.tick.t, self.period_dt);
        let mut mode = match self.guard(state_at) {
            GuardMode::Active => ctl.update(t, dt, input, out),
            GuardMode::Disabled => ctl.safe(Some(input), out, SafeReason::Disabled),
            GuardMode::Stale => ctl.safe(Some(input), out, SafeReason::Stale),
        };
        if C::command(out).iter().any(|v| !v.is_finite()) {
            self.guard.count_rejected();
            mode = ctl.safe(Some(input), out, SafeReason::Invalid);
        }
        let (lo, hi) = ctl.limits();
        Guard::saturate(C::command(out), lo, hi);
        mode
    }
    /// Plant: one period of `plant` — integrate with `cmd` if it is fresh (`command_timeout`, node active), with
    /// the zero command otherwise (nothing is integrated on lock-step step 0), then measure into `out`. The
    /// period's length is that of [`control`](Self::control): the nominal one, and on the timer also the time
    /// the host held the thread (at most 20 ms): a plant's physics does not stop while its computer does, so
    /// the states stamped after a stall show the motion of the whole stall.
    pub fn plant<P: Plant>(
        &mut self,
        plant: &mut P,
        cmd: Option<(&P::Command, Instant)>,
        out: &mut P::Measurement,
    ) -> Result<(), PlantError> {
        let dt = if self.integrate { self.period_dt } else { 0.0 };
        let cmd = cmd.and_then(|(c, at)| self.command_fresh(Some(at)).then_some(c));
        plant.update(self.tick.t, dt, cmd, out)
    }
    /// Plant: whether a command that arrived at `at` may still be applied (`command_timeout`, active).
    pub fn command_fresh(&self, at: Option<Instant>) -> bool {
        self.active()
            && at
                .is_some_and(|a| self.tick.now.saturating_duration_since(a) <= self.command_timeout)
    }
    /// The stamp of what this cycle publishes: its sim time, or the system clock read once at its start.
    pub fn stamp(&self) -> Time {
        self.stamp
    }
}

/// Parameters read after an accepted set, waiting for the loop thread.
type Live<P> = Mutex<Option<(Std, P)>>;

/// The loop-thread state of a running node.
struct Looper<L: NodeLogic> {
    logic: L,
    std: Std,
    guard: Guard,
    live: Arc<Live<L::Params>>,
    live_dirty: Arc<AtomicBool>,
    counters: Arc<NodeCounters>,
    republish: Vec<Arc<dyn crate::bus::topic::Republish>>,
    cycle_no: Arc<AtomicU64>,
    stats: Arc<LoopStats>,
    shutdown: Arc<AtomicBool>,
    safe_cycles: Arc<AtomicU64>,
    lifecycle: Lifecycle,
    /// The node's lifecycle state machine (its services change it; the loop reads it each cycle).
    machine: Arc<Machine>,
    /// [`Machine::restarts`] the loop has acted on.
    restarts_seen: u64,
    last_cycle: u64,
    prev_wake: Option<Instant>,
    /// [`Tick::clock_ns`] of the previous cycle.
    prev_clock_ns: Option<u64>,
    published: Arc<Published>,
}

impl<L: NodeLogic> Looper<L> {
    /// One cycle at `tick`, timed into the loop statistics (the event-driven runners); see [`run`](Self::run).
    fn step(&mut self, tick: Tick) -> bool {
        let t0 = Instant::now();
        let m = if tick.repeat { None } else { self.measured(t0) };
        let done = self.run(tick);
        self.stats.record(m, t0.elapsed());
        done
    }

    /// One cycle at `tick`; returns whether the loop must stop after it (the last, inactive cycle ran).
    fn run(&mut self, tick: Tick) -> bool {
        if tick.repeat {
            // a lock-step step re-sent (our reply was lost): the same outputs again, nothing advances
            for r in &self.republish {
                r.republish(self.last_cycle);
            }
            return false;
        }
        if self.live_dirty.swap(false, Ordering::AcqRel) {
            match self.live.try_lock().map(|mut g| g.take()) {
                Ok(Some((std, p))) => {
                    if let Std::Controller(c) = &std {
                        self.guard
                            .set_timeout(Duration::from_secs_f64(c.state_timeout));
                    }
                    self.std = std;
                    self.logic.reconfigure(&p);
                }
                Ok(None) => {}
                Err(_) => self.live_dirty.store(true, Ordering::Release),
            }
        }
        // the state first, then the restart count: `Machine::change` counts the restart before it stores the goal
        // state (Release), so a cycle that sees `active` also sees the restart of that `activate`
        let managed = self.machine.mode();
        let restarts = self.machine.restarts();
        if restarts != self.restarts_seen {
            // lifecycle `configure` / `activate`: start over from here
            self.restarts_seen = restarts;
            self.logic.reset();
            self.guard.reset();
        }
        self.lifecycle = match managed {
            LoopState::Active => Lifecycle::Active,
            LoopState::Inactive => Lifecycle::Inactive,
            LoopState::Finalized => Lifecycle::Finalized,
        };
        let stopping = self.shutdown.load(Ordering::Acquire) || managed == LoopState::Finalized;
        if stopping || self.lifecycle != Lifecycle::Active {
            self.lifecycle = Lifecycle::Inactive;
        }
        if self.lifecycle != Lifecycle::Active && matches!(self.std, Std::Source(_)) {
            // an inactive source publishes nothing (its controllers keep their own trajectories)
            return stopping;
        }
        self.last_cycle += 1;
        self.cycle_no.store(self.last_cycle, Ordering::Relaxed);
        let (enabled, command_timeout, disconnect) = match &self.std {
            Std::Controller(c) => (c.enabled, Duration::ZERO, false),
            Std::Plant(p) => (
                true,
                Duration::from_secs_f64(p.command_timeout),
                p.simulate_disconnect,
            ),
            Std::Source(_) => (true, Duration::ZERO, false),
        };
        let period_dt = self.period_dt(&tick);
        let braked = self.lifecycle != Lifecycle::Active && matches!(self.std, Std::Plant(_));
        let mut c = Cycle {
            // an inactive plant holds its brake: nothing is integrated, its sensors still read
            integrate: tick.sim_ns != Some(0) && !braked,
            period_dt,
            stamp: tick.stamp(),
            tick,
            lifecycle: self.lifecycle,
            guard: &mut self.guard,
            enabled,
            command_timeout,
            disconnect,
        };
        let mut mode = self.logic.cycle(&mut c);
        if braked && !c.disconnect {
            if let Some(b) = L::Mode::from_code(PlantMode::Braked.code()) {
                mode = b;
            }
        }
        if !c.disconnect {
            // a plant's state went out with this stamp: the commands that answer it carry it back
            self.published.note(c.stamp);
        }
        self.counters.mode.store(mode.code(), Ordering::Relaxed);
        self.counters
            .watchdog_trips
            .store(self.guard.trips(), Ordering::Relaxed);
        self.counters
            .stalls_excused
            .store(self.guard.stalls_excused(), Ordering::Relaxed);
        if mode.is_fault() {
            self.safe_cycles.fetch_add(1, Ordering::Relaxed);
        }
        stopping
    }

    /// Sim time went back from `from` to `to` ns: a new lock-step run; the node starts over ([`NodeLogic::reset`]).
    fn restart(&mut self, from: u64, to: u64) {
        log::info!(
            "sim time went back from {:.3} s to {:.3} s: a new lock-step run, the node starts over",
            from as f64 * 1e-9,
            to as f64 * 1e-9
        );
        self.logic.reset();
        self.guard.reset();
        self.prev_wake = None;
        self.prev_clock_ns = None;
    }

    /// The length of the period of `tick`, s ([`Cycle::control`]).
    fn period_dt(&mut self, tick: &Tick) -> f64 {
        let Some(now) = tick.clock_ns else {
            return tick.dt;
        };
        match self.prev_clock_ns.replace(now) {
            Some(prev) if now >= prev => {
                let cap = self.state_timeout().as_secs_f64().max(tick.dt);
                ((now - prev) as f64 * 1e-9).min(cap)
            }
            _ => tick.dt,
        }
    }

    fn measured(&mut self, now: Instant) -> Option<Duration> {
        let m = self.prev_wake.map(|p| now - p);
        self.prev_wake = Some(now);
        m
    }
}

/// How the loop thread gets its cycles.
enum Clocking {
    Timer,
    OnState(Arc<Wake>),
    Follow {
        clock: Arc<SimClock>,
        inputs: Vec<usize>,
        watch: Option<usize>,
    },
    Lockstep {
        clock: Arc<SimClock>,
        timeout: Duration,
        clock_pub: Pub<Clock>,
        steps: Arc<AtomicU64>,
        timeouts: Arc<AtomicU64>,
    },
}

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

/// POLL of a waiting sim-time runner for its stop flags.
const POLL: Duration = Duration::from_millis(20);

thread_local! {
    /// Set by [`container`] while it starts its nodes: the wall-clock nodes of its period join its shared loop
    /// ([`Member`]) instead of getting a loop thread each.
    static SHARED_LOOP: std::cell::RefCell<Option<SharedLoop>> = const { std::cell::RefCell::new(None) };
}

/// The members a container's shared loop thread will run, in start order, and their common period.
struct SharedLoop {
    period: Option<Duration>,
    members: Vec<Box<dyn Member>>,
}

/// Starts node `L` in `process` with `argv` (its `--ros-args`): parameters, topics, diagnostics, loop thread (or,
/// in a container with a shared loop, a place in that loop: [`container`]).
pub fn start<L: NodeLogic>(process: &Arc<Process>, argv: Vec<String>) -> anyhow::Result<Running> {
    let b = build::<L>(process, argv)?;
    let name = b.core.name().to_string();
    let stop_node = b.core.stop_flag().clone();
    let (looper, clocking, period) = (b.looper, b.clocking, b.period);
    let wall = matches!(clocking, Clocking::Timer | Clocking::OnState(_));
    let mut own = Some((looper, clocking));
    SHARED_LOOP.with(|s| {
        let mut s = s.borrow_mut();
        if let Some(sl) = s
            .as_mut()
            .filter(|sl| wall && sl.period.is_none_or(|p| p == period))
        {
            let (lp, clocking) = own.take().expect("set above");
            sl.period = Some(period);
            sl.members.push(Box::new(Shared {
                lp,
                wake: match clocking {
                    Clocking::OnState(w) => Some(w),
                    _ => None,
                },
                stop_node: stop_node.clone(),
                start: Instant::now(),
                period_ns: period.as_nanos() as u64,
                clock_ns: None,
                done: false,
            }));
        }
    });
    let Some((looper, clocking)) = own else {
        // a member of the container's shared loop ([`container`])
        return Ok(Running {
            thread: None,
            core: Some(b.core),
        });
    };
    let thread = std::thread::Builder::new()
        .name(L::THREAD.into())
        .spawn(move || thread_main(looper, clocking, period, stop_node))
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
    let state_timeout = match &std {
        Std::Controller(c) => Duration::from_secs_f64(c.state_timeout),
        _ => Duration::from_millis(20),
    };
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
    spawn_diagnostics::<L>(
        &mut core,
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

fn thread_main<L: NodeLogic>(
    mut lp: Looper<L>,
    clocking: Clocking,
    period: Duration,
    stop_node: Arc<AtomicBool>,
) {
    let opts = LoopOptions::default();
    lp.stats.set_flags(crate::bus::rt::setup_loop_thread(&opts));
    let period_ns = period.as_nanos() as u64;
    let dt = period_ns as f64 * 1e-9;
    match clocking {
        Clocking::Timer => {
            let stats = lp.stats.clone();
            crate::bus::rt::timer_loop(period, opts.spin, &stop_node, &stats, |t| lp.run(*t));
        }
        Clocking::OnState(wake) => {
            let _ = wake.thread.set(std::thread::current());
            let start = Instant::now();
            let mut deadline = start;
            let mut clock_ns: Option<u64> = None;
            loop {
                // A fresh state runs the cycle at once: one cycle per state. The timer is the watchdog: it wakes
                // when the latest state turns stale (`state_timeout` after it arrived; the guard then gives the safe
                // command from that cycle on), and runs cycles at the nominal rate while it stays stale (or before
                // the first state) — never a second cycle on a state that is still fresh.
                let fresh_input = wake.wait(deadline);
                if stop_node.load(Ordering::Acquire) {
                    return;
                }
                let now = Instant::now();
                // (just past the timeout, so that cycle's guard already sees the state as stale)
                let stale_at = wake
                    .last_arrival()
                    .map(|a| a + lp.state_timeout() + Duration::from_micros(50));
                if !fresh_input && !lp.shutdown.load(Ordering::Acquire) {
                    if let Some(s) = stale_at.filter(|s| now < *s) {
                        deadline = s;
                        continue;
                    }
                }
                let k = ((now - start).as_nanos() as u64) / period_ns.max(1);
                let late = if fresh_input {
                    Duration::ZERO
                } else {
                    now.saturating_duration_since(deadline)
                };
                // the plant's clock: the stamp of the state that ran this cycle; one nominal period for a fresh
                // state whose stamp did not move forward (none, a repeated or a stepped-back stamp)
                if fresh_input {
                    clock_ns = match (wake.last_stamp(), clock_ns) {
                        (Some(s), Some(c)) if s > c => Some(s),
                        (Some(s), None) => Some(s),
                        (_, Some(c)) => Some(c + period_ns),
                        (None, None) => None,
                    };
                }
                if lp.step(wall_tick(k, dt, now, late, clock_ns)) {
                    return;
                }
                let next_tick = Instant::now() + period;
                deadline = match stale_at {
                    Some(s) if s > next_tick => s,
                    _ => next_tick,
                };
            }
        }
        Clocking::Follow {
            clock,
            inputs,
            watch,
        } => {
            let mut last: Option<u64> = None;
            let mut seen = 0u64;
            let mut watched: Option<u64> = None;
            while !stop_node.load(Ordering::Acquire) {
                // (lifecycle shutdown: the last cycle runs without waiting for a step that may never come)
                let stopping = lp.shutdown.load(Ordering::Acquire)
                    || lp.machine.mode() == LoopState::Finalized;
                let (ns, repeat) = match clock.wait_step(&inputs, last, &mut seen, POLL) {
                    Some(Ok(ns)) => {
                        if let Some(l) = last.filter(|&l| ns < l) {
                            // the lock-step hardware started over (sim time went back): a new run
                            lp.restart(l, ns);
                            watched = None;
                        }
                        last = Some(ns);
                        (ns, false)
                    }
                    Some(Err(())) => (last.unwrap_or(0), true),
                    // shutting down with no step coming: the last (safe) cycle at the last sim time
                    None if stopping => (last.unwrap_or(0), false),
                    None => match watch.and_then(|w| clock.latest(w)) {
                        // sim time ran on without this node's inputs: a cycle at the /clock time
                        Some(c)
                            if c >= last.unwrap_or(0) + WATCH_LEAD_PERIODS * period_ns
                                && watched.is_none_or(|w| c > w) =>
                        {
                            watched = Some(c);
                            (c, false)
                        }
                        _ => continue,
                    },
                };
                if lp.step(sim_tick(&clock, ns, period_ns, repeat)) {
                    return;
                }
            }
        }
        Clocking::Lockstep {
            clock,
            timeout,
            clock_pub,
            steps,
            timeouts,
        } => {
            let mut k: u64 = 0;
            'steps: while !stop_node.load(Ordering::Acquire) && !lp.shutdown.load(Ordering::Acquire)
            {
                let ns = k * period_ns;
                let last = lp.step(sim_tick(&clock, ns, period_ns, false));
                clock_pub.publish(&Clock {
                    clock: Time::from_nanos(ns),
                });
                if last {
                    // (lifecycle shutdown: the last, braked step went out)
                    break 'steps;
                }
                if lp.std_disconnect() {
                    // no state went out: pace at the wall-clock period, so sim time runs on and the controllers'
                    // timeouts see the stale state
                    std::thread::sleep(period);
                } else {
                    let mut waited = Duration::ZERO;
                    while !clock.wait_stamp(0, ns, POLL) {
                        if stop_node.load(Ordering::Acquire) || lp.shutdown.load(Ordering::Acquire)
                        {
                            break 'steps;
                        }
                        waited += POLL;
                        if waited >= timeout {
                            waited = Duration::ZERO;
                            let n = timeouts.fetch_add(1, Ordering::Relaxed) + 1;
                            if n == 1 || n.is_multiple_of(100) {
                                log::warn!(
                                    "lock-step: no command for t = {:.3} s after {:.3} s ({n} timeouts so far): \
                                     re-sending the step",
                                    ns as f64 * 1e-9,
                                    timeout.as_secs_f64()
                                );
                            }
                            lp.step(sim_tick(&clock, ns, period_ns, true));
                            clock_pub.publish(&Clock {
                                clock: Time::from_nanos(ns),
                            });
                        }
                    }
                }
                k += 1;
                steps.store(k, Ordering::Relaxed);
            }
        }
    }
}

impl<L: NodeLogic> Looper<L> {
    fn state_timeout(&self) -> Duration {
        match &self.std {
            Std::Controller(c) => Duration::from_secs_f64(c.state_timeout),
            _ => Duration::from_millis(20),
        }
    }

    fn std_disconnect(&self) -> bool {
        matches!(&self.std, Std::Plant(p) if p.simulate_disconnect)
    }
}

/// A node's loop as one member of a container's shared loop thread ([`container`]).
trait Member: Send {
    /// Runs the node's cycle of this tick if one is due — a timer node: every tick; an `on_state` node: a fresh
    /// state is waiting, or its latest state is stale (or none came yet), as its own loop thread would; true once
    /// it has stopped (its last, inactive cycle ran, or the node was dropped).
    fn poll(&mut self, tick: &Tick) -> bool;
    /// An `on_state` node with a fresh state waiting (published by a member later in this pass).
    fn pending(&self) -> bool;
    fn done(&self) -> bool;
    fn set_flags(&self, flags: (bool, bool));
    /// The shared loop overran: every member's cycle was late.
    fn add_overruns(&self, overruns: u64, skipped: u64);
}

struct Shared<L: NodeLogic> {
    lp: Looper<L>,
    /// `Some` for an `on_state` node.
    wake: Option<Arc<Wake>>,
    stop_node: Arc<AtomicBool>,
    start: Instant,
    period_ns: u64,
    /// The plant's clock of an `on_state` node (as in `thread_main`).
    clock_ns: Option<u64>,
    done: bool,
}

impl<L: NodeLogic> Member for Shared<L> {
    fn poll(&mut self, tick: &Tick) -> bool {
        if self.done || self.stop_node.load(Ordering::Acquire) {
            self.done = true;
            return true;
        }
        let Some(wake) = &self.wake else {
            self.done = self.lp.step(*tick);
            return self.done;
        };
        let fresh = wake.pending.swap(false, Ordering::AcqRel);
        let now = Instant::now();
        if !fresh && !self.lp.shutdown.load(Ordering::Acquire) {
            // no new state: a cycle only once the latest one is stale (the guard's safe command), never a second
            // on a state that is still fresh (`thread_main`'s rule, checked once per shared tick)
            let stale_at = wake
                .last_arrival()
                .map(|a| a + self.lp.state_timeout() + Duration::from_micros(50));
            if stale_at.is_some_and(|s| now < s) {
                return false;
            }
        }
        if fresh {
            self.clock_ns = match (wake.last_stamp(), self.clock_ns) {
                (Some(s), Some(c)) if s > c => Some(s),
                (Some(s), None) => Some(s),
                (_, Some(c)) => Some(c + self.period_ns),
                (None, None) => None,
            };
        }
        let k = ((now - self.start).as_nanos() as u64) / self.period_ns.max(1);
        let dt = self.period_ns as f64 * 1e-9;
        let late = if fresh { Duration::ZERO } else { tick.late };
        self.done = self.lp.step(wall_tick(k, dt, now, late, self.clock_ns));
        self.done
    }
    fn pending(&self) -> bool {
        !self.done
            && self
                .wake
                .as_ref()
                .is_some_and(|w| w.pending.load(Ordering::Acquire))
    }
    fn done(&self) -> bool {
        self.done
    }
    fn set_flags(&self, flags: (bool, bool)) {
        self.lp.stats.set_flags(flags);
    }
    fn add_overruns(&self, overruns: u64, skipped: u64) {
        self.lp.stats.add_overruns(overruns, skipped);
    }
}

/// Ends the process (the launcher restarts it) if the shared loop thread unwinds: no node of the container
/// would cycle any more.
struct ShutdownOnPanic(Arc<Process>);

impl Drop for ShutdownOnPanic {
    fn drop(&mut self) {
        if std::thread::panicking() {
            log::error!("the container's shared loop thread panicked: stopping the container");
            self.0.request_shutdown();
        }
    }
}

/// A container's shared loop thread: one wake-up per period for all its wall-clock nodes, each node's cycle run
/// in start order (a plant before its controller: the controller's `on_state` cycle runs in the same pass, on
/// the state just handed over in process), then the `on_state` nodes whose state arrived later in the pass.
fn shared_loop_main(mut members: Vec<Box<dyn Member>>, period: Duration, process: Arc<Process>) {
    let _guard = ShutdownOnPanic(process);
    let opts = LoopOptions::default();
    let flags = crate::bus::rt::setup_loop_thread(&opts);
    for m in &members {
        m.set_flags(flags);
    }
    let stats = LoopStats::new(SHARED_LOOP_THREAD, period);
    let never = AtomicBool::new(false);
    let (mut overruns, mut skipped) = (0u64, 0u64);
    crate::bus::rt::timer_loop(period, opts.spin, &never, &stats, |t| {
        let (o, s) = (stats.overruns(), stats.skipped());
        if o > overruns {
            for m in &members {
                m.add_overruns(o - overruns, s - skipped);
            }
            (overruns, skipped) = (o, s);
        }
        for m in members.iter_mut() {
            m.poll(t);
        }
        // a state handed over later in the pass (a plant started after its controller): at most two more passes
        for _ in 0..2 {
            let mut ran = false;
            for m in members.iter_mut().filter(|m| m.pending()) {
                m.poll(t);
                ran = true;
            }
            if !ran {
                break;
            }
        }
        members.iter().all(|m| m.done())
    });
}

/// Name of a container's shared loop thread.
pub const SHARED_LOOP_THREAD: &str = "shared_loop";

/// Environment variable: `per_node` gives every node of a container its own loop thread (default: one shared
/// loop thread for the container's wall-clock nodes, [`container`]).
pub const CONTAINER_LOOP_ENV: &str = "CONTINUUM_CONTAINER_LOOP";

fn wall_tick(k: u64, dt: f64, now: Instant, late: Duration, clock_ns: Option<u64>) -> Tick {
    Tick {
        index: k,
        t: k as f64 * dt,
        dt,
        now,
        measured_period: Duration::ZERO,
        late,
        sim_ns: None,
        clock_ns,
        repeat: false,
    }
}

fn sim_tick(clock: &SimClock, ns: u64, period_ns: u64, repeat: bool) -> Tick {
    Tick {
        index: ns / period_ns.max(1),
        t: ns as f64 * 1e-9,
        dt: period_ns as f64 * 1e-9,
        now: clock.instant(ns),
        measured_period: Duration::ZERO,
        late: Duration::ZERO,
        sim_ns: Some(ns),
        clock_ns: Some(ns),
        repeat,
    }
}

/// What a node's `/diagnostics` status is made of.
struct Figures {
    stats: Arc<LoopStats>,
    latency: Arc<LoopStats>,
    extra: Vec<(String, DiagValue)>,
    safe_cycles: Arc<AtomicU64>,
    lockstep: Option<(Arc<AtomicU64>, Arc<AtomicU64>)>,
    trigger: &'static str,
    machine: Arc<Machine>,
}

fn spawn_diagnostics<L: NodeLogic>(core: &mut NodeCore, f: Figures) -> anyhow::Result<()> {
    let Figures {
        stats,
        latency,
        extra,
        safe_cycles,
        lockstep,
        trigger,
        machine,
    } = f;
    use crate::bus::msgs::{DiagnosticArray, Header, KeyValue};
    let publisher = core.publisher::<DiagnosticArray>("/diagnostics")?;
    let name = core.name().to_string();
    let stop = core.stop_flag().clone();
    let counters = core.counters.clone();
    let sent = core.sent.clone();
    let plant = match L::ROLE {
        Role::Plant(p) => Some(p),
        _ => None,
    };
    core.rt().spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_secs(1));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        tick.tick().await;
        let kv = |k: &str, v: String| KeyValue {
            key: k.to_string(),
            value: v,
        };
        loop {
            tick.tick().await;
            // (checked after the wait: a node that stopped meanwhile publishes nothing more, so its exit report
            // of sent counts is final)
            if stop.load(Ordering::Acquire) {
                break;
            }
            let mode = L::Mode::from_code(counters.mode.load(Ordering::Relaxed));
            let mut st = diagnostics::status(
                &name,
                &stats,
                &counters,
                diagnostics::Extra {
                    level: mode
                        .map(Mode::level)
                        .unwrap_or(crate::bus::msgs::diag_level::OK),
                    message: mode.map(Mode::message).unwrap_or("starting").to_string(),
                    mode: mode.map(NamedEnum::name).unwrap_or("starting").to_string(),
                    values: vec![],
                },
            );
            st.values.push(kv("trigger", trigger.to_string()));
            st.values.push(kv(
                "lifecycle",
                crate::bus::lifecycle::state_label(machine.current()).to_string(),
            ));
            st.values.push(kv(
                "safe_cycles",
                safe_cycles.load(Ordering::Relaxed).to_string(),
            ));
            if let Some(p) = plant {
                st.values.push(kv("plant", p.to_string()));
                let l = latency.snapshot();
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
            if let Some((steps, timeouts)) = &lockstep {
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
            for (k, v) in &extra {
                match v {
                    DiagValue::U64(c) => {
                        st.values.push(kv(k, c.load(Ordering::Relaxed).to_string()))
                    }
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
            publisher.publish(&DiagnosticArray {
                header: Header::now(""),
                status: vec![st],
            });
        }
    });
    Ok(())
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
        SHARED_LOOP.with(|s| {
            *s.borrow_mut() = Some(SharedLoop {
                period: None,
                members: Vec::new(),
            })
        });
    }
    let take_shared = || SHARED_LOOP.with(|s| s.borrow_mut().take());
    let mut running = Vec::new();
    for (start, argv) in nodes {
        match start(&process, argv) {
            Ok(r) => running.push(r),
            Err(e) => {
                process.request_shutdown();
                drop(take_shared()); // (their loops never ran: their nodes leave with `running`)
                drop(running);
                return Err(e);
            }
        }
    }
    let group = match take_shared() {
        Some(SharedLoop {
            period: Some(period),
            members,
        }) if !members.is_empty() => {
            let n = members.len();
            let t = std::thread::Builder::new()
                .name(SHARED_LOOP_THREAD.into())
                .spawn({
                    let process = process.clone();
                    move || shared_loop_main(members, period, process)
                })
                .map_err(|e| anyhow!("container: shared loop thread: {e}"))?;
            log::info!("container: {n} nodes on one shared loop thread");
            Some(t)
        }
        _ => None,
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
