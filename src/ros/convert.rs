//! The engine's [`State`] as ROS messages: the joints as ros2_control and
//! robot_state_publisher expect them, and everything in MechanismState.

use super::msgs::{
    Header, JointState, MechanismState, NodeDeflection, RigFault, StrainGauge, Time,
};
use super::ticker::Status;
use crate::fem::mesh::Link;
use crate::model::{NodeInfo, State, TorqueSource};
use crate::rig::{EncoderReading, FaultEvent, GaugeReading, Origin};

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

/// joint_states as the rig's encoder reads it: the crank joint's position
/// and velocity are the encoder's (the passive joints carry no sensor on
/// a rig; they stay the model's).
pub fn measured_joint_state(st: &State, encoder: &EncoderReading, stamp: Time) -> JointState {
    let mut js = joint_state(st, stamp);
    js.position[0] = encoder.position;
    js.velocity[0] = encoder.velocity;
    js
}

/// The strain gauge's reading as its message.
pub fn strain_gauge(g: &GaugeReading, stamp: Time) -> StrainGauge {
    StrainGauge {
        header: Header {
            stamp,
            frame_id: String::new(),
        },
        raw: g.raw,
        voltage: g.voltage,
        strain: g.strain,
    }
}

/// A rig fault's start or end as its message.
pub fn rig_fault(e: &FaultEvent) -> RigFault {
    let f = &e.fault;
    RigFault {
        stamp: Time::from_seconds(e.time),
        step: e.step,
        channel: f.channel.as_str().into(),
        kind: f.kind.as_str().into(),
        value: f.value,
        duration: if f.duration.is_finite() && f.duration > 0.0 {
            f.duration
        } else {
            0.0
        },
        active: e.started,
        cleared: e.cleared,
        origin: match e.origin {
            Origin::Schedule => RigFault::ORIGIN_SCHEDULE,
            Origin::Injected => RigFault::ORIGIN_SERVICE,
        },
    }
}

/// Why a joint_commands message was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JointCommandError {
    /// `name` does not list crank_joint (or lists it twice).
    #[error("`name` must list crank_joint once (got {0:?})")]
    NoCrank(Vec<String>),
    /// An array does not fit `name`.
    #[error("`{array}` has {len} entries for {names} names (effort must have one per name, or exactly one: crank_joint's, as TopicBasedSystem sends it)")]
    Lengths {
        /// Which array.
        array: &'static str,
        /// Its length.
        len: usize,
        /// How many names.
        names: usize,
    },
    /// A value is NaN or infinite.
    #[error("`{array}[{index}]` is {value}")]
    NotFinite {
        /// Which array.
        array: &'static str,
        /// Where.
        index: usize,
        /// The value.
        value: f64,
    },
}

/// The torque command in a joint_commands message, in N·m.
///
/// topic_based_ros2_control's TopicBasedSystem lists every joint in
/// `name` but fills `effort` only for the joints with an effort command
/// interface, in joint order; in our URDF that is crank_joint alone, so
/// its `effort` has one entry. A message with one effort per name (as
/// other JointState publishers send) is read by position. Anything else
/// is refused: no crank_joint, arrays longer than `name` (or an effort
/// array that is neither), a NaN or infinity anywhere.
///
/// # Errors
/// [`JointCommandError`] saying what is wrong.
pub fn crank_effort(m: &JointState) -> Result<f64, JointCommandError> {
    let n = m.name.len();
    let mut crank = m
        .name
        .iter()
        .enumerate()
        .filter(|(_, j)| *j == JOINT_NAMES[0]);
    let (Some((i, _)), None) = (crank.next(), crank.next()) else {
        return Err(JointCommandError::NoCrank(m.name.clone()));
    };
    for (array, v) in [
        ("position", &m.position),
        ("velocity", &m.velocity),
        ("effort", &m.effort),
    ] {
        if v.len() > n {
            return Err(JointCommandError::Lengths {
                array,
                len: v.len(),
                names: n,
            });
        }
        if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(JointCommandError::NotFinite {
                array,
                index,
                value,
            });
        }
    }
    match m.effort.len() {
        len if len == n => Ok(m.effort[i]),
        1 => Ok(m.effort[0]),
        len => Err(JointCommandError::Lengths {
            array: "effort",
            len,
            names: n,
        }),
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

impl StateContext {
    /// The context of `sim`'s states under the torque source `source`.
    pub fn of(sim: &crate::sim::Simulator, source: TorqueSource) -> Self {
        StateContext {
            dof_names: sim.dof_names().to_vec(),
            nodes: sim.node_info().to_vec(),
            source,
        }
    }
}

/// flexcrank_msgs/MechanismState of a state, with the yield margin its
/// tick's strength check found (`model::strength`).
pub fn mechanism_state(
    st: &State,
    status: Status,
    message: &str,
    yield_margin: f64,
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
        yield_margin,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(names: &[&str], position: Vec<f64>, effort: Vec<f64>) -> JointState {
        JointState {
            name: names.iter().map(|n| n.to_string()).collect(),
            position,
            effort,
            ..JointState::default()
        }
    }

    /// What TopicBasedSystem sends for our URDF (all names, one effort),
    /// what a full-width publisher sends, and each refusal.
    #[test]
    fn joint_commands_read_the_crank_effort_or_say_why_not() {
        let all = JOINT_NAMES;
        assert_eq!(crank_effort(&cmd(&all, vec![], vec![0.25])), Ok(0.25));
        assert_eq!(
            crank_effort(&cmd(&["rod_joint", "crank_joint"], vec![], vec![1.0, -0.5])),
            Ok(-0.5)
        );
        assert_eq!(
            crank_effort(&cmd(&["crank_joint"], vec![], vec![2.0])),
            Ok(2.0)
        );
        assert!(matches!(
            crank_effort(&cmd(&["rod_joint"], vec![], vec![1.0])),
            Err(JointCommandError::NoCrank(_))
        ));
        assert!(matches!(
            crank_effort(&cmd(&["crank_joint", "crank_joint"], vec![], vec![1.0])),
            Err(JointCommandError::NoCrank(_))
        ));
        assert!(matches!(
            crank_effort(&cmd(&all, vec![], vec![])),
            Err(JointCommandError::Lengths {
                array: "effort",
                len: 0,
                ..
            })
        ));
        assert!(matches!(
            crank_effort(&cmd(&all, vec![], vec![1.0, 2.0])),
            Err(JointCommandError::Lengths {
                array: "effort",
                len: 2,
                ..
            })
        ));
        assert!(matches!(
            crank_effort(&cmd(&["crank_joint"], vec![0.0, 1.0], vec![1.0])),
            Err(JointCommandError::Lengths {
                array: "position",
                ..
            })
        ));
        assert!(matches!(
            crank_effort(&cmd(&all, vec![], vec![f64::NAN])),
            Err(JointCommandError::NotFinite {
                array: "effort",
                ..
            })
        ));
        assert!(matches!(
            crank_effort(&cmd(&all, vec![f64::INFINITY], vec![1.0])),
            Err(JointCommandError::NotFinite {
                array: "position",
                ..
            })
        ));
        let e = crank_effort(&cmd(&all, vec![], vec![1.0, 2.0])).unwrap_err();
        assert!(e.to_string().contains("effort"), "{e}");
    }
}
