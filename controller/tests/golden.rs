//! The core reproduces `golden-step.json` (docs/SPEC.md §10): twelve single ticks computed
//! independently, every intermediate compared, in f64 (to rounding) and f32.

use controller::law::{self, Coupling, Evaluation, Form, Input};
use controller::nalgebra::{SVector, Vector2};
use controller::shared::{AgentId, Measurement, NeighbourSample};
use controller::{Agent, AgentConfig, ArmModel, Gains, Masses, Real, Standard, Ticked};
use serde_json::Value;

const GOLDEN: &str = include_str!("data/golden-step.json");

fn cases() -> Vec<Value> {
    let v: Value = serde_json::from_str(GOLDEN).expect("golden JSON parses");
    v["cases"].as_array().expect("cases").clone()
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// A golden matrix (list of rows) or vector (one column), flattened row-major.
fn flat(v: &Value) -> (usize, Vec<f64>) {
    let rows = v.as_array().expect("array");
    if rows[0].is_array() {
        (rows.len(), rows.iter().flat_map(vec_of).collect())
    } else {
        (rows.len(), vec_of(v))
    }
}

fn v2<F: Real>(v: &Value) -> Vector2<F> {
    let x = vec_of(v);
    Vector2::new(
        controller::nalgebra::convert(x[0]),
        controller::nalgebra::convert(x[1]),
    )
}

/// The measured tool tip under the true geometry l1 = 1, L2 = 1.1 (docs/SPEC.md §1).
fn tip(q: &[f64]) -> [f64; 2] {
    let (l1, l2) = (1.0, 1.1);
    [
        l1 * q[0].cos() + l2 * (q[0] + q[1]).cos(),
        l1 * q[0].sin() + l2 * (q[0] + q[1]).sin(),
    ]
}

fn gains<F: Real>(g: &Value) -> Gains<F> {
    let c = |k: &str| controller::nalgebra::convert(g[k].as_f64().expect("gain"));
    Gains {
        k1: c("K1"),
        k2: c("K2"),
        k3: c("K3"),
        gamma_d: c("Gd"),
        gamma_k: c("Gk"),
        alpha: c("alpha"),
        beta: c("beta"),
    }
}

fn form(case: &Value) -> Form {
    match case["inputs"]["form"].as_str().expect("form") {
        "literal" => Form::Literal,
        "chain-rule" => Form::ChainRule,
        other => panic!("unknown form {other}"),
    }
}

/// Relative-or-absolute agreement: |a − b| ≤ tol · max(1, |b|).
fn assert_close(name: &str, case: usize, got: &[f64], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len(), "case {case} {name}: length");
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * w.abs().max(1.0),
            "case {case} {name}[{k}]: got {g:e}, want {w:e} (tol {tol:e})"
        );
    }
}

fn as_f64<F: Real>(m: &[F]) -> Vec<f64> {
    m.iter()
        .map(|x| controller::nalgebra::try_convert(*x).unwrap())
        .collect()
}

/// Row-major entries of a (column-major) nalgebra matrix.
fn row_major<F: Real, R: controller::nalgebra::Dim, C: controller::nalgebra::Dim, S>(
    m: &controller::nalgebra::Matrix<F, R, C, S>,
) -> Vec<f64>
where
    S: controller::nalgebra::RawStorage<F, R, C>,
{
    let entries: Vec<F> = (0..m.nrows())
        .flat_map(|r| (0..m.ncols()).map(move |c| m[(r, c)]))
        .collect();
    as_f64(&entries)
}

fn check_evaluation<F: Real, const P: usize>(
    c: usize,
    out: &Value,
    ev: &Evaluation<F, P>,
    tol: f64,
) {
    let vectors = [
        ("dx", ev.dx),
        ("obs_err", ev.obs_err),
        ("dxh", ev.dxh),
        ("theta_k_dot", ev.theta_k_dot),
        ("xh_dot", ev.xh_dot),
        ("dxh_dot", ev.dxh_dot),
        ("xr_dot", ev.xr_dot),
        ("xr_ddot", ev.xr_ddot),
        ("qr_dot", ev.qr_dot),
        ("qr_ddot", ev.qr_ddot),
        ("S", ev.s),
        ("tau", ev.tau),
    ];
    for (name, v) in vectors {
        assert_close(name, c, &as_f64(v.as_slice()), &flat(&out[name]).1, tol);
    }
    assert_close(
        "J_hat",
        c,
        &row_major(&ev.j_hat),
        &flat(&out["J_hat"]).1,
        tol,
    );
    assert_close("Y_k", c, &row_major(&ev.y_k), &flat(&out["Y_k"]).1, tol);
    assert_close(
        "J_hat_dot",
        c,
        &row_major(&ev.j_hat_dot),
        &flat(&out["J_hat_dot"]).1,
        tol,
    );
    assert_close("Y_d", c, &row_major(&ev.y_d), &flat(&out["Y_d"]).1, tol);
    assert_close(
        "theta_d_dot",
        c,
        &as_f64(ev.theta_d_dot.as_slice()),
        &flat(&out["theta_d_dot"]).1,
        tol,
    );
}

