//! The agent processes of a run: started (or, with `--attach`, expected from the user),
//! watched, killed, restarted. Nothing here touches the transport.

use iceoryx2::prelude::Config;
use settings::flags::FlagError;
use settings::AgentArgs;
use shared::AgentId;
use shm;
use std::ffi::OsString;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Everything an agent process is told on its command line: the same for every agent of a run
/// but its number, its incarnation and, for a firmware agent, where its firmware is.
#[derive(Clone, Debug)]
pub struct AgentCommand {
    /// The executable whose `agent` subcommand runs one agent (this `sim-host`).
    pub exe: PathBuf,
    /// The agents' command line (paths absolute, so that each reads the host's scenario and
    /// checks its digest); [`AgentCommand::args`] sets the per-agent fields.
    pub line: AgentArgs,
    /// The agents whose controller is the firmware image under QEMU.
    pub firmware: Vec<AgentId>,
    /// The firmware image those agents boot.
    pub firmware_image: PathBuf,
    /// The agents whose controller is the firmware on a board, and the board's serial port.
    pub firmware_serial: Vec<(AgentId, PathBuf)>,
    /// The agents that run elsewhere (another host, through `sim-link`), started by hand: on
    /// topics, and watched by their answers only, since their processes and iceoryx2 nodes are
    /// not this machine's.
    pub remote: Vec<AgentId>,
}

impl AgentCommand {
    /// Whether agent `id`'s controller is firmware (under QEMU or on a board).
    pub fn is_firmware(&self, id: AgentId) -> bool {
        self.firmware.contains(&id) || self.firmware_serial.iter().any(|(a, _)| *a == id)
    }

    /// Agent `id`'s command line as its `incarnation`-th process.
    pub fn line_of(&self, id: AgentId, incarnation: u32) -> AgentArgs {
        AgentArgs {
            agent: id.get(),
            incarnation,
            firmware_image: self
                .firmware
                .contains(&id)
                .then(|| self.firmware_image.clone()),
            firmware_serial: self
                .firmware_serial
                .iter()
                .find(|(a, _)| *a == id)
                .map(|(_, port)| port.clone()),
            ..self.line.clone()
        }
    }

    /// The `sim-host` arguments that start agent `id` as its `incarnation`-th process.
    pub fn arguments(&self, id: AgentId, incarnation: u32) -> Result<Vec<OsString>, FlagError> {
        let mut args = vec![OsString::from(AGENT_SUBCOMMAND)];
        args.extend(self.line_of(id, incarnation).to_args()?);
        Ok(args)
    }

    /// The command that starts agent `id`.
    pub fn command(&self, id: AgentId, incarnation: u32) -> Result<Command, FlagError> {
        let mut cmd = Command::new(&self.exe);
        cmd.args(self.arguments(id, incarnation)?);
        // Own process group: a terminal's Ctrl-C reaches only the host, which stops the agents.
        cmd.stdin(Stdio::null()).process_group(0);
        Ok(cmd)
    }

    /// How a user starts agent `id` by hand for `--attach`: the arguments a spawned agent gets,
    /// so an attached agent runs what the host runs.
    pub fn hint(&self, id: AgentId) -> String {
        match self.arguments(id, 0) {
            Ok(args) => {
                let args: Vec<String> = args
                    .iter()
                    .map(|a| a.to_string_lossy().into_owned())
                    .collect();
                format!("sim-host {}", args.join(" "))
            }
            Err(e) => format!("(no command line: {e})"),
        }
    }
}

/// The subcommand of `sim-host` that runs one agent.
pub const AGENT_SUBCOMMAND: &str = "agent";

/// Why an agent process could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SpawnError {
    /// Its command line cannot be written (a path that is not UTF-8).
    #[error("its command line")]
    Line(#[from] FlagError),
    /// The OS refused the process.
    #[error("the process")]
    Process(#[from] std::io::Error),
}

/// The processes of a run's agents, by agent.
pub struct Supervisor {
    command: AgentCommand,
    config: Config,
    /// Spawned processes; `None` for attached agents (watched through their iceoryx2 nodes).
    children: Vec<Option<Child>>,
}

impl Supervisor {
    /// A supervisor of `agents` agents started with `command`, under the run's iceoryx2 `config`.
    pub fn new(command: AgentCommand, config: Config, agents: usize) -> Self {
        Self {
            command,
            config,
            children: (0..agents).map(|_| None).collect(),
        }
    }

    /// The agents' command line.
    pub fn command(&self) -> &AgentCommand {
        &self.command
    }

    /// Starts agent `id`'s process.
    pub fn spawn(&mut self, id: AgentId, incarnation: u32) -> Result<(), SpawnError> {
        let child = self.command.command(id, incarnation)?.spawn()?;
        self.children[id.index()] = Some(child);
        Ok(())
    }

    /// How agent `id`'s spawned process ended, if it has.
    pub fn exit_status(&mut self, id: AgentId) -> Option<ExitStatus> {
        self.children[id.index()]
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// Whether agent `id`'s process is gone: a spawned one that exited, or an attached one whose
    /// node is no longer alive.
    pub fn exited(&mut self, id: AgentId) -> bool {
        match self.children[id.index()].as_mut() {
            Some(c) => matches!(c.try_wait(), Ok(Some(_))),
            None if self.command.remote.contains(&id) => false,
            None => !shm::node_alive(&self.config, &shm::agent_node(id)),
        }
    }

    /// Kills what is left of agent `id`'s process and cleans its iceoryx2 resources.
    pub fn kill(&mut self, id: AgentId) {
        if let Some(mut c) = self.children[id.index()].take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        shm::clean_dead_nodes(&self.config);
    }

    /// Sends SIGKILL to agent `id`'s spawned process and leaves it to be found dead.
    #[cfg(feature = "fault-injection")]
    pub fn signal_kill(&mut self, id: AgentId) {
        if let Some(c) = self.children[id.index()].as_mut() {
            let _ = c.kill();
        }
    }

    /// Waits up to `grace` for every agent process to exit (an attached one: until its node is
    /// gone), then kills the spawned ones that are left.
    pub fn reap(&mut self, grace: Duration) {
        let until = Instant::now() + grace;
        for id in AgentId::all(self.children.len()) {
            // A remote agent was told to stop; its process is not ours to wait for.
            while !self.command.remote.contains(&id) && !self.exited(id) && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(2));
            }
            if let Some(mut c) = self.children[id.index()].take() {
                if !matches!(c.try_wait(), Ok(Some(_))) {
                    let _ = c.kill();
                }
                let _ = c.wait();
            }
        }
        shm::clean_dead_nodes(&self.config);
    }
}
