//! Command-line parsing and the offline commands. Anything that touches
//! files or the terminal lives here, not in the library.

mod bag;
mod modes;
mod node;
mod output;
mod paper;
mod plot;
mod section;
mod simulate;
mod tolerance;

use std::path::Path;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Exit code for bad input (config, arguments): the user must change something.
const EXIT_BAD_INPUT: u8 = 2;
/// Exit code for a failure while running (solver error, I/O).
const EXIT_FAILURE: u8 = 1;

/// An error caused by the user's input, reported with exit code 2.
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
    Replay(bag::ReplayArgs),
    Bag(bag::BagArgs),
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
        Some(Command::Replay(a)) => bag::replay(a),
        Some(Command::Bag(a)) => bag::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("flexcrank: {e:#}");
            if e.is::<bag::Diverged>() {
                ExitCode::from(bag::EXIT_DIVERGED)
            } else if is_bad_input(&e) {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::from(EXIT_FAILURE)
            }
        }
    }
}

fn is_bad_input(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.is::<BadInput>()
            || c.is::<flexcrank::ConfigError>()
            || c.is::<flexcrank::section::SectionError>()
    })
}

/// Reads and checks a config file for the node `flexcrank`.
pub fn load_config(path: &Path) -> anyhow::Result<flexcrank::Config> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| BadInput(format!("cannot read config {}: {e}", path.display())))?;
    flexcrank::Config::from_yaml(&text, "flexcrank")
        .map_err(|e| anyhow::Error::new(e).context(format!("in {}", path.display())))
}
