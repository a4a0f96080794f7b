//! The node against a ros2-client peer in the test process: lockstep,
//! bad commands, saturation, watchdog, trips, a command flood, remapping,
//! and clean shutdown.

mod common;

use std::time::{Duration, Instant};

use common::*;
use flexcrank::ros::msgs::{
    DiagnosticStatus, Float64, JointState, MechanismState, TFMessage, TriggerRequest,
    TriggerResponse,
};
use flexcrank::ros::topics::{best_effort, reliable};
use ros2_client::{Name, ServiceMapping, ServiceTypeName};

fn hil() -> String {
    repo().join("config/hil.yaml").display().to_string()
}

fn ideal_rig() -> String {
    repo()
        .join("tests/data/ideal-rig.yaml")
        .display()
        .to_string()
}

/// The node on config/hil.yaml in lockstep on `domain`, its rig's
/// instruments ideal (tests/data/ideal-rig.yaml: these tests are of the
/// node's own handling of commands and states; tests/rig.rs has the
/// rig), and a peer named `name` with a torque_command publisher and a
/// mechanism_state subscription.
fn lockstep_hil(
    domain: u16,
    name: &str,
) -> (
    NodeProc,
    RustPeer,
    ros2_client::Publisher<Float64>,
    ros2_client::Subscription<MechanismState>,
) {
    let node = start_node(
        domain,
        &[
            "node",
            "--config",
            &hil(),
            "--ros-args",
            "--params-file",
            &ideal_rig(),
            "-p",
            "node.lockstep:=true",
        ],
    );
    let mut peer = RustPeer::new(domain, name);
    let cmd = peer.commands("/torque_command", reliable(10));
    let ms = peer.states("/mechanism_state");
    (node, peer, cmd, ms)
}

/// Calls the node's ~/reset until it answers (30 s at most; a reset is
/// idempotent, and a reply sent before the server matched this client is
/// lost: [`call_until_answered`]).
async fn call_reset(peer: &mut RustPeer) -> TriggerResponse {
    let client = peer
        .node
        .create_client::<TriggerRequest, TriggerResponse>(
            ServiceMapping::Enhanced,
            &Name::parse("/flexcrank/reset").unwrap(),
            &ServiceTypeName::new("std_srvs", "Trigger"),
            reliable(10),
            reliable(10),
        )
        .unwrap();
    call_until_answered(
        &client,
        &peer.node,
        TriggerRequest::default,
        Duration::from_secs(30),
    )
    .await
    .expect("~/reset answered within 30 s")
}

/// Lockstep: each command advances exactly one control period (hil.yaml's
/// steps per tick)
/// and is applied as sent; cycles per second are printed for the record.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn lockstep_advances_one_period_per_command() {
    let (mut node, mut peer, cmd, ms) = lockstep_hil(41, "lockstep_peer");
    peer.wait_matched(Some(&cmd), Some(&ms)).await;
    // Discovery is symmetric but not simultaneous: repeat the first command until a state comes.
    let mut first = None;
    for _ in 0..50 {
        cmd.publish(Float64 { data: 0.05 }).unwrap();
        if let Some(m) = next_where(&ms, Duration::from_millis(200), |_| true).await {
            first = Some(m);
            break;
        }
    }
    let first = first.expect("a state after a command");
    // Drain anything queued from the repeats, then go one command at a time.
    while next_where(&ms, Duration::from_millis(100), |_| true)
        .await
        .is_some()
    {}
    let mut step = None;
    let t0 = Instant::now();
    let mut cycles = 0u32;
    for i in 0..300 {
        let tau = 0.01 * f64::from(i % 7);
        cmd.publish(Float64 { data: tau }).unwrap();
        let m = next_where(&ms, Duration::from_secs(2), |_| true)
            .await
            .expect("one state per command");
        assert_eq!(
            m.torque_command, tau,
            "the command of this cycle is applied"
        );
        if let Some(prev) = step {
            assert_eq!(
                m.step,
                prev + hil_steps_per_tick(),
                "exactly one control period per command"
            );
        }
        step = Some(m.step);
        cycles += 1;
    }
    eprintln!(
        "lockstep with a ros2-client controller: {:.0} cycles/s",
        f64::from(cycles) / t0.elapsed().as_secs_f64()
    );
    assert!(first.step >= hil_steps_per_tick());
    // No extra state without a command: two diagnostics reports later (a
    // second of the node's time at least), none has arrived.
    let diag = peer.diagnostics();
    for _ in 0..2 {
        next_where(&diag, Duration::from_secs(5), |_| true)
            .await
            .expect("lockstep still reports diagnostics");
    }
    assert!(ms.take().unwrap().is_none(), "a state without a command");
    peer.close().await;
    let (code, _) = stop_in_async(&mut node, libc::SIGTERM);
    assert_eq!(code, Some(0), "{}", node.stderr());
}

