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

/// The tube of sample `index` within the spec's bands: outer then inner
/// diameter, drawn from the sample's own random stream (ChaCha8 keyed by
/// `seed`, stream `index`), so a sample's tube depends on the seed and its
/// index only, never on which other samples ran, in which order or on
/// which machine. The normal distribution's rejection loop draws from the
/// same stream.
///
/// # Errors
/// If the spec's sizes are outside the ISO 286 tables.
pub fn draw_tube(
    spec: &TubeSpec,
    seed: u64,
    index: u64,
    dist: Distribution,
) -> Result<Draw, SectionError> {
    let (o_lo, o_hi) = spec.outer_band_mm()?;
    let (i_lo, i_hi) = spec.inner_band_mm()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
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
    let outer_mm = one(o_lo, o_hi);
    let inner_mm = one(i_lo, i_hi);
    Ok(Draw { outer_mm, inner_mm })
}

/// The tubes of samples `indices` ([`draw_tube`] for each).
///
/// # Errors
/// If the spec's sizes are outside the ISO 286 tables.
pub fn draw_tubes(
    spec: &TubeSpec,
    indices: std::ops::Range<u64>,
    seed: u64,
    dist: Distribution,
) -> Result<Vec<Draw>, SectionError> {
    indices.map(|i| draw_tube(spec, seed, i, dist)).collect()
}

/// The result of one tolerance sample: one line of samples.csv (and of a
/// shard's rows.csv).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleRow {
    /// The sample's index in the study.
    pub index: u64,
    /// The drawn tube.
    pub tube: Tube,
    /// Largest |mid_defl|, m.
    pub peak: f64,
    /// Its time, s.
    pub t_peak: f64,
    /// First natural frequency at φ = 0, Hz.
    pub f1: f64,
}

/// samples.csv's column line.
pub const COLUMNS: &str = "sample,outer_diameter_mm,inner_diameter_mm,wall_mm,area_m2,second_moment_m4,peak_mid_defl_m,t_peak_s,f1_hz";

/// Why a row does not read back.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RowError {
    /// Another number of columns.
    #[error("{0} columns, not 9")]
    Columns(usize),
    /// A column that is not a number.
    #[error("column {column} ({text:?}) is not a number")]
    NotANumber {
        /// 1-based.
        column: usize,
        /// What is there.
        text: String,
    },
    /// The row of another sample.
    #[error("sample index {got} where {want} belongs")]
    Index {
        /// Found.
        got: String,
        /// Expected.
        want: u64,
    },
    /// Diameters that are no tube.
    #[error("the diameters are not a tube: {0}")]
    Tube(#[from] SectionError),
    /// Derived columns that do not follow from the diameters.
    #[error("wall, area or second moment is not what the diameters give")]
    Derived,
}

impl SampleRow {
    /// The CSV line: shortest round-trip numbers, so [`SampleRow::parse`]
    /// gives back the same bits.
    pub fn line(&self) -> String {
        let t = &self.tube;
        format!(
            "{},{},{},{},{:e},{:e},{:e},{},{}",
            self.index,
            t.outer_diameter_mm,
            t.inner_diameter_mm,
            t.wall_mm,
            t.area_m2,
            t.second_moment_m4,
            self.peak,
            self.t_peak,
            self.f1
        )
    }

    /// A line back, as sample `index`; the tube's derived columns must be
    /// what its diameters give, bit for bit.
    ///
    /// # Errors
    /// [`RowError`] naming what does not read.
    pub fn parse(line: &str, index: u64) -> Result<SampleRow, RowError> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 9 {
            return Err(RowError::Columns(f.len()));
        }
        let num = |k: usize| -> Result<f64, RowError> {
            f[k].parse::<f64>().map_err(|_| RowError::NotANumber {
                column: k + 1,
                text: f[k].to_string(),
            })
        };
        if f[0].parse::<u64>().ok() != Some(index) {
            return Err(RowError::Index {
                got: f[0].to_string(),
                want: index,
            });
        }
        let tube = Tube::new(num(1)?, num(2)?)?;
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
        if !(same(tube.wall_mm, num(3)?)
            && same(tube.area_m2, num(4)?)
            && same(tube.second_moment_m4, num(5)?))
        {
            return Err(RowError::Derived);
        }
        Ok(SampleRow {
            index,
            tube,
            peak: num(6)?,
            t_peak: num(7)?,
            f1: num(8)?,
        })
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

/// The least-squares fit y ≈ b₀ + b_o·D + b_i·d, accumulated one sample
/// at a time in index order (running means and co-moments, Welford's
/// update): no sample needs keeping, and the result depends only on the
/// samples and their order, so a merged study gets the bits an unsharded
/// one gets.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensitivityFit {
    n: f64,
    mo: f64,
    mi: f64,
    my: f64,
    soo: f64,
    sii: f64,
    soi: f64,
    soy: f64,
    siy: f64,
    syy: f64,
}

