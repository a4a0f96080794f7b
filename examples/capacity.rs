//! How many 1-kHz plants fit on one core: N nodes of config/hil.yaml in
//! the ROS namespaces /rig0 … /rig{N−1} of one domain, every thread of
//! every node pinned to one CPU (`node.cpu_affinity`), each driven by a
//! controller of its own (a ros2-client node per rig, in this process,
//! pinned to another CPU) that answers each mechanism_state with a torque
//! command. Before the runs, the bare wake-up loop on that CPU: the host's
//! floor.
//!
//!     ../shared/tools/isolated-net target/release/examples/capacity [SECONDS] [N ...]
//!
//! (defaults: 15 s, N = 1 2 4 6 8; BENCH_CPU_LATENCY=US holds a PM QoS
//! request over the whole bench, as node_bench does). Rig k of N ticks at
//! k/N of the period past the whole milliseconds (`node.tick_phase_us`),
//! as a lab gives its rigs phases apart; BENCH_UNPHASED=1 lets each count
//! from its own start instead. BENCH_QOS=best_effort runs the state and
//! the commands best effort, as a fieldbus carries cyclic data: each
//! node's mechanism_state through `qos_overrides`, its controller's
//! reader and writer alike. Per N, over the run after a 2-s
//! warm-up, from each node's /diagnostics reports (1 s apart): the worst
//! tick lateness p99 of any node, the overruns of all nodes and of the worst one, the lowest
//! tick rate and real-time factor, and the states the controllers
//! received. A rig fits if every node keeps its lateness p99 within 1.1×
//! the bare loop's and no node overruns more than the bare loop wakes up
//! late (beyond one period) over as long a run. Prints a line per N and
//! the largest N that fits.

mod common;

use std::collections::BTreeMap;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use flexcrank::ros::msgs::{DiagnosticArray, Float64, MechanismState};
use flexcrank::ros::node::make_context;
use flexcrank::ros::pacer::{hold_cpu_latency, measure_wakeups, pin_to, Pacer, LATENCY_DEVICE};
use flexcrank::ros::peer::{diag_number, node, topic, topic_with};
use futures::StreamExt;

const DOMAIN: u16 = 91;
/// The CPU the plants share, and the one the controllers run on.
const PLANT_CPU: usize = 0;
const CONTROLLER_CPU: usize = 1;

/// Rig `k` of `n`, its ticks at k/n of the period past the whole
/// milliseconds (`node.tick_phase_us`), or counted from its own start
/// where `phased` is false.
fn start(k: usize, n: usize, phased: bool, best_effort: bool) -> Child {
    let cfg = concat!(env!("CARGO_MANIFEST_DIR"), "/config/hil.yaml");
    // taskset: this process's threads are pinned to the controllers' CPU,
    // which a child would inherit; the node's own node.cpu_affinity then
    // pins each of its threads as the config says.
    Command::new("taskset")
        .args(["-c", &PLANT_CPU.to_string()])
        .arg(common::flexcrank_exe())
        .args(["node", "--config", cfg, "--ros-args", "-r"])
        .arg(format!("__ns:=/rig{k}"))
        .args(["-p", &format!("node.cpu_affinity:=[{PLANT_CPU}]")])
        .args(["-p", "node.command_timeout:=10.0"])
        .args(if best_effort {
            vec![
                "-p".to_string(),
                format!("qos_overrides./rig{k}/mechanism_state.publisher.reliability:=best_effort"),
            ]
        } else {
            vec![]
        })
        .args([
            "-p",
            &format!(
                "node.tick_phase_us:={}",
                if phased {
                    1000.0 * k as f64 / n as f64
                } else {
                    -1.0
                }
            ),
        ])
        .env("ROS_DOMAIN_ID", DOMAIN.to_string())
        .stdout(Stdio::null())
        .stderr(
            std::fs::File::create(std::env::temp_dir().join(format!("capacity-rig{k}.log")))
                .expect("a log file"),
        )
        .spawn()
        .expect("start the node (cargo build --release first)")
}

/// Per node (its hardware_id): the reports after the warm-up.
#[derive(Default, Debug, Clone)]
struct Seen {
    p99_us: Vec<f64>,
    /// The node's overrun count (since its start) at the first and the
    /// last report of the window.
    overruns: (f64, f64),
    rate_min: f64,
    rtf_min: f64,
}

struct Run {
    lateness_p99_worst: f64,
    /// The witness during the same window: its median 1-s p99, µs, and
    /// its wake-ups over one period late.
    witness_p99: f64,
    witness_late: usize,
    /// Over the window: the mean node's CPU, % of a core.
    node_cpu: f64,
    /// All nodes' overruns, and the worst node's.
    overruns: f64,
    overruns_worst: f64,
    rate_min: f64,
    rtf_min: f64,
    states: u64,
    reports: usize,
}

