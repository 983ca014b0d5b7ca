//! Node setup on ros2-client with tokio: `--ros-args`, validated parameters served through the standard
//! parameter services, QoS, publishers and subscriptions, the spinner, signals and clean shutdown.
//!
//! Every node of ours is the same three steps (DESIGN.md): subscriptions run on tokio and hand their latest
//! validated value to the loop thread through [`Latest`]; the loop thread (see [`crate::bus::rt`]) reads,
//! calls the controller's `update()`, writes the command. This module owns everything around that.

use crate::bus::msgs::RosMessage;
use crate::bus::params::{ParamSpec, ParamTable, ParamValue};
use crate::bus::ros_args::RosArgs;
use crate::bus::rt::Latest;
use anyhow::{anyhow, Context as _};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    QosProfile, Subscription,
};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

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
/// recorder behind 7 real-time nodes on 2 cores) can still have resent, instead of 10 ms.
pub fn writer_qos() -> QosProfile {
    qos().history(ros2_client::qos::History::KeepLast { depth: 100 })
}

/// Discovery range from the standard ROS 2 variables: `ROS_AUTOMATIC_DISCOVERY_RANGE` = `LOCALHOST` | `SUBNET`
/// (`OFF` is treated as `LOCALHOST`), or the older `ROS_LOCALHOST_ONLY=1`. Unset, our nodes stay on
/// **localhost** — unlike ROS 2's SUBNET default — so a control graph never appears on a LAN by accident; set
/// `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET` to reach other machines.
pub fn localhost_only() -> bool {
    match std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
        .ok()
        .as_deref()
        .map(str::trim)
    {
        Some(r) if r.eq_ignore_ascii_case("SUBNET") => false,
        Some(r) if !r.is_empty() => true,
        _ => !matches!(
            std::env::var("ROS_LOCALHOST_ONLY").ok().as_deref(),
            Some("0")
        ),
    }
}

/// The DDS participant of a node on `domain_id`, on loopback only when [`localhost_only`].
pub fn dds_context(domain_id: u16) -> anyhow::Result<Context> {
    let err = |e: &dyn std::fmt::Debug| {
        anyhow!("cannot create the DDS participant on domain {domain_id}: {e:?}")
    };
    if localhost_only() {
        let dp = rustdds::DomainParticipantBuilder::new(domain_id)
            .with_only_networks([std::net::IpAddr::from([127, 0, 0, 1])])
            .build()
            .map_err(|e| err(&e))?;
        Context::from_domain_participant(dp).map_err(|e| err(&e))
    } else {
        Context::with_options(ContextOptions::new().domain_id(domain_id)).map_err(|e| err(&e))
    }
}

/// What a node is: its default name and its parameters.
pub struct NodeSpec {
    /// Default node name (overridden by `-r __node:=...`).
    pub default_name: &'static str,
    /// Declared parameters with types, defaults and allowed ranges.
    pub params: Vec<ParamSpec>,
    /// Cross-field check run on every start-up and every set (e.g. `force_min < force_max`).
    pub check: Option<crate::bus::params::ParamCheck>,
}

/// A loop thread's copy of some run-time parameters, re-read only when [`SharedParams::generation`] changed
/// (one atomic load per cycle otherwise); a read that fails or meets a set in progress keeps the previous values
/// and is tried again next cycle. No allocation unless `read` allocates.
#[derive(Debug, Clone, Copy)]
pub struct LiveParams<T: Copy> {
    generation: u64,
    /// The values in use.
    pub value: T,
}

impl<T: Copy> LiveParams<T> {
    /// Starts from `value` and reads on the first [`poll`](Self::poll).
    pub fn new(value: T) -> Self {
        Self {
            generation: u64::MAX,
            value,
        }
    }

    /// Re-reads with `read` if the parameters changed since the last successful read; returns the values.
    pub fn poll<E>(
        &mut self,
        params: &SharedParams,
        read: impl FnOnce(&ParamTable) -> Result<T, E>,
    ) -> T {
        let g = params.generation();
        if g != self.generation {
            if let Some(Ok(v)) = params.try_read(read) {
                self.value = v;
                self.generation = g;
            }
        }
        self.value
    }
}

