//! The runner's standard parameters of a node, by its [`Role`]: a controller's ([`ControllerStd`]: rate,
//! trigger, sim time, watchdog, `enabled`, autostart), a fake-hardware plant's ([`PlantStd`]: rate, command
//! timeout, lock-step, simulated disconnect, autostart) and a setpoint source's ([`SourceStd`]). Each name is
//! written once, here; the runner declares them before the node's own ([`crate::bus::runner::specs_of`]).

use crate::config::{DeclaredParams, ParamError, ParamSpec, ParamTable};
use crate::{declare_params, named_enum};
use std::time::Duration;

named_enum! {
    /// When a controller runs in real time.
    pub enum Trigger {
        /// On the wall-clock timer at `rate_hz`.
        Timer = "timer",
        /// When a fresh actuator state arrives: one cycle per state. The timer is kept as the watchdog: when the
        /// latest state turns stale (`state_timeout`), cycles run at `rate_hz` (the safe command).
        OnState = "on_state",
    }
}

declare_params! {
    /// The standard parameters of every controller (the runner's part).
    pub struct ControllerStd {
        #[ro] rate_hz: f64 [1.0, 10000.0] = 1000.0, "control rate, Hz (under sim time: the period of a step)";
        #[ro] use_sim_time: bool = false, "follow the lock-step fake hardware's sim time: one cycle per received step, stamps and timeouts in sim time (start-up only)";
        #[ro] trigger: Trigger = Trigger::OnState, "real time: `on_state` runs a cycle when a fresh actuator state arrives (the timer at rate_hz kept as a watchdog), `timer` on the timer alone";
        enabled: bool = true, "false = the safe command";
        state_timeout: f64 [0.001, 1.0] = 0.02, "age of actuator states that trips the watchdog, s";
        #[ro] autostart: bool = true, "come up active (true) or unconfigured, writing the safe command until lifecycle transitions `configure` and `activate` (~/change_state) arrive (false) (start-up only)";
    }
}

declare_params! {
    /// The standard parameters of every fake-hardware plant (the runner's part).
    pub struct PlantStd {
        #[ro] rate_hz: f64 [1.0, 10000.0] = 1000.0, "publish rate = integration period, Hz";
        command_timeout: f64 [0.001, 10.0] = 0.05, "age of a command after which the zero command is applied, s";
        #[ro] lockstep: bool = false, "lock-step simulation: publish /clock, advance one period only on the command stamped with the current step (controllers with use_sim_time: true follow it); false = real time";
        #[ro] lockstep_timeout: f64 [0.001, 60.0] = 0.1, "lock-step: wall time to wait for a step's command before re-sending the step (counted in /diagnostics `lockstep_timeouts`; sim time does not advance meanwhile), s";
        simulate_disconnect: bool = false, "stop publishing actuator states (fault injection)";
        #[ro] autostart: bool = true, "come up active (true) or unconfigured, braked until lifecycle transitions `configure` and `activate` (~/change_state) arrive (false) (start-up only)";
    }
}

declare_params! {
    /// The standard parameters of a setpoint source (the runner's part).
    pub struct SourceStd {
        #[ro] rate_hz: f64 [1.0, 10000.0] = 1000.0, "publish rate, Hz";
        #[ro] use_sim_time: bool = false, "one cycle per /clock step of the lock-step hardware, stamped with it (start-up only)";
        #[ro] autostart: bool = true, "come up active (true) or unconfigured, publishing nothing until lifecycle transitions `configure` and `activate` (~/change_state) arrive (false) (start-up only)";
    }
}

/// What a node does with its cycles, and so which standard parameters the runner declares for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// A controller: a state input with a watchdog, a command output with a safe command ([`ControllerStd`]).
    Controller,
    /// A fake-hardware plant named here (the `plant` parameter of `fake_hardware`): a command input with a
    /// timeout, states out, lock-step capable ([`PlantStd`]).
    Plant(&'static str),
    /// A setpoint source on a timer or on `/clock` ([`SourceStd`]).
    Source,
}

