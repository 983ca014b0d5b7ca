//! Node `shoulder_controller`: see [`continuum_control::bus::nodes::shoulder_controller`].
fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = continuum_control::bus::nodes::shoulder_controller::run(argv) {
        eprintln!("shoulder_controller: {e:#}");
        std::process::exit(1);
    }
}
