//! Two test hosts on this machine (network namespaces joined by a veth pair, each with its own
//! /dev/shm): the run's host on one, its six agents on the other, `sim-link` on both
//! (`multihost::demo`, the program `multihost-demo`). Needs root; where namespaces cannot be
//! made, each test says so and passes without running, except under `CI=true`: CI runs as
//! root, and a skip there would hide that the tests never ran.

use multihost::demo::{self, DemoArgs, DemoError, HostEnd, Outcome, Where};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::sync::Mutex;
use std::time::Duration;

/// One demo at a time: two at once would share the two CPUs and the lockstep time-outs.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The longest a demo may take before it counts as hung, s (the longest here takes about
/// 25 s); the demo then stops everything and fails.
const HUNG_AFTER_S: &str = "180";

/// What a demo came to and, when the host lived to write it, its summary.json.
struct Demo {
    outcome: Outcome,
    summary: Option<serde_json::Value>,
}

impl Demo {
    /// The summary, which a run that completed has.
    fn summary(&self) -> &serde_json::Value {
        self.summary.as_ref().expect("the host wrote summary.json")
    }

    /// From the fault to the last agent on host B stopping by itself.
    fn agents_stopped_after(&self) -> Duration {
        self.outcome
            .agents_stopped_after
            .expect("a fault that silenced the host, timed")
    }
}

/// `multihost-demo args` with this build's `sim-link` and the `sim-host` beside it, which must
/// go as it should within [`HUNG_AFTER_S`]; `None` (said on stderr) where it cannot make
/// namespaces.
fn demo(args: &[&str], out: &Path) -> Option<Demo> {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let link = PathBuf::from(env!("CARGO_BIN_EXE_sim-link"));
    let host = link.with_file_name("sim-host");
    assert!(
        host.is_file(),
        "{} is missing: the workspace's test command builds it (cargo test --workspace --release)",
        host.display()
    );
    let _ = std::fs::remove_dir_all(out);
    let before = demo_namespaces();
    let mut line: Vec<std::ffi::OsString> = vec!["multihost-demo".into()];
    line.extend(args.iter().map(Into::into));
    line.extend(["--give-up-after".into(), HUNG_AFTER_S.into()]);
    line.extend(["--out".into(), out.into()]);
    line.extend([
        "--sim-host".into(),
        host.into(),
        "--sim-link".into(),
        link.into(),
    ]);
    let parsed = <DemoArgs as clap::Parser>::parse_from(line);
    let result = demo::run(&parsed, &AtomicBool::new(false));
    // The demo removes its namespaces whatever happened, a failed demo's too.
    let left: Vec<_> = demo_namespaces()
        .into_iter()
        .filter(|n| !before.contains(n))
        .collect();
    assert!(
        left.is_empty(),
        "multihost-demo {args:?} left namespaces {left:?}"
    );
    let outcome = match result {
        Ok(o) => o,
        Err(DemoError::NoNamespaces(why)) => {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI=true but the namespace test cannot run (CI runs it as root): {why}"
            );
            eprintln!("SKIPPED: {why}");
            return None;
        }
        Err(e) => panic!(
            "multihost-demo {args:?} failed: {}\n{}",
            report::error_chain(&e),
            demo::log_tails(out, 12)
        ),
    };
    let summary = std::fs::read_to_string(outcome.out.join("summary.json"))
        .ok()
        .map(|s| serde_json::from_str(&s).expect("summary.json is JSON"));
    Some(Demo { outcome, summary })
}

/// The network namespaces the demo makes (tscA<id>, tscB<id>) that exist now; none where `ip`
/// cannot list them.
fn demo_namespaces() -> Vec<String> {
    Command::new("ip")
        .args(["netns", "list"])
        .output()
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .filter_map(|l| l.split_whitespace().next())
                .filter(|n| n.starts_with("tscA") || n.starts_with("tscB"))
                .map(str::to_owned)
                .collect()
        })
        .unwrap_or_default()
}

fn out_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("multihost-test-{name}-{}", std::process::id()))
}

/// The paper's run in lockstep, host and agents in two namespaces, gives the in-process
/// run's timeseries.csv byte for byte, and every tick's round trip went through the link.
#[test]
fn lockstep_across_namespaces_equals_in_process() {
    let out = out_dir("lockstep");
    let Some(d) = demo(&[], &out) else { return };
    let o = &d.outcome;
    assert_eq!(o.where_, Where::TwoHosts);
    assert_eq!(o.remote, [1, 2, 3, 4, 5, 6]);
    assert_eq!(o.host, HostEnd::Completed);
    // The demo compared the CSVs byte for byte (a difference is its error, `Differs`).
    assert!(o.equal_to_in_process.is_some(), "compared: {o:?}");
    let hil = &d.summary()["hil"];
    assert_eq!(hil["lost"], serde_json::json!([]), "nobody lost: {hil}");
    assert_eq!(
        hil["tick_round_trip"]["count"], 20_001,
        "every tick answered: {hil}"
    );
    let _ = std::fs::remove_dir_all(out);
}

