//! The latency harness (criterion reports means and medians; this reports tails):
//!
//! - `step`: ≥ 1,000,000 controller steps on inputs recorded from the paper's closed loop, each
//!   timed (fenced TSC), into an HdrHistogram; p50 … p99.99, max; stalls counted apart.
//! - `count`: the same steps without timing, for `valgrind --tool=callgrind` (instructions).
//! - `jitter`: a fixed-rate loop sleeping to absolute deadlines; wake-up lateness.
//! - `ipc`: the HIL lockstep tick over iceoryx2 against a raw iceoryx2 ping-pong of the same
//!   payloads, measured in the same run; event and busy-poll wake-ups.
//! - `scale`: the in-process tick cost against the number of agents (generated scenarios).
//!
//! Every subcommand prints a markdown table and writes its figures as JSON (`--json`).

mod ipc;

use benches::replay::{self, Core, Tick};
use benches::timing::{calibrate, stamp, timer_overhead, Recorder, TailReport};
use clap::{Parser, Subcommand, ValueEnum};
use controller::Real;
use hil::supervisor::AgentCommand;
use hil::{Hil, HilMode, HilOptions};
use ipc::Wake;
use scenario::Scenario;
use serde::Serialize;
use sim::{ControllerKind, FloatType, InProcess, Simulation};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};
use timing::{make_realtime, now_ns, Histogram, Schedule, Tail};

#[derive(Parser)]
#[command(
    name = "latency",
    about = "Tail-latency harness of the controller, the HIL path and the host"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
    /// Where to write the JSON figures.
    #[arg(long, global = true)]
    json: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize)]
enum Float {
    F64,
    F32,
}

#[derive(Subcommand)]
enum Cmd {
    /// Times every controller step.
    Step {
        /// Steps to time.
        #[arg(long, default_value_t = 1_000_000)]
        calls: u64,
        /// Float type.
        #[arg(long, value_enum, default_value_t = Float::F64)]
        float: Float,
        /// Pin to this CPU.
        #[arg(long)]
        pin: Option<usize>,
        /// Ask for SCHED_FIFO and mlockall.
        #[arg(long)]
        fifo: bool,
        /// A call longer than this (ns) is a stall, counted apart.
        #[arg(long, default_value_t = 20_000.0)]
        stall_ns: f64,
    },
    /// Steps without timing (for callgrind; see benches/callgrind.sh).
    Count {
        /// Steps.
        #[arg(long)]
        calls: u64,
        /// Float type.
        #[arg(long, value_enum, default_value_t = Float::F64)]
        float: Float,
    },
    /// Wake-up lateness of a fixed-rate loop.
    Jitter {
        /// Seconds to run.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Rate, Hz.
        #[arg(long, default_value_t = 1000.0)]
        rate: f64,
        /// SCHED_FIFO, mlockall and CPU 0.
        #[arg(long)]
        rt: bool,
    },
    /// HIL lockstep tick against raw iceoryx2 ping-pong.
    Ipc {
        /// Round trips / ticks per measurement.
        #[arg(long, default_value_t = 20_000)]
        iterations: u64,
    },
    /// Answers `ipc`'s pings (started by `ipc`).
    #[command(hide = true)]
    Pong {
        #[arg(long)]
        run: String,
        #[arg(long, value_enum)]
        wake: Wake,
    },
    /// In-process tick cost against the number of agents.
    Scale {
        /// Agent counts.
        #[arg(long, value_delimiter = ',', default_value = "6,64,256,1024")]
        agents: Vec<usize>,
        /// Extra random incoming edges per agent.
        #[arg(long, default_value_t = 2)]
        chords: usize,
        /// Simulated seconds per size.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
    },
}

/// Whatever stops a measurement, with its causes.
type Error = Box<dyn std::error::Error>;

/// A file error that names the file.
#[derive(Debug, thiserror::Error)]
#[error("{}", path.display())]
struct FileError {
    path: PathBuf,
    #[source]
    cause: std::io::Error,
}

fn file_error(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> FileError + '_ {
    move |cause| FileError {
        path: path.to_path_buf(),
        cause,
    }
}

fn write_json<T: Serialize>(path: &Option<PathBuf>, default: &str, value: &T) -> Result<(), Error> {
    let path = path
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/bench").join(default));
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(file_error(d))?;
    }
    std::fs::write(
        &path,
        serde_json::to_string_pretty(value).expect("serializes"),
    )
    .map_err(file_error(&path))?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// The recorded inputs of paper agent 1 (3 neighbours) and its fresh core.
