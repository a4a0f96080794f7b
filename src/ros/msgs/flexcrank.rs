//! flexcrank_msgs, the interface package in msg/.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::Header;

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
    /// 1 − outer-fibre strain / yield strain of the link nearest its
    /// yield: 1 at rest, 0 at yield (`model::strength`).
    pub yield_margin: f64,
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
    /// solver_status: tripped (at an edge of the model or the rig, or a
    /// solver error), waiting for ~/reset.
    pub const STATUS_TRIPPED: u8 = 2;
}

/// flexcrank_msgs/msg/StrainGauge.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StrainGauge {
    /// Stamp: simulation time of the sample.
    pub header: Header,
    /// ADC count.
    pub raw: i32,
    /// V at the ADC input.
    pub voltage: f64,
    /// Calibrated strain.
    pub strain: f64,
}
impl Message for StrainGauge {}

/// flexcrank_msgs/msg/RigFault.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RigFault {
    /// Simulation time of the tick's start.
    pub stamp: super::Time,
    /// The solver step the tick starts at.
    pub step: u64,
    /// encoder, strain_gauge or actuator.
    pub channel: String,
    /// The fault.
    pub kind: String,
    /// Its value.
    pub value: f64,
    /// s; 0: until cleared.
    pub duration: f64,
    /// Started (true) or ended.
    pub active: bool,
    /// Ended by ~/clear_faults.
    pub cleared: bool,
    /// ORIGIN_*.
    pub origin: u8,
}
impl Message for RigFault {}

impl RigFault {
    /// origin: the config's rig.faults.
    pub const ORIGIN_SCHEDULE: u8 = 0;
    /// origin: ~/inject_fault.
    pub const ORIGIN_SERVICE: u8 = 1;
}

/// flexcrank_msgs/srv/InjectFault request.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct InjectFaultRequest {
    /// encoder, strain_gauge or actuator.
    pub channel: String,
    /// The fault.
    pub kind: String,
    /// Its value.
    pub value: f64,
    /// s; 0: until cleared.
    pub duration: f64,
}
impl Message for InjectFaultRequest {}

/// flexcrank_msgs/srv/InjectFault response.
pub type InjectFaultResponse = super::TriggerResponse;

/// flexcrank_msgs/srv/ClearFaults request.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ClearFaultsRequest {
    /// The channel; empty: every channel.
    pub channel: String,
}
impl Message for ClearFaultsRequest {}

/// flexcrank_msgs/srv/ClearFaults response.
pub type ClearFaultsResponse = super::TriggerResponse;
