//! The physics, pure: no I/O, no ROS.

pub mod backbone;
pub mod dynamics;
pub mod pool;
pub mod range;
pub mod rod;
pub mod shoulder;
pub mod special;
