//! Integration tests of `continuum launch`: the built binary supervising `sh -c` stand-in nodes.
//!
//! Launch files are written as JSON (a subset of YAML) into a fresh temp dir per test. Every wait polls for a
//! condition with a generous timeout, so the tests hold on a loaded machine; none asserts a timing it measured
//! except lower bounds that the supervisor guarantees (back-off delays, grace periods).

use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::json;

const BIN: &str = env!("CARGO_BIN_EXE_continuum");
/// Upper bound for anything that should happen "soon"; only reached when a test fails.
const PATIENCE: Duration = Duration::from_secs(20);

struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        static N: AtomicUsize = AtomicUsize::new(0);
        let p = std::env::temp_dir().join(format!(
            "continuum_launch_{tag}_{}_{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
    fn path(&self) -> &Path {
        &self.0
    }
    fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
    fn s(&self) -> String {
        self.0.to_str().unwrap().to_string()
    }
    /// Write `value` (JSON is valid YAML) as `rel` under the dir.
    fn write_launch(&self, rel: &str, value: &serde_json::Value) -> PathBuf {
        let p = self.0.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, serde_json::to_string_pretty(value).unwrap()).unwrap();
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A `sh -c SCRIPT` node; `DIR` in the script is replaced by the temp dir.
fn sh_node(name: &str, script: &str, dir: &TempDir) -> serde_json::Value {
    json!({"name": name, "executable": "sh", "args": ["-c", script.replace("DIR", &dir.s())]})
}

fn merge(mut a: serde_json::Value, b: serde_json::Value) -> serde_json::Value {
    for (k, v) in b.as_object().unwrap() {
        a[k] = v.clone();
    }
    a
}

/// A running `continuum`, in its own process group (as a shell job would be), with its output captured.
struct Launch {
    child: Child,
    stdout: Arc<Mutex<String>>,
    stderr: Arc<Mutex<String>>,
    readers: Vec<std::thread::JoinHandle<()>>,
    status: Option<ExitStatus>,
}

fn capture(
    mut r: impl Read + Send + 'static,
    into: Arc<Mutex<String>>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok(n) = r.read(&mut buf) {
            if n == 0 {
                break;
            }
            into.lock()
                .unwrap()
                .push_str(&String::from_utf8_lossy(&buf[..n]));
        }
    })
}

impl Launch {
    fn start(args: &[&str], cwd: Option<&Path>, env: &[(&str, &str)]) -> Self {
        let mut cmd = Command::new(BIN);
        cmd.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .env_remove("CONTINUUM_CONFIG_DIR")
            .process_group(0);
        if let Some(d) = cwd {
            cmd.current_dir(d);
        }
        for (k, v) in env {
            cmd.env(k, v);
        }
        let mut child = cmd.spawn().expect("spawn continuum");
        let stdout = Arc::new(Mutex::new(String::new()));
        let stderr = Arc::new(Mutex::new(String::new()));
        let readers = vec![
            capture(child.stdout.take().unwrap(), stdout.clone()),
            capture(child.stderr.take().unwrap(), stderr.clone()),
        ];
        Launch {
            child,
            stdout,
            stderr,
            readers,
            status: None,
        }
    }

    fn file(path: &Path, extra: &[&str]) -> Self {
        let mut args = vec!["launch", path.to_str().unwrap()];
        args.extend_from_slice(extra);
        Self::start(&args, None, &[])
    }

    /// What a terminal's Ctrl-C does: SIGINT to `continuum`'s whole process group.
    fn ctrl_c(&self) {
        let pid = self.child.id() as libc::pid_t;
        assert_eq!(unsafe { libc::kill(-pid, libc::SIGINT) }, 0);
    }

