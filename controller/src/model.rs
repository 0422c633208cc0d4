//! Linear parameterizations of an arm (docs/SPEC.md §2): Ĵ q̇ = Y_k θ̂k (eq. 6, 10) and
//! H ξ̈ + C ξ̇ + g = Y_d θd (eq. 9), and the two-link planar arm with a tool.

use crate::{lit, Real};
use nalgebra::{Matrix2, SMatrix, Vector2};

/// The regressors and estimated Jacobian of an arm with `P` dynamic parameters and two
/// kinematic parameters, in a 2-D joint and task space.
pub trait ArmModel<F: Real, const P: usize> {
    /// The trigonometry of one configuration q, computed once per tick and shared by all terms.
    type Pose: Copy;

    /// The pose at joint angles `q` (rad).
    fn pose(&self, q: &Vector2<F>) -> Self::Pose;

    /// Ĵ(q, θ̂k), the Jacobian under the kinematic estimate (eq. 10).
    fn jacobian(&self, pose: &Self::Pose, theta_k: &Vector2<F>) -> Matrix2<F>;

    /// Ĵ̇ = ∂Ĵ/∂q q̇ + ∂Ĵ/∂θ̂k θ̂̇k, analytic (eq. 15).
    fn jacobian_dot(
        &self,
        pose: &Self::Pose,
        q_dot: &Vector2<F>,
        theta_k: &Vector2<F>,
        theta_k_dot: &Vector2<F>,
    ) -> Matrix2<F>;

    /// Y_k(q, q̇) with Y_k θk = J(q) q̇ (eq. 6).
    fn kinematic_regressor(&self, pose: &Self::Pose, q_dot: &Vector2<F>) -> Matrix2<F>;

    /// Y_d(q, q̇, ξ̇, ξ̈) with Y_d θd = H(q) ξ̈ + C(q, q̇) ξ̇ + g(q) (eq. 9).
    fn dynamic_regressor(
        &self,
        pose: &Self::Pose,
        q_dot: &Vector2<F>,
        xi_dot: &Vector2<F>,
        xi_ddot: &Vector2<F>,
    ) -> SMatrix<F, 2, P>;
}

/// The geometry of a planar two-link arm with rod links (I = m l²/12 about the centre of
/// mass) and gravity along −Y. The tool's length only enters the kinematic parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TwoLink<F> {
    /// Link 1 length l1, m.
    pub l1: F,
    /// Link 2 length l2 (without the tool), m.
    pub l2: F,
    /// Joint 1 to centre of mass of link 1, m.
    pub lc1: F,
    /// Joint 2 to centre of mass of link 2, m.
    pub lc2: F,
    /// Gravitational acceleration g, m/s² (0 for a horizontal arm).
    pub g: F,
}

impl TwoLink<f64> {
    /// The same geometry in float type `G` (rounded for `f32`).
    pub fn cast<G: Real>(&self) -> TwoLink<G> {
        let c = lit::<G>;
        TwoLink {
            l1: c(self.l1),
            l2: c(self.l2),
            lc1: c(self.lc1),
            lc2: c(self.lc2),
            g: c(self.g),
        }
    }
}

impl<F: Real> TwoLink<F> {
    /// The five standard parameters a1..a5 (docs/SPEC.md §1) of link masses `m1`, `m2` (kg).
    pub fn standard_parameters(&self, m1: F, m2: F) -> [F; 5] {
        let p = self.mass_map();
        core::array::from_fn(|r| p[(r, 0)] * m1 + p[(r, 1)] * m2)
    }

    /// P with a = P θd for θd = (m1, m2): each column is ∂a/∂m_k.
    fn mass_map(&self) -> SMatrix<F, 5, 2> {
        let twelfth: F = lit(1.0 / 12.0);
        let (l1, l2, lc1, lc2, g) = (self.l1, self.l2, self.lc1, self.lc2, self.g);
        SMatrix::<F, 5, 2>::new(
            lc1 * lc1 + twelfth * l1 * l1,
            l1 * l1 + lc2 * lc2 + twelfth * l2 * l2,
            F::zero(),
            l1 * lc2,
            F::zero(),
            lc2 * lc2 + twelfth * l2 * l2,
            lc1 * g,
            l1 * g,
            F::zero(),
            lc2 * g,
        )
    }

    /// Y5 with Y5 a = H ξ̈ + C ξ̇ + g for a = a1..a5 (C in Christoffel form, docs/SPEC.md §1).
    #[inline]
    fn regressor5(
        &self,
        p: &Trig<F>,
        q_dot: &Vector2<F>,
        xi_dot: &Vector2<F>,
        xi_ddot: &Vector2<F>,
    ) -> SMatrix<F, 2, 5> {
        let (a1, a2) = (xi_ddot.x, xi_ddot.y);
        let (v1, v2) = (xi_dot.x, xi_dot.y);
        let (w1, w2) = (q_dot.x, q_dot.y);
        let two: F = lit(2.0);
        let coriolis1 = -p.s2 * (w2 * v1 + (w1 + w2) * v2);
        SMatrix::<F, 2, 5>::new(
            a1,
            p.c2 * (two * a1 + a2) + coriolis1,
            a2,
            p.c1,
            p.c12,
            F::zero(),
            p.c2 * a1 + p.s2 * w1 * v1,
            a1 + a2,
            F::zero(),
            p.c12,
        )
    }
}

