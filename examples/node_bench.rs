//! Real-time benchmark of the node, run inside a private network namespace:
//!
//! ```text
//! cargo build --release --bins --examples
//! ../shared/tools/isolated-net target/release/examples/node_bench [SECONDS]
//! ```
//! (any loopback-only namespace will do; see tests/run for one made by hand).
//!
//! 1. The node at 1 kHz, real time, config/hil.yaml, for SECONDS (default
//!    60): a ros2-client controller answers every mechanism_state with a
//!    new command; the command-to-state latency is the wall time from
//!    publishing a command to receiving the first state that applied it.
//!    Tick lateness and overruns come from /diagnostics, CPU from each
//!    thread's /proc/PID/task/TID/schedstat (the scheduler's run time).
//!    BENCH_NODE_CPUS=LIST pins the node with taskset, BENCH_BEST_EFFORT=1
//!    makes the controller read best effort, BENCH_RECORD=DIR records a bag,
//!    BUSY_WAIT_US=N sets node.busy_wait_us, BENCH_FOXGLOVE=1 serves the
//!    Foxglove live view with one client subscribed to every channel.
//!    BENCH_NODE_PARAMS="NAME:=VALUE ..." passes more parameters to the
//!    node (a lighter model shows what the node costs besides its solve).
//!    BENCH_NODE_FLOOR=1 runs it once more with one KED step per tick
//!    (the solve all but free) and prints the node's CPU over that floor.
//!    BENCH_VISUALS_DELTA=N runs it N more times with /tf, the markers and
//!    the live view off (node.publish_tf false, one picture only),
//!    alternating with N − 1 more runs with them on, and prints the CPU
//!    they cost: the median of each on-run against the off-runs beside it.
//! 2. Before and after 1, the bare wake-up loop of `examples/wakeup`
//!    (BENCH_BARE_SECONDS each, default half of SECONDS) on the node's CPUs: the host's
//!    floor. Prints the node's tick-lateness p99 over the floor's (both the
//!    median of 1-s periods) and its overruns beside the floor's wake-ups
//!    more than one period late.
//! 3. Lockstep with the same controller for 5 s: cycles per second.
//!
//! BENCH_SECURE=KEYSTORE runs 1 once more with SROS2 (docs/security.md):
//! the node with ROS_SECURITY_STRATEGY=Enforce on its enclave /flexcrank,
//! the controller on /peer, and prints the secure run's CPU, lateness
//! ratio, overruns and latency p99 beside the plain run's. Make the
//! keystore with the governance docs/security.md recommends, as the
//! controller is RustDDS too, and for the secure run's domain, 69:
//! `ROS_DOMAIN_ID=69 DATA_PROTECTION=NONE METADATA_PROTECTION=ENCRYPT
//! tests/peers/sros2/make-keystore.sh KEYSTORE /flexcrank /peer`.
//!
//! BENCH_CPU_LATENCY=US holds a PM QoS request of US µs on
//! /dev/cpu_dma_latency for the whole invocation (root only), as the
//! node's `node.cpu_dma_latency_us` does: the floor and the node run under
//! the same request, so that their ratio compares like with like. The
//! request is system-wide; the node itself is started without one.

mod common;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use flexcrank::ros::msgs::{DiagnosticArray, Float64, MechanismState};
use flexcrank::ros::node::make_context;
use flexcrank::ros::pacer::{hold_cpu_latency, measure_wakeups, pin_to, LATENCY_DEVICE};
use flexcrank::ros::params::Params;
use flexcrank::ros::topics::reliable;
use futures::{SinkExt, StreamExt};

/// BENCH_SECURE's keystore.
fn secure_keystore() -> Option<std::path::PathBuf> {
    std::env::var_os("BENCH_SECURE").map(std::path::PathBuf::from)
}

