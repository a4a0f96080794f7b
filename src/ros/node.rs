//! The ROS 2 node: DDS endpoints on tokio, wired to the tick loop.
//!
//! Tasks: the command subscriber (checks, saturates, counts, forwards), the
//! publisher (snapshots to joint_states, mechanism_state, /clock,
//! /diagnostics), the two services, and a status logger. The tick loop runs
//! on its own thread ([`super::ticker`]).

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures::StreamExt;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::{
    qos::{Durability, History, WhenFull},
    Context, MessageTypeName, Name, NodeName, NodeOptions, ParameterValue, QosProfile,
    ServiceMapping, ServiceTypeName,
};

use super::args::Names;
use super::msgs::*;
use super::ticker::{self, Commands, Control, Diag, Output, Snapshot, Status, TickerIo};
use crate::config::{Config, TorqueSource};
use crate::fem::mesh::Link;

/// How to start the node.
pub struct NodeSettings {
    /// The checked configuration.
    pub config: Config,
    /// Node name, namespace and remappings.
    pub names: Names,
    /// ROS_DOMAIN_ID.
    pub domain_id: u16,
    /// Keep discovery and traffic on loopback (ROS_LOCALHOST_ONLY=1 or
    /// ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
    pub localhost_only: bool,
    /// The parameters to declare.
    pub parameters: Vec<(String, ParameterValue)>,
    /// Record a bag, and where.
    pub record: Option<super::recorder::RecordSettings>,
    /// The config as YAML, stored in the bag for replay.
    pub config_yaml: String,
}

/// Why the node could not run.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// DDS or ROS entity creation failed.
    #[error("cannot create {what}: {detail}")]
    Create {
        /// What.
        what: String,
        /// The library's message.
        detail: String,
    },
    /// A name is not valid for ROS.
    #[error("invalid ROS name `{0}`")]
    Name(String),
    /// The bag cannot be recorded.
    #[error("cannot record: {0}")]
    Record(#[from] crate::bag::BagError),
}

fn create<T, E: std::fmt::Debug>(what: &str, r: Result<T, E>) -> Result<T, NodeError> {
    r.map_err(|e| NodeError::Create {
        what: what.to_string(),
        detail: format!("{e:?}"),
    })
}

fn name(full: &str) -> Result<Name, NodeError> {
    Name::parse(full).map_err(|_| NodeError::Name(full.to_string()))
}

/// The names of the topics and services, resolved.
#[derive(Debug, Clone)]
pub struct Endpoints {
    /// torque_command.
    pub torque_command: String,
    /// joint_states.
    pub joint_states: String,
    /// mechanism_state.
    pub mechanism_state: String,
    /// /clock.
    pub clock: String,
    /// /diagnostics.
    pub diagnostics: String,
    /// ~/reset.
    pub reset: String,
    /// ~/pause.
    pub pause: String,
}

impl Endpoints {
    /// Resolves the node's names.
    pub fn new(names: &Names) -> Self {
        Endpoints {
            torque_command: names.resolve("torque_command"),
            joint_states: names.resolve("joint_states"),
            mechanism_state: names.resolve("mechanism_state"),
            clock: names.resolve("/clock"),
            diagnostics: names.resolve("/diagnostics"),
            reset: names.resolve("~/reset"),
            pause: names.resolve("~/pause"),
        }
    }
}

