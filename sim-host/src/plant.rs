//! The true arm (SPEC §1), host side only: a planar two-link arm with rod links and a massless
//! tool, integrated by RK4 under a zero-order-hold torque. Written independently of the
//! controller's regressors so that the regressor identities are real checks.

/// True physical parameters of one arm.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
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
    /// The paper's arm.
    pub const PAPER: Self = Self {
        l1: 1.0,
        l2: 1.0,
        l0: 0.1,
        lc1: 0.5,
        lc2: 0.5,
        m1: 0.5,
        m2: 0.5,
        g: 9.81,
    };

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
pub struct JointState {
    /// Joint angles, rad.
    pub q: [f64; 2],
    /// Joint rates, rad/s.
    pub q_dot: [f64; 2],
}

/// sin and cos of q1, q2 and q1 + q2 for one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Angles {
    s1: f64,
    c1: f64,
    s2: f64,
    c2: f64,
    s12: f64,
    c12: f64,
}

impl Angles {
    fn of(q: [f64; 2]) -> Self {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        Self::from_parts(s1, c1, s2, c2)
    }

    fn from_parts(s1: f64, c1: f64, s2: f64, c2: f64) -> Self {
        Self {
            s1,
            c1,
            s2,
            c2,
            s12: s1 * c2 + c1 * s2,
            c12: c1 * c2 - s1 * s2,
        }
    }
}

/// One arm: its parameters (with a1..a5 cached) and its state.
#[derive(Clone, Debug)]
pub struct Plant {
    params: ArmParams,
    a: [f64; 5],
    state: JointState,
    /// The trigonometry of `state.q`.
    angles: Angles,
}

/// H(q), the inertia matrix, row-major.
pub type Mat2 = [[f64; 2]; 2];

impl Plant {
    /// An arm at rest at `q0`.
    pub fn new(params: ArmParams, q0: [f64; 2]) -> Self {
        Self {
            a: params.standard(),
            params,
            state: JointState {
                q: q0,
                q_dot: [0.0; 2],
            },
            angles: Angles::of(q0),
        }
    }

    /// The arm's parameters.
    pub fn params(&self) -> &ArmParams {
        &self.params
    }

    /// The current joint state.
    pub fn state(&self) -> JointState {
        self.state
    }

    /// Sets the joint state (tests and restarts).
    pub fn set_state(&mut self, s: JointState) {
        self.state = s;
        self.angles = Angles::of(s.q);
    }

    /// H(q) = [[a1 + 2 a2 c2, a3 + a2 c2], [a3 + a2 c2, a3]].
    pub fn inertia(&self, q: [f64; 2]) -> Mat2 {
        self.inertia_at(&Angles::of(q))
    }

    fn inertia_at(&self, an: &Angles) -> Mat2 {
        let [a1, a2, a3, _, _] = self.a;
        [
            [a1 + 2.0 * a2 * an.c2, a3 + a2 * an.c2],
            [a3 + a2 * an.c2, a3],
        ]
    }

    /// C(q, q̇) in Christoffel form: a2 s2 [[−q̇2, −(q̇1 + q̇2)], [q̇1, 0]].
    pub fn coriolis(&self, q: [f64; 2], q_dot: [f64; 2]) -> Mat2 {
        self.coriolis_at(&Angles::of(q), q_dot)
    }

    fn coriolis_at(&self, an: &Angles, q_dot: [f64; 2]) -> Mat2 {
        let k = self.a[1] * an.s2;
        [
            [-k * q_dot[1], -k * (q_dot[0] + q_dot[1])],
            [k * q_dot[0], 0.0],
        ]
    }

    /// g(q) = [a4 c1 + a5 c12, a5 c12].
    pub fn gravity(&self, q: [f64; 2]) -> [f64; 2] {
        self.gravity_at(&Angles::of(q))
    }

    fn gravity_at(&self, an: &Angles) -> [f64; 2] {
        [self.a[3] * an.c1 + self.a[4] * an.c12, self.a[4] * an.c12]
    }

    /// Potential energy U with ∂U/∂q = g(q).
    pub fn potential(&self, q: [f64; 2]) -> f64 {
        self.a[3] * q[0].sin() + self.a[4] * (q[0] + q[1]).sin()
    }

    /// Total energy ½ q̇ᵀ H q̇ + U.
    pub fn energy(&self) -> f64 {
        let JointState { q, q_dot } = self.state;
        let h = self.inertia(q);
        let kinetic = 0.5
            * (q_dot[0] * (h[0][0] * q_dot[0] + h[0][1] * q_dot[1])
                + q_dot[1] * (h[1][0] * q_dot[0] + h[1][1] * q_dot[1]));
        kinetic + self.potential(q)
    }

    /// q̈ = H⁻¹ (τ − C q̇ − g).
    pub fn acceleration(&self, q: [f64; 2], q_dot: [f64; 2], tau: [f64; 2]) -> [f64; 2] {
        self.acceleration_at(&Angles::of(q), q_dot, tau)
    }

