//! ROS 2 command-line arguments (`--ros-args ...`), names and remapping,
//! done the way rcl does them, since ros2-client reads neither.
//!
//! Supported: `-r`/`--remap` `from:=to` (topic and service names,
//! `__ns:=`, `__node:=`), `-p`/`--param` `name:=value` (value in YAML
//! syntax), `--params-file FILE`, `--log-level LEVEL`; `--ros-args` may
//! repeat and `--` ends a ROS section.

/// A problem with the ROS arguments, naming the argument at fault.
#[derive(Debug, thiserror::Error)]
pub enum ArgsError {
    /// A plain argument where only ROS arguments may stand.
    #[error("--ros-args: unexpected argument `{0}` outside --ros-args")]
    Outside(String),
    /// A flag without its value.
    #[error("--ros-args: `{0}` needs a value")]
    NeedsValue(String),
    /// Not `name:=value`.
    #[error("--ros-args: `{0}` is not of the form name:=value")]
    NotAssignment(String),
    /// A `-p` value that is not YAML.
    #[error("--ros-args: -p {name}: value `{text}` is not YAML")]
    NotYaml {
        /// The parameter.
        name: String,
        /// Its text.
        text: String,
        /// The parser's complaint.
        #[source]
        source: serde_yaml_ng::Error,
    },
    /// An argument rcl does not know.
    #[error("--ros-args: unknown ROS argument `{0}`")]
    Unknown(String),
    /// A node name or namespace that ROS would refuse.
    #[error("--ros-args: `{given}` is not a valid {what} (`{token}` is not a ROS name token)")]
    BadName {
        /// "node name" or "namespace".
        what: &'static str,
        /// The value given.
        given: String,
        /// The part at fault.
        token: String,
    },
}

/// The parsed ROS arguments.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RosArgs {
    /// `-r __ns:=...`.
    pub namespace: Option<String>,
    /// `-r __node:=...`.
    pub node_name: Option<String>,
    /// Name remappings, in order.
    pub remaps: Vec<(String, String)>,
    /// `-p name:=value`, in order (later ones win).
    pub params: Vec<(String, serde_yaml_ng::Value)>,
    /// `--params-file`, in order.
    pub params_files: Vec<String>,
    /// `--log-level`.
    pub log_level: Option<String>,
    /// `--enclave`: the SROS2 enclave (ros::security).
    pub enclave: Option<String>,
}

/// Parses the arguments that follow `--ros-args` (the first `--ros-args`
/// itself may be included or not).
///
/// # Errors
/// [`ArgsError`] naming the argument at fault.
pub fn parse_ros_args(args: &[String]) -> Result<RosArgs, ArgsError> {
    let mut out = RosArgs::default();
    let mut it = args.iter();
    let mut in_ros = true;
    while let Some(a) = it.next() {
        if a == "--ros-args" {
            in_ros = true;
            continue;
        }
        if a == "--" {
            in_ros = false;
            continue;
        }
        if !in_ros {
            return Err(ArgsError::Outside(a.clone()));
        }
        let mut value = |flag: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| ArgsError::NeedsValue(flag.to_string()))
        };
        match a.as_str() {
            "-r" | "--remap" => {
                let v = value(a)?;
                let (from, to) = split_assign(&v)?;
                match from {
                    "__ns" => out.namespace = Some(check_namespace(to)?),
                    "__node" | "__name" => {
                        out.node_name = Some(check_base_name(to, to, "node name")?)
                    }
                    _ => out.remaps.push((from.to_string(), to.to_string())),
                }
            }
            "-p" | "--param" => {
                let v = value(a)?;
                let (name, text) = split_assign(&v)?;
                let yaml: serde_yaml_ng::Value =
                    serde_yaml_ng::from_str(text).map_err(|source| ArgsError::NotYaml {
                        name: name.to_string(),
                        text: text.to_string(),
                        source,
                    })?;
                out.params.push((name.to_string(), yaml));
            }
            "--params-file" => out.params_files.push(value(a)?),
            "--log-level" => out.log_level = Some(value(a)?),
            "-e" | "--enclave" => out.enclave = Some(value(a)?),
            other => return Err(ArgsError::Unknown(other.to_string())),
        }
    }
    Ok(out)
}

fn split_assign(s: &str) -> Result<(&str, &str), ArgsError> {
    s.split_once(":=")
        .filter(|(a, _)| !a.is_empty())
        .ok_or_else(|| ArgsError::NotAssignment(s.to_string()))
}