/// The controller's context: SROS2 on enclave /peer of BENCH_SECURE's
/// keystore where `secure`.
fn controller_context(domain: u16, secure: bool) -> ros2_client::Context {
    if !secure {
        return make_context(domain, false).unwrap();
    }
    let request = flexcrank::ros::security::Request {
        keystore: secure_keystore().expect("BENCH_SECURE"),
        enclave: "/peer".into(),
        strategy: flexcrank::ros::security::Strategy::Enforce,
    };
    let enclave = flexcrank::ros::security::open_enclave(&request)
        .unwrap_or_else(|e| panic!("node_bench: BENCH_SECURE: {e}"));
    flexcrank::ros::node::make_secure_context(domain, false, Some(&enclave)).unwrap()
}

fn start(domain: u16, extra: &[&str], foxglove: bool, secure: bool) -> Child {
    let cfg = CONFIG;
    let mut args: Vec<String> = vec!["node".into(), "--config".into(), cfg.into()];
    // BENCH_RECORD=DIR: record a bag too (to measure what recording costs).
    if let Ok(dir) = std::env::var("BENCH_RECORD") {
        args.extend([
            "--record".into(),
            format!("{dir}-{domain}"),
            "--overwrite".into(),
        ]);
    }
    // BENCH_FOXGLOVE=1: serve the live view (see foxglove_client).
    if foxglove {
        args.extend(["--foxglove".into(), foxglove_address(domain)]);
    }
    args.extend(["--ros-args", "-p", "node.command_timeout:=10.0", "-p"].map(String::from));
    args.push(format!(
        "node.busy_wait_us:={}",
        std::env::var("BUSY_WAIT_US").unwrap_or_else(|_| "0.0".into())
    ));
    // BENCH_NODE_PARAMS="NAME:=VALUE ...": more parameters for the node,
    // e.g. a lighter model to measure what the node costs besides its
    // solve.
    if let Ok(list) = std::env::var("BENCH_NODE_PARAMS") {
        for p in list.split_whitespace() {
            args.extend(["-p".into(), p.into()]);
        }
    }
    // BENCH_NODE_CPUS=LIST: pin the node (all its threads) to these CPUs
    // with taskset, e.g. 1 for one core.
    let mut cmd = match std::env::var("BENCH_NODE_CPUS") {
        Ok(cpus) => {
            let mut c = Command::new("taskset");
            c.args(["-c", &cpus]).arg(common::flexcrank_exe());
            c
        }
        Err(_) => Command::new(common::flexcrank_exe()),
    };
    if secure {
        cmd.env("ROS_SECURITY_ENABLE", "true")
            .env(
                "ROS_SECURITY_KEYSTORE",
                secure_keystore().expect("BENCH_SECURE"),
            )
            .env("ROS_SECURITY_STRATEGY", "Enforce");
    }
    cmd.args(&args)
        .args(extra)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(node_log(domain)).expect("the node's log file"))
        .spawn()
        .expect("start the node (build it first: cargo build --release)")
}

/// Where the node of `domain` logs (its stderr), in the temp directory.
fn node_log(domain: u16) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("node_bench-{}-{domain}.log", std::process::id()))
}

/// Waits (10 s each) until the node of `domain` reads the controller's
/// commands and writes its states; ends the bench if it does not.
async fn discover(
    cmd: &ros2_client::Publisher<Float64>,
    ms: &ros2_client::Subscription<MechanismState>,
    node: &ros2_client::Node,
    child: &mut Child,
    domain: u16,
) {
    let wait = Duration::from_secs(10);
    if tokio::time::timeout(wait, cmd.wait_for_subscription(node))
        .await
        .is_err()
        || tokio::time::timeout(wait, ms.wait_for_publisher(node))
            .await
            .is_err()
    {
        no_discovery(child, domain);
    }
}

