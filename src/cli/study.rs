//! What `tolerance` and `sweep` share: running a shard of a study and
//! writing it whole, and reading a set of shards back for a merge, every
//! header checked before a row is read and every rows file checked against
//! its header's length and SHA-256 as it streams.

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use flexcrank::section::{Grade, TubeSpec};
use flexcrank::study::shard::{self, Header, RunInfo, ShardSpec};
use flexcrank::study::tolerance::Distribution;
use sha2::{Digest, Sha256};

use super::output::{partial_path, write_atomic, Progress};
use super::BadInput;

/// How a study draws and runs its tubes: the options `tolerance` and
/// `sweep` share.
#[derive(clap::Args, Debug)]
pub struct DrawArgs {
    /// Seed of the random draws.
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// Simulated time per run, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 1.0)]
    pub duration: f64,
    /// Distribution within each band: uniform, or normal (centred, σ = band/6, truncated to the band).
    #[arg(long, value_enum, default_value_t = DistArg::Uniform)]
    pub distribution: DistArg,
    /// Nominal outer diameter of the rod's tube, mm (paper: 16).
    #[arg(long, value_name = "MM", default_value_t = 16.0)]
    pub outer_diameter: f64,
    /// Nominal inner diameter of the rod's tube, mm (paper: 10).
    #[arg(long, value_name = "MM", default_value_t = 10.0)]
    pub inner_diameter: f64,
    /// ISO 286 grade of the outer diameter (paper: IT11).
    #[arg(long, value_name = "ITn", default_value = "IT11")]
    pub outer_grade: Grade,
    /// ISO 286 grade of the inner diameter (paper: IT12).
    #[arg(long, value_name = "ITn", default_value = "IT12")]
    pub inner_grade: Grade,
}

/// The distribution within a band, as the command line and a shard's
/// header name it.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DistArg {
    Uniform,
    Normal,
}

impl DistArg {
    pub fn distribution(self) -> Distribution {
        match self {
            DistArg::Uniform => Distribution::Uniform,
            DistArg::Normal => Distribution::TruncatedNormal,
        }
    }
}

/// [`DrawArgs`] as a study's header records them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Draws {
    pub seed: u64,
    pub distribution: DistArg,
    pub duration: f64,
    pub outer_diameter: f64,
    pub inner_diameter: f64,
    pub outer_grade: String,
    pub inner_grade: String,
}

impl From<&DrawArgs> for Draws {
    fn from(a: &DrawArgs) -> Self {
        Draws {
            seed: a.seed,
            distribution: a.distribution,
            duration: a.duration,
            outer_diameter: a.outer_diameter,
            inner_diameter: a.inner_diameter,
            outer_grade: a.outer_grade.to_string(),
            inner_grade: a.inner_grade.to_string(),
        }
    }
}

impl Draws {
    /// The nominal tube spec.
    ///
    /// # Errors
    /// A grade that does not parse (a damaged header).
    pub fn spec(&self) -> anyhow::Result<TubeSpec> {
        let grade = |g: &str| g.parse::<Grade>().map_err(anyhow::Error::from);
        Ok(TubeSpec {
            outer_mm: self.outer_diameter,
            inner_mm: self.inner_diameter,
            outer_grade: grade(&self.outer_grade)?,
            inner_grade: grade(&self.inner_grade)?,
        })
    }
}

/// A merge's arguments.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The shards' directories (each with shard.json and rows.csv), in any order, or a directory holding them as shard-*.
    #[arg(value_name = "SHARD_DIR", required = true)]
    pub shards: Vec<PathBuf>,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// The header file in a shard's directory.
pub const HEADER: &str = "shard.json";
/// The rows file in a shard's directory.
pub const ROWS: &str = "rows.csv";

/// How to split a study (`--shard K/N`, or `--shards N` with K from the
/// job's environment).
#[derive(clap::Args, Debug, Default)]
pub struct ShardArgs {
    /// Run only shard K of N (K from 0): samples ⌊K·n/N⌋ … ⌊(K+1)·n/N⌋ − 1. --out is then the shard's directory (shard.json and rows.csv), for `merge`.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Run one shard of N, K taken from the environment: SLURM_ARRAY_TASK_ID (a Slurm array task) or JOB_COMPLETION_INDEX (a Kubernetes Indexed Job). N is never taken from Slurm's task count: a rerun of a few indices changes it.
    #[arg(long, value_name = "N", conflicts_with = "shard")]
    shards: Option<u64>,
}

