//! What one OS process shares between the nodes it hosts: one DDS participant, one tokio runtime, the signal
//! handlers, the in-process topic table and the DDS writer thread.
//!
//! A process runs one node (`shoulder_controller`, `fake_hardware`, ...) or several (a container,
//! `continuum_container`, like rclcpp's component container): each stays its own ROS node with its own name,
//! parameter services, `/diagnostics` status and loop thread, but they share one participant, so the traffic
//! between them never crosses DDS:
//!
//! - **In-process delivery** ([`LocalBus`]): a publish hands the message by reference to every subscription of
//!   the same topic in the process, on the publishing thread (validation and a slot store, no copy of the
//!   message, no allocation). This is rclcpp's intra-process communication. RustDDS does not deliver between a
//!   writer and a reader of the same participant at all (measured: 0 samples in 4 s), so inside a container it is
//!   the only path; samples that do arrive over DDS from a writer of this process are ignored.
//! - **DDS for everyone else** ([`RtWriter`]): a sample goes to DDS only while a subscriber outside the process is
//!   matched (a user's rclpy node, a recorder, a node in another process or on another host). The loop thread
//!   copies it into a preallocated ring slot ([`crate::bus::msgs::Refill`]: no allocation once warm) and the process's writer
//!   thread serializes and sends it, as ros2_control's `realtime_tools::RealtimePublisher` does: the loop thread
//!   never enters RustDDS (its locks, allocations and syscalls).

use crate::bus::context::{dds_context, distro_env};
use anyhow::{anyhow, Context as _};
use ros2_client::{Context, Gid};
use rustdds::RTPSEntity as _;
use std::any::Any;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::thread::JoinHandle;
use std::time::Duration;

/// A writer whose count of subscribers outside the process is kept up to date ([`Process::watch_remote`]).
pub trait RemoteCount: Send + Sync {
    /// Sets the count.
    fn set_remote(&self, n: usize);
}

/// A DDS writer whose outside subscribers are counted: (DDS topic name, the writer).
type Watched = (String, Arc<dyn RemoteCount>);

/// The shared part of one OS process (see the module docs).
pub struct Process {
    remote: Arc<Mutex<Vec<Watched>>>,
    context: Option<Context>,
    runtime: Option<tokio::runtime::Runtime>,
    shutdown: Arc<AtomicBool>,
    local: LocalBus,
    writer: Arc<RtWriter>,
    domain: u16,
    io_priority: Option<i32>,
}

impl std::fmt::Debug for Process {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Process")
            .field("domain", &self.domain)
            .finish_non_exhaustive()
    }
}

// compatibility re-exports for the [robots] merge; removed when it lands: the DDS context moved to
// `bus::context`
pub use crate::bus::context::domain_from_env;

impl Process {
    /// Joins `ROS_DOMAIN_ID` with one participant (our discovery range, see [`dds_context`]), starts the tokio
    /// runtime (one worker thread: subscriptions, parameter services and diagnostics of every node), the
    /// SIGINT/SIGTERM handlers and the DDS writer thread, all `SCHED_OTHER` (tools: the recorder).
    pub fn start() -> anyhow::Result<Arc<Process>> {
        Self::start_with(None)
    }

    /// [`start`](Self::start) for a process of control nodes: its I/O threads (the DDS participant's, the tokio
    /// runtime's, the DDS writer thread) run `SCHED_FIFO` at [`crate::rt::io_priority`] where permitted and
    /// asked for (`CONTINUUM_IO_PRIORITY`, off by default), below the loop threads, so that the states and
    /// commands between the loops are not held up by other processes (see [`crate::rt::IO_FIFO_PRIORITY`]).
    pub fn start_control() -> anyhow::Result<Arc<Process>> {
        Self::start_with(crate::rt::io_priority())
    }

    /// The `SCHED_FIFO` priority of this process's I/O threads, `None` when they are `SCHED_OTHER`.
    pub fn io_priority(&self) -> Option<i32> {
        self.io_priority
    }

