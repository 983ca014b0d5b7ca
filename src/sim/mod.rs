//! Fake-hardware plants, same rules as `control/`: pure, deterministic given a seed.

pub mod rod;
pub mod shoulder;
pub mod snake;
