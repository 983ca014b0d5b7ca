//! Node `boundary_damper`: see [`continuum_control::bus::nodes::boundary_damper`].
fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = continuum_control::bus::nodes::boundary_damper::run(argv) {
        eprintln!("boundary_damper: {e:#}");
        std::process::exit(1);
    }
}
