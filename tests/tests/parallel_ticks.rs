//! A large scenario's ticks shared with the worker team give the same bits as one thread.

use scenario::generate::{generate, Generate};
use sim::{ControllerKind, FloatType, InProcess, Simulation};

/// A scenario large enough to be shared, with a share boundary inside it.
fn large(duration: f64) -> scenario::Scenario {
    let g = Generate {
        agents: 2 * sim::bank::PARALLEL_FROM + 3,
        chords: 2,
        seed: 7,
        duration,
    };
    generate(&g).unwrap().1
}

/// Held by each test while it runs: the team is process-wide and a caller that finds it busy
/// works alone, so tests sharing it at once would mostly compare the serial run with itself.
static TEAM: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn team() -> std::sync::MutexGuard<'static, ()> {
    TEAM.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Every plant's state and every output, tick by tick, of `ticks` ticks.
fn trace(parallel: bool, ticks: u64) -> Vec<u64> {
    let s = large(1.0);
    let mut sim = Simulation::new(s.clone());
    let mut bank = InProcess::new(&s, ControllerKind::Paper, FloatType::F64).unwrap();
    if !parallel {
        bank = bank.serial();
    }
    let mut bits = Vec::new();
    let jobs = sim::team::shared_jobs();
    for _ in 0..ticks {
        let outputs = sim.tick(&mut bank).unwrap().to_vec();
        sim.integrate();
        for (p, o) in sim.plants().iter().zip(&outputs) {
            let st = p.state();
            bits.extend(st.q.iter().chain(&st.q_dot).map(|v| v.to_bits()));
            bits.extend(
                o.command
                    .tau
                    .iter()
                    .chain(&o.telemetry.xh)
                    .map(|v| v.to_bits()),
            );
        }
    }
    assert_shared(parallel, jobs);
    bits
}

/// A shared run did share its work (see [`TEAM`]).
fn assert_shared(parallel: bool, jobs_before: u64) {
    if parallel && std::thread::available_parallelism().map_or(1, |n| n.get()) > 1 {
        assert!(
            sim::team::shared_jobs() > jobs_before,
            "the shared run shared nothing with the team"
        );
    }
}

#[test]
fn shared_ticks_equal_the_serial_ticks_bit_for_bit() {
    let _team = team();
    let (serial, shared) = (trace(false, 300), trace(true, 300));
    assert_eq!(serial.len(), shared.len());
    assert!(
        serial == shared,
        "the shared run differs from the serial one"
    );
}

/// The whole recording (rows formatted in shares, delivered samples, metrics) is the same bytes
/// whether the ticks are shared or not.
#[test]
fn shared_recording_equals_the_serial_recording_byte_for_byte() {
    assert_recordings_equal(&large(0.3));
}

/// The same over an impaired network: senders publish in shares, each drawing its own edges'
/// losses, bursts, jitter and duplicates, which the receivers' deliveries then read.
#[test]
fn shared_publishing_over_impaired_edges_equals_the_serial_byte_for_byte() {
    let mut s = large(0.3);
    let class = scenario::Impairment {
        loss: Some(0.1),
        burst: Some(scenario::Burst {
            good_to_bad: 0.05,
            bad_to_good: 0.3,
            loss_good: 0.0,
            loss_bad: 0.8,
        }),
        jitter: Some(0.004),
        duplicate: Some(0.05),
        outages: vec![[0.1, 0.15]],
        seed: 3,
    };
    for e in s.agents.iter_mut().flat_map(|a| &mut a.neighbours) {
        e.impairment = Some(class.clone());
    }
    let lost = assert_recordings_equal(&s);
    assert!(lost > 1000, "the impairments lose samples ({lost})");
}

/// Asserts that `s` records the same bytes, metrics, edge statistics and per-agent counts
/// (faults, saturated and projected ticks) shared and serial; the samples its network lost.
fn assert_recordings_equal(s: &scenario::Scenario) -> u64 {
    let _team = team();
    let csv = |parallel: bool| {
        let mut bank = InProcess::new(s, ControllerKind::Paper, FloatType::F64).unwrap();
        if !parallel {
            bank = bank.serial();
        }
        let mut out = Vec::new();
        let jobs = sim::team::shared_jobs();
        let o = sim::simulate(s, &mut bank, &mut out, |_| true).unwrap();
        assert_shared(parallel, jobs);
        let lost = o.edge_stats.iter().map(|e| e.lost).sum::<u64>();
        let books = format!(
            "{:?} {:?} {:?} {:?} {:?}",
            o.metrics.latest(),
            o.edge_stats,
            o.faults,
            o.saturated_ticks,
            o.projected_ticks
        );
        (out, books, lost)
    };
    let (serial, shared) = (csv(false), csv(true));
    assert!(serial.0.len() > 100_000, "a real recording");
    assert!(
        serial.0 == shared.0,
        "the shared CSV differs from the serial one"
    );
    assert_eq!(
        serial.1, shared.1,
        "the metrics, edge statistics or per-agent counts differ"
    );
    serial.2
}
