//! `flexcrank simulate`: an offline run to CSV.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use flexcrank::{Simulator, State};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::{load_config, BadInput};

/// Runs the mechanism for a given time and writes the response to CSV.
///
/// Columns: t, phi, omega, alpha, psi, slider_x, slider_v, torque, mid_defl,
/// then every elastic DOF (u<n>, w<n> in m; theta<n> in rad; node numbers as
/// in the paper, O = 1; theta<n>_crank / theta<n>_rod at the crank pin).
/// SI units; phi is not wrapped. mid_defl is the rod midspan's transverse
/// deflection relative to the chord A–B. The torque source in the config
/// applies; `command` sources get zero supplied torque here.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mechanism config (ROS 2 parameter file), e.g. config/paper-max-stiffness.yaml.
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Simulated time, s.
    #[arg(long, value_name = "SECONDS")]
    duration: f64,
    /// CSV file to write (written to a temporary file, renamed when complete).
    #[arg(long, value_name = "FILE.csv")]
    output: PathBuf,
    /// Time between CSV rows, s; a multiple of the solver's dt. 0 writes every step.
    #[arg(long, value_name = "SECONDS", default_value_t = 1e-3)]
    sample_interval: f64,
}

/// How many solver steps make `seconds`, when it is a whole multiple of `dt`.
pub fn steps_for(seconds: f64, dt: f64, what: &str) -> Result<u64, BadInput> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        return Err(BadInput(format!(
            "{what} {seconds} must be a finite number >= 0"
        )));
    }
    let n = (seconds / dt).round();
    if (n * dt - seconds).abs() > 1e-9 * seconds.max(dt) {
        return Err(BadInput(format!(
            "{what} {seconds} s is not a whole multiple of the solver step dt = {dt} s"
        )));
    }
    if n > 1e12 {
        return Err(BadInput(format!(
            "{what} {seconds} s is too many steps of {dt} s"
        )));
    }
    Ok(n as u64)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let config = load_config(&a.config)?;
    let dt = config.dt;
    if !(a.duration.is_finite() && a.duration > 0.0) {
        return Err(BadInput(format!(
            "--duration {} must be a positive number of seconds",
            a.duration
        ))
        .into());
    }
    let total = steps_for(a.duration, dt, "--duration")?;
    let every = if a.sample_interval == 0.0 {
        1
    } else {
        steps_for(a.sample_interval, dt, "--sample-interval")?.max(1)
    };
    let mut sim = Simulator::new(&config).context("cannot start the simulator")?;
    let mut out = CsvOut::create(&a.output, &sim)?;
    out.row(sim.state())?;
    let bar = Progress::new(total);
    for n in 1..=total {
        let st = sim.step(0.0)?;
        if n % every == 0 || n == total {
            out.row(st)?;
        }
        if n % 1000 == 0 {
            bar.set(n);
        }
    }
    bar.finish();
    out.finish()?;
    eprintln!(
        "flexcrank: {} steps of {} s, {} rows written to {}",
        total,
        dt,
        total / every + 1,
        a.output.display()
    );
    Ok(())
}

/// Writes `v` as the shortest text that parses back to the same bits:
/// plain decimals for moderate magnitudes, exponent form for small or
/// large ones (elastic DOFs are ~1e-6 m).
fn write_number(w: &mut impl Write, v: f64) -> std::io::Result<()> {
    let a = v.abs();
    if v == 0.0 || (1e-3..1e7).contains(&a) {
        write!(w, "{v}")
    } else {
        write!(w, "{v:e}")
    }
}

/// A CSV file written to `<name>.partial` and renamed on success, so a
/// reader never sees a torn file.
struct CsvOut {
    w: BufWriter<File>,
    tmp: PathBuf,
    dest: PathBuf,
}

impl CsvOut {
    fn create(dest: &Path, sim: &Simulator) -> anyhow::Result<Self> {
        let mut tmp = dest.as_os_str().to_owned();
        tmp.push(".partial");
        let tmp = PathBuf::from(tmp);
        let f = File::create(&tmp)
            .with_context(|| format!("cannot create output {}", tmp.display()))?;
        let mut w = BufWriter::with_capacity(1 << 20, f);
        write!(w, "t,phi,omega,alpha,psi,slider_x,slider_v,torque,mid_defl")?;
        for n in sim.dof_names() {
            write!(w, ",{n}")?;
        }
        writeln!(w)?;
        Ok(CsvOut {
            w,
            tmp,
            dest: dest.to_path_buf(),
        })
    }

    fn row(&mut self, s: &State) -> anyhow::Result<()> {
        let w = &mut self.w;
        let head = [
            s.time, s.phi, s.omega, s.alpha, s.psi, s.slider_x, s.slider_v, s.torque, s.mid_defl,
        ];
        head.iter()
            .chain(&s.elastic)
            .enumerate()
            .try_for_each(|(i, &v)| {
                if i > 0 {
                    w.write_all(b",")?;
                }
                write_number(w, v)
            })
            .and_then(|_| writeln!(w))
            .with_context(|| format!("cannot write {}", self.tmp.display()))
    }

    fn finish(self) -> anyhow::Result<()> {
        let file = self
            .w
            .into_inner()
            .map_err(|e| e.into_error())
            .with_context(|| format!("cannot write {}", self.tmp.display()))?;
        file.sync_all()
            .with_context(|| format!("cannot flush {}", self.tmp.display()))?;
        std::fs::rename(&self.tmp, &self.dest).with_context(|| {
            format!(
                "cannot rename {} to {}",
                self.tmp.display(),
                self.dest.display()
            )
        })
    }
}

/// A progress bar on stderr, drawn only on a terminal and only once the run
/// has taken more than a second.
pub struct Progress {
    bar: ProgressBar,
    start: Instant,
    shown: std::cell::Cell<bool>,
    tty: bool,
}

impl Progress {
    pub fn new(total: u64) -> Self {
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {percent:>3}% {elapsed_precise} eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Progress {
            bar,
            start: Instant::now(),
            shown: std::cell::Cell::new(false),
            tty: std::io::stderr().is_terminal(),
        }
    }

    pub fn set(&self, pos: u64) {
        if self.tty && !self.shown.get() && self.start.elapsed() > Duration::from_secs(1) {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            self.shown.set(true);
        }
        self.bar.set_position(pos);
    }

    pub fn finish(&self) {
        if self.shown.get() {
            self.bar.finish_and_clear();
        }
    }
}
