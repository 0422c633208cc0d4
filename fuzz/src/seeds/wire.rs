//! `hil_inspect`'s seeds: messages each gate accepts, with the expectation they meet, as the
//! bytes shared memory holds. zerocopy derives `IntoBytes` only for the non-generic wire types,
//! so the generic ones are written field by field, in order; that is their memory, since no
//! message has padding (`shared::layout` proves it), and the test below reads every seed back
//! as the message it was made from.

use crate::{read_padded, Expectation};
use shared::{
    AgentId, AgentStatus, Command, Faults, Measurement, NeighbourSample, PeerStatus, Session,
    StepOutput, Telemetry, MAX_NEIGHBOURS,
};
use shm::{Input, Output};
use zerocopy::{FromBytes, IntoBytes};

const TOKEN: u64 = 0x7e57_0000_5eed;
const DIGEST: u64 = 0x0123_4567_89ab_cdef;
const PERIOD: f64 = 1e-3;

/// `links` past `MAX_NEIGHBOURS`: the host delivers the samples.
const HOST_DELIVERS: u8 = u8::MAX;

fn id(n: u16) -> AgentId {
    AgentId::new(n).unwrap()
}

fn session(incarnation: u32) -> Session {
    Session {
        token: TOKEN,
        incarnation,
        reserved: 0,
    }
}

/// What the host expects of agent `agent` at `tick` (gate 0), or what agent `agent` of a run of
/// `links` agents checks (gate 1).
fn expectation(gate: u8, agent: u16, tick: u64, n_theta_d: u8, links: u8) -> Expectation {
    Expectation {
        token: TOKEN,
        run_digest: DIGEST,
        tick,
        period: PERIOD,
        position: 10.0,
        rate: 100.0,
        incarnation: 0,
        agent,
        gate,
        n_theta_d,
        links,
        reserved: [0; 7],
    }
}

/// Agent `from`'s sample of tick `tick`.
fn sample(from: u16, tick: i64) -> NeighbourSample<f64> {
    NeighbourSample {
        sent_tick: tick,
        sent_t: tick as f64 * PERIOD,
        dxh: [1.5e-2, -2.5e-3],
        dxh_dot: [0.125, -0.5],
        from: id(from),
        reserved: Default::default(),
    }
}

/// Agent `agent`'s healthy output for `tick`, with `n_theta_d` parameters.
fn output(agent: u16, tick: u64, n_theta_d: u8) -> Output {
    let mut theta_d = [0.0; 5];
    theta_d[..usize::from(n_theta_d)].fill(0.5);
    Output {
        output: StepOutput {
            command: Command {
                tick,
                tau: [12.5, -3.25],
                agent: id(agent),
                reserved: Default::default(),
            },
            sample: sample(agent, tick as i64),
            telemetry: Telemetry {
                xh: [0.9, 1.2],
                theta_k: [1.1, 0.9],
                theta_d,
                s: [1e-3, -2e-3],
                n_theta_d,
                projected: 1,
                reserved: Default::default(),
            },
        },
        status: AgentStatus {
            sequence: tick + 1,
            pid: 4321,
            step_ns: 2_500,
            run_digest: DIGEST,
            session: session(0),
            ..AgentStatus::default()
        },
    }
}

/// Agent `agent`'s input of `tick`, with a sample from each agent of `from`.
fn input(agent: u16, tick: u64, from: &[u16]) -> Input {
    let mut samples = [sample(1, -1); MAX_NEIGHBOURS];
    for (s, &j) in samples.iter_mut().zip(from) {
        *s = sample(j, tick as i64 - 2);
    }
    Input {
        measurement: Measurement {
            tick,
            t: tick as f64 * PERIOD,
            q: [0.3, 1.1],
            q_dot: [0.1, -0.2],
            x: [0.9, 1.2],
            agent: id(agent),
            reserved: Default::default(),
        },
        samples,
        n_samples: from.len() as u32,
        stop: 0,
        sent_ns: 1_000_000 * tick,
        epoch_ns: 5_000,
        session: session(0),
        run_digest: DIGEST,
    }
}

fn sample_bytes(s: &NeighbourSample<f64>) -> [&[u8]; 6] {
    [
        s.sent_tick.as_bytes(),
        s.sent_t.as_bytes(),
        s.dxh.as_bytes(),
        s.dxh_dot.as_bytes(),
        s.from.as_bytes(),
        s.reserved.as_bytes(),
    ]
}

