//! The loop's side: what a finished tick leaves, as fixed-size [`Record`]s pushed into the
//! queue. Nothing here allocates after [`Tap::new`] (counted: [`TapCounts::allocations`]).

use shared::{AgentId, Faults, MAX_DYN_PARAMS};
use sim::metrics::Errors;
use sim::{BankTick, TickView};

/// One fixed-size record of a tick (the queue's element).
#[derive(Clone, Copy, Debug)]
pub enum Record {
    /// One agent at a CSV row: what the CSV records of it, and more.
    Agent(AgentRow),
    /// One edge at a CSV row.
    Edge(EdgeRow),
    /// A hardware-in-the-loop bank's figures at a CSV row.
    Hil {
        /// The tick and its time, s.
        k: u64,
        /// Time, s.
        t: f64,
        /// The bank's figures.
        bank: BankTick,
    },
    /// An agent's faults changed (any tick, not only rows).
    Fault {
        /// The tick.
        k: u64,
        /// Time, s.
        t: f64,
        /// The agent.
        agent: AgentId,
        /// Its faults before this tick.
        before: Faults,
        /// Its faults at this tick.
        now: Faults,
    },
    /// The end of a CSV row: the run's figures; its agents and edges came before it.
    Row {
        /// The tick.
        k: u64,
        /// Time, s.
        t: f64,
        /// x_d.
        xd: [f64; 2],
        /// ẋ_d.
        xd_dot: [f64; 2],
        /// The run's errors over agents.
        errors: Errors,
        /// Whether the 3D scene is drawn at this row.
        scene: bool,
    },
}

/// One agent at a CSV row. `x`, `dx`, `obs`, `theta_k`, `theta_d` and `tau` are computed as the
/// CSV's columns are (the same bits).
#[derive(Clone, Copy, Debug)]
pub struct AgentRow {
    /// The tick.
    pub k: u64,
    /// Time, s.
    pub t: f64,
    /// The agent.
    pub agent: AgentId,
    /// Joint angles, rad (the true plant's).
    pub q: [f64; 2],
    /// x_i.
    pub x: [f64; 2],
    /// Δx_i = x_i − x_d.
    pub dx: [f64; 2],
    /// Δ̃x_i = x̂_i − x_i.
    pub obs: [f64; 2],
    /// x_i minus the mean of its in-neighbours' x_j (zero without neighbours).
    pub sync: [f64; 2],
    /// θ̂k_i.
    pub theta_k: [f64; 2],
    /// θ̂d_i, the first `p` entries.
    pub theta_d: [f64; MAX_DYN_PARAMS],
    /// How many of `theta_d` are the scenario's.
    pub p: u8,
    /// τ_i.
    pub tau: [f64; 2],
    /// The tick's faults.
    pub faults: Faults,
}

/// One edge at a CSV row ([`sim::network::EdgeNow`] at that tick).
#[derive(Clone, Copy, Debug)]
pub struct EdgeRow {
    /// The tick.
    pub k: u64,
    /// Time, s.
    pub t: f64,
    /// Its index among the scenario's edges (receivers in order, each one's links in order).
    pub index: u32,
    /// The edge.
    pub now: sim::network::EdgeNow,
}

/// What to do when the queue is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Overflow {
    /// Drop the record and count it: real time, where the loop must not wait.
    Drop,
    /// Wait for room: in process and lockstep, where the file must hold every row.
    Wait,
}

/// The loop's counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TapCounts {
    /// Records queued.
    pub queued: u64,
    /// Records dropped because the queue was full ([`Overflow::Drop`]), or its encoder gone.
    pub dropped: u64,
    /// Times the loop slept 50 µs for room ([`Overflow::Wait`]).
    pub waited: u64,
    /// Allocations the tap made on the loop's thread after start-up (0 by design).
    pub allocations: u64,
}

/// The tick loop's end of a recording.
pub struct Tap {
    queue: spsc::Producer<Record>,
    overflow: Overflow,
    /// Every this many rows the scene is drawn.
    scene_rows: u64,
    rows: u64,
    /// Per agent, the indices of its in-neighbours.
    neighbours: Vec<Vec<usize>>,
    /// Per agent, its faults at the last tick.
    faults: Vec<Faults>,
    hil: bool,
    allocations: fn() -> u64,
    counts: TapCounts,
}

