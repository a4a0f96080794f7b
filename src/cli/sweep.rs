//! `flexcrank sweep`: a grid over config keys, each point a run of the
//! mechanism or a tolerance study of the rod.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use flexcrank::ros::params::{ros_parameters, set_dotted, Params};
use flexcrank::section::{Grade, Tube, TubeSpec};
use flexcrank::stats::summarize;
use flexcrank::study::tolerance::{draw_tube, with_rod_tube};
use flexcrank::study::{self};
use flexcrank::ModelConfig;
use ros2_client::ParameterValue;
use serde_yaml_ng::Value;

use super::output::write_atomic;
use super::plot::{save, Figure, HeatFigure, LineFigure, Series};
use super::study::{
    open_study, run_parallel, sha256_hex, write_shard, DrawArgs, Draws, MergeArgs, ShardArgs,
    Streamed,
};
use super::table::Table;
use super::{steps_for, BadInput};

/// Runs the mechanism of FILE over a grid of config values: each --set
/// KEY=A:B:N takes N values from A to B (the first key varies slowest).
/// KEY is any numeric key of the model (`torque.mt0`, `damping.beta`,
/// `slider.mass`, `rod.length`, ...), or the rod's tube: tube.outer_diameter
/// and tube.inner_diameter (mm), tube.outer_grade, tube.inner_grade or
/// tube.grade (both) as ITa:ITb. With a tube key the rod is that tube (its
/// nominal diameters unless sampled). With --samples M each grid point is
/// a tolerance study of M tubes drawn in its bands; sample m of every
/// point draws from random stream m, so the points are compared on common
/// random numbers. Reports, per point: the peak |mid_defl|, the first
/// natural frequency, the crank speed at the end, and, sampled, their
/// spread. Writes into DIR: points.csv, samples.csv, summary.md, and for
/// one key peak.{png,svg}, for two heat_peak.{png,svg} (and
/// heat_spread.{png,svg} when sampled). Shards and merges as `tolerance`
/// does; the index is the grid point times M plus the sample.
#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    merge: Option<MergeCommand>,
    /// Mechanism config (ROS 2 parameter file).
    #[arg(long, value_name = "FILE", required = true)]
    config: Option<PathBuf>,
    /// A key and its range, KEY=A:B:N (N values from A to B), or for a grade KEY=ITa:ITb. Repeat for a grid.
    #[arg(long = "set", value_name = "KEY=A:B:N", required = true)]
    sets: Vec<String>,
    /// Tolerance samples per grid point (the rod drawn in its tube's bands); without it, one run per point.
    #[arg(long, value_name = "M")]
    samples: Option<u64>,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR", default_value = "sweep")]
    out: PathBuf,
    /// With --samples, how the tubes are drawn; without, --seed and --distribution are unused and the tube keys' defaults are these diameters and grades.
    #[command(flatten)]
    draw: DrawArgs,
    #[command(flatten)]
    shard: ShardArgs,
}

#[derive(clap::Subcommand, Debug)]
enum MergeCommand {
    /// Merges a sweep's shards into the outputs an unsharded sweep writes,
    /// byte for byte (the checks of `tolerance merge`).
    Merge(MergeArgs),
}

/// One swept key and its values.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Axis {
    key: String,
    /// The values: numbers, or grade numbers for a grade key.
    values: Vec<f64>,
    /// Whether the key is a whole number (a grade or an integer key).
    integer: bool,
}

impl Axis {
    fn is_grade(&self) -> bool {
        self.key.ends_with("grade")
    }

    /// A value as the CSV and the summary show it.
    fn show(&self, v: f64) -> String {
        if self.is_grade() {
            format!("IT{v}")
        } else {
            format!("{v}")
        }
    }

    fn unit(&self) -> &'static str {
        match self.key.as_str() {
            "tube.outer_diameter" | "tube.inner_diameter" => "mm",
            k if k.ends_with("grade") => "ISO 286 IT",
            k if k.ends_with("mass") => "kg",
            k if k.ends_with("length") => "m",
            k if k.starts_with("torque.") => "N·m",
            _ => "",
        }
    }

    fn label(&self) -> String {
        match self.unit() {
            "" => self.key.clone(),
            u => format!("{}, {u}", self.key),
        }
    }
}

