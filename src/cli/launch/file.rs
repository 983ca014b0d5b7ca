//! The launch file: its serde schema, validation, and resolution into a runnable [`Plan`].
//!
//! See the [parent module](super) for the format.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// Errors reading, validating or resolving a launch file.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The launch file could not be read.
    #[error("cannot read launch file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The launch file is not valid YAML for the schema.
    #[error("invalid launch file {path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parse error (with line and column).
        source: yaml_serde::Error,
    },
    /// A field has a value outside its allowed range.
    #[error("invalid launch file {path}: {field} = {value}: {allowed}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field, e.g. `nodes[1].backoff.initial`.
        field: String,
        /// The offending value.
        value: String,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A system name was not found in any config dir.
    #[error("system '{name}' not found; looked for {tried}")]
    SystemNotFound {
        /// The system name.
        name: String,
        /// The paths tried, comma-separated.
        tried: String,
    },
    /// A node's executable was found neither next to `continuum` nor in `$PATH` (or at its path).
    #[error("node '{node}': executable '{executable}' not found ({searched})")]
    ExecutableNotFound {
        /// The node name.
        node: String,
        /// The executable as written (after substitution).
        executable: String,
        /// Where it was looked for.
        searched: String,
    },
}

/// When a node is restarted after it exits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// Never restart.
    Never,
    /// Restart when it exits with a non-zero status or is killed by a signal (the default).
    #[default]
    OnFailure,
    /// Restart whenever it exits, even with status 0.
    Always,
}

impl Restart {
    /// The spelling used in launch files.
    pub fn as_str(self) -> &'static str {
        match self {
            Restart::Never => "never",
            Restart::OnFailure => "on-failure",
            Restart::Always => "always",
        }
    }
}

/// Restart back-off of a node, seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BackoffSpec {
    /// First restart delay, s (default 0.5).
    pub initial: f64,
    /// Cap on the delay, s (default 10); the delay doubles after each restart up to this.
    pub max: f64,
    /// A run at least this long, s, resets the delay and the restart count (default 30).
    pub reset_after: f64,
}

impl Default for BackoffSpec {
    fn default() -> Self {
        Self {
            initial: 0.5,
            max: 10.0,
            reset_after: 30.0,
        }
    }
}

fn default_max_restarts() -> u32 {
    10
}

fn default_startup_grace() -> f64 {
    2.0
}

fn default_sigterm_timeout() -> f64 {
    5.0
}

fn default_sigkill_timeout() -> f64 {
    2.0
}

/// One node of a launch file, as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// Node name: `[A-Za-z0-9_]+`; the output prefix `[name] ` and the log file `<name>.log`.
    pub name: String,
    /// Program to run; see the module docs for the lookup.
    pub executable: String,
    /// Arguments (placeholders substituted).
    #[serde(default)]
    pub args: Vec<String>,
    /// Extra environment variables (scalars; placeholders substituted), on top of `continuum`'s environment.
    #[serde(default)]
    pub env: BTreeMap<String, yaml_serde::Value>,
    /// Working directory, relative to the config dir (default: `continuum`'s working directory).
    #[serde(default)]
    pub cwd: Option<String>,
    /// Restart policy.
    #[serde(default)]
    pub restart: Restart,
    /// Restarts allowed since the last stable run (one of at least `backoff.reset_after`) before giving up.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// Restart back-off.
    #[serde(default)]
    pub backoff: BackoffSpec,
    /// A first run that fails within this many seconds is a start-up failure: the launch stops.
    #[serde(default = "default_startup_grace")]
    pub startup_grace: f64,
    /// If true, when this node stops for good (not restarted) the whole launch shuts down.
    #[serde(default)]
    pub required: bool,
    /// Seconds to wait after the launch starts before this node's first start (default 0).
    #[serde(default)]
    pub start_delay: f64,
    /// If true, at shutdown this node gets its SIGINT only once every other node has exited (a recorder that
    /// must see everything the others publish until they stop, then close its bag).
    #[serde(default)]
    pub stop_after_others: bool,
}

