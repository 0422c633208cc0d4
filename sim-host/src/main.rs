//! `sim-host`: see `sim-host --help`.
fn main() -> std::process::ExitCode {
    sim_host::cli::main()
}
