//! What a user asks of a HIL run, and the rules between its parts, in one place: the binary turns
//! its flags into a [`Request`] (each optional setting as given, `None` when not), and
//! [`Request::validate`] answers the settled values or the first rule the request breaks
//! ([`RuleError`], which names the flag). Nothing here does I/O; the rules are tested alone.

use crate::host::CONNECT_SPAWNED;
use crate::link::REMOTE_HOST_SILENCE;
use settings::{HilMode, Neighbours, Trigger, Wait};
use shared::AgentId;
use shm::wake::Cores;
use std::time::Duration;

/// Lockstep: how long the host waits for an answer by default.
pub const DEFAULT_AGENT_TIMEOUT: Duration = Duration::from_millis(1000);
/// Lockstep: the answer time-outs accepted, ms.
pub const AGENT_TIMEOUT_MS: std::ops::RangeInclusive<u64> = 10..=600_000;
/// Realtime: consecutive late ticks before an agent is lost, by default.
pub const DEFAULT_LOST_AFTER: u32 = 100;
/// Realtime: the counts of late ticks accepted.
pub const LOST_AFTER: std::ops::RangeInclusive<u32> = 1..=1_000_000;

/// A HIL run as asked for.
#[derive(Clone, Debug, PartialEq)]
pub struct Request {
    /// Lockstep or realtime.
    pub mode: HilMode,
    /// The scenario's agents.
    pub agents: usize,
    /// Agents started by hand (`--attach`).
    pub attach: bool,
    /// Restart lost agents (`--restart-faulted`).
    pub restart_faulted: bool,
    /// SCHED_FIFO and pinning (`--rt`).
    pub rt: bool,
    /// `--agent-timeout-ms`.
    pub agent_timeout_ms: Option<u64>,
    /// `--lost-after`.
    pub lost_after: Option<u32>,
    /// Whether `--rate` was given.
    pub rate: bool,
    /// `--wait`.
    pub wait: Option<Wait>,
    /// `--trigger`.
    pub trigger: Option<Trigger>,
    /// `--neighbours`.
    pub neighbours: Option<Neighbours>,
    /// The agents under QEMU (`--firmware`).
    pub firmware: Vec<AgentId>,
    /// The agents on boards (`--firmware-serial`).
    pub firmware_serial: Vec<AgentId>,
    /// Whether `--firmware-image` was given.
    pub firmware_image: bool,
    /// Whether `--firmware-board` was given.
    pub firmware_board: bool,
    /// The agents on other hosts (`--remote`).
    pub remote: Vec<AgentId>,
}

/// What a valid request settles to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Settled {
    /// How the processes wait (event whenever an agent is remote).
    pub wait: Wait,
    /// What makes a realtime agent step.
    pub trigger: Trigger,
    /// Who carries the neighbour samples.
    pub neighbours: Neighbours,
    /// Lockstep: how long the host waits for an answer.
    pub timeout: Duration,
    /// Realtime: consecutive late ticks before an agent is lost.
    pub lost_after: u32,
}

