//! One agent's controller in closed loop against an on-board model of its arm, as the firmware
//! runs it on a Cortex-M4F and as the host runs it to check the firmware's numbers. `no_std`,
//! generic over the float type; no heap.
//!
//! The rehearsal is the paper's agent 1 (docs/SPEC.md §6): its core with the paper's gains and its
//! three incoming links (from agents 2, 4, 6 with their weights and γ's), its true arm from the
//! `plant` crate (RK4, 4 sub-steps, zero-order hold). The network stays on the host; on the
//! board the three neighbours are modelled as agents that already track x_d: each tick they
//! deliver Δx̂_j = Δx̂̇_j = 0 sent one tick earlier, which keeps the coupling terms of (14)–(15)
//! in the computation and pulls agent 1 toward x_d.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod stress;

use controller::agent::State;
use controller::nalgebra::{convert, SVector, Vector2};
use controller::{Agent, AgentConfig, Link, Masses, Real, Ticked, Trajectory, TwoLink};
use plant::{Float, Plant};
use shared::{AgentId, Measurement, NeighbourSample, StepOutput};

/// The firmware's copy of agent 1's data from `scenarios/paper.toml` (a board reads no TOML).
/// The workspace test `onboard_data_is_the_paper_scenario` checks every value against the file.
pub mod paper {
    use controller::{Circle, Gains};
    use plant::ArmParams;

    /// The true arm.
    pub const ARM: ArmParams = ArmParams {
        l1: 1.0,
        l2: 1.0,
        l0: 0.1,
        lc1: 0.5,
        lc2: 0.5,
        m1: 0.5,
        m2: 0.5,
        g: 9.81,
    };
    /// The gains.
    pub const GAINS: Gains<f64> = Gains {
        k1: 1.35,
        k2: 0.75,
        k3: 55.0,
        gamma_d: 0.1,
        gamma_k: 1.0,
        alpha: 17.0,
        beta: 8.0,
    };
    /// The desired trajectory.
    pub const CIRCLE: Circle<f64> = Circle {
        centre: [0.5, 0.5],
        radius: 0.1,
        phase: 0.54,
        omega: 3.0,
    };
    /// Agent 1's initial joints.
    pub const Q0: [f64; 2] = [-0.5750614002475418, 2.3233980768703724];
    /// θ̂k(0) of agent 1.
    pub const THETA_K0: [f64; 2] = [2.0236432494005134, 2.9009273926518704];
    /// θ̂d(0) of agent 1 (`masses`).
    pub const THETA_D0: [f64; 2] = [0.39675854484918294, 0.8095858330855639];
    /// Agent 1's links: (sender, w, d̄) for edges (1,2) x, (1,4) z, (1,6) m; the γ's follow
    /// from d̄ by eq. 14.
    pub const LINKS: [(u16, f64, f64); 3] = [(2, 0.5, 0.5), (4, 0.2, 0.7), (6, 0.3, 0.4)];
    /// Controller period h, s.
    pub const PERIOD: f64 = 1e-3;
    /// RK4 sub-steps per tick.
    pub const SUBSTEPS: u32 = 4;
    /// The form of (15).
    pub const FORM: controller::Form = controller::Form::Literal;
    /// The input bounds (the scenario's defaults: ten reaches of the arm, 1,000 rad/s or m/s).
    pub const PLAUSIBLE: controller::Plausible<f64> = controller::Plausible {
        position: 21.0,
        rate: 1000.0,
    };
}

use paper::{LINKS, PERIOD, Q0, THETA_D0, THETA_K0};

use controller::MIN_DET;

/// The float types the rehearsal runs on: those of both the core and the plant.
pub trait Num: Real + Float {}
impl<F: Real + Float> Num for F {}

/// The core of agent 1.
pub type Core<F> = Agent<F, Masses<F>, Ticked<F>, 2, 3>;

/// Agent 1 and its arm.
pub struct Rehearsal<F: Num> {
    core: Core<F>,
    plant: Plant<F>,
    tick: u64,
}

