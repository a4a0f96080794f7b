//! Writing one bag. Durable: a chunk is closed and flushed once messages
//! have waited a second (by the writer's clock) — at the next write, or at
//! [`BagWriter::flush_if_due`] when idle — so a killed recorder loses at
//! most the last second; [`super::recover`] rebuilds the rest.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::metadata::{metadata_yaml, qos_yaml, Summary};
use super::{holds_bag, io, BagError, TopicInfo, CONFIG_RECORD};
use crate::files::write_atomic;

/// How long messages may wait in an open chunk before it is flushed.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);

/// The time the writer measures its flush interval on.
pub trait BagClock: Send {
    /// Time since some fixed origin.
    fn now(&self) -> Duration;
}

/// CLOCK_MONOTONIC, from the writer's creation.
#[derive(Debug)]
pub struct MonotonicClock(Instant);

impl Default for MonotonicClock {
    fn default() -> Self {
        MonotonicClock(Instant::now())
    }
}

impl BagClock for MonotonicClock {
    fn now(&self) -> Duration {
        self.0.elapsed()
    }
}

/// A clock that moves only when told to (tests).
#[derive(Debug, Clone, Default)]
pub struct ManualClock(Arc<AtomicU64>);

impl ManualClock {
    /// Moves the clock forward.
    pub fn advance(&self, by: Duration) {
        self.0.fetch_add(by.as_nanos() as u64, Ordering::SeqCst);
    }
}

impl BagClock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.0.load(Ordering::SeqCst))
    }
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
    path: PathBuf,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<TopicState>,
    start_ns: Option<u64>,
    end_ns: u64,
    clock: Box<dyn BagClock>,
    last_flush: Duration,
    /// Messages written since the last flush.
    unflushed: bool,
    config_yaml: String,
}

fn closed(path: &Path) -> BagError {
    BagError::Corrupt {
        path: path.to_path_buf(),
        message: "the bag was already finished".into(),
    }
}

/// The MCAP file name of a bag directory: `<dir name>_0.mcap`.
pub fn file_name_for(dir: &Path) -> String {
    let stem = dir
        .file_name()
        .map_or_else(|| "bag".to_string(), |n| n.to_string_lossy().into_owned());
    format!("{stem}_0.mcap")
}

