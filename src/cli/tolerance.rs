//! `flexcrank tolerance`: Monte-Carlo over the rod's tolerance band.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use flexcrank::section::Tube;
use flexcrank::stats::{summarize, Summary};
use flexcrank::study::tolerance::{
    draw_tube, with_rod_tube, Draw, SampleRow, SensitivityFit, COLUMNS,
};
use flexcrank::study::{self};
use flexcrank::ModelConfig;

use super::output::write_atomic;
use super::plot::{save, Figure, HistFigure};
use super::study::{
    open_study, run_parallel, sha256_hex, write_shard, DrawArgs, Draws, MergeArgs, ShardArgs,
    Streamed,
};
use super::table::Table;
use super::{read_config, steps_for, BadInput};

/// Across the whole tolerance band of the connecting rod (a tube), which
/// deviation matters and how much: draws the tube's outer and inner
/// diameters within their ISO 286 bands (outer h, inner H), runs the
/// mechanism of FILE with each drawn rod (area, second moment and so mass
/// follow the tube), and reports the distribution of the peak rod midspan
/// deflection and of the first natural frequency: percentiles, histograms
/// (PNG and SVG) and the linear sensitivity to each diameter. Deterministic
/// for a given seed, sample by sample: each sample draws from a random
/// stream of its own index, so a study split with --shard and merged with
/// `tolerance merge` is the same, byte for byte. Samples run in parallel.
/// Writes into DIR: samples.csv, summary.md, hist_peak.{png,svg},
/// hist_f1.{png,svg}.
#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    merge: Option<MergeCommand>,
    /// Mechanism config (ROS 2 parameter file); its rod section is replaced per sample.
    #[arg(long, value_name = "FILE", required = true)]
    config: Option<PathBuf>,
    /// Number of samples.
    #[arg(long, value_name = "N", required = true)]
    samples: Option<u64>,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR", default_value = "tolerance")]
    out: PathBuf,
    #[command(flatten)]
    draw: DrawArgs,
    #[command(flatten)]
    shard: ShardArgs,
}

#[derive(clap::Subcommand, Debug)]
enum MergeCommand {
    /// Merges the shards of one study into the outputs an unsharded run
    /// writes, byte for byte, after checking that the shards' headers agree
    /// (format, flexcrank binary, config, seed, options) and that their
    /// indices are exactly 0 … n − 1, each rows file whole.
    Merge(MergeArgs),
}

/// Everything that decides a study's rows and outputs: what a shard's
/// header carries, and what a merge writes its summary from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Study {
    command: String,
    config: String,
    config_sha256: String,
    samples: u64,
    #[serde(flatten)]
    draws: Draws,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if let Some(MergeCommand::Merge(m)) = a.merge {
        return merge(m);
    }
    let (Some(config_path), Some(samples)) = (a.config.clone(), a.samples) else {
        return Err(BadInput("--config and --samples are required".into()).into());
    };
    if samples == 0 {
        return Err(BadInput("--samples must be at least 1".into()).into());
    }
    let shard = a.shard.resolve()?;
    let (config_text, params) = read_config(&config_path)?;
    let config = params.model;
    let steps = steps_for(a.draw.duration, config.dt, "--duration", false)?;
    let study = Study {
        command: "tolerance".into(),
        config: config_path.display().to_string(),
        config_sha256: sha256_hex(config_text.as_bytes()),
        samples,
        draws: Draws::from(&a.draw),
    };
    let spec = study.draws.spec()?;
    spec.evaluate()?; // checks the spec as a whole
    let range = match shard {
        Some(s) => s
            .range(samples)
            .map_err(|e| BadInput(format!("--shard: {e}")))?,
        None => 0..samples,
    };
    let (seed, dist) = (a.draw.seed, a.draw.distribution.distribution());
    let (rows, run) = run_parallel(range.clone(), "sample", |i| {
        let d = draw_tube(&spec, seed, i, dist).with_context(|| format!("sample {i}"))?;
        sample(&config, i, &d, steps)
            .with_context(|| format!("{d:?}"))
            .with_context(|| format!("sample {i}"))
    })?;
    match shard {
        Some(s) => {
            let mut text = String::with_capacity(rows.len() * 160);
            text.push_str(COLUMNS);
            text.push('\n');
            for r in &rows {
                text.push_str(&r.line());
                text.push('\n');
            }
            let json = serde_json::to_value(&study).context("cannot encode the study")?;
            let elapsed = run.elapsed_s;
            write_shard(&a.out, s, samples, json, &text, run)?;
            eprintln!(
                "shard {s}: samples {}..{} written to {} in {elapsed:.1} s",
                range.start,
                range.end,
                a.out.display(),
            );
            Ok(())
        }
        None => {
            let mut out = Outputs::create(&a.out, samples, rows.len() as u64)?;
            for r in &rows {
                out.push(r)?;
            }
            out.finish(&study)
        }
    }
}

