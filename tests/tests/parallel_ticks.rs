//! A large scenario's ticks shared with the worker team give the same bits as one thread.

use scenario::generate::{generate, Generate};
use sim::{ControllerKind, FloatType, InProcess, Simulation};

/// Every plant's state and every output, tick by tick, of `ticks` ticks.
fn trace(parallel: bool, ticks: u64) -> Vec<u64> {
    let g = Generate {
        agents: 2 * sim::bank::PARALLEL_FROM + 3,
        chords: 2,
        seed: 7,
        duration: 1.0,
    };
    let (_, s) = generate(&g).unwrap();
    let mut sim = Simulation::new(s.clone());
    let mut bank = InProcess::new(&s, ControllerKind::Paper, FloatType::F64).unwrap();
    if !parallel {
        sim = sim.serial();
        bank = bank.serial();
    }
    let mut bits = Vec::new();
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
    bits
}

#[test]
fn shared_ticks_equal_the_serial_ticks_bit_for_bit() {
    let (serial, shared) = (trace(false, 300), trace(true, 300));
    assert_eq!(serial.len(), shared.len());
    assert!(
        serial == shared,
        "the shared run differs from the serial one"
    );
}
