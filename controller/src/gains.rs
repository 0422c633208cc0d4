//! Controller gains (SPEC §3). The paper uses multiples of the identity, so each matrix gain is
//! one positive scalar here.

use crate::Real;

/// The gains of one agent. Invariant (checked by [`Gains::validate`] at agent construction):
/// every field is finite and strictly positive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains<F> {
    /// K1 (torque damping on S), eq. 20.
    pub k1: F,
    /// K2 (task-space stiffness), eq. 11, 20, 23.
    pub k2: F,
    /// K3 (observer-error weight), eq. 11, 23.
    pub k3: F,
    /// Γd, dynamic adaptation (appears inverted), eq. 22.
    pub gamma_d: F,
    /// Γk, kinematic adaptation (appears inverted), eq. 23.
    pub gamma_k: F,
    /// α, observer-error decay, eq. 11.
    pub alpha: F,
    /// β, tracking-error weight, eq. 11, 14.
    pub beta: F,
}

impl<F: Real> Gains<F> {
    /// The paper's gains (section 5): K1 = 1.35, K2 = 0.75, K3 = 55, Γd = 0.1, Γk = 1, α = 17, β = 8.
    pub fn paper() -> Self {
        Self {
            k1: crate::lit(1.35),
            k2: crate::lit(0.75),
            k3: crate::lit(55.0),
            gamma_d: crate::lit(0.1),
            gamma_k: crate::lit(1.0),
            alpha: crate::lit(17.0),
            beta: crate::lit(8.0),
        }
    }

    /// Kα = K3⁻¹ K2 (eq. 11).
    #[inline]
    pub fn k_alpha(&self) -> F {
        self.k2 / self.k3
    }

    /// The name of the first gain that is not finite and positive, if any.
    pub fn validate(&self) -> Result<(), &'static str> {
        let named = [
            ("k1", self.k1),
            ("k2", self.k2),
            ("k3", self.k3),
            ("gamma_d", self.gamma_d),
            ("gamma_k", self.gamma_k),
            ("alpha", self.alpha),
            ("beta", self.beta),
        ];
        match named
            .iter()
            .find(|(_, v)| !(v.is_finite() && *v > F::zero()))
        {
            Some((name, _)) => Err(name),
            None => Ok(()),
        }
    }
}
