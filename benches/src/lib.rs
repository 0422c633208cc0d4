//! Shared set-up for the criterion benchmarks and the latency harness (`latency/`): recorded
//! inputs, synthetic agents, and the fenced timer.

pub mod replay;
pub mod timing;

use controller::nalgebra::convert;
use controller::{Link, Real};
use replay::Core;
use shared::{AgentId, Measurement, NeighbourSample};

/// Paper agent 1's core with `neighbours` synthetic links (from agents 2, 3, …), for the
/// neighbour-count variants.
pub fn agent<F: Real>(neighbours: u16) -> Core<F> {
    let base = replay::core::<F>(AgentId::from_index(0));
    let links: Vec<Link<F>> = (2..2 + neighbours)
        .map(|n| Link {
            from: AgentId::new(n).unwrap(),
            w: convert(0.3),
            gamma1: convert(0.75),
            gamma2: convert(0.5),
        })
        .collect();
    Core::new(*base.config(), &links, *base.state()).expect("valid bench agent")
}

/// Synthetic inputs of tick `k` for [`agent`]: a slowly moving arm and neighbour samples
/// advancing one tick per tick.
pub fn inputs<F: Real>(k: u64, neighbours: u16, out: &mut [NeighbourSample<F>]) -> Measurement<F> {
    let c = |x: f64| -> F { convert(x) };
    let t = k as f64 * 1e-3;
    let (s, co) = (t * 3.0).sin_cos();
    for (j, o) in out.iter_mut().enumerate().take(usize::from(neighbours)) {
        *o = NeighbourSample {
            sent_tick: k as i64 - 100,
            sent_t: c(t - 0.1),
            dxh: [c(0.01 * s), c(0.02 * co)],
            dxh_dot: [c(0.1 * co), c(-0.1 * s)],
            from: AgentId::new(j as u16 + 2).unwrap(),
            reserved: Default::default(),
        };
    }
    Measurement {
        tick: k,
        t: c(t),
        q: [c(-0.5 + 0.1 * s), c(2.3 + 0.1 * co)],
        q_dot: [c(0.3 * co), c(-0.3 * s)],
        x: [c(0.6 + 0.05 * s), c(0.5 + 0.05 * co)],
        agent: AgentId::new(1).unwrap(),
        reserved: Default::default(),
    }
}
