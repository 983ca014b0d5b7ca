//! ROS parameter files (`--params-file`): the YAML layout `ros2 param dump` writes, read into start-up values for
//! one node ([`load_param_file`]) and applied to its table ([`ParamTable::apply_startup`], with the `-p`
//! overrides).
//!
//! ```yaml
//! /**:                      # wildcard: every node
//!   ros__parameters:
//!     use_sim_time: false
//! /robot/shoulder_controller:   # fully qualified; `shoulder_controller:` and `robot: shoulder_controller:` also match
//!   ros__parameters:
//!     kp: 100.0
//!     gains: { kd: 5 }           # nested maps flatten to dotted names: `gains.kd`
//! ```

use crate::config::{ParamError, ParamTable, ParamValue, StartupValue};
use std::path::{Path, PathBuf};

impl ParamTable {
    /// Loads `files` in order (ROS parameter YAML; sections for `node_fqn`, its bare name, and `/**`-style
    /// wildcards, in document order) and then applies `overrides` (`-p`), so later files and then overrides win.
    /// Read-only parameters may be set here. A name unknown to this node is an error (with a "did you mean") in a
    /// section addressed to this node or in `overrides`; in a wildcard section it is skipped, since wildcard
    /// sections are shared by all nodes (`use_sim_time`, ...). On any error the table is unchanged.
    ///
    /// `node_fqn` is the fully qualified node name, e.g. `/robot/shoulder_controller`.
    pub fn apply_startup(
        &mut self,
        files: &[PathBuf],
        overrides: &[(String, ParamValue)],
        node_fqn: &str,
    ) -> Result<(), ParamError> {
        let from_files = files
            .iter()
            .flat_map(|file| match load_param_file(file, node_fqn) {
                Ok(entries) => entries
                    .into_iter()
                    .map(|(name, value, wildcard)| {
                        Ok(StartupValue {
                            name,
                            value,
                            file: Some(file.clone()),
                            shared: wildcard,
                        })
                    })
                    .collect::<Vec<_>>(),
                Err(e) => vec![Err(e)],
            });
        let from_args = overrides.iter().map(|(name, value)| {
            Ok(StartupValue {
                name: name.clone(),
                value: value.clone(),
                file: None,
                shared: false,
            })
        });
        self.apply_values(node_fqn, from_files.chain(from_args))
    }
}

impl ParamValue {
    /// Converts a YAML scalar or sequence to a value; `None` for maps, nulls, nested or mixed-type sequences.
    /// A sequence mixing integers and floats is a double array; an empty sequence is an empty string array (it is
    /// accepted for any array-typed parameter by [`crate::config::ParamSpec::validate`]).
    pub fn from_yaml(v: &yaml_serde::Value) -> Option<ParamValue> {
        use yaml_serde::Value as Y;
        match v {
            Y::Bool(b) => Some(ParamValue::Bool(*b)),
            Y::Number(n) => {
                if let Some(i) = n.as_i64() {
                    Some(ParamValue::Int(i))
                } else {
                    // u64 above i64::MAX or a float
                    n.as_f64().map(ParamValue::Double)
                }
            }
            Y::String(s) => Some(ParamValue::Str(s.clone())),
            Y::Tagged(t) => ParamValue::from_yaml(&t.value),
            Y::Sequence(seq) => {
                if seq.is_empty() {
                    return Some(ParamValue::StrArray(Vec::new()));
                }
                let items: Option<Vec<ParamValue>> =
                    seq.iter().map(ParamValue::from_yaml).collect();
                let items = items?;
                if items.iter().all(|x| matches!(x, ParamValue::Bool(_))) {
                    Some(ParamValue::BoolArray(
                        items
                            .iter()
                            .map(|x| matches!(x, ParamValue::Bool(true)))
                            .collect(),
                    ))
                } else if items.iter().all(|x| matches!(x, ParamValue::Int(_))) {
                    Some(ParamValue::IntArray(
                        items
                            .iter()
                            .map(|x| if let ParamValue::Int(i) = x { *i } else { 0 })
                            .collect(),
                    ))
                } else if items
                    .iter()
                    .all(|x| matches!(x, ParamValue::Int(_) | ParamValue::Double(_)))
                {
                    Some(ParamValue::DoubleArray(
                        items
                            .iter()
                            .map(|x| match x {
                                ParamValue::Int(i) => *i as f64,
                                ParamValue::Double(d) => *d,
                                _ => 0.0,
                            })
                            .collect(),
                    ))
                } else if items.iter().all(|x| matches!(x, ParamValue::Str(_))) {
                    Some(ParamValue::StrArray(
                        items
                            .into_iter()
                            .map(|x| {
                                if let ParamValue::Str(s) = x {
                                    s
                                } else {
                                    String::new()
                                }
                            })
                            .collect(),
                    ))
                } else {
                    None
                }
            }
            Y::Null | Y::Mapping(_) => None,
        }
    }
}

