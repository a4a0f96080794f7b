//! The ROS 2 parameter-file format and the node's own settings.
//!
//! ```yaml
//! flexcrank:               # node name, `/flexcrank` or the wildcard `/**`
//!   ros__parameters:
//!     crank: {length: 0.1, area: 1.107e-3, ...}   # the model: see crate::model::config
//!     ...
//!     node: {publish_rate: 1000.0, ...}           # the node: NodeConfig
//! ```
//!
//! Nested maps are ROS 2 parameter namespaces: `crank.length` is the name
//! `ros2 param get` shows. As in ROS 2 the sections `/**`, then the node's
//! base name, then its fully qualified name apply in that order, key by
//! key; the node then applies each `--params-file` and each
//! `-p name:=value`. The same file serves `simulate --config` and the
//! node's `--params-file`.

use ros2_client::ParameterValue;
use serde::{Deserialize, Serialize};
use serde_yaml_ng::{Mapping, Value};

use super::qos::QosOverrides;
use crate::model::{InvalidConfig, ModelConfig, RawModel};
use crate::rig::{RawRig, RigConfig};

/// A parameter file or set of parameters that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// Not YAML.
    #[error("config is not valid YAML")]
    Yaml(#[source] serde_yaml_ng::Error),
    /// No `ros__parameters` section applies to the node.
    #[error("config has no `{node}:` (or `/{node}:` or `/**:`) section with `ros__parameters`")]
    NoSection {
        /// The node name looked for.
        node: String,
    },
    /// A key is unknown, missing or of the wrong type.
    #[error("config key `{key}`: {message}")]
    Schema {
        /// Dotted path of the key (or of its parent for a missing key).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value breaks a rule.
    #[error(transparent)]
    Invalid(#[from] InvalidConfig),
    /// A `--params-file` is at fault.
    #[error("in {path}")]
    InFile {
        /// The file.
        path: String,
        /// What is wrong in it.
        #[source]
        source: Box<ParamsError>,
    },
}

/// The `node.*` keys as written, with the defaults a missing key takes.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawNode {
    /// Control ticks per simulated second, Hz.
    pub publish_rate: f64,
    /// Simulated seconds per wall second; 0 runs as fast as possible.
    pub real_time_factor: f64,
    /// One tick per command received.
    pub lockstep: bool,
    /// Commands beyond ±max_torque are saturated, N·m.
    pub max_torque: f64,
    /// Simulated time without a command before the watchdog, s.
    pub command_timeout: f64,
    /// |φ̇| beyond this trips the simulation, rad/s.
    pub max_speed: f64,
    /// Keep-last depth of the node's endpoints.
    pub qos_depth: i64,
    /// How long a subscriber of a reliable topic may leave its samples
    /// unacknowledged before the node's writer of that topic stalls, s of
    /// the topic's own publications.
    pub ack_window: f64,
    /// Publish /clock.
    pub publish_clock: bool,
    /// Wake this long before each deadline and spin to it, µs.
    pub busy_wait_us: f64,
    /// The ticks' deadlines this long past every whole period on
    /// CLOCK_MONOTONIC, µs; −1: counted from the node's start.
    pub tick_phase_us: f64,
    /// Publish the URDF's moving transforms on /tf.
    pub publish_tf: bool,
    /// Rate of the deformed-shape markers (and the Foxglove scene), Hz of
    /// simulated time.
    pub visual_rate: f64,
    /// Magnification of the elastic deflections in the markers.
    pub deflection_scale: f64,
    /// CPUs the node's threads may run on (empty: any).
    pub cpu_affinity: Vec<i64>,
    /// A PM QoS request held on /dev/cpu_dma_latency while the node runs,
    /// µs; −1: none.
    pub cpu_dma_latency_us: i64,
    /// What the node does when the rod leaves the model's small-strain
    /// range.
    pub validity: Validity,
}

/// `node.validity`: what a run does where the rod's midspan deflection
/// passes 1 % of its length, the edge of the small-strain model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Validity {
    /// Warn once (log, /diagnostics WARN) and go on.
    #[default]
    Warn,
    /// Stop at the step that passes it, as at overspeed: a plant that has
    /// left its model must not pretend.
    Trip,
}

