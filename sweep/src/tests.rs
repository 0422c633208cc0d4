//! The sweep's own tests: what a sweep file may say, and that samples reproduce.

use crate::spec::{Setting, Sweep};
use crate::{run_all, Status};

const SMALL: &str = r#"
name = "small"
samples = 3
seed = 42
duration = 0.2
controllers = ["paper", "baseline"]

[[vary]]
field = "agents.*.theta_k0"
uniform = [1.0, 3.0]

[[grid]]
field = "gains.k3"
factors = [1.0, 2.0]
"#;

fn small() -> Sweep {
    Sweep::parse(SMALL, "small.toml", None).unwrap()
}

fn refused(text: &str) -> crate::SpecError {
    Sweep::parse(text, "bad.toml", None).expect_err("refused")
}

#[test]
fn jobs_cover_grid_draws_and_controllers_in_order() {
    let s = small();
    assert_eq!(s.points(), 2);
    let jobs = s.jobs();
    assert_eq!(jobs.len(), 2 * 3 * 2);
    assert_eq!((jobs[0].sample, jobs[0].point, jobs[0].draw), (0, 0, 0));
    assert_eq!((jobs[7].sample, jobs[7].point, jobs[7].draw), (3, 1, 0));
    assert_eq!(s.settings(1), [&Setting::Factor(2.0)]);
    assert_eq!(s.point_label(1), "gains.k3 ×2");
}

#[test]
fn a_sample_draws_the_same_values_every_time_and_the_same_at_every_grid_point() {
    let s = small();
    let (t1, d1) = s.sample_table(1);
    let (t2, d2) = s.sample_table(1);
    assert_eq!((t1, d1.clone()), (t2, d2));
    assert_eq!(d1.len(), 12, "six agents, two components each");
    assert_eq!(d1[0].0, "agents.1.theta_k0.1");
    // Draw 1 at grid point 1 is sample 4: the same estimates, k3 doubled.
    let (t4, d4) = s.sample_table(4);
    assert_eq!(d4, d1, "common random numbers across the grid");
    assert_eq!(t4["gains"]["k3"].as_float(), Some(110.0));
    assert_ne!(s.sample_table(2).1, d1, "another draw, other values");
    for (_, v) in &d1 {
        let x = v.as_float().unwrap();
        assert!((1.0..=3.0).contains(&x), "{x}");
    }
}

#[test]
fn rows_do_not_depend_on_the_number_of_threads() {
    let s = small();
    let one = run_all(&s, s.jobs(), 1, &|| {}, &|| true).unwrap();
    let two = run_all(&s, s.jobs(), 2, &|| {}, &|| true).unwrap();
    assert_eq!(one, two);
    assert!(
        one.iter().all(|r| r.status == Status::Ok),
        "{:?}",
        one.iter().map(|r| (&r.status, &r.note)).collect::<Vec<_>>()
    );
    assert_eq!(crate::output::csv(&s, &one), crate::output::csv(&s, &two));
}

#[test]
fn a_draw_that_makes_an_invalid_scenario_is_a_row_not_an_abort() {
    // θ̂k = 0 makes Ĵ singular at the start: refused as a scenario, recorded as invalid.
    let text = SMALL.replace("uniform = [1.0, 3.0]", "uniform = [0.0, 0.0]");
    let s = Sweep::parse(&text, "singular.toml", None).unwrap();
    let rows = run_all(&s, s.jobs(), 2, &|| {}, &|| true).unwrap();
    assert_eq!(rows.len(), 12);
    assert!(rows
        .iter()
        .all(|r| r.status == Status::Invalid && r.metrics.is_none()));
    assert!(rows[0].note.contains("theta_k0"), "{}", rows[0].note);
}

