//! The host's side of the hardware-in-the-loop run: a [`ControllerBank`] over iceoryx2 in
//! `lockstep` or `realtime`. Each agent's state is an [`AgentSlot`] (healthy, late, lost,
//! restarted); its process is the [`Supervisor`]'s. A lost agent gets the brake torque
//! ([`crate::brake`]), its neighbours keep its last delivered sample (the network holds it), and
//! with `restart_faulted` the process is started again and rejoins.
//!
//! Over 800 lines with its tests, and one thing: [`Hil`], the one type that owns a run's ports,
//! processes and per-agent state, and its tick (send, wait, take, inspect, lose or restart),
//! whose steps share that state at every line; the parts that stand alone are already their own
//! modules (`health`, `inspect`, `supervisor`, `link`, `request`).

use crate::health::{AgentSlot, Answer};
use crate::inspect::{inspect, Expected};
use crate::link::{self, HostPorts};
use crate::supervisor::{AgentCommand, Supervisor};
use iceoryx2::prelude::{Config, Node};
use report::{
    BadOutput, HilSummary, LostEvent, LostReason, RefusedBecause, RefusedProcess, Rejection,
};
use settings::{HilMode, Neighbours};
use shared::{AgentId, Faults, Measurement, NeighbourSample, StepOutput};
use shm::private;
use shm::{self, Input, Ipc, LinkError};
use sim::{BankError, BankTick, ControllerBank, TickError};
use std::process::ExitStatus;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use timing::{now_ns, sleep_until, Histogram, Schedule};

/// How long spawned agents may take to connect.
pub const CONNECT_SPAWNED: Duration = Duration::from_secs(20);
/// How long the host waits for agents started by hand (`--attach`, `--remote`).
pub const CONNECT_ATTACHED: Duration = shm::ATTACH_WAIT;
/// Realtime: tick 0 is due this long after every agent is connected.
const START_DELAY_NS: u64 = 20_000_000;

/// How the hardware-in-the-loop run is set up.
#[derive(Clone, Debug)]
pub struct HilOptions {
    /// How agents are started, and the run's name, mode and period they are told.
    pub agents: AgentCommand,
    /// Attach to controller processes started by the user instead of spawning them.
    pub attach: bool,
    /// Restart a lost controller process; it rejoins with fresh estimates.
    pub restart_faulted: bool,
    /// Lockstep: how long the host waits for an agent's answer before it is lost.
    pub timeout: Duration,
    /// Real time: consecutive late ticks after which an agent is lost (≥ 1).
    pub lost_after: u32,
    /// Reads the process's allocation counter (the host's loop reports what it allocated).
    pub allocations: fn() -> u64,
    /// What the host process's `--rt` was granted, for the summary: the binary owns the
    /// process's scheduling and affinity (`timing::make_realtime`) and asks before the start.
    pub host_rt: Vec<String>,
}

/// Why an input could not be sent.
#[derive(Debug, thiserror::Error)]
enum SendError {
    /// Its port or its wake-up.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// A test's injection.
    #[cfg(feature = "fault-injection")]
    #[error(transparent)]
    Injected(crate::inject::InjectedSendFailure),
}

/// Most restarts of one agent's process in a run (`--restart-faulted`).
pub const MAX_RESTARTS: u32 = 10;

