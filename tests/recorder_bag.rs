//! The bag writer without DDS: synthetic CDR messages (serialized by the same RustDDS adapter our publishers
//! use) written with `BagWriter`, read back with the `mcap` crate's reader: counts, schemas (`ros2msg`, the
//! embedded full definitions), channels (`cdr`, offered QoS), message bytes, `metadata.yaml`. Also: the embedded
//! copies of our definitions equal `msg/msg/*.msg`.

use continuum_control::bus::msgs::{
    DiagnosticArray, DiagnosticStatus, Header, JointState, KeyValue, Time,
};
use continuum_control::bus::record::bag::{BagWriter, TopicSpec, OUR_QOS_YAML};
use continuum_control::bus::record::defs;
use rustdds::no_key::{DeserializerAdapter, SerializerAdapter};
use rustdds::CDRSerializerAdapter;
use std::collections::BTreeMap;
use std::path::PathBuf;

fn cdr<T: serde::Serialize>(v: &T) -> Vec<u8> {
    // the 4-byte encapsulation header (CDR_LE, options 0) + payload, as on the wire and in rosbag2
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    out.extend_from_slice(&CDRSerializerAdapter::<T>::to_bytes(v).expect("serialize"));
    out
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("continuum-bag-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn spec(name: &str, ty: &str) -> TopicSpec {
    TopicSpec {
        name: name.into(),
        type_name: ty.into(),
        qos_yaml: OUR_QOS_YAML.into(),
    }
}

#[test]
fn bag_round_trip_through_the_mcap_reader() {
    let dir = tmp_dir("roundtrip");
    let topics = vec![
        spec("/shoulder/actuator_states", "sensor_msgs/msg/JointState"),
        spec("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
        spec("/rod/shape_marker", "visualization_msgs/msg/Marker"), // no message: not in the bag
    ];
    let mut bag = BagWriter::create(&dir, topics).unwrap();
    let t0 = 1_700_000_000_000_000_000u64;
    let mut sent_js = Vec::new();
    for k in 0..2500u32 {
        let m = JointState {
            header: Header {
                stamp: Time {
                    sec: 1_700_000_000,
                    nanosec: k * 1000,
                },
                frame_id: "shoulder_base".into(),
            },
            name: vec!["leg1".into(), "leg2".into()],
            position: vec![k as f64, 0.5],
            velocity: vec![],
            effort: vec![1.0, -2.0],
        };
        let b = cdr(&m);
        bag.write(0, t0 + k as u64 * 1_000_000, &b).unwrap();
        sent_js.push(b);
        if k % 1000 == 0 {
            let d = DiagnosticArray {
                header: Header::default(),
                status: vec![DiagnosticStatus {
                    level: 0,
                    name: "/x".into(),
                    message: "ok".into(),
                    hardware_id: "x".into(),
                    values: vec![KeyValue {
                        key: "sent:/a".into(),
                        value: k.to_string(),
                    }],
                }],
            };
            bag.write(1, t0 + k as u64 * 1_000_000 + 1, &cdr(&d))
                .unwrap();
        }
    }
    assert!(
        bag.write(7, t0, &[0, 1, 0, 0]).is_err(),
        "a bad topic index is an error"
    );
    let summary = bag.finish().unwrap();
    assert_eq!(
        summary.counts,
        vec![
            ("/shoulder/actuator_states".to_string(), 2500),
            ("/diagnostics".to_string(), 3),
            ("/rod/shape_marker".to_string(), 0)
        ]
    );
    assert_eq!(summary.start_ns, t0);
    assert_eq!(summary.duration_ns, 2_499_000_000);
    assert_eq!(
        summary.file,
        dir.join(format!(
            "{}_0.mcap",
            dir.file_name().unwrap().to_string_lossy()
        ))
    );

    // read it back with the mcap crate
    let bytes = std::fs::read(&summary.file).unwrap();
    let mut per_topic: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "cdr");
        assert_eq!(m.channel.metadata["offered_qos_profiles"], OUR_QOS_YAML);
        let schema = m.channel.schema.as_ref().expect("schema");
        assert_eq!(schema.encoding, "ros2msg");
        let want = defs::full_definition(&schema.name).unwrap();
        assert_eq!(std::str::from_utf8(&schema.data).unwrap(), want);
        assert_eq!(m.log_time, m.publish_time);
        per_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.to_vec()));
    }
    assert_eq!(per_topic.len(), 2, "{:?}", per_topic.keys());
    let js = &per_topic["/shoulder/actuator_states"];
    assert_eq!(js.len(), 2500);
    assert!(js.windows(2).all(|w| w[0].0 < w[1].0));
    assert!(
        js.iter().map(|(_, d)| d).eq(sent_js.iter()),
        "bytes changed"
    );
    let back: JointState = <rustdds::CDRDeserializerAdapter<JointState> as DeserializerAdapter<
        JointState,
    >>::from_bytes(
        &js[1234].1[4..], rustdds::RepresentationIdentifier::CDR_LE
    )
    .unwrap();
    assert_eq!(back.position, vec![1234.0, 0.5]);
    assert_eq!(per_topic["/diagnostics"].len(), 3);

    let s = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("summary section");
    let stats = s.stats.expect("statistics");
    assert_eq!(stats.message_count, 2503);
    assert_eq!(stats.channel_count, 2);
    assert_eq!(stats.schema_count, 2);
    let schema_names: Vec<String> = s.schemas.values().map(|x| x.name.clone()).collect();
    assert!(schema_names.contains(&"sensor_msgs/msg/JointState".to_string()));
    assert!(schema_names.contains(&"diagnostic_msgs/msg/DiagnosticArray".to_string()));

    // metadata.yaml
    let y: yaml_serde::Value =
        yaml_serde::from_str(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap()).unwrap();
    let info = &y["rosbag2_bagfile_information"];
    assert_eq!(info["version"].as_u64(), Some(8));
    assert_eq!(info["storage_identifier"].as_str(), Some("mcap"));
    assert_eq!(info["message_count"].as_u64(), Some(2503));
    assert_eq!(
        info["starting_time"]["nanoseconds_since_epoch"].as_u64(),
        Some(t0)
    );
    assert_eq!(
        info["duration"]["nanoseconds"].as_u64(),
        Some(2_499_000_000)
    );
    let file = summary
        .file
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    assert_eq!(info["relative_file_paths"][0].as_str(), Some(file.as_str()));
    assert_eq!(info["files"][0]["path"].as_str(), Some(file.as_str()));
    assert_eq!(info["files"][0]["message_count"].as_u64(), Some(2503));
    let topics = info["topics_with_message_count"].as_sequence().unwrap();
    assert_eq!(topics.len(), 2);
    let t = &topics[0];
    assert_eq!(t["message_count"].as_u64(), Some(2500));
    assert_eq!(
        t["topic_metadata"]["name"].as_str(),
        Some("/shoulder/actuator_states")
    );
    assert_eq!(
        t["topic_metadata"]["type"].as_str(),
        Some("sensor_msgs/msg/JointState")
    );
    assert_eq!(
        t["topic_metadata"]["serialization_format"].as_str(),
        Some("cdr")
    );
    assert_eq!(
        t["topic_metadata"]["type_description_hash"].as_str(),
        Some(defs::find("sensor_msgs/msg/JointState").unwrap().type_hash)
    );
    let qos: yaml_serde::Value = yaml_serde::from_str(
        t["topic_metadata"]["offered_qos_profiles"]
            .as_str()
            .unwrap(),
    )
    .unwrap();
    assert_eq!(qos[0]["depth"].as_u64(), Some(10));
    assert_eq!(qos[0]["reliability"].as_u64(), Some(1), "reliable");
    assert_eq!(qos[0]["durability"].as_u64(), Some(2), "volatile");
    assert_eq!(qos[0]["history"].as_u64(), Some(1), "keep last");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_existing_non_empty_directory_is_refused_and_unknown_types_are_named() {
    let dir = tmp_dir("refuse");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("x"), "x").unwrap();
    let e = BagWriter::create(&dir, vec![])
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("not empty"), "{e}");
    let dir2 = tmp_dir("unknown");
    let e = BagWriter::create(&dir2, vec![spec("/a", "foo_msgs/msg/Bar")])
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("/a") && e.contains("foo_msgs/msg/Bar"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&dir2);
}

