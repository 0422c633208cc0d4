//! The two gates where the bytes of a HIL run's shared memory enter (docs/HIL.md, threat
//! model): the host's inspection of an agent's output (hil/src/inspect.rs) and an agent's check
//! of the ids in its input (`hil::agent::check_ids`). The wire types are `FromBytes`, so any
//! bytes are a message: whatever they are, neither gate panics, and whatever a gate accepts
//! holds to what it promises. The promises are asserted here as their docs state them, not
//! through the gates' own helpers.
//!
//! Input: a `project_fuzz::Expectation` (which gate, what it expects), then the message's
//! bytes, cut to its size or padded with zeros. An expectation no host or agent could have
//! (agent 0, a period that is not positive, …) is skipped.
#![no_main]

use hil::inspect::{inspect, Expected, MAX_TORQUE};
use libfuzzer_sys::fuzz_target;
use project_fuzz::{read_padded, Expectation};
use shared::{AgentId, Faults, PeerStatus, MAX_DYN_PARAMS, MAX_NEIGHBOURS};
use shm::{Input, Output};
use zerocopy::FromBytes;

fuzz_target!(|data: &[u8]| {
    let Ok((x, message)) = Expectation::read_from_prefix(data) else {
        return;
    };
    if x.gate & 1 == 0 {
        if let Some(e) = x.expected() {
            output(&read_padded(message), &e);
        }
    } else if let Some((me, agents)) = x.reader() {
        input(&read_padded(message), me, agents);
    }
});

/// The host's inspection of `o`: what it accepts holds to what it promises.
fn output(o: &Output, e: &Expected) {
    if inspect(o, e).is_ok() {
        accepted(o, e);
    }
}

/// What [`inspect`] promises of an output it accepts (its docs).
fn accepted(o: &Output, e: &Expected) {
    let (c, s, t) = (&o.output.command, &o.output.sample, &o.output.telemetry);
    let st = &o.status;
    assert_eq!((st.session, st.run_digest), (e.session, e.run_digest));
    let faults = Faults::from_bits(st.faults.bits()).expect("only known flags");
    assert!(!faults.intersects(Faults::HOST_ONLY), "{faults:?}");
    assert_eq!(c.agent, e.agent);
    assert!(
        c.tau.iter().all(|v| v.is_finite() && v.abs() <= MAX_TORQUE),
        "{:?}",
        c.tau
    );
    let within = |v: &[f64], bound: f64| v.iter().all(|x| x.is_finite() && x.abs() <= bound);
    assert!(within(&s.dxh, e.bounds.position) && within(&s.dxh_dot, e.bounds.rate));
    if faults.publishes() {
        assert_eq!(s.from, e.agent);
        assert_eq!(i64::try_from(e.tick).ok(), Some(s.sent_tick));
        assert!((s.sent_t - s.sent_tick as f64 * e.period).abs() <= e.period / 2.0);
    }
    assert!(t.projected <= 1);
    assert!(t.n_theta_d == 0 || usize::from(t.n_theta_d) == e.n_theta_d);
    assert!(t.theta_d().len() <= MAX_DYN_PARAMS);
    let telemetry = [&t.xh[..], &t.theta_k, &t.theta_d, &t.s];
    assert!(telemetry.iter().all(|v| v.iter().all(|x| x.is_finite())));
    match e.peer_links {
        None => assert_eq!(st.peer, PeerStatus::default()),
        Some(links) => {
            assert_eq!(st.peer.present, 1);
            assert!(st.peer.shortfall_ticks[links..].iter().all(|&k| k == 0));
            assert!(st.peer.received as usize <= links * 2 * hil::inspect::PEER_BUFFER);
        }
    }
}

/// Agent `me`'s check of the ids in `input`, in a run of `agents`: what it accepts is
/// addressed to `me`, and every sample it hands the controller names an agent of the run.
fn input(input: &Input, me: AgentId, agents: usize) {
    let samples = input.samples();
    assert!(samples.len() <= MAX_NEIGHBOURS);
    if hil::agent::check_ids(&input.measurement, samples, me, agents).is_ok() {
        assert_eq!(input.measurement.agent, me);
        for s in samples {
            let from = AgentId::new(s.from.get()).expect("no sample from agent 0");
            assert!(
                from.index() < agents,
                "a sample from agent {from} of {agents}"
            );
        }
    }
}