/// Parameters shared between the parameter services (tokio side) and the loop thread.
///
/// Sets are validated against the specs and the cross-field check before anything changes; a successful set
/// bumps [`SharedParams::generation`], which the loop thread polls (one atomic load per cycle) to re-read
/// its gains with a non-blocking `try_lock`.
pub struct SharedParams {
    table: Mutex<ParamTable>,
    generation: AtomicU64,
}

impl SharedParams {
    /// Generation counter, incremented by every accepted set.
    pub fn generation(&self) -> u64 {
        self.generation.load(Ordering::Acquire)
    }
    /// Non-blocking access for the loop thread: `None` if a set is in progress right now (try again next cycle).
    pub fn try_read<R>(&self, f: impl FnOnce(&ParamTable) -> R) -> Option<R> {
        self.table.try_lock().ok().map(|t| f(&t))
    }
    /// Blocking access (start-up, tokio tasks).
    pub fn read<R>(&self, f: impl FnOnce(&ParamTable) -> R) -> R {
        f(&self.table.lock().unwrap_or_else(|e| e.into_inner()))
    }
    /// Validate a set on a copy of the table (nothing changes). Setting the current value is always accepted
    /// (ros2-client re-validates the declared values when the node is created, read-only ones included).
    fn check(&self, name: &str, value: ParamValue) -> Result<(), String> {
        if self.read(|t| t.get(name).map(|v| *v == value).unwrap_or(false)) {
            return Ok(());
        }
        let mut copy = self.read(|t| t.clone());
        copy.try_set(name, value).map_err(|e| e.to_string())
    }
    /// Validate and apply a set.
    pub fn set(&self, name: &str, value: ParamValue) -> Result<(), String> {
        let mut t = self.table.lock().unwrap_or_else(|e| e.into_inner());
        if t.get(name).map(|v| *v == value).unwrap_or(false) {
            return Ok(());
        }
        t.try_set(name, value).map_err(|e| e.to_string())?;
        self.generation.fetch_add(1, Ordering::AcqRel);
        Ok(())
    }
}

/// A running ROS 2 node of ours.
pub struct RosNode {
    /// Tokio runtime running the spinner, subscriptions and diagnostics (`None` only while dropping).
    runtime: Option<tokio::runtime::Runtime>,
    /// The ros2-client node (`None` only while dropping).
    node: Option<Node>,
    /// Parsed `--ros-args`.
    pub args: RosArgs,
    /// Validated parameters.
    pub params: Arc<SharedParams>,
    /// Set by SIGINT/SIGTERM; the loop thread sends its safe command and stops.
    pub shutdown: Arc<AtomicBool>,
    /// Messages sent per topic by this node's publishers (reported in `/diagnostics` and at exit).
    pub sent: Arc<SentCounters>,
    context: Context,
    name: String,
}

