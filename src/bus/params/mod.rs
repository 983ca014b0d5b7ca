//! The ROS side of node parameters: the typed, validated tables themselves are [`crate::config`]'s
//! ([`ParamTable`], [`ParamSpec`], [`declare_params!`](crate::declare_params)); here is how ROS reaches them.
//!
//! - [`services`]: the standard parameter services and `/parameter_events` (ros2-client's) in front of a node's
//!   table ([`SharedParams`]): `ros2 param get/set/list` validated like a start-up value;
//! - [`ros_args`]: the `--ros-args` subset every node accepts (`-r`, `-p`, `--params-file`, `--log-level`);
//! - [`mod@file`]: ROS parameter YAML files (`--params-file`, the layout `ros2 param dump` writes) and the start-up
//!   values they give a node ([`ParamTable::apply_startup`]);
//! - [`wire`]: [`ParamValue`] ⇄ `rcl_interfaces/msg/ParameterValue`.
//!
//! Every error names the parameter, the offending value and what was allowed.

pub mod file;
pub mod ros_args;
pub mod services;
pub mod wire;

pub use file::{load_param_file, parse_param_yaml};
pub use services::{SetHook, SharedParams};
pub use wire::NotSetError;

// compatibility re-exports for the [robots] merge; removed when it lands: the ROS-free parameter types moved
// to `crate::config` (import them from there)
pub use crate::config::{
    suggest, ParamCheck, ParamError, ParamKind, ParamSpec, ParamTable, ParamValue,
};
