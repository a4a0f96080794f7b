//! Peers that crash and churn: an rclpy controller SIGKILLed in the
//! middle of a real-time run (the watchdog zeroes its command within
//! `command_timeout` of simulated time; the dead controller's reader,
//! which acknowledges nothing until its lease ends, does not stop the
//! node's topics; the next controller drives the node with no restart),
//! then controllers joining, commanding and leaving one after another
//! while the node's resources stay flat.
//!
//! `FLEXCRANK_CHURN=200 tests/run --test churn` for the long run (12 in
//! the suite).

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

/// The subscribers /diagnostics counts on one of the node's topics.
fn subscribers(d: &flexcrank::ros::msgs::DiagnosticArray, topic: &str) -> Option<usize> {
    diag_value(d, "subscribers")
        .split(", ")
        .find_map(|e| e.strip_prefix(topic)?.strip_prefix(' ')?.parse().ok())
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
    let diag = watch.diagnostics();
    // Every report of the run, kept (the one above is drained as it goes).
    let reports = watch.subscription::<flexcrank::ros::msgs::DiagnosticArray>(
        "/diagnostics",
        "diagnostic_msgs",
        "DiagnosticArray",
        reliable(1000),
    );
    watch.wait_matched(None, Some(&ms)).await;

    // 1. An rclpy controller drives, and is killed. The newest state
    //    before the kill (those already received taken first) dates it.
    let mut ctl = driving_controller(73, "0.05");
    let mut killed_at = None;
    while let Ok(Some((m, _))) = ms.take() {
        killed_at = Some(m.header.stamp.seconds());
    }
    let killed_at = match killed_at {
        Some(t) => t,
        None => next_where(&ms, Duration::from_secs(10), |_| true)
            .await
            .expect("a state")
            .header
            .stamp
            .seconds(),
    };
    ctl.kill().unwrap();
    ctl.wait().unwrap();
    let zeroed = next_where(&ms, Duration::from_secs(10), |m| m.torque_command == 0.0)
        .await
        .expect("the command is zeroed")
        .header
        .stamp
        .seconds();
    // The watchdog's 0.1 s of simulated time after the last command, which
    // the controller sent at most one 100-Hz period (and rclpy's timer
    // jitter, 10 ms more) before the kill; plus, after, the kill's lead on
    // the newest state read and the tick it is checked in (20 ms).
    let after = zeroed - killed_at;
    assert!(
        (0.1 - 0.02..=0.1 + 0.02).contains(&after),
        "the watchdog zeroed the command {after} s of simulated time after the kill"
    );

    // The dead controller's mechanism_state reader stays matched until its
    // lease ends (Fast DDS: 20 s) and acknowledges nothing. Before
    // node.ack_window, the node's writer stalled for every reader once it
    // held 8192 unacknowledged samples (8.2 s at 1 kHz) until then. Now
    // every tick's state arrives until /diagnostics no longer counts the
    // dead reader.
    let mut last_stamp = zeroed;
    let mut worst = 0.0f64;
    let mut seen = 0u64;
    let lease_end = tokio::time::Instant::now() + Duration::from_secs(60);
    loop {
        let m: MechanismState = next_where(&ms, Duration::from_secs(5), |_| true)
            .await
            .expect("states keep coming while the dead reader's lease runs");
        let t = m.header.stamp.seconds();
        worst = worst.max(t - last_stamp);
        last_stamp = t;
        seen += 1;
        let mut ended = false;
        while let Ok(Some((d, _))) = diag.take() {
            ended |= subscribers(&d, "mechanism_state") == Some(1);
        }
        if ended {
            break;
        }
        assert!(
            tokio::time::Instant::now() < lease_end,
            "the dead controller's reader is still counted after 60 s"
        );
    }
    eprintln!(
        "after the kill: {seen} states until its lease ended at {last_stamp:.3} s simulated, worst gap {worst:.4} s"
    );
    // The stall lasted from 8.2 s after the kill to the lease's end, 20 s;
    // the watcher's own keep-last reader may skip a few ticks when this
    // process is slow to read (a second is far from both).
    assert!(
        worst < 1.0,
        "mechanism_state stopped for {worst} s of simulated time while the dead reader was matched"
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
        if i % 25 == 24 {
            eprintln!("after {} controllers: RSS {} kB", i + 1, node.rss_kb());
        }
        if i == 3 {
            let floor = rss_floor(&node, &diag).await;
            early = Some((resources(node.pid()), floor));
        }
    }
    // The departed controllers' readers are gone from the node's counts
    // (each left cleanly, or its lease ended), and what their samples
    // held has been returned.
    while let Ok(Some(_)) = diag.take() {}
    let gone = next_where(&diag, Duration::from_secs(90), |d| {
        subscribers(d, "mechanism_state") == Some(1)
    })
    .await;
    assert!(
        gone.is_some(),
        "the departed controllers' readers are still counted"
    );
    let rss1 = rss_floor(&node, &diag).await;
    let ((threads0, fds0), rss0) = early.unwrap();
    let (threads1, fds1) = resources(node.pid());
    eprintln!(
        "after 4 of {} controllers: {threads0} threads, {fds0} fds, {rss0} kB; at the end: {threads1} threads, {fds1} fds, {rss1} kB",
        churn()
    );
    assert_eq!(threads1, threads0, "threads are not leaked");
    // RustDDS keeps a socket per participant it discovered only while
    // it lives; a few descriptors of slack for its timers.
    assert!(fds1 <= fds0 + 4, "descriptors {fds0} → {fds1}");
    // What a departed peer leaves behind: RustDDS 0.15.1's DiscoveryDB
    // keeps the topic data of every endpoint that ever announced a topic
    // for as long as the topic has any endpoint (discovery_db.rs,
    // update_topic_data and topic_cleanup), and ros2-client 0.12.1's
    // spinner keeps each participant's ros_discovery_info entry
    // (node.rs, external_nodes) for good. Measured: 56–67 kB per peer
    // over 200 (11–13 MB). Allowed: 80 kB for each peer after the first
    // four, and 2 MiB of slack for the allocator's arenas.
    let allowed = 2048 + 80 * (churn().saturating_sub(4)) as u64;
    assert!(
        rss1 <= rss0 + allowed,
        "RSS {rss0} kB → {rss1} kB, more than {allowed} kB for {} departed peers",
        churn() - 4
    );
    // The tick rate through it all, from every report: printed, not
    // asserted (a rate on this shared host is a timing, and the tests
    // assert none; README, Reliability, gives the figure). What is
    // asserted is that the reports kept coming.
    let mut rates = Vec::new();
    while let Ok(Some((d, _))) = reports.take() {
        rates.push(
            diag_value(&d, "real_time_factor")
                .parse::<f64>()
                .unwrap_or(0.0),
        );
    }
    let least = rates.iter().skip(1).copied().fold(f64::INFINITY, f64::min);
    let mean = rates.iter().skip(1).sum::<f64>() / (rates.len().max(2) - 1) as f64;
    eprintln!(
        "{} reports, real-time factor least {least}, mean {mean:.4}",
        rates.len()
    );
    assert!(rates.len() > 10, "{} reports", rates.len());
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
