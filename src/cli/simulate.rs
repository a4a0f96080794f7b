//! `flexcrank simulate`: an offline run to CSV.

use std::path::PathBuf;

use anyhow::Context;
use flexcrank::bag::BagWriter;
use flexcrank::fem::mesh::Link;
use flexcrank::model::strength::Strength;
use flexcrank::rig::RigConfig;
use flexcrank::ros::args::{Names, RosArgs};
use flexcrank::ros::convert::{joint_state, mechanism_state, StateContext};
use flexcrank::ros::msgs::{encode, Clock, Time};
use flexcrank::ros::params::{Params, Validity};
use flexcrank::ros::ticker::Status;
use flexcrank::ros::topics::{Cadence, Topic, TOPICS};
use flexcrank::ros::visuals::{robot_description, Visuals};
use flexcrank::sim::Envelope;
use flexcrank::{Simulator, State};

use super::output::{pick_columns, CsvOut, Progress};
use super::{load_params, steps_for};

/// Runs the mechanism for a given time and writes the response to CSV.
///
/// Columns: t, phi, omega, alpha, psi, slider_x, slider_v, torque, mid_defl,
/// then every elastic DOF (u<n>, w<n> in m; theta<n> in rad; node numbers as
/// in the paper, O = 1; theta<n>_crank / theta<n>_rod at the crank pin), or
/// those --columns names. SI units; phi is not wrapped. mid_defl is the rod
/// midspan's transverse deflection relative to the chord A–B. The torque
/// source in the config applies; `command` sources get zero supplied torque
/// here.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mechanism config (ROS 2 parameter file), e.g. config/paper-max-stiffness.yaml.
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Simulated time, s.
    #[arg(long, value_name = "SECONDS")]
    duration: f64,
    /// CSV file to write (written to a temporary file, renamed when complete).
    #[arg(long, value_name = "FILE.csv")]
    output: PathBuf,
    /// Time between CSV rows, s; a multiple of the solver's dt. 0 writes every step.
    #[arg(long, value_name = "SECONDS", default_value_t = 1e-3)]
    sample_interval: f64,
    /// Write only these columns, in this order (comma-separated names from
    /// the full header, e.g. t,phi,mid_defl); default: all of them.
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    columns: Option<Vec<String>>,
    /// Also write a rosbag2 bag (MCAP) of what the node would publish:
    /// /robot_description, then at every control tick (node.publish_rate)
    /// joint_states, mechanism_state, /clock and /tf, and the markers at
    /// node.visual_rate; log times are simulation time.
    #[arg(long, value_name = "DIR")]
    bag: Option<PathBuf>,
    /// Replace an existing bag in --bag.
    #[arg(long)]
    overwrite: bool,
    /// Store the bag's chunks uncompressed (default: zstd).
    #[arg(long)]
    no_compression: bool,
}

/// What `simulate --bag` records: the node's outgoing topics under their
/// default names (/robot_description once, the per-tick topics at every
/// control tick, the markers at node.visual_rate), with simulation time as
/// log time; /diagnostics, the node's own wall-time report, is left out.
struct SimBag {
    w: BagWriter,
    every: u64,
    /// (table topic, bag index), in the order they are written each tick.
    topics: Vec<(Topic, usize)>,
    cx: StateContext,
    visuals: Visuals,
}

impl SimBag {
    fn create(a: &Args, sim: &Simulator, params: &Params) -> anyhow::Result<Option<Self>> {
        let Some(dir) = &a.bag else { return Ok(None) };
        // The mechanism, not the rig's instruments: the bag holds the
        // model's values, and its stored config says so (an ideal rig),
        // so that `replay` compares like with like.
        if !params.rig.is_ideal() {
            eprintln!(
                "flexcrank: note: simulate models the mechanism, not the rig's instruments (rig.*): the bag records the model's values and stores the rig as ideal; record a run of the node for the instruments"
            );
        }
        let stored = Params {
            rig: RigConfig::default(),
            ..params.clone()
        };
        let mut w = BagWriter::create(dir, a.overwrite, !a.no_compression, &stored.to_yaml())?;
        let names = Names::new("flexcrank", &RosArgs::default());
        let mut topics = Vec::new();
        for spec in TOPICS
            .iter()
            .filter(|s| s.cadence != Cadence::Events && s.enabled(&params.node, &stored.rig))
        {
            // The QoS the node would offer under the same parameters.
            let resolved = spec.resolve(&names);
            let qos = params
                .qos_overrides
                .endpoint(spec, &resolved, params.node.depth());
            let index = w.add_topic(spec.bag_topic(&resolved, &qos))?;
            topics.push((spec.topic, index));
        }
        for &(topic, index) in &topics {
            if topic == Topic::RobotDescription {
                let d = robot_description(params, &names);
                w.write(index, 0, 0, &encode(&d)?)?;
            }
        }
        Ok(Some(SimBag {
            w,
            every: params.node.steps_per_tick(),
            topics,
            cx: StateContext::of(sim, params.model.torque.source),
            visuals: Visuals::new(params, sim.node_info()),
        }))
    }

