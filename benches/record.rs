//! What recording costs per 1 kHz tick, all of it on one thread: the
//! extra CDR serialisation of the tick's messages (the node serialises
//! them once more for the bag, besides what DDS sends), and the bag
//! writer's work on them (MCAP records, zstd chunks, a flush each second).
//! At 1 000 ticks per second, N µs per tick is N/10 % of one core.
//!
//! The states are 2 000 consecutive ticks of the paper mechanism, cycled,
//! so that the compressor sees data as varied as a real run's.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use flexcrank::bag::BagWriter;
use flexcrank::ros::args::{Names, RosArgs};
use flexcrank::ros::convert::{joint_state, mechanism_state, StateContext};
use flexcrank::ros::msgs::{encode, Clock, Float64, Time};
use flexcrank::ros::ticker::Status;
use flexcrank::ros::topics::{Topic, TOPICS};
use flexcrank::{ModelConfig, Simulator, State, TorqueSource};

fn record(c: &mut Criterion) {
    let cfg = ModelConfig::paper_max_stiffness();
    let mut sim = Simulator::new(&cfg).expect("paper config");
    let cx = StateContext::of(&sim, TorqueSource::Command);
    let names = Names::new("flexcrank", &RosArgs::default());
    let steps_per_tick = 100;
    let states: Vec<State> = (0..2_000)
        .map(|_| sim.advance(steps_per_tick, 0.0).expect("tick").clone())
        .collect();
    let stamp = |s: &State| {
        let ns = s.step * 10_000;
        Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    };

    let mut g = c.benchmark_group("record");
    g.throughput(Throughput::Elements(1));
    g.measurement_time(Duration::from_secs(8));
    for zstd in [true, false] {
        let name = if zstd {
            "tick/zstd"
        } else {
            "tick/uncompressed"
        };
        g.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let dir = tempfile::tempdir().expect("temp dir");
                let mut w =
                    BagWriter::create(&dir.path().join("bench"), false, zstd, "").expect("bag");
                // The topics of a tick, registered as the recorder does.
                for spec in &TOPICS[..4] {
                    w.add_topic(spec.bag_topic(&spec.resolve(&names), &spec.qos(10)))
                        .expect("topic");
                }
                let t0 = Instant::now();
                for i in 0..iters {
                    let s = &states[(i % states.len() as u64) as usize];
                    let t = stamp(s);
                    let ns = s.step * 10_000;
                    let js = joint_state(s, t);
                    let ms = mechanism_state(s, Status::Running, "", 1.0, t, &cx);
                    let cmd = Float64 {
                        data: s.torque_command,
                    };
                    let clock = Clock { clock: t };
                    for (topic, bytes) in [
                        (Topic::TorqueCommand, encode(&cmd)),
                        (Topic::JointStates, encode(&js)),
                        (Topic::MechanismState, encode(&ms)),
                        (Topic::Clock, encode(&clock)),
                    ] {
                        w.write(topic.index(), ns, ns, &bytes.expect("cdr"))
                            .expect("write");
                    }
                    black_box(&w);
                }
                let took = t0.elapsed();
                w.finish().expect("finish");
                took
            })
        });
    }
    g.finish();
}

criterion_group!(benches, record);
criterion_main!(benches);