impl Default for RawNode {
    /// The node's defaults, each for a reason.
    fn default() -> Self {
        RawNode {
            // 1 kHz: the control rate of ros2_control hardware loops.
            publish_rate: 1000.0,
            // Real time.
            real_time_factor: 1.0,
            lockstep: false,
            // 10 N·m: 100× the paper's torque, far above any sane command.
            max_torque: 10.0,
            // 0.5 s: 500 missed 1 kHz commands.
            command_timeout: 0.5,
            // ~9500 rpm: the rigid kinematics stay valid, but the
            // deflections grow past the linear theory's range.
            max_speed: 1000.0,
            // ROS 2's default history depth.
            qos_depth: 10,
            // 60 s: a RustDDS reliable writer holds every sample its
            // slowest reader has not acknowledged, and a crashed reader
            // acknowledges nothing until its participant's lease ends:
            // Cyclone DDS 10 s, Fast DDS (rclpy's default) 20 s, RustDDS
            // 50 s. A window shorter than the lease stops the topic for
            // every reader in between (tests/churn.rs).
            ack_window: 60.0,
            // Simulators publish /clock.
            publish_clock: true,
            // No busy waiting: sleep to each deadline.
            busy_wait_us: 0.0,
            // Ticks counted from the start, wherever that falls: one node
            // needs no phase.
            tick_phase_us: -1.0,
            // TF from the node itself; false leaves it to a robot_state_publisher.
            publish_tf: true,
            // 30 Hz: a display's frame rate, 1/33 of the 1 kHz ticks.
            visual_rate: 30.0,
            // Deflections are µm on links of 0.1 m: ×1000 makes them mm.
            deflection_scale: 1000.0,
            // Any CPU, as the scheduler likes.
            cpu_affinity: Vec::new(),
            // No request: idle CPUs sleep as the kernel likes (a request
            // keeps them polling, which burns the core).
            cpu_dma_latency_us: -1,
            // Today's behaviour; a HIL rig sets trip (config/hil.yaml).
            validity: Validity::Warn,
        }
    }
}

/// CPU ids a CPU set can hold (glibc's CPU_SETSIZE).
pub const CPU_IDS: i64 = 1024;

/// The largest CPU latency request the kernel takes, µs (its default,
/// no constraint).
pub const CPU_LATENCY_MAX: i64 = 2_000_000_000;

/// The most samples a writer's acknowledgement window holds: 10 minutes
/// at 1 kHz. A reader that acknowledges nothing makes the node hold
/// about 2.3 kB per tick over its tick-rate topics (measured,
/// tests/churn.rs), 1.4 GB for this window.
pub const ACK_WINDOW_SAMPLES: usize = 600_000;

/// The checked node settings.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeConfig {
    raw: RawNode,
    steps_per_tick: u64,
}

impl std::ops::Deref for NodeConfig {
    type Target = RawNode;
    fn deref(&self) -> &RawNode {
        &self.raw
    }
}

fn invalid(key: &str, value: impl ToString, rule: &str) -> InvalidConfig {
    InvalidConfig::new(key, value, rule)
}

fn check(key: &str, v: f64, ok: bool, rule: &str) -> Result<(), InvalidConfig> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(invalid(key, v, rule))
    }
}

