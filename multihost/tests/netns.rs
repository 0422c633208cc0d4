//! Two test hosts on this machine (network namespaces joined by a veth pair, each with its own
//! /dev/shm): the run's host on one, its six agents on the other, `sim-link` on both
//! (`scripts/multihost-demo.sh`). Needs root; where namespaces cannot be made, each test says
//! so and passes without running (the script's exit code 77).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// One demo at a time: two at once would share the two CPUs and the lockstep time-outs.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The script's exit code where namespaces cannot be made.
const SKIPPED: i32 = 77;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `scripts/multihost-demo.sh args`, with this build's `sim-link` and the `sim-host` beside it;
/// `None` (said on stderr) where it cannot make namespaces.
fn demo(args: &[&str], out: &Path) -> Option<serde_json::Value> {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let link = PathBuf::from(env!("CARGO_BIN_EXE_sim-link"));
    let host = link.with_file_name("sim-host");
    assert!(
        host.is_file(),
        "{} is missing: the workspace's test command builds it (cargo test --workspace --release)",
        host.display()
    );
    let _ = std::fs::remove_dir_all(out);
    let o = Command::new("bash")
        .arg("scripts/multihost-demo.sh")
        .args(args)
        .arg("--out")
        .arg(out)
        .env("SIM_HOST", &host)
        .env("SIM_LINK", &link)
        .current_dir(workspace())
        .output()
        .expect("bash runs");
    let stderr = String::from_utf8_lossy(&o.stderr);
    if o.status.code() == Some(SKIPPED) {
        eprintln!("SKIPPED: {stderr}");
        return None;
    }
    assert!(
        o.status.success(),
        "multihost-demo {args:?} failed ({}):\n{}\n{stderr}",
        o.status,
        String::from_utf8_lossy(&o.stdout)
    );
    let summary = std::fs::read_to_string(out.join("summary.json")).expect("summary.json written");
    Some(serde_json::from_str(&summary).expect("summary.json is JSON"))
}

fn out_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("multihost-test-{name}-{}", std::process::id()))
}

/// The paper's run in lockstep, host and agents in two namespaces, gives the in-process
/// run's timeseries.csv byte for byte (the script compares; its exit code says), and every
/// tick's round trip went through the link.
#[test]
fn lockstep_across_namespaces_equals_in_process() {
    let out = out_dir("lockstep");
    let Some(s) = demo(&[], &out) else { return };
    let hil = &s["hil"];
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
    let Some(s) = demo(&["--duration", "6", "--at", "3", "--kill-agent", "3"], &out) else {
        return;
    };
    assert_eq!(s["ending"], "complete", "{s}");
    let lost = s["hil"]["lost"].as_array().expect("a list of losses");
    assert_eq!(lost.len(), 1, "only agent 3 is lost: {lost:?}");
    assert_eq!(lost[0]["agent"], 3);
    assert_eq!(lost[0]["reason"]["kind"], "no-answer");
    let tick = lost[0]["tick"].as_u64().expect("a tick");
    assert!(
        (1..6_000).contains(&tick),
        "lost during the run, not at its start or end: {tick}"
    );
    let _ = std::fs::remove_dir_all(out);
}
