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

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::{Context, Name, NodeName, NodeOptions, ServiceMapping, ServiceTypeName};

use super::args::Names;
use super::convert::StateContext;
use super::inputs::{joint_commands, torque_commands, CommandPath, CommandPoll};
use super::msgs::*;
use super::outputs::Outputs;
use super::pacer::{hold_cpu_latency, pin_to, AffinityError, LatencyError};
use super::params::Params;
use super::recorder::{wall_ns, RecordSettings, Recorder};
use super::services::{ask, serve};
use super::ticker::{self, Commands, Control, Diag, Output, TickerIo};
use super::topics::{describe, Direction, Topic, TOPICS};
use super::visuals::{robot_description, Visuals};
use crate::foxglove::{LiveView, ViewError, ViewSettings};
use crate::model::StartError;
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
    } = settings;
    let nc = params.node.clone();
    let model = &params.model;
    let depth = nc.depth();
    // The live view before DDS: an address that cannot be served fails
    // before any DDS traffic.
    let (view, feed) = match foxglove {
        None => (None, None),
        Some(addr) => {
            let view_settings = ViewSettings {
                addr,
                visual_rate: nc.visual_rate,
                deflection_scale: nc.deflection_scale,
                config_yaml: params.to_yaml(),
            };
            let (v, f) = LiveView::start(view_settings, model, sim.node_info()).await?;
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
            (Some(v), Some(f))
        }
    };
    let context = make_context(domain_id, localhost_only)?;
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
    let mut node = create("node", context.new_node(node_name, options))?;
    running.store(true, Ordering::SeqCst);
    let spinner = create("spinner", node.spinner())?;
    let spin_task = tokio::spawn(spinner.spin());

    // Every topic of the table, resolved and created with its QoS.
    let resolved: HashMap<Topic, String> = TOPICS
        .iter()
        .map(|s| (s.topic, s.resolve(&names)))
        .collect();
    let mut topics = HashMap::new();
    for spec in &TOPICS {
        let full = &resolved[&spec.topic];
        let t = create(
            &format!("topic {full}"),
            node.create_topic(&name(full)?, spec.message_type(), &spec.qos(depth)),
        )?;
        topics.insert(spec.topic, t);
    }
    let sub_cmd = create(
        "subscription torque_command",
        node.create_subscription::<Float64>(&topics[&Topic::TorqueCommand], None),
    )?;
    let sub_joint = create(
        "subscription joint_commands",
        node.create_subscription::<JointState>(&topics[&Topic::JointCommands], None),
    )?;
    let ends = Endpoints {
        topics: &topics,
        resolved: &resolved,
    };
    let pub_js = ends.publisher::<JointState>(&mut node, Topic::JointStates)?;
    let pub_ms = ends.publisher::<MechanismState>(&mut node, Topic::MechanismState)?;
    let pub_clock = if nc.publish_clock {
        Some(ends.publisher::<Clock>(&mut node, Topic::Clock)?)
    } else {
        None
    };
    let pub_diag = ends.publisher::<DiagnosticArray>(&mut node, Topic::Diagnostics)?;
    let pub_desc = ends.publisher::<StringMsg>(&mut node, Topic::RobotDescription)?;
    let pub_tf = if nc.publish_tf {
        Some(ends.publisher::<TFMessage>(&mut node, Topic::Tf)?)
    } else {
        None
    };
    let pub_markers = ends.publisher::<MarkerArray>(&mut node, Topic::Markers)?;
    let (reset_name, pause_name) = (names.resolve("~/reset"), names.resolve("~/pause"));
    let srv_reset = server::<TriggerRequest, TriggerResponse>(&mut node, &reset_name, "Trigger")?;
    let srv_pause = server::<SetBoolRequest, SetBoolResponse>(&mut node, &pause_name, "SetBool")?;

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
    log::info!(
        "subscribes {}; publishes {}, keep-last {}; services {} (std_srvs/Trigger), {} (std_srvs/SetBool)",
        describe(&resolved, &nc, Direction::In),
        describe(&resolved, &nc, Direction::Out),
        depth,
        reset_name,
        pause_name
    );

    // The recorder: every topic of the table, in table order.
    let (recorder, bag_thread) = match &record {
        None => (None, None),
        Some(r) => {
            let bag_topics = TOPICS
                .iter()
                .map(|s| s.bag_topic(&resolved[&s.topic], depth))
                .collect();
            let (rec, h) = Recorder::start(r, bag_topics, &params.to_yaml())?;
            log::info!("recording to {}", r.dir.display());
            (Some(rec), Some(h))
        }
    };

    // The URDF, once: transient local keeps it for late joiners.
    let description = robot_description(&params, &names);
    if let Some(r) = &recorder {
        let now = wall_ns();
        r.record(Topic::RobotDescription.index(), now, now, &description);
    }
    if let Err(e) = pub_desc.publish(description) {
        log::warn!("cannot publish the robot description: {e:?}");
    }
    let visuals = Visuals::new(&params, sim.node_info());

    let cx = StateContext {
        dof_names: sim.dof_names().to_vec(),
        nodes: sim.node_info().to_vec(),
        source: model.torque.source,
    };
    // Commands in: torque_command and joint_commands feed one path. In
    // lockstep each command is a tick, which the tick thread waits for:
    // tasks take them as they come. In real time the tick thread takes
    // them itself at each tick (`CommandPoll`), which wakes no other
    // thread per command.
    let commands = Arc::new(Commands::default());
    let (lock_tx, lock_rx) = std::sync::mpsc::sync_channel::<f64>(1024);
    let path = Arc::new(CommandPath {
        counts: Arc::clone(&commands),
        lockstep: nc.lockstep.then_some(lock_tx),
        max_torque: nc.max_torque,
        last_warn: Mutex::new(None),
    });
    let (tasks, poll) = if nc.lockstep {
        let cmd_task = torque_commands(sub_cmd, Arc::clone(&path), recorder.clone());
        let joint_task = joint_commands(sub_joint, path, recorder.clone());
        (Some((cmd_task, joint_task)), None)
    } else {
        let mut poll = CommandPoll::new(sub_cmd, sub_joint, path, recorder.clone());
        let poll: Box<dyn FnMut() + Send> = Box::new(move || poll.poll());
        (None, Some(poll))
    };
    let command_tasks = async move {
        match tasks {
            Some((a, b)) => {
                tokio::select! {
                    _ = a => {},
                    _ = b => {},
                }
            }
            None => std::future::pending().await,
        }
    };

    // The tick loop.
    let (ctl_tx, ctl_rx) = std::sync::mpsc::channel::<Control>();
    let (out_tx, out_rx) = tokio::sync::mpsc::channel::<Output>(256);
    let io = TickerIo {
        commands: Arc::clone(&commands),
        poll,
        lockstep: lock_rx,
        control: ctl_rx,
        output: out_tx,
    };
    let ticker_nc = nc.clone();
    let ticker = create(
        "tick thread",
        std::thread::Builder::new()
            .name("flexcrank-tick".into())
            .spawn(move || ticker::run(sim, ticker_nc, io)),
    )?;

    // States out.
    let last = Arc::new(Mutex::new(None::<Diag>));
    let outputs = Outputs {
        joint_states: pub_js,
        mechanism_state: pub_ms,
        clock: pub_clock,
        tf: pub_tf,
        markers: pub_markers,
        diagnostics: pub_diag,
        visuals,
        feed,
        recorder: recorder.clone(),
        context: cx,
        commands: Arc::clone(&commands),
        hardware_id: names.fqn(),
        source: model.torque.source,
        last: Arc::clone(&last),
    };
    let pub_task = outputs.run(out_rx);

    // Services.
    let ctl_reset = ctl_tx.clone();
    let reset_task = serve(srv_reset, move |_req: TriggerRequest| {
        let tx = ctl_reset.clone();
        async move {
            match ask(&tx, Control::Reset).await {
                Ok(()) => TriggerResponse {
                    success: true,
                    message: "reset to the initial state".into(),
                },
                Err(e) => TriggerResponse {
                    success: false,
                    message: e,
                },
            }
        }
    });
    let ctl_pause = ctl_tx.clone();
    let pause_task = serve(srv_pause, move |req: SetBoolRequest| {
        let tx = ctl_pause.clone();
        async move {
            let on = req.data;
            match ask(&tx, |r| Control::Pause(on, r)).await {
                Ok(()) => TriggerResponse {
                    success: true,
                    message: if on { "paused" } else { "running" }.into(),
                },
                Err(e) => TriggerResponse {
                    success: false,
                    message: e,
                },
            }
        }
    });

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
            _ = command_tasks => {},
            _ = pub_task => {},
            _ = reset_task => {},
            _ = pause_task => {},
            _ = status_task => {},
        }
    };
    tokio::select! {
        _ = work => log::error!("a node task ended unexpectedly; stopping"),
        s = shutdown_signal() => log::info!("{s}: shutting down"),
    }
    // Stop the tick loop, then drop the DDS endpoints (they live in the
    // tasks, dropped with `work`, but for the URDF's), the node, the
    // spinner, the context.
    drop(pub_desc);
    let _ = ctl_tx.send(Control::Shutdown);
    let _ = tokio::task::spawn_blocking(move || ticker.join()).await;
    // The tasks (and their recorder handles) are gone: the last sender
    // drops here and the bag thread finishes the file.
    drop(recorder);
    if let Some(h) = bag_thread {
        let _ = tokio::task::spawn_blocking(move || h.join()).await;
    }
    if let Some(v) = view {
        v.stop(Duration::from_millis(500)).await;
    }
    drop(node);
    let _ = tokio::time::timeout(Duration::from_millis(500), spin_task).await;
    drop(context);
    Ok(())
}

/// A std_srvs service server named `full` (reliable, depth 10, as rclcpp's
/// services default).
fn server<Req, Resp>(
    node: &mut ros2_client::Node,
    full: &str,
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
        &ServiceTypeName::new("std_srvs", ty),
        qos.clone(),
        qos,
    );
    create(&format!("service {full}"), r)
}

/// The created topics with their resolved names.
struct Endpoints<'a> {
    topics: &'a HashMap<Topic, ros2_client::dds::rustdds::Topic>,
    resolved: &'a HashMap<Topic, String>,
}

impl Endpoints<'_> {
    fn publisher<M: serde::Serialize>(
        &self,
        node: &mut ros2_client::Node,
        t: Topic,
    ) -> Result<ros2_client::Publisher<M>, NodeError> {
        let what = format!("publisher {}", self.resolved[&t]);
        create(&what, node.create_publisher(&self.topics[&t], None))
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
