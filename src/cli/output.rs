//! Writing results: CSV rows that round-trip, files that appear whole,
//! progress bars that only show on a terminal.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use flexcrank::State;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

pub use flexcrank::files::{partial_path, write_atomic};

/// Writes `v` as the shortest text that parses back to the same bits:
/// plain decimals for moderate magnitudes, exponent form for small or
/// large ones (elastic DOFs are ~1e-6 m).
pub fn write_number(w: &mut impl Write, v: f64) -> std::io::Result<()> {
    let a = v.abs();
    if v == 0.0 || (1e-3..1e7).contains(&a) {
        write!(w, "{v}")
    } else {
        write!(w, "{v:e}")
    }
}

/// A CSV file written to `<name>.partial` and renamed on success, so a
/// reader never sees a torn file.
pub struct CsvOut {
    w: BufWriter<File>,
    tmp: PathBuf,
    dest: PathBuf,
}

impl CsvOut {
    /// Creates `<dest>.partial` and writes the header: the simulate columns,
    /// then the elastic DOF names.
    pub fn create(dest: &Path, dof_names: &[String]) -> anyhow::Result<Self> {
        let tmp = partial_path(dest);
        let f = File::create(&tmp)
            .with_context(|| format!("cannot create output {}", tmp.display()))?;
        let mut w = BufWriter::with_capacity(1 << 20, f);
        write!(w, "t,phi,omega,alpha,psi,slider_x,slider_v,torque,mid_defl")?;
        for n in dof_names {
            write!(w, ",{n}")?;
        }
        writeln!(w)?;
        Ok(CsvOut {
            w,
            tmp,
            dest: dest.to_path_buf(),
        })
    }

    /// Appends one state.
    pub fn row(&mut self, s: &State) -> anyhow::Result<()> {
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

    /// Flushes, syncs and renames into place.
    pub fn finish(self) -> anyhow::Result<()> {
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
    group: Option<MultiProgress>,
    start: Instant,
    shown: Arc<AtomicBool>,
    tty: bool,
}

/// Several bars drawn together (parallel runs).
pub struct ProgressGroup {
    multi: MultiProgress,
    start: Instant,
    shown: Arc<AtomicBool>,
}

fn style() -> ProgressStyle {
    ProgressStyle::with_template("{prefix:>18} {bar:40} {percent:>3}% {elapsed_precise} eta {eta}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
}

impl ProgressGroup {
    /// An empty, hidden group.
    pub fn new() -> Self {
        ProgressGroup {
            multi: MultiProgress::with_draw_target(ProgressDrawTarget::hidden()),
            start: Instant::now(),
            shown: Arc::new(AtomicBool::new(false)),
        }
    }

    /// A bar of `total` units in the group, labelled.
    pub fn bar(&self, total: u64, label: &str) -> Progress {
        let bar = self.multi.add(ProgressBar::new(total));
        bar.set_style(style());
        bar.set_prefix(label.to_string());
        Progress {
            bar,
            group: Some(self.multi.clone()),
            start: self.start,
            shown: Arc::clone(&self.shown),
            tty: std::io::stderr().is_terminal(),
        }
    }
}

impl Progress {
    /// A lone bar for `total` units.
    pub fn new(total: u64) -> Self {
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
        bar.set_style(style());
        Progress {
            bar,
            group: None,
            start: Instant::now(),
            shown: Arc::new(AtomicBool::new(false)),
            tty: std::io::stderr().is_terminal(),
        }
    }

    /// Moves the bar.
    pub fn set(&self, pos: u64) {
        if self.tty
            && !self.shown.load(Ordering::Relaxed)
            && self.start.elapsed() > Duration::from_secs(1)
            && !self.shown.swap(true, Ordering::SeqCst)
        {
            match &self.group {
                Some(m) => m.set_draw_target(ProgressDrawTarget::stderr()),
                None => self.bar.set_draw_target(ProgressDrawTarget::stderr()),
            }
        }
        self.bar.set_position(pos);
    }

    /// Clears the bar.
    pub fn finish(&self) {
        if self.shown.load(Ordering::SeqCst) {
            self.bar.finish_and_clear();
        }
    }
}
