//! Scenario reading and validation: each rule, and the place each error names.

use super::*;

/// The paper scenario's text with one replacement (which must apply).
fn paper_with(from: &str, to: &str) -> String {
    assert!(
        PAPER_TOML.contains(from),
        "fixture text `{from}` not in paper.toml"
    );
    PAPER_TOML.replacen(from, to, 1)
}

fn error_of(text: &str) -> ScenarioError {
    Scenario::parse(text, "t.toml").expect_err("should be rejected")
}

fn line_containing(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .expect("needle")
        + 1
}

/// The paper scenario with `from` replaced by `to` is refused at `field`, on the line of `to`;
/// the error, for more checks.
fn refused_at(from: &str, to: &str, field: &str) -> ScenarioError {
    let text = paper_with(from, to);
    let e = error_of(&text);
    assert_eq!(e.field, field, "{e}");
    assert_eq!(e.line, Some(line_containing(&text, to.trim())), "{e}");
    e
}

#[test]
fn built_in_paper_scenario_is_the_spec_scenario() {
    let s = Scenario::paper();
    assert_eq!(s.agents.len(), 6);
    assert_eq!(s.ticks(), 20_000);
    assert_eq!(s.edges().count(), 14);
    let e = &s.agents[0].neighbours[0];
    assert_eq!((e.from.get(), e.weight, e.gammas()), (2, 0.5, (0.75, 0.5)));
    assert_eq!(s.true_theta_d(), vec![0.5, 0.5]);
}

#[test]
fn malformed_toml_names_the_line() {
    let text = paper_with("k1 = 1.35", "k1 = = 1.35");
    let e = error_of(&text);
    assert_eq!(e.line, Some(line_containing(&text, "k1 = =")), "{e}");
    assert!(e.to_string().starts_with("t.toml:"), "{e}");
}

#[test]
fn missing_field_is_named() {
    let e = error_of(&paper_with(
        "period = 0.001           # controller period h, s (docs/SPEC.md §4)\n",
        "",
    ));
    assert!(e.message.contains("period"), "{e}");
    assert!(e.line.is_some());
}

#[test]
fn non_positive_gain_names_the_field_and_line() {
    refused_at("k3 = 55.0", "k3 = -55.0", "gains.k3");
}

#[test]
fn unknown_neighbour_is_rejected_with_its_place() {
    let text = paper_with(
        "{ from = 3, weight = 1.0, delay = \"y\" },\n]",
        "{ from = 9, weight = 1.0, delay = \"y\" },\n]",
    );
    let e = error_of(&text);
    assert_eq!(e.field, "agents[1].neighbours[0].from");
    assert!(e.message.contains("agent 9 does not exist"), "{e}");
    assert_eq!(e.line, Some(line_containing(&text, "from = 9")));
}

#[test]
fn delay_rate_reaching_one_is_rejected() {
    let e = error_of(&paper_with(
        "x = { offset = 0.3, amplitude = 0.5, omega = 0.5, phase = 0.0 }",
        "x = { offset = 0.3, amplitude = 2.0, omega = 0.5 }",
    ));
    assert_eq!(e.field, "delays.x");
    assert!(e.message.contains("reaches 1"), "{e}");
}

#[test]
fn duplicate_edge_is_rejected() {
    let text = paper_with("    { from = 4, weight = 0.2, delay = \"z\" },\n    { from = 6", "    { from = 4, weight = 0.2, delay = \"z\" },\n    { from = 4, weight = 0.3, delay = \"z\" },\n    { from = 6");
    let e = error_of(&text);
    assert_eq!(e.field, "agents[0].neighbours[2].from");
    assert!(e.message.contains("duplicate edge (1, 4)"), "{e}");
}

#[test]
fn self_loop_unknown_delay_class_and_wrong_parameter_count_are_rejected() {
    let e = error_of(&paper_with(
        "{ from = 3, weight = 1.0, delay = \"y\" },\n]",
        "{ from = 2, weight = 1.0, delay = \"y\" },\n]",
    ));
    assert!(e.message.contains("own neighbour"), "{e}");
    let e = error_of(&paper_with(
        "{ from = 3, weight = 1.0, delay = \"y\" },\n]",
        "{ from = 3, weight = 1.0, delay = \"q\" },\n]",
    ));
    assert_eq!(e.field, "agents[1].neighbours[0].delay");
    let e = error_of(&paper_with(
        "parameterization = \"masses\"",
        "parameterization = \"standard\"",
    ));
    assert_eq!(e.field, "agents[0].theta_d0");
}