    /// Wait (at most [`PATIENCE`]) for exit; returns the status and the complete stdout and stderr.
    fn wait(&mut self) -> (ExitStatus, String, String) {
        let deadline = Instant::now() + PATIENCE;
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!(
                    "continuum did not exit within {PATIENCE:?}\nstdout:\n{}\nstderr:\n{}",
                    self.stdout.lock().unwrap(),
                    self.stderr.lock().unwrap()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        self.status = Some(status);
        for r in self.readers.drain(..) {
            let _ = r.join();
        }
        let out = self.stdout.lock().unwrap().clone();
        let err = self.stderr.lock().unwrap().clone();
        (status, out, err)
    }

    fn stderr_now(&self) -> String {
        self.stderr.lock().unwrap().clone()
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        if self.status.is_none() {
            let pid = self.child.id() as libc::pid_t;
            unsafe { libc::kill(-pid, libc::SIGKILL) };
            let _ = self.child.wait();
        }
    }
}

fn poll_until(what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + PATIENCE;
    while !cond() {
        assert!(Instant::now() < deadline, "timed out waiting for: {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

fn lines(p: &Path) -> Vec<String> {
    read(p).lines().map(str::to_string).collect()
}

/// Whether process `pid` is gone (or a zombie nobody will wait for: init reaps it).
fn dead(pid: &str) -> bool {
    let pid: libc::pid_t = pid.trim().parse().expect("pid file");
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        Ok(stat) => stat
            .rsplit(')')
            .next()
            .is_some_and(|s| s.trim_start().starts_with('Z')),
    }
}

fn assert_all_dead(pids: &[PathBuf]) {
    for p in pids {
        let pid = read(p);
        poll_until(
            &format!("process {} ({}) to be gone", pid.trim(), p.display()),
            || dead(&pid),
        );
    }
}

/// A node that traps SIGINT: appends `int` to `DIR/<name>.int`, writes its pid, signals readiness, and exits
/// 0 half a second after the first SIGINT (so a second SIGINT would be recorded too).
fn trapping_node(name: &str, dir: &TempDir) -> serde_json::Value {
    let script = "trap 'echo int >> DIR/NAME.int; got=1' INT; echo $$ > DIR/NAME.pid; touch DIR/NAME.ready; \
                  while [ -z \"$got\" ]; do sleep 0.05; done; sleep 0.5; exit 0"
        .replace("NAME", name);
    sh_node(name, &script, dir)
}

#[test]
fn prefixes_stdout_and_stderr_lines() {
    let dir = TempDir::new("prefix");
    let launch = dir.write_launch(
        "prefix.yaml",
        &json!({"nodes": [
            merge(sh_node("talker", "echo out1; echo err1 >&2; echo out2; printf partial >&2", &dir),
                  json!({"restart": "never"})),
            merge(sh_node("other", "echo hello; echo 'two words' >&2", &dir), json!({"restart": "never"})),
        ]}),
    );
    let (status, out, err) = Launch::file(&launch, &[]).wait();
    assert!(status.success(), "{status:?}\n{err}");
    let out_lines: Vec<&str> = out.lines().collect();
    let err_lines: Vec<&str> = err.lines().collect();
    for l in ["[talker] out1", "[talker] out2", "[other] hello"] {
        assert!(out_lines.contains(&l), "stdout lacks {l:?}:\n{out}");
    }
    // A last line without a newline is flushed at EOF.
    for l in ["[talker] err1", "[talker] partial", "[other] two words"] {
        assert!(err_lines.contains(&l), "stderr lacks {l:?}:\n{err}");
    }
    assert!(
        !out.contains("err1") && !err.contains("out1"),
        "streams mixed up:\n{out}\n--\n{err}"
    );
    let talker_out: Vec<&&str> = out_lines
        .iter()
        .filter(|l| l.starts_with("[talker]"))
        .collect();
    assert_eq!(
        talker_out,
        [&"[talker] out1", &"[talker] out2"],
        "order kept within a stream"
    );
}

#[test]
fn log_dir_gets_each_nodes_output() {
    let dir = TempDir::new("logdir");
    let launch = dir.write_launch(
        "logs.yaml",
        &json!({"nodes": [
            merge(sh_node("alpha", "echo a-out; echo a-err >&2", &dir), json!({"restart": "never"})),
            merge(sh_node("beta", "echo b-out", &dir), json!({"restart": "never"})),
        ]}),
    );
    let logs = dir.file("logs");
    let (status, _, err) = Launch::file(&launch, &["--log-dir", logs.to_str().unwrap()]).wait();
    assert!(status.success(), "{status:?}\n{err}");
    let alpha = read(&logs.join("alpha.log"));
    let beta = read(&logs.join("beta.log"));
    assert!(
        alpha.lines().any(|l| l == "a-out") && alpha.lines().any(|l| l == "a-err"),
        "{alpha}"
    );
    assert!(
        beta.lines().any(|l| l == "b-out") && !beta.contains("a-out"),
        "{beta}"
    );
    assert!(
        alpha.contains("[continuum] node 'alpha' exited with status 0"),
        "{alpha}"
    );
}

#[test]
fn crashing_node_is_restarted_with_backoff() {
    let dir = TempDir::new("backoff");
    // Runs 1 s (past its 0.5 s start-up grace), then crashes with status 3; 2 restarts allowed; required.
    let crashy = merge(
        sh_node(
            "crashy",
            "date +%s.%N >> DIR/starts; echo running; sleep 1; date +%s.%N >> DIR/crashes; exit 3",
            &dir,
        ),
        json!({"restart": "on-failure", "max_restarts": 2, "startup_grace": 0.5,
               "backoff": {"initial": 0.4, "max": 10.0, "reset_after": 30.0}, "required": true}),
    );
    let launch = dir.write_launch(
        "backoff.yaml",
        &json!({"nodes": [trapping_node("steady", &dir), crashy]}),
    );
    let (status, out, err) = Launch::file(&launch, &[]).wait();

    let starts = lines(&dir.file("starts"));
    let crashes = lines(&dir.file("crashes"));
    assert_eq!(starts.len(), 3, "1 start + 2 restarts:\n{err}");
    assert_eq!(crashes.len(), 3, "{err}");
    assert_eq!(
        out.lines().filter(|l| *l == "[crashy] running").count(),
        3,
        "{out}"
    );
    // Back-off: each restart waits at least initial * 2^k after the crash.
    let t = |s: &String| s.parse::<f64>().unwrap();
    for (k, want) in [0.4, 0.8].iter().enumerate() {
        let gap = t(&starts[k + 1]) - t(&crashes[k]);
        assert!(
            gap >= want - 0.02,
            "restart {} came {gap:.3} s after the crash, want >= {want}",
            k + 1
        );
    }
    assert!(err.contains("node 'crashy' exited with status 3"), "{err}");
    assert!(
        err.contains("restarting in 0.40 s (restart 1 of at most 2)"),
        "{err}"
    );
    assert!(
        err.contains("restarting in 0.80 s (restart 2 of at most 2)"),
        "{err}"
    );
    assert!(err.contains("giving up after 2 restarts"), "{err}");
    // A required node that gave up stops the launch with a failure, and the others are stopped.
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("required node 'crashy'"), "{err}");
    assert_eq!(lines(&dir.file("steady.int")), ["int"], "{err}");
    assert_all_dead(&[dir.file("steady.pid")]);
}

#[test]
fn node_failing_at_startup_stops_the_others() {
    let dir = TempDir::new("startup");
    // `broken` waits until `steady` has installed its trap (no race on a loaded machine), then fails at once.
    let broken = merge(
        sh_node(
            "broken",
            "echo started >> DIR/broken.starts; while [ ! -f DIR/steady.ready ]; do sleep 0.02; done; \
             echo 'cannot open device' >&2; exit 7",
            &dir,
        ),
        json!({"restart": "always", "startup_grace": 15.0}),
    );
    let launch = dir.write_launch(
        "startup.yaml",
        &json!({"nodes": [trapping_node("steady", &dir), broken]}),
    );
    let (status, _, err) = Launch::file(&launch, &[]).wait();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("[broken] cannot open device"), "{err}");
    let last = err.lines().last().unwrap_or_default();
    assert!(
        last.contains("node 'broken' failed at start-up") && last.contains("exited with status 7"),
        "final message should name the node and its status: {last:?}\n{err}"
    );
    assert_eq!(
        lines(&dir.file("broken.starts")).len(),
        1,
        "no restart loop:\n{err}"
    );
    assert_eq!(
        lines(&dir.file("steady.int")),
        ["int"],
        "the others get SIGINT:\n{err}"
    );
    assert_all_dead(&[dir.file("steady.pid")]);
}

#[test]
fn missing_executable_fails_before_starting_anything() {
    let dir = TempDir::new("missing");
    let launch = dir.write_launch(
        "missing.yaml",
        &json!({"nodes": [
            sh_node("first", "touch DIR/first.ran; sleep 5", &dir),
            {"name": "ghost", "executable": "no_such_executable_for_continuum_test"},
        ]}),
    );
    let (status, _, err) = Launch::file(&launch, &[]).wait();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("node 'ghost'") && err.contains("no_such_executable_for_continuum_test"),
        "{err}"
    );
    assert!(
        !dir.file("first.ran").exists(),
        "nothing should have been started"
    );
}

