//! The declaration of one parameter ([`ParamSpec`]: name, type and range ([`ParamKind`]), default, description,
//! read-only flag) and the check of a value against it ([`ParamSpec::validate`]: type, range, length, finiteness).

use super::error::ParamError;
use super::value::ParamValue;
use std::ops::RangeInclusive;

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
    /// Default value; must satisfy `kind` (checked by [`crate::config::ParamTable::new`]).
    pub default: ParamValue,
    /// Human description with units, shown by `ros2 param describe`.
    pub description: String,
    /// If true, the value can be set at start-up only, never by [`crate::config::ParamTable::try_set`].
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ParamTable;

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
}
