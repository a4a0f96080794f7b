//! The node on a degraded network: a namespace of its own for the node and
//! an rclpy PI speed controller (tests/peers/lossy-net.sh, nested in
//! tests/run's), where nftables drops 5 % of the UDP datagrams at random
//! as they arrive and tc's token bucket shapes the loopback (this kernel
//! has no netem) with 20 ms of queue. Three runs:
//! - clean: no loss, no shaping, the reference;
//! - lossy: 5 % loss, the bucket at 50 Mbit/s (4.6 times the loop's
//!   10.8 Mbit/s in steady state), the controller's state readers
//!   reliable (rclpy's default, keep last 10);
//! - narrow: 5 % loss, the bucket at 12 Mbit/s (1.11 times), the state
//!   readers best effort (ROS's sensor-data profile). Reliable readers
//!   need 1.5 times the loop's traffic: at 1.11 times, RustDDS's repairs
//!   without NACK suppression collapsed 3 runs of 6 (README, Reliability;
//!   docs/ros.md, Known limits), so that pairing is not in the suite.
//!
//! What must hold under the loss (the tick rate is reported, not
//! asserted: a timing on a shared host): the
//! watchdog trips command_timeout after the last command and recovers
//! when commands return; the controller's readers of joint_states and
//! mechanism_state get their samples in order, once;
//! and the PI holds its speed within the clean run's band widened by what
//! the crank can drift while the controller is blind: the clean run's
//! largest crank acceleration times the longest gap between the states
//! it received.

mod common;

use std::process::{Command, Stdio};

use common::*;
use serde_json::Value;

/// One run: the peer's report, the datagrams that arrived and those
/// dropped, the bytes through the loopback, and the node's exit code.
struct Run {
    peer: Value,
    udp_in: f64,
    udp_dropped: f64,
    bytes: f64,
    /// Datagrams the token bucket held back (overlimits) and dropped.
    shaped: (f64, f64),
    node_exit: i32,
    log: String,
}

