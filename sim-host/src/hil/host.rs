//! The host's side of the hardware-in-the-loop run: spawns (or attaches to) one controller
//! process per agent and implements [`ControllerBank`] over iceoryx2 in `lockstep` or
//! `realtime`. Faults are handled here: a lost agent gets the brake torque
//! ([`super::brake`]), its neighbours keep its last delivered sample (the network holds it), and
//! with `restart_faulted` the process is started again and rejoins.

use super::clock::{make_realtime, now_ns, sleep_until, Tail};
use super::link::{self, HostPorts, Input, Ipc, Output};
use super::HilMode;
use crate::agents::{ControllerKind, FloatType};
use crate::sim::{ControllerBank, TickError};
use iceoryx2::prelude::{Config, Node};
use serde::Serialize;
use shared::{fault, AgentId, Measurement, NeighbourSample, StepOutput, MAX_NEIGHBOURS};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// A fault injected for tests: at `tick`, agent `agent`'s measurement is corrupted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Injection {
    /// q1 becomes NaN.
    Nan {
        /// The agent.
        agent: AgentId,
        /// The tick.
        tick: u64,
    },
    /// The measurement names agent 999 (out of range).
    BadId {
        /// The agent.
        agent: AgentId,
        /// The tick.
        tick: u64,
    },
    /// The agent's process is killed with SIGKILL just before the tick's input is sent.
    Kill {
        /// The agent.
        agent: AgentId,
        /// The tick.
        tick: u64,
    },
}

/// How the hardware-in-the-loop run is set up.
#[derive(Clone, Debug)]
pub struct HilOptions {
    /// Lockstep or real time.
    pub mode: HilMode,
    /// The run's name: its iceoryx2 prefix. Unique per run unless attaching.
    pub run: String,
    /// Attach to controller processes started by the user instead of spawning them.
    pub attach: bool,
    /// Restart a lost controller process; it rejoins with fresh estimates.
    pub restart_faulted: bool,
    /// Lockstep: how long the host waits for an agent's answer before it is lost.
    pub timeout: Duration,
    /// Real time: consecutive late ticks after which an agent is lost.
    pub lost_after: u32,
    /// Real time: the wall-clock period, ns.
    pub period_ns: u64,
    /// Ask for SCHED_FIFO, mlockall and CPU affinity (host and agents).
    pub rt: bool,
    /// The scenario file the agents load (`None`: the built-in paper scenario).
    pub scenario_file: Option<PathBuf>,
    /// Paper or baseline controller.
    pub controller: ControllerKind,
    /// The agents' float type.
    pub float: FloatType,
    /// The executable whose `agent` subcommand runs one agent (this `sim-host`).
    pub agent_exe: PathBuf,
    /// Test hooks.
    pub injections: Vec<Injection>,
}

/// An agent lost during the run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LostEvent {
    /// Agent number.
    pub agent: u16,
    /// Tick at which it was declared lost.
    pub tick: u64,
    /// Why: `process exited`, `no answer within …`, `… ticks late`.
    pub reason: String,
    /// Whether it was restarted and rejoined.
    pub restarted: bool,
}

/// What `summary.json` reports of a hardware-in-the-loop run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct HilSummary {
    /// `lockstep` or `realtime`.
    pub mode: String,
    /// The run's iceoryx2 prefix name.
    pub run: String,
    /// Attached to external processes.
    pub attached: bool,
    /// What `--rt` achieved (host).
    pub rt: Vec<String>,
    /// Real time: host wake-up lateness against its deadline, stalls excluded.
    pub host_lateness: Tail,
    /// Real time: ticks whose wake-up was more than `STALL_PERIODS` periods late (VM pauses).
    pub host_stalls: u64,
    /// Real time: wall time lost in those stalls, s.
    pub host_stall_s: f64,
    /// Real time: agent outputs missing at the collection deadline (stall ticks excluded).
    pub overruns: u64,
    /// Lockstep: from publishing a tick's inputs to holding every agent's output.
    pub tick_round_trip: Tail,
    /// Host publishes input → agent publishes output (both CLOCK_MONOTONIC).
    pub input_to_output: Tail,
    /// Time inside the core's `step`, per agent output.
    pub step: Tail,
    /// Real time: agents' wake-up lateness against their own deadlines.
    pub agent_lateness: Tail,
    /// Agents lost.
    pub lost: Vec<LostEvent>,
    /// Per agent, the allocations its own loop code reported after start-up (expected 0).
    pub agent_allocations: Vec<u64>,
    /// Per agent, the allocations inside iceoryx2 after start-up (publishing, liveness checks).
    pub agent_transport_allocations: Vec<u64>,
}

