//! What `sim-host check` reports about a scenario: the graph's strongly connected components,
//! the delays (ranges, clamping, rate bounds) and the coupling gains. docs/SPEC.md §8's errata are
//! reported, not hidden.

use crate::Scenario;
use serde::Serialize;
use shared::AgentId;
use std::fmt::Write as _;

/// Findings about one edge (i, j): j → i.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EdgeFinding {
    /// Receiver i.
    pub to: AgentId,
    /// Sender j.
    pub from: AgentId,
    /// w_ij.
    pub weight: f64,
    /// Delay class.
    pub delay: String,
    /// Smallest and largest delay over the run (after clamping), s.
    pub delay_range: [f64; 2],
    /// Fraction of the run's ticks at which c + A sin(ωt) < 0 was clamped to 0.
    pub clamped_fraction: f64,
    /// |ḋ| ≤ this bound (A ω).
    pub rate_bound: f64,
    /// d̄ used for the γ's.
    pub dbar: f64,
    /// Fraction of the run's ticks at which a sample of the run is due (before, the delay
    /// reaches back past tick 0 and the receiver holds the prehistory).
    pub due_fraction: f64,
    /// Expected fraction of the samples sent that arrive: the impairment's loss (independent,
    /// bursty in its stationary state, outages over the run) taken away.
    pub arriving_fraction: f64,
    /// γ_ij,1.
    pub gamma1: f64,
    /// γ_ij,2.
    pub gamma2: f64,
}

/// Everything `check` finds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Findings {
    /// Agents.
    pub agents: usize,
    /// Edges.
    pub edges: usize,
    /// Strongly connected components (agent numbers, each sorted; larger components first).
    pub components: Vec<Vec<AgentId>>,
    /// Whether the graph is strongly connected (the paper assumes it).
    pub strongly_connected: bool,
    /// Agents whose samples nobody receives.
    pub silent_agents: Vec<AgentId>,
    /// Per edge.
    pub edge_findings: Vec<EdgeFinding>,
    /// Warnings a user should read.
    pub warnings: Vec<Warning>,
}

/// Tarjan's strongly connected components of the graph whose arcs run sender → receiver.
pub fn components(scenario: &Scenario) -> Vec<Vec<AgentId>> {
    let n = scenario.agents.len();
    let mut out_arcs = vec![Vec::new(); n];
    for (to, e) in scenario.edges() {
        out_arcs[e.from.index()].push(to.index());
    }
    // Tarjan's algorithm with an explicit call stack (vertex, next arc), so a long ring of
    // generated agents cannot overflow the thread's stack.
    let mut index: Vec<Option<usize>> = vec![None; n];
    let mut low = vec![0usize; n];
    let mut on_stack = vec![false; n];
    let mut stack: Vec<usize> = Vec::new();
    let mut found: Vec<Vec<AgentId>> = Vec::new();
    let mut next = 0usize;
    for root in 0..n {
        if index[root].is_some() {
            continue;
        }
        let mut calls: Vec<(usize, usize)> = vec![(root, 0)];
        index[root] = Some(next);
        low[root] = next;
        next += 1;
        stack.push(root);
        on_stack[root] = true;
        while let Some(top) = calls.last_mut() {
            let v = top.0;
            if let Some(&w) = out_arcs[v].get(top.1) {
                top.1 += 1;
                match index[w] {
                    None => {
                        index[w] = Some(next);
                        low[w] = next;
                        next += 1;
                        stack.push(w);
                        on_stack[w] = true;
                        calls.push((w, 0));
                    }
                    Some(iw) if on_stack[w] => low[v] = low[v].min(iw),
                    Some(_) => {}
                }
                continue;
            }
            calls.pop();
            if let Some(&(parent, _)) = calls.last() {
                low[parent] = low[parent].min(low[v]);
            }
            if Some(low[v]) == index[v] {
                let mut c = Vec::new();
                while let Some(w) = stack.pop() {
                    on_stack[w] = false;
                    c.push(AgentId::from_index(w));
                    if w == v {
                        break;
                    }
                }
                c.sort_unstable();
                found.push(c);
            }
        }
    }
    found.sort_by(|a, b| b.len().cmp(&a.len()).then(a.cmp(b)));
    found
}

