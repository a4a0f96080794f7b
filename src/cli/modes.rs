//! `flexcrank modes`: natural frequencies at a crank angle.

use std::path::PathBuf;

use flexcrank::model::modal_analysis;
use flexcrank::solver::modes::damping_ratios;

use super::{load_params, BadInput};

/// Natural frequencies and mode shapes of the mechanism's elastic system
/// (crank and rod with the joint constraints of the paper's eq. 12) frozen
/// at one crank angle, with the damping ratio ζ = α/(2ω) + βω/2 that the
/// configured Rayleigh damping gives each mode. Use it to choose β from the
/// first modes, as the paper does.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mechanism config (ROS 2 parameter file), e.g. config/paper-max-stiffness.yaml.
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Crank angle φ, rad (0: crank pin on +x, toward the slider).
    #[arg(
        long,
        value_name = "RAD",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    angle: f64,
    /// How many modes, lowest first (default: all).
    #[arg(long, value_name = "N")]
    count: Option<usize>,
    /// Print JSON: {"frequencies_hz": [...], "damping_ratios": [...], "dof_names": [...], "mode_shapes": [[...], ...]}.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if !a.angle.is_finite() {
        return Err(BadInput(format!("--angle {} is not a finite number", a.angle)).into());
    }
    let config = load_params(&a.config)?.model;
    let analysis = modal_analysis(&config, a.angle)?;
    let damping = analysis.damping;
    let mut modes = analysis.modes;
    if let Some(n) = a.count {
        if n == 0 {
            return Err(BadInput("--count must be at least 1".into()).into());
        }
        modes.truncate(n);
    }
    let zetas = damping_ratios(&modes, damping);
    let names = &analysis.dof_names;
    if a.json {
        let out = serde_json::json!({
            "angle_rad": a.angle,
            "rigid_modes_dropped": analysis.rigid_modes_dropped,
            "frequencies_hz": modes.iter().map(|m| m.frequency_hz).collect::<Vec<_>>(),
            "damping_ratios": zetas,
            "dof_names": names,
            "mode_shapes": modes.iter().map(|m| m.shape.clone()).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "natural modes at crank angle {} rad (alpha = {} 1/s, beta = {} s)",
        a.angle, damping.alpha, damping.beta
    );
    println!("{:>4} {:>14} {:>12}", "mode", "frequency Hz", "zeta");
    for (i, (m, z)) in modes.iter().zip(&zetas).enumerate() {
        println!("{:>4} {:>14.3} {:>12.4e}", i + 1, m.frequency_hz, z);
    }
    Ok(())
}
