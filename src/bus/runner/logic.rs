//! What a node of ours is to the runner ([`NodeLogic`]): its parameters, its modes ([`super::mode`]), how it
//! builds its topics and what a cycle does.

use super::cycle::Cycle;
use super::io::Io;
use super::mode::Mode;
use super::std_params::{Role, Std};
use crate::config::{DeclaredParams, ParamError, ParamSpec, ParamTable};

/// Copies `v` into `s` without allocating once `s` has the capacity (a wire message's text field, in place).
pub fn set_text(s: &mut String, v: &str) {
    if s != v {
        s.clear();
        s.push_str(v);
    }
}

/// A node of ours: what is its own (see [`crate::bus::runner`]).
pub trait NodeLogic: Sized + Send + 'static {
    /// Its declared parameters (without the standard ones of its role).
    type Params: DeclaredParams;
    /// Its modes.
    type Mode: Mode;
    /// Default node name (`-r __node:=` overrides it).
    const NAME: &'static str;
    /// Loop thread name (at most 15 bytes are kept by Linux).
    const THREAD: &'static str;
    /// Its role.
    const ROLE: Role;
    /// Creates its topics on `io` and its controller or plant from `p`.
    fn build(p: &Self::Params, io: &mut Io) -> anyhow::Result<Self>;
    /// Run-time parameters changed (validated): apply them. Called on the loop thread between cycles.
    fn reconfigure(&mut self, _p: &Self::Params) {}
    /// Sim time started over (a lock-step hardware was restarted: its `/clock` went back): return to the state
    /// right after [`build`](Self::build) — trajectory clocks, blends, filters, estimates — so the new run is the
    /// same function of its parameters as a fresh start. Nothing to do for a node without such state.
    fn reset(&mut self) {}
    /// One cycle: read the latest inputs, update, write the outputs; returns the mode of this cycle.
    fn cycle(&mut self, c: &mut Cycle) -> Self::Mode;
}

pub(super) fn full_check<L: NodeLogic>(t: &ParamTable) -> Result<(), ParamError> {
    Std::read(L::ROLE, t)?;
    L::Params::read("", t)?.check()
}

/// Every parameter spec of node `L` (standard ones first).
pub fn specs_of<L: NodeLogic>() -> Vec<ParamSpec> {
    let mut v = Std::specs(L::ROLE);
    v.extend(L::Params::specs());
    v
}
