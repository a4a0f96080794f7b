//! Command-line parsing and the commands. Each error kind maps to its
//! documented exit code: 2 for input the user must change (arguments,
//! config, a bag directory or file that cannot be used, an address the
//! live view cannot listen on), 1 for a failure while running (the
//! solver, I/O, DDS) and for a replay that diverged.

mod animate;
mod bag;
mod frame;
mod modes;
mod node;
mod output;
mod palette;
mod paper;
mod plot;
mod section;
mod simulate;
mod stability;
mod study;
mod sweep;
mod table;
mod tolerance;
mod urdf;

use std::path::Path;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use flexcrank::ros::params::Params;

/// Exit code for bad input: the user must change something.
const EXIT_BAD_INPUT: u8 = 2;
/// Exit code for a failure while running (solver error, I/O), or a replay
/// that diverged.
const EXIT_FAILURE: u8 = 1;

/// Marks an error as caused by the user's input (exit code 2); used as
/// the message itself or as `anyhow` context over the cause.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

#[derive(Parser, Debug)]
#[command(
    name = "flexcrank",
    version,
    about = "Flexible slider-crank mechanism: FEM simulation (Euler-Bernoulli beams, rigid motion plus elastic vibration)",
    long_about = "Simulates the flexible planar slider-crank of Hać (crank and connecting rod as \
Euler-Bernoulli beam elements, rigid-body motion plus elastic vibration, Rayleigh damping) and \
computes tube sections from ISO 286 machining tolerances.\n\nConfigs are ROS 2 parameter files; \
config/paper-max-stiffness.yaml and config/paper-min-stiffness.yaml hold the paper's Table 1."
)]
struct Cli {
    /// With no command, `flexcrank` runs the node on the embedded default config.
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    Node(node::Args),
    Simulate(simulate::Args),
    Modes(modes::Args),
    Section(section::Args),
    Paper(paper::Args),
    Tolerance(tolerance::Args),
    Sweep(sweep::Args),
    Stability(stability::Args),
    Replay(bag::ReplayArgs),
    Bag(bag::BagArgs),
    Urdf(urdf::Args),
    Animate(animate::Args),
}

/// Parses the command line and runs the command.
pub fn run() -> ExitCode {
    // `flexcrank --ros-args ...`, as `ros2 run` and launch files start
    // executables, is the node too.
    let argv: Vec<String> = std::env::args().collect();
    let command = if argv.get(1).is_some_and(|a| a == "--ros-args") {
        Some(Command::Node(node::Args::from_ros_args(argv[1..].to_vec())))
    } else {
        Cli::parse().command
    };
    let result = match command {
        None => node::run(node::Args::default()),
        Some(Command::Node(a)) => node::run(a),
        Some(Command::Simulate(a)) => simulate::run(a),
        Some(Command::Modes(a)) => modes::run(a),
        Some(Command::Section(a)) => section::run(a),
        Some(Command::Paper(a)) => paper::run(a),
        Some(Command::Tolerance(a)) => tolerance::run(a),
        Some(Command::Sweep(a)) => sweep::run(a),
        Some(Command::Stability(a)) => stability::run(a),
        Some(Command::Replay(a)) => bag::replay(a),
        Some(Command::Bag(a)) => bag::run(a),
        Some(Command::Urdf(a)) => urdf::run(a),
        Some(Command::Animate(a)) => animate::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("flexcrank: {e:#}");
            ExitCode::from(exit_code(&e))
        }
    }
}

/// The documented exit code of an error: a solver failure is a failure
/// while running whatever input led to it; otherwise an error anywhere in
/// the chain that only the user can fix is bad input.
fn exit_code(e: &anyhow::Error) -> u8 {
    use flexcrank::bag::BagError;
    let solver = e
        .chain()
        .any(|c| c.is::<flexcrank::StepError>() || c.is::<flexcrank::StartError>());
    // BadInput is often context over the cause: anyhow finds a context
    // type through the whole context chain with downcast_ref.
    let bad_input = e.downcast_ref::<BadInput>().is_some()
        || e.chain().any(|c| {
            c.is::<BadInput>()
                || c.is::<flexcrank::ros::params::ParamsError>()
                || c.is::<flexcrank::ros::args::ArgsError>()
                || c.is::<flexcrank::model::InvalidConfig>()
                || c.is::<flexcrank::section::SectionError>()
                || c.is::<flexcrank::ros::pacer::AffinityError>()
                || c.is::<flexcrank::ros::pacer::LatencyError>()
                || c.downcast_ref::<flexcrank::foxglove::ViewError>()
                    .is_some_and(|v| v.is_bad_address())
                || c.downcast_ref::<BagError>().is_some_and(|b| {
                    // An existing bag, a directory that cannot be made, a
                    // damaged file: the user picks another.
                    match b {
                        BagError::Exists(_)
                        | BagError::Corrupt { .. }
                        | BagError::Damaged { .. } => true,
                        BagError::Io { what, .. } => what.starts_with("cannot create"),
                        _ => false,
                    }
                })
                || c.downcast_ref::<flexcrank::replay::ReplayError>()
                    .is_some_and(|r| {
                        matches!(
                            r,
                            flexcrank::replay::ReplayError::NoStates
                                | flexcrank::replay::ReplayError::Decode { .. }
                                | flexcrank::replay::ReplayError::Inconsistent { .. }
                                | flexcrank::replay::ReplayError::Fault { .. }
                        )
                    })
        });
    if !solver && bad_input {
        EXIT_BAD_INPUT
    } else {
        EXIT_FAILURE
    }
}

/// Reads and checks a parameter file for the node `flexcrank`.
pub fn load_params(path: &Path) -> anyhow::Result<Params> {
    Ok(read_config(path)?.1)
}

/// The config file's text and its checked parameters, read once.
pub fn read_config(path: &Path) -> anyhow::Result<(String, Params)> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        anyhow::Error::new(e).context(BadInput(format!("cannot read config {}", path.display())))
    })?;
    let params = Params::from_yaml(&text, "flexcrank")
        .map_err(|e| anyhow::Error::new(e).context(format!("in {}", path.display())))?;
    Ok((text, params))
}

/// How many solver steps make `seconds` (> 0 unless `zero_ok`), when it is
/// a whole multiple of `dt`.
pub fn steps_for(seconds: f64, dt: f64, what: &str, zero_ok: bool) -> Result<u64, BadInput> {
    if !(seconds.is_finite() && (seconds > 0.0 || zero_ok && seconds == 0.0)) {
        return Err(BadInput(format!(
            "{what} {seconds} must be a {} number of seconds",
            if zero_ok {
                "finite, non-negative"
            } else {
                "positive"
            }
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
