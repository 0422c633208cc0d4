//! `report.md`: the run, its metrics table, convergence, estimates, graph findings, faults,
//! HIL timing and figures, one section function each.

use crate::{HilSummary, RecordingSummary, Summary};
use std::fmt::Write as _;
use timing::Tail;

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

fn heading(m: &mut String, s: &Summary) {
    let _ = writeln!(
        m,
        "# Run report: scenario `{}`, controller `{}`\n",
        s.scenario,
        name(&s.controller)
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
        "Mode `{}`, controllers in `{}`, form `{}`, parameterization `{}`, h = {} s, simulated {:.3} s of {:.3} s in {} ticks; wall time {:.3} s (real-time factor {:.0}).\n",
        name(&s.mode), name(&s.float), name(&s.form), name(&s.parameterization),
        s.period_s, s.simulated_s, s.duration_s, s.ticks, s.wall_time_s, s.real_time_factor
    );
}

/// An enum's name as `summary.json` spells it.
fn name<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

fn errors(m: &mut String, s: &Summary) {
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
}

fn estimates(m: &mut String, s: &Summary) {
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
}

fn graph(m: &mut String, s: &Summary) {
    let _ = writeln!(
        m,
        "\n## Graph and delays\n\nStrongly connected components: {:?} (strongly connected: {}).\n",
        s.graph.components, s.graph.strongly_connected
    );
    for w in &s.graph.warnings {
        let _ = writeln!(m, "- {w}");
    }
}

/// A section with one count per agent, `column` its name; none when every count is 0.
fn per_agent_counts(m: &mut String, heading: &str, column: &str, counts: &[u64]) {
    if !counts.iter().any(|&n| n > 0) {
        return;
    }
    let _ = writeln!(m, "\n## {heading}\n\n| agent | {column} |\n|---|---|");
    for (agent, n) in shared::AgentId::all(counts.len()).zip(counts) {
        let _ = writeln!(m, "| {agent} | {n} |");
    }
}

fn saturation(m: &mut String, s: &Summary) {
    if let Some(limit) = s.torque_limit {
        let heading = format!("Actuator saturation (|τ| ≤ {limit:?} N m)");
        per_agent_counts(m, &heading, "saturated ticks", &s.saturated_ticks);
    }
}

fn projection(m: &mut String, s: &Summary) {
    per_agent_counts(
        m,
        "θ̂k projected into its box",
        "projected ticks",
        &s.projected_ticks,
    );
}

fn faults(m: &mut String, s: &Summary) {
    if !s.faults.iter().any(|f| f.ticks > 0) {
        return;
    }
    let _ = writeln!(
        m,
        "\n## Faults\n\n| agent | faulted ticks | flags | first | last |\n|---|---|---|---|---|"
    );
    for f in s.faults.iter().filter(|f| f.ticks > 0) {
        let _ = writeln!(
            m,
            "| {} | {} | {:#x} ({}) | {:?} | {:?} |",
            f.agent,
            f.ticks,
            f.flags.bits(),
            f.flag_names.join(", "),
            f.first_tick,
            f.last_tick
        );
    }
}

