//! Every run into Foxglove's world: an MCAP recording (`--mcap FILE`) and a live Foxglove
//! WebSocket view (`--foxglove ADDR`) of the same channels ([`channels`]).
//!
//! One way per tick: the tick loop's [`Tap`] turns what a tick leaves into fixed-size
//! [`Record`]s and pushes them into a bounded lock-free queue ([`spsc`]), without allocating;
//! the encoder thread pops them, writes JSON, the file and the viewers. A full queue drops the
//! record and counts it in real time, and waits for room where nothing runs against the clock
//! (in process, lockstep), so a file holds every row there. A viewer never slows the encoder
//! ([`live`]).
//!
//! Set-up and the hot loop are apart (as iceoryx2's examples keep them): [`Recording::open`]
//! takes the file and binds the port before the run, so a port in use is refused before anything
//! runs (the file's path went through the binary's gate for output files before); [`Recording::start`] spawns the encoder; [`Recording::finish`] adds the
//! attachments and closes the file.
#![warn(missing_docs)]

pub mod channels;
pub mod file;
pub mod live;
pub mod tap;

use channels::Layout;
use file::{FileError, McapFile};
use live::{Live, LiveCounts};
use report::RecordingSummary;
use std::collections::BTreeMap;
use std::net::{SocketAddr, TcpListener};
use std::path::PathBuf;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
pub use tap::{Overflow, Record, Tap, TapCounts};

/// The 3D scene's period in simulated time, s (50 Hz: smooth for a viewer, and a scene is two
/// of the file's largest messages).
pub const SCENE_PERIOD_S: f64 = 0.02;
/// The live view's period per channel in simulated time, ns: a viewer gets at most 50 messages
/// per simulated second of each plot channel (the file keeps every CSV row).
pub const LIVE_PERIOD_NS: u64 = 20_000_000;
/// Records the queue holds: about 15 s of the paper's rows (22 records each), a row of a
/// 10,000-agent scenario's agents (its edges come on as the encoder takes the agents).
pub const QUEUE_RECORDS: usize = 1 << 15;
/// How long the encoder sleeps when the queue is empty.
const IDLE: Duration = Duration::from_millis(1);

/// Why a recording could not start: bad input, named (exit 2 before the run).
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The live server's address cannot be bound.
    #[error("--foxglove {addr}: cannot listen there")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why (a port in use: address in use).
        #[source]
        cause: std::io::Error,
    },
}

/// Why a recording failed once started.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The MCAP file could not be written.
    #[error("writing the MCAP file")]
    File(#[from] FileError),
    /// The encoder thread panicked.
    #[error("the recording's encoder thread panicked")]
    Encoder,
}

/// A recording opened before the run: the file created, the port bound.
pub struct Opened {
    mcap: Option<(PathBuf, std::fs::File)>,
    live: Option<TcpListener>,
}

/// A running recording: the encoder thread.
pub struct Recording {
    encoder: JoinHandle<Result<Encoded, FileError>>,
    live_addr: Option<SocketAddr>,
    mcap_path: Option<PathBuf>,
    started: Instant,
}

/// What the encoder did.
struct Encoded {
    file: Option<McapFile>,
    live: LiveCounts,
    encode_s: f64,
}

/// The recording's figures and the still open file, once the run is over.
pub struct Finished {
    file: Option<McapFile>,
    /// Its summary, without the file's size (known once [`Finished::close`] wrote it).
    pub summary: RecordingSummary,
}

impl Recording {
    /// Takes the MCAP file `mcap` (its name as the summary shows it, and the file, created by
    /// the caller's gate for output files) and binds `live`: a run that cannot record is refused
    /// before it starts.
    pub fn open(
        mcap: Option<(PathBuf, std::fs::File)>,
        live: Option<SocketAddr>,
    ) -> Result<Opened, OpenError> {
        let live = live
            .map(|addr| live::bind(addr).map_err(|cause| OpenError::Bind { addr, cause }))
            .transpose()?;
        Ok(Opened { mcap, live })
    }