#[test]
fn bad_sweep_files_are_refused_at_their_field_and_line() {
    let e = refused(&SMALL.replace(
        "uniform = [1.0, 3.0]",
        "uniform = [1.0, 3.0]\nnormal = [0.0, 1.0]",
    ));
    assert_eq!(
        (e.field.as_str(), e.line),
        ("vary[0].field", Some(9)),
        "{e}"
    );
    assert!(e.message.contains("exactly one"), "{e}");
    let e = refused(&SMALL.replace("agents.*.theta_k0", "agents.*.theta_q0"));
    assert!(e.message.contains("names nothing"), "{e}");
    let e = refused(&SMALL.replace("samples = 3", "samples = 0"));
    assert_eq!((e.field.as_str(), e.line), ("samples", Some(3)), "{e}");
    let e = refused(&SMALL.replace("seed = 42", "seed = 42\nsede = 1"));
    assert_eq!((e.field.as_str(), e.line), ("(toml)", Some(5)), "{e}");
    assert!(e.message.contains("sede"), "{e}");
    let e = refused(&SMALL.replace("[\"paper\", \"baseline\"]", "[\"paper\", \"paper\"]"));
    assert_eq!(e.field, "controllers");
    let e = refused(&SMALL.replace("factors = [1.0, 2.0]", "factors = []"));
    assert_eq!(
        (e.field.as_str(), e.line),
        ("grid[0].factors", Some(14)),
        "{e}"
    );
    let e = refused(&SMALL.replace("uniform = [1.0, 3.0]", "uniform = [3.0, 1.0]"));
    assert_eq!(
        (e.field.as_str(), e.line),
        ("vary[0].uniform", Some(10)),
        "{e}"
    );
    let e = refused(&SMALL.replace("field = \"gains.k3\"", "field = \"gains\""));
    assert!(e.message.contains("not a number"), "{e}");
    // 64 grid entries of two settings: 2^64 points, refused instead of overflowing.
    let long = "\n[[grid]]\nfield = \"gains.k1\"\nfactors = [1.0, 2.0]\n".repeat(64);
    let e = refused(&format!("{SMALL}{long}"));
    assert!(e.message.contains("runs"), "{e}");
}