#[test]
fn gamma_rules_and_explicit_dbar_set_the_coupling_gains() {
    let s = Scenario::parse(
        &paper_with("gamma_rule = \"amplitude\"", "gamma_rule = \"rate-bound\""),
        "t.toml",
    )
    .unwrap();
    // Edge (1,2) is class x: A = 0.5, ω = 0.5, so d̄ = A ω = 0.25.
    assert_eq!(s.agents[0].neighbours[0].gammas(), (0.875, 0.75));
    let text = paper_with(
        "{ from = 2, weight = 0.5, delay = \"x\" }",
        "{ from = 2, weight = 0.5, delay = \"x\", dbar = 0.1 }",
    );
    let s = Scenario::parse(&text, "t.toml").unwrap();
    assert_eq!(s.agents[0].neighbours[0].gammas(), (0.95, 0.9));
    let (g1, g2) = s.agents[0].neighbours[1].gammas();
    assert!(
        (g1 - 0.65).abs() < 1e-15 && (g2 - 0.3).abs() < 1e-15,
        "other edges keep the rule"
    );
    let e = error_of(&paper_with(
        "{ from = 2, weight = 0.5, delay = \"x\" }",
        "{ from = 2, weight = 0.5, delay = \"x\", dbar = 1.5 }",
    ));
    assert_eq!(e.field, "agents[0].neighbours[0].dbar");
}

#[test]
fn a_duration_that_is_not_a_whole_number_of_periods_is_rejected() {
    let e = error_of(&paper_with("duration = 20.0 ", "duration = 20.0005 "));
    assert_eq!(e.field, "duration");
}

#[test]
fn unknown_fields_are_rejected_not_ignored() {
    let e = error_of(&paper_with("k1 = 1.35", "k1 = 1.35\nk9 = 2.0"));
    assert!(e.message.contains("k9"), "{e}");
}

#[test]
fn zero_gravity_standard_uses_three_parameters() {
    let text = paper_with("g = 9.81", "g = 0.0").replace(
        "parameterization = \"masses\"",
        "parameterization = \"standard\"",
    );
    let text = regex_free_replace_theta_d(&text, "[1.0, 0.2, 0.1]");
    let s = Scenario::parse(&text, "t.toml").unwrap();
    assert_eq!(s.n_theta_d(), 3);
    assert_eq!(s.true_theta_d().len(), 3);
}

