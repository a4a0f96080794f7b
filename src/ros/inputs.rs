//! Commands in: `torque_command` and `joint_commands` (as
//! topic_based_ros2_control's TopicBasedSystem sends them) feed one
//! [`CommandPath`] to the tick loop, with the same bad-input rules; both
//! are recorded as received.

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures::StreamExt;
use ros2_client::{MessageInfo, Subscription};

use super::convert::crank_effort;
use super::msgs::{Checked, Float64, JointState, Strict};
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

/// The torque_command subscription, decoded strictly.
pub type TorqueSub = Subscription<Checked<Float64>>;
/// The joint_commands subscription, decoded strictly.
pub type JointSub = Subscription<Checked<JointState>>;

impl CommandPath {
    /// Counts a sample on `topic` that is not its type's layout (or does
    /// not decode at all: `why`), logged once a second; nothing is applied.
    pub fn malformed(&self, topic: &str, why: &str) {
        let c = &self.counts;
        c.received.fetch_add(1, Ordering::Relaxed);
        c.rejected.fetch_add(1, Ordering::Relaxed);
        let n = c.malformed.fetch_add(1, Ordering::Relaxed) + 1;
        if let Ok(mut last) = self.last_warn.lock() {
            if last.is_none_or(|t| t.elapsed() > Duration::from_secs(1)) {
                log::warn!(
                    "refused a malformed sample on {topic}: {why} ({n} malformed so far); holding the last good command"
                );
                *last = Some(Instant::now());
            }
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

/// A `torque_command` message, recorded, through the path.
fn accept_torque(path: &CommandPath, rec: &Option<Recorder>, msg: &Float64, info: &MessageInfo) {
    record_input(rec, Topic::TorqueCommand, info.source_timestamp(), msg);
    path.offer(msg.data, "torque_command");
}

/// A `joint_commands` message, recorded: the effort of crank_joint through
/// the path; a message without it, with mismatched arrays or a NaN is
/// refused, counted and logged once a second (`last_warn`), and the last
/// good command holds.
fn accept_joint(
    path: &CommandPath,
    rec: &Option<Recorder>,
    msg: &JointState,
    info: &MessageInfo,
    last_warn: &mut Option<Instant>,
) {
    record_input(rec, Topic::JointCommands, info.source_timestamp(), msg);
    let counts = &path.counts;
    counts.joint_received.fetch_add(1, Ordering::Relaxed);
    match crank_effort(msg) {
        Ok(v) => path.offer(v, "joint_commands"),
        Err(why) => {
            counts.received.fetch_add(1, Ordering::Relaxed);
            counts.rejected.fetch_add(1, Ordering::Relaxed);
            let n = counts.joint_refused.fetch_add(1, Ordering::Relaxed) + 1;
            if last_warn.is_none_or(|t| t.elapsed() > Duration::from_secs(1)) {
                log::warn!(
                    "refused a joint_commands message: {why} ({n} refused so far); holding the last good command"
                );
                *last_warn = Some(Instant::now());
            }
        }
    }
}

/// `torque_command` as a task, each value as it comes (lockstep: each
/// command is a tick, which the tick thread waits for).
pub async fn torque_commands(sub: TorqueSub, path: Arc<CommandPath>, rec: Option<Recorder>) {
    let stream = sub.async_stream_seed(Strict::new());
    futures::pin_mut!(stream);
    while let Some(r) = stream.next().await {
        match r {
            Ok((Checked::Valid(msg), info)) => accept_torque(&path, &rec, &msg, &info),
            Ok((Checked::Malformed(why), _)) => path.malformed("torque_command", &why),
            Err(e) => path.malformed("torque_command", &format!("{e:?}")),
        }
    }
}

/// `joint_commands` as a task (lockstep), as [`torque_commands`].
pub async fn joint_commands(sub: JointSub, path: Arc<CommandPath>, rec: Option<Recorder>) {
    let stream = sub.async_stream_seed(Strict::new());
    futures::pin_mut!(stream);
    let mut last_warn: Option<Instant> = None;
    while let Some(r) = stream.next().await {
        match r {
            Ok((Checked::Valid(msg), info)) => {
                accept_joint(&path, &rec, &msg, &info, &mut last_warn)
            }
            Ok((Checked::Malformed(why), _)) => path.malformed("joint_commands", &why),
            Err(e) => path.malformed("joint_commands", &format!("{e:?}")),
        }
    }
}

/// The most samples one [`CommandPoll::poll`] takes from a topic: a
/// sender flooding the node cannot hold the tick thread (the rest wait
/// for the next tick; keep-last QoS bounds them anyway).
const POLL_MAX: usize = 256;

/// Both command topics, taken by the tick thread itself at each tick in
/// real time: a command then wakes no thread of the node (with the
/// subscriptions on a tokio task, RustDDS woke the runtime's thread about
/// twice per command). A command is applied from the tick after it
/// arrived either way. Within one tick, joint_commands' messages are
/// taken after torque_command's, so that its value wins.
pub struct CommandPoll {
    torque: TorqueSub,
    joint: JointSub,
    path: Arc<CommandPath>,
    rec: Option<Recorder>,
    last_warn: Option<Instant>,
}

impl CommandPoll {
    /// The poll of these subscriptions into `path`, recording to `rec`.
    pub fn new(
        torque: TorqueSub,
        joint: JointSub,
        path: Arc<CommandPath>,
        rec: Option<Recorder>,
    ) -> Self {
        CommandPoll {
            torque,
            joint,
            path,
            rec,
            last_warn: None,
        }
    }

    /// Takes the commands that arrived since the last call, in order of
    /// arrival per topic (a sample that does not decode is skipped, as the
    /// tasks skip it).
    pub fn poll(&mut self) {
        let (path, rec) = (&self.path, &self.rec);
        drain(&self.torque, path, "torque_command", |msg, info| {
            accept_torque(path, rec, &msg, &info)
        });
        let last_warn = &mut self.last_warn;
        drain(&self.joint, path, "joint_commands", |msg, info| {
            accept_joint(path, rec, &msg, &info, last_warn)
        });
    }
}

/// Takes up to [`POLL_MAX`] samples waiting in `sub`, each valid one to
/// `accept`; the others are counted on `path` as malformed.
fn drain<M: 'static + serde::de::DeserializeOwned>(
    sub: &Subscription<Checked<M>>,
    path: &CommandPath,
    topic: &str,
    mut accept: impl FnMut(M, MessageInfo),
) {
    for _ in 0..POLL_MAX {
        match sub.take_seed(Strict::new()) {
            Ok(Some((Checked::Valid(msg), info))) => accept(msg, info),
            Ok(Some((Checked::Malformed(why), _))) => path.malformed(topic, &why),
            Ok(None) => break,
            Err(e) => path.malformed(topic, &format!("{e:?}")),
        }
    }
}
