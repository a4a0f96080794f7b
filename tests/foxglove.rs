//! The Foxglove live view (`flexcrank node --foxglove`) against a headless
//! client that speaks the Foxglove WebSocket protocol (subprotocol
//! `foxglove.sdk.v1`, over tokio-tungstenite): the channels it advertises
//! and the layout in docs/; the scene, the transforms and the state
//! against the simulator that produced them (in-process, no DDS); then the
//! node itself against the bag of the same run while a second client
//! connects and disconnects 50 times; and the exit code for an address it
//! cannot listen on.

mod common;

use std::collections::{BTreeMap, HashMap};
use std::io::BufRead;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use common::*;
use flexcrank::foxglove::{
    LiveView, StateJson, ViewSettings, CONFIG_TOPIC, DEFAULT_ADDRESS, SCENE_TOPIC, STATE_SCHEMA,
    STATE_TOPIC, TF_TOPIC, TOPICS,
};
use flexcrank::ros::msgs::{MechanismState, Time};
use flexcrank::ros::params::Params;
use flexcrank::scene::Geometry;
use flexcrank::scene::{BASE_FRAME, CRANK_FRAME, POINTS_PER_ELEMENT, ROD_FRAME, SLIDER_FRAME};
use flexcrank::sim::Simulator;
use foxglove::messages::line_primitive::Type as LineType;
use foxglove::messages::{FrameTransforms, Quaternion, SceneUpdate};
use foxglove::Decode;
use futures::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::Message;

/// How long any one wait may take. Each waits for an event that comes
/// within milliseconds; 10 s leaves room for a loaded two-core machine,
/// and the failures this guards against (no message, a hang) exceed any
/// bound.
const LIMIT: Duration = Duration::from_secs(10);

/// Subscription ids this client chooses, one per channel.
const SUB_SCENE: u32 = 1;
const SUB_TF: u32 = 2;
const SUB_STATE: u32 = 3;
const SUB_CONFIG: u32 = 4;

/// Awaits `f` for at most [`LIMIT`].
async fn within<T>(what: &str, f: impl std::future::Future<Output = T>) -> T {
    tokio::time::timeout(LIMIT, f)
        .await
        .unwrap_or_else(|_| panic!("timed out: {what}"))
}

/// A headless Foxglove client.
struct Fox {
    ws: tokio_tungstenite::WebSocketStream<
        tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>,
    >,
    server_info: Value,
    /// Advertised channels by topic.
    channels: HashMap<String, Value>,
}

/// A message-data frame: subscription, log time (ns), payload.
struct Data {
    sub: u32,
    log_time: u64,
    payload: Vec<u8>,
}

impl Fox {
    /// Connects offering only `foxglove.sdk.v1` and reads until the server
    /// has introduced itself and advertised every channel.
    async fn connect(url: &str) -> Fox {
        let mut req = url.into_client_request().unwrap();
        req.headers_mut().insert(
            "sec-websocket-protocol",
            HeaderValue::from_static("foxglove.sdk.v1"),
        );
        let (ws, resp) = within("connect", tokio_tungstenite::connect_async(req))
            .await
            .unwrap_or_else(|e| panic!("connect to {url}: {e}"));
        assert_eq!(
            resp.headers()["sec-websocket-protocol"],
            "foxglove.sdk.v1",
            "the subprotocol negotiated"
        );
        let mut c = Fox {
            ws,
            server_info: Value::Null,
            channels: HashMap::new(),
        };
        while c.server_info.is_null() || !TOPICS.iter().all(|t| c.channels.contains_key(*t)) {
            if let Some(v) = c.next_json_or_data().await.err() {
                c.absorb(v);
            }
        }
        c
    }

    fn absorb(&mut self, v: Value) {
        match v["op"].as_str() {
            Some("serverInfo") => self.server_info = v,
            Some("advertise") => {
                for ch in v["channels"].as_array().unwrap() {
                    let topic = ch["topic"].as_str().unwrap().to_string();
                    self.channels.insert(topic, ch.clone());
                }
            }
            _ => {}
        }
    }