fn run(domain: u16, permille: u32, rate_kbit: u32, qos: &str) -> Run {
    require_isolation();
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("node.log");
    let node = hil_ideal_args(&[], &[]);
    let out = Command::new("unshare")
        .args(["--net", "--", "bash"])
        .arg(repo().join("tests/peers/lossy-net.sh"))
        .arg(permille.to_string())
        .arg(rate_kbit.to_string())
        .arg(&log)
        .arg("--")
        .arg(env!("CARGO_BIN_EXE_flexcrank"))
        .args(&node)
        .arg("--")
        .arg(python())
        .arg(repo().join("tests/peers/lossy.py"))
        .args(["5.0", "6.0", qos])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        .env_remove("RUST_LOG")
        .stdin(Stdio::null())
        .output()
        .expect("start lossy-net.sh");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let log = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        out.status.success(),
        "lossy-net.sh failed ({}):\n{text}\n{}\nthe node's log:\n{log}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let line = |prefix: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(prefix))
            .unwrap_or_else(|| panic!("no {prefix}line in:\n{text}"))
            .to_string()
    };
    let peer: Value = serde_json::from_str(
        text.lines()
            .rev()
            .find(|l| l.starts_with('{'))
            .unwrap_or_else(|| panic!("the peer printed no JSON:\n{text}")),
    )
    .unwrap();
    let nft: Value = serde_json::from_str(&line("NFT ")).unwrap();
    let counter = |name: &str| {
        nft["nftables"]
            .as_array()
            .unwrap()
            .iter()
            .find_map(|e| (e["counter"]["name"] == name).then(|| e["counter"]["packets"].as_f64()))
            .flatten()
            .unwrap_or_else(|| panic!("no counter {name}: {nft}"))
    };
    let tc: Value = serde_json::from_str(&line("TC ")).unwrap();
    Run {
        udp_in: counter("udp_in"),
        udp_dropped: counter("udp_dropped"),
        bytes: tc[0]["bytes"].as_f64().unwrap_or(0.0),
        shaped: (
            tc[0]["overlimits"].as_f64().unwrap_or(0.0),
            tc[0]["drops"].as_f64().unwrap_or(0.0),
        ),
        node_exit: line("NODE_EXIT ").trim().parse().unwrap(),
        peer,
        log,
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

#[test]
#[ignore = "starts DDS participants, nft and tc: run through tests/run (a loopback-only network namespace)"]
fn the_loop_holds_on_a_lossy_shaped_network() {
    let clean = run(75, 0, 0, "reliable");
    let lossy = run(76, 50, 50_000, "reliable");
    let narrow = run(77, 50, 12_000, "best_effort");
    for (name, r) in [("clean", &clean), ("lossy", &lossy), ("narrow", &narrow)] {
        let p = &r.peer;
        eprintln!(
            "{name}: {:.0} UDP datagrams arrived, {:.0} dropped ({:.2} %), {:.1} MB through lo \
             ({:.0} held back and {:.0} dropped by the token bucket); \
             joint_states {}, mechanism_state {}; speed band {}; watchdog after {} s; \
             tick rate min {} Hz, real-time factor min {}",
            r.udp_in,
            r.udp_dropped,
            100.0 * r.udp_dropped / r.udp_in.max(1.0),
            r.bytes / 1e6,
            r.shaped.0,
            r.shaped.1,
            p["joint_states"],
            p["mechanism_state"],
            p["speed_band"],
            p["watchdog_after_s"],
            p["tick_rate_min"],
            p["rtf_min"],
        );
        assert_eq!(
            r.node_exit, 0,
            "{name}: the node's exit; its log:\n{}",
            r.log
        );
        assert!(!r.log.contains("panicked"), "{name}: {}", r.log);
        assert_eq!(
            p["done"], true,
            "{name}: the watchdog tripped and recovered: {p}"
        );
        for topic in ["joint_states", "mechanism_state"] {
            let s = &p[topic];
            assert_eq!(s["out_of_order"], 0, "{name} {topic}: {s}");
            assert_eq!(s["duplicates"], 0, "{name} {topic}: {s}");
        }
        // How many arrive is reported, not asserted: a reliable keep-last-10
        // reader (rclpy's default) gets the samples that its repair, and
        // rclpy's own pace at 2 kHz of callbacks, bring within 10 of the
        // newest, and no others. That is the QoS.
        // The watchdog, from the state the last command answered to the
        // first state without it: command_timeout (0.1 s), less the
        // commands lost at the end (10 in a row at 5 % has odds of 10⁻¹³),
        // plus the last command's trip to the node and the tick it is
        // checked in (20 ms: a few on loopback, this host's worst wake-up
        // besides, docs/realtime.md).
        let after = f(&p["watchdog_after_s"]);
        assert!(
            (0.1 - 0.01..=0.1 + 0.02).contains(&after),
            "{name}: the watchdog zeroed the command {after} s after the last one"
        );
        // The tick rate is printed above, not asserted: on this shared
        // host it is a timing, and the tests assert none.
    }
    // The loss achieved: 5 % of the datagrams, within 5 standard
    // deviations of the binomial count.
    // The loss achieved: 5 % of the datagrams, within 5 standard
    // deviations of the binomial count (the token bucket's own drops come
    // before nftables' input hook and are counted apart).
    for (name, r) in [("lossy", &lossy), ("narrow", &narrow)] {
        let n = r.udp_in;
        let share = r.udp_dropped / n;
        let sigma = (0.05 * 0.95 / n).sqrt();
        assert!(
            (share - 0.05).abs() < 5.0 * sigma,
            "{name}: dropped {share} of {n} datagrams"
        );
    }
    assert_eq!(clean.udp_dropped, 0.0);
    // The speed: the clean band, widened by the drift while blind.
    let band = |r: &Run| {
        let b = r.peer["speed_band"].as_array().unwrap();
        (f(&b[0]), f(&b[1]))
    };
    let (lo, hi) = band(&clean);
    for (name, r) in [("lossy", &lossy), ("narrow", &narrow)] {
        // The bound is the network's: blind for the longest gap in the
        // states, with the last command held. A gap past command_timeout
        // (0.1 s) that the controller's own clock shows as a wait between
        // its callbacks (within a tick and a half of its length) is the
        // host not running the controller, which no loss rate predicts: the
        // watchdog is then right to zero the command, and the band is
        // reported, not checked.
        let js = &r.peer["joint_states"];
        let (gap, wait) = (f(&js["worst_gap_s"]), f(&js["worst_wait_s"]));
        if gap > 0.1 && wait >= gap - 1.5e-3 {
            eprintln!(
                "{name}: the controller's process waited {wait:.3} s between two states \
                 (the host, not the network); its speed band {:?} is not checked",
                band(r)
            );
            continue;
        }
        let (llo, lhi) = band(r);
        let drift = f(&clean.peer["accel_max"]) * f(&r.peer["joint_states"]["worst_gap_s"]);
        eprintln!(
            "speed bands: clean {lo:.4}..{hi:.4}, {name} {llo:.4}..{lhi:.4} rad/s; allowed drift {drift:.4} rad/s"
        );
        assert!(
            llo >= lo - drift && lhi <= hi + drift,
            "{name}: band {llo}..{lhi} outside {lo}..{hi} ± {drift}"
        );
    }
}
