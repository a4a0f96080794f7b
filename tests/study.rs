//! `flexcrank paper` and `flexcrank tolerance`, run as a user runs them.

mod common;

use std::path::Path;
use std::process::Output;

use common::csv_column as column;

/// Runs flexcrank and insists that it succeeds.
fn flexcrank(args: &[&str]) -> Output {
    let o = common::flexcrank(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Width and height from a PNG's IHDR chunk, after checking the signature.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    assert_eq!(&b[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

/// Width and height attributes of an SVG's root element.
fn svg_size(path: &Path) -> (u32, u32) {
    let text = std::fs::read_to_string(path).unwrap();
    let start = text
        .find("<svg")
        .unwrap_or_else(|| panic!("{} has no <svg", path.display()));
    let tag = &text[start..start + text[start..].find('>').unwrap()];
    let attr = |name: &str| -> u32 {
        let key = format!("{name}=\"");
        let i = tag.find(&key).unwrap() + key.len();
        tag[i..i + tag[i..].find('"').unwrap()].parse().unwrap()
    };
    assert!(text.trim_end().ends_with("</svg>"), "SVG is complete");
    (attr("width"), attr("height"))
}

#[test]
fn paper_writes_every_promised_file_and_the_summary_matches_the_csvs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    let o = flexcrank(&[
        "paper",
        "--out",
        out.to_str().unwrap(),
        "--duration",
        "0.05",
    ]);
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert_eq!(String::from_utf8_lossy(&o.stdout), summary);
    for stem in ["figure3", "figure3_startup", "figure3_last_revolution"] {
        assert_eq!(png_size(&out.join(format!("{stem}.png"))), (1200, 700));
        assert_eq!(svg_size(&out.join(format!("{stem}.svg"))), (1200, 700));
    }
    // Table 1: the walls of the ISO 286 tubes.
    let walls = column(&out.join("table1.csv"), "wall_mm");
    assert!((walls[1] - 2.87).abs() < 1e-12 && (walls[2] - 3.0).abs() < 1e-12);
    // Every step written: 0.05 s / 1e-5 s + the initial state.
    for case in ["max-stiffness", "min-stiffness"] {
        let t = column(&out.join(format!("{case}.csv")), "t");
        assert_eq!(t.len(), 5001);
        let d = column(&out.join(format!("{case}.csv")), "mid_defl");
        let (i, peak) = d.iter().enumerate().fold((0, 0.0f64), |acc, (i, v)| {
            if v.abs() > acc.1 {
                (i, v.abs())
            } else {
                acc
            }
        });
        // The summary prints the peak in µm to 4 decimals and its time to 5.
        let row = format!("| {case} | {:.4} | {:.5} |", peak * 1e6, t[i]);
        assert!(summary.contains(&row), "summary lacks `{row}`:\n{summary}");
    }
    let dmax = column(&out.join("max-stiffness.csv"), "mid_defl");
    let dmin = column(&out.join("min-stiffness.csv"), "mid_defl");
    let pk = |d: &[f64]| d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let ratio = format!(
        "min-stiffness / max-stiffness: {:.4}",
        pk(&dmin) / pk(&dmax)
    );
    assert!(summary.contains(&ratio), "{ratio}");
    assert!(
        summary.contains("| 1 | 237.80 |"),
        "first mode of the stiff rod"
    );
}

#[test]
fn tolerance_is_reproducible_and_stays_in_the_band() {
    let dir = tempfile::tempdir().unwrap();
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/paper-max-stiffness.yaml");
    let run = |seed: &str, name: &str, dist: &str| -> String {
        let out = dir.path().join(name);
        flexcrank(&[
            "tolerance",
            "--config",
            config.to_str().unwrap(),
            "--samples",
            "6",
            "--seed",
            seed,
            "--duration",
            "0.02",
            "--out",
            out.to_str().unwrap(),
            "--distribution",
            dist,
        ]);
        for stem in ["hist_peak", "hist_f1"] {
            assert_eq!(png_size(&out.join(format!("{stem}.png"))), (1200, 700));
            assert_eq!(svg_size(&out.join(format!("{stem}.svg"))), (1200, 700));
        }
        assert!(std::fs::read_to_string(out.join("summary.md"))
            .unwrap()
            .contains("| f1 (Hz) |"));
        std::fs::read_to_string(out.join("samples.csv")).unwrap()
    };
    let a = run("11", "a", "uniform");
    let b = run("11", "b", "uniform");
    let c = run("12", "c", "uniform");
    let n = run("11", "n", "normal");
    assert_eq!(a, b, "same seed, same samples and results");
    assert_ne!(a, c);
    assert_ne!(a, n);
    for text in [&a, &n] {
        let rows: Vec<Vec<f64>> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 6);
        for r in rows {
            assert!((15.89..=16.0).contains(&r[1]), "outer {}", r[1]);
            assert!((10.0..=10.15).contains(&r[2]), "inner {}", r[2]);
            // area from the drawn diameters
            let area = std::f64::consts::PI / 4.0 * (r[1].powi(2) - r[2].powi(2)) * 1e-6;
            assert!((r[4] - area).abs() < 1e-12 * area);
            assert!(r[6] > 0.0 && r[8] > 230.0 && r[8] < 245.0, "{r:?}");
        }
    }
}
