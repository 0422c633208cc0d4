//! One agent's controller: configuration checked once at construction, then
//! [`Agent::step`] once per tick, allocation-free.
//!
//! Over 800 lines with its tests (more than a third), and one thing: [`Agent`], whose checks at
//! construction and at every tick guard the one state the law advances.

use crate::gains::Gains;
use crate::law::{self, Coupling, CouplingSums, Evaluation, Form, Input};
use crate::model::ArmModel;
use crate::trajectory::Trajectory;
use crate::Real;
use core::cell::Cell;
use core::fmt;
use nalgebra::{SVector, Vector2};
use shared::{
    AgentId, Command, Faults, Measurement, NeighbourSample, StepOutput, Telemetry, MAX_DYN_PARAMS,
};

/// A directed edge (i, j): agent i receives j's samples with weight w_ij and coupling gains
/// γ_ij,1, γ_ij,2 (eq. 14). Invariant (checked at construction): w > 0, 0 ≤ γ2 ≤ γ1, finite.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Link<F> {
    /// The sender j.
    pub from: AgentId,
    /// w_ij.
    pub w: F,
    /// γ_ij,1.
    pub gamma1: F,
    /// γ_ij,2.
    pub gamma2: F,
}

/// The smallest |det Ĵ| an agent inverts unless configured otherwise (`AgentConfig::min_det`):
/// below it a tick is refused ([`StepError::SingularJacobian`]).
pub const MIN_DET: f64 = 1e-6;

/// Everything fixed about one agent's controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentConfig<F, M, T> {
    /// This agent (i).
    pub id: AgentId,
    /// The arm's parameterization (`masses`, `standard`, …).
    pub model: M,
    /// The common desired trajectory x_d(t).
    pub trajectory: T,
    /// The gains of docs/SPEC.md §3.
    pub gains: Gains<F>,
    /// `literal` or `chain-rule` (15).
    pub form: Form,
    /// Controller period h, s.
    pub period: F,
    /// Smallest |det Ĵ| the agent inverts; below it the tick is refused.
    pub min_det: F,
    /// What a tick may be given; beyond it an input is refused like a NaN.
    pub plausible: Plausible<F>,
    /// A box θ̂k is projected back into after each update, so that Ĵ stays invertible
    /// (`None`: eq. 23 unprojected, as the paper).
    pub theta_k_box: Option<KinematicBox<F>>,
    /// Chain-rule form: the weight a ∈ (0, 1] of each tick's own ḋ estimate 1 − Δm in the
    /// filtered one, ḋ̂ ← ḋ̂ + a (1 − Δm − ḋ̂) (a = h / (τ + h) for a time constant τ); 1 uses
    /// each tick's own estimate, which jumps between −1, 0 and 1 ([`DELAY_RATE_RAW`]).
    pub d_dot_gain: F,
}

/// [`AgentConfig::d_dot_gain`] of the unfiltered estimate.
pub const DELAY_RATE_RAW: f64 = 1.0;

/// Bounds on the inputs of a tick: beyond them a value is no measurement of this arm nor a
/// neighbour's estimate, and the tick is refused ([`StepError::Implausible`]) before it can turn
/// the estimates into NaN. Invariant (checked at construction): both bounds positive.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Plausible<F> {
    /// Largest |component| of a measured position x and of a neighbour's Δx̂, m.
    pub position: F,
    /// Largest |component| of a measured q̇ (rad/s) and of a neighbour's Δx̂̇ (m/s).
    pub rate: F,
}

impl<F: Real> Plausible<F> {
    /// No bound beyond finiteness.
    pub fn unbounded() -> Self {
        Self {
            position: F::max_value().unwrap_or_else(F::one),
            rate: F::max_value().unwrap_or_else(F::one),
        }
    }

    /// Whether every component of `v` lies within ±`bound`.
    #[inline]
    pub fn holds(bound: F, v: &[F]) -> bool {
        // Without early exits: a branch per value costs more than the comparisons.
        v.iter().fold(true, |ok, x| ok & (x.abs() <= bound))
    }
}

impl Plausible<f64> {
    /// The same bounds in float type `G` (capped at `f32::MAX` so that `f32` stays finite).
    pub fn cast<G: Real>(&self) -> Plausible<G> {
        Plausible {
            position: crate::lit(self.position.min(f32::MAX as f64)),
            rate: crate::lit(self.rate.min(f32::MAX as f64)),
        }
    }
}

/// Bounds on θ̂k per component: after each Euler step of eq. 23 the estimate is clamped into
/// [`lo`, `hi`] (a projection; with 0 < lo, θ̂k never reaches the singular θ̂k = 0). Invariant
/// (checked at construction): 0 < lo < hi, finite, and the initial θ̂k inside.
///
/// [`lo`]: KinematicBox::lo
/// [`hi`]: KinematicBox::hi
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct KinematicBox<F> {
    /// Lower bounds.
    pub lo: [F; 2],
    /// Upper bounds.
    pub hi: [F; 2],
}

impl KinematicBox<f64> {
    /// The same box in float type `G`.
    pub fn cast<G: Real>(&self) -> KinematicBox<G> {
        KinematicBox {
            lo: self.lo.map(crate::lit),
            hi: self.hi.map(crate::lit),
        }
    }
}

