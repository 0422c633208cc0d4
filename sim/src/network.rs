//! The network emulator (docs/SPEC.md §5): per-edge time-varying delays clamped at zero, sample-and-hold
//! delivery of the newest sample sent at or before t − d, never the current tick's, and a
//! virtual prehistory in which each sender rests at its initial state.
//!
//! Over 800 lines with its tests (a third of it), and one thing: the delivery rule and the
//! per-edge state it needs (routes, held samples, impairments), which every tick's deliveries
//! and the prehistory share.

use controller::Circle;
use scenario::rng::{mix, sample_seed, Rng};
use scenario::{Delay, Impairment, Scenario};
use shared::{AgentId, NeighbourSample};

/// One directed edge as the network sees it.
#[derive(Clone, Debug)]
struct Route {
    from: AgentId,
    delay: Delay,
    /// Index of the delay's ω in `Network::omegas`.
    omega: usize,
    /// Ticks at which the raw delay was negative and clamped.
    clamped: u64,
    /// Largest age t_k − s of a delivered sample, s.
    max_age: f64,
    /// Distinct samples delivered (the held sample changed to a newer one).
    delivered: u64,
    /// The tick of the newest sample delivered so far.
    newest: i64,
    /// The sample the delay rule named at the last delivery (docs/SPEC.md §5's m; -1 before).
    due: i64,
    /// The unclamped delay of that delivery, s.
    raw: f64,
    /// The newest sample delivered so far: what the receiver holds until a newer one arrives.
    held: Option<NeighbourSample<f64>>,
    /// Loss, jitter, duplication, outages (`None`: a perfect edge but for the delay): which of
    /// the sender's [`Outbox::impaired`] fates are this edge's.
    impaired: Option<usize>,
}

/// What became of one sample on an impaired edge.
#[derive(Clone, Copy, Debug)]
struct Fate {
    /// The sample's tick (the slot is stale when it differs).
    tick: i64,
    lost: bool,
    /// Extra delay in periods (fractional).
    jitter: f64,
}

/// The sender's end of an impaired edge: its class, its own random stream and the fate of each
/// recent sample (a ring like the sender's history), drawn as the sample is published.
#[derive(Clone, Debug)]
struct Impaired {
    class: Impairment,
    rng: Rng,
    /// Gilbert–Elliott: in the bad state.
    bad: bool,
    fates: Vec<Fate>,
    lost: u64,
    duplicated: u64,
}

impl Impaired {
    /// Draws the fate of the sample of tick `tick` (sent at `t`), in a fixed order: loss,
    /// burst, jitter, duplication.
    fn draw(&mut self, tick: i64, t: f64, period: f64, capacity: usize) {
        let c = &self.class;
        let mut lost = c.outages.iter().any(|[a, b]| (*a..=*b).contains(&t));
        if let Some(p) = c.loss {
            lost |= self.rng.chance(p);
        }
        if let Some(b) = c.burst {
            let flip = if self.bad {
                b.bad_to_good
            } else {
                b.good_to_bad
            };
            if self.rng.chance(flip) {
                self.bad = !self.bad;
            }
            lost |= self
                .rng
                .chance(if self.bad { b.loss_bad } else { b.loss_good });
        }
        let jitter = c.jitter.map_or(0.0, |j| self.rng.uniform(0.0, j) / period);
        if let Some(p) = c.duplicate {
            // Drawn for every sample (a fixed order of draws), counted for those that arrive.
            self.duplicated += u64::from(self.rng.chance(p) && !lost);
        }
        self.lost += u64::from(lost);
        self.fates[tick as usize % capacity] = Fate { tick, lost, jitter };
    }

    /// The newest sample of `ring` that has arrived (not lost, its send tick s ≤ `m`, and
    /// s + its jitter ≤ `x`, the unrounded (t_k − d)/h of the delivery rule), newer than the one
    /// `held`; it becomes the held one.
    fn arrive(
        &self,
        held: &mut Option<NeighbourSample<f64>>,
        ring: &[Slot],
        capacity: usize,
        m: i64,
        x: f64,
    ) {
        let oldest = held
            .map_or(0, |h| h.sent_tick + 1)
            .max(m - capacity as i64 + 1)
            .max(0);
        for s in (oldest..=m).rev() {
            let (f, sample) = (
                self.fates[s as usize % capacity],
                ring[s as usize % capacity].0,
            );
            if f.tick == s && sample.sent_tick == s && !f.lost && s as f64 + f.jitter <= x {
                *held = Some(sample);
                return;
            }
        }
    }
}

