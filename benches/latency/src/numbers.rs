//! `latency numbers`: the README's "Numbers" list and docs/HIL.md's table of wait strategies,
//! from what `scripts/measure.sh` ran, read back typed: each run's `summary.json` (the fields
//! used, [`Summary`]), this harness's own JSON (`step`, `ipc`, `scale`: the structs that wrote
//! them), and `facts.txt`, the `key=value` lines of what the script timed or counted itself.
//! The script only runs commands; every figure is picked and formatted here.

use crate::{IpcFigures, ScaleRow, StepFigures};
use pil_host::ports::Measured;
use serde::de::DeserializeOwned;
use serde::Deserialize;
use settings::Wait;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use timing::{Spread, Tail};

/// Why the numbers cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum NumbersError {
    /// A file that cannot be read.
    #[error("{}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        cause: std::io::Error,
    },
    /// A file that cannot be written.
    #[error("{}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        cause: std::io::Error,
    },
    /// A file that is not what its writer writes.
    #[error("{}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        #[source]
        cause: serde_json::Error,
    },
    /// A figure the files do not hold.
    #[error("{}: no {what}", path.display())]
    Missing {
        /// The file.
        path: PathBuf,
        /// The figure.
        what: String,
    },
    /// A run that did not run every tick.
    #[error("{}: not a complete run", path.display())]
    Incomplete {
        /// Its summary.
        path: PathBuf,
    },
    /// docs/HIL.md without a table's marker.
    #[error("{}: no `{marker}` line", path.display())]
    NoTable {
        /// The file.
        path: PathBuf,
        /// The marker looked for.
        marker: &'static str,
    },
}

/// The fields of a run's `summary.json` the numbers use (`report::Summary` writes them).
#[derive(Deserialize)]
pub struct Summary {
    complete: bool,
    wall_time_s: f64,
    #[serde(default)]
    checkpoints: Vec<Checkpoint>,
    #[serde(default)]
    convergence: Vec<Convergence>,
    hil: Option<HilSummary>,
    recording: Option<Recording>,
}

/// `summary.json`'s `recording` (`report::RecordingSummary`).
#[derive(Deserialize)]
struct Recording {
    mcap_bytes: Option<u64>,
    mcap_messages: u64,
    dropped: u64,
    tap_allocations: u64,
    viewers: u64,
    viewer_messages: u64,
    viewer_dropped: u64,
    encode_s: f64,
}

#[derive(Deserialize)]
struct Checkpoint {
    t: f64,
    errors: Errors,
}

#[derive(Deserialize)]
struct Errors {
    tracking: Stat,
}

#[derive(Deserialize)]
struct Stat {
    max: f64,
}

#[derive(Deserialize)]
struct Convergence {
    threshold: f64,
    tracking: Option<f64>,
}

#[derive(Deserialize)]
struct HilSummary {
    tick_round_trip: Tail,
    input_to_output: Tail,
    host_lateness: Tail,
    host_stalls: u64,
    overruns: u64,
    host_allocations: u64,
    #[serde(default)]
    firmware: Vec<FirmwareSummary>,
}

#[derive(Deserialize)]
struct FirmwareSummary {
    link_round_trip: Tail,
    step_instructions: Spread,
    bytes_per_tick: Spread,
}

/// `path` as the JSON of `T`.
fn read<T: DeserializeOwned>(path: &Path) -> Result<T, NumbersError> {
    let text = std::fs::read_to_string(path).map_err(|cause| NumbersError::Read {
        path: path.to_path_buf(),
        cause,
    })?;
    serde_json::from_str(&text).map_err(|cause| NumbersError::Parse {
        path: path.to_path_buf(),
        cause,
    })
}

/// The measured runs in `dir`.
struct Runs {
    dir: PathBuf,
    facts: BTreeMap<String, String>,
}

impl Runs {
    /// The runs in `dir`, with its `facts.txt`.
    fn of(dir: &Path) -> Result<Self, NumbersError> {
        let facts_path = dir.join("facts.txt");
        let text = std::fs::read_to_string(&facts_path).map_err(|cause| NumbersError::Read {
            path: facts_path,
            cause,
        })?;
        Ok(Self {
            dir: dir.to_path_buf(),
            facts: facts(&text),
        })
    }

