//! `continuum launch all`: the whole graph (shoulder, snake, rod and spatial systems with their fake hardware) on one
//! private DDS domain, its plain status lines read from the non-terminal stdout, then Ctrl-C.

mod common;

use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_continuum");

/// (system, modes that mean "controlling") as the status shows them.
const SYSTEMS: [(&str, &[&str]); 4] = [
    ("shoulder", &["computed_torque", "pd"]),
    ("snake", &["active"]),
    ("rod", &["active"]),
    ("spatial", &["active"]),
];

const ALL_NODES: [&str; 10] = [
    "shoulder_hardware",
    "shoulder_controller",
    "backbone_setpoints",
    "snake_hardware",
    "continuum_torques",
    "rod_hardware",
    "boundary_damper",
    "spatial_setpoints",
    "spatial_hardware",
    "spatial_torques",
];

/// `[status] <system> key=value ...` → (system, fields).
fn parse_status(line: &str) -> Option<(String, std::collections::HashMap<String, String>)> {
    let rest = line.strip_prefix("[status] ")?;
    let mut it = rest.split_whitespace();
    let system = it.next()?.to_string();
    let fields = it
        .filter_map(|kv| kv.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    Some((system, fields))
}

fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) {
            // Fields after the ")" of the command: state ppid ...
            let after = stat.rsplit(')').next().unwrap_or("");
            let f: Vec<&str> = after.split_whitespace().collect();
            if f.get(1).and_then(|s| s.parse::<u32>().ok()) == Some(pid) {
                out.push(p);
            }
        }
    }
    out
}

/// Kills the launcher's process group and its nodes' groups when dropped (a no-op once they have exited).
struct Reaper(u32);

impl Drop for Reaper {
    fn drop(&mut self) {
        if gone(self.0) {
            return; // exited and reaped: its nodes were checked gone by the test
        }
        for c in children_of(self.0) {
            unsafe { libc::kill(-(c as i32), libc::SIGKILL) };
        }
        unsafe { libc::kill(-(self.0 as i32), libc::SIGKILL) };
    }
}

fn gone(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        Ok(stat) => stat
            .rsplit(')')
            .next()
            .is_some_and(|s| s.trim_start().starts_with('Z')),
    }
}