/// A remote agent killed mid-run is recorded as lost (no answer), its plant braked, and the
/// run completes; the other agents go on.
#[test]
fn a_remote_agent_killed_is_lost_and_the_run_completes() {
    let out = out_dir("kill");
    let Some(d) = demo(
        &["--duration", "10", "--at", "3", "--kill-agent", "3"],
        &out,
    ) else {
        return;
    };
    let s = d.summary();
    assert_eq!(s["ending"], "complete", "{s}");
    assert_lost_during(s, &[3], 10_000, "no-answer");
    let _ = std::fs::remove_dir_all(out);
}

/// Every loss of `s` is one of `agents` (each once, in any order), for `reason` (lockstep: no
/// answer; realtime: late), at a tick inside the run's `ticks`.
fn assert_lost_during(s: &serde_json::Value, agents: &[u64], ticks: u64, reason: &str) {
    let lost = s["hil"]["lost"].as_array().expect("a list of losses");
    let mut who: Vec<u64> = lost.iter().filter_map(|l| l["agent"].as_u64()).collect();
    who.sort_unstable();
    assert_eq!(who, agents, "the agents lost: {lost:?}");
    for l in lost {
        assert_eq!(l["reason"]["kind"], reason, "{l}");
        let tick = l["tick"].as_u64().expect("a tick");
        assert!(
            (1..ticks).contains(&tick),
            "lost during the run, not at its start or end: {l}"
        );
    }
}

/// The link between the hosts killed (host B's `sim-link`) or the network cut (the veth pair
/// down): every remote agent is lost, braked and recorded, the run completes on the host, and
/// the agents, whose host has gone silent, stop by themselves (the demo fails if they take
/// longer than [`demo::STOP_BOUND`]).
#[test]
fn the_link_killed_or_the_network_cut_loses_every_remote_agent_and_they_stop() {
    for fault in ["--kill-link", "--cut"] {
        let out = out_dir(fault.trim_start_matches('-'));
        // 20 s: the run must outlast the fault (3 s of wall time) on a faster machine too;
        // once every agent is lost the host ticks alone, fast.
        let Some(d) = demo(&["--duration", "20", "--at", "3", fault], &out) else {
            return;
        };
        let s = d.summary();
        assert_eq!(s["ending"], "complete", "{fault}: {s}");
        assert_lost_during(s, &[1, 2, 3, 4, 5, 6], 20_000, "no-answer");
        // Lost together: the fault cuts one lockstep tick's exchange, so an agent whose answer
        // to that tick crossed before it is lost at the next one (seen in CI: 1480 and 1481).
        let ticks: Vec<u64> = s["hil"]["lost"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|l| l["tick"].as_u64())
            .collect();
        let (first, last) = (ticks.iter().min(), ticks.iter().max());
        assert!(
            matches!((first, last), (Some(a), Some(b)) if b - a <= 1),
            "{fault}: lost at ticks {ticks:?}"
        );
        // They stop on the host's silence (5 s), not at once and not never.
        let stop = d.agents_stopped_after();
        assert!(
            stop >= SILENCE_SEEN,
            "{fault}: the agents stopped {stop:?} after it"
        );
        let _ = std::fs::remove_dir_all(out);
    }
}

/// The least time from a fault that silences the host to its agents stopping: they wait for
/// `REMOTE_HOST_SILENCE` (5 s) of silence, measured from the last word they had, which came
/// up to a lockstep tick's time-out before the fault.
const SILENCE_SEEN: Duration = Duration::from_secs(4);

/// The simulation host killed (SIGKILL, mid-run): every agent on the other host stops by
/// itself once the host has been silent for `REMOTE_HOST_SILENCE` (the demo checks the
/// bound; the host writes no summary: it had no chance to).
#[test]
fn the_host_killed_stops_every_remote_agent() {
    let out = out_dir("kill-host");
    let Some(d) = demo(&["--duration", "20", "--at", "3", "--kill-host"], &out) else {
        return;
    };
    assert_eq!(d.outcome.host, HostEnd::Killed);
    assert!(d.summary.is_none(), "a killed host wrote a summary");
    let stop = d.agents_stopped_after();
    assert!(
        stop >= SILENCE_SEEN,
        "the agents stopped {stop:?} after the host"
    );
    let _ = std::fs::remove_dir_all(out);
}

