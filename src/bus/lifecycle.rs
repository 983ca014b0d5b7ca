//! Managed (lifecycle) nodes: the ROS 2 node lifecycle of REP 2002 / `lifecycle_msgs`, served by every node of
//! ours on the runner ([`crate::bus::runner`]).
//!
//! Every node serves `~/change_state`, `~/get_state`, `~/get_available_states`, `~/get_available_transitions`
//! and `~/get_transition_graph` (type `lifecycle_msgs/srv/GetAvailableTransitions`, as rclcpp's and rclpy's
//! lifecycle nodes do) and publishes `~/transition_event` (`lifecycle_msgs/msg/TransitionEvent`): the calls
//! `ros2 lifecycle get|set|list|nodes` and nav2's lifecycle manager make. States, transitions, their ids and
//! labels are those of rcl_lifecycle's default state machine ([`STATES`], [`GRAPH`], ids in
//! [`crate::bus::msgs::lifecycle_state`] and [`crate::bus::msgs::lifecycle_transition`]; `tests/rclpy/
//! test_lifecycle.py` compares them with an rclpy `LifecycleNode`'s answers); a transition request is resolved as
//! rclcpp does: by its label if it has one (`shutdown` is transition 5, 6 or 7 by the current state), else by
//! its id; one that is not valid from the current state is refused (`success = false`) and changes nothing.
//!
//! What the states mean for our nodes (the loop keeps running in every state but finalized):
//! - **unconfigured** and **inactive**: a controller keeps writing its **safe command** every cycle and reports
//!   `MODE_DISABLED` — unlike a plain lifecycle publisher, which goes silent: an actuator that stops receiving
//!   commands is not safe (its command timeout applies whatever command it falls back to). A fake-hardware plant
//!   **holds its brake**: nothing is integrated, its sensors still publish (mode `braked`). A setpoint source
//!   publishes nothing (its controllers keep their own trajectory, as when no source runs).
//! - **active**: normal operation. `configure` and `activate` start the node's trajectory clocks, blends and
//!   filters over ([`crate::bus::runner::NodeLogic::reset`]), so an activated controller blends from where the
//!   robot is, not from where it was when it was deactivated.
//! - **finalized** (`shutdown`): the loop runs one last inactive cycle (the safe command) and ends; the node
//!   stays in the graph (its services answer) until the process is stopped.
//!
//! Parameter `autostart` (default true) brings a node up active, as before; false leaves it unconfigured until
//! it is told to move. Transitions of ours cannot fail (they set flags the loop reads at its next cycle), so each
//! one publishes two events: into the transition state, and `transition_success` out of it.

use crate::bus::msgs::{lifecycle_state as state, lifecycle_transition as transition, RosMessage};
use crate::bus::node::NodeCore;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};

/// Every state (id, label), in rcl_lifecycle's order (what `~/get_available_states` answers).
pub const STATES: [(u8, &str); 11] = [
    (state::UNKNOWN, "unknown"),
    (state::UNCONFIGURED, "unconfigured"),
    (state::INACTIVE, "inactive"),
    (state::ACTIVE, "active"),
    (state::FINALIZED, "finalized"),
    (state::CONFIGURING, "configuring"),
    (state::CLEANINGUP, "cleaningup"),
    (state::SHUTTINGDOWN, "shuttingdown"),
    (state::ACTIVATING, "activating"),
    (state::DEACTIVATING, "deactivating"),
    (state::ERRORPROCESSING, "errorprocessing"),
];

