//! What the fuzz targets share: a line format that lets the fuzzer write frames with a valid CRC,
//! the shipped scenario files as an in-memory folder, so that no target opens a file, and what
//! `hil_inspect`'s inputs say before their message.
//!
//! The seed corpus under `corpus/` is made by this crate's tests (`seeds.rs`):
//! `FUZZ_WRITE_CORPUS=1 cargo test` in `fuzz/` writes it, `cargo test` checks it is up to date.

use hil::inspect::Expected;
use shared::{AgentId, Session, MAX_DYN_PARAMS, MAX_NEIGHBOURS};
use std::path::Path;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// The head of a `hil_inspect` input: which gate reads the message that follows, and what that
/// gate expects, drawn by the fuzzer as well. Read with zerocopy, like the message. What no
/// host or agent could expect is skipped ([`Expectation::expected`], [`Expectation::reader`]).
#[derive(Clone, Copy, Debug, PartialEq, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct Expectation {
    /// The run's token (the host's session).
    pub token: u64,
    /// What the host runs.
    pub run_digest: u64,
    /// The tick asked for.
    pub tick: u64,
    /// The controller period, s.
    pub period: f64,
    /// The scenario's bound on Δx̂, m.
    pub position: f64,
    /// The scenario's bound on Δx̂̇, m/s.
    pub rate: f64,
    /// The agent's incarnation (the host's session).
    pub incarnation: u32,
    /// The agent whose output it is, or who reads the input.
    pub agent: u16,
    /// Low bit: the host's inspection of an output (0) or an agent's check of its input (1).
    pub gate: u8,
    /// The scenario's number of dynamic parameters.
    pub n_theta_d: u8,
    /// An output: the agent's links peer to peer; past `MAX_NEIGHBOURS`, the host delivers the
    /// samples. An input: the run's number of agents.
    pub links: u8,
    /// Unused; keeps the layout free of padding.
    pub reserved: [u8; 7],
}

impl Expectation {
    /// What the host expects of the output (gate 0); `None` for what no host expects: agent 0,
    /// a period not finite and positive, bounds not finite or negative, a parameter count
    /// outside 1 to `MAX_DYN_PARAMS`.
    pub fn expected(&self) -> Option<Expected> {
        let agent = AgentId::new(self.agent)?;
        let n_theta_d = usize::from(self.n_theta_d);
        let bound = |b: f64| b.is_finite() && b >= 0.0;
        let usable = self.period.is_finite()
            && self.period > 0.0
            && bound(self.position)
            && bound(self.rate)
            && (1..=MAX_DYN_PARAMS).contains(&n_theta_d);
        let links = usize::from(self.links);
        usable.then_some(Expected {
            agent,
            tick: self.tick,
            period: self.period,
            n_theta_d,
            session: Session {
                token: self.token,
                incarnation: self.incarnation,
                reserved: 0,
            },
            run_digest: self.run_digest,
            bounds: controller::Plausible {
                position: self.position,
                rate: self.rate,
            },
            peer_links: (links <= MAX_NEIGHBOURS).then_some(links),
        })
    }

    /// The agent that reads the input (gate 1) and the run's number of agents; `None` for
    /// agent 0 or one past the run.
    pub fn reader(&self) -> Option<(AgentId, usize)> {
        let agents = usize::from(self.links);
        AgentId::new(self.agent)
            .filter(|a| a.index() < agents)
            .map(|a| (a, agents))
    }
}

/// `bytes` as a `T`: cut to its size or padded with zeros (any bytes are one).
pub fn read_padded<T: FromBytes>(bytes: &[u8]) -> T {
    let mut buf = vec![0u8; size_of::<T>()];
    let n = bytes.len().min(buf.len());
    buf[..n].copy_from_slice(&bytes[..n]);
    T::read_from_bytes(&buf).expect("the buffer is the type's size")
}

/// A frame's CRC, as pil computes it (`pil::CRC` is private; a changed CRC fails the seeds' test,
/// whose frames come from `pil::encode`).
const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// One step of a fuzzed serial line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op<'a> {
    /// Bytes as they come off the wire, pushed one by one.
    Raw(&'a [u8]),
    /// A message body (postcard bytes) that the line frames with its CRC before pushing it: a
    /// fuzzer cannot guess CRC-32s, so without this it would never get to postcard.
    Framed(&'a [u8]),
    /// The target's timer ticks `ticks` times; each step run there "took" `instructions`.
    Tick {
        /// 1 to 256.
        ticks: u16,
        /// What `timed` reports.
        instructions: u32,
    },
    /// The target's timer overran.
    Overrun,
}

/// Longest [`Op::Framed`] body: longer than a frame, so that too long frames are made as well.
pub const MAX_BODY: usize = 1023;

/// The ops of `data`: each starts with a byte whose low two bits say which ([`Op`] in order):
/// `Raw`: one length byte, then the bytes; `Framed`: a little-endian u16 length (to
/// [`MAX_BODY`]), then the body; `Tick`: one byte, ticks − 1, the op byte's other six bits the
/// instructions; `Overrun`: nothing more. A length past the end takes what is left.
pub fn ops(mut data: &[u8]) -> impl Iterator<Item = Op<'_>> {
    std::iter::from_fn(move || {
        let (&op, rest) = data.split_first()?;
        data = rest;
        let mut take = |n: usize| {
            let (head, tail) = data.split_at(n.min(data.len()));
            data = tail;
            head
        };
        Some(match op & 3 {
            0 => {
                let n = take(1).first().map_or(0, |&b| usize::from(b));
                Op::Raw(take(n))
            }
            1 => {
                let len = take(2);
                let n = usize::from(len.first().copied().unwrap_or(0))
                    | usize::from(len.get(1).copied().unwrap_or(0)) << 8;
                Op::Framed(take(n & MAX_BODY))
            }
            2 => Op::Tick {
                ticks: take(1).first().map_or(1, |&b| u16::from(b) + 1),
                instructions: u32::from(op >> 2),
            },
            _ => Op::Overrun,
        })
    })
}

