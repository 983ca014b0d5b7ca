//! Helpers for multi-process tests over real DDS on loopback: start our node binaries on a private
//! `ROS_DOMAIN_ID`, subscribe from the test process with ros2-client, kill everything on drop.
#![allow(dead_code)]

use continuum_control::bus::msgs::RosMessage;
use continuum_control::bus::node::qos;
use ros2_client::{MessageTypeName, Name, Node, NodeName, NodeOptions};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::{Duration, Instant};

static NEXT: AtomicU16 = AtomicU16::new(0);

/// A domain id private to this test: spread by process id, then by test.
/// Domains stay ≤ 101 so that DDS ports (7400 + 250·domain + …) stay below Linux's ephemeral port range.
pub fn private_domain() -> u16 {
    let base = (std::process::id() % 30) as u16 * 3;
    1 + (base + NEXT.fetch_add(1, Ordering::SeqCst)) % 100
}

/// Child processes killed (SIGINT, then SIGKILL) when dropped.
pub struct Procs {
    pub children: Vec<(String, Child)>,
    pub domain: u16,
    /// Children sent SIGINT by [`Procs::interrupt_nowait`], reaped on drop.
    pub stopping: Vec<Child>,
}

impl Procs {
    pub fn new(domain: u16) -> Procs {
        Procs {
            children: vec![],
            domain,
            stopping: vec![],
        }
    }
    /// Start `bin` (a cargo binary of this package) with `args`.
    pub fn spawn(&mut self, name: &str, bin: &str, args: &[&str]) {
        let child = Command::new(bin)
            .args(args)
            .env("ROS_DOMAIN_ID", self.domain.to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {bin}: {e}"));
        self.children.push((name.to_string(), child));
    }
    /// SIGINT one child without waiting for it to exit (a node lingers a while on exit, see
    /// `bus::node::SHUTDOWN_LINGER`: a test that must watch the topics meanwhile cannot block); reaped on drop.
    #[allow(dead_code)]
    pub fn interrupt_nowait(&mut self, name: &str) {
        if let Some(i) = self.children.iter().position(|(n, _)| n == name) {
            let (_, c) = self.children.remove(i);
            unsafe { libc::kill(c.id() as i32, libc::SIGINT) };
            self.stopping.push(c);
        }
    }
    /// Wait until every child sent SIGINT by [`Procs::interrupt_nowait`] has exited (a condition: its loop has
    /// ended and it has left the domain), at most `timeout`; true if they all did.
    #[allow(dead_code)]
    pub fn wait_stopping(&mut self, timeout: Duration) -> bool {
        let t0 = Instant::now();
        loop {
            if self
                .stopping
                .iter_mut()
                .all(|c| matches!(c.try_wait(), Ok(Some(_))))
            {
                return true;
            }
            if t0.elapsed() >= timeout {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    /// SIGINT one child and wait for it (up to 5 s); returns its exit status code.
    pub fn interrupt(&mut self, name: &str) -> Option<i32> {
        let i = self.children.iter().position(|(n, _)| n == name)?;
        let (_, mut c) = self.children.remove(i);
        unsafe { libc::kill(c.id() as i32, libc::SIGINT) };
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(st)) = c.try_wait() {
                return st.code();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = c.kill();
        let _ = c.wait();
        None
    }
    /// Panic if a child has exited.
    pub fn assert_alive(&mut self) {
        for (n, c) in self.children.iter_mut() {
            if let Ok(Some(st)) = c.try_wait() {
                panic!("node {n} exited: {st}");
            }
        }
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for c in self.stopping.iter_mut() {
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(5) {
                if let Ok(Some(_)) = c.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
        for (_, c) in self.children.iter_mut() {
            unsafe { libc::kill(c.id() as i32, libc::SIGINT) };
        }
        let t0 = Instant::now();
        for (_, c) in self.children.iter_mut() {
            while t0.elapsed() < Duration::from_secs(3) {
                if let Ok(Some(_)) = c.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A ros2-client node of the test process on `domain`.
pub fn test_node(domain: u16, name: &str) -> Node {
    let ctx = continuum_control::bus::node::dds_context(domain).expect("DDS participant");
    ctx.new_node(
        NodeName::new("/", name).unwrap(),
        NodeOptions::new().enable_rosout(false),
    )
    .expect("node")
}

/// Subscribe with our QoS.
pub fn subscribe<M: RosMessage>(node: &mut Node, topic: &str) -> ros2_client::Subscription<M> {
    subscribe_with(node, topic, qos())
}

/// Subscribe to `topic` (created with our QoS) with reader QoS `reader`.
fn subscribe_with<M: RosMessage>(
    node: &mut Node,
    topic: &str,
    reader: ros2_client::QosProfile,
) -> ros2_client::Subscription<M> {
    let t = node
        .create_topic(
            &Name::parse(topic).unwrap(),
            MessageTypeName::new(M::PACKAGE, M::NAME),
            &qos(),
        )
        .unwrap();
    node.create_subscription::<M>(&t, Some(reader)).unwrap()
}

/// [`subscribe`] with a reader history that holds every sample of a whole run (100 000): for a test that checks
/// that no sample of a stream is missing, so that its own thread being descheduled on a loaded machine for more than
/// 10 samples (the depth of [`qos`]) does not make a gap the product did not make.
pub fn subscribe_every<M: RosMessage>(
    node: &mut Node,
    topic: &str,
) -> ros2_client::Subscription<M> {
    subscribe_with(
        node,
        topic,
        qos().history(ros2_client::qos::History::KeepLast { depth: 100_000 }),
    )
}

/// Publish with our QoS.
pub fn publisher<M: RosMessage>(node: &mut Node, topic: &str) -> ros2_client::Publisher<M> {
    let t = node
        .create_topic(
            &Name::parse(topic).unwrap(),
            MessageTypeName::new(M::PACKAGE, M::NAME),
            &qos(),
        )
        .unwrap();
    node.create_publisher::<M>(&t, Some(qos())).unwrap()
}

/// Take messages until `f` returns true or `timeout` passes; returns whether `f` succeeded.
pub fn take_until<M: RosMessage>(
    sub: &ros2_client::Subscription<M>,
    timeout: Duration,
    mut f: impl FnMut(M) -> bool,
) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        match sub.take() {
            Ok(Some((m, _))) => {
                if f(m) {
                    return true;
                }
            }
            _ => std::thread::sleep(Duration::from_micros(300)),
        }
    }
    false
}

/// Path of the repo's config dir.
pub fn config(file: &str) -> String {
    format!("{}/config/{file}", env!("CARGO_MANIFEST_DIR"))
}

/// A ros2-client node of the test process on `domain`, with its context (to look at discovery).
pub fn test_node_ctx(domain: u16, name: &str) -> (ros2_client::Context, Node) {
    let ctx = continuum_control::bus::node::dds_context(domain).expect("DDS participant");
    let node = ctx
        .new_node(
            NodeName::new("/", name).unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .expect("node");
    (ctx, node)
}

/// Waits until discovery knows a writer of ROS topic `topic` (absolute) from another participant; returns whether
/// one appeared within `timeout` (a condition, not a fixed sleep).
pub fn wait_for_writer(ctx: &ros2_client::Context, topic: &str, timeout: Duration) -> bool {
    use rustdds::RTPSEntity as _;
    let dds = format!("rt{topic}");
    let dp = ctx.domain_participant();
    let own = dp.guid().prefix;
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if dp.discovered_writers().iter().any(|w| {
            w.publication_topic_data.topic_name == dds
                && w.writer_proxy.remote_writer_guid.prefix != own
        }) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

/// Waits until discovery knows a reader of ROS topic `topic` (absolute) from another participant.
pub fn wait_for_reader(ctx: &ros2_client::Context, topic: &str, timeout: Duration) -> bool {
    use rustdds::RTPSEntity as _;
    let dds = format!("rt{topic}");
    let dp = ctx.domain_participant();
    let own = dp.guid().prefix;
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if dp.discovered_readers().iter().any(|r| {
            *r.subscription_topic_data.topic_name() == dds
                && r.reader_proxy.remote_reader_guid.prefix != own
        }) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

/// A parameter of node `node` in the repo's `config/{file}` (ROS parameter YAML): the node's own
/// `ros__parameters` first, then those of `/**`; panics if neither sets it. For a test to judge by the value the
/// product runs with instead of a copy of it.
pub fn config_param(file: &str, node: &str, key: &str) -> yaml_serde::Value {
    let path = config(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let doc: yaml_serde::Value =
        yaml_serde::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    [node, "/**"]
        .iter()
        .find_map(|n| doc.get(n)?.get("ros__parameters")?.get(key).cloned())
        .unwrap_or_else(|| panic!("{path}: no parameter {key} for {node}"))
}

/// [`config_param`] as a number.
pub fn config_f64(file: &str, node: &str, key: &str) -> f64 {
    config_param(file, node, key)
        .as_f64()
        .unwrap_or_else(|| panic!("config/{file}: {node}.{key} is not a number"))
}
