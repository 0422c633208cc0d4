//! The output folder of a run, handled so that nothing in it is harmed: the program removes only
//! files a previous run of its own wrote (listed in that run's manifest, [`MANIFEST`]), writes
//! every file under a fresh temporary name and renames it into place (so a planted link is
//! replaced, never followed), and refuses a non-empty folder that is not one of its runs unless
//! told `--force`.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Component, Path, PathBuf};

/// The manifest: the files of the run in this folder, one relative path per line.
pub const MANIFEST: &str = ".sim-host-run";
/// The folder of the figures, inside the output folder.
pub const FIGURES: &str = "figures";

/// What is wrong with an output folder, or what failed writing into it.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// `--out` names something that is not a folder.
    #[error("--out {}: exists and is not a folder", .0.display())]
    NotAFolder(PathBuf),
    /// `--out` does not exist and cannot be created where it would go.
    #[error("--out {}: cannot be created: {} is not a folder this user may write into", .dir.display(), .parent.display())]
    Uncreatable {
        /// The folder asked for.
        dir: PathBuf,
        /// Its nearest existing ancestor.
        parent: PathBuf,
    },
    /// The user's private folder, where the output folders' locks are.
    #[error("the private folder for the output locks")]
    Private(#[source] shm::private::PrivateError),
    /// `--out` is a folder whose own files the outputs would replace (a sweep's, a spec's).
    #[error("--out {}: {why}; give another folder", .dir.display())]
    Protected {
        /// The folder.
        dir: PathBuf,
        /// Whose it is, and what would be replaced.
        why: String,
    },
    /// `--out` exists but this user may not write into it.
    #[error("--out {}: this user may not write into it", .0.display())]
    Unwritable(PathBuf),
    /// Another process of this program is writing into the same output folder.
    #[error("--out {}: another sim-host (run or sweep) is writing into this folder", .0.display())]
    Busy(PathBuf),
    /// A non-empty folder without a manifest: not one of this program's runs.
    #[error("--out {}: the folder is not empty and holds no sim-host run (no {MANIFEST}); give --force to write into it anyway", .0.display())]
    Foreign(PathBuf),
    /// An output file that exists, without `--force`.
    #[error("{}: exists; give --force to replace it", .0.display())]
    Exists(PathBuf),
    /// An output file's path names a folder.
    #[error("{}: is a folder, not a file", .0.display())]
    FolderNotFile(PathBuf),
    /// A path that should be this program's is a link (planted, or the user's own).
    #[error("{}: is a link; refusing to write through it", .0.display())]
    Link(PathBuf),
    /// The file system refused.
    #[error("{}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        #[source]
        cause: std::io::Error,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |cause| OutputError::Io {
        path: path.to_path_buf(),
        cause,
    }
}

/// The top-level names this program writes (the manifest itself aside) and removes when a run
/// into the folder starts: a shard's manifest and rows among them, so that a rerun killed
/// outright leaves no manifest beside rows it did not make.
const WRITTEN: [&str; 6] = [
    "timeseries.csv",
    "summary.json",
    "report.md",
    FIGURES,
    sweep::shard::MANIFEST_FILE,
    sweep::shard::ROWS_FILE,
];

/// The folders a run or a sweep writes inside its output folder (the figures, a sweep's grid
/// scenarios): each must be a real folder, not a link.
pub const FOLDERS: [&str; 2] = [FIGURES, sweep::folder::GRID];

/// Whether `name` is one this program writes, under its own or its temporary name.
fn is_ours(name: &str) -> bool {
    let base = temporary_of(name).unwrap_or(name);
    WRITTEN.contains(&base)
}

/// The temporary name of `path` for this process: `.NAME.PID.tmp` beside it (what
/// [`temporary_of`] reads back).
fn temporary(path: &Path) -> PathBuf {
    let file = path.file_name().map(|f| f.to_string_lossy().into_owned());
    path.with_file_name(format!(
        ".{}.{}.tmp",
        file.unwrap_or_default(),
        std::process::id()
    ))
}

/// The name a temporary name (`.NAME.PID.tmp`, see [`Outputs::create`]) stands for.
fn temporary_of(name: &str) -> Option<&str> {
    let (base, pid) = name
        .strip_prefix('.')?
        .strip_suffix(".tmp")?
        .rsplit_once('.')?;
    (!pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())).then_some(base)
}

