//! The iceoryx2 ports both sides share, set up once before any loop on [`shm`]'s per-run
//! configuration and nodes: per agent and direction one service holding the latest value
//! (sample and hold, as the signals are), and the wake-ups of [`shm::wake`]. Both sides open
//! every service through the functions here, so their settings always agree. The services are
//! blackboards ([`Transport::Boards`], the default): an update and a read are copies into and
//! out of shared memory, and nothing in the loop allocates. For agents on other hosts they are
//! publish-subscribe topics ([`Transport::Topics`]), which iceoryx2's link tunnel relays and
//! whose samples allocate (iceoryx2 0.10).
//!
//! Over 800 lines, and one thing: the run's layout on shared memory as both ends see it. The
//! host's ports ([`HostPorts`]) and the agent's ([`AgentPorts`]) open the same names with the
//! same sizes in the same order (the stamp before the services, the doorbells before both), and
//! that agreement is what this file keeps; split in two, each half would have to repeat it.

use crate::clock::HostClock;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use shared::AgentId;
use shm::board::{self, Board, Event, EventSize, Inbox, Outbox, Topic, TopicSize, LINK_PORTS};
use shm::wake::{Cores, Doorbells, Ringer, Wait, Waiter};
use shm::DoorbellError;
use shm::{agent_node, await_open, Input, Ipc, LinkError, Output, ATTACH_WAIT, HOST_WAIT};
use std::rc::Rc;

/// Whether service `name` of a run is one that [`Transport::Topics`] uses, so one that a link
/// process relays to other hosts: the host's announcements and wake-up, and each agent's
/// wake-up and topics, and their peer topics ([`crate::peer`]). Nothing else of a run (its
/// blackboards) needs to or can cross.
pub fn relayed(name: &str) -> bool {
    let Some(rest) = name.strip_prefix("agent") else {
        return name == ANNOUNCE || name == HOST_WAKE;
    };
    let (id, what) = rest.split_once('/').unwrap_or((rest, ""));
    let number = !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit());
    let topic = |w: &str| {
        what.strip_prefix(w)
            .and_then(|inc| inc.strip_prefix('/'))
            .is_some_and(|inc| !inc.is_empty() && inc.bytes().all(|b| b.is_ascii_digit()))
    };
    number && (what == "wake" || what == crate::peer::TOPIC || topic("in") || topic("out"))
}

/// The name of board `what` of agent `id`'s process `incarnation` (`agent3/input/0`, …).
fn board_name(id: AgentId, incarnation: u32, what: &str) -> String {
    format!("{}/{what}/{incarnation}", agent_node(id))
}

/// Creates agent `id`'s board `what`, holding `initial` (the host creates every board of a run
/// before any agent connects). One writer (iceoryx2's limit for a blackboard) and one reader: a
/// second process for an agent (a duplicate started by hand, a stale one) cannot open its
/// port. A restarted process joins once the lost one is killed and its resources cleaned.
fn create_board<T>(
    node: &Node<Ipc>,
    id: AgentId,
    incarnation: u32,
    what: &str,
    initial: T,
) -> Result<Board, LinkError>
where
    T: Copy + std::fmt::Debug + ZeroCopySend + 'static,
{
    board::create_board(node, &board_name(id, incarnation, what), 1, initial)
}

/// Opens board `what` of agent `id`'s process `incarnation`; `None` while its host has not
/// created it yet.
fn open_board(
    node: &Node<Ipc>,
    id: AgentId,
    incarnation: u32,
    what: &str,
) -> Result<Option<Board>, LinkError> {
    board::open_board(node, &board_name(id, incarnation, what), 1)
}

/// The run's stamp board: the host's [`Stamp`], which an agent on this machine reads before it
/// opens its ports. A board admits one reader and one writer, so a process of another run or
/// scenario that opened an agent's ports would keep the right one out; this board's readers
/// come and go, any number at once up to [`STAMP_READERS`].
const STAMP_BOARD: &str = "host/stamp";
/// Readers the stamp board admits at once.
const STAMP_READERS: usize = 2 * shm::MAX_AGENTS;
/// Its entries.
const TOKEN_KEY: u8 = 0;
const DIGEST_KEY: u8 = 1;