    fn start_with(io_priority: Option<i32>) -> anyhow::Result<Arc<Process>> {
        bounded_heap();
        // every thread created from here to the end of this function inherits the policy
        let fifo = crate::rt::InheritedFifo::new(io_priority);
        let domain = crate::bus::context::domain_from_env()?;
        distro_env();
        let context = dds_context(domain)?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("continuum-io")
            .enable_all()
            .build()
            .context("tokio runtime")?;
        let shutdown = Arc::new(AtomicBool::new(false));
        {
            let shutdown = shutdown.clone();
            runtime.spawn(async move {
                use tokio::signal::unix::{signal, SignalKind};
                let (Ok(mut int), Ok(mut term)) = (
                    signal(SignalKind::interrupt()),
                    signal(SignalKind::terminate()),
                ) else {
                    log::error!("cannot install signal handlers");
                    return;
                };
                tokio::select! { _ = int.recv() => {}, _ = term.recv() => {} }
                log::info!("shutdown requested");
                shutdown.store(true, Ordering::SeqCst);
            });
        }
        let remote: Arc<Mutex<Vec<Watched>>> = Arc::default();
        {
            // who is listening outside this process: every 50 ms, from the participant's discovery data
            let (remote, dp, stop) = (
                remote.clone(),
                context.domain_participant(),
                shutdown.clone(),
            );
            runtime.spawn(async move {
                let mut tick = tokio::time::interval(Duration::from_millis(50));
                tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
                let own = dp.guid().prefix;
                loop {
                    tick.tick().await;
                    let readers = dp.discovered_readers();
                    let writers = remote.lock().unwrap_or_else(|e| e.into_inner()).clone();
                    for (topic, w) in &writers {
                        let n = readers
                            .iter()
                            .filter(|r| {
                                r.reader_proxy.remote_reader_guid.prefix != own
                                    && r.subscription_topic_data.topic_name() == topic
                            })
                            .count();
                        w.set_remote(n);
                    }
                    if stop.load(Ordering::Relaxed) && writers.is_empty() {
                        break;
                    }
                }
            });
        }
        let writer = RtWriter::start()?;
        let io_priority = fifo.priority();
        drop(fifo);
        Ok(Arc::new(Process {
            remote,
            context: Some(context),
            runtime: Some(runtime),
            shutdown,
            local: LocalBus::default(),
            writer,
            domain,
            io_priority,
        }))
    }

    /// The DDS participant.
    pub fn context(&self) -> &Context {
        self.context.as_ref().expect("context present until drop")
    }
    /// The tokio runtime.
    pub fn rt(&self) -> &tokio::runtime::Runtime {
        self.runtime.as_ref().expect("runtime present until drop")
    }
    /// The domain id.
    pub fn domain(&self) -> u16 {
        self.domain
    }
    /// Set by SIGINT/SIGTERM (or [`request_shutdown`](Self::request_shutdown)).
    pub fn shutdown_flag(&self) -> &Arc<AtomicBool> {
        &self.shutdown
    }
    /// Whether shutdown was requested.
    pub fn stopping(&self) -> bool {
        self.shutdown.load(Ordering::Acquire)
    }
    /// Asks every node of the process to write its safe command and stop.
    pub fn request_shutdown(&self) {
        self.shutdown.store(true, Ordering::SeqCst);
    }
    /// Blocks until shutdown was requested.
    pub fn wait_for_shutdown(&self) {
        while !self.stopping() {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    /// Keeps `w`'s count of subscribers outside this process of DDS topic `dds_topic` (e.g.
    /// `rt/shoulder/actuator_states`) up to date: the readers on it that discovery knows of, minus this
    /// participant's own. (Counted from discovery, not from ros2-client's per-node match maps: in a container the
    /// nodes' spinners share the participant's one status channel and each sees only some of its events.)
    pub fn watch_remote(&self, dds_topic: String, w: Arc<dyn RemoteCount>) {
        let own = self.context().domain_participant().guid().prefix;
        let n = self
            .context()
            .domain_participant()
            .discovered_readers()
            .iter()
            .filter(|r| {
                r.reader_proxy.remote_reader_guid.prefix != own
                    && *r.subscription_topic_data.topic_name() == dds_topic
            })
            .count();
        w.set_remote(n);
        self.remote
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push((dds_topic, w));
    }

    /// Stops counting for writers that are gone.
    pub fn unwatch_remote(&self, gone: &[Arc<dyn RemoteCount>]) {
        let ptr = |d: &Arc<dyn RemoteCount>| Arc::as_ptr(d) as *const ();
        self.remote
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|(_, d)| !gone.iter().any(|g| ptr(g) == ptr(d)));
    }

    /// The in-process topic table.
    pub fn local(&self) -> &LocalBus {
        &self.local
    }
    /// The DDS writer thread.
    pub fn writer(&self) -> &Arc<RtWriter> {
        &self.writer
    }
}

/// Memory that stays bounded under any input: allocations of 256 KiB and more are always mapped on their own and
/// returned to the system when freed (glibc would otherwise raise its mmap threshold after the first such free and
/// serve later big blocks — a 1.5 MB DDS sample reassembled from fragments — from a heap that only grows), and at
/// most 4 malloc arenas for the process's threads. The loop threads allocate nothing; this is for the DDS and
/// tokio threads. (Measured with `tests/rclpy/test_hostile_input.py`.)
fn bounded_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        static ONCE: std::sync::Once = std::sync::Once::new();
        // SAFETY: mallopt only changes allocator tunables; called once, before the process's threads allocate much.
        ONCE.call_once(|| unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 256 * 1024);
            libc::mallopt(libc::M_TRIM_THRESHOLD, 1024 * 1024);
            libc::mallopt(libc::M_ARENA_MAX, 4);
        });
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        self.remote
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clear();
        self.writer.stop();
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_millis(200));
        }
        drop(self.context.take());
    }
}

/// Where a delivered message came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Origin {
    /// The writer (a publisher of this process, or the DDS writer of a remote one).
    pub writer: Gid,
    /// Delivered in process (by reference) rather than over DDS.
    pub local: bool,
}

/// A subscription's handler, callable from any thread (in-process publishers call it on their own thread, DDS
/// samples arrive on the tokio runtime).
pub type Sink<M> = Arc<dyn Fn(&M, Origin) + Send + Sync>;

