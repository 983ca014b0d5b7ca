//! The `recorder` node: subscribes to a set of topics and writes every message, as the serialized CDR bytes it
//! received, into a rosbag2 bag ([`crate::bus::record::bag`]).
//!
//! `recorder --output DIR [--topics t1,t2,...] [--queue N] [--drain SECONDS] [--ros-args ...]`
//! (also `continuum record ...`). Topics are resolved like our nodes' (`-r __ns:=/x` records `/x/shoulder/...`);
//! a topic outside [`DEFAULT_TOPICS`] is given as `name:pkg/msg/Type` (the type must be embedded,
//! [`crate::bus::record::defs`]).
//!
//! Never blocks a publisher: the readers are reliable and volatile like our writers (so they match them and
//! acknowledge what they got) with a reader history deep enough that a stalled reader task does not overwrite
//! unread samples ([`reader_depth`]: 1000 samples, 1 s at the control rate; 100 for markers and diagnostics —
//! bounded because RustDDS holds the whole history in memory); each reader task copies the bytes out and hands them to the disk thread
//! through a bounded queue (`--queue`, default 200 000 messages); a full queue drops the message and counts it.
//!
//! Shutdown: on SIGINT/SIGTERM the readers keep reading until 0.5 s pass without a new sample (at most `--drain`
//! seconds, default 30: a reader that fell behind under load drains its backlog), then the disk thread
//! writes what is queued, closes the MCAP file (summary and footer) and writes `metadata.yaml`. The recorder
//! prints one line `recorded_counts {"bag": DIR, "recorded": {topic: n}, "dropped": {topic: n},
//! "sent_before_match": {topic: n}, "lost_after_match": {topic: n}, ...}` — the last two from the DDS sequence
//! numbers of each writer (see [`WriterSeen`]).
//! Stop the publishers first, then the recorder, to record everything they sent.

use crate::bus::node::{qos, NodeCore};
use crate::bus::process::Process;
use crate::bus::record::bag::{BagSummary, BagWriter, TopicSpec, OUR_QOS_YAML};
use crate::bus::record::defs;
use anyhow::{anyhow, bail, Context as _};
use futures::StreamExt;
use rustdds::no_key::{Decode, DefaultDecoder, DeserializerAdapter};
use rustdds::RepresentationIdentifier;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Every topic of ours (README tables: shoulder, rod, snake systems) with its type, plus `/diagnostics` and
/// `/clock`; relative names are resolved against the recorder's namespace like the nodes' own.
pub const DEFAULT_TOPICS: &[(&str, &str)] = &[
    ("shoulder/actuator_states", "sensor_msgs/msg/JointState"),
    ("shoulder/actuator_commands", "sensor_msgs/msg/JointState"),
    ("shoulder/setpoint", "continuum_msgs/msg/ShoulderSetpoint"),
    (
        "shoulder/controller_state",
        "continuum_msgs/msg/ShoulderControllerState",
    ),
    ("rod/actuator_states", "sensor_msgs/msg/JointState"),
    ("rod/actuator_commands", "sensor_msgs/msg/JointState"),
    ("rod/setpoint", "std_msgs/msg/Float64"),
    (
        "rod/controller_state",
        "continuum_msgs/msg/RodControllerState",
    ),
    ("rod/shape_marker", "visualization_msgs/msg/Marker"),
    (
        "snake/backbone_setpoint",
        "continuum_msgs/msg/BackboneSetpoint",
    ),
    ("snake/backbone_marker", "visualization_msgs/msg/Marker"),
    ("snake/tip_goal", "geometry_msgs/msg/PointStamped"),
    ("snake/actuator_states", "sensor_msgs/msg/JointState"),
    ("snake/actuator_commands", "sensor_msgs/msg/JointState"),
    ("snake/module_wrenches", "continuum_msgs/msg/ModuleWrenches"),
    ("snake/shape_marker", "visualization_msgs/msg/Marker"),
    (
        "spatial/backbone_setpoint",
        "continuum_msgs/msg/SpatialSetpoint",
    ),
    ("spatial/backbone_marker", "visualization_msgs/msg/Marker"),
    ("spatial/tip_goal", "geometry_msgs/msg/PointStamped"),
    ("spatial/actuator_states", "sensor_msgs/msg/JointState"),
    ("spatial/actuator_commands", "sensor_msgs/msg/JointState"),
    (
        "spatial/module_wrenches",
        "continuum_msgs/msg/SpatialModuleWrenches",
    ),
    ("spatial/shape_marker", "visualization_msgs/msg/Marker"),
    ("spatial/legs_marker", "visualization_msgs/msg/Marker"),
    ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
    ("/clock", "rosgraph_msgs/msg/Clock"),
];

