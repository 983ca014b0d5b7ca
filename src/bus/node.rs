//! One ROS node of ours on ros2-client ([`NodeCore`]): `--ros-args`, validated parameters served through the
//! standard parameter services, QoS, publishers and subscriptions (through the process's in-process table and
//! DDS, [`crate::bus::process`]), the spinner, the sent counters and the orderly exit. The node runner
//! ([`crate::bus::runner`]) builds every node of ours on this.

use crate::bus::diagnostics::NodeCounters;
use crate::bus::msgs::RosMessage;
use crate::bus::params::ros_args::RosArgs;
use crate::bus::params::SharedParams;
use crate::bus::process::{Drain, Origin, Process, RemoteCount, Sink};
use crate::bus::topic::{DdsOut, Pub, Republish, Wire};
use crate::config::{ParamCheck, ParamSpec, ParamTable};
use anyhow::anyhow;
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

// compatibility re-exports for the [robots] merge; removed when it lands: the DDS context moved to
// `bus::context`, the throttled warning to `crate::rt`
pub use crate::bus::context::{dds_context, distro_env, localhost_only};
pub use crate::rt::Throttle;

/// QoS of every topic of ours: reliable, volatile, keep-last 10. Publishers never block the loop thread
/// when the send window is full (`WhenFull::Fail`): the sample is counted as a failed write instead.
/// This profile is what `ros2 bag record` and rclpy's default `QoSProfile(depth=10)` match.
pub fn qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(ros2_client::qos::WhenFull::Fail)
        .durability(ros2_client::qos::Durability::Volatile)
        .history(ros2_client::qos::History::KeepLast { depth: 10 })
}

/// The writers' side of [`qos`]: the same profile with a keep-last-100 history (history depth is not part of QoS
/// matching, so every reader of [`qos`] — rclpy's depth 10, `ros2 bag record` — still matches). The deeper writer
/// history is the reliable repair window: 100 ms of a 1 kHz topic that a reader stalled by a loaded machine (a
/// recorder behind 7 real-time nodes on 2 cores) can still have resent, instead of 10 ms. Older samples are not
/// kept, also not for a reliable reader that has not acknowledged them (DDS KEEP_LAST; our patched RustDDS,
/// `src/vendor/rustdds/PATCHES.md` 1): a reader further behind is told they are gone and skips ahead, instead
/// of replaying seconds of stale samples while the writer's send window fills.
pub fn writer_qos() -> QosProfile {
    qos().history(ros2_client::qos::History::KeepLast { depth: 100 })
}

/// QoS of our readers on the control path (states, commands, setpoints, `/clock`): **best effort, keep-last 1**.
/// A control loop wants the newest sample, never a late repair of an old one (a reliable reader holds back every
/// sample behind a lost one until it is repaired). Our writers stay reliable ([`writer_qos`]), so users' default
/// (reliable) subscriptions and recorders still match them and see every sample (every one of the newest 100,
/// should a reader fall that far behind).
pub fn control_qos() -> QosProfile {
    qos()
        .reliability_best_effort()
        .history(ros2_client::qos::History::KeepLast { depth: 1 })
}

/// One ROS node of ours inside a [`Process`]: its name, `--ros-args`, validated parameters (served through the
/// standard parameter services), publishers and subscriptions, counters, and its orderly exit.
pub struct NodeCore {
    process: Arc<Process>,
    /// The ros2-client node while topics are created (`&mut` needed), then shared with the graph task.
    ros: Option<Node>,
    shared: Option<Arc<Node>>,
    /// Parsed `--ros-args`.
    pub args: RosArgs,
    /// Validated parameters.
    pub params: Arc<SharedParams>,
    /// Counters of this node (diagnostics).
    pub counters: Arc<NodeCounters>,
    /// Messages sent per topic over DDS (diagnostics, exit report).
    pub sent: Arc<SentCounters>,
    /// The cycle counter the runner sets before each cycle (publishers note when they published).
    pub cycle: Arc<AtomicU64>,
    /// Publishers keep their last message for a lock-step re-send (set before creating them).
    pub keep_for_repeat: bool,
    stop: Arc<AtomicBool>,
    name: String,
    remote: Vec<Arc<dyn RemoteCount>>,
    drains: Vec<Arc<dyn Drain>>,
    republish: Vec<Arc<dyn Republish>>,
    own_gids: Arc<std::sync::RwLock<Vec<ros2_client::Gid>>>,
}