/// The files a manifest lists, kept only if they are names this program writes: a top-level
/// output, or a file one level inside its figures folder reached through a real folder, never a
/// link (a hand-edited manifest or a planted link cannot point a removal elsewhere).
fn listed(dir: &Path) -> Vec<PathBuf> {
    let Ok(text) = std::fs::read_to_string(dir.join(MANIFEST)) else {
        return Vec::new();
    };
    text.lines()
        .map(PathBuf::from)
        .filter(|p| {
            let parts: Vec<&str> = p
                .components()
                .map(|c| match c {
                    Component::Normal(n) => n.to_str().unwrap_or("/"),
                    _ => "/",
                })
                .collect();
            match parts.as_slice() {
                [top] => is_ours(top),
                [folder, file] => {
                    temporary_of(folder).unwrap_or(folder) == FIGURES
                        && !file.starts_with('.')
                        && file.ends_with(".png")
                        && std::fs::symlink_metadata(dir.join(folder))
                            .is_ok_and(|m| m.is_dir() && !m.file_type().is_symlink())
                }
                _ => false,
            }
        })
        .collect()
}

/// Whether `f` is one of this program's temporary names (`.NAME.PID.tmp`).
fn is_temporary(f: &Path) -> bool {
    f.file_name()
        .and_then(|n| n.to_str())
        .and_then(temporary_of)
        .is_some()
}

/// Takes `dir`'s lock for as long as the returned value lives: one writer per output folder (two
/// runs or sweeps into one `--out` would mix their files). Named after the folder's absolute
/// path (the folder itself may not exist yet), in the user's private folder.
pub fn lock(dir: &Path) -> Result<shm::private::Held, OutputError> {
    let absolute = absolute(dir);
    let name = format!(
        "{:016x}",
        gate::digest(absolute.as_os_str().as_encoded_bytes())
    );
    shm::private::hold("outputs", &name).map_err(|e| match e {
        shm::private::PrivateError::Taken(_) => OutputError::Busy(dir.to_path_buf()),
        e => OutputError::Private(e),
    })
}

/// The absolute form of `dir`, which may not exist yet: its nearest existing ancestor made
/// canonical, the rest appended.
fn absolute(dir: &Path) -> PathBuf {
    let mut rest = Vec::new();
    let mut at = dir.to_path_buf();
    loop {
        if let Ok(c) = std::fs::canonicalize(if at.as_os_str().is_empty() {
            Path::new(".")
        } else {
            &at
        }) {
            return rest.iter().rev().fold(c, |p: PathBuf, r| p.join(r));
        }
        match (at.file_name().map(|n| n.to_owned()), at.parent()) {
            (Some(name), Some(parent)) => {
                rest.push(name);
                at = parent.to_path_buf();
            }
            _ => return dir.to_path_buf(),
        }
    }
}

/// Checks `--out` before anything starts: a folder that does not exist yet, an empty one, one of
/// this program's runs, or (with `force`) any folder.
pub fn check(dir: &Path, force: bool) -> Result<(), OutputError> {
    let meta = match std::fs::metadata(dir) {
        Ok(m) => m,
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::NotFound | std::io::ErrorKind::NotADirectory
            ) =>
        {
            return creatable(dir)
        }
        Err(e) => return Err(io(dir)(e)),
    };
    if !meta.is_dir() {
        return Err(OutputError::NotAFolder(dir.to_path_buf()));
    }
    // Found now, not after the whole run: a folder this user cannot write into, a link where
    // one of the program's folders goes.
    use nix::unistd::{access, AccessFlags};
    if access(dir, AccessFlags::W_OK | AccessFlags::X_OK).is_err() {
        return Err(OutputError::Unwritable(dir.to_path_buf()));
    }
    for f in FOLDERS {
        let path = dir.join(f);
        if std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_symlink()) {
            return Err(OutputError::Link(path));
        }
    }
    let empty = std::fs::read_dir(dir).map_err(io(dir))?.next().is_none();
    if empty || force || dir.join(MANIFEST).is_file() {
        Ok(())
    } else {
        Err(OutputError::Foreign(dir.to_path_buf()))
    }
}

/// Whether the missing folder `dir` can be created: its nearest existing ancestor is a folder
/// this user may write into.
fn creatable(dir: &Path) -> Result<(), OutputError> {
    use nix::unistd::{access, AccessFlags};
    let parent = dir
        .ancestors()
        .skip(1)
        .map(|a| {
            if a.as_os_str().is_empty() {
                Path::new(".")
            } else {
                a
            }
        })
        .find(|a| std::fs::symlink_metadata(a).is_ok())
        .unwrap_or(Path::new("/"));
    let writable = std::fs::metadata(parent).is_ok_and(|m| m.is_dir())
        && access(parent, AccessFlags::W_OK | AccessFlags::X_OK).is_ok();
    if writable {
        Ok(())
    } else {
        Err(OutputError::Uncreatable {
            dir: dir.to_path_buf(),
            parent: parent.to_path_buf(),
        })
    }
}

