//! The `--ros-args` subset every node accepts, parsed the way `rcl` does.
//!
//! ```text
//! node [user args] --ros-args -r __node:=ctrl -r __ns:=/robot -r cmd:=/robot/cmd -p kp:=100.0
//!      --params-file config/shoulder.yaml --log-level debug -- [more user args]
//! ```
//! Supported inside `--ros-args ... [--]` (which may appear several times): `-r`/`--remap from:=to` (with the
//! special `__node:=`/`__name:=` and `__ns:=`), `-p`/`--param name:=value` (value read as YAML, see
//! [`ParamValue::parse_ros`]), `--params-file FILE`, `--log-level LEVEL` (or `logger:=LEVEL`). The logging and
//! security flags `ros2 launch` may pass (`--enable-rosout-logs`, `--disable-stdout-logs`, `--log-config-file F`,
//! `-e`/`--enclave E`, ...) are accepted and ignored. Anything else inside `--ros-args` is an error naming it.

use std::path::PathBuf;

use crate::config::ParamValue;

impl ParamValue {
    /// Parses a command-line value the way ROS does (`-p name:=value`): the text is read as YAML, so `1` is an
    /// integer, `1.0` a double, `true` a bool, `[1.0, 2.0]` a double array, `[1, 2]` an integer array, and anything
    /// else (including text YAML would read as a map or null) is a string.
    pub fn parse_ros(text: &str) -> ParamValue {
        match yaml_serde::from_str::<yaml_serde::Value>(text) {
            Ok(v) => ParamValue::from_yaml(&v).unwrap_or_else(|| ParamValue::Str(text.to_string())),
            Err(_) => ParamValue::Str(text.to_string()),
        }
    }
}

/// A parsed command line: the ROS arguments and the user arguments around them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-r __node:=NAME` (or `__name:=`).
    pub node_name: Option<String>,
    /// `-r __ns:=/NS`, normalised without a trailing `/` (except the root `/`).
    pub namespace: Option<String>,
    /// Topic/service remaps `from:=to`, in command-line order (the first matching rule applies).
    pub remaps: Vec<(String, String)>,
    /// `-p name:=value` overrides, in order (later ones win).
    pub params: Vec<(String, ParamValue)>,
    /// `--params-file FILE`s, in order (later ones win).
    pub params_files: Vec<PathBuf>,
    /// `--log-level LEVEL` (the last one), lower-case, or `logger:=level` as given.
    pub log_level: Option<String>,
    /// Everything outside `--ros-args ... --`, in order.
    pub user_args: Vec<String>,
}

/// A bad command line; each variant names the offending argument.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RosArgsError {
    /// A flag that needs a value came last.
    #[error("`{flag}` needs a value")]
    MissingValue {
        /// The flag.
        flag: String,
    },
    /// A flag inside `--ros-args` this parser does not know.
    #[error("unknown ROS argument `{arg}` (supported: -r/--remap, -p/--param, --params-file, --log-level)")]
    UnknownFlag {
        /// The argument.
        arg: String,
    },
    /// A remap or parameter without `:=`, or with an empty side.
    #[error("`{flag} {arg}` is not of the form name:=value")]
    BadAssignment {
        /// The flag (`-r` or `-p`).
        flag: String,
        /// The argument.
        arg: String,
    },
    /// A node-specific remap (`node:from:=to`), which is not supported.
    #[error("node-specific remap `{arg}` is not supported; use a plain `from:=to`")]
    NodeSpecificRemap {
        /// The argument.
        arg: String,
    },
    /// An invalid node name.
    #[error("invalid node name `{name}`: {reason}")]
    InvalidNodeName {
        /// The name.
        name: String,
        /// The rule it breaks.
        reason: &'static str,
    },
    /// An invalid namespace.
    #[error("invalid namespace `{namespace}`: {reason}")]
    InvalidNamespace {
        /// The namespace.
        namespace: String,
        /// The rule it breaks.
        reason: &'static str,
    },
    /// An invalid topic name (in a remap or given to [`RosArgs::resolve_topic`]).
    #[error("invalid topic name `{name}`: {reason}")]
    InvalidTopic {
        /// The name.
        name: String,
        /// The rule it breaks.
        reason: &'static str,
    },
    /// An invalid log level.
    #[error("invalid log level `{level}` (expected debug, info, warn, error or fatal)")]
    InvalidLogLevel {
        /// The level.
        level: String,
    },
}

