//! The work-precision benchmark against Exudyn: for each code, formulation
//! and step, the error against a converged reference and the wall time,
//! measured interleaved in one invocation. Run it through
//! `benches/peers/work-precision` (which builds and finds the Python with
//! Exudyn); by hand:
//!
//!     PY=target/exudyn-venv/bin/python target/release/examples/work_precision [ROUNDS]
//!
//! - **The reference:** Exudyn's 8-element ANCF rod (geometrically exact)
//!   at h = 2.5·10⁻⁶ s over [0, 2] s, the paper's torque law, full Newton
//!   to an increment of 1e-12: an independent converged solution, not
//!   flexcrank's. The timed Exudyn runs use the fixed-step comparison's
//!   settings (generalized-α in Newmark form, modified Newton, relTol 1e-7,
//!   absTol 1e-6 N; see `exudyn_args` for why not 1e-9).
//!   Computed once and cached in target/work-precision/ under the hash of
//!   its inputs (the script, its arguments, Exudyn's version).
//! - **The runs:** Exudyn at h ∈ {1, 2, 5, 10, 20}·10⁻⁵ s; flexcrank's
//!   coupled and KED formulations at n_rod = 8 at the same steps and at
//!   5·10⁻⁴ and 10⁻³ s, the coupled one with generalized-α at
//!   config/hil.yaml's ρ∞ = 0.8, and the coupled one with the period
//!   correction (`period_correction`) at the divisors of 1 ms up to
//!   10⁻³ s (which its start refuses), the last also with a Newton
//!   tolerance of 10⁻⁶ (`newton_tolerance`) instead of 10⁻⁹. Each a whole
//!   command (`simulate`, the script) over 2 s with a CSV row of the
//!   same seven columns every 1 ms (`COLUMNS`), onto a tmpfs where there
//!   is one (`Scratch`: the disk's sync in neither code's time), timed
//!   from start to exit; ROUNDS rounds (default 3), every case once per
//!   round, the best time kept; after each, the same command over 1 ms
//!   (its fixed cost: process, start, output), best kept too.
//! - **The errors:** rms and max of mid_defl's difference from the
//!   reference at the 1-ms rows, as a share of the reference's peak
//!   |mid_defl|; and |Δφ(2 s)|.
//! - **What the error is:** the largest line of each error's spectrum
//!   and the share of the error's energy within ±15 Hz of it: at the
//!   steps that meet 0.5 %, both codes' errors are the first elastic
//!   mode's (~245 Hz loaded), the period error of a second-order rule.
//! - **Output:** a table, target/work-precision/work_precision.png (error
//!   against time per simulated second, log–log, a line per code and
//!   formulation), and the headline: at an equal error of 0.5 % rms, the
//!   time of flexcrank's cheapest run that meets it over Exudyn's; then
//!   how much of each is the fixed cost, and the ratio beyond it (what a
//!   long run approaches); the same at 0.1 %, and at 0.5 % with
//!   |Δφ(2 s)| within 10⁻³ rad too (the configs' rule for their step).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use plotters::prelude::*;
use sha2::{Digest, Sha256};

const DURATION: f64 = 2.0;
const EXUDYN_STEPS: [f64; 5] = [1e-5, 2e-5, 5e-5, 1e-4, 2e-4];
const FLEX_STEPS: [f64; 7] = [1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3];
/// The period-corrected series' steps: the divisors of 1 ms up to the
/// first the start refuses (10⁻³ s: the mechanism's mass indefinite).
const CORRECTED_STEPS: [f64; 9] = [
    1e-5,
    2e-5,
    5e-5,
    1e-4,
    2e-4,
    2.5e-4,
    1.0 / 3000.0,
    5e-4,
    1e-3,
];
const REFERENCE_STEP: f64 = 2.5e-6;
/// The columns flexcrank writes: those the script writes, so that both
/// codes format and write the same numbers.
const COLUMNS: &str = "t,phi,omega,psi,slider_x,slider_v,mid_defl";
const GOAL_RMS: f64 = 0.5;
/// The drift of φ at 2 s the configs' choice of step also holds to, rad.
const GOAL_DPHI: f64 = 1e-3;
/// A tighter accuracy, where the period correction's order shows more.
const FINE_RMS: f64 = 0.1;
/// flexcrank's series: name, formulation, spectral radius, period
/// correction, Newton tolerance (None: the default 10⁻⁹).
type Series = (&'static str, &'static str, f64, bool, Option<f64>);
const FLEX_CODES: [Series; 5] = [
    ("flexcrank coupled, n_rod = 8", "coupled", 1.0, false, None),
    ("flexcrank KED, n_rod = 8", "ked", 1.0, false, None),
    (
        "flexcrank coupled, rho_inf 0.8, n_rod = 8",
        "coupled",
        0.8,
        false,
        None,
    ),
    (
        "flexcrank coupled, period-corrected, n_rod = 8",
        "coupled",
        1.0,
        true,
        None,
    ),
    (
        "flexcrank coupled, period-corrected, Newton 1e-6, n_rod = 8",
        "coupled",
        1.0,
        true,
        Some(1e-6),
    ),
];

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> String {
    std::env::var("PY").expect("PY: the Python with Exudyn (benches/peers/setup-venv prints it)")
}