/// In real time the tick thread takes joint_commands itself (as
/// torque_command): a good message's crank_joint effort is the command the
/// next states apply, a message without crank_joint is refused and counted,
/// and the good value holds.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn joint_commands_in_real_time() {
    // A long watchdog: the held command must not time out while the test
    // waits for a diagnostics report.
    let mut node = start_node(
        46,
        &[
            "node",
            "--config",
            &hil(),
            "--ros-args",
            "--params-file",
            &ideal_rig(),
            "-p",
            "node.command_timeout:=30.0",
        ],
    );
    let mut peer = RustPeer::new(46, "joint_peer");
    let joint =
        peer.publisher::<JointState>("/joint_commands", "sensor_msgs", "JointState", reliable(1));
    let ms = peer.states("/mechanism_state");
    let diag = peer.diagnostics();
    peer.wait_matched(None, Some(&ms)).await;
    tokio::time::timeout(
        Duration::from_secs(10),
        joint.wait_for_subscription(&peer.node),
    )
    .await
    .expect("the node subscribes to joint_commands");
    let message = |name: &str, effort: f64| JointState {
        name: vec![name.into()],
        effort: vec![effort],
        ..JointState::default()
    };
    // Sent until a state applies it (the first may go out before the
    // match is complete on the node's side).
    let mut applied = None;
    let t = Instant::now();
    while applied.is_none() && t.elapsed() < Duration::from_secs(10) {
        joint.publish(message("crank_joint", 0.015)).unwrap();
        applied = next_where(&ms, Duration::from_millis(50), |m| {
            m.torque_command == 0.015
        })
        .await;
    }
    assert!(applied.is_some(), "the crank_joint effort is applied");
    // A message for another joint only: refused, counted, the value holds.
    for _ in 0..20 {
        joint.publish(message("slider_joint", 1.0)).unwrap();
        tokio::time::sleep(Duration::from_micros(500)).await;
    }
    let d = next_where(&diag, Duration::from_secs(5), |d| {
        diag_value(d, "joint_commands_refused") != "0"
    })
    .await
    .expect("diagnostics count the refused messages");
    assert!(
        diag_value(&d, "joint_commands_received")
            .parse::<u64>()
            .unwrap()
            >= 2
    );
    let m = next_where(&ms, Duration::from_secs(2), |_| true)
        .await
        .unwrap();
    assert_eq!(m.torque_command, 0.015, "the good command holds");
    peer.close().await;
    let (code, _) = stop_in_async(&mut node, libc::SIGTERM);
    assert_eq!(code, Some(0), "{}", node.stderr());
}

