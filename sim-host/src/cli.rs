//! The command line: `run`, `agent`, `check`, `generate`. Bad input exits with 2 and a message
//! naming the place; a run that fails after it started exits with 1.

use clap::{Parser, Subcommand};
use hil::HilMode;
use report::{error_chain, Mode, Neighbours, Trigger, Wait};
use scenario::{Scenario, ScenarioError};
use sim::{ControllerKind, FloatType};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Adaptive task-space cooperative tracking of networked robot arms: the host side.
#[derive(Parser, Debug)]
#[command(name = "sim-host", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Runs a scenario and writes timeseries.csv, summary.json, figures/ and report.md.
    Run(RunArgs),
    /// One agent's controller as its own process, talking to a host run only through iceoryx2.
    /// Spawned by `run --mode lockstep|realtime`, or started by hand for `run --attach`.
    Agent(AgentArgs),
    /// Writes an N-agent scenario (directed ring plus random chords, time-varying delays on
    /// every edge, the paper's arm, gains and trajectory) for scale studies.
    Generate(GenerateArgs),
    /// Runs a sweep file's samples in parallel (Monte Carlo over initial estimates, delays, gains,
    /// controllers, …) and writes sweep.csv, summary.json, report.md and figures.
    Sweep(SweepArgs),
    /// Validates a scenario and prints its graph, delay and gain findings.
    Check {
        /// Scenario file (TOML); the built-in paper scenario when omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Print the findings as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// Where a run's scenario comes from: the same flags on `run` and on `agent`, so that a host
/// hands its agents exactly what it read (and each side's digest of it must match the other's).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ScenarioArgs {
    /// Scenario file (TOML); the built-in paper scenario when omitted.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Simulated duration in seconds (overrides the scenario's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Reproduce sample `--sample K` of the sweep in this folder (its own sweep.toml and
    /// base.toml) instead of `--scenario`; `run` writes sweep-row.csv next to the usual outputs.
    #[arg(long, value_name = "DIR", requires = "sample")]
    pub from_sweep: Option<PathBuf>,
    /// With `--from-sweep`: the sample number (the `sample` column of sweep.csv).
    #[arg(long, value_name = "K", requires = "from_sweep")]
    pub sample: Option<u64>,
}

