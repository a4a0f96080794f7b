//! Recording what the node publishes and receives into a rosbag2 bag, on
//! a thread of its own so that the disk never delays the DDS side. A full
//! queue drops samples (counted); a disk error stops the recording (the
//! node keeps running and reports ERROR on /diagnostics).

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TryRecvError, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use super::msgs::encode;
use crate::bag::{BagError, BagWriter, TopicInfo};

/// Where and how to record.
#[derive(Debug, Clone)]
pub struct RecordSettings {
    /// The bag directory.
    pub dir: PathBuf,
    /// Replace an existing bag.
    pub overwrite: bool,
    /// zstd chunk compression.
    pub zstd: bool,
}

/// Shared state of a recording.
#[derive(Debug, Default)]
pub struct RecordStatus {
    /// Samples handed to the writer.
    pub queued: AtomicU64,
    /// Samples dropped because the writer fell behind.
    pub dropped: AtomicU64,
    /// Why recording stopped, if it did.
    pub failed: Mutex<Option<String>>,
}

type Sample = (usize, u64, u64, Vec<u8>);

/// How often the writer thread drains the queue.
const POLL: Duration = Duration::from_millis(10);

/// The recording side the node's tasks use.
#[derive(Clone)]
pub struct Recorder {
    tx: SyncSender<Sample>,
    /// Shared counters and failure.
    pub status: Arc<RecordStatus>,
}

/// Nanoseconds since the Unix epoch, now.
pub fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl Recorder {
    /// Creates the bag, registers `topics` (their indices are the order
    /// given) and starts the writer thread.
    ///
    /// # Errors
    /// [`BagError`] if the bag cannot be created.
    pub fn start(
        settings: &RecordSettings,
        topics: Vec<TopicInfo>,
        config_yaml: &str,
    ) -> Result<(Recorder, JoinHandle<()>), BagError> {
        let mut w = BagWriter::create(
            &settings.dir,
            settings.overwrite,
            settings.zstd,
            config_yaml,
        )?;
        for t in topics {
            w.add_topic(t)?;
        }
        w.flush()?;
        let status = Arc::new(RecordStatus::default());
        let (tx, rx) = sync_channel::<Sample>(16_384);
        let st = Arc::clone(&status);
        let dir = settings.dir.clone();
        let handle = std::thread::Builder::new()
            .name("flexcrank-bag".into())
            .spawn(move || {
                let mut failed = false;
                // Polled, not woken: a sender only wakes a receiver that
                // is blocked in recv, and those wake-ups (4 000 a second,
                // a futex call on the node's side each) cost more than the
                // writing. Draining every 10 ms needs a queue of 40 samples.
                let stop = |e: BagError| {
                    let reason = crate::error_chain(&e);
                    log::error!("recording stopped: {reason}");
                    if let Ok(mut f) = st.failed.lock() {
                        *f = Some(reason);
                    }
                };
                loop {
                    let mut closed = false;
                    loop {
                        match rx.try_recv() {
                            Ok((topic, log, publish, data)) if !failed => {
                                if let Err(e) = w.write(topic, log, publish, &data) {
                                    stop(e);
                                    failed = true;
                                }
                            }
                            Ok(_) => {}
                            Err(TryRecvError::Empty) => break,
                            Err(TryRecvError::Disconnected) => {
                                closed = true;
                                break;
                            }
                        }
                    }
                    if !failed {
                        if let Err(e) = w.flush_if_due() {
                            stop(e);
                            failed = true;
                        }
                    }
                    if closed {
                        break;
                    }
                    std::thread::sleep(POLL);
                }
                if failed {
                    // The file ends at the last complete flush (or inside a
                    // chunk the disk refused); finishing it would only fail
                    // again. Dropping the writer leaves it as it is.
                    drop(w);
                    log::error!(
                        "bag {} left unfinished after the disk error; it holds what was \
                         flushed before it: `flexcrank bag recover {}` rebuilds it once \
                         there is space",
                        dir.display(),
                        dir.display()
                    );
                    return;
                }
                let counts = w.counts();
                match w.finish() {
                    Ok(_) => log::info!(
                        "bag {} finished: {}",
                        dir.display(),
                        counts
                            .iter()
                            .map(|(t, n)| format!("{t} {n}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                    Err(e) => log::error!(
                        "cannot finish the bag {}: {}",
                        dir.display(),
                        crate::error_chain(&e)
                    ),
                }
            })
            .map_err(|e| BagError::Io {
                what: "cannot start the bag thread for",
                path: settings.dir.clone(),
                source: e,
            })?;
        Ok((Recorder { tx, status }, handle))
    }

    /// Records a message (serialized here exactly as it goes on the wire).
    pub fn record<M: serde::Serialize>(&self, topic: usize, log_ns: u64, publish_ns: u64, msg: &M) {
        let Ok(data) = encode(msg) else { return };
        match self.tx.try_send((topic, log_ns, publish_ns, data)) {
            Ok(()) => {
                self.status.queued.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Full(_)) => {
                self.status.dropped.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Disconnected(_)) => {}
        }
    }
}