const TUBE_KEYS: [&str; 5] = [
    "tube.outer_diameter",
    "tube.inner_diameter",
    "tube.outer_grade",
    "tube.inner_grade",
    "tube.grade",
];

/// Everything that decides a sweep's rows and outputs (a shard's header).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Study {
    command: String,
    config: String,
    config_sha256: String,
    axes: Vec<Axis>,
    samples: Option<u64>,
    #[serde(flatten)]
    draws: Draws,
}

impl Study {
    /// Grid points: the product of the axes' lengths (checked by
    /// [`Study::runs`] before any use).
    fn points(&self) -> u64 {
        self.axes.iter().map(|a| a.values.len() as u64).product()
    }

    /// Runs in the study (points × samples per point), or `None` for an
    /// axis without values or more runs than a u64 counts: what a study
    /// read from a shard's header must pass before its grid is walked.
    fn runs(&self) -> Option<u64> {
        self.axes
            .iter()
            .try_fold(1u64, |n, a| match a.values.len() {
                0 => None,
                k => n.checked_mul(k as u64),
            })?
            .checked_mul(self.per_point())
            .filter(|_| self.per_point() > 0 && !self.axes.is_empty())
    }

    fn per_point(&self) -> u64 {
        self.samples.unwrap_or(1)
    }

    /// Point `p`'s value of each axis (the first axis slowest).
    fn point(&self, mut p: u64) -> Vec<f64> {
        let mut out = vec![0.0; self.axes.len()];
        for (k, a) in self.axes.iter().enumerate().rev() {
            let n = a.values.len() as u64;
            out[k] = a.values[(p % n) as usize];
            p /= n;
        }
        out
    }

    fn has_tube(&self) -> bool {
        self.samples.is_some() || self.axes.iter().any(|a| a.key.starts_with("tube."))
    }

    /// The tube spec at a point.
    fn spec(&self, values: &[f64]) -> anyhow::Result<TubeSpec> {
        let mut spec = self.draws.spec()?;
        for (a, &v) in self.axes.iter().zip(values) {
            let g = || Grade::new(v as u8).map_err(anyhow::Error::from);
            match a.key.as_str() {
                "tube.outer_diameter" => spec.outer_mm = v,
                "tube.inner_diameter" => spec.inner_mm = v,
                "tube.outer_grade" => spec.outer_grade = g()?,
                "tube.inner_grade" => spec.inner_grade = g()?,
                "tube.grade" => {
                    spec.outer_grade = g()?;
                    spec.inner_grade = g()?;
                }
                _ => {}
            }
        }
        Ok(spec)
    }

    fn columns(&self) -> String {
        let mut c = vec!["index".to_string(), "point".into(), "sample".into()];
        c.extend(self.axes.iter().map(|a| a.key.clone()));
        if self.has_tube() {
            c.extend(["outer_diameter_mm".into(), "inner_diameter_mm".into()]);
        }
        c.extend(["peak_mid_defl_m", "t_peak_s", "omega_end_rad_s", "f1_hz"].map(String::from));
        c.join(",")
    }
}

/// One run's result: a line of samples.csv.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Row {
    index: u64,
    tube: Option<(f64, f64)>,
    peak: f64,
    t_peak: f64,
    omega_end: f64,
    f1: f64,
}

impl Row {
    fn line(&self, study: &Study) -> String {
        let per = study.per_point();
        let (p, m) = (self.index / per, self.index % per);
        let mut s = format!("{},{p},{m}", self.index);
        for (a, v) in study.axes.iter().zip(study.point(p)) {
            let _ = write!(s, ",{}", a.show(v));
        }
        if let Some((o, i)) = self.tube {
            let _ = write!(s, ",{o},{i}");
        }
        let _ = write!(
            s,
            ",{:e},{},{},{}",
            self.peak, self.t_peak, self.omega_end, self.f1
        );
        s
    }