/// A container of a launch file, as written: several of its nodes run in one process (`continuum_container`),
/// one DDS participant, each still its own ROS node with its own loop thread. The container is supervised as
/// one process (restart policy, back-off, grace: its own keys below); a crash restarts all of its nodes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContainerSpec {
    /// Process name: `[A-Za-z0-9_]+`, unique among nodes and containers (output prefix, log file).
    pub name: String,
    /// Names of nodes of `nodes:` it hosts (their executables must be ours: see `bus::nodes::EXECUTABLES`);
    /// their `args` and `env` are used, their supervision keys are not.
    pub nodes: Vec<String>,
    /// Program to run (default `continuum_container`, found as node executables are).
    #[serde(default = "default_container_exe")]
    pub executable: String,
    /// Extra environment for the container process.
    #[serde(default)]
    pub env: BTreeMap<String, yaml_serde::Value>,
    /// Restart policy.
    #[serde(default)]
    pub restart: Restart,
    /// Restarts allowed since the last stable run.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// Restart back-off.
    #[serde(default)]
    pub backoff: BackoffSpec,
    /// A first run that fails within this many seconds is a start-up failure.
    #[serde(default = "default_startup_grace")]
    pub startup_grace: f64,
    /// If true, when the container stops for good the whole launch shuts down.
    #[serde(default)]
    pub required: bool,
    /// Seconds to wait after the launch starts before its first start.
    #[serde(default)]
    pub start_delay: f64,
}

fn default_container_exe() -> String {
    "continuum_container".into()
}

/// A launch file, as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// Seconds between SIGINT and SIGTERM at shutdown (default 5).
    #[serde(default = "default_sigterm_timeout")]
    pub sigterm_timeout: f64,
    /// Seconds between SIGTERM and SIGKILL at shutdown (default 2).
    #[serde(default = "default_sigkill_timeout")]
    pub sigkill_timeout: f64,
    /// The nodes, started in this order.
    pub nodes: Vec<NodeSpec>,
    /// Containers grouping some of the nodes into one process each (started where their first node was).
    #[serde(default)]
    pub containers: Vec<ContainerSpec>,
}

/// A node ready to run: everything substituted and resolved.
#[derive(Debug, Clone, Serialize)]
pub struct NodePlan {
    /// Node name.
    pub name: String,
    /// The executable as written (after substitution).
    pub executable: String,
    /// The resolved absolute path, or `None` if not found.
    pub program: Option<PathBuf>,
    /// Arguments.
    pub args: Vec<String>,
    /// Extra environment.
    pub env: BTreeMap<String, String>,
    /// Working directory, if set.
    pub cwd: Option<PathBuf>,
    /// Restart policy.
    pub restart: Restart,
    /// Restarts allowed since the last stable run.
    pub max_restarts: u32,
    /// Back-off, s.
    pub backoff: BackoffSpec,
    /// Start-up grace, s.
    pub startup_grace: f64,
    /// Whether the launch stops when this node stops for good.
    pub required: bool,
    /// Delay before the first start, s.
    pub start_delay: f64,
    /// Stopped in a second wave, after every other node has exited.
    pub stop_after_others: bool,
    /// A container: the launch-file names of the nodes it hosts (empty for a plain node).
    pub hosts: Vec<String>,
}

impl NodePlan {
    /// Start-up grace as a duration.
    pub fn startup_grace(&self) -> Duration {
        Duration::from_secs_f64(self.startup_grace)
    }
}

/// A resolved launch: what `continuum launch` runs (or prints with `--dry-run`).
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// The launch file.
    pub launch_file: PathBuf,
    /// The config dir (`{config}`).
    pub config_dir: PathBuf,
    /// Seconds between SIGINT and SIGTERM at shutdown.
    pub sigterm_timeout: f64,
    /// Seconds between SIGTERM and SIGKILL at shutdown.
    pub sigkill_timeout: f64,
    /// The processes (nodes and containers), in start order.
    pub nodes: Vec<NodePlan>,
}

