//! Hardware-in-the-loop over iceoryx2: the controller processes, the two modes and the faults.
//! Runs are kept to a few simulated seconds.

mod common;

use common::{exe, run, run_injected, run_injected_ok, run_ok, summary, temp_dir};
use shared::Faults;
use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A lockstep run of `duration` seconds with the injections `inject` into a fresh folder for
/// test `name`; the folder and its summary.
fn injected(
    name: &str,
    inject: &str,
    duration: &str,
    extra: &[&str],
) -> (std::path::PathBuf, serde_json::Value) {
    let out = common::run_for(name, inject, duration, extra);
    let s = summary(&out);
    (out, s)
}

fn csv_rows(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// Processes whose command line mentions `needle` (other than this test).
fn processes_with(needle: &str) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|c| {
                    String::from_utf8_lossy(&c)
                        .replace('\0', " ")
                        .contains(needle)
                })
                .unwrap_or(false)
        })
        .collect()
}

/// Agent processes started by hand, each one's stderr in a file: shown when the test fails (a
/// host that waits for an agent that died says only that it did not connect), killed if left.
struct ByHand {
    agents: Vec<(Child, std::path::PathBuf)>,
}

impl ByHand {
    /// Runs their host (run `run_name`, token 42, into `out`, with the flags `extra`) to
    /// success, its stderr in `dir`, while watching the agents that `must_live` names (by
    /// number): one that fails ends the wait at once (the host would wait for it until its
    /// connect timeout), its stderr shown.
    fn host_ok(
        &mut self,
        dir: &Path,
        run_name: &str,
        out: &Path,
        extra: &[&str],
        must_live: impl Fn(usize) -> bool,
    ) {
        let (status, said) = self.host(dir, run_name, out, extra, must_live);
        assert!(status.success(), "sim-host run {extra:?} failed:\n{said}");
    }

