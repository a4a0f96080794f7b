//! The formulations of the mechanism's dynamics, behind one seam.
//!
//! A formulation owns its model and state and advances by one solver step
//! Δt under a supplied torque; `sim::Simulator` (the layer above) is the facade that
//! counts steps and time, gates the torque command by the configured
//! source and fills the output [`State`]. Today's formulation is the
//! paper's kineto-elastodynamic one ([`ked`]); [`Engine`] is the closed set
//! the simulator dispatches to without allocation or dynamic calls.

pub mod config;
pub mod coupled;
pub mod ked;
pub mod state;
pub mod strength;

pub use config::{FormulationKind, InvalidConfig, LoadConfig, ModelConfig, RawModel, TorqueSource};
pub use state::{NodeDeflection, NodeInfo, State};

use crate::fem::band::NotPositiveDefinite;
use crate::fem::system::Rayleigh;
use crate::solver::modes::{Mode, ModesError};
use crate::solver::newmark::{Newmark, StepFailure};

/// Why a formulation could not be put in its initial state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StartError {
    /// The mass matrix at the initial configuration is not positive
    /// definite (impossible for a checked config; reported, not assumed).
    #[error("the initial mass matrix is not positive definite")]
    Mass(#[source] NotPositiveDefinite),
    /// `period_correction` at this step makes the mechanism's mass
    /// indefinite at some crank angle (checked at the start over a turn).
    #[error("period_correction at dt = {dt} s makes the mechanism's mass indefinite at crank angle {phi:.3} rad: take a smaller dt (the rod's bending mass is halved in the modes the step does not resolve, and they couple to the mechanism's rigid motion)")]
    PeriodCorrection {
        /// The step, s.
        dt: f64,
        /// The first crank angle where it is, rad.
        phi: f64,
    },
    /// A start state has the wrong number of values.
    #[error("a start state needs {expected} values per vector, not {got}")]
    Shape {
        /// One per elastic coordinate.
        expected: usize,
        /// What was given.
        got: usize,
    },
}

/// Why a step could not be taken. The formulation's state is unchanged.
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
    /// The step's result left the range the simulator was asked to keep
    /// it in ([`crate::sim::Envelope`]); the step is committed.
    #[error("{quantity} {} at t = {time} s is beyond ±{}", .quantity.show(*.value), .quantity.show(*.bound))]
    OutOfRange {
        /// Time of the step's end, s.
        time: f64,
        /// What left its range.
        quantity: Quantity,
        /// Its value (signed).
        value: f64,
        /// The bound its size passed.
        bound: f64,
    },
    /// The coupled step's Newton iteration used up its iterations without
    /// converging: its corrections grew, or what they left exceeds what
    /// the loosest tolerance accepts. The step is not committed.
    #[error("Newton's iteration did not converge at t = {time} s: after {iterations} iterations its last correction is {remaining:.1e} of the largest acceleration, their ratio from one iteration to the next {contraction:.3} (above 1 they grow); the step dt = {dt} s is too large for this motion: take a smaller dt{}", past_the_model(.past_small_strain))]
    NotConverged {
        /// Time of the failed step's end, s.
        time: f64,
        /// The step, s.
        dt: f64,
        /// Iterations taken.
        iterations: usize,
        /// The last measured contraction θ = ‖Δₖ‖/‖Δₖ₋₁‖ (≥ 1: growing).
        contraction: f64,
        /// The last correction's size relative to the stopping rule's scale.
        remaining: f64,
        /// Where the last good step was already past the small-strain
        /// bound: the rod's midspan deflection and the bound, m (set by
        /// [`crate::Simulator`], which holds the bound; None from the
        /// engine).
        past_small_strain: Option<(f64, f64)>,
    },
    /// The elastic solve failed.
    #[error("elastic solve failed at t = {time} s")]
    Elastic {
        /// Time of the failed step's end, s.
        time: f64,
        /// What failed.
        #[source]
        failure: StepFailure,
    },
}

/// [`StepError::NotConverged`]'s note of a motion past the small-strain
/// model, or nothing.
fn past_the_model(past: &Option<(f64, f64)>) -> String {
    past.map_or(String::new(), |(d, limit)| {
        format!(
            "; the rod's midspan deflection {:.3} mm is past the small-strain model's {:.3} mm (1 % of the rod)",
            d * 1e3,
            limit * 1e3
        )
    })
}

/// A quantity a step's result is held within.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// The crank speed φ̇, rad/s.
    CrankSpeed,
    /// The rod's midspan deflection from its chord A–B, m.
    MidDeflection,
}

impl Quantity {
    /// A value of the quantity with its unit, as messages print it.
    pub fn show(self, v: f64) -> String {
        match self {
            Quantity::CrankSpeed => format!("{v:.1} rad/s"),
            Quantity::MidDeflection => format!("{:.3} mm", v * 1e3),
        }
    }
}

