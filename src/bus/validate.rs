//! Input validation in one place for every controller: a `sensor_msgs/JointState` becomes fixed-size arrays
//! ordered by the expected actuator names, or is rejected (then dropped and counted by the caller).
//! Non-finite values, wrong sizes, unknown or missing names are all rejected: bad input never reaches a
//! controller, and so never an actuator.

use crate::bus::msgs::JointState;
use thiserror::Error;

/// Why an input message was dropped.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum InputError {
    /// A field has the wrong number of entries.
    #[error("`{field}` has {got} entries, expected {want}")]
    WrongSize {
        /// Field name.
        field: &'static str,
        /// Entries received.
        got: usize,
        /// Entries expected.
        want: usize,
    },
    /// A value is NaN or infinite.
    #[error("`{field}[{index}]` is not finite ({value})")]
    NonFinite {
        /// Field name.
        field: &'static str,
        /// Index in the message.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A joint name is not one of ours (or repeated).
    #[error("joint name `{name}` is not one of {expected:?} (or appears twice)")]
    UnknownName {
        /// Name received.
        name: String,
        /// Names expected.
        expected: Vec<String>,
    },
}

/// Which JointState fields an input needs.
#[derive(Clone, Copy, Debug)]
pub struct Fields {
    /// `position` required.
    pub position: bool,
    /// `velocity` required.
    pub velocity: bool,
    /// `effort` required.
    pub effort: bool,
}

impl Fields {
    /// Actuator states: position, velocity and effort.
    pub const STATE: Fields = Fields {
        position: true,
        velocity: true,
        effort: true,
    };
    /// Effort commands.
    pub const EFFORT: Fields = Fields {
        position: false,
        velocity: false,
        effort: true,
    };
}

/// A validated JointState, reordered to the expected names. Fields not required are zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointArrays<const N: usize> {
    /// Positions.
    pub position: [f64; N],
    /// Velocities.
    pub velocity: [f64; N],
    /// Efforts.
    pub effort: [f64; N],
}

impl<const N: usize> Default for JointArrays<N> {
    fn default() -> Self {
        JointArrays {
            position: [0.0; N],
            velocity: [0.0; N],
            effort: [0.0; N],
        }
    }
}

/// Validate a JointState against the expected names (any order; an empty `name` list means the expected
/// order) and required fields.
pub fn joint_state<const N: usize>(
    msg: &JointState,
    names: &[&str; N],
    need: Fields,
) -> Result<JointArrays<N>, InputError> {
    // map message index -> our index
    let mut order = [0usize; N];
    if msg.name.is_empty() {
        for (i, o) in order.iter_mut().enumerate() {
            *o = i;
        }
    } else {
        if msg.name.len() != N {
            return Err(InputError::WrongSize {
                field: "name",
                got: msg.name.len(),
                want: N,
            });
        }
        let mut seen = [false; N];
        for (k, n) in msg.name.iter().enumerate() {
            match names.iter().position(|e| e == n) {
                Some(i) if !seen[i] => {
                    seen[i] = true;
                    order[k] = i;
                }
                _ => {
                    return Err(InputError::UnknownName {
                        name: n.clone(),
                        expected: names.iter().map(|s| s.to_string()).collect(),
                    })
                }
            }
        }
    }
    let mut out = JointArrays::<N>::default();
    let fill = |field: &'static str, src: &[f64], dst: &mut [f64; N], required: bool| {
        if !required {
            return Ok(());
        }
        if src.len() != N {
            return Err(InputError::WrongSize {
                field,
                got: src.len(),
                want: N,
            });
        }
        for (k, v) in src.iter().enumerate() {
            if !v.is_finite() {
                return Err(InputError::NonFinite {
                    field,
                    index: k,
                    value: *v,
                });
            }
            dst[order[k]] = *v;
        }
        Ok(())
    };
    fill("position", &msg.position, &mut out.position, need.position)?;
    fill("velocity", &msg.velocity, &mut out.velocity, need.velocity)?;
    fill("effort", &msg.effort, &mut out.effort, need.effort)?;
    Ok(out)
}

