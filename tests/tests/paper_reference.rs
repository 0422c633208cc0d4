//! The paper run's trajectory, pinned: every agent's tool tip, estimates and torque at the
//! checkpoints equal a reference the project keeps (`tests/data/paper-reference.json`) to
//! 1e-9. Any change to the law, the plant, the network or the scenario that moves the run
//! fails here; a deliberate change regenerates the file with
//! `UPDATE_REFERENCE=1 cargo test --release -p workspace-tests --test paper_reference` (which
//! then fails on purpose, so that the new file is reviewed before it is trusted).
//!
//! The knobs of the scenario must each move the run by a stated amount: a test that would pass
//! with the coupling removed, the form swapped or the parameterization ignored guards nothing.

use scenario::{Parameterization, Scenario};
use serde_json::{json, Value};
use sim::{simulate_in_process, ControllerKind, FloatType, Outcome};
use std::path::PathBuf;

/// The checkpoints pinned, s.
const CHECKPOINTS: [f64; 3] = [5.0, 10.0, 20.0];
/// How far a pinned value may move, m (or the value's own unit).
const TOLERANCE: f64 = 1e-9;

fn reference_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/paper-reference.json")
}

fn run(s: &Scenario) -> Outcome {
    run_as(s, ControllerKind::Paper)
}

fn run_as(s: &Scenario, kind: ControllerKind) -> Outcome {
    simulate_in_process(s, kind, FloatType::F64).expect("the scenario builds")
}

/// The CSV row of time `t` (rows every `record_every` ticks).
fn row(o: &Outcome, t: f64) -> usize {
    o.series
        .t
        .iter()
        .position(|&r| (r - t).abs() < 1e-9)
        .unwrap_or_else(|| panic!("no recorded row at t = {t}"))
}

/// Every agent's x, θ̂k, θ̂d and τ at the checkpoints.
fn pinned(o: &Outcome) -> Value {
    let rows: Vec<Value> = CHECKPOINTS
        .iter()
        .map(|&t| {
            let r = row(o, t);
            let agents: Vec<Value> = o
                .series
                .agents
                .iter()
                .map(|a| {
                    json!({
                        "x": a.x[r],
                        "theta_k": a.theta_k[r],
                        "theta_d": a.theta_d[r].as_slice(),
                        "tau": a.tau[r],
                    })
                })
                .collect();
            json!({ "t": t, "agents": agents })
        })
        .collect();
    json!({ "scenario": "paper", "tolerance": TOLERANCE, "checkpoints": rows })
}

fn numbers(v: &Value, path: String, out: &mut Vec<(String, f64)>) {
    match v {
        Value::Number(n) => out.push((path, n.as_f64().expect("finite"))),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, v)| numbers(v, format!("{path}[{i}]"), out)),
        Value::Object(m) => m
            .iter()
            .for_each(|(k, v)| numbers(v, format!("{path}.{k}"), out)),
        _ => {}
    }
}

#[test]
fn the_paper_run_equals_its_reference_at_every_checkpoint() {
    let got = pinned(&run(&Scenario::paper()));
    let file = reference_file();
    if std::env::var_os("UPDATE_REFERENCE").is_some() {
        std::fs::write(&file, serde_json::to_string_pretty(&got).unwrap() + "\n").unwrap();
        // Never a silent pass: a run with the variable set rewrites the file and fails.
        panic!(
            "wrote {}: review `git diff` and run again without UPDATE_REFERENCE",
            file.display()
        );
    }
    let text = std::fs::read_to_string(&file).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (regenerate with UPDATE_REFERENCE=1)",
            file.display()
        )
    });
    let want: Value = serde_json::from_str(&text).expect("the reference is JSON");
    let (mut a, mut b) = (Vec::new(), Vec::new());
    numbers(&got["checkpoints"], String::new(), &mut a);
    numbers(&want["checkpoints"], String::new(), &mut b);
    assert_eq!(a.len(), b.len(), "the reference pins other quantities");
    let worst = a
        .iter()
        .zip(&b)
        .map(|((p, x), (q, y))| {
            assert_eq!(p, q);
            (p, x, y, (x - y).abs())
        })
        .max_by(|l, r| l.3.total_cmp(&r.3))
        .expect("values pinned");
    assert!(
        worst.3 <= TOLERANCE,
        "{}: {} vs reference {} (off by {:e})",
        worst.0,
        worst.1,
        worst.2,
        worst.3
    );
}

/// The largest distance between the two runs' tool tips over agents and recorded rows, m.
fn moved(a: &Outcome, b: &Outcome) -> f64 {
    assert_eq!(a.series.t, b.series.t, "the runs record the same rows");
    (0..a.series.t.len())
        .flat_map(|r| {
            a.series
                .agents
                .iter()
                .zip(&b.series.agents)
                .map(move |(x, y)| sim::metrics::distance(x.x[r], y.x[r]))
        })
        .fold(0.0, f64::max)
}

