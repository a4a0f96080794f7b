//! Message definitions in the `ros2msg` encoding rosbag2 stores in MCAP
//! schemas: the type's own `.msg` text, then each dependency after a line of
//! 80 `=` and `MSG: pkg/Type`.

/// builtin_interfaces/Time.
const TIME: &str = "int32 sec\nuint32 nanosec\n";
/// std_msgs/Header.
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
/// std_msgs/Float64.
const FLOAT64: &str = "float64 data\n";
/// sensor_msgs/JointState.
const JOINT_STATE: &str =
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n";
/// rosgraph_msgs/Clock.
const CLOCK: &str = "builtin_interfaces/Time clock\n";
/// diagnostic_msgs/DiagnosticArray.
const DIAGNOSTIC_ARRAY: &str = "std_msgs/Header header\nDiagnosticStatus[] status\n";
/// diagnostic_msgs/DiagnosticStatus.
const DIAGNOSTIC_STATUS: &str = "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n";
/// diagnostic_msgs/KeyValue.
const KEY_VALUE: &str = "string key\nstring value\n";
/// flexcrank_msgs/MechanismState, as in msg/.
const MECHANISM_STATE: &str = include_str!("../../msg/msg/MechanismState.msg");
/// flexcrank_msgs/NodeDeflection, as in msg/.
const NODE_DEFLECTION: &str = include_str!("../../msg/msg/NodeDeflection.msg");

fn own(name: &str) -> Option<(&'static str, &'static [&'static str])> {
    Some(match name {
        "builtin_interfaces/msg/Time" => (TIME, &[]),
        "std_msgs/msg/Header" => (HEADER, &["builtin_interfaces/msg/Time"]),
        "std_msgs/msg/Float64" => (FLOAT64, &[]),
        "sensor_msgs/msg/JointState" => (JOINT_STATE, &["std_msgs/msg/Header"]),
        "rosgraph_msgs/msg/Clock" => (CLOCK, &["builtin_interfaces/msg/Time"]),
        "diagnostic_msgs/msg/DiagnosticArray" => (
            DIAGNOSTIC_ARRAY,
            &[
                "std_msgs/msg/Header",
                "diagnostic_msgs/msg/DiagnosticStatus",
            ],
        ),
        "diagnostic_msgs/msg/DiagnosticStatus" => {
            (DIAGNOSTIC_STATUS, &["diagnostic_msgs/msg/KeyValue"])
        }
        "diagnostic_msgs/msg/KeyValue" => (KEY_VALUE, &[]),
        "flexcrank_msgs/msg/MechanismState" => (
            MECHANISM_STATE,
            &["std_msgs/msg/Header", "flexcrank_msgs/msg/NodeDeflection"],
        ),
        "flexcrank_msgs/msg/NodeDeflection" => (NODE_DEFLECTION, &[]),
        _ => return None,
    })
}

/// The full `ros2msg` definition of `ty` (`pkg/msg/Type`), or `None` for a
/// type the node does not use.
pub fn definition(ty: &str) -> Option<String> {
    let (text, _) = own(ty)?;
    let mut out = text.trim_end().to_string();
    out.push('\n');
    let mut seen: Vec<&str> = vec![ty];
    let mut queue: Vec<&str> = own(ty)?.1.to_vec();
    while let Some(dep) = queue.first().copied() {
        queue.remove(0);
        if seen.contains(&dep) {
            continue;
        }
        seen.push(dep);
        let (dtext, ddeps) = own(dep)?;
        out.push_str(&"=".repeat(80));
        out.push('\n');
        out.push_str(&format!("MSG: {}\n", dep.replace("/msg/", "/")));
        out.push_str(dtext.trim_end());
        out.push('\n');
        queue.extend_from_slice(ddeps);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dependency_blocks_are_complete_and_once() {
        let d = definition("diagnostic_msgs/msg/DiagnosticArray").unwrap();
        for dep in [
            "MSG: std_msgs/Header",
            "MSG: builtin_interfaces/Time",
            "MSG: diagnostic_msgs/DiagnosticStatus",
            "MSG: diagnostic_msgs/KeyValue",
        ] {
            assert_eq!(d.matches(dep).count(), 1, "{dep} in\n{d}");
        }
        assert!(d.contains(&format!("\n{}\nMSG: ", "=".repeat(80))));
        let m = definition("flexcrank_msgs/msg/MechanismState").unwrap();
        assert!(m.contains("MSG: flexcrank_msgs/NodeDeflection"));
        assert!(definition("nope/msg/X").is_none());
    }
}
