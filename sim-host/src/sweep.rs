//! `sim-host sweep`: runs a sweep file's samples in parallel and writes `sweep.csv`,
//! `summary.json`, `report.md`, the figures, and what `run --from-sweep` needs to reproduce any
//! sample alone (`sweep.toml` with its base merged into `base.toml`).

use crate::cli::{fail, InputError, SweepArgs};
use crate::outputs::{OutputError, Outputs};
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use sweep::Sweep;

/// The sweep file a sweep's folder keeps (its `base` is the folder's `base.toml`).
pub const SPEC_FILE: &str = "sweep.toml";
/// The base scenario a sweep's folder keeps, merged.
pub const BASE_FILE: &str = "base.toml";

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

/// The digests of the files a sweep's folder keeps, one `DIGEST FILE` line each: a kept file
/// edited since is refused by `run --from-sweep`.
pub const DIGESTS_FILE: &str = "sweep.digests";

/// The files a sweep's folder keeps to be reproduced alone, by name: `sweep.toml` (the sweep
/// file as it was read, its `base` pointing at `base.toml` and its grid's scenarios at
/// `grid/LABEL.toml`), the merged base, each grid scenario merged, and their digests.
fn kept_files(sweep: &Sweep) -> Vec<(String, String)> {
    let mut t: toml::Table = toml::from_str(&sweep.text).expect("the sweep file was parsed before");
    t.insert("base".into(), toml::Value::String(BASE_FILE.into()));
    let mut files = vec![(
        BASE_FILE.to_string(),
        toml::to_string(&sweep.base).expect("a TOML table serializes"),
    )];
    let scenarios: Vec<(String, String)> = sweep
        .grid
        .iter()
        .flat_map(|g| &g.settings)
        .filter_map(|s| match s {
            sweep::spec::Setting::Scenario { name, table } => Some((
                format!("{}/{name}.toml", crate::outputs::GRID),
                toml::to_string(table.as_ref()).expect("a TOML table serializes"),
            )),
            _ => None,
        })
        .collect();
    if let Some(grid) = t.get_mut("grid").and_then(|g| g.as_array_mut()) {
        if let Some(first) = grid.first_mut().and_then(|g| g.as_table_mut()) {
            if first.contains_key("scenarios") {
                let names = scenarios
                    .iter()
                    .map(|(f, _)| toml::Value::String(f.clone()));
                first.insert("scenarios".into(), toml::Value::Array(names.collect()));
            }
        }
    }
    files.push((
        SPEC_FILE.to_string(),
        toml::to_string(&t).expect("a TOML table serializes"),
    ));
    files.extend(scenarios);
    let digests: String = files
        .iter()
        .map(|(name, text)| format!("{:016x} {name}\n", gate::digest(text.as_bytes())))
        .collect();
    files.push((DIGESTS_FILE.to_string(), digests));
    files
}

/// Every file a sweep's folder `dir` keeps is as the sweep wrote it (its digest in
/// [`DIGESTS_FILE`]): `run --from-sweep` refuses an edited one, which would make another run
/// than the sweep's row.
pub fn check_kept(dir: &Path) -> Result<(), InputError> {
    let list = dir.join(DIGESTS_FILE);
    let text = gate::text(&list, gate::MAX_TEXT).map_err(|cause| InputError::Read {
        path: list.clone(),
        cause,
    })?;
    for (n, line) in text.lines().enumerate() {
        let bad = |message: String| InputError::Kept {
            path: list.clone(),
            line: n + 1,
            message,
        };
        let (digest, name) = line
            .split_once(' ')
            .ok_or_else(|| bad("expected `DIGEST FILE`".into()))?;
        let kept = Path::new(name);
        if kept.is_absolute()
            || kept
                .components()
                .any(|c| c == std::path::Component::ParentDir)
        {
            return Err(bad(format!("`{name}` is not a file of the folder")));
        }
        let path = dir.join(kept);
        let bytes = gate::bytes(&path, gate::MAX_TEXT).map_err(|cause| InputError::Read {
            path: path.clone(),
            cause,
        })?;
        if format!("{:016x}", gate::digest(&bytes)) != digest {
            return Err(bad(format!(
                "{} was changed since the sweep wrote it: run the sweep again (or restore the file)",
                path.display()
            )));
        }
    }
    Ok(())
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
