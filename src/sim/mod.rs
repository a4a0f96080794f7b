//! The simulator: the one facade the node, the command line and replay
//! use. It owns the formulation ([`crate::model::Engine`], chosen by the
//! config), the step count and simulation time, the counters, and the
//! output [`State`].
//!
//! One [`Simulator::step`] advances the mechanism by the fixed step Δt;
//! [`Simulator::advance`] takes the steps of a control tick and fills the
//! outputs once, after the last. A torque command reaches the formulation
//! only when the configured torque source takes commands (resolved once at
//! construction). `step` and `advance` allocate nothing, are deterministic
//! (no threads, no reductions of varying order) and keep the last good
//! state when a step fails.

pub use crate::model::{
    Engine, Formulation, ModelConfig, NodeDeflection, NodeInfo, StartError, State, StepError,
};

/// Counters, for tests and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Steps completed since the start or the last reset.
    pub steps: u64,
    /// Steps refused since the start or the last reset.
    pub failures: u64,
}

/// The simulator (see the module documentation).
#[derive(Debug, Clone)]
pub struct Simulator {
    config: ModelConfig,
    engine: Engine,
    takes_command: bool,
    dt: f64,
    step: u64,
    state: State,
    counters: Counters,
}

impl Simulator {
    /// Builds the configured formulation and allocates everything `step`
    /// will use, at the configured initial state (zero elastic
    /// displacement and velocity).
    ///
    /// # Errors
    /// [`StartError`] if the initial state cannot be set up (impossible for
    /// a checked config; reported rather than assumed).
    pub fn new(config: &ModelConfig) -> Result<Self, StartError> {
        let engine = Engine::new(config)?;
        let n = engine.dof_names().len();
        let state = State {
            step: 0,
            time: 0.0,
            phi: 0.0,
            omega: 0.0,
            alpha: 0.0,
            psi: 0.0,
            psi_dot: 0.0,
            rod_origin: [0.0; 2],
            slider_x: 0.0,
            slider_v: 0.0,
            torque: 0.0,
            torque_command: 0.0,
            elastic: vec![0.0; n],
            elastic_rate: vec![0.0; n],
            nodes: vec![NodeDeflection::default(); engine.node_info().len()],
            mid_defl: 0.0,
        };
        let mut sim = Simulator {
            takes_command: config.torque.source.uses_command(),
            dt: config.dt,
            config: config.clone(),
            engine,
            step: 0,
            state,
            counters: Counters::default(),
        };
        sim.publish();
        Ok(sim)
    }

    /// Back to the configured initial state, with no supplied torque.
    ///
    /// # Errors
    /// As [`Simulator::new`].
    pub fn reset(&mut self) -> Result<(), StartError> {
        self.engine.reset()?;
        self.step = 0;
        self.counters = Counters::default();
        self.publish();
        Ok(())
    }

    /// The configuration.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The formulation.
    pub fn engine(&self) -> &Engine {
        &self.engine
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
        self.engine.dof_names()
    }

    /// The nodes of [`State::nodes`].
    pub fn node_info(&self) -> &[NodeInfo] {
        self.engine.node_info()
    }

    /// Counters.
    pub fn counters(&self) -> Counters {
        self.counters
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
        if !command.is_finite() {
            self.counters.failures += 1;
            return Err(StepError::NonFiniteTorque(command));
        }
        let command = if self.takes_command { command } else { 0.0 };
        let mut result = Ok(());
        let mut done = 0;
        for _ in 0..steps {
            let time = (self.step + 1) as f64 * self.dt;
            if let Err(e) = self.engine.step(time, command) {
                self.counters.failures += 1;
                result = Err(e);
                break;
            }
            self.step += 1;
            self.counters.steps += 1;
            done += 1;
        }
        if done > 0 {
            self.publish();
        }
        result.map(|()| &self.state)
    }

    /// Fills the output state from the committed state.
    fn publish(&mut self) {
        self.state.step = self.step;
        self.state.time = self.step as f64 * self.dt;
        self.engine.fill(&mut self.state);
    }
}