/// Refuses `--out` `dir` if it is the folder `protected` (both existing, compared as absolute
/// paths): that folder's own files would be replaced by the outputs; `why` says whose it is.
pub fn not_into(dir: &Path, protected: &Path, why: String) -> Result<(), OutputError> {
    let folder = |p: &Path| {
        std::fs::canonicalize(if p.as_os_str().is_empty() {
            Path::new(".")
        } else {
            p
        })
    };
    match (folder(dir), folder(protected)) {
        (Ok(a), Ok(b)) if a == b => Err(OutputError::Protected {
            dir: dir.to_path_buf(),
            why,
        }),
        _ => Ok(()),
    }
}

/// Checks a single output file's path before anything starts: nothing there, or (with `force`)
/// a file or a link to replace; never a folder; its folder one this user may write into.
pub fn check_file(path: &Path, force: bool) -> Result<(), OutputError> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => Err(OutputError::FolderNotFile(path.to_path_buf())),
        Ok(_) if !force => Err(OutputError::Exists(path.to_path_buf())),
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let parent = match path.parent() {
                Some(p) if !p.as_os_str().is_empty() => p,
                _ => Path::new("."),
            };
            match std::fs::metadata(parent) {
                Ok(m) if m.is_dir() => {
                    use nix::unistd::{access, AccessFlags};
                    access(parent, AccessFlags::W_OK | AccessFlags::X_OK)
                        .map_err(|e| io(parent)(std::io::Error::from_raw_os_error(e as i32)))
                }
                Ok(_) => Err(OutputError::NotAFolder(parent.to_path_buf())),
                Err(e) => Err(io(parent)(e)),
            }
        }
        Err(e) => Err(io(path)(e)),
    }
}

/// A temporary file `tmp` of this process, created exclusively (a leftover of a killed run of
/// the same process id goes first): it cannot be a link someone left.
fn create_new(tmp: &Path) -> Result<File, OutputError> {
    let _ = std::fs::remove_file(tmp);
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(tmp)
        .map_err(io(tmp))
}

/// Writes a single output file (checked by [`check_file`]): under a fresh temporary name beside
/// it, created exclusively, then renamed into place, so a link there is replaced, never written
/// through, and a reader never sees half a file.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    if path.file_name().is_none() {
        return Err(OutputError::FolderNotFile(path.to_path_buf()));
    }
    let tmp = temporary(path);
    let mut f = create_new(&tmp)?;
    let written = f.write_all(bytes).and_then(|()| f.sync_all());
    drop(f);
    if let Err(e) = written.and_then(|()| std::fs::rename(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(path)(e));
    }
    Ok(())
}

/// A single output file written while the run goes (the MCAP recording): created exclusively
/// under its temporary name beside `path` (checked by [`check_file`] first), renamed into place
/// by [`StagedFile::commit`], removed if never committed.
#[cfg(feature = "recording")]
pub struct StagedFile {
    tmp: PathBuf,
    path: PathBuf,
}

/// Creates `path`'s staged file; the file to write and its stage.
#[cfg(feature = "recording")]
pub fn stage_file(path: &Path) -> Result<(File, StagedFile), OutputError> {
    if path.file_name().is_none() {
        return Err(OutputError::FolderNotFile(path.to_path_buf()));
    }
    let tmp = temporary(path);
    let file = create_new(&tmp)?;
    Ok((
        file,
        StagedFile {
            tmp,
            path: path.to_path_buf(),
        },
    ))
}

#[cfg(feature = "recording")]
impl StagedFile {
    /// Renames the written file into place (replacing a link there, never writing through it).
    pub fn commit(self) -> Result<(), OutputError> {
        std::fs::rename(&self.tmp, &self.path).map_err(io(&self.path))
    }
}