    /// The next data frame (Ok) or JSON operation (Err).
    async fn next_json_or_data(&mut self) -> Result<Data, Value> {
        loop {
            let m = within("a frame from the server", self.ws.next())
                .await
                .expect("the server closed the connection")
                .expect("a websocket frame");
            match m {
                Message::Text(t) => return Err(serde_json::from_str(t.as_str()).unwrap()),
                // Opcode 1, message data: subscription u32, log time u64 (LE), payload.
                Message::Binary(b) if b.len() >= 13 && b[0] == 1 => {
                    return Ok(Data {
                        sub: u32::from_le_bytes(b[1..5].try_into().unwrap()),
                        log_time: u64::from_le_bytes(b[5..13].try_into().unwrap()),
                        payload: b[13..].to_vec(),
                    })
                }
                Message::Close(f) => panic!("the server closed: {f:?}"),
                _ => {}
            }
        }
    }

    /// The next data frame (operations on the way are absorbed).
    async fn data(&mut self) -> Data {
        loop {
            match self.next_json_or_data().await {
                Ok(d) => return d,
                Err(v) => self.absorb(v),
            }
        }
    }

    async fn send(&mut self, v: Value) {
        within("send", self.ws.send(Message::Text(v.to_string().into())))
            .await
            .unwrap();
    }

    async fn subscribe(&mut self, subs: &[(u32, &str)]) {
        let s: Vec<Value> = subs
            .iter()
            .map(|(id, topic)| json!({"id": id, "channelId": self.channels[*topic]["id"]}))
            .collect();
        self.send(json!({"op": "subscribe", "subscriptions": s}))
            .await;
    }

    /// Subscribes to everything: the three streams, then the config, whose
    /// arrival (it is sent on subscription) says the server has taken both
    /// requests.
    async fn subscribe_all(&mut self, got: &mut Received) {
        self.subscribe(&[
            (SUB_SCENE, SCENE_TOPIC),
            (SUB_TF, TF_TOPIC),
            (SUB_STATE, STATE_TOPIC),
        ])
        .await;
        self.subscribe(&[(SUB_CONFIG, CONFIG_TOPIC)]).await;
        while got.config.is_empty() {
            let d = self.data().await;
            got.absorb(d);
        }
    }

    async fn close(mut self) {
        let _ = within("close", self.ws.close(None)).await;
        // Until the server's close frame or the end of the stream.
        while let Ok(Some(Ok(_))) = tokio::time::timeout(LIMIT, self.ws.next()).await {}
    }
}

/// What a client received, by channel, with log times.
#[derive(Default)]
struct Received {
    states: Vec<(u64, StateJson)>,
    scenes: Vec<(u64, SceneUpdate)>,
    tfs: Vec<(u64, FrameTransforms)>,
    config: Vec<Value>,
}

impl Received {
    fn absorb(&mut self, d: Data) {
        let p = &d.payload[..];
        match d.sub {
            SUB_STATE => (self.states).push((d.log_time, serde_json::from_slice(p).unwrap())),
            SUB_SCENE => (self.scenes).push((d.log_time, SceneUpdate::decode(p).unwrap())),
            SUB_TF => (self.tfs).push((d.log_time, FrameTransforms::decode(p).unwrap())),
            SUB_CONFIG => self.config.push(serde_json::from_slice(p).unwrap()),
            other => panic!("data for subscription {other}, which this client never made"),
        }
    }
}

/// The channels are what the layout and a protobuf decoder expect.
fn check_advertisements(c: &Fox) {
    assert_eq!(c.server_info["name"], "flexcrank");
    let ch = |t: &str| &c.channels[t];
    for (topic, schema) in [
        (SCENE_TOPIC, "foxglove.SceneUpdate"),
        (TF_TOPIC, "foxglove.FrameTransforms"),
    ] {
        assert_eq!(ch(topic)["encoding"], "protobuf", "{topic}");
        assert_eq!(ch(topic)["schemaName"], schema, "{topic}");
    }
    for topic in [STATE_TOPIC, CONFIG_TOPIC] {
        assert_eq!(ch(topic)["encoding"], "json", "{topic}");
        assert_eq!(ch(topic)["schemaEncoding"], "jsonschema", "{topic}");
        let _: Value = serde_json::from_str(ch(topic)["schema"].as_str().unwrap()).unwrap();
    }
}

/// What a picture is checked against: the state of its stamp.
struct Truth {
    phi: f64,
    psi: f64,
    slider_x: f64,
    mid_defl: f64,
    /// The crank tip's elastic displacement (u, w), m.
    crank_tip: (f64, f64),
    /// The rod's elastic elongation, axial_B − axial_A, m.
    rod_elongation: f64,
}

