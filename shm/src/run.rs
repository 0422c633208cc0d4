//! A run on iceoryx2: its names and configuration (a per-run prefix, so two runs on one machine
//! never cross), one node per process, what a run may take of `/dev/shm` and how it is cleaned
//! up, and how a process waits for the services its host makes.

use crate::error::{ConfigError, LinkError, NoHost, NodeError};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use shared::{AgentId, AgentInput, AgentOutput};

/// Host → agent, once per tick.
pub type Input = AgentInput<f64>;
/// Agent → host, once per tick.
pub type Output = AgentOutput<f64>;
/// The service type: inter-process shared memory.
pub type Ipc = ipc::Service;

/// Name of the host's node; agents watch it to notice a dead host.
pub const HOST_NODE: &str = "host";

/// Name of agent `id`'s node; its services are named under it (`agent3/input`, …).
pub fn agent_node(id: AgentId) -> String {
    format!("agent{id}")
}

/// Most agents in a HIL run (one process each).
pub const MAX_AGENTS: usize = 64;

/// The prefix of every file this user's runs create in `/dev/shm`.
pub fn user_prefix() -> String {
    format!("tsc_{}_", nix::unistd::getuid())
}

/// The prefix of every file run `run` creates (iceoryx2's `global.prefix`): the user's, then the
/// run's name, so that two users' runs of one name never meet.
pub fn run_prefix(run: &str) -> String {
    format!("{}{run}_", user_prefix())
}

/// The run whose files carry `file_name` (in `/dev/shm`), if it is one of this user's.
pub fn run_of(file_name: &str) -> Option<&str> {
    let rest = file_name.strip_prefix(&user_prefix())?;
    rest.split_once('_').map(|(run, _)| run)
}

/// The iceoryx2 configuration of run `run`: every file the run creates in `/dev/shm` starts
/// with `tsc_<uid>_<run>_`, and its node and service directories are in the user's private
/// folder ([`crate::private`]). `run` may hold letters, digits, `-` and `.`.
pub fn config(run: &str) -> Result<Config, LinkError> {
    let failed = |cause| LinkError::Config {
        run: run.to_owned(),
        cause,
    };
    let mut c = Config::default();
    c.global.prefix =
        FileName::new(run_prefix(run).as_bytes()).map_err(|e| failed(ConfigError::Prefix(e)))?;
    // iceoryx2's node and service directories live in the user's private folder (0700), not in
    // the machine-wide /tmp/iceoryx2 that the first user to run would own.
    let folder = crate::private::folder();
    crate::private::ensure(&folder).map_err(|e| failed(ConfigError::Private(e)))?;
    let root = format!("{}/iceoryx2/", folder.display());
    let path = Path::new(root.as_bytes()).map_err(|cause| {
        failed(ConfigError::Root {
            path: root.clone(),
            cause,
        })
    })?;
    c.global.set_root_path(&path);
    Ok(c)
}

/// A node named `name` under `config`. iceoryx2's signal handlers are disabled: the host
/// handles Ctrl-C itself, and agents stop on the host's word or death.
pub fn node(config: &Config, name: &str) -> Result<Node<Ipc>, LinkError> {
    let failed = |cause| LinkError::Node {
        name: name.to_owned(),
        cause,
    };
    let node_name = NodeName::new(name).map_err(|e| failed(NodeError::Name(e)))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| failed(NodeError::Create(e)))
}

