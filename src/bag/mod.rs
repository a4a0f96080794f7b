//! rosbag2 bags: a directory with `metadata.yaml` and `<name>_0.mcap`, laid
//! out as `ros2 bag record -s mcap` does (MCAP `ros2` profile, `ros2msg`
//! schemas with their dependency blocks, `cdr` messages with the 4-byte
//! encapsulation header, `offered_qos_profiles` and `topic_type_hash`
//! channel metadata, the `rosbag2` metadata record). Written with the
//! `mcap` crate.
//!
//! Durability: chunks are closed and flushed at least once a second, so a
//! killed recorder loses at most the last second; [`recover`] rebuilds a
//! complete bag from what reached the disk.

pub mod replay;
pub mod schemas;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The CDR little-endian encapsulation header that starts every sample.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Name of the MCAP metadata record holding the config that produced a bag.
pub const CONFIG_RECORD: &str = "flexcrank";

/// The MCAP library's error, with the OS error under an I/O failure.
fn mcap_reason(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => format!("I/O error: {io}"),
        other => chain(other),
    }
}

/// An error and the errors under it, joined by ": ".
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut under = e.source();
    while let Some(u) = under {
        text.push_str(": ");
        text.push_str(&u.to_string());
        under = u.source();
    }
    text
}

/// What can go wrong with a bag.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The directory holds a bag already.
    #[error(
        "{0} already holds a bag (metadata.yaml or .mcap files); pass --overwrite to replace it"
    )]
    Exists(PathBuf),
    /// File system trouble.
    #[error("{what} {path}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// Where.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The MCAP library refused (with the OS error under it, if any:
    /// "No space left on device" rather than a bare "I/O error").
    #[error("{path}: {}", mcap_reason(source))]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The library's error.
        source: mcap::McapError,
    },
    /// Not a bag this tool can read.
    #[error("{path}: {message}")]
    Corrupt {
        /// The bag.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A topic type without a known definition.
    #[error("no message definition for type {0}")]
    UnknownType(String),
}

fn io<'a>(what: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> BagError + 'a {
    move |source| BagError::Io {
        what,
        path: path.to_path_buf(),
        source,
    }
}

/// A topic as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Fully qualified name.
    pub name: String,
    /// `pkg/msg/Type`.
    pub ty: String,
    /// QoS the node offered (reliable) or asked for (best effort, commands).
    pub reliable: bool,
    /// History depth.
    pub depth: usize,
}

impl TopicInfo {
    /// A topic named `name` of type `ty` (`pkg/msg/Type`).
    pub fn new(name: &str, ty: &str, reliable: bool, depth: usize) -> Self {
        TopicInfo {
            name: name.into(),
            ty: ty.into(),
            reliable,
            depth,
        }
    }
}

/// The v9 `offered_qos_profiles` list, YAML.
fn qos_yaml(t: &TopicInfo) -> String {
    format!(
        "- history: keep_last\n  depth: {}\n  reliability: {}\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false\n",
        t.depth,
        if t.reliable { "reliable" } else { "best_effort" }
    )
}

struct TopicState {
    info: TopicInfo,
    channel: u16,
    count: u64,
    sequence: u32,
}

/// Writes one bag.
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<TopicState>,
    start_ns: Option<u64>,
    end_ns: u64,
    last_flush: Instant,
    /// Messages written since the last flush.
    unflushed: bool,
    compression: Option<mcap::Compression>,
    config_yaml: String,
}

/// Whether a directory holds a bag.
pub fn holds_bag(dir: &Path) -> bool {
    dir.join("metadata.yaml").exists()
        || std::fs::read_dir(dir).is_ok_and(|mut r| {
            r.any(|e| e.is_ok_and(|e| e.path().extension().is_some_and(|x| x == "mcap")))
        })
}

