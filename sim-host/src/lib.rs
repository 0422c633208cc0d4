//! The host side of the project: the true plants, the network with its time-varying delays,
//! scenario files, the tick loop, recording, figures and reports. The control law itself lives
//! in the `no_std` `controller` crate; the host only moves its messages.
#![warn(missing_docs)]

pub mod agents;
pub mod check;
pub mod cli;
pub mod figures;
pub mod generate;
pub mod hil;
pub mod metrics;
pub mod network;
pub mod plant;
pub mod record;
pub mod report;
pub mod scenario;
pub mod sim;
