//! Reading a bag back, streaming: records are pulled from the file a
//! buffer at a time through mcap's sans-I/O reader, so memory stays flat
//! with the file's size (it grows with the largest chunk, not the file).
//! Lenient reading stops quietly at the first damage (a recorder killed
//! mid-chunk) and says so.

use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::metadata::parse_qos;
use super::{io, mcap_file, BagError, Qos, TopicInfo, CONFIG_RECORD};

/// A message read back from a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct Recorded {
    /// Index of its topic in [`BagReader::topics`].
    pub topic: usize,
    /// Log time, ns.
    pub log_ns: u64,
    /// Publish time, ns.
    pub publish_ns: u64,
    /// The serialized message (CDR with its encapsulation header).
    pub data: Vec<u8>,
}

/// The longest record (or decompressed chunk) a file of `len` bytes may
/// hold: 64 times the file (zstd packs the node's messages ~10 to 1), at
/// least 64 MiB and at most 1 GiB. A length field that claims more is
/// damage, refused before anything of that size is allocated.
fn record_length_limit(len: u64) -> usize {
    let limit = len.saturating_mul(64).clamp(64 << 20, 1 << 30);
    usize::try_from(limit).unwrap_or(usize::MAX)
}

/// Streams the messages of a bag directory's MCAP file in file order.
pub struct BagReader {
    path: PathBuf,
    file: File,
    /// Bytes of the file not yet read: no read asks for more (a length
    /// read from a damaged file is not trusted beyond what is there).
    left: u64,
    reader: LinearReader,
    lenient: bool,
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, usize>,
    topics: Vec<TopicInfo>,
    config_yaml: Option<String>,
    pending: Option<Recorded>,
    truncated: bool,
    /// Where and why a lenient read stopped.
    stopped: Option<String>,
    /// The file's size, bytes.
    size: u64,
    /// Messages yielded so far.
    yielded: usize,
    done: bool,
}

impl BagReader {
    /// Opens a bag directory and reads up to its first message, so that
    /// the stored config and the topics declared before it are known.
    /// With `lenient`, a file cut short (no summary, a torn last chunk)
    /// yields what precedes the damage.
    ///
    /// # Errors
    /// [`BagError`] if there is no MCAP file, it is not MCAP, or (not
    /// lenient) it is damaged before its first message.
    pub fn open(dir: &Path, lenient: bool) -> Result<Self, BagError> {
        let path = mcap_file(dir)?;
        let file = File::open(&path).map_err(io("cannot open", &path))?;
        let left = file
            .metadata()
            .map_err(io("cannot read the size of", &path))?
            .len();
        // Every chunk's CRC is checked before any of its records is
        // yielded: checked at its end only, a damaged message would be
        // replayed first and reported as a divergence, or recovered as if
        // it were good. A lenient read stops before a damaged chunk as
        // before a torn one; what it keeps is what the recorder had
        // flushed (a flush ends a chunk) up to the damage.
        let options = LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            .with_skip_end_magic(lenient)
            .with_record_length_limit(record_length_limit(left));
        let mut r = BagReader {
            path,
            file,
            left,
            reader: LinearReader::new_with_options(options),
            lenient,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            topics: Vec::new(),
            config_yaml: None,
            pending: None,
            truncated: false,
            stopped: None,
            size: left,
            yielded: 0,
            done: false,
        };
        r.pending = r.next_message().transpose()?;
        Ok(r)
    }

    /// The MCAP file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The config stored when the bag was made (MCAP metadata record
    /// `flexcrank`), if any.
    pub fn config_yaml(&self) -> Option<&str> {
        self.config_yaml.as_deref()
    }

    /// The topics seen so far, in the order their channels appeared.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// Whether lenient reading stopped at damage (a killed recorder).
    pub fn truncated(&self) -> bool {
        self.truncated
    }

    /// Where and why lenient reading stopped, if it did: after which
    /// message, within which bytes of the file, and the damage found.
    pub fn stopped(&self) -> Option<&str> {
        self.stopped.as_deref()
    }

    fn damaged(&mut self, source: mcap::McapError) -> Option<Result<Recorded, BagError>> {
        self.done = true;
        if matches!(source, mcap::McapError::BadMagic) {
            // Not a recording cut short: not a recording at all.
            Some(Err(BagError::Corrupt {
                path: self.path.clone(),
                message: "not an MCAP file (bad magic)".into(),
            }))
        } else if self.lenient {
            self.truncated = true;
            let read = self.size - self.left;
            self.stopped = Some(format!(
                "after message {}, in the file's bytes up to {read} of {}: {source}",
                self.yielded, self.size
            ));
            None
        } else {
            Some(Err(BagError::Damaged {
                path: self.path.clone(),
                source,
            }))
        }
    }

    fn next_message(&mut self) -> Option<Result<Recorded, BagError>> {
        while !self.done {
            let event = match self.reader.next_event() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(e)) => return self.damaged(e),
                Some(Ok(e)) => e,
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(need) => {
                    // Past the file's end there is nothing to read: the
                    // reader then sees its end (a read of 0) and says
                    // the file is cut short.
                    let want = need.min(usize::try_from(self.left).unwrap_or(usize::MAX));
                    let buf = self.reader.insert(want);
                    match self.file.read(buf) {
                        Ok(n) => {
                            self.left = self.left.saturating_sub(n as u64);
                            self.reader.notify_read(n)
                        }
                        Err(source) => {
                            self.done = true;
                            return Some(Err(BagError::Io {
                                what: "cannot read",
                                path: self.path.clone(),
                                source,
                            }));
                        }
                    }
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let record = match mcap::parse_record(opcode, data) {
                Ok(r) => r,
                Err(e) => return self.damaged(e),
            };
            match record {
                Record::Schema { header, data } => {
                    let text = String::from_utf8_lossy(&data).into_owned();
                    self.schemas.insert(header.id, (header.name, text));
                }
                Record::Channel(c) => {
                    let (ty, definition) =
                        self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                    let qos = c
                        .metadata
                        .get("offered_qos_profiles")
                        .and_then(|q| parse_qos(q))
                        .unwrap_or(Qos {
                            reliable: true,
                            transient_local: false,
                            depth: 10,
                        });
                    self.topics.push(TopicInfo {
                        name: c.topic.clone(),
                        ty,
                        definition,
                        type_hash: c.metadata.get("topic_type_hash").cloned(),
                        qos,
                    });
                    self.channels.insert(c.id, self.topics.len() - 1);
                }
                Record::Metadata(m) if m.name == CONFIG_RECORD => {
                    self.config_yaml = m.metadata.get("config").cloned();
                }
                Record::Message { header, data } => {
                    let Some(&topic) = self.channels.get(&header.channel_id) else {
                        return self.damaged(mcap::McapError::UnknownChannel(
                            header.sequence,
                            header.channel_id,
                        ));
                    };
                    self.yielded += 1;
                    return Some(Ok(Recorded {
                        topic,
                        log_ns: header.log_time,
                        publish_ns: header.publish_time,
                        data: data.into_owned(),
                    }));
                }
                _ => {}
            }
        }
        None
    }
}

impl Iterator for BagReader {
    type Item = Result<Recorded, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(m) = self.pending.take() {
            return Some(Ok(m));
        }
        self.next_message()
    }
}