#[test]
fn sigint_reaches_every_child_exactly_once() {
    let dir = TempDir::new("sigint");
    let names = ["n1", "n2", "n3"];
    let nodes: Vec<_> = names.iter().map(|n| trapping_node(n, &dir)).collect();
    let launch = dir.write_launch("sigint.yaml", &json!({"nodes": nodes}));
    let mut l = Launch::file(&launch, &[]);
    poll_until("all nodes ready", || {
        names
            .iter()
            .all(|n| dir.file(&format!("{n}.ready")).exists())
    });
    l.ctrl_c();
    let (status, _, err) = l.wait();
    assert_eq!(status.code(), Some(0), "{err}");
    for n in names {
        assert_eq!(
            lines(&dir.file(&format!("{n}.int"))),
            ["int"],
            "node {n}:\n{err}"
        );
    }
    assert!(err.contains("received SIGINT"), "{err}");
    assert!(
        !err.contains("SIGTERM") && !err.contains("SIGKILL"),
        "no escalation needed:\n{err}"
    );
    let pids: Vec<PathBuf> = names
        .iter()
        .map(|n| dir.file(&format!("{n}.pid")))
        .collect();
    assert_all_dead(&pids);
}

#[test]
fn child_ignoring_sigint_is_killed_after_the_grace_period() {
    let dir = TempDir::new("deaf");
    let deaf = |name: &str, ignored: &str| {
        sh_node(
            name,
            &format!(
                "trap '' {ignored}; echo $$ > DIR/{name}.pid; touch DIR/{name}.ready; while true; do sleep 0.05; done"
            ),
            &dir,
        )
    };
    let launch = dir.write_launch(
        "deaf.yaml",
        &json!({"sigterm_timeout": 1.0, "sigkill_timeout": 1.0,
                "nodes": [deaf("deaf_int", "INT"), deaf("deaf_all", "INT TERM"), trapping_node("polite", &dir)]}),
    );
    let mut l = Launch::file(&launch, &[]);
    poll_until("all nodes ready", || {
        ["deaf_int", "deaf_all", "polite"]
            .iter()
            .all(|n| dir.file(&format!("{n}.ready")).exists())
    });
    let t0 = Instant::now();
    l.ctrl_c();
    // The polite node stops at once; the deaf ones must still be there until the grace period is over.
    poll_until("polite node stopped", || {
        l.stderr_now().contains("node 'polite' exited")
    });
    if t0.elapsed() < Duration::from_millis(900) {
        assert!(
            !dead(&read(&dir.file("deaf_int.pid"))),
            "killed before the grace period"
        );
    }
    let (status, _, err) = l.wait();
    assert!(
        t0.elapsed() >= Duration::from_secs(2),
        "SIGKILL only after 1 s + 1 s"
    );
    assert_eq!(status.code(), Some(0), "{err}");
    assert!(
        err.contains("still running after SIGINT: sent SIGTERM to deaf_int, deaf_all"),
        "{err}"
    );
    assert!(
        err.contains("still running after SIGTERM: sent SIGKILL to deaf_all"),
        "{err}"
    );
    assert!(
        err.contains("node 'deaf_int' was killed by signal 15 (SIGTERM)"),
        "{err}"
    );
    assert!(
        err.contains("node 'deaf_all' was killed by signal 9 (SIGKILL)"),
        "{err}"
    );
    assert_eq!(lines(&dir.file("polite.int")), ["int"]);
    assert_all_dead(&[dir.file("deaf_int.pid"), dir.file("deaf_all.pid")]);
}

