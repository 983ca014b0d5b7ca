//! The ROS 2 side: node setup, `--ros-args`, parameters, QoS, message types, the fixed-rate loop runner,
//! diagnostics. The only layer that talks to ROS.

pub mod declared;
pub mod diagnostics;
pub mod foxglove;
pub mod lifecycle;
pub mod logging;
pub mod msgs;
pub mod node;
pub mod nodes;
pub mod observer;
pub mod params;
pub mod process;
pub mod record;
pub mod ros_args;
pub mod rt;
pub mod runner;
pub mod sim_time;
pub mod topic;
pub mod validate;
