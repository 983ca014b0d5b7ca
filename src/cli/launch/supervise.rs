//! The supervisor: spawn the nodes, restart them with back-off, forward signals, shut down in stages.
//!
//! See the [parent module](super) for the behaviour; this is a single-task event loop on a current-thread
//! tokio runtime (so every child is forked from the main thread, which matters for `PR_SET_PDEATHSIG`).

/// Grace before SIGTERM for the `stop_after_others` wave (the recorder drains up to 30 s, then closes its bag).
pub const LAST_WAVE_SIGTERM_TIMEOUT: Duration = Duration::from_secs(35);

use std::fmt;
use std::process::{ExitStatus, Stdio};
use std::time::Duration;

use tokio::signal::unix::{signal, SignalKind};
use tokio::sync::mpsc;
use tokio::task::JoinSet;
use tokio::time::Instant;

use super::file::{NodePlan, Plan, Restart};
use super::output::{OutputTx, Stream};

/// How a node's run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ExitInfo {
    /// Exited with this status code.
    Code(i32),
    /// Killed by this signal.
    Signal(i32),
    /// Could not be started (or waited for): the OS error.
    SpawnError(String),
}

impl ExitInfo {
    fn from_status(s: ExitStatus) -> Self {
        use std::os::unix::process::ExitStatusExt;
        match (s.code(), s.signal()) {
            (Some(c), _) => ExitInfo::Code(c),
            (None, Some(sig)) => ExitInfo::Signal(sig),
            (None, None) => ExitInfo::SpawnError(format!("unknown exit status {s:?}")),
        }
    }

    /// Whether this is a clean exit (status 0).
    pub fn success(&self) -> bool {
        *self == ExitInfo::Code(0)
    }
}

impl fmt::Display for ExitInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExitInfo::Code(c) => write!(f, "exited with status {c}"),
            ExitInfo::Signal(s) => write!(f, "was killed by signal {s} ({})", signal_name(*s)),
            ExitInfo::SpawnError(e) => write!(f, "could not be started: {e}"),
        }
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGINT => "SIGINT",
        libc::SIGTERM => "SIGTERM",
        libc::SIGKILL => "SIGKILL",
        libc::SIGHUP => "SIGHUP",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGILL => "SIGILL",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGQUIT => "SIGQUIT",
        _ => "signal",
    }
}

/// Why the supervisor stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// SIGINT/SIGTERM/SIGHUP received; every node was stopped.
    Signal(&'static str),
    /// A node failed on its first run, within its start-up grace (or could not be spawned).
    StartupFailure {
        /// The node.
        node: String,
        /// How it ended.
        exit: ExitInfo,
        /// How long it ran, s.
        ran: f64,
    },
    /// A `required: true` node stopped for good.
    RequiredStopped {
        /// The node.
        node: String,
        /// How its last run ended.
        exit: ExitInfo,
    },
    /// Every node stopped for good on its own; the failed ones, with how they ended.
    AllStopped {
        /// Nodes whose last run failed.
        failed: Vec<(String, ExitInfo)>,
    },
}

/// Exponential restart back-off: `initial`, doubling up to `max`.
#[derive(Debug, Clone)]
pub struct Backoff {
    initial: Duration,
    max: Duration,
    last: Option<Duration>,
}

impl Backoff {
    /// A back-off starting at `initial` and capped at `max`.
    pub fn new(initial: Duration, max: Duration) -> Self {
        Self {
            initial,
            max,
            last: None,
        }
    }

    /// The next delay: `initial` first, then double the previous one, at most `max`.
    pub fn next_delay(&mut self) -> Duration {
        let d = match self.last {
            None => self.initial,
            Some(l) => (l * 2).min(self.max),
        };
        self.last = Some(d);
        d
    }

    /// Start again from `initial`.
    pub fn reset(&mut self) {
        self.last = None;
    }
}

#[derive(Debug, Clone, Copy)]
enum Phase {
    /// Running as process group `pid`.
    Running { pid: i32, started: Instant },
    /// Waiting to be restarted.
    Waiting { until: Instant },
    /// Stopped for good.
    Stopped,
}

struct Node {
    plan: NodePlan,
    phase: Phase,
    starts: u32,
    restarts: u32,
    backoff: Backoff,
    last_exit: Option<ExitInfo>,
}

