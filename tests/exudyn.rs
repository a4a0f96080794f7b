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
use flexcrank::sim::{Envelope, Quantity, StepError};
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

/// The CSV of benches/peers/exudyn_slider_crank.py run with `args`.
fn exudyn(args: &[&str]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("exudyn.csv");
    let o = Command::new(python())
        .arg(repo().join("benches/peers/exudyn_slider_crank.py"))
        .args(args)
        .arg("--output")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "exudyn: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::read_to_string(&csv).unwrap()
}

/// Every millisecond for 2 s, at n_rod = 8 and the paper's step.
fn ours(formulation: FormulationKind) -> Vec<(f64, f64, f64)> {
    ours_at(formulation, 8, 1e-5)
}

/// Every millisecond for 2 s, at `n_rod` and step `dt` (a divisor of
/// 1 ms).
fn ours_at(formulation: FormulationKind, n_rod: i64, dt: f64) -> Vec<(f64, f64, f64)> {
    ours_with(formulation, n_rod, dt, 1.0)
}

/// As [`ours_at`], with generalized-α's ρ∞ `rho`.
fn ours_with(formulation: FormulationKind, n_rod: i64, dt: f64, rho: f64) -> Vec<(f64, f64, f64)> {
    ours_full(formulation, n_rod, dt, rho, false)
}

/// As [`ours_with`], with the period correction where `period` is true.
fn ours_full(
    formulation: FormulationKind,
    n_rod: i64,
    dt: f64,
    rho: f64,
    period: bool,
) -> Vec<(f64, f64, f64)> {
    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| {
            r.mesh.n_rod = n_rod;
            r.formulation = formulation;
            r.dt = dt;
            r.spectral_radius = rho;
            r.period_correction = period;
        })
        .unwrap();
    let per_ms = (1e-3 / dt).round() as u64;
    let mut sim = Simulator::new(&cfg).unwrap();
    let mut out = vec![(0.0, 0.0, 0.0)];
    for _ in 0..2000 {
        let s = sim.advance(per_ms, 0.0).unwrap();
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
    let reference = columns(&exudyn(&["--elements", "8", "--duration", "2"]));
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

    // config/hil.yaml's and config/default.yaml's step and spectral
    // radius, chosen from the work-precision diagram (issue #26): the
    // error against this run within the budget, 0.5 % of the peak
    // in RMS and 1e-3 rad in φ(2 s), on the configs' own mesh (n_rod = 2)
    // and, for the step's own error, on the converged one (n_rod = 8).
    // Measured 0.34 % and 0.36 % RMS, 6e-5 and 1.6e-4 rad; Exudyn's own
    // step error here is 0.005 % (against its run at 2.5e-6 s), so the
    // budget is the configs'.
    let hil =
        flexcrank::ros::params::Params::from_yaml(flexcrank::ros::params::HIL_YAML, "flexcrank")
            .unwrap();
    let default = flexcrank::ros::params::Params::embedded_default();
    assert_eq!(hil.model.dt, default.model.dt);
    assert_eq!(hil.model.spectral_radius, default.model.spectral_radius);
    assert_eq!(hil.model.mesh.n_rod, 2);
    let (dt, rho) = (hil.model.dt, hil.model.spectral_radius);
    for n_rod in [2, 8] {
        let at = distance(
            &ours_with(FormulationKind::Coupled, n_rod, dt, rho),
            &reference,
        );
        eprintln!(
            "  the configs' step {dt:e} s, ρ∞ {rho}, at n_rod = {n_rod}: RMS {:.3} %, max {:.3} %, |Δφ(2 s)| {:.1e} rad",
            100.0 * at[2],
            100.0 * at[3],
            at[1]
        );
        assert!(at[2] <= 0.005 && at[1] <= 1e-3, "n_rod {n_rod}: {at:?}");
    }

    // The period correction (model key period_correction): the plain
    // rule's error at these steps is the first mode's period elongation
    // (the work-precision bench prints its spectrum), which the corrected
    // mass cancels for each of the rod's modes. At 2.5·10⁻⁴ and 1/3000 s
    // on the converged mesh it must stay within 0.1 % RMS (where the
    // plain rule is 1.5 % and more) and 1e-3 rad, and be at least ten
    // times closer than the plain rule at the same step. Measured 0.038 %
    // and 0.071 % RMS (plain 1.51 % and 2.29 %); the rest is no longer
    // the first mode's period (the model's own distance from Exudyn's
    // rod is 0.02 % at 10⁻⁵ s, and the mechanism's first mode is not the
    // rod's own, whose modes the mass is formed from). At 5·10⁻⁴ s
    // mid_defl stays within 0.5 %, but φ drifts past 1e-3 rad: the
    // rule's error in the rigid motion, which the correction does not
    // touch, so |Δφ(2 s)| must be the plain rule's at that step, within
    // a quarter (measured 1.9·10⁻³ against 1.8·10⁻³).
    for dt in [2.5e-4, 1.0 / 3000.0, 5e-4] {
        let corrected = distance(
            &ours_full(FormulationKind::Coupled, 8, dt, 1.0, true),
            &reference,
        );
        let plain = distance(&ours_at(FormulationKind::Coupled, 8, dt), &reference);
        eprintln!(
            "  period-corrected at {dt:e} s, n_rod = 8: RMS {:.3} % (plain {:.3} %), max {:.3} %, |Δφ(2 s)| {:.1e} rad (plain {:.1e})",
            100.0 * corrected[2],
            100.0 * plain[2],
            100.0 * corrected[3],
            corrected[1],
            plain[1]
        );
        if dt < 4e-4 {
            assert!(
                corrected[2] <= 0.001 && corrected[1] <= 1e-3,
                "{dt}: {corrected:?}"
            );
            assert!(
                10.0 * corrected[2] <= plain[2],
                "{dt}: {corrected:?} against plain {plain:?}"
            );
        } else {
            assert!(corrected[2] <= 0.005, "{dt}: {corrected:?}");
            assert!(
                (corrected[1] / plain[1] - 1.0).abs() <= 0.25,
                "{dt}: {corrected:?} against plain {plain:?}"
            );
        }
    }
}

