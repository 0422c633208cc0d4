//! The iceoryx2 ports both sides share, set up once before any loop on [`crate::shm`]'s
//! per-run configuration and nodes: per agent and direction one service holding the latest value (sample and hold, as the signals are), and the wake-ups of
//! [`crate::wake`]. Both sides open every service through the functions here, so their settings
//! always agree. The services are blackboards ([`Transport::Boards`], the default): an update
//! and a read are copies into and out of shared memory, and nothing in the loop allocates. For
//! agents on other hosts they are publish-subscribe topics ([`Transport::Topics`]), which
//! iceoryx2's link tunnel relays and whose samples allocate (iceoryx2 0.10).

use crate::shm::{
    agent_node, await_open, ctx, failed, open_publish_subscribe, opened, service_name, Input, Ipc,
    LinkError, Output, Topic, ATTACH_WAIT, HOST_WAIT, LINK_PORTS,
};
use crate::wake::{Cores, Doorbells, Ringer, Wait, Waiter};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::reader::{BlackboardValue, EntryHandle, Reader};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::writer::{EntryHandleMut, Writer};
use iceoryx2::prelude::*;
use shared::AgentId;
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

/// A blackboard of the run: one entry ([`ENTRY`]) holding the latest value of one signal.
pub type Board = iceoryx2::service::port_factory::blackboard::PortFactory<Ipc, u8>;

/// The key of a board's one entry.
pub const ENTRY: u8 = 0;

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
    let name = board_name(id, incarnation, what);
    ctx(
        node.service_builder(&service_name(&name)?)
            .blackboard_creator::<u8>()
            .max_readers(1)
            .add::<T>(ENTRY, initial)
            .create(),
        format!("creating board `{name}`"),
    )
}

/// Opens board `what` of agent `id`'s process `incarnation`; `None` while its host has not
/// created it yet.
fn open_board(
    node: &Node<Ipc>,
    id: AgentId,
    incarnation: u32,
    what: &str,
) -> Result<Option<Board>, LinkError> {
    open_named_board(node, &board_name(id, incarnation, what), 1)
}

/// Opens board `name` of at least `readers` readers; `None` while it is not there.
fn open_named_board(
    node: &Node<Ipc>,
    name: &str,
    readers: usize,
) -> Result<Option<Board>, LinkError> {
    opened(
        node.service_builder(&service_name(name)?)
            .blackboard_opener::<u8>()
            .max_readers(readers)
            .open(),
        || format!("opening board `{name}`"),
    )
}

/// The run's stamp board: the host's [`Stamp`], which an agent on this machine reads before it
/// opens its ports. A board admits one reader and one writer, so a process of another run or
/// scenario that opened an agent's ports would keep the right one out; this board's readers
/// come and go, any number at once up to [`STAMP_READERS`].
const STAMP_BOARD: &str = "host/stamp";
/// Readers the stamp board admits at once.
const STAMP_READERS: usize = 2 * crate::shm::MAX_AGENTS;
/// Its entries.
const TOKEN_KEY: u8 = 0;
const DIGEST_KEY: u8 = 1;

/// Creates the run's stamp board, holding `stamp`.
fn create_stamp_board(node: &Node<Ipc>, stamp: Stamp) -> Result<Board, LinkError> {
    ctx(
        node.service_builder(&service_name(STAMP_BOARD)?)
            .blackboard_creator::<u8>()
            .max_readers(STAMP_READERS)
            .add::<u64>(TOKEN_KEY, stamp.token)
            .add::<u64>(DIGEST_KEY, stamp.run_digest)
            .create(),
        format!("creating board `{STAMP_BOARD}`"),
    )
}

