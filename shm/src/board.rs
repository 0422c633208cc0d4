//! The run's services on iceoryx2, each holding the latest value of one signal (sample and
//! hold, as the signals are): blackboards ([`Board`], one entry, [`ENTRY`]) on one machine, and
//! publish-subscribe topics ([`Topic`]) where a link relays them to other hosts; their reading
//! end ([`Inbox`], which takes a value once, and only if it is newer: [`Freshness`]) and writing
//! end ([`Outbox`]); and the event services that wake a run's processes. The makers and openers
//! here are the only calls into iceoryx2's service builders, so every side opens a service
//! with the settings its maker gave it.
//!
//! Just over 800 lines with its tests (half the file), which exercise the services through
//! shared memory itself: one thing, the run's services and their two ends.

use crate::error::{LinkError, PortHeld, ServiceError};
use crate::run::{Input, Ipc, Output};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::reader::{BlackboardValue, EntryHandle, Reader};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::writer::{EntryHandleMut, Writer};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as TopicFactory;

/// A blackboard of the run: one entry ([`ENTRY`]) holding the latest value of one signal (a
/// run's stamp board holds two, [`create_u64s`]).
pub type Board = iceoryx2::service::port_factory::blackboard::PortFactory<Ipc, u8>;

/// The key of a board's one entry.
pub const ENTRY: u8 = 0;

/// A topic of the run: one per agent and direction where a link relays them.
pub type Topic<T> = TopicFactory<Ipc, T, ()>;

/// An event service of the run.
pub type Event = EventFactory<Ipc>;

/// Ports on a topic besides its two processes': the link process's own publisher and
/// subscriber (it holds one of each on every service it relays).
pub const LINK_PORTS: usize = 1;

/// Samples a topic's subscriber holds (overflow drops the oldest, so the newest is always
/// there): a few, so that a relayed burst costs one look, not one per sample.
const TOPIC_BUFFER: usize = 4;

/// The service name `name`.
fn service_name(name: &str) -> Result<ServiceName, LinkError> {
    ServiceName::new(name).map_err(LinkError::of(name))
}

/// An opener's answer: the service, `None` while it is not there (yet, or any more).
fn opened<T, E>(name: &str, r: Result<T, E>) -> Result<Option<T>, LinkError>
where
    E: NotThere + Into<ServiceError>,
{
    match r {
        Ok(t) => Ok(Some(t)),
        Err(e) if e.not_there() => Ok(None),
        Err(e) => Err(LinkError::service(name, e)),
    }
}

/// An open error that only says the service is not there (yet, or any more).
trait NotThere {
    fn not_there(&self) -> bool;
}

macro_rules! not_there {
    ($($e:ty),*) => {$(
        impl NotThere for $e {
            fn not_there(&self) -> bool {
                matches!(self, Self::DoesNotExist | Self::IsMarkedForDestruction)
            }
        }
    )*};
}

not_there!(
    iceoryx2::service::builder::blackboard::BlackboardOpenError,
    iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError,
    iceoryx2::service::builder::event::EventOpenError
);

/// Creates board `name` holding `initial` in its one entry, for at most `readers` readers at
/// once (and one writer, iceoryx2's limit for a blackboard).
pub fn create_board<T>(
    node: &Node<Ipc>,
    name: &str,
    readers: usize,
    initial: T,
) -> Result<Board, LinkError>
where
    T: Copy + std::fmt::Debug + ZeroCopySend + 'static,
{
    node.service_builder(&service_name(name)?)
        .blackboard_creator::<u8>()
        .max_readers(readers)
        .add::<T>(ENTRY, initial)
        .create()
        .map_err(LinkError::of(name))
}

/// Creates board `name` of `entries` (key, value), for at most `readers` readers at once.
pub fn create_u64s<const K: usize>(
    node: &Node<Ipc>,
    name: &str,
    readers: usize,
    entries: [(u8, u64); K],
) -> Result<Board, LinkError> {
    let mut board = node
        .service_builder(&service_name(name)?)
        .blackboard_creator::<u8>()
        .max_readers(readers);
    for (key, value) in entries {
        board = board.add::<u64>(key, value);
    }
    board.create().map_err(LinkError::of(name))
}

/// The values of `board`'s entries `keys`, read once.
pub fn read_u64s<const K: usize>(board: &Board, keys: [u8; K]) -> Result<[u64; K], LinkError> {
    let name = board.name().as_str();
    let reader = board
        .reader_builder()
        .create()
        .map_err(LinkError::of(name))?;
    let mut values = [0; K];
    for (v, key) in values.iter_mut().zip(keys) {
        *v = *reader
            .entry::<u64>(&key)
            .map_err(LinkError::of(name))?
            .get();
    }
    Ok(values)
}

