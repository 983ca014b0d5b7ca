//! A small persistent worker pool (std threads, one mutex + two condition variables) for splitting the per-cut
//! work of one control cycle into contiguous chunks. Workers are started once; a [`WorkerPool::run`] call wakes
//! them, runs chunk 0 on the calling thread, and returns when every chunk is done. No allocation per call
//! (Linux futex-based `Mutex`/`Condvar`). Rayon is not in this environment's package set; spawning scoped threads
//! per call cost 37 µs – 3.9 ms per call in the backbone benches, which is why the threads persist here.
//!
//! Determinism: chunk k always covers the same index range for a given (n, threads), and each index is computed
//! by the same pure function, so the parallel result is bitwise identical to the serial one.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

type Job = dyn Fn(usize, usize) + Sync;

struct Ctrl {
    generation: u64,
    job: Option<*const Job>,
    n: usize,
    chunks: usize,
    remaining: usize,
    shutdown: bool,
}

// SAFETY: the job pointer is only dereferenced while `run` (which owns the borrow) blocks waiting for completion.
unsafe impl Send for Ctrl {}

struct Shared {
    ctrl: Mutex<Ctrl>,
    start: Condvar,
    done: Condvar,
    panicked: AtomicBool,
}

/// A persistent pool of worker threads; the caller of [`run`](Self::run) works too.
pub struct WorkerPool {
    shared: Arc<Shared>,
    handles: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for WorkerPool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "WorkerPool({} workers)", self.handles.len())
    }
}

/// The index range [lo, hi) of chunk k of `chunks` over n items (contiguous, balanced, deterministic).
pub fn chunk_range(n: usize, chunks: usize, k: usize) -> (usize, usize) {
    (k * n / chunks, (k + 1) * n / chunks)
}

impl WorkerPool {
    /// Starts `workers` threads (≥ 1); [`run`](Self::run) then splits work into workers + 1 chunks.
    pub fn new(workers: usize) -> Self {
        let shared = Arc::new(Shared {
            ctrl: Mutex::new(Ctrl {
                generation: 0,
                job: None,
                n: 0,
                chunks: 1,
                remaining: 0,
                shutdown: false,
            }),
            start: Condvar::new(),
            done: Condvar::new(),
            panicked: AtomicBool::new(false),
        });
        let handles = (0..workers.max(1))
            .map(|w| {
                let sh = shared.clone();
                std::thread::Builder::new()
                    .name(format!("dyn-worker-{w}"))
                    .spawn(move || worker(sh, w + 1))
                    .expect("spawn dynamics worker")
            })
            .collect();
        Self { shared, handles }
    }

    /// Number of chunks per call (workers + caller).
    pub fn threads(&self) -> usize {
        self.handles.len() + 1
    }

    /// Runs `f(lo, hi)` for each of the [`threads`](Self::threads) chunks of 0..n ([`chunk_range`]), chunk 0 on
    /// this thread; returns when all are done. Panics if a worker's chunk panicked.
    pub fn run(&self, n: usize, f: &(dyn Fn(usize, usize) + Sync)) {
        let chunks = self.threads();
        // SAFETY: erase the borrow's lifetime; we do not return before every worker has finished with it.
        let ptr: *const Job =
            unsafe { std::mem::transmute::<&(dyn Fn(usize, usize) + Sync), &'static Job>(f) };
        {
            let mut c = self.shared.ctrl.lock().unwrap_or_else(|e| e.into_inner());
            c.job = Some(ptr);
            c.n = n;
            c.chunks = chunks;
            c.remaining = chunks - 1;
            c.generation = c.generation.wrapping_add(1);
        }
        self.shared.start.notify_all();
        let (lo, hi) = chunk_range(n, chunks, 0);
        let mine = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(lo, hi)));
        let mut c = self.shared.ctrl.lock().unwrap_or_else(|e| e.into_inner());
        while c.remaining > 0 {
            c = self.shared.done.wait(c).unwrap_or_else(|e| e.into_inner());
        }
        c.job = None;
        drop(c);
        if let Err(p) = mine {
            std::panic::resume_unwind(p);
        }
        if self.shared.panicked.swap(false, Ordering::AcqRel) {
            panic!("a dynamics worker panicked");
        }
    }
}

