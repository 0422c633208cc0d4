//! The latency harness (criterion reports means and medians; this reports tails):
//!
//! - `step`: ≥ 1,000,000 controller steps on inputs recorded from the paper's closed loop, each
//!   timed (fenced TSC), into an HdrHistogram; p50 … p99.99, max; stalls counted apart.
//! - `count`: the same steps without timing, for `valgrind --tool=callgrind` (instructions).
//! - `jitter`: a fixed-rate loop sleeping to absolute deadlines; wake-up lateness.
//! - `ipc`: with each wait strategy (`--wait`), the raw transport ping-pong of the HIL payloads,
//!   the HIL lockstep tick for 1 and 6 agents, and the realtime input → output latency of six
//!   event-triggered agents (and of time-triggered ones), all in one run; allocations per
//!   process after start-up.
//! - `scale`: the in-process tick cost against the number of agents (generated scenarios).
//!
//! Every subcommand prints a markdown table and writes its figures as JSON (`--json`).
#![forbid(unsafe_code)]

mod ipc;
mod numbers;
mod semaphore;

use benches::replay::{self, Core, Tick};
use benches::timing::{calibrate, stamp, timer_overhead, Recorder, TailReport};
use clap::{Parser, Subcommand, ValueEnum};
use controller::Real;
use hil::supervisor::AgentCommand;
use hil::{Hil, HilOptions};
use scenario::Scenario;
use serde::{Deserialize, Serialize};
use settings::{HilMode, Trigger};
use shm::wake::{Cores, Wait};
use sim::{ControllerKind, FloatType, InProcess, Simulation};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};
use timing::{make_realtime, now_ns, CountingAllocator, Histogram, Schedule, Tail};

/// Counts allocations: the HIL host's loop reports how many it made after start-up.
#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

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

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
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
    /// Raw transport ping-pong, HIL lockstep ticks and realtime latency, per wait strategy.
    Ipc {
        /// Round trips / lockstep ticks per measurement.
        #[arg(long, default_value_t = 20_000)]
        iterations: u64,
        /// Seconds of each realtime run.
        #[arg(long, default_value_t = 5.0)]
        realtime_seconds: f64,
    },
    /// Answers `ipc`'s pings (started by `ipc`).
    #[command(hide = true)]
    Pong {
        #[arg(long)]
        run: String,
        #[arg(long, value_enum)]
        wait: Wait,
    },
    /// Answers `ipc`'s event wake-ups (started by `ipc`).
    #[command(hide = true)]
    EventPong {
        #[arg(long)]
        run: String,
        #[arg(long, value_enum)]
        backend: EventBackend,
        #[arg(long)]
        count: u64,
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
    /// The README's numbers from the runs `scripts/measure.sh` made in DIR (and its `facts.txt`),
    /// printed; with `--hil-doc`, that file's table of wait strategies rewritten from DIR's
    /// `ipc.json`.
    Numbers {
        /// The folder of the runs.
        #[arg(long)]
        dir: PathBuf,
        /// docs/HIL.md, whose `<!-- ipc-table` table is rewritten.
        #[arg(long)]
        hil_doc: Option<PathBuf>,
    },
}

/// iceoryx2's event backends (the service type's `Event`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum EventBackend {
    /// `ipc::Service`'s: a Unix datagram per wake-up (what `--wait event` uses).
    UnixDatagram,
    /// `SemaphoreShmCountingBitSet`: a POSIX semaphore in shared memory.
    Semaphore,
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

#[derive(Serialize, Deserialize)]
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

/// What one HIL run of `ipc` measured.
#[derive(Serialize, Deserialize)]
struct HilFigures {
    /// Lockstep: inputs published → every output held.
    tick_round_trip: Tail,
    /// Host publishes input → agent publishes output.
    input_to_output: Tail,
    /// Realtime: outputs missing at the collection deadline.
    overruns: u64,
    host_allocations: u64,
    agent_allocations: Vec<u64>,
    agent_transport_allocations: Vec<u64>,
}

