//! Damaged bags: seeded copies of a recorded bag, each cut at a random
//! byte, with a flipped bit or a run of random bytes at a random offset,
//! a zeroed 4-KiB block, or without its metadata.yaml. `replay` and
//! `bag recover` on every copy: no panic, no abort, no hang, the exit
//! codes documented (replay 0 when the damage is where it does not read,
//! else 2, with a message naming the file and the damage; recover 0), the
//! damaged file kept beside the recovered one, and the recovered bag,
//! read by an independent reader (mcap), the original's first messages.
//!
//! 60 copies here; `FLEXCRANK_DAMAGED_BAGS=1000 tests/run --test damaged`
//! for the long run (README, Reliability).

mod common;

use std::path::Path;
use std::time::Duration;

use common::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn copies() -> u64 {
    std::env::var("FLEXCRANK_DAMAGED_BAGS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60)
}

/// Damages the copy of `good` in `dir` by `seed`; returns the kind.
fn damage(good: &Path, dir: &Path, seed: u64) -> &'static str {
    std::fs::create_dir_all(dir).unwrap();
    for e in std::fs::read_dir(good).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.join(e.file_name())).unwrap();
    }
    let mcap = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let mut data = std::fs::read(&mcap).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let at = rng.random_range(0..data.len());
    let kind = match rng.random_range(0..5) {
        0 => {
            data.truncate(at);
            "truncated"
        }
        1 => {
            data[at] ^= 1 << rng.random_range(0..8);
            "bit flipped"
        }
        2 => {
            let n = rng.random_range(1..64);
            for b in data.iter_mut().skip(at).take(n) {
                *b = rng.random();
            }
            "byte run"
        }
        3 => {
            for b in data.iter_mut().skip(at).take(4096) {
                *b = 0;
            }
            "zeroed block"
        }
        _ => {
            std::fs::remove_file(dir.join("metadata.yaml")).unwrap();
            "no metadata.yaml"
        }
    };
    std::fs::write(&mcap, &data).unwrap();
    kind
}

#[test]
#[ignore = "runs the Python peers that tests/run prepares (tests/setup-ros)"]
fn damaged_bags_are_refused_or_recovered_never_aborted() {
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good");
    let o = flexcrank(&[
        "simulate",
        "--config",
        repo().join("config/default.yaml").to_str().unwrap(),
        "--duration",
        "0.3",
        "--output",
        tmp.path().join("s.csv").to_str().unwrap(),
        "--bag",
        good.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut recovered = Vec::new();
    let mut notes = std::collections::HashMap::new();
    let mut tally = std::collections::BTreeMap::new();
    for seed in 0..copies() {
        let dir = tmp.path().join(format!("d{seed}"));
        let kind = damage(&good, &dir, seed);
        let damaged_bytes: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .map(|p| {
                (
                    p.file_name().unwrap().to_string_lossy().into_owned(),
                    std::fs::read(&p).unwrap(),
                )
            })
            .collect();
        let r = flexcrank(&["replay", dir.to_str().unwrap()]);
        let code = r.status.code();
        let err = String::from_utf8_lossy(&r.stderr).into_owned();
        assert!(
            code == Some(0) || code == Some(2),
            "seed {seed} ({kind}): replay exit {code:?}: {err}"
        );
        assert!(!err.contains("panicked"), "seed {seed} ({kind}): {err}");
        if code == Some(2) {
            assert!(
                err.contains(dir.to_str().unwrap()),
                "seed {seed} ({kind}): the message names the file: {err}"
            );
        }
        let rec = flexcrank(&["bag", "recover", dir.to_str().unwrap()]);
        let out = String::from_utf8_lossy(&rec.stdout).into_owned();
        let rerr = String::from_utf8_lossy(&rec.stderr).into_owned();
        assert_eq!(
            rec.status.code(),
            Some(0),
            "seed {seed} ({kind}): recover: {rerr}"
        );
        assert!(out.contains("messages kept"), "{out}");
        if out.contains("reading stopped") {
            // Never overwritten: the damaged bytes are kept beside.
            let (name, bytes) = &damaged_bytes[0];
            let kept = dir.join(format!("{name}.damaged"));
            assert_eq!(
                &std::fs::read(&kept).unwrap(),
                bytes,
                "seed {seed}: kept as it was"
            );
            assert!(out.contains("after message"), "{out}");
        }
        *tally.entry((kind, code)).or_insert(0u32) += 1;
        recovered.push(dir.to_str().unwrap().to_string());
        notes.insert(
            dir.to_str().unwrap().to_string(),
            format!("seed {seed}, {kind}: {out}"),
        );
    }
    eprintln!("damaged bags, (kind, replay exit) → copies: {tally:?}");
    let mut args = vec![good.to_str().unwrap()];
    args.extend(recovered.iter().map(String::as_str));
    let v = run_peer(0, "mcap_prefix.py", &args, Duration::from_secs(300));
    let original = v["original"].as_u64().unwrap();
    assert!(original > 500, "{v}");
    for (d, r) in v["recovered"].as_object().unwrap() {
        assert_eq!(
            r["prefix"], true,
            "{d}: not a prefix of the original: {r} ({})",
            notes[d]
        );
    }
}
