//! A study split into shards, to run on many machines and merge bit for
//! bit: which sample indices a shard holds, the header each shard writes
//! beside its rows, and the checks a merge makes before it reads a row.
//! No I/O: the command line reads and writes the files.
//!
//! A study of `n` indexed samples in `N` shards gives shard `K` the
//! indices ⌊K·n/N⌋ … ⌊(K+1)·n/N⌋ − 1, so the shards partition 0 … n − 1
//! for any N ≤ n, and each sample draws from a random stream of its own
//! index: the rows do not depend on N.

use std::collections::BTreeMap;
use std::fmt;
use std::ops::Range;

/// The version of the shard layout (the header's fields and the rows'
/// columns). A merge refuses shards of another.
pub const FORMAT: u32 = 1;

/// Shard `k` of `shards` of a study of `n` samples: its index range.
///
/// # Panics
/// Never for `k < shards`; the caller checks that first ([`ShardSpec::new`]).
pub fn shard_range(n: u64, k: u64, shards: u64) -> Range<u64> {
    let at = |k: u64| (u128::from(k) * u128::from(n) / u128::from(shards)) as u64;
    at(k)..at(k + 1)
}

/// Which shard to run: `k` of `shards`, numbered from 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardSpec {
    /// This shard, 0 … shards − 1.
    pub k: u64,
    /// How many shards the study is split into.
    pub shards: u64,
}

/// A shard that cannot be run or a set of shards that cannot be merged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShardError {
    /// `--shard K/N` that is not two numbers with K < N.
    #[error("bad shard {0:?}: {1}")]
    BadSpec(String, &'static str),
    /// More shards than samples: some would hold none.
    #[error("{shards} shards for {n} samples: each shard needs at least one sample (use at most {n} shards)")]
    TooMany {
        /// Shards asked for.
        shards: u64,
        /// Samples in the study.
        n: u64,
    },
    /// A header that is not this format or does not agree with the others.
    #[error("{dir}: {what}")]
    Foreign {
        /// The shard's directory, as given.
        dir: String,
        /// What differs.
        what: String,
    },
    /// Two shards of the same number.
    #[error("{first} and {second} are both shard {k} of {shards}: remove one")]
    Duplicate {
        /// The shard number.
        k: u64,
        /// Shards in the study.
        shards: u64,
        /// One directory.
        first: String,
        /// The other.
        second: String,
    },
    /// Shards that are not there (or could not be read).
    #[error("{} of {shards} shards missing or unreadable ({unreadable}); rerun array indices {}", missing.len(), list(missing))]
    Missing {
        /// The absent shard numbers.
        missing: Vec<u64>,
        /// Shards in the study.
        shards: u64,
        /// The directories that could not be read, with why, or "none".
        unreadable: String,
    },
    /// No shard given.
    #[error("no shards to merge")]
    Empty,
    /// Shards given, none readable: their number of shards is unknown.
    #[error("no shard header could be read ({0}); rerun the whole array")]
    NoneReadable(String),
}

fn list(v: &[u64]) -> String {
    // Slurm's array syntax: ranges of consecutive indices as a-b.
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j + 1 < v.len() && v[j + 1] == v[j] + 1 {
            j += 1;
        }
        out.push(if j > i {
            format!("{}-{}", v[i], v[j])
        } else {
            v[i].to_string()
        });
        i = j + 1;
    }
    out.join(",")
}

impl ShardSpec {
    /// Shard `k` of `shards`.
    ///
    /// # Errors
    /// [`ShardError::BadSpec`] unless `k < shards`.
    pub fn new(k: u64, shards: u64) -> Result<Self, ShardError> {
        let text = format!("{k}/{shards}");
        if shards == 0 {
            return Err(ShardError::BadSpec(text, "N must be at least 1"));
        }
        if k >= shards {
            return Err(ShardError::BadSpec(
                text,
                "K counts from 0 and must be less than N",
            ));
        }
        Ok(ShardSpec { k, shards })
    }