/// Opens board `name` of at least `readers` readers; `None` while it is not there.
pub fn open_board(
    node: &Node<Ipc>,
    name: &str,
    readers: usize,
) -> Result<Option<Board>, LinkError> {
    opened(
        name,
        node.service_builder(&service_name(name)?)
            .blackboard_opener::<u8>()
            .max_readers(readers)
            .open(),
    )
}

/// How many ports and nodes a topic admits, and what it keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TopicSize {
    /// Publishers at once.
    pub publishers: usize,
    /// Subscribers at once.
    pub subscribers: usize,
    /// Nodes at once.
    pub nodes: usize,
    /// Samples each subscriber holds.
    pub buffer: usize,
    /// Samples a late subscriber is given.
    pub history: usize,
}

impl TopicSize {
    /// A signal between two processes, relayed by a link: the newest sample is kept for a
    /// subscriber that comes late (history 1).
    pub const SIGNAL: Self = Self {
        publishers: 1 + LINK_PORTS,
        subscribers: 1 + LINK_PORTS,
        nodes: 2 + LINK_PORTS,
        buffer: TOPIC_BUFFER,
        history: 1,
    };
}

/// Creates topic `name` of `size`, or opens it with `open_too`; overflow drops the oldest: the
/// signals are sample and hold.
pub fn create_topic<T>(
    node: &Node<Ipc>,
    name: &str,
    size: TopicSize,
    open_too: bool,
) -> Result<Topic<T>, LinkError>
where
    T: Copy + std::fmt::Debug + ZeroCopySend + 'static,
{
    let builder = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .max_publishers(size.publishers)
        .max_subscribers(size.subscribers)
        .max_nodes(size.nodes)
        .history_size(size.history)
        .subscriber_max_buffer_size(size.buffer)
        .enable_safe_overflow(true);
    if open_too {
        builder.open_or_create().map_err(LinkError::of(name))
    } else {
        builder.create().map_err(LinkError::of(name))
    }
}

/// Opens topic `name` of payload `T` with whatever settings its maker gave it (on another host:
/// the link's defaults for a mirror); `None` while it is not there.
pub fn open_topic<T>(node: &Node<Ipc>, name: &str) -> Result<Option<Topic<T>>, LinkError>
where
    T: Copy + std::fmt::Debug + ZeroCopySend + 'static,
{
    opened(
        name,
        node.service_builder(&service_name(name)?)
            .publish_subscribe::<T>()
            .open(),
    )
}

/// How many ports and nodes an event admits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EventSize {
    /// Notifiers at once.
    pub notifiers: usize,
    /// Listeners at once.
    pub listeners: usize,
    /// Nodes at once (`None`: iceoryx2's default).
    pub nodes: Option<usize>,
}

/// Opens event `name`, or creates it of `size`.
pub fn event(node: &Node<Ipc>, name: &str, size: EventSize) -> Result<Event, LinkError> {
    let builder = node
        .service_builder(&service_name(name)?)
        .event()
        .max_notifiers(size.notifiers)
        .max_listeners(size.listeners);
    match size.nodes {
        Some(n) => builder.max_nodes(n).open_or_create(),
        None => builder.open_or_create(),
    }
    .map_err(LinkError::of(name))
}

