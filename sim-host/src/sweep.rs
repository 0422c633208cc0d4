//! `sim-host sweep`: runs a sweep file's samples in parallel and writes `sweep.csv`,
//! `summary.json`, `report.md`, the figures, and what `run --from-sweep` needs to reproduce any
//! sample alone (`sweep.toml` with its base merged into `base.toml`).

use crate::cli::SweepArgs;
use crate::input::{fail, InputError};
use crate::outputs::{OutputError, Outputs};
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use sweep::folder::{kept_files, BASE_FILE, SPEC_FILE};
use sweep::Sweep;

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
/// outputs could not be written, 2 for bad input.
pub fn main(args: SweepArgs) -> ExitCode {
    let checked = Sweep::load(&args.spec)
        .map_err(InputError::from)
        .and_then(|s| {
            let spec_dir = args.spec.parent().unwrap_or(Path::new(""));
            crate::outputs::not_into(
                &args.out,
                spec_dir,
                format!("holds the sweep file: its {SPEC_FILE} and {BASE_FILE} would be replaced"),
            )?;
            let lock = crate::outputs::lock(&args.out)?;
            crate::outputs::check(&args.out, args.force)?;
            Ok((threads(args.jobs)?, s, lock))
        });
    let (threads, sweep, _lock) = match checked {
        Ok(c) => c,
        Err(e) => return fail(&e, 2),
    };
    match execute(&sweep, threads, &args) {
        Ok(summary) if !summary.complete => {
            report::say!(
                "error: sweep interrupted; the {} runs made are in {} ({} not made, summary marked partial)",
                summary.runs,
                args.out.display(),
                summary.not_run
            );
            ExitCode::FAILURE
        }
        Ok(summary) => {
            let bad: usize = summary
                .groups
                .iter()
                .map(|g| g.diverged + g.invalid + g.failed)
                .sum();
            report::say!(
                "wrote {} ({} runs in {:.1} s on {} threads; {bad} diverged, invalid or failed: see sweep.csv)",
                args.out.display(),
                summary.runs,
                summary.wall_s,
                summary.threads
            );
            ExitCode::SUCCESS
        }
        Err(e) => fail(&e, 1),
    }
}

fn execute(
    sweep: &Sweep,
    threads: usize,
    args: &SweepArgs,
) -> Result<sweep::output::Summary, SweepError> {
    let total = sweep.jobs().len() as u64;
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40}] {pos}/{len} runs, {elapsed} elapsed, {eta} left",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_message(format!("sweep {}", sweep.name));
    let started = std::time::Instant::now();
    // Ctrl-C or SIGTERM: the runs under way finish, the rest are not made, and what was made is
    // written (the summary marked partial).
    let _ = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst));
    let rows = sweep::run_all(sweep, threads, &|| bar.inc(1), &|| {
        !INTERRUPTED.load(Ordering::SeqCst)
    })?;
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    let mut outputs = Outputs::prepare(&args.out)?;
    outputs.write("sweep.csv", sweep::output::csv(sweep, &rows).as_bytes())?;
    let summary = sweep::output::summary(sweep, &rows, threads, wall_s);
    let figures = if args.no_figures {
        Vec::new()
    } else {
        let tmp = outputs.figures_folder()?;
        let files = sweep::output::figures(sweep, &rows, &tmp)?;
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
    for (name, text) in kept_files(sweep) {
        outputs.write(&name, text.as_bytes())?;
    }
    outputs.finish()?;
    Ok(summary)
}
