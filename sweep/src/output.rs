//! What a sweep writes: `sweep.csv` (one row per run), `summary.json` and `report.md`
//! (distributions per group, paired comparisons) and the figures.

use crate::outcome::{Metrics, Row, Status};
use crate::spec::Sweep;
use crate::stats::{paired, Distribution, Paired};
use report::figures::{Band, BoxGroup};
use serde::Serialize;
use sim::ControllerKind;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A cell of the CSV: quoted when it holds a comma, a quote or a line break.
fn cell(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

/// The controller's name as the command line spells it.
pub fn controller_name(c: ControllerKind) -> &'static str {
    match c {
        ControllerKind::Paper => "paper",
        ControllerKind::Baseline => "baseline",
    }
}

/// The metric columns of `sweep` (the same for every row).
fn metric_columns(checkpoints: &[f64]) -> Vec<String> {
    let mut c = Vec::new();
    for t in checkpoints {
        for e in ["tracking", "sync", "observer"] {
            c.push(format!("{e}_max_at_{t}"));
        }
    }
    c.extend(
        [
            "tracking_below_1e-2_from",
            "tracking_below_1e-3_from",
            "sync_below_1e-2_from",
            "sync_below_1e-3_from",
            "peak_tau1",
            "peak_tau2",
            "torque_chatter",
        ]
        .map(String::from),
    );
    c
}

/// The metric cells of `m` under the columns of `checkpoints`: a checkpoint the run did not
/// reach (it failed before) has empty cells, so every row lines up with the header.
fn metric_cells(m: &Metrics, checkpoints: &[f64]) -> Vec<String> {
    let mut c = Vec::new();
    for t in checkpoints {
        match m.checkpoints.iter().find(|p| p.t == *t) {
            Some(p) => c.extend([p.tracking, p.synchronization, p.observer].map(|x| x.to_string())),
            None => c.extend(std::iter::repeat_n(String::new(), 3)),
        }
    }
    c.extend(m.tracking_converged.map(opt));
    c.extend(m.sync_converged.map(opt));
    c.extend(m.peak_tau.map(|x| x.to_string()));
    c.push(m.torque_chatter.to_string());
    c
}

/// The checkpoint times of the sweep's runs: every time any run reached, in order (a run that
/// failed early reaches fewer; grid points of another period or duration have others).
fn checkpoint_times(rows: &[Row]) -> Vec<f64> {
    let mut times: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.metrics.as_ref())
        .flat_map(|m| m.checkpoints.iter().map(|c| c.t))
        .collect();
    times.sort_by(f64::total_cmp);
    times.dedup();
    times
}

/// The varied value columns: every concrete path any row drew, in first-seen order.
fn value_columns(rows: &[Row]) -> Vec<String> {
    let mut cols: Vec<String> = Vec::new();
    for r in rows {
        for (p, _) in &r.values {
            if !cols.contains(p) {
                cols.push(p.clone());
            }
        }
    }
    cols
}

/// `sweep.csv`: one row per run, in sample then controller order.
pub fn csv(sweep: &Sweep, rows: &[Row]) -> String {
    let checkpoints = checkpoint_times(rows);
    let values = value_columns(rows);
    let metrics = metric_columns(&checkpoints);
    let n_metrics = metrics.len();
    let mut out = String::new();
    let header: Vec<String> = ["sample", "point", "group", "controller", "seed", "status"]
        .map(String::from)
        .into_iter()
        .chain(values.iter().cloned())
        .chain(metrics.iter().cloned())
        .chain(["note".to_string()])
        .collect();
    let _ = writeln!(
        out,
        "{}",
        header.iter().map(|h| cell(h)).collect::<Vec<_>>().join(",")
    );
    for r in rows {
        out.push_str(&row_line(sweep, r, &values, &checkpoints, n_metrics));
        out.push('\n');
    }
    out
}

/// One line of `sweep.csv` (no line break) for row `r`, with the sweep's value columns `values`,
/// its checkpoint times and `n_metrics` metric columns.
fn row_line(
    sweep: &Sweep,
    r: &Row,
    values: &[String],
    checkpoints: &[f64],
    n_metrics: usize,
) -> String {
    let status = match r.status {
        Status::Ok => "ok",
        Status::Diverged => "diverged",
        Status::Invalid => "invalid",
        Status::Failed => "failed",
        Status::NotRun => "not-run",
    };
    let mut cells = vec![
        r.job.sample.to_string(),
        r.job.point.to_string(),
        sweep.point_label(r.job.point),
        controller_name(r.job.controller).into(),
        r.seed.to_string(),
        status.into(),
    ];
    for col in values {
        cells.push(r.values.iter().find(|(p, _)| p == col).map_or(
            String::new(),
            |(_, v)| match v {
                toml::Value::String(s) => s.clone(),
                v => v.to_string(),
            },
        ));
    }
    match &r.metrics {
        Some(m) => cells.extend(metric_cells(m, checkpoints)),
        None => cells.extend(std::iter::repeat_n(String::new(), n_metrics)),
    }
    cells.push(r.note.clone());
    cells.iter().map(|c| cell(c)).collect::<Vec<_>>().join(",")
}

