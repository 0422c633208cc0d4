//! The true arm (docs/SPEC.md §1): a planar two-link arm with rod links and a massless tool, integrated
//! by RK4 under a zero-order-hold torque. `no_std`, generic over the float type: the host
//! simulates it in f64, the firmware carries an f32 copy as its on-board model. Written
//! independently of the controller's regressors, so the regressor identities are real checks.
//!
//! Over 800 lines with its tests, and one thing: the arm's dynamics (M, C, g), their RK4
//! integration, and the float types they run on (`Float`: f32, f64, and `Lanes`, eight arms side
//! by side with the same bits), which every part of it is generic over.
//!
//! ```
//! use plant::{ArmParams, Plant};
//! // A 1 m + 0.8 m arm (rods of 2 kg and 1.5 kg), straight out along X, under gravity.
//! let arm = ArmParams { l1: 1.0, l2: 0.8, l0: 0.0, lc1: 0.5, lc2: 0.4, m1: 2.0, m2: 1.5, g: 9.81 };
//! let mut p = Plant::new(arm, [0.0_f64, 0.0]);
//! assert_eq!(p.tip(), [1.8, 0.0]);
//! // One 1 ms period without torque (4 RK4 substeps): the arm starts to fall, and the energy
//! // it loses to gravity it gains in motion.
//! let e0 = p.energy();
//! p.advance([0.0, 0.0], 1e-3, 4);
//! assert!(p.state().q_dot[0] < 0.0 && p.tip()[1] < 0.0);
//! assert!((p.energy() - e0).abs() < 1e-9 * e0.abs().max(1.0));
//! ```
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

use core::ops::{Add, Div, Mul, Neg, Sub};

mod sincos;

/// The float types the plant runs on (`f32`, `f64`, and [`Lanes`] of f64: several arms side by
/// side); trigonometry from `libm` in f64 and from the project's pure-f32 `trig` in f32, so the
/// host and a microcontroller round alike.
pub trait Float:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// `x` as this type.
    fn of(x: f64) -> Self;
    /// (sin x, cos x).
    fn sincos(self) -> (Self, Self);
    /// sin x.
    fn sin(self) -> Self;
    /// Per lane, a truth value (`bool` for a plain float). The `mask_` names keep clear of the
    /// `select` and friends a generic caller's other float traits (simba's) bring.
    type Mask: Copy;
    /// Per lane, whether −b ≤ x ≤ b (false for NaN).
    fn mask_within(self, b: f64) -> Self::Mask;
    /// Per lane, both.
    fn mask_and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// Whether every lane holds.
    fn mask_all(m: Self::Mask) -> bool;
    /// Whether any lane holds.
    fn mask_any(m: Self::Mask) -> bool;
    /// Per lane, `a` where `m` holds, else `b`.
    fn mask_select(m: Self::Mask, a: Self, b: Self) -> Self;
}

/// The [`Float`] items a plain float has alike, whatever its width.
macro_rules! scalar_lanes {
    () => {
        type Mask = bool;
        fn mask_within(self, b: f64) -> bool {
            let b = Self::of(b);
            self >= -b && self <= b
        }
        fn mask_and(a: bool, b: bool) -> bool {
            a && b
        }
        fn mask_all(m: bool) -> bool {
            m
        }
        fn mask_any(m: bool) -> bool {
            m
        }
        fn mask_select(m: bool, a: Self, b: Self) -> Self {
            if m {
                a
            } else {
                b
            }
        }
    };
}

impl Float for f32 {
    fn of(x: f64) -> f32 {
        x as f32
    }
    fn sincos(self) -> (f32, f32) {
        trig::SinCos::sincos(self)
    }
    fn sin(self) -> f32 {
        trig::sincos(self).0
    }
    scalar_lanes!();
}

impl Float for f64 {
    fn of(x: f64) -> f64 {
        x
    }
    fn sincos(self) -> (f64, f64) {
        trig::SinCos::sincos(self)
    }
    fn sin(self) -> f64 {
        libm::sin(self)
    }
    scalar_lanes!();
}

/// `N` arms' f64 values side by side, one lane per arm, every operation lane by lane: the same
/// IEEE operations in the same order as each arm alone, so the same bits ([`advance_all`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes<const N: usize>(pub [f64; N]);

