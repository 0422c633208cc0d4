//! The `sim-host` command line: `run` and `check`.

use crate::agents::{ControllerKind, FloatType};
use crate::check;
use crate::hil::host::{Hil, HilOptions, Injection, RunFiles};
use crate::hil::HilMode;
use crate::report::{self, FinalEstimate, Summary};
use crate::scenario::{Scenario, ScenarioError};
use crate::sim::{self, ControllerBank, Ending, InProcess};
use clap::{Parser, Subcommand, ValueEnum};
use shared::AgentId;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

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
    Agent(AgentCli),
    /// Writes an N-agent scenario (directed ring plus random chords, time-varying delays on
    /// every edge) for scale studies.
    Generate {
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
    },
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

/// Where the controllers run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// Controllers called directly in the host process (fastest).
    InProcess,
    /// One controller process per agent over iceoryx2; time advances when all have answered.
    Lockstep,
    /// One controller process per agent over iceoryx2, host and agents at a fixed wall-clock rate.
    Realtime,
}

/// Set by Ctrl-C (SIGINT) or SIGTERM: the run stops after the current tick.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

#[derive(clap::Args, Debug)]
struct RunArgs {
    /// Scenario file (TOML); the built-in paper scenario when omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Simulated duration in seconds (overrides the scenario's).
    #[arg(long)]
    duration: Option<f64>,
    /// The paper's controller or the γ = 1 baseline ("controller 1").
    #[arg(long, value_enum, default_value_t = ControllerKind::Paper)]
    controller: ControllerKind,
    /// The controllers' float type (f32: as on a Cortex-M4F).
    #[arg(long, value_enum, default_value_t = FloatType::F64)]
    float: FloatType,
    /// Transport between the host and the controllers.
    #[arg(long, value_enum, default_value_t = Mode::Lockstep)]
    mode: Mode,
    /// Attach to agent processes started by hand (`sim-host agent --run NAME --agent I`) instead of
    /// spawning them.
    #[arg(long)]
    attach: bool,
    /// The run's name (iceoryx2 prefix); generated when omitted. Give it with `--attach`.
    #[arg(long)]
    run_name: Option<String>,
    /// Restart a lost controller process; it rejoins with fresh estimates.
    #[arg(long)]
    restart_faulted: bool,
    /// Ask for SCHED_FIFO, mlockall and CPU affinity (says what was permitted).
    #[arg(long)]
    rt: bool,
    /// Lockstep: ms to wait for an agent's answer before it is lost.
    #[arg(long, default_value_t = 1000)]
    agent_timeout_ms: u64,
    /// Realtime: consecutive late ticks before an agent is lost.
    #[arg(long, default_value_t = 100)]
    lost_after: u32,
    /// Realtime: the wall-clock rate in Hz (default: 1 / the scenario's period).
    #[arg(long)]
    rate: Option<f64>,
    /// Test hook: inject a fault, `nan:AGENT@TICK`, `badid:AGENT@TICK` or `kill:AGENT@TICK`.
    #[arg(long, hide = true)]
    inject: Vec<String>,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Skip the PNG figures (batch and timing runs).
    #[arg(long)]
    no_figures: bool,
}

#[derive(clap::Args, Debug)]
struct AgentCli {
    /// The run's name, as the host prints it (`--run-name` on the host).
    #[arg(long)]
    run: String,
    /// Which agent (1-based).
    #[arg(long)]
    agent: u16,
    /// The scenario the host runs (the built-in paper scenario when omitted).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// The paper's controller or the γ = 1 baseline.
    #[arg(long, value_enum, default_value_t = ControllerKind::Paper)]
    controller: ControllerKind,
    /// Lockstep or real time (must match the host).
    #[arg(long, value_enum, default_value_t = HilMode::Lockstep)]
    mode: HilMode,
    /// The core's float type (must match the host).
    #[arg(long, value_enum, default_value_t = FloatType::F64)]
    float: FloatType,
    /// Real-time period in ns (must match the host).
    #[arg(long, default_value_t = 1_000_000)]
    period_ns: u64,
    /// This process replaces a lost one.
    #[arg(long)]
    restarted: bool,
    /// Ask for SCHED_FIFO and mlockall.
    #[arg(long)]
    rt: bool,
}