    fn tick(&mut self, st: &State, margin: f64) -> anyhow::Result<()> {
        let stamp = Time::from_seconds(st.time);
        let t = stamp.nanos() as u64;
        let picture = self.visuals.due(st);
        for &(topic, index) in &self.topics {
            let data = match topic {
                Topic::JointStates => encode(&joint_state(st, stamp))?,
                Topic::MechanismState => encode(&mechanism_state(
                    st,
                    Status::Running,
                    "",
                    margin,
                    stamp,
                    &self.cx,
                ))?,
                Topic::Clock => encode(&Clock { clock: stamp })?,
                Topic::Tf => encode(&self.visuals.tf(st, stamp))?,
                Topic::Markers if picture => encode(&self.visuals.markers(st, stamp))?,
                _ => continue,
            };
            self.w.write(index, t, t, &data)?;
        }
        Ok(())
    }
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let params = load_params(&a.config)?;
    let dt = params.model.dt;
    let total = steps_for(a.duration, dt, "--duration", false)?;
    let every = steps_for(a.sample_interval, dt, "--sample-interval", true)?.max(1);
    // The step size guard: a step that under-resolves the first mode.
    match flexcrank::model::first_mode_resolution(&params.model) {
        Ok(r) => {
            if let Some(w) = r.warning(dt) {
                eprintln!("flexcrank: warning: {w}");
            }
        }
        Err(e) => eprintln!("flexcrank: warning: no modal analysis for the step size guard: {e}"),
    }
    let mut sim = Simulator::new(&params.model).context("cannot start the simulator")?;
    let limit = params.model.deflection_limit();
    // The node's limits: the rig's speed, and the small-strain bound where
    // node.validity is trip.
    sim.set_envelope(Envelope {
        max_speed: params.node.max_speed,
        max_deflection: match params.node.validity {
            Validity::Trip => limit,
            Validity::Warn => f64::INFINITY,
        },
    });
    let strength = Strength::new(sim.config(), sim.node_info());
    let pick = a
        .columns
        .as_deref()
        .map(|names| pick_columns(names, sim.dof_names()))
        .transpose()?;
    let mut bag = SimBag::create(&a, &sim, &params)?;
    let mut out = CsvOut::create(&a.output, sim.dof_names(), pick)?;
    out.row(sim.state())?;
    let bar = Progress::new(total);
    let tick = bag.as_ref().map_or(u64::MAX, |b| b.every);
    let mut warned = false;
    let mut rows = 1u64;
    let mut last_row = 0.0;
    // Advance from event to event (a CSV row, a bag tick, the end): the
    // outputs are filled only there, and the dynamics are bit for bit
    // those of stepping one by one.
    let mut n = 0;
    while n < total {
        let next = [
            (n / every + 1) * every,
            (n / tick).saturating_add(1).saturating_mul(tick),
            total,
        ]
        .into_iter()
        .min()
        .unwrap_or(total);
        let st = match sim.advance(next - n, 0.0) {
            Ok(st) => st,
            Err(e) => {
                return Err(stopped(e.into(), out, bag, rows, last_row, &a));
            }
        };
        let peak = strength.peak(st);
        if peak.yields() {
            let stop = anyhow::anyhow!(
                "the {} would yield at t = {} s: outer-fibre strain {:.0} µε at {:.3} m from its first node reaches the yield strain {:.0} µε",
                if peak.link == Link::Crank { "crank" } else { "rod" },
                st.time,
                peak.strain * 1e6,
                peak.s,
                peak.yield_strain * 1e6
            );
            return Err(stopped(stop, out, bag, rows, last_row, &a));
        }
        n = next;
        if !warned && st.mid_defl.abs() > limit {
            warned = true;
            eprintln!(
                "flexcrank: warning: rod midspan deflection {:.3} mm at t = {} s exceeds {:.3} mm (1 % of the rod), the small-strain range of the model",
                st.mid_defl.abs() * 1e3,
                st.time,
                limit * 1e3
            );
        }
        if n.is_multiple_of(every) || n == total {
            out.row(st)?;
            rows += 1;
            last_row = st.time;
        }
        if let Some(b) = &mut bag {
            if n.is_multiple_of(b.every) {
                b.tick(st, peak.margin())?;
            }
        }
        bar.set(n);
    }
    bar.finish();
    out.finish()?;
    if let Some(b) = bag {
        let dir = b.w.finish()?;
        eprintln!("flexcrank: bag written to {}", dir.display());
    }
    eprintln!(
        "flexcrank: {} steps of {} s, {} rows written to {}",
        total,
        dt,
        total / every + 1 + u64::from(!total.is_multiple_of(every)),
        a.output.display()
    );
    Ok(())
}

/// A run that stopped early at `cause`: the rows written so far become
/// the whole CSV (and the bag is finished), and the error says what
/// stopped it and what the file holds.
fn stopped(
    cause: anyhow::Error,
    out: CsvOut,
    bag: Option<SimBag>,
    rows: u64,
    last_row: f64,
    a: &Args,
) -> anyhow::Error {
    if let Err(e) = out.finish() {
        return cause.context(format!(
            "the simulation stopped, and the CSV could not be finished ({e:#})"
        ));
    }
    if let Some(b) = bag {
        if let Err(e) = b.w.finish() {
            return cause.context(format!(
                "the simulation stopped, and the bag could not be finished ({e:#})"
            ));
        }
    }
    cause.context(format!(
        "the simulation stopped ({} holds the {rows} rows up to t = {last_row} s)",
        a.output.display()
    ))
}
