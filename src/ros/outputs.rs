//! States out: what the tick loop hands over, published on every output
//! topic of the table (joint_states, mechanism_state, /clock and /tf every
//! tick; the markers at the visual rate; /diagnostics once a second), fed
//! to the Foxglove live view, and recorded with the bytes sent.
//!
//! A volatile topic published every tick or at the visual rate goes out
//! only while some reader on the domain subscribes to it (as a ROS node
//! that checks `get_subscription_count()` does): a sample no reader can
//! receive costs its serialisation and a wake-up of the DDS thread, a
//! sixth of an idle hil.yaml node's CPU (docs/realtime.md). The bag
//! records every sample regardless. Who subscribes is read from the
//! participant's discovery data whenever the node's graph changes, and
//! once a diagnostics period in case a graph event was dropped.

use std::sync::{Arc, Mutex};

use futures::stream::BoxStream;
use futures::StreamExt;
use ros2_client::dds::rustdds::DomainParticipant;
use ros2_client::NodeEvent;

use super::convert::{
    measured_joint_state, mechanism_state, rig_fault, strain_gauge, StateContext,
};
use super::diagnostics::diagnostics;
use super::msgs::{
    Clock, DiagnosticArray, JointState, MarkerArray, MechanismState, Padded, RigFault, StrainGauge,
    TFMessage, Time,
};
use super::recorder::{wall_ns, Recorder};
use super::ticker::{Commands, Diag, Output};
use super::topics::{Topic, TOPICS};
use super::visuals::Visuals;
use crate::foxglove::Feed;
use crate::model::TorqueSource;

/// The publishers and what they draw from; [`Outputs::run`] publishes
/// until the tick loop's channel closes.
pub struct Outputs {
    /// joint_states.
    pub joint_states: ros2_client::Publisher<Padded<JointState>>,
    /// mechanism_state.
    pub mechanism_state: ros2_client::Publisher<Padded<MechanismState>>,
    /// /clock, if `node.publish_clock`.
    pub clock: Option<ros2_client::Publisher<Padded<Clock>>>,
    /// /tf, if `node.publish_tf`.
    pub tf: Option<ros2_client::Publisher<Padded<TFMessage>>>,
    /// visualization_marker_array.
    pub markers: ros2_client::Publisher<Padded<MarkerArray>>,
    /// strain_gauge, if the rig has one.
    pub strain_gauge: Option<ros2_client::Publisher<Padded<StrainGauge>>>,
    /// rig_faults.
    pub rig_faults: ros2_client::Publisher<Padded<RigFault>>,
    /// /diagnostics.
    pub diagnostics: ros2_client::Publisher<Padded<DiagnosticArray>>,
    /// The pictures' state.
    pub visuals: Visuals,
    /// The Foxglove live view, if served.
    pub feed: Option<Feed>,
    /// The bag, if recording.
    pub recorder: Option<Recorder>,
    /// What mechanism_state names.
    pub context: StateContext,
    /// The command counters /diagnostics reports.
    pub commands: Arc<Commands>,
    /// /diagnostics' hardware id (the node's name).
    pub hardware_id: String,
    /// The configured torque source.
    pub source: TorqueSource,
    /// The last diagnostics period, for the status line.
    pub last: Arc<Mutex<Option<Diag>>>,
    /// Publications the DDS writers refused.
    pub refused: Refused,
    /// The participant, to count each output topic's subscribers.
    pub participant: DomainParticipant,
    /// The output topics (table rows) and their DDS names.
    pub out_topics: Vec<(Topic, String)>,
    /// The volatile streams (every tick or at the visual rate) that go
    /// out only while a reader subscribes.
    pub on_demand: Vec<Topic>,
    /// The node's graph events (readers matched and lost), from
    /// `Node::status_receiver`; `None` reads the discovery data only once
    /// a diagnostics period.
    pub graph: Option<BoxStream<'static, NodeEvent>>,
    /// Pad each sample to a multiple of 4 bytes ([`Padded`]): where the
    /// governance protects payloads.
    pub pad: bool,
}

/// Publications a DDS writer refused, per topic of the table: a reliable
/// writer whose acknowledgement window (`node.ack_window`) is full, because
/// a subscriber stopped acknowledging (a crashed peer, until its lease
/// ends) or fell that far behind. The sample is lost for every reader of
/// the topic; /diagnostics reports it.
#[derive(Debug, Default)]
pub struct Refused {
    counts: [u64; TOPICS.len()],
    reported: [u64; TOPICS.len()],
}

