//! The lock-free handover from subscription callbacks to the loop thread: [`Latest`] (the newest value of a
//! stream, a triple buffer, wait-free for the reader) and [`Counter`] (events counted from any thread).

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// A value with its arrival time and sequence number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped<T> {
    /// The value.
    pub value: T,
    /// When [`Latest::store`] was called.
    pub stamp: Instant,
    /// 1 for the first store, +1 per store: a changed `seq` means a new value.
    pub seq: u64,
}

const FRESH: u8 = 0b100;
const INDEX: u8 = 0b011;

/// The newest value of a stream, handed from writers (subscription callbacks) to one reader (the loop thread).
///
/// A triple buffer: the writer owns one slot, the reader one, and the third is the "back" slot, exchanged with an
/// atomic swap. Each slot is only ever touched by its current owner, so there is no data race for any `T: Copy`,
/// and [`load`](Self::load) is wait-free: it never waits for a writer. Writers serialise among themselves on a
/// mutex the reader never touches. Meant for one reader; a `load` that finds another `load` in progress returns
/// `None` and counts a [`contention`](Self::contention) miss instead of waiting.
pub struct Latest<T: Copy> {
    slots: [UnsafeCell<Option<Stamped<T>>>; 3],
    back: AtomicU8,
    writer: Mutex<u8>,
    reader: UnsafeCell<u8>,
    reading: AtomicBool,
    seq: AtomicU64,
    contention: Counter,
}

// SAFETY: slot access is partitioned by the index protocol documented on the type: the writer slot is accessed only
// under `writer`, the reader slot and `reader` only while holding `reading`, and ownership moves through `back` with
// AcqRel swaps that order the accesses. Values cross threads, hence `T: Send`.
unsafe impl<T: Copy + Send> Sync for Latest<T> {}
// SAFETY: as above; the struct owns its values.
unsafe impl<T: Copy + Send> Send for Latest<T> {}

impl<T: Copy> Default for Latest<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Copy> std::fmt::Debug for Latest<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Latest")
            .field("stores", &self.seq.load(Ordering::Relaxed))
            .field("contention", &self.contention.get())
            .finish_non_exhaustive()
    }
}

impl<T: Copy> Latest<T> {
    /// Empty: `load` returns `None` until the first `store`.
    pub fn new() -> Self {
        Latest {
            slots: [
                UnsafeCell::new(None),
                UnsafeCell::new(None),
                UnsafeCell::new(None),
            ],
            back: AtomicU8::new(1),
            writer: Mutex::new(0),
            reader: UnsafeCell::new(2),
            reading: AtomicBool::new(false),
            seq: AtomicU64::new(0),
            contention: Counter::new(),
        }
    }

    /// Publishes `value`, stamped now. Never blocks the reader; concurrent writers wait for each other briefly.
    pub fn store(&self, value: T) {
        self.store_at(value, Instant::now())
    }

    /// [`store`](Self::store) with a given stamp (under sim time: the sim clock's instant of the message's header
    /// stamp).
    pub fn store_at(&self, value: T, stamp: Instant) {
        let mut w = self.writer.lock().unwrap_or_else(|e| e.into_inner());
        let seq = self.seq.fetch_add(1, Ordering::Relaxed) + 1;
        // SAFETY: slot `*w` is owned by the writer side, and we hold the writer mutex.
        unsafe { *self.slots[*w as usize].get() = Some(Stamped { value, stamp, seq }) };
        let old = self.back.swap(*w | FRESH, Ordering::AcqRel);
        *w = old & INDEX;
    }

    /// The newest stored value (the same one again if nothing new arrived), `None` before the first store.
    /// Wait-free and allocation-free.
    pub fn load(&self) -> Option<Stamped<T>> {
        if self.reading.swap(true, Ordering::Acquire) {
            self.contention.inc();
            return None;
        }
        // SAFETY: `reading` gives exclusive access to `reader` and the reader-owned slot.
        let v = unsafe {
            let r = &mut *self.reader.get();
            if self.back.load(Ordering::Relaxed) & FRESH != 0 {
                let old = self.back.swap(*r, Ordering::AcqRel);
                *r = old & INDEX;
            }
            *self.slots[*r as usize].get()
        };
        self.reading.store(false, Ordering::Release);
        v
    }

    /// Number of stores so far.
    pub fn stores(&self) -> u64 {
        self.seq.load(Ordering::Relaxed)
    }

    /// Loads refused because another load was in progress.
    pub fn contention(&self) -> u64 {
        self.contention.get()
    }
}

/// An event counter shared between threads (dropped inputs, rejected commands, ...). Relaxed atomics.
#[derive(Debug, Default)]
pub struct Counter(AtomicU64);

impl Counter {
    /// Zero.
    pub const fn new() -> Self {
        Counter(AtomicU64::new(0))
    }

    /// Adds one.
    pub fn inc(&self) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }

    /// Adds `n`.
    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }

    /// The count.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }

    /// The count, resetting it to zero.
    pub fn take(&self) -> u64 {
        self.0.swap(0, Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn latest_is_never_torn_under_concurrency() {
        #[derive(Clone, Copy)]
        struct Big {
            k: i64,
            neg: [i64; 15],
        }
        let l = Arc::new(Latest::<Big>::new());
        assert!(l.load().is_none());
        const N: i64 = 200_000;
        let w = {
            let l = l.clone();
            std::thread::spawn(move || {
                for k in 1..=N {
                    l.store(Big { k, neg: [-k; 15] });
                }
            })
        };
        let mut last_seq = 0;
        let mut last_k = 0;
        let mut loads = 0u64;
        loop {
            if let Some(s) = l.load() {
                assert!(
                    s.value.neg.iter().all(|&x| x == -s.value.k),
                    "torn read at k = {}",
                    s.value.k
                );
                assert!(
                    s.seq >= last_seq && s.value.k >= last_k,
                    "went back in time"
                );
                assert_eq!(s.seq as i64, s.value.k, "seq counts stores");
                last_seq = s.seq;
                last_k = s.value.k;
                if s.value.k == N {
                    break;
                }
            }
            loads += 1;
        }
        w.join().unwrap();
        assert!(loads > 0);
        assert_eq!(l.stores(), N as u64);
        assert_eq!(
            l.load().unwrap().value.k,
            N,
            "the last value stays available"
        );
        assert_eq!(l.contention(), 0);
    }

    #[test]
    fn latest_with_two_writers() {
        let l = Arc::new(Latest::<(i64, i64)>::new());
        let ws: Vec<_> = (0..2)
            .map(|id| {
                let l = l.clone();
                std::thread::spawn(move || {
                    for k in 0..50_000i64 {
                        let v = k * 2 + id;
                        l.store((v, -v));
                    }
                })
            })
            .collect();
        while ws.iter().any(|w| !w.is_finished()) {
            if let Some(s) = l.load() {
                assert_eq!(s.value.0, -s.value.1);
            }
        }
        for w in ws {
            w.join().unwrap();
        }
        assert_eq!(l.stores(), 100_000);
    }

    #[test]
    fn counter_counts() {
        let c = Counter::new();
        c.inc();
        c.add(4);
        assert_eq!(c.get(), 5);
        assert_eq!(c.take(), 5);
        assert_eq!(c.get(), 0);
    }
}