impl ShardArgs {
    /// The shard to run, or `None` for the whole study.
    ///
    /// # Errors
    /// [`BadInput`] for a spec that is not K/N with K < N, or `--shards`
    /// without (or with two disagreeing) index variables.
    pub fn resolve(&self) -> anyhow::Result<Option<ShardSpec>> {
        if let Some(s) = &self.shard {
            return Ok(Some(
                ShardSpec::parse(s).map_err(|e| BadInput(format!("--shard: {e}")))?,
            ));
        }
        let Some(n) = self.shards else {
            return Ok(None);
        };
        let var = |name: &str| std::env::var(name).ok().filter(|v| !v.is_empty());
        let from = |name: &str, v: String| -> anyhow::Result<u64> {
            v.trim().parse::<u64>().map_err(|_| {
                BadInput(format!("--shards: {name}={v:?} is not a whole number")).into()
            })
        };
        let k = match (var("SLURM_ARRAY_TASK_ID"), var("JOB_COMPLETION_INDEX")) {
            (Some(s), Some(j)) => {
                let (s, j) = (
                    from("SLURM_ARRAY_TASK_ID", s)?,
                    from("JOB_COMPLETION_INDEX", j)?,
                );
                if s != j {
                    return Err(BadInput(format!(
                        "--shards: SLURM_ARRAY_TASK_ID={s} and JOB_COMPLETION_INDEX={j} disagree"
                    ))
                    .into());
                }
                s
            }
            (Some(s), None) => from("SLURM_ARRAY_TASK_ID", s)?,
            (None, Some(j)) => from("JOB_COMPLETION_INDEX", j)?,
            (None, None) => {
                return Err(BadInput(
                    "--shards N takes the shard number from SLURM_ARRAY_TASK_ID or \
                     JOB_COMPLETION_INDEX, and neither is set (outside a job, use --shard K/N)"
                        .into(),
                )
                .into())
            }
        };
        Ok(Some(ShardSpec::new(k, n).map_err(|e| {
            BadInput(format!("--shards {n} with shard number {k}: {e}"))
        })?))
    }
}

/// SHA-256 of `bytes`, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

fn hex(d: &[u8]) -> String {
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of the running binary, hex.
///
/// # Errors
/// If /proc/self/exe cannot be read.
pub fn binary_sha256() -> anyhow::Result<String> {
    let exe = std::env::current_exe().context("cannot find the flexcrank binary")?;
    let mut f = File::open(&exe).with_context(|| format!("cannot read {}", exe.display()))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f
            .read(&mut buf)
            .with_context(|| format!("cannot read {}", exe.display()))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex(&h.finalize()))
}

/// CPU time of this process so far, all threads, s.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes the struct it is given; zeroed is a valid
    // rusage.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: a valid pointer to a rusage.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return f64::NAN;
    }
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// Runs `each` for every index of `indices` on every core, in parallel,
/// with a progress bar, and returns the results in index order, with where
/// and how long it ran. The first failure (in index order) is returned as
/// `each` made it (it says which item failed); a worker that panicked is
/// named as the `noun` and index it was running.
pub fn run_parallel<T: Send>(
    indices: std::ops::Range<u64>,
    noun: &str,
    each: impl Fn(u64) -> anyhow::Result<T> + Sync,
) -> anyhow::Result<(Vec<T>, RunInfo)> {
    let (start, cpu0) = (Instant::now(), cpu_seconds());
    let n = (indices.end - indices.start) as usize;
    let results: Vec<Mutex<Option<anyhow::Result<T>>>> = (0..n).map(|_| Mutex::new(None)).collect();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let bar = Progress::new(n as u64);
    let threads = std::thread::available_parallelism()
        .map_or(1, |t| t.get())
        .min(n.max(1));
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= n {
                    break;
                }
                let r = each(indices.start + i as u64);
                if let Ok(mut slot) = results[i].lock() {
                    *slot = Some(r);
                }
                bar.set(done.fetch_add(1, Ordering::SeqCst) as u64 + 1);
            });
        }
    });
    bar.finish();
    let mut out = Vec::with_capacity(n);
    for (i, slot) in results.into_iter().enumerate() {
        let index = indices.start + i as u64;
        let r = slot
            .into_inner()
            .map_err(|_| anyhow::anyhow!("{noun} {index}: worker panicked"))?
            .with_context(|| format!("{noun} {index} did not run"))?;
        out.push(r?);
    }
    let run = RunInfo {
        host: host(),
        elapsed_s: start.elapsed().as_secs_f64(),
        cpu_s: cpu_seconds() - cpu0,
        threads: threads as u64,
    };
    Ok((out, run))
}

