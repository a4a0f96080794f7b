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
        Self::with_phase(period, spin, None)
    }

    /// As [`Pacer::new`], with the deadlines at `phase` past every
    /// multiple of `period` on CLOCK_MONOTONIC where a phase is given:
    /// the clock every process of the host shares, so loops given phases
    /// apart tick apart, as an EtherCAT master's SYNC0 shift places its
    /// drives' cycles. A phase of a period or more counts modulo it.
    pub fn with_phase(period: Duration, spin: Duration, phase: Option<Duration>) -> Self {
        // SAFETY: prctl with PR_SET_TIMERSLACK takes an integer argument.
        unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
        let period_ns = (period.as_nanos() as i128).max(1);
        let now = monotonic_ns();
        let start_ns = match phase {
            None => now,
            // The last instant ≡ phase (mod period) at or before now: the
            // first deadline, start + period, is within a period from now.
            Some(p) => now - (now - p.as_nanos() as i128).rem_euclid(period_ns),
        };
        Pacer {
            start_ns,
            period_ns,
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
    set_policy(libc::SCHED_FIFO, 50)
}

/// Sets this thread's scheduling policy and priority, or says the error.
fn set_policy(policy: libc::c_int, priority: libc::c_int) -> Result<(), i32> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self is this thread; param is a valid sched_param.
    match unsafe { libc::pthread_setschedparam(libc::pthread_self(), policy, &param) } {
        0 => Ok(()),
        r => Err(r),
    }
}

/// Returns this thread to the normal policy (SCHED_OTHER, nice 0), where
/// [`raise_priority`] undoes it.
///
/// A SCHED_FIFO thread must not wait on a normal thread that shares its
/// CPU: a normal thread it preempted cannot run while it waits, and
/// `sched_yield` yields only to real-time threads. std's channels wait
/// that way: a `try_recv` that meets a message whose sender is between
/// claiming its slot and writing it spins, then yields, until the sender
/// finishes. RustDDS's `take` drains such a channel, which its own event
/// loop fills. With all the node's threads on one CPU
/// (`node.cpu_affinity`), the tick timer preempting that loop there left
/// the tick thread spinning until the kernel's real-time throttling gave
/// normal threads their 50 ms of each second: a tick ~950 ms late.
/// The tick thread is therefore at normal priority whenever it takes from
/// channels that normal threads fill.
pub fn lower_priority() -> Result<(), i32> {
    set_policy(libc::SCHED_OTHER, 0)
}

/// Why the process cannot be pinned to a CPU list.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AffinityError {
    /// A listed CPU is not one this process may run on.
    #[error("node.cpu_affinity {requested:?}: CPU {cpu} is not available to this process (it may run on {allowed:?})")]
    Unavailable {
        /// The list asked for.
        requested: Vec<usize>,
        /// The first CPU not available.
        cpu: usize,
        /// The CPUs it may run on.
        allowed: Vec<usize>,
    },
    /// The kernel refused (errno).
    #[error("node.cpu_affinity {requested:?}: sched_setaffinity failed (errno {errno})")]
    Refused {
        /// The list asked for.
        requested: Vec<usize>,
        /// The error number.
        errno: i32,
    },
}

/// Why the CPU latency request cannot be held.
#[derive(Debug, thiserror::Error)]
#[error("node.cpu_dma_latency_us {us}: cannot hold a request on {LATENCY_DEVICE}: {source}")]
pub struct LatencyError {
    /// The latency asked for, µs.
    pub us: i32,
    /// What the device said.
    #[source]
    pub source: std::io::Error,
}

/// The kernel's PM QoS device for the CPUs' wake-up latency.
pub const LATENCY_DEVICE: &str = "/dev/cpu_dma_latency";

/// Asks the kernel to keep every CPU's wake-up latency at most `us` µs
/// (0: idle CPUs poll instead of sleeping; on a VM's vCPU, no halt to the
/// host) for as long as the returned file stays open, as cyclictest does.
///
/// # Errors
/// [`LatencyError`] if the device cannot be opened or written (it needs
/// write access to it, by default root only).
pub fn hold_cpu_latency(us: i32) -> Result<std::fs::File, LatencyError> {
    use std::io::Write;
    let fail = |source| LatencyError { us, source };
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open(LATENCY_DEVICE)
        .map_err(fail)?;
    f.write_all(&us.to_ne_bytes()).map_err(fail)?;
    Ok(f)
}