impl std::fmt::Display for Quantity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Quantity::CrankSpeed => "crank speed",
            Quantity::MidDeflection => "rod midspan deflection",
        })
    }
}

/// The outputs of a committed state that are checked after every step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Probe {
    /// The crank speed φ̇, rad/s (as [`State::omega`]).
    pub omega: f64,
    /// The rod's midspan deflection from its chord, m (as
    /// [`State::mid_defl`], the same bits).
    pub mid_defl: f64,
}

/// What every formulation provides to the simulator.
pub trait Formulation {
    /// Back to the configured initial state, with no supplied torque.
    ///
    /// # Errors
    /// [`StartError`] if the initial state cannot be set up.
    fn reset(&mut self) -> Result<(), StartError>;

    /// One step Δt ending at `time`, under the supplied torque `command`
    /// (N·m; zero when the torque source takes no commands). Commits the
    /// new state on success and keeps the old one on failure.
    ///
    /// # Errors
    /// [`StepError`].
    fn step(&mut self, time: f64, command: f64) -> Result<(), StepError>;

    /// Writes the outputs of the committed state into `out` (all fields
    /// but `step` and `time`, which the simulator keeps).
    fn fill(&self, out: &mut State);

    /// The committed state's crank speed and midspan deflection, without
    /// the rest of the outputs.
    fn probe(&self) -> Probe;

    /// Names of the elastic DOFs, in the order of [`State::elastic`].
    fn dof_names(&self) -> &[String];

    /// The nodes of [`State::nodes`].
    fn node_info(&self) -> &[NodeInfo];
}

/// The formulations the simulator can run.
#[derive(Debug, Clone)]
pub enum Engine {
    /// The paper's one-way kineto-elastodynamic model.
    Ked(Box<ked::Ked>),
    /// Rigid and elastic motion solved together.
    Coupled(Box<coupled::Coupled>),
}

impl Engine {
    /// The formulation a config asks for, at its initial state.
    ///
    /// # Errors
    /// [`StartError`] if it cannot be started.
    pub fn new(config: &ModelConfig) -> Result<Self, StartError> {
        Ok(match config.formulation {
            FormulationKind::Ked => Engine::Ked(Box::new(ked::Ked::new(config)?)),
            FormulationKind::Coupled => Engine::Coupled(Box::new(coupled::Coupled::new(config)?)),
        })
    }

    fn get(&self) -> &dyn Formulation {
        match self {
            Engine::Ked(k) => &**k,
            Engine::Coupled(c) => &**c,
        }
    }
}

// Static dispatch: each arm calls the formulation's method directly.
impl Formulation for Engine {
    fn reset(&mut self) -> Result<(), StartError> {
        match self {
            Engine::Ked(k) => k.reset(),
            Engine::Coupled(c) => c.reset(),
        }
    }

    #[inline]
    fn step(&mut self, time: f64, command: f64) -> Result<(), StepError> {
        match self {
            Engine::Ked(k) => k.step(time, command),
            Engine::Coupled(c) => c.step(time, command),
        }
    }

    fn fill(&self, out: &mut State) {
        self.get().fill(out)
    }

    #[inline]
    fn probe(&self) -> Probe {
        match self {
            Engine::Ked(k) => k.probe(),
            Engine::Coupled(c) => c.probe(),
        }
    }

    fn dof_names(&self) -> &[String] {
        self.get().dof_names()
    }

    fn node_info(&self) -> &[NodeInfo] {
        self.get().node_info()
    }
}

/// Natural modes of a mechanism frozen at one crank angle, with what the
/// analysis left out.
#[derive(Debug, Clone, PartialEq)]
pub struct ModalAnalysis {
    /// The elastic modes, lowest first.
    pub modes: Vec<Mode>,
    /// Rigid-body (zero-frequency) modes found and dropped from `modes`.
    pub rigid_modes_dropped: usize,
    /// The damping that gives each mode its damping ratio.
    pub damping: Rayleigh,
    /// Names of the coordinates of the mode shapes.
    pub dof_names: Vec<String>,
}

/// The fewest solver steps per period of the first elastic mode that the
/// step size guard accepts without a warning for the trapezoidal rule: at
/// 20, its period elongation, wh / (2 atan(wh/2)) − 1 ≈ (ω·dt)²/12, is
/// 0.82 % (Newmark's average-acceleration rule has no amplitude error,
/// only this one). The guard holds every scheme to that error: with
/// generalized-α (larger error) at fewer steps, with the period
/// correction (smaller) at more.
pub const MIN_STEPS_PER_PERIOD: f64 = 20.0;