#[test]
fn a_grid_of_whole_scenarios_swaps_the_scenario_under_the_same_draws() {
    let dir = std::env::temp_dir().join(format!("sweep-variants-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let paper = scenario::PAPER_TOML;
    std::fs::write(dir.join("a.toml"), paper).unwrap();
    std::fs::write(
        dir.join("b.toml"),
        paper.replacen("k3 = 55.0", "k3 = 20.0", 1),
    )
    .unwrap();
    let text = r#"
name = "variants"
samples = 2
seed = 1
duration = 0.1

[[grid]]
scenarios = ["a.toml", "b.toml"]

[[grid]]
field = "gains.k1"
factors = [1.0, 2.0]

[[vary]]
field = "agents.*.theta_k0"
uniform = [1.0, 3.0]
"#;
    let s = Sweep::parse(text, "variants.toml", Some(&dir)).unwrap();
    assert_eq!(s.points(), 4);
    assert_eq!(s.point_label(1), "b, gains.k1 ×1");
    assert_eq!(s.point_label(2), "a, gains.k1 ×2");
    let (ta, da) = s.sample_table(0);
    let (tb, db) = s.sample_table(2);
    assert_eq!(ta["gains"]["k3"].as_float(), Some(55.0));
    assert_eq!(tb["gains"]["k3"].as_float(), Some(20.0), "point 1 is b");
    assert_eq!(da, db, "the same draws on every scenario");
    // A scenarios entry that is not the first, or that names a missing file, is refused.
    let moved = text.replace(
        "[[grid]]\nscenarios = [\"a.toml\", \"b.toml\"]\n\n[[grid]]\nfield = \"gains.k1\"\nfactors = [1.0, 2.0]",
        "[[grid]]\nfield = \"gains.k1\"\nfactors = [1.0, 2.0]\n\n[[grid]]\nscenarios = [\"a.toml\", \"b.toml\"]",
    );
    let e = Sweep::parse(&moved, "moved.toml", Some(&dir)).unwrap_err();
    assert_eq!(e.field, "grid[1].scenarios", "{e}");
    let missing = text.replace("b.toml", "c.toml");
    let e = Sweep::parse(&missing, "missing.toml", Some(&dir)).unwrap_err();
    assert_eq!(e.field, "grid[0].scenarios[1]", "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_interrupted_sweep_keeps_the_runs_it_made_and_says_it_is_partial() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let s = small();
    let asked = AtomicUsize::new(0);
    let rows = run_all(&s, s.jobs(), 1, &|| {}, &|| {
        asked.fetch_add(1, Ordering::Relaxed) < 5
    })
    .unwrap();
    assert_eq!(rows.len(), 12, "a row for every job");
    let made = rows.iter().filter(|r| r.status == Status::Ok).count();
    assert_eq!(made, 5);
    assert!(rows
        .iter()
        .filter(|r| r.status == Status::NotRun)
        .all(|r| r.metrics.is_none()));
    let sum = crate::output::summary(&s, &rows, 1, 0.0, 1);
    assert!(!sum.complete);
    assert_eq!((sum.runs, sum.not_run), (5, 7));
    assert_eq!(sum.groups.iter().map(|g| g.runs).sum::<usize>(), 5);
    assert!(crate::output::markdown(&sum, &[]).contains("**PARTIAL**"));
    assert_eq!(
        crate::output::csv(&s, &rows).matches(",not-run,").count(),
        7
    );
    let all = run_all(&s, s.jobs(), 1, &|| {}, &|| true).unwrap();
    assert!(crate::output::summary(&s, &all, 1, 0.0, 1).complete);
}

#[test]
fn parse_with_reads_every_file_through_its_reader() {
    let files = |p: &std::path::Path| match p.to_str() {
        Some("s/paper.toml") => Ok(scenario::PAPER_TOML.to_string()),
        Some("s/chain.toml") => Ok("base = \"paper.toml\"\nform = \"chain-rule\"\n".into()),
        _ => Err(gate::ReadError::Io(std::io::ErrorKind::NotFound.into())),
    };
    let text = "name = \"t\"\nsamples = 1\nseed = 1\nbase = \"chain.toml\"\n\n[[grid]]\nscenarios = [\"paper.toml\", \"chain.toml\"]\n";
    let dir = std::path::Path::new("s");
    let s = Sweep::parse_with(text, "t.toml", Some(dir), &files).unwrap();
    assert_eq!(
        s.base["form"].as_str(),
        Some("chain-rule"),
        "the base's own base merged"
    );
    assert_eq!(s.points(), 2);
    let e = Sweep::parse_with(
        &text.replace("chain.toml\"\n\n", "none.toml\"\n\n"),
        "t.toml",
        Some(dir),
        &files,
    )
    .unwrap_err();
    assert_eq!(e.field, "base", "{e}");
}

mod shards {
    use super::small;
    use crate::outcome::{AtCheckpoint, Metrics};
    use crate::shard::{
        decode_rows, encode_rows, EnvError, RowsError, Shard, ShardArg, ShardError,
    };
    use crate::{run_all, Status};
    use std::collections::HashMap;
    use std::ffi::OsString;

    /// Every sample in exactly one shard, shards in order and contiguous, sizes within one of
    /// each other, none empty: for every N up to the samples, and at the largest sweeps.
    #[test]
    fn every_sample_is_in_exactly_one_shard_for_any_count() {
        let mut cases: Vec<(u64, u64)> = (1..=64)
            .flat_map(|total| (1..=total).map(move |n| (total, n)))
            .collect();
        let big = crate::spec::MAX_RUNS;
        cases.extend([(big, 1), (big, 7), (big, 4096), (big, big - 1), (big, big)]);
        for (total, n) in cases {
            let mut next = 0;
            let (mut smallest, mut largest) = (u64::MAX, 0);
            for k in 1..=n {
                let r = Shard::new(k, n, total).unwrap().samples();
                assert_eq!(
                    r.start,
                    next,
                    "{k}/{n} of {total} starts where {} ended",
                    k - 1
                );
                assert!(r.end > r.start, "{k}/{n} of {total} is empty");
                smallest = smallest.min(r.end - r.start);
                largest = largest.max(r.end - r.start);
                next = r.end;
            }
            assert_eq!(next, total, "{n} shards of {total} end at the last sample");
            assert!(
                largest - smallest <= 1,
                "{n} of {total}: {smallest}..{largest}"
            );
        }
    }

    #[test]
    fn shards_outside_one_to_n_or_more_than_the_samples_are_refused() {
        assert_eq!(
            Shard::new(7, 6, 6),
            Err(ShardError::OutOfRange { index: 7, count: 6 })
        );
        assert_eq!(
            Shard::new(0, 6, 6),
            Err(ShardError::OutOfRange { index: 0, count: 6 })
        );
        assert_eq!(
            Shard::new(1, 0, 6),
            Err(ShardError::OutOfRange { index: 1, count: 0 })
        );
        assert_eq!(
            Shard::new(1, 7, 6),
            Err(ShardError::TooMany { count: 7, total: 6 })
        );
    }

    #[test]
    fn a_shard_runs_every_controller_of_its_samples() {
        let s = small();
        let jobs = Shard::new(2, 4, s.total_samples()).unwrap().jobs(&s);
        // 6 samples in 4 shards: 0..1, 1..3, 3..4, 4..6; two controllers each.
        let got: Vec<(u64, sim::ControllerKind)> =
            jobs.iter().map(|j| (j.sample, j.controller)).collect();
        use sim::ControllerKind::{Baseline, Paper};
        assert_eq!(got, [(1, Paper), (1, Baseline), (2, Paper), (2, Baseline)]);
        assert_eq!(jobs, s.jobs()[2..6]);
    }

    #[test]
    fn the_shard_flag_reads_k_of_n_auto_and_auto_of_n() {
        let parse = |t: &str| t.parse::<ShardArg>();
        assert_eq!(parse("3/4"), Ok(ShardArg::Fixed(3, 4)));
        assert_eq!(parse("auto"), Ok(ShardArg::Auto(None)));
        assert_eq!(parse("auto/8"), Ok(ShardArg::Auto(Some(8))));
        for bad in [
            "3", "a/4", "3/", "/4", "auto/", "auto/x", "3/4/5", "-1/4", "",
        ] {
            let e = parse(bad).expect_err(bad);
            assert!(!e.to_string().is_empty(), "{bad}");
        }
    }

    /// `--shard auto` against the environment `vars`.
    fn auto(n: Option<u64>, vars: &[(&str, &str)]) -> Result<(u64, u64), EnvError> {
        let env: HashMap<String, OsString> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), OsString::from(v)))
            .collect();
        ShardArg::Auto(n).resolve(&|name| env.get(name).cloned())
    }

    #[test]
    fn auto_takes_the_shard_from_slurm_or_kubernetes_and_refuses_what_they_cannot_say() {
        let slurm =
            |id: &'static str, min: &'static str, max: &'static str, count: &'static str| {
                vec![
                    ("SLURM_ARRAY_TASK_ID", id),
                    ("SLURM_ARRAY_TASK_MIN", min),
                    ("SLURM_ARRAY_TASK_MAX", max),
                    ("SLURM_ARRAY_TASK_COUNT", count),
                ]
            };
        assert_eq!(auto(None, &slurm("3", "1", "4", "4")), Ok((3, 4)));
        // --array=0-3: ids from 0.
        assert_eq!(auto(None, &slurm("0", "0", "3", "4")), Ok((1, 4)));
        assert_eq!(auto(Some(4), &slurm("4", "1", "4", "4")), Ok((4, 4)));
        // Task 3 submitted again alone (--array=3) with N given: still shard 3 of 4.
        assert_eq!(auto(Some(4), &slurm("3", "3", "3", "1")), Ok((3, 4)));
        assert_eq!(auto(None, &slurm("3", "3", "3", "1")), Ok((1, 1)));
        // A span that overflows is no array.
        assert_eq!(
            auto(None, &slurm("0", "0", "18446744073709551615", "0")),
            Err(EnvError::NotContiguous {
                min: 0,
                max: u64::MAX,
                count: 0
            })
        );
        // --array=1-7:2 has four tasks 1, 3, 5, 7: not shards 1..4.
        assert_eq!(
            auto(None, &slurm("3", "1", "7", "4")),
            Err(EnvError::NotContiguous {
                min: 1,
                max: 7,
                count: 4
            })
        );
        assert_eq!(
            auto(None, &slurm("x", "1", "4", "4")),
            Err(EnvError::Bad {
                name: "SLURM_ARRAY_TASK_ID",
                value: "x".into()
            })
        );
        assert_eq!(
            auto(None, &[("SLURM_ARRAY_TASK_ID", "1")]),
            Err(EnvError::Missing("SLURM_ARRAY_TASK_COUNT"))
        );
        let k8s = [("JOB_COMPLETION_INDEX", "0")];
        assert_eq!(auto(Some(3), &k8s), Ok((1, 3)));
        assert_eq!(auto(None, &k8s), Err(EnvError::NoCount));
        let mut both = slurm("1", "1", "4", "4");
        both.push(("JOB_COMPLETION_INDEX", "0"));
        assert_eq!(auto(None, &both), Err(EnvError::Both));
        assert_eq!(auto(None, &[]), Err(EnvError::Unset));
        assert_eq!(
            ShardArg::Fixed(2, 5).resolve(&|_| panic!("K/N reads no variable")),
            Ok((2, 5))
        );
    }

    /// The rows of shards, each run alone and decoded back, are the one-machine sweep's rows.
    #[test]
    fn rows_of_every_shard_decoded_are_the_sweeps_rows() {
        let s = small();
        let all = run_all(&s, s.jobs(), 2, &|| {}, &|| true).unwrap();
        let mut merged = Vec::new();
        for k in 1..=4 {
            let shard = Shard::new(k, 4, s.total_samples()).unwrap();
            let rows = run_all(&s, shard.jobs(&s), 1, &|| {}, &|| true).unwrap();
            merged.extend(decode_rows(&encode_rows(&rows), &s, &shard).unwrap());
        }
        assert_eq!(merged, all);
        assert_eq!(
            crate::output::csv(&s, &merged),
            crate::output::csv(&s, &all)
        );
    }

    #[test]
    fn rows_keep_every_float_bit_for_bit() {
        let s = small();
        let shard = Shard::new(1, 6, s.total_samples()).unwrap();
        let mut rows = run_all(&s, shard.jobs(&s), 1, &|| {}, &|| true).unwrap();
        let odd = [
            f64::NAN,
            f64::INFINITY,
            -0.0,
            f64::MIN_POSITIVE / 2.0,
            -f64::MAX,
        ];
        let m = rows[0].metrics.as_mut().unwrap();
        m.envelope = odd.to_vec();
        m.checkpoints.push(AtCheckpoint {
            t: 1.0,
            tracking: f64::NAN,
            synchronization: f64::NEG_INFINITY,
            observer: -0.0,
        });
        rows[0].status = Status::Diverged;
        let back = decode_rows(&encode_rows(&rows), &s, &shard).unwrap();
        let bits = |m: &Metrics| -> Vec<u64> {
            let at = m
                .checkpoints
                .iter()
                .flat_map(|c| [c.t, c.tracking, c.synchronization, c.observer]);
            m.envelope
                .iter()
                .copied()
                .chain(at)
                .map(f64::to_bits)
                .collect()
        };
        let (a, b) = (
            rows[0].metrics.as_ref().unwrap(),
            back[0].metrics.as_ref().unwrap(),
        );
        assert_eq!(bits(a), bits(b));
        assert_eq!(back[0].status, Status::Diverged);
    }

    #[test]
    fn rows_of_another_shard_or_cut_short_or_inconsistent_are_refused() {
        let s = small();
        let total = s.total_samples();
        let (one, two) = (
            Shard::new(1, 3, total).unwrap(),
            Shard::new(2, 3, total).unwrap(),
        );
        let rows = run_all(&s, one.jobs(&s), 1, &|| {}, &|| true).unwrap();
        let bytes = encode_rows(&rows);
        assert!(matches!(
            decode_rows(&bytes, &s, &two),
            Err(RowsError::Misplaced {
                at: 0,
                sample: 0,
                expected: 2,
                ..
            })
        ));
        assert!(matches!(
            decode_rows(&bytes[..bytes.len() - 3], &s, &one),
            Err(RowsError::Decode(_))
        ));
        let mut longer = bytes.clone();
        longer.extend([0, 0]);
        assert!(matches!(
            decode_rows(&longer, &s, &one),
            Err(RowsError::Trailing(2))
        ));
        assert!(matches!(
            decode_rows(&encode_rows(&rows[..3]), &s, &one),
            Err(RowsError::Count {
                found: 3,
                expected: 4
            })
        ));
        let mut invalid = rows.clone();
        invalid[1].status = Status::Invalid;
        assert!(matches!(
            decode_rows(&encode_rows(&invalid), &s, &one),
            Err(RowsError::Inconsistent {
                at: 1,
                status: Status::Invalid,
                has_metrics: true,
                ..
            })
        ));
    }
}
