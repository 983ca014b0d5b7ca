//! The `foxglove_bridge` node: a live view of our topics in Foxglove, over the Foxglove WebSocket protocol
//! (the official `foxglove` SDK's server, subprotocol `foxglove.sdk.v1`/`v1.1`).
//!
//! `foxglove_bridge [--listen [ADDR:]PORT] [--topics t1,t2,...] [--backlog N] [--ros-args ...]`
//! (also `continuum foxglove ...`, and `continuum launch SYSTEM --foxglove [[ADDR:]PORT]` adds it to a launch).
//! Then open Foxglove → *Open connection* → *Foxglove WebSocket* → `ws://localhost:8765`.
//!
//! # Channels
//! One channel per topic of the recorder's list ([`recorder::DEFAULT_TOPICS`], or `--topics` in the recorder's
//! syntax, [`recorder::requested_topics`]), resolved against the node's namespace like the recorder's, advertised
//! at start-up with message encoding `cdr` and a `ros2msg` schema named `pkg/msg/Type` whose text is the type's
//! `.msg` with its dependencies ([`defs::full_definition`], the definition the recorder writes into a bag).
//! Each message is the serialized CDR exactly as received from DDS (4-byte encapsulation header + payload, as
//! rosbag2 and Foxglove's ROS 2 bridge send it), logged with the time it was received.
//!
//! # Lazy subscriptions: nothing when nobody looks
//! No DDS reader exists until a client subscribes to a channel: the server's listener
//! ([`ServerListener::on_subscribe`]) tells a manager task, which creates the topic's reader on the first
//! subscription and drops it (reader and its task) when the last client unsubscribes or disconnects. With no
//! client connected the bridge is a DDS participant (discovery only) and an idle TCP listener; without
//! `--foxglove` it does not exist.
//!
//! # A slow client loses samples, never slows a publisher
//! - The readers are **best effort** (keep-last [`recorder::reader_depth`]): a reliable writer keeps no repair
//!   state for them and never waits for their acknowledgements, so nothing the bridge does reaches back to a
//!   publisher's send window.
//! - A reader task only copies the bytes and logs them to the SDK, which puts them in each subscribed
//!   client's bounded outbox (`--backlog` messages, default [`DEFAULT_BACKLOG`]) without waiting; when a
//!   client's outbox is full the oldest message in it is dropped. A client that stops reading stalls only its
//!   own socket task; the other clients and the readers go on.
//!
//! # Why a node of its own (not the launcher process)
//! The launcher's job is supervision (start, restart, signal, shut down); it stays small and must not fail
//! because a browser misbehaves. A separate process gets the bridge's cost (its participant, its TCP server,
//! copies per sample) only when asked for, keeps it out of the control processes, can be run on its own
//! against a system that is already running (`continuum foxglove`), and is added by the launcher exactly like
//! `--record` adds the recorder.
//!
//! Bad client input (malformed JSON, unknown ops or channels, binary garbage) is handled inside the SDK: it is
//! answered or the connection dropped, never a panic here; the SDK reports through `tracing`, which this
//! process does not print (turning on `tracing`'s `log` feature would also route ros2-client's events into
//! every node's log).
//!
//! Output: one line `foxglove_listening {"url": "ws://ADDR:PORT", "port": PORT}` on stdout once the server
//! listens (with `--listen 0` the port is chosen by the OS), and at shutdown one line
//! `foxglove_counts {"forwarded": {topic: n}, ...}`: the samples read from DDS and handed to the clients'
//! outboxes, per topic.

use crate::bus::node::{qos, NodeCore};
use crate::bus::process::Process;
use crate::bus::record::defs;
use crate::bus::record::recorder::{self, raw_reader, raw_topic, RawCdr};
use anyhow::{anyhow, Context as _};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{ChannelBuilder, RawChannel, Schema, WebSocketServer};
use futures::StreamExt;
use std::collections::HashMap;
use std::io::Write as _;
use std::net::IpAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use tokio::sync::mpsc::{unbounded_channel, UnboundedSender};

