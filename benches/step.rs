//! Cost of one `Simulator::step`: the paper mesh and refined rod meshes,
//! in both formulations (`step/n_rod/N`: KED, `step/coupled/N`: coupled),
//! and the work-precision headline's period-corrected run
//! (`step/corrected/8`) with its start (`step/corrected/8/start`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use flexcrank::model::FormulationKind;
use flexcrank::{ModelConfig, Simulator};
use std::hint::black_box;

fn step(c: &mut Criterion) {
    let mut g = c.benchmark_group("step");
    let paper = ModelConfig::paper_max_stiffness();
    let mut sim = Simulator::new(&paper).expect("paper config");
    // Spin the crank up first so the benchmark sees a moving mechanism.
    for _ in 0..20_000 {
        sim.step(0.0).expect("step");
    }
    g.throughput(Throughput::Elements(1));
    // The law's mean torque keeps accelerating the crank: start over after
    // each simulated second (the paper's span), so that every measured
    // step is a good one at the paper's speeds.
    g.bench_function("paper/9dof", |b| {
        b.iter(|| {
            if sim.state().time > 1.0 {
                sim.reset().expect("reset");
            }
            black_box(sim.step(black_box(0.0)).expect("step").mid_defl)
        })
    });
    // A 1 kHz control tick: 100 steps, the output state filled once.
    g.throughput(Throughput::Elements(100));
    g.bench_function("paper/tick_of_100", |b| {
        b.iter(|| {
            if sim.state().time > 1.0 {
                sim.reset().expect("reset");
            }
            black_box(sim.advance(100, black_box(0.0)).expect("tick").mid_defl)
        })
    });
    g.throughput(Throughput::Elements(1));
    for (group, kind, n_rod) in [2i64, 8, 32, 128].into_iter().flat_map(|n| {
        [
            ("n_rod", FormulationKind::Ked, n),
            ("coupled", FormulationKind::Coupled, n),
        ]
    }) {
        let cfg = paper
            .edited(|r| {
                r.mesh.n_rod = n_rod;
                r.formulation = kind;
            })
            .expect("a valid mesh");
        let mut sim = Simulator::new(&cfg).expect("refined config");
        for _ in 0..2_000 {
            sim.step(0.0).expect("step");
        }
        g.bench_with_input(BenchmarkId::new(group, n_rod), &n_rod, |b, _| {
            b.iter(|| {
                if sim.state().time > 1.0 {
                    sim.reset().expect("reset");
                }
                black_box(sim.step(black_box(0.0)).expect("step").mid_defl)
            })
        });
    }
    // The work-precision headline's run (README, Performance): coupled,
    // n_rod = 8, the period correction at 1/3000 s, Newton to 1e-6; and
    // its start, which checks the corrected mass over a turn.
    let corrected = paper
        .edited(|r| {
            r.mesh.n_rod = 8;
            r.formulation = FormulationKind::Coupled;
            r.period_correction = true;
            r.dt = 1.0 / 3000.0;
            r.newton_tolerance = Some(1e-6);
        })
        .expect("a valid corrected config");
    let mut sim = Simulator::new(&corrected).expect("a corrected start");
    for _ in 0..60 {
        sim.step(0.0).expect("step");
    }
    g.bench_function("corrected/8", |b| {
        b.iter(|| {
            if sim.state().time > 1.0 {
                sim.reset().expect("reset");
            }
            black_box(sim.step(black_box(0.0)).expect("step").mid_defl)
        })
    });
    g.bench_function("corrected/8/start", |b| {
        b.iter(|| {
            black_box(
                Simulator::new(black_box(&corrected))
                    .expect("start")
                    .state()
                    .phi,
            )
        })
    });
    g.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
