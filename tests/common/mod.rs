//! Shared by the tests that start DDS participants: they must run inside
//! the private loopback-only network namespace that `tests/run` makes.

#![allow(dead_code)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use flexcrank::ros::msgs::{DiagnosticArray, Float64, MechanismState};
use flexcrank::ros::topics::reliable;
use ros2_client::dds::rustdds::Topic;
use ros2_client::QosProfile;

/// Held by a test that closes a real-time loop with a Python peer for its
/// whole run: on two cores, two such loops plus their nodes compete for
/// the CPU, and a controller that is starved of it goes unstable (a PI
/// loop with a 250 rad/s crossover loses its phase margin to ~6 ms of
/// delay), which says nothing about the node.
pub fn realtime_slot() -> std::sync::MutexGuard<'static, ()> {
    static SLOT: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SLOT.lock().unwrap_or_else(|e| e.into_inner())
}

/// Panics unless this process runs in the test namespace: DDS traffic must
/// never reach the machine's external interface.
pub fn require_isolation() {
    assert!(
        std::env::var("FLEXCRANK_TEST_ISOLATED").as_deref() == Ok("1"),
        "this test starts DDS participants: run it through tests/run, which isolates the network"
    );
}

/// The venv python that has rclpy and flexcrank_msgs (tests/setup-ros).
pub fn python() -> PathBuf {
    let p = std::env::var("FLEXCRANK_PYTHON")
        .expect("FLEXCRANK_PYTHON is set by tests/run (tests/setup-ros builds the venv)");
    PathBuf::from(p)
}

pub fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A running node process.
pub struct NodeProc {
    pub child: Child,
    pub stderr_path: PathBuf,
    _dir: tempfile::TempDir,
}

/// Starts `flexcrank` with `args` on ROS domain `domain`.
pub fn start_node(domain: u16, args: &[&str]) -> NodeProc {
    start_node_env(domain, args, &[])
}

/// As [`start_node`], with extra environment variables.
pub fn start_node_env(domain: u16, args: &[&str], env: &[(&str, &str)]) -> NodeProc {
    require_isolation();
    let dir = tempfile::tempdir().unwrap();
    let stderr_path = dir.path().join("node.stderr");
    let err = std::fs::File::create(&stderr_path).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_flexcrank"))
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env_remove("RUST_LOG")
        .envs(env.iter().copied())
        .stdout(Stdio::null())
        .stderr(err)
        .spawn()
        .expect("start flexcrank");
    NodeProc {
        child,
        stderr_path,
        _dir: dir,
    }
}

impl NodeProc {
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr_path).unwrap_or_default()
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Sends `sig` and waits for the exit (up to `limit`, then kills);
    /// returns (exit code, time taken). Blocks: from an async test call
    /// [`stop_in_async`].
    pub fn stop(&mut self, sig: i32, limit: Duration) -> (Option<i32>, Duration) {
        let t0 = Instant::now();
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.pid(), sig) };
        match wait_exit(&mut self.child, limit) {
            Some(code) => (code, t0.elapsed()),
            None => {
                let _ = self.child.kill();
                let _ = self.child.wait();
                (None, t0.elapsed())
            }
        }
    }

    /// Resident memory of the node, kB.
    pub fn rss_kb(&self) -> u64 {
        let s = std::fs::read_to_string(format!("/proc/{}/status", self.pid())).unwrap_or_default();
        s.lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    }
}

impl Drop for NodeProc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// How long a stopped node may take to exit. The node's own waits on the
/// way out add up to well under a second (the tick loop's next boundary,
/// the bag thread's 10 ms poll and finish, the spinner's 500 ms grace);
/// 5 s leaves room for a loaded machine, and the failure this guards
/// against, a hang, exceeds any bound.
pub const STOP_LIMIT: Duration = Duration::from_secs(5);

