//! What a run reports: `summary.json` ([`Summary`], one naming rule for every enum: kebab-case),
//! `report.md` ([`markdown`]) and, with the `figures` feature, the PNG figures ([`figures`]).
#![warn(missing_docs)]
#![forbid(unsafe_code)]

#[cfg(feature = "figures")]
pub mod figures;
mod hil;
pub mod logger;
mod markdown;

pub use hil::{
    BadOutput, Field, FirmwareSummary, HilSummary, LostEvent, LostReason, PeerEdge, PeerSummary,
    RefusedBecause, RefusedProcess, Rejection,
};
pub use markdown::{markdown, table};

use controller::Form;
use scenario::check::{self, Findings};
use scenario::{Parameterization, Scenario};
use serde::Serialize;
use settings::Mode;
use shared::AgentId;
use sim::metrics::{Checkpoint, Convergence};
use sim::network::EdgeStats;
use sim::{ControllerKind, Ending, FaultLog, FloatType, Outcome};
use std::fmt;

/// How a run ended, as the summary names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EndingKind {
    /// Every tick ran.
    Complete,
    /// A tick failed; everything before it is recorded.
    Failed,
    /// Stopped from outside (Ctrl-C, SIGTERM).
    Interrupted,
}

impl fmt::Display for EndingKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Complete => "complete",
            Self::Failed => "failed",
            Self::Interrupted => "interrupted",
        })
    }
}

/// Writes a line to stderr like `eprintln!`, but a closed stderr (`2>&1 | head`) is not an
/// error: the program carries on and its outputs are still written.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::writeln!(::std::io::stderr(), $($arg)*);
    }};
}

/// An error and every cause below it, `outer: inner: innermost`: how the CLI prints errors and
/// how the summary records them.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}

/// Everything a run reports. `complete` is false for a failed or interrupted run: its
/// figures and CSV then end at `simulated_s`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Whether every tick of the requested duration ran.
    pub complete: bool,
    /// How the run ended.
    pub ending: EndingKind,
    /// The failure with its causes, if any.
    pub error: Option<String>,
    /// Scenario name.
    pub scenario: String,
    /// The paper's controller or the baseline.
    pub controller: ControllerKind,
    /// The controllers' float type.
    pub float: FloatType,
    /// Where the controllers ran.
    pub mode: Mode,
    /// Form of (15).
    pub form: Form,
    /// Dynamic parameterization.
    pub parameterization: Parameterization,
    /// Controller period, s.
    pub period_s: f64,
    /// Requested simulated duration, s.
    pub duration_s: f64,
    /// Simulated time actually reached, s.
    pub simulated_s: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Metrics at the checkpoints and at the end.
    pub checkpoints: Vec<Checkpoint>,
    /// Convergence times.
    pub convergence: Vec<Convergence>,
    /// The first tick with a NaN or infinite error, if any.
    pub first_non_finite_tick: Option<u64>,
    /// True θk.
    pub true_theta_k: [f64; 2],
    /// True θd.
    pub true_theta_d: Vec<f64>,
    /// Per agent, θ̂k and θ̂d at the end.
    pub final_estimates: Vec<FinalEstimate>,
    /// Graph and delay findings (as `sim-host check`).
    pub graph: Findings,
    /// What the network delivered per edge.
    pub network: Vec<EdgeStats>,
    /// Whether any agent had a fault during the run (a complete run may still be faulted: in
    /// the HIL modes a lost or refusing agent is recorded and the run goes on).
    pub faulted: bool,
    /// Per agent, the ticks with faults.
    pub faults: Vec<FaultLog>,
    /// The actuators' torque limit per joint, N m (`None`: unlimited).
    pub torque_limit: Option<[f64; 2]>,
    /// Per agent, the ticks whose commanded torque the actuators saturated.
    pub saturated_ticks: Vec<u64>,
    /// Per agent, the ticks whose θ̂k update was projected into the scenario's box.
    pub projected_ticks: Vec<u64>,
    /// Timing and faults of a hardware-in-the-loop run.
    pub hil: Option<HilSummary>,
    /// The MCAP recording and the live view, if asked for (`--mcap`, `--foxglove`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<RecordingSummary>,
    /// Wall time of the simulation loop (no figures), s.
    pub wall_time_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
}

