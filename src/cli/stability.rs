//! `flexcrank stability`: the rod's stability map over crank speed (and
//! slider mass), from the Floquet multipliers of `study::stability`.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::str::FromStr;

use anyhow::Context;
use flexcrank::study::stability::{floquet, Floquet};
use flexcrank::ModelConfig;

use super::output::write_atomic;
use super::plot::{save, Figure, StabilityFigure};
use super::study::run_parallel;
use super::{load_params, BadInput};

/// Where the connecting rod goes unstable: for each constant crank speed
/// (the crank held at φ = ωt, the coupled model, whatever FILE's
/// formulation), the Floquet multipliers of the elastic motion over one
/// revolution; the largest |μ| above 1 marks a parametric instability, a
/// vibration that grows by |μ| every revolution. Writes into DIR:
/// stability.csv (one row per speed and slider mass), stability.{png,svg}
/// (the largest |μ| over speed, or the map over speed and slider mass,
/// unstable regions shaded) and prints the unstable regions. The map
/// runs Newmark (no numerical damping) at a step of at most 1e-5 s,
/// whatever FILE's: its bands are narrow, and a coarse step's period
/// error moves them.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mechanism config (ROS 2 parameter file).
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Crank speeds, rad/s: N points from A to B.
    #[arg(long, value_name = "A:B:N")]
    speed: Grid,
    /// Slider masses, kg: N points from A to B (default: the config's).
    #[arg(long, value_name = "A:B:N")]
    slider_mass: Option<Grid>,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR", default_value = "stability")]
    out: PathBuf,
    /// The map's solver step, s (default: FILE's dt, at most 1e-5 s: on
    /// config/hil.yaml's mechanism with a 1.2-kg slider the band at 280
    /// rad/s has |μ| 1.11 at 1e-5 s, 1.03 at 5e-5 s, and is gone at the
    /// config's 1e-4 s).
    #[arg(long, value_name = "SECONDS")]
    dt: Option<f64>,
}

/// The map's default step ceiling, s.
const MAP_STEP: f64 = 1e-5;

/// N points from A to B, both included (`A:B:N`; N = 1 is A alone).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    from: f64,
    to: f64,
    count: usize,
}

impl FromStr for Grid {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split(':').collect();
        let [a, b, n] = parts[..] else {
            return Err(format!("`{s}` is not A:B:N"));
        };
        let num = |x: &str, what: &str| {
            x.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or(format!("{what} `{x}` in `{s}` is not a finite number"))
        };
        let (from, to) = (num(a, "A")?, num(b, "B")?);
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("N `{n}` in `{s}` is not a whole number"))?;
        if count == 0 {
            return Err(format!("N in `{s}` must be at least 1"));
        }
        if to < from {
            return Err(format!("B must not be below A in `{s}`"));
        }
        if count > 1 && to == from {
            return Err(format!("{count} points of `{s}` would all be A"));
        }
        Ok(Grid { from, to, count })
    }
}