async fn run(n: usize, seconds: f64, phased: bool, best_effort: bool) -> Run {
    let mut children: Vec<Child> = (0..n).map(|k| start(k, n, phased, best_effort)).collect();
    let qos = if best_effort {
        flexcrank::ros::topics::best_effort(10)
    } else {
        flexcrank::ros::topics::reliable(10)
    };
    let ctx = make_context(DOMAIN, false).expect("a DDS context");
    let mut diag_node = node(&ctx, "capacity_diagnostics").expect("a node");
    let td = topic(
        &diag_node,
        "/diagnostics",
        "diagnostic_msgs",
        "DiagnosticArray",
    )
    .expect("topic");
    let diag = diag_node
        .create_subscription::<DiagnosticArray>(&td, None)
        .expect("subscription");
    let mut nodes = vec![diag_node];
    let states = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut tasks = Vec::new();
    let mut started = Vec::new();
    for k in 0..n {
        let mut nd = node(&ctx, &format!("capacity_controller_{k}")).expect("a node");
        let tc = topic_with(
            &nd,
            &format!("/rig{k}/torque_command"),
            "std_msgs",
            "Float64",
            &qos,
        )
        .expect("topic");
        let tm = topic_with(
            &nd,
            &format!("/rig{k}/mechanism_state"),
            "flexcrank_msgs",
            "MechanismState",
            &qos,
        )
        .expect("topic");
        let cmd = nd
            .create_publisher::<Float64>(&tc, None)
            .expect("publisher");
        let ms = nd
            .create_subscription::<MechanismState>(&tm, None)
            .expect("subscription");
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        started.push(rx);
        let states = Arc::clone(&states);
        tasks.push(tokio::spawn(async move {
            let s = ms.async_stream();
            futures::pin_mut!(s);
            let mut tx = Some(tx);
            let mut seq = 0u64;
            while let Some(Ok((_, _))) = s.next().await {
                if let Some(t) = tx.take() {
                    let _ = t.send(());
                }
                states.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                seq += 1;
                // Alternating signs: the crank stays near rest, inside
                // hil.yaml's limits however long the run.
                let sign = if seq.is_multiple_of(2) { 1.0 } else { -1.0 };
                let _ = cmd.async_publish(Float64 { data: 0.2 * sign }).await;
            }
        }));
        nodes.push(nd);
    }
    let spinners: Vec<_> = nodes
        .iter_mut()
        .map(|nd| {
            let sp = nd.spinner().expect("a spinner");
            tokio::spawn(async move {
                let _ = sp.spin().await;
            })
        })
        .collect();
    // Every rig answering: its first state arrived.
    for (k, rx) in started.into_iter().enumerate() {
        if tokio::time::timeout(Duration::from_secs(30), rx)
            .await
            .is_err()
        {
            for c in &mut children {
                let _ = c.kill();
            }
            panic!("rig {k}: no state within 30 s (its log: capacity-rig{k}.log in the temp dir)");
        }
    }
    let seen: Arc<Mutex<BTreeMap<String, Seen>>> = Arc::default();
    let warm = Instant::now() + Duration::from_secs(2);
    let collector = {
        let seen = Arc::clone(&seen);
        tokio::spawn(async move {
            let s = diag.async_stream();
            futures::pin_mut!(s);
            while let Some(Ok((d, _))) = s.next().await {
                if Instant::now() < warm {
                    continue;
                }
                let Some(st) = d.status.first() else { continue };
                let mut map = seen.lock().expect("lock");
                let e = map.entry(st.hardware_id.clone()).or_insert(Seen {
                    rate_min: f64::INFINITY,
                    rtf_min: f64::INFINITY,
                    ..Seen::default()
                });
                e.p99_us.push(diag_number(&d, "tick_lateness_p99_us"));
                let o = diag_number(&d, "overruns");
                if e.p99_us.len() == 1 {
                    e.overruns.0 = o;
                }
                e.overruns.1 = o;
                e.rate_min = e.rate_min.min(diag_number(&d, "tick_rate_hz"));
                e.rtf_min = e.rtf_min.min(diag_number(&d, "real_time_factor"));
            }
        })
    };
    let s0 = states.load(std::sync::atomic::Ordering::Relaxed);
    let witness = witness(n, warm, warm + Duration::from_secs_f64(seconds));
    tokio::time::sleep(warm.saturating_duration_since(Instant::now())).await;
    let pids: Vec<u32> = children.iter().map(Child::id).collect();
    let c0 = cpu_ns(&pids);
    tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    let c1 = cpu_ns(&pids);
    let s1 = states.load(std::sync::atomic::Ordering::Relaxed);
    let (witness_p99, witness_late) = witness.join().expect("the witness");
    collector.abort();
    for t in tasks.iter().chain(&spinners) {
        t.abort();
    }
    for c in &mut children {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(c.id() as libc::pid_t, libc::SIGTERM) };
    }
    for c in &mut children {
        let _ = c.wait();
    }
    let map = seen.lock().expect("lock").clone();
    assert_eq!(
        map.len(),
        n,
        "reports from {} nodes of {n}: {:?}",
        map.len(),
        map.keys()
    );
    let worst = |f: &dyn Fn(&Seen) -> f64| map.values().map(f).fold(f64::NEG_INFINITY, f64::max);
    Run {
        witness_p99,
        witness_late,
        node_cpu: 100.0 * (c1 - c0) as f64 * 1e-9 / seconds / n as f64,
        // Each node's median report p99, then the worst node.
        lateness_p99_worst: worst(&|s| {
            let mut v = s.p99_us.clone();
            v.sort_by(f64::total_cmp);
            flexcrank::stats::percentile(&v, 50.0)
        }),
        overruns: map.values().map(|s| s.overruns.1 - s.overruns.0).sum(),
        overruns_worst: worst(&|s| s.overruns.1 - s.overruns.0),
        rate_min: map
            .values()
            .map(|s| s.rate_min)
            .fold(f64::INFINITY, f64::min),
        rtf_min: map
            .values()
            .map(|s| s.rtf_min)
            .fold(f64::INFINITY, f64::min),
        states: s1 - s0,
        reports: map.values().map(|s| s.p99_us.len()).sum(),
    }
}

