//! The run's settings, at the bottom of the host's crates: where the controllers run
//! ([`Mode`], [`HilMode`]), how the processes wait ([`Wait`]) and step ([`Trigger`]), who
//! carries the neighbour samples ([`Neighbours`]), which controller ([`ControllerKind`]) in which
//! float type ([`FloatType`]), the board a firmware image runs on ([`Board`]), and the run's
//! name ([`valid_run_name`]).
//!
//! Every name here is kebab-case, the same in `summary.json`, on the command line and in a sweep
//! file. With the `clap` feature: the agent process's one command line ([`AgentArgs`]), parsed
//! by the agent and written out by whoever starts it ([`AgentArgs::to_args`]).
#![warn(missing_docs)]
#![forbid(unsafe_code)]

#[cfg(feature = "clap")]
mod args;
#[cfg(feature = "clap")]
pub mod flags;

#[cfg(feature = "clap")]
pub use args::{run_name, AgentArgs, AgentOutOfRange, BadRunName, ScenarioArgs};

use serde::Serialize;

/// How the host and the controller processes of a HIL run keep time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum HilMode {
    /// One controller process per agent over iceoryx2; time advances when all have answered.
    Lockstep,
    /// One controller process per agent over iceoryx2, host and agents at a fixed wall-clock rate.
    Realtime,
}

/// Where the controllers of a run ran: in the host's process, or one process per agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Controllers called directly in the host process (fastest).
    InProcess,
    /// Hardware in the loop: one controller process per agent.
    Hil(HilMode),
}

/// `in-process`, the one mode whose name is not a [`HilMode`]'s.
const IN_PROCESS: &str = "in-process";

impl Serialize for Mode {
    /// One name per mode: `in-process`, or the HIL mode's own.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::InProcess => s.serialize_str(IN_PROCESS),
            Self::Hil(m) => m.serialize(s),
        }
    }
}

impl Mode {
    /// Lockstep HIL.
    pub const LOCKSTEP: Self = Self::Hil(HilMode::Lockstep);
    /// Realtime HIL.
    pub const REALTIME: Self = Self::Hil(HilMode::Realtime);

    /// The HIL mode, `None` in process.
    pub fn hil(self) -> Option<HilMode> {
        match self {
            Self::InProcess => None,
            Self::Hil(m) => Some(m),
        }
    }
}

#[cfg(feature = "clap")]
impl clap::ValueEnum for Mode {
    fn value_variants<'a>() -> &'a [Self] {
        &[Self::InProcess, Self::LOCKSTEP, Self::REALTIME]
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        match self {
            Self::InProcess => Some(
                clap::builder::PossibleValue::new(IN_PROCESS)
                    .help("Controllers called directly in the host process (fastest)"),
            ),
            Self::Hil(m) => m.to_possible_value(),
        }
    }
}

/// How the processes of a HIL run wait for each other (`--wait`; the mechanisms are in
/// `hil::wake`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Wait {
    /// iceoryx2's event service: every wake-up is a datagram on a Unix socket.
    Event,
    /// A doorbell in shared memory; the waiter sleeps on it (futex) at once.
    Futex,
    /// A doorbell the waiter polls for a budget of microseconds, then sleeps on (futex).
    #[default]
    SpinThenWait,
    /// A doorbell the waiter polls without sleeping: right with a core per process.
    Busy,
}

/// What makes a realtime agent step (`--trigger`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Trigger {
    /// Its own clock: it wakes half a period after the host's deadline and steps on the newest
    /// input (a sampled-data controller of its own rate).
    #[default]
    Time,
    /// The input: it steps as soon as the host's input arrives, so input → output is the
    /// transport's latency.
    Event,
}

/// Who carries the neighbour samples of a HIL run (`--neighbours`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Neighbours {
    /// The host: its network emulator delivers each agent's samples with its input (exact,
    /// both modes).
    #[default]
    Host,
    /// The agents themselves: each publishes its own sample to its neighbours and applies the
    /// scenario's delay to what arrives (realtime only; the way a real fleet runs).
    Peer,
}

/// Which coupling gains the agents use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// The paper's controller ("controller 2"): γ from d̄ per edge.
    Paper,
    /// The comparison "controller 1" of ref. [31]: γ1 = γ2 = 1 on every edge.
    Baseline,
}

/// The float type the controller cores compute in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum FloatType {
    /// Double precision (the host's default).
    #[default]
    F64,
    /// Single precision, as on a Cortex-M4F: inputs are rounded to f32, outputs widened back.
    F32,
}