impl From<report::HilSummary> for HilFigures {
    fn from(h: report::HilSummary) -> Self {
        Self {
            tick_round_trip: h.tick_round_trip,
            input_to_output: h.input_to_output,
            overruns: h.overruns,
            host_allocations: h.host_allocations,
            agent_allocations: h.agent_allocations,
            agent_transport_allocations: h.agent_transport_allocations,
        }
    }
}

/// One wait strategy's figures.
#[derive(Serialize, Deserialize)]
struct WaitRow {
    wait: Wait,
    /// Transport only: input out, output back, one pong process.
    raw_round_trip: TailReport,
    lockstep_1_agent: HilFigures,
    lockstep_6_agents: HilFigures,
    /// Six agents stepping as their input arrives, 1 kHz.
    realtime_event_triggered_6_agents: HilFigures,
}

/// A wake-up round trip over one of iceoryx2's event backends, no data.
#[derive(Serialize, Deserialize)]
struct WakeupRow {
    backend: EventBackend,
    round_trip: TailReport,
}

#[derive(Serialize, Deserialize)]
struct IpcFigures {
    iterations: u64,
    realtime_seconds: f64,
    /// CPUs, and the processes of a 6-agent run.
    cores: Cores,
    /// iceoryx2's event backends alone.
    event_wakeups: Vec<WakeupRow>,
    rows: Vec<WaitRow>,
    /// Six agents on their own clocks (half a period after the host), default wait.
    realtime_time_triggered_6_agents: HilFigures,
}

fn raw(wait: Wait, iterations: u64, per_ns: f64) -> Result<TailReport, Error> {
    let run = format!("bench-raw-{}-{}", std::process::id(), now_ns() % 1_000_000);
    let exe = std::env::current_exe()?;
    let mut child = std::process::Command::new(exe)
        .args([
            "pong",
            "--run",
            &run,
            "--wait",
            &settings::flag_value(&wait),
        ])
        .spawn()
        .map_err(file_error(std::path::Path::new("pong (this executable)")))?;
    let r = ipc::ping(&run, wait, iterations, per_ns);
    let _ = child.wait();
    let config = shm::config(&run)?;
    // Its files in /dev/shm and the lock files the ping held.
    let _ = shm::remove_if_vacant(&config, &run);
    r
}

fn event_wakeup(backend: EventBackend, iterations: u64, per_ns: f64) -> Result<TailReport, Error> {
    let run = format!(
        "bench-event-{}-{}",
        std::process::id(),
        now_ns() % 1_000_000
    );
    let exe = std::env::current_exe()?;
    let mut child = std::process::Command::new(exe)
        .args([
            "event-pong",
            "--run",
            &run,
            "--count",
            &iterations.to_string(),
        ])
        .args(["--backend", &settings::flag_value(&backend)])
        .spawn()
        .map_err(file_error(std::path::Path::new(
            "event-pong (this executable)",
        )))?;
    let r = match backend {
        EventBackend::UnixDatagram => {
            ipc::event_ping::<iceoryx2::service::ipc::Service>(&run, iterations, per_ns)
        }
        EventBackend::Semaphore => {
            ipc::event_ping::<semaphore::SemaphoreIpc>(&run, iterations, per_ns)
        }
    };
    let _ = child.wait();
    let config = shm::config(&run)?;
    shm::remove_run_files(&config, &run);
    r
}

/// How one HIL run of `ipc` is made.
#[derive(Clone, Copy)]
struct HilRun {
    agents: usize,
    mode: HilMode,
    wait: Wait,
    trigger: Trigger,
    ticks: u64,
}

