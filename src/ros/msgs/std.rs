//! ROS 2 Jazzy's builtin_interfaces, std_msgs, sensor_msgs (JointState),
//! rosgraph_msgs, diagnostic_msgs and std_srvs types the node speaks (ros2-client provides
//! none of them).

use ros2_client::Message;
use serde::{Deserialize, Serialize};

/// builtin_interfaces/msg/Time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second, 0..1e9.
    pub nanosec: u32,
}

impl Time {
    /// From seconds (simulation time is never negative; saturates at the i32 range).
    pub fn from_seconds(t: f64) -> Self {
        let total = (t.max(0.0) * 1e9).round() as i128;
        let sec = (total / 1_000_000_000).min(i32::MAX as i128) as i32;
        let nanosec = (total % 1_000_000_000) as u32;
        Time { sec, nanosec }
    }

    /// As seconds.
    pub fn seconds(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// As nanoseconds.
    pub fn nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }
}

/// builtin_interfaces/msg/Duration: a signed span of ROS time, laid out
/// like Time (`-1.7 s` is `{sec: -2, nanosec: 300_000_000}`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Duration {
    /// Seconds (may be negative).
    pub sec: i32,
    /// Nanoseconds to add to `sec`, 0..1e9.
    pub nanosec: u32,
}

impl Duration {
    /// From seconds (saturates at the i32 range of `sec`).
    pub fn from_seconds(t: f64) -> Self {
        let total = (t * 1e9).round() as i128;
        let sec = total
            .div_euclid(1_000_000_000)
            .clamp(i32::MIN as i128, i32::MAX as i128) as i32;
        let nanosec = total.rem_euclid(1_000_000_000) as u32;
        Duration { sec, nanosec }
    }

    /// As seconds.
    pub fn seconds(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// std_msgs/msg/Header.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Stamp (simulation time).
    pub stamp: Time,
    /// Frame of the data.
    pub frame_id: String,
}

/// std_msgs/msg/Float64.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Float64 {
    /// The value.
    pub data: f64,
}
impl Message for Float64 {}

/// std_msgs/msg/String (deprecated upstream but still what
/// /robot_description carries). Named `StringMsg` so that it does not
/// shadow `std::string::String`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}
impl Message for StringMsg {}

/// std_msgs/msg/ColorRGBA.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// Red, 0..1.
    pub r: f32,
    /// Green, 0..1.
    pub g: f32,
    /// Blue, 0..1.
    pub b: f32,
    /// Alpha (opacity), 0..1.
    pub a: f32,
}

/// sensor_msgs/msg/JointState.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names.
    #[serde(deserialize_with = "super::strict::joint_names")]
    pub name: Vec<String>,
    /// Positions (rad or m).
    #[serde(deserialize_with = "super::strict::joint_positions")]
    pub position: Vec<f64>,
    /// Velocities (rad/s or m/s).
    #[serde(deserialize_with = "super::strict::joint_velocities")]
    pub velocity: Vec<f64>,
    /// Efforts (N·m or N).
    #[serde(deserialize_with = "super::strict::joint_efforts")]
    pub effort: Vec<f64>,
}
impl Message for JointState {}

/// rosgraph_msgs/msg/Clock.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Clock {
    /// The simulation time.
    pub clock: Time,
}
impl Message for Clock {}

/// diagnostic_msgs/msg/KeyValue.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct KeyValue {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// diagnostic_msgs/msg/DiagnosticStatus.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// OK = 0, WARN = 1, ERROR = 2, STALE = 3.
    pub level: u8,
    /// What is reported on.
    pub name: String,
    /// Summary.
    pub message: String,
    /// Hardware identifier.
    pub hardware_id: String,
    /// Values.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// Level OK.
    pub const OK: u8 = 0;
    /// Level WARN.
    pub const WARN: u8 = 1;
    /// Level ERROR.
    pub const ERROR: u8 = 2;
}

/// diagnostic_msgs/msg/DiagnosticArray.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Stamp.
    pub header: Header,
    /// Statuses.
    pub status: Vec<DiagnosticStatus>,
}
impl Message for DiagnosticArray {}

/// std_srvs/srv/Trigger request (an empty message: ROS gives it one byte).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TriggerRequest {
    /// Placeholder member every empty ROS message carries.
    pub structure_needs_at_least_one_member: u8,
}
impl Message for TriggerRequest {}

/// std_srvs/srv/Trigger response.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TriggerResponse {
    /// Whether it worked.
    pub success: bool,
    /// What happened.
    pub message: String,
}
impl Message for TriggerResponse {}

/// std_srvs/srv/SetBool request.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SetBoolRequest {
    /// The value.
    pub data: bool,
}
impl Message for SetBoolRequest {}

/// std_srvs/srv/SetBool response: same fields as Trigger's.
pub type SetBoolResponse = TriggerResponse;