#[test]
fn launch_all_reports_every_system_at_1khz_and_stops_cleanly_on_ctrl_c() {
    let domain = common::private_domain();
    let mut child = Command::new(BIN)
        .args(["launch", "all", "--status-interval", "1"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env_remove("CONTINUUM_CONFIG_DIR")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .expect("spawn continuum");
    let pid = child.id();
    // whatever fails below, the launcher and its nodes must not outlive the test (they would load the machine for
    // every later test)
    let _reaper = Reaper(pid);
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let err = Arc::new(Mutex::new(String::new()));
    let out_reader = {
        let lines = lines.clone();
        let r = BufReader::new(child.stdout.take().unwrap());
        std::thread::spawn(move || {
            for l in r.lines().map_while(Result::ok) {
                lines.lock().unwrap().push(l);
            }
        })
    };
    let err_reader = {
        let err = err.clone();
        let r = BufReader::new(child.stderr.take().unwrap());
        std::thread::spawn(move || {
            for l in r.lines().map_while(Result::ok) {
                let mut e = err.lock().unwrap();
                e.push_str(&l);
                e.push('\n');
            }
        })
    };
    let kill = |why: &str| -> ! {
        unsafe { libc::kill(-(pid as i32), libc::SIGKILL) };
        for c in children_of(pid) {
            unsafe { libc::kill(-(c as i32), libc::SIGKILL) };
        }
        panic!(
            "{why}\nstdout:\n{}\nstderr:\n{}",
            lines.lock().unwrap().join("\n"),
            err.lock().unwrap()
        );
    };

    // Every system must report, in one status line, a loop rate near 1 kHz (the controller's, and the lowest
    // of its nodes') and a controlling mode, with a finite tracking error.
    let t0 = Instant::now();
    let mut good: Vec<Option<String>> = vec![None; SYSTEMS.len()];
    while good.iter().any(Option::is_none) {
        if t0.elapsed() > Duration::from_secs(60) {
            kill("not every system reported a rate near 1000 Hz and an active mode within 60 s");
        }
        if let Ok(Some(st)) = child.try_wait() {
            kill(&format!("continuum exited early: {st}"));
        }
        std::thread::sleep(Duration::from_millis(200));
        for l in lines.lock().unwrap().iter() {
            let Some((sys, f)) = parse_status(l) else {
                continue;
            };
            let Some(k) = SYSTEMS.iter().position(|(s, _)| *s == sys) else {
                continue;
            };
            let num = |key: &str| f.get(key).and_then(|v| v.parse::<f64>().ok());
            let near = |r: Option<f64>| r.is_some_and(|r| (900.0..=1100.0).contains(&r));
            let mode_ok = f
                .get("mode")
                .is_some_and(|m| SYSTEMS[k].1.contains(&m.as_str()));
            // and every node of the system reported fresh diagnostics (`nodes=k/k`)
            let all_nodes = f
                .get("nodes")
                .and_then(|v| v.split_once('/'))
                .is_some_and(|(a, b)| a == b);
            if near(num("rate_hz"))
                && near(num("min_rate_hz"))
                && mode_ok
                && all_nodes
                && num("error").is_some_and(f64::is_finite)
            {
                good[k].get_or_insert_with(|| l.clone());
            }
        }
    }
    for g in &good {
        eprintln!("{}", g.as_deref().unwrap_or_default());
    }
    // Each line counts the system's nodes: all of them reported fresh diagnostics.
    for (g, want) in good
        .iter()
        .zip(["nodes=2/2", "nodes=3/3", "nodes=2/2", "nodes=3/3"])
    {
        assert!(g.as_deref().unwrap().contains(want), "{g:?}");
    }

    // all.yaml groups the ten nodes into one container: one child process hosting them all
    let kids = children_of(pid);
    assert_eq!(kids.len(), 1, "one container process: {kids:?}");
    // ... and one loop thread for its ten wall-clock nodes (`runner::container`): the per-node loop threads
    // (named after their node kinds, e.g. `shoulder_hw`, `spatial_tq`) do not exist
    let threads: Vec<String> = std::fs::read_dir(format!("/proc/{}/task", kids[0]))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter_map(|e| std::fs::read_to_string(e.path().join("comm")).ok())
                .map(|c| c.trim().to_string())
                .collect()
        })
        .unwrap_or_default();
    assert_eq!(
        threads.iter().filter(|t| *t == "shared_loop").count(),
        1,
        "{threads:?}"
    );
    for per_node in [
        "shoulder_hw",
        "shoulder_ctl",
        "spatial_hw",
        "spatial_tq",
        "rod_hw",
    ] {
        assert!(
            !threads.iter().any(|t| t == per_node),
            "{per_node}: {threads:?}"
        );
    }

    // Ctrl-C (SIGINT to continuum's process group; the nodes have their own groups).
    let t_int = Instant::now();
    assert_eq!(unsafe { libc::kill(-(pid as i32), libc::SIGINT) }, 0);
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if t_int.elapsed() > Duration::from_secs(20) {
            kill("continuum did not exit within 20 s of SIGINT");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let _ = out_reader.join();
    let _ = err_reader.join();
    let err = err.lock().unwrap().clone();
    assert_eq!(status.code(), Some(0), "{err}");
    assert!(
        err.contains("node 'container' exited with status 0 (stopped)"),
        "the container did not exit cleanly:\n{err}"
    );
    // every node of the container left in order: its exit report (sent counts) is printed after its last cycle
    let out = lines.lock().unwrap().join("\n");
    for n in ALL_NODES {
        assert!(
            out.contains(&format!("sent_counts {{\"node\":\"/{n}\"")),
            "{n} did not report its sent counts at exit:\n{out}"
        );
    }
    assert!(
        !err.contains("still running after"),
        "every node stopped on its SIGINT, no escalation:\n{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        !err.contains("status:"),
        "the status monitor reported an error:\n{err}"
    );
    for k in kids {
        let t = Instant::now();
        while !gone(k) {
            assert!(
                t.elapsed() < Duration::from_secs(5),
                "child {k} still alive"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

#[derive(serde::Deserialize, PartialEq, Debug)]
struct NodeEntry {
    name: String,
    executable: String,
    #[serde(default)]
    args: Vec<String>,
}

#[derive(serde::Deserialize)]
struct File {
    nodes: Vec<NodeEntry>,
    #[serde(default)]
    containers: Vec<ContainerEntry>,
}

#[derive(serde::Deserialize)]
struct ContainerEntry {
    nodes: Vec<String>,
}

fn read_file(system: &str) -> File {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("config/launch/{system}.yaml"));
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    yaml_serde::from_str(&text).unwrap()
}

fn read_launch(system: &str) -> Vec<NodeEntry> {
    read_file(system).nodes
}

#[test]
fn all_yaml_is_the_union_of_the_four_systems_with_distinct_node_names() {
    let all = read_launch("all");
    let union: Vec<NodeEntry> = ["shoulder", "snake", "rod", "spatial"]
        .iter()
        .flat_map(|s| read_launch(s))
        .collect();
    assert_eq!(all, union);
    let mut names: Vec<&str> = all.iter().map(|n| n.name.as_str()).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), all.len(), "node names must be unique");
    let hw: Vec<&NodeEntry> = all
        .iter()
        .filter(|n| n.executable == "fake_hardware")
        .collect();
    assert_eq!(hw.len(), 4);
    // the container hosts exactly these nodes, each once
    let c = read_file("all").containers;
    assert_eq!(c.len(), 1);
    let mut hosted = c[0].nodes.clone();
    hosted.sort();
    assert_eq!(hosted, names, "the container hosts every node of all.yaml");
    for n in &all {
        // Every node is remapped to its launch-file name, so the four fake_hardware get distinct ROS names.
        assert!(
            n.args.contains(&format!("__node:={}", n.name)),
            "{}: {:?}",
            n.name,
            n.args
        );
    }
}
