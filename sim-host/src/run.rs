//! `sim-host run`: checks every flag, builds the bank of controllers (in process or over
//! iceoryx2), runs the tick loop, then writes the outputs. Outputs are touched only once the
//! controllers are running, so a rejected run leaves a previous run's files alone.

use crate::cli::RunArgs;
use crate::input::{fail, rate_period_ns, scenario, FromSweep, InputError};
use crate::outputs::{OutputError, Outputs};
use crate::recording;
use hil::supervisor::AgentCommand;
use hil::{Hil, HilError, HilOptions, RunFiles};
use report::{RunSetup, Summary};
use scenario::Scenario;
use settings::HilMode;
use shared::AgentId;
use sim::agents::BuildError;
use sim::{ControllerBank, InProcess, Outcome};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set by Ctrl-C (SIGINT) or SIGTERM: the run stops after the current tick.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Rows of progress between redraws of the bar.
const PROGRESS_EVERY: u64 = 500;

/// A run that started and then failed (exit code 1).
#[derive(Debug, thiserror::Error)]
enum RunError {
    #[error(transparent)]
    Outputs(#[from] OutputError),
    #[error(transparent)]
    Build(#[from] BuildError),
    #[error("hardware in the loop")]
    Hil(#[from] HilError),
    #[error("{}", path.display())]
    Output {
        path: PathBuf,
        #[source]
        cause: std::io::Error,
    },
    #[error(transparent)]
    Figures(#[from] report::figures::FigureError),
    #[error("the recording (--mcap, --foxglove)")]
    Recording(#[from] crate::recording::RecordingError),
}

fn output_error(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |cause| RunError::Output {
        path: path.to_path_buf(),
        cause,
    }
}

/// The flags that only a HIL mode uses, and whether each was given.
fn hil_flags(args: &RunArgs) -> [(&'static str, bool); 18] {
    [
        ("--foxglove", args.foxglove.is_some()),
        ("--remote", args.remote.is_some()),
        ("--agent-commands", args.agent_commands.is_some()),
        ("--neighbours", args.neighbours.is_some()),
        ("--wait", args.wait.is_some()),
        ("--trigger", args.trigger.is_some()),
        ("--firmware", args.firmware.is_some()),
        ("--firmware-serial", !args.firmware_serial.is_empty()),
        ("--firmware-image", args.firmware_image.is_some()),
        ("--firmware-board", args.firmware_board.is_some()),
        ("--attach", args.attach),
        ("--run-name", args.run_name.is_some()),
        ("--token", args.token.is_some()),
        ("--restart-faulted", args.restart_faulted),
        ("--rt", args.rt),
        ("--agent-timeout-ms", args.agent_timeout_ms.is_some()),
        ("--lost-after", args.lost_after.is_some()),
        ("--rate", args.rate.is_some()),
    ]
}

/// The HIL set-up the flags ask for (`None` in process): the flags parsed here, the rules
/// between them `hil::Request::validate`'s, then the files they name checked.
fn hil_options(
    scenario: &Scenario,
    args: &RunArgs,
    allocations: fn() -> u64,
) -> Result<Option<HilOptions>, InputError> {
    let Some(mode) = args.mode.hil() else {
        if let Some((flag, _)) = hil_flags(args).into_iter().find(|(_, given)| *given) {
            return Err(InputError::flag(
                flag,
                "only applies to --mode lockstep or realtime, not in-process",
            ));
        }
        return Ok(None);
    };
    let n = scenario.agents.len();
    let firmware = match &args.firmware {
        Some(list) => {
            firmware_runs(scenario, "--firmware")?;
            agent_list("--firmware", list, n)?
        }
        None => Vec::new(),
    };
    let firmware_serial = serial_agents(scenario, &args.firmware_serial, &firmware)?;
    let remote = match &args.remote {
        Some(list) => agent_list("--remote", list, n)?,
        None => Vec::new(),
    };
    let settled = hil::Request {
        mode,
        agents: n,
        attach: args.attach,
        restart_faulted: args.restart_faulted,
        rt: args.rt,
        agent_timeout_ms: args.agent_timeout_ms,
        lost_after: args.lost_after,
        rate: args.rate.is_some(),
        wait: args.wait,
        trigger: args.trigger,
        neighbours: args.neighbours,
        firmware: firmware.clone(),
        firmware_serial: firmware_serial.iter().map(|(id, _)| *id).collect(),
        firmware_image: args.firmware_image.is_some(),
        firmware_board: args.firmware_board.is_some(),
        remote: remote.clone(),
    }
    .validate()?;
    for (_, port) in &firmware_serial {
        check_serial_port(port)?;
    }
    let period_ns = match args.rate {
        Some(hz) => rate_period_ns("--rate", hz)?,
        None if mode == HilMode::Realtime => rate_period_ns(
            "--rate (1 / the scenario's period when not given)",
            1.0 / scenario.period,
        )?,
        None => (scenario.period * 1e9).round() as u64,
    };
    let run = args.run_name.clone().unwrap_or_else(|| {
        format!(
            "{}-{}",
            std::process::id(),
            timing::now_ns() % 1_000_000_000
        )
    });
    let exe = std::env::current_exe().map_err(|cause| InputError::File {
        path: PathBuf::from("(sim-host executable)"),
        cause,
    })?;
    let firmware_board = args.firmware_board.unwrap_or_default();
    let firmware_image = args
        .firmware_image
        .clone()
        .unwrap_or_else(|| pil_host::default_image(pil_host::Port::of(firmware_board, args.float)));
    if !firmware.is_empty() {
        pil_host::check_image(&firmware_image, firmware_board).map_err(|cause| {
            InputError::Firmware {
                flag: "--firmware-image",
                cause,
            }
        })?;
    }
    let absolute = |p: &PathBuf| {
        std::fs::canonicalize(p).map_err(|cause| InputError::File {
            path: p.clone(),
            cause,
        })
    };
    // The agents are told where the host's scenario came from, and check its digest.
    let src = &args.source;
    let source = settings::ScenarioArgs {
        scenario: src.scenario.as_ref().map(absolute).transpose()?,
        duration: src.duration,
        from_sweep: src.from_sweep.as_ref().map(absolute).transpose()?,
        sample: src.sample,
    };
    let token = match args.token {
        Some(t) => t,
        None => hil::host::new_token().map_err(|cause| InputError::File {
            path: PathBuf::from("/dev/urandom"),
            cause,
        })?,
    };
    let opts = HilOptions {
        agents: AgentCommand {
            exe,
            line: settings::AgentArgs {
                run,
                // Each agent's own number and incarnation are set as it is started.
                agent: 1,
                source,
                controller: args.controller,
                mode,
                float: args.float,
                period_ns,
                wait: settled.wait,
                trigger: settled.trigger,
                neighbours: settled.neighbours,
                token,
                incarnation: 0,
                rt: args.rt,
                firmware_image: None,
                firmware_board,
                firmware_serial: None,
            },
            firmware,
            firmware_image,
            firmware_serial,
            remote,
        },
        attach: args.attach,
        restart_faulted: args.restart_faulted,
        timeout: settled.timeout,
        lost_after: settled.lost_after,
        allocations,
        host_rt: Vec::new(),
    };
    if let Some(dir) = &args.agent_commands {
        let by_hand: Vec<AgentId> = if opts.attach {
            AgentId::all(n).collect()
        } else {
            opts.agents.remote.clone()
        };
        if by_hand.is_empty() {
            return Err(InputError::flag(
                "--agent-commands",
                "only applies with --attach or --remote (the agents started by hand)",
            ));
        }
        write_agent_commands(dir, &opts.agents, &by_hand)?;
    }
    Ok(Some(opts))
}

/// `dir/agentI.args` for each agent of `by_hand` (its arguments, each ended by NUL), then
/// `dir/agents` (their numbers): each file written whole, then renamed, so a script that sees it
/// sees all of it.
fn write_agent_commands(
    dir: &Path,
    command: &AgentCommand,
    by_hand: &[AgentId],
) -> Result<(), InputError> {
    use std::os::unix::ffi::OsStrExt;
    std::fs::create_dir_all(dir).map_err(|cause| InputError::File {
        path: dir.to_path_buf(),
        cause,
    })?;
    let write = |name: String, bytes: Vec<u8>| {
        let path = dir.join(&name);
        let part = dir.join(format!("{name}.part"));
        std::fs::write(&part, bytes)
            .and_then(|()| std::fs::rename(&part, &path))
            .map_err(|cause| InputError::File { path, cause })
    };
    for &id in by_hand {
        let args = command.arguments(id, 0).map_err(InputError::AgentLine)?;
        let mut bytes = Vec::new();
        for a in &args {
            bytes.extend_from_slice(a.as_bytes());
            bytes.push(0);
        }
        write(format!("agent{id}.args"), bytes)?;
    }
    let list: String = by_hand.iter().map(|id| format!("{id}\n")).collect();
    write("agents".into(), list.into_bytes())
}

/// The firmware runs the `masses` parameterization only.
fn firmware_runs(scenario: &Scenario, flag: &'static str) -> Result<(), InputError> {
    if scenario.parameterization == scenario::Parameterization::Masses {
        Ok(())
    } else {
        Err(InputError::flag(
            flag,
            "the firmware runs the `masses` parameterization only; this scenario uses `standard`",
        ))
    }
}

/// Agent number `item` of `flag`, one of the scenario's `n`.
fn agent_of(flag: &'static str, item: &str, n: usize) -> Result<AgentId, InputError> {
    item.parse::<u16>()
        .ok()
        .and_then(AgentId::new)
        .filter(|a| a.index() < n)
        .ok_or_else(|| {
            InputError::flag(flag, format!("`{item}`: expected an agent number 1..={n}"))
        })
}

/// The agents of `--firmware-serial AGENT=PORT` (each once, none also under `--firmware`).
fn serial_agents(
    scenario: &Scenario,
    items: &[String],
    qemu: &[AgentId],
) -> Result<Vec<(AgentId, PathBuf)>, InputError> {
    let flag = "--firmware-serial";
    if !items.is_empty() {
        firmware_runs(scenario, flag)?;
    }
    let mut out: Vec<(AgentId, PathBuf)> = Vec::new();
    for item in items {
        let (agent, port) = item.split_once('=').ok_or_else(|| {
            InputError::flag(
                flag,
                format!("`{item}`: expected AGENT=PORT, e.g. 1=/dev/ttyUSB0"),
            )
        })?;
        let id = agent_of(flag, agent.trim(), scenario.agents.len())?;
        if qemu.contains(&id) || out.iter().any(|(a, _)| *a == id) {
            return Err(InputError::flag(
                flag,
                format!("agent {id} is given firmware twice"),
            ));
        }
        let port = PathBuf::from(port);
        out.push((id, port));
    }
    Ok(out)
}

/// A `--firmware-serial` port: a character device (a serial port).
fn check_serial_port(port: &Path) -> Result<(), InputError> {
    use std::os::unix::fs::FileTypeExt;
    match std::fs::metadata(port) {
        Ok(m) if m.file_type().is_char_device() => Ok(()),
        Ok(_) => Err(InputError::flag(
            "--firmware-serial",
            format!("{}: not a serial port (a character device)", port.display()),
        )),
        Err(cause) => Err(InputError::File {
            path: port.to_path_buf(),
            cause,
        }),
    }
}

/// The agents a flag names (`--firmware`, `--remote`): numbers separated by commas, or `all`;
/// each once, each one of the scenario's `n` agents.
fn agent_list(flag: &'static str, list: &str, n: usize) -> Result<Vec<AgentId>, InputError> {
    if list.trim() == "all" {
        return Ok(AgentId::all(n).collect());
    }
    let mut agents = Vec::new();
    for item in list.split(',').map(str::trim) {
        let id = agent_of(flag, item, n)?;
        if agents.contains(&id) {
            return Err(InputError::flag(
                flag,
                format!("agent {id} is listed twice"),
            ));
        }
        agents.push(id);
    }
    agents.sort();
    Ok(agents)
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

fn progress(scenario: &Scenario, args: &RunArgs) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(scenario.ticks() + 1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ticks, {eta} left")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(format!("{} ({:?})", scenario.name, args.controller));
    bar
}

/// What a run leaves before its summary is written.
struct Simulated {
    outcome: Outcome,
    hil: Option<report::HilSummary>,
    outputs: Outputs,
    /// The recording, or why it failed: the other outputs are written either way.
    recording: Option<Result<recording::Stopped, recording::RecordingError>>,
}

/// Runs `scenario` as `args` say, recording into `recording` if opened; the outcome and, for a
/// HIL run, its summary.
fn simulate(
    scenario: &Scenario,
    args: &RunArgs,
    hil: Option<HilOptions>,
    recording: Option<recording::Opened>,
    allocations: fn() -> u64,
) -> Result<Simulated, RunError> {
    // A second handler cannot be installed (tests run several runs in one process): keep the first.
    let _ = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst));
    // Declared before the bank, so dropped after it: removes the run's files once all is gone.
    let mut run_files = None;
    let mut bank = match hil {
        None => Bank::InProcess(InProcess::new(scenario, args.controller, args.float)?),
        Some(mut opts) => {
            run_files = Some(RunFiles::new(&opts.agents.line.run).map_err(HilError::from)?);
            if opts.agents.line.rt {
                // The process's policy and CPU are the binary's to set, before the agents start.
                opts.host_rt = timing::make_realtime(timing::HOST_PRIORITY, Some(timing::HOST_CPU));
                for n in &opts.host_rt {
                    report::say!("--rt: {n}");
                }
            }
            Bank::Hil(Box::new(Hil::start(opts, scenario, &INTERRUPTED)?))
        }
    };
    let outputs = Outputs::prepare(&args.out)?;
    let (csv, staged) = outputs.create("timeseries.csv")?;
    let csv_path = staged.path().to_path_buf();
    let mut recording = recording
        .map(|r| r.start(scenario, args, allocations))
        .transpose()?;
    let bar = progress(scenario, args);
    let outcome = sim::simulate(scenario, bank.as_bank(), csv, |v| {
        if let Some(r) = &mut recording {
            r.tick(v);
        }
        if v.k % PROGRESS_EVERY == 0 {
            bar.set_position(v.k + 1);
        }
        !INTERRUPTED.load(Ordering::SeqCst)
    })
    .map_err(output_error(&csv_path))?;
    bar.finish_and_clear();
    let recording = recording.map(recording::Running::finish);
    let hil = match &bank {
        Bank::Hil(h) => Some(h.summary()),
        Bank::InProcess(_) => None,
    };
    // Stops the agent processes and releases the shared memory before the outputs are written.
    drop(bank);
    drop(run_files);
    let mut outputs = outputs;
    outputs.commit(staged)?;
    Ok(Simulated {
        outcome,
        hil,
        outputs,
        recording,
    })
}

/// Draws the figures (unless `--no-figures`); the file names written.
fn figures(
    scenario: &Scenario,
    args: &RunArgs,
    outcome: &Outcome,
    outputs: &mut Outputs,
) -> Result<Vec<String>, RunError> {
    if args.no_figures {
        return Ok(Vec::new());
    }
    let tmp = outputs.figures_folder()?;
    let files = report::figures::draw_all(
        &tmp,
        &outcome.series,
        scenario.plant.theta_k(),
        &scenario.true_theta_d(),
    )?;
    outputs.commit_figures(&tmp, &files)?;
    Ok(files
        .iter()
        .filter_map(|p| p.file_name().map(|f| f.to_string_lossy().into_owned()))
        .collect())
}

/// The run's settings, as the MCAP file's `run` metadata.
fn run_metadata(scenario: &Scenario, args: &RunArgs) -> std::collections::BTreeMap<String, String> {
    // An enum's name as summary.json spells it.
    fn name<T: serde::Serialize + std::fmt::Debug>(v: &T) -> String {
        match serde_json::to_value(v) {
            Ok(serde_json::Value::String(s)) => s,
            _ => format!("{v:?}"),
        }
    }
    [
        ("scenario", scenario.name.clone()),
        ("scenario_digest", format!("{:016x}", scenario.digest())),
        ("agents", scenario.agents.len().to_string()),
        ("period_s", scenario.period.to_string()),
        ("duration_s", scenario.duration.to_string()),
        ("record_every", scenario.record_every.to_string()),
        ("controller", name(&args.controller)),
        ("float", name(&args.float)),
        ("mode", name(&args.mode)),
        // As the user typed it, a path that is not UTF-8 shown lossily.
        (
            "command",
            std::env::args_os()
                .map(|a| a.to_string_lossy().into_owned())
                .collect::<Vec<_>>()
                .join(" "),
        ),
        ("version", env!("CARGO_PKG_VERSION").to_string()),
    ]
    .into_iter()
    .chain(args.source.sample.map(|k| ("sample", k.to_string())))
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// What the run's scenario came from, as the recording's attachments (name, media type, bytes):
/// its file, or the sweep's file and base (with `--from-sweep`), or the built-in paper scenario.
/// Read again through the gate for files; one that cannot be read is left out, said.
fn scenario_files(args: &RunArgs) -> Vec<crate::recording::Attachment> {
    let src = &args.source;
    let files: Vec<(&str, std::path::PathBuf)> = match (&src.scenario, &src.from_sweep) {
        (Some(path), _) => vec![("scenario.toml", path.clone())],
        (None, Some(dir)) => vec![
            (sweep::folder::SPEC_FILE, dir.join(sweep::folder::SPEC_FILE)),
            (sweep::folder::BASE_FILE, dir.join(sweep::folder::BASE_FILE)),
        ],
        (None, None) => {
            let text = scenario::PAPER_TOML.as_bytes().to_vec();
            return vec![("scenario.toml".into(), "application/toml".into(), text)];
        }
    };
    files
        .into_iter()
        .filter_map(|(name, path)| match gate::bytes(&path, gate::MAX_TEXT) {
            Ok(bytes) => Some((name.to_string(), "application/toml".into(), bytes)),
            Err(e) => {
                report::say!(
                    "warning: {}: not attached to the recording: {e}",
                    path.display()
                );
                None
            }
        })
        .collect()
}

/// Runs and writes every output; a failed tick still writes the outputs (marked partial) and is
/// reported in the summary.
fn execute(
    scenario: &Scenario,
    args: &RunArgs,
    hil: Option<HilOptions>,
    sample: Option<FromSweep>,
    recording: Option<recording::Opened>,
    allocations: fn() -> u64,
) -> Result<Summary, RunError> {
    let Simulated {
        outcome,
        hil,
        mut outputs,
        recording,
    } = simulate(scenario, args, hil, recording, allocations)?;
    if let Some(f) = sample {
        // The sweep's row for this run, computed from this run's outcome.
        let row = sweep::outcome::row(&f.sweep, f.job, f.values, scenario, &outcome);
        outputs.write(
            "sweep-row.csv",
            sweep::output::single_row_csv(&f.sweep, &row).as_bytes(),
        )?;
    }
    let setup = RunSetup {
        controller: args.controller,
        float: args.float,
        mode: args.mode,
    };
    let mut summary = Summary::new(scenario, setup, &outcome, hil);
    // The file's attachments are this summary (without the file's own size) and the scenario;
    // a recording that cannot be closed still leaves every other output written.
    let mut closing = Ok(());
    match recording {
        None => {}
        Some(Err(e)) => closing = Err(e),
        Some(Ok(stopped)) => {
            summary.recording = Some(stopped.summary());
            let json = serde_json::to_vec_pretty(&summary).expect("the summary serializes");
            let mut attachments = vec![("summary.json".into(), "application/json".into(), json)];
            attachments.extend(scenario_files(args));
            match stopped.close(run_metadata(scenario, args), &attachments) {
                Ok(r) => summary.recording = Some(r),
                Err(e) => closing = Err(e),
            }
        }
    }
    let figures = figures(scenario, args, &outcome, &mut outputs)?;
    let json = serde_json::to_string_pretty(&summary).expect("the summary serializes");
    outputs.write("summary.json", json.as_bytes())?;
    outputs.write("report.md", report::markdown(&summary, &figures).as_bytes())?;
    outputs.finish()?;
    closing?;
    Ok(summary)
}

fn conclude(summary: &Summary, out: &Path) -> ExitCode {
    if !summary.complete {
        let why = match &summary.error {
            Some(e) => format!(": {e}"),
            None => " (Ctrl-C or SIGTERM)".into(),
        };
        report::say!(
            "error: run {}{why}; everything up to t = {} s is recorded in {} (summary marked partial)",
            summary.ending,
            summary.simulated_s,
            out.display()
        );
        return ExitCode::FAILURE;
    }
    report::say!("{}", report::table(summary));
    for f in summary.faults.iter().filter(|f| f.ticks > 0) {
        report::say!(
            "warning: agent {} faulted on {} ticks (flags {:#x}: {}, first at tick {:?}); see summary.json `faults`",
            f.agent,
            f.ticks,
            f.flags.bits(),
            f.flag_names.join(", "),
            f.first_tick
        );
    }
    report::say!("wrote {}", out.display());
    let never = summary
        .hil
        .as_ref()
        .map(never_controlled)
        .unwrap_or_default();
    if !never.is_empty() {
        report::say!(
            "error: agent(s) {} never controlled their arm: no output of theirs was believed (see summary.json `hil`: lost, first_rejections, refused_processes)",
            never.join(", ")
        );
        return ExitCode::FAILURE;
    }
    ExitCode::SUCCESS
}

/// The agents of a HIL run none of whose outputs the host believed.
fn never_controlled(hil: &report::HilSummary) -> Vec<String> {
    AgentId::all(hil.believed_outputs.len())
        .zip(&hil.believed_outputs)
        .filter(|(_, &n)| n == 0)
        .map(|(id, _)| id.to_string())
        .collect()
}

/// `sim-host run`: exit 0 for a complete run, 1 for one that failed after starting, 2 for bad
/// input.
/// `allocations` reads the process's allocation counter.
pub fn main(args: RunArgs, allocations: fn() -> u64) -> ExitCode {
    let checked = scenario(&args.source, args.controller, args.float)
        .and_then(|(s, f)| hil_options(&s, &args, allocations).map(|h| (s, h, f)))
        .and_then(|c| {
            if let Some(dir) = &args.source.from_sweep {
                crate::outputs::not_into(
                    &args.out,
                    dir,
                    "is the sweep's own folder (--from-sweep): its summary.json and report.md would be replaced".into(),
                )?;
            }
            let lock = crate::outputs::lock(&args.out)?;
            crate::outputs::check(&args.out, args.force)?;
            Ok((c, lock))
        });
    let ((scenario, hil, sample), _lock) = match checked {
        Ok(c) => c,
        Err(e) => return fail(&e, 2),
    };
    // Last of the checks, as it creates the file and takes the port.
    let recording = match recording::open(&args) {
        Ok(r) => r,
        Err(e) => return fail(&e, 2),
    };
    match execute(&scenario, &args, hil, sample, recording, allocations) {
        Ok(summary) => conclude(&summary, &args.out),
        Err(RunError::Hil(e)) if e.is_bad_input() => fail(&e, 2),
        Err(e) => fail(&e, 1),
    }
}