impl NodeCore {
    /// Parses `argv` (without `argv[0]`), loads and validates the parameters `specs` (+ `check`; a bad one is an
    /// error naming it, its value and the allowed range), creates the node with its parameter services on the
    /// process's participant and starts its spinner.
    pub fn start(
        process: &Arc<Process>,
        default_name: &str,
        specs: Vec<ParamSpec>,
        check: Option<ParamCheck>,
        argv: Vec<String>,
    ) -> anyhow::Result<NodeCore> {
        let args = crate::bus::params::ros_args::parse(argv).map_err(|e| anyhow!("{e}"))?;
        crate::bus::logging::init(args.log_level.as_deref());
        let name = args.node_name_or(default_name).to_string();
        let ns = args.namespace_or_root().to_string();
        let fqn = args.node_fqn(default_name);
        let mut table = ParamTable::new(specs).map_err(|e| anyhow!("node {fqn}: {e}"))?;
        if let Some(check) = check {
            table = table
                .with_check(check)
                .map_err(|e| anyhow!("node {fqn}: {e}"))?;
        }
        table
            .apply_startup(&args.params_files, &args.params, &fqn)
            .map_err(|e| anyhow!("node {fqn}: {e}"))?;
        let shared = Arc::new(SharedParams::new(table));
        let options = shared.serve(NodeOptions::new().enable_rosout(true));
        let node_name =
            NodeName::new(&ns, &name).map_err(|e| anyhow!("node name {ns}/{name}: {e:?}"))?;
        let mut node = process
            .context()
            .clone()
            .new_node(node_name, options)
            .map_err(|e| anyhow!("cannot create node {fqn}: {e}"))?;
        let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
        process.rt().spawn(async move {
            if let Err(e) = spinner.spin().await {
                log::error!("spinner stopped: {e:?}");
            }
        });
        log::info!(
            "node {fqn} up on ROS_DOMAIN_ID {} (I/O threads {})",
            process.domain(),
            match process.io_priority() {
                Some(p) => format!("SCHED_FIFO {p}"),
                None => "SCHED_OTHER".into(),
            }
        );
        Ok(NodeCore {
            process: process.clone(),
            ros: Some(node),
            shared: None,
            args,
            params: shared,
            counters: Arc::new(NodeCounters::default()),
            sent: Arc::new(SentCounters::default()),
            cycle: Arc::new(AtomicU64::new(0)),
            keep_for_repeat: false,
            stop: Arc::new(AtomicBool::new(false)),
            name: fqn,
            remote: Vec::new(),
            drains: Vec::new(),
            republish: Vec::new(),
            own_gids: Arc::default(),
        })
    }

    /// The process this node lives in.
    pub fn process(&self) -> &Arc<Process> {
        &self.process
    }
    /// The tokio runtime of the process.
    pub fn rt(&self) -> &tokio::runtime::Runtime {
        self.process.rt()
    }
    /// The DDS participant of the process.
    pub fn context(&self) -> &Context {
        self.process.context()
    }
    /// Fully qualified node name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Set when this node stops (its tasks end).
    pub fn stop_flag(&self) -> &Arc<AtomicBool> {
        &self.stop
    }
    /// The GIDs of this node's writers (to ignore its own samples on a topic it also reads).
    pub fn own_writers(&self) -> Arc<std::sync::RwLock<Vec<ros2_client::Gid>>> {
        self.own_gids.clone()
    }
    /// The lock-step re-senders of this node's publishers.
    pub fn republishers(&self) -> &[Arc<dyn Republish>] {
        &self.republish
    }