/// Default address of the server: localhost only (a live view of the robot is not put on a LAN by accident).
pub const DEFAULT_HOST: &str = "127.0.0.1";
/// Default port: Foxglove's default WebSocket port.
pub const DEFAULT_PORT: u16 = 8765;
/// Default outbox of each client, messages (`--backlog`): 4 s of one 1 kHz topic.
pub const DEFAULT_BACKLOG: usize = 4096;
/// Allowed `--backlog` range.
pub const BACKLOG_RANGE: std::ops::RangeInclusive<usize> = 16..=1_000_000;

/// Usage line.
pub const USAGE: &str =
    "foxglove_bridge [--listen [ADDR:]PORT] [--topics t1,t2,...] [--backlog N] [--ros-args ...]";

/// Where the server listens.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Listen {
    /// IP address or `localhost`, without brackets.
    pub host: String,
    /// TCP port; 0 lets the OS choose one.
    pub port: u16,
}

impl Default for Listen {
    fn default() -> Self {
        Listen {
            host: DEFAULT_HOST.into(),
            port: DEFAULT_PORT,
        }
    }
}

impl std::fmt::Display for Listen {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.host.contains(':') {
            write!(f, "[{}]:{}", self.host, self.port)
        } else {
            write!(f, "{}:{}", self.host, self.port)
        }
    }
}

/// Parse `[ADDR:]PORT`: `8765` (on [`DEFAULT_HOST`]), `0.0.0.0:8765`, `localhost:8765`, `[::1]:8765`.
/// `flag` names the option in the error (`--listen`, `--foxglove`).
pub fn parse_listen(s: &str, flag: &str) -> Result<Listen, String> {
    let err = || {
        format!(
            "`{flag}` = {s:?}: expected [ADDR:]PORT, PORT an integer in [0, 65535] (0: any free port) and ADDR \
             an IP address (127.0.0.1, 0.0.0.0, [::1]) or localhost; default {DEFAULT_HOST}:{DEFAULT_PORT}"
        )
    };
    let s = s.trim();
    let (host, port) = match s.rsplit_once(':') {
        None => (DEFAULT_HOST.to_string(), s),
        Some((h, p)) => {
            let h = if let Some(inner) = h.strip_prefix('[') {
                inner.strip_suffix(']').ok_or_else(err)?.to_string()
            } else if h.contains(':') {
                return Err(err()); // an IPv6 address needs brackets
            } else {
                h.to_string()
            };
            if h != "localhost" && h.parse::<IpAddr>().is_err() {
                return Err(err());
            }
            (h, p)
        }
    };
    let port = port.parse::<u16>().map_err(|_| err())?;
    Ok(Listen { host, port })
}

/// Command line of the bridge (outside `--ros-args`).
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeArgs {
    /// Listen address (`--listen`, default `127.0.0.1:8765`).
    pub listen: Listen,
    /// Topics (`--topics`, the recorder's syntax); `None` = all of [`recorder::DEFAULT_TOPICS`].
    pub topics: Option<Vec<String>>,
    /// Outbox per client, messages (`--backlog`, [`BACKLOG_RANGE`]).
    pub backlog: usize,
}