/// NaN and infinite commands are refused and counted, the last good value
/// is held; commands beyond max_torque are clipped and counted; without
/// commands the watchdog zeroes the torque and diagnostics say WARN, and
/// it recovers; overspeed trips the simulation (ERROR) until ~/reset.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn bad_commands_saturation_watchdog_and_trip() {
    let mut node = start_node(
        42,
        &[
            "node",
            "--config",
            &hil(),
            "--ros-args",
            "--params-file",
            &ideal_rig(),
            "-p",
            "node.max_speed:=60.0",
            "-p",
            "node.command_timeout:=0.2",
        ],
    );
    let mut peer = RustPeer::new(42, "fault_peer");
    let cmd = peer.commands("/torque_command", best_effort(10));
    let ms = peer.states("/mechanism_state");
    let diag = peer.diagnostics();
    peer.wait_matched(Some(&cmd), Some(&ms)).await;

    // Before any command: watchdog, command torque 0, WARN (HIL config).
    let d = next_where(&diag, Duration::from_secs(4), |_| true)
        .await
        .expect("diagnostics");
    assert_eq!(d.status[0].level, DiagnosticStatus::WARN, "{d:?}");
    assert_eq!(diag_value(&d, "watchdog"), "waiting for the first command");

    // A good command, then NaN and ∞: the good value is held.
    let send = |v: f64, n: usize| {
        let cmd = &cmd;
        async move {
            for _ in 0..n {
                cmd.publish(Float64 { data: v }).unwrap();
                tokio::time::sleep(Duration::from_micros(500)).await;
            }
        }
    };
    // (Few bad ones: they do not feed the watchdog, whose 0.2 s of
    // simulated time must not run out before the next good command.)
    send(0.02, 300).await;
    send(f64::NAN, 20).await;
    send(f64::INFINITY, 10).await;
    let m = next_where(&ms, Duration::from_secs(2), |_| true)
        .await
        .unwrap();
    assert_eq!(m.torque_command, 0.02, "last good command held");
    // Saturation: 100 N·m becomes max_torque (2 N·m in config/hil.yaml).
    send(100.0, 20).await;
    let m = next_where(&ms, Duration::from_secs(2), |m| m.torque_command != 0.02)
        .await
        .unwrap();
    assert_eq!(
        m.torque_command, 2.0,
        "the next command applied is the saturated one"
    );
    send(0.0, 50).await;
    let d = next_where(&diag, Duration::from_secs(3), |d| {
        diag_value(d, "commands_saturated") != "0"
    })
    .await
    .unwrap();
    assert!(
        diag_value(&d, "commands_rejected").parse::<u64>().unwrap() >= 10,
        "{d:?}"
    );
    assert!(diag_value(&d, "commands_saturated").parse::<u64>().unwrap() >= 1);

    // Watchdog: silence for > 0.2 s of simulated time → torque 0, WARN,
    // as the diagnostics report it.
    let d = next_where(&diag, Duration::from_secs(5), |d| {
        d.status[0].level == DiagnosticStatus::WARN
    })
    .await
    .expect("the watchdog reports");
    assert_eq!(diag_value(&d, "watchdog"), "tripped");
    let m = next_where(&ms, Duration::from_secs(2), |_| true)
        .await
        .unwrap();
    assert_eq!(
        m.torque, 0.0,
        "command-only torque is zero under the watchdog"
    );
    // Recovery: commands flow without a gap (a pause as long as the
    // watchdog's 0.1 s trips it again) until a report says OK.
    let done = std::sync::atomic::AtomicBool::new(false);
    let sender = async {
        while !done.load(std::sync::atomic::Ordering::Relaxed) {
            send(0.01, 1).await;
        }
    };
    let waiter = async {
        let r = next_where(&diag, Duration::from_secs(10), |d| {
            d.status[0].level == DiagnosticStatus::OK
        })
        .await;
        done.store(true, std::sync::atomic::Ordering::Relaxed);
        r
    };
    let ((), recovered) = tokio::join!(sender, waiter);
    assert!(
        recovered.is_some(),
        "diagnostics back to OK when commands return"
    );

    // Overspeed: 2 N·m spins the crank past 60 rad/s within ~0.1 s.
    let t = Instant::now();
    let mut tripped = None;
    while t.elapsed() < Duration::from_secs(10) && tripped.is_none() {
        send(2.0, 50).await;
        tripped = next_where(&ms, Duration::from_millis(50), |m| {
            m.solver_status == MechanismState::STATUS_TRIPPED
        })
        .await;
    }
    let tripped = tripped.expect("overspeed trips");
    assert!(
        tripped.status_message.contains("overspeed"),
        "{}",
        tripped.status_message
    );
    let d = next_where(&diag, Duration::from_secs(3), |d| {
        d.status[0].level == DiagnosticStatus::ERROR
    })
    .await
    .unwrap();
    assert!(d.status[0].message.contains("overspeed"));
    // Held: a full diagnostics period later, simulated time has not moved
    // from the tripped state's.
    next_where(&diag, Duration::from_secs(3), |_| true)
        .await
        .unwrap();
    let later = next_where(&diag, Duration::from_secs(3), |_| true)
        .await
        .unwrap();
    assert_eq!(later.status[0].level, DiagnosticStatus::ERROR);
    assert_eq!(
        diag_value(&later, "sim_time_s"),
        format!("{:.6}", tripped.header.stamp.seconds()),
        "no time advances while tripped"
    );
    // ~/reset brings it back.
    let resp = call_reset(&mut peer).await;
    assert!(resp.success, "{resp:?}");
    let m = next_where(&ms, Duration::from_secs(2), |_| true)
        .await
        .unwrap();
    assert_eq!(m.solver_status, MechanismState::STATUS_RUNNING);
    assert!(m.step < tripped.step);
    let err = node.stderr();
    assert!(err.contains("tripped"), "the trip is logged: {err}");
    let warn_lines = err
        .lines()
        .filter(|l| l.contains("rejected torque command"))
        .count();
    assert!(
        warn_lines <= 2,
        "NaN warnings are rate-limited: {warn_lines}"
    );
    peer.close().await;
    let (code, _) = stop_in_async(&mut node, libc::SIGINT);
    assert_eq!(code, Some(0));
}

