//! The channels of a recording, the same in the MCAP file and on the live server: their topics,
//! schemas (Foxglove's well-known ones where they fit, JSON Schema for the rest) and the JSON
//! each record becomes. Every message is JSON; times are simulated time.

use crate::tap::{AgentRow, EdgeRow};
use scenario::Scenario;
use serde_json::{json, Value};
use shared::{AgentId, Faults};

/// A channel: its topic, schema name and JSON Schema.
#[derive(Clone, Debug)]
pub struct Channel {
    /// Topic.
    pub topic: String,
    /// Schema name (Foxglove's panels recognise `foxglove.*`).
    pub schema_name: &'static str,
    /// The JSON Schema of its messages.
    pub schema: Value,
}

/// Where each kind of record goes: indices into [`Layout::channels`].
#[derive(Clone, Debug)]
pub struct Layout {
    /// Every channel, in id order (a channel's id is its index + 1).
    pub channels: Vec<Channel>,
    /// `/run`.
    pub run: usize,
    /// `/log`.
    pub log: usize,
    /// `/arms/transforms`.
    pub transforms: usize,
    /// `/arms/scene`.
    pub scene: usize,
    /// `/hil` (HIL modes only).
    pub hil: Option<usize>,
    /// `/agent/{i}`, by agent index.
    pub agents: Vec<usize>,
    /// `/edge/{j}_to_{i}`, by edge index ([`sim::network::Network::edges_now`]'s order).
    pub edges: Vec<usize>,
}

const NUMBER: &str = "number";
const INTEGER: &str = "integer";

fn pair() -> Value {
    json!({"type": "array", "items": {"type": NUMBER}, "minItems": 2, "maxItems": 2})
}

fn spread() -> Value {
    numbers(&["rms", "max"])
}

fn object(fields: &[(&str, Value)]) -> Value {
    let properties: serde_json::Map<String, Value> = fields
        .iter()
        .map(|(k, v)| ((*k).to_string(), v.clone()))
        .collect();
    json!({"type": "object", "properties": properties})
}

fn titled(title: &str, mut schema: Value) -> Value {
    schema["title"] = json!(title);
    schema
}

/// An object of the number fields `names`.
fn numbers(names: &[&str]) -> Value {
    let fields: Vec<(&str, Value)> = names
        .iter()
        .map(|n| (*n, json!({"type": NUMBER})))
        .collect();
    object(&fields)
}

fn time() -> Value {
    object(&[
        ("sec", json!({"type": INTEGER})),
        ("nsec", json!({"type": INTEGER})),
    ])
}

fn vector3() -> Value {
    numbers(&["x", "y", "z"])
}

fn quaternion() -> Value {
    numbers(&["x", "y", "z", "w"])
}

fn color() -> Value {
    numbers(&["r", "g", "b", "a"])
}

fn array_of(item: Value) -> Value {
    json!({"type": "array", "items": item})
}

/// The parts of Foxglove's `SceneUpdate` this recording fills (lines and spheres).
fn scene_update_schema() -> Value {
    let pose = object(&[("position", vector3()), ("orientation", quaternion())]);
    let line = object(&[
        ("type", json!({"type": INTEGER})),
        ("pose", pose.clone()),
        ("thickness", json!({"type": NUMBER})),
        ("scale_invariant", json!({"type": "boolean"})),
        ("points", array_of(vector3())),
        ("color", color()),
    ]);
    let sphere = object(&[("pose", pose), ("size", vector3()), ("color", color())]);
    let entity = object(&[
        ("timestamp", time()),
        ("frame_id", json!({"type": "string"})),
        ("id", json!({"type": "string"})),
        ("lifetime", time()),
        ("frame_locked", json!({"type": "boolean"})),
        ("lines", array_of(line)),
        ("spheres", array_of(sphere)),
    ]);
    titled(
        "foxglove.SceneUpdate",
        object(&[
            ("deletions", array_of(json!({}))),
            ("entities", array_of(entity)),
        ]),
    )
}

fn frame_transforms_schema() -> Value {
    let transform = object(&[
        ("timestamp", time()),
        ("parent_frame_id", json!({"type": "string"})),
        ("child_frame_id", json!({"type": "string"})),
        ("translation", vector3()),
        ("rotation", quaternion()),
    ]);
    titled(
        "foxglove.FrameTransforms",
        object(&[("transforms", array_of(transform))]),
    )
}

