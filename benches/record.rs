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
use flexcrank::bag::{cdr, BagWriter, TopicInfo};
use flexcrank::ros::msgs::{Clock, Float64, Time};
use flexcrank::ros::node::{joint_state, mechanism_state};
use flexcrank::ros::ticker::{Snapshot, Status};
use flexcrank::{Config, Simulator, TorqueSource};

fn topic(name: &str, ty: &str, reliable: bool) -> TopicInfo {
    TopicInfo::new(name, ty, reliable, 10)
}

fn record(c: &mut Criterion) {
    let cfg = Config::paper_max_stiffness();
    let mut sim = Simulator::new(&cfg).expect("paper config");
    let dof_names = flexcrank::Model::new(&cfg).mesh().dof_names().to_vec();
    let nodes: Vec<_> = sim
        .node_info()
        .iter()
        .map(|n| (n.link, n.number, n.s))
        .collect();
    let steps_per_tick = 100;
    let snaps: Vec<Snapshot> = (0..2_000)
        .map(|_| {
            for _ in 0..steps_per_tick {
                sim.step(0.0).expect("step");
            }
            Snapshot {
                state: sim.state().clone(),
                status: Status::Running,
                message: String::new(),
                produced: Instant::now(),
            }
        })
        .collect();
    let stamp = |s: &Snapshot| {
        let ns = s.state.step * 10_000;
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
                for t in [
                    topic("/torque_command", "std_msgs/msg/Float64", false),
                    topic("/joint_states", "sensor_msgs/msg/JointState", true),
                    topic(
                        "/mechanism_state",
                        "flexcrank_msgs/msg/MechanismState",
                        true,
                    ),
                    topic("/clock", "rosgraph_msgs/msg/Clock", true),
                ] {
                    w.add_topic(t).expect("topic");
                }
                let t0 = Instant::now();
                for i in 0..iters {
                    let s = &snaps[(i % snaps.len() as u64) as usize];
                    let t = stamp(s);
                    let ns = s.state.step * 10_000;
                    let js = joint_state(s, t);
                    let ms = mechanism_state(s, t, &dof_names, &nodes, TorqueSource::Command);
                    let cmd = Float64 {
                        data: s.state.torque_command,
                    };
                    let clock = Clock { clock: t };
                    for (topic, bytes) in [
                        (0, cdr(&cmd)),
                        (1, cdr(&js)),
                        (2, cdr(&ms)),
                        (3, cdr(&clock)),
                    ] {
                        w.write(topic, ns, ns, &bytes.expect("cdr")).expect("write");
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