impl Truth {
    fn of_state(st: &flexcrank::State, sim: &Simulator) -> Truth {
        let info = sim.node_info();
        let crank = |n: &flexcrank::model::NodeInfo| n.link == flexcrank::fem::mesh::Link::Crank;
        let tip = &st.nodes[info.iter().filter(|n| crank(n)).count() - 1];
        let rod: Vec<_> = (info.iter().zip(&st.nodes))
            .filter(|(n, _)| !crank(n))
            .map(|(_, d)| d)
            .collect();
        Truth {
            phi: st.phi,
            psi: st.psi,
            slider_x: st.slider_x,
            mid_defl: st.mid_defl,
            crank_tip: (tip.u, tip.w),
            rod_elongation: rod[rod.len() - 1].axial - rod[0].axial,
        }
    }

    fn of_message(m: &MechanismState) -> Truth {
        let tip = m.nodes.iter().rfind(|n| n.link == "crank").unwrap();
        let rod: Vec<_> = m.nodes.iter().filter(|n| n.link == "rod").collect();
        Truth {
            phi: m.crank_angle,
            psi: m.rod_angle,
            slider_x: m.slider_position,
            mid_defl: m.mid_defl,
            crank_tip: (tip.u, tip.w),
            rod_elongation: rod[rod.len() - 1].axial - rod[0].axial,
        }
    }
}

fn yaw_of(q: &Option<Quaternion>) -> f64 {
    let q = q.as_ref().unwrap();
    assert!(q.x == 0.0 && q.y == 0.0, "a turn about z");
    2.0 * q.z.atan2(q.w)
}

/// |a − b| modulo 2π.
fn angle_error(a: f64, b: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let d = a - b;
    (d - tau * (d / tau).round()).abs()
}

/// Checks a picture (scene and transforms of one stamp) against the state
/// of that stamp.
fn check_picture(scene: &SceneUpdate, tf: &FrameTransforms, t: &Truth, params: &Params) {
    let g = Geometry::new(&params.model);
    let scale = params.node.deflection_scale;
    let (r, l) = (g.crank_length, g.rod_length);

    // The transforms: the URDF's joints at the state's values. The angles
    // pass through a quaternion: 1e-12 rad covers its rounding at the
    // unwrapped angles of a run (|φ| of a few hundred rad).
    let pairs: Vec<(&str, &str)> = (tf.transforms.iter())
        .map(|f| (f.parent_frame_id.as_str(), f.child_frame_id.as_str()))
        .collect();
    assert_eq!(
        pairs,
        [
            (BASE_FRAME, CRANK_FRAME),
            (CRANK_FRAME, ROD_FRAME),
            (BASE_FRAME, SLIDER_FRAME)
        ]
    );
    let [crank, rod, slider] = &tf.transforms[..] else {
        unreachable!()
    };
    let tr = |f: &foxglove::messages::FrameTransform| f.translation.unwrap();
    assert_eq!((tr(crank).x, tr(crank).y), (0.0, 0.0));
    assert!(angle_error(yaw_of(&crank.rotation), t.phi) < 1e-12);
    assert_eq!((tr(rod).x, tr(rod).y), (r, 0.0));
    assert!(angle_error(yaw_of(&rod.rotation), t.psi - t.phi) < 1e-12);
    assert_eq!((tr(slider).x, tr(slider).y), (t.slider_x, g.offset));
    assert!(angle_error(yaw_of(&slider.rotation), 0.0) == 0.0);

    let ids: Vec<&str> = scene.entities.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["crank", "rod", "slider", "label"]);
    let frames: Vec<&str> = scene.entities.iter().map(|e| e.frame_id.as_str()).collect();
    assert_eq!(frames, [CRANK_FRAME, ROD_FRAME, SLIDER_FRAME, BASE_FRAME]);
    assert!(scene.entities.iter().all(|e| e.frame_locked));
    let label = &scene.entities[3].texts[0].text;
    assert!(label.contains(&format!("x{scale}")), "{label}");

    // The rod's strip: the beam elements' own cubics, 8 points each.
    let strip = &scene.entities[1].lines[0];
    assert_eq!(strip.r#type, LineType::LineStrip as i32);
    let n_rod = params.model.n_rod();
    let p = &strip.points;
    assert_eq!(p.len(), n_rod * POINTS_PER_ELEMENT + 1);
    assert_eq!(strip.colors.len(), p.len(), "a colour per point");
    assert!(p.iter().all(|q| q.z == g.rod_z));
    // Its ends on the joints, in rod_link: the origin (the crank pin) and
    // (l, 0) (1e-12 m: the element lengths' rounding, summed).
    let (a, b) = (&p[0], &p[p.len() - 1]);
    assert!(a.x.abs() < 1e-12 && a.y.abs() < 1e-12, "{a:?}");
    assert!((b.x - l).abs() < 1e-12 && b.y.abs() < 1e-12, "{b:?}");
    // The midspan (a node: n_rod is even) is scale · mid_defl off the
    // chord. The strip passes through the nodes, so only rounding is
    // left: 1e-12 of the deflection, and 1e-18 m for a zero one.
    let mid = &p[n_rod / 2 * POINTS_PER_ELEMENT];
    let err = (mid.y / scale - t.mid_defl).abs();
    assert!(
        err <= 1e-12 * t.mid_defl.abs() + 1e-18,
        "midspan {} / {scale} against mid_defl {}: {err:e}",
        mid.y,
        t.mid_defl
    );

    // In base_link, the strip starts at the rigid crank pin and ends at
    // the pin + l along ψ. B lies off that end by at most the crank tip's
    // elastic displacement (where the coupled model's rod starts) plus
    // the rod's elongation (KED: both zero in the rigid frame, B exact).
    let (pa, pb) = (
        compose(crank, rod, [a.x, a.y]),
        compose(crank, rod, [b.x, b.y]),
    );
    let pin = [r * t.phi.cos(), r * t.phi.sin()];
    assert!(
        (pa[0] - pin[0]).hypot(pa[1] - pin[1]) < 1e-12,
        "{pa:?} {pin:?}"
    );
    let off = (pb[0] - t.slider_x).hypot(pb[1] - g.offset);
    let bound = t.crank_tip.0.hypot(t.crank_tip.1) + t.rod_elongation.abs() + 1e-12;
    assert!(off <= bound, "far end {off:e} m off B, bound {bound:e} m");
}