/// `sim-host run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The scenario.
    #[command(flatten)]
    pub source: ScenarioArgs,
    /// The paper's controller or the γ = 1 baseline ("controller 1").
    #[arg(long, value_enum, default_value_t = ControllerKind::Paper)]
    pub controller: ControllerKind,
    /// The controllers' float type (f32: as on a Cortex-M4F).
    #[arg(long, value_enum, default_value_t = FloatType::F64)]
    pub float: FloatType,
    /// Where the controllers run.
    #[arg(long, value_enum, default_value_t = Mode::Lockstep)]
    pub mode: Mode,
    /// Attach to agent processes started by hand (`sim-host agent --run NAME --agent I`)
    /// instead of spawning them.
    #[arg(long)]
    pub attach: bool,
    /// The run's name (iceoryx2 prefix); generated when omitted. Give it with `--attach`.
    #[arg(long)]
    pub run_name: Option<String>,
    /// The run's session token (drawn at random when omitted); agents started by hand for
    /// `--attach` must be given the same.
    #[arg(long)]
    pub token: Option<u64>,
    /// Agents that run on other hosts, started there by hand (the host prints their command)
    /// and reached through `sim-link` on both hosts: agent numbers separated by commas, or
    /// `all`. They use publish-subscribe topics and iceoryx2 events, which the link relays
    /// (so the run waits with `--wait event`); docs/HIL.md, "Across hosts".
    #[arg(long, value_name = "AGENTS")]
    pub remote: Option<String>,
    /// Restart a lost controller process; it rejoins with fresh estimates.
    #[arg(long)]
    pub restart_faulted: bool,
    /// Ask for SCHED_FIFO, mlockall and CPU affinity (says what was permitted).
    #[arg(long)]
    pub rt: bool,
    /// Lockstep: ms to wait for an agent's answer before it is lost (default 1000).
    #[arg(long)]
    pub agent_timeout_ms: Option<u64>,
    /// Realtime: consecutive late ticks before an agent is lost (default 100).
    #[arg(long)]
    pub lost_after: Option<u32>,
    /// Realtime: the wall-clock rate in Hz (default: 1 / the scenario's period).
    #[arg(long)]
    pub rate: Option<f64>,
    /// How host and agents wait for each other (default spin-then-wait; docs/HIL.md compares
    /// them).
    #[arg(long, value_enum)]
    pub wait: Option<Wait>,
    /// Realtime: what makes an agent step: its own clock (default) or the input's arrival.
    #[arg(long, value_enum)]
    pub trigger: Option<Trigger>,
    /// Who carries the neighbour samples: the host's network emulator (default) or, realtime
    /// only, the agents themselves, peer to peer (docs/HIL.md).
    #[arg(long, value_enum)]
    pub neighbours: Option<Neighbours>,
    /// Agents whose controller is the firmware image on a Cortex-M4F under QEMU, one QEMU each,
    /// over a serial link (processor in the loop): agent numbers separated by commas, or `all`.
    #[arg(long, value_name = "AGENTS")]
    pub firmware: Option<String>,
    /// The image `--firmware` agents boot (default: the `pil` image of
    /// `cd firmware && cargo build --release`).
    #[arg(long, value_name = "PATH")]
    pub firmware_image: Option<PathBuf>,
    /// An agent whose controller is the firmware on a board behind a serial port (921,600 baud,
    /// 8N1), as AGENT=PORT (e.g. `1=/dev/ttyUSB0`); once per such agent.
    #[arg(long, value_name = "AGENT=PORT")]
    pub firmware_serial: Vec<String>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Skip the PNG figures (batch and timing runs).
    #[arg(long)]
    pub no_figures: bool,
    /// Write into a non-empty `--out` folder that holds no previous run (nothing in it is
    /// removed; files of the same names are replaced).
    #[arg(long)]
    pub force: bool,
}

/// `sim-host agent`.
#[derive(clap::Args, Debug)]
pub struct AgentArgs {
    /// The run's name, as the host prints it (`--run-name` on the host).
    #[arg(long)]
    pub run: String,
    /// Which agent (1-based).
    #[arg(long)]
    pub agent: u16,
    /// The scenario the host runs, given as the host was given it (the host prints the flags).
    #[command(flatten)]
    pub source: ScenarioArgs,
    /// The paper's controller or the γ = 1 baseline.
    #[arg(long, value_enum, default_value_t = ControllerKind::Paper)]
    pub controller: ControllerKind,
    /// Lockstep or real time (must match the host).
    #[arg(long, value_enum, default_value_t = HilMode::Lockstep)]
    pub mode: HilMode,
    /// The core's float type (must match the host).
    #[arg(long, value_enum, default_value_t = FloatType::F64)]
    pub float: FloatType,
    /// Real-time period in ns (must match the host).
    #[arg(long, default_value_t = 1_000_000)]
    pub period_ns: u64,
    /// How it waits for input and wakes the host (must match the host).
    #[arg(long, value_enum, default_value_t = Wait::default())]
    pub wait: Wait,
    /// Realtime: what makes it step (as the host says).
    #[arg(long, value_enum, default_value_t = Trigger::default())]
    pub trigger: Trigger,
    /// Who carries its neighbours' samples (as the host says): peer, it reads them itself.
    #[arg(long, value_enum, default_value_t = Neighbours::default())]
    pub neighbours: Neighbours,
    /// The run's session token, as the host prints it (`--token` on the host).
    #[arg(long)]
    pub token: u64,
    /// Which process of this agent this is: 0 for the first, +1 for each restart.
    #[arg(long, default_value_t = 0)]
    pub incarnation: u32,
    /// Ask for SCHED_FIFO and mlockall.
    #[arg(long)]
    pub rt: bool,
    /// The controller is this firmware image under QEMU (processor in the loop), not the core
    /// in this process.
    #[arg(long, value_name = "PATH", conflicts_with = "firmware_serial")]
    pub firmware_image: Option<PathBuf>,
    /// The controller is the firmware on a board behind this serial port (921,600 baud, 8N1).
    #[arg(long, value_name = "PORT")]
    pub firmware_serial: Option<PathBuf>,
}