impl RosNode {
    /// Parse `argv` (without argv[0]), load and validate parameters (a bad one is an error naming it, its value
    /// and the allowed range), create the DDS participant on `ROS_DOMAIN_ID`, the node with parameter services,
    /// start the spinner and the signal handlers.
    pub fn start(spec: NodeSpec, argv: Vec<String>) -> anyhow::Result<RosNode> {
        let args = crate::bus::ros_args::parse(argv).map_err(|e| anyhow!("{e}"))?;
        crate::bus::logging::init(args.log_level.as_deref());
        let name = args
            .node_name
            .clone()
            .unwrap_or_else(|| spec.default_name.to_string());
        let ns = args.namespace.clone().unwrap_or_else(|| "/".to_string());
        let fqn = if ns == "/" {
            format!("/{name}")
        } else {
            format!("{ns}/{name}")
        };

        let mut table = ParamTable::new(spec.params).map_err(|e| anyhow!("node {fqn}: {e}"))?;
        if let Some(check) = spec.check {
            table = table
                .with_check(check)
                .map_err(|e| anyhow!("node {fqn}: {e}"))?;
        }
        table
            .apply_startup(&args.params_files, &args.params, &fqn)
            .map_err(|e| anyhow!("node {fqn}: {e}"))?;

        let domain_id = match std::env::var("ROS_DOMAIN_ID") {
            Ok(s) if !s.trim().is_empty() => s
                .trim()
                .parse::<u16>()
                .ok()
                .filter(|d| *d <= 232)
                .ok_or_else(|| anyhow!("ROS_DOMAIN_ID = {s:?} is not an integer in [0, 232]"))?,
            _ => 0,
        };
        // ros2-client warns when ROS_DISTRO is unset; we know which distribution we were built for.
        if std::env::var_os("ROS_DISTRO").is_none() {
            std::env::set_var(
                "ROS_DISTRO",
                if cfg!(feature = "kilted") {
                    "kilted"
                } else {
                    "jazzy"
                },
            );
        }
        let context = dds_context(domain_id)?;

        let shared = Arc::new(SharedParams {
            table: Mutex::new(table),
            generation: AtomicU64::new(0),
        });
        let mut options = NodeOptions::new()
            .enable_rosout(true)
            .start_parameter_services(true);
        for (pname, value) in shared.read(|t| {
            t.iter()
                .map(|(s, v)| (s.name.clone(), v.clone()))
                .collect::<Vec<_>>()
        }) {
            options = options.declare_parameter(&pname, value.into());
        }
        let v = shared.clone();
        let a = shared.clone();
        options = options
            .parameter_validator(Box::new(move |n, val| v.check(n, to_param(n, val)?)))
            .parameter_set_action(Box::new(move |n, val| a.set(n, to_param(n, val)?)));

        let node_name =
            NodeName::new(&ns, &name).map_err(|e| anyhow!("node name {ns}/{name}: {e:?}"))?;
        let mut node = context
            .clone()
            .new_node(node_name, options)
            .map_err(|e| anyhow!("cannot create node {fqn}: {e}"))?;

        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name(format!("{name}-io"))
            .enable_all()
            .build()
            .context("tokio runtime")?;
        let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
        runtime.spawn(async move {
            if let Err(e) = spinner.spin().await {
                log::error!("spinner stopped: {e:?}");
            }
        });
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
        log::info!("node {fqn} up on ROS_DOMAIN_ID {domain_id}");
        Ok(RosNode {
            node: Some(node),
            args,
            params: shared,
            shutdown,
            sent: Arc::new(SentCounters::default()),
            context,
            runtime: Some(runtime),
            name: fqn,
        })
    }