/// Removes the resources of dead nodes of this run (a killed agent or host); how many.
pub fn clean_dead_nodes(config: &Config) -> usize {
    let mut cleaned = 0;
    let _ = Node::<Ipc>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// The last one out cleans up: when no process of run `run` is left (the caller has left it),
/// removes its dead nodes' resources, its files in `/dev/shm` and its lock files, holding the
/// run so that none joins meanwhile. Returns the `/dev/shm` files removed, `None` while a
/// process of the run is alive.
pub fn remove_if_vacant(config: &Config, run: &str) -> Option<usize> {
    let vacant = crate::private::vacant(&crate::private::folder(), run).ok()??;
    clean_dead_nodes(config);
    let removed = remove_run_files(config, run);
    vacant.forget();
    Some(removed)
}

/// Removes what the run left in `/dev/shm` once every process of it is gone. iceoryx2 frees
/// each node's and service's resources when they drop, but keeps one 16-byte global
/// management segment per prefix by design; with a prefix per run it would pile up. Returns
/// the files removed. Does nothing while any node of the run is alive.
pub fn remove_run_files(config: &Config, run: &str) -> usize {
    let mut any_alive = false;
    let _ = Node::<Ipc>::list(config, |state| {
        any_alive |= matches!(state, NodeState::Alive(_));
        CallbackProgression::Continue
    });
    if any_alive {
        return 0;
    }
    let prefix = run_prefix(run);
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    dir.flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

/// Where iceoryx2 keeps a run's shared memory.
pub const SHM: &str = "/dev/shm";

/// What one run takes in [`SHM`] besides its agents', bytes: its management segments and the
/// host's services (measured: 224 KiB for the paper's six agents, 51 files; this bound has
/// room for topics and peer services).
const SHM_BASE: u64 = 128 << 10;
/// What each agent adds, bytes.
pub const SHM_PER_AGENT: u64 = 64 << 10;

/// The space in [`SHM`] a run of `agents` agents needs (its host's part and its agents').
pub fn shm_needed(agents: usize) -> u64 {
    SHM_BASE + SHM_PER_AGENT * agents as u64
}

/// [`SHM`] has too little room: a process that touched a page of a file it could not back
/// would die of SIGBUS, naming nothing.
#[derive(Debug, thiserror::Error)]
#[error("{SHM} has {free} bytes free, the run needs about {needed}: free some (`df {SHM}`; stale `tsc_*` files of dead runs go with the next run of this user) or give the tmpfs more room")]
pub struct ShmFull {
    /// Bytes free for this user.
    pub free: u64,
    /// Bytes needed.
    pub needed: u64,
}

/// Checks before anything of the run is made that [`SHM`] has `needed` bytes free.
pub fn check_shm_space(needed: u64) -> Result<(), ShmFull> {
    // Where /dev/shm cannot be looked at, iceoryx2's own error will say so.
    let Ok(st) = nix::sys::statvfs::statvfs(SHM) else {
        return Ok(());
    };
    let free = st.blocks_available().saturating_mul(st.fragment_size());
    if free < needed {
        return Err(ShmFull { free, needed });
    }
    Ok(())
}

/// A file of the run that another user owns (planted before the run started).
#[derive(Debug, thiserror::Error)]
#[error("{}: a file of this run belongs to another user (uid {owner}); refusing to use it", path.display())]
pub struct ForeignFile {
    /// The file.
    pub path: std::path::PathBuf,
    /// Its owner.
    pub owner: u32,
}

/// Makes every `/dev/shm` file of run `run` private (0600): iceoryx2 0.10 creates its global
/// management segment world-writable, which would let another local user break the run. A file
/// of the run owned by someone else is refused.
pub fn make_run_files_private(run: &str) -> Result<usize, ForeignFile> {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let prefix = run_prefix(run);
    let me = nix::unistd::getuid().as_raw();
    let mut changed = 0;
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return Ok(0);
    };
    for e in dir.flatten() {
        if !e.file_name().to_string_lossy().starts_with(&prefix) {
            continue;
        }
        let path = e.path();
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if meta.uid() != me {
            return Err(ForeignFile {
                path,
                owner: meta.uid(),
            });
        }
        if meta.is_file() && meta.permissions().mode() & 0o077 != 0 {
            let _ = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600));
            changed += 1;
        }
    }
    Ok(changed)
}

/// Whether a live node named `name` exists in this run.
pub fn node_alive(config: &Config, name: &str) -> bool {
    let mut alive = false;
    let _ = Node::<Ipc>::list(config, |state| {
        if let NodeState::Alive(view) = &state {
            if view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == name)
            {
                alive = true;
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    alive
}

/// How long an agent started before its host waits for the host's boards to appear.
pub const HOST_WAIT: std::time::Duration = std::time::Duration::from_secs(30);

/// How long a host waits for agents started by hand, and so how long an agent on topics waits
/// for its first input after it announced itself (its host starts the run only once every
/// agent is there).
pub const ATTACH_WAIT: std::time::Duration = std::time::Duration::from_secs(600);

/// How long a board may look corrupted before it is: its maker needs µs between the two
/// steps, a VM pause can stretch that to a few hundred ms.
pub const SETTLE: std::time::Duration = std::time::Duration::from_secs(1);

/// What `open` finds, once it finds it (it answers `None` until the host, or the link
/// mirroring the host's services, made it), by `until`. A board still being made
/// ([`LinkError::settling`]) is looked at again for up to [`SETTLE`].
pub fn await_open<T>(
    run: &str,
    id: AgentId,
    until: std::time::Instant,
    mut open: impl FnMut() -> Result<Option<T>, LinkError>,
) -> Result<T, LinkError> {
    let mut settling_since = None;
    loop {
        match open() {
            Ok(Some(found)) => return Ok(found),
            Ok(None) => settling_since = None,
            Err(e) if e.settling() => {
                let since = *settling_since.get_or_insert_with(std::time::Instant::now);
                if since.elapsed() > SETTLE {
                    return Err(e);
                }
            }
            Err(e) => return Err(e),
        }
        if std::time::Instant::now() > until {
            return Err(LinkError::NoHost {
                run: run.to_owned(),
                agent: id,
                cause: NoHost { waited: HOST_WAIT },
            });
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shared_memory_a_run_needs_grows_with_its_agents_and_is_checked() {
        assert!(shm_needed(6) >= 224 << 10, "the paper's run, measured");
        assert_eq!(shm_needed(7) - shm_needed(6), SHM_PER_AGENT);
        assert!(check_shm_space(0).is_ok());
        let e = check_shm_space(u64::MAX).unwrap_err();
        assert_eq!(e.needed, u64::MAX);
        assert!(e.to_string().starts_with("/dev/shm has "), "{e}");
    }
}