/// Creates the run's stamp board, holding `stamp`.
fn create_stamp_board(node: &Node<Ipc>, stamp: Stamp) -> Result<Board, LinkError> {
    board::create_u64s(
        node,
        STAMP_BOARD,
        STAMP_READERS,
        [(TOKEN_KEY, stamp.token), (DIGEST_KEY, stamp.run_digest)],
    )
}

/// The stamp on the run's stamp board.
fn read_stamp(board: &Board) -> Result<Stamp, LinkError> {
    let [token, run_digest] = board::read_u64s(board, [TOKEN_KEY, DIGEST_KEY])?;
    Ok(Stamp { token, run_digest })
}

/// How one agent's per-tick data travels between the host and the agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transport {
    /// Blackboards in this machine's shared memory (the default): a copy in, a copy out, no
    /// allocation, µs ticks.
    Boards,
    /// Publish-subscribe topics, woken by iceoryx2 events: the patterns iceoryx2's link tunnel
    /// relays to other hosts (`sim-link`; blackboards it skips). iceoryx2 0.10 allocates for
    /// every sample, so these loops do.
    Topics,
}

/// The name of topic `what` of agent `id`'s process `incarnation` (`agent3/in/0`, …).
fn topic_name(id: AgentId, incarnation: u32, what: &str) -> String {
    format!("{}/{what}/{incarnation}", agent_node(id))
}

/// Creates agent `id`'s topic `what` (the host makes every topic of its remote agents).
fn create_topic<T>(
    node: &Node<Ipc>,
    id: AgentId,
    incarnation: u32,
    what: &str,
) -> Result<Topic<T>, LinkError>
where
    T: Copy + std::fmt::Debug + ZeroCopySend + 'static,
{
    board::create_topic(
        node,
        &topic_name(id, incarnation, what),
        TopicSize::SIGNAL,
        false,
    )
}

/// Opens topic `what` of agent `id`'s process `incarnation`; `None` while nobody made it (on
/// another host: until the link has mirrored it). Its settings are whoever made it: the host's,
/// or the link's defaults for a mirror.
fn open_topic<T>(
    node: &Node<Ipc>,
    id: AgentId,
    incarnation: u32,
    what: &str,
) -> Result<Option<Topic<T>>, LinkError>
where
    T: Copy + std::fmt::Debug + ZeroCopySend + 'static,
{
    board::open_topic(node, &topic_name(id, incarnation, what))
}

/// What a host and each of its agents must agree on to run the same controllers: the scenario
/// ([`scenario::Scenario::digest`]), the controller and the float type. Every input carries the
/// host's, every output the agent's; either side refuses the other's if they differ.
pub fn run_digest(
    scenario: &scenario::Scenario,
    controller: sim::ControllerKind,
    float: sim::FloatType,
) -> u64 {
    let mut d = gate::Digest::default();
    d.update(&scenario.digest().to_le_bytes());
    // The names the command line uses: the same words on both sides, whatever the build.
    d.update(settings::flag_value(&controller).as_bytes());
    d.update(b"/");
    d.update(settings::flag_value(&float).as_bytes());
    d.0
}

/// The event that wakes agent `id` (its input is there).
pub fn agent_wake(node: &Node<Ipc>, id: AgentId) -> Result<Event, LinkError> {
    let size = EventSize {
        notifiers: 2,
        listeners: 2,
        nodes: None,
    };
    board::event(node, &agent_wake_name(id), size)
}

/// The name of the service on which agents announce themselves.
const ANNOUNCE: &str = "host/announce";
/// The name of the host's wake-up.
const HOST_WAKE: &str = "host/wake";

/// The name of agent `id`'s wake-up.
fn agent_wake_name(id: AgentId) -> String {
    format!("{}/wake", agent_node(id))
}

