//! Streaming run metrics (docs/SPEC.md §7 quantities): errors per tick, checkpoints, convergence times.

use serde::Serialize;

/// ‖a − b‖ of two task-space points, m.
pub fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Scratch space for [`synchronization`], kept by its caller so that evaluating it allocates
/// nothing once its buffers have grown to the number of agents.
#[derive(Clone, Debug, Default)]
pub struct PairScratch {
    sorted: Vec<[f64; 2]>,
    hull: Vec<[f64; 2]>,
}

/// Twice the signed area of the triangle o, a, b (> 0: a counter-clockwise turn).
fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Drops points that cannot be vertices of the convex hull of `points` (Akl–Toussaint): those
/// strictly inside the polygon of the extreme points in eight directions. A cluster of agents
/// leaves the hull's sort a few dozen points instead of all of them.
fn drop_inner_points(points: &mut Vec<[f64; 2]>) {
    // The directions x, x + y, y, y − x; the largest of each and then the smallest go round
    // counter-clockwise (east, north-east, north, north-west, west, ...).
    let key = |p: [f64; 2]| [p[0], p[0] + p[1], p[1], p[1] - p[0]];
    let Some(&first) = points.first() else {
        return;
    };
    let k = key(first);
    let mut hi: [(f64, [f64; 2]); 4] = core::array::from_fn(|d| (k[d], first));
    let mut lo = hi;
    for &p in points.iter() {
        let k = key(p);
        for d in 0..4 {
            if k[d] > hi[d].0 {
                hi[d] = (k[d], p);
            }
            if k[d] < lo[d].0 {
                lo[d] = (k[d], p);
            }
        }
    }
    let polygon = [hi[0], hi[1], hi[2], hi[3], lo[0], lo[1], lo[2], lo[3]].map(|(_, p)| p);
    // Strictly left of every edge: inside whatever the polygon's shape (each edge then turns
    // about the point one way, so it winds round it), and on no edge.
    points.retain(|&p| !(0..8).all(|e| cross(polygon[e], polygon[(e + 1) % 8], p) > 0.0));
}