    fn ros_mut(&mut self) -> anyhow::Result<&mut Node> {
        self.ros
            .as_mut()
            .ok_or_else(|| anyhow!("node {}: topics are created before it starts", self.name))
    }

    /// Resolve a topic name: remaps, then the node namespace for relative names.
    pub fn topic_name(&self, topic: &str) -> anyhow::Result<String> {
        self.args
            .resolve_topic(topic)
            .map_err(|e| anyhow!("topic {topic}: {e}"))
    }

    /// The DDS topic of ROS topic `topic` (resolved) with type `package/msg/name`. Its publishers and
    /// subscriptions announce the type's RIHS01 hash (USER_DATA `typehash=...;`, as rmw does) when the type is
    /// one of the embedded definitions ([`crate::bus::typehash`]).
    pub fn topic_of_type(
        &mut self,
        topic: &str,
        package: &str,
        name: &str,
    ) -> anyhow::Result<rustdds::Topic> {
        let full = self.topic_name(topic)?;
        let n = Name::parse(&full).map_err(|e| anyhow!("topic name {full}: {e:?}"))?;
        let mut ty = MessageTypeName::new(package, name);
        if let Some(h) = crate::bus::typehash::type_hash(&format!("{package}/msg/{name}")) {
            ty = ty.with_type_hash(h);
        }
        self.ros_mut()?
            .create_topic(&n, ty, &qos())
            .map_err(|e| anyhow!("topic {full}: {e:?}"))
    }

    /// A publisher of `topic` (see [`Pub`]): in-process subscriptions first, DDS ([`writer_qos`]) while an
    /// outside subscriber is matched.
    pub fn publisher<M: Wire>(&mut self, topic: &str) -> anyhow::Result<Pub<M>> {
        let full = self.topic_name(topic)?;
        let local = self.process.local().topic::<M>(&full)?;
        let t = self.topic_of_type(&full, M::PACKAGE, M::NAME)?;
        let inner = self
            .ros_mut()?
            .create_publisher::<M>(&t, Some(writer_qos()))
            .map_err(|e| anyhow!("publisher {full}: {e:?}"))?;
        let dds = Arc::new(DdsOut::new(
            inner,
            self.sent.register(&full),
            self.counters.clone(),
        ));
        use rustdds::TopicDescription as _;
        self.process.watch_remote(t.name(), dds.clone());
        if let Some(wait) = wait_for_subscriber() {
            // start-up only: record from the first sample (see WAIT_FOR_SUBSCRIBER_ENV)
            let deadline = Instant::now() + wait;
            while dds.remote() == 0 && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(5));
            }
            if dds.remote() == 0 {
                log::warn!(
                    "{full}: no subscriber matched within {:.1} s",
                    wait.as_secs_f64()
                );
            } else {
                // discovered: give the writer the time to match it
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        self.process.writer().register(dds.clone());
        self.remote.push(dds.clone());
        self.drains.push(dds.clone());
        let p = Pub::new(
            full,
            local,
            dds,
            self.process.writer().clone(),
            self.counters.clone(),
            self.cycle.clone(),
            self.keep_for_repeat,
        );
        self.own_gids
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .push(p.gid());
        self.republish.push(p.republisher());
        Ok(p)
    }