/// Expected actuator names for inputs whose size is only known at run time (e.g. the 3n legs of the truss snake):
/// the names in order and a name → index map, built once.
#[derive(Clone, Debug)]
pub struct NameIndex {
    names: Vec<String>,
    index: std::collections::HashMap<String, usize>,
}

impl NameIndex {
    /// Index the names (in the order the arrays are wanted).
    pub fn new(names: Vec<String>) -> Self {
        let index = names
            .iter()
            .enumerate()
            .map(|(i, n)| (n.clone(), i))
            .collect();
        NameIndex { names, index }
    }
    /// The names, in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }
    /// Number of names.
    pub fn len(&self) -> usize {
        self.names.len()
    }
    /// No names at all.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
    fn summary(&self) -> Vec<String> {
        match self.names.len() {
            0..=8 => self.names.clone(),
            n => vec![
                self.names[0].clone(),
                format!("… ({n} names) …"),
                self.names[n - 1].clone(),
            ],
        }
    }
}

/// [`joint_state`] for a run-time number of actuators: validates `msg` against `names` and the required fields and
/// writes the fields, reordered to `names`, into `position`/`velocity`/`effort` (each `names.len()` long; fields not
/// required are left untouched). On error nothing is guaranteed about the outputs: the caller drops the message.
/// The same rules as [`joint_state`]: non-finite values, wrong sizes, unknown or repeated names are rejected.
pub fn joint_state_dyn(
    msg: &JointState,
    names: &NameIndex,
    need: Fields,
    position: &mut [f64],
    velocity: &mut [f64],
    effort: &mut [f64],
    order: &mut Vec<usize>,
) -> Result<(), InputError> {
    let n = names.len();
    order.clear();
    if msg.name.is_empty() || msg.name.iter().zip(&names.names).all(|(a, b)| a == b) {
        if !msg.name.is_empty() && msg.name.len() != n {
            return Err(InputError::WrongSize {
                field: "name",
                got: msg.name.len(),
                want: n,
            });
        }
        order.extend(0..n);
    } else {
        if msg.name.len() != n {
            return Err(InputError::WrongSize {
                field: "name",
                got: msg.name.len(),
                want: n,
            });
        }
        let mut seen = vec![false; n];
        for name in &msg.name {
            match names.index.get(name) {
                Some(&i) if !seen[i] => {
                    seen[i] = true;
                    order.push(i);
                }
                _ => {
                    return Err(InputError::UnknownName {
                        name: name.clone(),
                        expected: names.summary(),
                    })
                }
            }
        }
    }
    let fill = |field: &'static str, src: &[f64], dst: &mut [f64], required: bool| {
        if !required {
            return Ok(());
        }
        if src.len() != n || dst.len() != n {
            return Err(InputError::WrongSize {
                field,
                got: src.len(),
                want: n,
            });
        }
        if let Some(k) = src.iter().position(|v| !v.is_finite()) {
            return Err(InputError::NonFinite {
                field,
                index: k,
                value: src[k],
            });
        }
        for (k, v) in src.iter().enumerate() {
            dst[order[k]] = *v;
        }
        Ok(())
    };
    fill("position", &msg.position, position, need.position)?;
    fill("velocity", &msg.velocity, velocity, need.velocity)?;
    fill("effort", &msg.effort, effort, need.effort)?;
    Ok(())
}