/// `Lanes op Lanes`, lane by lane.
macro_rules! lane_op {
    ($trait:ident, $fn:ident, $op:tt) => {
        impl<const N: usize> $trait for Lanes<N> {
            type Output = Self;
            #[inline]
            fn $fn(self, rhs: Self) -> Self {
                Lanes(core::array::from_fn(|l| self.0[l] $op rhs.0[l]))
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl<const N: usize> Neg for Lanes<N> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        Lanes(self.0.map(|x| -x))
    }
}

impl<const N: usize> Float for Lanes<N> {
    fn of(x: f64) -> Self {
        Lanes([x; N])
    }
    // Inlined into the caller's build (the host's AVX2 copy of `advance_all`).
    #[inline(always)]
    fn sincos(self) -> (Self, Self) {
        let (s, c) = sincos::sincos(self.0);
        (Lanes(s), Lanes(c))
    }
    fn sin(self) -> Self {
        Lanes(self.0.map(libm::sin))
    }
    type Mask = [bool; N];
    fn mask_within(self, b: f64) -> [bool; N] {
        self.0.map(|x| x.mask_within(b))
    }
    fn mask_and(a: [bool; N], b: [bool; N]) -> [bool; N] {
        core::array::from_fn(|l| a[l] && b[l])
    }
    fn mask_all(m: [bool; N]) -> bool {
        m.iter().all(|&x| x)
    }
    fn mask_any(m: [bool; N]) -> bool {
        m.iter().any(|&x| x)
    }
    fn mask_select(m: [bool; N], a: Self, b: Self) -> Self {
        Lanes(core::array::from_fn(|l| if m[l] { a.0[l] } else { b.0[l] }))
    }
}

/// True physical parameters of one arm.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct ArmParams {
    /// Link 1 length, m.
    pub l1: f64,
    /// Link 2 length, m.
    pub l2: f64,
    /// Tool length (continues link 2), m.
    pub l0: f64,
    /// Joint 1 to the centre of mass of link 1, m.
    pub lc1: f64,
    /// Joint 2 to the centre of mass of link 2, m.
    pub lc2: f64,
    /// Link 1 mass, kg.
    pub m1: f64,
    /// Link 2 mass, kg.
    pub m2: f64,
    /// Gravity along −Y, m/s².
    pub g: f64,
}

impl ArmParams {
    /// The true kinematic parameters θk = (l1, l2 + l0).
    pub fn theta_k(&self) -> [f64; 2] {
        [self.l1, self.l2 + self.l0]
    }

    /// The standard parameters a1..a5 (rods: I = m l² / 12).
    pub fn standard(&self) -> [f64; 5] {
        let i1 = self.m1 * self.l1 * self.l1 / 12.0;
        let i2 = self.m2 * self.l2 * self.l2 / 12.0;
        [
            self.m1 * self.lc1 * self.lc1
                + i1
                + self.m2 * (self.l1 * self.l1 + self.lc2 * self.lc2)
                + i2,
            self.m2 * self.l1 * self.lc2,
            self.m2 * self.lc2 * self.lc2 + i2,
            (self.m1 * self.lc1 + self.m2 * self.l1) * self.g,
            self.m2 * self.lc2 * self.g,
        ]
    }
}

/// Joint state (q, q̇).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointState<F> {
    /// Joint angles, rad.
    pub q: [F; 2],
    /// Joint rates, rad/s.
    pub q_dot: [F; 2],
}

/// |dq| up to which an RK4 stage's angles come from its sub-step's by the addition theorem
/// ([`Angles::shifted`]): there the series of [`small_sincos`] leave out less than 2^-63
/// (absolute; 2^-58 of sin dq). A stage is at most one sub-step (0.25 ms at the paper's 1 ms
/// period) away, so an arm would need joint rates above 125 rad/s to leave it.
const SMALL_SHIFT: f64 = 1.0 / 32.0;

/// (sin x, cos x) of a small angle (|x| ≤ [`SMALL_SHIFT`]) by their Taylor series to x⁷ and x⁸,
/// which need no argument reduction: a few multiplications instead of a `sincos`.
#[inline(always)]
fn small_sincos<F: Float>(x: F) -> (F, F) {
    let z = x * x;
    let s = x - x * z * (F::of(1.0 / 6.0) - z * (F::of(1.0 / 120.0) - z * F::of(1.0 / 5040.0)));
    let c = F::of(1.0)
        - z * (F::of(0.5)
            - z * (F::of(1.0 / 24.0) - z * (F::of(1.0 / 720.0) - z * F::of(1.0 / 40320.0))));
    (s, c)
}

/// sin and cos of q1, q2 and q1 + q2 for one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Angles<F> {
    s1: F,
    c1: F,
    s2: F,
    c2: F,
    s12: F,
    c12: F,
}

impl<F: Float> Angles<F> {
    #[inline(always)]
    fn of(q: [F; 2]) -> Self {
        let (s1, c1) = q[0].sincos();
        let (s2, c2) = q[1].sincos();
        Self::from_joints(s1, c1, s2, c2)
    }

