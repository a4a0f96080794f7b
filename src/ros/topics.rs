//! The one table of the node's topics: name, type, QoS and direction.
//! The node creates its endpoints from it, the recorder registers its
//! channels from it (in table order, so a topic's recorder index is its
//! position), `simulate --bag` records its outgoing topics, and the tests
//! and benchmarks take their QoS from it.

use std::time::Duration;

use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::ros2::{policy, QosPolicies, QosPolicyBuilder};
use ros2_client::{MessageTypeName, QosProfile};

use super::args::Names;
use super::params::NodeConfig;
use super::schemas;
use crate::bag::{Qos, TopicInfo};
use crate::rig::RigConfig;

/// A topic the node speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// std_msgs/Float64 torque commands, in.
    TorqueCommand,
    /// sensor_msgs/JointState, out, every tick.
    JointStates,
    /// flexcrank_msgs/MechanismState, out, every tick.
    MechanismState,
    /// rosgraph_msgs/Clock, out, every tick.
    Clock,
    /// diagnostic_msgs/DiagnosticArray, out, 1 Hz.
    Diagnostics,
    /// sensor_msgs/JointState commands as topic_based_ros2_control sends them, in.
    JointCommands,
    /// std_msgs/String, the URDF, out, once (transient local).
    RobotDescription,
    /// tf2_msgs/TFMessage, out, every tick (node.publish_tf).
    Tf,
    /// visualization_msgs/MarkerArray, out, at node.visual_rate.
    Markers,
    /// flexcrank_msgs/StrainGauge, out, every tick (rig.strain_gauge.enabled).
    StrainGauge,
    /// flexcrank_msgs/RigFault, out, when a rig fault starts or ends.
    RigFaults,
}

/// Whether the node reads or writes a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// The node subscribes.
    In,
    /// The node publishes.
    Out,
}

/// The history depth of a topic's endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Depth {
    /// `node.qos_depth`.
    Configured,
    /// A depth fixed by the topic's convention.
    Fixed(usize),
}

/// When an outgoing topic is published.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cadence {
    /// At every control tick.
    Tick,
    /// At `node.visual_rate` (simulated time).
    Visual,
    /// Once, at start (transient local: late joiners get it).
    Once,
    /// The node's own reports in wall time (/diagnostics), or an input.
    Events,
}

/// One row of the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopicSpec {
    /// Which topic.
    pub topic: Topic,
    /// The name before resolution (relative names take the namespace).
    pub name: &'static str,
    /// Package of the message type.
    pub package: &'static str,
    /// Name of the message type.
    pub type_name: &'static str,
    /// In or out.
    pub direction: Direction,
    /// Reliable (true) or best effort (false).
    pub reliable: bool,
    /// Transient local (true) or volatile.
    pub transient_local: bool,
    /// History depth.
    pub depth: Depth,
    /// When it is published; `simulate --bag` records every topic but
    /// those of [`Cadence::Events`].
    pub cadence: Cadence,
}

