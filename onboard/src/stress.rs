//! The step's worst case over its inputs, for the firmware to measure: agent 1's core with any
//! number of links from 0 to [`MAX_NEIGHBOURS`], every branch a successful step can take
//! taken, on inputs with no zeros (software float is faster on zeros).
//!
//! The branches of a step that succeeds (a refused input returns before the law, so costs
//! less): no finite input bounds, so every value's finiteness is checked besides; the kinematic
//! box, θ̂k projected into it; in the chain-rule form the ḋ filter on (gain ½) with senders that
//! advance by one tick, or by zero and two in turn; joint angles past `trig`'s near range, so
//! each sin and cos of the model takes the far reduction.

use crate::{c, c2, paper, Num};
use controller::agent::State;
use controller::nalgebra::{SVector, Vector2};
use controller::{
    Agent, AgentConfig, ConfigError, Form, KinematicBox, Link, Masses, Plausible, Ticked, MIN_DET,
};
use shared::{AgentId, Measurement, NeighbourSample, MAX_NEIGHBOURS};

/// The core at full capacity: the `pil` firmware's.
pub type WideCore<F> = Agent<F, Masses<F>, Ticked<F>, 2, MAX_NEIGHBOURS>;

/// Turns added to agent 1's joint angles: 2π·1,200 ≈ 7,540 rad, past `trig`'s near range.
const TURNS: f64 = 1200.0;

/// A guard of the step that refuses its input (a refusal leaves the agent unchanged).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Guard {
    /// The measurement is another agent's: the first check.
    WrongAgent,
    /// A joint angle is NaN.
    NonFiniteMeasurement,
    /// One sample too few.
    NeighbourCount,
    /// The last link's sample is from another sender.
    UnexpectedNeighbour,
    /// The last link's sample is NaN: every other link's terms are added first.
    NonFiniteSample,
    /// Ĵ is singular (the elbow straight): found after the couplings and x̂̇ᵣ.
    SingularJacobian,
    /// A rate so large (and finite) that τ overflows: found after the whole law.
    Diverged,
}

impl Guard {
    /// Every guard, in the order the step meets them.
    pub const ALL: [Self; 7] = [
        Self::WrongAgent,
        Self::NonFiniteMeasurement,
        Self::NeighbourCount,
        Self::UnexpectedNeighbour,
        Self::NonFiniteSample,
        Self::SingularJacobian,
        Self::Diverged,
    ];

    /// Its name, as the firmware prints it.
    pub fn name(self) -> &'static str {
        match self {
            Self::WrongAgent => "wrong-agent",
            Self::NonFiniteMeasurement => "non-finite-measurement",
            Self::NeighbourCount => "neighbour-count",
            Self::UnexpectedNeighbour => "unexpected-neighbour",
            Self::NonFiniteSample => "non-finite-sample",
            Self::SingularJacobian => "singular-jacobian",
            Self::Diverged => "diverged",
        }
    }
}

/// Agent 1 with `n` links and every branch on, and the tick it is at.
pub struct Stress<F: Num> {
    core: WideCore<F>,
    n: usize,
    tick: u64,
}

