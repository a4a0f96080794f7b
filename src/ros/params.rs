//! Where the node's configuration comes from, in ROS 2's order: the base
//! config (`--config FILE` or the embedded default), then each
//! `--params-file`, then each `-p name:=value`; and the flat list of
//! parameters the node declares, so `ros2 param list/get` show them.

use ros2_client::ParameterValue;
use serde_yaml_ng::{Mapping, Value};

use crate::config::{ros_parameters_for, Config, ConfigError};

/// Builds the checked config for the node `fqn` (`/ns/name`).
///
/// `files` are (path, text) pairs of parameter files, read by the caller.
///
/// # Errors
/// [`ConfigError`] naming the key at fault (and, in its message, the file).
pub fn merged_config(
    base: &str,
    files: &[(String, String)],
    overrides: &[(String, Value)],
    fqn: &str,
) -> Result<Config, ConfigError> {
    // The base file is the node's own config: its `flexcrank:` section
    // applies whatever the node is renamed to.
    let mut params = match ros_parameters_for(base, fqn) {
        Err(ConfigError::NoSection { .. }) => ros_parameters_for(base, "/flexcrank")?,
        other => other?,
    };
    for (path, text) in files {
        match ros_parameters_for(text, fqn) {
            Ok(p) => merge(&mut params, &p),
            // A params file may hold other nodes only: nothing to apply.
            Err(ConfigError::NoSection { .. }) => {}
            Err(e) => {
                return Err(ConfigError::Schema {
                    key: path.clone(),
                    message: e.to_string(),
                })
            }
        }
    }
    for (name, value) in overrides {
        set_dotted(&mut params, name, value.clone());
    }
    Config::from_parameters(params)
}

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
fn set_dotted(map: &mut Mapping, name: &str, value: Value) {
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

/// The config as ROS parameters: dotted names (`crank.length`), typed
/// values, sorted by name.
pub fn declared_parameters(config: &Config) -> Vec<(String, ParameterValue)> {
    let mut out = Vec::new();
    let value = serde_yaml_ng::to_value(ParamView::from(config)).unwrap_or(Value::Null);
    flatten("", &value, &mut out);
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// The config as a ROS 2 parameter file for node `flexcrank` (what a bag
/// stores, and what `replay` reads back).
pub fn config_yaml(config: &Config) -> String {
    let mut params = Mapping::new();
    params.insert(
        Value::String("ros__parameters".into()),
        serde_yaml_ng::to_value(ParamView::from(config)).unwrap_or(Value::Null),
    );
    let mut top = Mapping::new();
    top.insert(Value::String("flexcrank".into()), Value::Mapping(params));
    serde_yaml_ng::to_string(&top).unwrap_or_default()
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, ParameterValue)>) {
    match v {
        Value::Mapping(m) => {
            for (k, v) in m {
                let k = k.as_str().unwrap_or_default();
                let name = if prefix.is_empty() {
                    k.to_string()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&name, v, out);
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
        _ => {}
    }
}

/// The parameter-file layout of a config, for declaring and for display.
#[derive(serde::Serialize)]
struct ParamView {
    crank: crate::config::LinkConfig,
    rod: crate::config::LinkConfig,
    slider: SliderView,
    damping: DampingView,
    torque: TorqueView,
    mesh: MeshView,
    dt: f64,
    initial: InitialView,
    node: NodeView,
}

#[derive(serde::Serialize)]
struct SliderView {
    mass: f64,
    offset: f64,
}
#[derive(serde::Serialize)]
struct DampingView {
    alpha: f64,
    beta: f64,
}
#[derive(serde::Serialize)]
struct TorqueView {
    source: &'static str,
    mt0: f64,
    mt1: f64,
}
#[derive(serde::Serialize)]
struct MeshView {
    n_crank: i64,
    n_rod: i64,
}
#[derive(serde::Serialize)]
struct InitialView {
    angle: f64,
    speed: f64,
}
#[derive(serde::Serialize)]
struct NodeView {
    publish_rate: f64,
    real_time_factor: f64,
    lockstep: bool,
    max_torque: f64,
    command_timeout: f64,
    max_speed: f64,
    qos_depth: i64,
    publish_clock: bool,
    busy_wait_us: f64,
}

impl From<&Config> for ParamView {
    fn from(c: &Config) -> Self {
        ParamView {
            crank: c.crank,
            rod: c.rod,
            slider: SliderView {
                mass: c.slider_mass,
                offset: c.offset,
            },
            damping: DampingView {
                alpha: c.damping_alpha,
                beta: c.damping_beta,
            },
            torque: TorqueView {
                source: c.torque_source.as_str(),
                mt0: c.mt0,
                mt1: c.mt1,
            },
            mesh: MeshView {
                n_crank: c.n_crank as i64,
                n_rod: c.n_rod as i64,
            },
            dt: c.dt,
            initial: InitialView {
                angle: c.initial_angle,
                speed: c.initial_speed,
            },
            node: NodeView {
                publish_rate: c.node.publish_rate,
                real_time_factor: c.node.real_time_factor,
                lockstep: c.node.lockstep,
                max_torque: c.node.max_torque,
                command_timeout: c.node.command_timeout,
                max_speed: c.node.max_speed,
                qos_depth: c.node.qos_depth as i64,
                publish_clock: c.node.publish_clock,
                busy_wait_us: c.node.busy_wait_us,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::DEFAULT_YAML;

    #[test]
    fn files_then_overrides_in_order() {
        let file = "/lab/crank1:\n  ros__parameters:\n    dt: 2.0e-5\n    mesh: {n_rod: 4}\nother:\n  ros__parameters: {dt: 1.0}\n".to_string();
        let overrides = vec![
            ("mesh.n_rod".to_string(), Value::from(6)),
            ("node.lockstep".to_string(), Value::from(true)),
        ];
        let c = merged_config(
            DEFAULT_YAML,
            &[("f.yaml".into(), file)],
            &overrides,
            "/lab/crank1",
        )
        .unwrap();
        assert_eq!(c.dt, 2e-5);
        assert_eq!(c.n_rod, 6);
        assert_eq!(c.n_crank, 1, "untouched keys keep the base value");
        assert!(c.node.lockstep);
        assert_eq!(c.node.steps_per_tick, 50);
        let bad = vec![("crank.lenght".to_string(), Value::from(0.1))];
        let e = merged_config(DEFAULT_YAML, &[], &bad, "/flexcrank").unwrap_err();
        assert!(e.to_string().contains("lenght"), "{e}");
        // A renamed node still takes the base file's flexcrank section.
        assert!(merged_config(DEFAULT_YAML, &[], &[], "/lab/other").is_ok());
    }

    /// The stored YAML parses back to the same config, bit for bit.
    #[test]
    fn config_yaml_round_trips() {
        let c = Config {
            offset: 0.0123,
            damping_alpha: 3.5,
            mt1: -0.0371,
            ..Config::embedded_default()
        };
        let back = Config::from_yaml(&config_yaml(&c), "flexcrank").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn every_config_value_is_declared_with_its_type() {
        let p = declared_parameters(&Config::embedded_default());
        let get = |n: &str| p.iter().find(|(k, _)| k == n).map(|(_, v)| v.clone());
        assert_eq!(get("crank.length"), Some(ParameterValue::Double(0.1)));
        assert_eq!(get("mesh.n_rod"), Some(ParameterValue::Integer(2)));
        assert_eq!(
            get("torque.source"),
            Some(ParameterValue::String("law_plus_command".into()))
        );
        assert_eq!(get("node.lockstep"), Some(ParameterValue::Boolean(false)));
        assert_eq!(get("dt"), Some(ParameterValue::Double(1e-5)));
        assert_eq!(p.len(), 31);
    }
}
