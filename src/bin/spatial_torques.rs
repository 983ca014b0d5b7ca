//! Node `spatial_torques`: see [`continuum_control::bus::nodes::spatial_torques`].
fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = continuum_control::bus::nodes::spatial_torques::run(argv) {
        eprintln!("spatial_torques: {e:#}");
        std::process::exit(1);
    }
}