impl SensitivityFit {
    /// Adds a sample: its tube and its value.
    pub fn push(&mut self, d: &Draw, y: f64) {
        self.n += 1.0;
        let (a, b, c) = (d.outer_mm - self.mo, d.inner_mm - self.mi, y - self.my);
        self.mo += a / self.n;
        self.mi += b / self.n;
        self.my += c / self.n;
        let (a2, b2, c2) = (d.outer_mm - self.mo, d.inner_mm - self.mi, y - self.my);
        self.soo += a * a2;
        self.sii += b * b2;
        self.soi += a * b2;
        self.soy += a * c2;
        self.siy += b * c2;
        self.syy += c * c2;
    }

    /// The fit; `None` with fewer than four samples or diameters that do
    /// not vary independently.
    pub fn finish(&self) -> Option<Sensitivity> {
        if self.n < 4.0 {
            return None;
        }
        let det = self.soo * self.sii - self.soi * self.soi;
        if det.abs() <= 1e-12 * self.soo * self.sii || !det.is_finite() {
            return None;
        }
        let bo = (self.sii * self.soy - self.soi * self.siy) / det;
        let bi = (self.soo * self.siy - self.soi * self.soy) / det;
        // The residual sum of squares of a least-squares fit:
        // S_yy − b_o·S_oy − b_i·S_iy.
        let ss_res = (self.syy - bo * self.soy - bi * self.siy).max(0.0);
        let r2 = if self.syy > 0.0 {
            1.0 - ss_res / self.syy
        } else {
            1.0
        };
        Some(Sensitivity {
            outer: bo,
            inner: bi,
            r2,
        })
    }
}

