//! The simulation of a run: the true plants, the network with its time-varying delays, the
//! tick loop over a [`ControllerBank`], the metrics and the recording. Nothing here knows of
//! processes or shared memory (the `hil` crate brings those) or of figures (`report`).
//!
//! One tick flows one way: measure → deliver → step the bank → publish → record → integrate.
#![warn(missing_docs)]

pub mod agents;
pub mod bank;
pub mod metrics;
pub mod network;
pub mod record;
pub mod team;
pub mod tick;

pub use agents::{ControllerKind, FloatType};
pub use bank::{BankError, BankTick, ControllerBank, InProcess, TickError};
pub use tick::{
    simulate, simulate_in_process, Ending, FaultLog, Outcome, SimError, Simulation, TickView,
};

/// The host's arm: the `plant` crate's arm in f64 (RK4 with a zero-order-hold torque). Only the
/// host simulates it; agents never see its parameters.
pub type Plant = plant::Plant<f64>;

/// Starts loading the cache line at `p` (where the CPU has an instruction for it): for the tick's
/// reads and writes that land all over memory much larger than the cache (senders' histories,
/// recorded series), asked for ahead of the work that uses them.
#[inline]
pub(crate) fn prefetch<T>(p: *const T) {
    // SAFETY: the target has SSE (the cfg); a prefetch reads nothing the program sees and never
    // faults, whatever the address.
    #[cfg(all(target_arch = "x86_64", target_feature = "sse"))]
    unsafe {
        core::arch::x86_64::_mm_prefetch::<{ core::arch::x86_64::_MM_HINT_T0 }>(p.cast());
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse")))]
    let _ = p;
}
