//! The controllers of a run behind one interface: the host's tick loop hands a
//! [`ControllerBank`] every agent's inputs and takes every agent's output, whether the cores run
//! in this process ([`InProcess`]) or elsewhere (the `hil` crate's banks).

use crate::agents::{self, AgentStep, BuildError, ControllerKind, FloatType};
use controller::StepError;
use scenario::Scenario;
use shared::{
    AgentId, Command, Faults, Measurement, NeighbourSample, StepOutput, Telemetry, MAX_DYN_PARAMS,
};

/// What stopped a bank from answering for an agent.
#[derive(Debug, thiserror::Error)]
pub enum BankError {
    /// The core refused the tick (in process there is no transport to blame: the run fails).
    #[error("the controller refused the tick")]
    Refused(#[from] StepError),
    /// The transport to the agent failed.
    #[error("the transport to the agent failed")]
    Transport(#[source] Box<dyn std::error::Error + Send + Sync>),
}

/// A tick that could not be completed.
#[derive(Debug, thiserror::Error)]
#[error("tick {tick} (t = {t} s), agent {agent}")]
pub struct TickError {
    /// The tick.
    pub tick: u64,
    /// Its time, s.
    pub t: f64,
    /// The agent that failed.
    pub agent: AgentId,
    /// What happened.
    #[source]
    pub cause: BankError,
}

/// Runs every agent's controller for one tick. The in-process bank calls the cores directly;
/// the hardware-in-the-loop transports carry the same messages to controller processes.
pub trait ControllerBank {
    /// Steps all agents at tick `k`: measurements and delivered samples in agent order in,
    /// one output per agent out, and per agent the faults of this tick (empty when healthy). An
    /// agent whose faults do not let it publish ([`Faults::publishes`]) sends no sample this
    /// tick; its output carries the torque the host must apply (held or safe).
    fn step(
        &mut self,
        k: u64,
        measurements: &[Measurement<f64>],
        delivered: &[Vec<NeighbourSample<f64>>],
        outputs: &mut [StepOutput<f64>],
        faults: &mut [Faults],
    ) -> Result<(), TickError>;

    /// Whether the host may share its own per-agent work (measuring, deliveries, publishing, the
    /// plants, the recording's per-agent parts) with the worker team:
    /// only when the controllers run here too. A HIL bank's agent processes need the CPUs a
    /// polling worker would take.
    fn shares_ticks(&self) -> bool {
        false
    }

    /// What the bank saw of its last tick (nothing in process).
    fn tick_report(&self) -> BankTick {
        BankTick::default()
    }
}

/// A bank's figures of one tick: what a hardware-in-the-loop transport measured of it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BankTick {
    /// From the inputs sent to the last answer taken, ns (lockstep; `None` when not all came).
    pub round_trip_ns: Option<u64>,
    /// The longest of the tick's agents' input → output latencies, ns (0 when none answered).
    pub input_to_output_ns: u64,
    /// Agents whose answer was late this tick (real time).
    pub late: u32,
    /// Agents declared lost so far in the run.
    pub lost: u32,
    /// Of those, restarted.
    pub restarted: u32,
}

/// The controllers in this process.
pub struct InProcess {
    agents: Vec<Box<dyn AgentStep>>,
    parallel: bool,
}

/// From this many agents on, a tick's per-agent work (every phase, [`crate::team`]) is
/// shared with [`crate::team`]'s workers: below it, a tick is shorter than sharing it costs. The
/// results are the same bits either way: each agent's work depends only on its own inputs.
pub const PARALLEL_FROM: usize = 64;

impl InProcess {
    /// Builds every agent of `scenario`, each with x̂(0) = its measured x(0).
    pub fn new(
        scenario: &Scenario,
        kind: ControllerKind,
        float: FloatType,
    ) -> Result<Self, BuildError> {
        let agents = scenario
            .agents
            .iter()
            .zip(initial_tips(scenario))
            .map(|(spec, x0)| agents::build(scenario, spec, x0, kind, float))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            parallel: agents.len() >= PARALLEL_FROM,
            agents,
        })
    }

    /// The same bank stepping its agents one after the other on the calling thread.
    pub fn serial(mut self) -> Self {
        self.parallel = false;
        self
    }
}

impl ControllerBank for InProcess {
    fn shares_ticks(&self) -> bool {
        self.parallel
    }

    fn step(
        &mut self,
        k: u64,
        measurements: &[Measurement<f64>],
        delivered: &[Vec<NeighbourSample<f64>>],
        outputs: &mut [StepOutput<f64>],
        _faults: &mut [Faults],
    ) -> Result<(), TickError> {
        // The agents `range` of the tick, in order; the first failure, with its agent's index.
        let step = |range: std::ops::Range<usize>,
                    agents: &mut [Box<dyn AgentStep>],
                    outputs: &mut [StepOutput<f64>]|
         -> Result<(), (usize, TickError)> {
            for (((i, a), o), (m, d)) in range
                .clone()
                .zip(agents)
                .zip(outputs)
                .zip(measurements[range.clone()].iter().zip(&delivered[range]))
            {
                *o = a.step(m, d).map_err(|e| {
                    let cause = e.into();
                    (
                        i,
                        TickError {
                            tick: k,
                            t: m.t,
                            agent: m.agent,
                            cause,
                        },
                    )
                })?;
            }
            Ok(())
        };
        if !self.parallel {
            return step(0..self.agents.len(), &mut self.agents, outputs).map_err(|(_, e)| e);
        }
        // Every share steps its agents; the failure reported is the lowest agent's, as the
        // serial loop's (the run ends with it, so later agents' extra steps are never used).
        let first = std::sync::Mutex::new(None::<(usize, TickError)>);
        crate::team::split2(true, &mut self.agents, outputs, |range, agents, outputs| {
            if let Err((i, e)) = step(range, agents, outputs) {
                let mut f = first
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                if f.as_ref().is_none_or(|(j, _)| i < *j) {
                    *f = Some((i, e));
                }
            }
        });
        let first = first
            .into_inner()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        first.map_or(Ok(()), |(_, e)| Err(e))
    }
}

/// Each agent's tool tip x(0) at its initial joint angles: what it measures first, and so its
/// observer's initial state x̂(0) = x(0) (docs/SPEC.md §6).
pub fn initial_tips(scenario: &Scenario) -> Vec<[f64; 2]> {
    scenario
        .agents
        .iter()
        .map(|a| crate::Plant::new(scenario.plant, a.q0).tip())
        .collect()
}

/// Zero torque, a zero sample and zero telemetry: what stands for an agent that has not
/// stepped yet.
pub fn idle_output(agent: AgentId) -> StepOutput<f64> {
    StepOutput {
        command: Command {
            tick: 0,
            tau: [0.0; 2],
            agent,
            reserved: Default::default(),
        },
        sample: NeighbourSample {
            sent_tick: 0,
            sent_t: 0.0,
            dxh: [0.0; 2],
            dxh_dot: [0.0; 2],
            from: agent,
            reserved: Default::default(),
        },
        telemetry: Telemetry {
            xh: [0.0; 2],
            theta_k: [0.0; 2],
            theta_d: [0.0; MAX_DYN_PARAMS],
            s: [0.0; 2],
            n_theta_d: 0,
            projected: 0,
            reserved: Default::default(),
        },
    }
}