/// Ends the bench when the node did not appear: says whether it exited
/// (with what it logged) or is still running undiscovered.
fn no_discovery(child: &mut Child, domain: u16) -> ! {
    let log = node_log(domain);
    match child.try_wait() {
        Ok(Some(status)) => {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            eprintln!("node_bench: the node exited ({status}) before discovery; it said:\n{text}");
        }
        _ => {
            let _ = child.kill();
            eprintln!(
                "node_bench: the node was not discovered within 10 s (its log: {})",
                log.display()
            );
        }
    }
    std::process::exit(1);
}

/// A task's CPU time in ns and its number of runs on a CPU (each wake-up
/// is one): the first and third fields of its schedstat, the scheduler's
/// exact run time. (utime + stime of /proc/PID/stat are sampled at the
/// kernel's tick, which aliases with a thread waking at 1 kHz: they read
/// 30 % low or high from run to run.)
fn run_of(schedstat: &str) -> (u64, u64) {
    let text = std::fs::read_to_string(schedstat).unwrap_or_default();
    let mut f = text.split_whitespace().map(|v| v.parse().unwrap_or(0));
    let ns = f.next().unwrap_or(0);
    let runs = f.nth(1).unwrap_or(0);
    (ns, runs)
}

/// CPU ns and runs per thread name (threads of one name summed).
fn thread_runs(pid: u32) -> std::collections::BTreeMap<String, (u64, u64)> {
    let mut out = std::collections::BTreeMap::new();
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return out;
    };
    for t in tasks.flatten() {
        let name = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        let (ns, runs) = run_of(&t.path().join("schedstat").to_string_lossy());
        let e = out.entry(name.trim().to_string()).or_insert((0, 0));
        e.0 += ns;
        e.1 += runs;
    }
    out
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    flexcrank::stats::percentile(v, p)
}

struct Peer {
    node: ros2_client::Node,
    cmd: ros2_client::Publisher<Float64>,
    ms: ros2_client::Subscription<MechanismState>,
    diag: ros2_client::Subscription<DiagnosticArray>,
}

fn peer(ctx: &ros2_client::Context) -> Peer {
    let mut node = flexcrank::ros::peer::node(ctx, "bench_controller").unwrap();
    let topic = |n: &str, p: &str, t: &str| flexcrank::ros::peer::topic(&node, n, p, t).unwrap();
    let tc = topic("/torque_command", "std_msgs", "Float64");
    let td = topic("/diagnostics", "diagnostic_msgs", "DiagnosticArray");
    // BENCH_BEST_EFFORT=1: the controller reads mechanism_state best
    // effort (no ACKNACK per sample back to the node).
    let qos = if std::env::var_os("BENCH_BEST_EFFORT").is_some() {
        flexcrank::ros::topics::best_effort(10)
    } else {
        reliable(10)
    };
    let tm = flexcrank::ros::peer::topic_with(
        &node,
        "/mechanism_state",
        "flexcrank_msgs",
        "MechanismState",
        &qos,
    )
    .unwrap();
    Peer {
        cmd: node.create_publisher(&tc, None).unwrap(),
        ms: node.create_subscription(&tm, None).unwrap(),
        diag: node.create_subscription(&td, None).unwrap(),
        node,
    }
}

/// Where the node of `domain` serves the live view.
fn foxglove_address(domain: u16) -> String {
    format!("127.0.0.1:{}", 8700 + domain)
}

/// One Foxglove client on the live view at `addr`: subscribes to every
/// channel advertised and counts the messages it reads.
async fn foxglove_client(addr: String, count: std::sync::Arc<std::sync::atomic::AtomicU64>) {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    use tokio_tungstenite::tungstenite::Message;
    let mut req = format!("ws://{addr}").into_client_request().unwrap();
    let protocol = "foxglove.sdk.v1".parse().unwrap();
    req.headers_mut().insert("sec-websocket-protocol", protocol);
    let (mut ws, _) = tokio_tungstenite::connect_async(req)
        .await
        .expect("connect to the live view");
    let mut id = 0u32;
    while let Some(Ok(m)) = ws.next().await {
        match m {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap_or_default();
                if v["op"] != "advertise" {
                    continue;
                }
                let mut subs = Vec::new();
                for c in v["channels"].as_array().into_iter().flatten() {
                    id += 1;
                    subs.push(serde_json::json!({"id": id, "channelId": c["id"]}));
                }
                let op = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                if ws.send(Message::Text(op.to_string().into())).await.is_err() {
                    return;
                }
            }
            Message::Binary(_) => {
                count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
            _ => {}
        }
    }
}

