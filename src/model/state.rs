//! What a formulation reports after each step: the state every consumer
//! (CSV, messages, bags, replay) reads.

use crate::fem::mesh::Link;

/// Deflection of one node, as seen from one link.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct NodeDeflection {
    /// Elastic displacement along global x, m.
    pub u: f64,
    /// Elastic displacement along global y, m.
    pub w: f64,
    /// Elastic rotation (of this link's cross-section at the node), rad.
    pub theta: f64,
    /// Elastic displacement along the link (e), m.
    pub axial: f64,
    /// Elastic displacement across the link (n = e turned +90°), m.
    pub transverse: f64,
}

/// Static description of a reported node.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NodeInfo {
    /// The link this view of the node belongs to.
    pub link: Link,
    /// Chain node number (paper numbering, O = 1).
    pub number: usize,
    /// Arc length from the link's first node, m.
    pub s: f64,
}

/// The mechanism's state after a step (SI units; angles not wrapped).
/// `clone_from` reuses the target's vectors, so that the tick loop's copy
/// of each tick's state allocates nothing.
#[derive(Debug, PartialEq)]
pub struct State {
    /// Steps taken since the start or the last reset.
    pub step: u64,
    /// Simulation time, s (step · dt).
    pub time: f64,
    /// Crank angle φ, rad.
    pub phi: f64,
    /// Crank speed φ̇, rad/s.
    pub omega: f64,
    /// Crank acceleration φ̈, rad/s².
    pub alpha: f64,
    /// Rod angle ψ from +x, rad.
    pub psi: f64,
    /// Rod angular velocity ψ̇, rad/s.
    pub psi_dot: f64,
    /// Origin of the rod's frame in the plane, m: the rigid crank pin
    /// r (cos φ, sin φ) in KED, the deflected crank tip A in the coupled
    /// model. The rod's node deflections are relative to this frame.
    pub rod_origin: [f64; 2],
    /// Slider position x_B, m.
    pub slider_x: f64,
    /// Slider velocity ẋ_B, m/s.
    pub slider_v: f64,
    /// Torque applied over the last step, N·m (law at the step's end plus command).
    pub torque: f64,
    /// The supplied (command) part of it, N·m.
    pub torque_command: f64,
    /// Elastic DOFs x (eq. 12 order), m or rad.
    pub elastic: Vec<f64>,
    /// Their rates ẋ.
    pub elastic_rate: Vec<f64>,
    /// Per node (crank nodes, then rod nodes): global and link-local deflections.
    pub nodes: Vec<NodeDeflection>,
    /// Transverse elastic deflection of the rod midspan relative to the
    /// chord A–B, m, positive along n = e turned +90° (e from A to B).
    pub mid_defl: f64,
}

impl Clone for State {
    fn clone(&self) -> Self {
        let mut out = State {
            elastic: Vec::with_capacity(self.elastic.len()),
            elastic_rate: Vec::with_capacity(self.elastic_rate.len()),
            nodes: Vec::with_capacity(self.nodes.len()),
            ..State::scalars_of(self)
        };
        out.clone_from(self);
        out
    }

    fn clone_from(&mut self, s: &Self) {
        self.elastic.clone_from(&s.elastic);
        self.elastic_rate.clone_from(&s.elastic_rate);
        self.nodes.clone_from(&s.nodes);
        let vectors = (
            std::mem::take(&mut self.elastic),
            std::mem::take(&mut self.elastic_rate),
            std::mem::take(&mut self.nodes),
        );
        *self = State {
            elastic: vectors.0,
            elastic_rate: vectors.1,
            nodes: vectors.2,
            ..State::scalars_of(s)
        };
    }
}

impl State {
    /// `s`'s scalars with empty vectors (which do not allocate). Every
    /// field but the three vectors is named here, so that a new field
    /// cannot be left out of a clone: the struct literal would not build.
    fn scalars_of(s: &State) -> State {
        State {
            step: s.step,
            time: s.time,
            phi: s.phi,
            omega: s.omega,
            alpha: s.alpha,
            psi: s.psi,
            psi_dot: s.psi_dot,
            rod_origin: s.rod_origin,
            slider_x: s.slider_x,
            slider_v: s.slider_v,
            torque: s.torque,
            torque_command: s.torque_command,
            elastic: Vec::new(),
            elastic_rate: Vec::new(),
            nodes: Vec::new(),
            mid_defl: s.mid_defl,
        }
    }

    /// Whether every number of the state is finite.
    pub fn is_finite(&self) -> bool {
        let scalars = [
            self.time,
            self.phi,
            self.omega,
            self.alpha,
            self.psi,
            self.psi_dot,
            self.rod_origin[0],
            self.rod_origin[1],
            self.slider_x,
            self.slider_v,
            self.torque,
            self.torque_command,
            self.mid_defl,
        ];
        scalars.iter().all(|v| v.is_finite())
            && self.elastic.iter().all(|v| v.is_finite())
            && self.elastic_rate.iter().all(|v| v.is_finite())
            && self.nodes.iter().all(|n| {
                [n.u, n.w, n.theta, n.axial, n.transverse]
                    .iter()
                    .all(|v| v.is_finite())
            })
    }
}