#[test]
fn embedded_definitions_of_ours_equal_the_msg_package() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("msg/msg");
    let mut files: Vec<String> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".msg"))
        .collect();
    files.sort();
    assert!(!files.is_empty());
    for f in files {
        let ty = format!("continuum_msgs/msg/{}", f.trim_end_matches(".msg"));
        let d = defs::find(&ty).unwrap_or_else(|| panic!("{ty} is not embedded in the recorder"));
        assert_eq!(
            d.text,
            std::fs::read_to_string(root.join(&f)).unwrap(),
            "{ty} drifted"
        );
    }
}

#[test]
fn recorder_arguments_are_checked_and_name_the_field() {
    use continuum_control::bus::record::recorder::{parse_args, requested_topics, DEFAULT_TOPICS};
    let a = |v: &[&str]| parse_args(&v.iter().map(|s| s.to_string()).collect::<Vec<_>>());
    let ok = a(&[
        "--output",
        "/tmp/b",
        "--topics",
        "/rod/setpoint,shoulder/setpoint",
        "--drain=0.5",
    ])
    .unwrap();
    assert_eq!(ok.output, PathBuf::from("/tmp/b"));
    assert_eq!(ok.drain.as_secs_f64(), 0.5);
    let t = requested_topics(ok.topics.as_deref()).unwrap();
    assert_eq!(t[0].1, "std_msgs/msg/Float64");
    assert_eq!(t[1].1, "continuum_msgs/msg/ShoulderSetpoint");
    assert!(a(&["--topics", "a"])
        .unwrap_err()
        .to_string()
        .contains("--output"));
    assert!(a(&["-o", "x", "--queue", "5"])
        .unwrap_err()
        .to_string()
        .contains("[1000, 10000000]"));
    assert!(a(&["-o", "x", "--drain", "nan"])
        .unwrap_err()
        .to_string()
        .contains("--drain"));
    assert!(a(&["-o", "x", "--bogus"])
        .unwrap_err()
        .to_string()
        .contains("--bogus"));
    let e = requested_topics(Some(&["/nope".to_string()]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nope") && e.contains("pkg/msg/Type"), "{e}");
    let custom = requested_topics(Some(&["/x:std_msgs/Float64".to_string()])).unwrap();
    assert_eq!(
        custom[0],
        ("/x".to_string(), "std_msgs/msg/Float64".to_string())
    );
    assert!(requested_topics(Some(&["/x:foo/Bar".to_string()])).is_err());
    assert_eq!(requested_topics(None).unwrap().len(), DEFAULT_TOPICS.len());
    for (_, ty) in DEFAULT_TOPICS {
        defs::full_definition(ty).unwrap();
    }
}