    /// Parses `K/N`.
    ///
    /// # Errors
    /// [`ShardError::BadSpec`] naming what is wrong.
    pub fn parse(s: &str) -> Result<Self, ShardError> {
        let bad = |why| ShardError::BadSpec(s.to_string(), why);
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| bad("expected K/N, e.g. 3/8"))?;
        let k = k
            .trim()
            .parse::<u64>()
            .map_err(|_| bad("K is not a whole number"))?;
        let n = n
            .trim()
            .parse::<u64>()
            .map_err(|_| bad("N is not a whole number"))?;
        ShardSpec::new(k, n).map_err(|e| match e {
            ShardError::BadSpec(_, why) => bad(why),
            other => other,
        })
    }

    /// This shard's indices of a study of `n` samples.
    ///
    /// # Errors
    /// [`ShardError::TooMany`] if some shard would hold no sample.
    pub fn range(&self, n: u64) -> Result<Range<u64>, ShardError> {
        if self.shards > n {
            return Err(ShardError::TooMany {
                shards: self.shards,
                n,
            });
        }
        Ok(shard_range(n, self.k, self.shards))
    }
}

/// Where and how long a shard ran: reported by a merge, never compared.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunInfo {
    /// The host's name.
    pub host: String,
    /// Wall time of the samples, s.
    pub elapsed_s: f64,
    /// CPU time of the samples (all threads), s.
    pub cpu_s: f64,
    /// Threads that ran samples.
    pub threads: u64,
}

/// What a shard writes beside its rows (`shard.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Header {
    /// [`FORMAT`].
    pub format: u32,
    /// The flexcrank version that ran it.
    pub flexcrank: String,
    /// SHA-256 of the flexcrank binary that ran it, hex.
    pub binary_sha256: String,
    /// Everything that decides the rows and the merged outputs: the
    /// command, the config's path and SHA-256, the seed, the distribution
    /// and the rest of its options. Shards merge only if theirs are equal.
    pub study: serde_json::Value,
    /// Samples in the whole study.
    pub n: u64,
    /// This shard's number, 0 … shards − 1.
    pub shard: u64,
    /// Shards in the study.
    pub shards: u64,
    /// First index held.
    pub start: u64,
    /// One past the last index held.
    pub end: u64,
    /// Rows in the rows file (end − start).
    pub rows: u64,
    /// SHA-256 of the rows file's bytes, hex.
    pub rows_sha256: String,
    /// Where and how long it ran.
    pub run: RunInfo,
}

/// The study's key fields, for naming a disagreement.
fn describe(v: &serde_json::Value) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    if let serde_json::Value::Object(m) = v {
        for (k, v) in m {
            out.insert(k.clone(), v.to_string());
        }
    }
    out
}

/// What `a` and `b` differ in, in words, or `None`.
fn difference(a: &Header, b: &Header) -> Option<String> {
    if a.format != b.format {
        return Some(format!(
            "shard format {}, the others {}",
            b.format, a.format
        ));
    }
    if a.flexcrank != b.flexcrank {
        return Some(format!(
            "run by flexcrank {}, the others by {}",
            b.flexcrank, a.flexcrank
        ));
    }
    if a.binary_sha256 != b.binary_sha256 {
        return Some(format!(
            "run by another flexcrank binary (SHA-256 {}…, the others {}…): rerun it with the same build",
            &b.binary_sha256[..b.binary_sha256.len().min(12)],
            &a.binary_sha256[..a.binary_sha256.len().min(12)]
        ));
    }
    if a.study != b.study {
        let (da, db) = (describe(&a.study), describe(&b.study));
        let mut what: Vec<String> = Vec::new();
        for (k, va) in &da {
            match db.get(k) {
                Some(vb) if vb == va => {}
                Some(vb) => what.push(format!("{k} {vb}, the others {va}")),
                None => what.push(format!("no {k}, the others {va}")),
            }
        }
        for (k, vb) in &db {
            if !da.contains_key(k) {
                what.push(format!("{k} {vb}, which the others do not have"));
            }
        }
        return Some(format!("another study: {}", what.join("; ")));
    }
    if a.n != b.n || a.shards != b.shards {
        return Some(format!(
            "{} samples in {} shards, the others {} in {}",
            b.n, b.shards, a.n, a.shards
        ));
    }
    None
}