#[test]
fn dry_run_resolves_config_and_executables() {
    let dir = TempDir::new("dry");
    dir.write_launch(
        "launch/sys.yaml",
        &json!({"nodes": [
            {"name": "me", "executable": "continuum",
             "args": ["--ros-args", "-r", "__node:={name}", "--params-file", "{config}/params.yaml", "${name}"],
             "env": {"RUST_LOG": "info", "LEVEL": 3}},
            {"name": "shell", "executable": "sh", "args": ["-c", "true"], "cwd": "work"},
        ]}),
    );
    let cfg = dir.s();
    let mut l = Launch::start(
        &["--json", "launch", "sys", "--dry-run"],
        None,
        &[("CONTINUUM_CONFIG_DIR", &cfg)],
    );
    let (status, out, err) = l.wait();
    assert!(status.success(), "{err}");
    let plan: serde_json::Value = serde_json::from_str(&out).expect("JSON plan");
    assert_eq!(plan["config_dir"], cfg.as_str());
    assert_eq!(plan["launch_file"], format!("{cfg}/launch/sys.yaml"));
    let me = &plan["nodes"][0];
    // A bare name is found next to the continuum binary first.
    let program = PathBuf::from(me["program"].as_str().unwrap());
    assert_eq!(
        program.canonicalize().unwrap(),
        Path::new(BIN).canonicalize().unwrap()
    );
    assert_eq!(
        me["args"],
        json!([
            "--ros-args",
            "-r",
            "__node:=me",
            "--params-file",
            format!("{cfg}/params.yaml"),
            "${name}"
        ])
    );
    assert_eq!(me["env"], json!({"RUST_LOG": "info", "LEVEL": "3"}));
    assert_eq!(me["restart"], "on-failure");
    let shell = &plan["nodes"][1];
    let sh = shell["program"].as_str().unwrap();
    assert!(sh.starts_with('/') && sh.ends_with("/sh"), "{sh}");
    assert_eq!(shell["cwd"], format!("{cfg}/work"));

    // Text form: shell-quoted command lines with the node prefix; the file given by path works the same.
    let path = dir.file("launch/sys.yaml");
    let (status, out, err) = Launch::file(&path, &["--dry-run"]).wait();
    assert!(status.success(), "{err}");
    assert!(out.contains(&format!("# config dir:  {cfg}")), "{out}");
    assert!(
        out.lines()
            .any(|l| l.starts_with("[me] LEVEL=3 RUST_LOG=info /")
                && l.ends_with(&format!("--params-file {cfg}/params.yaml '${{name}}'"))),
        "{out}"
    );
    assert!(
        out.lines()
            .any(|l| l.starts_with(&format!("[shell] cd {cfg}/work && /"))),
        "{out}"
    );
}

