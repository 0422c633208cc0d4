//! Helpers for the workspace-level tests in `tests/tests/`.

/// The deterministic generator of random test points (the project's one, `scenario::rng`).
pub use scenario::rng::Rng;
