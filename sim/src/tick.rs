//! The host's tick loop: plants, network and a bank of controllers, one way per tick:
//! measure → step (through a [`ControllerBank`]) → publish → record → integrate.

use crate::agents::{BuildError, ControllerKind, FloatType};
use crate::bank::{idle_output, initial_tips, BankTick, ControllerBank, InProcess, TickError};
use crate::metrics::{AgentTick, Metrics};
use crate::network::{EdgeStats, Network, Outbox};
use crate::record::{Recorder, Series};
use crate::team::{split, split2, split3};
use crate::Plant;
use scenario::Scenario;
use shared::{AgentId, Faults, Measurement, NeighbourSample, StepOutput};
use std::io::Write;
use std::mem::MaybeUninit;
use std::time::Instant;

/// The host's world: true plants, the network, and the buffers of one tick.
pub struct Simulation {
    scenario: Scenario,
    plants: Vec<Plant>,
    network: Network,
    measurements: Vec<Measurement<f64>>,
    delivered: Vec<Vec<NeighbourSample<f64>>>,
    outputs: Vec<StepOutput<f64>>,
    faults: Vec<Faults>,
    books: Vec<Books>,
    next_tick: u64,
    /// Whether the last tick's bank shares its work with [`crate::team`] (it decides, and the
    /// host's own per-agent work follows it, in the same shares: measuring, deliveries,
    /// publishing and plant integration, so an agent's data stay on one CPU).
    parallel: bool,
}

/// One agent's counts over a run.
#[derive(Clone, Debug)]
struct Books {
    log: FaultLog,
    /// Ticks whose torque was saturated.
    saturated: u64,
    /// Ticks whose θ̂k update was projected into its box.
    projected: u64,
}

/// One agent's faults over a run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FaultLog {
    /// The agent.
    pub agent: AgentId,
    /// Ticks with any fault.
    pub ticks: u64,
    /// Every fault seen, as bits ([`Faults::bits`]).
    pub flags: Faults,
    /// The same, by name, kebab-case like every name in the summary (`singular-jacobian`).
    pub flag_names: Vec<String>,
    /// First faulted tick.
    pub first_tick: Option<u64>,
    /// Last faulted tick.
    pub last_tick: Option<u64>,
}

impl FaultLog {
    /// Counts tick `k`'s faults `f` (nothing when healthy).
    fn record(&mut self, k: u64, f: Faults) {
        if f.is_empty() {
            return;
        }
        self.ticks += 1;
        if !self.flags.contains(f) {
            self.flags |= f;
            self.flag_names = fault_names(self.flags);
        }
        self.first_tick.get_or_insert(k);
        self.last_tick = Some(k);
    }
}

