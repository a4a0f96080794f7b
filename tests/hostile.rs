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
    let mut node = start_node(71, &args);
    let mut peer = RustPeer::new(71, "hostile_watch");
    let cmd = peer.commands("/torque_command", reliable(10));
    let ms = peer.states("/mechanism_state");
    let diag = peer.diagnostics();
    peer.wait_matched(Some(&cmd), Some(&ms)).await;
    let hostile =
        std::thread::spawn(|| run_peer(71, "hostile.py", &["50"], Duration::from_secs(120)));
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
    assert!(states > 100, "the node kept publishing: {states} states");
    let counted = next_where(&diag, Duration::from_secs(10), |d| {
        diag_value(d, "commands_malformed")
            .parse::<u64>()
            .unwrap_or(0)
            >= total
    })
    .await
    .expect("every foreign sample counted as malformed");
    assert_eq!(
        diag_value(&counted, "commands_malformed"),
        total.to_string()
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
    assert!(!err.contains("panicked"), "{err}");
    peer.close().await;
}
