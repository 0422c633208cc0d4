//! The seed corpus, made here so that it can be made again: `FUZZ_WRITE_CORPUS=1 cargo test` in
//! `fuzz/` writes `corpus/<target>/<seed>`, and plain `cargo test` fails while a committed seed
//! differs from what this file makes (a changed message, frame or shipped file). Files in the
//! corpus that this file does not make (an input kept from a crash) are left alone.
//!
//! The PIL seeds are real conversations: the messages come from a real `pil::Target` running the
//! controller's test values, framed by `pil::encode` (raw) or left as postcard bodies for the
//! line to frame ([`Op::Framed`]). The text seeds are the shipped scenario and sweep files. The
//! HIL seeds are messages each gate accepts ([`wire`]).

mod wire;

use crate::{write_ops, Op};
use controller::{fixtures, Form, KinematicBox, Link, Plausible};
use pil::{FromTarget, Setup, Step, Target, ToTarget, MAX_FRAME, VERSION};
use shared::{AgentId, Measurement, NeighbourSample};
use std::path::Path;

/// An agent 0 with links from `links` agents 1.. (the controller's test values).
fn setup(form: Form, links: usize) -> Setup<f32> {
    Setup {
        id: AgentId::from_index(0),
        arm: fixtures::arm().cast(),
        trajectory: fixtures::circle().ticked_as(1e-3),
        gains: fixtures::gains().cast(),
        form,
        period: 1e-3,
        min_det: 1e-6,
        plausible: Plausible {
            position: 10.0,
            rate: 100.0,
        },
        theta_k_box: (form == Form::ChainRule).then_some(KinematicBox {
            lo: [0.5, 0.5],
            hi: [2.0, 2.0],
        }),
        d_dot_gain: if form == Form::ChainRule { 0.5 } else { 1.0 },
        links: (1..=links)
            .map(|j| Link {
                from: AgentId::from_index(j),
                w: 0.5,
                gamma1: 1.0,
                gamma2: 0.5,
            })
            .collect(),
        xh0: [0.9, 1.2],
        theta_k0: [1.1, 0.9],
        theta_d0: [0.4, 0.6],
    }
}

/// Step `seq` at tick `tick` for agent `agent`, with a sample from each of `links` neighbours.
fn step(seq: u32, tick: u64, agent: usize, links: usize) -> ToTarget<f32> {
    ToTarget::Step(Step {
        seq,
        measurement: Measurement {
            tick,
            t: tick as f32 * 1e-3,
            q: [0.3, 1.2],
            q_dot: [0.1, -0.2],
            x: [0.9, 1.2],
            agent: AgentId::from_index(agent),
            reserved: Default::default(),
        },
        samples: (1..=links)
            .map(|j| NeighbourSample {
                sent_tick: tick as i64 - j as i64,
                sent_t: (tick as f32 - j as f32) * 1e-3,
                dxh: [1e-2, -2e-3],
                dxh_dot: [0.0, 1e-3],
                from: AgentId::from_index(j),
                reserved: Default::default(),
            })
            .collect(),
    })
}

fn hello() -> ToTarget<f32> {
    ToTarget::Hello { version: VERSION }
}

/// `msg`'s frame, as the line carries it.
fn frame<T: serde::Serialize>(msg: &T) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let len = pil::encode(msg, &mut out).unwrap();
    out[..len].to_vec()
}

/// `msg`'s postcard body (its frame undone), for [`Op::Framed`].
fn body<T: serde::Serialize>(msg: &T) -> Vec<u8> {
    let mut f = frame(msg);
    f.pop();
    let n = cobs::decode_in_place(&mut f).unwrap();
    f.truncate(n - 4);
    f
}

/// What the target does in a seed: messages to it, or its timer.
#[allow(clippy::large_enum_variant)] // a few dozen, once
enum Event {
    Send(ToTarget<f32>),
    Tick(u16),
    Overrun,
}