    /// Subscribes `handler` to `topic`: in-process publishers call it on their thread, DDS samples (`qos`) on the
    /// tokio runtime; samples of this process's own writers arriving over DDS are ignored; undecodable samples
    /// are counted (`inputs_undecodable`) with one warning per 2 s.
    pub fn subscribe<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: QosProfile,
        handler: Sink<M>,
    ) -> anyhow::Result<()> {
        let warn = Arc::new(crate::rt::Throttle::new(Duration::from_secs(2)));
        self.subscribe_seeded(topic, qos, std::marker::PhantomData::<M>, handler, warn)
    }

    /// [`subscribe`](Self::subscribe) decoding DDS samples with `seed` (e.g. [`crate::bus::msgs::JointStateSeed`],
    /// which refuses an oversized message while it is being read); undecodable samples are warned about through
    /// `warn` (shared with the handler's own warnings: one line per 2 s per subscription in all).
    pub fn subscribe_seeded<M, S>(
        &mut self,
        topic: &str,
        qos: QosProfile,
        seed: S,
        handler: Sink<M>,
        warn: Arc<crate::rt::Throttle>,
    ) -> anyhow::Result<()>
    where
        M: RosMessage,
        S: for<'de> serde::de::DeserializeSeed<'de, Value = M> + Clone + Send + 'static,
    {
        use futures::StreamExt;
        let full = self.topic_name(topic)?;
        let local = self.process.local().topic::<M>(&full)?;
        local.add_sink(handler.clone());
        let t = self.topic_of_type(&full, M::PACKAGE, M::NAME)?;
        let sub = self
            .ros_mut()?
            .create_subscription::<M>(&t, Some(qos))
            .map_err(|e| anyhow!("subscription {full}: {e:?}"))?;
        let stop = self.stop.clone();
        let counters = self.counters.clone();
        self.rt().spawn(async move {
            let stream = sub.async_stream_seed(seed);
            futures::pin_mut!(stream);
            while let Some(item) = stream.next().await {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                match item {
                    Ok((msg, info)) => {
                        let writer = info.publisher_gid();
                        if !local.is_local_writer(&writer) {
                            handler(
                                &msg,
                                Origin {
                                    writer,
                                    local: false,
                                },
                            );
                        }
                    }
                    Err(e) => {
                        counters.inputs_undecodable.fetch_add(1, Ordering::Relaxed);
                        warn.warn(|| format!("{full}: dropped an undecodable sample: {e:?}"));
                    }
                }
            }
        });
        Ok(())
    }

    /// `name` resolved, a private `~/x` under this node's fully qualified name even when the node was not
    /// renamed (`-r __node:=`), as a node's own services and events always are.
    fn own_name(&self, name: &str) -> anyhow::Result<String> {
        match name.strip_prefix("~/") {
            Some(rest) => Ok(format!("{}/{rest}", self.name.trim_end_matches('/'))),
            None => self.topic_name(name),
        }
    }

    /// A service server on `name` (resolved like a topic: `~/x` is `/ns/node/x`) of type `pkg/srv/ty`, answered
    /// by `handle` on the tokio runtime, one request at a time. The default service QoS of ROS 2 ([`qos`]:
    /// reliable, volatile, keep-last 10). An undecodable request is dropped, counted (`inputs_undecodable`) and
    /// warned about once per 2 s; it never stops the server.
    pub fn serve<Req, Resp>(
        &mut self,
        name: &str,
        pkg: &str,
        ty: &str,
        handle: impl Fn(Req) -> Resp + Send + Sync + 'static,
    ) -> anyhow::Result<()>
    where
        Req: ros2_client::Message + Clone + Send + Sync + 'static,
        Resp: ros2_client::Message + Send + Sync + 'static,
    {
        use futures::StreamExt;
        let full = self.own_name(name)?;
        let n = Name::parse(&full).map_err(|e| anyhow!("service name {full}: {e:?}"))?;
        let server = self
            .ros_mut()?
            .create_server::<Req, Resp>(
                ros2_client::ServiceMapping::Enhanced,
                &n,
                &ros2_client::ServiceTypeName::new(pkg, ty),
                qos(),
                qos(),
            )
            .map_err(|e| anyhow!("service {full}: {e:?}"))?;
        let (stop, counters) = (self.stop.clone(), self.counters.clone());
        let warn = crate::rt::Throttle::new(Duration::from_secs(2));
        self.rt().spawn(async move {
            let requests = server.receive_request_stream();
            futures::pin_mut!(requests);
            while let Some(r) = requests.next().await {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                match r {
                    Ok((id, req)) => {
                        if let Err(e) = server.async_send_response(id, handle(req)).await {
                            warn.warn(|| format!("{full}: response not sent: {e:?}"));
                        }
                    }
                    Err(e) => {
                        counters.inputs_undecodable.fetch_add(1, Ordering::Relaxed);
                        warn.warn(|| format!("{full}: dropped an undecodable request: {e:?}"));
                    }
                }
            }
        });
        Ok(())
    }

    /// A plain DDS publisher of `topic` (resolved; [`qos`]) for messages sent off the loop thread (events), not
    /// counted and not delivered in process.
    pub fn event_publisher<M: RosMessage>(
        &mut self,
        topic: &str,
    ) -> anyhow::Result<ros2_client::Publisher<M>> {
        let full = self.own_name(topic)?;
        let t = self.topic_of_type(&full, M::PACKAGE, M::NAME)?;
        self.ros_mut()?
            .create_publisher::<M>(&t, Some(qos()))
            .map_err(|e| anyhow!("publisher {full}: {e:?}"))
    }

    /// Ends the set-up: no topic can be created afterwards.
    pub fn go(&mut self) {
        if let Some(node) = self.ros.take() {
            self.shared = Some(Arc::new(node));
        }
    }
}