#[cfg(feature = "recording")]
impl Drop for StagedFile {
    fn drop(&mut self) {
        // After a commit the temporary name is gone and this does nothing.
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// Makes sure `dir`, a folder inside the output folder, is one: created if missing, refused if
/// it is a link (planted, or the user's own).
fn folder(dir: &Path) -> Result<(), OutputError> {
    if std::fs::symlink_metadata(dir).is_ok_and(|m| m.is_symlink()) {
        return Err(OutputError::Link(dir.to_path_buf()));
    }
    std::fs::create_dir_all(dir).map_err(io(dir))
}

/// An output folder being written.
#[derive(Debug)]
pub struct Outputs {
    dir: PathBuf,
    written: Vec<PathBuf>,
}

impl Outputs {
    /// Creates the folder or removes the previous run's files from it (those its manifest lists,
    /// nothing else), and lists this run's temporary files in a fresh manifest, so that a run
    /// killed half-way leaves nothing the next run does not know of.
    pub fn prepare(dir: &Path) -> Result<Self, OutputError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        for f in listed(dir) {
            let path = dir.join(&f);
            match std::fs::symlink_metadata(&path) {
                Ok(m) if m.is_file() || m.is_symlink() => {
                    std::fs::remove_file(&path).map_err(io(&path))?
                }
                // A run killed while drawing leaves its temporary figures folder: one level of
                // its own files.
                Ok(m) if m.is_dir() && is_temporary(&f) => {
                    for e in std::fs::read_dir(&path).map_err(io(&path))?.flatten() {
                        let _ = std::fs::remove_file(e.path());
                    }
                    std::fs::remove_dir(&path).map_err(io(&path))?;
                }
                _ => {}
            }
        }
        // The figures folder goes if the previous run's files were all it held.
        let _ = std::fs::remove_dir(dir.join(FIGURES));
        let mut o = Self {
            dir: dir.to_path_buf(),
            written: Vec::new(),
        };
        for name in ["timeseries.csv", "summary.json", "report.md", FIGURES] {
            o.written.push(o.temporary(Path::new(name)));
        }
        o.write_manifest()?;
        o.written.clear();
        Ok(o)
    }

    /// The temporary name of `name` for this process.
    fn temporary(&self, name: &Path) -> PathBuf {
        temporary(name)
    }

    /// A new temporary file for `name` (relative to the folder), created exclusively: it cannot
    /// be a link someone left.
    pub fn create(&self, name: &str) -> Result<(File, Staged), OutputError> {
        let name = PathBuf::from(name);
        let tmp = self.dir.join(self.temporary(&name));
        if let Some(parent) = tmp.parent() {
            folder(parent)?;
        }
        let file = create_new(&tmp)?;
        Ok((file, Staged { tmp, name }))
    }

    /// Renames a staged file into place (replacing a link there, never writing through it).
    pub fn commit(&mut self, staged: Staged) -> Result<(), OutputError> {
        let to = self.dir.join(&staged.name);
        if let Some(parent) = to.parent() {
            folder(parent)?;
        }
        std::fs::rename(&staged.tmp, &to).map_err(io(&to))?;
        self.written.push(staged.name);
        Ok(())
    }

    /// Writes `bytes` as `name`.
    pub fn write(&mut self, name: &str, bytes: &[u8]) -> Result<(), OutputError> {
        let (mut file, staged) = self.create(name)?;
        file.write_all(bytes).map_err(io(&staged.tmp))?;
        drop(file);
        self.commit(staged)
    }

    /// A fresh temporary folder to draw figures into, and the name it commits to.
    pub fn figures_folder(&self) -> Result<PathBuf, OutputError> {
        let tmp = self.dir.join(self.temporary(Path::new(FIGURES)));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir(&tmp).map_err(io(&tmp))?;
        Ok(tmp)
    }

    /// Moves the files drawn into `tmp` (see [`Outputs::figures_folder`]) to `figures/`.
    pub fn commit_figures(&mut self, tmp: &Path, files: &[PathBuf]) -> Result<(), OutputError> {
        for f in files {
            let Some(name) = f.file_name() else { continue };
            let name = Path::new(FIGURES).join(name);
            self.commit(Staged {
                tmp: tmp.join(f.file_name().expect("has a name")),
                name,
            })?;
        }
        std::fs::remove_dir(tmp).map_err(io(tmp))
    }

    /// Writes the manifest of what this run wrote.
    pub fn finish(mut self) -> Result<(), OutputError> {
        self.written.push(PathBuf::from(MANIFEST));
        self.write_manifest()
    }

    fn write_manifest(&self) -> Result<(), OutputError> {
        let text: String = self
            .written
            .iter()
            .map(|p| format!("{}\n", p.display()))
            .collect();
        write_file(&self.dir.join(MANIFEST), text.as_bytes())
    }
}

/// A file written under its temporary name, waiting to be renamed into place.
#[derive(Debug)]
pub struct Staged {
    tmp: PathBuf,
    name: PathBuf,
}

impl Staged {
    /// Its temporary path.
    pub fn path(&self) -> &Path {
        &self.tmp
    }
}
