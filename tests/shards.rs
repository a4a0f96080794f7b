//! Studies split into shards and merged, as a user on a cluster runs them:
//! `tolerance --shard K/N` and `sweep --shard K/N`, then `... merge`. The
//! merged outputs must be the unsharded run's, byte for byte, for any N;
//! bad shards must be refused, naming the shard and the array index to
//! rerun, with nothing overwritten. And the sweep's numbers against the
//! ISO 286 tables: with common random numbers, the peak's spread grows
//! from grade to grade as the bands do.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{repo, same_files};

fn config() -> String {
    repo()
        .join("config/paper-max-stiffness.yaml")
        .display()
        .to_string()
}

fn run(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_flexcrank"));
    c.args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

fn ok(args: &[&str], env: &[(&str, &str)]) -> Output {
    let o = run(args, env);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Exit 2 and a message containing every one of `want`.
fn refused(args: &[&str], env: &[(&str, &str)], want: &[&str]) -> String {
    let o = run(args, env);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    for w in want {
        assert!(err.contains(w), "{args:?}: wanted {w:?} in: {err}");
    }
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

const TOL: [&str; 6] = [
    "--samples",
    "23",
    "--duration",
    "0.05",
    "--distribution",
    "normal",
];

/// A tolerance study in `shards` shards under `dir/shards-N`, merged into
/// `dir/merged-N`; returns the merged directory.
fn sharded_tolerance(dir: &Path, shards: u64, extra: &[&str]) -> PathBuf {
    let base = dir.join(format!("shards-{shards}"));
    for k in 0..shards {
        let out = base.join(format!("shard-{k}"));
        let spec = format!("{k}/{shards}");
        let c = config();
        let mut a = vec!["tolerance", "--config", &c, "--shard", &spec];
        a.extend(TOL);
        a.extend(extra);
        a.extend(["--out", s(&out)]);
        ok(&a, &[]);
    }
    let merged = dir.join(format!("merged-{shards}"));
    ok(&["tolerance", "merge", s(&base), "--out", s(&merged)], &[]);
    merged
}

#[test]
fn tolerance_shards_merge_to_the_unsharded_run_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let c = config();
    let mut a = vec!["tolerance", "--config", &c];
    a.extend(TOL);
    a.extend(["--out", s(&whole)]);
    ok(&a, &[]);
    for shards in [1, 3, 7, 23] {
        same_files(&whole, &sharded_tolerance(dir.path(), shards, &[]));
    }
    // The merge reports each shard: found, rows, hash.
    let o = ok(
        &[
            "tolerance",
            "merge",
            s(&dir.path().join("shards-3")),
            "--out",
            s(&dir.path().join("again")),
        ],
        &[],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    for k in 0..3 {
        assert!(err.contains(&format!("shard {k}/3: ")), "{err}");
    }
    assert_eq!(err.matches("SHA-256 OK").count(), 3, "{err}");
}

#[test]
fn the_shard_number_can_come_from_the_job() {
    let dir = tempfile::tempdir().unwrap();
    let c = config();
    let mut outs = Vec::new();
    for (k, var) in [
        (0, "SLURM_ARRAY_TASK_ID"),
        (1, "JOB_COMPLETION_INDEX"),
        (2, "SLURM_ARRAY_TASK_ID"),
    ] {
        let out = dir.path().join(format!("env/shard-{k}"));
        let mut a = vec!["tolerance", "--config", &c, "--shards", "3"];
        a.extend(TOL);
        a.extend(["--out", s(&out)]);
        ok(&a, &[(var, &k.to_string())]);
        outs.push(out);
    }
    let merged = dir.path().join("merged-env");
    ok(
        &[
            "tolerance",
            "merge",
            s(&dir.path().join("env")),
            "--out",
            s(&merged),
        ],
        &[],
    );
    same_files(&sharded_tolerance(dir.path(), 3, &[]), &merged);
    let x = dir.path().join("x");
    let mut a = vec!["tolerance", "--config", &c, "--shards", "3"];
    a.extend(TOL);
    a.extend(["--out", s(&x)]);
    refused(&a, &[], &["neither is set"]);
    refused(
        &a,
        &[("SLURM_ARRAY_TASK_ID", "1"), ("JOB_COMPLETION_INDEX", "2")],
        &["disagree"],
    );
    refused(&a, &[("SLURM_ARRAY_TASK_ID", "3")], &["less than N"]);
    refused(
        &a,
        &[("JOB_COMPLETION_INDEX", "one")],
        &["not a whole number"],
    );
}

#[test]
fn bad_shards_are_refused_and_nothing_is_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let merged = sharded_tolerance(d, 4, &[]);
    let before = std::fs::read(merged.join("samples.csv")).unwrap();
    let c = config();
    let base = d.join("shards-4");
    let shard = |k: u64| base.join(format!("shard-{k}"));
    let merge_into = |dirs: &[PathBuf], want: &[&str]| {
        let mut a = vec!["tolerance".to_string(), "merge".into()];
        a.extend(dirs.iter().map(|p| p.display().to_string()));
        a.extend(["--out".into(), merged.display().to_string()]);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        refused(&a, &[], want);
        assert!(
            std::fs::read(merged.join("samples.csv")).unwrap() == before,
            "a refused merge changed the merged output"
        );
        assert!(!merged.join("samples.csv.partial").exists());
    };
    // A missing shard: the indices to rerun.
    merge_into(&[shard(0), shard(1), shard(3)], &["rerun array indices 2"]);
    // A duplicated one.
    let copy = d.join("copy-of-1");
    std::fs::create_dir_all(&copy).unwrap();
    for f in ["shard.json", "rows.csv"] {
        std::fs::copy(shard(1).join(f), copy.join(f)).unwrap();
    }
    merge_into(
        &[shard(0), shard(1), copy.clone(), shard(2), shard(3)],
        &["are both shard 1 of 4"],
    );
    // A shard of another seed and one of another config.
    let other = d.join("other-seed");
    let mut a = vec!["tolerance", "--config", &c, "--shard", "2/4", "--seed", "9"];
    a.extend(TOL);
    a.extend(["--out", s(&other)]);
    ok(&a, &[]);
    merge_into(
        &[shard(0), shard(1), other, shard(3)],
        &["other-seed: another study: seed 9, the others 1"],
    );
    let min = repo()
        .join("config/paper-min-stiffness.yaml")
        .display()
        .to_string();
    let other = d.join("other-config");
    let mut a = vec!["tolerance", "--config", &min, "--shard", "2/4"];
    a.extend(TOL);
    a.extend(["--out", s(&other)]);
    ok(&a, &[]);
    merge_into(
        &[shard(0), shard(1), other, shard(3)],
        &["other-config: another study: config"],
    );
    // A truncated rows file, a changed byte, a torn header.
    let rows = shard(2).join("rows.csv");
    let good = std::fs::read(&rows).unwrap();
    std::fs::write(&rows, &good[..good.len() - 7]).unwrap();
    merge_into(
        std::slice::from_ref(&base),
        &["shard-2/rows.csv", "rerun array index 2"],
    );
    let mut flipped = good.clone();
    let at = flipped.len() / 2;
    flipped[at] = if flipped[at] == b'3' { b'4' } else { b'3' };
    std::fs::write(&rows, &flipped).unwrap();
    merge_into(std::slice::from_ref(&base), &["rerun array index 2"]);
    std::fs::write(&rows, &good).unwrap();
    let header = shard(3).join("shard.json");
    let h = std::fs::read(&header).unwrap();
    std::fs::write(&header, &h[..h.len() / 2]).unwrap();
    merge_into(
        std::slice::from_ref(&base),
        &["shard.json is damaged or torn", "rerun array indices 3"],
    );
    // Rerun alone, the shard replaces its output whole, and the merge
    // is again the same.
    let three = shard(3);
    let mut a = vec!["tolerance", "--config", &c, "--shard", "3/4"];
    a.extend(TOL);
    a.extend(["--out", s(&three)]);
    ok(&a, &[]);
    ok(
        &["tolerance", "merge", s(&base), "--out", s(&d.join("fixed"))],
        &[],
    );
    same_files(&merged, &d.join("fixed"));
    // A shard directory of another study is not overwritten.
    let mut a = vec!["tolerance", "--config", &c, "--shard", "3/4", "--seed", "2"];
    a.extend(TOL);
    a.extend(["--out", s(&three)]);
    refused(&a, &[], &["holds shard 3/4 of another study"]);
    // Tolerance shards are not a sweep's.
    refused(
        &["sweep", "merge", s(&base), "--out", s(&d.join("nope"))],
        &[],
        &["not sweep shards but tolerance shards"],
    );
    // Bad specs.
    for (spec, why) in [
        ("3/2", "less than N"),
        ("0/0", "at least 1"),
        ("a/2", "K is not a whole number"),
        ("1/b", "N is not a whole number"),
        ("30/40", "40 shards for 23 samples"),
    ] {
        let bad = d.join("bad");
        let mut a = vec!["tolerance", "--config", &c, "--shard", spec];
        a.extend(TOL);
        a.extend(["--out", s(&bad)]);
        refused(&a, &[], &[why]);
    }
    assert!(!d.join("bad").exists());
}

const SWEEP: [&str; 10] = [
    "--set",
    "torque.mt0=0.8:1.2:3",
    "--set",
    "tube.grade=IT10:IT11",
    "--samples",
    "4",
    "--duration",
    "0.05",
    "--seed",
    "3",
];

#[test]
fn sweep_shards_merge_to_the_unsharded_sweep_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let c = config();
    let whole = d.join("whole");
    let mut a = vec!["sweep", "--config", &c];
    a.extend(SWEEP);
    a.extend(["--out", s(&whole)]);
    ok(&a, &[]);
    for f in [
        "heat_peak.png",
        "heat_spread.svg",
        "points.csv",
        "summary.md",
    ] {
        assert!(whole.join(f).exists(), "{f}");
    }
    for shards in [2u64, 5, 24] {
        let base = d.join(format!("s{shards}"));
        for k in 0..shards {
            let spec = format!("{k}/{shards}");
            let out = base.join(format!("shard-{k}"));
            let mut a = vec!["sweep", "--config", &c, "--shard", &spec];
            a.extend(SWEEP);
            a.extend(["--out", s(&out)]);
            ok(&a, &[]);
        }
        let merged = d.join(format!("m{shards}"));
        ok(&["sweep", "merge", s(&base), "--out", s(&merged)], &[]);
        same_files(&whole, &merged);
    }
    // 3 × 2 points of 4 samples: 24 rows, the first key slowest.
    let text = std::fs::read_to_string(whole.join("points.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 7, "{text}");
    assert!(lines[1].starts_with("0.8,IT10,4,") && lines[2].starts_with("0.8,IT11,4,"));
    assert!(lines[6].starts_with("1.2,IT11,4,"));
}

#[test]
fn sweep_input_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let c = config();
    let out = dir.path().join("bad");
    for (set, why) in [
        ("no.such_key=1:2:3", "no such key"),
        ("torque.mt0=1:2:0", "N must be at least 1"),
        ("torque.mt0=2:1:2", "above B"),
        ("node.publish_rate=1:2:2", "do not change an offline run"),
    ] {
        refused(
            &["sweep", "--config", &c, "--set", set, "--out", s(&out)],
            &[],
            &[why],
        );
    }
    refused(
        &[
            "sweep",
            "--config",
            &c,
            "--set",
            "tube.grade=IT8:IT9",
            "--out",
            s(&out),
        ],
        &[],
        &["sweep it with --samples M"],
    );
    // A value that makes the mechanism invalid is refused before anything runs, naming the point.
    refused(
        &[
            "sweep",
            "--config",
            &c,
            "--set",
            "slider.mass=-1:1:3",
            "--out",
            s(&out),
        ],
        &[],
        &["grid point 0 (slider.mass = -1)"],
    );
    assert!(!out.join("samples.csv").exists());
}

/// One sweep point of a tolerance band is that tolerance study: the same
/// tubes (sample m draws from stream m) and the same results, bit for bit.
#[test]
fn a_sampled_sweep_point_is_the_tolerance_study() {
    let dir = tempfile::tempdir().unwrap();
    let c = config();
    let tol = dir.path().join("tol");
    ok(
        &[
            "tolerance",
            "--config",
            &c,
            "--samples",
            "5",
            "--duration",
            "0.05",
            "--seed",
            "4",
            "--out",
            s(&tol),
        ],
        &[],
    );
    let sw = dir.path().join("sw");
    ok(
        &[
            "sweep",
            "--config",
            &c,
            "--set",
            "tube.outer_grade=IT11:IT11",
            "--samples",
            "5",
            "--duration",
            "0.05",
            "--seed",
            "4",
            "--out",
            s(&sw),
        ],
        &[],
    );
    for (a, b) in [
        ("outer_diameter_mm", "outer_diameter_mm"),
        ("inner_diameter_mm", "inner_diameter_mm"),
        ("peak_mid_defl_m", "peak_mid_defl_m"),
        ("f1_hz", "f1_hz"),
    ] {
        let x = common::csv_column(&tol.join("samples.csv"), a);
        let y = common::csv_column(&sw.join("samples.csv"), b);
        assert_eq!(x, y, "{a}");
    }
}

/// ISO 286-1 Table 1: the standard tolerance grades IT8 … IT13 for the
/// size ranges of the rod's diameters, µm (over 6 up to 10 mm: the inner
/// Ø10; over 10 up to 18 mm: the outer Ø16).
const IT_6_10: [f64; 6] = [22.0, 36.0, 58.0, 90.0, 150.0, 220.0];
const IT_10_18: [f64; 6] = [27.0, 43.0, 70.0, 110.0, 180.0, 270.0];

/// The peak's spread grows from grade to grade as the bands do. The peak
/// is linear in the two diameters over these bands (R² ≈ 1: tolerance's
/// sensitivity table), with sensitivities of one sign (−0.60 and
/// −0.065 µm/mm), and sample m of every grade draws the same uniform
/// numbers, placed in that grade's band; so each sample's offset from the
/// bands' edges is a positive sum of two terms that scale with the bands,
/// and (p95 − p5) of the peak scales between the two diameters' band
/// ratios. Allowed: 1.5 % of
/// the ratio beyond them, for what of the response is not linear (the
/// peak's second derivative over a band of 0.27 mm).
#[test]
fn the_peak_spread_follows_the_iso_286_bands() {
    let dir = tempfile::tempdir().unwrap();
    let c = config();
    let out = dir.path().join("grades");
    ok(
        &[
            "sweep",
            "--config",
            &c,
            "--set",
            "tube.grade=IT8:IT13",
            "--samples",
            "40",
            "--duration",
            "0.1",
            "--out",
            s(&out),
        ],
        &[],
    );
    let p5 = common::csv_column(&out.join("points.csv"), "peak_p5_m");
    let p95 = common::csv_column(&out.join("points.csv"), "peak_p95_m");
    let spread: Vec<f64> = p5.iter().zip(&p95).map(|(a, b)| b - a).collect();
    for g in 1..6 {
        let ratio = spread[g] / spread[g - 1];
        let (ri, ro) = (IT_6_10[g] / IT_6_10[g - 1], IT_10_18[g] / IT_10_18[g - 1]);
        let (lo, hi) = (ri.min(ro), ri.max(ro));
        assert!(
            ratio >= lo * 0.985 && ratio <= hi * 1.015,
            "IT{} / IT{}: spread ratio {ratio:.4}, the bands' {lo:.4}..{hi:.4}",
            g + 8,
            g + 7
        );
    }
}

/// An unsampled sweep point is the run of a config edited by hand: for
/// `slider.mass` = 0.35 kg, the peak |mid_defl| over every step and the
/// crank speed at the end are what `simulate` writes for the preset with
/// that mass typed into the file (a row every step), bit for bit, and
/// f₁ is what `modes` prints for it (to its 3 decimals).
#[test]
fn a_sweep_point_is_the_run_of_its_edited_config() {
    let dir = tempfile::tempdir().unwrap();
    let c = config();
    let out = dir.path().join("mass");
    ok(
        &[
            "sweep",
            "--config",
            &c,
            "--set",
            "slider.mass=0.2:0.35:2",
            "--duration",
            "0.05",
            "--out",
            s(&out),
        ],
        &[],
    );
    let text = std::fs::read_to_string(&c).unwrap();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("mass:") && l.contains("slider"))
        .or_else(|| {
            // The slider's mass is the `mass:` key under `slider:`.
            let at = text.find("slider:")?;
            text[at..]
                .lines()
                .find(|l| l.trim_start().starts_with("mass:"))
        })
        .expect("the preset's slider mass");
    let edited = text.replacen(line, &line.replacen(line.trim_start(), "mass: 0.35", 1), 1);
    assert_ne!(edited, text);
    let cfg = dir.path().join("heavier.yaml");
    std::fs::write(&cfg, edited).unwrap();
    let csv = dir.path().join("run.csv");
    ok(
        &[
            "simulate",
            "--config",
            s(&cfg),
            "--duration",
            "0.05",
            "--sample-interval",
            "1e-5",
            "--output",
            s(&csv),
        ],
        &[],
    );
    let defl = common::csv_column(&csv, "mid_defl");
    let omega = common::csv_column(&csv, "omega");
    let peak = defl.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    let points = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let row: Vec<&str> = points.lines().nth(2).unwrap().split(',').collect();
    assert_eq!(row[0], "0.35", "{points}");
    assert_eq!(
        row[1].parse::<f64>().unwrap().to_bits(),
        peak.to_bits(),
        "{points}"
    );
    assert_eq!(
        row[3].parse::<f64>().unwrap().to_bits(),
        omega.last().unwrap().to_bits(),
        "{points}"
    );
    let modes = ok(&["modes", "--config", s(&cfg), "--count", "1"], &[]);
    let f1 = common::first_mode_hz(&modes.stdout);
    let swept: f64 = row[2].parse().unwrap();
    assert!((swept - f1).abs() <= 5e-4, "f1 {swept} against modes' {f1}");
}

/// A study whose header contradicts its own size is refused before a row
/// is read: a tolerance study's samples against the headers' n, a sweep's
/// grid with an axis of no values (every shard edited alike, so that they
/// still agree with each other).
#[test]
fn a_header_that_contradicts_its_study_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("shards-2");
    sharded_tolerance(dir.path(), 2, &[]);
    let edit = |base: &Path, f: &dyn Fn(&mut serde_json::Value)| {
        for k in 0..2 {
            let p = base.join(format!("shard-{k}/shard.json"));
            let mut h: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            f(&mut h);
            std::fs::write(&p, serde_json::to_string(&h).unwrap()).unwrap();
        }
    };
    edit(&base, &|h| h["study"]["samples"] = serde_json::json!(5));
    refused(
        &[
            "tolerance",
            "merge",
            s(&base),
            "--out",
            s(&dir.path().join("m")),
        ],
        &[],
        &["has 5 samples but their headers 23"],
    );
    let c = config();
    let sw = dir.path().join("sweep");
    for k in 0..2 {
        let spec = format!("{k}/2");
        let out = sw.join(format!("shard-{k}"));
        let mut a = vec!["sweep", "--config", &c, "--shard", &spec];
        a.extend(SWEEP);
        a.extend(["--out", s(&out)]);
        ok(&a, &[]);
    }
    edit(&sw, &|h| {
        h["study"]["axes"][1]["values"] = serde_json::json!([])
    });
    refused(
        &["sweep", "merge", s(&sw), "--out", s(&dir.path().join("n"))],
        &[],
        &["do not make the 24 runs their headers count"],
    );
}