/// The stamp on the run's stamp board.
fn read_stamp(board: &Board) -> Result<Stamp, LinkError> {
    let reader = ctx(board.reader_builder().create(), "stamp reader")?;
    let entry = |key| ctx(reader.entry::<u64>(&key), "stamp entry").map(|e| *e.get());
    Ok(Stamp {
        token: entry(TOKEN_KEY)?,
        run_digest: entry(DIGEST_KEY)?,
    })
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

/// Samples a topic's subscriber holds (overflow drops the oldest, so the newest is always
/// there): a few, so that a relayed burst costs one look, not one per sample.
const TOPIC_BUFFER: usize = 4;

/// The name of topic `what` of agent `id`'s process `incarnation` (`agent3/in/0`, …).
fn topic_name(id: AgentId, incarnation: u32, what: &str) -> String {
    format!("{}/{what}/{incarnation}", agent_node(id))
}

/// Creates agent `id`'s topic `what` (the host makes every topic of its remote agents). The
/// newest sample is kept for a subscriber that comes late (history 1), and overflow drops the
/// oldest: the signals are sample and hold.
fn create_topic<T>(
    node: &Node<Ipc>,
    id: AgentId,
    incarnation: u32,
    what: &str,
) -> Result<Topic<T>, LinkError>
where
    T: Copy + std::fmt::Debug + ZeroCopySend + 'static,
{
    let name = topic_name(id, incarnation, what);
    ctx(
        node.service_builder(&service_name(&name)?)
            .publish_subscribe::<T>()
            .max_publishers(1 + LINK_PORTS)
            .max_subscribers(1 + LINK_PORTS)
            .max_nodes(2 + LINK_PORTS)
            .history_size(1)
            .subscriber_max_buffer_size(TOPIC_BUFFER)
            .enable_safe_overflow(true)
            .create(),
        format!("creating topic `{name}`"),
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
    open_publish_subscribe(node, &topic_name(id, incarnation, what))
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

/// Where a message stands in its sender's sequence: the session that sent it and a number
/// that grows with every message of that session. A reader takes a value only if it is newer
/// than the last one it took ([`Freshness`]).
pub trait Sequenced {
    /// The sending session.
    fn session(&self) -> shared::Session;
    /// The message's number in that session.
    fn sequence(&self) -> u64;
}

impl Sequenced for Input {
    fn session(&self) -> shared::Session {
        self.session
    }

    /// The tick; a stop is newer than every tick (it carries the blank tick 0).
    fn sequence(&self) -> u64 {
        if self.stop != 0 {
            u64::MAX
        } else {
            self.measurement.tick
        }
    }
}

impl Sequenced for Output {
    fn session(&self) -> shared::Session {
        self.status.session
    }

    fn sequence(&self) -> u64 {
        self.status.sequence
    }
}

/// The freshness rule every reader applies: a value is news only if it comes from another
/// session than the last one taken, or from the same session with a larger sequence number.
/// iceoryx2 0.10's blackboard `get` reads the entry's generation before its value, so a write
/// landing during a `get` leaves the reader holding the new value under the old generation: the
/// next "is it newer" check says yes and the same value is read again (seen thousands of times
/// in millions of reads with a writer at full speed). Counting what is refused shows it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Freshness {
    last: Option<(shared::Session, u64)>,
    stale: u64,
}

impl Freshness {
    /// Whether `v` is news; if it is, it becomes the last value taken, else it is counted.
    pub fn admit(&mut self, v: &impl Sequenced) -> bool {
        let (session, sequence) = (v.session(), v.sequence());
        let news = self.last.is_none_or(|(s, q)| s != session || sequence > q);
        if news {
            self.last = Some((session, sequence));
        } else {
            self.stale += 1;
        }
        news
    }

    /// Values refused as not newer than the last one taken.
    pub fn stale(&self) -> u64 {
        self.stale
    }
}

/// The latest value of a board's entry or a topic, taken once: [`Inbox::take`] answers only
/// what was written since it last looked and is newer than what it answered before
/// ([`Freshness`]). A board's read copies the value out and never allocates; a topic's receive
/// does (iceoryx2 0.10).
pub struct Inbox<T: Copy + std::fmt::Debug + ZeroCopySend + Sequenced + 'static> {
    end: InEnd<T>,
    fresh: Freshness,
}

enum InEnd<T: Copy + std::fmt::Debug + ZeroCopySend + 'static> {
    Board {
        entry: EntryHandle<Ipc, u8, T>,
        seen: BlackboardValue<T>,
        _reader: Reader<Ipc, u8>,
    },
    Topic(Subscriber<Ipc, T, ()>),
}

