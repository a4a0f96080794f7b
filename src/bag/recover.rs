//! Rebuilding a complete bag from a recorder that was killed (SIGKILL,
//! power loss) or stopped by a full disk: every message up to the last
//! flushed chunk, a summary, and metadata.yaml. The damaged file is
//! replaced only once the new one is complete. Streams: memory stays flat.

use std::path::Path;

use super::writer::file_name_for;
use super::{io, BagError, BagReader, BagWriter};
use crate::files::write_atomic;

/// What a recovery kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    /// Messages kept.
    pub messages: usize,
    /// Whether the file had been cut short or damaged (what follows the
    /// damage was dropped).
    pub truncated: bool,
    /// Where and why reading stopped, when it did.
    pub stopped: Option<String>,
    /// Where the damaged file was kept (it is never overwritten), when the
    /// file needed recovering.
    pub kept: Option<std::path::PathBuf>,
}

/// Recovers the bag in `dir` in place.
///
/// # Errors
/// [`BagError`] if nothing readable is there or the new file cannot be written.
pub fn recover(dir: &Path) -> Result<Recovered, BagError> {
    let mut reader = BagReader::open(dir, true)?;
    let original = reader.path().to_path_buf();
    let tmp_dir = dir.join(".recover");
    if tmp_dir.exists() {
        std::fs::remove_dir_all(&tmp_dir).map_err(io("cannot clear", &tmp_dir))?;
    }
    let staging = tmp_dir.join(dir.file_name().unwrap_or_default());
    let config = reader.config_yaml().unwrap_or("").to_string();
    let mut w = BagWriter::create(&staging, false, true, &config)?;
    // Reader topic index → writer topic index, added as they appear.
    let mut index: Vec<usize> = Vec::new();
    let mut messages = 0;
    while let Some(m) = reader.next() {
        let m = m?;
        while index.len() < reader.topics().len() {
            index.push(w.add_topic(reader.topics()[index.len()].clone())?);
        }
        w.write(index[m.topic], m.log_ns, m.publish_ns, &m.data)?;
        messages += 1;
    }
    let truncated = reader.truncated();
    let stopped = reader.stopped().map(str::to_string);
    drop(reader);
    w.finish()?;
    let staged = staging.join(file_name_for(&staging));
    // The damaged file is kept beside the new one (a second name for it,
    // or a copy), never overwritten: what recovery could not read may
    // still be read by other means.
    let kept = if truncated {
        let keep = free_name(&original);
        if std::fs::hard_link(&original, &keep).is_err() {
            std::fs::copy(&original, &keep).map_err(io("cannot keep a copy of", &original))?;
        }
        Some(keep)
    } else {
        None
    };
    std::fs::rename(&staged, &original).map_err(io("cannot replace", &original))?;
    let meta = std::fs::read_to_string(staging.join("metadata.yaml"))
        .map_err(io("cannot read", &staging))?;
    // The file keeps its own name: point metadata.yaml at it.
    let own = original
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let meta = meta.replace(&file_name_for(&staging), &own);
    write_atomic(&dir.join("metadata.yaml"), meta.as_bytes())?;
    std::fs::remove_dir_all(&tmp_dir).map_err(io("cannot remove", &tmp_dir))?;
    Ok(Recovered {
        messages,
        truncated,
        stopped,
        kept,
    })
}

/// `FILE.damaged`, or `FILE.damaged.N` for the first N free.
fn free_name(file: &Path) -> std::path::PathBuf {
    let base = file.with_extension("mcap.damaged");
    let mut name = base.clone();
    let mut n = 1;
    while name.exists() {
        name = std::path::PathBuf::from(format!("{}.{n}", base.display()));
        n += 1;
    }
    name
}
