//! What RViz sees, checked with real ROS 2 peers (rclpy, the tf2_msgs and
//! visualization_msgs types, urdf-parser-py and yourdfpy): the URDF on
//! /robot_description to a late joiner, /tf against joint_states, the
//! deformed-shape markers against mechanism_state (tests/peers/viz.py).

mod common;

use std::time::Duration;

use common::*;
use serde_json::Value;

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn v3(v: &Value) -> [f64; 3] {
    [f(&v[0]), f(&v[1]), f(&v[2])]
}

/// The crank tip's elastic displacement |δ_A| and the rod's axial
/// stretch at B, from a state's node list ([link, number, s, axial,
/// transverse] each): in the coupled model the rod starts at the deflected
/// tip A + δ_A and its chord is l + p_B long, while the URDF's rod_link
/// sits at the rigid pin and is l long, so the URDF's far end misses B by
/// at most |δ_A| + |p_B|.
fn coupling_gap(nodes: &Value) -> f64 {
    let n = nodes.as_array().unwrap();
    let tip = n.iter().rfind(|x| x[0] == "crank").unwrap();
    let b = n.iter().rfind(|x| x[0] == "rod").unwrap();
    f(&tip[3]).hypot(f(&tip[4])) + f(&b[3]).abs()
}

/// Planar transform (x, y, yaw) of a TransformStamped as the peer printed it.
fn planar(t: &Value) -> (f64, f64, f64) {
    let q = &t["q"];
    assert_eq!((f(&q[0]), f(&q[1])), (0.0, 0.0), "a rotation about z: {t}");
    (f(&t["t"][0]), f(&t["t"][1]), 2.0 * f(&q[2]).atan2(f(&q[3])))
}

fn then(a: (f64, f64, f64), p: [f64; 2]) -> [f64; 2] {
    let (s, c) = a.2.sin_cos();
    [a.0 + c * p[0] - s * p[1], a.1 + s * p[0] + c * p[1]]
}

fn wrap(d: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    d - tau * (d / tau).round()
}

