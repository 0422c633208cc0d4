//! The control law of docs/SPEC.md §3 as pure functions, one per equation, and [`evaluate`], which
//! computes every derivative of one tick from that tick's inputs (docs/SPEC.md §4: all from the state
//! at t_k). Nothing here keeps state or allocates.

use crate::gains::Gains;
use crate::model::ArmModel;
use crate::trajectory::Reference;
use crate::Real;
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

/// How the neighbour term of the reference acceleration (15) is formed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum Form {
    /// As printed: D_j = Δx̂̇_j(t − d_ij). The paper scenario's form.
    Literal,
    /// The true derivative of (14): D_j = (1 − ḋ_ij) Δx̂̇_j(t − d_ij).
    ChainRule,
}

/// One neighbour j's term in (14) and (15), as delivered at this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coupling<F: Real> {
    /// Edge weight w_ij > 0.
    pub w: F,
    /// γ_ij,1 = 1 − d̄_ij / 2.
    pub gamma1: F,
    /// γ_ij,2 = 1 − d̄_ij.
    pub gamma2: F,
    /// Δx̂_j(t − d_ij).
    pub dxh: Vector2<F>,
    /// Δx̂̇_j(t − d_ij).
    pub dxh_dot: Vector2<F>,
    /// ḋ_ij (used by [`Form::ChainRule`] only).
    pub d_dot: F,
}

impl<F: Real> Coupling<F> {
    /// Its term of the sum in (14): w_ij [γ_ij,1 Δx̂_i − γ_ij,2 Δx̂_j(t − d_ij)].
    #[inline]
    pub fn velocity_term(&self, dxh: &Vector2<F>) -> Vector2<F> {
        (dxh * self.gamma1 - self.dxh * self.gamma2) * self.w
    }

    /// Its term of the sum in (15): w_ij [γ_ij,1 Δx̂̇_i − γ_ij,2 D_j], D_j per [`Form`].
    #[inline]
    pub fn acceleration_term(&self, form: Form, dxh_dot: &Vector2<F>) -> Vector2<F> {
        let delayed = match form {
            Form::Literal => self.dxh_dot,
            Form::ChainRule => self.dxh_dot * (F::one() - self.d_dot),
        };
        (dxh_dot * self.gamma1 - delayed * self.gamma2) * self.w
    }
}

/// The coupling sums of (14) and (15) over an agent's neighbours, for its own Δx̂_i and Δx̂̇_i;
/// added up term by term in link order (so a loop that adds as it goes gives the same bits).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CouplingSums<F: Real> {
    /// Σ_j w_ij [γ_ij,1 Δx̂_i − γ_ij,2 Δx̂_j].
    pub velocity: Vector2<F>,
    /// Σ_j w_ij [γ_ij,1 Δx̂̇_i − γ_ij,2 D_j].
    pub acceleration: Vector2<F>,
}

impl<F: Real> CouplingSums<F> {
    /// No neighbour yet.
    pub fn zero() -> Self {
        Self {
            velocity: Vector2::zeros(),
            acceleration: Vector2::zeros(),
        }
    }

    /// Adds neighbour `c`'s terms.
    #[inline]
    pub fn add(&mut self, c: &Coupling<F>, form: Form, dxh: &Vector2<F>, dxh_dot: &Vector2<F>) {
        self.velocity += c.velocity_term(dxh);
        self.acceleration += c.acceleration_term(form, dxh_dot);
    }

    /// The sums over `neighbours`.
    pub fn of(
        neighbours: &[Coupling<F>],
        form: Form,
        dxh: &Vector2<F>,
        dxh_dot: &Vector2<F>,
    ) -> Self {
        let mut sums = Self::zero();
        for c in neighbours {
            sums.add(c, form, dxh, dxh_dot);
        }
        sums
    }
}

/// What [`evaluate`] needs besides the model, gains and neighbours.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Input<F: Real, const P: usize> {
    /// Joint angles q.
    pub q: Vector2<F>,
    /// Joint rates q̇.
    pub q_dot: Vector2<F>,
    /// Measured task position x.
    pub x: Vector2<F>,
    /// Desired trajectory at this tick.
    pub reference: Reference<F>,
    /// Observer state x̂.
    pub xh: Vector2<F>,
    /// Kinematic estimate θ̂k.
    pub theta_k: Vector2<F>,
    /// Dynamic estimate θ̂d.
    pub theta_d: SVector<F, P>,
}

