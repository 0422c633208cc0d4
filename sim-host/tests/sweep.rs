//! `sim-host sweep` and `run --from-sweep`: samples reproduce, alone and whatever the threads.

mod common;

use common::{run, run_ok, temp_dir};
use std::path::Path;

const SPEC: &str = r#"
name = "test-sweep"
base = "paper.toml"
samples = 3
seed = 9
duration = 0.5
controllers = ["paper", "baseline"]

[[vary]]
field = "agents.*.theta_k0"
uniform = [1.0, 3.0]

[[vary]]
field = "delays.*.phase"
uniform = [0.0, 6.283185307179586]

[[grid]]
field = "delays.*.amplitude"
factors = [1.0, 1.2]
"#;

/// A sweep file (and its base, a copy of the shipped paper scenario) in a fresh folder.
fn spec_in(d: &Path) -> String {
    let paper = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper.toml");
    std::fs::copy(paper, d.join("paper.toml")).unwrap();
    let spec = d.join("sweep.toml");
    std::fs::write(&spec, SPEC).unwrap();
    spec.to_str().unwrap().to_owned()
}

fn sweep(spec: &str, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "sweep",
        "--spec",
        spec,
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    run_ok(&args);
    std::fs::read_to_string(out.join("sweep.csv")).unwrap()
}

#[test]
fn a_sweep_is_the_same_on_one_thread_or_all_and_any_sample_reproduces_alone() {
    let d = temp_dir("sweep");
    let spec = spec_in(&d);
    let all = sweep(&spec, &d.join("a"), &[]);
    let one = sweep(&spec, &d.join("b"), &["--jobs", "1"]);
    assert_eq!(all, one, "the same rows on one thread");
    let lines: Vec<&str> = all.lines().collect();
    assert_eq!(
        lines.len(),
        1 + 2 * 3 * 2,
        "header, grid points × draws × controllers"
    );
    assert!(lines[0].starts_with("sample,point,group,controller,seed,status,"));
    assert!(lines[1..].iter().all(|l| l.contains(",ok,")), "{all}");
    // Sample 4 (grid point 1, draw 1) with the baseline, in full, from the folder alone.
    let out = d.join("sample4");
    run_ok(&[
        "run",
        "--from-sweep",
        d.join("a").to_str().unwrap(),
        "--sample",
        "4",
        "--controller",
        "baseline",
        "--mode",
        "in-process",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ]);
    let row = std::fs::read_to_string(out.join("sweep-row.csv")).unwrap();
    let row: Vec<&str> = row.lines().collect();
    assert_eq!(row[0], lines[0], "the same columns");
    let expected = lines
        .iter()
        .find(|l| l.starts_with("4,1,") && l.contains(",baseline,"))
        .unwrap();
    assert_eq!(&row[1], expected);
    assert!(out.join("timeseries.csv").is_file());
    // The draws differ between samples, and the summary has every group.
    assert_ne!(lines[1].split(',').nth(6), lines[3].split(',').nth(6));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("a/summary.json")).unwrap()).unwrap();
    assert_eq!(s["groups"].as_array().unwrap().len(), 4);
    assert_eq!(s["comparisons"].as_array().unwrap().len(), 2);
}

#[test]
fn bad_sweep_input_is_refused_naming_the_place() {
    let d = temp_dir("badsweep");
    let spec = spec_in(&d);
    let bad = d.join("bad.toml");
    std::fs::write(&bad, SPEC.replace("samples = 3", "samples = -1")).unwrap();
    let o = run(&[
        "sweep",
        "--spec",
        bad.to_str().unwrap(),
        "--out",
        d.join("o").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml:4") && !err.contains("panicked"),
        "{err}"
    );
    assert!(!d.join("o").exists());
    let out = d.join("a");
    sweep(&spec, &out, &[]);
    let x = d.join("x");
    for (args, flag) in [
        (vec!["--sample", "12"], "--sample"),
        (vec!["--sample", "1", "--duration", "1"], "--duration"),
        (vec!["--sample", "1", "--float", "f32"], "--float"),
    ] {
        let mut a = vec![
            "run",
            "--from-sweep",
            out.to_str().unwrap(),
            "--mode",
            "in-process",
        ];
        a.extend(args);
        a.extend(["--out", x.to_str().unwrap()]);
        let o = run(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {err}");
        assert!(err.contains(flag), "{a:?}: {err}");
    }
}