/// Writes shard `spec` of a study into `dir`: `rows.csv` (the column
/// header line, then one line per sample), then `shard.json`, each whole.
/// A rerun replaces the shard's own earlier output; a directory holding
/// another study's shard is refused, and nothing is written.
///
/// # Errors
/// [`BadInput`] for a directory of another study; I/O errors naming the file.
pub fn write_shard(
    dir: &Path,
    spec: ShardSpec,
    n: u64,
    study: serde_json::Value,
    rows: &str,
    run: RunInfo,
) -> anyhow::Result<Header> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create shard directory {}", dir.display()))?;
    let header_path = dir.join(HEADER);
    if let Ok(text) = std::fs::read_to_string(&header_path) {
        if let Ok(old) = serde_json::from_str::<Header>(&text) {
            if old.study != study || old.shards != spec.shards || old.shard != spec.k {
                return Err(BadInput(format!(
                    "{} holds shard {}/{} of another study; remove it or choose another --out",
                    dir.display(),
                    old.shard,
                    old.shards
                ))
                .into());
            }
        }
        // A rerun: the old header goes first, so that a rerun cut short
        // never leaves a header over rows it does not describe.
        std::fs::remove_file(&header_path)
            .with_context(|| format!("cannot remove {}", header_path.display()))?;
    }
    let range = spec.range(n).map_err(|e| BadInput(e.to_string()))?;
    let count = rows.lines().count().saturating_sub(1) as u64;
    anyhow::ensure!(
        count == range.end - range.start,
        "shard {spec}: {count} rows for indices {}..{}",
        range.start,
        range.end
    );
    write_atomic(&dir.join(ROWS), rows.as_bytes())?;
    let header = Header {
        format: shard::FORMAT,
        flexcrank: env!("CARGO_PKG_VERSION").into(),
        binary_sha256: binary_sha256()?,
        study,
        n,
        shard: spec.k,
        shards: spec.shards,
        start: range.start,
        end: range.end,
        rows: count,
        rows_sha256: sha256_hex(rows.as_bytes()),
        run,
    };
    let text = serde_json::to_string_pretty(&header).context("cannot encode the shard header")?;
    write_atomic(&header_path, format!("{text}\n").as_bytes())?;
    Ok(header)
}

fn read_header(dir: &Path) -> Result<Header, String> {
    let path = dir.join(HEADER);
    let meta = std::fs::metadata(&path).map_err(|e| format!("no {HEADER} ({e})"))?;
    // A header is a few hundred bytes; anything large is not one.
    if meta.len() > 1 << 20 {
        return Err(format!(
            "{HEADER} is {} bytes, not a shard header",
            meta.len()
        ));
    }
    let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {HEADER}: {e}"))?;
    serde_json::from_str(&text).map_err(|e| format!("{HEADER} is damaged or torn ({e})"))
}

