//! Typed, validated node parameters.
//!
//! A node declares its parameters once as a list of [`ParamSpec`]s (name, type and range, default, description,
//! read-only flag). A [`ParamTable`] holds those specs and the current values; it is filled at start-up from ROS
//! parameter YAML files (`--params-file`) and `-p name:=value` overrides ([`ParamTable::apply_startup`]) and changed
//! at run time through [`ParamTable::try_set`], which validates and changes nothing on failure. A cross-field check
//! ([`ParamTable::with_check`], e.g. `force_min < force_max`) guards both paths.
//!
//! The value types mirror ROS 2 `rcl_interfaces/msg/ParameterValue` ([`ParamValue`] ⇄
//! [`ros2_client::ParameterValue`]). Every error names the parameter, the offending value and what was allowed.
//!
//! YAML file layout (the one `ros2 param dump` writes and `--params-file` reads):
//! ```yaml
//! /**:                      # wildcard: every node
//!   ros__parameters:
//!     use_sim_time: false
//! /robot/shoulder_controller:   # fully qualified; `shoulder_controller:` and `robot: shoulder_controller:` also match
//!   ros__parameters:
//!     kp: 100.0
//!     gains: { kd: 5 }           # nested maps flatten to dotted names: `gains.kd`
//! ```

use std::collections::HashMap;
use std::fmt;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

use ros2_client::parameters::{NumericRange, ParameterDescriptor, ParameterType};

/// A parameter value, the ROS 2 `ParameterValue` types without `NotSet` and `ByteArray`.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    /// `bool`.
    Bool(bool),
    /// `integer` (i64).
    Int(i64),
    /// `double` (f64).
    Double(f64),
    /// `string`.
    Str(String),
    /// `bool[]`.
    BoolArray(Vec<bool>),
    /// `integer[]`.
    IntArray(Vec<i64>),
    /// `double[]`.
    DoubleArray(Vec<f64>),
    /// `string[]`.
    StrArray(Vec<String>),
}

impl ParamValue {
    /// The ROS type name of this value (`bool`, `integer`, `double`, `string`, `double[]`, ...).
    pub fn type_name(&self) -> &'static str {
        match self {
            ParamValue::Bool(_) => "bool",
            ParamValue::Int(_) => "integer",
            ParamValue::Double(_) => "double",
            ParamValue::Str(_) => "string",
            ParamValue::BoolArray(_) => "bool[]",
            ParamValue::IntArray(_) => "integer[]",
            ParamValue::DoubleArray(_) => "double[]",
            ParamValue::StrArray(_) => "string[]",
        }
    }

    /// Parses a command-line value the way ROS does (`-p name:=value`): the text is read as YAML, so `1` is an
    /// integer, `1.0` a double, `true` a bool, `[1.0, 2.0]` a double array, `[1, 2]` an integer array, and anything
    /// else (including text YAML would read as a map or null) is a string.
    pub fn parse_ros(text: &str) -> ParamValue {
        match yaml_serde::from_str::<yaml_serde::Value>(text) {
            Ok(v) => ParamValue::from_yaml(&v).unwrap_or_else(|| ParamValue::Str(text.to_string())),
            Err(_) => ParamValue::Str(text.to_string()),
        }
    }

    /// Converts a YAML scalar or sequence to a value; `None` for maps, nulls, nested or mixed-type sequences.
    /// A sequence mixing integers and floats is a double array; an empty sequence is an empty string array (it is
    /// accepted for any array-typed parameter by [`ParamSpec::validate`]).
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

fn fmt_list<T: fmt::Display>(f: &mut fmt::Formatter<'_>, items: &[T]) -> fmt::Result {
    f.write_str("[")?;
    for (i, x) in items.iter().enumerate() {
        if i > 0 {
            f.write_str(", ")?;
        }
        write!(f, "{x}")?;
    }
    f.write_str("]")
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Bool(b) => write!(f, "{b}"),
            ParamValue::Int(i) => write!(f, "{i}"),
            ParamValue::Double(d) => write!(f, "{d}"),
            ParamValue::Str(s) => write!(f, "{s:?}"),
            ParamValue::BoolArray(a) => fmt_list(f, a),
            ParamValue::IntArray(a) => fmt_list(f, a),
            ParamValue::DoubleArray(a) => fmt_list(f, a),
            ParamValue::StrArray(a) => {
                let q: Vec<String> = a.iter().map(|s| format!("{s:?}")).collect();
                fmt_list(f, &q)
            }
        }
    }
}

impl From<ParamValue> for ros2_client::ParameterValue {
    fn from(v: ParamValue) -> Self {
        use ros2_client::ParameterValue as P;
        match v {
            ParamValue::Bool(b) => P::Boolean(b),
            ParamValue::Int(i) => P::Integer(i),
            ParamValue::Double(d) => P::Double(d),
            ParamValue::Str(s) => P::String(s),
            ParamValue::BoolArray(a) => P::BooleanArray(a),
            ParamValue::IntArray(a) => P::IntegerArray(a),
            ParamValue::DoubleArray(a) => P::DoubleArray(a),
            ParamValue::StrArray(a) => P::StringArray(a),
        }
    }
}

