//! Pacing a loop against absolute deadlines on CLOCK_MONOTONIC: the tick
//! loop's timing, and the bare wake-up loop that measures the host's own
//! floor under it (`examples/wakeup`, `examples/node_bench`).
//!
//! Absolute sleeps do not drift; a 1 ns timer slack makes the kernel wake
//! the thread at the deadline instead of up to 50 µs later (the default
//! slack); optionally the last `spin` before each deadline is spent
//! spinning, which removes the wake-up latency at the cost of that much CPU.

use std::time::Duration;

fn now_ts() -> libc::timespec {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes a timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts
}

/// CLOCK_MONOTONIC now, ns.
pub fn monotonic_ns() -> i128 {
    let ts = now_ts();
    i128::from(ts.tv_sec) * 1_000_000_000 + i128::from(ts.tv_nsec)
}

/// Deadlines `start + k·period`.
#[derive(Debug, Clone)]
pub struct Pacer {
    start_ns: i128,
    period_ns: i128,
    spin_ns: i128,
}

impl Pacer {
    /// Deadlines every `period` from now, spinning the last `spin` before
    /// each; sets this thread's timer slack to 1 ns.
    pub fn new(period: Duration, spin: Duration) -> Self {
        // SAFETY: prctl with PR_SET_TIMERSLACK takes an integer argument.
        unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
        Pacer {
            start_ns: monotonic_ns(),
            period_ns: period.as_nanos() as i128,
            spin_ns: spin.as_nanos() as i128,
        }
    }

    /// The period, ns.
    pub fn period_ns(&self) -> i128 {
        self.period_ns
    }

    /// Sleeps until deadline `k`; returns how late it woke, ns (≥ 0).
    pub fn wait(&self, k: u64) -> i128 {
        let deadline = self.start_ns + i128::from(k) * self.period_ns;
        let wake = deadline - self.spin_ns;
        let ts = libc::timespec {
            tv_sec: (wake / 1_000_000_000) as libc::time_t,
            tv_nsec: (wake % 1_000_000_000) as libc::c_long,
        };
        loop {
            // SAFETY: absolute sleep on CLOCK_MONOTONIC with a valid timespec.
            let r = unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                )
            };
            if r != libc::EINTR {
                break;
            }
        }
        let mut now = monotonic_ns();
        while now < deadline {
            std::hint::spin_loop();
            now = monotonic_ns();
        }
        now - deadline
    }
}

/// Asks for SCHED_FIFO priority 50 (below the kernel's own threads) for
/// this thread, as real-time control loops do; returns whether it was
/// granted (or the error number).
pub fn raise_priority() -> Result<(), i32> {
    let param = libc::sched_param { sched_priority: 50 };
    // SAFETY: pthread_self is this thread; param is a valid sched_param.
    let r = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if r == 0 {
        Ok(())
    } else {
        Err(r)
    }
}

/// The bare wake-up loop: `n` absolute sleeps `period` apart on this
/// thread, with the tick loop's timer slack and priority; returns each
/// wake-up's lateness in µs, in order, and whether SCHED_FIFO was granted.
pub fn measure_wakeups(n: u64, period: Duration) -> (Vec<f64>, bool) {
    let fifo = raise_priority().is_ok();
    let pacer = Pacer::new(period, Duration::ZERO);
    let late = (1..=n).map(|k| pacer.wait(k) as f64 * 1e-3).collect();
    (late, fifo)
}