/// Opens the shards of a `command` study (`tolerance`, `sweep`) and
/// reads the study from their header.
///
/// # Errors
/// As [`open_shards`]; and [`BadInput`] for another command's shards or a
/// study the header does not hold whole.
pub fn open_study<S: serde::de::DeserializeOwned>(
    dirs: &[PathBuf],
    command: &str,
) -> anyhow::Result<(Shards, S)> {
    let shards = open_shards(dirs)?;
    match shards.header.study.get("command").and_then(|c| c.as_str()) {
        Some(c) if c == command => {}
        other => {
            let what = other.unwrap_or("unknown");
            return Err(BadInput(format!(
                "cannot merge: these are not {command} shards but {what} shards; use `flexcrank {what} merge`"
            ))
            .into());
        }
    }
    let study = serde_json::from_value(shards.header.study.clone()).map_err(|e| {
        BadInput(format!(
            "cannot merge: the shards' study is incomplete ({e})"
        ))
    })?;
    Ok((shards, study))
}

/// A checked set of shards, in shard order.
pub struct Shards {
    /// The first shard's header (all agree but for their ranges).
    pub header: Header,
    list: Vec<(PathBuf, Header)>,
}

/// `dirs` with each directory that is not a shard but holds `shard-*`
/// directories replaced by those (so a merge can be given the study's
/// directory instead of a glob of thousands of names).
fn expand(dirs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for d in dirs {
        if d.join(HEADER).exists() || !d.is_dir() {
            out.push(d.clone());
            continue;
        }
        let mut inner: Vec<PathBuf> = std::fs::read_dir(d)
            .with_context(|| format!("cannot list {}", d.display()))?
            .filter_map(Result::ok)
            .filter(|e| e.file_name().to_string_lossy().starts_with("shard-"))
            .map(|e| e.path())
            .filter(|p| p.is_dir())
            .collect();
        if inner.is_empty() {
            out.push(d.clone());
        } else {
            inner.sort();
            out.extend(inner);
        }
    }
    Ok(out)
}

/// Reads and checks the headers of `dirs` (see [`shard::check`]); a
/// directory of `shard-*` directories stands for them.
///
/// # Errors
/// [`BadInput`] naming the shard and what is wrong with it, and the array
/// indices to rerun where shards are missing.
pub fn open_shards(dirs: &[PathBuf]) -> anyhow::Result<Shards> {
    let dirs = &expand(dirs)?;
    let named: Vec<(String, Result<Header, String>)> = dirs
        .iter()
        .map(|d| (d.display().to_string(), read_header(d)))
        .collect();
    let order = shard::check(&named).map_err(|e| BadInput(format!("cannot merge: {e}")))?;
    let list: Vec<(PathBuf, Header)> = order
        .into_iter()
        .map(|i| {
            let h = named[i]
                .1
                .clone()
                .unwrap_or_else(|_| unreachable!("checked"));
            (dirs[i].clone(), h)
        })
        .collect();
    Ok(Shards {
        header: list[0].1.clone(),
        list,
    })
}

impl Shards {
    /// The bytes of every shard's rows file, as they are on disk.
    pub fn rows_bytes(&self) -> u64 {
        self.list
            .iter()
            .filter_map(|(dir, _)| std::fs::metadata(dir.join(ROWS)).ok())
            .map(|m| m.len())
            .sum()
    }

