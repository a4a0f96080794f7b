//! For programs that talk to the node from ros2-client in Rust (the
//! benchmarks, the soak): a plain node, and topics on it with the QoS the
//! node publishes with.

use ros2_client::dds::rustdds::Topic;
use ros2_client::{Context, MessageTypeName, Name, NodeName, NodeOptions, QosProfile};

use super::msgs::DiagnosticArray;
use super::node::NodeError;
use super::topics::reliable;

/// A node `/name` on `context`, without rosout.
///
/// # Errors
/// A name ROS does not allow, or a node DDS could not create.
pub fn node(context: &Context, name: &str) -> Result<ros2_client::Node, NodeError> {
    let node_name = NodeName::new("/", name).map_err(|source| NodeError::Name {
        name: format!("/{name}"),
        source,
    })?;
    context
        .new_node(node_name, NodeOptions::new().enable_rosout(false))
        .map_err(|e| NodeError::Create {
            what: format!("node /{name}"),
            source: Box::new(e),
        })
}

/// The topic `name` of `package/msg/ty` with `qos`.
///
/// # Errors
/// A name ROS does not allow, or a topic DDS could not create.
pub fn topic_with(
    node: &ros2_client::Node,
    name: &str,
    package: &str,
    ty: &str,
    qos: &QosProfile,
) -> Result<Topic, NodeError> {
    let parsed = Name::parse(name).map_err(|source| NodeError::Name {
        name: name.to_string(),
        source,
    })?;
    node.create_topic(&parsed, MessageTypeName::new(package, ty), qos)
        .map_err(|e| NodeError::Create {
            what: format!("topic {name}"),
            source: Box::new(e),
        })
}

/// [`topic_with`] reliable, keep-last 10 (the node's own publishers').
///
/// # Errors
/// As [`topic_with`].
pub fn topic(
    node: &ros2_client::Node,
    name: &str,
    package: &str,
    ty: &str,
) -> Result<Topic, NodeError> {
    topic_with(node, name, package, ty, &reliable(10))
}

/// A number the node's /diagnostics report gives under `key` (NaN when
/// it gives none).
pub fn diag_number(d: &DiagnosticArray, key: &str) -> f64 {
    d.status
        .first()
        .and_then(|s| s.values.iter().find(|kv| kv.key == key))
        .and_then(|kv| kv.value.parse().ok())
        .unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::super::msgs::{DiagnosticStatus, KeyValue};
    use super::*;

    #[test]
    fn a_diagnostics_number_is_read_or_nan() {
        let d = DiagnosticArray {
            status: vec![DiagnosticStatus {
                values: vec![
                    KeyValue {
                        key: "overruns".into(),
                        value: "12".into(),
                    },
                    KeyValue {
                        key: "watchdog".into(),
                        value: "ok".into(),
                    },
                ],
                ..Default::default()
            }],
            ..Default::default()
        };
        assert_eq!(diag_number(&d, "overruns"), 12.0);
        assert!(diag_number(&d, "watchdog").is_nan());
        assert!(diag_number(&d, "absent").is_nan());
        assert!(diag_number(&DiagnosticArray::default(), "overruns").is_nan());
    }
}