    /// A line back: its point columns must be the study's.
    fn parse(line: &str, index: u64, study: &Study) -> anyhow::Result<Row> {
        let f: Vec<&str> = line.split(',').collect();
        let tube = usize::from(study.has_tube()) * 2;
        let want = 3 + study.axes.len() + tube + 4;
        anyhow::ensure!(f.len() == want, "{} columns, not {want}", f.len());
        let num = |k: usize| -> anyhow::Result<f64> {
            f[k].parse::<f64>()
                .with_context(|| format!("column {} ({:?}) is not a number", k + 1, f[k]))
        };
        let me = Row {
            index,
            tube: None,
            peak: 0.0,
            t_peak: 0.0,
            omega_end: 0.0,
            f1: 0.0,
        };
        // The index, point, sample and key columns are the study's own.
        let prefix = me.line(study);
        let head = prefix
            .split(',')
            .take(3 + study.axes.len())
            .collect::<Vec<_>>();
        anyhow::ensure!(
            f[..head.len()] == head[..],
            "its index and point columns {:?} are not sample {index}'s {:?}",
            &f[..head.len()],
            head
        );
        let k = head.len();
        let tube = if study.has_tube() {
            Some((num(k)?, num(k + 1)?))
        } else {
            None
        };
        let k = k + usize::from(study.has_tube()) * 2;
        Ok(Row {
            index,
            tube,
            peak: num(k)?,
            t_peak: num(k + 1)?,
            omega_end: num(k + 2)?,
            f1: num(k + 3)?,
        })
    }
}

/// Parses `KEY=A:B:N` (or `KEY=ITa:ITb`) against the config's keys.
fn parse_axis(text: &str, declared: &[(String, ParameterValue)]) -> anyhow::Result<Axis> {
    let bad = |why: String| -> anyhow::Error { BadInput(format!("--set {text}: {why}")).into() };
    let (key, range) = text
        .split_once('=')
        .ok_or_else(|| bad("expected KEY=A:B:N".into()))?;
    let key = key.trim().to_string();
    let parts: Vec<&str> = range.split(':').map(str::trim).collect();
    if key.ends_with("grade") && TUBE_KEYS.contains(&key.as_str()) {
        if parts.len() != 2 {
            return Err(bad("a grade range is ITa:ITb, e.g. IT8:IT13".into()));
        }
        let g = |s: &str| -> anyhow::Result<u8> {
            s.parse::<Grade>()
                .map(|g| g.number())
                .map_err(|e| bad(e.to_string()))
        };
        let (a, b) = (g(parts[0])?, g(parts[1])?);
        if a > b {
            return Err(bad(format!(
                "IT{a} is above IT{b}: give the finer grade first"
            )));
        }
        return Ok(Axis {
            key,
            values: (a..=b).map(f64::from).collect(),
            integer: true,
        });
    }
    let integer = if TUBE_KEYS.contains(&key.as_str()) {
        false
    } else {
        match declared.iter().find(|(k, _)| *k == key) {
            None => {
                let near: Vec<&str> = declared
                    .iter()
                    .map(|(k, _)| k.as_str())
                    .filter(|k| {
                        let tail = key.rsplit('.').next().unwrap_or(&key);
                        k.ends_with(tail) || k.starts_with(key.split('.').next().unwrap_or(""))
                    })
                    .take(8)
                    .collect();
                return Err(bad(format!(
                    "no such key in the config{}; the rod's tube is tube.outer_diameter, \
                     tube.inner_diameter, tube.outer_grade, tube.inner_grade, tube.grade",
                    if near.is_empty() {
                        String::new()
                    } else {
                        format!(" (near: {})", near.join(", "))
                    }
                )));
            }
            Some(_) if key.starts_with("node.") || key.starts_with("rig.") => {
                return Err(bad(
                    "the node's and the rig's keys do not change an offline run".into(),
                ))
            }
            Some((_, ParameterValue::Double(_))) => false,
            Some((_, ParameterValue::Integer(_))) => true,
            Some(_) => return Err(bad("not a numeric key".into())),
        }
    };
    if parts.len() != 3 {
        return Err(bad("expected A:B:N, e.g. 0.1:0.5:5".into()));
    }
    let num = |s: &str, what: &str| -> anyhow::Result<f64> {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(format!("{what} {s:?} is not a finite number")))
    };
    let (a, b) = (num(parts[0], "A")?, num(parts[1], "B")?);
    let n: usize = parts[2]
        .parse()
        .map_err(|_| bad(format!("N {:?} is not a whole number", parts[2])))?;
    if n == 0 {
        return Err(bad("N must be at least 1".into()));
    }
    if a > b {
        return Err(bad(format!("A = {a} is above B = {b}")));
    }
    if n == 1 && a != b {
        return Err(bad(format!(
            "N = 1 takes one value, but A = {a} and B = {b} differ"
        )));
    }
    if n > 1 && a == b {
        return Err(bad(format!(
            "N = {n} values of a range that is one value, {a}"
        )));
    }
    let values: Vec<f64> = (0..n)
        .map(|i| {
            if n == 1 || i == 0 {
                a
            } else if i == n - 1 {
                b
            } else {
                a + (b - a) * i as f64 / (n - 1) as f64
            }
        })
        .collect();
    if integer && values.iter().any(|v| v.fract() != 0.0) {
        return Err(bad(format!(
            "{key} is a whole number, and {a}..{b} in {n} steps is not: {values:?}"
        )));
    }
    Ok(Axis {
        key,
        values,
        integer,
    })
}

