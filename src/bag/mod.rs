//! rosbag2 bags, storage only: a directory with `metadata.yaml` and
//! `<name>_0.mcap`, laid out as `ros2 bag record -s mcap` does (MCAP `ros2`
//! profile, `ros2msg` schemas, `cdr` messages, `offered_qos_profiles` and
//! `topic_type_hash` channel metadata, the `rosbag2` metadata record).
//! Messages are opaque bytes here; the ROS layer serialises them and
//! supplies each topic's definition and type hash.
//!
//! - [`writer`]: [`BagWriter`], durable (chunks closed and flushed at least
//!   once a second, on an injectable clock);
//! - [`metadata`]: metadata.yaml and the QoS profiles, from serde structs;
//! - [`reader`]: [`BagReader`], streaming: memory stays flat with file size;
//! - [`recover`]: rebuilding a complete bag after the recorder was killed.

pub mod metadata;
pub mod reader;
pub mod recover;
pub mod writer;

use std::path::{Path, PathBuf};

pub use reader::{BagReader, Recorded};
pub use recover::recover;
pub use writer::{BagClock, BagWriter, ManualClock, MonotonicClock};

/// Name of the MCAP metadata record holding the config that produced a bag.
pub const CONFIG_RECORD: &str = "flexcrank";

/// What can go wrong with a bag.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The directory holds a bag already.
    #[error(
        "{} already holds a bag (metadata.yaml or .mcap files); pass --overwrite to replace it",
        .0.display()
    )]
    Exists(PathBuf),
    /// File system trouble.
    #[error("{what} {}", path.display())]
    Io {
        /// What was being done.
        what: &'static str,
        /// Where.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP library refused (with the OS error under it, if any: "No
    /// space left on device" rather than a bare "I/O error").
    #[error("{}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The library's error.
        #[source]
        source: mcap::McapError,
    },
    /// An atomic file write failed.
    #[error(transparent)]
    File(#[from] crate::files::FileError),
    /// The MCAP file is damaged (or was cut short, when not read leniently).
    #[error("{}: the MCAP file is damaged", path.display())]
    Damaged {
        /// The file.
        path: PathBuf,
        /// What the MCAP reader found.
        #[source]
        source: mcap::McapError,
    },
    /// Not a bag this tool can read.
    #[error("{}: {message}", path.display())]
    Corrupt {
        /// The bag.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// metadata.yaml could not be produced.
    #[error("cannot write the bag's metadata")]
    Metadata(#[source] serde_yaml_ng::Error),
}

pub(crate) fn io<'a>(
    what: &'static str,
    path: &'a Path,
) -> impl FnOnce(std::io::Error) -> BagError + 'a {
    move |source| BagError::Io {
        what,
        path: path.to_path_buf(),
        source,
    }
}

/// Quality of service of a recorded topic, as rosbag2 stores it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Reliable (true) or best effort.
    pub reliable: bool,
    /// Transient local (true: late joiners get the last samples) or volatile.
    pub transient_local: bool,
    /// Keep-last history depth.
    pub depth: usize,
}

/// A topic as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Fully qualified name.
    pub name: String,
    /// `pkg/msg/Type`.
    pub ty: String,
    /// The `ros2msg` definition (the type's text and its dependencies).
    pub definition: String,
    /// The RIHS01 type hash, if known.
    pub type_hash: Option<String>,
    /// QoS the node offered (its publishers) or asked for (its subscriptions).
    pub qos: Qos,
}

/// Whether a directory holds a bag.
pub fn holds_bag(dir: &Path) -> bool {
    dir.join("metadata.yaml").exists()
        || std::fs::read_dir(dir).is_ok_and(|mut r| {
            r.any(|e| e.is_ok_and(|e| e.path().extension().is_some_and(|x| x == "mcap")))
        })
}

/// The MCAP file of a bag directory (the first `*.mcap` by name).
///
/// # Errors
/// The directory cannot be read or holds no MCAP file.
pub fn mcap_file(dir: &Path) -> Result<PathBuf, BagError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io("cannot read bag directory", dir))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    files.into_iter().next().ok_or_else(|| BagError::Corrupt {
        path: dir.to_path_buf(),
        message: "no .mcap file in the bag directory".into(),
    })
}