/// A point of rod_link in base_link, through the two transforms.
fn compose(
    crank: &foxglove::messages::FrameTransform,
    rod: &foxglove::messages::FrameTransform,
    p: [f64; 2],
) -> [f64; 2] {
    let turn = |yaw: f64, t: [f64; 2], q: [f64; 2]| {
        let (s, c) = yaw.sin_cos();
        [t[0] + c * q[0] - s * q[1], t[1] + s * q[0] + c * q[1]]
    };
    let (tc, tr) = (crank.translation.unwrap(), rod.translation.unwrap());
    let in_crank = turn(yaw_of(&rod.rotation), [tr.x, tr.y], p);
    turn(yaw_of(&crank.rotation), [tc.x, tc.y], in_crank)
}

/// Every topic path a layout names: object keys and string values that
/// start with `/`, cut at the first `.`, `{` or `[` (the message path).
fn layout_topics(v: &Value, out: &mut Vec<(String, String)>) {
    fn add(s: &str, out: &mut Vec<(String, String)>) {
        if s.starts_with('/') {
            let cut = s.find(['.', '{', '[']).unwrap_or(s.len());
            out.push((
                s[..cut].to_string(),
                s[cut..].trim_start_matches('.').to_string(),
            ));
        }
    }
    match v {
        Value::String(s) => add(s, out),
        Value::Array(a) => a.iter().for_each(|x| layout_topics(x, out)),
        Value::Object(o) => {
            for (k, x) in o {
                add(k, out);
                layout_topics(x, out);
            }
        }
        _ => {}
    }
}