/// The synchronization error at one instant: ‖x_i − x_j‖ over all pairs i < j of the positions
/// `xs`, RMS and maximum, in O(N log N): the RMS from Σ_{i<j} ‖x_i − x_j‖² = N Σ_i ‖x_i − x̄‖²,
/// the maximum as the diameter of the points' convex hull (rotating calipers), which is the
/// distance of one pair, computed as [`distance`] computes it. Any non-finite position makes
/// both NaN.
pub fn synchronization(xs: impl Iterator<Item = [f64; 2]>, s: &mut PairScratch) -> Spread {
    s.sorted.clear();
    s.sorted.extend(xs);
    let n = s.sorted.len();
    if n < 2 {
        return Spread::default();
    }
    let nf = n as f64;
    let mean = s
        .sorted
        .iter()
        .fold([0.0; 2], |m, x| [m[0] + x[0], m[1] + x[1]])
        .map(|c| c / nf);
    let ss: f64 = s
        .sorted
        .iter()
        .map(|x| (x[0] - mean[0]).powi(2) + (x[1] - mean[1]).powi(2))
        .sum();
    if !ss.is_finite() {
        return Spread {
            rms: f64::NAN,
            max: f64::NAN,
        };
    }
    let rms = (2.0 * ss / (nf - 1.0)).sqrt();
    drop_inner_points(&mut s.sorted);
    // Andrew's monotone chain: the hull counter-clockwise, without collinear points.
    s.sorted
        .sort_unstable_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let hull = &mut s.hull;
    hull.clear();
    for pass in 0..2 {
        let start = hull.len();
        let points: &mut dyn Iterator<Item = &[f64; 2]> = if pass == 0 {
            &mut s.sorted.iter()
        } else {
            &mut s.sorted.iter().rev()
        };
        for &p in points {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    let h = hull.len();
    let max = match h {
        // The extreme points are never dropped: at least one point is left.
        0 | 1 => distance(s.sorted[0], s.sorted[s.sorted.len() - 1]),
        2 => distance(hull[0], hull[1]),
        _ => {
            // Rotating calipers: for each hull edge, the vertex farthest from its line.
            let (mut j, mut best) = (1, 0.0f64);
            for i in 0..h {
                let next = (i + 1) % h;
                while cross(hull[i], hull[next], hull[(j + 1) % h]).abs()
                    > cross(hull[i], hull[next], hull[j]).abs()
                {
                    j = (j + 1) % h;
                }
                best = best
                    .max(distance(hull[i], hull[j]))
                    .max(distance(hull[next], hull[j]));
            }
            best
        }
    };
    Spread { rms, max }
}

/// Thresholds for convergence times, m.
pub const THRESHOLDS: [f64; 3] = [1e-2, 1e-3, 1e-4];

/// RMS and maximum of a set of norms at one instant (over agents, or over agent pairs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Spread {
    /// √(mean of squares).
    pub rms: f64,
    /// Largest.
    pub max: f64,
}

impl Spread {
    /// `K` spreads over one pass, one per column: their sums, each waiting on its last
    /// addition, go side by side instead of one after the other.
    fn all_of<const K: usize>(rows: impl Iterator<Item = [f64; K]>) -> SpreadsOf<K> {
        let (mut n, mut sq, mut max) = (0usize, [0.0; K], [0.0f64; K]);
        for v in rows {
            n += 1;
            for c in 0..K {
                sq[c] += v[c] * v[c];
                max[c] = max[c].max(v[c]);
            }
        }
        SpreadsOf(core::array::from_fn(|c| Self {
            rms: if n == 0 {
                0.0
            } else {
                (sq[c] / n as f64).sqrt()
            },
            max: max[c],
        }))
    }
}

/// The spreads of [`Spread::all_of`]'s columns.
struct SpreadsOf<const K: usize>([Spread; K]);

/// The errors of one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Errors {
    /// ‖Δx_i‖ = ‖x_i − x_d‖ over agents, m.
    pub tracking: Spread,
    /// ‖Δ̃x_i‖ = ‖x̂_i − x_i‖ over agents, m.
    pub observer: Spread,
    /// ‖x_i − x_j‖ over all pairs i < j, m.
    pub synchronization: Spread,
    /// ‖θ̂k_i − θk‖ over agents.
    pub theta_k: Spread,
    /// ‖θ̂d_i − θd‖ over agents.
    pub theta_d: Spread,
}

/// One agent's quantities at a tick, as the metrics and the recording need them.
#[derive(Clone, Copy, Debug)]
pub struct AgentTick<'a> {
    /// Measured x_i.
    pub x: [f64; 2],
    /// True task velocity ẋ_i (recorded, never measured by an agent).
    pub v: [f64; 2],
    /// Observer state x̂_i.
    pub xh: [f64; 2],
    /// θ̂k_i.
    pub theta_k: [f64; 2],
    /// θ̂d_i.
    pub theta_d: &'a [f64],
    /// τ_i.
    pub tau: [f64; 2],
}

impl AgentTick<'_> {
    /// The tracking error Δx_i = x_i − x_d (the CSV's `dx` columns).
    pub fn dx(&self, xd: [f64; 2]) -> [f64; 2] {
        [self.x[0] - xd[0], self.x[1] - xd[1]]
    }

    /// The observer error Δ̃x_i = x̂_i − x_i (the CSV's `obs` columns).
    pub fn obs(&self) -> [f64; 2] {
        [self.xh[0] - self.x[0], self.xh[1] - self.x[1]]
    }
}

/// Metrics at one checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Checkpoint {
    /// Time, s.
    pub t: f64,
    /// Errors at t.
    pub errors: Errors,
    /// Largest |τ| per joint over [0, t], N m.
    pub peak_tau: [f64; 2],
}

/// Time after which the maximum error stays below each threshold (`None`: not by the end).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Convergence {
    /// Threshold, m.
    pub threshold: f64,
    /// For the tracking error, s.
    pub tracking: Option<f64>,
    /// For the observer error, s.
    pub observer: Option<f64>,
    /// For the synchronization error, s.
    pub synchronization: Option<f64>,
}

