//! A minimal stderr logger for our nodes: `LEVEL message`, one line each (the `continuum launch`
//! supervisor prefixes every line with the node name). The level comes from `--ros-args --log-level`
//! or `RUST_LOG` (error, warn, info, debug, trace); default info. `RUST_LOG` may also hold comma-separated
//! `target=level` directives for a module prefix, as `env_logger` reads them
//! (`RUST_LOG=info,rustdds::discovery=debug`: RustDDS's discovery at debug, everything else as before).

use log::{Level, LevelFilter, Log, Metadata, Record};
use std::io::Write;

struct StderrLogger;

/// `(target prefix, level)` directives from `RUST_LOG`, longest prefix first; set once by [`init`].
static DIRECTIVES: std::sync::OnceLock<Vec<(String, LevelFilter)>> = std::sync::OnceLock::new();

/// The level of the longest directive whose prefix `target` starts with (module paths: `a::b` matches `a::b`
/// and `a::b::c`, not `a::bc`).
fn directive_for(target: &str) -> Option<LevelFilter> {
    DIRECTIVES.get()?.iter().find_map(|(p, l)| {
        let hit =
            target == p || (target.starts_with(p.as_str()) && target[p.len()..].starts_with("::"));
        hit.then_some(*l)
    })
}

fn parse_level(s: &str) -> Option<LevelFilter> {
    Some(match s.trim().to_ascii_lowercase().as_str() {
        "off" => LevelFilter::Off,
        "error" | "fatal" => LevelFilter::Error,
        "warn" | "warning" => LevelFilter::Warn,
        "info" => LevelFilter::Info,
        "debug" => LevelFilter::Debug,
        "trace" => LevelFilter::Trace,
        _ => return None,
    })
}

/// `RUST_LOG` → (default level of the bare entry, `target=level` directives longest first).
fn parse_rust_log(v: &str) -> (Option<LevelFilter>, Vec<(String, LevelFilter)>) {
    let mut default = None;
    let mut dirs = Vec::new();
    for part in v.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part.split_once('=') {
            Some((t, l)) => {
                if let Some(l) = parse_level(l) {
                    dirs.push((t.trim().to_string(), l));
                }
            }
            None => default = parse_level(part).or(default),
        }
    }
    dirs.sort_by_key(|(t, _)| std::cmp::Reverse(t.len()));
    (default, dirs)
}

static MUTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// The default level (a `LevelFilter` as usize; Info until [`init`]).
static DEFAULT: std::sync::atomic::AtomicUsize =
    std::sync::atomic::AtomicUsize::new(LevelFilter::Info as usize);

fn default_level() -> LevelFilter {
    LevelFilter::iter()
        .nth(DEFAULT.load(std::sync::atomic::Ordering::Relaxed))
        .unwrap_or(LevelFilter::Info)
}

/// From now on print only our own messages (used at teardown, see `RosNode`'s `Drop`).
pub fn mute_dependencies() {
    MUTED.store(true, std::sync::atomic::Ordering::SeqCst);
}

impl Log for StderrLogger {
    fn enabled(&self, m: &Metadata) -> bool {
        if let Some(l) = directive_for(m.target()) {
            return m.level() <= l;
        }
        let default = default_level();
        if m.level() > default {
            return false;
        }
        // RustDDS and ros2-client are chatty (warnings per packet during discovery): errors only unless debug.
        let ours = m.target().starts_with("continuum_control")
            || m.target().starts_with("shoulder_controller");
        if MUTED.load(std::sync::atomic::Ordering::Relaxed) {
            return ours;
        }
        ours || m.level() <= Level::Error || default >= LevelFilter::Debug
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

/// Install the logger once (later calls only change the level). `level` (`--log-level`) wins over the bare level
/// of `RUST_LOG`; `RUST_LOG`'s `target=level` directives apply either way.
pub fn init(level: Option<&str>) {
    let (env_default, dirs) = std::env::var("RUST_LOG")
        .map(|v| parse_rust_log(&v))
        .unwrap_or((None, Vec::new()));
    let default = level
        .and_then(parse_level)
        .or(env_default)
        .unwrap_or(LevelFilter::Info);
    let max = dirs.iter().map(|(_, l)| *l).fold(default, |a, b| a.max(b));
    let _ = DIRECTIVES.set(dirs);
    DEFAULT.store(default as usize, std::sync::atomic::Ordering::Relaxed);
    let _ = log::set_logger(&LOGGER);
    log::set_max_level(max);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rust_log_directives_parse_and_longest_prefix_wins() {
        let (d, dirs) = parse_rust_log("info, rustdds=warn ,rustdds::discovery=debug,bogus=loud");
        assert_eq!(d, Some(LevelFilter::Info));
        assert_eq!(
            dirs,
            vec![
                ("rustdds::discovery".to_string(), LevelFilter::Debug),
                ("rustdds".to_string(), LevelFilter::Warn)
            ]
        );
        assert_eq!(parse_rust_log("debug").0, Some(LevelFilter::Debug));
        assert_eq!(parse_rust_log("nonsense").0, None);
        for l in LevelFilter::iter() {
            DEFAULT.store(l as usize, std::sync::atomic::Ordering::Relaxed);
            assert_eq!(default_level(), l, "the stored default round-trips");
        }
        DEFAULT.store(
            LevelFilter::Info as usize,
            std::sync::atomic::Ordering::Relaxed,
        );
    }
}
