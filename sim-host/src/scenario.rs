//! Scenario files (TOML): parsing with source positions, and validation into a [`Scenario`]
//! whose every value has been checked. The paper scenario (SPEC §5–6) is
//! `scenarios/paper.toml`, compiled in as the default.

use crate::plant::ArmParams;
use controller::{Circle, Form, Gains};
use serde::Deserialize;
use shared::AgentId;
use std::path::Path;
use toml::Spanned;

/// The paper scenario, built in (the same file as `scenarios/paper.toml`).
pub const PAPER_TOML: &str = include_str!("../../scenarios/paper.toml");

/// Most neighbours one agent may have: the host controllers' fixed capacity.
pub const MAX_NEIGHBOURS: usize = 16;

/// A scenario error with its place: file, line (when known) and field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}{}: {field}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct ScenarioError {
    /// The scenario file (or `<built-in paper>`).
    pub file: String,
    /// 1-based line in the file, when the TOML parser gives a position.
    pub line: Option<usize>,
    /// The field, as a path (`agents[2].neighbours[0].weight`).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

/// Which dynamic parameterization the controllers use (SPEC §2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Parameterization {
    /// θd = (m1, m2).
    Masses,
    /// θd = (a1..a5), or (a1, a2, a3) when g = 0.
    Standard,
}

impl Parameterization {
    /// Number of dynamic parameters for an arm with gravity `g`.
    pub fn len(self, g: f64) -> usize {
        match self {
            Self::Masses => 2,
            Self::Standard if g == 0.0 => 3,
            Self::Standard => 5,
        }
    }
}

/// How d̄ (and so γ1 = 1 − d̄/2, γ2 = 1 − d̄) is chosen for an edge without an explicit `dbar`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GammaRule {
    /// d̄ = the sine amplitude A: the paper's printed values (SPEC §5, §8).
    Amplitude,
    /// d̄ = the delay-rate bound A ω of eq. 13.
    RateBound,
}

/// d(t) = max(0, offset + amplitude · sin(omega · t)), s. A constant delay has amplitude 0.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Delay {
    /// c, s.
    pub offset: f64,
    /// A, s.
    pub amplitude: f64,
    /// ω, rad/s.
    pub omega: f64,
}

impl Delay {
    /// The unclamped c + A sin(ω t).
    pub fn raw(&self, t: f64) -> f64 {
        self.offset + self.amplitude * (self.omega * t).sin()
    }

    /// The delay at `t`, clamped at zero (a delay cannot be negative).
    pub fn at(&self, t: f64) -> f64 {
        self.raw(t).max(0.0)
    }

    /// Bound on |ḋ|: A ω.
    pub fn rate_bound(&self) -> f64 {
        self.amplitude * self.omega
    }

    /// Largest delay, s.
    pub fn max(&self) -> f64 {
        (self.offset + self.amplitude).max(0.0)
    }
}

/// A validated edge (i, j): agent i receives agent j's samples.
#[derive(Clone, Debug, PartialEq)]
pub struct Edge {
    /// The sender j.
    pub from: AgentId,
    /// w_ij > 0.
    pub weight: f64,
    /// The delay class's name.
    pub delay_name: String,
    /// d_ij(t).
    pub delay: Delay,
    /// d̄_ij in [0, 1].
    pub dbar: f64,
}

impl Edge {
    /// (γ_ij,1, γ_ij,2) = (1 − d̄/2, 1 − d̄) (eq. 14).
    pub fn gammas(&self) -> (f64, f64) {
        (1.0 - self.dbar / 2.0, 1.0 - self.dbar)
    }
}

/// A validated agent.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentSpec {
    /// Its id (1-based, equal to its position + 1).
    pub id: AgentId,
    /// Initial joint angles (at rest), rad.
    pub q0: [f64; 2],
    /// θ̂k(0).
    pub theta_k0: [f64; 2],
    /// θ̂d(0), of the parameterization's length.
    pub theta_d0: Vec<f64>,
    /// Incoming edges.
    pub neighbours: Vec<Edge>,
}

/// A validated scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Name, for reports.
    pub name: String,
    /// Simulated duration, s.
    pub duration: f64,
    /// Controller period h, s.
    pub period: f64,
    /// RK4 sub-steps per tick.
    pub substeps: u32,
    /// Record a CSV row every this many ticks.
    pub record_every: u32,
    /// Form of (15).
    pub form: Form,
    /// Dynamic parameterization.
    pub parameterization: Parameterization,
    /// The γ rule used for edges without `dbar`.
    pub gamma_rule: GammaRule,
    /// Checkpoint times for the summary, s (the end is always added).
    pub checkpoints: Vec<f64>,
    /// The true arm (the same for every agent; the controllers know its geometry but not its
    /// masses nor θk).
    pub plant: ArmParams,
    /// Gains of every agent.
    pub gains: Gains<f64>,
    /// The common desired trajectory.
    pub trajectory: Circle<f64>,
    /// Agents, in id order.
    pub agents: Vec<AgentSpec>,
}