/// `token` as a ROS name token (of the value `given`, for the message).
fn check_base_name(token: &str, given: &str, what: &'static str) -> Result<String, ArgsError> {
    let ok = !token.is_empty()
        && token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !token.starts_with(|c: char| c.is_ascii_digit())
        && !token.contains("__");
    if ok {
        Ok(token.to_string())
    } else {
        Err(ArgsError::BadName {
            what,
            given: given.to_string(),
            token: token.to_string(),
        })
    }
}

fn check_namespace(given: &str) -> Result<String, ArgsError> {
    let s = if given.starts_with('/') {
        given.to_string()
    } else {
        format!("/{given}")
    };
    if s == "/" {
        return Ok(s);
    }
    let s = s.trim_end_matches('/').to_string();
    for tok in s[1..].split('/') {
        check_base_name(tok, given, "namespace")?;
    }
    Ok(s)
}

/// The node's names after `__ns` / `__node`, resolving and remapping
/// topic and service names as rcl does.
#[derive(Debug, Clone, PartialEq)]
pub struct Names {
    /// Namespace, `/` or `/a/b`.
    pub namespace: String,
    /// Node base name.
    pub node: String,
    remaps: Vec<(String, String)>,
}

impl Names {
    /// The names for node `node` (default) with the arguments' overrides.
    pub fn new(default_node: &str, args: &RosArgs) -> Self {
        Names {
            namespace: args.namespace.clone().unwrap_or_else(|| "/".into()),
            node: args
                .node_name
                .clone()
                .unwrap_or_else(|| default_node.into()),
            remaps: args.remaps.clone(),
        }
    }

    /// Fully qualified node name, `/ns/node`.
    pub fn fqn(&self) -> String {
        join(&self.namespace, &self.node)
    }

    /// Expands `name` (absolute `/x`, private `~/x`, or relative `x`) to a
    /// fully qualified name, before remapping.
    pub fn expand(&self, name: &str) -> String {
        if let Some(rest) = name.strip_prefix("~/") {
            join(&self.fqn(), rest)
        } else if name == "~" {
            self.fqn()
        } else if name.starts_with('/') {
            name.to_string()
        } else {
            join(&self.namespace, name)
        }
    }

    /// The fully qualified name `name` resolves to, remapping applied: a
    /// rule matches when its `from` expands to the same name; its `to` is
    /// expanded the same way. The first matching rule wins, as in rcl.
    pub fn resolve(&self, name: &str) -> String {
        let full = self.expand(name);
        for (from, to) in &self.remaps {
            if self.expand(from) == full {
                return self.expand(to);
            }
        }
        full
    }
}

fn join(ns: &str, name: &str) -> String {
    if ns == "/" {
        format!("/{name}")
    } else {
        format!("{ns}/{name}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn remaps_params_and_files() {
        let a = parse_ros_args(&args(
            "--ros-args -r __ns:=/lab -r __node:=crank1 -r torque_command:=/ctl/tau -p node.publish_rate:=500.0 -p mesh.n_rod:=4 --params-file x.yaml",
        ))
        .unwrap();
        assert_eq!(a.namespace.as_deref(), Some("/lab"));
        assert_eq!(a.node_name.as_deref(), Some("crank1"));
        assert_eq!(a.params.len(), 2);
        assert_eq!(a.params[1].1, serde_yaml_ng::Value::from(4));
        assert_eq!(a.params_files, ["x.yaml"]);
        let n = Names::new("flexcrank", &a);
        assert_eq!(n.fqn(), "/lab/crank1");
        assert_eq!(n.resolve("torque_command"), "/ctl/tau");
        assert_eq!(n.resolve("joint_states"), "/lab/joint_states");
        assert_eq!(n.resolve("/clock"), "/clock");
        assert_eq!(n.resolve("~/reset"), "/lab/crank1/reset");
    }

    #[test]
    fn remap_by_absolute_name_and_of_services() {
        let a = parse_ros_args(&args("-r /joint_states:=states -r ~/reset:=/sim/reset")).unwrap();
        let n = Names::new("flexcrank", &a);
        assert_eq!(n.resolve("joint_states"), "/states");
        assert_eq!(n.resolve("~/reset"), "/sim/reset");
    }

    #[test]
    fn bad_arguments_are_named() {
        for bad in [
            "-r nothing",
            "-p x",
            "--bogus",
            "-r __node:=9x",
            "-r __ns:=/a//b",
            "-p",
        ] {
            let e = parse_ros_args(&args(bad)).unwrap_err();
            assert!(e.to_string().starts_with("--ros-args"), "{bad}: {e}");
        }
        // The message names what was given, not just the empty token.
        let e = parse_ros_args(&args("-r __ns:=bad//ns")).unwrap_err();
        assert!(e.to_string().contains("`bad//ns`"), "{e}");
    }
}