/// The newest sample in a sender's history `ring` with a tick ≤ `m`, if it still holds one.
/// Normally that is sample `m` itself; while a faulted sender publishes nothing, the last one it
/// sent. The history is only as long as the longest delay: what a route delivered before may
/// be gone from it, so the route holds that sample itself (`Route::held`).
fn newest_at_or_before(ring: &[Slot], capacity: usize, m: i64) -> Option<NeighbourSample<f64>> {
    if m < 0 {
        return None;
    }
    let exact = ring[m as usize % capacity].0;
    if exact.sent_tick == m {
        return Some(exact);
    }
    ring.iter()
        .map(|s| s.0)
        .filter(|s| (0..=m).contains(&s.sent_tick))
        .max_by_key(|s| s.sent_tick)
}

/// One sample of a sender's history on a cache line of its own: a delivery reads one slot of a
/// ring it did not read last tick (a cache miss per edge in a large scenario), and an unaligned
/// 56-byte sample would straddle two lines three times in four.
#[derive(Clone, Copy, Debug)]
#[repr(align(64))]
struct Slot(NeighbourSample<f64>);

/// A sample the network refuses to record (the host checks outputs first; this guards the
/// history whatever a bank hands over).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Unpublishable {
    /// The sender is not an agent of the scenario.
    #[error("agent {0} is not in the scenario")]
    UnknownSender(AgentId),
    /// The sample names another sender.
    #[error("agent {from}'s sample names agent {named}")]
    WrongSender {
        /// Who sent it.
        from: AgentId,
        /// The sender it names.
        named: u16,
    },
    /// A published sample cannot be from before the run.
    #[error("sample tick {0} is negative")]
    NegativeTick(i64),
}

/// Per-edge statistics of a run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EdgeStats {
    /// Receiver i.
    pub to: AgentId,
    /// Sender j.
    pub from: AgentId,
    /// Fraction of ticks whose delay was clamped at zero.
    pub clamped_fraction: f64,
    /// Largest age of a delivered sample (delay plus sample-and-hold), s.
    pub max_age: f64,
    /// Samples the sender sent.
    pub sent: u64,
    /// Distinct samples the receiver got (a newer one replaced the one it held).
    pub delivered: u64,
    /// Samples the network lost on this edge (impairments).
    pub lost: u64,
    /// Samples it delivered twice (a second copy never changes the newest held).
    pub duplicated: u64,
}

/// One edge at the last delivery ([`Network::edges_now`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeNow {
    /// Receiver i.
    pub to: AgentId,
    /// Sender j.
    pub from: AgentId,
    /// The delay in force, s (the rule's, clamped at zero).
    pub delay: f64,
    /// Ticks whose delay was clamped at zero so far.
    pub clamped: u64,
    /// Largest age of a delivered sample so far, s.
    pub max_age: f64,
    /// The tick of the sample the receiver holds (`None` before the first).
    pub held_tick: Option<i64>,
    /// Samples the sender sent.
    pub sent: u64,
    /// Distinct samples the receiver got.
    pub delivered: u64,
    /// Samples the network lost on this edge.
    pub lost: u64,
    /// Samples it delivered twice.
    pub duplicated: u64,
}

/// The delayed exchange of [`NeighbourSample`]s between agents.
///
/// Invariant: each sender's history keeps at least the last `capacity` ticks, and `capacity`
/// exceeds the largest delay in ticks by two plus the lead, so every sample a delivery can
/// select is kept, even while samples up to `lead` ticks ahead of the delivered tick arrive.
#[derive(Clone, Debug)]
pub struct Network {
    period: f64,
    trajectory: Circle<f64>,
    /// Per receiver (by index), its incoming routes in the order of its links.
    routes: Vec<Vec<Route>>,
    /// Per sender (by index), what it published.
    outboxes: Vec<Outbox>,
    /// Per sender, x̂_j(0): the prehistory's resting state.
    xh0: Vec<[f64; 2]>,
    capacity: usize,
    /// The distinct delay rates ω of the edges, and sin(ω t_k) of the tick in `sines_tick`:
    /// edges of one class share one sine per tick.
    omegas: Vec<(f64, f64)>,
    sines: Vec<f64>,
    sines_tick: Option<u64>,
}

/// What one sender published: written by its own publishing only, so senders publish side by
/// side ([`Network::outboxes`]); deliveries read it.
///
/// Its first cache line holds what deliveries read and nobody writes after the start (where the
/// ring and the impaired edges are), the count that publishing bumps every tick a line of its
/// own: a receiver on another CPU then finds the line it reads still in its cache instead of
/// fetching it from the sender's CPU for every route, every tick.
#[derive(Clone, Debug)]
#[repr(C, align(64))]
pub(crate) struct Outbox {
    from: AgentId,
    /// Its samples, a ring indexed by tick modulo the network's capacity.
    ring: Vec<Slot>,
    /// Its impaired outgoing edges' sender ends, in the order the receivers' routes name them.
    impaired: Vec<Impaired>,
    /// Samples published.
    published: Published,
}

/// [`Outbox::published`], on a cache line of its own.
#[derive(Clone, Copy, Debug, Default)]
#[repr(align(64))]
struct Published(u64);