fn merge(m: MergeArgs) -> anyhow::Result<()> {
    let (shards, study): (_, Study) = open_study(&m.shards, "tolerance")?;
    if study.samples != shards.header.n {
        return Err(BadInput(format!(
            "cannot merge: the shards' study has {} samples but their headers {}",
            study.samples, shards.header.n
        ))
        .into());
    }
    // Room for the samples the rows files can hold, not for what a header
    // claims.
    let cap = shards.header.n.min(shards.rows_bytes() / MIN_ROW_BYTES);
    let mut out = Outputs::create(&m.out, shards.header.n, cap)?;
    shards.each_row(COLUMNS, |index, line| {
        out.push(&SampleRow::parse(line, index)?)
    })?;
    out.finish(&study)
}

/// The shortest row of samples.csv: nine one-character columns, eight
/// commas and the newline.
const MIN_ROW_BYTES: u64 = 18;

/// The outputs of a whole study, fed its rows in index order: samples.csv
/// streams to disk, the two quantities are kept for the percentiles and
/// histograms (16 bytes a sample), the fits run as the rows come.
struct Outputs {
    dir: PathBuf,
    csv: Streamed,
    next: u64,
    n: u64,
    peaks_um: Vec<f64>,
    f1: Vec<f64>,
    fit_peak: SensitivityFit,
    fit_f1: SensitivityFit,
}

impl Outputs {
    /// The outputs of `n` samples in `dir`, with room kept for `cap`.
    fn create(dir: &Path, n: u64, cap: u64) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output directory {}", dir.display()))?;
        let mut csv = Streamed::create(&dir.join("samples.csv"))?;
        csv.line(COLUMNS)?;
        let cap = usize::try_from(cap).unwrap_or(usize::MAX);
        Ok(Outputs {
            dir: dir.to_path_buf(),
            csv,
            next: 0,
            n,
            peaks_um: Vec::with_capacity(cap),
            f1: Vec::with_capacity(cap),
            fit_peak: SensitivityFit::default(),
            fit_f1: SensitivityFit::default(),
        })
    }

    fn push(&mut self, r: &SampleRow) -> anyhow::Result<()> {
        anyhow::ensure!(
            r.index == self.next,
            "sample {} where {} belongs",
            r.index,
            self.next
        );
        self.next += 1;
        self.csv.line(&r.line())?;
        let d = Draw {
            outer_mm: r.tube.outer_diameter_mm,
            inner_mm: r.tube.inner_diameter_mm,
        };
        self.peaks_um.push(r.peak * 1e6);
        self.f1.push(r.f1);
        self.fit_peak.push(&d, r.peak * 1e6);
        self.fit_f1.push(&d, r.f1);
        Ok(())
    }

    fn finish(self, study: &Study) -> anyhow::Result<()> {
        anyhow::ensure!(self.next == self.n, "{} samples of {}", self.next, self.n);
        let Outputs {
            dir,
            csv,
            n,
            peaks_um,
            f1,
            fit_peak,
            fit_f1,
            ..
        } = self;
        csv.commit()?;
        let bins = (n as f64).sqrt().ceil().clamp(5.0, 40.0) as usize;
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
            save(&dir.join(stem), &Figure::Hist(fig))?;
        }
        let md = summary(study, &peaks_um, &f1, [&fit_peak, &fit_f1])?;
        write_atomic(&dir.join("summary.md"), md.as_bytes())?;
        print!("{md}");
        Ok(())
    }
}

fn sample(config: &ModelConfig, index: u64, d: &Draw, steps: u64) -> anyhow::Result<SampleRow> {
    let tube = Tube::new(d.outer_mm, d.inner_mm)?;
    let cfg = with_rod_tube(config, &tube)?;
    let r = study::run(&cfg, steps, |_| {})?;
    Ok(SampleRow {
        index,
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
    study: &Study,
    peaks_um: &[f64],
    f1: &[f64],
    fits: [&SensitivityFit; 2],
) -> anyhow::Result<String> {
    let spec = study.draws.spec()?;
    let bands = spec.evaluate()?;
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
    for (name, unit, fit) in [("peak abs(mid_defl)", "µm", fits[0]), ("f1", "Hz", fits[1])] {
        match fit.finish() {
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
        study.config,
        study.samples,
        study.draws.seed,
        study.draws.distribution,
        study.draws.duration,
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
