//! Monte-Carlo sampling of the connecting rod's tolerance band and the
//! linear sensitivity of a result to each diameter.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::model::{InvalidConfig, ModelConfig};
use crate::section::{SectionError, Tube, TubeSpec};

/// The config with the rod's area and second moment taken from a tube.
///
/// # Errors
/// [`InvalidConfig`] if the tube's values break a rule (a degenerate tube).
pub fn with_rod_tube(config: &ModelConfig, tube: &Tube) -> Result<ModelConfig, InvalidConfig> {
    config.edited(|r| {
        r.rod.area = tube.area_m2;
        r.rod.second_moment = tube.second_moment_m4;
    })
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
    use crate::study::paper::paper_rod_spec;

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
            let s = crate::stats::summarize(&a.iter().map(|d| d.outer_mm).collect::<Vec<_>>()).std;
            let want = match dist {
                Distribution::Uniform => 0.11 / 12f64.sqrt(),
                Distribution::TruncatedNormal => 0.11 / 6.0 * 0.986, // truncation at ±3σ
            };
            assert!((s - want).abs() < 0.1 * want, "{dist:?}: {s} vs {want}");
        }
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
}