/// The saturated controller's case against the referee: a constant
/// 2 N·m (config/hil.yaml's max_torque) from rest on the paper's
/// mechanism, the coupled model at n_rod = 8 held to the small-strain
/// bound (1 % of the rod) as `node.validity: trip` holds it, against
/// Exudyn's geometrically exact rod (generalized-α in Newmark form,
/// relative tolerance 1e-7, absolute 1e-9 N), every 1 ms.
///
/// The rod starts to whip past 200 rad/s, near the crank speed where
/// twelve revolutions fit in two periods of its first mode (2·1495/12 ≈
/// 250 rad/s), and its deflection grows from 1 mm to 4 mm in 0.1 s. The
/// rod's axial force then carries its own membrane stretch: the
/// coupled model's axial force EA (p′ + ½v′²), whose ½EAv′² reaches
/// a²/(4r²) ≈ 18 % of the Euler load at a = 4 mm (r the tube's radius of
/// gyration), follows the exact rod here. Measured: to 0.18 s ω within
/// 0.013 % of its peak, mid_defl within 0.09 %; to the bound ω within
/// 0.084 % and mid_defl within 0.79 %; flexcrank passes the bound at
/// 0.3077 s, Exudyn at 0.308 s. The criterion is 3 % in both to
/// the bound; to 0.18 s the bounds are tighter (0.5 % in mid_defl,
/// 0.1 % in ω, room for Exudyn's tolerance) and the crossings within
/// 2 ms (the deflection grows by 0.1 mm a millisecond there).
#[test]
#[ignore = "needs Exudyn in the peers' venv that tests/run prepares (tests/setup-ros)"]
fn a_saturated_run_follows_exudyn_to_the_small_strain_bound() {
    let text = exudyn(&[
        "--elements",
        "8",
        "--duration",
        "0.33",
        "--mt0",
        "2",
        "--mt1",
        "0",
        "--rel-tol",
        "1e-7",
        "--abs-tol",
        "1e-9",
    ]);
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (ct, cw, cd) = (col("t"), col("omega"), col("mid_defl"));
    let reference: Vec<[f64; 3]> = text
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [v[ct], v[cw], v[cd]]
        })
        .collect();
    let bound = 0.01 * 0.4;
    let exudyn_crossing = reference
        .iter()
        .find(|r| r[2].abs() > bound)
        .expect("Exudyn's rod passes the bound too")[0];

    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| {
            r.mesh.n_rod = 8;
            r.formulation = FormulationKind::Coupled;
            r.torque.mt0 = 2.0;
            r.torque.mt1 = 0.0;
        })
        .unwrap();
    let mut sim = Simulator::new(&cfg).unwrap();
    sim.set_envelope(Envelope {
        max_speed: f64::INFINITY,
        max_deflection: bound,
    });
    let mut ours = vec![[0.0, 0.0, 0.0]];
    let stop = loop {
        match sim.advance(100, 0.0) {
            Ok(s) => ours.push([s.time, s.omega, s.mid_defl]),
            Err(e) => break e,
        }
        assert!(ours.len() < reference.len(), "no trip within the run");
    };
    let StepError::OutOfRange {
        time,
        quantity: Quantity::MidDeflection,
        ..
    } = stop
    else {
        panic!("a clean trip at the bound, not {stop}")
    };
    // Largest differences over the first n samples, relative to Exudyn's
    // peaks there: (ω, mid_defl).
    let within = |n: usize| {
        let peak = |k: usize| {
            reference[..n]
                .iter()
                .map(|r| r[k].abs())
                .fold(0.0, f64::max)
        };
        let diff = |k: usize| {
            ours[..n]
                .iter()
                .zip(&reference[..n])
                .map(|(a, b)| (a[k] - b[k]).abs())
                .fold(0.0, f64::max)
        };
        for (a, b) in ours[..n].iter().zip(&reference[..n]) {
            assert!((a[0] - b[0]).abs() < 1e-9, "sample times {} {}", a[0], b[0]);
        }
        (diff(1) / peak(1), diff(2) / peak(2))
    };
    let (w_early, d_early) = within(181);
    let (w_whip, _) = within(251);
    let (w_all, d_all) = within(ours.len());
    eprintln!(
        "constant 2 N·m against Exudyn: to 0.18 s ω {w_early:.2e}, mid_defl {d_early:.2e} of \
         the peak; to 0.25 s ω {w_whip:.2e}; to the bound (flexcrank {time} s, Exudyn \
         {exudyn_crossing} s) ω {w_all:.2e}, mid_defl {d_all:.2e}"
    );
    assert!(d_early < 0.005 && w_early < 0.001, "{d_early} {w_early}");
    assert!(w_whip < 0.03, "{w_whip}");
    assert!(w_all < 0.03 && d_all < 0.03, "{w_all} {d_all}");
    assert!(
        (time - exudyn_crossing).abs() < 0.002,
        "{time} {exudyn_crossing}"
    );
}