/// One agent's part of a tick's metrics.
#[derive(Clone, Copy, Debug, Default)]
struct AgentRow {
    /// ‖Δx_i‖, ‖Δ̃x_i‖, ‖θ̃k_i‖, ‖θ̃d_i‖, |τ_i,1|, |τ_i,2|.
    columns: [f64; 6],
    /// |τ_i(k) − τ_i(k−1)|².
    tau_step: f64,
}

/// Accumulates metrics tick by tick.
#[derive(Clone, Debug)]
pub struct Metrics {
    period: f64,
    theta_k: [f64; 2],
    theta_d: Vec<f64>,
    checkpoint_ticks: Vec<u64>,
    /// Synchronization (O(N²) over pairs) is evaluated every this many ticks, at the
    /// checkpoints and at the last tick; other ticks keep the previous value.
    sync_every: u64,
    last_run_tick: u64,
    /// Largest |τ_i| per joint so far.
    peak_tau: [f64; 2],
    /// Per threshold, the last tick whose (tracking, observer, sync) max was at or above it.
    last_above: [[Option<u64>; 3]; 3],
    last_tick: Option<u64>,
    last_errors: Errors,
    non_finite: Option<u64>,
    pairs: PairScratch,
    /// Each agent's previous torque, and Σ |τ_i(k) − τ_i(k−1)|² over the second half of the run.
    prev_tau: Vec<[f64; 2]>,
    chatter: (f64, u64),
    /// Per agent, this tick's part (computed in shares on the worker team when `parallel`,
    /// [`Metrics::shared`], summed in agent order: the same bits either way).
    rows: Vec<AgentRow>,
    parallel: bool,
    /// Checkpoints reached so far.
    pub checkpoints: Vec<Checkpoint>,
}

impl Metrics {
    /// Metrics against the true parameters, with snapshots at `checkpoints` (s), for a run
    /// whose last tick is `last_tick`, evaluating synchronization every `sync_every` ticks.
    pub fn new(
        period: f64,
        theta_k: [f64; 2],
        theta_d: Vec<f64>,
        checkpoints: &[f64],
        sync_every: u64,
        last_tick: u64,
    ) -> Self {
        Self {
            sync_every: sync_every.max(1),
            last_run_tick: last_tick,
            period,
            theta_k,
            theta_d,
            checkpoint_ticks: checkpoints
                .iter()
                .map(|c| (c / period).round() as u64)
                .collect(),
            peak_tau: [0.0; 2],
            last_above: [[None; 3]; 3],
            last_tick: None,
            last_errors: Errors::default(),
            non_finite: None,
            pairs: PairScratch::default(),
            prev_tau: Vec::new(),
            chatter: (0.0, 0),
            rows: Vec::new(),
            parallel: false,
            checkpoints: Vec::new(),
        }
    }

    /// The same metrics with the per-agent norms computed in shares on the worker team when
    /// `shared` (as the run's bank shares its ticks, [`crate::ControllerBank::shares_ticks`]).
    pub fn shared(mut self, shared: bool) -> Self {
        self.parallel = shared;
        self
    }

