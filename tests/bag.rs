//! rosbag2 bags: written by `simulate --bag` and `node --record`, read by
//! independent readers (rosbags, mcap + mcap-ros2-support), replayed bit
//! for bit, recovered after SIGKILL, and refused when they should be.

mod common;

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use common::*;
use flexcrank::ros::msgs::{DiagnosticStatus, Float64, MechanismState};
use flexcrank::ros::topics::best_effort;

/// The readers' JSON (tests/peers/read_bag.py).
fn read_with_python(bag: &Path) -> serde_json::Value {
    let o = Command::new(python())
        .arg(repo().join("tests/peers/read_bag.py"))
        .arg(bag)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "read_bag.py: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

/// `flexcrank bag recover`, which must succeed.
fn recover(bag: &Path) {
    let o = flexcrank(&["bag", "recover", bag.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `flexcrank replay` of the bag with its own config must find no divergence.
fn assert_replays_identically(bag: &Path) {
    let o = replay(bag, &[]);
    assert!(
        o.status.success(),
        "replay: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `flexcrank simulate` of the max-stiffness preset for `duration`
/// seconds, writing `csv` and the bag `bag`, with `extra` arguments.
fn simulate_to_bag(duration: &str, csv: &Path, bag: &Path, extra: &[&str]) -> Output {
    let cfg = repo().join("config/paper-max-stiffness.yaml");
    let mut args = vec![
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        duration,
        "--output",
        csv.to_str().unwrap(),
        "--bag",
        bag.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    flexcrank(&args)
}

fn replay(bag: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["replay", bag.to_str().unwrap()];
    args.extend_from_slice(extra);
    flexcrank(&args)
}

#[test]
#[ignore = "needs the ROS 2 peers that tests/run prepares (tests/setup-ros)"]
fn simulate_bag_reads_back_in_both_readers_and_replays_identically() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("run");
    let csv = dir.path().join("run.csv");
    let o = simulate_to_bag("0.2", &csv, &bag, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(bag.join("metadata.yaml").exists() && bag.join("run_0.mcap").exists());
    let r = read_with_python(&bag);
    // Every tick's topics 200 times; the markers at 30 Hz of simulated
    // time, t = 0.001 .. 0.2 s: pictures k = 0 .. 6; the URDF once.
    for (topic, n) in [
        ("/joint_states", 200),
        ("/mechanism_state", 200),
        ("/clock", 200),
        ("/tf", 200),
        ("/visualization_marker_array", 7),
        ("/robot_description", 1),
    ] {
        assert_eq!(r["rosbags"]["counts"][topic], n, "{topic}: {r}");
        assert_eq!(r["rosbags"]["metadata_counts"][topic], n);
        assert_eq!(r["mcap"]["counts"][topic], n);
    }
    assert!(r["rosbags"]["counts"]["/diagnostics"].is_null());
    assert_eq!(
        r["rosbags"]["types"]["/mechanism_state"],
        "flexcrank_msgs/msg/MechanismState"
    );
    assert_eq!(r["mcap"]["profile"], "ros2");
    // Each channel carries its RIHS01 type hash (checked against rosidl's
    // in msg_layout.rs); metadata.yaml carries the same.
    let meta = std::fs::read_to_string(bag.join("metadata.yaml")).unwrap();
    for (topic, ty) in [
        ("/mechanism_state", "flexcrank_msgs/msg/MechanismState"),
        ("/joint_states", "sensor_msgs/msg/JointState"),
        ("/clock", "rosgraph_msgs/msg/Clock"),
        ("/tf", "tf2_msgs/msg/TFMessage"),
        (
            "/visualization_marker_array",
            "visualization_msgs/msg/MarkerArray",
        ),
        ("/robot_description", "std_msgs/msg/String"),
    ] {
        assert_eq!(r["rosbags"]["types"][topic], ty, "{topic}");
        let hash = flexcrank::ros::schemas::type_hash(ty).unwrap();
        assert_eq!(r["mcap"]["type_hashes"][topic], hash.as_str(), "{topic}");
        assert!(
            meta.contains(&format!("type_description_hash: {hash}")),
            "{meta}"
        );
    }
    // Values: rosbags' decoding equals what the simulator computed (the CSV
    // rows at the same times, round-trip formatted), field by field.
    let phi = csv_column(&csv, "phi");
    let mid = csv_column(&csv, "mid_defl");
    let u3 = csv_column(&csv, "u3");
    for s in r["rosbags"]["samples"]["/mechanism_state"]
        .as_array()
        .unwrap()
    {
        let k = (s["step"].as_u64().unwrap() / 100) as usize; // CSV row k is t = k ms
        assert_eq!(
            s["crank_angle"].as_f64().unwrap().to_bits(),
            phi[k].to_bits()
        );
        assert_eq!(s["mid_defl"].as_f64().unwrap().to_bits(), mid[k].to_bits());
        assert_eq!(
            s["dof_values"][4].as_f64().unwrap().to_bits(),
            u3[k].to_bits(),
            "u3 is DOF 4"
        );
        assert_eq!(s["dof_names"][4], "u3");
        assert_eq!(s["nodes"][3]["number"], 3);
    }
    let js = &r["rosbags"]["samples"]["/joint_states"][2];
    assert_eq!(
        js["name"],
        serde_json::json!(["crank_joint", "rod_joint", "slider_joint"])
    );
    assert_eq!(
        js["position"][0].as_f64().unwrap().to_bits(),
        phi[200].to_bits()
    );
    // /tf, decoded from the bag's own definitions: the crank frame turned
    // by φ of the same tick; the markers, the deformed links in their frames.
    let tf = &r["rosbags"]["samples"]["/tf"][2]["transforms"];
    assert_eq!(tf[0]["header"]["frame_id"], "base_link");
    assert_eq!(tf[0]["child_frame_id"], "crank_link");
    let q = &tf[0]["transform"]["rotation"];
    let yaw = 2.0 * q["z"].as_f64().unwrap().atan2(q["w"].as_f64().unwrap());
    let d = yaw - phi[200];
    assert!((d - std::f64::consts::TAU * (d / std::f64::consts::TAU).round()).abs() < 1e-14);
    let markers = &r["rosbags"]["samples"]["/visualization_marker_array"][2]["markers"];
    let rod = markers
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["ns"] == "rod")
        .unwrap();
    assert_eq!(rod["header"]["frame_id"], "rod_link");
    assert_eq!(rod["type"], 4, "LINE_STRIP");
    assert_eq!(rod["frame_locked"], true);
    assert_eq!(rod["points"].as_array().unwrap().len(), 2 * 8 + 1);
    let urdf = r["rosbags"]["samples"]["/robot_description"][0]["data"]
        .as_str()
        .unwrap();
    assert!(urdf.contains("<robot name=\"flexcrank\">"), "{urdf}");
    let last = &r["mcap"]["last_mechanism_state"];
    assert_eq!(
        last["crank_angle"].as_f64().unwrap().to_bits(),
        phi[200].to_bits()
    );

    let o = replay(&bag, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("200 recorded states"));
    let other = repo().join("config/paper-min-stiffness.yaml");
    let o = replay(&bag, &["--config", other.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("diverged at t = 0.001 s in crank_angle"), "{e}");
}

/// A recording node driven by a controller: the bag holds every topic and
/// every command, in the counts the node reports, with the values the
/// controller received, and replays bit for bit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn node_recording_matches_what_was_sent_and_replays() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("rec");
    let hil = repo().join("config/hil.yaml");
    let mut node = start_node(
        51,
        &[
            "node",
            "--config",
            hil.to_str().unwrap(),
            "--record",
            bag.to_str().unwrap(),
        ],
    );
    let mut peer = RustPeer::new(51, "rec_peer");
    let cmd = peer.commands("/torque_command", best_effort(10));
    let ms = peer.states("/mechanism_state");
    peer.wait_matched(Some(&cmd), Some(&ms)).await;
    // Commands until the controller has 1000 states that applied them.
    let mut received = std::collections::BTreeMap::new();
    let t0 = Instant::now();
    let mut i = 0u32;
    while received.len() < 1000 {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "states stopped coming"
        );
        i += 1;
        cmd.publish(Float64 {
            data: 0.001 * f64::from(i % 50),
        })
        .unwrap();
        if let Some(m) = next_where(&ms, Duration::from_millis(5), |_| true).await {
            received.insert(m.step, m.crank_angle);
        }
    }
    peer.close().await;
    let (code, _) = stop_in_async(&mut node, libc::SIGINT);
    let err = node.stderr();
    assert_eq!(code, Some(0), "{err}");
    // The node's own count line: "bag DIR finished: /torque_command N, ...".
    let line = err
        .lines()
        .find(|l| l.contains("finished:"))
        .unwrap_or_else(|| panic!("{err}"));
    let r = read_with_python(&bag);
    for part in line.split("finished: ").nth(1).unwrap().split(", ") {
        let (topic, n) = part.rsplit_once(' ').unwrap();
        let n: u64 = n.parse().unwrap();
        assert_eq!(
            r["rosbags"]["counts"][topic].as_u64().unwrap_or(0),
            n,
            "{topic}"
        );
        assert_eq!(
            r["mcap"]["counts"][topic].as_u64().unwrap_or(0),
            n,
            "{topic}"
        );
    }
    assert!(
        r["rosbags"]["counts"]["/torque_command"].as_u64().unwrap() > 100,
        "commands recorded"
    );
    assert!(r["rosbags"]["counts"]["/diagnostics"].as_u64().unwrap() >= 1);
    // The visual topics: the URDF once, /tf with every state, markers.
    let count = |t: &str| r["rosbags"]["counts"][t].as_u64().unwrap_or(0);
    assert_eq!(count("/robot_description"), 1);
    assert_eq!(count("/tf"), count("/mechanism_state"));
    assert!(count("/visualization_marker_array") > 0);
    // What the controller received is what the bag holds.
    let mut matched = 0;
    for data in bag_messages(&bag, "/mechanism_state") {
        let s: MechanismState = flexcrank::ros::msgs::decode(&data).unwrap();
        if let Some(a) = received.get(&s.step) {
            assert_eq!(a.to_bits(), s.crank_angle.to_bits());
            matched += 1;
        }
    }
    assert!(matched > 100, "matched {matched} states");
    assert_replays_identically(&bag);
}

/// SIGKILL mid-recording, then `bag recover`: a readable bag with at least
/// everything up to the last flush (chunks close every second).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn killed_recording_is_recovered() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("killed");
    let mut node = start_node(52, &["node", "--record", bag.to_str().unwrap()]);
    // Kill it once the file on disk holds 2000 states: two flushes have
    // reached the disk (the event the test needs to survive), read back
    // the way recovery will read them.
    let t0 = Instant::now();
    let durable = || {
        let Ok(mut r) = flexcrank::bag::BagReader::open(&bag, true) else {
            return 0;
        };
        let mut n = 0;
        while let Some(Ok(m)) = r.next() {
            n += usize::from(r.topics()[m.topic].name == "/mechanism_state");
        }
        n
    };
    while durable() < 2000 {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "nothing flushed: {}",
            node.stderr()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (code, _) = stop_in_async(&mut node, libc::SIGKILL);
    assert_eq!(code, None, "killed");
    assert!(
        !bag.join("metadata.yaml").exists(),
        "no clean finish after SIGKILL"
    );
    recover(&bag);
    let r = read_with_python(&bag);
    let n = r["rosbags"]["counts"]["/mechanism_state"].as_u64().unwrap();
    // At least what was on the disk before the kill.
    assert!(n >= 2000, "{n} states kept: {r}");
    assert_eq!(r["mcap"]["counts"]["/mechanism_state"].as_u64().unwrap(), n);
    assert_replays_identically(&bag);
}

/// A disk that fills up mid-recording: recording stops with the OS's
/// reason on /diagnostics (ERROR) and in the log, the node keeps running
/// and stops cleanly, and the bag, recovered once there is space, holds
/// what was flushed before the disk filled and replays bit for bit.
///
/// The disk is a 1 MiB tmpfs mounted in a private mount namespace of the
/// node alone (`unshare --mount`; in tests/run's user namespace no other
/// privilege is needed), over a directory of the test's own.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
async fn full_disk_stops_the_recording_not_the_node() {
    require_isolation();
    let dir = tempfile::tempdir().unwrap();
    let (disk, out) = (dir.path().join("disk"), dir.path().join("out"));
    std::fs::create_dir(&disk).unwrap();
    std::fs::create_dir(&out).unwrap();
    let stderr_path = dir.path().join("node.stderr");
    // The wrapper mounts the small disk, runs the node (its pid written for
    // the test's signals), then copies what the node left to `out`.
    let script = r#"mount -t tmpfs -o size=1m flexcrank-full "$1" || exit 3
"$2" node --record "$1/bag" &
echo $! > "$3/pid"
wait $!
rc=$?
cp -r "$1/bag" "$3/bag"
exit $rc"#;
    let mut wrapper = Command::new("unshare")
        .args([
            "--mount",
            "--propagation",
            "private",
            "sh",
            "-c",
            script,
            "sh",
        ])
        .arg(&disk)
        .arg(env!("CARGO_BIN_EXE_flexcrank"))
        .arg(&out)
        .env("ROS_DOMAIN_ID", "53")
        .env_remove("RUST_LOG")
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&stderr_path).unwrap())
        .spawn()
        .expect("unshare");
    let stderr = || std::fs::read_to_string(&stderr_path).unwrap_or_default();
    let t0 = Instant::now();
    let pid: i32 = loop {
        if let Some(p) = std::fs::read_to_string(out.join("pid"))
            .ok()
            .and_then(|t| t.trim().parse().ok())
        {
            break p;
        }
        if let Some(st) = wrapper.try_wait().unwrap() {
            panic!("the wrapper ended ({st}): {}", stderr());
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "no node started");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };

    let mut peer = RustPeer::new(53, "full_disk_peer");
    let diag = peer.diagnostics();
    let ms = peer.states("/mechanism_state");
    let failed = next_where(&diag, Duration::from_secs(20), |d| {
        d.status[0].level == DiagnosticStatus::ERROR
    })
    .await;
    let Some(failed) = failed else {
        unsafe { libc::kill(pid, libc::SIGKILL) };
        let _ = wrapper.wait();
        panic!("no ERROR on /diagnostics; node log:\n{}", stderr());
    };
    let status = diag_value(&failed, "bag_status");
    assert!(status.contains("No space left on device"), "{status}");
    assert!(failed.status[0].message.contains("record"), "{failed:?}");
    // The simulation goes on after the failure: 200 more ticks.
    let a = next_where(&ms, Duration::from_secs(2), |_| true)
        .await
        .expect("states after the failure");
    let later = a.step + 200 * default_steps_per_tick();
    let b = next_where(&ms, Duration::from_secs(10), |m| m.step >= later).await;
    assert!(b.is_some(), "no state 200 ticks after step {}", a.step);
    peer.close().await;

    unsafe { libc::kill(pid, libc::SIGINT) };
    let code = tokio::task::block_in_place(|| wait_exit(&mut wrapper, STOP_LIMIT));
    let Some(code) = code else {
        unsafe { libc::kill(pid, libc::SIGKILL) };
        let _ = wrapper.wait();
        panic!("the node did not stop: {}", stderr());
    };
    let err = stderr();
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("recording stopped") && err.contains("No space left on device"),
        "{err}"
    );
    assert!(
        err.contains("bag recover"),
        "the log says what to do: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    // With space again (the copy in `out`), the bag is rebuilt and holds
    // whole seconds of states (flushed once a second) that replay exactly.
    let bag = out.join("bag");
    assert!(
        !bag.join("metadata.yaml").exists(),
        "not finished on a full disk"
    );
    recover(&bag);
    let states = bag_messages(&bag, "/mechanism_state").len();
    eprintln!("full disk: {states} states kept; {status}");
    assert!(states >= 500, "{states} states kept");
    assert_replays_identically(&bag);
}

#[test]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
fn bad_bags_and_directories_are_refused_clearly() {
    require_isolation();
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("b");
    let csv = dir.path().join("x.csv");
    let sim = |extra: &[&str]| simulate_to_bag("0.01", &csv, &bag, extra);
    assert!(sim(&[]).status.success());
    // An existing bag is refused, by simulate and by the node, unless --overwrite.
    let o = sim(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--overwrite"));
    let o = flexcrank(&["node", "--record", bag.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(sim(&["--overwrite"]).status.success());
    // An unwritable place.
    let o = simulate_to_bag("0.01", &csv, Path::new("/proc/flexcrank-bag"), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/proc/flexcrank-bag"));
    // A corrupt bag.
    let bad = dir.path().join("bad");
    std::fs::create_dir(&bad).unwrap();
    std::fs::write(bad.join("bad_0.mcap"), b"this is not an mcap file at all").unwrap();
    for o in [
        replay(&bad, &[]),
        flexcrank(&["bag", "recover", bad.to_str().unwrap()]),
    ] {
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains("not an MCAP file") && e.contains("bad_0.mcap"),
            "{e}"
        );
    }
    // A bag cut in the middle is refused by replay, rescued by recover.
    let cut = dir.path().join("cut");
    std::fs::create_dir(&cut).unwrap();
    let whole = std::fs::read(bag.join("b_0.mcap")).unwrap();
    std::fs::write(cut.join("cut_0.mcap"), &whole[..whole.len() * 2 / 3]).unwrap();
    assert_eq!(replay(&cut, &[]).status.code(), Some(2));
    assert!(flexcrank(&["bag", "recover", cut.to_str().unwrap()])
        .status
        .success());
}
