//! The processor-in-the-loop link: the messages between the host and the controller firmware over
//! a serial line, how they are framed and checked, and the target's side of the conversation.
//!
//! A frame is a postcard-encoded message followed by its CRC-32 (ISO-HDLC, little-endian), COBS-
//! encoded and ended by a zero byte, so a receiver that loses bytes finds the next frame at the
//! next zero. Nothing allocates: frames are encoded into and decoded from fixed buffers of
//! [`MAX_FRAME`] bytes. The conversation (docs/PORTING.md):
//! 1. host → [`ToTarget::Hello`], target → [`FromTarget::Hello`] (versions must match; a hello
//!    starts a new session);
//! 2. host → [`ToTarget::Setup`] (the agent's configuration and initial state, in the float type
//!    the target computes in, which its hello names), target → [`FromTarget::Ready`] or
//!    [`FromTarget::Refused`];
//! 3. per tick: host → [`ToTarget::Step`] (sequence number, measurement, delivered samples),
//!    target → [`FromTarget::Reply`] at its next timer tick (output or refusal, and its status).
//!
//! Every message is generic over that float `F` (`f32` on a Cortex-M4F, `f64` on a Cortex-M7's
//! double-precision FPU): the hello carries no float, so the host reads the target's before it
//! sends one. [`Target`] is the firmware's side, target-independent so that it is tested on the
//! host.
//!
//! # A frame's round trip
//!
//! What one end [`encode`]s, the other's [`Decoder`] gives back byte by byte, and a frame with a
//! corrupted byte is refused (its COBS or its CRC does not check), never decoded as a message:
//!
//! ```
//! use pil::{encode, Decoder, FrameError, ToTarget, MAX_FRAME, VERSION};
//!
//! let mut frame = [0u8; MAX_FRAME];
//! let n = encode(&ToTarget::<f32>::Hello { version: VERSION }, &mut frame).unwrap();
//! assert_eq!(frame[n - 1], 0, "a frame ends at its zero byte");
//!
//! let mut rx = Decoder::default();
//! let got: Vec<_> = frame[..n].iter().filter_map(|&b| rx.push::<ToTarget<f32>>(b)).collect();
//! assert!(matches!(got[..], [Ok(ToTarget::Hello { version: VERSION })]));
//!
//! frame[1] ^= 0x40; // one bit flipped on the line
//! let got: Vec<_> = frame[..n].iter().filter_map(|&b| rx.push::<ToTarget<f32>>(b)).collect();
//! assert!(matches!(got[..], [Err(FrameError::Cobs | FrameError::Crc)]), "{got:?}");
//! ```
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod target;

pub use target::{StepResult, Target, SAFE_AFTER_TICKS};

use controller::agent::State;
use controller::nalgebra::{SVector, Vector2};
use controller::{
    Agent, AgentConfig, ConfigError, Form, Gains, KinematicBox, Link, Masses, Plausible, Real,
    Ticked, TwoLink,
};
use serde::{Deserialize, Serialize};
use shared::{AgentId, Faults, Measurement, NeighbourSample, StepOutput, MAX_NEIGHBOURS};

/// The protocol's version: both ends must speak the same.
pub const VERSION: u16 = 3;

/// The line rate of a board's UART, baud (8N1, no flow control): the board's firmware and the
/// host's serial port are both set to it.
pub const BAUD: u32 = 921_600;

/// Largest frame on the line, delimiter included (a step with [`MAX_NEIGHBOURS`] samples is
/// 404 bytes in f32, 752 in f64: `the_largest_step_fits_a_frame`).
pub const MAX_FRAME: usize = 1024;

/// Largest message before framing.
const MAX_MESSAGE: usize = MAX_FRAME - MAX_FRAME / 254 - 1 - 4 - 1;

/// The CRC of a frame.
const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// A float the link carries (`f32`, `f64`): one the core computes in, with its wire form.
pub trait Float: Real + Serialize + serde::de::DeserializeOwned {}

impl<F: Real + Serialize + serde::de::DeserializeOwned> Float for F {}

/// The controller the firmware runs: `masses`, in `F`, up to `N` neighbours.
pub type Core<F, const N: usize> = Agent<F, Masses<F>, Ticked<F>, 2, N>;

/// What the host sends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ToTarget<F: Real> {
    /// The first frame: the host's protocol version.
    Hello {
        /// [`VERSION`].
        version: u16,
    },
    /// The agent to run.
    Setup(Setup<F>),
    /// One tick's inputs.
    Step(Step<F>),
}

/// One tick's inputs for the target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Step<F: Real> {
    /// 1 for the first step after the set-up, then one more each tick.
    pub seq: u32,
    /// The measurement.
    pub measurement: Measurement<F>,
    /// The delivered neighbour samples, in link order.
    pub samples: heapless::Vec<NeighbourSample<F>, MAX_NEIGHBOURS>,
}