/// `o`'s bytes in shared memory.
fn output_bytes(o: &Output) -> Vec<u8> {
    let (c, t) = (&o.output.command, &o.output.telemetry);
    let command = [
        c.tick.as_bytes(),
        c.tau.as_bytes(),
        c.agent.as_bytes(),
        c.reserved.as_bytes(),
    ];
    let telemetry = [
        t.xh.as_bytes(),
        t.theta_k.as_bytes(),
        t.theta_d.as_bytes(),
        t.s.as_bytes(),
        t.n_theta_d.as_bytes(),
        t.projected.as_bytes(),
        t.reserved.as_bytes(),
    ];
    let parts = command
        .into_iter()
        .chain(sample_bytes(&o.output.sample))
        .chain(telemetry)
        .chain([o.status.as_bytes()]);
    parts.collect::<Vec<_>>().concat()
}

/// `i`'s bytes in shared memory.
fn input_bytes(i: &Input) -> Vec<u8> {
    let m = &i.measurement;
    let measurement = [
        m.tick.as_bytes(),
        m.t.as_bytes(),
        m.q.as_bytes(),
        m.q_dot.as_bytes(),
        m.x.as_bytes(),
        m.agent.as_bytes(),
        m.reserved.as_bytes(),
    ];
    let rest = [
        i.n_samples.as_bytes(),
        i.stop.as_bytes(),
        i.sent_ns.as_bytes(),
        i.epoch_ns.as_bytes(),
        i.session.as_bytes(),
        i.run_digest.as_bytes(),
    ];
    let parts = measurement
        .into_iter()
        .chain(i.samples.iter().flat_map(sample_bytes))
        .chain(rest);
    parts.collect::<Vec<_>>().concat()
}

/// A seed's message, as the target reads it.
#[derive(Debug, PartialEq)]
enum Message {
    Output(Box<Output>),
    Input(Box<Input>),
}

/// The seeds: name, expectation, message.
fn messages() -> Vec<(&'static str, Expectation, Message)> {
    let out = |o: Output| Message::Output(Box::new(o));
    // A tick it refused: its faults and the last sample it sent (not published again).
    let mut refused = output(2, 40, 3);
    refused.status.faults = Faults::SINGULAR_JACOBIAN;
    refused.output.sample = sample(2, 37);
    refused.status.refused = 1;
    // Its first output after a restart, peer to peer: a report on its three links.
    let mut peer = output(4, 9, 5);
    peer.status.faults = Faults::RESTARTED;
    peer.status.session.incarnation = 1;
    peer.status.peer = PeerStatus {
        present: 1,
        received: 3,
        transit_max_ns: 40_000,
        shortfall_ticks: core::array::from_fn(|k| if k < 3 { k as u32 } else { 0 }),
        ..PeerStatus::default()
    };
    let peer_expected = Expectation {
        incarnation: 1,
        ..expectation(0, 4, 9, 5, 3)
    };
    vec![
        (
            "output-healthy",
            expectation(0, 3, 7, 2, HOST_DELIVERS),
            out(output(3, 7, 2)),
        ),
        (
            "output-refused-tick",
            expectation(0, 2, 40, 3, HOST_DELIVERS),
            out(refused),
        ),
        ("output-peer-restarted", peer_expected, out(peer)),
        (
            "input-three-links",
            expectation(1, 2, 12, 0, 4),
            Message::Input(Box::new(input(2, 12, &[1, 3, 4]))),
        ),
        (
            "input-no-links",
            expectation(1, 1, 0, 0, 1),
            Message::Input(Box::new(input(1, 0, &[]))),
        ),
    ]
}

/// `corpus/hil_inspect/<seed>` → bytes: the expectation, then the message.
pub(super) fn seeds() -> Vec<(String, Vec<u8>)> {
    messages()
        .into_iter()
        .map(|(name, x, m)| {
            let mut bytes = x.as_bytes().to_vec();
            bytes.extend(match &m {
                Message::Output(o) => output_bytes(o),
                Message::Input(i) => input_bytes(i),
            });
            (format!("hil_inspect/{name}"), bytes)
        })
        .collect()
}

#[test]
fn the_hil_seeds_are_their_messages_and_pass_their_gates() {
    let made = messages();
    for ((name, bytes), (_, x, m)) in seeds().into_iter().zip(made) {
        let (head, rest) = Expectation::read_from_prefix(&bytes).unwrap();
        assert_eq!(head, x, "{name}");
        let (read, passed) = if x.gate & 1 == 0 {
            let o: Output = read_padded(rest);
            let passed = hil::inspect::inspect(&o, &x.expected().unwrap());
            (Message::Output(Box::new(o)), format!("{passed:?}"))
        } else {
            let i: Input = read_padded(rest);
            let (me, agents) = x.reader().unwrap();
            let passed = hil::agent::check_ids(&i.measurement, i.samples(), me, agents);
            (Message::Input(Box::new(i)), format!("{passed:?}"))
        };
        assert_eq!(read, m, "{name}: read back as another message");
        assert_eq!(passed, "Ok(())", "{name}");
    }
}
