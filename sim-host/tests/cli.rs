//! The `sim-host` binary on good and bad input: exit codes, messages, outputs.

mod common;

use common::{paper_text, run as sim_host, summary, temp_dir};
use std::path::{Path, PathBuf};
use std::process::Output;

/// Runs `sim-host run` (in-process) on the paper scenario with one text replacement; returns
/// the output and the directory it was told to write into.
fn run_edited(name: &str, from: &str, to: &str) -> (Output, PathBuf) {
    let dir = temp_dir(name);
    let text = paper_text();
    assert!(text.contains(from), "fixture `{from}`");
    let file = dir.join("s.toml");
    std::fs::write(&file, text.replacen(from, to, 1)).unwrap();
    let out = dir.join("out");
    let o = sim_host(&[
        "run",
        "--mode",
        "in-process",
        "--scenario",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--no-figures",
    ]);
    (o, out)
}

fn assert_rejected(o: &Output, out: &Path, expect: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for e in expect {
        assert!(err.contains(e), "`{e}` not in: {err}");
    }
    assert!(
        !out.exists(),
        "no output is written for a rejected scenario"
    );
}

#[test]
fn malformed_toml_is_rejected_with_file_and_line() {
    let (o, out) = run_edited("malformed", "k1 = 1.35", "k1 = [1.35");
    assert_rejected(&o, &out, &["s.toml:", "error:"]);
}

#[test]
fn missing_field_is_rejected() {
    let (o, out) = run_edited("missing", "substeps = 4", "");
    assert_rejected(&o, &out, &["substeps"]);
}

#[test]
fn non_positive_gain_is_rejected() {
    let (o, out) = run_edited("gain", "alpha = 17.0", "alpha = 0.0");
    assert_rejected(&o, &out, &["gains.alpha", "positive"]);
}

#[test]
fn missing_neighbour_is_rejected() {
    let (o, out) = run_edited(
        "neighbour",
        "{ from = 2, weight = 0.5, delay = \"x\" }",
        "{ from = 7, weight = 0.5, delay = \"x\" }",
    );
    assert_rejected(
        &o,
        &out,
        &["agents[0].neighbours[0].from", "agent 7 does not exist"],
    );
}

#[test]
fn delay_rate_of_one_is_rejected() {
    let (o, out) = run_edited(
        "rate",
        "m = { offset = 0.4, amplitude = 0.4, omega = 0.5, phase = 0.0 }",
        "m = { offset = 0.4, amplitude = 0.4, omega = 2.5, phase = 0.0 }",
    );
    assert_rejected(&o, &out, &["delays.m", "reaches 1"]);
}

#[test]
fn duplicate_edge_is_rejected() {
    let (o, out) = run_edited(
        "dup",
        "{ from = 3, weight = 0.5, delay = \"x\" }",
        "{ from = 3, weight = 0.5, delay = \"x\" },\n    { from = 3, weight = 0.1, delay = \"x\" }",
    );
    assert_rejected(&o, &out, &["duplicate edge (6, 3)"]);
}

#[test]
fn bad_duration_is_rejected() {
    let dir = temp_dir("duration");
    let out = dir.join("out");
    let o = sim_host(&["run", "--duration=-1", "--out", out.to_str().unwrap()]);
    assert_rejected(&o, &out, &["--duration"]);
}

#[test]
fn check_prints_the_graph_findings() {
    let o = sim_host(&["check"]);
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("[[2, 3, 4, 6], [1], [5]]"), "{s}");
    assert!(s.contains("strongly connected: NO"), "{s}");
    assert!(s.contains("clamped"), "{s}");
}