/// A whole session: hello, set-up, steps (one repeated, one skipped), a silence long enough to
/// go safe, a step that ends it.
fn session(form: Form, links: usize) -> Vec<Event> {
    use Event::*;
    vec![
        Send(hello()),
        Send(ToTarget::Setup(setup(form, links))),
        Send(step(1, 10, 0, links)),
        Tick(1),
        Send(step(2, 11, 0, links)),
        Tick(1),
        Send(step(2, 11, 0, links)),
        Send(step(4, 13, 0, links)),
        Send(step(5, 14, 0, links)),
        Tick(1),
        Overrun,
        Tick(120),
        Send(step(6, 135, 0, links)),
        Tick(1),
        Send(step(7, 136, 3, links)),
        Tick(2),
    ]
}

/// What comes before a session: refused steps and set-ups, another version, a bad set-up.
fn refusals() -> Vec<Event> {
    use Event::*;
    let mut bad = setup(Form::Literal, 1);
    bad.gains.k3 = -1.0;
    vec![
        Send(step(1, 0, 0, 1)),
        Send(ToTarget::Setup(setup(Form::Literal, 1))),
        Send(ToTarget::Hello { version: 1 }),
        Send(hello()),
        Send(step(1, 0, 0, 1)),
        Send(ToTarget::Setup(bad)),
        Send(ToTarget::Setup(setup(Form::Literal, 1))),
        Send(ToTarget::Setup(setup(Form::Literal, 1))),
        Tick(1),
    ]
}

/// `events` as line ops: each message framed by pil (`raw`) or as a body for the line to frame.
fn line(events: &[Event], raw: bool) -> Vec<u8> {
    let bytes: Vec<Vec<u8>> = events
        .iter()
        .map(|e| match e {
            Event::Send(m) if raw => frame(m),
            Event::Send(m) => body(m),
            _ => Vec::new(),
        })
        .collect();
    let ops: Vec<Op<'_>> = events
        .iter()
        .zip(&bytes)
        .map(|(e, b)| match e {
            Event::Send(_) if raw => Op::Raw(b),
            Event::Send(_) => Op::Framed(b),
            &Event::Tick(ticks) => Op::Tick {
                ticks,
                instructions: 7,
            },
            Event::Overrun => Op::Overrun,
        })
        .collect();
    write_ops(&ops)
}

/// Every answer a real target gives to `events`.
fn answers(events: &[Event]) -> Vec<FromTarget<f32>> {
    let mut target = Target::<f32, { shared::MAX_NEIGHBOURS }>::default();
    let mut out = Vec::new();
    for e in events {
        match e {
            Event::Send(m) => out.extend(target.receive(Ok(m.clone()))),
            &Event::Tick(n) => {
                for _ in 0..n {
                    out.extend(target.tick(|run| (run(), 7)));
                }
            }
            Event::Overrun => target.overran(),
        }
    }
    out
}

/// A sweep with every kind of draw and of grid entry the shipped sweeps leave out or use, over
/// the built-in paper scenario (no `base`).
const SWEEP_EVERY_KIND: &str = r#"# Every kind of draw and grid entry, over the built-in paper scenario.
name = "every-kind"
samples = 4
seed = 7
duration = 0.5
controllers = ["paper", "baseline"]
float = "f32"

[[vary]]
field = "agents.*.theta_k0"
uniform = [1.0, 3.0]

[[vary]]
field = "agents.2.neighbours.*.weight"
normal = [0.6, 0.1]

[[vary]]
field = "gains.k1"
relative = [0.5, 1.5]

[[vary]]
field = "form"
choice = ["literal", "chain-rule"]

[[grid]]
field = "gamma_rule"
values = ["amplitude", "rate-bound"]

[[grid]]
field = "delays.*.amplitude"
factors = [0.5, 2.0]
"#;

/// A scenario with every optional part the shipped ones leave out, as an overlay of the paper's.
const SCENARIO_EVERY_OPTION: &str = r#"# Every optional part of a scenario file, over the paper's.
base = "paper.toml"
name = "every-option"
form = "chain-rule"
gamma_rule = "rate-bound"
d_dot_filter = 0.01