/// The in-process subscriptions and writers of one topic with Rust message type `M`.
pub struct LocalTopic<M> {
    sinks: RwLock<Vec<Sink<M>>>,
    writers: RwLock<Vec<Gid>>,
}

impl<M> Default for LocalTopic<M> {
    fn default() -> Self {
        LocalTopic {
            sinks: RwLock::new(Vec::new()),
            writers: RwLock::new(Vec::new()),
        }
    }
}

impl<M> LocalTopic<M> {
    /// Hands `m` to every in-process subscription (no allocation; read lock on the subscription list).
    pub fn deliver(&self, m: &M, writer: Gid) {
        let sinks = self.sinks.read().unwrap_or_else(|e| e.into_inner());
        for s in sinks.iter() {
            s(
                m,
                Origin {
                    writer,
                    local: true,
                },
            );
        }
    }
    /// Adds an in-process subscription.
    pub fn add_sink(&self, s: Sink<M>) {
        self.sinks
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .push(s);
    }
    /// Registers an in-process writer (its DDS samples are ignored by in-process subscriptions).
    pub fn add_writer(&self, g: Gid) {
        self.writers
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .push(g);
    }
    /// Whether `g` is an in-process writer of this topic.
    pub fn is_local_writer(&self, g: &Gid) -> bool {
        self.writers
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .contains(g)
    }
}

/// Topic name → its [`LocalTopic`] (one Rust type per topic).
#[derive(Default)]
pub struct LocalBus {
    topics: Mutex<HashMap<String, Arc<dyn Any + Send + Sync>>>,
}

impl LocalBus {
    /// The local topic `name` with message type `M` (created on first use); an error if the topic is already used
    /// with another Rust type in this process.
    pub fn topic<M: Send + Sync + 'static>(
        &self,
        name: &str,
    ) -> anyhow::Result<Arc<LocalTopic<M>>> {
        let mut t = self.topics.lock().unwrap_or_else(|e| e.into_inner());
        let entry = match t.get(name) {
            Some(e) => e.clone(),
            None => t
                .entry(name.to_string())
                .or_insert_with(|| Arc::new(LocalTopic::<M>::default()))
                .clone(),
        };
        entry.downcast::<LocalTopic<M>>().map_err(|_| {
            anyhow!(
                "topic {name} is used with two Rust message types in this process ({})",
                std::any::type_name::<M>()
            )
        })
    }
}

/// Something the writer thread drains: a publisher's ring of samples waiting for DDS.
pub trait Drain: Send + Sync {
    /// Sends every queued sample.
    fn drain(&self);
}

/// The DDS writer thread of a process (see the module docs): parked until a loop thread queues a sample.
pub struct RtWriter {
    drains: RwLock<Vec<Arc<dyn Drain>>>,
    thread: Mutex<Option<JoinHandle<()>>>,
    handle: std::sync::OnceLock<std::thread::Thread>,
    stop: AtomicBool,
}

impl RtWriter {
    fn start() -> anyhow::Result<Arc<RtWriter>> {
        let w = Arc::new(RtWriter {
            drains: RwLock::new(Vec::new()),
            thread: Mutex::new(None),
            handle: std::sync::OnceLock::new(),
            stop: AtomicBool::new(false),
        });
        let w2 = w.clone();
        let t = std::thread::Builder::new()
            .name("dds-writer".into())
            .spawn(move || {
                while !w2.stop.load(Ordering::Acquire) {
                    std::thread::park_timeout(Duration::from_millis(100));
                    w2.drain_all();
                }
                w2.drain_all();
            })
            .context("DDS writer thread")?;
        let _ = w.handle.set(t.thread().clone());
        *w.thread.lock().unwrap_or_else(|e| e.into_inner()) = Some(t);
        Ok(w)
    }

    fn drain_all(&self) {
        let d = self.drains.read().unwrap_or_else(|e| e.into_inner());
        for x in d.iter() {
            x.drain();
        }
    }

    /// Adds a publisher's ring.
    pub fn register(&self, d: Arc<dyn Drain>) {
        self.drains
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .push(d);
    }

    /// Removes rings (a node leaving the process, after its exit linger): their DDS writers are dropped.
    pub fn unregister(&self, gone: &[Arc<dyn Drain>]) {
        let ptr = |d: &Arc<dyn Drain>| Arc::as_ptr(d) as *const ();
        self.drains
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|d| !gone.iter().any(|g| ptr(g) == ptr(d)));
    }

    /// Wakes the thread (cheap when it is already awake: no syscall).
    pub fn wake(&self) {
        if let Some(t) = self.handle.get() {
            t.unpark();
        }
    }

    /// Sends what is queued now, on the calling thread (shutdown: the safe command must go out before the
    /// writers are dropped).
    pub fn flush(&self) {
        self.drain_all();
    }

    fn stop(&self) {
        self.stop.store(true, Ordering::Release);
        self.wake();
        if let Some(t) = self.thread.lock().unwrap_or_else(|e| e.into_inner()).take() {
            let _ = t.join();
        }
    }
}