/// Matches a node-section path from a parameter file against a node's fully qualified name.
/// `*` matches one name token, `**` any number (including zero). A bare `node_name` (no slash) matches the node of
/// that name in any namespace.
fn section_matches(pattern: &str, node_fqn: &str) -> bool {
    let fqn_tokens: Vec<&str> = node_fqn.split('/').filter(|t| !t.is_empty()).collect();
    if !pattern.contains('/') && !pattern.contains('*') {
        return fqn_tokens.last() == Some(&pattern);
    }
    let pat: Vec<&str> = pattern.split('/').filter(|t| !t.is_empty()).collect();
    fn m(p: &[&str], s: &[&str]) -> bool {
        match p.first() {
            None => s.is_empty(),
            Some(&"**") => (0..=s.len()).any(|k| m(&p[1..], &s[k..])),
            Some(&tok) => !s.is_empty() && (tok == "*" || tok == s[0]) && m(&p[1..], &s[1..]),
        }
    }
    m(&pat, &fqn_tokens)
}

fn yaml_key(k: &yaml_serde::Value) -> Option<String> {
    match k {
        yaml_serde::Value::String(s) => Some(s.clone()),
        yaml_serde::Value::Number(n) => Some(n.to_string()),
        yaml_serde::Value::Bool(b) => Some(b.to_string()),
        _ => None,
    }
}

/// Parses one ROS parameter file and returns `(name, value, from_wildcard_section)` for every parameter in the
/// sections that apply to `node_fqn`, in document order.
pub fn load_param_file(
    file: &Path,
    node_fqn: &str,
) -> Result<Vec<(String, ParamValue, bool)>, ParamError> {
    let text = std::fs::read_to_string(file).map_err(|e| ParamError::Io {
        file: file.to_path_buf(),
        reason: e.to_string(),
    })?;
    parse_param_yaml(&text, file, node_fqn)
}

/// [`load_param_file`] on text already read; `file` is used in error messages only.
pub fn parse_param_yaml(
    text: &str,
    file: &Path,
    node_fqn: &str,
) -> Result<Vec<(String, ParamValue, bool)>, ParamError> {
    let bad = |reason: String| ParamError::BadFile {
        file: file.to_path_buf(),
        reason,
    };
    let doc: yaml_serde::Value = yaml_serde::from_str(text).map_err(|e| ParamError::Yaml {
        file: file.to_path_buf(),
        line: e.location().map(|l| l.line()),
        reason: e.to_string(),
    })?;
    let root = match doc {
        yaml_serde::Value::Null => return Ok(Vec::new()),
        yaml_serde::Value::Mapping(m) => m,
        other => {
            return Err(bad(format!(
                "the top level must be a map of node names, found {}",
                yaml_kind(&other)
            )))
        }
    };
    let mut out = Vec::new();
    // Walk node/namespace keys until `ros__parameters`.
    fn walk_nodes(
        map: &yaml_serde::Mapping,
        path: &str,
        node_fqn: &str,
        out: &mut Vec<(String, ParamValue, bool)>,
        bad: &dyn Fn(String) -> ParamError,
    ) -> Result<(), ParamError> {
        for (k, v) in map {
            let key = yaml_key(k).ok_or_else(|| bad(format!("non-string key under `{path}`")))?;
            if key == "ros__parameters" {
                if path.is_empty() {
                    return Err(bad(
                        "`ros__parameters` must be under a node name".to_string()
                    ));
                }
                let params = match v {
                    yaml_serde::Value::Mapping(m) => m,
                    yaml_serde::Value::Null => continue,
                    other => {
                        return Err(bad(format!(
                            "`{path}: ros__parameters` must be a map, found {}",
                            yaml_kind(other)
                        )))
                    }
                };
                if section_matches(path, node_fqn) {
                    let wildcard = path.contains('*');
                    flatten(params, "", &mut |name, val| {
                        let pv = ParamValue::from_yaml(val).ok_or_else(|| {
                            bad(format!(
                                "parameter `{name}` of `{path}` has a value of no parameter type ({}): \
                                 expected a bool, number, string or a sequence of one of those",
                                yaml_kind(val)
                            ))
                        })?;
                        out.push((name.to_string(), pv, wildcard));
                        Ok(())
                    })?;
                }
            } else {
                let child = if path.is_empty() {
                    key.clone()
                } else {
                    format!(
                        "{}/{}",
                        path.trim_end_matches('/'),
                        key.trim_start_matches('/')
                    )
                };
                match v {
                    yaml_serde::Value::Mapping(m) => walk_nodes(m, &child, node_fqn, out, bad)?,
                    other => {
                        return Err(bad(format!(
                            "`{child}` must be a map holding `ros__parameters`, found {}",
                            yaml_kind(other)
                        )))
                    }
                }
            }
        }
        Ok(())
    }
    walk_nodes(&root, "", node_fqn, &mut out, &bad)?;
    Ok(out)
}

