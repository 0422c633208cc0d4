//! The across-hosts demo (docs/HIL.md, "Across hosts"): two test hosts on this machine
//! (`scripts/netns.sh`: network namespaces, each with its own /dev/shm, so only the link joins
//! them), the simulation host and `sim-link --listen` on host A, `sim-link --connect` and the
//! remote agents on host B, each agent started with the arguments the host wrote for it
//! (`sim-host run --agent-commands`), a fault when asked, and what came of it as an
//! [`Outcome`]: how the host ended, how long host B's agents took to stop, whether the lockstep
//! CSV equals the in-process run's. The shell keeps the namespace plumbing; the processes, the
//! faults, the deadlines and the comparison are here, where a test reads them typed.
//!
//! The demo's folder (`--out`) holds the host's output folder (`run/`) and every process's
//! output (`logs/`: the host's, each link's, each remote agent's), kept whatever happens; the
//! namespaces, the private folders and the processes go.

mod args;
mod error;
mod files;
mod hosts;

pub use args::{DemoArgs, OptionsError};
pub use error::DemoError;
pub use files::log_tails;

use hosts::{Hosts, Side};
use settings::HilMode;
use std::ffi::OsString;
use std::fmt;
use std::os::unix::process::ExitStatusExt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long after a fault that silences the host its agents on host B may take to stop by
/// themselves: their bound on the host's silence, plus the VM's pauses.
pub const STOP_BOUND: Duration = Duration::from_secs(hil::link::REMOTE_HOST_SILENCE.as_secs() + 10);

/// How long the host has to write the agents' command lines.
const COMMANDS_WITHIN: Duration = Duration::from_secs(30);

/// How long the agents and the links have to end once the run has.
const WIND_DOWN: Duration = Duration::from_secs(15);

/// How often the demo looks at its processes.
const POLL: Duration = Duration::from_millis(20);

/// The host's output folder, inside the demo's.
pub const RUN: &str = "run";
/// Every process's output, inside the demo's folder.
pub const LOGS: &str = "logs";
/// The in-process reference run, inside the demo's folder (kept when the CSVs differ).
pub const IN_PROCESS: &str = "in-process";

/// Where the run's processes were.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Where {
    /// Two hosts joined by the links.
    TwoHosts,
    /// One host, on its topics (`--same-host`).
    OneHost,
}

impl fmt::Display for Where {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::TwoHosts => "across the two hosts",
            Self::OneHost => "on one host, on topics",
        })
    }
}

/// How the simulation host ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HostEnd {
    /// It completed (exit 0) and wrote its outputs.
    Completed,
    /// It was killed (`--kill-host`), as asked.
    Killed,
}

/// An md5 digest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Md5Digest(pub [u8; 16]);

impl fmt::Display for Md5Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.iter().try_for_each(|b| write!(f, "{b:02x}"))
    }
}

/// What came of a demo that went as it should.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The host's output folder (`run/` in the demo's).
    pub out: PathBuf,
    /// Where the processes were.
    pub where_: Where,
    /// The agents on host B.
    pub remote: Vec<u32>,
    /// How the host ended.
    pub host: HostEnd,
    /// After a fault that silenced the host: from the fault to the last of host B's agents
    /// stopping by itself.
    pub agents_stopped_after: Option<Duration>,
    /// In lockstep with no fault: the CSV's digest, which equals the in-process run's CSV's.
    pub equal_to_in_process: Option<Md5Digest>,
}

/// Runs the demo; `stop` (set by a signal) ends it early, cleaned up. Progress goes to the log.
pub fn run(args: &DemoArgs, stop: &AtomicBool) -> Result<Outcome, DemoError> {
    let plan = args.plan()?;
    let logs = args.out.join(LOGS);
    std::fs::create_dir_all(&logs).map_err(|cause| DemoError::Io {
        path: logs.clone(),
        cause,
    })?;
    let wait = Waiter {
        stop,
        limit: Duration::from_secs(args.give_up_after),
        give_up: Instant::now() + Duration::from_secs(args.give_up_after),
    };
    let mut hosts = Hosts::make(args.same_host, logs)?;
    let remote = start(args, &plan, &mut hosts, &wait)?;
    let fault_at = inject(args, &plan, &mut hosts, &wait)?;
    let status = loop {
        if let Some(s) = hosts.host_ended()? {
            break s;
        }
        wait.tick()?;
    };
    let ended = Instant::now();
    // A host that failed is the demo's answer: its agents need not be waited for.
    let log = hosts.logs.join(HOST_LOG);
    let host = match (args.kill_host, status.success()) {
        (true, _) if status.signal() == Some(SIGKILL) => HostEnd::Killed,
        (true, _) => return Err(DemoError::HostEndedBeforeKill { status, log }),
        (false, true) => HostEnd::Completed,
        (false, false) => return Err(DemoError::HostFailed { status, log }),
    };
    // Host B's agents stop by themselves: within the bound of the host's silence after a fault
    // that silenced it, with the run otherwise.
    let silenced_at = fault_at.filter(|_| plan.silences);
    let stopped = wind_down(
        &mut hosts,
        &wait,
        silenced_at.unwrap_or(ended),
        silenced_at.is_some(),
    )?;
    let faulty = fault_at.is_some();
    let equal_to_in_process = if args.mode == HilMode::Lockstep && !faulty {
        Some(files::compare_with_in_process(args, &plan, &hosts)?)
    } else {
        None
    };
    Ok(Outcome {
        out: args.out.join(RUN),
        where_: hosts.where_(),
        remote,
        host,
        agents_stopped_after: silenced_at.map(|at| stopped.duration_since(at)),
        equal_to_in_process,
    })
}

/// The host's output, in the logs.
const HOST_LOG: &str = "A-host.log";

