//! Wire types and the small vocabulary that the controller core and the host both use.
//!
//! Every message is plain `#[repr(C)]`, `Copy` data with fixed-size arrays, so it can cross an
//! in-process hand-over or a shared-memory transport unchanged. Messages are generic over the
//! float type `F` ([`WireFloat`]: `f64` on the host, `f32` on a microcontroller); the
//! shared-memory transport carries the `f64` instances.
//!
//! What the compiler proves of every message (zerocopy's derives, and [`layout`] where they
//! cannot reach):
//! - any bytes are a value (`FromBytes`): no `bool`, enum, reference or non-zero type, so a
//!   reader of shared memory that another process writes never holds an invalid value. A value
//!   is not a valid message: the reader's gate checks ids, flags and floats (docs/HIL.md).
//! - no padding: every byte is a field, and what would be padding is a `reserved` field written
//!   zero, so no uninitialised (stack) bytes are copied into shared memory.
//! - no interior mutability (`Immutable`) and a known layout (`KnownLayout`).
//!
//! Vectors are `[F; 2]`: both the joint space and the task space of the arms are two-dimensional.
//!
//! ```
//! use shared::{AgentId, Measurement};
//! use zerocopy::FromBytes;
//!
//! // The float type is the message's: an f32 one, as a microcontroller sends it, is smaller.
//! assert_eq!(size_of::<Measurement<f64>>(), 72);
//! assert_eq!(size_of::<Measurement<f32>>(), 40);
//!
//! // Whatever another process wrote, the bytes are a `Measurement`; whether it is one for
//! // this agent is the reader's check, on the fields (ids are numbered from 1, so 0 is none).
//! let written = [0u8; 72];
//! let m = Measurement::<f64>::read_from_bytes(&written).unwrap();
//! assert_eq!(AgentId::new(m.agent.get()), None);
//! ```
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]

use core::fmt;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

pub mod layout;

#[cfg(feature = "iceoryx2")]
mod zero_copy;

/// Largest number of dynamic parameters any parameterization uses (`standard`, a1..a5).
pub const MAX_DYN_PARAMS: usize = 5;

/// The time of tick `k` (negative: before the run) for a controller period `period`, s:
/// t = k·h, the one way every part of the project turns a tick into a time (the same bits
/// wherever it is computed).
#[inline]
pub fn tick_time(k: i64, period: f64) -> f64 {
    k as f64 * period
}

/// Largest number of neighbours of one agent that a message can carry (and the host's
/// controllers accept).
pub const MAX_NEIGHBOURS: usize = 16;

mod sealed {
    /// Only this crate names the floats a message may carry.
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// The float types a message can carry: `f64` (the host, shared memory) and `f32` (a
/// microcontroller). Sealed, because a message's layout is proven free of padding
/// ([`layout`]) for exactly these two.
///
/// zerocopy's traits are not supertraits: the core's generic code would then find two
/// `F::zero()` (zerocopy's `FromZeros::zero` besides `num_traits::Zero::zero`). The derives ask
/// them of each field's type instead, and both floats have them.
pub trait WireFloat:
    sealed::Sealed + Copy + PartialEq + fmt::Debug + Send + Sync + 'static
{
    /// `size_of::<Self>() - 2` reserved bytes, always zero: what fills a float-sized slot after
    /// a two-byte field (an agent id, two counts), where the compiler would put padding.
    type Reserved: FromBytes
        + IntoBytes
        + KnownLayout
        + Immutable
        + Copy
        + Default
        + PartialEq
        + fmt::Debug
        + Send
        + Sync
        + 'static;
}

impl WireFloat for f32 {
    type Reserved = [u8; 2];
}

impl WireFloat for f64 {
    type Reserved = [u8; 6];
}

/// An agent's number as the paper writes it: 1-based, `1..=N`.
///
/// Invariant: an id the program makes is at least 1. [`AgentId::new`] and the readers of files
/// and serial frames enforce it; use [`AgentId::index`] for 0-based indexing into per-agent
/// arrays. An id read from shared memory (`FromBytes`: any `u16`) may be 0 or past the run's
/// agents: a receiver compares it as a number with the one it expects, or makes it again with
/// [`AgentId::new`] and checks the range, before it believes it.
#[derive(
    Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, FromBytes, IntoBytes, KnownLayout, Immutable,
)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(into = "u16", try_from = "u16")
)]
#[repr(transparent)]
pub struct AgentId(u16);

/// Agent number 0 does not exist: what reading one from a file or a link says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ZeroAgentId;

