//! A tiny run of every latency-harness subcommand that needs no extra binary: it works and writes
//! its JSON. (No timing is asserted: this machine's numbers belong in docs/BENCHMARKS.md.)

use std::path::PathBuf;
use std::process::Command;

fn harness(args: &[&str], json: &str) -> serde_json::Value {
    let path: PathBuf =
        std::env::temp_dir().join(format!("latency-smoke-{}-{json}", std::process::id()));
    let o = Command::new(env!("CARGO_BIN_EXE_latency"))
        .args(args)
        .arg("--json")
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "latency {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let _ = std::fs::remove_file(path);
    v
}

#[test]
fn step_harness_reports_every_percentile_and_its_stalls() {
    let v = harness(&["step", "--calls", "30000"], "step.json");
    let t = &v["tail"];
    assert_eq!(t["calls"], 30000);
    assert_eq!(
        t["counted"].as_u64().unwrap() + t["stalled_calls"].as_u64().unwrap(),
        30000
    );
    let p: Vec<f64> = [
        "p50_ns", "p90_ns", "p99_ns", "p999_ns", "p9999_ns", "max_ns",
    ]
    .iter()
    .map(|k| t[k].as_f64().unwrap())
    .collect();
    assert!(
        p.windows(2).all(|w| w[0] <= w[1]) && p[0] > 0.0,
        "percentiles ordered: {p:?}"
    );
}

#[test]
fn jitter_and_scale_harnesses_run() {
    let j = harness(&["jitter", "--seconds", "0.2"], "jitter.json");
    assert_eq!(
        j["lateness"]["count"].as_u64().unwrap() + j["stalls"].as_u64().unwrap(),
        200
    );
    let s = harness(
        &["scale", "--agents", "6,16", "--seconds", "0.1"],
        "scale.json",
    );
    assert_eq!(s.as_array().unwrap().len(), 2);
    assert!(s[1]["real_time_factor"].as_f64().unwrap() > 0.0);
}

/// One short `latency ipc`: every wait strategy, both iceoryx2 event backends, 1 and 6 agents,
/// and no process allocating after start-up (needs `sim-host`, which the workspace build makes).
#[test]
fn ipc_harness_measures_every_wait_strategy_without_allocating() {
    let v = harness(
        &["ipc", "--iterations", "300", "--realtime-seconds", "0.3"],
        "ipc.json",
    );
    let waits: Vec<&str> = v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["wait"].as_str().unwrap())
        .collect();
    assert_eq!(waits, ["event", "futex", "spin-then-wait", "busy"]);
    assert_eq!(v["event_wakeups"].as_array().unwrap().len(), 2);
    for r in v["rows"].as_array().unwrap() {
        assert_eq!(r["raw_round_trip"]["calls"], 300, "{}", r["wait"]);
        for (run, agents) in [
            ("lockstep_1_agent", 1),
            ("lockstep_6_agents", 6),
            ("realtime_event_triggered_6_agents", 6),
        ] {
            let h = &r[run];
            assert_eq!(h["host_allocations"], 0, "{} {run}", r["wait"]);
            for key in ["agent_allocations", "agent_transport_allocations"] {
                let a = h[key].as_array().unwrap();
                assert_eq!(a.len(), agents, "{} {run} {key}", r["wait"]);
                assert!(a.iter().all(|n| n == 0), "{} {run} {key}: {a:?}", r["wait"]);
            }
        }
        assert_eq!(r["lockstep_6_agents"]["tick_round_trip"]["count"], 300);
    }
}
