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

/// The `type_id` of a primitive in type_description_interfaces/FieldType.
fn primitive_id(base: &str) -> Option<u8> {
    Some(match base {
        "int8" => 2,
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

/// `pkg/msg/Type` of a nested field type written `pkg/Type` or `Type`
/// (then in the package of the message that uses it).
fn qualified(base: &str, context: &str) -> String {
    match base.split_once('/') {
        Some((pkg, name)) => format!("{pkg}/msg/{name}"),
        None => {
            let pkg = context.split('/').next().unwrap_or_default();
            format!("{pkg}/msg/{base}")
        }
    }
}

/// The fields of a `.msg` text (constants and comments left out) as
/// (name, type_id, nested type), or `None` for a form not supported here
/// (fixed arrays, bounded sequences and strings).
fn fields(text: &str, context: &str) -> Option<Vec<(String, u8, String)>> {
    let mut out = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or_default().trim();
        let mut parts = line.split_whitespace();
        let (Some(ty), Some(name)) = (parts.next(), parts.next()) else {
            continue;
        };
        if name.contains('=') || parts.next().is_some_and(|p| p.starts_with('=')) {
            continue; // a constant
        }
        let (base, sequence) = match ty.strip_suffix("[]") {
            Some(b) => (b, true),
            None if ty.contains('[') || ty.contains("<=") => return None,
            None => (ty, false),
        };
        let (id, nested) = match primitive_id(base) {
            Some(id) => (id, String::new()),
            None => (1, qualified(base, context)),
        };
        out.push((
            name.to_string(),
            id + if sequence { 144 } else { 0 },
            nested,
        ));
    }
    Some(out)
}

/// A string as a JSON literal (the names here are plain ASCII).
fn json_str(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}

/// One IndividualTypeDescription as rosidl's JSON writes it for hashing.
fn description_json(ty: &str, fields: &[(String, u8, String)]) -> String {
    let f: Vec<String> = fields
        .iter()
        .map(|(name, id, nested)| {
            format!(
                "{{\"name\": {}, \"type\": {{\"type_id\": {id}, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": {}}}}}",
                json_str(name),
                json_str(nested)
            )
        })
        .collect();
    format!(
        "{{\"type_name\": {}, \"fields\": [{}]}}",
        json_str(ty),
        f.join(", ")
    )
}

/// The ROS 2 (Iron and later) type hash of `ty`, `RIHS01_<sha256 hex>`:
/// the SHA-256 of its type description (own fields, then every referenced
/// type sorted by name; default values left out) in the JSON form rosidl
/// hashes (REP 2011). rosbag2 stores it as `topic_type_hash`.
pub fn type_hash(ty: &str) -> Option<String> {
    use sha2::{Digest, Sha256};
    let (text, _) = own(ty)?;
    let own_fields = fields(text, ty)?;
    let mut referenced: Vec<String> = Vec::new();
    let mut queue: Vec<String> = own_fields
        .iter()
        .filter(|f| !f.2.is_empty())
        .map(|f| f.2.clone())
        .collect();
    while let Some(dep) = queue.pop() {
        if referenced.contains(&dep) {
            continue;
        }
        let (dtext, _) = own(&dep)?;
        let dfields = fields(dtext, &dep)?;
        queue.extend(
            dfields
                .iter()
                .filter(|f| !f.2.is_empty())
                .map(|f| f.2.clone()),
        );
        referenced.push(dep);
    }
    referenced.sort();
    let refs: Option<Vec<String>> = referenced
        .iter()
        .map(|r| Some(description_json(r, &fields(own(r)?.0, r)?)))
        .collect();
    let json = format!(
        "{{\"type_description\": {}, \"referenced_type_descriptions\": [{}]}}",
        description_json(ty, &own_fields),
        refs?.join(", ")
    );
    let digest = Sha256::digest(json.as_bytes());
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    Some(format!("RIHS01_{hex}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the hashes rosidl printed into the Jazzy packages'
    /// share/<pkg>/msg/<Type>.json (std_msgs 5.3, sensor_msgs 5.3).
    #[test]
    fn type_hashes_equal_rosidl_for_standard_types() {
        assert_eq!(
            type_hash("std_msgs/msg/Float64").unwrap(),
            "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a"
        );
        assert!(type_hash("nope/msg/X").is_none());
    }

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