/// The header and the one line of `sweep.csv` that row `r` alone gives (for `--from-sweep`).
pub fn single_row_csv(sweep: &Sweep, r: &Row) -> String {
    csv(sweep, std::slice::from_ref(r))
}

/// A group: one grid point with one controller.
#[derive(Clone, Debug, Serialize)]
pub struct Group {
    /// The grid point's label.
    pub point: String,
    /// The controller.
    pub controller: &'static str,
    /// Runs, and how they ended.
    pub runs: usize,
    /// Of them: ok, diverged, invalid, failed.
    pub ok: usize,
    /// Diverged.
    pub diverged: usize,
    /// Invalid scenarios.
    pub invalid: usize,
    /// Failed runs.
    pub failed: usize,
    /// Largest tracking error at the end, m.
    pub tracking_at_end: Distribution,
    /// Largest synchronization error at the end, m.
    pub sync_at_end: Distribution,
    /// Time after which the tracking error stays below 1e-2 m (never: not by the end).
    pub tracking_below_1e2_from: Distribution,
    /// Time after which the tracking error stays below 1e-3 m.
    pub tracking_below_1e3_from: Distribution,
    /// Time after which the synchronization error stays below 1e-3 m.
    pub sync_below_1e3_from: Distribution,
    /// Peak |τ1| over the run, N m.
    pub peak_tau1: Distribution,
    /// RMS tick-to-tick torque change over the second half of the run, N m.
    pub torque_chatter: Distribution,
}

/// A paired comparison at one grid point: the second controller against the first.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// The grid point.
    pub point: String,
    /// The reference controller (A).
    pub a: &'static str,
    /// The other (B).
    pub b: &'static str,
    /// B − A of the largest synchronization error at the end.
    pub sync_at_end: Paired,
    /// B − A of the largest tracking error at the end.
    pub tracking_at_end: Paired,
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// The sweep's name.
    pub name: String,
    /// Its base scenario.
    pub base: String,
    /// Draws per grid point, the seed, grid points, runs.
    pub samples: u64,
    /// The seed.
    pub seed: u64,
    /// Grid points.
    pub points: usize,
    /// Runs.
    pub runs: usize,
    /// Threads the runs used (merged shards: the sum of theirs).
    pub threads: usize,
    /// Wall time, s (merged shards: the sum of theirs).
    pub wall_s: f64,
    /// The shards the runs were made in (1: on one machine; `sweep --shard`, `sweep-merge`).
    pub shards: u64,
    /// Per grid point and controller.
    pub groups: Vec<Group>,
    /// Paired comparisons (two or more controllers).
    pub comparisons: Vec<Comparison>,
    /// Every run was made: `false` for an interrupted sweep (its rows `not-run` are counted in
    /// `not_run`, and in no group).
    pub complete: bool,
    /// Runs the sweep did not come to.
    pub not_run: usize,
}

fn end(r: &Row, f: fn(&crate::outcome::AtCheckpoint) -> f64) -> Option<f64> {
    r.metrics.as_ref().and_then(|m| m.checkpoints.last()).map(f)
}

/// The rows of grid point `point` with controller `c`.
fn of(rows: &[Row], point: usize, c: ControllerKind) -> impl Iterator<Item = &Row> + Clone {
    rows.iter()
        .filter(move |r| r.job.point == point && r.job.controller == c)
}