/// Runs the node on `config` (None: the embedded default, coupled) and
/// the viz peer; checks everything the issue names. `ked`: the far end of
/// the URDF's rod must hit the slider within 1e-9 m (rigid kinematics,
/// round-off only); otherwise within [`coupling_gap`] + 1e-12 m.
fn check_viz(domain: u16, config: Option<&str>, ked: bool) {
    let _slot = realtime_slot();
    let cfg = config.map(|c| repo().join(c));
    let mut args = vec![];
    if let Some(c) = &cfg {
        args.extend(["node", "--config", c.to_str().unwrap()]);
    }
    let mut node = start_node(domain, &args);
    let out = run_peer(domain, "viz.py", &["2.0"], Duration::from_secs(90));
    let (code, _) = node.stop(libc::SIGINT, STOP_LIMIT);
    let err = node.stderr();
    assert_eq!(code, Some(0), "stderr:\n{err}");
    assert!(out["clock_reached"].as_bool().unwrap(), "{out}");
    assert!(f(&out["clock_at_subscribe"]) > 2.0);
    assert!(
        out["got_urdf"].as_bool().unwrap(),
        "late joiner got no URDF: {out}"
    );
    assert_eq!(out["urdf_count"], 1);
    assert!(out["got_all"].as_bool().unwrap(), "{out}");

    let params = match &cfg {
        Some(c) => flexcrank::ros::params::Params::from_yaml(
            &std::fs::read_to_string(c).unwrap(),
            "flexcrank",
        )
        .unwrap(),
        None => flexcrank::ros::params::Params::embedded_default(),
    };
    let m = &params.model;
    let (r, l, e) = (m.crank.length, m.rod.length, m.slider.offset);
    let scale = params.node.deflection_scale;

    // The tree, as urdf-parser-py reads it.
    assert_eq!(
        out["links"],
        serde_json::json!(["base_link", "crank_link", "rod_link", "slider_link"])
    );
    assert_eq!(out["root"], "base_link");
    let j = &out["joints"];
    for (name, ty, parent, child, axis, xyz) in [
        (
            "crank_joint",
            "continuous",
            "base_link",
            "crank_link",
            [0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0],
        ),
        (
            "rod_joint",
            "continuous",
            "crank_link",
            "rod_link",
            [0.0, 0.0, 1.0],
            [r, 0.0, 0.0],
        ),
        (
            "slider_joint",
            "prismatic",
            "base_link",
            "slider_link",
            [1.0, 0.0, 0.0],
            [0.0, e, 0.0],
        ),
    ] {
        let jj = &j[name];
        assert_eq!(jj["type"], ty, "{name}");
        assert_eq!(
            (jj["parent"].as_str(), jj["child"].as_str()),
            (Some(parent), Some(child))
        );
        assert_eq!(v3(&jj["axis"]), axis, "{name}");
        assert_eq!(v3(&jj["xyz"]), xyz, "{name}");
    }

    // How far the rod's far end may sit from B: round-off in the one-way
    // model; in the coupled one, the crank tip's deflection (the rod starts
    // there, off rod_link's origin at the rigid pin).
    let reach = |s: &Value| {
        if ked {
            1e-9
        } else {
            coupling_gap(&s["nodes"]) + 1e-12
        }
    };
    // yourdfpy's forward kinematics at the published joint values.
    let fk = out["fk"].as_array().unwrap();
    assert!(fk.len() >= 20, "{} states", fk.len());
    let mut worst = 0.0f64;
    for s in fk {
        let (o, x) = (v3(&s["rod_origin"]), v3(&s["rod_x_axis"]));
        let far = [o[0] + l * x[0], o[1] + l * x[1], o[2] + l * x[2]];
        let miss = (far[0] - f(&s["slider"])).hypot(far[1] - e).hypot(far[2]);
        let bound = reach(s);
        assert!(
            miss <= bound,
            "rod end misses B by {miss:e} m (bound {bound:e}): {s}"
        );
        worst = worst.max(miss / bound);
        let so = v3(&s["slider_origin"]);
        assert!((so[0] - f(&s["slider"])).abs() < 1e-15 && (so[1] - e).abs() < 1e-15);
    }
    eprintln!("URDF forward kinematics: largest miss/bound {worst:.3}");

    // /tf against joint_states of the same stamp: the transforms are the
    // joint values (quaternions of half angles: a few ulp of libm).
    let pairs = out["tf_js"].as_array().unwrap();
    assert!(pairs.len() >= 50, "{} same-stamp pairs", pairs.len());
    for p in pairs {
        let t = p["tf"].as_array().unwrap();
        let pos: Vec<f64> = p["position"].as_array().unwrap().iter().map(f).collect();
        let names: Vec<(&str, &str)> = t
            .iter()
            .map(|x| (x["parent"].as_str().unwrap(), x["child"].as_str().unwrap()))
            .collect();
        assert_eq!(
            names,
            [
                ("base_link", "crank_link"),
                ("crank_link", "rod_link"),
                ("base_link", "slider_link")
            ]
        );
        let (c, rd, sl) = (planar(&t[0]), planar(&t[1]), planar(&t[2]));
        assert_eq!((c.0, c.1), (0.0, 0.0));
        assert!(wrap(c.2 - pos[0]).abs() < 1e-14, "{p}");
        assert_eq!((rd.0, rd.1), (r, 0.0));
        assert!(wrap(rd.2 - pos[1]).abs() < 1e-14, "{p}");
        assert_eq!((sl.0, sl.1, sl.2), (pos[2], e, 0.0));
    }

    // The markers: the rod strip ends on the joints, its midpoint is
    // scale · mid_defl off the chord (the midspan is a node of the strip,
    // so only round-off separates them), and it is coloured point by point.
    for s in out["markers"].as_array().unwrap() {
        let mk = s["markers"].as_array().unwrap();
        let rod = mk.iter().find(|m| m["ns"] == "rod").unwrap();
        assert_eq!(rod["frame"], "rod_link");
        assert_eq!(rod["type"], 4, "LINE_STRIP");
        assert_eq!(rod["frame_locked"], true);
        let pts: Vec<[f64; 3]> = rod["points"].as_array().unwrap().iter().map(v3).collect();
        assert_eq!(pts.len(), m.n_rod() * 8 + 1);
        assert_eq!(rod["colors"], pts.len());
        let (a, b) = (pts[0], pts[pts.len() - 1]);
        assert!(a[0].abs() < 1e-15 && a[1].abs() < 1e-15, "{a:?}");
        assert!((b[0] - l).abs() < 1e-15 && b[1].abs() < 1e-15, "{b:?}");
        let tf = s["tf"].as_array().unwrap();
        let (c, rd) = (planar(&tf[0]), planar(&tf[1]));
        let pin = then(c, [rd.0, rd.1]);
        let rod_frame = (pin[0], pin[1], c.2 + rd.2);
        let end = then(rod_frame, [b[0], b[1]]);
        let miss = (end[0] - f(&s["slider"])).hypot(end[1] - e);
        let bound = reach(s);
        assert!(
            miss <= bound,
            "strip end misses B by {miss:e} (bound {bound:e})"
        );
        let mid = pts[(pts.len() - 1) / 2];
        let md = f(&s["mid_defl"]);
        assert!(md.abs() > 1e-8, "a deflected rod: {md}");
        assert!(
            (mid[1] / scale - md).abs() <= 1e-12 * md.abs(),
            "midpoint {} / {scale} vs mid_defl {md}",
            mid[1]
        );
        let crank = mk.iter().find(|m| m["ns"] == "crank").unwrap();
        assert_eq!(crank["frame"], "crank_link");
        let label = mk.iter().find(|m| m["ns"] == "label").unwrap();
        assert!(
            label["text"]
                .as_str()
                .unwrap()
                .contains(&format!("x{scale}")),
            "{label}"
        );
    }
}

#[test]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
fn rviz_topics_of_the_coupled_default() {
    check_viz(61, None, false);
}

#[test]
#[ignore = "starts DDS participants: run through tests/run (a loopback-only network namespace)"]
fn rviz_topics_of_the_ked_paper_mechanism() {
    check_viz(62, Some("config/paper-max-stiffness.yaml"), true);
}