fn replay_set<F: Real>() -> (Vec<Tick<F>>, Core<F>) {
    let agent1 = shared::AgentId::from_index(0);
    (
        replay::record::<F>(agent1, 20_001),
        replay::core::<F>(agent1),
    )
}

fn time_steps<F: Real>(calls: u64, stall_ns: f64) -> TailReport {
    let (ticks, fresh) = replay_set::<F>();
    let per_ns = calibrate(200);
    let overhead = timer_overhead(per_ns);
    let mut rec = Recorder::new(per_ns, stall_ns);
    let mut core = fresh.clone();
    for n in 0..calls {
        let i = (n % ticks.len() as u64) as usize;
        if i == 0 {
            // Each pass over the recording starts from the initial state, as the run did.
            core = fresh.clone();
        }
        let tick = &ticks[i];
        let start = stamp();
        let out = core.step(&tick.measurement, &tick.samples);
        let end = stamp();
        std::hint::black_box(out.expect("recorded inputs are valid"));
        rec.add(start, end);
    }
    rec.finish(overhead)
}

fn count_steps<F: Real>(calls: u64) {
    let (ticks, fresh) = replay_set::<F>();
    let mut core = fresh.clone();
    for n in 0..calls {
        let i = (n % ticks.len() as u64) as usize;
        if i == 0 {
            core = fresh.clone();
        }
        std::hint::black_box(
            core.step(&ticks[i].measurement, &ticks[i].samples)
                .expect("valid"),
        );
    }
}

#[derive(Serialize)]
struct StepFigures {
    float: Float,
    neighbours: usize,
    rt: Vec<String>,
    tail: TailReport,
}

#[derive(Serialize)]
struct JitterFigures {
    rate_hz: f64,
    seconds: f64,
    rt: Vec<String>,
    /// Wake-up lateness, stalls (> `timing::STALL_PERIODS` periods) excluded.
    lateness: Tail,
    stalls: u64,
    stall_s: f64,
}

fn jitter(seconds: f64, rate: f64, rt: bool) -> JitterFigures {
    let notes = if rt {
        make_realtime(timing::HOST_PRIORITY, Some(timing::HOST_CPU))
    } else {
        Vec::new()
    };
    let n = (seconds * rate) as u64;
    let mut late = Histogram::new();
    let (mut stalls, mut stall_ns) = (0u64, 0u64);
    let mut schedule = Schedule::new(now_ns() + 10_000_000, (1e9 / rate) as u64);
    for k in 0..n {
        let wake = schedule.wait(k);
        if wake.stalled {
            // A pause of the VM: counted apart; the schedule moved past it.
            stalls += 1;
            stall_ns += wake.lateness_ns;
        } else {
            late.record(wake.lateness_ns);
        }
    }
    JitterFigures {
        rate_hz: rate,
        seconds,
        rt: notes,
        lateness: late.tail(),
        stalls,
        stall_s: stall_ns as f64 * 1e-9,
    }
}

#[derive(Serialize)]
struct IpcFigures {
    iterations: u64,
    raw_event: TailReport,
    raw_busy_poll: TailReport,
    hil_lockstep_1_agent: Tail,
    hil_lockstep_6_agents: Tail,
    /// HIL 1-agent tick p50 / raw event round trip p50.
    ratio_1_agent_p50: f64,
}

fn raw(wake: Wake, iterations: u64, per_ns: f64) -> Result<TailReport, Error> {
    let run = format!("bench-raw-{}-{}", std::process::id(), now_ns() % 1_000_000);
    let exe = std::env::current_exe()?;
    let w = match wake {
        Wake::Event => "event",
        Wake::BusyPoll => "busy-poll",
    };
    let mut child = std::process::Command::new(exe)
        .args(["pong", "--run", &run, "--wake", w])
        .spawn()
        .map_err(file_error(std::path::Path::new("pong (this executable)")))?;
    let r = ipc::ping(&run, wake, iterations, per_ns);
    let _ = child.wait();
    let config = hil::link::config(&run)?;
    hil::link::remove_run_files(&config, &run);
    r
}