impl BagWriter {
    /// Creates `dir` (or refuses an existing bag unless `overwrite`) and
    /// starts `<dir name>_0.mcap` with the config stored in it; `zstd`
    /// picks chunk compression.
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
        let file_name = file_name_for(dir);
        let path = dir.join(&file_name);
        let file = File::create(&path).map_err(io("cannot create", &path))?;
        let mcap_err = |source| BagError::Mcap {
            path: path.clone(),
            source,
        };
        let mut mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!(
                "flexcrank ",
                env!("CARGO_PKG_VERSION"),
                " (mcap crate)"
            ))
            .compression(zstd.then_some(mcap::Compression::Zstd))
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(mcap_err)?;
        let meta = mcap::records::Metadata {
            name: CONFIG_RECORD.into(),
            metadata: BTreeMap::from([("config".to_string(), config_yaml.to_string())]),
        };
        mcap.write_metadata(&meta).map_err(mcap_err)?;
        Ok(BagWriter {
            dir: dir.to_path_buf(),
            file_name,
            path,
            mcap: Some(mcap),
            topics: Vec::new(),
            start_ns: None,
            end_ns: 0,
            clock: Box::new(MonotonicClock::default()),
            last_flush: Duration::ZERO,
            unflushed: false,
            config_yaml: config_yaml.to_string(),
        })
    }

    /// Measures the flush interval on `clock` instead of CLOCK_MONOTONIC.
    pub fn with_clock(mut self, clock: impl BagClock + 'static) -> Self {
        self.last_flush = clock.now();
        self.clock = Box::new(clock);
        self
    }

    fn mcap_err(&self) -> impl FnOnce(mcap::McapError) -> BagError + '_ {
        move |source| BagError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// Adds a topic; returns its index for [`BagWriter::write`].
    ///
    /// # Errors
    /// The MCAP writer failed.
    pub fn add_topic(&mut self, info: TopicInfo) -> Result<usize, BagError> {
        let qos = qos_yaml(&info.qos).map_err(BagError::Metadata)?;
        let path = self.path.clone();
        let mcap_err = |source| BagError::Mcap {
            path: path.clone(),
            source,
        };
        let w = self.mcap.as_mut().ok_or_else(|| closed(&path))?;
        let schema = w
            .add_schema(&info.ty, "ros2msg", info.definition.as_bytes())
            .map_err(mcap_err)?;
        let mut meta = BTreeMap::from([("offered_qos_profiles".to_string(), qos)]);
        if let Some(hash) = &info.type_hash {
            meta.insert("topic_type_hash".to_string(), hash.clone());
        }
        let channel = w
            .add_channel(schema, &info.name, "cdr", &meta)
            .map_err(mcap_err)?;
        self.topics.push(TopicState {
            info,
            channel,
            count: 0,
            sequence: 0,
        });
        Ok(self.topics.len() - 1)
    }

    /// The topics added, in index order.
    pub fn topics(&self) -> impl Iterator<Item = &TopicInfo> {
        self.topics.iter().map(|t| &t.info)
    }

    /// Writes one serialized sample of topic `topic` (an index from
    /// [`BagWriter::add_topic`]).
    ///
    /// # Errors
    /// The MCAP writer or the disk failed; the bag should then be
    /// abandoned (and recovered).
    ///
    /// # Panics
    /// If `topic` is not an index `add_topic` returned.
    pub fn write(
        &mut self,
        topic: usize,
        log_ns: u64,
        publish_ns: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let t = &mut self.topics[topic];
        t.count += 1;
        t.sequence = t.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: t.channel,
            sequence: t.sequence,
            log_time: log_ns,
            publish_time: publish_ns,
        };
        let path = self.path.clone();
        let w = self.mcap.as_mut().ok_or_else(|| closed(&path))?;
        w.write_to_known_channel(&header, data)
            .map_err(|source| BagError::Mcap { path, source })?;
        self.start_ns = Some(self.start_ns.map_or(log_ns, |s| s.min(log_ns)));
        self.end_ns = self.end_ns.max(log_ns);
        self.unflushed = true;
        self.flush_if_due()
    }

    /// Flushes if messages have waited [`FLUSH_INTERVAL`] since the last
    /// flush (call it when idle too, so that a quiet stretch does not hold
    /// them back).
    ///
    /// # Errors
    /// The disk failed.
    pub fn flush_if_due(&mut self) -> Result<(), BagError> {
        if self.unflushed && self.clock.now() >= self.last_flush + FLUSH_INTERVAL {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the current chunk and pushes it to the disk.
    ///
    /// # Errors
    /// The disk failed.
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.last_flush = self.clock.now();
        self.unflushed = false;
        let path = self.path.clone();
        let w = self.mcap.as_mut().ok_or_else(|| closed(&path))?;
        w.flush().map_err(|source| BagError::Mcap { path, source })
    }

    /// Messages written per topic.
    pub fn counts(&self) -> Vec<(String, u64)> {
        self.topics
            .iter()
            .map(|t| (t.info.name.clone(), t.count))
            .collect()
    }

    /// Writes the summary, the rosbag2 metadata record and metadata.yaml;
    /// returns the bag directory.
    ///
    /// # Errors
    /// The disk failed.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        let summary = Summary {
            file_name: self.file_name.clone(),
            start_ns: self.start_ns.unwrap_or(0),
            end_ns: self.end_ns,
            topics: self
                .topics
                .iter()
                .map(|t| (t.info.clone(), t.count))
                .collect(),
            config_yaml: self.config_yaml.clone(),
        };
        let yaml = metadata_yaml(&summary).map_err(BagError::Metadata)?;
        let mut w = self.mcap.take().ok_or_else(|| closed(&self.path))?;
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
        inner.flush().map_err(io("cannot write", &self.path))?;
        inner
            .get_ref()
            .sync_all()
            .map_err(io("cannot sync", &self.path))?;
        write_atomic(&self.dir.join("metadata.yaml"), yaml.as_bytes())?;
        Ok(self.dir.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::{BagReader, Qos};

    fn clock_topic() -> TopicInfo {
        TopicInfo {
            name: "/clock".into(),
            ty: "rosgraph_msgs/msg/Clock".into(),
            definition: "builtin_interfaces/Time clock\n".into(),
            type_hash: None,
            qos: Qos {
                reliable: true,
                transient_local: false,
                depth: 10,
            },
        }
    }

    fn count(bag: &Path) -> usize {
        BagReader::open(bag, true).map_or(0, |r| r.filter(Result::is_ok).count())
    }

    /// A message reaches the disk once it has waited the flush interval
    /// on the writer's clock, even when nothing is written after it (the
    /// recorder calls `flush_if_due` when idle).
    #[test]
    fn idle_flush_makes_a_message_durable() {
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("idle");
        let clock = ManualClock::default();
        let mut w = BagWriter::create(&bag, false, true, "")
            .unwrap()
            .with_clock(clock.clone());
        w.add_topic(clock_topic()).unwrap();
        w.flush().unwrap();
        w.write(0, 1, 1, &[0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0])
            .unwrap();
        w.flush_if_due().unwrap();
        assert_eq!(count(&bag), 0, "held in the open chunk");
        clock.advance(FLUSH_INTERVAL - Duration::from_nanos(1));
        w.flush_if_due().unwrap();
        assert_eq!(count(&bag), 0, "not yet due");
        clock.advance(Duration::from_nanos(1));
        w.flush_if_due().unwrap();
        assert_eq!(count(&bag), 1, "flushed once due");
        assert_eq!(w.finish().unwrap(), bag);
        assert_eq!(count(&bag), 1);
    }
}
