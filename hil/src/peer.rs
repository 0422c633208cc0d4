//! Neighbour data peer to peer (`--neighbours peer`, realtime only), the way a real fleet runs:
//! each agent publishes its own sample on its topic `agent{j}/peer` and reads its
//! in-neighbours' topics itself; the host carries only measurements and torques. Across hosts
//! the topics go through `sim-link` like the run's others (over zenoh). The receiver applies
//! the scenario's delay itself, from each sample's send tick, with the host's own delivery rule
//! and impairments ([`sim::network::Network`]), on top of what the real network added; what
//! the real network added is reported per link and output ([`shared::PeerStatus`]).
//!
//! Nothing a peer sends is believed unchecked: a sample of another session, naming another
//! sender than its topic's, from before the run or ahead of the receiver, with a time that is
//! not its tick's, or with a value that is not finite and plausible, is refused and counted.

use crate::inspect::PEER_BUFFER;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use scenario::{Edge, Scenario};
use shared::{AgentId, NeighbourSample, PeerStatus, Session};
use shm::board::{self, TopicSize, LINK_PORTS};
use shm::{Ipc, LinkError, Topic};
use sim::network::Network;

/// What crosses a peer topic.
pub type Peer = shared::PeerSample<f64>;

/// The last part of a peer topic's name.
pub const TOPIC: &str = "peer";

/// The name of agent `id`'s peer topic (`agent3/peer`). One per agent for the whole run: a
/// receiver follows its neighbour across restarts and believes the run's token only.
pub fn topic_name(id: AgentId) -> String {
    format!("{}/{TOPIC}", shm::agent_node(id))
}

/// A receiver takes samples at most this many ticks ahead of the tick it steps (neighbours
/// that stepped on while it was late); its history is this much longer than the host's, so
/// none of them takes the slot of a sample still due. 256 ticks: far more than a receiver falls
/// behind its neighbours (the VM's pauses stop them all), for 256 × 64 bytes per sender.
const LEAD: i64 = 256;

/// Creates agent `id`'s peer topic in a run of `agents` agents (the host makes every service
/// of a run; an agent only opens).
pub fn create_topic(
    node: &Node<Ipc>,
    id: AgentId,
    agents: usize,
) -> Result<Topic<Peer>, LinkError> {
    let size = TopicSize {
        // A restarted sender's publisher next to its dead predecessor's, and the link's.
        publishers: 2 + LINK_PORTS,
        subscribers: agents + LINK_PORTS,
        // The host, the sender and its predecessor, the receivers, the link.
        nodes: agents + 3 + LINK_PORTS,
        buffer: PEER_BUFFER,
        history: 0,
    };
    board::create_topic(node, &topic_name(id), size, false)
}

/// An agent started with another `--neighbours` than its host's.
#[derive(Debug, thiserror::Error)]
#[error("this agent was told --neighbours {}, but its host {}: start the agent with the host's --neighbours", settings::flag_value(agent), if *host_made_topics { "made peer topics (--neighbours peer)" } else { "delivers the samples itself (--neighbours host)" })]
pub struct NeighboursMismatch {
    /// What the agent was told.
    pub agent: settings::Neighbours,
    /// Whether the host made the peer topics.
    pub host_made_topics: bool,
}

/// Why an agent's peer topics cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PeerError {
    /// Opening them failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The host carries the neighbour data another way than this process was told.
    #[error("run `{run}`, agent {agent}")]
    Neighbours {
        /// The run.
        run: String,
        /// The agent.
        agent: AgentId,
        /// How they differ.
        #[source]
        cause: NeighboursMismatch,
    },
}

/// Refuses agent `me` told `told` when its host, on this machine, made otherwise (it makes the
/// peer topics before the agents' services, so they are there by now). On another host the
/// link mirrors each service on its own: there a peer agent waits for the topics instead.
pub fn check_host_made(
    node: &Node<Ipc>,
    run: &str,
    me: AgentId,
    told: settings::Neighbours,
) -> Result<(), PeerError> {
    let host_made_topics = board::open_topic::<Peer>(node, &topic_name(me))?.is_some();
    if host_made_topics == (told == settings::Neighbours::Peer) {
        return Ok(());
    }
    Err(PeerError::Neighbours {
        run: run.to_owned(),
        agent: me,
        cause: NeighboursMismatch {
            agent: told,
            host_made_topics,
        },
    })
}

