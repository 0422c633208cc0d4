//! `sim-host sweep`: runs a sweep file's samples in parallel and writes `sweep.csv`,
//! `summary.json`, `report.md`, the figures, and what `run --from-sweep` needs to reproduce any
//! sample alone (`sweep.toml` with its base merged into `base.toml`). With `--shard K/N` it runs
//! one shard into a shard folder (its rows and manifest, [`sweep::shard`]); `sim-host
//! sweep-merge` makes the sweep's folder of all of them.

use crate::cli::{SweepArgs, SweepMergeArgs};
use crate::input::{fail, InputError};
use crate::outputs::{OutputError, Outputs};
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use sweep::folder::{kept_files, BASE_FILE, DIGESTS_FILE, SPEC_FILE};
use sweep::shard::{hex, Manifest, Shard, MANIFEST_FILE, ROWS_FILE};
use sweep::{Row, Sweep};

/// Set by Ctrl-C (SIGINT) or SIGTERM: no further run of the sweep starts.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// A sweep that started and then could not write its outputs (exit code 1).
#[derive(Debug, thiserror::Error)]
enum SweepError {
    #[error(transparent)]
    Outputs(#[from] OutputError),
    #[error(transparent)]
    Figures(#[from] report::figures::FigureError),
    #[error("starting the worker threads")]
    Threads(#[from] rayon::ThreadPoolBuildError),
    /// The program's own file, whose digest a shard's manifest records and a merge compares.
    #[error("reading this program's file to digest it")]
    Program(#[source] std::io::Error),
}

/// The threads `--jobs` asks for: 0 for one per CPU, else at most [`MAX_JOBS`].
fn threads(jobs: usize) -> Result<usize, InputError> {
    match jobs {
        0 => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
        1..=MAX_JOBS => Ok(jobs),
        _ => Err(InputError::flag(
            "--jobs",
            format!("{jobs}: at most {MAX_JOBS} threads (0: one per CPU)"),
        )),
    }
}

/// Most threads a sweep runs on.
pub const MAX_JOBS: usize = 256;

/// `sim-host sweep`: exit 0 when every run was made (whatever their outcomes), 1 when the
/// outputs could not be written or the sweep was interrupted, 2 for bad input.
pub fn main(args: SweepArgs) -> ExitCode {
    let checked = Sweep::load(&args.spec)
        .map_err(InputError::from)
        .and_then(|s| {
            let spec_dir = args.spec.parent().unwrap_or(Path::new(""));
            crate::outputs::not_into(
                &args.output.out,
                spec_dir,
                format!("holds the sweep file: its {SPEC_FILE} and {BASE_FILE} would be replaced"),
            )?;
            let shard = shard(args.shard, &s)?;
            let lock = crate::outputs::lock(&args.output.out)?;
            crate::outputs::check(&args.output.out, args.output.force)?;
            Ok((threads(args.jobs)?, s, shard, lock))
        });
    let (threads, sweep, shard, _lock) = match checked {
        Ok(c) => c,
        Err(e) => return fail(&e, 2),
    };
    // A shard's program is digested, and its folder cleared of a previous manifest, before it
    // runs: a binary replaced meanwhile, or a manifest a killed rerun left, is never taken for
    // the one that made its rows.
    let folder = shard.map(|s| {
        let program = program()?;
        let outputs = Outputs::prepare(&args.output.out)?;
        Ok::<_, SweepError>(ShardFolder {
            shard: s,
            program,
            outputs,
        })
    });
    let folder = match folder.transpose() {
        Ok(f) => f,
        Err(e) => return fail(&e, 1),
    };
    let jobs = shard.map_or_else(|| sweep.jobs(), |s| s.jobs(&sweep));
    let ran = match run(&sweep, jobs, threads) {
        Ok(r) => r,
        Err(e) => return fail(&e, 1),
    };
    let not_run = ran
        .rows
        .iter()
        .filter(|r| r.status == sweep::Status::NotRun);
    let (made, not_made) = (ran.rows.len() - not_run.clone().count(), not_run.count());
    let out = args.output.out.display();
    // What the run wrote, said once it is written (unless it was interrupted).
    let written = match folder {
        Some(f) => {
            let (s, r) = (f.shard, f.shard.samples());
            write_shard(&sweep, f, &ran).map(|()| {
                format!(
                    "wrote shard {}/{} (samples {}..{}, {made} runs in {:.1} s on {threads} threads) to {out}",
                    s.index(),
                    s.count(),
                    r.start,
                    r.end,
                    ran.wall_s
                )
            })
        }
        None => {
            let kept = kept_files(&sweep)
                .into_iter()
                .map(|(n, t)| (n, t.into_bytes()));
            let totals = Totals {
                threads: ran.threads,
                wall_s: ran.wall_s,
                shards: 1,
            };
            let no_figures = args.output.no_figures;
            write(&sweep, &ran.rows, totals, &args.output.out, no_figures, kept).map(|summary| {
                let bad: usize = summary
                    .groups
                    .iter()
                    .map(|g| g.diverged + g.invalid + g.failed)
                    .sum();
                format!(
                    "wrote {out} ({made} runs in {:.1} s on {threads} threads; {bad} diverged, invalid or failed: see sweep.csv)",
                    ran.wall_s
                )
            })
        }
    };
    let done = match written {
        Ok(d) => d,
        Err(e) => return fail(&e, 1),
    };
    if not_made > 0 {
        report::say!(
            "error: sweep interrupted; the {made} runs made are in {out} ({not_made} not made, {})",
            if shard.is_some() {
                "the shard marked partial"
            } else {
                "summary marked partial"
            }
        );
        return ExitCode::FAILURE;
    }
    report::say!("{done}");
    ExitCode::SUCCESS
}

/// The shard `--shard` names, as given or from the scheduler's environment, checked against
/// the sweep's samples.
fn shard(arg: Option<sweep::shard::ShardArg>, sweep: &Sweep) -> Result<Option<Shard>, InputError> {
    let Some(arg) = arg else { return Ok(None) };
    let (k, n) = arg
        .resolve(&|name| std::env::var_os(name))
        .map_err(InputError::ShardEnv)?;
    Shard::new(k, n, sweep.total_samples())
        .map(Some)
        .map_err(InputError::Shard)
}

/// The runs a sweep (or a shard of it) made, and what they took.
struct Ran {
    rows: Vec<Row>,
    threads: usize,
    wall_s: f64,
}

/// Runs `jobs` of `sweep` on `threads` threads, with a progress bar; Ctrl-C or SIGTERM (a
/// scheduler's time limit) lets the runs under way finish and makes no more.
fn run(sweep: &Sweep, jobs: Vec<sweep::Job>, threads: usize) -> Result<Ran, SweepError> {
    let bar = indicatif::ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40}] {pos}/{len} runs, {elapsed} elapsed, {eta} left",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_message(format!("sweep {}", sweep.name));
    let started = std::time::Instant::now();
    let _ = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst));
    let rows = sweep::run_all(sweep, jobs, threads, &|| bar.inc(1), &|| {
        !INTERRUPTED.load(Ordering::SeqCst)
    })?;
    bar.finish_and_clear();
    Ok(Ran {
        rows,
        threads,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// What the summary says the runs took: threads and wall time (a merge's: the shards' sums).
struct Totals {
    threads: usize,
    wall_s: f64,
    shards: u64,
}

/// Writes the sweep's folder: `sweep.csv`, the figures, `summary.json`, `report.md`, and the
/// files that reproduce a sample alone (`kept`).
fn write(
    sweep: &Sweep,
    rows: &[Row],
    totals: Totals,
    out: &Path,
    no_figures: bool,
    kept: impl IntoIterator<Item = (String, Vec<u8>)>,
) -> Result<sweep::output::Summary, SweepError> {
    let mut outputs = Outputs::prepare(out)?;
    outputs.write("sweep.csv", sweep::output::csv(sweep, rows).as_bytes())?;
    let summary = sweep::output::summary(sweep, rows, totals.threads, totals.wall_s, totals.shards);
    let figures = if no_figures {
        Vec::new()
    } else {
        let tmp = outputs.figures_folder()?;
        let files = sweep::output::figures(sweep, rows, &tmp)?;
        outputs.commit_figures(&tmp, &files)?;
        files
            .iter()
            .filter_map(|p| p.file_name().map(|f| f.to_string_lossy().into_owned()))
            .collect()
    };
    let json = serde_json::to_string_pretty(&summary).expect("the summary serializes");
    outputs.write("summary.json", json.as_bytes())?;
    outputs.write(
        "report.md",
        sweep::output::markdown(&summary, &figures).as_bytes(),
    )?;
    for (name, bytes) in kept {
        outputs.write(&name, &bytes)?;
    }
    outputs.finish()?;
    Ok(summary)
}

/// A shard's folder, prepared before its runs: which shard, the program that runs it (name and
/// digest), the folder.
struct ShardFolder {
    shard: Shard,
    program: (String, String),
    outputs: Outputs,
}

/// Writes a shard's folder: the sweep's kept files, its rows, and last its manifest (a folder
/// without one is a shard that never finished).
fn write_shard(sweep: &Sweep, folder: ShardFolder, ran: &Ran) -> Result<(), SweepError> {
    let ShardFolder {
        shard,
        program: (binary, binary_digest),
        mut outputs,
    } = folder;
    let kept = kept_files(sweep);
    let (_, list) = kept.last().expect("the list of digests comes last");
    debug_assert_eq!(kept.last().map(|(n, _)| n.as_str()), Some(DIGESTS_FILE));
    let spec_digest = hex(gate::digest(list.as_bytes()));
    for (name, text) in &kept {
        outputs.write(name, text.as_bytes())?;
    }
    let rows = sweep::shard::encode_rows(&ran.rows);
    outputs.write(ROWS_FILE, &rows)?;
    let made = ran
        .rows
        .iter()
        .filter(|r| r.status != sweep::Status::NotRun)
        .count() as u64;
    let samples = shard.samples();
    let manifest = Manifest {
        format: sweep::shard::FORMAT,
        sweep: sweep.name.clone(),
        spec_digest,
        base: sweep.base_name.clone(),
        shard: shard.index(),
        shards: shard.count(),
        samples: [samples.start, samples.end],
        runs: ran.rows.len() as u64,
        made,
        complete: made == ran.rows.len() as u64,
        binary,
        binary_digest,
        rows_digest: hex(gate::digest(&rows)),
        threads: ran.threads as u64,
        wall_s: ran.wall_s,
        host: nix::unistd::gethostname()
            .map_or_else(|_| "(unknown)".into(), |h| h.to_string_lossy().into_owned()),
    };
    let text = toml::to_string(&manifest).expect("the manifest serializes");
    outputs.write(MANIFEST_FILE, text.as_bytes())?;
    outputs.finish()?;
    Ok(())
}

/// This program's name and version, and the digest of its file: what a shard's manifest
/// records, and what a merge compares with its own.
fn program() -> Result<(String, String), SweepError> {
    use std::io::Read;
    // The running program's own file, even if its path was replaced or removed since it
    // started.
    let mut file = std::fs::File::open("/proc/self/exe").map_err(SweepError::Program)?;
    let mut digest = gate::Digest::default();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        match file.read(&mut buf).map_err(SweepError::Program)? {
            0 => break,
            n => digest.update(&buf[..n]),
        }
    }
    Ok((
        concat!("sim-host ", env!("CARGO_PKG_VERSION")).to_string(),
        hex(digest.0),
    ))
}

/// `sim-host sweep-merge`: exit 0 when the shards made the sweep's folder, 1 when it could not
/// be written, 2 when the shards are not every shard of one sweep, complete, once each.
pub fn merge(args: SweepMergeArgs) -> ExitCode {
    let checked = (|| {
        for dir in &args.shards {
            crate::outputs::not_into(
                &args.output.out,
                dir,
                format!("is a shard folder: its {MANIFEST_FILE} and {SPEC_FILE} would be replaced"),
            )?;
        }
        let lock = crate::outputs::lock(&args.output.out)?;
        crate::outputs::check(&args.output.out, args.output.force)?;
        Ok::<_, InputError>(lock)
    })();
    let _lock = match checked {
        Ok(l) => l,
        Err(e) => return fail(&e, 2),
    };
    let digest = match program() {
        Ok((_, d)) => d,
        Err(e) => return fail(&e, 1),
    };
    let merged = match sweep::shard::read(&args.shards, &digest) {
        Ok(m) => m,
        Err(e) => return fail(&InputError::from(e), 2),
    };
    let totals = Totals {
        threads: merged.threads as usize,
        wall_s: merged.wall_s,
        shards: merged.shards,
    };
    let rows = &merged.rows;
    match write(
        &merged.sweep,
        rows,
        totals,
        &args.output.out,
        args.output.no_figures,
        merged.kept,
    ) {
        Ok(summary) => {
            report::say!(
                "wrote {} ({} runs from {} shards)",
                args.output.out.display(),
                summary.runs,
                merged.shards
            );
            ExitCode::SUCCESS
        }
        Err(e) => fail(&e, 1),
    }
}
