//! Studies on top of the simulator: the paper's Table 1 recomputed, single
//! runs summarised, and Monte-Carlo sampling of the rod's tolerance band.
//! No I/O here; the command line writes the files.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::Config;
use crate::fem::band::NotPositiveDefinite;
use crate::section::{SectionError, Tube, TubeSpec};
use crate::sim::{Model, Simulator, State, StepError};

/// Table 1 of the paper: (area m², second moment m⁴) per section.
pub const TABLE1_CRANK: (f64, f64) = (1.107e-3, 1.775e-7);
/// Table 1, connecting rod, minimal value.
pub const TABLE1_ROD_MIN: (f64, f64) = (1.169e-4, 2.584e-9);
/// Table 1, connecting rod, maximal value.
pub const TABLE1_ROD_MAX: (f64, f64) = (1.225e-4, 2.726e-9);

/// The paper's rod tolerance: Ø16 IT11 outside, Ø10 IT12 inside (section 3).
pub fn paper_rod_spec() -> TubeSpec {
    TubeSpec {
        outer_mm: 16.0,
        inner_mm: 10.0,
        outer_grade: crate::section::Grade::new(11).expect("IT11 exists"),
        inner_grade: crate::section::Grade::new(12).expect("IT12 exists"),
    }
}

/// The tube with a given area and second moment: from A = π(D² − d²)/4 and
/// I/A = (D² + d²)/16. (The paper gives the crank's A and I but not its
/// diameters.)
///
/// # Errors
/// If no tube has these values (I/A too small for A).
pub fn tube_from_properties(area: f64, second_moment: f64) -> Result<Tube, SectionError> {
    let diff = 4.0 * area / std::f64::consts::PI; // D² − d², m²
    let sum = 16.0 * second_moment / area; // D² + d², m²
    let outer = ((sum + diff) / 2.0).sqrt() * 1e3;
    let inner2 = (sum - diff) / 2.0;
    let inner = if inner2 > 0.0 {
        inner2.sqrt() * 1e3
    } else {
        -1.0
    };
    Tube::new(outer, inner)
}

/// One row of the recomputed Table 1.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Table1Row {
    /// Which section.
    pub name: &'static str,
    /// The tube the row is computed for.
    pub tube: Tube,
    /// Area and second moment printed in Table 1.
    pub paper: (f64, f64),
    /// (computed − paper)/paper for A and I.
    pub rel_diff: (f64, f64),
    /// How the diameters were obtained.
    pub note: &'static str,
}

/// Table 1 recomputed: the crank (nominal; diameters inferred from the
/// paper's A and I, which it reproduces by construction) and the rod at
/// minimal and maximal stiffness from ISO 286.
///
/// # Errors
/// Only if the tolerance tables were broken.
pub fn table1() -> Result<Vec<Table1Row>, SectionError> {
    let rod = paper_rod_spec().evaluate()?;
    let crank = tube_from_properties(TABLE1_CRANK.0, TABLE1_CRANK.1)?;
    let row = |name, tube: Tube, paper: (f64, f64), note| Table1Row {
        name,
        tube,
        paper,
        rel_diff: (
            (tube.area_m2 - paper.0) / paper.0,
            (tube.second_moment_m4 - paper.1) / paper.1,
        ),
        note,
    };
    Ok(vec![
        row(
            "crank (nominal)",
            crank,
            TABLE1_CRANK,
            "diameters inferred from Table 1's A and I (not given in the paper)",
        ),
        row(
            "rod (minimal stiffness)",
            rod.min_stiffness,
            TABLE1_ROD_MIN,
            "Ø16 h11 at its minimum, Ø10 H12 at its maximum (ISO 286)",
        ),
        row(
            "rod (maximal stiffness)",
            rod.max_stiffness,
            TABLE1_ROD_MAX,
            "Ø16 and Ø10 nominal (the zero deviations of h and H)",
        ),
    ])
}

/// The config with the rod's area and second moment taken from a tube.
pub fn with_rod_tube(config: &Config, tube: &Tube) -> Config {
    let mut c = config.clone();
    c.rod.area = tube.area_m2;
    c.rod.second_moment = tube.second_moment_m4;
    c
}

/// What one run produced, beyond its trace.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RunSummary {
    /// Steps taken.
    pub steps: u64,
    /// Largest |mid_defl| over every step, m.
    pub peak_mid_defl: f64,
    /// Time of that peak, s.
    pub t_peak: f64,
    /// Signed mid_defl at the peak, m.
    pub mid_defl_at_peak: f64,
    /// Crank speed at the end, rad/s.
    pub omega_end: f64,
    /// Largest crank speed, rad/s.
    pub omega_max: f64,
    /// Crank angle at the end, rad.
    pub phi_end: f64,
}

