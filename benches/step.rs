//! Cost of one `Simulator::step`: the paper mesh and refined rod meshes.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use flexcrank::{Config, Simulator};
use std::hint::black_box;

fn step(c: &mut Criterion) {
    let mut g = c.benchmark_group("step");
    let paper = Config::paper_max_stiffness();
    let mut sim = Simulator::new(&paper).expect("paper config");
    // Spin the crank up first so the benchmark sees a moving mechanism.
    for _ in 0..20_000 {
        sim.step(0.0).expect("step");
    }
    g.throughput(Throughput::Elements(1));
    g.bench_function("paper/9dof", |b| {
        b.iter(|| black_box(sim.step(black_box(0.0)).is_ok()))
    });
    for n_rod in [2usize, 8, 32, 128] {
        let cfg = Config {
            n_rod,
            ..paper.clone()
        };
        let mut sim = Simulator::new(&cfg).expect("refined config");
        for _ in 0..2_000 {
            sim.step(0.0).expect("step");
        }
        g.bench_with_input(BenchmarkId::new("n_rod", n_rod), &n_rod, |b, _| {
            b.iter(|| black_box(sim.step(black_box(0.0)).is_ok()))
        });
    }
    g.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