impl Tap {
    pub(crate) fn new(
        queue: spsc::Producer<Record>,
        scenario: &scenario::Scenario,
        overflow: Overflow,
        hil: bool,
        allocations: fn() -> u64,
    ) -> Self {
        let row_s = scenario.period * f64::from(scenario.record_every);
        Self {
            queue,
            overflow,
            scene_rows: ((crate::SCENE_PERIOD_S / row_s).round() as u64).max(1),
            rows: 0,
            neighbours: scenario
                .agents
                .iter()
                .map(|a| a.neighbours.iter().map(|e| e.from.index()).collect())
                .collect(),
            faults: vec![Faults::empty(); scenario.agents.len()],
            hil,
            allocations,
            counts: TapCounts::default(),
        }
    }

    /// Pushes what tick `v` leaves: fault changes on every tick, the agents, edges, HIL figures
    /// and the row's end on the CSV's rows.
    pub fn tick(&mut self, v: &TickView<'_>) {
        let before = (self.allocations)();
        for (i, &now) in v.faults.iter().enumerate() {
            let was = std::mem::replace(&mut self.faults[i], now);
            if was != now {
                self.push(Record::Fault {
                    k: v.k,
                    t: v.t,
                    agent: AgentId::from_index(i),
                    before: was,
                    now,
                });
            }
        }
        if v.row {
            self.row(v);
        }
        self.counts.allocations += (self.allocations)() - before;
    }

    fn row(&mut self, v: &TickView<'_>) {
        for (i, a) in v.agents.iter().enumerate() {
            let ns = &self.neighbours[i];
            let sync = if ns.is_empty() {
                [0.0; 2]
            } else {
                let n = ns.len() as f64;
                let sum = ns.iter().fold([0.0; 2], |s, &j| {
                    let x = v.agents[j].x;
                    [s[0] + x[0], s[1] + x[1]]
                });
                [a.x[0] - sum[0] / n, a.x[1] - sum[1] / n]
            };
            // The scenario's parameters, at most MAX_DYN_PARAMS by construction (a slice of the
            // telemetry's array).
            let mut theta_d = [0.0; MAX_DYN_PARAMS];
            let p = a.theta_d.len().min(MAX_DYN_PARAMS);
            theta_d[..p].copy_from_slice(&a.theta_d[..p]);
            let record = Record::Agent(AgentRow {
                k: v.k,
                t: v.t,
                agent: AgentId::from_index(i),
                q: v.plants[i].state().q,
                x: a.x,
                dx: a.dx(v.xd),
                obs: a.obs(),
                sync,
                theta_k: a.theta_k,
                theta_d,
                p: p as u8,
                tau: a.tau,
                faults: v.faults[i],
            });
            self.push(record);
        }
        for (index, now) in v.network.edges_now().enumerate() {
            self.push(Record::Edge(EdgeRow {
                k: v.k,
                t: v.t,
                index: index as u32,
                now,
            }));
        }
        if self.hil {
            self.push(Record::Hil {
                k: v.k,
                t: v.t,
                bank: v.bank,
            });
        }
        self.push(Record::Row {
            k: v.k,
            t: v.t,
            xd: v.xd,
            xd_dot: v.xd_dot,
            errors: v.errors,
            scene: self.rows % self.scene_rows == 0,
        });
        self.rows += 1;
    }

    fn push(&mut self, record: Record) {
        let mut record = record;
        loop {
            match self.queue.push(record) {
                Ok(()) => {
                    self.counts.queued += 1;
                    return;
                }
                // No encoder left to make room (it failed): waiting would be for ever.
                Err(_) if self.queue.abandoned() => {
                    self.counts.dropped += 1;
                    return;
                }
                Err(back) => match self.overflow {
                    Overflow::Drop => {
                        self.counts.dropped += 1;
                        return;
                    }
                    Overflow::Wait => {
                        self.counts.waited += 1;
                        record = back;
                        std::thread::sleep(std::time::Duration::from_micros(50));
                    }
                },
            }
        }
    }

    /// The counts so far.
    pub fn counts(&self) -> TapCounts {
        self.counts
    }
}