/// The adaptive states that forward Euler advances each tick: x̂, θ̂k, θ̂d.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State<F: Real, const P: usize> {
    /// Observer state x̂, m.
    pub xh: Vector2<F>,
    /// Kinematic estimate θ̂k.
    pub theta_k: Vector2<F>,
    /// Dynamic estimate θ̂d.
    pub theta_d: SVector<F, P>,
}

/// Why an agent could not be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ConfigError {
    /// More links than the capacity `N` chosen at compile time.
    TooManyNeighbours {
        /// `N`.
        capacity: usize,
        /// Links given.
        got: usize,
    },
    /// A gain is not finite and positive.
    Gain(&'static str),
    /// The period h or `min_det` is not finite and positive.
    Period,
    /// An agent listed itself as a neighbour.
    SelfLink,
    /// Two links from the same sender.
    DuplicateLink(AgentId),
    /// A link whose weight is not finite and positive.
    Weight(AgentId),
    /// A link whose γ's break 0 ≤ γ2 ≤ γ1 (i.e. d̄ outside [0, 1]) or are not finite.
    Gamma(AgentId),
    /// The initial state has a NaN or infinity.
    InitialState,
    /// A plausibility bound is not positive.
    Plausible,
    /// The θ̂k box breaks 0 < lo < hi, or θ̂k(0) lies outside it.
    KinematicBox,
    /// The ḋ filter's weight is not in (0, 1].
    DelayRateGain,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooManyNeighbours { capacity, got } => {
                write!(
                    f,
                    "{got} neighbours exceed the controller's capacity of {capacity}"
                )
            }
            Self::Gain(name) => write!(f, "gain `{name}` must be finite and positive"),
            Self::Period => write!(f, "the period and min_det must be finite and positive"),
            Self::SelfLink => write!(f, "an agent cannot be its own neighbour"),
            Self::DuplicateLink(j) => write!(f, "neighbour {j} is listed twice"),
            Self::Weight(j) => write!(f, "the weight of neighbour {j} must be finite and positive"),
            Self::Gamma(j) => write!(f, "neighbour {j}: need 0 <= gamma2 <= gamma1, finite"),
            Self::InitialState => write!(f, "the initial state must be finite"),
            Self::Plausible => write!(f, "the plausibility bounds must be positive"),
            Self::KinematicBox => write!(
                f,
                "the theta_k box needs 0 < lo < hi and the initial theta_k inside it"
            ),
            Self::DelayRateGain => write!(f, "the d_dot filter's weight must lie in (0, 1]"),
        }
    }
}

impl core::error::Error for ConfigError {}

/// An input quantity a tick checks for NaN and infinity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// The measurement's time t.
    Time,
    /// The joint measurement q, q̇.
    Joints,
    /// The measured task position x.
    TaskPosition,
    /// A delivered neighbour sample (Δx̂, Δx̂̇, send time).
    NeighbourSample,
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Time => "time t",
            Self::Joints => "joint measurement q, q_dot",
            Self::TaskPosition => "task position x",
            Self::NeighbourSample => "delivered neighbour sample",
        })
    }
}

/// Why a tick was refused. The agent's state is left as it was.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StepError {
    /// The measurement is for another agent.
    WrongAgent {
        /// This agent.
        expected: AgentId,
        /// The measurement's agent.
        got: AgentId,
    },
    /// A measured or delivered quantity is NaN or infinite.
    NonFinite(Quantity),
    /// A measured or delivered quantity is beyond its [`Plausible`] bound.
    Implausible(Quantity),
    /// Not one delivered sample per link.
    NeighbourCount {
        /// Links.
        expected: usize,
        /// Samples delivered.
        got: usize,
    },
    /// The sample in a link's slot comes from another sender.
    UnexpectedNeighbour {
        /// Slot (link) index.
        slot: usize,
        /// The link's sender.
        expected: AgentId,
        /// The sample's sender.
        got: AgentId,
    },
    /// Ĵ cannot be inverted.
    SingularJacobian(law::SingularJacobian),
    /// The torque, the own sample or the advanced estimates are not finite.
    Diverged,
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::WrongAgent { expected, got } => {
                write!(f, "measurement for agent {got} sent to agent {expected}")
            }
            Self::NonFinite(what) => write!(f, "{what} is not finite"),
            Self::Implausible(what) => write!(f, "{what} is beyond its plausible bound"),
            Self::NeighbourCount { expected, got } => {
                write!(f, "{got} neighbour samples delivered, {expected} expected")
            }
            Self::UnexpectedNeighbour {
                slot,
                expected,
                got,
            } => write!(
                f,
                "slot {slot} expects agent {expected}'s sample, got agent {got}'s"
            ),
            Self::SingularJacobian(s) => write!(f, "{s}"),
            Self::Diverged => f.write_str(
                "the torque, own sample or advanced estimates are not finite (absurd parameters?)",
            ),
        }
    }
}

impl core::error::Error for StepError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::SingularJacobian(s) => Some(s),
            _ => None,
        }
    }
}

impl From<law::SingularJacobian> for StepError {
    fn from(s: law::SingularJacobian) -> Self {
        Self::SingularJacobian(s)
    }
}

