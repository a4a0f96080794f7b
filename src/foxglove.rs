//! The live view: the running mechanism in the Foxglove app, over the
//! Foxglove WebSocket protocol (subprotocol `foxglove.sdk.v1`, served by
//! the `foxglove` crate), with nothing of ROS needed on either side.
//!
//! | topic | encoding | when | content |
//! |---|---|---|---|
//! | `/scene` | protobuf `foxglove.SceneUpdate` | `visual_rate` | the deformed crank and rod, the slider, a label |
//! | `/tf` | protobuf `foxglove.FrameTransforms` | `visual_rate` | base_link → crank_link, crank_link → rod_link, base_link → slider_link |
//! | `/mechanism_state` | JSON, `jsonschema` | every tick | [`StateJson`]: angles, speeds, torques, `mid_defl` |
//! | `/config` | JSON, `jsonschema` | once to each subscriber | the node's parameter file |
//!
//! **Time.** Every stamp and every message's log time is simulation time
//! (ns), as the node's ROS stamps are: the app's timeline and its plots
//! run in simulated seconds, stand still while the simulation is paused
//! and start over at a reset.
//!
//! **The scene** is drawn from [`crate::scene`], in the URDF's frames: the
//! crank and the rod as LINE_STRIPs through the beam elements' own shape
//! functions ([`crate::scene::POINTS_PER_ELEMENT`] points per element), the elastic part
//! magnified by `deflection_scale` and coloured by the outer-fibre bending
//! strain |ε| on a scale from 0 to the largest |ε| drawn since the start
//! (or the last reset); the rod's chord A–B as a thin line, the slider as
//! a cube, and a label that states the magnification and the colour
//! scale. Picture k goes out at the first tick with t ≥ k / visual_rate
//! (simulated time, so a run faster or slower than real time draws the
//! same pictures), together with the transforms of the same stamp.
//!
//! **Cost.** [`LiveView::start`] spawns the server's tasks on the current
//! tokio runtime. [`Feed::tick`] is called with each tick's state by the
//! task that publishes the ROS topics, never by the tick thread. It asks
//! each channel whether anyone subscribes (an atomic load) and builds
//! nothing nobody reads; the server queues each client's messages
//! (dropping the oldest when a client falls behind), so a slow or vanished
//! client never delays the caller.
//!
//! **One file** because the server, its channels, their schemas and what
//! each message carries belong to one protocol and are tested together; the
//! geometry is [`crate::scene`]'s.

use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use foxglove::messages::line_primitive::Type as LineType;
use foxglove::messages::{
    Color, CubePrimitive, FrameTransform, FrameTransforms, LinePrimitive, Point3, Pose, Quaternion,
    SceneEntity, SceneUpdate, TextPrimitive, Timestamp, Vector3,
};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{
    Channel, Context, FoxgloveError, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};
use serde::{Deserialize, Serialize};

use crate::model::{ModelConfig, NodeInfo, State};
use crate::scene::{
    colour, Joints, Pictures, Planar, Strip, BASE_FRAME, CRANK_FRAME, ROD_FRAME, SLIDER_FRAME,
};

/// Where the view listens unless told otherwise: loopback only (a live
/// view is for this machine; serving others takes an explicit address),
/// on the port the Foxglove app's connection dialog proposes.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";

/// The deformed links and the label.
pub const SCENE_TOPIC: &str = "/scene";
/// The URDF's moving transforms.
pub const TF_TOPIC: &str = "/tf";
/// The mechanism's state, every tick.
pub const STATE_TOPIC: &str = "/mechanism_state";
/// The node's parameters.
pub const CONFIG_TOPIC: &str = "/config";
/// Every channel the server advertises.
pub const TOPICS: [&str; 4] = [SCENE_TOPIC, TF_TOPIC, STATE_TOPIC, CONFIG_TOPIC];