/// The CPU time the processes `pids` have run, all their threads, ns
/// (/proc/PID/task/TID/schedstat's first field: exact, where the clock
/// ticks of /proc/PID/stat sample a 1-kHz node's short runs badly).
fn cpu_ns(pids: &[u32]) -> u64 {
    let mut sum = 0;
    for p in pids {
        let Ok(tasks) = std::fs::read_dir(format!("/proc/{p}/task")) else {
            continue;
        };
        for t in tasks.flatten() {
            let text = std::fs::read_to_string(t.path().join("schedstat")).unwrap_or_default();
            sum += text
                .split_whitespace()
                .next()
                .and_then(|v| v.parse::<u64>().ok())
                .unwrap_or(0);
        }
    }
    sum
}

/// The host's floor during a run: a wake-up loop on the plants' CPU at
/// SCHED_FIFO priority 51, above the nodes' tick threads (50), so that
/// neither they nor the nodes' other threads delay it and what is left is
/// the host's (the vCPU's stalls, the kernel's own sections), under the
/// same hour's noise as the nodes. Its ticks fall halfway between the
/// rigs' phases. From `from` to `to`: the median of its 1-s windows' p99,
/// as the nodes report theirs, and its wake-ups over one period late.
/// Without SCHED_FIFO (not root) it says so and is at normal priority.
fn witness(n: usize, from: Instant, to: Instant) -> std::thread::JoinHandle<(f64, usize)> {
    std::thread::spawn(move || {
        // The process is pinned to the controllers' CPU by now, which
        // pin_to would hold against it: the thread's own mask, directly.
        // SAFETY: a zeroed cpu_set_t is empty; CPU_SET stays within it;
        // sched_setaffinity(0) sets this thread's mask from it.
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(PLANT_CPU, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        assert_eq!(r, 0, "pin the witness to CPU {PLANT_CPU}");
        let param = libc::sched_param { sched_priority: 51 };
        // SAFETY: pthread_self is this thread; param is a valid sched_param.
        let r =
            unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if r != 0 {
            eprintln!(
                "capacity: the witness runs at normal priority (SCHED_FIFO refused: error {r})"
            );
        }
        std::thread::sleep(from.saturating_duration_since(Instant::now()));
        let period = Duration::from_millis(1);
        let phase = Duration::from_secs_f64(1e-3 * 0.5 / n as f64);
        let pacer = Pacer::with_phase(period, Duration::ZERO, Some(phase));
        let mut windows: Vec<f64> = Vec::new();
        let mut window: Vec<f64> = Vec::with_capacity(1000);
        let mut late = 0;
        let mut k = 0;
        while Instant::now() < to {
            k += 1;
            let us = pacer.wait(k) as f64 * 1e-3;
            if us > 1000.0 {
                late += 1;
            }
            window.push(us);
            if window.len() == 1000 {
                window.sort_by(f64::total_cmp);
                windows.push(flexcrank::stats::percentile(&window, 99.0));
                window.clear();
            }
        }
        windows.sort_by(f64::total_cmp);
        (flexcrank::stats::percentile(&windows, 50.0), late)
    })
}

fn bare(seconds: f64) -> (f64, usize) {
    let h = std::thread::spawn(move || {
        pin_to(&[PLANT_CPU]).expect("pin the bare loop");
        let (mut late, _) = measure_wakeups((seconds * 1000.0) as u64, Duration::from_millis(1));
        let beyond = late.iter().filter(|&&us| us > 1000.0).count();
        late.sort_by(f64::total_cmp);
        (flexcrank::stats::percentile(&late, 99.0), beyond)
    });
    h.join().expect("the bare loop")
}

fn main() {
    if std::env::var("ISOLATED_NET").is_err() && std::env::var("FLEXCRANK_TEST_ISOLATED").is_err() {
        eprintln!("capacity: run inside a loopback-only namespace: ../shared/tools/isolated-net target/release/examples/capacity");
        std::process::exit(2);
    }
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args.next().map_or(15.0, |a| a.parse().expect("SECONDS"));
    let mut ns: Vec<usize> = args.map(|a| a.parse().expect("N")).collect();
    if ns.is_empty() {
        ns = vec![1, 2, 4, 6, 8];
    }
    // BENCH_CPU_LATENCY=US: a PM QoS request held across the floor and
    // every run, as node_bench does (docs/realtime.md).
    let _latency = std::env::var("BENCH_CPU_LATENCY").ok().map(|v| {
        let us: i32 = v.parse().expect("BENCH_CPU_LATENCY: a latency in µs");
        let held = hold_cpu_latency(us).expect("hold the CPU latency request");
        println!("CPU wake-up latency request: {us} µs held on {LATENCY_DEVICE} for the whole run");
        held
    });
    let (bare_p99, bare_late) = bare(seconds);
    println!(
        "the bare loop on CPU {PLANT_CPU}, {seconds} s: lateness p99 {bare_p99:.1} µs, {bare_late} wake-ups over one period late"
    );
    // Threads inherit their creator's CPUs: pinned before the runtime and
    // DDS start, every controller thread runs on the other CPU.
    pin_to(&[CONTROLLER_CPU]).expect("pin the controllers");
    let rt = tokio::runtime::Runtime::new().expect("a tokio runtime");
    let phased = std::env::var("BENCH_UNPHASED").is_err();
    let best_effort = match std::env::var("BENCH_QOS").as_deref() {
        Err(_) | Ok("reliable") => false,
        Ok("best_effort") => true,
        Ok(other) => panic!("BENCH_QOS: reliable or best_effort, not {other}"),
    };
    if best_effort {
        println!("state and commands best effort (qos_overrides)");
    }
    if phased {
        println!("rig k of N ticks at k/N of the period past the whole milliseconds (node.tick_phase_us)");
    } else {
        println!("each rig counts its ticks from its own start (node.tick_phase_us -1)");
    }
    let mut fits = 0;
    let mut fits_now = 0;
    for &n in &ns {
        let r = rt.block_on(run(n, seconds, phased, best_effort));
        let ok =
            r.lateness_p99_worst <= 1.1 * bare_p99.max(1.0) && r.overruns_worst <= bare_late as f64;
        println!(
            "N = {n}: worst node's lateness p99 {:.1} µs ({:.2}× the bare loop's), overruns {} (bare loop {bare_late}), tick rate ≥ {:.1} Hz, real-time factor ≥ {:.4}, {} states to the controllers ({:.0}/s per rig), {} reports: {}",
            r.lateness_p99_worst,
            r.lateness_p99_worst / bare_p99.max(1.0),
            r.overruns,
            r.rate_min,
            r.rtf_min,
            r.states,
            r.states as f64 / (seconds + 2.0) / n as f64,
            r.reports,
            if ok { "fits" } else { "does not fit" }
        );
        println!(
            "N = {n}, per node: the worst node's overruns {} (bare loop {bare_late})",
            r.overruns_worst
        );
        let ok_now = r.lateness_p99_worst <= 1.1 * r.witness_p99.max(1.0)
            && r.overruns_worst <= r.witness_late as f64;
        println!(
            "N = {n}, against the host's floor during the run (a wake-up loop above the nodes' priority on their CPU): lateness p99 {:.1} µs, {} wake-ups over one period late; the worst node {:.2}×, overruns {}: {}",
            r.witness_p99,
            r.witness_late,
            r.lateness_p99_worst / r.witness_p99.max(1.0),
            r.overruns_worst,
            if ok_now { "fits" } else { "does not fit" }
        );
        println!(
            "N = {n}, CPU: each node {:.1} % of a core on average, all {n} {:.1} % of the plants' CPU",
            r.node_cpu,
            r.node_cpu * n as f64
        );
        if ok_now && n > fits_now {
            fits_now = n;
        }
        if ok && n > fits {
            fits = n;
        }
    }
    println!("1-kHz hil.yaml plants that fit on one CPU: {fits} (of N tried: {ns:?})");
    println!("1-kHz hil.yaml plants that fit on one CPU, against the host's floor during each run: {fits_now} (of N tried: {ns:?})");
}