/// Waits for `child` to exit, up to `limit`: `Some(exit code)` (None for a
/// signal) or `None` if it is still running. Waits in a helper thread, so
/// no polling sleep.
pub fn wait_exit(child: &mut Child, limit: Duration) -> Option<Option<i32>> {
    let pid = child.id() as libc::pid_t;
    let (tx, rx) = std::sync::mpsc::channel();
    let waiter = std::thread::spawn(move || {
        let mut status = 0;
        // SAFETY: waitpid on our own child; the Child is not waited elsewhere meanwhile.
        let r = unsafe { libc::waitpid(pid, &mut status, 0) };
        let _ = tx.send((r, status));
    });
    match rx.recv_timeout(limit) {
        Ok((r, status)) => {
            let _ = waiter.join();
            if r != pid {
                return child.try_wait().ok().flatten().map(|s| s.code());
            }
            Some(if libc::WIFEXITED(status) {
                Some(libc::WEXITSTATUS(status))
            } else {
                None
            })
        }
        Err(_) => None,
    }
}

/// [`NodeProc::stop`] with [`STOP_LIMIT`] from inside a multi-threaded
/// tokio test (tokio's way to block there).
pub fn stop_in_async(node: &mut NodeProc, sig: i32) -> (Option<i32>, Duration) {
    tokio::task::block_in_place(|| node.stop(sig, STOP_LIMIT))
}

/// Runs a peer script from tests/peers with the venv python on `domain`,
/// and returns the JSON it printed last.
pub fn run_peer(domain: u16, script: &str, args: &[&str], limit: Duration) -> serde_json::Value {
    require_isolation();
    let mut child = Command::new(python())
        .arg(repo().join("tests/peers").join(script))
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the python peer");
    // Drain both pipes while the peer runs: a large report must not block it.
    let drain = |mut pipe: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut text = String::new();
            let _ = pipe.read_to_string(&mut text);
            text
        })
    };
    let out = drain(Box::new(child.stdout.take().unwrap()));
    let err = drain(Box::new(child.stderr.take().unwrap()));
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break Some(st);
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let (out, err) = (out.join().unwrap(), err.join().unwrap());
    let output_ok = status.map(|s| s.success()).unwrap_or(false);
    assert!(
        output_ok,
        "peer {script} failed ({status:?}):\nstdout:\n{out}\nstderr:\n{err}"
    );
    let line = out
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or_else(|| panic!("peer {script} printed no JSON:\n{out}\n{err}"));
    serde_json::from_str(line).unwrap()
}

/// The payloads recorded on `topic` in the bag `dir`, in file order.
pub fn bag_messages(dir: &Path, topic: &str) -> Vec<Vec<u8>> {
    let mut r = flexcrank::bag::BagReader::open(dir, false).unwrap();
    let mut out = Vec::new();
    while let Some(m) = r.next() {
        let m = m.unwrap();
        if r.topics()[m.topic].name == topic {
            out.push(m.data);
        }
    }
    out
}

/// Column `name` of a CSV file with a header line.
pub fn csv_column(path: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let idx = (header.split(','))
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("{} has no column {name}: {header}", path.display()));
    lines
        .map(|l| l.split(',').nth(idx).unwrap().parse().unwrap())
        .collect()
}