    /// Block the calling (main) thread until SIGINT/SIGTERM has been received.
    pub fn wait_for_shutdown(&self) {
        while !self.shutdown.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The tokio runtime of the node.
    pub fn rt(&self) -> &tokio::runtime::Runtime {
        self.runtime.as_ref().expect("runtime present until drop")
    }
    /// The ros2-client node.
    pub fn ros(&self) -> &Node {
        self.node.as_ref().expect("node present until drop")
    }
    fn ros_mut(&mut self) -> &mut Node {
        self.node.as_mut().expect("node present until drop")
    }

    /// The DDS context (participant) of the node.
    pub fn context(&self) -> &Context {
        &self.context
    }

    /// Fully qualified node name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Resolve a topic name: remaps, then the node namespace for relative names.
    pub fn topic_name(&self, topic: &str) -> anyhow::Result<String> {
        self.args
            .resolve_topic(topic)
            .map_err(|e| anyhow!("topic {topic}: {e}"))
    }

    fn topic<M: RosMessage>(&self, topic: &str) -> anyhow::Result<rustdds::Topic> {
        self.topic_of_type(topic, M::PACKAGE, M::NAME)
    }

    /// The DDS topic of ROS topic `topic` (resolved) with type `package/msg/name`.
    pub fn topic_of_type(
        &self,
        topic: &str,
        package: &str,
        name: &str,
    ) -> anyhow::Result<rustdds::Topic> {
        let full = self.topic_name(topic)?;
        let n = Name::parse(&full).map_err(|e| anyhow!("topic name {full}: {e:?}"))?;
        self.ros()
            .create_topic(&n, MessageTypeName::new(package, name), &qos())
            .map_err(|e| anyhow!("topic {full}: {e:?}"))
    }

    /// A publisher with [`qos`], counting the messages it sends (see [`SentCounters`]).
    pub fn publisher<M: RosMessage>(&mut self, topic: &str) -> anyhow::Result<CountedPublisher<M>> {
        let t = self.topic::<M>(topic)?;
        let full = self.topic_name(topic)?;
        let inner = self
            .ros_mut()
            .create_publisher::<M>(&t, Some(writer_qos()))
            .map_err(|e| anyhow!("publisher {topic}: {e:?}"))?;
        if let Some(wait) = wait_for_subscriber() {
            // start-up only: record from the first sample (see WAIT_FOR_SUBSCRIBER_ENV)
            let deadline = Instant::now() + wait;
            while inner.get_subscription_count(self.ros()) == 0 && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(5));
            }
            if inner.get_subscription_count(self.ros()) == 0 {
                log::warn!(
                    "{full}: no subscriber matched within {:.1} s",
                    wait.as_secs_f64()
                );
            } else {
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        Ok(CountedPublisher {
            inner: Some(inner),
            sent: self.sent.register(&full),
            node: self.sent.clone(),
        })
    }

    /// A subscription with [`qos`].
    pub fn subscription<M: RosMessage>(&mut self, topic: &str) -> anyhow::Result<Subscription<M>> {
        let t = self.topic::<M>(topic)?;
        self.ros_mut()
            .create_subscription::<M>(&t, Some(qos()))
            .map_err(|e| anyhow!("subscription {topic}: {e:?}"))
    }

    /// Subscribe and run `handle` on every message, on tokio. `handle` validates the message and stores it
    /// into a [`Latest`] slot for the loop thread (or counts it as dropped).
    pub fn spawn_subscription<M, F>(&mut self, topic: &str, mut handle: F) -> anyhow::Result<()>
    where
        M: RosMessage,
        F: FnMut(M, ros2_client::MessageInfo) + Send + 'static,
    {
        use futures::StreamExt;
        let sub = self.subscription::<M>(topic)?;
        let topic = self.topic_name(topic)?;
        let shutdown = self.shutdown.clone();
        self.rt().spawn(async move {
            let stream = sub.async_stream();
            futures::pin_mut!(stream);
            while let Some(item) = stream.next().await {
                match item {
                    Ok((msg, info)) => handle(msg, info),
                    Err(e) => log::warn!("{topic}: read error {e:?}"),
                }
                if shutdown.load(Ordering::Relaxed) {
                    break;
                }
            }
        });
        Ok(())
    }
}

fn to_param(name: &str, v: &ros2_client::ParameterValue) -> Result<ParamValue, String> {
    ParamValue::try_from(v.clone())
        .map_err(|_| format!("parameter `{name}` cannot be unset (NOT_SET)"))
}

impl Drop for RosNode {
    /// Orderly exit: stop the spinner, end the tokio tasks (and the subscriptions they own), report the sent
    /// counts, linger [`SHUTDOWN_LINGER`] so reliable readers can acknowledge (or have repaired) the last
    /// samples, then drop the node and with it the DDS participant, so peers see the node leave.
    fn drop(&mut self) {
        self.shutdown.store(true, Ordering::SeqCst);
        // ros2-client/RustDDS log "cannot remove entity" errors for entities removed after their event loop
        // has stopped; at teardown that is expected, so their messages are muted from here on.
        crate::bus::logging::mute_dependencies();
        if let Some(n) = &self.node {
            n.stop_spinner();
        }
        std::thread::sleep(Duration::from_millis(30));
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_millis(200));
        }
        // Nothing publishes any more (the loop thread was joined before, the diagnostics task just ended).
        self.sent.report(&self.name);
        if self.sent.total() > 0 {
            std::thread::sleep(shutdown_linger());
        }
        self.sent.release_retired();
        drop(self.node.take());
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
    /// Publishers dropped by their owners (e.g. a loop thread that ended), kept until the node's exit linger is
    /// over: dropping a DDS writer discards the samples its reliable readers have not acknowledged yet.
    retired: Mutex<Vec<Box<dyn Send>>>,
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

    /// Drop the retired publishers (after the exit linger).
    pub fn release_retired(&self) {
        self.retired
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clear();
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

/// A [`Publisher`] that counts what it sends (a successful `publish` is one relaxed atomic increment).
/// Dereferences to the ros2-client publisher for everything else (`guid`, matched subscriptions, ...).
/// Dropping it retires the writer to its node, which drops it after the exit linger (see [`SentCounters`]).
pub struct CountedPublisher<M: RosMessage + 'static> {
    inner: Option<Publisher<M>>,
    sent: Arc<AtomicU64>,
    node: Arc<SentCounters>,
}

impl<M: RosMessage + 'static> Drop for CountedPublisher<M> {
    fn drop(&mut self) {
        if let Some(p) = self.inner.take() {
            self.node
                .retired
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .push(Box::new(p));
        }
    }
}