#[test]
fn dry_run_of_the_shoulder_system() {
    // The repository's own launch file, found as `./config/launch/shoulder.yaml`. Its executables are built by
    // other targets, so only the resolution of names and `{config}` is checked here, not the exit code.
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut l = Launch::start(
        &["launch", "shoulder", "--dry-run", "--json"],
        Some(repo),
        &[],
    );
    let (_, out, err) = l.wait();
    let plan: serde_json::Value =
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}\n{out}\n{err}"));
    let config = repo.join("config");
    assert_eq!(plan["config_dir"], config.to_str().unwrap());
    let names: Vec<&str> = plan["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["shoulder_hardware", "shoulder_controller"]);
    let params = config.join("shoulder.yaml");
    for (node, exe) in [
        (&plan["nodes"][0], "fake_hardware"),
        (&plan["nodes"][1], "shoulder_controller"),
    ] {
        assert_eq!(node["executable"], exe);
        let args: Vec<&str> = node["args"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_str().unwrap())
            .collect();
        assert!(args.contains(&params.to_str().unwrap()), "{args:?}");
        assert!(
            args.contains(&format!("__node:={}", node["name"].as_str().unwrap()).as_str()),
            "{args:?}"
        );
    }
}

#[test]
fn bad_arguments_exit_2() {
    let dir = TempDir::new("badargs");
    let (status, _, err) =
        Launch::start(&["launch", "no_such_system"], Some(dir.path()), &[]).wait();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains("<SYSTEM|FILE>") && err.contains("no_such_system"),
        "{err}"
    );
    let (status, _, err) = Launch::start(&["launch", "x", "--no-such-flag"], None, &[]).wait();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("--no-such-flag"), "{err}");

    // An invalid launch file names the field and value, and is a run-time failure (1).
    let bad = dir.write_launch(
        "bad.yaml",
        &json!({"nodes": [{"name": "a", "executable": "sh", "backoff": {"initial": -1.0}}]}),
    );
    let (status, _, err) = Launch::file(&bad, &[]).wait();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("nodes[0].backoff.initial = -1"), "{err}");
}

/// A stand-in recorder script (`recorder --output DIR [--topics T] --ros-args ...`): writes its arguments and
/// start time, and on SIGINT the time it got it, then exits 0 after 0.2 s (like a recorder closing its bag).
fn stand_in_recorder(dir: &TempDir) -> PathBuf {
    let p = dir.file("recorder_stand_in.sh");
    let script = "#!/bin/sh\n\
        trap 'date +%s.%N > DIR/recorder.int; got=1' INT\n\
        echo \"$@\" > DIR/recorder.args; date +%s.%N > DIR/recorder.start; echo $$ > DIR/recorder.pid\n\
        while [ -z \"$got\" ]; do sleep 0.02; done; sleep 0.2; exit 0\n"
        .replace("DIR", &dir.s());
    std::fs::write(&p, script).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    p
}