/// The stability map's narrow unstable band against Exudyn's exact rod,
/// the crank's speed prescribed: the paper's mechanism with a 1.2-kg
/// slider and an 8-element rod, whose map (`flexcrank stability`) is
/// unstable at 280 rad/s (|μ| 1.16 measured) and stable at 270 and
/// 285 rad/s (|μ| 0.97), where the periodic response peaks at 3.0 and
/// 3.6 mm. Exudyn's crank is brought to speed as the map's spin-up brings
/// it, over two revolutions' time from rest (a velocity constraint), and
/// held for 0.6 s. Per revolution of time, the rod's largest |mid_defl|
/// after the tenth: measured at 270 rad/s 2.75–3.24 mm, at 285 rad/s
/// 3.58–3.66 mm, both about the map's orbit (the spin-up's ringing decays
/// by 3 % a revolution at the paper's damping); at 280 rad/s the peaks
/// grow from 3.2 mm to 4.9 mm, 1.29 times the map's orbit, until the
/// exact rod's nonlinearity holds them. The bounds: stable, every peak
/// after the tenth revolution within 15 % of the orbit's; unstable, a
/// peak past 1.2 times it.
///
/// Exudyn's absolute tolerance here is 10⁻⁶ N, not 10⁻⁹: with the crank
/// held from rest its first step's residual stalls above 10⁻⁹ N and the
/// solver stops at t = 0 (measured; the relative tolerance 10⁻⁷ still
/// governs once the rod is loaded).
#[test]
#[ignore = "needs Exudyn in the peers' venv that tests/run prepares (tests/setup-ros)"]
fn exudyns_rod_grows_where_the_map_says_unstable() {
    use flexcrank::study::stability::floquet;
    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| {
            r.mesh.n_rod = 8;
            r.formulation = FormulationKind::Coupled;
            r.slider.mass = 1.2;
        })
        .unwrap();
    for (speed, unstable) in [(270.0_f64, false), (280.0, true), (285.0, false)] {
        let map = floquet(&cfg, speed).unwrap();
        assert!(map.within_model && map.orbit_closed, "{map:?}");
        assert_eq!(map.unstable(), unstable, "{speed} rad/s: {map:?}");
        let period = std::f64::consts::TAU / speed;
        let text = exudyn(&[
            "--elements",
            "8",
            "--speed",
            &speed.to_string(),
            "--ramp",
            &(2.0 * period).to_string(),
            "--slider-mass",
            "1.2",
            "--duration",
            "0.6",
            "--rel-tol",
            "1e-7",
            "--abs-tol",
            "1e-6",
        ]);
        let mut peaks = Vec::new();
        for (t, _, d) in columns(&text) {
            let k = (t / period) as usize;
            if peaks.len() <= k {
                peaks.resize(k + 1, 0.0_f64);
            }
            peaks[k] = peaks[k].max(d.abs());
        }
        // Whole revolutions only.
        peaks.pop();
        let late = &peaks[10..];
        let ratio: Vec<f64> = late.iter().map(|p| p / map.peak_deflection).collect();
        let (low, high) = ratio
            .iter()
            .fold((f64::INFINITY, 0.0_f64), |(l, h), &r| (l.min(r), h.max(r)));
        eprintln!(
            "{speed} rad/s: map |μ| {:.3}, orbit {:.2} mm; Exudyn's peaks after the tenth \
             revolution {low:.3}–{high:.3} of it",
            map.largest,
            map.peak_deflection * 1e3
        );
        if unstable {
            assert!(high > 1.2, "{speed} rad/s: {ratio:?}");
        } else {
            assert!(low > 0.85 && high < 1.15, "{speed} rad/s: {ratio:?}");
        }
    }
}
