//! Hostile peers: another DDS vendor's participant (Cyclone DDS from
//! Python, tests/peers/hostile.py) publishes samples whose type names
//! claim our command types but whose layouts differ. The node must refuse
//! each one, count it in /diagnostics, apply nothing, and go on.

mod common;

use std::time::Duration;

use common::*;
use flexcrank::ros::msgs::Float64;
use flexcrank::ros::topics::reliable;

/// 50 samples of each of three foreign layouts (a string and a single
/// byte as std_msgs/Float64 on torque_command, a JointState whose name
/// sequence claims 2³¹ − 1 entries on joint_commands), sent while the
/// node runs in real time on hil.yaml with no command: every one is
/// counted as malformed (the writer waits for its match, and on the
/// loopback nothing is lost), no state the node publishes meanwhile has a
/// command or a motion, and a good command afterwards is applied.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn foreign_layouts_under_our_type_names_are_refused() {
    let args = hil_ideal_args(&[], &["-p", "node.command_timeout:=60.0"]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    // glibc's mmap threshold fixed at its default: without that, freeing
    // a 10-MB block raises the threshold past it, the next ones come from
    // the heap, and the allocator may keep that freed heap for reuse
    // (+5.4 MB in one run with every sample acknowledged), which is not
    // the node's keeping. Fixed, a block of this size is mapped and
    // unmapped, and RSS shows what the node and RustDDS hold (+36 to
    // +236 kB in six runs).
    let mut node = start_node_env(
        71,
        &args,
        &[("GLIBC_TUNABLES", "glibc.malloc.mmap_threshold=131072")],
    );
    let mut peer = RustPeer::new(71, "hostile_watch");
    let cmd = peer.commands("/torque_command", reliable(10));
    let ms = peer.states("/mechanism_state");
    let diag = peer.diagnostics();
    peer.wait_matched(Some(&cmd), Some(&ms)).await;
    let rss_before = rss_floor(&node, &diag).await;
    let hostile =
        std::thread::spawn(|| run_peer(71, "hostile.py", &["50", "5"], Duration::from_secs(120)));
    let mut states = 0usize;
    while !hostile.is_finished() {
        if let Some(m) = next_where(&ms, Duration::from_millis(200), |_| true).await {
            assert_eq!(
                m.torque_command, 0.0,
                "a foreign sample became a command: {m:?}"
            );
            assert_eq!(m.crank_speed, 0.0, "the crank moved: {m:?}");
            states += 1;
        }
    }
    let sent = hostile.join().unwrap();
    let total: u64 = ["string", "byte", "huge"]
        .iter()
        .map(|k| sent[k].as_u64().unwrap())
        .sum();
    assert_eq!(total, 150, "every writer matched: {sent}");
    let big = sent["big"].as_u64().unwrap();
    assert_eq!(big, 5, "every 10-MB sample acknowledged: {sent}");
    assert!(states > 100, "the node kept publishing: {states} states");
    // The small ones all; of the 10-MB ones at least one (joint_commands
    // keeps the last 1: a newer one may replace one not yet taken).
    let counted = next_where(&diag, Duration::from_secs(10), |d| {
        diag_value(d, "commands_malformed")
            .parse::<u64>()
            .unwrap_or(0)
            > total
    })
    .await
    .expect("every foreign sample counted as malformed");
    let malformed: u64 = diag_value(&counted, "commands_malformed").parse().unwrap();
    assert!(
        (total + 1..=total + big).contains(&malformed),
        "{malformed} malformed of {total} + {big}"
    );
    // The memory the 10-MB samples took is given back: the node's decoder
    // stops at the 1025th entry, and the DDS reader's reassembly is freed
    // once the sample is taken and a newer one replaces it in
    // joint_commands' keep-last-1 cache (a good command does). 2 MiB of
    // slack, against 10 MB a sample kept. The peer writes each 10-MB
    // sample once the last is acknowledged: one still being repaired when
    // the next replaced it in the writer's history would never complete,
    // and RustDDS keeps such reassemblies (docs/ros.md, "Known limits").
    // A second apart without the wait, and without the fixed threshold
    // above, one CI run ended +17 MB.
    let good = peer.publisher::<flexcrank::ros::msgs::JointState>(
        "/joint_commands",
        "sensor_msgs",
        "JointState",
        reliable(1),
    );
    tokio::time::timeout(
        Duration::from_secs(10),
        good.wait_for_subscription(&peer.node),
    )
    .await
    .expect("the node subscribes to joint_commands");
    good.publish(flexcrank::ros::msgs::JointState {
        name: vec!["crank_joint".into()],
        effort: vec![0.0],
        ..Default::default()
    })
    .unwrap();
    next_where(&diag, Duration::from_secs(10), |d| {
        diag_value(d, "joint_commands_received")
            .parse::<u64>()
            .unwrap_or(0)
            >= 1
    })
    .await
    .expect("the good joint command arrives");
    let rss_after = rss_floor(&node, &diag).await;
    eprintln!("RSS before the hostile peer {rss_before} kB, after {rss_after} kB");
    assert!(
        rss_after <= rss_before + 2048,
        "RSS {rss_before} kB → {rss_after} kB"
    );
    assert_eq!(diag_value(&counted, "commands_saturated"), "0");
    // The node still takes a good command.
    cmd.publish(Float64 { data: 0.1 }).unwrap();
    let applied = next_where(&ms, Duration::from_secs(10), |m| m.torque_command == 0.1).await;
    assert!(
        applied.is_some(),
        "a good command after the foreign ones is applied"
    );
    let (code, _) = stop_in_async(&mut node, libc::SIGINT);
    let err = node.stderr();
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("refused a malformed sample on torque_command"),
        "{err}"
    );
    assert!(
        err.contains("refused a malformed sample on joint_commands"),
        "{err}"
    );
    assert!(
        err.contains("JointState.position: more than 1024 entries"),
        "the 10-MB JointState is refused by its bound: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    peer.close().await;
}