/// How long a process that could not open its ports keeps its announcement up.
pub const ANNOUNCE_LINGER: std::time::Duration = std::time::Duration::from_millis(250);

/// The service on which every agent process announces itself once ([`shared::Announce`]):
/// room for several processes per agent, so that a duplicate is heard before its ports fail.
pub fn announce_service(
    node: &Node<Ipc>,
    agents: usize,
) -> Result<Topic<shared::Announce>, LinkError> {
    let size = TopicSize {
        publishers: 4 * agents + 4 + LINK_PORTS,
        subscribers: 1 + LINK_PORTS,
        nodes: 4 * agents + 8,
        buffer: 4 * agents + 4,
        history: 0,
    };
    board::create_topic(node, ANNOUNCE, size, true)
}

/// The event that wakes the host (an output is there); every agent notifies it.
pub fn host_wake(node: &Node<Ipc>, agents: usize) -> Result<Event, LinkError> {
    let size = EventSize {
        notifiers: 2 * agents + 2,
        listeners: 2,
        nodes: Some(2 * agents + 4),
    };
    board::event(node, HOST_WAKE, size)
}

/// An input for agent `id` of `session` and `run_digest` with nothing in it: the base of every
/// input and stop message the host sends, and (of no session) the boards' value before anything
/// was written, never taken ([`Inbox`]).
pub fn blank_input(id: AgentId, session: shared::Session, run_digest: u64) -> Input {
    let sample = sim::bank::idle_output(id).sample;
    Input {
        measurement: shared::Measurement {
            tick: 0,
            t: 0.0,
            q: [0.0; 2],
            q_dot: [0.0; 2],
            x: [0.0; 2],
            agent: id,
            reserved: Default::default(),
        },
        samples: [sample; shared::MAX_NEIGHBOURS],
        n_samples: 0,
        stop: 0,
        sent_ns: 0,
        epoch_ns: 0,
        session,
        run_digest,
    }
}

/// An output of agent `id` with nothing in it (idle torque and telemetry).
pub fn blank_output(id: AgentId) -> Output {
    Output {
        output: sim::bank::idle_output(id),
        status: shared::AgentStatus::default(),
    }
}

/// What a run is: its token and what its host runs. Every input carries it, and the run's stamp
/// board holds it ([`STAMP_BOARD`]), so that a process started for another run (a mistyped
/// `--token`) or another scenario leaves before it opens an agent's ports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stamp {
    /// The run's token.
    pub token: u64,
    /// What the host runs ([`run_digest`]).
    pub run_digest: u64,
}

impl Stamp {
    /// The stamp `input` carries.
    pub fn of(input: &Input) -> Self {
        Self {
            token: input.session.token,
            run_digest: input.run_digest,
        }
    }

    /// The stamp of a process of `session` that runs `run_digest`.
    pub fn of_process(session: shared::Session, run_digest: u64) -> Self {
        Self {
            token: session.token,
            run_digest,
        }
    }
}

/// How a run's processes wait and wake each other ([`shm::wake`]), and the cores they share.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Waking {
    /// The strategy.
    pub wait: Wait,
    /// The machine's CPUs and the run's processes.
    pub cores: Cores,
}

/// The host's ports to one agent, and that agent's two services (to see whether it is there).
pub struct HostAgentPorts {
    /// Inputs out.
    pub input: Outbox<Input>,
    /// Outputs in.
    pub output: Inbox<Output>,
    /// Its wake-up.
    pub wake: Ringer,
    services: Services,
}

/// An agent's two services, of its transport.
enum Services {
    Boards {
        input: Board,
        output: Board,
    },
    Topics {
        _input: Topic<Input>,
        _output: Topic<Output>,
    },
}

