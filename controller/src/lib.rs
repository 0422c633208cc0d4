//! The per-agent controller of *Task-Space Cooperative Tracking Control for Networked
//! Uncalibrated Multiple Euler–Lagrange Systems*, as settled by docs/SPEC.md (§3–4).
//!
//! `#![no_std]`, no `alloc`: every type has a fixed size, chosen at compile time (the neighbour
//! capacity `N`, the number of dynamic parameters `P`) and checked once, at construction.
//! The core is generic over the float type `F` (`f64` on the host, `f32` on a Cortex-M4F).
//!
//! Layers, each one way in and one way out:
//! - [`model`]: the arm's linear parameterizations, Ĵ and Y_k (eq. 6, 10) and Y_d (eq. 9).
//! - [`law`]: the control law as pure functions named after the paper's equations, and
//!   [`law::evaluate`], one tick's derivatives from one tick's inputs.
//! - [`agent`]: [`Agent::step`], the one entry point per tick: measurement and delivered
//!   neighbour samples in, torque, own sample and telemetry out; forward-Euler state update.
//!
//! Equation map: observer (11) [`law::observer`], kinematic adaptation (23)
//! [`law::adapt_kinematics`], reference velocity (14) [`law::reference_velocity`], reference
//! acceleration (15) [`law::reference_acceleration`], sliding vector (16)
//! [`law::sliding_vector`], torque (20) [`law::torque`], dynamic adaptation (22)
//! [`law::adapt_dynamics`].
//!
//! # The controller in a loop of your own
//!
//! One agent of the paper's fleet (its arm, gains and circle; one neighbour, agent 2), built
//! once and stepped at a fixed rate: each tick a measurement and the neighbour samples the
//! network delivered go in, a torque for the motors and a sample for the neighbours come out.
//! Nothing allocates; `f32` works the same way.
//!
//! ```
//! use controller::agent::{State, DELAY_RATE_RAW};
//! use controller::nalgebra::{SVector, Vector2};
//! use controller::shared::{AgentId, Measurement, NeighbourSample};
//! use controller::{law, Agent, AgentConfig, Circle, Form, Gains, Link, Masses, Plausible};
//! use controller::{Ticked, TwoLink, MIN_DET};
//!
//! let h = 0.001; // the controller period, s
//! let (me, neighbour) = (AgentId::new(1).unwrap(), AgentId::new(2).unwrap());
//! let arm = TwoLink { l1: 1.0, l2: 1.0, lc1: 0.5, lc2: 0.5, g: 9.81 };
//! let circle = Circle { centre: [0.5, 0.5], radius: 0.1, phase: 0.54, omega: 3.0 };
//! let gains = Gains { k1: 1.35, k2: 0.75, k3: 55.0, gamma_d: 0.1, gamma_k: 1.0, alpha: 17.0, beta: 8.0 };
//! let config = AgentConfig {
//!     id: me,
//!     model: Masses::new(arm),
//!     trajectory: circle.ticked_as(h),
//!     gains,
//!     form: Form::Literal,
//!     period: h,
//!     min_det: MIN_DET,
//!     plausible: Plausible { position: 10.0, rate: 100.0 },
//!     theta_k_box: None,
//!     d_dot_gain: DELAY_RATE_RAW,
//! };
//! // The link's coupling gains (eq. 14) from its delay-rate bound d̄ = 0.5.
//! let (gamma1, gamma2) = law::coupling_gains(0.5);
//! let links = [Link { from: neighbour, w: 1.0, gamma1, gamma2 }];
//! let x0 = [0.6, 0.5]; // the first measured tool tip is x̂(0)
//! let initial = State {
//!     xh: Vector2::new(x0[0], x0[1]),
//!     theta_k: Vector2::new(0.8, 0.8),
//!     theta_d: SVector::from([0.4, 0.4]),
//! };
//! // Two dynamic parameters (θd = (m1, m2)), room for four neighbours.
//! let mut agent: Agent<f64, Masses<f64>, Ticked<f64>, 2, 4> = Agent::new(config, &links, initial)?;
//! for tick in 0..3_u64 {
//!     let t = tick as f64 * h;
//!     // From your sensors: joint angles and rates, the tool tip (no task-space velocity).
//!     let m = Measurement { tick, t, q: [0.3, 1.2], q_dot: [0.0; 2], x: x0, agent: me, reserved: Default::default() };
//!     // From the network: what agent 2 sent some ticks ago (here: at rest on the circle).
//!     let sent_tick = tick as i64 - 40;
//!     let from_2 = NeighbourSample {
//!         sent_tick,
//!         sent_t: sent_tick as f64 * h,
//!         dxh: [0.0; 2],
//!         dxh_dot: [0.0; 2],
//!         from: neighbour,
//!         reserved: Default::default(),
//!     };
//!     let out = agent.step(&m, &[from_2])?;
//!     let tau = out.command.tau; // to the motors, held until the next tick
//!     assert!(tau.iter().all(|v| v.is_finite()));
//!     assert_eq!(out.sample.from, me); // to the neighbours
//! }
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod agent;
pub mod gains;
pub mod law;
pub mod model;
pub mod trajectory;