/// A ROS parameter value that has no [`ParamValue`] counterpart (`NotSet`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a ROS parameter value of type NOT_SET has no ParamValue counterpart")]
pub struct NotSetError;

impl TryFrom<ros2_client::ParameterValue> for ParamValue {
    type Error = NotSetError;
    /// `NotSet` fails; `ByteArray` becomes an [`ParamValue::IntArray`].
    fn try_from(v: ros2_client::ParameterValue) -> Result<Self, NotSetError> {
        use ros2_client::ParameterValue as P;
        Ok(match v {
            P::NotSet => return Err(NotSetError),
            P::Boolean(b) => ParamValue::Bool(b),
            P::Integer(i) => ParamValue::Int(i),
            P::Double(d) => ParamValue::Double(d),
            P::String(s) => ParamValue::Str(s),
            P::ByteArray(a) => ParamValue::IntArray(a.into_iter().map(i64::from).collect()),
            P::BooleanArray(a) => ParamValue::BoolArray(a),
            P::IntegerArray(a) => ParamValue::IntArray(a),
            P::DoubleArray(a) => ParamValue::DoubleArray(a),
            P::StringArray(a) => ParamValue::StrArray(a),
        })
    }
}

macro_rules! from_impl {
    ($t:ty, $v:ident) => {
        impl From<$t> for ParamValue {
            fn from(x: $t) -> Self {
                ParamValue::$v(x.into())
            }
        }
    };
}
from_impl!(bool, Bool);
from_impl!(i64, Int);
from_impl!(i32, Int);
from_impl!(f64, Double);
from_impl!(String, Str);
from_impl!(&str, Str);
from_impl!(Vec<bool>, BoolArray);
from_impl!(Vec<i64>, IntArray);
from_impl!(Vec<f64>, DoubleArray);
from_impl!(Vec<String>, StrArray);

/// The type and the constraints of a parameter. Ranges are inclusive.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamKind {
    /// A bool.
    Bool,
    /// An integer in `[min, max]`.
    Int {
        /// Smallest allowed value.
        min: i64,
        /// Largest allowed value.
        max: i64,
    },
    /// A finite double in `[min, max]`; an integer value is accepted and converted.
    Double {
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
    /// A string, one of `allowed` unless that is empty.
    Str {
        /// The allowed values; empty means any string.
        allowed: Vec<String>,
    },
    /// A bool array, of length `len` if given.
    BoolArray {
        /// Required length, if any.
        len: Option<usize>,
    },
    /// An integer array, of length `len` if given, every element in `[min, max]`.
    IntArray {
        /// Required length, if any.
        len: Option<usize>,
        /// Smallest allowed element.
        min: i64,
        /// Largest allowed element.
        max: i64,
    },
    /// A double array, of length `len` if given, every element finite and in `[min, max]`; integer arrays are
    /// accepted and converted.
    DoubleArray {
        /// Required length, if any.
        len: Option<usize>,
        /// Smallest allowed element.
        min: f64,
        /// Largest allowed element.
        max: f64,
    },
    /// A string array, of length `len` if given.
    StrArray {
        /// Required length, if any.
        len: Option<usize>,
    },
}

impl ParamKind {
    /// The ROS type name this kind expects.
    pub fn type_name(&self) -> &'static str {
        match self {
            ParamKind::Bool => "bool",
            ParamKind::Int { .. } => "integer",
            ParamKind::Double { .. } => "double",
            ParamKind::Str { .. } => "string",
            ParamKind::BoolArray { .. } => "bool[]",
            ParamKind::IntArray { .. } => "integer[]",
            ParamKind::DoubleArray { .. } => "double[]",
            ParamKind::StrArray { .. } => "string[]",
        }
    }

    fn ros_type(&self) -> ParameterType {
        match self {
            ParamKind::Bool => ParameterType::Bool,
            ParamKind::Int { .. } => ParameterType::Integer,
            ParamKind::Double { .. } => ParameterType::Double,
            ParamKind::Str { .. } => ParameterType::String,
            ParamKind::BoolArray { .. } => ParameterType::BoolArray,
            ParamKind::IntArray { .. } => ParameterType::IntegerArray,
            ParamKind::DoubleArray { .. } => ParameterType::DoubleArray,
            ParamKind::StrArray { .. } => ParameterType::StringArray,
        }
    }
}