/// The node's topics.
pub const TOPICS: [TopicSpec; 11] = [
    TopicSpec {
        topic: Topic::TorqueCommand,
        name: "torque_command",
        package: "std_msgs",
        type_name: "Float64",
        direction: Direction::In,
        // Best effort matches reliable and best-effort publishers alike
        // (a reliable reader would not match a best-effort writer).
        reliable: false,
        transient_local: false,
        depth: Depth::Configured,
        cadence: Cadence::Events,
    },
    TopicSpec {
        topic: Topic::JointStates,
        name: "joint_states",
        package: "sensor_msgs",
        type_name: "JointState",
        direction: Direction::Out,
        reliable: true,
        transient_local: false,
        depth: Depth::Configured,
        cadence: Cadence::Tick,
    },
    TopicSpec {
        topic: Topic::MechanismState,
        name: "mechanism_state",
        package: "flexcrank_msgs",
        type_name: "MechanismState",
        direction: Direction::Out,
        reliable: true,
        transient_local: false,
        depth: Depth::Configured,
        cadence: Cadence::Tick,
    },
    TopicSpec {
        topic: Topic::Clock,
        name: "/clock",
        package: "rosgraph_msgs",
        type_name: "Clock",
        direction: Direction::Out,
        reliable: true,
        transient_local: false,
        depth: Depth::Configured,
        cadence: Cadence::Tick,
    },
    TopicSpec {
        topic: Topic::Diagnostics,
        name: "/diagnostics",
        package: "diagnostic_msgs",
        type_name: "DiagnosticArray",
        direction: Direction::Out,
        reliable: true,
        transient_local: false,
        depth: Depth::Configured,
        cadence: Cadence::Events,
    },
    TopicSpec {
        topic: Topic::JointCommands,
        name: "joint_commands",
        package: "sensor_msgs",
        type_name: "JointState",
        direction: Direction::In,
        // TopicBasedSystem publishes with rclcpp::QoS(1): reliable,
        // volatile, keep-last 1; only the newest command matters.
        reliable: true,
        transient_local: false,
        depth: Depth::Fixed(1),
        cadence: Cadence::Events,
    },
    TopicSpec {
        topic: Topic::RobotDescription,
        name: "robot_description",
        package: "std_msgs",
        type_name: "String",
        direction: Direction::Out,
        // As robot_state_publisher: reliable, transient local, keep-last 1.
        reliable: true,
        transient_local: true,
        depth: Depth::Fixed(1),
        cadence: Cadence::Once,
    },
    TopicSpec {
        topic: Topic::Tf,
        name: "/tf",
        package: "tf2_msgs",
        type_name: "TFMessage",
        direction: Direction::Out,
        // As tf2_ros's TransformBroadcaster: reliable, volatile, keep-last 100.
        reliable: true,
        transient_local: false,
        depth: Depth::Fixed(100),
        cadence: Cadence::Tick,
    },
    TopicSpec {
        topic: Topic::Markers,
        name: "visualization_marker_array",
        package: "visualization_msgs",
        type_name: "MarkerArray",
        direction: Direction::Out,
        reliable: true,
        transient_local: false,
        depth: Depth::Configured,
        cadence: Cadence::Visual,
    },
    TopicSpec {
        topic: Topic::StrainGauge,
        name: "strain_gauge",
        package: "flexcrank_msgs",
        type_name: "StrainGauge",
        direction: Direction::Out,
        reliable: true,
        transient_local: false,
        depth: Depth::Configured,
        cadence: Cadence::Tick,
    },
    TopicSpec {
        topic: Topic::RigFaults,
        name: "rig_faults",
        package: "flexcrank_msgs",
        type_name: "RigFault",
        direction: Direction::Out,
        // Rare and each one matters: reliable, and kept for a reader that
        // joins late (the faults of the last while).
        reliable: true,
        transient_local: true,
        depth: Depth::Fixed(100),
        cadence: Cadence::Events,
    },
];

impl Topic {
    /// The topic's row.
    pub fn spec(self) -> &'static TopicSpec {
        &TOPICS[self.index()]
    }

    /// Its position in [`TOPICS`] (and its recorder index).
    pub fn index(self) -> usize {
        self as usize
    }
}

/// The ROS profile of an endpoint QoS.
pub fn profile(q: &Qos) -> QosProfile {
    let p = if q.reliable {
        reliable(q.depth)
    } else {
        best_effort(q.depth)
    };
    if q.transient_local {
        p.durability(Durability::TransientLocal)
    } else {
        p
    }
}

