//! `flexcrank tolerance`: Monte-Carlo over the rod's tolerance band.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::Context;
use flexcrank::section::{Grade, Tube, TubeSpec};
use flexcrank::stats::{summarize, Summary};
use flexcrank::study::tolerance::{draw_tubes, sensitivity, with_rod_tube, Distribution, Draw};
use flexcrank::study::{self};
use flexcrank::ModelConfig;

use super::output::{write_atomic, Progress};
use super::plot::{save, Figure, HistFigure};
use super::table::Table;
use super::{load_params, steps_for, BadInput};

/// Across the whole tolerance band of the connecting rod (a tube), which
/// deviation matters and how much: draws the tube's outer and inner
/// diameters within their ISO 286 bands (outer h, inner H), runs the
/// mechanism of FILE with each drawn rod (area, second moment and so mass
/// follow the tube), and reports the distribution of the peak rod midspan
/// deflection and of the first natural frequency: percentiles, histograms
/// (PNG and SVG) and the linear sensitivity to each diameter. Deterministic
/// for a given seed; samples run in parallel. Writes into DIR: samples.csv,
/// summary.md, hist_peak.{png,svg}, hist_f1.{png,svg}.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mechanism config (ROS 2 parameter file); its rod section is replaced per sample.
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Number of samples.
    #[arg(long, value_name = "N")]
    samples: usize,
    /// Seed of the random draws.
    #[arg(long, value_name = "S", default_value_t = 1)]
    seed: u64,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR", default_value = "tolerance")]
    out: PathBuf,
    /// Simulated time per sample, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 1.0)]
    duration: f64,
    /// Distribution within each band: uniform, or normal (centred, σ = band/6, truncated to the band).
    #[arg(long, value_enum, default_value_t = DistArg::Uniform)]
    distribution: DistArg,
    /// Nominal outer diameter of the rod, mm (paper: 16).
    #[arg(long, value_name = "MM", default_value_t = 16.0)]
    outer_diameter: f64,
    /// Nominal inner diameter of the rod, mm (paper: 10).
    #[arg(long, value_name = "MM", default_value_t = 10.0)]
    inner_diameter: f64,
    /// ISO 286 grade of the outer diameter (paper: IT11).
    #[arg(long, value_name = "ITn", default_value = "IT11")]
    outer_grade: Grade,
    /// ISO 286 grade of the inner diameter (paper: IT12).
    #[arg(long, value_name = "ITn", default_value = "IT12")]
    inner_grade: Grade,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum DistArg {
    Uniform,
    Normal,
}

/// The result of one sample.
#[derive(Clone, Copy)]
struct Outcome {
    tube: Tube,
    peak: f64,
    t_peak: f64,
    f1: f64,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if a.samples == 0 {
        return Err(BadInput("--samples must be at least 1".into()).into());
    }
    let config = load_params(&a.config)?.model;
    let steps = steps_for(a.duration, config.dt, "--duration", false)?;
    let spec = TubeSpec {
        outer_mm: a.outer_diameter,
        inner_mm: a.inner_diameter,
        outer_grade: a.outer_grade,
        inner_grade: a.inner_grade,
    };
    let bands = spec.evaluate()?; // checks the spec as a whole
    let dist = match a.distribution {
        DistArg::Uniform => Distribution::Uniform,
        DistArg::Normal => Distribution::TruncatedNormal,
    };
    let draws = draw_tubes(&spec, a.samples, a.seed, dist)?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create output directory {}", a.out.display()))?;

    let results: Vec<Mutex<Option<anyhow::Result<Outcome>>>> =
        (0..draws.len()).map(|_| Mutex::new(None)).collect();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let bar = Progress::new(draws.len() as u64);
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(draws.len());
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(d) = draws.get(i) else { break };
                let r = sample(&config, d, steps);
                if let Ok(mut slot) = results[i].lock() {
                    *slot = Some(r);
                }
                bar.set(done.fetch_add(1, Ordering::SeqCst) as u64 + 1);
            });
        }
    });
    bar.finish();
    let mut outcomes = Vec::with_capacity(draws.len());
    for (i, slot) in results.into_iter().enumerate() {
        let r = slot
            .into_inner()
            .map_err(|_| anyhow::anyhow!("sample {i}: worker panicked"))?
            .with_context(|| format!("sample {i} did not run"))?;
        outcomes.push(r.with_context(|| format!("sample {i} ({:?})", draws[i]))?);
    }

    let mut csv = Table::new(&[
        "sample",
        "outer_diameter_mm",
        "inner_diameter_mm",
        "wall_mm",
        "area_m2",
        "second_moment_m4",
        "peak_mid_defl_m",
        "t_peak_s",
        "f1_hz",
    ]);
    for (i, o) in outcomes.iter().enumerate() {
        csv.row(&[
            i.to_string(),
            o.tube.outer_diameter_mm.to_string(),
            o.tube.inner_diameter_mm.to_string(),
            o.tube.wall_mm.to_string(),
            format!("{:e}", o.tube.area_m2),
            format!("{:e}", o.tube.second_moment_m4),
            format!("{:e}", o.peak),
            o.t_peak.to_string(),
            o.f1.to_string(),
        ]);
    }
    let csv = csv.csv();
    write_atomic(&a.out.join("samples.csv"), csv.as_bytes())?;
    let peaks_um: Vec<f64> = outcomes.iter().map(|o| o.peak * 1e6).collect();
    let f1: Vec<f64> = outcomes.iter().map(|o| o.f1).collect();
    let bins = (draws.len() as f64).sqrt().ceil().clamp(5.0, 40.0) as usize;
    for (stem, title, x_label, values) in [
        (
            "hist_peak",
            "Peak rod midspan deflection across the tolerance band",
            "peak |mid_defl|, µm",
            &peaks_um,
        ),
        (
            "hist_f1",
            "First natural frequency (φ = 0) across the tolerance band",
            "f1, Hz",
            &f1,
        ),
    ] {
        let fig = HistFigure {
            title,
            x_label,
            values,
            bins,
        };
        save(&a.out.join(stem), &Figure::Hist(fig))?;
    }
    let md = summary(&a, &spec, &bands, &draws, &peaks_um, &f1)?;
    write_atomic(&a.out.join("summary.md"), md.as_bytes())?;
    print!("{md}");
    Ok(())
}