/// Every quantity of one tick, named as in the paper (and the golden vectors).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation<F: Real, const P: usize> {
    /// Tracking error Δx = x − x_d.
    pub dx: Vector2<F>,
    /// Observation error Δ̃x = x̂ − x.
    pub obs_err: Vector2<F>,
    /// Estimated tracking error Δx̂ = x̂ − x_d.
    pub dxh: Vector2<F>,
    /// Ĵ(q, θ̂k).
    pub j_hat: Matrix2<F>,
    /// Y_k(q, q̇).
    pub y_k: Matrix2<F>,
    /// θ̂̇k (23).
    pub theta_k_dot: Vector2<F>,
    /// x̂̇ (11).
    pub xh_dot: Vector2<F>,
    /// Δx̂̇ = x̂̇ − ẋ_d.
    pub dxh_dot: Vector2<F>,
    /// ẋ_r (14).
    pub xr_dot: Vector2<F>,
    /// ẍ_r (15).
    pub xr_ddot: Vector2<F>,
    /// q̇_r = Ĵ⁻¹ ẋ_r (14).
    pub qr_dot: Vector2<F>,
    /// Ĵ̇.
    pub j_hat_dot: Matrix2<F>,
    /// q̈_r = Ĵ⁻¹ (ẍ_r − Ĵ̇ q̇_r) (15).
    pub qr_ddot: Vector2<F>,
    /// S = q̇ − q̇_r (16).
    pub s: Vector2<F>,
    /// Y_d(q, q̇, q̇_r, q̈_r).
    pub y_d: SMatrix<F, 2, P>,
    /// τ (20).
    pub tau: Vector2<F>,
    /// θ̂̇d (22).
    pub theta_d_dot: SVector<F, P>,
}

/// Ĵ is too close to singular to invert: |det Ĵ| ≤ the agent's bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SingularJacobian {
    /// det Ĵ at this tick.
    pub det: f64,
}

impl core::fmt::Display for SingularJacobian {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "estimated Jacobian is singular (det {})", self.det)
    }
}

impl core::error::Error for SingularJacobian {}

/// Task-space velocity observer, eq. 11:
/// x̂̇ = (I + Kα) Ĵ q̇ + (β Kα − α I) Δ̃x − Kα ẋ_d + 2 β Kα Δx.
#[inline]
pub fn observer<F: Real>(
    g: &Gains<F>,
    j_hat_q_dot: &Vector2<F>,
    obs_err: &Vector2<F>,
    xd_dot: &Vector2<F>,
    dx: &Vector2<F>,
) -> Vector2<F> {
    let ka = g.k_alpha();
    let one = F::one();
    j_hat_q_dot * (one + ka) + obs_err * (g.beta * ka - g.alpha) - xd_dot * ka
        + dx * ((g.beta + g.beta) * ka)
}

/// Kinematic adaptation, eq. 23: θ̂̇k = Γk⁻¹ Y_kᵀ (K2 Δx − K3 Δ̃x).
#[inline]
pub fn adapt_kinematics<F: Real>(
    g: &Gains<F>,
    y_k: &Matrix2<F>,
    dx: &Vector2<F>,
    obs_err: &Vector2<F>,
) -> Vector2<F> {
    // One division, then products: divisions are the slowest arithmetic in the step.
    y_k.tr_mul(&(dx * g.k2 - obs_err * g.k3)) * (F::one() / g.gamma_k)
}

/// Reference task velocity, eq. 14:
/// ẋ_r = ẋ_d − β Δx̂_i − Σ_j w_ij [γ_ij,1 Δx̂_i − γ_ij,2 Δx̂_j(t − d_ij)], the sum given
/// ([`CouplingSums::velocity`]).
#[inline]
pub fn reference_velocity<F: Real>(
    g: &Gains<F>,
    xd_dot: &Vector2<F>,
    dxh: &Vector2<F>,
    coupling: &Vector2<F>,
) -> Vector2<F> {
    xd_dot - dxh * g.beta - coupling
}

/// The delay-rate-dependent coupling gains of eq. 14 for an edge whose delay rate is bounded by
/// d̄ ∈ [0, 1]: (γ1, γ2) = (1 − d̄/2, 1 − d̄).
#[inline]
pub fn coupling_gains<F: Real>(dbar: F) -> (F, F) {
    (F::one() - dbar / crate::lit(2.0), F::one() - dbar)
}

/// Reference task acceleration, eq. 15:
/// ẍ_r = ẍ_d − β Δx̂̇_i − Σ_j w_ij [γ_ij,1 Δx̂̇_i − γ_ij,2 D_j], D_j per [`Form`], the sum given
/// ([`CouplingSums::acceleration`]).
#[inline]
pub fn reference_acceleration<F: Real>(
    g: &Gains<F>,
    xd_ddot: &Vector2<F>,
    dxh_dot: &Vector2<F>,
    coupling: &Vector2<F>,
) -> Vector2<F> {
    xd_ddot - dxh_dot * g.beta - coupling
}

/// Sliding vector, eq. 16: S = q̇ − q̇_r.
#[inline]
pub fn sliding_vector<F: Real>(q_dot: &Vector2<F>, qr_dot: &Vector2<F>) -> Vector2<F> {
    q_dot - qr_dot
}

