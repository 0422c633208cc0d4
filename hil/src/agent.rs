//! The controller process: one agent's core behind iceoryx2. Set-up (scenario, node, ports)
//! happens once; the loop then only waits, receives, steps, sends.
//!
//! Over 800 lines with its tests, and one thing: the controller process, from its set-up to its
//! three loops (lockstep, realtime on its clock, realtime on its input), which share one
//! `Controller` (its core or firmware, its checks of every input, its output's status).

use crate::link::{self, AgentPorts, OpenError, Stamp};
use crate::peer::Peers;
use pil_host::{Firmware, FirmwareError};
use scenario::Scenario;
use settings::{AgentArgs, AgentOutOfRange, HilMode, Trigger};
use shared::{AgentId, AgentStatus, Faults, Measurement, NeighbourSample, StepOutput};
use shm::{self, Input, LinkError, Output};
use sim::agents::{self, AgentStep};
use std::path::PathBuf;
use std::time::Duration;
use timing::{now_ns, sleep_until, Schedule};

/// How long an agent waits for input before it checks that the host is alive.
pub const HOST_CHECK: Duration = Duration::from_millis(100);

/// Realtime, event-triggered: how long before the host's next deadline the agent starts to
/// wait for its input (the host's own wake-up is late by tens of µs on this VM, so the input
/// comes after the deadline; the margin covers the agent's wake-up being late too).
pub const ANTICIPATE: Duration = Duration::from_micros(20);

/// What the process was told, checked: its command line, its agent, the scenario it read.
#[derive(Clone, Debug)]
pub struct AgentSetup {
    /// The command line.
    pub line: AgentArgs,
    /// Which agent (the line's `--agent`, within the scenario's agents).
    pub agent: AgentId,
    /// The scenario (for gains, links and initial estimates; not the plant).
    pub scenario: Scenario,
}

impl AgentSetup {
    /// The set-up of `line` for `scenario`, the one `line` names; refused when its agent is
    /// not one of the scenario's.
    pub fn new(line: AgentArgs, scenario: Scenario) -> Result<Self, AgentOutOfRange> {
        Ok(Self {
            agent: line.agent_of(scenario.agents.len())?,
            line,
            scenario,
        })
    }

    /// The session it belongs to (the run's token, its incarnation: > 0 for a process that
    /// replaces a lost one, whose first output then carries `RESTARTED`).
    fn session(&self) -> shared::Session {
        self.line.session()
    }

    /// The controller is firmware (under QEMU or on a board), not the core in this process.
    fn firmware(&self) -> Option<FirmwareAt> {
        match (&self.line.firmware_image, &self.line.firmware_serial) {
            (Some(image), _) => Some(FirmwareAt::Qemu(image.clone())),
            (None, Some(port)) => Some(FirmwareAt::Serial(port.clone())),
            (None, None) => None,
        }
    }
}

/// Where an agent's firmware runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FirmwareAt {
    /// This image, booted under QEMU by the agent process.
    Qemu(PathBuf),
    /// A board behind this serial port.
    Serial(PathBuf),
}