    /// Adds tick `k` with desired position `xd`.
    pub fn tick(&mut self, k: u64, xd: [f64; 2], agents: &[AgentTick<'_>]) {
        let norm = distance;
        let dist = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let checkpoint = self.checkpoint_ticks.contains(&k);
        let sync_tick = k % self.sync_every == 0 || k == self.last_run_tick || checkpoint;
        let synchronization = if sync_tick {
            synchronization(agents.iter().map(|a| a.x), &mut self.pairs)
        } else {
            self.last_errors.synchronization
        };
        let n = agents.len();
        let chatter = 2 * k >= self.last_run_tick && self.prev_tau.len() == n;
        let (true_k, true_d) = (self.theta_k, &self.theta_d);
        let each = |r: std::ops::Range<usize>, rows: &mut [AgentRow], prev: &mut [[f64; 2]]| {
            for ((o, p), a) in rows.iter_mut().zip(prev).zip(&agents[r]) {
                let d = [a.tau[0] - p[0], a.tau[1] - p[1]];
                *o = AgentRow {
                    columns: [
                        norm(a.x, xd),
                        norm(a.xh, a.x),
                        dist(&a.theta_k, &true_k),
                        dist(a.theta_d, true_d),
                        a.tau[0].abs(),
                        a.tau[1].abs(),
                    ],
                    tau_step: d[0] * d[0] + d[1] * d[1],
                };
                *p = a.tau;
            }
        };
        self.rows.resize(n, AgentRow::default());
        self.prev_tau.resize(n, [0.0; 2]);
        crate::team::split2(self.parallel, &mut self.rows, &mut self.prev_tau, each);
        let SpreadsOf([tracking, observer, theta_k, theta_d, tau_1, tau_2]) =
            Spread::all_of(self.rows.iter().map(|r| r.columns));
        let e = Errors {
            tracking,
            observer,
            synchronization,
            theta_k,
            theta_d,
        };
        self.peak_tau = [
            self.peak_tau[0].max(tau_1.max),
            self.peak_tau[1].max(tau_2.max),
        ];
        if chatter {
            for r in &self.rows {
                self.chatter.0 += r.tau_step;
            }
            self.chatter.1 += n as u64;
        }
        let maxima = [e.tracking.max, e.observer.max, e.synchronization.max];
        if self.non_finite.is_none()
            && !maxima
                .iter()
                .chain(&[e.theta_k.max, e.theta_d.max])
                .all(|v| v.is_finite())
        {
            self.non_finite = Some(k);
        }
        for (row, thr) in self.last_above.iter_mut().zip(THRESHOLDS) {
            for (c, (slot, m)) in row.iter_mut().zip(maxima).enumerate() {
                // NaN counts as above: a diverged run never "converges".
                if (c < 2 || sync_tick) && (m >= thr || m.is_nan()) {
                    *slot = Some(k);
                }
            }
        }
        self.last_tick = Some(k);
        self.last_errors = e;
        if checkpoint {
            self.push_checkpoint(k);
        }
    }

    fn push_checkpoint(&mut self, k: u64) {
        let t = shared::tick_time(k as i64, self.period);
        if self.checkpoints.last().is_some_and(|c| c.t >= t) {
            return;
        }
        self.checkpoints.push(Checkpoint {
            t,
            errors: self.last_errors,
            peak_tau: self.peak_tau,
        });
    }

    /// Adds the final state as a checkpoint (if it is not one already).
    pub fn finish(&mut self) {
        if let Some(k) = self.last_tick {
            self.push_checkpoint(k);
        }
    }

    /// The errors of the latest tick.
    pub fn latest(&self) -> Errors {
        self.last_errors
    }

    /// Torque chatter: the RMS over agents and ticks of the second half of the run of the change
    /// of an agent's torque from one tick to the next, ‖τ_i(k) − τ_i(k−1)‖, N m.
    pub fn torque_chatter(&self) -> f64 {
        let (sum, n) = self.chatter;
        if n == 0 {
            0.0
        } else {
            (sum / n as f64).sqrt()
        }
    }

    /// The first tick at which any error was NaN or infinite.
    pub fn first_non_finite(&self) -> Option<u64> {
        self.non_finite
    }

    /// Convergence times per threshold.
    pub fn convergence(&self) -> Vec<Convergence> {
        let last = self.last_tick.unwrap_or(0);
        let time = |above: Option<u64>| match above {
            None => Some(0.0),
            Some(k) if k >= last => None,
            Some(k) => Some((k + 1) as f64 * self.period),
        };
        THRESHOLDS
            .iter()
            .zip(&self.last_above)
            .map(|(&threshold, row)| Convergence {
                threshold,
                tracking: time(row[0]),
                observer: time(row[1]),
                synchronization: time(row[2]),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64) -> AgentTick<'static> {
        AgentTick {
            x: [x, 0.0],
            v: [0.0; 2],
            xh: [x, 0.0],
            theta_k: [1.0, 1.1],
            theta_d: &[0.5, 0.5],
            tau: [x, -2.0 * x],
        }
    }

    #[test]
    fn convergence_time_is_the_first_tick_after_the_last_excursion() {
        let mut m = Metrics::new(0.1, [1.0, 1.1], vec![0.5, 0.5], &[0.2], 1, 5);
        for (k, e) in [0.5, 0.05, 0.02, 0.005, 0.0005, 0.0004]
            .into_iter()
            .enumerate()
        {
            m.tick(k as u64, [0.0, 0.0], &[at(e)]);
        }
        m.finish();
        let c = m.convergence();
        assert!((c[0].tracking.unwrap() - 0.3).abs() < 1e-12, "{c:?}");
        assert!((c[1].tracking.unwrap() - 0.4).abs() < 1e-12);
        assert_eq!(c[2].tracking, None, "still above 1e-4 at the end");
        assert_eq!(m.checkpoints.len(), 2);
        assert_eq!(m.checkpoints[0].errors.tracking.max, 0.02);
        assert_eq!(m.checkpoints[1].peak_tau, [0.5, 1.0]);
    }

    /// Every pair, as the definition says: what the O(N log N) evaluation must equal.
    fn brute_force(xs: &[[f64; 2]]) -> Spread {
        let d: Vec<f64> = (0..xs.len())
            .flat_map(|i| (i + 1..xs.len()).map(move |j| (i, j)))
            .map(|(i, j)| distance(xs[i], xs[j]))
            .collect();
        Spread::all_of(d.into_iter().map(|v| [v])).0[0]
    }

    #[test]
    fn the_fast_synchronization_equals_the_pairwise_definition() {
        let mut scratch = PairScratch::default();
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut unit = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut sets: Vec<Vec<[f64; 2]>> = vec![
            vec![],
            vec![[1.0, 2.0]],
            vec![[1.0, 2.0], [1.0, 2.0]],
            vec![[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]],
            vec![[0.5, 0.5]; 7],
            // Ties in every direction and collinear points on the hull's edges.
            (0..100)
                .map(|i| [f64::from(i % 10), f64::from(i / 10)])
                .collect(),
            (0..40)
                .map(|i| {
                    let (side, t) = (i / 10, 0.1 * f64::from(i % 10));
                    [[t, 0.0], [1.0, t], [1.0 - t, 1.0], [0.0, 1.0 - t]][side as usize]
                })
                .collect(),
        ];
        for n in [2, 3, 5, 6, 17, 100, 1000] {
            // A cluster near the circle (as agents are), a wide spread, points on a circle.
            sets.push(
                (0..n)
                    .map(|_| [0.5 + 0.01 * unit(), 0.5 + 0.01 * unit()])
                    .collect(),
            );
            sets.push(
                (0..n)
                    .map(|_| [4.0 * unit() - 2.0, 4.0 * unit() - 2.0])
                    .collect(),
            );
            sets.push(
                (0..n)
                    .map(|i| {
                        let a = std::f64::consts::TAU * i as f64 / n as f64;
                        [0.5 + 0.1 * a.cos(), 0.5 + 0.1 * a.sin()]
                    })
                    .collect(),
            );
        }
        for xs in &sets {
            let fast = synchronization(xs.iter().copied(), &mut scratch);
            let slow = brute_force(xs);
            assert_eq!(fast.max, slow.max, "max over {} points", xs.len());
            let tol = 1e-12 * slow.rms.max(1e-300);
            assert!(
                (fast.rms - slow.rms).abs() <= tol,
                "rms over {}: {} vs {}",
                xs.len(),
                fast.rms,
                slow.rms
            );
        }
        let nan = synchronization([[0.0, 0.0], [f64::NAN, 1.0]].into_iter(), &mut scratch);
        assert!(nan.rms.is_nan() && nan.max.is_nan());
    }

    #[test]
    fn synchronization_spans_all_pairs() {
        let mut m = Metrics::new(0.1, [1.0, 1.1], vec![0.5, 0.5], &[], 1, 0);
        m.tick(0, [0.0, 0.0], &[at(0.0), at(1.0), at(3.0)]);
        let s = m.latest().synchronization;
        assert_eq!(s.max, 3.0);
        assert!((s.rms - ((1.0 + 9.0 + 4.0) / 3.0f64).sqrt()).abs() < 1e-12);
    }
}
