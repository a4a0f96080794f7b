//! The paper's Table 1 recomputed from ISO 286 beside the printed values.

use crate::model::config::paper::{CRANK_SECTION, ROD_SECTION_MAX, ROD_SECTION_MIN};
use crate::section::{Grade, SectionError, Tube, TubeSpec};

/// The paper's rod tolerance: Ø16 IT11 outside, Ø10 IT12 inside (section 3).
pub fn paper_rod_spec() -> TubeSpec {
    TubeSpec {
        outer_mm: 16.0,
        inner_mm: 10.0,
        outer_grade: Grade::new(11).expect("IT11 exists"),
        inner_grade: Grade::new(12).expect("IT12 exists"),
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
    let crank = tube_from_properties(CRANK_SECTION.0, CRANK_SECTION.1)?;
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
            CRANK_SECTION,
            "diameters inferred from Table 1's A and I (not given in the paper)",
        ),
        row(
            "rod (minimal stiffness)",
            rod.min_stiffness,
            ROD_SECTION_MIN,
            "Ø16 h11 at its minimum, Ø10 H12 at its maximum (ISO 286)",
        ),
        row(
            "rod (maximal stiffness)",
            rod.max_stiffness,
            ROD_SECTION_MAX,
            "Ø16 and Ø10 nominal (the zero deviations of h and H)",
        ),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crank_tube_reproduces_table_1() {
        let t = tube_from_properties(CRANK_SECTION.0, CRANK_SECTION.1).unwrap();
        assert!((t.area_m2 - CRANK_SECTION.0).abs() < 1e-12 * CRANK_SECTION.0);
        assert!((t.second_moment_m4 - CRANK_SECTION.1).abs() < 1e-12 * CRANK_SECTION.1);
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
}
