//! The run's figures (PNG, drawn with plotters and an embedded DejaVu Sans, so no system font
//! library is needed): the paper's Figs. 2–6 and torques, dynamic estimates, error norms.

use crate::record::Series;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];
/// Per-agent figures show at most this many agents.
pub const MAX_AGENTS_SHOWN: usize = 8;

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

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

fn bounds(lines: &[Line], log: bool) -> (f64, f64) {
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

fn panel(
    area: &Area<'_>,
    title: &str,
    y_desc: &str,
    t: &[f64],
    lines: &[Line],
    log: bool,
) -> DrawResult<()> {
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-9);
    let (lo, hi) = bounds(lines, log);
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
                if l.dashed {
                    chart.draw_series(DashedLineSeries::new(pts, 6, 4, style))?
                } else {
                    chart.draw_series(LineSeries::new(pts, style))?
                }
                .label(l.label.clone())
                .legend(legend(l.color));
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
            label: format!("agent {}", i + 1),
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

/// Draws a figure of `panels` (title, y label, lines, log) in a grid of `cols` columns.
fn figure(
    path: &Path,
    t: &[f64],
    cols: usize,
    panels: Vec<(String, &str, Vec<Line>, bool)>,
) -> DrawResult<()> {
    let rows = panels.len().div_ceil(cols);
    let root = BitMapBackend::new(path, (640 * cols as u32, 380 * rows as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((rows, cols));
    for (area, (title, y, lines, log)) in areas.iter().zip(&panels) {
        panel(area, title, y, t, lines, *log)?;
    }
    root.present()?;
    Ok(())
}

/// Draws every figure into `dir`; returns the files written.
pub fn draw_all(
    dir: &Path,
    s: &Series,
    true_theta_k: [f64; 2],
    true_theta_d: &[f64],
) -> DrawResult<Vec<PathBuf>> {
    register_font();
    std::fs::create_dir_all(dir)?;
    let n = s.agents.len();
    let shown = n.min(MAX_AGENTS_SHOWN);
    let of = if shown < n {
        format!(" (agents 1-{shown} of {n})")
    } else {
        String::new()
    };
    let a = &s.agents;
    let axis = ["X", "Y"];
    let mut written = Vec::new();
    let mut out =
        |name: &str, cols: usize, panels: Vec<(String, &str, Vec<Line>, bool)>| -> DrawResult<()> {
            let p = dir.join(name);
            figure(&p, &s.t, cols, panels)?;
            written.push(p);
            Ok(())
        };
    let per_axis = |title: &str,
                    y: &'static str,
                    get: &dyn Fn(usize, usize, usize) -> f64,
                    extra: &dyn Fn(usize) -> Option<Line>| {
        (0..2)
            .map(|d| {
                let mut lines = agent_lines(s, |i, r| get(i, r, d), shown);
                lines.extend(extra(d));
                (format!("{title} on {}-axis{of}", axis[d]), y, lines, false)
            })
            .collect::<Vec<_>>()
    };
    let none = |_| None;
    out(
        "fig2_position_errors.png",
        2,
        per_axis(
            "Position error x - x_d",
            "[m]",
            &|i, r, d| a[i].dx[r][d],
            &none,
        ),
    )?;
    out(
        "fig3_velocity_errors.png",
        2,
        per_axis(
            "Velocity error dx/dt - dx_d/dt",
            "[m/s]",
            &|i, r, d| a[i].dv[r][d],
            &none,
        ),
    )?;
    out(
        "fig4_positions.png",
        2,
        per_axis("Position x", "[m]", &|i, r, d| a[i].x[r][d], &|d| {
            Some(reference("x_d", s.xd.iter().map(|x| x[d]).collect()))
        }),
    )?;
    // Fig. 5: X-axis synchronization errors between consecutive agents (1,2), (2,3), ..., (N,1).
    let pairs: Vec<(usize, usize)> = (0..n.min(6))
        .map(|i| (i, (i + 1) % n))
        .filter(|(i, j)| i != j)
        .collect();
    let sync = pairs
        .iter()
        .map(|&(i, j)| {
            let ys = (0..s.t.len())
                .map(|r| a[i].x[r][0] - a[j].x[r][0])
                .collect();
            let line = Line {
                label: format!("x{} - x{}", i + 1, j + 1),
                ys,
                color: COLORS[i % COLORS.len()],
                dashed: false,
            };
            (
                format!("Synchronization error, agents {} and {} (X)", i + 1, j + 1),
                "[m]",
                vec![line],
                false,
            )
        })
        .collect::<Vec<_>>();
    if !sync.is_empty() {
        out("fig5_sync_errors.png", 2, sync)?;
    }
    let estimates = (0..2)
        .map(|d| {
            let mut lines = agent_lines(s, |i, r| a[i].theta_k[r][d], shown);
            lines.push(reference("true", vec![true_theta_k[d]; s.t.len()]));
            (
                format!("Kinematic estimate theta_k,{}{of}", d + 1),
                "",
                lines,
                false,
            )
        })
        .collect();
    out("fig6_kinematic_estimates.png", 2, estimates)?;
    out(
        "torques.png",
        2,
        per_axis(
            "Joint torque tau",
            "[N m]",
            &|i, r, d| a[i].tau[r][d],
            &none,
        ),
    )?;
    let dynamic = (0..true_theta_d.len())
        .map(|p| {
            let mut lines = agent_lines(s, |i, r| a[i].theta_d[r][p], shown);
            lines.push(reference("true", vec![true_theta_d[p]; s.t.len()]));
            (
                format!("Dynamic estimate theta_d,{}{of}", p + 1),
                "",
                lines,
                false,
            )
        })
        .collect();
    out("dynamic_estimates.png", 2, dynamic)?;
    let norm = |v: [f64; 2]| v[0].hypot(v[1]);
    let max_over = |f: &dyn Fn(usize, usize) -> f64| {
        (0..s.t.len())
            .map(|r| (0..n).map(|i| f(i, r)).fold(0.0, f64::max))
            .collect::<Vec<_>>()
    };
    let sync_max = (0..s.t.len())
        .map(|r| {
            let mut m = 0.0f64;
            for i in 0..n {
                for j in i + 1..n {
                    m = m.max(norm([
                        a[i].x[r][0] - a[j].x[r][0],
                        a[i].x[r][1] - a[j].x[r][1],
                    ]));
                }
            }
            m
        })
        .collect();
    let norms = vec![
        Line {
            label: "max_i |x_i - x_d|".into(),
            ys: max_over(&|i, r| norm(a[i].dx[r])),
            color: COLORS[0],
            dashed: false,
        },
        Line {
            label: "max_i |x^_i - x_i|".into(),
            ys: max_over(&|i, r| norm(a[i].obs[r])),
            color: COLORS[1],
            dashed: false,
        },
        Line {
            label: "max_ij |x_i - x_j|".into(),
            ys: sync_max,
            color: COLORS[2],
            dashed: false,
        },
        Line {
            label: "max_i |dx_i/dt - dx_d/dt|".into(),
            ys: max_over(&|i, r| norm(a[i].dv[r])),
            color: COLORS[3],
            dashed: false,
        },
    ];
    out(
        "error_norms_log.png",
        1,
        vec![("Error norms (log scale)".into(), "", norms, true)],
    )?;
    Ok(written)
}