/// An agent's configuration and initial state in the float type the target computes in: the
/// host rounds them exactly as it does for its own controllers of that type, so both run the
/// same bits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Setup<F: Real> {
    /// The agent.
    pub id: AgentId,
    /// The known geometry.
    pub arm: TwoLink<F>,
    /// x_d.
    pub trajectory: Ticked<F>,
    /// The gains.
    pub gains: Gains<F>,
    /// The form of (15).
    pub form: Form,
    /// h, s.
    pub period: F,
    /// Smallest |det Ĵ| inverted.
    pub min_det: F,
    /// Input bounds.
    pub plausible: Plausible<F>,
    /// θ̂k's box, if any.
    pub theta_k_box: Option<KinematicBox<F>>,
    /// The chain-rule form's ḋ filter weight ([`controller::AgentConfig::d_dot_gain`]).
    pub d_dot_gain: F,
    /// The incoming links.
    pub links: heapless::Vec<Link<F>, MAX_NEIGHBOURS>,
    /// x̂(0), θ̂k(0), θ̂d(0).
    pub xh0: [F; 2],
    /// θ̂k(0).
    pub theta_k0: [F; 2],
    /// θ̂d(0) (`masses`: m1, m2).
    pub theta_d0: [F; 2],
}

impl<F: Real> Setup<F> {
    /// The set-up that rebuilds `agent` exactly.
    pub fn of<const N: usize>(agent: &Core<F, N>) -> Self {
        let (c, st) = (agent.config(), agent.state());
        Self {
            id: c.id,
            arm: *c.model.arm(),
            trajectory: c.trajectory,
            gains: c.gains,
            form: c.form,
            period: c.period,
            min_det: c.min_det,
            plausible: c.plausible,
            theta_k_box: c.theta_k_box,
            d_dot_gain: c.d_dot_gain,
            // Cannot overflow: an agent has at most N <= MAX_NEIGHBOURS links.
            links: agent.links().copied().take(MAX_NEIGHBOURS).collect(),
            xh0: st.xh.into(),
            theta_k0: st.theta_k.into(),
            theta_d0: st.theta_d.into(),
        }
    }

    /// The agent it describes, checked as every agent is ([`Agent::new`]).
    pub fn agent<const N: usize>(&self) -> Result<Core<F, N>, ConfigError> {
        let config = AgentConfig {
            id: self.id,
            model: Masses::new(self.arm),
            trajectory: self.trajectory,
            gains: self.gains,
            form: self.form,
            period: self.period,
            min_det: self.min_det,
            plausible: self.plausible,
            theta_k_box: self.theta_k_box,
            d_dot_gain: self.d_dot_gain,
        };
        let state = State {
            xh: Vector2::from(self.xh0),
            theta_k: Vector2::from(self.theta_k0),
            theta_d: SVector::from(self.theta_d0),
        };
        Agent::new(config, &self.links, state)
    }
}

/// What the target sends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum FromTarget<F: Real> {
    /// The answer to [`ToTarget::Hello`].
    Hello {
        /// [`VERSION`].
        version: u16,
        /// How many neighbours the target's controller can take.
        capacity: u16,
        /// The bytes of the float it computes in (4: f32, 8: f64): every later message's.
        float_bytes: u8,
    },
    /// The set-up was accepted: steps may come.
    Ready,
    /// The set-up was refused (before one, or with a different version, nothing is run).
    Refused(Refusal),
    /// The answer to a step.
    Reply(Reply<F>),
    /// The link was silent for [`SAFE_AFTER_TICKS`] ticks: the target commands zero torque until
    /// the next step arrives.
    Safe {
        /// The target's timer tick when it went safe.
        at_tick: u64,
        /// Ticks since the last good frame.
        silent_ticks: u32,
    },
}

/// Why the target would not run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Refusal {
    /// The host speaks another version.
    Version(u16),
    /// A step or a second set-up came before (or instead of) a valid set-up.
    OutOfOrder,
    /// The core refused the configuration.
    Config,
}

/// The target's answer to step `seq`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reply<F: Real> {
    /// The step's sequence number.
    pub seq: u32,
    /// The core's output, or the faults of a refused tick (the core's state unchanged).
    pub result: Result<StepOutput<F>, Faults>,
    /// The target's counters.
    pub status: TargetStatus,
}

