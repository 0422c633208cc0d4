//! A sweep past one machine: its samples cut into N shards that run anywhere (a Slurm array
//! task, a Kubernetes indexed job, another terminal), each into a folder of its own, and merged
//! back into the rows one machine makes, in the same order, so the merged `sweep.csv` is the
//! one-machine sweep's byte for byte.
//!
//! Shard K of N runs the contiguous samples `⌊(K−1)·S/N⌋ .. ⌊K·S/N⌋` of the sweep's S samples
//! (grid point × draw), every controller of a sample with it: the shards' sizes differ by at most
//! one sample whatever the grid's shape (cutting by grid point could not split a one-point sweep
//! and leaves shards as uneven as the grid), a sample's paired runs stay together, and the merge
//! is a concatenation in shard order. More shards than samples is refused: an empty shard is a
//! task that could only hide a wrong count.
//!
//! A shard folder keeps the sweep's files (as a sweep's folder does, [`crate::folder`]), its rows
//! ([`ROWS_FILE`]) and its manifest ([`MANIFEST_FILE`]). The merge reads them through
//! [`read`]: every field of a manifest, every row's sample and controller, and the digests are
//! checked where they enter; a row's metrics are numbers only a rerun could check.

use crate::outcome::{Metrics, Row, Status};
use crate::spec::Sweep;
use serde::{Deserialize, Serialize};
use sim::ControllerKind;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// The shard's manifest, in its folder.
pub const MANIFEST_FILE: &str = "shard.toml";
/// The shard's rows (postcard: f64 bit for bit, NaN and infinities included), in its folder.
pub const ROWS_FILE: &str = "shard.rows";
/// The manifest's format: a merge refuses another.
pub const FORMAT: u32 = 1;
/// Largest rows file read, bytes (a row is about 1.2 kB; [`crate::spec::MAX_RUNS`] of them fit).
pub const MAX_ROWS_BYTES: u64 = 2 << 30;

/// Which part of a sweep one process runs: shard `index` (from 1) of `count`, of `total`
/// samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    index: u64,
    count: u64,
    total: u64,
}

/// A shard that cannot be cut.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// `K/N` with N = 0 or K outside 1..=N.
    #[error("shard {index}/{count}: shards are numbered 1 to N, N at least 1")]
    OutOfRange {
        /// K.
        index: u64,
        /// N.
        count: u64,
    },
    /// More shards than samples.
    #[error("{count} shards of a sweep of {total} samples: at most one shard per sample")]
    TooMany {
        /// N.
        count: u64,
        /// The sweep's samples.
        total: u64,
    },
}

impl Shard {
    /// Shard `index` (from 1) of `count` of a sweep of `total` samples.
    pub fn new(index: u64, count: u64, total: u64) -> Result<Self, ShardError> {
        if count == 0 || index == 0 || index > count {
            return Err(ShardError::OutOfRange { index, count });
        }
        if count > total {
            return Err(ShardError::TooMany { count, total });
        }
        Ok(Self {
            index,
            count,
            total,
        })
    }

    /// K.
    pub fn index(&self) -> u64 {
        self.index
    }

    /// N.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The samples this shard runs.
    pub fn samples(&self) -> Range<u64> {
        let at = |k: u64| (u128::from(k) * u128::from(self.total) / u128::from(self.count)) as u64;
        at(self.index - 1)..at(self.index)
    }

    /// This shard's jobs of `sweep`, in job order.
    pub fn jobs(&self, sweep: &Sweep) -> Vec<crate::Job> {
        sweep.jobs_of(self.samples())
    }
}

/// What `--shard` says: `K/N`; `auto` (K and N from a Slurm array: its tasks are the shards);
/// or `auto/N` (N given, K from this task: a Slurm array task's id, which is the shard's number
/// whether the array is all N shards or the few run again, or a Kubernetes indexed job's index
/// plus one, which tells a pod its index but not the count).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShardArg {
    /// `K/N`.
    Fixed(u64, u64),
    /// `auto` or `auto/N`.
    Auto(Option<u64>),
}

