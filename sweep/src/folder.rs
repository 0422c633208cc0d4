//! A sweep's folder keeps what reproduces any of its samples alone (`sim-host run --from-sweep
//! DIR --sample K`): the sweep file as it was read, its base and grid scenarios merged, and their
//! digests, so that an edited file is refused rather than run as if it were the sweep's.

use crate::spec::{Setting, Sweep};
use std::path::{Path, PathBuf};

/// The sweep file a sweep's folder keeps (its `base` is the folder's [`BASE_FILE`]).
pub const SPEC_FILE: &str = "sweep.toml";
/// The base scenario a sweep's folder keeps, merged.
pub const BASE_FILE: &str = "base.toml";
/// The grid's scenarios a sweep's folder keeps, merged, one `LABEL.toml` each.
pub const GRID: &str = "grid";
/// The digests of the files a sweep's folder keeps, one `DIGEST FILE` line each.
pub const DIGESTS_FILE: &str = "sweep.digests";

/// The files a sweep's folder keeps, by name: the sweep file as it was read (its `base`
/// pointing at [`BASE_FILE`] and its grid's scenarios at `grid/LABEL.toml`), the merged base,
/// each grid scenario merged, and last their digests ([`DIGESTS_FILE`]).
pub fn kept_files(sweep: &Sweep) -> Vec<(String, String)> {
    let mut t: toml::Table = toml::from_str(&sweep.text).expect("the sweep file was parsed before");
    t.insert("base".into(), toml::Value::String(BASE_FILE.into()));
    let mut files = vec![(
        BASE_FILE.to_string(),
        toml::to_string(&sweep.base).expect("a TOML table serializes"),
    )];
    let scenarios: Vec<(String, String)> = sweep
        .grid
        .iter()
        .flat_map(|g| &g.settings)
        .filter_map(|s| match s {
            Setting::Scenario { name, table } => Some((
                format!("{GRID}/{name}.toml"),
                toml::to_string(table.as_ref()).expect("a TOML table serializes"),
            )),
            _ => None,
        })
        .collect();
    if let Some(grid) = t.get_mut("grid").and_then(|g| g.as_array_mut()) {
        if let Some(first) = grid.first_mut().and_then(|g| g.as_table_mut()) {
            if first.contains_key("scenarios") {
                let names = scenarios
                    .iter()
                    .map(|(f, _)| toml::Value::String(f.clone()));
                first.insert("scenarios".into(), toml::Value::Array(names.collect()));
            }
        }
    }
    files.push((
        SPEC_FILE.to_string(),
        toml::to_string(&t).expect("a TOML table serializes"),
    ));
    files.extend(scenarios);
    let digests: String = files
        .iter()
        .map(|(name, text)| format!("{:016x} {name}\n", gate::digest(text.as_bytes())))
        .collect();
    files.push((DIGESTS_FILE.to_string(), digests));
    files
}

/// The files a sweep's folder keeps, by name, with their bytes ([`DIGESTS_FILE`] last).
pub type Kept = Vec<(String, Vec<u8>)>;

/// A sweep folder's kept file that is not as the sweep wrote it.
#[derive(Debug, thiserror::Error)]
pub enum KeptError {
    /// A file that cannot be read (the list of digests, or a file it names).
    #[error("{}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        cause: gate::ReadError,
    },
    /// A line of the list that is not `DIGEST FILE`.
    #[error("{}:{line}: expected `DIGEST FILE`", list.display())]
    Malformed {
        /// The list of digests.
        list: PathBuf,
        /// Its line.
        line: usize,
    },
    /// A line that names a file outside the folder.
    #[error("{}:{line}: `{name}` is not a file of the folder", list.display())]
    Outside {
        /// The list of digests.
        list: PathBuf,
        /// Its line.
        line: usize,
        /// The name.
        name: String,
    },
    /// The kept sweep file, refused.
    #[error(transparent)]
    Spec(Box<crate::SpecError>),
    /// A kept file edited since the sweep wrote it.
    #[error("{}:{line}: {} was changed since the sweep wrote it: run the sweep again (or restore the file)", list.display(), file.display())]
    Changed {
        /// The list of digests.
        list: PathBuf,
        /// Its line.
        line: usize,
        /// The file.
        file: PathBuf,
    },
}

/// Every file the sweep folder `dir` keeps is as the sweep wrote it (its digest in
/// [`DIGESTS_FILE`]): an edited one would make another run than the sweep's row. The kept
/// files, by name and with their bytes, [`DIGESTS_FILE`] last (what a merge of shards keeps).
pub fn check_kept(dir: &Path) -> Result<Kept, KeptError> {
    let list = dir.join(DIGESTS_FILE);
    let read = |path: &Path| {
        gate::bytes(path, gate::MAX_TEXT).map_err(|cause| KeptError::Read {
            path: path.to_path_buf(),
            cause,
        })
    };
    let text = gate::text(&list, gate::MAX_TEXT).map_err(|cause| KeptError::Read {
        path: list.clone(),
        cause,
    })?;
    let mut kept = Vec::new();
    for (n, entry) in text.lines().enumerate() {
        let (list, line) = (list.clone(), n + 1);
        let Some((digest, name)) = entry.split_once(' ') else {
            return Err(KeptError::Malformed { list, line });
        };
        let path = Path::new(name);
        if path.is_absolute()
            || path
                .components()
                .any(|c| c == std::path::Component::ParentDir)
        {
            let name = name.to_string();
            return Err(KeptError::Outside { list, line, name });
        }
        let file = dir.join(path);
        let bytes = read(&file)?;
        if format!("{:016x}", gate::digest(&bytes)) != digest {
            return Err(KeptError::Changed { list, line, file });
        }
        kept.push((name.to_string(), bytes));
    }
    kept.push((DIGESTS_FILE.to_string(), text.into_bytes()));
    Ok(kept)
}

/// The sweep of the sweep folder `dir`, parsed from the very bytes [`check_kept`] checked (its
/// base and grid scenarios served from them too, no file read twice), and those files.
pub fn load(dir: &Path) -> Result<(Sweep, Kept), KeptError> {
    let kept = check_kept(dir)?;
    let text_of = |name: &str| -> Result<String, gate::ReadError> {
        let bytes = kept
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, b)| b.clone())
            .ok_or_else(|| gate::ReadError::Io(std::io::ErrorKind::NotFound.into()))?;
        String::from_utf8(bytes).map_err(|e| gate::ReadError::NotText {
            at: e.utf8_error().valid_up_to(),
        })
    };
    let spec = dir.join(SPEC_FILE);
    let read_err = |path: &Path| {
        let path = path.to_path_buf();
        move |cause| KeptError::Read { path, cause }
    };
    let text = text_of(SPEC_FILE).map_err(read_err(&spec))?;
    // A file the sweep names is served from the kept files, by its name in the folder.
    let read = |p: &Path| -> Result<String, gate::ReadError> {
        let name = p.strip_prefix(dir).unwrap_or(p);
        text_of(&name.to_string_lossy())
    };
    let sweep = Sweep::parse_with(&text, &spec.display().to_string(), Some(dir), &read)
        .map_err(|e| KeptError::Spec(Box::new(e)))?;
    Ok((sweep, kept))
}