/// Why a peer sample was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    /// Not of this run (another token).
    #[error("of another session")]
    ForeignSession,
    /// Names another sender than its topic's.
    #[error("on agent {topic}'s topic, naming agent {named} as its sender")]
    WrongSender {
        /// Whose topic it came on.
        topic: AgentId,
        /// The sender it names (as a number: not trusted to be an id).
        named: u16,
    },
    /// From another process than the first heard on its topic (a duplicate of the sender).
    #[error("from process {pid}, not {first}, the first heard on the topic")]
    OtherProcess {
        /// Its process.
        pid: u32,
        /// The first process heard.
        first: u32,
    },
    /// Not newer than the newest that arrived over its link: a repeat or a replay (in order
    /// from one sender, each tick comes once; an old one could take the history slot of a
    /// sample still due).
    #[error("tick {tick}, not newer than tick {newest} that came before it")]
    Stale {
        /// Its send tick.
        tick: i64,
        /// The newest that arrived over its link.
        newest: i64,
    },
    /// From before the run, or further ahead of the receiver than [`LEAD`] ticks.
    #[error("tick {tick}, at the receiver's tick {at}")]
    Tick {
        /// Its send tick.
        tick: i64,
        /// The receiver's tick.
        at: u64,
    },
    /// A send time that is not its tick's.
    #[error("a send time that is not its tick's")]
    Time,
    /// Δx̂ or Δx̂̇ not finite, or beyond the scenario's plausible bounds.
    #[error("a value that is not finite or beyond the scenario's bounds")]
    Value,
}

/// One link of a receiver: its edge, the newest send tick that arrived over it and the process
/// it came from (the first heard).
struct Link {
    edge: Edge,
    newest: i64,
    first: Option<u32>,
}

/// What a receiver does with peer samples: checks them, applies the scenario's delivery rule to
/// what arrived, and measures what the real network added. No I/O: [`Peers`] feeds it.
pub struct Receiver {
    me: AgentId,
    token: u64,
    period: f64,
    bounds: controller::Plausible<f64>,
    /// The receiver's links, in link order.
    links: Vec<Link>,
    network: Network,
    delivered: Vec<NeighbourSample<f64>>,
    status: PeerStatus,
}

impl Receiver {
    /// Agent `me`'s receiver in `scenario`, believing samples of `token`'s run.
    pub fn new(scenario: &Scenario, me: AgentId, token: u64) -> Self {
        let links: Vec<Link> = scenario.agents[me.index()]
            .neighbours
            .iter()
            .map(|e| Link {
                edge: e.clone(),
                newest: -1,
                first: None,
            })
            .collect();
        let blank = sim::bank::idle_output(me).sample;
        Self {
            me,
            token,
            period: scenario.period,
            bounds: scenario.plausible,
            delivered: vec![blank; links.len()],
            links,
            network: Network::with_lead(scenario, sim::bank::initial_tips(scenario), LEAD as usize),
            status: PeerStatus {
                present: 1,
                ..PeerStatus::default()
            },
        }
    }

    /// The sender of link `link`.
    pub fn sender(&self, link: usize) -> AgentId {
        self.links[link].edge.from
    }

    /// Sample `p` arrived over link `link` at `now_ns` (host clock) while the receiver is at
    /// tick `k`: kept for the delivery rule, or refused.
    pub fn arrive(&mut self, link: usize, p: &Peer, k: u64, now_ns: u64) -> Result<(), Refused> {
        let checked = self.keep(p, link, k);
        if checked.is_err() {
            self.status.refused = self.status.refused.saturating_add(1);
            return checked;
        }
        let l = &mut self.links[link];
        l.newest = p.sample.sent_tick;
        l.first = Some(p.pid);
        self.status.received = self.status.received.saturating_add(1);
        self.status.transit_max_ns = self
            .status
            .transit_max_ns
            .max(now_ns.saturating_sub(p.sent_ns));
        Ok(())
    }

