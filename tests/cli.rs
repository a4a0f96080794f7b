//! The command-line interface, run as a user would run it.

mod common;

use std::path::Path;
use std::process::Output;

use common::flexcrank;
use flexcrank::{ModelConfig, Simulator};

fn preset(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
        .display()
        .to_string()
}

/// `flexcrank simulate` of a preset for `duration` seconds into `out`.
fn simulate(name: &str, duration: &str, out: &str, extra: &[&str]) -> Output {
    let cfg = preset(name);
    let mut args = vec![
        "simulate",
        "--config",
        &cfg,
        "--duration",
        duration,
        "--output",
        out,
    ];
    args.extend_from_slice(extra);
    flexcrank(&args)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The run failed with `code` and said `text` on stderr.
fn assert_failed(o: &Output, code: i32, text: &str) {
    assert_eq!(o.status.code(), Some(code), "{}", stderr(o));
    assert!(
        stderr(o).contains(text),
        "expected `{text}` in: {}",
        stderr(o)
    );
}

/// The CSV holds the header of the issue, one row per sample, and exactly
/// the numbers the library computes (round-trip formatting).
#[test]
fn simulate_writes_the_documented_csv() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.csv");
    let o = simulate(
        "paper-max-stiffness.yaml",
        "0.05",
        out.to_str().unwrap(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert_eq!(
        header,
        "t,phi,omega,alpha,psi,slider_x,slider_v,torque,mid_defl,u2,w2,theta2_crank,theta2_rod,u3,w3,theta3,u4,theta4"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 51, "t = 0 and every millisecond to 0.05 s");
    assert!(rows.iter().all(|r| r.len() == 18));
    assert!((rows[50][0] - 0.05).abs() < 1e-15);
    let mut sim = Simulator::new(&ModelConfig::paper_max_stiffness()).unwrap();
    for _ in 0..5000 {
        sim.step(0.0).unwrap();
    }
    let s = sim.state();
    let last = &rows[50];
    assert_eq!(last[1].to_bits(), s.phi.to_bits());
    assert_eq!(last[8].to_bits(), s.mid_defl.to_bits());
    for (a, b) in last[9..].iter().zip(&s.elastic) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
    assert!(!dir.path().join("run.csv.partial").exists());
}

#[test]
fn sample_interval_zero_writes_every_step() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("all.csv");
    let run = |interval: &str| {
        simulate(
            "paper-min-stiffness.yaml",
            "0.001",
            out.to_str().unwrap(),
            &["--sample-interval", interval],
        )
    };
    let o = run("0");
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(&out).unwrap().lines().count(),
        1 + 101
    );
    let o = run("0.000015");
    assert_failed(&o, 2, "not a whole multiple");
}

/// Bad configs exit 2 with one message naming the key and the rule.
#[test]
fn bad_config_is_refused_with_the_key_named() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(preset("paper-max-stiffness.yaml")).unwrap();
    let cases = [
        (base.replace("n_rod: 2 ", "n_rod: 3 "), "mesh.n_rod"),
        (base.replace("length: 0.4 ", "length: 0.09 "), "rod.length"),
        (base.replace("dt: 1.0e-5", "dt: -1.0e-5"), "dt"),
        (
            base.replace(
                "density: 2710.0           # kg/m^3\n    rod",
                "densty: 2710.0\n    rod",
            ),
            "densty",
        ),
        (base.replace("      mass: 0.2", "      # no mass"), "mass"),
        ("flexcrank: [".to_string(), "YAML"),
    ];
    for (i, (text, named)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.yaml"));
        std::fs::write(&path, text).unwrap();
        let o = flexcrank(&[
            "simulate",
            "--config",
            path.to_str().unwrap(),
            "--duration",
            "0.01",
            "--output",
            dir.path().join("x.csv").to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "case {i}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(named), "case {i}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "one message: {e}");
        assert!(!e.contains("panicked"));
    }
    let o = flexcrank(&["modes", "--config", "/nonexistent/x.yaml"]);
    assert_failed(&o, 2, "/nonexistent/x.yaml");
}

#[test]
fn unwritable_output_is_a_clear_error() {
    let o = simulate(
        "paper-max-stiffness.yaml",
        "0.01",
        "/nonexistent-dir/run.csv",
        &[],
    );
    assert_failed(&o, 1, "/nonexistent-dir/run.csv");
}

