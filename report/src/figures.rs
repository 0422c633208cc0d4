//! The run's figures (PNG, drawn with plotters and an embedded DejaVu Sans, so no system font
//! library is needed): the paper's Figs. 2–6 and torques, dynamic estimates, error norms.

use plotters::coord::Shift;
use plotters::prelude::*;
use shared::AgentId;
use sim::metrics::{distance, synchronization};
use sim::record::Series;
use std::path::{Path, PathBuf};
use std::sync::Once;

const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
/// Per-agent figures show at most this many agents.
pub const MAX_AGENTS_SHOWN: usize = 8;

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type DrawResult<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

/// A figure that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot draw", file.display())]
pub struct FigureError {
    /// The figure's file (or the folder, when it could not be created).
    pub file: PathBuf,
    /// What plotters or the file system said.
    #[source]
    pub cause: Box<dyn std::error::Error + Send + Sync>,
}

/// How a panel's y axis is scaled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scale {
    Linear,
    Log,
}

/// One panel of a figure.
struct Panel {
    title: String,
    y_label: &'static str,
    lines: Vec<Line>,
    scale: Scale,
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in; it cannot fail to parse unless the asset is corrupt.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One line of a panel.
struct Line {
    label: String,
    ys: Vec<f64>,
    color: RGBColor,
    dashed: bool,
}

fn bounds(lines: &[Line], scale: Scale) -> (f64, f64) {
    let log = scale == Scale::Log;
    let vals = lines
        .iter()
        .flat_map(|l| l.ys.iter().copied())
        .filter(|v| v.is_finite() && (!log || *v > 0.0));
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !lo.is_finite() {
        return if log { (1e-6, 1.0) } else { (-1.0, 1.0) };
    }
    if log {
        (lo.max(1e-12) / 2.0, hi * 2.0)
    } else {
        let pad = ((hi - lo) * 0.05).max(1e-9);
        (lo - pad, hi + pad)
    }
}

fn panel(area: &Area<'_>, t: &[f64], p: &Panel) -> DrawResult<()> {
    let (title, y_desc, lines) = (p.title.as_str(), p.y_label, &p.lines);
    let log = p.scale == Scale::Log;
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-9);
    let (lo, hi) = bounds(lines, p.scale);
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(70);
    let legend = |c: RGBColor| {
        move |(x, y): (i32, i32)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
    };
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .y_desc(y_desc)
                .label_style(("sans-serif", 13))
                .draw()?;
            for l in lines {
                let pts = t
                    .iter()
                    .copied()
                    .zip(l.ys.iter().copied())
                    .filter(|(_, y)| y.is_finite() && (!log || *y > 0.0));
                let style = l.color.stroke_width(if l.dashed { 1 } else { 2 });
                let series = if l.dashed {
                    chart.draw_series(DashedLineSeries::new(pts, 6, 4, style))?
                } else {
                    chart.draw_series(LineSeries::new(pts, style))?
                };
                // An unlabelled line (a band's quartiles) stays out of the legend.
                if !l.label.is_empty() {
                    series.label(l.label.clone()).legend(legend(l.color));
                }
            }
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 12))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()?;
        }};
    }
    if log {
        draw!(builder.build_cartesian_2d(0f64..t_end, (lo..hi).log_scale())?);
    } else {
        draw!(builder.build_cartesian_2d(0f64..t_end, lo..hi)?);
    }
    Ok(())
}

fn agent_lines(s: &Series, f: impl Fn(usize, usize) -> f64, shown: usize) -> Vec<Line> {
    (0..shown)
        .map(|i| Line {
            label: format!("agent {}", AgentId::from_index(i)),
            ys: (0..s.t.len()).map(|r| f(i, r)).collect(),
            color: COLORS[i % COLORS.len()],
            dashed: false,
        })
        .collect()
}

fn reference(label: &str, ys: Vec<f64>) -> Line {
    Line {
        label: label.into(),
        ys,
        color: BLACK,
        dashed: true,
    }
}