/// Why a study run failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// The simulator could not start.
    #[error("cannot start the simulator: {0}")]
    Start(#[from] NotPositiveDefinite),
    /// A step failed.
    #[error(transparent)]
    Step(#[from] StepError),
}

/// Runs `steps` steps from the initial state with zero supplied torque,
/// calling `each` after every step (and once for the initial state).
///
/// # Errors
/// [`RunError`] if the simulator cannot start or a step fails.
pub fn run(
    config: &Config,
    steps: u64,
    mut each: impl FnMut(&State),
) -> Result<RunSummary, RunError> {
    let mut sim = Simulator::new(config)?;
    each(sim.state());
    let mut out = RunSummary {
        steps,
        peak_mid_defl: 0.0,
        t_peak: 0.0,
        mid_defl_at_peak: 0.0,
        omega_end: sim.state().omega,
        omega_max: sim.state().omega.abs(),
        phi_end: sim.state().phi,
    };
    for _ in 0..steps {
        let s = sim.step(0.0)?;
        if s.mid_defl.abs() > out.peak_mid_defl {
            out.peak_mid_defl = s.mid_defl.abs();
            out.t_peak = s.time;
            out.mid_defl_at_peak = s.mid_defl;
        }
        out.omega_max = out.omega_max.max(s.omega.abs());
        out.omega_end = s.omega;
        out.phi_end = s.phi;
        each(s);
    }
    Ok(out)
}

/// The first natural frequency (Hz) of a config's mechanism at φ = 0.
///
/// # Errors
/// If the modal analysis fails.
pub fn first_frequency(config: &Config) -> Result<f64, crate::solver::modes::ModesError> {
    Ok(Model::new(config).modes(0.0)?[0].frequency_hz)
}

/// How tolerance samples are drawn within each diameter's band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distribution {
    /// Uniform over the band.
    Uniform,
    /// Normal, centred on the band's middle with σ = band / 6 (the band is
    /// ±3σ, the usual process-capability assumption), truncated to the band.
    TruncatedNormal,
}

/// A drawn tube: the two diameters, mm.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Draw {
    /// Outer diameter, mm.
    pub outer_mm: f64,
    /// Inner diameter, mm.
    pub inner_mm: f64,
}

/// Draws `n` tubes within the spec's bands, deterministically for `seed`
/// (ChaCha8; outer then inner diameter for each sample).
///
/// # Errors
/// If the spec's sizes are outside the ISO 286 tables.
pub fn draw_tubes(
    spec: &TubeSpec,
    n: usize,
    seed: u64,
    dist: Distribution,
) -> Result<Vec<Draw>, SectionError> {
    let (o_lo, o_hi) = spec.outer_band_mm()?;
    let (i_lo, i_hi) = spec.inner_band_mm()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut one = |lo: f64, hi: f64| -> f64 {
        match dist {
            Distribution::Uniform => lo + (hi - lo) * rng.random::<f64>(),
            Distribution::TruncatedNormal => {
                let (mid, sigma) = (0.5 * (lo + hi), (hi - lo) / 6.0);
                loop {
                    // Box-Muller; rejection keeps the draw inside the band
                    // (accepts 99.7 % of the time).
                    let u1: f64 = 1.0 - rng.random::<f64>();
                    let u2: f64 = rng.random::<f64>();
                    let z = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
                    let x = mid + sigma * z;
                    if (lo..=hi).contains(&x) {
                        return x;
                    }
                }
            }
        }
    };
    Ok((0..n)
        .map(|_| Draw {
            outer_mm: one(o_lo, o_hi),
            inner_mm: one(i_lo, i_hi),
        })
        .collect())
}

/// Summary statistics of a sample.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stats {
    /// Smallest value.
    pub min: f64,
    /// 5th percentile.
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest value.
    pub max: f64,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1).
    pub std: f64,
}

/// Percentile of sorted data by linear interpolation between order
/// statistics (the "type 7" rule of R and numpy's default).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = (sorted.len() - 1) as f64 * p / 100.0;
    let (lo, frac) = (h.floor() as usize, h - h.floor());
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + frac * (sorted[hi] - sorted[lo])
}

