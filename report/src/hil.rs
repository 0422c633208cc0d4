//! The hardware-in-the-loop part of the summary: what the host measured and refused.

use serde::Serialize;
use shared::AgentId;
use std::fmt;
use timing::{Spread, Tail};

/// Why the host declared an agent lost.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum LostReason {
    /// Its process exited (or was killed).
    ProcessExited,
    /// Lockstep: no answer within the time-out.
    NoAnswer {
        /// The time-out, ms.
        within_ms: u64,
    },
    /// Realtime: too many consecutive late ticks.
    Late {
        /// Consecutive late ticks.
        ticks: u32,
    },
    /// Its input could not be sent (the transport's error is the event's `error`).
    SendFailed,
}

impl fmt::Display for LostReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ProcessExited => write!(f, "process exited"),
            Self::NoAnswer { within_ms } => write!(f, "no answer within {within_ms} ms"),
            Self::Late { ticks } => write!(f, "{ticks} consecutive ticks late"),
            Self::SendFailed => write!(f, "its input could not be sent"),
        }
    }
}

/// An agent lost during the run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LostEvent {
    /// The agent.
    pub agent: AgentId,
    /// Tick at which it was declared lost.
    pub tick: u64,
    /// Why.
    pub reason: LostReason,
    /// Whether it was restarted and rejoined.
    pub restarted: bool,
    /// The transport's error, for [`LostReason::SendFailed`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// What `summary.json` reports of a hardware-in-the-loop run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct HilSummary {
    /// The run's iceoryx2 prefix name.
    pub run: String,
    /// Attached to external processes.
    pub attached: bool,
    /// What `--rt` achieved (host).
    pub rt: Vec<String>,
    /// How the processes waited for each other.
    pub wait: settings::Wait,
    /// Realtime: what made the agents step (`None` in lockstep).
    pub trigger: Option<settings::Trigger>,
    /// CPUs available to the run, and its processes (host and agents).
    pub cores: usize,
    /// The run's processes: the host and one per agent.
    pub processes: usize,
    /// Allocations in the host's part of the loop (sending, waiting, receiving, checking) from
    /// its second tick on (expected 0).
    pub host_allocations: u64,
    /// Real time: host wake-up lateness against its deadline, stalls excluded.
    pub host_lateness: Tail,
    /// Real time: ticks whose wake-up was more than [`timing::STALL_PERIODS`] periods late.
    pub host_stalls: u64,
    /// Real time: wall time lost in those stalls, s.
    pub host_stall_s: f64,
    /// Real time: agent outputs missing at the collection deadline (stall ticks excluded).
    pub overruns: u64,
    /// Lockstep: from publishing a tick's inputs to holding every agent's output.
    pub tick_round_trip: Tail,
    /// Host publishes input → agent publishes output (both CLOCK_MONOTONIC).
    pub input_to_output: Tail,
    /// Time inside the core's `step`, per agent output.
    pub step: Tail,
    /// Real time: agents' wake-up lateness against their own deadlines.
    pub agent_lateness: Tail,
    /// Agents lost.
    pub lost: Vec<LostEvent>,
    /// Per agent, outputs the host refused ([`BadOutput`]).
    pub rejected_outputs: Vec<u64>,
    /// Per agent, outputs the host checked and believed: 0 for an agent that never controlled
    /// its arm (the run then exits non-zero).
    pub believed_outputs: Vec<u64>,
    /// Outputs the host read again that were not newer than the last one it took, refused
    /// (a blackboard can hand a reader the same value twice; docs/HIL.md).
    pub stale_outputs: u64,
    /// Per agent, the inputs it read again and refused for the same reason (as it reported).
    pub stale_inputs: Vec<u64>,
    /// Per agent, the first refused output (later ones are only counted).
    pub first_rejections: Vec<Rejection>,
    /// Processes that announced themselves as an agent and were not admitted.
    pub refused_processes: Vec<RefusedProcess>,
    /// Per agent, the allocations its own loop code reported after start-up (expected 0).
    pub agent_allocations: Vec<u64>,
    /// Per agent, the allocations inside iceoryx2 after start-up (publishing, waking, liveness
    /// checks; expected 0).
    pub agent_transport_allocations: Vec<u64>,
    /// The agents whose controller was firmware (under QEMU or on a board), in agent order.
    pub firmware: Vec<FirmwareSummary>,
    /// The board the `--firmware` agents booted on under QEMU (`--firmware-board`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub firmware_board: Option<settings::Board>,
    /// Who carried the neighbour samples.
    pub neighbours: settings::Neighbours,
    /// `--neighbours peer`: what the agents reported of their neighbour data.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peer: Option<PeerSummary>,
}

/// What the agents of a `--neighbours peer` run reported of the samples they got from each
/// other (checked outputs only).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PeerSummary {
    /// Per receiver, the largest transit per output (a neighbour's publishing → the receiver's
    /// step that took it, host clock) of the samples that arrived since its previous output.
    pub transit: Vec<Tail>,
    /// Per receiver, the peer samples it refused.
    pub refused: Vec<u32>,
    /// Per edge, receivers in order and each receiver's links in link order.
    pub edges: Vec<PeerEdge>,
}

/// What the real network added on one edge of a `--neighbours peer` run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PeerEdge {
    /// Receiver i.
    pub to: AgentId,
    /// Sender j.
    pub from: AgentId,
    /// Ticks the receiver reported on at which a sample of the run was due (the scenario's
    /// delay reaches back past tick 0 before).
    pub due_ticks: u64,
    /// Of those, ticks whose delivered sample was older than the one due (it had not arrived,
    /// or the sender had sent nothing since).
    pub short_ticks: u64,
    /// The largest lag, ticks.
    pub max_shortfall_ticks: u32,
}