impl BagWriter {
    /// Creates `dir` (or refuses an existing bag unless `overwrite`) and
    /// starts `<dir name>_0.mcap`. `zstd` picks chunk compression.
    ///
    /// # Errors
    /// [`BagError`] if the directory cannot be used.
    pub fn create(
        dir: &Path,
        overwrite: bool,
        zstd: bool,
        config_yaml: &str,
    ) -> Result<Self, BagError> {
        if holds_bag(dir) {
            if !overwrite {
                return Err(BagError::Exists(dir.to_path_buf()));
            }
            for e in std::fs::read_dir(dir)
                .map_err(io("cannot read", dir))?
                .flatten()
            {
                let p = e.path();
                if p.extension().is_some_and(|x| x == "mcap" || x == "yaml") {
                    std::fs::remove_file(&p).map_err(io("cannot remove", &p))?;
                }
            }
        }
        std::fs::create_dir_all(dir).map_err(io("cannot create bag directory", dir))?;
        let stem = dir
            .file_name()
            .map_or_else(|| "bag".to_string(), |n| n.to_string_lossy().into_owned());
        let file_name = format!("{stem}_0.mcap");
        let path = dir.join(&file_name);
        let file = File::create(&path).map_err(io("cannot create", &path))?;
        let compression = zstd.then_some(mcap::Compression::Zstd);
        let mut mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!(
                "flexcrank ",
                env!("CARGO_PKG_VERSION"),
                " (mcap crate)"
            ))
            .compression(compression)
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|source| BagError::Mcap {
                path: path.clone(),
                source,
            })?;
        let meta = mcap::records::Metadata {
            name: CONFIG_RECORD.into(),
            metadata: BTreeMap::from([("config".to_string(), config_yaml.to_string())]),
        };
        mcap.write_metadata(&meta)
            .map_err(|source| BagError::Mcap {
                path: path.clone(),
                source,
            })?;
        Ok(BagWriter {
            dir: dir.to_path_buf(),
            file_name,
            mcap: Some(mcap),
            topics: Vec::new(),
            start_ns: None,
            end_ns: 0,
            last_flush: Instant::now(),
            unflushed: false,
            compression,
            config_yaml: config_yaml.to_string(),
        })
    }

    fn path(&self) -> PathBuf {
        self.dir.join(&self.file_name)
    }

    fn mcap_err(&self) -> impl FnOnce(mcap::McapError) -> BagError + '_ {
        move |source| BagError::Mcap {
            path: self.path(),
            source,
        }
    }

    /// Adds a topic; returns its index for [`BagWriter::write`].
    ///
    /// # Errors
    /// Unknown type, or the MCAP writer failed.
    pub fn add_topic(&mut self, info: TopicInfo) -> Result<usize, BagError> {
        let def =
            schemas::definition(&info.ty).ok_or_else(|| BagError::UnknownType(info.ty.clone()))?;
        let path = self.path();
        let w = self.mcap.as_mut().ok_or_else(|| closed(&path))?;
        let schema = w
            .add_schema(&info.ty, "ros2msg", def.as_bytes())
            .map_err(|source| BagError::Mcap {
                path: path.clone(),
                source,
            })?;
        let mut meta = BTreeMap::from([("offered_qos_profiles".to_string(), qos_yaml(&info))]);
        if let Some(hash) = schemas::type_hash(&info.ty) {
            meta.insert("topic_type_hash".to_string(), hash);
        }
        let channel = w
            .add_channel(schema, &info.name, "cdr", &meta)
            .map_err(|source| BagError::Mcap {
                path: path.clone(),
                source,
            })?;
        self.topics.push(TopicState {
            info,
            channel,
            count: 0,
            sequence: 0,
        });
        Ok(self.topics.len() - 1)
    }

    /// Writes one serialized sample (with its encapsulation header).
    ///
    /// # Errors
    /// The MCAP writer or the disk failed; the bag should then be finished
    /// or abandoned.
    pub fn write(
        &mut self,
        topic: usize,
        log_ns: u64,
        publish_ns: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let path = self.path();
        let t = &mut self.topics[topic];
        t.count += 1;
        t.sequence = t.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: t.channel,
            sequence: t.sequence,
            log_time: log_ns,
            publish_time: publish_ns,
        };
        let w = self.mcap.as_mut().ok_or_else(|| closed(&path))?;
        w.write_to_known_channel(&header, data)
            .map_err(|source| BagError::Mcap {
                path: path.clone(),
                source,
            })?;
        self.start_ns = Some(self.start_ns.map_or(log_ns, |s| s.min(log_ns)));
        self.end_ns = self.end_ns.max(log_ns);
        self.unflushed = true;
        self.flush_if_due()
    }

    /// Flushes if messages have waited a second since the last flush (call
    /// it when idle too, so that a quiet stretch does not hold them back).
    ///
    /// # Errors
    /// The disk failed.
    pub fn flush_if_due(&mut self) -> Result<(), BagError> {
        if self.unflushed && self.last_flush.elapsed() >= Duration::from_secs(1) {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the current chunk and pushes it to the disk.
    ///
    /// # Errors
    /// The disk failed.
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.last_flush = Instant::now();
        self.unflushed = false;
        let path = self.path();
        let w = self.mcap.as_mut().ok_or_else(|| closed(&path))?;
        w.flush().map_err(|source| BagError::Mcap {
            path: path.clone(),
            source,
        })
    }

    /// Messages written per topic.
    pub fn counts(&self) -> Vec<(String, u64)> {
        self.topics
            .iter()
            .map(|t| (t.info.name.clone(), t.count))
            .collect()
    }

    /// Writes the summary, the rosbag2 metadata record and metadata.yaml.
    ///
    /// # Errors
    /// The disk failed.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        let yaml = metadata_yaml(&self.summary());
        let path = self.path();
        let mut w = self.mcap.take().ok_or_else(|| closed(&path))?;
        let rec = mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: BTreeMap::from([
                ("ROS_DISTRO".to_string(), "jazzy".to_string()),
                ("serialized_metadata".to_string(), yaml.clone()),
            ]),
        };
        w.write_metadata(&rec).map_err(self.mcap_err())?;
        w.finish().map_err(self.mcap_err())?;
        let mut inner = w.into_inner();
        inner.flush().map_err(io("cannot write", &path))?;
        inner
            .get_ref()
            .sync_all()
            .map_err(io("cannot sync", &path))?;
        write_atomic(&self.dir.join("metadata.yaml"), yaml.as_bytes())?;
        Ok(self.dir.clone())
    }

    fn summary(&self) -> Summary {
        Summary {
            file_name: self.file_name.clone(),
            start_ns: self.start_ns.unwrap_or(0),
            end_ns: self.end_ns,
            zstd: self.compression.is_some(),
            topics: self
                .topics
                .iter()
                .map(|t| (t.info.clone(), t.count))
                .collect(),
            config_yaml: self.config_yaml.clone(),
        }
    }
}