impl NodeConfig {
    /// Checks the node's keys against the model's solver step `dt`.
    ///
    /// # Errors
    /// [`InvalidConfig`] naming the key at fault.
    pub fn new(raw: RawNode, dt: f64) -> Result<Self, InvalidConfig> {
        let n = &raw;
        check(
            "node.publish_rate",
            n.publish_rate,
            n.publish_rate > 0.0,
            "must be positive",
        )?;
        let steps = 1.0 / (n.publish_rate * dt);
        let whole = steps.round();
        if whole < 1.0 || (steps - whole).abs() > 1e-6 * whole {
            return Err(invalid(
                "node.publish_rate",
                n.publish_rate,
                &format!("the control period 1/publish_rate must be a whole number of solver steps dt = {dt} s"),
            ));
        }
        let pos = "must be positive";
        let nonneg = "must be zero or positive";
        check(
            "node.real_time_factor",
            n.real_time_factor,
            n.real_time_factor >= 0.0,
            nonneg,
        )?;
        check("node.max_torque", n.max_torque, n.max_torque > 0.0, pos)?;
        check(
            "node.command_timeout",
            n.command_timeout,
            n.command_timeout > 0.0,
            pos,
        )?;
        check("node.max_speed", n.max_speed, n.max_speed > 0.0, pos)?;
        check(
            "node.busy_wait_us",
            n.busy_wait_us,
            n.busy_wait_us >= 0.0,
            nonneg,
        )?;
        if n.busy_wait_us * 1e-6 >= 1.0 / n.publish_rate {
            return Err(invalid(
                "node.busy_wait_us",
                n.busy_wait_us,
                "must be shorter than the control period",
            ));
        }
        // The wall period the pacer keeps (none as fast as possible).
        let wall_period_us = 1e6 / (n.publish_rate * n.real_time_factor);
        check(
            "node.tick_phase_us",
            n.tick_phase_us,
            n.tick_phase_us == -1.0
                || (n.tick_phase_us >= 0.0
                    && (n.real_time_factor == 0.0 || n.tick_phase_us < wall_period_us)),
            "must be -1 (ticks counted from the start) or at least 0 and shorter than the wall-clock period, 1 / (node.publish_rate × node.real_time_factor)",
        )?;
        check(
            "node.visual_rate",
            n.visual_rate,
            n.visual_rate > 0.0 && n.visual_rate <= n.publish_rate,
            "must be positive and at most node.publish_rate (one picture per tick at most)",
        )?;
        check(
            "node.deflection_scale",
            n.deflection_scale,
            n.deflection_scale > 0.0,
            pos,
        )?;
        let cpus = &n.cpu_affinity;
        if let Some(bad) = cpus.iter().find(|&&c| !(0..CPU_IDS).contains(&c)) {
            return Err(invalid(
                "node.cpu_affinity",
                format!("{cpus:?}"),
                &format!("CPU id {bad} is not one from 0 to {}", CPU_IDS - 1),
            ));
        }
        if let Some(dup) = cpus
            .iter()
            .enumerate()
            .find(|(i, c)| cpus[..*i].contains(c))
        {
            return Err(invalid(
                "node.cpu_affinity",
                format!("{cpus:?}"),
                &format!("CPU id {} is listed twice", dup.1),
            ));
        }
        if !(n.cpu_dma_latency_us == -1 || (0..=CPU_LATENCY_MAX).contains(&n.cpu_dma_latency_us)) {
            return Err(invalid(
                "node.cpu_dma_latency_us",
                n.cpu_dma_latency_us,
                &format!("must be -1 (no request) or an integer from 0 to {CPU_LATENCY_MAX}"),
            ));
        }
        if !(1..=10_000).contains(&n.qos_depth) {
            return Err(invalid(
                "node.qos_depth",
                n.qos_depth,
                "must be an integer from 1 to 10000",
            ));
        }
        check(
            "node.ack_window",
            n.ack_window,
            n.ack_window > 0.0 && n.ack_window * n.publish_rate <= ACK_WINDOW_SAMPLES as f64,
            &format!("must be positive and hold at most {ACK_WINDOW_SAMPLES} ticks (node.publish_rate × node.ack_window)"),
        )?;
        Ok(NodeConfig {
            raw,
            steps_per_tick: whole as u64,
        })
    }

    /// Solver steps per control tick (1 / (publish_rate · dt)).
    pub fn steps_per_tick(&self) -> u64 {
        self.steps_per_tick
    }

    /// Keep-last depth of the node's endpoints.
    pub fn depth(&self) -> usize {
        self.raw.qos_depth as usize
    }

    /// The acknowledgement window of a reliable writer publishing at
    /// `rate` Hz: `node.ack_window` seconds of its samples, at least one.
    pub fn ack_window_samples(&self, rate: f64) -> usize {
        ((self.raw.ack_window * rate).ceil() as usize).clamp(1, ACK_WINDOW_SAMPLES)
    }
}

/// Everything a parameter file configures: the model and the node.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// The physics.
    pub model: ModelConfig,
    /// The node's settings (ignored by the offline commands but `simulate
    /// --bag`, which records at the node's tick rate).
    pub node: NodeConfig,
    /// The test rig's instruments (`rig:`; ideal when absent).
    pub rig: RigConfig,
    /// `qos_overrides` (none when absent): ROS 2's per-endpoint QoS.
    pub qos_overrides: QosOverrides,
}

