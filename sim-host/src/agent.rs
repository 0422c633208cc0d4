//! `sim-host agent`: one controller process of a HIL run.

use crate::cli::AgentArgs;
use crate::input::fail;
use hil::agent::Exit;
use std::process::ExitCode;

/// Exit code of an agent whose host disappeared.
const HOST_GONE: u8 = 3;

/// Runs one agent until its host stops the run or dies.
pub fn main(cli: AgentArgs, allocations: fn() -> u64) -> ExitCode {
    // Read as the host reads it: the host checks the digest at every tick.
    let scenario = match crate::input::scenario(&cli.source, cli.controller, cli.float) {
        Ok((s, _)) => s,
        Err(e) => return fail(&e, 2),
    };
    let args = match hil::agent::AgentSetup::new(cli, scenario) {
        Ok(a) => a,
        Err(e) => return fail(&e, 2),
    };
    let agent = args.agent;
    if args.line.rt {
        // Its own CPU, not the host's: the host's pinning and policy are not inherited.
        let cpu = timing::agent_cpu(agent.index(), timing::online_cpus());
        for n in timing::make_realtime(timing::AGENT_PRIORITY, Some(cpu)) {
            report::say!("agent {agent}: --rt: {n}");
        }
    }
    match hil::agent::run(args, allocations) {
        Ok(Exit::Stopped) => ExitCode::SUCCESS,
        Ok(Exit::HostGone) => {
            report::say!("agent {agent}: the host is gone; stopped publishing, exiting");
            ExitCode::from(HOST_GONE)
        }
        // Started with another scenario than its host's: bad input, as a wrong flag is.
        Err(
            e @ (hil::agent::AgentError::OtherScenario { .. }
            | hil::agent::AgentError::WrongToken { .. }
            | hil::agent::AgentError::ShmFull(_)),
        ) => fail(&e, 2),
        Err(e) => {
            report::say!("agent {agent}: error: {}", report::error_chain(&e));
            ExitCode::FAILURE
        }
    }
}