/// The HIL lockstep tick round trip for the paper's 6 agents, or for agent 1 alone.
fn hil_tick(agents: usize, ticks: u64) -> Result<Tail, Error> {
    let exe = std::env::current_exe()?.with_file_name("sim-host");
    if !exe.exists() {
        return Err(format!(
            "{} not found: build it first (cargo build --release -p sim-host)",
            exe.display()
        )
        .into());
    }
    match agents {
        6 => {
            let mut s = Scenario::paper();
            s.duration = ticks as f64 * s.period;
            run_hil(&s, None, exe, ticks)
        }
        1 => {
            // The agent processes load the scenario from a file: write the reduced one.
            let path =
                std::env::temp_dir().join(format!("bench-one-agent-{}.toml", std::process::id()));
            std::fs::write(&path, one_agent_toml()).map_err(file_error(&path))?;
            let s = Scenario::load(&path)?;
            let r = run_hil(&s, Some(path.clone()), exe, ticks);
            let _ = std::fs::remove_file(path);
            r
        }
        n => Err(format!("HIL ticks are measured for 1 or 6 agents, not {n}").into()),
    }
}

/// The paper scenario reduced to agent 1 without neighbours.
fn one_agent_toml() -> String {
    let mut file: scenario::file::ScenarioFile =
        toml::from_str(scenario::PAPER_TOML).expect("the paper scenario reads");
    file.agents.truncate(1);
    file.agents[0].neighbours.clear();
    toml::to_string(&file).expect("a scenario file serializes")
}

fn run_hil(s: &Scenario, file: Option<PathBuf>, exe: PathBuf, ticks: u64) -> Result<Tail, Error> {
    static STOP: AtomicBool = AtomicBool::new(false);
    let run = format!("bench-hil-{}-{}", std::process::id(), now_ns() % 1_000_000);
    let opts = HilOptions {
        agents: AgentCommand {
            exe,
            run: run.clone(),
            mode: HilMode::Lockstep,
            period_ns: 1_000_000,
            controller: ControllerKind::Paper,
            float: FloatType::F64,
            scenario_file: file,
            rt: false,
            token: hil::host::new_token()?,
            firmware: Vec::new(),
            firmware_image: PathBuf::new(),
            firmware_serial: Vec::new(),
        },
        attach: false,
        restart_faulted: false,
        timeout: Duration::from_secs(2),
        lost_after: 100,
    };
    let summary = {
        let mut hil = Hil::start(opts, s, &STOP)?;
        let mut sim = Simulation::new(s.clone());
        for _ in 0..ticks {
            sim.tick(&mut hil)?;
            sim.integrate();
        }
        hil.summary()
    };
    let config = hil::link::config(&run)?;
    hil::link::remove_run_files(&config, &run);
    Ok(summary.tick_round_trip)
}

#[derive(Serialize)]
struct ScaleRow {
    agents: usize,
    edges: usize,
    ticks: u64,
    /// Wall time per tick of the bare loop (measure, deliver, step, publish, integrate), µs.
    tick_us: f64,
    /// Per agent, ns.
    per_agent_ns: f64,
    /// Simulated s per wall s, bare loop.
    real_time_factor: f64,
    /// The same with metrics and CSV recording (to a sink), as `sim-host run --no-figures`.
    recorded_real_time_factor: f64,
}

