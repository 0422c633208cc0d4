//! The common desired task-space trajectory x_d(t) that every agent tracks.

use crate::Real;
use nalgebra::Vector2;

/// x_d and its first two time derivatives at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference<F: Real> {
    /// x_d, m.
    pub x: Vector2<F>,
    /// ẋ_d, m/s.
    pub v: Vector2<F>,
    /// ẍ_d, m/s².
    pub a: Vector2<F>,
}

/// A desired trajectory known to every agent, evaluated analytically.
pub trait Trajectory<F: Real> {
    /// x_d, ẋ_d, ẍ_d at time `t` (s).
    fn at(&self, t: F) -> Reference<F>;
}

/// A circle x_d = c + r (sin(φ + ωt), cos(φ + ωt)); the paper's (section 5) is
/// c = (0.5, 0.5), r = 0.1, φ = 0.54, ω = 3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Circle<F> {
    /// Centre c, m.
    pub centre: [F; 2],
    /// Radius r, m.
    pub radius: F,
    /// Phase φ, rad.
    pub phase: F,
    /// Angular rate ω, rad/s.
    pub omega: F,
}

impl<F: Real> Circle<F> {
    /// The paper's circle.
    pub fn paper() -> Self {
        Self {
            centre: [crate::lit(0.5), crate::lit(0.5)],
            radius: crate::lit(0.1),
            phase: crate::lit(0.54),
            omega: crate::lit(3.0),
        }
    }
}

impl<F: Real> Trajectory<F> for Circle<F> {
    #[inline]
    fn at(&self, t: F) -> Reference<F> {
        let (s, c) = (self.phase + self.omega * t).sincos();
        let (r, w) = (self.radius, self.omega);
        Reference {
            x: Vector2::new(self.centre[0] + r * s, self.centre[1] + r * c),
            v: Vector2::new(r * w * c, -r * w * s),
            a: Vector2::new(-r * w * w * s, -r * w * w * c),
        }
    }
}
