//! The ROS 2 side: the DDS context, node setup, `--ros-args`, parameters, QoS, message types, the fixed-rate loop
//! runner, diagnostics. The only layer that talks to ROS.

pub mod context;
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
pub mod runner;
pub mod sim_time;
pub mod topic;
pub mod typehash;
pub mod validate;

// compatibility re-exports for the [robots] merge; removed when it lands: `bus::rt` moved to `crate::rt`
/// Moved to [`crate::rt`] (a compatibility path until the robots merge lands).
pub mod rt {
    pub use crate::rt::*;
}

// compatibility re-exports for the [robots] merge; removed when it lands: `bus::declared` moved to
// `crate::config`
/// Moved to [`crate::config`] (a compatibility path until the robots merge lands).
pub mod declared {
    pub use crate::config::{table_check, DeclaredParams, NamedEnum, NoParams, ParamType};
}

// compatibility re-exports for the [robots] merge; removed when it lands: `bus::ros_args` moved to
// `bus::params::ros_args`
/// Moved to [`crate::bus::params::ros_args`] (a compatibility path until the robots merge lands).
pub mod ros_args {
    pub use crate::bus::params::ros_args::*;
}