/// sin and cos of q1, q2 and q1 + q2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trig<F> {
    s1: F,
    c1: F,
    s2: F,
    c2: F,
    s12: F,
    c12: F,
}

impl<F: Real> Trig<F> {
    #[inline]
    fn new(q: &Vector2<F>) -> Self {
        let (s1, c1) = q.x.sincos();
        let (s2, c2) = q.y.sincos();
        // Angle addition saves a third sin_cos; it agrees with sin_cos(q1 + q2) to rounding.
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

/// Kinematic terms shared by every two-link parameterization; `θk = (l1, l2 + l0)`.
impl<F: Real> TwoLink<F> {
    #[inline]
    fn jacobian_at(p: &Trig<F>, th: &Vector2<F>) -> Matrix2<F> {
        Matrix2::new(
            -th.x * p.s1 - th.y * p.s12,
            -th.y * p.s12,
            th.x * p.c1 + th.y * p.c12,
            th.y * p.c12,
        )
    }

    #[inline]
    fn jacobian_dot_at(
        p: &Trig<F>,
        qd: &Vector2<F>,
        th: &Vector2<F>,
        th_dot: &Vector2<F>,
    ) -> Matrix2<F> {
        let w12 = qd.x + qd.y;
        // ∂Ĵ/∂q q̇ ...
        let by_q = Matrix2::new(
            -th.x * p.c1 * qd.x - th.y * p.c12 * w12,
            -th.y * p.c12 * w12,
            -th.x * p.s1 * qd.x - th.y * p.s12 * w12,
            -th.y * p.s12 * w12,
        );
        // ... plus ∂Ĵ/∂θ̂k θ̂̇k, which is Ĵ evaluated at θ̂̇k because Ĵ is linear in θ̂k.
        by_q + Self::jacobian_at(p, th_dot)
    }

    #[inline]
    fn kinematic_regressor_at(p: &Trig<F>, qd: &Vector2<F>) -> Matrix2<F> {
        let w12 = qd.x + qd.y;
        Matrix2::new(-p.s1 * qd.x, -p.s12 * w12, p.c1 * qd.x, p.c12 * w12)
    }
}

/// Implements the kinematic half of [`ArmModel`] for a parameterization wrapping [`TwoLink`].
macro_rules! two_link_kinematics {
    () => {
        type Pose = Trig<F>;

        #[inline]
        fn pose(&self, q: &Vector2<F>) -> Trig<F> {
            Trig::new(q)
        }

        #[inline]
        fn jacobian(&self, pose: &Trig<F>, theta_k: &Vector2<F>) -> Matrix2<F> {
            TwoLink::jacobian_at(pose, theta_k)
        }

        #[inline]
        fn jacobian_dot(
            &self,
            pose: &Trig<F>,
            q_dot: &Vector2<F>,
            theta_k: &Vector2<F>,
            theta_k_dot: &Vector2<F>,
        ) -> Matrix2<F> {
            TwoLink::jacobian_dot_at(pose, q_dot, theta_k, theta_k_dot)
        }

        #[inline]
        fn kinematic_regressor(&self, pose: &Trig<F>, q_dot: &Vector2<F>) -> Matrix2<F> {
            TwoLink::kinematic_regressor_at(pose, q_dot)
        }
    };
}

/// The `masses` parameterization: θd = (m1, m2), geometry and rod inertias known; Y_d = Y5 P.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Masses<F> {
    arm: TwoLink<F>,
    map: SMatrix<F, 5, 2>,
}

impl<F: Real> Masses<F> {
    /// The geometry it was built on.
    pub fn arm(&self) -> &TwoLink<F> {
        &self.arm
    }

    /// `masses` on the given geometry.
    pub fn new(arm: TwoLink<F>) -> Self {
        Self {
            map: arm.mass_map(),
            arm,
        }
    }
}

impl<F: Real> ArmModel<F, 2> for Masses<F> {
    two_link_kinematics!();

    #[inline]
    fn dynamic_regressor(
        &self,
        pose: &Trig<F>,
        q_dot: &Vector2<F>,
        xi_dot: &Vector2<F>,
        xi_ddot: &Vector2<F>,
    ) -> SMatrix<F, 2, 2> {
        self.arm.regressor5(pose, q_dot, xi_dot, xi_ddot) * self.map
    }
}

/// The `standard` parameterization with gravity: θd = (a1, …, a5); Y_d = Y5.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Standard<F> {
    arm: TwoLink<F>,
}

impl<F: Real> Standard<F> {
    /// `standard` on the given geometry; a4 and a5 carry the gravity, so only the regressor's
    /// shape (not `arm.g`) is used.
    pub fn new(arm: TwoLink<F>) -> Self {
        Self { arm }
    }
}