impl Plan {
    /// The launch-file names of every ROS node of the plan: plain nodes and the nodes hosted by containers.
    pub fn node_names(&self) -> Vec<&str> {
        self.nodes
            .iter()
            .flat_map(|n| {
                if n.hosts.is_empty() {
                    vec![n.name.as_str()]
                } else {
                    n.hosts.iter().map(String::as_str).collect()
                }
            })
            .collect()
    }

    /// The first node whose executable was not found, as an error.
    pub fn check_executables(&self, exe_dir: Option<&Path>) -> Result<(), LaunchError> {
        match self.nodes.iter().find(|n| n.program.is_none()) {
            None => Ok(()),
            Some(n) => Err(LaunchError::ExecutableNotFound {
                node: n.name.clone(),
                executable: n.executable.clone(),
                searched: searched_description(&n.executable, &self.config_dir, exe_dir),
            }),
        }
    }
}

/// Where a launch file was found, and its config dir.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Located {
    /// The launch file.
    pub file: PathBuf,
    /// The config dir.
    pub config_dir: PathBuf,
}

/// Whether `arg` of `continuum launch` is a path (contains `/` or ends in `.yaml`/`.yml`) rather than a name.
pub fn is_path(arg: &str) -> bool {
    arg.contains('/') || arg.ends_with(".yaml") || arg.ends_with(".yml")
}

/// The config dirs searched for a system name, in order (see the module docs).
pub fn config_search_dirs(
    config_dir: Option<&Path>,
    env_dir: Option<&str>,
    exe_dir: Option<&Path>,
) -> Vec<PathBuf> {
    if let Some(d) = config_dir {
        return vec![d.to_path_buf()];
    }
    let mut dirs = Vec::new();
    if let Some(d) = env_dir.filter(|d| !d.is_empty()) {
        dirs.push(PathBuf::from(d));
    }
    dirs.push(PathBuf::from("config"));
    if let Some(e) = exe_dir {
        dirs.push(e.join("..").join("..").join("config"));
    }
    dirs
}

/// Find the launch file for `arg` (a system name or a path) and its config dir.
///
/// For a path, the config dir is `config_dir` if given, else the file's directory, or that directory's parent
/// if the directory is called `launch` (so `config/launch/x.yaml` has config dir `config/`).
pub fn locate(
    arg: &str,
    search: &[PathBuf],
    config_dir: Option<&Path>,
) -> Result<Located, LaunchError> {
    if is_path(arg) {
        let file = absolute(Path::new(arg));
        let config_dir = match config_dir {
            Some(d) => absolute(d),
            None => {
                let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
                match (dir.file_name(), dir.parent()) {
                    (Some(n), Some(p)) if n == "launch" => p.to_path_buf(),
                    _ => dir,
                }
            }
        };
        return Ok(Located { file, config_dir });
    }
    let mut tried = Vec::new();
    for dir in search {
        let file = dir.join("launch").join(format!("{arg}.yaml"));
        if file.is_file() {
            return Ok(Located {
                file: absolute(&file),
                config_dir: absolute(dir),
            });
        }
        tried.push(file.display().to_string());
    }
    Err(LaunchError::SystemNotFound {
        name: arg.to_string(),
        tried: tried.join(", "),
    })
}

/// Absolute, lexically normalised (`.`/`..` removed where possible) version of `p`; no symlinks resolved.
fn absolute(p: &Path) -> PathBuf {
    let joined = if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(p)
    };
    let mut out = PathBuf::new();
    for c in joined.components() {
        match c {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir => {
                if !out.pop() {
                    out.push(c);
                }
            }
            _ => out.push(c),
        }
    }
    out
}

/// Parse a launch file's text and check every value (fields are named in the error).
pub fn parse(text: &str, path: &Path) -> Result<LaunchFile, LaunchError> {
    let file: LaunchFile = yaml_serde::from_str(text).map_err(|source| LaunchError::Parse {
        path: path.to_path_buf(),
        source,
    })?;
    validate(&file, path)?;
    Ok(file)
}