/// How samples go into an [`Outbox`]: what every publishing needs of the network.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Publishing {
    period: f64,
}

impl Publishing {
    /// Asks the CPU to fetch the slot the outbox's sample of tick `k` goes into: senders publish
    /// one after the other into rings too large for the cache, each a wait for memory otherwise.
    pub(crate) fn prepare(&self, outbox: &Outbox, k: u64) {
        let ring = &outbox.ring;
        crate::prefetch(&ring[(k % ring.len() as u64) as usize]);
    }

    /// Records what the outbox's sender sent; refused (and not recorded) unless the sample names
    /// that sender and has a tick ≥ 0.
    pub(crate) fn publish(
        &self,
        outbox: &mut Outbox,
        sample: NeighbourSample<f64>,
    ) -> Result<(), Unpublishable> {
        let from = outbox.from;
        if sample.from != from {
            return Err(Unpublishable::WrongSender {
                from,
                named: sample.from.get(),
            });
        }
        let tick = usize::try_from(sample.sent_tick)
            .map_err(|_| Unpublishable::NegativeTick(sample.sent_tick))?;
        // Every ring (and every fates ring) has the network's capacity.
        let capacity = outbox.ring.len();
        outbox.ring[tick % capacity] = Slot(sample);
        outbox.published.0 += 1;
        for imp in &mut outbox.impaired {
            imp.draw(
                sample.sent_tick,
                shared::tick_time(sample.sent_tick, self.period),
                self.period,
                capacity,
            );
        }
        Ok(())
    }
}

/// What a delivery reads of the network: the senders' outboxes and the tick's sines.
struct Senders<'a> {
    period: f64,
    trajectory: &'a Circle<f64>,
    outboxes: &'a [Outbox],
    xh0: &'a [[f64; 2]],
    capacity: usize,
    sines: &'a [f64],
}

impl Senders<'_> {
    /// The sample each of `routes` is due at tick `k` (the delay rule), and a request to the CPU
    /// to fetch its slot: the deliveries that follow read slots spread over every sender's ring,
    /// which read one by one would each wait for memory.
    fn plan(&self, k: u64, routes: &mut [Route]) {
        for route in routes {
            // Same expression as `Delay::raw`, with the shared sine.
            let raw = route.delay.offset + route.delay.amplitude * self.sines[route.omega];
            let (m, clamped) = scenario::sample_number(k, self.period, raw);
            route.clamped += u64::from(clamped);
            (route.due, route.raw) = (m, raw);
            let ring = &self.outboxes[route.from.index()].ring;
            if let Some(slot) = usize::try_from(m).ok().map(|m| &ring[m % self.capacity]) {
                crate::prefetch(slot);
            }
        }
    }

    /// One receiver's samples over its `routes` as [`Senders::plan`] left them for tick `k`,
    /// into `out` in link order.
    fn deliver(&self, k: u64, routes: &mut [Route], out: &mut [NeighbourSample<f64>]) {
        assert!(
            out.len() >= routes.len(),
            "delivery buffer shorter than the links"
        );
        let t = shared::tick_time(k as i64, self.period);
        for (route, slot) in routes.iter_mut().zip(out.iter_mut()) {
            let (m, raw) = (route.due, route.raw);
            let j = route.from.index();
            let outbox = &self.outboxes[j];
            match route.impaired {
                // Never older than the sample held: a sender that missed ticks (a late agent in
                // real time) left slots of its history unfilled, holding a round before's.
                None => match newest_at_or_before(&outbox.ring, self.capacity, m) {
                    Some(s) if route.held.is_none_or(|h| h.sent_tick <= s.sent_tick) => {
                        route.held = Some(s)
                    }
                    _ => {}
                },
                Some(link) => {
                    let x = (t - raw.max(0.0)) / self.period;
                    let ring = &outbox.ring;
                    outbox.impaired[link].arrive(&mut route.held, ring, self.capacity, m, x);
                }
            }
            let got = route.held;
            *slot = match got {
                Some(sample) => sample,
                None => {
                    // Before j sent anything that old: j rests at its initial state (docs/SPEC.md §5).
                    let m = m.min(-1);
                    let s = shared::tick_time(m, self.period);
                    let r = self.trajectory.at(s);
                    let xh0 = self.xh0[j];
                    NeighbourSample {
                        sent_tick: m,
                        sent_t: s,
                        dxh: [xh0[0] - r.x.x, xh0[1] - r.x.y],
                        dxh_dot: [-r.v.x, -r.v.y],
                        from: route.from,
                        reserved: Default::default(),
                    }
                }
            };
            route.max_age = route.max_age.max(t - slot.sent_t);
            if slot.sent_tick > route.newest {
                route.newest = slot.sent_tick;
                route.delivered += u64::from(slot.sent_tick >= 0);
            }
        }
    }
}

