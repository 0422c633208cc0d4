//! Realistic, changing inputs for the controller step: one agent's measurements and delivered
//! neighbour samples recorded from the paper scenario's closed loop, and that agent's core.

use controller::nalgebra::convert;
use controller::{Agent, Masses, Real, Ticked};
use scenario::Scenario;
use shared::{AgentId, Measurement, NeighbourSample};
use sim::bank::initial_tips;
use sim::{ControllerKind, FloatType, InProcess, Simulation};

/// The core as benchmarked: `masses`, up to 8 neighbours.
pub type Core<F> = Agent<F, Masses<F>, Ticked<F>, 2, 8>;

/// One tick's inputs of one agent.
#[derive(Clone, Debug)]
pub struct Tick<F: Real> {
    /// Its measurement.
    pub measurement: Measurement<F>,
    /// Its delivered samples.
    pub samples: Vec<NeighbourSample<F>>,
}

fn cast<F: Real>(x: f64) -> F {
    convert(x)
}

/// Agent `agent`'s inputs in the paper scenario's closed loop, over `ticks` ticks.
pub fn record<F: Real>(agent: AgentId, ticks: u64) -> Vec<Tick<F>> {
    let mut s = Scenario::paper();
    s.duration = ticks as f64 * s.period;
    let mut sim = Simulation::new(s.clone());
    let mut bank =
        InProcess::new(&s, ControllerKind::Paper, FloatType::F64).expect("paper agents build");
    (0..ticks)
        .map(|_| {
            sim.tick(&mut bank).expect("the paper run does not fail");
            let (m, d) = sim.inputs(agent);
            let tick = Tick {
                measurement: m.map(cast),
                samples: d.iter().map(|n| n.map(cast)).collect(),
            };
            sim.integrate();
            tick
        })
        .collect()
}

/// Agent `agent` of the paper scenario as a bare core in float type `F`, at its initial state.
pub fn core<F: Real>(agent: AgentId) -> Core<F> {
    let s = Scenario::paper();
    let i = agent.index();
    let x0 = initial_tips(&s)[i];
    sim::agents::core(Masses::new, &s, &s.agents[i], x0, ControllerKind::Paper)
        .expect("paper agent is valid")
}