/// Reject a fixed-size array with a non-finite entry.
pub fn finite<const N: usize>(field: &'static str, v: &[f64; N]) -> Result<(), InputError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(InputError::NonFinite {
            field,
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn js(names: &[&str], p: &[f64], v: &[f64], e: &[f64]) -> JointState {
        JointState {
            name: names.iter().map(|s| s.to_string()).collect(),
            position: p.to_vec(),
            velocity: v.to_vec(),
            effort: e.to_vec(),
            ..Default::default()
        }
    }
    const N: [&str; 2] = ["a", "b"];

    #[test]
    fn reorders_by_name() {
        let m = js(&["b", "a"], &[2.0, 1.0], &[20.0, 10.0], &[200.0, 100.0]);
        let j = joint_state(&m, &N, Fields::STATE).unwrap();
        assert_eq!(j.position, [1.0, 2.0]);
        assert_eq!(j.velocity, [10.0, 20.0]);
        assert_eq!(j.effort, [100.0, 200.0]);
    }

    #[test]
    fn rejects_nan_inf_size_and_names() {
        let ok = js(&["a", "b"], &[1.0, 2.0], &[0.0, 0.0], &[0.0, 0.0]);
        assert!(joint_state(&ok, &N, Fields::STATE).is_ok());
        let nan = js(&["a", "b"], &[1.0, f64::NAN], &[0.0, 0.0], &[0.0, 0.0]);
        assert!(matches!(
            joint_state(&nan, &N, Fields::STATE),
            Err(InputError::NonFinite {
                field: "position",
                index: 1,
                ..
            })
        ));
        let inf = js(&["a", "b"], &[1.0, 2.0], &[0.0, 0.0], &[f64::INFINITY, 0.0]);
        assert!(matches!(
            joint_state(&inf, &N, Fields::STATE),
            Err(InputError::NonFinite {
                field: "effort",
                ..
            })
        ));
        let short = js(&["a", "b"], &[1.0], &[0.0, 0.0], &[0.0, 0.0]);
        assert!(matches!(
            joint_state(&short, &N, Fields::STATE),
            Err(InputError::WrongSize {
                field: "position",
                got: 1,
                want: 2
            })
        ));
        let dup = js(&["a", "a"], &[1.0, 2.0], &[0.0, 0.0], &[0.0, 0.0]);
        assert!(matches!(
            joint_state(&dup, &N, Fields::STATE),
            Err(InputError::UnknownName { .. })
        ));
        let other = js(&["a", "c"], &[1.0, 2.0], &[0.0, 0.0], &[0.0, 0.0]);
        assert!(joint_state(&other, &N, Fields::STATE).is_err());
        // effort-only commands ignore empty position/velocity but still check effort
        let cmd = js(&["a", "b"], &[], &[], &[1.0, f64::NAN]);
        assert!(joint_state(&cmd, &N, Fields::EFFORT).is_err());
        let cmd = js(&["a", "b"], &[], &[], &[1.0, 2.0]);
        assert_eq!(
            joint_state(&cmd, &N, Fields::EFFORT).unwrap().effort,
            [1.0, 2.0]
        );
    }

    #[test]
    fn run_time_names_reorder_and_reject() {
        let idx = NameIndex::new(vec!["a".into(), "b".into(), "c".into()]);
        let (mut p, mut v, mut e, mut o) = ([0.0; 3], [0.0; 3], [0.0; 3], vec![]);
        let m = js(&["c", "a", "b"], &[], &[], &[3.0, 1.0, 2.0]);
        joint_state_dyn(&m, &idx, Fields::EFFORT, &mut p, &mut v, &mut e, &mut o).unwrap();
        assert_eq!(e, [1.0, 2.0, 3.0]);
        let m = js(&[], &[], &[], &[4.0, 5.0, 6.0]);
        joint_state_dyn(&m, &idx, Fields::EFFORT, &mut p, &mut v, &mut e, &mut o).unwrap();
        assert_eq!(e, [4.0, 5.0, 6.0]);
        for bad in [
            js(&["a", "b", "c"], &[], &[], &[1.0, f64::NAN, 2.0]),
            js(&["a", "b"], &[], &[], &[1.0, 2.0]),
            js(&["a", "b", "c"], &[], &[], &[1.0, 2.0]),
            js(&["a", "b", "x"], &[], &[], &[1.0, 2.0, 3.0]),
            js(&["a", "a", "b"], &[], &[], &[1.0, 2.0, 3.0]),
        ] {
            assert!(
                joint_state_dyn(&bad, &idx, Fields::EFFORT, &mut p, &mut v, &mut e, &mut o)
                    .is_err(),
                "{bad:?}"
            );
        }
    }
}