/// `sim-host sweep`.
#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// The sweep file (TOML; scenarios/sweeps/ has examples).
    #[arg(long)]
    pub spec: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Threads (0: one per CPU).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// Skip the PNG figures.
    #[arg(long)]
    pub no_figures: bool,
    /// Write into a non-empty `--out` folder that holds no previous run.
    #[arg(long)]
    pub force: bool,
}

/// `sim-host generate`.
#[derive(clap::Args, Debug)]
pub struct GenerateArgs {
    /// Number of agents.
    #[arg(long)]
    agents: usize,
    /// Extra random incoming edges per agent besides the ring's.
    #[arg(long, default_value_t = 2)]
    chords: usize,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated duration written into the scenario, s.
    #[arg(long, default_value_t = 20.0)]
    duration: f64,
    /// Output file.
    #[arg(long)]
    out: PathBuf,
    /// Replace `--out` if it exists.
    #[arg(long)]
    force: bool,
}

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
    /// A file the program reads, refused by the gate ([`gate`]).
    #[error("{}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        cause: gate::ReadError,
    },
    /// A firmware image that cannot be booted.
    #[error("{flag}")]
    Firmware {
        /// The flag that named it.
        flag: &'static str,
        /// Why.
        #[source]
        cause: hil::firmware::FirmwareError,
    },
    /// A file a sweep's folder keeps that is not as the sweep wrote it.
    #[error("{}:{line}: {message}", path.display())]
    Kept {
        /// The list of the kept files' digests.
        path: PathBuf,
        /// Its line.
        line: usize,
        /// What is wrong.
        message: String,
    },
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
    report::say!("error: {}", error_chain(e));
    ExitCode::from(code)
}

fn generate(g: GenerateArgs) -> Result<(), InputError> {
    let spec = scenario::generate::Generate {
        agents: g.agents,
        chords: g.chords,
        seed: g.seed,
        duration: g.duration,
    };
    crate::outputs::check_file(&g.out, g.force)?;
    let (text, s) = scenario::generate::generate(&spec)?;
    crate::outputs::write_file(&g.out, text.as_bytes())?;
    report::say!(
        "wrote {} ({} agents, {} edges)",
        g.out.display(),
        s.agents.len(),
        s.edges().count()
    );
    Ok(())
}

fn check(scenario: Option<&Path>, json: bool) -> Result<(), InputError> {
    let s = load(scenario)?;
    let f = scenario::check::check(&s);
    let text = if json {
        serde_json::to_string_pretty(&f).expect("findings serialize") + "\n"
    } else {
        f.render(&s)
    };
    // A reader that stops early (`| head`) is not an error of ours.
    match std::io::Write::write_all(&mut std::io::stdout().lock(), text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(InputError::File {
            path: PathBuf::from("(standard output)"),
            cause: e,
        }),
        _ => Ok(()),
    }
}

/// Parses the arguments and runs; the process's exit code. `allocations` reads the process's
/// allocation counter.
pub fn main(allocations: fn() -> u64) -> ExitCode {
    let cli = Cli::parse();
    let done = match cli.command {
        Command::Agent(a) => return crate::agent::main(a, allocations),
        Command::Run(args) => return crate::run::main(args, allocations),
        Command::Sweep(a) => return crate::sweep::main(a),
        Command::Generate(g) => generate(g),
        Command::Check { scenario, json } => check(scenario.as_deref(), json),
    };
    match done {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(&e, 2),
    }
}