/// A `--shard` that is not `K/N`, `auto` or `auto/N`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ShardArgError {
    /// A part that should be a whole number.
    #[error("`{0}` is not a whole number")]
    NotNumber(String),
    /// Neither form.
    #[error("`{0}`: expected K/N (1 <= K <= N), auto or auto/N")]
    Form(String),
}

impl std::str::FromStr for ShardArg {
    type Err = ShardArgError;

    fn from_str(s: &str) -> Result<Self, ShardArgError> {
        let number = |t: &str| {
            t.parse::<u64>()
                .map_err(|_| ShardArgError::NotNumber(t.to_string()))
        };
        match s.split_once('/') {
            None if s == "auto" => Ok(Self::Auto(None)),
            Some(("auto", n)) => Ok(Self::Auto(Some(number(n)?))),
            Some((k, n)) => Ok(Self::Fixed(number(k)?, number(n)?)),
            None => Err(ShardArgError::Form(s.to_string())),
        }
    }
}

/// The scheduler's variables `--shard auto` reads.
pub mod vars {
    /// Slurm: this array task's id.
    pub const SLURM_ID: &str = "SLURM_ARRAY_TASK_ID";
    /// Slurm: the array's task count.
    pub const SLURM_COUNT: &str = "SLURM_ARRAY_TASK_COUNT";
    /// Slurm: the array's lowest task id.
    pub const SLURM_MIN: &str = "SLURM_ARRAY_TASK_MIN";
    /// Slurm: the array's highest task id.
    pub const SLURM_MAX: &str = "SLURM_ARRAY_TASK_MAX";
    /// Kubernetes indexed job: this pod's index, from 0.
    pub const K8S_INDEX: &str = "JOB_COMPLETION_INDEX";
    /// Every one of them.
    pub const ALL: [&str; 5] = [SLURM_ID, SLURM_COUNT, SLURM_MIN, SLURM_MAX, K8S_INDEX];
}

/// `--shard auto` where the environment cannot say which shard this is.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EnvError {
    /// Neither scheduler's variables are set.
    #[error(
        "neither {} (Slurm array job) nor {} (Kubernetes indexed job) is set: give --shard K/N",
        vars::SLURM_ID,
        vars::K8S_INDEX
    )]
    Unset,
    /// Both are.
    #[error(
        "both {} and {} are set: give --shard K/N",
        vars::SLURM_ID,
        vars::K8S_INDEX
    )]
    Both,
    /// A variable that is not a whole number.
    #[error("{name}={value:?}: expected a whole number")]
    Bad {
        /// The variable.
        name: &'static str,
        /// Its value.
        value: String,
    },
    /// A variable of Slurm's array that is missing beside the task's id.
    #[error("{id} is set but {0} is not: not a Slurm array task", id = vars::SLURM_ID)]
    Missing(&'static str),
    /// A Slurm array with a step or a list (`--array=1-9:2`, `--array=1,5`): its ids are not
    /// the shards 1..N.
    #[error(
        "the Slurm array is not contiguous ({}={min}, {}={max}, {}={count}): submit --array=1-N",
        vars::SLURM_MIN,
        vars::SLURM_MAX,
        vars::SLURM_COUNT
    )]
    NotContiguous {
        /// The lowest id.
        min: u64,
        /// The highest.
        max: u64,
        /// The count.
        count: u64,
    },
    /// A Kubernetes index without N.
    #[error(
        "{} gives the index only: give --shard auto/N with the job's completions",
        vars::K8S_INDEX
    )]
    NoCount,
}

