//! `sim-host sweep`: runs a sweep file's samples in parallel and writes `sweep.csv`,
//! `summary.json`, `report.md`, the figures, and what `run --from-sweep` needs to reproduce any
//! sample alone (`sweep.toml` with its base merged into `base.toml`).

use crate::cli::{fail, InputError, SweepArgs};
use crate::outputs::{OutputError, Outputs};
use std::path::Path;
use std::process::ExitCode;
use sweep::Sweep;

/// The sweep file a sweep's folder keeps (its `base` is the folder's `base.toml`).
pub const SPEC_FILE: &str = "sweep.toml";
/// The base scenario a sweep's folder keeps, merged.
pub const BASE_FILE: &str = "base.toml";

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

/// The sweep file `spec` as its folder keeps it: `base` pointing at the folder's `base.toml`.
fn kept_spec(spec: &Path) -> Result<String, InputError> {
    let text = std::fs::read_to_string(spec).map_err(|cause| InputError::File {
        path: spec.to_path_buf(),
        cause,
    })?;
    let mut t: toml::Table = toml::from_str(&text).expect("the sweep file was parsed before");
    t.insert("base".into(), toml::Value::String(BASE_FILE.into()));
    Ok(toml::to_string(&t).expect("a TOML table serializes"))
}

/// `sim-host sweep`: exit 0 when every run was made (whatever their outcomes), 1 when the
/// outputs could not be written, 2 for bad input.
pub fn main(args: SweepArgs) -> ExitCode {
    let checked = Sweep::load(&args.spec)
        .map_err(InputError::from)
        .and_then(|s| {
            crate::outputs::check(&args.out, args.force)?;
            Ok((kept_spec(&args.spec)?, s))
        });
    let (kept, sweep) = match checked {
        Ok(c) => c,
        Err(e) => return fail(&e, 2),
    };
    match execute(&sweep, &kept, &args) {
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
    kept: &str,
    args: &SweepArgs,
) -> Result<sweep::output::Summary, SweepError> {
    let threads = if args.jobs == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        args.jobs
    };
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
    let rows = sweep::run_all(sweep, threads, &|| bar.inc(1))?;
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
    outputs.write(SPEC_FILE, kept.as_bytes())?;
    let base = toml::to_string(&sweep.base).expect("a TOML table serializes");
    outputs.write(BASE_FILE, base.as_bytes())?;
    outputs.finish()?;
    Ok(summary)
}