fn agent(cli: AgentCli, allocations: fn() -> u64) -> ExitCode {
    let scenario = match load(cli.scenario.as_deref()) {
        Ok(s) => s,
        Err(e) => return fail_input(&e.to_string()),
    };
    let Some(agent) = AgentId::new(cli.agent).filter(|a| a.index() < scenario.agents.len()) else {
        return fail_input(&format!(
            "--agent {}: the scenario has agents 1..{}",
            cli.agent,
            scenario.agents.len()
        ));
    };
    if cli.rt {
        for n in crate::hil::clock::make_realtime(70, None) {
            eprintln!("agent {agent}: --rt: {n}");
        }
    }
    let args = crate::hil::agent::AgentArgs {
        run: cli.run,
        agent,
        scenario,
        controller: cli.controller,
        float: cli.float,
        mode: cli.mode,
        period_ns: cli.period_ns,
        restarted: cli.restarted,
    };
    match crate::hil::agent::run(args, allocations) {
        Ok(crate::hil::agent::Exit::Stopped) => ExitCode::SUCCESS,
        Ok(crate::hil::agent::Exit::HostGone) => {
            eprintln!("agent {agent}: the host is gone; stopped publishing, exiting");
            ExitCode::from(3)
        }
        Err(e) => {
            eprintln!("agent {agent}: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Parses the arguments and runs; the process's exit code. `allocations` reads the process's
/// allocation counter.
pub fn main(allocations: fn() -> u64) -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Agent(a) => agent(a, allocations),
        Command::Generate {
            agents,
            chords,
            seed,
            duration,
            out,
        } => {
            let g = crate::generate::Generate {
                agents,
                chords,
                seed,
                duration,
            };
            match crate::generate::generate(&g) {
                Ok((text, s)) => match std::fs::write(&out, text) {
                    Ok(()) => {
                        eprintln!(
                            "wrote {} ({} agents, {} edges)",
                            out.display(),
                            s.agents.len(),
                            s.edges().count()
                        );
                        ExitCode::SUCCESS
                    }
                    Err(e) => fail_input(&format!("{}: {e}", out.display())),
                },
                Err(e) => fail_input(&e),
            }
        }
        Command::Check { scenario, json } => match load(scenario.as_deref()) {
            Ok(s) => {
                let f = check::check(&s);
                if json {
                    println!(
                        "{}",
                        serde_json::to_string_pretty(&f).expect("findings serialize")
                    );
                } else {
                    print!("{}", f.render(&s));
                }
                ExitCode::SUCCESS
            }
            Err(e) => fail_input(&e.to_string()),
        },
        Command::Run(args) => run(args),
    }
}

fn load(path: Option<&Path>) -> Result<Scenario, ScenarioError> {
    match path {
        Some(p) => Scenario::load(p),
        None => Ok(Scenario::paper()),
    }
}

fn fail_input(msg: &str) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(2)
}

fn run(args: RunArgs) -> ExitCode {
    let mut scenario = match load(args.scenario.as_deref()) {
        Ok(s) => s,
        Err(e) => return fail_input(&e.to_string()),
    };
    if let Some(d) = args.duration {
        let ticks = d / scenario.period;
        if !(d.is_finite() && d >= scenario.period && (ticks - ticks.round()).abs() <= 1e-9 * ticks)
        {
            return fail_input(&format!(
                "--duration: must be a whole number of periods ({} s), got {d}",
                scenario.period
            ));
        }
        scenario.duration = d;
    }
    let hil = match args.mode {
        Mode::InProcess => None,
        Mode::Lockstep | Mode::Realtime => match hil_options(&scenario, &args) {
            Ok(o) => Some(o),
            Err(e) => return fail_input(&e),
        },
    };
    match execute(&scenario, &args, hil) {
        Ok(summary) if summary.complete => {
            eprintln!("{}", report::table(&summary));
            if summary.faulted {
                for f in summary.faults.iter().filter(|f| f.ticks > 0) {
                    eprintln!(
                        "warning: agent {} faulted on {} ticks (flags {:#x}, first at tick {:?}); see summary.json `faults`",
                        f.agent, f.ticks, f.flags, f.first_tick
                    );
                }
            }
            eprintln!("wrote {}", args.out.display());
            ExitCode::SUCCESS
        }
        Ok(summary) => {
            eprintln!(
                "error: run {}: {}; everything up to t = {} s is recorded in {} (summary marked partial)",
                summary.ending,
                summary.error.as_deref().unwrap_or(""),
                summary.simulated_s,
                args.out.display()
            );
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The controllers of a run, in this process or behind iceoryx2.
enum Bank {
    InProcess(InProcess),
    Hil(Box<Hil>),
}

impl Bank {
    fn as_bank(&mut self) -> &mut dyn ControllerBank {
        match self {
            Self::InProcess(b) => b,
            Self::Hil(b) => b.as_mut(),
        }
    }
}

fn parse_injection(s: &str) -> Result<Injection, String> {
    let bad = || format!("--inject `{s}`: expected nan|badid|kill:AGENT@TICK");
    let (kind, rest) = s.split_once(':').ok_or_else(bad)?;
    let (agent, tick) = rest.split_once('@').ok_or_else(bad)?;
    let agent = agent.parse().ok().and_then(AgentId::new).ok_or_else(bad)?;
    let tick = tick.parse().map_err(|_| bad())?;
    match kind {
        "nan" => Ok(Injection::Nan { agent, tick }),
        "badid" => Ok(Injection::BadId { agent, tick }),
        "kill" => Ok(Injection::Kill { agent, tick }),
        _ => Err(bad()),
    }
}

fn hil_options(scenario: &Scenario, args: &RunArgs) -> Result<HilOptions, String> {
    let period_ns = match args.rate {
        Some(hz) if hz.is_finite() && hz > 0.0 => (1e9 / hz).round() as u64,
        Some(hz) => return Err(format!("--rate: must be positive, got {hz}")),
        None => (scenario.period * 1e9).round() as u64,
    };
    let run = args.run_name.clone().unwrap_or_else(|| {
        format!(
            "{}-{}",
            std::process::id(),
            crate::hil::clock::now_ns() % 1_000_000_000
        )
    });
    if !run
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.')
    {
        return Err(format!(
            "--run-name `{run}`: use letters, digits, `-` and `.` only"
        ));
    }
    let agent_exe = std::env::current_exe().map_err(|e| format!("locating sim-host: {e}"))?;
    let scenario_file = match &args.scenario {
        Some(p) => Some(std::fs::canonicalize(p).map_err(|e| format!("{}: {e}", p.display()))?),
        None => None,
    };
    Ok(HilOptions {
        mode: if args.mode == Mode::Realtime {
            HilMode::Realtime
        } else {
            HilMode::Lockstep
        },
        run,
        attach: args.attach,
        restart_faulted: args.restart_faulted,
        timeout: std::time::Duration::from_millis(args.agent_timeout_ms),
        lost_after: args.lost_after.max(1),
        period_ns,
        rt: args.rt,
        scenario_file,
        controller: args.controller,
        float: args.float,
        agent_exe,
        injections: args
            .inject
            .iter()
            .map(|s| parse_injection(s))
            .collect::<Result<_, _>>()?,
    })
}

/// Runs `scenario` as `args` say and writes every output; a failed tick still writes the
/// outputs (marked partial) and is reported in the summary.
fn execute(
    scenario: &Scenario,
    args: &RunArgs,
    hil: Option<HilOptions>,
) -> Result<Summary, String> {
    let out = &args.out;
    // A second handler cannot be installed (tests run several runs in one process): keep the first.
    let _ = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst));
    // Declared before the bank, so dropped after it: removes the run's files once all is gone.
    let mut run_files = None;
    let mut bank = match hil {
        None => Bank::InProcess(InProcess::new(scenario, args.controller, args.float)?),
        Some(opts) => {
            run_files = Some(RunFiles::new(&opts.run)?);
            Bank::Hil(Box::new(Hil::start(
                opts,
                scenario.agents.len(),
                &INTERRUPTED,
            )?))
        }
    };
    // Only now, with the controllers running, are the outputs touched: a previous run's
    // summary, report and figures are removed so that nothing stale passes for this run's.
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    for stale in ["summary.json", "report.md"] {
        let _ = std::fs::remove_file(out.join(stale));
    }
    let _ = std::fs::remove_dir_all(out.join("figures"));
    let csv_path = out.join("timeseries.csv");
    let csv =
        std::fs::File::create(&csv_path).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let last = scenario.ticks();
    let bar = indicatif::ProgressBar::new(last + 1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ticks, {eta} left")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(format!("{} ({:?})", scenario.name, args.controller));
    let outcome = sim::simulate(scenario, bank.as_bank(), csv, |k| {
        if k % 500 == 0 {
            bar.set_position(k + 1);
        }
        !INTERRUPTED.load(Ordering::SeqCst)
    })
    .map_err(|e| format!("{}: {e}", csv_path.display()))?;
    bar.finish_and_clear();
    let hil = match &mut bank {
        Bank::Hil(h) => Some(h.summary()),
        Bank::InProcess(_) => None,
    };
    // Stops the agent processes and releases the shared memory before the outputs are written.
    drop(bank);
    drop(run_files);
    let (ending, metrics, series) = (&outcome.ending, &outcome.metrics, &outcome.series);

    let figures = if args.no_figures {
        Vec::new()
    } else {
        crate::figures::draw_all(
            &out.join("figures"),
            series,
            scenario.plant.theta_k(),
            &scenario.true_theta_d(),
        )
        .map_err(|e| format!("{}: drawing figures: {e}", out.join("figures").display()))?
        .iter()
        .filter_map(|p| p.file_name().map(|f| f.to_string_lossy().into_owned()))
        .collect()
    };
    let (ticks, simulated, wall) = (outcome.ticks, outcome.simulated_s, outcome.wall_s);
    let (complete, ending_name, error) = match ending {
        Ending::Complete => (true, "complete", None),
        Ending::Failed(e) => (false, "failed", Some(e.to_string())),
        Ending::Interrupted => (false, "interrupted", None),
    };
    let final_estimates = series
        .agents
        .iter()
        .enumerate()
        .filter_map(|(i, a)| {
            Some(FinalEstimate {
                agent: i as u16 + 1,
                theta_k: *a.theta_k.last()?,
                theta_d: a.theta_d.last()?.clone(),
            })
        })
        .collect();
    let summary = Summary {
        complete,
        ending: ending_name.into(),
        error,
        scenario: scenario.name.clone(),
        controller: args.controller,
        float: args.float,
        mode: args
            .mode
            .to_possible_value()
            .map(|v| v.get_name().to_owned())
            .unwrap_or_default(),
        form: match scenario.form {
            controller::Form::Literal => "literal",
            controller::Form::ChainRule => "chain-rule",
        }
        .into(),
        parameterization: format!("{:?}", scenario.parameterization).to_lowercase(),
        period_s: scenario.period,
        duration_s: scenario.duration,
        simulated_s: simulated,
        ticks,
        checkpoints: metrics.checkpoints.clone(),
        convergence: metrics.convergence(),
        first_non_finite_tick: metrics.first_non_finite(),
        true_theta_k: scenario.plant.theta_k(),
        true_theta_d: scenario.true_theta_d(),
        final_estimates,
        graph: check::check(scenario),
        network: outcome.edge_stats.clone(),
        faulted: outcome.faults.iter().any(|f| f.ticks > 0),
        faults: outcome.faults.clone(),
        hil,
        wall_time_s: wall,
        real_time_factor: simulated / wall.max(1e-12),
    };
    let json = serde_json::to_string_pretty(&summary).expect("summary serializes");
    let path = out.join("summary.json");
    std::fs::write(&path, json).map_err(|e| format!("{}: {e}", path.display()))?;
    let path = out.join("report.md");
    std::fs::write(&path, report::markdown(&summary, &figures))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(summary)
}
