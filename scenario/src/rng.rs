//! The project's one random number generator: SplitMix64. Sweeps seed one stream per draw from
//! the sweep's seed (so a sample draws the same values whatever order or thread it runs in, and
//! reproduces from its seed alone), the network one per impaired edge, `generate` one per
//! scenario. Deterministic everywhere: the same seed gives the same numbers on every machine.

/// Mixes `x` (SplitMix64's finalizer: a bijection of u64 with full avalanche).
pub fn mix(mut x: u64) -> u64 {
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// The seed of draw `s` of a sweep seeded with `seed`.
pub fn sample_seed(seed: u64, s: u64) -> u64 {
    mix(mix(seed) ^ s.wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

/// A SplitMix64 stream.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// The stream of sample seed `seed` ([`sample_seed`]).
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix(self.0)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi].
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Normal with mean `mean` and standard deviation `sd` (Box–Muller).
    pub fn normal(&mut self, mean: f64, sd: f64) -> f64 {
        let (u1, u2) = (1.0 - self.unit(), self.unit());
        mean + sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// An index below `n` (> 0).
    pub fn index(&mut self, n: usize) -> usize {
        ((self.unit() * n as f64) as usize).min(n - 1)
    }

    /// A 2-vector with entries uniform in [lo, hi].
    pub fn vec2(&mut self, lo: f64, hi: f64) -> [f64; 2] {
        [self.uniform(lo, hi), self.uniform(lo, hi)]
    }

    /// Whether an event of probability `p` happens.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_in_range_and_their_moments_are_right() {
        let mut r = Rng::new(sample_seed(1, 0));
        let n = 100_000;
        let u: Vec<f64> = (0..n).map(|_| r.uniform(-2.0, 4.0)).collect();
        assert!(u.iter().all(|v| (-2.0..=4.0).contains(v)));
        let mean = u.iter().sum::<f64>() / n as f64;
        assert!((mean - 1.0).abs() < 0.03, "{mean}");
        let g: Vec<f64> = (0..n).map(|_| r.normal(3.0, 0.5)).collect();
        let m = g.iter().sum::<f64>() / n as f64;
        let sd = (g.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!(
            (m - 3.0).abs() < 0.01 && (sd - 0.5).abs() < 0.01,
            "{m} {sd}"
        );
        let mut counts = [0usize; 3];
        (0..30_000).for_each(|_| counts[r.index(3)] += 1);
        assert!(
            counts.iter().all(|&c| (9_500..10_500).contains(&c)),
            "{counts:?}"
        );
    }

    #[test]
    fn samples_have_their_own_streams() {
        let a = Rng::new(sample_seed(7, 1)).next_u64();
        assert_eq!(a, Rng::new(sample_seed(7, 1)).next_u64(), "reproducible");
        assert_ne!(a, Rng::new(sample_seed(7, 2)).next_u64());
        assert_ne!(a, Rng::new(sample_seed(8, 1)).next_u64());
    }
}
