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
/// flexcrank_msgs/StrainGauge, as in msg/.
const STRAIN_GAUGE: &str = include_str!("../../msg/msg/StrainGauge.msg");
/// flexcrank_msgs/RigFault, as in msg/.
const RIG_FAULT: &str = include_str!("../../msg/msg/RigFault.msg");

/// builtin_interfaces/Duration.
const DURATION: &str = "int32 sec\nuint32 nanosec\n";
/// std_msgs/String.
const STRING: &str = "string data\n";
/// std_msgs/ColorRGBA.
const COLOR_RGBA: &str = "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n";
/// geometry_msgs/Vector3 and geometry_msgs/Point (the same fields).
const XYZ: &str = "float64 x\nfloat64 y\nfloat64 z\n";
/// geometry_msgs/Quaternion, with its default values.
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
/// geometry_msgs/Pose.
const POSE: &str = "Point position\nQuaternion orientation\n";
/// geometry_msgs/Transform.
const TRANSFORM: &str = "Vector3 translation\nQuaternion rotation\n";
/// geometry_msgs/TransformStamped.
const TRANSFORM_STAMPED: &str =
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n";
/// tf2_msgs/TFMessage.
const TF_MESSAGE: &str = "geometry_msgs/TransformStamped[] transforms\n";
/// sensor_msgs/CompressedImage.
const COMPRESSED_IMAGE: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
/// visualization_msgs/UVCoordinate.
const UV_COORDINATE: &str = "float32 u\nfloat32 v\n";
/// visualization_msgs/MeshFile.
const MESH_FILE: &str = "string filename\nuint8[] data\n";
/// visualization_msgs/Marker (Jazzy), its constants, then its fields.
const MARKER: &str = "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\n\
int32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n\
int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\n\
int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n\
std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n\
geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n\
std_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\n\
UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\n\
bool mesh_use_embedded_materials\n";
/// visualization_msgs/MarkerArray.
const MARKER_ARRAY: &str = "Marker[] markers\n";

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
        "flexcrank_msgs/msg/StrainGauge" => (STRAIN_GAUGE, &["std_msgs/msg/Header"]),
        "flexcrank_msgs/msg/RigFault" => (RIG_FAULT, &["builtin_interfaces/msg/Time"]),
        "builtin_interfaces/msg/Duration" => (DURATION, &[]),
        "std_msgs/msg/String" => (STRING, &[]),
        "std_msgs/msg/ColorRGBA" => (COLOR_RGBA, &[]),
        "geometry_msgs/msg/Vector3" | "geometry_msgs/msg/Point" => (XYZ, &[]),
        "geometry_msgs/msg/Quaternion" => (QUATERNION, &[]),
        "geometry_msgs/msg/Pose" => (
            POSE,
            &["geometry_msgs/msg/Point", "geometry_msgs/msg/Quaternion"],
        ),
        "geometry_msgs/msg/Transform" => (
            TRANSFORM,
            &["geometry_msgs/msg/Vector3", "geometry_msgs/msg/Quaternion"],
        ),
        "geometry_msgs/msg/TransformStamped" => (
            TRANSFORM_STAMPED,
            &["std_msgs/msg/Header", "geometry_msgs/msg/Transform"],
        ),
        "tf2_msgs/msg/TFMessage" => (TF_MESSAGE, &["geometry_msgs/msg/TransformStamped"]),
        "sensor_msgs/msg/CompressedImage" => (COMPRESSED_IMAGE, &["std_msgs/msg/Header"]),
        "visualization_msgs/msg/UVCoordinate" => (UV_COORDINATE, &[]),
        "visualization_msgs/msg/MeshFile" => (MESH_FILE, &[]),
        "visualization_msgs/msg/Marker" => (
            MARKER,
            &[
                "std_msgs/msg/Header",
                "geometry_msgs/msg/Pose",
                "geometry_msgs/msg/Vector3",
                "std_msgs/msg/ColorRGBA",
                "builtin_interfaces/msg/Duration",
                "geometry_msgs/msg/Point",
                "sensor_msgs/msg/CompressedImage",
                "visualization_msgs/msg/UVCoordinate",
                "visualization_msgs/msg/MeshFile",
            ],
        ),
        "visualization_msgs/msg/MarkerArray" => (MARKER_ARRAY, &["visualization_msgs/msg/Marker"]),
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