fn validate(file: &LaunchFile, path: &Path) -> Result<(), LaunchError> {
    let invalid = |field: String, value: String, allowed: &'static str| LaunchError::Invalid {
        path: path.to_path_buf(),
        field,
        value,
        allowed,
    };
    let positive = |field: String, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(invalid(
                field,
                v.to_string(),
                "must be a finite number of seconds > 0",
            ))
        }
    };
    let non_negative = |field: String, v: f64| {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(invalid(
                field,
                v.to_string(),
                "must be a finite number of seconds >= 0",
            ))
        }
    };
    positive("sigterm_timeout".into(), file.sigterm_timeout)?;
    positive("sigkill_timeout".into(), file.sigkill_timeout)?;
    if file.nodes.is_empty() {
        return Err(invalid(
            "nodes".into(),
            "[]".into(),
            "must list at least one node",
        ));
    }
    for (i, n) in file.nodes.iter().enumerate() {
        let f = |name: &str| format!("nodes[{i}].{name}");
        if n.name.is_empty()
            || !n
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            return Err(invalid(
                f("name"),
                format!("{:?}", n.name),
                "must be non-empty [A-Za-z0-9_]",
            ));
        }
        if file.nodes[..i].iter().any(|m| m.name == n.name) {
            return Err(invalid(
                f("name"),
                n.name.clone(),
                "must be unique in the file",
            ));
        }
        if n.executable.is_empty() {
            return Err(invalid(f("executable"), "\"\"".into(), "must be non-empty"));
        }
        for (k, v) in &n.env {
            if scalar_string(v).is_none() {
                return Err(invalid(
                    f(&format!("env.{k}")),
                    format!("{v:?}"),
                    "must be a string, number or bool",
                ));
            }
            if k.is_empty() || k.contains('=') || k.contains('\0') {
                return Err(invalid(
                    f("env"),
                    format!("{k:?}"),
                    "variable names must be non-empty without '='",
                ));
            }
        }
        positive(f("backoff.initial"), n.backoff.initial)?;
        positive(f("backoff.max"), n.backoff.max)?;
        if n.backoff.max < n.backoff.initial {
            return Err(invalid(
                f("backoff.max"),
                n.backoff.max.to_string(),
                "must be >= backoff.initial",
            ));
        }
        non_negative(f("backoff.reset_after"), n.backoff.reset_after)?;
        non_negative(f("startup_grace"), n.startup_grace)?;
        non_negative(f("start_delay"), n.start_delay)?;
    }
    for (i, c) in file.containers.iter().enumerate() {
        let f = |name: &str| format!("containers[{i}].{name}");
        if c.name.is_empty()
            || !c
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
        {
            return Err(invalid(
                f("name"),
                format!("{:?}", c.name),
                "must be non-empty [A-Za-z0-9_]",
            ));
        }
        if file.nodes.iter().any(|n| n.name == c.name)
            || file.containers[..i].iter().any(|d| d.name == c.name)
        {
            return Err(invalid(
                f("name"),
                c.name.clone(),
                "must be unique among nodes and containers",
            ));
        }
        if c.nodes.is_empty() {
            return Err(invalid(
                f("nodes"),
                "[]".into(),
                "must list at least one node",
            ));
        }
        for (j, m) in c.nodes.iter().enumerate() {
            let Some(n) = file.nodes.iter().find(|n| &n.name == m) else {
                return Err(invalid(
                    format!("containers[{i}].nodes[{j}]"),
                    m.clone(),
                    "must name a node of `nodes:`",
                ));
            };
            if !crate::bus::nodes::EXECUTABLES.contains(&n.executable.as_str()) {
                return Err(invalid(
                    format!("containers[{i}].nodes[{j}]"),
                    format!("{m} (executable {})", n.executable),
                    "must run one of our node executables (fake_hardware, shoulder_controller, \
                     boundary_damper, backbone_setpoints, continuum_torques, spatial_setpoints, \
                     spatial_torques)",
                ));
            }
            if file.containers[..i].iter().any(|d| d.nodes.contains(m)) || c.nodes[..j].contains(m)
            {
                return Err(invalid(
                    format!("containers[{i}].nodes[{j}]"),
                    m.clone(),
                    "must be in one container only",
                ));
            }
        }
        positive(f("backoff.initial"), c.backoff.initial)?;
        positive(f("backoff.max"), c.backoff.max)?;
        non_negative(f("backoff.reset_after"), c.backoff.reset_after)?;
        non_negative(f("startup_grace"), c.startup_grace)?;
        non_negative(f("start_delay"), c.start_delay)?;
    }
    Ok(())
}