    #[inline(always)]
    fn from_joints(s1: F, c1: F, s2: F, c2: F) -> Self {
        Self {
            s1,
            c1,
            s2,
            c2,
            s12: s1 * c2 + c1 * s2,
            c12: c1 * c2 - s1 * s2,
        }
    }

    /// The angles of q + dq from those of q (an RK4 stage's, from its sub-step's): sin(a + b) =
    /// sin a cos b + cos a sin b with the small dq's [`small_sincos`], which costs a tenth of two
    /// `sincos`; a dq past [`SMALL_SHIFT`] (or not finite) takes them whole.
    ///
    /// Arms side by side ([`Lanes`]) each take their own way.
    #[inline(always)]
    fn shifted(&self, q: [F; 2], dq: [F; 2]) -> Self {
        let small = F::mask_and(
            dq[0].mask_within(SMALL_SHIFT),
            dq[1].mask_within(SMALL_SHIFT),
        );
        if !F::mask_any(small) {
            return Self::of(add(q, dq));
        }
        let ((sd1, cd1), (sd2, cd2)) = (small_sincos(dq[0]), small_sincos(dq[1]));
        let series = Self::from_joints(
            self.s1 * cd1 + self.c1 * sd1,
            self.c1 * cd1 - self.s1 * sd1,
            self.s2 * cd2 + self.c2 * sd2,
            self.c2 * cd2 - self.s2 * sd2,
        );
        if F::mask_all(small) {
            return series;
        }
        let whole = Self::of(add(q, dq));
        let pick = |a, b| F::mask_select(small, a, b);
        Self {
            s1: pick(series.s1, whole.s1),
            c1: pick(series.c1, whole.c1),
            s2: pick(series.s2, whole.s2),
            c2: pick(series.c2, whole.c2),
            s12: pick(series.s12, whole.s12),
            c12: pick(series.c12, whole.c12),
        }
    }
}

/// H(q), the inertia matrix, row-major.
pub type Mat2<F> = [[F; 2]; 2];

/// What the equations of motion need of an arm: its standard parameters a1..a5.
#[derive(Clone, Copy, Debug)]
struct Dynamics<F>([F; 5]);

/// One arm: its parameters (a1..a5 and the tip lengths cached in `F`) and its state.
#[derive(Clone, Debug)]
pub struct Plant<F> {
    params: ArmParams,
    dynamics: Dynamics<F>,
    lengths: [F; 2],
    state: JointState<F>,
    /// The trigonometry of `state.q`.
    angles: Angles<F>,
}

#[inline(always)]
fn add<F: Float>(x: [F; 2], y: [F; 2]) -> [F; 2] {
    [x[0] + y[0], x[1] + y[1]]
}

#[inline(always)]
fn scale<F: Float>(k: F, y: [F; 2]) -> [F; 2] {
    [k * y[0], k * y[1]]
}

impl<F: Float> Dynamics<F> {
    /// H(q) = [[a1 + 2 a2 c2, a3 + a2 c2], [a3 + a2 c2, a3]].
    #[inline(always)]
    fn inertia(&self, an: &Angles<F>) -> Mat2<F> {
        let [a1, a2, a3, _, _] = self.0;
        let two = F::of(2.0);
        [
            [a1 + two * a2 * an.c2, a3 + a2 * an.c2],
            [a3 + a2 * an.c2, a3],
        ]
    }

    /// C(q, q̇) in Christoffel form: a2 s2 [[−q̇2, −(q̇1 + q̇2)], [q̇1, 0]].
    #[inline(always)]
    fn coriolis(&self, an: &Angles<F>, q_dot: [F; 2]) -> Mat2<F> {
        let k = self.0[1] * an.s2;
        [
            [-k * q_dot[1], -k * (q_dot[0] + q_dot[1])],
            [k * q_dot[0], F::of(0.0)],
        ]
    }

    /// g(q) = [a4 c1 + a5 c12, a5 c12].
    #[inline(always)]
    fn gravity(&self, an: &Angles<F>) -> [F; 2] {
        [self.0[3] * an.c1 + self.0[4] * an.c12, self.0[4] * an.c12]
    }

    /// q̈ = H⁻¹ (τ − C q̇ − g).
    #[inline(always)]
    fn acceleration(&self, an: &Angles<F>, q_dot: [F; 2], tau: [F; 2]) -> [F; 2] {
        let h = self.inertia(an);
        let c = self.coriolis(an, q_dot);
        let g = self.gravity(an);
        let rhs = [
            tau[0] - c[0][0] * q_dot[0] - c[0][1] * q_dot[1] - g[0],
            tau[1] - c[1][0] * q_dot[0] - c[1][1] * q_dot[1] - g[1],
        ];
        let inv_det = F::of(1.0) / (h[0][0] * h[1][1] - h[0][1] * h[1][0]);
        [
            (h[1][1] * rhs[0] - h[0][1] * rhs[1]) * inv_det,
            (h[0][0] * rhs[1] - h[1][0] * rhs[0]) * inv_det,
        ]
    }

