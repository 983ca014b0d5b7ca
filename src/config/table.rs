//! The declared parameters of one node and their current values ([`ParamTable`]): every change validated
//! against the specs and the cross-field checks, and all-or-nothing.
//!
//! The start-up values (ROS parameter files, `-p` overrides) are read by `crate::bus::params` and applied here
//! ([`ParamTable::apply_values`]; `ParamTable::apply_startup` there does both).

use super::error::ParamError;
use super::spec::ParamSpec;
use super::value::ParamValue;
use std::collections::HashMap;
use std::path::PathBuf;

/// One start-up value of a parameter: from a parameter file (`file`) or the command line (`None`).
#[derive(Debug, Clone, PartialEq)]
pub struct StartupValue {
    /// The parameter name.
    pub name: String,
    /// Its value.
    pub value: ParamValue,
    /// The file it came from, if any (named in the errors about it).
    pub file: Option<PathBuf>,
    /// From a section shared by every node (a `/**` wildcard): skipped when this node does not declare it.
    pub shared: bool,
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

    /// Applies start-up values in order (later ones win), read-only parameters included, then the cross-field
    /// checks; on any error the table is unchanged. A name this node does not declare is an error (with a "did
    /// you mean"), unless the value came from a section shared by every node ([`StartupValue::shared`]: it is
    /// skipped). An error about a value from a file names the file. `values` is read lazily, so an error in it
    /// (a file that cannot be read) is returned where it occurs. `node_fqn` (e.g. `/robot/shoulder_controller`)
    /// names the node in the errors from here on.
    pub fn apply_values(
        &mut self,
        node_fqn: &str,
        values: impl IntoIterator<Item = Result<StartupValue, ParamError>>,
    ) -> Result<(), ParamError> {
        let mut next = self.clone();
        next.node = node_fqn.to_string();
        for v in values {
            let StartupValue {
                name,
                value,
                file,
                shared,
            } = v?;
            let in_file = |e: ParamError| match &file {
                Some(f) => ParamError::InFile {
                    file: f.clone(),
                    source: Box::new(e),
                },
                None => e,
            };
            let Some(&i) = next.index.get(&name) else {
                if shared {
                    log::debug!(
                        "{}: skipping `{name}` (not a parameter of {node_fqn})",
                        file.as_deref()
                            .map_or("".into(), |f| f.display().to_string())
                    );
                    continue;
                }
                return Err(in_file(next.unknown(&name)));
            };
            next.values[i] = next.specs[i].validate(&value).map_err(in_file)?;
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
}