[limits]
torque = [50.0, 20.0]
position = 5.0
rate = 500.0
theta_k_min = [0.5, 0.5]
theta_k_max = [4.0, 4.0]

[impairments.lan]
jitter = 0.001
duplicate = 0.1
outages = [[0.5, 0.6]]
seed = 2
burst = { good_to_bad = 0.1, bad_to_good = 0.5, loss_good = 0.01, loss_bad = 0.5 }

[[agents]]
neighbours = [
    { from = 2, weight = 0.5, delay = "x", dbar = 0.1, impair = "lan" },
    { from = 4, weight = 0.2, delay = "z" },
]
"#;

/// `corpus/<target>/<seed>` → bytes./// `corpus/<target>/<seed>` → bytes.
fn seeds() -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = Vec::new();
    let mut add = |target: &str, seed: &str, bytes: Vec<u8>| {
        out.push((format!("{target}/{seed}"), bytes));
    };
    // The host reads what a target says in a session and before one, every kind of answer.
    let mut said = answers(&session(Form::Literal, 2));
    said.extend(answers(&refusals()));
    for kind in ["hello", "ready", "refused", "reply", "safe"] {
        let of_kind = |m: &&FromTarget<f32>| {
            kind == match m {
                FromTarget::Hello { .. } => "hello",
                FromTarget::Ready => "ready",
                FromTarget::Refused(_) => "refused",
                FromTarget::Reply(_) => "reply",
                FromTarget::Safe { .. } => "safe",
            }
        };
        let ones: Vec<&FromTarget<f32>> = said.iter().filter(of_kind).collect();
        assert!(!ones.is_empty(), "no {kind} in the seeds' conversation");
        let raw: Vec<Vec<u8>> = ones.iter().map(frame).collect();
        let raw_ops: Vec<Op<'_>> = raw.iter().map(|b| Op::Raw(b)).collect();
        add(
            "pil_host_decoder",
            &format!("{kind}-raw"),
            write_ops(&raw_ops),
        );
        let bodies: Vec<Vec<u8>> = ones.iter().map(body).collect();
        let framed: Vec<Op<'_>> = bodies.iter().map(|b| Op::Framed(b)).collect();
        add(
            "pil_host_decoder",
            &format!("{kind}-framed"),
            write_ops(&framed),
        );
    }
    add(
        "pil_target",
        "session-framed",
        line(&session(Form::Literal, 2), false),
    );
    add(
        "pil_target",
        "session-raw",
        line(&session(Form::Literal, 2), true),
    );
    add(
        "pil_target",
        "session-chain-rule",
        line(&session(Form::ChainRule, 3), false),
    );
    add("pil_target", "refusals", line(&refusals(), false));
    // A corrupted frame, a frame too long for the line, then a good hello.
    let mut corrupt = frame(&hello());
    corrupt[1] ^= 0x40;
    let mut long = vec![0x55; MAX_FRAME + 8];
    long.push(0);
    let hello_frame = frame(&hello());
    add(
        "pil_target",
        "corrupt",
        write_ops(&[Op::Raw(&corrupt), Op::Raw(&long), Op::Raw(&hello_frame)]),
    );
    for (file, text) in crate::SCENARIOS {
        add("scenario", file, text.as_bytes().to_vec());
    }
    let generated = scenario::generate::scenario_toml(&scenario::generate::Generate {
        agents: 5,
        chords: 1,
        seed: 3,
        duration: 2.0,
    })
    .unwrap();
    add("scenario", "generated-5.toml", generated.into_bytes());
    add(
        "scenario",
        "every-option.toml",
        SCENARIO_EVERY_OPTION.into(),
    );
    add("sweep_spec", "every-kind.toml", SWEEP_EVERY_KIND.into());
    let sweeps = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/sweeps");
    let mut files: Vec<_> = std::fs::read_dir(&sweeps)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no sweeps in {}", sweeps.display());
    for f in files {
        let name = f.file_name().unwrap().to_str().unwrap().to_string();
        add("sweep_spec", &name, std::fs::read(&f).unwrap());
    }
    for (k, n) in [(2, 3), (1, 1)] {
        add(
            "sweep_shard",
            &format!("shard-{k}-of-{n}"),
            shard_seed(k, n),
        );
    }
    out.extend(wire::seeds());
    out
}