    /// The summary of run `name`, which must be complete.
    fn summary(&self, name: &str) -> Result<Summary, NumbersError> {
        let path = self.dir.join(name).join("summary.json");
        let s: Summary = read(&path)?;
        if !s.complete {
            return Err(NumbersError::Incomplete { path });
        }
        Ok(s)
    }

    /// The recording part of run `name`'s summary.
    fn recording(&self, name: &str) -> Result<Recording, NumbersError> {
        self.summary(name)?
            .recording
            .ok_or_else(|| self.missing(&format!("{name}/summary.json"), "recording"))
    }

    /// The HIL part of run `name`'s summary.
    fn hil(&self, name: &str) -> Result<HilSummary, NumbersError> {
        self.summary(name)?
            .hil
            .ok_or_else(|| self.missing(&format!("{name}/summary.json"), "hil"))
    }

    /// Fact `key` of `facts.txt`.
    fn fact(&self, key: &str) -> Result<&str, NumbersError> {
        self.facts
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| self.missing("facts.txt", key))
    }

    fn missing(&self, file: &str, what: &str) -> NumbersError {
        NumbersError::Missing {
            path: self.dir.join(file),
            what: what.to_owned(),
        }
    }
}

/// `key=value` lines (blank lines and `#` comments skipped).
fn facts(text: &str) -> BTreeMap<String, String> {
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_owned(), v.trim().to_owned()))
        .collect()
}

/// `x` to three significant digits, as C's `%.3g` writes it.
fn g3(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let e = x.abs().log10().floor() as i32;
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_owned()
        } else {
            s
        }
    };
    if (-4..3).contains(&e) {
        trim(format!("{:.*}", (2 - e) as usize, x))
    } else {
        let s = format!("{x:.2e}");
        let (m, exp) = s.split_once('e').expect("scientific");
        let exp: i32 = exp.parse().expect("an exponent");
        format!(
            "{}e{}{:02}",
            trim(m.to_owned()),
            if exp < 0 { '-' } else { '+' },
            exp.abs()
        )
    }
}

/// p50, p99 and p99.9 of `t`, µs.
fn tail3(t: &Tail) -> String {
    format!(
        "p50 {:.0} µs, p99 {:.0} µs, p99.9 {:.0} µs",
        t.p50_us, t.p99_us, t.p999_us
    )
}

/// The median and range of `v` (five runs).
fn spread(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    format!(
        "{:.1}× (five 2 s runs: {:.2}–{:.2}×)",
        v[v.len() / 2],
        v[0],
        v[v.len() - 1]
    )
}

/// The row of wait strategy `wait` in `ipc`.
fn row<'a>(
    ipc: &'a IpcFigures,
    wait: Wait,
    runs: &Runs,
) -> Result<&'a crate::WaitRow, NumbersError> {
    ipc.rows.iter().find(|r| r.wait == wait).ok_or_else(|| {
        runs.missing(
            "ipc.json",
            &format!("row of --wait {}", settings::flag_value(&wait)),
        )
    })
}