    /// Starts the encoder for a run of `scenario`; the tick loop's [`Tap`]. `allocations` reads
    /// the loop thread's allocation counter (the tap counts its own).
    pub fn start(
        opened: Opened,
        scenario: &scenario::Scenario,
        overflow: Overflow,
        hil: bool,
        allocations: fn() -> u64,
    ) -> Result<(Tap, Self), RecordError> {
        let layout = Layout::new(scenario, hil);
        let mcap_path = opened.mcap.as_ref().map(|(p, _)| p.clone());
        let file = opened
            .mcap
            .map(|(path, f)| McapFile::start(&path, f, &layout))
            .transpose()?;
        let live = opened
            .live
            .map(|l| Live::start(l, &layout, &format!("sim-host: {}", scenario.name)));
        let live_addr = live.as_ref().map(Live::addr);
        let (producer, consumer) = spsc::channel(QUEUE_RECORDS);
        let tap = Tap::new(producer, scenario, overflow, hil, allocations);
        let scenario = scenario.clone();
        let encoder = std::thread::Builder::new()
            .name("recording".into())
            .spawn(move || encode(consumer, &scenario, &layout, file, live))
            .map_err(|_| RecordError::Encoder)?;
        Ok((
            tap,
            Self {
                encoder,
                live_addr,
                mcap_path,
                started: Instant::now(),
            },
        ))
    }

    /// The live server's address, if serving (the port chosen when `:0` was asked for).
    pub fn live_addr(&self) -> Option<SocketAddr> {
        self.live_addr
    }

    /// Waits for the encoder to take everything `tap` queued (the tap is dropped: the queue
    /// closes), stops the live server; the file stays open for [`Finished::close`].
    pub fn finish(self, tap: Tap) -> Result<Finished, RecordError> {
        let counts = tap.counts();
        drop(tap);
        let encoded = self.encoder.join().map_err(|_| RecordError::Encoder)??;
        let wall_s = self.started.elapsed().as_secs_f64();
        let summary = RecordingSummary {
            mcap: self.mcap_path.as_ref().map(|p| p.display().to_string()),
            mcap_bytes: None,
            mcap_messages: encoded.file.as_ref().map_or(0, McapFile::messages),
            foxglove: self.live_addr.map(|a| a.to_string()),
            queued: counts.queued,
            dropped: counts.dropped,
            waited: counts.waited,
            tap_allocations: counts.allocations,
            viewers: encoded.live.viewers,
            viewer_messages: encoded.live.sent,
            viewer_dropped: encoded.live.dropped,
            encode_s: encoded.encode_s,
            wall_s,
        };
        Ok(Finished {
            file: encoded.file,
            summary,
        })
    }
}

impl Finished {
    /// Adds `metadata` and `attachments` (name, media type, bytes) to the file and closes it;
    /// the summary with the file's size.
    pub fn close(
        self,
        metadata: BTreeMap<String, String>,
        attachments: &[(String, String, Vec<u8>)],
    ) -> Result<RecordingSummary, RecordError> {
        let mut summary = self.summary;
        if let Some(f) = self.file {
            summary.mcap_bytes = Some(f.finish(metadata, attachments)?);
        }
        Ok(summary)
    }
}

/// The encoder's state between records: the row being assembled, the live view's throttle.
struct Encoder<'a> {
    scenario: &'a scenario::Scenario,
    layout: &'a Layout,
    file: Option<McapFile>,
    live: Option<Live>,
    /// The current row's agents (the scene is drawn from them at the row's end).
    agents: Vec<tap::AgentRow>,
    /// Per channel, the simulated time of its last live message, ns (`None` before the first).
    live_last: Vec<Option<u64>>,
    buf: Vec<u8>,
    busy_s: f64,
}