/// SIGKILL's number (9 on every Unix this runs on), how a killed host's status reads.
const SIGKILL: i32 = 9;

/// Host A: the link and the simulation host; host B: the link, then the agents the host listed,
/// each with the command line it wrote. Host B's agents, by number.
fn start(
    args: &DemoArgs,
    plan: &args::Plan,
    hosts: &mut Hosts,
    wait: &Waiter,
) -> Result<Vec<u32>, DemoError> {
    let run = format!("mh-{}", hosts.id);
    let commands = hosts.work.join("agents");
    if let Some(link) = &plan.sim_link {
        let flags = |how: &str| -> Vec<OsString> {
            ["--run", &run, how, LINK_ENDPOINT]
                .into_iter()
                .map(OsString::from)
                .collect()
        };
        hosts.link_a = Some(hosts.spawn(Side::A, link, &flags("--listen"), "A-link.log")?);
        hosts.link_b = Some(hosts.spawn(Side::B, link, &flags("--connect"), "B-link.log")?);
    }
    let host_args = args.host_flags(plan, &run, &commands);
    hosts.host = Some(hosts.spawn(Side::A, &plan.sim_host, &host_args, HOST_LOG)?);

    // The list comes last, once every agent's file is there.
    let listed = commands.join("agents");
    let within = Instant::now() + COMMANDS_WITHIN;
    while !listed.exists() {
        let log = hosts.logs.join(HOST_LOG);
        if let Some(status) = hosts.host_ended()? {
            return Err(DemoError::HostFailed { status, log });
        }
        if Instant::now() >= within {
            return Err(DemoError::NoAgentCommands {
                within: COMMANDS_WITHIN,
                log,
            });
        }
        wait.tick()?;
    }
    let remote = files::agent_list(&listed)?;
    if let Some(n) = args.kill_agent.filter(|n| !remote.contains(n)) {
        return Err(DemoError::NotRemote { agent: n, remote });
    }
    for &n in &remote {
        let agent_args = files::agent_command(&commands.join(format!("agent{n}.args")))?;
        let log = format!("B-agent{n}.log");
        let child = hosts.spawn(Side::B, &plan.sim_host, &agent_args, &log)?;
        hosts.agents.push((n, child));
    }
    Ok(remote)
}

/// Host A's link endpoint, which host B's connects to (netns.sh's address of host A).
const LINK_ENDPOINT: &str = "tcp/10.77.0.1:7447";

/// The faults asked for, `--at` after the agents started, all at once; when they happened.
fn inject(
    args: &DemoArgs,
    plan: &args::Plan,
    hosts: &mut Hosts,
    wait: &Waiter,
) -> Result<Option<Instant>, DemoError> {
    if args.kill_agent.is_none() && !plan.silences {
        return Ok(None);
    }
    wait.sleep(plan.at)?;
    // A run that ended before its fault shows nothing of it.
    if hosts.host_ended()?.is_some() {
        return Err(DemoError::EndedBeforeFault { at: plan.at });
    }
    if let Some(n) = args.kill_agent {
        log::info!("SIGKILL agent {n} on host B");
        if let Some((_, c)) = hosts.agents.iter_mut().find(|(m, _)| *m == n) {
            let _ = c.kill();
        }
    }
    if args.kill_link {
        log::info!("SIGKILL the link on host B");
        if let Some(l) = &mut hosts.link_b {
            let _ = l.kill();
        }
    }
    if args.cut {
        log::info!("the network between the hosts goes down");
        hosts.cut()?;
    }
    if args.kill_host {
        log::info!("SIGKILL the simulation host on host A");
        if let Some(h) = &mut hosts.host {
            let _ = h.kill();
        }
    }
    Ok(Some(Instant::now()))
}

/// Waits for host B's agents to stop by themselves, within [`STOP_BOUND`] of `from` when the
/// host was `silenced` (a fault), [`WIND_DOWN`] of the run's end otherwise; then for the links,
/// which stop once the run's processes on their host are gone (one that never saw any, when
/// the agents failed first, is stopped). When the last agent stopped.
fn wind_down(
    hosts: &mut Hosts,
    wait: &Waiter,
    from: Instant,
    silenced: bool,
) -> Result<Instant, DemoError> {
    let within = if silenced { STOP_BOUND } else { WIND_DOWN };
    let last = loop {
        let running = hosts.running_agents();
        let now = Instant::now();
        if running.is_empty() {
            break now;
        }
        if now >= from + within {
            return Err(if silenced {
                DemoError::AgentsDidNotStop { within, running }
            } else {
                DemoError::AgentsOutlivedRun { within, running }
            });
        }
        wait.tick()?;
    };
    let links_by = Instant::now() + WIND_DOWN;
    while [&mut hosts.link_a, &mut hosts.link_b]
        .into_iter()
        .flatten()
        .any(|c| matches!(c.try_wait(), Ok(None)))
        && Instant::now() < links_by
    {
        wait.tick()?;
    }
    Ok(last)
}

/// The demo's waits: a poll interval that a signal or the give-up time ends.
struct Waiter<'a> {
    stop: &'a AtomicBool,
    give_up: Instant,
    limit: Duration,
}

impl Waiter<'_> {
    fn tick(&self) -> Result<(), DemoError> {
        if self.stop.load(Ordering::SeqCst) {
            return Err(DemoError::Interrupted);
        }
        if Instant::now() >= self.give_up {
            return Err(DemoError::GaveUp(self.limit));
        }
        std::thread::sleep(POLL);
        Ok(())
    }

    fn sleep(&self, d: Duration) -> Result<(), DemoError> {
        let until = Instant::now() + d;
        while Instant::now() < until {
            self.tick()?;
        }
        Ok(())
    }
}