impl StepError {
    /// The fault this refusal raises: what the host records for the tick.
    pub fn fault(&self) -> Faults {
        match self {
            Self::WrongAgent { .. } => Faults::WRONG_AGENT,
            Self::NonFinite(Quantity::NeighbourSample)
            | Self::Implausible(Quantity::NeighbourSample)
            | Self::NeighbourCount { .. }
            | Self::UnexpectedNeighbour { .. } => Faults::BAD_NEIGHBOUR_SAMPLE,
            Self::NonFinite(Quantity::Time | Quantity::Joints | Quantity::TaskPosition) => {
                Faults::NON_FINITE_MEASUREMENT
            }
            Self::Implausible(Quantity::Time | Quantity::Joints | Quantity::TaskPosition) => {
                Faults::IMPLAUSIBLE_MEASUREMENT
            }
            Self::SingularJacobian(_) => Faults::SINGULAR_JACOBIAN,
            Self::Diverged => Faults::DIVERGED,
        }
    }
}

/// A link with the one piece of history it needs: the previous sample's send tick, from which
/// ḋ is estimated as 1 − Δm (Δm: how many periods the delivered send time advanced). Ticks are
/// integers, so the estimate is exact in f32 as in f64, with no division.
///
/// The send ticks are kept twice: `sent[epoch]` is the previous tick's, and a tick writes the
/// one it is given into the other slot as it checks the sample; a step that succeeds flips the
/// agent's epoch, one that is refused does not, so a refused tick changes nothing and no second
/// pass over the links is needed (it cost 50 instructions and 1 KB of Cortex-M4F code).
#[derive(Clone, Debug, PartialEq)]
struct LinkState<F: Copy> {
    link: Link<F>,
    sent: [Cell<Option<i64>>; 2],
    /// The chain-rule form's filtered ḋ̂, in two slots as `sent`.
    d_dot: [Cell<F>; 2],
}

/// One agent's controller with at most `N` neighbours and `P` dynamic parameters.
///
/// Invariants, established by [`Agent::new`]: at most `N` links, none from the agent itself,
/// no sender twice; gains, period and the state finite; `P ≤ MAX_DYN_PARAMS`.
#[derive(Clone, Debug)]
pub struct Agent<F: Real, M, T, const P: usize, const N: usize> {
    config: AgentConfig<F, M, T>,
    links: heapless::Vec<LinkState<F>, N>,
    state: State<F, P>,
    /// Both plausibility bounds are finite: a value within them is finite too (NaN fails every
    /// comparison), so the bounded values need no separate finiteness check.
    bounded: bool,
    /// Which of each link's two send-tick slots holds the previous tick's ([`LinkState`]).
    epoch: usize,
}

/// Why measurement `m` was refused, in the order the checks are stated: a non-finite time,
/// joints or position first, then a value beyond the bounds.
#[cold]
fn measurement_fault<F: Real>(m: &Measurement<F>, bound: &Plausible<F>) -> StepError {
    let [q0, q1] = m.q;
    let [qd0, qd1] = m.q_dot;
    if !finite(&[m.t]) {
        StepError::NonFinite(Quantity::Time)
    } else if !finite(&[q0, q1, qd0, qd1]) {
        StepError::NonFinite(Quantity::Joints)
    } else if !finite(&m.x) {
        StepError::NonFinite(Quantity::TaskPosition)
    } else if !Plausible::holds(bound.rate, &m.q_dot) {
        StepError::Implausible(Quantity::Joints)
    } else {
        StepError::Implausible(Quantity::TaskPosition)
    }
}

/// Whether every value of `v` is finite: x·0 is ±0 for a finite x and NaN otherwise, so one
/// comparison of the sum checks them all (two FPU instructions a value, no branch).
#[inline]
fn finite<F: Real>(v: &[F]) -> bool {
    v.iter().fold(F::zero(), |acc, &x| acc + x * F::zero()) == F::zero()
}