/// Reliable, volatile, keep-last `depth`: what the node publishes with.
pub fn reliable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(10)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// Best effort, keep-last `depth`: the command reader (matches both
/// reliable and best-effort writers).
pub fn best_effort(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// Makes the DDS context: domain id, and loopback only when asked.
///
/// # Errors
/// [`NodeError`] if the participant cannot be created.
pub fn make_context(domain_id: u16, localhost_only: bool) -> Result<Context, NodeError> {
    let mut b = DomainParticipantBuilder::new(domain_id);
    if localhost_only {
        b = b.with_only_networks([std::net::Ipv4Addr::LOCALHOST]);
    }
    let dp = create("DDS participant", b.build())?;
    create("ROS 2 context", Context::from_domain_participant(dp))
}

/// Runs the node until SIGINT or SIGTERM.
///
/// # Errors
/// [`NodeError`] if an endpoint cannot be created.
pub fn run(settings: NodeSettings) -> Result<(), NodeError> {
    let rt = create(
        "tokio runtime",
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .thread_name("flexcrank-dds")
            .build(),
    )?;
    rt.block_on(run_async(settings))
}

async fn run_async(settings: NodeSettings) -> Result<(), NodeError> {
    let NodeSettings {
        config,
        names,
        domain_id,
        localhost_only,
        parameters,
        record,
        config_yaml,
    } = settings;
    let nc = config.node.clone();
    let ep = Endpoints::new(&names);
    let context = make_context(domain_id, localhost_only)?;
    // Declaration goes through the validator too: accept until the node exists.
    let running = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let running_v = Arc::clone(&running);
    let mut options = NodeOptions::new()
        .enable_rosout(true)
        .start_parameter_services(true)
        .parameter_validator(Box::new(move |name, _| {
            if running_v.load(Ordering::SeqCst) {
                Err(format!(
                    "parameter `{name}` is read-only while running; restart with -p {name}:=VALUE"
                ))
            } else {
                Ok(())
            }
        }));
    for (n, v) in &parameters {
        options = options.declare_parameter(n, v.clone());
    }
    let node_name =
        NodeName::new(&names.namespace, &names.node).map_err(|_| NodeError::Name(names.fqn()))?;
    let mut node = create("node", context.new_node(node_name, options))?;
    running.store(true, Ordering::SeqCst);
    let spinner = create("spinner", node.spinner())?;
    let spin_task = tokio::spawn(spinner.spin());

    let depth = nc.qos_depth;
    let t_cmd = create(
        "topic torque_command",
        node.create_topic(
            &name(&ep.torque_command)?,
            MessageTypeName::new("std_msgs", "Float64"),
            &best_effort(depth),
        ),
    )?;
    let t_js = create(
        "topic joint_states",
        node.create_topic(
            &name(&ep.joint_states)?,
            MessageTypeName::new("sensor_msgs", "JointState"),
            &reliable(depth),
        ),
    )?;
    let t_ms = create(
        "topic mechanism_state",
        node.create_topic(
            &name(&ep.mechanism_state)?,
            MessageTypeName::new("flexcrank_msgs", "MechanismState"),
            &reliable(depth),
        ),
    )?;
    let t_clock = create(
        "topic /clock",
        node.create_topic(
            &name(&ep.clock)?,
            MessageTypeName::new("rosgraph_msgs", "Clock"),
            &reliable(depth),
        ),
    )?;
    let t_diag = create(
        "topic /diagnostics",
        node.create_topic(
            &name(&ep.diagnostics)?,
            MessageTypeName::new("diagnostic_msgs", "DiagnosticArray"),
            &reliable(depth),
        ),
    )?;
    let sub_cmd = create(
        "subscription torque_command",
        node.create_subscription::<Float64>(&t_cmd, None),
    )?;
    let pub_js = create(
        "publisher joint_states",
        node.create_publisher::<JointState>(&t_js, None),
    )?;
    let pub_ms = create(
        "publisher mechanism_state",
        node.create_publisher::<MechanismState>(&t_ms, None),
    )?;
    let pub_clock = if nc.publish_clock {
        Some(create(
            "publisher /clock",
            node.create_publisher::<Clock>(&t_clock, None),
        )?)
    } else {
        None
    };
    let pub_diag = create(
        "publisher /diagnostics",
        node.create_publisher::<DiagnosticArray>(&t_diag, None),
    )?;
    let svc_qos = reliable(10);
    let srv_reset = create(
        "service ~/reset",
        node.create_server::<TriggerRequest, TriggerResponse>(
            ServiceMapping::Enhanced,
            &name(&ep.reset)?,
            &ServiceTypeName::new("std_srvs", "Trigger"),
            svc_qos.clone(),
            svc_qos.clone(),
        ),
    )?;
    let srv_pause = create(
        "service ~/pause",
        node.create_server::<SetBoolRequest, SetBoolResponse>(
            ServiceMapping::Enhanced,
            &name(&ep.pause)?,
            &ServiceTypeName::new("std_srvs", "SetBool"),
            svc_qos.clone(),
            svc_qos,
        ),
    )?;

    log::info!(
        "flexcrank node {} on ROS_DOMAIN_ID {}{}: mesh {}+{} elements ({} DOFs), dt {:e} s, {} Hz ticks \
         ({} steps), real-time factor {}{}, torque source {}, max_torque {} N·m, command_timeout {} s, max_speed {} rad/s",
        names.fqn(),
        domain_id,
        if localhost_only { " (localhost only)" } else { "" },
        config.n_crank,
        config.n_rod,
        3 * config.n_crank + 3 * config.n_rod,
        config.dt,
        nc.publish_rate,
        nc.steps_per_tick,
        nc.real_time_factor,
        if nc.lockstep { ", lockstep" } else { "" },
        config.torque_source.as_str(),
        nc.max_torque,
        nc.command_timeout,
        nc.max_speed
    );
    log::info!(
        "subscribes {} (std_msgs/Float64, best effort); publishes {} (sensor_msgs/JointState), {} \
         (flexcrank_msgs/MechanismState){}, {} (diagnostic_msgs/DiagnosticArray, 1 Hz), reliable keep-last {}; \
         services {} (std_srvs/Trigger), {} (std_srvs/SetBool)",
        ep.torque_command,
        ep.joint_states,
        ep.mechanism_state,
        if nc.publish_clock { format!(", {} (rosgraph_msgs/Clock)", ep.clock) } else { String::new() },
        ep.diagnostics,
        depth,
        ep.reset,
        ep.pause
    );

    // The recorder: the topics in this order are indices 0..5.
    let (recorder, bag_thread) = match &record {
        None => (None, None),
        Some(r) => {
            let topic = |name: &String, ty: &str, reliable: bool| {
                crate::bag::TopicInfo::new(name, ty, reliable, depth)
            };
            let topics = vec![
                topic(&ep.torque_command, "std_msgs/msg/Float64", false),
                topic(&ep.joint_states, "sensor_msgs/msg/JointState", true),
                topic(
                    &ep.mechanism_state,
                    "flexcrank_msgs/msg/MechanismState",
                    true,
                ),
                topic(&ep.clock, "rosgraph_msgs/msg/Clock", true),
                topic(&ep.diagnostics, "diagnostic_msgs/msg/DiagnosticArray", true),
            ];
            let (rec, h) = super::recorder::Recorder::start(r, topics, &config_yaml)?;
            log::info!("recording to {}", r.dir.display());
            (Some(rec), Some(h))
        }
    };
    const REC_CMD: usize = 0;
    const REC_JS: usize = 1;
    const REC_MS: usize = 2;
    const REC_CLOCK: usize = 3;
    const REC_DIAG: usize = 4;

    // The tick loop.
    let commands = Arc::new(Commands::default());
    let (lock_tx, lock_rx) = std::sync::mpsc::sync_channel::<f64>(1024);
    let (ctl_tx, ctl_rx) = std::sync::mpsc::channel::<Control>();
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel::<Output>(256);
    let ticker_cfg = config.clone();
    let io = TickerIo {
        commands: Arc::clone(&commands),
        lockstep: lock_rx,
        control: ctl_rx,
        output: out_tx,
    };
    let ticker = create(
        "tick thread",
        std::thread::Builder::new()
            .name("flexcrank-tick".into())
            .spawn(move || ticker::run(ticker_cfg, io)),
    )?;

    // Commands in.
    let max_torque = nc.max_torque;
    let lockstep = nc.lockstep;
    let cmd_counts = Arc::clone(&commands);
    let cmd_rec = recorder.clone();
    let cmd_task = async move {
        let stream = sub_cmd.async_stream();
        futures::pin_mut!(stream);
        let mut last_warn: Option<Instant> = None;
        while let Some(r) = stream.next().await {
            let Ok((msg, info)) = r else { continue };
            cmd_counts.received.fetch_add(1, Ordering::Relaxed);
            if let Some(rec) = &cmd_rec {
                let now = super::recorder::wall_ns();
                let sent = info
                    .source_timestamp()
                    .map_or(now, |t| u64::try_from(t.to_nanos()).unwrap_or(now));
                rec.record(REC_CMD, now, sent, &msg);
            }
            let v = msg.data;
            if !v.is_finite() {
                cmd_counts.rejected.fetch_add(1, Ordering::Relaxed);
                if last_warn.is_none_or(|t| t.elapsed() > Duration::from_secs(1)) {
                    log::warn!(
                        "rejected torque command {v} (not finite; {} rejected so far); holding the last good value",
                        cmd_counts.rejected.load(Ordering::Relaxed)
                    );
                    last_warn = Some(Instant::now());
                }
                continue;
            }
            let clipped = v.clamp(-max_torque, max_torque);
            if clipped != v {
                cmd_counts.saturated.fetch_add(1, Ordering::Relaxed);
            }
            if lockstep {
                if lock_tx.try_send(clipped).is_err() {
                    cmd_counts.dropped.fetch_add(1, Ordering::Relaxed);
                }
            } else {
                cmd_counts.set(clipped);
            }
        }
    };

    // States out.
    let dof_names: Vec<String> = crate::sim::Model::new(&config).mesh().dof_names().to_vec();
    let nodes_info: Vec<(Link, usize, f64)> = crate::Simulator::new(&config)
        .map(|s| {
            s.node_info()
                .iter()
                .map(|n| (n.link, n.number, n.s))
                .collect()
        })
        .unwrap_or_default();
    let source = config.torque_source;
    let diag_counts = Arc::clone(&commands);
    let hw_id = names.fqn();
    let last = Arc::new(std::sync::Mutex::new(None::<Diag>));
    let last_pub = Arc::clone(&last);
    let pub_rec = recorder.clone();
    let pub_task = async move {
        while let Some(out) = out_rx.recv().await {
            match out {
                Output::Tick(snap) => {
                    let stamp = Time::from_seconds(snap.state.time);
                    let js = joint_state(&snap, stamp);
                    let ms = mechanism_state(&snap, stamp, &dof_names, &nodes_info, source);
                    let now = super::recorder::wall_ns();
                    if let Some(p) = &pub_clock {
                        let c = Clock { clock: stamp };
                        if let Some(r) = &pub_rec {
                            r.record(REC_CLOCK, now, now, &c);
                        }
                        let _ = p.publish(c);
                    }
                    if let Some(r) = &pub_rec {
                        r.record(REC_JS, now, now, &js);
                        r.record(REC_MS, now, now, &ms);
                    }
                    let _ = pub_js.publish(js);
                    let _ = pub_ms.publish(ms);
                }
                Output::Diag(d) => {
                    let status = pub_rec.as_ref().map(|r| &*r.status);
                    let msg = diagnostics(&d, &diag_counts, &hw_id, source, status);
                    if let Some(r) = &pub_rec {
                        let now = super::recorder::wall_ns();
                        r.record(REC_DIAG, now, now, &msg);
                    }
                    let _ = pub_diag.publish(msg);
                    if let Ok(mut l) = last_pub.lock() {
                        *l = Some(*d);
                    }
                }
            }
        }
    };

    // Services.
    let ctl_reset = ctl_tx.clone();
    let reset_task = async move {
        let reqs = srv_reset.receive_request_stream();
        futures::pin_mut!(reqs);
        while let Some(r) = reqs.next().await {
            let Ok((id, _req)) = r else { continue };
            let resp = match ask(&ctl_reset, Control::Reset).await {
                Ok(()) => TriggerResponse {
                    success: true,
                    message: "reset to the initial state".into(),
                },
                Err(e) => TriggerResponse {
                    success: false,
                    message: e,
                },
            };
            let _ = srv_reset.async_send_response(id, resp).await;
        }
    };
    let ctl_pause = ctl_tx.clone();
    let pause_task = async move {
        let reqs = srv_pause.receive_request_stream();
        futures::pin_mut!(reqs);
        while let Some(r) = reqs.next().await {
            let Ok((id, req)) = r else { continue };
            let on = req.data;
            let resp = match ask(&ctl_pause, |tx| Control::Pause(on, tx)).await {
                Ok(()) => TriggerResponse {
                    success: true,
                    message: if on {
                        "paused".into()
                    } else {
                        "running".into()
                    },
                },
                Err(e) => TriggerResponse {
                    success: false,
                    message: e,
                },
            };
            let _ = srv_pause.async_send_response(id, resp).await;
        }
    };

    // A status line every 5 s.
    let status_task = async move {
        let mut every = tokio::time::interval(Duration::from_secs(5));
        every.tick().await;
        loop {
            every.tick().await;
            let d = last.lock().ok().and_then(|l| l.clone());
            if let Some(d) = d {
                log::info!(
                    "t = {:.3} s, real-time factor {:.3}, crank speed {:.2} rad/s, midspan deflection {:.3} µm, {:?}{}",
                    d.sim_time,
                    if d.wall > 0.0 { d.sim / d.wall } else { 0.0 },
                    d.omega,
                    d.mid_defl * 1e6,
                    d.status,
                    if d.watchdog { ", watchdog: no commands" } else { "" }
                );
            }
        }
    };

    let work = async {
        tokio::select! {
            _ = cmd_task => {},
            _ = pub_task => {},
            _ = reset_task => {},
            _ = pause_task => {},
            _ = status_task => {},
        }
    };
    let signal = shutdown_signal();
    tokio::select! {
        _ = work => log::error!("a node task ended unexpectedly; stopping"),
        s = signal => log::info!("{s}: shutting down"),
    }
    // Stop the tick loop, then drop the DDS endpoints (they live in the
    // tasks, dropped with `work`), the node, the spinner, the context.
    let _ = ctl_tx.send(Control::Shutdown);
    let _ = tokio::task::spawn_blocking(move || ticker.join()).await;
    // The tasks (and their recorder handles) are gone: the last sender
    // drops here and the bag thread finishes the file.
    drop(recorder);
    if let Some(h) = bag_thread {
        let _ = tokio::task::spawn_blocking(move || h.join()).await;
    }
    drop(node);
    let _ = tokio::time::timeout(Duration::from_millis(500), spin_task).await;
    drop(context);
    Ok(())
}

async fn ask(
    tx: &std::sync::mpsc::Sender<Control>,
    make: impl FnOnce(std::sync::mpsc::Sender<Result<(), String>>) -> Control,
) -> Result<(), String> {
    let (rtx, rrx) = std::sync::mpsc::channel();
    tx.send(make(rtx))
        .map_err(|_| "the tick loop has stopped".to_string())?;
    tokio::task::spawn_blocking(move || rrx.recv_timeout(Duration::from_secs(2)))
        .await
        .map_err(|e| e.to_string())?
        .map_err(|_| "the tick loop did not answer within 2 s".to_string())?
}

async fn shutdown_signal() -> &'static str {
    use tokio::signal::unix::{signal, SignalKind};
    let (Ok(mut int), Ok(mut term)) = (
        signal(SignalKind::interrupt()),
        signal(SignalKind::terminate()),
    ) else {
        // Without signal handlers, wait forever (the process is then ended by the default action).
        std::future::pending::<()>().await;
        return "never";
    };
    tokio::select! {
        _ = int.recv() => "SIGINT",
        _ = term.recv() => "SIGTERM",
    }
}

