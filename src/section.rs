//! Tube cross-sections and ISO 286 machining tolerances.
//!
//! The paper's connecting rod is a tube with nominal outer diameter `D` and
//! inner diameter `d`. Its area and second moment of area are
//!
//! ```text
//! A = π (D² − d²) / 4,        I = π (D⁴ − d⁴) / 64.
//! ```
//!
//! Machining tolerances follow ISO 286-1: the outer surface is toleranced as
//! a shaft in position `h` (upper deviation 0, lower deviation −IT), the bore
//! as a hole in position `H` (lower deviation 0, upper deviation +IT), where
//! IT is the standard tolerance of the grade for the nominal size range.
//! The stiffest tube the tolerance admits has the largest outer and the
//! smallest inner diameter (both nominal); the most flexible one has the
//! smallest outer (`D − IT_D`) and the largest inner diameter (`d + IT_d`).
//! For the paper's example (Ø16 h11, Ø10 H12) this gives walls of
//! (16 − 10)/2 = 3.00 mm and (15.89 − 10.15)/2 = 2.87 mm.

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use serde::Serialize;

/// Upper limits (mm, inclusive) of the ISO 286-1 nominal size ranges up to
/// 500 mm; the first range is "up to and including 3 mm".
const SIZE_LIMITS_MM: [f64; 13] = [
    3.0, 6.0, 10.0, 18.0, 30.0, 50.0, 80.0, 120.0, 180.0, 250.0, 315.0, 400.0, 500.0,
];

/// Lower limits (mm, exclusive) of the same ranges.
const SIZE_LOWER_MM: [f64; 13] = [
    0.0, 3.0, 6.0, 10.0, 18.0, 30.0, 50.0, 80.0, 120.0, 180.0, 250.0, 315.0, 400.0,
];

/// ISO 286-1:2010 Table 1, standard tolerance values in micrometres, grades
/// IT1 to IT18 (columns), for the size ranges of [`SIZE_LIMITS_MM`] (rows).
const IT_TABLE_UM: [[f64; 18]; 13] = [
    [
        0.8, 1.2, 2.0, 3.0, 4.0, 6.0, 10.0, 14.0, 25.0, 40.0, 60.0, 100.0, 140.0, 250.0, 400.0,
        600.0, 1000.0, 1400.0,
    ],
    [
        1.0, 1.5, 2.5, 4.0, 5.0, 8.0, 12.0, 18.0, 30.0, 48.0, 75.0, 120.0, 180.0, 300.0, 480.0,
        750.0, 1200.0, 1800.0,
    ],
    [
        1.0, 1.5, 2.5, 4.0, 6.0, 9.0, 15.0, 22.0, 36.0, 58.0, 90.0, 150.0, 220.0, 360.0, 580.0,
        900.0, 1500.0, 2200.0,
    ],
    [
        1.2, 2.0, 3.0, 5.0, 8.0, 11.0, 18.0, 27.0, 43.0, 70.0, 110.0, 180.0, 270.0, 430.0, 700.0,
        1100.0, 1800.0, 2700.0,
    ],
    [
        1.5, 2.5, 4.0, 6.0, 9.0, 13.0, 21.0, 33.0, 52.0, 84.0, 130.0, 210.0, 330.0, 520.0, 840.0,
        1300.0, 2100.0, 3300.0,
    ],
    [
        1.5, 2.5, 4.0, 7.0, 11.0, 16.0, 25.0, 39.0, 62.0, 100.0, 160.0, 250.0, 390.0, 620.0,
        1000.0, 1600.0, 2500.0, 3900.0,
    ],
    [
        2.0, 3.0, 5.0, 8.0, 13.0, 19.0, 30.0, 46.0, 74.0, 120.0, 190.0, 300.0, 460.0, 740.0,
        1200.0, 1900.0, 3000.0, 4600.0,
    ],
    [
        2.5, 4.0, 6.0, 10.0, 15.0, 22.0, 35.0, 54.0, 87.0, 140.0, 220.0, 350.0, 540.0, 870.0,
        1400.0, 2200.0, 3500.0, 5400.0,
    ],
    [
        3.5, 5.0, 8.0, 12.0, 18.0, 25.0, 40.0, 63.0, 100.0, 160.0, 250.0, 400.0, 630.0, 1000.0,
        1600.0, 2500.0, 4000.0, 6300.0,
    ],
    [
        4.5, 7.0, 10.0, 14.0, 20.0, 29.0, 46.0, 72.0, 115.0, 185.0, 290.0, 460.0, 720.0, 1150.0,
        1850.0, 2900.0, 4600.0, 7200.0,
    ],
    [
        6.0, 8.0, 12.0, 16.0, 23.0, 32.0, 52.0, 81.0, 130.0, 210.0, 320.0, 520.0, 810.0, 1300.0,
        2100.0, 3200.0, 5200.0, 8100.0,
    ],
    [
        7.0, 9.0, 13.0, 18.0, 25.0, 36.0, 57.0, 89.0, 140.0, 230.0, 360.0, 570.0, 890.0, 1400.0,
        2300.0, 3600.0, 5700.0, 8900.0,
    ],
    [
        8.0, 10.0, 15.0, 20.0, 27.0, 40.0, 63.0, 97.0, 155.0, 250.0, 400.0, 630.0, 970.0, 1550.0,
        2500.0, 4000.0, 6300.0, 9700.0,
    ],
];