impl<F: Num> Stress<F> {
    /// Agent 1 of the paper with `n` incoming links (from agents 2, 3, …; the paper's weights
    /// and delay bounds in turn) and (15) in `form`, every branch on.
    pub fn new(n: usize, form: Form) -> Result<Self, ConfigError> {
        let arm = crate::model_arm();
        let theta_k = c2::<F>(paper::THETA_K0);
        // A box a hair around θ̂k(0): the adaptation leaves it at once and is projected back.
        let (lo, hi) = (c::<F>(1.0 - 1e-4), c::<F>(1.0 + 1e-4));
        let config = AgentConfig {
            id: AgentId::from_index(0),
            model: Masses::new(arm),
            trajectory: paper::CIRCLE.ticked_as(paper::PERIOD),
            gains: paper::GAINS.cast(),
            form,
            period: c(paper::PERIOD),
            min_det: c(MIN_DET),
            plausible: Plausible {
                position: c(f64::INFINITY),
                rate: c(f64::INFINITY),
            },
            theta_k_box: Some(KinematicBox {
                lo: [theta_k[0] * lo, theta_k[1] * lo],
                hi: [theta_k[0] * hi, theta_k[1] * hi],
            }),
            d_dot_gain: c(0.5),
        };
        let mut links = heapless::Vec::<Link<F>, MAX_NEIGHBOURS>::new();
        for j in 0..n.min(MAX_NEIGHBOURS) {
            let (_, w, dbar) = paper::LINKS[j % paper::LINKS.len()];
            let (gamma1, gamma2) = controller::law::coupling_gains(dbar);
            let _ = links.push(Link {
                from: AgentId::from_index(j + 1),
                w: c(w),
                gamma1: c(gamma1),
                gamma2: c(gamma2),
            });
        }
        if n > MAX_NEIGHBOURS {
            return Err(ConfigError::TooManyNeighbours {
                capacity: MAX_NEIGHBOURS,
                got: n,
            });
        }
        let state = State {
            xh: Vector2::new(c(0.62), c(0.41)),
            theta_k: Vector2::new(theta_k[0], theta_k[1]),
            theta_d: SVector::from(c2::<F>(paper::THETA_D0)),
        };
        let core = Agent::new(config, &links, state)?;
        Ok(Self { core, n, tick: 1 })
    }

    /// This tick's measurement and the `n` samples (the rest of the array unused): nothing zero,
    /// the joints many turns around; an even sender `j` advances by one tick, an odd one holds
    /// its sample a tick and then advances by two (so the filtered ḋ moves).
    pub fn inputs(&self) -> (Measurement<F>, [NeighbourSample<F>; MAX_NEIGHBOURS]) {
        let k = self.tick;
        let turns = TURNS * core::f64::consts::TAU;
        let m = Measurement {
            tick: k,
            t: c(k as f64 * paper::PERIOD),
            q: c2([paper::Q0[0] + turns, paper::Q0[1] - turns]),
            q_dot: c2([0.31, -0.22]),
            x: c2([0.61, 0.43]),
            agent: AgentId::from_index(0),
            reserved: Default::default(),
        };
        let samples = core::array::from_fn(|j| {
            let held = j % 2 == 1 && k % 2 == 0;
            let sent = k as i64 - 1 - i64::from(held);
            let v = 0.01 * (j as f64 + 1.0);
            NeighbourSample {
                sent_tick: sent,
                sent_t: c(sent as f64 * paper::PERIOD),
                dxh: c2([v, -v]),
                dxh_dot: c2([-0.5 * v, 0.7 * v]),
                from: AgentId::from_index(j + 1),
                reserved: Default::default(),
            }
        });
        (m, samples)
    }

    /// This tick's inputs changed so that `guard` refuses them, and how many samples to deliver.
    /// A guard of a link's sample fires at the last link (none with no links).
    pub fn refused(
        &self,
        guard: Guard,
    ) -> (Measurement<F>, [NeighbourSample<F>; MAX_NEIGHBOURS], usize) {
        let (mut m, mut s) = self.inputs();
        let mut n = self.n;
        let last = n.checked_sub(1);
        let nan: F = c(f64::NAN);
        match guard {
            Guard::WrongAgent => m.agent = AgentId::from_index(1),
            Guard::NonFiniteMeasurement => m.q[1] = nan,
            Guard::NeighbourCount => n = n.saturating_sub(1),
            Guard::UnexpectedNeighbour => {
                if let Some(l) = last {
                    s[l].from = AgentId::from_index(MAX_NEIGHBOURS + 1);
                }
            }
            Guard::NonFiniteSample => {
                if let Some(l) = last {
                    s[l].dxh[0] = nan;
                }
            }
            Guard::SingularJacobian => m.q[1] = F::zero(),
            Guard::Diverged => {
                // Finite, and its square overflows: 1e200 in f64, 1e30 in f32.
                let big: F = c(1e200);
                let big = if big.is_finite() { big } else { c(1e30) };
                m.q_dot = [big, -big];
            }
        }
        (m, s, n)
    }

    /// The number of links.
    pub fn links(&self) -> usize {
        self.n
    }

    /// The core, for a caller that times its step.
    pub fn core_mut(&mut self) -> &mut WideCore<F> {
        &mut self.core
    }

