//! Configuration: YAML in the ROS 2 parameter-file layout, parsed once into
//! a checked [`Config`].
//!
//! ```yaml
//! flexcrank:               # node name, `/flexcrank` or the wildcard `/**`
//!   ros__parameters:
//!     crank: {length: 0.1, area: 1.107e-3, second_moment: 1.775e-7,
//!             youngs_modulus: 0.71e11, density: 2710.0}
//!     rod:   {length: 0.4, area: 1.225e-4, ...}
//!     slider: {mass: 0.2, offset: 0.0}
//!     damping: {alpha: 0.0, beta: 9.03e-7}
//!     torque: {source: law, mt0: 0.1, mt1: 0.1}
//!     mesh: {n_crank: 1, n_rod: 2}
//!     dt: 1.0e-5
//!     initial: {angle: 0.0, speed: 0.0}
//! ```
//!
//! Nested maps are ROS 2 parameter namespaces: `crank.length` is the
//! parameter name a ROS tool shows. As in ROS 2, the wildcard section `/**`
//! applies first and the node's own section overrides it key by key.
//! Defaults exist only where the model defines one: `slider.offset` (0),
//! `damping.alpha` (0, eq. 7 has no mass term), `initial` (the paper's zero
//! initial conditions). Every other key must be present.

use serde::Deserialize;
use serde_yaml_ng::{Mapping, Value};

use crate::fem::beam::BeamProps;

/// A configuration that cannot be used, with the key at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// Not YAML.
    #[error("config is not valid YAML: {0}")]
    Yaml(String),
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
    /// A value breaks a physical or numerical rule.
    #[error("config key `{key}` = {value}: {rule}")]
    Invalid {
        /// Dotted parameter name.
        key: String,
        /// The value given.
        value: String,
        /// The rule it breaks.
        rule: String,
    },
}

/// Where the torque on the crank comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TorqueSource {
    /// The paper's law (eq. 13) alone; commands are ignored.
    Law,
    /// The torque supplied per step (a command) alone.
    Command,
    /// The law plus the supplied torque.
    LawPlusCommand,
}

impl TorqueSource {
    /// Whether the law contributes.
    pub fn uses_law(self) -> bool {
        matches!(self, TorqueSource::Law | TorqueSource::LawPlusCommand)
    }

    /// Whether the supplied torque contributes.
    pub fn uses_command(self) -> bool {
        matches!(self, TorqueSource::Command | TorqueSource::LawPlusCommand)
    }

    /// The name used in config files and messages.
    pub fn as_str(self) -> &'static str {
        match self {
            TorqueSource::Law => "law",
            TorqueSource::Command => "command",
            TorqueSource::LawPlusCommand => "law_plus_command",
        }
    }
}

/// A uniform link: a straight Euler-Bernoulli beam.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// Length, m.
    pub length: f64,
    /// Cross-section area, m².
    pub area: f64,
    /// Second moment of area, m⁴.
    pub second_moment: f64,
    /// Young's modulus, Pa.
    pub youngs_modulus: f64,
    /// Density, kg/m³.
    pub density: f64,
}

