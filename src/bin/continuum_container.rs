//! Executable `continuum_container`: several of our nodes in one process, on one DDS participant (see
//! [`continuum_control::bus::runner::container`]).
//!
//! ```text
//! continuum_container --node EXE [ARGS...] [--node EXE [ARGS...]]...
//! ```
//! `EXE` is one of our node executables (`fake_hardware`, `shoulder_controller`, `boundary_damper`,
//! `backbone_setpoints`, `continuum_torques`) and `ARGS` what that executable would get (its `--ros-args`).
fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = continuum_control::bus::nodes::run_container(argv) {
        eprintln!("continuum_container: {e:#}");
        std::process::exit(1);
    }
}