impl Simulation {
    /// Plants at rest at their q(0); the network's prehistory rests at x̂(0) = x(0).
    pub fn new(scenario: Scenario) -> Self {
        let plants: Vec<Plant> = scenario
            .agents
            .iter()
            .map(|a| Plant::new(scenario.plant, a.q0))
            .collect();
        let network = Network::new(&scenario, initial_tips(&scenario));
        let n = scenario.agents.len();
        Self {
            measurements: scenario
                .agents
                .iter()
                .map(|a| Measurement {
                    tick: 0,
                    t: 0.0,
                    q: a.q0,
                    q_dot: [0.0; 2],
                    x: [0.0; 2],
                    agent: a.id,
                    reserved: Default::default(),
                })
                .collect(),
            delivered: scenario
                .agents
                .iter()
                .map(|a| vec![idle_output(a.id).sample; a.neighbours.len()])
                .collect(),
            outputs: scenario.agents.iter().map(|a| idle_output(a.id)).collect(),
            faults: vec![Faults::empty(); n],
            books: AgentId::all(n)
                .map(|agent| Books {
                    log: FaultLog {
                        agent,
                        ticks: 0,
                        flags: Faults::empty(),
                        flag_names: Vec::new(),
                        first_tick: None,
                        last_tick: None,
                    },
                    saturated: 0,
                    projected: 0,
                })
                .collect(),
            parallel: false,
            plants,
            network,
            scenario,
            next_tick: 0,
        }
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The plants.
    pub fn plants(&self) -> &[Plant] {
        &self.plants
    }

    /// The network.
    pub fn network(&self) -> &Network {
        &self.network
    }

    /// Agent `agent`'s measurement and delivered samples of the last tick: what its controller
    /// got.
    pub fn inputs(&self, agent: AgentId) -> (&Measurement<f64>, &[NeighbourSample<f64>]) {
        let i = agent.index();
        (&self.measurements[i], &self.delivered[i])
    }

    /// The last tick's faults per agent.
    pub fn faults(&self) -> &[Faults] {
        &self.faults
    }

    /// Faults per agent so far.
    pub fn fault_log(&self) -> Vec<FaultLog> {
        self.books.iter().map(|b| b.log.clone()).collect()
    }

    /// Ticks completed.
    pub fn ticks_done(&self) -> u64 {
        self.next_tick
    }

    /// One tick: measure every plant, deliver, step the bank, publish the own samples. The
    /// plants are not moved: call [`Simulation::integrate`] after recording.
    pub fn tick(&mut self, bank: &mut dyn ControllerBank) -> Result<&[StepOutput<f64>], TickError> {
        let k = self.next_tick;
        let t = k as f64 * self.scenario.period;
        self.parallel = bank.shares_ticks();
        let measure = |_, ms: &mut [Measurement<f64>], plants: &mut [Plant]| {
            for (m, p) in ms.iter_mut().zip(&*plants) {
                let s = p.state();
                *m = Measurement {
                    tick: k,
                    t,
                    q: s.q,
                    q_dot: s.q_dot,
                    x: p.tip(),
                    agent: m.agent,
                    reserved: Default::default(),
                };
            }
        };
        split2(
            self.parallel,
            &mut self.measurements,
            &mut self.plants,
            measure,
        );
        self.network
            .deliver_all(k, &mut self.delivered, self.parallel);
        self.faults.fill(Faults::empty());
        bank.step(
            k,
            &self.measurements,
            &self.delivered,
            &mut self.outputs,
            &mut self.faults,
        )?;
        let (outboxes, publishing) = self.network.outboxes();
        let outputs = &self.outputs;
        let publish = |r: std::ops::Range<usize>,
                       boxes: &mut [Outbox],
                       faults: &mut [Faults],
                       books: &mut [Books]| {
            for outbox in &*boxes {
                publishing.prepare(outbox, k);
            }
            for (((o, f), b), outbox) in outputs[r].iter().zip(faults).zip(books).zip(boxes) {
                // A held output's telemetry is the last step's: only this tick's own step counts.
                if f.publishes() {
                    b.projected += u64::from(o.telemetry.projected != 0);
                    if publishing.publish(outbox, o.sample).is_err() {
                        *f |= Faults::BAD_OUTPUT;
                    }
                }
                b.log.record(k, *f);
            }
        };
        split3(
            self.parallel,
            outboxes,
            &mut self.faults,
            &mut self.books,
            publish,
        );
        self.next_tick = k + 1;
        Ok(&self.outputs)
    }

    /// Integrates every plant over one period under the last tick's torques (zero-order hold);
    /// shared with [`crate::team`]'s workers when the last tick's bank shares its own
    /// ([`ControllerBank::shares_ticks`]; each plant alone: the same bits).
    pub fn integrate(&mut self) {
        let (h, n) = (self.scenario.period, self.scenario.substeps);
        let limit = self.scenario.torque_limit;
        let outputs = &self.outputs;
        let integrate =
            |range: std::ops::Range<usize>, plants: &mut [Plant], books: &mut [Books]| {
                let outputs = &outputs[range];
                let applied = |i: usize| {
                    let (tau, clipped) = saturate(outputs[i].command.tau, limit);
                    books[i].saturated += u64::from(clipped);
                    tau
                };
                advance_all(plants, applied, h, n);
            };
        split2(self.parallel, &mut self.plants, &mut self.books, integrate);
    }

    /// Per agent, the ticks whose torque the actuators saturated.
    pub fn saturated_ticks(&self) -> Vec<u64> {
        self.books.iter().map(|b| b.saturated).collect()
    }

    /// Per agent, the ticks whose θ̂k update the controller projected into its box.
    pub fn projected_ticks(&self) -> Vec<u64> {
        self.books.iter().map(|b| b.projected).collect()
    }

    /// The last tick's quantities per agent, for metrics and recording.
    pub fn agent_ticks<'s>(&'s self) -> Vec<AgentTick<'s>> {
        // The scenario's parameter count, not the telemetry's: an agent that never answered has
        // idle telemetry, and every CSV row keeps its columns.
        let p = self.scenario.n_theta_d();
        let n = self.plants.len();
        assert_eq!(self.outputs.len(), n, "an output per plant");
        // Written in the tick's shares, each agent's on the CPU that made its plant and output,
        // without first filling the whole vector on this one.
        let mut ticks = Vec::with_capacity(n);
        let fill = |r: std::ops::Range<usize>, ticks: &mut [MaybeUninit<AgentTick<'s>>]| {
            let (plants, outputs) = (&self.plants[r.clone()], &self.outputs[r]);
            for ((t, pl), o) in ticks.iter_mut().zip(plants).zip(outputs) {
                t.write(AgentTick {
                    x: pl.tip(),
                    v: pl.tip_velocity(),
                    xh: o.telemetry.xh,
                    theta_k: o.telemetry.theta_k,
                    theta_d: &o.telemetry.theta_d[..p],
                    tau: o.command.tau,
                });
            }
        };
        split(self.parallel, &mut ticks.spare_capacity_mut()[..n], fill);
        // SAFETY: the shares cover 0..n, and each wrote every item of its own (its plants and
        // outputs are as many: n of each, asserted above).
        unsafe { ticks.set_len(n) };
        ticks
    }
}

