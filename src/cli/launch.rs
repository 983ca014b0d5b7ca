//! `continuum launch <SYSTEM|FILE>`: start a system's nodes as child processes and supervise them.
//!
//! # Finding the launch file
//! A path (contains `/` or ends in `.yaml`/`.yml`) is used directly. A system name `shoulder` is
//! `<config>/launch/shoulder.yaml`, where `<config>` is the first of these that has it:
//! 1. `--config-dir DIR` (if given, the only place searched),
//! 2. `$CONTINUUM_CONFIG_DIR`,
//! 3. `./config` (relative to the working directory),
//! 4. `<dir of the continuum executable>/../../config`: the repository's `config/` when running
//!    `target/debug/continuum` or `target/release/continuum`.
//!
//! The *config dir* (placeholder `{config}`) is that `<config>`; for a path it is `--config-dir` if given, else
//! the file's directory, or its parent if the directory is called `launch` (so `config/launch/x.yaml` and the
//! system name `x` behave the same).
//!
//! # Launch file format
//! ```yaml
//! # Top level (all optional except `nodes`):
//! sigterm_timeout: 5.0    # s from SIGINT to SIGTERM at shutdown
//! sigkill_timeout: 2.0    # s from SIGTERM to SIGKILL
//! nodes:                  # started in this order, without waiting for each other
//!   - name: shoulder_hardware      # [A-Za-z0-9_]+, unique; output prefix `[name] `, log `<name>.log`
//!     executable: fake_hardware    # bare name: next to the continuum binary first, then $PATH;
//!                                  # with a `/`: a path, relative to the config dir
//!     args: ["--ros-args", "-r", "__node:={name}", "--params-file", "{config}/shoulder.yaml"]
//!     env: {RUST_LOG: info}        # added to continuum's environment; scalar values
//!     cwd: .                       # working directory, relative to the config dir (default: continuum's)
//!     restart: on-failure          # never | on-failure (default) | always
//!     max_restarts: 10             # restarts since the last stable run before giving up
//!     backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}   # s; the delay doubles per restart up to
//!                                  # `max`; a run >= `reset_after` resets delay and restart count
//!     startup_grace: 2.0           # s; the first run failing sooner is a start-up failure
//!     required: false              # true: when this node stops for good, the whole launch stops
//!     start_delay: 0.0             # s after the launch starts before the first start
//!     stop_after_others: false     # true: at shutdown, SIGINT only once every other node has exited
//! ```
//! `--record DIR` adds such a node itself (see [`add_recorder`]): the recorder first, the others
//! [`RECORD_LEAD`] s later, the recorder stopped after them. `--foxglove [[ADDR:]PORT]` adds the live-view
//! node `foxglove` ([`add_foxglove`]). The live status: [`status`].
//! Placeholders, substituted in `executable`, `args`, `env` values and `cwd`: `{config}` (the config dir,
//! absolute), `{name}` (the node name), `{exe_dir}` (the directory of the `continuum` executable). Anything
//! else in braces is left alone, and so is a placeholder right after `$` (`${name}` in a shell script).
//! Unknown keys are errors. Every node's stdin is `/dev/null`.
//!
//! # Supervision
//! - Output: every line of a node's stdout (stderr) goes to `continuum`'s stdout (stderr) as `[name] line`;
//!   the supervisor's own messages go to stderr as `[continuum] ...`. With `--log-dir DIR` each node's lines
//!   (without the prefix) and the supervisor's messages about it are also appended to `DIR/<name>.log`.
//! - Start-up failure: a node that cannot be spawned, or whose *first* run exits non-zero (or by a signal)
//!   within `startup_grace`, is not restarted: the others are stopped and `continuum` exits 1 with a message
//!   naming the node and its exit status. A missing executable is reported before anything is started.
//! - Restarts follow `restart`, with the exponential back-off above; after `max_restarts` restarts without a
//!   stable run the node is left stopped (and, if `required`, the launch shuts down, exit 1 if it failed).
//!   When all nodes have stopped for good on their own, `continuum` exits 0 if the last run of each
//!   succeeded, else 1.
//!
//! # Signals
//! Every node runs in **its own process group** (`setpgid(0, 0)`), so the SIGINT that a terminal's Ctrl-C
//! sends to the foreground group reaches only `continuum`, never the nodes directly. On SIGINT, SIGTERM or
//! SIGHUP, `continuum` sends **one** SIGINT to each node's process group (the node and anything it started),
//! then SIGTERM after `sigterm_timeout` to the groups still running, then SIGKILL after `sigkill_timeout`; a
//! second signal to `continuum` skips to the next step. Nodes with `stop_after_others` are left out of that
//! wave; once every other node has exited they get the same sequence (SIGINT, then SIGTERM and SIGKILL after
//! the same timeouts). When every node has exited, `continuum` exits 0.
//! So each node sees exactly one SIGINT per shutdown, however `continuum` was signalled. When a node's main
//! process exits, whatever is left in its process group is killed (SIGKILL), so a restart starts clean.
//! On Linux each node also gets `PR_SET_PDEATHSIG = SIGTERM`: if `continuum` itself dies (even by SIGKILL),
//! the nodes are not left running unsupervised. Job control (Ctrl-Z) stops only `continuum`, not the nodes.
//!
//! # Exit codes
//! 0 clean (signal-initiated shutdown, or every node done with status 0); 1 a node failed (start-up failure,
//! a required node stopped with a failure, an invalid launch file, `--dry-run` with an executable not found);
//! 2 bad argument (system not found).