    /// [`ByHand::host_ok`] without asking for success: how the host ended, and what it said.
    fn host(
        &mut self,
        dir: &Path,
        run_name: &str,
        out: &Path,
        extra: &[&str],
        must_live: impl Fn(usize) -> bool,
    ) -> (std::process::ExitStatus, String) {
        let log = dir.join("host.stderr");
        let args = [
            ["run", "--attach", "--token", "42", "--run-name", run_name].as_slice(),
            extra,
            &["--no-figures", "--out", out.to_str().unwrap()],
        ]
        .concat();
        let mut host = Command::new(exe())
            .args(&args)
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        let said = || std::fs::read_to_string(&log).unwrap_or_default();
        loop {
            if let Some(status) = host.try_wait().unwrap() {
                return (status, said());
            }
            for (i, (agent, _)) in self.agents.iter_mut().enumerate() {
                if let Some(status) = agent.try_wait().unwrap().filter(|s| !s.success()) {
                    if must_live(i + 1) {
                        let _ = host.kill();
                        let _ = host.wait();
                        panic!(
                            "agent {} failed ({status}) while its host ran:\n{}",
                            i + 1,
                            said()
                        );
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// How each agent ended.
    fn wait(mut self) -> Vec<std::process::ExitStatus> {
        self.agents
            .iter_mut()
            .map(|(a, _)| a.wait().unwrap())
            .collect()
    }
}

impl Drop for ByHand {
    fn drop(&mut self) {
        for (a, log) in &mut self.agents {
            let _ = a.kill();
            let _ = a.wait();
            if std::thread::panicking() {
                let said = std::fs::read_to_string(&*log).unwrap_or_default();
                eprintln!("--- {} ---\n{said}", log.display());
            }
        }
    }
}

/// The six agents of run `run_name` started by hand, agent `i` with session token `token(i)`
/// and the flags `extra`; their stderr in `dir`.
fn agents_by_hand(
    dir: &Path,
    run_name: &str,
    token: impl Fn(usize) -> &'static str,
    extra: &[&str],
) -> ByHand {
    let agents = (1..=6)
        .map(|i| {
            let log = dir.join(format!("agent{i}.stderr"));
            let child = Command::new(exe())
                .args(["agent", "--run", run_name, "--agent", &i.to_string()])
                .args(["--token", token(i)])
                .args(extra)
                .stderr(std::fs::File::create(&log).unwrap())
                .spawn()
                .unwrap();
            (child, log)
        })
        .collect();
    ByHand { agents }
}

/// `out`'s timeseries.csv equals the in-process run's of `seconds` (run in `dir`), byte for byte;
/// else `why`.
fn assert_same_as_in_process(dir: &Path, out: &Path, seconds: &str, why: &str) {
    let reference = dir.join("in-process-reference");
    run_ok(&[
        "run",
        "--mode",
        "in-process",
        "--duration",
        seconds,
        "--no-figures",
        "--out",
        reference.to_str().unwrap(),
    ]);
    assert!(
        std::fs::read(out.join("timeseries.csv")).unwrap()
            == std::fs::read(reference.join("timeseries.csv")).unwrap(),
        "{why}"
    );
}

/// Waits until the six agent processes of run `run_name` exist.
fn wait_for_agents(run_name: &str) {
    let started = Instant::now();
    while processes_with(&format!("--run {run_name}")).len() < 6 {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "agents did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn shm_files_of(run: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&shm::run_prefix(run)))
                .collect()
        })
        .unwrap_or_default()
}

/// A summary's fault flags, as the number [`Faults::bits`] writes.
fn bits(v: &serde_json::Value) -> u32 {
    v.as_u64()
        .and_then(|b| u32::try_from(b).ok())
        .unwrap_or_else(|| panic!("fault flags, not {v}"))
}

#[test]
fn lockstep_run_equals_the_in_process_run_byte_for_byte() {
    let d = temp_dir("equal");
    let (a, b) = (d.join("in-process"), d.join("lockstep"));
    run_ok(&[
        "run",
        "--mode",
        "in-process",
        "--duration",
        "2",
        "--no-figures",
        "--out",
        a.to_str().unwrap(),
    ]);
    run_ok(&[
        "run",
        "--mode",
        "lockstep",
        "--duration",
        "2",
        "--no-figures",
        "--out",
        b.to_str().unwrap(),
    ]);
    let (x, y) = (
        std::fs::read(a.join("timeseries.csv")).unwrap(),
        std::fs::read(b.join("timeseries.csv")).unwrap(),
    );
    assert!(x.len() > 100_000);
    assert!(x == y, "lockstep CSV differs from in-process");
    let s = summary(&b);
    assert_eq!(s["mode"], "lockstep");
    assert_eq!(s["hil"]["tick_round_trip"]["count"], 2001);
    assert_eq!(s["hil"]["wait"], "spin-then-wait", "the default");
    assert_no_allocations_after_start_up(&s);
    // Every other way of waiting gives the same run, and allocates nothing either.
    for wait in ["event", "futex", "busy"] {
        let c = d.join(wait);
        run_ok(&[
            "run",
            "--wait",
            wait,
            "--duration",
            "2",
            "--no-figures",
            "--out",
            c.to_str().unwrap(),
        ]);
        let z = std::fs::read(c.join("timeseries.csv")).unwrap();
        assert!(
            x == z,
            "--wait {wait}: lockstep CSV differs from in-process"
        );
        let s = summary(&c);
        assert_eq!(s["hil"]["wait"], wait);
        assert_no_allocations_after_start_up(&s);
    }
}

/// The host's loop, every agent's own loop code and iceoryx2 inside every agent allocated
/// nothing after start-up; one count per agent.
fn assert_no_allocations_after_start_up(s: &serde_json::Value) {
    let h = &s["hil"];
    assert_eq!(h["host_allocations"], 0, "the host's loop: {h}");
    for key in ["agent_allocations", "agent_transport_allocations"] {
        let v = h[key].as_array().unwrap();
        assert_eq!(v.len(), 6, "{key}");
        assert!(v.iter().all(|a| a == 0), "{key}: {v:?}");
    }
}

#[test]
fn attached_agents_started_by_hand_give_the_same_run() {
    let d = temp_dir("attach");
    let run_name = format!("attach-{}", std::process::id());
    // The host's scenario flags, as it prints them: the agents check its digest.
    let mut agents = agents_by_hand(&d, &run_name, |_| "42", &["--duration", "1"]);
    let out = d.join("attached");
    agents.host_ok(&d, &run_name, &out, &["--duration", "1"], |_| true);
    assert_same_as_in_process(&d, &out, "1", "equals the in-process run");
    for status in agents.wait() {
        assert!(
            status.success(),
            "an attached agent ends cleanly when the host stops: {status}"
        );
    }
    assert!(
        shm_files_of(&run_name).is_empty(),
        "{:?}",
        shm_files_of(&run_name)
    );
}

/// On topics (the transport of agents on other hosts) a second process for an agent can reach
/// the agent's topics; its announcement is refused, and its outputs, told apart by process id,
/// are never taken: a duplicate, whose controller starts afresh long after the first one's,
/// changes nothing of the run.
#[test]
fn a_duplicate_on_topics_is_refused_and_its_outputs_are_never_taken() {
    let d = temp_dir("dupetopics");
    let run_name = format!("dupetopics-{}", std::process::id());
    let out = d.join("out");
    let host = Command::new(exe())
        .args([
            "run",
            "--remote",
            "all",
            "--run-name",
            &run_name,
            "--token",
            "42",
        ])
        // Long enough (≈ 3 s on topics) that the duplicate joins well before the end.
        .args(["--duration", "20", "--no-figures", "--out"])
        .arg(&out)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let agents = agents_by_hand(
        &d,
        &run_name,
        |_| "42",
        &["--wait", "event", "--duration", "20"],
    );
    // Started once the others are: the host has admitted agent 3's first process by then.
    wait_for_agents(&run_name);
    std::thread::sleep(Duration::from_millis(300));
    let duplicate = ByHand {
        agents: vec![(
            Command::new(exe())
                .args(["agent", "--run", &run_name, "--agent", "3", "--token", "42"])
                .args(["--wait", "event", "--duration", "20"])
                .stderr(std::fs::File::create(d.join("duplicate.stderr")).unwrap())
                .spawn()
                .unwrap(),
            d.join("duplicate.stderr"),
        )],
    };
    let status = host.wait_with_output().unwrap().status;
    assert!(status.success(), "{status}");
    let s = summary(&out);
    let refused = s["hil"]["refused_processes"].as_array().unwrap();
    assert!(
        refused
            .iter()
            .any(|r| r["agent"] == 3 && r["reason"] == "duplicate"),
        "{refused:?}"
    );
    assert_same_as_in_process(&d, &out, "20", "the duplicate's outputs were taken");
    drop((agents, duplicate));
}

/// An agent started by hand with another `--wait` than its host's would miss every wake-up,
/// and one told another `--neighbours` would get no samples (or look for topics nobody
/// feeds): each is refused at once, the flag named, and the host is unharmed (it goes on
/// waiting).
#[test]
fn an_attached_agent_told_another_wait_or_neighbours_than_its_host_is_refused_naming_the_flag() {
    let d = temp_dir("mismatch");
    // The host waits with doorbells and delivers the samples itself (the defaults).
    let cases = [
        (["--wait", "event"], "rings doorbells"),
        (["--neighbours", "peer"], "delivers the samples itself"),
    ];
    for (n, (told, host_does)) in cases.into_iter().enumerate() {
        let run_name = format!("mismatch{n}-{}", std::process::id());
        let mut host = Command::new(exe())
            .args(["run", "--attach", "--token", "42", "--run-name", &run_name])
            .args(["--no-figures", "--out"])
            .arg(d.join(format!("out{n}")))
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let o = Command::new(exe())
            .args(["agent", "--run", &run_name, "--agent", "1", "--token", "42"])
            .args(told)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{err}");
        assert!(
            err.contains(&told.join(" ")) && err.contains(host_does) && !err.contains("panicked"),
            "{err}"
        );
        assert!(
            host.try_wait().unwrap().is_none(),
            "the host still waits for its agents"
        );
        nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(host.id() as i32),
            nix::sys::signal::Signal::SIGINT,
        )
        .unwrap();
        assert_eq!(
            host.wait().unwrap().code(),
            Some(1),
            "interrupted while waiting"
        );
    }
}

/// A send that fails (as a broken topic would) loses that agent, with the transport's error,
/// not the run: braked from that tick and recorded, while the others go on.
#[test]
fn a_failed_send_loses_that_agent_and_the_run_goes_on() {
    let (out, s) = injected("sendfail", "sendfail:4@300", "1", &[]);
    assert_eq!(s["complete"], true, "{}", s["ending"]);
    let lost = s["hil"]["lost"].as_array().unwrap();
    assert_eq!(lost.len(), 1, "{lost:?}");
    let l = &lost[0];
    assert_eq!(
        (
            l["agent"].as_u64(),
            l["tick"].as_u64(),
            l["reason"]["kind"].as_str()
        ),
        (Some(4), Some(300), Some("send-failed")),
        "{l}"
    );
    assert!(
        l["error"].as_str().is_some_and(|e| e.contains("sendfail")),
        "{l}"
    );
    assert_eq!(s["faults"][3]["first_tick"], 300);
    for f in [0, 1, 2, 4, 5] {
        assert_eq!(s["faults"][f]["ticks"], 0, "agent {}", f + 1);
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("agent 4 lost at tick 300: its input could not be sent ("),
        "{report}"
    );
}

#[test]
fn a_killed_controller_is_braked_recorded_and_its_neighbours_hold_its_last_sample() {
    let d = temp_dir("kill");
    let out = d.join("out");
    let args = [
        "run",
        "--duration",
        "2",
        "--agent-timeout-ms",
        "300",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = run_injected_ok("kill:3@500", &args);
    assert!(String::from_utf8_lossy(&o.stderr).contains("agent 3 lost at tick 500"));
    let s = summary(&out);
    assert_eq!(s["complete"], true, "the run goes on without agent 3");
    let lost = &s["hil"]["lost"][0];
    assert_eq!(
        (lost["agent"].as_u64(), lost["tick"].as_u64()),
        (Some(3), Some(500))
    );
    let f3 = &s["faults"][2];
    assert_eq!(f3["first_tick"], 500);
    assert_eq!(f3["ticks"], 1501, "lost from tick 500 to 2000");
    // Agents 2 and 4 receive from 3: the held sample ages to about 1.5 s plus the delay.
    for e in s["network"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["from"] == 3)
    {
        assert!(
            e["max_age"].as_f64().unwrap() > 1.5,
            "edge ({},3) max age {}",
            e["to"],
            e["max_age"]
        );
    }
    let (h, rows) = csv_rows(&out);
    let (fault, tau) = (column(&h, "fault3"), column(&h, "tau3_1"));
    for r in &rows {
        let t: f64 = r[0].parse().unwrap();
        let flag: u32 = r[fault].parse().unwrap();
        assert_eq!(flag != 0, t >= 0.5, "t = {t}: fault3 = {flag}");
        assert!(r[tau].parse::<f64>().unwrap().is_finite());
    }
}

#[test]
fn a_restarted_controller_rejoins() {
    let (out, s) = injected(
        "restart",
        "kill:2@400",
        "2",
        &["--agent-timeout-ms", "300", "--restart-faulted"],
    );
    assert_eq!(s["hil"]["lost"][0]["restarted"], true);
    let (h, rows) = csv_rows(&out);
    let fault = column(&h, "fault2");
    let flags: Vec<u32> = rows.iter().map(|r| r[fault].parse().unwrap()).collect();
    // Rows every 10 ms: lost at tick 400 (t = 0.4 s), healthy again well before the end.
    assert_eq!(flags[40], Faults::LOST.bits(), "LOST at t = 0.4 s");
    assert!(
        flags[50..].iter().all(|&f| f == 0),
        "rejoined: {:?}",
        &flags[40..60]
    );
    assert_eq!(
        bits(&s["faults"][1]["flags"]) & Faults::RESTARTED.bits(),
        Faults::RESTARTED.bits(),
        "the rejoin was flagged RESTARTED"
    );
}

#[test]
fn an_agent_that_keeps_dying_is_restarted_a_bounded_number_of_times() {
    // Killed at every tick from 100 on: each new process dies before its first answer.
    let (_, s) = injected(
        "restartcap",
        "kill:2@100-2000",
        "2",
        &["--agent-timeout-ms", "300", "--restart-faulted"],
    );
    let lost = s["hil"]["lost"].as_array().unwrap();
    let restarts = hil::host::MAX_RESTARTS as usize;
    assert_eq!(lost.len(), restarts + 1, "{lost:?}");
    assert!(lost[..restarts].iter().all(|l| l["restarted"] == true));
    assert_eq!(lost[restarts]["restarted"], false, "then it stays lost");
    assert_eq!(s["complete"], true);
}

#[test]
fn non_finite_and_misaddressed_measurements_are_refused_with_a_held_torque() {
    let (out, s) = injected("inject", "nan:2@300,badid:5@600", "1", &[]);
    assert_eq!(
        bits(&s["faults"][1]["flags"]),
        Faults::NON_FINITE_MEASUREMENT.bits(),
        "agent 2"
    );
    assert_eq!(s["faults"][1]["ticks"], 1);
    assert_eq!(
        bits(&s["faults"][4]["flags"]),
        Faults::WRONG_AGENT.bits(),
        "agent 5"
    );
    assert_eq!(s["faults"][4]["first_tick"], 600);
    assert!(s["hil"]["lost"].as_array().unwrap().is_empty());
    let (h, rows) = csv_rows(&out);
    assert_eq!(
        rows[30][column(&h, "fault2")],
        "1",
        "the refused tick is flagged in the CSV"
    );
    // (That the refused tick holds the previous torque is tested on the agent itself:
    // `hil::agent::tests`.)
    for r in &rows {
        assert!(
            r.iter().all(|v| v.parse::<f64>().unwrap().is_finite()),
            "estimates stay finite"
        );
    }
}

#[test]
fn a_controller_that_refuses_every_tick_completes_the_run_marked_faulted() {
    let d = temp_dir("refusing");
    let out = d.join("out");
    // Every measurement agent 1 gets is non-finite: it refuses all 501 ticks.
    let o = run_injected_ok(
        "nan:1@0-500",
        &[
            "run",
            "--duration",
            "0.5",
            "--no-figures",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("warning: agent 1 faulted on 501 ticks"));
    let s = summary(&out);
    assert_eq!(
        (s["complete"].as_bool(), s["faulted"].as_bool()),
        (Some(true), Some(true))
    );
    assert_eq!(
        bits(&s["faults"][0]["flags"]),
        Faults::NON_FINITE_MEASUREMENT.bits(),
        "on every tick"
    );
    assert!(std::fs::read_to_string(out.join("report.md"))
        .unwrap()
        .contains("**FAULTS:**"));
}

#[test]
fn bad_hil_flags_are_rejected_before_any_output_is_touched() {
    let d = temp_dir("badflags");
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    // A previous run's folder: its manifest lists its summary.
    std::fs::write(out.join("summary.json"), "{\"complete\": true}").unwrap();
    std::fs::write(out.join(".sim-host-run"), "summary.json\n").unwrap();
    let out_arg = out.to_str().unwrap();
    for (flags, names) in [
        (
            run(&["run", "--mode", "realtime", "--rate", "0", "--out", out_arg]),
            "--rate",
        ),
        (
            run(&["run", "--run-name", "a/b", "--out", out_arg]),
            "--run-name",
        ),
        (
            run(&["run", "--neighbours", "peer", "--out", out_arg]),
            "--neighbours",
        ),
        (
            run_injected("boom:1@2", &["run", "--out", out_arg]),
            "SIM_HOST_INJECT",
        ),
    ] {
        let err = String::from_utf8_lossy(&flags.stderr);
        assert_eq!(flags.status.code(), Some(2), "{names}: {err}");
        assert!(err.contains(names), "{names}: {err}");
    }
    assert!(!out.join("timeseries.csv").exists());
    assert!(
        out.join("summary.json").exists(),
        "the previous run's files are untouched"
    );
}

#[test]
fn a_killed_host_stops_every_agent_within_a_second() {
    let d = temp_dir("hostkill");
    let run_name = format!("hostkill-{}", std::process::id());
    let mut host = Command::new(exe())
        .args([
            "run",
            "--duration",
            "600",
            "--run-name",
            &run_name,
            "--no-figures",
            "--out",
            d.join("out").to_str().unwrap(),
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the agents are up and ticking.
    wait_for_agents(&run_name);
    std::thread::sleep(Duration::from_millis(500));
    let mut stderr = host.stderr.take().unwrap();
    host.kill().unwrap();
    let killed = Instant::now();
    host.wait().unwrap();
    // The agents inherited the host's stderr: it closes when the last of them has exited.
    let mut text = String::new();
    stderr.read_to_string(&mut text).unwrap();
    let took = killed.elapsed();
    assert!(processes_with(&format!("--run {run_name}")).is_empty());
    assert_eq!(text.matches("the host is gone").count(), 6, "{text}");
    // 1 s is the requirement; the VM's pauses of up to 200 ms are allowed for on top.
    assert!(
        took < Duration::from_millis(1500),
        "agents took {took:?} to stop"
    );
    // The killed host could not clean up; the last of its agents to leave did.
    assert_eq!(
        shm_files_of(&run_name),
        Vec::<String>::new(),
        "the last agent out cleans up"
    );
    // A run whose every process was killed leaves its files: the next run of this user,
    // whatever its name, sweeps them.
    let left = Path::new("/dev/shm").join(format!("{}left", shm::run_prefix(&run_name)));
    std::fs::write(&left, b"").unwrap();
    run_ok(&[
        "run",
        "--duration",
        "0.01",
        "--no-figures",
        "--out",
        d.join("next").to_str().unwrap(),
    ]);
    assert_eq!(
        shm_files_of(&run_name),
        Vec::<String>::new(),
        "swept by the next run"
    );
}

#[test]
fn two_hosts_started_at_once_under_one_run_name_cannot_both_run() {
    let d = temp_dir("twohosts");
    let run_name = format!("twohosts-{}", std::process::id());
    let start = |out: &str| {
        Command::new(exe())
            .args([
                "run",
                "--duration",
                "1",
                "--no-figures",
                "--run-name",
                &run_name,
            ])
            .arg("--out")
            .arg(d.join(out))
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (start("a"), start("b"));
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let codes = [a.status.code(), b.status.code()];
    assert!(
        codes.contains(&Some(0)) && codes.contains(&Some(2)),
        "exactly one host runs, the other is refused: {codes:?}\n{}\n{}",
        String::from_utf8_lossy(&a.stderr),
        String::from_utf8_lossy(&b.stderr)
    );
    let refused = if a.status.success() { &b } else { &a };
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains(&format!(
            "another host is running under the run name `{run_name}`"
        )),
        "{err}"
    );
    let (ran, not) = if a.status.success() {
        ("a", "b")
    } else {
        ("b", "a")
    };
    assert!(
        !d.join(not).join("timeseries.csv").exists(),
        "the refused host wrote nothing"
    );
    assert_eq!(summary(&d.join(ran))["faulted"], false);
}

#[test]
fn ctrl_c_keeps_a_complete_csv_marks_the_summary_partial_and_cleans_up() {
    let d = temp_dir("sigint");
    let out = d.join("out");
    let run_name = format!("sigint-{}", std::process::id());
    let host = Command::new(exe())
        .args([
            "run",
            "--duration",
            "600",
            "--run-name",
            &run_name,
            "--no-figures",
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_agents(&run_name);
    std::thread::sleep(Duration::from_millis(700));
    // SAFETY: sending SIGINT to our own child process.
    let pid = nix::unistd::Pid::from_raw(host.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).expect("SIGINT delivered");
    let o = host.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("error: run interrupted (Ctrl-C or SIGTERM); everything up to"),
        "{err}"
    );
    let s = summary(&out);
    assert_eq!(
        (s["complete"].as_bool(), s["ending"].as_str()),
        (Some(false), Some("interrupted"))
    );
    let (h, rows) = csv_rows(&out);
    assert!(rows.len() > 10);
    assert!(
        rows.iter().all(|r| r.len() == h.len()),
        "every row is complete"
    );
    let last_t: f64 = rows.last().unwrap()[0].parse().unwrap();
    assert!((s["simulated_s"].as_f64().unwrap() - last_t).abs() < 0.011);
    assert!(
        processes_with(&format!("--run {run_name}")).is_empty(),
        "child processes are stopped"
    );
    assert!(
        shm_files_of(&run_name).is_empty(),
        "no shared memory left: {:?}",
        shm_files_of(&run_name)
    );
}

/// The summary of a realtime paper run of `seconds` with the extra flags `extra`, in a folder
/// of its own.
fn realtime_run(name: &str, seconds: &str, extra: &[&str]) -> serde_json::Value {
    // One at a time: two realtime runs of seven processes each on two CPUs make each other
    // late, and their figures are what these tests read.
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let out = temp_dir(name).join("out");
    let mut args = vec![
        "run",
        "--mode",
        "realtime",
        "--duration",
        seconds,
        "--no-figures",
    ];
    args.extend(extra);
    args.extend(["--out", out.to_str().unwrap()]);
    run_ok(&args);
    summary(&out)
}

#[test]
fn realtime_run_reports_its_timing_with_stalls_counted_apart() {
    let s = realtime_run("realtime", "1", &[]);
    let h = &s["hil"];
    assert_eq!(s["mode"], "realtime");
    let counted =
        h["host_lateness"]["count"].as_u64().unwrap() + h["host_stalls"].as_u64().unwrap();
    assert_eq!(
        counted, 1001,
        "every tick is either a lateness sample or a stall"
    );
    assert!(h["input_to_output"]["count"].as_u64().unwrap() > 0);
    assert!(h["step"]["p50_us"].as_f64().unwrap() > 0.0);
    assert!(
        s["wall_time_s"].as_f64().unwrap() >= 0.99,
        "realtime runs at the wall-clock rate"
    );
    assert_eq!(h["trigger"], "time", "the default");
    assert_no_allocations_after_start_up(&s);
}

/// Event-triggered agents answer as soon as their input is there: within the period, not half
/// a period after the host's deadline as time-triggered ones do (their lateness against the
/// host's deadline is the transport's; VM pauses can only make a few ticks late).
#[test]
fn event_triggered_realtime_agents_answer_within_the_tick_they_were_asked() {
    let s = realtime_run("realtime-event", "1", &["--trigger", "event"]);
    let h = &s["hil"];
    assert_eq!(h["trigger"], "event");
    assert_no_allocations_after_start_up(&s);
    // Time-triggered agents wake half a period (500 µs) after the host's deadline, so their
    // median input → output is ≥ 400 µs; event-triggered ones answer on arrival.
    let p50 = h["input_to_output"]["p50_us"].as_f64().unwrap();
    assert!(p50 < 400.0, "input → output p50 {p50} µs");
    let lateness = h["agent_lateness"]["p50_us"].as_f64().unwrap();
    assert!(lateness < 400.0, "agent lateness p50 {lateness} µs");
}

/// Peer to peer the agents carry their samples themselves and apply the scenario's delays: the
/// cores get a sample per link every tick from their own receivers (the host sends none), every
/// agent's report on every link is believed, and the sample due had arrived on most ticks it
/// was due (one machine: the real network adds µs to delays of 100 ms or more).
#[test]
fn peer_to_peer_agents_deliver_their_neighbours_samples_themselves() {
    let s = realtime_run("peer", "2", &["--neighbours", "peer"]);
    let h = &s["hil"];
    assert_eq!(h["neighbours"], "peer");
    let p = &h["peer"];
    assert!(
        h["rejected_outputs"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r == 0),
        "{h}"
    );
    assert!(
        p["refused"].as_array().unwrap().iter().all(|r| r == 0),
        "{p}"
    );
    let paper = scenario::Scenario::paper();
    let links: usize = paper.agents.iter().map(|a| a.neighbours.len()).sum();
    let edges = p["edges"].as_array().unwrap();
    assert_eq!(edges.len(), links);
    for e in edges {
        let due = e["due_ticks"].as_u64().unwrap();
        let short = e["short_ticks"].as_u64().unwrap();
        // The paper's longest delay reaches back 1.3 s at most: ≥ 500 ticks due on every edge.
        assert!(due > 500, "{e}");
        // Under load senders publish late, and their edges fall short (about 1 % of the due
        // ticks alone here, 15 % beside another realtime run); a sender whose samples never
        // arrive is short on all.
        assert!(
            short * 2 < due,
            "the sample due was there on most ticks: {e}"
        );
    }
    // Measured on every receiver (its count is the outputs that found a sample new since the
    // previous one: a late neighbour's ticks are not among them).
    for t in p["transit"].as_array().unwrap() {
        assert!(t["count"].as_u64().unwrap() > 0, "{p}");
    }
    // Else the cores would have refused every tick (BAD_NEIGHBOUR_SAMPLE).
    for f in s["faults"].as_array().unwrap() {
        assert_eq!(
            bits(&f["flags"]) & Faults::BAD_NEIGHBOUR_SAMPLE.bits(),
            0,
            "{f}"
        );
    }
    // Receiving peer samples is transport; the agents' own loop code allocates nothing.
    let own = h["agent_allocations"].as_array().unwrap();
    assert!(own.iter().all(|a| a == 0), "{own:?}");
}

#[test]
fn outputs_that_lie_about_their_sender_tick_or_torque_are_refused_as_that_agents_fault() {
    let d = temp_dir("rogue");
    let (rogue, honest) = (d.join("rogue"), d.join("honest"));
    run_injected_ok(
        "from999:2@300,negtick:4@400,nantau:6@500,impersonate:3@600,hugeout:5@700",
        &[
            "run",
            "--duration",
            "1",
            "--no-figures",
            "--out",
            rogue.to_str().unwrap(),
        ],
    );
    let s = summary(&rogue);
    assert_eq!(
        (s["complete"].as_bool(), s["faulted"].as_bool()),
        (Some(true), Some(true))
    );
    // Agent 5's absurd Δx̂ is its own fault, not that of the agents it would have reached.
    for (agent, tick) in [(2, 300), (4, 400), (6, 500), (3, 600), (5, 700)] {
        let f = &s["faults"][agent - 1];
        assert_eq!(
            bits(&f["flags"]),
            Faults::BAD_OUTPUT.bits(),
            "agent {agent}: BAD_OUTPUT only: {f}"
        );
        assert_eq!(
            (f["ticks"].as_u64(), f["first_tick"].as_u64()),
            (Some(1), Some(tick))
        );
    }
    assert_eq!(
        s["faults"][0]["ticks"], 0,
        "agent 1 is not blamed for agent 3's lie"
    );
    assert_eq!(
        s["hil"]["rejected_outputs"],
        serde_json::json!([0, 1, 1, 1, 1, 1])
    );
    let kinds: Vec<String> = s["hil"]["first_rejections"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| format!("{}:{}", r["agent"], r["reason"]))
        .collect();
    assert!(
        kinds
            .iter()
            .any(|k| k.contains("\"sample-from\"") && k.contains("999")),
        "{kinds:?}"
    );
    // Nothing of a refused output is applied: every value recorded stays finite, and up to the
    // first lie the run is the honest one, byte for byte.
    let (_, rows) = csv_rows(&rogue);
    for r in &rows {
        assert!(r.iter().all(|v| v.parse::<f64>().unwrap().is_finite()));
    }
    run_ok(&[
        "run",
        "--mode",
        "in-process",
        "--duration",
        "1",
        "--no-figures",
        "--out",
        honest.to_str().unwrap(),
    ]);
    let (_, clean) = csv_rows(&honest);
    assert_eq!(rows[..30], clean[..30], "rows before t = 0.3 s");
    assert_ne!(rows[40], clean[40], "the refused outputs changed the run");
}

#[test]
fn a_second_process_for_an_agent_is_refused_and_the_run_is_unharmed() {
    let d = temp_dir("duplicate");
    let run_name = format!("duplicate-{}", std::process::id());
    let out = d.join("out");
    // Long enough (about 1 s of wall time) that the duplicate comes while the run is on.
    let host = Command::new(exe())
        .args([
            "run",
            "--duration",
            "10",
            "--no-figures",
            "--run-name",
            &run_name,
            "--token",
            "77",
        ])
        .arg("--out")
        .arg(&out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The run is on once the host writes its CSV: every agent has connected.
    let started = Instant::now();
    while !std::fs::read_dir(&out).is_ok_and(|d| {
        d.flatten().any(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(".timeseries.csv.")
        })
    }) {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    // Nothing of the run is open to other users (iceoryx2 creates one file world-writable).
    for f in shm_files_of(&run_name) {
        let meta = std::fs::metadata(Path::new("/dev/shm").join(&f)).unwrap();
        let mode = std::os::unix::fs::PermissionsExt::mode(&meta.permissions()) & 0o777;
        assert_eq!(mode, 0o600, "{f}");
    }
    // Started as the host's own agents are: the same run, agent, session, scenario.
    let dup = Command::new(exe())
        .args(["agent", "--run", &run_name, "--agent", "3", "--token", "77"])
        .args(["--duration", "10"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&dup.stderr);
    assert!(!dup.status.success(), "the duplicate was accepted: {err}");
    assert!(
        err.contains("agent 3") && err.contains("another process holds it"),
        "{err}"
    );
    let host = host.wait_with_output().unwrap();
    assert!(
        host.status.success(),
        "{}",
        String::from_utf8_lossy(&host.stderr)
    );
    let s = summary(&out);
    assert_eq!(s["faulted"], false);
    let refused = &s["hil"]["refused_processes"];
    assert_eq!(refused.as_array().map(Vec::len), Some(1), "{refused}");
    assert_eq!(
        (refused[0]["agent"].as_u64(), refused[0]["reason"].as_str()),
        (Some(3), Some("duplicate")),
        "the duplicate is named in the summary"
    );
    assert_same_as_in_process(&d, &out, "10", "the duplicate changed the run");
}

#[test]
fn finite_but_absurd_inputs_are_refused_and_nan_does_not_spread() {
    let (out, s) = injected("absurd", "huge:1@300,hugesample:2@400", "1", &[]);
    assert_eq!(
        bits(&s["faults"][0]["flags"]),
        Faults::IMPLAUSIBLE_MEASUREMENT.bits(),
        "agent 1"
    );
    assert_eq!(s["faults"][0]["first_tick"], 300);
    assert_eq!(
        bits(&s["faults"][1]["flags"]),
        Faults::BAD_NEIGHBOUR_SAMPLE.bits(),
        "agent 2"
    );
    assert_eq!(s["faults"][1]["first_tick"], 400);
    let (_, rows) = csv_rows(&out);
    for r in &rows {
        for v in r {
            let x: f64 = v.parse().unwrap();
            assert!(x.is_finite() && x.abs() < 1e3, "{v} recorded");
        }
    }
}

/// A run in which an agent never controlled its arm (its process died before its first output)
/// exits non-zero, with everything recorded.
#[test]
fn a_run_in_which_an_agent_never_controlled_exits_non_zero_with_everything_recorded() {
    let out = temp_dir("nevercontrolled").join("out");
    let o = common::run_injected(
        "kill:3@0",
        &[
            "run",
            "--duration",
            "0.5",
            "--agent-timeout-ms",
            "300",
            "--no-figures",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let said = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{said}");
    assert!(said.contains("agent(s) 3 never controlled"), "{said}");
    let s = summary(&out);
    let lost = &s["hil"]["lost"];
    assert_eq!(lost.as_array().unwrap().len(), 1, "{lost}");
    assert_eq!(
        (lost[0]["agent"].as_u64(), lost[0]["tick"].as_u64()),
        (Some(3), Some(0)),
        "{lost}"
    );
    let believed = &s["hil"]["believed_outputs"];
    for i in 0..6 {
        assert_eq!(believed[i].as_u64() == Some(0), i == 2, "{believed}");
    }
    let (_, rows) = csv_rows(&out);
    let last = rows.last().map(|r| r[0].as_str());
    assert_eq!(last, Some("0.5"), "recorded to the end");
}

/// After one user has run in HIL mode, another can too: each user's iceoryx2 directories are in
/// a private folder of their own, and their files carry their own prefix. Runs as root (CI),
/// as `nobody` through `setpriv`; says so and does nothing elsewhere.
#[test]
fn another_user_can_run_after_this_one() {
    let setpriv = Path::new("/usr/bin/setpriv");
    if !nix::unistd::getuid().is_root() || !setpriv.exists() {
        eprintln!(
            "skipped: needs root and {} to run as another user",
            setpriv.display()
        );
        return;
    }
    let d = temp_dir("otheruser");
    run_ok(&[
        "run",
        "--duration",
        "0.05",
        "--no-figures",
        "--out",
        d.join("mine").to_str().unwrap(),
    ]);
    let theirs = d.join("theirs");
    std::fs::create_dir_all(&theirs).unwrap();
    std::fs::set_permissions(&d, std::os::unix::fs::PermissionsExt::from_mode(0o777)).unwrap();
    std::fs::set_permissions(&theirs, std::os::unix::fs::PermissionsExt::from_mode(0o777)).unwrap();
    let o = Command::new(setpriv)
        .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
        .arg(exe())
        .args(["run", "--duration", "0.05", "--no-figures", "--out"])
        .arg(&theirs)
        .env("TMPDIR", "/tmp")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "the other user's HIL run failed:\n{err}"
    );
    assert!(theirs.join("timeseries.csv").is_file());
    let private = Path::new("/tmp/sim-host-65534");
    let meta = std::fs::metadata(private).unwrap();
    assert_eq!(
        std::os::unix::fs::PermissionsExt::mode(&meta.permissions()) & 0o777,
        0o700,
        "the other user's folder is private"
    );
    // A file another user planted under this user's run prefix is refused, not used.
    let run_name = format!("planted-{}", std::process::id());
    let planted = Path::new("/dev/shm").join(format!("{}planted", shm::run_prefix(&run_name)));
    let touched = Command::new(setpriv)
        .args([
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            "--",
            "touch",
        ])
        .arg(&planted)
        .status()
        .unwrap();
    assert!(touched.success());
    let o = run(&[
        "run",
        "--duration",
        "0.05",
        "--no-figures",
        "--run-name",
        &run_name,
        "--out",
        d.join("planted").to_str().unwrap(),
    ]);
    let _ = std::fs::remove_file(&planted);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a run used another user's file: {err}");
    assert!(err.contains("belongs to another user"), "{err}");
}

/// The network's impairments are the host's: a lockstep run over a lossy, jittery network equals
/// the in-process one, and the summary counts what each edge lost.
#[test]
fn an_impaired_network_is_the_same_in_lockstep_and_counted_per_edge() {
    let d = temp_dir("lossy");
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper-lossy-network.toml"
    );
    let run_in = |mode: &str, out: &Path| {
        run_ok(&[
            "run",
            "--scenario",
            scenario,
            "--mode",
            mode,
            "--duration",
            "10",
            "--no-figures",
            "--out",
            out.to_str().unwrap(),
        ]);
        std::fs::read(out.join("timeseries.csv")).unwrap()
    };
    let (a, b) = (d.join("in-process"), d.join("lockstep"));
    assert!(run_in("in-process", &a) == run_in("lockstep", &b));
    let s = summary(&b);
    let edges = s["network"].as_array().unwrap();
    assert_eq!(edges.len(), 14);
    for e in edges {
        let (sent, lost, delivered) = (
            e["sent"].as_u64().unwrap(),
            e["lost"].as_u64().unwrap(),
            e["delivered"].as_u64().unwrap(),
        );
        assert_eq!(sent, 10_001, "{e}");
        // About 9 % in bursts, and the outage's 1,001 samples.
        assert!((1_001 + 400..1_001 + 1_600).contains(&lost), "{e}");
        assert!(delivered + lost <= sent, "{e}");
        assert!(e["max_age"].as_f64().unwrap() > 1.0, "the outage: {e}");
    }
}

/// Every way a scenario reaches a host (built in, a file, an overlay, a sweep's sample, a
/// generated file) reaches its agent processes the same, in both modes: each side checks the
/// other's digest at every tick, every agent controls, and in lockstep the run equals the
/// in-process one byte for byte (a sweep's sample run in lockstep once ran the built-in
/// scenario's controllers: 8.6e-3 m tracking error against the sweep row's 5.3e-3).
#[test]
fn every_way_a_scenario_reaches_the_host_reaches_its_agents_in_both_modes() {
    let d = temp_dir("ways");
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let overlay = d.join("overlay.toml");
    std::fs::write(
        &overlay,
        format!(
            "base = {:?}\nname = \"overlay\"\n[gains]\nalpha = 3.0\n",
            shipped.join("paper.toml").to_str().unwrap()
        ),
    )
    .unwrap();
    let generated = d.join("generated.toml");
    run_ok(&[
        "generate",
        "--agents",
        "7",
        "--chords",
        "1",
        "--duration",
        "0.2",
        "--out",
        generated.to_str().unwrap(),
    ]);
    let spec = d.join("sweep.toml");
    std::fs::write(
        &spec,
        "name = \"ways\"\nsamples = 2\nseed = 5\nduration = 0.2\n[[vary]]\nfield = \"agents.*.theta_k0\"\nuniform = [1.0, 3.0]\n",
    )
    .unwrap();
    let sweep = d.join("sweep");
    run_ok(&[
        "sweep",
        "--spec",
        spec.to_str().unwrap(),
        "--no-figures",
        "--out",
        sweep.to_str().unwrap(),
    ]);
    let chain = shipped.join("paper-chain-rule.toml");
    let ways: [(&str, Vec<&str>); 5] = [
        ("built-in", vec!["--duration", "0.2"]),
        (
            "file",
            vec!["--duration", "0.2", "--scenario", chain.to_str().unwrap()],
        ),
        (
            "overlay",
            vec!["--duration", "0.2", "--scenario", overlay.to_str().unwrap()],
        ),
        ("generated", vec!["--scenario", generated.to_str().unwrap()]),
        (
            "from-sweep",
            vec!["--from-sweep", sweep.to_str().unwrap(), "--sample", "1"],
        ),
    ];
    for (way, source) in &ways {
        let run_in = |mode: &str| {
            let out = d.join(format!("{way}-{mode}"));
            let mut a = vec![
                "run",
                "--mode",
                mode,
                "--no-figures",
                "--out",
                out.to_str().unwrap(),
            ];
            if mode == "realtime" {
                // Slow enough for eight processes on a loaded 2-CPU machine: what is asserted
                // is that every agent controls, not how fast.
                a.extend(["--rate", "100"]);
            }
            a.extend(source);
            run_ok(&a);
            out
        };
        let reference = run_in("in-process");
        for mode in ["lockstep", "realtime"] {
            let out = run_in(mode);
            let s = summary(&out);
            assert_eq!(s["hil"]["lost"], serde_json::json!([]), "{way} {mode}");
            let believed = s["hil"]["believed_outputs"].as_array().unwrap();
            assert!(
                believed.iter().all(|n| n.as_u64() > Some(0)),
                "{way} {mode}: {believed:?}"
            );
            if mode == "lockstep" {
                assert!(
                    std::fs::read(out.join("timeseries.csv")).unwrap()
                        == std::fs::read(reference.join("timeseries.csv")).unwrap(),
                    "{way}: lockstep differs from in-process"
                );
            }
            // Lockstep only: in realtime a late answer's torque is held (a real-time run's
            // figures, not the sweep's).
            if *way == "from-sweep" && mode == "lockstep" {
                let row = |o: &Path| std::fs::read_to_string(o.join("sweep-row.csv")).unwrap();
                assert_eq!(row(&out), row(&reference), "{way} {mode}: the sweep's row");
            }
        }
    }
}

/// Agent 1 of an attached run (token 42) started by hand wrongly (with the flags `wrong`), and
/// rightly: at once with the wrong one (`together`) or once it left. The wrong process is told
/// why by the run's stamp and leaves (exit 2, saying `told`) without opening the agent's ports;
/// the host names it (`reason`, also on stderr) and waits for the right one, which controls:
/// the run equals the in-process one.
fn agent_1_started_wrongly_then_rightly(
    name: &str,
    wrong: &[&str],
    told: &str,
    reason: &str,
    together: bool,
) {
    let d = temp_dir(name);
    let run_name = format!("{name}-{}", std::process::id());
    let out = d.join("out");
    let host = Command::new(exe())
        .args(["run", "--attach", "--token", "42", "--run-name", &run_name])
        .args(["--duration", "0.3", "--no-figures", "--out"])
        .arg(&out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let agent = |i: usize, extra: &[&str]| {
        Command::new(exe())
            .args(["agent", "--run", &run_name, "--agent", &i.to_string()])
            .args(["--duration", "0.3"])
            .args(extra)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let rightly = ["--token", "42"];
    let wrong = agent(1, wrong);
    let wrong_pid = wrong.id();
    let mut right: Vec<Child> = (2..=6).map(|i| agent(i, &rightly)).collect();
    if together {
        right.push(agent(1, &rightly));
    }
    // Bounded: a host that took the wrong process for the agent would wait for it for minutes.
    let limit = Duration::from_secs(60);
    let wrong = common::output_within(wrong, "the wrong agent 1", limit);
    let said = String::from_utf8_lossy(&wrong.stderr);
    assert_eq!(wrong.status.code(), Some(2), "{said}");
    assert!(said.contains(told), "{said}");
    if !together {
        right.push(agent(1, &rightly));
    }
    let host = common::output_within(host, "the host", limit);
    let said = String::from_utf8_lossy(&host.stderr);
    assert!(host.status.success(), "{said}");
    assert!(
        said.contains(&format!("as agent 1 and was refused: it {reason}")),
        "{said}"
    );
    for a in right {
        let o = a.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let s = summary(&out);
    let refused = &s["hil"]["refused_processes"];
    assert_eq!(refused.as_array().map(Vec::len), Some(1), "{refused}");
    assert_eq!(refused[0]["agent"], 1, "{refused}");
    assert_eq!(refused[0]["pid"], wrong_pid, "{refused}");
    assert_same_as_in_process(&d, &out, "0.3", "the wrong process changed the run");
}

/// An agent started by hand with another scenario than its host's is refused on its
/// announcement and leaves; the right one, started once it has, controls.
#[test]
fn an_agent_with_another_scenario_is_refused_and_named_and_the_right_one_controls() {
    let chain = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper-chain-rule.toml"
    );
    agent_1_started_wrongly_then_rightly(
        "otherscenario",
        &["--token", "42", "--scenario", chain],
        "the host runs another scenario",
        "runs another scenario, controller or float type than this host",
        false,
    );
}

/// An agent started by hand with a mistyped token, at the same time as the right one, is told
/// so by the run's stamp and leaves, never holding the agent's ports (they admit one process);
/// the right one controls.
#[test]
fn an_agent_with_a_mistyped_token_is_told_and_leaves_and_the_right_one_controls() {
    agent_1_started_wrongly_then_rightly(
        "wrongtoken",
        &["--token", "43"],
        "runs under another token than --token 43",
        "was started with another token than this run's",
        true,
    );
}

/// `--rt` with `--wait busy` on fewer CPUs than processes would starve the agents (SCHED_FIFO
/// spinners sharing a CPU): refused with the reason. With a waiting strategy the agents get
/// their own CPU and policy (not the host's, inherited) and none is lost.
#[test]
fn rt_refuses_busy_waits_it_cannot_serve_and_loses_no_agent_otherwise() {
    let d = temp_dir("rt");
    let out = d.join("out");
    let cpus = std::thread::available_parallelism().unwrap().get();
    let o = common::run(&[
        "run",
        "--rt",
        "--wait",
        "busy",
        "--duration",
        "0.2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    if cpus < 7 {
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("busy with --rt: 7 processes on"), "{err}");
    }
    run_ok(&[
        "run",
        "--rt",
        "--wait",
        "event",
        "--duration",
        "0.2",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ]);
    let s = summary(&out);
    assert_eq!(s["hil"]["lost"], serde_json::json!([]));
    assert_same_as_in_process(&d, &out, "0.2", "--rt changed the run");
}

/// A `/dev/shm` with too little room is refused up front, naming it and the room needed (exit
/// 2), by the host and by an agent alike; before, a full one killed the host with SIGBUS (rc
/// 135, no message). Needs root for a mount namespace with a small tmpfs on `/dev/shm`; skipped
/// without, saying so, except under `CI=true`.
#[test]
fn a_dev_shm_without_room_is_refused_naming_it_before_anything_is_made() {
    if !common::root_or_skip() {
        return;
    }
    let d = temp_dir("shmfull");
    let out = d.join("out");
    for (size, args) in [
        (
            "128k",
            format!(
                "run --duration 0.1 --no-figures --out {}",
                out.to_str().unwrap()
            ),
        ),
        ("8k", "agent --run shmfull --agent 1 --token 1".to_string()),
    ] {
        let script = format!(
            "mount -t tmpfs -o size={size} tmpfs /dev/shm && exec {} {args}",
            exe()
        );
        let o = common::unshared(&script);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args}: {err}");
        assert!(
            err.contains("/dev/shm has") && err.contains("the run needs about"),
            "{args}: {err}"
        );
    }
    assert!(!out.exists(), "nothing was written");
}