/// Flags `ros2 launch` / rcl may pass that we accept and ignore; `true` if they take a value.
const IGNORED_FLAGS: &[(&str, bool)] = &[
    ("--enable-rosout-logs", false),
    ("--disable-rosout-logs", false),
    ("--enable-stdout-logs", false),
    ("--disable-stdout-logs", false),
    ("--enable-external-lib-logs", false),
    ("--disable-external-lib-logs", false),
    ("--log-config-file", true),
    ("--log-file-name", true),
    ("-e", true),
    ("--enclave", true),
];

const LOG_LEVELS: &[&str] = &["debug", "info", "warn", "error", "fatal", "unset"];

/// Parses the command line (without `argv[0]`).
pub fn parse<I: IntoIterator<Item = String>>(args: I) -> Result<RosArgs, RosArgsError> {
    let mut out = RosArgs::default();
    let mut it = args.into_iter();
    let mut in_ros = false;
    while let Some(arg) = it.next() {
        if !in_ros {
            if arg == "--ros-args" {
                in_ros = true;
            } else {
                out.user_args.push(arg);
            }
            continue;
        }
        let mut value = |flag: &str| {
            it.next().ok_or_else(|| RosArgsError::MissingValue {
                flag: flag.to_string(),
            })
        };
        match arg.as_str() {
            "--" => in_ros = false,
            "--ros-args" => {}
            "-r" | "--remap" => {
                let v = value(&arg)?;
                let (from, to) = split_assign(&arg, &v)?;
                match from {
                    "__node" | "__name" => {
                        validate_node_name(to)?;
                        out.node_name = Some(to.to_string());
                    }
                    "__ns" => out.namespace = Some(normalize_namespace(to)?),
                    _ if from.contains(':') => {
                        return Err(RosArgsError::NodeSpecificRemap { arg: v })
                    }
                    _ => {
                        validate_topic(from)?;
                        validate_topic(to)?;
                        out.remaps.push((from.to_string(), to.to_string()));
                    }
                }
            }
            "-p" | "--param" => {
                let v = value(&arg)?;
                let (name, text) =
                    v.split_once(":=")
                        .ok_or_else(|| RosArgsError::BadAssignment {
                            flag: arg.clone(),
                            arg: v.clone(),
                        })?;
                if name.is_empty() || name.contains(':') {
                    return Err(RosArgsError::BadAssignment {
                        flag: arg.clone(),
                        arg: v.clone(),
                    });
                }
                out.params
                    .push((name.to_string(), ParamValue::parse_ros(text)));
            }
            "--params-file" => out.params_files.push(PathBuf::from(value(&arg)?)),
            "--log-level" => {
                let v = value(&arg)?;
                let level = v
                    .rsplit_once(":=")
                    .map(|(_, l)| l)
                    .unwrap_or(&v)
                    .to_ascii_lowercase();
                if !LOG_LEVELS.contains(&level.as_str()) {
                    return Err(RosArgsError::InvalidLogLevel { level: v });
                }
                out.log_level = Some(if v.contains(":=") { v } else { level });
            }
            other => match IGNORED_FLAGS.iter().find(|(f, _)| *f == other) {
                Some((f, takes_value)) => {
                    if *takes_value {
                        value(f)?;
                    }
                    log::debug!("ignoring ROS argument `{other}`");
                }
                None => return Err(RosArgsError::UnknownFlag { arg }),
            },
        }
    }
    Ok(out)
}

fn split_assign<'a>(flag: &str, v: &'a str) -> Result<(&'a str, &'a str), RosArgsError> {
    match v.split_once(":=") {
        Some((a, b)) if !a.is_empty() && !b.is_empty() => Ok((a, b)),
        _ => Err(RosArgsError::BadAssignment {
            flag: flag.to_string(),
            arg: v.to_string(),
        }),
    }
}