/// What a run shows: enough to judge it on the board and to compare it bit for bit on the host.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report<F> {
    /// Ticks run.
    pub ticks: u64,
    /// ‖x − x_d‖ at the first and the last tick, m.
    pub tracking_error: [F; 2],
    /// Largest |τ| over the run, N m.
    pub peak_tau: F,
    /// Final x̂, θ̂k, θ̂d.
    pub xh: [F; 2],
    /// Final θ̂k.
    pub theta_k: [F; 2],
    /// Final θ̂d.
    pub theta_d: [F; 2],
    /// Final tool tip.
    pub x: [F; 2],
    /// A fold of every torque's bits over the run: equal only if every tick was equal.
    pub torque_digest: u64,
    /// Every value stayed finite.
    pub finite: bool,
}

fn c<F: Num>(x: f64) -> F {
    convert(x)
}

fn c2<F: Num>(v: [f64; 2]) -> [F; 2] {
    [c(v[0]), c(v[1])]
}

/// The controller's model of the paper's arm (its kinematic and dynamic structure; the
/// parameters it adapts start from θ̂(0)).
fn model_arm<F: Num>() -> TwoLink<F> {
    let p = paper::ARM;
    TwoLink {
        l1: p.l1,
        l2: p.l2,
        lc1: p.lc1,
        lc2: p.lc2,
        g: p.g,
    }
    .cast()
}

/// The bits of a value, for the digest (f32 and f64 alike).
pub fn bits<F: Num>(x: F) -> u64 {
    let v: f64 = controller::nalgebra::try_convert(x).unwrap_or(f64::NAN);
    v.to_bits()
}

impl<F: Num> Rehearsal<F> {
    /// Agent 1 of the paper at t = 0, its arm at rest at q(0), x̂(0) = x(0).
    pub fn paper_agent1() -> Self {
        Self::paper_agent1_in(paper::FORM)
    }

    /// Agent 1 of the paper with (15) in form `form`.
    pub fn paper_agent1_in(form: controller::Form) -> Self {
        let plant = Plant::new(paper::ARM, c2(Q0));
        let arm = model_arm();
        let config = AgentConfig {
            id: AgentId::from_index(0),
            model: Masses::new(arm),
            trajectory: paper::CIRCLE.ticked_as(PERIOD),
            gains: paper::GAINS.cast(),
            form,
            period: c(PERIOD),
            min_det: c(MIN_DET),
            // The bounds a deployed controller checks its inputs against.
            plausible: paper::PLAUSIBLE.cast(),
            theta_k_box: None,
            d_dot_gain: c(controller::agent::DELAY_RATE_RAW),
        };
        let links = LINKS.map(|(from, w, dbar)| {
            let (gamma1, gamma2) = controller::law::coupling_gains(dbar);
            Link {
                from: AgentId::new(from).expect("non-zero id"),
                w: c(w),
                gamma1: c(gamma1),
                gamma2: c(gamma2),
            }
        });
        let x0 = plant.tip();
        let state = State {
            xh: Vector2::new(x0[0], x0[1]),
            theta_k: Vector2::new(c(THETA_K0[0]), c(THETA_K0[1])),
            theta_d: SVector::from([c(THETA_D0[0]), c(THETA_D0[1])]),
        };
        let core = Agent::new(config, &links, state).expect("agent 1 of the paper is valid");
        Self {
            core,
            plant,
            tick: 0,
        }
    }

    /// This tick's measurement and the converged neighbours' samples (sent one tick ago).
    pub fn inputs(&self) -> (Measurement<F>, [NeighbourSample<F>; 3]) {
        let k = self.tick;
        let s = self.plant.state();
        let t = Self::time(k as i64);
        let m = Measurement {
            tick: k,
            t,
            q: s.q,
            q_dot: s.q_dot,
            x: self.plant.tip(),
            agent: AgentId::from_index(0),
            reserved: Default::default(),
        };
        let sent = k as i64 - 1;
        let samples = LINKS.map(|(from, ..)| NeighbourSample {
            sent_tick: sent,
            sent_t: Self::time(sent),
            dxh: [F::zero(); 2],
            dxh_dot: [F::zero(); 2],
            from: AgentId::new(from).expect("non-zero id"),
            reserved: Default::default(),
        });
        (m, samples)
    }