/// The default transition graph (id, label, start state, goal state), in rcl_lifecycle's order (what
/// `~/get_transition_graph` answers).
pub const GRAPH: [(u8, &str, u8, u8); 25] = [
    (
        transition::CONFIGURE,
        "configure",
        state::UNCONFIGURED,
        state::CONFIGURING,
    ),
    (
        transition::ON_CONFIGURE_SUCCESS,
        "transition_success",
        state::CONFIGURING,
        state::INACTIVE,
    ),
    (
        transition::ON_CONFIGURE_FAILURE,
        "transition_failure",
        state::CONFIGURING,
        state::UNCONFIGURED,
    ),
    (
        transition::ON_CONFIGURE_ERROR,
        "transition_error",
        state::CONFIGURING,
        state::ERRORPROCESSING,
    ),
    (
        transition::CLEANUP,
        "cleanup",
        state::INACTIVE,
        state::CLEANINGUP,
    ),
    (
        transition::ON_CLEANUP_SUCCESS,
        "transition_success",
        state::CLEANINGUP,
        state::UNCONFIGURED,
    ),
    (
        transition::ON_CLEANUP_FAILURE,
        "transition_failure",
        state::CLEANINGUP,
        state::INACTIVE,
    ),
    (
        transition::ON_CLEANUP_ERROR,
        "transition_error",
        state::CLEANINGUP,
        state::ERRORPROCESSING,
    ),
    (
        transition::ACTIVATE,
        "activate",
        state::INACTIVE,
        state::ACTIVATING,
    ),
    (
        transition::ON_ACTIVATE_SUCCESS,
        "transition_success",
        state::ACTIVATING,
        state::ACTIVE,
    ),
    (
        transition::ON_ACTIVATE_FAILURE,
        "transition_failure",
        state::ACTIVATING,
        state::INACTIVE,
    ),
    (
        transition::ON_ACTIVATE_ERROR,
        "transition_error",
        state::ACTIVATING,
        state::ERRORPROCESSING,
    ),
    (
        transition::DEACTIVATE,
        "deactivate",
        state::ACTIVE,
        state::DEACTIVATING,
    ),
    (
        transition::ON_DEACTIVATE_SUCCESS,
        "transition_success",
        state::DEACTIVATING,
        state::INACTIVE,
    ),
    (
        transition::ON_DEACTIVATE_FAILURE,
        "transition_failure",
        state::DEACTIVATING,
        state::ACTIVE,
    ),
    (
        transition::ON_DEACTIVATE_ERROR,
        "transition_error",
        state::DEACTIVATING,
        state::ERRORPROCESSING,
    ),
    (
        transition::UNCONFIGURED_SHUTDOWN,
        "shutdown",
        state::UNCONFIGURED,
        state::SHUTTINGDOWN,
    ),
    (
        transition::INACTIVE_SHUTDOWN,
        "shutdown",
        state::INACTIVE,
        state::SHUTTINGDOWN,
    ),
    (
        transition::ACTIVE_SHUTDOWN,
        "shutdown",
        state::ACTIVE,
        state::SHUTTINGDOWN,
    ),
    (
        transition::ON_SHUTDOWN_SUCCESS,
        "transition_success",
        state::SHUTTINGDOWN,
        state::FINALIZED,
    ),
    (
        transition::ON_SHUTDOWN_FAILURE,
        "transition_failure",
        state::SHUTTINGDOWN,
        state::FINALIZED,
    ),
    (
        transition::ON_SHUTDOWN_ERROR,
        "transition_error",
        state::SHUTTINGDOWN,
        state::ERRORPROCESSING,
    ),
    (
        transition::ON_ERROR_SUCCESS,
        "transition_success",
        state::ERRORPROCESSING,
        state::UNCONFIGURED,
    ),
    (
        transition::ON_ERROR_FAILURE,
        "transition_failure",
        state::ERRORPROCESSING,
        state::FINALIZED,
    ),
    (
        transition::ON_ERROR_ERROR,
        "transition_error",
        state::ERRORPROCESSING,
        state::FINALIZED,
    ),
];

/// The label of state `id` (`"unknown"` for an id that is not a state).
pub fn state_label(id: u8) -> &'static str {
    STATES
        .iter()
        .find(|(i, _)| *i == id)
        .map_or("unknown", |(_, l)| l)
}

/// `lifecycle_msgs/msg/State`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct State {
    /// State id ([`crate::bus::msgs::lifecycle_state`]).
    pub id: u8,
    /// Its label.
    pub label: String,
}

impl State {
    /// State `id` with its label.
    pub fn of(id: u8) -> State {
        State {
            id,
            label: state_label(id).into(),
        }
    }
}

/// `lifecycle_msgs/msg/Transition`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct Transition {
    /// Transition id ([`crate::bus::msgs::lifecycle_transition`], [`GRAPH`]).
    pub id: u8,
    /// Its label (`configure`, `shutdown`, ...); a request with a label is resolved by it.
    pub label: String,
}

/// `lifecycle_msgs/msg/TransitionDescription`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct TransitionDescription {
    /// The transition.
    pub transition: Transition,
    /// Where it starts.
    pub start_state: State,
    /// Where it goes.
    pub goal_state: State,
}

impl TransitionDescription {
    fn of(g: &(u8, &str, u8, u8)) -> TransitionDescription {
        TransitionDescription {
            transition: Transition {
                id: g.0,
                label: g.1.into(),
            },
            start_state: State::of(g.2),
            goal_state: State::of(g.3),
        }
    }
}