/// Why a HIL run could not start or go on.
#[derive(Debug, thiserror::Error)]
pub enum HilError {
    /// An iceoryx2 call failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// Another host holds this run name.
    #[error("another host is running under the run name `{0}`")]
    AnotherHost(String),
    /// A file of the run belongs to another user.
    #[error(transparent)]
    ForeignFile(#[from] shm::ForeignFile),
    /// `/dev/shm` has too little room for the run.
    #[error(transparent)]
    ShmFull(#[from] shm::ShmFull),
    /// The user's private folder is not safe, or cannot be written.
    #[error("the private run folder")]
    Private(#[source] private::PrivateError),
    /// An agent process could not be started.
    #[error("agent {agent}: starting {exe}")]
    Spawn {
        /// The agent.
        agent: AgentId,
        /// The executable.
        exe: String,
        /// Why not.
        #[source]
        cause: crate::supervisor::SpawnError,
    },
    /// An agent process exited before it connected.
    #[error("agent {agent} exited before connecting ({status})")]
    ExitedBeforeConnecting {
        /// The agent.
        agent: AgentId,
        /// How it exited.
        status: ExitStatus,
    },
    /// An agent did not connect in time.
    #[error("agent {agent} did not connect within {limit:?}")]
    ConnectTimeout {
        /// The agent.
        agent: AgentId,
        /// The time allowed.
        limit: Duration,
    },
    /// Ctrl-C or SIGTERM while waiting for the agents.
    #[error("interrupted while waiting for the agents")]
    Interrupted,
    /// The test-only fault injections do not parse.
    #[cfg(feature = "fault-injection")]
    #[error(transparent)]
    Injection(#[from] crate::inject::InjectError),
}

impl HilError {
    /// Whether this is bad input (exit code 2), not a failure of the run.
    pub fn is_bad_input(&self) -> bool {
        match self {
            #[cfg(feature = "fault-injection")]
            Self::Injection(_) => true,
            Self::AnotherHost(_) | Self::ShmFull(_) => true,
            _ => false,
        }
    }
}

/// Latency histograms of the run (fixed memory: recording never allocates).
#[derive(Default)]
struct Timings {
    host_lateness: Histogram,
    tick_round_trip: Histogram,
    input_to_output: Histogram,
    step: Histogram,
    agent_lateness: Histogram,
}

/// What a firmware agent reported (its histograms are made at start-up, so recording never
/// allocates).
#[derive(Default)]
struct FirmwareFigures {
    instructions: Histogram,
    link: Histogram,
    bytes: Histogram,
    last: shared::FirmwareStatus,
}

impl FirmwareFigures {
    fn record(&mut self, st: &shared::FirmwareStatus) {
        self.instructions.record(u64::from(st.step_instructions));
        self.link.record(st.link_ns);
        self.bytes.record(u64::from(st.bytes));
        self.last = *st;
    }

    fn summary(&self, agent: AgentId) -> report::FirmwareSummary {
        report::FirmwareSummary {
            agent,
            step_instructions: self.instructions.spread(),
            link_round_trip: self.link.tail(),
            bytes_per_tick: self.bytes.spread(),
            counters: self.last.counters,
        }
    }
}

/// What the agents of a `--neighbours peer` run reported of their neighbour data (made at
/// start-up, so recording never allocates).
struct PeerFigures {
    period: f64,
    /// Per receiver: its transit, its refusals, its links in link order.
    transit: Vec<Histogram>,
    refused: Vec<u32>,
    links: Vec<Vec<(scenario::Edge, report::PeerEdge)>>,
}

impl PeerFigures {
    fn new(scenario: &scenario::Scenario) -> Self {
        let n = scenario.agents.len();
        Self {
            period: scenario.period,
            transit: (0..n).map(|_| Histogram::default()).collect(),
            refused: vec![0; n],
            links: scenario
                .agents
                .iter()
                .map(|a| {
                    a.neighbours
                        .iter()
                        .map(|e| {
                            let edge = report::PeerEdge {
                                to: a.id,
                                from: e.from,
                                due_ticks: 0,
                                short_ticks: 0,
                                max_shortfall_ticks: 0,
                            };
                            (e.clone(), edge)
                        })
                        .collect()
                })
                .collect(),
        }
    }

    /// Agent `i`'s checked report for tick `k`. Only ticks at which a sample of the run was
    /// due count (before, the rule delivers the prehistory, which nobody sends).
    fn record(&mut self, i: usize, k: u64, st: &shared::PeerStatus) {
        if st.received > 0 {
            self.transit[i].record(st.transit_max_ns);
        }
        self.refused[i] = self.refused[i].max(st.refused);
        for ((edge, e), &short) in self.links[i].iter_mut().zip(&st.shortfall_ticks) {
            if edge.sample_number(k, self.period).0 >= 0 {
                e.due_ticks += 1;
                e.short_ticks += u64::from(short > 0);
                e.max_shortfall_ticks = e.max_shortfall_ticks.max(short);
            }
        }
    }

    fn summary(&self) -> report::PeerSummary {
        report::PeerSummary {
            transit: self.transit.iter().map(Histogram::tail).collect(),
            refused: self.refused.clone(),
            edges: self
                .links
                .iter()
                .flatten()
                .map(|(_, e)| e.clone())
                .collect(),
        }
    }
}

/// The lockstep or real-time controller bank.
pub struct Hil {
    opts: HilOptions,
    ports: HostPorts,
    supervisor: Supervisor,
    slots: Vec<AgentSlot>,
    /// The scenario's period (s), number of dynamic parameters and plausible bounds: what
    /// outputs must match.
    period_s: f64,
    n_theta_d: usize,
    bounds: controller::Plausible<f64>,
    /// What the host runs ([`link::run_digest`]): every input carries it, every output must.
    run_digest: u64,
    schedule: Schedule,
    interrupted: &'static AtomicBool,
    /// Whether the agents wait for a wake-up (lockstep, event-triggered realtime).
    ring_agents: bool,
    timings: Timings,
    /// What the last tick measured ([`ControllerBank::tick_report`] adds the run's totals).
    last_tick: BankTick,
    /// Per agent: `Some` for the firmware agents.
    firmware: Vec<Option<FirmwareFigures>>,
    /// `Some` when the agents carry their neighbour data themselves.
    peer: Option<PeerFigures>,
    /// Per agent, its number of links (what its peer report may fill).
    links: Vec<usize>,
    summary: HilSummary,
    #[cfg(feature = "fault-injection")]
    injections: Vec<crate::inject::Injection>,
    // Dropped after the ports (fields drop in order), then the run's lock and this process's
    // share of the run.
    node: Node<Ipc>,
    _lock: private::RunLock,
    _member: private::Member,
}

/// Tick `k`'s failure to reach agent `m.agent`, as the bank reports it.
fn transport(
    k: u64,
    m: &Measurement<f64>,
    e: impl std::error::Error + Send + Sync + 'static,
) -> TickError {
    TickError {
        tick: k,
        t: m.t,
        agent: m.agent,
        cause: BankError::Transport(Box::new(e)),
    }
}

impl Hil {
    /// Sets up the run: cleans dead nodes of this run's name, opens every service, starts (or
    /// waits for) the agents and waits until each is connected.
    pub fn start(
        opts: HilOptions,
        scenario: &scenario::Scenario,
        interrupted: &'static AtomicBool,
    ) -> Result<Self, HilError> {
        let agents = scenario.agents.len();
        #[cfg(feature = "fault-injection")]
        let injections = crate::inject::from_env()?;
        let run = opts.agents.line.run.clone();
        let config = shm::config(&run)?;
        let folder = private::folder();
        let member = private::join(&folder, &run).map_err(HilError::Private)?;
        // One host per run name, taken atomically and held until this host is gone.
        let lock = private::lock(&folder, &run).map_err(|e| match e {
            private::PrivateError::Taken(run) => HilError::AnotherHost(run),
            e => HilError::Private(e),
        })?;
        let cleaned = shm::clean_dead_nodes(&config);
        // After the dead runs' leftovers are gone, before anything of this run is made.
        let swept = sweep_dead_runs(&run);
        shm::check_shm_space(shm::shm_needed(agents))?;
        if cleaned > 0 {
            log::info!("removed the resources of {cleaned} dead node(s) of run `{run}`");
        }
        if swept > 0 {
            log::info!("removed the leftovers of {swept} dead run(s)");
        }
        let node = shm::node(&config, shm::HOST_NODE)?;
        shm::make_run_files_private(&run)?;
        let waking = link::Waking {
            wait: opts.agents.line.wait,
            cores: shm::wake::Cores::for_run(agents),
        };
        if waking.wait == settings::Wait::Busy && waking.cores.oversubscribed() {
            log::warn!(
                "--wait busy: {} processes on {} CPUs, so the spinners share CPUs and yield them between polls; with fewer CPUs than processes, spin-then-wait is the better choice (docs/HIL.md)",
                waking.cores.processes,
                waking.cores.available
            );
        }
        let run_digest = link::run_digest(
            scenario,
            opts.agents.line.controller,
            opts.agents.line.float,
        );
        let stamp = link::Stamp {
            token: opts.agents.line.token,
            run_digest,
        };
        let ports = HostPorts::open(
            &node,
            &run,
            agents,
            waking,
            &opts.agents.remote,
            opts.agents.line.neighbours,
            stamp,
        )?;
        let firmware = AgentId::all(agents)
            .map(|id| opts.agents.is_firmware(id).then(FirmwareFigures::default))
            .collect();
        let ring_agents = opts.agents.line.mode == HilMode::Lockstep
            || opts.agents.line.trigger == settings::Trigger::Event;
        let mut hil = Self {
            summary: HilSummary {
                run,
                attached: opts.attach,
                rt: opts.host_rt.clone(),
                wait: waking.wait,
                trigger: (opts.agents.line.mode == HilMode::Realtime)
                    .then_some(opts.agents.line.trigger),
                cores: waking.cores.available,
                processes: waking.cores.processes,
                agent_allocations: vec![0; agents],
                rejected_outputs: vec![0; agents],
                believed_outputs: vec![0; agents],
                stale_inputs: vec![0; agents],
                agent_transport_allocations: vec![0; agents],
                neighbours: opts.agents.line.neighbours,
                firmware_board: (!opts.agents.firmware.is_empty())
                    .then_some(opts.agents.line.firmware_board),
                ..HilSummary::default()
            },
            peer: (opts.agents.line.neighbours == Neighbours::Peer)
                .then(|| PeerFigures::new(scenario)),
            links: scenario.agents.iter().map(|a| a.neighbours.len()).collect(),
            supervisor: Supervisor::new(opts.agents.clone(), config, agents),
            schedule: Schedule::new(0, opts.agents.line.period_ns),
            opts,
            ports,
            slots: vec![AgentSlot::default(); agents],
            period_s: scenario.period,
            n_theta_d: scenario.n_theta_d(),
            bounds: scenario.plausible,
            run_digest,
            interrupted,
            ring_agents,
            timings: Timings::default(),
            last_tick: BankTick::default(),
            firmware,
            #[cfg(feature = "fault-injection")]
            injections,
            node,
            _lock: lock,
            _member: member,
        };
        let remote = hil.opts.agents.remote.clone();
        let wait = if hil.opts.attach || !remote.is_empty() {
            let which = if hil.opts.attach {
                format!("{agents} agents")
            } else {
                let list: Vec<String> = remote.iter().map(ToString::to_string).collect();
                format!("the remote agents {}", list.join(","))
            };
            let first = if hil.opts.attach {
                AgentId::from_index(0)
            } else {
                remote[0]
            };
            log::info!(
                "waiting for {which}: start agent {first} with `{}`, and each other agent with its own number in place of {first}",
                hil.supervisor.command().hint(first)
            );
            CONNECT_ATTACHED
        } else {
            CONNECT_SPAWNED
        };
        if !hil.opts.attach {
            for id in AgentId::all(agents).filter(|id| !remote.contains(id)) {
                hil.spawn(id, 0)?;
            }
        }
        for id in AgentId::all(agents) {
            hil.wait_connected(id, wait)?;
        }
        hil.schedule = Schedule::new(now_ns() + START_DELAY_NS, hil.opts.agents.line.period_ns);
        Ok(hil)
    }

    fn spawn(&mut self, id: AgentId, incarnation: u32) -> Result<(), HilError> {
        self.supervisor
            .spawn(id, incarnation)
            .map_err(|cause| HilError::Spawn {
                agent: id,
                exe: self.opts.agents.exe.display().to_string(),
                cause,
            })
    }

    fn wait_connected(&mut self, id: AgentId, limit: Duration) -> Result<(), HilError> {
        let until = now_ns() + limit.as_nanos() as u64;
        loop {
            // The agent's announcement says it is there; on boards its ports must be open too.
            // A process of another run holds the ports for a moment, unannounced as this
            // run's: not taken for the agent.
            self.hear_announcements(0);
            let connected = self.slots[id.index()].is_admitted()
                && self.ports.agent(id).connected().unwrap_or(true);
            if connected {
                break;
            }
            if let Some(status) = self.supervisor.exit_status(id) {
                return Err(HilError::ExitedBeforeConnecting { agent: id, status });
            }
            if now_ns() > until {
                return Err(HilError::ConnectTimeout { agent: id, limit });
            }
            if self.interrupted.load(Ordering::Relaxed) {
                return Err(HilError::Interrupted);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    }

    /// Declares agent `id` lost at tick `k`: "process exited" if it did, else `silent`, the
    /// mode's reason (with the transport's `error`, if one failed). Kills what is left of it and,
    /// when asked to, starts it again.
    fn lose(
        &mut self,
        id: AgentId,
        k: u64,
        silent: LostReason,
        error: Option<String>,
    ) -> Result<(), HilError> {
        let reason = if self.supervisor.exited(id) {
            LostReason::ProcessExited
        } else {
            silent
        };
        match &error {
            Some(e) => log::warn!("agent {id} lost at tick {k}: {reason}: {e}"),
            None => log::warn!("agent {id} lost at tick {k}: {reason}"),
        }
        self.supervisor.kill(id);
        // An agent that keeps dying stays lost after MAX_RESTARTS: its plant keeps the brake and
        // the losses recorded stay bounded.
        let restart = self.opts.restart_faulted
            && !self.opts.attach
            && !self.opts.agents.remote.contains(&id)
            && self.slots[id.index()].incarnation() < MAX_RESTARTS;
        self.summary.lost.push(LostEvent {
            agent: id,
            tick: k,
            reason,
            restarted: restart,
            error,
        });
        self.slots[id.index()].lose();
        if restart {
            self.slots[id.index()].restart();
            let incarnation = self.slots[id.index()].incarnation();
            // The old ports' count of stale outputs would go with them.
            self.summary.stale_outputs += self.ports.agents[id.index()].output.stale();
            self.ports.agents[id.index()].renew(&self.node, id, incarnation)?;
            self.spawn(id, incarnation)?;
            self.wait_connected(id, CONNECT_SPAWNED)?;
        }
        Ok(())
    }

    fn session(&self, agent: AgentId) -> shared::Session {
        session_of(&self.opts, &self.slots[agent.index()])
    }

    fn input(&self, m: &Measurement<f64>, delivered: &[NeighbourSample<f64>]) -> Input {
        let mut input = link::blank_input(m.agent, self.session(m.agent), self.run_digest);
        input.measurement = *m;
        // Peer to peer the agents deliver their neighbours' samples themselves.
        if self.peer.is_none() {
            input.samples[..delivered.len()].copy_from_slice(delivered);
            input.n_samples = delivered.len() as u32;
        }
        input.epoch_ns = self.schedule.epoch_ns();
        #[cfg(feature = "fault-injection")]
        for inj in &self.injections {
            use crate::inject::Kind;
            if inj.hits(m.agent, m.tick) {
                match inj.kind {
                    Kind::Nan => input.measurement.q[0] = f64::NAN,
                    Kind::BadId => {
                        input.measurement.agent = AgentId::new(999).expect("999 is a valid id")
                    }
                    Kind::Huge => input.measurement.x[0] = 1e300,
                    Kind::HugeSample => input.samples[0].dxh[0] = 1e300,
                    _ => {}
                }
            }
        }
        input
    }

    #[cfg(feature = "fault-injection")]
    fn kill_hooks(&mut self, k: u64) {
        use crate::inject::Kind;
        let due: Vec<AgentId> = self
            .injections
            .iter()
            .filter(|i| i.kind == Kind::Kill && i.hits(i.agent, k))
            .map(|i| i.agent)
            .collect();
        for agent in due {
            log::warn!("test hook: SIGKILL agent {agent} at tick {k}");
            self.supervisor.signal_kill(agent);
        }
    }

    fn send_inputs(
        &mut self,
        k: u64,
        measurements: &[Measurement<f64>],
        delivered: &[Vec<NeighbourSample<f64>>],
    ) -> Result<u64, TickError> {
        #[cfg(feature = "fault-injection")]
        self.kill_hooks(k);
        let sent = now_ns();
        for (i, (m, d)) in measurements.iter().zip(delivered).enumerate() {
            if !self.slots[i].expected() {
                continue;
            }
            // A send that fails loses that agent, not the run (its plant is braked from this
            // tick); a restarted one gets the tick's input on its new ports.
            if let Err(e) = self.send_input(k, m, d, sent) {
                let error = Some(report::error_chain(&e));
                self.lose(m.agent, k, LostReason::SendFailed, error)
                    .map_err(|e| transport(k, m, e))?;
                if self.slots[i].expected() {
                    self.send_input(k, m, d, sent)
                        .map_err(|e| transport(k, m, e))?;
                }
            }
        }
        Ok(sent)
    }

    /// Sends agent `m.agent` its input of tick `k` (stamped `sent`) and wakes it.
    fn send_input(
        &self,
        k: u64,
        m: &Measurement<f64>,
        delivered: &[NeighbourSample<f64>],
        sent: u64,
    ) -> Result<(), SendError> {
        #[cfg(feature = "fault-injection")]
        if self
            .injections
            .iter()
            .any(|i| i.kind == crate::inject::Kind::SendFail && i.hits(m.agent, k))
        {
            return Err(SendError::Injected(crate::inject::InjectedSendFailure));
        }
        #[cfg(not(feature = "fault-injection"))]
        let _ = k;
        let mut input = self.input(m, delivered);
        input.sent_ns = sent;
        let ports = &self.ports.agents[m.agent.index()];
        ports.input.put(input)?;
        // Only a waiting agent is rung: a time-triggered one looks at its board on its own
        // clock, and unanswered wake-ups would pile up in iceoryx2's event socket until its
        // notifier fails (and logs, which allocates).
        if self.ring_agents {
            ports.wake.ring()?;
        }
        Ok(())
    }

    /// Hears every announcement that arrived: the first process of each agent and incarnation is
    /// admitted, any other is recorded as refused (iceoryx2 keeps it from opening the agent's
    /// ports).
    fn hear_announcements(&mut self, k: u64) {
        while let Ok(Some(sample)) = self.ports.announcements.receive() {
            let a = *sample.payload();
            drop(sample);
            let id = a.agent.get();
            let reason = match AgentId::new(id).filter(|i| i.index() < self.slots.len()) {
                None => Some(RefusedBecause::UnknownAgent),
                Some(_) if a.session.token != self.opts.agents.line.token => {
                    Some(RefusedBecause::WrongToken)
                }
                Some(_) if a.run_digest != self.run_digest => Some(RefusedBecause::OtherScenario),
                Some(agent) => {
                    let slot = &mut self.slots[agent.index()];
                    if a.session.incarnation != slot.incarnation() {
                        Some(RefusedBecause::ForeignSession)
                    } else if slot.admit(a.pid, a.session.incarnation) {
                        None
                    } else {
                        Some(RefusedBecause::Duplicate)
                    }
                }
            };
            // Bounded: a flood of processes is recorded by its first hundred.
            if let (Some(reason), true) = (reason, self.summary.refused_processes.len() < 100) {
                log::warn!(
                    "a process (pid {}) announced itself as agent {id} and was refused: {reason}",
                    a.pid
                );
                self.summary.refused_processes.push(RefusedProcess {
                    agent: id,
                    pid: a.pid,
                    tick: k,
                    reason,
                });
            }
        }
    }

    /// Takes every output that arrived; keeps each agent's answer for tick `k` (measurements
    /// `measurements`), checked, in its slot.
    fn drain(&mut self, k: u64, measurements: &[Measurement<f64>]) {
        self.hear_announcements(k);
        for (i, ports) in self.ports.agents.iter_mut().enumerate() {
            // The newest output: an answer to an older tick (a late one) is not this tick's. On
            // a topic, the admitted process's only: a second process for the agent (refused at
            // its announcement) can publish there too. A board has one writer, whose
            // announcement need not come first.
            let slot = &self.slots[i];
            let output = match ports.transport() {
                link::Transport::Boards => ports.output.take(),
                link::Transport::Topics => ports
                    .output
                    .take_where(|o| slot.from_admitted(o.status.pid)),
            };
            if let Some(o) = output.filter(|o| o.output.command.tick == k) {
                let m = &measurements[i];
                let expected = Expected {
                    agent: m.agent,
                    tick: k,
                    period: self.period_s,
                    n_theta_d: self.n_theta_d,
                    session: session_of(&self.opts, &self.slots[i]),
                    run_digest: self.run_digest,
                    bounds: self.bounds,
                    peer_links: self.peer.as_ref().map(|_| self.links[i]),
                };
                let answer = match inspect(&o, &expected) {
                    Ok(()) => Answer::Good(o),
                    Err(reason) => Answer::Bad(reason),
                };
                match self.slots[i].answered(answer) {
                    Ok(()) => {
                        // Only a checked output's own figures are believed.
                        let st = &o.status;
                        self.summary.believed_outputs[i] += 1;
                        let stale = &mut self.summary.stale_inputs[i];
                        *stale = (*stale).max(st.stale_inputs);
                        let latency = st.sent_ns.saturating_sub(st.input_sent_ns);
                        self.timings.input_to_output.record(latency);
                        let tick = &mut self.last_tick;
                        tick.input_to_output_ns = tick.input_to_output_ns.max(latency);
                        self.timings.step.record(st.step_ns);
                        if self.opts.agents.line.mode == HilMode::Realtime {
                            self.timings.agent_lateness.record(st.lateness_ns);
                        }
                        let allocs = &mut self.summary.agent_allocations[i];
                        *allocs = (*allocs).max(st.allocations);
                        let transport = &mut self.summary.agent_transport_allocations[i];
                        *transport = (*transport).max(st.transport_allocations);
                        if let (Some(f), 1) = (&mut self.firmware[i], st.firmware.present) {
                            f.record(&st.firmware);
                        }
                        if let Some(p) = &mut self.peer {
                            p.record(i, k, &st.peer);
                        }
                    }
                    Err(reason) => record_rejection(&mut self.summary, m, reason),
                }
            }
        }
    }

    fn lockstep(
        &mut self,
        k: u64,
        measurements: &[Measurement<f64>],
        delivered: &[Vec<NeighbourSample<f64>>],
        outputs: &mut [StepOutput<f64>],
        faults: &mut [Faults],
    ) -> Result<(), TickError> {
        let sent = self.send_inputs(k, measurements, delivered)?;
        let until = sent + self.opts.timeout.as_nanos() as u64;
        loop {
            self.drain(k, measurements);
            let waiting = self.slots.iter().any(AgentSlot::awaited);
            let now = now_ns();
            if !waiting {
                self.timings.tick_round_trip.record(now - sent);
                self.last_tick.round_trip_ns = Some(now - sent);
                break;
            }
            if now >= until || self.interrupted.load(Ordering::Relaxed) {
                break;
            }
            let slice = Duration::from_nanos((until - now).min(10_000_000));
            let _ = self.ports.wait(slice);
        }
        let interrupted = self.interrupted.load(Ordering::Relaxed);
        for (i, m) in measurements.iter().enumerate() {
            let answer = self.slots[i].take_answer();
            (outputs[i], faults[i]) = match answer {
                Some(Answer::Good(o)) if self.slots[i].expected() => self.slots[i].accept(&o),
                Some(Answer::Bad(_)) if self.slots[i].expected() => self.slots[i].refused(m),
                _ => {
                    if self.slots[i].expected() && !interrupted {
                        let within_ms = self.opts.timeout.as_millis() as u64;
                        self.lose(m.agent, k, LostReason::NoAnswer { within_ms }, None)
                            .map_err(|e| transport(k, m, e))?;
                    }
                    self.slots[i].braked(m)
                }
            };
        }
        Ok(())
    }

    fn realtime(
        &mut self,
        k: u64,
        measurements: &[Measurement<f64>],
        delivered: &[Vec<NeighbourSample<f64>>],
        outputs: &mut [StepOutput<f64>],
        faults: &mut [Faults],
    ) -> Result<(), TickError> {
        let wake = self.schedule.wait(k);
        if wake.stalled {
            // The VM (or the host) was paused: counted apart; the schedule moved past the gap,
            // so simulated time resumes where it stopped instead of racing to catch up.
            self.summary.host_stalls += 1;
            self.summary.host_stall_s += wake.lateness_ns as f64 * 1e-9;
        } else {
            self.timings.host_lateness.record(wake.lateness_ns);
        }
        self.send_inputs(k, measurements, delivered)?;
        // Outputs for tick k are collected 80 % into the period; a later one is late.
        let period = self.schedule.period_ns();
        sleep_until(wake.deadline_ns + period * 8 / 10);
        self.drain(k, measurements);
        for (i, m) in measurements.iter().enumerate() {
            let slot = &mut self.slots[i];
            (outputs[i], faults[i]) = match slot.take_answer() {
                _ if !slot.expected() => slot.braked(m),
                Some(Answer::Good(o)) => slot.accept(&o),
                Some(Answer::Bad(_)) => slot.refused(m),
                None if wake.stalled => slot.held(m),
                None => {
                    self.summary.overruns += 1;
                    self.last_tick.late += 1;
                    let (o, f, late) = slot.late(m);
                    if late >= self.opts.lost_after || self.supervisor.exited(m.agent) {
                        self.lose(m.agent, k, LostReason::Late { ticks: late }, None)
                            .map_err(|e| transport(k, m, e))?;
                    }
                    let slot = &self.slots[i];
                    if slot.expected() {
                        (o, f)
                    } else {
                        slot.braked(m)
                    }
                }
            };
        }
        Ok(())
    }

    /// The figures of the run so far.
    pub fn summary(&self) -> HilSummary {
        let t = &self.timings;
        HilSummary {
            host_lateness: t.host_lateness.tail(),
            tick_round_trip: t.tick_round_trip.tail(),
            input_to_output: t.input_to_output.tail(),
            step: t.step.tail(),
            agent_lateness: t.agent_lateness.tail(),
            firmware: AgentId::all(self.firmware.len())
                .zip(&self.firmware)
                .filter_map(|(id, f)| f.as_ref().map(|f| f.summary(id)))
                .collect(),
            peer: self.peer.as_ref().map(PeerFigures::summary),
            stale_outputs: self.summary.stale_outputs
                + self
                    .ports
                    .agents
                    .iter()
                    .map(|p| p.output.stale())
                    .sum::<u64>(),
            ..self.summary.clone()
        }
    }
}

/// The session of agent slot `slot`'s current process.
fn session_of(opts: &HilOptions, slot: &AgentSlot) -> shared::Session {
    shared::Session {
        token: opts.agents.line.token,
        incarnation: slot.incarnation(),
        reserved: 0,
    }
}

/// A fresh random session token for a run (from the kernel's random source).
pub fn new_token() -> std::io::Result<u64> {
    use std::io::Read;
    let mut bytes = [0u8; 8];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(u64::from_le_bytes(bytes))
}

/// Counts a refused output; keeps the first per agent.
fn record_rejection(summary: &mut HilSummary, m: &Measurement<f64>, reason: BadOutput) {
    summary.rejected_outputs[m.agent.index()] += 1;
    if !summary.first_rejections.iter().any(|r| r.agent == m.agent) {
        log::warn!(
            "agent {} output of tick {} refused: {reason}",
            m.agent,
            m.tick
        );
        summary.first_rejections.push(Rejection {
            agent: m.agent,
            tick: m.tick,
            reason,
        });
    }
}

impl ControllerBank for Hil {
    fn step(
        &mut self,
        k: u64,
        measurements: &[Measurement<f64>],
        delivered: &[Vec<NeighbourSample<f64>>],
        outputs: &mut [StepOutput<f64>],
        faults: &mut [Faults],
    ) -> Result<(), TickError> {
        let before = (self.opts.allocations)();
        self.last_tick = BankTick::default();
        let r = match self.opts.agents.line.mode {
            HilMode::Lockstep => self.lockstep(k, measurements, delivered, outputs, faults),
            HilMode::Realtime => self.realtime(k, measurements, delivered, outputs, faults),
        };
        // The first tick is start-up (iceoryx2 connects its ports at first use).
        if k > 0 {
            self.summary.host_allocations += (self.opts.allocations)() - before;
        }
        r
    }

    fn tick_report(&self) -> BankTick {
        // The run's totals, counted here when asked rather than kept beside the events.
        let lost = &self.summary.lost;
        BankTick {
            lost: lost.len() as u32,
            restarted: lost.iter().filter(|l| l.restarted).count() as u32,
            ..self.last_tick
        }
    }
}

impl Drop for Hil {
    /// Tells every agent to stop, waits up to 1 s for the spawned ones, then kills the rest.
    fn drop(&mut self) {
        for (i, id) in AgentId::all(self.slots.len()).enumerate() {
            let mut stop = link::blank_input(id, self.session(id), self.run_digest);
            stop.stop = 1;
            let _ = self.ports.agents[i].input.put(stop);
            let _ = self.ports.agents[i].wake.ring();
        }
        self.supervisor.reap(Duration::from_secs(1));
    }
}

/// The host's node must be gone before the run's files can go: `Hil` is dropped first, then
/// this guard (declared before it by the caller) removes the leftovers.
pub struct RunFiles {
    config: Config,
    run: String,
}

impl RunFiles {
    /// A guard for run `run`.
    pub fn new(run: &str) -> Result<Self, LinkError> {
        Ok(Self {
            config: shm::config(run)?,
            run: run.into(),
        })
    }
}

impl Drop for RunFiles {
    /// Removes the run's files once no process of it is left (an attached agent still going,
    /// or a new run of the name, keeps them).
    fn drop(&mut self) {
        // Agents still going clean up when the last of them leaves.
        let _ = shm::remove_if_vacant(&self.config, &self.run);
    }
}

/// Removes what dead runs of this user left (a SIGKILLed host's shared-memory files, its dead
/// nodes, its lock files), whatever their names: a run that no process holds a share of is dead.
/// Returns how many runs were swept.
fn sweep_dead_runs(own: &str) -> usize {
    let folder = private::folder();
    let mut runs = private::runs(&folder);
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for e in dir.flatten() {
            if let Some(run) = e.file_name().to_str().and_then(shm::run_of) {
                runs.push(run.to_owned());
            }
        }
    }
    runs.sort();
    runs.dedup();
    runs.iter()
        .filter(|r| r.as_str() != own)
        .filter(|run| {
            shm::config(run).is_ok_and(|c| shm::remove_if_vacant(&c, run).is_some_and(|n| n > 0))
        })
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run whose agents wait for a host that has not started yet is alive: another run's host
    /// sweeps it only once its last process is gone.
    #[test]
    fn a_run_with_a_live_process_is_never_swept() {
        let run = format!("sweep-unit-{}", std::process::id());
        let folder = private::folder();
        private::ensure(&folder).unwrap();
        let config = shm::config(&run).unwrap();
        let file = std::path::Path::new("/dev/shm").join(format!("{}x", shm::run_prefix(&run)));
        std::fs::write(&file, b"left").unwrap();
        let member = private::join(&folder, &run).unwrap();
        assert_eq!(shm::remove_if_vacant(&config, &run), None);
        assert!(file.exists(), "swept while an agent of the run was waiting");
        drop(member);
        assert_eq!(shm::remove_if_vacant(&config, &run), Some(1));
        assert!(!file.exists(), "a dead run's file stays");
        assert!(
            !private::runs(&folder).contains(&run),
            "its lock files stay"
        );
    }
}
