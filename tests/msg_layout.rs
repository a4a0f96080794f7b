//! The Rust wire structs against the `.msg` definitions, field for field
//! and byte for byte: each struct's fields (names, order, kinds) must be
//! those of its `.msg` file, and its CDR encoding (as ros2-client sends
//! it) must equal an independent encoding driven by the `.msg` file alone.
//! msg/ holds flexcrank_msgs; the standard definitions come from the ROS 2
//! wheels' share/ directories (tests/setup-ros).

mod common;

use std::collections::HashMap;
use std::path::PathBuf;

use flexcrank::ros::msgs::*;
use serde_json::Value;

/// A field of a `.msg` file: (type, is_array, name).
type Field = (String, bool, String);

fn share() -> PathBuf {
    // FLEXCRANK_PYTHON = VENV/bin/python
    common::python()
        .parent()
        .unwrap()
        .parent()
        .unwrap()
        .join("share")
}

fn msg_path(full: &str) -> PathBuf {
    let (pkg, ty) = full.split_once('/').unwrap();
    if pkg == "flexcrank_msgs" {
        common::repo().join("msg/msg").join(format!("{ty}.msg"))
    } else {
        share().join(pkg).join("msg").join(format!("{ty}.msg"))
    }
}

fn srv_part(full: &str, part: usize) -> Vec<Field> {
    let (pkg, ty) = full.split_once('/').unwrap();
    let dir = if pkg == "flexcrank_msgs" {
        common::repo().join("msg")
    } else {
        share().join(pkg)
    };
    let text = std::fs::read_to_string(dir.join("srv").join(format!("{ty}.srv"))).unwrap();
    let piece = text.split("---").nth(part).unwrap();
    let mut f = parse(piece, pkg);
    if f.is_empty() {
        // rosidl gives empty structures one uint8 member.
        f.push((
            "uint8".into(),
            false,
            "structure_needs_at_least_one_member".into(),
        ));
    }
    f
}

fn parse(text: &str, pkg: &str) -> Vec<Field> {
    let mut out = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap().trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (ty, name) = (parts.next().unwrap(), parts.next().unwrap());
        if name.contains('=') || parts.next().is_some_and(|p| p.starts_with('=')) {
            continue; // a constant
        }
        let (base, array) = match ty.strip_suffix("[]") {
            Some(b) => (b, true),
            None => (ty, false),
        };
        assert!(
            !base.contains('['),
            "fixed or bounded arrays are not used: {ty}"
        );
        let base = match base {
            "Header" => "std_msgs/Header".to_string(),
            b if is_primitive(b) || b.contains('/') => b.to_string(),
            b => format!("{pkg}/{b}"),
        };
        out.push((base, array, name.to_string()));
    }
    out
}

fn is_primitive(t: &str) -> bool {
    matches!(
        t,
        "bool"
            | "byte"
            | "char"
            | "int8"
            | "uint8"
            | "int16"
            | "uint16"
            | "int32"
            | "uint32"
            | "int64"
            | "uint64"
            | "float32"
            | "float64"
            | "string"
    )
}

fn fields(full: &str, cache: &mut HashMap<String, Vec<Field>>) -> Vec<Field> {
    if full == "builtin_interfaces/Time" {
        return vec![
            ("int32".into(), false, "sec".into()),
            ("uint32".into(), false, "nanosec".into()),
        ];
    }
    if let Some(f) = cache.get(full) {
        return f.clone();
    }
    let text = std::fs::read_to_string(msg_path(full)).unwrap_or_else(|e| panic!("{full}: {e}"));
    let f = parse(&text, full.split('/').next().unwrap());
    cache.insert(full.to_string(), f.clone());
    f
}

/// Independent CDR (little endian, alignment relative to the payload start).
struct Cdr(Vec<u8>);

