//! The modes of a node ([`Mode`]): named (the wire's `mode_name`, `/diagnostics` `mode`), with a wire code, a
//! diagnostic level and whether the mode is a fault; declared for a node's mode enum with
//! [`node_modes!`](crate::node_modes). A plant's modes ([`PlantMode`]) are declared here.

use crate::bus::msgs::plant_mode;
use crate::config::NamedEnum;
use crate::sim::PlantMode;

/// The modes of a node: named (the wire's `mode_name`, `/diagnostics` `mode`), with a wire code and what each
/// means for the node's diagnostic level.
pub trait Mode: NamedEnum + Send + Sync {
    /// The code on the wire (`*_mode` constants of [`crate::bus::msgs`]).
    fn code(self) -> u8;
    /// The diagnostic level (`diag_level::*`) of this mode; OK by default.
    fn level(self) -> u8 {
        crate::bus::msgs::diag_level::OK
    }
    /// The one-line `/diagnostics` message of this mode; its name by default.
    fn message(self) -> &'static str {
        self.name()
    }
    /// A fault state (the safe command because of a stale or bad input): counted in `safe_cycles`.
    fn is_fault(self) -> bool {
        false
    }
    /// The mode with wire code `code`.
    fn from_code(code: u8) -> Option<Self> {
        Self::ALL.iter().copied().find(|m| m.code() == code)
    }
}

/// Implements [`NamedEnum`] and [`Mode`] for a node's mode enum (defined in `control/` or `sim/`, which know
/// nothing of the wire): per variant its wire code, name, diagnostic level (`OK`, `WARN`, `ERROR`), message, and
/// `fault` if it is a fault state (counted in `safe_cycles`).
/// ```ignore
/// node_modes!(ShoulderLoopMode {
///     Safe = (3, "safe", WARN, "safe command: actuator states stale or invalid", fault),
///     ...
/// });
/// ```
#[macro_export]
macro_rules! node_modes {
    ($t:ident { $($v:ident = ($code:expr, $name:literal, $level:ident, $msg:literal $(, $fault:ident)?)),+ $(,)? }) => {
        impl $crate::config::declared::NamedEnum for $t {
            const ALL: &'static [Self] = &[$($t::$v),+];
            fn name(self) -> &'static str {
                match self { $($t::$v => $name),+ }
            }
        }
        impl $crate::bus::runner::mode::Mode for $t {
            fn code(self) -> u8 {
                match self { $($t::$v => $code),+ }
            }
            fn level(self) -> u8 {
                match self { $($t::$v => $crate::bus::msgs::diag_level::$level),+ }
            }
            fn message(self) -> &'static str {
                match self { $($t::$v => $msg),+ }
            }
            fn is_fault(self) -> bool {
                match self { $($t::$v => $crate::node_modes!(@fault $($fault)?)),+ }
            }
        }
    };
    (@fault fault) => { true };
    (@fault) => { false };
}

node_modes!(PlantMode {
    Running = (plant_mode::RUNNING, "running", OK, "running"),
    Disconnected = (plant_mode::DISCONNECTED, "disconnected", WARN, "simulating a disconnect"),
    Braked = (plant_mode::BRAKED, "braked", OK, "braked until the first command"),
    StepFailed = (
        plant_mode::STEP_FAILED,
        "step_failed",
        WARN,
        "a plant step failed: the last good state is kept",
        fault
    ),
});
