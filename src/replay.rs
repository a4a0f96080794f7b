//! Replaying a bag: the torque commands the node applied, tick by tick
//! (each recorded mechanism_state carries the command applied during its
//! tick), and the rig faults injected over its service (rig_faults), run
//! through a fresh simulator and rig; every recorded state, and every
//! recorded reading of the rig's instruments (joint_states' crank joint,
//! strain_gauge), is compared bit for bit with the re-computed one. A use
//! of the simulator, the rig, the bag reader and the messages, so it sits
//! above them.

use crate::bag::{BagError, BagReader};
use crate::model::strength::Strength;
use crate::rig::{Channel, Fault, FaultError, Kind, Measurement, Rig};
use crate::ros::msgs::{decode, CdrError, JointState, MechanismState, RigFault, StrainGauge};
use crate::ros::params::Params;
use crate::sim::{Simulator, StartError, StepError};

/// The message type replay reads.
pub const STATE_TYPE: &str = "flexcrank_msgs/msg/MechanismState";
/// The rig's fault events.
pub const FAULT_TYPE: &str = "flexcrank_msgs/msg/RigFault";
/// The strain gauge's readings.
pub const GAUGE_TYPE: &str = "flexcrank_msgs/msg/StrainGauge";
/// joint_states' type (joint_commands has it too: told apart by name).
pub const JOINT_TYPE: &str = "sensor_msgs/msg/JointState";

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
    /// Recorded instrument readings compared (joint_states, strain_gauge).
    pub readings: usize,
    /// Injected faults and clears replayed.
    pub faults: usize,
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
    #[error("{topic} message {index} does not decode")]
    Decode {
        /// Its topic.
        topic: String,
        /// Its position among the messages of the bag.
        index: usize,
        /// Why.
        #[source]
        source: CdrError,
    },
    /// A recorded state contradicts itself or the run (a damaged bag
    /// whose checksums did not catch it).
    #[error("mechanism_state message {index} is not a state of this run: {why}")]
    Inconsistent {
        /// Its position among the messages of the bag.
        index: usize,
        /// What is wrong.
        why: String,
    },
    /// A recorded fault is not one the rig knows.
    #[error("rig_faults message {index} is not a valid fault")]
    Fault {
        /// Its position among the messages of the bag.
        index: usize,
        /// Why.
        #[source]
        source: FaultError,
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

/// The readings recorded for the tick being replayed.
#[derive(Default)]
struct Recorded {
    joints: Option<JointState>,
    gauge: Option<StrainGauge>,
}

/// Replays the bag read by `bag` with `params` (the model, the rig, and
/// the node's tick).
///
/// # Errors
/// [`ReplayError`] if there is nothing to replay, it cannot be read or
/// decoded, or the solver fails.
pub fn replay(bag: BagReader, params: &Params) -> Result<ReplayReport, ReplayError> {
    let mut sim = Simulator::new(&params.model)?;
    let per_tick = params.node.steps_per_tick();
    let mut rig = Rig::new(&params.rig, &sim, per_tick as f64 * sim.dt());
    let strength = Strength::new(sim.config(), sim.node_info());
    let mut report = ReplayReport {
        states: 0,
        resets: 0,
        readings: 0,
        faults: 0,
        divergence: None,
    };
    let mut recorded = Recorded::default();
    let mut bag = bag;
    let mut index = 0;
    while let Some(m) = bag.next() {
        let m = m?;
        index += 1;
        let topic = &bag.topics()[m.topic];
        let fail = |source| ReplayError::Decode {
            topic: topic.name.clone(),
            index: index - 1,
            source,
        };
        match topic.ty.as_str() {
            FAULT_TYPE => {
                let f: RigFault = decode(&m.data).map_err(fail)?;
                if replay_fault(&mut rig, &f).map_err(|source| ReplayError::Fault {
                    index: index - 1,
                    source,
                })? {
                    report.faults += 1;
                }
                continue;
            }
            JOINT_TYPE if topic.name.rsplit('/').next() == Some("joint_states") => {
                recorded.joints = Some(decode(&m.data).map_err(fail)?);
                continue;
            }
            GAUGE_TYPE => {
                recorded.gauge = Some(decode(&m.data).map_err(fail)?);
                continue;
            }
            STATE_TYPE => {}
            _ => continue,
        }
        let rec = decode_state(&m.data).map_err(fail)?;
        check_state(&rec, &sim).map_err(|why| ReplayError::Inconsistent {
            index: index - 1,
            why,
        })?;
        if rec.solver_status != MechanismState::STATUS_RUNNING {
            // A tripped or paused state does not advance.
            continue;
        }
        // Every running state advances at least a step, so one that does
        // not follows a reset (also a reset after the first tick).
        if rec.step <= sim.state().step {
            sim.reset()?;
            rig.reset(sim.state());
            report.resets += 1;
        }
        // Tick by tick, as the node ran (the rig measures at each).
        while sim.state().step < rec.step {
            let steps = per_tick.min(rec.step - sim.state().step);
            let failed = match rig.advance(&mut sim, steps, rec.torque_command) {
                Ok(st) => {
                    rig.measure(st);
                    None
                }
                Err(source) => Some(source),
            };
            if let Some(source) = failed {
                return Err(ReplayError::Step {
                    step: sim.state().step + 1,
                    source,
                });
            }
        }
        report.states += 1;
        let seen = std::mem::take(&mut recorded);
        let divergence = compare(&rec, &sim, &strength)
            .or_else(|| compare_readings(&rec, &seen, rig.measurement(), &mut report.readings));
        if divergence.is_some() {
            report.divergence = divergence;
            return Ok(report);
        }
    }
    if report.states == 0 {
        return Err(ReplayError::NoStates);
    }
    Ok(report)
}

/// The most solver steps between two recorded states: 100 s of simulated
/// time at 10 µs. The node publishes every tick (a snapshot it drops in
/// real time is a tick or a few); a larger jump is a damaged step count,
/// which replay would otherwise spend hours computing.
const MAX_JUMP: u64 = 10_000_000;

/// Whether a recorded state is one the replay can reach: its stamp is its
/// step's time (to the stamp's nanosecond) and it is not far ahead.
fn check_state(rec: &MechanismState, sim: &Simulator) -> Result<(), String> {
    let t = rec.step as f64 * sim.dt();
    let stamp = rec.header.stamp.seconds();
    // Written so that a NaN stamp fails too.
    let close = (stamp - t).abs() <= 1e-6;
    if !close {
        return Err(format!(
            "its stamp {stamp} s is not the time of its step {} ({t} s)",
            rec.step
        ));
    }
    let now = sim.state().step;
    if rec.step > now && rec.step - now > MAX_JUMP {
        return Err(format!(
            "its step {} is {} steps past the last state's {now} (more than {MAX_JUMP})",
            rec.step,
            rec.step - now
        ));
    }
    Ok(())
}

/// Re-applies a recorded fault event where it came from the service (the
/// schedule's come from the config): a start is injected, a clear
/// repeated, for the next tick, as the node did. Whether it did anything.
fn replay_fault(rig: &mut Rig, f: &RigFault) -> Result<bool, FaultError> {
    if f.origin != RigFault::ORIGIN_SERVICE && !f.cleared {
        return Ok(false);
    }
    if f.active {
        let duration = (f.duration > 0.0).then_some(f.duration);
        let value = Kind::parse(&f.kind)
            .is_some_and(Kind::takes_value)
            .then_some(f.value);
        let fault = Fault::new(&f.channel, &f.kind, 0.0, duration, value)?;
        // The node had room for it, so has the replay.
        let _ = rig.inject(fault);
        Ok(true)
    } else if f.cleared {
        rig.clear(Some(Channel::named(&f.channel)?));
        Ok(true)
    } else {
        Ok(false)
    }
}

/// The first recorded instrument reading of this tick (stamped as its
/// state) whose bits differ from the replayed rig's.
fn compare_readings(
    rec: &MechanismState,
    seen: &Recorded,
    m: &Measurement,
    count: &mut usize,
) -> Option<Divergence> {
    let time = rec.header.stamp.seconds();
    let at = |q: &str, recorded: f64, replayed: f64| Divergence {
        time,
        quantity: q.to_string(),
        recorded,
        replayed,
    };
    let mut pairs = Vec::new();
    if let Some(js) = seen
        .joints
        .as_ref()
        .filter(|j| j.header.stamp == rec.header.stamp)
    {
        *count += 1;
        let Some(e) = &m.encoder else {
            return Some(at(
                "joint_states published during an encoder dropout",
                1.0,
                0.0,
            ));
        };
        let (Some(&p), Some(&v)) = (js.position.first(), js.velocity.first()) else {
            return Some(at("joint_states without the crank joint", 0.0, 1.0));
        };
        pairs.push(("joint_states crank position", p, e.position));
        pairs.push(("joint_states crank velocity", v, e.velocity));
    }
    if let Some(g) = seen
        .gauge
        .as_ref()
        .filter(|g| g.header.stamp == rec.header.stamp)
    {
        *count += 1;
        let Some(r) = &m.gauge else {
            return Some(at("strain_gauge with no gauge fitted", 1.0, 0.0));
        };
        pairs.push(("strain_gauge raw", f64::from(g.raw), f64::from(r.raw)));
        pairs.push(("strain_gauge strain", g.strain, r.strain));
    }
    pairs
        .into_iter()
        .find(|(_, a, b)| a.to_bits() != b.to_bits())
        .map(|(q, a, b)| at(q, a, b))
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

    /// A state whose step is not its stamp's (a damaged step count) and
    /// one far ahead are refused before replay spends time on them; a
    /// state of the run passes.
    #[test]
    fn a_state_must_be_one_of_the_run() {
        let sim = Simulator::new(&crate::model::ModelConfig::paper_max_stiffness()).unwrap();
        let at = |step: u64, t: f64| MechanismState {
            step,
            header: crate::ros::msgs::Header {
                stamp: crate::ros::msgs::Time::from_seconds(t),
                frame_id: String::new(),
            },
            ..MechanismState::default()
        };
        assert!(check_state(&at(100, 1e-3), &sim).is_ok());
        let e = check_state(&at(1 << 40, 1e-3), &sim).unwrap_err();
        assert!(e.contains("is not the time of its step"), "{e}");
        let far = MAX_JUMP + 1;
        let e = check_state(&at(far, far as f64 * 1e-5), &sim).unwrap_err();
        assert!(e.contains("steps past"), "{e}");
    }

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