#[test]
fn removing_the_coupling_moves_the_run_by_more_than_a_centimetre() {
    let paper = Scenario::paper();
    let mut alone = paper.clone();
    for a in &mut alone.agents {
        a.neighbours.clear();
    }
    let d = moved(&run(&paper), &run(&alone));
    // Measured: 2.8e-2 m.
    assert!(d > 1e-2, "without any edge the tips moved only {d:e} m");
}

#[test]
fn the_chain_rule_form_moves_the_run_by_more_than_half_a_millimetre() {
    let paper = Scenario::paper();
    let mut chain = paper.clone();
    chain.form = controller::Form::ChainRule;
    let d = moved(&run(&paper), &run(&chain));
    // Measured: 1.4e-3 m (the (1 - d_dot) factor only acts while delays vary).
    assert!(d > 5e-4, "the chain-rule form moved the tips only {d:e} m");
}

#[test]
fn the_standard_parameterization_moves_the_run_by_more_than_a_centimetre() {
    let paper = Scenario::paper();
    let mut standard = paper.clone();
    standard.parameterization = Parameterization::Standard;
    // The same start as the shipped variant: θ̂d(0) = a_true ⊙ (0.6, 1.3, 0.8, 1.2, 0.7).
    let start: Vec<f64> = [0.6, 1.3, 0.8, 1.2, 0.7]
        .iter()
        .zip(paper.plant.standard())
        .map(|(f, a)| f * a)
        .collect();
    for a in &mut standard.agents {
        a.theta_d0.clone_from(&start);
    }
    let d = moved(&run(&paper), &run(&standard));
    // Measured: 1.3e-1 m.
    assert!(
        d > 1e-2,
        "the standard parameterization moved the tips only {d:e} m"
    );
}

#[test]
fn the_baseline_controller_moves_the_run_by_more_than_a_millimetre() {
    let paper = Scenario::paper();
    let d = moved(&run(&paper), &run_as(&paper, ControllerKind::Baseline));
    // Measured: γ1 = γ2 = 1 instead of the d̄-dependent γ's of eq. 14 moves the tips by 5.9e-3 m.
    assert!(d > 1e-3, "the baseline moved the tips only {d:e} m");
}

#[test]
fn a_torque_limit_saturates_the_actuators_counts_it_and_moves_the_run() {
    let paper = Scenario::paper();
    let mut limited = paper.clone();
    // The paper's peak |τ1| is 28 N m in the first 0.1 s: a 26 N m actuator saturates there.
    limited.torque_limit = Some([26.0, 26.0]);
    let (free, capped) = (run(&paper), run(&limited));
    assert!(
        matches!(capped.ending, sim::Ending::Complete),
        "{:?}",
        capped.ending
    );
    assert!(free.saturated_ticks.iter().all(|&n| n == 0));
    assert!(
        capped.saturated_ticks.iter().any(|&n| n > 0),
        "{:?}",
        capped.saturated_ticks
    );
    assert!(
        moved(&free, &capped) > 1e-4,
        "the saturated run is another run"
    );
    let (applied, clipped) = sim::tick::saturate([28.0, -30.0], Some([20.0, 20.0]));
    assert_eq!((applied, clipped), ([20.0, -20.0], true));
    assert_eq!(
        sim::tick::saturate([1.0, -2.0], Some([20.0, 20.0])),
        ([1.0, -2.0], false)
    );
}

#[test]
fn a_theta_k_box_holds_the_estimates_and_is_counted_while_the_paper_has_none() {
    let paper = Scenario::paper();
    let mut boxed = paper.clone();
    // The true θk1 is 1.0: agent 5's estimate approaches it from above and meets the floor.
    boxed.theta_k_box = Some(controller::KinematicBox {
        lo: [1.05, 1.05],
        hi: [3.0, 3.0],
    });
    let (free, held) = (run(&paper), run(&boxed));
    assert!(free.projected_ticks.iter().all(|&n| n == 0));
    assert!(
        matches!(held.ending, sim::Ending::Complete),
        "{:?}",
        held.ending
    );
    assert!(
        held.projected_ticks.iter().any(|&n| n > 0),
        "{:?}",
        held.projected_ticks
    );
    for a in &held.series.agents {
        for th in &a.theta_k {
            assert!(
                th[0] >= 1.05 && th[1] >= 1.05 && th[0] <= 3.0 && th[1] <= 3.0,
                "{th:?}"
            );
        }
    }
}
