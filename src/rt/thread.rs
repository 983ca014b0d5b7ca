//! The OS side of a loop thread: scheduling class (`SCHED_FIFO` where permitted), timer slack, memory locking
//! ([`setup_loop_thread`] with [`LoopOptions`]), and the priority of a process's I/O threads ([`io_priority`],
//! [`InheritedFifo`]).

use std::time::Duration;

/// How the loop thread sleeps and which OS real-time features it tries. [`Default`] is what [`crate::rt::spawn_loop`] uses.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopOptions {
    /// Wake this long before each deadline and yield-spin (`sched_yield`) the rest. Zero sleeps all the way.
    pub spin: Duration,
    /// Try `SCHED_FIFO` at this priority (1..=99) for the loop thread; silently stay `SCHED_OTHER` if refused.
    pub fifo_priority: Option<i32>,
    /// Try `mlockall(MCL_CURRENT | MCL_FUTURE)` (process-wide, once) when it cannot make later allocations fail:
    /// only as root or with an unlimited `RLIMIT_MEMLOCK`.
    pub lock_memory: bool,
}

impl Default for LoopOptions {
    /// SCHED_FIFO 50 where permitted, memory locked where it cannot make allocations fail, **no yield-spin**.
    /// Measured (`benches/loop_jitter.rs`, 1 kHz, 2 × 20 s, 2-core VM, root so FIFO was granted): period jitter
    /// p50/p99 0.07–0.08 / 0.3–24 µs with FIFO + 50 µs yield-spin, 1.6–1.7 / 38–52 µs with FIFO and no spin,
    /// 1.1–1.3 / 270–540 µs with neither, against 62 / 87–3200 µs for a naive `sleep(period)` loop. The spin
    /// costs ~5 % of a core per 1 kHz loop (≈ 1 % without): seven such loops spent a third of a core spinning, so
    /// the default is FIFO without spin (tens of µs of jitter, far below the 1 ms period); `spin` buys sub-µs
    /// jitter for one loop that needs it.
    fn default() -> Self {
        LoopOptions {
            spin: Duration::ZERO,
            fifo_priority: Some(50),
            lock_memory: true,
        }
    }
}

/// The yield-spin margin the jitter benchmark compares (not the default: see [`LoopOptions::default`]).
pub const BENCH_SPIN: Duration = Duration::from_micros(50);

/// Makes the calling thread a loop thread: minimal timer slack, SCHED_FIFO at `opts.fifo_priority` if permitted,
/// memory locked if `opts.lock_memory` (and it cannot make allocations fail). Returns (FIFO on, memory locked).
pub fn setup_loop_thread(opts: &LoopOptions) -> (bool, bool) {
    let fifo = os::setup_thread(opts.fifo_priority);
    let locked = opts.lock_memory && os::lock_memory_once();
    (fifo, locked)
}

/// A `SCHED_FIFO` priority for a node process's I/O threads (the DDS participant's threads, the tokio runtime, the
/// DDS writer thread) to set with [`IO_PRIORITY_ENV`]: below the loop threads' [`LoopOptions::default`] 50, above
/// every `SCHED_OTHER` process (the one measured below).
///
/// By default the I/O threads stay `SCHED_OTHER`. FIFO I/O helps a control pair on a machine loaded by *other*
/// work (measured with `launch_scripts/two_hosts.py`, shoulder controller and hardware on two hosts, at 10 % loss
/// each way: `SCHED_OTHER` I/O 27 SAFE cycles in 10 s and a sensor → actuator latency p99 of 2.7 ms, FIFO I/O
/// 1 SAFE cycle and 0.8 ms), but with every control process's I/O threads FIFO on a 2-core machine the
/// `SCHED_OTHER` rest of the graph — a user's rclpy nodes, a recorder, our own test probes — waits behind them
/// (a fresh-clone CI run with FIFO I/O everywhere failed on starved rclpy tests), so it is opt-in.
pub const IO_FIFO_PRIORITY: i32 = 40;

/// Environment variable setting a node process's I/O thread policy: a `SCHED_FIFO` priority 1 ..= 49, or 0 / unset
/// for `SCHED_OTHER` (the default).
pub const IO_PRIORITY_ENV: &str = "CONTINUUM_IO_PRIORITY";

