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

/// The step size guard: a dt that resolves the first mode with fewer than
/// 20 steps per period is warned about, with the mode's frequency (that
/// `modes` prints for the same config) and the steps per period it gives
/// (1 / (f₁·dt)); the paper's 1e-5 s is not.
#[test]
fn simulate_warns_of_a_step_that_under_resolves_the_first_mode() {
    let dir = tempfile::tempdir().unwrap();
    let paper = preset("paper-max-stiffness.yaml");
    let text = std::fs::read_to_string(&paper).unwrap();
    assert!(text.contains("dt: 1.0e-5"));
    let cfg = dir.path().join("coarse.yaml");
    std::fs::write(&cfg, text.replacen("dt: 1.0e-5", "dt: 5.0e-4", 1)).unwrap();
    let modes = flexcrank(&["modes", "--config", cfg.to_str().unwrap(), "--count", "1"]);
    assert!(modes.status.success(), "{}", stderr(&modes));
    let f1 = common::first_mode_hz(&modes.stdout);
    let out = dir.path().join("coarse.csv");
    let o = flexcrank(&[
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "0.01",
        "--output",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let steps = 1.0 / (f1 * 5e-4);
    for want in [
        format!("{f1:.2} Hz"),
        format!("{steps:.1} steps per period, fewer than 20"),
    ] {
        assert!(err.contains(&want), "wanted {want:?} in: {err}");
    }
    let fine = dir.path().join("fine.csv");
    let o = flexcrank(&[
        "simulate",
        "--config",
        &paper,
        "--duration",
        "0.01",
        "--output",
        fine.to_str().unwrap(),
    ]);
    assert!(
        o.status.success() && !stderr(&o).contains("steps per period"),
        "{}",
        stderr(&o)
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

/// `--columns` writes the named columns in the order named, each cell the
/// same text as in the full CSV of the same run; a name the config has
/// not, or one named twice, is refused (exit 2) before any file appears.
#[test]
fn columns_picks_the_named_columns_of_the_full_csv() {
    let dir = tempfile::tempdir().unwrap();
    let (full, some) = (dir.path().join("full.csv"), dir.path().join("some.csv"));
    let run = |out: &Path, extra: &[&str]| {
        simulate(
            "paper-max-stiffness.yaml",
            "0.01",
            out.to_str().unwrap(),
            extra,
        )
    };
    let o = run(&full, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&some, &["--columns", "mid_defl,t,w3,phi"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = |p: &Path| -> Vec<Vec<String>> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect()
    };
    let (full, some) = (table(&full), table(&some));
    assert_eq!(some[0], ["mid_defl", "t", "w3", "phi"]);
    assert_eq!(some.len(), full.len(), "a row for each of the full CSV's");
    let at: Vec<usize> = some[0]
        .iter()
        .map(|n| full[0].iter().position(|h| h == n).unwrap())
        .collect();
    for (a, b) in some.iter().zip(&full).skip(1) {
        let want: Vec<&String> = at.iter().map(|&i| &b[i]).collect();
        assert_eq!(a.iter().collect::<Vec<_>>(), want);
    }
    let bad = dir.path().join("bad.csv");
    let o = run(&bad, &["--columns", "t,theta9"]);
    assert_failed(&o, 2, "no column \"theta9\"");
    assert!(stderr(&o).contains("mid_defl, u2, w2"), "{}", stderr(&o));
    let o = run(&bad, &["--columns", "t,phi,t"]);
    assert_failed(&o, 2, "\"t\" is named twice");
    assert!(!bad.exists() && !dir.path().join("bad.csv.partial").exists());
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
        .add_topic(spec.bag_topic(&spec.resolve(&names), &spec.qos(10)))
        .unwrap();
    let state = MechanismState {
        step: 100,
        // Step 100's time (replay refuses a stamp that is not its step's).
        header: flexcrank::ros::msgs::Header {
            stamp: flexcrank::ros::msgs::Time::from_seconds(100.0 * params.model.dt),
            frame_id: String::new(),
        },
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
/// codegen-units 1) with `simulate --duration 0.2
/// --sample-interval 0.005`, on the paper's KED preset and the refined
/// coupled mechanism (the KED file at 8b68537, the coupled one anew with
/// the membrane strain's quartic term). rustc neither reassociates nor contracts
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

/// config/hil.yaml with the law torque M_t = `mt0` (constant) in place of
/// the commands, written into `dir`, and `extra` text replacements.
fn hil_under_law(dir: &Path, mt0: f64, extra: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(preset("hil.yaml")).unwrap();
    let mut edits = vec![
        ("source: command".to_string(), "source: law".to_string()),
        ("mt0: 0.1".to_string(), format!("mt0: {mt0}")),
        ("mt1: 0.1".to_string(), "mt1: 0.0".to_string()),
    ];
    edits.extend(extra.iter().map(|(a, b)| (a.to_string(), b.to_string())));
    for (from, to) in edits {
        assert!(text.contains(&from), "hil.yaml has `{from}`");
        text = text.replacen(&from, &to, 1);
    }
    let path = dir.join("hil-law.yaml");
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// `simulate` of `cfg` over 2 s into `out`.
fn simulate_2s(cfg: &str, out: &str) -> Output {
    flexcrank(&[
        "simulate",
        "--config",
        cfg,
        "--duration",
        "2",
        "--output",
        out,
    ])
}

/// The number that follows `key` in `text`.
fn number_after(text: &str, key: &str) -> f64 {
    let at = text
        .find(key)
        .unwrap_or_else(|| panic!("`{key}` in {text}"))
        + key.len();
    let rest = &text[at..];
    let end = rest.find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'));
    rest[..end.unwrap_or(rest.len())].parse().unwrap()
}

/// The plant at its limit offline: hil.yaml's maximal torque, 2 N·m, held
/// from rest. The rod whips; `simulate` stops at the step whose midspan
/// deflection passes the small-strain bound (node.validity: trip, 1 % of
/// the 0.4-m rod), exit 1, naming the time and the quantity, and the CSV
/// written so far is whole: every row within the bound, as many rows as
/// the message says, the last one before the stop.
#[test]
fn a_saturated_run_stops_cleanly_at_the_small_strain_bound() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = hil_under_law(dir.path(), 2.0, &[]);
    let out = dir.path().join("run.csv");
    let out_s = out.display().to_string();
    let o = simulate_2s(&cfg, &out_s);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the simulation stopped")
            && err.contains("rod midspan deflection")
            && err.contains("is beyond ±4.000 mm"),
        "{err}"
    );
    // "... holds the N rows up to t = T0 s): rod midspan deflection D mm at t = T s ..."
    let rows = number_after(&err, "holds the ") as usize;
    let stop = number_after(&err, "mm at t = ");
    let t = common::csv_column(&out, "t");
    let defl = common::csv_column(&out, "mid_defl");
    assert_eq!(t.len(), rows, "the rows the message counts");
    assert!(!Path::new(&format!("{out_s}.partial")).exists());
    assert!(defl.iter().all(|d| d.abs() <= 0.004), "within the bound");
    let last = *t.last().unwrap();
    assert!(
        last < stop && stop - last <= 1e-3 + 1e-9,
        "{last} then {stop}"
    );
    // The whip is real (Exudyn's rod reaches centimetres): the bound is
    // reached within the first second, near 0.3 s.
    assert!((0.2..1.0).contains(&stop), "{stop}");
    eprintln!("stopped at t = {stop} s after {rows} rows");
}

/// A step too large for the motion, offline: the paper's mechanism at
/// n_rod = 8 with the period correction at 6·10⁻⁴ s (tests/coupled.rs
/// has the figures). `simulate` stops at the step whose Newton iteration
/// does not converge, exit 1, naming the time, the step and what to do,
/// and the CSV holds the rows before it, finite: here the first, at rest.
#[test]
fn a_step_too_large_for_the_motion_stops_the_run_with_newtons_reason() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(preset("paper-max-stiffness.yaml")).unwrap();
    let edited = text
        .replacen("n_rod: 2 ", "n_rod: 8 ", 1)
        .replacen("formulation: ked ", "formulation: coupled ", 1)
        .replacen(
            "dt: 1.0e-5 ",
            "period_correction: true\n    newton_tolerance: 1.0e-6\n    node:\n      publish_rate: 166.66666666666666\n    dt: 6.0e-4 ",
            1,
        );
    assert_eq!(edited.matches("6.0e-4").count(), 1, "{edited}");
    let cfg = dir.path().join("large-step.yaml");
    std::fs::write(&cfg, edited).unwrap();
    let out = dir.path().join("run.csv");
    let o = flexcrank(&[
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "0.6",
        "--sample-interval",
        "0.006",
        "--output",
        out.to_str().unwrap(),
    ]);
    assert_failed(&o, 1, "Newton's iteration did not converge at t = 0.0018 s");
    let err = stderr(&o);
    assert!(
        err.contains("the simulation stopped")
            && err
                .contains("the step dt = 0.0006 s is too large for this motion: take a smaller dt"),
        "{err}"
    );
    let t = common::csv_column(&out, "t");
    let omega = common::csv_column(&out, "omega");
    assert_eq!(t, vec![0.0], "{err}");
    assert_eq!(omega, vec![0.0]);
}

/// The same torque with `node.validity: warn` and a rod that does not
/// yield (`rod.yield_strength` 5 GPa; at 276 MPa it yields at 0.322 s,
/// first): the run goes on past the
/// small-strain bound, warned once, until the rod's whip outruns the
/// Newton matrix (measured: corrections growing by 1.7 per iteration at
/// 0.458 s, at 19.4 mm). `simulate` stops at that step, exit 1, with
/// Newton's reason and the deflection of the last good step against the
/// bound (before 0.8.2 such runs went on, committing unconverged steps:
/// to 45 mm in 10 s under the same torque as a command). The CSV is whole
/// and holds the rows up to the last before the failed step, the last of
/// them past the bound.
#[test]
fn past_the_small_strain_bound_newtons_failure_names_the_deflection() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = hil_under_law(
        dir.path(),
        2.0,
        &[
            ("validity: trip", "validity: warn"),
            ("yield_strength: 276.0e6", "yield_strength: 5.0e9"),
        ],
    );
    let out = dir.path().join("run.csv");
    let out_s = out.display().to_string();
    let o = simulate_2s(&cfg, &out_s);
    let err = stderr(&o);
    assert_failed(&o, 1, "Newton's iteration did not converge at t = ");
    assert!(
        err.contains("exceeds 4.000 mm (1 % of the rod)")
            && err.contains("is past the small-strain model's 4.000 mm (1 % of the rod)"),
        "{err}"
    );
    let stop = number_after(&err, "did not converge at t = ");
    let deflection = number_after(&err, "the rod's midspan deflection ");
    let rows = number_after(&err, "holds the ") as usize;
    let t = common::csv_column(&out, "t");
    let defl = common::csv_column(&out, "mid_defl");
    assert_eq!(t.len(), rows);
    let last = *t.last().unwrap();
    assert!(
        last < stop && stop - last <= 1e-3 + 1e-9,
        "{last} then {stop}"
    );
    assert!(deflection > 4.0, "{deflection} mm");
    assert!(
        defl.last().unwrap().abs() > 0.004,
        "the last row is past the bound"
    );
    assert!(defl.iter().all(|d| d.is_finite()));
    eprintln!("stopped at t = {stop} s at {deflection} mm");
}

/// The yield trip at the strain computed by hand from the CSV. The
/// paper's KED mechanism under its law: for each row, the largest
/// outer-fibre strain of both links, |Δp|/h + |v″| D/2 at every element
/// end, from the global DOF columns rotated into the link frames (φ for
/// the crank, ψ for the rod), v″ from the Hermite cubic's second
/// derivative at the ends, (∓6v₁ ∓ 4hθ₁ ± 6v₂ ∓ 2hθ₂)/h² and
/// (6v₁ + 2hθ₁ − 6v₂ + 4hθ₂)/h², D the tube's of A and I
/// (D² = 8I/A + 2A/π). A yield strength of 80 % of E times the run's
/// peak strain stops the same run at the first row whose strain reaches
/// it, with the rows before it written.
#[test]
fn the_yield_trip_comes_at_the_strain_computed_by_hand() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.csv");
    let full_s = full.display().to_string();
    let o = simulate("paper-max-stiffness.yaml", "0.3", &full_s, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let col = |name: &str| common::csv_column(&full, name);
    let cfg = ModelConfig::paper_max_stiffness();
    let diameter = |a: f64, i: f64| (8.0 * i / a + 2.0 * a / std::f64::consts::PI).sqrt();
    let (dc, dr) = (
        diameter(cfg.crank.area, cfg.crank.second_moment),
        diameter(cfg.rod.area, cfg.rod.second_moment),
    );
    let (hc, hr) = (cfg.crank.length, cfg.rod.length / 2.0);
    let (phi, psi) = (col("phi"), col("psi"));
    let (u2, w2, t2c, t2r) = (col("u2"), col("w2"), col("theta2_crank"), col("theta2_rod"));
    let (u3, w3, t3, u4, t4) = (
        col("u3"),
        col("w3"),
        col("theta3"),
        col("u4"),
        col("theta4"),
    );
    let element = |(p1, v1, t1): (f64, f64, f64), (p2, v2, t2): (f64, f64, f64), h: f64, d: f64| {
        let k0 = (-6.0 * v1 - 4.0 * h * t1 + 6.0 * v2 - 2.0 * h * t2) / (h * h);
        let k1 = (6.0 * v1 + 2.0 * h * t1 - 6.0 * v2 + 4.0 * h * t2) / (h * h);
        // ∫v′² over the cubic Hermite element in closed form: the
        // textbook geometric stiffness matrix (1/30h)[36, 3h, −36, 3h;
        // 3h, 4h², −3h, −h²; …] as a quadratic form.
        let (dv, ta, tb) = (v2 - v1, h * t1, h * t2);
        let slope2 = (36.0 * dv * dv - 6.0 * dv * (ta + tb) + 4.0 * (ta * ta + tb * tb)
            - 2.0 * ta * tb)
            / (30.0 * h);
        ((p2 - p1 + 0.5 * slope2) / h).abs() + k0.abs().max(k1.abs()) * d / 2.0
    };
    let strain: Vec<f64> = (0..phi.len())
        .map(|k| {
            let to = |angle: f64, u: f64, w: f64| {
                let (s, c) = angle.sin_cos();
                (c * u + s * w, -s * u + c * w)
            };
            let (pc, vc) = to(phi[k], u2[k], w2[k]);
            let crank = element((0.0, 0.0, 0.0), (pc, vc, t2c[k]), hc, dc);
            let node = |u: f64, w: f64, t: f64| {
                let (p, v) = to(psi[k], u, w);
                (p, v, t)
            };
            let (a, m, b) = (
                node(u2[k], w2[k], t2r[k]),
                node(u3[k], w3[k], t3[k]),
                node(u4[k], 0.0, t4[k]),
            );
            crank.max(element(a, m, hr, dr)).max(element(m, b, hr, dr))
        })
        .collect();
    let peak = strain.iter().cloned().fold(0.0, f64::max);
    let yield_strain = 0.8 * peak;
    let first = strain.iter().position(|&e| e >= yield_strain).unwrap();
    // A yield strength between two rows' strains would be the strict test;
    // 80 % of the peak lies between rows first − 1 and first (checked).
    assert!(strain[first - 1] < yield_strain);
    let yield_strength = yield_strain * cfg.rod.youngs_modulus;
    let text = std::fs::read_to_string(preset("paper-max-stiffness.yaml"))
        .unwrap()
        .replace(
            "density: 2710.0",
            &format!("density: 2710.0\n      yield_strength: {yield_strength:e}"),
        );
    let low = dir.path().join("low-yield.yaml");
    std::fs::write(&low, text).unwrap();
    let out = dir.path().join("low.csv");
    let out_s = out.display().to_string();
    let low_s = low.display().to_string();
    let o = flexcrank(&[
        "simulate",
        "--config",
        &low_s,
        "--duration",
        "0.3",
        "--output",
        &out_s,
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("would yield"), "{err}");
    let t = common::csv_column(&out, "t");
    assert_eq!(t.len(), first, "the rows before the first that reaches it");
    let t_full = col("t");
    assert!(
        err.contains(&format!("at t = {} s", t_full[first])),
        "{err}"
    );
    eprintln!(
        "peak strain {:.1} ue; yield at {:.1} ue, row {first} (t = {} s)",
        peak * 1e6,
        yield_strain * 1e6,
        t_full[first]
    );
}

/// `flexcrank stability`: the map over three speeds around the unstable
/// speed of a heavy slider (src/study/stability.rs checks the verdicts
/// against the time simulation): the CSV holds one row per speed with the
/// verdicts, the figure is written as PNG and SVG, and the unstable
/// region is printed. Bad ranges are refused, exit 2, naming the flag.
#[test]
fn stability_writes_the_map_and_names_the_unstable_speeds() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(preset("hil.yaml"))
        .unwrap()
        .replacen("mass: 0.2 ", "mass: 1.2 ", 1);
    let cfg = dir.path().join("heavy.yaml");
    std::fs::write(&cfg, text).unwrap();
    let cfg_s = cfg.display().to_string();
    let out = dir.path().join("map");
    let out_s = out.display().to_string();
    let o = flexcrank(&[
        "stability",
        "--config",
        &cfg_s,
        "--speed",
        "270:280:3",
        "--out",
        &out_s,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("unstable from 280 to 280 rad/s"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(out.join("stability.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 3, "{csv}");
    let verdicts: Vec<&str> = rows.iter().map(|r| *r.last().unwrap()).collect();
    assert_eq!(verdicts, ["false", "false", "true"], "{csv}");
    for r in &rows {
        assert_eq!(r[1], "1.2");
        let mu: f64 = r[2].parse().unwrap();
        assert!(mu > 0.0 && mu.is_finite(), "{r:?}");
    }
    for ext in ["png", "svg"] {
        let f = out.join(format!("stability.{ext}"));
        assert!(
            std::fs::metadata(&f).unwrap().len() > 1000,
            "{}",
            f.display()
        );
    }
    for (speed, what) in [
        ("3:2:4", "B must not be below A"),
        ("1:2:0", "at least 1"),
        ("a:2:3", "not a finite number"),
    ] {
        let o = flexcrank(&[
            "stability",
            "--config",
            &cfg_s,
            "--speed",
            speed,
            "--out",
            &out_s,
        ]);
        assert_failed(&o, 2, what);
        assert!(stderr(&o).contains("--speed"), "{}", stderr(&o));
    }
    let o = flexcrank(&[
        "stability",
        "--config",
        &cfg_s,
        "--speed",
        "0:100:3",
        "--out",
        &out_s,
    ]);
    assert_failed(&o, 2, "must be positive");
    // The map's step: a bad one refused; at the config's own 1e-4 s
    // (hil.yaml's, asked for) the band at 280 rad/s is gone, which is why
    // the default is at most 1e-5 s (engine.md, the stability map).
    let at_280 = |dt: &str| {
        flexcrank(&[
            "stability",
            "--config",
            &cfg_s,
            "--speed",
            "280:280:1",
            "--out",
            &out_s,
            "--dt",
            dt,
        ])
    };
    assert_failed(&at_280("0"), 2, "--dt");
    let o = at_280("1e-4");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("stable at every speed"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}