    /// Checks `p`, come over link `link` at tick `k`, and keeps it for the delivery rule.
    fn keep(&mut self, p: &Peer, link: usize, k: u64) -> Result<(), Refused> {
        let s = &p.sample;
        let Link {
            edge,
            newest,
            first,
        } = &self.links[link];
        let from = edge.from;
        if p.session.token != self.token {
            return Err(Refused::ForeignSession);
        }
        if let Some(first) = first.filter(|&f| f != p.pid) {
            return Err(Refused::OtherProcess { pid: p.pid, first });
        }
        if s.from.get() != from.get() {
            return Err(Refused::WrongSender {
                topic: from,
                named: s.from.get(),
            });
        }
        if s.sent_tick < 0
            || s.sent_tick > i64::try_from(k).unwrap_or(i64::MAX).saturating_add(LEAD)
        {
            return Err(Refused::Tick {
                tick: s.sent_tick,
                at: k,
            });
        }
        if s.sent_tick <= *newest {
            return Err(Refused::Stale {
                tick: s.sent_tick,
                newest: *newest,
            });
        }
        if !crate::inspect::at_its_tick(s, self.period) {
            return Err(Refused::Time);
        }
        crate::inspect::sample_values(s, &self.bounds).map_err(|_| Refused::Value)?;
        // Checked: it names the link's sender, an agent of the scenario, with a tick ≥ 0.
        self.network.publish(from, *s).map_err(|_| Refused::Value)
    }

    /// Tick `k`'s samples, one per link in link order, by the scenario's delivery rule over
    /// what arrived, and the status since the previous call (received, largest transit, each
    /// link's shortfall at `k`).
    pub fn deliver(&mut self, k: u64) -> (&[NeighbourSample<f64>], PeerStatus) {
        self.network.deliver(k, self.me, &mut self.delivered);
        let lags = self
            .links
            .iter()
            .zip(&self.delivered)
            .zip(self.network.due(self.me));
        for (short, ((Link { edge, newest, .. }, got), m)) in
            self.status.shortfall_ticks.iter_mut().zip(lags)
        {
            // Without impairments the rule delivers sample m if it arrived, else the newest
            // older one; an impaired edge may deliver an older one by the scenario's own draw,
            // so there only what had arrived counts.
            let behind = match edge.impairment {
                None => got.sent_tick,
                Some(_) => *newest,
            };
            *short = u32::try_from((m - behind).max(0)).unwrap_or(u32::MAX);
        }
        let status = self.status;
        self.status.received = 0;
        self.status.transit_max_ns = 0;
        (&self.delivered, status)
    }
}

/// An agent's peer ports: its own topic's publisher and a subscriber per in-neighbour, with
/// the [`Receiver`] they feed.
pub struct Peers {
    own: Publisher<Ipc, Peer, ()>,
    from: Vec<Subscriber<Ipc, Peer, ()>>,
    receiver: Receiver,
    session: Session,
    /// The first refusal is said once; the rest are counted.
    said: bool,
    // Dropped after their ports (fields drop in order).
    _topics: Vec<Topic<Peer>>,
}

impl Peers {
    /// Opens agent `me`'s own topic and its in-neighbours' in run `run` once the host (or the
    /// link mirroring the host's) made them, waiting up to [`shm::HOST_WAIT`].
    pub fn open(
        node: &Node<Ipc>,
        run: &str,
        scenario: &Scenario,
        me: AgentId,
        session: Session,
    ) -> Result<Self, LinkError> {
        let until = std::time::Instant::now() + shm::HOST_WAIT;
        let topic = |id: AgentId| {
            shm::await_open(run, me, until, || {
                board::open_topic::<Peer>(node, &topic_name(id))
            })
        };
        let own_topic = topic(me)?;
        let own = own_topic
            .publisher_builder()
            .create()
            .map_err(LinkError::of(&topic_name(me)))?;
        let receiver = Receiver::new(scenario, me, session.token);
        let mut topics = vec![own_topic];
        let mut from = Vec::new();
        for link in 0..receiver.links.len() {
            let sender = receiver.sender(link);
            let t = topic(sender)?;
            from.push(
                t.subscriber_builder()
                    .buffer_size(PEER_BUFFER)
                    .create()
                    .map_err(LinkError::of(&topic_name(sender)))?,
            );
            topics.push(t);
        }
        Ok(Self {
            own,
            from,
            receiver,
            session,
            said: false,
            _topics: topics,
        })
    }