impl<T: Copy + std::fmt::Debug + ZeroCopySend + Sequenced + 'static> Inbox<T> {
    fn open(board: &Board, what: &str) -> Result<Self, LinkError> {
        use iceoryx2::port::reader::ReaderCreateError::ExceedsMaxSupportedReaders;
        let reader = board.reader_builder().create().map_err(|e| match e {
            ExceedsMaxSupportedReaders => failed(PortHeld, format!("{what} reader")),
            e => failed(e, format!("{what} reader")),
        })?;
        let entry = ctx(reader.entry::<T>(&ENTRY), format!("{what} entry"))?;
        // What the board held before this reader came (its initial value) is not news.
        let seen = entry.get();
        Ok(Self {
            end: InEnd::Board {
                entry,
                seen,
                _reader: reader,
            },
            fresh: Freshness::default(),
        })
    }

    fn subscribe(topic: &Topic<T>, what: &str) -> Result<Self, LinkError> {
        let sub = ctx(
            topic.subscriber_builder().create(),
            format!("{what} subscriber"),
        )?;
        Ok(Self {
            end: InEnd::Topic(sub),
            fresh: Freshness::default(),
        })
    }

    /// Whether [`Inbox::take`] may answer a value (without taking it).
    fn has_new(&self) -> bool {
        match &self.end {
            InEnd::Board { entry, seen, .. } => !entry.is_up_to_date(seen),
            InEnd::Topic(sub) => sub.has_samples().unwrap_or(false),
        }
    }

    /// The value written since the last take, if any (only the newest) and if it is newer than
    /// the last one taken. A topic's receive that fails counts as nothing new: the caller's
    /// time-outs decide what silence means.
    pub fn take(&mut self) -> Option<T> {
        self.take_where(|_| true)
    }

    /// [`Inbox::take`], of the values `keep` admits: on a topic, which more than one process
    /// may publish into, the newest that `keep` admits (a board has one writer).
    pub fn take_where(&mut self, keep: impl Fn(&T) -> bool) -> Option<T> {
        match &mut self.end {
            InEnd::Board { entry, seen, .. } => {
                if entry.is_up_to_date(seen) {
                    return None;
                }
                *seen = entry.get();
                let value = **seen;
                (keep(&value) && self.fresh.admit(&value)).then_some(value)
            }
            InEnd::Topic(sub) => {
                let mut newest = None;
                while let Ok(Some(sample)) = sub.receive() {
                    let value = *sample.payload();
                    if keep(&value) && self.fresh.admit(&value) {
                        newest = Some(value);
                    }
                }
                newest
            }
        }
    }

    /// Values read and refused as not newer than the last one taken ([`Freshness`]).
    pub fn stale(&self) -> u64 {
        self.fresh.stale()
    }
}

/// The writing end of a board's entry or a topic: [`Outbox::put`] replaces the value (a board:
/// a copy into shared memory, never an allocation; a topic: a sample).
pub struct Outbox<T: Copy + std::fmt::Debug + ZeroCopySend + 'static> {
    end: OutEnd<T>,
}

// One per agent and process, made once: the board's handle stays inline, as it is used every tick.
#[allow(clippy::large_enum_variant)]
enum OutEnd<T: Copy + std::fmt::Debug + ZeroCopySend + 'static> {
    Board {
        entry: EntryHandleMut<Ipc, u8, T>,
        _writer: Writer<Ipc, u8>,
    },
    Topic(Publisher<Ipc, T, ()>),
}

impl<T: Copy + std::fmt::Debug + ZeroCopySend + 'static> Outbox<T> {
    fn open(board: &Board, what: &str) -> Result<Self, LinkError> {
        use iceoryx2::port::writer::{
            EntryHandleMutError::HandleAlreadyExists, WriterCreateError::ExceedsMaxSupportedWriters,
        };
        let writer = board.writer_builder().create().map_err(|e| match e {
            ExceedsMaxSupportedWriters => failed(PortHeld, format!("{what} writer")),
            e => failed(e, format!("{what} writer")),
        })?;
        let entry = writer.entry::<T>(&ENTRY).map_err(|e| match e {
            HandleAlreadyExists => failed(PortHeld, format!("{what} entry")),
            e => failed(e, format!("{what} entry")),
        })?;
        Ok(Self {
            end: OutEnd::Board {
                entry,
                _writer: writer,
            },
        })
    }

    fn publish(topic: &Topic<T>, what: &str) -> Result<Self, LinkError> {
        let publisher = ctx(
            topic.publisher_builder().create(),
            format!("{what} publisher"),
        )?;
        Ok(Self {
            end: OutEnd::Topic(publisher),
        })
    }

    /// Publishes `value` (a board's update cannot fail).
    pub fn put(&self, value: T) -> Result<(), LinkError> {
        match &self.end {
            OutEnd::Board { entry, .. } => {
                entry.update_with_copy(value);
                Ok(())
            }
            OutEnd::Topic(p) => ctx(p.send_copy(value).map(drop), "publishing"),
        }
    }
}

