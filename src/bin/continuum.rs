//! `continuum`: launch supervisor and offline model queries. Wiring only; see `continuum_control::cli`.

fn main() -> std::process::ExitCode {
    continuum_control::cli::main_with_args(std::env::args_os())
}