pub mod file;
pub mod lifecycle;
pub mod output;
pub mod status;
pub mod supervise;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;

use super::{LaunchArgs, UsageError};
use file::{LaunchError, Plan};
use supervise::Outcome;

/// Environment variable naming a config dir searched first for system names.
pub const CONFIG_DIR_ENV: &str = "CONTINUUM_CONFIG_DIR";

fn exe_dir() -> Option<PathBuf> {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
}

/// Find, read and resolve the launch file named by `args` (no process is started).
pub fn load_plan(args: &LaunchArgs, exe_dir: Option<&Path>) -> anyhow::Result<Plan> {
    let env_dir = std::env::var(CONFIG_DIR_ENV).ok();
    let search = file::config_search_dirs(args.config_dir.as_deref(), env_dir.as_deref(), exe_dir);
    let located = match file::locate(&args.system, &search, args.config_dir.as_deref()) {
        Ok(l) => l,
        Err(e @ LaunchError::SystemNotFound { .. }) => {
            return Err(UsageError::new("<SYSTEM|FILE>", e.to_string()).into())
        }
        Err(e) => return Err(e.into()),
    };
    let text = match std::fs::read_to_string(&located.file) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(UsageError::new(
                "<SYSTEM|FILE>",
                format!("launch file {} does not exist", located.file.display()),
            )
            .into())
        }
        Err(source) => {
            return Err(LaunchError::Read {
                path: located.file.clone(),
                source,
            }
            .into())
        }
    };
    let parsed = file::parse(&text, &located.file)?;
    let mut plan = file::plan(&located, &parsed, exe_dir);
    if let Some(dir) = &args.record {
        add_recorder(
            &mut plan,
            dir,
            args.record_topics.as_deref(),
            &args.recorder,
            exe_dir,
        )?;
    }
    if args.lifecycle != lifecycle::LifecycleMode::Auto {
        lifecycle::disable_autostart(&mut plan);
    }
    if let Some(spec) = &args.foxglove {
        add_foxglove(&mut plan, spec, exe_dir)?;
    }
    Ok(plan)
}

/// Name of the bridge node added by `--foxglove`.
pub const FOXGLOVE_NODE: &str = "foxglove";

/// Executable of the bridge node added by `--foxglove`.
pub const FOXGLOVE_EXE: &str = "foxglove_bridge";