impl fmt::Display for ZeroAgentId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("agent numbers start at 1")
    }
}

impl core::error::Error for ZeroAgentId {}

impl TryFrom<u16> for AgentId {
    type Error = ZeroAgentId;

    fn try_from(n: u16) -> Result<Self, ZeroAgentId> {
        Self::new(n).ok_or(ZeroAgentId)
    }
}

impl From<AgentId> for u16 {
    fn from(a: AgentId) -> u16 {
        a.0
    }
}

impl AgentId {
    /// The agent numbered `n` (1-based); `None` for 0.
    pub const fn new(n: u16) -> Option<Self> {
        if n == 0 {
            None
        } else {
            Some(Self(n))
        }
    }

    /// The agent at 0-based position `index` in a list of agents.
    ///
    /// # Panics
    /// If `index + 1` does not fit in a `u16` (more than 65,535 agents).
    pub fn from_index(index: usize) -> Self {
        let n = u16::try_from(index + 1).expect("agent index fits in u16");
        Self(n)
    }

    /// The paper's 1-based number.
    pub const fn get(self) -> u16 {
        self.0
    }

    /// 0-based position in per-agent arrays. An id of 0 (only bytes can make one) has the
    /// index `usize::MAX`, past every array.
    pub const fn index(self) -> usize {
        (self.0 as usize).wrapping_sub(1)
    }

    /// Agents 1..=n in order.
    ///
    /// # Panics
    /// As [`AgentId::from_index`], if `n` exceeds 65,535.
    pub fn all(n: usize) -> impl Iterator<Item = Self> {
        (0..n).map(Self::from_index)
    }
}

/// The number alone, as the paper writes it (lists of agents read `[2, 3, 4]`).
impl fmt::Debug for AgentId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl fmt::Display for AgentId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// What an agent reads from its arm at tick `tick` (time `t = tick · h`).
#[derive(Clone, Copy, Debug, PartialEq, FromBytes, KnownLayout, Immutable)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
pub struct Measurement<F: WireFloat> {
    /// Controller tick number k (t = k h).
    pub tick: u64,
    /// Time of the tick, s.
    pub t: F,
    /// Joint angles q, rad.
    pub q: [F; 2],
    /// Joint rates q̇, rad/s.
    pub q_dot: [F; 2],
    /// Task-space (tool-tip) position x in the arm's base frame, m. No task velocity is measured.
    pub x: [F; 2],
    /// The agent this measurement is for.
    pub agent: AgentId,
    /// Zero; keeps the layout free of padding (not serialized).
    #[cfg_attr(feature = "serde", serde(skip))]
    pub reserved: F::Reserved,
}

/// What agent `from` publishes every tick for its neighbours (docs/SPEC.md §4), and what the network
/// later delivers to them, delayed.
#[derive(Clone, Copy, Debug, PartialEq, FromBytes, KnownLayout, Immutable)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
pub struct NeighbourSample<F: WireFloat> {
    /// The tick at which the sample was sent; negative for the virtual samples of the
    /// prehistory (docs/SPEC.md §5: before `from` sent anything that old it counts as at rest).
    pub sent_tick: i64,
    /// Send time s = sent_tick · h, s.
    pub sent_t: F,
    /// Estimated tracking error Δx̂ = x̂ − x_d at the send time, m.
    pub dxh: [F; 2],
    /// Its rate Δx̂̇ = x̂̇ − ẋ_d at the send time (from the observer), m/s.
    pub dxh_dot: [F; 2],
    /// The sender.
    pub from: AgentId,
    /// Zero; keeps the layout free of padding (not serialized).
    #[cfg_attr(feature = "serde", serde(skip))]
    pub reserved: F::Reserved,
}

/// The torque an agent commands for the tick starting at `tick` (held over one period).
#[derive(Clone, Copy, Debug, PartialEq, FromBytes, KnownLayout, Immutable)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
pub struct Command<F: WireFloat> {
    /// The tick this torque belongs to.
    pub tick: u64,
    /// Joint torques τ, N m.
    pub tau: [F; 2],
    /// The commanding agent.
    pub agent: AgentId,
    /// Zero; keeps the layout free of padding up to the `u64`'s alignment, for either float
    /// (not serialized).
    #[cfg_attr(feature = "serde", serde(skip))]
    pub reserved: [u8; 6],
}