/// What one firmware agent's link and target reported (counters of its last boot).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FirmwareSummary {
    /// The agent.
    pub agent: AgentId,
    /// Instructions of the firmware's step per tick (its own count: SysTick's estimate under
    /// QEMU's instruction-counting clock, or `minstret`; SysTick's cycles on a board).
    pub step_instructions: Spread,
    /// Serial link round trip per tick: step frame written → reply read, including the wait for
    /// the firmware's next 1 kHz timer tick.
    pub link_round_trip: Tail,
    /// Bytes on the line per tick (step and reply frames).
    pub bytes_per_tick: Spread,
    /// The link's and the target's counters (of its last boot).
    #[serde(flatten)]
    pub counters: shared::LinkCounters,
}

/// A process that announced itself as an agent of the run and was not admitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct RefusedProcess {
    /// The agent number it announced, as it came: any number (0 too) when the reason is
    /// [`RefusedBecause::UnknownAgent`].
    pub agent: u16,
    /// Its process id.
    pub pid: u32,
    /// When the host heard of it.
    pub tick: u64,
    /// Why it was not admitted.
    pub reason: RefusedBecause,
}

/// Why a process was not admitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RefusedBecause {
    /// Another process already is that agent in this session: a duplicate.
    Duplicate,
    /// It was started with another run's token (a mistyped `--token`): it is told so by its
    /// board (or, on topics, its first input) and leaves.
    WrongToken,
    /// It runs another scenario, controller or float type than the host: told so as a
    /// mistyped token is, it leaves.
    OtherScenario,
    /// It was started for another incarnation of the agent (an old process).
    ForeignSession,
    /// It names an agent the run does not have.
    UnknownAgent,
}

/// An output the host refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Rejection {
    /// The agent whose output service it came from.
    pub agent: AgentId,
    /// The tick it answered.
    pub tick: u64,
    /// What was wrong.
    pub reason: BadOutput,
}

/// Which part of an output was wrong.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Field {
    /// `command.agent`.
    CommandAgent,
    /// `sample.from`.
    SampleFrom,
    /// `sample.sent_tick`.
    SampleTick,
    /// `sample.sent_t`.
    SampleTime,
    /// `command.tau`.
    Torque,
    /// `sample.dxh`, `sample.dxh_dot`.
    Sample,
    /// `telemetry` (x̂, θ̂k, θ̂d, S).
    Telemetry,
    /// `telemetry.n_theta_d`.
    ParameterCount,
    /// `status.faults`.
    Faults,
    /// `telemetry.projected` (0 or 1).
    Projected,
    /// `status.peer` (the report on neighbour data received peer to peer).
    Peer,
}

/// Why the host refused an output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BadOutput {
    /// An id that is not the agent's own (another agent's, or none at all).
    WrongAgent {
        /// Where.
        field: Field,
        /// The number sent.
        got: u16,
    },
    /// A tick or time that is not this tick's.
    WrongTick {
        /// Where.
        field: Field,
    },
    /// A NaN or infinity.
    NonFinite {
        /// Where.
        field: Field,
    },
    /// A value outside its domain.
    Malformed {
        /// Where.
        field: Field,
    },
    /// A finite value beyond the scenario's plausible bound (`[limits] position`, `rate`): what
    /// every receiver would refuse, blamed on the sender.
    Implausible {
        /// Where.
        field: Field,
    },
    /// A second output for a tick already answered (a second publisher, or a replay).
    Duplicate,
    /// A θ̂d of the wrong length.
    ParameterCount {
        /// The count sent.
        got: u8,
    },
    /// The output of a process started with another run's token (a mistyped `--token`): it
    /// leaves once it has answered.
    WrongToken {
        /// The process.
        pid: u32,
    },
    /// Another incarnation's output: a stale process of an earlier one.
    ForeignSession {
        /// The incarnation it claims.
        incarnation: u32,
    },
    /// Flags that do not exist, or that only the host raises.
    Faults {
        /// The bits sent.
        bits: u32,
    },
    /// The agent process runs another scenario, controller or float type than the host (it
    /// refuses to step and exits, saying so).
    OtherScenario {
        /// The process.
        pid: u32,
        /// The digest of the scenario it loaded.
        digest: u64,
    },
}

impl fmt::Display for RefusedBecause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Duplicate => "another process already is that agent (a duplicate)",
            Self::WrongToken => {
                "it was started with another token than this run's (a mistyped --token?)"
            }
            Self::OtherScenario => {
                "it runs another scenario, controller or float type than this host"
            }
            Self::ForeignSession => "it was started for another incarnation of the agent",
            Self::UnknownAgent => "the run has no such agent",
        })
    }
}

impl fmt::Display for BadOutput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::WrongAgent { field, got } => write!(f, "{field:?} names agent {got}"),
            Self::WrongTick { field } => write!(f, "{field:?} is not this tick's"),
            Self::NonFinite { field } => write!(f, "{field:?} is not finite"),
            Self::Malformed { field } => write!(f, "{field:?} is outside its domain"),
            Self::Implausible { field } => write!(f, "{field:?} is beyond its plausible bound"),
            Self::Duplicate => f.write_str("a second output for a tick already answered"),
            Self::ParameterCount { got } => write!(f, "{got} dynamic parameters"),
            Self::Faults { bits } => write!(f, "fault flags {bits:#x} an agent cannot raise"),
            Self::ForeignSession { incarnation } => write!(
                f,
                "another incarnation's output (incarnation {incarnation})"
            ),
            Self::WrongToken { pid } => write!(
                f,
                "process {pid} was started with another token than this run's (a mistyped --token?)"
            ),
            Self::OtherScenario { pid, digest } => write!(
                f,
                "process {pid} runs another scenario, controller or float type (digest {digest:016x}) than this host"
            ),
        }
    }
}
