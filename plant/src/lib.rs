//! The true arm (docs/SPEC.md §1): a planar two-link arm with rod links and a massless tool, integrated
//! by RK4 under a zero-order-hold torque. `no_std`, generic over the float type: the host
//! simulates it in f64, the firmware carries an f32 copy as its on-board model. Written
//! independently of the controller's regressors, so the regressor identities are real checks.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

use core::ops::{Add, Div, Mul, Neg, Sub};

/// The float types the plant runs on (`f32`, `f64`); trigonometry from `libm` in f64 and from the
/// project's pure-f32 `trig` in f32, so the host and a microcontroller round alike.
pub trait Float:
    Copy
    + PartialOrd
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
}

impl Float for f32 {
    fn of(x: f64) -> f32 {
        x as f32
    }
    fn sincos(self) -> (f32, f32) {
        trig::sincos(self)
    }
    fn sin(self) -> f32 {
        trig::sincos(self).0
    }
}

impl Float for f64 {
    fn of(x: f64) -> f64 {
        x
    }
    fn sincos(self) -> (f64, f64) {
        libm::sincos(self)
    }
    fn sin(self) -> f64 {
        libm::sin(self)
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
#[inline]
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
    fn of(q: [F; 2]) -> Self {
        let (s1, c1) = q[0].sincos();
        let (s2, c2) = q[1].sincos();
        Self::from_joints(s1, c1, s2, c2)
    }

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
    fn shifted(&self, q: [F; 2], dq: [F; 2]) -> Self {
        let small = F::of(SMALL_SHIFT);
        if !dq.iter().all(|&d| d >= -small && d <= small) {
            return Self::of(add(q, dq));
        }
        let ((sd1, cd1), (sd2, cd2)) = (small_sincos(dq[0]), small_sincos(dq[1]));
        Self::from_joints(
            self.s1 * cd1 + self.c1 * sd1,
            self.c1 * cd1 - self.s1 * sd1,
            self.s2 * cd2 + self.c2 * sd2,
            self.c2 * cd2 - self.s2 * sd2,
        )
    }
}

/// H(q), the inertia matrix, row-major.
pub type Mat2<F> = [[F; 2]; 2];

/// One arm: its parameters (a1..a5 and the tip lengths cached in `F`) and its state.
#[derive(Clone, Debug)]
pub struct Plant<F> {
    params: ArmParams,
    a: [F; 5],
    lengths: [F; 2],
    state: JointState<F>,
    /// The trigonometry of `state.q`.
    angles: Angles<F>,
}

fn add<F: Float>(x: [F; 2], y: [F; 2]) -> [F; 2] {
    [x[0] + y[0], x[1] + y[1]]
}

fn scale<F: Float>(k: F, y: [F; 2]) -> [F; 2] {
    [k * y[0], k * y[1]]
}

impl<F: Float> Plant<F> {
    /// An arm at rest at `q0`.
    pub fn new(params: ArmParams, q0: [F; 2]) -> Self {
        let [l1, l2] = params.theta_k();
        Self {
            a: params.standard().map(F::of),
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
        self.inertia_at(&Angles::of(q))
    }

    fn inertia_at(&self, an: &Angles<F>) -> Mat2<F> {
        let [a1, a2, a3, _, _] = self.a;
        let two = F::of(2.0);
        [
            [a1 + two * a2 * an.c2, a3 + a2 * an.c2],
            [a3 + a2 * an.c2, a3],
        ]
    }

    /// C(q, q̇) in Christoffel form: a2 s2 [[−q̇2, −(q̇1 + q̇2)], [q̇1, 0]].
    pub fn coriolis(&self, q: [F; 2], q_dot: [F; 2]) -> Mat2<F> {
        self.coriolis_at(&Angles::of(q), q_dot)
    }

    fn coriolis_at(&self, an: &Angles<F>, q_dot: [F; 2]) -> Mat2<F> {
        let k = self.a[1] * an.s2;
        [
            [-k * q_dot[1], -k * (q_dot[0] + q_dot[1])],
            [k * q_dot[0], F::of(0.0)],
        ]
    }

    /// g(q) = [a4 c1 + a5 c12, a5 c12].
    pub fn gravity(&self, q: [F; 2]) -> [F; 2] {
        self.gravity_at(&Angles::of(q))
    }

    fn gravity_at(&self, an: &Angles<F>) -> [F; 2] {
        [self.a[3] * an.c1 + self.a[4] * an.c12, self.a[4] * an.c12]
    }

    /// Potential energy U with ∂U/∂q = g(q).
    pub fn potential(&self, q: [F; 2]) -> F {
        self.a[3] * q[0].sin() + self.a[4] * (q[0] + q[1]).sin()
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
        self.acceleration_at(&Angles::of(q), q_dot, tau)
    }

    fn acceleration_at(&self, an: &Angles<F>, q_dot: [F; 2], tau: [F; 2]) -> [F; 2] {
        let h = self.inertia_at(an);
        let c = self.coriolis_at(an, q_dot);
        let g = self.gravity_at(an);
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
        let h = dt / F::of(f64::from(substeps));
        let (half, sixth, two) = (F::of(0.5), F::of(1.0 / 6.0), F::of(2.0));
        let JointState { mut q, mut q_dot } = self.state;
        let mut an = self.angles;
        for _ in 0..substeps {
            let k1q = q_dot;
            let k1v = self.acceleration_at(&an, q_dot, tau);
            let stage = |dq: [F; 2], dv: [F; 2]| {
                let v = add(q_dot, dv);
                (v, self.acceleration_at(&an.shifted(q, dq), v, tau))
            };
            let (k2q, k2v) = stage(scale(h * half, k1q), scale(h * half, k1v));
            let (k3q, k3v) = stage(scale(h * half, k2q), scale(h * half, k2v));
            let (k4q, k4v) = stage(scale(h, k3q), scale(h, k3v));
            for d in 0..2 {
                q[d] = q[d] + h * sixth * (k1q[d] + two * k2q[d] + two * k3q[d] + k4q[d]);
                q_dot[d] = q_dot[d] + h * sixth * (k1v[d] + two * k2v[d] + two * k3v[d] + k4v[d]);
            }
            an = Angles::of(q);
        }
        self.state = JointState { q, q_dot };
        self.angles = an;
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
    fn shift_error<F: Float + core::fmt::Debug>(at: fn(f64) -> F, diff: fn(F, F) -> f64) -> f64 {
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