/// The runner's parameters of a node, by role.
#[derive(Debug, Clone, PartialEq)]
pub enum Std {
    /// See [`ControllerStd`].
    Controller(ControllerStd),
    /// See [`PlantStd`].
    Plant(PlantStd),
    /// See [`SourceStd`].
    Source(SourceStd),
}

impl Std {
    pub(super) fn specs(role: Role) -> Vec<ParamSpec> {
        match role {
            Role::Controller => ControllerStd::specs(),
            Role::Plant(name) => {
                let mut v = vec![ParamSpec::string(
                    "plant",
                    name,
                    &[name],
                    "which plant this fake_hardware simulates (start-up only)",
                )
                .read_only()];
                v.extend(PlantStd::specs());
                v
            }
            Role::Source => SourceStd::specs(),
        }
    }
    pub(super) fn read(role: Role, t: &ParamTable) -> Result<Std, ParamError> {
        Ok(match role {
            Role::Controller => Std::Controller(ControllerStd::read("", t)?),
            Role::Plant(_) => Std::Plant(PlantStd::read("", t)?),
            Role::Source => Std::Source(SourceStd::read("", t)?),
        })
    }
    /// The loop rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        match self {
            Std::Controller(s) => s.rate_hz,
            Std::Plant(s) => s.rate_hz,
            Std::Source(s) => s.rate_hz,
        }
    }
    /// Whether the node comes up active (`autostart`).
    pub fn autostart(&self) -> bool {
        match self {
            Std::Controller(s) => s.autostart,
            Std::Plant(s) => s.autostart,
            Std::Source(s) => s.autostart,
        }
    }
    /// Sim time: a controller or source with `use_sim_time`, a plant in lock-step.
    pub fn sim(&self) -> bool {
        match self {
            Std::Controller(s) => s.use_sim_time,
            Std::Plant(s) => s.lockstep,
            Std::Source(s) => s.use_sim_time,
        }
    }
    /// The age at which a controller's state input trips its watchdog (`state_timeout`); 20 ms for the others
    /// (the on_state trigger's stale wake-up of a node without one).
    pub fn state_timeout(&self) -> Duration {
        match self {
            Std::Controller(c) => Duration::from_secs_f64(c.state_timeout),
            _ => Duration::from_millis(20),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ParamValue;

    /// Each role's standard parameters are declared once and read back; a fake-hardware node names its plant in
    /// a read-only `plant` parameter that allows that plant only.
    #[test]
    fn each_role_declares_its_standard_parameters() {
        for role in [Role::Controller, Role::Plant("snake"), Role::Source] {
            let t = ParamTable::new(Std::specs(role)).unwrap();
            let std = Std::read(role, &t).unwrap();
            assert_eq!(std.rate_hz(), 1000.0, "{role:?}");
            assert!(std.autostart() && !std.sim(), "{role:?}");
        }
        let mut t = ParamTable::new(Std::specs(Role::Plant("snake"))).unwrap();
        assert_eq!(t.get_str("plant").unwrap(), "snake");
        assert!(t.spec("plant").unwrap().read_only);
        assert!(t
            .apply_values(
                "/hw",
                [Ok(crate::config::StartupValue {
                    name: "plant".into(),
                    value: ParamValue::Str("rod".into()),
                    file: None,
                    shared: false,
                })]
            )
            .is_err());
    }

    /// A controller's watchdog trips at its `state_timeout`; lock-step or sim time makes the node's clock sim
    /// time.
    #[test]
    fn the_watchdog_and_the_clock_come_from_the_parameters() {
        let mut t = ParamTable::new(Std::specs(Role::Controller)).unwrap();
        t.try_set("state_timeout", ParamValue::Double(0.05))
            .unwrap();
        let std = Std::read(Role::Controller, &t).unwrap();
        assert_eq!(std.state_timeout(), Duration::from_millis(50));
        let mut p = PlantStd::defaults();
        p.lockstep = true;
        assert!(Std::Plant(p).sim());
        assert_eq!(
            Std::Source(SourceStd::defaults()).state_timeout(),
            Duration::from_millis(20)
        );
    }
}
