//! `qos_overrides`: ROS 2's parameters for the QoS of a node's endpoints
//! (rclcpp's `QosOverridingOptions`), read once at start:
//!
//! ```yaml
//! qos_overrides:
//!   /joint_states:              # the resolved topic name
//!     publisher:                # or subscription, for a topic the node reads
//!       reliability: best_effort
//!       depth: 1
//! ```
//!
//! or `-p qos_overrides./joint_states.publisher.reliability:=best_effort`.
//! The policies are `reliability` (reliable, best_effort), `durability`
//! (volatile, transient_local) and `depth` (keep-last, 1 to 10000). A
//! best-effort state is what a fieldbus gives a drive's cyclic data: no
//! acknowledgement, no repair of a sample that a newer one replaces
//! (docs/ros.md). The node refuses an override that names no topic of its
//! own, or the wrong side of one.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::topics::{Direction, Topic, TopicSpec};
use crate::bag::Qos;
use crate::model::InvalidConfig;

/// The largest keep-last depth an override may ask (`node.qos_depth`'s).
pub const MAX_DEPTH: usize = 10_000;

/// Reliability, as ROS 2 spells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    /// Acknowledged, repaired.
    Reliable,
    /// Sent once.
    BestEffort,
}

/// Durability, as ROS 2 spells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Durability {
    /// A late joiner gets nothing sent before it.
    Volatile,
    /// A late joiner gets the last `depth` samples.
    TransientLocal,
}

/// The policies one endpoint overrides.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Policies {
    /// `reliability`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reliability: Option<Reliability>,
    /// `durability`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub durability: Option<Durability>,
    /// `depth`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<usize>,
}

/// One topic's overrides.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicOverrides {
    /// For the node's writer of the topic.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub publisher: Option<Policies>,
    /// For the node's reader of the topic.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subscription: Option<Policies>,
}

/// `qos_overrides`, by resolved topic name.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct QosOverrides(pub BTreeMap<String, TopicOverrides>);