/// Torque, eq. 20: τ = Y_d(q, q̇, q̇_r, q̈_r) θ̂d − K1 S − Ĵᵀ K2 Δx̂.
#[inline]
pub fn torque<F: Real, const P: usize>(
    g: &Gains<F>,
    y_d: &SMatrix<F, 2, P>,
    theta_d: &SVector<F, P>,
    s: &Vector2<F>,
    j_hat: &Matrix2<F>,
    dxh: &Vector2<F>,
) -> Vector2<F> {
    y_d * theta_d - s * g.k1 - j_hat.tr_mul(dxh) * g.k2
}

/// Dynamic adaptation, eq. 22: θ̂̇d = −Γd⁻¹ Y_dᵀ S.
#[inline]
pub fn adapt_dynamics<F: Real, const P: usize>(
    g: &Gains<F>,
    y_d: &SMatrix<F, 2, P>,
    s: &Vector2<F>,
) -> SVector<F, P> {
    y_d.tr_mul(s) * (-F::one() / g.gamma_d)
}

/// Ĵ⁻¹, or the determinant when |det Ĵ| ≤ `min_det`.
#[inline]
fn invert<F: Real>(j: &Matrix2<F>, min_det: F) -> Result<Matrix2<F>, SingularJacobian> {
    let det = j.m11 * j.m22 - j.m12 * j.m21;
    if det.abs() > min_det {
        let inv = F::one() / det;
        Ok(Matrix2::new(
            j.m22 * inv,
            -j.m12 * inv,
            -j.m21 * inv,
            j.m11 * inv,
        ))
    } else {
        Err(SingularJacobian {
            det: nalgebra::try_convert(det).unwrap_or(f64::NAN),
        })
    }
}

/// All derivatives of docs/SPEC.md §3 at one tick, in the order the equations feed each other:
/// errors → Ĵ, Y_k → (23), (11) → (14), (15) → Ĵ̇ → q̇_r, q̈_r → (16) → Y_d → (20), (22).
pub fn evaluate<F: Real, M: ArmModel<F, P>, const P: usize>(
    model: &M,
    g: &Gains<F>,
    form: Form,
    min_det: F,
    input: &Input<F, P>,
    neighbours: &[Coupling<F>],
) -> Result<Evaluation<F, P>, SingularJacobian> {
    evaluate_with(model, g, min_det, input, |dxh, dxh_dot| {
        Ok(CouplingSums::of(neighbours, form, dxh, dxh_dot))
    })
}

/// [`evaluate`], with the coupling sums of (14)–(15) from `couple`, given the agent's own Δx̂_i
/// and Δx̂̇_i: the agent adds its neighbours' terms up while it checks their samples, with no
/// list of couplings in between.
#[inline(always)]
pub fn evaluate_with<F: Real, M: ArmModel<F, P>, const P: usize, E: From<SingularJacobian>>(
    model: &M,
    g: &Gains<F>,
    min_det: F,
    input: &Input<F, P>,
    couple: impl FnOnce(&Vector2<F>, &Vector2<F>) -> Result<CouplingSums<F>, E>,
) -> Result<Evaluation<F, P>, E> {
    let r = &input.reference;
    let dx = input.x - r.x;
    let obs_err = input.xh - input.x;
    let dxh = input.xh - r.x;

    let pose = model.pose(&input.q);
    let j_hat = model.jacobian(&pose, &input.theta_k);
    let y_k = model.kinematic_regressor(&pose, &input.q_dot);
    let theta_k_dot = adapt_kinematics(g, &y_k, &dx, &obs_err);

    // Ĵ q̇ = Y_k θ̂k (eq. 10).
    let xh_dot = observer(g, &(j_hat * input.q_dot), &obs_err, &r.v, &dx);
    let dxh_dot = xh_dot - r.v;

    let sums = couple(&dxh, &dxh_dot)?;
    let xr_dot = reference_velocity(g, &r.v, &dxh, &sums.velocity);
    let xr_ddot = reference_acceleration(g, &r.a, &dxh_dot, &sums.acceleration);

    let j_inv = invert(&j_hat, min_det)?;
    let j_hat_dot = model.jacobian_dot(&pose, &input.q_dot, &input.theta_k, &theta_k_dot);
    let qr_dot = j_inv * xr_dot;
    let qr_ddot = j_inv * (xr_ddot - j_hat_dot * qr_dot);

    let s = sliding_vector(&input.q_dot, &qr_dot);
    let y_d = model.dynamic_regressor(&pose, &input.q_dot, &qr_dot, &qr_ddot);
    let tau = torque(g, &y_d, &input.theta_d, &s, &j_hat, &dxh);
    let theta_d_dot = adapt_dynamics(g, &y_d, &s);

    Ok(Evaluation {
        dx,
        obs_err,
        dxh,
        j_hat,
        y_k,
        theta_k_dot,
        xh_dot,
        dxh_dot,
        xr_dot,
        xr_ddot,
        qr_dot,
        j_hat_dot,
        qr_ddot,
        s,
        y_d,
        tau,
        theta_d_dot,
    })
}