/// Statistics of `values` (NaN-free).
pub fn stats(values: &[f64]) -> Stats {
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len() as f64;
    let mean = s.iter().sum::<f64>() / n;
    let var = if s.len() > 1 {
        s.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    Stats {
        min: s.first().copied().unwrap_or(f64::NAN),
        p5: percentile(&s, 5.0),
        p50: percentile(&s, 50.0),
        p95: percentile(&s, 95.0),
        max: s.last().copied().unwrap_or(f64::NAN),
        mean,
        std: var.sqrt(),
    }
}

/// A linear fit y ≈ b₀ + b_o·D + b_i·d.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Sensitivity {
    /// ∂y/∂D (outer diameter), per mm.
    pub outer: f64,
    /// ∂y/∂d (inner diameter), per mm.
    pub inner: f64,
    /// Coefficient of determination R² of the fit (1: y is linear in D, d).
    pub r2: f64,
}

/// Linear sensitivity y ≈ b₀ + b_o·D + b_i·d by least squares over the
/// samples. `None` with fewer than four samples or diameters that do not
/// vary independently.
pub fn sensitivity(draws: &[Draw], y: &[f64]) -> Option<Sensitivity> {
    if draws.len() < 4 || draws.len() != y.len() {
        return None;
    }
    let n = draws.len() as f64;
    let mo = draws.iter().map(|d| d.outer_mm).sum::<f64>() / n;
    let mi = draws.iter().map(|d| d.inner_mm).sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let (mut soo, mut sii, mut soi, mut soy, mut siy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (d, &v) in draws.iter().zip(y) {
        let (a, b, c) = (d.outer_mm - mo, d.inner_mm - mi, v - my);
        soo += a * a;
        sii += b * b;
        soi += a * b;
        soy += a * c;
        siy += b * c;
    }
    let det = soo * sii - soi * soi;
    if det.abs() <= 1e-12 * soo * sii || !det.is_finite() {
        return None;
    }
    let (bo, bi) = ((sii * soy - soi * siy) / det, (soo * siy - soi * soy) / det);
    let (mut ss_res, mut ss_tot) = (0.0, 0.0);
    for (d, &v) in draws.iter().zip(y) {
        let fit = my + bo * (d.outer_mm - mo) + bi * (d.inner_mm - mi);
        ss_res += (v - fit).powi(2);
        ss_tot += (v - my).powi(2);
    }
    let r2 = if ss_tot > 0.0 {
        1.0 - ss_res / ss_tot
    } else {
        1.0
    };
    Some(Sensitivity {
        outer: bo,
        inner: bi,
        r2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crank_tube_reproduces_table_1() {
        let t = tube_from_properties(TABLE1_CRANK.0, TABLE1_CRANK.1).unwrap();
        assert!((t.area_m2 - TABLE1_CRANK.0).abs() < 1e-12 * TABLE1_CRANK.0);
        assert!((t.second_moment_m4 - TABLE1_CRANK.1).abs() < 1e-12 * TABLE1_CRANK.1);
        assert!((t.outer_diameter_mm - 44.58).abs() < 0.01, "{t:?}");
        assert!((t.inner_diameter_mm - 24.04).abs() < 0.01, "{t:?}");
    }

    /// Table 1 from ISO 286: walls 3.00 / 2.87 mm; A and I from the
    /// closed-form tube formulas, against Table 1's printed values.
    #[test]
    fn table1_rows() {
        let rows = table1().unwrap();
        let (min, max) = (&rows[1], &rows[2]);
        assert!((min.tube.wall_mm - 2.87).abs() < 1e-12);
        assert!((max.tube.wall_mm - 3.00).abs() < 1e-12);
        // π/4 (15.89² − 10.15²) mm² and π/64 (15.89⁴ − 10.15⁴) mm⁴
        let a = std::f64::consts::PI / 4.0 * (15.89f64.powi(2) - 10.15f64.powi(2)) * 1e-6;
        let i = std::f64::consts::PI / 64.0 * (15.89f64.powi(4) - 10.15f64.powi(4)) * 1e-12;
        assert!((min.tube.area_m2 - a).abs() < 1e-15);
        assert!((min.tube.second_moment_m4 - i).abs() < 1e-20);
        // The stiff tube matches Table 1 to its 4 printed digits; the
        // flexible one is 0.42 % and 0.94 % above the printed values.
        assert!(max.rel_diff.0.abs() < 5e-4 && max.rel_diff.1.abs() < 5e-4);
        assert!((min.rel_diff.0 - 0.0042).abs() < 5e-4, "{:?}", min.rel_diff);
        assert!((min.rel_diff.1 - 0.0094).abs() < 5e-4, "{:?}", min.rel_diff);
    }

    #[test]
    fn draws_are_reproducible_and_inside_the_band() {
        let spec = paper_rod_spec();
        for dist in [Distribution::Uniform, Distribution::TruncatedNormal] {
            let a = draw_tubes(&spec, 500, 7, dist).unwrap();
            let b = draw_tubes(&spec, 500, 7, dist).unwrap();
            let c = draw_tubes(&spec, 500, 8, dist).unwrap();
            assert_eq!(a, b);
            assert_ne!(a, c);
            for d in &a {
                assert!((15.89..=16.0).contains(&d.outer_mm), "{d:?}");
                assert!((10.0..=10.15).contains(&d.inner_mm), "{d:?}");
            }
            // Mean at the band's middle: standard error 0.11/√(12·500) ≈ 1.4e-3 mm
            // uniform; 5 standard errors.
            let mo = a.iter().map(|d| d.outer_mm).sum::<f64>() / 500.0;
            assert!((mo - 15.945).abs() < 7e-3, "{mo}");
            // Spread: uniform σ = 0.11/√12 = 0.0318; truncated normal ≈ 0.11/6 = 0.0183.
            let s = stats(&a.iter().map(|d| d.outer_mm).collect::<Vec<_>>()).std;
            let want = match dist {
                Distribution::Uniform => 0.11 / 12f64.sqrt(),
                Distribution::TruncatedNormal => 0.11 / 6.0 * 0.986, // truncation at ±3σ
            };
            assert!((s - want).abs() < 0.1 * want, "{dist:?}: {s} vs {want}");
        }
    }

    #[test]
    fn percentiles_follow_the_interpolation_rule() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&v, 50.0), 3.0);
        assert_eq!(percentile(&v, 25.0), 2.0);
        assert!((percentile(&v, 5.0) - 1.2).abs() < 1e-15);
        let s = stats(&v);
        assert_eq!((s.min, s.max, s.mean), (1.0, 5.0, 3.0));
        assert!((s.std - 2.5f64.sqrt()).abs() < 1e-15);
    }

    /// Least squares recovers an exact linear law.
    #[test]
    fn sensitivity_recovers_a_linear_law() {
        let draws = draw_tubes(&paper_rod_spec(), 50, 3, Distribution::Uniform).unwrap();
        let y: Vec<f64> = draws
            .iter()
            .map(|d| 4.0 - 2.5 * d.outer_mm + 7.0 * d.inner_mm)
            .collect();
        let fit = sensitivity(&draws, &y).unwrap();
        assert!(
            (fit.outer + 2.5).abs() < 1e-8 && (fit.inner - 7.0).abs() < 1e-8,
            "{fit:?}"
        );
        assert!((fit.r2 - 1.0).abs() < 1e-12);
    }

    /// The first mode is the rod's bending mode, f₁ ∝ √(EI/ρA) ∝ √(D² + d²)
    /// for a tube, so ∂f₁/∂D = f₁·D/(D² + d²) and ∂f₁/∂d = f₁·d/(D² + d²)
    /// (10.7 and 6.7 Hz/mm at Ø16/Ø10). The mechanism's sensitivities from
    /// sampling the band must agree within 3 % (the rod is not exactly
    /// pinned-pinned: the crank and the slider mass shift f₁ by 0.3 %).
    #[test]
    fn first_frequency_sensitivity_follows_beam_theory() {
        let spec = paper_rod_spec();
        let draws = draw_tubes(&spec, 30, 5, Distribution::Uniform).unwrap();
        let base = Config::paper_max_stiffness();
        let f1: Vec<f64> = draws
            .iter()
            .map(|d| {
                let tube = Tube::new(d.outer_mm, d.inner_mm).unwrap();
                first_frequency(&with_rod_tube(&base, &tube)).unwrap()
            })
            .collect();
        let fit = sensitivity(&draws, &f1).unwrap();
        let f = first_frequency(&base).unwrap();
        let (dd, di) = (16.0, 10.0);
        let (want_o, want_i) = (f * dd / (dd * dd + di * di), f * di / (dd * dd + di * di));
        assert!(
            (fit.outer - want_o).abs() < 0.03 * want_o,
            "{fit:?} vs {want_o}"
        );
        assert!(
            (fit.inner - want_i).abs() < 0.03 * want_i,
            "{fit:?} vs {want_i}"
        );
        assert!(fit.r2 > 0.999, "{fit:?}");
    }
}