/// Evaluates one case through the pure law (every intermediate) and through `Agent::step`
/// (the next states), with model `M`.
fn run_case<F: Real, M: ArmModel<F, P> + Copy, const P: usize>(
    c: usize,
    case: &Value,
    gains: Gains<F>,
    model: M,
    tol: f64,
) {
    let inp = &case["inputs"];
    let out = &case["outputs"];
    let t: F = controller::nalgebra::convert(inp["t"].as_f64().unwrap());
    let h: F = controller::nalgebra::convert(inp["h"].as_f64().unwrap());
    let q = vec_of(&inp["q"]);
    let x = tip(&q);
    assert_close("x", c, &x, &flat(&out["x"]).1, 1e-12);
    let theta_d: SVector<F, P> = SVector::from_iterator(
        vec_of(&inp["theta_d"])
            .into_iter()
            .map(controller::nalgebra::convert),
    );
    let neighbours: Vec<Coupling<F>> = inp["neighbours"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| Coupling {
            w: controller::nalgebra::convert(n["w"].as_f64().unwrap()),
            gamma1: controller::nalgebra::convert(n["g1"].as_f64().unwrap()),
            gamma2: controller::nalgebra::convert(n["g2"].as_f64().unwrap()),
            dxh: v2(&n["dxh"]),
            dxh_dot: v2(&n["dxh_dot"]),
            d_dot: controller::nalgebra::convert(n["d_dot"].as_f64().unwrap()),
        })
        .collect();
    let trajectory = scenario::Scenario::paper().trajectory.cast::<F>();
    let input = Input {
        q: v2(&inp["q"]),
        q_dot: v2(&inp["q_dot"]),
        x: Vector2::new(
            controller::nalgebra::convert(x[0]),
            controller::nalgebra::convert(x[1]),
        ),
        reference: trajectory.at(t),
        xh: v2(&inp["xh"]),
        theta_k: v2(&inp["theta_k"]),
        theta_d,
    };
    let min_det = controller::nalgebra::convert(1e-9);
    let ev = law::evaluate(&model, &gains, form(case), min_det, &input, &neighbours)
        .expect("golden cases are regular");
    check_evaluation(c, out, &ev, tol);

    // The same tick through the agent: its Euler update gives the next states.
    let links: Vec<controller::Link<F>> = neighbours
        .iter()
        .enumerate()
        .map(|(k, n)| controller::Link {
            from: AgentId::from_index(k + 1),
            w: n.w,
            gamma1: n.gamma1,
            gamma2: n.gamma2,
        })
        .collect();
    // The agent evaluates x_d by tick: the case's time t becomes the circle's phase at tick 0.
    let paper = scenario::Scenario::paper().trajectory;
    let (t64, h64) = (inp["t"].as_f64().unwrap(), inp["h"].as_f64().unwrap());
    let at_t = controller::Circle {
        phase: paper.phase + paper.omega * t64,
        ..paper
    };
    let config = AgentConfig {
        id: AgentId::from_index(0),
        model,
        trajectory: at_t.ticked_as::<F>(h64),
        gains,
        form: form(case),
        period: h,
        min_det,
        plausible: controller::Plausible::unbounded(),
        theta_k_box: None,
        d_dot_gain: controller::nalgebra::convert(controller::agent::DELAY_RATE_RAW),
    };
    let state = controller::agent::State {
        xh: input.xh,
        theta_k: input.theta_k,
        theta_d,
    };
    let mut agent: Agent<F, M, Ticked<F>, P, 4> = Agent::new(config, &links, state).unwrap();
    let sample = |k: usize, n: &Coupling<F>, sent_t: F| NeighbourSample {
        sent_tick: 0,
        sent_t,
        dxh: n.dxh.into(),
        dxh_dot: n.dxh_dot.into(),
        from: AgentId::from_index(k + 1),
        reserved: Default::default(),
    };
    let m = Measurement {
        tick: 0,
        t,
        q: input.q.into(),
        q_dot: input.q_dot.into(),
        x: input.x.into(),
        agent: AgentId::from_index(0),
        reserved: Default::default(),
    };
    if form(case) == Form::ChainRule {
        // The agent estimates ḋ from send times itself (unit-tested in `agent`); the golden ḋ
        // was checked through the pure law above.
        return;
    }
    let delivered: Vec<_> = neighbours
        .iter()
        .enumerate()
        .map(|(k, n)| sample(k, n, F::zero()))
        .collect();
    let o = agent.step(&m, &delivered).unwrap();
    assert_close(
        "tau (agent)",
        c,
        &as_f64(&o.command.tau),
        &flat(&out["tau"]).1,
        tol,
    );
    let st = agent.state();
    assert_close(
        "xh_next",
        c,
        &as_f64(st.xh.as_slice()),
        &flat(&out["xh_next"]).1,
        tol,
    );
    assert_close(
        "theta_k_next",
        c,
        &as_f64(st.theta_k.as_slice()),
        &flat(&out["theta_k_next"]).1,
        tol,
    );
    assert_close(
        "theta_d_next",
        c,
        &as_f64(st.theta_d.as_slice()),
        &flat(&out["theta_d_next"]).1,
        tol,
    );
}

fn run_all<F: Real>(tol: f64) {
    let golden: Value = serde_json::from_str(GOLDEN).unwrap();
    let g = gains::<F>(&golden["gains"]);
    let arm = scenario::Scenario::paper().known_geometry().cast::<F>();
    for (c, case) in cases().iter().enumerate() {
        match case["inputs"]["parameterization"].as_str().unwrap() {
            "masses" => run_case(c, case, g, Masses::new(arm), tol),
            "standard" => run_case(c, case, g, Standard::new(arm), tol),
            other => panic!("unknown parameterization {other}"),
        }
    }
}

#[test]
fn f64_core_reproduces_every_golden_tick_to_rounding() {
    run_all::<f64>(1e-12);
}

#[test]
fn f32_core_reproduces_every_golden_tick_to_single_precision() {
    run_all::<f32>(5e-4);
}