fn scale(agents: &[usize], chords: usize, seconds: f64) -> Result<Vec<ScaleRow>, Error> {
    let mut rows = Vec::new();
    for &n in agents {
        let g = scenario::generate::Generate {
            agents: n,
            chords: chords.min(n.saturating_sub(2)),
            seed: 1,
            duration: seconds,
        };
        let (_, s) = scenario::generate::generate(&g)?;
        let ticks = s.ticks() + 1;
        let mut sim = Simulation::new(s.clone());
        let mut bank = InProcess::new(&s, ControllerKind::Paper, FloatType::F64)?;
        let t0 = Instant::now();
        for _ in 0..ticks {
            sim.tick(&mut bank)?;
            sim.integrate();
        }
        let bare = t0.elapsed().as_secs_f64();
        let recorded = sim::simulate_in_process(&s, ControllerKind::Paper, FloatType::F64)?.wall_s;
        let row = ScaleRow {
            agents: n,
            edges: s.edges().count(),
            ticks,
            tick_us: bare / ticks as f64 * 1e6,
            per_agent_ns: bare / ticks as f64 / n as f64 * 1e9,
            real_time_factor: seconds / bare,
            recorded_real_time_factor: seconds / recorded,
        };
        println!(
            "| {} | {} | {:.2} | {:.0} | {:.1} | {:.1} |",
            row.agents,
            row.edges,
            row.tick_us,
            row.per_agent_ns,
            row.real_time_factor,
            row.recorded_real_time_factor
        );
        rows.push(row);
    }
    Ok(rows)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Cmd::Step {
            calls,
            float,
            pin,
            fifo,
            stall_ns,
        } => {
            let rt = if fifo || pin.is_some() {
                make_realtime(if fifo { timing::HOST_PRIORITY } else { 0 }, pin)
            } else {
                Vec::new()
            };
            let tail = match float {
                Float::F64 => time_steps::<f64>(calls, stall_ns),
                Float::F32 => time_steps::<f32>(calls, stall_ns),
            };
            println!(
                "{}\n{}",
                TailReport::header(),
                tail.row(&format!("controller step {float:?}, 3 neighbours"))
            );
            println!(
                "timer overhead (included): {:.1} ns",
                tail.timer_overhead_ns
            );
            write_json(
                &cli.json,
                &format!("step-{float:?}.json").to_lowercase(),
                &StepFigures {
                    float,
                    neighbours: 3,
                    rt,
                    tail,
                },
            )
        }
        Cmd::Count { calls, float } => {
            match float {
                Float::F64 => count_steps::<f64>(calls),
                Float::F32 => count_steps::<f32>(calls),
            }
            Ok(())
        }
        Cmd::Jitter { seconds, rate, rt } => {
            let f = jitter(seconds, rate, rt);
            let l = &f.lateness;
            println!("| loop | ticks | p50 µs | p99 µs | p99.9 µs | max µs | stalls |\n|---|---|---|---|---|---|---|");
            println!(
                "| {} Hz{} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {} ({:.2} s) |",
                f.rate_hz,
                if rt { " --rt" } else { "" },
                l.count,
                l.p50_us,
                l.p99_us,
                l.p999_us,
                l.max_us,
                f.stalls,
                f.stall_s
            );
            write_json(
                &cli.json,
                if rt { "jitter-rt.json" } else { "jitter.json" },
                &f,
            )
        }
        Cmd::Ipc { iterations } => (|| {
            let per_ns = calibrate(200);
            let raw_event = raw(Wake::Event, iterations, per_ns)?;
            let raw_busy_poll = raw(Wake::BusyPoll, iterations, per_ns)?;
            let one = hil_tick(1, iterations)?;
            let six = hil_tick(6, iterations)?;
            let f = IpcFigures {
                iterations,
                ratio_1_agent_p50: one.p50_us * 1e3 / raw_event.p50_ns,
                raw_event,
                raw_busy_poll,
                hil_lockstep_1_agent: one,
                hil_lockstep_6_agents: six,
            };
            println!(
                "| path | n | p50 µs | p99 µs | p99.9 µs | max µs |\n|---|---|---|---|---|---|"
            );
            for (name, t) in [
                ("raw iceoryx2 ping-pong, event", &f.raw_event),
                ("raw iceoryx2 ping-pong, busy poll", &f.raw_busy_poll),
            ] {
                println!(
                    "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
                    t.counted,
                    t.p50_ns / 1e3,
                    t.p99_ns / 1e3,
                    t.p999_ns / 1e3,
                    t.max_ns / 1e3
                );
            }
            for (name, t) in [
                ("HIL lockstep tick, 1 agent", &f.hil_lockstep_1_agent),
                ("HIL lockstep tick, 6 agents", &f.hil_lockstep_6_agents),
            ] {
                println!(
                    "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
                    t.count, t.p50_us, t.p99_us, t.p999_us, t.max_us
                );
            }
            println!(
                "HIL 1-agent tick / raw event round trip (p50): {:.2}",
                f.ratio_1_agent_p50
            );
            write_json(&cli.json, "ipc.json", &f)
        })(),
        Cmd::Pong { run, wake } => ipc::pong(&run, wake),
        Cmd::Scale {
            agents,
            chords,
            seconds,
        } => {
            println!("| agents | edges | tick µs | per agent ns | real-time factor | with recording |\n|---|---|---|---|---|---|");
            scale(&agents, chords, seconds)
                .and_then(|rows| write_json(&cli.json, "scale.json", &rows))
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("latency: error: {}", report::error_chain(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}
