//! Hostile input on the topics `tests/rclpy/test_hostile_input.py` cannot reach from rclpy: `/clock` (read only by
//! a node with `use_sim_time`, so not in `launch all`) and the request topics of a node's parameter services (rclpy
//! serializes every request itself). A ros2-client writer of ours sends byte strings that are not the declared
//! type under the right type names: too short, a string length of 2³¹ − 16 in random bytes. The controller under
//! `use_sim_time` counts every undecodable `/clock` sample in `/diagnostics` (`inputs_undecodable`), survives the
//! garbage requests, and afterwards still answers a valid `get_parameters` and applies a valid `set_parameters`;
//! its log gets a bounded number of warnings, not one per sample.

mod common;
use common::*;
use continuum_control::bus::msgs::DiagnosticArray;
use ros2_client::rcl_interfaces::{
    GetParametersRequest, GetParametersResponse, SetParametersRequest, SetParametersResponse,
};
use ros2_client::{MessageTypeName, Name, ServiceMapping, ServiceTypeName};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Any byte string, under whatever type name the topic has: the CDR of a `sequence<uint8>` is its length (u32)
/// and the bytes, all of which reach the reader as the serialized payload after the CDR header.
#[derive(Serialize, Deserialize, Clone, Debug)]
struct Garbage(Vec<u8>);
impl ros2_client::Message for Garbage {}

/// Payloads no reader can decode: 4-7 bytes (a `/clock` sample needs 8; a request's first field is a sequence
/// length, here 0-3, followed by too few bytes for its elements), and random bytes of 16-200 bytes (as a request:
/// that many parameters whose first name length is random: past the end).
fn garbage(seed: u64) -> Vec<Garbage> {
    let mut x = seed;
    let mut rnd = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut out: Vec<Garbage> = (0..4)
        .map(|n| Garbage((0..n).map(|_| rnd() as u8).collect()))
        .collect();
    for n in [16usize, 64, 200] {
        let mut b: Vec<u8> = (0..n).map(|_| rnd() as u8).collect();
        b[0..4].copy_from_slice(&0x7FFF_FFF0u32.to_le_bytes()); // the first name's length
        out.push(Garbage(b));
    }
    out
}

