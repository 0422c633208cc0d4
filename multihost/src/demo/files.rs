//! The files between the demo and the host: the agent commands the host writes for host B
//! (`--agent-commands`), the in-process reference's CSV the lockstep one must equal, and the
//! processes' output a failure shows.

use super::{args::Plan, hosts::Hosts, DemoArgs, DemoError, Md5Digest, IN_PROCESS, LOGS, RUN};
use md5::{Digest, Md5};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The in-process run of the same scenario, whose CSV the demo's must equal byte for byte.
pub(super) fn compare_with_in_process(
    args: &DemoArgs,
    plan: &Plan,
    hosts: &Hosts,
) -> Result<Md5Digest, DemoError> {
    let dir = args.out.join(IN_PROCESS);
    let log = hosts.logs.join("in-process.log");
    let (file, err) = output_to(&log)?;
    let status = Command::new(&plan.sim_host)
        .args(["run", "--mode", "in-process"])
        .args(args.run_flags(plan))
        .arg("--out")
        .arg(&dir)
        .stdin(Stdio::null())
        .stdout(file)
        .stderr(err)
        .status()
        .map_err(|cause| DemoError::Spawn {
            what: format!("{} (the in-process reference)", plan.sim_host.display()),
            cause,
        })?;
    if !status.success() {
        return Err(DemoError::Reference { status, log });
    }
    let read = |path: PathBuf| std::fs::read(&path).map_err(|cause| DemoError::Io { path, cause });
    let ours = args.out.join(RUN).join("timeseries.csv");
    let reference = dir.join("timeseries.csv");
    let (a, b) = (read(ours.clone())?, read(reference.clone())?);
    if a != b {
        return Err(DemoError::Differs {
            where_: hosts.where_(),
            ours,
            reference,
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&log);
    Ok(Md5Digest(Md5::digest(&a).into()))
}

/// A process's stdout and stderr, both to the file at `path` (made anew).
pub(super) fn output_to(path: &Path) -> Result<(Stdio, Stdio), DemoError> {
    let io = |cause| DemoError::Io {
        path: path.to_path_buf(),
        cause,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let err = file.try_clone().map_err(io)?;
    Ok((file.into(), err.into()))
}

/// The agents the host listed for host B (one number a line).
pub(super) fn agent_list(path: &Path) -> Result<Vec<u32>, DemoError> {
    let text = std::fs::read_to_string(path).map_err(|cause| DemoError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let bad = || DemoError::AgentCommands {
        path: path.to_path_buf(),
        why: "not one agent number a line",
    };
    let list: Vec<u32> = text
        .lines()
        .map(|l| l.trim().parse().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    if list.is_empty() {
        return Err(bad());
    }
    Ok(list)
}

/// An agent's arguments, each ended by NUL.
pub(super) fn agent_command(path: &Path) -> Result<Vec<OsString>, DemoError> {
    use std::os::unix::ffi::OsStringExt;
    let bytes = std::fs::read(path).map_err(|cause| DemoError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let Some(body) = bytes.strip_suffix(&[0]) else {
        return Err(DemoError::AgentCommands {
            path: path.to_path_buf(),
            why: "not arguments each ended by NUL",
        });
    };
    Ok(body
        .split(|&b| b == 0)
        .map(|a| OsString::from_vec(a.to_vec()))
        .collect())
}

/// The last `lines` lines of every process's output in `out`'s [`LOGS`], for a failure's report.
pub fn log_tails(out: &Path, lines: usize) -> String {
    let mut files: Vec<PathBuf> = std::fs::read_dir(out.join(LOGS))
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.is_file())
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    let mut s = String::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap_or_default();
        let all: Vec<&str> = text.lines().collect();
        s.push_str(&format!("--- {}\n", f.display()));
        for l in &all[all.len().saturating_sub(lines)..] {
            s.push_str(l);
            s.push('\n');
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `bytes` in a file of its own, read back by `read`.
    fn through_a_file<T>(
        bytes: &[u8],
        read: fn(&Path) -> Result<T, DemoError>,
    ) -> Result<T, DemoError> {
        static FILES: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = FILES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!("multihost-files-{}-{n}", std::process::id()));
        std::fs::write(&path, bytes).unwrap();
        let r = read(&path);
        std::fs::remove_file(path).unwrap();
        r
    }

    #[test]
    fn an_agents_command_is_its_arguments_each_ended_by_nul() {
        let args = through_a_file(b"agent\0--run\0a b\0\0", agent_command).unwrap();
        assert_eq!(args, ["agent", "--run", "a b", ""]);
        for bad in [&b""[..], b"agent\0--run"] {
            assert!(
                matches!(
                    through_a_file(bad, agent_command),
                    Err(DemoError::AgentCommands { .. })
                ),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn the_agent_list_is_one_number_a_line() {
        assert_eq!(through_a_file(b"4\n5\n6\n", agent_list).unwrap(), [4, 5, 6]);
        for bad in [&b""[..], b"4\nfive\n", b"-1\n"] {
            assert!(
                matches!(
                    through_a_file(bad, agent_list),
                    Err(DemoError::AgentCommands { .. })
                ),
                "{bad:?}"
            );
        }
    }
}