/// The CPUs the calling thread may run on.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data; zeroed is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: pid 0 is the calling thread; the size is that of `set`.
    let r = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if r != 0 {
        return Vec::new();
    }
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: CPU_ISSET reads bit `c` < CPU_SETSIZE of `set`.
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect()
}

/// Pins the calling thread, and so every thread it starts afterwards
/// (they inherit it), to `cpus`, as ros2_control's `cpu_affinity` does.
/// Call it before any other thread exists to pin the whole process.
/// Every listed CPU must be one the process may run on now (the kernel
/// would accept a list with only one of them; we refuse it, so that what
/// runs is what was asked for).
///
/// # Errors
/// [`AffinityError`] naming the CPU at fault and the ones available.
pub fn pin_to(cpus: &[usize]) -> Result<(), AffinityError> {
    let allowed = allowed_cpus();
    if let Some(&cpu) = cpus.iter().find(|c| !allowed.contains(c)) {
        return Err(AffinityError::Unavailable {
            requested: cpus.to_vec(),
            cpu,
            allowed,
        });
    }
    // SAFETY: as in allowed_cpus.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        // SAFETY: c is in `allowed`, so below CPU_SETSIZE.
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: pid 0 is the calling thread; `set` is a valid cpu_set_t.
    let r = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if r != 0 {
        return Err(AffinityError::Refused {
            requested: cpus.to_vec(),
            errno: std::io::Error::last_os_error().raw_os_error().unwrap_or(0),
        });
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Pinning a fresh thread to one of its CPUs reads back as that CPU;
    /// a CPU outside the set is refused with the set named.
    #[test]
    fn pinning_reads_back_and_refuses_unavailable_cpus() {
        std::thread::spawn(|| {
            let allowed = allowed_cpus();
            assert!(!allowed.is_empty());
            let last = *allowed.last().unwrap();
            pin_to(&[last]).unwrap();
            assert_eq!(allowed_cpus(), [last]);
            let child = std::thread::spawn(allowed_cpus).join().unwrap();
            assert_eq!(child, [last], "threads started later inherit it");
            let other = allowed.iter().copied().find(|&c| c != last);
            if let Some(o) = other {
                let e = pin_to(&[o]).unwrap_err();
                assert!(matches!(e, AffinityError::Unavailable { cpu, .. } if cpu == o));
                assert!(e.to_string().contains(&format!("CPU {o}")), "{e}");
            }
        })
        .join()
        .unwrap();
    }

    /// Phased deadlines fall at the phase past a multiple of the period on
    /// the shared clock, the first within one period from the start; two
    /// pacers given phases apart keep that offset, whenever each starts.
    /// Integer nanoseconds: exact.
    #[test]
    fn phased_deadlines_sit_at_their_phase_on_the_shared_clock() {
        let period = Duration::from_micros(1000);
        for phase_us in [0, 1, 250, 999, 1000, 1250] {
            let before = monotonic_ns();
            let p = Pacer::with_phase(
                period,
                Duration::ZERO,
                Some(Duration::from_micros(phase_us)),
            );
            let after = monotonic_ns();
            let first = p.start_ns + p.period_ns;
            assert_eq!(
                first.rem_euclid(1_000_000),
                i128::from(phase_us % 1000) * 1000,
                "phase {phase_us} µs"
            );
            assert!(
                first > before && first <= after + p.period_ns,
                "phase {phase_us} µs: the first deadline within a period"
            );
        }
        let a = Pacer::with_phase(period, Duration::ZERO, Some(Duration::from_micros(125)));
        std::thread::sleep(Duration::from_micros(3300));
        let b = Pacer::with_phase(period, Duration::ZERO, Some(Duration::from_micros(625)));
        assert_eq!((b.start_ns - a.start_ns).rem_euclid(1_000_000), 500_000);
        let plain = Pacer::new(period, Duration::ZERO);
        assert!(
            plain.start_ns >= a.start_ns,
            "without a phase, deadlines count from the start"
        );
    }
}
