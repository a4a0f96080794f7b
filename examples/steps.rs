//! Runs the paper mechanism for a number of steps (for profilers:
//! `valgrind --tool=callgrind target/release/examples/steps 100000 [N_ROD] [ked|coupled]`).

use flexcrank::{ModelConfig, Simulator};

fn main() {
    let steps: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(100_000);
    let n_rod: i64 = std::env::args()
        .nth(2)
        .and_then(|a| a.parse().ok())
        .unwrap_or(2);
    let coupled = std::env::args().nth(3).is_some_and(|a| a == "coupled");
    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| {
            r.mesh.n_rod = n_rod;
            if coupled {
                r.formulation = flexcrank::model::FormulationKind::Coupled;
            }
        })
        .expect("n_rod must be even and at least 2");
    let mut sim = Simulator::new(&cfg).expect("config");
    let mut acc = 0.0;
    let t0 = std::time::Instant::now();
    for _ in 0..steps {
        acc += sim.step(0.0).expect("step").mid_defl;
    }
    let per = t0.elapsed().as_secs_f64() / steps as f64;
    println!("{acc:e}");
    eprintln!("{:.3} µs per step (outputs filled every step)", per * 1e6);
}