impl Cdr {
    fn align(&mut self, n: usize) {
        while !self.0.len().is_multiple_of(n) {
            self.0.push(0);
        }
    }
    fn prim(&mut self, ty: &str, v: &Value) {
        let num = |v: &Value| v.as_f64().unwrap_or_else(|| panic!("{ty}: {v}"));
        match ty {
            "bool" => self.0.push(u8::from(v.as_bool().unwrap())),
            "byte" | "uint8" | "char" => self.0.push(v.as_u64().unwrap() as u8),
            "int8" => self.0.push(v.as_i64().unwrap() as i8 as u8),
            "uint16" | "int16" => {
                self.align(2);
                self.0.extend((v.as_i64().unwrap() as u16).to_le_bytes());
            }
            "uint32" | "int32" => {
                self.align(4);
                self.0.extend((v.as_i64().unwrap() as u32).to_le_bytes());
            }
            "uint64" | "int64" => {
                self.align(8);
                self.0.extend(
                    v.as_u64()
                        .unwrap_or_else(|| v.as_i64().unwrap() as u64)
                        .to_le_bytes(),
                );
            }
            "float32" => {
                self.align(4);
                self.0.extend((num(v) as f32).to_le_bytes());
            }
            "float64" => {
                self.align(8);
                self.0.extend(num(v).to_le_bytes());
            }
            "string" => {
                let s = v.as_str().unwrap();
                self.align(4);
                self.0.extend(((s.len() + 1) as u32).to_le_bytes());
                self.0.extend(s.as_bytes());
                self.0.push(0);
            }
            _ => unreachable!("{ty}"),
        }
    }
    fn value(&mut self, ty: &str, v: &Value, cache: &mut HashMap<String, Vec<Field>>) {
        if is_primitive(ty) {
            self.prim(ty, v);
        } else {
            self.object(&fields(ty, cache), v, cache);
        }
    }
    fn object(&mut self, fs: &[Field], v: &Value, cache: &mut HashMap<String, Vec<Field>>) {
        let obj = v.as_object().unwrap();
        let names: Vec<&String> = obj.keys().collect();
        let want: Vec<&String> = fs.iter().map(|f| &f.2).collect();
        assert_eq!(names, want, "field names and order");
        for (ty, array, name) in fs {
            let fv = &obj[name];
            if *array {
                let items = fv
                    .as_array()
                    .unwrap_or_else(|| panic!("{name} should be an array"));
                self.align(4);
                self.0.extend((items.len() as u32).to_le_bytes());
                for it in items {
                    self.value(ty, it, cache);
                }
            } else {
                assert!(!fv.is_array(), "{name} should not be an array");
                self.value(ty, fv, cache);
            }
        }
    }
}

fn check<M: serde::Serialize>(msg: &M, fs: Vec<Field>) {
    let mut cache = HashMap::new();
    let v = serde_json::to_value(msg).unwrap();
    let mut ours = Cdr(Vec::new());
    ours.object(&fs, &v, &mut cache);
    let theirs =
        ros2_client::dds::rustdds::cdr_encoding::to_vec::<M, byteorder::LittleEndian>(msg).unwrap();
    assert_eq!(ours.0, theirs, "CDR bytes differ for {v}");
}

fn header() -> Header {
    Header {
        stamp: Time {
            sec: 12,
            nanosec: 345_000_000,
        },
        frame_id: "base".into(),
    }
}

#[test]
#[ignore = "needs the ROS 2 peers that tests/run prepares (tests/setup-ros)"]
fn standard_messages_match_their_definitions() {
    let mut cache = HashMap::new();
    check(
        &Float64 { data: -2.5 },
        fields("std_msgs/Float64", &mut cache),
    );
    check(
        &JointState {
            header: header(),
            name: vec![
                "crank_joint".into(),
                "rod_joint".into(),
                "slider_joint".into(),
            ],
            position: vec![1.0, -0.5, 0.45],
            velocity: vec![3.0, 1.0, -0.2],
            effort: vec![0.1, 0.0, 0.0],
        },
        fields("sensor_msgs/JointState", &mut cache),
    );
    check(
        &Clock {
            clock: Time { sec: 3, nanosec: 7 },
        },
        fields("rosgraph_msgs/Clock", &mut cache),
    );
    check(
        &DiagnosticArray {
            header: header(),
            status: vec![DiagnosticStatus {
                level: 1,
                name: "n".into(),
                message: "warn".into(),
                hardware_id: "hw".into(),
                values: vec![KeyValue {
                    key: "k".into(),
                    value: "v".into(),
                }],
            }],
        },
        fields("diagnostic_msgs/DiagnosticArray", &mut cache),
    );
    check(&TriggerRequest::default(), srv_part("std_srvs/Trigger", 0));
    check(
        &TriggerResponse {
            success: true,
            message: "ok".into(),
        },
        srv_part("std_srvs/Trigger", 1),
    );
    check(
        &SetBoolRequest { data: true },
        srv_part("std_srvs/SetBool", 0),
    );
    check(
        &SetBoolResponse {
            success: false,
            message: "no".into(),
        },
        srv_part("std_srvs/SetBool", 1),
    );
}

