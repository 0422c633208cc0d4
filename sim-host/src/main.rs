//! `sim-host`: see `sim-host --help`. The binary only: parsing flags, wiring the crates
//! (scenario → sim → hil → report) and printing.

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
    cli::main(CountingAllocator::count)
}