/// Something about a scenario a user should know before running it.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Warning {
    /// The graph is not strongly connected, which the paper's analysis assumes.
    NotStronglyConnected {
        /// Its strongly connected components.
        components: Vec<Vec<AgentId>>,
    },
    /// Nobody receives this agent's samples.
    SendsToNobody {
        /// The agent.
        agent: AgentId,
    },
    /// These edges' delays go negative and are clamped at 0 (receiver, sender).
    ClampedDelays {
        /// The edges.
        edges: Vec<(AgentId, AgentId)>,
    },
    /// Some d̄ differ from the delay-rate bound A ω of eq. 13.
    DbarIsNotTheRateBound,
    /// `form = literal` while delays vary: q̈_r is not the derivative of q̇_r.
    LiteralFormWithVaryingDelays,
    /// An agent whose estimated Jacobian starts close to singular.
    NearSingularStart {
        /// The agent.
        agent: AgentId,
        /// det Ĵ(θ̂k(0), q(0)).
        det: f64,
    },
    /// These edges (almost) never deliver a sample of the run: their delay reaches past the
    /// run's start for most of it, or their impairment loses nearly every sample (receiver,
    /// sender, the expected fraction of ticks with a fresh sample).
    RarelyDelivers {
        /// The edges.
        edges: Vec<(AgentId, AgentId, f64)>,
    },
    /// A controller period past the stable region of the paper's gains.
    LongPeriod {
        /// h, s.
        period: f64,
    },
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotStronglyConnected { components } => write!(
                f,
                "the graph is not strongly connected (components {components:?}); the paper's analysis assumes it is"
            ),
            Self::SendsToNobody { agent } => write!(f, "agent {agent} sends to nobody"),
            Self::ClampedDelays { edges } => {
                let list: Vec<String> = edges.iter().map(|(i, j)| format!("({i},{j})")).collect();
                write!(
                    f,
                    "delays on {} edges go negative and are clamped at 0: {}",
                    edges.len(),
                    list.join(" ")
                )
            }
            Self::DbarIsNotTheRateBound => f.write_str(
                "some d_bar differ from the delay-rate bound A*omega of eq. 13 (the paper's printed gammas use d_bar = A)",
            ),
            Self::LiteralFormWithVaryingDelays => f.write_str(
                "form = literal: (15) as printed omits the (1 - d_dot) factor of the delayed term, so q_r'' is not the derivative of q_r' while delays vary; form = chain-rule includes it (docs/SPEC.md §8)",
            ),
            Self::NearSingularStart { agent, det } => write!(
                f,
                "agent {agent} starts with det Ĵ(θ̂k(0), q(0)) = {det:.2e}: close to singular, its first ticks may be refused or its torques large"
            ),
            Self::RarelyDelivers { edges } => {
                let list: Vec<String> = edges
                    .iter()
                    .map(|(i, j, p)| format!("({i},{j}): {:.1} %", 100.0 * p))
                    .collect();
                write!(
                    f,
                    "{} edges deliver a sample of the run at fewer than {:.0} % of the ticks (a delay past the run's start, or a loss near 1): {}",
                    edges.len(),
                    100.0 * RARELY,
                    list.join(" ")
                )
            }
            Self::LongPeriod { period } => write!(
                f,
                "controller period h = {period} s: with the paper's gains the loop is only about 2x inside its stability limit at h = 1 ms; near 2 ms it no longer converges (docs/SPEC.md §7)"
            ),
        }
    }
}

/// A start with |det Ĵ| below this draws [`Warning::NearSingularStart`].
pub const NEAR_SINGULAR: f64 = 1e-2;