/// Everything that can go wrong with a parameter. Each variant names the parameter and, where there is one, the
/// value and what was allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A number outside its range.
    #[error("parameter `{name}` = {value} is outside the allowed range [{min}, {max}]")]
    OutOfRange {
        /// Parameter name.
        name: String,
        /// The offending value, formatted.
        value: String,
        /// Lower bound, formatted.
        min: String,
        /// Upper bound, formatted.
        max: String,
    },
    /// An array element outside its range.
    #[error("parameter `{name}`[{index}] = {value} is outside the allowed range [{min}, {max}]")]
    ElementOutOfRange {
        /// Parameter name.
        name: String,
        /// Element index.
        index: usize,
        /// The offending element, formatted.
        value: String,
        /// Lower bound, formatted.
        min: String,
        /// Upper bound, formatted.
        max: String,
    },
    /// NaN or ±inf where a finite double is required.
    #[error("parameter `{name}` = {value} is not finite (a finite {expected} is required)")]
    NotFinite {
        /// Parameter name (with `[i]` for an array element).
        name: String,
        /// The offending value, formatted.
        value: String,
        /// The expected type.
        expected: &'static str,
    },
    /// Wrong value type.
    #[error("parameter `{name}` = {value} has type {got}, expected {expected}")]
    WrongType {
        /// Parameter name.
        name: String,
        /// The offending value, formatted.
        value: String,
        /// The type that was given.
        got: &'static str,
        /// The type that was expected.
        expected: &'static str,
    },
    /// An array of the wrong length.
    #[error("parameter `{name}` has {len} elements, expected {expected}")]
    WrongLength {
        /// Parameter name.
        name: String,
        /// Given length.
        len: usize,
        /// Required length.
        expected: usize,
    },
    /// A string not among the allowed ones.
    #[error("parameter `{name}` = {value:?} is not one of {allowed:?}")]
    NotAllowed {
        /// Parameter name.
        name: String,
        /// The offending value.
        value: String,
        /// The allowed values.
        allowed: Vec<String>,
    },
    /// A run-time set of a read-only parameter.
    #[error(
        "parameter `{name}` is read-only: it can only be set at start-up (--params-file or -p)"
    )]
    ReadOnly {
        /// Parameter name.
        name: String,
    },
    /// A parameter that the node does not declare.
    #[error("node `{node}` has no parameter `{name}`{}", suggestion.as_ref().map(|s| format!(" (did you mean `{s}`?)")).unwrap_or_default())]
    Unknown {
        /// The unknown name.
        name: String,
        /// The node's fully qualified name.
        node: String,
        /// A declared name close to it, if any.
        suggestion: Option<String>,
    },
    /// Two specs with the same name.
    #[error("parameter `{name}` is declared twice")]
    Duplicate {
        /// Parameter name.
        name: String,
    },
    /// A spec whose default value violates its own constraints (a programming error).
    #[error("invalid default for parameter `{name}`: {reason}")]
    BadDefault {
        /// Parameter name.
        name: String,
        /// Why the default is invalid.
        reason: String,
    },
    /// The cross-field check refused the combination of values.
    #[error("{reason}")]
    Check {
        /// The check's explanation, which should name the parameters and values.
        reason: String,
    },
    /// A parameter file could not be read.
    #[error("cannot read parameter file {}: {reason}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The I/O error, formatted.
        reason: String,
    },
    /// A parameter file is not valid YAML.
    #[error("parameter file {}{}: {reason}", file.display(), line.map(|l| format!(" line {l}")).unwrap_or_default())]
    Yaml {
        /// The file.
        file: PathBuf,
        /// 1-based line, when the YAML parser gives one.
        line: Option<usize>,
        /// The parser's message.
        reason: String,
    },
    /// A parameter file is valid YAML but not a ROS parameter file, or holds a value no parameter type can hold.
    #[error("parameter file {}: {reason}", file.display())]
    BadFile {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A value in a parameter file is invalid; wraps the validation error with the file it came from.
    #[error("parameter file {}: {source}", file.display())]
    InFile {
        /// The file.
        file: PathBuf,
        /// The validation error.
        source: Box<ParamError>,
    },
}

fn fmt_f64(x: f64) -> String {
    format!("{x}")
}

/// Declaration of one parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    /// Name, dotted for nested YAML (`gains.kp`).
    pub name: String,
    /// Type and constraints.
    pub kind: ParamKind,
    /// Default value; must satisfy `kind` (checked by [`ParamTable::new`]).
    pub default: ParamValue,
    /// Human description with units, shown by `ros2 param describe`.
    pub description: String,
    /// If true, the value can be set at start-up only, never by [`ParamTable::try_set`].
    pub read_only: bool,
}

impl ParamSpec {
    fn make(name: &str, kind: ParamKind, default: ParamValue, description: &str) -> Self {
        ParamSpec {
            name: name.to_string(),
            kind,
            default,
            description: description.to_string(),
            read_only: false,
        }
    }

    /// A bool parameter.
    pub fn bool(name: &str, default: bool, description: &str) -> Self {
        Self::make(
            name,
            ParamKind::Bool,
            ParamValue::Bool(default),
            description,
        )
    }