/// The target's own figures, sent with every reply.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TargetStatus {
    /// Instructions the last step took (the firmware's cycle estimate), 0 if not measured.
    pub step_instructions: u32,
    /// Timer ticks whose interrupt came before the previous tick's work was done.
    pub overruns: u32,
    /// Frames that failed their CRC, COBS or decoding, or overflowed the buffer.
    pub frame_errors: u32,
    /// Steps that repeated an earlier sequence number (not applied).
    pub duplicates: u32,
    /// Steps that skipped sequence numbers (a frame lost on the way; applied).
    pub gaps: u32,
    /// Times the target went safe after a silent link.
    pub safe_entries: u32,
}

/// A frame that could not be made or read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// Longer than [`MAX_FRAME`].
    TooLong,
    /// Not valid COBS.
    Cobs,
    /// The CRC did not match: bytes were corrupted.
    Crc,
    /// The CRC matched but the message does not decode (another version, or a bug).
    Decode,
    /// The message did not fit a frame.
    Encode,
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::TooLong => "a frame longer than the link allows",
            Self::Cobs => "a frame that is not valid COBS",
            Self::Crc => "a frame whose CRC does not match (corrupted bytes)",
            Self::Decode => "a frame that does not decode as a message",
            Self::Encode => "a message too long for a frame",
        })
    }
}

impl core::error::Error for FrameError {}

/// Encodes `msg` as one frame into `out`; returns the frame's length (its last byte is the zero
/// delimiter).
pub fn encode<T: Serialize>(msg: &T, out: &mut [u8; MAX_FRAME]) -> Result<usize, FrameError> {
    let mut raw = [0u8; MAX_MESSAGE];
    let n = postcard::to_slice(msg, &mut raw[..MAX_MESSAGE - 4])
        .map_err(|_| FrameError::Encode)?
        .len();
    let crc = CRC.checksum(&raw[..n]).to_le_bytes();
    raw[n..n + 4].copy_from_slice(&crc);
    let len = cobs::encode(&raw[..n + 4], &mut out[..MAX_FRAME - 1]);
    out[len] = 0;
    Ok(len + 1)
}

/// Collects bytes into frames and decodes them.
pub struct Decoder {
    buf: [u8; MAX_FRAME],
    len: usize,
    overflowed: bool,
}

impl Default for Decoder {
    fn default() -> Self {
        Self {
            buf: [0; MAX_FRAME],
            len: 0,
            overflowed: false,
        }
    }
}

impl Decoder {
    /// Takes one byte; at a frame's end, the frame's message or why it is not one.
    pub fn push<T: serde::de::DeserializeOwned>(
        &mut self,
        byte: u8,
    ) -> Option<Result<T, FrameError>> {
        if byte != 0 {
            if self.len == self.buf.len() {
                self.overflowed = true;
            } else {
                self.buf[self.len] = byte;
                self.len += 1;
            }
            return None;
        }
        let (len, overflowed) = (self.len, self.overflowed);
        self.len = 0;
        self.overflowed = false;
        if overflowed {
            return Some(Err(FrameError::TooLong));
        }
        if len == 0 {
            // Back-to-back delimiters: no frame, nothing to count.
            return None;
        }
        Some(decode_frame(&mut self.buf[..len]))
    }
}

