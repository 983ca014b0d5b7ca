//! Regression tests for the RustDDS patches in `src/vendor/rustdds/PATCHES.md`, on loopback-only participants as
//! our nodes make them (`bus::node::dds_context`):
//!
//! - more than 12 participants on one host: two participants that both got a participant id >= 12, and a third
//!   that joins late, still discover each other and data flows (RustDDS 0.15.1 sent its unicast SPDP only to ids
//!   0-11, so such a pair never met);
//! - a reliable KEEP_LAST writer whose reliable reader stops responding (its process stopped with SIGSTOP, its
//!   lease not yet expired) keeps accepting writes: it retains only its newest `depth` samples (RustDDS 0.15.1
//!   retained every unacknowledged sample and failed every write once 8192 were outstanding);
//! - a participant that discovers a new one announces itself and its endpoints again ~1 s and ~3 s later (a fake
//!   participant made of a UDP socket counts the announcements; RustDDS 0.15.1 sent one quick response, then
//!   nothing for 10 s).
//! - a writer and a reader announce their USER_DATA (`typehash=RIHS01_<hex>;`, the type's hash) in discovery and
//!   another participant reads it back (RustDDS 0.15.1 announced none).
//!
//! Every wait polls a condition with a deadline.

mod common;

use common::{private_domain, publisher, subscribe, take_until};
use continuum_control::bus::msgs::{Float64, RosMessage};
use continuum_control::bus::node::{dds_context, qos, writer_qos};
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions};
use std::collections::{BTreeMap, BTreeSet};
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

/// The SPDP announcement (DATA(p)) of a fake participant: RTPS 2.3, vendor RustDDS, loopback unicast metatraffic
/// and user locators at `port` / `port + 1`, the standard builtin endpoints (SPDP, SEDP publications and
/// subscriptions, participant messages), lease 50 s.
fn fake_spdp(prefix: [u8; 12], sn: u32, port: u16) -> Vec<u8> {
    let mut params: Vec<u8> = Vec::new();
    let mut param = |pid: u16, value: &[u8]| {
        params.extend_from_slice(&pid.to_le_bytes());
        params.extend_from_slice(&(value.len() as u16).to_le_bytes());
        params.extend_from_slice(value);
    };
    let locator = |port: u16| {
        let mut l = Vec::with_capacity(24);
        l.extend_from_slice(&1i32.to_le_bytes()); // LOCATOR_KIND_UDPv4
        l.extend_from_slice(&(port as u32).to_le_bytes());
        l.extend_from_slice(&[0; 12]);
        l.extend_from_slice(&[127, 0, 0, 1]);
        l
    };
    param(0x0015, &[2, 3, 0, 0]); // PID_PROTOCOL_VERSION
    param(0x0016, &[0x01, 0x12, 0, 0]); // PID_VENDORID
    let mut guid = prefix.to_vec();
    guid.extend_from_slice(&[0, 0, 1, 0xc1]);
    param(0x0050, &guid); // PID_PARTICIPANT_GUID
    param(0x0032, &locator(port)); // PID_METATRAFFIC_UNICAST_LOCATOR
    param(0x0031, &locator(port + 1)); // PID_DEFAULT_UNICAST_LOCATOR
    param(0x0058, &0x0000_0c3fu32.to_le_bytes()); // PID_BUILTIN_ENDPOINT_SET
    param(0x0002, &[50, 0, 0, 0, 0, 0, 0, 0]); // PID_PARTICIPANT_LEASE_DURATION
    param(0x0001, &[]); // PID_SENTINEL
    let mut data = vec![0, 0, 16, 0]; // extraFlags, octetsToInlineQos
    data.extend_from_slice(&[0, 0, 0, 0]); // readerId: unknown
    data.extend_from_slice(&[0, 1, 0, 0xc2]); // writerId: SPDP writer
    data.extend_from_slice(&0i32.to_le_bytes());
    data.extend_from_slice(&sn.to_le_bytes());
    data.extend_from_slice(&[0, 3, 0, 0]); // PL_CDR_LE
    data.extend_from_slice(&params);
    let mut msg = b"RTPS".to_vec();
    msg.extend_from_slice(&[2, 3, 0x01, 0x12]);
    msg.extend_from_slice(&prefix);
    msg.extend_from_slice(&[0x15, 0x05]); // DATA, little endian + data present
    msg.extend_from_slice(&(data.len() as u16).to_le_bytes());
    msg.extend_from_slice(&data);
    msg
}

