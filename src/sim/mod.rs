//! The simulator: owns the model, the state and all scratch memory.
//!
//! One [`Simulator::step`] advances the mechanism by the fixed step Δt:
//!
//! 1. the rigid motion (φ, φ̇) by RK4 under the torque (law of eq. 13
//!    re-evaluated inside the stages, supplied torque held over the step);
//! 2. the configuration at tₙ₊₁: ψ, the link frames, φ̈ from Lagrange's
//!    equation, the rigid accelerations of every node;
//! 3. M(tₙ₊₁), K(tₙ₊₁) assembled in the rotated link frames, the inertial
//!    load f = −M ẍ₀ (eq. 6; exact for the rigid field, see [`crate::fem::mesh`]);
//! 4. one Newmark average-acceleration step of eq. (6) with C = αM + βK (eq. 7);
//! 5. the outputs: node deflections and the midspan deflection.
//!
//! The coupling is one-way, as in the paper's kineto-elastodynamic model:
//! the elastic deflections do not feed back on the rigid motion.
//!
//! `step` allocates nothing, is deterministic (no threads, no
//! reductions of varying order) and keeps the old state when it fails.

pub mod state;

use crate::config::{Config, TorqueSource};
use crate::fem::band::{NotPositiveDefinite, SymBand};
use crate::fem::mesh::{Link, LinkField, Mesh, MeshFrame, MeshSpec, FIXED};
use crate::mechanism::{Mechanism, Motion, Pose, TorqueLaw};
use crate::solver::modes::{natural_modes, Mode, ModesError};
use crate::solver::newmark::{Newmark, NewmarkIntegrator, Rayleigh, StepFailure};
use crate::solver::rigid::rk4_step;
pub use state::{NodeDeflection, NodeInfo, State};

/// Why a step could not be taken. The simulator's state is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// The supplied torque is NaN or infinite.
    #[error("torque command {0} is not a finite number")]
    NonFiniteTorque(f64),
    /// The rigid motion produced a non-finite angle or speed.
    #[error("rigid motion became non-finite at t = {time} s (phi = {phi}, omega = {omega})")]
    RigidNonFinite {
        /// Time of the failed step's end, s.
        time: f64,
        /// The angle computed.
        phi: f64,
        /// The speed computed.
        omega: f64,
    },
    /// The elastic solve failed.
    #[error("elastic solve failed at t = {time} s: {failure}")]
    Elastic {
        /// Time of the failed step's end, s.
        time: f64,
        /// What failed.
        failure: StepFailure,
    },
}

/// Counters, for tests and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stats {
    /// Steps completed.
    pub steps: u64,
    /// Steps refused.
    pub failures: u64,
}

/// The model: mechanism, mesh and torque law, with no state.
#[derive(Debug, Clone)]
pub struct Model {
    config: Config,
    mechanism: Mechanism,
    mesh: Mesh,
    law: TorqueLaw,
    damping: Rayleigh,
}

