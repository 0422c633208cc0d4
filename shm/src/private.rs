//! What keeps one user's runs apart from everyone else's: a private folder per user (mode 0700,
//! checked to be the user's own and not a link) holding iceoryx2's root directory and one lock
//! file per run name. The host holds its run's lock (`flock`, taken atomically, released by the
//! kernel when the host dies) for the whole run, so two hosts can never share a run name; every
//! process of a run (host, agents, link) holds a share of it (a second lock file, shared), and a
//! run nobody holds a share of has no live process: its leftovers can be swept.

use nix::fcntl::{Flock, FlockArg};
use std::fs::{DirBuilder, File, OpenOptions};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Why the private folder or a run's lock cannot be had.
#[derive(Debug, thiserror::Error)]
pub enum PrivateError {
    /// The folder exists but is not safe to use.
    #[error("{}: {why}; remove it (it holds only sim-host's run state), or set XDG_RUNTIME_DIR or TMPDIR to a folder of your own", path.display())]
    Unsafe {
        /// The folder.
        path: PathBuf,
        /// What is wrong with it.
        why: &'static str,
    },
    /// The file system refused.
    #[error("{}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        #[source]
        cause: std::io::Error,
    },
    /// Another host holds the run name.
    #[error("another host is running under the run name `{0}`")]
    Taken(String),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> PrivateError + '_ {
    move |cause| PrivateError::Io {
        path: path.to_path_buf(),
        cause,
    }
}

/// The calling user's private folder: `$XDG_RUNTIME_DIR/sim-host/` when the session has a
/// runtime folder of this user's (no other user can create a name inside it first), else
/// `$TMPDIR/sim-host-<uid>/` (`/tmp/sim-host-<uid>/`).
pub fn folder() -> PathBuf {
    let uid = nix::unistd::getuid();
    let runtime = std::env::var_os("XDG_RUNTIME_DIR")
        .map(PathBuf::from)
        .filter(|d| {
            d.is_absolute()
                && std::fs::symlink_metadata(d).is_ok_and(|m| {
                    m.is_dir() && m.uid() == uid.as_raw() && m.permissions().mode() & 0o077 == 0
                })
        });
    match runtime {
        Some(d) => d.join("sim-host"),
        None => std::env::temp_dir().join(format!("sim-host-{uid}")),
    }
}

/// Creates the private folder (0700) or checks the one there: a directory, not a link, owned by
/// this user, closed to everyone else.
pub fn ensure(path: &Path) -> Result<(), PrivateError> {
    match DirBuilder::new().mode(0o700).create(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io(path)(e)),
    }
    let meta = std::fs::symlink_metadata(path).map_err(io(path))?;
    let unsafe_because = |why| PrivateError::Unsafe {
        path: path.to_path_buf(),
        why,
    };
    if !meta.file_type().is_dir() {
        return Err(unsafe_because("not a directory (a link or a file)"));
    }
    if meta.uid() != nix::unistd::getuid().as_raw() {
        return Err(unsafe_because("owned by another user"));
    }
    if meta.permissions().mode() & 0o077 != 0 {
        return Err(unsafe_because("open to other users (mode is not 0700)"));
    }
    Ok(())
}

/// The held lock of one run name.
#[derive(Debug)]
pub struct RunLock {
    _lock: Flock<File>,
}

fn lock_path(folder: &Path, run: &str) -> PathBuf {
    folder.join(format!("{run}.lock"))
}

fn use_path(folder: &Path, run: &str) -> PathBuf {
    folder.join(format!("{run}.use"))
}

/// `how` on the file at `path` (made when missing); `None` when another holder's lock excludes
/// it (only for the non-blocking kinds).
fn flock(path: &Path, how: FlockArg) -> Result<Option<Flock<File>>, PrivateError> {
    // A sweep removes the lock files of dead runs while holding them: a lock taken on a file
    // that is no longer at `path` is no lock (another process could create and take a new
    // one), so it is taken again on the file that is there. Only a sweep removes them, and it
    // holds them for milliseconds: a few tries suffice.
    for _ in 0..8 {
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)
            .map_err(io(path))?;
        let lock = match Flock::lock(file, how) {
            Ok(lock) => lock,
            Err((_, nix::errno::Errno::EWOULDBLOCK)) => return Ok(None),
            Err((_, e)) => return Err(io(path)(e.into())),
        };
        let held = lock.metadata().map_err(io(path))?;
        if std::fs::symlink_metadata(path)
            .is_ok_and(|m| m.ino() == held.ino() && m.dev() == held.dev())
        {
            return Ok(Some(lock));
        }
    }
    Err(io(path)(std::io::Error::other(
        "its lock file kept being replaced",
    )))
}