/// The cumulative counter `key` of node `name` in the newest `/diagnostics` report that has it.
fn diag_counter(
    sub: &ros2_client::Subscription<DiagnosticArray>,
    name: &str,
    key: &str,
    timeout: Duration,
) -> Option<u64> {
    let mut got = None;
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        match sub.take() {
            Ok(Some((m, _))) => {
                for s in &m.status {
                    if s.name.trim_start_matches('/') == name {
                        if let Some(kv) = s.values.iter().find(|kv| kv.key == key) {
                            got = kv.value.parse().ok();
                        }
                    }
                }
                if got.is_some() {
                    return got;
                }
            }
            _ => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    got
}

/// Sends `req` every 0.5 s until a reply to one of the sent requests arrives (the server may not have matched our
/// request writer when the first goes out); the deadline bounds only a failure.
fn call<Q, R>(c: &ros2_client::Client<Q, R>, req: Q, what: &str) -> R
where
    Q: ros2_client::Message + Clone + 'static,
    R: ros2_client::Message + 'static,
{
    let t0 = Instant::now();
    let mut sent = vec![];
    let mut last: Option<Instant> = None;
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

#[test]
fn garbage_on_clock_and_on_parameter_services_is_counted_and_survived() {
    let domain = private_domain();
    // the controller with use_sim_time (so it reads /clock); its stderr kept for the warning count
    let mut child = Command::new(env!("CARGO_BIN_EXE_shoulder_controller"))
        .args([
            "--ros-args",
            "--params-file",
            &config("shoulder.yaml"),
            "-p",
            "use_sim_time:=true",
        ])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn shoulder_controller");
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let log = Arc::new(Mutex::new(Vec::<String>::new()));
    {
        let log = log.clone();
        let r = BufReader::new(child.stderr.take().unwrap());
        std::thread::spawn(move || {
            for l in r.lines().map_while(Result::ok) {
                log.lock().unwrap().push(l);
            }
        });
    }
    let mut child = Kill(child);
    let (ctx, mut node) = test_node_ctx(domain, "hostile_services");
    let diags = subscribe::<DiagnosticArray>(&mut node, "/diagnostics");
    let qos = ros2_client::QosProfile::publisher_default()
        .history(ros2_client::qos::History::KeepLast { depth: 100 });
    let get = node
        .create_client::<GetParametersRequest, GetParametersResponse>(
            ServiceMapping::Enhanced,
            &Name::new("/shoulder_controller", "get_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "GetParameters"),
            qos.clone(),
            qos.clone(),
        )
        .unwrap();
    let set = node
        .create_client::<SetParametersRequest, SetParametersResponse>(
            ServiceMapping::Enhanced,
            &Name::new("/shoulder_controller", "set_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
            qos.clone(),
            qos.clone(),
        )
        .unwrap();
    // garbage writers: /clock with rosgraph_msgs/Clock, and a client of set_parameters / get_parameters whose
    // requests are Garbage (the same request topics, the same type names)
    let clock_topic = node
        .create_topic(
            &Name::parse("/clock").unwrap(),
            MessageTypeName::new("rosgraph_msgs", "Clock"),
            &continuum_control::bus::node::qos(),
        )
        .unwrap();
    let clock = node
        .create_publisher::<Garbage>(&clock_topic, Some(continuum_control::bus::node::qos()))
        .unwrap();
    let bad_set = node
        .create_client::<Garbage, Garbage>(
            ServiceMapping::Enhanced,
            &Name::new("/shoulder_controller", "set_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
            qos.clone(),
            qos.clone(),
        )
        .unwrap();
    let bad_get = node
        .create_client::<Garbage, Garbage>(
            ServiceMapping::Enhanced,
            &Name::new("/shoulder_controller", "get_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "GetParameters"),
            qos.clone(),
            qos,
        )
        .unwrap();
    // the service answers before the garbage, and the controller's /clock reader is matched to ours
    let before = call(
        &get,
        GetParametersRequest {
            names: vec!["kp".into()],
        },
        "get_parameters before the garbage",
    );
    assert_eq!(before.values[0].double_value, 40.0);
    assert!(
        wait_for_reader(&ctx, "/clock", Duration::from_secs(30)),
        "the controller's /clock reader was never discovered"
    );
    let undecodable0 = diag_counter(
        &diags,
        "shoulder_controller",
        "inputs_undecodable",
        Duration::from_secs(30),
    )
    .expect("a diagnostics report of shoulder_controller");
    let log0 = log.lock().unwrap().len();

    // the garbage: 5 rounds of every payload on /clock and as requests to both services. The /clock reader keeps
    // only the newest sample (our control QoS: best effort, keep-last 1), so how many of a round's samples the
    // node takes depends on its scheduling; each round waits (a condition) until the node's undecodable count has
    // risen past the previous round's, so that every round is seen counted at least once.
    let mut clock_sent = 0u64;
    let mut requests_sent = 0u64;
    let mut undecodable = undecodable0;
    const ROUNDS: u64 = 5;
    for round in 0..ROUNDS {
        for g in garbage(0x9E37_79B9_7F4A_7C15 ^ round) {
            if g.0.len() < 4 {
                clock.publish(g.clone()).expect("publish garbage on /clock");
                clock_sent += 1;
            }
            for c in [&bad_set, &bad_get] {
                if c.send_request(g.clone()).is_ok() {
                    requests_sent += 1;
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(10) {
            match diag_counter(
                &diags,
                "shoulder_controller",
                "inputs_undecodable",
                Duration::from_secs(2),
            ) {
                Some(n) if n > undecodable => {
                    undecodable = n;
                    break;
                }
                _ => {}
            }
        }
    }
    let counted = undecodable - undecodable0;
    assert!(
        child.0.try_wait().unwrap().is_none(),
        "the controller died:\n{}",
        log.lock().unwrap().join("\n")
    );
    // after the garbage: a valid get, a valid set that takes effect, and a get that shows it
    let after = call(
        &get,
        GetParametersRequest {
            names: vec!["kp".into(), "kv".into()],
        },
        "get_parameters after the garbage",
    );
    assert_eq!(after.values.len(), 2);
    let r = call(
        &set,
        SetParametersRequest {
            parameter: vec![ros2_client::parameters::raw::Parameter {
                name: "kp".into(),
                value: ros2_client::parameters::raw::ParameterValue {
                    ptype: 3,
                    double_value: 41.0,
                    ..after.values[0].clone()
                },
            }],
        },
        "set_parameters after the garbage",
    );
    assert!(r.results[0].successful, "{:?}", r.results[0]);
    let now = call(
        &get,
        GetParametersRequest {
            names: vec!["kp".into()],
        },
        "get_parameters of the new kp",
    );
    assert_eq!(now.values[0].double_value, 41.0);
    let lines: Vec<String> = log.lock().unwrap()[log0..].to_vec();
    let warnings = lines.iter().filter(|l| l.contains("WARN")).count();
    let clock_warnings = lines
        .iter()
        .filter(|l| l.contains("WARN") && l.contains("/clock"))
        .count();
    println!(
        "garbage: {clock_sent} on /clock ({counted} counted undecodable), {requests_sent} service requests; \
         {warnings} warning lines ({clock_warnings} about /clock)"
    );
    assert!(
        (ROUNDS..=clock_sent).contains(&counted),
        "{counted} undecodable /clock samples counted for {clock_sent} sent in {ROUNDS} rounds"
    );
    assert!(
        clock_warnings >= 1,
        "no warning about the /clock garbage:\n{}",
        lines.join("\n")
    );
    // one warning per subscription per 2 s for the topic; the services' own warnings at most one per request
    assert!(
        warnings as u64 <= requests_sent / 2 + 10,
        "{warnings} warning lines for {clock_sent} + {requests_sent} garbage samples:\n{}",
        lines.join("\n")
    );
}
