//! What the demo is told ([`DemoArgs`]), checked into a [`Plan`] before anything starts, and
//! the command lines it gives the simulation host and the in-process reference.

use super::{IN_PROCESS, LOGS, RUN};
use clap::Parser;
use settings::{HilMode, Neighbours, Trigger};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Two test hosts on this machine and a run across them.
#[derive(Clone, Debug, Parser)]
#[command(name = "multihost-demo", version)]
pub struct DemoArgs {
    /// How the run keeps time.
    #[arg(long, value_enum, default_value = "lockstep")]
    pub mode: HilMode,
    /// Simulated seconds (the scenario's when omitted).
    #[arg(long)]
    pub duration: Option<f64>,
    /// The demo's folder: the host's outputs go to its `run/`, every process's output to its
    /// `logs/`.
    #[arg(long, default_value = "results/multihost")]
    pub out: PathBuf,
    /// Realtime: the wall-clock rate, Hz.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Realtime: what starts an agent's step.
    #[arg(long, value_enum)]
    pub trigger: Option<Trigger>,
    /// Realtime: who carries the neighbour samples (`peer`: the agents, to each other, so with
    /// agents on both hosts their samples cross the link agent to agent).
    #[arg(long, value_enum)]
    pub neighbours: Option<Neighbours>,
    /// The agents on host B (`all`, or numbers such as `4,5,6`); the others are the host's own,
    /// spawned on host A.
    #[arg(long, default_value = "all")]
    pub remote: String,
    /// A scenario file, which the host, the agents and the in-process reference run (its network
    /// emulator is where extra delay, loss or jitter go: this VM's kernel has no netem).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// SIGKILL this agent (on host B) at `--at`.
    #[arg(long, value_name = "N")]
    pub kill_agent: Option<u32>,
    /// SIGKILL host B's `sim-link` at `--at`.
    #[arg(long)]
    pub kill_link: bool,
    /// Take the network between the hosts down at `--at`.
    #[arg(long)]
    pub cut: bool,
    /// SIGKILL the simulation host at `--at`.
    #[arg(long)]
    pub kill_host: bool,
    /// Seconds after the agents start when the faults happen.
    #[arg(long, default_value_t = 3.0)]
    pub at: f64,
    /// The same processes on one host, without namespaces or links (the agents reach the host's
    /// topics in its own shared memory): the figure to set beside the two hosts'.
    #[arg(long)]
    pub same_host: bool,
    /// Seconds after which a demo still running counts as hung: everything is stopped.
    #[arg(long, default_value_t = 600)]
    pub give_up_after: u64,
    /// The `sim-host` binary (default: beside this program).
    #[arg(long, value_name = "FILE")]
    pub sim_host: Option<PathBuf>,
    /// The `sim-link` binary (default: beside this program).
    #[arg(long, value_name = "FILE")]
    pub sim_link: Option<PathBuf>,
}

