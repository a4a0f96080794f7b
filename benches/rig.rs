//! What the rig adds to a control tick, on config/hil.yaml's rig:
//! `rig/measure` is a tick's reading (encoder with noise and delay, count
//! velocity and its filter, the strain gauge's bending strain, bridge and
//! ADC); `rig/motor_tick` is the motor's share of a 1-kHz tick (its lag,
//! limits and friction at each of hil.yaml's solver steps of the tick,
//! 10 at its 10⁻⁴ s; 100 before 0.6.0, when the bench was
//! `rig/motor_100_steps`). Their sum is the rig's cost per tick (target:
//! at most 1 µs).

use criterion::{criterion_group, criterion_main, Criterion};
use flexcrank::rig::{Actuator, Rig};
use flexcrank::ros::params::{Params, HIL_YAML};
use flexcrank::sim::Shaft;
use flexcrank::Simulator;
use std::hint::black_box;

fn rig(c: &mut Criterion) {
    let hil = Params::from_yaml(HIL_YAML, "flexcrank").expect("hil.yaml");
    let mut sim = Simulator::new(&hil.model).expect("hil.yaml starts");
    let per_tick = hil.node.steps_per_tick();
    let mut rig = Rig::new(&hil.rig, &sim, per_tick as f64 * sim.dt());
    // A moving, ringing rod: 0.2 s under 0.3 N·m.
    for _ in 0..200 {
        rig.advance(&mut sim, per_tick, 0.3).expect("spin-up");
    }
    let state = sim.state().clone();
    let mut g = c.benchmark_group("rig");
    g.bench_function("measure", |b| {
        b.iter(|| black_box(rig.measure(black_box(&state)).encoder))
    });
    let mut motor = Actuator::new(&hil.rig.actuator, sim.dt());
    let mut w = 20.0;
    g.bench_function("motor_tick", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for _ in 0..per_tick {
                w += 1e-3;
                sum += motor.torque(black_box(0.3), || w);
            }
            black_box(sum)
        })
    });
    g.finish();
}

criterion_group!(benches, rig);
criterion_main!(benches);