/// [`plant::advance_all`], built for AVX2 as well and run so where the CPU has it: a group of
/// [`plant::LANES`] arms' lanes then fills 256-bit registers instead of 128-bit ones (with four
/// lanes the integration was ≈ 1.7× as fast on the project's VM). The same IEEE operations in
/// the same order (Rust never fuses a multiply and an add by itself), so the same bits (tested).
pub fn advance_all(
    plants: &mut [Plant],
    tau: impl FnMut(usize) -> [f64; 2],
    dt: f64,
    substeps: u32,
) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        #[target_feature(enable = "avx2")]
        fn avx2(plants: &mut [Plant], tau: impl FnMut(usize) -> [f64; 2], dt: f64, n: u32) {
            plant::advance_all(plants, tau, dt, n);
        }
        // SAFETY: the CPU has AVX2, just asked.
        unsafe { avx2(plants, tau, dt, substeps) };
        return;
    }
    plant::advance_all(plants, tau, dt, substeps);
}

/// The names of `f`'s flags in the summary's spelling: `SINGULAR_JACOBIAN` → `singular-jacobian`.
pub fn fault_names(f: Faults) -> Vec<String> {
    f.iter_names()
        .map(|(name, _)| name.to_ascii_lowercase().replace('_', "-"))
        .collect()
}

/// The torque an actuator applies for the command `tau` under the per-joint `limit`, and whether it
/// saturated.
pub fn saturate(tau: [f64; 2], limit: Option<[f64; 2]>) -> ([f64; 2], bool) {
    match limit {
        None => (tau, false),
        Some(l) => {
            let applied = [tau[0].clamp(-l[0], l[0]), tau[1].clamp(-l[1], l[1])];
            (applied, applied != tau)
        }
    }
}