/// The numbers list (markdown) of the runs in `dir`.
pub fn numbers(dir: &Path) -> Result<String, NumbersError> {
    let runs = Runs::of(dir)?;
    let f = |k| runs.fact(k);
    let inproc = runs.summary("in-process")?;
    runs.summary("in-process-figures")?;
    let lock = runs.summary("lockstep")?;
    let rt = runs.hil("realtime")?;
    let track20 = inproc
        .checkpoints
        .iter()
        .find(|c| (c.t - 20.0).abs() < 1e-9)
        .ok_or_else(|| runs.missing("in-process/summary.json", "checkpoint at 20 s"))?
        .errors
        .tracking
        .max;
    let below = runs
        .summary("long")?
        .convergence
        .iter()
        .find(|c| c.threshold == 1e-3)
        .and_then(|c| c.tracking)
        .ok_or_else(|| runs.missing("long/summary.json", "convergence below 1e-3"))?;
    let step: StepFigures = read(&dir.join("step.json"))?;
    let ipc: IpcFigures = read(&dir.join("ipc.json"))?;
    let spin = row(&ipc, Wait::SpinThenWait, &runs)?;
    let allocs: u64 = ipc
        .rows
        .iter()
        .flat_map(|r| {
            [
                &r.lockstep_1_agent,
                &r.lockstep_6_agents,
                &r.realtime_event_triggered_6_agents,
            ]
        })
        .map(|h| {
            h.host_allocations
                + h.agent_allocations.iter().sum::<u64>()
                + h.agent_transport_allocations.iter().sum::<u64>()
        })
        .sum();
    let scale = |name: &str| -> Result<ScaleRow, NumbersError> {
        let rows: Vec<ScaleRow> = read(&dir.join(name))?;
        rows.into_iter()
            .next()
            .ok_or_else(|| runs.missing(name, "row"))
    };
    let five: Vec<ScaleRow> = (1..=5)
        .map(|i| scale(&format!("scale-{i}.json")))
        .collect::<Result<_, _>>()?;
    let big = scale("scale10k.json")?;
    let lock_tick = lock
        .hil
        .as_ref()
        .ok_or_else(|| runs.missing("lockstep/summary.json", "hil"))?
        .tick_round_trip
        .p50_us;

    let mut s = String::new();
    let w = &mut s;
    // Writing to a String cannot fail.
    let _ = writeln!(
        w,
        "Measured by `bash scripts/measure.sh` on: {}",
        f("machine")?
    );
    let _ = writeln!(w);
    let _ = writeln!(
        w,
        "- The 20 s paper run, wall time of the whole command: in-process {} s without figures,",
        f("inproc_s")?
    );
    let _ = writeln!(w, "  {} s with the 8 figures; lockstep over iceoryx2 {} s and realtime {} s, both without figures.", f("figures_s")?, f("lockstep_s")?, f("realtime_s")?);
    let _ = writeln!(w, "  The tick loop alone (summary.json `wall_time_s`, recording included): in-process {:.3} s, lockstep {:.2} s.", inproc.wall_time_s, lock.wall_time_s);
    let _ = writeln!(w, "- Paper run: largest tracking error {} m at 20 s; below 1e-3 m from {below:.1} s (60 s run).", g3(track20));
    let _ = writeln!(w, "- One controller step (f64, 3 neighbours, bare core on recorded inputs): p50 {:.0} ns, p99 {:.0} ns", step.tail.p50_ns, step.tail.p99_ns);
    let _ = writeln!(
        w,
        "  over {} timed calls; {} instructions per step (valgrind).",
        step.tail.calls,
        f("instructions")?
    );
    let _ = writeln!(w, "- HIL lockstep tick, 6 agents (`latency ipc`, default `--wait spin-then-wait`): p50 {:.1} µs (`--wait event`:", spin.lockstep_6_agents.tick_round_trip.p50_us);
    let _ = writeln!(w, "  {:.0} µs); in the 20 s run {lock_tick:.0} µs. One agent: {:.1} µs against a raw busy transport round trip of {:.1} µs.", row(&ipc, Wait::Event, &runs)?.lockstep_6_agents.tick_round_trip.p50_us, spin.lockstep_1_agent.tick_round_trip.p50_us, row(&ipc, Wait::Busy, &runs)?.raw_round_trip.p50_ns / 1e3);
    let _ = writeln!(w, "  Realtime, six agents at 1 kHz, input → output p50: {:.0} µs event-triggered, {:.0} µs time-triggered.", spin.realtime_event_triggered_6_agents.input_to_output.p50_us, ipc.realtime_time_triggered_6_agents.input_to_output.p50_us);
    let _ = writeln!(
        w,
        "  Allocations after start-up in every HIL process, transport included: {allocs}."
    );
    let _ = writeln!(
        w,
        "- Realtime 20 s run: host wake-up lateness p99 {:.0} µs, {} VM stalls counted apart.",
        rt.host_lateness.p99_us, rt.host_stalls
    );
    let _ = writeln!(w, "- 1,024 generated agents in process, the tick shared by {} CPUs: {} real time bare, {} with", f("cpus")?, spread(five.iter().map(|r| r.real_time_factor).collect()), spread(five.iter().map(|r| r.recorded_real_time_factor).collect()));
    let _ = writeln!(
        w,
        "  recording; 10,000 agents: {:.2}× and {:.2}×.",
        big.real_time_factor, big.recorded_real_time_factor
    );
    let _ = writeln!(w, "- Recording: {}", recording(&runs, &rt)?);
    let _ = writeln!(w, "- Cortex-M4F under QEMU: {}", firmware(&runs)?);
    let _ = writeln!(w, "- Across two hosts (network namespaces through sim-link, `bash scripts/multihost-demo.sh`, `multihost-demo`): {}", across_hosts(&runs)?);
    Ok(s)
}