/// The event that wakes agent `id` (its input is there).
pub fn agent_wake(
    node: &Node<Ipc>,
    id: AgentId,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, LinkError> {
    let name = agent_wake_name(id);
    ctx(
        node.service_builder(&service_name(&name)?)
            .event()
            .max_notifiers(2)
            .max_listeners(2)
            .open_or_create(),
        format!("service `{name}`"),
    )
}

/// An event service of the run that an agent only opens: its host made it (or, on another
/// host, the link mirrored it); `None` until then. An agent that made one itself would race
/// the link's mirror of it.
fn open_event(
    node: &Node<Ipc>,
    name: &str,
) -> Result<Option<iceoryx2::service::port_factory::event::PortFactory<Ipc>>, LinkError> {
    opened(
        node.service_builder(&service_name(name)?).event().open(),
        || format!("opening service `{name}`"),
    )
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
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, shared::Announce, ()>,
    LinkError,
> {
    let name = ANNOUNCE;
    ctx(
        node.service_builder(&service_name(name)?)
            .publish_subscribe::<shared::Announce>()
            .max_publishers(4 * agents + 4 + LINK_PORTS)
            .max_subscribers(1 + LINK_PORTS)
            .max_nodes(4 * agents + 8)
            .subscriber_max_buffer_size(4 * agents + 4)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create(),
        format!("service `{name}`"),
    )
}

/// The event that wakes the host (an output is there); every agent notifies it.
pub fn host_wake(
    node: &Node<Ipc>,
    agents: usize,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, LinkError> {
    let name = HOST_WAKE;
    ctx(
        node.service_builder(&service_name(name)?)
            .event()
            .max_notifiers(2 * agents + 2)
            .max_listeners(2)
            .max_nodes(2 * agents + 4)
            .open_or_create(),
        format!("service `{name}`"),
    )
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

/// How a run's processes wait and wake each other ([`crate::wake`]), and the cores they share.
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
    let (what_in, what_out) = (format!("agent {id} input"), format!("agent {id} output"));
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
                Outbox::open(&input, &what_in)?,
                Inbox::open(&output, &what_out)?,
                Services::Boards { input, output },
            )
        }
        Transport::Topics => {
            let input = create_topic::<Input>(node, id, incarnation, "in")?;
            let output = create_topic::<Output>(node, id, incarnation, "out")?;
            (
                Outbox::publish(&input, &what_in)?,
                Inbox::subscribe(&output, &what_out)?,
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
                match std::fs::remove_file(Doorbells::path(run)) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                        return Err(failed(e, "removing a dead host's doorbells"));
                    }
                    _ => None,
                }
            }
            _ => Some(Rc::new(ctx(
                Doorbells::create(run, agents),
                "the doorbells",
            )?)),
        };
        let waiter = match &bells {
            None => Waiter::Event(Box::new(ctx(
                host_wake(node, agents)?.listener_builder().create(),
                "host listener",
            )?)),
            Some(b) => Waiter::bell(b.clone(), b.host(), waking.wait, waking.cores),
        };
        let announcements = ctx(
            announce_service(node, agents)?
                .subscriber_builder()
                .buffer_size(4 * agents + 4)
                .create(),
            "announcement subscriber",
        )?;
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
                    None => Ringer::Event(Box::new(ctx(
                        agent_wake(node, id)?.notifier_builder().create(),
                        format!("agent {id} wake notifier"),
                    )?)),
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

