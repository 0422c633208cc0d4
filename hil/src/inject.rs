//! Faults injected on purpose, for the HIL tests only: this module exists only with the
//! `fault-injection` feature, which `sim-host`'s tests enable and no release build does.
//!
//! The host reads them from [`ENV`]: `SIM_HOST_INJECT="kill:3@500,nan:2@300"`; the agent
//! processes it spawns inherit the variable and apply the kinds that make them a rogue agent
//! (an output that lies about its sender or tick, or carries a NaN torque).

use shared::{AgentId, StepOutput};

/// The environment variable the host reads its injections from.
pub const ENV: &str = "SIM_HOST_INJECT";

/// A fault injected for tests: at `tick`, something happens to agent `agent`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Injection {
    /// What.
    pub kind: Kind,
    /// To whom.
    pub agent: AgentId,
    /// From which tick.
    pub tick: u64,
    /// To which tick (inclusive; `tick` itself for one tick).
    pub until: u64,
}

impl Injection {
    /// Whether it acts on agent `agent` at tick `tick`.
    pub fn hits(&self, agent: AgentId, tick: u64) -> bool {
        self.agent == agent && (self.tick..=self.until).contains(&tick)
    }
}

/// What is injected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// The measurement's q1 becomes NaN.
    Nan,
    /// The measurement names agent 999 (out of range).
    BadId,
    /// The agent's process is killed with SIGKILL just before the tick's input is sent.
    Kill,
    /// The measurement's x becomes 10³⁰⁰ m (finite, absurd).
    Huge,
    /// The first delivered neighbour sample's Δx̂ becomes 10³⁰⁰ m.
    HugeSample,
    /// Agent side: the output claims to come from agent 1 (command and sample).
    Impersonate,
    /// Agent side: the output's sample names agent 999.
    From999,
    /// Agent side: the output's sample has tick −5.
    NegativeTick,
    /// Agent side: the output's torque is NaN.
    NanTorque,
    /// Agent side: the output's sample has Δx̂ = 10³⁰⁰ m (finite, absurd).
    HugeOutput,
    /// Firmware agent: QEMU is killed before the tick's step is sent.
    FirmwareKill,
    /// Firmware agent: a byte of the tick's step frame is flipped on the serial link.
    FirmwareCorrupt,
    /// Firmware agent: the tick's step frame is sent twice.
    FirmwareDuplicate,
    /// Firmware agent: from this tick on, nothing is sent to the firmware.
    FirmwareSilent,
    /// Host side: sending the tick's input to the agent fails (as a broken topic would).
    SendFail,
}

/// The error of a send that [`Kind::SendFail`] makes fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("failed on purpose by the test injection `sendfail`")]
pub struct InjectedSendFailure;

/// An injection that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{ENV}: `{0}`: expected nan|badid|kill|huge|hugesample|impersonate|from999|negtick|nantau|hugeout|fwkill|fwcorrupt|fwdup|fwsilent|sendfail:AGENT@TICK[-TICK][,...]"
)]
pub struct InjectError(pub String);

/// Parses one `kind:AGENT@TICK`.
pub fn parse(s: &str) -> Result<Injection, InjectError> {
    let bad = || InjectError(s.to_owned());
    let (kind, rest) = s.split_once(':').ok_or_else(bad)?;
    let (agent, tick) = rest.split_once('@').ok_or_else(bad)?;
    let agent = agent.parse().ok().and_then(AgentId::new).ok_or_else(bad)?;
    let (tick, until) = match tick.split_once('-') {
        Some((a, b)) => (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?),
        None => {
            let t = tick.parse().map_err(|_| bad())?;
            (t, t)
        }
    };
    if until < tick {
        return Err(bad());
    }
    let kind = match kind {
        "nan" => Kind::Nan,
        "badid" => Kind::BadId,
        "kill" => Kind::Kill,
        "huge" => Kind::Huge,
        "hugesample" => Kind::HugeSample,
        "impersonate" => Kind::Impersonate,
        "from999" => Kind::From999,
        "negtick" => Kind::NegativeTick,
        "nantau" => Kind::NanTorque,
        "hugeout" => Kind::HugeOutput,
        "fwkill" => Kind::FirmwareKill,
        "fwcorrupt" => Kind::FirmwareCorrupt,
        "fwdup" => Kind::FirmwareDuplicate,
        "fwsilent" => Kind::FirmwareSilent,
        "sendfail" => Kind::SendFail,
        _ => return Err(bad()),
    };
    Ok(Injection {
        kind,
        agent,
        tick,
        until,
    })
}

/// The injections [`ENV`] asks for (none when it is unset or empty).
pub fn from_env() -> Result<Vec<Injection>, InjectError> {
    std::env::var(ENV)
        .unwrap_or_default()
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| parse(s.trim()))
        .collect()
}

/// Agent side: makes `out`, agent `agent`'s output of tick `tick`, lie as asked.
pub fn tamper(injections: &[Injection], agent: AgentId, tick: u64, out: &mut StepOutput<f64>) {
    for i in injections.iter().filter(|i| i.hits(agent, tick)) {
        match i.kind {
            Kind::Impersonate => {
                let other = AgentId::new(1).expect("1 is a valid id");
                out.command.agent = other;
                out.sample.from = other;
            }
            Kind::From999 => out.sample.from = AgentId::new(999).expect("999 is a valid id"),
            Kind::NegativeTick => out.sample.sent_tick = -5,
            Kind::NanTorque => out.command.tau[0] = f64::NAN,
            Kind::HugeOutput => out.sample.dxh[0] = 1e300,
            _ => {}
        }
    }
}

/// Firmware agent side: the fault the link of agent `agent` suffers at tick `tick`, if any.
pub fn link_fault(
    injections: &[Injection],
    agent: AgentId,
    tick: u64,
) -> Option<pil_host::LinkFault> {
    use pil_host::LinkFault;
    injections
        .iter()
        .filter(|i| i.hits(agent, tick))
        .find_map(|i| match i.kind {
            Kind::FirmwareKill => Some(LinkFault::Kill),
            Kind::FirmwareCorrupt => Some(LinkFault::Corrupt),
            Kind::FirmwareDuplicate => Some(LinkFault::Duplicate),
            Kind::FirmwareSilent => Some(LinkFault::Silent),
            _ => None,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn injections_parse_and_bad_ones_are_refused() {
        assert_eq!(
            parse("kill:3@500"),
            Ok(Injection {
                kind: Kind::Kill,
                agent: AgentId::new(3).unwrap(),
                tick: 500,
                until: 500,
            })
        );
        assert!(parse("nan:1@0-500")
            .unwrap()
            .hits(AgentId::new(1).unwrap(), 250));
        for bad in [
            "boom:1@2",
            "nan:0@2",
            "nan:1",
            "nan:x@1",
            "kill:2@-1",
            "nan:1@9-3",
        ] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }
}
