//! Peers that crash and churn: an rclpy controller SIGKILLed in the
//! middle of a real-time run (the watchdog zeroes its command within
//! `command_timeout` of simulated time, and the next controller drives
//! the node with no restart), then controllers joining, commanding and
//! leaving one after another while the node's resources stay flat.
//!
//! `FLEXCRANK_CHURN=200 tests/run --test churn` for the long run, which
//! does not pass yet: after ~58 peers have come and gone, the node's
//! reliable writers wait on the departed readers (their leases have not
//! expired) and a new controller sees no state within 10 s (#29).

mod common;

use std::io::BufRead;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;
use flexcrank::ros::msgs::{Float64, MechanismState};
use flexcrank::ros::topics::reliable;

fn churn() -> usize {
    std::env::var("FLEXCRANK_CHURN")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(12)
}

/// tests/peers/controller.py holding `torque` on `domain`, once the node
/// has applied it (the peer's "driving" line); the caller kills it.
fn driving_controller(domain: u16, torque: &str) -> std::process::Child {
    let mut ctl = Command::new(python())
        .arg(repo().join("tests/peers/controller.py"))
        .arg(torque)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the controller");
    let mut line = String::new();
    let mut out = std::io::BufReader::new(ctl.stdout.take().unwrap());
    tokio::task::block_in_place(|| out.read_line(&mut line)).unwrap();
    assert_eq!(line.trim(), "driving");
    ctl
}