#[test]
fn short_run_writes_the_spec_csv_summary_and_report() {
    let dir = temp_dir("short");
    let out = dir.join("out");
    let o = sim_host(&["run", "--duration", "0.5", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header.len(),
        3 + 6 * 12 + 6,
        "docs/SPEC.md §9 columns, then fault1..fault6"
    );
    assert_eq!(&header[..5], &["t", "xd1", "xd2", "x1_1", "x1_2"]);
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 51, "rows every 10 ms from 0 to 0.5 s");
    assert_eq!(rows[1][0], 0.01);
    assert!(rows
        .iter()
        .all(|r| r.len() == header.len() && r.iter().all(|v| v.is_finite())));
    let summary: serde_json::Value = summary(&out);
    assert_eq!(summary["complete"], true);
    assert_eq!(summary["graph"]["strongly_connected"], false);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| t [s] |") && report.contains("figures/fig2_position_errors.png"));
    for f in [
        "fig2_position_errors",
        "fig3_velocity_errors",
        "fig4_positions",
        "fig5_sync_errors",
        "fig6_kinematic_estimates",
        "torques",
        "dynamic_estimates",
        "error_norms_log",
    ] {
        let png = std::fs::read(out.join("figures").join(format!("{f}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{f} is a PNG");
    }
}

#[test]
fn a_failing_tick_keeps_what_was_recorded_and_marks_the_summary_partial() {
    // An absurd observer gain (α = 10⁶, inside the accepted range) makes the loop blow up within
    // a few ticks: the joint rates leave their plausible bound and the next tick is refused.
    let (o, out) = run_edited("diverging", "alpha = 17.0", "alpha = 1e6");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the controller refused the tick")
            && err.contains("beyond its plausible bound"),
        "{err}"
    );
    let summary: serde_json::Value = summary(&out);
    assert_eq!(summary["complete"], false);
    assert_eq!(summary["ending"], "failed");
    let failed_at = summary["ticks"].as_u64().unwrap();
    assert!(
        (1..10).contains(&failed_at),
        "fails within the first row: {failed_at}"
    );
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        2,
        "the header and the row of tick 0, kept"
    );
    assert!(std::fs::read_to_string(out.join("report.md"))
        .unwrap()
        .contains("PARTIAL RUN"));
}

#[test]
fn a_singular_start_is_bad_input_at_its_field() {
    let (o, out) = run_edited(
        "singular",
        "theta_k0 = [2.0236432494005134, 2.9009273926518704]",
        "theta_k0 = [0.0, 0.0]",
    );
    assert_rejected(&o, &out, &["agents[0].theta_k0", "singular"]);
}

/// The README's synopsis of each subcommand lists every flag it has, as a whole flag (`--run`
/// is not found inside `--run-name`): a flag added to the CLI without a word in the README, or
/// listed under the wrong subcommand, fails here.
#[test]
fn the_readme_names_every_flag_of_every_subcommand() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md"))
            .unwrap();
    let flags_in = |text: &str| -> Vec<String> {
        text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
            .filter_map(|w| w.strip_prefix("--"))
            .filter(|w| !w.is_empty() && *w != "help")
            .map(str::to_owned)
            .collect()
    };
    for command in ["run", "agent", "check", "generate", "sweep", "sweep-merge"] {
        // The synopsis: the indented `sim-host <command>` line and its continuation lines.
        let start = format!("    sim-host {command} ");
        let synopsis: String = readme
            .lines()
            .skip_while(|l| !l.starts_with(&start))
            .enumerate()
            .take_while(|(i, l)| {
                *i == 0 || (l.starts_with("       ") && !l.trim_start().starts_with("sim-host"))
            })
            .map(|(_, l)| format!("{l}\n"))
            .collect();
        assert!(
            !synopsis.is_empty(),
            "README.md has no synopsis of `sim-host {command}`"
        );
        let documented = flags_in(&synopsis);
        let help = sim_host(&[command, "--help"]);
        assert!(help.status.success());
        let text = String::from_utf8_lossy(&help.stdout);
        // Flags are the first word of a help line; other `--x` in descriptions are references.
        let flags: Vec<String> = text
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .filter_map(|w| w.strip_prefix("--"))
            .filter(|w| *w != "help")
            .map(str::to_owned)
            .collect();
        assert!(flags.len() >= 2, "{command}: no flags found in\n{text}");
        for f in &flags {
            assert!(
                documented.contains(f),
                "README.md's synopsis of `sim-host {command}` does not list `--{f}`:\n{synopsis}"
            );
        }
        for f in &documented {
            assert!(
                flags.contains(f),
                "README.md lists `sim-host {command} --{f}`, which does not exist"
            );
        }
    }
}

/// A short in-process run into `out` with `extra` flags.
fn short_run(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["run", "--mode", "in-process", "--duration", "0.05"];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    sim_host(&args)
}