/// The smallest (agent's clock − host's send time) taken for two clocks: below it the two are
/// taken for one clock and the difference for the latency (between processes of one machine or
/// its namespaces it is µs; two machines' monotonic clocks differ by their boot times).
pub const SAME_CLOCK: std::time::Duration = std::time::Duration::from_millis(10);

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
    host_lock: Option<crate::private::HostWatch>,
    /// When it opened its ports, and when an input last came.
    opened_ns: u64,
    last_input_ns: Option<u64>,
    announced_ns: u64,
    /// On topics: the host's clock, which on another machine counts from another boot.
    host_clock: HostClock,
}

/// The host's clock as an agent on topics sees it: the least (the agent's clock − an input's
/// send time) over the inputs so far puts the host's clock in the agent's, up to the fastest
/// input's latency; an offset under [`SAME_CLOCK`] is taken for that latency on one clock.
#[derive(Clone, Copy, Debug, Default)]
pub struct HostClock {
    least: Option<i64>,
}

impl HostClock {
    /// An input sent at `sent_ns` (host's clock) arrived at `now_ns` (this clock).
    pub fn observe(&mut self, now_ns: u64, sent_ns: u64) {
        let d = (i128::from(now_ns) - i128::from(sent_ns))
            .clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64;
        self.least = Some(self.least.map_or(d, |o| o.min(d)));
    }

    fn offset(&self) -> i64 {
        self.least
            .filter(|o| o.unsigned_abs() >= SAME_CLOCK.as_nanos() as u64)
            .unwrap_or(0)
    }

    /// A time of the host's clock (an input's `epoch_ns`) in this one's.
    pub fn local(&self, host_ns: u64) -> u64 {
        (i128::from(host_ns) + i128::from(self.offset())).clamp(0, i128::from(u64::MAX)) as u64
    }

