//! Shared set-up for the benchmarks: a controller agent with realistic, changing inputs.

use controller::agent::State;
use controller::nalgebra::{SVector, Vector2};
use controller::{Agent, AgentConfig, Circle, Form, Gains, Link, Masses, Real, TwoLink};
use shared::{AgentId, Measurement, NeighbourSample};

/// The benchmarked agent type: `masses`, up to 8 neighbours.
pub type BenchAgent<F> = Agent<F, Masses<F>, Circle<F>, 2, 8>;

fn c<F: Real>(x: f64) -> F {
    controller::nalgebra::convert(x)
}

/// An agent with `neighbours` links and the paper's gains.
pub fn agent<F: Real>(neighbours: u16) -> BenchAgent<F> {
    let id = |n| AgentId::new(n).unwrap();
    let config = AgentConfig {
        id: id(1),
        model: Masses::new(TwoLink::paper()),
        trajectory: Circle::paper(),
        gains: Gains::paper(),
        form: Form::Literal,
        period: c(1e-3),
        min_det: c(1e-6),
    };
    let links: Vec<Link<F>> = (2..2 + neighbours)
        .map(|n| Link {
            from: id(n),
            w: c(0.3),
            gamma1: c(0.75),
            gamma2: c(0.5),
        })
        .collect();
    let state = State {
        xh: Vector2::new(c(0.6), c(0.5)),
        theta_k: Vector2::new(c(2.0), c(2.9)),
        theta_d: SVector::from([c(0.4), c(0.8)]),
    };
    Agent::new(config, &links, state).expect("valid bench agent")
}

/// Inputs of tick `k`: a slowly moving arm and neighbour samples advancing one tick per tick.
pub fn inputs<F: Real>(k: u64, neighbours: u16, out: &mut [NeighbourSample<F>]) -> Measurement<F> {
    let t = k as f64 * 1e-3;
    let (s, co) = (t * 3.0).sin_cos();
    for (j, o) in out.iter_mut().enumerate().take(usize::from(neighbours)) {
        *o = NeighbourSample {
            sent_tick: k as i64 - 100,
            sent_t: c(t - 0.1),
            dxh: [c(0.01 * s), c(0.02 * co)],
            dxh_dot: [c(0.1 * co), c(-0.1 * s)],
            from: AgentId::new(j as u16 + 2).unwrap(),
        };
    }
    Measurement {
        tick: k,
        t: c(t),
        q: [c(-0.5 + 0.1 * s), c(2.3 + 0.1 * co)],
        q_dot: [c(0.3 * co), c(-0.3 * s)],
        x: [c(0.6 + 0.05 * s), c(0.5 + 0.05 * co)],
        agent: AgentId::new(1).unwrap(),
    }
}
