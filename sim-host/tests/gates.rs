//! The program's gates: every flag and field that names a file it reads goes through one gate
//! (a regular file, bounded, read once), every file it writes through another (a temporary
//! name and a rename, no link followed, nothing foreign replaced without `--force`), both
//! checked before any work starts.

mod common;

use common::{run, run_ok, run_within, temp_dir};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

/// What a careless or hostile user can put where a file is expected.
fn bad_files(d: &Path) -> Vec<(&'static str, PathBuf)> {
    let fifo = d.join("fifo.toml");
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let folder = d.join("folder.toml");
    std::fs::create_dir(&folder).unwrap();
    let dangling = d.join("dangling.toml");
    std::os::unix::fs::symlink(d.join("nowhere.toml"), &dangling).unwrap();
    vec![
        ("a FIFO", fifo),
        ("/dev/zero", PathBuf::from("/dev/zero")),
        ("a folder", folder),
        ("a dangling link", dangling),
    ]
}

/// A small sweep file whose base is `base` (a path as written in the file).
fn sweep_spec(base: &str, grid: &str) -> String {
    format!("name = \"gate\"\nbase = \"{base}\"\nsamples = 1\nseed = 1\nduration = 0.01\n{grid}")
}

/// `sim-host args` is refused as bad input (exit 2), its message saying `says`.
fn refused(args: &[&str], says: &str) {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(says), "{args:?}: {err}");
}

fn refused_within(args: &[&str], names: &Path, what: &str) {
    let o = run_within(args, Stdio::null(), Duration::from_secs(60));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{what}: {args:?}: {err}");
    assert!(
        err.contains(&*names.to_string_lossy()) && !err.contains("panicked"),
        "{what}: {args:?}: the message names the file:\n{err}"
    );
}

#[test]
fn every_flag_and_field_that_names_a_file_refuses_a_fifo_dev_zero_a_folder_and_a_dangling_link() {
    let d = temp_dir("readgate");
    let out = d.join("out");
    let out = out.to_str().unwrap();
    let paper = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper.toml");
    for (what, bad) in bad_files(&d) {
        let b = bad.to_str().unwrap();
        // Flags.
        for args in [
            vec!["run", "--scenario", b, "--mode", "in-process", "--out", out],
            vec!["run", "--scenario", b, "--out", out],
            vec!["check", "--scenario", b],
            vec!["sweep", "--spec", b, "--out", out],
            vec![
                "agent",
                "--run",
                "x",
                "--agent",
                "1",
                "--token",
                "1",
                "--scenario",
                b,
            ],
            vec![
                "run",
                "--firmware",
                "1",
                "--firmware-image",
                b,
                "--out",
                out,
            ],
        ] {
            refused_within(&args, &bad, what);
        }
        // Fields: an overlay's base, a sweep's base, a sweep's grid scenario.
        let overlay = d.join("overlay.toml");
        std::fs::write(&overlay, format!("base = \"{b}\"\n")).unwrap();
        refused_within(
            &["check", "--scenario", overlay.to_str().unwrap()],
            &bad,
            what,
        );
        let spec = d.join("spec.toml");
        std::fs::write(&spec, sweep_spec(b, "")).unwrap();
        let s = spec.to_str().unwrap();
        refused_within(&["sweep", "--spec", s, "--out", out], &bad, what);
        let grid = format!("[[grid]]\nscenarios = [\"{b}\"]\n");
        std::fs::write(&spec, sweep_spec(paper, &grid)).unwrap();
        refused_within(&["sweep", "--spec", s, "--out", out], &bad, what);
        // A sweep folder's kept files.
        let folder = d.join("sweepdir");
        let _ = std::fs::remove_dir_all(&folder);
        std::fs::create_dir(&folder).unwrap();
        let kept = folder.join("sweep.digests");
        std::os::unix::fs::symlink(&bad, &kept).unwrap();
        let args = [
            "run",
            "--from-sweep",
            folder.to_str().unwrap(),
            "--sample",
            "0",
            "--out",
            out,
        ];
        refused_within(&args, &kept, what);
    }
    assert!(!Path::new(out).exists(), "nothing was written");
}

