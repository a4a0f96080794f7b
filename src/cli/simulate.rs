//! `flexcrank simulate`: an offline run to CSV.

use std::path::PathBuf;

use anyhow::Context;
use flexcrank::Simulator;

use super::output::{CsvOut, Progress};
use super::{load_config, BadInput};

/// Runs the mechanism for a given time and writes the response to CSV.
///
/// Columns: t, phi, omega, alpha, psi, slider_x, slider_v, torque, mid_defl,
/// then every elastic DOF (u<n>, w<n> in m; theta<n> in rad; node numbers as
/// in the paper, O = 1; theta<n>_crank / theta<n>_rod at the crank pin).
/// SI units; phi is not wrapped. mid_defl is the rod midspan's transverse
/// deflection relative to the chord A–B. The torque source in the config
/// applies; `command` sources get zero supplied torque here.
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
    /// Also write a rosbag2 bag (MCAP) of what the node would publish, at
    /// every control tick (node.publish_rate); log times are simulation time.
    #[arg(long, value_name = "DIR")]
    bag: Option<PathBuf>,
    /// Replace an existing bag in --bag.
    #[arg(long)]
    overwrite: bool,
    /// Store the bag's chunks uncompressed (default: zstd).
    #[arg(long)]
    no_compression: bool,
}

/// The topics `simulate --bag` records, as the node names them by default.
struct SimBag {
    w: flexcrank::bag::BagWriter,
    every: u64,
    dof_names: Vec<String>,
    nodes: Vec<(flexcrank::fem::mesh::Link, usize, f64)>,
    source: flexcrank::TorqueSource,
}

impl SimBag {
    fn create(
        a: &Args,
        sim: &Simulator,
        config: &flexcrank::Config,
    ) -> anyhow::Result<Option<Self>> {
        let Some(dir) = &a.bag else { return Ok(None) };
        let yaml = flexcrank::ros::params::config_yaml(config);
        let mut w = flexcrank::bag::BagWriter::create(dir, a.overwrite, !a.no_compression, &yaml)
            .map_err(|e| BadInput(e.to_string()))?;
        let depth = config.node.qos_depth;
        for (name, ty) in [
            ("/joint_states", "sensor_msgs/msg/JointState"),
            ("/mechanism_state", "flexcrank_msgs/msg/MechanismState"),
            ("/clock", "rosgraph_msgs/msg/Clock"),
        ] {
            w.add_topic(flexcrank::bag::TopicInfo::new(name, ty, true, depth))?;
        }
        Ok(Some(SimBag {
            w,
            every: config.node.steps_per_tick,
            dof_names: sim.dof_names().to_vec(),
            nodes: sim
                .node_info()
                .iter()
                .map(|n| (n.link, n.number, n.s))
                .collect(),
            source: config.torque_source,
        }))
    }

    fn tick(&mut self, st: &flexcrank::State) -> anyhow::Result<()> {
        use flexcrank::ros::{msgs, node, ticker};
        let snap = ticker::Snapshot {
            state: st.clone(),
            status: ticker::Status::Running,
            message: String::new(),
            produced: std::time::Instant::now(),
        };
        let stamp = msgs::Time::from_seconds(st.time);
        let t = stamp.nanos() as u64;
        let js =
            flexcrank::bag::cdr(&node::joint_state(&snap, stamp)).map_err(anyhow::Error::msg)?;
        let ms = flexcrank::bag::cdr(&node::mechanism_state(
            &snap,
            stamp,
            &self.dof_names,
            &self.nodes,
            self.source,
        ))
        .map_err(anyhow::Error::msg)?;
        let ck = flexcrank::bag::cdr(&msgs::Clock { clock: stamp }).map_err(anyhow::Error::msg)?;
        self.w.write(0, t, t, &js)?;
        self.w.write(1, t, t, &ms)?;
        self.w.write(2, t, t, &ck)?;
        Ok(())
    }
}

/// How many solver steps make `seconds`, when it is a whole multiple of `dt`.
pub fn steps_for(seconds: f64, dt: f64, what: &str) -> Result<u64, BadInput> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        return Err(BadInput(format!(
            "{what} {seconds} must be a finite number >= 0"
        )));
    }
    let n = (seconds / dt).round();
    if (n * dt - seconds).abs() > 1e-9 * seconds.max(dt) {
        return Err(BadInput(format!(
            "{what} {seconds} s is not a whole multiple of the solver step dt = {dt} s"
        )));
    }
    if n > 1e12 {
        return Err(BadInput(format!(
            "{what} {seconds} s is too many steps of {dt} s"
        )));
    }
    Ok(n as u64)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let config = load_config(&a.config)?;
    let dt = config.dt;
    if !(a.duration.is_finite() && a.duration > 0.0) {
        return Err(BadInput(format!(
            "--duration {} must be a positive number of seconds",
            a.duration
        ))
        .into());
    }
    let total = steps_for(a.duration, dt, "--duration")?;
    let every = if a.sample_interval == 0.0 {
        1
    } else {
        steps_for(a.sample_interval, dt, "--sample-interval")?.max(1)
    };
    let mut sim = Simulator::new(&config).context("cannot start the simulator")?;
    let mut bag = SimBag::create(&a, &sim, &config)?;
    let mut out = CsvOut::create(&a.output, sim.dof_names())?;
    out.row(sim.state())?;
    let bar = Progress::new(total);
    for n in 1..=total {
        let st = sim.step(0.0)?;
        if n % every == 0 || n == total {
            out.row(st)?;
        }
        if let Some(b) = &mut bag {
            if n % b.every == 0 {
                b.tick(st)?;
            }
        }
        if n % 1000 == 0 {
            bar.set(n);
        }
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
        total / every + 1,
        a.output.display()
    );
    Ok(())
}