    /// Takes what arrived (the receiver at tick `k`, `now_ns` on the host's clock: the transit
    /// counts to the receiver's step), then tick `k`'s delivered samples and the status for
    /// this output. At most a buffer's worth per link: a flooding sender cannot hold the
    /// receiver in the loop.
    pub fn gather(&mut self, k: u64, now_ns: u64) -> (&[NeighbourSample<f64>], PeerStatus) {
        for (link, sub) in self.from.iter().enumerate() {
            for _ in 0..PEER_BUFFER {
                let Ok(Some(sample)) = sub.receive() else {
                    break;
                };
                let p = *sample.payload();
                drop(sample);
                if let (Err(why), false) = (self.receiver.arrive(link, &p, k, now_ns), self.said) {
                    self.said = true;
                    log::warn!(
                        "agent {}: a peer sample refused (later ones only counted): {why}",
                        self.receiver.me
                    );
                }
            }
        }
        self.receiver.deliver(k)
    }

    /// Publishes this agent's own sample, sent at `sent_ns` (host clock).
    pub fn publish(&self, sample: NeighbourSample<f64>, sent_ns: u64) -> Result<(), LinkError> {
        self.own
            .send_copy(Peer {
                sample,
                sent_ns,
                session: self.session,
                pid: std::process::id(),
                reserved: 0,
            })
            .map(|_| ())
            // The name is made only on an error: no allocation per tick.
            .map_err(|e| LinkError::service(topic_name(self.receiver.me), e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TOKEN: u64 = 77;
    const TICKS: u64 = 3_000;

    /// The paper's graph with delays of 1 to 7 ms (the paper's are hundreds of ms: nearly
    /// all prehistory in a short test).
    fn scenario() -> Scenario {
        let mut s = Scenario::paper();
        for a in &mut s.agents {
            for e in &mut a.neighbours {
                e.delay = scenario::Delay {
                    offset: 0.004,
                    amplitude: 0.003,
                    omega: 20.0,
                    phase: f64::from(e.from.get()),
                };
            }
        }
        s
    }

    /// Agent `from`'s sample of tick `tick` (its values a function of the tick), as sent.
    fn peer(from: AgentId, tick: i64) -> Peer {
        Peer {
            sample: NeighbourSample {
                sent_tick: tick,
                sent_t: tick as f64 * 1e-3,
                dxh: [1e-5 * tick as f64, -0.01],
                dxh_dot: [0.02, f64::from(from.get()) * 1e-3],
                from,
                reserved: Default::default(),
            },
            sent_ns: 1_000 * tick as u64,
            session: Session {
                token: TOKEN,
                ..Session::default()
            },
            pid: 1,
            reserved: 0,
        }
    }

    /// Everything on time: a receiver delivers what the host's network delivers, tick by tick
    /// and bit for bit, with no shortfall. A link whose samples come three ticks late delivers
    /// the newest that came and reports by how much it lags the one due; one that loses
    /// samples reports the ticks at which the one due was lost.
    #[test]
    fn in_time_the_receiver_delivers_what_the_host_would_and_lateness_is_its_shortfall() {
        let s = scenario();
        let me = AgentId::from_index(0);
        let mut host = Network::new(&s, sim::bank::initial_tips(&s));
        let mut on_time = Receiver::new(&s, me, TOKEN);
        let mut late = Receiver::new(&s, me, TOKEN);
        let links = s.agents[me.index()].neighbours.len();
        assert_eq!(links, 3);
        let mut want = vec![sim::bank::idle_output(me).sample; links];
        let (mut real, mut short) = (0, 0);
        for k in 0..TICKS {
            let sent = k as i64 - 1;
            if sent >= 0 {
                for j in AgentId::all(s.agents.len()) {
                    host.publish(j, peer(j, sent).sample).unwrap();
                }
                for link in 0..links {
                    on_time
                        .arrive(link, &peer(on_time.sender(link), sent), k, 0)
                        .unwrap();
                    // Link 0 three ticks late, link 1 losing every tenth sample.
                    let lag = if link == 0 { 3 } else { 0 };
                    if sent >= lag && !(link == 1 && sent % 10 == 0) {
                        let p = peer(late.sender(link), sent - lag);
                        late.arrive(link, &p, k, 0).unwrap();
                    }
                }
            }
            host.deliver(k, me, &mut want);
            let (got, status) = on_time.deliver(k);
            assert_eq!(got, &want[..], "tick {k}");
            assert_eq!(
                status.shortfall_ticks,
                [0; shared::MAX_NEIGHBOURS],
                "tick {k}"
            );
            real += got.iter().filter(|g| g.sent_tick >= 0).count();
            let (m, _) = s.agents[0].neighbours[0].sample_number(k, s.period);
            let (got, status) = late.deliver(k);
            let newest = k as i64 - 4;
            if m >= 0 && newest >= 0 {
                assert_eq!(got[0].sent_tick, m.min(newest), "tick {k}");
                let expect = (m - newest).max(0) as u32;
                assert_eq!(status.shortfall_ticks[0], expect, "tick {k}");
                short += usize::from(expect > 0);
            }
            // A lost sample is short by one tick when it is the one due, although newer ones
            // came.
            let (m1, _) = s.agents[0].neighbours[1].sample_number(k, s.period);
            let lost = u32::from(m1 >= 0 && m1 % 10 == 0);
            assert_eq!(status.shortfall_ticks[1..3], [lost, 0], "tick {k}");
        }
        assert!(real > 2 * TICKS as usize, "real samples delivered: {real}");
        assert!(
            short > 300,
            "delays under 3 ms leave the late link short: {short}"
        );
    }

    /// Each kind of lie is refused, counted, and changes nothing delivered.
    #[test]
    fn a_lying_peer_is_refused_and_changes_nothing() {
        let s = scenario();
        let me = AgentId::from_index(0);
        let mut r = Receiver::new(&s, me, TOKEN);
        let from = r.sender(0);
        let k = 2_000;
        let (due, _) = s.agents[0].neighbours[0].sample_number(k, s.period);
        // Everything up to the tick due but that one: the rule delivers the one before it.
        for t in 0..due {
            r.arrive(0, &peer(from, t), k, 0).unwrap();
        }
        let before = r.deliver(k).0.to_vec();
        assert_eq!(before[0].sent_tick, due - 1);
        type Lie = fn(&mut Peer);
        let lies: [(Lie, Refused); 10] = [
            (|p| p.session.token = 1, Refused::ForeignSession),
            (|p| p.pid = 2, Refused::OtherProcess { pid: 2, first: 1 }),
            (
                |p| p.sample.from = AgentId::new(5).unwrap(),
                Refused::WrongSender {
                    topic: from,
                    named: 5,
                },
            ),
            (
                |p| p.sample.sent_tick = -3,
                Refused::Tick { tick: -3, at: k },
            ),
            (
                |p| p.sample.sent_tick = 2_000 + LEAD + 1,
                Refused::Tick {
                    tick: 2_000 + LEAD + 1,
                    at: k,
                },
            ),
            (
                |p| p.sample.sent_tick -= 1,
                Refused::Stale {
                    tick: due - 1,
                    newest: due - 1,
                },
            ),
            (|p| p.sample.sent_t += 0.01, Refused::Time),
            (|p| p.sample.dxh[0] = f64::NAN, Refused::Value),
            (|p| p.sample.dxh_dot[1] = 1e300, Refused::Value),
            (|p| p.sample.dxh[1] = -1e6, Refused::Value),
        ];
        for (n, (lie, why)) in lies.iter().enumerate() {
            // Each lie is the sample due, so an accepted one would show at once.
            let mut p = peer(from, due);
            lie(&mut p);
            assert_eq!(r.arrive(0, &p, k, 0), Err(*why), "lie {n}");
        }
        let (after, status) = r.deliver(k);
        assert_eq!(after, &before[..]);
        assert_eq!(status.refused, lies.len() as u32);
        assert_eq!(status.received, 0, "counted since the last delivery");
        assert_eq!(
            r.arrive(0, &peer(from, due), k, 0),
            Ok(()),
            "the honest one"
        );
        assert_eq!(r.deliver(k).0[0].sent_tick, due);
        assert_eq!(
            r.arrive(0, &peer(from, k as i64 + LEAD), k, 0),
            Ok(()),
            "a neighbour ahead by the lead is believed"
        );
        assert_eq!(
            r.deliver(k).0[0].sent_tick,
            due,
            "and takes no slot of a sample due"
        );
    }
}