#[test]
fn a_sweep_file_through_a_pipe_is_refused_not_read_twice() {
    let d = temp_dir("pipespec");
    let out = d.join("out");
    let mut child = std::process::Command::new(common::exe())
        .args([
            "sweep",
            "--spec",
            "/dev/stdin",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let text = sweep_spec(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper.toml"),
        "",
    );
    use std::io::Write;
    let _ = child.stdin.take().unwrap().write_all(text.as_bytes());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("a pipe, not a regular file"), "{err}");
    assert!(!out.exists());
}

#[test]
fn generate_writes_through_a_temporary_name_and_replaces_nothing_without_force() {
    let d = temp_dir("writegate");
    let target = d.join("target.toml");
    std::fs::write(&target, "the user's own file").unwrap();
    let planted = d.join("planted.toml");
    std::os::unix::fs::symlink(&target, &planted).unwrap();
    let generate = |out: &Path, extra: &[&str]| {
        let mut a = vec!["generate", "--agents", "8", "--out", out.to_str().unwrap()];
        a.extend(extra);
        run(&a)
    };
    for existing in [&target, &planted] {
        let o = generate(existing, &[]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("exists; give --force"), "{err}");
    }
    assert_eq!(
        std::fs::read_to_string(&target).unwrap(),
        "the user's own file"
    );
    // With --force the link is replaced by the file, never written through.
    assert!(generate(&planted, &["--force"]).status.success());
    assert!(!std::fs::symlink_metadata(&planted).unwrap().is_symlink());
    assert_eq!(
        std::fs::read_to_string(&target).unwrap(),
        "the user's own file"
    );
    assert!(std::fs::read_to_string(&planted)
        .unwrap()
        .contains("[[agents]]"));
    // A number past the largest is refused, not wrapped to no chords.
    let o = generate(&d.join("huge.toml"), &["--chords", "18446744073709551615"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!d.join("huge.toml").exists());
    // A folder that cannot be written is found before anything is generated.
    let o = generate(Path::new("/proc/nowhere/x.toml"), &[]);
    assert_eq!(o.status.code(), Some(2));
    let leftovers: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// The shipped sweep of whole scenarios, cut to one draw of 10 ms, in `d`: its scenarios
/// referred to relative to the spec's folder, as the shipped file does.
fn grid_sweep(d: &Path) -> PathBuf {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let dir = d.join("spec/sweeps");
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["paper.toml", "paper-chain-rule.toml", "paper-standard.toml"] {
        std::fs::copy(shipped.join(f), d.join("spec").join(f)).unwrap();
    }
    let text =
        std::fs::read_to_string(shipped.join("sweeps/forms-and-parameterizations.toml")).unwrap();
    let mut t: toml::Table = toml::from_str(&text).unwrap();
    t.insert("samples".into(), toml::Value::Integer(1));
    t.insert("duration".into(), toml::Value::Float(0.01));
    let spec = dir.join("forms.toml");
    std::fs::write(&spec, toml::to_string(&t).unwrap()).unwrap();
    spec
}

/// A CSV line's non-empty cells by column (a single row's file has only the columns its own
/// values fill; the sweep's, those of every row).
fn cells<'a>(header: &'a str, line: &'a str) -> std::collections::BTreeMap<&'a str, &'a str> {
    header
        .split(',')
        .zip(line.split(','))
        .filter(|(_, v)| !v.is_empty())
        .collect()
}

#[test]
fn a_sweep_folder_holds_all_it_needs_and_refuses_edits_and_overwrites() {
    let d = temp_dir("sweepfolder");
    let spec = grid_sweep(&d);
    let out = d.join("out");
    run_ok(&[
        "sweep",
        "--spec",
        spec.to_str().unwrap(),
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ]);
    // Moved away from the spec and its scenarios, the folder still reproduces every sample.
    let moved = d.join("moved");
    std::fs::rename(&out, &moved).unwrap();
    std::fs::remove_dir_all(d.join("spec")).unwrap();
    let rows = std::fs::read_to_string(moved.join("sweep.csv")).unwrap();
    let rows: Vec<&str> = rows.lines().collect();
    assert_eq!(rows.len(), 4, "header and three scenarios");
    for k in 0..3 {
        let again = d.join(format!("again{k}"));
        let k = k.to_string();
        run_ok(&[
            "run",
            "--from-sweep",
            moved.to_str().unwrap(),
            "--sample",
            &k,
            "--mode",
            "in-process",
            "--no-figures",
            "--out",
            again.to_str().unwrap(),
        ]);
        let row = std::fs::read_to_string(again.join("sweep-row.csv")).unwrap();
        let row: Vec<&str> = row.lines().collect();
        let line = rows[1 + k.parse::<usize>().unwrap()];
        assert_eq!(cells(row[0], row[1]), cells(rows[0], line), "sample {k}");
    }
    // Sample 0 of the sweep in `dir`, into `out`.
    fn sample0<'a>(dir: &'a str, out: &'a str) -> [&'a str; 9] {
        [
            "run",
            "--from-sweep",
            dir,
            "--sample",
            "0",
            "--mode",
            "in-process",
            "--out",
            out,
        ]
    }
    let moved_dir = moved.to_str().unwrap();
    // Its own folder is not a run's output.
    refused(&sample0(moved_dir, moved_dir), "the sweep's own folder");
    // An edited kept file is refused, naming it.
    let base = moved.join("base.toml");
    let text = std::fs::read_to_string(&base).unwrap();
    std::fs::write(&base, text.replacen("0.5", "0.6", 1)).unwrap();
    let edited = d.join("edited");
    refused(
        &sample0(moved_dir, edited.to_str().unwrap()),
        "base.toml was changed",
    );
    // A sweep into its spec's own folder would replace the user's files, even with --force.
    let spec2 = moved.join("sweep.toml");
    refused(
        &[
            "sweep",
            "--spec",
            spec2.to_str().unwrap(),
            "--force",
            "--out",
            moved.to_str().unwrap(),
        ],
        "holds the sweep file",
    );
    // --jobs is bounded.
    refused(
        &[
            "sweep",
            "--spec",
            spec2.to_str().unwrap(),
            "--jobs",
            "100000",
            "--out",
            d.join("j").to_str().unwrap(),
        ],
        "--jobs",
    );
}

#[test]
fn names_and_labels_that_would_break_a_terminal_or_a_table_are_refused() {
    let d = temp_dir("names");
    let paper = common::paper_text();
    for name in ["a\u{1b}[31mred", "two\nlines", "a|b", "a,b"] {
        let f = d.join("named.toml");
        let quoted = toml::Value::String(name.into()).to_string();
        let text = paper.replacen("name = \"paper\"", &format!("name = {quoted}"), 1);
        assert_ne!(text, paper);
        std::fs::write(&f, text).unwrap();
        let o = run(&["check", "--scenario", f.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name:?}: {err}");
        assert!(
            err.contains("name") && !err.contains('\u{1b}'),
            "{name:?}: {err}"
        );
    }
}

/// An output folder that cannot be written into, or a link where the program's figures go, is
/// found before the first tick (exit 2), not after the whole run.
#[test]
fn an_output_folder_that_cannot_take_the_outputs_is_refused_before_the_run() {
    let d = temp_dir("outcheck");
    let out = d.join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join(".sim-host-run"), "").unwrap();
    std::os::unix::fs::symlink(&d, out.join("figures")).unwrap();
    refused(
        &[
            "run",
            "--mode",
            "in-process",
            "--out",
            out.to_str().unwrap(),
        ],
        "figures: is a link",
    );
    if !nix::unistd::getuid().is_root() {
        eprintln!("skipped the read-only folder: needs root for a mount namespace");
        return;
    }
    // Read-only (even root cannot write there): a tmpfs mounted so in a namespace of our own.
    let ro = d.join("ro");
    std::fs::create_dir(&ro).unwrap();
    let script = format!(
        "mount -t tmpfs -o ro tmpfs {ro} && exec {} run --mode in-process --out {ro}",
        common::exe(),
        ro = ro.display()
    );
    let o = common::unshared(&script);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("may not write into it"), "{err}");
}