/// The paper's maximal-stiffness mechanism (config/paper-max-stiffness.yaml).
pub const PAPER_MAX_STIFFNESS_YAML: &str = include_str!("../../config/paper-max-stiffness.yaml");
/// The paper's minimal-stiffness mechanism (config/paper-min-stiffness.yaml).
pub const PAPER_MIN_STIFFNESS_YAML: &str = include_str!("../../config/paper-min-stiffness.yaml");
/// The node's embedded default (config/default.yaml).
pub const DEFAULT_YAML: &str = include_str!("../../config/default.yaml");
/// The hardware-in-the-loop set-up (config/hil.yaml).
pub const HIL_YAML: &str = include_str!("../../config/hil.yaml");

impl Params {
    /// Parses a parameter file for the node named `node` (no leading slash).
    ///
    /// # Errors
    /// [`ParamsError`] naming the first key at fault.
    pub fn from_yaml(text: &str, node: &str) -> Result<Self, ParamsError> {
        Self::from_mapping(ros_parameters(
            text,
            &format!("/{}", node.trim_start_matches('/')),
        )?)
    }

    /// The node's embedded default.
    pub fn embedded_default() -> Self {
        Self::from_yaml(DEFAULT_YAML, "flexcrank")
            .expect("the embedded default is checked by the tests")
    }

    /// Checks a merged `ros__parameters` mapping.
    ///
    /// # Errors
    /// [`ParamsError`] naming the first key at fault.
    pub fn from_mapping(mut params: Mapping) -> Result<Self, ParamsError> {
        let node = params
            .remove("node")
            .unwrap_or(Value::Mapping(Mapping::new()));
        let rig = params
            .remove("rig")
            .unwrap_or(Value::Mapping(Mapping::new()));
        let qos = params
            .remove("qos_overrides")
            .unwrap_or(Value::Mapping(Mapping::new()));
        let qos_overrides: QosOverrides = deserialize(qos, "qos_overrides.")?;
        qos_overrides.check_values()?;
        let raw_model: RawModel = deserialize(Value::Mapping(params), "")?;
        let raw_node: RawNode = deserialize(node, "node.")?;
        let raw_rig: RawRig = deserialize(rig, "rig.")?;
        let model = ModelConfig::try_from(raw_model)?;
        let node = NodeConfig::new(raw_node, model.dt)?;
        let rig = RigConfig::try_from(raw_rig)?;
        Ok(Params {
            model,
            node,
            rig,
            qos_overrides,
        })
    }

    /// The parameters as one mapping, in the file's layout.
    fn to_mapping(&self) -> Mapping {
        let mut m = match serde_yaml_ng::to_value(&self.model) {
            Ok(Value::Mapping(m)) => m,
            _ => unreachable!("a struct serialises to a mapping"),
        };
        if let Ok(node) = serde_yaml_ng::to_value(&*self.node) {
            m.insert("node".into(), node);
        }
        if let Ok(rig) = serde_yaml_ng::to_value(&*self.rig) {
            m.insert("rig".into(), rig);
        }
        if !self.qos_overrides.is_empty() {
            if let Ok(q) = serde_yaml_ng::to_value(&self.qos_overrides) {
                m.insert("qos_overrides".into(), q);
            }
        }
        m
    }

    /// The parameters as ROS declares them: dotted names (`crank.length`),
    /// typed values, sorted by name.
    pub fn declared(&self) -> Vec<(String, ParameterValue)> {
        let mut out = Vec::new();
        flatten("", &Value::Mapping(self.to_mapping()), &mut out);
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    /// The parameters as a parameter file for node `flexcrank` (what a bag
    /// stores, and what `replay` reads back).
    pub fn to_yaml(&self) -> String {
        let mut params = Mapping::new();
        params.insert("ros__parameters".into(), Value::Mapping(self.to_mapping()));
        let mut top = Mapping::new();
        top.insert("flexcrank".into(), Value::Mapping(params));
        serde_yaml_ng::to_string(&top).expect("a mapping of plain values serialises")
    }
}

/// Deserializes `value`, naming the offending key (with `prefix`).
fn deserialize<T: serde::de::DeserializeOwned>(
    value: Value,
    prefix: &str,
) -> Result<T, ParamsError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
        ParamsError::Schema {
            key: match (prefix, key.as_str()) {
                ("", ".") => "<top>".into(),
                (p, ".") => p.trim_end_matches('.').into(),
                (p, k) => format!("{p}{k}"),
            },
            message: e.into_inner().to_string(),
        }
    })
}

