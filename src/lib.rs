//! # continuum_control
//!
//! A real-time control daemon for hyper-redundant ("snake-like") and continuum robots on ROS 2.
//!
//! Layers (data flows down, never back up), see `DESIGN.md`:
//! - [`model`]: the physics, pure — no I/O, no ROS.
//! - [`control`]: controllers as plain structs, `new(config)` → `update(...)`.
//! - [`sim`]: fake-hardware plants, same rules as `control`.
//! - [`config`]: configuration, ROS-free: the config error, declared parameters and their tables.
//! - [`rt`]: the real-time pieces of a loop, ROS-free: fixed-rate timing, loop statistics, latest-value slots.
//! - [`bus`]: the ROS 2 side (DDS context, node setup, `--ros-args`, parameter services, QoS, messages, loop
//!   runner, diagnostics).
//! - [`cli`]: the `continuum` command-line tool (launch supervisor and offline subcommands).
#![deny(missing_docs)]

pub mod bus;
pub mod cli;
pub mod config;
pub mod control;
pub mod math;
pub mod model;
pub mod rt;
pub mod sim;