/// Part 1 of the module doc: the node in real time for `seconds`, with
/// `extra` arguments; prints what it measured.
async fn real_time(
    domain: u16,
    extra: &[&str],
    foxglove: bool,
    seconds: f64,
    secure: bool,
) -> RealTime {
    let mut child = start(domain, extra, foxglove, secure);
    let ctx = controller_context(domain, secure);
    let mut p = peer(&ctx);
    let spinner = p.node.spinner().unwrap();
    let spin = tokio::spawn(async move {
        let _ = spinner.spin().await;
    });
    discover(&p.cmd, &p.ms, &p.node, &mut child, domain).await;
    // The node listens before it joins DDS: after discovery it serves.
    let fox_count = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let fox_task = foxglove.then(|| {
        tokio::spawn(foxglove_client(
            foxglove_address(domain),
            std::sync::Arc::clone(&fox_count),
        ))
    });
    tokio::time::sleep(Duration::from_millis(500)).await;
    let fox0 = fox_count.load(std::sync::atomic::Ordering::Relaxed);
    let (threads0, t_cpu0) = (thread_runs(child.id()), Instant::now());
    // The process's CPU: its threads' sum (its own schedstat is its main
    // thread's).
    let cpu0: u64 = threads0.values().map(|t| t.0).sum();
    let rows = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let diag_task = {
        let diag = p.diag;
        let rows = std::sync::Arc::clone(&rows);
        tokio::spawn(async move {
            let s = diag.async_stream();
            futures::pin_mut!(s);
            while let Some(Ok((d, _))) = s.next().await {
                rows.lock().unwrap().push((
                    flexcrank::ros::peer::diag_number(&d, "tick_lateness_p99_us"),
                    flexcrank::ros::peer::diag_number(&d, "tick_lateness_max_us"),
                    flexcrank::ros::peer::diag_number(&d, "overruns"),
                    flexcrank::ros::peer::diag_number(&d, "real_time_factor"),
                    flexcrank::ros::peer::diag_number(&d, "bag_dropped"),
                    d.status[0].level,
                    flexcrank::ros::peer::diag_number(&d, "solver_time_per_tick_mean_us"),
                ));
            }
        })
    };
    let mut latencies = Vec::new();
    let mut pending: std::collections::VecDeque<(f64, Instant)> = Default::default();
    let stream = p.ms.async_stream();
    futures::pin_mut!(stream);
    let t0 = Instant::now();
    let mut seq = 0u64;
    while t0.elapsed().as_secs_f64() < seconds {
        let Ok(Some(Ok((m, _)))) =
            tokio::time::timeout(Duration::from_secs(1), stream.next()).await
        else {
            continue;
        };
        // The node applies the latest command at each tick; commands that a
        // later one superseded before a tick are never applied.
        if let Some(i) = pending.iter().position(|&(v, _)| v == m.torque_command) {
            latencies.push(pending[i].1.elapsed().as_secs_f64() * 1e3);
            pending.drain(..=i);
        }
        seq += 1;
        // Every command a different value (to find the state that applied
        // it), alternating in sign so that the crank does not spin up: a
        // torque of one sign for a minute would reach node.max_speed and
        // trip the simulation, which then stops solving.
        let sign = if seq.is_multiple_of(2) { 1.0 } else { -1.0 };
        let v = sign * 1e-6 * (seq % 100_000) as f64;
        p.cmd.publish(Float64 { data: v }).unwrap();
        pending.push_back((v, Instant::now()));
    }
    let threads1 = thread_runs(child.id());
    let cpu1: u64 = threads1.values().map(|t| t.0).sum();
    let fox_messages = fox_count.load(std::sync::atomic::Ordering::Relaxed) - fox0;
    let wall_ns = t_cpu0.elapsed().as_secs_f64() * 1e9;
    let cpu = cpu1.saturating_sub(cpu0) as f64 / wall_ns * 100.0;
    // Each thread's % of one core, and its runs per 1-ms tick: each run is
    // a wake-up, whose cost on this VM the bare loop measures.
    let per_thread: Vec<(String, f64, f64)> = threads1
        .iter()
        .map(|(name, &(ns1, runs1))| {
            let (ns0, runs0) = threads0.get(name).copied().unwrap_or((0, 0));
            let cpu = ns1.saturating_sub(ns0) as f64 / wall_ns * 100.0;
            let per_tick = runs1.saturating_sub(runs0) as f64 / (wall_ns / 1e6);
            (name.clone(), cpu, per_tick)
        })
        .collect();
    // SAFETY: kill(2) on our child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let _ = child.wait();
    let _ = std::fs::remove_file(node_log(domain));
    diag_task.abort();
    if let Some(t) = fox_task {
        t.abort();
    }
    let rows = rows.lock().unwrap().clone();
    drop(p.node);
    let _ = tokio::time::timeout(Duration::from_secs(1), spin).await;
    drop(ctx);
    let worst_p99 = rows.iter().map(|r| r.0).fold(0.0f64, f64::max);
    let mut p99s: Vec<f64> = rows.iter().map(|r| r.0).collect();
    let median_p99 = pct(&mut p99s, 50.0);
    let worst_max = rows.iter().map(|r| r.1).fold(0.0f64, f64::max);
    let overruns = rows.last().map_or(f64::NAN, |r| r.2);
    let mut rtf: Vec<f64> = rows.iter().map(|r| r.3).collect();
    if rows.iter().any(|r| r.5 >= 2) {
        println!("  WARNING: the node reported ERROR (tripped) during the measurement: the figures below are not those of a running simulation");
    }
    println!(
        "real time, 1 kHz, {seconds} s, {} diagnostics periods:",
        rows.len()
    );
    println!(
        "  tick lateness p99 per 1-s period: median {median_p99:.1} µs, worst {worst_p99:.1} µs; max {worst_max:.1} µs; overruns {overruns}"
    );
    println!("  real-time factor median {:.4}", pct(&mut rtf, 50.0));
    let mut solve: Vec<f64> = rows.iter().map(|r| r.6).collect();
    let solve = pct(&mut solve, 50.0);
    println!(
        "  solver time per tick: median of 1-s means {solve:.1} µs ({:.1} % of one core at 1 kHz)",
        solve / 10.0
    );
    if let Some(r) = rows.last().filter(|r| r.4.is_finite()) {
        println!("  bag samples dropped: {}", r.4);
    }
    let latency_p99 = pct(&mut latencies, 99.0);
    println!(
        "  command-to-state latency: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms ({} samples)",
        pct(&mut latencies, 50.0),
        latency_p99,
        latencies.last().copied().unwrap_or(f64::NAN),
        latencies.len()
    );
    println!("  node CPU: {cpu:.1} % of one core");
    if foxglove {
        println!("  Foxglove client: {fox_messages} messages over the measurement");
    }
    let list = |f: &dyn Fn(&(String, f64, f64)) -> String| {
        per_thread.iter().map(f).collect::<Vec<_>>().join(", ")
    };
    println!(
        "  per thread, % of one core: {}",
        list(&|(n, c, _)| format!("{n} {c:.1}"))
    );
    println!(
        "  per thread, runs (wake-ups) per 1-ms tick: {}",
        list(&|(n, _, r)| format!("{n} {r:.2}"))
    );
    RealTime {
        median_p99,
        overruns,
        cpu,
        latency_p99,
        runs_per_tick: per_thread.iter().map(|t| t.2).sum(),
    }
}