/// The services of agent `id`'s process `incarnation`, made by the host, and the host's ends.
fn host_ends(
    node: &Node<Ipc>,
    id: AgentId,
    incarnation: u32,
    transport: Transport,
) -> Result<(Outbox<Input>, Inbox<Output>, Services), LinkError> {
    Ok(match transport {
        Transport::Boards => {
            let input = create_board(
                node,
                id,
                incarnation,
                "input",
                blank_input(id, Default::default(), 0),
            )?;
            let output = create_board(node, id, incarnation, "output", blank_output(id))?;
            (
                Outbox::open(&input)?,
                Inbox::open(&output)?,
                Services::Boards { input, output },
            )
        }
        Transport::Topics => {
            let input = create_topic::<Input>(node, id, incarnation, "in")?;
            let output = create_topic::<Output>(node, id, incarnation, "out")?;
            (
                Outbox::publish(&input)?,
                Inbox::subscribe(&output)?,
                Services::Topics {
                    _input: input,
                    _output: output,
                },
            )
        }
    })
}

impl HostAgentPorts {
    /// Makes the services of agent `id`'s process `incarnation` (a restart) and moves the host's
    /// ends to them. New names, because a killed writer's entry stays taken in iceoryx2 0.10
    /// (its handle is never returned, dead-node clean-up or not); the old services go with
    /// their last handle. Outside the loop: a restart allocates.
    pub fn renew(
        &mut self,
        node: &Node<Ipc>,
        id: AgentId,
        incarnation: u32,
    ) -> Result<(), LinkError> {
        (self.input, self.output, self.services) =
            host_ends(node, id, incarnation, self.transport())?;
        Ok(())
    }

    /// The agent's transport.
    pub fn transport(&self) -> Transport {
        match self.services {
            Services::Boards { .. } => Transport::Boards,
            Services::Topics { .. } => Transport::Topics,
        }
    }

    /// Whether the agent is connected as its boards see it (it reads its input and writes its
    /// output); `None` on topics, whose counts include a link process's ports: there the
    /// agent's announcement says it.
    pub fn connected(&self) -> Option<bool> {
        match &self.services {
            Services::Boards { input, output } => Some(
                input.dynamic_config().number_of_readers() >= 1
                    && output.dynamic_config().number_of_writers() >= 1,
            ),
            Services::Topics { .. } => None,
        }
    }
}

/// The host's ports: one set per agent, and the host's own wake-up and announcements.
pub struct HostPorts {
    /// Per agent, in agent order.
    pub agents: Vec<HostAgentPorts>,
    /// The host's wake-up.
    pub waiter: Waiter,
    /// The agents' announcements.
    pub announcements: Subscriber<Ipc, shared::Announce, ()>,
    /// `--neighbours peer`: every agent's peer topic (the host makes them; only agents use them).
    _peer_topics: Vec<Topic<crate::peer::Peer>>,
    /// The run's stamp, for the agents to read.
    _stamp: Board,
}