/// (t, phi, mid_defl) rows of a CSV with those columns named.
fn columns(path: &Path) -> Vec<(f64, f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let at = |n: &str| head.iter().position(|h| *h == n).expect(n);
    let (t, p, d) = (at("t"), at("phi"), at("mid_defl"));
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let f = |i: usize| v[i].parse::<f64>().expect("a number");
            (f(t), f(p), f(d))
        })
        .collect()
}

/// One case: a label, the code's line in the figure, and its command.
struct Case {
    code: &'static str,
    h: f64,
    program: String,
    args: Vec<String>,
    csv: PathBuf,
}

impl Case {
    /// The same command over FLOOR_DURATION, into another file: what the
    /// command costs whatever it simulates (the process, the start, the
    /// output's opening and closing).
    fn floor_args(&self) -> Vec<String> {
        let mut a = self.args.clone();
        let mut set = |key: &str, value: String| {
            let i = a.iter().position(|x| x == key).expect(key);
            a[i + 1] = value;
        };
        set("--duration", FLOOR_DURATION.to_string());
        set(
            "--output",
            self.csv.with_extension("floor.csv").display().to_string(),
        );
        a
    }
}

/// Where the timed runs write their CSVs: a directory of this run's own on
/// the tmpfs at /dev/shm where there is one, so that neither code's time
/// counts the disk (flexcrank syncs its CSV before it renames it into
/// place, which costs 3–4 ms of a 2-s command on a virtual disk; the
/// script does not sync), else `fallback`. Removed when dropped, a panic's
/// unwinding included, where it is on the tmpfs.
struct Scratch(PathBuf, bool);

impl Scratch {
    fn new(fallback: &Path) -> Self {
        let shm = Path::new("/dev/shm");
        let tmpfs = std::fs::read_to_string("/proc/mounts").is_ok_and(|m| {
            m.lines().any(|l| {
                let mut f = l.split_whitespace();
                (f.nth(1), f.next()) == (Some("/dev/shm"), Some("tmpfs"))
            })
        });
        if tmpfs {
            let d = shm.join(format!("flexcrank-work-precision-{}", std::process::id()));
            if std::fs::create_dir(&d).is_ok() {
                return Scratch(d, true);
            }
        }
        Scratch(fallback.to_path_buf(), false)
    }

