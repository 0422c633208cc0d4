//! Builds the controller core's agents from a scenario, hiding their compile-time shapes
//! (parameter count P, neighbour capacity N) behind one object-safe trait.

use crate::scenario::{AgentSpec, Parameterization, Scenario, MAX_NEIGHBOURS};
use controller::agent::State;
use controller::nalgebra::{SVector, Vector2};
use controller::{
    Agent, AgentConfig, ArmModel, Circle, ConfigError, Link, Masses, Standard, StandardNoGravity,
    StepError, TwoLink,
};
use shared::{Measurement, NeighbourSample, StepOutput};

/// Smallest |det Ĵ| an agent inverts.
pub const MIN_DET: f64 = 1e-6;

/// Which coupling gains the agents use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum ControllerKind {
    /// The paper's controller ("controller 2"): γ from d̄ per edge.
    Paper,
    /// The comparison "controller 1" of ref. [31]: γ1 = γ2 = 1 on every edge.
    Baseline,
}

/// One agent's controller, whatever its parameterization.
pub trait AgentStep: Send {
    /// [`controller::Agent::step`].
    fn step(
        &mut self,
        m: &Measurement<f64>,
        delivered: &[NeighbourSample<f64>],
    ) -> Result<StepOutput<f64>, StepError>;
}

impl<M, const P: usize, const N: usize> AgentStep for Agent<f64, M, Circle<f64>, P, N>
where
    M: ArmModel<f64, P> + Send,
{
    #[inline]
    fn step(
        &mut self,
        m: &Measurement<f64>,
        delivered: &[NeighbourSample<f64>],
    ) -> Result<StepOutput<f64>, StepError> {
        Agent::step(self, m, delivered)
    }
}

/// Builds agent `spec`'s controller with initial observer state `xh0` (= its measured x(0)).
pub fn build(
    scenario: &Scenario,
    spec: &AgentSpec,
    xh0: [f64; 2],
    kind: ControllerKind,
) -> Result<Box<dyn AgentStep>, ConfigError> {
    let p = &scenario.plant;
    // The controller knows the geometry used by the dynamics (SPEC §2), not θk nor the masses.
    let arm = TwoLink {
        l1: p.l1,
        l2: p.l2,
        lc1: p.lc1,
        lc2: p.lc2,
        g: p.g,
    };
    let links: Vec<Link<f64>> = spec
        .neighbours
        .iter()
        .map(|e| {
            let (gamma1, gamma2) = match kind {
                ControllerKind::Paper => e.gammas(),
                ControllerKind::Baseline => (1.0, 1.0),
            };
            Link {
                from: e.from,
                w: e.weight,
                gamma1,
                gamma2,
            }
        })
        .collect();
    fn boxed<M: ArmModel<f64, P> + Send + 'static, const P: usize>(
        model: M,
        scenario: &Scenario,
        links: &[Link<f64>],
        spec: &AgentSpec,
        xh0: [f64; 2],
    ) -> Result<Box<dyn AgentStep>, ConfigError> {
        let config = AgentConfig {
            id: spec.id,
            model,
            trajectory: scenario.trajectory,
            gains: scenario.gains,
            form: scenario.form,
            period: scenario.period,
            min_det: MIN_DET,
        };
        let state = State {
            xh: Vector2::from(xh0),
            theta_k: Vector2::from(spec.theta_k0),
            theta_d: SVector::<f64, P>::from_iterator(spec.theta_d0.iter().copied()),
        };
        Ok(Box::new(Agent::<_, _, _, P, MAX_NEIGHBOURS>::new(
            config, links, state,
        )?))
    }
    match (scenario.parameterization, scenario.n_theta_d()) {
        (Parameterization::Masses, _) => boxed(Masses::new(arm), scenario, &links, spec, xh0),
        (Parameterization::Standard, 5) => boxed(Standard::new(arm), scenario, &links, spec, xh0),
        (Parameterization::Standard, _) => {
            boxed(StandardNoGravity::new(arm), scenario, &links, spec, xh0)
        }
    }
}