impl HostPorts {
    /// Creates every service and wake-up of run `run`'s `agents` agents, and the host's ports;
    /// the agents in `remote` get [`Transport::Topics`], the others boards; peer topics when
    /// the agents carry their neighbour data themselves.
    pub fn open(
        node: &Node<Ipc>,
        run: &str,
        agents: usize,
        waking: Waking,
        remote: &[AgentId],
        neighbours: settings::Neighbours,
        stamp: Stamp,
    ) -> Result<Self, LinkError> {
        let bells = match waking.wait {
            Wait::Event => {
                // A killed host of this run name may have left its doorbells: gone, or agents
                // would take them for ours and refuse (the caller holds the run's lock).
                let path = Doorbells::path(run);
                match std::fs::remove_file(&path) {
                    Err(cause) if cause.kind() != std::io::ErrorKind::NotFound => {
                        return Err(DoorbellError::Io { path, cause }.into());
                    }
                    _ => None,
                }
            }
            _ => Some(Rc::new(Doorbells::create(run, agents)?)),
        };
        let waiter = match &bells {
            None => Waiter::Event(
                Box::new(
                    host_wake(node, agents)?
                        .listener_builder()
                        .create()
                        .map_err(LinkError::of(HOST_WAKE))?,
                ),
                HOST_WAKE.to_owned(),
            ),
            Some(b) => Waiter::bell(b.clone(), b.host(), waking.wait, waking.cores),
        };
        let announcements = announce_service(node, agents)?
            .subscriber_builder()
            .buffer_size(4 * agents + 4)
            .create()
            .map_err(LinkError::of(ANNOUNCE))?;
        // Before the agents' services: an agent that finds them finds the stamp.
        let _stamp = create_stamp_board(node, stamp)?;
        // Before the agents' services: an agent that finds its services on this machine finds
        // the peer topics too, if there are any.
        let _peer_topics = match neighbours {
            settings::Neighbours::Host => Vec::new(),
            settings::Neighbours::Peer => AgentId::all(agents)
                .map(|id| crate::peer::create_topic(node, id, agents))
                .collect::<Result<_, _>>()?,
        };
        let agents: Vec<HostAgentPorts> = AgentId::all(agents)
            .map(|id| {
                let transport = if remote.contains(&id) {
                    Transport::Topics
                } else {
                    Transport::Boards
                };
                let (input, output, services) = host_ends(node, id, 0, transport)?;
                let wake = match &bells {
                    None => {
                        let name = agent_wake_name(id);
                        let notifier = agent_wake(node, id)?
                            .notifier_builder()
                            .create()
                            .map_err(LinkError::of(&name))?;
                        Ringer::Event(Box::new(notifier), name)
                    }
                    Some(b) => Ringer::Bell {
                        bells: b.clone(),
                        line: id.index(),
                    },
                };
                Ok(HostAgentPorts {
                    input,
                    output,
                    wake,
                    services,
                })
            })
            .collect::<Result<_, LinkError>>()?;
        Ok(Self {
            agents,
            waiter,
            announcements,
            _peer_topics,
            _stamp,
        })
    }

    /// Agent `id`'s ports.
    pub fn agent(&self, id: AgentId) -> &HostAgentPorts {
        &self.agents[id.index()]
    }

    /// Waits up to `timeout` for an agent's wake-up; whether one came. With an agent on topics
    /// it only looks, then sleeps [`RELAY_POLL`]: relayed wake-ups are coalesced and can come
    /// before the outputs they announce, so the outputs are polled for.
    pub fn wait(&mut self, timeout: std::time::Duration) -> Result<bool, LinkError> {
        if self
            .agents
            .iter()
            .any(|a| a.transport() == Transport::Topics)
        {
            let woken = self.waiter.wait(std::time::Duration::ZERO)?;
            std::thread::sleep(RELAY_POLL.min(timeout));
            Ok(woken)
        } else {
            self.waiter.wait(timeout)
        }
    }
}

/// How long an agent on topics hears nothing from its host before it takes the host for gone:
/// another host's node is not visible through the link, so silence is the only sign. Longer
/// than any lockstep wait for another agent's answer (the host refuses `--agent-timeout-ms`
/// at or above it with remote agents).
pub const REMOTE_HOST_SILENCE: std::time::Duration = std::time::Duration::from_secs(5);

/// How long a side on topics keeps looking for data after a wake-up that found none: through
/// the link a relayed notification can overtake the sample it announces (the tunnel moves each
/// service on its own), so the wake-up is a hint and the data decide. It looks every
/// [`RELAY_POLL`]: an iceoryx2 event's own time-out is counted in kernel ticks (4 ms here),
/// whatever is asked.
pub const RELAY_SLICE: std::time::Duration = std::time::Duration::from_millis(1);
/// See [`RELAY_SLICE`].
pub const RELAY_POLL: std::time::Duration = std::time::Duration::from_micros(20);

/// How often an agent on topics says its announcement again until its first input.
const ANNOUNCE_AGAIN: u64 = 100_000_000;

