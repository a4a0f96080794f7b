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
//! Coupled: a run made by flexcrank 0.4.1 against today's. 87f28aa's run
//! was the reference until 0.4.1 changed the model on purpose (the
//! membrane strain's quartic term, docs/engine.md), which moved it by
//! 9.0e-6 of a coordinate's peak (θ₁₁); the rework between them (the
//! element kernel over a split axial/bending layout, the hub geometry
//! formed only for outputs, the x86-64-v3 build) had kept every operation
//! and its order, bit for bit. Newton's start, which changed before
//! 0.4.1 (the quadratic extrapolation plus the recurrence of its errors,
//! `model::coupled`), moves each step's iterate within the stopping rule's
//! tolerance, so a later change of it moves the runs by their Newton
//! remainders, not by round-off. So the coupled case is held against the
//! converged discrete solution (six iterations every step) too: the stored
//! run and today's are within 9.7e-10 of each coordinate's peak of it
//! (measured, θ₇), what the stopping rule's tolerance leaves here; the
//! bound, 1.5e-9 of the peak for both, leaves 1.5 times that; today's run
//! against the stored one, every column, within 1.5e-9 of the peak.

use std::path::Path;

use flexcrank::model::coupled::Coupled;
use flexcrank::model::{Formulation, ModelConfig};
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

fn model(config: &str) -> ModelConfig {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(dir.join(config)).unwrap();
    Params::from_yaml(&text, "flexcrank").unwrap().model
}

/// The largest difference of `got` from `want` in any column, relative to
/// the column's peak in `peaks`, with that column's name.
fn worst(
    header: &[String],
    peaks: &[Vec<f64>],
    want: &[Vec<f64>],
    got: &[Vec<f64>],
) -> (f64, String) {
    let mut worst = (0.0f64, String::new());
    for (j, name) in header.iter().enumerate() {
        let peak = peaks.iter().map(|r| r[j].abs()).fold(0.0, f64::max);
        let diff = want
            .iter()
            .zip(got)
            .map(|(a, b)| (a[j] - b[j]).abs())
            .fold(0.0, f64::max);
        let rel = if peak > 0.0 { diff / peak } else { diff };
        if rel > worst.0 {
            worst = (rel, name.clone());
        }
    }
    worst
}

/// Today's run of `config` against `reference`, every column within
/// `bound` of its peak.
fn check(config: &str, reference: &str, bound: f64) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (header, want) = read_csv(&dir.join(reference));
    let model = model(config);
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
    let worst = worst(&header, &want, &want, &got);
    eprintln!(
        "{reference}: largest difference {:.2e} of the peak, in {}",
        worst.0, worst.1
    );
    assert!(
        worst.0 <= bound,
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
        1e-12,
    );
}

#[test]
fn refined_offset_damped_case_matches_the_assembled_solver() {
    check(
        "tests/data/ked-refined.yaml",
        "tests/data/ked-refined.csv",
        1e-12,
    );
}

#[test]
fn coupled_refined_case_matches_the_earlier_solver() {
    check(
        "tests/data/coupled-refined.yaml",
        "tests/data/coupled-refined.csv",
        1.5e-9,
    );
}

#[test]
fn coupled_refined_runs_are_within_their_newton_remainders() {
    let cfg = model("tests/data/coupled-refined.yaml");
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (header, want) = read_csv(&dir.join("tests/data/coupled-refined.csv"));
    // The coordinates (φ and the elastic ones) every 100 steps.
    let run = |newton: Option<(usize, f64)>| {
        let mut engine = Coupled::new(&cfg).unwrap();
        if let Some((n, tol)) = newton {
            engine.set_newton(n, tol);
        }
        let mut rows = vec![engine.coordinates().to_vec()];
        let mut k = 0u64;
        for _ in 1..want.len() {
            for _ in 0..100 {
                k += 1;
                engine.step(k as f64 * cfg.dt, 0.0).unwrap();
            }
            rows.push(engine.coordinates().to_vec());
        }
        rows
    };
    let converged = run(Some((6, 0.0)));
    let today = run(None);
    // The reference's columns of the same coordinates: φ, then the
    // elastic ones, which end the row.
    let n = converged[0].len();
    let first_elastic = header.len() - (n - 1);
    assert_eq!(header[1], "phi");
    let pick = |r: &Vec<f64>| -> Vec<f64> {
        std::iter::once(r[1])
            .chain(r[first_elastic..].iter().copied())
            .collect()
    };
    let names: Vec<String> = std::iter::once(header[1].clone())
        .chain(header[first_elastic..].iter().cloned())
        .collect();
    let reference: Vec<Vec<f64>> = want.iter().map(pick).collect();
    let (old, old_name) = worst(&names, &reference, &reference, &converged);
    let (new, new_name) = worst(&names, &reference, &today, &converged);
    eprintln!(
        "against six iterations every step: the stored run {old:.2e} of the peak (in {old_name}), today's {new:.2e} (in {new_name})"
    );
    assert!(old <= 1.5e-9, "the stored run: {old_name} off by {old:e}");
    assert!(new <= 1.5e-9, "today's run: {new_name} off by {new:e}");
}
