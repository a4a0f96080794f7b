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
    Engine, Formulation, ModelConfig, NodeDeflection, NodeInfo, Probe, Quantity, StartError, State,
    StepError,
};

/// The range every step's result must stay in: the rig's limits and the
/// model's validity, checked after each step on the crank speed and the
/// rod's midspan deflection ([`Probe`]). A step that leaves it ends
/// [`Simulator::advance`] with [`StepError::OutOfRange`]. Unbounded by
/// default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// |φ̇| at most, rad/s.
    pub max_speed: f64,
    /// |mid_defl| at most, m.
    pub max_deflection: f64,
}

impl Envelope {
    /// No bounds: no step is checked.
    pub const UNBOUNDED: Envelope = Envelope {
        max_speed: f64::INFINITY,
        max_deflection: f64::INFINITY,
    };

    /// The first quantity of `p` beyond its bound, with the bound (a NaN
    /// is beyond any bound).
    pub fn breach(&self, p: Probe) -> Option<(Quantity, f64, f64)> {
        // Written so that a NaN is beyond.
        let within = |v: f64, bound: f64| v.abs() <= bound;
        if !within(p.omega, self.max_speed) {
            Some((Quantity::CrankSpeed, p.omega, self.max_speed))
        } else if !within(p.mid_defl, self.max_deflection) {
            Some((Quantity::MidDeflection, p.mid_defl, self.max_deflection))
        } else {
            None
        }
    }
}

/// What stands between the torque command and the crank shaft, asked
/// once per solver step: the torque on the shaft for `command` when the
/// crank turns at `omega()` (rad/s, the committed state's, at the start
/// of the step; evaluated only if asked for).
pub trait Shaft {
    /// The shaft torque, N·m.
    fn torque(&mut self, command: f64, omega: impl FnOnce() -> f64) -> f64;
}

/// An ideal shaft: the command acts at once and exactly.
#[derive(Debug, Clone, Copy, Default)]
pub struct Direct;