/// One agent's ports.
pub struct AgentPorts {
    /// Its announcement (kept open while it runs; said again on topics until the first input).
    announce: Publisher<Ipc, shared::Announce, ()>,
    me: shared::Announce,
    /// Its inputs.
    input: Inbox<Input>,
    /// Its outputs.
    pub output: Outbox<Output>,
    /// Its wake-up.
    pub waiter: Waiter,
    /// The host's wake-up.
    pub host: Ringer,
    transport: Transport,
    /// The host's run lock, whose holder is the host: there exactly on boards (one machine).
    host_lock: Option<shm::private::HostWatch>,
    /// When it opened its ports, and when an input last came.
    opened_ns: u64,
    last_input_ns: Option<u64>,
    announced_ns: u64,
    /// On topics: the host's clock, which on another machine counts from another boot.
    host_clock: HostClock,
}

/// The two services of agent `id`'s process `incarnation`: boards, or topics (all that reach
/// another host).
fn open_services(
    node: &Node<Ipc>,
    id: AgentId,
    incarnation: u32,
) -> Result<Option<Services>, LinkError> {
    if let (Some(input), Some(output)) = (
        open_board(node, id, incarnation, "input")?,
        open_board(node, id, incarnation, "output")?,
    ) {
        return Ok(Some(Services::Boards { input, output }));
    }
    Ok(
        match (
            open_topic::<Input>(node, id, incarnation, "in")?,
            open_topic::<Output>(node, id, incarnation, "out")?,
        ) {
            (Some(input), Some(output)) => Some(Services::Topics {
                _input: input,
                _output: output,
            }),
            _ => None,
        },
    )
}

/// An agent started with another `--wait` than its host's.
#[derive(Debug, thiserror::Error)]
#[error("this agent was told --wait {}, but the host {}: start the agent with the host's --wait", settings::flag_value(agent), if *host_rings_doorbells { "rings doorbells (--wait futex, spin-then-wait or busy)" } else { "wakes agents with iceoryx2 events (--wait event; always for agents on topics, which may be on another host)" })]
pub struct WaitMismatch {
    /// The agent's strategy.
    pub agent: Wait,
    /// Whether the host made doorbells (every strategy but `event`).
    pub host_rings_doorbells: bool,
}

/// Why an agent's ports did not open.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// Setting them up failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The host's run is another than this process was started for (its token, or what it
    /// runs): the process announced itself, so that the host names it, and opened no port.
    #[error("the host's run is another (its stamp: {host:?})")]
    OtherRun {
        /// The host's stamp.
        host: Stamp,
    },
    /// The host wakes its agents another way than this process was told.
    #[error("run `{run}`, agent {agent}")]
    Wait {
        /// The run.
        run: String,
        /// The agent.
        agent: AgentId,
        /// How they differ.
        #[source]
        cause: WaitMismatch,
    },
    /// The host's run lock cannot be watched (the host's death is seen through it).
    #[error("watching the host's run lock")]
    HostLock(#[source] shm::private::PrivateError),
}