/// The emulated board a firmware image runs on under QEMU (docs/PORTING.md's matrix): each
/// name is QEMU's machine, and on RISC-V's `virt` its hart's extensions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Board {
    /// BBC micro:bit: an nRF51822, a Cortex-M0, no FPU, 16 KiB of RAM.
    Microbit,
    /// MPS2 AN385: a Cortex-M3, no FPU (the firmware's floats in software).
    Mps2An385,
    /// MPS2 AN386: a Cortex-M4F, single-precision FPU.
    #[default]
    Mps2An386,
    /// MPS2 AN500: a Cortex-M7, double-precision FPU (the firmware computes in f64).
    Mps2An500,
    /// MPS2 AN505: a Cortex-M33 (Armv8-M Mainline, TrustZone), single-precision FPU.
    Mps2An505,
    /// MPS3 AN547: a Cortex-M55 (Armv8.1-M, Helium), FPU with single and double precision.
    Mps3An547,
    /// RISC-V `virt` with an RV32IMAC hart: no FPU.
    VirtRv32imac,
    /// RISC-V `virt` with an RV32IMAFC hart: single-precision FPU.
    VirtRv32imafc,
}

impl Board {
    /// Every board, in the order of docs/PORTING.md's matrix.
    pub const ALL: [Self; 8] = [
        Self::Microbit,
        Self::Mps2An385,
        Self::Mps2An386,
        Self::Mps2An500,
        Self::Mps2An505,
        Self::Mps3An547,
        Self::VirtRv32imac,
        Self::VirtRv32imafc,
    ];
}

/// The longest run name: it is part of every iceoryx2 file name of the run.
pub const MAX_RUN_NAME: usize = 32;

/// Whether `run` is a run name: 1 to [`MAX_RUN_NAME`] letters, digits, `-` and `.`.
pub fn valid_run_name(run: &str) -> bool {
    !run.is_empty()
        && run.len() <= MAX_RUN_NAME
        && run
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'.')
}

/// The realtime rates accepted, Hz: a period from 10 µs to 1 s.
pub const RATE_HZ: core::ops::RangeInclusive<f64> = 1.0..=100_000.0;

/// The realtime periods accepted, ns: those of the accepted rates ([`RATE_HZ`]).
pub const PERIOD_NS: core::ops::RangeInclusive<u64> =
    (1e9 / *RATE_HZ.end()) as u64..=(1e9 / *RATE_HZ.start()) as u64;

/// The name the command line gives `v` (clap's, so a spawned agent parses what it is given).
#[cfg(feature = "clap")]
pub fn flag_value<T: clap::ValueEnum>(v: &T) -> String {
    v.to_possible_value()
        .map(|p| p.get_name().to_owned())
        .expect("no value of the run vocabulary is hidden from the command line")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mode_is_named_as_its_hil_mode_in_the_summary() {
        let json = |m: Mode| serde_json_like(&m);
        assert_eq!(json(Mode::InProcess), "in-process");
        assert_eq!(json(Mode::LOCKSTEP), "lockstep");
        assert_eq!(json(Mode::REALTIME), "realtime");
    }

    #[cfg(feature = "clap")]
    #[test]
    fn every_name_is_the_same_on_the_command_line_and_in_the_summary() {
        use clap::ValueEnum;
        fn same<T: ValueEnum + Serialize>() {
            for v in T::value_variants() {
                assert_eq!(flag_value(v), serde_json_like(v));
            }
        }
        same::<Mode>();
        same::<HilMode>();
        same::<Wait>();
        same::<Trigger>();
        same::<Neighbours>();
        same::<ControllerKind>();
        same::<FloatType>();
        same::<Board>();
    }

    #[test]
    fn run_names_are_short_and_plain() {
        assert!(valid_run_name("run-1.a"));
        for bad in ["", "a/b", "a b", "ä", &"x".repeat(MAX_RUN_NAME + 1)] {
            assert!(!valid_run_name(bad), "{bad:?}");
        }
        assert!(valid_run_name(&"x".repeat(MAX_RUN_NAME)));
    }

    #[test]
    fn the_period_range_is_the_rate_range() {
        assert_eq!(PERIOD_NS, 10_000..=1_000_000_000);
    }

    /// A unit variant's serde name.
    fn serde_json_like<T: Serialize>(v: &T) -> String {
        match serde_json::to_value(v) {
            Ok(serde_json::Value::String(s)) => s,
            other => panic!("not a name: {other:?}"),
        }
    }
}