/// A real-time wake-up later than this many periods counts as a host stall, not as lateness.
pub const STALL_PERIODS: u64 = 10;

/// The lockstep or real-time controller bank.
pub struct Hil {
    opts: HilOptions,
    config: Config,
    ports: HostPorts,
    children: Vec<Option<Child>>,
    lost: Vec<bool>,
    held: Vec<Option<StepOutput<f64>>>,
    late: Vec<u32>,
    fresh: Vec<Option<Output>>,
    epoch_ns: u64,
    interrupted: &'static AtomicBool,
    rt_notes: Vec<String>,
    samples: Samples,
    summary: HilSummary,
    // Dropped last: ports are declared before it (fields drop in order).
    _node: Node<Ipc>,
}

#[derive(Default)]
struct Samples {
    host_lateness: Vec<u64>,
    tick_round_trip: Vec<u64>,
    input_to_output: Vec<u64>,
    step: Vec<u64>,
    agent_lateness: Vec<u64>,
}

/// The last output an agent sent (zero before its first), stamped for the tick of `m`.
fn held_output(held: Option<StepOutput<f64>>, m: &Measurement<f64>) -> StepOutput<f64> {
    let mut o = held.unwrap_or_else(|| crate::sim::idle_output(m.agent));
    o.command.tick = m.tick;
    o
}

/// The held output with the brake torque: what a lost agent's plant gets.
fn brake_output(held: Option<StepOutput<f64>>, m: &Measurement<f64>) -> StepOutput<f64> {
    let mut o = held_output(held, m);
    o.command.tau = super::brake(m.q_dot);
    o
}

impl Hil {
    /// Sets up the run: cleans dead nodes of this run's name, opens every service, starts (or
    /// waits for) the agents and waits until each is connected.
    pub fn start(
        opts: HilOptions,
        agents: usize,
        interrupted: &'static AtomicBool,
    ) -> Result<Self, String> {
        let config = link::config(&opts.run).map_err(|e| e.to_string())?;
        let cleaned = link::clean_dead_nodes(&config);
        if cleaned > 0 {
            eprintln!(
                "removed the resources of {cleaned} dead node(s) of run `{}`",
                opts.run
            );
        }
        if link::node_alive(&config, link::HOST_NODE) {
            return Err(format!(
                "another host is running under the run name `{}`",
                opts.run
            ));
        }
        let node = link::node(&config, link::HOST_NODE).map_err(|e| e.to_string())?;
        let ports = HostPorts::open(&node, agents).map_err(|e| e.to_string())?;
        let rt_notes = if opts.rt {
            make_realtime(80, Some(0))
        } else {
            Vec::new()
        };
        for n in &rt_notes {
            eprintln!("--rt: {n}");
        }
        let mut hil = Self {
            summary: HilSummary {
                mode: match opts.mode {
                    HilMode::Lockstep => "lockstep",
                    HilMode::Realtime => "realtime",
                }
                .into(),
                run: opts.run.clone(),
                attached: opts.attach,
                agent_allocations: vec![0; agents],
                agent_transport_allocations: vec![0; agents],
                ..HilSummary::default()
            },
            opts,
            config,
            ports,
            children: (0..agents).map(|_| None).collect(),
            lost: vec![false; agents],
            held: vec![None; agents],
            late: vec![0; agents],
            fresh: vec![None; agents],
            epoch_ns: 0,
            interrupted,
            rt_notes,
            samples: Samples::default(),
            _node: node,
        };
        if hil.opts.attach {
            eprintln!(
                "waiting for {agents} agents: start each with `sim-host agent --run {} --agent I --mode {}{}`",
                hil.opts.run,
                hil.summary.mode,
                hil.opts.scenario_file.as_ref().map(|f| format!(" --scenario {}", f.display())).unwrap_or_default()
            );
        } else {
            for i in 0..agents {
                hil.spawn(i, false)?;
            }
        }
        let wait = if hil.opts.attach {
            Duration::from_secs(600)
        } else {
            Duration::from_secs(20)
        };
        for i in 0..agents {
            hil.wait_connected(i, wait)?;
        }
        // Real time: tick 0 is due shortly after everyone is connected.
        hil.epoch_ns = now_ns() + 20_000_000;
        Ok(hil)
    }