impl Drop for NodeCore {
    /// Orderly exit: send what is still queued for DDS, stop the node's tasks and spinner, report the sent counts,
    /// linger [`SHUTDOWN_LINGER`] so reliable readers can acknowledge (or have repaired) the last samples, then
    /// release the node's DDS writers and the node, so peers see it leave.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        self.process.writer().flush();
        if let Some(n) = self.ros.as_ref().or(self.shared.as_deref()) {
            n.stop_spinner();
        }
        if self.sent.total() > 0 {
            std::thread::sleep(shutdown_linger());
        }
        // after the linger: anything queued before the stop has been sent and counted
        self.process.writer().flush();
        self.sent.report(&self.name);
        // ros2-client/RustDDS log "cannot remove entity" errors for entities removed after their event loop has
        // stopped; at teardown that is expected, so their messages are muted from here on.
        crate::bus::logging::mute_dependencies();
        self.process.writer().unregister(&self.drains);
        self.process.unwatch_remote(&self.remote);
        self.remote.clear();
        self.drains.clear();
        self.republish.clear();
        drop(self.ros.take());
        drop(self.shared.take());
    }
}

/// How long a node that published keeps its DDS writers after its last sample: RustDDS repairs a lost sample
/// after a NACK answered to a heartbeat, sent every 100 ms while samples are unacknowledged; dropping the writer
/// earlier would lose the last samples for a reader that missed them.
/// `CONTINUUM_SHUTDOWN_LINGER` (seconds, 0 ..= 60) overrides it, e.g. to give a recorder that fell behind
/// under load the time to catch up before the writers leave.
pub const SHUTDOWN_LINGER: Duration = Duration::from_millis(400);

/// Environment variable overriding [`SHUTDOWN_LINGER`], seconds in [0, 60].
pub const SHUTDOWN_LINGER_ENV: &str = "CONTINUUM_SHUTDOWN_LINGER";

fn shutdown_linger() -> Duration {
    match std::env::var(SHUTDOWN_LINGER_ENV) {
        Ok(v) => match v.trim().parse::<f64>() {
            Ok(s) if (0.0..=60.0).contains(&s) => Duration::from_secs_f64(s),
            _ => {
                log::warn!("{SHUTDOWN_LINGER_ENV} = {v:?} ignored: seconds in [0, 60]");
                SHUTDOWN_LINGER
            }
        },
        Err(_) => SHUTDOWN_LINGER,
    }
}