fn worker(sh: Arc<Shared>, index: usize) {
    let mut seen = 0u64;
    loop {
        let (job, n, chunks) = {
            let mut c = sh.ctrl.lock().unwrap_or_else(|e| e.into_inner());
            while c.generation == seen && !c.shutdown {
                c = sh.start.wait(c).unwrap_or_else(|e| e.into_inner());
            }
            if c.shutdown {
                return;
            }
            seen = c.generation;
            (c.job, c.n, c.chunks)
        };
        if let Some(job) = job {
            let (lo, hi) = chunk_range(n, chunks, index);
            // SAFETY: `run` keeps the closure alive until `remaining` reaches 0.
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| unsafe {
                (*job)(lo, hi)
            }));
            if r.is_err() {
                sh.panicked.store(true, Ordering::Release);
            }
        }
        let mut c = sh.ctrl.lock().unwrap_or_else(|e| e.into_inner());
        c.remaining -= 1;
        if c.remaining == 0 {
            sh.done.notify_one();
        }
    }
}

impl Drop for WorkerPool {
    fn drop(&mut self) {
        {
            let mut c = self.shared.ctrl.lock().unwrap_or_else(|e| e.into_inner());
            c.shutdown = true;
        }
        self.shared.start.notify_all();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

impl WorkerPool {
    /// Like [`run`](Self::run), but the range 0..n is handed out in pieces of `grain` from a shared counter,
    /// so a thread that wakes late (or shares its core) simply takes fewer pieces: f is called on disjoint
    /// [lo, hi) covering 0..n in an order that depends on timing, so f's results must not depend on the
    /// chunking (true of the per-cut closed form: every cut is a pure function of its index).
    pub fn run_dynamic(&self, n: usize, grain: usize, f: &(dyn Fn(usize, usize) + Sync)) {
        let next = std::sync::atomic::AtomicUsize::new(0);
        let g = grain.max(1);
        let job = |_: usize, _: usize| loop {
            let lo = next.fetch_add(g, Ordering::Relaxed);
            if lo >= n {
                break;
            }
            f(lo, (lo + g).min(n));
        };
        self.run(self.threads(), &job);
    }
}

/// [`WorkerPool::run_dynamic`] when a pool is given and n ≥ `min_parallel`, else f(0, n) on this thread.
pub fn run_dynamic_maybe(
    pool: Option<&WorkerPool>,
    n: usize,
    grain: usize,
    min_parallel: usize,
    f: &(dyn Fn(usize, usize) + Sync),
) {
    match pool {
        Some(p) if n >= min_parallel => p.run_dynamic(n, grain, f),
        _ => f(0, n),
    }
}

/// Runs `f` over 0..n on the pool if there is one, else serially as one chunk `f(0, n)`.
pub fn run_maybe(pool: Option<&WorkerPool>, n: usize, f: &(dyn Fn(usize, usize) + Sync)) {
    match pool {
        Some(p) => p.run(n, f),
        None => f(0, n),
    }
}

/// A mutable slice shared with the pool's chunks, each of which takes a disjoint sub-slice.
pub struct SharedMut<T> {
    ptr: *mut T,
    len: usize,
}

// SAFETY: only disjoint sub-slices are handed out (the caller's contract of `slice`).
unsafe impl<T: Send> Sync for SharedMut<T> {}
unsafe impl<T: Send> Send for SharedMut<T> {}

impl<T> SharedMut<T> {
    /// Wraps a slice (borrowed mutably for the wrapper's lifetime by the caller's scope).
    pub fn new(s: &mut [T]) -> Self {
        Self {
            ptr: s.as_mut_ptr(),
            len: s.len(),
        }
    }

    /// The sub-slice [lo, hi).
    ///
    /// # Safety
    /// Ranges handed out concurrently must be disjoint, and the wrapped slice must outlive every use.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn slice(&self, lo: usize, hi: usize) -> &mut [T] {
        assert!(
            lo <= hi && hi <= self.len,
            "chunk [{lo}, {hi}) out of 0..{}",
            self.len
        );
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(lo), hi - lo) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    #[test]
    fn every_index_is_visited_exactly_once_over_many_calls() {
        let pool = WorkerPool::new(3);
        for n in [0usize, 1, 2, 5, 1000] {
            let hits: Vec<AtomicUsize> = (0..n).map(|_| AtomicUsize::new(0)).collect();
            for _ in 0..50 {
                pool.run(n, &|lo, hi| {
                    for h in &hits[lo..hi] {
                        h.fetch_add(1, Ordering::Relaxed);
                    }
                });
            }
            assert!(
                hits.iter().all(|h| h.load(Ordering::Relaxed) == 50),
                "n = {n}"
            );
        }
    }

    #[test]
    #[should_panic(expected = "worker panicked")]
    fn a_panicking_worker_is_reported_not_deadlocked() {
        let pool = WorkerPool::new(1);
        pool.run(10, &|lo, _| {
            if lo > 0 {
                panic!("boom");
            }
        });
    }
}