/// The model at each grid point, checked before anything runs.
fn grid_models(study: &Study, text: &str) -> anyhow::Result<Vec<ModelConfig>> {
    let base = ros_parameters(text, "/flexcrank")
        .map_err(|e| anyhow::Error::new(e).context(BadInput(format!("in {}", study.config))))?;
    (0..study.points())
        .map(|p| {
            let values = study.point(p);
            let mut m = base.clone();
            for (a, &v) in study.axes.iter().zip(&values) {
                if !a.key.starts_with("tube.") {
                    let value = if a.integer {
                        Value::Number((v as i64).into())
                    } else {
                        Value::Number(v.into())
                    };
                    set_dotted(&mut m, &a.key, value);
                }
            }
            let what = || {
                let at: Vec<String> = study
                    .axes
                    .iter()
                    .zip(&values)
                    .map(|(a, &v)| format!("{} = {}", a.key, a.show(v)))
                    .collect();
                format!("grid point {p} ({})", at.join(", "))
            };
            let model = Params::from_mapping(m)
                .map_err(|e| anyhow::Error::new(e).context(BadInput(what())))?
                .model;
            if study.has_tube() {
                let spec = study
                    .spec(&values)
                    .map_err(|e| e.context(BadInput(what())))?;
                spec.evaluate()
                    .map_err(|e| anyhow::Error::new(e).context(BadInput(what())))?;
            }
            Ok(model)
        })
        .collect()
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if let Some(MergeCommand::Merge(m)) = a.merge {
        return merge(m);
    }
    let Some(config_path) = a.config.clone() else {
        return Err(BadInput("--config is required".into()).into());
    };
    let (text, base) = super::read_config(&config_path)?;
    let declared = base.declared();
    let axes = a
        .sets
        .iter()
        .map(|s| parse_axis(s, &declared))
        .collect::<anyhow::Result<Vec<_>>>()?;
    for (i, x) in axes.iter().enumerate() {
        let clash = |y: &Axis| {
            y.key == x.key
                || (y.is_grade()
                    && x.is_grade()
                    && (y.key == "tube.grade" || x.key == "tube.grade"))
        };
        if let Some(y) = axes[..i].iter().find(|y| clash(y)) {
            return Err(BadInput(format!("--set {}: {} is swept already", x.key, y.key)).into());
        }
    }
    if a.samples == Some(0) {
        return Err(BadInput("--samples must be at least 1".into()).into());
    }
    if a.samples.is_none() {
        if let Some(g) = axes.iter().find(|x| x.is_grade()) {
            return Err(BadInput(format!(
                "--set {}: a grade changes only the band the tube is drawn in; sweep it with --samples M",
                g.key
            ))
            .into());
        }
    }
    let study = Study {
        command: "sweep".into(),
        config: config_path.display().to_string(),
        config_sha256: sha256_hex(text.as_bytes()),
        axes,
        samples: a.samples,
        draws: Draws::from(&a.draw),
    };
    let n = study
        .runs()
        .ok_or_else(|| BadInput("the grid times --samples is too many runs".into()))?;
    let shard = a.shard.resolve()?;
    let models = grid_models(&study, &text)?;
    let steps = models
        .iter()
        .map(|m| steps_for(a.draw.duration, m.dt, "--duration", false))
        .collect::<Result<Vec<_>, _>>()?;
    let range = match shard {
        Some(s) => s.range(n).map_err(|e| BadInput(format!("--shard: {e}")))?,
        None => 0..n,
    };
    let (rows, run) = run_parallel(range.clone(), "run", |i| {
        let p = i / study.per_point();
        one(&study, &models[p as usize], steps[p as usize], i)
            .with_context(|| format!("sample {i}"))
    })?;
    match shard {
        Some(s) => {
            let mut text = String::with_capacity(rows.len() * 120);
            text.push_str(&study.columns());
            text.push('\n');
            for r in &rows {
                text.push_str(&r.line(&study));
                text.push('\n');
            }
            let json = serde_json::to_value(&study).context("cannot encode the study")?;
            let elapsed = run.elapsed_s;
            write_shard(&a.out, s, n, json, &text, run)?;
            eprintln!(
                "shard {s}: runs {}..{} written to {} in {elapsed:.1} s",
                range.start,
                range.end,
                a.out.display()
            );
            Ok(())
        }
        None => {
            let mut out = Outputs::create(&a.out, &study)?;
            for r in &rows {
                out.push(r)?;
            }
            out.finish()
        }
    }
}

