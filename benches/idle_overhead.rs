//! The runtime's own cost per idle 1 kHz node, against the cost of merely waking up at 1 kHz, in the same run.
//!
//! On a VM every wake-up costs kernel and hypervisor time that is charged to the thread that wakes (on the 2-core
//! VM of this project, 60-80 % of an idle node's loop-thread samples in `perf record` are `finish_task_switch`).
//! So the figure that belongs to our runtime is the difference between:
//! - **reference**: a bare thread of this process that does nothing but `clock_nanosleep` to absolute 1 ms
//!   deadlines, with the loop threads' scheduling (`SCHED_FIFO` 50 where permitted, as `LoopOptions::default`);
//! - **idle node**: the real `shoulder_controller` process (`trigger: timer`, no hardware: it sends its safe command
//!   and its state at 1 kHz), every thread of it (loop, tokio, DDS writer, RustDDS).
//!
//! CPU = the scheduler's run time of each thread (`/proc/.../schedstat`), over the same window length, alternated
//! (reference, node, reference, node, ...) `IDLE_OVERHEAD_ROUNDS` times (default 3), medians reported.
//! Goal of the runtime issue: overhead (node − reference) ≤ 0.02 core.
//!
//! Run: `cargo bench --bench idle_overhead` (`IDLE_OVERHEAD_SECS`, default 10 s per window).

use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use continuum_control::bus::rt::{setup_loop_thread, LoopOptions};

/// Run time [s] of one thread from its schedstat file, `None` if gone.
fn schedstat_s(path: &str) -> Option<f64> {
    let s = std::fs::read_to_string(path).ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Sum of the run times [s] of every thread of `pid`.
fn process_cpu_s(pid: u32) -> f64 {
    let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return 0.0;
    };
    dir.flatten()
        .filter_map(|e| {
            schedstat_s(&format!(
                "/proc/{pid}/task/{}/schedstat",
                e.file_name().to_string_lossy()
            ))
        })
        .sum()
}

fn add_ns(t: &mut libc::timespec, ns: i64) {
    t.tv_nsec += ns;
    while t.tv_nsec >= 1_000_000_000 {
        t.tv_nsec -= 1_000_000_000;
        t.tv_sec += 1;
    }
}

/// The reference: a thread sleeping to absolute 1 ms deadlines for `secs`; returns its run time per second.
fn reference(secs: f64) -> (f64, bool) {
    let stop = Arc::new(AtomicBool::new(false));
    let st = stop.clone();
    let h = std::thread::spawn(move || {
        let (fifo, _) = setup_loop_thread(&LoopOptions::default());
        // SAFETY: gettid and clock_* write only the values they are given.
        let tid = unsafe { libc::syscall(libc::SYS_gettid) };
        let path = format!("/proc/self/task/{tid}/schedstat");
        let mut t = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
        // one second to settle, then the window
        let mut c0 = None;
        let t0 = Instant::now();
        let mut k = 0u64;
        while !st.load(Ordering::Relaxed) {
            add_ns(&mut t, 1_000_000);
            unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &t,
                    std::ptr::null_mut(),
                )
            };
            k += 1;
            if k == 1000 {
                c0 = Some((schedstat_s(&path).unwrap_or(0.0), Instant::now()));
            }
            if let Some((_, w0)) = c0 {
                if w0.elapsed().as_secs_f64() >= secs {
                    break;
                }
            }
        }
        let (cpu0, w0) = c0.unwrap_or((0.0, t0));
        let cpu = schedstat_s(&path).unwrap_or(0.0) - cpu0;
        (cpu / w0.elapsed().as_secs_f64(), fifo)
    });
    let r = h.join().expect("reference thread");
    stop.store(true, Ordering::Relaxed);
    r
}

/// The idle node: `shoulder_controller` alone in timer mode; its whole CPU per second over `secs` after 3 s.
fn idle_node(secs: f64, domain: u16) -> f64 {
    let mut child = Command::new(env!("CARGO_BIN_EXE_shoulder_controller"))
        .args([
            "--ros-args",
            "--params-file",
            concat!(env!("CARGO_MANIFEST_DIR"), "/config/shoulder.yaml"),
            "-p",
            "trigger:=timer",
        ])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn shoulder_controller");
    std::thread::sleep(Duration::from_secs(3));
    let (c0, t0) = (process_cpu_s(child.id()), Instant::now());
    std::thread::sleep(Duration::from_secs_f64(secs));
    let (c1, dt) = (process_cpu_s(child.id()), t0.elapsed().as_secs_f64());
    let alive = child.try_wait().ok().flatten().is_none();
    // SAFETY: SIGINT to our own child (its orderly exit), then wait; SIGKILL if it does not go.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let t = Instant::now();
    while child.try_wait().ok().flatten().is_none() {
        if t.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            let _ = child.wait();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(alive, "shoulder_controller exited during the window");
    (c1 - c0) / dt
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let secs: f64 = std::env::var("IDLE_OVERHEAD_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let rounds: usize = std::env::var("IDLE_OVERHEAD_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let domain = 140 + (std::process::id() % 20) as u16;
    let (mut refs, mut nodes) = (Vec::new(), Vec::new());
    let mut fifo = false;
    for _ in 0..rounds {
        let (r, f) = reference(secs);
        fifo = f;
        refs.push(r);
        nodes.push(idle_node(secs, domain));
    }
    let (r, n) = (median(refs.clone()), median(nodes.clone()));
    println!(
        "idle_overhead: {rounds} rounds of {secs} s, CPU from schedstat (cores); reference thread {}",
        if fifo { "SCHED_FIFO 50" } else { "SCHED_OTHER (FIFO not permitted)" }
    );
    println!("  reference (bare 1 kHz clock_nanosleep): median {r:.4}  runs {refs:.4?}");
    println!("  idle shoulder_controller (all threads): median {n:.4}  runs {nodes:.4?}");
    println!(
        "  runtime overhead (node - reference): {:.4} core; node / reference {:.2}",
        n - r,
        n / r
    );
}
