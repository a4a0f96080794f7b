//! The ROS 2 node: DDS endpoints on tokio, wired to the tick loop.
//!
//! Creates every endpoint of the topic table, the recorder and the live
//! view, starts the tick loop on its own thread ([`super::ticker`], which
//! owns the simulator), and runs the tasks until a signal: the command
//! subscribers ([`super::inputs`]), the publisher ([`super::outputs`]),
//! the two services, and a status logger. Then it takes everything down
//! in order.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use ros2_client::dds::rustdds::{
    DomainParticipant, DomainParticipantBuilder, DomainParticipantSecurityConfigFiles,
    TopicDescription, TopicKind,
};
use ros2_client::{Context, Name, NodeName, NodeOptions, ServiceMapping, ServiceTypeName};

use super::args::Names;
use super::convert::StateContext;
use super::inputs::{
    joint_commands, torque_commands, CommandPath, CommandPoll, JointSub, TorqueSub,
};
use super::msgs::*;
use super::outputs::Outputs;
use super::pacer::{hold_cpu_latency, pin_to, AffinityError, LatencyError};
use super::params::{NodeConfig, Params};
use super::recorder::{wall_ns, RecordSettings, Recorder};
use super::security::Enclave;
use super::services::{ask, serve};
use super::ticker::{self, Commands, Control, Diag, Output, TickerIo};
use super::topics::{describe, Cadence, Direction, Topic, TOPICS};
use super::visuals::{robot_description, Visuals};
use crate::bag::Qos;
use crate::foxglove::{LiveView, ViewError, ViewSettings};
use crate::model::{InvalidConfig, StartError};
use crate::rig::{Channel, Fault, Kind};
use crate::sim::Simulator;

/// How to start the node.
pub struct NodeSettings {
    /// The checked model and node configuration.
    pub params: Params,
    /// Node name, namespace and remappings.
    pub names: Names,
    /// ROS_DOMAIN_ID.
    pub domain_id: u16,
    /// Keep discovery and traffic on loopback (ROS_LOCALHOST_ONLY=1 or
    /// ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
    pub localhost_only: bool,
    /// Record a bag, and where.
    pub record: Option<RecordSettings>,
    /// Serve the Foxglove live view, and where.
    pub foxglove: Option<std::net::SocketAddr>,
    /// The checked SROS2 enclave, where security is on.
    pub security: Option<Enclave>,
}