impl Scenario {
    /// The built-in paper scenario.
    pub fn paper() -> Self {
        Self::parse(PAPER_TOML, "<built-in paper>").expect("the built-in paper scenario is valid")
    }

    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: file.clone(),
            line: None,
            field: "(file)".into(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, &file)
    }

    /// Parses and validates scenario text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ScenarioError> {
        let raw: RawScenario = toml::from_str(text).map_err(|e| ScenarioError {
            file: file.into(),
            line: e.span().map(|s| line_of(text, s.start)),
            field: "(toml)".into(),
            message: e.message().trim().to_string(),
        })?;
        Validator { text, file }.scenario(raw)
    }

    /// Number of ticks after t = 0: the run computes ticks 0..=ticks() and integrates
    /// the plants over the first ticks() of them.
    pub fn ticks(&self) -> u64 {
        (self.duration / self.period).round() as u64
    }

    /// Number of dynamic parameters.
    pub fn n_theta_d(&self) -> usize {
        self.parameterization.len(self.plant.g)
    }

    /// The true θd for the parameterization.
    pub fn true_theta_d(&self) -> Vec<f64> {
        match self.parameterization {
            Parameterization::Masses => vec![self.plant.m1, self.plant.m2],
            Parameterization::Standard => self.plant.standard()[..self.n_theta_d()].to_vec(),
        }
    }

    /// Every edge as (receiver i, edge).
    pub fn edges(&self) -> impl Iterator<Item = (AgentId, &Edge)> {
        self.agents
            .iter()
            .flat_map(|a| a.neighbours.iter().map(move |e| (a.id, e)))
    }

    /// The largest delay on any edge, s.
    pub fn max_delay(&self) -> f64 {
        self.edges().map(|(_, e)| e.delay.max()).fold(0.0, f64::max)
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

// ---- the file's shape ----------------------------------------------------------------------

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    duration: Spanned<f64>,
    period: Spanned<f64>,
    substeps: Spanned<i64>,
    record_every: Spanned<i64>,
    form: FormName,
    parameterization: Parameterization,
    gamma_rule: GammaRule,
    checkpoints: Spanned<Vec<f64>>,
    plant: Spanned<ArmParams>,
    gains: RawGains,
    trajectory: RawCircle,
    delays: std::collections::BTreeMap<String, Spanned<RawDelay>>,
    agents: Vec<Spanned<RawAgent>>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "kebab-case")]
