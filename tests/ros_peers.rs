//! The node against real ROS 2: rclpy from the ros-jazzy wheels, Fast DDS,
//! and the flexcrank_msgs type built from msg/ with the rosidl wheels.

mod common;

use std::time::Duration;

use common::*;

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Topics, types, stamps, /clock, diagnostics, services and parameters,
/// seen by rclpy; the custom message decoded with the generated type.
#[test]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
fn rclpy_sees_topics_services_and_parameters() {
    let _slot = realtime_slot();
    let mut node = start_node(31, &[]);
    let out = run_peer(31, "observe.py", &["0.25"], Duration::from_secs(40));
    let (code, _) = node.stop(libc::SIGINT, STOP_LIMIT);
    let err = node.stderr();
    assert_eq!(code, Some(0), "exit code; stderr:\n{err}");
    assert!(
        !err.contains("ERROR") && !err.contains("panicked"),
        "stderr:\n{err}"
    );
    assert!(out["discovered"].as_bool().unwrap(), "{out}");

    // joint_states: the three joints, as documented.
    assert_eq!(
        out["js_names"],
        serde_json::json!(["crank_joint", "rod_joint", "slider_joint"])
    );
    assert!(out["js_monotonic"].as_bool().unwrap(), "stamps increase");
    let m = &out["ms_same_stamp"];
    assert!(
        m.is_object(),
        "a mechanism_state with the joint_states stamp: {out}"
    );
    let (pos, vel, eff) = (&out["js_position"], &out["js_velocity"], &out["js_effort"]);
    assert_eq!(f(&pos[0]), f(&m["crank_angle"]));
    assert_eq!(f(&pos[1]), f(&m["rod_angle"]) - f(&m["crank_angle"]));
    assert_eq!(f(&pos[2]), f(&m["slider_position"]));
    assert_eq!(f(&vel[0]), f(&m["crank_speed"]));
    assert_eq!(
        f(&vel[1]),
        f(&m["rod_angular_velocity"]) - f(&m["crank_speed"])
    );
    assert_eq!(f(&vel[2]), f(&m["slider_velocity"]));
    assert_eq!(f(&eff[0]), f(&m["torque"]));

    // The command arrived and is applied on top of the law (default config).
    let ms = &out["ms"];
    assert_eq!(f(&ms["torque_command"]), 0.25);
    let law = 0.1 + 0.1 * f(&ms["crank_angle"]).sin();
    assert!((f(&ms["torque"]) - (law + 0.25)).abs() < 1e-12, "{ms}");
    assert_eq!(ms["torque_source"], 2);
    assert_eq!(ms["dof_names"].as_array().unwrap().len(), 9);
    assert_eq!(ms["nodes"].as_array().unwrap().len(), 5);
    assert_eq!(ms["nodes"][3][0], "rod");
    assert_eq!(ms["nodes"][3][1], 3, "node 3 is the rod midspan");
    assert_eq!(ms["solver_status"], 0);
    // Internal consistency of the decoded message: mid_defl is node 3's
    // transverse deflection relative to the chord of nodes 2 (rod) and 4.
    let n = ms["nodes"].as_array().unwrap();
    let chord = 0.5 * (f(&n[2][7]) + f(&n[4][7]));
    assert!((f(&ms["mid_defl"]) - (f(&n[3][7]) - chord)).abs() < 1e-18);
    // The default is the coupled model: its first coordinate is the crank
    // tip's axial deflection in the crank frame, node 2's `axial`.
    assert_eq!(ms["dof_names"][0], "p2_crank");
    assert_eq!(f(&ms["dof_values"][0]), f(&n[1][6]));

    // /clock: simulation time, advancing, consistent with the stamps.
    let c = out["clock_first_last"].as_array().unwrap();
    assert!(f(&c[1]) > f(&c[0]));

    // A use_sim_time node's clock is the simulation time (within the
    // 0.1 s the peer spun its other node in between: 100 ticks).
    let st = out["sim_time_clock"].as_array().unwrap();
    assert!(
        f(&st[0]) > 0.0 && (f(&st[0]) - f(&st[1])).abs() < 0.25,
        "{st:?}"
    );

    // /diagnostics at 1 Hz with the documented keys.
    let d = &out["diag"];
    assert_eq!(d["level"], 0, "{d}");
    for key in [
        "tick_rate_hz",
        "real_time_factor",
        "tick_lateness_p50_us",
        "tick_lateness_p99_us",
        "tick_lateness_max_us",
        "overruns",
        "commands_received",
        "commands_rejected",
        "commands_saturated",
        "watchdog",
    ] {
        assert!(d["values"][key].is_string(), "diagnostics lack {key}: {d}");
    }
    let rtf: f64 = d["values"]["real_time_factor"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!((rtf - 1.0).abs() < 0.05, "real-time factor {rtf}");
    let received: u64 = d["values"]["commands_received"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!(received > 100, "{d}");

    // Parameters as `ros2 param get` reads them (type 3 double, 2 integer, 4 string).
    let p = &out["params"];
    assert_eq!(p[0][0], 3);
    assert_eq!(f(&p[0][1]), 1e-4, "dt");
    assert_eq!(p[1][0], 2);
    assert_eq!(p[1][2], 2);
    assert_eq!(p[2][3], "law_plus_command");
    assert_eq!(f(&p[3][1]), 1000.0);
    let names = out["param_names"].as_array().unwrap();
    assert!(
        names.iter().any(|n| n == "crank.second_moment"),
        "{names:?}"
    );

    // ~/pause stops the clock, resuming moves it; ~/reset goes back to the start.
    assert_eq!(out["pause"][0], true);
    assert!(!out["paused_clock_advanced"].as_bool().unwrap());
    assert_eq!(out["resume"][0], true);
    assert!(out["resumed_clock_advanced"].as_bool().unwrap());
    assert_eq!(out["reset"][0], true);
    // In steps of the embedded default's: over 1 s of simulated time
    // before, under 0.5 s after.
    let per_second = 1000 * default_steps_per_tick();
    assert!(out["step_before_reset"].as_u64().unwrap() > per_second);
    assert!(
        out["step_after_reset"].as_u64().unwrap() < per_second / 2,
        "{out}"
    );
}

/// The HIL use: a PI speed controller in rclpy closes the loop through
/// DDS (config/hil.yaml: torque from commands only, through hil.yaml's
/// rig), in lockstep so that the run is the same on every machine
/// (tests/peers/pi_speed.py). The controller reads the encoder's speed,
/// a count difference over the 1-ms tick (Δ/T = 2π/10 000 per ms = 0.63
/// rad/s a count, 12.6 % of 5 rad/s), filtered at 200 Hz, one tick late,
/// and drives the crank through the motor's lag and friction. Over the
/// last 2 s of 7 s of simulated time the crank's true speed
/// (mechanism_state) must hold:
/// - its mean within 1 % of 5 rad/s: the counts are exact position, so
///   the integrator holds the mean angle rate; what is left is the
///   integrator's change over the window, (Δu + K_p Δe)/(K_i W) ≤
///   (0.25 + 0.35·1.3)/(10·2) = 0.035 rad/s;
/// - every value within ±Δ/T of 5 rad/s: the controller cannot tell
///   speeds apart finer than one count per tick, and its loop passes that
///   ambiguity to the true speed below its bandwidth, attenuated.
///
/// The measured speed, too, stays within two counts per tick.
///
/// The midspan deflection the controller sees is checked against beam
/// theory. The rod's rigid-body transverse acceleration is linear along
/// it, from a_A·n at A to a_B·n at B (a_B·n = a_A·n + l ψ̈, with ψ̈ from
/// the slider staying on its guide), so its quasi-static midspan
/// deflection relative to the chord is the simply supported beam's under
/// a linear load: w = −5 ρA l⁴ (a_A·n + a_B·n) / (768 EI). On top of it
/// rings the first mode (238 Hz, ζ = 6.7e-4), which the controller's
/// torque steps keep exciting. Two boxcar averages over 5 and 6 periods
/// of that mode take it out of both the published deflection and the
/// prediction; what they leave varies at the crank's 0.8 Hz and its
/// harmonics, well below the mode, where the response is quasi-static to
/// 1e-4. The bound of 5 % of the quasi-static peak and 1 % of the
/// ringing's leaves room for the ringing's residue after the averages
/// (measured: 0.5 % of the ringing, which the rig's count velocity makes
/// 13 times the quasi-static deflection).
#[test]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
fn pi_controller_holds_the_speed_through_dds() {
    pi_loop(32, "torque_command");
}

/// The same loop as ros2_control runs it through
/// topic_based_ros2_control's TopicBasedSystem: the peer publishes on
/// joint_commands exactly as TopicBasedSystem does (reliable, keep-last 1,
/// every joint named, one effort: crank_joint's) and reads joint_states
/// with its SensorDataQoS (best effort, which our reliable writer
/// matches). Three malformed commands before the loop (no crank_joint,
/// two efforts for three names, a NaN) must each be refused, counted in
/// /diagnostics and logged, and change nothing.
#[test]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
fn ros2_control_topic_based_system_drives_the_crank() {
    let (out, err) = pi_loop(33, "joint_commands");
    let seen = out["refused_seen"].as_array().unwrap();
    assert_eq!(seen.last().and_then(|v| v.as_u64()), Some(3), "{out}");
    assert_eq!(out["last_diag"]["joint_commands_refused"], "3", "{out}");
    let received: u64 = out["last_diag"]["joint_commands_received"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    // Every answer of the loop and the three refused messages, at least
    // (plus whichever start-up kicks got through), counted by a report
    // the peer waited for.
    let answers = out["messages"].as_u64().unwrap();
    assert!(answers > 5000, "the loop ran: {answers} answers");
    assert!(
        received >= answers + 3,
        "joint_commands received {received}, the peer sent {answers} answers and 3 refused"
    );
    assert!(
        err.contains("refused a joint_commands message"),
        "the refusal is logged:\n{err}"
    );
}

/// The PI loop of tests/peers/pi_speed.py through `topic`; returns the
/// peer's report and the node's stderr.
fn pi_loop(domain: u16, topic: &str) -> (serde_json::Value, String) {
    let _slot = realtime_slot();
    let cfg = repo().join("config/hil.yaml");
    let mut node = start_node(
        domain,
        &[
            "node",
            "--config",
            cfg.to_str().unwrap(),
            "--ros-args",
            "-p",
            "node.lockstep:=true",
        ],
    );
    let out = run_peer(
        domain,
        "pi_speed.py",
        &["5.0", "7.0", topic],
        Duration::from_secs(180),
    );
    let (code, _) = node.stop(libc::SIGINT, STOP_LIMIT);
    let err = node.stderr();
    assert_eq!(code, Some(0), "{err}");
    assert!(out["completed"].as_bool().unwrap(), "{out}");
    let (lo, hi) = (f(&out["last_speeds_min"]), f(&out["last_speeds_max"]));
    assert!(
        out["last_count"].as_u64().unwrap() > 500,
        "the loop ran: {}",
        out["last_count"]
    );
    let quantum = std::f64::consts::TAU / 10_000.0 / 1e-3;
    assert!(
        lo > 5.0 - 2.0 * quantum && hi < 5.0 + 2.0 * quantum,
        "measured speed band {lo} .. {hi} rad/s"
    );
    let t_last = out["states"]
        .as_array()
        .unwrap()
        .last()
        .map(|s| f(&s[0]))
        .unwrap();
    let true_speeds: Vec<f64> = out["states"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| f(&s[0]) > t_last - 2.0)
        .map(|s| f(&s[3]))
        .collect();
    let mean = true_speeds.iter().sum::<f64>() / true_speeds.len() as f64;
    let (tlo, thi) = true_speeds
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &w| (a.min(w), b.max(w)));
    eprintln!(
        "PI loop through the rig: true speed mean {mean:.4}, band {tlo:.3} .. {thi:.3} rad/s"
    );
    assert!((mean - 5.0).abs() < 0.05, "true speed mean {mean} rad/s");
    assert!(
        tlo > 5.0 - quantum && thi < 5.0 + quantum,
        "true speed band {tlo} .. {thi} rad/s"
    );
    assert!(out["defl_finite"].as_bool().unwrap());

    let c = flexcrank::ros::params::Params::from_yaml(
        &std::fs::read_to_string(&cfg).unwrap(),
        "flexcrank",
    )
    .unwrap()
    .model;
    let (r, l) = (c.crank.length, c.rod.length);
    let gain = -5.0 * c.rod.density * c.rod.area * l.powi(4)
        / (768.0 * c.rod.youngs_modulus * c.rod.second_moment);
    let mut t = Vec::new();
    let mut measured = Vec::new();
    let mut predicted = Vec::new();
    for s in out["states"].as_array().unwrap() {
        let v: Vec<f64> = s.as_array().unwrap().iter().map(f).collect();
        let (phi, dphi, ddphi, psi, dpsi) = (v[2], v[3], v[4], v[5], v[6]);
        let a_a = [
            -r * ddphi * phi.sin() - r * dphi * dphi * phi.cos(),
            r * ddphi * phi.cos() - r * dphi * dphi * phi.sin(),
        ];
        let n = [-psi.sin(), psi.cos()];
        let ddpsi = (l * dpsi * dpsi * psi.sin() - a_a[1]) / (l * psi.cos());
        let an_a = a_a[0] * n[0] + a_a[1] * n[1];
        let an_b = an_a + l * ddpsi;
        t.push(v[0]);
        measured.push(v[1]);
        predicted.push(gain * (an_a + an_b));
    }
    assert!(t.len() > 2000, "{} states in the last 2.5 s", t.len());
    let f1 = 237.8;
    let smooth = |x: &[f64]| boxcar(&t, &boxcar(&t, x, 5.0 / f1), 6.0 / f1);
    let (m, p) = (smooth(&measured), smooth(&predicted));
    let t_from = t[t.len() - 1] - 2.0;
    let (mut err, mut scale, mut raw) = (0.0f64, 0.0f64, 0.0f64);
    for i in (0..t.len()).filter(|&i| t[i] >= t_from) {
        err = err.max((m[i] - p[i]).abs());
        scale = scale.max(p[i].abs());
        raw = raw.max(measured[i].abs());
    }
    eprintln!(
        "PI loop: speed {lo:.3} .. {hi:.3} rad/s; peak |mid_defl| {raw:.3e} m; smoothed: quasi-static peak {scale:.3e} m, \
         largest difference {err:.3e} m"
    );
    assert!(scale > 1e-7, "the centripetal load alone gives ~0.7 µm");
    // 5 % of the quasi-static peak, and 1 % of the ringing's: the boxcars
    // null the mode at 237.8 Hz, but its frequency moves a little with
    // the crank angle, which leaves ~0.5 % of it (the rig's count-velocity
    // torque steps ring the rod ~13 times the quasi-static deflection).
    assert!(
        err < 0.05 * scale + 0.01 * raw,
        "smoothed midspan deflection differs from beam theory by {err:.3e} m (peak {scale:.3e} m, ringing {raw:.3e} m)"
    );
    (out, node.stderr())
}

/// Mean of `x` over the trailing window `[t_i - w, t_i]` at each sample
/// (samples may be missing: the subscriber is not guaranteed every one).
fn boxcar(t: &[f64], x: &[f64], w: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(x.len());
    let (mut start, mut sum) = (0, 0.0);
    for i in 0..x.len() {
        sum += x[i];
        while t[i] - t[start] > w {
            sum -= x[start];
            start += 1;
        }
        out.push(sum / (i + 1 - start) as f64);
    }
    out
}
