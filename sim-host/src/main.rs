//! `sim-host`: see `sim-host --help`. The binary only: parsing flags, wiring the crates
//! (scenario → sim → hil → report) and printing.
#![forbid(unsafe_code)]

mod agent;
mod check;
mod cli;
mod generate;
mod input;
mod outputs;
mod recording;
mod run;
mod sweep;

use clap::Parser;
use std::process::ExitCode;

use timing::CountingAllocator;

/// Counts every allocation: the host and each `sim-host agent` report how many their loops made
/// after start-up.
#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn main() -> ExitCode {
    // iceoryx2 warns at length (kilobytes of its internal state) about what this program
    // reports itself in one line (a refused process, a port taken): its errors only, unless
    // IOX2_LOG_LEVEL asks for more.
    use iceoryx2::prelude::{set_log_level_from_env_or, LogLevel};
    set_log_level_from_env_or(LogLevel::Error);
    report::logger::install();
    // The loops' own threads: a recording's encoder thread allocates as it likes.
    run(CountingAllocator::this_thread)
}

/// Parses the arguments and runs; the process's exit code. `allocations` reads the calling
/// thread's allocation counter.
fn run(allocations: fn() -> u64) -> ExitCode {
    let cli = cli::Cli::parse();
    let done = match cli.command {
        cli::Command::Agent(a) => return agent::main(a, allocations),
        cli::Command::Run(args) => return run::main(args, allocations),
        cli::Command::Sweep(a) => return sweep::main(a),
        cli::Command::SweepMerge(a) => return sweep::merge(a),
        cli::Command::Generate(g) => generate::generate(g),
        cli::Command::Check { scenario, json } => check::check(scenario.as_deref(), json),
    };
    match done {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => input::fail(&e, 2),
    }
}
