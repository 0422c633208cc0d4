//! Helpers for the workspace-level tests in `tests/tests/`.

/// A small deterministic generator (xorshift64*) for random test points; no dependency, and
/// the same points on every machine.
pub struct Rng(u64);

impl Rng {
    /// A generator from a non-zero seed.
    pub fn new(seed: u64) -> Self {
        Self(seed.max(1))
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }

    /// A 2-vector with entries uniform in [lo, hi).
    pub fn vec2(&mut self, lo: f64, hi: f64) -> [f64; 2] {
        [self.uniform(lo, hi), self.uniform(lo, hi)]
    }
}
