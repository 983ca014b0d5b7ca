//! A fake node core for the runner's unit tests: a tiny [`NodeLogic`] whose cycle is a closure, and a
//! [`Looper`] around it built without a process, a DDS participant or a parameter service.

use super::cycle::Cycle;
use super::io::Published;
use super::logic::NodeLogic;
use super::looper::Looper;
use super::std_params::{ControllerStd, PlantStd, Role, SourceStd, Std};
use crate::bus::diagnostics::NodeCounters;
use crate::bus::lifecycle::Machine;
use crate::bus::msgs::plant_mode;
use crate::config::{DeclaredParams, NoParams};
use crate::control::guard::Guard;
use crate::rt::{LoopStats, Tick};
use std::marker::PhantomData;
use std::sync::atomic::{AtomicBool, AtomicU64};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The modes of the fake node: a plant's codes where a plant has them (the runner names a braked plant by
/// [`plant_mode::BRAKED`]), and one fault mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum TestMode {
    Running,
    Braked,
    Fault,
}

crate::node_modes!(TestMode {
    Running = (plant_mode::RUNNING, "running", OK, "running"),
    Braked = (plant_mode::BRAKED, "braked", OK, "braked"),
    Fault = (7, "fault", WARN, "a fault", fault),
});

/// The role of a fake node.
pub(super) trait FakeRole: Send + 'static {
    const ROLE: Role;
    fn std() -> Std;
}

/// A controller.
pub(super) struct Ctl;
/// A fake-hardware plant.
pub(super) struct Plt;
/// A setpoint source.
pub(super) struct Src;

impl FakeRole for Ctl {
    const ROLE: Role = Role::Controller;
    fn std() -> Std {
        Std::Controller(ControllerStd::defaults())
    }
}
impl FakeRole for Plt {
    const ROLE: Role = Role::Plant("fake");
    fn std() -> Std {
        Std::Plant(PlantStd::defaults())
    }
}
impl FakeRole for Src {
    const ROLE: Role = Role::Source;
    fn std() -> Std {
        Std::Source(SourceStd::defaults())
    }
}

type Body = Box<dyn FnMut(&mut Cycle) -> TestMode + Send>;

/// A node whose cycle is `body`; it counts its resets and reconfigurations.
pub(super) struct Fake<R> {
    body: Body,
    pub(super) resets: Arc<AtomicU64>,
    pub(super) reconfigures: Arc<AtomicU64>,
    _role: PhantomData<R>,
}

impl<R: FakeRole> Fake<R> {
    pub(super) fn new(body: impl FnMut(&mut Cycle) -> TestMode + Send + 'static) -> Self {
        Fake {
            body: Box::new(body),
            resets: Arc::default(),
            reconfigures: Arc::default(),
            _role: PhantomData,
        }
    }
}

impl<R: FakeRole> NodeLogic for Fake<R> {
    type Params = NoParams;
    type Mode = TestMode;
    const NAME: &'static str = "fake";
    const THREAD: &'static str = "fake";
    const ROLE: Role = R::ROLE;
    fn build(_: &NoParams, _: &mut super::io::Io) -> anyhow::Result<Self> {
        Err(anyhow::anyhow!("a fake node is made by its test"))
    }
    fn reconfigure(&mut self, _: &NoParams) {
        self.reconfigures
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
    fn reset(&mut self) {
        self.resets
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
    fn cycle(&mut self, c: &mut Cycle) -> TestMode {
        (self.body)(c)
    }
}

/// The loop of fake node `logic` at its role's default standard parameters, `autostart` or unconfigured, as
/// the runner's `build` makes it (without a node core: nothing is published, nothing republished).
pub(super) fn looper<R: FakeRole>(logic: Fake<R>, autostart: bool) -> Looper<Fake<R>> {
    let std = R::std();
    let period = Duration::from_millis(1);
    Looper {
        logic,
        guard: Guard::new(std.state_timeout()),
        std,
        live: Arc::new(Mutex::new(None)),
        live_dirty: Arc::new(AtomicBool::new(false)),
        counters: Arc::new(NodeCounters::default()),
        republish: Vec::new(),
        cycle_no: Arc::new(AtomicU64::new(0)),
        stats: Arc::new(LoopStats::new("fake", period)),
        shutdown: Arc::new(AtomicBool::new(false)),
        safe_cycles: Arc::new(AtomicU64::new(0)),
        lifecycle: if autostart {
            super::cycle::Lifecycle::Active
        } else {
            super::cycle::Lifecycle::Unconfigured
        },
        machine: Arc::new(Machine::new(autostart)),
        restarts_seen: 0,
        published: Arc::new(Published::default()),
        last_cycle: 0,
        prev_wake: None,
        prev_clock_ns: None,
    }
}

/// Wall-clock tick `k` of a 1 kHz loop whose cycle clock reads `clock_ns`.
pub(super) fn tick(k: u64, clock_ns: Option<u64>) -> Tick {
    Tick {
        index: k,
        t: k as f64 * 1e-3,
        dt: 1e-3,
        now: Instant::now(),
        measured_period: Duration::ZERO,
        late: Duration::ZERO,
        sim_ns: None,
        clock_ns,
        repeat: false,
    }
}

/// Sim-time tick at `ns` of a 1 kHz loop (`repeat`: the same step again).
pub(super) fn sim_tick(ns: u64, repeat: bool) -> Tick {
    Tick {
        index: ns / 1_000_000,
        t: ns as f64 * 1e-9,
        dt: 1e-3,
        now: Instant::now(),
        measured_period: Duration::ZERO,
        late: Duration::ZERO,
        sim_ns: Some(ns),
        clock_ns: Some(ns),
        repeat,
    }
}