/// The config every run uses.
const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/hil.yaml");

/// The parameters of the config every run uses.
fn config_params() -> Params {
    let text = std::fs::read_to_string(CONFIG).expect("config/hil.yaml");
    Params::from_yaml(&text, "flexcrank").expect("config/hil.yaml")
}

/// What the bare wake-up loop measured.
struct Floor {
    /// The median over 1-s periods of each period's p99, µs.
    p99: f64,
    /// Wake-ups more than one period late.
    late: usize,
    /// The loop thread's CPU time per wake-up, µs: what a thread that
    /// sleeps and wakes once costs this host, before any work.
    cpu_per_wake_us: f64,
}

/// The bare wake-up loop for `seconds` at 1 kHz, on the CPUs the node is
/// pinned to (node.cpu_affinity of the config, or BENCH_NODE_CPUS).
fn floor(seconds: u64, cpus: &[usize]) -> Floor {
    let cpus = cpus.to_vec();
    let (late_us, cpu_per_wake_us) = std::thread::spawn(move || {
        if !cpus.is_empty() {
            pin_to(&cpus).expect("pin the bare loop to the node's CPUs");
        }
        let me = "/proc/thread-self/schedstat";
        let (ns0, runs0) = run_of(me);
        let (late_us, _) = measure_wakeups(seconds * 1000, Duration::from_millis(1));
        let (ns1, runs1) = run_of(me);
        let per = ns1.saturating_sub(ns0) as f64 / 1e3 / runs1.saturating_sub(runs0).max(1) as f64;
        (late_us, per)
    })
    .join()
    .expect("the bare loop");
    let mut p99s: Vec<f64> = late_us
        .chunks(1000)
        .map(|c| pct(&mut c.to_vec(), 99.0))
        .collect();
    Floor {
        p99: pct(&mut p99s, 50.0),
        late: late_us.iter().filter(|&&l| l > 1000.0).count(),
        cpu_per_wake_us,
    }
}

