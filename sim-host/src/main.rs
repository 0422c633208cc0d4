//! `sim-host`: see `sim-host --help`. The binary only: parsing flags, wiring the crates
//! (scenario → sim → hil → report) and printing.
#![forbid(unsafe_code)]

mod agent;
mod cli;
mod outputs;
mod run;
mod sweep;

use timing::CountingAllocator;

/// Counts every allocation: the host and each `sim-host agent` report how many their loops made
/// after start-up.
#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn main() -> std::process::ExitCode {
    // iceoryx2 warns at length (kilobytes of its internal state) about what this program
    // reports itself in one line (a refused process, a port taken): its errors only, unless
    // IOX2_LOG_LEVEL asks for more.
    use iceoryx2::prelude::{set_log_level_from_env_or, LogLevel};
    set_log_level_from_env_or(LogLevel::Error);
    cli::main(CountingAllocator::count)
}