/// The recording's figures: the paper run's file and its cost, the realtime run with a viewer
/// and with one that never reads, against `rt` (the realtime run without).
fn recording(runs: &Runs, rt: &HilSummary) -> Result<String, NumbersError> {
    let file = runs.recording("in-process-mcap")?;
    let bytes = file
        .mcap_bytes
        .ok_or_else(|| runs.missing("in-process-mcap/summary.json", "recording.mcap_bytes"))?;
    let mut s = format!(
        "the 20 s paper run's MCAP file (`--mcap`) {:.1} MB, {} messages ({:.0} kB and {:.1} ms of the\n  encoder thread's time per simulated second); the whole in-process command {} s ({} s without);\n  the tick loop's tap allocated {}.",
        bytes as f64 / 1e6,
        file.mcap_messages,
        bytes as f64 / 20.0 / 1e3,
        file.encode_s / 20.0 * 1e3,
        runs.fact("mcap_s")?,
        runs.fact("inproc_s")?,
        file.tap_allocations,
    );
    if let Ok(why) = runs.fact("viewer_missing") {
        s.push_str(&format!(" Live view: {why}"));
        return Ok(s);
    }
    let viewed = runs.hil("realtime-viewer")?;
    let live = runs.recording("realtime-viewer")?;
    let stalled = runs.recording("realtime-stalled")?;
    let stalled_hil = runs.hil("realtime-stalled")?;
    s.push_str(&format!(
        "\n  Realtime 20 s run with a Foxglove viewer on every channel (`--foxglove`, and `--mcap`): host wake-up\n  lateness p99 {:.0} µs ({:.0} µs without), input → output p50 {:.0} µs ({:.0} µs), {} late answers ({}),\n  host allocations {}; {} messages to {} viewer, {} dropped. A viewer that never reads: {} of its\n  messages dropped, {} records dropped from the file, {} late answers, host allocations {}.",
        viewed.host_lateness.p99_us,
        rt.host_lateness.p99_us,
        viewed.input_to_output.p50_us,
        rt.input_to_output.p50_us,
        viewed.overruns,
        rt.overruns,
        viewed.host_allocations,
        live.viewer_messages,
        live.viewers,
        live.viewer_dropped,
        stalled.viewer_dropped,
        stalled.dropped,
        stalled_hil.overruns,
        stalled_hil.host_allocations,
    ));
    Ok(s)
}

/// docs/HIL.md's table of the realtime run without and with a viewer, after its
/// `<!-- viewer-table` line.
fn viewer_table(runs: &Runs) -> Result<Vec<String>, NumbersError> {
    let tail = |t: &Tail| format!("{:.0} | {:.0} | {:.0}", t.p50_us, t.p99_us, t.p999_us);
    let mut rows = vec![
        "| realtime 20 s run | host wake-up lateness p50 / p99 / p99.9 µs | input → output p50 / p99 / p99.9 µs | late answers | VM stalls | host allocations | viewer messages sent / dropped |".to_owned(),
        "|---|---|---|---|---|---|---|".to_owned(),
    ];
    for (name, what) in [
        ("realtime", "no recording"),
        ("realtime-viewer", "`--mcap` and a viewer on every channel"),
        ("realtime-stalled", "`--mcap` and a viewer that never reads"),
    ] {
        let summary = runs.summary(name)?;
        let h = summary
            .hil
            .ok_or_else(|| runs.missing(&format!("{name}/summary.json"), "hil"))?;
        let sent = match summary.recording {
            Some(r) => format!("{} / {}", r.viewer_messages, r.viewer_dropped),
            None => "—".into(),
        };
        rows.push(format!(
            "| {what} | {} | {} | {} | {} | {} | {sent} |",
            tail(&h.host_lateness).replace(" | ", " / "),
            tail(&h.input_to_output).replace(" | ", " / "),
            h.overruns,
            h.host_stalls,
            h.host_allocations,
        ));
    }
    Ok(rows)
}