    /// An integer parameter in the inclusive `range`.
    pub fn int(name: &str, default: i64, range: RangeInclusive<i64>, description: &str) -> Self {
        let (min, max) = range.into_inner();
        Self::make(
            name,
            ParamKind::Int { min, max },
            ParamValue::Int(default),
            description,
        )
    }

    /// A finite double parameter in the inclusive `range`, e.g.
    /// `ParamSpec::double("kp", 100.0, 0.0..=1e6, "position gain, N·m/rad")`.
    pub fn double(name: &str, default: f64, range: RangeInclusive<f64>, description: &str) -> Self {
        let (min, max) = range.into_inner();
        Self::make(
            name,
            ParamKind::Double { min, max },
            ParamValue::Double(default),
            description,
        )
    }

    /// A string parameter; `allowed` empty means any string.
    pub fn string(name: &str, default: &str, allowed: &[&str], description: &str) -> Self {
        Self::make(
            name,
            ParamKind::Str {
                allowed: allowed.iter().map(|s| s.to_string()).collect(),
            },
            ParamValue::Str(default.to_string()),
            description,
        )
    }

    /// A bool array parameter, of length `len` if given.
    pub fn bool_array(
        name: &str,
        default: Vec<bool>,
        len: Option<usize>,
        description: &str,
    ) -> Self {
        Self::make(
            name,
            ParamKind::BoolArray { len },
            ParamValue::BoolArray(default),
            description,
        )
    }

    /// An integer array parameter, of length `len` if given, elements in the inclusive `range`.
    pub fn int_array(
        name: &str,
        default: Vec<i64>,
        len: Option<usize>,
        range: RangeInclusive<i64>,
        description: &str,
    ) -> Self {
        let (min, max) = range.into_inner();
        Self::make(
            name,
            ParamKind::IntArray { len, min, max },
            ParamValue::IntArray(default),
            description,
        )
    }

    /// A double array parameter, of length `len` if given, elements finite and in the inclusive `range`.
    pub fn double_array(
        name: &str,
        default: Vec<f64>,
        len: Option<usize>,
        range: RangeInclusive<f64>,
        description: &str,
    ) -> Self {
        let (min, max) = range.into_inner();
        Self::make(
            name,
            ParamKind::DoubleArray { len, min, max },
            ParamValue::DoubleArray(default),
            description,
        )
    }

    /// A string array parameter, of length `len` if given.
    pub fn string_array(
        name: &str,
        default: Vec<String>,
        len: Option<usize>,
        description: &str,
    ) -> Self {
        Self::make(
            name,
            ParamKind::StrArray { len },
            ParamValue::StrArray(default),
            description,
        )
    }

    /// Marks the parameter read-only (start-up only).
    pub fn read_only(mut self) -> Self {
        self.read_only = true;
        self
    }