/// Draws a figure of `panels` in a grid of `cols` columns.
fn figure(path: &Path, t: &[f64], cols: usize, panels: &[Panel]) -> DrawResult<()> {
    let rows = panels.len().div_ceil(cols);
    let root = BitMapBackend::new(path, (640 * cols as u32, 380 * rows as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((rows, cols));
    for (area, p) in areas.iter().zip(panels) {
        panel(area, t, p)?;
    }
    root.present()?;
    Ok(())
}

/// The figures of a run: what each file shows.
struct Figures<'a> {
    s: &'a Series,
    shown: usize,
    /// " (agents 1-8 of 20)" when not every agent is drawn.
    of: String,
}

const AXES: [&str; 2] = ["X", "Y"];

impl Figures<'_> {
    /// One panel per task axis of a per-agent quantity, plus `extra(axis)` lines.
    fn per_axis(
        &self,
        title: &str,
        y_label: &'static str,
        get: impl Fn(usize, usize, usize) -> f64,
        extra: impl Fn(usize) -> Option<Line>,
    ) -> Vec<Panel> {
        (0..2)
            .map(|d| {
                let mut lines = agent_lines(self.s, |i, r| get(i, r, d), self.shown);
                lines.extend(extra(d));
                Panel {
                    title: format!("{title} on {}-axis{}", AXES[d], self.of),
                    y_label,
                    lines,
                    scale: Scale::Linear,
                }
            })
            .collect()
    }

    /// One panel per estimated parameter, with its true value dashed.
    fn estimates(
        &self,
        title: &str,
        truth: &[f64],
        get: impl Fn(usize, usize, usize) -> f64,
    ) -> Vec<Panel> {
        let rows = self.s.t.len();
        truth
            .iter()
            .enumerate()
            .map(|(p, &v)| {
                let mut lines = agent_lines(self.s, |i, r| get(i, r, p), self.shown);
                lines.push(reference("true", vec![v; rows]));
                Panel {
                    title: format!("{title},{}{}", p + 1, self.of),
                    y_label: "",
                    lines,
                    scale: Scale::Linear,
                }
            })
            .collect()
    }

    /// Fig. 5: X-axis synchronization errors between consecutive agents (1,2), (2,3), ..., (N,1).
    fn sync_pairs(&self) -> Vec<Panel> {
        let (a, n) = (&self.s.agents, self.s.agents.len());
        (0..n.min(6))
            .map(|i| (i, (i + 1) % n))
            .filter(|(i, j)| i != j)
            .map(|(i, j)| Panel {
                title: format!(
                    "Synchronization error, agents {} and {} (X)",
                    AgentId::from_index(i),
                    AgentId::from_index(j)
                ),
                y_label: "[m]",
                lines: vec![Line {
                    label: format!("x{} - x{}", AgentId::from_index(i), AgentId::from_index(j)),
                    ys: (0..self.s.t.len())
                        .map(|r| a[i].x[r][0] - a[j].x[r][0])
                        .collect(),
                    color: COLORS[i % COLORS.len()],
                    dashed: false,
                }],
                scale: Scale::Linear,
            })
            .collect()
    }

    /// The largest error norms over agents (and pairs), log scale.
    fn norms(&self) -> Vec<Panel> {
        let s = self.s;
        let a = &s.agents;
        let norm = |v: [f64; 2]| distance(v, [0.0; 2]);
        let max_over = |f: &dyn Fn(usize, usize) -> f64| {
            (0..s.t.len())
                .map(|r| (0..a.len()).map(|i| f(i, r)).fold(0.0, f64::max))
                .collect::<Vec<_>>()
        };
        let line = |label: &str, ys: Vec<f64>, c: usize| Line {
            label: label.into(),
            ys,
            color: COLORS[c],
            dashed: false,
        };
        let mut scratch = sim::metrics::PairScratch::default();
        let sync = (0..s.t.len())
            .map(|r| synchronization(a.iter().map(|ag| ag.x[r]), &mut scratch).max)
            .collect();
        vec![Panel {
            title: "Error norms (log scale)".into(),
            y_label: "",
            lines: vec![
                line("max_i |x_i - x_d|", max_over(&|i, r| norm(a[i].dx[r])), 0),
                line("max_i |x^_i - x_i|", max_over(&|i, r| norm(a[i].obs[r])), 1),
                line("max_ij |x_i - x_j|", sync, 2),
                line(
                    "max_i |dx_i/dt - dx_d/dt|",
                    max_over(&|i, r| norm(a[i].dv[r])),
                    3,
                ),
            ],
            scale: Scale::Log,
        }]
    }
}