/// 100 000 commands per second for 3 s: the tick loop keeps its rate and
/// the node's memory does not grow. The tick loop paces against absolute
/// deadlines and catches up after a late wake-up, so a period of the
/// diagnostics holds its 1000 ticks unless the loop is starved for much of
/// it; starving it (the failure this guards against: commands handled on
/// the tick thread, or a lock held across the flood) drops the rate far
/// below. ±10 % leaves room for a loaded two-core machine.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn command_flood_neither_slows_ticks_nor_grows_memory() {
    let mut node = start_node(43, &[]);
    let mut peer = RustPeer::new(43, "flood_peer");
    let cmd = peer.commands("/torque_command", best_effort(10));
    let diag = peer.diagnostics();
    peer.wait_matched(Some(&cmd), None).await;
    next_where(&diag, Duration::from_secs(4), |_| true)
        .await
        .expect("diagnostics");
    let rss0 = node.rss_kb();
    let flood = std::thread::spawn(move || {
        // A plain thread, off the runtime: it paces itself with sleeps.
        let t0 = Instant::now();
        let mut n = 0u64;
        while t0.elapsed() < Duration::from_secs(3) {
            // Paced to 100 kHz: batches of 100 every millisecond.
            let due = Duration::from_micros(10 * n);
            if t0.elapsed() < due {
                std::thread::sleep(due.saturating_sub(t0.elapsed()));
            }
            for _ in 0..100 {
                let _ = cmd.publish(Float64 { data: 0.01 });
                n += 1;
            }
        }
        (n, t0.elapsed())
    });
    let mut rates = Vec::new();
    for _ in 0..3 {
        if let Some(d) = next_where(&diag, Duration::from_secs(3), |_| true).await {
            rates.push(diag_value(&d, "tick_rate_hz").parse::<f64>().unwrap());
        }
    }
    let (sent, took) = flood.join().unwrap();
    let rss1 = node.rss_kb();
    let d = next_where(&diag, Duration::from_secs(3), |_| true)
        .await
        .unwrap();
    let received: u64 = diag_value(&d, "commands_received").parse().unwrap();
    eprintln!("flood: sent {sent} in {took:?}, node received {received}; tick rates {rates:?}; RSS {rss0} -> {rss1} kB");
    assert!(
        sent as f64 / took.as_secs_f64() > 50_000.0,
        "the flood was a flood"
    );
    assert!(received > 10_000, "the node took the flood in");
    assert!(
        rates.iter().all(|r| (r - 1000.0).abs() < 100.0),
        "tick rate held: {rates:?}"
    );
    assert!(rss1 < rss0 + 20_000, "memory grew from {rss0} to {rss1} kB");
    drop(d);
    peer.close().await;
    let (code, _) = stop_in_async(&mut node, libc::SIGINT);
    assert_eq!(code, Some(0), "{}", node.stderr());
}