fn sample(config: &ModelConfig, d: &Draw, steps: u64) -> anyhow::Result<Outcome> {
    let tube = Tube::new(d.outer_mm, d.inner_mm)?;
    let cfg = with_rod_tube(config, &tube)?;
    let r = study::run(&cfg, steps, |_| {})?;
    Ok(Outcome {
        tube,
        peak: r.peak_mid_defl,
        t_peak: r.t_peak,
        f1: study::first_frequency(&cfg)?,
    })
}

fn stats_row(name: &str, unit: &str, s: &Summary) -> Vec<String> {
    let mut row = vec![format!("{name} ({unit})")];
    row.extend(
        [s.min, s.p5, s.p50, s.p95, s.max, s.mean, s.std]
            .iter()
            .map(|v| format!("{v:.5}")),
    );
    row
}

fn summary(
    a: &Args,
    spec: &TubeSpec,
    bands: &flexcrank::section::ToleratedTube,
    draws: &[Draw],
    peaks_um: &[f64],
    f1: &[f64],
) -> anyhow::Result<String> {
    let (o_lo, o_hi) = spec.outer_band_mm()?;
    let (i_lo, i_hi) = spec.inner_band_mm()?;
    let mut dist = Table::new(&["quantity", "min", "p5", "p50", "p95", "max", "mean", "std"]);
    dist.row(&stats_row("peak abs(mid_defl)", "µm", &summarize(peaks_um)));
    dist.row(&stats_row("f1", "Hz", &summarize(f1)));
    let mut sens = Table::new(&[
        "quantity",
        "∂/∂D (outer), per mm",
        "over the outer band",
        "∂/∂d (inner), per mm",
        "over the inner band",
        "R²",
    ]);
    for (name, unit, y) in [("peak abs(mid_defl)", "µm", peaks_um), ("f1", "Hz", f1)] {
        match sensitivity(draws, y) {
            Some(fit) => sens.row(&[
                name.to_string(),
                format!("{:+.4} {unit}/mm", fit.outer),
                format!("{:+.4} {unit}", fit.outer * (o_hi - o_lo)),
                format!("{:+.4} {unit}/mm", fit.inner),
                format!("{:+.4} {unit}", fit.inner * (i_hi - i_lo)),
                format!("{:.4}", fit.r2),
            ]),
            None => sens.row(&[name, "–", "–", "–", "–", "(fewer than 4 samples)"]),
        };
    }
    let mut s = String::new();
    let _ = write!(
        s,
        "# Tolerance study of the connecting rod\n\n\
         Config {}, {} samples, seed {}, {:?} distribution, {} s per sample.\n\n\
         Outer Ø{} h ({}): {:.3} .. {:.3} mm; inner Ø{} H ({}): {:.3} .. {:.3} mm; walls {:.3} .. {:.3} mm.\n\n\
         {}\n## Sensitivity (least squares, y ≈ b0 + b_o·D + b_i·d)\n\n{}\n\
         R² near 1 means the quantity is linear in the diameters over the band; a low R² means \
         the sampled response is not (the peak over a run also depends on the crank's speed \
         history, which the rod's mass changes).\n\n\
         ![peak](hist_peak.png) ![f1](hist_f1.png)\n",
        a.config.display(),
        draws.len(),
        a.seed,
        a.distribution,
        a.duration,
        spec.outer_mm,
        spec.outer_grade,
        o_lo,
        o_hi,
        spec.inner_mm,
        spec.inner_grade,
        i_lo,
        i_hi,
        bands.min_stiffness.wall_mm,
        bands.max_stiffness.wall_mm,
        dist.markdown(),
        sens.markdown(),
    );
    Ok(s)
}