/// Errors from section and tolerance computations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SectionError {
    /// The grade text is not of the form `IT1` .. `IT18`.
    #[error("tolerance grade `{0}` is not one of IT1 .. IT18")]
    BadGrade(String),
    /// The nominal size is outside the ISO 286-1 ranges this table covers.
    #[error(
        "nominal size {size_mm} mm is outside the ISO 286 ranges covered here (0 < size <= 500 mm)"
    )]
    SizeOutOfRange {
        /// The size asked for, mm.
        size_mm: f64,
    },
    /// The diameters do not describe a tube.
    #[error("outer diameter {outer_mm} mm must be larger than inner diameter {inner_mm} mm, and the inner diameter must be >= 0")]
    NotATube {
        /// Outer diameter, mm.
        outer_mm: f64,
        /// Inner diameter, mm.
        inner_mm: f64,
    },
    /// An area or second moment that is not finite and positive.
    #[error("a section needs a finite, positive area and second moment (got {area} m², {second_moment} m⁴)")]
    NotASection {
        /// Area, m².
        area: f64,
        /// Second moment, m⁴.
        second_moment: f64,
    },
    /// The tolerance band is so wide that the thinnest tube has no wall left.
    #[error("tolerances leave no wall: the thinnest tube would be Ø{outer_mm} / Ø{inner_mm} mm")]
    NoWallLeft {
        /// Smallest outer diameter, mm.
        outer_mm: f64,
        /// Largest inner diameter, mm.
        inner_mm: f64,
    },
}

/// An ISO 286 standard tolerance grade, IT1 to IT18.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grade(u8);

impl Grade {
    /// The grade number `n` of ITn.
    ///
    /// # Errors
    /// [`SectionError::BadGrade`] unless `1 <= n <= 18`.
    pub fn new(n: u8) -> Result<Self, SectionError> {
        if (1..=18).contains(&n) {
            Ok(Grade(n))
        } else {
            Err(SectionError::BadGrade(format!("IT{n}")))
        }
    }

    /// The grade number.
    pub fn number(self) -> u8 {
        self.0
    }

    /// The standard tolerance of this grade for a nominal size, in mm.
    ///
    /// # Errors
    /// [`SectionError::SizeOutOfRange`] for sizes outside (0, 500] mm.
    pub fn tolerance_mm(self, size_mm: f64) -> Result<f64, SectionError> {
        let row = size_range_index(size_mm)?;
        Ok(IT_TABLE_UM[row][usize::from(self.0 - 1)] * 1e-3)
    }
}

impl FromStr for Grade {
    type Err = SectionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        let digits = t
            .strip_prefix("IT")
            .or_else(|| t.strip_prefix("it"))
            .unwrap_or(t);
        digits
            .parse::<u8>()
            .ok()
            .and_then(|n| Grade::new(n).ok())
            .ok_or_else(|| SectionError::BadGrade(s.to_string()))
    }
}

