//! The link process of a run that spans hosts: it relays the run's topic transport
//! (`hil::link::Transport::Topics`: publish-subscribe topics and iceoryx2 events) between this
//! host's iceoryx2 and the other hosts' over zenoh, with iceoryx2's own link tunnel and its
//! zenoh carrier. No protocol of ours: the tunnel mirrors each service on the other side and
//! moves its samples and notifications unchanged.
//!
//! One link per host and run, scoped to the run three ways: iceoryx2's prefix (only the run's
//! services are seen), a name filter ([`hil::link::relayed`]: the blackboards and anything else
//! stay), and zenoh's namespace `sim-host/<run>` (two runs on one network never meet). It stops
//! by itself once the run's processes on this host are gone, and removes what the run left.
#![forbid(unsafe_code)]

pub mod demo;

use hil::link;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;
use shm::{self, LinkError};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// The link's iceoryx2 node.
pub const LINK_NODE: &str = "link";

/// How often the link looks for services that appeared or went while a run starts here (for
/// [`STARTING`] after its first process came), and after that. A look lists and maps every
/// service of the run (≈ 5 ms on the project's VM for a six-agent run), and nothing is relayed
/// meanwhile: looking once a second delays one tick in a thousand.
pub const DISCOVER_STARTING: Duration = Duration::from_millis(100);
/// See [`DISCOVER_STARTING`].
pub const DISCOVER_RUNNING: Duration = Duration::from_secs(1);
/// How long a run counts as starting on this host.
const STARTING: Duration = Duration::from_secs(5);

/// How often the link looks whether the run's processes on this host are still there.
const WATCH_EVERY: Duration = Duration::from_millis(100);

/// What the link is told.
#[derive(Clone, Debug)]
pub struct LinkOptions {
    /// The run's name, as the host's `--run-name`.
    pub run: String,
    /// zenoh endpoints to listen on (`tcp/10.0.0.1:7447`, …).
    pub listen: Vec<String>,
    /// zenoh endpoints to connect to.
    pub connect: Vec<String>,
    /// A zenoh configuration file (JSON5) as the base: TLS, authentication, routers.
    pub zenoh_config: Option<PathBuf>,
    /// How long the link sleeps between two relaying rounds: what a sample waits at most,
    /// each way, before it is forwarded.
    pub poll: Duration,
    /// How long the run's processes on this host must be gone before the link stops.
    pub linger: Duration,
}