impl Network {
    /// The network of a scenario; `xh0[j]` is agent j's initial observer state.
    pub fn new(scenario: &Scenario, xh0: Vec<[f64; 2]>) -> Self {
        Self::with_lead(scenario, xh0, 0)
    }

    /// [`Network::new`] for a receiver whose senders may publish up to `lead` ticks ahead of
    /// the tick it delivers (agents that step on their own, peer to peer): the history is
    /// longer by `lead`, so a sample from ahead never takes the slot of one still due.
    pub fn with_lead(scenario: &Scenario, xh0: Vec<[f64; 2]>, lead: usize) -> Self {
        // Nothing older than the run itself can be delivered (older is prehistory), which bounds
        // the history even for an absurd delay.
        let jitter = scenario
            .edges()
            .filter_map(|(_, e)| e.impairment.as_ref()?.jitter)
            .fold(0.0, f64::max);
        let delay_ticks = ((scenario.max_delay() + jitter) / scenario.period)
            .ceil()
            .min((scenario.ticks() + 1) as f64);
        let capacity = delay_ticks as usize + 2 + lead;
        // Empty slots carry an impossible tick so that they are never selected.
        let empty = NeighbourSample {
            sent_tick: i64::MIN,
            sent_t: f64::NAN,
            dxh: [f64::NAN; 2],
            dxh_dot: [f64::NAN; 2],
            from: AgentId::from_index(0),
            reserved: Default::default(),
        };
        let mut outboxes: Vec<Outbox> = AgentId::all(scenario.agents.len())
            .map(|from| Outbox {
                from,
                ring: vec![Slot(empty); capacity],
                impaired: Vec::new(),
                published: Published::default(),
            })
            .collect();
        let mut omegas: Vec<(f64, f64)> = Vec::new();
        let routes = scenario
            .agents
            .iter()
            .enumerate()
            .map(|(i, a)| {
                a.neighbours
                    .iter()
                    .map(|e| Route {
                        from: e.from,
                        delay: e.delay,
                        omega: match omegas
                            .iter()
                            .position(|&w| w == (e.delay.omega, e.delay.phase))
                        {
                            Some(i) => i,
                            None => {
                                omegas.push((e.delay.omega, e.delay.phase));
                                omegas.len() - 1
                            }
                        },
                        clamped: 0,
                        max_age: 0.0,
                        delivered: 0,
                        newest: -1,
                        due: -1,
                        raw: 0.0,
                        impaired: e.impairment.as_ref().map(|class| {
                            let sender = &mut outboxes[e.from.index()].impaired;
                            // Each edge its own stream: the class's seed and the edge.
                            let edge = ((i as u64) << 32) | e.from.index() as u64;
                            sender.push(Impaired {
                                class: class.clone(),
                                rng: Rng::new(sample_seed(class.seed, mix(edge))),
                                bad: false,
                                fates: vec![
                                    Fate {
                                        tick: i64::MIN,
                                        lost: true,
                                        jitter: 0.0
                                    };
                                    capacity
                                ],
                                lost: 0,
                                duplicated: 0,
                            });
                            sender.len() - 1
                        }),
                        held: None,
                    })
                    .collect()
            })
            .collect();
        Self {
            period: scenario.period,
            trajectory: scenario.trajectory,
            routes,
            outboxes,
            xh0,
            capacity,
            sines: vec![0.0; omegas.len()],
            omegas,
            sines_tick: None,
        }
    }

    /// Fills `out` with what `receiver` gets at tick `k`, one sample per link in link order.
    ///
    /// # Panics
    /// If `out` is shorter than the receiver's links (a host bug: the buffers are sized once).
    pub fn deliver(&mut self, k: u64, receiver: AgentId, out: &mut [NeighbourSample<f64>]) {
        self.update_sines(k);
        let (routes, senders) = self.split();
        let routes = &mut routes[receiver.index()];
        senders.plan(k, routes);
        senders.deliver(k, routes, out);
    }