/// The controller's internal quantities at a tick, before that tick's state update: what the
/// host records beside the plant's own state.
#[derive(Clone, Copy, Debug, PartialEq, FromBytes, KnownLayout, Immutable)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
pub struct Telemetry<F: WireFloat> {
    /// Observer state x̂, m.
    pub xh: [F; 2],
    /// Kinematic estimate θ̂k.
    pub theta_k: [F; 2],
    /// Dynamic estimate θ̂d; entries past `n_theta_d` are zero.
    pub theta_d: [F; MAX_DYN_PARAMS],
    /// Sliding vector S = q̇ − q̇_r, rad/s.
    pub s: [F; 2],
    /// How many entries of `theta_d` are in use (2 for `masses`, 5 or 3 for `standard`).
    pub n_theta_d: u8,
    /// 1 when this tick's update of θ̂k was projected back into its box, else 0.
    pub projected: u8,
    /// Zero; keeps the layout free of padding (not serialized).
    #[cfg_attr(feature = "serde", serde(skip))]
    pub reserved: F::Reserved,
}

impl<F: WireFloat> Telemetry<F> {
    /// The used part of θ̂d.
    pub fn theta_d(&self) -> &[F] {
        &self.theta_d[..usize::from(self.n_theta_d)]
    }
}

impl<F: WireFloat> Measurement<F> {
    /// The same measurement in another float type (`f64` on the wire, `f32` on a board).
    pub fn map<G: WireFloat>(&self, f: impl Fn(F) -> G) -> Measurement<G> {
        Measurement {
            tick: self.tick,
            t: f(self.t),
            q: self.q.map(&f),
            q_dot: self.q_dot.map(&f),
            x: self.x.map(&f),
            agent: self.agent,
            reserved: Default::default(),
        }
    }
}

impl<F: WireFloat> NeighbourSample<F> {
    /// The same sample in another float type.
    pub fn map<G: WireFloat>(&self, f: impl Fn(F) -> G) -> NeighbourSample<G> {
        NeighbourSample {
            sent_tick: self.sent_tick,
            sent_t: f(self.sent_t),
            dxh: self.dxh.map(&f),
            dxh_dot: self.dxh_dot.map(&f),
            from: self.from,
            reserved: Default::default(),
        }
    }
}

impl<F: WireFloat> StepOutput<F> {
    /// The same output in another float type.
    pub fn map<G: WireFloat>(&self, f: impl Fn(F) -> G) -> StepOutput<G> {
        let (c, t) = (&self.command, &self.telemetry);
        StepOutput {
            command: Command {
                tick: c.tick,
                tau: c.tau.map(&f),
                agent: c.agent,
                reserved: Default::default(),
            },
            sample: self.sample.map(&f),
            telemetry: Telemetry {
                xh: t.xh.map(&f),
                theta_k: t.theta_k.map(&f),
                theta_d: t.theta_d.map(&f),
                s: t.s.map(&f),
                n_theta_d: t.n_theta_d,
                projected: t.projected,
                reserved: Default::default(),
            },
        }
    }
}

/// Everything one controller tick produces: the single way out of the core's `step`.
#[derive(Clone, Copy, Debug, PartialEq, FromBytes, KnownLayout, Immutable)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
pub struct StepOutput<F: WireFloat> {
    /// Torque for the plant.
    pub command: Command<F>,
    /// Own sample for the neighbours.
    pub sample: NeighbourSample<F>,
    /// Internal quantities for recording.
    pub telemetry: Telemetry<F>,
}

/// Fault flags an agent or the host raises for one tick: [`AgentStatus::faults`], the CSV's
/// `fault{i}` columns (as the number [`Faults::bits`]) and the summary's per-agent log.
///
/// A plain `u32` newtype with bitflags' methods (its `impl` form), not a type the `bitflags!`
/// macro defines: only so can it derive zerocopy's traits. Any bits are a value, as they were
/// already ([`Faults::from_bits_retain`]); a reader that takes flags from another process
/// refuses the bits no flag has ([`Faults::from_bits`]), as the host's inspection of an
/// output does.
#[derive(
    Clone, Copy, Default, PartialEq, Eq, Hash, FromBytes, IntoBytes, KnownLayout, Immutable,
)]
#[repr(transparent)]
pub struct Faults(u32);