/// How well `dt` resolves the first elastic mode at φ = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resolution {
    /// The first mode's frequency, Hz.
    pub f1_hz: f64,
    /// Solver steps per its period, 1 / (f₁·dt).
    pub steps_per_period: f64,
    /// The configured rule's relative period elongation there,
    /// T_Δt/T − 1 ([`Newmark::period_elongation`], of the mode's
    /// corrected mass where `period_correction` is on).
    pub period_error: f64,
    /// The largest step that keeps `period_error` within the trapezoidal
    /// rule's at [`MIN_STEPS_PER_PERIOD`], s.
    pub max_dt: f64,
    /// Whether the period correction is on (the warning says so).
    pub corrected: bool,
    /// The rule (the warning names generalized-α).
    pub scheme: Newmark,
}

impl Resolution {
    /// The rule's period elongation at ωΔt = `wh`.
    fn elongation(scheme: Newmark, corrected: bool, wh: f64) -> f64 {
        if corrected {
            // The mode's corrected mass m′: stepped as ωΔt/√m′, its
            // period compared with the true one.
            let m = crate::solver::period::mass_factor(wh);
            let we = wh / m.sqrt();
            (1.0 + scheme.period_elongation(we)) * wh / we - 1.0
        } else {
            scheme.period_elongation(wh)
        }
    }