    /// An RK4 stage at (q + dq, q̇ + dv) from a sub-step's (angles of q, q, q̇, τ): its rates
    /// (q̇ + dv, q̈). A method, not a closure, so that it is inlined wherever `advance` is.
    #[inline(always)]
    fn stage(
        &self,
        (an, q, q_dot, tau): (&Angles<F>, [F; 2], [F; 2], [F; 2]),
        dq: [F; 2],
        dv: [F; 2],
    ) -> ([F; 2], [F; 2]) {
        let v = add(q_dot, dv);
        (v, self.acceleration(&an.shifted(q, dq), v, tau))
    }

    /// `substeps` classical RK4 steps over `dt` under constant `tau` from (`state`, its `an`).
    #[inline(always)]
    fn advance(
        &self,
        state: JointState<F>,
        mut an: Angles<F>,
        tau: [F; 2],
        dt: F,
        substeps: u32,
    ) -> (JointState<F>, Angles<F>) {
        let h = dt / F::of(f64::from(substeps));
        let (half, sixth, two) = (F::of(0.5), F::of(1.0 / 6.0), F::of(2.0));
        let JointState { mut q, mut q_dot } = state;
        for sub in 1..=substeps {
            let k1q = q_dot;
            let k1v = self.acceleration(&an, q_dot, tau);
            let at = (&an, q, q_dot, tau);
            let (k2q, k2v) = self.stage(at, scale(h * half, k1q), scale(h * half, k1v));
            let (k3q, k3v) = self.stage(at, scale(h * half, k2q), scale(h * half, k2v));
            let (k4q, k4v) = self.stage(at, scale(h, k3q), scale(h, k3v));
            let dq: [F; 2] = core::array::from_fn(|d| {
                h * sixth * (k1q[d] + two * k2q[d] + two * k3q[d] + k4q[d])
            });
            for d in 0..2 {
                q_dot[d] = q_dot[d] + h * sixth * (k1v[d] + two * k2v[d] + two * k3v[d] + k4v[d]);
            }
            // The next sub-step's angles by the addition theorem as its stages' are; the last
            // takes them whole, so nothing carries over from one period to the next.
            an = if sub == substeps {
                Angles::of(add(q, dq))
            } else {
                an.shifted(q, dq)
            };
            q = add(q, dq);
        }
        (JointState { q, q_dot }, an)
    }
}

impl<F: Float> Plant<F> {
    /// An arm at rest at `q0`.
    pub fn new(params: ArmParams, q0: [F; 2]) -> Self {
        let [l1, l2] = params.theta_k();
        Self {
            dynamics: Dynamics(params.standard().map(F::of)),
            lengths: [F::of(l1), F::of(l2)],
            params,
            state: JointState {
                q: q0,
                q_dot: [F::of(0.0); 2],
            },
            angles: Angles::of(q0),
        }
    }

    /// The arm's parameters.
    pub fn params(&self) -> &ArmParams {
        &self.params
    }

    /// The current joint state.
    pub fn state(&self) -> JointState<F> {
        self.state
    }

    /// Sets the joint state (tests and restarts).
    pub fn set_state(&mut self, s: JointState<F>) {
        self.state = s;
        self.angles = Angles::of(s.q);
    }

    /// H(q) = [[a1 + 2 a2 c2, a3 + a2 c2], [a3 + a2 c2, a3]].
    pub fn inertia(&self, q: [F; 2]) -> Mat2<F> {
        self.dynamics.inertia(&Angles::of(q))
    }

    /// C(q, q̇) in Christoffel form: a2 s2 [[−q̇2, −(q̇1 + q̇2)], [q̇1, 0]].
    pub fn coriolis(&self, q: [F; 2], q_dot: [F; 2]) -> Mat2<F> {
        self.dynamics.coriolis(&Angles::of(q), q_dot)
    }

    /// g(q) = [a4 c1 + a5 c12, a5 c12].
    pub fn gravity(&self, q: [F; 2]) -> [F; 2] {
        self.dynamics.gravity(&Angles::of(q))
    }

    /// Potential energy U with ∂U/∂q = g(q).
    pub fn potential(&self, q: [F; 2]) -> F {
        let a = &self.dynamics.0;
        a[3] * q[0].sin() + a[4] * (q[0] + q[1]).sin()
    }