/// An edge that delivers a fresh sample at fewer than this fraction of the ticks draws
/// [`Warning::RarelyDelivers`].
pub const RARELY: f64 = 0.05;

/// The expected fraction of an edge's samples that `i` lets arrive over a run of `duration` s:
/// independent loss, the bursty chain in its stationary state (bad with probability
/// p_gb / (p_gb + p_bg)), and the outages' share of the run.
fn arriving(i: Option<&crate::Impairment>, duration: f64) -> f64 {
    let Some(i) = i else { return 1.0 };
    let independent = 1.0 - i.loss.unwrap_or(0.0);
    let burst = i.burst.map_or(1.0, |b| {
        let to_bad = b.good_to_bad + b.bad_to_good;
        let bad = if to_bad > 0.0 {
            b.good_to_bad / to_bad
        } else {
            0.0
        };
        1.0 - (bad * b.loss_bad + (1.0 - bad) * b.loss_good)
    });
    let out: f64 = i
        .outages
        .iter()
        .map(|[a, b]| (b.min(duration) - a.max(0.0)).max(0.0))
        .sum();
    let outage = if duration > 0.0 {
        (1.0 - out / duration).clamp(0.0, 1.0)
    } else {
        1.0
    };
    independent * burst * outage
}

/// A period longer than this draws [`Warning::LongPeriod`], s.
pub const LONG_PERIOD: f64 = 1.5e-3;

fn warnings(
    scenario: &Scenario,
    components: &[Vec<AgentId>],
    silent: &[AgentId],
    edges: &[EdgeFinding],
) -> Vec<Warning> {
    let mut w = Vec::new();
    if components.len() != 1 {
        w.push(Warning::NotStronglyConnected {
            components: components.to_vec(),
        });
    }
    w.extend(silent.iter().map(|&agent| Warning::SendsToNobody { agent }));
    let clamped: Vec<(AgentId, AgentId)> = edges
        .iter()
        .filter(|f| f.clamped_fraction > 0.0)
        .map(|f| (f.to, f.from))
        .collect();
    if !clamped.is_empty() {
        w.push(Warning::ClampedDelays { edges: clamped });
    }
    if edges.iter().any(|f| (f.dbar - f.rate_bound).abs() > 1e-12) {
        w.push(Warning::DbarIsNotTheRateBound);
    }
    if scenario.form == controller::Form::Literal && edges.iter().any(|f| f.rate_bound > 0.0) {
        w.push(Warning::LiteralFormWithVaryingDelays);
    }
    for a in &scenario.agents {
        let det = crate::validate::start_det(&scenario.plant, a.q0, a.theta_k0);
        if det.abs() < NEAR_SINGULAR {
            w.push(Warning::NearSingularStart { agent: a.id, det });
        }
    }
    let rare: Vec<(AgentId, AgentId, f64)> = edges
        .iter()
        .map(|f| (f.to, f.from, f.due_fraction * f.arriving_fraction))
        .filter(|&(_, _, p)| p < RARELY)
        .collect();
    if !rare.is_empty() {
        w.push(Warning::RarelyDelivers { edges: rare });
    }
    if scenario.period > LONG_PERIOD {
        w.push(Warning::LongPeriod {
            period: scenario.period,
        });
    }
    w
}

/// Most ticks per edge the delay findings look at (all of them in a shorter run).
pub const CHECKED_TICKS: u64 = 100_000;
/// Most delay evaluations of one check over all edges: a large graph looks at fewer ticks per
/// edge (never fewer than [`MIN_CHECKED_TICKS`]), so a check costs the same whatever its size.
pub const CHECKED_SAMPLES: u64 = 2_000_000;
/// Fewest ticks per edge the delay findings look at (all of them in a shorter run).
pub const MIN_CHECKED_TICKS: u64 = 1_000;

/// Analyses a scenario over its whole duration.
pub fn check(scenario: &Scenario) -> Findings {
    check_ticks(scenario, scenario.ticks())
}

