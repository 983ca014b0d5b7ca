//! The wake-up of an `on_state` loop ([`Wake`]): a subscription of the node's primary input notifies it, with
//! the arrival and the header stamp of that input.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Wakes an `on_state` loop thread from a subscription (a binary semaphore on the thread's park token).
pub struct Wake {
    thread: std::sync::OnceLock<std::thread::Thread>,
    pending: AtomicBool,
    epoch: Instant,
    /// Arrival of the latest input, ns after `epoch` (0: none yet).
    arrived: AtomicU64,
    /// Header stamp of the latest input, ns (0: none, or it had none).
    stamp: AtomicU64,
}

impl Default for Wake {
    fn default() -> Self {
        Wake {
            thread: std::sync::OnceLock::new(),
            pending: AtomicBool::new(false),
            epoch: Instant::now(),
            arrived: AtomicU64::new(0),
            stamp: AtomicU64::new(0),
        }
    }
}

impl Wake {
    /// A new input arrived, with this header stamp (ns; `None` if it has none).
    pub fn notify(&self, stamp_ns: Option<u64>) {
        let ns = self.epoch.elapsed().as_nanos() as u64;
        self.arrived.store(ns.max(1), Ordering::Relaxed);
        self.stamp.store(stamp_ns.unwrap_or(0), Ordering::Relaxed);
        self.pending.store(true, Ordering::Release);
        if let Some(t) = self.thread.get() {
            t.unpark();
        }
    }
    /// Waits until notified (true) or `until` (false).
    pub(super) fn wait(&self, until: Instant) -> bool {
        loop {
            if self.pending.swap(false, Ordering::AcqRel) {
                return true;
            }
            let now = Instant::now();
            if now >= until {
                return false;
            }
            std::thread::park_timeout(until - now);
        }
    }
    /// When the latest input arrived (`None` before the first).
    pub(super) fn last_arrival(&self) -> Option<Instant> {
        match self.arrived.load(Ordering::Relaxed) {
            0 => None,
            ns => Some(self.epoch + Duration::from_nanos(ns)),
        }
    }
    /// The header stamp of the latest input, ns (`None` before the first or if it had none).
    pub(super) fn last_stamp(&self) -> Option<u64> {
        match self.stamp.load(Ordering::Relaxed) {
            0 => None,
            ns => Some(ns),
        }
    }
    /// When the latest input turns stale for a watchdog of `timeout`: just past it, so the cycle run then already
    /// sees it stale; `None` before the first input.
    pub(super) fn stale_at(&self, timeout: Duration) -> Option<Instant> {
        self.last_arrival()
            .map(|a| a + timeout + Duration::from_micros(50))
    }
    /// Wakes the calling thread from now on (an `on_state` loop thread, once, before it waits).
    pub(super) fn bind_to_current_thread(&self) {
        let _ = self.thread.set(std::thread::current());
    }
    /// Whether a notification is waiting, taking it (a shared loop's poll of an `on_state` member).
    pub(super) fn take_pending(&self) -> bool {
        self.pending.swap(false, Ordering::AcqRel)
    }
    /// Whether a notification is waiting (leaving it).
    pub(super) fn is_pending(&self) -> bool {
        self.pending.load(Ordering::Acquire)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A notification that comes before the wait is not lost (a binary semaphore: several count once), and
    /// the wait takes it.
    #[test]
    fn a_notification_before_the_wait_is_kept_once() {
        let w = Wake::default();
        assert!(!w.wait(Instant::now()), "nothing yet: the deadline passed");
        assert_eq!(w.last_arrival(), None);
        w.notify(Some(5_000));
        w.notify(Some(6_000));
        assert!(w.is_pending());
        assert!(w.wait(Instant::now()));
        assert!(!w.wait(Instant::now()), "taken");
        assert_eq!(w.last_stamp(), Some(6_000));
        w.notify(None);
        assert_eq!(w.last_stamp(), None, "an input without a header stamp");
        assert!(w.take_pending());
        assert!(!w.take_pending());
    }

    /// The latest input turns stale just past the watchdog's timeout after it arrived.
    #[test]
    fn stale_just_past_the_timeout() {
        let w = Wake::default();
        let timeout = Duration::from_millis(20);
        assert_eq!(w.stale_at(timeout), None);
        let before = Instant::now();
        w.notify(None);
        let after = Instant::now();
        let s = w.stale_at(timeout).unwrap();
        assert!(s > before + timeout, "{s:?}");
        assert!(s <= after + timeout + Duration::from_millis(1));
    }
}