/// `--foxglove [ADDR:]PORT`: append `foxglove_bridge --listen ADDR:PORT --ros-args -r __node:=foxglove` to
/// `plan` (see [`crate::bus::foxglove`]). The address is checked here, before anything starts.
///
/// The bridge is a node of its own rather than a server in this process: the supervisor stays small and
/// cannot be taken down by a client; the bridge's cost exists only with `--foxglove`, and with no client
/// connected it is one idle DDS participant and TCP listener (readers are created per topic when a client
/// subscribes). It starts with the others (a live view needs no lead: it shows what is published from when a
/// client subscribes), is restarted on failure, and is not `required`: if it fails at start-up (e.g. the
/// port is taken) the launch stops with exit 1 and says so; a later crash leaves control running.
pub fn add_foxglove(plan: &mut Plan, spec: &str, exe_dir: Option<&Path>) -> anyhow::Result<()> {
    let listen = crate::bus::foxglove::parse_listen(spec, "--foxglove")
        .map_err(|e| UsageError::new("--foxglove", e))?;
    if plan.nodes.iter().any(|n| n.name == FOXGLOVE_NODE) {
        return Err(UsageError::new(
            "--foxglove",
            format!(
                "the launch file already has a node named '{FOXGLOVE_NODE}' (run it without --foxglove)"
            ),
        )
        .into());
    }
    let args = vec![
        "--listen".to_string(),
        listen.to_string(),
        "--ros-args".into(),
        "-r".into(),
        format!("__node:={FOXGLOVE_NODE}"),
    ];
    plan.nodes.push(file::NodePlan {
        name: FOXGLOVE_NODE.into(),
        executable: FOXGLOVE_EXE.into(),
        program: file::resolve_executable(FOXGLOVE_EXE, &plan.config_dir, exe_dir),
        args,
        env: [("RUST_LOG".to_string(), "info".to_string())].into(),
        cwd: None,
        restart: file::Restart::OnFailure,
        max_restarts: 10,
        backoff: file::BackoffSpec::default(),
        startup_grace: 2.0,
        required: false,
        start_delay: 0.0,
        stop_after_others: false,
        hosts: vec![],
    });
    Ok(())
}

/// Seconds between the recorder's start and the other nodes' (so its readers exist before they publish).
pub const RECORD_LEAD: f64 = 1.0;

/// Name of the recorder node added by `--record`.
pub const RECORDER_NODE: &str = "recorder";

fn absolute_from_cwd(p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(p)
    }
}

/// `--record DIR`: put `recorder --output DIR [--topics ...] --ros-args -r __node:=recorder` first in `plan`,
/// stopped after the others (`stop_after_others`), and delay every other node by [`RECORD_LEAD`].
///
/// The recorder is not restarted (a second run would find its bag directory taken) and not `required`: if it
/// fails within its start-up grace (e.g. it cannot create DIR) the launch stops with exit 1; a later crash is
/// reported and control goes on.
pub fn add_recorder(
    plan: &mut Plan,
    dir: &Path,
    topics: Option<&str>,
    recorder: &str,
    exe_dir: Option<&Path>,
) -> anyhow::Result<()> {
    if plan.nodes.iter().any(|n| n.name == RECORDER_NODE) {
        return Err(UsageError::new(
            "--record",
            format!(
                "the launch file already has a node named '{RECORDER_NODE}' (run it without --record)"
            ),
        )
        .into());
    }
    let program = if recorder.contains('/') {
        file::resolve_executable(
            &absolute_from_cwd(Path::new(recorder)).to_string_lossy(),
            &plan.config_dir,
            exe_dir,
        )
    } else {
        file::resolve_executable(recorder, &plan.config_dir, exe_dir)
    };
    let mut args = vec![
        "--output".to_string(),
        absolute_from_cwd(dir).to_string_lossy().into_owned(),
    ];
    if let Some(t) = topics {
        args.push("--topics".into());
        args.push(t.to_string());
    }
    args.extend(
        ["--ros-args", "-r", &format!("__node:={RECORDER_NODE}")]
            .iter()
            .map(|s| s.to_string()),
    );
    for n in &mut plan.nodes {
        n.start_delay += RECORD_LEAD;
    }
    plan.nodes.insert(
        0,
        file::NodePlan {
            name: RECORDER_NODE.into(),
            executable: recorder.into(),
            program,
            args,
            env: [("RUST_LOG".to_string(), "info".to_string())].into(),
            cwd: None,
            restart: file::Restart::Never,
            max_restarts: 0,
            backoff: file::BackoffSpec::default(),
            startup_grace: 2.0,
            required: false,
            start_delay: 0.0,
            stop_after_others: true,
            hosts: vec![],
        },
    );
    Ok(())
}