/// The I/O thread priority of this process: [`IO_PRIORITY_ENV`] if set to 1 ..= 49, else `None` (`SCHED_OTHER`).
pub fn io_priority() -> Option<i32> {
    match std::env::var(IO_PRIORITY_ENV) {
        Ok(v) => match v.trim().parse::<i32>() {
            Ok(0) => None,
            Ok(p) if (1..=49).contains(&p) => Some(p),
            _ => {
                eprintln!(
                    "{IO_PRIORITY_ENV} = {v:?} ignored: allowed are 0 (SCHED_OTHER, the default) or a SCHED_FIFO \
                     priority in [1, 49]; the I/O threads stay SCHED_OTHER"
                );
                None
            }
        },
        Err(_) => None,
    }
}

/// While alive, the calling thread runs `SCHED_FIFO` at a priority, so the threads it spawns inherit it (glibc's
/// default `PTHREAD_INHERIT_SCHED`); dropping it gives the calling thread its previous policy back.
pub struct InheritedFifo {
    prio: Option<i32>,
    #[cfg(target_os = "linux")]
    prev: Option<(libc::c_int, libc::sched_param)>,
}

impl InheritedFifo {
    /// `SCHED_FIFO` `prio` (1..=99) for the calling thread if permitted (root or `RLIMIT_RTPRIO`), else nothing.
    pub fn new(prio: Option<i32>) -> InheritedFifo {
        #[cfg(target_os = "linux")]
        {
            let Some(prio) = prio else {
                return InheritedFifo {
                    prio: None,
                    prev: None,
                };
            };
            // SAFETY: plain scheduling syscalls on the calling thread with valid arguments.
            unsafe {
                let mut policy: libc::c_int = 0;
                let mut param = libc::sched_param { sched_priority: 0 };
                if libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) != 0 {
                    return InheritedFifo {
                        prio: None,
                        prev: None,
                    };
                }
                let fifo = libc::sched_param {
                    sched_priority: prio.clamp(1, 99),
                };
                if libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &fifo) == 0 {
                    InheritedFifo {
                        prio: Some(fifo.sched_priority),
                        prev: Some((policy, param)),
                    }
                } else {
                    InheritedFifo {
                        prio: None,
                        prev: None,
                    }
                }
            }
        }
        #[cfg(not(target_os = "linux"))]
        {
            let _ = prio;
            InheritedFifo { prio: None }
        }
    }

    /// The priority granted, `None` if refused or not asked for.
    pub fn priority(&self) -> Option<i32> {
        self.prio
    }
}

impl Drop for InheritedFifo {
    fn drop(&mut self) {
        #[cfg(target_os = "linux")]
        if let Some((policy, param)) = self.prev.take() {
            // SAFETY: restores the calling thread's own earlier policy (valid values read from the kernel).
            unsafe {
                libc::pthread_setschedparam(libc::pthread_self(), policy, &param);
            }
        }
    }
}

/// OS specifics: scheduling class, memory locking.
mod os {

    /// Minimal timer slack and, if permitted, SCHED_FIFO for the calling thread. Returns whether FIFO is on.
    #[cfg(target_os = "linux")]
    pub(super) fn setup_thread(fifo_priority: Option<i32>) -> bool {
        // SAFETY: plain syscalls on the calling thread with valid arguments; failures are reported by return value.
        unsafe {
            libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
            match fifo_priority {
                Some(prio) => {
                    let param = libc::sched_param {
                        sched_priority: prio.clamp(1, 99),
                    };
                    libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0
                }
                None => false,
            }
        }
    }

    #[cfg(not(target_os = "linux"))]
    pub(super) fn setup_thread(_fifo_priority: Option<i32>) -> bool {
        false
    }

    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` once per process, only when later allocations cannot fail because of
    /// it (root, or an unlimited RLIMIT_MEMLOCK).
    #[cfg(target_os = "linux")]
    pub(super) fn lock_memory_once() -> bool {
        static LOCKED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *LOCKED.get_or_init(|| {
            // SAFETY: plain syscalls with valid arguments.
            unsafe {
                let mut lim = libc::rlimit {
                    rlim_cur: 0,
                    rlim_max: 0,
                };
                let unlimited = libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) == 0
                    && lim.rlim_cur == libc::RLIM_INFINITY;
                if libc::geteuid() != 0 && !unlimited {
                    return false;
                }
                libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) == 0
            }
        })
    }

    #[cfg(not(target_os = "linux"))]
    pub(super) fn lock_memory_once() -> bool {
        false
    }
}
