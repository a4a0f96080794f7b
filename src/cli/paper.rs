//! `flexcrank paper`: the paper's Table 1 and Figure 3, reproduced.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use flexcrank::model::modal_analysis;
use flexcrank::study::paper::{table1, Table1Row};
use flexcrank::study::{self, RunSummary};
use flexcrank::ModelConfig;
use plotters::style::RGBColor;

use super::output::{write_atomic, CsvOut, ProgressGroup};
use super::plot::{save, Figure, LineFigure, Series};
use super::steps_for;
use super::table::Table;

/// Reproduces the paper: Table 1 recomputed from ISO 286 beside the printed
/// values, both stiffness cases simulated with the paper's one-way model
/// (the presets config/paper-max-stiffness.yaml and
/// config/paper-min-stiffness.yaml, built in) and the stiff one also with
/// the coupled model, Figure 3 redrawn (rod midspan deflection, node 3,
/// against time; also zoomed on the start-up and on the last revolution)
/// with the three curves, and a markdown summary. Writes into DIR:
/// summary.md, table1.csv, max-stiffness.csv, min-stiffness.csv,
/// max-stiffness-coupled.csv (every solver step), figure3*.png and
/// figure3*.svg. The runs go in parallel.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output directory (created if missing; files in it are replaced).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Simulated time per case, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 1.0)]
    duration: f64,
}

/// One simulated case.
struct Case {
    name: &'static str,
    label: &'static str,
    config: ModelConfig,
    color: RGBColor,
    /// (t, mid_defl in µm) every step.
    trace: Vec<(f64, f64)>,
    /// (t, φ) every step.
    angle: Vec<(f64, f64)>,
    summary: Option<RunSummary>,
}

const BLUE: RGBColor = RGBColor(31, 90, 180);
const RED: RGBColor = RGBColor(200, 40, 40);
const GREEN: RGBColor = RGBColor(20, 140, 60);

pub fn run(a: Args) -> anyhow::Result<()> {
    let steps = steps_for(
        a.duration,
        ModelConfig::paper_max_stiffness().dt,
        "--duration",
        false,
    )?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create output directory {}", a.out.display()))?;
    let table = table1()?;
    let mut cases = [
        Case {
            name: "max-stiffness",
            label: "maximal stiffness (wall 3.00 mm)",
            config: ModelConfig::paper_max_stiffness(),
            color: BLUE,
            trace: Vec::new(),
            angle: Vec::new(),
            summary: None,
        },
        Case {
            name: "min-stiffness",
            label: "minimal stiffness (wall 2.87 mm)",
            config: ModelConfig::paper_min_stiffness(),
            color: RED,
            trace: Vec::new(),
            angle: Vec::new(),
            summary: None,
        },
        Case {
            name: "max-stiffness-coupled",
            label: "maximal stiffness, coupled model",
            config: ModelConfig::paper_max_stiffness()
                .edited(|r| r.formulation = flexcrank::model::FormulationKind::Coupled)
                .expect("the preset with another formulation is valid"),
            color: GREEN,
            trace: Vec::new(),
            angle: Vec::new(),
            summary: None,
        },
    ];
    let group = ProgressGroup::new();
    std::thread::scope(|scope| -> anyhow::Result<()> {
        let handles: Vec<_> = cases
            .iter_mut()
            .map(|case| {
                let bar = group.bar(steps, case.name);
                let out = a.out.join(format!("{}.csv", case.name));
                scope.spawn(move || simulate_case(case, steps, &out, &bar))
            })
            .collect();
        for h in handles {
            h.join()
                .map_err(|_| anyhow::anyhow!("a simulation thread panicked"))??;
        }
        Ok(())
    })?;
    let mut written = vec![a.out.join("summary.md")];
    written.extend(cases.iter().map(|c| a.out.join(format!("{}.csv", c.name))));
    written.extend(figures(&a.out, &cases)?);
    write_atomic(&a.out.join("table1.csv"), table1_csv(&table).as_bytes())?;
    written.push(a.out.join("table1.csv"));
    let summary = summary_md(&table, &cases, a.duration, &written)?;
    write_atomic(&a.out.join("summary.md"), summary.as_bytes())?;
    print!("{summary}");
    Ok(())
}

