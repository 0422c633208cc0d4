//! The `sim-host` command line: `run` and `check`.

use crate::agents::ControllerKind;
use crate::check;
use crate::report::{self, FinalEstimate, Summary};
use crate::scenario::{Scenario, ScenarioError};
use crate::sim::{self, Ending, InProcess};
use clap::{Parser, Subcommand, ValueEnum};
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
    /// Controllers called directly in the host process.
    InProcess,
}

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
    /// Transport between the host and the controllers.
    #[arg(long, value_enum, default_value_t = Mode::InProcess)]
    mode: Mode,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Skip the PNG figures (batch and timing runs).
    #[arg(long)]
    no_figures: bool,
}

/// Parses the arguments and runs; the process's exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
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
        if !(d.is_finite() && d >= scenario.period) {
            return fail_input(&format!(
                "--duration: must be at least one period ({} s), got {d}",
                scenario.period
            ));
        }
        scenario.duration = d;
    }
    match execute(&scenario, &args) {
        Ok(summary) if summary.complete => {
            eprintln!("{}", report::table(&summary));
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

/// Runs `scenario` as `args` say and writes every output; a failed tick still writes the
/// outputs (marked partial) and is reported in the summary.
fn execute(scenario: &Scenario, args: &RunArgs) -> Result<Summary, String> {
    let out = &args.out;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    let csv_path = out.join("timeseries.csv");
    let csv =
        std::fs::File::create(&csv_path).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let mut bank = match args.mode {
        Mode::InProcess => InProcess::new(scenario, args.controller)?,
    };
    let last = scenario.ticks();
    let bar = indicatif::ProgressBar::new(last + 1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ticks, {eta} left")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(format!("{} ({:?})", scenario.name, args.controller));
    let outcome = sim::simulate(scenario, &mut bank, csv, |k| {
        if k % 500 == 0 {
            bar.set_position(k + 1);
        }
        true
    })
    .map_err(|e| format!("{}: {e}", csv_path.display()))?;
    bar.finish_and_clear();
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
