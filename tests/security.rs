//! SROS2 against an independent secure DDS implementation: Debian's Fast
//! DDS 2.9 with its builtin security plugins (tests/peers/sros2/peer.cpp,
//! built by tests/setup-ros into target/sros2-peer; the PyPI ROS 2 wheels'
//! Fast DDS has none), on keystores that the openssl CLI lays out as
//! `ros2 security create_keystore` / `create_enclave` do
//! (tests/peers/sros2/make-keystore.sh). The node runs on config/hil.yaml
//! with its instruments ideal (command torque only, velocity the solver's
//! own) and ROS_SECURITY_STRATEGY=Enforce.
//!
//! Each test waits on events: the peer's samples (it exits when it has
//! its count), the node's exit. The peers' own timeouts bound a hang.

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use common::{
    call_until_answered, hil_ideal_args, repo, require_isolation, start_node_env, wait_exit,
    STOP_LIMIT,
};
use flexcrank::ros::msgs::{decode, encode, DiagnosticArray, JointState, MechanismState};

/// The secure Fast DDS peer.
fn peer_exe() -> PathBuf {
    repo().join("target/sros2-peer")
}

/// A keystore at `dir` for ROS domain `domain` with `enclaves`, made by
/// the openssl CLI, with make-keystore.sh's environment `env`.
fn keystore(domain: u16, dir: &Path, enclaves: &[&str], env: &[(&str, &str)]) {
    let o = Command::new("bash")
        .arg(repo().join("tests/peers/sros2/make-keystore.sh"))
        .arg(dir)
        .args(enclaves)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .envs(env.iter().copied())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "make-keystore: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A running peer and the file of its standard output (its stderr
/// beside it, `.err`).
struct Peer {
    child: Child,
    out: PathBuf,
}

fn peer(domain: u16, dir: &Path, tag: &str, args: &[&str]) -> Peer {
    require_isolation();
    let out = dir.join(format!("{tag}.out"));
    let child = Command::new(peer_exe())
        .args(args)
        .args(["--domain", &domain.to_string()])
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(out.with_extension("err")).unwrap())
        .spawn()
        .expect("target/sros2-peer (tests/setup-ros builds it)");
    Peer { child, out }
}

impl Peer {
    /// Waits for the peer's own end (its count or its timeout, plus room),
    /// then its exit code and output.
    fn finish(mut self, limit: Duration) -> (Option<i32>, String) {
        let code = wait_exit(&mut self.child, limit).unwrap_or_else(|| {
            let _ = self.child.kill();
            let _ = self.child.wait();
            None
        });
        (code, std::fs::read_to_string(&self.out).unwrap_or_default())
    }

    /// Kills the peer: its stdout, then its stderr.
    fn stop(mut self) -> String {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
        read(&self.out) + &read(&self.out.with_extension("err"))
    }
}

/// The samples a raw subscriber printed.
fn samples(out: &str) -> Vec<Vec<u8>> {
    out.lines()
        .filter_map(|l| l.strip_prefix("recv_hex "))
        .map(|h| {
            (0..h.len() / 2)
                .map(|i| u8::from_str_radix(&h[2 * i..2 * i + 2], 16).unwrap())
                .collect()
        })
        .collect()
}

/// A raw subscriber whose samples the test reads as they come.
struct Stream {
    child: Child,
    lines: std::io::Lines<BufReader<std::process::ChildStdout>>,
}