    fn describe(&self) -> String {
        if self.1 {
            format!(
                "{} (tmpfs: the disk's sync is in neither code's time)",
                self.0.display()
            )
        } else {
            format!(
                "{} (no tmpfs at /dev/shm: flexcrank's times include its CSV's sync, the script's do not)",
                self.0.display()
            )
        }
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if self.1 {
            // Best effort: a directory left in /dev/shm is named by its PID.
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// The simulated time of a case's floor run, s: one CSV interval.
const FLOOR_DURATION: f64 = 0.001;

/// The script's arguments at step `h`: for a timed run, its speed-peer
/// settings (modified Newton, relTol 1e-7, absTol 1e-6 N: 1e-9 N is below
/// the residual's round-off floor of a few 1e-8 N with 8 elements, and
/// Newton stalls in the first steps; the script's docstring); for the
/// reference, full Newton to an increment of 1e-12.
fn exudyn_args(h: f64, csv: &Path, reference: bool) -> Vec<String> {
    let newton: [&str; 6] = if reference {
        [
            "--newton",
            "full",
            "--inc-tol",
            "1e-12",
            "--rel-tol",
            "1e-7",
        ]
    } else {
        [
            "--newton",
            "modified",
            "--rel-tol",
            "1e-7",
            "--abs-tol",
            "1e-6",
        ]
    };
    let mut v: Vec<String> = vec![
        repo()
            .join("benches/peers/exudyn_slider_crank.py")
            .display()
            .to_string(),
        "--elements".into(),
        "8".into(),
        "--duration".into(),
        DURATION.to_string(),
        "--h".into(),
        format!("{h:e}"),
        "--output".into(),
        csv.display().to_string(),
    ];
    v.extend(newton.iter().map(|a| a.to_string()));
    v
}

/// Wall seconds of a whole command, or the last line it printed on
/// stderr if it failed (a step too large for the model stops the run).
fn run(program: &str, args: &[String]) -> Result<f64, String> {
    let t = Instant::now();
    let o = Command::new(program)
        .args(args)
        .output()
        .expect("start the case");
    if o.status.success() {
        Ok(t.elapsed().as_secs_f64())
    } else {
        let err = String::from_utf8_lossy(&o.stderr);
        Err(err.lines().last().unwrap_or("no message").to_string())
    }
}

/// The preset at n_rod = 8, in formulation `f`, at step `h`, with
/// spectral radius `rho` (1: Newmark) and the period correction where
/// `period`.
fn config(dir: &Path, f: &str, h: f64, rho: f64, period: bool, tol: Option<f64>) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("config/paper-max-stiffness.yaml"))
        .expect("the preset");
    let mut out = String::new();
    let (mut rod, mut dt, mut form) = (false, false, false);
    for line in text.lines() {
        let trimmed = line.trim_start();
        let indent = &line[..line.len() - trimmed.len()];
        if trimmed.starts_with("n_rod:") {
            out.push_str(&format!("{indent}n_rod: 8\n"));
            rod = true;
        } else if trimmed.starts_with("dt:") {
            out.push_str(&format!("{indent}dt: {h:e}\n"));
            out.push_str(&format!("{indent}spectral_radius: {rho}\n"));
            out.push_str(&format!("{indent}period_correction: {period}\n"));
            if let Some(t) = tol {
                out.push_str(&format!("{indent}newton_tolerance: {t:e}\n"));
            }
            dt = true;
        } else if trimmed.starts_with("formulation:") {
            out.push_str(&format!("{indent}formulation: {f}\n"));
            form = true;
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    assert!(
        rod && dt && form,
        "the preset has n_rod, dt and formulation keys"
    );
    let path = dir.join(format!("{f}-{rho}-{period}-{tol:?}-{h:e}.yaml"));
    std::fs::write(&path, out).expect("write a config");
    path
}

struct Measured {
    code: &'static str,
    h: f64,
    /// The error's spectrum: its largest line, Hz, and the share of the
    /// error's energy within ±BAND_HZ of it.
    error_peak_hz: f64,
    error_share: f64,
    rms_pct: f64,
    max_pct: f64,
    dphi: f64,
    wall_per_s: f64,
    /// The floor run's wall time, s (`Case::floor_args`), or why none of
    /// its runs succeeded.
    fixed: Result<f64, String>,
    /// Wall time beyond the floor per simulated second.
    beyond_per_s: f64,
}

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .map_or(3, |a| a.parse().expect("ROUNDS"));
    let py = python();
    let dir = repo().join("target/work-precision");
    std::fs::create_dir_all(&dir).expect("target/work-precision");
    // The reference, cached under the hash of what decides it.
    let script =
        std::fs::read(repo().join("benches/peers/exudyn_slider_crank.py")).expect("the script");
    let version = Command::new(&py)
        .args(["-c", "import exudyn; print(exudyn.config.Version())"])
        .output()
        .expect("python");
    let mut h = Sha256::new();
    h.update(&script);
    h.update(&version.stdout);
    h.update(format!("{:?}", exudyn_args(REFERENCE_STEP, Path::new(""), true)).as_bytes());
    let key: String = h.finalize()[..8]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    let out = Scratch::new(&dir);
    let reference = dir.join(format!("reference-{key}.csv"));
    if !reference.exists() {
        let tmp = dir.join(format!("reference-{key}.csv.partial"));
        eprintln!("computing the reference (Exudyn, h = {REFERENCE_STEP:e} s, {DURATION} s): a minute or two");
        let secs = run(&py, &exudyn_args(REFERENCE_STEP, &tmp, true))
            .unwrap_or_else(|e| panic!("the reference failed: {e}"));
        std::fs::rename(&tmp, &reference).expect("rename the reference");
        eprintln!("reference: {secs:.1} s");
    }
    let r = columns(&reference);
    let peak = r.iter().map(|x| x.2.abs()).fold(0.0, f64::max);
    let phi_end = r.last().expect("rows").1;

    let mut cases: Vec<Case> = Vec::new();
    for &h in &EXUDYN_STEPS {
        let csv = out.0.join(format!("exudyn-{h:e}.csv"));
        cases.push(Case {
            code: "Exudyn (ANCF, 8 elements)",
            h,
            program: py.clone(),
            args: exudyn_args(h, &csv, false),
            csv,
        });
    }
    for (code, f, rho, period, tol) in FLEX_CODES {
        let steps: &[f64] = if period {
            &CORRECTED_STEPS
        } else {
            &FLEX_STEPS
        };
        for &h in steps {
            let csv = out.0.join(format!("{f}-{rho}-{period}-{tol:?}-{h:e}.csv"));
            let cfg = config(&dir, f, h, rho, period, tol);
            cases.push(Case {
                code,
                h,
                program: common::flexcrank_exe().display().to_string(),
                args: vec![
                    "simulate".into(),
                    "--config".into(),
                    cfg.display().to_string(),
                    "--duration".into(),
                    DURATION.to_string(),
                    "--sample-interval".into(),
                    "0.001".into(),
                    "--columns".into(),
                    COLUMNS.into(),
                    "--output".into(),
                    csv.display().to_string(),
                ],
                csv,
            });
        }
    }
    let mut best = vec![f64::INFINITY; cases.len()];
    let mut failed: Vec<Option<String>> = vec![None; cases.len()];
    // Each case's fastest floor run, or the last failure while none ran.
    let mut floor: Vec<Result<f64, String>> = vec![Err("no run".into()); cases.len()];
    for round in 0..rounds {
        for (i, c) in cases.iter().enumerate() {
            if failed[i].is_some() {
                continue;
            }
            match run(&c.program, &c.args) {
                Ok(t) => best[i] = best[i].min(t),
                Err(e) => failed[i] = Some(e),
            }
            match (run(&c.program, &c.floor_args()), &floor[i]) {
                (Ok(t), Ok(b)) => floor[i] = Ok(b.min(t)),
                (Ok(t), Err(_)) => floor[i] = Ok(t),
                (Err(e), Err(_)) => floor[i] = Err(e),
                (Err(_), Ok(_)) => {}
            }
        }
        eprintln!("round {} of {rounds} done", round + 1);
    }
    println!("outputs: {}", out.describe());
    let mut results = Vec::new();
    for (((c, &wall), fixed), f) in cases.iter().zip(&best).zip(floor).zip(&failed) {
        if let Some(e) = f {
            println!("{} at h = {:e} s stopped: {e}", c.code, c.h);
            continue;
        }
        let x = columns(&c.csv);
        let n = x.len().min(r.len());
        assert!(n > 1000, "{}: {} rows", c.csv.display(), x.len());
        let mut sq = 0.0;
        let mut worst: f64 = 0.0;
        let mut error = Vec::with_capacity(n);
        for k in 0..n {
            assert!(
                (x[k].0 - r[k].0).abs() < 1e-9,
                "{}: row {k} at t = {}, the reference's at {}",
                c.csv.display(),
                x[k].0,
                r[k].0
            );
            let d = x[k].2 - r[k].2;
            error.push(d);
            sq += d * d;
            worst = worst.max(d.abs());
        }
        let (error_peak_hz, error_share) = spectrum_peak(&error, r[1].0 - r[0].0);
        results.push(Measured {
            code: c.code,
            h: c.h,
            error_peak_hz,
            error_share,
            rms_pct: 100.0 * (sq / n as f64).sqrt() / peak,
            max_pct: 100.0 * worst / peak,
            dphi: (x[n - 1].1 - phi_end).abs(),
            wall_per_s: wall / DURATION,
            beyond_per_s: fixed
                .as_ref()
                .map_or(f64::NAN, |t| (wall - t) / (DURATION - FLOOR_DURATION)),
            fixed,
        });
    }
    println!(
        "date: {}; reference: Exudyn h = {REFERENCE_STEP:e} s, peak |mid_defl| {:.3} µm, φ(2 s) = {phi_end:.6} rad",
        String::from_utf8_lossy(
            &Command::new("date")
                .args(["-u", "+%Y-%m-%d %H:%M UTC"])
                .output()
                .map(|o| o.stdout)
                .unwrap_or_default()
        )
        .trim(),
        peak * 1e6
    );
    println!(
        "| code | h, s | rms, % of peak | max, % | abs(Δφ(2 s)), rad | wall per simulated s |"
    );
    println!("|---|---|---|---|---|---|");
    for x in &results {
        println!(
            "| {} | {:e} | {:.3} | {:.3} | {:.2e} | {:.4} s |",
            x.code, x.h, x.rms_pct, x.max_pct, x.dphi, x.wall_per_s
        );
    }
    println!(
        "What the error is: its largest spectral line and the share of its energy within ±{BAND_HZ} Hz of it"
    );
    println!("| code | h, s | error's line, Hz | share |");
    println!("|---|---|---|---|");
    for x in &results {
        println!(
            "| {} | {:e} | {:.1} | {:.0} % |",
            x.code,
            x.h,
            x.error_peak_hz,
            100.0 * x.error_share
        );
    }
    // The cheapest run of `code` within `goal` % rms and `dphi` rad.
    let cheapest = |code: &str, goal: f64, dphi: f64| {
        results
            .iter()
            .filter(|x| x.code == code && x.rms_pct <= goal && x.dphi <= dphi)
            .min_by(|a, b| a.wall_per_s.total_cmp(&b.wall_per_s))
    };
    // The headline at 0.5 %, word for word, then the same at a
    // tighter 0.1 %.
    for goal in [GOAL_RMS, FINE_RMS] {
        let exu = cheapest("Exudyn (ANCF, 8 elements)", goal, f64::INFINITY);
        for (code, ..) in FLEX_CODES {
            match (cheapest(code, goal, f64::INFINITY), exu) {
                (Some(f), Some(e)) => {
                    println!(
                        "at {goal} % rms: {code} at h = {:e} s takes {:.4} s per simulated s, Exudyn at h = {:e} s {:.4} s: Exudyn / flexcrank = {:.1}",
                        f.h, f.wall_per_s, e.h, e.wall_per_s, e.wall_per_s / f.wall_per_s
                    );
                    match (&f.fixed, &e.fixed) {
                        (Ok(ff), Ok(ef)) => println!(
                            "  of which the fixed cost (the command over {FLOOR_DURATION} s): flexcrank {:.1} ms of {:.1}, Exudyn {:.0} ms of {:.0}; beyond it, per simulated s: flexcrank {:.4} s, Exudyn {:.4} s: Exudyn / flexcrank = {:.1}",
                            1e3 * ff,
                            1e3 * f.wall_per_s * DURATION,
                            1e3 * ef,
                            1e3 * e.wall_per_s * DURATION,
                            f.beyond_per_s,
                            e.beyond_per_s,
                            e.beyond_per_s / f.beyond_per_s
                        ),
                        (Err(why), _) => println!(
                            "  of which the fixed cost (the command over {FLOOR_DURATION} s): not measured, flexcrank's floor run failed: {why}"
                        ),
                        (_, Err(why)) => println!(
                            "  of which the fixed cost (the command over {FLOOR_DURATION} s): not measured, Exudyn's floor run failed: {why}"
                        ),
                    }
                }
                _ => println!("at {goal} % rms: {code}: no run of both codes meets it"),
            }
        }
    }
    // The same with φ held too, as the configs' choice of step holds it
    // (config/hil.yaml): the rms of mid_defl says nothing of the drift
    // of the rigid motion, and at large steps the drift is the larger
    // error.
    let exu = cheapest("Exudyn (ANCF, 8 elements)", GOAL_RMS, GOAL_DPHI);
    for (code, ..) in FLEX_CODES {
        match (cheapest(code, GOAL_RMS, GOAL_DPHI), exu) {
            (Some(f), Some(e)) => println!(
                "at {GOAL_RMS} % rms and abs(Δφ(2 s)) <= {GOAL_DPHI:e} rad: {code} at h = {:e} s takes {:.4} s per simulated s, Exudyn at h = {:e} s {:.4} s: Exudyn / flexcrank = {:.1}",
                f.h, f.wall_per_s, e.h, e.wall_per_s, e.wall_per_s / f.wall_per_s
            ),
            _ => println!(
                "at {GOAL_RMS} % rms and abs(Δφ(2 s)) <= {GOAL_DPHI:e} rad: {code}: no run of both codes meets it"
            ),
        }
    }
    plot(&dir.join("work_precision.png"), &results);
    println!("figure: {}", dir.join("work_precision.png").display());
}

/// Half the width of the band about the error's largest line, Hz: the
/// first mode's frequency moves by about that much over a crank turn.
const BAND_HZ: f64 = 15.0;

/// The discrete Fourier transform of `e` (samples `dt` apart) at every
/// bin from 0 to Nyquist: the frequency of its largest magnitude, and the
/// share of the one-sided energy (Parseval) within ±BAND_HZ of it.
fn spectrum_peak(e: &[f64], dt: f64) -> (f64, f64) {
    let n = e.len();
    let df = 1.0 / (n as f64 * dt);
    let power: Vec<f64> = (0..=n / 2)
        .map(|k| {
            let w = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            let (mut re, mut im) = (0.0, 0.0);
            for (j, v) in e.iter().enumerate() {
                let (s, c) = (w * j as f64).sin_cos();
                re += v * c;
                im -= v * s;
            }
            re * re + im * im
        })
        .collect();
    let (peak, _) =
        power.iter().enumerate().fold(
            (0, f64::NEG_INFINITY),
            |b, (k, &p)| if p > b.1 { (k, p) } else { b },
        );
    let total: f64 = power.iter().sum();
    let band: f64 = power
        .iter()
        .enumerate()
        .filter(|(k, _)| ((*k as f64 - peak as f64) * df).abs() <= BAND_HZ)
        .map(|(_, p)| p)
        .sum();
    (
        peak as f64 * df,
        if total > 0.0 { band / total } else { 0.0 },
    )
}

fn plot(path: &Path, results: &[Measured]) {
    // The bitmap backend draws text with ab_glyph from a registered font.
    if plotters::style::register_font(
        "sans-serif",
        plotters::style::FontStyle::Normal,
        dejavu::sans::regular(),
    )
    .is_err()
    {
        eprintln!("work_precision: the embedded font was refused; the figure has no text");
    }
    let lo_t = results
        .iter()
        .map(|x| x.wall_per_s)
        .fold(f64::INFINITY, f64::min);
    let hi_t = results.iter().map(|x| x.wall_per_s).fold(0.0, f64::max);
    let lo_e = results
        .iter()
        .map(|x| x.rms_pct)
        .fold(f64::INFINITY, f64::min);
    let hi_e = results.iter().map(|x| x.rms_pct).fold(0.0, f64::max);
    let root = BitMapBackend::new(path, (1200, 700)).into_drawing_area();
    root.fill(&WHITE).expect("draw");
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Work-precision: mid_defl error against an Exudyn reference at h = 2.5e-6 s",
            ("sans-serif", 24),
        )
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(80)
        .build_cartesian_2d(
            (lo_t * 0.7..hi_t * 1.4).log_scale(),
            (lo_e * 0.7..hi_e * 1.4).log_scale(),
        )
        .expect("axes");
    chart
        .configure_mesh()
        .x_desc("wall time per simulated second, s")
        .y_desc("rms of mid_defl's error, % of its peak")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .expect("mesh");
    chart
        .draw_series(LineSeries::new(
            [(lo_t * 0.7, GOAL_RMS), (hi_t * 1.4, GOAL_RMS)],
            BLACK.mix(0.4),
        ))
        .expect("goal")
        .label("0.5 % rms")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.4)));
    for (code, color) in [
        ("Exudyn (ANCF, 8 elements)", RGBColor(200, 60, 60)),
        ("flexcrank coupled, n_rod = 8", RGBColor(30, 90, 200)),
        ("flexcrank KED, n_rod = 8", RGBColor(60, 160, 60)),
        (
            "flexcrank coupled, rho_inf 0.8, n_rod = 8",
            RGBColor(150, 60, 200),
        ),
        (
            "flexcrank coupled, period-corrected, n_rod = 8",
            RGBColor(230, 140, 20),
        ),
        (
            "flexcrank coupled, period-corrected, Newton 1e-6, n_rod = 8",
            RGBColor(20, 170, 170),
        ),
    ] {
        let pts: Vec<(f64, f64)> = results
            .iter()
            .filter(|x| x.code == code)
            .map(|x| (x.wall_per_s, x.rms_pct))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .expect("line")
            .label(code)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))
            .expect("points");
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .expect("legend");
    root.present().expect("write the figure");
}