impl Encoder<'_> {
    /// Writes the message `message()` makes on `channel` at simulated time `t`: to the file
    /// always, to the viewers when the channel's live period has passed (`always`: every
    /// message, for logs); made only if one of them takes it.
    fn emit(
        &mut self,
        channel: usize,
        t: f64,
        always: bool,
        message: impl FnOnce() -> serde_json::Value,
    ) -> Result<(), FileError> {
        let ns = channels::time_ns(t);
        let period_passed =
            self.live_last[channel].is_none_or(|last| ns.saturating_sub(last) >= LIVE_PERIOD_NS);
        let live_due = self.live.as_ref().is_some_and(Live::watched) && (always || period_passed);
        if self.file.is_none() && !live_due {
            return Ok(());
        }
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &message()).expect("JSON to memory");
        if let Some(f) = &mut self.file {
            f.write(channel, ns, &self.buf)?;
        }
        if live_due {
            self.live_last[channel] = Some(ns);
            if let Some(l) = &mut self.live {
                l.send(channel, ns, &self.buf);
            }
        }
        Ok(())
    }

    fn record(&mut self, r: &Record) -> Result<(), FileError> {
        let (layout, scenario) = (self.layout, self.scenario);
        match r {
            Record::Agent(a) => {
                self.emit(layout.agents[a.agent.index()], a.t, false, || {
                    channels::agent(a)
                })?;
                if self.agents.first().is_some_and(|b| b.k != a.k) {
                    self.agents.clear();
                }
                self.agents.push(*a);
            }
            Record::Edge(e) => {
                let channel = layout.edges[e.index as usize];
                self.emit(channel, e.t, false, || channels::edge(e, scenario.period))?;
            }
            Record::Hil { k, t, bank } => {
                if let Some(c) = layout.hil {
                    self.emit(c, *t, false, || channels::hil(*t, *k, bank))?;
                }
            }
            Record::Fault {
                k,
                t,
                agent,
                before,
                now,
            } => self.emit(layout.log, *t, true, || {
                channels::fault(*t, *k, *agent, *before, *now)
            })?,
            Record::Row {
                k,
                t,
                xd,
                xd_dot,
                errors,
                scene,
            } => {
                self.emit(layout.run, *t, false, || {
                    channels::run(*t, *k, *xd, *xd_dot, errors)
                })?;
                // A row whose agents were dropped (real time, a full queue) draws none of them.
                let mut agents = std::mem::take(&mut self.agents);
                agents.retain(|a| a.k == *k);
                if *scene {
                    self.emit(layout.transforms, *t, false, || {
                        channels::transforms(scenario, *t, &agents)
                    })?;
                    self.emit(layout.scene, *t, false, || {
                        channels::scene(scenario, *t, *xd, &agents)
                    })?;
                }
                agents.clear();
                self.agents = agents;
            }
        }
        Ok(())
    }
}

/// The encoder thread: pops until the queue closes; the file (still open) and the counts.
fn encode(
    mut queue: spsc::Consumer<Record>,
    scenario: &scenario::Scenario,
    layout: &Layout,
    file: Option<McapFile>,
    live: Option<Live>,
) -> Result<Encoded, FileError> {
    let mut e = Encoder {
        scenario,
        layout,
        file,
        live,
        agents: Vec::with_capacity(scenario.agents.len()),
        live_last: vec![None; layout.channels.len()],
        buf: Vec::with_capacity(4096),
        busy_s: 0.0,
    };
    // A file that cannot be written is given up, and its error kept for the end; the queue is
    // still drained (the live view goes on, and the loop never waits on a full queue for it).
    let mut failed = None;
    loop {
        match queue.pop() {
            spsc::Popped::Record(r) => {
                let t0 = Instant::now();
                if let Err(error) = e.record(&r) {
                    e.file = None;
                    failed.get_or_insert(error);
                }
                e.busy_s += t0.elapsed().as_secs_f64();
            }
            spsc::Popped::Empty => std::thread::sleep(IDLE),
            spsc::Popped::Closed => break,
        }
    }
    let live = e.live.map(Live::stop).unwrap_or_default();
    if let Some(error) = failed {
        return Err(error);
    }
    Ok(Encoded {
        file: e.file,
        live,
        encode_s: e.busy_s,
    })
}
