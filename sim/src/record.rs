//! Recording: `timeseries.csv` in the layout of docs/SPEC.md §9, and the in-memory series the figures
//! are drawn from (one point per CSV row).

use crate::metrics::AgentTick;
use shared::{AgentId, MAX_DYN_PARAMS};
use std::fmt::Write as _;
use std::io::{BufWriter, Write};

/// The docs/SPEC.md §9 header for `n` agents with `p` dynamic parameters, followed by one
/// `fault{i}` column per agent (the tick's [`shared::Faults`] as a number, 0 when healthy).
pub fn header(n: usize, p: usize) -> String {
    let mut h = String::from("t,xd1,xd2");
    for i in AgentId::all(n) {
        for name in ["x", "dx", "obs", "thk"] {
            let _ = write!(h, ",{name}{i}_1,{name}{i}_2");
        }
        for k in 1..=p {
            let _ = write!(h, ",thd{i}_{k}");
        }
        let _ = write!(h, ",tau{i}_1,tau{i}_2");
    }
    for i in AgentId::all(n) {
        let _ = write!(h, ",fault{i}");
    }
    h
}

/// One agent's recorded series.
#[derive(Clone, Debug, Default)]
pub struct AgentSeries {
    /// x_i.
    pub x: Vec<[f64; 2]>,
    /// Δx_i = x_i − x_d.
    pub dx: Vec<[f64; 2]>,
    /// Δẋ_i = ẋ_i − ẋ_d (true velocities).
    pub dv: Vec<[f64; 2]>,
    /// Δ̃x_i = x̂_i − x_i.
    pub obs: Vec<[f64; 2]>,
    /// θ̂k_i.
    pub theta_k: Vec<[f64; 2]>,
    /// θ̂d_i (p entries per row, kept inline: a row costs no allocation).
    pub theta_d: Vec<heapless::Vec<f64, MAX_DYN_PARAMS>>,
    /// τ_i.
    pub tau: Vec<[f64; 2]>,
}

/// Most rows [`Series`] keeps, whatever the duration: past it, every other row goes and only every
/// second one is kept from then on (the CSV keeps every row). The last row is always kept.
pub const MAX_SERIES_ROWS: usize = 20_000;
/// Most agent-rows [`Series`] keeps over all agents: a large graph keeps fewer rows (never fewer
/// than [`MIN_SERIES_ROWS`]), so its memory is bounded by the agent count, not the duration.
pub const MAX_SERIES_AGENT_ROWS: usize = 240_000;
/// Fewest rows [`Series`] keeps before it halves them.
pub const MIN_SERIES_ROWS: usize = 256;

/// The rows [`Series`] keeps for `agents` agents.
pub fn series_rows(agents: usize) -> usize {
    (MAX_SERIES_AGENT_ROWS / agents.max(1)).clamp(MIN_SERIES_ROWS, MAX_SERIES_ROWS)
}

impl AgentSeries {
    /// Prefetches where each series' next row goes.
    fn prefetch_ends(&self) {
        fn end<T>(v: &[T]) {
            crate::prefetch(v.as_ptr().wrapping_add(v.len()));
        }
        end(&self.x);
        end(&self.dx);
        end(&self.dv);
        end(&self.obs);
        end(&self.theta_k);
        end(&self.theta_d);
        end(&self.tau);
    }

    fn keep(&mut self, f: impl Fn(usize) -> bool) {
        fn retain<T>(v: &mut Vec<T>, f: &impl Fn(usize) -> bool) {
            let mut i = 0;
            v.retain(|_| {
                i += 1;
                f(i - 1)
            });
        }
        retain(&mut self.x, &f);
        retain(&mut self.dx, &f);
        retain(&mut self.dv, &f);
        retain(&mut self.obs, &f);
        retain(&mut self.theta_k, &f);
        retain(&mut self.theta_d, &f);
        retain(&mut self.tau, &f);
    }
}

/// Everything recorded, row by row (at most [`series_rows`] rows, evenly spaced, and the last
/// one).
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Row times, s.
    pub t: Vec<f64>,
    /// x_d.
    pub xd: Vec<[f64; 2]>,
    /// Per agent.
    pub agents: Vec<AgentSeries>,
    /// Every this many CSV rows one is kept.
    stride: u64,
    /// CSV rows seen.
    rows: u64,
    /// Whether the last kept row is only there as the latest (not on the stride).
    tail: bool,
}

