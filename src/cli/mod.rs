//! The `continuum` command-line tool: launch supervisor and offline subcommands.
pub mod backbone;
pub mod launch;
pub mod rod;
pub mod shoulder;
pub mod torques;

use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

/// Exit code for a bad command-line argument (same as clap's usage errors).
pub const EXIT_USAGE: u8 = 2;
/// Exit code for a failure at run time (a node failed, a launch file is invalid, ...).
pub const EXIT_FAILURE: u8 = 1;

/// `continuum`: start and supervise a continuum-robot system, or query its models offline.
#[derive(Debug, Parser)]
#[command(name = "continuum", version, about, long_about = None)]
pub struct Cli {
    /// Print results as JSON instead of human-readable text.
    #[arg(long, global = true)]
    pub json: bool,

    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands of `continuum`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Start a system's nodes as child processes and supervise them (restart, log, shut down).
    Launch(LaunchArgs),
    /// Offline shoulder model: inverse/forward kinematics, Jacobian, leg forces.
    #[command(subcommand)]
    Shoulder(shoulder::ShoulderCommand),
    /// Offline backbone curves: shape (points, module frames, truss legs) and inverse kinematics.
    #[command(subcommand)]
    Backbone(backbone::BackboneCommand),
    /// Offline tunnel slithering (paper 001 §4): the backbone for a given exterior length.
    #[command(subcommand)]
    Tunnel(backbone::TunnelCommand),
    /// Offline planar continuum backbone (paper 003): closed-loop rod simulation under the boundary damper.
    #[command(subcommand)]
    Rod(rod::RodCommand),
    /// Offline continuum dynamics (paper 000 §3-4): cut wrenches and truss member forces of a backbone setpoint.
    Torques(torques::TorquesArgs),
    /// Record topics to a rosbag2 bag (MCAP): the `recorder` node, in this process.
    /// `continuum record --output DIR [--topics t1,t2,...] [--queue N] [--drain S] [--ros-args ...]`
    #[command(disable_help_flag = true)]
    Record {
        /// The recorder's arguments (see `continuum_control::bus::record::recorder`).
        #[arg(
            trailing_var_arg = true,
            allow_hyphen_values = true,
            value_name = "ARGS"
        )]
        args: Vec<String>,
    },
    /// Live Foxglove view: a Foxglove WebSocket server (default ws://127.0.0.1:8765) forwarding our topics as
    /// raw CDR; the `foxglove_bridge` node, in this process.
    /// `continuum foxglove [--listen [ADDR:]PORT] [--topics t1,t2,...] [--backlog N] [--ros-args ...]`
    #[command(disable_help_flag = true)]
    Foxglove {
        /// The bridge's arguments (see `continuum_control::bus::foxglove`).
        #[arg(
            trailing_var_arg = true,
            allow_hyphen_values = true,
            value_name = "ARGS"
        )]
        args: Vec<String>,
    },
}

/// Arguments of `continuum launch`.
#[derive(Debug, Clone, Args)]
#[command(after_help = "Examples:\n  \
    continuum launch shoulder                       # config/launch/shoulder.yaml\n  \
    continuum launch shoulder --dry-run             # print the resolved command lines\n  \
    continuum launch my/system.yaml --log-dir logs  # also write logs/<node>.log\n  \
    continuum launch all --record bags/run1         # every system, recorded to a rosbag2 bag\n  \
    continuum launch all --foxglove                 # and a live view: Foxglove at ws://localhost:8765\n\n\
    Ctrl-C (SIGINT), SIGTERM or SIGHUP: one SIGINT to every node, SIGTERM after sigterm_timeout, SIGKILL after \
    sigkill_timeout; a second signal skips ahead. Exit: 0 clean, 1 a node failed, 2 bad argument.\n\
    Launch file format: see config/launch/shoulder.yaml or `cargo doc` (continuum_control::cli::launch).")]
pub struct LaunchArgs {
    /// A system name (resolved to `<config>/launch/<SYSTEM>.yaml`) or a path to a launch `.yaml` file.
    ///
    /// Config dirs searched for a system name, in order: `--config-dir`, else `$CONTINUUM_CONFIG_DIR`,
    /// `./config`, and `<dir of the continuum executable>/../../config` (the repository's `config/` for
    /// `target/{debug,release}/continuum`).
    #[arg(value_name = "SYSTEM|FILE")]
    pub system: String,

    /// Also append each node's output to `DIR/<node>.log` (created if missing).
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,

    /// Print the resolved command lines (executables, `{config}` substituted) and exit.
    #[arg(long)]
    pub dry_run: bool,