fn one(study: &Study, model: &ModelConfig, steps: u64, index: u64) -> anyhow::Result<Row> {
    let per = study.per_point();
    let (p, m) = (index / per, index % per);
    let (cfg, tube) = if study.has_tube() {
        let spec = study.spec(&study.point(p))?;
        let (o, i) = match study.samples {
            Some(_) => {
                let d = draw_tube(
                    &spec,
                    study.draws.seed,
                    m,
                    study.draws.distribution.distribution(),
                )?;
                (d.outer_mm, d.inner_mm)
            }
            None => (spec.outer_mm, spec.inner_mm),
        };
        let tube = Tube::new(o, i)?;
        (with_rod_tube(model, &tube)?, Some((o, i)))
    } else {
        (model.clone(), None)
    };
    let r = study::run(&cfg, steps, |_| {})?;
    Ok(Row {
        index,
        tube,
        peak: r.peak_mid_defl,
        t_peak: r.t_peak,
        omega_end: r.omega_end,
        f1: study::first_frequency(&cfg)?,
    })
}

fn merge(m: MergeArgs) -> anyhow::Result<()> {
    let (shards, study): (_, Study) = open_study(&m.shards, "sweep")?;
    if study.runs() != Some(shards.header.n) {
        return Err(BadInput(format!(
            "cannot merge: the shards' grid ({} axes) and samples do not make the {} runs their headers count",
            study.axes.len(),
            shards.header.n
        ))
        .into());
    }
    let mut out = Outputs::create(&m.out, &study)?;
    shards.each_row(&study.columns(), |index, line| {
        out.push(&Row::parse(line, index, &study)?)
    })?;
    out.finish()
}

/// One grid point's figures.
#[derive(Debug, Clone)]
struct Point {
    values: Vec<f64>,
    peak: flexcrank::stats::Summary,
    f1_mean: f64,
    omega_end_mean: f64,
}