/// Shard `k` of `n` of [`crate::SHARD_SWEEP`] as `sweep --shard k/n` writes it: its manifest, a
/// 0 byte, its rows (run here: the sweep is deterministic).
fn shard_seed(k: u64, n: u64) -> Vec<u8> {
    use sweep::shard::{encode_rows, hex, Manifest, Shard, FORMAT};
    let s = sweep::Sweep::parse(crate::SHARD_SWEEP, "fuzz.toml", None).unwrap();
    let shard = Shard::new(k, n, s.total_samples()).unwrap();
    let rows = sweep::run_all(&s, shard.jobs(&s), 1, &|| {}, &|| true).unwrap();
    let bytes = encode_rows(&rows);
    let r = shard.samples();
    let manifest = Manifest {
        format: FORMAT,
        sweep: s.name.clone(),
        spec_digest: hex(1),
        base: s.base_name.clone(),
        shard: k,
        shards: n,
        samples: [r.start, r.end],
        runs: rows.len() as u64,
        made: rows.len() as u64,
        complete: true,
        binary: "sim-host 0.1.0".into(),
        binary_digest: hex(2),
        rows_digest: hex(gate::digest(&bytes)),
        threads: 1,
        wall_s: 0.5,
        host: "fuzz".into(),
    };
    let mut seed = toml::to_string(&manifest).unwrap().into_bytes();
    seed.push(0);
    seed.extend(bytes);
    seed
}

#[test]
fn the_seed_corpus_is_what_this_file_makes() {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus");
    let write = std::env::var_os("FUZZ_WRITE_CORPUS").is_some();
    let mut stale = Vec::new();
    for (name, bytes) in seeds() {
        let path = corpus.join(&name);
        if write {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, &bytes).unwrap();
        } else if std::fs::read(&path).ok().as_ref() != Some(&bytes) {
            stale.push(name);
        }
    }
    assert!(
        stale.is_empty(),
        "seeds missing or stale (FUZZ_WRITE_CORPUS=1 cargo test writes them): {stale:?}"
    );
}

#[test]
fn the_pil_seeds_run_as_the_conversation_they_describe() {
    // The session reaches every state: replies of both kinds, a duplicate answered, a gap, safe.
    let said = answers(&session(Form::ChainRule, 3));
    let replies: Vec<_> = said
        .iter()
        .filter_map(|m| match m {
            FromTarget::Reply(r) => Some(r),
            _ => None,
        })
        .collect();
    assert!(replies.iter().any(|r| r.result.is_ok()), "{said:?}");
    assert!(replies.iter().any(|r| r.result.is_err()), "{said:?}");
    let last = replies.last().unwrap().status;
    assert_eq!((last.duplicates, last.gaps, last.safe_entries), (1, 1, 1));
    assert!(said.iter().any(|m| matches!(m, FromTarget::Safe { .. })));
}

#[test]
fn the_text_seeds_are_valid() {
    for (name, bytes) in seeds() {
        let text = std::str::from_utf8(&bytes).unwrap_or_default();
        if let Some(file) = name.strip_prefix("scenario/") {
            scenario::Scenario::parse_with(text, file, &crate::read_scenario)
                .unwrap_or_else(|e| panic!("{e}"));
        } else if let Some(file) = name.strip_prefix("sweep_spec/") {
            let dir = Path::new("scenarios/sweeps");
            sweep::Sweep::parse_with(text, file, Some(dir), &crate::read_scenario)
                .unwrap_or_else(|e| panic!("{e}"));
        }
    }
}