impl AgentPorts {
    /// Opens agent `id`'s services (of run `run` of `agents` agents) and wake-ups once the host
    /// has made them (waiting up to [`HOST_WAIT`] for a host that has not started yet), then
    /// announces it as of `session`, running `run_digest`. It only opens what the host made:
    /// on another host the link mirrors each of them, and one the agent made itself would race
    /// the mirror. On this machine it first reads the host's stamp, and opens no port of a run
    /// that is not its own ([`OpenError::OtherRun`]).
    pub fn open(
        node: &Node<Ipc>,
        run: &str,
        id: AgentId,
        agents: usize,
        session: shared::Session,
        run_digest: u64,
        waking: Waking,
    ) -> Result<Self, OpenError> {
        let until = std::time::Instant::now() + HOST_WAIT;
        let announce = await_open(run, id, until, || {
            board::open_topic::<shared::Announce>(node, ANNOUNCE)
        })?;
        let announce = announce
            .publisher_builder()
            .create()
            .map_err(LinkError::of(ANNOUNCE))?;
        let me = shared::Announce {
            agent: id,
            reserved: 0,
            pid: std::process::id(),
            session,
            run_digest,
        };
        let mine = Stamp::of_process(session, run_digest);
        let ports = (|| {
            let services = await_open(run, id, until, || {
                open_services(node, id, session.incarnation)
            })?;
            if let Services::Boards { .. } = services {
                let board = await_open(run, id, until, || {
                    board::open_board(node, STAMP_BOARD, STAMP_READERS)
                })?;
                let host = read_stamp(&board)?;
                if host != mine {
                    return Err(OpenError::OtherRun { host });
                }
            }
            // The host makes its doorbells before its services: by now they are there if it
            // uses them (never on another host). An agent told another way of waiting than its
            // host's would miss every wake-up and answer only at its time-outs: refused here,
            // said plainly.
            let host_rings_doorbells = Doorbells::path(run).exists();
            if host_rings_doorbells == (waking.wait == Wait::Event) {
                return Err(OpenError::Wait {
                    run: run.to_owned(),
                    agent: id,
                    cause: WaitMismatch {
                        agent: waking.wait,
                        host_rings_doorbells,
                    },
                });
            }
            let (waiter, host) = match waking.wait {
                Wait::Event => {
                    let name = agent_wake_name(id);
                    let mine = await_open(run, id, until, || board::open_event(node, &name))?;
                    let host = await_open(run, id, until, || board::open_event(node, HOST_WAKE))?;
                    let listener = mine
                        .listener_builder()
                        .create()
                        .map_err(LinkError::of(&name))?;
                    let notifier = host
                        .notifier_builder()
                        .create()
                        .map_err(LinkError::of(HOST_WAKE))?;
                    (
                        Waiter::Event(Box::new(listener), name),
                        Ringer::Event(Box::new(notifier), HOST_WAKE.to_owned()),
                    )
                }
                _ => {
                    let b = Rc::new(Doorbells::open(run, agents).map_err(LinkError::from)?);
                    (
                        Waiter::bell(b.clone(), id.index(), waking.wait, waking.cores),
                        Ringer::Bell {
                            line: b.host(),
                            bells: b,
                        },
                    )
                }
            };
            let (input, output, transport, host_lock) = match &services {
                Services::Boards { input, output } => (
                    Inbox::open(input)?,
                    Outbox::open(output)?,
                    Transport::Boards,
                    Some(
                        shm::private::watch_host(&shm::private::folder(), run)
                            .map_err(OpenError::HostLock)?,
                    ),
                ),
                Services::Topics { _input, _output } => (
                    Inbox::subscribe(_input)?,
                    Outbox::publish(_output)?,
                    Transport::Topics,
                    None,
                ),
            };
            Ok::<_, OpenError>((input, output, waiter, host, transport, host_lock))
        })();
        // Said once the services are there (so that a host hears of a duplicate before its
        // ports fail), and even when they failed; their failure is the one to report.
        let said = announce.send_copy(me).map_err(LinkError::of(ANNOUNCE));
        match ports {
            Ok((input, output, waiter, host, transport, host_lock)) => Ok(said.map(|_| Self {
                announce,
                me,
                input,
                output,
                waiter,
                host,
                transport,
                host_lock,
                opened_ns: timing::now_ns(),
                last_input_ns: None,
                announced_ns: timing::now_ns(),
                host_clock: HostClock::default(),
            })?),
            Err(e) => {
                // A refused process (a duplicate) keeps its announcement up a moment, so that a
                // running host hears of it before the sample goes with its publisher.
                std::thread::sleep(ANNOUNCE_LINGER);
                Err(e)
            }
        }
    }

    /// Waits up to `timeout` for a wake-up; whether one came. On topics a wake-up that finds no
    /// input yet is followed by looks every [`RELAY_POLL`] for up to [`RELAY_SLICE`]: a relayed
    /// wake-up can overtake the input it announces.
    pub fn wait(&mut self, timeout: std::time::Duration) -> Result<bool, LinkError> {
        let woken = self.waiter.wait(timeout)?;
        if woken && self.transport == Transport::Topics {
            let until = std::time::Instant::now() + RELAY_SLICE;
            while !self.input.has_new() && std::time::Instant::now() < until {
                std::thread::sleep(RELAY_POLL);
            }
        }
        Ok(woken)
    }

