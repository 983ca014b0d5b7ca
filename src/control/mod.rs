//! Controllers as plain structs: `new(config)` → `update(t, dt, &input, &mut output)`. No I/O.
//!
//! Every controller of ours implements [`Controller`]: the control law for a fresh, validated input
//! ([`Controller::update`]) and the safe command for when there is none ([`Controller::safe`]). The node runner
//! decides which of the two runs each period (the [`guard`] watchdog and enable switch), checks the command
//! ([`Controller::command`]) and writes it; nothing here knows about topics or clocks.

pub mod blend;
pub mod damper;
pub mod guard;
pub mod shoulder;
pub mod snake;
pub mod spatial;

/// Why a controller is asked for its safe command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafeReason {
    /// `enabled = false`, or the node is inactive / shutting down.
    Disabled,
    /// The state input is stale (older than its timeout) or there is none yet.
    Stale,
    /// The control law produced a non-finite command (a defect): it was replaced.
    Invalid,
}

/// One controller of ours (DESIGN.md: `update(t, dt, &input, &mut output)`).
pub trait Controller {
    /// Everything it reads in one period, validated (finite, right size).
    type Input;
    /// What it writes: the actuator command and what the node reports about it.
    type Output;
    /// Its modes (what the period did: tracking, holding, safe, ...).
    type Mode: Copy;
    /// One control period at time `t` [s] of length `dt` [s] for a fresh `input`. `out` always holds a command
    /// afterwards (the safe one if the law could not run, with a mode that says so).
    fn update(
        &mut self,
        t: f64,
        dt: f64,
        input: &Self::Input,
        out: &mut Self::Output,
    ) -> Self::Mode;
    /// The safe command into `out` (`input` when one is known, even if stale: e.g. to hold its pose).
    fn safe(
        &mut self,
        input: Option<&Self::Input>,
        out: &mut Self::Output,
        reason: SafeReason,
    ) -> Self::Mode;
    /// The actuator command inside `out` (checked for finiteness and saturated before it is written).
    fn command(out: &mut Self::Output) -> &mut [f64];
    /// The actuator limits `[lo, hi]` of the command.
    fn limits(&self) -> (f64, f64);
}