/// What the demo was told that cannot be.
#[derive(Debug, thiserror::Error)]
pub enum OptionsError {
    /// `--neighbours peer` in lockstep.
    #[error("--neighbours peer needs --mode realtime")]
    PeerNeedsRealtime,
    /// A realtime flag in lockstep.
    #[error("{0} needs --mode realtime")]
    RealtimeOnly(&'static str),
    /// A fault of the link or the host on one host.
    #[error("{0} needs two hosts (not --same-host)")]
    NeedsTwoHosts(&'static str),
    /// Not a time.
    #[error("--at {0}: seconds, 0 or more")]
    At(f64),
    /// The scenario file.
    #[error("--scenario {}", path.display())]
    Scenario {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        cause: std::io::Error,
    },
    /// A folder that is not the demo's.
    #[error("--out {}: holds `{entry}`, not a multihost-demo folder (run/, logs/, in-process/)", path.display())]
    NotDemoFolder {
        /// The folder.
        path: PathBuf,
        /// What it holds.
        entry: String,
    },
    /// A binary that is not there.
    #[error("{flag} {}: no such program (cargo build --release -p sim-host -p multihost)", path.display())]
    Program {
        /// `--sim-host` or `--sim-link`.
        flag: &'static str,
        /// Where it was looked for.
        path: PathBuf,
    },
}

/// The demo's programs and the settled options.
#[derive(Debug)]
pub(super) struct Plan {
    pub(super) sim_host: PathBuf,
    pub(super) sim_link: Option<PathBuf>,
    pub(super) scenario: Option<PathBuf>,
    pub(super) at: Duration,
    /// A fault that silences the host for host B's agents.
    pub(super) silences: bool,
}

impl DemoArgs {
    /// The options checked, the programs found.
    pub(super) fn plan(&self) -> Result<Plan, OptionsError> {
        let realtime = self.mode == HilMode::Realtime;
        if self.neighbours == Some(Neighbours::Peer) && !realtime {
            return Err(OptionsError::PeerNeedsRealtime);
        }
        for (flag, given) in [
            ("--rate", self.rate.is_some()),
            ("--trigger", self.trigger.is_some()),
            ("--neighbours", self.neighbours.is_some()),
        ] {
            if given && !realtime {
                return Err(OptionsError::RealtimeOnly(flag));
            }
        }
        if self.same_host {
            for (flag, given) in [
                ("--cut", self.cut),
                ("--kill-link", self.kill_link),
                ("--kill-host", self.kill_host),
            ] {
                if given {
                    return Err(OptionsError::NeedsTwoHosts(flag));
                }
            }
        }
        if let Ok(entries) = std::fs::read_dir(&self.out) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if ![RUN, LOGS, IN_PROCESS].contains(&name.as_str()) {
                    return Err(OptionsError::NotDemoFolder {
                        path: self.out.clone(),
                        entry: name,
                    });
                }
            }
        }
        let at = Duration::try_from_secs_f64(self.at).map_err(|_| OptionsError::At(self.at))?;
        let scenario = self
            .scenario
            .as_ref()
            .map(|p| {
                p.canonicalize().map_err(|cause| OptionsError::Scenario {
                    path: p.clone(),
                    cause,
                })
            })
            .transpose()?;
        let beside = |name: &str| {
            std::env::current_exe()
                .map(|e| e.with_file_name(name))
                .unwrap_or_else(|_| PathBuf::from(name))
        };
        let program = |flag, given: &Option<PathBuf>, name| {
            let path = given.clone().unwrap_or_else(|| beside(name));
            if path.is_file() {
                Ok(path)
            } else {
                Err(OptionsError::Program { flag, path })
            }
        };
        let sim_host = program("--sim-host", &self.sim_host, "sim-host")?;
        let sim_link = if self.same_host {
            None
        } else {
            Some(program("--sim-link", &self.sim_link, "sim-link")?)
        };
        Ok(Plan {
            sim_host,
            sim_link,
            scenario,
            at,
            silences: self.kill_link || self.cut || self.kill_host,
        })
    }

    /// The run's flags common to the host and the in-process reference.
    pub(super) fn run_flags(&self, plan: &Plan) -> Vec<OsString> {
        let mut a: Vec<OsString> = Vec::new();
        if let Some(s) = &plan.scenario {
            a.extend(["--scenario".into(), s.into()]);
        }
        if let Some(d) = self.duration {
            a.extend(["--duration".into(), d.to_string().into()]);
        }
        a.push("--no-figures".into());
        a
    }