    /// On each of `receiver`'s links, in link order, the sample number its last delivery was
    /// due (docs/SPEC.md §5's m: what the rule delivers when it has arrived); -1 before the first.
    pub fn due(&self, receiver: AgentId) -> impl Iterator<Item = i64> + '_ {
        self.routes[receiver.index()].iter().map(|r| r.due)
    }

    /// [`Network::deliver`] to every receiver, `out[i]` agent i's samples; shared with
    /// [`crate::team`]'s workers when `parallel` (the same bits: each receiver's routes and
    /// buffer are its own, the senders' histories are only read).
    ///
    /// # Panics
    /// As [`Network::deliver`], and if `out` has not one buffer per agent.
    pub fn deliver_all(&mut self, k: u64, out: &mut [Vec<NeighbourSample<f64>>], parallel: bool) {
        self.update_sines(k);
        let (routes, senders) = self.split();
        let each = |routes: &mut [Vec<Route>], out: &mut [Vec<NeighbourSample<f64>>]| {
            for r in routes.iter_mut() {
                senders.plan(k, r);
            }
            for (r, o) in routes.iter_mut().zip(out) {
                senders.deliver(k, r, o);
            }
        };
        crate::team::split2(parallel, routes, out, |_, r, o| each(r, o));
    }

    /// sin(ω t_k + φ) of every delay class, once per tick.
    fn update_sines(&mut self, k: u64) {
        if self.sines_tick != Some(k) {
            let t = shared::tick_time(k as i64, self.period);
            for (s, &(w, phase)) in self.sines.iter_mut().zip(&self.omegas) {
                *s = (w * t + phase).sin();
            }
            self.sines_tick = Some(k);
        }
    }

    /// The receivers' routes (mutable) apart from what every delivery reads.
    fn split(&mut self) -> (&mut [Vec<Route>], Senders<'_>) {
        (
            &mut self.routes,
            Senders {
                period: self.period,
                trajectory: &self.trajectory,
                outboxes: &self.outboxes,
                xh0: &self.xh0,
                capacity: self.capacity,
                sines: &self.sines,
            },
        )
    }

    /// Records what agent `from` sent; refused (and not recorded) unless the sample names `from`
    /// as its sender and has a tick ≥ 0.
    pub fn publish(
        &mut self,
        from: AgentId,
        sample: NeighbourSample<f64>,
    ) -> Result<(), Unpublishable> {
        let (outboxes, publishing) = self.outboxes();
        let outbox = outboxes
            .get_mut(from.index())
            .ok_or(Unpublishable::UnknownSender(from))?;
        publishing.publish(outbox, sample)
    }

    /// Every sender's outbox, in agent order, and how to publish into one: senders that publish
    /// side by side (each its own outbox) leave the same network as one after the other.
    pub(crate) fn outboxes(&mut self) -> (&mut [Outbox], Publishing) {
        (
            &mut self.outboxes,
            Publishing {
                period: self.period,
            },
        )
    }

    /// Every edge as its last delivery left it, receivers in agent order, each one's links in
    /// link order (no allocation: for a tap in the tick loop).
    pub fn edges_now(&self) -> impl Iterator<Item = EdgeNow> + '_ {
        self.routes.iter().enumerate().flat_map(move |(i, rs)| {
            rs.iter().map(move |r| {
                let outbox = &self.outboxes[r.from.index()];
                let imp = r.impaired.map(|link| &outbox.impaired[link]);
                EdgeNow {
                    to: AgentId::from_index(i),
                    from: r.from,
                    delay: r.raw.max(0.0),
                    clamped: r.clamped,
                    max_age: r.max_age,
                    held_tick: r.held.map(|h| h.sent_tick),
                    sent: outbox.published.0,
                    delivered: r.delivered,
                    lost: imp.map_or(0, |m| m.lost),
                    duplicated: imp.map_or(0, |m| m.duplicated),
                }
            })
        })
    }

    /// Per-edge statistics after `ticks` delivered ticks.
    pub fn stats(&self, ticks: u64) -> Vec<EdgeStats> {
        let ticks = ticks.max(1) as f64;
        self.edges_now()
            .map(|e| EdgeStats {
                to: e.to,
                from: e.from,
                clamped_fraction: e.clamped as f64 / ticks,
                max_age: e.max_age,
                sent: e.sent,
                delivered: e.delivered,
                lost: e.lost,
                duplicated: e.duplicated,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 1e-3;

    /// The delivery rule at tick `k` for delay `d`.
    fn sample(k: u64, d: &Delay) -> (i64, bool) {
        scenario::sample_number(k, H, d.raw(k as f64 * H))
    }

    pub(super) fn constant(d: f64) -> Delay {
        Delay {
            offset: d,
            amplitude: 0.0,
            omega: 0.0,
            phase: 0.0,
        }
    }

    /// The paper scenario cut to agents 1 and 2, agent 1 receiving from agent 2 over `delay`
    /// with `impairment`, agent 2 from no one.
    pub(super) fn one_edge(delay: Delay, impairment: Option<scenario::Impairment>) -> Scenario {
        let mut s = Scenario::paper();
        s.agents.truncate(2);
        s.agents[0].neighbours = vec![scenario::Edge {
            from: AgentId::from_index(1),
            weight: 1.0,
            delay_name: "d".into(),
            delay,
            dbar: 0.0,
            impairment,
        }];
        s.agents[1].neighbours.clear();
        s
    }

    #[test]
    fn zero_delay_delivers_the_previous_tick_never_the_current_one() {
        for k in 1..50 {
            assert_eq!(sample(k, &constant(0.0)), (k as i64 - 1, false));
        }
        assert_eq!(
            sample(0, &constant(0.0)).0,
            -1,
            "tick 0 sees the prehistory"
        );
    }

    #[test]
    fn delay_selects_the_newest_sample_sent_at_or_before_t_minus_d() {
        // t = 100 ms, d = 2.5 ms: the newest send time <= 97.5 ms is 97 ms.
        assert_eq!(sample(100, &constant(2.5e-3)).0, 97);
        // d = 0.5 ms: floor(99.5) = 99 = k - 1.
        assert_eq!(sample(100, &constant(0.5e-3)).0, 99);
        // d = 30.2 ms: floor(69.8) = 69.
        assert_eq!(sample(100, &constant(30.2e-3)).0, 69);
    }

    #[test]
    fn negative_delays_are_clamped_to_zero_and_counted() {
        // c + A sin(ωt) with c = -1: always negative, always clamped.
        let d = Delay {
            offset: -1.0,
            amplitude: 0.5,
            omega: 0.5,
            phase: 0.0,
        };
        assert_eq!(sample(10, &d), (9, true));
        assert_eq!(d.at(1.0), 0.0);
    }

    #[test]
    fn prehistory_is_the_sender_at_rest_at_its_initial_state() {
        let s = one_edge(constant(0.0505), None);
        let xh0 = vec![[0.0, 0.0], [0.7, 0.4]];
        let mut net = Network::new(&s, xh0);
        let blank = NeighbourSample {
            sent_tick: 0,
            sent_t: 0.0,
            dxh: [0.0; 2],
            dxh_dot: [0.0; 2],
            from: AgentId::from_index(1),
            reserved: Default::default(),
        };
        let mut out = [blank];
        net.deliver(10, AgentId::from_index(0), &mut out);
        // t = 10 ms, d = 50.5 ms: sample m = floor(-40.5) = -41, sent at s = -41 ms.
        let r = s.trajectory.at(-0.041);
        assert_eq!(out[0].sent_tick, -41);
        assert_eq!(out[0].dxh, [0.7 - r.x.x, 0.4 - r.x.y]);
        assert_eq!(out[0].dxh_dot, [-r.v.x, -r.v.y]);
        // Once agent 2 has sent samples old enough, they are delivered exactly.
        for k in 0..=60 {
            net.publish(
                AgentId::from_index(1),
                NeighbourSample {
                    sent_tick: k,
                    sent_t: k as f64 * H,
                    dxh: [k as f64, 0.0],
                    dxh_dot: [0.0; 2],
                    from: AgentId::from_index(1),
                    reserved: Default::default(),
                },
            )
            .unwrap();
        }
        net.deliver(61, AgentId::from_index(0), &mut out);
        // t = 61 ms: floor(10.5) = 10.
        assert_eq!((out[0].sent_tick, out[0].dxh[0]), (10, 10.0));
    }

    #[test]
    fn sample_and_hold_repeats_a_sample_while_the_delay_grows() {
        // Over a rising delay, successive ticks may select the same sample; never a newer one
        // before an older one (ḋ < 1 keeps the order).
        let d = Delay {
            offset: 0.3,
            amplitude: 0.6,
            omega: 0.5,
            phase: 0.0,
        };
        let mut last = i64::MIN;
        let mut repeats = 0;
        for k in 0..20_000 {
            let (m, _) = sample(k, &d);
            assert!(m >= last, "tick {k}: sample {m} after {last}");
            repeats += u32::from(m == last);
            last = m;
        }
        assert!(repeats > 0);
    }
}

#[cfg(test)]
mod hold_tests {
    use super::*;

    #[test]
    fn a_silent_sender_is_held_at_its_last_sample() {
        let s = super::tests::one_edge(super::tests::constant(0.0), None);
        let mut net = Network::new(&s, vec![[0.0; 2]; 2]);
        let sample = |k: i64| NeighbourSample {
            sent_tick: k,
            sent_t: k as f64 * 1e-3,
            dxh: [k as f64, 0.0],
            dxh_dot: [0.0; 2],
            from: AgentId::from_index(1),
            reserved: Default::default(),
        };
        for k in 0..10 {
            net.publish(AgentId::from_index(1), sample(k)).unwrap();
        }
        let mut out = [sample(0)];
        // Agent 2 falls silent after tick 9: ticks 10..5000 keep delivering sample 9.
        for k in [11, 500, 5000] {
            net.deliver(k, AgentId::from_index(0), &mut out);
            assert_eq!(out[0].sent_tick, 9, "tick {k}");
        }
        net.publish(AgentId::from_index(1), sample(5000)).unwrap();
        net.deliver(5001, AgentId::from_index(0), &mut out);
        assert_eq!(
            out[0].sent_tick, 5000,
            "fresh samples flow again after a restart"
        );
    }

    /// A sender that misses ticks (a late agent in real time) leaves slots of its history
    /// unfilled, holding samples of a round before: whatever it misses, under the paper's
    /// time-varying delay z (1.3 s at most, the history's length with two ticks to spare),
    /// every delivery is the newest sample sent at or before the delay rule's tick, and never
    /// older than the one before.
    #[test]
    fn a_sender_that_misses_ticks_is_held_at_its_newest_sample_never_an_older_one() {
        let paper = Scenario::paper();
        let z = paper.agents[0].neighbours[1].delay;
        assert!(
            (z.offset + z.amplitude - 1.3).abs() < 1e-12,
            "the paper's delay z"
        );
        let s = super::tests::one_edge(z, None);
        let mut net = Network::new(&s, vec![[0.0; 2]; 2]);
        let sample = |k: u64| NeighbourSample {
            sent_tick: k as i64,
            sent_t: k as f64 * 1e-3,
            dxh: [k as f64, 0.0],
            dxh_dot: [0.0; 2],
            from: AgentId::from_index(1),
            reserved: Default::default(),
        };
        // Runs of missed ticks, 1 to 16 long, one tick in eight on average (xorshift).
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut rand = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let (mut published, mut missing, mut last) = (Vec::new(), 0u64, i64::MIN);
        let mut out = [sample(0)];
        for k in 0..8000u64 {
            net.deliver(k, AgentId::from_index(0), &mut out);
            let due = s.agents[0].neighbours[0].sample_number(k, s.period).0;
            let newest = published.iter().rev().find(|&&p| p as i64 <= due).copied();
            let got = out[0].sent_tick;
            assert!(got >= last, "tick {k}: sample {got} after sample {last}");
            if let Some(newest) = newest {
                assert_eq!(got, newest as i64, "tick {k}: due {due}");
            }
            last = got;
            if missing == 0 && rand() % 8 == 0 {
                missing = 1 + rand() % 16;
            }
            if missing > 0 {
                missing -= 1;
            } else {
                net.publish(AgentId::from_index(1), sample(k)).unwrap();
                published.push(k);
            }
        }
    }

    #[test]
    fn a_sample_with_a_wrong_sender_or_a_negative_tick_is_refused_not_recorded() {
        let s = Scenario::paper();
        let mut net = Network::new(&s, vec![[0.0; 2]; 6]);
        let a2 = AgentId::from_index(1);
        let good = NeighbourSample {
            sent_tick: 3,
            sent_t: 3e-3,
            dxh: [1.0, 0.0],
            dxh_dot: [0.0; 2],
            from: a2,
            reserved: Default::default(),
        };
        assert_eq!(net.publish(a2, good), Ok(()));
        let claims = NeighbourSample {
            from: AgentId::new(999).unwrap(),
            ..good
        };
        assert!(matches!(
            net.publish(a2, claims),
            Err(Unpublishable::WrongSender { named: 999, .. })
        ));
        let early = NeighbourSample {
            sent_tick: -5,
            ..good
        };
        assert_eq!(net.publish(a2, early), Err(Unpublishable::NegativeTick(-5)));
        let stranger = AgentId::new(999).unwrap();
        assert_eq!(
            net.publish(
                stranger,
                NeighbourSample {
                    from: stranger,
                    ..good
                }
            ),
            Err(Unpublishable::UnknownSender(stranger))
        );
    }
}

#[cfg(test)]
mod impairment_tests {
    use super::*;
    use scenario::{Burst, Impairment};

    const H: f64 = 1e-3;

    /// Agent 1 receiving from agent 2 over a constant 5 ms delay with impairment `imp`, run for
    /// `ticks`: the sample ticks agent 1 got, tick by tick, and the edge's statistics.
    fn run(imp: Option<Impairment>, ticks: u64) -> (Vec<i64>, EdgeStats) {
        let mut s = super::tests::one_edge(super::tests::constant(5e-3), imp);
        s.duration = ticks as f64 * H;
        let mut net = Network::new(&s, vec![[0.0; 2]; 2]);
        let mut got = Vec::new();
        let mut out = [idle(); 1];
        for k in 0..ticks {
            net.deliver(k, AgentId::from_index(0), &mut out);
            got.push(out[0].sent_tick);
            let mut sample = idle();
            sample.sent_tick = k as i64;
            sample.sent_t = k as f64 * H;
            net.publish(AgentId::from_index(1), sample).unwrap();
        }
        (got, net.stats(ticks)[0].clone())
    }

    /// The distinct samples (ticks ≥ 0) among `got`.
    fn distinct(got: &[i64]) -> u64 {
        let mut d: Vec<i64> = got.iter().copied().filter(|&s| s >= 0).collect();
        d.dedup();
        d.len() as u64
    }

    fn idle() -> NeighbourSample<f64> {
        NeighbourSample {
            sent_tick: 0,
            sent_t: 0.0,
            dxh: [0.0; 2],
            dxh_dot: [0.0; 2],
            from: AgentId::from_index(1),
            reserved: Default::default(),
        }
    }

    #[test]
    fn a_perfect_edge_delivers_every_sample_once_and_counts_nothing_lost() {
        let (got, st) = run(None, 2_000);
        assert_eq!(got[1_000], 1_000 - 5, "5 ms late");
        assert_eq!((st.sent, st.lost, st.duplicated), (2_000, 0, 0));
        assert_eq!(st.delivered, distinct(&got));
        assert!(
            st.delivered > 1_950,
            "nearly every sample (the rule's rounding skips a few)"
        );
        // An impairment that does nothing delivers the same samples.
        let (same, _) = run(Some(Impairment::default()), 2_000);
        assert_eq!(same, got);
    }

    #[test]
    fn independent_loss_loses_its_share_and_the_receiver_holds_the_newest_it_got() {
        let imp = Impairment {
            loss: Some(0.2),
            seed: 3,
            ..Impairment::default()
        };
        let (got, st) = run(Some(imp.clone()), 20_000);
        let share = st.lost as f64 / st.sent as f64;
        assert!((share - 0.2).abs() < 0.01, "{share}");
        assert!(
            got.windows(2).all(|w| w[1] >= w[0]),
            "never an older sample after a newer one"
        );
        assert_eq!(st.delivered, distinct(&got));
        let perfect = run(None, 20_000).1.delivered;
        assert!(
            st.delivered + st.lost >= perfect,
            "a sample is delivered, lost, or skipped as without loss"
        );
        assert_eq!(
            run(Some(imp), 20_000).0,
            got,
            "the same draws for the same seed"
        );
        let other = Impairment {
            loss: Some(0.2),
            seed: 4,
            ..Impairment::default()
        };
        assert_ne!(run(Some(other), 20_000).0, got);
    }

    #[test]
    fn bursty_loss_comes_in_bursts_of_the_chains_length() {
        // Bad state lasts 1 / 0.1 = 10 samples on average and loses everything; good loses
        // nothing; P(good → bad) = 0.01: a tenth of the time bad (10 / (10 + 100)).
        let imp = Impairment {
            burst: Some(Burst {
                good_to_bad: 0.01,
                bad_to_good: 0.1,
                loss_good: 0.0,
                loss_bad: 1.0,
            }),
            seed: 9,
            ..Impairment::default()
        };
        let (got, st) = run(Some(imp), 50_000);
        let share = st.lost as f64 / st.sent as f64;
        assert!((share - 1.0 / 11.0).abs() < 0.02, "{share}");
        // A burst of L lost samples is a jump of L + 1 in what is held. Bursts are geometric
        // with mean 10; those of L ≥ 2 (jumps > 2, beyond the delivery rule's own rounding
        // skips) have mean 11, so jumps of 12 on average.
        let jumps: Vec<i64> = got
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|&g| g > 2)
            .collect();
        let mean = jumps.iter().sum::<i64>() as f64 / jumps.len() as f64;
        assert!(
            (10.0..14.0).contains(&mean),
            "mean jump {mean} ticks over {}",
            jumps.len()
        );
    }

    #[test]
    fn jitter_reorders_and_the_newest_sample_wins() {
        let imp = Impairment {
            jitter: Some(4e-3),
            seed: 1,
            ..Impairment::default()
        };
        let (got, st) = run(Some(imp), 5_000);
        assert!(got.windows(2).all(|w| w[1] >= w[0]), "newest-hold");
        // Ages: at least the delay, at most delay + jitter (+ one tick of rounding).
        for (k, &s) in got.iter().enumerate().skip(20) {
            let age = k as i64 - s;
            assert!((5..=10).contains(&age), "tick {k}: age {age}");
        }
        assert!(
            st.delivered < st.sent - 5,
            "overtaken samples are never delivered"
        );
        assert_eq!(st.lost, 0);
    }

    #[test]
    fn an_outage_loses_everything_sent_in_its_window_and_duplicates_change_nothing() {
        let imp = Impairment {
            outages: vec![[0.4995, 0.7005]],
            duplicate: Some(0.5),
            seed: 2,
            ..Impairment::default()
        };
        let (got, st) = run(Some(imp), 1_000);
        assert_eq!(st.lost, 201, "ticks 500..=700");
        // Until the first sample after the window arrives, the last one before it is held.
        assert_eq!(got[600], 499);
        assert_eq!(got[704], 499);
        assert!(got[720] > 700, "{}", got[720]);
        // Half of the 799 samples that were not lost arrive twice.
        assert!((350..450).contains(&st.duplicated), "{}", st.duplicated);
        let (plain, _) = run(
            Some(Impairment {
                outages: vec![[0.4995, 0.7005]],
                ..Impairment::default()
            }),
            1_000,
        );
        assert_eq!(plain, got, "a second copy never changes what is held");
    }
}