fn hil(m: &mut String, s: &Summary, h: &HilSummary) {
    let _ = writeln!(
        m,
        "\n## Hardware in the loop (`{}`, run `{}`)\n",
        name(&s.mode),
        h.run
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
    let trigger = h.trigger.map_or(String::new(), |t| {
        format!(", agents triggered by {t:?}").to_lowercase()
    });
    let _ = writeln!(
        m,
        "\nWaiting: {:?}{trigger}; {} processes on {} CPUs. Realtime host stalls (wake-ups > {} periods late, counted apart): {} ({:.3} s). Realtime overruns: {}. Lost agents: {}. Allocations after start-up: host loop {}; the agents' own loop code {:?}; inside iceoryx2 in the agents {:?}.",
        h.wait, h.processes, h.cores, timing::STALL_PERIODS, h.host_stalls, h.host_stall_s, h.overruns, h.lost.len(), h.host_allocations, h.agent_allocations, h.agent_transport_allocations
    );
    for l in &h.lost {
        let _ = writeln!(
            m,
            "- agent {} lost at tick {}: {}{}{}",
            l.agent,
            l.tick,
            l.reason,
            l.error
                .as_deref()
                .map_or(String::new(), |e| format!(" ({e})")),
            if l.restarted { " (restarted)" } else { "" }
        );
    }
    for n in &h.rt {
        let _ = writeln!(m, "- --rt: {n}");
    }
    firmware(m, &h.firmware, h.firmware_board);
    if let Some(p) = &h.peer {
        peer(m, p);
    }
}

/// A `--neighbours peer` run: what the real network added to the scenario's delays.
fn peer(m: &mut String, p: &crate::PeerSummary) {
    let _ = writeln!(
        m,
        "\n## Neighbour data peer to peer\n\nThe agents carried their samples to each other and applied the scenario's delays themselves. Peer samples refused per agent: {:?}. Transit per receiver output (a neighbour's publishing → the receiver's step that took it, largest of the samples since its previous output):\n",
        p.refused
    );
    let _ = writeln!(
        m,
        "| receiver | outputs | p50 [µs] | p99 [µs] | max [µs] |\n|---|---|---|---|---|"
    );
    for (i, t) in p.transit.iter().enumerate() {
        let _ = writeln!(
            m,
            "| {} | {} | {:.1} | {:.1} | {:.1} |",
            i + 1,
            t.count,
            t.p50_us,
            t.p99_us,
            t.max_us
        );
    }
    let _ = writeln!(m, "\n| edge | ticks a sample was due | ticks short (the one due had not arrived) | largest shortfall [ticks] |\n|---|---|---|---|");
    for e in &p.edges {
        let _ = writeln!(
            m,
            "| {} → {} | {} | {} | {} |",
            e.from, e.to, e.due_ticks, e.short_ticks, e.max_shortfall_ticks
        );
    }
}

/// The processor-in-the-loop agents: what their firmware and serial link reported.
fn firmware(m: &mut String, fw: &[crate::FirmwareSummary], board: Option<settings::Board>) {
    if fw.is_empty() {
        return;
    }
    let on = match board.map(serde_json::to_value) {
        Some(Ok(serde_json::Value::String(b))) => format!("`{b}` under QEMU"),
        _ => "a board".to_owned(),
    };
    let _ = writeln!(m, "\n## Firmware in the loop ({on}, serial link)\n");
    let _ = writeln!(m, "| agent | step instructions p50 / p99 / max | link round trip p50 / p99 [µs] | bytes per tick | overruns | frame errors (target / host) | duplicates | gaps | stale replies | retransmissions | safe entries |\n|---|---|---|---|---|---|---|---|---|---|---|");
    for f in fw {
        let (i, l) = (&f.step_instructions, &f.link_round_trip);
        let _ = writeln!(
            m,
            "| {} | {} / {} / {} | {:.0} / {:.0} | {} | {} | {} / {} | {} | {} | {} | {} | {} |",
            f.agent,
            i.p50,
            i.p99,
            i.max,
            l.p50_us,
            l.p99_us,
            f.bytes_per_tick.p50,
            f.counters.overruns,
            f.counters.target_frame_errors,
            f.counters.host_frame_errors,
            f.counters.duplicates,
            f.counters.gaps,
            f.counters.stale_replies,
            f.counters.retransmissions,
            f.counters.safe_entries
        );
    }
    let _ = writeln!(m, "\nInstructions are the firmware's own count: on a Cortex-M its SysTick estimate under QEMU's instruction-counting clock (`-icount shift=0`), on RISC-V `minstret`; on a board SysTick counts cycles. What they cost in time on a chip is docs/PORTING.md's matrix. The link round trip includes the wait for the firmware's next 1 kHz timer tick.");
}

fn figures(m: &mut String, files: &[String]) {
    if files.is_empty() {
        return;
    }
    let _ = writeln!(m, "\n## Figures\n");
    for f in files {
        let _ = writeln!(m, "![{f}](figures/{f})\n");
    }
}

/// `report.md`: the run, its table, convergence, findings, faults, HIL timing and `figures`
/// (file names under `figures/`).
pub fn markdown(s: &Summary, figure_files: &[String]) -> String {
    let mut m = String::new();
    heading(&mut m, s);
    errors(&mut m, s);
    estimates(&mut m, s);
    graph(&mut m, s);
    faults(&mut m, s);
    saturation(&mut m, s);
    projection(&mut m, s);
    if let Some(h) = &s.hil {
        hil(&mut m, s, h);
    }
    if let Some(r) = &s.recording {
        recording(&mut m, r);
    }
    figures(&mut m, figure_files);
    m
}

/// The MCAP file and the live view: where they are, how to open them, what was dropped.
fn recording(m: &mut String, r: &RecordingSummary) {
    let _ = writeln!(m, "\n## Recording\n");
    if let Some(path) = &r.mcap {
        let size = r
            .mcap_bytes
            .map_or_else(|| "not closed".into(), |b| format!("{b} bytes"));
        let _ = writeln!(
            m,
            "MCAP file `{path}` ({size}, {} messages, zstd chunks). Open it in Foxglove \
             (File → Open local file, or drag it in), or read it with any MCAP reader \
             (`mcap info {path}`, Python's `mcap` package). Channels: `/run`, `/agent/I`, \
             `/edge/J_to_I`, `/log`, `/arms/transforms` and `/arms/scene` (the 3D panel), `/hil` \
             in the HIL modes; the run's settings are its `run` metadata, the scenario and this \
             summary its attachments.\n",
            r.mcap_messages
        );
    }
    if let Some(addr) = &r.foxglove {
        let _ = writeln!(
            m,
            "Live view served at `ws://{addr}` (Foxglove: Open connection → Foxglove WebSocket): \
             {} viewer(s), {} messages sent, {} dropped for slow viewers.\n",
            r.viewers, r.viewer_messages, r.viewer_dropped
        );
    }
    let _ = writeln!(
        m,
        "The tick loop queued {} records ({} dropped on a full queue, {} waits for room; {} \
         allocations in the loop's tap); the encoder was busy {:.3} s.",
        r.queued, r.dropped, r.waited, r.tap_allocations, r.encode_s
    );
}