impl ShardArg {
    /// K and N: as given, or from the environment `var` reads (the process's, or a test's).
    pub fn resolve(
        self,
        var: &dyn Fn(&str) -> Option<std::ffi::OsString>,
    ) -> Result<(u64, u64), EnvError> {
        let given = match self {
            Self::Fixed(k, n) => return Ok((k, n)),
            Self::Auto(n) => n,
        };
        let number = |name: &'static str| -> Result<Option<u64>, EnvError> {
            let Some(v) = var(name) else { return Ok(None) };
            let bad = || EnvError::Bad {
                name,
                value: v.to_string_lossy().into_owned(),
            };
            v.to_str()
                .and_then(|s| s.parse().ok())
                .map(Some)
                .ok_or_else(bad)
        };
        let needed = |name: &'static str| number(name)?.ok_or(EnvError::Missing(name));
        match (number(vars::SLURM_ID)?, number(vars::K8S_INDEX)?, given) {
            (None, None, _) => Err(EnvError::Unset),
            (Some(_), Some(_), _) => Err(EnvError::Both),
            // N given: the task's id is its shard's number.
            (Some(id), None, Some(n)) => Ok((id, n)),
            (Some(id), None, None) => {
                let (count, min, max) = (
                    needed(vars::SLURM_COUNT)?,
                    needed(vars::SLURM_MIN)?,
                    needed(vars::SLURM_MAX)?,
                );
                let span = max.checked_sub(min).and_then(|d| d.checked_add(1));
                if span != Some(count) || !(min..=max).contains(&id) {
                    return Err(EnvError::NotContiguous { min, max, count });
                }
                Ok((id - min + 1, count))
            }
            (None, Some(index), Some(n)) => Ok((index.saturating_add(1), n)),
            (None, Some(_), None) => Err(EnvError::NoCount),
        }
    }
}

/// A shard's manifest ([`MANIFEST_FILE`]): which sweep, which shard, what it made, and with
/// what.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: u32,
    /// The sweep's name.
    pub sweep: String,
    /// The digest of the sweep's kept files (the digest of its
    /// [`crate::folder::DIGESTS_FILE`], which lists theirs), hex.
    pub spec_digest: String,
    /// The base scenario's name, as the one-machine sweep's summary gives it.
    pub base: String,
    /// K.
    pub shard: u64,
    /// N.
    pub shards: u64,
    /// The samples it ran, `[first, end)`.
    pub samples: [u64; 2],
    /// Its runs (samples × controllers).
    pub runs: u64,
    /// The runs it made: fewer than `runs` when it was interrupted.
    pub made: u64,
    /// Every run was made.
    pub complete: bool,
    /// The program and its version.
    pub binary: String,
    /// The digest of the program's file, hex: the shards of one merge ran the same build.
    pub binary_digest: String,
    /// The digest of [`ROWS_FILE`], hex.
    pub rows_digest: String,
    /// Threads it ran on.
    pub threads: u64,
    /// Its runs' wall time, s.
    pub wall_s: f64,
    /// The host it ran on.
    pub host: String,
}

/// A digest as the manifests and digest lists write it.
pub fn hex(digest: u64) -> String {
    format!("{digest:016x}")
}

/// A row as a shard's rows file keeps it: what the sweep cannot recompute without running.
/// The job's grid point and draw, the seed and the drawn values follow from the sample.
#[derive(Serialize, Deserialize)]
struct Kept {
    sample: u64,
    controller: ControllerKind,
    status: Status,
    note: String,
    metrics: Option<Metrics>,
}

/// The rows file of `rows`.
pub fn encode_rows(rows: &[Row]) -> Vec<u8> {
    let kept: Vec<Kept> = rows
        .iter()
        .map(|r| Kept {
            sample: r.job.sample,
            controller: r.job.controller,
            status: r.status,
            note: r.note.clone(),
            metrics: r.metrics.clone(),
        })
        .collect();
    postcard::to_allocvec(&kept).expect("rows serialize")
}

