//! A minimal stderr logger for our nodes: `LEVEL message`, one line each (the `continuum launch`
//! supervisor prefixes every line with the node name). The level comes from `--ros-args --log-level`
//! or `RUST_LOG` (error, warn, info, debug, trace); default info.

use log::{Level, LevelFilter, Log, Metadata, Record};
use std::io::Write;

struct StderrLogger;

static MUTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// From now on print only our own messages (used at teardown, see `RosNode`'s `Drop`).
pub fn mute_dependencies() {
    MUTED.store(true, std::sync::atomic::Ordering::SeqCst);
}

impl Log for StderrLogger {
    fn enabled(&self, m: &Metadata) -> bool {
        // RustDDS and ros2-client are chatty (warnings per packet during discovery): errors only unless debug.
        let ours = m.target().starts_with("continuum_control")
            || m.target().starts_with("shoulder_controller");
        if MUTED.load(std::sync::atomic::Ordering::Relaxed) {
            return ours;
        }
        ours || m.level() <= Level::Error || log::max_level() >= LevelFilter::Debug
    }
    fn log(&self, r: &Record) {
        if self.enabled(r.metadata()) {
            if is_clock_type_notice(r) && log::max_level() < LevelFilter::Debug {
                return;
            }
            let mut e = std::io::stderr().lock();
            let _ = writeln!(e, "{:<5} {}", r.level(), r.args());
        }
    }
    fn flush(&self) {}
}

/// ros2-client 0.12's spinner subscribes `/clock` as `builtin_interfaces/Time` (wire-identical to the
/// `rosgraph_msgs/Clock` the lock-step hardware publishes, as ROS does); RustDDS reports the two type names as an
/// "inconsistent topic update" at error level on every discovery of our `/clock` writer. That one known notice is
/// shown at debug level only.
fn is_clock_type_notice(r: &Record) -> bool {
    r.level() == Level::Error
        && r.target().starts_with("rustdds")
        && r.args().as_str().is_none()
        && {
            let m = r.args().to_string();
            m.starts_with("Inconsistent topic update")
                && m.contains("builtin_interfaces::msg::dds_::Time_")
                && m.contains("rosgraph_msgs::msg::dds_::Clock_")
        }
}

static LOGGER: StderrLogger = StderrLogger;

/// Install the logger once (later calls only change the level).
pub fn init(level: Option<&str>) {
    let env = std::env::var("RUST_LOG").ok();
    let lvl = level
        .or(env.as_deref())
        .unwrap_or("info")
        .to_ascii_lowercase();
    let filter = match lvl.as_str() {
        "error" | "fatal" => LevelFilter::Error,
        "warn" | "warning" => LevelFilter::Warn,
        "debug" => LevelFilter::Debug,
        "trace" => LevelFilter::Trace,
        _ => LevelFilter::Info,
    };
    let _ = log::set_logger(&LOGGER);
    log::set_max_level(filter);
}
