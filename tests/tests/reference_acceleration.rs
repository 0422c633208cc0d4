//! The `chain-rule` form of (15) makes q̈_r the time derivative of q̇_r (14); the `literal`
//! form as printed does not when the delay varies (docs/SPEC.md §8).
//!
//! Along analytic joint motion q(t), analytic neighbour signals Δx̂_j(s) and delays d_j(t), the
//! agent's own states x̂, θ̂k follow their laws (11), (23) (integrated by fine RK4); q̇_r(t) is
//! then differenced and compared with q̈_r.

use controller::law::{evaluate, Coupling, Evaluation, Form, Input};
use controller::nalgebra::{SVector, Vector2};
use controller::Masses;

type V = Vector2<f64>;

fn q_of(t: f64) -> (V, V) {
    let q = V::new(
        -0.5 + 0.3 * (1.3 * t).sin(),
        2.3 + 0.2 * (0.7 * t + 0.4).cos(),
    );
    let qd = V::new(
        0.3 * 1.3 * (1.3 * t).cos(),
        -0.2 * 0.7 * (0.7 * t + 0.4).sin(),
    );
    (q, qd)
}

fn tip(q: V) -> V {
    V::new(
        q.x.cos() + 1.1 * (q.x + q.y).cos(),
        q.x.sin() + 1.1 * (q.x + q.y).sin(),
    )
}

/// Neighbour k's Δx̂ at send time s and its rate.
fn neighbour_signal(k: usize, s: f64) -> (V, V) {
    let (a, w, p) = (0.05 + 0.02 * k as f64, 1.0 + 0.5 * k as f64, 0.3 * k as f64);
    (
        V::new(a * (w * s + p).sin(), -a * (w * s + p).cos()),
        V::new(a * w * (w * s + p).cos(), a * w * (w * s + p).sin()),
    )
}

/// Delay of edge k at t and its rate (positive, so no clamping).
fn delay(k: usize, t: f64) -> (f64, f64) {
    let (c, a) = (0.6 + 0.1 * k as f64, 0.3 + 0.2 * k as f64);
    (c + a * (t / 2.0).sin(), a / 2.0 * (t / 2.0).cos())
}

const WEIGHTS: [(f64, f64, f64); 2] = [(0.5, 0.75, 0.5), (0.3, 0.65, 0.3)];

fn eval(t: f64, xh: V, thk: V, form: Form) -> Evaluation<f64, 2> {
    let paper = scenario::Scenario::paper();
    let model = Masses::new(paper.known_geometry());
    let (q, q_dot) = q_of(t);
    let couplings: Vec<Coupling<f64>> = WEIGHTS
        .iter()
        .enumerate()
        .map(|(k, &(w, gamma1, gamma2))| {
            let (d, d_dot) = delay(k, t);
            let (dxh, dxh_dot) = neighbour_signal(k, t - d);
            Coupling {
                w,
                gamma1,
                gamma2,
                dxh,
                dxh_dot,
                d_dot,
            }
        })
        .collect();
    let input = Input {
        q,
        q_dot,
        x: tip(q),
        reference: paper.trajectory.at(t),
        xh,
        theta_k: thk,
        theta_d: SVector::from([0.4, 0.6]),
    };
    evaluate(&model, &paper.gains, form, 1e-9, &input, &couplings).unwrap()
}

/// The agent's own states from t0 to t0 + span by RK4 of (11) and (23).
fn states_at(t0: f64, xh0: V, thk0: V, span: f64, steps: usize) -> (V, V) {
    let f = |t: f64, xh: V, thk: V| {
        let e = eval(t, xh, thk, Form::Literal);
        (e.xh_dot, e.theta_k_dot)
    };
    let h = span / steps as f64;
    let (mut t, mut xh, mut thk) = (t0, xh0, thk0);
    for _ in 0..steps {
        let (a1, b1) = f(t, xh, thk);
        let (a2, b2) = f(t + h / 2.0, xh + a1 * (h / 2.0), thk + b1 * (h / 2.0));
        let (a3, b3) = f(t + h / 2.0, xh + a2 * (h / 2.0), thk + b2 * (h / 2.0));
        let (a4, b4) = f(t + h, xh + a3 * h, thk + b3 * h);
        xh += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        thk += (b1 + b2 * 2.0 + b3 * 2.0 + b4) * (h / 6.0);
        t += h;
    }
    (xh, thk)
}

fn check_at(t0: f64) -> (f64, f64) {
    let (xh0, thk0) = (tip(q_of(t0).0) + V::new(0.01, -0.02), V::new(1.8, 2.5));
    let eps = 2e-5;
    let (xp, tp) = states_at(t0, xh0, thk0, eps, 20);
    let (xm, tm) = states_at(t0, xh0, thk0, -eps, 20);
    let fd = (eval(t0 + eps, xp, tp, Form::Literal).qr_dot
        - eval(t0 - eps, xm, tm, Form::Literal).qr_dot)
        / (2.0 * eps);
    let chain = eval(t0, xh0, thk0, Form::ChainRule).qr_ddot;
    let literal = eval(t0, xh0, thk0, Form::Literal).qr_ddot;
    (
        (chain - fd).norm() / fd.norm(),
        (literal - fd).norm() / fd.norm(),
    )
}

#[test]
fn chain_rule_reference_acceleration_is_the_derivative_of_the_reference_velocity() {
    for t0 in [0.7, 3.1, 8.4] {
        let (chain, _) = check_at(t0);
        assert!(chain < 1e-7, "t0 = {t0}: relative mismatch {chain:e}");
    }
}

#[test]
fn literal_reference_acceleration_misses_the_delay_rate_factor() {
    // At these times ḋ is far from 0, so the printed (15) is visibly not the derivative.
    for t0 in [0.7, 8.4] {
        let (chain, literal) = check_at(t0);
        assert!(
            literal > 100.0 * chain.max(1e-9),
            "t0 = {t0}: literal {literal:e}, chain {chain:e}"
        );
    }
}