fn log_schema() -> Value {
    titled(
        "foxglove.Log",
        object(&[
            ("timestamp", time()),
            (
                "level",
                json!({"type": INTEGER, "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"}),
            ),
            ("message", json!({"type": "string"})),
            ("name", json!({"type": "string"})),
            ("file", json!({"type": "string"})),
            ("line", json!({"type": INTEGER})),
        ]),
    )
}

fn run_schema() -> Value {
    let errors = object(&[
        ("tracking", spread()),
        ("observer", spread()),
        ("synchronization", spread()),
        ("theta_k", spread()),
        ("theta_d", spread()),
    ]);
    titled(
        "sim.Run",
        object(&[
            ("t", json!({"type": NUMBER})),
            ("k", json!({"type": INTEGER})),
            ("xd", pair()),
            ("xd_dot", pair()),
            ("errors", errors),
        ]),
    )
}

fn agent_schema() -> Value {
    titled(
        "sim.Agent",
        object(&[
            ("t", json!({"type": NUMBER})),
            ("k", json!({"type": INTEGER})),
            ("agent", json!({"type": INTEGER})),
            ("q", pair()),
            ("x", pair()),
            ("dx", pair()),
            ("obs", pair()),
            ("sync", pair()),
            (
                "tracking",
                json!({"type": NUMBER, "description": "‖Δx_i‖, m"}),
            ),
            (
                "observer",
                json!({"type": NUMBER, "description": "‖x̂_i − x_i‖, m"}),
            ),
            (
                "synchronization",
                json!({"type": NUMBER, "description": "‖x_i − mean of in-neighbours' x_j‖, m"}),
            ),
            ("theta_k", pair()),
            ("theta_d", array_of(json!({"type": NUMBER}))),
            ("tau", pair()),
            ("faults", json!({"type": INTEGER})),
            ("fault_names", array_of(json!({"type": "string"}))),
        ]),
    )
}

fn edge_schema() -> Value {
    titled(
        "sim.Edge",
        object(&[
            ("t", json!({"type": NUMBER})),
            ("k", json!({"type": INTEGER})),
            ("from", json!({"type": INTEGER})),
            ("to", json!({"type": INTEGER})),
            (
                "delay",
                json!({"type": NUMBER, "description": "the delay in force, s"}),
            ),
            (
                "age",
                json!({"type": ["number", "null"], "description": "t − the held sample's send time, s"}),
            ),
            ("max_age", json!({"type": NUMBER})),
            ("sent", json!({"type": INTEGER})),
            ("delivered", json!({"type": INTEGER})),
            ("lost", json!({"type": INTEGER})),
            ("duplicated", json!({"type": INTEGER})),
            ("clamped", json!({"type": INTEGER})),
        ]),
    )
}

fn hil_schema() -> Value {
    titled(
        "sim.Hil",
        object(&[
            ("t", json!({"type": NUMBER})),
            ("k", json!({"type": INTEGER})),
            ("round_trip_us", json!({"type": ["number", "null"]})),
            ("input_to_output_us", json!({"type": NUMBER})),
            ("late", json!({"type": INTEGER})),
            ("lost", json!({"type": INTEGER})),
            ("restarted", json!({"type": INTEGER})),
        ]),
    )
}

impl Layout {
    /// The channels of a run of `scenario` (`hil`: with the bank's figures).
    pub fn new(scenario: &Scenario, hil: bool) -> Self {
        let mut channels = Vec::new();
        let mut add = |topic: String, schema_name: &'static str, schema: Value| {
            channels.push(Channel {
                topic,
                schema_name,
                schema,
            });
            channels.len() - 1
        };
        let run = add("/run".into(), "sim.Run", run_schema());
        let log = add("/log".into(), "foxglove.Log", log_schema());
        let transforms = add(
            "/arms/transforms".into(),
            "foxglove.FrameTransforms",
            frame_transforms_schema(),
        );
        let scene = add(
            "/arms/scene".into(),
            "foxglove.SceneUpdate",
            scene_update_schema(),
        );
        let hil = hil.then(|| add("/hil".into(), "sim.Hil", hil_schema()));
        let agents = scenario
            .agents
            .iter()
            .map(|a| add(format!("/agent/{}", a.id), "sim.Agent", agent_schema()))
            .collect();
        let edges = scenario
            .agents
            .iter()
            .flat_map(|a| a.neighbours.iter().map(move |e| (e.from, a.id)))
            .map(|(from, to)| add(format!("/edge/{from}_to_{to}"), "sim.Edge", edge_schema()))
            .collect();
        Self {
            channels,
            run,
            log,
            transforms,
            scene,
            hil,
            agents,
            edges,
        }
    }
}