#[test]
fn modes_json_lists_frequencies() {
    let o = flexcrank(&[
        "modes",
        "--config",
        &preset("paper-max-stiffness.yaml"),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let f: Vec<f64> = v["frequencies_hz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(f.len(), 9);
    assert!(f.windows(2).all(|w| w[0] <= w[1]));
    // Same as the library (to round-off: the binary and the test are
    // compiled separately, and the eigen-solver's sums may be ordered differently).
    let lib = flexcrank::model::ked::KedModel::new(&ModelConfig::paper_max_stiffness())
        .modes(0.0)
        .unwrap();
    for (a, b) in f.iter().zip(&lib) {
        assert!((a - b.frequency_hz).abs() < 1e-12 * b.frequency_hz);
    }
    let o = flexcrank(&[
        "modes",
        "--config",
        &preset("paper-min-stiffness.yaml"),
        "--angle",
        "-1.2",
        "--count",
        "3",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["frequencies_hz"].as_array().unwrap().len(), 3);
    assert_eq!(v["damping_ratios"].as_array().unwrap().len(), 3);
}

#[test]
fn section_json_has_the_three_tubes() {
    let section = |outer_grade: &str, extra: &[&str]| {
        let mut args = vec![
            "section",
            "--outer-diameter",
            "16",
            "--inner-diameter",
            "10",
            "--outer-grade",
            outer_grade,
            "--inner-grade",
            "IT12",
        ];
        args.extend_from_slice(extra);
        flexcrank(&args)
    };
    let o = section("IT11", &["--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in ["nominal", "min_stiffness", "max_stiffness"] {
        for field in [
            "outer_diameter_mm",
            "inner_diameter_mm",
            "wall_mm",
            "area_m2",
            "second_moment_m4",
        ] {
            assert!(v[key][field].is_f64(), "{key}.{field}");
        }
    }
    assert!((v["min_stiffness"]["wall_mm"].as_f64().unwrap() - 2.87).abs() < 1e-12);
    assert!((v["max_stiffness"]["wall_mm"].as_f64().unwrap() - 3.0).abs() < 1e-12);
    assert_failed(&section("IT30", &[]), 2, "IT30");
}

#[test]
fn every_command_explains_itself() {
    for cmd in [
        vec!["--help"],
        vec!["simulate", "--help"],
        vec!["modes", "--help"],
        vec!["section", "--help"],
    ] {
        let o = flexcrank(&cmd);
        assert!(o.status.success());
        assert!(String::from_utf8_lossy(&o.stdout).len() > 200, "{cmd:?}");
    }
}

/// The coupled formulation through the whole offline path: a bag written
/// by `simulate` that stores `formulation: coupled` and replays bit for bit.
#[test]
fn coupled_runs_record_and_replay() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(preset("paper-max-stiffness.yaml")).unwrap();
    let coupled = base.replace("formulation: ked ", "formulation: coupled ");
    assert_ne!(coupled, base);
    let cfg = dir.path().join("coupled.yaml");
    std::fs::write(&cfg, coupled).unwrap();
    let bag = dir.path().join("cbag");
    let o = flexcrank(&[
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "0.05",
        "--output",
        dir.path().join("c.csv").to_str().unwrap(),
        "--bag",
        bag.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stored = flexcrank::bag::BagReader::open(&bag, false)
        .unwrap()
        .config_yaml()
        .unwrap()
        .to_string();
    assert!(stored.contains("formulation: coupled"), "{stored}");
    let o = flexcrank(&["replay", bag.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("identical: 50 recorded states"));
}

/// A rod soft enough to deflect beyond 1 % of its length draws one
/// warning naming the small-strain range; the paper's does not.
#[test]
fn deflection_beyond_the_small_strain_range_is_warned_once() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(preset("paper-max-stiffness.yaml")).unwrap();
    // E of the rod 1000 times lower: ~60 mm of static deflection at speed.
    let soft = base.replacen(
        "youngs_modulus: 0.71e11   # Pa\n      density",
        "youngs_modulus: 0.71e8    # Pa\n      density",
        1,
    );
    assert_ne!(soft, base);
    let cfg = dir.path().join("soft.yaml");
    std::fs::write(&cfg, soft).unwrap();
    let out = dir.path().join("x.csv");
    let o = flexcrank(&[
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "0.5",
        "--output",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert_eq!(e.matches("small-strain range").count(), 1, "{e}");
    let o = simulate(
        "paper-max-stiffness.yaml",
        "0.5",
        out.to_str().unwrap(),
        &[],
    );
    assert!(!stderr(&o).contains("small-strain"), "{}", stderr(&o));
}

/// Each kind of error exits with its documented code: 2 for input the
/// user must change, 1 for a failure while running or a divergence.
#[test]
fn exit_codes_follow_the_kind_of_error() {
    use flexcrank::bag::BagWriter;
    use flexcrank::ros::args::{Names, RosArgs};
    use flexcrank::ros::msgs::{encode, MechanismState};
    use flexcrank::ros::params::{Params, PAPER_MAX_STIFFNESS_YAML};
    use flexcrank::ros::topics::Topic;

    let dir = tempfile::tempdir().unwrap();
    let path = |n: &str| dir.path().join(n).display().to_string();
    // Bad input: a duration that is not a whole number of steps; a bag
    // directory that holds no bag; a file that is not MCAP.
    let o = simulate("paper-max-stiffness.yaml", "0.0000015", &path("x.csv"), &[]);
    assert_failed(&o, 2, "whole multiple");
    assert_failed(
        &flexcrank(&["bag", "recover", &path("nothing")]),
        2,
        "nothing",
    );
    std::fs::create_dir(dir.path().join("junk")).unwrap();
    std::fs::write(dir.path().join("junk/junk_0.mcap"), b"not mcap at all").unwrap();
    assert_failed(
        &flexcrank(&["replay", &path("junk")]),
        2,
        "not an MCAP file",
    );
    assert_failed(
        &flexcrank(&["bag", "recover", &path("junk")]),
        2,
        "not an MCAP file",
    );

    // A solver failure while replaying (a recorded command that is not a
    // number) is a failure while running, whatever input led to it.
    let params = Params::from_yaml(PAPER_MAX_STIFFNESS_YAML, "flexcrank").unwrap();
    let bag = dir.path().join("nan");
    let mut w = BagWriter::create(&bag, false, true, &params.to_yaml()).unwrap();
    let spec = Topic::MechanismState.spec();
    let names = Names::new("flexcrank", &RosArgs::default());
    let t = w
        .add_topic(spec.bag_topic(&spec.resolve(&names), 10))
        .unwrap();
    let state = MechanismState {
        step: 100,
        torque_command: f64::NAN,
        dof_names: vec!["u2".into()],
        ..MechanismState::default()
    };
    w.write(t, 1, 1, &encode(&state).unwrap()).unwrap();
    w.finish().unwrap();
    assert_failed(
        &flexcrank(&["replay", bag.to_str().unwrap()]),
        1,
        "not a finite number",
    );

    // A replay that runs and differs: 1, with the first difference named.
    let good = dir.path().join("good");
    let o = simulate(
        "paper-max-stiffness.yaml",
        "0.01",
        &path("good.csv"),
        &["--bag", good.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = flexcrank(&[
        "replay",
        good.to_str().unwrap(),
        "--config",
        &preset("paper-min-stiffness.yaml"),
    ]);
    assert_failed(&o, 1, "diverged at t = 0.001 s");
    let o = flexcrank(&["replay", good.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    // A bag cut short: refused by replay (bad input), rescued by recover.
    let cut = dir.path().join("cut");
    std::fs::create_dir(&cut).unwrap();
    let whole = std::fs::read(good.join("good_0.mcap")).unwrap();
    std::fs::write(cut.join("cut_0.mcap"), &whole[..whole.len() * 2 / 3]).unwrap();
    assert_failed(&flexcrank(&["replay", cut.to_str().unwrap()]), 2, "damaged");
    let o = flexcrank(&["bag", "recover", cut.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// The suite's build computes what the shipped binary computes, bit for
/// bit. tests/run builds the suite in the `ci` profile (the release code
/// without link-time optimisation); the CSVs of tests/data/release-*.csv
/// were written by the release binary (`cargo build --release`, LTO,
/// codegen-units 1) of 8b68537 with `simulate --duration 0.2
/// --sample-interval 0.005`, on the paper's KED preset and the refined
/// coupled mechanism. rustc neither reassociates nor contracts
/// floating-point operations, whatever it inlines, so every number must
/// be the same; a change that moves the results on purpose writes these
/// files anew with the release binary.
#[test]
fn the_test_build_computes_the_release_binarys_numbers() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let dir = tempfile::tempdir().unwrap();
    for (config, want) in [
        (preset("paper-max-stiffness.yaml"), "release-ked-paper.csv"),
        (
            data.join("coupled-refined.yaml").display().to_string(),
            "release-coupled-refined.csv",
        ),
    ] {
        let out = dir.path().join(want);
        let out_s = out.display().to_string();
        let o = flexcrank(&[
            "simulate",
            "--config",
            &config,
            "--duration",
            "0.2",
            "--sample-interval",
            "0.005",
            "--output",
            &out_s,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let got = std::fs::read(&out).unwrap();
        let want_bytes = std::fs::read(data.join(want)).unwrap();
        assert_eq!(got.len(), want_bytes.len(), "{want}: length");
        if let Some(line) = (0..got.len()).find(|&i| got[i] != want_bytes[i]) {
            let row = got[..line].iter().filter(|&&b| b == b'\n').count();
            panic!("{want}: the first difference is in row {row}");
        }
    }
}