    /// Checks `value` against this spec and returns it in canonical form (an integer given for a double becomes a
    /// double, an empty array takes the declared array type). Does not look at `read_only`.
    pub fn validate(&self, value: &ParamValue) -> Result<ParamValue, ParamError> {
        let name = &self.name;
        let wrong_type = || ParamError::WrongType {
            name: name.clone(),
            value: value.to_string(),
            got: value.type_name(),
            expected: self.kind.type_name(),
        };
        let check_len = |n: usize, len: &Option<usize>| match len {
            Some(l) if *l != n => Err(ParamError::WrongLength {
                name: name.clone(),
                len: n,
                expected: *l,
            }),
            _ => Ok(()),
        };
        let empty_array = matches!(value, ParamValue::StrArray(a) if a.is_empty())
            || matches!(value, ParamValue::IntArray(a) if a.is_empty())
            || matches!(value, ParamValue::DoubleArray(a) if a.is_empty())
            || matches!(value, ParamValue::BoolArray(a) if a.is_empty());
        match &self.kind {
            ParamKind::Bool => match value {
                ParamValue::Bool(b) => Ok(ParamValue::Bool(*b)),
                _ => Err(wrong_type()),
            },
            ParamKind::Int { min, max } => match value {
                ParamValue::Int(i) => {
                    if i < min || i > max {
                        Err(ParamError::OutOfRange {
                            name: name.clone(),
                            value: i.to_string(),
                            min: min.to_string(),
                            max: max.to_string(),
                        })
                    } else {
                        Ok(ParamValue::Int(*i))
                    }
                }
                _ => Err(wrong_type()),
            },
            ParamKind::Double { min, max } => {
                let x = match value {
                    ParamValue::Double(d) => *d,
                    ParamValue::Int(i) => *i as f64,
                    _ => return Err(wrong_type()),
                };
                if !x.is_finite() {
                    return Err(ParamError::NotFinite {
                        name: name.clone(),
                        value: fmt_f64(x),
                        expected: "double",
                    });
                }
                if x < *min || x > *max {
                    return Err(ParamError::OutOfRange {
                        name: name.clone(),
                        value: value.to_string(),
                        min: fmt_f64(*min),
                        max: fmt_f64(*max),
                    });
                }
                Ok(ParamValue::Double(x))
            }
            ParamKind::Str { allowed } => match value {
                ParamValue::Str(s) => {
                    if !allowed.is_empty() && !allowed.iter().any(|a| a == s) {
                        Err(ParamError::NotAllowed {
                            name: name.clone(),
                            value: s.clone(),
                            allowed: allowed.clone(),
                        })
                    } else {
                        Ok(ParamValue::Str(s.clone()))
                    }
                }
                _ => Err(wrong_type()),
            },
            ParamKind::BoolArray { len } => {
                let a = match value {
                    ParamValue::BoolArray(a) => a.clone(),
                    _ if empty_array => Vec::new(),
                    _ => return Err(wrong_type()),
                };
                check_len(a.len(), len)?;
                Ok(ParamValue::BoolArray(a))
            }
            ParamKind::StrArray { len } => {
                let a = match value {
                    ParamValue::StrArray(a) => a.clone(),
                    _ if empty_array => Vec::new(),
                    _ => return Err(wrong_type()),
                };
                check_len(a.len(), len)?;
                Ok(ParamValue::StrArray(a))
            }
            ParamKind::IntArray { len, min, max } => {
                let a = match value {
                    ParamValue::IntArray(a) => a.clone(),
                    _ if empty_array => Vec::new(),
                    _ => return Err(wrong_type()),
                };
                check_len(a.len(), len)?;
                if let Some((index, x)) = a.iter().enumerate().find(|(_, x)| *x < min || *x > max) {
                    return Err(ParamError::ElementOutOfRange {
                        name: name.clone(),
                        index,
                        value: x.to_string(),
                        min: min.to_string(),
                        max: max.to_string(),
                    });
                }
                Ok(ParamValue::IntArray(a))
            }
            ParamKind::DoubleArray { len, min, max } => {
                let a: Vec<f64> = match value {
                    ParamValue::DoubleArray(a) => a.clone(),
                    ParamValue::IntArray(a) => a.iter().map(|&i| i as f64).collect(),
                    _ if empty_array => Vec::new(),
                    _ => return Err(wrong_type()),
                };
                check_len(a.len(), len)?;
                for (index, &x) in a.iter().enumerate() {
                    if !x.is_finite() {
                        return Err(ParamError::NotFinite {
                            name: format!("{name}[{index}]"),
                            value: fmt_f64(x),
                            expected: "double",
                        });
                    }
                    if x < *min || x > *max {
                        return Err(ParamError::ElementOutOfRange {
                            name: name.clone(),
                            index,
                            value: fmt_f64(x),
                            min: fmt_f64(*min),
                            max: fmt_f64(*max),
                        });
                    }
                }
                Ok(ParamValue::DoubleArray(a))
            }
        }
    }

    /// The ROS 2 descriptor (type, description, read-only flag, numeric range) for `ros2 param describe`.
    pub fn descriptor(&self) -> ParameterDescriptor {
        let mut constraints = String::new();
        let range = match &self.kind {
            ParamKind::Int { min, max } => NumericRange::IntegerRange {
                from_value: *min,
                to_value: *max,
                step: 0,
            },
            ParamKind::Double { min, max } => NumericRange::FloatingPointRange {
                from_value: *min,
                to_value: *max,
                step: 0.0,
            },
            ParamKind::Str { allowed } if !allowed.is_empty() => {
                constraints = format!("one of {allowed:?}");
                NumericRange::NotSpecified
            }
            ParamKind::IntArray { len, min, max } => {
                constraints = format!("elements in [{min}, {max}]");
                if let Some(l) = len {
                    constraints.push_str(&format!(", length {l}"));
                }
                NumericRange::NotSpecified
            }
            ParamKind::DoubleArray { len, min, max } => {
                constraints = format!("finite elements in [{min}, {max}]");
                if let Some(l) = len {
                    constraints.push_str(&format!(", length {l}"));
                }
                NumericRange::NotSpecified
            }
            ParamKind::BoolArray { len: Some(l) } | ParamKind::StrArray { len: Some(l) } => {
                constraints = format!("length {l}");
                NumericRange::NotSpecified
            }
            _ => NumericRange::NotSpecified,
        };
        ParameterDescriptor {
            name: self.name.clone(),
            param_type: self.kind.ros_type(),
            description: self.description.clone(),
            additional_constraints: constraints,
            read_only: self.read_only,
            dynamic_typing: false,
            range,
        }
    }
}

/// A cross-field check over the whole table, run after every change; it should name the parameters and values in
/// its [`ParamError::Check`] reason.
pub type ParamCheck = fn(&ParamTable) -> Result<(), ParamError>;

/// The declared parameters of one node and their current values.
#[derive(Debug, Clone)]
pub struct ParamTable {
    specs: Vec<ParamSpec>,
    values: Vec<ParamValue>,
    index: HashMap<String, usize>,
    checks: Vec<ParamCheck>,
    node: String,
}

