//! Regression tests for the RustDDS patches in `src/vendor/rustdds/PATCHES.md`, on loopback-only participants as
//! our nodes make them (`bus::node::dds_context`):
//!
//! - more than 12 participants on one host: two participants that both got a participant id >= 12, and a third
//!   that joins late, still discover each other and data flows (RustDDS 0.15.1 sent its unicast SPDP only to ids
//!   0-11, so such a pair never met);
//! - a reliable KEEP_LAST writer whose reliable reader stops responding (its process stopped with SIGSTOP, its
//!   lease not yet expired) keeps accepting writes: it retains only its newest `depth` samples (RustDDS 0.15.1
//!   retained every unacknowledged sample and failed every write once 8192 were outstanding).
//!
//! Every wait polls a condition with a deadline.

mod common;

use common::{private_domain, publisher, subscribe, take_until};
use continuum_control::bus::msgs::{Float64, RosMessage};
use continuum_control::bus::node::{dds_context, qos, writer_qos};
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A loopback-only participant (as our nodes make it) with one node.
fn participant(domain: u16, name: &str) -> (u16, Node) {
    let ctx: Context = dds_context(domain).expect("DDS participant");
    let id = ctx.domain_participant().participant_id();
    let node = ctx
        .new_node(
            NodeName::new("/", name).unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .expect("node");
    (id, node)
}

/// Publishes on `p` every 5 ms until `sub` got a sample or `timeout` passed; returns whether it got one.
fn flows(
    p: &ros2_client::Publisher<Float64>,
    sub: &ros2_client::Subscription<Float64>,
    timeout: Duration,
) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        let _ = p.publish(Float64 { data: 1.0 });
        if take_until(sub, Duration::from_millis(5), |_| true) {
            return true;
        }
    }
    false
}

#[test]
fn participants_with_ids_above_eleven_discover_each_other() {
    let domain = private_domain();
    // Twelve idle participants first: they take participant ids 0..11 (or higher ones if something else is on
    // this domain), so the three below get ids >= 12.
    let fillers: Vec<(u16, Node)> = (0..12)
        .map(|i| participant(domain, &format!("filler_{i}")))
        .collect();
    let (id_a, mut a) = participant(domain, "talker");
    let (id_b, mut b) = participant(domain, "listener");
    assert!(
        id_a >= 12 && id_b >= 12,
        "participant ids {id_a}, {id_b}: the test needs both >= 12"
    );
    let p = publisher::<Float64>(&mut a, "/dds_loopback/chatter");
    let s = subscribe::<Float64>(&mut b, "/dds_loopback/chatter");
    assert!(
        flows(&p, &s, Duration::from_secs(20)),
        "no data from participant {id_a} to participant {id_b} within 20 s (domain {domain})"
    );
    // A late third participant (id >= 14) joins and gets data too.
    let (id_c, mut c) = participant(domain, "late_listener");
    let s2 = subscribe::<Float64>(&mut c, "/dds_loopback/chatter");
    assert!(
        flows(&p, &s2, Duration::from_secs(20)),
        "no data from participant {id_a} to the late participant {id_c} within 20 s (domain {domain})"
    );
    drop(fillers);
}

/// The child side of [`keep_last_writer_survives_a_stopped_reader`]: a reliable subscriber in its own process
/// that prints `HELPER_READY` after its first sample and then just stays (until killed). Does nothing unless run
/// by that test (environment variable set).
#[test]
fn helper_reliable_reader() {
    let Ok(domain) = std::env::var("CONTINUUM_DDS_LOOPBACK_HELPER_DOMAIN") else {
        return;
    };
    let (_, mut node) = participant(domain.parse().unwrap(), "stopped_reader");
    let s = subscribe::<Float64>(&mut node, "/dds_loopback/keep_last");
    if take_until(&s, Duration::from_secs(60), |_| true) {
        println!("HELPER_READY");
    }
    loop {
        let _ = s.take();
        std::thread::sleep(Duration::from_millis(1));
    }
}

struct KillOnDrop(Child);
impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill(); // SIGKILL also ends a stopped process
        let _ = self.0.wait();
    }
}

#[test]
fn keep_last_writer_survives_a_stopped_reader() {
    let domain = private_domain();
    let mut child = KillOnDrop(
        Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "helper_reliable_reader",
                "--nocapture",
                "--test-threads=1",
            ])
            .env("CONTINUUM_DDS_LOOPBACK_HELPER_DOMAIN", domain.to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn the helper reader"),
    );
    let (_, mut node) = participant(domain, "keep_last_talker");
    let t = node
        .create_topic(
            &Name::parse("/dds_loopback/keep_last").unwrap(),
            MessageTypeName::new(Float64::PACKAGE, Float64::NAME),
            &qos(),
        )
        .unwrap();
    // Our writers' QoS: reliable, KEEP_LAST 100, never block (a full window fails the write).
    let p = node
        .create_publisher::<Float64>(&t, Some(writer_qos()))
        .unwrap();
    // Until the helper has its first sample (it reads stdout in a thread so that a silent helper cannot hang us).
    let stdout = child.0.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.contains("HELPER_READY") {
                let _ = tx.send(());
                return;
            }
        }
    });
    let t0 = Instant::now();
    while rx.try_recv().is_err() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the helper reader got no sample within 30 s (domain {domain})"
        );
        let _ = p.publish(Float64 { data: 0.0 });
        std::thread::sleep(Duration::from_millis(5));
    }
    // Freeze the reader: matched, reliable, never acknowledging again (its lease has not expired).
    assert_eq!(
        unsafe { libc::kill(child.0.id() as libc::pid_t, libc::SIGSTOP) },
        0
    );
    // 12000 samples at about 5 kHz: more than the 8192 unacknowledged samples after which RustDDS 0.15.1 failed
    // every write.
    let mut failed = 0;
    for i in 0..12_000 {
        if p.publish(Float64 { data: i as f64 }).is_err() {
            failed += 1;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    assert_eq!(
        failed, 0,
        "{failed} of 12000 writes failed while the reliable reader was stopped"
    );
}
