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
//! lateness percentiles. No network is used. The loop is the tick loop's
//! own timing code (`flexcrank::ros::pacer`).

use std::time::Duration;

use flexcrank::ros::pacer::measure_wakeups;
use flexcrank::stats::percentile;

fn main() {
    let seconds: u64 = std::env::args()
        .nth(1)
        .map_or(Ok(30), |s| s.parse())
        .unwrap_or_else(|_| {
            eprintln!("usage: wakeup [SECONDS]");
            std::process::exit(2);
        });
    let n = seconds * 1000;
    let (mut late_us, fifo) = measure_wakeups(n, Duration::from_millis(1));
    late_us.sort_by(f64::total_cmp);
    let p = |q: f64| percentile(&late_us, q);
    println!(
        "{n} wake-ups at 1 kHz, SCHED_FIFO {}: lateness p50 {:.0} µs, p99 {:.0} µs, p99.9 {:.0} µs, max {:.0} µs",
        if fifo { "yes" } else { "no" },
        p(50.0),
        p(99.0),
        p(99.9),
        late_us.last().copied().unwrap_or(f64::NAN)
    );
}
