//! Commands in: `torque_command` and `joint_commands` (as
//! topic_based_ros2_control's TopicBasedSystem sends them) feed one
//! [`CommandPath`] to the tick loop, with the same bad-input rules; both
//! are recorded as received.

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures::StreamExt;

use super::convert::crank_effort;
use super::msgs::{Float64, JointState};
use super::recorder::{wall_ns, Recorder};
use super::ticker::Commands;
use super::topics::Topic;

/// The one path every torque command takes, whichever topic brought it:
/// refused if not finite (the last good one holds), saturated to
/// ±max_torque, then the latest value (real time) or one tick (lockstep).
pub struct CommandPath {
    /// The counters /diagnostics reports.
    pub counts: Arc<Commands>,
    /// In lockstep, each command is one tick.
    pub lockstep: Option<std::sync::mpsc::SyncSender<f64>>,
    /// Commands beyond ± this are clipped, N·m.
    pub max_torque: f64,
    /// When a refusal was last logged (once a second at most).
    pub last_warn: Mutex<Option<Instant>>,
}

impl CommandPath {
    /// Offers a command that came on `topic`.
    pub fn offer(&self, v: f64, topic: &str) {
        let c = &self.counts;
        c.received.fetch_add(1, Ordering::Relaxed);
        if !v.is_finite() {
            let n = c.rejected.fetch_add(1, Ordering::Relaxed) + 1;
            if let Ok(mut last) = self.last_warn.lock() {
                if last.is_none_or(|t| t.elapsed() > Duration::from_secs(1)) {
                    log::warn!(
                        "rejected torque command {v} on {topic} (not finite; {n} rejected so far); holding the last good value"
                    );
                    *last = Some(Instant::now());
                }
            }
            return;
        }
        let clipped = v.clamp(-self.max_torque, self.max_torque);
        if clipped != v {
            c.saturated.fetch_add(1, Ordering::Relaxed);
        }
        match &self.lockstep {
            Some(tx) => {
                if tx.try_send(clipped).is_err() {
                    c.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
            None => c.set(clipped),
        }
    }
}

/// Records an incoming message: log time now, publish time the sender's
/// source timestamp when it has one.
fn record_input<M: serde::Serialize>(
    rec: &Option<Recorder>,
    topic: Topic,
    source: Option<ros2_client::ROSTime>,
    msg: &M,
) {
    if let Some(rec) = rec {
        let now = wall_ns();
        let sent = source.map_or(now, |t| u64::try_from(t.to_nanos()).unwrap_or(now));
        rec.record(topic.index(), now, sent, msg);
    }
}

/// `torque_command`: each value as it comes.
pub async fn torque_commands(
    sub: ros2_client::Subscription<Float64>,
    path: Arc<CommandPath>,
    rec: Option<Recorder>,
) {
    let stream = sub.async_stream();
    futures::pin_mut!(stream);
    while let Some(r) = stream.next().await {
        let Ok((msg, info)) = r else { continue };
        record_input(&rec, Topic::TorqueCommand, info.source_timestamp(), &msg);
        path.offer(msg.data, "torque_command");
    }
}

/// `joint_commands`: the effort of crank_joint; a message without it,
/// with mismatched arrays or a NaN is refused, counted and logged once a
/// second, and the last good command holds.
pub async fn joint_commands(
    sub: ros2_client::Subscription<JointState>,
    path: Arc<CommandPath>,
    rec: Option<Recorder>,
) {
    let stream = sub.async_stream();
    futures::pin_mut!(stream);
    let mut last_warn: Option<Instant> = None;
    while let Some(r) = stream.next().await {
        let Ok((msg, info)) = r else { continue };
        record_input(&rec, Topic::JointCommands, info.source_timestamp(), &msg);
        let counts = &path.counts;
        counts.joint_received.fetch_add(1, Ordering::Relaxed);
        match crank_effort(&msg) {
            Ok(v) => path.offer(v, "joint_commands"),
            Err(why) => {
                counts.received.fetch_add(1, Ordering::Relaxed);
                counts.rejected.fetch_add(1, Ordering::Relaxed);
                let n = counts.joint_refused.fetch_add(1, Ordering::Relaxed) + 1;
                if last_warn.is_none_or(|t| t.elapsed() > Duration::from_secs(1)) {
                    log::warn!(
                        "refused a joint_commands message: {why} ({n} refused so far); holding the last good command"
                    );
                    last_warn = Some(Instant::now());
                }
            }
        }
    }
}