fn scalar_string(v: &yaml_serde::Value) -> Option<String> {
    match v {
        yaml_serde::Value::String(s) => Some(s.clone()),
        yaml_serde::Value::Number(n) => Some(n.to_string()),
        yaml_serde::Value::Bool(b) => Some(b.to_string()),
        _ => None,
    }
}

/// Substitute the placeholders `{config}`, `{name}` and `{exe_dir}` in `s`.
///
/// A placeholder directly after `$` is left alone, so shell scripts may use `${name}`.
pub fn substitute(s: &str, vars: &[(&str, &str)]) -> String {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    'outer: while let Some(pos) = rest.find('{') {
        let (before, at) = rest.split_at(pos);
        out.push_str(before);
        if !out.ends_with('$') {
            for (key, value) in vars {
                if let Some(after) = at.strip_prefix('{').and_then(|a| a.strip_prefix(key)) {
                    if let Some(after) = after.strip_prefix('}') {
                        out.push_str(value);
                        rest = after;
                        continue 'outer;
                    }
                }
            }
        }
        out.push('{');
        rest = &at[1..];
    }
    out.push_str(rest);
    out
}

fn is_executable_file(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p)
        .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        .unwrap_or(false)
}

/// Resolve an executable: a path with `/` is taken as is (relative to the config dir); a bare name is looked
/// up next to the `continuum` binary (`exe_dir`) first, then in `$PATH`.
pub fn resolve_executable(exe: &str, config_dir: &Path, exe_dir: Option<&Path>) -> Option<PathBuf> {
    if exe.contains('/') {
        let p = config_dir.join(exe);
        return is_executable_file(&p).then(|| absolute(&p));
    }
    let path_var = std::env::var_os("PATH").unwrap_or_default();
    exe_dir
        .into_iter()
        .map(Path::to_path_buf)
        .chain(std::env::split_paths(&path_var))
        .map(|d| d.join(exe))
        .find(|p| is_executable_file(p))
        .map(|p| absolute(&p))
}

fn searched_description(exe: &str, config_dir: &Path, exe_dir: Option<&Path>) -> String {
    if exe.contains('/') {
        format!("looked at {}", config_dir.join(exe).display())
    } else {
        match exe_dir {
            Some(d) => format!("looked in {} and $PATH", d.display()),
            None => "looked in $PATH".to_string(),
        }
    }
}