    fn acceleration_at(&self, an: &Angles, q_dot: [f64; 2], tau: [f64; 2]) -> [f64; 2] {
        let h = self.inertia_at(an);
        let c = self.coriolis_at(an, q_dot);
        let g = self.gravity_at(an);
        let rhs = [
            tau[0] - c[0][0] * q_dot[0] - c[0][1] * q_dot[1] - g[0],
            tau[1] - c[1][0] * q_dot[0] - c[1][1] * q_dot[1] - g[1],
        ];
        let inv_det = 1.0 / (h[0][0] * h[1][1] - h[0][1] * h[1][0]);
        [
            (h[1][1] * rhs[0] - h[0][1] * rhs[1]) * inv_det,
            (h[0][0] * rhs[1] - h[1][0] * rhs[0]) * inv_det,
        ]
    }

    /// Tool-tip position x = [l1 c1 + L2 c12, l1 s1 + L2 s12], L2 = l2 + l0 (base frame).
    pub fn tip(&self) -> [f64; 2] {
        let [l1, l2] = self.params.theta_k();
        let an = &self.angles;
        [l1 * an.c1 + l2 * an.c12, l1 * an.s1 + l2 * an.s12]
    }

    /// Tool-tip velocity ẋ = J(q) q̇ (true, for recording only: no agent measures it).
    pub fn tip_velocity(&self) -> [f64; 2] {
        let [l1, l2] = self.params.theta_k();
        let (an, q_dot) = (&self.angles, self.state.q_dot);
        let w12 = q_dot[0] + q_dot[1];
        [
            -l1 * an.s1 * q_dot[0] - l2 * an.s12 * w12,
            l1 * an.c1 * q_dot[0] + l2 * an.c12 * w12,
        ]
    }

    /// Advances by `dt` under constant torque `tau`, with `substeps` classical RK4 steps.
    pub fn advance(&mut self, tau: [f64; 2], dt: f64, substeps: u32) {
        let h = dt / f64::from(substeps);
        let scale = |k: f64, y: [f64; 2]| [k * y[0], k * y[1]];
        let add = |x: [f64; 2], y: [f64; 2]| [x[0] + y[0], x[1] + y[1]];
        let JointState { mut q, mut q_dot } = self.state;
        let mut an = self.angles;
        for _ in 0..substeps {
            let k1q = q_dot;
            let k1v = self.acceleration_at(&an, q_dot, tau);
            let stage = |dq: [f64; 2], dv: [f64; 2]| {
                let v = add(q_dot, dv);
                (v, self.acceleration_at(&Angles::of(add(q, dq)), v, tau))
            };
            let (k2q, k2v) = stage(scale(h / 2.0, k1q), scale(h / 2.0, k1v));
            let (k3q, k3v) = stage(scale(h / 2.0, k2q), scale(h / 2.0, k2v));
            let (k4q, k4v) = stage(scale(h, k3q), scale(h, k3v));
            for d in 0..2 {
                q[d] += h / 6.0 * (k1q[d] + 2.0 * k2q[d] + 2.0 * k3q[d] + k4q[d]);
                q_dot[d] += h / 6.0 * (k1v[d] + 2.0 * k2v[d] + 2.0 * k3v[d] + k4v[d]);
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

    /// With τ = 0 the arm is conservative: RK4 (4 sub-steps per 1 ms) keeps the energy within
    /// 1e-9 J of its start over 10 s of free swinging (about 2 J of energy exchanged).
    #[test]
    fn free_plant_conserves_energy_under_rk4() {
        let mut p = Plant::new(ArmParams::PAPER, [-0.5, 2.3]);
        p.set_state(JointState {
            q: [-0.5, 2.3],
            q_dot: [1.0, -2.0],
        });
        let e0 = p.energy();
        let mut worst: f64 = 0.0;
        for _ in 0..10_000 {
            p.advance([0.0; 2], 1e-3, 4);
            worst = worst.max((p.energy() - e0).abs());
        }
        assert!(worst < 1e-9, "energy drift {worst:e} J");
    }

    /// Ḣ − 2C is skew-symmetric (property 8), with Ḣ by central differences along q̇.
    #[test]
    fn h_dot_minus_two_c_is_skew_symmetric() {
        let p = Plant::new(ArmParams::PAPER, [0.0; 2]);
        for &(q, v) in &[([0.3, 1.2], [0.7, -1.1]), ([-1.0, 2.5], [-2.0, 0.4])] {
            let eps = 1e-6;
            let hp = p.inertia([q[0] + eps * v[0], q[1] + eps * v[1]]);
            let hm = p.inertia([q[0] - eps * v[0], q[1] - eps * v[1]]);
            let c = p.coriolis(q, v);
            let n: Vec<f64> = (0..4)
                .map(|k| {
                    (hp[k / 2][k % 2] - hm[k / 2][k % 2]) / (2.0 * eps) - 2.0 * c[k / 2][k % 2]
                })
                .collect();
            assert!(n[0].abs() < 1e-8 && n[3].abs() < 1e-8, "diagonal {n:?}");
            assert!((n[1] + n[2]).abs() < 1e-8, "not skew: {n:?}");
        }
    }

    #[test]
    fn gravity_is_the_gradient_of_the_potential() {
        let p = Plant::new(ArmParams::PAPER, [0.0; 2]);
        let q = [0.4, -0.9];
        let eps = 1e-6;
        let g = p.gravity(q);
        for d in 0..2 {
            let mut qp = q;
            let mut qm = q;
            qp[d] += eps;
            qm[d] -= eps;
            let fd = (p.potential(qp) - p.potential(qm)) / (2.0 * eps);
            assert!((fd - g[d]).abs() < 1e-7);
        }
    }
}