/// Threads and open file descriptors of a process.
fn resources(pid: i32) -> (usize, usize) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let threads = status
        .lines()
        .find_map(|l| l.strip_prefix("Threads:"))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0);
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count());
    (threads, fds)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn a_killed_controller_is_timed_out_and_churn_leaves_no_trace() {
    let args = hil_ideal_args(&[], &[]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut node = start_node(73, &args);
    let mut watch = RustPeer::new(73, "churn_watch");
    let ms = watch.states("/mechanism_state");
    watch.wait_matched(None, Some(&ms)).await;

    // 1. An rclpy controller drives, and is killed.
    let mut ctl = driving_controller(73, "0.05");
    ctl.kill().unwrap();
    ctl.wait().unwrap();
    // The last state with its command, then the first without: the
    // watchdog's 0.1 s of simulated time after the last command, which
    // came at or before that state, plus the tick it is checked in.
    let mut last_driven = None;
    let zeroed = loop {
        let m: MechanismState = next_where(&ms, Duration::from_secs(10), |_| true)
            .await
            .expect("states keep coming");
        if m.torque_command == 0.05 {
            last_driven = Some(m.header.stamp.seconds());
        } else if m.torque_command == 0.0 && last_driven.is_some() {
            break m.header.stamp.seconds();
        }
    };
    let gap = zeroed - last_driven.unwrap();
    assert!(
        gap <= 0.1 + 1e-3 + 1e-9,
        "the watchdog zeroed the command {gap} s of simulated time after the last state that had it"
    );

    // 2. Controllers join, drive, and leave, one after another, each with
    //    its own command; the node's threads and descriptors after the
    //    first few are those at the end, its memory within a margin.
    let mut early = None;
    for i in 0..churn() {
        // Alternating in sign, each its own: the crank stays near rest.
        let torque = if i % 2 == 0 { 1.0 } else { -1.0 } * (0.01 + 1e-4 * i as f64);
        let mut peer = RustPeer::new(73, &format!("churn_{i}"));
        let cmd = peer.commands("/torque_command", reliable(10));
        let states = peer.states("/mechanism_state");
        peer.wait_matched(Some(&cmd), Some(&states)).await;
        let mut applied = None;
        for _ in 0..100 {
            cmd.publish(Float64 { data: torque }).unwrap();
            applied = next_where(&states, Duration::from_millis(100), |m| {
                m.torque_command == torque
            })
            .await;
            if applied.is_some() {
                break;
            }
        }
        assert!(
            applied.is_some(),
            "controller {i} drives the node; the node's log ends:\n{}",
            node.stderr()
                .lines()
                .rev()
                .take(15)
                .collect::<Vec<_>>()
                .join("\n")
        );
        peer.close().await;
        if i == 3 {
            early = Some((resources(node.pid()), node.rss_kb()));
        }
    }
    let ((threads0, fds0), rss0) = early.unwrap();
    let ((threads1, fds1), rss1) = (resources(node.pid()), node.rss_kb());
    eprintln!(
        "after 4 of {} controllers: {threads0} threads, {fds0} fds, {rss0} kB; at the end: {threads1} threads, {fds1} fds, {rss1} kB",
        churn()
    );
    assert_eq!(threads1, threads0, "threads are not leaked");
    // RustDDS keeps a socket per participant it discovered only while
    // it lives; a few descriptors of slack for its timers.
    assert!(fds1 <= fds0 + 4, "descriptors {fds0} → {fds1}");
    // Discovery data of the departed peers is dropped after their
    // lease; 2 MiB of slack for the allocator's arenas.
    assert!(rss1 <= rss0 + 2048, "RSS {rss0} kB → {rss1} kB");
    let (code, _) = stop_in_async(&mut node, libc::SIGINT);
    assert_eq!(code, Some(0), "{}", node.stderr());
    watch.close().await;
}

/// The node dies while a controller runs and while it records: SIGKILL,
/// `bag recover`, and a restart. The restarted node refuses to record
/// over the old bag without `--overwrite`, and the controller that kept
/// running (an rclpy process, never restarted) drives the new node, as a
/// watcher that kept running sees.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn a_killed_node_comes_back_to_its_running_controller() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("run");
    let node_args = |record: &str| hil_ideal_args(&["--record", record], &[]);
    let args = node_args(bag.to_str().unwrap());
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut node = start_node(74, &args);
    let mut ctl = driving_controller(74, "0.04");
    // Two /diagnostics reports (a second of the node's wall time, in
    // which the recorder flushes at least once) while it is driven.
    let mut watch = RustPeer::new(74, "restart_watch");
    let ms = watch.states("/mechanism_state");
    let diag = watch.diagnostics();
    watch.wait_matched(None, Some(&ms)).await;
    for _ in 0..2 {
        next_where(&diag, Duration::from_secs(10), |_| true)
            .await
            .expect("a diagnostics report");
    }
    let before = next_where(&ms, Duration::from_secs(10), |_| true)
        .await
        .expect("a state of the first run")
        .header
        .stamp
        .seconds();
    // Killed while recording and driven.
    let (code, _) = stop_in_async(&mut node, libc::SIGKILL);
    assert_eq!(code, None, "killed by the signal");
    let rec = flexcrank(&["bag", "recover", bag.to_str().unwrap()]);
    assert!(
        rec.status.success(),
        "{}",
        String::from_utf8_lossy(&rec.stderr)
    );
    let kept = String::from_utf8_lossy(&rec.stdout).into_owned();
    let n: u64 = kept
        .split(" messages kept")
        .next()
        .and_then(|h| h.split_whitespace().last())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    assert!(n > 0, "the flushed part is kept: {kept}");
    // The old bag is not overwritten by a restart.
    let refused = flexcrank(&args);
    assert_eq!(
        refused.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("--overwrite"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    // Restarted with a new bag: the running controller drives it.
    let again = node_args(tmp.path().join("run2").to_str().unwrap());
    let again: Vec<&str> = again.iter().map(String::as_str).collect();
    let mut node = start_node(74, &again);
    // The same watcher, never restarted either, sees the new node's
    // states with the controller's command in them: states after simulated
    // time went back (the old node's, still queued, come first).
    let (mut last, mut restarted) = (before, false);
    let driven = next_where(&ms, Duration::from_secs(30), |m| {
        let t = m.header.stamp.seconds();
        restarted |= t < last;
        last = t;
        restarted && m.torque_command == 0.04
    })
    .await;
    assert!(driven.is_some(), "the controller drives the restarted node");
    ctl.kill().unwrap();
    ctl.wait().unwrap();
    let (code, _) = stop_in_async(&mut node, libc::SIGINT);
    assert_eq!(code, Some(0), "{}", node.stderr());
    watch.close().await;
}
