//! Publishers and subscriptions of our nodes: in-process delivery first, DDS for subscribers outside the process
//! (see [`crate::bus::process`]).
//!
//! [`Pub`] is what a loop thread writes through: `publish(&msg)` takes the message by reference (the node keeps
//! one preallocated message per topic and fills it in place), hands it to the in-process subscriptions, queues a
//! copy for the DDS writer thread while an outside subscriber is matched, counts it, and under sim time keeps it
//! for a re-send ([`Republish`]). None of this allocates once the ring slots are warm.
//!
//! A subscription ([`crate::bus::node::NodeCore::subscribe`]) is one handler that both paths call: in-process
//! publishers on their own thread, DDS samples on the tokio runtime (samples of this process's own writers that
//! come back over DDS are ignored). Samples that cannot be decoded are counted (`inputs_undecodable`) and warned
//! about at most once per 2 s, never per sample.

use crate::bus::diagnostics::NodeCounters;
use crate::bus::msgs::{Refill, RosMessage};
use crate::bus::process::{Drain, LocalTopic, RemoteCount, RtWriter};
use ros2_client::Gid;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// A message type our nodes publish: a ROS message with an in-place copy ([`Refill`]) and a default.
pub trait Wire: RosMessage + Clone + Default + Refill {}
impl<M: RosMessage + Clone + Default + Refill> Wire for M {}

/// Samples a publisher can have waiting for the DDS writer thread (8 control periods).
pub const RING: usize = 8;

/// The DDS side of a publisher: the ros2-client writer, the number of matched subscribers outside this process,
/// and the ring of samples queued for the writer thread.
pub struct DdsOut<M: Wire> {
    publisher: ros2_client::Publisher<M>,
    remote: AtomicUsize,
    ring: Box<[Mutex<M>]>,
    head: AtomicU64,
    tail: AtomicU64,
    produce: Mutex<()>,
    consume: Mutex<()>,
    sent: Arc<AtomicU64>,
    counters: Arc<NodeCounters>,
}

impl<M: Wire> DdsOut<M> {
    pub(crate) fn new(
        publisher: ros2_client::Publisher<M>,
        sent: Arc<AtomicU64>,
        counters: Arc<NodeCounters>,
    ) -> Self {
        DdsOut {
            publisher,
            remote: AtomicUsize::new(0),
            ring: (0..RING).map(|_| Mutex::new(M::default())).collect(),
            head: AtomicU64::new(0),
            tail: AtomicU64::new(0),
            produce: Mutex::new(()),
            consume: Mutex::new(()),
            sent,
            counters,
        }
    }

    /// The ros2-client publisher (its GUID, matched subscriptions).
    pub fn publisher(&self) -> &ros2_client::Publisher<M> {
        &self.publisher
    }

    /// Queues a copy of `m` for the writer thread; false if the ring is full (the writer thread is behind).
    fn push(&self, m: &M) -> bool {
        let _p = self.produce.lock().unwrap_or_else(|e| e.into_inner());
        let h = self.head.load(Ordering::Relaxed);
        if h - self.tail.load(Ordering::Acquire) >= RING as u64 {
            return false;
        }
        self.ring[(h % RING as u64) as usize]
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .refill(m);
        self.head.store(h + 1, Ordering::Release);
        true
    }

    /// Subscribers outside this process, as last counted.
    pub fn remote(&self) -> usize {
        self.remote.load(Ordering::Relaxed)
    }
}