/// Every file of directory `a` is in `b` with the same bytes, and no other.
pub fn same_files(a: &Path, b: &Path) {
    let names = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap_or_else(|e| panic!("{}: {e}", d.display()))
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(a), names(b), "{} vs {}", a.display(), b.display());
    for n in names(a) {
        assert!(
            std::fs::read(a.join(&n)).unwrap() == std::fs::read(b.join(&n)).unwrap(),
            "{n} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// The first mode's frequency, Hz, from what `flexcrank modes` printed.
pub fn first_mode_hz(modes_stdout: &[u8]) -> f64 {
    String::from_utf8_lossy(modes_stdout)
        .lines()
        .find_map(|l| {
            let v: Vec<&str> = l.split_whitespace().collect();
            (v.first() == Some(&"1")).then(|| v[1].parse().unwrap())
        })
        .expect("mode 1 in the modes table")
}

/// Runs the flexcrank binary to completion.
pub fn flexcrank(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_flexcrank"))
        .args(args)
        .output()
        .unwrap()
}

/// A ros2-client node inside the test process.
pub struct RustPeer {
    pub node: ros2_client::Node,
    pub context: ros2_client::Context,
    spin: Option<tokio::task::JoinHandle<()>>,
}

impl RustPeer {
    pub fn new(domain: u16, name: &str) -> Self {
        Self::on(
            flexcrank::ros::node::make_context(domain, false).unwrap(),
            name,
        )
    }

    /// A peer `/name` on `context` (a secure one, say).
    pub fn on(context: ros2_client::Context, name: &str) -> Self {
        require_isolation();
        let mut node = context
            .new_node(
                ros2_client::NodeName::new("/", name).unwrap(),
                ros2_client::NodeOptions::new().enable_rosout(false),
            )
            .unwrap();
        let spinner = node.spinner().unwrap();
        let spin = Some(tokio::spawn(async move {
            let _ = spinner.spin().await;
        }));
        RustPeer {
            node,
            context,
            spin,
        }
    }

    fn topic(&self, topic: &str, pkg: &str, ty: &str, qos: &QosProfile) -> Topic {
        let name = ros2_client::Name::parse(topic).unwrap();
        (self.node)
            .create_topic(&name, ros2_client::MessageTypeName::new(pkg, ty), qos)
            .unwrap()
    }

    pub fn publisher<M: serde::Serialize>(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
        qos: QosProfile,
    ) -> ros2_client::Publisher<M> {
        let t = self.topic(topic, pkg, ty, &qos);
        self.node.create_publisher(&t, None).unwrap()
    }

    pub fn subscription<M: 'static>(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
        qos: QosProfile,
    ) -> ros2_client::Subscription<M> {
        let t = self.topic(topic, pkg, ty, &qos);
        self.node.create_subscription(&t, None).unwrap()
    }

    /// A torque command publisher (std_msgs/Float64) on `topic`.
    pub fn commands(&mut self, topic: &str, qos: QosProfile) -> ros2_client::Publisher<Float64> {
        self.publisher(topic, "std_msgs", "Float64", qos)
    }

    /// A reliable flexcrank_msgs/MechanismState subscription on `topic`.
    pub fn states(&mut self, topic: &str) -> ros2_client::Subscription<MechanismState> {
        self.subscription(topic, "flexcrank_msgs", "MechanismState", reliable(10))
    }

    /// A reliable /diagnostics subscription.
    pub fn diagnostics(&mut self) -> ros2_client::Subscription<DiagnosticArray> {
        self.subscription(
            "/diagnostics",
            "diagnostic_msgs",
            "DiagnosticArray",
            reliable(10),
        )
    }

    /// Waits (10 s each) until the node subscribes to `cmd` and publishes
    /// on `states`.
    pub async fn wait_matched(
        &self,
        cmd: Option<&ros2_client::Publisher<Float64>>,
        states: Option<&ros2_client::Subscription<MechanismState>>,
    ) {
        let limit = Duration::from_secs(10);
        if let Some(c) = cmd {
            tokio::time::timeout(limit, c.wait_for_subscription(&self.node))
                .await
                .expect("the node subscribes to the command topic");
        }
        if let Some(s) = states {
            tokio::time::timeout(limit, s.wait_for_publisher(&self.node))
                .await
                .expect("the node publishes the state topic");
        }
    }

    /// Drop order that keeps RustDDS quiet: node, spinner, context.
    pub async fn close(mut self) {
        drop(self.node);
        if let Some(s) = self.spin.take() {
            let _ = tokio::time::timeout(Duration::from_secs(1), s).await;
        }
        drop(self.context);
    }
}

/// Waits for the next message on `sub` that satisfies `pred`.
pub async fn next_where<M: 'static + serde::de::DeserializeOwned>(
    sub: &ros2_client::Subscription<M>,
    limit: Duration,
    mut pred: impl FnMut(&M) -> bool,
) -> Option<M> {
    use futures::StreamExt;
    let fut = async {
        let s = sub.async_stream();
        futures::pin_mut!(s);
        while let Some(r) = s.next().await {
            if let Ok((m, _)) = r {
                if pred(&m) {
                    return Some(m);
                }
            }
        }
        None
    };
    tokio::time::timeout(limit, fut).await.ok().flatten()
}