/// `-r __ns:=`, `-r __node:=` and topic remapping, as rcl applies them;
/// with ROS_LOCALHOST_ONLY=1 the node still serves a peer on this host.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn namespace_node_name_and_remapping() {
    let mut node = start_node_env(
        44,
        &[
            "--ros-args",
            "-r",
            "__ns:=/lab",
            "-r",
            "__node:=crank1",
            "-r",
            "torque_command:=/ctl/tau",
        ],
        &[("ROS_LOCALHOST_ONLY", "1")],
    );
    let mut peer = RustPeer::new(44, "remap_peer");
    let cmd = peer.commands("/ctl/tau", reliable(10));
    let ms = peer.states("/lab/mechanism_state");
    peer.wait_matched(Some(&cmd), Some(&ms)).await;
    let t = Instant::now();
    let mut seen = None;
    while t.elapsed() < Duration::from_secs(5) && seen.is_none() {
        cmd.publish(Float64 { data: 0.123 }).unwrap();
        seen = next_where(&ms, Duration::from_millis(50), |m| {
            m.torque_command == 0.123
        })
        .await;
    }
    assert!(seen.is_some(), "commands on the remapped topic are applied");
    let err = node.stderr();
    assert!(
        err.contains("/lab/crank1") && err.contains("/lab/crank1/reset"),
        "{err}"
    );
    assert!(err.contains("localhost only"), "{err}");
    peer.close().await;
    let (code, _) = stop_in_async(&mut node, libc::SIGTERM);
    assert_eq!(code, Some(0));
}

/// node.cpu_affinity pins every thread of the process (the tick thread,
/// tokio's, RustDDS's), read back from /proc/PID/task/*/status once the
/// node runs (its first /diagnostics report: every thread exists by then).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn cpu_affinity_pins_every_thread() {
    let cpu = *flexcrank::ros::pacer::allowed_cpus().last().unwrap();
    let set = format!("node.cpu_affinity:=[{cpu}]");
    let mut node = start_node(45, &["node", "--ros-args", "-p", &set]);
    let mut peer = RustPeer::new(45, "affinity_peer");
    let diag = peer.diagnostics();
    let d = next_where(&diag, Duration::from_secs(20), |_| true).await;
    assert!(d.is_some(), "a diagnostics report: {}", node.stderr());
    let mut threads = Vec::new();
    for t in std::fs::read_dir(format!("/proc/{}/task", node.pid())).unwrap() {
        let status = std::fs::read_to_string(t.unwrap().path().join("status")).unwrap();
        let field = |k: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(k))
                .unwrap()
                .trim()
                .to_string()
        };
        threads.push((field("Name:"), field("Cpus_allowed_list:")));
    }
    peer.close().await;
    let (code, _) = stop_in_async(&mut node, libc::SIGINT);
    assert_eq!(code, Some(0), "{}", node.stderr());
    assert!(threads.len() >= 4, "{threads:?}");
    assert!(
        threads.iter().any(|(n, _)| n == "flexcrank-tick"),
        "{threads:?}"
    );
    for (name, cpus) in &threads {
        assert_eq!(cpus, &cpu.to_string(), "thread {name}: {threads:?}");
    }
    assert!(node.stderr().contains(&format!("pinned to CPUs [{cpu}]")));
}

/// node.cpu_dma_latency_us holds a PM QoS request while the node runs:
/// the kernel's aggregate on /dev/cpu_dma_latency reads back as the value
/// asked for once the node reports, and as before once it stops (the
/// request goes with the file). Where this process may not open the
/// device (not root), the node may not either: it refuses to start, exit
/// code 2, naming the parameter.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn cpu_latency_request_is_held_while_the_node_runs() {
    require_isolation();
    let read = || -> std::io::Result<i32> {
        let b = std::fs::read(flexcrank::ros::pacer::LATENCY_DEVICE)?;
        Ok(i32::from_ne_bytes(b[..4].try_into().unwrap()))
    };
    // 7 µs: below any default (2e9), so the aggregate shows it.
    let args = ["node", "--ros-args", "-p", "node.cpu_dma_latency_us:=7"];
    let Ok(before) = read() else {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_flexcrank"))
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains("node.cpu_dma_latency_us 7"), "{err}");
        return;
    };
    assert!(before > 7, "another request of {before} µs is held");
    let mut node = start_node(47, &args);
    let mut peer = RustPeer::new(47, "latency_peer");
    let diag = peer.diagnostics();
    let d = next_where(&diag, Duration::from_secs(20), |_| true).await;
    assert!(d.is_some(), "a diagnostics report: {}", node.stderr());
    let held = read().unwrap();
    peer.close().await;
    let (code, _) = stop_in_async(&mut node, libc::SIGINT);
    assert_eq!(code, Some(0), "{}", node.stderr());
    assert_eq!(held, 7);
    assert_eq!(read().unwrap(), before);
    assert!(node.stderr().contains("latency held at 7 µs"));
}