impl Shaft for Direct {
    #[inline]
    fn torque(&mut self, command: f64, _omega: impl FnOnce() -> f64) -> f64 {
        command
    }
}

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
    envelope: Envelope,
    /// Whether any bound of `envelope` is finite (else no step is checked).
    bounded: bool,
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
            envelope: Envelope::UNBOUNDED,
            bounded: false,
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

    /// Holds every step's result within `envelope` from now on (also
    /// across resets).
    pub fn set_envelope(&mut self, envelope: Envelope) {
        self.envelope = envelope;
        self.bounded = envelope != Envelope::UNBOUNDED;
    }

    /// The range every step is held within.
    pub fn envelope(&self) -> Envelope {
        self.envelope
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
    /// one after the last good step. [`StepError::OutOfRange`] at the
    /// first step that leaves the [`Envelope`]: that step is committed, and
    /// the state is the one it left.
    pub fn advance(&mut self, steps: u64, command: f64) -> Result<&State, StepError> {
        self.advance_through(steps, command, &mut Direct)
    }

    /// As [`Simulator::advance`], with the command reaching the crank
    /// through `shaft` at every step (a motor's lag, limits and friction:
    /// `rig::Actuator`). The output state's `torque_command` is `command`,
    /// its `torque` what the shaft applied at the last step (with the
    /// law's, where the source has one).
    ///
    /// # Errors
    /// As [`Simulator::advance`].
    pub fn advance_through(
        &mut self,
        steps: u64,
        command: f64,
        shaft: &mut impl Shaft,
    ) -> Result<&State, StepError> {
        if !command.is_finite() {
            self.counters.failures += 1;
            return Err(StepError::NonFiniteTorque(command));
        }
        let command = if self.takes_command { command } else { 0.0 };
        let mut result = Ok(());
        let mut done = 0;
        for _ in 0..steps {
            let time = (self.step + 1) as f64 * self.dt;
            let torque = if self.takes_command {
                let engine = &self.engine;
                shaft.torque(command, || engine.probe().omega)
            } else {
                0.0
            };
            if let Err(mut e) = self.engine.step(time, torque) {
                self.counters.failures += 1;
                // A step that failed commits nothing: the probe is the
                // last good step's.
                if let StepError::NotConverged {
                    past_small_strain, ..
                } = &mut e
                {
                    let (d, limit) = (
                        self.engine.probe().mid_defl.abs(),
                        self.config.deflection_limit(),
                    );
                    if d > limit {
                        *past_small_strain = Some((d, limit));
                    }
                }
                result = Err(e);
                break;
            }
            self.step += 1;
            self.counters.steps += 1;
            done += 1;
            if self.bounded {
                if let Some((quantity, value, bound)) = self.envelope.breach(self.engine.probe()) {
                    self.counters.failures += 1;
                    result = Err(StepError::OutOfRange {
                        time,
                        quantity,
                        value,
                        bound,
                    });
                    break;
                }
            }
        }
        if done > 0 {
            self.publish();
            self.state.torque_command = command;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's law spins the crank up from rest (KED). A speed bound
    /// between two steps' speeds stops `advance` at the first step beyond it,
    /// committed, and names the quantity, its value, the bound and the
    /// time; stepping one by one without the bound finds the same step.
    #[test]
    fn a_step_beyond_the_envelope_ends_advance_there() {
        let cfg = ModelConfig::paper_max_stiffness();
        let mut free = Simulator::new(&cfg).unwrap();
        let mut speeds = Vec::new();
        for _ in 0..20_000 {
            speeds.push(free.step(0.0).unwrap().omega);
        }
        // A bound halfway between the speeds of steps 12 344 and 12 345
        // (counted from 1); the first step beyond it.
        let bound = 0.5 * (speeds[12_343] + speeds[12_344]);
        let k = 1 + speeds.iter().position(|w| w.abs() > bound).unwrap();
        let mut sim = Simulator::new(&cfg).unwrap();
        sim.set_envelope(Envelope {
            max_speed: bound,
            max_deflection: f64::INFINITY,
        });
        let e = sim.advance(20_000, 0.0).unwrap_err();
        match e {
            StepError::OutOfRange {
                time,
                quantity,
                value,
                bound: b,
            } => {
                assert_eq!(quantity, Quantity::CrankSpeed);
                assert_eq!(value, speeds[k - 1]);
                assert_eq!(b, bound);
                assert_eq!(time, k as f64 * cfg.dt);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(sim.state().step, k as u64, "the step beyond is committed");
        assert_eq!(sim.state().omega, speeds[k - 1]);
        assert_eq!(sim.counters().failures, 1);
        let text = e.to_string();
        assert!(text.starts_with("crank speed "), "{text}");
    }

    /// The deflection bound: the first step whose |mid_defl| passes it,
    /// with the same bits as the outputs' mid_defl (the probe is the
    /// outputs' formula); an unbounded run is untouched.
    #[test]
    fn the_deflection_bound_uses_the_outputs_midspan_deflection() {
        for cfg in [
            ModelConfig::paper_max_stiffness(),
            ModelConfig::paper_max_stiffness()
                .edited(|r| r.formulation = crate::model::FormulationKind::Coupled)
                .unwrap(),
        ] {
            let mut free = Simulator::new(&cfg).unwrap();
            let mut defl = Vec::new();
            for _ in 0..3000 {
                defl.push(free.step(0.0).unwrap().mid_defl.abs());
            }
            let peak = defl.iter().cloned().fold(0.0, f64::max);
            let first = defl.iter().position(|&d| d > 0.5 * peak).unwrap();
            let mut sim = Simulator::new(&cfg).unwrap();
            sim.set_envelope(Envelope {
                max_speed: f64::INFINITY,
                max_deflection: 0.5 * peak,
            });
            let e = sim.advance(3000, 0.0).unwrap_err();
            let StepError::OutOfRange {
                quantity, value, ..
            } = e
            else {
                panic!("{e:?}")
            };
            assert_eq!(quantity, Quantity::MidDeflection);
            assert_eq!(value.abs(), defl[first]);
            assert_eq!(sim.state().step, first as u64 + 1);
            assert_eq!(sim.state().mid_defl.abs().to_bits(), defl[first].to_bits());
        }
    }
}