impl fmt::Display for Grade {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "IT{}", self.0)
    }
}

/// Index of the ISO 286-1 size range holding `size_mm`.
fn size_range_index(size_mm: f64) -> Result<usize, SectionError> {
    if !(size_mm > 0.0 && size_mm <= 500.0) {
        return Err(SectionError::SizeOutOfRange { size_mm });
    }
    Ok(SIZE_LIMITS_MM
        .iter()
        .position(|&upper| size_mm <= upper)
        .unwrap_or(SIZE_LIMITS_MM.len() - 1))
}

/// The geometric mean diameter ISO 286-1 uses for a size range, mm
/// (the first range is taken as 1 to 3 mm, as the standard does).
pub fn range_geometric_mean_mm(size_mm: f64) -> Result<f64, SectionError> {
    let row = size_range_index(size_mm)?;
    let lower = SIZE_LOWER_MM[row].max(1.0);
    Ok((lower * SIZE_LIMITS_MM[row]).sqrt())
}

/// A tube cross-section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tube {
    /// Outer diameter, mm.
    pub outer_diameter_mm: f64,
    /// Inner diameter, mm (0 for a solid bar).
    pub inner_diameter_mm: f64,
    /// Wall thickness, mm.
    pub wall_mm: f64,
    /// Cross-section area, m².
    pub area_m2: f64,
    /// Second moment of area about a diameter, m⁴.
    pub second_moment_m4: f64,
}

impl Tube {
    /// The tube of the given diameters (mm).
    ///
    /// # Errors
    /// [`SectionError::NotATube`] unless `outer > inner >= 0` (both finite).
    pub fn new(outer_mm: f64, inner_mm: f64) -> Result<Self, SectionError> {
        if !(outer_mm.is_finite() && inner_mm.is_finite() && inner_mm >= 0.0 && outer_mm > inner_mm)
        {
            return Err(SectionError::NotATube { outer_mm, inner_mm });
        }
        let (dm, di) = (outer_mm * 1e-3, inner_mm * 1e-3);
        Ok(Tube {
            outer_diameter_mm: outer_mm,
            inner_diameter_mm: inner_mm,
            wall_mm: (outer_mm - inner_mm) / 2.0,
            area_m2: PI * (dm * dm - di * di) / 4.0,
            second_moment_m4: PI * (dm.powi(4) - di.powi(4)) / 64.0,
        })
    }
}

impl Tube {
    /// The tube that has area `area` (m²) and second moment `second_moment`
    /// (m⁴): from A = π(D² − d²)/4 and I = A(D² + d²)/16,
    ///
    /// ```text
    /// D² = 8I/A + 2A/π,      d² = 8I/A − 2A/π.
    /// ```
    ///
    /// A section more compact than a solid round bar (I < A²/4π, d² < 0)
    /// is drawn as the solid bar of its area. Used to size the links'
    /// pictures (the engine needs only A and I).
    ///
    /// # Errors
    /// [`SectionError::NotASection`] unless both are finite and positive.
    pub fn from_section(area: f64, second_moment: f64) -> Result<Self, SectionError> {
        if !(area.is_finite() && second_moment.is_finite() && area > 0.0 && second_moment > 0.0) {
            return Err(SectionError::NotASection {
                area,
                second_moment,
            });
        }
        let (sum, diff) = (8.0 * second_moment / area, 2.0 * area / PI);
        if sum <= diff {
            return Tube::new((4.0 * area / PI).sqrt() * 1e3, 0.0);
        }
        Tube::new((sum + diff).sqrt() * 1e3, (sum - diff).sqrt() * 1e3)
    }
}

/// A nominal tube and the two extreme tubes its ISO 286 tolerances admit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ToleratedTube {
    /// Nominal diameters.
    pub nominal: Tube,
    /// Smallest outer diameter (h: −IT) and largest bore (H: +IT).
    pub min_stiffness: Tube,
    /// Largest outer diameter and smallest bore: the nominal ones, since
    /// h shafts and H holes have their zero deviation on the nominal size.
    pub max_stiffness: Tube,
}