impl ParamTable {
    /// A table of `specs` at their defaults. Fails on duplicate names or a default that violates its spec.
    pub fn new(specs: Vec<ParamSpec>) -> Result<Self, ParamError> {
        let mut index = HashMap::with_capacity(specs.len());
        let mut values = Vec::with_capacity(specs.len());
        for (i, s) in specs.iter().enumerate() {
            if index.insert(s.name.clone(), i).is_some() {
                return Err(ParamError::Duplicate {
                    name: s.name.clone(),
                });
            }
            let v = s.validate(&s.default).map_err(|e| ParamError::BadDefault {
                name: s.name.clone(),
                reason: e.to_string(),
            })?;
            values.push(v);
        }
        Ok(ParamTable {
            specs,
            values,
            index,
            checks: Vec::new(),
            node: String::new(),
        })
    }

    /// Adds a cross-field check (e.g. `force_min < force_max`). It must hold for the defaults (checked here) and
    /// is run after start-up and before every [`try_set`](Self::try_set) commits.
    pub fn with_check(mut self, check: ParamCheck) -> Result<Self, ParamError> {
        check(&self)?;
        self.checks.push(check);
        Ok(self)
    }

    fn run_checks(&self) -> Result<(), ParamError> {
        self.checks.iter().try_for_each(|c| c(self))
    }

    fn unknown(&self, name: &str) -> ParamError {
        ParamError::Unknown {
            name: name.to_string(),
            node: if self.node.is_empty() {
                "(unnamed)".to_string()
            } else {
                self.node.clone()
            },
            suggestion: suggest(name, self.specs.iter().map(|s| s.name.as_str())),
        }
    }

    fn slot(&self, name: &str) -> Result<usize, ParamError> {
        self.index
            .get(name)
            .copied()
            .ok_or_else(|| self.unknown(name))
    }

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
        let mut next = self.clone();
        next.node = node_fqn.to_string();
        for file in files {
            let entries = load_param_file(file, node_fqn)?;
            for (name, value, wildcard) in entries {
                let Some(&i) = next.index.get(&name) else {
                    if wildcard {
                        log::debug!(
                            "{}: skipping `{name}` (not a parameter of {node_fqn})",
                            file.display()
                        );
                        continue;
                    }
                    return Err(ParamError::InFile {
                        file: file.clone(),
                        source: Box::new(next.unknown(&name)),
                    });
                };
                next.values[i] =
                    next.specs[i]
                        .validate(&value)
                        .map_err(|e| ParamError::InFile {
                            file: file.clone(),
                            source: Box::new(e),
                        })?;
            }
        }
        for (name, value) in overrides {
            let i = next.slot(name)?;
            next.values[i] = next.specs[i].validate(value)?;
        }
        next.run_checks()?;
        *self = next;
        Ok(())
    }

    /// Sets one parameter at run time: refuses unknown and read-only names, validates the value and the
    /// cross-field checks; on failure nothing changes.
    pub fn try_set(&mut self, name: &str, value: ParamValue) -> Result<(), ParamError> {
        self.try_set_many(&[(name.to_string(), value)])
    }

    /// Sets several parameters atomically (ROS `set_parameters_atomically`): all or nothing.
    pub fn try_set_many(&mut self, changes: &[(String, ParamValue)]) -> Result<(), ParamError> {
        let mut staged = Vec::with_capacity(changes.len());
        for (name, value) in changes {
            let i = self.slot(name)?;
            let spec = &self.specs[i];
            if spec.read_only {
                return Err(ParamError::ReadOnly { name: name.clone() });
            }
            staged.push((i, spec.validate(value)?));
        }
        let mut old = Vec::with_capacity(staged.len());
        for (i, v) in staged {
            old.push((i, std::mem::replace(&mut self.values[i], v)));
        }
        if let Err(e) = self.run_checks() {
            for (i, v) in old.into_iter().rev() {
                self.values[i] = v;
            }
            return Err(e);
        }
        Ok(())
    }

    /// The current value of `name`.
    pub fn get(&self, name: &str) -> Result<&ParamValue, ParamError> {
        Ok(&self.values[self.slot(name)?])
    }

    /// The spec of `name`.
    pub fn spec(&self, name: &str) -> Result<&ParamSpec, ParamError> {
        Ok(&self.specs[self.slot(name)?])
    }

    fn typed_err(&self, name: &str, expected: &'static str) -> ParamError {
        let v = &self.values[self.index[name]];
        ParamError::WrongType {
            name: name.to_string(),
            value: v.to_string(),
            got: v.type_name(),
            expected,
        }
    }

    /// The current value of the double parameter `name`.
    pub fn get_f64(&self, name: &str) -> Result<f64, ParamError> {
        match self.get(name)? {
            ParamValue::Double(d) => Ok(*d),
            _ => Err(self.typed_err(name, "double")),
        }
    }

    /// The current value of the integer parameter `name`.
    pub fn get_i64(&self, name: &str) -> Result<i64, ParamError> {
        match self.get(name)? {
            ParamValue::Int(i) => Ok(*i),
            _ => Err(self.typed_err(name, "integer")),
        }
    }

    /// The current value of the bool parameter `name`.
    pub fn get_bool(&self, name: &str) -> Result<bool, ParamError> {
        match self.get(name)? {
            ParamValue::Bool(b) => Ok(*b),
            _ => Err(self.typed_err(name, "bool")),
        }
    }

    /// The current value of the string parameter `name`.
    pub fn get_str(&self, name: &str) -> Result<&str, ParamError> {
        match self.get(name)? {
            ParamValue::Str(s) => Ok(s),
            _ => Err(self.typed_err(name, "string")),
        }
    }

    /// The current value of the double array parameter `name`.
    pub fn get_f64_array(&self, name: &str) -> Result<&[f64], ParamError> {
        match self.get(name)? {
            ParamValue::DoubleArray(a) => Ok(a),
            _ => Err(self.typed_err(name, "double[]")),
        }
    }

    /// `(spec, current value)` in declaration order.
    pub fn iter(&self) -> impl Iterator<Item = (&ParamSpec, &ParamValue)> {
        self.specs.iter().zip(self.values.iter())
    }

    /// The current values as ROS parameters (for `NodeOptions::declare_parameter` and `ros2 param list/get`).
    pub fn to_ros(&self) -> Vec<ros2_client::Parameter> {
        self.iter()
            .map(|(s, v)| ros2_client::Parameter {
                name: s.name.clone(),
                value: v.clone().into(),
            })
            .collect()
    }
}

