//! Helpers for the workspace-level tests in `tests/tests/`.
#![forbid(unsafe_code)]

/// The deterministic generator of random test points (the project's one, `scenario::rng`).
pub use scenario::rng::Rng;