/// The node's RSS floor, kB: the least over seven /diagnostics reports
/// after those already received. RSS saws by ~6 MB at 1 kHz: RustDDS
/// evicts the samples every reader has acknowledged every 6 s, and the
/// node returns freed heap to the system at each report (one a second);
/// seven reports hold one eviction at least, and a reader's or a sample's
/// memory still held shows in the floor.
pub async fn rss_floor(node: &NodeProc, diag: &ros2_client::Subscription<DiagnosticArray>) -> u64 {
    while let Ok(Some(_)) = diag.take() {}
    let mut floor = u64::MAX;
    for _ in 0..7 {
        next_where(diag, Duration::from_secs(10), |_| true)
            .await
            .expect("a diagnostics report");
        floor = floor.min(node.rss_kb());
    }
    floor
}

/// The value of `key` in the first status of a diagnostics message.
pub fn diag_value(d: &flexcrank::ros::msgs::DiagnosticArray, key: &str) -> String {
    d.status[0]
        .values
        .iter()
        .find(|kv| kv.key == key)
        .map(|kv| kv.value.clone())
        .unwrap_or_default()
}

/// The node's arguments on config/hil.yaml with its rig's instruments
/// ideal (tests/data/ideal-rig.yaml, for tests of the node's own
/// handling of commands and states): `node --config hil.yaml`, then
/// `flags`, then `--ros-args --params-file ideal-rig.yaml` and `ros_args`.
/// Solver steps per tick of config/hil.yaml.
pub fn hil_steps_per_tick() -> u64 {
    flexcrank::ros::params::Params::from_yaml(flexcrank::ros::params::HIL_YAML, "flexcrank")
        .unwrap()
        .node
        .steps_per_tick()
}

/// Solver steps per tick of the embedded default (config/default.yaml).
pub fn default_steps_per_tick() -> u64 {
    flexcrank::ros::params::Params::embedded_default()
        .node
        .steps_per_tick()
}

pub fn hil_ideal_args(flags: &[&str], ros_args: &[&str]) -> Vec<String> {
    let hil = repo().join("config/hil.yaml");
    let ideal = repo().join("tests/data/ideal-rig.yaml");
    let mut a = vec![
        "node".to_string(),
        "--config".into(),
        hil.display().to_string(),
    ];
    a.extend(flags.iter().map(|f| f.to_string()));
    a.extend([
        "--ros-args".into(),
        "--params-file".into(),
        ideal.display().to_string(),
    ]);
    a.extend(ros_args.iter().map(|f| f.to_string()));
    a
}

/// Calls an idempotent service until a call is answered (each waits 5 s
/// for its reply), for at most `limit` in all; `None` if none was.
/// `wait_for_service` sees this client's matches only: the server's reply
/// writer matches this client's reader when the server's own discovery
/// gets that far, and a reply sent before that is lost (a volatile writer
/// keeps nothing for a reader it has not matched), so a call is asked
/// again.
pub async fn call_until_answered<Req, Resp>(
    client: &ros2_client::Client<Req, Resp>,
    node: &ros2_client::Node,
    request: impl Fn() -> Req,
    limit: Duration,
) -> Option<Resp>
where
    Req: ros2_client::Message + 'static,
    Resp: ros2_client::Message + 'static,
{
    let calls = async {
        client.wait_for_service(node).await;
        loop {
            match tokio::time::timeout(Duration::from_secs(5), client.async_call_service(request()))
                .await
            {
                Ok(Ok(r)) => return r,
                // Refused at once (no match yet): not a hot loop.
                Ok(Err(_)) => tokio::time::sleep(Duration::from_millis(100)).await,
                Err(_) => {}
            }
        }
    };
    tokio::time::timeout(limit, calls).await.ok()
}