bitflags::bitflags! {
    impl Faults: u32 {
        /// The measurement had a NaN or infinity: the tick was refused, the torque held.
        const NON_FINITE_MEASUREMENT = 1 << 0;
        /// The measurement was addressed to another agent: refused, torque held.
        const WRONG_AGENT = 1 << 1;
        /// A delivered neighbour sample was malformed (count, sender or value): refused, held.
        const BAD_NEIGHBOUR_SAMPLE = 1 << 2;
        /// Ĵ was singular: refused, held.
        const SINGULAR_JACOBIAN = 1 << 3;
        /// The host lost the agent (timeout or dead process) and applied its safe torque.
        const LOST = 1 << 4;
        /// The agent was restarted and rejoined with fresh estimates.
        const RESTARTED = 1 << 5;
        /// Real-time mode: no output by the collection deadline; the previous torque is held and
        /// no sample is sent this tick.
        const LATE = 1 << 6;
        /// The agent has no controller: it could not be built from the scenario and its first
        /// measurement (a configuration error); zero torque is held.
        const NO_CONTROLLER = 1 << 7;
        /// The host refused the agent's output (a wrong sender, tick or parameter count, a
        /// non-finite value, flags only the host may raise): the previous torque is held and no
        /// sample is sent this tick.
        const BAD_OUTPUT = 1 << 8;
        /// The measurement was finite but beyond the scenario's plausible bounds (a position
        /// outside any reach, an absurd joint rate): refused, torque held.
        const IMPLAUSIBLE_MEASUREMENT = 1 << 9;
        /// The law's torque, own sample or advanced estimates came out non-finite from inputs
        /// within their bounds (absurd scenario parameters): refused, estimates kept, torque held.
        const DIVERGED = 1 << 10;
    }
}

/// As `bitflags!` types print: `Faults(LOST | LATE)`, `Faults(0x0)` when empty, unknown bits in
/// hex.
impl fmt::Debug for Faults {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Faults(")?;
        if self.is_empty() {
            f.write_str("0x0")?;
        } else {
            bitflags::parser::to_writer(self, &mut *f)?;
        }
        f.write_str(")")
    }
}

/// In reports the flags are the number [`Faults::bits`], as in the CSV.
#[cfg(feature = "serde")]
impl serde::Serialize for Faults {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u32(self.bits())
    }
}

/// Read back from the number; a bit no flag has is refused, not dropped.
#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for Faults {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let bits = <u32 as serde::Deserialize>::deserialize(d)?;
        Self::from_bits(bits).ok_or_else(|| {
            serde::de::Error::invalid_value(
                serde::de::Unexpected::Unsigned(bits.into()),
                &"fault flags",
            )
        })
    }
}

impl Faults {
    /// The faults only the host raises; an agent that reports one is not believed.
    pub const HOST_ONLY: Self = Self::LOST.union(Self::LATE).union(Self::BAD_OUTPUT);

    /// Whether the agent's sample of this tick is valid for its neighbours: healthy, or only
    /// just restarted.
    pub fn publishes(self) -> bool {
        self.difference(Self::RESTARTED).is_empty()
    }
}

/// Which host session a message belongs to: the run's random token (drawn by the host when the
/// run starts) and the agent's incarnation (0 for its first process, +1 for each restart). The
/// host refuses an output of another session, so a stale or foreign process is never believed.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable,
)]
#[repr(C)]
pub struct Session {
    /// The run's token.
    pub token: u64,
    /// The agent's incarnation.
    pub incarnation: u32,
    /// Keeps the layout free of implicit padding.
    pub reserved: u32,
}

/// What an agent process says once when it starts, before it opens its ports: who it is. The
/// host keeps the first process of each agent and session it hears of and records any other (a
/// duplicate started by hand, a stale or foreign process) as refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct Announce {
    /// The agent it means to be.
    pub agent: AgentId,
    /// Keeps the layout free of implicit padding.
    pub reserved: u16,
    /// Its process id.
    pub pid: u32,
    /// The session it was started for.
    pub session: Session,
    /// What it runs (the host's digest of scenario, controller and float type): a process of
    /// another scenario is refused before it can be taken for the agent.
    pub run_digest: u64,
}

/// What the host sends one agent per tick: the measurement and the delivered samples.
#[derive(Clone, Copy, Debug, PartialEq, FromBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct AgentInput<F: WireFloat> {
    /// The measurement of this tick.
    pub measurement: Measurement<F>,
    /// Delivered samples, one per link in link order; entries past `n_samples` are unused.
    pub samples: [NeighbourSample<F>; MAX_NEIGHBOURS],
    /// How many entries of `samples` are in use.
    pub n_samples: u32,
    /// Non-zero: the run is over, the agent should exit.
    pub stop: u32,
    /// Host clock (CLOCK_MONOTONIC, ns) when this input was published.
    pub sent_ns: u64,
    /// Start of the run on the host clock (CLOCK_MONOTONIC, ns): tick k is due at
    /// `epoch_ns + k · period` in real-time mode.
    pub epoch_ns: u64,
    /// The session this input belongs to.
    pub session: Session,
    /// The digest of what the host runs (scenario, controller, float type): an agent that
    /// runs another refuses to step.
    pub run_digest: u64,
}

