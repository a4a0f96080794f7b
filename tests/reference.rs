//! The engines' results did not move when their solvers changed.
//!
//! KED: runs made by flexcrank 5cd3e71 (the assembled band solve,
//! refactorised every step) against today's (static condensation, link by
//! link, each small link's step as one product with constant matrices:
//! `model::ked::step`). The two solve the same linear system eliminated
//! and summed in another order, so they may differ by round-off only: at
//! most 1e-12 of each column's peak over the run (round-off is ~1e-16 per
//! step and does not grow in these damped systems; measured: 1.5e-13 on
//! the paper case, 5.4e-13 on the refined one).
//!
//! Coupled: a run made by flexcrank 87f28aa against today's. The rework
//! after it (the element kernel over a split axial/bending layout, the hub
//! geometry formed only for outputs, the x86-64-v3 build) keeps every
//! operation and its order, so today's run is the same bit for bit; the
//! test allows the same 1e-12 of the peak as KED's, the bound for a
//! change that reorders sums (Newton's stopping rule then sees other
//! round-off; measured: 0).

use std::path::Path;

use flexcrank::ros::params::Params;
use flexcrank::Simulator;

fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

fn check(config: &str, reference: &str) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (header, want) = read_csv(&dir.join(reference));
    let text = std::fs::read_to_string(dir.join(config)).unwrap();
    let model = Params::from_yaml(&text, "flexcrank").unwrap().model;
    let mut sim = Simulator::new(&model).unwrap();
    let mut got = Vec::new();
    for i in 0..want.len() {
        let s = if i == 0 {
            sim.state()
        } else {
            sim.advance(100, 0.0).unwrap()
        };
        let mut row = vec![
            s.time, s.phi, s.omega, s.alpha, s.psi, s.slider_x, s.slider_v, s.torque, s.mid_defl,
        ];
        row.extend(&s.elastic);
        got.push(row);
    }
    assert_eq!(header.len(), got[0].len());
    let mut worst = (0.0f64, String::new());
    for (j, name) in header.iter().enumerate() {
        let peak = want.iter().map(|r| r[j].abs()).fold(0.0, f64::max);
        let diff = want
            .iter()
            .zip(&got)
            .map(|(a, b)| (a[j] - b[j]).abs())
            .fold(0.0, f64::max);
        let rel = if peak > 0.0 { diff / peak } else { diff };
        if rel > worst.0 {
            worst = (rel, name.clone());
        }
    }
    eprintln!(
        "{reference}: largest difference {:.2e} of the peak, in {}",
        worst.0, worst.1
    );
    assert!(
        worst.0 <= 1e-12,
        "{reference}: {} differs by {:e} of its peak",
        worst.1,
        worst.0
    );
}

#[test]
fn paper_case_matches_the_assembled_solver() {
    check(
        "config/paper-max-stiffness.yaml",
        "tests/data/ked-paper-max-stiffness.csv",
    );
}

#[test]
fn refined_offset_damped_case_matches_the_assembled_solver() {
    check("tests/data/ked-refined.yaml", "tests/data/ked-refined.csv");
}

#[test]
fn coupled_refined_case_matches_the_earlier_solver() {
    check(
        "tests/data/coupled-refined.yaml",
        "tests/data/coupled-refined.csv",
    );
}
