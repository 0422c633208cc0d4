//! The network emulator (SPEC §5): per-edge time-varying delays clamped at zero, sample-and-hold
//! delivery of the newest sample sent at or before t − d, never the current tick's, and a
//! virtual prehistory in which each sender rests at its initial state.

use crate::scenario::{Delay, Scenario};
use controller::{Circle, Trajectory};
use shared::{AgentId, NeighbourSample};

/// One directed edge as the network sees it.
#[derive(Clone, Debug)]
struct Route {
    from: AgentId,
    delay: Delay,
    /// Ticks at which the raw delay was negative and clamped.
    clamped: u64,
    /// Largest age t_k − s of a delivered sample, s.
    max_age: f64,
}

/// Per-edge statistics of a run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EdgeStats {
    /// Receiver i.
    pub to: u16,
    /// Sender j.
    pub from: u16,
    /// Fraction of ticks whose delay was clamped at zero.
    pub clamped_fraction: f64,
    /// Largest age of a delivered sample (delay plus sample-and-hold), s.
    pub max_age: f64,
}

/// The delayed exchange of [`NeighbourSample`]s between agents.
///
/// Invariant: each sender's history keeps at least the last `capacity` ticks, and `capacity`
/// exceeds the largest delay in ticks by two, so every sample a delivery can select is kept.
#[derive(Clone, Debug)]
pub struct Network {
    period: f64,
    trajectory: Circle<f64>,
    /// Per receiver (by index), its incoming routes in the order of its links.
    routes: Vec<Vec<Route>>,
    /// Per sender, a ring of its samples indexed by tick modulo `capacity`.
    history: Vec<Vec<NeighbourSample<f64>>>,
    /// Per sender, x̂_j(0): the prehistory's resting state.
    xh0: Vec<[f64; 2]>,
    capacity: usize,
}

impl Network {
    /// The network of a scenario; `xh0[j]` is agent j's initial observer state.
    pub fn new(scenario: &Scenario, xh0: Vec<[f64; 2]>) -> Self {
        let capacity = (scenario.max_delay() / scenario.period).ceil() as usize + 2;
        let routes = scenario
            .agents
            .iter()
            .map(|a| {
                a.neighbours
                    .iter()
                    .map(|e| Route {
                        from: e.from,
                        delay: e.delay,
                        clamped: 0,
                        max_age: 0.0,
                    })
                    .collect()
            })
            .collect();
        let empty = NeighbourSample {
            sent_tick: i64::MIN,
            sent_t: f64::NAN,
            dxh: [f64::NAN; 2],
            dxh_dot: [f64::NAN; 2],
            from: AgentId::from_index(0),
        };
        Self {
            period: scenario.period,
            trajectory: scenario.trajectory,
            routes,
            history: vec![vec![empty; capacity]; scenario.agents.len()],
            xh0,
            capacity,
        }
    }

    /// The sample number agent i uses at tick k over an edge with delay d (SPEC §5):
    /// m = min(⌊(t_k − d(t_k)) / h⌋, k − 1).
    pub fn sample_number(k: u64, period: f64, delay: &Delay) -> (i64, bool) {
        let t = k as f64 * period;
        let raw = delay.raw(t);
        let d = raw.max(0.0);
        let m = ((t - d) / period).floor() as i64;
        (m.min(k as i64 - 1), raw < 0.0)
    }

    /// Fills `out` with what `receiver` gets at tick `k`, one sample per link in link order.
    ///
    /// # Panics
    /// If `out` is shorter than the receiver's links.
    pub fn deliver(&mut self, k: u64, receiver: AgentId, out: &mut [NeighbourSample<f64>]) {
        let t = k as f64 * self.period;
        for (route, slot) in self.routes[receiver.index()].iter_mut().zip(out.iter_mut()) {
            let (m, clamped) = Self::sample_number(k, self.period, &route.delay);
            route.clamped += u64::from(clamped);
            let j = route.from.index();
            *slot = if m < 0 {
                let s = m as f64 * self.period;
                let r = self.trajectory.at(s);
                let xh0 = self.xh0[j];
                NeighbourSample {
                    sent_tick: m,
                    sent_t: s,
                    dxh: [xh0[0] - r.x.x, xh0[1] - r.x.y],
                    dxh_dot: [-r.v.x, -r.v.y],
                    from: route.from,
                }
            } else {
                let s = self.history[j][m as usize % self.capacity];
                debug_assert_eq!(s.sent_tick, m, "history keeps every deliverable sample");
                s
            };
            route.max_age = route.max_age.max(t - slot.sent_t);
        }
    }

    /// Records what agent `sample.from` sent at tick `sample.sent_tick` (≥ 0).
    pub fn publish(&mut self, sample: NeighbourSample<f64>) {
        let tick = usize::try_from(sample.sent_tick).expect("published samples have a tick >= 0");
        self.history[sample.from.index()][tick % self.capacity] = sample;
    }

    /// Per-edge statistics after `ticks` delivered ticks.
    pub fn stats(&self, ticks: u64) -> Vec<EdgeStats> {
        let ticks = ticks.max(1) as f64;
        self.routes
            .iter()
            .enumerate()
            .flat_map(|(i, rs)| {
                rs.iter().map(move |r| EdgeStats {
                    to: AgentId::from_index(i).get(),
                    from: r.from.get(),
                    clamped_fraction: r.clamped as f64 / ticks,
                    max_age: r.max_age,
                })
            })
            .collect()
    }
}
