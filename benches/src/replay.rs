//! Realistic, changing inputs for the controller step: one agent's measurements and delivered
//! neighbour samples recorded from the paper scenario's closed loop, and that agent's core.

use controller::agent::State;
use controller::nalgebra::{convert, SVector, Vector2};
use controller::{Agent, AgentConfig, Circle, Gains, Link, Masses, Real, TwoLink};
use shared::{Measurement, NeighbourSample};
use sim_host::agents::{ControllerKind, FloatType};
use sim_host::scenario::Scenario;
use sim_host::sim::{initial_tips, InProcess, Simulation};

/// The core as benchmarked: `masses`, up to 8 neighbours.
pub type Core<F> = Agent<F, Masses<F>, Circle<F>, 2, 8>;

/// One tick's inputs of one agent.
#[derive(Clone, Debug)]
pub struct Tick<F> {
    /// Its measurement.
    pub measurement: Measurement<F>,
    /// Its delivered samples.
    pub samples: Vec<NeighbourSample<F>>,
}

fn cast<F: Real>(x: f64) -> F {
    convert(x)
}

fn cast2<F: Real>(v: [f64; 2]) -> [F; 2] {
    [cast(v[0]), cast(v[1])]
}

/// Agent `i` (0-based) of the paper scenario's inputs over `ticks` ticks of its closed loop.
pub fn record<F: Real>(i: usize, ticks: u64) -> Vec<Tick<F>> {
    let mut s = Scenario::paper();
    s.duration = ticks as f64 * s.period;
    let mut sim = Simulation::new(s.clone());
    let mut bank =
        InProcess::new(&s, ControllerKind::Paper, FloatType::F64).expect("paper agents build");
    (0..ticks)
        .map(|_| {
            sim.tick(&mut bank).expect("the paper run does not fail");
            let (m, d) = sim.inputs(i);
            let tick = Tick {
                measurement: Measurement {
                    tick: m.tick,
                    t: cast(m.t),
                    q: cast2(m.q),
                    q_dot: cast2(m.q_dot),
                    x: cast2(m.x),
                    agent: m.agent,
                },
                samples: d
                    .iter()
                    .map(|n| NeighbourSample {
                        sent_tick: n.sent_tick,
                        sent_t: cast(n.sent_t),
                        dxh: cast2(n.dxh),
                        dxh_dot: cast2(n.dxh_dot),
                        from: n.from,
                    })
                    .collect(),
            };
            sim.integrate();
            tick
        })
        .collect()
}

/// Agent `i` of the paper scenario as a bare core in float type `F`, at its initial state.
pub fn core<F: Real>(i: usize) -> Core<F> {
    let s = Scenario::paper();
    let spec = &s.agents[i];
    let p = &s.plant;
    let arm = TwoLink {
        l1: cast(p.l1),
        l2: cast(p.l2),
        lc1: cast(p.lc1),
        lc2: cast(p.lc2),
        g: cast(p.g),
    };
    let g = &s.gains;
    let gains = Gains {
        k1: cast(g.k1),
        k2: cast(g.k2),
        k3: cast(g.k3),
        gamma_d: cast(g.gamma_d),
        gamma_k: cast(g.gamma_k),
        alpha: cast(g.alpha),
        beta: cast(g.beta),
    };
    let tr = &s.trajectory;
    let trajectory = Circle {
        centre: cast2(tr.centre),
        radius: cast(tr.radius),
        phase: cast(tr.phase),
        omega: cast(tr.omega),
    };
    let config = AgentConfig {
        id: spec.id,
        model: Masses::new(arm),
        trajectory,
        gains,
        form: s.form,
        period: cast(s.period),
        min_det: cast(sim_host::agents::MIN_DET),
    };
    let links: Vec<Link<F>> = spec
        .neighbours
        .iter()
        .map(|e| {
            let (g1, g2) = e.gammas();
            Link {
                from: e.from,
                w: cast(e.weight),
                gamma1: cast(g1),
                gamma2: cast(g2),
            }
        })
        .collect();
    let x0 = initial_tips(&s)[i];
    let state = State {
        xh: Vector2::new(cast(x0[0]), cast(x0[1])),
        theta_k: Vector2::new(cast(spec.theta_k0[0]), cast(spec.theta_k0[1])),
        theta_d: SVector::from([cast(spec.theta_d0[0]), cast(spec.theta_d0[1])]),
    };
    Agent::new(config, &links, state).expect("paper agent is valid")
}