/// `continuum launch`: run (or with `--dry-run` print) the system; returns the exit code.
pub fn run(args: &LaunchArgs, json: bool) -> anyhow::Result<ExitCode> {
    let exe_dir = exe_dir();
    let plan = load_plan(args, exe_dir.as_deref())?;
    if args.dry_run {
        print_plan(&plan, json)?;
        return match plan.check_executables(exe_dir.as_deref()) {
            Ok(()) => Ok(ExitCode::SUCCESS),
            Err(e) => {
                eprintln!("continuum: warning: {e}");
                Ok(ExitCode::from(super::EXIT_FAILURE))
            }
        };
    }
    plan.check_executables(exe_dir.as_deref())
        .context("cannot start the system")?;

    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot create the tokio runtime")?;
    let mode = output::StatusMode::detect();
    let interval = match args.status_interval {
        Some(s) if s.is_finite() && s > 0.0 => s,
        Some(s) => {
            return Err(UsageError::new(
                "--status-interval",
                format!("{s}: must be a number of seconds > 0"),
            )
            .into())
        }
        None if mode == output::StatusMode::Terminal => 0.5,
        None => 5.0,
    };
    let outcome = runtime.block_on(async {
        let names = plan.nodes.iter().map(|n| n.name.clone()).collect();
        let out = output::Output::start(names, args.log_dir.as_deref(), mode)
            .context("cannot open the log files")?;
        let monitor = if args.no_status {
            None
        } else {
            status::Monitor::start(&plan, out.tx(), Duration::from_secs_f64(interval))
        };
        let manager = if args.lifecycle == lifecycle::LifecycleMode::Ordered {
            let nodes = lifecycle::managed_nodes(&plan);
            Some(lifecycle::Manager::start(nodes, out.tx()).context("lifecycle manager")?)
        } else {
            None
        };
        let before_stop = manager.as_ref().map(lifecycle::Manager::takedown_handle);
        let outcome = supervise::supervise(&plan, out.tx(), before_stop).await;
        if let Some(m) = manager {
            let _ = tokio::task::spawn_blocking(move || m.stop()).await;
        }
        // Every node has exited: the status node leaves the domain, then the output is flushed.
        if let Some(m) = monitor {
            let _ = tokio::task::spawn_blocking(move || m.stop()).await;
        }
        out.finish().await;
        outcome
    })?;
    match outcome {
        Outcome::Signal(_) => Ok(ExitCode::SUCCESS),
        Outcome::StartupFailure { node, exit, ran } => {
            anyhow::bail!("node '{node}' failed at start-up: it {exit} after {ran:.2} s")
        }
        Outcome::RequiredStopped { node, exit } if !exit.success() => {
            anyhow::bail!("required node '{node}' stopped for good: it {exit}")
        }
        Outcome::RequiredStopped { .. } => Ok(ExitCode::SUCCESS),
        Outcome::AllStopped { failed } if failed.is_empty() => Ok(ExitCode::SUCCESS),
        Outcome::AllStopped { failed } => {
            let list: Vec<String> = failed.iter().map(|(n, e)| format!("'{n}' {e}")).collect();
            anyhow::bail!("all nodes stopped; failed: {}", list.join(", "))
        }
    }
}

/// Print the resolved plan: shell-style command lines, or JSON with `json`.
pub fn print_plan(plan: &Plan, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(plan)?);
        return Ok(());
    }
    println!("# launch file: {}", plan.launch_file.display());
    println!("# config dir:  {}", plan.config_dir.display());
    println!(
        "# shutdown: SIGINT, SIGTERM after {} s, SIGKILL after {} s more",
        plan.sigterm_timeout, plan.sigkill_timeout
    );
    for n in &plan.nodes {
        let mut line = String::new();
        if let Some(cwd) = &n.cwd {
            line.push_str(&format!(
                "cd {} && ",
                file::shell_quote(&cwd.to_string_lossy())
            ));
        }
        for (k, v) in &n.env {
            line.push_str(&format!("{k}={} ", file::shell_quote(v)));
        }
        match &n.program {
            Some(p) => line.push_str(&file::shell_quote(&p.to_string_lossy())),
            None => line.push_str(&format!("<not found: {}>", n.executable)),
        }
        for a in &n.args {
            line.push(' ');
            line.push_str(&file::shell_quote(a));
        }
        println!("[{}] {line}", n.name);
        println!(
            "#   restart: {}, max_restarts: {}, backoff: {}..{} s (reset after {} s), startup_grace: {} s{}{}{}",
            n.restart.as_str(),
            n.max_restarts,
            n.backoff.initial,
            n.backoff.max,
            n.backoff.reset_after,
            n.startup_grace,
            if n.required { ", required" } else { "" },
            if n.start_delay > 0.0 {
                format!(", start_delay: {} s", n.start_delay)
            } else {
                String::new()
            },
            if n.stop_after_others {
                ", stopped after the others"
            } else {
                ""
            }
        );
    }
    Ok(())
}