    /// Moves to the next tick.
    pub fn advance(&mut self) {
        self.tick += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steps every stressed agent `ticks` ticks: each step succeeds and takes the branches the
    /// module names.
    fn check<F: Num + core::fmt::Debug>(ticks: usize) {
        for form in [Form::Literal, Form::ChainRule] {
            for n in 0..=MAX_NEIGHBOURS {
                let mut s = Stress::<F>::new(n, form).unwrap();
                let mut projected = false;
                for _ in 0..ticks {
                    let (m, samples) = s.inputs();
                    let n = s.links();
                    let out = s
                        .core_mut()
                        .step(&m, &samples[..n])
                        .unwrap_or_else(|e| panic!("{form:?}, {n} links: {e}"));
                    projected |= out.telemetry.projected == 1;
                    assert!(out
                        .command
                        .tau
                        .iter()
                        .all(|t| t.is_finite() && *t != F::zero()));
                    s.advance();
                }
                assert!(projected, "{form:?}, {n} links: θ̂k never projected");
            }
        }
        let (m, _) = Stress::<F>::new(0, Form::Literal).unwrap().inputs();
        let far: F = c(f64::from(trig::REDUCED_UP_TO));
        assert!(
            m.q.iter().all(|q| q.abs() > far),
            "the joints stay in trig's near range"
        );
    }

    #[test]
    fn every_stressed_step_succeeds_and_takes_its_branches() {
        check::<f32>(20);
        check::<f64>(20);
    }

    #[test]
    fn each_guard_refuses_its_input_at_full_capacity() {
        for form in [Form::Literal, Form::ChainRule] {
            check_guards::<f32>(form);
            check_guards::<f64>(form);
        }
    }

    fn check_guards<F: Num + core::fmt::Debug>(form: Form) {
        use controller::StepError as E;
        let mut s = Stress::<F>::new(MAX_NEIGHBOURS, form).unwrap();
        // A step first, so that the links have send ticks (the ḋ branch) as in the sweep.
        let (m, samples) = s.inputs();
        s.core_mut().step(&m, &samples).unwrap();
        s.advance();
        for guard in Guard::ALL {
            let (m, samples, n) = s.refused(guard);
            let e = s.core_mut().step(&m, &samples[..n]).unwrap_err();
            let matched = match guard {
                Guard::WrongAgent => matches!(e, E::WrongAgent { .. }),
                Guard::NonFiniteMeasurement => matches!(e, E::NonFinite(_)),
                Guard::NeighbourCount => matches!(e, E::NeighbourCount { .. }),
                Guard::UnexpectedNeighbour => {
                    matches!(e, E::UnexpectedNeighbour { slot, .. } if slot == MAX_NEIGHBOURS - 1)
                }
                Guard::NonFiniteSample => matches!(e, E::NonFinite(_)),
                Guard::SingularJacobian => matches!(e, E::SingularJacobian(_)),
                Guard::Diverged => matches!(e, E::Diverged),
            };
            assert!(matched, "{form:?}, {}: {e:?}", guard.name());
        }
        // Refused inputs leave the agent as it was: the tick's own inputs still step.
        let (m, samples) = s.inputs();
        s.core_mut().step(&m, &samples).unwrap();
    }

    #[test]
    fn odd_senders_advance_by_two_every_other_tick_so_the_delay_rate_moves() {
        let mut s = Stress::<f64>::new(2, Form::ChainRule).unwrap();
        let mut sent = [[0i64; 2]; 6];
        for row in &mut sent {
            let (m, samples) = s.inputs();
            *row = [samples[0].sent_tick, samples[1].sent_tick];
            assert!(row.iter().all(|&t| t < m.tick as i64));
            s.advance();
        }
        let advances = |j: usize| -> heapless::Vec<i64, 5> {
            sent.windows(2).map(|w| w[1][j] - w[0][j]).collect()
        };
        assert!(advances(0).iter().all(|&a| a == 1));
        assert_eq!(advances(1), [0, 2, 0, 2, 0]);
        assert!(Stress::<f64>::new(MAX_NEIGHBOURS + 1, Form::Literal).is_err());
    }
}
