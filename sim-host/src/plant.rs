//! The true arm, host side: the `plant` crate's arm in f64 (SPEC §1, RK4 with a zero-order-hold
//! torque). Only the host simulates it; agents never see its parameters.

pub use plant::{ArmParams, JointState as GenericJointState, Plant as GenericPlant};

/// The host's arm.
pub type Plant = plant::Plant<f64>;

/// The host's joint state.
pub type JointState = plant::JointState<f64>;