fn closed(path: &Path) -> BagError {
    BagError::Corrupt {
        path: path.to_path_buf(),
        message: "the bag was already finished".into(),
    }
}

fn write_atomic(dest: &Path, bytes: &[u8]) -> Result<(), BagError> {
    let mut tmp = dest.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(io("cannot write", &tmp))?;
    std::fs::rename(&tmp, dest).map_err(io("cannot rename into", dest))
}

/// What metadata.yaml states.
struct Summary {
    file_name: String,
    start_ns: u64,
    end_ns: u64,
    zstd: bool,
    topics: Vec<(TopicInfo, u64)>,
    config_yaml: String,
}

fn metadata_yaml(s: &Summary) -> String {
    let total: u64 = s.topics.iter().map(|t| t.1).sum();
    let duration = s.end_ns.saturating_sub(s.start_ns);
    let mut y =
        String::from("rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n");
    y += &format!("  duration:\n    nanoseconds: {duration}\n");
    y += &format!(
        "  starting_time:\n    nanoseconds_since_epoch: {}\n",
        s.start_ns
    );
    y += &format!("  message_count: {total}\n  topics_with_message_count:\n");
    for (t, n) in &s.topics {
        y += &format!(
            "    - topic_metadata:\n        name: {}\n        type: {}\n        serialization_format: cdr\n        offered_qos_profiles:\n",
            t.name, t.ty
        );
        for line in qos_yaml(t).lines() {
            y += &format!("          {line}\n");
        }
        y += &format!(
            "        type_description_hash: {}\n      message_count: {n}\n",
            schemas::type_hash(&t.ty).unwrap_or_else(|| "\"\"".to_string())
        );
    }
    y += &format!(
        "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n    - {}\n",
        s.file_name
    );
    y += &format!(
        "  files:\n    - path: {}\n      starting_time:\n        nanoseconds_since_epoch: {}\n      duration:\n        nanoseconds: {duration}\n      message_count: {total}\n",
        s.file_name, s.start_ns
    );
    let _ = s.zstd; // chunk compression is inside the MCAP file, not rosbag2's file compression
    y += "  custom_data:\n    flexcrank_config: ";
    y += &serde_json::to_string(&s.config_yaml).unwrap_or_else(|_| "\"\"".into());
    y += "\n  ros_distro: jazzy\n";
    y
}