/// Why an agent process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The transport to the host.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// `/dev/shm` has no room for this process's files.
    #[error(transparent)]
    ShmFull(shm::ShmFull),
    /// A file of the run belongs to another user.
    #[error(transparent)]
    ForeignFile(#[from] shm::ForeignFile),
    /// Its ports to the host did not open.
    #[error(transparent)]
    Ports(OpenError),
    /// The host carries the neighbour data another way than this process was told.
    #[error(transparent)]
    Peer(#[from] crate::peer::PeerError),
    /// The user's private folder, where the firmware's link socket goes.
    #[error("the private run folder")]
    Private(#[source] shm::private::PrivateError),
    /// The host runs another scenario, controller or float type than this process (another
    /// file, overlay, sweep sample or duration, `--controller`, `--float`, or another build).
    #[error("agent {agent}: the host runs another scenario, controller or float type (digest {host:016x}) than this process (`{name}`, digest {own:016x}): start the agent with the host's flags (--scenario, --duration, --from-sweep/--sample, --controller, --float), as the host prints them")]
    OtherScenario {
        /// The agent.
        agent: AgentId,
        /// The scenario this process loaded, by name.
        name: String,
        /// The host's digest.
        host: u64,
        /// This process's digest.
        own: u64,
    },
    /// The host's inputs carry another token than this process was given.
    #[error("agent {agent}: the host of run `{run}` runs under another token than --token {token}: this process is not of that run and leaves (start it with the token the host prints)")]
    WrongToken {
        /// The agent.
        agent: AgentId,
        /// The run.
        run: String,
        /// The token this process was given.
        token: u64,
    },
    /// The firmware or its link.
    #[error("agent {agent}: the firmware")]
    Firmware {
        /// The agent.
        agent: AgentId,
        /// What failed.
        #[source]
        cause: FirmwareError,
    },
}

/// Why the loop ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Exit {
    /// The host said the run is over.
    Stopped,
    /// The host's node is gone: it died or was killed.
    HostGone,
}

/// Why the process that `args` (running `own`) say is not of the host's run `host`, which
/// differs from its own: another token, or else another scenario.
fn refusal(args: &AgentSetup, own: u64, host: Stamp) -> AgentError {
    let agent = args.agent;
    if host.token != args.session().token {
        AgentError::WrongToken {
            agent,
            run: args.line.run.clone(),
            token: args.session().token,
        }
    } else {
        AgentError::OtherScenario {
            agent,
            name: args.scenario.name.clone(),
            host: host.run_digest,
            own,
        }
    }
}

/// The ids of what agent `me` of a run of `agents` is about to step on, checked before any
/// controller sees them: read from shared memory, an id is any number. The measurement must be
/// `me`'s, and every sample from an agent of the run (its controller then checks that each is
/// its link's). A bad id refuses the tick, where the firmware's decoder would refuse the frame
/// of a 0 and leave the process waiting for a reply that never comes.
pub fn check_ids(
    m: &Measurement<f64>,
    samples: &[NeighbourSample<f64>],
    me: AgentId,
    agents: usize,
) -> Result<(), Faults> {
    if m.agent != me {
        return Err(Faults::WRONG_AGENT);
    }
    let of_the_run = |id: AgentId| AgentId::new(id.get()).is_some_and(|a| a.index() < agents);
    if !samples.iter().all(|s| of_the_run(s.from)) {
        return Err(Faults::BAD_NEIGHBOUR_SAMPLE);
    }
    Ok(())
}

/// The core and what it held last; turns inputs into outputs.
/// The core's life: built at the first good measurement (x̂(0) = that x), or never.
enum Core {
    /// No good measurement yet.
    Waiting,
    /// Stepping.
    Running(Box<dyn AgentStep>),
    /// Stepping on the firmware.
    Firmware(Box<Firmware>),
    /// The scenario does not make a valid controller (said once, on stderr).
    Unbuildable,
}

struct Controller {
    args: AgentSetup,
    core: Core,
    /// The booted firmware, until the first good measurement sets it up.
    firmware: Option<Box<Firmware>>,
    last: Option<StepOutput<f64>>,
    status: AgentStatus,
    /// `--neighbours peer`: its own ports to its neighbours.
    peers: Option<Peers>,
    /// Whether it said that its host sends no samples (a `--neighbours` mismatch on another
    /// machine, where it cannot be seen before the first input).
    told_no_samples: bool,
    allocations: fn() -> u64,
    allocations_at_start: Option<u64>,
    #[cfg(feature = "fault-injection")]
    injections: Vec<crate::inject::Injection>,
}

impl Controller {
    fn new(
        args: AgentSetup,
        allocations: fn() -> u64,
        firmware: Option<Box<Firmware>>,
        peers: Option<Peers>,
    ) -> Self {
        let session = args.session();
        let run_digest = link::run_digest(&args.scenario, args.line.controller, args.line.float);
        Self {
            args,
            core: Core::Waiting,
            firmware,
            peers,
            told_no_samples: false,
            last: None,
            status: AgentStatus {
                session,
                pid: std::process::id(),
                run_digest,
                ..AgentStatus::default()
            },
            allocations,
            allocations_at_start: None,
            // A malformed variable was already refused by the host that spawned this process.
            #[cfg(feature = "fault-injection")]
            injections: crate::inject::from_env().unwrap_or_default(),
        }
    }

    /// The output of a tick `tick` this process refuses: the last torque and sample held (zero
    /// torque before its first step).
    fn held(&self, tick: u64) -> StepOutput<f64> {
        let mut held = self
            .last
            .unwrap_or_else(|| sim::bank::idle_output(self.args.agent));
        held.command.tick = tick;
        held
    }

    /// Refuses to step on an input of another run (this process was started with a mistyped
    /// `--token`) or for another scenario than this process loaded: answers once, with its own
    /// session and digest, so that the host names the process and the reason, and fails. On
    /// this machine the run's stamp has refused such a process before it opened its ports; on
    /// topics (another host) this is the check.
    fn check_input(&mut self, ports: &AgentPorts, input: &Input) -> Result<(), AgentError> {
        let (own, host) = (self.status.run_digest, Stamp::of(input));
        if host == Stamp::of_process(self.args.session(), own) {
            return Ok(());
        }
        let why = refusal(&self.args, own, host);
        self.status.sequence += 1;
        self.status.faults = Faults::NO_CONTROLLER;
        let out = Output {
            output: self.held(input.measurement.tick),
            status: self.status,
        };
        // The answer is a courtesy to the host: the refusal stands whether it arrives or not.
        let _ = self.send(ports, out, input.sent_ns);
        Err(why)
    }

    /// The output for `input` (taken at `host_ns` on the host's clock): the core's, or on a
    /// refused tick the held torque and last sample. Fails only when the firmware is gone.
    fn handle(&mut self, input: &Input, host_ns: u64) -> Result<Output, AgentError> {
        let m = &input.measurement;
        let started = now_ns();
        let finite = m.x.iter().all(|v| v.is_finite());
        // x̂(0) must be a plausible x too: an absurd one would poison the estimate for good.
        let plausible = controller::Plausible::holds(self.args.scenario.plausible.position, &m.x);
        let usable = m.agent == self.args.agent && finite && plausible;
        if matches!(self.core, Core::Waiting) && usable {
            // x̂(0) = the first measured x (docs/SPEC.md §6); built once, before the first step.
            self.core = self.build(m.x)?;
        }
        // The neighbours' samples: the host's, or peer to peer what arrived, by the
        // scenario's delivery rule.
        let samples = match &mut self.peers {
            None => {
                let links = self.args.scenario.agents[self.args.agent.index()]
                    .neighbours
                    .len();
                if input.n_samples == 0 && links > 0 && !self.told_no_samples {
                    self.told_no_samples = true;
                    log::warn!(
                        "agent {}: the host sends no neighbour samples (it runs --neighbours peer?): start the agent with the host's --neighbours",
                        self.args.agent
                    );
                }
                input.samples()
            }
            Some(p) => {
                // Receiving is transport: iceoryx2's allocations are counted apart.
                let before = (self.allocations)();
                let (samples, status) = p.gather(m.tick, host_ns);
                if self.allocations_at_start.is_some() {
                    self.status.transport_allocations += (self.allocations)() - before;
                }
                self.status.peer = status;
                samples
            }
        };
        let ids = check_ids(m, samples, self.args.agent, self.args.scenario.agents.len());
        let result = match (&mut self.core, ids) {
            (_, Err(bad)) => Err(bad),
            (Core::Running(core), Ok(())) => core.step(m, samples).map_err(|e| e.fault()),
            (Core::Firmware(fw), Ok(())) => {
                #[cfg(feature = "fault-injection")]
                if let Some(f) =
                    crate::inject::link_fault(&self.injections, self.args.agent, m.tick)
                {
                    fw.inject(f);
                }
                let r = fw.step(m, samples).map_err(|cause| AgentError::Firmware {
                    agent: self.args.agent,
                    cause,
                })?;
                self.status.firmware = fw.status();
                r
            }
            (Core::Unbuildable, Ok(())) => Err(Faults::NO_CONTROLLER),
            (Core::Waiting, Ok(())) if finite => Err(Faults::IMPLAUSIBLE_MEASUREMENT),
            (Core::Waiting, Ok(())) => Err(Faults::NON_FINITE_MEASUREMENT),
        };
        let step_ns = now_ns() - started;
        self.status.sequence += 1;
        self.status.step_ns = step_ns;
        let output = match result {
            Ok(o) => {
                self.status.faults = if self.args.session().incarnation > 0 && self.last.is_none() {
                    Faults::RESTARTED
                } else {
                    Faults::empty()
                };
                self.last = Some(o);
                self.allocations_at_start
                    .get_or_insert_with(self.allocations);
                o
            }
            Err(bits) => {
                self.status.faults = bits;
                self.status.refused += 1;
                self.held(m.tick)
            }
        };
        self.status.allocations = self.allocations_at_start.map_or(0, |a| {
            (self.allocations)() - a - self.status.transport_allocations
        });
        #[cfg(feature = "fault-injection")]
        let output = {
            let mut output = output;
            crate::inject::tamper(&self.injections, self.args.agent, m.tick, &mut output);
            output
        };
        Ok(Output {
            output,
            status: self.status,
        })
    }

    /// The controller, with x̂(0) = `xh0`: the core in this process, or the firmware set up
    /// with the same f32 configuration.
    fn build(&mut self, xh0: [f64; 2]) -> Result<Core, AgentError> {
        let spec = &self.args.scenario.agents[self.args.agent.index()];
        let (s, a) = (&self.args.scenario, &self.args);
        let Some(mut fw) = self.firmware.take() else {
            return Ok(
                match agents::build(s, spec, xh0, a.line.controller, a.line.float) {
                    Ok(core) => Core::Running(core),
                    Err(e) => {
                        log::warn!("{}", report::error_chain(&e));
                        Core::Unbuildable
                    }
                },
            );
        };
        let fail = |cause| AgentError::Firmware {
            agent: spec.id,
            cause,
        };
        match fw.set_up(s, spec, xh0, a.line.controller).map_err(fail)? {
            Ok(()) => Ok(Core::Firmware(fw)),
            Err(e) => {
                log::warn!(
                    "{}",
                    report::error_chain(&sim::agents::BuildError {
                        agent: spec.id,
                        cause: e
                    })
                );
                Ok(Core::Unbuildable)
            }
        }
    }

    /// Before exiting for a vanished host: the firmware's own reaction to the silent link.
    fn firmware_goes_safe(&mut self) {
        if let Core::Firmware(fw) = &mut self.core {
            match fw.await_safe(Duration::from_secs(1)) {
                Some(ticks) => log::warn!(
                    "agent {}: the firmware went to its safe state (zero torque) after {ticks} silent ticks",
                    self.args.agent
                ),
                None => log::warn!(
                    "agent {}: the firmware did not report its safe state within 1 s",
                    self.args.agent
                ),
            }
        }
    }

    /// Whether the host is alive ([`AgentPorts::host_alive`]), counting iceoryx2's
    /// allocations apart.
    fn host_alive(&mut self, ports: &mut AgentPorts) -> bool {
        let before = (self.allocations)();
        let alive = ports.host_alive();
        if self.allocations_at_start.is_some() {
            self.status.transport_allocations += (self.allocations)() - before;
        }
        alive
    }

    /// Publishes `out` and wakes the host, counting the transport's allocations apart.
    fn send(
        &mut self,
        ports: &AgentPorts,
        mut out: Output,
        input_sent_ns: u64,
    ) -> Result<(), LinkError> {
        out.status.input_sent_ns = input_sent_ns;
        out.status.sent_ns = ports.host_time(now_ns());
        out.status.stale_inputs = ports.stale_inputs();
        let before = (self.allocations)();
        if let (Some(p), true) = (&self.peers, out.status.faults.publishes()) {
            p.publish(out.output.sample, out.status.sent_ns)?;
        }
        ports.output.put(out)?;
        // Only a lockstep host waits for a wake-up; a realtime one collects on its clock.
        if self.args.line.mode == HilMode::Lockstep {
            ports.host.ring()?;
        }
        if self.allocations_at_start.is_some() {
            self.status.transport_allocations += (self.allocations)() - before;
        }
        Ok(())
    }
}

/// Runs agent `args.agent` until the host stops the run or dies. `allocations` reads the
/// process's allocation counter (the loop reports how many it made after its first step).
/// With firmware, QEMU boots (or the board's port opens) first: firmware that does not answer
/// fails the process before it connects.
pub fn run(args: AgentSetup, allocations: fn() -> u64) -> Result<Exit, AgentError> {
    let config = shm::config(&args.line.run)?;
    let run = args.line.run.clone();
    // Held from before this process makes any file of the run until it leaves: no host's sweep
    // takes the run for dead meanwhile (not while it waits for a host that has not started).
    let member = shm::private::join(&shm::private::folder(), &run).map_err(AgentError::Private)?;
    let exit = serve(args, allocations, &config);
    drop(member);
    // The last one out cleans up: an attached agent may outlive its host.
    let _ = shm::remove_if_vacant(&config, &run);
    exit
}

/// [`run`] once the process is a member of its run: every port and node of it is gone when
/// this returns.
fn serve(
    args: AgentSetup,
    allocations: fn() -> u64,
    config: &iceoryx2::prelude::Config,
) -> Result<Exit, AgentError> {
    let firmware = match &args.firmware() {
        Some(FirmwareAt::Qemu(image)) => Some(Box::new(boot(&args, image)?)),
        Some(FirmwareAt::Serial(port)) => {
            Some(Box::new(Firmware::open_serial(port).map_err(|cause| {
                AgentError::Firmware {
                    agent: args.agent,
                    cause,
                }
            })?))
        }
        None => None,
    };
    if let Some(fw) = &firmware {
        log::info!(
            "agent {}: the firmware computes in {}",
            args.agent,
            settings::flag_value(&fw.float())
        );
    }
    // Its own files: checked before any is made (an agent whose page cannot be backed dies of
    // SIGBUS, naming nothing).
    shm::check_shm_space(shm::SHM_PER_AGENT).map_err(AgentError::ShmFull)?;
    let node = shm::node(config, &shm::agent_node(args.agent))?;
    // An agent started before its host creates the run's first files: private from the start.
    shm::make_run_files_private(&args.line.run)?;
    let agents = args.scenario.agents.len();
    let waking = link::Waking {
        wait: args.line.wait,
        cores: shm::wake::Cores::for_run(agents),
    };
    let own = link::run_digest(&args.scenario, args.line.controller, args.line.float);
    let opened = AgentPorts::open(
        &node,
        &args.line.run,
        args.agent,
        agents,
        args.session(),
        own,
        waking,
    );
    let mut ports = match opened {
        Ok(ports) => ports,
        Err(OpenError::OtherRun { host }) => return Err(refusal(&args, own, host)),
        Err(e) => return Err(AgentError::Ports(e)),
    };
    if ports.transport() == link::Transport::Boards {
        crate::peer::check_host_made(&node, &args.line.run, args.agent, args.line.neighbours)?;
    }
    let peers = match args.line.neighbours {
        settings::Neighbours::Host => None,
        settings::Neighbours::Peer => Some(Peers::open(
            &node,
            &args.line.run,
            &args.scenario,
            args.agent,
            args.session(),
        )?),
    };
    let (mode, trigger, period_ns) = (args.line.mode, args.line.trigger, args.line.period_ns);
    let mut c = Controller::new(args, allocations, firmware, peers);
    let exit = match (mode, trigger) {
        (HilMode::Lockstep, _) => on_input(&mut ports, &mut c, None),
        (HilMode::Realtime, Trigger::Event) => on_input(&mut ports, &mut c, Some(period_ns)),
        (HilMode::Realtime, Trigger::Time) => realtime(&mut ports, &mut c, period_ns),
    };
    if let Ok(Exit::HostGone) = exit {
        c.firmware_goes_safe();
    }
    exit
}

/// Boots agent `args.agent`'s firmware, its UART on a socket in the user's private folder.
fn boot(args: &AgentSetup, image: &std::path::Path) -> Result<Firmware, AgentError> {
    let fail = |cause| AgentError::Firmware {
        agent: args.agent,
        cause,
    };
    let folder = shm::private::folder();
    shm::private::ensure(&folder).map_err(AgentError::Private)?;
    let socket = folder.join(format!(
        "{}-fw{}-{}.sock",
        args.line.run,
        args.agent,
        args.session().incarnation
    ));
    // The firmware agents' QEMUs are spread over the CPUs, one CPU each.
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let board = args.line.firmware_board;
    Firmware::boot(board, image, socket, Some(args.agent.index() % cpus)).map_err(fail)
}

/// The input written since the last look, if it is of this process's session or of another
/// run's token (which [`Controller::check_input`] refuses); an input for another incarnation
/// of this agent (its successor's) is dropped.
fn next_input(ports: &mut AgentPorts, session: shared::Session) -> Option<Input> {
    ports
        .take_input()
        .filter(|i| i.session == session || i.session.token != session.token)
}

/// Steps on every input as soon as it arrives: lockstep, and realtime with `--trigger event`.
/// In realtime (`period_ns` given) the next input cannot come before the host's next deadline,
/// so the agent sleeps until [`ANTICIPATE`] before it and then waits (a spinning strategy
/// catches the input while it spins instead of paying a wake-up); the lateness it reports is
/// against the host's deadline for the tick.
fn on_input(
    ports: &mut AgentPorts,
    c: &mut Controller,
    period_ns: Option<u64>,
) -> Result<Exit, AgentError> {
    let mut next_due: Option<u64> = None;
    loop {
        if let Some(due) = next_due {
            sleep_until(due.saturating_sub(ANTICIPATE.as_nanos() as u64));
        }
        let woken = ports.wait(HOST_CHECK)?;
        let input = next_input(ports, c.args.session());
        if let Some(input) = input {
            c.check_input(ports, &input)?;
            if input.stop != 0 {
                return Ok(Exit::Stopped);
            }
            let mut out = c.handle(&input, ports.host_time(now_ns()))?;
            if let Some(p) = period_ns {
                let schedule = Schedule::new(ports.local_time(input.epoch_ns), p);
                let tick = input.measurement.tick;
                let now = now_ns();
                out.status.lateness_ns = now.saturating_sub(schedule.deadline(tick));
                // Never asleep for more than two periods, whatever the input says.
                next_due = Some(schedule.deadline(tick.saturating_add(1)).min(now + 2 * p));
            }
            c.send(ports, out, input.sent_ns)?;
        }
        // Only a real time-out (no wake-up at all) makes the agent look for the host: a wake-up
        // for an input already taken in the previous round is normal.
        if !woken && input.is_none() && !c.host_alive(ports) {
            return Ok(Exit::HostGone);
        }
    }
}

/// Wakes at its own absolute deadlines, half a period after the host's deadline for the tick
/// it expects next; steps on the newest input if there is a new one, and never waits for the
/// host: a late answer is simply late. The schedule follows the host's epoch, which the host
/// moves past its own stalls.
fn realtime(
    ports: &mut AgentPorts,
    c: &mut Controller,
    period_ns: u64,
) -> Result<Exit, AgentError> {
    let mut deadline = now_ns() + period_ns;
    let mut last_input_ns = now_ns();
    loop {
        sleep_until(deadline);
        let woke = now_ns();
        let newest = next_input(ports, c.args.session());
        if let Some(input) = &newest {
            c.check_input(ports, input)?;
            if input.stop != 0 {
                return Ok(Exit::Stopped);
            }
        }
        match newest {
            // Only a newer input is taken (link::Freshness): each tick is stepped once.
            Some(input) => {
                last_input_ns = woke;
                let tick = input.measurement.tick;
                let mut out = c.handle(&input, ports.host_time(woke))?;
                // The agent's own schedule: half a period after the host's, on the host's epoch
                // (which the host moves past its stalls).
                let schedule = Schedule::new(
                    ports
                        .local_time(input.epoch_ns)
                        .saturating_add(period_ns / 2),
                    period_ns,
                );
                out.status.lateness_ns = woke.saturating_sub(schedule.deadline(tick));
                c.send(ports, out, input.sent_ns)?;
                // Never asleep for more than two periods, whatever the input says.
                deadline = schedule
                    .deadline(tick.saturating_add(1))
                    .min(now_ns() + 2 * period_ns);
            }
            None => {
                if woke - last_input_ns > HOST_CHECK.as_nanos() as u64 {
                    if !c.host_alive(ports) {
                        return Ok(Exit::HostGone);
                    }
                    last_input_ns = woke;
                }
                // Nothing new yet: look again a tenth of a period later.
                deadline = woke + period_ns / 10;
            }
        }
        if deadline < now_ns() {
            // Overran the next deadline: take the next input as soon as it is there.
            deadline = now_ns();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use settings::{ControllerKind, FloatType};
    use sim::bank::initial_tips;

    fn no_count() -> u64 {
        0
    }

    fn controller() -> Controller {
        let scenario = Scenario::paper();
        let args = AgentSetup {
            line: AgentArgs {
                run: "unit".into(),
                agent: 2,
                source: settings::ScenarioArgs::default(),
                controller: ControllerKind::Paper,
                mode: HilMode::Lockstep,
                float: FloatType::F64,
                period_ns: 1_000_000,
                wait: settings::Wait::default(),
                trigger: Trigger::default(),
                neighbours: settings::Neighbours::Host,
                token: 0,
                incarnation: 0,
                rt: false,
                firmware_image: None,
                firmware_board: settings::Board::default(),
                firmware_serial: None,
            },
            agent: AgentId::from_index(1),
            scenario,
        };
        Controller::new(args, no_count, None, None)
    }

    fn input(c: &Controller, tick: u64) -> Input {
        let s = &c.args.scenario;
        let spec = &s.agents[1];
        let x = initial_tips(s)[1];
        let m = shared::Measurement {
            tick,
            t: tick as f64 * 1e-3,
            q: spec.q0,
            q_dot: [0.0; 2],
            x,
            agent: spec.id,
            reserved: Default::default(),
        };
        let sample = shared::NeighbourSample {
            sent_tick: -1,
            sent_t: -1e-3,
            dxh: [0.01, 0.02],
            dxh_dot: [0.0; 2],
            from: spec.neighbours[0].from,
            reserved: Default::default(),
        };
        let mut samples = [sample; shared::MAX_NEIGHBOURS];
        samples[0] = sample;
        Input {
            measurement: m,
            samples,
            n_samples: spec.neighbours.len() as u32,
            stop: 0,
            sent_ns: 0,
            epoch_ns: 0,
            session: c.args.session(),
            run_digest: link::run_digest(s, c.args.line.controller, c.args.line.float),
        }
    }

    #[test]
    fn a_non_finite_measurement_is_refused_the_torque_held_and_the_estimates_kept() {
        let mut c = controller();
        let good = c.handle(&input(&c, 0), 0).unwrap();
        assert_eq!(good.status.faults, Faults::empty());
        let mut bad = input(&c, 1);
        bad.measurement.q_dot[0] = f64::NAN;
        let refused = c.handle(&bad, 0).unwrap();
        assert_eq!(refused.status.faults, Faults::NON_FINITE_MEASUREMENT);
        assert_eq!(refused.status.refused, 1);
        assert_eq!(
            refused.output.command.tau, good.output.command.tau,
            "torque held"
        );
        assert_eq!(refused.output.command.tick, 1);
        assert_eq!(
            refused.output.telemetry, good.output.telemetry,
            "estimates unchanged"
        );
        // The next good tick goes on from the state the refused tick left untouched.
        let next = c.handle(&input(&c, 1), 0).unwrap();
        assert_eq!(next.status.faults, Faults::empty());
        assert!(next.output.telemetry.xh.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn a_measurement_for_another_agent_is_refused() {
        let mut c = controller();
        c.handle(&input(&c, 0), 0).unwrap();
        let mut bad = input(&c, 1);
        bad.measurement.agent = AgentId::new(999).unwrap();
        assert_eq!(
            c.handle(&bad, 0).unwrap().status.faults,
            Faults::WRONG_AGENT
        );
    }

    /// Ids as shared memory can hold them: 0, or past the run's agents.
    #[test]
    fn an_id_of_no_agent_is_refused_before_any_controller_sees_it() {
        let zero: AgentId = zerocopy::FromZeros::new_zeroed();
        let past = AgentId::new(7).unwrap();
        let mut c = controller();
        let good = input(&c, 0);
        let (me, agents) = (c.args.agent, c.args.scenario.agents.len());
        assert_eq!(agents, 6, "the paper scenario");
        let ids = |i: &Input| check_ids(&i.measurement, i.samples(), me, agents);
        assert_eq!(ids(&good), Ok(()));
        for (bad, fault) in [
            (zero, Faults::WRONG_AGENT),
            (past, Faults::WRONG_AGENT),
            (zero, Faults::BAD_NEIGHBOUR_SAMPLE),
            (past, Faults::BAD_NEIGHBOUR_SAMPLE),
        ] {
            let mut i = good;
            if fault == Faults::WRONG_AGENT {
                i.measurement.agent = bad;
            } else {
                i.samples[0].from = bad;
            }
            assert_eq!(ids(&i), Err(fault), "{bad:?}");
            // Before the core is built, and after.
            assert_eq!(c.handle(&i, 0).unwrap().status.faults, fault);
        }
        assert_eq!(c.handle(&good, 0).unwrap().status.faults, Faults::empty());
        let mut i = good;
        i.samples[0].from = zero;
        assert_eq!(
            c.handle(&i, 0).unwrap().status.faults,
            Faults::BAD_NEIGHBOUR_SAMPLE
        );
    }

    #[test]
    fn an_agent_that_never_stepped_holds_zero_torque() {
        let mut c = controller();
        let mut bad = input(&c, 0);
        bad.measurement.x[0] = f64::INFINITY;
        let o = c.handle(&bad, 0).unwrap();
        assert_ne!(o.status.faults, Faults::empty());
        assert_eq!(o.output.command.tau, [0.0; 2]);
    }

    #[test]
    fn an_absurd_first_position_does_not_become_the_observer_start() {
        let mut c = controller();
        let mut bad = input(&c, 0);
        bad.measurement.x[0] = 1e300;
        let o = c.handle(&bad, 0).unwrap();
        assert_eq!(o.status.faults, Faults::IMPLAUSIBLE_MEASUREMENT);
        // The next, plausible measurement builds the core: x̂(0) is that x, not 1e300.
        let good = input(&c, 1);
        let o = c.handle(&good, 0).unwrap();
        assert_eq!(o.status.faults, Faults::empty());
        assert!(
            o.output.telemetry.xh.iter().all(|v| v.abs() < 10.0),
            "{:?}",
            o.output.telemetry.xh
        );
    }
}