/// The realtime rate across the namespaces, Hz: at the scenario's 1 kHz this VM's link answers
/// late on most ticks (docs/HIL.md) and its pauses make 100 late ticks in a row, a loss; at
/// 250 Hz a few per cent are late on a quiet machine, but with six busy loops beside the run
/// (the two CPUs three times over) the remote agents were lost and the controllers diverged in
/// three runs of three. At 100 Hz under that load none was lost and no output refused: a test
/// must pass on a loaded machine. The rate is the wall clock's: a run keeps the scenario's 1 ms
/// period, so its simulated seconds take ten times as long.
const REALTIME_RATE: &str = "100";

/// [`demo`] in realtime at [`REALTIME_RATE`], with `args` besides.
fn realtime_demo(args: &[&str], out: &Path) -> Option<Demo> {
    let all: Vec<&str> = ["--mode", "realtime", "--rate", REALTIME_RATE]
        .into_iter()
        .chain(args.iter().copied())
        .collect();
    demo(&all, out)
}

/// Realtime across the namespaces at [`REALTIME_RATE`], event-triggered: the run completes, the
/// per-tick latency through the link is reported (input leaving the host to the answer
/// leaving the agent: one machine, one clock), and a remote agent killed mid-run is lost (late
/// for 100 ticks: the realtime rule).
#[test]
fn realtime_across_namespaces_reports_the_link_latency_and_loses_a_killed_agent() {
    let out = out_dir("realtime");
    let args = [
        "--trigger",
        "event",
        "--duration",
        "2",
        "--at",
        "2",
        "--kill-agent",
        "2",
    ];
    let Some(d) = realtime_demo(&args, &out) else {
        return;
    };
    let s = d.summary();
    assert_eq!(s["ending"], "complete", "{s}");
    assert_lost_during(s, &[2], 2_000, "late");
    let l = &s["hil"]["input_to_output"];
    let (p50, p99) = (l["p50_us"].as_f64().unwrap(), l["p99_us"].as_f64().unwrap());
    // Through two links and zenoh: tens of µs at the least, and never a negative or absent one.
    assert!(p50 > 20.0 && p99 >= p50, "{l}");
    // Measured on believed answers only: some, and never more than the run could give (how
    // many were on time depends on the machine's load: a benchmark's figure, not a test's).
    let count = l["count"].as_u64().unwrap();
    assert!(count > 0 && count <= 6 * 2_001, "{l}");
    let _ = std::fs::remove_dir_all(out);
}

/// Peer to peer across the namespaces at [`REALTIME_RATE`], agents 4-6 on host B and 1-3 on
/// host A: the agents' samples cross the link agent to agent, on every link, and every report
/// is believed.
#[test]
fn peer_to_peer_across_namespaces_delivers_every_neighbours_samples() {
    let out = out_dir("peer");
    let args = [
        "--neighbours",
        "peer",
        "--remote",
        "4,5,6",
        "--duration",
        "2",
    ];
    let Some(d) = realtime_demo(&args, &out) else {
        return;
    };
    let s = d.summary();
    assert_eq!(s["ending"], "complete", "{s}");
    assert_eq!(s["hil"]["lost"], serde_json::json!([]), "{s}");
    let p = &s["hil"]["peer"];
    // Every agent's peer report was believed (checked like every output). Refusals of late or
    // out-of-window samples depend on the machine's load: counted, not asserted away.
    let rejected = s["hil"]["rejected_outputs"].as_array().unwrap();
    assert!(rejected.iter().all(|r| r == 0), "{s}");
    let paper = scenario::Scenario::paper();
    let links: usize = paper.agents.iter().map(|a| a.neighbours.len()).sum();
    let edges = p["edges"].as_array().unwrap();
    assert_eq!(edges.len(), links, "{p}");
    for e in edges {
        let (due, short) = (
            e["due_ticks"].as_u64().unwrap(),
            e["short_ticks"].as_u64().unwrap(),
        );
        // 2,000 ticks; the paper's longest delay reaches back 1.3 s. Samples crossed on every
        // link (how often the due one was there in time is the machine's load).
        assert!(due > 500 && short < due, "{e}");
    }
    for t in p["transit"].as_array().unwrap() {
        assert!(t["count"].as_u64().unwrap() > 0, "{p}");
    }
    let _ = std::fs::remove_dir_all(out);
}
