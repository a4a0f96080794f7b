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

use common::{hil_ideal_args, repo, require_isolation, start_node_env, wait_exit, STOP_LIMIT};
use flexcrank::ros::msgs::{decode, DiagnosticArray, JointState, MechanismState};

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
    let args = hil_ideal_args(&[], ros_args);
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

const JOINT_STATE: &str = "raw:sensor_msgs::msg::dds_::JointState_";
const MECHANISM_STATE: &str = "raw:flexcrank_msgs::msg::dds_::MechanismState_";
const DIAGNOSTICS: &str = "raw:diagnostic_msgs::msg::dds_::DiagnosticArray_";

/// An authorised Fast DDS peer, under sros2's default governance
/// (discovery, liveliness and every topic's submessages and payloads
/// encrypted, RTPS messages signed): its torque commands of 0.5 N·m reach
/// the node, which applies them (the crank, at rest, speeds up), and it
/// reads joint_states and mechanism_state, decoded here with the node's
/// own types. The node's start-up log names the enclave, its
/// certificate's subject and what the governance protects.
#[test]
#[ignore = "needs tests/run: its network namespace and target/sros2-peer (tests/setup-ros)"]
fn an_authorised_peer_commands_the_crank_and_reads_its_state() {
    let (_slot, dir, ks, d) = begin(41);
    let enclave = ks.join("enclaves/peer").display().to_string();
    let mut n = node(d, &ks, &[]);
    ready(&mut n);
    // One participant joins at a time, each after the one before has its
    // data (docs/security.md, a reader that joins while the node starts):
    // the states reader, then the mechanism_state reader, then the
    // commands.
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
            "0.5",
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
    let (exit, _) = n.stop(libc::SIGINT, STOP_LIMIT);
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
    // Under 0.5 N·m from rest the crank speeds up (not monotonically: the
    // mechanism's inertia changes with the angle) and never turns back.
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