/// The firmware's figures, or why there are none.
fn firmware(runs: &Runs) -> Result<String, NumbersError> {
    let f = |k| runs.fact(k);
    if let Ok(why) = f("firmware_missing") {
        return Ok(why.to_owned());
    }
    let one = runs.hil("pil1")?;
    let six = runs.hil("pil6")?;
    let fw = one
        .firmware
        .first()
        .ok_or_else(|| runs.missing("pil1/summary.json", "firmware"))?;
    let link6 = six
        .firmware
        .iter()
        .map(|f| f.link_round_trip.p50_us)
        .fold(f64::NAN, f64::max);
    // `ports --json` (scripts/ports.sh's measurements): the Cortex-M4F's row, then the others.
    let ports: Vec<Measured> = read(&runs.dir.join("ports.json"))?;
    let m4f = ports
        .iter()
        .find(|p| p.board == pil_host::ports::name(settings::Board::Mps2An386))
        .ok_or_else(|| runs.missing("ports.json", "the mps2-an386 row"))?;
    let others: Vec<String> = ports
        .iter()
        .filter(|p| p != &m4f)
        .map(|p| {
            format!(
                "{} ({}, {}) {}",
                p.board, p.test.core, p.test.float, p.test.literal.p50
            )
        })
        .collect();
    let t = &m4f.test;
    Ok(format!(
        "{} instructions per literal-form f32 step ({} chain-rule), {} bytes of stack, {} bytes of\n  controller state, {} bytes of flash for the step and its math (self-test, QEMU instruction count;\n  `bash scripts/ports.sh`); literal steps on the other boards: {}.\n  Processor in the loop (`--float f32 --firmware 1`, lockstep, 20 s): {} s; link round trip {:.1} ms p50, {:.1} ms p99,\n  {} bytes per tick, the step {} instructions (p50); all six agents on firmware: link p50 up to {:.1} ms",
        t.literal.p50,
        t.chain_rule.p50,
        t.literal.stack,
        t.state,
        m4f.flash,
        others.join(", "),
        f("pil1_s")?,
        fw.link_round_trip.p50_us / 1e3,
        fw.link_round_trip.p99_us / 1e3,
        fw.bytes_per_tick.p50,
        fw.step_instructions.p50,
        link6 / 1e3
    ))
}

/// The runs across namespaces, or why there are none.
fn across_hosts(runs: &Runs) -> Result<String, NumbersError> {
    if let Ok(why) = runs.fact("multihost_missing") {
        return Ok(why.to_owned());
    }
    // Each demo's folder holds the host's outputs in `run/` (multihost::demo::RUN).
    let (mh, same, rt) = (
        runs.summary("mh/run")?,
        runs.summary("mh-same/run")?,
        runs.hil("mh-rt/run")?,
    );
    let hil = |s: &Summary, name: &str| {
        s.hil
            .as_ref()
            .map(|h| tail3(&h.tick_round_trip))
            .ok_or_else(|| runs.missing(name, "hil"))
    };
    Ok(format!(
        "lockstep tick round trip {}, the 20 s run's loop\n  {:.1} s, the CSV equal to in-process (one host on the same topics, `--same-host`: {},\n  {:.1} s); realtime at 250 Hz, event-triggered: input → output {}",
        hil(&mh, "mh/run/summary.json")?,
        mh.wall_time_s,
        hil(&same, "mh-same/run/summary.json")?,
        same.wall_time_s,
        tail3(&rt.input_to_output)
    ))
}