/// A timestamp `{sec, nsec}` of simulated time `t` (s).
fn stamp(t: f64) -> Value {
    let ns = time_ns(t);
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// Simulated time `t` (s) in whole nanoseconds (the messages' log time).
pub fn time_ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn norm(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}

/// An agent's message.
pub fn agent(a: &AgentRow) -> Value {
    json!({
        "t": a.t,
        "k": a.k,
        "agent": a.agent.get(),
        "q": a.q,
        "x": a.x,
        "dx": a.dx,
        "obs": a.obs,
        "sync": a.sync,
        "tracking": norm(a.dx),
        "observer": norm(a.obs),
        "synchronization": norm(a.sync),
        "theta_k": a.theta_k,
        "theta_d": &a.theta_d[..usize::from(a.p)],
        "tau": a.tau,
        "faults": a.faults.bits(),
        "fault_names": sim::tick::fault_names(a.faults),
    })
}

/// An edge's message.
pub fn edge(e: &EdgeRow, period: f64) -> Value {
    let n = &e.now;
    json!({
        "t": e.t,
        "k": e.k,
        "from": n.from.get(),
        "to": n.to.get(),
        "delay": n.delay,
        "age": n.held_tick.map(|s| e.t - shared::tick_time(s, period)),
        "max_age": n.max_age,
        "sent": n.sent,
        "delivered": n.delivered,
        "lost": n.lost,
        "duplicated": n.duplicated,
        "clamped": n.clamped,
    })
}

/// The run's message at a row.
pub fn run(t: f64, k: u64, xd: [f64; 2], xd_dot: [f64; 2], errors: &sim::metrics::Errors) -> Value {
    json!({"t": t, "k": k, "xd": xd, "xd_dot": xd_dot, "errors": errors})
}

/// The bank's figures at a row.
pub fn hil(t: f64, k: u64, b: &sim::BankTick) -> Value {
    json!({
        "t": t,
        "k": k,
        "round_trip_us": b.round_trip_ns.map(|ns| ns as f64 * 1e-3),
        "input_to_output_us": b.input_to_output_ns as f64 * 1e-3,
        "late": b.late,
        "lost": b.lost,
        "restarted": b.restarted,
    })
}

/// Foxglove's log levels.
const INFO: u8 = 2;
const WARNING: u8 = 3;
const ERROR: u8 = 4;

/// A log message for an agent whose faults went from `before` to `now` at tick `k`.
pub fn fault(t: f64, k: u64, agent: AgentId, before: Faults, now: Faults) -> Value {
    let gained = now - before;
    let (level, message) = if now.is_empty() {
        (INFO, format!("agent {agent}: healthy again at tick {k}"))
    } else {
        let level = if gained.intersects(Faults::LOST | Faults::DIVERGED) {
            ERROR
        } else {
            WARNING
        };
        let names = sim::tick::fault_names(now).join(", ");
        let what = if gained.contains(Faults::LOST) {
            " (lost)"
        } else if gained.contains(Faults::RESTARTED) {
            " (restarted)"
        } else {
            ""
        };
        (level, format!("agent {agent} at tick {k}: {names}{what}"))
    };
    json!({
        "timestamp": stamp(t),
        "level": level,
        "message": message,
        "name": format!("agent{agent}"),
        "file": "",
        "line": 0,
    })
}

/// A rotation by `angle` (rad) about z, as a quaternion.
fn about_z(angle: f64) -> Value {
    let (s, c) = (angle / 2.0).sin_cos();
    json!({"x": 0.0, "y": 0.0, "z": s, "w": c})
}

fn translation(x: f64, y: f64) -> Value {
    json!({"x": x, "y": y, "z": 0.0})
}

/// One colour per agent, around the hue circle.
fn colour(i: usize, n: usize) -> Value {
    let h = i as f64 / n.max(1) as f64 * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    json!({"r": r, "g": g, "b": b, "a": 1.0})
}

/// The arms' frames at time `t`: per arm `world → arm{i} → arm{i}/link1 (q1) → arm{i}/link2
/// (l1, q2) → arm{i}/tool (L2 = l2 + l0)`; every base at the world's origin, as in the paper.
pub fn transforms(scenario: &Scenario, t: f64, agents: &[AgentRow]) -> Value {
    let p = &scenario.plant;
    let ts = stamp(t);
    let tf = |parent: String, child: String, tr: Value, rot: Value| {
        json!({
            "timestamp": ts,
            "parent_frame_id": parent,
            "child_frame_id": child,
            "translation": tr,
            "rotation": rot,
        })
    };
    let mut all = Vec::with_capacity(agents.len() * 4);
    for a in agents {
        let arm = format!("arm{}", a.agent);
        all.push(tf(
            "world".into(),
            arm.clone(),
            translation(0.0, 0.0),
            about_z(0.0),
        ));
        all.push(tf(
            arm.clone(),
            format!("{arm}/link1"),
            translation(0.0, 0.0),
            about_z(a.q[0]),
        ));
        all.push(tf(
            format!("{arm}/link1"),
            format!("{arm}/link2"),
            translation(p.l1, 0.0),
            about_z(a.q[1]),
        ));
        all.push(tf(
            format!("{arm}/link2"),
            format!("{arm}/tool"),
            translation(p.l2 + p.l0, 0.0),
            about_z(0.0),
        ));
    }
    json!({"transforms": all})
}

/// The scene at time `t`: each arm as a line base → elbow → tool tip with a sphere at the tip,
/// the desired point x_d and the desired circle, in the `world` frame.
pub fn scene(scenario: &Scenario, t: f64, xd: [f64; 2], agents: &[AgentRow]) -> Value {
    let n = scenario.agents.len();
    let l1 = scenario.plant.l1;
    let ts = stamp(t);
    let identity = json!({"position": translation(0.0, 0.0), "orientation": about_z(0.0)});
    let point = |x: f64, y: f64| json!({"x": x, "y": y, "z": 0.0});
    let sphere = |x: [f64; 2], d: f64, c: Value| {
        json!({"pose": {"position": point(x[0], x[1]), "orientation": about_z(0.0)},
               "size": {"x": d, "y": d, "z": d}, "color": c})
    };
    let entity = |id: String, lines: Vec<Value>, spheres: Vec<Value>| {
        json!({
            "timestamp": ts,
            "frame_id": "world",
            "id": id,
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": false,
            "metadata": [], "arrows": [], "cubes": [], "cylinders": [], "triangles": [],
            "texts": [], "models": [],
            "lines": lines,
            "spheres": spheres,
        })
    };
    let mut entities: Vec<Value> = agents
        .iter()
        .map(|a| {
            let c = colour(a.agent.index(), n);
            let elbow = [l1 * a.q[0].cos(), l1 * a.q[0].sin()];
            let line = json!({
                "type": 0, "pose": identity, "thickness": 0.01, "scale_invariant": false,
                "points": [point(0.0, 0.0), point(elbow[0], elbow[1]), point(a.x[0], a.x[1])],
                "color": c, "colors": [], "indices": [],
            });
            entity(
                format!("arm{}", a.agent),
                vec![line],
                vec![sphere(a.x, 0.03, c)],
            )
        })
        .collect();
    let circle = &scenario.trajectory;
    let ring: Vec<Value> = (0..64)
        .map(|i| {
            let a = i as f64 / 64.0 * std::f64::consts::TAU;
            point(
                circle.centre[0] + circle.radius * a.cos(),
                circle.centre[1] + circle.radius * a.sin(),
            )
        })
        .collect();
    let grey = json!({"r": 0.6, "g": 0.6, "b": 0.6, "a": 1.0});
    let white = json!({"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0});
    let path = json!({
        "type": 1, "pose": identity, "thickness": 0.005, "scale_invariant": false,
        "points": ring, "color": grey, "colors": [], "indices": [],
    });
    entities.push(entity(
        "desired".into(),
        vec![path],
        vec![sphere(xd, 0.04, white)],
    ));
    json!({"deletions": [], "entities": entities})
}