/// Draws every figure into `dir`; returns the files written.
pub fn draw_all(
    dir: &Path,
    s: &Series,
    true_theta_k: [f64; 2],
    true_theta_d: &[f64],
) -> Result<Vec<PathBuf>, FigureError> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|e| FigureError {
        file: dir.to_path_buf(),
        cause: e.into(),
    })?;
    let n = s.agents.len();
    let shown = n.min(MAX_AGENTS_SHOWN);
    let f = Figures {
        s,
        shown,
        of: if shown < n {
            format!(" (agents 1-{shown} of {n})")
        } else {
            String::new()
        },
    };
    let a = &s.agents;
    let none = |_| None;
    let xd = |d: usize| Some(reference("x_d", s.xd.iter().map(|x| x[d]).collect()));
    let plan: Vec<(&str, usize, Vec<Panel>)> = vec![
        (
            "fig2_position_errors.png",
            2,
            f.per_axis(
                "Position error x - x_d",
                "[m]",
                |i, r, d| a[i].dx[r][d],
                none,
            ),
        ),
        (
            "fig3_velocity_errors.png",
            2,
            f.per_axis(
                "Velocity error dx/dt - dx_d/dt",
                "[m/s]",
                |i, r, d| a[i].dv[r][d],
                none,
            ),
        ),
        (
            "fig4_positions.png",
            2,
            f.per_axis("Position x", "[m]", |i, r, d| a[i].x[r][d], xd),
        ),
        ("fig5_sync_errors.png", 2, f.sync_pairs()),
        (
            "fig6_kinematic_estimates.png",
            2,
            f.estimates("Kinematic estimate theta_k", &true_theta_k, |i, r, p| {
                a[i].theta_k[r][p]
            }),
        ),
        (
            "torques.png",
            2,
            f.per_axis("Joint torque tau", "[N m]", |i, r, d| a[i].tau[r][d], none),
        ),
        (
            "dynamic_estimates.png",
            2,
            f.estimates("Dynamic estimate theta_d", true_theta_d, |i, r, p| {
                a[i].theta_d[r][p]
            }),
        ),
        ("error_norms_log.png", 1, f.norms()),
    ];
    let mut written = Vec::new();
    for (name, cols, panels) in plan.into_iter().filter(|(_, _, p)| !p.is_empty()) {
        let file = dir.join(name);
        figure(&file, &s.t, cols, &panels).map_err(|cause| FigureError {
            file: file.clone(),
            cause,
        })?;
        written.push(file);
    }
    Ok(written)
}

/// A set of values drawn as one box (sweeps: one per group).
pub struct BoxGroup {
    /// Its label on the x axis.
    pub label: String,
    /// The values (non-finite ones are left out).
    pub values: Vec<f64>,
}

/// Box plots of `groups` (box: quartiles, bar: median, whiskers: smallest and largest), a log y
/// axis when `log`; written to `path`.
pub fn boxes(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[BoxGroup],
    log: bool,
) -> Result<(), FigureError> {
    register_font();
    let fail = |cause| FigureError {
        file: path.to_path_buf(),
        cause,
    };
    draw_boxes(path, title, y_label, groups, log).map_err(fail)
}

fn draw_boxes(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[BoxGroup],
    log: bool,
) -> DrawResult<()> {
    let stats: Vec<Option<[f64; 5]>> = groups
        .iter()
        .map(|g| {
            let mut v: Vec<f64> = g
                .values
                .iter()
                .copied()
                .filter(|x| x.is_finite() && (!log || *x > 0.0))
                .collect();
            v.sort_by(f64::total_cmp);
            let q = |q: f64| {
                let pos = q * (v.len() - 1) as f64;
                let i = pos.floor() as usize;
                v[i] + (pos - i as f64) * (v[(i + 1).min(v.len() - 1)] - v[i])
            };
            (!v.is_empty()).then(|| [v[0], q(0.25), q(0.5), q(0.75), v[v.len() - 1]])
        })
        .collect();
    let line = Line {
        label: String::new(),
        ys: stats.iter().flatten().flat_map(|s| [s[0], s[4]]).collect(),
        color: BLACK,
        dashed: false,
    };
    let (lo, hi) = bounds(&[line], if log { Scale::Log } else { Scale::Linear });
    let width = (160 * groups.len() as u32).clamp(640, 1920);
    let root = BitMapBackend::new(path, (width, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let n = groups.len().max(1);
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(60)
        .y_label_area_size(80);
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_labels(n)
                .x_label_formatter(&|x: &f64| {
                    let i = x.round();
                    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < groups.len() {
                        groups[i as usize].label.clone()
                    } else {
                        String::new()
                    }
                })
                .y_desc(y_label)
                .label_style(("sans-serif", 12))
                .draw()?;
            for (i, s) in stats.iter().enumerate() {
                let Some([min, q1, med, q3, max]) = *s else {
                    continue;
                };
                let (x, c) = (i as f64, COLORS[i % COLORS.len()]);
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.3, q1), (x + 0.3, q3)],
                    c.mix(0.3).filled(),
                )))?;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.3, q1), (x + 0.3, q3)],
                    c.stroke_width(2),
                )))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(x - 0.3, med), (x + 0.3, med)],
                    BLACK.stroke_width(3),
                )))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(x, min), (x, q1)],
                    c.stroke_width(1),
                )))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(x, q3), (x, max)],
                    c.stroke_width(1),
                )))?;
                for y in [min, max] {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(x - 0.12, y), (x + 0.12, y)],
                        c.stroke_width(1),
                    )))?;
                }
            }
        }};
    }
    let xs = -0.6f64..(n as f64 - 0.4);
    if log {
        draw!(builder.build_cartesian_2d(xs, (lo..hi).log_scale())?);
    } else {
        draw!(builder.build_cartesian_2d(xs, lo..hi)?);
    }
    root.present()?;
    Ok(())
}