/// A rows file that is not the rows of its shard.
#[derive(Debug, thiserror::Error)]
pub enum RowsError {
    /// Not a rows file.
    #[error("not a rows file ({0})")]
    Decode(#[from] postcard::Error),
    /// Bytes after the rows.
    #[error("{0} bytes after the rows")]
    Trailing(usize),
    /// Another number of rows than the shard's runs.
    #[error("{found} rows where the shard has {expected} runs")]
    Count {
        /// Rows.
        found: usize,
        /// Runs.
        expected: usize,
    },
    /// A row of another run than the one at its place.
    #[error("row {at}: sample {sample} {controller:?} where sample {expected} {expected_controller:?} belongs")]
    Misplaced {
        /// The row, from 0.
        at: usize,
        /// Its sample.
        sample: u64,
        /// Its controller.
        controller: ControllerKind,
        /// The sample at its place.
        expected: u64,
        /// The controller at its place.
        expected_controller: ControllerKind,
    },
    /// A complete shard with a row it did not make, or a made row with no metrics where its
    /// status says it has them.
    #[error("row {at} (sample {sample}): status {status:?} with metrics {has_metrics}")]
    Inconsistent {
        /// The row, from 0.
        at: usize,
        /// Its sample.
        sample: u64,
        /// Its status.
        status: Status,
        /// Whether it has metrics.
        has_metrics: bool,
    },
}

/// The rows of shard `shard` of `sweep` from its rows file `bytes`, each checked to be the run
/// at its place, with the values its sample draws.
pub fn decode_rows(bytes: &[u8], sweep: &Sweep, shard: &Shard) -> Result<Vec<Row>, RowsError> {
    let (kept, rest): (Vec<Kept>, _) = postcard::take_from_bytes(bytes)?;
    if !rest.is_empty() {
        return Err(RowsError::Trailing(rest.len()));
    }
    let jobs = shard.jobs(sweep);
    if kept.len() != jobs.len() {
        return Err(RowsError::Count {
            found: kept.len(),
            expected: jobs.len(),
        });
    }
    // The values of the sample the last row drew (a sample's controllers are adjacent).
    let mut drawn: Option<(u64, Vec<(String, toml::Value)>)> = None;
    kept.into_iter()
        .zip(jobs)
        .enumerate()
        .map(|(at, (k, job))| {
            if (k.sample, k.controller) != (job.sample, job.controller) {
                return Err(RowsError::Misplaced {
                    at,
                    sample: k.sample,
                    controller: k.controller,
                    expected: job.sample,
                    expected_controller: job.controller,
                });
            }
            // Metrics for the runs that ran to an end; none for a refused scenario or one not
            // made; either for a failed run (its controllers may not have been built).
            let fits = match k.status {
                Status::Ok | Status::Diverged => k.metrics.is_some(),
                Status::Invalid | Status::NotRun => k.metrics.is_none(),
                Status::Failed => true,
            };
            if !fits {
                return Err(RowsError::Inconsistent {
                    at,
                    sample: k.sample,
                    status: k.status,
                    has_metrics: k.metrics.is_some(),
                });
            }
            Ok(Row {
                job,
                seed: sweep.seed_of(job.draw),
                values: match k.status {
                    Status::NotRun => Vec::new(),
                    _ => match &drawn {
                        Some((s, v)) if *s == job.sample => v.clone(),
                        _ => drawn
                            .insert((job.sample, sweep.sample_table(job.sample).1))
                            .1
                            .clone(),
                    },
                },
                status: k.status,
                note: k.note,
                metrics: k.metrics,
            })
        })
        .collect()
}

/// A shard folder that cannot be merged, or a set of them that do not make one sweep.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// No shard folders given.
    #[error("no shard folders given")]
    None,
    /// A folder without a manifest.
    #[error("{}: no {MANIFEST_FILE}: not a shard folder, or its shard never got to write one (killed?): run that shard again", .0.display())]
    NotAShard(PathBuf),
    /// A file that cannot be read.
    #[error("{}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        cause: gate::ReadError,
    },
    /// A manifest that is not one.
    #[error("{}{}: {message}", path.display(), line.map_or(String::new(), |l| format!(":{l}")))]
    Manifest {
        /// The manifest.
        path: PathBuf,
        /// The line, when known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// The sweep's files in a shard folder, edited.
    #[error("{}", .dir.display())]
    Kept {
        /// The folder.
        dir: PathBuf,
        /// What.
        #[source]
        cause: crate::folder::KeptError,
    },
    /// Kept files that are not the ones the shard ran (the folder's files and their list of
    /// digests replaced together).
    #[error("{}: its kept files' digest is {kept}, but its manifest says {manifest}: the sweep's files were replaced after the shard ran", .dir.display())]
    KeptOther {
        /// The folder.
        dir: PathBuf,
        /// The kept files' digest.
        kept: String,
        /// The manifest's.
        manifest: String,
    },
    /// The sweep file a shard folder keeps, refused.
    #[error(transparent)]
    Spec(#[from] crate::SpecError),
    /// A shard of another sweep, another cut, or another build than the first one given.
    #[error("{}: {what} is {this}, but {} has {first}: not shards of one sweep run by one build", .dir.display(), .first_dir.display())]
    Foreign {
        /// The shard folder.
        dir: PathBuf,
        /// What differs.
        what: &'static str,
        /// Its value there.
        this: String,
        /// The first shard's folder.
        first_dir: PathBuf,
        /// The first shard's value.
        first: String,
    },
    /// Shards run by another build than the merge.
    #[error("{}: run by the program with digest {shards}; this sim-host's is {merge}: merge with the program that ran the shards", .dir.display())]
    OtherBuild {
        /// A shard folder.
        dir: PathBuf,
        /// The shards' program's digest.
        shards: String,
        /// The merge's.
        merge: String,
    },
    /// A manifest whose shard is not the cut of its sweep.
    #[error("{}: shard {index}/{count} of {total} samples runs samples {expected:?}, but the manifest says {said:?} and {runs} runs", .path.display())]
    Cut {
        /// The manifest.
        path: PathBuf,
        /// K.
        index: u64,
        /// N.
        count: u64,
        /// The sweep's samples.
        total: u64,
        /// The samples K/N runs.
        expected: Range<u64>,
        /// The samples the manifest says.
        said: [u64; 2],
        /// The runs it says.
        runs: u64,
    },
    /// A shard number outside 1..=N.
    #[error("{}", .path.display())]
    Shard {
        /// The manifest.
        path: PathBuf,
        /// Why.
        #[source]
        cause: ShardError,
    },
    /// The same shard given twice.
    #[error("shard {index}/{count} is given twice: {} and {}", .first.display(), .second.display())]
    Repeated {
        /// K.
        index: u64,
        /// N.
        count: u64,
        /// One folder.
        first: PathBuf,
        /// The other.
        second: PathBuf,
    },
    /// Shards not given.
    #[error("{} of {count} shards missing: {}{}", .missing.len() as u64 + .more, .missing.iter().map(|(k, s)| format!("{k}/{count} (samples {}..{})", s.start, s.end)).collect::<Vec<_>>().join(", "), if *.more > 0 { format!(" and {} more", .more) } else { String::new() })]
    Missing {
        /// N.
        count: u64,
        /// The first missing shards and their samples.
        missing: Vec<(u64, Range<u64>)>,
        /// Missing shards beyond those listed.
        more: u64,
    },
    /// A shard folder keeping other files than a sweep of its sweep file keeps.
    #[error("{}: its kept files are not the ones a sweep of its sweep.toml keeps (another file listed, or one written otherwise)", .0.display())]
    NotTheSweeps(PathBuf),
    /// A shard interrupted before it made all its runs.
    #[error("{}: shard {index}/{count} is partial: it made {made} of its {runs} runs (samples {}..{}) before it was interrupted{}; run it again", .dir.display(), .samples[0], .samples[1], .first_not_made.map_or(String::new(), |s| format!(", sample {s} the first it did not make")))]
    Partial {
        /// The folder.
        dir: PathBuf,
        /// K.
        index: u64,
        /// N.
        count: u64,
        /// Runs made.
        made: u64,
        /// Runs it has.
        runs: u64,
        /// Its samples.
        samples: [u64; 2],
        /// The first sample it did not make (when its rows say).
        first_not_made: Option<u64>,
    },
    /// A rows file edited or cut short since its shard wrote it.
    #[error("{}: changed since its shard wrote it (its digest is not the manifest's): run that shard again", .0.display())]
    RowsChanged(PathBuf),
    /// A rows file that is not its shard's rows.
    #[error("{}", .path.display())]
    Rows {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        cause: RowsError,
    },
}

/// What a merge of shards makes: the sweep, every row in job order, and the shards' totals.
#[derive(Debug)]
pub struct Merged {
    /// The sweep (its base named as the shards' manifests name it).
    pub sweep: Sweep,
    /// One row per job of the sweep, in job order.
    pub rows: Vec<Row>,
    /// Shards merged.
    pub shards: u64,
    /// The threads the shards ran on, summed.
    pub threads: u64,
    /// The shards' wall times, summed, s.
    pub wall_s: f64,
    /// The sweep's kept files (the same in every shard), by name with their bytes: what the
    /// merged folder keeps.
    pub kept: crate::folder::Kept,
}

/// The manifest of shard folder `dir`, and its text (for the lines of later errors).
pub fn manifest(dir: &Path) -> Result<(Manifest, String), MergeError> {
    let path = dir.join(MANIFEST_FILE);
    let text = match gate::text(&path, gate::MAX_TEXT) {
        Err(gate::ReadError::Io(e)) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(MergeError::NotAShard(dir.to_path_buf()))
        }
        r => r.map_err(|cause| MergeError::Read {
            path: path.clone(),
            cause,
        })?,
    };
    Ok((parse_manifest(&text, &path)?, text))
}