impl<F: Real> ArmModel<F, 5> for Standard<F> {
    two_link_kinematics!();

    #[inline]
    fn dynamic_regressor(
        &self,
        pose: &Trig<F>,
        q_dot: &Vector2<F>,
        xi_dot: &Vector2<F>,
        xi_ddot: &Vector2<F>,
    ) -> SMatrix<F, 2, 5> {
        self.arm.regressor5(pose, q_dot, xi_dot, xi_ddot)
    }
}

/// The `standard` parameterization of a horizontal arm (g = 0): θd = (a1, a2, a3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StandardNoGravity<F> {
    arm: TwoLink<F>,
}

impl<F: Real> StandardNoGravity<F> {
    /// `standard` without the gravity columns.
    pub fn new(arm: TwoLink<F>) -> Self {
        Self { arm }
    }
}

impl<F: Real> ArmModel<F, 3> for StandardNoGravity<F> {
    two_link_kinematics!();

    #[inline]
    fn dynamic_regressor(
        &self,
        pose: &Trig<F>,
        q_dot: &Vector2<F>,
        xi_dot: &Vector2<F>,
        xi_ddot: &Vector2<F>,
    ) -> SMatrix<F, 2, 3> {
        self.arm
            .regressor5(pose, q_dot, xi_dot, xi_ddot)
            .fixed_columns::<3>(0)
            .into_owned()
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn paper_masses_give_the_standard_parameters_of_spec_1() {
        let a = crate::fixtures::arm().standard_parameters(0.5, 0.5);
        let i = 0.5 / 12.0;
        let expect = [
            0.5 * 0.25 + i + 0.5 * (1.0 + 0.25) + i,
            0.5 * 0.5,
            0.5 * 0.25 + i,
            (0.5 * 0.5 + 0.5) * 9.81,
            0.5 * 0.5 * 9.81,
        ];
        for (x, e) in a.iter().zip(expect) {
            assert!((x - e).abs() < 1e-15, "{a:?} vs {expect:?}");
        }
    }
}

#[cfg(test)]
mod derivative_tests {
    use super::*;

    fn arm() -> Masses<f64> {
        Masses::new(crate::fixtures::arm())
    }

    /// Ĵ̇ equals d/dt Ĵ(q(t), θ̂k(t)) along q = q0 + t q̇, θ̂k = θ0 + t θ̂̇k (central differences).
    #[test]
    fn jacobian_dot_matches_finite_differences() {
        let m = arm();
        let (q0, qd) = (Vector2::new(-0.4, 2.2), Vector2::new(0.7, -1.3));
        let (th0, thd) = (Vector2::new(1.8, 2.4), Vector2::new(-0.3, 0.9));
        let eps = 1e-6;
        let j = |t: f64| m.jacobian(&m.pose(&(q0 + qd * t)), &(th0 + thd * t));
        let fd = (j(eps) - j(-eps)) / (2.0 * eps);
        let analytic = m.jacobian_dot(&m.pose(&q0), &qd, &th0, &thd);
        assert!(
            (fd - analytic).norm() < 1e-8,
            "fd {fd} vs analytic {analytic}"
        );
    }

    /// Eq. 10: Ĵ(q, θ̂k) q̇ = Y_k(q, q̇) θ̂k for any θ̂k.
    #[test]
    fn kinematic_regressor_reproduces_the_estimated_jacobian() {
        let m = arm();
        let p = m.pose(&Vector2::new(0.3, -1.1));
        let (qd, th) = (Vector2::new(-0.5, 2.0), Vector2::new(2.7, 1.3));
        let lhs = m.jacobian(&p, &th) * qd;
        let rhs = m.kinematic_regressor(&p, &qd) * th;
        assert!((lhs - rhs).norm() < 1e-14);
    }

    /// The angle-addition shortcut for q1 + q2 agrees with direct evaluation.
    #[test]
    fn pose_trigonometry_matches_direct_evaluation() {
        let q = Vector2::<f64>::new(1.234, -2.5);
        let p = Trig::new(&q);
        assert!(libm::fabs(p.s12 - libm::sin(q.x + q.y)) < 1e-15);
        assert!(libm::fabs(p.c12 - libm::cos(q.x + q.y)) < 1e-15);
    }

    /// The `standard` regressor without gravity is the gravity regressor's first three columns.
    #[test]
    fn no_gravity_regressor_drops_the_gravity_columns() {
        let arm = crate::fixtures::arm();
        let (s, z) = (Standard::new(arm), StandardNoGravity::new(arm));
        let p = s.pose(&Vector2::new(0.2, 0.9));
        let v = [
            Vector2::new(0.1, -0.4),
            Vector2::new(1.0, 0.5),
            Vector2::new(-2.0, 3.0),
        ];
        let full = s.dynamic_regressor(&p, &v[0], &v[1], &v[2]);
        let part = z.dynamic_regressor(&p, &v[0], &v[1], &v[2]);
        assert_eq!(full.fixed_columns::<3>(0).into_owned(), part);
    }
}
