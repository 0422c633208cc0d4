//! Why a demo failed: [`DemoError`], each kind naming the process, the file or the bound.

use super::{OptionsError, Where};
use std::path::PathBuf;
use std::process::ExitStatus;
use std::time::Duration;

/// Why a demo failed.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The options.
    #[error(transparent)]
    Options(#[from] OptionsError),
    /// Network namespaces cannot be made here (not root): the demo did not run.
    #[error("skipped: {0}")]
    NoNamespaces(String),
    /// `netns.sh` failed.
    #[error("netns.sh {step}: {status}: {stderr}")]
    Plumbing {
        /// `up`, `cut` or `down`.
        step: &'static str,
        /// How it ended.
        status: ExitStatus,
        /// What it said.
        stderr: String,
    },
    /// A process that did not start.
    #[error("starting {what}")]
    Spawn {
        /// Which.
        what: String,
        /// Why.
        #[source]
        cause: std::io::Error,
    },
    /// A file or folder of the demo.
    #[error("{}", path.display())]
    Io {
        /// Which.
        path: PathBuf,
        /// Why.
        #[source]
        cause: std::io::Error,
    },
    /// The host wrote no agent commands in time.
    #[error("no agent commands from the host in {within:?} (its output: {})", log.display())]
    NoAgentCommands {
        /// The bound.
        within: Duration,
        /// The host's output.
        log: PathBuf,
    },
    /// An agent command file the host wrote that is not one.
    #[error("{}: {why}", path.display())]
    AgentCommands {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: &'static str,
    },
    /// `--kill-agent` names an agent that is not on host B.
    #[error("--kill-agent {agent}: not one of host B's agents {remote:?}")]
    NotRemote {
        /// The agent asked for.
        agent: u32,
        /// Host B's agents.
        remote: Vec<u32>,
    },
    /// The run ended before its fault.
    #[error("the run ended before the fault at {at:?}: give a longer --duration")]
    EndedBeforeFault {
        /// When the fault was due.
        at: Duration,
    },
    /// The simulation host failed.
    #[error("the host exited with {status} (its output: {})", log.display())]
    HostFailed {
        /// How it ended.
        status: ExitStatus,
        /// Its output.
        log: PathBuf,
    },
    /// The simulation host ended before it was killed.
    #[error("the host exited with {status} before it was killed (its output: {})", log.display())]
    HostEndedBeforeKill {
        /// How it ended.
        status: ExitStatus,
        /// Its output.
        log: PathBuf,
    },
    /// Host B's agents did not stop by themselves after a fault that silenced the host.
    #[error("agents {running:?} on host B still running {within:?} after the fault")]
    AgentsDidNotStop {
        /// The bound.
        within: Duration,
        /// Those still running.
        running: Vec<u32>,
    },
    /// Host B's agents did not end with the run.
    #[error("agents {running:?} on host B still running {within:?} after the run ended")]
    AgentsOutlivedRun {
        /// The bound.
        within: Duration,
        /// Those still running.
        running: Vec<u32>,
    },
    /// The in-process reference run failed.
    #[error("the in-process reference run exited with {status} (its output: {})", log.display())]
    Reference {
        /// How it ended.
        status: ExitStatus,
        /// Its output.
        log: PathBuf,
    },
    /// The lockstep CSV differs from the in-process run's.
    #[error("lockstep {where_} DIFFERS from the in-process run: {} is not {}", ours.display(), reference.display())]
    Differs {
        /// Across the hosts or on one.
        where_: Where,
        /// The demo's CSV.
        ours: PathBuf,
        /// The reference's (kept).
        reference: PathBuf,
    },
    /// Still running after `--give-up-after`.
    #[error("still running after {0:?}: stopped")]
    GaveUp(Duration),
    /// Stopped by a signal.
    #[error("interrupted")]
    Interrupted,
}
