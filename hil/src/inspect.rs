//! The host trusts nothing it receives: every field of an agent's output is checked against what
//! the host expects of that agent at that tick before anything of it is applied, recorded or
//! published. A bad output is that agent's fault (`Faults::BAD_OUTPUT`), never a panic.

pub use report::{BadOutput, Field};
use shared::{AgentId, Faults, NeighbourSample, MAX_DYN_PARAMS, MAX_NEIGHBOURS};
use shm::Output;

/// What the host expects of one agent's answer to one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Expected {
    /// The agent whose output service it came from.
    pub agent: AgentId,
    /// The tick asked for.
    pub tick: u64,
    /// The controller period, s.
    pub period: f64,
    /// The scenario's number of dynamic parameters.
    pub n_theta_d: usize,
    /// The session the agent's current process belongs to.
    pub session: shared::Session,
    /// What the host runs (the digest of scenario, controller and float type).
    pub run_digest: u64,
    /// The scenario's bounds on what an agent may send its neighbours (Δx̂, Δx̂̇).
    pub bounds: controller::Plausible<f64>,
    /// Peer to peer (`--neighbours peer`): the agent's number of links, what its peer report
    /// may fill; `None` when the host delivers the samples (the report must then be empty).
    pub peer_links: Option<usize>,
}

/// Samples a peer-to-peer subscriber holds between two looks (`hil::peer`; overflow drops the
/// oldest, so a receiver that slept this many periods still finds the newest): a peer report's
/// `received` is bounded by it.
pub const PEER_BUFFER: usize = 16;

