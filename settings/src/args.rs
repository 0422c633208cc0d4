//! The agent process's command line, defined once: clap parses it in the agent
//! (`sim-host agent`), and the host's supervisor writes it out from the same struct
//! ([`AgentArgs::to_args`]), so a new flag is one new field.

use crate::flags::{self, FlagError};
use crate::{Board, ControllerKind, FloatType, HilMode, Neighbours, Trigger, Wait, PERIOD_NS};
use serde::Serialize;
use shared::AgentId;
use std::ffi::OsString;
use std::path::PathBuf;

/// Where a run's scenario comes from: the same flags on `run` and on `agent`, so that a host
/// hands its agents exactly what it read (and each side's digest of it must match the other's).
#[derive(clap::Args, Serialize, Debug, Clone, Default, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub struct ScenarioArgs {
    /// Scenario file (TOML); the built-in paper scenario when omitted.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Simulated duration in seconds (overrides the scenario's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Reproduce sample `--sample K` of the sweep in this folder (its own sweep.toml and
    /// base.toml) instead of `--scenario`; `run` writes sweep-row.csv next to the usual outputs.
    #[arg(long, value_name = "DIR", requires = "sample")]
    pub from_sweep: Option<PathBuf>,
    /// With `--from-sweep`: the sample number (the `sample` column of sweep.csv).
    #[arg(long, value_name = "K", requires = "from_sweep")]
    pub sample: Option<u64>,
}

/// `sim-host agent`: one agent's controller process of a HIL run.
#[derive(clap::Args, Serialize, Debug, Clone, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub struct AgentArgs {
    /// The run's name, as the host prints it (`--run-name` on the host).
    #[arg(long, value_parser = run_name)]
    pub run: String,
    /// Which agent (1-based).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    pub agent: u16,
    /// The scenario the host runs, given as the host was given it (the host prints the flags).
    #[command(flatten)]
    pub source: ScenarioArgs,
    /// The paper's controller or the γ = 1 baseline.
    #[arg(long, value_enum, default_value_t = ControllerKind::Paper)]
    pub controller: ControllerKind,
    /// Lockstep or real time (must match the host).
    #[arg(long, value_enum, default_value_t = HilMode::Lockstep)]
    pub mode: HilMode,
    /// The core's float type (must match the host).
    #[arg(long, value_enum, default_value_t = FloatType::F64)]
    pub float: FloatType,
    /// Real-time period in ns (must match the host).
    #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u64).range(PERIOD_NS))]
    pub period_ns: u64,
    /// How it waits for input and wakes the host (must match the host).
    #[arg(long, value_enum, default_value_t = Wait::default())]
    pub wait: Wait,
    /// Realtime: what makes it step (as the host says).
    #[arg(long, value_enum, default_value_t = Trigger::default())]
    pub trigger: Trigger,
    /// Who carries its neighbours' samples (as the host says): peer, it reads them itself.
    #[arg(long, value_enum, default_value_t = Neighbours::default())]
    pub neighbours: Neighbours,
    /// The run's session token, as the host prints it (`--token` on the host).
    #[arg(long)]
    pub token: u64,
    /// Which process of this agent this is: 0 for the first, +1 for each restart.
    #[arg(long, default_value_t = 0)]
    pub incarnation: u32,
    /// Ask for SCHED_FIFO and mlockall.
    #[arg(long)]
    pub rt: bool,
    /// The controller is this firmware image under QEMU (processor in the loop), not the core
    /// in this process.
    #[arg(long, value_name = "PATH", conflicts_with = "firmware_serial")]
    pub firmware_image: Option<PathBuf>,
    /// The QEMU board `--firmware-image` boots on.
    #[arg(long, value_enum, default_value = "mps2-an386")]
    pub firmware_board: Board,
    /// The controller is the firmware on a board behind this serial port (921,600 baud, 8N1).
    #[arg(long, value_name = "PORT")]
    pub firmware_serial: Option<PathBuf>,
}

/// Not a run name ([`crate::valid_run_name`]).
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("use 1 to {} letters, digits, `-` and `.`", crate::MAX_RUN_NAME)]
pub struct BadRunName;

/// A run name's value parser ([`crate::valid_run_name`]): the host's `--run-name`, the agent's
/// `--run`.
pub fn run_name(s: &str) -> Result<String, BadRunName> {
    if crate::valid_run_name(s) {
        Ok(s.to_owned())
    } else {
        Err(BadRunName)
    }
}