impl<F: WireFloat> AgentInput<F> {
    /// The samples in use.
    pub fn samples(&self) -> &[NeighbourSample<F>] {
        let n = (self.n_samples as usize).min(MAX_NEIGHBOURS);
        &self.samples[..n]
    }
}

/// An agent's health and timing, sent with every output.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable,
)]
#[repr(C)]
pub struct AgentStatus {
    /// Outputs sent so far (1 for the first).
    pub sequence: u64,
    /// Faults raised at this tick.
    pub faults: Faults,
    /// Ticks refused so far.
    pub refused: u32,
    /// The agent's process id (as its announcement said): outputs of a second process for the
    /// same agent, where one can reach the same topic, are told apart by it.
    pub pid: u32,
    /// Keeps the layout free of implicit padding.
    pub reserved: u32,
    /// Time spent in the core's `step`, ns.
    pub step_ns: u64,
    /// Wake-up lateness against the agent's own deadline (real-time mode), ns.
    pub lateness_ns: u64,
    /// Heap allocations in the agent's own loop code since start-up, transport excluded
    /// (expected 0).
    pub allocations: u64,
    /// Heap allocations inside iceoryx2 calls since start-up: publishing (iceoryx2 0.10
    /// allocates one reference-counted state per loaned sample) and the host-liveness check
    /// (only after the host has been silent for a while).
    pub transport_allocations: u64,
    /// The answered input's `sent_ns` (host clock, ns).
    pub input_sent_ns: u64,
    /// When this output was published (CLOCK_MONOTONIC, ns).
    pub sent_ns: u64,
    /// Inputs read again that were not newer than the last one taken, refused (a blackboard can
    /// hand a reader the same value twice; docs/HIL.md).
    pub stale_inputs: u64,
    /// The digest of what the agent runs (scenario, controller, float type): the host refuses
    /// another than its own.
    pub run_digest: u64,
    /// The session of the agent process (echoed from its command line).
    pub session: Session,
    /// The firmware's figures when the agent's controller runs on a (simulated)
    /// microcontroller; all zero for a controller process.
    pub firmware: FirmwareStatus,
    /// What the agent's neighbour data did when it came peer to peer; all zero when the host
    /// delivered it.
    pub peer: PeerStatus,
}

/// A neighbour sample sent peer to peer (`--neighbours peer`): the sample, when it was sent and
/// by which session.
#[derive(Clone, Copy, Debug, PartialEq, FromBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct PeerSample<F: WireFloat> {
    /// The sample (send tick and time, Δx̂, Δx̂̇, sender).
    pub sample: NeighbourSample<F>,
    /// When it was published, on the host's clock (CLOCK_MONOTONIC, ns).
    pub sent_ns: u64,
    /// The sender's session: a receiver believes only its own run's token.
    pub session: Session,
    /// The sender's process id: a receiver keeps to the first process it hears on a topic (a
    /// second process for the same agent could publish there too).
    pub pid: u32,
    /// Keeps the layout free of implicit padding.
    pub reserved: u32,
}

/// What an agent that reads its neighbours' samples itself (peer to peer) reports per output.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable,
)]
#[repr(C)]
pub struct PeerStatus {
    /// 1 when the neighbour data came peer to peer, else 0.
    pub present: u32,
    /// Peer samples received since the previous output.
    pub received: u32,
    /// Peer samples refused so far (another session, another sender, a tick, time or value out
    /// of bounds).
    pub refused: u32,
    /// Keeps the layout free of implicit padding.
    pub reserved: u32,
    /// Largest transit (the sender's publishing → the receiver's step that took it, host
    /// clock) of the samples received since the previous output, ns.
    pub transit_max_ns: u64,
    /// Per link, in link order: how many ticks the delivered sample lags the one the
    /// scenario's delay asks for (on an impaired edge: the newest that had arrived), 0 when it
    /// was there in time: the real network's own share of the sample's age, on top of the
    /// scenario's delay (a sender that sent nothing since counts too).
    pub shortfall_ticks: [u32; MAX_NEIGHBOURS],
}