/// Manifest text `text`, of the file `path` (for errors).
pub fn parse_manifest(text: &str, path: &Path) -> Result<Manifest, MergeError> {
    let bad = |line, message| MergeError::Manifest {
        path: path.to_path_buf(),
        line,
        message,
    };
    let m: Manifest = toml::from_str(text).map_err(|e| {
        bad(
            e.span().map(|s| text[..s.start].matches('\n').count() + 1),
            e.message().trim().to_string(),
        )
    })?;
    if m.threads == 0 || !m.wall_s.is_finite() || m.wall_s < 0.0 {
        let field = if m.threads == 0 { "threads" } else { "wall_s" };
        return Err(bad(
            scenario::field_line(text, field),
            format!("`{field}`: threads from 1, a wall time finite and not negative"),
        ));
    }
    if m.format != FORMAT {
        let line = scenario::field_line(text, "format");
        return Err(bad(
            line,
            format!(
                "format {}: this sim-host reads format {FORMAT}: merge with the program that ran the shards",
                m.format
            ),
        ));
    }
    Ok(m)
}

/// Most missing shards an error lists by name.
const LISTED: usize = 12;

/// Reads the shard folders `dirs` and merges their rows into the sweep's, checking that they
/// are every shard of one sweep, once each, complete, run by the program whose digest is
/// `binary_digest` (the merge's own).
pub fn read(dirs: &[PathBuf], binary_digest: &str) -> Result<Merged, MergeError> {
    let first_dir = dirs.first().ok_or(MergeError::None)?.clone();
    // The sweep, from the first shard's kept files as they were checked; they must be exactly
    // what a sweep of it keeps (no other file rides along into the merged folder).
    let (first, first_text) = manifest(&first_dir)?;
    let kept_error = |dir: &Path| {
        let dir = dir.to_path_buf();
        move |cause| MergeError::Kept { dir, cause }
    };
    let (mut sweep, kept) = crate::folder::load(&first_dir).map_err(kept_error(&first_dir))?;
    let expected: crate::folder::Kept = crate::folder::kept_files(&sweep)
        .into_iter()
        .map(|(n, t)| (n, t.into_bytes()))
        .collect();
    if kept != expected {
        return Err(MergeError::NotTheSweeps(first_dir));
    }
    sweep.base_name = first.base.clone();
    let (total, count) = (sweep.total_samples(), first.shards);
    let cut = |path: PathBuf, index: u64| {
        Shard::new(index, count, total).map_err(|cause| MergeError::Shard { path, cause })
    };
    let mut shards: std::collections::BTreeMap<u64, (PathBuf, Manifest, String)> =
        Default::default();
    for dir in dirs {
        // The first folder's manifest and kept files were read above.
        let ((m, text), these) = if *dir == first_dir {
            ((first.clone(), first_text.clone()), kept.clone())
        } else {
            let m = manifest(dir)?;
            (m, crate::folder::check_kept(dir).map_err(kept_error(dir))?)
        };
        let path = dir.join(MANIFEST_FILE);
        let (_, list) = these.last().expect("the list of digests comes last");
        let spec_digest = hex(gate::digest(list));
        if spec_digest != m.spec_digest {
            return Err(MergeError::KeptOther {
                dir: dir.clone(),
                kept: spec_digest,
                manifest: m.spec_digest,
            });
        }
        let foreign = |what: &'static str, this: String, first: String| MergeError::Foreign {
            dir: dir.clone(),
            what,
            this,
            first_dir: first_dir.clone(),
            first,
        };
        if these != kept {
            return Err(foreign(
                "the sweep's kept files' digest",
                spec_digest,
                first.spec_digest.clone(),
            ));
        }
        if m.sweep != sweep.name {
            return Err(MergeError::Manifest {
                line: scenario::field_line(&text, "sweep"),
                path,
                message: format!(
                    "`sweep = {:?}`, but its sweep.toml is `{}`",
                    m.sweep, sweep.name
                ),
            });
        }
        if m.binary_digest != first.binary_digest {
            return Err(foreign(
                "the program's digest",
                m.binary_digest,
                first.binary_digest.clone(),
            ));
        }
        if m.shards != count {
            return Err(foreign(
                "the number of shards",
                m.shards.to_string(),
                count.to_string(),
            ));
        }
        if m.binary_digest != binary_digest {
            return Err(MergeError::OtherBuild {
                dir: dir.clone(),
                shards: m.binary_digest,
                merge: binary_digest.into(),
            });
        }
        let s = cut(path.clone(), m.shard)?;
        let runs = s.jobs(&sweep).len() as u64;
        let range = s.samples();
        if m.samples != [range.start, range.end] || m.runs != runs {
            return Err(MergeError::Cut {
                path,
                index: m.shard,
                count,
                total,
                expected: range,
                said: m.samples,
                runs: m.runs,
            });
        }
        if let Some((other, ..)) = shards.get(&m.shard) {
            return Err(MergeError::Repeated {
                index: m.shard,
                count,
                first: other.clone(),
                second: dir.clone(),
            });
        }
        shards.insert(m.shard, (dir.clone(), m, text));
    }
    if shards.len() as u64 != count {
        let absent = (1..=count).filter(|k| !shards.contains_key(k));
        let missing = absent
            .clone()
            .take(LISTED)
            .map(|k| cut(first_dir.clone(), k).map(|s| (k, s.samples())))
            .collect::<Result<_, _>>()?;
        return Err(MergeError::Missing {
            count,
            missing,
            more: absent.count().saturating_sub(LISTED) as u64,
        });
    }
    let mut rows = Vec::with_capacity(sweep.jobs().len());
    for (dir, m, text) in shards.values() {
        let path = dir.join(ROWS_FILE);
        let bytes = gate::bytes(&path, MAX_ROWS_BYTES).map_err(|cause| MergeError::Read {
            path: path.clone(),
            cause,
        })?;
        if hex(gate::digest(&bytes)) != m.rows_digest {
            return Err(MergeError::RowsChanged(path));
        }
        let shard = cut(path.clone(), m.shard)?;
        let these = decode_rows(&bytes, &sweep, &shard)
            .map_err(|cause| MergeError::Rows { path, cause })?;
        let made = these.iter().filter(|r| r.status != Status::NotRun).count() as u64;
        if made != m.made {
            let path = dir.join(MANIFEST_FILE);
            return Err(MergeError::Manifest {
                line: scenario::field_line(text, "made"),
                path,
                message: format!("`made = {}`, but its rows have {made} runs made", m.made),
            });
        }
        if !m.complete || made != m.runs {
            return Err(MergeError::Partial {
                dir: dir.clone(),
                index: m.shard,
                count,
                made,
                runs: m.runs,
                samples: m.samples,
                first_not_made: these
                    .iter()
                    .find(|r| r.status == Status::NotRun)
                    .map(|r| r.job.sample),
            });
        }
        rows.extend(these);
    }
    Ok(Merged {
        sweep,
        rows,
        shards: count,
        threads: shards
            .values()
            .fold(0, |t, (_, m, _)| t.saturating_add(m.threads)),
        wall_s: shards.values().map(|(_, m, _)| m.wall_s).sum(),
        kept,
    })
}