/// Decodes one frame's bytes (without the delimiter) in place.
fn decode_frame<T: serde::de::DeserializeOwned>(frame: &mut [u8]) -> Result<T, FrameError> {
    let n = cobs::decode_in_place(frame).map_err(|_| FrameError::Cobs)?;
    if n < 4 {
        return Err(FrameError::Crc);
    }
    let (body, crc) = frame[..n].split_at(n - 4);
    if CRC.checksum(body).to_le_bytes() != crc {
        return Err(FrameError::Crc);
    }
    postcard::from_bytes(body).map_err(|_| FrameError::Decode)
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn step(seq: u32, samples: usize) -> ToTarget<f32> {
        let id = AgentId::from_index(0);
        let sample = NeighbourSample {
            sent_tick: -3,
            sent_t: -3e-3,
            dxh: [1.5e-2, -2.5e-3],
            dxh_dot: [f32::MIN_POSITIVE, -0.0],
            from: AgentId::from_index(1),
            reserved: Default::default(),
        };
        ToTarget::Step(Step {
            seq,
            measurement: Measurement {
                tick: u64::MAX,
                t: 1e9,
                q: [0.1, -2.0],
                q_dot: [3.0, 1e-30],
                x: [0.5, 0.25],
                agent: id,
                reserved: Default::default(),
            },
            samples: core::iter::repeat_n(sample, samples).collect(),
        })
    }

    fn frames(bytes: &[u8]) -> heapless::Vec<Result<ToTarget<f32>, FrameError>, 8> {
        let mut d = Decoder::default();
        bytes.iter().filter_map(|&b| d.push(b)).collect()
    }

    /// `step`'s message in f64 (each value widened exactly).
    fn wide(msg: ToTarget<f32>) -> ToTarget<f64> {
        let ToTarget::Step(s) = msg else {
            unreachable!("a step")
        };
        ToTarget::Step(Step {
            seq: s.seq,
            measurement: s.measurement.map(f64::from),
            samples: s.samples.iter().map(|x| x.map(f64::from)).collect(),
        })
    }

    #[test]
    fn an_f64_frame_decodes_to_its_message_and_never_as_an_f32_one() {
        for n in [0, 3, MAX_NEIGHBOURS] {
            let msg = wide(step(7, n));
            let mut out = [0u8; MAX_FRAME];
            let len = encode(&msg, &mut out).unwrap();
            let mut d = Decoder::default();
            let got: heapless::Vec<_, 2> = out[..len].iter().filter_map(|&b| d.push(b)).collect();
            assert_eq!(got.as_slice(), &[Ok(msg)]);
            // The same bytes read as f32 do not decode to a step of the same values.
            let as_f32 = frames(&out[..len]);
            assert_ne!(as_f32.as_slice(), &[Ok(step(7, n))], "{n} samples");
        }
    }

    #[test]
    fn a_frame_decodes_to_the_message_it_encodes_bit_for_bit() {
        for n in [0, 3, MAX_NEIGHBOURS] {
            let msg = step(7, n);
            let mut out = [0u8; MAX_FRAME];
            let len = encode(&msg, &mut out).unwrap();
            assert_eq!(out[len - 1], 0);
            assert!(
                out[..len - 1].iter().all(|&b| b != 0),
                "COBS leaves no zero inside"
            );
            assert_eq!(frames(&out[..len]).as_slice(), &[Ok(msg)]);
        }
    }

    #[test]
    fn every_single_corrupted_byte_is_caught() {
        let mut out = [0u8; MAX_FRAME];
        let len = encode(&step(1, 3), &mut out).unwrap();
        for i in 0..len - 1 {
            for flip in [0x01u8, 0x80, 0xff] {
                let mut bad = out;
                bad[i] ^= flip;
                // A corrupted byte may become a delimiter and split the frame: every piece
                // must still be refused.
                let got = frames(&bad[..len]);
                assert!(!got.is_empty(), "byte {i} ^ {flip:#x}: nothing decoded");
                assert!(
                    got.iter().all(|f| f.is_err()),
                    "byte {i} ^ {flip:#x} passed: {got:?}"
                );
            }
        }
    }

    #[test]
    fn a_lost_byte_costs_one_frame_and_the_next_frame_is_read() {
        let mut out = [0u8; MAX_FRAME];
        let len = encode(&step(1, 3), &mut out).unwrap();
        let mut line: heapless::Vec<u8, { 2 * MAX_FRAME }> = heapless::Vec::new();
        line.extend_from_slice(&out[..10]).unwrap();
        line.extend_from_slice(&out[11..len]).unwrap();
        line.extend_from_slice(&out[..len]).unwrap();
        let got = frames(&line);
        assert_eq!(got.len(), 2);
        assert!(got[0].is_err());
        assert_eq!(got[1], Ok(step(1, 3)));
    }

    #[test]
    fn an_endless_frame_is_refused_and_the_decoder_recovers() {
        let mut d = Decoder::default();
        for _ in 0..3 * MAX_FRAME {
            assert!(d.push::<ToTarget<f32>>(0x55).is_none());
        }
        assert_eq!(d.push::<ToTarget<f32>>(0), Some(Err(FrameError::TooLong)));
        let mut out = [0u8; MAX_FRAME];
        let len = encode(&step(2, 1), &mut out).unwrap();
        let last = out[..len].iter().filter_map(|&b| d.push(b)).last();
        assert_eq!(last, Some(Ok(step(2, 1))));
    }

    #[test]
    fn the_largest_step_fits_a_frame() {
        let mut out = [0u8; MAX_FRAME];
        let f32_len = encode(&step(u32::MAX, MAX_NEIGHBOURS), &mut out).unwrap();
        let f64_len = encode(&wide(step(u32::MAX, MAX_NEIGHBOURS)), &mut out).unwrap();
        // MAX_FRAME's doc gives these sizes; a frame 10 % short of the bound leaves room for a
        // field more.
        assert_eq!((f32_len, f64_len), (F32_LARGEST_STEP, F64_LARGEST_STEP));
        assert!(f64_len * 11 / 10 <= MAX_FRAME, "{f64_len}");
    }

    /// The largest step's frame in f32, bytes (MAX_FRAME's doc).
    const F32_LARGEST_STEP: usize = 404;
    /// The same in f64.
    const F64_LARGEST_STEP: usize = 752;
}