#[test]
fn a_folder_that_is_not_a_run_is_refused_unless_forced_and_never_emptied() {
    let out = temp_dir("foreign").join("out");
    std::fs::create_dir_all(out.join("figures")).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    std::fs::write(out.join("figures/keep.png"), "mine").unwrap();
    let o = short_run(&out, &["--no-figures"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("holds no sim-host run") && err.contains("--force"),
        "{err}"
    );
    assert!(!out.join("timeseries.csv").exists());
    let o = short_run(&out, &["--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.join("timeseries.csv").is_file()
            && out.join("figures/fig2_position_errors.png").is_file()
    );
    // The next run removes only what the previous one wrote.
    let o = short_run(&out, &["--no-figures"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("figures/keep.png")).unwrap(),
        "mine"
    );
    assert!(
        !out.join("figures/fig2_position_errors.png").exists(),
        "its own old figures go"
    );
    let leftovers: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn a_link_planted_in_the_output_folder_is_replaced_not_written_through() {
    let d = temp_dir("link");
    let out = d.join("out");
    assert!(short_run(&out, &["--no-figures"]).status.success());
    let victim = d.join("victim.txt");
    std::fs::write(&victim, "precious").unwrap();
    for name in ["timeseries.csv", "summary.json"] {
        std::fs::remove_file(out.join(name)).unwrap();
        std::os::unix::fs::symlink(&victim, out.join(name)).unwrap();
    }
    let o = short_run(&out, &["--no-figures"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
    for name in ["timeseries.csv", "summary.json"] {
        let m = std::fs::symlink_metadata(out.join(name)).unwrap();
        assert!(m.is_file(), "{name} is the run's own file again");
    }
}

#[test]
fn an_out_that_is_a_file_is_bad_input() {
    let d = temp_dir("outfile");
    let file = d.join("plain");
    std::fs::write(&file, "x").unwrap();
    let o = short_run(&file, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("is not a folder"), "{err}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
    // Below a file, the folder cannot be made: said up front, before any agent starts.
    let o = short_run(&file.join("sub/out"), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("cannot be created"), "{err}");
}

#[test]
fn out_of_range_and_conflicting_flags_are_bad_input_before_anything_starts() {
    let d = temp_dir("limits");
    let out = d.join("out");
    let o = out.to_str().unwrap();
    let long_name = "a".repeat(100);
    let slow = d.join("slow.toml");
    std::fs::write(
        &slow,
        paper_text()
            .replacen("period = 0.001 ", "period = 10.0 ", 1)
            .replacen("duration = 20.0 ", "duration = 100.0 ", 1),
    )
    .unwrap();
    let slow = slow.to_str().unwrap();
    for (args, flag) in [
        // A realtime rate from the scenario's period is held to the same range as --rate.
        (
            vec!["run", "--mode", "realtime", "--scenario", slow, "--out", o],
            "--rate",
        ),
        (
            vec!["agent", "--run", &long_name, "--agent", "1", "--token", "1"],
            "--run",
        ),
        (
            vec![
                "agent",
                "--run",
                "r",
                "--agent",
                "1",
                "--token",
                "1",
                "--period-ns",
                "0",
            ],
            "--period-ns",
        ),
        (vec!["generate", "--agents", "70000", "--out", o], "agents"),
        (
            vec!["run", "--mode", "realtime", "--rate", "1e12", "--out", o],
            "--rate",
        ),
        (
            vec!["run", "--mode", "realtime", "--rate", "1e-12", "--out", o],
            "--rate",
        ),
        (
            vec!["run", "--agent-timeout-ms", "0", "--out", o],
            "--agent-timeout-ms",
        ),
        (
            vec!["run", "--run-name", &long_name, "--out", o],
            "--run-name",
        ),
        (vec!["run", "--duration", "1e15", "--out", o], "--duration"),
        (
            vec!["run", "--mode", "in-process", "--rt", "--out", o],
            "--rt",
        ),
        (
            vec!["run", "--mode", "in-process", "--attach", "--out", o],
            "--attach",
        ),
        (
            vec!["run", "--mode", "in-process", "--wait", "busy", "--out", o],
            "--wait",
        ),
        (vec!["run", "--trigger", "event", "--out", o], "--trigger"),
        (vec!["run", "--wait", "sometimes", "--out", o], "--wait"),
        // Remote agents: of the scenario, each once, woken by events only, and never given a
        // time-out they would take for a dead host.
        (
            vec!["run", "--mode", "in-process", "--remote", "all", "--out", o],
            "--remote",
        ),
        (vec!["run", "--remote", "7", "--out", o], "--remote"),
        (vec!["run", "--remote", "2,2", "--out", o], "--remote"),
        (
            vec!["run", "--remote", "all", "--wait", "busy", "--out", o],
            "--wait",
        ),
        (
            vec!["run", "--remote", "all", "--restart-faulted", "--out", o],
            "--restart-faulted",
        ),
        (
            vec![
                "run",
                "--remote",
                "1",
                "--agent-timeout-ms",
                "5000",
                "--out",
                o,
            ],
            "--agent-timeout-ms",
        ),
        // The agents' command files are for agents started by hand.
        (
            vec![
                "run",
                "--mode",
                "in-process",
                "--agent-commands",
                o,
                "--out",
                o,
            ],
            "--agent-commands",
        ),
        (
            vec!["run", "--agent-commands", o, "--out", o],
            "--agent-commands",
        ),
    ] {
        let r = sim_host(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(flag) && !err.contains("panicked"),
            "{args:?}: {err}"
        );
    }
    assert!(!out.exists(), "nothing was written");
}

#[test]
fn check_into_a_closed_pipe_is_not_an_error() {
    use std::process::{Command, Stdio};
    let mut child = Command::new(common::exe())
        .arg("check")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader is gone before a word is written
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && !err.contains("panicked"), "{err}");
}

/// Ctrl-C ends even a run of a million simulated seconds at once: what the end of a run does
/// (checks, summary, report) costs what was simulated, not what was asked for.
#[test]
fn an_interrupted_long_run_ends_promptly() {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};
    let out = temp_dir("long").join("out");
    let mut child = Command::new(common::exe())
        .args([
            "run",
            "--mode",
            "in-process",
            "--no-figures",
            "--duration",
            "1e6",
        ])
        .arg("--out")
        .arg(&out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let pid = nix::unistd::Pid::from_raw(child.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).unwrap();
    let signalled = Instant::now();
    let status = child.wait().unwrap();
    let took = signalled.elapsed();
    assert_eq!(status.code(), Some(1));
    let s = summary(&out);
    assert_eq!(s["ending"], "interrupted");
    // Generous for this VM's pauses; without the bounds the end of this run took minutes.
    assert!(took < Duration::from_secs(5), "took {took:?} to end");
}

#[test]
fn a_hil_run_of_more_agents_than_it_supports_is_refused_up_front_and_a_one_tick_run_works() {
    let d = temp_dir("hugerun");
    let file = d.join("many.toml");
    let g = sim_host(&[
        "generate",
        "--agents",
        "100",
        "--out",
        file.to_str().unwrap(),
    ]);
    assert!(g.status.success(), "{}", String::from_utf8_lossy(&g.stderr));
    let out = d.join("out");
    let o = sim_host(&[
        "run",
        "--scenario",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("at most 64") && err.contains("in-process"),
        "{err}"
    );
    assert!(!out.exists(), "nothing spawned or written");
    // The shortest run there is: duration = period, one integrated tick.
    let o = sim_host(&[
        "run",
        "--mode",
        "in-process",
        "--duration",
        "0.001",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(summary(&out)["ticks"], 2);
}

#[test]
fn a_figures_link_or_an_edited_manifest_cannot_point_a_removal_outside_the_folder() {
    let d = temp_dir("figlink");
    let out = d.join("out");
    let o = short_run(&out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Files of the same names elsewhere, reached through a link where figures/ was.
    let victim = d.join("victim");
    std::fs::create_dir_all(&victim).unwrap();
    for e in std::fs::read_dir(out.join("figures")).unwrap().flatten() {
        std::fs::write(victim.join(e.file_name()), "precious").unwrap();
    }
    std::fs::remove_dir_all(out.join("figures")).unwrap();
    std::os::unix::fs::symlink(&victim, out.join("figures")).unwrap();
    // And a manifest edited to list a file the program never writes.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let manifest = out.join(".sim-host-run");
    let mut m = std::fs::read_to_string(&manifest).unwrap();
    m.push_str("notes.txt\nfigures/../notes.txt\n");
    std::fs::write(&manifest, m).unwrap();
    // The link where figures/ goes is found before the run (exit 2), even without figures.
    let o = short_run(&out, &["--no-figures"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("figures: is a link"), "{err}");
    let kept = std::fs::read_dir(&victim).unwrap().count();
    assert!(kept >= 8, "the linked folder kept its files: {kept}");
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
}
