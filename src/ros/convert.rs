//! The engine's [`State`] as ROS messages: the joints as ros2_control and
//! robot_state_publisher expect them, and everything in MechanismState.

use super::msgs::{Header, JointState, MechanismState, NodeDeflection, Time};
use super::ticker::Status;
use crate::fem::mesh::Link;
use crate::model::{NodeInfo, State, TorqueSource};

/// The joints of the URDF, in joint_states order.
pub const JOINT_NAMES: [&str; 3] = ["crank_joint", "rod_joint", "slider_joint"];

/// sensor_msgs/JointState: crank_joint (φ, φ̇, torque), rod_joint (ψ − φ,
/// ψ̇ − φ̇, 0), slider_joint (x_B, ẋ_B, 0).
pub fn joint_state(st: &State, stamp: Time) -> JointState {
    JointState {
        header: Header {
            stamp,
            frame_id: String::new(),
        },
        name: JOINT_NAMES.iter().map(|n| n.to_string()).collect(),
        position: vec![st.phi, st.psi - st.phi, st.slider_x],
        velocity: vec![st.omega, st.psi_dot - st.omega, st.slider_v],
        effort: vec![st.torque, 0.0, 0.0],
    }
}

/// The message's code for a torque source.
pub fn source_code(s: TorqueSource) -> u8 {
    match s {
        TorqueSource::Law => MechanismState::SOURCE_LAW,
        TorqueSource::Command => MechanismState::SOURCE_COMMAND,
        TorqueSource::LawPlusCommand => MechanismState::SOURCE_LAW_PLUS_COMMAND,
    }
}

/// The name of a link in messages.
pub fn link_name(link: Link) -> &'static str {
    match link {
        Link::Crank => "crank",
        Link::Rod => "rod",
    }
}

/// What the engine's identity contributes to every MechanismState.
#[derive(Debug, Clone)]
pub struct StateContext {
    /// Elastic DOF names.
    pub dof_names: Vec<String>,
    /// The reported nodes.
    pub nodes: Vec<NodeInfo>,
    /// The configured torque source.
    pub source: TorqueSource,
}

/// flexcrank_msgs/MechanismState of a state.
pub fn mechanism_state(
    st: &State,
    status: Status,
    message: &str,
    stamp: Time,
    cx: &StateContext,
) -> MechanismState {
    MechanismState {
        header: Header {
            stamp,
            frame_id: String::new(),
        },
        step: st.step,
        crank_angle: st.phi,
        crank_speed: st.omega,
        crank_acceleration: st.alpha,
        rod_angle: st.psi,
        rod_angular_velocity: st.psi_dot,
        slider_position: st.slider_x,
        slider_velocity: st.slider_v,
        torque: st.torque,
        torque_command: st.torque_command,
        torque_source: source_code(cx.source),
        dof_names: cx.dof_names.clone(),
        dof_values: st.elastic.clone(),
        dof_rates: st.elastic_rate.clone(),
        nodes: st
            .nodes
            .iter()
            .zip(&cx.nodes)
            .map(|(d, n)| NodeDeflection {
                link: link_name(n.link).into(),
                number: n.number as u32,
                s: n.s,
                u: d.u,
                w: d.w,
                theta: d.theta,
                axial: d.axial,
                transverse: d.transverse,
            })
            .collect(),
        mid_defl: st.mid_defl,
        solver_status: match status {
            Status::Running => MechanismState::STATUS_RUNNING,
            Status::Paused => MechanismState::STATUS_PAUSED,
            Status::Tripped => MechanismState::STATUS_TRIPPED,
        },
        status_message: message.to_string(),
    }
}