/// Substitute placeholders and resolve executables: the [`Plan`] for a located, parsed launch file.
pub fn plan(located: &Located, file: &LaunchFile, exe_dir: Option<&Path>) -> Plan {
    let config = located.config_dir.to_string_lossy().into_owned();
    let exe_dir_s = exe_dir
        .map(|d| d.to_string_lossy().into_owned())
        .unwrap_or_default();
    let nodes = file
        .nodes
        .iter()
        .map(|n| {
            let vars = [
                ("config", config.as_str()),
                ("name", n.name.as_str()),
                ("exe_dir", exe_dir_s.as_str()),
            ];
            let sub = |s: &str| substitute(s, &vars);
            let executable = sub(&n.executable);
            NodePlan {
                name: n.name.clone(),
                program: resolve_executable(&executable, &located.config_dir, exe_dir),
                executable,
                args: n.args.iter().map(|a| sub(a)).collect(),
                env: n
                    .env
                    .iter()
                    .map(|(k, v)| (k.clone(), sub(&scalar_string(v).unwrap_or_default())))
                    .collect(),
                cwd: n
                    .cwd
                    .as_deref()
                    .map(|c| absolute(&located.config_dir.join(sub(c)))),
                restart: n.restart,
                max_restarts: n.max_restarts,
                backoff: n.backoff,
                startup_grace: n.startup_grace,
                required: n.required,
                start_delay: n.start_delay,
                stop_after_others: n.stop_after_others,
                hosts: vec![],
            }
        })
        .collect::<Vec<NodePlan>>();
    // a container takes the place of its first node; its nodes' executables and args become its arguments
    let mut nodes = nodes;
    for c in &file.containers {
        let vars = [
            ("config", config.as_str()),
            ("name", c.name.as_str()),
            ("exe_dir", exe_dir_s.as_str()),
        ];
        let executable = substitute(&c.executable, &vars);
        let mut args = Vec::new();
        let mut env = BTreeMap::new();
        for m in &c.nodes {
            if let Some(n) = nodes.iter().find(|n| &n.name == m) {
                args.push("--node".to_string());
                args.push(n.executable.clone());
                args.extend(n.args.iter().cloned());
                env.extend(n.env.clone());
            }
        }
        env.extend(c.env.iter().map(|(k, v)| {
            (
                k.clone(),
                substitute(&scalar_string(v).unwrap_or_default(), &vars),
            )
        }));
        let at = nodes
            .iter()
            .position(|n| c.nodes.contains(&n.name))
            .unwrap_or(nodes.len());
        let plan = NodePlan {
            name: c.name.clone(),
            program: resolve_executable(&executable, &located.config_dir, exe_dir),
            executable,
            args,
            env,
            cwd: None,
            restart: c.restart,
            max_restarts: c.max_restarts,
            backoff: c.backoff,
            startup_grace: c.startup_grace,
            required: c.required,
            start_delay: c.start_delay,
            stop_after_others: false,
            hosts: c.nodes.clone(),
        };
        nodes.insert(at, plan);
        nodes.retain(|n| !c.nodes.contains(&n.name));
    }
    Plan {
        launch_file: located.file.clone(),
        config_dir: located.config_dir.clone(),
        sigterm_timeout: file.sigterm_timeout,
        sigkill_timeout: file.sigkill_timeout,
        nodes,
    }
}

/// Quote `s` for a POSIX shell if needed (for printing command lines).
pub fn shell_quote(s: &str) -> String {
    let safe = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./:=,@%+".contains(c));
    if safe {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn substitute_known_placeholders_only() {
        let vars = [("config", "/c"), ("name", "n")];
        assert_eq!(substitute("{config}/x.yaml", &vars), "/c/x.yaml");
        assert_eq!(substitute("__node:={name}", &vars), "__node:=n");
        assert_eq!(substitute("{other} {} {", &vars), "{other} {} {");
        assert_eq!(substitute("echo ${name} $x", &vars), "echo ${name} $x");
        assert_eq!(substitute("{config}{name}", &vars), "/cn");
    }

    #[test]
    fn shell_quote_quotes_specials() {
        assert_eq!(shell_quote("abc/d.yaml"), "abc/d.yaml");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote(""), "''");
    }

    #[test]
    fn path_in_launch_dir_has_parent_as_config_dir() {
        let l = locate("/x/config/launch/s.yaml", &[], None).unwrap();
        assert_eq!(l.config_dir, PathBuf::from("/x/config"));
        let l = locate("/x/other/s.yaml", &[], None).unwrap();
        assert_eq!(l.config_dir, PathBuf::from("/x/other"));
    }

    #[test]
    fn validation_names_the_field() {
        let text = "nodes:\n  - name: a\n    executable: sh\n    backoff: {initial: -1}\n";
        let e = parse(text, Path::new("f.yaml")).unwrap_err().to_string();
        assert!(e.contains("nodes[0].backoff.initial = -1"), "{e}");
        let e = parse(
            "nodes:\n  - {name: a, executable: sh, restrat: never}\n",
            Path::new("f.yaml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("restrat"), "{e}");
    }
}