/// What [`Refused::report`] found for a diagnostics period.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RefusedReport {
    /// Refusals since the node started.
    pub total: u64,
    /// The topics with refusals in the period (table names), and how many.
    pub period: Vec<(&'static str, u64)>,
    /// Each output topic's discovered subscribers (table names), those of
    /// crashed peers included until their leases end.
    pub subscribers: Vec<(&'static str, usize)>,
}

impl Refused {
    /// Counts `r` against `topic` if the writer refused the sample.
    pub fn note<T, E>(&mut self, topic: Topic, r: Result<T, E>) {
        if r.is_err() {
            self.counts[topic.index()] += 1;
        }
    }

    /// The totals and the topics refused since the last report, with
    /// each output topic's `subscribers`.
    pub fn report(&mut self, subscribers: Vec<(&'static str, usize)>) -> RefusedReport {
        let period = TOPICS
            .iter()
            .zip(self.counts.iter().zip(&self.reported))
            .filter(|(_, (c, r))| c > r)
            .map(|(spec, (c, r))| (spec.name, c - r))
            .collect();
        self.reported = self.counts;
        RefusedReport {
            total: self.counts.iter().sum(),
            period,
            subscribers,
        }
    }
}

impl Outputs {
    /// Publishes each output of the tick loop as it comes.
    pub async fn run(mut self, mut from_ticks: tokio::sync::mpsc::Receiver<Output>) {
        let mut graph = self
            .graph
            .take()
            .unwrap_or_else(|| futures::stream::pending().boxed());
        // After the graph stream exists: a reader matched before is in the
        // discovery data, one matched after sends an event.
        let mut wanted = Wanted::from(&self.subscribers(), &self.on_demand);
        loop {
            let out = tokio::select! {
                out = from_ticks.recv() => out,
                Some(ev) = graph.next() => {
                    if matches!(ev, NodeEvent::Graph(_)) {
                        wanted = Wanted::from(&self.subscribers(), &self.on_demand);
                    }
                    continue;
                }
            };
            let Some(out) = out else { break };
            match out {
                Output::Tick(snap) => {
                    let st = &snap.state;
                    let stamp = Time::from_seconds(st.time);
                    // The faults that started or ended at the tick's
                    // start come first: a replay reads them before the
                    // tick they shape.
                    for e in &snap.faults {
                        let f = rig_fault(e);
                        self.record(Topic::RigFaults, wall_ns(), &f);
                        self.refused.note(
                            Topic::RigFaults,
                            self.rig_faults.publish(Padded::new(f, self.pad)),
                        );
                    }
                    let ms = mechanism_state(
                        st,
                        snap.status,
                        &snap.message,
                        snap.strength.margin(),
                        stamp,
                        &self.context,
                    );
                    if snap.notice {
                        // A trip: the last good state again, with the
                        // trip's status and reason, on mechanism_state alone.
                        self.record(Topic::MechanismState, wall_ns(), &ms);
                        self.refused.note(
                            Topic::MechanismState,
                            self.mechanism_state.publish(Padded::new(ms, self.pad)),
                        );
                        continue;
                    }
                    let now = wall_ns();
                    // What a reader or the bag takes is built.
                    let rec = self.recorder.is_some();
                    let want = |t: Topic| rec || wanted.sends(t);
                    if let (Some(p), true) = (&self.clock, want(Topic::Clock)) {
                        let c = Clock { clock: stamp };
                        self.record(Topic::Clock, now, &c);
                        if wanted.sends(Topic::Clock) {
                            self.refused
                                .note(Topic::Clock, p.publish(Padded::new(c, self.pad)));
                        }
                    }
                    // joint_states is the encoder's (none in a dropout).
                    if let (Some(enc), true) = (&snap.measurement.encoder, want(Topic::JointStates))
                    {
                        let js = measured_joint_state(st, enc, stamp);
                        self.record(Topic::JointStates, now, &js);
                        if wanted.sends(Topic::JointStates) {
                            self.refused.note(
                                Topic::JointStates,
                                self.joint_states.publish(Padded::new(js, self.pad)),
                            );
                        }
                    }
                    if let (Some(p), Some(g), true) = (
                        &self.strain_gauge,
                        &snap.measurement.gauge,
                        want(Topic::StrainGauge),
                    ) {
                        let m = strain_gauge(g, stamp);
                        self.record(Topic::StrainGauge, now, &m);
                        if wanted.sends(Topic::StrainGauge) {
                            self.refused
                                .note(Topic::StrainGauge, p.publish(Padded::new(m, self.pad)));
                        }
                    }
                    self.record(Topic::MechanismState, now, &ms);
                    if wanted.sends(Topic::MechanismState) {
                        self.refused.note(
                            Topic::MechanismState,
                            self.mechanism_state.publish(Padded::new(ms, self.pad)),
                        );
                    }
                    if let (Some(p), true) = (&self.tf, want(Topic::Tf)) {
                        let tf = self.visuals.tf(st, stamp);
                        self.record(Topic::Tf, now, &tf);
                        if wanted.sends(Topic::Tf) {
                            self.refused
                                .note(Topic::Tf, p.publish(Padded::new(tf, self.pad)));
                        }
                    }
                    // Drawn at the visual rate whoever reads them: the
                    // colour scale is the strain's peak over every
                    // picture, and a reader who joins late gets the same.
                    if self.visuals.due(st) {
                        let m = self.visuals.markers(st, stamp);
                        self.record(Topic::Markers, now, &m);
                        if wanted.sends(Topic::Markers) {
                            self.refused.note(
                                Topic::Markers,
                                self.markers.publish(Padded::new(m, self.pad)),
                            );
                        }
                    }
                    if let Some(f) = &mut self.feed {
                        f.tick(st);
                    }
                }
                Output::Diag(d) => {
                    let status = self.recorder.as_ref().map(|r| &*r.status);
                    let subscribers = self.subscribers();
                    wanted = Wanted::from(&subscribers, &self.on_demand);
                    let refused = self.refused.report(
                        subscribers
                            .iter()
                            .map(|(t, n)| (t.spec().name, *n))
                            .collect(),
                    );
                    // The memory a departed reader's unacknowledged samples
                    // held goes back to the system (glibc keeps freed heap
                    // otherwise): a few hundred µs a second, off the tick thread.
                    trim_heap();
                    let msg = diagnostics(
                        &d,
                        &self.commands,
                        &refused,
                        &self.hardware_id,
                        self.source,
                        status,
                    );
                    self.record(Topic::Diagnostics, wall_ns(), &msg);
                    self.refused.note(
                        Topic::Diagnostics,
                        self.diagnostics.publish(Padded::new(msg, self.pad)),
                    );
                    if let Ok(mut l) = self.last.lock() {
                        *l = Some(*d);
                    }
                }
            }
        }
    }

    /// Each output topic's discovered subscribers.
    fn subscribers(&self) -> Vec<(Topic, usize)> {
        let readers = self.participant.discovered_readers();
        self.out_topics
            .iter()
            .map(|(topic, dds)| {
                let n = readers
                    .iter()
                    .filter(|r| &r.subscription_topic_data.topic_name == dds)
                    .count();
                (*topic, n)
            })
            .collect()
    }

    /// Records a message sent on `topic` at `now` (log and publish time).
    fn record<M: serde::Serialize>(&self, topic: Topic, now: u64, msg: &M) {
        if let Some(r) = &self.recorder {
            r.record(topic.index(), now, now, msg);
        }
    }
}

/// Which output topics go out: the streams of `on_demand` that have a
/// discovered subscriber, and every other topic (the URDF, the faults,
/// the diagnostics, and a stream made transient local, which a late
/// reader asks back).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Wanted([bool; TOPICS.len()]);

impl Wanted {
    /// From each output topic's subscriber count.
    fn from(subscribers: &[(Topic, usize)], on_demand: &[Topic]) -> Self {
        let mut w = [true; TOPICS.len()];
        for t in on_demand {
            w[t.index()] = false;
        }
        for &(topic, n) in subscribers {
            w[topic.index()] |= n > 0;
        }
        Wanted(w)
    }

    /// Whether a sample on `topic` is published.
    fn sends(&self, topic: Topic) -> bool {
        self.0[topic.index()]
    }
}

/// Returns the heap's free memory at its top and in its arenas to the
/// system.
fn trim_heap() {
    // SAFETY: malloc_trim only walks and releases glibc's own free lists.
    unsafe {
        libc::malloc_trim(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stream_goes_out_while_subscribed_and_the_rest_always() {
        let on_demand = [Topic::JointStates, Topic::Tf];
        let w = Wanted::from(&[(Topic::JointStates, 0), (Topic::Tf, 2)], &on_demand);
        assert!(!w.sends(Topic::JointStates));
        assert!(w.sends(Topic::Tf));
        // Not on demand: sent whatever its subscribers.
        assert!(w.sends(Topic::MechanismState));
        assert!(w.sends(Topic::Diagnostics));
        let w = Wanted::from(&[(Topic::JointStates, 1)], &on_demand);
        assert!(w.sends(Topic::JointStates) && !w.sends(Topic::Tf));
    }
}