/// Why the link could not start or go on.
#[derive(Debug, thiserror::Error)]
pub enum LinkProcessError {
    /// Not a run name.
    #[error("--run `{0}`: use 1 to {max} letters, digits, `-` and `.`", max = settings::MAX_RUN_NAME)]
    RunName(String),
    /// An endpoint zenoh does not take.
    #[error("{flag} `{value}`: not a zenoh endpoint (e.g. tcp/10.0.0.1:7447)")]
    Endpoint {
        /// `--listen` or `--connect`.
        flag: &'static str,
        /// What was given.
        value: String,
        /// zenoh's word.
        #[source]
        cause: zenoh::Error,
    },
    /// Another link of this run is running on this host (as this user).
    #[error("another sim-link of run `{0}` is running on this host")]
    AnotherLink(String),
    /// The zenoh configuration file could not be read.
    #[error("{}", path.display())]
    ZenohConfigFile {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        cause: gate::ReadError,
    },
    /// The zenoh configuration file.
    #[error("{}: not a zenoh configuration", path.display())]
    ZenohConfig {
        /// The file.
        path: PathBuf,
        /// zenoh's word.
        #[source]
        cause: zenoh::Error,
    },
    /// The zenoh session did not open (an endpoint that cannot be bound, …).
    #[error("opening the zenoh session")]
    Session(#[source] zenoh::Error),
    /// The tunnel's carrier on the session.
    #[error("the zenoh carrier")]
    Carrier(#[source] iceoryx2_integrations_zenoh_link_carrier::CreationError),
    /// The link's wake-up.
    #[error("the link's wake-up")]
    Wake(#[source] iceoryx2_link::WakeCreationError),
    /// iceoryx2.
    #[error(transparent)]
    Iceoryx(#[from] LinkError),
    /// The run's share in the user's private folder.
    #[error("joining the run")]
    Private(#[source] shm::private::PrivateError),
}

/// Why the link stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stopped {
    /// Ctrl-C or SIGTERM.
    Signal,
    /// The run's processes on this host came and went.
    RunOver,
}

/// What the link did.
#[derive(Clone, Copy, Debug)]
pub struct LinkReport {
    /// Why it stopped.
    pub stopped: Stopped,
    /// Cycles whose propagation failed on some bridge (iceoryx2 or zenoh refused a sample).
    pub failed_cycles: u64,
    /// Files of the run it removed at the end.
    pub removed_files: usize,
}

/// The zenoh namespace of run `run`: every key the carrier declares is under it, so two runs
/// whose sessions reach each other never exchange anything.
pub fn namespace(run: &str) -> String {
    format!("sim-host/{run}")
}

/// The zenoh configuration of the link: the file's, or a peer with multicast and gossip
/// scouting off (only the endpoints given are reached); then the endpoints and the run's
/// namespace.
/// Largest zenoh configuration file read, bytes.
pub const MAX_ZENOH_CONFIG: u64 = 1 << 20;

pub fn zenoh_config(opts: &LinkOptions) -> Result<zenoh::Config, LinkProcessError> {
    let mut c = match &opts.zenoh_config {
        Some(path) => {
            // Read through the program's one gate for files it reads, then parsed as JSON5.
            let text = gate::text(path, MAX_ZENOH_CONFIG).map_err(|cause| {
                LinkProcessError::ZenohConfigFile {
                    path: path.clone(),
                    cause,
                }
            })?;
            zenoh::Config::from_json5(&text).map_err(|cause| LinkProcessError::ZenohConfig {
                path: path.clone(),
                cause,
            })?
        }
        None => {
            let mut c = zenoh::Config::default();
            for (key, value) in [
                ("mode", r#""peer""#),
                ("scouting/multicast/enabled", "false"),
                ("scouting/gossip/enabled", "false"),
            ] {
                c.insert_json5(key, value)
                    .expect("zenoh takes its own documented keys");
            }
            c
        }
    };
    for (flag, key, endpoints) in [
        ("--listen", "listen/endpoints", &opts.listen),
        ("--connect", "connect/endpoints", &opts.connect),
    ] {
        // One at a time first, so that a bad one is named.
        for e in endpoints {
            let one = serde_json::to_string(&[e]).expect("a list of strings is JSON");
            zenoh::Config::default()
                .insert_json5(key, &one)
                .map_err(|cause| LinkProcessError::Endpoint {
                    flag,
                    value: e.clone(),
                    cause,
                })?;
        }
        if !endpoints.is_empty() {
            let all = serde_json::to_string(endpoints).expect("a list of strings is JSON");
            c.insert_json5(key, &all)
                .expect("each endpoint was taken alone");
        }
    }
    let ns = serde_json::to_string(&namespace(&opts.run)).expect("a string is JSON");
    c.insert_json5("namespace", &ns)
        .expect("a run name is a namespace");
    Ok(c)
}

/// The settings of the services the link mirrors from other hosts (a mirror gets this side's
/// defaults, not the original's): room for every agent of the largest run to publish its
/// announcement, a buffer that a relayed burst does not overrun, the newest sample kept for a
/// late subscriber, and a full subscriber skipped rather than waited for (a blocked link would
/// stop every service it carries).
fn mirror_defaults(c: &mut Config) {
    let ps = &mut c.defaults.publish_subscribe;
    ps.max_publishers = 4 * shm::MAX_AGENTS + 8;
    ps.max_subscribers = 8;
    ps.max_nodes = 4 * shm::MAX_AGENTS + 16;
    ps.subscriber_max_buffer_size = 4 * shm::MAX_AGENTS + 4;
    ps.publisher_history_size = 1;
    ps.enable_safe_overflow = true;
    ps.backpressure_strategy =
        iceoryx2::port::backpressure_strategy::BackpressureStrategy::DiscardData;
    let ev = &mut c.defaults.event;
    ev.max_notifiers = 2 * shm::MAX_AGENTS + 4;
    ev.max_listeners = 8;
    ev.max_nodes = 2 * shm::MAX_AGENTS + 8;
}

/// Whether a process of the run other than this link is alive on this host.
fn others_alive(config: &Config, own: &iceoryx2::identifiers::UniqueNodeId) -> bool {
    let mut alive = false;
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Alive(view) = &state {
            if view.id() != own {
                alive = true;
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    alive
}

/// Runs the link of `opts.run` until `stop` is set or the run's processes on this host are
/// gone for `opts.linger` (after at least one was seen), then removes the run's files.
pub fn run(opts: &LinkOptions, stop: &AtomicBool) -> Result<LinkReport, LinkProcessError> {
    if !settings::valid_run_name(&opts.run) {
        return Err(LinkProcessError::RunName(opts.run.clone()));
    }
    // One link per run and host: a second would relay every sample twice.
    let _one = shm::private::hold("links", &opts.run).map_err(|e| match e {
        shm::private::PrivateError::Taken(run) => LinkProcessError::AnotherLink(run),
        e => LinkProcessError::Private(e),
    })?;
    let zc = zenoh_config(opts)?;
    let mut config = shm::config(&opts.run)?;
    mirror_defaults(&mut config);
    // Held while the link runs: no host's sweep takes the run for dead meanwhile.
    let member = shm::private::join(&shm::private::folder(), &opts.run)
        .map_err(LinkProcessError::Private)?;
    let node = shm::node(&config, LINK_NODE)?;
    let own = *node.id();
    let session = zenoh::open(zc).wait().map_err(LinkProcessError::Session)?;
    let carrier = ZenohCarrier::open(session).map_err(LinkProcessError::Carrier)?;
    let mut link = Link::new(node, Tunnel::new(carrier, &config))
        .with_filter(|name| link::relayed(name.as_str()));
    let listener = link.listener().map_err(LinkProcessError::Wake)?;
    let mut failed_cycles = 0u64;
    let (mut discovered, mut watched) = (None::<Instant>, Instant::now());
    let (mut first_seen, mut alone_since) = (None::<Instant>, None::<Instant>);
    let mut said = (false, false);
    let stopped = loop {
        if stop.load(Ordering::Relaxed) {
            break Stopped::Signal;
        }
        // The tunnel's wake-up says that frames arrived from the other side; this host's own
        // samples wake nobody, so the link polls: consume the wake-ups, relay, sleep a poll.
        // (A timed wait on the wake-up would not do: iceoryx2's event sockets time out in
        // kernel ticks, 4 ms here, whatever is asked.)
        let _ = listener.try_wait(|_| {});
        let every = match first_seen {
            Some(t) if t.elapsed() > STARTING => DISCOVER_RUNNING,
            _ => DISCOVER_STARTING,
        };
        if discovered.is_none_or(|t| t.elapsed() >= every) {
            if let Err(e) = link.discover() {
                if !said.0 {
                    log::warn!("sim-link: discovery failed ({e}); trying on");
                    said.0 = true;
                }
            }
            discovered = Some(Instant::now());
        }
        if let Err(e) = link.propagate() {
            failed_cycles += 1;
            if !said.1 {
                log::warn!("sim-link: relaying failed ({e}); counting such cycles");
                said.1 = true;
            }
        }
        std::thread::sleep(opts.poll);
        if watched.elapsed() >= WATCH_EVERY {
            watched = Instant::now();
            if others_alive(&config, &own) {
                if first_seen.is_none() {
                    log::info!("sim-link: run `{}` has processes here; relaying", opts.run);
                    first_seen = Some(Instant::now());
                }
                alone_since = None;
            } else if first_seen.is_some() {
                let since = *alone_since.get_or_insert_with(Instant::now);
                if since.elapsed() >= opts.linger {
                    break Stopped::RunOver;
                }
            }
        }
    };
    drop(listener);
    drop(link);
    drop(member);
    // Only once no process of the run is left here (a new run of the name may have started).
    let removed_files = shm::remove_if_vacant(&config, &opts.run).unwrap_or(0);
    Ok(LinkReport {
        stopped,
        failed_cycles,
        removed_files,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(listen: &[&str], connect: &[&str]) -> LinkOptions {
        LinkOptions {
            run: "unit-7".into(),
            listen: listen.iter().map(|s| s.to_string()).collect(),
            connect: connect.iter().map(|s| s.to_string()).collect(),
            zenoh_config: None,
            poll: Duration::from_micros(200),
            linger: Duration::from_secs(1),
        }
    }

    /// The run's namespace, the endpoints and closed scouting are what the session gets.
    #[test]
    fn the_session_is_scoped_to_the_run_and_its_endpoints() {
        let c = zenoh_config(&opts(&["tcp/10.1.0.1:7447"], &["tcp/10.1.0.2:7447"])).unwrap();
        let get = |k: &str| c.get_json(k).unwrap();
        assert_eq!(get("namespace"), r#""sim-host/unit-7""#);
        assert_eq!(get("listen/endpoints"), r#"["tcp/10.1.0.1:7447"]"#);
        assert_eq!(get("connect/endpoints"), r#"["tcp/10.1.0.2:7447"]"#);
        assert_eq!(get("scouting/multicast/enabled"), "false");
        assert_eq!(get("mode"), r#""peer""#);
    }

    /// A second link of one run on one host would relay every sample twice: refused.
    #[test]
    fn a_second_link_of_a_run_is_refused() {
        let mut o = opts(&[], &[]);
        o.run = format!("unit-twolinks-{}", std::process::id());
        let _first = shm::private::hold("links", &o.run).unwrap();
        let stop = AtomicBool::new(false);
        assert!(matches!(
            run(&o, &stop),
            Err(LinkProcessError::AnotherLink(r)) if r == o.run
        ));
    }

    /// A bad endpoint is named with its flag; a missing configuration file with its path.
    #[test]
    fn bad_endpoints_and_files_are_named() {
        match zenoh_config(&opts(&["tcp/10.1.0.1:7447"], &["nonsense"])) {
            Err(LinkProcessError::Endpoint { flag, value, .. }) => {
                assert_eq!((flag, value.as_str()), ("--connect", "nonsense"))
            }
            other => panic!("expected a bad --connect, got {other:?}"),
        }
        let mut o = opts(&[], &[]);
        o.zenoh_config = Some("/nonexistent/zenoh.json5".into());
        assert!(matches!(
            zenoh_config(&o),
            Err(LinkProcessError::ZenohConfigFile { .. })
        ));
        // Through the gate: never read without end.
        o.zenoh_config = Some("/dev/zero".into());
        assert!(matches!(
            zenoh_config(&o),
            Err(LinkProcessError::ZenohConfigFile {
                cause: gate::ReadError::NotRegular(gate::Kind::CharDevice),
                ..
            })
        ));
        let file = std::env::temp_dir().join(format!("zenoh-{}.json5", std::process::id()));
        std::fs::write(&file, "{ mode: \"client\" }").unwrap();
        o.zenoh_config = Some(file.clone());
        let c = zenoh_config(&o).unwrap();
        assert_eq!(c.get_json("mode").unwrap(), r#""client""#);
        std::fs::write(&file, "{ mode: ").unwrap();
        assert!(matches!(
            zenoh_config(&o),
            Err(LinkProcessError::ZenohConfig { .. })
        ));
        std::fs::remove_file(file).unwrap();
        o.zenoh_config = None;
        o.run = "no spaces".into();
        let stop = AtomicBool::new(false);
        assert!(matches!(run(&o, &stop), Err(LinkProcessError::RunName(_))));
    }
}
