//! What the three spatial-snake nodes share: the Stewart module geometry (`stewart.*`, declared once, flattened into
//! `spatial_setpoints`, `spatial_torques` and the `spatial` fake hardware so the three agree), the topics and the leg
//! names. Geometry and numbering: [`crate::model::dynamics::spatial`] (6-6 zig-zag, legs 6(i−1)+k of module i).

use crate::declare_params;
use crate::model::dynamics::spatial::StewartConfig;

fn s() -> StewartConfig {
    spatial_stewart_default()
}

/// The spatial snake's default module (that of [`crate::sim::spatial::SpatialPlantConfig::default`]): joint
/// circles of 0.08 m radius on 0.05 m modules (n = 20 on the unit
/// backbone), joint pairs 15° apart from their centre line (paper 002 §2.3.2's 6-6 zig-zag), legs ±1000 N.
pub fn spatial_stewart_default() -> StewartConfig {
    StewartConfig {
        base_radius: 0.08,
        top_radius: 0.08,
        base_half_angle: 15f64.to_radians(),
        top_half_angle: 15f64.to_radians(),
        force_limit: 1000.0,
        min_conditioning: 1e-8,
    }
}

declare_params! {
    /// `stewart.*`: the 6-6 Stewart module geometry (start-up only; the same in every spatial node).
    pub struct StewartParams {
        #[ro] base_radius: f64 [1e-4, 10.0] = s().base_radius, "base joint circle radius r_b, m";
        #[ro] top_radius: f64 [1e-4, 10.0] = s().top_radius, "top joint circle radius r_t, m";
        #[ro] base_half_angle: f64 [0.001, 1.047] = s().base_half_angle, "half-angle β_b of a base joint pair, rad (< π/3)";
        #[ro] top_half_angle: f64 [0.001, 1.047] = s().top_half_angle, "half-angle β_t of a top joint pair, rad (< π/3)";
    }
}

impl StewartParams {
    /// The module geometry with leg force limit `force_limit` (N).
    pub fn config(&self, force_limit: f64) -> StewartConfig {
        StewartConfig {
            base_radius: self.base_radius,
            top_radius: self.top_radius,
            base_half_angle: self.base_half_angle,
            top_half_angle: self.top_half_angle,
            force_limit,
            min_conditioning: 1e-8,
        }
    }
}

/// Topics of the spatial snake, relative like the others.
pub mod spatial_topics {
    /// `continuum_msgs/SpatialSetpoint`, spatial_setpoints → spatial_torques: the helix setpoint every period.
    pub const BACKBONE_SETPOINT: &str = "spatial/backbone_setpoint";
    /// `visualization_msgs/Marker`: the setpoint curve (LINE_STRIP, 3-D), frame `spatial_base`, ~30 Hz.
    pub const BACKBONE_MARKER: &str = "spatial/backbone_marker";
    /// `geometry_msgs/PointStamped`: an external 3-D tip goal (m).
    pub const TIP_GOAL: &str = "spatial/tip_goal";
    /// `continuum_msgs/SpatialModuleWrenches`, spatial_torques: per cut F, N, leg forces, compute time.
    pub const MODULE_WRENCHES: &str = "spatial/module_wrenches";
    /// `sensor_msgs/JointState`, fake hardware → controller: `leg_1`..`leg_6n`, position = leg length m, velocity
    /// = length rate m/s, effort = measured actuator force N (positive in compression).
    pub const ACTUATOR_STATES: &str = "spatial/actuator_states";
    /// `sensor_msgs/JointState`, controller → hardware: `effort` = commanded leg forces N by name.
    pub const ACTUATOR_COMMANDS: &str = "spatial/actuator_commands";
    /// `visualization_msgs/Marker`: LINE_STRIP through the plate centres (base first), frame `spatial_base`, ~30 Hz.
    pub const SHAPE_MARKER: &str = "spatial/shape_marker";
    /// `visualization_msgs/Marker`: LINE_LIST of the 6n legs (joint to joint) and the plate hexagons, ~30 Hz.
    pub const LEGS_MARKER: &str = "spatial/legs_marker";
}

/// Actuator names of the spatial snake's 6n legs, `leg_1`..`leg_6n` (legs 6i−5..6i belong to module i).
pub fn spatial_leg_names(modules: usize) -> Vec<String> {
    (1..=6 * modules).map(|k| format!("leg_{k}")).collect()
}