impl Series {
    /// Keeps the rows at indices for which `f` holds.
    fn keep(&mut self, f: impl Fn(usize) -> bool) {
        let mut i = 0;
        self.t.retain(|_| {
            i += 1;
            f(i - 1)
        });
        let mut i = 0;
        self.xd.retain(|_| {
            i += 1;
            f(i - 1)
        });
        for a in &mut self.agents {
            a.keep(&f);
        }
    }

    /// Before a new row: drops a tail row that is not on the stride, halves the rows when full.
    fn make_room(&mut self) {
        let n = self.t.len();
        if self.tail {
            self.keep(|i| i + 1 < n);
            self.tail = false;
        }
        if self.t.len() >= series_rows(self.agents.len()) {
            self.keep(|i| i % 2 == 0);
            self.stride *= 2;
        }
    }
}

/// Writes a CSV row every `every` ticks and keeps the same rows in [`Series`].
pub struct Recorder<W: Write> {
    csv: BufWriter<W>,
    every: u64,
    /// The row's start: `t` and x_d.
    line: String,
    /// Per agent, a part of the current row, formatted in shares (on the worker team when
    /// `parallel`, [`Recorder::shared`]): a share's cells all go into its first agent's part,
    /// the others stay empty, and the parts are written in agent order, so the bytes are the
    /// same whatever the split and a row is copied once, into the CSV.
    parts: Vec<RowPart>,
    parallel: bool,
    /// The rows so far.
    pub series: Series,
}

/// Some agents' columns of a row and their fault columns (which follow every agent's columns).
#[derive(Clone, Debug, Default)]
struct RowPart {
    cells: String,
    faults: String,
}

/// Appends `,v` for each of `values`, each the shortest decimal that reads back to the same f64
/// (`zmij`: ≥ 10 digits where needed, plain or exponent notation as docs/SPEC.md §9 allows; over
/// six times as fast as `{:?}`; the CSV's largest cost).
fn cells(c: &mut String, b: &mut zmij::Buffer, values: impl IntoIterator<Item = f64>) {
    for v in values {
        c.push(',');
        c.push_str(b.format(v));
    }
}

/// The items of `s` in `r`, as many as `s` has.
fn part<'a, T>(s: &'a [T], r: &std::ops::Range<usize>) -> &'a [T] {
    &s[r.start.min(s.len())..r.end.min(s.len())]
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

impl<W: Write> Recorder<W> {
    /// A recorder for `n` agents with `p` dynamic parameters; writes the header at once.
    pub fn new(out: W, every: u32, n: usize, p: usize) -> std::io::Result<Self> {
        let mut csv = BufWriter::with_capacity(1 << 16, out);
        writeln!(csv, "{}", header(n, p))?;
        Ok(Self {
            csv,
            every: u64::from(every),
            line: String::with_capacity(64),
            // A share's strings grow to its size in the first rows and keep it.
            parts: vec![RowPart::default(); n],
            parallel: false,
            series: Series {
                agents: vec![AgentSeries::default(); n],
                stride: 1,
                ..Series::default()
            },
        })
    }

    /// The same recorder formatting each row's cells in shares on the worker team when
    /// `shared` (as the run's bank shares its ticks, [`crate::ControllerBank::shares_ticks`]).
    pub fn shared(mut self, shared: bool) -> Self {
        self.parallel = shared;
        self
    }

    /// Whether tick `k` is a row of the CSV.
    pub fn is_row(&self, k: u64) -> bool {
        k % self.every == 0
    }