/// Bad ROS arguments and environment are refused before any DDS traffic,
/// with exit code 2 and the argument named.
#[test]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
fn bad_ros_arguments_and_environment_exit_2() {
    require_isolation();
    for (args, env, named) in [
        (vec!["--ros-args", "-r", "bogus"], None, "bogus"),
        (
            vec!["node", "--ros-args", "--frobnicate"],
            None,
            "--frobnicate",
        ),
        (
            vec!["node", "--ros-args", "-p", "mesh.n_rod:=3"],
            None,
            "mesh.n_rod",
        ),
        (
            vec!["node", "--ros-args", "-p", "node.publish_rate:=3000.0"],
            None,
            "node.publish_rate",
        ),
        (
            vec!["node", "--ros-args", "--params-file", "/nonexistent.yaml"],
            None,
            "/nonexistent.yaml",
        ),
        (vec![], Some(("ROS_DOMAIN_ID", "999")), "ROS_DOMAIN_ID"),
        (
            vec!["node", "--ros-args", "-p", "node.cpu_affinity:=[4096]"],
            None,
            "node.cpu_affinity",
        ),
        // An override for a topic the node does not have (a typo), and
        // for the side it does not have.
        (
            vec![
                "node",
                "--ros-args",
                "-p",
                "qos_overrides./joint_state.publisher.depth:=1",
            ],
            None,
            "qos_overrides./joint_state",
        ),
        (
            vec![
                "node",
                "--ros-args",
                "-p",
                "qos_overrides./joint_states.subscription.depth:=1",
            ],
            None,
            "the node has a publisher on /joint_states",
        ),
        (
            vec![
                "node",
                "--ros-args",
                "-p",
                "qos_overrides./joint_states.publisher.reliability:=sometimes",
            ],
            None,
            "qos_overrides./joint_states.publisher.reliability",
        ),
        // A CPU id a set can hold but this machine does not offer.
        (
            vec!["node", "--ros-args", "-p", "node.cpu_affinity:=[1000]"],
            None,
            "CPU 1000 is not available",
        ),
    ] {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_flexcrank"));
        c.args(&args);
        if let Some((k, v)) = env {
            c.env(k, v);
        }
        let o = c.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(named), "{args:?}: {err}");
    }
}