/// A lock of the user's on something other than a run (an output folder, a run's link):
/// held while it lives; the kernel lets go when the process dies.
#[derive(Debug)]
pub struct Held {
    _lock: Flock<File>,
}

/// Takes the lock `name` of kind `kind` (its own folder inside the user's private folder,
/// apart from the runs' locks, which a sweep of dead runs looks at); [`PrivateError::Taken`]
/// (naming `name`) when another live process holds it.
pub fn hold(kind: &str, name: &str) -> Result<Held, PrivateError> {
    let private = folder();
    ensure(&private)?;
    let dir = private.join(kind);
    ensure(&dir)?;
    flock(
        &dir.join(format!("{name}.lock")),
        FlockArg::LockExclusiveNonblock,
    )?
    .map(|lock| Held { _lock: lock })
    .ok_or_else(|| PrivateError::Taken(name.to_owned()))
}

/// Takes run `run`'s lock in `folder`, atomically; [`PrivateError::Taken`] when a live host has
/// it. The caller is a [`Member`] of the run already.
pub fn lock(folder: &Path, run: &str) -> Result<RunLock, PrivateError> {
    flock(&lock_path(folder, run), FlockArg::LockExclusiveNonblock)?
        .map(|lock| RunLock { _lock: lock })
        .ok_or_else(|| PrivateError::Taken(run.to_owned()))
}

/// An agent's look at its host's run lock, which the host holds while it lives (the kernel lets
/// go when it dies): asked with a non-blocking `flock` on a descriptor opened once, so that
/// asking allocates nothing (listing iceoryx2's nodes allocates thousands of times).
#[derive(Debug)]
pub struct HostWatch {
    /// `None` only for the moment a look borrows it.
    file: Option<File>,
}

/// Watches the host of run `run` in `folder`, whose lock file it has made already.
pub fn watch_host(folder: &Path, run: &str) -> Result<HostWatch, PrivateError> {
    let path = lock_path(folder, run);
    let file = OpenOptions::new()
        .read(true)
        .open(&path)
        .map_err(io(&path))?;
    Ok(HostWatch { file: Some(file) })
}

impl HostWatch {
    /// Whether a host holds the run's lock (a shared lock cannot be had). An error other than
    /// "held" (an interrupted call) counts as alive: the next look, 100 ms later, asks again.
    pub fn host_alive(&mut self) -> bool {
        let Some(file) = self.file.take() else {
            return false;
        };
        match Flock::lock(file, FlockArg::LockSharedNonblock) {
            Err((file, _)) => {
                self.file = Some(file);
                true
            }
            Ok(lock) => {
                if let Ok(file) = lock.unlock() {
                    self.file = Some(file);
                }
                false
            }
        }
    }
}

/// A process's share of a run name: every process of a run (its host, each agent, a link)
/// holds one from before it makes any of the run's files until it is gone (the kernel lets go
/// when it dies), so that a run with a live process is never swept, not even while its agents
/// wait for a host that has not started yet.
#[derive(Debug)]
pub struct Member {
    _share: Flock<File>,
}

/// Joins run `run` in `folder`; waits while a sweep of the name is under way.
pub fn join(folder: &Path, run: &str) -> Result<Member, PrivateError> {
    let path = use_path(folder, run);
    flock(&path, FlockArg::LockShared)?
        .map(|share| Member { _share: share })
        .ok_or_else(|| io(&path)(std::io::Error::from(std::io::ErrorKind::WouldBlock)))
}

/// Run `run` has no live process: it is held, so that none joins, while its leftovers go.
#[derive(Debug)]
pub struct Vacant {
    folder: PathBuf,
    run: String,
    _whole: Flock<File>,
}

