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

/// A desired trajectory known to every agent, evaluated analytically at a tick.
pub trait Trajectory<F: Real> {
    /// x_d, ẋ_d, ẍ_d at tick `tick` (t = tick · h).
    fn at_tick(&self, tick: u64) -> Reference<F>;
}

/// A circle x_d = c + r (sin(φ + ωt), cos(φ + ωt)) (the paper's is in `scenarios/paper.toml`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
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

impl Circle<f64> {
    /// The same circle in float type `G` (rounded for `f32`).
    pub fn cast<G: Real>(&self) -> Circle<G> {
        let c = crate::lit::<G>;
        Circle {
            centre: self.centre.map(c),
            radius: c(self.radius),
            phase: c(self.phase),
            omega: c(self.omega),
        }
    }

    /// This circle in float type `G` for an agent of period `period` (s).
    pub fn ticked_as<G: Real>(&self, period: f64) -> Ticked<G> {
        let turns = |angle: f64| {
            let f = angle / core::f64::consts::TAU;
            // 2^64 counts to a turn: the fraction's 53 bits, placed at the top.
            ((f - libm::floor(f)) * 18_446_744_073_709_551_616.0) as u64
        };
        Ticked {
            circle: self.cast(),
            period: crate::lit(period),
            turn0: turns(self.phase),
            turns_per_tick: turns(self.omega * period),
        }
    }
}

impl<F: Real> Circle<F> {
    /// x_d, ẋ_d, ẍ_d at time `t` (s): the host's view, in f64 time.
    #[inline]
    pub fn at(&self, t: F) -> Reference<F> {
        self.at_angle((self.phase + self.omega * t).sincos())
    }

    /// The point, velocity and acceleration at the angle whose (sin, cos) is `(s, c)`.
    #[inline]
    fn at_angle(&self, (s, c): (F, F)) -> Reference<F> {
        let (r, w) = (self.radius, self.omega);
        Reference {
            x: Vector2::new(self.centre[0] + r * s, self.centre[1] + r * c),
            v: Vector2::new(r * w * c, -r * w * s),
            a: Vector2::new(-r * w * w * s, -r * w * w * c),
        }
    }
}

/// A [`Circle`] as an agent evaluates it: at tick k, not at a float time. f64 computes the angle
/// φ + ω·(k·h) in float time, as the host does; f32 from a fixed-point count of turns (2^64 to a
/// turn), which holds every bit of the phase however long the controller runs
/// ([`Real::sincos_at`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Ticked<F> {
    /// The circle.
    pub circle: Circle<F>,
    /// The controller period h, s.
    pub period: F,
    /// φ in turns, 2^64 to a turn (computed in f64, once).
    pub turn0: u64,
    /// ω·h in turns per tick, likewise.
    pub turns_per_tick: u64,
}

impl<F> Ticked<F> {
    /// The angle at tick `tick` in turns (wrapping: whole turns drop out).
    #[inline]
    pub fn turn_at(&self, tick: u64) -> u64 {
        self.turn0
            .wrapping_add(self.turns_per_tick.wrapping_mul(tick))
    }
}

impl<F: Real> Trajectory<F> for Ticked<F> {
    #[inline]
    fn at_tick(&self, tick: u64) -> Reference<F> {
        self.circle.at_angle(F::sincos_at(self, tick))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle() -> Circle<f64> {
        crate::fixtures::circle()
    }

    #[test]
    fn f64_at_a_tick_is_the_host_s_float_time_bit_for_bit() {
        let c = circle();
        let t = c.ticked_as::<f64>(1e-3);
        for k in [0u64, 1, 999, 20_000, 86_400_000] {
            assert_eq!(t.at_tick(k), c.at(k as f64 * 1e-3), "tick {k}");
        }
    }

    #[test]
    fn the_f32_phase_stays_accurate_over_a_day_and_a_year_of_ticks() {
        let c = circle();
        let t = c.ticked_as::<f32>(1e-3);
        // Seconds 0..10 of each day over a year: the f64 reference in float time is good to
        // 1e-9 rad there.
        let mut worst = 0.0f64;
        for day in [0u64, 1, 7, 365] {
            for k in (0..10_000u64).map(|i| day * 86_400_000 + i * 37) {
                let (got, want) = (t.at_tick(k), c.at(k as f64 * 1e-3));
                let d = (got.x.x as f64 - want.x.x)
                    .abs()
                    .max((got.x.y as f64 - want.x.y).abs())
                    .max((got.v.x as f64 - want.v.x).abs() / c.omega);
                worst = worst.max(d);
            }
        }
        // 2.5 ulp of the unit circle times the radius, plus the f32 rounding of c and r.
        assert!(worst < 2e-7, "worst deviation {worst} m");
    }
}