/// Reader history depth of a topic published at the control rate: 1 s at 1 kHz (see the module doc).
pub const READER_DEPTH: usize = 1000;
/// Reader history depth of the low-rate topics (markers at 30 Hz, `/diagnostics` at a few Hz): 3-15 s of them.
pub const READER_DEPTH_SLOW: usize = 100;

/// The reader history depth for a topic of this type. RustDDS keeps a reader's whole history (`depth` samples)
/// in its topic cache also after they were taken, so the depth is memory held for as long as the recorder runs:
/// depth × sample size per topic (a 30 Hz marker of a few kB at 10 000 samples: tens of MB, reached only after
/// 5 min — measured: +50 MB of recorder RSS over a 10 min soak with 10 000 on every topic).
pub fn reader_depth(type_name: &str) -> usize {
    match defs::canonical(type_name).as_str() {
        "visualization_msgs/msg/Marker"
        | "visualization_msgs/msg/MarkerArray"
        | "diagnostic_msgs/msg/DiagnosticArray" => READER_DEPTH_SLOW,
        _ => READER_DEPTH,
    }
}

/// Command line of the recorder (outside `--ros-args`).
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderArgs {
    /// Bag directory (`--output`, `-o`).
    pub output: PathBuf,
    /// Topics (`--topics`), each `name` (one of [`DEFAULT_TOPICS`], with or without the leading `/`) or
    /// `name:pkg/msg/Type`; `None` = all of [`DEFAULT_TOPICS`].
    pub topics: Option<Vec<String>>,
    /// Queue between readers and the disk thread, messages (`--queue`, 1000 ..= 10 000 000).
    pub queue: usize,
    /// Reading goes on after SIGINT until 0.5 s without a sample, at most this long (`--drain`, seconds, 0 ..= 60).
    pub drain: Duration,
}

/// Usage line.
pub const USAGE: &str =
    "recorder --output DIR [--topics t1,t2,...] [--queue N] [--drain SECONDS] [--ros-args ...]";