impl<M: RosMessage + 'static> CountedPublisher<M> {
    fn writer(&self) -> &Publisher<M> {
        self.inner.as_ref().expect("a live publisher")
    }

    /// Publish (never blocks: a full send window is an error); counted when accepted.
    pub fn publish(&self, message: M) -> ros2_client::WriteResult<(), M> {
        let r = self.writer().publish(message);
        if r.is_ok() {
            self.sent.fetch_add(1, Ordering::Relaxed);
        }
        r
    }

    /// [`Publisher::async_publish`], counted when accepted.
    pub async fn async_publish(&self, message: M) -> ros2_client::WriteResult<(), M> {
        let r = self.writer().async_publish(message).await;
        if r.is_ok() {
            self.sent.fetch_add(1, Ordering::Relaxed);
        }
        r
    }

    /// Messages this topic's publishers of the node have sent so far.
    pub fn sent(&self) -> u64 {
        self.sent.load(Ordering::Relaxed)
    }
}

impl<M: RosMessage + 'static> std::ops::Deref for CountedPublisher<M> {
    type Target = Publisher<M>;
    fn deref(&self) -> &Publisher<M> {
        self.writer()
    }
}

/// A throttled warning: at most one line per `every`, with the number of suppressed repeats.
pub struct Throttle {
    every: Duration,
    last: Mutex<Option<Instant>>,
    suppressed: AtomicU64,
}

impl Throttle {
    /// Warn at most once per `every`.
    pub fn new(every: Duration) -> Throttle {
        Throttle {
            every,
            last: Mutex::new(None),
            suppressed: AtomicU64::new(0),
        }
    }
    /// Log `msg()` unless throttled (the closure only runs when a line is printed).
    pub fn warn(&self, msg: impl FnOnce() -> String) {
        let now = Instant::now();
        let Ok(mut last) = self.last.try_lock() else {
            self.suppressed.fetch_add(1, Ordering::Relaxed);
            return;
        };
        if last.is_some_and(|l| now.duration_since(l) < self.every) {
            self.suppressed.fetch_add(1, Ordering::Relaxed);
            return;
        }
        *last = Some(now);
        let n = self.suppressed.swap(0, Ordering::Relaxed);
        if n > 0 {
            log::warn!("{} ({n} similar suppressed)", msg());
        } else {
            log::warn!("{}", msg());
        }
    }
}

/// Keep `Latest` in the public API of this module for node code.
pub type Slot<T> = Latest<T>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::params::{ParamSpec, ParamValue};

    fn shared() -> SharedParams {
        SharedParams {
            table: Mutex::new(
                ParamTable::new(vec![
                    ParamSpec::double("command_timeout", 0.05, 0.0..=10.0, "s"),
                    ParamSpec::bool("simulate_disconnect", false, "flag"),
                ])
                .unwrap(),
            ),
            generation: AtomicU64::new(0),
        }
    }

    /// Reads on the first poll, then only after a set; a failing read keeps the values in use; a set in progress
    /// (the table locked) keeps them too and the read is retried next poll.
    #[test]
    fn live_params_reread_only_after_a_set() {
        let p = shared();
        let mut reads = 0;
        let mut live = LiveParams::new((Duration::ZERO, true));
        let poll = |live: &mut LiveParams<(Duration, bool)>, reads: &mut i32| {
            live.poll(&p, |t| {
                *reads += 1;
                crate::bus::nodes::hardware_live(t)
            })
        };
        assert_eq!(
            poll(&mut live, &mut reads),
            (Duration::from_millis(50), false)
        );
        assert_eq!(
            poll(&mut live, &mut reads),
            (Duration::from_millis(50), false)
        );
        assert_eq!(reads, 1, "no re-read without a set");
        p.set("simulate_disconnect", ParamValue::Bool(true))
            .unwrap();
        {
            let _held = p.table.lock().unwrap(); // a set in progress
            assert!(!poll(&mut live, &mut reads).1);
        }
        assert!(poll(&mut live, &mut reads).1);
        assert_eq!(reads, 2);
        p.set("command_timeout", ParamValue::Double(0.2)).unwrap();
        let kept = live.poll(&p, |_| Err::<(Duration, bool), ()>(()));
        assert_eq!(
            kept,
            (Duration::from_millis(50), true),
            "a failed read keeps the values"
        );
        assert_eq!(poll(&mut live, &mut reads).0, Duration::from_millis(200));
    }
}
