//! Replaying a bag: the torque commands the node applied, tick by tick
//! (each recorded mechanism_state carries the command applied during its
//! tick), run through a fresh simulator; every recorded state is compared
//! bit for bit with the re-computed one. A use of the simulator, the bag
//! reader and the messages, so it sits above all three.

use crate::bag::{BagError, BagReader};
use crate::model::strength::Strength;
use crate::ros::msgs::{decode, CdrError, MechanismState};
use crate::sim::{ModelConfig, Simulator, StartError, StepError};

/// The message type replay reads.
pub const STATE_TYPE: &str = "flexcrank_msgs/msg/MechanismState";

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
    /// Recorded states compared (identical ones, plus the divergent one).
    pub states: usize,
    /// Resets found in the recording (replayed as resets).
    pub resets: usize,
    /// The first difference, if any.
    pub divergence: Option<Divergence>,
}

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The bag cannot be read.
    #[error("cannot read the bag")]
    Bag(#[from] BagError),
    /// No mechanism_state messages.
    #[error("the bag holds no {STATE_TYPE} messages to replay")]
    NoStates,
    /// A message did not decode.
    #[error("mechanism_state message {index} does not decode")]
    Decode {
        /// Its position among the states.
        index: usize,
        /// Why.
        #[source]
        source: CdrError,
    },
    /// The simulator cannot start.
    #[error("cannot start the simulator")]
    Start(#[from] StartError),
    /// The simulator failed on a recorded command.
    #[error("the solver failed at step {step}")]
    Step {
        /// The step that failed.
        step: u64,
        /// Why.
        #[source]
        source: StepError,
    },
}

/// Replays the bag read by `bag` with `config`.
///
/// # Errors
/// [`ReplayError`] if there is nothing to replay, it cannot be read or
/// decoded, or the solver fails.
pub fn replay(bag: BagReader, config: &ModelConfig) -> Result<ReplayReport, ReplayError> {
    let mut sim = Simulator::new(config)?;
    let strength = Strength::new(sim.config(), sim.node_info());
    let mut states = 0;
    let mut resets = 0;
    let mut bag = bag;
    while let Some(m) = bag.next() {
        let m = m?;
        if bag.topics()[m.topic].ty != STATE_TYPE {
            continue;
        }
        let index = states;
        let rec = decode_state(&m.data).map_err(|source| ReplayError::Decode { index, source })?;
        if rec.solver_status != MechanismState::STATUS_RUNNING {
            // A tripped or paused state does not advance.
            continue;
        }
        if rec.step < sim.state().step {
            sim.reset()?;
            resets += 1;
        }
        let steps = rec.step - sim.state().step;
        if let Err(source) = sim.advance(steps, rec.torque_command) {
            return Err(ReplayError::Step {
                step: sim.state().step + 1,
                source,
            });
        }
        states += 1;
        if let Some(divergence) = compare(&rec, &sim, &strength) {
            return Ok(ReplayReport {
                states,
                resets,
                divergence: Some(divergence),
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

/// A recorded MechanismState. A bag of flexcrank 0.1 holds them without
/// the trailing `yield_margin`; such a sample decodes with that field's
/// bytes taken as all ones, a NaN whatever the alignment padding before
/// it (up to 7 bytes), which `compare` passes over.
fn decode_state(data: &[u8]) -> Result<MechanismState, CdrError> {
    decode(data).or_else(|e| {
        let mut padded = data.to_vec();
        padded.extend_from_slice(&[0xff; 16]);
        decode::<MechanismState>(&padded)
            .ok()
            .filter(|m| m.yield_margin.is_nan())
            .ok_or(e)
    })
}

/// The first quantity whose bits differ between a recorded state and the
/// simulator's.
fn compare(rec: &MechanismState, sim: &Simulator, strength: &Strength) -> Option<Divergence> {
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
    // Recorded since flexcrank 0.2 (NaN in an older bag).
    if !rec.yield_margin.is_nan() {
        pairs.push((
            "yield_margin".to_string(),
            rec.yield_margin,
            strength.peak(s).margin(),
        ));
    }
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
    pairs
        .into_iter()
        .find(|(_, a, b)| a.to_bits() != b.to_bits())
        .map(|(quantity, recorded, replayed)| Divergence {
            time: rec.header.stamp.seconds(),
            quantity,
            recorded,
            replayed,
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::encode;

    /// A sample of flexcrank 0.1's MechanismState ends at
    /// `status_message`: it is the new layout's bytes less the trailing
    /// yield_margin (8 bytes) and less the alignment padding before it
    /// (zeros). Every such cut, for strings that leave each padding from 0
    /// to 7 bytes, decodes to the same fields with a NaN margin; the new
    /// layout decodes as it is; a cut into the string does not decode.
    #[test]
    fn a_state_without_the_yield_margin_still_decodes() {
        for message in ["", "a", "ab", "abc", "abcd", "abcde", "abcdef", "abcdefg"] {
            let m = MechanismState {
                step: 7,
                crank_speed: 12.5,
                dof_names: vec!["u2".into()],
                dof_values: vec![1e-6],
                status_message: message.into(),
                yield_margin: 0.75,
                ..MechanismState::default()
            };
            let bytes = encode(&m).unwrap();
            assert_eq!(decode_state(&bytes).unwrap(), m);
            let margin_at = bytes.len() - 8;
            // The padding: zeros before the margin, short of the string's
            // own terminating zero (the last of the run, kept).
            let zeros = bytes[..margin_at]
                .iter()
                .rev()
                .take_while(|&&b| b == 0)
                .count();
            let padding = zeros.saturating_sub(1).min(7);
            for cut in 0..=padding {
                let got = decode_state(&bytes[..margin_at - cut]).unwrap();
                assert!(got.yield_margin.is_nan(), "{message:?}, cut {cut}");
                let restored = MechanismState {
                    yield_margin: m.yield_margin,
                    ..got
                };
                assert_eq!(restored, m, "{message:?}, cut {cut}");
            }
            assert!(
                decode_state(&bytes[..margin_at - padding - 2]).is_err(),
                "{message:?}"
            );
        }
    }
}
