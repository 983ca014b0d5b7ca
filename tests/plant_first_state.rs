//! A freshly started plant's first published state, as a subscriber on the bus receives it: finite, of the size
//! the plant declares, and the same on every start (a plant must never publish a non-finite or uninitialized
//! value; in 3 of 21 starts of `launch all` the rod plant once sent a non-finite `position[0]` at start-up).
//!
//! The first state of a free-running plant goes out before any subscriber has matched it (volatile QoS: nobody
//! receives it), so each plant runs in lock-step (`lockstep: true`) with no controller: it publishes its step-0
//! state and, with no command coming, re-sends that same step every `lockstep_timeout` until a command arrives.
//! The test's reader therefore gets step 0 — the state right after start-up — however late discovery is. Every
//! re-send of step 0 must be bit-identical to the first one received, and step 0 of every start bit-identical to
//! that of the first start.

mod common;
use common::*;
use continuum_control::bus::msgs::JointState;
use std::time::{Duration, Instant};

const HW: &str = env!("CARGO_BIN_EXE_fake_hardware");
const STARTS: usize = 4;
/// Re-sends of step 0 compared within one start.
const RESENDS: usize = 3;

fn bits(m: &JointState) -> (Vec<String>, Vec<u64>) {
    let v = m
        .position
        .iter()
        .chain(&m.velocity)
        .chain(&m.effort)
        .map(|x| x.to_bits())
        .collect();
    (m.name.clone(), v)
}

fn first_states(plant: &str, cfg: &str, node: &str, topic: &str, joints: usize) {
    let mut reference: Option<(Vec<String>, Vec<u64>)> = None;
    for start in 0..STARTS {
        let domain = private_domain();
        let mut procs = Procs::new(domain);
        let mut test = test_node(domain, &format!("first_state_{plant}_{start}"));
        let sub = subscribe_every::<JointState>(&mut test, topic);
        procs.spawn(
            node,
            HW,
            &[
                "--ros-args",
                "-r",
                &format!("__node:={node}"),
                "--params-file",
                &config(cfg),
                "-p",
                "lockstep:=true",
            ],
        );
        let mut got: Vec<JointState> = vec![];
        let t0 = Instant::now();
        while got.len() < 1 + RESENDS && t0.elapsed() < Duration::from_secs(60) {
            match sub.take() {
                Ok(Some((m, _))) => got.push(m),
                _ => std::thread::sleep(Duration::from_millis(1)),
            }
        }
        procs.assert_alive();
        assert!(
            got.len() > RESENDS,
            "{plant} start {start}: {} states within 60 s",
            got.len()
        );
        for (k, m) in got.iter().enumerate() {
            assert_eq!(
                m.header.stamp.as_nanos(),
                Some(0),
                "{plant} start {start}: state {k} is not step 0 (no controller: the plant must wait at step 0)"
            );
            assert_eq!(m.name.len(), joints, "{plant}: joint names {:?}", m.name);
            for (what, v) in [
                ("position", &m.position),
                ("velocity", &m.velocity),
                ("effort", &m.effort),
            ] {
                assert_eq!(
                    v.len(),
                    joints,
                    "{plant} start {start}: {what} has {} values",
                    v.len()
                );
                assert!(
                    v.iter().all(|x| x.is_finite()),
                    "{plant} start {start}: non-finite {what} in its first state: {v:?}"
                );
            }
            assert_eq!(
                bits(m),
                bits(&got[0]),
                "{plant} start {start}: re-send {k} of step 0 differs from the first"
            );
        }
        match &reference {
            None => reference = Some(bits(&got[0])),
            Some(r) => assert_eq!(
                &bits(&got[0]),
                r,
                "{plant}: step 0 of start {start} differs from that of start 0"
            ),
        }
        println!(
            "{plant} start {start}: step 0 received {} times, finite, identical to start 0",
            got.len()
        );
    }
}

#[test]
fn the_shoulder_plants_first_state_is_finite_and_the_same_on_every_start() {
    first_states(
        "shoulder",
        "shoulder.yaml",
        "shoulder_hardware",
        "/shoulder/actuator_states",
        4,
    );
}

#[test]
fn the_rod_plants_first_state_is_finite_and_the_same_on_every_start() {
    first_states("rod", "rod.yaml", "rod_hardware", "/rod/actuator_states", 2);
}

#[test]
fn the_snake_plants_first_state_is_finite_and_the_same_on_every_start() {
    first_states(
        "snake",
        "snake.yaml",
        "snake_hardware",
        "/snake/actuator_states",
        30,
    );
}
