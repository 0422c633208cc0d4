//! Distributions of a sweep's outcomes per group, and paired comparisons of two controllers on
//! the same samples (the Wilcoxon signed-rank test).

use serde::Serialize;

/// Median, quartiles and the worst of a set of values; `never` counts values that did not
/// happen (a convergence time past the end), which are worse than any number.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Distribution {
    /// Values counted.
    pub n: usize,
    /// Of them, how many never happened.
    pub never: usize,
    /// Lower quartile (`None` when a quartile falls among the `never`s).
    pub q1: Option<f64>,
    /// Median.
    pub median: Option<f64>,
    /// Upper quartile.
    pub q3: Option<f64>,
    /// Worst: the largest value, `None` when any never happened.
    pub worst: Option<f64>,
}

/// The `q` quantile (0..=1) of sorted `v`, linearly interpolated.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let pos = q * (v.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos - pos.floor());
    // An exact position takes its value as it is (0 · ∞ would be NaN next to a never).
    if frac == 0.0 {
        return v[i];
    }
    if i + 1 < v.len() {
        v[i] + frac * (v[i + 1] - v[i])
    } else {
        v[i]
    }
}

impl Distribution {
    /// The distribution of `values` (`None`: never happened).
    pub fn of(values: impl IntoIterator<Item = Option<f64>>) -> Self {
        let mut happened = Vec::new();
        let mut never = 0;
        for v in values {
            match v {
                Some(x) if x.is_finite() => happened.push(x),
                _ => never += 1,
            }
        }
        happened.sort_by(f64::total_cmp);
        let n = happened.len() + never;
        // Quantiles over all n values, the nevers as +∞ at the top: one that falls among (or
        // between a number and) them did not happen.
        let all: Vec<f64> = happened
            .iter()
            .copied()
            .chain(std::iter::repeat_n(f64::INFINITY, never))
            .collect();
        let q = |q: f64| {
            (!all.is_empty())
                .then(|| quantile(&all, q))
                .filter(|x| x.is_finite())
        };
        Self {
            n,
            never,
            q1: q(0.25),
            median: q(0.5),
            q3: q(0.75),
            worst: if never > 0 {
                None
            } else {
                happened.last().copied()
            },
        }
    }
}

/// A paired comparison of controller B against controller A on the same samples.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Paired {
    /// Pairs where both ran (status ok).
    pub pairs: usize,
    /// Median of B − A.
    pub median_difference: f64,
    /// Fraction of pairs where A's value is smaller (A better, for an error).
    pub a_smaller: f64,
    /// Wilcoxon signed-rank statistic W+ (sum of the ranks of positive B − A).
    pub w_plus: f64,
    /// Its two-sided p-value (normal approximation with tie and zero corrections; `None` below
    /// 10 non-zero differences, where the approximation is poor).
    pub p_value: Option<f64>,
}

/// B − A paired over `pairs` of (a, b).
pub fn paired(pairs: &[(f64, f64)]) -> Paired {
    let mut d: Vec<f64> = pairs.iter().map(|(a, b)| b - a).collect();
    d.sort_by(f64::total_cmp);
    let median_difference = if d.is_empty() {
        f64::NAN
    } else {
        quantile(&d, 0.5)
    };
    let a_smaller = pairs.iter().filter(|(a, b)| a < b).count() as f64 / pairs.len().max(1) as f64;
    // Ranks of |d| over the non-zero differences, ties given their mean rank.
    let mut nz: Vec<f64> = d.into_iter().filter(|x| *x != 0.0).collect();
    nz.sort_by(|x, y| x.abs().total_cmp(&y.abs()));
    let n = nz.len();
    let (mut w_plus, mut tie_term, mut i) = (0.0, 0.0, 0);
    while i < n {
        let mut j = i;
        while j + 1 < n && nz[j + 1].abs() == nz[i].abs() {
            j += 1;
        }
        let rank = (i + j + 2) as f64 / 2.0;
        let t = (j - i + 1) as f64;
        tie_term += t * t * t - t;
        w_plus += nz[i..=j].iter().filter(|x| **x > 0.0).count() as f64 * rank;
        i = j + 1;
    }
    let nf = n as f64;
    let mean = nf * (nf + 1.0) / 4.0;
    let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - tie_term / 48.0;
    let p_value = (n >= 10 && var > 0.0).then(|| {
        let z = (w_plus - mean).abs() / var.sqrt();
        (2.0 * normal_tail(z)).min(1.0)
    });
    Paired {
        pairs: pairs.len(),
        median_difference,
        a_smaller,
        w_plus,
        p_value,
    }
}

/// P(Z > z) of a standard normal (Abramowitz–Stegun 7.1.26 through erfc; error < 1.5e-7).
fn normal_tail(z: f64) -> f64 {
    let x = z / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    0.5 * poly * (-x * x).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quartiles_of_a_known_set_and_nevers_at_the_top() {
        let d = Distribution::of((1..=9).map(|i| Some(i as f64)));
        assert_eq!(
            (d.q1, d.median, d.q3, d.worst),
            (Some(3.0), Some(5.0), Some(7.0), Some(9.0))
        );
        // Five of nine never happened: the median is among them.
        let d = Distribution::of([
            Some(1.0),
            Some(2.0),
            Some(3.0),
            Some(4.0),
            None,
            None,
            None,
            None,
            None,
        ]);
        assert_eq!(d.never, 5);
        assert_eq!(d.median, None, "{d:?}");
        assert_eq!(d.q1, Some(3.0));
        assert_eq!(d.worst, None, "the worst never happened");
        // The median of [1, 2, never] is 2: an exact position next to a never.
        let d = Distribution::of([Some(1.0), Some(2.0), None]);
        assert_eq!((d.median, d.q3), (Some(2.0), None));
    }

    #[test]
    fn the_signed_rank_test_sees_a_consistent_shift_and_not_noise() {
        // B = A + 1 on 20 pairs: every difference positive, W+ = 210, p ≈ 1.9e-6 (exact 1.9e-6).
        let shifted: Vec<(f64, f64)> = (0..20)
            .map(|i| (i as f64, i as f64 + 1.0 + i as f64 * 1e-3))
            .collect();
        let p = paired(&shifted);
        assert_eq!(p.w_plus, 210.0);
        assert!(p.p_value.unwrap() < 1e-4, "{p:?}");
        assert_eq!(p.a_smaller, 1.0);
        // Alternating ±: no evidence.
        let noise: Vec<(f64, f64)> = (0..20)
            .map(|i| {
                (
                    0.0,
                    if i % 2 == 0 {
                        1.0 + i as f64
                    } else {
                        -(1.0 + i as f64)
                    },
                )
            })
            .collect();
        assert!(paired(&noise).p_value.unwrap() > 0.5);
        assert!((normal_tail(1.959_964) - 0.025).abs() < 1e-6);
    }
}
