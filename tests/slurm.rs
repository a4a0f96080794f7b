//! A sharded study on a real Slurm cluster: Debian's slurmctld, slurmd and
//! munge, started by tests/peers/slurm-cluster.sh inside tests/run's
//! network namespace (one node at 127.0.0.1, 2 CPUs, no systemd, no
//! accounting), the study submitted through deploy/slurm's own scripts.
//!
//! - An array of 8 shards and the dependent merge (`submit.sh --wait`):
//!   the merged outputs are an unsharded run's, byte for byte.
//! - A shard that fails (its directory holds another study's shard): the
//!   merge never runs, `submit.sh` says which array index failed, and a
//!   rerun of that index alone, then the merge, gives the same bytes.
//!
//! And the Kubernetes manifests of deploy/k8s: each index's own command
//! (the container's command and args, with the manifest's paths mapped
//! into a temporary directory and its samples made few) run with
//! JOB_COMPLETION_INDEX set, then the merge Job's: the unsharded bytes
//! again; and kubernetes-validate (PyPI) checks the manifests offline
//! against Kubernetes' own schemas.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{python, repo, require_isolation, same_files};

const SAMPLES: &str = "40";
const DURATION: &str = "0.2";

fn config() -> String {
    repo()
        .join("config/paper-max-stiffness.yaml")
        .display()
        .to_string()
}

fn unsharded(out: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_flexcrank"))
        .args(["tolerance", "--config", &config(), "--samples", SAMPLES])
        .args(["--duration", DURATION, "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Runs `script` (bash) on a fresh cluster in `state`; its stdout and
/// stderr, and whether it succeeded.
fn on_cluster(state: &Path, script: &str) -> (bool, String) {
    let o = Command::new("bash")
        .arg(repo().join("tests/peers/slurm-cluster.sh"))
        .arg(state)
        .args(["--", "bash", "-c", script])
        .env("FLEXCRANK", env!("CARGO_BIN_EXE_flexcrank"))
        .current_dir(repo())
        .output()
        .expect("run slurm-cluster.sh");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), text)
}

#[test]
#[ignore = "starts munged, slurmctld and slurmd: run through tests/run (a loopback-only network namespace, as root)"]
fn a_sharded_study_on_slurm_merges_to_the_unsharded_run() {
    require_isolation();
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    unsharded(&whole);
    let study = dir.path().join("study");
    let failing = dir.path().join("failing");
    // The failing study's shard 5 is refused: its directory already holds
    // another study's shard.
    let foreign = failing.join("shard-5");
    let o = Command::new(env!("CARGO_BIN_EXE_flexcrank"))
        .args(["tolerance", "--config", &config(), "--samples", SAMPLES])
        .args([
            "--duration",
            DURATION,
            "--seed",
            "99",
            "--shard",
            "5/8",
            "--out",
        ])
        .arg(&foreign)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let submit = repo().join("deploy/slurm/submit.sh");
    let args = format!(
        "tolerance --config {} --samples {SAMPLES} --duration {DURATION}",
        config()
    );
    let script = format!(
        r#"set -u
t0=$EPOCHREALTIME
{submit} --shards 8 --wait {study} {args}
echo "STUDY_STATUS $? $(awk -v a=$t0 -v b=$EPOCHREALTIME 'BEGIN {{ printf "%.1f", b - a }}')"
{submit} --shards 8 --wait {failing} {args}
echo "FAILING_STATUS $?"
if [[ -e {failing}/merged ]]; then echo "MERGED_AFTER_FAILURE yes"; else echo "MERGED_AFTER_FAILURE no"; fi
rm -r {foreign}
sbatch --wait --array=5 deploy/slurm/shard.sbatch {failing} 8 {args}
echo "RERUN_STATUS $?"
sbatch --wait deploy/slurm/merge.sbatch {failing} tolerance
echo "MERGE_STATUS $?"
"#,
        submit = submit.display(),
        study = study.display(),
        failing = failing.display(),
        foreign = foreign.display(),
    );
    let state = dir.path().join("slurm");
    let (_, text) = on_cluster(&state, &script);
    let status = |key: &str| -> String {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .unwrap_or_else(|| panic!("no {key} in:\n{text}"))
            .trim()
            .to_string()
    };
    eprintln!("{text}");
    let study_status = status("STUDY_STATUS ");
    assert!(study_status.starts_with("0 "), "the study:\n{text}");
    same_files(&whole, &study.join("merged"));
    // Each shard ran as its own array task and says where and how long.
    let log = std::fs::read_to_string(
        std::fs::read_dir(&study)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("flexcrank-merge-"))
            })
            .expect("the merge job's log"),
    )
    .unwrap();
    assert_eq!(log.matches("SHA-256 OK").count(), 8, "{log}");
    let cost = log
        .lines()
        .find(|l| l.starts_with("8 shards, 40 samples"))
        .unwrap_or_else(|| panic!("no study line in the merge's log:\n{log}"));
    // Reported, not asserted: a timing.
    eprintln!("the merge on Slurm: {cost}");
    // The failing study: the merge did not run, and the failed index is named.
    assert_ne!(status("FAILING_STATUS "), "0", "{text}");
    assert!(
        text.contains("array indices not completed: 5"),
        "submit.sh names the failed index:\n{text}"
    );
    assert_eq!(
        status("MERGED_AFTER_FAILURE "),
        "no",
        "a merge ran:\n{text}"
    );
    assert_eq!(status("RERUN_STATUS "), "0", "{text}");
    assert_eq!(status("MERGE_STATUS "), "0", "{text}");
    same_files(&whole, &failing.join("merged"));
    eprintln!(
        "8 shards of {SAMPLES} samples through Slurm, submit to merged: {} s",
        study_status.split_whitespace().nth(1).unwrap_or("?")
    );
}

