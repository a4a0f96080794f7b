//! Wire types: Rust mirrors of the ROS 2 messages the node speaks, field
//! for field in the order of their `.msg` definitions (CDR serialises
//! fields in declaration order, so the order is the layout).
//!
//! std_msgs, sensor_msgs, rosgraph_msgs, diagnostic_msgs and std_srvs are
//! not provided by ros2-client and are defined here; flexcrank_msgs is
//! ours (msg/). `tests/msg_layout.rs` checks these structs against the
//! `.msg` files.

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

/// sensor_msgs/msg/JointState.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (rad or m).
    pub position: Vec<f64>,
    /// Velocities (rad/s or m/s).
    pub velocity: Vec<f64>,
    /// Efforts (N·m or N).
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

/// flexcrank_msgs/msg/NodeDeflection.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NodeDeflection {
    /// "crank" or "rod".
    pub link: String,
    /// Chain node number (O = 1).
    pub number: u32,
    /// Arc length from the link's first node, m.
    pub s: f64,
    /// Global x deflection, m.
    pub u: f64,
    /// Global y deflection, m.
    pub w: f64,
    /// Rotation, rad.
    pub theta: f64,
    /// Along the link, m.
    pub axial: f64,
    /// Across the link, m.
    pub transverse: f64,
}

/// flexcrank_msgs/msg/MechanismState.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MechanismState {
    /// Stamp: simulation time.
    pub header: Header,
    /// Solver steps since start or reset.
    pub step: u64,
    /// φ, rad (not wrapped).
    pub crank_angle: f64,
    /// φ̇, rad/s.
    pub crank_speed: f64,
    /// φ̈, rad/s².
    pub crank_acceleration: f64,
    /// ψ, rad.
    pub rod_angle: f64,
    /// ψ̇, rad/s.
    pub rod_angular_velocity: f64,
    /// x_B, m.
    pub slider_position: f64,
    /// ẋ_B, m/s.
    pub slider_velocity: f64,
    /// Applied torque, N·m.
    pub torque: f64,
    /// Its command part, N·m.
    pub torque_command: f64,
    /// SOURCE_LAW, SOURCE_COMMAND or SOURCE_LAW_PLUS_COMMAND.
    pub torque_source: u8,
    /// Elastic DOF names (eq. 12 order).
    pub dof_names: Vec<String>,
    /// Elastic DOF values, m or rad.
    pub dof_values: Vec<f64>,
    /// Their rates.
    pub dof_rates: Vec<f64>,
    /// Per node and link.
    pub nodes: Vec<NodeDeflection>,
    /// Rod midspan deflection relative to the chord, m.
    pub mid_defl: f64,
    /// STATUS_RUNNING, STATUS_PAUSED, STATUS_TRIPPED.
    pub solver_status: u8,
    /// Why, when tripped.
    pub status_message: String,
}
impl Message for MechanismState {}

impl MechanismState {
    /// torque_source: the law of eq. 13 alone.
    pub const SOURCE_LAW: u8 = 0;
    /// torque_source: commands alone.
    pub const SOURCE_COMMAND: u8 = 1;
    /// torque_source: law plus commands.
    pub const SOURCE_LAW_PLUS_COMMAND: u8 = 2;
    /// solver_status: advancing.
    pub const STATUS_RUNNING: u8 = 0;
    /// solver_status: paused by ~/pause.
    pub const STATUS_PAUSED: u8 = 1;
    /// solver_status: tripped (overspeed or solver error), waiting for ~/reset.
    pub const STATUS_TRIPPED: u8 = 2;
}