/// Tolerance specification of a tube: nominal diameters and grades.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TubeSpec {
    /// Nominal outer diameter, mm (toleranced as a shaft `h`).
    pub outer_mm: f64,
    /// Nominal inner diameter, mm (toleranced as a hole `H`).
    pub inner_mm: f64,
    /// Grade of the outer diameter.
    pub outer_grade: Grade,
    /// Grade of the inner diameter.
    pub inner_grade: Grade,
}

impl TubeSpec {
    /// The tolerance band of the outer diameter, `(min, max)` in mm.
    ///
    /// # Errors
    /// [`SectionError::SizeOutOfRange`] outside the table.
    pub fn outer_band_mm(&self) -> Result<(f64, f64), SectionError> {
        let it = self.outer_grade.tolerance_mm(self.outer_mm)?;
        Ok((self.outer_mm - it, self.outer_mm))
    }

    /// The tolerance band of the inner diameter, `(min, max)` in mm.
    ///
    /// # Errors
    /// [`SectionError::SizeOutOfRange`] outside the table.
    pub fn inner_band_mm(&self) -> Result<(f64, f64), SectionError> {
        let it = self.inner_grade.tolerance_mm(self.inner_mm)?;
        Ok((self.inner_mm, self.inner_mm + it))
    }

    /// Nominal, minimum- and maximum-stiffness tubes.
    ///
    /// # Errors
    /// Invalid diameters, sizes outside the table, or a band with no wall.
    pub fn evaluate(&self) -> Result<ToleratedTube, SectionError> {
        let nominal = Tube::new(self.outer_mm, self.inner_mm)?;
        let (outer_min, outer_max) = self.outer_band_mm()?;
        let (inner_min, inner_max) = if self.inner_mm > 0.0 {
            self.inner_band_mm()?
        } else {
            (0.0, 0.0)
        };
        let min_stiffness =
            Tube::new(outer_min, inner_max).map_err(|_| SectionError::NoWallLeft {
                outer_mm: outer_min,
                inner_mm: inner_max,
            })?;
        let max_stiffness = Tube::new(outer_max, inner_min)?;
        Ok(ToleratedTube {
            nominal,
            min_stiffness,
            max_stiffness,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ISO 286-1 derives IT5..IT16 from the tolerance factor
    /// i = 0.45 ∛D + 0.001 D (µm, D the range's geometric mean in mm) times
    /// 7, 10, 16, 25, 40, 64, 100, 160, 250, 400, 640, 1000, 1600, 2500,
    /// then rounds to its preferred values. Above 3 mm the table must agree
    /// with the formula within that rounding (at most 9.2 %, IT6 for 3–6 mm:
    /// 8 µm for 7.33 µm). The first range, up to 3 mm, is excluded: the
    /// standard sets its values apart from the formula (up to 15 % off).
    #[test]
    fn table_agrees_with_the_tolerance_factor_formula() {
        let multipliers = [
            7.0, 10.0, 16.0, 25.0, 40.0, 64.0, 100.0, 160.0, 250.0, 400.0, 640.0, 1000.0, 1600.0,
            2500.0,
        ];
        for (row, &upper) in SIZE_LIMITS_MM.iter().enumerate().skip(1) {
            let d = range_geometric_mean_mm(upper).unwrap();
            let i = 0.45 * d.cbrt() + 0.001 * d;
            for (k, m) in multipliers.iter().enumerate() {
                let grade = 5 + k;
                let formula = m * i;
                let table = IT_TABLE_UM[row][grade - 1];
                let err = (table - formula).abs();
                assert!(
                    err <= 0.093 * formula,
                    "IT{grade} for range up to {upper} mm: table {table} µm, formula {formula:.2} µm"
                );
            }
        }
    }

    /// Diameters back from A and I: Tube::new's A and I of a Ø16/Ø10 tube
    /// give Ø16/Ø10 again (round-off only), Table 1's rod section gives the
    /// paper's Ø16/Ø10 to its 4 printed digits, and a section more compact
    /// than a round bar (a flat strip) is drawn as the round bar of its area.
    #[test]
    fn tube_from_area_and_second_moment() {
        let t = Tube::new(16.0, 10.0).unwrap();
        let back = Tube::from_section(t.area_m2, t.second_moment_m4).unwrap();
        assert!((back.outer_diameter_mm - 16.0).abs() < 1e-9);
        assert!((back.inner_diameter_mm - 10.0).abs() < 1e-9);
        let table1 = Tube::from_section(1.225e-4, 2.726e-9).unwrap();
        assert!((table1.outer_diameter_mm - 16.0).abs() < 16.0 * 5e-4);
        assert!((table1.inner_diameter_mm - 10.0).abs() < 10.0 * 1e-3);
        // A 10 × 1 mm strip bent about its weak axis: I/A² = 1/120 < 1/4π.
        let strip = Tube::from_section(1e-5, 1e-2 * 1e-9 / 12.0).unwrap();
        assert_eq!(strip.inner_diameter_mm, 0.0);
        assert!((strip.area_m2 - 1e-5).abs() < 1e-17);
        assert!(Tube::from_section(0.0, 1e-9).is_err());
        assert!(Tube::from_section(1e-4, f64::NAN).is_err());
    }

    /// The paper's rod: Ø16 IT11 outside, Ø10 IT12 inside gives walls of
    /// 3.00 and 2.87 mm (paper, section 3) and diameters 15.89 / 10.15 mm.
    #[test]
    fn paper_rod_walls() {
        let spec = TubeSpec {
            outer_mm: 16.0,
            inner_mm: 10.0,
            outer_grade: "IT11".parse().unwrap(),
            inner_grade: "IT12".parse().unwrap(),
        };
        let t = spec.evaluate().unwrap();
        assert!((t.max_stiffness.wall_mm - 3.00).abs() < 1e-12);
        assert!((t.min_stiffness.wall_mm - 2.87).abs() < 1e-12);
        assert!((t.min_stiffness.outer_diameter_mm - 15.89).abs() < 1e-12);
        assert!((t.min_stiffness.inner_diameter_mm - 10.15).abs() < 1e-12);
        // Table 1 prints A and I at four digits for the stiff tube.
        assert!((t.max_stiffness.area_m2 - 1.225e-4).abs() / 1.225e-4 < 5e-4);
        assert!((t.max_stiffness.second_moment_m4 - 2.726e-9).abs() / 2.726e-9 < 5e-4);
    }

    /// Range boundaries: a size equal to a limit belongs to the lower range.
    #[test]
    fn range_boundaries_are_inclusive_above() {
        let it12 = Grade::new(12).unwrap();
        assert_eq!(it12.tolerance_mm(10.0).unwrap(), 0.150);
        assert_eq!(it12.tolerance_mm(10.0001).unwrap(), 0.180);
        assert!(it12.tolerance_mm(0.0).is_err());
        assert!(it12.tolerance_mm(500.1).is_err());
    }

    #[test]
    fn grade_parsing() {
        assert_eq!("IT7".parse::<Grade>().unwrap().number(), 7);
        assert_eq!("11".parse::<Grade>().unwrap().number(), 11);
        assert!("IT19".parse::<Grade>().is_err());
        assert!("ITx".parse::<Grade>().is_err());
    }

    /// The closed-form tube formulas against a numerical integral over the
    /// annulus (midpoint rule in r, 20 000 rings: relative error ~1e-9).
    #[test]
    fn tube_properties_match_ring_integration() {
        let t = Tube::new(16.0, 10.0).unwrap();
        let (ro, ri) = (8e-3, 5e-3);
        let n = 20_000;
        let dr = (ro - ri) / n as f64;
        let (mut a, mut i) = (0.0, 0.0);
        for k in 0..n {
            let r = ri + (k as f64 + 0.5) * dr;
            a += 2.0 * PI * r * dr;
            // ∫ y² dA over a ring = π r³ dr
            i += PI * r.powi(3) * dr;
        }
        assert!((a - t.area_m2).abs() / t.area_m2 < 1e-8);
        assert!((i - t.second_moment_m4).abs() / t.second_moment_m4 < 1e-8);
    }
}
