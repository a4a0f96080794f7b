//! How late this host wakes a thread from an absolute-deadline sleep: the
//! floor under the node's tick lateness, measured without the node.
//!
//! ```text
//! cargo build --release --examples
//! target/release/examples/wakeup [SECONDS]
//! ```
//! A loop of `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` to deadlines
//! 1 ms apart (default 30 s), with a 1 ns timer slack and SCHED_FIFO
//! priority 50 when allowed, as the node's tick thread does. Prints the
//! lateness percentiles. No network is used.

fn now_ns() -> i128 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes a timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    i128::from(ts.tv_sec) * 1_000_000_000 + i128::from(ts.tv_nsec)
}

fn main() {
    let seconds: u64 = std::env::args()
        .nth(1)
        .map_or(Ok(30), |s| s.parse())
        .unwrap_or_else(|_| {
            eprintln!("usage: wakeup [SECONDS]");
            std::process::exit(2);
        });
    // SAFETY: plain syscalls on this thread with valid arguments.
    let fifo = unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1u64);
        let p = libc::sched_param { sched_priority: 50 };
        libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) == 0
    };
    let period: i128 = 1_000_000;
    let n = seconds * 1000;
    let start = now_ns() + period;
    let mut late_us = Vec::with_capacity(n as usize);
    for k in 0..n {
        let deadline = start + i128::from(k) * period;
        let ts = libc::timespec {
            tv_sec: (deadline / 1_000_000_000) as libc::time_t,
            tv_nsec: (deadline % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: an absolute sleep on a timespec we own; EINTR only ends it early.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        late_us.push((now_ns() - deadline) as f64 * 1e-3);
    }
    late_us.sort_by(f64::total_cmp);
    let p = |q: f64| flexcrank::study::percentile(&late_us, q);
    println!(
        "{n} wake-ups at 1 kHz, SCHED_FIFO {}: lateness p50 {:.0} µs, p99 {:.0} µs, p99.9 {:.0} µs, max {:.0} µs",
        if fifo { "yes" } else { "no" },
        p(50.0),
        p(99.0),
        p(99.9),
        late_us.last().copied().unwrap_or(f64::NAN)
    );
}