/// Linear sensitivity y ≈ b₀ + b_o·D + b_i·d by least squares over the
/// samples ([`SensitivityFit`] over them in order). `None` with fewer
/// than four samples or diameters that do not vary independently.
pub fn sensitivity(draws: &[Draw], y: &[f64]) -> Option<Sensitivity> {
    if draws.len() != y.len() {
        return None;
    }
    let mut fit = SensitivityFit::default();
    for (d, &v) in draws.iter().zip(y) {
        fit.push(d, v);
    }
    fit.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::paper::paper_rod_spec;

    #[test]
    fn draws_are_reproducible_and_inside_the_band() {
        let spec = paper_rod_spec();
        for dist in [Distribution::Uniform, Distribution::TruncatedNormal] {
            let a = draw_tubes(&spec, 0..500, 7, dist).unwrap();
            let b = draw_tubes(&spec, 0..500, 7, dist).unwrap();
            let c = draw_tubes(&spec, 0..500, 8, dist).unwrap();
            assert_eq!(a, b);
            assert_ne!(a, c);
            // A sample's tube is its index's, whatever range it is drawn in.
            assert_eq!(draw_tubes(&spec, 123..130, 7, dist).unwrap(), a[123..130]);
            assert_ne!(a[0], a[1]);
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

    /// A row reads back as the same bits, and a row that was edited does
    /// not read at all.
    #[test]
    fn rows_read_back_bit_for_bit() {
        let draws =
            draw_tubes(&paper_rod_spec(), 0..200, 9, Distribution::TruncatedNormal).unwrap();
        for (i, d) in draws.iter().enumerate() {
            let r = SampleRow {
                index: i as u64,
                tube: Tube::new(d.outer_mm, d.inner_mm).unwrap(),
                peak: d.outer_mm * 1.234_567e-7,
                t_peak: d.inner_mm / 7.0,
                f1: 237.0 + d.outer_mm.fract(),
            };
            let back = SampleRow::parse(&r.line(), i as u64).unwrap();
            assert_eq!(back, r);
            assert_eq!(back.peak.to_bits(), r.peak.to_bits());
        }
        // black_box: at run time, as a study computes it (LLVM may fold
        // `powi` of constants to other bits than the run-time loop gives).
        let r = SampleRow {
            index: 3,
            tube: Tube::new(std::hint::black_box(15.95), std::hint::black_box(10.05)).unwrap(),
            peak: 4e-6,
            t_peak: 0.5,
            f1: 237.8,
        };
        let line = r.line();
        assert!(matches!(
            SampleRow::parse(&line, 4),
            Err(RowError::Index { .. })
        ));
        let edited = line.replacen("15.95", "15.96", 1);
        assert_eq!(SampleRow::parse(&edited, 3), Err(RowError::Derived));
        let mut fields: Vec<&str> = line.split(',').collect();
        fields[7] = "x";
        let got = SampleRow::parse(&fields.join(","), 3);
        assert!(
            matches!(got, Err(RowError::NotANumber { column: 8, .. })),
            "{got:?} from {}",
            fields.join(",")
        );
        assert_eq!(SampleRow::parse("1,2", 1), Err(RowError::Columns(2)));
        assert_eq!(COLUMNS.split(',').count(), 9);
    }

    /// Least squares recovers an exact linear law.
    #[test]
    fn sensitivity_recovers_a_linear_law() {
        let draws = draw_tubes(&paper_rod_spec(), 0..50, 3, Distribution::Uniform).unwrap();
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

    /// The running fit agrees with the two-pass normal equations on noisy
    /// data (the textbook route, written out here), to rounding: 1e-9
    /// relative, far above the ~1e-13 the two accumulate differently.
    #[test]
    fn running_fit_matches_the_two_pass_fit() {
        let draws = draw_tubes(&paper_rod_spec(), 0..400, 5, Distribution::Uniform).unwrap();
        let y: Vec<f64> = draws
            .iter()
            .enumerate()
            .map(|(k, d)| {
                3.0 + 1.5 * d.outer_mm - 0.5 * d.inner_mm
                    + 0.01 * ((k * 7919 % 101) as f64 - 50.0) / 50.0
            })
            .collect();
        let n = y.len() as f64;
        let m = |f: &dyn Fn(usize) -> f64| (0..y.len()).map(f).sum::<f64>() / n;
        let (mo, mi, my) = (
            m(&|k| draws[k].outer_mm),
            m(&|k| draws[k].inner_mm),
            m(&|k| y[k]),
        );
        let s = |f: &dyn Fn(usize) -> f64| (0..y.len()).map(f).sum::<f64>();
        let soo = s(&|k| (draws[k].outer_mm - mo).powi(2));
        let sii = s(&|k| (draws[k].inner_mm - mi).powi(2));
        let soi = s(&|k| (draws[k].outer_mm - mo) * (draws[k].inner_mm - mi));
        let soy = s(&|k| (draws[k].outer_mm - mo) * (y[k] - my));
        let siy = s(&|k| (draws[k].inner_mm - mi) * (y[k] - my));
        let det = soo * sii - soi * soi;
        let (bo, bi) = ((sii * soy - soi * siy) / det, (soo * siy - soi * soy) / det);
        let ss_res = s(&|k| {
            (y[k] - my - bo * (draws[k].outer_mm - mo) - bi * (draws[k].inner_mm - mi)).powi(2)
        });
        let ss_tot = s(&|k| (y[k] - my).powi(2));
        let fit = sensitivity(&draws, &y).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-12);
        assert!(
            close(fit.outer, bo) && close(fit.inner, bi),
            "{fit:?} vs {bo} {bi}"
        );
        assert!(
            close(1.0 - fit.r2, ss_res / ss_tot),
            "{fit:?} vs {}",
            1.0 - ss_res / ss_tot
        );
        assert!(fit.r2 < 0.999, "the noise shows: {fit:?}");
    }
}
