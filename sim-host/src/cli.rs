//! The command line's shape: `run`, `agent`, `sweep`, `generate`, `check` and their flags (clap);
//! nothing here acts on them. Bad input exits with 2 and a message naming the place
//! (the `input` module); a run that fails after it started exits with 1.

use clap::{Parser, Subcommand};
pub use settings::{AgentArgs, ScenarioArgs};
use settings::{ControllerKind, FloatType, Mode, Neighbours, Trigger, Wait};
use std::path::PathBuf;

/// Adaptive task-space cooperative tracking of networked robot arms: the host side.
#[derive(Parser, Debug)]
#[command(name = "sim-host", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Runs a scenario and writes timeseries.csv, summary.json, figures/ and report.md.
    Run(RunArgs),
    /// One agent's controller as its own process, talking to a host run only through iceoryx2.
    /// Spawned by `run --mode lockstep|realtime`, or started by hand for `run --attach`.
    #[command(name = hil::supervisor::AGENT_SUBCOMMAND)]
    Agent(AgentArgs),
    /// Writes an N-agent scenario (directed ring plus random chords, time-varying delays on
    /// every edge, the paper's arm, gains and trajectory) for scale studies.
    Generate(GenerateArgs),
    /// Runs a sweep file's samples in parallel (Monte Carlo over initial estimates, delays, gains,
    /// controllers, …) and writes sweep.csv, summary.json, report.md and figures.
    Sweep(SweepArgs),
    /// Merges the shard folders of one sweep (`sweep --shard K/N`, run anywhere) into the
    /// sweep's folder: sweep.csv byte for byte the one-machine sweep's, summary.json, report.md,
    /// figures.
    SweepMerge(SweepMergeArgs),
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

/// Where `--foxglove` serves when given without an address (Foxglove's own default port).
pub const DEFAULT_FOXGLOVE: &str = "127.0.0.1:8765";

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
    #[arg(long, value_enum, default_value_t = Mode::LOCKSTEP)]
    pub mode: Mode,
    /// Attach to agent processes started by hand (`sim-host agent --run NAME --agent I`)
    /// instead of spawning them.
    #[arg(long)]
    pub attach: bool,
    /// The run's name (iceoryx2 prefix); generated when omitted. Give it with `--attach`.
    #[arg(long, value_parser = settings::run_name)]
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
    /// With `--attach` or `--remote`: write into DIR, for each agent started by hand,
    /// `agentI.args` (the `sim-host` arguments that start it, each ended by a NUL byte), then
    /// `agents` (their numbers, one a line) once all are there: for scripts that start them.
    #[arg(long, value_name = "DIR")]
    pub agent_commands: Option<PathBuf>,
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
    /// Agents whose controller is the firmware image under QEMU (`--firmware-board`), one QEMU each,
    /// over a serial link (processor in the loop): agent numbers separated by commas, or `all`.
    #[arg(long, value_name = "AGENTS")]
    pub firmware: Option<String>,
    /// The image `--firmware` agents boot (default: the `pil` image of
    /// `cd firmware && cargo build --release`).
    #[arg(long, value_name = "PATH")]
    pub firmware_image: Option<PathBuf>,
    /// The QEMU board `--firmware` agents boot on (default `mps2-an386`, the Cortex-M4F); the
    /// default image is that board's build in the run's `--float` where the board has one, else
    /// in the board's own float (docs/PORTING.md's matrix).
    #[arg(long, value_enum, value_name = "BOARD")]
    pub firmware_board: Option<settings::Board>,
    /// An agent whose controller is the firmware on a board behind a serial port (921,600 baud,
    /// 8N1), as AGENT=PORT (e.g. `1=/dev/ttyUSB0`); once per such agent.
    #[arg(long, value_name = "AGENT=PORT")]
    pub firmware_serial: Vec<String>,
    /// Also record the run into an MCAP file for Foxglove: the arms in 3D, per-agent and
    /// per-edge plots, HIL figures and events (README, "Watching a run"); its folder must exist.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Lockstep and realtime: serve the same channels live over the Foxglove WebSocket protocol
    /// at ADDR (default 127.0.0.1:8765; port 0 picks a free one); a slow viewer's messages are
    /// dropped and counted, never waited for.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_FOXGLOVE)]
    pub foxglove: Option<std::net::SocketAddr>,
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

/// `sim-host sweep`.
#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// The sweep file (TOML; scenarios/sweeps/ has examples).
    #[arg(long)]
    pub spec: PathBuf,
    #[command(flatten)]
    pub output: SweepOutput,
    /// Threads (0: one per CPU).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// Run only shard K of N (1-based) into a shard folder, for `sweep-merge`: `K/N`; `auto`
    /// (a Slurm array's tasks are the shards: K from SLURM_ARRAY_TASK_ID counted from
    /// SLURM_ARRAY_TASK_MIN, N = SLURM_ARRAY_TASK_COUNT); or `auto/N` (K = SLURM_ARRAY_TASK_ID,
    /// or Kubernetes' JOB_COMPLETION_INDEX + 1).
    #[arg(long, value_name = "K/N|auto|auto/N")]
    pub shard: Option<sweep::shard::ShardArg>,
}

/// `sim-host sweep-merge`.
#[derive(clap::Args, Debug)]
pub struct SweepMergeArgs {
    /// The shard folders (`sweep --shard K/N --out DIR`), every shard of the sweep once, in any
    /// order.
    #[arg(required = true, value_name = "SHARD_DIR")]
    pub shards: Vec<PathBuf>,
    #[command(flatten)]
    pub output: SweepOutput,
}

/// Where `sweep` and `sweep-merge` write (a sweep's folder, or with `--shard` a shard's).
#[derive(clap::Args, Debug)]
pub struct SweepOutput {
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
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
    pub agents: usize,
    /// Extra random incoming edges per agent besides the ring's.
    #[arg(long, default_value_t = 2)]
    pub chords: usize,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulated duration written into the scenario, s.
    #[arg(long, default_value_t = 20.0)]
    pub duration: f64,
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub force: bool,
}
