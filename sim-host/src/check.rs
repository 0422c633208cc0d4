//! What `sim-host check` reports about a scenario: the graph's strongly connected components,
//! the delays (ranges, clamping, rate bounds) and the coupling gains. SPEC §8's errata are
//! reported, not hidden.

use crate::network::Network;
use crate::scenario::Scenario;
use serde::Serialize;
use shared::AgentId;
use std::fmt::Write as _;

/// Findings about one edge (i, j): j → i.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EdgeFinding {
    /// Receiver i.
    pub to: u16,
    /// Sender j.
    pub from: u16,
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
    pub components: Vec<Vec<u16>>,
    /// Whether the graph is strongly connected (the paper assumes it).
    pub strongly_connected: bool,
    /// Agents whose samples nobody receives.
    pub silent_agents: Vec<u16>,
    /// Per edge.
    pub edge_findings: Vec<EdgeFinding>,
    /// Warnings a user should read.
    pub warnings: Vec<String>,
}

/// Tarjan's strongly connected components of the graph whose arcs run sender → receiver.
pub fn components(scenario: &Scenario) -> Vec<Vec<u16>> {
    let n = scenario.agents.len();
    let mut out_arcs = vec![Vec::new(); n];
    for (to, e) in scenario.edges() {
        out_arcs[e.from.index()].push(to.index());
    }
    struct Tarjan<'a> {
        arcs: &'a [Vec<usize>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on_stack: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        found: Vec<Vec<u16>>,
    }
    impl Tarjan<'_> {
        fn visit(&mut self, v: usize) {
            self.index[v] = Some(self.next);
            self.low[v] = self.next;
            self.next += 1;
            self.stack.push(v);
            self.on_stack[v] = true;
            for k in 0..self.arcs[v].len() {
                let w = self.arcs[v][k];
                match self.index[w] {
                    None => {
                        self.visit(w);
                        self.low[v] = self.low[v].min(self.low[w]);
                    }
                    Some(iw) if self.on_stack[w] => self.low[v] = self.low[v].min(iw),
                    Some(_) => {}
                }
            }
            if Some(self.low[v]) == self.index[v] {
                let mut c = Vec::new();
                while let Some(w) = self.stack.pop() {
                    self.on_stack[w] = false;
                    c.push(AgentId::from_index(w).get());
                    if w == v {
                        break;
                    }
                }
                c.sort_unstable();
                self.found.push(c);
            }
        }
    }
    let mut t = Tarjan {
        arcs: &out_arcs,
        index: vec![None; n],
        low: vec![0; n],
        on_stack: vec![false; n],
        stack: Vec::new(),
        next: 0,
        found: Vec::new(),
    };
    for v in 0..n {
        if t.index[v].is_none() {
            t.visit(v);
        }
    }
    t.found.sort_by(|a, b| b.len().cmp(&a.len()).then(a.cmp(b)));
    t.found
}

/// Analyses a scenario.
pub fn check(scenario: &Scenario) -> Findings {
    let comps = components(scenario);
    let strongly_connected = comps.len() == 1;
    let n = scenario.agents.len();
    let mut sends = vec![false; n];
    for (_, e) in scenario.edges() {
        sends[e.from.index()] = true;
    }
    let silent_agents: Vec<u16> = (0..n)
        .filter(|&i| !sends[i])
        .map(|i| AgentId::from_index(i).get())
        .collect();
    let ticks = scenario.ticks();
    let edge_findings: Vec<EdgeFinding> = scenario
        .edges()
        .map(|(to, e)| {
            let (mut lo, mut hi, mut clamped) = (f64::INFINITY, 0.0f64, 0u64);
            for k in 0..=ticks {
                let t = k as f64 * scenario.period;
                let d = e.delay.at(t);
                lo = lo.min(d);
                hi = hi.max(d);
                clamped += u64::from(Network::sample_number(k, scenario.period, &e.delay).1);
            }
            let (gamma1, gamma2) = e.gammas();
            EdgeFinding {
                to: to.get(),
                from: e.from.get(),
                weight: e.weight,
                delay: e.delay_name.clone(),
                delay_range: [lo, hi],
                clamped_fraction: clamped as f64 / (ticks + 1) as f64,
                rate_bound: e.delay.rate_bound(),
                dbar: e.dbar,
                gamma1,
                gamma2,
            }
        })
        .collect();
    let mut warnings = Vec::new();
    if !strongly_connected {
        warnings.push(format!(
            "the graph is not strongly connected (components {comps:?}); the paper's analysis assumes it is"
        ));
    }
    for a in &silent_agents {
        warnings.push(format!("agent {a} sends to nobody"));
    }
    let clamped: Vec<String> = edge_findings
        .iter()
        .filter(|f| f.clamped_fraction > 0.0)
        .map(|f| format!("({},{})", f.to, f.from))
        .collect();
    if !clamped.is_empty() {
        warnings.push(format!(
            "delays on {} edges go negative and are clamped at 0: {}",
            clamped.len(),
            clamped.join(" ")
        ));
    }
    let amplitude_rule = edge_findings
        .iter()
        .any(|f| (f.dbar - f.rate_bound).abs() > 1e-12);
    if amplitude_rule {
        warnings.push("some d_bar differ from the delay-rate bound A*omega of eq. 13 (the paper's printed gammas use d_bar = A)".into());
    }
    if scenario.form == controller::Form::Literal
        && edge_findings.iter().any(|f| f.rate_bound > 0.0)
    {
        warnings.push(
            "form = literal: (15) as printed omits the (1 - d_dot) factor of the delayed term, so q_r'' is not the derivative of q_r' while delays vary; form = chain-rule includes it (SPEC §8)".into(),
        );
    }
    if scenario.period > 1.5e-3 {
        warnings.push(format!(
            "controller period h = {} s: with the paper's gains the loop is only about 2x inside its stability limit at h = 1 ms; near 2 ms it no longer converges (SPEC §7)",
            scenario.period
        ));
    }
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