/// A HIL run for the paper's 6 agents, or for agent 1 alone.
fn hil_run(r: HilRun) -> Result<HilFigures, Error> {
    let exe = std::env::current_exe()?.with_file_name("sim-host");
    if !exe.exists() {
        return Err(format!(
            "{} not found: build it first (cargo build --release -p sim-host)",
            exe.display()
        )
        .into());
    }
    // The agents read the scenario as the host's flags say (they check its digest).
    let duration = r.ticks as f64 * Scenario::paper().period;
    match r.agents {
        6 => {
            let s = Scenario::paper().with_duration(duration)?;
            run_hil(&s, None, duration, exe, r)
        }
        1 => {
            // The agent processes load the scenario from a file: write the reduced one.
            let path =
                std::env::temp_dir().join(format!("bench-one-agent-{}.toml", std::process::id()));
            std::fs::write(&path, one_agent_toml()).map_err(file_error(&path))?;
            let s = Scenario::load(&path)?.with_duration(duration)?;
            let out = run_hil(&s, Some(path.clone()), duration, exe, r);
            let _ = std::fs::remove_file(path);
            out
        }
        n => Err(format!("HIL runs are measured for 1 or 6 agents, not {n}").into()),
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

fn run_hil(
    s: &Scenario,
    file: Option<PathBuf>,
    duration: f64,
    exe: PathBuf,
    r: HilRun,
) -> Result<HilFigures, Error> {
    static STOP: AtomicBool = AtomicBool::new(false);
    let run = format!("bench-hil-{}-{}", std::process::id(), now_ns() % 1_000_000);
    let opts = HilOptions {
        agents: AgentCommand {
            remote: Vec::new(),
            exe,
            line: settings::AgentArgs {
                run: run.clone(),
                agent: 1,
                source: settings::ScenarioArgs {
                    scenario: file,
                    duration: Some(duration),
                    from_sweep: None,
                    sample: None,
                },
                controller: ControllerKind::Paper,
                mode: r.mode,
                float: FloatType::F64,
                period_ns: 1_000_000,
                wait: r.wait,
                trigger: r.trigger,
                neighbours: settings::Neighbours::Host,
                token: hil::host::new_token()?,
                incarnation: 0,
                rt: false,
                firmware_image: None,
                firmware_board: settings::Board::default(),
                firmware_serial: None,
            },
            firmware: Vec::new(),
            firmware_image: PathBuf::new(),
            firmware_serial: Vec::new(),
        },
        attach: false,
        restart_faulted: false,
        timeout: Duration::from_secs(2),
        lost_after: 100,
        allocations: CountingAllocator::count,
        host_rt: Vec::new(),
    };
    let summary = {
        let mut hil = Hil::start(opts, s, &STOP)?;
        let mut sim = Simulation::new(s.clone());
        for _ in 0..r.ticks {
            sim.tick(&mut hil)?;
            sim.integrate();
        }
        hil.summary()
    };
    let config = shm::config(&run)?;
    shm::remove_run_files(&config, &run);
    Ok(summary.into())
}

/// `latency ipc`: every measurement, one after the other, on this machine.
fn ipc_figures(iterations: u64, realtime_seconds: f64) -> Result<IpcFigures, Error> {
    let per_ns = calibrate(200);
    let lockstep = |agents, wait| HilRun {
        agents,
        mode: HilMode::Lockstep,
        wait,
        trigger: Trigger::Event,
        ticks: iterations,
    };
    let realtime = |wait, trigger| HilRun {
        agents: 6,
        mode: HilMode::Realtime,
        wait,
        trigger,
        ticks: (realtime_seconds * 1000.0) as u64,
    };
    let mut event_wakeups = Vec::new();
    for backend in [EventBackend::UnixDatagram, EventBackend::Semaphore] {
        event_wakeups.push(WakeupRow {
            backend,
            round_trip: event_wakeup(backend, iterations, per_ns)?,
        });
    }
    let mut rows = Vec::new();
    for wait in [Wait::Event, Wait::Futex, Wait::SpinThenWait, Wait::Busy] {
        rows.push(WaitRow {
            wait,
            raw_round_trip: raw(wait, iterations, per_ns)?,
            lockstep_1_agent: hil_run(lockstep(1, wait))?,
            lockstep_6_agents: hil_run(lockstep(6, wait))?,
            realtime_event_triggered_6_agents: hil_run(realtime(wait, Trigger::Event))?,
        });
    }
    Ok(IpcFigures {
        iterations,
        realtime_seconds,
        cores: Cores::for_run(6),
        event_wakeups,
        rows,
        realtime_time_triggered_6_agents: hil_run(realtime(Wait::default(), Trigger::Time))?,
    })
}

fn print_ipc(f: &IpcFigures) {
    println!(
        "{} CPUs; a 6-agent run has {} processes.\n",
        f.cores.available, f.cores.processes
    );
    println!("| wait | path | n | p50 µs | p99 µs | p99.9 µs | max µs | allocations after start-up (host; agents' loops; agents' iceoryx2) |\n|---|---|---|---|---|---|---|---|");
    let hil = |wait: Wait, name: &str, t: &Tail, h: &HilFigures| {
        println!(
            "| {wait:?} | {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {}; {:?}; {:?} |",
            t.count,
            t.p50_us,
            t.p99_us,
            t.p999_us,
            t.max_us,
            h.host_allocations,
            h.agent_allocations,
            h.agent_transport_allocations
        );
    };
    let raw = |wait: &str, name: &str, t: &TailReport| {
        println!(
            "| {wait} | {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} | |",
            t.counted,
            t.p50_ns / 1e3,
            t.p99_ns / 1e3,
            t.p999_ns / 1e3,
            t.max_ns / 1e3
        );
    };
    for w in &f.event_wakeups {
        let name = format!(
            "iceoryx2 event wake-up round trip, {:?} backend, no data",
            w.backend
        );
        raw("—", &name, &w.round_trip);
    }
    for r in &f.rows {
        raw(
            &format!("{:?}", r.wait),
            "raw transport round trip, 1 pong process",
            &r.raw_round_trip,
        );
        let (one, six, rt) = (
            &r.lockstep_1_agent,
            &r.lockstep_6_agents,
            &r.realtime_event_triggered_6_agents,
        );
        hil(r.wait, "lockstep tick, 1 agent", &one.tick_round_trip, one);
        hil(r.wait, "lockstep tick, 6 agents", &six.tick_round_trip, six);
        hil(
            r.wait,
            "realtime input → output, 6 agents, event-triggered",
            &rt.input_to_output,
            rt,
        );
    }
    let tt = &f.realtime_time_triggered_6_agents;
    hil(
        Wait::default(),
        "realtime input → output, 6 agents, time-triggered",
        &tt.input_to_output,
        tt,
    );
}

#[derive(Serialize, Deserialize)]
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
    report::logger::install();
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
        Cmd::Ipc {
            iterations,
            realtime_seconds,
        } => ipc_figures(iterations, realtime_seconds).and_then(|f| {
            print_ipc(&f);
            write_json(&cli.json, "ipc.json", &f)
        }),
        Cmd::Pong { run, wait } => ipc::pong(&run, wait),
        Cmd::EventPong {
            run,
            backend,
            count,
        } => match backend {
            EventBackend::UnixDatagram => {
                ipc::event_pong::<iceoryx2::service::ipc::Service>(&run, count)
            }
            EventBackend::Semaphore => ipc::event_pong::<semaphore::SemaphoreIpc>(&run, count),
        },
        Cmd::Scale {
            agents,
            chords,
            seconds,
        } => {
            println!("| agents | edges | tick µs | per agent ns | real-time factor | with recording |\n|---|---|---|---|---|---|");
            scale(&agents, chords, seconds)
                .and_then(|rows| write_json(&cli.json, "scale.json", &rows))
        }
        Cmd::Numbers { dir, hil_doc } => numbers::numbers(&dir)
            .and_then(|text| {
                print!("{text}");
                hil_doc.map_or(Ok(()), |doc| numbers::rewrite_table(&dir, &doc))
            })
            .map_err(Into::into),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("latency: error: {}", report::error_chain(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}
