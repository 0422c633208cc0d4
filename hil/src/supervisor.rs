//! The agent processes of a run: started (or, with `--attach`, expected from the user),
//! watched, killed, restarted. Nothing here touches the transport.

use crate::shm;
use crate::{flag_value, HilMode};
use iceoryx2::prelude::Config;
use shared::AgentId;
use sim::{ControllerKind, FloatType};
use std::ffi::OsString;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Everything an agent process is told on its command line; the same for every agent of a run.
#[derive(Clone, Debug)]
pub struct AgentCommand {
    /// The executable whose `agent` subcommand runs one agent (this `sim-host`).
    pub exe: PathBuf,
    /// The run's name.
    pub run: String,
    /// Lockstep or real time.
    pub mode: HilMode,
    /// Real-time period, ns.
    pub period_ns: u64,
    /// How the processes wait for each other.
    pub wait: report::Wait,
    /// Realtime: what makes the agents step.
    pub trigger: report::Trigger,
    /// Who carries the neighbour samples.
    pub neighbours: report::Neighbours,
    /// Paper or baseline.
    pub controller: ControllerKind,
    /// The cores' float type.
    pub float: FloatType,
    /// Where the host's scenario came from: its agents are told the same.
    pub scenario: ScenarioSource,
    /// Ask for SCHED_FIFO and mlockall.
    pub rt: bool,
    /// The run's session token ([`shared::Session`]).
    pub token: u64,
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

/// Where a run's scenario came from, as the host was told (paths absolute): what its agent
/// processes are told, so that each reads the same scenario (they check its digest).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScenarioSource {
    /// The scenario file (`None`: the built-in paper scenario).
    pub file: Option<PathBuf>,
    /// `--duration`.
    pub duration: Option<f64>,
    /// A sweep's folder and sample (`--from-sweep`, `--sample`).
    pub from_sweep: Option<(PathBuf, u64)>,
}

impl ScenarioSource {
    /// The flags that say it.
    fn args(&self) -> Vec<OsString> {
        let mut args = Vec::new();
        if let Some(f) = &self.file {
            args.extend([OsString::from("--scenario"), f.into()]);
        }
        if let Some(d) = self.duration {
            // `Display` of an f64 reads back as the same number.
            args.extend([OsString::from("--duration"), d.to_string().into()]);
        }
        if let Some((dir, k)) = &self.from_sweep {
            args.extend([
                OsString::from("--from-sweep"),
                dir.into(),
                "--sample".into(),
                k.to_string().into(),
            ]);
        }
        args
    }
}

impl AgentCommand {
    /// Whether agent `id`'s controller is firmware (under QEMU or on a board).
    pub fn is_firmware(&self, id: AgentId) -> bool {
        self.firmware.contains(&id) || self.firmware_serial.iter().any(|(a, _)| *a == id)
    }
}

impl AgentCommand {
    /// The `sim-host` arguments that start agent `agent` (a number, or `I` in a hint) as its
    /// `incarnation`-th process.
    fn args(&self, agent: &str, incarnation: u32) -> Vec<OsString> {
        let mut args: Vec<OsString> = [
            "agent",
            "--run",
            &self.run,
            "--agent",
            agent,
            "--mode",
            &flag_value(&self.mode),
            "--period-ns",
            &self.period_ns.to_string(),
            "--wait",
            &flag_value(&self.wait),
            "--trigger",
            &flag_value(&self.trigger),
            "--neighbours",
            &flag_value(&self.neighbours),
            "--controller",
            &flag_value(&self.controller),
            "--float",
            &flag_value(&self.float),
            "--token",
            &self.token.to_string(),
            "--incarnation",
            &incarnation.to_string(),
        ]
        .iter()
        .map(OsString::from)
        .collect();
        args.extend(self.scenario.args());
        if self.rt {
            args.push("--rt".into());
        }
        if self.firmware.iter().any(|id| id.to_string() == agent) {
            args.extend([
                OsString::from("--firmware-image"),
                (&self.firmware_image).into(),
            ]);
        }
        if let Some((_, port)) = self
            .firmware_serial
            .iter()
            .find(|(id, _)| id.to_string() == agent)
        {
            args.extend([OsString::from("--firmware-serial"), port.into()]);
        }
        args
    }

    /// The command that starts agent `id`.
    pub fn command(&self, id: AgentId, incarnation: u32) -> Command {
        let mut cmd = Command::new(&self.exe);
        cmd.args(self.args(&id.to_string(), incarnation));
        // Own process group: a terminal's Ctrl-C reaches only the host, which stops the agents.
        cmd.stdin(Stdio::null()).process_group(0);
        cmd
    }

    /// How a user starts agent processes by hand for `--attach`: the same arguments as a
    /// spawned agent gets, so an attached agent runs what the host runs.
    pub fn hint(&self) -> String {
        let args: Vec<String> = self
            .args("I", 0)
            .iter()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        format!("sim-host {}", args.join(" "))
    }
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
    pub fn spawn(&mut self, id: AgentId, incarnation: u32) -> std::io::Result<()> {
        let child = self.command.command(id, incarnation).spawn()?;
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