impl LinkConfig {
    /// Section and material for the beam element.
    pub fn props(&self) -> BeamProps {
        BeamProps {
            area: self.area,
            second_moment: self.second_moment,
            youngs_modulus: self.youngs_modulus,
            density: self.density,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSlider {
    mass: f64,
    #[serde(default)]
    offset: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDamping {
    #[serde(default)]
    alpha: f64,
    beta: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTorque {
    source: TorqueSource,
    mt0: f64,
    mt1: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMesh {
    n_crank: i64,
    n_rod: i64,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInitial {
    #[serde(default)]
    angle: f64,
    #[serde(default)]
    speed: f64,
}

/// Defaults of the node section, and why.
mod node_defaults {
    /// 1 kHz: the control rate of ros2_control hardware loops.
    pub fn publish_rate() -> f64 {
        1000.0
    }
    /// Real time.
    pub fn real_time_factor() -> f64 {
        1.0
    }
    /// 10 N·m: 100× the paper's torque, far above any sane command.
    pub fn max_torque() -> f64 {
        10.0
    }
    /// 0.5 s: 500 missed 1 kHz commands.
    pub fn command_timeout() -> f64 {
        0.5
    }
    /// 1000 rad/s (~9500 rpm): the model's rigid kinematics stay valid, but
    /// the deflections grow past the linear theory's range.
    pub fn max_speed() -> f64 {
        1000.0
    }
    /// ROS 2's default history depth.
    pub fn qos_depth() -> i64 {
        10
    }
    /// Publish /clock, as simulators do.
    pub fn publish_clock() -> bool {
        true
    }
    /// No busy waiting: sleep to each deadline (see `busy_wait_us`).
    pub fn busy_wait_us() -> f64 {
        0.0
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNode {
    #[serde(default = "node_defaults::publish_rate")]
    publish_rate: f64,
    #[serde(default = "node_defaults::real_time_factor")]
    real_time_factor: f64,
    #[serde(default)]
    lockstep: bool,
    #[serde(default = "node_defaults::max_torque")]
    max_torque: f64,
    #[serde(default = "node_defaults::command_timeout")]
    command_timeout: f64,
    #[serde(default = "node_defaults::max_speed")]
    max_speed: f64,
    #[serde(default = "node_defaults::qos_depth")]
    qos_depth: i64,
    #[serde(default = "node_defaults::publish_clock")]
    publish_clock: bool,
    #[serde(default = "node_defaults::busy_wait_us")]
    busy_wait_us: f64,
}

impl Default for RawNode {
    fn default() -> Self {
        RawNode {
            publish_rate: node_defaults::publish_rate(),
            real_time_factor: node_defaults::real_time_factor(),
            lockstep: false,
            max_torque: node_defaults::max_torque(),
            command_timeout: node_defaults::command_timeout(),
            max_speed: node_defaults::max_speed(),
            qos_depth: node_defaults::qos_depth(),
            publish_clock: node_defaults::publish_clock(),
            busy_wait_us: node_defaults::busy_wait_us(),
        }
    }
}

/// How the ROS 2 node runs the simulator (the `node.*` parameters).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NodeConfig {
    /// Control ticks per second of simulated time, Hz.
    pub publish_rate: f64,
    /// Solver steps per tick (1 / (publish_rate · dt), a whole number).
    pub steps_per_tick: u64,
    /// Simulated seconds per wall second; 0 runs as fast as possible.
    pub real_time_factor: f64,
    /// Advance one tick per command received, then publish.
    pub lockstep: bool,
    /// Commands beyond ±max_torque are saturated, N·m.
    pub max_torque: f64,
    /// Simulated time without a command before the watchdog zeroes the command torque, s.
    pub command_timeout: f64,
    /// |φ̇| beyond this trips the simulation, rad/s.
    pub max_speed: f64,
    /// History depth of the reliable publishers.
    pub qos_depth: usize,
    /// Publish rosgraph_msgs/Clock on /clock.
    pub publish_clock: bool,
    /// Wake this long before each deadline and spin to it, µs: trades CPU
    /// for tick accuracy where the kernel's timer wake-up is late (VMs).
    pub busy_wait_us: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParams {
    crank: LinkConfig,
    rod: LinkConfig,
    slider: RawSlider,
    damping: RawDamping,
    torque: RawTorque,
    mesh: RawMesh,
    dt: f64,
    #[serde(default)]
    initial: RawInitial,
    #[serde(default)]
    node: RawNode,
}

/// The checked model configuration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Config {
    /// The crank O–A.
    pub crank: LinkConfig,
    /// The connecting rod A–B.
    pub rod: LinkConfig,
    /// Slider mass at B, kg.
    pub slider_mass: f64,
    /// Slider guide offset e (the slider moves on y = e), m.
    pub offset: f64,
    /// Rayleigh mass coefficient α, 1/s.
    pub damping_alpha: f64,
    /// Rayleigh stiffness coefficient β, s.
    pub damping_beta: f64,
    /// Torque source.
    pub torque_source: TorqueSource,
    /// M_t0 of eq. 13, N·m.
    pub mt0: f64,
    /// M_t1 of eq. 13, N·m.
    pub mt1: f64,
    /// Crank elements.
    pub n_crank: usize,
    /// Rod elements (even).
    pub n_rod: usize,
    /// Solver time step, s.
    pub dt: f64,
    /// Initial crank angle, rad.
    pub initial_angle: f64,
    /// Initial crank speed, rad/s.
    pub initial_speed: f64,
    /// The node's settings (ignored by the offline commands).
    pub node: NodeConfig,
}

fn invalid(key: &str, value: impl ToString, rule: &str) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        value: value.to_string(),
        rule: rule.to_string(),
    }
}

fn finite(key: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(key, v, "must be a finite number"))
    }
}

fn positive(key: &str, v: f64) -> Result<f64, ConfigError> {
    if finite(key, v)? > 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, v, "must be positive"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<f64, ConfigError> {
    if finite(key, v)? >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, v, "must be zero or positive"))
    }
}

fn check_link(name: &str, l: &LinkConfig) -> Result<(), ConfigError> {
    positive(&format!("{name}.length"), l.length)?;
    positive(&format!("{name}.area"), l.area)?;
    positive(&format!("{name}.second_moment"), l.second_moment)?;
    positive(&format!("{name}.youngs_modulus"), l.youngs_modulus)?;
    positive(&format!("{name}.density"), l.density)?;
    Ok(())
}

fn check_node(n: &RawNode, dt: f64) -> Result<NodeConfig, ConfigError> {
    positive("node.publish_rate", n.publish_rate)?;
    let steps = 1.0 / (n.publish_rate * dt);
    let whole = steps.round();
    if whole < 1.0 || (steps - whole).abs() > 1e-6 * whole {
        return Err(invalid(
            "node.publish_rate",
            n.publish_rate,
            &format!("the control period 1/publish_rate must be a whole number of solver steps dt = {dt} s"),
        ));
    }
    non_negative("node.real_time_factor", n.real_time_factor)?;
    positive("node.max_torque", n.max_torque)?;
    positive("node.command_timeout", n.command_timeout)?;
    positive("node.max_speed", n.max_speed)?;
    non_negative("node.busy_wait_us", n.busy_wait_us)?;
    if n.busy_wait_us * 1e-6 >= 1.0 / n.publish_rate {
        return Err(invalid(
            "node.busy_wait_us",
            n.busy_wait_us,
            "must be shorter than the control period",
        ));
    }
    if !(1..=10_000).contains(&n.qos_depth) {
        return Err(invalid(
            "node.qos_depth",
            n.qos_depth,
            "must be an integer from 1 to 10000",
        ));
    }
    Ok(NodeConfig {
        publish_rate: n.publish_rate,
        steps_per_tick: whole as u64,
        real_time_factor: n.real_time_factor,
        lockstep: n.lockstep,
        max_torque: n.max_torque,
        command_timeout: n.command_timeout,
        max_speed: n.max_speed,
        qos_depth: n.qos_depth as usize,
        publish_clock: n.publish_clock,
        busy_wait_us: n.busy_wait_us,
    })
}

impl TryFrom<RawParams> for Config {
    type Error = ConfigError;

    fn try_from(raw: RawParams) -> Result<Self, Self::Error> {
        check_link("crank", &raw.crank)?;
        check_link("rod", &raw.rod)?;
        non_negative("slider.mass", raw.slider.mass)?;
        let e = finite("slider.offset", raw.slider.offset)?;
        if raw.crank.length + e.abs() >= raw.rod.length {
            return Err(invalid(
                "rod.length",
                raw.rod.length,
                &format!(
                    "must exceed crank.length + |slider.offset| = {} so that the crank turns fully",
                    raw.crank.length + e.abs()
                ),
            ));
        }
        non_negative("damping.alpha", raw.damping.alpha)?;
        non_negative("damping.beta", raw.damping.beta)?;
        finite("torque.mt0", raw.torque.mt0)?;
        finite("torque.mt1", raw.torque.mt1)?;
        if raw.mesh.n_crank < 1 || raw.mesh.n_crank > 10_000 {
            return Err(invalid(
                "mesh.n_crank",
                raw.mesh.n_crank,
                "must be an integer from 1 to 10000",
            ));
        }
        if raw.mesh.n_rod < 2 || raw.mesh.n_rod % 2 != 0 || raw.mesh.n_rod > 10_000 {
            return Err(invalid(
                "mesh.n_rod",
                raw.mesh.n_rod,
                "must be an even integer from 2 to 10000 (a node must sit at the rod's midspan)",
            ));
        }
        positive("dt", raw.dt)?;
        if raw.dt > 1e-2 {
            return Err(invalid(
                "dt",
                raw.dt,
                "must be at most 0.01 s (the rigid motion's RK4 and the elastic response need small steps)",
            ));
        }
        finite("initial.angle", raw.initial.angle)?;
        finite("initial.speed", raw.initial.speed)?;
        let node = check_node(&raw.node, raw.dt)?;
        Ok(Config {
            crank: raw.crank,
            rod: raw.rod,
            slider_mass: raw.slider.mass,
            offset: e,
            damping_alpha: raw.damping.alpha,
            damping_beta: raw.damping.beta,
            torque_source: raw.torque.source,
            mt0: raw.torque.mt0,
            mt1: raw.torque.mt1,
            n_crank: raw.mesh.n_crank as usize,
            n_rod: raw.mesh.n_rod as usize,
            dt: raw.dt,
            initial_angle: raw.initial.angle,
            initial_speed: raw.initial.speed,
            node,
        })
    }
}

/// The paper's maximal-stiffness mechanism, embedded in the binary.
pub const PAPER_MAX_STIFFNESS_YAML: &str = include_str!("../config/paper-max-stiffness.yaml");
/// The node's embedded default: the paper's max-stiffness mechanism driven
/// by the law plus commands.
pub const DEFAULT_YAML: &str = include_str!("../config/default.yaml");
/// The paper's minimal-stiffness mechanism, embedded in the binary.
pub const PAPER_MIN_STIFFNESS_YAML: &str = include_str!("../config/paper-min-stiffness.yaml");

impl Config {
    /// Parses a parameter file for the node named `node` (without a leading slash).
    ///
    /// # Errors
    /// [`ConfigError`] naming the first key at fault.
    pub fn from_yaml(text: &str, node: &str) -> Result<Self, ConfigError> {
        let params = ros_parameters(text, node)?;
        Self::from_parameters(params)
    }

    /// The paper's max-stiffness case (config/paper-max-stiffness.yaml).
    pub fn paper_max_stiffness() -> Self {
        Self::from_yaml(PAPER_MAX_STIFFNESS_YAML, "flexcrank")
            .expect("the embedded preset is checked by the tests")
    }

    /// The node's embedded default (config/default.yaml).
    pub fn embedded_default() -> Self {
        Self::from_yaml(DEFAULT_YAML, "flexcrank")
            .expect("the embedded default is checked by the tests")
    }

    /// The paper's min-stiffness case (config/paper-min-stiffness.yaml).
    pub fn paper_min_stiffness() -> Self {
        Self::from_yaml(PAPER_MIN_STIFFNESS_YAML, "flexcrank")
            .expect("the embedded preset is checked by the tests")
    }

    /// Checks a `ros__parameters` mapping.
    ///
    /// # Errors
    /// [`ConfigError`] naming the first key at fault.
    pub fn from_parameters(params: Mapping) -> Result<Self, ConfigError> {
        let raw: RawParams =
            serde_path_to_error::deserialize(Value::Mapping(params)).map_err(|e| {
                let key = e.path().to_string();
                ConfigError::Schema {
                    key: if key == "." { "<top>".into() } else { key },
                    message: e.into_inner().to_string(),
                }
            })?;
        Config::try_from(raw)
    }
}

/// The merged `ros__parameters` for `node` from a ROS 2 parameter file:
/// the `/**` section first, then `node` or `/node`.
///
/// # Errors
/// Invalid YAML, or no section for the node.
pub fn ros_parameters(text: &str, node: &str) -> Result<Mapping, ConfigError> {
    ros_parameters_for(text, &format!("/{}", node.trim_start_matches('/')))
}

/// As [`ros_parameters`] for a fully qualified node name `/ns/name`: the
/// sections `/**`, then `name`, then `/ns/name` (or `ns/name`) apply.
///
/// # Errors
/// Invalid YAML, or no section for the node.
pub fn ros_parameters_for(text: &str, fqn: &str) -> Result<Mapping, ConfigError> {
    let base = fqn.rsplit('/').next().unwrap_or(fqn).to_string();
    let rel = fqn.trim_start_matches('/').to_string();
    let node = base.as_str();
    let doc: Value = serde_yaml_ng::from_str(text).map_err(|e| ConfigError::Yaml(e.to_string()))?;
    let Value::Mapping(top) = doc else {
        return Err(ConfigError::NoSection { node: node.into() });
    };
    let mut merged = Mapping::new();
    let mut found = false;
    let mut names = vec!["/**".to_string(), node.to_string(), format!("/{node}")];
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
            .ok_or_else(|| ConfigError::Schema {
                key: name.clone(),
                message: "expected a map with a `ros__parameters` map inside".into(),
            })?;
        merge_into(&mut merged, params);
        found = true;
    }
    if found {
        Ok(merged)
    } else {
        Err(ConfigError::NoSection { node: node.into() })
    }
}

/// Deep merge: maps merge key by key, anything else replaces.
fn merge_into(target: &mut Mapping, src: &Mapping) {
    for (k, v) in src {
        match (target.get_mut(k), v) {
            (Some(Value::Mapping(t)), Value::Mapping(s)) => merge_into(t, s),
            _ => {
                target.insert(k.clone(), v.clone());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_parse_and_hold_table_1() {
        let max = Config::paper_max_stiffness();
        let min = Config::paper_min_stiffness();
        assert_eq!(max.crank, min.crank);
        assert_eq!(max.crank.area, 1.107e-3);
        assert_eq!(max.crank.second_moment, 1.775e-7);
        assert_eq!(max.rod.area, 1.225e-4);
        assert_eq!(max.rod.second_moment, 2.726e-9);
        assert_eq!(min.rod.area, 1.169e-4);
        assert_eq!(min.rod.second_moment, 2.584e-9);
        assert_eq!(max.damping_beta, 9.03e-7);
        assert_eq!((max.mt0, max.mt1), (0.1, 0.1));
        assert_eq!(max.slider_mass, 0.2);
        assert_eq!((max.n_crank, max.n_rod), (1, 2));
    }

    fn with(edit: &str, value: &str) -> Result<Config, ConfigError> {
        let mut params = ros_parameters(PAPER_MAX_STIFFNESS_YAML, "flexcrank").unwrap();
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
        Config::from_parameters(params)
    }

    #[test]
    fn impossible_values_name_their_key() {
        let cases = [
            ("crank.length", "-0.1", "crank.length"),
            ("rod.area", "0", "rod.area"),
            ("rod.youngs_modulus", ".nan", "rod.youngs_modulus"),
            ("rod.length", "0.1", "rod.length"),
            ("slider.offset", "0.35", "rod.length"),
            ("mesh.n_rod", "3", "mesh.n_rod"),
            ("mesh.n_crank", "0", "mesh.n_crank"),
            ("dt", "0", "dt"),
            ("dt", "-1e-5", "dt"),
            ("damping.beta", "-1", "damping.beta"),
            ("slider.mass", "-0.2", "slider.mass"),
            ("node", "{publish_rate: 3000.0}", "node.publish_rate"),
            ("node", "{real_time_factor: -1.0}", "node.real_time_factor"),
            ("node", "{qos_depth: 0}", "node.qos_depth"),
        ];
        for (key, value, named) in cases {
            let err = with(key, value).unwrap_err();
            match &err {
                ConfigError::Invalid { key, .. } => assert_eq!(key, named, "{err}"),
                other => panic!("{key}={value}: expected Invalid, got {other}"),
            }
        }
    }

    #[test]
    fn unknown_missing_and_mistyped_keys_are_named() {
        let err = with("crank.lenght", "0.1").unwrap_err().to_string();
        assert!(err.contains("crank") && err.contains("lenght"), "{err}");
        let err = with("rod.density", "<remove>").unwrap_err().to_string();
        assert!(err.contains("rod") && err.contains("density"), "{err}");
        let err = with("mesh.n_rod", "\"two\"").unwrap_err().to_string();
        assert!(err.contains("mesh.n_rod"), "{err}");
        let err = with("torque.source", "wind").unwrap_err().to_string();
        assert!(
            err.contains("torque.source") && err.contains("wind"),
            "{err}"
        );
        let err = with("dt", "<remove>").unwrap_err().to_string();
        assert!(err.contains("dt"), "{err}");
    }

    #[test]
    fn node_section_defaults_and_steps_per_tick() {
        let c = Config::embedded_default();
        assert_eq!(c.node.steps_per_tick, 100);
        assert_eq!(c.torque_source, TorqueSource::LawPlusCommand);
        let c = with("node", "{publish_rate: 500.0, lockstep: true}").unwrap();
        assert_eq!(c.node.steps_per_tick, 200);
        assert!(c.node.lockstep);
        let hil = Config::from_yaml(include_str!("../config/hil.yaml"), "flexcrank").unwrap();
        assert_eq!(hil.torque_source, TorqueSource::Command);
    }

    #[test]
    fn defaults_are_the_documented_ones() {
        let c = with("initial", "<remove>").unwrap();
        assert_eq!((c.initial_angle, c.initial_speed), (0.0, 0.0));
        let c = with("slider.offset", "<remove>").unwrap();
        assert_eq!(c.offset, 0.0);
    }

    #[test]
    fn wildcard_section_is_overridden_by_the_node_section() {
        let text = format!(
            "{}\n/**:\n  ros__parameters:\n    dt: 2.0e-5\n    mesh: {{n_crank: 3, n_rod: 4}}\n",
            PAPER_MAX_STIFFNESS_YAML
        );
        let c = Config::from_yaml(&text, "flexcrank").unwrap();
        // node section (dt 1e-5, mesh 1/2) wins over the wildcard
        assert_eq!(c.dt, 1e-5);
        assert_eq!(c.n_rod, 2);
        let only_wild = PAPER_MAX_STIFFNESS_YAML.replacen("flexcrank:", "/**:", 1);
        assert!(Config::from_yaml(&only_wild, "flexcrank").is_ok());
        let err = Config::from_yaml(PAPER_MAX_STIFFNESS_YAML, "other").unwrap_err();
        assert!(matches!(err, ConfigError::NoSection { .. }));
        assert!(matches!(
            Config::from_yaml("a: [1, 2", "flexcrank").unwrap_err(),
            ConfigError::Yaml(_)
        ));
    }
}