/// Checks a set of shard headers before anything is read: one format,
/// binary and study; every shard's range where its number puts it; no
/// shard twice; none missing. `shards` holds each directory (as given)
/// with its header, or why it could not be read. Returns the indices into
/// `shards` in shard order.
///
/// # Errors
/// The first [`ShardError`] found, naming the directory.
pub fn check(shards: &[(String, Result<Header, String>)]) -> Result<Vec<usize>, ShardError> {
    let reference = shards
        .iter()
        .find_map(|(_, h)| h.as_ref().ok())
        .ok_or_else(|| match shards.first() {
            None => ShardError::Empty,
            Some(_) => ShardError::NoneReadable(
                shards
                    .iter()
                    .map(|(d, h)| format!("{d}: {}", h.as_ref().err().map_or("", |s| s)))
                    .collect::<Vec<_>>()
                    .join("; "),
            ),
        })?;
    let mut by_number: BTreeMap<u64, usize> = BTreeMap::new();
    let mut unreadable = Vec::new();
    for (i, (dir, h)) in shards.iter().enumerate() {
        let h = match h {
            Ok(h) => h,
            Err(why) => {
                unreadable.push(format!("{dir}: {why}"));
                continue;
            }
        };
        let foreign = |what: String| ShardError::Foreign {
            dir: dir.clone(),
            what,
        };
        if h.format != FORMAT {
            return Err(foreign(format!(
                "shard format {}; this flexcrank merges format {FORMAT}",
                h.format
            )));
        }
        if let Some(what) = difference(reference, h) {
            return Err(foreign(what));
        }
        if h.shard >= h.shards {
            return Err(foreign(format!(
                "shard {} of {}: not a shard number",
                h.shard, h.shards
            )));
        }
        let want = shard_range(h.n, h.shard, h.shards);
        if h.start != want.start || h.end != want.end || h.rows != h.end - h.start {
            return Err(foreign(format!(
                "shard {} of {} claims indices {}..{} in {} rows; it should hold {}..{}",
                h.shard, h.shards, h.start, h.end, h.rows, want.start, want.end
            )));
        }
        if let Some(&j) = by_number.get(&h.shard) {
            return Err(ShardError::Duplicate {
                k: h.shard,
                shards: h.shards,
                first: shards[j].0.clone(),
                second: dir.clone(),
            });
        }
        by_number.insert(h.shard, i);
    }
    let missing: Vec<u64> = (0..reference.shards)
        .filter(|k| !by_number.contains_key(k))
        .collect();
    if !missing.is_empty() || !unreadable.is_empty() {
        return Err(ShardError::Missing {
            missing,
            shards: reference.shards,
            unreadable: if unreadable.is_empty() {
                "none unreadable".into()
            } else {
                unreadable.join("; ")
            },
        });
    }
    Ok(by_number.into_values().collect())
}

