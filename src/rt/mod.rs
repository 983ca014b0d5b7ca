//! The real-time pieces of a control loop, free of ROS (the node runner, [`crate::bus::runner`], builds on them):
//!
//! - **loop timing** ([`timing`]): [`timer_loop`] / [`spawn_loop`] run a body at a fixed rate, sleeping to absolute
//!   deadlines `start + k·period` (never drifting). A cycle that ends past its successor's deadline counts an
//!   overrun; one late by a whole period or more skips to the next future deadline instead of bursting
//!   ([`Schedule`]). Each cycle gets a [`Tick`].
//! - **loop statistics** ([`stats`]): the loop thread measures its real period and the body's compute time into
//!   [`LoopStats`] without locking or allocating; a diagnostics task reads [`LoopStats::snapshot`] once a second.
//! - **the loop thread's OS set-up** ([`thread`]): `SCHED_FIFO`, timer slack and memory locking
//!   ([`setup_loop_thread`], [`LoopOptions`]), the I/O threads' priority ([`io_priority`], [`InheritedFifo`]).
//! - **latest-value slots** ([`latest`]): [`Latest`] hands the newest value from subscription callbacks to the
//!   loop thread (a triple buffer, wait-free for the loop thread); [`Counter`] counts events from any thread.
//! - **throttled warnings** ([`throttle`]): [`Throttle`].
//!
//! This is the read → update → write loop of ros2_control's `ros2_control_node`, with the same overrun policy.

pub mod latest;
pub mod stats;
pub mod thread;
pub mod throttle;
pub mod timing;

pub use latest::{Counter, Latest, Stamped};
pub use stats::{LoopStats, LoopStatsSnapshot, Percentiles, STATS_CAPACITY};
pub use thread::{
    io_priority, setup_loop_thread, InheritedFifo, LoopOptions, BENCH_SPIN, IO_FIFO_PRIORITY,
    IO_PRIORITY_ENV,
};
pub use throttle::Throttle;
pub use timing::{
    spawn_loop, spawn_loop_with, timer_loop, LoopConfig, LoopConfigError, LoopHandle, NextCycle,
    Schedule, Tick,
};
