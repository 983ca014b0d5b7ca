//! Node `fake_hardware`: see [`continuum_control::bus::nodes::fake_hardware`].
fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = continuum_control::bus::nodes::fake_hardware::run(argv) {
        eprintln!("fake_hardware: {e:#}");
        std::process::exit(1);
    }
}
