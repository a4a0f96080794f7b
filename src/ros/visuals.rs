//! What RViz shows: /robot_description, /tf and the deformed-shape
//! markers, built from the engine's state through [`crate::scene`].
//!
//! - /tf carries the URDF's three moving transforms (base_link →
//!   crank_link, crank_link → rod_link, base_link → slider_link), so that
//!   it equals what robot_state_publisher computes from joint_states and
//!   the URDF.
//! - The markers (ns `crank`, `rod`: LINE_STRIPs in their link frames,
//!   `frame_locked`) follow the links' deformed shapes, elastic part
//!   magnified by `node.deflection_scale`, coloured by the outer-fibre
//!   bending strain |ε| on a scale from 0 to the largest |ε| seen since the
//!   start (or the last reset); ns `rod_chord` is the chord A–B the rod
//!   is drawn against, ns `label` a text that states the magnification
//!   and the colour scale. They go out at `node.visual_rate` in simulated
//!   time: picture k at the first tick with t ≥ k / visual_rate.

use super::args::Names;
use super::msgs::{
    ColorRGBA, Header, Marker, MarkerArray, Point, Pose, Quaternion, StringMsg, TFMessage, Time,
    Transform, TransformStamped, Vector3,
};
use super::params::Params;
use super::topics::Topic;
use super::urdf::{urdf, ControlTopics};
use crate::model::{NodeInfo, State};
use crate::scene::{
    colour, Joints, Pictures, Planar, Strip, BASE_FRAME as BASE, CRANK_FRAME as CRANK,
    ROD_FRAME as ROD, SLIDER_FRAME as SLIDER,
};

/// The state of the pictures of a run.
#[derive(Debug, Clone)]
pub struct Visuals {
    pictures: Pictures,
}

fn header(frame: &str, stamp: Time) -> Header {
    Header {
        stamp,
        frame_id: frame.into(),
    }
}

fn transform(parent: &str, child: &str, p: &Planar, stamp: Time) -> TransformStamped {
    TransformStamped {
        header: header(parent, stamp),
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 {
                x: p.x,
                y: p.y,
                z: 0.0,
            },
            rotation: Quaternion::from_yaw(p.yaw),
        },
    }
}

fn rgba(c: [f32; 3]) -> ColorRGBA {
    ColorRGBA {
        r: c[0],
        g: c[1],
        b: c[2],
        a: 1.0,
    }
}

impl Visuals {
    /// The pictures of a run of `params` on a mesh with these nodes.
    pub fn new(params: &Params, nodes: &[NodeInfo]) -> Self {
        Visuals {
            pictures: Pictures::new(
                &params.model,
                nodes,
                params.node.deflection_scale,
                params.node.visual_rate,
            ),
        }
    }

    /// The URDF's moving transforms at `st`.
    pub fn tf(&self, st: &State, stamp: Time) -> TFMessage {
        let j = Joints::at(st, self.pictures.geometry());
        TFMessage {
            transforms: vec![
                transform(BASE, CRANK, &j.crank, stamp),
                transform(CRANK, ROD, &j.rod, stamp),
                transform(BASE, SLIDER, &j.slider, stamp),
            ],
        }
    }

    /// Whether a picture is due at `st` (and if so, counts it as sent).
    pub fn due(&mut self, st: &State) -> bool {
        self.pictures.due(st)
    }

