//! The nodes: wiring of a controller or plant to its topics, parameters and the loop runner.
//! Each `src/bin/*.rs` main calls one `run(argv)` here.

pub mod fake_hardware;
pub mod shoulder_common;
pub mod shoulder_controller;

/// Actuator names of the hydraulic shoulder (`sensor_msgs/JointState.name`).
pub const SHOULDER_LEGS: [&str; 4] = ["leg1", "leg2", "leg3", "leg4"];

/// Topics of the shoulder system (relative: `-r __ns:=/x` moves them under `/x`).
pub mod shoulder_topics {
    /// `sensor_msgs/JointState`, fake hardware → controller: leg lengths m, rates m/s, measured forces N.
    pub const ACTUATOR_STATES: &str = "shoulder/actuator_states";
    /// `sensor_msgs/JointState`, controller → hardware: commanded forces N in `effort`.
    pub const ACTUATOR_COMMANDS: &str = "shoulder/actuator_commands";
    /// `continuum_msgs/ShoulderSetpoint`: desired angles, rates, accelerations.
    pub const SETPOINT: &str = "shoulder/setpoint";
    /// `continuum_msgs/ShoulderControllerState`.
    pub const CONTROLLER_STATE: &str = "shoulder/controller_state";
}