/// An `--agent` beyond the scenario's agents.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("--agent {agent}: the scenario has agents 1..{agents}")]
pub struct AgentOutOfRange {
    /// The number given.
    pub agent: u16,
    /// How many agents the scenario has.
    pub agents: usize,
}

impl AgentArgs {
    /// The arguments after the subcommand's name that make clap parse `self` back.
    pub fn to_args(&self) -> Result<Vec<OsString>, FlagError> {
        flags::to_args(self)
    }

    /// The agent, checked against a scenario of `agents` agents.
    pub fn agent_of(&self, agents: usize) -> Result<AgentId, AgentOutOfRange> {
        AgentId::new(self.agent)
            .filter(|a| a.index() < agents)
            .ok_or(AgentOutOfRange {
                agent: self.agent,
                agents,
            })
    }

    /// The run's session as this process belongs to it.
    pub fn session(&self) -> shared::Session {
        shared::Session {
            token: self.token,
            incarnation: self.incarnation,
            reserved: 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{CommandFactory, FromArgMatches, Parser};

    #[derive(Parser, Debug)]
    struct Agent {
        #[command(flatten)]
        args: AgentArgs,
    }

    fn parse<I: IntoIterator<Item = OsString>>(args: I) -> Result<AgentArgs, clap::Error> {
        let m =
            Agent::command().try_get_matches_from(std::iter::once("agent".into()).chain(args))?;
        Agent::from_arg_matches(&m).map(|a| a.args)
    }

    /// Every field away from its default, so that a field the writer drops is missed.
    fn everything(firmware_image: bool) -> AgentArgs {
        AgentArgs {
            run: "r-1.x".into(),
            agent: 6,
            source: ScenarioArgs {
                scenario: Some("/a b/s.toml".into()),
                duration: Some(0.1 + 0.2),
                from_sweep: Some("/sw".into()),
                sample: Some(17),
            },
            controller: ControllerKind::Baseline,
            mode: HilMode::Realtime,
            float: FloatType::F32,
            period_ns: 123_457,
            wait: Wait::Busy,
            trigger: Trigger::Event,
            neighbours: Neighbours::Peer,
            token: u64::MAX,
            incarnation: 3,
            rt: true,
            firmware_image: firmware_image.then(|| "/fw.elf".into()),
            firmware_board: Board::Mps2An500,
            firmware_serial: (!firmware_image).then(|| "/dev/ttyUSB0".into()),
        }
    }

    #[test]
    fn what_the_supervisor_writes_the_agent_parses_back_the_same() {
        for fw in [true, false] {
            let a = everything(fw);
            assert_eq!(parse(a.to_args().unwrap()).unwrap(), a);
        }
        let plain = AgentArgs {
            source: ScenarioArgs::default(),
            rt: false,
            firmware_image: None,
            firmware_board: Board::default(),
            firmware_serial: None,
            ..everything(true)
        };
        assert_eq!(parse(plain.to_args().unwrap()).unwrap(), plain);
    }

    #[test]
    fn every_flag_of_the_command_line_is_written() {
        let mut written: Vec<String> = [true, false]
            .into_iter()
            .flat_map(|fw| everything(fw).to_args().unwrap())
            .filter_map(|a| a.into_string().ok()?.strip_prefix("--").map(str::to_owned))
            .collect();
        written.sort();
        written.dedup();
        let mut flags: Vec<String> = Agent::command()
            .get_arguments()
            .filter_map(|a| a.get_long().map(str::to_owned))
            .collect();
        flags.sort();
        assert_eq!(written, flags);
    }

    #[test]
    fn a_bad_run_name_period_or_agent_is_refused_by_the_parser_naming_the_flag() {
        let with = |flag: &str, v: &str| {
            let mut args = everything(true).to_args().unwrap();
            let i = args.iter().position(|a| a == flag).unwrap();
            args[i + 1] = v.into();
            parse(args).unwrap_err().to_string()
        };
        assert!(with("--run", "a/b").contains("--run"));
        assert!(with("--period-ns", "9999").contains("--period-ns"));
        assert!(with("--agent", "0").contains("--agent"));
        let e = everything(true).agent_of(5).unwrap_err();
        assert_eq!(e.to_string(), "--agent 6: the scenario has agents 1..5");
        assert_eq!(everything(true).agent_of(6).unwrap().index(), 5);
    }
}
