//! The firmware cannot read TOML, so `onboard::paper` keeps its own copy of agent 1's data: it
//! must be exactly `scenarios/paper.toml`'s, value for value.

use onboard::paper;
use scenario::Scenario;

#[test]
fn onboard_data_is_the_paper_scenario() {
    let s = Scenario::paper();
    assert_eq!(paper::ARM, s.plant, "arm");
    assert_eq!(paper::GAINS, s.gains, "gains");
    assert_eq!(paper::CIRCLE, s.trajectory, "trajectory");
    assert_eq!((paper::PERIOD, paper::SUBSTEPS), (s.period, s.substeps));
    assert_eq!(paper::FORM, s.form, "form of (15)");
    assert_eq!(paper::PLAUSIBLE, s.plausible, "input bounds");
    let a = &s.agents[0];
    assert_eq!(
        (paper::Q0, paper::THETA_K0, paper::THETA_D0.to_vec()),
        (a.q0, a.theta_k0, a.theta_d0.clone())
    );
    let links: Vec<(u16, f64, f64)> = a
        .neighbours
        .iter()
        .map(|e| (e.from.get(), e.weight, e.dbar))
        .collect();
    assert_eq!(paper::LINKS.to_vec(), links, "links (sender, w, d̄)");
}