/// How a run ended.
#[derive(Debug)]
pub enum Ending {
    /// Every tick ran.
    Complete,
    /// A tick failed; everything before it is recorded.
    Failed(TickError),
    /// Stopped from outside (Ctrl-C) after the last recorded tick.
    Interrupted,
}

/// What the loop shows of a finished tick, before the plants move: for progress and for a
/// recording tap (borrowed, so looking costs nothing).
pub struct TickView<'a> {
    /// The tick.
    pub k: u64,
    /// Its time, s.
    pub t: f64,
    /// x_d.
    pub xd: [f64; 2],
    /// ẋ_d.
    pub xd_dot: [f64; 2],
    /// Whether the tick is a row of the CSV (every `record_every`-th).
    pub row: bool,
    /// Per agent, what the CSV records of it.
    pub agents: &'a [AgentTick<'a>],
    /// Per agent, the tick's faults.
    pub faults: &'a [Faults],
    /// The true plants (their joint angles, for drawing).
    pub plants: &'a [Plant],
    /// The network after the tick's deliveries ([`Network::edges_now`]).
    pub network: &'a Network,
    /// The run's errors over agents at this tick.
    pub errors: crate::metrics::Errors,
    /// What the bank says of the tick ([`ControllerBank::tick_report`]).
    pub bank: BankTick,
}

