//! Node `continuum_torques`: see [`continuum_control::bus::nodes::continuum_torques`].
fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = continuum_control::bus::nodes::continuum_torques::run(argv) {
        eprintln!("continuum_torques: {e:#}");
        std::process::exit(1);
    }
}
