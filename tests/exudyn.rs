//! The coupled model against an independent flexible multibody code:
//! Exudyn (benches/peers/exudyn_slider_crank.py: a rigid crank with the
//! same inertia about O, an 8-element ANCF cable rod, geometrically exact,
//! with bending and axial damping equal to βK, the slider a point mass on
//! a coordinate constraint, the paper's torque law), against flexcrank at
//! n_rod = 8 over 2 s, both at Δt = 1e-5 s. KED's distance to the same
//! Exudyn run is reported beside it; the coupled model must be clearly
//! closer on every figure.

mod common;

use std::process::Command;

use common::{python, repo};
use flexcrank::model::{FormulationKind, ModelConfig};
use flexcrank::Simulator;

/// (t, phi, mid_defl) rows of a CSV with a header naming them.
fn columns(text: &str) -> Vec<(f64, f64, f64)> {
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (t, p, d) = (at("t"), at("phi"), at("mid_defl"));
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[t], v[p], v[d])
        })
        .collect()
}

/// Every millisecond for 2 s.
fn ours(formulation: FormulationKind) -> Vec<(f64, f64, f64)> {
    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| {
            r.mesh.n_rod = 8;
            r.formulation = formulation;
        })
        .unwrap();
    let mut sim = Simulator::new(&cfg).unwrap();
    let mut out = vec![(0.0, 0.0, 0.0)];
    for _ in 0..2000 {
        let s = sim.advance(100, 0.0).unwrap();
        out.push((s.time, s.phi, s.mid_defl));
    }
    out
}

/// The figures of merit against the reference: Δφ at 1 s and 2 s (rad),
/// and the midspan deflection's RMS and largest difference relative to
/// the reference's peak.
fn distance(run: &[(f64, f64, f64)], reference: &[(f64, f64, f64)]) -> [f64; 4] {
    assert_eq!(run.len(), reference.len());
    let peak = reference.iter().map(|r| r.2.abs()).fold(0.0, f64::max);
    let d: Vec<f64> = run.iter().zip(reference).map(|(a, b)| a.2 - b.2).collect();
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    let max = d.iter().map(|x| x.abs()).fold(0.0, f64::max);
    [
        (run[1000].1 - reference[1000].1).abs(),
        (run[2000].1 - reference[2000].1).abs(),
        rms / peak,
        max / peak,
    ]
}

#[test]
#[ignore = "needs Exudyn in the peers' venv that tests/run prepares (tests/setup-ros)"]
fn coupled_is_closer_to_exudyn_than_ked() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("exudyn.csv");
    let o = Command::new(python())
        .arg(repo().join("benches/peers/exudyn_slider_crank.py"))
        .args(["--elements", "8", "--duration", "2", "--output"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "exudyn: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let reference = columns(&std::fs::read_to_string(&csv).unwrap());
    assert_eq!(reference.len(), 2001);
    for (a, b) in reference.iter().zip(ours(FormulationKind::Ked).iter()) {
        assert!((a.0 - b.0).abs() < 1e-9, "sample times {} {}", a.0, b.0);
    }
    let coupled = distance(&ours(FormulationKind::Coupled), &reference);
    let ked = distance(&ours(FormulationKind::Ked), &reference);
    let names = [
        "|Δφ| at 1 s, rad",
        "|Δφ| at 2 s, rad",
        "RMS Δmid_defl / peak",
        "max |Δmid_defl| / peak",
    ];
    eprintln!("distance to Exudyn (8 ANCF elements, 2 s)    coupled       KED");
    for ((n, c), k) in names.iter().zip(coupled).zip(ked) {
        eprintln!("  {n:<28} {c:>12.3e} {k:>12.3e}");
    }
    // Clearly closer: by a factor 3 at least on every figure (measured
    // 20–70). And close in absolute terms: Exudyn's modified Newton stops
    // at a residual of 1e-6 N, and its rod is geometrically exact where
    // ours linearises the strain; 1 % of the peak in RMS and 3 % at most
    // leaves room for both (measured 0.04 % and 0.3 %).
    for (c, k) in coupled.iter().zip(&ked) {
        assert!(3.0 * c < *k, "coupled {coupled:?} vs KED {ked:?}");
    }
    assert!(coupled[2] < 0.01 && coupled[3] < 0.03, "{coupled:?}");
}