/// A sweep interrupted (SIGINT) keeps every run it made, marks its summary partial and exits
/// 1; while it runs, a second sweep or run into the same folder is refused.
#[test]
fn an_interrupted_sweep_keeps_its_rows_and_a_second_writer_is_refused_meanwhile() {
    let d = temp_dir("interrupt");
    let spec = d.join("long.toml");
    // Thousands of runs of 1 s: minutes of work, interrupted after a moment.
    std::fs::write(
        &spec,
        "name = \"long\"\nsamples = 5000\nseed = 3\nduration = 1.0\n[[vary]]\nfield = \"agents.*.theta_k0\"\nuniform = [1.0, 3.0]\n",
    )
    .unwrap();
    let out = d.join("out");
    let child = std::process::Command::new(common::exe())
        .args([
            "sweep",
            "--spec",
            spec.to_str().unwrap(),
            "--no-figures",
            "--out",
        ])
        .arg(&out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    for second in [
        vec![
            "sweep",
            "--spec",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        vec![
            "run",
            "--mode",
            "in-process",
            "--out",
            out.to_str().unwrap(),
        ],
    ] {
        let o = run(&second);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{second:?}: {err}");
        assert!(err.contains("another sim-host"), "{second:?}: {err}");
    }
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGINT,
    )
    .unwrap();
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("sweep interrupted"), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["complete"], false);
    let (made, not) = (s["runs"].as_u64().unwrap(), s["not_run"].as_u64().unwrap());
    assert!(made > 0 && not > 0 && made + not == 5000, "{made} + {not}");
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 5000,
        "a row for every run, made or not"
    );
    assert_eq!(csv.matches(",not-run,").count() as u64, not);
    assert!(std::fs::read_to_string(out.join("report.md"))
        .unwrap()
        .contains("**PARTIAL**"));
}