    /// t = k·h computed as the host computes the t it sends (in f64, rounded): the core only
    /// carries t along, it evaluates x_d by tick.
    fn time(k: i64) -> F {
        c(k as f64 * PERIOD)
    }

    /// The core, for a caller that times its step.
    pub fn core_mut(&mut self) -> &mut Core<F> {
        &mut self.core
    }

    /// Applies a step's torque over one period (RK4, 4 sub-steps) and moves to the next tick.
    pub fn apply(&mut self, out: &StepOutput<F>) {
        self.plant
            .advance(out.command.tau, c(PERIOD), paper::SUBSTEPS);
        self.tick += 1;
    }

    /// ‖x − x_d‖ now.
    pub fn tracking_error(&self) -> F {
        let r = self.core.config().trajectory.at_tick(self.tick);
        let x = self.plant.tip();
        let (dx, dy) = (x[0] - r.x.x, x[1] - r.x.y);
        (dx * dx + dy * dy).sqrt()
    }

    /// Runs `ticks` ticks; `step` runs the core's step on the tick's inputs (the firmware
    /// times it; the host calls it plainly).
    pub fn run(
        &mut self,
        ticks: u64,
        mut step: impl FnMut(
            &mut Core<F>,
            &Measurement<F>,
            &[NeighbourSample<F>],
        ) -> Result<StepOutput<F>, controller::StepError>,
    ) -> Report<F> {
        let first = self.tracking_error();
        let (mut peak, mut digest, mut finite) = (F::zero(), 0u64, true);
        for _ in 0..ticks {
            let (m, s) = self.inputs();
            match step(&mut self.core, &m, &s) {
                Ok(o) => {
                    for tau in o.command.tau {
                        peak = if tau.abs() > peak { tau.abs() } else { peak };
                        digest = digest.rotate_left(7) ^ bits(tau);
                        finite &= tau.is_finite();
                    }
                    self.apply(&o);
                }
                Err(_) => {
                    finite = false;
                    break;
                }
            }
        }
        let st = self.core.state();
        Report {
            ticks: self.tick,
            tracking_error: [first, self.tracking_error()],
            peak_tau: peak,
            xh: [st.xh.x, st.xh.y],
            theta_k: [st.theta_k.x, st.theta_k.y],
            theta_d: [st.theta_d[0], st.theta_d[1]],
            x: self.plant.tip(),
            torque_digest: digest,
            finite,
        }
    }
}

impl<F: Num> Report<F> {
    /// Whether the run passed on the board: finite throughout, and the tracking error at least
    /// halved.
    pub fn passed(&self) -> bool {
        let two: F = c(2.0);
        self.finite && self.tracking_error[1] * two < self.tracking_error[0]
    }

    /// The values the host compares with the firmware's, as text: hexadecimal bits, exact.
    pub fn write_bits(&self, out: &mut impl core::fmt::Write) -> core::fmt::Result {
        let v = [
            self.tracking_error[1],
            self.xh[0],
            self.xh[1],
            self.theta_k[0],
            self.theta_k[1],
            self.theta_d[0],
            self.theta_d[1],
            self.x[0],
            self.x[1],
        ];
        write!(
            out,
            "bits ticks={} digest={:016x}",
            self.ticks, self.torque_digest
        )?;
        for x in v {
            write!(out, " {:016x}", bits(x))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rehearsal_converges_in_f64_and_f32() {
        let r64 = Rehearsal::<f64>::paper_agent1().run(3000, |c, m, s| c.step(m, s));
        assert!(r64.passed(), "{r64:?}");
        let r32 = Rehearsal::<f32>::paper_agent1().run(3000, |c, m, s| c.step(m, s));
        assert!(r32.passed(), "{r32:?}");
        assert!((r32.tracking_error[1] as f64 - r64.tracking_error[1]).abs() < 1e-3);
    }
}
