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
fn rclpy_sees_topics_services_and_parameters() {
    let mut node = start_node(31, &[]);
    let out = run_peer(31, "observe.py", &["0.25"], Duration::from_secs(40));
    let (code, took) = node.stop(libc::SIGINT, Duration::from_secs(3));
    let err = node.stderr();
    assert_eq!(code, Some(0), "exit code; stderr:\n{err}");
    assert!(took < Duration::from_secs(1), "stopped in {took:?}");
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
    // dof_values in eq. 12 order: u2 equals node 2's u.
    assert_eq!(f(&ms["dof_values"][0]), f(&n[1][3]));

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
    assert_eq!(f(&p[0][1]), 1e-5);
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
    assert!(out["step_before_reset"].as_u64().unwrap() > 100_000);
    assert!(out["step_after_reset"].as_u64().unwrap() < 50_000, "{out}");
}

/// The HIL use: a PI speed controller in rclpy closes the loop through DDS
/// in real time (config/hil.yaml: torque from commands only). The crank
/// must settle within 2 % of 5 rad/s (checked over the last 2 s of a 7 s
/// run), and the midspan deflection must stay finite and of the size beam
/// theory gives at that speed: the rod's transverse inertial load is about
/// ρA·rφ̇² at A falling to ~0 at B, whose quasi-static midspan deflection is
/// 5 q₀ l⁴ / (768 EI) = 0.72 µm at 5 rad/s; the start-up ringing of the
/// first mode (ζ = 6.7e-4) adds to it, so the bound is a factor 0.2 to 10.
#[test]
fn pi_controller_holds_the_speed_through_dds() {
    let cfg = repo().join("config/hil.yaml");
    let mut node = start_node(32, &["node", "--config", cfg.to_str().unwrap()]);
    let out = run_peer(32, "pi_speed.py", &["5.0", "7.0"], Duration::from_secs(40));
    let (code, _) = node.stop(libc::SIGINT, Duration::from_secs(3));
    assert_eq!(code, Some(0), "{}", node.stderr());
    eprintln!("PI loop: {out}");
    let (lo, hi) = (f(&out["last_speeds_min"]), f(&out["last_speeds_max"]));
    assert!(
        out["last_count"].as_u64().unwrap() > 500,
        "the loop ran: {out}"
    );
    assert!(
        lo > 5.0 * 0.98 && hi < 5.0 * 1.02,
        "speed band {lo} .. {hi} rad/s"
    );
    assert!(out["defl_finite"].as_bool().unwrap());
    let c =
        flexcrank::Config::from_yaml(&std::fs::read_to_string(&cfg).unwrap(), "flexcrank").unwrap();
    let q0 = c.rod.density * c.rod.area * c.crank.length * 25.0;
    let estimate =
        5.0 * q0 * c.rod.length.powi(4) / (768.0 * c.rod.youngs_modulus * c.rod.second_moment);
    let peak = f(&out["defl_max_abs"]);
    assert!(
        peak > 0.2 * estimate && peak < 10.0 * estimate,
        "peak {peak} m vs estimate {estimate} m"
    );
}