/// PID_ENDPOINT_GUID of a serialized parameter list (PL_CDR_LE / PL_CDR_BE encapsulation), if present.
fn endpoint_guid(payload: &[u8]) -> Option<[u8; 16]> {
    let le = match payload.get(..2)? {
        [0, 3] => true,
        [0, 2] => false,
        _ => return None,
    };
    let mut j = 4;
    while j + 4 <= payload.len() {
        let (pid, len) = if le {
            (
                u16::from_le_bytes([payload[j], payload[j + 1]]),
                u16::from_le_bytes([payload[j + 2], payload[j + 3]]) as usize,
            )
        } else {
            (
                u16::from_be_bytes([payload[j], payload[j + 1]]),
                u16::from_be_bytes([payload[j + 2], payload[j + 3]]) as usize,
            )
        };
        if pid == 0x0001 {
            return None;
        }
        if pid == 0x005a && len >= 16 && j + 20 <= payload.len() {
            return payload[j + 4..j + 20].try_into().ok();
        }
        j += 4 + len;
    }
    None
}

/// An ACKNACK from the fake participant's SEDP publications reader to `writer_prefix`'s SEDP publications writer
/// asking for sequence numbers 1..=`n` (n <= 256).
fn fake_acknack_all(prefix: [u8; 12], writer_prefix: [u8; 12], n: u32) -> Vec<u8> {
    let mut msg = b"RTPS".to_vec();
    msg.extend_from_slice(&[2, 3, 0x01, 0x12]);
    msg.extend_from_slice(&prefix);
    msg.extend_from_slice(&[0x0e, 0x01, 12, 0]); // INFO_DST
    msg.extend_from_slice(&writer_prefix);
    let words = n.div_ceil(32) as usize;
    let mut body = vec![0, 0, 3, 0xc7, 0, 0, 3, 0xc2]; // reader, writer: SEDP publications
    body.extend_from_slice(&0i32.to_le_bytes());
    body.extend_from_slice(&1u32.to_le_bytes()); // bitmapBase 1
    body.extend_from_slice(&n.to_le_bytes());
    for w in 0..words {
        let bits = (n as usize - 32 * w).min(32);
        let word: u32 = if bits == 32 {
            u32::MAX
        } else {
            !(u32::MAX >> bits)
        };
        body.extend_from_slice(&word.to_le_bytes());
    }
    body.extend_from_slice(&1i32.to_le_bytes()); // count
    msg.extend_from_slice(&[0x06, 0x01]);
    msg.extend_from_slice(&(body.len() as u16).to_le_bytes());
    msg.extend_from_slice(&body);
    msg
}