    fn spawn(&mut self, i: usize, restarted: bool) -> Result<(), String> {
        let id = AgentId::from_index(i);
        let mut cmd = Command::new(&self.opts.agent_exe);
        cmd.arg("agent")
            .arg("--run")
            .arg(&self.opts.run)
            .arg("--agent")
            .arg(id.to_string());
        cmd.arg("--mode")
            .arg(&self.summary.mode)
            .arg("--period-ns")
            .arg(self.opts.period_ns.to_string());
        cmd.arg("--controller").arg(match self.opts.controller {
            ControllerKind::Paper => "paper",
            ControllerKind::Baseline => "baseline",
        });
        cmd.arg("--float").arg(match self.opts.float {
            FloatType::F64 => "f64",
            FloatType::F32 => "f32",
        });
        if let Some(f) = &self.opts.scenario_file {
            cmd.arg("--scenario").arg(f);
        }
        if restarted {
            cmd.arg("--restarted");
        }
        if self.opts.rt {
            cmd.arg("--rt");
        }
        // Own process group: a terminal's Ctrl-C reaches only the host, which stops the agents.
        cmd.stdin(Stdio::null()).process_group(0);
        let child = cmd
            .spawn()
            .map_err(|e| format!("starting {}: {e}", self.opts.agent_exe.display()))?;
        self.children[i] = Some(child);
        Ok(())
    }

