//! `flexcrank bag recover` and `flexcrank replay`.

use std::path::PathBuf;

use anyhow::Context;
use flexcrank::bag::{self, BagReader};
use flexcrank::ros::params::Params;

use super::{load_params, BadInput};

/// Work on recorded bags.
#[derive(clap::Args, Debug)]
pub struct BagArgs {
    #[command(subcommand)]
    command: BagCommand,
}

#[derive(clap::Subcommand, Debug)]
enum BagCommand {
    /// Rebuilds a readable bag after the recorder was killed (SIGKILL, power
    /// loss): keeps every message up to the last flushed chunk (at most a
    /// second is lost), writes the MCAP summary and metadata.yaml.
    Recover {
        /// The bag directory.
        dir: PathBuf,
    },
}

pub fn run(a: BagArgs) -> anyhow::Result<()> {
    match a.command {
        BagCommand::Recover { dir } => {
            if !dir.is_dir() {
                return Err(BadInput(format!("{} is not a bag directory", dir.display())).into());
            }
            let r = bag::recover(&dir)?;
            println!("{}: {} messages kept", dir.display(), r.messages);
            if let Some(why) = &r.stopped {
                println!("  reading stopped {why}; what follows was dropped");
            }
            if let Some(kept) = &r.kept {
                println!("  the damaged file is kept as {}", kept.display());
            }
            Ok(())
        }
    }
}

/// Re-runs the solver with the torque commands recorded in BAG, tick by
/// tick, and compares every recorded mechanism_state with the re-computed
/// one, bit for bit. Exit code 0 when identical; 1 at the first divergence
/// (printed: time, quantity, both values). The config is the one stored
/// in the bag unless --config gives another.
#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// The bag directory.
    bag: PathBuf,
    /// Replay with this config instead of the recorded one.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
}

pub fn replay(a: ReplayArgs) -> anyhow::Result<()> {
    let reader = BagReader::open(&a.bag, false)?;
    let config = match &a.config {
        Some(p) => load_params(p)?,
        None => {
            let yaml = reader.config_yaml().ok_or_else(|| {
                BadInput(format!(
                    "{} stores no config; pass --config",
                    a.bag.display()
                ))
            })?;
            Params::from_yaml(yaml, "flexcrank").context(BadInput(format!(
                "the config stored in {} is not valid",
                a.bag.display()
            )))?
        }
    };
    let report = flexcrank::replay::replay(reader, &config)?;
    match report.divergence {
        None => {
            let mut notes = Vec::new();
            if report.resets > 0 {
                notes.push(format!("{} resets", report.resets));
            }
            if report.faults > 0 {
                notes.push(format!(
                    "{} injected faults and clears replayed",
                    report.faults
                ));
            }
            println!(
                "identical: {} recorded states and {} instrument readings re-computed bit for bit{}",
                report.states,
                report.readings,
                if notes.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", notes.join(", "))
                }
            );
            Ok(())
        }
        Some(d) => anyhow::bail!(
            "diverged at t = {} s in {}: recorded {:e}, replayed {:e} (after {} identical states)",
            d.time,
            d.quantity,
            d.recorded,
            d.replayed,
            report.states - 1
        ),
    }
}