/// `lifecycle_msgs/msg/TransitionEvent`: published on `~/transition_event` for every step of a transition.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct TransitionEvent {
    /// System time of the step, ns since the epoch.
    pub timestamp: u64,
    /// The transition taken.
    pub transition: Transition,
    /// From.
    pub start_state: State,
    /// To.
    pub goal_state: State,
}

impl RosMessage for TransitionEvent {
    const PACKAGE: &'static str = "lifecycle_msgs";
    const NAME: &'static str = "TransitionEvent";
    const TYPE_HASH: &'static str =
        crate::bus::typehash::hash_of("lifecycle_msgs/msg/TransitionEvent");
}

/// `lifecycle_msgs/srv/ChangeState` request.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct ChangeStateRequest {
    /// The transition asked for (by label if it has one, else by id).
    pub transition: Transition,
}

/// `lifecycle_msgs/srv/ChangeState` response.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct ChangeStateResponse {
    /// Whether the transition was taken.
    pub success: bool,
}

/// The request of a service without request fields (`GetState`, `GetAvailableStates`,
/// `GetAvailableTransitions`): rosidl gives an empty structure one `uint8` member.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct EmptyRequest {
    /// rosidl's placeholder member of an empty structure.
    pub structure_needs_at_least_one_member: u8,
}

/// `lifecycle_msgs/srv/GetState` response.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct GetStateResponse {
    /// The node's state.
    pub current_state: State,
}

/// `lifecycle_msgs/srv/GetAvailableStates` response.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct GetAvailableStatesResponse {
    /// Every state of the machine.
    pub available_states: Vec<State>,
}

/// `lifecycle_msgs/srv/GetAvailableTransitions` response (also `~/get_transition_graph`).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct GetAvailableTransitionsResponse {
    /// The transitions.
    pub available_transitions: Vec<TransitionDescription>,
}

impl ros2_client::Message for ChangeStateRequest {}
impl ros2_client::Message for ChangeStateResponse {}
impl ros2_client::Message for EmptyRequest {}
impl ros2_client::Message for GetStateResponse {}
impl ros2_client::Message for GetAvailableStatesResponse {}
impl ros2_client::Message for GetAvailableTransitionsResponse {}

/// What a node is doing, as its loop reads it ([`Machine::mode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopState {
    /// Run the law.
    Active,
    /// Unconfigured or inactive: the safe command, the brake, no setpoints.
    Inactive,
    /// Shut down: one last inactive cycle, then the loop ends.
    Finalized,
}

/// One node's lifecycle state machine, shared by its lifecycle services (tokio) and its loop thread (which only
/// reads two atomics per cycle).
#[derive(Debug)]
pub struct Machine {
    state: AtomicU8,
    /// Counts `configure` and `activate`: the loop starts the node over when it changes.
    restarts: AtomicU64,
    /// Serializes transitions (two clients at once: one wins, the other is refused or follows it).
    lock: Mutex<()>,
}