#[test]
fn record_starts_the_recorder_first_and_stops_it_after_every_other_node() {
    let dir = TempDir::new("record");
    // Ordinary nodes: write their start time, trap SIGINT, exit 0.5 s after it, writing the exit time.
    let node = |name: &str| {
        sh_node(
            name,
            &"date +%s.%N > DIR/NAME.start; trap 'got=1' INT; echo $$ > DIR/NAME.pid; touch DIR/NAME.ready; \
              while [ -z \"$got\" ]; do sleep 0.02; done; sleep 0.5; date +%s.%N > DIR/NAME.exit; exit 0"
                .replace("NAME", name),
            &dir,
        )
    };
    let launch = dir.write_launch("rec.yaml", &json!({"nodes": [node("a"), node("b")]}));
    let recorder = stand_in_recorder(&dir);
    let bag = dir.file("bag");
    let mut l = Launch::file(
        &launch,
        &[
            "--record",
            bag.to_str().unwrap(),
            "--record-topics",
            "/rod/setpoint,/diagnostics",
            "--recorder",
            recorder.to_str().unwrap(),
        ],
    );
    poll_until("nodes and recorder ready", || {
        ["a", "b"]
            .iter()
            .all(|n| dir.file(&format!("{n}.ready")).exists())
            && dir.file("recorder.start").exists()
    });
    l.ctrl_c();
    let (status, _, err) = l.wait();
    assert_eq!(status.code(), Some(0), "{err}");
    let t = |f: &str| -> f64 {
        read(&dir.file(f))
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{f}:\n{err}"))
    };
    // Started first: the others only RECORD_LEAD (1 s) after it.
    for n in ["a", "b"] {
        let lead = t(&format!("{n}.start")) - t("recorder.start");
        assert!(
            lead >= 0.95,
            "{n} started {lead:.3} s after the recorder:\n{err}"
        );
    }
    // Stopped last: its SIGINT only after both others had exited.
    let last_exit = t("a.exit").max(t("b.exit"));
    assert!(
        t("recorder.int") > last_exit,
        "recorder got SIGINT {:.3} s before the last node exited:\n{err}",
        last_exit - t("recorder.int")
    );
    assert!(
        err.contains("the other nodes have stopped: sent SIGINT to recorder"),
        "{err}"
    );
    assert!(
        err.contains("node 'recorder' exited with status 0"),
        "{err}"
    );
    assert_eq!(
        read(&dir.file("recorder.args")).trim(),
        format!(
            "--output {} --topics /rod/setpoint,/diagnostics --ros-args -r __node:=recorder",
            bag.display()
        )
    );
    assert_all_dead(&[
        dir.file("recorder.pid"),
        dir.file("a.pid"),
        dir.file("b.pid"),
    ]);
}

