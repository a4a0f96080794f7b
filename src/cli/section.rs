//! `flexcrank section`: tube sections from ISO 286 tolerances.

use flexcrank::section::{Grade, Tube, TubeSpec};

/// Tube cross-section from nominal diameters and ISO 286 tolerance grades.
///
/// The outer diameter is toleranced as a shaft h (0 / −IT), the bore as a
/// hole H (0 / +IT). Prints the nominal tube and the tubes of minimal
/// stiffness (thinnest wall) and maximal stiffness (thickest wall) the
/// tolerances allow: diameters, wall, area A and second moment I.
/// Example, the paper's rod: --outer-diameter 16 --inner-diameter 10
/// --outer-grade IT11 --inner-grade IT12.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Nominal outer diameter, mm.
    #[arg(long, value_name = "MM")]
    outer_diameter: f64,
    /// Nominal inner diameter (bore), mm; 0 for a solid bar.
    #[arg(long, value_name = "MM")]
    inner_diameter: f64,
    /// ISO 286 grade of the outer diameter, IT1 .. IT18.
    #[arg(long, value_name = "ITn")]
    outer_grade: Grade,
    /// ISO 286 grade of the inner diameter, IT1 .. IT18.
    #[arg(long, value_name = "ITn")]
    inner_grade: Grade,
    /// Print JSON: {"nominal": {...}, "min_stiffness": {...}, "max_stiffness": {...}}.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let spec = TubeSpec {
        outer_mm: a.outer_diameter,
        inner_mm: a.inner_diameter,
        outer_grade: a.outer_grade,
        inner_grade: a.inner_grade,
    };
    let t = spec.evaluate()?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&t)?);
        return Ok(());
    }
    let (omin, omax) = spec.outer_band_mm()?;
    println!(
        "outer Ø{} h ({}): {:.3} .. {:.3} mm",
        a.outer_diameter, a.outer_grade, omin, omax
    );
    if a.inner_diameter > 0.0 {
        let (imin, imax) = spec.inner_band_mm()?;
        println!(
            "inner Ø{} H ({}): {:.3} .. {:.3} mm",
            a.inner_diameter, a.inner_grade, imin, imax
        );
    }
    println!(
        "{:<14} {:>9} {:>9} {:>8} {:>12} {:>12}",
        "case", "outer mm", "inner mm", "wall mm", "A m^2", "I m^4"
    );
    let row = |name: &str, t: &Tube| {
        println!(
            "{:<14} {:>9.3} {:>9.3} {:>8.3} {:>12.4e} {:>12.4e}",
            name,
            t.outer_diameter_mm,
            t.inner_diameter_mm,
            t.wall_mm,
            t.area_m2,
            t.second_moment_m4
        )
    };
    row("nominal", &t.nominal);
    row("min_stiffness", &t.min_stiffness);
    row("max_stiffness", &t.max_stiffness);
    Ok(())
}
