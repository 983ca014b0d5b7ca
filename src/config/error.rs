//! The configuration errors: [`ConfigError`] (a field, its value, what is allowed: what every config check
//! returns) and [`ParamError`] (everything that can go wrong with a node's parameters, a `ConfigError` among
//! them).

use std::fmt::Display;
use std::path::PathBuf;

/// A configuration value that is not allowed: which field, its value, and what is allowed — the one error type
/// a configuration check returns (a node's parameters, a controller's or a plant's config), so every such error
/// reads the same: "`field` = value: allowed ...".
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{field}` = {value}: allowed {allowed}")]
pub struct ConfigError {
    /// The field (a parameter name, dotted for a group: `geometry.la`).
    pub field: String,
    /// The offending value, formatted.
    pub value: String,
    /// What is allowed, in words (`[0, 1]`, `one of ["pd", "computed_torque"]`, `below force_max = 10`).
    pub allowed: String,
}

impl ConfigError {
    /// `field` = `value`: allowed `allowed`.
    pub fn new(field: impl Into<String>, value: impl Display, allowed: impl Into<String>) -> Self {
        ConfigError {
            field: field.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }

    /// A number outside the inclusive range `[min, max]` (or not finite).
    pub fn range(field: impl Into<String>, value: f64, min: f64, max: f64) -> Self {
        Self::new(field, value, format!("[{min}, {max}]"))
    }

    /// A name that is not one of `allowed`.
    pub fn one_of(field: impl Into<String>, value: &str, allowed: &[&str]) -> Self {
        Self::new(field, format!("{value:?}"), format!("one of {allowed:?}"))
    }
}

/// `Ok` if `value` is finite and in `[min, max]`, else a [`ConfigError::range`] naming `field`.
pub fn check_range(field: &str, value: f64, min: f64, max: f64) -> Result<(), ConfigError> {
    if value.is_finite() && (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(ConfigError::range(field, value, min, max))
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
    /// A configuration value not allowed ([`ConfigError`]: a config struct's own check, a named choice).
    #[error("parameter {0}")]
    Config(#[from] ConfigError),
    /// A value in a parameter file is invalid; wraps the validation error with the file it came from.
    #[error("parameter file {}: {source}", file.display())]
    InFile {
        /// The file.
        file: PathBuf,
        /// The validation error.
        source: Box<ParamError>,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_error_names_field_value_and_what_is_allowed() {
        assert!(check_range("geometry.la", 1.0, 0.0, 1.0).is_ok());
        assert!(check_range("geometry.la", 0.0, 0.0, 1.0).is_ok());
        let e = check_range("geometry.la", 1.5, 0.0, 1.0).unwrap_err();
        assert_eq!(e.to_string(), "`geometry.la` = 1.5: allowed [0, 1]");
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(check_range("a", bad, f64::MIN, f64::MAX).is_err(), "{bad}");
        }
        let e = ConfigError::one_of("law", "pid", &["pd", "computed_torque"]);
        assert_eq!(
            e.to_string(),
            "`law` = \"pid\": allowed one of [\"pd\", \"computed_torque\"]"
        );
        // as a parameter error it names the parameter
        let p: ParamError = e.into();
        assert_eq!(
            p.to_string(),
            "parameter `law` = \"pid\": allowed one of [\"pd\", \"computed_torque\"]"
        );
    }
}
