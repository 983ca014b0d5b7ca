//! The wire side of a parameter value: [`ParamValue`] ⇄ ros2-client's `rcl_interfaces/msg/ParameterValue`.

use crate::config::ParamValue;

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
