//! What rosbag2 (version 9, Jazzy) reads besides the messages:
//! `metadata.yaml`, and the `offered_qos_profiles` YAML list stored both
//! in it and in each MCAP channel's metadata. Written from serde structs.

use serde::{Deserialize, Serialize};

use super::{Qos, TopicInfo};

/// rmw's "infinite" duration (`RMW_DURATION_INFINITE`), as rosbag2 writes it.
const INFINITE: RosDuration = RosDuration {
    sec: 9_223_372_036,
    nsec: 854_775_807,
};

/// A duration as rosbag2's QoS YAML has it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RosDuration {
    /// Seconds.
    pub sec: i64,
    /// Nanoseconds.
    pub nsec: i64,
}

/// One QoS profile in rosbag2's YAML layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QosProfile {
    /// `keep_last`.
    pub history: String,
    /// History depth.
    pub depth: usize,
    /// `reliable` or `best_effort`.
    pub reliability: String,
    /// `volatile` or `transient_local`.
    pub durability: String,
    /// Deadline (infinite).
    pub deadline: RosDuration,
    /// Lifespan (infinite).
    pub lifespan: RosDuration,
    /// `automatic`.
    pub liveliness: String,
    /// Lease duration (infinite).
    pub liveliness_lease_duration: RosDuration,
    /// false.
    pub avoid_ros_namespace_conventions: bool,
}

impl QosProfile {
    /// The profile of a recorded topic.
    pub fn of(q: &Qos) -> Self {
        QosProfile {
            history: "keep_last".into(),
            depth: q.depth,
            reliability: if q.reliable {
                "reliable"
            } else {
                "best_effort"
            }
            .into(),
            durability: if q.transient_local {
                "transient_local"
            } else {
                "volatile"
            }
            .into(),
            deadline: INFINITE,
            lifespan: INFINITE,
            liveliness: "automatic".into(),
            liveliness_lease_duration: INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }

    /// Back to the recorded QoS (unknown values read as reliable, volatile).
    pub fn qos(&self) -> Qos {
        Qos {
            reliable: self.reliability != "best_effort",
            transient_local: self.durability == "transient_local",
            depth: self.depth,
        }
    }
}

/// The channel metadata value `offered_qos_profiles`: a YAML list.
///
/// # Errors
/// Only if YAML serialisation fails (not for these structs).
pub fn qos_yaml(q: &Qos) -> Result<String, serde_yaml_ng::Error> {
    serde_yaml_ng::to_string(&vec![QosProfile::of(q)])
}

/// Parses a channel's `offered_qos_profiles`, if it holds a profile.
pub fn parse_qos(text: &str) -> Option<Qos> {
    let profiles: Vec<QosProfile> = serde_yaml_ng::from_str(text).ok()?;
    profiles.first().map(QosProfile::qos)
}

#[derive(Serialize)]
struct Nanoseconds {
    nanoseconds: u64,
}

#[derive(Serialize)]
struct SinceEpoch {
    nanoseconds_since_epoch: u64,
}

#[derive(Serialize)]
struct TopicMetadata<'a> {
    name: &'a str,
    #[serde(rename = "type")]
    ty: &'a str,
    serialization_format: &'static str,
    offered_qos_profiles: Vec<QosProfile>,
    type_description_hash: &'a str,
}

#[derive(Serialize)]
struct TopicCount<'a> {
    topic_metadata: TopicMetadata<'a>,
    message_count: u64,
}

#[derive(Serialize)]
struct FileInfo<'a> {
    path: &'a str,
    starting_time: SinceEpoch,
    duration: Nanoseconds,
    message_count: u64,
}

#[derive(Serialize)]
struct CustomData<'a> {
    flexcrank_config: &'a str,
}

#[derive(Serialize)]
struct Information<'a> {
    version: u32,
    storage_identifier: &'static str,
    duration: Nanoseconds,
    starting_time: SinceEpoch,
    message_count: u64,
    topics_with_message_count: Vec<TopicCount<'a>>,
    compression_format: &'static str,
    compression_mode: &'static str,
    relative_file_paths: Vec<&'a str>,
    files: Vec<FileInfo<'a>>,
    custom_data: CustomData<'a>,
    ros_distro: &'static str,
}

#[derive(Serialize)]
struct MetadataFile<'a> {
    rosbag2_bagfile_information: Information<'a>,
}

/// What metadata.yaml states about one bag file.
#[derive(Debug, Clone)]
pub struct Summary {
    /// The MCAP file's name, relative to the bag directory.
    pub file_name: String,
    /// First log time, ns.
    pub start_ns: u64,
    /// Last log time, ns.
    pub end_ns: u64,
    /// Topics and their message counts.
    pub topics: Vec<(TopicInfo, u64)>,
    /// The config that produced the bag.
    pub config_yaml: String,
}

/// metadata.yaml for a bag (rosbag2 version 9; chunk compression lives
/// inside the MCAP file, so rosbag2's own file compression is off).
///
/// # Errors
/// Only if YAML serialisation fails.
pub fn metadata_yaml(s: &Summary) -> Result<String, serde_yaml_ng::Error> {
    let total: u64 = s.topics.iter().map(|t| t.1).sum();
    let duration = s.end_ns.saturating_sub(s.start_ns);
    let file = MetadataFile {
        rosbag2_bagfile_information: Information {
            version: 9,
            storage_identifier: "mcap",
            duration: Nanoseconds {
                nanoseconds: duration,
            },
            starting_time: SinceEpoch {
                nanoseconds_since_epoch: s.start_ns,
            },
            message_count: total,
            topics_with_message_count: s
                .topics
                .iter()
                .map(|(t, n)| TopicCount {
                    topic_metadata: TopicMetadata {
                        name: &t.name,
                        ty: &t.ty,
                        serialization_format: "cdr",
                        offered_qos_profiles: vec![QosProfile::of(&t.qos)],
                        type_description_hash: t.type_hash.as_deref().unwrap_or(""),
                    },
                    message_count: *n,
                })
                .collect(),
            compression_format: "",
            compression_mode: "",
            relative_file_paths: vec![&s.file_name],
            files: vec![FileInfo {
                path: &s.file_name,
                starting_time: SinceEpoch {
                    nanoseconds_since_epoch: s.start_ns,
                },
                duration: Nanoseconds {
                    nanoseconds: duration,
                },
                message_count: total,
            }],
            custom_data: CustomData {
                flexcrank_config: &s.config_yaml,
            },
            ros_distro: "jazzy",
        },
    };
    serde_yaml_ng::to_string(&file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qos_profiles_round_trip() {
        for q in [
            Qos {
                reliable: true,
                transient_local: false,
                depth: 10,
            },
            Qos {
                reliable: false,
                transient_local: true,
                depth: 1,
            },
        ] {
            assert_eq!(parse_qos(&qos_yaml(&q).unwrap()), Some(q));
        }
        assert_eq!(parse_qos("not: [a list"), None);
    }
}
