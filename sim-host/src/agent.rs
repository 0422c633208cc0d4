//! `sim-host agent`: one controller process of a HIL run.

use crate::cli::AgentArgs;
use crate::input::{check_period_ns, check_run_name, fail, InputError};
use hil::agent::Exit;
use shared::AgentId;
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
    let Some(agent) = AgentId::new(cli.agent).filter(|a| a.index() < scenario.agents.len()) else {
        let e = InputError::flag(
            "--agent",
            format!(
                "{}: the scenario has agents 1..{}",
                cli.agent,
                scenario.agents.len()
            ),
        );
        return fail(&e, 2);
    };
    if let Err(e) = check_run_name("--run", &cli.run)
        .and_then(|()| check_period_ns("--period-ns", cli.period_ns))
    {
        return fail(&e, 2);
    }
    if cli.rt {
        // Its own CPU, not the host's: the host's pinning and policy are not inherited.
        let cpu = timing::agent_cpu(agent.index(), timing::online_cpus());
        for n in timing::make_realtime(timing::AGENT_PRIORITY, Some(cpu)) {
            report::say!("agent {agent}: --rt: {n}");
        }
    }
    let args = hil::agent::AgentArgs {
        run: cli.run,
        agent,
        scenario,
        controller: cli.controller,
        float: cli.float,
        mode: cli.mode,
        period_ns: cli.period_ns,
        wait: cli.wait,
        trigger: cli.trigger,
        neighbours: cli.neighbours,
        session: shared::Session {
            token: cli.token,
            incarnation: cli.incarnation,
            reserved: 0,
        },
        firmware: match (cli.firmware_image, cli.firmware_serial) {
            (Some(image), _) => Some(hil::agent::FirmwareAt::Qemu(image)),
            (None, Some(port)) => Some(hil::agent::FirmwareAt::Serial(port)),
            (None, None) => None,
        },
    };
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