impl<F, M, T, const P: usize, const N: usize> Agent<F, M, T, P, N>
where
    F: Real,
    M: ArmModel<F, P>,
    T: Trajectory<F>,
{
    /// Builds an agent from its configuration, its incoming links and its initial state.
    pub fn new(
        config: AgentConfig<F, M, T>,
        links: &[Link<F>],
        initial: State<F, P>,
    ) -> Result<Self, ConfigError> {
        const {
            assert!(
                P <= MAX_DYN_PARAMS,
                "P exceeds the telemetry's MAX_DYN_PARAMS"
            )
        };
        config
            .gains
            .validate()
            .map_err(|g| ConfigError::Gain(g.name))?;
        let positive = |x: F| x.is_finite() && x > F::zero();
        if !positive(config.period) || !positive(config.min_det) {
            return Err(ConfigError::Period);
        }
        let p = &config.plausible;
        if !(p.position > F::zero() && p.rate > F::zero()) {
            return Err(ConfigError::Plausible);
        }
        if let Some(b) = &config.theta_k_box {
            let ok = (0..2).all(|i| {
                let (lo, hi, v) = (b.lo[i], b.hi[i], initial.theta_k[i]);
                lo > F::zero() && lo < hi && hi.is_finite() && lo <= v && v <= hi
            });
            if !ok {
                return Err(ConfigError::KinematicBox);
            }
        }
        let a = config.d_dot_gain;
        if !(a > F::zero() && a <= F::one()) {
            return Err(ConfigError::DelayRateGain);
        }
        if links.len() > N {
            return Err(ConfigError::TooManyNeighbours {
                capacity: N,
                got: links.len(),
            });
        }
        let mut checked = heapless::Vec::new();
        for (k, l) in links.iter().enumerate() {
            if l.from == config.id {
                return Err(ConfigError::SelfLink);
            }
            if links[..k].iter().any(|o| o.from == l.from) {
                return Err(ConfigError::DuplicateLink(l.from));
            }
            if !positive(l.w) {
                return Err(ConfigError::Weight(l.from));
            }
            let ordered = F::zero() <= l.gamma2 && l.gamma2 <= l.gamma1;
            if !(finite(&[l.gamma1, l.gamma2]) && ordered) {
                return Err(ConfigError::Gamma(l.from));
            }
            // Cannot fail: links.len() <= N was checked above.
            let _ = checked.push(LinkState {
                link: *l,
                sent: [Cell::new(None), Cell::new(None)],
                d_dot: [Cell::new(F::zero()), Cell::new(F::zero())],
            });
        }
        let s = &initial;
        if !(finite(s.xh.as_slice())
            && finite(s.theta_k.as_slice())
            && finite(s.theta_d.as_slice()))
        {
            return Err(ConfigError::InitialState);
        }
        Ok(Self {
            epoch: 0,
            bounded: config.plausible.position.is_finite() && config.plausible.rate.is_finite(),
            config,
            links: checked,
            state: initial,
        })
    }

    /// This agent's id.
    pub fn id(&self) -> AgentId {
        self.config.id
    }

    /// The current adaptive state (after the last step's update).
    pub fn state(&self) -> &State<F, P> {
        &self.state
    }

    /// The configuration.
    pub fn config(&self) -> &AgentConfig<F, M, T> {
        &self.config
    }

    /// The links, in the order [`Agent::step`] expects their samples.
    pub fn links(&self) -> impl Iterator<Item = &Link<F>> + '_ {
        self.links.iter().map(|l| &l.link)
    }

    /// The senders, in the order [`Agent::step`] expects their samples.
    pub fn neighbours(&self) -> impl Iterator<Item = AgentId> + '_ {
        self.links.iter().map(|l| l.link.from)
    }

    /// One tick (docs/SPEC.md §4): reads the measurement and one delivered sample per link (in link
    /// order), computes τ_k and the own sample from the state at t_k, then advances x̂, θ̂k, θ̂d
    /// by forward Euler. On error nothing changes.
    pub fn step(
        &mut self,
        m: &Measurement<F>,
        delivered: &[NeighbourSample<F>],
    ) -> Result<StepOutput<F>, StepError> {
        let ev = self.evaluate(m, delivered)?;
        let h = self.config.period;
        let mut telemetry = self.telemetry(&ev);
        let mut next = self.state;
        next.xh += ev.xh_dot * h;
        next.theta_k += ev.theta_k_dot * h;
        next.theta_d += ev.theta_d_dot * h;
        if let Some(b) = &self.config.theta_k_box {
            let before = next.theta_k;
            for i in 0..2 {
                next.theta_k[i] = next.theta_k[i].clamp(b.lo[i], b.hi[i]);
            }
            telemetry.projected = u8::from(next.theta_k != before);
        }
        // Inputs within bounds can still overflow with absurd parameters: nothing non-finite
        // leaves the core or enters its state.
        let ok = finite(ev.tau.as_slice())
            & finite(ev.dxh.as_slice())
            & finite(ev.dxh_dot.as_slice())
            & finite(next.xh.as_slice())
            & finite(next.theta_k.as_slice())
            & finite(next.theta_d.as_slice());
        if !ok {
            return Err(StepError::Diverged);
        }
        self.state = next;
        // This tick's send ticks, written while the samples were checked, become the previous.
        self.epoch ^= 1;
        Ok(StepOutput {
            command: Command {
                tick: m.tick,
                tau: ev.tau.into(),
                agent: self.config.id,
                reserved: Default::default(),
            },
            sample: NeighbourSample {
                sent_tick: m.tick as i64,
                sent_t: m.t,
                dxh: ev.dxh.into(),
                dxh_dot: ev.dxh_dot.into(),
                from: self.config.id,
                reserved: Default::default(),
            },
            telemetry,
        })
    }

    /// Every intermediate of this tick without changing the agent (what `step` uses).
    #[inline]
    pub fn evaluate(
        &self,
        m: &Measurement<F>,
        delivered: &[NeighbourSample<F>],
    ) -> Result<Evaluation<F, P>, StepError> {
        let cfg = &self.config;
        if m.agent != cfg.id {
            return Err(StepError::WrongAgent {
                expected: cfg.id,
                got: m.agent,
            });
        }
        // One check of every value on the fast path; which quantity failed only when one did.
        let [q0, q1] = m.q;
        let [qd0, qd1] = m.q_dot;
        let [x0, x1] = m.x;
        let bound = &cfg.plausible;
        let within =
            Plausible::holds(bound.rate, &m.q_dot) & Plausible::holds(bound.position, &m.x);
        if !(finite(&[m.t, q0, q1]) && within && (self.bounded || finite(&[qd0, qd1, x0, x1]))) {
            return Err(measurement_fault(m, bound));
        }
        if delivered.len() != self.links.len() {
            return Err(StepError::NeighbourCount {
                expected: self.links.len(),
                got: delivered.len(),
            });
        }
        let now = m.tick as i64;
        let epoch = self.epoch;
        let input = Input {
            q: m.q.into(),
            q_dot: m.q_dot.into(),
            x: m.x.into(),
            reference: cfg.trajectory.at_tick(m.tick),
            xh: self.state.xh,
            theta_k: self.state.theta_k,
            theta_d: self.state.theta_d,
        };
        // Each delivered sample is checked and its terms of (14)–(15) added as it comes.
        let couple = |dxh: &Vector2<F>, dxh_dot: &Vector2<F>| {
            let mut sums = CouplingSums::zero();
            for (slot, (l, s)) in self.links.iter().zip(delivered).enumerate() {
                if s.from != l.link.from {
                    return Err(StepError::UnexpectedNeighbour {
                        slot,
                        expected: l.link.from,
                        got: s.from,
                    });
                }
                let [e0, e1] = s.dxh;
                let [r0, r1] = s.dxh_dot;
                let finite_sample = || finite(&[e0, e1, r0, r1, s.sent_t]);
                // A sample cannot come from the future, nor from before the link's previous one
                // (nor so far from it that the difference overflows). Wrapping: with prev ≤ sent
                // the difference is negative only when it overflowed.
                let last = l.sent[epoch].get();
                l.sent[epoch ^ 1].set(Some(s.sent_tick));
                let prev = last.unwrap_or(s.sent_tick);
                let advance = s.sent_tick.wrapping_sub(prev);
                let within = Plausible::holds(bound.position, &s.dxh)
                    & Plausible::holds(bound.rate, &s.dxh_dot);
                if !(within
                    && finite(&[s.sent_t])
                    && (self.bounded || finite_sample())
                    && prev <= s.sent_tick
                    && advance >= 0
                    && s.sent_tick <= now)
                {
                    return Err(if finite_sample() {
                        StepError::Implausible(Quantity::NeighbourSample)
                    } else {
                        StepError::NonFinite(Quantity::NeighbourSample)
                    });
                }
                // ḋ only enters the chain-rule form: ḋ̂ = 1 − (ticks the sender advanced). An
                // integer, kept in i32 (an i64 would need a library call on an f32 FPU); an
                // advance beyond 2^30 ticks (12 days at 1 kHz) is absurd either way and is
                // clamped there.
                let d_dot = match (cfg.form, last) {
                    (Form::ChainRule, Some(_)) => {
                        let advance = advance.min(1 << 30) as i32;
                        let raw = <F as Real>::from_i32(1 - advance);
                        // Filtered with weight a ([`AgentConfig::d_dot_gain`], two slots as the
                        // send ticks); with a = 1 this is `raw` itself (small integers are exact).
                        let prev = l.d_dot[epoch].get();
                        let filtered = prev + cfg.d_dot_gain * (raw - prev);
                        l.d_dot[epoch ^ 1].set(filtered);
                        filtered
                    }
                    _ => F::zero(),
                };
                let c = Coupling {
                    w: l.link.w,
                    gamma1: l.link.gamma1,
                    gamma2: l.link.gamma2,
                    dxh: s.dxh.into(),
                    dxh_dot: s.dxh_dot.into(),
                    d_dot,
                };
                sums.add(&c, cfg.form, dxh, dxh_dot);
            }
            Ok(sums)
        };
        law::evaluate_with(&cfg.model, &cfg.gains, cfg.min_det, &input, couple)
    }

    fn telemetry(&self, ev: &Evaluation<F, P>) -> Telemetry<F> {
        let st = &self.state;
        let mut theta_d = [F::zero(); MAX_DYN_PARAMS];
        theta_d[..P].copy_from_slice(st.theta_d.as_slice());
        Telemetry {
            xh: st.xh.into(),
            theta_k: st.theta_k.into(),
            theta_d,
            s: ev.s.into(),
            n_theta_d: P as u8,
            projected: 0,
            reserved: Default::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures;
    use crate::{Masses, Ticked};

    type TestAgent = Agent<f64, Masses<f64>, Ticked<f64>, 2, 2>;

    fn id(n: u16) -> AgentId {
        AgentId::new(n).unwrap()
    }

    fn config(form: Form) -> AgentConfig<f64, Masses<f64>, Ticked<f64>> {
        AgentConfig {
            id: id(1),
            model: Masses::new(fixtures::arm()),
            trajectory: fixtures::circle().ticked_as(1e-3),
            gains: fixtures::gains(),
            form,
            period: 1e-3,
            min_det: 1e-6,
            plausible: Plausible {
                position: 10.0,
                rate: 100.0,
            },
            theta_k_box: None,
            d_dot_gain: 1.0,
        }
    }

    fn link(n: u16) -> Link<f64> {
        Link {
            from: id(n),
            w: 0.5,
            gamma1: 0.75,
            gamma2: 0.5,
        }
    }

    fn state() -> State<f64, 2> {
        State {
            xh: Vector2::new(0.6, 0.5),
            theta_k: Vector2::new(2.0, 2.9),
            theta_d: SVector::from([0.4, 0.8]),
        }
    }

    fn measurement(tick: u64) -> Measurement<f64> {
        Measurement {
            tick,
            t: tick as f64 * 1e-3,
            q: [-0.5, 2.3],
            q_dot: [0.1, -0.2],
            x: [0.61, 0.52],
            agent: id(1),
            reserved: Default::default(),
        }
    }

    fn sample(from: u16, sent_tick: i64) -> NeighbourSample<f64> {
        NeighbourSample {
            sent_tick,
            sent_t: sent_tick as f64 * 1e-3,
            dxh: [0.01, -0.02],
            dxh_dot: [0.3, 0.1],
            from: id(from),
            reserved: Default::default(),
        }
    }

    #[test]
    fn capacity_is_checked_at_construction() {
        let e = TestAgent::new(config(Form::Literal), &[link(2), link(3), link(4)], state());
        assert_eq!(
            e.unwrap_err(),
            ConfigError::TooManyNeighbours {
                capacity: 2,
                got: 3
            }
        );
    }

    #[test]
    fn self_and_duplicate_links_are_rejected() {
        let e = TestAgent::new(config(Form::Literal), &[link(1)], state());
        assert_eq!(e.unwrap_err(), ConfigError::SelfLink);
        let e = TestAgent::new(config(Form::Literal), &[link(2), link(2)], state());
        assert_eq!(e.unwrap_err(), ConfigError::DuplicateLink(id(2)));
    }

    #[test]
    fn non_positive_gain_weight_and_bad_gamma_are_rejected() {
        let mut c = config(Form::Literal);
        c.gains.k3 = 0.0;
        assert_eq!(
            TestAgent::new(c, &[], state()).unwrap_err(),
            ConfigError::Gain("k3")
        );
        let mut l = link(2);
        l.w = -1.0;
        let e = TestAgent::new(config(Form::Literal), &[l], state());
        assert_eq!(e.unwrap_err(), ConfigError::Weight(id(2)));
        let mut l = link(2);
        l.gamma2 = -0.1;
        let e = TestAgent::new(config(Form::Literal), &[l], state());
        assert_eq!(e.unwrap_err(), ConfigError::Gamma(id(2)));
    }

    #[test]
    fn a_refused_tick_changes_nothing() {
        let mut a = TestAgent::new(config(Form::Literal), &[link(2)], state()).unwrap();
        let mut m = measurement(0);
        m.q_dot[1] = f64::NAN;
        assert!(matches!(
            a.step(&m, &[sample(2, -1)]),
            Err(StepError::NonFinite(_))
        ));
        assert_eq!(a.state(), &state());
        let e = a.step(&measurement(0), &[sample(3, -1)]).unwrap_err();
        assert!(matches!(e, StepError::UnexpectedNeighbour { slot: 0, .. }));
        let e = a.step(&measurement(0), &[]).unwrap_err();
        assert_eq!(
            e,
            StepError::NeighbourCount {
                expected: 1,
                got: 0
            }
        );
        assert_eq!(a.state(), &state());
    }

    #[test]
    fn step_advances_the_state_by_one_euler_step() {
        let mut a = TestAgent::new(config(Form::Literal), &[link(2)], state()).unwrap();
        let ev = a.evaluate(&measurement(0), &[sample(2, -1)]).unwrap();
        let out = a.step(&measurement(0), &[sample(2, -1)]).unwrap();
        assert_eq!(a.state().xh, state().xh + ev.xh_dot * 1e-3);
        assert_eq!(a.state().theta_k, state().theta_k + ev.theta_k_dot * 1e-3);
        assert_eq!(a.state().theta_d, state().theta_d + ev.theta_d_dot * 1e-3);
        assert_eq!(
            out.telemetry.xh,
            [0.6, 0.5],
            "telemetry is the pre-update state"
        );
        assert_eq!(out.sample.dxh, <[f64; 2]>::from(ev.dxh));
        assert_eq!(out.command.tau, <[f64; 2]>::from(ev.tau));
    }

    /// The chain-rule factor (1 − ḋ) equals the number of sample periods the delivered send
    /// time advanced since the last tick; literal ignores it.
    #[test]
    fn chain_rule_uses_the_advance_of_the_delivered_send_time() {
        let run = |form, second_sent: i64| {
            let mut a = TestAgent::new(config(form), &[link(2)], state()).unwrap();
            a.step(&measurement(20), &[sample(2, 10)]).unwrap();
            a.evaluate(&measurement(21), &[sample(2, second_sent)])
                .unwrap()
                .xr_ddot
        };
        // Advance by one period: ḋ = 0, both forms agree.
        assert!((run(Form::ChainRule, 11) - run(Form::Literal, 11)).norm() < 1e-15);
        // Held sample (advance 0): ḋ = 1, the delayed term vanishes; advance 2: ḋ = −1.
        let held = run(Form::ChainRule, 10);
        let doubled = run(Form::ChainRule, 12);
        let literal = run(Form::Literal, 10);
        // xr_ddot is affine in the factor (1 − ḋ): literal (factor 1) is the midpoint of 0 and 2.
        assert!(((held + doubled) / 2.0 - literal).norm() < 1e-12);
        assert!((held - literal).norm() > 1e-6);
    }

    #[test]
    fn the_first_tick_assumes_a_constant_delay() {
        let mut lit = TestAgent::new(config(Form::Literal), &[link(2)], state()).unwrap();
        let mut chain = TestAgent::new(config(Form::ChainRule), &[link(2)], state()).unwrap();
        let a = lit.step(&measurement(0), &[sample(2, -300)]).unwrap();
        let b = chain.step(&measurement(0), &[sample(2, -300)]).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn every_refusal_names_its_own_fault() {
        let sample_fault = Faults::BAD_NEIGHBOUR_SAMPLE;
        let measurement_fault = Faults::NON_FINITE_MEASUREMENT;
        let cases = [
            (
                StepError::WrongAgent {
                    expected: id(1),
                    got: id(2),
                },
                Faults::WRONG_AGENT,
            ),
            (StepError::NonFinite(Quantity::Time), measurement_fault),
            (StepError::NonFinite(Quantity::Joints), measurement_fault),
            (
                StepError::NonFinite(Quantity::TaskPosition),
                measurement_fault,
            ),
            (
                StepError::NonFinite(Quantity::NeighbourSample),
                sample_fault,
            ),
            (
                StepError::Implausible(Quantity::TaskPosition),
                Faults::IMPLAUSIBLE_MEASUREMENT,
            ),
            (
                StepError::Implausible(Quantity::Joints),
                Faults::IMPLAUSIBLE_MEASUREMENT,
            ),
            (
                StepError::Implausible(Quantity::NeighbourSample),
                sample_fault,
            ),
            (
                StepError::NeighbourCount {
                    expected: 2,
                    got: 1,
                },
                sample_fault,
            ),
            (
                StepError::UnexpectedNeighbour {
                    slot: 0,
                    expected: id(2),
                    got: id(3),
                },
                sample_fault,
            ),
            (
                StepError::SingularJacobian(law::SingularJacobian { det: 0.0 }),
                Faults::SINGULAR_JACOBIAN,
            ),
            (StepError::Diverged, Faults::DIVERGED),
        ];
        for (e, f) in cases {
            assert_eq!(e.fault(), f, "{e}");
        }
    }

    #[test]
    fn a_non_finite_sample_is_a_neighbour_fault_and_a_non_finite_joint_a_measurement_fault() {
        let mut a = TestAgent::new(config(Form::Literal), &[link(2)], state()).unwrap();
        let mut s = sample(2, -1);
        s.dxh[1] = f64::NAN;
        let e = a.step(&measurement(0), &[s]).unwrap_err();
        assert_eq!(e.fault(), Faults::BAD_NEIGHBOUR_SAMPLE, "{e}");
        let mut m = measurement(0);
        m.q[0] = f64::INFINITY;
        let e = a.step(&m, &[sample(2, -1)]).unwrap_err();
        assert_eq!(e.fault(), Faults::NON_FINITE_MEASUREMENT, "{e}");
    }

    #[test]
    fn absurd_estimates_that_overflow_the_law_are_refused_and_kept_out_of_the_state() {
        let mut st = state();
        st.theta_d.fill(1.7e308);
        let mut a = TestAgent::new(config(Form::Literal), &[link(2)], st).unwrap();
        let e = a.step(&measurement(0), &[sample(2, -1)]).unwrap_err();
        assert_eq!(e, StepError::Diverged);
        assert_eq!(e.fault(), Faults::DIVERGED);
        assert_eq!(*a.state(), st, "the refused tick changed nothing");
    }

    #[test]
    fn a_sample_from_the_future_is_refused() {
        let mut a = TestAgent::new(config(Form::ChainRule), &[link(2)], state()).unwrap();
        let e = a.step(&measurement(3), &[sample(2, 4)]).unwrap_err();
        assert_eq!(e, StepError::Implausible(Quantity::NeighbourSample));
        a.step(&measurement(3), &[sample(2, i64::MIN + 1)]).unwrap();
        let e = a.step(&measurement(4), &[sample(2, 2)]).unwrap_err();
        assert_eq!(
            e,
            StepError::Implausible(Quantity::NeighbourSample),
            "overflow"
        );
    }

    #[test]
    fn a_refused_tick_leaves_the_links_send_ticks_as_they_were() {
        let mut a = TestAgent::new(config(Form::ChainRule), &[link(2)], state()).unwrap();
        let mut b = a.clone();
        a.step(&measurement(5), &[sample(2, 3)]).unwrap();
        b.step(&measurement(5), &[sample(2, 3)]).unwrap();
        // Refused after its send tick 5 was read: had it stuck, tick 4 below would be "older".
        let mut bad = sample(2, 5);
        bad.dxh[0] = 1e300;
        assert!(a.step(&measurement(6), &[bad]).is_err());
        let after_refusal = a.step(&measurement(6), &[sample(2, 4)]).unwrap();
        let straight = b.step(&measurement(6), &[sample(2, 4)]).unwrap();
        assert_eq!(after_refusal, straight);
    }

    /// Send ticks that advance 0, 2, 0, 2, …: each tick's own estimate 1 − Δm jumps between
    /// 1 and −1; the filter with a = 0.05 settles at ±a / (2 − a) around the mean 0, and a
    /// refused tick leaves it where it was.
    #[test]
    fn the_filtered_delay_rate_smooths_the_per_tick_jumps_and_a_refused_tick_keeps_it() {
        let run = |gain: f64| {
            let mut cfg = config(Form::ChainRule);
            cfg.d_dot_gain = gain;
            let mut a = TestAgent::new(cfg, &[link(2)], state()).unwrap();
            let (mut sent, mut lo, mut hi) = (0, f64::MAX, f64::MIN);
            for k in 1..400 {
                sent += if k % 2 == 0 { 2 } else { 0 };
                a.step(&measurement(k), &[sample(2, sent)]).unwrap();
                let d = a.links[0].d_dot[a.epoch].get();
                if k > 300 {
                    (lo, hi) = (lo.min(d), hi.max(d));
                }
            }
            (a, lo, hi)
        };
        let (_, lo, hi) = run(1.0);
        assert_eq!((lo, hi), (-1.0, 1.0), "each tick's own estimate");
        let (mut a, lo, hi) = run(0.05);
        let bound = 0.05 / 1.95 + 1e-6;
        assert!(
            -bound <= lo && hi <= bound && hi - lo > 0.04,
            "[{lo}, {hi}]"
        );
        let before = a.links[0].d_dot[a.epoch].get();
        let mut bad = sample(2, 400);
        bad.dxh[0] = 1e300;
        assert!(a.step(&measurement(400), &[bad]).is_err());
        assert_eq!(
            a.links[0].d_dot[a.epoch].get(),
            before,
            "a refused tick changes nothing"
        );
        let mut cfg = config(Form::ChainRule);
        cfg.d_dot_gain = 0.0;
        assert_eq!(
            TestAgent::new(cfg, &[link(2)], state()).unwrap_err(),
            ConfigError::DelayRateGain
        );
    }

    #[test]
    fn a_sample_older_than_its_link_s_previous_one_is_refused() {
        let mut a = TestAgent::new(config(Form::Literal), &[link(2)], state()).unwrap();
        a.step(&measurement(5), &[sample(2, 3)]).unwrap();
        let e = a.step(&measurement(6), &[sample(2, 2)]).unwrap_err();
        assert_eq!(e, StepError::Implausible(Quantity::NeighbourSample));
        // The same sample again is what a held link delivers: fine.
        a.step(&measurement(6), &[sample(2, 3)]).unwrap();
    }

    #[test]
    fn a_finite_but_absurd_input_is_refused_and_changes_nothing() {
        let mut a = TestAgent::new(config(Form::Literal), &[link(2)], state()).unwrap();
        let mut m = measurement(0);
        m.x[0] = 1e300;
        let e = a.step(&m, &[sample(2, -1)]).unwrap_err();
        assert_eq!(e, StepError::Implausible(Quantity::TaskPosition));
        assert_eq!(e.fault(), Faults::IMPLAUSIBLE_MEASUREMENT);
        let mut s = sample(2, -1);
        s.dxh[1] = -1e300;
        let e = a.step(&measurement(0), &[s]).unwrap_err();
        assert_eq!(e.fault(), Faults::BAD_NEIGHBOUR_SAMPLE, "{e}");
        let mut m = measurement(0);
        m.q_dot[0] = 1e6;
        assert_eq!(
            a.step(&m, &[sample(2, -1)]).unwrap_err(),
            StepError::Implausible(Quantity::Joints)
        );
        assert_eq!(
            a.state(),
            &state(),
            "nothing of a refused tick reaches the state"
        );
        assert!(a.step(&measurement(0), &[sample(2, -1)]).is_ok());
    }

    #[test]
    fn a_kinematic_box_holds_theta_k_and_says_when_it_acts() {
        let mut cfg = config(Form::Literal);
        // θ̂k(0) = (2.0, 2.9) sits on the box's upper edges: the first update pushes it out.
        cfg.theta_k_box = Some(KinematicBox {
            lo: [1.5, 2.5],
            hi: [2.0, 2.9],
        });
        let mut a = TestAgent::new(cfg, &[link(2)], state()).unwrap();
        let mut free = TestAgent::new(config(Form::Literal), &[link(2)], state()).unwrap();
        let mut acted = 0;
        for k in 0..50 {
            let (m, s) = (measurement(k), [sample(2, k as i64 - 1)]);
            let o = a.step(&m, &s).unwrap();
            free.step(&m, &s).unwrap();
            let th = a.state().theta_k;
            assert!(
                (1.5..=2.0).contains(&th.x) && (2.5..=2.9).contains(&th.y),
                "{th:?}"
            );
            acted += u32::from(o.telemetry.projected);
        }
        let f = free.state().theta_k;
        let outside = !(1.5..=2.0).contains(&f.x) || !(2.5..=2.9).contains(&f.y);
        assert!(outside, "the unprojected estimate leaves the box: {f:?}");
        assert!(acted > 0, "the projection acted and said so");
        let mut bad = config(Form::Literal);
        bad.theta_k_box = Some(KinematicBox {
            lo: [2.5, 2.5],
            hi: [3.0, 3.0],
        });
        assert_eq!(
            TestAgent::new(bad, &[link(2)], state()).unwrap_err(),
            ConfigError::KinematicBox,
            "θ̂k(0) outside the box"
        );
    }
}
