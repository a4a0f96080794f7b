//! `flexcrank tolerance`: Monte-Carlo over the rod's tolerance band.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::Context;
use flexcrank::section::{Grade, Tube, TubeSpec};
use flexcrank::study::{self, Distribution, Draw, Stats};

use super::output::{write_atomic, Progress};
use super::plot::{save, Figure, HistFigure};
use super::simulate::steps_for;
use super::{load_config, BadInput};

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
    if !(a.duration.is_finite() && a.duration > 0.0) {
        return Err(BadInput(format!(
            "--duration {} must be a positive number of seconds",
            a.duration
        ))
        .into());
    }
    let config = load_config(&a.config)?;
    let steps = steps_for(a.duration, config.dt, "--duration")?;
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
    let draws = study::draw_tubes(&spec, a.samples, a.seed, dist)?;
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

    let mut csv = String::from(
        "sample,outer_diameter_mm,inner_diameter_mm,wall_mm,area_m2,second_moment_m4,peak_mid_defl_m,t_peak_s,f1_hz\n",
    );
    for (i, o) in outcomes.iter().enumerate() {
        let _ = writeln!(
            csv,
            "{i},{},{},{},{:e},{:e},{:e},{},{}",
            o.tube.outer_diameter_mm,
            o.tube.inner_diameter_mm,
            o.tube.wall_mm,
            o.tube.area_m2,
            o.tube.second_moment_m4,
            o.peak,
            o.t_peak,
            o.f1
        );
    }
    write_atomic(&a.out.join("samples.csv"), csv.as_bytes())?;
    let peaks_um: Vec<f64> = outcomes.iter().map(|o| o.peak * 1e6).collect();
    let f1: Vec<f64> = outcomes.iter().map(|o| o.f1).collect();
    let bins = (draws.len() as f64).sqrt().ceil().clamp(5.0, 40.0) as usize;
    save(
        &a.out.join("hist_peak"),
        &Figure::Hist(HistFigure {
            title: "Peak rod midspan deflection across the tolerance band",
            x_label: "peak |mid_defl|, µm",
            values: &peaks_um,
            bins,
        }),
    )?;
    save(
        &a.out.join("hist_f1"),
        &Figure::Hist(HistFigure {
            title: "First natural frequency (φ = 0) across the tolerance band",
            x_label: "f1, Hz",
            values: &f1,
            bins,
        }),
    )?;
    let md = summary(&a, &spec, &bands, &draws, &peaks_um, &f1)?;
    write_atomic(&a.out.join("summary.md"), md.as_bytes())?;
    print!("{md}");
    Ok(())
}

fn sample(config: &flexcrank::Config, d: &Draw, steps: u64) -> anyhow::Result<Outcome> {
    let tube = Tube::new(d.outer_mm, d.inner_mm)?;
    let cfg = study::with_rod_tube(config, &tube);
    let r = study::run(&cfg, steps, |_| {})?;
    Ok(Outcome {
        tube,
        peak: r.peak_mid_defl,
        t_peak: r.t_peak,
        f1: study::first_frequency(&cfg)?,
    })
}

fn stats_row(name: &str, unit: &str, s: &Stats) -> String {
    format!(
        "| {name} ({unit}) | {:.5} | {:.5} | {:.5} | {:.5} | {:.5} | {:.5} | {:.5} |",
        s.min, s.p5, s.p50, s.p95, s.max, s.mean, s.std
    )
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
    let mut s = String::new();
    let _ = writeln!(s, "# Tolerance study of the connecting rod\n");
    let _ = writeln!(
        s,
        "Config {}, {} samples, seed {}, {:?} distribution, {} s per sample.\n",
        a.config.display(),
        draws.len(),
        a.seed,
        a.distribution,
        a.duration
    );
    let _ = writeln!(
        s,
        "Outer Ø{} h ({}): {:.3} .. {:.3} mm; inner Ø{} H ({}): {:.3} .. {:.3} mm; walls {:.3} .. {:.3} mm.\n",
        spec.outer_mm, spec.outer_grade, o_lo, o_hi, spec.inner_mm, spec.inner_grade, i_lo, i_hi,
        bands.min_stiffness.wall_mm, bands.max_stiffness.wall_mm
    );
    let _ = writeln!(s, "| quantity | min | p5 | p50 | p95 | max | mean | std |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    let _ = writeln!(
        s,
        "{}",
        stats_row("peak abs(mid_defl)", "µm", &study::stats(peaks_um))
    );
    let _ = writeln!(s, "{}", stats_row("f1", "Hz", &study::stats(f1)));
    let _ = writeln!(
        s,
        "\n## Sensitivity (least squares, y ≈ b0 + b_o·D + b_i·d)\n"
    );
    let _ = writeln!(s, "| quantity | ∂/∂D (outer), per mm | over the outer band | ∂/∂d (inner), per mm | over the inner band | R² |");
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for (name, unit, y) in [("peak abs(mid_defl)", "µm", peaks_um), ("f1", "Hz", f1)] {
        match study::sensitivity(draws, y) {
            Some(fit) => {
                let _ = writeln!(
                    s,
                    "| {name} | {:+.4} {unit}/mm | {:+.4} {unit} | {:+.4} {unit}/mm | {:+.4} {unit} | {:.4} |",
                    fit.outer,
                    fit.outer * (o_hi - o_lo),
                    fit.inner,
                    fit.inner * (i_hi - i_lo),
                    fit.r2
                );
            }
            None => {
                let _ = writeln!(s, "| {name} | – | – | – | – | (fewer than 4 samples) |");
            }
        }
    }
    let _ = writeln!(
        s,
        "\nR² near 1 means the quantity is linear in the diameters over the band; a low R² means \
         the sampled response is not (the peak over a run also depends on the crank's speed \
         history, which the rod's mass changes).\n"
    );
    let _ = writeln!(s, "![peak](hist_peak.png) ![f1](hist_f1.png)");
    Ok(s)
}