/// Parse the recorder's own arguments (those outside `--ros-args`).
pub fn parse_args(args: &[String]) -> anyhow::Result<RecorderArgs> {
    let mut output = None;
    let mut topics = None;
    let mut queue = 200_000usize;
    let mut drain = Duration::from_secs(30);
    for_each_flag(args, USAGE, |flag, value| {
        match flag {
            "--output" | "-o" => output = Some(PathBuf::from(value()?)),
            "--topics" => topics = Some(topic_list(&value()?)?),
            "--queue" => queue = count_in(&value()?, "--queue", 1000..=10_000_000)?,
            "--drain" => {
                let v = value()?;
                let s = v
                    .parse::<f64>()
                    .ok()
                    .filter(|s| s.is_finite() && (0.0..=60.0).contains(s))
                    .ok_or_else(|| anyhow!("`--drain` = {v:?}: seconds in [0, 60]"))?;
                drain = Duration::from_secs_f64(s);
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    let output = output.ok_or_else(|| anyhow!("`--output DIR` is required (usage: {USAGE})"))?;
    Ok(RecorderArgs {
        output,
        topics,
        queue,
        drain,
    })
}

/// `(topic as given, pkg/msg/Type)` for each requested topic; an unknown topic without a type, or a type
/// without an embedded definition, is an error naming it.
pub fn requested_topics(topics: Option<&[String]>) -> anyhow::Result<Vec<(String, String)>> {
    let Some(list) = topics else {
        return Ok(DEFAULT_TOPICS
            .iter()
            .map(|(t, ty)| (t.to_string(), ty.to_string()))
            .collect());
    };
    let mut out: Vec<(String, String)> = Vec::new();
    for item in list {
        let (name, ty) = match item.split_once(':') {
            Some((n, t)) => (n.to_string(), defs::canonical(t)),
            None => {
                let bare = item.trim_start_matches('/');
                let ty = DEFAULT_TOPICS
                    .iter()
                    .find(|(t, _)| t.trim_start_matches('/') == bare)
                    .map(|(_, ty)| ty.to_string())
                    .ok_or_else(|| {
                        anyhow!(
                            "`--topics`: {item} is not one of our topics ({}); give its type as {item}:pkg/msg/Type",
                            DEFAULT_TOPICS.iter().map(|(t, _)| *t).collect::<Vec<_>>().join(", ")
                        )
                    })?;
                (item.clone(), ty)
            }
        };
        if defs::find(&ty).is_none() {
            bail!(
                "`--topics`: type {ty} of {name} has no embedded definition (known: {})",
                defs::DEFS
                    .iter()
                    .map(|d| d.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        out.push((name, ty));
    }
    Ok(out)
}

/// A serialized message as received: the 4-byte encapsulation header (representation identifier, options 0)
/// followed by the CDR payload, exactly what rosbag2 stores.
pub struct RawCdr(pub Vec<u8>);

/// A RustDDS adapter that keeps the bytes (no deserialization).
pub struct RawAdapter;

/// Its decoder.
#[derive(Clone, Copy)]
pub struct RawDecoder;

impl DeserializerAdapter<RawCdr> for RawAdapter {
    type Error = std::convert::Infallible;
    type Decoded = RawCdr;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[
            RepresentationIdentifier::CDR_LE,
            RepresentationIdentifier::CDR_BE,
        ]
    }
    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

impl DefaultDecoder<RawCdr> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl<'de> Decode<'de, RawCdr> for RawDecoder {
    type Error = std::convert::Infallible;
    fn decode_bytes(
        self,
        input_bytes: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<RawCdr, Self::Error> {
        let id = if encoding == RepresentationIdentifier::CDR_BE {
            [0x00, 0x00]
        } else {
            [0x00, 0x01]
        };
        let mut v = Vec::with_capacity(4 + input_bytes.len());
        v.extend_from_slice(&id);
        v.extend_from_slice(&[0, 0]);
        v.extend_from_slice(input_bytes);
        Ok(RawCdr(v))
    }
}

/// A DDS reader that hands out each sample's serialized bytes ([`RawCdr`]) instead of decoding it.
pub type RawReader = rustdds::no_key::SimpleDataReader<RawCdr, RawAdapter>;

/// The DDS topic of ROS topic `name` (resolved against `node`'s namespace and remaps) with type `type_name`
/// (`pkg/msg/Type` or `pkg/Type`), for [`raw_reader`].
pub fn raw_topic(
    node: &mut NodeCore,
    name: &str,
    type_name: &str,
) -> anyhow::Result<rustdds::Topic> {
    let c = defs::canonical(type_name);
    let parts: Vec<&str> = c.split('/').collect();
    let (pkg, ty) = (parts[0], parts[parts.len() - 1]);
    node.topic_of_type(name, pkg, ty)
}

/// A raw reader of `topic` with QoS `reader_qos` (the recorder: [`qos`] with [`reader_depth`]; the Foxglove
/// bridge: best effort). Shared by the recorder and [`crate::bus::foxglove`].
pub fn raw_reader(
    subscriber: &rustdds::Subscriber,
    topic: &rustdds::Topic,
    reader_qos: &ros2_client::QosProfile,
) -> anyhow::Result<RawReader> {
    subscriber
        .create_simple_datareader_no_key::<RawCdr, RawAdapter>(
            topic,
            Some(rustdds::QosPolicies::from(reader_qos)),
        )
        .map_err(|e| anyhow!("{e:?}"))
}

/// What one reader saw of one remote writer, by its DDS sequence numbers (one per accepted `publish`, from 1):
/// `first_sn − 1` samples were sent before this reader was matched (volatile QoS: not deliverable), and
/// `last_sn − first_sn + 1 − received` were lost after the match.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WriterSeen {
    /// Lowest sequence number received.
    pub first_sn: i64,
    /// Highest sequence number received.
    pub last_sn: i64,
    /// Samples received.
    pub received: u64,
}

type WritersSeen = Mutex<BTreeMap<ros2_client::Gid, WriterSeen>>;

enum Item {
    Sample {
        topic: usize,
        t_ns: u64,
        data: Vec<u8>,
    },
    Stop,
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

fn disk_thread(mut bag: BagWriter, rx: Receiver<Item>) -> anyhow::Result<BagSummary> {
    while let Ok(item) = rx.recv() {
        match item {
            Item::Sample { topic, t_ns, data } => bag.write(topic, t_ns, &data)?,
            Item::Stop => break,
        }
    }
    // samples a reader queued while the stop was being sent
    while let Ok(Item::Sample { topic, t_ns, data }) = rx.try_recv() {
        bag.write(topic, t_ns, &data)?;
    }
    bag.finish()
}

/// Run the recorder node (`argv` without `argv[0]`) until SIGINT/SIGTERM; see the module doc.
pub fn run(argv: Vec<String>) -> anyhow::Result<()> {
    let process = Process::start()?;
    let mut node = NodeCore::start(&process, "recorder", vec![], None, argv)?;
    let args = parse_args(&node.args.user_args)?;
    let requested = requested_topics(args.topics.as_deref())?;
    let mut specs = Vec::new();
    for (name, ty) in &requested {
        let full = node.topic_name(name)?;
        if specs.iter().any(|s: &TopicSpec| s.name == full) {
            continue;
        }
        specs.push(TopicSpec {
            name: full,
            type_name: ty.clone(),
            qos_yaml: OUR_QOS_YAML.to_string(),
        });
    }
    let bag = BagWriter::create(&args.output, specs.clone())?;
    let (tx, rx) = sync_channel::<Item>(args.queue);
    let disk = std::thread::Builder::new()
        .name("recorder-disk".into())
        .spawn(move || disk_thread(bag, rx))
        .context("disk thread")?;

    let n = specs.len();
    let received: Arc<Vec<AtomicU64>> = Arc::new((0..n).map(|_| AtomicU64::new(0)).collect());
    let dropped: Arc<Vec<AtomicU64>> = Arc::new((0..n).map(|_| AtomicU64::new(0)).collect());
    let seen: Arc<Vec<WritersSeen>> = Arc::new((0..n).map(|_| Mutex::default()).collect());
    let stop = Arc::new(AtomicBool::new(false));
    let subscriber_qos = rustdds::QosPolicies::from(&qos());
    let subscriber = node
        .context()
        .domain_participant()
        .create_subscriber(&subscriber_qos)
        .map_err(|e| anyhow!("DDS subscriber: {e:?}"))?;
    for (i, spec) in specs.iter().enumerate() {
        let topic = raw_topic(&mut node, &spec.name, &spec.type_name)?;
        let reader_qos = qos().history(ros2_client::qos::History::KeepLast {
            depth: reader_depth(&spec.type_name),
        });
        let reader = raw_reader(&subscriber, &topic, &reader_qos)
            .map_err(|e| anyhow!("reader of {}: {e}", spec.name))?;
        let (tx, stop, received, dropped, seen) = (
            tx.clone(),
            stop.clone(),
            received.clone(),
            dropped.clone(),
            seen.clone(),
        );
        let name = spec.name.clone();
        node.rt().spawn(async move {
            let stream = reader.as_async_stream();
            futures::pin_mut!(stream);
            while let Some(item) = stream.next().await {
                let t_ns = now_ns();
                match item {
                    Ok(dcc) => {
                        if stop.load(Ordering::Relaxed) {
                            break;
                        }
                        received[i].fetch_add(1, Ordering::Relaxed);
                        let info = ros2_client::MessageInfo::from(&dcc);
                        if let Ok(mut w) = seen[i].lock() {
                            let sn = info.sequence_number();
                            let e = w.entry(info.publisher_gid()).or_insert(WriterSeen {
                                first_sn: sn,
                                last_sn: sn,
                                received: 0,
                            });
                            e.first_sn = e.first_sn.min(sn);
                            e.last_sn = e.last_sn.max(sn);
                            e.received += 1;
                        }
                        let RawCdr(data) = dcc.into_value();
                        match tx.try_send(Item::Sample {
                            topic: i,
                            t_ns,
                            data,
                        }) {
                            Ok(()) => {}
                            Err(TrySendError::Full(_)) => {
                                dropped[i].fetch_add(1, Ordering::Relaxed);
                            }
                            Err(TrySendError::Disconnected(_)) => break,
                        }
                    }
                    Err(e) => log::warn!("{name}: read error {e:?}"),
                }
            }
        });
    }
    log::info!(
        "recording {} topics to {} (queue {}, drain {:.1} s)",
        n,
        args.output.display(),
        args.queue,
        args.drain.as_secs_f64()
    );
    process.wait_for_shutdown();
    // Drain: keep reading while samples still come in (a reader that fell behind under load holds a backlog in
    // its history, and reliable writers repair losses while they linger), until 0.5 s pass without a new sample
    // or `--drain` is over.
    log::info!(
        "draining: until 0.5 s without a sample, at most {:.1} s",
        args.drain.as_secs_f64()
    );
    let t_drain = std::time::Instant::now();
    let total = || {
        received
            .iter()
            .map(|c| c.load(Ordering::Relaxed))
            .sum::<u64>()
    };
    let (mut last_total, mut last_change) = (total(), std::time::Instant::now());
    while t_drain.elapsed() < args.drain {
        std::thread::sleep(Duration::from_millis(50));
        let now_total = total();
        if now_total != last_total {
            (last_total, last_change) = (now_total, std::time::Instant::now());
        } else if last_change.elapsed() >= Duration::from_millis(500) {
            break;
        }
    }
    log::info!("drained {:.1} s", t_drain.elapsed().as_secs_f64());
    stop.store(true, Ordering::SeqCst);
    let _ = tx.send(Item::Stop);
    drop(tx);
    let summary = disk
        .join()
        .map_err(|_| anyhow!("the disk thread panicked"))??;
    let recorded: serde_json::Map<String, serde_json::Value> = summary
        .counts
        .iter()
        .map(|(t, c)| (t.clone(), serde_json::Value::from(*c)))
        .collect();
    let drops: serde_json::Map<String, serde_json::Value> = specs
        .iter()
        .zip(dropped.iter())
        .map(|(s, d)| {
            (
                s.name.clone(),
                serde_json::Value::from(d.load(Ordering::Relaxed)),
            )
        })
        .collect();
    let total_dropped: u64 = dropped.iter().map(|d| d.load(Ordering::Relaxed)).sum();
    // per topic: samples its writers sent before our reader matched them, and samples lost after the match
    let mut before_match = serde_json::Map::new();
    let mut lost = serde_json::Map::new();
    let mut writers = serde_json::Map::new();
    for (spec, w) in specs.iter().zip(seen.iter()) {
        let w = w.lock().unwrap_or_else(|e| e.into_inner());
        if w.is_empty() {
            continue;
        }
        let b: i64 = w.values().map(|x| x.first_sn - 1).sum();
        let l: i64 = w
            .values()
            .map(|x| x.last_sn - x.first_sn + 1 - x.received as i64)
            .sum();
        before_match.insert(spec.name.clone(), b.into());
        lost.insert(spec.name.clone(), l.into());
        writers.insert(
            spec.name.clone(),
            w.values()
                .map(|x| serde_json::json!([x.first_sn, x.last_sn, x.received]))
                .collect::<Vec<_>>()
                .into(),
        );
        if l > 0 {
            log::warn!(
                "{}: {l} samples lost after the match (sequence-number gaps)",
                spec.name
            );
        }
    }
    for (t, c) in &summary.counts {
        if *c > 0 {
            log::info!("recorded {c:>8} on {t}");
        }
    }
    if total_dropped > 0 {
        log::warn!("{total_dropped} messages dropped: the disk thread fell behind (raise --queue)");
    }
    println!(
        "recorded_counts {}",
        serde_json::json!({
            "bag": summary.dir.display().to_string(),
            "file": summary.file.display().to_string(),
            "recorded": recorded,
            "dropped": drops,
            "sent_before_match": before_match,
            "lost_after_match": lost,
            "writers_first_last_received": writers,
            "duration_s": summary.duration_ns as f64 * 1e-9,
        })
    );
    drop(node);
    drop(process);
    Ok(())
}

/// The argument loop of the recorder and the Foxglove bridge: for each argument, `f(flag, value)` where
/// `value()` takes the flag's value (`--flag=v` or the next argument); `f` returns false for a flag it does not
/// know (an error naming it, with `usage`). `-h`/`--help` is an error carrying the usage line.
pub fn for_each_flag(
    args: &[String],
    usage: &str,
    mut f: impl FnMut(&str, &mut dyn FnMut() -> anyhow::Result<String>) -> anyhow::Result<bool>,
) -> anyhow::Result<()> {
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let (flag, inline) = match a.split_once('=') {
            Some((f, v)) if f.starts_with("--") => (f, Some(v.to_string())),
            _ => (a.as_str(), None),
        };
        if flag == "-h" || flag == "--help" {
            bail!("usage: {usage}");
        }
        let mut value = || {
            inline
                .clone()
                .or_else(|| it.next().cloned())
                .ok_or_else(|| anyhow!("`{flag}` needs a value (usage: {usage})"))
        };
        if !f(flag, &mut value)? {
            bail!("unknown argument `{flag}` (usage: {usage})");
        }
    }
    Ok(())
}

/// `v` as a count in `range` (`flag` names it in the error, with the range).
pub fn count_in(
    v: &str,
    flag: &str,
    range: std::ops::RangeInclusive<usize>,
) -> anyhow::Result<usize> {
    v.parse::<usize>()
        .ok()
        .filter(|n| range.contains(n))
        .ok_or_else(|| {
            anyhow!(
                "`{flag}` = {v:?}: an integer number of messages in [{}, {}]",
                range.start(),
                range.end()
            )
        })
}

/// `--topics t1,t2,...` (recorder, Foxglove bridge): the non-empty names, at least one.
pub fn topic_list(v: &str) -> anyhow::Result<Vec<String>> {
    let list: Vec<String> = v
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect();
    if list.is_empty() {
        bail!("`--topics` = {v:?}: give at least one topic (comma-separated)");
    }
    Ok(list)
}