enum FormName {
    Literal,
    ChainRule,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGains {
    k1: Spanned<f64>,
    k2: Spanned<f64>,
    k3: Spanned<f64>,
    gamma_d: Spanned<f64>,
    gamma_k: Spanned<f64>,
    alpha: Spanned<f64>,
    beta: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCircle {
    centre: [f64; 2],
    radius: Spanned<f64>,
    phase: f64,
    omega: f64,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct RawDelay {
    offset: f64,
    amplitude: f64,
    omega: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAgent {
    id: Spanned<i64>,
    q0: Spanned<[f64; 2]>,
    theta_k0: Spanned<[f64; 2]>,
    theta_d0: Spanned<Vec<f64>>,
    neighbours: Vec<Spanned<RawEdge>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEdge {
    from: Spanned<i64>,
    weight: Spanned<f64>,
    delay: Spanned<String>,
    dbar: Option<Spanned<f64>>,
}

// ---- validation ----------------------------------------------------------------------------

struct Validator<'a> {
    text: &'a str,
    file: &'a str,
}

impl Validator<'_> {
    fn err<T>(
        &self,
        span: std::ops::Range<usize>,
        field: &str,
        message: impl Into<String>,
    ) -> Result<T, ScenarioError> {
        Err(ScenarioError {
            file: self.file.into(),
            line: Some(line_of(self.text, span.start)),
            field: field.into(),
            message: message.into(),
        })
    }

    fn positive(&self, v: &Spanned<f64>, field: &str) -> Result<f64, ScenarioError> {
        let x = *v.get_ref();
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            self.err(
                v.span(),
                field,
                format!("must be finite and positive, got {x}"),
            )
        }
    }

    fn finite<const K: usize>(
        &self,
        v: &Spanned<[f64; K]>,
        field: &str,
    ) -> Result<[f64; K], ScenarioError> {
        let x = *v.get_ref();
        if x.iter().all(|c| c.is_finite()) {
            Ok(x)
        } else {
            self.err(v.span(), field, format!("must be finite, got {x:?}"))
        }
    }

    fn count(&self, v: &Spanned<i64>, field: &str) -> Result<u32, ScenarioError> {
        match u32::try_from(*v.get_ref()) {
            Ok(n) if n >= 1 => Ok(n),
            _ => self.err(
                v.span(),
                field,
                format!("must be a whole number >= 1, got {}", v.get_ref()),
            ),
        }
    }

    fn scenario(&self, raw: RawScenario) -> Result<Scenario, ScenarioError> {
        let duration = self.positive(&raw.duration, "duration")?;
        let period = self.positive(&raw.period, "period")?;
        if period > duration {
            return self.err(raw.period.span(), "period", "is longer than the duration");
        }
        let ticks = duration / period;
        if (ticks - ticks.round()).abs() > 1e-9 * ticks.max(1.0) {
            return self.err(
                raw.duration.span(),
                "duration",
                format!("{duration} s is not a whole number of periods of {period} s"),
            );
        }
        let substeps = self.count(&raw.substeps, "substeps")?;
        let record_every = self.count(&raw.record_every, "record_every")?;
        let checkpoints = raw.checkpoints.get_ref().clone();
        if let Some(bad) = checkpoints.iter().find(|c| !(c.is_finite() && **c > 0.0)) {
            return self.err(
                raw.checkpoints.span(),
                "checkpoints",
                format!("times must be positive, got {bad}"),
            );
        }
        let plant = *raw.plant.get_ref();
        let p = &plant;
        let lengths = [
            ("l1", p.l1),
            ("l2", p.l2),
            ("lc1", p.lc1),
            ("lc2", p.lc2),
            ("m1", p.m1),
            ("m2", p.m2),
        ];
        for (name, v) in lengths {
            if !(v.is_finite() && v > 0.0) {
                return self.err(
                    raw.plant.span(),
                    &format!("plant.{name}"),
                    format!("must be finite and positive, got {v}"),
                );
            }
        }
        for (name, v) in [("l0", p.l0), ("g", p.g)] {
            if !(v.is_finite() && v >= 0.0) {
                return self.err(
                    raw.plant.span(),
                    &format!("plant.{name}"),
                    format!("must be finite and >= 0, got {v}"),
                );
            }
        }
        let g = &raw.gains;
        let gains = Gains {
            k1: self.positive(&g.k1, "gains.k1")?,
            k2: self.positive(&g.k2, "gains.k2")?,
            k3: self.positive(&g.k3, "gains.k3")?,
            gamma_d: self.positive(&g.gamma_d, "gains.gamma_d")?,
            gamma_k: self.positive(&g.gamma_k, "gains.gamma_k")?,
            alpha: self.positive(&g.alpha, "gains.alpha")?,
            beta: self.positive(&g.beta, "gains.beta")?,
        };
        let tr = &raw.trajectory;
        let trajectory = Circle {
            centre: tr.centre,
            radius: self.positive(&tr.radius, "trajectory.radius")?,
            phase: tr.phase,
            omega: tr.omega,
        };
        if !(trajectory.centre.iter().all(|c| c.is_finite())
            && tr.phase.is_finite()
            && tr.omega.is_finite())
        {
            return self.err(
                tr.radius.span(),
                "trajectory",
                "centre, phase and omega must be finite",
            );
        }
        for (name, d) in &raw.delays {
            let RawDelay {
                offset,
                amplitude,
                omega,
            } = *d.get_ref();
            let field = format!("delays.{name}");
            if !(offset.is_finite() && amplitude.is_finite() && omega.is_finite()) {
                return self.err(
                    d.span(),
                    &field,
                    "offset, amplitude and omega must be finite",
                );
            }
            if amplitude < 0.0 || omega < 0.0 {
                return self.err(d.span(), &field, "amplitude and omega must be >= 0");
            }
            if amplitude * omega >= 1.0 {
                return self.err(d.span(), &field, format!(
                    "delay rate bound A*omega = {} reaches 1: samples would arrive out of order (eq. 13 needs d_dot < 1)",
                    amplitude * omega
                ));
            }
        }
        let n = raw.agents.len();
        if n == 0 {
            return self.err(0..0, "agents", "at least one agent is needed");
        }
        if n >= usize::from(u16::MAX) {
            return self.err(
                0..0,
                "agents",
                format!("{n} agents: at most {} are supported", u16::MAX - 1),
            );
        }
        let n_theta = raw.parameterization.len(plant.g);
        let mut agents = Vec::with_capacity(n);
        for (k, a) in raw.agents.iter().enumerate() {
            agents.push(self.agent(k, n, a.get_ref(), &raw, n_theta)?);
        }
        Ok(Scenario {
            name: raw.name,
            duration,
            period,
            substeps,
            record_every,
            form: match raw.form {
                FormName::Literal => Form::Literal,
                FormName::ChainRule => Form::ChainRule,
            },
            parameterization: raw.parameterization,
            gamma_rule: raw.gamma_rule,
            checkpoints,
            plant,
            gains,
            trajectory,
            agents,
        })
    }

    fn agent(
        &self,
        k: usize,
        n: usize,
        a: &RawAgent,
        raw: &RawScenario,
        n_theta: usize,
    ) -> Result<AgentSpec, ScenarioError> {
        let at = format!("agents[{k}]");
        if *a.id.get_ref() != k as i64 + 1 {
            return self.err(
                a.id.span(),
                &format!("{at}.id"),
                format!(
                    "agents must be numbered 1..{n} in order; expected {}, got {}",
                    k + 1,
                    a.id.get_ref()
                ),
            );
        }
        let id = AgentId::from_index(k);
        let q0 = self.finite(&a.q0, &format!("{at}.q0"))?;
        let theta_k0 = self.finite(&a.theta_k0, &format!("{at}.theta_k0"))?;
        let theta_d0 = a.theta_d0.get_ref().clone();
        if theta_d0.len() != n_theta || !theta_d0.iter().all(|x| x.is_finite()) {
            return self.err(
                a.theta_d0.span(),
                &format!("{at}.theta_d0"),
                format!(
                    "needs {n_theta} finite values for parameterization {:?} (g = {}), got {:?}",
                    raw.parameterization,
                    raw.plant.get_ref().g,
                    theta_d0
                ),
            );
        }
        if a.neighbours.len() > MAX_NEIGHBOURS {
            return self.err(
                a.id.span(),
                &format!("{at}.neighbours"),
                format!(
                    "{} neighbours exceed the controller capacity of {MAX_NEIGHBOURS}",
                    a.neighbours.len()
                ),
            );
        }
        let mut neighbours: Vec<Edge> = Vec::with_capacity(a.neighbours.len());
        for (e, edge) in a.neighbours.iter().enumerate() {
            let edge = edge.get_ref();
            let field = |f: &str| format!("{at}.neighbours[{e}].{f}");
            let from = *edge.from.get_ref();
            if from < 1 || from > n as i64 {
                return self.err(
                    edge.from.span(),
                    &field("from"),
                    format!("agent {from} does not exist (agents are 1..{n})"),
                );
            }
            let from = AgentId::from_index(from as usize - 1);
            if from == id {
                return self.err(
                    edge.from.span(),
                    &field("from"),
                    format!("agent {id} cannot be its own neighbour"),
                );
            }
            if neighbours.iter().any(|o| o.from == from) {
                return self.err(
                    edge.from.span(),
                    &field("from"),
                    format!("duplicate edge ({id}, {from}): agent {from} is listed twice"),
                );
            }
            let weight = self.positive(&edge.weight, &field("weight"))?;
            let name = edge.delay.get_ref();
            let Some(class) = raw.delays.get(name) else {
                let known: Vec<&str> = raw.delays.keys().map(String::as_str).collect();
                return self.err(
                    edge.delay.span(),
                    &field("delay"),
                    format!("unknown delay class `{name}` (defined: {known:?})"),
                );
            };
            let RawDelay {
                offset,
                amplitude,
                omega,
            } = *class.get_ref();
            let delay = Delay {
                offset,
                amplitude,
                omega,
            };
            let dbar = match &edge.dbar {
                Some(d) => {
                    let v = *d.get_ref();
                    if !(0.0..=1.0).contains(&v) {
                        return self.err(
                            d.span(),
                            &field("dbar"),
                            format!("must lie in [0, 1] (eq. 13), got {v}"),
                        );
                    }
                    v
                }
                None => {
                    let v = match raw.gamma_rule {
                        GammaRule::Amplitude => amplitude,
                        GammaRule::RateBound => delay.rate_bound(),
                    };
                    if v > 1.0 {
                        return self.err(edge.delay.span(), &field("delay"), format!(
                            "gamma rule {:?} gives dbar = {v} > 1, so gamma2 < 0; give `dbar` explicitly", raw.gamma_rule
                        ));
                    }
                    v
                }
            };
            neighbours.push(Edge {
                from,
                weight,
                delay_name: name.clone(),
                delay,
                dbar,
            });
        }
        Ok(AgentSpec {
            id,
            q0,
            theta_k0,
            theta_d0,
            neighbours,
        })
    }
}

#[cfg(test)]
mod tests {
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
            "period = 0.001           # controller period h, s (SPEC §4)\n",
            "",
        ));
        assert!(e.message.contains("period"), "{e}");
        assert!(e.line.is_some());
    }

    #[test]
    fn non_positive_gain_names_the_field_and_line() {
        let text = paper_with("k3 = 55.0", "k3 = -55.0");
        let e = error_of(&text);
        assert_eq!(e.field, "gains.k3");
        assert_eq!(e.line, Some(line_containing(&text, "k3 = -55.0")));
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
            "x = { offset = 0.3, amplitude = 0.5, omega = 0.5 }",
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
}
