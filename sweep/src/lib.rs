//! Monte Carlo sweeps over scenarios, modelled on Drake's `MonteCarloSimulation`: every sample is
//! a scenario drawn from a sweep file's distributions with its own seed, so it reproduces alone
//! (`sim-host run --from-sweep DIR --sample K`); samples run in parallel (rayon) and are written
//! in sample order, so a sweep's `sweep.csv` is the same on 1 core or 16; a failed or diverged
//! sample is a row that says so, never the end of the sweep.
//!
//! - [`spec`]: the sweep file (base, samples, seed, `[[vary]]`, `[[grid]]`, controllers).
//! - [`paths`]: field paths into a scenario's TOML (`agents.*.theta_k0`).
//! - [`outcome`]: one sample's run and its metrics.
//! - [`stats`]: distributions per group, paired signed-rank comparisons.
//! - [`output`]: `sweep.csv`, `summary.json`, `report.md` and the figures.
//! - [`folder`]: what a sweep's folder keeps to reproduce a sample alone, and its check.
//! - [`shard`]: a sweep cut into shards that run anywhere, and their merge.
#![forbid(unsafe_code)]

pub mod folder;
pub mod outcome;
pub mod output;
pub mod paths;
pub mod shard;
pub mod spec;
pub mod stats;

pub use outcome::{Row, Status};
pub use scenario::rng;
pub use spec::{Job, SpecError, Sweep};

/// Runs `jobs` of `sweep` (all of them, [`Sweep::jobs`], or a shard's) on `threads` threads (0: one per CPU); `done` is called after each
/// run (from any thread). A job that starts once `go_on` says no is not run ([`Status::NotRun`]):
/// an interrupted sweep keeps every run it finished. The rows come back in job order, whatever
/// order they ran in.
pub fn run_all(
    sweep: &Sweep,
    jobs: Vec<Job>,
    threads: usize,
    done: &(dyn Fn() + Sync),
    go_on: &(dyn Fn() -> bool + Sync),
) -> Result<Vec<Row>, rayon::ThreadPoolBuildError> {
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    Ok(pool.install(|| {
        jobs.into_par_iter()
            .map(|job| {
                if !go_on() {
                    return outcome::not_run(sweep, job);
                }
                let row = outcome::run(sweep, job);
                done();
                row
            })
            .collect()
    }))
}

#[cfg(test)]
mod tests;
