//! The messages' layout, proven at compile time.
//!
//! zerocopy derives `IntoBytes` (no padding) only for types without generic parameters (for a
//! generic `#[repr(C)]` struct it asks every field to be `Unaligned`, or of the one parameter's
//! type). The messages generic over [`WireFloat`] are therefore proven here instead, for both
//! floats, by the rule the derive applies to a concrete type: a `#[repr(C)]` struct whose
//! fields' sizes add up to its own size has no padding, when no field has any itself (numbers,
//! arrays of numbers, the non-generic types, which derive `IntoBytes`, and the generic ones,
//! proven here). The sizes at the end are the ones docs/HIL.md gives for what shared memory
//! carries.

use crate::*;
use core::mem::size_of;

/// The size of the field that `field` projects to.
const fn field_size<T, U>(_field: fn(&T) -> &U) -> usize {
    size_of::<U>()
}

/// Fails to compile unless every field of `$name<F>` is listed exactly once (an exhaustive
/// pattern) and, for `f64` and `f32`, the fields' sizes add up to the struct's: no padding.
macro_rules! no_padding {
    ($name:ident: $($field:ident),+) => {
        const _: () = {
            // Only type-checked, never called.
            #[allow(dead_code)]
            fn every_field_once<F: WireFloat>(m: $name<F>) {
                let $name { $($field: _),+ } = m;
            }
            assert!(size_of::<$name<f64>>() == 0 $(+ field_size(|m: &$name<f64>| &m.$field))+);
            assert!(size_of::<$name<f32>>() == 0 $(+ field_size(|m: &$name<f32>| &m.$field))+);
        };
    };
}

no_padding!(Measurement: tick, t, q, q_dot, x, agent, reserved);
no_padding!(NeighbourSample: sent_tick, sent_t, dxh, dxh_dot, from, reserved);
no_padding!(Command: tick, tau, agent, reserved);
no_padding!(Telemetry: xh, theta_k, theta_d, s, n_theta_d, projected, reserved);
no_padding!(StepOutput: command, sample, telemetry);
no_padding!(AgentInput: measurement, samples, n_samples, stop, sent_ns, epoch_ns, session,
    run_digest);
no_padding!(AgentOutput: output, status);
no_padding!(PeerSample: sample, sent_ns, session, pid, reserved);

// What shared memory carries, in bytes, as docs/HIL.md says.
const _: () = {
    assert!(size_of::<AgentInput<f64>>() == 1016);
    assert!(size_of::<AgentOutput<f64>>() == 432);
    assert!(size_of::<PeerSample<f64>>() == 88);
    assert!(size_of::<Announce>() == 32);
};