    /// The simulation host's command line.
    pub(super) fn host_flags(&self, plan: &Plan, run: &str, commands: &Path) -> Vec<OsString> {
        let token = {
            use std::hash::{BuildHasher, Hasher};
            std::collections::hash_map::RandomState::new()
                .build_hasher()
                .finish()
        };
        let mut a: Vec<OsString> = [
            "run",
            "--mode",
            &settings::flag_value(&self.mode),
            "--remote",
            &self.remote,
            "--run-name",
            run,
            "--token",
            &token.to_string(),
            "--agent-commands",
        ]
        .into_iter()
        .map(OsString::from)
        .collect();
        a.push(commands.into());
        if let Some(t) = self.trigger {
            a.extend(["--trigger".into(), settings::flag_value(&t).into()]);
        }
        if let Some(n) = self.neighbours {
            a.extend(["--neighbours".into(), settings::flag_value(&n).into()]);
        }
        if let Some(r) = self.rate {
            a.extend(["--rate".into(), r.to_string().into()]);
        }
        a.extend(self.run_flags(plan));
        a.extend(["--out".into(), self.out.join(RUN).into()]);
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `multihost-demo args`, with programs that exist.
    fn parse(args: &[&str]) -> DemoArgs {
        let programs = ["--sim-host", "/bin/sh", "--sim-link", "/bin/sh"];
        let line = ["multihost-demo"].iter().chain(args).chain(&programs);
        DemoArgs::parse_from(line)
    }

    #[test]
    fn options_that_cannot_be_are_refused_by_name() {
        let refused = |args: &[&str]| parse(args).plan().err().map(|e| e.to_string());
        assert_eq!(
            refused(&["--neighbours", "peer"]).as_deref(),
            Some("--neighbours peer needs --mode realtime")
        );
        for flag in [
            ["--rate", "100"],
            ["--trigger", "event"],
            ["--neighbours", "host"],
        ] {
            assert!(
                matches!(parse(&flag).plan(), Err(OptionsError::RealtimeOnly(f)) if f == flag[0]),
                "{flag:?}"
            );
        }
        for flag in ["--cut", "--kill-link", "--kill-host"] {
            assert!(
                matches!(parse(&["--same-host", flag]).plan(), Err(OptionsError::NeedsTwoHosts(f)) if f == flag),
                "{flag}"
            );
        }
        assert!(matches!(
            parse(&["--at=-1"]).plan(),
            Err(OptionsError::At(_))
        ));
        assert!(matches!(
            parse(&["--scenario", "/no/such/scenario.toml"]).plan(),
            Err(OptionsError::Scenario { .. })
        ));
        let missing = DemoArgs::parse_from(["multihost-demo", "--sim-host", "/no/sim-host"]).plan();
        assert!(
            matches!(&missing, Err(OptionsError::Program { flag: "--sim-host", path }) if path == Path::new("/no/sim-host")),
            "{missing:?}"
        );
        // Realtime takes them all; on one host no link is looked for.
        let rt = parse(&[
            "--mode",
            "realtime",
            "--rate",
            "100",
            "--trigger",
            "event",
            "--neighbours",
            "peer",
        ]);
        assert!(rt.plan().is_ok());
        let one = DemoArgs::parse_from([
            "multihost-demo",
            "--same-host",
            "--sim-host",
            "/bin/sh",
            "--sim-link",
            "/no",
        ]);
        assert!(one.plan().is_ok_and(|p| p.sim_link.is_none()));
    }

    #[test]
    fn a_folder_that_is_not_the_demos_is_refused() {
        let dir =
            std::env::temp_dir().join(format!("multihost-demo-folder-{}", std::process::id()));
        std::fs::create_dir_all(dir.join(RUN)).unwrap();
        let out = dir.to_str().unwrap();
        assert!(
            parse(&["--out", out]).plan().is_ok(),
            "its own folders are the demo's"
        );
        std::fs::write(dir.join("thesis.tex"), "").unwrap();
        let e = parse(&["--out", out]).plan();
        assert!(
            matches!(&e, Err(OptionsError::NotDemoFolder { entry, .. }) if entry == "thesis.tex"),
            "{e:?}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn the_host_is_told_the_run_its_folder_and_only_the_realtime_flags_given() {
        let flags = |args: &[&str]| {
            let a = parse(args);
            let plan = a.plan().unwrap();
            a.host_flags(&plan, "mh-1", Path::new("/w/agents"))
                .into_iter()
                .map(|f| f.into_string().unwrap())
                .collect::<Vec<_>>()
        };
        let after = |all: &[String], flag: &str| {
            all.iter()
                .position(|f| f == flag)
                .map(|i| all[i + 1].clone())
        };
        let lockstep = flags(&["--out", "/d", "--duration", "2"]);
        assert_eq!(lockstep[0], "run");
        assert_eq!(after(&lockstep, "--mode").as_deref(), Some("lockstep"));
        assert_eq!(after(&lockstep, "--run-name").as_deref(), Some("mh-1"));
        assert_eq!(
            after(&lockstep, "--agent-commands").as_deref(),
            Some("/w/agents")
        );
        assert_eq!(after(&lockstep, "--out").as_deref(), Some("/d/run"));
        assert_eq!(after(&lockstep, "--duration").as_deref(), Some("2"));
        assert!(after(&lockstep, "--trigger").is_none());
        let rt = flags(&[
            "--mode",
            "realtime",
            "--trigger",
            "event",
            "--neighbours",
            "peer",
            "--rate",
            "250",
        ]);
        assert_eq!(after(&rt, "--mode").as_deref(), Some("realtime"));
        assert_eq!(after(&rt, "--trigger").as_deref(), Some("event"));
        assert_eq!(after(&rt, "--neighbours").as_deref(), Some("peer"));
        assert_eq!(after(&rt, "--rate").as_deref(), Some("250"));
    }
}