    /// Total energy ½ q̇ᵀ H q̇ + U.
    pub fn energy(&self) -> F {
        let JointState { q, q_dot } = self.state;
        let h = self.inertia(q);
        let kinetic = F::of(0.5)
            * (q_dot[0] * (h[0][0] * q_dot[0] + h[0][1] * q_dot[1])
                + q_dot[1] * (h[1][0] * q_dot[0] + h[1][1] * q_dot[1]));
        kinetic + self.potential(q)
    }

    /// q̈ = H⁻¹ (τ − C q̇ − g).
    pub fn acceleration(&self, q: [F; 2], q_dot: [F; 2], tau: [F; 2]) -> [F; 2] {
        self.dynamics.acceleration(&Angles::of(q), q_dot, tau)
    }

    /// Tool-tip position x = [l1 c1 + L2 c12, l1 s1 + L2 s12], L2 = l2 + l0 (base frame).
    pub fn tip(&self) -> [F; 2] {
        let [l1, l2] = self.lengths;
        let an = &self.angles;
        [l1 * an.c1 + l2 * an.c12, l1 * an.s1 + l2 * an.s12]
    }

    /// Tool-tip velocity ẋ = J(q) q̇ (true; for recording, never measured by an agent).
    pub fn tip_velocity(&self) -> [F; 2] {
        let [l1, l2] = self.lengths;
        let (an, q_dot) = (&self.angles, self.state.q_dot);
        let w12 = q_dot[0] + q_dot[1];
        [
            -l1 * an.s1 * q_dot[0] - l2 * an.s12 * w12,
            l1 * an.c1 * q_dot[0] + l2 * an.c12 * w12,
        ]
    }

    /// Advances by `dt` under constant torque `tau`, with `substeps` classical RK4 steps.
    pub fn advance(&mut self, tau: [F; 2], dt: F, substeps: u32) {
        (self.state, self.angles) =
            self.dynamics
                .advance(self.state, self.angles, tau, dt, substeps);
    }
}

/// Arms integrated side by side by [`advance_all`]: enough independent work to fill the gaps
/// in which one arm's RK4 stages wait on each other (a division and a chain of products each).
/// Eight: two 256-bit registers per value with AVX2 (the host's build, `sim::tick::advance_all`)
/// integrated 1,024 arms in 88–99 µs per period against 112–144 µs with four; sixteen took
/// 114–120 µs (three alternating runs each, 2026-12-15). What is left of a slice goes four
/// side by side, then one by one (the paper's six arms: four and two).
pub const LANES: usize = 8;

/// Advances every arm of `plants` by `dt` under its torque `tau(i)` (held constant), with
/// `substeps` RK4 steps: [`LANES`] arms at a time in one instruction stream ([`Lanes`]), then
/// half as many, the rest one by one. Each arm ends in the same bits as its own
/// [`Plant::advance`].
#[inline(always)]
pub fn advance_all(
    plants: &mut [Plant<f64>],
    mut tau: impl FnMut(usize) -> [f64; 2],
    dt: f64,
    substeps: u32,
) {
    let mut first = 0;
    let mut groups = plants.chunks_exact_mut(LANES);
    for group in &mut groups {
        let taus = core::array::from_fn(|l| tau(first + l));
        advance_side_by_side::<LANES>(group, taus, dt, substeps);
        first += LANES;
    }
    let mut halves = groups.into_remainder().chunks_exact_mut(LANES / 2);
    for group in &mut halves {
        let taus = core::array::from_fn(|l| tau(first + l));
        advance_side_by_side::<{ LANES / 2 }>(group, taus, dt, substeps);
        first += LANES / 2;
    }
    for (i, p) in halves.into_remainder().iter_mut().enumerate() {
        p.advance(tau(first + i), dt, substeps);
    }
}

/// The `N` arms of `group` under the torques `taus`, side by side in [`Lanes`].
#[inline(always)]
fn advance_side_by_side<const N: usize>(
    group: &mut [Plant<f64>],
    taus: [[f64; 2]; N],
    dt: f64,
    substeps: u32,
) {
    let lanes = |f: fn(&Plant<f64>) -> f64| Lanes::<N>(core::array::from_fn(|l| f(&group[l])));
    let dynamics = Dynamics(core::array::from_fn(|p| {
        Lanes(core::array::from_fn(|l| group[l].dynamics.0[p]))
    }));
    let state = JointState {
        q: [lanes(|a| a.state.q[0]), lanes(|a| a.state.q[1])],
        q_dot: [lanes(|a| a.state.q_dot[0]), lanes(|a| a.state.q_dot[1])],
    };
    let an = Angles {
        s1: lanes(|a| a.angles.s1),
        c1: lanes(|a| a.angles.c1),
        s2: lanes(|a| a.angles.s2),
        c2: lanes(|a| a.angles.c2),
        s12: lanes(|a| a.angles.s12),
        c12: lanes(|a| a.angles.c12),
    };
    let tau = [Lanes(taus.map(|t| t[0])), Lanes(taus.map(|t| t[1]))];
    let (state, an) = dynamics.advance(state, an, tau, Lanes::of(dt), substeps);
    for (l, p) in group.iter_mut().enumerate() {
        p.state = JointState {
            q: state.q.map(|x| x.0[l]),
            q_dot: state.q_dot.map(|x| x.0[l]),
        };
        p.angles = Angles::lane(&an, l);
    }
}