/// A rule a request breaks; its text starts with the flag to change.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RuleError {
    /// A realtime-only flag in lockstep.
    #[error("{flag}: only applies to --mode realtime")]
    RealtimeOnly {
        /// The flag.
        flag: &'static str,
    },
    /// Peer-to-peer neighbour data in lockstep.
    #[error("--neighbours: peer applies to --mode realtime only: in lockstep the host carries the samples, so the run is exact")]
    PeerInLockstep,
    /// A lockstep-only flag in realtime.
    #[error("--agent-timeout-ms: only applies to --mode lockstep")]
    LockstepOnly,
    /// Firmware in realtime.
    #[error("{flag}: runs in lockstep only: the serial link takes about 3 ms per tick under QEMU, longer than the period (docs/PORTING.md)")]
    FirmwareInRealtime {
        /// `--firmware` or `--firmware-serial`.
        flag: &'static str,
    },
    /// Restarts of agents started by hand.
    #[error("--restart-faulted: cannot restart agents started by hand (--attach)")]
    RestartAttached,
    /// Restarts with peer-to-peer neighbour data.
    #[error("--restart-faulted: cannot be used with --neighbours peer: a restarted agent would have none of its neighbours' samples from before it started (up to the largest delay)")]
    RestartPeer,
    /// QEMU firmware with agents started by hand.
    #[error("--firmware: boots QEMU from the agent processes the host spawns, not with --attach")]
    QemuAttached,
    /// Board firmware with agents started by hand.
    #[error(
        "--firmware-serial: is opened by the agent processes the host spawns, not with --attach"
    )]
    SerialAttached,
    /// An image without agents to boot it.
    #[error("--firmware-image: only applies with --firmware AGENTS")]
    ImageWithoutFirmware,
    /// A board without agents to boot on it.
    #[error("--firmware-board: only applies with --firmware AGENTS")]
    BoardWithoutFirmware,
    /// More agents than processes a run may have.
    #[error("--mode: {agents} agents: the HIL modes run one process per agent, at most {max}; use --mode in-process", max = shm::MAX_AGENTS)]
    TooManyAgents {
        /// The scenario's agents.
        agents: usize,
    },
    /// An agent both remote and firmware.
    #[error("--remote: agent {agent} is also under --firmware, which the host's own agent processes boot")]
    RemoteFirmware {
        /// The agent.
        agent: AgentId,
    },
    /// A wait that cannot cross hosts.
    #[error("--wait: remote agents are woken by iceoryx2 events, which the link relays: use --wait event (the default with --remote)")]
    RemoteWait,
    /// SCHED_FIFO spinners sharing CPUs.
    #[error("--wait: busy with --rt: {processes} processes on {cpus} CPUs; SCHED_FIFO spinners that share a CPU never let each other run (the agents would be lost at once): use --wait spin-then-wait or event, or run without --rt")]
    BusyRt {
        /// The run's processes.
        processes: usize,
        /// The machine's CPUs.
        cpus: usize,
    },
    /// Restarts with remote agents.
    #[error("--restart-faulted: cannot be used with --remote: a restart holds the run for up to {CONNECT_SPAWNED:?}, which remote agents take for a host that is gone")]
    RestartRemote,
    /// A time-out remote agents would take for a dead host.
    #[error("--agent-timeout-ms: with --remote it must stay below {REMOTE_HOST_SILENCE:?}: a remote agent takes that much silence for a host that is gone")]
    RemoteTimeout,
    /// A time-out out of range.
    #[error("--agent-timeout-ms: must lie in {}..={}, got {got}", AGENT_TIMEOUT_MS.start(), AGENT_TIMEOUT_MS.end())]
    TimeoutRange {
        /// What was given.
        got: u64,
    },
    /// A late-tick count out of range.
    #[error("--lost-after: must lie in {}..={}, got {got}", LOST_AFTER.start(), LOST_AFTER.end())]
    LostAfterRange {
        /// What was given.
        got: u32,
    },
}

impl Request {
    /// The settled values, or the first rule broken (in the order written here: the mode's own
    /// flags, then the combinations, then the ranges).
    pub fn validate(&self) -> Result<Settled, RuleError> {
        self.mode_flags()?;
        self.combinations()?;
        if self.agents > shm::MAX_AGENTS {
            return Err(RuleError::TooManyAgents {
                agents: self.agents,
            });
        }
        let timeout_ms = self
            .agent_timeout_ms
            .unwrap_or(DEFAULT_AGENT_TIMEOUT.as_millis() as u64);
        if !AGENT_TIMEOUT_MS.contains(&timeout_ms) {
            return Err(RuleError::TimeoutRange { got: timeout_ms });
        }
        let lost_after = self.lost_after.unwrap_or(DEFAULT_LOST_AFTER);
        if !LOST_AFTER.contains(&lost_after) {
            return Err(RuleError::LostAfterRange { got: lost_after });
        }
        let wait = self.wait()?;
        let cores = Cores::for_run(self.agents);
        if self.rt && wait == Wait::Busy && cores.oversubscribed() {
            return Err(RuleError::BusyRt {
                processes: cores.processes,
                cpus: cores.available,
            });
        }
        let timeout = Duration::from_millis(timeout_ms);
        if !self.remote.is_empty() {
            if self.restart_faulted {
                return Err(RuleError::RestartRemote);
            }
            if timeout >= REMOTE_HOST_SILENCE {
                return Err(RuleError::RemoteTimeout);
            }
        }
        Ok(Settled {
            wait,
            trigger: self.trigger.unwrap_or_default(),
            neighbours: self.neighbours.unwrap_or_default(),
            timeout,
            lost_after,
        })
    }

    /// Flags of the other mode are refused, not ignored.
    fn mode_flags(&self) -> Result<(), RuleError> {
        match self.mode {
            HilMode::Lockstep => {
                let given = [
                    ("--rate", self.rate),
                    ("--lost-after", self.lost_after.is_some()),
                    ("--trigger", self.trigger.is_some()),
                ];
                if let Some((flag, _)) = given.into_iter().find(|(_, g)| *g) {
                    return Err(RuleError::RealtimeOnly { flag });
                }
                if self.neighbours == Some(Neighbours::Peer) {
                    return Err(RuleError::PeerInLockstep);
                }
            }
            HilMode::Realtime => {
                if self.agent_timeout_ms.is_some() {
                    return Err(RuleError::LockstepOnly);
                }
                if !self.firmware.is_empty() {
                    return Err(RuleError::FirmwareInRealtime { flag: "--firmware" });
                }
                if !self.firmware_serial.is_empty() {
                    return Err(RuleError::FirmwareInRealtime {
                        flag: "--firmware-serial",
                    });
                }
            }
        }
        Ok(())
    }

