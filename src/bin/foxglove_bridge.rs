//! Node `foxglove_bridge`: see [`continuum_control::bus::foxglove`].
fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = continuum_control::bus::foxglove::run(argv) {
        eprintln!("foxglove_bridge: {e:#}");
        std::process::exit(1);
    }
}