impl Angles<f64> {
    /// Lane `l` of arms side by side.
    fn lane<const N: usize>(an: &Angles<Lanes<N>>, l: usize) -> Self {
        Self {
            s1: an.s1.0[l],
            c1: an.c1.0[l],
            s2: an.s2.0[l],
            c2: an.c2.0[l],
            s12: an.s12.0[l],
            c12: an.c12.0[l],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A test arm of unequal links, with a tool, in a vertical plane.
    const ARM: ArmParams = ArmParams {
        l1: 0.9,
        l2: 0.7,
        l0: 0.15,
        lc1: 0.4,
        lc2: 0.3,
        m1: 0.8,
        m2: 0.4,
        g: 9.81,
    };

    /// With τ = 0 the arm is conservative: RK4 (4 sub-steps per 1 ms) keeps the energy within
    /// 1e-9 J of its start over 10 s of free swinging (about 2 J of energy exchanged).
    #[test]
    fn free_plant_conserves_energy_under_rk4() {
        let mut p = Plant::new(ARM, [-0.5, 2.3]);
        p.set_state(JointState {
            q: [-0.5, 2.3],
            q_dot: [1.0, -2.0],
        });
        let e0 = p.energy();
        let mut worst: f64 = 0.0;
        for _ in 0..10_000 {
            p.advance([0.0; 2], 1e-3, 4);
            worst = worst.max(libm::fabs(p.energy() - e0));
        }
        assert!(worst < 1e-9, "energy drift {worst:e} J");
    }

    /// The same in f32 holds to single precision: 40,000 sub-steps of rounding at 6e-8 relative
    /// bound the drift by about 2e-3 of the ≈ 3 J exchanged; 1e-3 J is asserted.
    #[test]
    fn free_plant_conserves_energy_in_f32_to_single_precision() {
        let mut p = Plant::<f32>::new(ARM, [-0.5, 2.3]);
        p.set_state(JointState {
            q: [-0.5, 2.3],
            q_dot: [1.0, -2.0],
        });
        let e0 = p.energy();
        let mut worst: f32 = 0.0;
        for _ in 0..10_000 {
            p.advance([0.0; 2], 1e-3, 4);
            worst = worst.max(libm::fabsf(p.energy() - e0));
        }
        assert!(worst < 1e-3, "energy drift {worst:e} J");
    }

    /// Ḣ − 2C is skew-symmetric (property 8), with Ḣ by central differences along q̇.
    #[test]
    fn h_dot_minus_two_c_is_skew_symmetric() {
        let p = Plant::<f64>::new(ARM, [0.0; 2]);
        for &(q, v) in &[([0.3, 1.2], [0.7, -1.1]), ([-1.0, 2.5], [-2.0, 0.4])] {
            let eps = 1e-6;
            let hp = p.inertia([q[0] + eps * v[0], q[1] + eps * v[1]]);
            let hm = p.inertia([q[0] - eps * v[0], q[1] - eps * v[1]]);
            let c = p.coriolis(q, v);
            let n: [f64; 4] = core::array::from_fn(|k| {
                (hp[k / 2][k % 2] - hm[k / 2][k % 2]) / (2.0 * eps) - 2.0 * c[k / 2][k % 2]
            });
            assert!(
                libm::fabs(n[0]) < 1e-8 && libm::fabs(n[3]) < 1e-8,
                "diagonal {n:?}"
            );
            assert!(libm::fabs(n[1] + n[2]) < 1e-8, "not skew: {n:?}");
        }
    }

    /// The largest difference between a stage's angles by the addition theorem and sin and cos
    /// taken whole over a grid of |q| ≤ 7 and |dq| ≤ SMALL_SHIFT; past the series' range, or
    /// not finite, the angles must be taken whole, bit for bit.
    fn shift_error<F: Float + PartialOrd + core::fmt::Debug>(
        at: fn(f64) -> F,
        diff: fn(F, F) -> f64,
    ) -> f64 {
        let fields = |a: &Angles<F>| [a.s1, a.c1, a.s2, a.c2, a.s12, a.c12];
        let mut worst: f64 = 0.0;
        for i in -19..=19 {
            let q = [at(0.37 * f64::from(i)), at(-0.23 * f64::from(i) + 0.1)];
            for j in -8..=8 {
                let dq = [
                    at(SMALL_SHIFT * f64::from(j) / 8.0),
                    at(-SMALL_SHIFT * f64::from(j % 5) / 4.0),
                ];
                let (by_shift, whole) = (Angles::of(q).shifted(q, dq), Angles::of(add(q, dq)));
                for (a, b) in fields(&by_shift).into_iter().zip(fields(&whole)) {
                    worst = worst.max(diff(a, b));
                }
            }
            for dq in [[2.0 * SMALL_SHIFT, 0.0], [0.0, -0.5], [f64::NAN, 0.0]] {
                let dq = dq.map(at);
                let (shifted, whole) = (Angles::of(q).shifted(q, dq), Angles::of(add(q, dq)));
                for (a, b) in fields(&shifted).into_iter().zip(fields(&whole)) {
                    // Equal, or both NaN (unordered even against itself).
                    let nan = |x: F| x.partial_cmp(&x).is_none();
                    let same = a == b || (nan(a) && nan(b));
                    assert!(same, "{shifted:?} against {whole:?}");
                }
            }
        }
        worst
    }

    /// In f64 the two agree to 2e-15 (the whole ones round q + dq first: ≤ 1 ulp of |q| ≤ 7).
    /// The sine's terms x⁵/120 and x⁷/5040 and the cosine's x⁴/24 and x⁶/720 are 4e-8 to
    /// 5e-15 at the largest dq, so dropping any of them fails here; the cosine's x⁸/40320
    /// (2e-17, a fifth of an ulp of 1) is below what a test can see.
    #[test]
    fn shifted_angles_equal_the_whole_ones() {
        let worst = shift_error(|x| x, |a: f64, b| libm::fabs(a - b));
        assert!(worst < 2e-15, "{worst:e}");
    }

    /// In f32 (the firmware's on-board model) to 2e-6: a few ulps of |q| ≤ 7.
    #[test]
    fn shifted_angles_equal_the_whole_ones_in_f32() {
        let worst = shift_error(|x| x as f32, |a: f32, b| f64::from(libm::fabsf(a - b)));
        assert!(worst < 2e-6, "{worst:e}");
    }

    /// Arms side by side end in the bits each ends in alone: arms of different links (three
    /// groups of [`LANES`], one of half as many and three alone) over 40 periods of 50 ms, where
    /// a sub-step of 12.5 ms takes the stages of an arm faster than 5 rad/s past `SMALL_SHIFT`:
    /// the first group mixes fast and slow arms and one arm's torque is NaN, the second starts
    /// slow, the third fast; every way a group can go (all lanes in the series' range, none,
    /// some) is seen.
    #[test]
    fn arms_side_by_side_end_in_the_bits_each_ends_in_alone() {
        let fast = |i: usize| match i / LANES {
            0 => i % 2 == 1,
            1 => false,
            2 => true,
            _ => i % 2 == 0,
        };
        let arms: [Plant<f64>; 3 * LANES + LANES / 2 + 3] = core::array::from_fn(|i| {
            let mut p = Plant::new(
                ArmParams {
                    l1: 0.9 + 0.05 * i as f64,
                    m2: 0.4 + 0.1 * i as f64,
                    ..ARM
                },
                [0.0; 2],
            );
            p.set_state(JointState {
                q: [0.3 * i as f64, -0.2],
                q_dot: if fast(i) { [9.0, -12.0] } else { [0.2, -0.1] },
            });
            p
        });
        let tau = |i: usize, k: u32| {
            if i == 2 {
                [f64::NAN; 2]
            } else {
                [f64::from(k % 7) - 3.0, 0.5 * i as f64]
            }
        };
        let bits = |p: &Plant<f64>| {
            let (s, a) = (p.state, p.angles);
            [
                s.q[0], s.q[1], s.q_dot[0], s.q_dot[1], a.s1, a.c1, a.s2, a.c2, a.s12, a.c12,
            ]
            .map(f64::to_bits)
        };
        let (mut together, mut alone) = (arms.clone(), arms);
        // (all in range, none, some) seen for a group's first stage.
        let mut seen = [false; 3];
        for k in 0..40 {
            for group in together[..3 * LANES].chunks(LANES) {
                let small = group.iter().filter(|p| {
                    let s = p.state();
                    0.05 / 8.0 * s.q_dot[0].abs().max(s.q_dot[1].abs()) <= SMALL_SHIFT
                });
                seen[match small.count() {
                    LANES => 0,
                    0 => 1,
                    _ => 2,
                }] = true;
            }
            advance_all(&mut together, |i| tau(i, k), 0.05, 4);
            for (i, p) in alone.iter_mut().enumerate() {
                p.advance(tau(i, k), 0.05, 4);
            }
            for (i, (a, b)) in together.iter().zip(&alone).enumerate() {
                assert_eq!(bits(a), bits(b), "arm {i}, period {k}");
            }
        }
        assert_eq!(
            seen, [true; 3],
            "(all, none, some) lanes in the series' range"
        );
    }

    /// RK4 with sin and cos taken whole at every stage, from the public q̈.
    fn whole_rk4<F: Float>(p: &Plant<F>, s: JointState<F>, dt: F, n: u32) -> JointState<F> {
        let (h, two, sixth) = (dt / F::of(f64::from(n)), F::of(2.0), F::of(1.0 / 6.0));
        let (mut q, mut v) = (s.q, s.q_dot);
        let tau = [F::of(0.0); 2];
        for _ in 0..n {
            let f = |dq: [F; 2], dv: [F; 2], k: F| {
                let (qs, vs) = (add(q, scale(k, dq)), add(v, scale(k, dv)));
                (vs, p.acceleration(qs, vs, tau))
            };
            let (k1q, k1v) = f([F::of(0.0); 2], [F::of(0.0); 2], F::of(0.0));
            let (k2q, k2v) = f(k1q, k1v, h * F::of(0.5));
            let (k3q, k3v) = f(k2q, k2v, h * F::of(0.5));
            let (k4q, k4v) = f(k3q, k3v, h);
            for d in 0..2 {
                q[d] = q[d] + h * sixth * (k1q[d] + two * k2q[d] + two * k3q[d] + k4q[d]);
                v[d] = v[d] + h * sixth * (k1v[d] + two * k2v[d] + two * k3v[d] + k4v[d]);
            }
        }
        JointState { q, q_dot: v }
    }

    /// The largest difference of q and q̇ between `advance` and [`whole_rk4`], each from the
    /// other's state of the period before, over 2,000 periods of 1 ms (4 sub-steps) of an arm
    /// swinging freely at several rad/s: what the shifted angles add per period. Asserts that
    /// every period ends on the angles of its q, bit for bit.
    fn drift_per_period<F: Float + PartialOrd>(abs: fn(F) -> f64) -> f64 {
        let mut p = Plant::<F>::new(ARM, [F::of(0.3), F::of(-1.2)]);
        p.set_state(JointState {
            q: [F::of(0.3), F::of(-1.2)],
            q_dot: [F::of(6.0), F::of(-9.0)],
        });
        let mut worst: f64 = 0.0;
        for _ in 0..2_000 {
            let whole = whole_rk4(&p, p.state(), F::of(1e-3), 4);
            p.advance([F::of(0.0); 2], F::of(1e-3), 4);
            let s = p.state();
            // A period ends on angles taken whole: nothing carries over to the next.
            assert!(
                p.angles == Angles::of(s.q),
                "the period's end angles are not q's"
            );
            for d in 0..2 {
                worst = worst.max(abs(s.q[d] - whole.q[d]));
                worst = worst.max(abs(s.q_dot[d] - whole.q_dot[d]));
            }
        }
        worst
    }

    /// In f64 a period with the shifted angles ends within 1e-14 of one with every stage's
    /// angles whole (rounding: q̇ of ≈ 10 rad/s carries ulps of 2e-15).
    #[test]
    fn shifted_angles_keep_each_period_with_the_whole_ones() {
        let worst = drift_per_period::<f64>(libm::fabs);
        assert!(worst < 1e-14, "{worst:e}");
    }

    /// In f32 (the firmware's on-board model) within 5e-6 (a few ulps of q̇).
    #[test]
    fn shifted_angles_keep_each_period_with_the_whole_ones_in_f32() {
        let worst = drift_per_period::<f32>(|x| f64::from(libm::fabsf(x)));
        assert!(worst < 5e-6, "{worst:e}");
    }

    #[test]
    fn gravity_is_the_gradient_of_the_potential() {
        let p = Plant::<f64>::new(ARM, [0.0; 2]);
        let q = [0.4, -0.9];
        let eps = 1e-6;
        let g = p.gravity(q);
        for d in 0..2 {
            let (mut qp, mut qm) = (q, q);
            qp[d] += eps;
            qm[d] -= eps;
            let fd = (p.potential(qp) - p.potential(qm)) / (2.0 * eps);
            assert!(libm::fabs(fd - g[d]) < 1e-7);
        }
    }
}