impl Model {
    /// Builds the model of a checked configuration.
    pub fn new(config: &Config) -> Self {
        let mechanism = Mechanism {
            r: config.crank.length,
            l: config.rod.length,
            e: config.offset,
            crank_line_mass: config.crank.props().line_mass(),
            rod_line_mass: config.rod.props().line_mass(),
            slider_mass: config.slider_mass,
        };
        let mesh = Mesh::new(MeshSpec {
            crank_length: config.crank.length,
            crank: config.crank.props(),
            rod_length: config.rod.length,
            rod: config.rod.props(),
            slider_mass: config.slider_mass,
            n_crank: config.n_crank,
            n_rod: config.n_rod,
        });
        Model {
            config: config.clone(),
            mechanism,
            mesh,
            law: TorqueLaw {
                mt0: config.mt0,
                mt1: config.mt1,
            },
            damping: Rayleigh {
                alpha: config.damping_alpha,
                beta: config.damping_beta,
            },
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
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

    /// Torque at crank angle φ (given sin φ) for a supplied torque `command`.
    pub fn torque(&self, sin_phi: f64, command: f64) -> f64 {
        let law = if self.config.torque_source.uses_law() {
            self.law.at_sin(sin_phi)
        } else {
            0.0
        };
        let cmd = if self.config.torque_source.uses_command() {
            command
        } else {
            0.0
        };
        law + cmd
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

    /// The elastic system of eq. (6) at a rigid motion.
    pub fn frame(&self, mo: &Motion) -> MeshFrame<'_> {
        let (crank, rod) = self.link_fields(mo);
        self.mesh.frame(crank, rod, mo.xb_ddot)
    }

    /// The inertial load f = −M ẍ₀ of a rigid motion.
    pub fn inertial_load(&self, mo: &Motion, f: &mut [f64]) {
        let (crank, rod) = self.link_fields(mo);
        self.mesh.inertial_load(crank, rod, mo.xb_ddot, f);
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

    /// The rigid motion at (φ, φ̇) under a supplied torque.
    pub fn motion(&self, phi: f64, omega: f64, command: f64) -> Motion {
        let pose = self.mechanism.pose(phi);
        let alpha = self
            .mechanism
            .acceleration(&pose, omega, self.torque(pose.sin_phi, command));
        self.mechanism.motion(pose, omega, alpha)
    }
}

/// The simulator (see the module documentation).
#[derive(Debug, Clone)]
pub struct Simulator {
    model: Model,
    dt: f64,
    phi: f64,
    omega: f64,
    /// The pose at `phi` (the last step's end), reused by RK4's first stage.
    pose: Pose,
    elastic: NewmarkIntegrator,
    state: State,
    node_info: Vec<NodeInfo>,
    stats: Stats,
}

impl Simulator {
    /// Builds the model and allocates everything `step` will use, at the
    /// configured initial state (zero elastic displacement and velocity).
    ///
    /// # Errors
    /// If the initial mass matrix is not positive definite (impossible for
    /// a checked config; reported rather than assumed).
    pub fn new(config: &Config) -> Result<Self, NotPositiveDefinite> {
        let model = Model::new(config);
        let mesh = model.mesh();
        let n = mesh.n_dof();
        let node_info = mesh
            .nodes()
            .iter()
            .map(|nd| NodeInfo {
                link: nd.link,
                number: nd.number,
                s: nd.s,
            })
            .collect::<Vec<_>>();
        let state = State {
            step: 0,
            time: 0.0,
            phi: 0.0,
            omega: 0.0,
            alpha: 0.0,
            psi: 0.0,
            psi_dot: 0.0,
            slider_x: 0.0,
            slider_v: 0.0,
            torque: 0.0,
            torque_command: 0.0,
            elastic: vec![0.0; n],
            elastic_rate: vec![0.0; n],
            nodes: vec![NodeDeflection::default(); node_info.len()],
            mid_defl: 0.0,
        };
        let elastic = NewmarkIntegrator::new(
            n,
            mesh.half_bandwidth(),
            Newmark::AVERAGE_ACCELERATION,
            model.damping(),
        );
        let mut sim = Simulator {
            dt: config.dt,
            phi: 0.0,
            omega: 0.0,
            pose: model.mechanism().pose(0.0),
            elastic,
            state,
            node_info,
            stats: Stats::default(),
            model,
        };
        sim.reset()?;
        Ok(sim)
    }

    /// Back to the configured initial state, with no supplied torque.
    ///
    /// # Errors
    /// As [`Simulator::new`].
    pub fn reset(&mut self) -> Result<(), NotPositiveDefinite> {
        let cfg = self.model.config();
        self.phi = cfg.initial_angle;
        self.omega = cfg.initial_speed;
        let mo = self.model.motion(self.phi, self.omega, 0.0);
        self.pose = mo.pose;
        let zeros = vec![0.0; self.model.mesh().n_dof()];
        self.elastic.start(&self.model.frame(&mo), &zeros, &zeros)?;
        self.state.step = 0;
        self.stats = Stats::default();
        self.publish(&mo, 0.0);
        Ok(())
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The fixed time step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The current state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Names of the elastic DOFs (the order of [`State::elastic`]).
    pub fn dof_names(&self) -> &[String] {
        self.model.mesh().dof_names()
    }

    /// The nodes of [`State::nodes`].
    pub fn node_info(&self) -> &[NodeInfo] {
        &self.node_info
    }

    /// Counters.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// Advances one step Δt with the supplied torque `command` (N·m; used
    /// when the torque source includes commands, ignored otherwise).
    ///
    /// # Errors
    /// [`StepError`]; the state is then left as it was.
    pub fn step(&mut self, command: f64) -> Result<&State, StepError> {
        self.advance(1, command)
    }

    /// Advances `steps` steps Δt with the same `command`, filling the
    /// output [`State`] once, after the last: what a control tick needs
    /// (the dynamics are the same as `steps` calls of [`Simulator::step`],
    /// bit for bit; only the intermediate outputs are not computed).
    ///
    /// # Errors
    /// [`StepError`] at the first step that fails; the state is then the
    /// one after the last good step.
    pub fn advance(&mut self, steps: u64, command: f64) -> Result<&State, StepError> {
        let mut last = None;
        let mut result = Ok(());
        for _ in 0..steps {
            match self.try_step(command) {
                Ok(done) => {
                    self.stats.steps += 1;
                    last = Some(done);
                }
                Err(e) => {
                    self.stats.failures += 1;
                    result = Err(e);
                    break;
                }
            }
        }
        if let Some((mo, cmd)) = last {
            self.publish(&mo, cmd);
        }
        result.map(|()| &self.state)
    }

    /// One step of the dynamics; returns the motion reached and the
    /// command applied, for [`Simulator::publish`].
    fn try_step(&mut self, command: f64) -> Result<(Motion, f64), StepError> {
        if !command.is_finite() {
            return Err(StepError::NonFiniteTorque(command));
        }
        let cmd = if self.model.config().torque_source == TorqueSource::Law {
            0.0
        } else {
            command
        };
        let next = self.state.step + 1;
        let time = next as f64 * self.dt;
        let model = &self.model;
        let mech = model.mechanism();
        let k1 = mech.acceleration(&self.pose, self.omega, model.torque(self.pose.sin_phi, cmd));
        let (phi, omega) = rk4_step(self.phi, self.omega, k1, self.dt, |p, w| {
            let pose = mech.pose(p);
            mech.acceleration(&pose, w, model.torque(pose.sin_phi, cmd))
        });
        if !(phi.is_finite() && omega.is_finite()) {
            return Err(StepError::RigidNonFinite { time, phi, omega });
        }
        let mo = model.motion(phi, omega, cmd);
        if !mo.alpha.is_finite() {
            return Err(StepError::RigidNonFinite { time, phi, omega });
        }
        self.elastic
            .step(self.dt, &model.frame(&mo))
            .map_err(|failure| StepError::Elastic { time, failure })?;
        self.phi = phi;
        self.omega = omega;
        self.pose = mo.pose;
        self.state.step = next;
        Ok((mo, cmd))
    }

    /// Fills the output state from the committed rigid and elastic state.
    fn publish(&mut self, mo: &Motion, cmd: f64) {
        let p = &mo.pose;
        let s = &mut self.state;
        s.time = s.step as f64 * self.dt;
        s.phi = p.phi;
        s.omega = mo.omega;
        s.alpha = mo.alpha;
        s.psi = p.psi();
        s.psi_dot = mo.psi_dot;
        s.slider_x = p.xb;
        s.slider_v = mo.xb_dot;
        s.torque = self.model.torque(p.sin_phi, cmd);
        s.torque_command = cmd;
        s.elastic.copy_from_slice(self.elastic.x());
        s.elastic_rate.copy_from_slice(self.elastic.v());
        let x = self.elastic.x();
        let get = |d: usize| if d == FIXED { 0.0 } else { x[d] };
        for (out, nd) in s.nodes.iter_mut().zip(self.model.mesh().nodes()) {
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
        let mesh = self.model.mesh();
        let (a, mid, b) = (
            s.nodes[mesh.rod_start()],
            s.nodes[mesh.rod_midspan()],
            s.nodes[mesh.rod_end()],
        );
        // The chord A–B at midspan is the mean of the end deflections.
        s.mid_defl = mid.transverse - 0.5 * (a.transverse + b.transverse);
    }
}
