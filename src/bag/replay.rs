//! Replaying a bag: the torque commands the node applied, tick by tick
//! (each recorded mechanism_state carries the command applied during its
//! tick), run through a fresh simulator; every recorded state is compared
//! bit for bit with the re-computed one.

use super::{decode, BagContents};
use crate::config::Config;
use crate::ros::msgs::MechanismState;
use crate::sim::Simulator;

/// Where replay and recording first differ.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    /// Simulation time of the state, s.
    pub time: f64,
    /// Which quantity.
    pub quantity: String,
    /// The recorded value.
    pub recorded: f64,
    /// The replayed value.
    pub replayed: f64,
}

/// The outcome of a replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Recorded states compared.
    pub states: usize,
    /// Resets found in the recording (replayed as resets).
    pub resets: usize,
    /// The first difference, if any.
    pub divergence: Option<Divergence>,
}

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// No mechanism_state messages.
    #[error("the bag holds no flexcrank_msgs/msg/MechanismState messages to replay")]
    NoStates,
    /// A message did not decode.
    #[error("mechanism_state message {index} does not decode: {message}")]
    Decode {
        /// Its position.
        index: usize,
        /// Why.
        message: String,
    },
    /// The simulator failed.
    #[error("{0}")]
    Sim(String),
}

/// Replays `bag` with `config`.
///
/// # Errors
/// [`ReplayError`] if there is nothing to replay or it cannot be decoded.
pub fn replay(bag: &BagContents, config: &Config) -> Result<ReplayReport, ReplayError> {
    let mut sim = Simulator::new(config).map_err(|e| ReplayError::Sim(e.to_string()))?;
    let mut states = 0;
    let mut resets = 0;
    for (index, m) in bag
        .messages
        .iter()
        .filter(|m| m.ty == "flexcrank_msgs/msg/MechanismState")
        .enumerate()
    {
        let rec: MechanismState =
            decode(&m.data).map_err(|message| ReplayError::Decode { index, message })?;
        if rec.solver_status != MechanismState::STATUS_RUNNING {
            // A tripped or paused state does not advance.
            continue;
        }
        if rec.step < sim.state().step {
            sim.reset().map_err(|e| ReplayError::Sim(e.to_string()))?;
            resets += 1;
        }
        let steps = rec.step - sim.state().step;
        if let Err(e) = sim.advance(steps, rec.torque_command) {
            return Err(ReplayError::Sim(format!(
                "at step {}: {e}",
                sim.state().step + 1
            )));
        }
        states += 1;
        let s = sim.state();
        let mut pairs = vec![
            ("crank_angle".to_string(), rec.crank_angle, s.phi),
            ("crank_speed".to_string(), rec.crank_speed, s.omega),
            (
                "crank_acceleration".to_string(),
                rec.crank_acceleration,
                s.alpha,
            ),
            ("rod_angle".to_string(), rec.rod_angle, s.psi),
            (
                "slider_position".to_string(),
                rec.slider_position,
                s.slider_x,
            ),
            ("torque".to_string(), rec.torque, s.torque),
            ("mid_defl".to_string(), rec.mid_defl, s.mid_defl),
        ];
        for (i, (a, b)) in rec.dof_values.iter().zip(&s.elastic).enumerate() {
            let name = rec
                .dof_names
                .get(i)
                .cloned()
                .unwrap_or_else(|| format!("dof {i}"));
            pairs.push((name, *a, *b));
        }
        if rec.dof_values.len() != s.elastic.len() {
            pairs.push((
                "number of elastic DOFs".into(),
                rec.dof_values.len() as f64,
                s.elastic.len() as f64,
            ));
        }
        if let Some((q, a, b)) = pairs
            .into_iter()
            .find(|(_, a, b)| a.to_bits() != b.to_bits())
        {
            return Ok(ReplayReport {
                states,
                resets,
                divergence: Some(Divergence {
                    time: rec.header.stamp.seconds(),
                    quantity: q,
                    recorded: a,
                    replayed: b,
                }),
            });
        }
    }
    if states == 0 {
        return Err(ReplayError::NoStates);
    }
    Ok(ReplayReport {
        states,
        resets,
        divergence: None,
    })
}