    /// Records tick `k` (time `t`) if it is a row tick. Values are the tick's, before its
    /// state update; `tau` is applied over the tick starting at `t`.
    pub fn tick(
        &mut self,
        k: u64,
        t: f64,
        xd: [f64; 2],
        xd_dot: [f64; 2],
        agents: &[AgentTick<'_>],
        faults: &[shared::Faults],
    ) -> std::io::Result<()> {
        if !self.is_row(k) {
            return Ok(());
        }
        let l = &mut self.line;
        l.clear();
        let mut b = zmij::Buffer::new();
        l.push_str(b.format(t));
        cells(l, &mut b, xd);
        let series = &mut self.series;
        series.make_room();
        series.tail = series.rows % series.stride.max(1) != 0;
        series.rows += 1;
        series.t.push(t);
        series.xd.push(xd);
        let each =
            |r: std::ops::Range<usize>, series: &mut [AgentSeries], parts: &mut [RowPart]| {
                // The split may differ from the last row's (a busy team leaves it to the caller).
                for p in &mut *parts {
                    p.cells.clear();
                    p.faults.clear();
                }
                let Some(RowPart {
                    cells: c,
                    faults: fc,
                }) = parts.first_mut()
                else {
                    return;
                };
                let mut b = zmij::Buffer::new();
                let mut d = itoa::Buffer::new();
                for f in part(faults, &r) {
                    fc.push(',');
                    fc.push_str(d.format(f.bits()));
                }
                // Each agent's series were last touched a row ago: ask for the lines the pushes
                // below write before formatting the cells.
                for s in &*series {
                    s.prefetch_ends();
                }
                let agents = part(agents, &r);
                for (a, s) in agents.iter().zip(series) {
                    let (dx, obs) = (a.dx(xd), a.obs());
                    for v in [a.x, dx, obs, a.theta_k] {
                        cells(c, &mut b, v);
                    }
                    cells(c, &mut b, a.theta_d.iter().copied());
                    cells(c, &mut b, a.tau);
                    s.x.push(a.x);
                    s.dx.push(dx);
                    s.dv.push(sub(a.v, xd_dot));
                    s.obs.push(obs);
                    s.theta_k.push(a.theta_k);
                    // At most MAX_DYN_PARAMS by construction (a slice of the telemetry's array).
                    s.theta_d
                        .push(a.theta_d.iter().copied().take(MAX_DYN_PARAMS).collect());
                    s.tau.push(a.tau);
                }
            };
        crate::team::split2(self.parallel, &mut series.agents, &mut self.parts, each);
        self.csv.write_all(l.as_bytes())?;
        for p in &self.parts {
            self.csv.write_all(p.cells.as_bytes())?;
        }
        for p in &self.parts {
            self.csv.write_all(p.faults.as_bytes())?;
        }
        self.csv.write_all(b"\n")
    }

    /// Flushes the CSV (every row recorded so far is complete on disk).
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.csv.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_follows_spec_9() {
        let h = header(2, 2);
        assert_eq!(
            h,
            "t,xd1,xd2,x1_1,x1_2,dx1_1,dx1_2,obs1_1,obs1_2,thk1_1,thk1_2,thd1_1,thd1_2,tau1_1,tau1_2,\
             x2_1,x2_2,dx2_1,dx2_2,obs2_1,obs2_2,thk2_1,thk2_2,thd2_1,thd2_2,tau2_1,tau2_2,fault1,fault2"
        );
    }

    #[test]
    fn rows_round_trip_every_value_exactly() {
        let mut buf = Vec::new();
        {
            let mut r = Recorder::new(&mut buf, 2, 1, 2).unwrap();
            let a = AgentTick {
                x: [0.1 + 0.2, 1.0 / 3.0],
                v: [0.0; 2],
                xh: [1e-300, -2.5e-7],
                theta_k: [std::f64::consts::PI, 1.1],
                theta_d: &[0.5, 0.75],
                tau: [-25.0, 1e20],
            };
            for k in 0..3 {
                r.tick(
                    k,
                    k as f64 * 1e-3,
                    [0.5, 0.6],
                    [0.0; 2],
                    &[a],
                    &[shared::Faults::empty()],
                )
                .unwrap();
            }
            r.flush().unwrap();
        }
        let text = String::from_utf8(buf).unwrap();
        let rows: Vec<&str> = text.lines().collect();
        assert_eq!(rows.len(), 3, "header and the rows of ticks 0 and 2");
        let v: Vec<f64> = rows[2].split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v[0], 2e-3);
        assert_eq!(v[3], 0.1 + 0.2);
        assert_eq!(v[4], 1.0 / 3.0);
        assert_eq!(v[7], 1e-300 - (0.1 + 0.2), "obs = x̂ − x");
        assert_eq!(v[9], std::f64::consts::PI);
        assert_eq!(v[14], 1e20);
    }

