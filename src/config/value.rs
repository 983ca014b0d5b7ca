//! A parameter value ([`ParamValue`]): the ROS 2 `ParameterValue` types without `NotSet` and `ByteArray`.

use std::fmt;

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