fn token_problem(tok: &str) -> Option<&'static str> {
    let mut chars = tok.chars();
    match chars.next() {
        None => Some("empty name token (`//` or a trailing `/`)"),
        Some(c) if c.is_ascii_digit() => Some("a name token must not start with a digit"),
        Some(c) if !(c.is_ascii_alphanumeric() || c == '_') => {
            Some("only alphanumerics and `_` are allowed")
        }
        _ if !chars.all(|c| c.is_ascii_alphanumeric() || c == '_') => {
            Some("only alphanumerics and `_` are allowed")
        }
        _ => None,
    }
}

/// Checks a node name: non-empty, alphanumerics and `_`, not starting with a digit (ROS naming rules).
pub fn validate_node_name(name: &str) -> Result<(), RosArgsError> {
    match token_problem(name) {
        Some(reason) => Err(RosArgsError::InvalidNodeName {
            name: name.to_string(),
            reason: if name.is_empty() { "empty" } else { reason },
        }),
        None => Ok(()),
    }
}

/// Checks a namespace: absolute (starts with `/`), tokens of alphanumerics and `_` not starting with a digit,
/// separated by single `/`. A trailing `/` is tolerated by [`normalize_namespace`].
pub fn validate_namespace(ns: &str) -> Result<(), RosArgsError> {
    normalize_namespace(ns).map(|_| ())
}

/// Validates `ns` and strips a trailing `/` (the root stays `/`).
pub fn normalize_namespace(ns: &str) -> Result<String, RosArgsError> {
    let err = |reason| RosArgsError::InvalidNamespace {
        namespace: ns.to_string(),
        reason,
    };
    let Some(rest) = ns.strip_prefix('/') else {
        return Err(err("a namespace must start with `/`"));
    };
    let rest = rest.strip_suffix('/').unwrap_or(rest);
    if rest.is_empty() {
        return Ok("/".to_string());
    }
    for tok in rest.split('/') {
        if let Some(reason) = token_problem(tok) {
            return Err(err(reason));
        }
    }
    Ok(format!("/{rest}"))
}

/// Checks a topic name (absolute `/a/b`, relative `a/b`, or private `~/a`), token rules as for namespaces.
pub fn validate_topic(name: &str) -> Result<(), RosArgsError> {
    let err = |reason| RosArgsError::InvalidTopic {
        name: name.to_string(),
        reason,
    };
    let body = if name == "~" {
        return Ok(());
    } else if let Some(r) = name.strip_prefix("~/") {
        r
    } else {
        name.strip_prefix('/').unwrap_or(name)
    };
    if body.is_empty() {
        return Err(err("empty name"));
    }
    for tok in body.split('/') {
        if let Some(reason) = token_problem(tok) {
            return Err(err(reason));
        }
    }
    Ok(())
}

impl RosArgs {
    /// The namespace, `/` if none was given.
    pub fn namespace_or_root(&self) -> &str {
        self.namespace.as_deref().unwrap_or("/")
    }

    /// The node name, `default` if none was given.
    pub fn node_name_or<'a>(&'a self, default: &'a str) -> &'a str {
        self.node_name.as_deref().unwrap_or(default)
    }

    /// The fully qualified node name `/ns/name`, with `default` as the name if none was given.
    pub fn node_fqn(&self, default: &str) -> String {
        join(self.namespace_or_root(), self.node_name_or(default))
    }

    /// Expands `name` to an absolute name: `/x` is kept, `~/x` goes under the node (`/ns/node/x`, needs a node
    /// name), `x` goes under the namespace (`/ns/x`).
    fn expand(&self, name: &str) -> Result<String, RosArgsError> {
        validate_topic(name)?;
        if name.starts_with('/') {
            return Ok(name.to_string());
        }
        if name == "~" || name.starts_with("~/") {
            let node = self
                .node_name
                .as_deref()
                .ok_or_else(|| RosArgsError::InvalidTopic {
                    name: name.to_string(),
                    reason: "a private (`~`) name needs a node name (`-r __node:=NAME`)",
                })?;
            let base = join(self.namespace_or_root(), node);
            return Ok(match name.strip_prefix("~/") {
                Some(rest) => join(&base, rest),
                None => base,
            });
        }
        Ok(join(self.namespace_or_root(), name))
    }