fn simulate_case(
    case: &mut Case,
    steps: u64,
    out: &Path,
    bar: &super::output::Progress,
) -> anyhow::Result<()> {
    let sim_names = flexcrank::Simulator::new(&case.config)
        .context("cannot start the simulator")?
        .dof_names()
        .to_vec();
    let mut csv = CsvOut::create(out, &sim_names, None)?;
    case.trace.reserve(steps as usize + 1);
    case.angle.reserve(steps as usize + 1);
    let mut failure = None;
    let mut n = 0u64;
    let summary = study::run(&case.config, steps, |s| {
        case.trace.push((s.time, s.mid_defl * 1e6));
        case.angle.push((s.time, s.phi));
        if failure.is_none() {
            if let Err(e) = csv.row(s) {
                failure = Some(e);
            }
        }
        n += 1;
        if n.is_multiple_of(4096) {
            bar.set(n);
        }
    })
    .with_context(|| format!("simulating {}", case.name))?;
    bar.finish();
    if let Some(e) = failure {
        return Err(e);
    }
    csv.finish()?;
    case.summary = Some(summary);
    Ok(())
}

fn figures(dir: &Path, cases: &[Case]) -> anyhow::Result<Vec<PathBuf>> {
    let t_end = cases[0].trace.last().map_or(0.0, |p| p.0);
    // The last revolution of the stiff case's crank.
    let phi = &cases[0].angle;
    let phi_end = phi.last().map_or(0.0, |p| p.1);
    let t_rev = phi
        .iter()
        .rev()
        .find(|p| p.1 <= phi_end - 2.0 * std::f64::consts::PI)
        .map_or(0.0, |p| p.0);
    let windows = [
        (
            "figure3",
            "Midspan deflection of the connecting rod (node 3)".to_string(),
            (0.0, t_end),
        ),
        (
            "figure3_startup",
            "Start-up transient: midspan deflection (node 3)".to_string(),
            (0.0, t_end.min(0.05)),
        ),
        (
            "figure3_last_revolution",
            format!("Last crank revolution ({t_rev:.3} s to {t_end:.3} s): midspan deflection"),
            (t_rev, t_end),
        ),
    ];
    let mut out = Vec::new();
    for (stem, title, range) in windows {
        let fig = LineFigure {
            title: &title,
            x_label: "time, s",
            y_label: "rod midspan deflection, µm",
            series: cases
                .iter()
                .map(|c| Series {
                    label: c.label,
                    color: c.color,
                    points: &c.trace,
                })
                .collect(),
            x_range: if range.1 > range.0 {
                range
            } else {
                (0.0, t_end.max(1e-9))
            },
        };
        out.extend(save(&dir.join(stem), &Figure::Lines(fig))?);
    }
    Ok(out)
}

fn table1_csv(rows: &[Table1Row]) -> String {
    let mut t = Table::new(&[
        "section",
        "outer_diameter_mm",
        "inner_diameter_mm",
        "wall_mm",
        "area_m2",
        "second_moment_m4",
        "paper_area_m2",
        "paper_second_moment_m4",
        "area_rel_diff",
        "second_moment_rel_diff",
    ]);
    for r in rows {
        t.row(&[
            r.name.to_string(),
            r.tube.outer_diameter_mm.to_string(),
            r.tube.inner_diameter_mm.to_string(),
            r.tube.wall_mm.to_string(),
            format!("{:e}", r.tube.area_m2),
            format!("{:e}", r.tube.second_moment_m4),
            format!("{:e}", r.paper.0),
            format!("{:e}", r.paper.1),
            format!("{:e}", r.rel_diff.0),
            format!("{:e}", r.rel_diff.1),
        ]);
    }
    t.csv()
}