/// A message read back from a bag.
#[derive(Debug, Clone)]
pub struct Recorded {
    /// Topic.
    pub topic: String,
    /// Type.
    pub ty: String,
    /// Log time, ns.
    pub log_ns: u64,
    /// Publish time, ns.
    pub publish_ns: u64,
    /// CDR payload with its encapsulation header.
    pub data: Vec<u8>,
}

/// Everything in a bag's MCAP file: messages in file order, the config.
#[derive(Debug, Clone)]
pub struct BagContents {
    /// The MCAP file.
    pub file: PathBuf,
    /// The recorded config (metadata record `flexcrank`), if any.
    pub config_yaml: Option<String>,
    /// Messages.
    pub messages: Vec<Recorded>,
    /// Topics in first-seen order with type and QoS.
    pub topics: Vec<TopicInfo>,
    /// Whether the file ended before its summary (a killed recorder).
    pub truncated: bool,
}

fn mcap_file(dir: &Path) -> Result<PathBuf, BagError> {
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

/// Reads a bag directory's MCAP file; with `lenient`, a file cut short (no
/// summary, a torn last chunk) yields what precedes the damage.
///
/// # Errors
/// [`BagError::Corrupt`] for a file that is not MCAP, or is damaged when not lenient.
pub fn read(dir: &Path, lenient: bool) -> Result<BagContents, BagError> {
    let file = mcap_file(dir)?;
    let bytes = std::fs::read(&file).map_err(io("cannot read", &file))?;
    let corrupt = |m: String| BagError::Corrupt {
        path: file.clone(),
        message: m,
    };
    if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
        return Err(corrupt("not an MCAP file (bad magic)".into()));
    }
    let opts = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let mut config_yaml = None;
    let mut truncated = false;
    for rec in mcap::read::LinearReader::new_with_options(&bytes, opts)
        .map_err(|e| corrupt(e.to_string()))?
    {
        match rec {
            Ok(mcap::records::Record::Metadata(m)) if m.name == CONFIG_RECORD => {
                config_yaml = m.metadata.get("config").cloned();
            }
            Ok(_) => {}
            Err(e) => {
                if !lenient {
                    return Err(corrupt(format!("damaged: {e}")));
                }
                truncated = true;
                break;
            }
        }
    }
    let mut messages = Vec::new();
    let mut topics: Vec<TopicInfo> = Vec::new();
    let stream =
        mcap::MessageStream::new_with_options(&bytes, opts).map_err(|e| corrupt(e.to_string()))?;
    for m in stream {
        match m {
            Ok(m) => {
                let ty = m
                    .channel
                    .schema
                    .as_ref()
                    .map_or_else(String::new, |s| s.name.clone());
                if !topics.iter().any(|t| t.name == m.channel.topic) {
                    let q = m
                        .channel
                        .metadata
                        .get("offered_qos_profiles")
                        .cloned()
                        .unwrap_or_default();
                    let depth = q
                        .lines()
                        .find_map(|l| l.trim().strip_prefix("depth:"))
                        .and_then(|v| v.trim().parse().ok())
                        .unwrap_or(10);
                    let reliable = !q.contains("best_effort");
                    topics.push(TopicInfo::new(&m.channel.topic, &ty, reliable, depth));
                }
                messages.push(Recorded {
                    topic: m.channel.topic.clone(),
                    ty,
                    log_ns: m.log_time,
                    publish_ns: m.publish_time,
                    data: m.data.into_owned(),
                });
            }
            Err(e) => {
                if !lenient {
                    return Err(corrupt(format!("damaged: {e}")));
                }
                truncated = true;
                break;
            }
        }
    }
    Ok(BagContents {
        file,
        config_yaml,
        messages,
        topics,
        truncated,
    })
}