/// Analyses a scenario over ticks 0..=`ticks` (what a run simulated before it ended).
pub fn check_ticks(scenario: &Scenario, ticks: u64) -> Findings {
    let comps = components(scenario);
    let strongly_connected = comps.len() == 1;
    let n = scenario.agents.len();
    let mut sends = vec![false; n];
    for (_, e) in scenario.edges() {
        sends[e.from.index()] = true;
    }
    let silent_agents: Vec<AgentId> = AgentId::all(n).filter(|a| !sends[a.index()]).collect();
    let edges = scenario.edges().count().max(1) as u64;
    let per_edge = (CHECKED_SAMPLES / edges).clamp(MIN_CHECKED_TICKS, CHECKED_TICKS);
    // Every tick of a short run; evenly spaced ticks of a longer one, so that a check costs the
    // same whatever the duration.
    let stride = (ticks + 1).div_ceil(per_edge).max(1);
    let edge_findings: Vec<EdgeFinding> = scenario
        .edges()
        .map(|(to, e)| {
            let (mut lo, mut hi, mut clamped, mut seen) = (f64::INFINITY, 0.0f64, 0u64, 0u64);
            let mut due = 0u64;
            for k in (0..=ticks).step_by(stride as usize) {
                let t = shared::tick_time(k as i64, scenario.period);
                let d = e.delay.at(t);
                lo = lo.min(d);
                hi = hi.max(d);
                let (sample, was_clamped) = e.sample_number(k, scenario.period);
                clamped += u64::from(was_clamped);
                due += u64::from(sample >= 0);
                seen += 1;
            }
            let (gamma1, gamma2) = e.gammas();
            EdgeFinding {
                to,
                from: e.from,
                weight: e.weight,
                delay: e.delay_name.clone(),
                delay_range: [lo, hi],
                clamped_fraction: clamped as f64 / seen as f64,
                rate_bound: e.delay.rate_bound(),
                dbar: e.dbar,
                gamma1,
                gamma2,
                due_fraction: due as f64 / seen as f64,
                arriving_fraction: arriving(e.impairment.as_ref(), scenario.duration),
            }
        })
        .collect();
    let warnings = warnings(scenario, &comps, &silent_agents, &edge_findings);
    Findings {
        agents: n,
        edges: edge_findings.len(),
        components: comps,
        strongly_connected,
        silent_agents,
        edge_findings,
        warnings,
    }
}

impl Findings {
    /// Human-readable report.
    pub fn render(&self, scenario: &Scenario) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "scenario `{}`: {} agents, {} edges, {} s at h = {} s",
            scenario.name, self.agents, self.edges, scenario.duration, scenario.period
        );
        let _ = writeln!(s, "strongly connected components: {:?}", self.components);
        let _ = writeln!(
            s,
            "strongly connected: {}",
            if self.strongly_connected { "yes" } else { "NO" }
        );
        let _ = writeln!(s, "\nedge (i<-j)  w     delay  d range [s]       clamped  |d_dot|<=  d_bar  gamma1  gamma2");
        for f in &self.edge_findings {
            let _ = writeln!(
                s,
                "({},{})        {:<5} {:<6} [{:.3}, {:.3}]    {:>6.1}%  {:<9.3} {:<6.3} {:<7.3} {:.3}",
                f.to, f.from, f.weight, f.delay, f.delay_range[0], f.delay_range[1], 100.0 * f.clamped_fraction, f.rate_bound, f.dbar, f.gamma1, f.gamma2
            );
        }
        if !self.warnings.is_empty() {
            let _ = writeln!(s, "\nwarnings:");
            for w in &self.warnings {
                let _ = writeln!(s, "- {w}");
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_generated_ring_is_one_component_without_deep_recursion() {
        let g = crate::generate::Generate {
            agents: 20_000,
            chords: 0,
            seed: 3,
            duration: 0.01,
        };
        let (_, s) = crate::generate::generate(&g).unwrap();
        let c = components(&s);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].len(), 20_000);
    }
}