/// The ops that write `ops`, the inverse of [`ops`] (for the seed corpus).
pub fn write_ops(ops: &[Op<'_>]) -> Vec<u8> {
    let mut out = Vec::new();
    for op in ops {
        match *op {
            Op::Raw(bytes) => {
                for chunk in bytes.chunks(255) {
                    out.extend([0, chunk.len() as u8]);
                    out.extend_from_slice(chunk);
                }
            }
            Op::Framed(body) => {
                assert!(body.len() <= MAX_BODY, "a body of {} bytes", body.len());
                out.push(1);
                out.extend((body.len() as u16).to_le_bytes());
                out.extend_from_slice(body);
            }
            Op::Tick {
                ticks,
                instructions,
            } => {
                assert!((1..=256).contains(&ticks) && instructions < 64);
                out.extend([2 | (instructions as u8) << 2, (ticks - 1) as u8]);
            }
            Op::Overrun => out.push(3),
        }
    }
    out
}

/// `body` framed as pil frames a message: its CRC-32 appended, COBS-encoded, a zero at the end.
pub fn frame(body: &[u8]) -> Vec<u8> {
    let mut raw = body.to_vec();
    raw.extend(CRC.checksum(body).to_le_bytes());
    let mut out = vec![0; cobs::max_encoding_length(raw.len()) + 1];
    let n = cobs::encode(&raw, &mut out);
    out.truncate(n);
    out.push(0);
    out
}

/// The bytes `op` puts on the line (none for the timer's ops).
pub fn line_bytes(op: Op<'_>) -> std::borrow::Cow<'_, [u8]> {
    match op {
        Op::Raw(bytes) => bytes.into(),
        Op::Framed(body) => frame(body).into(),
        Op::Tick { .. } | Op::Overrun => (&[][..]).into(),
    }
}

/// The shipped scenario files by name, as the targets' in-memory folder.
pub const SCENARIOS: [(&str, &str); 4] = [
    ("paper.toml", include_str!("../../scenarios/paper.toml")),
    (
        "paper-chain-rule.toml",
        include_str!("../../scenarios/paper-chain-rule.toml"),
    ),
    (
        "paper-lossy-network.toml",
        include_str!("../../scenarios/paper-lossy-network.toml"),
    ),
    (
        "paper-standard.toml",
        include_str!("../../scenarios/paper-standard.toml"),
    ),
];

/// Reads `path` from a folder that holds the shipped scenarios and nothing else, whatever its
/// folders say (`../paper.toml` is `paper.toml`): the shipped sweeps' bases resolve, and no
/// target ever opens a file.
pub fn read_scenario(path: &Path) -> Result<String, gate::ReadError> {
    let name = path.file_name().and_then(|n| n.to_str());
    SCENARIOS
        .iter()
        .find(|(file, _)| Some(*file) == name)
        .map(|(_, text)| text.to_string())
        .ok_or_else(|| gate::ReadError::Io(std::io::ErrorKind::NotFound.into()))
}

/// The sweep `sweep_shard`'s inputs are shards of: two grid points of three draws, both
/// controllers (12 runs, 6 samples), over the built-in paper scenario, 0.1 s each.
pub const SHARD_SWEEP: &str = r#"
name = "fuzz-shards"
samples = 3
seed = 7
duration = 0.1
controllers = ["paper", "baseline"]

[[vary]]
field = "agents.*.theta_k0"
uniform = [1.0, 3.0]

[[grid]]
field = "gains.k3"
factors = [1.0, 2.0]
"#;

/// An input of `sweep_shard`: a shard's manifest (text), a 0 byte, its rows file.
pub fn split_shard_input(data: &[u8]) -> (&[u8], &[u8]) {
    match data.iter().position(|&b| b == 0) {
        Some(at) => (&data[..at], &data[at + 1..]),
        None => (data, &[]),
    }
}

#[cfg(test)]
mod seeds;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ops_read_back_what_write_ops_wrote() {
        let body = [7u8; 300];
        let written = [
            Op::Framed(&body),
            Op::Tick {
                ticks: 256,
                instructions: 63,
            },
            Op::Raw(&[1, 2, 0]),
            Op::Overrun,
            Op::Tick {
                ticks: 1,
                instructions: 0,
            },
        ];
        assert_eq!(ops(&write_ops(&written)).collect::<Vec<_>>(), written);
    }

    #[test]
    fn a_framed_body_decodes_as_pil_decodes_it() {
        let mut out = [0u8; pil::MAX_FRAME];
        let msg = pil::ToTarget::<f32>::Hello {
            version: pil::VERSION,
        };
        let len = pil::encode(&msg, &mut out).unwrap();
        let mut body = out[..len - 1].to_vec();
        let n = cobs::decode_in_place(&mut body).unwrap();
        assert_eq!(frame(&body[..n - 4]), &out[..len]);
    }
}
