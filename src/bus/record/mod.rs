//! Recording to rosbag2 bags without a ROS install: the embedded message definitions ([`defs`]), the bag
//! writer (MCAP + `metadata.yaml`, [`bag`]) and the `recorder` node ([`recorder`]).

pub mod bag;
pub mod defs;
pub mod recorder;
pub mod type_description;

pub use recorder::run;
