//! `flexcrank node`: the ROS 2 node.

use std::path::PathBuf;

use anyhow::Context;
use flexcrank::ros::args::{parse_ros_args, Names};
use flexcrank::ros::node::{self, NodeSettings};
use flexcrank::ros::params::{merged, DEFAULT_YAML};
use flexcrank::ros::recorder::RecordSettings;
use flexcrank::ros::security::{open_enclave, request, Enclave, Strategy};

use super::BadInput;

/// Runs the simulated mechanism as a ROS 2 node (ros2-client over DDS; no
/// ROS installation needed). Subscribes `torque_command`
/// (std_msgs/Float64, N·m); publishes `joint_states`
/// (sensor_msgs/JointState), `mechanism_state`
/// (flexcrank_msgs/MechanismState), `/clock` and `/diagnostics`; serves
/// `~/reset` (std_srvs/Trigger) and `~/pause` (std_srvs/SetBool). Without
/// --config it runs the embedded default: the paper's max-stiffness
/// mechanism driven by the paper's torque law plus commands. Honours
/// ROS_DOMAIN_ID, ROS_LOCALHOST_ONLY=1, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
/// and SROS2's ROS_SECURITY_* with --ros-args --enclave (docs/security.md).
/// With --foxglove it also serves the Foxglove app a live 3D view, the
/// state for plots and the config. Stops on SIGINT or SIGTERM.
#[derive(clap::Args, Debug, Default)]
pub struct Args {
    /// Base config (ROS 2 parameter file); --params-file and -p in --ros-args apply on top.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Record everything the node publishes and receives into this rosbag2
    /// bag directory (DIR/metadata.yaml, DIR/<name>_0.mcap).
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
    /// Replace an existing bag in the --record directory.
    #[arg(long)]
    overwrite: bool,
    /// Store chunks uncompressed (default: zstd).
    #[arg(long)]
    no_compression: bool,
    /// Also serve the live view to the Foxglove app (Foxglove WebSocket
    /// protocol) on IP:PORT; without a value on 127.0.0.1:8765.
    #[arg(
        long,
        value_name = "HOST:PORT",
        num_args = 0..=1,
        default_missing_value = flexcrank::foxglove::DEFAULT_ADDRESS,
        value_parser = flexcrank::foxglove::parse_address,
    )]
    foxglove: Option<std::net::SocketAddr>,
    /// ROS arguments: --ros-args [-r from:=to] [-r __ns:=/ns] [-r __node:=name]
    /// [-p name:=value] [--params-file FILE] [--log-level LEVEL].
    #[arg(
        trailing_var_arg = true,
        allow_hyphen_values = true,
        value_name = "--ros-args ..."
    )]
    ros_args: Vec<String>,
}

impl Args {
    /// The node on the embedded default, with these ROS arguments.
    pub fn from_ros_args(ros_args: Vec<String>) -> Self {
        Args {
            ros_args,
            ..Args::default()
        }
    }
}

fn domain_id() -> Result<u16, BadInput> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(v) if v.trim().is_empty() => Ok(0),
        Ok(v) => v
            .trim()
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or_else(|| BadInput(format!("ROS_DOMAIN_ID={v} is not a domain id (0 to 232)"))),
    }
}

fn localhost_only() -> bool {
    std::env::var("ROS_LOCALHOST_ONLY").is_ok_and(|v| v.trim() == "1")
        || std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .is_ok_and(|v| v.trim().eq_ignore_ascii_case("LOCALHOST"))
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if let Some(first) = a.ros_args.first() {
        if first != "--ros-args" {
            return Err(BadInput(format!(
                "unexpected argument `{first}` (ROS arguments start with --ros-args)"
            ))
            .into());
        }
    }
    let ros = parse_ros_args(&a.ros_args)?;
    init_logging(ros.log_level.as_deref());
    let names = Names::new("flexcrank", &ros);
    let read = |path: &std::path::Path, what: &str| {
        std::fs::read_to_string(path).map_err(|e| {
            anyhow::Error::new(e)
                .context(BadInput(format!("cannot read {what} {}", path.display())))
        })
    };
    let base = match &a.config {
        Some(p) => read(p, "config")?,
        None => DEFAULT_YAML.to_string(),
    };
    let mut files = Vec::new();
    for f in &ros.params_files {
        files.push((f.clone(), read(f.as_ref(), "--params-file")?));
    }
    let params = merged(&base, &files, &ros.params, &names.fqn()).map_err(|e| {
        let from = a
            .config
            .as_ref()
            .map_or("the embedded default".to_string(), |p| {
                p.display().to_string()
            });
        anyhow::Error::new(e).context(format!("config ({from}, params files, -p)"))
    })?;
    if let Some(dir) = &a.record {
        if !a.overwrite && flexcrank::bag::holds_bag(dir) {
            return Err(flexcrank::bag::BagError::Exists(dir.clone()).into());
        }
    }
    let security = security(ros.enclave.as_deref(), &names.fqn())?;
    let settings = NodeSettings {
        record: a.record.as_ref().map(|dir| RecordSettings {
            dir: dir.clone(),
            overwrite: a.overwrite,
            zstd: !a.no_compression,
        }),
        params,
        names,
        domain_id: domain_id()?,
        localhost_only: localhost_only(),
        foxglove: a.foxglove,
        security,
    };
    node::run(settings).context("the ROS 2 node failed")
}

