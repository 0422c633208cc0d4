//! `summary.json` and `report.md` of a run.

use crate::agents::{ControllerKind, FloatType};
use crate::check::Findings;
use crate::hil::clock::Tail;
use crate::hil::host::HilSummary;
use crate::metrics::{Checkpoint, Convergence};
use crate::network::EdgeStats;
use crate::sim::FaultLog;
use serde::Serialize;
use std::fmt::Write as _;

/// Everything a run reports. `complete` is false for a failed or interrupted run: its
/// figures and CSV then end at `simulated_s`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Whether every tick of the requested duration ran.
    pub complete: bool,
    /// `complete`, `failed` or `interrupted`.
    pub ending: String,
    /// The failure, if any.
    pub error: Option<String>,
    /// Scenario name.
    pub scenario: String,
    /// `paper` or `baseline`.
    pub controller: ControllerKind,
    /// The controllers' float type.
    pub float: FloatType,
    /// Transport mode.
    pub mode: String,
    /// `literal` or `chain-rule`.
    pub form: String,
    /// `masses` or `standard`.
    pub parameterization: String,
    /// Controller period, s.
    pub period_s: f64,
    /// Requested simulated duration, s.
    pub duration_s: f64,
    /// Simulated time actually reached, s.
    pub simulated_s: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Metrics at the checkpoints and at the end.
    pub checkpoints: Vec<Checkpoint>,
    /// Convergence times.
    pub convergence: Vec<Convergence>,
    /// The first tick with a NaN or infinite error, if any.
    pub first_non_finite_tick: Option<u64>,
    /// True θk.
    pub true_theta_k: [f64; 2],
    /// True θd.
    pub true_theta_d: Vec<f64>,
    /// Per agent, θ̂k and θ̂d at the end.
    pub final_estimates: Vec<FinalEstimate>,
    /// Graph and delay findings (as `sim-host check`).
    pub graph: Findings,
    /// What the network delivered per edge.
    pub network: Vec<EdgeStats>,
    /// Whether any agent had a fault during the run (a complete run may still be faulted: in
    /// the HIL modes a lost or refusing agent is recorded and the run goes on).
    pub faulted: bool,
    /// Per agent, the ticks with fault bits.
    pub faults: Vec<FaultLog>,
    /// Timing and faults of a hardware-in-the-loop run.
    pub hil: Option<HilSummary>,
    /// Wall time of the simulation loop (no figures), s.
    pub wall_time_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
}

/// One agent's final estimates.
#[derive(Clone, Debug, Serialize)]
pub struct FinalEstimate {
    /// Agent number.
    pub agent: u16,
    /// θ̂k.
    pub theta_k: [f64; 2],
    /// θ̂d.
    pub theta_d: Vec<f64>,
}

fn opt(v: Option<f64>) -> String {
    v.map(|t| format!("{t:.3}"))
        .unwrap_or_else(|| "not reached".into())
}

/// The metrics table (markdown) of a summary.
pub fn table(s: &Summary) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "| t [s] | track RMS [m] | track max [m] | observer max [m] | sync RMS [m] | sync max [m] | θk err max | θd err max | peak τ1 [N m] | peak τ2 [N m] |");
    let _ = writeln!(m, "|---|---|---|---|---|---|---|---|---|---|");
    for c in &s.checkpoints {
        let e = &c.errors;
        let _ = writeln!(
            m,
            "| {:.2} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.2} | {:.2} |",
            c.t, e.tracking.rms, e.tracking.max, e.observer.max, e.synchronization.rms, e.synchronization.max, e.theta_k.max, e.theta_d.max, c.peak_tau[0], c.peak_tau[1]
        );
    }
    m
}