/// Opens event `name` that another process made (or, on another host, the link mirrored);
/// `None` until then.
pub fn open_event(node: &Node<Ipc>, name: &str) -> Result<Option<Event>, LinkError> {
    opened(
        name,
        node.service_builder(&service_name(name)?).event().open(),
    )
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
    /// The reading end of `board`'s entry; [`PortHeld`] when another process reads it.
    pub fn open(board: &Board) -> Result<Self, LinkError> {
        use iceoryx2::port::reader::ReaderCreateError::ExceedsMaxSupportedReaders;
        let name = board.name().as_str();
        let reader = board.reader_builder().create().map_err(|e| match e {
            ExceedsMaxSupportedReaders => LinkError::service(name, PortHeld),
            e => LinkError::service(name, e),
        })?;
        let entry = reader.entry::<T>(&ENTRY).map_err(LinkError::of(name))?;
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

    /// A subscriber of `topic`.
    pub fn subscribe(topic: &Topic<T>) -> Result<Self, LinkError> {
        let sub = topic
            .subscriber_builder()
            .create()
            .map_err(LinkError::of(topic.name().as_str()))?;
        Ok(Self {
            end: InEnd::Topic(sub),
            fresh: Freshness::default(),
        })
    }

    /// Whether [`Inbox::take`] may answer a value (without taking it).
    pub fn has_new(&self) -> bool {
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
    /// The publisher, and its topic's name for its errors.
    Topic(Publisher<Ipc, T, ()>, String),
}

impl<T: Copy + std::fmt::Debug + ZeroCopySend + 'static> Outbox<T> {
    /// The writing end of `board`'s entry; [`PortHeld`] when another process writes it.
    pub fn open(board: &Board) -> Result<Self, LinkError> {
        use iceoryx2::port::writer::{
            EntryHandleMutError::HandleAlreadyExists, WriterCreateError::ExceedsMaxSupportedWriters,
        };
        let name = board.name().as_str();
        let writer = board.writer_builder().create().map_err(|e| match e {
            ExceedsMaxSupportedWriters => LinkError::service(name, PortHeld),
            e => LinkError::service(name, e),
        })?;
        let entry = writer.entry::<T>(&ENTRY).map_err(|e| match e {
            HandleAlreadyExists => LinkError::service(name, PortHeld),
            e => LinkError::service(name, e),
        })?;
        Ok(Self {
            end: OutEnd::Board {
                entry,
                _writer: writer,
            },
        })
    }

    /// A publisher on `topic`.
    pub fn publish(topic: &Topic<T>) -> Result<Self, LinkError> {
        let name = topic.name().as_str();
        let publisher = topic
            .publisher_builder()
            .create()
            .map_err(LinkError::of(name))?;
        Ok(Self {
            end: OutEnd::Topic(publisher, name.to_owned()),
        })
    }

    /// Publishes `value` (a board's update cannot fail).
    pub fn put(&self, value: T) -> Result<(), LinkError> {
        match &self.end {
            OutEnd::Board { entry, .. } => {
                entry.update_with_copy(value);
                Ok(())
            }
            OutEnd::Topic(p, name) => p.send_copy(value).map(drop).map_err(LinkError::of(name)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::{await_open, config, node, remove_run_files, run_prefix, HOST_WAIT, SETTLE};
    use shared::{
        AgentId, AgentStatus, Command, Faults, Measurement, NeighbourSample, Session, StepOutput,
        Telemetry, MAX_NEIGHBOURS,
    };
    use zerocopy::FromZeros;

    /// The name the HIL gives agent `id`'s board `what` of process `incarnation`.
    fn board_name(id: AgentId, incarnation: u32, what: &str) -> String {
        format!("agent{id}/{what}/{incarnation}")
    }

    /// An input of no run, for agent `id`.
    fn unstamped(id: AgentId) -> Input {
        let mut i = Input::new_zeroed();
        i.measurement.agent = id;
        i
    }

    /// An output of nothing.
    fn blank_output(_id: AgentId) -> Output {
        Output::new_zeroed()
    }

    /// Agent `id`'s input board of process `incarnation`, holding [`unstamped`].
    fn input_board(node: &Node<Ipc>, id: AgentId, incarnation: u32) -> Board {
        create_board(
            node,
            &board_name(id, incarnation, "input"),
            1,
            unstamped(id),
        )
        .unwrap()
    }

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
        let mut rx = Inbox::<Input>::open(&board).unwrap();
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let writer = {
            let (stop, config) = (stop.clone(), config.clone());
            std::thread::spawn(move || {
                let node = node(&config, "writer").unwrap();
                let board = open_board(&node, &board_name(id, 0, "input"), 1)
                    .unwrap()
                    .unwrap();
                let tx = Outbox::<Input>::open(&board).unwrap();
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
            Outbox::<Input>::open(&ins).unwrap(),
            Inbox::<Input>::open(&ins).unwrap(),
        );
        assert_eq!(rx.take(), None, "the board's initial value is not news");
        tx.put(input).unwrap();
        let got = rx.take().expect("input delivered");
        assert_eq!(rx.take(), None, "a value is taken once");
        let outs = create_board(&node, &board_name(id, 0, "output"), 1, blank_output(id)).unwrap();
        let (otx, mut orx) = (
            Outbox::<Output>::open(&outs).unwrap(),
            Inbox::<Output>::open(&outs).unwrap(),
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
        let first = open_board(&node, &board_name(id, 0, "input"), 1).map(|b| b.is_some());
        assert!(first.as_ref().is_err_and(LinkError::settling), "{first:?}");
        let board = await_open(&run, id, until(), || {
            open_board(&node, &board_name(id, 0, "input"), 1)
        });
        assert!(board.is_ok(), "opened once whole: {:?}", board.err());
        drop(board);
        whole.0.send(()).unwrap();
        half_made.1.recv().unwrap();
        let start = std::time::Instant::now();
        let corrupted = await_open(&run, id, until(), || {
            open_board(&node, &board_name(id, 1, "input"), 1)
        });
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