/// The outputs, fed rows in index order: samples.csv streams, each point
/// is summarised when its last sample arrives.
struct Outputs {
    dir: PathBuf,
    study: Study,
    csv: Streamed,
    next: u64,
    current: Vec<Row>,
    points: Vec<Point>,
}

impl Outputs {
    fn create(dir: &Path, study: &Study) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output directory {}", dir.display()))?;
        let mut csv = Streamed::create(&dir.join("samples.csv"))?;
        csv.line(&study.columns())?;
        Ok(Outputs {
            dir: dir.to_path_buf(),
            study: study.clone(),
            csv,
            next: 0,
            current: Vec::new(),
            points: Vec::new(),
        })
    }

    fn push(&mut self, r: &Row) -> anyhow::Result<()> {
        anyhow::ensure!(
            r.index == self.next,
            "run {} where {} belongs",
            r.index,
            self.next
        );
        self.next += 1;
        self.csv.line(&r.line(&self.study))?;
        self.current.push(*r);
        if self.current.len() as u64 == self.study.per_point() {
            let rows = std::mem::take(&mut self.current);
            let p = r.index / self.study.per_point();
            let mean =
                |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).sum::<f64>() / rows.len() as f64;
            self.points.push(Point {
                values: self.study.point(p),
                peak: summarize(&rows.iter().map(|r| r.peak).collect::<Vec<_>>()),
                f1_mean: mean(&|r| r.f1),
                omega_end_mean: mean(&|r| r.omega_end),
            });
        }
        Ok(())
    }

    fn finish(self) -> anyhow::Result<()> {
        let Outputs {
            dir,
            study,
            csv,
            next,
            points,
            ..
        } = self;
        let runs = study.runs().unwrap_or(0);
        anyhow::ensure!(next == runs, "{next} runs of {runs}");
        csv.commit()?;
        let sampled = study.samples.is_some();
        let mut head: Vec<String> = study.axes.iter().map(|a| a.key.clone()).collect();
        if sampled {
            head.extend(
                [
                    "samples",
                    "peak_mean_m",
                    "peak_p5_m",
                    "peak_p50_m",
                    "peak_p95_m",
                    "peak_std_m",
                    "peak_spread_pct",
                    "f1_mean_hz",
                    "omega_end_mean_rad_s",
                ]
                .map(String::from),
            );
        } else {
            head.extend(["peak_mid_defl_m", "f1_hz", "omega_end_rad_s"].map(String::from));
        }
        let mut table = Table::new(&head);
        let mut md = Table::new(&head);
        for p in &points {
            let mut cells: Vec<String> = study
                .axes
                .iter()
                .zip(&p.values)
                .map(|(a, &v)| a.show(v))
                .collect();
            let mut shown = cells.clone();
            if sampled {
                let s = &p.peak;
                let spread = spread_pct(p);
                cells.extend([
                    study.per_point().to_string(),
                    format!("{:e}", s.mean),
                    format!("{:e}", s.p5),
                    format!("{:e}", s.p50),
                    format!("{:e}", s.p95),
                    format!("{:e}", s.std),
                    spread.to_string(),
                    p.f1_mean.to_string(),
                    p.omega_end_mean.to_string(),
                ]);
                shown.extend([
                    study.per_point().to_string(),
                    format!("{:.3} µm", s.mean * 1e6),
                    format!("{:.3} µm", s.p5 * 1e6),
                    format!("{:.3} µm", s.p50 * 1e6),
                    format!("{:.3} µm", s.p95 * 1e6),
                    format!("{:.3} µm", s.std * 1e6),
                    format!("{spread:.2} %"),
                    format!("{:.2} Hz", p.f1_mean),
                    format!("{:.3} rad/s", p.omega_end_mean),
                ]);
            } else {
                cells.extend([
                    format!("{:e}", p.peak.mean),
                    p.f1_mean.to_string(),
                    p.omega_end_mean.to_string(),
                ]);
                shown.extend([
                    format!("{:.3} µm", p.peak.mean * 1e6),
                    format!("{:.2} Hz", p.f1_mean),
                    format!("{:.3} rad/s", p.omega_end_mean),
                ]);
            }
            table.row(&cells);
            md.row(&shown);
        }
        write_atomic(&dir.join("points.csv"), table.csv().as_bytes())?;
        let figures = figures(&dir, &study, &points)?;
        let mut s = String::new();
        let keys: Vec<String> = study
            .axes
            .iter()
            .map(|a| {
                format!(
                    "{} over {} .. {} ({} values)",
                    a.key,
                    a.show(a.values[0]),
                    a.show(a.values[a.values.len() - 1]),
                    a.values.len()
                )
            })
            .collect();
        let _ = write!(
            s,
            "# Design sweep\n\n\
             Config {}; {}; {} s per run{}.\n\n{}\n{}",
            study.config,
            keys.join(", "),
            study.draws.duration,
            match study.samples {
                Some(m) => format!(
                    "; at each point {m} tubes drawn in the bands ({:?}, seed {}; sample m of every point from random stream m)",
                    study.draws.distribution, study.draws.seed
                ),
                None => String::new(),
            },
            md.markdown(),
            figures
        );
        write_atomic(&dir.join("summary.md"), s.as_bytes())?;
        print!("{s}");
        Ok(())
    }
}

