//! Builds the controller core's agents from a scenario, hiding their compile-time shapes
//! (parameter count P, neighbour capacity N) behind one object-safe trait.

use controller::agent::State;
use controller::nalgebra::{convert, try_convert, SVector, Vector2};
use controller::{
    Agent, AgentConfig, ArmModel, ConfigError, Link, Masses, Real, Standard, StandardNoGravity,
    StepError, Ticked, TwoLink,
};
use scenario::{AgentSpec, Parameterization, Scenario};
use shared::{AgentId, Measurement, NeighbourSample, StepOutput, MAX_NEIGHBOURS};

pub use controller::MIN_DET;

pub use settings::{ControllerKind, FloatType};

/// One agent's controller, whatever its parameterization and float type, speaking the f64 wire
/// messages.
pub trait AgentStep: Send {
    /// [`controller::Agent::step`].
    fn step(
        &mut self,
        m: &Measurement<f64>,
        delivered: &[NeighbourSample<f64>],
    ) -> Result<StepOutput<f64>, StepError>;
}

fn narrow<F: Real>(x: f64) -> F {
    convert(x)
}

fn widen<F: Real>(x: F) -> f64 {
    try_convert(x).unwrap_or(f64::NAN)
}

impl<F, M, const P: usize, const N: usize> AgentStep for Agent<F, M, Ticked<F>, P, N>
where
    F: Real + Send,
    M: ArmModel<F, P> + Send,
{
    #[inline]
    fn step(
        &mut self,
        m: &Measurement<f64>,
        delivered: &[NeighbourSample<f64>],
    ) -> Result<StepOutput<f64>, StepError> {
        // For f64 the conversions are exact copies; for f32 they round like a board's ADC path.
        let mut samples: heapless::Vec<NeighbourSample<F>, N> = heapless::Vec::new();
        for s in delivered {
            samples
                .push(s.map(narrow))
                .map_err(|_| StepError::NeighbourCount {
                    expected: N,
                    got: delivered.len(),
                })?;
        }
        let out = Agent::step(self, &m.map(narrow), &samples)?;
        Ok(out.map(widen))
    }
}

/// An agent whose controller could not be built from the scenario.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("agent {agent}: cannot build its controller")]
pub struct BuildError {
    /// The agent.
    pub agent: AgentId,
    /// What the core refused.
    #[source]
    pub cause: ConfigError,
}

/// Builds agent `spec`'s controller with initial observer state `xh0` (= its measured x(0)).
pub fn build(
    scenario: &Scenario,
    spec: &AgentSpec,
    xh0: [f64; 2],
    kind: ControllerKind,
    float: FloatType,
) -> Result<Box<dyn AgentStep>, BuildError> {
    match float {
        FloatType::F64 => build_in::<f64>(scenario, spec, xh0, kind),
        FloatType::F32 => build_in::<f32>(scenario, spec, xh0, kind),
    }
    .map_err(|cause| BuildError {
        agent: spec.id,
        cause,
    })
}

/// Agent `spec`'s core in float type `F`, with the parameterization `model` makes of the known
/// geometry, `P` dynamic parameters and neighbour capacity `N`: the one place a scenario becomes
/// an [`Agent`] (the host's banks, the agent processes and the benchmarks all build through it).
pub fn core<F: Real, M: ArmModel<F, P>, const P: usize, const N: usize>(
    model: impl FnOnce(TwoLink<F>) -> M,
    scenario: &Scenario,
    spec: &AgentSpec,
    xh0: [f64; 2],
    kind: ControllerKind,
) -> Result<Agent<F, M, Ticked<F>, P, N>, ConfigError> {
    let links: Vec<Link<F>> = spec
        .neighbours
        .iter()
        .map(|e| {
            let (gamma1, gamma2) = match kind {
                ControllerKind::Paper => e.gammas(),
                ControllerKind::Baseline => (1.0, 1.0),
            };
            Link {
                from: e.from,
                w: narrow(e.weight),
                gamma1: narrow(gamma1),
                gamma2: narrow(gamma2),
            }
        })
        .collect();
    let config = AgentConfig {
        id: spec.id,
        // The controller knows the geometry the dynamics use (docs/SPEC.md §2), not θk nor the
        // masses.
        model: model(scenario.known_geometry().cast()),
        trajectory: scenario.trajectory.ticked_as(scenario.period),
        gains: scenario.gains.cast(),
        form: scenario.form,
        period: narrow(scenario.period),
        min_det: narrow(MIN_DET),
        plausible: scenario.plausible.cast(),
        theta_k_box: scenario.theta_k_box.map(|b| b.cast()),
        d_dot_gain: narrow(scenario.d_dot_gain()),
    };
    let state = State {
        xh: Vector2::from(xh0.map(narrow)),
        theta_k: Vector2::from(spec.theta_k0.map(narrow)),
        theta_d: SVector::<F, P>::from_iterator(spec.theta_d0.iter().map(|&v| narrow(v))),
    };
    Agent::new(config, &links, state)
}

fn build_in<F: Real + Send>(
    scenario: &Scenario,
    spec: &AgentSpec,
    xh0: [f64; 2],
    kind: ControllerKind,
) -> Result<Box<dyn AgentStep>, ConfigError> {
    Ok(match (scenario.parameterization, scenario.n_theta_d()) {
        (Parameterization::Masses, _) => Box::new(core::<F, _, 2, MAX_NEIGHBOURS>(
            Masses::new,
            scenario,
            spec,
            xh0,
            kind,
        )?),
        (Parameterization::Standard, 5) => Box::new(core::<F, _, 5, MAX_NEIGHBOURS>(
            Standard::new,
            scenario,
            spec,
            xh0,
            kind,
        )?),
        (Parameterization::Standard, _) => Box::new(core::<F, _, 3, MAX_NEIGHBOURS>(
            StandardNoGravity::new,
            scenario,
            spec,
            xh0,
            kind,
        )?),
    })
}