    /// Resolves a topic name as rcl does: expand it (absolute kept, relative under the namespace, `~` under the
    /// node), then apply the first remap rule whose expanded `from` equals it, expanding its `to` the same way.
    pub fn resolve_topic(&self, name: &str) -> Result<String, RosArgsError> {
        let full = self.expand(name)?;
        for (from, to) in &self.remaps {
            if self.expand(from)? == full {
                return self.expand(to);
            }
        }
        Ok(full)
    }
}

fn join(base: &str, rel: &str) -> String {
    if base == "/" {
        format!("/{rel}")
    } else {
        format!("{base}/{rel}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(args: &[&str]) -> Result<RosArgs, RosArgsError> {
        parse(args.iter().map(|s| s.to_string()))
    }

    #[test]
    fn full_command_line() {
        let a = p(&[
            "run",
            "--ros-args",
            "-r",
            "__node:=ctrl",
            "--remap",
            "__ns:=/robot/",
            "-r",
            "cmd:=/hw/cmd",
            "-p",
            "kp:=100.0",
            "--param",
            "n:=3",
            "-p",
            "q:=[1.0, 2.0]",
            "-p",
            "on:=true",
            "-p",
            "mode:=torque",
            "--params-file",
            "a.yaml",
            "--log-level",
            "DEBUG",
            "--",
            "--fast",
            "--ros-args",
            "--params-file",
            "b.yaml",
            "-r",
            "__name:=ctrl2",
        ])
        .unwrap();
        assert_eq!(a.node_name.as_deref(), Some("ctrl2"));
        assert_eq!(a.namespace.as_deref(), Some("/robot"));
        assert_eq!(a.remaps, vec![("cmd".to_string(), "/hw/cmd".to_string())]);
        assert_eq!(
            a.params,
            vec![
                ("kp".to_string(), ParamValue::Double(100.0)),
                ("n".to_string(), ParamValue::Int(3)),
                ("q".to_string(), ParamValue::DoubleArray(vec![1.0, 2.0])),
                ("on".to_string(), ParamValue::Bool(true)),
                ("mode".to_string(), ParamValue::Str("torque".into())),
            ]
        );
        assert_eq!(
            a.params_files,
            vec![PathBuf::from("a.yaml"), PathBuf::from("b.yaml")]
        );
        assert_eq!(a.log_level.as_deref(), Some("debug"));
        assert_eq!(a.user_args, vec!["run".to_string(), "--fast".to_string()]);
    }

    #[test]
    fn no_ros_args_is_all_user_args() {
        let a = p(&["-p", "x", "--"]).unwrap();
        assert_eq!(a.user_args, vec!["-p", "x", "--"]);
        assert_eq!(
            a,
            RosArgs {
                user_args: a.user_args.clone(),
                ..Default::default()
            }
        );
    }

    #[test]
    fn ignored_launch_flags() {
        let a = p(&[
            "--ros-args",
            "--disable-stdout-logs",
            "--log-config-file",
            "x.conf",
            "-r",
            "__node:=n",
        ])
        .unwrap();
        assert_eq!(a.node_name.as_deref(), Some("n"));
    }

    #[test]
    fn errors_name_the_argument() {
        assert_eq!(
            p(&["--ros-args", "-p"]),
            Err(RosArgsError::MissingValue { flag: "-p".into() })
        );
        assert_eq!(
            p(&["--ros-args", "-p", "kp=3"]),
            Err(RosArgsError::BadAssignment {
                flag: "-p".into(),
                arg: "kp=3".into()
            })
        );
        assert_eq!(
            p(&["--ros-args", "--bogus"]),
            Err(RosArgsError::UnknownFlag {
                arg: "--bogus".into()
            })
        );
        assert!(matches!(
            p(&["--ros-args", "-r", "__node:=9lives"]),
            Err(RosArgsError::InvalidNodeName { .. })
        ));
        assert!(matches!(
            p(&["--ros-args", "-r", "__ns:=robot"]),
            Err(RosArgsError::InvalidNamespace { .. })
        ));
        assert!(matches!(
            p(&["--ros-args", "-r", "__ns:=/a//b"]),
            Err(RosArgsError::InvalidNamespace { .. })
        ));
        assert!(matches!(
            p(&["--ros-args", "-r", "a:=b-c"]),
            Err(RosArgsError::InvalidTopic { .. })
        ));
        assert!(matches!(
            p(&["--ros-args", "-r", "n:a:=b"]),
            Err(RosArgsError::NodeSpecificRemap { .. })
        ));
        assert!(matches!(
            p(&["--ros-args", "--log-level", "loud"]),
            Err(RosArgsError::InvalidLogLevel { .. })
        ));
        let e = p(&["--ros-args", "-r", "__node:=a.b"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("`a.b`"), "{e}");
    }

    #[test]
    fn naming_rules() {
        assert!(validate_node_name("shoulder_ctrl2").is_ok());
        assert!(validate_node_name("_private").is_ok());
        assert!(validate_node_name("").is_err());
        assert!(validate_node_name("2x").is_err());
        assert!(validate_node_name("a/b").is_err());
        assert_eq!(normalize_namespace("/").unwrap(), "/");
        assert_eq!(normalize_namespace("/a/b/").unwrap(), "/a/b");
        assert!(validate_namespace("/a/1b").is_err());
        assert!(validate_namespace("a").is_err());
    }

    #[test]
    fn resolve_topics() {
        let a = p(&[
            "--ros-args",
            "-r",
            "__ns:=/robot",
            "-r",
            "__node:=ctrl",
            "-r",
            "cmd:=/hw/cmd",
            "-r",
            "/abs:=rel",
        ])
        .unwrap();
        assert_eq!(a.resolve_topic("state").unwrap(), "/robot/state");
        assert_eq!(a.resolve_topic("/state").unwrap(), "/state");
        assert_eq!(a.resolve_topic("cmd").unwrap(), "/hw/cmd");
        assert_eq!(a.resolve_topic("/robot/cmd").unwrap(), "/hw/cmd");
        assert_eq!(a.resolve_topic("/abs").unwrap(), "/robot/rel");
        assert_eq!(a.resolve_topic("~/diag").unwrap(), "/robot/ctrl/diag");
        assert_eq!(a.node_fqn("default"), "/robot/ctrl");
        let b = p(&[]).unwrap();
        assert_eq!(b.resolve_topic("x/y").unwrap(), "/x/y");
        assert_eq!(b.node_fqn("n"), "/n");
        assert!(b.resolve_topic("~/x").is_err());
        assert!(b.resolve_topic("bad name").is_err());
    }

    #[test]
    fn parse_ros_values_like_ros() {
        assert_eq!(ParamValue::parse_ros("1"), ParamValue::Int(1));
        assert_eq!(ParamValue::parse_ros("1.0"), ParamValue::Double(1.0));
        assert_eq!(
            ParamValue::parse_ros("-2.5e-3"),
            ParamValue::Double(-2.5e-3)
        );
        assert_eq!(ParamValue::parse_ros("true"), ParamValue::Bool(true));
        assert_eq!(
            ParamValue::parse_ros("[1.0, 2.0]"),
            ParamValue::DoubleArray(vec![1.0, 2.0])
        );
        assert_eq!(
            ParamValue::parse_ros("[1, 2]"),
            ParamValue::IntArray(vec![1, 2])
        );
        assert_eq!(
            ParamValue::parse_ros("[true, false]"),
            ParamValue::BoolArray(vec![true, false])
        );
        assert_eq!(
            ParamValue::parse_ros("[a, b]"),
            ParamValue::StrArray(vec!["a".into(), "b".into()])
        );
        assert_eq!(
            ParamValue::parse_ros("hello world"),
            ParamValue::Str("hello world".into())
        );
        assert_eq!(ParamValue::parse_ros("'1'"), ParamValue::Str("1".into()));
        assert_eq!(ParamValue::parse_ros(""), ParamValue::Str("".into()));
        assert_eq!(
            ParamValue::parse_ros("{a: 1}"),
            ParamValue::Str("{a: 1}".into())
        );
        assert_eq!(
            ParamValue::parse_ros("[1, a]"),
            ParamValue::Str("[1, a]".into())
        );
    }
}
