//! The paper's kineto-elastodynamic (KED) formulation: the rigid motion
//! drives the elastic response one way.
//!
//! One step from tₙ to tₙ₊₁:
//!
//! 1. the rigid motion (φ, φ̇) by RK4 under the torque (law of eq. 13
//!    re-evaluated inside the stages, supplied torque held over the step);
//! 2. the configuration at tₙ₊₁: ψ, the link frames, φ̈ from Lagrange's
//!    equation, the rigid accelerations of every node;
//! 3. M(tₙ₊₁), K(tₙ₊₁) in the rotated link frames and the inertial load
//!    f = −M ẍ₀ (eq. 6; exact for the rigid field, see [`crate::fem::mesh`]);
//! 4. one Newmark average-acceleration step of eq. 6 with C = αM + βK
//!    (eq. 7), solved by static condensation link by link ([`step`]);
//! 5. on request, the outputs: node deflections and the midspan deflection.
//!
//! The deflections do not feed back on the rigid motion.

mod link;
mod products;
pub mod step;

use super::config::ModelConfig;
use super::state::{NodeDeflection, NodeInfo, State};
use super::{Formulation, Probe, StartError, StepError};
use crate::fem::band::SymBand;
use crate::fem::mesh::{Link, LinkField, Mesh, MeshFrame, MeshSpec, FIXED};
use crate::fem::system::Rayleigh;
use crate::mechanism::{Load, Mechanism, Motion, Pose, TorqueLaw};
use crate::solver::modes::{natural_modes, Mode, ModesError};
use crate::solver::rigid::rk4_step;
use step::CondensedKed;

/// The KED model: mechanism, mesh, torque law and damping, with no state.
#[derive(Debug, Clone)]
pub struct KedModel {
    mechanism: Mechanism,
    mesh: Mesh,
    law: TorqueLaw,
    load: Load,
    damping: Rayleigh,
}

impl KedModel {
    /// The model of a checked configuration.
    pub fn new(config: &ModelConfig) -> Self {
        let mechanism = Mechanism {
            r: config.crank.length,
            l: config.rod.length,
            e: config.slider.offset,
            crank_line_mass: config.crank.props().line_mass(),
            rod_line_mass: config.rod.props().line_mass(),
            slider_mass: config.slider.mass,
        };
        let mesh = Mesh::new(MeshSpec {
            crank_length: config.crank.length,
            crank: config.crank.props(),
            rod_length: config.rod.length,
            rod: config.rod.props(),
            slider_mass: config.slider.mass,
            n_crank: config.n_crank(),
            n_rod: config.n_rod(),
        });
        KedModel {
            mechanism,
            mesh,
            law: config.applied_law(),
            load: Load {
                crank_viscous: config.load.crank_viscous,
                slider_viscous: config.load.slider_viscous,
                slider_force: config.load.slider_force,
            },
            damping: config.rayleigh(),
        }
    }

    /// The load.
    pub fn load(&self) -> &Load {
        &self.load
    }

    /// The generalized force on φ at a pose and speed for a command.
    pub fn force(&self, p: &Pose, omega: f64, command: f64) -> f64 {
        self.mechanism
            .generalized_force(p, omega, self.torque(p.sin_phi, command), &self.load)
    }

    /// The rigid mechanism.
    pub fn mechanism(&self) -> &Mechanism {
        &self.mechanism
    }

    /// The mesh.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// The Rayleigh damping.
    pub fn damping(&self) -> Rayleigh {
        self.damping
    }

    /// Torque at crank angle φ (given sin φ) for a supplied torque
    /// `command` (zero when the torque source takes no commands).
    pub fn torque(&self, sin_phi: f64, command: f64) -> f64 {
        self.law.at_sin(sin_phi) + command
    }

    /// M and K at crank angle φ.
    pub fn assemble(&self, phi: f64, m: &mut SymBand, k: &mut SymBand) {
        let p = self.mechanism.pose(phi);
        self.mesh
            .assemble((p.cos_phi, p.sin_phi), (p.cos_psi, p.sin_psi), m, k);
    }