/// How a run was set up, besides its scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunSetup {
    /// Paper or baseline.
    pub controller: ControllerKind,
    /// The cores' float type.
    pub float: FloatType,
    /// Where the cores ran.
    pub mode: Mode,
}

impl Summary {
    /// The summary of a run of `scenario` set up as `setup` that left `outcome` (and, for a HIL
    /// run, `hil`).
    pub fn new(
        scenario: &Scenario,
        setup: RunSetup,
        outcome: &Outcome,
        hil: Option<HilSummary>,
    ) -> Self {
        let (ending, error) = match &outcome.ending {
            Ending::Complete => (EndingKind::Complete, None),
            Ending::Failed(e) => (EndingKind::Failed, Some(error_chain(e))),
            Ending::Interrupted => (EndingKind::Interrupted, None),
        };
        let final_estimates = outcome
            .series
            .agents
            .iter()
            .zip(AgentId::all(outcome.series.agents.len()))
            .filter_map(|(a, agent)| {
                Some(FinalEstimate {
                    agent,
                    theta_k: *a.theta_k.last()?,
                    theta_d: a.theta_d.last()?.to_vec(),
                })
            })
            .collect();
        let wall = outcome.wall_s;
        Self {
            complete: ending == EndingKind::Complete,
            ending,
            error,
            scenario: scenario.name.clone(),
            controller: setup.controller,
            float: setup.float,
            mode: setup.mode,
            form: scenario.form,
            parameterization: scenario.parameterization,
            period_s: scenario.period,
            duration_s: scenario.duration,
            simulated_s: outcome.simulated_s,
            ticks: outcome.ticks,
            checkpoints: outcome.metrics.checkpoints.clone(),
            convergence: outcome.metrics.convergence(),
            first_non_finite_tick: outcome.metrics.first_non_finite(),
            true_theta_k: scenario.plant.theta_k(),
            true_theta_d: scenario.true_theta_d(),
            final_estimates,
            graph: check::check_ticks(scenario, outcome.ticks.saturating_sub(1)),
            network: outcome.edge_stats.clone(),
            faulted: outcome.faults.iter().any(|f| f.ticks > 0),
            faults: outcome.faults.clone(),
            torque_limit: scenario.torque_limit,
            saturated_ticks: outcome.saturated_ticks.clone(),
            projected_ticks: outcome.projected_ticks.clone(),
            hil,
            recording: None,
            wall_time_s: wall,
            real_time_factor: outcome.simulated_s / wall.max(1e-12),
        }
    }
}

/// What a run's recording did (`--mcap`, `--foxglove`).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RecordingSummary {
    /// The MCAP file, as given.
    pub mcap: Option<String>,
    /// Its size, bytes.
    pub mcap_bytes: Option<u64>,
    /// Messages it holds.
    pub mcap_messages: u64,
    /// The live Foxglove WebSocket server's address.
    pub foxglove: Option<String>,
    /// Records the tick loop queued.
    pub queued: u64,
    /// Records dropped because the queue was full (real time; elsewhere the loop waits), or
    /// because the encoder had failed.
    pub dropped: u64,
    /// Times the loop slept 50 µs for room in the queue (in process and lockstep).
    pub waited: u64,
    /// Allocations the loop's tap made after start-up.
    pub tap_allocations: u64,
    /// Viewers that connected.
    pub viewers: u64,
    /// Messages written to viewers' sockets.
    pub viewer_messages: u64,
    /// Messages dropped because a viewer was slow (its queue full).
    pub viewer_dropped: u64,
    /// The encoder thread's busy time, s (encoding and writing; not the loop's).
    pub encode_s: f64,
    /// From the encoder's start until it and the live server had stopped, s.
    pub wall_s: f64,
}

/// One agent's final estimates.
#[derive(Clone, Debug, Serialize)]
pub struct FinalEstimate {
    /// The agent.
    pub agent: AgentId,
    /// θ̂k.
    pub theta_k: [f64; 2],
    /// θ̂d.
    pub theta_d: Vec<f64>,
}