/// sensor_msgs/JointState of a snapshot: crank_joint (φ, φ̇, torque),
/// rod_joint (ψ − φ, ψ̇ − φ̇, 0), slider_joint (x_B, ẋ_B, 0).
pub fn joint_state(s: &Snapshot, stamp: Time) -> JointState {
    let st = &s.state;
    JointState {
        header: Header {
            stamp,
            frame_id: String::new(),
        },
        name: vec![
            "crank_joint".into(),
            "rod_joint".into(),
            "slider_joint".into(),
        ],
        position: vec![st.phi, st.psi - st.phi, st.slider_x],
        velocity: vec![st.omega, st.psi_dot - st.omega, st.slider_v],
        effort: vec![st.torque, 0.0, 0.0],
    }
}

fn source_code(s: TorqueSource) -> u8 {
    match s {
        TorqueSource::Law => MechanismState::SOURCE_LAW,
        TorqueSource::Command => MechanismState::SOURCE_COMMAND,
        TorqueSource::LawPlusCommand => MechanismState::SOURCE_LAW_PLUS_COMMAND,
    }
}

/// flexcrank_msgs/MechanismState of a snapshot.
pub fn mechanism_state(
    s: &Snapshot,
    stamp: Time,
    dof_names: &[String],
    nodes: &[(Link, usize, f64)],
    source: TorqueSource,
) -> MechanismState {
    let st = &s.state;
    MechanismState {
        header: Header {
            stamp,
            frame_id: String::new(),
        },
        step: st.step,
        crank_angle: st.phi,
        crank_speed: st.omega,
        crank_acceleration: st.alpha,
        rod_angle: st.psi,
        rod_angular_velocity: st.psi_dot,
        slider_position: st.slider_x,
        slider_velocity: st.slider_v,
        torque: st.torque,
        torque_command: st.torque_command,
        torque_source: source_code(source),
        dof_names: dof_names.to_vec(),
        dof_values: st.elastic.clone(),
        dof_rates: st.elastic_rate.clone(),
        nodes: st
            .nodes
            .iter()
            .zip(nodes)
            .map(|(d, (link, number, s))| NodeDeflection {
                link: match link {
                    Link::Crank => "crank".into(),
                    Link::Rod => "rod".into(),
                },
                number: *number as u32,
                s: *s,
                u: d.u,
                w: d.w,
                theta: d.theta,
                axial: d.axial,
                transverse: d.transverse,
            })
            .collect(),
        mid_defl: st.mid_defl,
        solver_status: match s.status {
            Status::Running => MechanismState::STATUS_RUNNING,
            Status::Paused => MechanismState::STATUS_PAUSED,
            Status::Tripped => MechanismState::STATUS_TRIPPED,
        },
        status_message: s.message.clone(),
    }
}

fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue {
        key: key.into(),
        value: value.to_string(),
    }
}

/// The /diagnostics message of a period.
pub fn diagnostics(
    d: &Diag,
    c: &Commands,
    hw: &str,
    source: TorqueSource,
    bag: Option<&super::recorder::RecordStatus>,
) -> DiagnosticArray {
    let bag_failure = bag.and_then(|b| b.failed.lock().ok().and_then(|f| f.clone()));
    let rtf = if d.wall > 0.0 { d.sim / d.wall } else { 0.0 };
    let rate = if d.wall > 0.0 {
        d.ticks as f64 / d.wall
    } else {
        0.0
    };
    let hil = source == TorqueSource::Command;
    let (level, message) = match d.status {
        _ if bag_failure.is_some() => (
            DiagnosticStatus::ERROR,
            format!(
                "recording stopped: {}",
                bag_failure.clone().unwrap_or_default()
            ),
        ),
        Status::Tripped => (DiagnosticStatus::ERROR, format!("tripped: {}", d.message)),
        Status::Paused => (DiagnosticStatus::OK, "paused".to_string()),
        Status::Running if d.watchdog && (hil || d.commanded) => (
            DiagnosticStatus::WARN,
            "watchdog: no torque command within command_timeout, command torque is 0".to_string(),
        ),
        Status::Running => (DiagnosticStatus::OK, "running".to_string()),
    };
    let watchdog = if !source.uses_command() {
        "off (torque source law)"
    } else if d.watchdog && !d.commanded {
        "waiting for the first command"
    } else if d.watchdog {
        "tripped"
    } else {
        "ok"
    };
    let mut bag_values = Vec::new();
    if let Some(b) = bag {
        bag_values.push(kv("bag_recorded", b.queued.load(Ordering::Relaxed)));
        bag_values.push(kv("bag_dropped", b.dropped.load(Ordering::Relaxed)));
        bag_values.push(kv(
            "bag_status",
            bag_failure.as_deref().unwrap_or("recording"),
        ));
    }
    DiagnosticArray {
        header: Header {
            stamp: Time::from_seconds(d.sim_time),
            frame_id: String::new(),
        },
        status: vec![DiagnosticStatus {
            level,
            name: format!("{hw}: simulation"),
            message,
            hardware_id: hw.to_string(),
            values: vec![
                kv("tick_rate_hz", format!("{rate:.2}")),
                kv("real_time_factor", format!("{rtf:.4}")),
                kv("tick_lateness_p50_us", format!("{:.1}", d.lateness_us.0)),
                kv("tick_lateness_p99_us", format!("{:.1}", d.lateness_us.1)),
                kv("tick_lateness_max_us", format!("{:.1}", d.lateness_us.2)),
                kv("overruns", d.overruns),
                kv(
                    "solver_time_per_tick_mean_us",
                    format!("{:.2}", d.solve_us.0),
                ),
                kv(
                    "solver_time_per_tick_max_us",
                    format!("{:.2}", d.solve_us.1),
                ),
                kv("commands_received", c.received.load(Ordering::Relaxed)),
                kv("commands_rejected", c.rejected.load(Ordering::Relaxed)),
                kv("commands_saturated", c.saturated.load(Ordering::Relaxed)),
                kv("commands_dropped", c.dropped.load(Ordering::Relaxed)),
                kv("outputs_dropped", d.dropped_outputs),
                kv("watchdog", watchdog),
                kv("sim_time_s", format!("{:.6}", d.sim_time)),
                kv("crank_speed_rad_s", format!("{:.4}", d.omega)),
                kv("mid_defl_m", format!("{:e}", d.mid_defl)),
            ]
            .into_iter()
            .chain(bag_values)
            .collect(),
        }],
    }
}