    /// The markers at `st`.
    pub fn markers(&mut self, st: &State, stamp: Time) -> MarkerArray {
        let peak = self.pictures.draw(st);
        let g = *self.pictures.geometry();
        let deformed = self.pictures.deformed();
        let strip = |ns: &str, frame: &str, s: &Strip, z: f64, width: f64| Marker {
            header: header(frame, stamp),
            ns: ns.into(),
            id: 0,
            type_: Marker::LINE_STRIP,
            action: Marker::ADD,
            pose: Pose::default(),
            scale: Vector3 {
                x: width,
                y: 0.0,
                z: 0.0,
            },
            color: rgba(colour(0.0)),
            frame_locked: true,
            points: s
                .points
                .iter()
                .map(|p| Point {
                    x: p[0],
                    y: p[1],
                    z,
                })
                .collect(),
            colors: s
                .strain
                .iter()
                .map(|e| rgba(colour(if peak > 0.0 { e.abs() / peak } else { 0.0 })))
                .collect(),
            ..Marker::default()
        };
        let (dc, dr) = (g.crank_diameter, g.rod_diameter);
        let chord = Marker {
            header: header(ROD, stamp),
            ns: "rod_chord".into(),
            type_: Marker::LINE_LIST,
            action: Marker::ADD,
            scale: Vector3 {
                x: 0.1 * dr,
                y: 0.0,
                z: 0.0,
            },
            color: ColorRGBA {
                r: 0.6,
                g: 0.6,
                b: 0.6,
                a: 0.8,
            },
            frame_locked: true,
            points: vec![
                Point {
                    x: 0.0,
                    y: 0.0,
                    z: g.rod_z,
                },
                Point {
                    x: g.rod_length,
                    y: 0.0,
                    z: g.rod_z,
                },
            ],
            ..Marker::default()
        };
        let text_height = 0.05 * g.rod_length;
        let label = Marker {
            header: header(BASE, stamp),
            ns: "label".into(),
            type_: Marker::TEXT_VIEW_FACING,
            action: Marker::ADD,
            pose: Pose {
                position: Point {
                    x: 0.5 * (g.rod_length + g.crank_length),
                    y: g.crank_length + 2.0 * text_height,
                    z: g.rod_z,
                },
                orientation: Quaternion::default(),
            },
            scale: Vector3 {
                x: 0.0,
                y: 0.0,
                z: text_height,
            },
            color: ColorRGBA {
                r: 1.0,
                g: 1.0,
                b: 1.0,
                a: 1.0,
            },
            text: self.pictures.label(),
            ..Marker::default()
        };
        MarkerArray {
            markers: vec![
                strip("crank", CRANK, &deformed.crank, 0.0, 0.5 * dc),
                strip("rod", ROD, &deformed.rod, g.rod_z, 0.5 * dr),
                chord,
                label,
            ],
        }
    }
}

/// /robot_description for a node of these names: the URDF, its
/// ros2_control block pointing at the node's resolved joint_commands and
/// joint_states.
pub fn robot_description(params: &Params, names: &Names) -> StringMsg {
    let topics = ControlTopics {
        commands: Topic::JointCommands.spec().resolve(names),
        states: Topic::JointStates.spec().resolve(names),
    };
    StringMsg {
        data: urdf(params, &topics),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Simulator;

    fn visuals(rate: f64) -> (Simulator, Visuals) {
        let mut p = Params::embedded_default();
        p.node = super::super::params::NodeConfig::new(
            super::super::params::RawNode {
                visual_rate: rate,
                ..(*p.node).clone()
            },
            p.model.dt,
        )
        .unwrap();
        let sim = Simulator::new(&p.model).unwrap();
        let v = Visuals::new(&p, sim.node_info());
        (sim, v)
    }

    /// The embedded default's solver steps per 1-kHz tick.
    fn p_steps() -> u64 {
        Params::embedded_default().node.steps_per_tick()
    }

    /// 30 Hz of pictures from 1 kHz ticks: 30 in a simulated second (the
    /// first at t = 0), and none twice for the same k; a reset starts over.
    #[test]
    fn pictures_at_the_visual_rate_in_simulated_time() {
        let (mut sim, mut v) = visuals(30.0);
        let mut sent = usize::from(v.due(sim.state()));
        let per_tick = p_steps();
        for _ in 0..999 {
            let st = sim.advance(per_tick, 0.0).unwrap();
            sent += usize::from(v.due(st));
        }
        assert_eq!(sent, 30);
        sim.reset().unwrap();
        assert!(v.due(sim.state()));
    }

    /// /tf: the three transforms, parent → child, their yaw as quaternions.
    #[test]
    fn tf_names_the_urdf_frames() {
        let (mut sim, v) = visuals(30.0);
        let st = sim.advance(12_345, 0.0).unwrap().clone();
        let tf = v.tf(&st, Time::from_seconds(st.time));
        let pairs: Vec<(&str, &str)> = tf
            .transforms
            .iter()
            .map(|t| (t.header.frame_id.as_str(), t.child_frame_id.as_str()))
            .collect();
        assert_eq!(pairs, [(BASE, CRANK), (CRANK, ROD), (BASE, SLIDER)]);
        let q = tf.transforms[1].transform.rotation;
        let d = 2.0 * q.z.atan2(q.w) - (st.psi - st.phi);
        let tau = std::f64::consts::TAU;
        assert!((d - tau * (d / tau).round()).abs() < 1e-14, "{d}");
        assert_eq!(tf.transforms[2].transform.translation.x, st.slider_x);
    }
}