fn flatten(
    map: &yaml_serde::Mapping,
    prefix: &str,
    f: &mut dyn FnMut(&str, &yaml_serde::Value) -> Result<(), ParamError>,
) -> Result<(), ParamError> {
    for (k, v) in map {
        let key = yaml_key(k).unwrap_or_else(|| format!("{k:?}"));
        let name = if prefix.is_empty() {
            key
        } else {
            format!("{prefix}.{key}")
        };
        match v {
            yaml_serde::Value::Mapping(m) => flatten(m, &name, f)?,
            other => f(&name, other)?,
        }
    }
    Ok(())
}

fn yaml_kind(v: &yaml_serde::Value) -> &'static str {
    match v {
        yaml_serde::Value::Null => "null",
        yaml_serde::Value::Bool(_) => "a bool",
        yaml_serde::Value::Number(_) => "a number",
        yaml_serde::Value::String(_) => "a string",
        yaml_serde::Value::Sequence(_) => "a sequence",
        yaml_serde::Value::Mapping(_) => "a map",
        yaml_serde::Value::Tagged(_) => "a tagged value",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn section_matching() {
        assert!(section_matches("/**", "/a/b/node"));
        assert!(section_matches("/**", "/node"));
        assert!(section_matches("node", "/ns/node"));
        assert!(section_matches("/ns/node", "/ns/node"));
        assert!(!section_matches("/other/node", "/ns/node"));
        assert!(section_matches("/ns/*", "/ns/node"));
        assert!(!section_matches("/*", "/ns/node"));
        assert!(section_matches("/**/node", "/a/b/node"));
        assert!(section_matches("ns/node", "/ns/node"));
    }

    #[test]
    fn yaml_sections_flatten_and_order() {
        let text = "\
/**:
  ros__parameters:
    kp: 1.0
    use_sim_time: false
/robot/ctrl:
  ros__parameters:
    kp: 2
    gains:
      kd: 7.5
other:
  ros__parameters:
    kp: 99.0
robot:
  ctrl:
    ros__parameters:
      enabled: false
";
        let e = parse_param_yaml(text, Path::new("f.yaml"), "/robot/ctrl").unwrap();
        assert_eq!(
            e,
            vec![
                ("kp".to_string(), ParamValue::Double(1.0), true),
                ("use_sim_time".to_string(), ParamValue::Bool(false), true),
                ("kp".to_string(), ParamValue::Int(2), false),
                ("gains.kd".to_string(), ParamValue::Double(7.5), false),
                ("enabled".to_string(), ParamValue::Bool(false), false),
            ]
        );
    }

    #[test]
    fn yaml_error_names_file_and_line() {
        let e = parse_param_yaml("a:\n  b: [1, 2\n  c: 3\n", Path::new("/cfg/x.yaml"), "/n")
            .unwrap_err();
        match &e {
            ParamError::Yaml { file, line, .. } => {
                assert_eq!(file, Path::new("/cfg/x.yaml"));
                assert!(line.is_some());
            }
            other => panic!("{other:?}"),
        }
        assert!(
            e.to_string()
                .starts_with("parameter file /cfg/x.yaml line "),
            "{e}"
        );
    }
}