#[test]
#[ignore = "needs the ROS 2 peers that tests/run prepares (tests/setup-ros)"]
fn mechanism_state_matches_msg_dir() {
    let mut cache = HashMap::new();
    let m = MechanismState {
        header: header(),
        step: 123_456_789_012,
        crank_angle: 1.5,
        crank_speed: 2.5,
        crank_acceleration: -3.5,
        rod_angle: 0.1,
        rod_angular_velocity: -0.2,
        slider_position: 0.45,
        slider_velocity: -1.25,
        torque: 0.3,
        torque_command: 0.2,
        torque_source: MechanismState::SOURCE_LAW_PLUS_COMMAND,
        dof_names: vec!["u2".into(), "w2".into()],
        dof_values: vec![1e-6, -2e-6],
        dof_rates: vec![3e-3, 4e-3],
        nodes: vec![NodeDeflection {
            link: "rod".into(),
            number: 3,
            s: 0.2,
            u: 1e-7,
            w: 2e-7,
            theta: 3e-6,
            axial: 4e-7,
            transverse: -5e-7,
        }],
        mid_defl: -5e-7,
        solver_status: MechanismState::STATUS_TRIPPED,
        status_message: "overspeed".into(),
        yield_margin: 0.625,
    };
    check(&m, fields("flexcrank_msgs/MechanismState", &mut cache));
    // The constants agree with the .msg file.
    let text = std::fs::read_to_string(msg_path("flexcrank_msgs/MechanismState")).unwrap();
    for (name, value) in [
        ("SOURCE_LAW", MechanismState::SOURCE_LAW),
        ("SOURCE_COMMAND", MechanismState::SOURCE_COMMAND),
        (
            "SOURCE_LAW_PLUS_COMMAND",
            MechanismState::SOURCE_LAW_PLUS_COMMAND,
        ),
        ("STATUS_RUNNING", MechanismState::STATUS_RUNNING),
        ("STATUS_PAUSED", MechanismState::STATUS_PAUSED),
        ("STATUS_TRIPPED", MechanismState::STATUS_TRIPPED),
    ] {
        assert!(text.contains(&format!("uint8 {name}={value}")), "{name}");
    }
}

/// The rig's messages and services (msg/msg, msg/srv): every field set
/// away from its default, against an encoding from the .msg files.
#[test]
#[ignore = "needs the ROS 2 peers that tests/run prepares (tests/setup-ros)"]
fn rig_messages_match_msg_dir() {
    let mut cache = HashMap::new();
    check(
        &StrainGauge {
            header: header(),
            raw: -12_345,
            voltage: -3.75,
            strain: -1.5e-3,
        },
        fields("flexcrank_msgs/StrainGauge", &mut cache),
    );
    check(
        &RigFault {
            stamp: Time {
                sec: 12,
                nanosec: 500_000_000,
            },
            step: 1_250_000,
            channel: "encoder".into(),
            kind: "delay".into(),
            value: 3.0,
            duration: 0.25,
            active: true,
            cleared: true,
            origin: RigFault::ORIGIN_SERVICE,
        },
        fields("flexcrank_msgs/RigFault", &mut cache),
    );
    let text = std::fs::read_to_string(msg_path("flexcrank_msgs/RigFault")).unwrap();
    for (name, value) in [
        ("ORIGIN_SCHEDULE", RigFault::ORIGIN_SCHEDULE),
        ("ORIGIN_SERVICE", RigFault::ORIGIN_SERVICE),
    ] {
        assert!(text.contains(&format!("uint8 {name}={value}")), "{name}");
    }
    check(
        &InjectFaultRequest {
            channel: "actuator".into(),
            kind: "derated".into(),
            value: 0.5,
            duration: 1.25,
        },
        srv_part("flexcrank_msgs/InjectFault", 0),
    );
    check(
        &InjectFaultResponse {
            success: true,
            message: "started".into(),
        },
        srv_part("flexcrank_msgs/InjectFault", 1),
    );
    check(
        &ClearFaultsRequest {
            channel: "strain_gauge".into(),
        },
        srv_part("flexcrank_msgs/ClearFaults", 0),
    );
    check(
        &ClearFaultsResponse {
            success: false,
            message: "no".into(),
        },
        srv_part("flexcrank_msgs/ClearFaults", 1),
    );
}

/// A marker with every field set away from its default, so that each
/// field's place and width shows in the bytes.
fn full_marker() -> Marker {
    Marker {
        header: header(),
        ns: "rod".into(),
        id: 7,
        type_: Marker::LINE_STRIP,
        action: Marker::ADD,
        pose: Pose {
            position: Point {
                x: 0.1,
                y: -0.2,
                z: 0.3,
            },
            orientation: Quaternion::from_yaw(0.4),
        },
        scale: Vector3 {
            x: 0.005,
            y: 0.0,
            z: 0.0,
        },
        color: ColorRGBA {
            r: 0.25,
            g: 0.5,
            b: 0.75,
            a: 1.0,
        },
        lifetime: Duration::from_seconds(-1.7),
        frame_locked: true,
        points: vec![
            Point {
                x: 1.0,
                y: 2.0,
                z: 3.0,
            };
            2
        ],
        colors: vec![ColorRGBA::default(); 2],
        texture_resource: "embedded://t".into(),
        texture: CompressedImage {
            header: header(),
            format: "png".into(),
            data: vec![1, 2, 3],
        },
        uv_coordinates: vec![UVCoordinate { u: 0.5, v: 0.25 }],
        text: "x1000".into(),
        mesh_resource: "embedded://m".into(),
        mesh_file: MeshFile {
            filename: "m.stl".into(),
            data: vec![9, 8, 7, 6, 5],
        },
        mesh_use_embedded_materials: true,
    }
}