    /// The resolution of a first mode of `f1_hz` at step `dt` by `scheme`,
    /// with or without the period correction.
    pub fn new(f1_hz: f64, dt: f64, scheme: Newmark, corrected: bool) -> Self {
        let limit = Self::limit();
        let at = |wh: f64| Self::elongation(scheme, corrected, wh);
        // The largest ωΔt within the limit, by bisection: every rule's
        // error grows with ωΔt up to 3 (`model::tests`).
        let (mut lo, mut hi) = (1e-3, 3.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if at(mid) <= limit {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let w = std::f64::consts::TAU * f1_hz;
        Resolution {
            f1_hz,
            steps_per_period: 1.0 / (f1_hz * dt),
            period_error: at(w * dt),
            max_dt: lo / w,
            corrected,
            scheme,
        }
    }

    /// The trapezoidal rule's period elongation at
    /// [`MIN_STEPS_PER_PERIOD`]: the most the guard accepts.
    pub fn limit() -> f64 {
        Newmark::AVERAGE_ACCELERATION
            .period_elongation(std::f64::consts::TAU / MIN_STEPS_PER_PERIOD)
    }

    /// Whether the step is coarser than the guard allows.
    pub fn is_coarse(&self) -> bool {
        // NaN (no oscillating pair: the mode is not resolved at all) is
        // coarse too.
        self.period_error.is_nan() || self.period_error > Self::limit()
    }

    /// The guard's warning for a step `dt`, if it is too coarse.
    pub fn warning(&self, dt: f64) -> Option<String> {
        self.is_coarse().then(|| {
            // The trapezoidal rule's limit is its 20 steps; another
            // rule's is its error against the trapezoidal one's there.
            let other = if self.corrected {
                Some("the period correction")
            } else if !self.scheme.is_plain() {
                Some("generalized-α")
            } else {
                None
            };
            let rule = match other {
                Some(name) => format!(
                    ": with {name} its period comes out {:.2} % long, more than the trapezoidal \
                     rule's at {MIN_STEPS_PER_PERIOD} steps",
                    100.0 * self.period_error
                ),
                None => format!(
                    ", fewer than {MIN_STEPS_PER_PERIOD}: its period comes out {:.2} % long",
                    100.0 * self.period_error
                ),
            };
            format!(
                "dt = {dt:e} s resolves the first elastic mode ({:.2} Hz at φ = 0) with {:.1} steps \
                 per period{rule}, and the deflections lose accuracy; a dt of at most {:.2e} s \
                 resolves it",
                self.f1_hz, self.steps_per_period, self.max_dt
            )
        })
    }
}

/// How well the configured step resolves the first elastic mode (at φ = 0),
/// by the configured rule (spectral radius, period correction).
///
/// # Errors
/// [`ModesError`] if the modal analysis fails or finds no elastic mode.
pub fn first_mode_resolution(config: &ModelConfig) -> Result<Resolution, ModesError> {
    let f1_hz = modal_analysis(config, 0.0)?
        .modes
        .first()
        .map(|m| m.frequency_hz)
        .ok_or(ModesError::NoElasticMode)?;
    Ok(Resolution::new(
        f1_hz,
        config.dt,
        config.scheme(),
        config.period_correction(),
    ))
}

/// The natural modes of the configured formulation at crank angle `phi`.
///
/// # Errors
/// [`ModesError`] if the frozen system is not a valid eigenproblem.
pub fn modal_analysis(config: &ModelConfig, phi: f64) -> Result<ModalAnalysis, ModesError> {
    if config.formulation == FormulationKind::Coupled {
        return coupled::Coupled::modes(config, phi);
    }
    let model = ked::KedModel::new(config);
    Ok(ModalAnalysis {
        modes: model.modes(phi)?,
        rigid_modes_dropped: 0,
        damping: model.damping(),
        dof_names: model.mesh().dof_names().to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::{Resolution, MIN_STEPS_PER_PERIOD};
    use crate::solver::newmark::Newmark;

    /// The step size guard. The trapezoidal rule is warned about below 20
    /// steps per period, as before the guard knew other rules. With the
    /// period correction, the error is the corrected mode's, written out
    /// here: mass m′ = ((ωΔt/2)/tan(ωΔt/2))², at least ½, stepped as
    /// ωΔt/√m′ by the trapezoidal rule. At the work-precision bench's
    /// first mode (262.69 Hz at φ = 0) and 1/3000 s (11.4 steps a period)
    /// the factor is above its floor and the error nought to rounding;
    /// past the floor (ωΔt 1.82) it grows, and the guard's limit comes at
    /// ωΔt = 1.853 (3.4 steps a period), almost six times the plain
    /// rule's step. Generalized-α at ρ∞ = 0.8 has the larger error, so it
    /// allows a smaller one. Every rule's error grows with ωΔt over the
    /// bisection's range (the corrected one's from nought past the
    /// floor), so the largest step it finds is the only crossing of the
    /// limit.
    #[test]
    fn the_guard_holds_every_rule_to_the_trapezoidal_error_at_20_steps() {
        let f1 = 262.69;
        let plain = Newmark::AVERAGE_ACCELERATION;
        let at = |steps: f64, scheme, corrected| {
            Resolution::new(f1, 1.0 / (steps * f1), scheme, corrected)
        };
        assert!(at(MIN_STEPS_PER_PERIOD - 0.01, plain, false).is_coarse());
        assert!(!at(MIN_STEPS_PER_PERIOD + 0.01, plain, false).is_coarse());
        let fine = at(MIN_STEPS_PER_PERIOD, plain, false);
        assert!((fine.max_dt * f1 * MIN_STEPS_PER_PERIOD - 1.0).abs() < 1e-9);

        let tau = std::f64::consts::TAU;
        let dt = 1.0 / 3000.0;
        let c = Resolution::new(f1, dt, plain, true);
        assert!(c.period_error.abs() < 1e-12, "{}", c.period_error);
        assert!(!c.is_coarse() && c.warning(dt).is_none());
        // Past the floor: ω′ = √2 ω, and the period is ωΔt / (2 atan(ωΔt/√2)).
        let wh = 1.84;
        let held = Resolution::new(f1, wh / (tau * f1), plain, true);
        let want = wh / (2.0 * (wh / 2f64.sqrt()).atan()) - 1.0;
        assert!(
            want > 0.0 && (held.period_error - want).abs() < 1e-12,
            "{} against {want}",
            held.period_error
        );
        let limit = c.max_dt * tau * f1;
        assert!((1.852..1.854).contains(&limit), "ωΔt {limit}");
        assert!(
            c.max_dt > 5.0 * fine.max_dt,
            "{} against {}",
            c.max_dt,
            fine.max_dt
        );
        let past = Resolution::new(f1, 1.01 * c.max_dt, plain, true);
        let warned = past.warning(1.01 * c.max_dt).expect("past its limit");
        assert!(warned.contains("with the period correction"), "{warned}");

        let alpha = Newmark::generalized_alpha(0.8);
        let g = at(MIN_STEPS_PER_PERIOD + 0.01, alpha, false);
        assert!(g.is_coarse() && g.max_dt < fine.max_dt, "{g:?}");
        let warned = g
            .warning(1.0 / ((MIN_STEPS_PER_PERIOD + 0.01) * f1))
            .expect("coarse");
        assert!(
            warned.contains("with generalized-α its period") && !warned.contains("fewer than"),
            "{warned}"
        );

        for (scheme, corrected) in [
            (plain, false),
            (plain, true),
            (alpha, false),
            (Newmark::generalized_alpha(0.5), false),
        ] {
            let mut last = 0.0;
            for k in 1..=300 {
                let wh = 0.01 * f64::from(k);
                let e = Resolution::elongation(scheme, corrected, wh);
                // Corrected, nought to rounding up to the floor.
                let rising = if corrected && wh <= 1.82 {
                    e.abs() < 1e-12
                } else {
                    e > last
                };
                assert!(
                    rising,
                    "{scheme:?}, corrected {corrected}: {e} at ωΔt {wh} after {last}"
                );
                last = e;
            }
        }
    }
}