/// The summary of `rows`: one per job of `sweep`, in job order (as [`crate::run_all`] returns
/// them).
pub fn summary(sweep: &Sweep, rows: &[Row], threads: usize, wall_s: f64, shards: u64) -> Summary {
    assert_eq!(
        rows.len(),
        sweep.jobs().len(),
        "one row per job, in job order"
    );
    let not_run = rows.iter().filter(|r| r.status == Status::NotRun).count();
    let mut groups = Vec::new();
    let mut comparisons = Vec::new();
    for point in 0..sweep.points() {
        for &c in &sweep.controllers {
            let g = of(rows, point, c);
            let count = |s| g.clone().filter(|r| r.status == s).count();
            let bounded = g.clone().filter(|r| r.status == Status::Ok);
            // The distribution of one metric over the group's bounded runs.
            let metric = |f: fn(&Metrics) -> Option<f64>| {
                Distribution::of(bounded.clone().map(|r| r.metrics.as_ref().and_then(f)))
            };
            groups.push(Group {
                point: sweep.point_label(point),
                controller: controller_name(c),
                runs: g.clone().filter(|r| r.status != Status::NotRun).count(),
                ok: count(Status::Ok),
                diverged: count(Status::Diverged),
                invalid: count(Status::Invalid),
                failed: count(Status::Failed),
                tracking_at_end: Distribution::of(bounded.clone().map(|r| end(r, |c| c.tracking))),
                sync_at_end: Distribution::of(
                    bounded.clone().map(|r| end(r, |c| c.synchronization)),
                ),
                tracking_below_1e2_from: metric(|m| m.tracking_converged[0]),
                tracking_below_1e3_from: metric(|m| m.tracking_converged[1]),
                sync_below_1e3_from: metric(|m| m.sync_converged[1]),
                peak_tau1: metric(|m| Some(m.peak_tau[0])),
                torque_chatter: metric(|m| Some(m.torque_chatter)),
            });
        }
        let a = sweep.controllers[0];
        let nc = sweep.controllers.len();
        for (ci, &b) in sweep.controllers.iter().enumerate().skip(1) {
            // Rows are in job order: draw d of this point with controller c is at
            // (point × samples + d) × controllers + c.
            let at =
                |d: u64, c: usize| &rows[(point * sweep.samples as usize + d as usize) * nc + c];
            let pairs = |f: fn(&crate::outcome::AtCheckpoint) -> f64| -> Vec<(f64, f64)> {
                (0..sweep.samples)
                    .map(|d| (at(d, 0), at(d, ci)))
                    .filter(|(ra, rb)| ra.status == Status::Ok && rb.status == Status::Ok)
                    .filter_map(|(ra, rb)| Some((end(ra, f)?, end(rb, f)?)))
                    .collect()
            };
            comparisons.push(Comparison {
                point: sweep.point_label(point),
                a: controller_name(a),
                b: controller_name(b),
                sync_at_end: paired(&pairs(|c| c.synchronization)),
                tracking_at_end: paired(&pairs(|c| c.tracking)),
            });
        }
    }
    Summary {
        name: sweep.name.clone(),
        base: sweep.base_name.clone(),
        samples: sweep.samples,
        seed: sweep.seed,
        points: sweep.points(),
        runs: rows.len() - not_run,
        threads,
        wall_s,
        shards,
        groups,
        comparisons,
        complete: not_run == 0,
        not_run,
    }
}

fn e(v: Option<f64>) -> String {
    v.map_or("never".into(), |x| format!("{x:.3e}"))
}

fn s(v: Option<f64>) -> String {
    v.map_or("never".into(), |x| format!("{x:.2}"))
}

/// `report.md`.
pub fn markdown(sum: &Summary, figures: &[String]) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "# Sweep `{}`\n", sum.name);
    if !sum.complete {
        let _ = writeln!(
            m,
            "**PARTIAL**: interrupted; {} runs were not made (`not-run` in sweep.csv), and the figures below are of the {} that were.\n",
            sum.not_run, sum.runs
        );
    }
    let ran = if sum.shards > 1 {
        format!(
            "in {} shards, on {} threads and in {:.1} s summed over them",
            sum.shards, sum.threads, sum.wall_s
        )
    } else {
        format!("on {} threads in {:.1} s", sum.threads, sum.wall_s)
    };
    let _ = writeln!(
        m,
        "Base scenario `{}`; {} draws per grid point, seed {}; {} grid point(s); {} runs {ran}.\n",
        sum.base, sum.samples, sum.seed, sum.points, sum.runs
    );
    let _ = writeln!(m, "Errors at the end (m) over the runs that stayed bounded: median [q1, q3], worst. Convergence: the time after which the largest error stays below the threshold (never: not by the end). Torque chatter: the RMS change of an agent's torque from one tick to the next over the second half of the run.\n");
    let _ = writeln!(m, "| grid point | controller | runs | ok | diverged | invalid | failed | tracking at end | sync at end | tracking < 1e-2 m from (s) | tracking < 1e-3 m from (s) | sync < 1e-3 m from (s) | torque chatter (N m) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for g in &sum.groups {
        let d = |d: &Distribution, f: fn(Option<f64>) -> String| {
            if d.n == 0 {
                return "—".to_string();
            }
            format!("{} [{}, {}], {}", f(d.median), f(d.q1), f(d.q3), f(d.worst))
        };
        let _ = writeln!(
            m,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            g.point,
            g.controller,
            g.runs,
            g.ok,
            g.diverged,
            g.invalid,
            g.failed,
            d(&g.tracking_at_end, e),
            d(&g.sync_at_end, e),
            d(&g.tracking_below_1e2_from, s),
            d(&g.tracking_below_1e3_from, s),
            d(&g.sync_below_1e3_from, s),
            d(&g.torque_chatter, e)
        );
    }
    if !sum.comparisons.is_empty() {
        let _ = writeln!(m, "\n## Paired comparisons (same draws)\n\nB − A of the error at the end; Wilcoxon signed-rank, two-sided.\n\n| grid point | A | B | pairs | sync: median B − A | A smaller | p | tracking: median B − A | A smaller | p |\n|---|---|---|---|---|---|---|---|---|---|");
        for c in &sum.comparisons {
            let p = |p: &Paired| p.p_value.map_or("—".into(), |v| format!("{v:.2e}"));
            let _ = writeln!(
                m,
                "| {} | {} | {} | {} | {:.3e} | {:.0} % | {} | {:.3e} | {:.0} % | {} |",
                c.point,
                c.a,
                c.b,
                c.sync_at_end.pairs,
                c.sync_at_end.median_difference,
                100.0 * c.sync_at_end.a_smaller,
                p(&c.sync_at_end),
                c.tracking_at_end.median_difference,
                100.0 * c.tracking_at_end.a_smaller,
                p(&c.tracking_at_end)
            );
        }
    }
    if !figures.is_empty() {
        let _ = writeln!(m, "\n## Figures\n");
        for f in figures {
            let _ = writeln!(m, "![{f}](figures/{f})");
        }
    }
    m
}