/// A band over time drawn for one group: its median (solid) and quartiles (dashed).
pub struct Band {
    /// The group.
    pub label: String,
    /// Lower quartile at each time.
    pub q1: Vec<f64>,
    /// Median at each time.
    pub median: Vec<f64>,
    /// Upper quartile at each time.
    pub q3: Vec<f64>,
}

/// Error envelopes over time `t`, one band per group (median solid, quartiles dashed), log
/// scale; written to `path`.
pub fn bands(path: &Path, title: &str, t: &[f64], groups: &[Band]) -> Result<(), FigureError> {
    register_font();
    let mut lines = Vec::new();
    for (i, g) in groups.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        lines.push(Line {
            label: g.label.clone(),
            ys: g.median.clone(),
            color,
            dashed: false,
        });
        for ys in [&g.q1, &g.q3] {
            lines.push(Line {
                label: String::new(),
                ys: ys.clone(),
                color,
                dashed: true,
            });
        }
    }
    let p = Panel {
        title: title.into(),
        y_label: "[m]",
        lines,
        scale: Scale::Log,
    };
    figure(path, t, 1, &[p]).map_err(|cause| FigureError {
        file: path.to_path_buf(),
        cause,
    })
}

/// Histograms of `groups`' values over `bins` equal bins spanning them all, one outline per
/// group (counts on the y axis); written to `path`.
pub fn histograms(
    path: &Path,
    title: &str,
    x_label: &str,
    groups: &[BoxGroup],
    bins: usize,
) -> Result<(), FigureError> {
    register_font();
    draw_histograms(path, title, x_label, groups, bins.max(1)).map_err(|cause| FigureError {
        file: path.to_path_buf(),
        cause,
    })
}

fn draw_histograms(
    path: &Path,
    title: &str,
    x_label: &str,
    groups: &[BoxGroup],
    bins: usize,
) -> DrawResult<()> {
    let all = groups
        .iter()
        .flat_map(|g| g.values.iter().copied())
        .filter(|v| v.is_finite());
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if lo.is_finite() {
        (lo, hi.max(lo + 1e-9))
    } else {
        (0.0, 1.0)
    };
    let width = (hi - lo) / bins as f64;
    let counts: Vec<Vec<u32>> = groups
        .iter()
        .map(|g| {
            let mut c = vec![0u32; bins];
            for v in g.values.iter().filter(|v| v.is_finite()) {
                c[(((v - lo) / width) as usize).min(bins - 1)] += 1;
            }
            c
        })
        .collect();
    let top = counts.iter().flatten().copied().max().unwrap_or(1).max(1);
    let root = BitMapBackend::new(path, (800, 440)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(lo..hi, 0u32..top + 1)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("runs")
        .label_style(("sans-serif", 12))
        .draw()?;
    for (i, (g, c)) in groups.iter().zip(&counts).enumerate() {
        let color = COLORS[i % COLORS.len()];
        // A step outline per group, so that overlapping groups stay readable.
        let mut pts = vec![(lo, 0u32)];
        for (b, &n) in c.iter().enumerate() {
            let x0 = lo + b as f64 * width;
            pts.push((x0, n));
            pts.push((x0 + width, n));
        }
        pts.push((hi, 0));
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
            .label(g.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 12))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    root.present()?;
    Ok(())
}