/// The Job manifests: (the container's command and args) per document.
fn manifest_command(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).unwrap();
    let c = &doc["spec"]["template"]["spec"]["containers"][0];
    let mut out: Vec<String> = c["command"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    out.extend(
        c["args"]
            .as_sequence()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string()),
    );
    out
}

/// Runs a manifest's command as its container would: the image's
/// flexcrank is this build's, /study and /config are directories under
/// `root`, `$(JOB_COMPLETION_INDEX)` is expanded as Kubernetes expands it,
/// and the study is made small (--samples, --duration).
fn run_manifest(cmd: &[String], root: &Path, index: Option<u64>) {
    assert_eq!(cmd[0], "flexcrank", "{cmd:?}");
    let mut args: Vec<String> = cmd[1..]
        .iter()
        .map(|a| {
            let a = match index {
                Some(i) => a.replace("$(JOB_COMPLETION_INDEX)", &i.to_string()),
                None => a.clone(),
            };
            for mount in ["/study", "/config"] {
                if let Some(rest) = a.strip_prefix(mount) {
                    return format!("{}{mount}{rest}", root.display());
                }
            }
            a
        })
        .collect();
    for (flag, small) in [("--samples", SAMPLES), ("--duration", DURATION)] {
        if let Some(i) = args.iter().position(|a| a == flag) {
            args[i + 1] = small.to_string();
        }
    }
    let mut c = Command::new(env!("CARGO_BIN_EXE_flexcrank"));
    c.args(&args).env_remove("SLURM_ARRAY_TASK_ID");
    if let Some(i) = index {
        c.env("JOB_COMPLETION_INDEX", i.to_string());
    }
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn the_kubernetes_jobs_commands_merge_to_the_unsharded_run() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("pod");
    std::fs::create_dir_all(root.join("config")).unwrap();
    std::fs::create_dir_all(root.join("study")).unwrap();
    std::fs::copy(config(), root.join("config/config.yaml")).unwrap();
    let k8s = repo().join("deploy/k8s");
    let shards = manifest_command(&k8s.join("tolerance-shards.yaml"));
    let text = std::fs::read_to_string(k8s.join("tolerance-shards.yaml")).unwrap();
    let doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).unwrap();
    let completions = doc["spec"]["completions"].as_u64().unwrap();
    assert_eq!(doc["spec"]["completionMode"], "Indexed");
    // --shards N must be the Job's completions.
    let n = shards.iter().position(|a| a == "--shards").unwrap();
    assert_eq!(shards[n + 1], completions.to_string());
    for i in 0..completions {
        run_manifest(&shards, &root, Some(i));
    }
    run_manifest(
        &manifest_command(&k8s.join("tolerance-merge.yaml")),
        &root,
        None,
    );
    // The same study unsharded, from the same config path as the pods saw.
    let whole = dir.path().join("whole");
    let o = Command::new(env!("CARGO_BIN_EXE_flexcrank"))
        .arg("tolerance")
        .arg("--config")
        .arg(root.join("config/config.yaml"))
        .args(["--samples", SAMPLES, "--duration", DURATION, "--seed", "1"])
        .arg("--out")
        .arg(&whole)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(&whole, &root.join("study/merged"));
}

/// kubernetes-validate (PyPI, Kubernetes' own JSON schemas, offline, in
/// strict mode) accepts deploy/k8s's manifests, and refuses one with a
/// field misspelt, so that the check is one.
#[test]
#[ignore = "uses the test venv's kubernetes-validate: run through tests/run"]
fn the_kubernetes_manifests_validate() {
    let validator = python().with_file_name("kubernetes-validate");
    let k8s = repo().join("deploy/k8s");
    let files: Vec<PathBuf> = [
        "study-volume.yaml",
        "tolerance-shards.yaml",
        "tolerance-merge.yaml",
    ]
    .iter()
    .map(|f| k8s.join(f))
    .collect();
    let o = Command::new(&validator)
        .arg("--strict")
        .args(&files)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{text}");
    assert_eq!(text.matches("passed").count(), 3, "{text}");
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.yaml");
    let good = std::fs::read_to_string(&files[1]).unwrap();
    std::fs::write(&bad, good.replace("completionMode:", "completionMod:")).unwrap();
    let o = Command::new(&validator)
        .arg("--strict")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(
        !o.status.success(),
        "a misspelt field passed: {}",
        String::from_utf8_lossy(&o.stdout)
    );
}