impl fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.k, self.shards)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ranges partition 0 … n − 1 in order for every N ≤ n, each
    /// non-empty, and their sizes differ by at most one.
    #[test]
    fn shards_partition_the_indices() {
        for n in [1u64, 2, 7, 64, 1000, 1_000_003] {
            for shards in [1u64, 2, 3, 7, 8, 64, 999] {
                if shards > n {
                    assert!(ShardSpec::new(0, shards).unwrap().range(n).is_err());
                    continue;
                }
                let mut next = 0;
                let (mut lo, mut hi) = (u64::MAX, 0);
                for k in 0..shards {
                    let r = ShardSpec::new(k, shards).unwrap().range(n).unwrap();
                    assert_eq!(r.start, next, "n {n} N {shards} k {k}");
                    assert!(r.end > r.start);
                    lo = lo.min(r.end - r.start);
                    hi = hi.max(r.end - r.start);
                    next = r.end;
                }
                assert_eq!(next, n);
                assert!(hi - lo <= 1, "n {n} N {shards}: sizes {lo}..{hi}");
            }
        }
        // No overflow at the far end of u64.
        let r = shard_range(u64::MAX, 3, 4);
        assert_eq!(r.end, u64::MAX);
    }

    #[test]
    fn specs_are_checked() {
        assert_eq!(
            ShardSpec::parse("3/8").unwrap(),
            ShardSpec { k: 3, shards: 8 }
        );
        for (text, why) in [
            ("3/2", "less than N"),
            ("0/0", "at least 1"),
            ("x/2", "K is not"),
            ("1/y", "N is not"),
            ("-1/2", "K is not"),
            ("3", "expected K/N"),
        ] {
            let e = ShardSpec::parse(text).unwrap_err().to_string();
            assert!(e.contains(why) && e.contains(text), "{text}: {e}");
        }
    }

    fn header(k: u64, shards: u64, n: u64) -> Header {
        let r = shard_range(n, k, shards);
        Header {
            format: FORMAT,
            flexcrank: "0.0.0".into(),
            binary_sha256: "ab".repeat(32),
            study: serde_json::json!({"command": "tolerance", "seed": 1}),
            n,
            shard: k,
            shards,
            start: r.start,
            end: r.end,
            rows: r.end - r.start,
            rows_sha256: String::new(),
            run: RunInfo {
                host: "h".into(),
                elapsed_s: 1.0,
                cpu_s: 1.0,
                threads: 1,
            },
        }
    }

    fn named(hs: Vec<Header>) -> Vec<(String, Result<Header, String>)> {
        hs.into_iter()
            .map(|h| (format!("shard-{}", h.shard), Ok(h)))
            .collect()
    }

    #[test]
    fn a_whole_set_merges_in_shard_order() {
        let mut hs: Vec<Header> = (0..5).map(|k| header(k, 5, 23)).collect();
        hs.reverse();
        let order = check(&named(hs.clone())).unwrap();
        let ks: Vec<u64> = order.iter().map(|&i| hs[i].shard).collect();
        assert_eq!(ks, vec![0, 1, 2, 3, 4]);
    }

    #[test]
    fn gaps_duplicates_and_foreign_shards_are_refused() {
        // Missing 1, 2 and 4: named in Slurm's array syntax.
        let hs = vec![header(0, 6, 60), header(3, 6, 60), header(5, 6, 60)];
        let e = check(&named(hs)).unwrap_err().to_string();
        assert!(e.contains("rerun array indices 1-2,4"), "{e}");
        // An unreadable one is named with its reason.
        let mut set = named(vec![header(0, 2, 10)]);
        set.push(("shard-1".into(), Err("shard.json is truncated".into())));
        let e = check(&set).unwrap_err().to_string();
        assert!(
            e.contains("shard-1: shard.json is truncated") && e.contains("indices 1"),
            "{e}"
        );
        // A duplicate.
        let mut set = named(vec![header(0, 2, 10), header(1, 2, 10)]);
        set.push(("again".into(), Ok(header(1, 2, 10))));
        let e = check(&set).unwrap_err().to_string();
        assert!(e.contains("shard-1 and again are both shard 1 of 2"), "{e}");
        // Another seed, named with the field.
        let mut other = header(1, 2, 10);
        other.study = serde_json::json!({"command": "tolerance", "seed": 2});
        let e = check(&named(vec![header(0, 2, 10), other]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("shard-1: another study: seed 2, the others 1"),
            "{e}"
        );
        // Another binary, another split, a range that lies.
        let mut other = header(1, 2, 10);
        other.binary_sha256 = "cd".repeat(32);
        assert!(check(&named(vec![header(0, 2, 10), other]))
            .unwrap_err()
            .to_string()
            .contains("another flexcrank binary"));
        let e = check(&named(vec![header(0, 2, 10), header(1, 3, 10)]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("10 samples in 3 shards, the others 10 in 2"),
            "{e}"
        );
        let mut liar = header(1, 2, 10);
        liar.start = 4;
        let e = check(&named(vec![header(0, 2, 10), liar]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("it should hold 5..10"), "{e}");
        let mut old = header(1, 2, 10);
        old.format = FORMAT + 1;
        assert!(check(&named(vec![header(0, 2, 10), old]))
            .unwrap_err()
            .to_string()
            .contains("shard format"));
        assert_eq!(check(&[]).unwrap_err(), ShardError::Empty);
        let e = check(&[("shard-0".into(), Err("no shard.json".into()))])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "no shard header could be read (shard-0: no shard.json); rerun the whole array"
        );
    }
}