/// The peak's spread at a point: (p95 − p5) / p50, %.
fn spread_pct(p: &Point) -> f64 {
    100.0 * (p.peak.p95 - p.peak.p5) / p.peak.p50
}

/// The figures for one or two keys; their markdown.
fn figures(dir: &Path, study: &Study, points: &[Point]) -> anyhow::Result<String> {
    let sampled = study.samples.is_some();
    match study.axes.as_slice() {
        [x] => {
            let pts = |f: &dyn Fn(&Point) -> f64| -> Vec<(f64, f64)> {
                points.iter().map(|p| (p.values[0], f(p))).collect()
            };
            let (p50, p5, p95) = (
                pts(&|p| p.peak.p50 * 1e6),
                pts(&|p| p.peak.p5 * 1e6),
                pts(&|p| p.peak.p95 * 1e6),
            );
            let mut series = vec![Series {
                label: if sampled { "median" } else { "peak" },
                color: plotters::style::BLUE,
                points: &p50,
            }];
            if sampled {
                series.push(Series {
                    label: "5th percentile",
                    color: plotters::style::RGBColor(120, 120, 120),
                    points: &p5,
                });
                series.push(Series {
                    label: "95th percentile",
                    color: plotters::style::RGBColor(200, 60, 60),
                    points: &p95,
                });
            }
            let (lo, hi) = (x.values[0], x.values[x.values.len() - 1]);
            let pad = if hi > lo { 0.0 } else { 0.5 };
            let label = x.label();
            save(
                &dir.join("peak"),
                &Figure::Lines(LineFigure {
                    title: "Peak rod midspan deflection over the sweep",
                    x_label: &label,
                    y_label: "peak |mid_defl|, µm",
                    series,
                    x_range: (lo - pad, hi + pad),
                }),
            )?;
            Ok("![peak](peak.png)\n".into())
        }
        [x, y] => {
            let grid = |f: &dyn Fn(&Point) -> f64| -> Vec<Vec<f64>> {
                (0..y.values.len())
                    .map(|j| {
                        (0..x.values.len())
                            .map(|i| f(&points[i * y.values.len() + j]))
                            .collect()
                    })
                    .collect()
            };
            let (xl, yl) = (x.label(), y.label());
            let peak = grid(&|p| p.peak.p50 * 1e6);
            save(
                &dir.join("heat_peak"),
                &Figure::Heat(HeatFigure {
                    title: if sampled {
                        "Median peak rod midspan deflection, µm"
                    } else {
                        "Peak rod midspan deflection, µm"
                    },
                    x_label: &xl,
                    y_label: &yl,
                    value_label: "µm",
                    xs: &x.values,
                    ys: &y.values,
                    values: &peak,
                }),
            )?;
            let mut md = "![peak](heat_peak.png)".to_string();
            if sampled {
                let spread = grid(&spread_pct);
                save(
                    &dir.join("heat_spread"),
                    &Figure::Heat(HeatFigure {
                        title: "Spread of the peak, (p95 − p5) / p50, %",
                        x_label: &xl,
                        y_label: &yl,
                        value_label: "%",
                        xs: &x.values,
                        ys: &y.values,
                        values: &spread,
                    }),
                )?;
                md.push_str(" ![spread](heat_spread.png)");
            }
            md.push('\n');
            Ok(md)
        }
        _ => Ok("(No figure: a figure shows one or two keys.)\n".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::super::study::DistArg;
    use super::*;

    fn declared() -> Vec<(String, ParameterValue)> {
        Params::from_yaml(
            flexcrank::ros::params::PAPER_MAX_STIFFNESS_YAML,
            "flexcrank",
        )
        .unwrap()
        .declared()
    }

    #[test]
    fn ranges_are_parsed_and_checked() {
        let d = declared();
        let a = parse_axis("torque.mt0=0.5:1.5:3", &d).unwrap();
        assert_eq!(a.values, vec![0.5, 1.0, 1.5]);
        // The last value is B itself, not A plus rounding.
        let a = parse_axis("slider.mass=0.1:0.7:7", &d).unwrap();
        assert_eq!(a.values[6], 0.7);
        let g = parse_axis("tube.grade=IT8:IT13", &d).unwrap();
        assert_eq!(g.values, vec![8.0, 9.0, 10.0, 11.0, 12.0, 13.0]);
        for (text, why) in [
            ("torque.mt00=1:2:3", "no such key"),
            ("node.publish_rate=1:2:2", "do not change an offline run"),
            ("torque.mt0=1:2:0", "at least 1"),
            ("torque.mt0=2:1:3", "above B"),
            ("torque.mt0=1:2:1", "N = 1 takes one value"),
            ("torque.mt0=1:1:3", "one value"),
            ("torque.mt0=1:x:3", "B \"x\" is not a finite number"),
            ("torque.mt0=1:2", "expected A:B:N"),
            ("torque.mt0", "expected KEY=A:B:N"),
            ("tube.grade=IT13:IT8", "finer grade first"),
            ("tube.grade=IT8:IT30", "IT30"),
            ("mesh.n_rod=2:5:3", "whole number"),
        ] {
            let e = parse_axis(text, &d).unwrap_err().to_string();
            assert!(e.contains(why), "{text}: {e}");
        }
    }

    #[test]
    fn points_run_first_key_slowest_and_rows_read_back() {
        let d = declared();
        let study = Study {
            command: "sweep".into(),
            config: "c.yaml".into(),
            config_sha256: String::new(),
            axes: vec![
                parse_axis("torque.mt0=1:2:2", &d).unwrap(),
                parse_axis("tube.grade=IT9:IT11", &d).unwrap(),
            ],
            samples: Some(4),
            draws: Draws {
                seed: 1,
                distribution: DistArg::Uniform,
                duration: 0.1,
                outer_diameter: 16.0,
                inner_diameter: 10.0,
                outer_grade: "IT11".into(),
                inner_grade: "IT12".into(),
            },
        };
        assert_eq!(study.points(), 6);
        assert_eq!(study.point(0), vec![1.0, 9.0]);
        assert_eq!(study.point(2), vec![1.0, 11.0]);
        assert_eq!(study.point(3), vec![2.0, 9.0]);
        let r = Row {
            index: 13,
            tube: Some((15.93, 10.07)),
            peak: 1.234_567_890_123e-5,
            t_peak: 0.123,
            omega_end: 17.5,
            f1: 263.25,
        };
        let line = r.line(&study);
        assert!(line.starts_with("13,3,1,2,IT9,15.93,10.07,"), "{line}");
        assert_eq!(Row::parse(&line, 13, &study).unwrap(), r);
        // A row of another index or point is refused.
        assert!(Row::parse(&line, 14, &study).is_err());
        assert_eq!(line.split(',').count(), study.columns().split(',').count());
    }
}