    /// Use DIR as the config dir (`{config}`, and the only place a system name is looked up).
    #[arg(long, value_name = "DIR")]
    pub config_dir: Option<PathBuf>,

    /// Also record to the rosbag2 bag DIR: starts `recorder --output DIR` first (the other nodes 1 s later)
    /// and stops it last, after every other node has exited, so the bag holds everything and is closed.
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,

    /// With `--record`: the topics to record, comma-separated (default: the recorder's, all of ours).
    #[arg(long, value_name = "A,B,...", requires = "record")]
    pub record_topics: Option<String>,

    /// With `--record`: the recorder executable (bare name looked up like a node's; default `recorder`).
    #[arg(
        long,
        value_name = "EXE",
        default_value = "recorder",
        requires = "record"
    )]
    pub recorder: String,

    /// Also serve a live Foxglove view: adds the `foxglove_bridge` node, a Foxglove WebSocket server on
    /// `[ADDR:]PORT` (default 127.0.0.1:8765, localhost only; `0.0.0.0:PORT` for every interface, port 0 for any
    /// free one). Costs nothing until a client subscribes to a channel.
    #[arg(
        long,
        value_name = "[ADDR:]PORT",
        num_args = 0..=1,
        require_equals = false,
        default_missing_value = "127.0.0.1:8765"
    )]
    pub foxglove: Option<String>,

    /// No live status lines (by default one line per system is shown: loop rate, tracking error, mode).
    #[arg(long)]
    pub no_status: bool,

    /// Seconds between status reports (default: 0.5 on a terminal, redrawn in place; 5 otherwise, as lines).
    #[arg(long, value_name = "SECS")]
    pub status_interval: Option<f64>,

    /// Lifecycle of our nodes: `auto` = they come up active (`autostart`); `manual` = unconfigured (safe
    /// command, brakes on), moved by `ros2 lifecycle set` or your lifecycle manager; `ordered` = the launcher
    /// configures them, activates the hardware, then the controllers, then the setpoint sources (and brings a
    /// restarted node back up), and on Ctrl-C deactivates and shuts them down in reverse before stopping them.
    #[arg(long, value_enum, default_value = "auto")]
    pub lifecycle: launch::lifecycle::LifecycleMode,
}

/// A bad command-line argument found after parsing (e.g. a value of the wrong length).
///
/// Returned (inside `anyhow::Error`) by a subcommand's `run`; [`main_with_args`] prints it and exits with
/// [`EXIT_USAGE`] (2), like clap's own usage errors.
#[derive(Debug, thiserror::Error)]
#[error("invalid value for {arg}: {message}")]
pub struct UsageError {
    /// The argument, as the user typed it, e.g. `--angles` or `<SYSTEM|FILE>`.
    pub arg: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl UsageError {
    /// A usage error for argument `arg`.
    pub fn new(arg: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            arg: arg.into(),
            message: message.into(),
        }
    }
}

/// Parse `args` (including the program name) and run the command; the whole `continuum` binary.
///
/// Exit codes: 0 success (including a signal-initiated shutdown of `launch`), 1 run-time failure,
/// 2 bad argument.
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let code = e.exit_code();
            let _ = e.print();
            return ExitCode::from(u8::try_from(code).unwrap_or(EXIT_FAILURE));
        }
    };
    match run(&cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("continuum: error: {e:#}");
            if e.downcast_ref::<UsageError>().is_some() {
                ExitCode::from(EXIT_USAGE)
            } else {
                ExitCode::from(EXIT_FAILURE)
            }
        }
    }
}

/// Run a parsed command line; returns the process exit code.
pub fn run(cli: &Cli) -> anyhow::Result<ExitCode> {
    match &cli.command {
        Command::Launch(args) => launch::run(args, cli.json),
        Command::Shoulder(cmd) => shoulder::run(cmd, cli.json).map(|()| ExitCode::SUCCESS),
        Command::Backbone(cmd) => backbone::run(cmd, cli.json).map(|()| ExitCode::SUCCESS),
        Command::Tunnel(cmd) => backbone::run_tunnel(cmd, cli.json).map(|()| ExitCode::SUCCESS),
        Command::Rod(cmd) => rod::run(cmd, cli.json).map(|()| ExitCode::SUCCESS),
        Command::Torques(args) => torques::run(args, cli.json).map(|()| ExitCode::SUCCESS),
        Command::Record { args } => {
            crate::bus::record::run(args.clone()).map(|()| ExitCode::SUCCESS)
        }
        Command::Foxglove { args } => {
            crate::bus::foxglove::run(args.clone()).map(|()| ExitCode::SUCCESS)
        }
    }
}