impl Grid {
    fn points(&self) -> Vec<f64> {
        if self.count == 1 {
            return vec![self.from];
        }
        // Weighted ends, so that the points are A and B exactly and a
        // decimal grid prints as its decimals where it can.
        let last = (self.count - 1) as f64;
        (0..self.count)
            .map(|k| (self.from * (last - k as f64) + self.to * k as f64) / last)
            // 12 significant digits: 1.4, not 1.4000000000000001.
            .map(|x: f64| format!("{x:.11e}").parse().unwrap_or(x))
            .collect()
    }
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let params = load_params(&a.config)?;
    let speeds = a.speed.points();
    if let Some(bad) = speeds.iter().find(|w| **w <= 0.0) {
        return Err(BadInput(format!("--speed: crank speed {bad} rad/s must be positive")).into());
    }
    let masses = match a.slider_mass {
        Some(g) => g.points(),
        None => vec![params.model.slider.mass],
    };
    if let Some(bad) = masses.iter().find(|m| **m < 0.0) {
        return Err(BadInput(format!("--slider-mass: {bad} kg must not be negative")).into());
    }
    let step = a.dt.unwrap_or(params.model.dt.min(MAP_STEP));
    if !(step.is_finite() && step > 0.0) {
        return Err(BadInput(format!("--dt: {step} s must be a positive step")).into());
    }
    let configs: Vec<ModelConfig> = masses
        .iter()
        .map(|&m| {
            params
                .model
                .edited(|r| {
                    r.slider.mass = m;
                    r.dt = step;
                    r.spectral_radius = 1.0;
                })
                .map_err(|e| BadInput(format!("--slider-mass {m}, --dt {step}: {e}")))
        })
        .collect::<Result<_, _>>()?;
    if step != params.model.dt || params.model.spectral_radius != 1.0 {
        eprintln!(
            "flexcrank: the map runs Newmark at a step of {step:e} s (the config: {:e} s, spectral radius {})",
            params.model.dt, params.model.spectral_radius
        );
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create output directory {}", a.out.display()))?;

    let cells: Vec<(usize, usize)> = (0..masses.len())
        .flat_map(|i| (0..speeds.len()).map(move |j| (i, j)))
        .collect();
    let (results, _) = run_parallel(0..cells.len() as u64, "cell", |k| {
        let (i, j) = cells[k as usize];
        floquet(&configs[i], speeds[j])
            .map_err(anyhow::Error::from)
            .with_context(|| format!("slider mass {} kg", masses[i]))
    })?;
    let mut grid = vec![Vec::with_capacity(speeds.len()); masses.len()];
    for (k, r) in results.into_iter().enumerate() {
        grid[cells[k].0].push(r);
    }

    let mut csv = String::from(
        "speed_rad_s,slider_mass_kg,largest_multiplier,growth_rate_per_s,peak_mid_defl_m,within_model,orbit_closed,unstable\n",
    );
    for (row, &m) in grid.iter().zip(&masses) {
        for f in row {
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{}",
                f.speed,
                m,
                f.largest,
                f.growth_rate(),
                f.peak_deflection,
                f.within_model,
                f.orbit_closed,
                f.unstable()
            );
        }
    }
    let csv_path = a.out.join("stability.csv");
    write_atomic(&csv_path, csv.as_bytes())?;
    let values: Vec<Vec<f64>> = grid
        .iter()
        .map(|r| {
            r.iter()
                .map(|f| if f.within_model { f.largest } else { f64::NAN })
                .collect()
        })
        .collect();
    let figure = StabilityFigure {
        title: "Largest Floquet multiplier |μ| of the elastic motion (unstable: |μ| > 1, shaded)",
        speeds: &speeds,
        masses: &masses,
        values: &values,
    };
    let figures = save(&a.out.join("stability"), &Figure::Stability(figure))?;
    for (row, &m) in grid.iter().zip(&masses) {
        let regions = unstable_regions(row);
        let beyond: Vec<f64> = row
            .iter()
            .filter(|f| !f.within_model)
            .map(|f| f.speed)
            .collect();
        if regions.is_empty() {
            println!("slider mass {m} kg: stable at every speed computed within the model");
        }
        if let (Some(lo), Some(hi)) = (beyond.first(), beyond.last()) {
            println!(
                "slider mass {m} kg: {} speeds from {lo} to {hi} rad/s leave the small-strain model within a revolution (not mapped)",
                beyond.len()
            );
        }
        for (lo, hi, worst) in regions {
            println!(
                "slider mass {m} kg: unstable from {lo} to {hi} rad/s (largest |μ| {:.6} at {} rad/s)",
                worst.largest, worst.speed
            );
        }
    }
    eprintln!(
        "flexcrank: {} speeds × {} slider masses written to {}, {}",
        speeds.len(),
        masses.len(),
        csv_path.display(),
        figures
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// The runs of consecutive unstable speeds: (first, last, the worst).
fn unstable_regions(row: &[Floquet]) -> Vec<(f64, f64, &Floquet)> {
    let mut out: Vec<(f64, f64, &Floquet)> = Vec::new();
    let mut open = false;
    for f in row {
        match (f.unstable(), open, out.last_mut()) {
            (true, true, Some(last)) => {
                last.1 = f.speed;
                if f.largest > last.2.largest {
                    last.2 = f;
                }
            }
            (true, _, _) => {
                out.push((f.speed, f.speed, f));
                open = true;
            }
            (false, _, _) => open = false,
        }
    }
    out
}