/// The JSON Schema of [`STATE_TOPIC`]; its properties are the fields of
/// [`StateJson`] (a unit test holds them equal).
pub const STATE_SCHEMA: &str = r#"{
  "title": "flexcrank.MechanismState",
  "description": "The mechanism after a control tick (SI units, angles not wrapped); names as in flexcrank_msgs/MechanismState",
  "type": "object",
  "properties": {
    "time": {"type": "number", "description": "simulation time, s"},
    "step": {"type": "integer", "description": "solver steps since start or reset"},
    "crank_angle": {"type": "number", "description": "crank angle phi, rad"},
    "crank_speed": {"type": "number", "description": "crank speed, rad/s"},
    "crank_acceleration": {"type": "number", "description": "crank acceleration, rad/s^2"},
    "rod_angle": {"type": "number", "description": "rod angle psi from +x, rad"},
    "rod_angular_velocity": {"type": "number", "description": "rod angular velocity, rad/s"},
    "slider_position": {"type": "number", "description": "slider position x_B, m"},
    "slider_velocity": {"type": "number", "description": "slider velocity, m/s"},
    "torque": {"type": "number", "description": "crank torque applied, N m"},
    "torque_command": {"type": "number", "description": "its commanded part, N m"},
    "mid_defl": {"type": "number", "description": "rod midspan deflection from the chord A-B, m"}
  },
  "required": ["time", "step", "crank_angle", "crank_speed", "crank_acceleration", "rod_angle",
    "rod_angular_velocity", "slider_position", "slider_velocity", "torque", "torque_command", "mid_defl"]
}"#;

/// The JSON Schema of [`CONFIG_TOPIC`].
pub const CONFIG_SCHEMA: &str = r#"{
  "title": "flexcrank.Config",
  "description": "The parameters the node runs with",
  "type": "object",
  "properties": {
    "yaml": {"type": "string", "description": "as a ROS 2 parameter file (what flexcrank node --config reads)"},
    "parameters": {"type": "object", "description": "the same file as a tree"}
  },
  "required": ["yaml", "parameters"]
}"#;

/// One message of [`STATE_TOPIC`]: the fields of flexcrank_msgs
/// MechanismState that a plot wants, under the same names, so that
/// Foxglove's paths read `/mechanism_state.mid_defl`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateJson {
    /// Simulation time, s.
    pub time: f64,
    /// Solver steps since start or reset.
    pub step: u64,
    /// φ, rad (not wrapped).
    pub crank_angle: f64,
    /// φ̇, rad/s.
    pub crank_speed: f64,
    /// φ̈, rad/s².
    pub crank_acceleration: f64,
    /// ψ, rad.
    pub rod_angle: f64,
    /// ψ̇, rad/s.
    pub rod_angular_velocity: f64,
    /// x_B, m.
    pub slider_position: f64,
    /// ẋ_B, m/s.
    pub slider_velocity: f64,
    /// Applied torque, N·m.
    pub torque: f64,
    /// Its command part, N·m.
    pub torque_command: f64,
    /// Rod midspan deflection relative to the chord, m.
    pub mid_defl: f64,
}

impl StateJson {
    /// The message of a state.
    pub fn of(st: &State) -> Self {
        StateJson {
            time: st.time,
            step: st.step,
            crank_angle: st.phi,
            crank_speed: st.omega,
            crank_acceleration: st.alpha,
            rod_angle: st.psi,
            rod_angular_velocity: st.psi_dot,
            slider_position: st.slider_x,
            slider_velocity: st.slider_v,
            torque: st.torque,
            torque_command: st.torque_command,
            mid_defl: st.mid_defl,
        }
    }
}

/// Why the live view cannot serve.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The address given is not one.
    #[error(
        "`{text}` is not an address to serve Foxglove on: give IP:PORT, e.g. 127.0.0.1:8765, \
         [::1]:8765 or localhost:8765"
    )]
    Address {
        /// What was given.
        text: String,
        /// Why it does not parse.
        #[source]
        source: std::net::AddrParseError,
    },
    /// The address cannot be listened on: in use, not this machine's, or a
    /// privileged port.
    #[error("cannot listen on {addr} (choose another with --foxglove HOST:PORT)")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The operating system's reason.
        #[source]
        source: std::io::Error,
    },
    /// The server failed otherwise.
    #[error("the server failed to start on {addr}")]
    Start {
        /// The address.
        addr: SocketAddr,
        /// The library's error.
        #[source]
        source: FoxgloveError,
    },
    /// A channel cannot be made.
    #[error("cannot create the channel {topic}")]
    Channel {
        /// The channel's topic.
        topic: &'static str,
        /// The library's error.
        #[source]
        source: FoxgloveError,
    },
}

impl ViewError {
    /// Whether the user must change the address (rather than the server
    /// having failed).
    pub fn is_bad_address(&self) -> bool {
        matches!(self, ViewError::Address { .. } | ViewError::Bind { .. })
    }
}