/// Parse the bridge's own arguments (those outside `--ros-args`).
pub fn parse_args(args: &[String]) -> anyhow::Result<BridgeArgs> {
    let mut listen = Listen::default();
    let mut topics = None;
    let mut backlog = DEFAULT_BACKLOG;
    use crate::bus::record::recorder::{count_in, for_each_flag, topic_list};
    for_each_flag(args, USAGE, |flag, value| {
        match flag {
            "--listen" => listen = parse_listen(&value()?, "--listen").map_err(|e| anyhow!(e))?,
            "--topics" => topics = Some(topic_list(&value()?)?),
            "--backlog" => backlog = count_in(&value()?, "--backlog", BACKLOG_RANGE)?,
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(BridgeArgs {
        listen,
        topics,
        backlog,
    })
}

/// A subscription change reported by the server's listener to the manager task.
#[derive(Debug, Clone, Copy)]
enum Change {
    Subscribe(u64),
    Unsubscribe(u64),
}

/// The server's listener: forwards subscription changes to the manager without blocking the client's task.
struct Listener {
    tx: UnboundedSender<Change>,
}

impl ServerListener for Listener {
    fn on_subscribe(&self, _client: Client, channel: ChannelView) {
        let _ = self.tx.send(Change::Subscribe(channel.id().into()));
    }
    fn on_unsubscribe(&self, _client: Client, channel: ChannelView) {
        let _ = self.tx.send(Change::Unsubscribe(channel.id().into()));
    }
}

/// One advertised topic.
struct Bridged {
    name: String,
    type_name: String,
    dds_topic: rustdds::Topic,
    channel: Arc<RawChannel>,
    forwarded: Arc<AtomicU64>,
    /// Client subscriptions to this channel.
    subscribers: usize,
    /// The reader task while `subscribers > 0`.
    task: Option<tokio::task::JoinHandle<()>>,
}

/// Run the bridge node (`argv` without `argv[0]`) until SIGINT/SIGTERM; see the module doc.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    let process = Process::start()?;
    let mut node = NodeCore::start(&process, "foxglove_bridge", vec![], None, argv)?;
    let args = parse_args(&node.args.user_args)?;
    let requested = recorder::requested_topics(args.topics.as_deref())?;
    let ctx = foxglove::Context::new();
    let mut topics: Vec<Bridged> = Vec::new();
    for (name, ty) in &requested {
        let full = node.topic_name(name)?;
        if topics.iter().any(|t| t.name == full) {
            continue;
        }
        let ty = defs::canonical(ty);
        let text = defs::full_definition(&ty).map_err(|e| anyhow!("topic {full}: {e}"))?;
        let channel = ChannelBuilder::new(full.clone())
            .message_encoding("cdr")
            .schema(Schema::new(ty.clone(), "ros2msg", text.into_bytes()))
            .context(&ctx)
            .build_raw()
            .map_err(|e| anyhow!("channel {full}: {e}"))?;
        let dds_topic = raw_topic(&mut node, &full, &ty)?;
        topics.push(Bridged {
            name: full,
            type_name: ty,
            dds_topic,
            channel,
            forwarded: Arc::new(AtomicU64::new(0)),
            subscribers: 0,
            task: None,
        });
    }
    let subscriber = node
        .context()
        .domain_participant()
        .create_subscriber(&rustdds::QosPolicies::from(&qos()))
        .map_err(|e| anyhow!("DDS subscriber: {e:?}"))?;

    let (tx, mut rx) = unbounded_channel::<Change>();
    let server = WebSocketServer::new()
        .name("continuum_control")
        .bind(args.listen.host.clone(), args.listen.port)
        .context(&ctx)
        .listener(Arc::new(Listener { tx }))
        .message_backlog_size(args.backlog)
        .tokio_runtime(node.rt().handle());
    let handle = node
        .rt()
        .block_on(server.start())
        .with_context(|| format!("cannot listen on {} (`--listen`)", args.listen))?;
    let port = handle.port();
    let shown = Listen {
        host: args.listen.host.clone(),
        port,
    };
    println!(
        "foxglove_listening {}",
        serde_json::json!({"url": format!("ws://{shown}"), "port": port})
    );
    let _ = std::io::stdout().flush();
    log::info!(
        "Foxglove WebSocket server on ws://{shown}: {} channels, a reader per topic only while a client subscribes",
        topics.len()
    );

    let by_id: HashMap<u64, usize> = topics
        .iter()
        .enumerate()
        .map(|(i, t)| (u64::from(t.channel.id()), i))
        .collect();
    let forwarded: Vec<(String, Arc<AtomicU64>)> = topics
        .iter()
        .map(|t| (t.name.clone(), t.forwarded.clone()))
        .collect();
    // The manager: creates a topic's reader on its first subscription, drops it after the last.
    let manager = node.rt().spawn(async move {
        while let Some(change) = rx.recv().await {
            let (id, subscribe) = match change {
                Change::Subscribe(id) => (id, true),
                Change::Unsubscribe(id) => (id, false),
            };
            let Some(&i) = by_id.get(&id) else {
                continue;
            };
            let t = &mut topics[i];
            if subscribe {
                t.subscribers += 1;
                if t.task.is_none() {
                    let reader_qos = qos().reliability_best_effort().history(
                        ros2_client::qos::History::KeepLast {
                            depth: recorder::reader_depth(&t.type_name),
                        },
                    );
                    match raw_reader(&subscriber, &t.dds_topic, &reader_qos) {
                        Ok(reader) => {
                            let (channel, forwarded, name) =
                                (t.channel.clone(), t.forwarded.clone(), t.name.clone());
                            t.task = Some(tokio::spawn(async move {
                                let stream = reader.as_async_stream();
                                futures::pin_mut!(stream);
                                while let Some(item) = stream.next().await {
                                    match item {
                                        Ok(dcc) => {
                                            let RawCdr(data) = dcc.into_value();
                                            channel.log(&data);
                                            forwarded.fetch_add(1, Ordering::Relaxed);
                                        }
                                        Err(e) => log::warn!("{name}: read error {e:?}"),
                                    }
                                }
                            }));
                            log::info!("{}: first client subscribed, reading", t.name);
                        }
                        Err(e) => log::warn!("{}: cannot create its reader: {e}", t.name),
                    }
                }
            } else if t.subscribers > 0 {
                t.subscribers -= 1;
                if t.subscribers == 0 {
                    if let Some(task) = t.task.take() {
                        task.abort(); // drops the reader
                        log::info!("{}: last client gone, reader dropped", t.name);
                    }
                }
            }
        }
        for t in &mut topics {
            if let Some(task) = t.task.take() {
                task.abort();
            }
        }
    });

    process.wait_for_shutdown();
    log::info!("stopping the Foxglove server");
    let shutdown = handle.stop();
    let _ = node.rt().block_on(async {
        tokio::time::timeout(std::time::Duration::from_secs(2), shutdown.wait()).await
    });
    manager.abort();
    let counts: serde_json::Map<String, serde_json::Value> = forwarded
        .iter()
        .map(|(n, c)| (n.clone(), c.load(Ordering::Relaxed).into()))
        .collect();
    println!(
        "foxglove_counts {}",
        serde_json::json!({"forwarded": counts, "url": format!("ws://{shown}")})
    );
    let _ = std::io::stdout().flush();
    drop(node);
    drop(process);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn listen_forms() {
        let l = |s| parse_listen(s, "--foxglove");
        assert_eq!(l("8765").unwrap(), Listen::default());
        assert_eq!(l("0").unwrap().port, 0);
        assert_eq!(
            l("0.0.0.0:9000").unwrap(),
            Listen {
                host: "0.0.0.0".into(),
                port: 9000
            }
        );
        assert_eq!(l("localhost:1").unwrap().host, "localhost");
        let v6 = l("[::1]:8765").unwrap();
        assert_eq!(v6.host, "::1");
        assert_eq!(v6.to_string(), "[::1]:8765");
        for bad in [
            "",
            "65536",
            "-1",
            "x",
            "::1:8765",
            "[::1:8765",
            "host:80",
            "1.2.3:80",
            ":80",
        ] {
            let e = l(bad).unwrap_err();
            assert!(e.contains("--foxglove") && e.contains("[0, 65535]"), "{e}");
        }
    }

    #[test]
    fn args() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let a = parse_args(&[]).unwrap();
        assert_eq!(a.listen, Listen::default());
        assert_eq!(a.backlog, DEFAULT_BACKLOG);
        let a = parse_args(&s(&[
            "--listen=0",
            "--topics",
            "/a:std_msgs/msg/Float64",
            "--backlog",
            "64",
        ]))
        .unwrap();
        assert_eq!(a.listen.port, 0);
        assert_eq!(a.backlog, 64);
        assert_eq!(a.topics.unwrap(), vec!["/a:std_msgs/msg/Float64"]);
        let e = parse_args(&s(&["--backlog", "3"])).unwrap_err().to_string();
        assert!(
            e.contains("--backlog") && e.contains("[16, 1000000]"),
            "{e}"
        );
        assert!(parse_args(&s(&["--bogus"])).is_err());
    }
}