struct Exited {
    node: usize,
    exit: ExitInfo,
    at: Instant,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Stage {
    Int,
    Term,
    Kill,
}

struct Shutdown {
    stage: Stage,
    next_at: Option<Instant>,
    reason: Outcome,
    /// false: stopping the ordinary nodes; true: they are all gone, stopping the `stop_after_others` ones.
    last_wave: bool,
}

/// Work run on the first signal of a signal-initiated shutdown, before the SIGINT wave (the ordered lifecycle
/// takedown of `--lifecycle ordered`): the wave starts when its receiver resolves, on a second signal, or after
/// [`BEFORE_STOP_LIMIT`], whichever comes first; a shutdown begun meanwhile for another reason goes on as it is.
pub type BeforeStop = Box<dyn FnOnce() -> tokio::sync::oneshot::Receiver<()> + Send>;

/// Run `plan` until it ends (see [`Outcome`]); output goes to `out`; `before_stop`: see [`BeforeStop`].
pub async fn supervise(
    plan: &Plan,
    out: OutputTx,
    mut before_stop: Option<BeforeStop>,
) -> anyhow::Result<Outcome> {
    // Register the handlers before the first fork, so that no signal is lost and children never inherit a
    // SIG_IGN disposition for them (handled signals are reset to default by exec).
    let mut sigint = signal(SignalKind::interrupt())?;
    let mut sigterm = signal(SignalKind::terminate())?;
    let mut sighup = signal(SignalKind::hangup())?;

    let (exit_tx, mut exit_rx) = mpsc::unbounded_channel();
    let mut s = Supervisor {
        nodes: plan
            .nodes
            .iter()
            .map(|p| Node {
                plan: p.clone(),
                phase: Phase::Stopped,
                starts: 0,
                restarts: 0,
                backoff: Backoff::new(
                    Duration::from_secs_f64(p.backoff.initial),
                    Duration::from_secs_f64(p.backoff.max),
                ),
                last_exit: None,
            })
            .collect(),
        sigterm_timeout: Duration::from_secs_f64(plan.sigterm_timeout),
        sigkill_timeout: Duration::from_secs_f64(plan.sigkill_timeout),
        out,
        exit_tx,
        pumps: JoinSet::new(),
        shutdown: None,
    };

    let t0 = Instant::now();
    for i in 0..s.nodes.len() {
        let delay = s.nodes[i].plan.start_delay;
        if delay > 0.0 {
            // Started by the timer, like a restart (but counted as the first start).
            s.nodes[i].phase = Phase::Waiting {
                until: t0 + Duration::from_secs_f64(delay),
            };
            continue;
        }
        if let Err(e) = s.spawn(i) {
            let name = s.nodes[i].plan.name.clone();
            let exit = ExitInfo::SpawnError(e.to_string());
            s.out.notice(Some(i), format!("node '{name}' {exit}"));
            s.nodes[i].last_exit = Some(exit.clone());
            s.begin_shutdown(Outcome::StartupFailure {
                node: name,
                exit,
                ran: 0.0,
            });
            break;
        }
    }

    let mut pre_stop: Option<tokio::sync::oneshot::Receiver<()>> = None;
    let mut pre_signal = "SIGINT";
    let mut pre_deadline = Instant::now();
    let outcome = loop {
        let running = s
            .nodes
            .iter()
            .any(|n| matches!(n.phase, Phase::Running { .. }));
        if !running {
            if let Some(sd) = &s.shutdown {
                break sd.reason.clone();
            }
            if s.nodes.iter().all(|n| matches!(n.phase, Phase::Stopped)) {
                let failed = s
                    .nodes
                    .iter()
                    .filter_map(|n| match &n.last_exit {
                        Some(e) if !e.success() => Some((n.plan.name.clone(), e.clone())),
                        _ => None,
                    })
                    .collect();
                break Outcome::AllStopped { failed };
            }
        }
        let deadline = s.next_deadline();
        let signal = tokio::select! {
            Some(ev) = exit_rx.recv() => { s.on_exit(ev); None }
            Some(()) = sigint.recv() => Some("SIGINT"),
            Some(()) = sigterm.recv() => Some("SIGTERM"),
            Some(()) = sighup.recv() => Some("SIGHUP"),
            _ = wait_opt(&mut pre_stop, pre_deadline) => {
                pre_stop = None;
                if s.shutdown.is_none() {
                    s.on_signal(pre_signal);
                }
                None
            }
            () = sleep_until_opt(deadline) => { s.on_timer(); None }
        };
        if let Some(name) = signal {
            match before_stop.take() {
                Some(f) if s.shutdown.is_none() => {
                    s.out.notice(
                        None,
                        format!("received {name}: the lifecycle takedown first (again to skip it)"),
                    );
                    pre_stop = Some(f());
                    pre_signal = name;
                    pre_deadline = Instant::now() + BEFORE_STOP_LIMIT;
                }
                _ if pre_stop.take().is_some() => s.on_signal(pre_signal),
                _ => s.on_signal(name),
            }
        }
    };

    // Let the pipe readers reach EOF (they do once every process of a group is gone), but don't hang on a
    // descendant that escaped its process group and still holds a pipe.
    let pumps = std::mem::take(&mut s.pumps);
    let _ = tokio::time::timeout(Duration::from_secs(1), pumps.join_all()).await;
    Ok(outcome)
}

/// At most this long between the first signal and the SIGINT wave while a [`BeforeStop`] runs.
pub const BEFORE_STOP_LIMIT: Duration = Duration::from_secs(10);

async fn wait_opt(rx: &mut Option<tokio::sync::oneshot::Receiver<()>>, deadline: Instant) {
    match rx {
        Some(r) => {
            let _ = tokio::time::timeout_at(deadline, r).await;
        }
        None => std::future::pending().await,
    }
}

async fn sleep_until_opt(deadline: Option<Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}

struct Supervisor {
    nodes: Vec<Node>,
    sigterm_timeout: Duration,
    sigkill_timeout: Duration,
    out: OutputTx,
    exit_tx: mpsc::UnboundedSender<Exited>,
    pumps: JoinSet<()>,
    shutdown: Option<Shutdown>,
}

impl Supervisor {
    fn spawn(&mut self, i: usize) -> std::io::Result<()> {
        // Counted even if the spawn fails, so that a failed restart is not mistaken for a first start.
        self.nodes[i].starts += 1;
        let plan = &self.nodes[i].plan;
        let program = plan.program.clone().ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("executable '{}' not found", plan.executable),
            )
        })?;
        let mut cmd = tokio::process::Command::new(&program);
        cmd.args(&plan.args)
            .envs(&plan.env)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            // Own process group: the terminal's Ctrl-C reaches only `continuum`, which forwards it exactly
            // once, to the whole group (so a node's own children get it too).
            .process_group(0)
            .kill_on_drop(false);
        if let Some(cwd) = &plan.cwd {
            cmd.current_dir(cwd);
        }
        #[cfg(target_os = "linux")]
        {
            let parent = std::process::id() as libc::pid_t;
            // SAFETY: the closure runs in the forked child before exec and only makes async-signal-safe
            // system calls (prctl, getppid); it allocates nothing.
            unsafe {
                cmd.pre_exec(move || {
                    // If `continuum` dies (even by SIGKILL), the node gets SIGTERM instead of living on unseen.
                    if libc::prctl(
                        libc::PR_SET_PDEATHSIG,
                        libc::SIGTERM as libc::c_ulong,
                        0,
                        0,
                        0,
                    ) != 0
                    {
                        return Err(std::io::Error::last_os_error());
                    }
                    if libc::getppid() != parent {
                        return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
                    }
                    Ok(())
                });
            }
        }
        let mut child = cmd
            .spawn()
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", program.display())))?;
        let pid = child.id().map(|p| p as i32).unwrap_or(0);
        let started = Instant::now();
        if let Some(o) = child.stdout.take() {
            self.pumps
                .spawn(self.out.clone().pump(i, Stream::Stdout, o));
        }
        if let Some(e) = child.stderr.take() {
            self.pumps
                .spawn(self.out.clone().pump(i, Stream::Stderr, e));
        }
        let tx = self.exit_tx.clone();
        tokio::spawn(async move {
            let exit = match child.wait().await {
                Ok(s) => ExitInfo::from_status(s),
                Err(e) => ExitInfo::SpawnError(format!("wait failed: {e}")),
            };
            let at = Instant::now();
            // Whatever the node left behind in its process group goes with it (and releases our pipes).
            if pid > 0 {
                // SAFETY: plain system call; a group that no longer exists gives ESRCH.
                unsafe { libc::kill(-pid, libc::SIGKILL) };
            }
            let _ = tx.send(Exited { node: i, exit, at });
        });
        self.nodes[i].phase = Phase::Running { pid, started };
        Ok(())
    }

    fn next_deadline(&self) -> Option<Instant> {
        let restarts = self.nodes.iter().filter_map(|n| match n.phase {
            Phase::Waiting { until } => Some(until),
            _ => None,
        });
        restarts
            .chain(self.shutdown.as_ref().and_then(|s| s.next_at))
            .min()
    }

    fn running(&self) -> impl Iterator<Item = (usize, i32)> + '_ {
        self.nodes
            .iter()
            .enumerate()
            .filter_map(|(i, n)| match n.phase {
                Phase::Running { pid, .. } => Some((i, pid)),
                _ => None,
            })
    }

    /// Whether a node of the given wave (`stop_after_others` = `last`) is running.
    fn wave_running(&self, last: bool) -> bool {
        self.running()
            .any(|(i, _)| self.nodes[i].plan.stop_after_others == last)
    }

    /// Send `sig` to the process group of every running node of the current shutdown wave (all ordinary
    /// nodes, or once they are gone the `stop_after_others` ones); returns their names.
    fn signal_all(&self, sig: i32) -> Vec<String> {
        let last = self.shutdown.as_ref().is_some_and(|s| s.last_wave);
        let mut names = Vec::new();
        for (i, pid) in self.running() {
            if self.nodes[i].plan.stop_after_others != last {
                continue;
            }
            if pid > 0 {
                // SAFETY: plain system call on a process group we created.
                unsafe { libc::kill(-pid, sig) };
            }
            names.push(self.nodes[i].plan.name.clone());
        }
        names
    }

    fn begin_shutdown(&mut self, reason: Outcome) {
        if self.shutdown.is_some() {
            return;
        }
        for n in &mut self.nodes {
            if let Phase::Waiting { .. } = n.phase {
                n.phase = Phase::Stopped;
            }
        }
        self.shutdown = Some(Shutdown {
            stage: Stage::Int,
            next_at: Some(Instant::now() + self.sigterm_timeout),
            reason,
            last_wave: false,
        });
        if !self.wave_running(false) {
            self.begin_last_wave();
            return;
        }
        let names = self.signal_all(libc::SIGINT);
        if !names.is_empty() {
            self.out.notice(
                None,
                format!("shutting down: sent SIGINT to {}", names.join(", ")),
            );
        }
    }

    /// Every ordinary node is gone: SIGINT to the `stop_after_others` nodes, with fresh escalation timers (at
    /// least [`LAST_WAVE_SIGTERM_TIMEOUT`] before SIGTERM).
    fn begin_last_wave(&mut self) {
        let Some(sd) = self.shutdown.as_mut() else {
            return;
        };
        if sd.last_wave {
            return;
        }
        sd.last_wave = true;
        sd.stage = Stage::Int;
        // the recorder drains its readers for up to 30 s (`recorder --drain`) before it closes the bag
        sd.next_at = Some(Instant::now() + self.sigterm_timeout.max(LAST_WAVE_SIGTERM_TIMEOUT));
        let names = self.signal_all(libc::SIGINT);
        if !names.is_empty() {
            self.out.notice(
                None,
                format!(
                    "the other nodes have stopped: sent SIGINT to {}",
                    names.join(", ")
                ),
            );
        }
    }

    fn escalate(&mut self) {
        let Some(stage) = self.shutdown.as_ref().map(|s| s.stage) else {
            return;
        };
        let (sig, next_stage, next_at) = match stage {
            Stage::Int => (
                libc::SIGTERM,
                Stage::Term,
                Some(Instant::now() + self.sigkill_timeout),
            ),
            Stage::Term | Stage::Kill => (libc::SIGKILL, Stage::Kill, None),
        };
        let names = self.signal_all(sig);
        if !names.is_empty() {
            self.out.notice(
                None,
                format!(
                    "still running after {}: sent {} to {}",
                    signal_name(match stage {
                        Stage::Int => libc::SIGINT,
                        Stage::Term | Stage::Kill => libc::SIGTERM,
                    }),
                    signal_name(sig),
                    names.join(", ")
                ),
            );
        }
        if let Some(s) = self.shutdown.as_mut() {
            s.stage = next_stage;
            s.next_at = next_at;
        }
    }

    fn on_signal(&mut self, name: &'static str) {
        if self.shutdown.is_none() {
            self.out.notice(None, format!("received {name}"));
            self.begin_shutdown(Outcome::Signal(name));
        } else {
            self.out
                .notice(None, format!("received {name} again: escalating"));
            self.escalate();
        }
    }

    fn on_timer(&mut self) {
        let now = Instant::now();
        if let Some(at) = self.shutdown.as_ref().and_then(|s| s.next_at) {
            if at <= now {
                self.escalate();
            }
        }
        for i in 0..self.nodes.len() {
            if let Phase::Waiting { until } = self.nodes[i].phase {
                if until <= now {
                    if let Err(e) = self.spawn(i) {
                        let _ = self.exit_tx.send(Exited {
                            node: i,
                            exit: ExitInfo::SpawnError(e.to_string()),
                            at: now,
                        });
                        self.nodes[i].phase = Phase::Running {
                            pid: 0,
                            started: now,
                        };
                    }
                }
            }
        }
    }

    fn on_exit(&mut self, ev: Exited) {
        while self.pumps.try_join_next().is_some() {}
        let Exited { node: i, exit, at } = ev;
        let Phase::Running { started, .. } = self.nodes[i].phase else {
            return;
        };
        let ran = at.saturating_duration_since(started);
        let name = self.nodes[i].plan.name.clone();
        let n = &mut self.nodes[i];
        n.phase = Phase::Stopped;
        n.last_exit = Some(exit.clone());
        let ran_s = format!("{:.2} s", ran.as_secs_f64());

        if self.shutdown.is_some() {
            self.out
                .notice(Some(i), format!("node '{name}' {exit} (stopped)"));
            if !self.wave_running(false) {
                self.begin_last_wave();
            }
            return;
        }
        if n.starts == 1 && !exit.success() && ran < n.plan.startup_grace() {
            self.out.notice(
                Some(i),
                format!(
                    "node '{name}' failed at start-up: {exit} after {ran_s}; stopping the others"
                ),
            );
            self.begin_shutdown(Outcome::StartupFailure {
                node: name,
                exit,
                ran: ran.as_secs_f64(),
            });
            return;
        }
        if ran.as_secs_f64() >= n.plan.backoff.reset_after {
            n.backoff.reset();
            n.restarts = 0;
        }
        let wanted = match n.plan.restart {
            Restart::Never => false,
            Restart::OnFailure => !exit.success(),
            Restart::Always => true,
        };
        if wanted && n.restarts < n.plan.max_restarts {
            let delay = n.backoff.next_delay();
            n.restarts += 1;
            n.phase = Phase::Waiting {
                until: Instant::now() + delay,
            };
            let msg = format!(
                "node '{name}' {exit} after {ran_s}; restarting in {:.2} s (restart {} of at most {})",
                delay.as_secs_f64(),
                n.restarts,
                n.plan.max_restarts
            );
            self.out.notice(Some(i), msg);
            return;
        }
        let why = if wanted {
            format!("giving up after {} restarts", n.restarts)
        } else {
            format!("not restarted (restart: {})", n.plan.restart.as_str())
        };
        let required = n.plan.required;
        self.out.notice(
            Some(i),
            format!("node '{name}' {exit} after {ran_s}; {why}"),
        );
        if required {
            self.out
                .notice(None, format!("required node '{name}' stopped"));
            self.begin_shutdown(Outcome::RequiredStopped { node: name, exit });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_cap_and_resets() {
        let mut b = Backoff::new(Duration::from_millis(500), Duration::from_secs(10));
        let ms: Vec<u128> = (0..7).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(ms, [500, 1000, 2000, 4000, 8000, 10000, 10000]);
        b.reset();
        assert_eq!(b.next_delay(), Duration::from_millis(500));
    }

    #[test]
    fn exit_info_text() {
        assert_eq!(ExitInfo::Code(3).to_string(), "exited with status 3");
        assert_eq!(
            ExitInfo::Signal(9).to_string(),
            "was killed by signal 9 (SIGKILL)"
        );
        assert!(ExitInfo::Code(0).success());
        assert!(!ExitInfo::Signal(2).success());
    }
}