/// Parses `IP:PORT` (`[IPv6]:PORT` for IPv6); `localhost:PORT` means
/// 127.0.0.1 (no name is ever looked up).
///
/// # Errors
/// [`ViewError::Address`] naming the text.
pub fn parse_address(text: &str) -> Result<SocketAddr, ViewError> {
    let t = text.trim();
    let literal = match t.strip_prefix("localhost:") {
        Some(port) => format!("127.0.0.1:{port}"),
        None => t.to_string(),
    };
    literal.parse().map_err(|source| ViewError::Address {
        text: text.to_string(),
        source,
    })
}

/// What the view shows and where.
#[derive(Debug, Clone)]
pub struct ViewSettings {
    /// Where to listen (port 0: any free one, see [`LiveView::addr`]).
    pub addr: SocketAddr,
    /// Pictures per simulated second, Hz (`node.visual_rate`).
    pub visual_rate: f64,
    /// Magnification of the elastic deflections (`node.deflection_scale`).
    pub deflection_scale: f64,
    /// The node's parameter file, sent on [`CONFIG_TOPIC`].
    pub config_yaml: String,
}

/// The running server; stop it with [`LiveView::stop`].
pub struct LiveView {
    server: WebSocketServerHandle,
    addr: SocketAddr,
    // The channels' context, kept for as long as the server runs.
    _context: Arc<Context>,
}

/// What [`Feed::tick`] draws with: the channels and the pictures' state.
pub struct Feed {
    scene: Channel<SceneUpdate>,
    tf: Channel<FrameTransforms>,
    state: Arc<RawChannel>,
    pictures: Pictures,
    /// Simulation time of the last tick, ns, for the config's log time.
    now: Arc<AtomicU64>,
    /// The JSON of the state, reused.
    json: Vec<u8>,
}

impl LiveView {
    /// Listens on `settings.addr` and advertises the channels; the server's
    /// tasks run on the tokio runtime that polls this (the node's DDS
    /// thread).
    ///
    /// # Errors
    /// [`ViewError::Bind`] if the address cannot be listened on, the
    /// others if the library fails.
    ///
    /// # Panics
    /// If polled outside a tokio runtime (the listener needs its reactor).
    pub async fn start(
        settings: ViewSettings,
        model: &ModelConfig,
        nodes: &[NodeInfo],
    ) -> Result<(LiveView, Feed), ViewError> {
        let ViewSettings {
            addr,
            visual_rate,
            deflection_scale,
            config_yaml,
        } = settings;
        // An own context: only this server sees these channels.
        let context = Context::new();
        let scene = context.channel_builder(SCENE_TOPIC).build::<SceneUpdate>();
        let tf = context.channel_builder(TF_TOPIC).build::<FrameTransforms>();
        let json = |topic: &'static str, name: &str, schema: &str| {
            context
                .channel_builder(topic)
                .message_encoding("json")
                .schema(Schema::new(name, "jsonschema", schema.as_bytes().to_vec()))
                .build_raw()
                .map_err(|source| ViewError::Channel { topic, source })
        };
        let state = json(STATE_TOPIC, "flexcrank.MechanismState", STATE_SCHEMA)?;
        let config = json(CONFIG_TOPIC, "flexcrank.Config", CONFIG_SCHEMA)?;
        let now = Arc::new(AtomicU64::new(0));
        let latch = Latch {
            message: config_message(&config_yaml),
            channel: config,
            now: Arc::clone(&now),
        };
        // An IP literal, so that binding looks nothing up.
        let host = match addr.ip() {
            IpAddr::V4(ip) => ip.to_string(),
            IpAddr::V6(ip) => format!("[{ip}]"),
        };
        let server = WebSocketServer::new()
            .name("flexcrank")
            .context(&context)
            .bind(host, addr.port())
            .listener(Arc::new(latch))
            .start()
            .await
            .map_err(|e| match e {
                FoxgloveError::Bind(source) => ViewError::Bind { addr, source },
                source => ViewError::Start { addr, source },
            })?;
        let bound = SocketAddr::new(addr.ip(), server.port());
        let feed = Feed {
            scene,
            tf,
            state,
            pictures: Pictures::new(model, nodes, deflection_scale, visual_rate),
            now,
            json: Vec::with_capacity(512),
        };
        let view = LiveView {
            server,
            addr: bound,
            _context: context,
        };
        Ok((view, feed))
    }

    /// The address listened on (with the port chosen, if 0 was asked).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// What the Foxglove app connects to: `ws://127.0.0.1:8765`.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.client_count()
    }

    /// Closes every connection and stops listening; waits up to `limit`
    /// for the connections to close cleanly (then drops them).
    pub async fn stop(self, limit: std::time::Duration) {
        let done = self.server.stop();
        let _ = tokio::time::timeout(limit, done.wait()).await;
    }
}