/// The merged `ros__parameters` for the node `fqn` (`/ns/name`) from a
/// parameter file: the sections `/**`, then `name`, `/name`, then
/// `ns/name` and `/ns/name`.
///
/// # Errors
/// Invalid YAML, a section that is not a `ros__parameters` map, or no
/// section for the node.
pub fn ros_parameters(text: &str, fqn: &str) -> Result<Mapping, ParamsError> {
    let base = fqn.rsplit('/').next().unwrap_or(fqn).to_string();
    let rel = fqn.trim_start_matches('/').to_string();
    let doc: Value = serde_yaml_ng::from_str(text).map_err(ParamsError::Yaml)?;
    let Value::Mapping(top) = doc else {
        return Err(ParamsError::NoSection { node: base });
    };
    let mut merged = Mapping::new();
    let mut found = false;
    let mut names = vec!["/**".to_string(), base.clone(), format!("/{base}")];
    for extra in [rel, fqn.to_string()] {
        if !names.contains(&extra) {
            names.push(extra);
        }
    }
    for name in &names {
        let Some(section) = top.get(Value::String(name.clone())) else {
            continue;
        };
        let params = section
            .as_mapping()
            .and_then(|s| s.get("ros__parameters"))
            .and_then(Value::as_mapping)
            .ok_or_else(|| ParamsError::Schema {
                key: name.clone(),
                message: "expected a map with a `ros__parameters` map inside".into(),
            })?;
        merge(&mut merged, params);
        found = true;
    }
    if found {
        Ok(merged)
    } else {
        Err(ParamsError::NoSection { node: base })
    }
}

/// Deep merge: maps merge key by key, anything else replaces.
fn merge(target: &mut Mapping, src: &Mapping) {
    for (k, v) in src {
        match (target.get_mut(k), v) {
            (Some(Value::Mapping(t)), Value::Mapping(s)) => merge(t, s),
            _ => {
                target.insert(k.clone(), v.clone());
            }
        }
    }
}

/// Sets `a.b.c` in nested maps, creating maps on the way.
pub fn set_dotted(map: &mut Mapping, name: &str, value: Value) {
    match name.split_once('.') {
        None => {
            map.insert(Value::String(name.into()), value);
        }
        Some((head, rest)) => {
            let key = Value::String(head.into());
            if !matches!(map.get(&key), Some(Value::Mapping(_))) {
                map.insert(key.clone(), Value::Mapping(Mapping::new()));
            }
            if let Some(Value::Mapping(inner)) = map.get_mut(&key) {
                set_dotted(inner, rest, value);
            }
        }
    }
}