    /// The input written since the last look, if any.
    pub fn take_input(&mut self) -> Option<Input> {
        let input = self.input.take();
        if let Some(i) = &input {
            let now = timing::now_ns();
            self.last_input_ns = Some(now);
            if self.transport == Transport::Topics {
                self.host_clock.observe(now, i.sent_ns);
            }
        }
        input
    }

    /// Inputs refused as not newer than the last one taken ([`Freshness`]).
    pub fn stale_inputs(&self) -> u64 {
        self.input.stale()
    }

    /// A time of the host's clock (an input's `epoch_ns`) in this process's.
    pub fn local_time(&self, host_ns: u64) -> u64 {
        self.host_clock.local(host_ns)
    }

    /// How this agent's data travel to and from its host.
    pub fn transport(&self) -> Transport {
        self.transport
    }

    /// A time of this process's clock in the host's (an output's `sent_ns`).
    pub fn host_time(&self, local_ns: u64) -> u64 {
        self.host_clock.host(local_ns)
    }

    /// Whether the host is still there, asked after a silence: it holds its run lock (boards), or
    /// (topics: the host may be on another host) it spoke within [`REMOTE_HOST_SILENCE`], or
    /// it has not spoken yet and [`ATTACH_WAIT`] is not over; until the first input the
    /// announcement is said again, since a relayed one can be lost while the link connects.
    pub fn host_alive(&mut self) -> bool {
        if let Some(lock) = &mut self.host_lock {
            return lock.host_alive();
        }
        let now = timing::now_ns();
        match self.last_input_ns {
            Some(t) => now - t < REMOTE_HOST_SILENCE.as_nanos() as u64,
            None => {
                if now - self.announced_ns >= ANNOUNCE_AGAIN {
                    let _ = self.announce.send_copy(self.me);
                    self.announced_ns = now;
                }
                now - self.opened_ns < ATTACH_WAIT.as_nanos() as u64
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The link relays exactly the services of the topic transport: not the boards, nor
    /// anything else that happens to share the run's prefix.
    #[test]
    fn only_the_topic_transport_is_relayed() {
        let id = AgentId::from_index(11);
        for name in [
            topic_name(id, 0, "in"),
            topic_name(id, 7, "out"),
            format!("{}/wake", agent_node(id)),
            crate::peer::topic_name(id),
            "host/announce".into(),
            "host/wake".into(),
        ] {
            assert!(relayed(&name), "{name} is relayed");
        }
        for name in [
            board_name(id, 0, "input"),
            board_name(id, 0, "output"),
            "agent/in/0".into(),
            "agent3/in/".into(),
            "agent3/in/x".into(),
            "agentx/wake".into(),
            "agent3/wake/0".into(),
            "agent3/peer/0".into(),
            "agent/peer".into(),
            "host/other".into(),
            "something/else".into(),
        ] {
            assert!(!relayed(&name), "{name} is not relayed");
        }
    }

    #[test]
    fn the_run_digest_tells_scenario_controller_and_float_apart() {
        use sim::{ControllerKind::*, FloatType::*};
        let paper = scenario::Scenario::paper();
        let shorter = paper.clone().with_duration(1.0).unwrap();
        let all = [
            run_digest(&paper, Paper, F64),
            run_digest(&paper, Baseline, F64),
            run_digest(&paper, Paper, F32),
            run_digest(&shorter, Paper, F64),
        ];
        for (i, a) in all.iter().enumerate() {
            assert!(all[..i].iter().all(|b| b != a), "{all:x?}");
        }
        assert_eq!(run_digest(&paper, Paper, F64), all[0], "deterministic");
    }
}
