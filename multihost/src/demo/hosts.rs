//! The two test hosts (`scripts/netns.sh`, carried in the binary) or the one, and every
//! process the demo starts on them; dropping [`Hosts`] kills what is left and removes the
//! namespaces and the private folders.

use super::{DemoError, Where};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

/// The namespace plumbing, carried in the binary so that it runs wherever the binary is.
const NETNS: &str = include_str!("../../../scripts/netns.sh");

/// `netns.sh up`'s exit code where namespaces cannot be made.
const NO_NAMESPACES: i32 = 77;

/// One of the two hosts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Side {
    A,
    B,
}

impl Side {
    fn name(self) -> &'static str {
        match self {
            Self::A => "A",
            Self::B => "B",
        }
    }
}

/// The test hosts and every process the demo started on them; dropping it kills what is left,
/// removes the namespaces and the private folders.
pub(super) struct Hosts {
    /// The demo's name in this machine's namespaces and its run's (`mh-ID`).
    pub(super) id: String,
    /// `netns.sh`'s tag (the id); `None` on one host.
    pub(super) tag: Option<String>,
    /// The private folders and the agent commands (removed).
    pub(super) work: PathBuf,
    /// Every process's output.
    pub(super) logs: PathBuf,
    pub(super) host: Option<Child>,
    pub(super) link_a: Option<Child>,
    pub(super) link_b: Option<Child>,
    /// Host B's agents, by number.
    pub(super) agents: Vec<(u32, Child)>,
}

impl Hosts {
    /// The private folders, and the two hosts unless `same_host`.
    pub(super) fn make(same_host: bool, logs: PathBuf) -> Result<Self, DemoError> {
        static DEMOS: AtomicU32 = AtomicU32::new(0);
        // Short: the veth's name (`tvA` and it) must fit in 15 bytes.
        let id = format!(
            "{}x{}",
            std::process::id(),
            DEMOS.fetch_add(1, Ordering::Relaxed)
        );
        let mut hosts = Self {
            work: std::env::temp_dir().join(format!("multihost-{id}")),
            id,
            tag: None,
            logs,
            host: None,
            link_a: None,
            link_b: None,
            agents: Vec::new(),
        };
        for side in [Side::A, Side::B] {
            let xdg = hosts.xdg(side);
            make_private(&xdg)?;
        }
        if !same_host {
            let o = netns(&["up", &hosts.id]).map_err(|cause| DemoError::Spawn {
                what: "bash (netns.sh up)".into(),
                cause,
            })?;
            // Whatever `up` made before it failed goes with `down`.
            hosts.tag = Some(hosts.id.clone());
            let stderr = String::from_utf8_lossy(&o.stderr).trim().to_owned();
            match o.status.code() {
                Some(0) => {}
                Some(NO_NAMESPACES) => return Err(DemoError::NoNamespaces(stderr)),
                _ => {
                    return Err(DemoError::Plumbing {
                        step: "up",
                        status: o.status,
                        stderr,
                    })
                }
            }
        }
        Ok(hosts)
    }

    fn xdg(&self, side: Side) -> PathBuf {
        self.work.join(side.name()).join("xdg")
    }

    pub(super) fn where_(&self) -> Where {
        match self.tag {
            Some(_) => Where::TwoHosts,
            None => Where::OneHost,
        }
    }

    /// `program args` on `side` (on one host: here, in host A's private folder), its output to
    /// `logs/log`.
    pub(super) fn spawn(
        &self,
        side: Side,
        program: &Path,
        args: &[OsString],
        log: &str,
    ) -> Result<Child, DemoError> {
        let (mut c, side) = match &self.tag {
            Some(tag) => {
                let mut c = Command::new("bash");
                c.args(["-c", NETNS, "netns.sh", "exec", tag, side.name()])
                    .arg(program);
                (c, side)
            }
            None => (Command::new(program), Side::A),
        };
        let (file, err) = super::files::output_to(&self.logs.join(log))?;
        c.args(args)
            .env("XDG_RUNTIME_DIR", self.xdg(side))
            .stdin(Stdio::null())
            .stdout(file)
            .stderr(err)
            .spawn()
            .map_err(|cause| DemoError::Spawn {
                what: format!("{} on host {}", program.display(), side.name()),
                cause,
            })
    }

    /// Takes the network between the hosts down.
    pub(super) fn cut(&self) -> Result<(), DemoError> {
        let Some(tag) = &self.tag else { return Ok(()) };
        let o = netns(&["cut", tag]).map_err(|cause| DemoError::Spawn {
            what: "bash (netns.sh cut)".into(),
            cause,
        })?;
        if o.status.success() {
            Ok(())
        } else {
            Err(DemoError::Plumbing {
                step: "cut",
                status: o.status,
                stderr: String::from_utf8_lossy(&o.stderr).trim().to_owned(),
            })
        }
    }

    /// The host's exit status once it has ended.
    pub(super) fn host_ended(&mut self) -> Result<Option<ExitStatus>, DemoError> {
        match &mut self.host {
            Some(h) => h.try_wait().map_err(|cause| DemoError::Spawn {
                what: "the simulation host (waiting for it)".into(),
                cause,
            }),
            None => Ok(None),
        }
    }

    /// Host B's agents still running.
    pub(super) fn running_agents(&mut self) -> Vec<u32> {
        self.agents
            .iter_mut()
            .filter_map(|(n, c)| matches!(c.try_wait(), Ok(None)).then_some(*n))
            .collect()
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        let children = self
            .host
            .iter_mut()
            .chain(self.link_a.iter_mut())
            .chain(self.link_b.iter_mut())
            .chain(self.agents.iter_mut().map(|(_, c)| c));
        for c in children {
            let _ = c.kill();
            let _ = c.wait();
        }
        // What the processes started themselves (the host's own agents) goes with the hosts.
        if let Some(tag) = &self.tag {
            match netns(&["down", tag]) {
                Ok(o) if o.status.success() => {}
                Ok(o) => log::warn!(
                    "netns.sh down {tag}: {}: {}",
                    o.status,
                    String::from_utf8_lossy(&o.stderr).trim()
                ),
                Err(e) => log::warn!("netns.sh down {tag}: {e}"),
            }
        }
        let _ = std::fs::remove_dir_all(&self.work);
    }
}

/// `netns.sh args`, waited for.
fn netns(args: &[&str]) -> std::io::Result<std::process::Output> {
    Command::new("bash")
        .args(["-c", NETNS, "netns.sh"])
        .args(args)
        .stdin(Stdio::null())
        .output()
}

/// `dir`, made and readable by this user only (iceoryx2's private folder).
fn make_private(dir: &Path) -> Result<(), DemoError> {
    use std::os::unix::fs::DirBuilderExt;
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(|cause| DemoError::Io {
            path: dir.to_path_buf(),
            cause,
        })
}
