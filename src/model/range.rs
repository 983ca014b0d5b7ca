//! The one range error of every model, controller and plant: a parameter or input that is not finite or lies
//! outside its allowed range, named with its value and the range (DESIGN.md: config errors name the field and
//! the allowed range). The models' own error types wrap it (`ShoulderModelError::Range`, `RodError::Range`,
//! `DamperError::Range`, `SnakeError::Range`), so a range error reads the same wherever it comes from.

/// `field` = `value` is not finite or outside `[min, max]`.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("`{field}` = {value} is outside the allowed range [{min}, {max}]")]
pub struct RangeError {
    /// Parameter or input name (e.g. `geometry.la`).
    pub field: &'static str,
    /// The offending value (SI units).
    pub value: f64,
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
}

/// `Ok` if `value` is finite and in `[min, max]`, else a [`RangeError`] naming `field`.
pub fn check_range(field: &'static str, value: f64, min: f64, max: f64) -> Result<(), RangeError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(RangeError {
            field,
            value,
            min,
            max,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_field_value_and_range_and_refuses_non_finite() {
        assert!(check_range("a", 1.0, 0.0, 1.0).is_ok());
        assert!(check_range("a", 0.0, 0.0, 1.0).is_ok());
        let e = check_range("geometry.la", 1.5, 0.0, 1.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "`geometry.la` = 1.5 is outside the allowed range [0, 1]"
        );
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(check_range("a", bad, f64::MIN, f64::MAX).is_err());
        }
    }
}
