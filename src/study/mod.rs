//! Studies on top of the simulator: the paper's Table 1 recomputed
//! ([`paper`]), single runs summarised (here), Monte-Carlo sampling of
//! the rod's tolerance band ([`tolerance`]), and the rod's stability over
//! crank speed ([`stability`]). No I/O: the command line
//! writes the files.

pub mod paper;
pub mod shard;
pub mod stability;
pub mod tolerance;

use crate::model::{modal_analysis, ModelConfig, StartError, State, StepError};
use crate::sim::Simulator;
use crate::solver::modes::ModesError;

/// What one run produced, beyond its trace.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RunSummary {
    /// Steps taken.
    pub steps: u64,
    /// Largest |mid_defl| over every step, m.
    pub peak_mid_defl: f64,
    /// Time of that peak, s.
    pub t_peak: f64,
    /// Signed mid_defl at the peak, m.
    pub mid_defl_at_peak: f64,
    /// Crank speed at the end, rad/s.
    pub omega_end: f64,
    /// Largest crank speed, rad/s.
    pub omega_max: f64,
    /// Crank angle at the end, rad.
    pub phi_end: f64,
}

/// Why a study run failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// The simulator could not start.
    #[error("cannot start the simulator")]
    Start(#[from] StartError),
    /// A step failed.
    #[error("the solver failed")]
    Step(#[from] StepError),
}

/// Runs `steps` steps from the initial state with zero supplied torque,
/// calling `each` after every step (and once for the initial state).
///
/// # Errors
/// [`RunError`] if the simulator cannot start or a step fails.
pub fn run(
    config: &ModelConfig,
    steps: u64,
    mut each: impl FnMut(&State),
) -> Result<RunSummary, RunError> {
    let mut sim = Simulator::new(config)?;
    each(sim.state());
    let mut out = RunSummary {
        steps,
        peak_mid_defl: 0.0,
        t_peak: 0.0,
        mid_defl_at_peak: 0.0,
        omega_end: sim.state().omega,
        omega_max: sim.state().omega.abs(),
        phi_end: sim.state().phi,
    };
    for _ in 0..steps {
        let s = sim.step(0.0)?;
        if s.mid_defl.abs() > out.peak_mid_defl {
            out.peak_mid_defl = s.mid_defl.abs();
            out.t_peak = s.time;
            out.mid_defl_at_peak = s.mid_defl;
        }
        out.omega_max = out.omega_max.max(s.omega.abs());
        out.omega_end = s.omega;
        out.phi_end = s.phi;
        each(s);
    }
    Ok(out)
}

/// The first natural frequency (Hz) of a config's mechanism at φ = 0.
///
/// # Errors
/// If the modal analysis fails.
pub fn first_frequency(config: &ModelConfig) -> Result<f64, ModesError> {
    let modes = modal_analysis(config, 0.0)?.modes;
    modes
        .first()
        .map(|m| m.frequency_hz)
        .ok_or(ModesError::NoElasticMode)
}

#[cfg(test)]
mod tests {
    use super::tolerance::*;
    use super::*;
    use crate::section::Tube;
    use crate::study::paper::paper_rod_spec;

    /// The first mode is the rod's bending mode, f₁ ∝ √(EI/ρA) ∝ √(D² + d²)
    /// for a tube, so ∂f₁/∂D = f₁·D/(D² + d²) and ∂f₁/∂d = f₁·d/(D² + d²)
    /// (10.7 and 6.7 Hz/mm at Ø16/Ø10). The mechanism's sensitivities from
    /// sampling the band must agree within 3 % (the rod is not exactly
    /// pinned-pinned: the crank and the slider mass shift f₁ by 0.3 %).
    #[test]
    fn first_frequency_sensitivity_follows_beam_theory() {
        let spec = paper_rod_spec();
        let draws = draw_tubes(&spec, 0..30, 5, Distribution::Uniform).unwrap();
        let base = ModelConfig::paper_max_stiffness();
        let f1: Vec<f64> = draws
            .iter()
            .map(|d| {
                let tube = Tube::new(d.outer_mm, d.inner_mm).unwrap();
                first_frequency(&with_rod_tube(&base, &tube).unwrap()).unwrap()
            })
            .collect();
        let fit = sensitivity(&draws, &f1).unwrap();
        let f = first_frequency(&base).unwrap();
        let (dd, di) = (16.0, 10.0);
        let (want_o, want_i) = (f * dd / (dd * dd + di * di), f * di / (dd * dd + di * di));
        assert!(
            (fit.outer - want_o).abs() < 0.03 * want_o,
            "{fit:?} vs {want_o}"
        );
        assert!(
            (fit.inner - want_i).abs() < 0.03 * want_i,
            "{fit:?} vs {want_i}"
        );
        assert!(fit.r2 > 0.999, "{fit:?}");
    }
}