/// The node's parameters in ROS 2's order: the base config (`--config
/// FILE` or the embedded default; its `flexcrank` section applies whatever
/// the node is renamed to), then each `--params-file` (path, text), then
/// each `-p name:=value`.
///
/// # Errors
/// [`ParamsError`] naming the key at fault (and the file, for a params file).
pub fn merged(
    base: &str,
    files: &[(String, String)],
    overrides: &[(String, Value)],
    fqn: &str,
) -> Result<Params, ParamsError> {
    let mut params = match ros_parameters(base, fqn) {
        Err(ParamsError::NoSection { .. }) => ros_parameters(base, "/flexcrank")?,
        other => other?,
    };
    for (path, text) in files {
        match ros_parameters(text, fqn) {
            Ok(p) => merge(&mut params, &p),
            // A params file may hold other nodes only: nothing to apply.
            Err(ParamsError::NoSection { .. }) => {}
            Err(e) => {
                return Err(ParamsError::InFile {
                    path: path.clone(),
                    source: Box::new(e),
                })
            }
        }
    }
    for (name, value) in overrides {
        set_dotted(&mut params, name, value.clone());
    }
    Params::from_mapping(params)
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, ParameterValue)>) {
    let name = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match v {
        Value::Mapping(m) => {
            for (k, v) in m {
                flatten(&name(k.as_str().unwrap_or_default()), v, out);
            }
        }
        Value::Bool(b) => out.push((prefix.into(), ParameterValue::Boolean(*b))),
        Value::Number(n) => out.push((
            prefix.into(),
            match n.as_i64() {
                Some(i) if !n.is_f64() => ParameterValue::Integer(i),
                _ => ParameterValue::Double(n.as_f64().unwrap_or(f64::NAN)),
            },
        )),
        Value::String(s) => out.push((prefix.into(), ParameterValue::String(s.clone()))),
        Value::Sequence(items) => {
            let ints: Option<Vec<i64>> = items.iter().map(Value::as_i64).collect();
            if let Some(ints) = ints {
                out.push((prefix.into(), ParameterValue::IntegerArray(ints)));
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::TorqueSource;

    #[test]
    fn presets_and_files_agree() {
        let max = Params::from_yaml(PAPER_MAX_STIFFNESS_YAML, "flexcrank").unwrap();
        let min = Params::from_yaml(PAPER_MIN_STIFFNESS_YAML, "flexcrank").unwrap();
        assert_eq!(max.model, ModelConfig::paper_max_stiffness());
        assert_eq!(min.model, ModelConfig::paper_min_stiffness());
        assert_eq!(max.node, NodeConfig::new(RawNode::default(), 1e-5).unwrap());
        let d = Params::embedded_default();
        assert_eq!(d.model.torque.source, TorqueSource::LawPlusCommand);
        assert_eq!(d.node.steps_per_tick(), 10);
        let hil = Params::from_yaml(HIL_YAML, "flexcrank").unwrap();
        assert_eq!(hil.model.torque.source, TorqueSource::Command);
    }

    fn with(edit: &str, value: &str) -> Result<Params, ParamsError> {
        let mut params = ros_parameters(PAPER_MAX_STIFFNESS_YAML, "/flexcrank").unwrap();
        let path: Vec<&str> = edit.split('.').collect();
        let mut map = &mut params;
        for p in &path[..path.len() - 1] {
            map = map.get_mut(*p).unwrap().as_mapping_mut().unwrap();
        }
        let last = path[path.len() - 1];
        if value == "<remove>" {
            map.remove(last);
        } else {
            map.insert(last.into(), serde_yaml_ng::from_str(value).unwrap());
        }
        Params::from_mapping(params)
    }

    #[test]
    fn unknown_missing_and_mistyped_keys_are_named() {
        for (key, value, named) in [
            ("crank.lenght", "0.1", "lenght"),
            ("rod.density", "<remove>", "density"),
            ("mesh.n_rod", "\"two\"", "mesh.n_rod"),
            ("torque.source", "wind", "torque.source"),
            ("dt", "<remove>", "dt"),
            ("node", "{publish_rat: 10.0}", "publish_rat"),
            ("node", "{lockstep: 3}", "node.lockstep"),
        ] {
            let err = with(key, value).unwrap_err().to_string();
            assert!(err.contains(named), "{key}={value}: {err}");
        }
        let err = with("torque.source", "wind").unwrap_err().to_string();
        assert!(err.contains("wind"), "{err}");
    }

    #[test]
    fn impossible_node_values_name_their_key() {
        for (value, named) in [
            ("{publish_rate: 3000.0}", "node.publish_rate"),
            ("{real_time_factor: -1.0}", "node.real_time_factor"),
            ("{qos_depth: 0}", "node.qos_depth"),
            ("{ack_window: 0}", "node.ack_window"),
            ("{ack_window: 1e9}", "node.ack_window"),
            ("{busy_wait_us: 2000.0}", "node.busy_wait_us"),
            ("{tick_phase_us: -0.5}", "node.tick_phase_us"),
            ("{tick_phase_us: 1000.0}", "node.tick_phase_us"),
            (
                "{tick_phase_us: 600.0, real_time_factor: 2.0}",
                "node.tick_phase_us",
            ),
            ("{visual_rate: 0.0}", "node.visual_rate"),
            ("{visual_rate: 2000.0}", "node.visual_rate"),
            ("{deflection_scale: -1.0}", "node.deflection_scale"),
            ("{cpu_affinity: [-1]}", "node.cpu_affinity"),
            ("{cpu_affinity: [1024]}", "node.cpu_affinity"),
            ("{cpu_affinity: [0, 1, 0]}", "node.cpu_affinity"),
            ("{cpu_dma_latency_us: -2}", "node.cpu_dma_latency_us"),
            (
                "{cpu_dma_latency_us: 2000000001}",
                "node.cpu_dma_latency_us",
            ),
        ] {
            match with("node", value).unwrap_err() {
                ParamsError::Invalid(e) => assert_eq!(e.key, named, "{e}"),
                other => panic!("{value}: expected Invalid, got {other}"),
            }
        }
        let p = with(
            "node",
            "{publish_rate: 500.0, lockstep: true, cpu_affinity: [1, 0]}",
        )
        .unwrap();
        assert_eq!(p.node.cpu_affinity, [1, 0]);
        assert_eq!(p.node.steps_per_tick(), 200);
        assert!(p.node.lockstep);
    }

    #[test]
    fn defaults_are_the_documented_ones() {
        let p = with("initial", "<remove>").unwrap();
        assert_eq!((p.model.initial.angle, p.model.initial.speed), (0.0, 0.0));
        let p = with("slider.offset", "<remove>").unwrap();
        assert_eq!(p.model.slider.offset, 0.0);
    }

    #[test]
    fn wildcard_section_is_overridden_by_the_node_section() {
        let text = format!(
            "{PAPER_MAX_STIFFNESS_YAML}\n/**:\n  ros__parameters:\n    dt: 2.0e-5\n    mesh: {{n_crank: 3, n_rod: 4}}\n"
        );
        let p = Params::from_yaml(&text, "flexcrank").unwrap();
        // The node section (dt 1e-5, mesh 1/2) wins over the wildcard.
        assert_eq!(p.model.dt, 1e-5);
        assert_eq!(p.model.n_rod(), 2);
        let only_wild = PAPER_MAX_STIFFNESS_YAML.replacen("flexcrank:", "/**:", 1);
        assert!(Params::from_yaml(&only_wild, "flexcrank").is_ok());
        let err = Params::from_yaml(PAPER_MAX_STIFFNESS_YAML, "other").unwrap_err();
        assert!(matches!(err, ParamsError::NoSection { .. }));
        assert!(matches!(
            Params::from_yaml("a: [1, 2", "flexcrank").unwrap_err(),
            ParamsError::Yaml(_)
        ));
    }

    #[test]
    fn qos_overrides_from_the_command_line_and_in_the_stored_yaml() {
        let overrides = vec![
            (
                "qos_overrides./rig0/joint_states.publisher.reliability".to_string(),
                Value::from("best_effort"),
            ),
            (
                "qos_overrides./rig0/joint_states.publisher.depth".to_string(),
                Value::from(1),
            ),
        ];
        let p = merged(DEFAULT_YAML, &[], &overrides, "/rig0/flexcrank").unwrap();
        let o = p.qos_overrides.0["/rig0/joint_states"].publisher.unwrap();
        assert_eq!(
            o.reliability,
            Some(super::super::qos::Reliability::BestEffort)
        );
        assert_eq!(o.depth, Some(1));
        let back = Params::from_yaml(&p.to_yaml(), "flexcrank").unwrap();
        assert_eq!(back, p);
        assert!(p
            .declared()
            .iter()
            .any(|(n, _)| n == "qos_overrides./rig0/joint_states.publisher.reliability"));
        // None: nothing stored, nothing declared.
        let d = Params::embedded_default();
        assert!(!d.to_yaml().contains("qos_overrides"));
        let bad = vec![(
            "qos_overrides./joint_states.publisher.depth".to_string(),
            Value::from(0),
        )];
        let e = merged(DEFAULT_YAML, &[], &bad, "/flexcrank").unwrap_err();
        assert!(
            matches!(&e, ParamsError::Invalid(c) if c.key == "qos_overrides./joint_states.publisher.depth"),
            "{e:?}"
        );
    }

    #[test]
    fn files_then_overrides_in_order() {
        let file = "/lab/crank1:\n  ros__parameters:\n    dt: 2.0e-5\n    mesh: {n_rod: 4}\nother:\n  ros__parameters: {dt: 1.0}\n".to_string();
        let overrides = vec![
            ("mesh.n_rod".to_string(), Value::from(6)),
            ("node.lockstep".to_string(), Value::from(true)),
        ];
        let p = merged(
            DEFAULT_YAML,
            &[("f.yaml".into(), file)],
            &overrides,
            "/lab/crank1",
        )
        .unwrap();
        assert_eq!(p.model.dt, 2e-5);
        assert_eq!(p.model.n_rod(), 6);
        assert_eq!(p.model.n_crank(), 1, "untouched keys keep the base value");
        assert!(p.node.lockstep);
        assert_eq!(p.node.steps_per_tick(), 50);
        let bad = vec![("crank.lenght".to_string(), Value::from(0.1))];
        let e = merged(DEFAULT_YAML, &[], &bad, "/flexcrank").unwrap_err();
        assert!(e.to_string().contains("lenght"), "{e}");
        let broken = [("bad.yaml".to_string(), "flexcrank: [".to_string())];
        let e = merged(DEFAULT_YAML, &broken, &[], "/flexcrank").unwrap_err();
        assert!(e.to_string().contains("bad.yaml"), "{e}");
        // A renamed node still takes the base file's flexcrank section.
        assert!(merged(DEFAULT_YAML, &[], &[], "/lab/other").is_ok());
    }

    /// The stored YAML parses back to the same parameters, bit for bit.
    #[test]
    fn stored_yaml_round_trips() {
        let d = Params::embedded_default();
        let p = Params {
            model: d
                .model
                .edited(|r| {
                    r.slider.offset = 0.0123;
                    r.damping.alpha = 3.5;
                    r.torque.mt1 = -0.0371;
                })
                .unwrap(),
            node: d.node,
            rig: RigConfig::try_from(
                serde_yaml_ng::from_str::<RawRig>(
                    "seed: 17\nencoder: {counts_per_rev: 10000, noise_counts: 0.3}\nfaults: [{at: 0.5, duration: 0.2, channel: encoder, kind: stuck}, {at: 1.0, channel: actuator, kind: derated, value: 0.25}]\n",
                )
                .unwrap(),
            )
            .unwrap(),
            qos_overrides: serde_yaml_ng::from_str(
                "/joint_states: {publisher: {reliability: best_effort, depth: 1}}",
            )
            .unwrap(),
        };
        assert_eq!(p.rig.faults.len(), 2);
        let back = Params::from_yaml(&p.to_yaml(), "flexcrank").unwrap();
        assert_eq!(back, p);
    }

    #[test]
    fn every_value_is_declared_with_its_type() {
        let p = Params::embedded_default().declared();
        let get = |n: &str| p.iter().find(|(k, _)| k == n).map(|(_, v)| v.clone());
        assert_eq!(get("crank.length"), Some(ParameterValue::Double(0.1)));
        assert_eq!(get("mesh.n_rod"), Some(ParameterValue::Integer(2)));
        assert_eq!(
            get("torque.source"),
            Some(ParameterValue::String("law_plus_command".into()))
        );
        assert_eq!(get("node.lockstep"), Some(ParameterValue::Boolean(false)));
        assert_eq!(get("dt"), Some(ParameterValue::Double(1e-4)));
        assert_eq!(get("spectral_radius"), Some(ParameterValue::Double(0.8)));
        assert_eq!(
            get("formulation"),
            Some(ParameterValue::String("coupled".into()))
        );
        assert_eq!(
            get("load.crank_viscous"),
            Some(ParameterValue::Double(2e-3))
        );
        assert_eq!(
            get("node.cpu_affinity"),
            Some(ParameterValue::IntegerArray(vec![]))
        );
        assert_eq!(
            get("node.deflection_scale"),
            Some(ParameterValue::Double(1000.0))
        );
        assert_eq!(
            get("node.cpu_dma_latency_us"),
            Some(ParameterValue::Integer(-1))
        );
        assert_eq!(
            get("node.tick_phase_us"),
            Some(ParameterValue::Double(-1.0))
        );
        // Declared though the file leaves them out: the defaults.
        assert_eq!(
            get("rod.yield_strength"),
            Some(ParameterValue::Double(276e6))
        );
        assert_eq!(
            get("node.validity"),
            Some(ParameterValue::String("warn".into()))
        );
        // The rig's 20 keys, ideal.
        assert_eq!(get("rig.seed"), Some(ParameterValue::Integer(0)));
        assert_eq!(
            get("rig.encoder.counts_per_rev"),
            Some(ParameterValue::Integer(0))
        );
        assert_eq!(
            get("rig.velocity"),
            Some(ParameterValue::String("ideal".into()))
        );
        assert_eq!(
            get("rig.strain_gauge.enabled"),
            Some(ParameterValue::Boolean(false))
        );
        assert_eq!(get("node.ack_window"), Some(ParameterValue::Double(60.0)));
        assert_eq!(p.len(), 67);
    }
}
