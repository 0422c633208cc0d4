//! `sim-link`: the link process of a run whose agents are on other hosts (docs/HIL.md,
//! "Across hosts"). Start one on each host, before or after the run's own processes.
#![forbid(unsafe_code)]

use clap::Parser;
use multihost::{LinkOptions, Stopped};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Set by Ctrl-C (SIGINT) or SIGTERM.
static STOP: AtomicBool = AtomicBool::new(false);

/// Relays one run's topics and events between this host and others over zenoh.
#[derive(Parser, Debug)]
#[command(version)]
struct Cli {
    /// The run's name (the host's `--run-name`).
    #[arg(long)]
    run: String,
    /// A zenoh endpoint to listen on, e.g. tcp/10.0.0.1:7447 (repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// A zenoh endpoint to connect to, e.g. tcp/10.0.0.1:7447 (repeatable).
    #[arg(long)]
    connect: Vec<String>,
    /// A zenoh configuration file (JSON5) to start from: TLS, authentication, routers. The
    /// endpoints given and the run's namespace are set on top of it.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// µs the link sleeps between two relaying rounds (what a sample waits at most, each way,
    /// before it is forwarded); 10 to 100,000.
    #[arg(long, default_value_t = 50)]
    poll_us: u64,
    /// ms the run's processes on this host must be gone before the link stops.
    #[arg(long, default_value_t = 2000)]
    linger_ms: u64,
}

fn main() -> ExitCode {
    report::logger::install();
    let cli = Cli::parse();
    if !(10..=100_000).contains(&cli.poll_us) {
        report::say!("error: --poll-us {}: must be 10 to 100000", cli.poll_us);
        return ExitCode::from(2);
    }
    let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst));
    let opts = LinkOptions {
        run: cli.run,
        listen: cli.listen,
        connect: cli.connect,
        zenoh_config: cli.zenoh_config,
        poll: Duration::from_micros(cli.poll_us),
        linger: Duration::from_millis(cli.linger_ms),
    };
    report::say!(
        "sim-link: run `{}`, zenoh namespace `{}`, listening on {:?}, connecting to {:?}",
        opts.run,
        multihost::namespace(&opts.run),
        opts.listen,
        opts.connect
    );
    match multihost::run(&opts, &STOP) {
        Ok(r) => {
            let why = match r.stopped {
                Stopped::Signal => "stopped by a signal",
                Stopped::RunOver => "the run's processes here are gone",
            };
            report::say!(
                "sim-link: {why}; {} relaying cycle(s) failed on some service; removed {} file(s) of the run",
                r.failed_cycles, r.removed_files
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            report::say!("error: {}", report::error_chain(&e));
            match e {
                multihost::LinkProcessError::RunName(_)
                | multihost::LinkProcessError::AnotherLink(_)
                | multihost::LinkProcessError::Endpoint { .. }
                | multihost::LinkProcessError::ZenohConfigFile { .. }
                | multihost::LinkProcessError::ZenohConfig { .. } => ExitCode::from(2),
                _ => ExitCode::FAILURE,
            }
        }
    }
}