    /// The link frames and rigid acceleration fields of a motion.
    pub fn link_fields(&self, mo: &Motion) -> (LinkField, LinkField) {
        let p = &mo.pose;
        let (r, w, al) = (self.mechanism.r, mo.omega, mo.alpha);
        let crank = LinkField {
            cos: p.cos_phi,
            sin: p.sin_phi,
            a0_axial: 0.0,
            a0_transverse: 0.0,
            ang_vel: w,
            ang_acc: al,
        };
        // a_A = r (φ̈ n_c − φ̇² e_c), in the rod frame.
        let ax = r * (-al * p.sin_phi - w * w * p.cos_phi);
        let ay = r * (al * p.cos_phi - w * w * p.sin_phi);
        let rod = LinkField {
            cos: p.cos_psi,
            sin: p.sin_psi,
            a0_axial: ax * p.cos_psi + ay * p.sin_psi,
            a0_transverse: -ax * p.sin_psi + ay * p.cos_psi,
            ang_vel: mo.psi_dot,
            ang_acc: mo.psi_ddot,
        };
        (crank, rod)
    }

    /// The elastic system of eq. 6 at a rigid motion (with the slider's
    /// force on u_B).
    pub fn frame(&self, mo: &Motion) -> MeshFrame<'_> {
        let (crank, rod) = self.link_fields(mo);
        self.mesh
            .frame(crank, rod, mo.xb_ddot, self.load.slider(mo.xb_dot))
    }

    /// The inertial load f = −M ẍ₀ of a rigid motion (and the slider's force).
    pub fn inertial_load(&self, mo: &Motion, f: &mut [f64]) {
        let (crank, rod) = self.link_fields(mo);
        self.mesh
            .inertial_load(crank, rod, mo.xb_ddot, self.load.slider(mo.xb_dot), f);
    }

    /// Natural modes of the constrained elastic system at crank angle φ.
    ///
    /// # Errors
    /// [`ModesError`] if the matrices are not positive definite.
    pub fn modes(&self, phi: f64) -> Result<Vec<Mode>, ModesError> {
        let (mut m, mut k) = (self.mesh.new_band(), self.mesh.new_band());
        self.assemble(phi, &mut m, &mut k);
        natural_modes(&m, &k)
    }

    /// The rod's midspan deflection from its chord A–B, m, of the global
    /// elastic displacements `x` at `pose` (the outputs' `mid_defl`).
    pub fn mid_deflection(&self, pose: &Pose, x: &[f64]) -> f64 {
        let get = |d: usize| if d == FIXED { 0.0 } else { x[d] };
        let mesh = &self.mesh;
        // A rod node's deflection across the rod, as `fill` forms it.
        let transverse = |node: usize| {
            let dofs = mesh.nodes()[node].dofs;
            let (u, w) = (get(dofs[0]), get(dofs[1]));
            -pose.sin_psi * u + pose.cos_psi * w
        };
        let (a, mid, b) = (
            transverse(mesh.rod_start()),
            transverse(mesh.rod_midspan()),
            transverse(mesh.rod_end()),
        );
        // The chord A–B at midspan is the mean of the end deflections.
        mid - 0.5 * (a + b)
    }

    /// The rigid motion at (φ, φ̇) under a supplied torque.
    pub fn motion(&self, phi: f64, omega: f64, command: f64) -> Motion {
        let pose = self.mechanism.pose(phi);
        let alpha = self
            .mechanism
            .acceleration(&pose, omega, self.force(&pose, omega, command));
        self.mechanism.motion(pose, omega, alpha)
    }
}

/// The KED formulation with its state (see the module documentation).
#[derive(Debug, Clone)]
pub struct Ked {
    model: KedModel,
    dt: f64,
    initial: (f64, f64),
    phi: f64,
    omega: f64,
    /// The motion at the last committed step, reused by RK4's first stage
    /// and by the outputs.
    motion: Motion,
    command: f64,
    elastic: CondensedKed,
    node_info: Vec<NodeInfo>,
}

