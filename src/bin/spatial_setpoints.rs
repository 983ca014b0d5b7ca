//! Node `spatial_setpoints`: see [`continuum_control::bus::nodes::spatial_setpoints`].
fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = continuum_control::bus::nodes::spatial_setpoints::run(argv) {
        eprintln!("spatial_setpoints: {e:#}");
        std::process::exit(1);
    }
}