/// Largest |τ| component the host believes, N m: a sanity bound far above any torque a scenario
/// within its limits needs (the paper's run peaks at 28 N m), so that a rogue agent's finite but
/// absurd torque never reaches a plant that has no `[limits] torque` to saturate it.
pub const MAX_TORQUE: f64 = 1e9;

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Whether a sample's send time is its tick's: within half a period (f32 agents widen their
/// time).
pub fn at_its_tick(s: &NeighbourSample<f64>, period: f64) -> bool {
    let off = (s.sent_t - shared::tick_time(s.sent_tick, period)).abs();
    !off.is_nan() && off <= period / 2.0
}

/// Whether a sample's Δx̂ and Δx̂̇ are finite and within the scenario's bounds: what every
/// receiver would refuse.
pub fn sample_values(
    s: &NeighbourSample<f64>,
    bounds: &controller::Plausible<f64>,
) -> Result<(), BadOutput> {
    use controller::Plausible;
    if !(finite(&s.dxh) && finite(&s.dxh_dot)) {
        return Err(BadOutput::NonFinite {
            field: Field::Sample,
        });
    }
    if !(Plausible::holds(bounds.position, &s.dxh) && Plausible::holds(bounds.rate, &s.dxh_dot)) {
        return Err(BadOutput::Implausible {
            field: Field::Sample,
        });
    }
    Ok(())
}

/// Checks every field of `o` against `e`; the first thing wrong.
///
/// `o` may hold any bytes (the wire types are `FromBytes`). An output it accepts has `e`'s
/// session and run digest; known fault flags, none of [`Faults::HOST_ONLY`]; `e`'s agent in
/// its command; a finite torque within [`MAX_TORQUE`]; a sample whose Δx̂ and Δx̂̇ are finite
/// and within `e.bounds`, and which, if its faults let it be published, is `e`'s agent's of
/// tick `e.tick` ([`at_its_tick`]); `projected` 0 or 1, no or `e.n_theta_d` dynamic parameters
/// (at most [`MAX_DYN_PARAMS`]), finite telemetry; a peer report as [`Expected::peer_links`]
/// allows. Its reserved fields are not read, and its command's tick is the caller's to match.
pub fn inspect(o: &Output, e: &Expected) -> Result<(), BadOutput> {
    let (c, s, t) = (&o.output.command, &o.output.sample, &o.output.telemetry);
    if o.status.session.token != e.session.token {
        return Err(BadOutput::WrongToken { pid: o.status.pid });
    }
    if o.status.session != e.session {
        return Err(BadOutput::ForeignSession {
            incarnation: o.status.session.incarnation,
        });
    }
    if o.status.run_digest != e.run_digest {
        return Err(BadOutput::OtherScenario {
            pid: o.status.pid,
            digest: o.status.run_digest,
        });
    }
    let bits = o.status.faults.bits();
    let Some(faults) = Faults::from_bits(bits).filter(|f| !f.intersects(Faults::HOST_ONLY)) else {
        return Err(BadOutput::Faults { bits });
    };
    if c.agent.get() != e.agent.get() {
        // Compared as numbers: a received id is not trusted to satisfy `AgentId`'s invariant.
        return Err(BadOutput::WrongAgent {
            field: Field::CommandAgent,
            got: c.agent.get(),
        });
    }
    // The sample is checked when it is to be published; a refused tick carries the last one.
    if faults.publishes() {
        if s.from.get() != e.agent.get() {
            return Err(BadOutput::WrongAgent {
                field: Field::SampleFrom,
                got: s.from.get(),
            });
        }
        if i64::try_from(e.tick).ok() != Some(s.sent_tick) {
            return Err(BadOutput::WrongTick {
                field: Field::SampleTick,
            });
        }
        if !at_its_tick(s, e.period) {
            return Err(BadOutput::WrongTick {
                field: Field::SampleTime,
            });
        }
    }
    if !finite(&c.tau) {
        return Err(BadOutput::NonFinite {
            field: Field::Torque,
        });
    }
    if !controller::Plausible::holds(MAX_TORQUE, &c.tau) {
        return Err(BadOutput::Implausible {
            field: Field::Torque,
        });
    }
    sample_values(s, &e.bounds)?;
    let n = usize::from(t.n_theta_d);
    // An agent that never stepped reports no parameters (idle telemetry); otherwise all of them.
    if t.projected > 1 {
        return Err(BadOutput::Malformed {
            field: Field::Projected,
        });
    }
    if n > MAX_DYN_PARAMS || (n != 0 && n != e.n_theta_d) {
        return Err(BadOutput::ParameterCount { got: t.n_theta_d });
    }
    if !peer_report_fits(&o.status.peer, e) {
        return Err(BadOutput::Malformed { field: Field::Peer });
    }
    if !(finite(&t.xh) && finite(&t.theta_k) && finite(&t.theta_d) && finite(&t.s)) {
        return Err(BadOutput::NonFinite {
            field: Field::Telemetry,
        });
    }
    Ok(())
}

/// Whether an agent's peer report is one it can make: empty when the host delivers the
/// samples; else present, a lag only on its links and never beyond the run (the sample due is
/// at most tick k − 1, the newest arrived at least −1), and no more samples than its
/// subscribers hold.
fn peer_report_fits(p: &shared::PeerStatus, e: &Expected) -> bool {
    let Some(links) = e.peer_links else {
        return *p == shared::PeerStatus::default();
    };
    let lag_bound = u32::try_from(e.tick).unwrap_or(u32::MAX);
    p.present == 1
        && p.reserved == 0
        && (p.received > 0 || p.transit_max_ns == 0)
        // Samples keep arriving while a subscriber is drained: twice its buffer per link.
        && p.received as usize <= links * 2 * PEER_BUFFER
        && p.shortfall_ticks[..links.min(MAX_NEIGHBOURS)]
            .iter()
            .all(|&t| t <= lag_bound)
        && p.shortfall_ticks[links.min(MAX_NEIGHBOURS)..]
            .iter()
            .all(|&t| t == 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::AgentStatus;

    fn expected() -> Expected {
        Expected {
            agent: AgentId::new(3).unwrap(),
            tick: 7,
            period: 1e-3,
            n_theta_d: 2,
            session: shared::Session {
                token: 7,
                incarnation: 1,
                reserved: 0,
            },
            run_digest: 0xfeed,
            bounds: controller::Plausible {
                position: 10.0,
                rate: 100.0,
            },
            peer_links: None,
        }
    }

    fn good() -> Output {
        let id = AgentId::new(3).unwrap();
        let mut output = sim::bank::idle_output(id);
        output.command.tick = 7;
        output.sample.sent_tick = 7;
        output.sample.sent_t = 0.007;
        output.telemetry.n_theta_d = 2;
        Output {
            output,
            status: AgentStatus {
                session: expected().session,
                run_digest: expected().run_digest,
                pid: 77,
                ..AgentStatus::default()
            },
        }
    }

    #[test]
    fn a_well_formed_output_passes() {
        assert_eq!(inspect(&good(), &expected()), Ok(()));
    }

    #[test]
    fn every_wrong_field_is_named() {
        type Breakage = fn(&mut Output);
        let cases: [(Breakage, BadOutput); 17] = [
            (
                |o| o.status.run_digest = 0xbeef,
                BadOutput::OtherScenario {
                    pid: 77,
                    digest: 0xbeef,
                },
            ),
            (
                |o| o.output.command.tau[0] = -1e300,
                BadOutput::Implausible {
                    field: Field::Torque,
                },
            ),
            (
                |o| o.output.sample.dxh[1] = 1e300,
                BadOutput::Implausible {
                    field: Field::Sample,
                },
            ),
            (
                |o| o.output.sample.dxh_dot[0] = -1e3,
                BadOutput::Implausible {
                    field: Field::Sample,
                },
            ),
            (
                |o| o.status.session.token = 8,
                BadOutput::WrongToken { pid: 77 },
            ),
            (
                |o| o.status.session.incarnation = 0,
                BadOutput::ForeignSession { incarnation: 0 },
            ),
            (
                |o| o.output.sample.from = AgentId::new(999).unwrap(),
                BadOutput::WrongAgent {
                    field: Field::SampleFrom,
                    got: 999,
                },
            ),
            (
                |o| o.output.command.agent = AgentId::new(1).unwrap(),
                BadOutput::WrongAgent {
                    field: Field::CommandAgent,
                    got: 1,
                },
            ),
            // An id of no agent, as only bytes make one.
            (
                |o| o.output.command.agent = zerocopy::FromZeros::new_zeroed(),
                BadOutput::WrongAgent {
                    field: Field::CommandAgent,
                    got: 0,
                },
            ),
            (
                |o| o.output.sample.from = zerocopy::FromZeros::new_zeroed(),
                BadOutput::WrongAgent {
                    field: Field::SampleFrom,
                    got: 0,
                },
            ),
            (
                |o| o.output.sample.sent_tick = -5,
                BadOutput::WrongTick {
                    field: Field::SampleTick,
                },
            ),
            (
                |o| o.output.sample.sent_t = f64::NAN,
                BadOutput::WrongTick {
                    field: Field::SampleTime,
                },
            ),
            (
                |o| o.output.command.tau[1] = f64::NAN,
                BadOutput::NonFinite {
                    field: Field::Torque,
                },
            ),
            (
                |o| o.output.sample.dxh_dot[0] = f64::INFINITY,
                BadOutput::NonFinite {
                    field: Field::Sample,
                },
            ),
            (
                |o| o.output.telemetry.theta_d[4] = f64::NAN,
                BadOutput::NonFinite {
                    field: Field::Telemetry,
                },
            ),
            (
                |o| o.output.telemetry.n_theta_d = 200,
                BadOutput::ParameterCount { got: 200 },
            ),
            (
                |o| o.status.faults = Faults::LOST,
                BadOutput::Faults {
                    bits: Faults::LOST.bits(),
                },
            ),
        ];
        for (break_it, want) in cases {
            let mut o = good();
            break_it(&mut o);
            assert_eq!(inspect(&o, &expected()), Err(want));
        }
    }

    /// A peer report only where the agents carry their samples, and only one they can make.
    #[test]
    fn a_peer_report_is_believed_only_as_it_can_be() {
        let peer = Expected {
            peer_links: Some(3),
            ..expected()
        };
        let reported = |f: fn(&mut shared::PeerStatus)| {
            let mut o = good();
            o.status.peer.present = 1;
            o.status.peer.received = 3;
            o.status.peer.shortfall_ticks[..3].copy_from_slice(&[0, 2, 7]);
            f(&mut o.status.peer);
            o
        };
        let bad = Err(BadOutput::Malformed { field: Field::Peer });
        assert_eq!(inspect(&reported(|_| {}), &peer), Ok(()));
        assert_eq!(inspect(&good(), &peer), bad, "no report where one is due");
        assert_eq!(
            inspect(&reported(|_| {}), &expected()),
            bad,
            "a report where none is"
        );
        let lies: [fn(&mut shared::PeerStatus); 6] = [
            |p| p.shortfall_ticks[3] = 1,
            |p| p.shortfall_ticks[15] = 1,
            |p| p.shortfall_ticks[0] = 8,
            |p| p.present = 2,
            |p| p.reserved = 1,
            |p| p.received = u32::MAX,
        ];
        for lie in lies {
            assert_eq!(inspect(&reported(lie), &peer), bad);
        }
    }

    #[test]
    fn a_refused_tick_may_carry_the_last_sample_but_not_a_bad_torque() {
        let mut o = good();
        o.status.faults = Faults::SINGULAR_JACOBIAN;
        o.output.sample.sent_tick = 3;
        o.output.sample.sent_t = 0.003;
        assert_eq!(
            inspect(&o, &expected()),
            Ok(()),
            "its sample is not published"
        );
        o.output.command.tau[0] = f64::NAN;
        assert!(inspect(&o, &expected()).is_err());
    }

    #[test]
    fn an_agent_may_report_its_own_refusals_but_not_the_hosts_verdicts() {
        let mut o = good();
        o.status.faults = Faults::SINGULAR_JACOBIAN | Faults::RESTARTED;
        assert_eq!(inspect(&o, &expected()), Ok(()));
        o.status.faults = Faults::from_bits_retain(1 << 20);
        assert!(inspect(&o, &expected()).is_err());
    }
}
