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

/// `sim-host sweep --shard` of `spec` into `out` with the environment `env`; the process's
/// output.
fn shard(spec: &str, out: &Path, shard: &str, env: &[(&str, &str)]) -> std::process::Output {
    let mut c = std::process::Command::new(common::exe());
    c.args(["sweep", "--spec", spec, "--no-figures", "--jobs", "1"])
        .args(["--shard", shard, "--out", out.to_str().unwrap()]);
    for v in sweep::shard::vars::ALL {
        c.env_remove(v);
    }
    c.envs(env.iter().copied());
    c.output().expect("sim-host runs")
}

fn shard_ok(spec: &str, out: &Path, which: &str, env: &[(&str, &str)]) {
    let o = shard(spec, out, which, env);
    assert!(
        o.status.success(),
        "--shard {which}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `sim-host sweep-merge` of `shards` into `out`.
fn merge(shards: &[&Path], out: &Path) -> std::process::Output {
    let mut args = vec!["sweep-merge"];
    args.extend(shards.iter().map(|p| p.to_str().unwrap()));
    args.extend(["--out", out.to_str().unwrap()]);
    run(&args)
}

/// A merge that fails with exit 2 and says `what`.
fn merge_refused(shards: &[&Path], out: &Path, what: &[&str]) {
    let o = merge(shards, out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for w in what {
        assert!(err.contains(w), "expected `{w}` in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        !out.join("sweep.csv").exists(),
        "a refused merge wrote {}",
        out.display()
    );
}

/// FNV-1a, 64 bits: the digest the kept files' list and the manifests write.
fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// A summary without what says how the runs were spread (threads, wall time, shards).
fn summary_of_runs(dir: &Path) -> serde_json::Value {
    let mut s = common::summary(dir);
    for k in ["threads", "wall_s", "shards"] {
        s.as_object_mut().unwrap().remove(k).expect(k);
    }
    s
}

#[test]
fn shards_run_apart_and_merged_are_the_one_machine_sweep_byte_for_byte() {
    let d = temp_dir("shards");
    let spec = spec_in(&d);
    let one = d.join("one");
    run_ok(&["sweep", "--spec", &spec, "--out", one.to_str().unwrap()]);
    // 6 samples in 4 shards of 1, 2, 1 and 2 samples; shard 2 as Slurm's array task 2 of
    // --array=1-4, shard 4 as Kubernetes' index 3 of 4.
    let dirs: Vec<_> = (1..=4).map(|k| d.join(format!("s{k}"))).collect();
    shard_ok(&spec, &dirs[0], "1/4", &[]);
    let slurm = [
        ("SLURM_ARRAY_TASK_ID", "2"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_MAX", "4"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
    ];
    shard_ok(&spec, &dirs[1], "auto", &slurm);
    shard_ok(&spec, &dirs[2], "3/4", &[]);
    shard_ok(&spec, &dirs[3], "auto/4", &[("JOB_COMPLETION_INDEX", "3")]);
    let manifest = |k: usize| -> toml::Table {
        toml::from_str(&std::fs::read_to_string(dirs[k].join("shard.toml")).unwrap()).unwrap()
    };
    assert_eq!(manifest(1)["shard"].as_integer(), Some(2));
    assert_eq!(manifest(1)["samples"].as_array().unwrap().len(), 2);
    assert_eq!(manifest(3)["samples"].to_string(), "[4, 6]");
    assert_eq!(manifest(3)["complete"].as_bool(), Some(true));
    let merged = d.join("merged");
    let given = [&dirs[2], &dirs[0], &dirs[3], &dirs[1]].map(|p| p.as_path());
    let o = merge(&given, &merged);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = |dir: &Path, f: &str| std::fs::read(dir.join(f)).unwrap();
    assert_eq!(bytes(&merged, "sweep.csv"), bytes(&one, "sweep.csv"));
    for f in ["sweep.toml", "base.toml", "sweep.digests"] {
        assert_eq!(bytes(&merged, f), bytes(&one, f), "{f}");
    }
    for f in std::fs::read_dir(one.join("figures")).unwrap() {
        let name = f.unwrap().file_name();
        let name = Path::new("figures").join(name);
        let name = name.to_str().unwrap();
        assert_eq!(bytes(&merged, name), bytes(&one, name), "{name}");
    }
    assert_eq!(summary_of_runs(&merged), summary_of_runs(&one));
    assert_eq!(common::summary(&merged)["shards"], 4);
    assert_eq!(common::summary(&one)["shards"], 1);
    // One shard per sample is the most; one more is refused, naming the flag.
    let o = shard(&spec, &d.join("s7"), "7/7", &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--shard") && err.contains("7 shards of a sweep of 6 samples"),
        "{err}"
    );
    assert!(!d.join("s7").exists());
    let o = shard(&spec, &d.join("s0"), "auto", &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("SLURM_ARRAY_TASK_ID"), "{err}");
}

#[test]
fn a_merge_names_the_missing_repeated_foreign_changed_or_partial_shard() {
    let d = temp_dir("badmerge");
    let spec = spec_in(&d);
    let dirs: Vec<_> = (1..=3).map(|k| d.join(format!("s{k}"))).collect();
    for (k, dir) in dirs.iter().enumerate() {
        shard_ok(&spec, dir, &format!("{}/3", k + 1), &[]);
    }
    let out = d.join("merged");
    let [s1, s2, s3] = [&dirs[0], &dirs[1], &dirs[2]].map(|p| p.as_path());
    merge_refused(
        &[s1, s3],
        &out,
        &["1 of 3 shards missing: 2/3 (samples 2..4)"],
    );
    merge_refused(&[s1, s2, s2, s3], &out, &["shard 2/3 is given twice"]);
    merge_refused(&[s1, &d], &out, &["no shard.toml"]);
    // A shard of another sweep (another seed).
    let other = d.join("other.toml");
    std::fs::write(&other, SPEC.replace("seed = 9", "seed = 10")).unwrap();
    let foreign = d.join("foreign");
    shard_ok(other.to_str().unwrap(), &foreign, "2/3", &[]);
    merge_refused(&[s1, &foreign, s3], &out, &["foreign", "digest", "s1"]);
    // A shard folder whose kept files (and their list) were replaced by another sweep's.
    let keep: Vec<(std::path::PathBuf, Vec<u8>)> = ["sweep.toml", "sweep.digests"]
        .iter()
        .map(|f| (s2.join(f), std::fs::read(s2.join(f)).unwrap()))
        .collect();
    for f in ["sweep.toml", "sweep.digests"] {
        std::fs::copy(foreign.join(f), s2.join(f)).unwrap();
    }
    merge_refused(
        &[s1, s2, s3],
        &out,
        &["s2", "were replaced after the shard ran"],
    );
    for (path, bytes) in keep {
        std::fs::write(path, bytes).unwrap();
    }
    // A file listed among the kept ones that a sweep does not keep (here the one-machine
    // sweep.csv, which the merged folder would then take from the shard): the list and the
    // manifest's digest of it made to agree, as one who means it would.
    let one = d.join("one");
    run_ok(&[
        "sweep",
        "--spec",
        &spec,
        "--no-figures",
        "--out",
        one.to_str().unwrap(),
    ]);
    std::fs::copy(one.join("sweep.csv"), s1.join("sweep.csv")).unwrap();
    let list = s1.join("sweep.digests");
    let good_list = std::fs::read_to_string(&list).unwrap();
    let csv = std::fs::read(s1.join("sweep.csv")).unwrap();
    let planted = format!("{good_list}{:016x} sweep.csv\n", fnv(&csv));
    std::fs::write(&list, &planted).unwrap();
    let manifest1 = s1.join("shard.toml");
    let good_manifest = std::fs::read_to_string(&manifest1).unwrap();
    let digest_line = |t: &str| format!("spec_digest = \"{:016x}\"", fnv(t.as_bytes()));
    let forged = good_manifest
        .lines()
        .map(|l| match l.starts_with("spec_digest") {
            true => digest_line(&planted),
            false => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&manifest1, forged).unwrap();
    merge_refused(
        &[s1, s2, s3],
        &out,
        &["s1", "not the ones a sweep of its sweep.toml keeps"],
    );
    std::fs::write(&list, good_list).unwrap();
    std::fs::write(&manifest1, good_manifest).unwrap();
    std::fs::remove_file(s1.join("sweep.csv")).unwrap();
    // Another cut of the same sweep.
    let half = d.join("half");
    shard_ok(&spec, &half, "2/2", &[]);
    merge_refused(&[s1, &half], &out, &["the number of shards is 2", "3"]);
    // A rows file changed after its shard wrote it.
    let rows = s2.join("shard.rows");
    let good = std::fs::read(&rows).unwrap();
    let mut bad = good.clone();
    let last = bad.len() - 1;
    bad[last] ^= 1;
    std::fs::write(&rows, &bad).unwrap();
    merge_refused(
        &[s1, s2, s3],
        &out,
        &["shard.rows", "changed since its shard wrote it"],
    );
    std::fs::write(&rows, &good).unwrap();
    // A shard run by another build than the merge's.
    let manifest = s3.join("shard.toml");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let other_build = |t: &str| -> String {
        t.lines()
            .map(|l| match l.starts_with("binary_digest") {
                true => "binary_digest = \"0123456789abcdef\"".to_string(),
                false => l.to_string(),
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    std::fs::write(&manifest, other_build(&text)).unwrap();
    merge_refused(
        &[s3, s1, s2],
        &out,
        &[
            "s3",
            "0123456789abcdef",
            "merge with the program that ran the shards",
        ],
    );
    merge_refused(
        &[s1, s2, s3],
        &out,
        &["s3", "the program's digest is 0123456789abcdef"],
    );
    std::fs::write(&manifest, &text).unwrap();
    // A manifest that is not one names its line.
    std::fs::write(&manifest, text.replace("made = ", "made = \"")).unwrap();
    merge_refused(&[s1, s2, s3], &out, &["s3/shard.toml:"]);
    std::fs::write(&manifest, &text).unwrap();
    assert!(merge(&[s1, s2, s3], &out).status.success());
}

/// Shard 1/2 of `spec` into `out` on one thread, half a second into its runs.
fn shard_started(spec: &Path, out: &Path) -> std::process::Child {
    let child = std::process::Command::new(common::exe())
        .args(["sweep", "--spec", spec.to_str().unwrap(), "--no-figures"])
        .args([
            "--jobs",
            "1",
            "--shard",
            "1/2",
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("sim-host runs");
    std::thread::sleep(std::time::Duration::from_millis(500));
    child
}

#[test]
fn an_interrupted_shard_writes_what_it_made_and_the_merge_says_how_far_it_got() {
    let d = temp_dir("partialshard");
    let paper = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper.toml");
    std::fs::copy(paper, d.join("paper.toml")).unwrap();
    // 400 runs of the paper's 20 s on one thread: seconds, where SIGTERM comes after 0.5 s.
    let spec = d.join("long.toml");
    std::fs::write(
        &spec,
        "name = \"long\"\nbase = \"paper.toml\"\nsamples = 400\nseed = 1\n\n[[vary]]\nfield = \"delays.*.phase\"\nuniform = [0.0, 6.283185307179586]\n",
    )
    .unwrap();
    let s1 = d.join("s1");
    let child = shard_started(&spec, &s1);
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("the shard marked partial"), "{err}");
    let m: toml::Table =
        toml::from_str(&std::fs::read_to_string(s1.join("shard.toml")).unwrap()).unwrap();
    let made = m["made"].as_integer().unwrap();
    assert_eq!(m["complete"].as_bool(), Some(false));
    assert!((1..200).contains(&made), "made {made} of 200");
    let s2 = d.join("s2");
    shard_ok(spec.to_str().unwrap(), &s2, "2/2", &[]);
    merge_refused(
        &[&s1, &s2],
        &d.join("merged"),
        &[
            "shard 1/2 is partial",
            &format!("it made {made} of its 200 runs (samples 0..200)"),
            "run it again",
        ],
    );
    // Run again into its folder and killed outright: the last manifest went when the rerun
    // started, so no manifest speaks for rows it did not make.
    let mut rerun = shard_started(&spec, &s1);
    rerun.kill().unwrap();
    rerun.wait().unwrap();
    merge_refused(&[&s1, &s2], &d.join("merged"), &["s1", "no shard.toml"]);
}