/// docs/HIL.md's table of every wait strategy (the lines after its `<!-- ipc-table` marker up
/// to the next blank line), rewritten from `ipc.json` in `dir`.
pub fn rewrite_table(dir: &Path, doc: &Path) -> Result<(), NumbersError> {
    let ipc: IpcFigures = read(&dir.join("ipc.json"))?;
    let raw = |t: &benches::timing::TailReport| {
        format!(
            "{:.1} | {:.1} | {:.1}",
            t.p50_ns / 1e3,
            t.p99_ns / 1e3,
            t.p999_ns / 1e3
        )
    };
    let tail = |t: &Tail| format!("{:.1} | {:.1} | {:.1}", t.p50_us, t.p99_us, t.p999_us);
    let mut rows = vec![
        "| wait | path | p50 | p99 | p99.9 |".to_owned(),
        "|---|---|---|---|---|".to_owned(),
    ];
    for (w, name) in ipc.event_wakeups.iter().zip([
        "Unix-datagram backend (no data)",
        "semaphore backend (a poll)",
    ]) {
        rows.push(format!(
            "| — | iceoryx2 event wake-up round trip, {name} | {} |",
            raw(&w.round_trip)
        ));
    }
    for r in &ipc.rows {
        let wait = settings::flag_value(&r.wait);
        let (one, six) = (
            &r.lockstep_1_agent.tick_round_trip,
            &r.lockstep_6_agents.tick_round_trip,
        );
        rows.push(format!(
            "| {wait} | raw transport round trip (boards, one pong process) | {} |",
            raw(&r.raw_round_trip)
        ));
        rows.push(format!(
            "| {wait} | lockstep tick, 1 agent / 6 agents | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} |",
            one.p50_us, six.p50_us, one.p99_us, six.p99_us, one.p999_us, six.p999_us
        ));
        rows.push(format!(
            "| {wait} | realtime input → output, 6 agents, event-triggered | {} |",
            tail(&r.realtime_event_triggered_6_agents.input_to_output)
        ));
    }
    rows.push(format!(
        "| spin-then-wait | realtime input → output, 6 agents, time-triggered | {} |",
        tail(&ipc.realtime_time_triggered_6_agents.input_to_output)
    ));
    let text = std::fs::read_to_string(doc).map_err(|cause| NumbersError::Read {
        path: doc.to_path_buf(),
        cause,
    })?;
    let text = splice(&text, "<!-- ipc-table", &rows, doc)?;
    let text = match Runs::of(dir).and_then(|runs| viewer_table(&runs)) {
        Ok(viewer) => splice(&text, "<!-- viewer-table", &viewer, doc)?,
        // Without the tests' clients there is no viewer run to show: the table stays.
        Err(e) => {
            eprintln!("docs/HIL.md's viewer table not rewritten: {e}");
            text
        }
    };
    std::fs::write(doc, text).map_err(|cause| NumbersError::Write {
        path: doc.to_path_buf(),
        cause,
    })
}

/// `text` with the lines after the line starting with `marker`, up to the next empty line,
/// replaced by `rows`.
fn splice(
    text: &str,
    marker: &'static str,
    rows: &[String],
    doc: &Path,
) -> Result<String, NumbersError> {
    let mut lines: Vec<&str> = text.split('\n').collect();
    let start = lines
        .iter()
        .position(|l| l.starts_with(marker))
        .ok_or_else(|| NumbersError::NoTable {
            path: doc.to_path_buf(),
            marker,
        })?;
    let end = (start + 1..lines.len())
        .find(|&i| lines[i].is_empty())
        .unwrap_or(lines.len());
    lines.splice(start + 1..end, rows.iter().map(String::as_str));
    Ok(lines.join("\n"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_significant_digits_as_printf_writes_them() {
        for (x, s) in [
            (0.008_642_1, "0.00864"),
            (8.64, "8.64"),
            (8.6, "8.6"),
            (123.4, "123"),
            (1234.0, "1.23e+03"),
            (0.000_012_34, "1.23e-05"),
            (0.000_1, "0.0001"),
            (-0.5, "-0.5"),
        ] {
            assert_eq!(g3(x), s, "{x}");
        }
    }

    #[test]
    fn facts_are_key_value_lines() {
        let f = facts("# a comment\na=1\n\nmachine = 2 vCPU, x=y\n");
        assert_eq!(f["a"], "1");
        assert_eq!(f["machine"], "2 vCPU, x=y");
        assert_eq!(f.len(), 2);
    }

    #[test]
    fn the_median_and_range_of_five_runs() {
        assert_eq!(
            spread(vec![3.91, 3.5, 3.8, 3.7, 3.85]),
            "3.8× (five 2 s runs: 3.50–3.91×)"
        );
    }
}