    /// A time of this clock in the host's (an output's `sent_ns`).
    pub fn host(&self, local_ns: u64) -> u64 {
        (i128::from(local_ns) - i128::from(self.offset())).clamp(0, i128::from(u64::MAX)) as u64
    }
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

/// A port of a board that another process holds: iceoryx2 lets one reader and one writer in.
#[derive(Debug, thiserror::Error)]
#[error("another process holds it: this agent's process already runs (a duplicate was started)")]
pub struct PortHeld;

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
            open_publish_subscribe::<shared::Announce>(node, ANNOUNCE)
        })?;
        let announce = ctx(
            announce.publisher_builder().create(),
            "announcement publisher",
        )?;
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
                    open_named_board(node, STAMP_BOARD, STAMP_READERS)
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
                return Err(failed(
                    WaitMismatch {
                        agent: waking.wait,
                        host_rings_doorbells,
                    },
                    format!("run `{run}`, agent {id}"),
                )
                .into());
            }
            let (waiter, host) = match waking.wait {
                Wait::Event => {
                    let mine =
                        await_open(run, id, until, || open_event(node, &agent_wake_name(id)))?;
                    let host = await_open(run, id, until, || open_event(node, HOST_WAKE))?;
                    (
                        Waiter::Event(Box::new(ctx(
                            mine.listener_builder().create(),
                            "wake listener",
                        )?)),
                        Ringer::Event(Box::new(ctx(
                            host.notifier_builder().create(),
                            "host notifier",
                        )?)),
                    )
                }
                _ => {
                    let b = Rc::new(ctx(Doorbells::open(run, agents), "the doorbells")?);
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
                    Inbox::open(input, "input")?,
                    Outbox::open(output, "output")?,
                    Transport::Boards,
                    Some(ctx(
                        crate::private::watch_host(&crate::private::folder(), run),
                        "watching the host's run lock",
                    )?),
                ),
                Services::Topics { _input, _output } => (
                    Inbox::subscribe(_input, "input")?,
                    Outbox::publish(_output, "output")?,
                    Transport::Topics,
                    None,
                ),
            };
            Ok::<_, OpenError>((input, output, waiter, host, transport, host_lock))
        })();
        // Said once the services are there (so that a host hears of a duplicate before its
        // ports fail), and even when they failed; their failure is the one to report.
        let said = ctx(announce.send_copy(me), "announcing");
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

    /// An input of no run's stamp.
    fn unstamped(id: AgentId) -> Input {
        blank_input(id, Default::default(), 0)
    }

    /// Agent `id`'s input board of process `incarnation`, holding [`unstamped`].
    fn input_board(node: &Node<Ipc>, id: AgentId, incarnation: u32) -> Board {
        create_board(node, id, incarnation, "input", unstamped(id)).unwrap()
    }
    use crate::shm::{config, node, remove_run_files, run_prefix, SETTLE};
    use shared::{
        AgentStatus, Command, Faults, Measurement, NeighbourSample, Session, StepOutput, Telemetry,
        MAX_NEIGHBOURS,
    };

    fn sample(k: i64) -> NeighbourSample<f64> {
        NeighbourSample {
            sent_tick: -k,
            sent_t: k as f64 * 1.5e-3,
            dxh: [k as f64, -0.25],
            dxh_dot: [1e-300, 3.0],
            from: AgentId::from_index(k as usize % 7),
            reserved: Default::default(),
        }
    }

    /// One clock (namespaces): no shift, the least difference being the latency. Two clocks
    /// (another boot, earlier or later): the host's times shift by the least difference, and
    /// back; nothing overflows at the ends of the range.
    #[test]
    fn the_host_clock_is_shifted_only_when_it_is_another_clock() {
        let mut one = HostClock::default();
        one.observe(1_000_400_000, 1_000_000_000);
        one.observe(2_000_300_000, 2_000_000_000);
        assert_eq!(one.local(5_000), 5_000, "300 µs is a latency, not a clock");
        let mut later = HostClock::default();
        for (sent, lat) in [(7_000_000_000u64, 900_000u64), (8_000_000_000, 350_000)] {
            later.observe(sent + 3_600_000_000_000 + lat, sent);
        }
        let offset = 3_600_000_000_000 + 350_000;
        assert_eq!(later.local(9_000_000_000), 9_000_000_000 + offset);
        assert_eq!(later.host(later.local(9_000_000_000)), 9_000_000_000);
        let mut earlier = HostClock::default();
        earlier.observe(5, u64::MAX);
        assert_eq!(earlier.local(1_000), 0, "clamped at the clock's start");
        assert_eq!(earlier.host(u64::MAX), u64::MAX, "clamped at its end");
    }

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

    #[test]
    fn a_reader_takes_only_values_newer_than_the_last_it_took() {
        let id = AgentId::from_index(0);
        let input = |token, incarnation, tick| {
            let mut i = unstamped(id);
            i.session = Session {
                token,
                incarnation,
                reserved: 0,
            };
            i.measurement.tick = tick;
            i
        };
        let mut f = Freshness::default();
        assert!(f.admit(&input(7, 0, 0)), "the first value");
        assert!(!f.admit(&input(7, 0, 0)), "the same value again");
        assert!(f.admit(&input(7, 0, 1)));
        assert!(!f.admit(&input(7, 0, 0)), "an older one");
        assert!(
            f.admit(&input(7, 1, 0)),
            "another incarnation starts afresh"
        );
        assert!(f.admit(&input(8, 1, 0)), "another token too");
        let mut stop = input(8, 1, 0);
        stop.stop = 1;
        assert!(f.admit(&stop), "a stop is newer than any tick");
        assert_eq!(f.stale(), 2);
        let mut o = blank_output(id);
        o.status.sequence = 3;
        let mut g = Freshness::default();
        assert!(g.admit(&o) && !g.admit(&o));
        o.status.sequence = 4;
        assert!(g.admit(&o));
    }

    /// iceoryx2 0.10's blackboard can hand a reader the value it read before (it reads the
    /// generation before the value): with a writer at full speed on another thread, a reader
    /// that took everything it was handed saw thousands of repeats in millions of reads. An
    /// inbox answers each value once, in order.
    #[test]
    fn a_board_read_while_written_at_full_speed_answers_each_value_once_in_order() {
        use std::sync::atomic::{AtomicBool, Ordering};
        let run = format!("unit-fresh-{}", std::process::id());
        let config = config(&run).unwrap();
        let reader_node = node(&config, "reader").unwrap();
        let id = AgentId::from_index(0);
        let board = input_board(&reader_node, id, 0);
        let mut rx = Inbox::<Input>::open(&board, "input").unwrap();
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let writer = {
            let (stop, config) = (stop.clone(), config.clone());
            std::thread::spawn(move || {
                let node = node(&config, "writer").unwrap();
                let board = open_board(&node, id, 0, "input").unwrap().unwrap();
                let tx = Outbox::<Input>::open(&board, "input").unwrap();
                let mut i = unstamped(id);
                i.session.token = 1;
                let mut k = 0;
                while !stop.load(Ordering::Relaxed) {
                    k += 1;
                    i.measurement.tick = k;
                    i.measurement.t = k as f64;
                    tx.put(i).unwrap();
                }
                k
            })
        };
        let (mut last, mut taken) = (0, 0u64);
        // Bounded in reads and in time (a loaded machine reads slower, the property holds all
        // the same).
        let until = std::time::Instant::now() + std::time::Duration::from_secs(20);
        for _ in 0..50_000_000u64 {
            if taken >= 1_000_000 || std::time::Instant::now() > until {
                break;
            }
            if let Some(i) = rx.take() {
                let k = i.measurement.tick;
                assert!(k > last, "tick {k} after tick {last}");
                assert_eq!(i.measurement.t, k as f64, "a torn value");
                (last, taken) = (k, taken + 1);
            }
        }
        stop.store(true, Ordering::Relaxed);
        let written = writer.join().unwrap();
        let stale = rx.stale();
        drop((rx, board, reader_node));
        remove_run_files(&config, &run);
        assert!(taken > 0 && last <= written);
        eprintln!("{taken} values taken of {written} written, {stale} repeats refused");
    }

    /// Every message crosses iceoryx2 shared memory unchanged, bit for bit.
    #[test]
    fn every_message_round_trips_through_shared_memory() {
        let run = format!("unit-roundtrip-{}", std::process::id());
        let config = config(&run).unwrap();
        let node = node(&config, "roundtrip").unwrap();
        let id = AgentId::from_index(2);
        let input = Input {
            measurement: Measurement {
                tick: 42,
                t: 0.042,
                q: [-0.5, 2.3],
                q_dot: [0.1, f64::MIN_POSITIVE],
                x: [0.6, 0.5],
                agent: id,
                reserved: Default::default(),
            },
            samples: core::array::from_fn(|k| sample(k as i64)),
            n_samples: MAX_NEIGHBOURS as u32,
            stop: 1,
            sent_ns: u64::MAX,
            epoch_ns: 7,
            session: Session {
                token: 11,
                incarnation: 2,
                reserved: 0,
            },
            run_digest: 0x0123_4567_89ab_cdef,
        };
        let output = Output {
            output: StepOutput {
                command: Command {
                    tick: 42,
                    tau: [25.5, -1e-9],
                    agent: id,
                    reserved: Default::default(),
                },
                sample: sample(3),
                telemetry: Telemetry {
                    xh: [0.1, 0.2],
                    theta_k: [1.0, 1.1],
                    theta_d: [0.5, 0.4, 0.3, 0.2, 0.1],
                    s: [1e10, -1e-10],
                    n_theta_d: 5,
                    projected: 1,
                    reserved: Default::default(),
                },
            },
            status: AgentStatus {
                sequence: 9,
                faults: Faults::NON_FINITE_MEASUREMENT | Faults::BAD_NEIGHBOUR_SAMPLE,
                refused: 3,
                pid: 4321,
                reserved: 0,
                step_ns: 250,
                lateness_ns: 1,
                allocations: 0,
                transport_allocations: 2,
                input_sent_ns: 5,
                sent_ns: 6,
                stale_inputs: 8,
                run_digest: u64::MAX - 1,
                session: Session {
                    token: u64::MAX - 3,
                    incarnation: 4,
                    reserved: 0,
                },
                firmware: shared::FirmwareStatus {
                    present: 1,
                    step_instructions: 1080,
                    link_ns: u64::MAX,
                    bytes: 207,
                    counters: shared::LinkCounters {
                        overruns: 1,
                        target_frame_errors: 2,
                        host_frame_errors: 3,
                        duplicates: 4,
                        gaps: 5,
                        stale_replies: 6,
                        retransmissions: 7,
                        safe_entries: 8,
                    },
                    reserved: 0,
                },
                peer: shared::PeerStatus {
                    present: 1,
                    received: 5,
                    refused: 2,
                    reserved: 0,
                    transit_max_ns: u64::MAX - 1,
                    shortfall_ticks: core::array::from_fn(|i| i as u32 * 3),
                },
            },
        };
        let ins = input_board(&node, id, 0);
        let (tx, mut rx) = (
            Outbox::<Input>::open(&ins, "input").unwrap(),
            Inbox::<Input>::open(&ins, "input").unwrap(),
        );
        assert_eq!(rx.take(), None, "the board's initial value is not news");
        tx.put(input).unwrap();
        let got = rx.take().expect("input delivered");
        assert_eq!(rx.take(), None, "a value is taken once");
        let outs = create_board(&node, id, 0, "output", blank_output(id)).unwrap();
        let (otx, mut orx) = (
            Outbox::<Output>::open(&outs, "output").unwrap(),
            Inbox::<Output>::open(&outs, "output").unwrap(),
        );
        otx.put(output).unwrap();
        otx.put(output).unwrap();
        let got_out = orx.take().expect("output delivered");
        assert_eq!(
            orx.take(),
            None,
            "two writes before a read: the newest, once"
        );
        assert_eq!(got, input);
        assert_eq!(got_out, output);
        assert_eq!(got.samples().len(), MAX_NEIGHBOURS);
        drop((tx, rx, otx, orx, ins, outs, node));
        remove_run_files(&config, &run);
        assert!(std::fs::read_dir("/dev/shm").unwrap().flatten().all(|e| !e
            .file_name()
            .to_string_lossy()
            .starts_with(&run_prefix(&run))));
    }
    /// A board caught between being made and being ready (iceoryx2 0.10 calls it corrupted;
    /// here its memory is taken away, as a maker paused by the VM in that window would leave
    /// it) is looked at again: opened once it is whole, and named as corrupted only after
    /// [`SETTLE`], not taken for a missing host.
    #[test]
    fn a_board_still_being_made_is_waited_for_and_a_corrupted_one_named() {
        let run = format!("unit-settle-{}", std::process::id());
        let config = config(&run).unwrap();
        let id = AgentId::from_index(0);
        // Takes a board's memory away, as if its maker had not made it yet.
        let unmake = |prefix: &str| {
            for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with(prefix) && name.ends_with(".blackboard_data") {
                    std::fs::remove_file(e.path()).unwrap();
                }
            }
        };
        let (half_made, whole) = (
            std::sync::mpsc::channel::<()>(),
            std::sync::mpsc::channel::<()>(),
        );
        let maker = {
            let (config, prefix) = (config.clone(), run_prefix(&run));
            std::thread::spawn(move || {
                let node = node(&config, "maker").unwrap();
                let board = input_board(&node, id, 0);
                unmake(&prefix);
                half_made.0.send(()).unwrap();
                std::thread::sleep(std::time::Duration::from_millis(300));
                drop(board);
                let board = input_board(&node, id, 0);
                whole.1.recv().unwrap();
                drop(board);
                // Half made for good.
                let board = input_board(&node, id, 1);
                unmake(&prefix);
                half_made.0.send(()).unwrap();
                whole.1.recv().unwrap();
                drop(board);
            })
        };
        let node = node(&config, "opener").unwrap();
        let until = || std::time::Instant::now() + HOST_WAIT;
        half_made.1.recv().unwrap();
        let first = open_board(&node, id, 0, "input").map(|b| b.is_some());
        assert!(first.as_ref().is_err_and(LinkError::settling), "{first:?}");
        let board = await_open(&run, id, until(), || open_board(&node, id, 0, "input"));
        assert!(board.is_ok(), "opened once whole: {:?}", board.err());
        drop(board);
        whole.0.send(()).unwrap();
        half_made.1.recv().unwrap();
        let start = std::time::Instant::now();
        let corrupted = await_open(&run, id, until(), || open_board(&node, id, 1, "input"));
        assert!(
            corrupted.as_ref().is_err_and(LinkError::settling) && start.elapsed() >= SETTLE,
            "named corrupted after {:?}: {:?}",
            start.elapsed(),
            corrupted.err()
        );
        whole.0.send(()).unwrap();
        maker.join().unwrap();
        drop(node);
        remove_run_files(&config, &run);
    }
}
