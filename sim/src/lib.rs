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
pub use bank::{BankError, ControllerBank, InProcess, TickError};
pub use tick::{simulate, simulate_in_process, Ending, FaultLog, Outcome, SimError, Simulation};

/// The host's arm: the `plant` crate's arm in f64 (RK4 with a zero-order-hold torque). Only the
/// host simulates it; agents never see its parameters.
pub type Plant = plant::Plant<f64>;
