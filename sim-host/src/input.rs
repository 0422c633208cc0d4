//! What every subcommand reads from its command line and files, checked where it enters: the
//! scenario (a file, the built-in one, or a sweep's sample), the flags shared by the host and
//! its agents, and the one way bad input is reported (exit 2, before any output is touched).

use crate::cli::ScenarioArgs;
use scenario::{Scenario, ScenarioError};
use sim::{ControllerKind, FloatType};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Bad input: a flag or a file. Exit code 2, before any output is touched.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// A scenario that does not validate.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A flag out of range.
    #[error("{flag}: {message}")]
    Flag {
        /// The flag.
        flag: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A file named on the command line that cannot be opened.
    #[error("{}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        cause: std::io::Error,
    },
    /// An output folder that cannot be used.
    #[error(transparent)]
    Output(#[from] crate::outputs::OutputError),
    /// A scenario that cannot be generated.
    #[error("generate")]
    Generate(#[from] scenario::generate::GenerateError),
    /// A `--duration` that does not fit the scenario's period.
    #[error("--duration")]
    Duration(#[from] scenario::DurationError),
    /// A sweep file that cannot be used.
    #[error(transparent)]
    Sweep(#[from] sweep::SpecError),
    /// A firmware image that cannot be booted.
    #[error("{flag}")]
    Firmware {
        /// The flag that named it.
        flag: &'static str,
        /// Why.
        #[source]
        cause: pil_host::FirmwareError,
    },
    /// An agent's command line that cannot be written (a path that is not UTF-8).
    #[error("--agent-commands: an agent's command line")]
    AgentLine(#[source] settings::flags::FlagError),
    /// HIL settings that cannot act together.
    #[error(transparent)]
    Rule(#[from] hil::RuleError),
    /// A `--shard K/N` that does not cut the sweep.
    #[error("--shard")]
    Shard(#[source] sweep::shard::ShardError),
    /// A `--shard auto` the scheduler's environment cannot answer.
    #[error("--shard auto")]
    ShardEnv(#[source] sweep::shard::EnvError),
    /// Shard folders that do not merge into one sweep.
    #[error("sweep-merge")]
    Merge(#[from] sweep::shard::MergeError),
    /// A file a sweep's folder keeps that is not as the sweep wrote it.
    #[error(transparent)]
    Kept(#[from] sweep::folder::KeptError),
    /// An output file a flag names that cannot be written there (`--mcap`).
    #[cfg(feature = "recording")]
    #[error("{flag}")]
    OutputFile {
        /// The flag.
        flag: &'static str,
        /// Why.
        #[source]
        cause: crate::outputs::OutputError,
    },
    /// A recording that cannot start (`--foxglove`'s port).
    #[cfg(feature = "recording")]
    #[error(transparent)]
    Recording(#[from] telemetry::OpenError),
}

impl InputError {
    /// A bad `flag`.
    pub fn flag(flag: &'static str, message: impl Into<String>) -> Self {
        Self::Flag {
            flag,
            message: message.into(),
        }
    }
}

/// The scenario at `path`, or the built-in paper scenario.
pub fn load(path: Option<&Path>) -> Result<Scenario, ScenarioError> {
    match path {
        Some(p) => Scenario::load(p),
        None => Ok(Scenario::paper()),
    }
}

/// Prints `e` with its causes; exit code `code`.
pub fn fail(e: &(dyn std::error::Error + 'static), code: u8) -> ExitCode {
    report::say!("error: {}", report::error_chain(e));
    ExitCode::from(code)
}

/// A sample of a sweep being reproduced (`--from-sweep DIR --sample K`).
pub struct FromSweep {
    /// The sweep.
    pub sweep: sweep::Sweep,
    /// Which of its runs.
    pub job: sweep::Job,
    /// The values its sample drew.
    pub values: Vec<(String, toml::Value)>,
}

/// Sample `src.sample` of the sweep in `dir`, as the sweep ran it with `controller` in
/// `float`: its scenario and which run of the sweep this is. Flags that would change the run
/// are refused.
fn from_sweep(
    dir: &Path,
    src: &ScenarioArgs,
    controller: ControllerKind,
    float: FloatType,
) -> Result<(Scenario, FromSweep), InputError> {
    let (sweep, _) = sweep::folder::load(dir)?;
    for (flag, given) in [
        ("--scenario", src.scenario.is_some()),
        ("--duration", src.duration.is_some()),
    ] {
        if given {
            return Err(InputError::flag(
                flag,
                "cannot change a sweep's sample (--from-sweep)",
            ));
        }
    }
    let k = src
        .sample
        .expect("clap requires --sample with --from-sweep");
    let samples = sweep.total_samples();
    if k >= samples {
        return Err(InputError::flag(
            "--sample",
            format!("{k}: the sweep has samples 0..{}", samples - 1),
        ));
    }
    if !sweep.controllers.contains(&controller) {
        return Err(InputError::flag(
            "--controller",
            "this sweep did not run that controller",
        ));
    }
    if sweep.float != float {
        return Err(InputError::flag(
            "--float",
            format!("the sweep ran {}", settings::flag_value(&sweep.float)),
        ));
    }
    let (scenario, values) = sweep.scenario(k);
    let job = sweep.job(k, controller);
    Ok((scenario?, FromSweep { sweep, job, values }))
}

/// The scenario `src` names (a file, or the built-in paper scenario, with `--duration`
/// applied; or a sweep's sample, run with `controller` in `float`): the one home of reading a
/// run's scenario, for the host and its agent processes alike.
pub fn scenario(
    src: &ScenarioArgs,
    controller: ControllerKind,
    float: FloatType,
) -> Result<(Scenario, Option<FromSweep>), InputError> {
    if let Some(dir) = &src.from_sweep {
        return from_sweep(dir, src, controller, float).map(|(s, f)| (s, Some(f)));
    }
    plain_scenario(src).map(|s| (s, None))
}

fn plain_scenario(src: &ScenarioArgs) -> Result<Scenario, InputError> {
    let scenario = load(src.scenario.as_deref())?;
    let Some(d) = src.duration else {
        return Ok(scenario);
    };
    let all = scenario.checkpoints.clone();
    let shorter = scenario.with_duration(d)?;
    let dropped: Vec<f64> = all
        .into_iter()
        .filter(|c| !shorter.checkpoints.contains(c))
        .collect();
    if !dropped.is_empty() {
        report::say!("note: --duration {d}: the scenario's checkpoints {dropped:?} s lie beyond it and are not reported");
    }
    Ok(shorter)
}

/// `value` of `flag` within `range`.
pub fn within<T: PartialOrd + std::fmt::Display + Copy>(
    flag: &'static str,
    value: T,
    range: std::ops::RangeInclusive<T>,
) -> Result<T, InputError> {
    if range.contains(&value) {
        Ok(value)
    } else {
        Err(InputError::flag(
            flag,
            format!(
                "must lie in {}..={}, got {value}",
                range.start(),
                range.end()
            ),
        ))
    }
}

/// The period in ns of a wall-clock rate `hz`, refused outside [`settings::RATE_HZ`].
pub fn rate_period_ns(flag: &'static str, hz: f64) -> Result<u64, InputError> {
    if !hz.is_finite() {
        return Err(InputError::flag(flag, format!("must be finite, got {hz}")));
    }
    Ok((1e9 / within(flag, hz, settings::RATE_HZ)?).round() as u64)
}