/// `report.md`: the run, its table, convergence, findings and figures.
pub fn markdown(s: &Summary, figures: &[String]) -> String {
    let mut m = String::new();
    let _ = writeln!(
        m,
        "# Run report: scenario `{}`, controller `{:?}`\n",
        s.scenario, s.controller
    );
    if !s.complete {
        let _ = writeln!(
            m,
            "**PARTIAL RUN ({}):** {}\n",
            s.ending,
            s.error.as_deref().unwrap_or("stopped")
        );
    }
    if s.faulted {
        let _ = writeln!(
            m,
            "**FAULTS:** agents faulted during the run; see the Faults table below.\n"
        );
    }
    let _ = writeln!(
        m,
        "Mode `{}`, controllers in `{:?}`, form `{}`, parameterization `{}`, h = {} s, simulated {:.3} s of {:.3} s in {} ticks; wall time {:.3} s (real-time factor {:.0}).\n",
        s.mode,
        s.float, s.form, s.parameterization, s.period_s, s.simulated_s, s.duration_s, s.ticks, s.wall_time_s, s.real_time_factor
    );
    let _ = writeln!(m, "## Errors at the checkpoints\n\nNorms per agent (tracking ‖x_i − x_d‖, observer ‖x̂_i − x_i‖), per pair (synchronization ‖x_i − x_j‖); RMS and max over agents or pairs at that instant; peak torques over [0, t].\n");
    m.push_str(&table(s));
    let _ = writeln!(m, "\n## Convergence (time after which the maximum stays below)\n\n| threshold [m] | tracking [s] | observer [s] | synchronization [s] |\n|---|---|---|---|");
    for c in &s.convergence {
        let _ = writeln!(
            m,
            "| {:.0e} | {} | {} | {} |",
            c.threshold,
            opt(c.tracking),
            opt(c.observer),
            opt(c.synchronization)
        );
    }
    let _ = writeln!(m, "\n## Final estimates\n\nTrue θk = {:?}, true θd = {:?}.\n\n| agent | θ̂k | θ̂d |\n|---|---|---|", s.true_theta_k, s.true_theta_d);
    for f in &s.final_estimates {
        let th: Vec<String> = f.theta_d.iter().map(|v| format!("{v:.4}")).collect();
        let _ = writeln!(
            m,
            "| {} | ({:.4}, {:.4}) | ({}) |",
            f.agent,
            f.theta_k[0],
            f.theta_k[1],
            th.join(", ")
        );
    }
    let _ = writeln!(
        m,
        "\n## Graph and delays\n\nStrongly connected components: {:?} (strongly connected: {}).\n",
        s.graph.components, s.graph.strongly_connected
    );
    for w in &s.graph.warnings {
        let _ = writeln!(m, "- {w}");
    }
    if s.faults.iter().any(|f| f.ticks > 0) {
        let _ = writeln!(m, "\n## Faults\n\n| agent | faulted ticks | flags | first | last |\n|---|---|---|---|---|");
        for f in s.faults.iter().filter(|f| f.ticks > 0) {
            let _ = writeln!(
                m,
                "| {} | {} | {:#x} | {:?} | {:?} |",
                f.agent, f.ticks, f.flags, f.first_tick, f.last_tick
            );
        }
    }
    if let Some(h) = &s.hil {
        let _ = writeln!(
            m,
            "\n## Hardware in the loop (`{}`, run `{}`)\n",
            h.mode, h.run
        );
        let _ = writeln!(m, "| quantity | count | p50 [µs] | p99 [µs] | p99.9 [µs] | max [µs] |\n|---|---|---|---|---|---|");
        let rows: [(&str, &Tail); 5] = [
            ("tick round trip (lockstep)", &h.tick_round_trip),
            ("input → output", &h.input_to_output),
            ("core step", &h.step),
            ("host wake-up lateness (realtime)", &h.host_lateness),
            ("agent wake-up lateness (realtime)", &h.agent_lateness),
        ];
        for (name, t) in rows.iter().filter(|(_, t)| t.count > 0) {
            let _ = writeln!(
                m,
                "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
                t.count, t.p50_us, t.p99_us, t.p999_us, t.max_us
            );
        }
        let _ = writeln!(
            m,
            "\nRealtime host stalls (wake-ups > 10 periods late, counted apart): {} ({:.3} s). Realtime overruns: {}. Lost agents: {}. Allocations in the agents' own loop code after start-up: {:?}; inside iceoryx2 (one per published sample, and the host-liveness checks): {:?}.",
            h.host_stalls, h.host_stall_s, h.overruns, h.lost.len(), h.agent_allocations, h.agent_transport_allocations
        );
        for l in &h.lost {
            let _ = writeln!(
                m,
                "- agent {} lost at tick {}: {}{}",
                l.agent,
                l.tick,
                l.reason,
                if l.restarted { " (restarted)" } else { "" }
            );
        }
        for n in &h.rt {
            let _ = writeln!(m, "- --rt: {n}");
        }
    }
    if !figures.is_empty() {
        let _ = writeln!(m, "\n## Figures\n");
        for f in figures {
            let _ = writeln!(m, "![{f}](figures/{f})\n");
        }
    }
    m
}