impl Ked {
    /// Builds the model and allocates everything `step` will use, at the
    /// configured initial state.
    ///
    /// # Errors
    /// [`StartError`] if the initial mass matrix is not positive definite.
    pub fn new(config: &ModelConfig) -> Result<Self, StartError> {
        let model = KedModel::new(config);
        let mesh = model.mesh();
        let node_info = mesh
            .nodes()
            .iter()
            .map(|nd| NodeInfo {
                link: nd.link,
                number: nd.number,
                s: nd.s,
            })
            .collect();
        let elastic = CondensedKed::new(mesh, config.dt, config.scheme(), model.damping())
            .map_err(StartError::Mass)?;
        let initial = (config.initial.angle, config.initial.speed);
        let motion = model.motion(initial.0, initial.1, 0.0);
        let mut ked = Ked {
            model,
            dt: config.dt,
            initial,
            phi: initial.0,
            omega: initial.1,
            motion,
            command: 0.0,
            elastic,
            node_info,
        };
        ked.reset()?;
        Ok(ked)
    }

    /// The model.
    pub fn model(&self) -> &KedModel {
        &self.model
    }
}

impl Formulation for Ked {
    fn reset(&mut self) -> Result<(), StartError> {
        (self.phi, self.omega) = self.initial;
        self.command = 0.0;
        self.motion = self.model.motion(self.phi, self.omega, 0.0);
        self.elastic
            .start(self.model.mesh(), &self.model.frame(&self.motion))
            .map_err(StartError::Mass)
    }

    fn step(&mut self, time: f64, command: f64) -> Result<(), StepError> {
        let model = &self.model;
        let mech = model.mechanism();
        let pose: &Pose = &self.motion.pose;
        // RK4's first slope is the last motion's φ̈ when the command is the
        // one it was taken under (the same expression: the same bits).
        let k1 = if command.to_bits() == self.command.to_bits() {
            self.motion.alpha
        } else {
            mech.acceleration(pose, self.omega, model.force(pose, self.omega, command))
        };
        let (phi, omega) = rk4_step(self.phi, self.omega, k1, self.dt, |p, w| {
            let pose = mech.pose_near(&self.motion.pose, p);
            mech.acceleration(&pose, w, model.force(&pose, w, command))
        });
        if !(phi.is_finite() && omega.is_finite()) {
            return Err(StepError::RigidNonFinite { time, phi, omega });
        }
        let mo = model.motion(phi, omega, command);
        if !mo.alpha.is_finite() {
            return Err(StepError::RigidNonFinite { time, phi, omega });
        }
        let (crank, rod) = model.link_fields(&mo);
        self.elastic
            .step(&crank, &rod, mo.xb_ddot, model.load().slider(mo.xb_dot))
            .map_err(|failure| StepError::Elastic { time, failure })?;
        self.phi = phi;
        self.omega = omega;
        self.motion = mo;
        self.command = command;
        Ok(())
    }

    fn fill(&self, s: &mut State) {
        let mo = &self.motion;
        let p = &mo.pose;
        s.phi = p.phi;
        s.omega = mo.omega;
        s.alpha = mo.alpha;
        s.psi = p.psi();
        s.psi_dot = mo.psi_dot;
        s.rod_origin = self.model.mechanism().point_a(p);
        s.slider_x = p.xb;
        s.slider_v = mo.xb_dot;
        s.torque = self.model.torque(p.sin_phi, self.command);
        s.torque_command = self.command;
        s.elastic.copy_from_slice(self.elastic.x());
        s.elastic_rate.copy_from_slice(self.elastic.v());
        let x = self.elastic.x();
        let get = |d: usize| if d == FIXED { 0.0 } else { x[d] };
        let mesh = self.model.mesh();
        for (out, nd) in s.nodes.iter_mut().zip(mesh.nodes()) {
            let (c, sn) = match nd.link {
                Link::Crank => (p.cos_phi, p.sin_phi),
                Link::Rod => (p.cos_psi, p.sin_psi),
            };
            let (u, w) = (get(nd.dofs[0]), get(nd.dofs[1]));
            *out = NodeDeflection {
                u,
                w,
                theta: get(nd.dofs[2]),
                axial: c * u + sn * w,
                transverse: -sn * u + c * w,
            };
        }
        s.mid_defl = self.probe().mid_defl;
    }

    fn probe(&self) -> Probe {
        Probe {
            omega: self.motion.omega,
            mid_defl: self
                .model
                .mid_deflection(&self.motion.pose, self.elastic.x()),
        }
    }

    fn dof_names(&self) -> &[String] {
        self.model.mesh().dof_names()
    }

    fn node_info(&self) -> &[NodeInfo] {
        &self.node_info
    }
}