    /// Settings that cannot act together.
    fn combinations(&self) -> Result<(), RuleError> {
        let peer = self.neighbours == Some(Neighbours::Peer);
        let broken = [
            (
                self.attach && self.restart_faulted,
                RuleError::RestartAttached,
            ),
            (self.restart_faulted && peer, RuleError::RestartPeer),
            (
                self.attach && !self.firmware.is_empty(),
                RuleError::QemuAttached,
            ),
            (
                self.attach && !self.firmware_serial.is_empty(),
                RuleError::SerialAttached,
            ),
            (
                self.firmware_image && self.firmware.is_empty(),
                RuleError::ImageWithoutFirmware,
            ),
            (
                self.firmware_board && self.firmware.is_empty(),
                RuleError::BoardWithoutFirmware,
            ),
        ];
        if let Some((_, e)) = broken.into_iter().find(|(b, _)| *b) {
            return Err(e);
        }
        match self
            .remote
            .iter()
            .find(|id| self.firmware.contains(id) || self.firmware_serial.contains(id))
        {
            Some(&agent) => Err(RuleError::RemoteFirmware { agent }),
            None => Ok(()),
        }
    }

    /// Only iceoryx2 events cross hosts (the doorbells are this machine's shared memory).
    fn wait(&self) -> Result<Wait, RuleError> {
        match (self.wait, self.remote.is_empty()) {
            (None, false) => Ok(Wait::Event),
            (Some(w), false) if w != Wait::Event => Err(RuleError::RemoteWait),
            (w, _) => Ok(w.unwrap_or_default()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lockstep() -> Request {
        Request {
            mode: HilMode::Lockstep,
            agents: 6,
            attach: false,
            restart_faulted: false,
            rt: false,
            agent_timeout_ms: None,
            lost_after: None,
            rate: false,
            wait: None,
            trigger: None,
            neighbours: None,
            firmware: Vec::new(),
            firmware_serial: Vec::new(),
            firmware_image: false,
            firmware_board: false,
            remote: Vec::new(),
        }
    }

    fn realtime() -> Request {
        Request {
            mode: HilMode::Realtime,
            ..lockstep()
        }
    }

    fn agent(n: u16) -> AgentId {
        AgentId::new(n).unwrap()
    }

    #[test]
    fn a_plain_request_settles_to_the_defaults() {
        let s = lockstep().validate().unwrap();
        assert_eq!(
            s,
            Settled {
                wait: Wait::default(),
                trigger: Trigger::default(),
                neighbours: Neighbours::Host,
                timeout: DEFAULT_AGENT_TIMEOUT,
                lost_after: DEFAULT_LOST_AFTER,
            }
        );
        assert_eq!(realtime().validate().unwrap(), s);
    }

    #[test]
    fn each_mode_refuses_the_other_modes_flags() {
        for (r, e) in [
            (
                Request {
                    rate: true,
                    ..lockstep()
                },
                RuleError::RealtimeOnly { flag: "--rate" },
            ),
            (
                Request {
                    lost_after: Some(5),
                    ..lockstep()
                },
                RuleError::RealtimeOnly {
                    flag: "--lost-after",
                },
            ),
            (
                Request {
                    trigger: Some(Trigger::Event),
                    ..lockstep()
                },
                RuleError::RealtimeOnly { flag: "--trigger" },
            ),
            (
                Request {
                    neighbours: Some(Neighbours::Peer),
                    ..lockstep()
                },
                RuleError::PeerInLockstep,
            ),
            (
                Request {
                    agent_timeout_ms: Some(50),
                    ..realtime()
                },
                RuleError::LockstepOnly,
            ),
            (
                Request {
                    firmware: vec![agent(1)],
                    ..realtime()
                },
                RuleError::FirmwareInRealtime { flag: "--firmware" },
            ),
            (
                Request {
                    firmware_serial: vec![agent(2)],
                    ..realtime()
                },
                RuleError::FirmwareInRealtime {
                    flag: "--firmware-serial",
                },
            ),
        ] {
            assert_eq!(r.validate(), Err(e), "{r:?}");
        }
        // The same flags in their own mode are taken.
        assert!(Request {
            rate: true,
            lost_after: Some(5),
            ..realtime()
        }
        .validate()
        .is_ok());
        assert!(Request {
            agent_timeout_ms: Some(50),
            firmware: vec![agent(1)],
            ..lockstep()
        }
        .validate()
        .is_ok());
    }

    #[test]
    fn settings_that_cannot_act_together_are_refused() {
        let peer = Some(Neighbours::Peer);
        for (r, e) in [
            (
                Request {
                    attach: true,
                    restart_faulted: true,
                    ..lockstep()
                },
                RuleError::RestartAttached,
            ),
            (
                Request {
                    restart_faulted: true,
                    neighbours: peer,
                    ..realtime()
                },
                RuleError::RestartPeer,
            ),
            (
                Request {
                    attach: true,
                    firmware: vec![agent(1)],
                    ..lockstep()
                },
                RuleError::QemuAttached,
            ),
            (
                Request {
                    attach: true,
                    firmware_serial: vec![agent(1)],
                    ..lockstep()
                },
                RuleError::SerialAttached,
            ),
            (
                Request {
                    firmware_image: true,
                    ..lockstep()
                },
                RuleError::ImageWithoutFirmware,
            ),
            (
                Request {
                    firmware_board: true,
                    ..lockstep()
                },
                RuleError::BoardWithoutFirmware,
            ),
            (
                Request {
                    remote: vec![agent(3)],
                    firmware_serial: vec![agent(3)],
                    ..lockstep()
                },
                RuleError::RemoteFirmware { agent: agent(3) },
            ),
            (
                Request {
                    agents: shm::MAX_AGENTS + 1,
                    ..lockstep()
                },
                RuleError::TooManyAgents {
                    agents: shm::MAX_AGENTS + 1,
                },
            ),
            (
                Request {
                    remote: vec![agent(1)],
                    wait: Some(Wait::Futex),
                    ..lockstep()
                },
                RuleError::RemoteWait,
            ),
            (
                Request {
                    remote: vec![agent(1)],
                    restart_faulted: true,
                    ..lockstep()
                },
                RuleError::RestartRemote,
            ),
            (
                Request {
                    remote: vec![agent(1)],
                    agent_timeout_ms: Some(REMOTE_HOST_SILENCE.as_millis() as u64),
                    ..lockstep()
                },
                RuleError::RemoteTimeout,
            ),
            (
                Request {
                    agent_timeout_ms: Some(9),
                    ..lockstep()
                },
                RuleError::TimeoutRange { got: 9 },
            ),
            (
                Request {
                    lost_after: Some(0),
                    ..realtime()
                },
                RuleError::LostAfterRange { got: 0 },
            ),
        ] {
            assert_eq!(r.validate(), Err(e), "{r:?}");
        }
    }

    #[test]
    fn remote_agents_wait_on_events_and_below_the_remote_silence() {
        let r = Request {
            remote: vec![agent(1)],
            agent_timeout_ms: Some(REMOTE_HOST_SILENCE.as_millis() as u64 - 1),
            ..lockstep()
        };
        assert_eq!(r.validate().unwrap().wait, Wait::Event);
        let told = Request {
            wait: Some(Wait::Event),
            ..r.clone()
        };
        assert_eq!(told.validate().unwrap().wait, Wait::Event);
    }

    #[test]
    fn busy_spinners_under_rt_need_a_cpu_each() {
        let r = Request {
            rt: true,
            wait: Some(Wait::Busy),
            ..realtime()
        };
        let cores = Cores::for_run(r.agents);
        match r.validate() {
            Err(RuleError::BusyRt { processes, cpus }) => {
                assert!(cores.oversubscribed());
                assert_eq!((processes, cpus), (cores.processes, cores.available));
            }
            Ok(s) => assert!(!cores.oversubscribed() && s.wait == Wait::Busy),
            Err(e) => panic!("{e}"),
        }
        // One agent and the host fit two CPUs or more.
        let small = Request { agents: 1, ..r };
        assert_eq!(
            small.validate().is_ok(),
            !Cores::for_run(1).oversubscribed()
        );
    }

    #[test]
    fn every_rule_names_its_flag_first() {
        for e in [
            RuleError::RestartRemote,
            RuleError::RemoteTimeout,
            RuleError::TooManyAgents { agents: 65 },
            RuleError::TimeoutRange { got: 1 },
        ] {
            assert!(e.to_string().starts_with("--"), "{e}");
        }
        assert!(RuleError::RestartRemote
            .to_string()
            .contains(&format!("{CONNECT_SPAWNED:?}")));
    }
}