/// Drives a simulation to the end (or the first failure), recording every tick.
///
/// `on_tick` is called after each tick (progress, a tap); returning `false` stops the run.
pub fn run<W: Write>(
    sim: &mut Simulation,
    bank: &mut dyn ControllerBank,
    recorder: &mut Recorder<W>,
    metrics: &mut Metrics,
    mut on_tick: impl FnMut(&TickView<'_>) -> bool,
) -> std::io::Result<Ending> {
    let last = sim.scenario.ticks();
    let (h, traj) = (sim.scenario.period, sim.scenario.trajectory);
    let mut ending = Ending::Complete;
    for k in 0..=last {
        if let Err(e) = sim.tick(bank) {
            ending = Ending::Failed(e);
            break;
        }
        let t = shared::tick_time(k as i64, h);
        let r = traj.at(t);
        let (xd, xd_dot) = ([r.x.x, r.x.y], [r.v.x, r.v.y]);
        let ticks = sim.agent_ticks();
        metrics.tick(k, xd, &ticks);
        recorder.tick(k, t, xd, xd_dot, &ticks, sim.faults())?;
        let go_on = on_tick(&TickView {
            k,
            t,
            xd,
            xd_dot,
            row: recorder.is_row(k),
            agents: &ticks,
            faults: sim.faults(),
            plants: sim.plants(),
            network: sim.network(),
            errors: metrics.latest(),
            bank: bank.tick_report(),
        });
        drop(ticks);
        if !go_on {
            ending = Ending::Interrupted;
            break;
        }
        if k < last {
            sim.integrate();
        }
    }
    recorder.flush()?;
    metrics.finish();
    Ok(ending)
}

/// What a finished (or stopped) run leaves.
#[derive(Debug)]
pub struct Outcome {
    /// How it ended.
    pub ending: Ending,
    /// The streaming metrics.
    pub metrics: Metrics,
    /// The recorded rows.
    pub series: Series,
    /// Ticks run.
    pub ticks: u64,
    /// Simulated time reached, s.
    pub simulated_s: f64,
    /// Per-edge network statistics.
    pub edge_stats: Vec<EdgeStats>,
    /// Per-agent faults.
    pub faults: Vec<FaultLog>,
    /// Per agent, ticks whose torque the actuators saturated.
    pub saturated_ticks: Vec<u64>,
    /// Per agent, ticks whose θ̂k update was projected into its box.
    pub projected_ticks: Vec<u64>,
    /// Wall time of the tick loop, s.
    pub wall_s: f64,
}

/// Runs `scenario` with the controllers of `bank` (built for this scenario), writing the CSV
/// to `csv`. `on_tick` as for [`run`].
pub fn simulate<W: Write>(
    scenario: &Scenario,
    bank: &mut dyn ControllerBank,
    csv: W,
    on_tick: impl FnMut(&TickView<'_>) -> bool,
) -> std::io::Result<Outcome> {
    let mut sim = Simulation::new(scenario.clone());
    let mut recorder = Recorder::new(
        csv,
        scenario.record_every,
        scenario.agents.len(),
        scenario.n_theta_d(),
    )?;
    let mut metrics = Metrics::new(
        scenario.period,
        scenario.plant.theta_k(),
        scenario.true_theta_d(),
        &scenario.checkpoints,
        u64::from(scenario.record_every),
        scenario.ticks(),
    );
    // The bank decides whether a tick is shared; the recording follows it.
    let shared = bank.shares_ticks();
    (recorder, metrics) = (recorder.shared(shared), metrics.shared(shared));
    let started = Instant::now();
    let ending = run(&mut sim, bank, &mut recorder, &mut metrics, on_tick)?;
    let wall_s = started.elapsed().as_secs_f64();
    let ticks = sim.ticks_done();
    Ok(Outcome {
        ending,
        metrics,
        series: recorder.series,
        ticks,
        simulated_s: ticks.saturating_sub(1) as f64 * scenario.period,
        edge_stats: sim.network().stats(ticks),
        faults: sim.fault_log(),
        saturated_ticks: sim.saturated_ticks(),
        projected_ticks: sim.projected_ticks(),
        wall_s,
    })
}

/// Why an in-process simulation could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// An agent's controller could not be built.
    #[error(transparent)]
    Build(#[from] BuildError),
    /// The recording could not be written.
    #[error("writing the recording")]
    Io(#[from] std::io::Error),
}

/// [`simulate`] with the in-process controllers and no CSV: for tests and batch studies.
pub fn simulate_in_process(
    scenario: &Scenario,
    kind: ControllerKind,
    float: FloatType,
) -> Result<Outcome, SimError> {
    let mut bank = InProcess::new(scenario, kind, float)?;
    Ok(simulate(scenario, &mut bank, std::io::sink(), |_| true)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use plant::JointState;

    /// The host's integration (AVX2 where the CPU has it) ends every arm in the bits of its own
    /// `Plant::advance`: two groups of `plant::LANES` arms, one of half as many and one alone,
    /// some fast enough that a 50 ms period's stages leave the series' range of the stage
    /// angles, over 40 periods.
    #[test]
    fn the_host_integration_ends_every_arm_in_the_bits_it_ends_in_alone() {
        let arms: Vec<Plant> = (0..2 * plant::LANES + plant::LANES / 2 + 1)
            .map(|i| {
                let mut p = Plant::new(scenario::Scenario::paper().plant, [0.2 * i as f64, 0.4]);
                let w = if i % 3 == 0 { 10.0 } else { 0.3 };
                p.set_state(JointState {
                    q: [0.2 * i as f64, 0.4],
                    q_dot: [w, -w],
                });
                p
            })
            .collect();
        let (mut together, mut alone) = (arms.clone(), arms);
        let tau = |i: usize, k: u32| [f64::from(k % 5) - 2.0, 0.3 * i as f64];
        let bits = |p: &Plant| {
            let s = p.state();
            [s.q, s.q_dot, p.tip(), p.tip_velocity()]
                .concat()
                .into_iter()
                .map(f64::to_bits)
                .collect::<Vec<_>>()
        };
        for k in 0..40 {
            advance_all(&mut together, |i| tau(i, k), 0.05, 4);
            for (i, p) in alone.iter_mut().enumerate() {
                p.advance(tau(i, k), 0.05, 4);
            }
            for (i, (a, b)) in together.iter().zip(&alone).enumerate() {
                assert_eq!(bits(a), bits(b), "arm {i}, period {k}");
            }
        }
    }
}