impl Machine {
    /// A machine in `active` (`autostart`) or `unconfigured`.
    pub fn new(autostart: bool) -> Machine {
        Machine {
            state: AtomicU8::new(if autostart {
                state::ACTIVE
            } else {
                state::UNCONFIGURED
            }),
            restarts: AtomicU64::new(0),
            lock: Mutex::new(()),
        }
    }
    /// The current state id.
    pub fn current(&self) -> u8 {
        self.state.load(Ordering::Acquire)
    }
    /// What the loop does this cycle.
    pub fn mode(&self) -> LoopState {
        match self.current() {
            state::ACTIVE => LoopState::Active,
            state::FINALIZED => LoopState::Finalized,
            _ => LoopState::Inactive,
        }
    }
    /// How many times the node was told to start over (`configure`, `activate`).
    pub fn restarts(&self) -> u64 {
        self.restarts.load(Ordering::Acquire)
    }
    /// The transitions valid from state `from`, in graph order.
    pub fn transitions_from(from: u8) -> impl Iterator<Item = &'static (u8, &'static str, u8, u8)> {
        GRAPH.iter().filter(move |g| g.2 == from)
    }
    /// The transition that request `t` names from state `from` (rclcpp's rule: the label if it has one, else the
    /// id), if it is valid there.
    pub fn resolve(from: u8, t: &Transition) -> Option<&'static (u8, &'static str, u8, u8)> {
        Self::transitions_from(from)
            .find(|g| {
                if t.label.is_empty() {
                    g.0 == t.id
                } else {
                    g.1 == t.label
                }
            })
            // only the requestable transitions, those out of a primary state (the others are the outcome of
            // a transition's own work)
            .filter(|g| g.2 <= state::FINALIZED)
    }
    /// Takes transition `t` if it is valid from the current state: the step into its transition state, the
    /// node's part (always succeeds: it sets what the loop reads next), `transition_success` into the goal; each
    /// step is passed to `event`. False, nothing changed and no event, if `t` is not valid here.
    pub fn change(&self, t: &Transition, mut event: impl FnMut(TransitionEvent)) -> bool {
        let _g = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        let from = self.current();
        let Some(step) = Self::resolve(from, t) else {
            return false;
        };
        let via = step.3;
        let Some(done) = Self::transitions_from(via).find(|g| g.1 == "transition_success") else {
            return false;
        };
        let ev = |g: &(u8, &str, u8, u8)| TransitionEvent {
            timestamp: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64),
            transition: Transition {
                id: g.0,
                label: g.1.into(),
            },
            start_state: State::of(g.2),
            goal_state: State::of(g.3),
        };
        self.state.store(via, Ordering::Release);
        event(ev(step));
        if matches!(step.0, transition::CONFIGURE | transition::ACTIVATE) {
            self.restarts.fetch_add(1, Ordering::AcqRel);
        }
        self.state.store(done.3, Ordering::Release);
        event(ev(done));
        true
    }
    /// `~/get_available_states`.
    pub fn available_states() -> GetAvailableStatesResponse {
        GetAvailableStatesResponse {
            available_states: STATES.iter().map(|(i, _)| State::of(*i)).collect(),
        }
    }
    /// `~/get_available_transitions`: the transitions valid from the current state.
    pub fn available_transitions(&self) -> GetAvailableTransitionsResponse {
        GetAvailableTransitionsResponse {
            available_transitions: Self::transitions_from(self.current())
                .map(TransitionDescription::of)
                .collect(),
        }
    }
    /// `~/get_transition_graph`: every transition.
    pub fn transition_graph() -> GetAvailableTransitionsResponse {
        GetAvailableTransitionsResponse {
            available_transitions: GRAPH.iter().map(TransitionDescription::of).collect(),
        }
    }
}