/// What an agent whose controller is firmware behind a serial link reports with each output.
/// Counters are totals since the firmware booted.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable,
)]
#[repr(C)]
pub struct FirmwareStatus {
    /// 1 when the controller is firmware, else 0.
    pub present: u32,
    /// Instructions the firmware's step took for this tick (its own SysTick estimate).
    pub step_instructions: u32,
    /// Serial link round trip of this tick: from writing the step's frame to holding its
    /// reply, ns.
    pub link_ns: u64,
    /// Bytes of this tick's two frames on the line.
    pub bytes: u32,
    /// Keeps the layout free of implicit padding.
    pub reserved: u32,
    /// What went wrong on the link and on the target so far.
    pub counters: LinkCounters,
}

/// The counters of a firmware agent's serial link and target, totals since it booted.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable,
)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[repr(C)]
pub struct LinkCounters {
    /// Timer ticks whose interrupt came before the previous tick's work was done.
    pub overruns: u32,
    /// Frames the firmware received and refused (CRC, COBS, decoding, length).
    pub target_frame_errors: u32,
    /// Frames the agent process received from the firmware and refused.
    pub host_frame_errors: u32,
    /// Steps the firmware saw twice (not applied).
    pub duplicates: u32,
    /// Steps after a gap in the sequence numbers.
    pub gaps: u32,
    /// Replies with a sequence number other than the step's (not applied).
    pub stale_replies: u32,
    /// Steps the agent process sent again because no reply came in time.
    pub retransmissions: u32,
    /// Times the firmware went safe (zero torque) after a silent link.
    pub safe_entries: u32,
}

/// What an agent sends back per tick.
#[derive(Clone, Copy, Debug, PartialEq, FromBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct AgentOutput<F: WireFloat> {
    /// Torque, own sample, telemetry. On a refused tick: the held torque and the last sample.
    pub output: StepOutput<F>,
    /// Health and timing.
    pub status: AgentStatus,
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::format;

    #[test]
    fn agent_id_zero_is_rejected() {
        assert_eq!(AgentId::new(0), None);
    }

    /// Any bytes are a message; what is not a valid one is the reader's to refuse.
    #[test]
    fn any_bytes_are_a_message_and_its_readers_check_it() {
        let o = AgentOutput::<f64>::read_from_bytes(&[0xff; 432]).unwrap();
        assert!(o.output.command.tau[0].is_nan());
        assert_eq!(Faults::from_bits(o.status.faults.bits()), None);
        let zero = AgentId::read_from_bytes(&[0, 0]).unwrap();
        assert_eq!(AgentId::new(zero.get()), None);
        assert_eq!(zero.index(), usize::MAX, "past every array");
    }

    #[test]
    fn faults_print_as_bitflags_types_do() {
        let f = Faults::LOST | Faults::LATE;
        assert_eq!(format!("{f:?}"), "Faults(LOST | LATE)");
        assert_eq!(format!("{:?}", Faults::empty()), "Faults(0x0)");
        let unknown = Faults::RESTARTED | Faults::from_bits_retain(1 << 20);
        assert_eq!(format!("{unknown:?}"), "Faults(RESTARTED | 0x100000)");
    }

    #[test]
    fn agent_id_index_round_trips() {
        for i in 0..100 {
            let id = AgentId::from_index(i);
            assert_eq!(id.index(), i);
            assert_eq!(AgentId::new(id.get()), Some(id));
        }
    }

    #[test]
    fn map_round_trips_through_another_float_type() {
        let id = AgentId::from_index(0);
        let m = Measurement {
            tick: 3,
            t: 0.5,
            q: [0.25, -1.0],
            q_dot: [2.0, 0.125],
            x: [0.75, 0.5],
            agent: id,
            reserved: Default::default(),
        };
        assert_eq!(m.map(|x| x as f32).map(f64::from), m);
        let s = NeighbourSample {
            sent_tick: -2,
            sent_t: -0.002,
            dxh: [0.5, 0.25],
            dxh_dot: [1.0, -1.0],
            from: id,
            reserved: Default::default(),
        };
        assert_eq!(s.map(|x| x as f32).map(|x| x as f64).sent_tick, -2);
    }

    #[test]
    fn telemetry_exposes_only_used_parameters() {
        let t = Telemetry {
            xh: [0.0; 2],
            theta_k: [0.0; 2],
            theta_d: [1.0, 2.0, 0.0, 0.0, 0.0],
            s: [0.0; 2],
            n_theta_d: 2,
            projected: 0,
            reserved: Default::default(),
        };
        assert_eq!(t.theta_d(), &[1.0, 2.0]);
    }
}
