//! A throttled warning ([`Throttle`]): what a subscription or a service logs about bad input, at most once per
//! interval, never per sample.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// A throttled warning: at most one line per `every`, with the number of suppressed repeats.
pub struct Throttle {
    every: Duration,
    last: Mutex<Option<Instant>>,
    suppressed: AtomicU64,
}

impl Throttle {
    /// Warn at most once per `every`.
    pub fn new(every: Duration) -> Throttle {
        Throttle {
            every,
            last: Mutex::new(None),
            suppressed: AtomicU64::new(0),
        }
    }
    /// Log `msg()` unless throttled (the closure only runs when a line is printed).
    pub fn warn(&self, msg: impl FnOnce() -> String) {
        let now = Instant::now();
        let Ok(mut last) = self.last.try_lock() else {
            self.suppressed.fetch_add(1, Ordering::Relaxed);
            return;
        };
        if last.is_some_and(|l| now.duration_since(l) < self.every) {
            self.suppressed.fetch_add(1, Ordering::Relaxed);
            return;
        }
        *last = Some(now);
        let n = self.suppressed.swap(0, Ordering::Relaxed);
        if n > 0 {
            log::warn!("{} ({n} similar suppressed)", msg());
        } else {
            log::warn!("{}", msg());
        }
    }
}