/// Simulation time in ns, rounded as the ROS stamps round it.
fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn timestamp(ns: u64) -> Timestamp {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

impl Feed {
    /// Sends what is due after a tick: the state to its subscribers, and at
    /// the visual rate the scene and the transforms.
    pub fn tick(&mut self, st: &State) {
        let ns = nanos(st.time);
        self.now.store(ns, Ordering::Relaxed);
        let meta = PartialMetadata::with_log_time(ns);
        if self.state.has_sinks() {
            self.json.clear();
            if serde_json::to_writer(&mut self.json, &StateJson::of(st)).is_ok() {
                self.state.log_with_meta(&self.json, meta);
            }
        }
        if !self.pictures.due(st) {
            return;
        }
        let stamp = timestamp(ns);
        if self.tf.has_sinks() {
            self.tf.log_with_meta(&self.transforms(st, stamp), meta);
        }
        if self.scene.has_sinks() {
            let update = self.scene(st, stamp);
            self.scene.log_with_meta(&update, meta);
        }
    }

    /// The URDF's three moving transforms at `st`.
    fn transforms(&self, st: &State, stamp: Timestamp) -> FrameTransforms {
        let j = Joints::at(st, self.pictures.geometry());
        let t = |parent: &str, child: &str, p: &Planar| FrameTransform {
            timestamp: Some(stamp),
            parent_frame_id: parent.into(),
            child_frame_id: child.into(),
            translation: Some(Vector3 {
                x: p.x,
                y: p.y,
                z: 0.0,
            }),
            rotation: Some(yaw(p.yaw)),
        };
        FrameTransforms {
            transforms: vec![
                t(BASE_FRAME, CRANK_FRAME, &j.crank),
                t(CRANK_FRAME, ROD_FRAME, &j.rod),
                t(BASE_FRAME, SLIDER_FRAME, &j.slider),
            ],
        }
    }

    /// The scene at `st`: entities `crank`, `rod` (its strip, then its
    /// chord), `slider` and `label`.
    fn scene(&mut self, st: &State, stamp: Timestamp) -> SceneUpdate {
        let peak = self.pictures.draw(st);
        let g = *self.pictures.geometry();
        let deformed = self.pictures.deformed();
        let entity = |id: &str, frame: &str| SceneEntity {
            timestamp: Some(stamp),
            frame_id: frame.into(),
            id: id.into(),
            // Drawn in its link's frame, following the transforms.
            frame_locked: true,
            ..SceneEntity::default()
        };
        let crank = SceneEntity {
            lines: vec![strip(&deformed.crank, 0.0, 0.5 * g.crank_diameter, peak)],
            ..entity("crank", CRANK_FRAME)
        };
        let chord = LinePrimitive {
            r#type: LineType::LineList as i32,
            pose: Some(identity()),
            thickness: 0.1 * g.rod_diameter,
            points: vec![point(0.0, 0.0, g.rod_z), point(g.rod_length, 0.0, g.rod_z)],
            color: Some(grey()),
            ..LinePrimitive::default()
        };
        let rod = SceneEntity {
            lines: vec![
                strip(&deformed.rod, g.rod_z, 0.5 * g.rod_diameter, peak),
                chord,
            ],
            ..entity("rod", ROD_FRAME)
        };
        let e = g.slider_edge;
        let slider = SceneEntity {
            cubes: vec![CubePrimitive {
                pose: Some(Pose {
                    position: Some(Vector3 {
                        x: 0.0,
                        y: 0.0,
                        z: g.rod_z,
                    }),
                    orientation: Some(yaw(0.0)),
                }),
                size: Some(Vector3 { x: e, y: e, z: e }),
                color: Some(grey()),
            }],
            ..entity("slider", SLIDER_FRAME)
        };
        let text_height = 0.05 * g.rod_length;
        let label = SceneEntity {
            texts: vec![TextPrimitive {
                pose: Some(Pose {
                    position: Some(Vector3 {
                        x: 0.5 * (g.rod_length + g.crank_length),
                        y: g.crank_length + 2.0 * text_height,
                        z: g.rod_z,
                    }),
                    orientation: Some(yaw(0.0)),
                }),
                billboard: true,
                font_size: text_height,
                scale_invariant: false,
                color: Some(Color {
                    r: 1.0,
                    g: 1.0,
                    b: 1.0,
                    a: 1.0,
                }),
                text: self.pictures.label(),
            }],
            ..entity("label", BASE_FRAME)
        };
        SceneUpdate {
            deletions: Vec::new(),
            entities: vec![crank, rod, slider, label],
        }
    }
}

/// A deformed link as a LINE_STRIP, coloured by |ε| / `peak`.
fn strip(s: &Strip, z: f64, width: f64, peak: f64) -> LinePrimitive {
    let rgba = |c: [f32; 3]| Color {
        r: f64::from(c[0]),
        g: f64::from(c[1]),
        b: f64::from(c[2]),
        a: 1.0,
    };
    LinePrimitive {
        r#type: LineType::LineStrip as i32,
        pose: Some(identity()),
        thickness: width,
        scale_invariant: false,
        points: s.points.iter().map(|p| point(p[0], p[1], z)).collect(),
        color: Some(rgba(colour(0.0))),
        colors: s
            .strain
            .iter()
            .map(|e| rgba(colour(if peak > 0.0 { e.abs() / peak } else { 0.0 })))
            .collect(),
        indices: Vec::new(),
    }
}

fn point(x: f64, y: f64, z: f64) -> Point3 {
    Point3 { x, y, z }
}

fn yaw(a: f64) -> Quaternion {
    let (s, c) = (0.5 * a).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

fn identity() -> Pose {
    Pose {
        position: Some(Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        }),
        orientation: Some(yaw(0.0)),
    }
}

fn grey() -> Color {
    Color {
        r: 0.6,
        g: 0.6,
        b: 0.6,
        a: 0.8,
    }
}

/// The message of [`CONFIG_TOPIC`]: the file, and the file as a tree
/// (null should it not parse, which the node's own output always does).
fn config_message(yaml: &str) -> Vec<u8> {
    let tree = serde_yaml_ng::from_str::<serde_json::Value>(yaml).unwrap_or_default();
    let msg = serde_json::json!({ "yaml": yaml, "parameters": tree });
    serde_json::to_vec(&msg).unwrap_or_default()
}

/// Sends the config to each new subscriber of its channel (a latched
/// topic: a panel opened late shows it too).
struct Latch {
    channel: Arc<RawChannel>,
    message: Vec<u8>,
    now: Arc<AtomicU64>,
}

impl ServerListener for Latch {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        // Called once the subscription is in place, so the client gets it.
        if channel.id() == self.channel.id() {
            let meta = PartialMetadata::with_log_time(self.now.load(Ordering::Relaxed));
            (self.channel).log_with_meta_to_sink(&self.message, meta, client.sink_id());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse_or_name_the_text() {
        let a = parse_address(DEFAULT_ADDRESS).unwrap();
        assert!(a.ip().is_loopback() && a.port() == 8765);
        assert_eq!(
            parse_address("localhost:9000").unwrap(),
            ([127, 0, 0, 1], 9000).into()
        );
        assert!(parse_address("[::1]:8765").unwrap().is_ipv6());
        for bad in ["8765", "127.0.0.1", "example.com:80", "127.0.0.1:99999", ""] {
            let e = parse_address(bad).unwrap_err();
            assert!(e.is_bad_address());
            assert!(e.to_string().contains(&format!("`{bad}`")), "{e}");
        }
    }

    /// The schema lists exactly the fields a message has, in order.
    #[test]
    fn state_schema_matches_the_message() {
        let schema: serde_json::Value = serde_json::from_str(STATE_SCHEMA).unwrap();
        let props: Vec<&String> = schema["properties"].as_object().unwrap().keys().collect();
        let required: Vec<&str> = schema["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        let cfg = ModelConfig::paper_max_stiffness();
        let sim = crate::sim::Simulator::new(&cfg).unwrap();
        let msg = serde_json::to_value(StateJson::of(sim.state())).unwrap();
        let keys: Vec<&String> = msg.as_object().unwrap().keys().collect();
        assert_eq!(props, keys);
        assert_eq!(
            required,
            keys.iter().map(|k| k.as_str()).collect::<Vec<_>>()
        );
        let _: serde_json::Value = serde_json::from_str(CONFIG_SCHEMA).unwrap();
    }

    #[test]
    fn config_message_holds_the_file_and_its_tree() {
        let yaml =
            "flexcrank:\n  ros__parameters:\n    dt: 1.0e-5\n    node: {visual_rate: 30.0}\n";
        let m: serde_json::Value = serde_json::from_slice(&config_message(yaml)).unwrap();
        assert_eq!(m["yaml"], yaml);
        let p = &m["parameters"]["flexcrank"]["ros__parameters"];
        assert_eq!(p["dt"], 1.0e-5);
        assert_eq!(p["node"]["visual_rate"], 30.0);
    }
}
