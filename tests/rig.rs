//! The rig's instruments through DDS, seen by rclpy in lockstep
//! (tests/peers/rig.py): the encoder's grid, delay and count velocity, the
//! motor's lag and limits, the strain gauge against the rod's curvature,
//! scheduled and injected faults with their diagnostics and events, the
//! noise's statistics, seeds, and a bit-identical replay of a recording.

mod common;

use std::f64::consts::TAU;
use std::path::Path;
use std::time::Duration;

use common::*;
use serde_json::Value;

/// hil.yaml's control tick, s.
const T: f64 = 1e-3;

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// One tick's records, by tick number.
struct Run {
    out: Value,
    /// tick → (step, φ, φ̇, torque, command, status, rod nodes [s, axial,
    /// transverse, θ], φ̈).
    states: std::collections::BTreeMap<i64, Vec<Value>>,
    /// tick → (position, velocity, effort).
    joints: std::collections::BTreeMap<i64, [f64; 3]>,
    /// tick → (raw, voltage, strain).
    gauge: std::collections::BTreeMap<i64, [f64; 3]>,
    stderr: String,
}

fn tick_of(ns: &Value) -> i64 {
    (ns.as_f64().unwrap() * 1e-9 / T).round() as i64
}

/// The node on hil.yaml in lockstep with the rig section `rig` (YAML, the
/// `rig:` mapping's body), driven by tests/peers/rig.py with `args`;
/// recording to `record` if given.
fn run(domain: u16, rig: &str, args: &[&str], record: Option<&Path>) -> Run {
    let _slot = realtime_slot();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("rig.yaml");
    let body: String = rig.lines().map(|l| format!("      {l}\n")).collect();
    std::fs::write(
        &file,
        format!("flexcrank:\n  ros__parameters:\n    rig:\n{body}"),
    )
    .unwrap();
    let cfg = repo().join("config/hil.yaml");
    let mut node_args = vec![
        "node".to_string(),
        "--config".into(),
        cfg.to_str().unwrap().into(),
    ];
    if let Some(r) = record {
        node_args.extend(["--record".into(), r.to_str().unwrap().into()]);
    }
    node_args.extend([
        "--ros-args".into(),
        "--params-file".into(),
        file.to_str().unwrap().into(),
        "-p".into(),
        "node.lockstep:=true".into(),
        // The paper's step, Newmark: the motor check below takes the speed
        // at a step's start from the state's end to α's change within the
        // step, 3 ppm of the limit at 10 µs. At hil.yaml's 100 µs it would
        // be up to 1e-5 N·m (it grows as Δt²), and the check could no longer
        // tell the start of the step from its end.
        "-p".into(),
        "dt:=1.0e-5".into(),
        "-p".into(),
        "spectral_radius:=1.0".into(),
    ]);
    let node_args: Vec<&str> = node_args.iter().map(String::as_str).collect();
    let mut node = start_node(domain, &node_args);
    let out = run_peer(domain, "rig.py", args, Duration::from_secs(240));
    let (code, _) = node.stop(libc::SIGINT, STOP_LIMIT);
    let stderr = node.stderr();
    assert_eq!(code, Some(0), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let mut r = Run {
        states: Default::default(),
        joints: Default::default(),
        gauge: Default::default(),
        stderr,
        out,
    };
    for s in r.out["states"].as_array().unwrap() {
        let s = s.as_array().unwrap();
        r.states.insert(tick_of(&s[0]), s[1..].to_vec());
    }
    for j in r.out["joints"].as_array().unwrap() {
        let j = j.as_array().unwrap();
        r.joints
            .insert(tick_of(&j[0]), [f(&j[1]), f(&j[2]), f(&j[3])]);
    }
    for g in r.out["gauge"].as_array().unwrap() {
        let g = g.as_array().unwrap();
        r.gauge
            .insert(tick_of(&g[0]), [f(&g[1]), f(&g[2]), f(&g[3])]);
    }
    r
}

/// Counts per revolution and index of the runs below.
const CPR: f64 = 10_000.0;
const OFFSET: f64 = 0.01;

/// The rig of the exact run: a noise-free encoder of 10 000 counts with a
/// 3-tick delay and count-difference velocity; a motor of τ = 2 ms,
/// limited to 0.3 N·m and 100 rad/s, frictionless; a gauge with 1 mV of
/// noise; the encoder stuck over [0.5, 0.7) s and the motor off over
/// [0.8, 0.9) s.
const EXACT: &str = "seed: 3
encoder: {counts_per_rev: 10000, offset: 0.01, noise_counts: 0.0, delay_ticks: 3}
velocity: difference
velocity_filter_hz: 0.0
actuator: {time_constant: 0.002, torque_limit: 0.3, no_load_speed: 100.0, friction_coulomb: 0.0, friction_viscous: 0.0}
strain_gauge: {enabled: true, excitation: 5.0, gauge_factor: 2.0, gain: 200.0, bits: 16, range: 10.0, noise: 0.001, drift: 0.0}
faults: [{at: 0.5, duration: 0.2, channel: encoder, kind: stuck}, {at: 0.8, duration: 0.1, channel: actuator, kind: off}]";

/// Everything the rig does, checked against the model's own state of
/// each tick (mechanism_state): the encoder, the motor, the gauge, the
/// faults, the services and /diagnostics; then the recording replays bit
/// for bit.
#[test]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
fn the_rig_measures_and_drives_as_configured() {
    let bag_dir = tempfile::tempdir().unwrap();
    let bag = bag_dir.path().join("rig-bag");
    let bad = r#"[{"channel": "gripper", "kind": "stuck", "value": 0, "duration": 0},
                  {"channel": "encoder", "kind": "offset", "value": NaN, "duration": 0},
                  {"channel": "encoder", "kind": "stuck", "value": 0, "duration": -1},
                  {"channel": "actuator", "kind": "dropout", "value": 0, "duration": 0}]"#;
    let inject = r#"{"channel": "encoder", "kind": "offset", "value": 0.25, "duration": 0}"#;
    let r = run(
        61,
        EXACT,
        &["1500", "0.5", "-0.2", "1000", "1100", inject, "1300", bad],
        Some(&bag),
    );
    assert_eq!(r.states.len(), 1500, "a state per tick");
    assert_eq!(*r.states.keys().next().unwrap(), 1);
    let delta = TAU / CPR;
    let phi = |k: i64| {
        if k == 0 {
            0.0
        } else {
            f(&r.states[&k][1])
        }
    };
    // The count of each sample: the floor of the true angle's, held while
    // the encoder is stuck (the ticks starting at 0.500 … 0.699 s).
    let mut counts = vec![((0.0 - OFFSET) / delta).floor()];
    for k in 1..=1500i64 {
        let c = if (501..=700).contains(&k) {
            counts[k as usize - 1]
        } else {
            ((phi(k) - OFFSET) / delta).floor()
        };
        counts.push(c);
    }
    let sampled = |k: i64| counts[(k - 3).max(0) as usize];
    let mut moved_while_stuck = 0.0f64;
    for k in 1..=1500i64 {
        let Some(&[pos, vel, _]) = r.joints.get(&k) else {
            panic!("no joint_states at tick {k}")
        };
        let offset = if (1101..=1300).contains(&k) {
            0.25
        } else {
            0.0
        };
        // On the grid through the index, to round-off of the angle.
        let grid = (pos - offset - OFFSET) / delta;
        assert!((grid - grid.round()).abs() < 1e-6, "tick {k}: off the grid");
        let want = OFFSET + sampled(k) * delta + offset;
        assert!((pos - want).abs() < 1e-9, "tick {k}: {pos} against {want}");
        let v = (sampled(k) - sampled(k - 1)) * delta / T;
        assert!(
            (vel - v).abs() < 1e-9,
            "tick {k}: velocity {vel} against {v}"
        );
        if (504..=703).contains(&k) {
            assert_eq!(pos, r.joints[&504][0], "stuck at tick {k}");
            moved_while_stuck = moved_while_stuck.max((phi(k) - phi(504)).abs());
        }
    }
    assert!(
        moved_while_stuck > 100.0 * delta,
        "the crank moved {moved_while_stuck} rad while the encoder was stuck"
    );

    // The motor: from rest, the lagged step of the limited command,
    // 0.3 (1 − e^(−t/τ)), to round-off, while short of the back-EMF line;
    // then on that line, L (1 − ω/ω₀), ω the speed at the start of the
    // tick's last step of Δt = 10 µs (the state's less α·Δt, to α's
    // change within that step, which the rod's ringing makes up to ~1e-7
    // N·m here: 1e-6 is 3 ppm of the limit, far below any other effect);
    // off over [0.8, 0.9) s: no torque.
    let (dt, bound) = (1e-5, 1e-6);
    for k in 1..=4i64 {
        let want = 0.3 * (1.0 - (-(k as f64) * T / 0.002).exp());
        let got = f(&r.states[&k][3]);
        assert!((got - want).abs() < 1e-12, "tick {k}: {got} against {want}");
    }
    // (Before the motor is off, and once its lag has settled after.)
    for k in (30..=800i64).chain(931..1000) {
        let (w, tau) = (f(&r.states[&k][2]), f(&r.states[&k][3]));
        let alpha = f(&r.states[&k][7]);
        let line = 0.3 * (1.0 - (w - alpha * dt) / 100.0);
        assert!(
            (tau - line).abs() < bound,
            "tick {k}: {tau} against {line} at {w} rad/s"
        );
    }
    for k in 801..=900i64 {
        assert_eq!(f(&r.states[&k][3]), 0.0, "motor off at tick {k}");
    }
    assert!(f(&r.states[&901][3]).abs() > 0.01, "the motor is back");
    let top = r.states.values().map(|s| f(&s[2])).fold(0.0, f64::max);
    assert!(
        top < 100.0 && top > 50.0,
        "the back-EMF held the speed: {top}"
    );

    // The gauge: the calibrated strain is the rod's outer-fibre bending
    // strain at midspan, −κ D/2, from the state's nodal DOFs (κ the mean
    // of the two elements' Hermite curvatures at the midspan node), within
    // half a count and six noise deviations (1 mV over 500 V per unit
    // strain: 2 µε; six: a false alarm in 10⁹ samples).
    let c = flexcrank::ros::params::Params::from_yaml(
        &std::fs::read_to_string(repo().join("config/hil.yaml")).unwrap(),
        "flexcrank",
    )
    .unwrap()
    .model;
    let (a, i) = (c.rod.area, c.rod.second_moment);
    let d = (8.0 * i / a + 2.0 * a / std::f64::consts::PI).sqrt();
    let per_volt = 200.0 * 5.0 * 2.0 / 4.0;
    let bound = 0.5 * (10.0 / 32768.0) / per_volt + 6.0 * 1e-3 / per_volt;
    let mut peak = 0.0f64;
    let mut residuals = Vec::new();
    for (k, s) in &r.states {
        let nodes: Vec<Vec<f64>> = s[6]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_array().unwrap().iter().map(f).collect())
            .collect();
        assert_eq!(nodes.len(), 3, "hil.yaml's rod has two elements");
        let h = nodes[1][0] - nodes[0][0];
        let curv = |p: &[f64], q: &[f64], xi: f64| {
            (12.0 * xi - 6.0) / (h * h) * p[2]
                + (6.0 * xi - 4.0) / h * p[3]
                + (6.0 - 12.0 * xi) / (h * h) * q[2]
                + (6.0 * xi - 2.0) / h * q[3]
        };
        let kappa = 0.5 * (curv(&nodes[0], &nodes[1], 1.0) + curv(&nodes[1], &nodes[2], 0.0));
        let eps = -kappa * d / 2.0;
        let g = r.gauge[k];
        assert!(
            (g[2] - eps).abs() < bound,
            "tick {k}: gauge {} against {eps}",
            g[2]
        );
        assert_eq!(g[1], g[0] * 10.0 / 32768.0, "voltage = count × LSB");
        peak = peak.max(eps.abs());
        residuals.push(g[2] - eps);
    }
    assert!(peak > 5.0 * bound, "the rod was strained: {peak}");
    // The residuals are the noise and the rounding: mean 0 and standard
    // deviation √(σ² + q²/12) in strain, within five standard errors.
    let n = residuals.len() as f64;
    let mean = residuals.iter().sum::<f64>() / n;
    let sd = (residuals.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let want = (1e-3f64 / per_volt).hypot((10.0 / 32768.0) / per_volt / 12f64.sqrt());
    assert!(mean.abs() < 5.0 * want / n.sqrt(), "gauge bias {mean}");
    assert!(
        (sd - want).abs() < 5.0 * want / (2.0 * n).sqrt(),
        "gauge noise {sd} against {want}"
    );

    // The services: the bad requests refused, each naming its field.
    let bad = r.out["bad"].as_array().unwrap();
    for (b, field) in bad.iter().zip(["channel", "value", "duration", "kind"]) {
        assert_eq!(b[0], false, "{b}");
        assert!(
            b[1].as_str().unwrap().contains(field),
            "{field} named in {b}"
        );
    }
    assert_eq!(r.out["calls"]["inject"][0], true, "{}", r.out["calls"]);
    assert_eq!(r.out["calls"]["clear"][0], true, "{}", r.out["calls"]);

    // rig_faults: each start and end, at the step its tick starts at.
    let events: Vec<(u64, String, bool, bool, u64)> = r.out["faults"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e[0].as_u64().unwrap(),
                format!("{} {}", e[1].as_str().unwrap(), e[2].as_str().unwrap()),
                e[5].as_bool().unwrap(),
                e[6].as_bool().unwrap(),
                e[7].as_u64().unwrap(),
            )
        })
        .collect();
    let e = |step, what: &str, started, cleared, origin| {
        (step, what.to_string(), started, cleared, origin)
    };
    assert_eq!(
        events,
        vec![
            e(50_000, "encoder stuck", true, false, 0),
            e(70_000, "encoder stuck", false, false, 0),
            e(80_000, "actuator off", true, false, 0),
            e(90_000, "actuator off", false, false, 0),
            e(110_000, "encoder offset", true, false, 1),
            e(130_000, "encoder offset", false, true, 1),
        ]
    );

    // /diagnostics: WARN naming each fault while active, and its events.
    let diag = r.out["diag"].as_array().unwrap();
    let warned = |name: &str| {
        diag.iter().any(|d| {
            d[1] == 1
                && d[2].as_str().unwrap().contains(name)
                && d[3].as_str().unwrap().contains(name)
        })
    };
    assert!(warned("encoder stuck"), "{diag:?}");
    assert!(warned("actuator off"), "{diag:?}");
    assert!(warned("encoder offset 0.25"), "{diag:?}");
    assert!(
        diag.iter().any(|d| d[4]
            .as_str()
            .unwrap()
            .contains("encoder offset 0.25 (injected) cleared")),
        "{diag:?}"
    );
    assert!(
        r.stderr
            .contains("rig fault encoder stuck (scheduled) started"),
        "{}",
        r.stderr
    );

    // The recording replays bit for bit: states, readings and faults.
    let o = flexcrank(&["replay", bag.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(text.contains("identical"), "{text}");
    // Every tick, the drain's before the reset too, with its joint_states
    // and strain_gauge readings.
    let num = |after: &str| -> u64 {
        let head = text.split(after).next().unwrap();
        head.split_whitespace().last().unwrap().parse().unwrap()
    };
    let states = num(" recorded states");
    assert!(states >= 1500, "{text}");
    assert_eq!(num(" instrument readings"), 2 * states, "{text}");
    assert!(
        text.contains("2 injected faults and clears replayed"),
        "{text}"
    );
}

/// The noisy rig: 2 counts of encoder noise, 2 mV on the gauge.
fn noisy(seed: u64) -> String {
    format!(
        "seed: {seed}
encoder: {{counts_per_rev: 10000, offset: 0.01, noise_counts: 2.0, delay_ticks: 0}}
velocity: ideal
velocity_filter_hz: 0.0
actuator: {{time_constant: 0.0, torque_limit: 0.0, no_load_speed: 0.0, friction_coulomb: 0.0, friction_viscous: 0.0}}
strain_gauge: {{enabled: true, excitation: 5.0, gauge_factor: 2.0, gain: 200.0, bits: 16, range: 10.0, noise: 0.002, drift: 0.0}}
faults: []"
    )
}

/// The encoder's noise over 10⁴ ticks: the residual of each count
/// against the true angle's, c − (φ − φ₀)/Δ = ⌊x + σn⌋ − x, has the
/// standard deviation √(σ² + 1/12) (the count's noise and its rounding,
/// for an angle whose cell fraction is uniform) within five standard
/// errors of a standard deviation, s/√(2n), and mean −½ within five of a
/// mean. Two runs of one seed publish the same readings, bit for bit; a
/// run of another seed does not.
#[test]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
fn noise_is_as_configured_and_a_seed_repeats_it() {
    let delta = TAU / CPR;
    // 0.02 N·m for 5 s, then −0.02: the crank spins up to ~40 rad/s and back.
    let args = |n: &'static str| {
        ["", "0.02", "-0.02", "5000", "-1", "{}", "-1", "[]"]
            .map(|a| if a.is_empty() { n } else { a })
    };
    let a = run(62, &noisy(7), &args("10000"), None);
    let mut res = Vec::new();
    for (k, j) in &a.joints {
        let phi = f(&a.states[k][1]);
        let count = ((j[0] - OFFSET) / delta).round();
        res.push(count - (phi - OFFSET) / delta);
    }
    let n = res.len() as f64;
    assert_eq!(res.len(), 10_000);
    let mean = res.iter().sum::<f64>() / n;
    let sd = (res.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let want = (4.0f64 + 1.0 / 12.0).sqrt();
    assert!(
        (sd - want).abs() < 5.0 * want / (2.0 * n).sqrt(),
        "sd {sd} against {want}"
    );
    assert!((mean + 0.5).abs() < 5.0 * want / n.sqrt(), "mean {mean}");
    let b = run(63, &noisy(7), &args("1000"), None);
    let first = |r: &Run| {
        (
            r.joints
                .range(..=1000)
                .map(|(k, j)| (*k, j.map(f64::to_bits)))
                .collect::<Vec<_>>(),
            r.gauge
                .range(..=1000)
                .map(|(k, g)| (*k, g.map(f64::to_bits)))
                .collect::<Vec<_>>(),
        )
    };
    assert_eq!(first(&a), first(&b), "one seed, one sequence");
    assert_eq!(first(&b).0.len(), 1000);
    let c = run(64, &noisy(8), &args("1000"), None);
    let (cj, cg) = first(&c);
    let (bj, bg) = first(&b);
    assert_ne!(cj, bj, "another seed, another encoder sequence");
    assert_ne!(cg, bg, "another seed, another gauge sequence");
}