/// /robot_description, /tf and the markers: std_msgs/String,
/// tf2_msgs/TFMessage (built from source by tests/setup-ros) and
/// visualization_msgs/MarkerArray.
#[test]
#[ignore = "needs the ROS 2 peers that tests/run prepares (tests/setup-ros)"]
fn visualisation_messages_match_their_definitions() {
    let mut cache = HashMap::new();
    check(
        &StringMsg {
            data: "<robot name=\"x\"/>".into(),
        },
        fields("std_msgs/String", &mut cache),
    );
    let tf = |child: &str, yaw: f64| TransformStamped {
        header: header(),
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 {
                x: 0.15,
                y: 0.0,
                z: -1.0,
            },
            rotation: Quaternion::from_yaw(yaw),
        },
    };
    check(
        &TFMessage {
            transforms: vec![tf("crank_link", 0.3), tf("rod_link", -0.1)],
        },
        fields("tf2_msgs/TFMessage", &mut cache),
    );
    check(
        &MarkerArray {
            markers: vec![full_marker(), Marker::default()],
        },
        fields("visualization_msgs/MarkerArray", &mut cache),
    );
    // The constants agree with the .msg file.
    let text = std::fs::read_to_string(msg_path("visualization_msgs/Marker")).unwrap();
    for (name, value) in [
        ("ARROW", Marker::ARROW),
        ("CUBE", Marker::CUBE),
        ("SPHERE", Marker::SPHERE),
        ("CYLINDER", Marker::CYLINDER),
        ("LINE_STRIP", Marker::LINE_STRIP),
        ("LINE_LIST", Marker::LINE_LIST),
        ("CUBE_LIST", Marker::CUBE_LIST),
        ("SPHERE_LIST", Marker::SPHERE_LIST),
        ("POINTS", Marker::POINTS),
        ("TEXT_VIEW_FACING", Marker::TEXT_VIEW_FACING),
        ("MESH_RESOURCE", Marker::MESH_RESOURCE),
        ("TRIANGLE_LIST", Marker::TRIANGLE_LIST),
        ("ARROW_STRIP", Marker::ARROW_STRIP),
        ("ADD", Marker::ADD),
        ("MODIFY", Marker::MODIFY),
        ("DELETE", Marker::DELETE),
        ("DELETEALL", Marker::DELETEALL),
    ] {
        assert!(
            text.lines()
                .any(|l| l.trim() == format!("int32 {name}={value}")),
            "{name}"
        );
    }
    // The .msg defaults of Quaternion are what Default gives.
    let q = std::fs::read_to_string(msg_path("geometry_msgs/Quaternion")).unwrap();
    assert!(q.lines().any(|l| l.trim() == "float64 w 1"), "{q}");
    assert_eq!(Quaternion::default().w, 1.0);
}

/// The RIHS01 type hash the bags carry (`topic_type_hash`,
/// `type_description_hash`) against the one rosidl computed when the ROS 2
/// packages were built: share/<pkg>/msg/<Type>.json of the Jazzy wheels,
/// and of flexcrank_msgs as tests/setup-ros built it from msg/.
#[test]
#[ignore = "needs the ROS 2 peers that tests/run prepares (tests/setup-ros)"]
fn type_hashes_equal_those_rosidl_computed() {
    for ty in [
        "std_msgs/msg/Float64",
        "sensor_msgs/msg/JointState",
        "rosgraph_msgs/msg/Clock",
        "diagnostic_msgs/msg/DiagnosticArray",
        "flexcrank_msgs/msg/MechanismState",
        "flexcrank_msgs/msg/NodeDeflection",
        "flexcrank_msgs/msg/StrainGauge",
        "flexcrank_msgs/msg/RigFault",
        "std_msgs/msg/Header",
        "std_msgs/msg/String",
        "tf2_msgs/msg/TFMessage",
        "visualization_msgs/msg/Marker",
        "visualization_msgs/msg/MarkerArray",
    ] {
        let (pkg, name) = ty.split_once("/msg/").unwrap();
        let path = share().join(pkg).join("msg").join(format!("{name}.json"));
        let j: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let expected = j["type_hashes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|h| h["type_name"] == ty)
            .unwrap()["hash_string"]
            .as_str()
            .unwrap()
            .to_string();
        assert_eq!(
            flexcrank::ros::schemas::type_hash(ty).as_deref(),
            Some(expected.as_str()),
            "{ty}"
        );
    }
}
