//! `multihost-demo`: two test hosts on this machine and a run across them (docs/HIL.md,
//! "Across hosts"; `multihost::demo`). Exit 0 when the run went as it should, 2 for options
//! that cannot be, 77 (and why) where network namespaces cannot be made (not root), 130 when
//! stopped by Ctrl-C or SIGTERM (cleaned up), 1 else.
#![forbid(unsafe_code)]

use clap::Parser;
use multihost::demo::{self, DemoArgs, DemoError, HostEnd};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set by Ctrl-C (SIGINT) or SIGTERM: the demo stops and cleans up.
static STOP: AtomicBool = AtomicBool::new(false);

/// The lines of each process's output shown when the demo fails.
const TAIL: usize = 12;

fn main() -> ExitCode {
    report::logger::install();
    let args = DemoArgs::parse();
    let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst));
    match demo::run(&args, &STOP) {
        Ok(o) => {
            if let Some(after) = o.agents_stopped_after {
                println!(
                    "multihost-demo: agents on host B stopped {:.2} s after the fault",
                    after.as_secs_f64()
                );
            }
            if o.host == HostEnd::Killed {
                println!("multihost-demo: the host was killed, as asked: it wrote no outputs");
            }
            if let Some(md5) = o.equal_to_in_process {
                println!(
                    "multihost-demo: lockstep {} equals the in-process run byte for byte ({md5})",
                    o.where_
                );
            }
            println!("multihost-demo: outputs in {}", o.out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("multihost-demo: {}", report::error_chain(&e));
            match e {
                DemoError::Options(_) => ExitCode::from(2),
                DemoError::NoNamespaces(_) => ExitCode::from(77),
                // Asked to stop: the shell's code for SIGINT.
                DemoError::Interrupted => ExitCode::from(130),
                _ => {
                    eprint!("{}", demo::log_tails(&args.out, TAIL));
                    ExitCode::FAILURE
                }
            }
        }
    }
}
