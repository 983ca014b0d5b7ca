//! A rosbag2 bag on disk: one MCAP file (profile `ros2`, zstd chunks, schemas `ros2msg`, channels `cdr`) and the
//! `metadata.yaml` that `ros2 bag record` writes (version 8). No DDS here: the recorder node feeds it the
//! serialized messages as received, the tests feed it synthetic ones.

use crate::bus::record::defs;
use anyhow::{anyhow, bail, Context as _};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// The QoS profile our publishers offer (README: reliable, volatile, keep-last 10), in rosbag2's
/// `offered_qos_profiles` form (metadata version 8: a YAML string, enums as rmw integers; infinite durations as
/// rmw's `RMW_DURATION_INFINITE` split into seconds and nanoseconds).
pub const OUR_QOS_YAML: &str = "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false";

/// A topic the bag may hold.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicSpec {
    /// Fully qualified topic name, e.g. `/shoulder/actuator_states`.
    pub name: String,
    /// `pkg/msg/Type`; must have an embedded definition ([`defs::find`]).
    pub type_name: String,
    /// `offered_qos_profiles` (YAML string), e.g. [`OUR_QOS_YAML`].
    pub qos_yaml: String,
}

/// What a finished bag holds.
#[derive(Debug, Clone)]
pub struct BagSummary {
    /// The bag directory.
    pub dir: PathBuf,
    /// The MCAP file.
    pub file: PathBuf,
    /// Messages per topic, in the order of the topic list (topics without messages included, count 0).
    pub counts: Vec<(String, u64)>,
    /// Earliest log time, ns since the epoch (0 when empty).
    pub start_ns: u64,
    /// Latest minus earliest log time, ns.
    pub duration_ns: u64,
}

/// A bag being written. Channels are created on a topic's first message, like `ros2 bag record` creates a
/// topic when it discovers a publisher: only topics that carried data appear in the bag and its metadata.
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    writer: mcap::Writer<BufWriter<File>>,
    topics: Vec<TopicSpec>,
    channels: Vec<Option<u16>>,
    counts: Vec<u64>,
    sequence: Vec<u32>,
    first_ns: Option<u64>,
    last_ns: u64,
    distro: &'static str,
}

/// The ROS 2 distribution our wire format targets (the `ros_distro` of the metadata).
pub fn ros_distro() -> &'static str {
    if cfg!(feature = "kilted") {
        "kilted"
    } else {
        "jazzy"
    }
}