/// A library error as a source.
type Source = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Why the node could not run.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// DDS or ROS entity creation failed.
    #[error("cannot create {what}")]
    Create {
        /// What.
        what: String,
        /// The library's error.
        #[source]
        source: Source,
    },
    /// A name is not valid for ROS.
    #[error("invalid ROS name `{name}`")]
    Name {
        /// The name.
        name: String,
        /// What is wrong with it.
        #[source]
        source: ros2_client::names::NameError,
    },
    /// The simulator cannot start.
    #[error("cannot start the simulator")]
    Start(#[from] StartError),
    /// The bag cannot be recorded.
    #[error("cannot record")]
    Record(#[from] crate::bag::BagError),
    /// node.cpu_affinity cannot be applied.
    #[error("cannot pin the node to its CPUs")]
    Affinity(#[from] AffinityError),
    /// node.cpu_dma_latency_us cannot be held.
    #[error("cannot hold the CPU latency request")]
    Latency(#[from] LatencyError),
    /// The Foxglove live view cannot be served.
    #[error("cannot start the Foxglove live view")]
    Foxglove(#[from] ViewError),
    /// A `qos_overrides` entry names no endpoint of the node.
    #[error("invalid parameter")]
    Qos(#[source] InvalidConfig),
}

fn create<T, E: std::error::Error + Send + Sync + 'static>(
    what: &str,
    r: Result<T, E>,
) -> Result<T, NodeError> {
    r.map_err(|e| NodeError::Create {
        what: what.to_string(),
        source: Box::new(e),
    })
}

fn name(full: &str) -> Result<Name, NodeError> {
    Name::parse(full).map_err(|source| NodeError::Name {
        name: full.to_string(),
        source,
    })
}

/// Makes the DDS context: domain id, and loopback only when asked.
///
/// # Errors
/// [`NodeError`] if the participant cannot be created.
pub fn make_context(domain_id: u16, localhost_only: bool) -> Result<Context, NodeError> {
    make_secure_context(domain_id, localhost_only, None)
}

/// [`make_context`], with DDS Security from a checked SROS2 enclave
/// (`ros::security::open_enclave`) where one is given.
///
/// # Errors
/// [`NodeError`] if the participant cannot be created (RustDDS's security
/// plugins refuse what the checks let through, e.g. permissions whose
/// subject is not the certificate's).
pub fn make_secure_context(
    domain_id: u16,
    localhost_only: bool,
    enclave: Option<&Enclave>,
) -> Result<Context, NodeError> {
    let mut b = DomainParticipantBuilder::new(domain_id);
    if localhost_only {
        b = b.with_only_networks([std::net::Ipv4Addr::LOCALHOST]);
    }
    if let Some(e) = enclave {
        b = b.builtin_security(
            DomainParticipantSecurityConfigFiles::with_ros_default_names(&e.dir, String::new()),
        );
    }
    let dp = create("DDS participant", b.build())?;
    create("ROS 2 context", Context::from_domain_participant(dp))
}

/// Runs the node until SIGINT or SIGTERM.
///
/// # Errors
/// [`NodeError`] if the simulator or an endpoint cannot be created.
pub fn run(settings: NodeSettings) -> Result<(), NodeError> {
    // Pinned before any thread starts: tokio's, RustDDS's and the tick
    // thread inherit it.
    let cpus: Vec<usize> = settings
        .params
        .node
        .cpu_affinity
        .iter()
        .map(|&c| c as usize)
        .collect();
    if !cpus.is_empty() {
        pin_to(&cpus)?;
        log::info!("all threads pinned to CPUs {cpus:?} (node.cpu_affinity)");
    }
    // Held (the file open) until the node returns; the kernel drops the
    // request when it closes, also if the process dies.
    let us = settings.params.node.cpu_dma_latency_us;
    let _latency = if us >= 0 {
        // Checked: at most CPU_LATENCY_MAX, which an i32 holds.
        let us = i32::try_from(us).unwrap_or(i32::MAX);
        let held = hold_cpu_latency(us)?;
        log::info!("CPU wake-up latency held at {us} µs (node.cpu_dma_latency_us)");
        Some(held)
    } else {
        None
    };
    // The simulator first: a model that cannot start fails before any DDS traffic.
    let sim = Simulator::new(&settings.params.model)?;
    let rt = create(
        "tokio runtime",
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .thread_name("flexcrank-dds")
            .build(),
    )?;
    rt.block_on(run_async(settings, sim))
}

async fn run_async(settings: NodeSettings, sim: Simulator) -> Result<(), NodeError> {
    let NodeSettings {
        params,
        names,
        domain_id,
        localhost_only,
        record,
        foxglove,
        security,
    } = settings;
    let nc = params.node.clone();

    // Set-up. The live view before DDS: an address that cannot be served
    // fails before any DDS traffic.
    let (view, feed) = match foxglove {
        None => (None, None),
        Some(addr) => {
            let (v, f) = start_live_view(addr, &params, &sim).await?;
            (Some(v), Some(f))
        }
    };
    let context = make_secure_context(domain_id, localhost_only, security.as_ref())?;
    // RustDDS 0.15.1 readers drop an encrypted payload whose length is not
    // a multiple of 4 (docs/security.md): where payloads are protected,
    // every sample and response goes out padded, as Fast DDS 2.14 sends.
    let pad = security
        .as_ref()
        .is_some_and(|e| e.governance.protects_payloads());
    let mut node = create_node(&context, &params, &names)?;
    let spinner = create("spinner", node.spinner())?;
    let spin_task = tokio::spawn(spinner.spin());
    let ends = Endpoints::create(&context.domain_participant(), &mut node, &names, &params)?;
    log_start(&params, &names, domain_id, localhost_only, &sim, &ends);
    let (recorder, bag_thread) = match &record {
        None => (None, None),
        Some(r) => {
            let (rec, h) = start_recorder(r, &ends.resolved, &ends.qos, &params)?;
            (Some(rec), Some(h))
        }
    };
    // The URDF, once: transient local keeps it for late joiners.
    let description = robot_description(&params, &names);
    if let Some(r) = &recorder {
        let now = wall_ns();
        r.record(Topic::RobotDescription.index(), now, now, &description);
    }
    if let Err(e) = ends.description.publish(Padded::new(description, pad)) {
        log::warn!("cannot publish the robot description: {e:?}");
    }

    // The tasks and the tick thread.
    let inputs = command_inputs(
        &nc,
        ends.torque_command,
        ends.joint_commands,
        recorder.clone(),
    );
    let (ctl_tx, ctl_rx) = std::sync::mpsc::channel::<Control>();
    let (out_tx, out_rx) = tokio::sync::mpsc::channel::<Output>(256);
    let io = TickerIo {
        commands: Arc::clone(&inputs.commands),
        poll: inputs.poll,
        lockstep: inputs.lockstep,
        control: ctl_rx,
        output: out_tx,
    };
    let cx = StateContext::of(&sim, params.model.torque.source);
    let visuals = Visuals::new(&params, sim.node_info());
    let ticker_nc = nc.clone();
    let ticker_rig = params.rig.clone();
    let ticker = create(
        "tick thread",
        std::thread::Builder::new()
            .name("flexcrank-tick".into())
            .spawn(move || ticker::run(sim, &ticker_rig, ticker_nc, io)),
    )?;
    let last = Arc::new(Mutex::new(None::<Diag>));
    let outputs = Outputs {
        joint_states: ends.joint_states,
        mechanism_state: ends.mechanism_state,
        clock: ends.clock,
        tf: ends.tf,
        markers: ends.markers,
        strain_gauge: ends.strain_gauge,
        rig_faults: ends.rig_faults,
        diagnostics: ends.diagnostics,
        visuals,
        feed,
        recorder: recorder.clone(),
        context: cx,
        commands: Arc::clone(&inputs.commands),
        hardware_id: names.fqn(),
        source: params.model.torque.source,
        last: Arc::clone(&last),
        refused: Default::default(),
        participant: context.domain_participant(),
        out_topics: TOPICS
            .iter()
            .filter(|s| s.direction == Direction::Out && s.enabled(&params.node, &params.rig))
            .map(|s| (s.topic, ends.dds_names[&s.topic].clone()))
            .collect(),
        on_demand: TOPICS
            .iter()
            .filter(|s| {
                !ends.qos[&s.topic].transient_local
                    && matches!(s.cadence, Cadence::Tick | Cadence::Visual)
            })
            .map(|s| s.topic)
            .collect(),
        graph: node.status_receiver().map(futures::StreamExt::boxed),
        pad,
    };
    let pub_task = outputs.run(out_rx);
    let services = control_services(ends.services, &ctl_tx, pad);

    // The loop: until a signal, or a task that ends.
    let work = async {
        tokio::select! {
            _ = inputs.tasks => {},
            _ = pub_task => {},
            _ = services => {},
            _ = status_lines(last) => {},
        }
    };
    tokio::select! {
        _ = work => log::error!("a node task ended unexpectedly; stopping"),
        s = shutdown_signal() => log::info!("{s}: shutting down"),
    }

    shut_down(Teardown {
        description: ends.description,
        control: ctl_tx,
        ticker,
        recorder,
        bag_thread,
        view,
        node,
        spin_task,
        context,
    })
    .await;
    Ok(())
}

/// What the node takes down at the end, in the order it goes.
struct Teardown {
    description: ros2_client::Publisher<Padded<StringMsg>>,
    control: std::sync::mpsc::Sender<Control>,
    ticker: std::thread::JoinHandle<()>,
    recorder: Option<Recorder>,
    bag_thread: Option<std::thread::JoinHandle<()>>,
    view: Option<LiveView>,
    node: ros2_client::Node,
    spin_task: tokio::task::JoinHandle<Result<(), ros2_client::CreateError>>,
    context: Context,
}

/// Shutdown: stop the tick loop, then drop the DDS endpoints (they live in
/// the tasks, dropped before this, but for the URDF's), finish the bag,
/// stop the live view, then the node, the spinner, the context (in that
/// order, or RustDDS logs errors).
async fn shut_down(t: Teardown) {
    drop(t.description);
    let _ = t.control.send(Control::Shutdown);
    let ticker = t.ticker;
    let _ = tokio::task::spawn_blocking(move || ticker.join()).await;
    // The tasks (and their recorder handles) are gone: the last sender
    // drops here and the bag thread finishes the file.
    drop(t.recorder);
    if let Some(h) = t.bag_thread {
        let _ = tokio::task::spawn_blocking(move || h.join()).await;
    }
    if let Some(v) = t.view {
        v.stop(Duration::from_millis(500)).await;
    }
    drop(t.node);
    let _ = tokio::time::timeout(Duration::from_millis(500), t.spin_task).await;
    drop(t.context);
}

/// Serves the Foxglove live view on `addr`.
async fn start_live_view(
    addr: std::net::SocketAddr,
    params: &Params,
    sim: &Simulator,
) -> Result<(LiveView, crate::foxglove::Feed), NodeError> {
    let nc = &params.node;
    let view_settings = ViewSettings {
        addr,
        visual_rate: nc.visual_rate,
        deflection_scale: nc.deflection_scale,
        config_yaml: params.to_yaml(),
    };
    let (v, f) = LiveView::start(view_settings, &params.model, sim.node_info()).await?;
    if !v.addr().ip().is_loopback() {
        log::warn!(
            "the Foxglove live view on {} is open to other machines",
            v.addr()
        );
    }
    log::info!(
        "Foxglove live view on {} (Foxglove: Open connection, Foxglove WebSocket)",
        v.url()
    );
    Ok((v, f))
}

/// The ROS node, every config key declared as a read-only parameter.
fn create_node(
    context: &Context,
    params: &Params,
    names: &Names,
) -> Result<ros2_client::Node, NodeError> {
    // Declaration goes through the validator too: accept until the node exists.
    let running = Arc::new(AtomicBool::new(false));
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
    for (n, v) in params.declared() {
        options = options.declare_parameter(&n, v);
    }
    let node_name =
        NodeName::new(&names.namespace, &names.node).map_err(|source| NodeError::Name {
            name: names.fqn(),
            source,
        })?;
    let node = create("node", context.new_node(node_name, options))?;
    running.store(true, Ordering::SeqCst);
    Ok(node)
}

/// The start-up lines: the model, the timing, the endpoints.
fn log_start(
    params: &Params,
    names: &Names,
    domain_id: u16,
    localhost_only: bool,
    sim: &Simulator,
    ends: &Endpoints,
) {
    let (model, nc) = (&params.model, &params.node);
    log::info!(
        "flexcrank node {} on ROS_DOMAIN_ID {}{}: mesh {}+{} elements ({} DOFs), dt {:e} s, {} Hz ticks \
         ({} steps), real-time factor {}{}, torque source {}, max_torque {} N·m, command_timeout {} s, max_speed {} rad/s",
        names.fqn(),
        domain_id,
        if localhost_only { " (localhost only)" } else { "" },
        model.n_crank(),
        model.n_rod(),
        sim.dof_names().len(),
        model.dt,
        nc.publish_rate,
        nc.steps_per_tick(),
        nc.real_time_factor,
        if nc.lockstep { ", lockstep" } else { "" },
        model.torque.source.as_str(),
        nc.max_torque,
        nc.command_timeout,
        nc.max_speed
    );
    match crate::model::first_mode_resolution(model) {
        Ok(r) => {
            if let Some(w) = r.warning(model.dt) {
                log::warn!("{w}");
            }
        }
        Err(e) => log::warn!("no modal analysis for the step size guard: {e}"),
    }
    log::info!(
        "subscribes {}; publishes {}, keep-last {}; services {} (std_srvs/Trigger), {} (std_srvs/SetBool), {} (flexcrank_msgs/InjectFault), {} (flexcrank_msgs/ClearFaults)",
        describe(&ends.resolved, &ends.qos, nc, &params.rig, Direction::In),
        describe(&ends.resolved, &ends.qos, nc, &params.rig, Direction::Out),
        nc.depth(),
        ends.reset_name,
        ends.pause_name,
        ends.inject_name,
        ends.clear_name
    );
}

/// The recorder: every topic of the table, in table order.
fn start_recorder(
    settings: &RecordSettings,
    resolved: &HashMap<Topic, String>,
    qos: &HashMap<Topic, Qos>,
    params: &Params,
) -> Result<(Recorder, std::thread::JoinHandle<()>), NodeError> {
    let bag_topics = TOPICS
        .iter()
        .map(|s| s.bag_topic(&resolved[&s.topic], &qos[&s.topic]))
        .collect();
    let started = Recorder::start(settings, bag_topics, &params.to_yaml())?;
    log::info!("recording to {}", settings.dir.display());
    Ok(started)
}

/// Where the commands go: the counters both topics feed, and how they
/// reach the tick thread.
struct CommandInputs {
    commands: Arc<Commands>,
    /// In real time, the tick thread's own take of the subscriptions.
    poll: Option<ticker::Poll>,
    /// In lockstep, one command per tick.
    lockstep: std::sync::mpsc::Receiver<f64>,
    /// In lockstep, the tasks that take the commands as they come (in
    /// real time, never ready).
    tasks: futures::future::BoxFuture<'static, ()>,
}

/// Commands in: torque_command and joint_commands feed one path. In
/// lockstep each command is a tick, which the tick thread waits for:
/// tasks take them as they come. In real time the tick thread takes them
/// itself at each tick (`CommandPoll`), which wakes no other thread per
/// command.
fn command_inputs(
    nc: &NodeConfig,
    torque_command: TorqueSub,
    joint_commands_sub: JointSub,
    recorder: Option<Recorder>,
) -> CommandInputs {
    let commands = Arc::new(Commands::default());
    let (lock_tx, lock_rx) = std::sync::mpsc::sync_channel::<f64>(1024);
    let path = Arc::new(CommandPath {
        counts: Arc::clone(&commands),
        lockstep: nc.lockstep.then_some(lock_tx),
        max_torque: nc.max_torque,
        last_warn: Mutex::new(None),
    });
    let (tasks, poll): (futures::future::BoxFuture<'static, ()>, _) = if nc.lockstep {
        let a = torque_commands(torque_command, Arc::clone(&path), recorder.clone());
        let b = joint_commands(joint_commands_sub, path, recorder);
        let both = async move {
            tokio::select! {
                _ = a => {},
                _ = b => {},
            }
        };
        (Box::pin(both), None)
    } else {
        let mut poll = CommandPoll::new(torque_command, joint_commands_sub, path, recorder);
        let poll: ticker::Poll = Box::new(move || poll.poll());
        (Box::pin(std::future::pending()), Some(poll))
    };
    CommandInputs {
        commands,
        poll,
        lockstep: lock_rx,
        tasks,
    }
}

/// `~/reset`, `~/pause`, `~/inject_fault` and `~/clear_faults`, answered
/// by the tick loop.
async fn control_services(servers: Servers, ctl_tx: &std::sync::mpsc::Sender<Control>, pad: bool) {
    let Servers {
        reset,
        pause,
        inject,
        clear,
    } = servers;
    let answer = |r: Result<(), String>, ok: &str| match r {
        Ok(()) => TriggerResponse {
            success: true,
            message: ok.into(),
        },
        Err(e) => TriggerResponse {
            success: false,
            message: e,
        },
    };
    let ctl_reset = ctl_tx.clone();
    let reset_task = serve(reset, pad, move |_req: TriggerRequest| {
        let tx = ctl_reset.clone();
        async move { answer(ask(&tx, Control::Reset).await, "reset to the initial state") }
    });
    let ctl_pause = ctl_tx.clone();
    let pause_task = serve(pause, pad, move |req: SetBoolRequest| {
        let tx = ctl_pause.clone();
        async move {
            let on = req.data;
            let r = ask(&tx, |r| Control::Pause(on, r)).await;
            answer(r, if on { "paused" } else { "running" })
        }
    });
    let ctl_inject = ctl_tx.clone();
    let inject_task = serve(inject, pad, move |req: InjectFaultRequest| {
        let tx = ctl_inject.clone();
        async move {
            // Checked here, so that a bad request changes nothing; a
            // duration of 0 is "until cleared", as the .srv says.
            let duration = (req.duration != 0.0).then_some(req.duration);
            let value = if req.value.is_nan() {
                Some(req.value)
            } else {
                Kind::parse(&req.kind)
                    .is_some_and(Kind::takes_value)
                    .then_some(req.value)
            };
            match Fault::new(&req.channel, &req.kind, 0.0, duration, value) {
                Err(e) => answer(Err(format!("refused: {e}")), ""),
                Ok(f) => {
                    let ok = format!(
                        "{} starts at the next tick{}",
                        f.name(),
                        if f.duration.is_finite() {
                            format!(", for {} s", f.duration)
                        } else {
                            ", until cleared".to_string()
                        }
                    );
                    answer(ask(&tx, |r| Control::Inject(f, r)).await, &ok)
                }
            }
        }
    });
    let ctl_clear = ctl_tx.clone();
    let clear_task = serve(clear, pad, move |req: ClearFaultsRequest| {
        let tx = ctl_clear.clone();
        async move {
            let channel = match req.channel.as_str() {
                "" => None,
                c => match Channel::parse(c) {
                    Some(c) => Some(c),
                    None => {
                        return answer(
                            Err(format!(
                                "refused: channel {c:?}: must be encoder, strain_gauge, actuator or empty (every channel)"
                            )),
                            "",
                        )
                    }
                },
            };
            let ok = match channel {
                None => "every active fault ends at the next tick".to_string(),
                Some(c) => format!("the {} faults end at the next tick", c.as_str()),
            };
            answer(ask(&tx, |r| Control::ClearFaults(channel, r)).await, &ok)
        }
    });
    tokio::select! {
        _ = reset_task => {},
        _ = pause_task => {},
        _ = inject_task => {},
        _ = clear_task => {},
    }
}

/// The node's service servers.
struct Servers {
    reset: ros2_client::Server<TriggerRequest, Padded<TriggerResponse>>,
    pause: ros2_client::Server<SetBoolRequest, Padded<SetBoolResponse>>,
    inject: ros2_client::Server<InjectFaultRequest, Padded<InjectFaultResponse>>,
    clear: ros2_client::Server<ClearFaultsRequest, Padded<ClearFaultsResponse>>,
}

/// A status line every 5 s, from the last diagnostics report.
async fn status_lines(last: Arc<Mutex<Option<Diag>>>) {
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
}

/// A service server of type `package/ty` named `full` (reliable, depth
/// 10, as rclcpp's services default).
fn server<Req, Resp>(
    node: &mut ros2_client::Node,
    full: &str,
    package: &str,
    ty: &str,
) -> Result<ros2_client::Server<Req, Resp>, NodeError>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    let qos = super::topics::reliable(10);
    let r = node.create_server::<Req, Resp>(
        ServiceMapping::Enhanced,
        &name(full)?,
        &ServiceTypeName::new(package, ty),
        qos.clone(),
        qos,
    );
    create(&format!("service {full}"), r)
}

/// Every DDS endpoint of the node, created from the topic table.
struct Endpoints {
    resolved: HashMap<Topic, String>,
    /// Each endpoint's QoS (the table's, then `qos_overrides`).
    qos: HashMap<Topic, Qos>,
    /// The topics' DDS names ("rt/…").
    dds_names: HashMap<Topic, String>,
    torque_command: TorqueSub,
    joint_commands: JointSub,
    joint_states: ros2_client::Publisher<Padded<JointState>>,
    mechanism_state: ros2_client::Publisher<Padded<MechanismState>>,
    clock: Option<ros2_client::Publisher<Padded<Clock>>>,
    diagnostics: ros2_client::Publisher<Padded<DiagnosticArray>>,
    description: ros2_client::Publisher<Padded<StringMsg>>,
    tf: Option<ros2_client::Publisher<Padded<TFMessage>>>,
    markers: ros2_client::Publisher<Padded<MarkerArray>>,
    strain_gauge: Option<ros2_client::Publisher<Padded<StrainGauge>>>,
    rig_faults: ros2_client::Publisher<Padded<RigFault>>,
    services: Servers,
    inject_name: String,
    clear_name: String,
    reset_name: String,
    pause_name: String,
}

impl Endpoints {
    /// Every topic of the table, resolved and created with its QoS, and
    /// the endpoints on them.
    fn create(
        participant: &DomainParticipant,
        node: &mut ros2_client::Node,
        names: &Names,
        params: &Params,
    ) -> Result<Self, NodeError> {
        let nc = &params.node;
        let resolved: HashMap<Topic, String> =
            TOPICS.iter().map(|s| (s.topic, s.resolve(names))).collect();
        let node_name =
            NodeName::new(&names.namespace, &names.node).map_err(|source| NodeError::Name {
                name: names.fqn(),
                source,
            })?;
        params
            .qos_overrides
            .check_names(TOPICS.iter().map(|s| (s, resolved[&s.topic].as_str())))
            .map_err(NodeError::Qos)?;
        let qos = params.qos_overrides.table(&resolved, nc.depth());
        let mut topics = HashMap::new();
        for spec in &TOPICS {
            let full = &resolved[&spec.topic];
            // Made on the participant rather than through the node, for
            // the QoS ros2-client's profile cannot say (the writers'
            // acknowledgement window), under the DDS name the node would
            // give it.
            let t = create(
                &format!("topic {full}"),
                participant.create_topic(
                    name(full)?.to_dds_name("rt", &node_name, ""),
                    spec.message_type().dds_msg_type(),
                    &spec.dds_qos(nc, &qos[&spec.topic]),
                    TopicKind::NoKey,
                ),
            )?;
            topics.insert(spec.topic, t);
        }
        let table = Table {
            topics: &topics,
            resolved: &resolved,
        };
        let torque_command = table.subscription(node, Topic::TorqueCommand)?;
        let joint_commands = table.subscription(node, Topic::JointCommands)?;
        let joint_states = table.publisher(node, Topic::JointStates)?;
        let mechanism_state = table.publisher(node, Topic::MechanismState)?;
        let clock = if nc.publish_clock {
            Some(table.publisher(node, Topic::Clock)?)
        } else {
            None
        };
        let diagnostics = table.publisher(node, Topic::Diagnostics)?;
        let description = table.publisher(node, Topic::RobotDescription)?;
        let tf = if nc.publish_tf {
            Some(table.publisher(node, Topic::Tf)?)
        } else {
            None
        };
        let markers = table.publisher(node, Topic::Markers)?;
        let strain_gauge = if params.rig.strain_gauge.enabled {
            Some(table.publisher(node, Topic::StrainGauge)?)
        } else {
            None
        };
        let rig_faults = table.publisher(node, Topic::RigFaults)?;
        let (reset_name, pause_name) = (names.resolve("~/reset"), names.resolve("~/pause"));
        let (inject_name, clear_name) = (
            names.resolve("~/inject_fault"),
            names.resolve("~/clear_faults"),
        );
        let services = Servers {
            reset: server(node, &reset_name, "std_srvs", "Trigger")?,
            pause: server(node, &pause_name, "std_srvs", "SetBool")?,
            inject: server(node, &inject_name, "flexcrank_msgs", "InjectFault")?,
            clear: server(node, &clear_name, "flexcrank_msgs", "ClearFaults")?,
        };
        Ok(Endpoints {
            qos,
            dds_names: topics.iter().map(|(k, t)| (*k, t.name())).collect(),
            resolved,
            torque_command,
            joint_commands,
            joint_states,
            mechanism_state,
            clock,
            diagnostics,
            description,
            tf,
            markers,
            strain_gauge,
            rig_faults,
            services,
            reset_name,
            pause_name,
            inject_name,
            clear_name,
        })
    }
}

/// The created topics with their resolved names.
struct Table<'a> {
    topics: &'a HashMap<Topic, ros2_client::dds::rustdds::Topic>,
    resolved: &'a HashMap<Topic, String>,
}

impl Table<'_> {
    fn publisher<M: serde::Serialize>(
        &self,
        node: &mut ros2_client::Node,
        t: Topic,
    ) -> Result<ros2_client::Publisher<M>, NodeError> {
        let what = format!("publisher {}", self.resolved[&t]);
        create(&what, node.create_publisher(&self.topics[&t], None))
    }

    fn subscription<M: 'static>(
        &self,
        node: &mut ros2_client::Node,
        t: Topic,
    ) -> Result<ros2_client::Subscription<M>, NodeError> {
        let what = format!("subscription {}", self.resolved[&t]);
        create(&what, node.create_subscription(&self.topics[&t], None))
    }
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
