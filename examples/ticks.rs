//! The node's solver work without the node: 1-kHz ticks of
//! `Simulator::advance` (one control period of steps each) on a parameter
//! file, with a sleep between ticks, as the tick thread does. Prints the
//! time per tick and, for the coupled model, the Newton iterations per
//! step.
//!
//! `ticks TICKS SLEEP_US CONFIG [alternating|smooth|hold]`: the command
//! alternates in sign every tick and grows as node_bench's controller's
//! does (default), follows 0.05 sin(0.01 k) N·m at tick k (a 1.6-Hz
//! sine, held over each tick), or holds 0.05 N·m. Run it on one CPU
//! (`taskset -c 1`) to compare with node_bench's "solver time per tick".

use std::time::{Duration, Instant};

use flexcrank::model::Engine;
use flexcrank::ros::params::Params;
use flexcrank::stats::summarize;
use flexcrank::Simulator;

/// The command sent at each tick.
#[derive(Clone, Copy)]
enum Input {
    Alternating,
    Smooth,
    Hold,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: ticks TICKS SLEEP_US CONFIG [alternating|smooth|hold] (TICKS ≥ 1)";
    let (Some(ticks), Some(sleep_us), Some(path)) = (
        args.get(1)
            .and_then(|a| a.parse::<u64>().ok())
            .filter(|&n| n > 0),
        args.get(2).and_then(|a| a.parse::<u64>().ok()),
        args.get(3),
    ) else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    let input = match args.get(4).map(String::as_str) {
        None | Some("alternating") => Input::Alternating,
        Some("smooth") => Input::Smooth,
        Some("hold") => Input::Hold,
        Some(other) => {
            eprintln!("{usage} (not {other:?})");
            std::process::exit(2);
        }
    };
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| {
        eprintln!("ticks: cannot read {path}: {e}");
        std::process::exit(2);
    });
    let params = Params::from_yaml(&text, "flexcrank").unwrap_or_else(|e| {
        eprintln!("ticks: {path}: {e}");
        std::process::exit(2);
    });
    let mut sim = Simulator::new(&params.model).unwrap_or_else(|e| {
        eprintln!("ticks: {path}: {e}");
        std::process::exit(2);
    });
    let steps = params.node.steps_per_tick();
    let mut times = Vec::with_capacity(ticks as usize);
    for k in 0..ticks {
        let command = match input {
            Input::Alternating => {
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                sign * 1e-6 * (k % 100_000) as f64
            }
            Input::Smooth => 0.05 * (k as f64 * 0.01).sin(),
            Input::Hold => 0.05,
        };
        let t0 = Instant::now();
        if let Err(e) = sim.advance(steps, command) {
            eprintln!("ticks: tick {k}: {e}");
            std::process::exit(1);
        }
        times.push(t0.elapsed().as_secs_f64() * 1e6);
        std::thread::sleep(Duration::from_micros(sleep_us));
    }
    if let Engine::Coupled(c) = sim.engine() {
        let per_step = c.iterations_taken() as f64 / (ticks * steps) as f64;
        println!("Newton iterations per step: {per_step:.3}");
    }
    let t = summarize(&times);
    println!(
        "{ticks} ticks of {steps} steps: per tick mean {:.1} µs, p50 {:.1} µs, p95 {:.1} µs",
        t.mean, t.p50, t.p95
    );
}