/// A controller that saturates: config/hil.yaml (validity: trip) driven
/// by its own max_torque, 2 N·m, held from rest, one command per tick
/// (lockstep, so that every state the node publishes is seen). The
/// unloaded rod starts to whip: its midspan deflection passes the
/// small-strain bound (1 % of the rod, 4 mm) while the crank is still far
/// below max_speed. Every published joint_states and mechanism_state is
/// finite, within max_speed and within the bound; the node trips at the
/// step that passes it, before anything of that tick goes out: a
/// mechanism_state repeats the last good state with STATUS_TRIPPED and
/// the reason, /diagnostics says ERROR with the reason and the simulated
/// time, and ~/reset brings the plant back.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn saturated_controller_trips_at_the_models_edge() {
    let (mut node, mut peer, cmd, ms) = lockstep_hil(49, "saturated_peer");
    let js: ros2_client::Subscription<JointState> =
        peer.subscription("/joint_states", "sensor_msgs", "JointState", reliable(10));
    let diag = peer.diagnostics();
    peer.wait_matched(Some(&cmd), Some(&ms)).await;
    tokio::time::timeout(Duration::from_secs(10), js.wait_for_publisher(&peer.node))
        .await
        .expect("joint_states");
    let (max_speed, bound) = (500.0, 0.01 * 0.4);
    let check_js = |j: &JointState| {
        let all = j.position.iter().chain(&j.velocity).chain(&j.effort);
        assert!(all.clone().all(|v| v.is_finite()), "{j:?}");
        assert!(j.velocity[0].abs() <= max_speed, "{j:?}");
    };
    // One command per state, until the trip's notice.
    let (mut good, mut joints) = (Vec::new(), 0usize);
    let mut tripped = None;
    for _ in 0..5000 {
        cmd.publish(Float64 { data: 2.0 }).unwrap();
        let Some(m) = next_where(&ms, Duration::from_millis(500), |_| true).await else {
            continue;
        };
        while let Ok(Some((j, _))) = js.take() {
            check_js(&j);
            joints += 1;
        }
        if m.solver_status == MechanismState::STATUS_TRIPPED {
            tripped = Some(m);
            break;
        }
        good.push(m);
    }
    let tripped = tripped.expect("the node trips");
    let last = good.last().expect("states before the trip");
    for m in &good {
        let values = [
            m.crank_angle,
            m.crank_speed,
            m.crank_acceleration,
            m.mid_defl,
        ];
        assert!(values.iter().all(|v| v.is_finite()), "{m:?}");
        assert!(m.dof_values.iter().all(|v| v.is_finite()), "{m:?}");
        assert!(m.crank_speed.abs() <= max_speed, "{}", m.crank_speed);
        assert!(m.mid_defl.abs() <= bound, "{}", m.mid_defl);
        // Short of yield: the rod trips on its small-strain bound first.
        assert!(
            m.yield_margin > 0.0 && m.yield_margin <= 1.0,
            "{}",
            m.yield_margin
        );
    }
    // The margin falls as the rod bends: the whip's published states of
    // up to 3 mm strain the rod to more than 40 % of its yield strain
    // (measured: least margin 0.41; 0.6 leaves room for the tick ends
    // the whip's ringing happens to sample).
    let least = good.iter().map(|m| m.yield_margin).fold(1.0, f64::min);
    eprintln!("least yield margin before the trip {least:.3}");
    assert!(least < 0.6, "{least}");
    assert!(joints > good.len() / 2, "{joints} joint_states");
    eprintln!(
        "tripped after {} states, at {:.3} rad/s and {:.3} mm: {}",
        good.len(),
        last.crank_speed,
        last.mid_defl * 1e3,
        tripped.status_message
    );
    assert!(
        tripped.status_message.contains("the rod left the model"),
        "{}",
        tripped.status_message
    );
    // The notice is the last good state, bit for bit.
    assert_eq!(tripped.step, last.step);
    assert_eq!(tripped.crank_speed.to_bits(), last.crank_speed.to_bits());
    assert_eq!(tripped.dof_values, last.dof_values);
    // The step that passed the bound is in the tick after the last good
    // one (the whip rings at kHz: a tick's end can sit far below the
    // bound that a step inside it passed).
    let at = tripped.status_message.rsplit("at t = ").next().unwrap();
    let at: f64 = at.trim_end_matches(" s").parse().unwrap();
    let t_last = last.header.stamp.seconds();
    assert!(
        t_last < at && at <= t_last + 1e-3 + 1e-9,
        "{t_last} then {at}"
    );
    let d = next_where(&diag, Duration::from_secs(5), |d| {
        d.status[0].level == DiagnosticStatus::ERROR
    })
    .await
    .expect("diagnostics ERROR");
    let text = &d.status[0].message;
    assert!(
        text.contains("the rod left the model") && text.contains("at t = "),
        "{text}"
    );
    assert_eq!(
        diag_value(&d, "sim_time_s"),
        format!("{:.6}", last.header.stamp.seconds()),
        "diagnostics describe the last good state"
    );
    let margin: f64 = diag_value(&d, "yield_margin").parse().unwrap();
    assert!(margin > 0.0 && margin < 1.0, "yield margin {margin}");
    // ~/reset brings it back.
    let resp = call_reset(&mut peer).await;
    assert!(resp.success, "{resp:?}");
    cmd.publish(Float64 { data: 0.0 }).unwrap();
    let m = next_where(&ms, Duration::from_secs(2), |_| true)
        .await
        .expect("a state after the reset");
    assert_eq!(m.solver_status, MechanismState::STATUS_RUNNING);
    assert_eq!(
        m.step,
        hil_steps_per_tick(),
        "one tick from the initial state"
    );
    peer.close().await;
    let (code, _) = stop_in_async(&mut node, libc::SIGTERM);
    assert_eq!(code, Some(0), "{}", node.stderr());
    assert!(node.stderr().contains("simulation tripped"));
}