fn stream(domain: u16, enclave: &str, topic: &str, ty: &str) -> Stream {
    require_isolation();
    let mut child = Command::new(peer_exe())
        .args([
            "sub",
            "--enclave",
            enclave,
            "--topic",
            topic,
            "--type",
            ty,
            "--count",
            "100000000",
            "--timeout",
            "60",
            "--idle",
            "10",
            "--domain",
            &domain.to_string(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("target/sros2-peer (tests/setup-ros builds it)");
    let lines = BufReader::new(child.stdout.take().unwrap()).lines();
    Stream { child, lines }
}

/// A reader of `topic` as a careful controller reads: a reader that gets
/// no sample for 10 s (its peer gives up and exits) joins again, up to
/// five times in all, as docs/security.md tells a controller to. RustDDS
/// 0.15.1 now and then matches a secure reader without the pair's crypto
/// handles, or stops sending to one when other participants join, and
/// sends it nothing more. Each rejoin is printed.
struct Joined {
    args: (u16, String, String, String),
    stream: Stream,
    joins: usize,
}

impl Joined {
    fn new(domain: u16, enclave: &str, topic: &str, ty: &str) -> Self {
        Joined {
            stream: stream(domain, enclave, topic, ty),
            args: (domain, enclave.into(), topic.into(), ty.into()),
            joins: 1,
        }
    }

    fn next<M: serde::de::DeserializeOwned>(&mut self) -> M {
        loop {
            if let Some(m) = self.stream.next() {
                return m;
            }
            let (d, e, t, ty) = &self.args;
            assert!(self.joins < 5, "{t}: nothing on five joins");
            eprintln!(
                "{t}: nothing for 10 s on join {}; joining again",
                self.joins
            );
            self.stream = stream(*d, e, t, ty);
            self.joins += 1;
        }
    }
}

impl Stream {
    /// The next sample, decoded; None once the peer has ended (its 60 s).
    fn next<M: serde::de::DeserializeOwned>(&mut self) -> Option<M> {
        for line in self.lines.by_ref() {
            if let Some(sample) = samples(&line.ok()?).pop() {
                return Some(decode(&sample).unwrap());
            }
        }
        None
    }
}

impl Drop for Stream {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One test at a time: each runs a 1-kHz node and its peers, and on two
/// cores three at once made the Fast DDS peers' discovery late (a reader
/// matched, then nothing for 30 s, once in a few runs).
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SLOT: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SLOT.lock().unwrap_or_else(|e| e.into_inner())
}

/// A test's start: its turn, a temporary directory, a keystore there with
/// enclaves /flexcrank and /peer for ROS domain `d`, and `d`.
fn begin(
    d: u16,
) -> (
    std::sync::MutexGuard<'static, ()>,
    tempfile::TempDir,
    PathBuf,
    u16,
) {
    let slot = serial();
    let dir = tempfile::tempdir().unwrap();
    let ks = dir.path().join("ks");
    keystore(d, &ks, &["/flexcrank", "/peer"], &[]);
    (slot, dir, ks, d)
}

fn secure_env(ks: &Path) -> Vec<(&'static str, String)> {
    vec![
        ("ROS_SECURITY_ENABLE", "true".into()),
        ("ROS_SECURITY_KEYSTORE", ks.display().to_string()),
        ("ROS_SECURITY_STRATEGY", "Enforce".into()),
    ]
}

fn node(domain: u16, ks: &Path, ros_args: &[&str]) -> common::NodeProc {
    node_with(domain, ks, &[], ros_args)
}

fn node_with(domain: u16, ks: &Path, flags: &[&str], ros_args: &[&str]) -> common::NodeProc {
    let args = hil_ideal_args(flags, ros_args);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let env = secure_env(ks);
    let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
    start_node_env(domain, &args, &env)
}

/// Waits until the node has logged its start-up summary, which it writes
/// once every endpoint exists (or it has exited): a secure reader that
/// joins while RustDDS 0.15.1 is still creating the node's writers can be
/// matched without the pair's crypto handles and then gets nothing
/// ("Could not find a remote EndpointCryptoHandle", docs/security.md).
/// The log is a file, so this looks at it every 20 ms, for at most 30 s.
fn ready(n: &mut common::NodeProc) {
    for _ in 0..1500 {
        if n.stderr().contains(" on ROS_DOMAIN_ID ") {
            return;
        }
        if let Ok(Some(status)) = n.child.try_wait() {
            panic!("the node exited ({status}): {}", n.stderr());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("no start-up summary in 30 s: {}", n.stderr());
}

/// tcpdump (Debian's, nobody's here) on the namespace's loopback,
/// writing every UDP packet whole to a file as it comes.
struct Capture {
    child: Child,
    file: PathBuf,
    // Held open: tcpdump reports its counts there at the end.
    _err: BufReader<std::process::ChildStderr>,
}

impl Capture {
    /// Starts it, and returns once tcpdump says it is listening.
    fn start(file: &Path) -> Self {
        require_isolation();
        // -Z root: Debian's tcpdump would otherwise drop to its own user,
        // which cannot write into the test's private directory.
        let mut child = Command::new("tcpdump")
            .args(["-i", "lo", "-U", "-s", "0", "-Z", "root", "-w"])
            .arg(file)
            .arg("udp")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("tcpdump (.ci/run installs Debian's)");
        let mut err = BufReader::new(child.stderr.take().unwrap());
        let mut line = String::new();
        loop {
            line.clear();
            if err.read_line(&mut line).unwrap_or(0) == 0 {
                panic!("tcpdump ended before listening: {line}");
            }
            if line.contains("listening on lo") {
                break;
            }
        }
        Capture {
            child,
            file: file.into(),
            _err: err,
        }
    }

    /// Stops it (SIGINT: it writes out what it holds) and returns the
    /// capture file's bytes.
    fn stop(mut self) -> Vec<u8> {
        // The child's PID fits: Linux PIDs are below 2^22.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGINT) };
        let status = wait_exit(&mut self.child, STOP_LIMIT);
        assert!(status.is_some(), "tcpdump did not stop on SIGINT");
        std::fs::read(&self.file).unwrap()
    }
}

/// Whether `needle` occurs in `hay`.
fn contains(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}

/// What a ros2-client 0.12.1 (RustDDS 0.15.1) program on enclave /peer
/// of `ks` read from the node, each sample's length unpadded (as the
/// node's own encoder writes it): RustDDS drops an encrypted payload
/// whose length is not a multiple of 4 unless the node pads it
/// (docs/security.md).
struct RustDdsReads {
    /// /diagnostics reports (2 mod 4), until one and at least 3 have come.
    diagnostics: Vec<usize>,
    /// The URDF on /robot_description (transient local; 1 mod 4).
    description: Option<usize>,
    /// ~/reset's response (3 mod 4), to a request padded as ROS 2
    /// Jazzy's Fast DDS pads it.
    reset: Option<usize>,
}

fn rustdds_reads(domain: u16, ks: &Path) -> RustDdsReads {
    use flexcrank::ros::msgs::{Padded, StringMsg, TriggerRequest, TriggerResponse};
    use flexcrank::ros::topics::{reliable, Topic};
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let request = flexcrank::ros::security::Request {
            keystore: ks.into(),
            enclave: "/peer".into(),
            strategy: flexcrank::ros::security::Strategy::Enforce,
        };
        let enclave = flexcrank::ros::security::open_enclave(&request).unwrap();
        let context =
            flexcrank::ros::node::make_secure_context(domain, false, Some(&enclave)).unwrap();
        let mut peer = common::RustPeer::on(context, "rustdds_reader");
        let limit = Duration::from_secs(30);
        let reports = peer.subscription::<DiagnosticArray>(
            "/diagnostics",
            "diagnostic_msgs",
            "DiagnosticArray",
            reliable(10),
        );
        let mut diagnostics = Vec::new();
        while diagnostics.len() < 20 {
            let Some(d) = common::next_where(&reports, limit, |_| true).await else {
                break;
            };
            diagnostics.push(encode(&d).unwrap().len());
            if diagnostics.iter().any(|l| l % 4 != 0) && diagnostics.len() >= 3 {
                break;
            }
        }
        let urdf = peer.subscription::<StringMsg>(
            "/robot_description",
            "std_msgs",
            "String",
            flexcrank::ros::topics::profile(&Topic::RobotDescription.spec().qos(1)),
        );
        let description = common::next_where(&urdf, limit, |_| true)
            .await
            .map(|m| encode(&m).unwrap().len());
        let client = peer
            .node
            .create_client::<Padded<TriggerRequest>, TriggerResponse>(
                ros2_client::ServiceMapping::Enhanced,
                &ros2_client::Name::parse("/flexcrank/reset").unwrap(),
                &ros2_client::ServiceTypeName::new("std_srvs", "Trigger"),
                reliable(10),
                reliable(10),
            )
            .unwrap();
        // wait_for_service sees the server's endpoints, not that its reply
        // writer has matched this client's reader: under DDS Security each
        // match waits for its own handshake, and a reply sent before it is
        // lost. A lost call is asked again (a reset is idempotent) until
        // one is answered or the limit passes.
        let reset = call_until_answered(
            &client,
            &peer.node,
            || Padded::new(TriggerRequest::default(), true),
            limit,
        )
        .await
        .map(|r| {
            assert!(r.success, "{r:?}");
            encode(&r).unwrap().len()
        });
        RustDdsReads {
            diagnostics,
            description,
            reset,
        }
    })
}

const JOINT_STATE: &str = "raw:sensor_msgs::msg::dds_::JointState_";
const MECHANISM_STATE: &str = "raw:flexcrank_msgs::msg::dds_::MechanismState_";
const DIAGNOSTICS: &str = "raw:diagnostic_msgs::msg::dds_::DiagnosticArray_";

/// An authorised Fast DDS peer, under sros2's default governance
/// (discovery, liveliness and every topic's submessages and payloads
/// encrypted, RTPS messages signed): its torque commands of 0.4321 N·m
/// reach the node, which applies them (the crank, at rest, speeds up),
/// and it reads joint_states and mechanism_state, decoded here with the
/// node's own types. A RustDDS reader gets /diagnostics reports of every
/// length (the node pads them). A capture of the namespace's loopback
/// holds neither the torque's bytes nor a joint's name, and the bag the
/// node records holds the states the peer read. The node's start-up log
/// names the enclave, its certificate's subject and what the governance
/// protects.
#[test]
#[ignore = "needs tests/run: its network namespace, target/sros2-peer (tests/setup-ros) and tcpdump"]
fn an_authorised_peer_commands_the_crank_and_reads_its_state() {
    // A marker: its 8 bytes are unlikely in anything but this torque.
    const TORQUE: f64 = 0.4321;
    let (_slot, dir, ks, d) = begin(41);
    let enclave = ks.join("enclaves/peer").display().to_string();
    let capture = Capture::start(&dir.path().join("lo.pcap"));
    let bag = dir.path().join("bag");
    let mut n = node_with(d, &ks, &["--record", bag.to_str().unwrap()], &[]);
    ready(&mut n);
    // One participant joins at a time, each after the one before has its
    // data (docs/security.md, a reader that joins while the node starts):
    // the states reader, then the mechanism_state reader, then the
    // commands, then (once those have gone) the RustDDS reader.
    let mut states = Joined::new(d, &enclave, "rt/joint_states", JOINT_STATE);
    let mut js: Vec<JointState> = vec![states.next()];
    let mut mech = Joined::new(d, &enclave, "rt/mechanism_state", MECHANISM_STATE);
    let ms: Vec<MechanismState> = (0..20).map(|_| mech.next()).collect();
    drop(mech);
    let torque = peer(
        d,
        dir.path(),
        "torque",
        &[
            "pub",
            "--enclave",
            &enclave,
            "--topic",
            "rt/torque_command",
            "--type",
            "float64",
            "--value",
            &TORQUE.to_string(),
            "--count",
            "20000",
            "--period-ms",
            "2",
            "--timeout",
            "30",
        ],
    );
    // joint_states as they come, until the crank has turned for 200 more
    // states after the first that moves.
    let mut moving = None;
    loop {
        let s: JointState = states.next();
        if moving.is_none() && s.velocity.iter().any(|v| *v != 0.0) {
            moving = Some(js.len());
        }
        js.push(s);
        // 20 s of states without a move is a failure (below).
        if moving.is_some_and(|m| js.len() > m + 200) || (moving.is_none() && js.len() > 20_000) {
            break;
        }
    }
    drop(states);
    let tout = torque.stop();
    let rustdds = rustdds_reads(d, &ks);
    let (exit, _) = n.stop(libc::SIGINT, STOP_LIMIT);
    let pcap = capture.stop();
    let log = n.stderr();
    let Some(m) = moving else {
        panic!("the crank never moved: {} states\n{tout}\n{log}", js.len())
    };
    assert_eq!(exit, Some(0), "{log}");
    let crank = js[0].name.iter().position(|n| n == "crank_joint").unwrap();
    let (first, last) = (&js[m], js.last().unwrap());
    eprintln!(
        "{} joint_states, {} mechanism_state through DDS Security; the crank moves from state \
         {m}, at {:.4} rad/s, and 200 states later turns at {:.3} rad/s",
        js.len(),
        ms.len(),
        first.velocity[crank],
        last.velocity[crank]
    );
    // Under a positive torque from rest the crank speeds up (not
    // monotonically: the mechanism's inertia changes with the angle) and
    // never turns back.
    assert!(
        first.velocity[crank] > 0.0 && last.velocity[crank] > first.velocity[crank],
        "{:?} then {:?}",
        first.velocity,
        last.velocity
    );
    assert!(
        js[m..]
            .windows(2)
            .all(|w| w[1].position[crank] >= w[0].position[crank]),
        "the crank turned back under a positive torque"
    );
    assert!(ms
        .iter()
        .all(|m| m.crank_angle.is_finite() && m.crank_speed >= 0.0));
    for what in [
        "security on (Enforce): enclave /flexcrank",
        "certificate CN=/flexcrank",
        "payloads ENCRYPT",
        "discovery ENCRYPT",
    ] {
        assert!(log.contains(what), "{what}: {log}");
    }

    // The RustDDS reader: without the node's padding, no sample whose
    // length is not a multiple of 4 would arrive. It reads each length
    // mod 4: a joint_states sample is 0 (its last field is 4-aligned, a
    // unit test in src/ros/msgs/cdr.rs shows), a report 2, the URDF 1 and
    // the reset's response 3.
    let RustDdsReads {
        diagnostics,
        description,
        reset,
    } = rustdds;
    eprintln!(
        "RustDDS reader, unpadded lengths: /diagnostics {diagnostics:?}, /robot_description \
         {description:?}, ~/reset's response {reset:?} bytes"
    );
    assert!(
        diagnostics.len() >= 3 && diagnostics.iter().any(|l| l % 4 != 0),
        "RustDDS reader under payload encryption: reports of {diagnostics:?} bytes"
    );
    let mut residues: Vec<usize> = diagnostics.iter().map(|l| l % 4).collect();
    residues.push(encode(&js[0]).unwrap().len() % 4);
    residues.extend(description.map(|l| l % 4));
    residues.extend(reset.map(|l| l % 4));
    residues.sort_unstable();
    residues.dedup();
    assert!(description.is_some(), "no URDF through the RustDDS reader");
    assert!(
        reset.is_some(),
        "no reset response through the RustDDS client"
    );
    assert_eq!(residues, [0, 1, 2, 3], "lengths mod 4 read");
    // Nothing in clear. The capture holds the run's traffic: the
    // permissions document, which DDS Security's handshake sends in clear
    // (docs/security.md), and more bytes than the joint_states read.
    let state_bytes = js.len() * encode(&js[0]).unwrap().len();
    eprintln!(
        "capture: {} bytes, the joint_states read {state_bytes}",
        pcap.len()
    );
    assert!(
        contains(&pcap, b"<subject_name>CN=/flexcrank"),
        "no handshake in the capture"
    );
    assert!(pcap.len() > state_bytes, "{} bytes captured", pcap.len());
    assert!(
        !contains(&pcap, &TORQUE.to_le_bytes()),
        "the torque command's value is on the wire in clear"
    );
    for name in &js[0].name {
        assert!(
            !contains(&pcap, name.as_bytes()),
            "joint name {name} on the wire in clear"
        );
    }

    // The bag: recorded as without security, and not encrypted (the
    // user's own file): every state the peer read is in it, byte for byte
    // as the node's encoder writes it, joint names in clear.
    let recorded: Vec<JointState> = common::bag_messages(&bag, "/joint_states")
        .iter()
        .map(|b| {
            assert_eq!(b.len() % 4, 0, "a JointState sample is 4-aligned");
            decode(b).unwrap()
        })
        .collect();
    for s in &js {
        assert!(
            recorded.contains(s),
            "a state the peer read is not in the bag: {s:?}"
        );
    }
    let first_bytes = common::bag_messages(&bag, "/joint_states").remove(0);
    assert!(contains(&first_bytes, b"crank_joint"));
    let reports = common::bag_messages(&bag, "/diagnostics");
    assert!(!reports.is_empty());
    for r in &reports {
        // Unpadded: what the node's encoder gives.
        let d: DiagnosticArray = decode(r).unwrap();
        assert_eq!(encode(&d).unwrap(), *r);
    }
}

/// Refused: a peer whose certificate a foreign CA signed, a peer without
/// security, and an authenticated peer whose permissions grant reading
/// joint_states but not publishing torque_command. Each publishes 2 N·m
/// for as long as an authorised reader watches the node; the node applies
/// none of it: /diagnostics counts no command received, and the crank
/// stays at rest. (Fast DDS itself already refuses the limited peer its
/// torque writer; its rc says so.)
#[test]
#[ignore = "needs tests/run: its network namespace and target/sros2-peer (tests/setup-ros)"]
fn unauthorised_peers_cannot_command_torque() {
    let (_slot, dir, ks, d) = begin(42);
    keystore(
        d,
        &ks,
        &["/reader"],
        &[
            ("PUBLISH_TOPICS", "rt/reader_notes"),
            ("SUBSCRIBE_TOPICS", "rt/joint_states rt/diagnostics"),
        ],
    );
    let rogue = dir.path().join("rogue");
    keystore(d, &rogue, &["/peer"], &[("CA_CN", "rogueCA")]);
    let e = |k: &Path, name: &str| k.join("enclaves").join(name).display().to_string();
    let mut n = node(d, &ks, &[]);
    ready(&mut n);
    let push = |tag: &str, enclave: Option<String>| {
        let mut a = vec!["pub".to_string()];
        if let Some(e) = enclave {
            a.extend(["--enclave".to_string(), e]);
        }
        a.extend(
            [
                "--topic",
                "rt/torque_command",
                "--type",
                "float64",
                "--value",
                "2.0",
                "--count",
                "100000",
                "--period-ms",
                "2",
                "--timeout",
                "1",
            ]
            .map(String::from),
        );
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        peer(d, dir.path(), tag, &a)
    };
    // An authorised reader first: it reads the node's states before and
    // while the hostile peers try.
    let mut states = Joined::new(d, &e(&ks, "peer"), "rt/joint_states", JOINT_STATE);
    let mut js: Vec<JointState> = vec![states.next()];
    while js.len() < 100 {
        js.push(states.next());
    }
    let hostile = [
        ("foreign_ca", push("foreign_ca", Some(e(&rogue, "peer")))),
        ("unsecured", push("unsecured", None)),
        ("limited", push("limited", Some(e(&ks, "reader")))),
    ];
    // The limited peer reads the node's states and diagnostics itself:
    // its permissions allow that much.
    let mut diag = Joined::new(d, &e(&ks, "reader"), "rt/diagnostics", DIAGNOSTICS);
    let diags: Vec<DiagnosticArray> = (0..5).map(|_| diag.next()).collect();
    drop(diag);
    // 2000 more states (2 s) while the hostile peers publish.
    for _ in 0..2000 {
        js.push(states.next());
    }
    drop(states);
    let outs: Vec<(&str, String)> = hostile.into_iter().map(|(t, p)| (t, p.stop())).collect();
    let (exit, _) = n.stop(libc::SIGINT, STOP_LIMIT);
    let log = n.stderr();
    assert_eq!(exit, Some(0), "{log}");
    for (tag, out) in &outs {
        let said: Vec<&str> = out.lines().filter(|l| !l.starts_with("recv")).collect();
        eprintln!("{tag}: {}", said.join("; "));
        // Each was refused where it stands: the foreign and the unsecured
        // peer found no reader to match; Fast DDS did not give the limited
        // one a torque writer at all.
        let refused = match *tag {
            "limited" => "create_datawriter failed",
            _ => "no match before timeout",
        };
        assert!(out.contains(refused), "{tag}: {out}");
    }
    for d in &diags {
        let received = common::diag_value(d, "commands_received");
        assert_eq!(received, "0", "a refused peer's command was received");
    }
    assert!(
        js.iter().all(|s| s.velocity.iter().all(|v| *v == 0.0)),
        "the crank moved"
    );
}

/// Enforce refuses a bad enclave at start, naming the file and why, exit
/// 2, before any DDS traffic: an enclave not in the keystore, a
/// certificate of another CA, an expired certificate, a key that is not
/// the certificate's, a governance whose signature does not verify.
/// Permissive starts unsecured instead, and says so (an unsecured peer
/// then reads its states).
#[test]
#[ignore = "needs tests/run: its network namespace and target/sros2-peer (tests/setup-ros)"]
fn a_bad_enclave_is_refused_or_runs_unsecured() {
    let _slot = serial();
    let dir = tempfile::tempdir().unwrap();
    let d = 43; // this test's ROS domain
    let ks = dir.path().join("ks");
    keystore(d, &ks, &["/flexcrank", "/other"], &[]);
    keystore(d, &ks, &["/expired"], &[("VALID_DAYS", "-1")]);
    let rogue = dir.path().join("rogue");
    keystore(d, &rogue, &["/flexcrank"], &[("CA_CN", "rogueCA")]);
    let copy = |name: &str| {
        let d = ks.join("enclaves").join(name);
        std::fs::create_dir_all(&d).unwrap();
        for f in [
            "identity_ca.cert.pem",
            "permissions_ca.cert.pem",
            "governance.p7s",
            "permissions.p7s",
            "cert.pem",
            "key.pem",
        ] {
            std::fs::copy(ks.join("enclaves/flexcrank").join(f), d.join(f)).unwrap();
        }
        d
    };
    let foreign = copy("foreign");
    for f in ["cert.pem", "key.pem"] {
        std::fs::copy(rogue.join("enclaves/flexcrank").join(f), foreign.join(f)).unwrap();
    }
    let wrong_key = copy("wrong_key");
    std::fs::copy(ks.join("enclaves/other/key.pem"), wrong_key.join("key.pem")).unwrap();
    let tampered = copy("tampered");
    let g = std::fs::read_to_string(tampered.join("governance.p7s")).unwrap();
    std::fs::write(
        tampered.join("governance.p7s"),
        g.replace("<rtps_protection_kind>SIGN", "<rtps_protection_kind>NONE"),
    )
    .unwrap();
    for (enclave, file, why) in [
        (
            "/nobody",
            "enclaves/nobody",
            "no enclave /nobody in keystore",
        ),
        (
            "/foreign",
            "foreign/cert.pem",
            "not signed by the identity CA",
        ),
        ("/expired", "expired/cert.pem", "expired on"),
        ("/wrong_key", "wrong_key/key.pem", "not the key of"),
        ("/tampered", "tampered/governance.p7s", "does not verify"),
    ] {
        let mut n = node(d, &ks, &["--enclave", enclave]);
        let code = wait_exit(&mut n.child, Duration::from_secs(30));
        let log = n.stderr();
        assert_eq!(code, Some(Some(2)), "{enclave}: {log}");
        assert!(log.contains(file) && log.contains(why), "{enclave}: {log}");
        eprintln!("{enclave}: {}", log.lines().last().unwrap_or_default());
    }
    // Permissive: the node runs unsecured, and an unsecured peer reads it.
    let args = hil_ideal_args(&[], &["--enclave", "/nobody"]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let ks_s = ks.display().to_string();
    let mut n = start_node_env(
        d,
        &args,
        &[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", &ks_s),
        ],
    );
    ready(&mut n);
    let states = peer(
        d,
        dir.path(),
        "plain",
        &[
            "sub",
            "--topic",
            "rt/joint_states",
            "--type",
            JOINT_STATE,
            "--count",
            "10",
            "--timeout",
            "30",
        ],
    );
    let (code, out) = states.finish(Duration::from_secs(40));
    let (exit, _) = n.stop(libc::SIGINT, STOP_LIMIT);
    let log = n.stderr();
    assert_eq!(code, Some(0), "{out}\n{log}");
    assert_eq!(exit, Some(0), "{log}");
    assert!(log.contains("runs UNSECURED"), "{log}");
}