/// Rebuilds a complete bag from a recorder that was killed: every message
/// up to the last flushed chunk, a summary, and metadata.yaml. The damaged
/// file is replaced only once the new one is complete.
///
/// # Errors
/// [`BagError`] if nothing readable is there.
pub fn recover(dir: &Path) -> Result<(usize, bool), BagError> {
    let c = read(dir, true)?;
    let tmp_dir = dir.join(".recover");
    if tmp_dir.exists() {
        std::fs::remove_dir_all(&tmp_dir).map_err(io("cannot clear", &tmp_dir))?;
    }
    let staging = tmp_dir.join(dir.file_name().unwrap_or_default());
    let mut w = BagWriter::create(
        &staging,
        false,
        true,
        c.config_yaml.as_deref().unwrap_or(""),
    )?;
    let mut index = BTreeMap::new();
    for t in &c.topics {
        index.insert(t.name.clone(), w.add_topic(t.clone())?);
    }
    for m in &c.messages {
        w.write(index[&m.topic], m.log_ns, m.publish_ns, &m.data)?;
    }
    w.finish()?;
    let new_file = staging.join(w_file_name(&staging));
    std::fs::rename(&new_file, &c.file).map_err(io("cannot replace", &c.file))?;
    let meta = std::fs::read_to_string(staging.join("metadata.yaml"))
        .map_err(io("cannot read", &staging))?;
    // The file keeps its own name: point metadata.yaml at it.
    let own = c
        .file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let meta = meta.replace(&w_file_name(&staging), &own);
    write_atomic(&dir.join("metadata.yaml"), meta.as_bytes())?;
    let _ = std::fs::remove_dir_all(&tmp_dir);
    Ok((c.messages.len(), c.truncated))
}

fn w_file_name(dir: &Path) -> String {
    format!(
        "{}_0.mcap",
        dir.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    )
}

/// Serializes a message as it goes on the wire: encapsulation header + CDR.
///
/// # Errors
/// If serde refuses the value (not for the node's own types).
pub fn cdr<M: serde::Serialize>(msg: &M) -> Result<Vec<u8>, String> {
    let body = ros2_client::dds::rustdds::cdr_encoding::to_vec::<M, byteorder::LittleEndian>(msg)
        .map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Decodes a recorded sample of a node type.
///
/// # Errors
/// A message that is not CDR of `M`.
pub fn decode<M: serde::de::DeserializeOwned>(data: &[u8]) -> Result<M, String> {
    if data.len() < 4 || data[..2] != CDR_LE_HEADER[..2] {
        return Err("not little-endian CDR (bad encapsulation header)".into());
    }
    ros2_client::dds::rustdds::cdr_encoding::from_bytes::<M, byteorder::LittleEndian>(&data[4..])
        .map(|(m, _)| m)
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::{Clock, Time};

    /// A message is on the disk within a second even when nothing else is
    /// written after it (the recorder calls `flush_if_due` when idle).
    #[test]
    fn idle_flush_makes_a_message_durable() {
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("idle");
        let mut w = BagWriter::create(&bag, false, true, "").unwrap();
        w.add_topic(TopicInfo::new(
            "/clock",
            "rosgraph_msgs/msg/Clock",
            true,
            10,
        ))
        .unwrap();
        w.flush().unwrap();
        let clock = Clock {
            clock: Time { sec: 1, nanosec: 0 },
        };
        w.write(0, 1, 1, &cdr(&clock).unwrap()).unwrap();
        w.flush_if_due().unwrap();
        let count = |bag: &Path| read(bag, true).map_or(0, |c| c.messages.len());
        assert_eq!(count(&bag), 0, "held in the open chunk");
        std::thread::sleep(Duration::from_millis(1100));
        w.flush_if_due().unwrap();
        assert_eq!(count(&bag), 1, "flushed after a second");
        assert_eq!(w.finish().unwrap(), bag);
        assert_eq!(read(&bag, false).unwrap().messages.len(), 1);
    }
}