pub use agent::{
    Agent, AgentConfig, ConfigError, KinematicBox, Link, Plausible, Quantity, StepError, MIN_DET,
};
pub use gains::{BadGain, Gains};
pub use law::Form;
pub use model::{ArmModel, Masses, Standard, StandardNoGravity, TwoLink};
pub use nalgebra;
pub use shared;
pub use trajectory::{Circle, Reference, Ticked, Trajectory};

/// The float types the core runs on: `f32` and `f64`, the floats a message can carry
/// ([`shared::WireFloat`]).
///
/// The core's only transcendental function is sin/cos, and it is the core's own choice per
/// type: nalgebra's `sin_cos` would switch to the platform's libm whenever any crate in the
/// build enables `num-traits/std`, so host and microcontroller would round differently. Here
/// the same float type gives the same bits on every target.
pub trait Real: nalgebra::RealField + Copy + shared::WireFloat {
    /// (sin x, cos x): [`trig::SinCos`], the project's one choice per float type.
    fn sincos(self) -> (Self, Self);
    /// (sin, cos) of the circle's angle φ + ω·k·h at tick `tick` ([`Ticked`]).
    fn sincos_at(circle: &Ticked<Self>, tick: u64) -> (Self, Self);
    /// The integer `x` as a float (exact for |x| ≤ 2^24; one FPU instruction on an f32 FPU).
    fn from_i32(x: i32) -> Self;
}

impl Real for f32 {
    #[inline]
    fn sincos(self) -> (f32, f32) {
        trig::SinCos::sincos(self)
    }

    /// From the fixed-point turn: exact for any tick, where an f32 time would stop resolving a
    /// 1 ms tick after 16,384 s.
    #[inline]
    fn sincos_at(c: &Ticked<f32>, tick: u64) -> (f32, f32) {
        trig::sincos_turn(c.turn_at(tick))
    }

    #[inline]
    fn from_i32(x: i32) -> f32 {
        x as f32
    }
}

impl Real for f64 {
    #[inline]
    fn sincos(self) -> (f64, f64) {
        trig::SinCos::sincos(self)
    }

    /// In float time t = k·h: after a day of 1 ms ticks the angle is still good to 1e-10 rad.
    #[inline]
    fn sincos_at(c: &Ticked<f64>, tick: u64) -> (f64, f64) {
        let t = tick as f64 * c.period;
        (c.circle.phase + c.circle.omega * t).sincos()
    }

    #[inline]
    fn from_i32(x: i32) -> f64 {
        f64::from(x)
    }
}

/// `x` as an `F`; used for the few literal constants of the models.
#[inline]
pub(crate) fn lit<F: Real>(x: f64) -> F {
    nalgebra::convert(x)
}

/// Values for unit tests (this crate's, and those of crates that enable the `fixtures`
/// feature): a valid arm, gains and trajectory. The paper's own data lives in the scenario
/// files; these only need to be plausible.
#[cfg(any(test, feature = "fixtures"))]
pub mod fixtures {
    use crate::{Circle, Gains, TwoLink};

    /// Rod links of 1 m, centres of mass at 0.5 m, vertical plane.
    pub fn arm() -> TwoLink<f64> {
        TwoLink {
            l1: 1.0,
            l2: 1.0,
            lc1: 0.5,
            lc2: 0.5,
            g: 9.81,
        }
    }

    /// Positive gains of plausible size.
    pub fn gains() -> Gains<f64> {
        Gains {
            k1: 2.0,
            k2: 0.5,
            k3: 40.0,
            gamma_d: 0.2,
            gamma_k: 0.5,
            alpha: 10.0,
            beta: 5.0,
        }
    }

    /// A 0.2 m circle at 2 rad/s.
    pub fn circle() -> Circle<f64> {
        Circle {
            centre: [0.4, 0.6],
            radius: 0.2,
            phase: 0.1,
            omega: 2.0,
        }
    }
}