/// Reliable, volatile, keep-last `depth`: what the node publishes with (a
/// full history waits up to 10 ms for acknowledgements, then drops).
pub fn reliable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(10)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// Best effort, volatile, keep-last `depth`.
pub fn best_effort(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

impl TopicSpec {
    /// `pkg/msg/Type`.
    pub fn ty(&self) -> String {
        format!("{}/msg/{}", self.package, self.type_name)
    }

    /// The type name for ros2-client.
    pub fn message_type(&self) -> MessageTypeName {
        MessageTypeName::new(self.package, self.type_name)
    }

    /// Whether the node publishes this topic with these settings
    /// (`node.publish_clock`, `node.publish_tf`, `rig.strain_gauge.enabled`).
    pub fn enabled(&self, node: &NodeConfig, rig: &RigConfig) -> bool {
        match self.topic {
            Topic::Clock => node.publish_clock,
            Topic::Tf => node.publish_tf,
            Topic::StrainGauge => rig.strain_gauge.enabled,
            _ => true,
        }
    }

    /// The history depth, given `node.qos_depth`.
    pub fn depth(&self, configured: usize) -> usize {
        match self.depth {
            Depth::Configured => configured,
            Depth::Fixed(d) => d,
        }
    }

    /// The table's QoS of the node's endpoint, given `node.qos_depth`
    /// (before any `qos_overrides`).
    pub fn qos(&self, configured_depth: usize) -> Qos {
        Qos {
            reliable: self.reliable,
            transient_local: self.transient_local,
            depth: self.depth(configured_depth),
        }
    }

    /// The rate at which the node publishes this topic, Hz, where it has
    /// one (the tick rate, or `node.visual_rate`).
    pub fn rate(&self, node: &NodeConfig) -> Option<f64> {
        match self.cadence {
            Cadence::Tick => Some(node.publish_rate),
            Cadence::Visual => Some(node.visual_rate),
            Cadence::Once | Cadence::Events => None,
        }
    }

    /// The DDS QoS of the node's endpoint with QoS `qos`, and for a
    /// reliable writer with a rate, an acknowledgement window of
    /// `node.ack_window` seconds of its samples (RustDDS's reliable
    /// writer stalls once its slowest reader leaves that many
    /// unacknowledged; without a limit it takes 8192).
    ///
    /// For a topic the node reads, the limit is its history depth: the
    /// participant's cache of the topic keeps that many samples after the
    /// node has taken them (without a limit it keeps 64, and 64 samples of
    /// 10 MB from a hostile peer would stay in memory).
    pub fn dds_qos(&self, node: &NodeConfig, qos: &Qos) -> QosPolicies {
        let q = QosPolicies::from(&profile(qos));
        let samples = match (self.direction, self.rate(node)) {
            (Direction::Out, Some(rate)) if qos.reliable => node.ack_window_samples(rate),
            (Direction::In, _) => qos.depth,
            _ => return q,
        };
        let samples = i32::try_from(samples).unwrap_or(i32::MAX);
        let limits = policy::ResourceLimits {
            max_samples: samples,
            max_instances: 1,
            max_samples_per_instance: samples,
        };
        q.modify_by(&QosPolicyBuilder::new().resource_limits(limits).build())
    }

    /// The resolved name for a node's names and remappings.
    pub fn resolve(&self, names: &Names) -> String {
        names.resolve(self.name)
    }

    /// The topic as a bag records it.
    ///
    /// # Panics
    /// If the table names a type without a definition (a test checks every row).
    pub fn bag_topic(&self, resolved_name: &str, qos: &Qos) -> TopicInfo {
        let ty = self.ty();
        TopicInfo {
            name: resolved_name.to_string(),
            definition: schemas::definition(&ty).expect("every table type has a definition"),
            type_hash: schemas::type_hash(&ty),
            qos: *qos,
            ty,
        }
    }
}

/// The log's list of the enabled topics of `dir`: resolved name, type and
/// QoS.
pub fn describe(
    resolved: &std::collections::HashMap<Topic, String>,
    qos: &std::collections::HashMap<Topic, Qos>,
    nc: &NodeConfig,
    rig: &RigConfig,
    dir: Direction,
) -> String {
    TOPICS
        .iter()
        .filter(|s| s.direction == dir && s.enabled(nc, rig))
        .map(|s| {
            format!(
                "{} ({}/{}, {}{})",
                resolved[&s.topic],
                s.package,
                s.type_name,
                if qos[&s.topic].reliable {
                    "reliable"
                } else {
                    "best effort"
                },
                if qos[&s.topic].transient_local {
                    ", transient local"
                } else {
                    ""
                },
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_rows_are_in_index_order_and_have_definitions() {
        for (i, spec) in TOPICS.iter().enumerate() {
            assert_eq!(spec.topic.index(), i, "{spec:?}");
            assert!(schemas::definition(&spec.ty()).is_some(), "{spec:?}");
            assert!(schemas::type_hash(&spec.ty()).is_some(), "{spec:?}");
        }
    }
}