fn summary_md(
    table: &[Table1Row],
    cases: &[Case],
    duration: f64,
    files: &[PathBuf],
) -> anyhow::Result<String> {
    let mut t1 = Table::new(&[
        "section",
        "outer mm",
        "inner mm",
        "wall mm",
        "A m² (computed)",
        "A m² (Table 1)",
        "ΔA",
        "I m⁴ (computed)",
        "I m⁴ (Table 1)",
        "ΔI",
        "diameters",
    ]);
    for r in table {
        t1.row(&[
            r.name.to_string(),
            format!("{:.3}", r.tube.outer_diameter_mm),
            format!("{:.3}", r.tube.inner_diameter_mm),
            format!("{:.3}", r.tube.wall_mm),
            format!("{:.4e}", r.tube.area_m2),
            format!("{:.3e}", r.paper.0),
            format!("{:+.2} %", 100.0 * r.rel_diff.0),
            format!("{:.4e}", r.tube.second_moment_m4),
            format!("{:.3e}", r.paper.1),
            format!("{:+.2} %", 100.0 * r.rel_diff.1),
            r.note.to_string(),
        ]);
    }
    let mut runs = Table::new(&[
        "case",
        "peak abs(mid_defl) µm",
        "at t s",
        "crank speed at end rad/s",
        "max crank speed rad/s",
        "crank angle at end rad",
    ]);
    let mut peaks = Vec::new();
    for c in cases {
        let r = c.summary.context("a case did not run")?;
        peaks.push(r.peak_mid_defl);
        runs.row(&[
            c.name.to_string(),
            format!("{:.4}", r.peak_mid_defl * 1e6),
            format!("{:.5}", r.t_peak),
            format!("{:.3}", r.omega_end),
            format!("{:.3}", r.omega_max),
            format!("{:.3}", r.phi_end),
        ]);
    }
    let modal: Vec<_> = cases
        .iter()
        .map(|c| modal_analysis(&c.config, 0.0))
        .collect::<Result<_, _>>()?;
    let mut head = vec!["mode".to_string()];
    for c in cases {
        head.push(format!("{} Hz", c.name));
        head.push("ζ".into());
    }
    let mut modes = Table::new(&head);
    for i in 0..4.min(modal[0].modes.len()) {
        let mut row = vec![(i + 1).to_string()];
        for m in &modal {
            row.push(format!("{:.2}", m.modes[i].frequency_hz));
            row.push(format!("{:.3e}", m.damping.damping_ratio(m.modes[i].omega)));
        }
        modes.row(&row);
    }
    let dt = cases[0].config.dt;
    let (alpha, beta) = (cases[0].config.damping.alpha, cases[0].config.damping.beta);
    let mut s = String::new();
    let _ = write!(
        s,
        "# The paper reproduced: Table 1 and Figure 3\n\n\
         ## Table 1 recomputed (ISO 286: Ø16 IT11 outside, Ø10 IT12 inside)\n\n{}\n\
         The simulations use Table 1's printed values (the presets), as the paper did.\n\n\
         ## Response over {duration} s (Δt = {dt:e} s, every step)\n\n{}\n\
         Peak ratio, min-stiffness / max-stiffness: {:.4}\n\n\
         ## Natural frequencies at φ = 0 and the damping ratio β gives them\n\n\
         ζ = α/(2ω) + βω/2 with α = {alpha} 1/s, β = {beta} s.\n\n{}\n## Files\n\n",
        t1.markdown(),
        runs.markdown(),
        peaks[1] / peaks[0],
        modes.markdown(),
    );
    for f in files {
        let name = f
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let _ = writeln!(s, "- {name}");
    }
    let (ked, cpl) = (
        cases[0].summary.context("a case did not run")?,
        cases[2].summary.context("a case did not run")?,
    );
    let _ = writeln!(
        s,
        "\n## What the coupling changes (maximal stiffness)\n\n\
         The coupled model lets the crank feel the rod: the shaft angle is a degree of \
         freedom, the joints sit on the deformed links, and the axial force stiffens the \
         bending. Peak |mid_defl| {:.4} µm coupled against {:.4} µm one-way ({:+.2} %); crank \
         speed at the end {:.3} against {:.3} rad/s; first elastic frequency at φ = 0 with \
         the crank free {:.2} Hz (the one-way model holds the crank's rotation at O: {:.2} Hz).",
        cpl.peak_mid_defl * 1e6,
        ked.peak_mid_defl * 1e6,
        100.0 * (cpl.peak_mid_defl / ked.peak_mid_defl - 1.0),
        cpl.omega_end,
        ked.omega_end,
        modal[2].modes[0].frequency_hz,
        modal[0].modes[0].frequency_hz,
    );
    let _ = writeln!(s, "\n![Figure 3](figure3.png)");
    Ok(s)
}