    /// Streams every shard's rows in order to `row` (with its index and
    /// the line), after checking each rows file's column line against
    /// `columns`, and, once it is read, its length and SHA-256 against its
    /// header. Prints a line per shard (found, rows, hash OK, where it ran).
    ///
    /// # Errors
    /// [`BadInput`] naming the shard whose rows are torn or foreign (and
    /// its array index to rerun), or `row`'s error with the shard and line.
    pub fn each_row(
        &self,
        columns: &str,
        mut row: impl FnMut(u64, &str) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let (mut cpu, mut wall) = (0.0, 0.0f64);
        for (dir, h) in &self.list {
            let path = dir.join(ROWS);
            let torn = |what: String| -> anyhow::Error {
                BadInput(format!(
                    "cannot merge: {}: {what}; rerun array index {}",
                    path.display(),
                    h.shard
                ))
                .into()
            };
            let file = File::open(&path).map_err(|e| torn(format!("cannot open ({e})")))?;
            let len = file.metadata().map(|m| m.len()).unwrap_or(0);
            let mut hasher = Sha256::new();
            let mut reader = BufReader::new(file);
            let mut line = String::new();
            let mut read_line = |line: &mut String| -> anyhow::Result<bool> {
                line.clear();
                let n = reader
                    .read_line(line)
                    .map_err(|e| torn(format!("cannot read ({e})")))?;
                hasher.update(line.as_bytes());
                Ok(n > 0)
            };
            if !read_line(&mut line)? || line.trim_end_matches('\n') != columns {
                return Err(torn(format!(
                    "its column line is not this study's ({:?})",
                    line.trim_end()
                )));
            }
            let mut index = h.start;
            while read_line(&mut line)? {
                if !line.ends_with('\n') {
                    return Err(torn(format!("row {index} is cut short (the file is torn)")));
                }
                if index >= h.end {
                    return Err(torn(format!("more rows than its {} ({len} bytes)", h.rows)));
                }
                row(index, line.trim_end_matches('\n'))
                    .with_context(|| format!("{}, the row of sample {index}", path.display()))?;
                index += 1;
            }
            if index != h.end {
                return Err(torn(format!(
                    "{} rows of {} (the file is torn)",
                    index - h.start,
                    h.rows
                )));
            }
            let got = hex(&hasher.finalize());
            if got != h.rows_sha256 {
                return Err(torn(format!(
                    "SHA-256 {}… where its header says {}… (the file was changed or damaged)",
                    &got[..12],
                    &h.rows_sha256[..h.rows_sha256.len().min(12)]
                )));
            }
            eprintln!(
                "shard {}/{}: {} found, {} rows ({}..{}), SHA-256 OK; ran {:.1} s on {} ({} threads, {:.1} CPU s)",
                h.shard,
                h.shards,
                dir.display(),
                h.rows,
                h.start,
                h.end,
                h.run.elapsed_s,
                h.run.host,
                h.run.threads,
                h.run.cpu_s
            );
            cpu += h.run.cpu_s;
            wall = wall.max(h.run.elapsed_s);
        }
        let per_cpu = if cpu > 0.0 {
            format!("{:.2} samples per CPU second", self.header.n as f64 / cpu)
        } else {
            "no CPU time recorded".into()
        };
        eprintln!(
            "{} shards, {} samples: {cpu:.1} CPU s in all, {per_cpu}; the longest shard {wall:.1} s",
            self.list.len(),
            self.header.n,
        );
        Ok(())
    }
}

/// A file written as it streams, under its `.partial` name until
/// [`Streamed::commit`] renames it into place; dropped uncommitted, the
/// partial file is removed.
pub struct Streamed {
    dest: PathBuf,
    tmp: PathBuf,
    out: Option<std::io::BufWriter<File>>,
}

impl Streamed {
    /// Starts `dest`.
    ///
    /// # Errors
    /// If the partial file cannot be created.
    pub fn create(dest: &Path) -> anyhow::Result<Self> {
        let tmp = partial_path(dest);
        let f = File::create(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
        Ok(Streamed {
            dest: dest.to_path_buf(),
            tmp,
            out: Some(std::io::BufWriter::with_capacity(1 << 20, f)),
        })
    }

    /// Appends a line.
    ///
    /// # Errors
    /// If the write fails.
    pub fn line(&mut self, text: &str) -> anyhow::Result<()> {
        if let Some(o) = &mut self.out {
            o.write_all(text.as_bytes())
                .and_then(|()| o.write_all(b"\n"))
                .with_context(|| format!("cannot write {}", self.tmp.display()))?;
        }
        Ok(())
    }

    /// Flushes, syncs and renames into place.
    ///
    /// # Errors
    /// If any of those fails.
    pub fn commit(mut self) -> anyhow::Result<()> {
        if let Some(o) = self.out.take() {
            let f = o.into_inner().map_err(|e| {
                anyhow::anyhow!("cannot write {}: {}", self.tmp.display(), e.error())
            })?;
            f.sync_all()
                .with_context(|| format!("cannot write {}", self.tmp.display()))?;
        }
        std::fs::rename(&self.tmp, &self.dest).with_context(|| {
            format!(
                "cannot rename {} to {}",
                self.tmp.display(),
                self.dest.display()
            )
        })
    }
}

impl Drop for Streamed {
    fn drop(&mut self) {
        if self.out.is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
