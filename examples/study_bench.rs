//! What a study costs: samples per core-second of `tolerance` on this
//! machine, and a merge of many samples (time and peak RSS), with the same
//! samples in few and in many shards, to show that the merge's memory
//! follows the samples and not the shards.
//!
//! target/release/examples/study_bench [SAMPLES] [RUN_SAMPLES]
//!
//! - The merge's shards are written here, with real tube draws and
//!   made-up results (a merge reads rows, it does not run them), in
//!   target/study-bench/; then `flexcrank tolerance merge` runs on them as
//!   a child, its wall time and peak RSS measured (getrusage of children).
//!   SAMPLES: 10⁶ by default.
//! - `flexcrank tolerance` on config/paper-max-stiffness.yaml, 1 s a
//!   sample, RUN_SAMPLES (default 32) on every core: samples per second
//!   of wall time and per CPU second.
//!
//! Prints one line per figure; the README's table is made from them.

mod common;

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use flexcrank::section::Tube;
use flexcrank::study::paper::paper_rod_spec;
use flexcrank::study::shard::{Header, RunInfo, ShardSpec, FORMAT};
use flexcrank::study::tolerance::{draw_tube, Distribution, SampleRow, COLUMNS};
use sha2::{Digest, Sha256};

fn hex(d: &[u8]) -> String {
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// Writes `shards` shard directories of a made-up study of `n` samples.
fn write_study(dir: &Path, n: u64, shards: u64) {
    let _ = std::fs::remove_dir_all(dir);
    let spec = paper_rod_spec();
    let study = serde_json::json!({
        "command": "tolerance",
        "config": "config/paper-max-stiffness.yaml",
        "config_sha256": "bench",
        "samples": n,
        "seed": 1,
        "distribution": "uniform",
        "duration": 1.0,
        "outer_diameter": 16.0,
        "inner_diameter": 10.0,
        "outer_grade": "IT11",
        "inner_grade": "IT12",
    });
    for k in 0..shards {
        let range = ShardSpec::new(k, shards)
            .and_then(|s| s.range(n))
            .expect("a valid split");
        let mut text = String::with_capacity((range.end - range.start) as usize * 150);
        text.push_str(COLUMNS);
        text.push('\n');
        for i in range.clone() {
            let d = draw_tube(&spec, 1, i, Distribution::Uniform).expect("the paper's tube");
            let tube = Tube::new(d.outer_mm, d.inner_mm).expect("a tube");
            let row = SampleRow {
                index: i,
                tube,
                // Made-up results of the real magnitudes: a merge reads
                // them, it does not check the physics.
                peak: 3.9e-6 - 6.0e-7 * (d.outer_mm - 15.945),
                t_peak: 0.25 + 1e-5 * (i % 1000) as f64,
                f1: 237.8 + 10.7 * (d.outer_mm - 15.945),
            };
            text.push_str(&row.line());
            text.push('\n');
        }
        let out = dir.join(format!("shard-{k}"));
        std::fs::create_dir_all(&out).expect("shard directory");
        std::fs::write(out.join("rows.csv"), &text).expect("rows.csv");
        let h = Header {
            format: FORMAT,
            flexcrank: env!("CARGO_PKG_VERSION").into(),
            binary_sha256: "bench".into(),
            study: study.clone(),
            n,
            shard: k,
            shards,
            start: range.start,
            end: range.end,
            rows: range.end - range.start,
            rows_sha256: hex(&Sha256::digest(text.as_bytes())),
            run: RunInfo {
                host: "bench".into(),
                elapsed_s: 0.0,
                cpu_s: 0.0,
                threads: 1,
            },
        };
        std::fs::write(
            out.join("shard.json"),
            serde_json::to_string_pretty(&h).expect("a header"),
        )
        .expect("shard.json");
    }
}

/// Runs flexcrank with `args` to its end: wall time, CPU time and peak
/// RSS (MiB) of that child alone (wait4's rusage).
fn measured(args: &[&std::ffi::OsStr]) -> (f64, f64, f64) {
    let t = Instant::now();
    // Reaped by wait4 below, which std's Child cannot do (it has no rusage).
    #[allow(clippy::zombie_processes)]
    let child = Command::new(common::flexcrank_exe())
        .args(args)
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("run flexcrank");
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: wait4 fills the zeroed rusage it is given; the child is ours
    // and not waited for elsewhere.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: valid pointers.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut u) };
    assert_eq!(r, pid, "wait4");
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "flexcrank {args:?} failed (status {status})"
    );
    let secs = t.elapsed().as_secs_f64();
    let tv = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    (
        secs,
        tv(u.ru_utime) + tv(u.ru_stime),
        u.ru_maxrss as f64 / 1024.0,
    )
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: u64 = args
        .next()
        .map_or(1_000_000, |a| a.parse().expect("SAMPLES"));
    let run_n: u64 = args.next().map_or(32, |a| a.parse().expect("RUN_SAMPLES"));
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/study-bench");
    for shards in [4u64, 256] {
        let dir = root.join(format!("shards-{shards}"));
        write_study(&dir, n, shards);
        let out = root.join(format!("merged-{shards}"));
        let (secs, _, rss) = measured(&[
            "tolerance".as_ref(),
            "merge".as_ref(),
            dir.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ]);
        println!(
            "merge of {n} samples in {shards} shards: {secs:.2} s, {:.0} samples/s, peak RSS {rss:.1} MiB, {:.1} bytes a sample",
            n as f64 / secs,
            rss * 1048576.0 / n as f64
        );
    }
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    let out = root.join("run");
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/paper-max-stiffness.yaml");
    let samples = run_n.to_string();
    let (secs, cpu, _) = measured(&[
        "tolerance".as_ref(),
        "--config".as_ref(),
        config.as_os_str(),
        "--samples".as_ref(),
        samples.as_ref(),
        "--duration".as_ref(),
        "1".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    println!(
        "tolerance, {run_n} samples of 1 s (paper config) on {cores} cores: {secs:.2} s, {:.2} samples/s, {:.2} samples per CPU second, {:.2} samples per core-second of wall",
        run_n as f64 / secs,
        run_n as f64 / cpu,
        run_n as f64 / secs / cores as f64
    );
}