/// The closest of `candidates` to `name` if it is close enough: at most max(1, min(3, len/3)) edits, where the
/// distance is the smaller of the edit distances of the whole names and of their last dotted components.
pub fn suggest<'a>(name: &str, candidates: impl Iterator<Item = &'a str>) -> Option<String> {
    let limit = (name.chars().count() / 3).clamp(1, 3);
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        // compare whole names and last dotted components (`kdd` → `gains.kd`)
        let (c_last, n_last) = (
            c.rsplit('.').next().unwrap_or(c),
            name.rsplit('.').next().unwrap_or(name),
        );
        // (Levenshtein distances from `strsim`, the crate clap uses for its own suggestions)
        let d = strsim::levenshtein(name, c)
            .min(strsim::levenshtein(n_last, c_last))
            .max(1);
        if d <= limit && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c.to_string())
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

    fn specs() -> Vec<ParamSpec> {
        vec![
            ParamSpec::double("kp", 100.0, 0.0..=1e6, "position gain, N·m/rad"),
            ParamSpec::double("force_min", 0.0, -100.0..=100.0, "N"),
            ParamSpec::double("force_max", 10.0, -100.0..=100.0, "N"),
            ParamSpec::int("n_modules", 4, 1..=32, "modules").read_only(),
            ParamSpec::bool("enabled", true, "enable output"),
            ParamSpec::string("mode", "position", &["position", "torque"], "control mode"),
            ParamSpec::double_array("q_home", vec![0.0; 3], Some(3), -3.2..=3.2, "rad"),
            ParamSpec::double("gains.kd", 5.0, 0.0..=1e3, "N·m·s/rad"),
        ]
    }

    fn force_order(t: &ParamTable) -> Result<(), ParamError> {
        let (lo, hi) = (t.get_f64("force_min")?, t.get_f64("force_max")?);
        if lo < hi {
            Ok(())
        } else {
            Err(ParamError::Check {
                reason: format!("force_min = {lo} must be below force_max = {hi}"),
            })
        }
    }

    fn table() -> ParamTable {
        ParamTable::new(specs())
            .unwrap()
            .with_check(force_order)
            .unwrap()
    }

    #[test]
    fn range_error_message_names_param_value_and_range() {
        let s = ParamSpec::double("kp", 100.0, 0.0..=1e6, "gain");
        let e = s.validate(&ParamValue::Int(-3)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "parameter `kp` = -3 is outside the allowed range [0, 1000000]"
        );
    }

    #[test]
    fn int_accepted_for_double_and_nonfinite_rejected() {
        let s = ParamSpec::double("kp", 1.0, 0.0..=10.0, "");
        assert_eq!(
            s.validate(&ParamValue::Int(5)).unwrap(),
            ParamValue::Double(5.0)
        );
        assert!(matches!(
            s.validate(&ParamValue::Double(f64::NAN)),
            Err(ParamError::NotFinite { .. })
        ));
        let a = ParamSpec::double_array("q", vec![], None, -1.0..=1.0, "");
        assert_eq!(
            a.validate(&ParamValue::IntArray(vec![1, 0])).unwrap(),
            ParamValue::DoubleArray(vec![1.0, 0.0])
        );
        let e = a
            .validate(&ParamValue::DoubleArray(vec![0.0, f64::INFINITY]))
            .unwrap_err();
        assert!(e.to_string().contains("q[1]"), "{e}");
        assert!(matches!(
            s.validate(&ParamValue::Str("x".into())),
            Err(ParamError::WrongType {
                got: "string",
                expected: "double",
                ..
            })
        ));
    }

    #[test]
    fn array_length_and_element_range() {
        let a = ParamSpec::double_array("q_home", vec![0.0; 3], Some(3), -1.0..=1.0, "");
        assert!(matches!(
            a.validate(&ParamValue::DoubleArray(vec![0.0; 2])),
            Err(ParamError::WrongLength {
                len: 2,
                expected: 3,
                ..
            })
        ));
        let e = a
            .validate(&ParamValue::DoubleArray(vec![0.0, 2.0, 0.0]))
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "parameter `q_home`[1] = 2 is outside the allowed range [-1, 1]"
        );
    }

    #[test]
    fn bad_default_and_duplicates_rejected() {
        let e = ParamTable::new(vec![ParamSpec::double("kp", -1.0, 0.0..=1.0, "")]).unwrap_err();
        assert!(matches!(e, ParamError::BadDefault { .. }));
        let e = ParamTable::new(vec![
            ParamSpec::bool("a", true, ""),
            ParamSpec::bool("a", true, ""),
        ])
        .unwrap_err();
        assert!(matches!(e, ParamError::Duplicate { .. }));
    }

    #[test]
    fn try_set_validates_and_changes_nothing_on_failure() {
        let mut t = table();
        t.try_set("kp", ParamValue::Int(250)).unwrap();
        assert_eq!(t.get_f64("kp").unwrap(), 250.0);
        assert!(t.try_set("kp", ParamValue::Double(-1.0)).is_err());
        assert_eq!(t.get_f64("kp").unwrap(), 250.0);
        let e = t.try_set("n_modules", ParamValue::Int(5)).unwrap_err();
        assert!(matches!(e, ParamError::ReadOnly { .. }));
        assert!(e.to_string().contains("read-only"));
        assert_eq!(t.get_i64("n_modules").unwrap(), 4);
        assert!(matches!(
            t.try_set("mode", ParamValue::Str("velocity".into())),
            Err(ParamError::NotAllowed { .. })
        ));
        assert_eq!(t.get_str("mode").unwrap(), "position");
    }

    #[test]
    fn cross_field_check_refuses_and_rolls_back() {
        let mut t = table();
        let e = t
            .try_set("force_min", ParamValue::Double(20.0))
            .unwrap_err();
        assert!(matches!(e, ParamError::Check { .. }));
        assert_eq!(t.get_f64("force_min").unwrap(), 0.0);
        // atomically moving both is fine
        t.try_set_many(&[
            ("force_max".into(), 30.0.into()),
            ("force_min".into(), 20.0.into()),
        ])
        .unwrap();
        assert_eq!(
            (
                t.get_f64("force_min").unwrap(),
                t.get_f64("force_max").unwrap()
            ),
            (20.0, 30.0)
        );
        // a failing batch changes nothing
        assert!(t
            .try_set_many(&[
                ("force_max".into(), 50.0.into()),
                ("force_min".into(), 60.0.into())
            ])
            .is_err());
        assert_eq!(
            (
                t.get_f64("force_min").unwrap(),
                t.get_f64("force_max").unwrap()
            ),
            (20.0, 30.0)
        );
    }

    #[test]
    fn unknown_name_suggests() {
        let mut t = table();
        let e = t.try_set("kpp", ParamValue::Double(1.0)).unwrap_err();
        assert_eq!(
            e,
            ParamError::Unknown {
                name: "kpp".into(),
                node: "(unnamed)".into(),
                suggestion: Some("kp".into())
            }
        );
        assert!(e.to_string().contains("did you mean `kp`"), "{e}");
        let e = t.try_set("zzzzzzzz", ParamValue::Double(1.0)).unwrap_err();
        assert!(!e.to_string().contains("did you mean"), "{e}");
        assert_eq!(
            suggest("kd", ["gains.kd", "kp_x"].into_iter()),
            Some("gains.kd".into())
        );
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

    #[test]
    fn ros2_client_round_trip() {
        let vals = [
            ParamValue::Bool(true),
            ParamValue::Int(-7),
            ParamValue::Double(0.5),
            ParamValue::Str("x".into()),
            ParamValue::BoolArray(vec![true]),
            ParamValue::IntArray(vec![1, 2]),
            ParamValue::DoubleArray(vec![1.5]),
            ParamValue::StrArray(vec!["a".into()]),
        ];
        for v in vals {
            let r: ros2_client::ParameterValue = v.clone().into();
            assert_eq!(ParamValue::try_from(r).unwrap(), v);
        }
        assert!(ParamValue::try_from(ros2_client::ParameterValue::NotSet).is_err());
    }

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