    fn wait_connected(&mut self, i: usize, limit: Duration) -> Result<(), String> {
        let until = now_ns() + limit.as_nanos() as u64;
        while !self.ports.connected(i) {
            if let Some(Some(c)) = self.children.get_mut(i) {
                if let Ok(Some(status)) = c.try_wait() {
                    return Err(format!(
                        "agent {} exited before connecting ({status})",
                        i + 1
                    ));
                }
            }
            if now_ns() > until {
                return Err(format!("agent {} did not connect within {limit:?}", i + 1));
            }
            if self.interrupted.load(Ordering::Relaxed) {
                return Err("interrupted while waiting for the agents".into());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    }

    fn process_exited(&mut self, i: usize) -> bool {
        match self.children[i].as_mut() {
            Some(c) => matches!(c.try_wait(), Ok(Some(_))),
            None => !link::node_alive(&self.config, &format!("agent{}", i + 1)),
        }
    }

    /// Declares agent `i` lost at tick `k` (measurement `m`): "process exited" if it did, else
    /// `silent`, the mode's reason. Kills what is left of it, cleans its resources and, when asked
    /// to, starts it again.
    fn lose(
        &mut self,
        i: usize,
        k: u64,
        m: &Measurement<f64>,
        silent: String,
    ) -> Result<(), TickError> {
        let reason = if self.process_exited(i) {
            "process exited".to_string()
        } else {
            silent
        };
        self.lose_for(i, k, reason).map_err(|e| TickError {
            tick: k,
            t: m.t,
            agent: m.agent,
            message: e,
        })
    }

    fn lose_for(&mut self, i: usize, k: u64, reason: String) -> Result<(), String> {
        eprintln!("agent {} lost at tick {k}: {reason}", i + 1);
        if let Some(mut c) = self.children[i].take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        link::clean_dead_nodes(&self.config);
        let restart = self.opts.restart_faulted && !self.opts.attach;
        self.summary.lost.push(LostEvent {
            agent: i as u16 + 1,
            tick: k,
            reason,
            restarted: restart,
        });
        self.lost[i] = true;
        if restart {
            self.spawn(i, true)?;
            self.wait_connected(i, Duration::from_secs(20))?;
            self.lost[i] = false;
            self.late[i] = 0;
        }
        Ok(())
    }

    fn input(
        &self,
        k: u64,
        i: usize,
        m: &Measurement<f64>,
        delivered: &[NeighbourSample<f64>],
    ) -> Input {
        let mut samples = [crate::sim::idle_output(m.agent).sample; MAX_NEIGHBOURS];
        samples[..delivered.len()].copy_from_slice(delivered);
        let mut input = Input {
            measurement: *m,
            samples,
            n_samples: delivered.len() as u32,
            stop: 0,
            sent_ns: 0,
            epoch_ns: self.epoch_ns,
        };
        let id = AgentId::from_index(i);
        for inj in &self.opts.injections {
            match *inj {
                Injection::Nan { agent, tick } if agent == id && tick == k => {
                    input.measurement.q[0] = f64::NAN
                }
                Injection::BadId { agent, tick } if agent == id && tick == k => {
                    input.measurement.agent = AgentId::new(999).expect("999 is a valid id")
                }
                _ => {}
            }
        }
        input
    }

    fn kill_hooks(&mut self, k: u64) {
        for inj in &self.opts.injections {
            if let Injection::Kill { agent, tick } = *inj {
                if let (true, Some(c)) = (tick == k, self.children[agent.index()].as_mut()) {
                    eprintln!("test hook: SIGKILL agent {agent} at tick {k}");
                    let _ = c.kill();
                }
            }
        }
    }

    /// Takes agent `i`'s answer for this tick; it becomes the output held if the next is missing.
    fn accept(&mut self, i: usize, o: Output, outputs: &mut [StepOutput<f64>], faults: &mut [u32]) {
        outputs[i] = o.output;
        faults[i] = o.status.faults;
        self.held[i] = Some(o.output);
    }

    fn send_inputs(
        &mut self,
        k: u64,
        measurements: &[Measurement<f64>],
        delivered: &[Vec<NeighbourSample<f64>>],
    ) -> Result<u64, TickError> {
        self.kill_hooks(k);
        let sent = now_ns();
        for i in 0..measurements.len() {
            if self.lost[i] {
                continue;
            }
            let mut input = self.input(k, i, &measurements[i], &delivered[i]);
            input.sent_ns = sent;
            let fail = |e: String| TickError {
                tick: k,
                t: measurements[i].t,
                agent: AgentId::from_index(i),
                message: e,
            };
            self.ports.inputs[i]
                .send_copy(input)
                .map_err(|e| fail(format!("sending input: {e:?}")))?;
            self.ports.wake[i]
                .notify()
                .map_err(|e| fail(format!("waking: {e:?}")))?;
        }
        Ok(sent)
    }

    /// Takes every output that arrived; keeps agent i's answer for tick `k` in `fresh[i]`.
    fn drain(&mut self, k: u64) {
        for i in 0..self.ports.outputs.len() {
            while let Ok(Some(sample)) = self.ports.outputs[i].receive() {
                let o = *sample.payload();
                drop(sample);
                let st = &o.status;
                self.samples
                    .input_to_output
                    .push(st.sent_ns.saturating_sub(st.input_sent_ns));
                self.samples.step.push(st.step_ns);
                if self.opts.mode == HilMode::Realtime {
                    self.samples.agent_lateness.push(st.lateness_ns);
                }
                self.summary.agent_allocations[i] =
                    self.summary.agent_allocations[i].max(st.allocations);
                self.summary.agent_transport_allocations[i] =
                    self.summary.agent_transport_allocations[i].max(st.transport_allocations);
                if o.output.command.tick == k {
                    self.fresh[i] = Some(o);
                }
            }
        }
    }

    fn lockstep(
        &mut self,
        k: u64,
        measurements: &[Measurement<f64>],
        delivered: &[Vec<NeighbourSample<f64>>],
        outputs: &mut [StepOutput<f64>],
        faults: &mut [u32],
    ) -> Result<(), TickError> {
        self.fresh.fill(None);
        let sent = self.send_inputs(k, measurements, delivered)?;
        let until = sent + self.opts.timeout.as_nanos() as u64;
        loop {
            self.drain(k);
            let waiting = (0..self.lost.len()).any(|i| !self.lost[i] && self.fresh[i].is_none());
            let now = now_ns();
            if !waiting {
                self.samples.tick_round_trip.push(now - sent);
                break;
            }
            if now >= until || self.interrupted.load(Ordering::Relaxed) {
                break;
            }
            let slice = Duration::from_nanos((until - now).min(10_000_000));
            let _ = self.ports.listener.timed_wait(|_| {}, slice);
        }
        let interrupted = self.interrupted.load(Ordering::Relaxed);
        for i in 0..outputs.len() {
            let m = &measurements[i];
            match self.fresh[i] {
                Some(o) if !self.lost[i] => self.accept(i, o, outputs, faults),
                _ => {
                    if !self.lost[i] && !interrupted {
                        let silent = format!("no answer within {:?}", self.opts.timeout);
                        self.lose(i, k, m, silent)?;
                    }
                    outputs[i] = brake_output(self.held[i], m);
                    faults[i] = fault::LOST;
                }
            }
        }
        Ok(())
    }

    fn realtime(
        &mut self,
        k: u64,
        measurements: &[Measurement<f64>],
        delivered: &[Vec<NeighbourSample<f64>>],
        outputs: &mut [StepOutput<f64>],
        faults: &mut [u32],
    ) -> Result<(), TickError> {
        let period = self.opts.period_ns;
        let mut deadline = self.epoch_ns + k * period;
        sleep_until(deadline);
        let lateness = now_ns().saturating_sub(deadline);
        let stall = lateness > STALL_PERIODS * period;
        if stall {
            // The VM (or the host) was paused: count it apart and move the schedule past the gap,
            // so that simulated time resumes where it stopped instead of racing to catch up.
            self.summary.host_stalls += 1;
            self.summary.host_stall_s += lateness as f64 * 1e-9;
            self.epoch_ns += lateness / period * period;
            deadline = self.epoch_ns + k * period;
        } else {
            self.samples.host_lateness.push(lateness);
        }
        self.fresh.fill(None);
        self.send_inputs(k, measurements, delivered)?;
        // Outputs for tick k are collected 80 % into the period; a later one is late.
        sleep_until(deadline + period * 8 / 10);
        self.drain(k);
        for i in 0..outputs.len() {
            let m = &measurements[i];
            if self.lost[i] {
                outputs[i] = brake_output(self.held[i], m);
                faults[i] = fault::LOST;
                continue;
            }
            match self.fresh[i] {
                Some(o) => {
                    self.accept(i, o, outputs, faults);
                    self.late[i] = 0;
                }
                None => {
                    if !stall {
                        self.summary.overruns += 1;
                        self.late[i] += 1;
                    }
                    outputs[i] = held_output(self.held[i], m);
                    faults[i] = fault::LATE;
                    if self.late[i] >= self.opts.lost_after || self.process_exited(i) {
                        let late = format!("{} consecutive ticks late", self.late[i]);
                        self.lose(i, k, m, late)?;
                        if self.lost[i] {
                            outputs[i] = brake_output(self.held[i], m);
                            faults[i] = fault::LOST;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// The figures of the run so far.
    pub fn summary(&mut self) -> HilSummary {
        let mut s = self.summary.clone();
        s.rt = self.rt_notes.clone();
        let p = &mut self.samples;
        s.host_lateness = Tail::of(&mut p.host_lateness);
        s.tick_round_trip = Tail::of(&mut p.tick_round_trip);
        s.input_to_output = Tail::of(&mut p.input_to_output);
        s.step = Tail::of(&mut p.step);
        s.agent_lateness = Tail::of(&mut p.agent_lateness);
        s
    }
}

impl ControllerBank for Hil {
    fn step(
        &mut self,
        k: u64,
        measurements: &[Measurement<f64>],
        delivered: &[Vec<NeighbourSample<f64>>],
        outputs: &mut [StepOutput<f64>],
        faults: &mut [u32],
    ) -> Result<(), TickError> {
        match self.opts.mode {
            HilMode::Lockstep => self.lockstep(k, measurements, delivered, outputs, faults),
            HilMode::Realtime => self.realtime(k, measurements, delivered, outputs, faults),
        }
    }
}

impl Drop for Hil {
    /// Tells every agent to stop, waits up to 1 s for the spawned ones, then kills the rest.
    fn drop(&mut self) {
        for i in 0..self.ports.inputs.len() {
            let id = AgentId::from_index(i);
            let m = Measurement {
                tick: 0,
                t: 0.0,
                q: [0.0; 2],
                q_dot: [0.0; 2],
                x: [0.0; 2],
                agent: id,
            };
            let mut stop = self.input(0, i, &m, &[]);
            stop.stop = 1;
            let _ = self.ports.inputs[i].send_copy(stop);
            let _ = self.ports.wake[i].notify();
        }
        let until = now_ns() + 1_000_000_000;
        for c in self.children.iter_mut().flatten() {
            while !matches!(c.try_wait(), Ok(Some(_))) && now_ns() < until {
                std::thread::sleep(Duration::from_millis(2));
            }
            if !matches!(c.try_wait(), Ok(Some(_))) {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        link::clean_dead_nodes(&self.config);
    }
}

/// The host's node must be gone before the run's files can go: `Hil` is dropped first, then
/// this guard (declared before it by the caller) removes the leftovers.
pub struct RunFiles {
    config: Config,
    run: String,
}

impl RunFiles {
    /// A guard for run `run`.
    pub fn new(run: &str) -> Result<Self, String> {
        Ok(Self {
            config: link::config(run).map_err(|e| e.to_string())?,
            run: run.into(),
        })
    }
}

impl Drop for RunFiles {
    fn drop(&mut self) {
        link::remove_run_files(&self.config, &self.run);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lost_agent_gets_the_brake_and_keeps_its_last_telemetry() {
        let id = AgentId::from_index(2);
        let m = Measurement {
            tick: 7,
            t: 0.007,
            q: [0.1, 0.2],
            q_dot: [1.5, -0.25],
            x: [0.6, 0.5],
            agent: id,
        };
        let mut held = crate::sim::idle_output(id);
        held.telemetry.xh = [0.3, 0.4];
        let o = brake_output(Some(held), &m);
        assert_eq!(
            o.command.tau,
            [-2.0 * 1.5, 2.0 * 0.25],
            "tau = -D q_dot with D = 2 N m s/rad"
        );
        assert_eq!(o.command.tick, 7);
        assert_eq!(o.telemetry.xh, [0.3, 0.4]);
        assert_eq!(brake_output(None, &m).command.tau, [-3.0, 0.5]);
    }
}