impl BagWriter {
    /// Create the bag directory `dir` (it may exist only if empty, as `ros2 bag record -o` refuses an existing
    /// bag) and its MCAP file `<dirname>_0.mcap`. Every topic's type must have an embedded definition.
    pub fn create(dir: &Path, topics: Vec<TopicSpec>) -> anyhow::Result<BagWriter> {
        for t in &topics {
            defs::full_definition(&t.type_name).map_err(|e| anyhow!("topic {}: {e}", t.name))?;
        }
        if dir.exists() {
            let non_empty = std::fs::read_dir(dir)
                .with_context(|| format!("bag directory {}", dir.display()))?
                .next()
                .is_some();
            if non_empty {
                bail!(
                    "bag directory {} exists and is not empty (give a new directory, as for `ros2 bag record -o`)",
                    dir.display()
                );
            }
        } else {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create the bag directory {}", dir.display()))?;
        }
        let stem = dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .filter(|s| !s.is_empty() && s != "." && s != "..")
            .unwrap_or_else(|| "bag".into());
        let file_name = format!("{stem}_0.mcap");
        let path = dir.join(&file_name);
        let f = File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!(
                "continuum_control {} (mcap crate)",
                env!("CARGO_PKG_VERSION")
            ))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .compression_threads(0)
            .create(BufWriter::with_capacity(1 << 20, f))
            .map_err(|e| anyhow!("cannot start the MCAP file {}: {e}", path.display()))?;
        let n = topics.len();
        Ok(BagWriter {
            dir: dir.to_path_buf(),
            file_name,
            writer,
            topics,
            channels: vec![None; n],
            counts: vec![0; n],
            sequence: vec![0; n],
            first_ns: None,
            last_ns: 0,
            distro: ros_distro(),
        })
    }

    /// The topics, in index order.
    pub fn topics(&self) -> &[TopicSpec] {
        &self.topics
    }

    fn channel(&mut self, topic: usize) -> anyhow::Result<u16> {
        if let Some(id) = self.channels[topic] {
            return Ok(id);
        }
        let t = &self.topics[topic];
        let def = defs::full_definition(&t.type_name).map_err(|e| anyhow!("{e}"))?;
        let schema = self
            .writer
            .add_schema(&defs::canonical(&t.type_name), "ros2msg", def.as_bytes())
            .map_err(|e| anyhow!("MCAP schema {}: {e}", t.type_name))?;
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), t.qos_yaml.clone());
        meta.insert(
            "topic_type_hash".to_string(),
            type_hash(&t.type_name).to_string(),
        );
        let id = self
            .writer
            .add_channel(schema, &t.name, "cdr", &meta)
            .map_err(|e| anyhow!("MCAP channel {}: {e}", t.name))?;
        self.channels[topic] = Some(id);
        Ok(id)
    }

    /// Append one message of topic index `topic`: `cdr` is the serialized message with its 4-byte encapsulation
    /// header, `log_time_ns` the receive time (ns since the epoch; also the publish time).
    pub fn write(&mut self, topic: usize, log_time_ns: u64, cdr: &[u8]) -> anyhow::Result<()> {
        if topic >= self.topics.len() {
            bail!(
                "topic index {topic} out of range (bag has {} topics)",
                self.topics.len()
            );
        }
        let channel_id = self.channel(topic)?;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence[topic],
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.writer
            .write_to_known_channel(&header, cdr)
            .map_err(|e| anyhow!("MCAP write on {}: {e}", self.topics[topic].name))?;
        self.sequence[topic] = self.sequence[topic].wrapping_add(1);
        self.counts[topic] += 1;
        self.first_ns = Some(self.first_ns.map_or(log_time_ns, |f| f.min(log_time_ns)));
        self.last_ns = self.last_ns.max(log_time_ns);
        Ok(())
    }

    /// Close the MCAP file (summary, footer) and write `metadata.yaml`.
    pub fn finish(mut self) -> anyhow::Result<BagSummary> {
        let start_ns = self.first_ns.unwrap_or(0);
        let duration_ns = self.last_ns.saturating_sub(start_ns);
        let yaml = self.metadata_yaml(start_ns, duration_ns);
        let mut m = BTreeMap::new();
        m.insert("serialized_metadata".to_string(), yaml.clone());
        m.insert("ros_distro".to_string(), self.distro.to_string());
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: "rosbag2".into(),
                metadata: m,
            })
            .map_err(|e| anyhow!("MCAP metadata record: {e}"))?;
        self.writer
            .finish()
            .map_err(|e| anyhow!("cannot finish the MCAP file: {e}"))?;
        let file = self.dir.join(&self.file_name);
        // `finish` flushed the summary; dropping the writer flushes and closes the file.
        drop(self.writer);
        std::fs::write(self.dir.join("metadata.yaml"), yaml)
            .with_context(|| format!("cannot write {}/metadata.yaml", self.dir.display()))?;
        Ok(BagSummary {
            dir: self.dir,
            file,
            counts: self
                .topics
                .iter()
                .zip(&self.counts)
                .map(|(t, c)| (t.name.clone(), *c))
                .collect(),
            start_ns,
            duration_ns,
        })
    }

    /// `metadata.yaml` as rosbag2 writes it (version 8), serialized by serde ([`BagMetadata`]).
    fn metadata_yaml(&self, start_ns: u64, duration_ns: u64) -> String {
        let total: u64 = self.counts.iter().sum();
        let topics = self
            .topics
            .iter()
            .zip(&self.counts)
            .filter(|(_, c)| **c > 0)
            .map(|(t, c)| TopicWithCount {
                topic_metadata: TopicMetadata {
                    name: &t.name,
                    type_name: defs::canonical(&t.type_name),
                    serialization_format: "cdr",
                    offered_qos_profiles: &t.qos_yaml,
                    type_description_hash: type_hash(&t.type_name),
                },
                message_count: *c,
            })
            .collect();
        let meta = BagMetadata {
            rosbag2_bagfile_information: BagInfo {
                version: 8,
                storage_identifier: "mcap",
                duration: Nanos {
                    nanoseconds: duration_ns,
                },
                starting_time: SinceEpoch {
                    nanoseconds_since_epoch: start_ns,
                },
                message_count: total,
                topics_with_message_count: topics,
                compression_format: "",
                compression_mode: "",
                relative_file_paths: vec![&self.file_name],
                files: vec![FileInfo {
                    path: &self.file_name,
                    starting_time: SinceEpoch {
                        nanoseconds_since_epoch: start_ns,
                    },
                    duration: Nanos {
                        nanoseconds: duration_ns,
                    },
                    message_count: total,
                }],
                custom_data: None,
                ros_distro: self.distro,
            },
        };
        yaml_serde::to_string(&meta).expect("plain strings and integers always serialize")
    }
}

/// rosbag2's `metadata.yaml` (version 8), field for field.
#[derive(serde::Serialize)]
struct BagMetadata<'a> {
    rosbag2_bagfile_information: BagInfo<'a>,
}

#[derive(serde::Serialize)]
struct BagInfo<'a> {
    version: u32,
    storage_identifier: &'a str,
    duration: Nanos,
    starting_time: SinceEpoch,
    message_count: u64,
    topics_with_message_count: Vec<TopicWithCount<'a>>,
    compression_format: &'a str,
    compression_mode: &'a str,
    relative_file_paths: Vec<&'a str>,
    files: Vec<FileInfo<'a>>,
    /// (null: no custom data)
    custom_data: Option<BTreeMap<String, String>>,
    ros_distro: &'a str,
}

#[derive(serde::Serialize)]
struct Nanos {
    nanoseconds: u64,
}

#[derive(serde::Serialize)]
struct SinceEpoch {
    nanoseconds_since_epoch: u64,
}

#[derive(serde::Serialize)]
struct TopicWithCount<'a> {
    topic_metadata: TopicMetadata<'a>,
    message_count: u64,
}

#[derive(serde::Serialize)]
struct TopicMetadata<'a> {
    name: &'a str,
    #[serde(rename = "type")]
    type_name: String,
    serialization_format: &'a str,
    offered_qos_profiles: &'a str,
    type_description_hash: &'a str,
}

#[derive(serde::Serialize)]
struct FileInfo<'a> {
    path: &'a str,
    starting_time: SinceEpoch,
    duration: Nanos,
    message_count: u64,
}

fn type_hash(type_name: &str) -> &'static str {
    defs::find(type_name).map_or("", |d| d.type_hash)
}