/// Environment variable: seconds (0 ..= 60) each publisher waits at creation (start-up, before the loop runs)
/// until at least one subscription is matched (then 100 ms more, for the others being matched at the same
/// time). With the recorder started first, the bag then holds every sample from the first one (volatile QoS
/// never delivers samples sent before a reader matched). Unset or 0: no wait.
pub const WAIT_FOR_SUBSCRIBER_ENV: &str = "CONTINUUM_WAIT_FOR_SUBSCRIBER";

fn wait_for_subscriber() -> Option<Duration> {
    let v = std::env::var(WAIT_FOR_SUBSCRIBER_ENV).ok()?;
    match v.trim().parse::<f64>() {
        Ok(s) if s > 0.0 && s <= 60.0 => Some(Duration::from_secs_f64(s)),
        Ok(0.0) => None,
        _ => {
            log::warn!("{WAIT_FOR_SUBSCRIBER_ENV} = {v:?} ignored: seconds in [0, 60]");
            None
        }
    }
}

/// Environment variable naming a file to which every node appends one JSON line at exit with its sent counts:
/// `{"node": "/shoulder_controller", "sent": {"/shoulder/actuator_commands": 60001, ...}}`.
pub const SENT_COUNTS_ENV: &str = "CONTINUUM_SENT_COUNTS";

/// Messages sent per topic by one node. Publishers register at creation (start-up, may allocate); each
/// successful publish is one relaxed atomic increment of its topic's counter, nothing more.
#[derive(Default)]
pub struct SentCounters {
    topics: Mutex<Vec<(String, Arc<AtomicU64>)>>,
}

impl std::fmt::Debug for SentCounters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SentCounters")
            .field("topics", &self.snapshot())
            .finish()
    }
}

impl SentCounters {
    /// The counter of `topic` (fully qualified); two publishers of one topic share it.
    pub fn register(&self, topic: &str) -> Arc<AtomicU64> {
        let mut t = self.topics.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, c)) = t.iter().find(|(n, _)| n == topic) {
            return c.clone();
        }
        let c = Arc::new(AtomicU64::new(0));
        t.push((topic.to_string(), c.clone()));
        c
    }

    /// `(topic, sent)` in registration order.
    pub fn snapshot(&self) -> Vec<(String, u64)> {
        self.topics
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .map(|(n, c)| (n.clone(), c.load(Ordering::Relaxed)))
            .collect()
    }

    /// All messages sent.
    pub fn total(&self) -> u64 {
        self.snapshot().iter().map(|(_, c)| c).sum()
    }

    /// The exit report of node `node` as one JSON object (see [`SENT_COUNTS_ENV`]).
    pub fn json(&self, node: &str) -> String {
        let sent: serde_json::Map<String, serde_json::Value> = self
            .snapshot()
            .into_iter()
            .map(|(t, c)| (t, serde_json::Value::from(c)))
            .collect();
        serde_json::json!({ "node": node, "sent": sent }).to_string()
    }

    /// Print `sent_counts {json}` on stdout and, when [`SENT_COUNTS_ENV`] is set, append the JSON line to that
    /// file (one `write` of one line with `O_APPEND`: the nodes of a launch can share the file).
    pub fn report(&self, node: &str) {
        use std::io::Write as _;
        let line = self.json(node);
        println!("sent_counts {line}");
        let _ = std::io::stdout().flush();
        if let Some(path) = std::env::var_os(SENT_COUNTS_ENV).filter(|p| !p.is_empty()) {
            let r = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&path)
                .and_then(|mut f| f.write_all(format!("{line}\n").as_bytes()));
            if let Err(e) = r {
                log::warn!(
                    "cannot append the sent counts to {}: {e}",
                    path.to_string_lossy()
                );
            }
        }
    }
}