impl QosOverrides {
    /// Checks the values alone (the names need the node's namespace:
    /// [`Self::check_names`]).
    ///
    /// # Errors
    /// The first depth outside 1 to [`MAX_DEPTH`].
    pub fn check_values(&self) -> Result<(), InvalidConfig> {
        for (topic, o) in &self.0 {
            for (side, p) in [("publisher", o.publisher), ("subscription", o.subscription)] {
                if let Some(d) = p.and_then(|p| p.depth) {
                    if !(1..=MAX_DEPTH).contains(&d) {
                        return Err(InvalidConfig::new(
                            &format!("qos_overrides.{topic}.{side}.depth"),
                            d,
                            &format!("must be an integer from 1 to {MAX_DEPTH}"),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Checks that every override names a topic among `topics` (each
    /// table row with its resolved name) on the side the node has.
    ///
    /// # Errors
    /// The first override naming no topic of the node, or a publisher's
    /// policies for a topic the node reads (or the reverse).
    pub fn check_names<'a>(
        &self,
        topics: impl Iterator<Item = (&'static TopicSpec, &'a str)> + Clone,
    ) -> Result<(), InvalidConfig> {
        for (name, o) in &self.0 {
            let Some((spec, _)) = topics.clone().find(|(_, r)| *r == name) else {
                let known: Vec<&str> = topics.clone().map(|(_, r)| r).collect();
                return Err(InvalidConfig::new(
                    &format!("qos_overrides.{name}"),
                    serde_json::to_string(o).unwrap_or_default(),
                    &format!(
                        "must name one of the node's topics by its resolved name: {}",
                        known.join(", ")
                    ),
                ));
            };
            let (wrong, right) = match spec.direction {
                Direction::Out => (o.subscription.map(|_| "subscription"), "publisher"),
                Direction::In => (o.publisher.map(|_| "publisher"), "subscription"),
            };
            if let Some(w) = wrong {
                return Err(InvalidConfig::new(
                    &format!("qos_overrides.{name}.{w}"),
                    serde_json::to_string(o).unwrap_or_default(),
                    &format!("the node has a {right} on {name}, not a {w}"),
                ));
            }
        }
        Ok(())
    }

    /// The QoS of the node's endpoint on `spec`'s topic, resolved as
    /// `resolved`: the table's, with `node.qos_depth` where the table
    /// leaves the depth to it, then this topic's overrides.
    pub fn endpoint(&self, spec: &TopicSpec, resolved: &str, configured_depth: usize) -> Qos {
        let mut q = spec.qos(configured_depth);
        let side = self.0.get(resolved).and_then(|o| match spec.direction {
            Direction::Out => o.publisher,
            Direction::In => o.subscription,
        });
        if let Some(p) = side {
            if let Some(r) = p.reliability {
                q.reliable = r == Reliability::Reliable;
            }
            if let Some(d) = p.durability {
                q.transient_local = d == Durability::TransientLocal;
            }
            if let Some(d) = p.depth {
                q.depth = d;
            }
        }
        q
    }

    /// Whether no topic is overridden.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The endpoint QoS of every row of the table for resolved names
    /// `resolved`.
    pub fn table(
        &self,
        resolved: &std::collections::HashMap<Topic, String>,
        configured_depth: usize,
    ) -> std::collections::HashMap<Topic, Qos> {
        super::topics::TOPICS
            .iter()
            .map(|s| {
                (
                    s.topic,
                    self.endpoint(s, &resolved[&s.topic], configured_depth),
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::topics::TOPICS;

    fn parse(yaml: &str) -> QosOverrides {
        serde_yaml_ng::from_str(yaml).unwrap()
    }

    fn rows() -> Vec<(&'static TopicSpec, String)> {
        TOPICS
            .iter()
            .map(|s| (s, format!("/{}", s.name.trim_start_matches('/'))))
            .collect()
    }

    #[test]
    fn an_override_changes_only_what_it_names() {
        let o = parse("/joint_states: {publisher: {reliability: best_effort, depth: 1}}");
        let js = Topic::JointStates.spec();
        assert_eq!(
            o.endpoint(js, "/joint_states", 10),
            Qos {
                reliable: false,
                transient_local: false,
                depth: 1
            }
        );
        // Another namespace's topic of the same name, and another topic:
        // the table's QoS.
        assert_eq!(
            o.endpoint(js, "/rig0/joint_states", 10),
            Qos {
                reliable: true,
                transient_local: false,
                depth: 10
            }
        );
        let ms = Topic::MechanismState.spec();
        assert!(o.endpoint(ms, "/mechanism_state", 10).reliable);
        let o = parse("/joint_commands: {subscription: {reliability: best_effort, durability: transient_local}}");
        let jc = Topic::JointCommands.spec();
        let q = o.endpoint(jc, "/joint_commands", 10);
        assert!(!q.reliable && q.transient_local);
        assert_eq!(q.depth, 1, "the table's fixed depth stays");
    }

    #[test]
    fn the_names_and_sides_are_checked() {
        let r = rows();
        let it = || r.iter().map(|(s, n)| (*s, n.as_str()));
        assert!(parse("/joint_states: {publisher: {depth: 3}}")
            .check_names(it())
            .is_ok());
        let e = parse("/joint_state: {publisher: {depth: 3}}")
            .check_names(it())
            .unwrap_err();
        assert_eq!(e.key, "qos_overrides./joint_state");
        assert!(e.rule.contains("/joint_states"), "{e}");
        let e = parse("/joint_states: {subscription: {depth: 3}}")
            .check_names(it())
            .unwrap_err();
        assert_eq!(e.key, "qos_overrides./joint_states.subscription");
        let e = parse("/torque_command: {publisher: {depth: 3}}")
            .check_names(it())
            .unwrap_err();
        assert_eq!(e.key, "qos_overrides./torque_command.publisher");
    }

    #[test]
    fn bad_values_are_named() {
        let e = parse("/joint_states: {publisher: {depth: 0}}")
            .check_values()
            .unwrap_err();
        assert_eq!(e.key, "qos_overrides./joint_states.publisher.depth");
        assert!(parse("/joint_states: {publisher: {depth: 10001}}")
            .check_values()
            .is_err());
        for bad in [
            "/joint_states: {publisher: {reliability: sometimes}}",
            "/joint_states: {publisher: {history: keep_all}}",
            "/joint_states: {publisher: {depth: -1}}",
            "/joint_states: {client: {depth: 1}}",
        ] {
            assert!(
                serde_yaml_ng::from_str::<QosOverrides>(bad).is_err(),
                "{bad}"
            );
        }
    }
}