    /// The CSV's numbers, byte for byte (docs/ERRATA.md): a formatter's update that changed any
    /// of them would change every recorded file.
    #[test]
    fn numbers_print_as_the_errata_say() {
        let values = [
            (0.1 + 0.2, "0.30000000000000004"),
            (1e-5, "0.00001"),
            (9.9e-6, "9.9e-6"),
            (-2.5e-7, "-2.5e-7"),
            (123.0, "123.0"),
            (1e15, "1000000000000000.0"),
            (1e16, "1e+16"),
            (1e20, "1e+20"),
            (-0.0, "-0.0"),
            (5e-324, "5e-324"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
        ];
        let mut c = String::new();
        cells(&mut c, &mut zmij::Buffer::new(), values.map(|(v, _)| v));
        let expected: String = values.iter().map(|(_, s)| format!(",{s}")).collect();
        assert_eq!(c, expected);
    }

    /// A row's bytes do not depend on how it was split, nor on how the row before it was: a
    /// shared row leaves its cells in the parts of its shares' first agents, which a row done
    /// alone (the team busy) must not write again.
    #[test]
    fn rows_are_the_same_bytes_whatever_each_row_s_split() {
        let thd: Vec<[f64; 2]> = (0..5)
            .map(|i| [0.1 * i as f64, 1.0 / (i + 3) as f64])
            .collect();
        let agents: Vec<AgentTick<'_>> = (0..5)
            .map(|i| AgentTick {
                x: [i as f64 / 7.0, 0.3],
                v: [0.0; 2],
                xh: [1.0 / (i + 1) as f64, -0.2],
                theta_k: [1.5, i as f64],
                theta_d: &thd[i],
                tau: [2.0 * i as f64, -1.0],
            })
            .collect();
        let faults: Vec<shared::Faults> = (0..5).map(shared::Faults::from_bits_truncate).collect();
        let record = |split: &dyn Fn(u64) -> bool| {
            let (mut buf, mut shared_first_row) = (Vec::new(), false);
            let mut r = Recorder::new(&mut buf, 1, 5, 2).unwrap();
            for k in 0..4 {
                r.parallel = split(k);
                let before = crate::team::shared_jobs();
                let t = k as f64 * 1e-3;
                r.tick(k, t, [0.5, 0.6], [0.0; 2], &agents, &faults)
                    .unwrap();
                shared_first_row |= k == 0 && crate::team::shared_jobs() > before;
            }
            r.flush().unwrap();
            drop(r);
            (buf, shared_first_row)
        };
        let (alone, _) = record(&|_| false);
        // The team is process-wide: a test beside this one may hold it, so try until a shared
        // row was followed by one done alone (on one CPU no row is ever shared).
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let mut seen = cpus == 1;
        for _ in 0..100 {
            let (toggled, shared) = record(&|k| k % 2 == 0);
            assert_eq!(
                String::from_utf8(toggled).unwrap(),
                String::from_utf8(alone.clone()).unwrap()
            );
            seen |= shared;
            if seen {
                break;
            }
        }
        assert!(seen, "no row was ever shared");
    }

    #[test]
    fn a_large_graph_keeps_fewer_rows_and_the_paper_all_of_its_own() {
        assert_eq!(
            series_rows(6),
            MAX_SERIES_ROWS,
            "the paper's 20,000 rows are all kept"
        );
        for n in [13, 100, 1024, 60_000] {
            let rows = series_rows(n);
            assert!(
                (MIN_SERIES_ROWS..MAX_SERIES_ROWS).contains(&rows),
                "{n}: {rows}"
            );
            assert!(
                rows * n <= MAX_SERIES_AGENT_ROWS.max(MIN_SERIES_ROWS * n),
                "{n}"
            );
        }
    }

    #[test]
    fn the_series_stays_bounded_evenly_spaced_and_ends_at_the_last_row() {
        let mut r = Recorder::new(std::io::sink(), 1, 1, 2).unwrap();
        let a = AgentTick {
            x: [0.0; 2],
            v: [0.0; 2],
            xh: [0.0; 2],
            theta_k: [1.0, 1.0],
            theta_d: &[0.5, 0.5],
            tau: [0.0; 2],
        };
        let rows = 3 * MAX_SERIES_ROWS as u64 + 7;
        for k in 0..rows {
            r.tick(
                k,
                k as f64,
                [0.0; 2],
                [0.0; 2],
                &[a],
                &[shared::Faults::empty()],
            )
            .unwrap();
        }
        let t = &r.series.t;
        assert!(t.len() <= MAX_SERIES_ROWS + 1, "{} rows kept", t.len());
        assert!(t.len() > MAX_SERIES_ROWS / 2);
        assert_eq!(
            *t.last().unwrap(),
            (rows - 1) as f64,
            "the last row is kept"
        );
        let step = t[1] - t[0];
        assert!(
            t[..t.len() - 1].windows(2).all(|w| w[1] - w[0] == step),
            "evenly spaced"
        );
        assert_eq!(r.series.agents[0].theta_k.len(), t.len());
    }
}