/// The SROS2 enclave ROS_SECURITY_* and --enclave ask for, checked: with
/// ROS_SECURITY_STRATEGY=Enforce a bad one is refused (exit 2, naming the
/// file and why); otherwise the node goes on unsecured, with a warning.
fn security(enclave: Option<&str>, fqn: &str) -> anyhow::Result<Option<Enclave>> {
    let env = |k: &str| std::env::var(k).ok();
    let Some(req) = request(&env, enclave, fqn).map_err(|e| BadInput(format!("security: {e}")))?
    else {
        if enclave.is_some() {
            log::warn!("--enclave is ignored: security is off (ROS_SECURITY_ENABLE is not true)");
        }
        log::info!("security off (ROS_SECURITY_ENABLE is not true): an unsecured DDS participant");
        return Ok(None);
    };
    match open_enclave(&req) {
        Ok(e) => {
            log::info!(
                "security on ({:?}): enclave {} ({}), certificate {}, valid until {} ({} days)",
                req.strategy,
                e.name,
                e.dir.display(),
                e.subject,
                e.not_after,
                e.days_left
            );
            log::info!("governance: {}", e.governance.summary());
            if e.governance.protects_payloads() {
                log::warn!(
                    "governance protects payloads ({}): RustDDS 0.15.1 drops a received \
                     payload whose length is not a multiple of 4 unless its writer padded it \
                     (ROS 2 Jazzy's Fast DDS pads every sample; RustDDS writers, ros2-client \
                     programs among them, do not). The node pads what it sends. Protect the \
                     topics' submessages instead (metadata_protection_kind ENCRYPT, \
                     data_protection_kind NONE) and every writer's payload arrives: it is \
                     then encrypted with the submessage (docs/security.md)",
                    e.governance.data
                );
            }
            Ok(Some(e))
        }
        Err(err) if req.strategy == Strategy::Enforce => Err(BadInput(format!(
            "security (ROS_SECURITY_STRATEGY=Enforce): enclave {} refused: {err}",
            req.enclave
        ))
        .into()),
        Err(err) => {
            log::warn!(
                "security: enclave {} unusable ({err}); ROS_SECURITY_STRATEGY is Permissive, so \
                 the node runs UNSECURED: any participant on the domain can command it",
                req.enclave
            );
            Ok(None)
        }
    }
}

/// `log` to stderr: RUST_LOG if set, else `--log-level` (default info) for
/// flexcrank and warn for the DDS libraries.
fn init_logging(level: Option<&str>) {
    let default = match level.map(str::to_ascii_lowercase).as_deref() {
        Some("debug") => "debug",
        Some("warn") => "warn",
        Some("error") | Some("fatal") => "error",
        _ => "info",
    };
    // Quieted, each for a known reason: ros2-client warns that ROS_DISTRO is
    // unset (expected: nothing of ROS is installed); its spinner always
    // declares /clock as builtin_interfaces/Time (0.12.1), so RustDDS's
    // discovery logs an "inconsistent topic" error against the correct
    // rosgraph_msgs/Clock we publish; RustDDS warns of every datagram above
    // its fragment threshold (mechanism_state is ~1 kB, parameter replies more).
    let filter = format!(
        "warn,ros2_client::distributions=error,rustdds::discovery::discovery_db=off,\
         rustdds::network::udp_sender=error,flexcrank={default}"
    );
    let _ = env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(filter))
        .format_timestamp_micros()
        .try_init();
}