/// Serves the lifecycle of `core`'s node from `m`: the five services and `~/transition_event` (set-up, before
/// [`NodeCore::go`]).
pub fn serve(core: &mut NodeCore, m: &Arc<Machine>) -> anyhow::Result<()> {
    const PKG: &str = "lifecycle_msgs";
    let events = core.event_publisher::<TransitionEvent>("~/transition_event")?;
    let name = core.name().to_string();
    let mc = m.clone();
    core.serve(
        "~/change_state",
        PKG,
        "ChangeState",
        move |r: ChangeStateRequest| {
            let from = mc.current();
            let success = mc.change(&r.transition, |e| {
                let _ = events.publish(e);
            });
            if success {
                log::info!(
                    "{name}: lifecycle {} -> {}",
                    state_label(from),
                    state_label(mc.current())
                );
            } else {
                log::info!(
                    "{name}: lifecycle transition (id {}, label '{}') refused: not valid from {}",
                    r.transition.id,
                    r.transition.label,
                    state_label(from)
                );
            }
            ChangeStateResponse { success }
        },
    )?;
    let mc = m.clone();
    core.serve("~/get_state", PKG, "GetState", move |_: EmptyRequest| {
        GetStateResponse {
            current_state: State::of(mc.current()),
        }
    })?;
    core.serve(
        "~/get_available_states",
        PKG,
        "GetAvailableStates",
        |_: EmptyRequest| Machine::available_states(),
    )?;
    let mc = m.clone();
    core.serve(
        "~/get_available_transitions",
        PKG,
        "GetAvailableTransitions",
        move |_: EmptyRequest| mc.available_transitions(),
    )?;
    core.serve(
        "~/get_transition_graph",
        PKG,
        "GetAvailableTransitions",
        |_: EmptyRequest| Machine::transition_graph(),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn by_label(l: &str) -> Transition {
        Transition {
            id: 0,
            label: l.into(),
        }
    }
    fn by_id(id: u8) -> Transition {
        Transition {
            id,
            label: String::new(),
        }
    }

    #[test]
    fn the_graph_is_closed_and_every_state_is_named() {
        for g in GRAPH {
            assert_ne!(state_label(g.2), "unknown", "{g:?}");
            assert_ne!(state_label(g.3), "unknown", "{g:?}");
        }
        // every transition state has exactly one success, one failure, one error exit
        for s in 10..=15 {
            let labels: Vec<_> = Machine::transitions_from(s).map(|g| g.1).collect();
            assert_eq!(
                labels,
                [
                    "transition_success",
                    "transition_failure",
                    "transition_error"
                ],
                "state {s}"
            );
        }
        // ids are unique
        let mut ids: Vec<_> = GRAPH.iter().map(|g| g.0).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), GRAPH.len());
    }

    #[test]
    fn the_primary_cycle_and_two_events_per_transition() {
        let m = Machine::new(false);
        assert_eq!(m.current(), state::UNCONFIGURED);
        assert_eq!(m.mode(), LoopState::Inactive);
        let mut ev = Vec::new();
        for (t, goal) in [
            ("configure", state::INACTIVE),
            ("activate", state::ACTIVE),
            ("deactivate", state::INACTIVE),
            ("cleanup", state::UNCONFIGURED),
            ("configure", state::INACTIVE),
        ] {
            assert!(m.change(&by_label(t), |e| ev.push(e)), "{t}");
            assert_eq!(m.current(), goal, "{t}");
        }
        assert_eq!(ev.len(), 10);
        // events chain: each starts where the previous ended
        for w in ev.windows(2) {
            assert_eq!(w[0].goal_state, w[1].start_state);
        }
        assert_eq!(ev[0].transition.label, "configure");
        assert_eq!(ev[0].goal_state.label, "configuring");
        assert_eq!(ev[1].transition.id, 10);
        assert_eq!(ev[1].goal_state.label, "inactive");
        // configure twice, activate once: three restarts
        assert_eq!(m.restarts(), 3);
    }

    #[test]
    fn invalid_transitions_are_refused_and_change_nothing() {
        let m = Machine::new(true);
        let mut n = 0;
        for t in [
            by_label("configure"),
            by_label("activate"),
            by_label("cleanup"),
            by_label("transition_success"),
            by_label("no_such"),
            by_id(transition::ACTIVATE),
            by_id(transition::INACTIVE_SHUTDOWN),
            by_id(30),
            by_id(0),
            by_id(200),
        ] {
            assert!(!m.change(&t, |_| n += 1), "{t:?}");
            assert_eq!(m.current(), state::ACTIVE);
        }
        assert_eq!(n, 0);
        assert_eq!(m.restarts(), 0);
    }

    #[test]
    fn the_label_wins_over_the_id_and_shutdown_works_from_every_primary_state() {
        // rclcpp: a request with a label is resolved by the label (`ros2 service call` leaves the id 0)
        let m = Machine::new(true);
        assert!(m.change(
            &Transition {
                id: transition::ACTIVATE,
                label: "deactivate".into()
            },
            |_| {}
        ));
        assert_eq!(m.current(), state::INACTIVE);
        for (autostart, pre) in [
            (false, &[][..]),
            (false, &["configure"][..]),
            (true, &[][..]),
        ] {
            let m = Machine::new(autostart);
            for t in pre {
                assert!(m.change(&by_label(t), |_| {}));
            }
            let from = m.current();
            let mut ev = Vec::new();
            assert!(m.change(&by_label("shutdown"), |e| ev.push(e)));
            assert_eq!(m.current(), state::FINALIZED);
            assert_eq!(m.mode(), LoopState::Finalized);
            assert_eq!(ev[0].transition.id, 4 + from, "shutdown from {from}");
            // nothing leaves finalized
            for t in ["configure", "activate", "shutdown", "cleanup"] {
                assert!(!m.change(&by_label(t), |_| {}));
            }
        }
    }

    #[test]
    fn available_transitions_follow_the_state() {
        let m = Machine::new(false);
        let ids = |m: &Machine| {
            m.available_transitions()
                .available_transitions
                .iter()
                .map(|d| d.transition.id)
                .collect::<Vec<_>>()
        };
        assert_eq!(ids(&m), [1, 5]);
        m.change(&by_id(1), |_| {});
        assert_eq!(ids(&m), [2, 3, 6]);
        m.change(&by_id(3), |_| {});
        assert_eq!(ids(&m), [4, 7]);
        m.change(&by_id(7), |_| {});
        assert!(ids(&m).is_empty());
    }
}