/// The volatile streams go out only while a reader subscribes, and
/// `qos_overrides` set an endpoint's QoS.
///
/// On demand: the node runs half a second of simulated time (500 ticks
/// at the default's 1 kHz) with a reader of mechanism_state and none of
/// /tf; then a reader of /tf joins. A writer numbers its samples from 1,
/// so the first /tf sample that reader gets, at tick k₁, would carry the
/// number k₁ had the node written every tick; written only once the
/// reader matched (after tick k₀, when it was created), it carries at
/// most k₁ − k₀ + 1.
///
/// The override: joint_states best effort and keep-last 1, as the
/// RustDDS discovery data of the peer reads the node's announcement; a
/// best-effort reader gets its samples; mechanism_state stays reliable.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn streams_go_out_on_demand_with_their_overridden_qos() {
    use futures::StreamExt;
    let mut node = start_node(
        48,
        &[
            "--ros-args",
            "-p",
            "qos_overrides./joint_states.publisher.reliability:=best_effort",
            "-p",
            "qos_overrides./joint_states.publisher.depth:=1",
        ],
    );
    let limit = Duration::from_secs(20);
    let mut peer = RustPeer::new(48, "demand_peer");
    let ms = peer.states("/mechanism_state");
    let per_tick = default_steps_per_tick();
    let s0 = next_where(&ms, limit, |m| m.step >= 500 * per_tick)
        .await
        .expect("mechanism_state past 500 ticks");
    let k0 = (s0.step / per_tick) as i64;
    let tf = peer.subscription::<TFMessage>("/tf", "tf2_msgs", "TFMessage", reliable(100));
    let first = tokio::time::timeout(limit, async {
        let s = tf.async_stream();
        futures::pin_mut!(s);
        loop {
            if let Some(Ok(x)) = s.next().await {
                return x;
            }
        }
    })
    .await
    .expect("a /tf sample");
    let (msg, info) = first;
    let k1 = (msg.transforms[0].header.stamp.seconds() * 1000.0).round() as i64;
    let seq = info.sequence_number();
    assert!(k1 > k0, "tick {k1} after {k0}");
    assert!(
        (1..=k1 - k0 + 1).contains(&seq),
        "the first /tf sample at tick {k1} is number {seq}: /tf went out before its reader joined after tick {k0}"
    );

    let js = peer.subscription::<JointState>(
        "/joint_states",
        "sensor_msgs",
        "JointState",
        best_effort(10),
    );
    next_where(&js, limit, |_| true)
        .await
        .expect("joint_states to a best-effort reader");
    let writers = peer.context.domain_participant().discovered_writers();
    let reliability = |topic: &str| {
        writers
            .iter()
            .find(|w| w.publication_topic_data.topic_name == topic)
            .map(|w| w.publication_topic_data.reliability)
    };
    assert!(
        matches!(
            reliability("rt/joint_states"),
            Some(Some(ros2_client::ros2::policy::Reliability::BestEffort))
        ),
        "{:?}",
        reliability("rt/joint_states")
    );
    assert!(
        matches!(
            reliability("rt/mechanism_state"),
            Some(Some(
                ros2_client::ros2::policy::Reliability::Reliable { .. }
            ))
        ),
        "{:?}",
        reliability("rt/mechanism_state")
    );
    peer.close().await;
    let (code, _) = stop_in_async(&mut node, libc::SIGTERM);
    assert_eq!(code, Some(0));
    let err = node.stderr();
    assert!(
        err.contains("/joint_states (sensor_msgs/JointState, best effort"),
        "{err}"
    );
}
