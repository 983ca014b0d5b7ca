//! The parameter services of a node: its validated table ([`SharedParams`]) behind ros2-client's standard
//! parameter services (`~/list_parameters`, `~/get_parameters`, `~/set_parameters`, ..., and the
//! `/parameter_events` they publish): every set is validated against the specs and the cross-field checks before
//! anything changes.

use crate::config::{ParamTable, ParamValue};
use ros2_client::NodeOptions;
use std::sync::{Arc, Mutex};

/// What runs after an accepted parameter set (on the thread of the parameter service).
pub type SetHook = Box<dyn Fn(&ParamTable) + Send + Sync>;

/// Parameters shared between the parameter services (tokio side) and the loop thread.
///
/// Sets are validated against the specs and the cross-field checks before anything changes; a successful set
/// runs the set hook (the runner's: it reads the node's typed parameter
/// struct there, on the tokio thread, and hands it to the loop thread).
pub struct SharedParams {
    table: Mutex<ParamTable>,
    on_set: std::sync::OnceLock<SetHook>,
}

impl SharedParams {
    /// Parameters with these values.
    pub fn new(table: ParamTable) -> Self {
        SharedParams {
            table: Mutex::new(table),
            on_set: std::sync::OnceLock::new(),
        }
    }
    /// Blocking access (start-up, tokio tasks).
    pub fn read<R>(&self, f: impl FnOnce(&ParamTable) -> R) -> R {
        f(&self.table.lock().unwrap_or_else(|e| e.into_inner()))
    }
    /// Installs the hook run after every accepted set (once).
    pub fn on_set(&self, hook: SetHook) {
        let _ = self.on_set.set(hook);
    }
    /// Validate a set on a copy of the table (nothing changes). Setting the current value is always accepted
    /// (ros2-client re-validates the declared values when the node is created, read-only ones included).
    fn check(&self, name: &str, value: ParamValue) -> Result<(), String> {
        if self.read(|t| t.get(name).map(|v| *v == value).unwrap_or(false)) {
            return Ok(());
        }
        let mut copy = self.read(|t| t.clone());
        copy.try_set(name, value).map_err(|e| e.to_string())
    }
    /// Validate and apply a set.
    pub fn set(&self, name: &str, value: ParamValue) -> Result<(), String> {
        let mut t = self.table.lock().unwrap_or_else(|e| e.into_inner());
        if t.get(name).map(|v| *v == value).unwrap_or(false) {
            return Ok(());
        }
        t.try_set(name, value).map_err(|e| e.to_string())?;
        if let Some(h) = self.on_set.get() {
            h(&t);
        }
        Ok(())
    }
}

impl SharedParams {
    /// `options` with the parameter services started, every parameter of the table declared at its current
    /// value, and each set validated and applied through this table ([`set`](Self::set)).
    pub fn serve(self: &Arc<Self>, options: NodeOptions) -> NodeOptions {
        let mut options = options.start_parameter_services(true);
        for (pname, value) in self.read(|t| {
            t.iter()
                .map(|(s, v)| (s.name.clone(), v.clone()))
                .collect::<Vec<_>>()
        }) {
            options = options.declare_parameter(&pname, value.into());
        }
        let v = self.clone();
        let a = self.clone();
        options
            .parameter_validator(Box::new(move |n, val| v.check(n, to_param(n, val)?)))
            .parameter_set_action(Box::new(move |n, val| a.set(n, to_param(n, val)?)))
    }
}

fn to_param(name: &str, v: &ros2_client::ParameterValue) -> Result<ParamValue, String> {
    ParamValue::try_from(v.clone())
        .map_err(|_| format!("parameter `{name}` cannot be unset (NOT_SET)"))
}