fn regex_free_replace_theta_d(text: &str, with: &str) -> String {
    text.lines()
        .map(|l| {
            if l.starts_with("theta_d0") {
                format!("theta_d0 = {with}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn an_empty_agent_list_is_reported_at_its_own_line() {
    let head = PAPER_TOML.split("\n[[agents]]").next().unwrap();
    let text = head.replacen("\n[plant]", "\nagents = []\n\n[plant]", 1);
    let e = error_of(&text);
    assert_eq!(e.field, "agents");
    assert_eq!(e.line, Some(line_containing(&text, "agents = []")), "{e}");
}

#[test]
fn a_negative_mass_is_reported_at_its_own_line() {
    refused_at("m2 = 0.5", "m2 = -0.5", "plant.m2");
}

#[test]
fn a_nan_phase_is_reported_at_its_own_line() {
    refused_at("phase = 0.54", "phase = nan", "trajectory.phase");
}

/// A temporary folder holding `paper.toml` and an overlay of it.
fn overlay(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("scenario-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("paper.toml"), PAPER_TOML).unwrap();
    let file = dir.join("overlay.toml");
    std::fs::write(&file, text).unwrap();
    file
}

#[test]
fn an_overlay_changes_only_what_it_writes() {
    let file = overlay(
        "change",
        "base = \"paper.toml\"\nname = \"o\"\nform = \"chain-rule\"\n[gains]\nk1 = 2.0\n[[agents]]\n[[agents]]\ntheta_k0 = [1.5, 2.5]\n",
    );
    let s = Scenario::load(&file).unwrap();
    let mut expect = Scenario::paper();
    expect.name = "o".into();
    expect.form = Form::ChainRule;
    expect.gains.k1 = 2.0;
    expect.agents[1].theta_k0 = [1.5, 2.5];
    assert_eq!(s, expect);
}

#[test]
fn an_overlay_error_names_the_file_and_line_that_set_the_field() {
    let file = overlay("error", "base = \"paper.toml\"\n\n[gains]\nk3 = -1.0\n");
    let e = Scenario::load(&file).unwrap_err();
    assert_eq!(
        (e.file.as_str(), e.line, e.field.as_str()),
        (file.to_str().unwrap(), Some(4), "gains.k3"),
        "{e}"
    );
    // A field the overlay does not write is found in the base.
    let file = overlay("base-error", "base = \"paper.toml\"\nperiod = 30.0\n");
    let e = Scenario::load(&file).unwrap_err();
    assert_eq!((e.field.as_str(), e.line), ("period", Some(2)), "{e}");
    let file = overlay("unknown", "base = \"paper.toml\"\n[gains]\nk9 = 1.0\n");
    let e = Scenario::load(&file).unwrap_err();
    assert_eq!(e.file, file.to_str().unwrap(), "{e}");
    assert!(e.message.contains("k9"), "{e}");
}

#[test]
fn a_missing_base_or_a_cycle_is_refused() {
    let file = overlay("missing", "base = \"nowhere.toml\"\n");
    let e = Scenario::load(&file).unwrap_err();
    assert_eq!((e.field.as_str(), e.line), ("base", Some(1)), "{e}");
    let file = overlay("cycle", "base = \"overlay.toml\"\n");
    let e = Scenario::load(&file).unwrap_err();
    assert!(e.message.contains("overlays stacked"), "{e}");
}

#[test]
fn parse_with_reads_the_bases_it_is_given_and_no_file() {
    let bases = |p: &std::path::Path| match p.to_str() {
        Some("paper.toml") => Ok(PAPER_TOML.to_string()),
        _ => Err(gate::ReadError::Io(std::io::ErrorKind::NotFound.into())),
    };
    let s =
        Scenario::parse_with("base = \"paper.toml\"\nname = \"o\"\n", "o.toml", &bases).unwrap();
    assert_eq!(s.name, "o");
    assert_eq!(s.agents, Scenario::paper().agents);
    // The file is there (tests run in the crate's folder), but only `bases` is asked.
    let e =
        Scenario::parse_with("base = \"../scenarios/paper.toml\"\n", "o.toml", &bases).unwrap_err();
    assert_eq!((e.field.as_str(), e.line), ("base", Some(1)), "{e}");
}

#[test]
fn the_shipped_scenarios_all_load() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut n = 0;
    for f in std::fs::read_dir(&dir).unwrap().flatten() {
        if f.path().extension().is_some_and(|e| e == "toml") {
            Scenario::load(&f.path()).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 3, "paper and its two variants");
}

/// The shipped variants are the paper scenario with exactly the changes their names say.
#[test]
fn the_shipped_variants_differ_from_the_paper_only_where_they_say() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let paper = Scenario::load(&dir.join("paper.toml")).unwrap();
    assert_eq!(
        paper,
        Scenario::paper(),
        "the file is the built-in scenario"
    );
    let chain = Scenario::load(&dir.join("paper-chain-rule.toml")).unwrap();
    let mut expect = paper.clone();
    expect.name = "paper-chain-rule".into();
    expect.form = Form::ChainRule;
    expect.d_dot_filter = Some(0.0);
    assert_eq!(chain, expect);
    assert_eq!(chain.d_dot_gain(), 1.0, "τ = 0: each tick's own estimate");
    let standard = Scenario::load(&dir.join("paper-standard.toml")).unwrap();
    let mut expect = paper.clone();
    expect.name = "paper-standard".into();
    expect.parameterization = Parameterization::Standard;
    // θ̂d(0) = a_true ⊙ (0.6, 1.3, 0.8, 1.2, 0.7) for every agent (docs/SPEC.md §6).
    let a = paper.plant.standard();
    let start: Vec<f64> = [0.6, 1.3, 0.8, 1.2, 0.7]
        .iter()
        .zip(a)
        .map(|(f, a)| f * a)
        .collect();
    for agent in &mut expect.agents {
        agent.theta_d0.clone_from(&start);
    }
    for (s, e) in standard.agents.iter().zip(&expect.agents) {
        for (x, y) in s.theta_d0.iter().zip(&e.theta_d0) {
            assert!((x - y).abs() <= 1e-15 * y.abs(), "{x} vs {y}");
        }
    }
    for agent in &mut expect.agents {
        agent.theta_d0 = standard.agents[0].theta_d0.clone();
    }
    assert_eq!(standard, expect);
}

#[test]
fn limits_are_checked_up_front_with_their_places() {
    for (from, to, field) in [
        ("substeps = 4 ", "substeps = 4000000000 ", "substeps"),
        ("duration = 20.0 ", "duration = 1e15 ", "duration"),
        ("k3 = 55.0", "k3 = 1e300", "gains.k3"),
        (
            "{ from = 2, weight = 0.5, delay = \"x\" }",
            "{ from = 2, weight = 1e300, delay = \"x\" }",
            "agents[0].neighbours[0].weight",
        ),
        (
            "checkpoints = [5.0, 10.0, 20.0]",
            "checkpoints = [5.0, 30.0]",
            "checkpoints[1]",
        ),
        // Finite but absurd: each would overflow the law at tick 0 or 1.
        ("m1 = 0.5", "m1 = 1e300", "plant.m1"),
        ("g = 9.81", "g = 1e300", "plant.g"),
        ("radius = 0.1", "radius = 1e300", "trajectory.radius"),
        ("omega = 3.0", "omega = 1e300", "trajectory.omega"),
        (
            "theta_d0 = [0.39675854484918294, 0.8095858330855639]",
            "theta_d0 = [1.7e308, 0.8095858330855639]",
            "agents[0].theta_d0[0]",
        ),
        // History for a 1e300 s delay cannot be kept.
        (
            "x = { offset = 0.3, amplitude = 0.5, omega = 0.5, phase = 0.0 }",
            "x = { offset = 1e300, amplitude = 0.5, omega = 0.5 }",
            "delays.x",
        ),
    ] {
        refused_at(from, to, field);
    }
}

#[test]
fn a_pair_with_more_than_two_values_is_refused_not_truncated() {
    for (from, to, field) in [
        (
            "q0 = [-0.5750614002475418, 2.3233980768703724]",
            "q0 = [-0.5750614002475418, 2.3233980768703724, \"junk\"]",
            "agents[0].q0",
        ),
        (
            "theta_k0 = [2.0236432494005134, 2.9009273926518704]",
            "theta_k0 = [2.0236432494005134, 2.9009273926518704, 1.0]",
            "agents[0].theta_k0",
        ),
        (
            "centre = [0.5, 0.5]",
            "centre = [0.5, 0.5, 0.7]",
            "trajectory.centre",
        ),
    ] {
        let e = refused_at(from, to, field);
        assert!(e.message.contains("exactly 2"), "{e}");
    }
}

#[test]
fn a_file_without_end_a_fifo_or_a_huge_file_is_refused_not_read_forever() {
    let cause = |p: &std::path::Path| {
        let e = Scenario::load(p).unwrap_err();
        assert!(e.to_string().contains(&p.display().to_string()), "{e}");
        e.cause.expect("the gate's error")
    };
    let not_regular = |p: &std::path::Path, kind: gate::Kind| match &*cause(p) {
        gate::ReadError::NotRegular(k) => assert_eq!(*k, kind),
        other => panic!("{other:?}"),
    };
    not_regular(std::path::Path::new("/dev/zero"), gate::Kind::CharDevice);
    let dir = std::env::temp_dir().join(format!("scenario-fifo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("s.toml");
    let _ = std::fs::remove_file(&fifo);
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    // No writer, no block.
    not_regular(&fifo, gate::Kind::Fifo);
    // Sparse: no disk, but past the limit.
    let huge = dir.join("huge.toml");
    std::fs::File::create(&huge)
        .unwrap()
        .set_len(crate::MAX_SCENARIO_BYTES + 1)
        .unwrap();
    assert!(matches!(&*cause(&huge), gate::ReadError::TooLarge { .. }));
    // An overlay's base goes through the same gate.
    let overlay = dir.join("overlay.toml");
    std::fs::write(&overlay, "base = \"/dev/zero\"\n").unwrap();
    let e = Scenario::load(&overlay).unwrap_err();
    assert_eq!(e.field, "base", "{e}");
    assert!(matches!(
        e.cause.as_deref(),
        Some(gate::ReadError::NotRegular(gate::Kind::CharDevice))
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_checks_of_a_long_run_cost_what_a_short_one_costs() {
    // 10^10 ticks: looked at every tick, this would not end in a day.
    let mut s = Scenario::paper();
    s.duration = 1e7;
    let f = crate::check::check(&s);
    // Sampled evenly, the clamped fraction is the long-run one: 0.3 + 0.5 sin(0.5 t) < 0 while
    // sin < -0.6, a share (π − 2 asin 0.6) / 2π of every period.
    let x = f.edge_findings.iter().find(|e| e.delay == "x").unwrap();
    let expect = (std::f64::consts::PI - 2.0 * 0.6f64.asin()) / std::f64::consts::TAU;
    assert!(
        (x.clamped_fraction - expect).abs() < 1e-3,
        "{} vs {expect}",
        x.clamped_fraction
    );
}

#[test]
fn a_start_whose_estimated_jacobian_is_singular_is_refused_and_a_near_one_warned() {
    let text = paper_with(
        "theta_k0 = [2.0236432494005134, 2.9009273926518704]",
        "theta_k0 = [0.0, 0.0]",
    );
    let e = error_of(&text);
    assert_eq!(e.field, "agents[0].theta_k0", "{e}");
    assert!(e.message.contains("singular"), "{e}");
    let mut s = Scenario::paper();
    s.agents[2].theta_k0 = [1e-2, 1e-1];
    let f = crate::check::check(&s);
    assert!(f.warnings.iter().any(|w| matches!(
        w,
        crate::check::Warning::NearSingularStart { agent, .. } if agent.get() == 3
    )));
    assert!(!crate::check::check(&Scenario::paper())
        .warnings
        .iter()
        .any(|w| matches!(w, crate::check::Warning::NearSingularStart { .. })));
}

#[test]
fn torque_limits_are_read_and_checked() {
    let with = |limits: &str| {
        PAPER_TOML.replacen("\n[plant]", &format!("\n[limits]\n{limits}\n\n[plant]"), 1)
    };
    let s = Scenario::parse(&with("torque = [20.0, 8.0]"), "t.toml").unwrap();
    assert_eq!(s.torque_limit, Some([20.0, 8.0]));
    assert_eq!(
        Scenario::paper().torque_limit,
        None,
        "the paper's actuators are unlimited"
    );
    let text = with("torque = [20.0, -1.0]");
    let e = error_of(&text);
    assert_eq!(
        (e.field.as_str(), e.line),
        (
            "limits.torque[1]",
            Some(line_containing(&text, "torque = [20.0, -1.0]"))
        ),
        "{e}"
    );
    assert_eq!(
        error_of(&with("torque = [1.0, 2.0, 3.0]")).field,
        "limits.torque"
    );
}

#[test]
fn a_theta_k_box_is_read_and_checked() {
    let with = |limits: &str| {
        PAPER_TOML.replacen("\n[plant]", &format!("\n[limits]\n{limits}\n\n[plant]"), 1)
    };
    let s = Scenario::parse(
        &with("theta_k_min = [1.0, 1.0]\ntheta_k_max = [3.0, 3.0]"),
        "t.toml",
    )
    .unwrap();
    assert_eq!(
        s.theta_k_box,
        Some(controller::KinematicBox {
            lo: [1.0, 1.0],
            hi: [3.0, 3.0]
        })
    );
    assert_eq!(Scenario::paper().theta_k_box, None, "off by default");
    assert_eq!(
        error_of(&with("theta_k_min = [1.0, 1.0]")).field,
        "limits.theta_k_max"
    );
    assert_eq!(
        error_of(&with("theta_k_min = [1.0, 1.0]\ntheta_k_max = [3.0, 0.5]")).field,
        "limits.theta_k_max[1]"
    );
    // Agent 5 starts at θ̂k(0) = (2.10, 1.06): outside a box from 1.2.
    let e = error_of(&with("theta_k_min = [1.2, 1.2]\ntheta_k_max = [3.0, 3.0]"));
    assert_eq!(e.field, "agents[4].theta_k0", "{e}");
}

#[test]
fn impairment_classes_are_read_checked_and_named_where_wrong() {
    let with = |class: &str, edge: &str| {
        paper_with(
            "[[agents]]\nid = 1",
            &format!("[impairments.wan]\n{class}\n\n[[agents]]\nid = 1"),
        )
        .replacen(
            "{ from = 2, weight = 0.5, delay = \"x\" }",
            &format!("{{ from = 2, weight = 0.5, delay = \"x\"{edge} }}"),
            1,
        )
    };
    let s = Scenario::parse(
        &with("loss = 0.1\nseed = 4", ", impair = \"wan\""),
        "t.toml",
    )
    .unwrap();
    let imp = s.agents[0].neighbours[0].impairment.as_ref().unwrap();
    assert_eq!((imp.loss, imp.seed), (Some(0.1), 4));
    assert!(
        s.agents[0].neighbours[1].impairment.is_none(),
        "only the edge that names it"
    );
    let e = error_of(&with("loss = 0.1", ", impair = \"lan\""));
    assert_eq!(e.field, "agents[0].neighbours[0].impair", "{e}");
    assert!(e.message.contains("unknown impairment class `lan`"), "{e}");
    let e = error_of(&with("loss = 1.5", ", impair = \"wan\""));
    assert_eq!(e.field, "impairments.wan.loss", "{e}");
    let e = error_of(&with(
        "burst = { good_to_bad = 0.1, bad_to_good = -0.1, loss_good = 0.0, loss_bad = 1.0 }",
        "",
    ));
    assert_eq!(e.field, "impairments.wan.burst.bad_to_good", "{e}");
    let e = error_of(&with("outages = [[2.0, 1.0]]", ""));
    assert_eq!(e.field, "impairments.wan.outages[0]", "{e}");
    let e = error_of(&with("jitter = 1e9", ""));
    assert_eq!(e.field, "impairments.wan.jitter", "{e}");
    let e = error_of(&with("los = 0.1", ""));
    assert!(e.message.contains("los"), "{e}");
}

#[test]
fn the_digest_follows_every_field_and_only_them() {
    let paper = Scenario::paper();
    assert_eq!(paper.digest(), Scenario::paper().digest(), "deterministic");
    let text = paper_with("", "");
    assert_eq!(
        Scenario::parse(&text, "copy.toml").unwrap().digest(),
        paper.digest(),
        "the same scenario read from another file"
    );
    let shorter = Scenario::paper().with_duration(2.0).unwrap();
    assert_ne!(shorter.digest(), paper.digest(), "the duration");
    let mut gain = Scenario::paper();
    gain.agents[5].neighbours[0].weight =
        f64::from_bits(gain.agents[5].neighbours[0].weight.to_bits() + 1);
    assert_ne!(gain.digest(), paper.digest(), "one ulp of one weight");
    let mut name = Scenario::paper();
    name.name.push('x');
    assert_ne!(name.digest(), paper.digest(), "the name");
}

#[test]
fn check_warns_of_edges_that_almost_never_deliver() {
    let rare = |s: &Scenario| {
        crate::check::check(s)
            .warnings
            .into_iter()
            .find_map(|w| match w {
                crate::check::Warning::RarelyDelivers { edges } => Some(edges),
                _ => None,
            })
            .unwrap_or_default()
    };
    assert!(
        rare(&Scenario::paper()).is_empty(),
        "the paper's edges deliver"
    );
    // Nearly every sample lost on agent 1's first edge (from agent 2).
    let lossy = paper_with(
        "[[agents]]\nid = 1",
        "[impairments.wan]\nloss = 0.99\n\n[[agents]]\nid = 1",
    )
    .replacen(
        "{ from = 2, weight = 0.5, delay = \"x\" }",
        "{ from = 2, weight = 0.5, delay = \"x\", impair = \"wan\" }",
        1,
    );
    let s = Scenario::parse(&lossy, "lossy.toml").unwrap();
    let edges = rare(&s);
    assert_eq!(edges.len(), 1, "{edges:?}");
    assert_eq!((edges[0].0.get(), edges[0].1.get()), (1, 2));
    assert!(edges[0].2 < 0.011, "{edges:?}");
    // A run shorter than its delays: no sample of the run is ever due.
    let short = Scenario::paper().with_duration(0.05).unwrap();
    assert_eq!(rare(&short).len(), short.edges().count());
    let text = crate::check::check(&short).render(&short);
    assert!(
        text.contains("deliver a sample of the run at fewer than 5 %"),
        "{text}"
    );
}