/// Draws the sweep's figures into `dir`; the files written.
pub fn figures(
    sweep: &Sweep,
    rows: &[Row],
    dir: &Path,
) -> Result<Vec<PathBuf>, report::figures::FigureError> {
    let mut groups: Vec<(String, Vec<&Row>)> = Vec::new();
    for point in 0..sweep.points() {
        for &c in &sweep.controllers {
            let label = if sweep.grid.is_empty() {
                controller_name(c).to_string()
            } else if sweep.controllers.len() == 1 {
                sweep.point_label(point)
            } else {
                format!("{} {}", sweep.point_label(point), controller_name(c))
            };
            groups.push((
                label,
                of(rows, point, c)
                    .filter(|r| r.status == Status::Ok)
                    .collect(),
            ));
        }
    }
    let boxes = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<BoxGroup> {
        groups
            .iter()
            .map(|(label, rs)| BoxGroup {
                label: label.clone(),
                values: rs.iter().filter_map(|r| f(r)).collect(),
            })
            .collect()
    };
    let mut files = Vec::new();
    let mut draw_box =
        |name: &str, title: &str, y: &str, f: &dyn Fn(&Row) -> Option<f64>, log: bool| {
            let p = dir.join(name);
            report::figures::boxes(&p, title, y, &boxes(f), log).map(|()| files.push(p))
        };
    draw_box(
        "sync_at_end.png",
        "Largest synchronization error at the end",
        "[m]",
        &|r| end(r, |c| c.synchronization),
        true,
    )?;
    draw_box(
        "tracking_at_end.png",
        "Largest tracking error at the end",
        "[m]",
        &|r| end(r, |c| c.tracking),
        true,
    )?;
    let p = dir.join("tracking_convergence.png");
    report::figures::histograms(
        &p,
        "Time after which the largest tracking error stays below 1e-2 m (runs that got there)",
        "[s]",
        &boxes(&|r| r.metrics.as_ref().and_then(|m| m.tracking_converged[0])),
        20,
    )?;
    files.push(p);
    let duration = sweep.duration.unwrap_or_else(|| {
        sweep
            .base
            .get("duration")
            .and_then(crate::paths::number)
            .unwrap_or(1.0)
    });
    let n = crate::outcome::ENVELOPE_POINTS;
    let t: Vec<f64> = (0..n)
        .map(|i| duration * i as f64 / (n - 1) as f64)
        .collect();
    let bands: Vec<Band> = groups
        .iter()
        .filter(|(_, rs)| !rs.is_empty())
        .map(|(label, rs)| {
            let at = |i: usize, q: f64| {
                let mut v: Vec<f64> = rs
                    .iter()
                    .filter_map(|r| r.metrics.as_ref()?.envelope.get(i).copied())
                    .collect();
                v.sort_by(f64::total_cmp);
                if v.is_empty() {
                    f64::NAN
                } else {
                    crate::stats::quantile(&v, q)
                }
            };
            Band {
                label: label.clone(),
                q1: (0..n).map(|i| at(i, 0.25)).collect(),
                median: (0..n).map(|i| at(i, 0.5)).collect(),
                q3: (0..n).map(|i| at(i, 0.75)).collect(),
            }
        })
        .collect();
    let p = dir.join("tracking_envelope.png");
    report::figures::bands(
        &p,
        "Largest tracking error over time (median solid, quartiles dashed)",
        &t,
        &bands,
    )?;
    files.push(p);
    Ok(files)
}