/// The DATA, HEARTBEAT and GAP submessages of one RTPS message: (kind, writer entity id, sequence number — for a
/// HEARTBEAT its lastSN, for a GAP its gapStart — and for a DATA carrying a parameter list with
/// PID_ENDPOINT_GUID, that GUID: the SEDP instance).
type Submessage = (&'static str, u32, i64, Option<[u8; 16]>);
fn rtps_sequence_numbers(msg: &[u8]) -> Vec<Submessage> {
    let mut out = Vec::new();
    if msg.len() < 20 || &msg[..4] != b"RTPS" {
        return out;
    }
    let mut i = 20;
    while i + 4 <= msg.len() {
        let (id, flags) = (msg[i], msg[i + 1]);
        let le = flags & 1 == 1;
        let u16_at = |j: usize| {
            let b = [msg[j], msg[j + 1]];
            if le {
                u16::from_le_bytes(b)
            } else {
                u16::from_be_bytes(b)
            }
        };
        let u32_at = |j: usize| {
            let b = [msg[j], msg[j + 1], msg[j + 2], msg[j + 3]];
            if le {
                u32::from_le_bytes(b)
            } else {
                u32::from_be_bytes(b)
            }
        };
        let len = u16_at(i + 2) as usize;
        let body = i + 4;
        let end = if len == 0 { msg.len() } else { body + len };
        if end > msg.len() {
            break;
        }
        let sn_at = |j: usize| ((u32_at(j) as i32 as i64) << 32) | u32_at(j + 4) as i64;
        let writer = |j: usize| u32::from_be_bytes([msg[j], msg[j + 1], msg[j + 2], msg[j + 3]]);
        if id == 0x15 && end >= body + 20 {
            let mut payload = (body + 4 + u16_at(body + 2) as usize).min(end);
            if flags & 0x02 != 0 {
                // inline QoS: a parameter list in the submessage's endianness, up to its sentinel
                while payload + 4 <= end {
                    let (pid, plen) = (u16_at(payload), u16_at(payload + 2) as usize);
                    payload = (payload + 4 + plen).min(end);
                    if pid == 0x0001 {
                        break;
                    }
                }
            }
            let endpoint = if flags & 0x04 != 0 {
                endpoint_guid(&msg[payload..end])
            } else {
                None
            };
            out.push(("DATA", writer(body + 8), sn_at(body + 12), endpoint));
        } else if id == 0x07 && end >= body + 24 {
            out.push(("HB", writer(body + 4), sn_at(body + 16), None));
        } else if id == 0x08 && end >= body + 16 {
            out.push(("GAP", writer(body + 4), sn_at(body + 8), None));
        }
        if len == 0 {
            break;
        }
        i = end;
    }
    out
}

/// PATCHES.md 5: once a participant discovers a new one, it announces itself (SPDP) and re-publishes every
/// local endpoint (SEDP) again 1 s and 3 s later, so that a newcomer that let our first announcements go
/// (Fast DDS 3.2.2 during its own start-up, measured with rclpy) gets them once more without waiting for the
/// 10 s periodic announcement. A fake participant (a UDP socket) announces itself to one of ours and counts what
/// it receives: distinct SPDP sequence numbers, and the same endpoints' SEDP publications again under new
/// sequence numbers while no endpoint is created; then that the replaced ones are gone from the history. Upstream 0.15.1 sends one quick response and nothing else for 10 s.
#[test]
fn a_new_participant_gets_our_announcements_again() {
    const SPDP_WRITER: u32 = 0x0001_00c2;
    const SEDP_PUB_WRITER: u32 = 0x0000_03c2;
    let domain = private_domain();
    let (id, mut node) = participant(domain, "announcer");
    let _p = publisher::<Float64>(&mut node, "/dds_loopback/announced");
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").expect("fake participant socket");
    sock.set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let port = sock.local_addr().unwrap().port();
    let mut prefix = [0u8; 12];
    prefix[..2].copy_from_slice(&[0x01, 0x12]);
    prefix[2..6].copy_from_slice(&std::process::id().to_le_bytes());
    prefix[6..8].copy_from_slice(&port.to_le_bytes());
    prefix[8..12].copy_from_slice(&[0xfa, 0x4e, 0x00, 0x05]);
    let target = (
        std::net::Ipv4Addr::LOCALHOST,
        7400 + 250 * domain + 10 + 2 * id, // its SPDP well-known unicast port
    );
    sock.send_to(&fake_spdp(prefix, 1, port), target).unwrap();

    // Wait (up to 20 s) for both: an SPDP announcement with a new sequence number between 0.5 s and 8 s after
    // the first contact (the quick response comes within milliseconds, our periodic one 10 s after the
    // participant started), and SEDP publications re-published: two endpoints (told apart by their
    // PID_ENDPOINT_GUID) each seen with two sequence numbers. No clock decides which samples were the first round.
    let t0 = Instant::now();
    let mut spdp_early = std::collections::BTreeSet::new();
    let mut spdp_again = std::collections::BTreeSet::new();
    let mut sns_of: BTreeMap<[u8; 16], BTreeSet<i64>> = BTreeMap::new();
    let mut sedp_max = 0i64;
    let mut node_prefix: Option<[u8; 12]> = None;
    let mut buf = vec![0u8; 65536];
    let republished = |sns_of: &BTreeMap<[u8; 16], BTreeSet<i64>>| {
        sns_of.values().filter(|s| s.len() >= 2).count() >= 2
    };
    while t0.elapsed() < Duration::from_secs(20) && (spdp_again.is_empty() || !republished(&sns_of))
    {
        let Ok((n, _)) = sock.recv_from(&mut buf) else {
            continue;
        };
        if n < 20 || buf[8..20] == prefix {
            continue;
        }
        node_prefix.get_or_insert_with(|| buf[8..20].try_into().unwrap());
        let t = t0.elapsed();
        for (kind, writer, sn, endpoint) in rtps_sequence_numbers(&buf[..n]) {
            match (kind, writer) {
                ("DATA", SPDP_WRITER) if t < Duration::from_millis(500) => {
                    spdp_early.insert(sn);
                }
                ("DATA", SPDP_WRITER)
                    if t < Duration::from_secs(8) && !spdp_early.contains(&sn) =>
                {
                    spdp_again.insert(sn);
                }
                (_, SEDP_PUB_WRITER) => {
                    sedp_max = sedp_max.max(sn);
                    if let Some(e) = endpoint {
                        sns_of.entry(e).or_default().insert(sn);
                    }
                }
                _ => {}
            }
        }
    }
    assert!(
        !spdp_again.is_empty(),
        "no SPDP re-announcement between 0.5 s and 8 s after the first contact (quick response(s): sequence \
         numbers {spdp_early:?}), domain {domain}"
    );
    assert!(
        republished(&sns_of),
        "no SEDP publication re-published within 20 s (sequence numbers per endpoint {:?}), domain {domain}",
        sns_of.values().collect::<Vec<_>>()
    );

    // A re-publication replaces the endpoint's previous sample instead of adding to the history (which late
    // joiners receive whole): asked for everything again, the writer answers superseded sequence numbers with a
    // GAP and sends none of them. Superseded for sure: every older sample of a re-published endpoint except the
    // one written last (the discovery thread replaces each endpoint's previous sample right after writing the
    // new one, endpoint after endpoint, so once a later endpoint's new sample is out the earlier replacements
    // are done).
    let newest_of = |s: &BTreeSet<i64>| *s.iter().next_back().unwrap();
    let last_written = sns_of
        .values()
        .filter(|s| s.len() >= 2)
        .map(newest_of)
        .max()
        .unwrap();
    let superseded: BTreeSet<i64> = sns_of
        .values()
        .filter(|s| s.len() >= 2 && newest_of(s) != last_written)
        .flat_map(|s| s.iter().copied().filter(|&sn| sn != newest_of(s)))
        .collect();
    let writer_prefix: [u8; 12] = node_prefix.expect("a packet from the participant");
    sock.send_to(
        &fake_acknack_all(prefix, writer_prefix, sedp_max.min(256) as u32),
        target, // it listens for metatraffic on its SPDP well-known unicast port
    )
    .unwrap();
    let t1 = Instant::now();
    let (mut gap_seen, mut resent) = (false, Vec::new());
    while t1.elapsed() < Duration::from_secs(10) && !gap_seen {
        let Ok((n, _)) = sock.recv_from(&mut buf) else {
            continue;
        };
        for (kind, writer, sn, _) in rtps_sequence_numbers(&buf[..n]) {
            match (kind, writer) {
                ("DATA", SEDP_PUB_WRITER) if superseded.contains(&sn) => resent.push(sn),
                ("GAP", SEDP_PUB_WRITER) => gap_seen = true,
                _ => {}
            }
        }
    }
    assert!(
        !superseded.is_empty() && gap_seen && resent.is_empty(),
        "asked for SEDP publications 1..={}: superseded {superseded:?}, GAP seen {gap_seen}, superseded samples \
         resent {resent:?} (want a GAP and none resent), domain {domain}",
        sedp_max.min(256)
    );
}

/// A service reply too big for one RTPS fragment arrives (RustDDS patch 6). The reply of a parameter service
/// carries the request's sample identity as inline QoS; RustDDS 0.15.1 wrote an inline QoS of a DATA_FRAG with a
/// one-byte Option tag in front of it, so the receiver read a parameter id 0x8301 of length 6144 and dropped every
/// fragment: `get_parameters` of more than ~24 names (`ros2 param dump`) never got an answer, from rclpy nor from
/// us. Between two of our loopback participants a reply is fragmented only past the loopback datagram budget
/// (~64 KB; towards Fast DDS, which announces its eth0 locators, past ~1.4 KB): the controller's own parameter
/// service answers a request for all its parameters 60 times over (1500 names: a reply of ~84 KB, two DATA_FRAG
/// runs), with the values in the order asked. Without the patch the reply never arrives.
#[test]
fn a_service_reply_of_many_fragments_arrives() {
    use ros2_client::rcl_interfaces::{
        GetParametersRequest, GetParametersResponse, ListParametersRequest, ListParametersResponse,
    };
    use ros2_client::{ServiceMapping, ServiceTypeName};
    let domain = private_domain();
    let mut procs = common::Procs::new(domain);
    procs.spawn(
        "shoulder_controller",
        env!("CARGO_BIN_EXE_shoulder_controller"),
        &[
            "--ros-args",
            "--params-file",
            &common::config("shoulder.yaml"),
        ],
    );
    let (_, mut node) = participant(domain, "big_reply");
    let qos = ros2_client::ros2::QosProfile::publisher_default()
        .history(ros2_client::qos::History::KeepLast { depth: 1 });
    let list = node
        .create_client::<ListParametersRequest, ListParametersResponse>(
            ServiceMapping::Enhanced,
            &Name::new("/shoulder_controller", "list_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "ListParameters"),
            qos.clone(),
            qos.clone(),
        )
        .expect("client");
    let get = node
        .create_client::<GetParametersRequest, GetParametersResponse>(
            ServiceMapping::Enhanced,
            &Name::new("/shoulder_controller", "get_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "GetParameters"),
            qos.clone(),
            qos,
        )
        .expect("client");
    // A request is sent again every 0.5 s until one is answered (the server may not have matched our request
    // writer yet when the first goes out); the deadline only bounds a failure.
    fn call<Q: ros2_client::Message + Clone + 'static, R: ros2_client::Message + 'static>(
        c: &ros2_client::Client<Q, R>,
        req: Q,
        what: &str,
    ) -> R {
        let t0 = Instant::now();
        let mut sent: Vec<ros2_client::service::RmwRequestId> = vec![];
        let mut last = None::<Instant>;
        while t0.elapsed() < Duration::from_secs(30) {
            if last.is_none_or(|t| t.elapsed() > Duration::from_millis(500)) {
                if let Ok(id) = c.send_request(req.clone()) {
                    sent.push(id);
                }
                last = Some(Instant::now());
            }
            match c.receive_response() {
                Ok(Some((id, r))) if sent.contains(&id) => return r,
                Ok(Some(_)) => {}
                _ => std::thread::sleep(Duration::from_millis(2)),
            }
        }
        panic!("{what}: no reply within 30 s to {} requests", sent.len());
    }
    let names = call(
        &list,
        ListParametersRequest {
            prefixes: vec![],
            depth: 0,
        },
        "list_parameters",
    )
    .result
    .names;
    assert!(names.len() >= 20, "{names:?}");
    const COPIES: usize = 60;
    let asked: Vec<String> = (0..COPIES).flat_map(|_| names.iter().cloned()).collect();
    let t = Instant::now();
    let reply = call(
        &get,
        GetParametersRequest {
            names: asked.clone(),
        },
        &format!("get_parameters of {} names", asked.len()),
    );
    println!(
        "get_parameters of {} names: {} values in {:.0} ms",
        asked.len(),
        reply.values.len(),
        t.elapsed().as_secs_f64() * 1e3
    );
    assert_eq!(reply.values.len(), asked.len());
    let kp = names.iter().position(|n| n == "kp").expect("kp listed");
    for i in (0..COPIES).map(|c| kp + c * names.len()) {
        assert_eq!(reply.values[i].ptype, 3, "kp is a double");
        assert_eq!(
            reply.values[i].double_value, 40.0,
            "kp of config/shoulder.yaml"
        );
    }
    procs.assert_alive();
}

/// PATCHES.md 7 (RustDDS) and 2 (ros2-client): a publisher and a subscription of ours announce
/// `typehash=<RIHS01 hash of the type>;` as USER_DATA in their discovery data (PID_USER_DATA), and another RustDDS
/// participant reads exactly those octets back (its participant status events). Upstream announced no USER_DATA.
#[test]
fn endpoints_announce_their_type_hash_in_user_data() {
    use rustdds::dds::statusevents::{DomainParticipantStatusEvent, StatusEvented};
    let domain = private_domain();
    let listener_ctx: Context = dds_context(domain).expect("DDS participant");
    let listener = listener_ctx.domain_participant().status_listener();
    let (_, mut node) = participant(domain, "typed");
    let _p = publisher::<Float64>(&mut node, "/dds_loopback/typed");
    let _s = subscribe::<Float64>(&mut node, "/dds_loopback/typed");
    let want = format!("typehash={};", Float64::TYPE_HASH).into_bytes();
    assert!(Float64::TYPE_HASH.starts_with("RIHS01_"));
    let (mut writer, mut reader) = (None, None);
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20) && (writer.is_none() || reader.is_none()) {
        match listener.try_recv_status() {
            Some(DomainParticipantStatusEvent::WriterDetected { writer: w })
                if w.topic_name == "rt/dds_loopback/typed" =>
            {
                writer = Some(w.user_data)
            }
            Some(DomainParticipantStatusEvent::ReaderDetected { reader: r })
                if r.topic_name == "rt/dds_loopback/typed" =>
            {
                reader = Some(r.user_data)
            }
            Some(_) => {}
            None => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    let show = |u: &Option<Vec<u8>>| u.as_ref().map(|u| String::from_utf8_lossy(u).into_owned());
    assert_eq!(
        (show(&writer), show(&reader)),
        (show(&Some(want.clone())), show(&Some(want))),
        "USER_DATA of the writer and the reader as discovered (None: not discovered within 20 s), domain {domain}"
    );
}