/// Run `run` in `folder` if no process of it is alive (none is a [`Member`]).
pub fn vacant(folder: &Path, run: &str) -> Result<Option<Vacant>, PrivateError> {
    Ok(
        flock(&use_path(folder, run), FlockArg::LockExclusiveNonblock)?.map(|whole| Vacant {
            folder: folder.to_path_buf(),
            run: run.to_owned(),
            _whole: whole,
        }),
    )
}

impl Vacant {
    /// Removes the run name's lock files (its last trace in the private folder).
    pub fn forget(self) {
        let _ = std::fs::remove_file(lock_path(&self.folder, &self.run));
        let _ = std::fs::remove_file(use_path(&self.folder, &self.run));
    }
}

/// The run names that have a lock file in `folder` (each once).
pub fn runs(folder: &Path) -> Vec<String> {
    let mut runs: Vec<String> = std::fs::read_dir(folder)
        .map(|d| {
            d.flatten()
                .filter_map(|e| {
                    let name = e.file_name();
                    let name = name.to_str()?;
                    name.strip_suffix(".lock")
                        .or_else(|| name.strip_suffix(".use"))
                        .map(str::to_owned)
                })
                .collect()
        })
        .unwrap_or_default();
    runs.sort();
    runs.dedup();
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("private-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        p
    }

    #[test]
    fn a_run_name_is_locked_once_and_free_again_when_its_holder_is_gone() {
        let dir = scratch("lock");
        ensure(&dir).unwrap();
        let held = lock(&dir, "r1").unwrap();
        assert!(matches!(lock(&dir, "r1"), Err(PrivateError::Taken(r)) if r == "r1"));
        assert!(lock(&dir, "r2").is_ok(), "another name is another lock");
        drop(held);
        assert!(lock(&dir, "r1").is_ok());
        assert!(runs(&dir).contains(&"r1".to_owned()));
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// An agent sees its host alive exactly while the host holds the run lock, as often as it
    /// looks (a look leaves no lock behind), and a new host of the name alive again.
    #[test]
    fn a_host_is_alive_while_it_holds_the_run_lock() {
        let dir = scratch("watch");
        ensure(&dir).unwrap();
        let held = lock(&dir, "r").unwrap();
        let mut watch = watch_host(&dir, "r").unwrap();
        assert!(watch.host_alive() && watch.host_alive());
        drop(held);
        assert!(!watch.host_alive() && !watch.host_alive());
        let again = lock(&dir, "r").expect("a look leaves the lock free");
        assert!(watch.host_alive());
        drop(again);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_run_with_a_member_is_not_vacant_and_a_sweep_holds_joiners_off() {
        let dir = scratch("members");
        ensure(&dir).unwrap();
        let member = join(&dir, "r").unwrap();
        let host = lock(&dir, "r").unwrap();
        assert!(vacant(&dir, "r").unwrap().is_none(), "a member is alive");
        drop((member, host));
        let sweep = vacant(&dir, "r").unwrap().expect("nobody is left");
        // A process joining during the sweep waits for it, then holds the file that is there.
        let joiner = std::thread::spawn({
            let dir = dir.clone();
            move || join(&dir, "r").unwrap()
        });
        std::thread::sleep(std::time::Duration::from_millis(100));
        assert!(!joiner.is_finished(), "joined a run being swept");
        sweep.forget();
        let member = joiner.join().unwrap();
        assert!(
            vacant(&dir, "r").unwrap().is_none(),
            "the joiner's share is not on the file there"
        );
        drop(member);
        vacant(&dir, "r").unwrap().unwrap().forget();
        assert!(runs(&dir).is_empty(), "{:?}", runs(&dir));
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_folder_open_to_others_or_a_link_is_refused() {
        let dir = scratch("open");
        std::fs::create_dir(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        assert!(matches!(ensure(&dir), Err(PrivateError::Unsafe { .. })));
        let link = scratch("link");
        std::os::unix::fs::symlink(&dir, &link).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
        assert!(ensure(&dir).is_ok());
        assert!(matches!(ensure(&link), Err(PrivateError::Unsafe { .. })));
        std::fs::remove_file(link).unwrap();
        std::fs::remove_dir_all(dir).unwrap();
    }
}