impl<M: Wire> Drain for DdsOut<M> {
    fn drain(&self) {
        let _c = self.consume.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            let t = self.tail.load(Ordering::Relaxed);
            if t >= self.head.load(Ordering::Acquire) {
                return;
            }
            let m = self.ring[(t % RING as u64) as usize]
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .clone();
            self.tail.store(t + 1, Ordering::Release);
            match self.publisher.publish(m) {
                Ok(()) => {
                    self.sent.fetch_add(1, Ordering::Relaxed);
                }
                Err(_) => {
                    self.counters
                        .publish_failures
                        .fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }
}

impl<M: Wire> RemoteCount for DdsOut<M> {
    fn set_remote(&self, n: usize) {
        self.remote.store(n, Ordering::Relaxed);
    }
}

/// What the runner does with the outputs of a cycle on a lock-step re-send: publish the same messages again.
pub trait Republish: Send + Sync {
    /// Publishes the cached message again if it was published in cycle `cycle`.
    fn republish(&self, cycle: u64);
}

/// A publisher of a node (see the module docs). Cheap to share (`Arc` inside); one thread publishes at a time.
pub struct Pub<M: Wire> {
    inner: Arc<PubInner<M>>,
}

impl<M: Wire> Clone for Pub<M> {
    fn clone(&self) -> Self {
        Pub {
            inner: self.inner.clone(),
        }
    }
}

struct PubInner<M: Wire> {
    topic: String,
    local: Arc<LocalTopic<M>>,
    dds: Arc<DdsOut<M>>,
    writer: Arc<RtWriter>,
    gid: Gid,
    counters: Arc<NodeCounters>,
    /// The node's cycle counter (set by the runner before each cycle).
    cycle: Arc<AtomicU64>,
    /// Cycle of the last publish (`u64::MAX` = never).
    last_cycle: AtomicU64,
    /// The last message, kept under sim time for a re-send.
    repeat: Option<Mutex<M>>,
}

impl<M: Wire> Pub<M> {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        topic: String,
        local: Arc<LocalTopic<M>>,
        dds: Arc<DdsOut<M>>,
        writer: Arc<RtWriter>,
        counters: Arc<NodeCounters>,
        cycle: Arc<AtomicU64>,
        keep_for_repeat: bool,
    ) -> Self {
        let gid = Gid::from(dds.publisher.guid());
        local.add_writer(gid);
        Pub {
            inner: Arc::new(PubInner {
                topic,
                local,
                dds,
                writer,
                gid,
                counters,
                cycle,
                last_cycle: AtomicU64::new(u64::MAX),
                repeat: keep_for_repeat.then(|| Mutex::new(M::default())),
            }),
        }
    }

    /// Publishes `m`: in-process subscriptions get it now (on this thread), subscribers outside the process
    /// through the DDS writer thread. Never blocks on DDS; a full ring drops the sample and counts a failure.
    pub fn publish(&self, m: &M) {
        let p = &self.inner;
        p.local.deliver(m, p.gid);
        let mut ok = true;
        if p.dds.remote() > 0 {
            ok = p.dds.push(m);
            p.writer.wake();
        }
        p.counters.record_publish(ok);
        p.last_cycle
            .store(p.cycle.load(Ordering::Relaxed), Ordering::Relaxed);
        if let Some(r) = &p.repeat {
            r.lock().unwrap_or_else(|e| e.into_inner()).refill(m);
        }
    }

    /// The resolved topic name.
    pub fn topic(&self) -> &str {
        &self.inner.topic
    }

    /// The writer's GID (what subscribers see as the publisher).
    pub fn gid(&self) -> Gid {
        self.inner.gid
    }

    pub(crate) fn republisher(&self) -> Arc<dyn Republish> {
        self.inner.clone()
    }
}

impl<M: Wire> Republish for PubInner<M> {
    fn republish(&self, cycle: u64) {
        if self.last_cycle.load(Ordering::Relaxed) != cycle {
            return;
        }
        if let Some(r) = &self.repeat {
            let m = r.lock().unwrap_or_else(|e| e.into_inner());
            self.local.deliver(&m, self.gid);
            let mut ok = true;
            if self.dds.remote() > 0 {
                ok = self.dds.push(&m);
                self.writer.wake();
            }
            self.counters.record_publish(ok);
        }
    }
}