#[test]
fn dry_run_of_launch_all_with_record() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = TempDir::new("dryrec");
    let recorder = stand_in_recorder(&dir);
    let mut l = Launch::start(
        &[
            "--json",
            "launch",
            "all",
            "--dry-run",
            "--record",
            "bags/run1",
            "--recorder",
            recorder.to_str().unwrap(),
        ],
        Some(repo),
        &[],
    );
    let (_, out, err) = l.wait();
    let plan: serde_json::Value =
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}\n{out}\n{err}"));
    let nodes = plan["nodes"].as_array().unwrap();
    let names: Vec<&str> = nodes.iter().map(|n| n["name"].as_str().unwrap()).collect();
    // all.yaml runs its ten nodes in one container process
    assert_eq!(names, ["recorder", "container"]);
    let hosted: Vec<&str> = nodes[1]["hosts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(
        hosted,
        [
            "shoulder_hardware",
            "shoulder_controller",
            "backbone_setpoints",
            "snake_hardware",
            "continuum_torques",
            "rod_hardware",
            "boundary_damper",
            "spatial_setpoints",
            "spatial_hardware",
            "spatial_torques"
        ]
    );
    // the container's command line: `--node EXE ARGS...` per hosted node, each with its own node name
    let args: Vec<&str> = nodes[1]["args"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    assert_eq!(args.iter().filter(|a| **a == "--node").count(), 10);
    for n in &hosted {
        assert!(
            args.contains(&format!("__node:={n}").as_str()),
            "{n}: {args:?}"
        );
    }
    let rec = &nodes[0];
    assert_eq!(rec["stop_after_others"], true);
    assert_eq!(rec["start_delay"], 0.0);
    assert_eq!(rec["restart"], "never");
    assert_eq!(
        rec["program"].as_str().map(PathBuf::from),
        Some(recorder.clone())
    );
    assert_eq!(
        rec["args"],
        json!([
            "--output",
            repo.join("bags/run1").to_str().unwrap(),
            "--ros-args",
            "-r",
            "__node:=recorder"
        ])
    );
    for n in &nodes[1..] {
        assert_eq!(n["stop_after_others"], false, "{n}");
        assert_eq!(n["start_delay"], 1.0, "{n}");
    }
    // Without --record nothing is delayed and there is no recorder.
    let (_, out, _) =
        Launch::start(&["--json", "launch", "all", "--dry-run"], Some(repo), &[]).wait();
    let plan: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(plan["nodes"].as_array().unwrap().len(), 1);
    assert!(plan["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .all(|n| n["start_delay"] == 0.0 && n["name"] != "recorder"));
}

#[test]
fn dry_run_of_launch_all_with_foxglove() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let plan_of = |extra: &[&str]| {
        let mut args = vec!["--json", "launch", "all", "--dry-run"];
        args.extend_from_slice(extra);
        let (code, out, err) = Launch::start(&args, Some(repo), &[]).wait();
        (code, out, err)
    };
    // `--foxglove` alone: the bridge on localhost:8765, after the container, nothing delayed
    let (_, out, err) = plan_of(&["--foxglove"]);
    let plan: serde_json::Value =
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}\n{out}\n{err}"));
    let nodes = plan["nodes"].as_array().unwrap();
    let names: Vec<&str> = nodes.iter().map(|n| n["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["container", "foxglove"]);
    let fox = &nodes[1];
    assert_eq!(fox["executable"], "foxglove_bridge");
    assert_eq!(fox["restart"], "on-failure");
    assert_eq!(fox["required"], false);
    assert!(nodes.iter().all(|n| n["start_delay"] == 0.0), "{nodes:?}");
    assert_eq!(
        fox["args"],
        json!([
            "--listen",
            "127.0.0.1:8765",
            "--ros-args",
            "-r",
            "__node:=foxglove"
        ])
    );
    // a port alone stays on localhost; an address is kept (IPv6 in brackets)
    for (given, want) in [
        ("9000", "127.0.0.1:9000"),
        ("0.0.0.0:8765", "0.0.0.0:8765"),
        ("[::1]:0", "[::1]:0"),
    ] {
        let (_, out, err) = plan_of(&["--foxglove", given]);
        let plan: serde_json::Value =
            serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}\n{out}\n{err}"));
        assert_eq!(plan["nodes"][1]["args"][1], want, "{given}");
    }
    // a bad address: usage error (exit 2) naming the flag and the range, before anything starts
    let (code, _, err) = plan_of(&["--foxglove", "127.0.0.1:99999"]);
    assert_eq!(code.code(), Some(2), "{err}");
    assert!(
        err.contains("--foxglove") && err.contains("[0, 65535]"),
        "{err}"
    );
}

/// Every launch file we ship parses and resolves (`--dry-run` exits 0 only when the file is valid and every
/// executable is found), also with `--lifecycle manual` (every node of ours gets `autostart:=false`).
#[test]
fn every_shipped_launch_file_resolves() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/launch");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap().flatten() {
        let p = e.path();
        if p.extension().is_none_or(|x| x != "yaml") {
            continue;
        }
        n += 1;
        for extra in [&[][..], &["--lifecycle", "manual"][..]] {
            let out = std::process::Command::new(BIN)
                .arg("launch")
                .arg(&p)
                .arg("--dry-run")
                .args(extra)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{} {extra:?}: {}",
                p.display(),
                String::from_utf8_lossy(&out.stderr)
            );
            let text = String::from_utf8_lossy(&out.stdout);
            if !extra.is_empty() {
                assert!(text.contains("autostart:=false"), "{}: {text}", p.display());
            }
        }
    }
    assert!(n >= 10, "only {n} launch files in {}", dir.display());
}