/// docs/foxglove-layout.json is JSON, and every topic it names is a
/// channel the server advertises; every field its plots name is in the
/// state's schema; its 3D panel shows the URDF's fixed frame.
#[tokio::test]
async fn layout_names_only_what_the_server_advertises() {
    let text = std::fs::read_to_string(repo().join("docs/foxglove-layout.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).expect("the layout is JSON");
    let params = Params::embedded_default();
    let sim = Simulator::new(&params.model).unwrap();
    let start = LiveView::start(
        settings(&params, "127.0.0.1:0"),
        &params.model,
        sim.node_info(),
    );
    let (view, _feed) = within("the server", start).await.unwrap();
    let c = Fox::connect(&view.url()).await;
    check_advertisements(&c);
    let mut refs = Vec::new();
    layout_topics(&layout, &mut refs);
    assert!(refs.len() >= 5, "{refs:?}");
    let schema: Value = serde_json::from_str(STATE_SCHEMA).unwrap();
    for (topic, field) in &refs {
        assert!(
            c.channels.contains_key(topic),
            "the layout names {topic}, not advertised"
        );
        if topic == STATE_TOPIC {
            assert!(schema["properties"][field].is_object(), "{topic}.{field}");
        }
    }
    for needed in [SCENE_TOPIC, STATE_TOPIC, CONFIG_TOPIC] {
        assert!(
            refs.iter().any(|(t, _)| t == needed),
            "the layout shows {needed}"
        );
    }
    let plotted: Vec<&str> = refs
        .iter()
        .filter(|(t, _)| t == STATE_TOPIC)
        .map(|(_, f)| f.as_str())
        .collect();
    for f in ["mid_defl", "crank_speed", "torque"] {
        assert!(plotted.contains(&f), "a plot of {f}: {plotted:?}");
    }
    assert_eq!(layout["configById"]["3D!flexcrank"]["followTf"], BASE_FRAME);
    c.close().await;
    view.stop(LIMIT).await;
}

fn settings(params: &Params, addr: &str) -> ViewSettings {
    ViewSettings {
        addr: addr.parse().unwrap(),
        visual_rate: params.node.visual_rate,
        deflection_scale: params.node.deflection_scale,
        config_yaml: params.to_yaml(),
    }
}

/// In-process, no DDS: the view fed with a simulator's ticks sends every
/// state as it was, pictures at the visual rate in simulated time whose
/// strips and transforms match the state of their stamp, the config once;
/// after a reset the pictures start over at once.
#[tokio::test]
async fn the_view_shows_the_simulator_it_is_fed() {
    let params = Params::embedded_default();
    let mut sim = Simulator::new(&params.model).unwrap();
    let start = LiveView::start(
        settings(&params, "127.0.0.1:0"),
        &params.model,
        sim.node_info(),
    );
    let (view, mut feed) = within("the server", start).await.unwrap();
    let mut c = Fox::connect(&view.url()).await;
    let mut got = Received::default();
    within("the config", c.subscribe_all(&mut got)).await;
    assert_eq!(got.config.len(), 1);
    assert_eq!(got.config[0]["yaml"], params.to_yaml());
    assert_eq!(
        got.config[0]["parameters"]["flexcrank"]["ros__parameters"]["node"]["visual_rate"],
        params.node.visual_rate
    );

    // Tick by tick, each tick's state awaited before the next (the
    // client's queue never holds more than a tick's messages).
    let ticks = 300;
    let steps = params.node.steps_per_tick();
    let mut truth = BTreeMap::new();
    for _ in 0..ticks {
        let st = sim.advance(steps, 0.0).unwrap().clone();
        feed.tick(&st);
        truth.insert(
            Time::from_seconds(st.time).nanos() as u64,
            (st.clone(), Truth::of_state(&st, &sim)),
        );
        while got.states.last().is_none_or(|(_, s)| s.step != st.step) {
            let d = c.data().await;
            got.absorb(d);
        }
    }
    assert_eq!(got.states.len(), ticks, "every tick's state, once");
    for (log_time, s) in &got.states {
        let (st, _) = &truth[log_time];
        assert_eq!(*s, StateJson::of(st), "the state as it was, at its stamp");
    }
    // Pictures: the first tick's, then one at the first tick of each
    // 1/visual_rate of simulated time (33 or 34 ticks of 1 ms apart at
    // 30 Hz: within a tick of the period). The last tick's may
    // still be in flight: at least the ones before it have arrived.
    let dt_tick = 1.0 / params.node.publish_rate;
    let period = 1.0 / params.node.visual_rate;
    let stamps: Vec<u64> = got.scenes.iter().map(|(t, _)| *t).collect();
    assert_eq!(stamps[0], *truth.keys().next().unwrap());
    assert!(
        stamps.len() >= (ticks as f64 * dt_tick / period) as usize,
        "{stamps:?}"
    );
    for w in stamps.windows(2) {
        let gap = (w[1] - w[0]) as f64 * 1e-9;
        assert!(gap > period - dt_tick && gap < period + dt_tick, "{gap}");
    }
    for ((ts, scene), (tt, tf)) in got.scenes.iter().zip(&got.tfs) {
        assert_eq!(ts, tt, "scene and transforms of one stamp");
        let stamp = scene.entities[1].timestamp.unwrap();
        assert_eq!(stamp.total_nanos(), *ts);
        check_picture(scene, tf, &truth[ts].1, &params);
    }

    // A reset: simulated time starts over, and so do the pictures.
    sim.reset().unwrap();
    let st = sim.advance(steps, 0.0).unwrap().clone();
    feed.tick(&st);
    let stamp = Time::from_seconds(st.time).nanos() as u64;
    while got.scenes.last().is_none_or(|(t, _)| *t != stamp) {
        let d = c.data().await;
        got.absorb(d);
    }
    assert_eq!(
        got.states.last().unwrap().1.step,
        steps,
        "the first tick after the reset"
    );
    c.close().await;
    view.stop(LIMIT).await;
}

/// A node started with piped stderr, its lines forwarded as they come.
struct LiveNode {
    child: std::process::Child,
    lines: mpsc::Receiver<String>,
    log: Vec<String>,
}

impl LiveNode {
    fn start(domain: u16, args: &[&str]) -> LiveNode {
        require_isolation();
        let mut child = Command::new(env!("CARGO_BIN_EXE_flexcrank"))
            .args(args)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env_remove("RUST_LOG")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start flexcrank");
        let err = child.stderr.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        LiveNode {
            child,
            lines,
            log: Vec::new(),
        }
    }

    /// The first line (from now on) that contains `text`.
    fn wait_line(&mut self, text: &str) -> String {
        tokio::task::block_in_place(|| loop {
            match self.lines.recv_timeout(LIMIT) {
                Ok(l) => {
                    self.log.push(l.clone());
                    if l.contains(text) {
                        return l;
                    }
                }
                Err(e) => panic!(
                    "no line with {text:?} ({e}); stderr:\n{}",
                    self.log.join("\n")
                ),
            }
        })
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGINT, then the exit code and all of stderr.
    fn stop(mut self) -> (Option<i32>, String) {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGINT) };
        let code = tokio::task::block_in_place(|| wait_exit(&mut self.child, STOP_LIMIT));
        let _ = self.child.kill();
        self.log.extend(self.lines.try_iter());
        (code.flatten(), self.log.join("\n"))
    }
}

/// Threads and open files of a process.
fn resources(pid: u32) -> (usize, usize) {
    let count = |d: &str| std::fs::read_dir(format!("/proc/{pid}/{d}")).map_or(0, |r| r.count());
    (count("task"), count("fd"))
}

/// The node with `--foxglove` (no value: the default address) and
/// `--record`: a client receives every state the node published, each
/// equal to the one the bag holds for its stamp, and pictures that match
/// the bag's state of their stamp; the config it gets is the bag's. A
/// second client connecting and disconnecting 50 times (half of them
/// without a close handshake) neither makes the first miss a state nor
/// leaves a thread or an open file behind in the node.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs the private network namespace that tests/run makes"]
async fn live_view_matches_the_bag_and_survives_churn() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("rec");
    let mut node = LiveNode::start(
        61,
        &["node", "--foxglove", "--record", bag.to_str().unwrap()],
    );
    let line = node.wait_line("Foxglove live view on");
    let url = format!("ws://{DEFAULT_ADDRESS}");
    assert!(line.contains(&format!("on {url} ")), "{line}");

    let mut a = Fox::connect(&url).await;
    check_advertisements(&a);
    let mut got = Received::default();
    within("the config", a.subscribe_all(&mut got)).await;
    // A second of states and pictures.
    while got.states.len() < 1000 || got.scenes.len() < 5 {
        let d = a.data().await;
        got.absorb(d);
    }
    let pid = node.pid();
    let (threads0, fds0) = resources(pid);

    // A keeps reading in its own task while B comes and goes.
    let (stop_tx, mut stop_rx) = tokio::sync::oneshot::channel::<()>();
    let reader = tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = &mut stop_rx => break,
                d = a.data() => got.absorb(d),
            }
        }
        (a, got)
    });
    for i in 0..50 {
        let mut b = Fox::connect(&url).await;
        b.subscribe(&[(SUB_SCENE, SCENE_TOPIC)]).await;
        let d = b.data().await;
        assert_eq!(d.sub, SUB_SCENE);
        SceneUpdate::decode(&d.payload[..]).unwrap();
        if i == 0 {
            // The count sees a connection (so that it can see a leak).
            assert!(resources(pid).1 > fds0, "B's socket among the node's files");
        }
        if i % 2 == 0 {
            b.close().await;
        } else {
            drop(b);
        }
    }
    // Back to A: the node's threads and files back to where they were,
    // checked at each state A receives (the server reaps a finished
    // connection within a second); 5000 states are 5 s of the node's.
    let _ = stop_tx.send(());
    let (mut a, mut got) = within("A's reader", reader).await.unwrap();
    let churned_at = got.states.len();
    let (mut threads1, mut fds1) = resources(pid);
    while threads1 > threads0 || fds1 != fds0 {
        assert!(
            got.states.len() < churned_at + 5000,
            "after the churn: threads {threads0} -> {threads1}, open files {fds0} -> {fds1}"
        );
        let d = a.data().await;
        got.absorb(d);
        (threads1, fds1) = resources(pid);
    }
    eprintln!(
        "50 connections later: threads {threads0} -> {threads1}, open files {fds0} -> {fds1}; \
         A received {} states, {} scenes",
        got.states.len(),
        got.scenes.len()
    );
    a.close().await;
    let (code, err) = node.stop();
    assert_eq!(code, Some(0), "{err}");

    // The bag of the same run.
    let mut reader = flexcrank::bag::BagReader::open(&bag, false).unwrap();
    let mut recorded = BTreeMap::new();
    while let Some(m) = reader.next() {
        let m = m.unwrap();
        if reader.topics()[m.topic].name == "/mechanism_state" {
            let s: MechanismState = flexcrank::ros::msgs::decode(&m.data).unwrap();
            recorded.insert(s.header.stamp.nanos() as u64, s);
        }
    }
    assert_eq!(
        got.config[0]["yaml"].as_str(),
        reader.config_yaml(),
        "the config sent is the one recorded"
    );
    // Every state published from A's first to its last, in order, once:
    // the churn made it miss none.
    let (first, last) = (got.states[0].0, got.states.last().unwrap().0);
    let published: Vec<u64> = recorded.range(first..=last).map(|(t, _)| *t).collect();
    let received: Vec<u64> = got.states.iter().map(|(t, _)| *t).collect();
    assert_eq!(
        received, published,
        "A received every state the node published"
    );
    // Each equal to the bag's, to the bit (JSON numbers are written
    // shortest-exact and read back exactly).
    for (t, s) in &got.states {
        let m = &recorded[t];
        assert_eq!(
            *t,
            Time::from_seconds(s.time).nanos() as u64,
            "log time = stamp"
        );
        let bag_json = StateJson {
            time: m.header.stamp.seconds(),
            step: m.step,
            crank_angle: m.crank_angle,
            crank_speed: m.crank_speed,
            crank_acceleration: m.crank_acceleration,
            rod_angle: m.rod_angle,
            rod_angular_velocity: m.rod_angular_velocity,
            slider_position: m.slider_position,
            slider_velocity: m.slider_velocity,
            torque: m.torque,
            torque_command: m.torque_command,
            mid_defl: m.mid_defl,
        };
        // The stamp is ns: time compared through it, the rest exactly.
        assert_eq!(
            StateJson {
                time: bag_json.time,
                ..*s
            },
            bag_json,
            "at {t} ns"
        );
    }
    let params = Params::embedded_default();
    assert!(got.scenes.len() >= 30, "{} pictures", got.scenes.len());
    for ((ts, scene), (tt, tf)) in got.scenes.iter().zip(&got.tfs) {
        assert_eq!(ts, tt);
        check_picture(scene, tf, &Truth::of_message(&recorded[ts]), &params);
    }
}

/// An address the view cannot listen on (taken, or not an address) stops
/// the node at once with exit code 2 and a message naming it.
#[test]
#[ignore = "needs the private network namespace that tests/run makes"]
fn taken_or_bad_address_exits_2() {
    require_isolation();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    for (arg, named, why) in [
        (addr.as_str(), addr.as_str(), "in use"),
        ("nonsense", "`nonsense`", "not an address"),
        ("127.0.0.1:99999", "`127.0.0.1:99999`", "not an address"),
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_flexcrank"))
            .args(["node", "--foxglove", arg])
            .env("ROS_DOMAIN_ID", "62")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let code = wait_exit(&mut child, LIMIT);
        let _ = child.kill();
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
        assert_eq!(code, Some(Some(2)), "--foxglove {arg}: {err}");
        assert!(
            err.contains(named) && err.contains(why),
            "--foxglove {arg}: {err}"
        );
    }
    drop(taken);
}
