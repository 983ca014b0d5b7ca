//! Node `recorder`: see [`continuum_control::bus::record::recorder`].
fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = continuum_control::bus::record::run(argv) {
        eprintln!("recorder: {e:#}");
        std::process::exit(1);
    }
}