/// The CPUs the node runs on: BENCH_NODE_CPUS (taskset's list, single
/// ids or ranges a-b), else the config's node.cpu_affinity.
fn node_cpus() -> Vec<usize> {
    if let Ok(list) = std::env::var("BENCH_NODE_CPUS") {
        return list
            .split(',')
            .flat_map(|part| {
                let (a, b) = part.split_once('-').unwrap_or((part, part));
                let (a, b): (usize, usize) = (a.trim().parse().unwrap(), b.trim().parse().unwrap());
                a..=b
            })
            .collect();
    }
    config_params()
        .node
        .cpu_affinity
        .iter()
        .map(|&c| c as usize)
        .collect()
}

/// What a real-time run measured.
struct RealTime {
    median_p99: f64,
    overruns: f64,
    cpu: f64,
    /// Command-to-state latency p99, ms.
    latency_p99: f64,
    /// All the node's threads' runs per 1-ms tick.
    runs_per_tick: f64,
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let seconds: f64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(60.0);
    if std::env::var("ISOLATED_NET").is_err() && std::env::var("FLEXCRANK_TEST_ISOLATED").is_err() {
        eprintln!("node_bench: run inside a loopback-only network namespace (../shared/tools/isolated-net)");
        std::process::exit(2);
    }
    // Half the node's time before and half after: the same time in all, so
    // that the counts of late wake-ups compare directly.
    let bare_seconds: u64 = std::env::var("BENCH_BARE_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(((seconds / 2.0).ceil() as u64).max(1));
    let cpus = node_cpus();
    // BENCH_CPU_LATENCY=US: one request held across the floor and the node
    // (the kernel drops it when `_latency` closes, at exit).
    let _latency = std::env::var("BENCH_CPU_LATENCY").ok().map(|v| {
        let us = v
            .parse::<i32>()
            .ok()
            .filter(|&us| us >= 0)
            .unwrap_or_else(|| {
                eprintln!("node_bench: BENCH_CPU_LATENCY={v:?} is not a latency in µs (0 or more)");
                std::process::exit(2);
            });
        let held = hold_cpu_latency(us).unwrap_or_else(|e| {
            eprintln!(
                "node_bench: BENCH_CPU_LATENCY={us}: cannot hold a request on {LATENCY_DEVICE}: {}",
                e.source
            );
            std::process::exit(2);
        });
        println!("CPU wake-up latency request: {us} µs held on {LATENCY_DEVICE} for the whole run");
        held
    });

    // 2. The floor before, 1. the node, 2. the floor after.
    let before = floor(bare_seconds, &cpus);
    let foxglove = std::env::var_os("BENCH_FOXGLOVE").is_some();
    let node = real_time(71, &[], foxglove, seconds, false).await;
    let after = floor(bare_seconds, &cpus);
    let bare_p99 = 0.5 * (before.p99 + after.p99);
    println!(
        "bare wake-up loop, {bare_seconds} s before and after, CPUs {cpus:?}: p99 per 1-s period median {:.1} µs before, {:.1} µs after; wake-ups more than 1 period late {} before, {} after",
        before.p99, after.p99, before.late, after.late
    );
    println!(
        "  node over the floor: tick lateness p99 {:.2}x the bare loop's (mean of before and after); overruns {} against the bare loop's {} late wake-ups",
        node.median_p99 / bare_p99,
        node.overruns,
        // The node's run against both halves of the floor: the same time.
        before.late + after.late
    );
    let per_wake = 0.5 * (before.cpu_per_wake_us + after.cpu_per_wake_us);
    println!(
        "  wake-up cost: the bare loop's thread ran {:.1} µs of CPU per wake-up ({:.1} before, {:.1} after); the node's threads ran {:.2} times per tick, {:.1} % of one core at that cost per run (an estimate: a thread woken by another costs less than a timer wake-up; node CPU {:.1} %)",
        per_wake,
        before.cpu_per_wake_us,
        after.cpu_per_wake_us,
        node.runs_per_tick,
        node.runs_per_tick * per_wake / 10.0,
        node.cpu
    );
    if secure_keystore().is_some() {
        println!("the same node with SROS2 (BENCH_SECURE: enclaves /flexcrank and /peer, Enforce)");
        let sec = real_time(69, &[], foxglove, seconds, true).await;
        println!(
            "  secure against plain: node CPU {:.1} % against {:.1} % ({:+.1} points); tick lateness p99 {:.2}x against {:.2}x the bare loop's; overruns {} against {}; command-to-state latency p99 {:.3} ms against {:.3} ms",
            sec.cpu,
            node.cpu,
            sec.cpu - node.cpu,
            sec.median_p99 / bare_p99,
            node.median_p99 / bare_p99,
            sec.overruns,
            node.overruns,
            sec.latency_p99,
            node.latency_p99
        );
    }
    if let Some(rounds) = std::env::var("BENCH_VISUALS_DELTA")
        .ok()
        .map(|v| v.parse::<usize>().unwrap_or(1).max(1))
    {
        // This VM's speed drifts by several points of a core between
        // runs, so the two set-ups alternate (off, on, off, on, ...) and
        // each on-run is set against the mean of the off-runs beside it.
        let off = [
            "-p",
            "node.publish_tf:=false",
            "-p",
            "node.visual_rate:=0.001",
        ];
        let mut on_cpu = vec![node.cpu];
        let mut off_cpu = Vec::new();
        for k in 0..rounds {
            off_cpu.push(
                real_time(73 + 2 * k as u16, &off, false, seconds, false)
                    .await
                    .cpu,
            );
            if k + 1 < rounds {
                on_cpu.push(
                    real_time(74 + 2 * k as u16, &[], foxglove, seconds, false)
                        .await
                        .cpu,
                );
            }
        }
        // On-run k sits between off-runs k − 1 and k (the first has only
        // the one after it).
        let mut deltas: Vec<f64> = on_cpu
            .iter()
            .enumerate()
            .map(|(k, on)| {
                let before = k.checked_sub(1).map(|i| off_cpu[i]);
                let after = off_cpu.get(k).copied();
                let base = match (before, after) {
                    (Some(b), Some(a)) => 0.5 * (a + b),
                    (Some(x), None) | (None, Some(x)) => x,
                    (None, None) => f64::NAN,
                };
                on - base
            })
            .collect();
        let list = |v: &[f64]| {
            v.iter()
                .map(|c| format!("{c:.1}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!(
            "  /tf, markers at 30 Hz{}: {:.1} % of one core against {:.1} % without them: +{:.1} points",
            if foxglove {
                " and one Foxglove client"
            } else {
                ""
            },
            pct(&mut on_cpu.clone(), 50.0),
            pct(&mut off_cpu.clone(), 50.0),
            pct(&mut deltas, 50.0)
        );
        println!(
            "  alternating runs: with {} %, without {} %; median of the paired differences above",
            list(&on_cpu),
            list(&off_cpu)
        );
    }

    // BENCH_NODE_FLOOR=1: the same node with one KED step per tick, the
    // solve all but free: what the node costs besides its solver.
    if std::env::var_os("BENCH_NODE_FLOOR").is_some() {
        let dt = format!("dt:={}", 1.0 / config_params().node.publish_rate);
        println!(
            "the node's floor: the same node with one KED step per tick (formulation:=ked {dt})"
        );
        let floor = real_time(
            70,
            &["-p", "formulation:=ked", "-p", &dt],
            foxglove,
            seconds,
            false,
        )
        .await;
        println!(
            "  node CPU over its floor: {:.1} % against {:.1} %, {:+.1} points of one core",
            node.cpu,
            floor.cpu,
            node.cpu - floor.cpu
        );
    }

    // 3. Lockstep.
    let domain = 72;
    let mut child = start(domain, &["-p", "node.lockstep:=true"], false, false);
    let ctx = make_context(domain, false).unwrap();
    let p = peer(&ctx);
    let spinner = {
        let mut n = p.node;
        let s = n.spinner().unwrap();
        (n, s)
    };
    let (node, s) = spinner;
    let spin = tokio::spawn(async move {
        let _ = s.spin().await;
    });
    discover(&p.cmd, &p.ms, &node, &mut child, domain).await;
    let stream = p.ms.async_stream();
    futures::pin_mut!(stream);
    // Prime: repeat until the first state comes.
    loop {
        p.cmd.publish(Float64 { data: 0.01 }).unwrap();
        if let Ok(Some(_)) = tokio::time::timeout(Duration::from_millis(200), stream.next()).await {
            break;
        }
    }
    while let Ok(Some(_)) = tokio::time::timeout(Duration::from_millis(100), stream.next()).await {}
    let t0 = Instant::now();
    let mut cycles = 0u64;
    while t0.elapsed() < Duration::from_secs(5) {
        p.cmd.publish(Float64 { data: 0.01 }).unwrap();
        match tokio::time::timeout(Duration::from_secs(1), stream.next()).await {
            Ok(Some(Ok(_))) => cycles += 1,
            _ => break,
        }
    }
    println!(
        "lockstep with a ros2-client controller: {:.0} cycles/s",
        cycles as f64 / t0.elapsed().as_secs_f64()
    );
    // SAFETY: kill(2) on our child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let _ = child.wait();
    let _ = std::fs::remove_file(node_log(domain));
    drop(node);
    let _ = tokio::time::timeout(Duration::from_secs(1), spin).await;
    drop(ctx);
}
