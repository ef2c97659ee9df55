//! The figures of `fit-gait` (data from [`crate::gait::figure_data`]): head tracks
//! coloured by turning direction (Fig. 3A,B), headings against alpha t, the recipe's
//! medians against cut-off, and the (gamma, R) point of every track with intervals.

use super::axis::{LinAxis, LogAxis};
use super::{
    distinct_color, legend_line, padded_range, plot_err, render_png, worm_color, ThickPath, FONT,
};
use crate::error::Result;
use crate::gait::figure_data::{CutoffFigure, GaitPoint, ScatterData, ThetaSeries, TrackPanel};
use crate::gait::median;
use plotters::prelude::*;
use std::path::Path;

const LEFT: RGBColor = RGBColor(214, 39, 40);
const RIGHT: RGBColor = RGBColor(31, 119, 180);

/// Fig. 3A,B-style panels: each track's positions coloured by turning direction; the
/// title names the estimate whose gamma it quotes.
pub(crate) fn tracks(path: &Path, panels: &[TrackPanel], fitted: usize) -> Result<()> {
    render_png(path, (1200, 840), |root| {
        let (title, body) = root.split_vertically(64);
        title
            .draw(&Text::new(
                "Head tracks coloured by turning direction: red left (theta' > 0), blue right",
                (14, 8),
                (FONT, 20),
            ))
            .map_err(plot_err)?;
        title
            .draw(&Text::new(
                format!(
                    "the {} longest of {fitted} fitted tracks; direction from the likelihood fit's state probabilities where it fitted, else the sign of the recipe's theta'",
                    panels.len()
                ),
                (14, 36),
                (FONT, 13).into_font().color(&RGBColor(70, 70, 70)),
            ))
            .map_err(plot_err)?;
        let areas = body.split_evenly((2, 3));
        for (p, f) in areas.iter().zip(panels) {
            let xs = f.segments.iter().flat_map(|d| d.0.iter().copied());
            let ys = f.segments.iter().flat_map(|d| d.1.iter().copied());
            let (x0, x1) = padded_range(xs);
            let (y0, y1) = padded_range(ys);
            // Equal aspect: widen the narrower range.
            let half = 0.5 * (x1 - x0).max(y1 - y0);
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let cap = match f.gamma {
                Some((g, m)) => format!("{}: gamma = {g:.2} ({})", f.label, m.name()),
                None => format!("{}: no gamma", f.label),
            };
            let mut chart = ChartBuilder::on(p)
                .caption(cap, (FONT, 15))
                .margin(8)
                .x_label_area_size(34)
                .y_label_area_size(48)
                .build_cartesian_2d(
                    LinAxis::new(cx - half, cx + half),
                    LinAxis::new(cy - half, cy + half),
                )
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc("x (mm)")
                .y_desc("y (mm)")
                .x_labels(5)
                .y_labels(5)
                .label_style((FONT, 11))
                .axis_desc_style((FONT, 12))
                .light_line_style(TRANSPARENT)
                .bold_line_style(BLACK.mix(0.06))
                .draw()
                .map_err(plot_err)?;
            for (x, y, _, left) in &f.segments {
                let step = (x.len() / 4000).max(1);
                chart
                    .draw_series((0..x.len()).step_by(step).map(|i| {
                        Circle::new(
                            (x[i], y[i]),
                            1,
                            if left[i] {
                                LEFT.filled()
                            } else {
                                RIGHT.filled()
                            },
                        )
                    }))
                    .map_err(plot_err)?;
            }
        }
        Ok(())
    })
}

/// Heading (unwrapped, smoothed, from 0) against the dimensionless time alpha t
/// (Fig. 3A,B right), one colour per track: a run turning left rises with slope +1,
/// one turning right falls with slope -1.
pub(crate) fn theta(path: &Path, series: &[ThetaSeries]) -> Result<()> {
    let (x0, x1) = padded_range(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let (y0, y1) = padded_range(series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    render_png(path, (1000, 720), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!(
                    "Heading against alpha t, {} longest tracks (slope +1: turning left, -1: right)",
                    series.len()
                ),
                (FONT, 18),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(LinAxis::new(x0, x1), LinAxis::new(y0, y1))
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("alpha t (rad), alpha of each track's quoted estimate")
            .y_desc("theta - theta(0) (rad)")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(plot_err)?;
        let n = series.len();
        for (k, s) in series.iter().enumerate() {
            let c = distinct_color(k, n);
            let g = s
                .gamma
                .map(|g| format!(", gamma = {g:.2}"))
                .unwrap_or_default();
            chart
                .draw_series([ThickPath::new(s.points.clone(), 2.0, c)])
                .map_err(plot_err)?
                .label(format!(
                    "{} (alpha = {:.3} rad/s, {}{g})",
                    s.label,
                    s.alpha.0,
                    s.alpha.1.name()
                ))
                .legend(move |(x, y)| legend_line((x, y), c));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .draw()
            .map_err(plot_err)?;
        Ok(())
    })
}

/// The robustness figure: the paper recipe's median gamma and R (or v / alpha)
/// against cut-off, the likelihood median as a reference line, the 3x range shaded.
pub(crate) fn cutoff(path: &Path, fig: &CutoffFigure) -> Result<()> {
    render_png(path, (1200, 600), |root| {
        let (charts, foot) = root.split_vertically(550);
        let lines = super::correlation::wrap(&fig.note, 150);
        for (k, l) in lines.iter().enumerate() {
            foot.draw_text(
                l,
                &(FONT, 13).into_text_style(&foot),
                (12, 6 + 17 * k as i32),
            )
            .map_err(plot_err)?;
        }
        let (l, r) = charts.split_horizontally(600);
        for (area, panel) in [&l, &r].into_iter().zip(&fig.panels) {
            let (x0, x1) = padded_range(panel.points.iter().map(|p| p.0));
            let (y0, y1) = padded_range(
                panel
                    .points
                    .iter()
                    .map(|p| p.1)
                    .chain(panel.reference)
                    .chain([0.0]),
            );
            let mut chart = ChartBuilder::on(area)
                .caption(format!("median {} against cut-off", panel.name), (FONT, 17))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(LinAxis::new(x0, x1), LinAxis::new(y0, y1))
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc("cut-off period (s)")
                .y_desc(format!("median {}", panel.name))
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 14))
                .light_line_style(TRANSPARENT)
                .bold_line_style(BLACK.mix(0.08))
                .draw()
                .map_err(plot_err)?;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(fig.range.0, y0), (fig.range.1, y1)],
                    RGBColor(230, 230, 230).filled(),
                )))
                .map_err(plot_err)?
                .label("3x range around the chosen cut-off")
                .legend(|(x, y)| {
                    Rectangle::new(
                        [(x, y - 5), (x + 20, y + 5)],
                        RGBColor(200, 200, 200).filled(),
                    )
                });
            let c1 = worm_color(1);
            chart
                .draw_series([ThickPath::new(panel.points.clone(), 2.0, c1)])
                .map_err(plot_err)?
                .label("paper recipe (median over tracks)")
                .legend(move |(x, y)| legend_line((x, y), c1));
            chart
                .draw_series(panel.points.iter().map(|&p| Circle::new(p, 4, c1.filled())))
                .map_err(plot_err)?;
            if let Some(v) = panel.reference {
                let c0 = worm_color(0);
                chart
                    .draw_series([ThickPath::new(vec![(x0, v), (x1, v)], 2.0, c0)])
                    .map_err(plot_err)?
                    .label("likelihood (no cut-off)")
                    .legend(move |(x, y)| legend_line((x, y), c0));
            }
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(fig.cutoff, y0), (fig.cutoff, y1)],
                    BLACK.stroke_width(1),
                )))
                .map_err(plot_err)?
                .label(format!(
                    "chosen cut-off {} s",
                    super::axis::tick_label(fig.cutoff)
                ))
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(1))
                });
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .label_font((FONT, 12))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(plot_err)?;
        }
        Ok(())
    })
}

/// (gamma, R) per track for both methods on log-log axes, ready to lay over the phase
/// diagram; with no l the vertical axis is the loop size v / alpha in mm.
///
/// The range covers the 2nd to 98th percentile of each axis (padded), so that a few
/// degenerate fits (alpha -> 0, hence gamma -> 0 and R -> infinity) do not squash the
/// cloud into a corner; points outside are drawn hollow on the edge, and the legend
/// says so. Likelihood points carry their 95 % intervals (the recipe has none); each
/// method's median is the large outlined marker.
pub(crate) fn scatter(path: &Path, d: &ScatterData) -> Result<()> {
    let range = |v: Vec<f64>| -> (f64, f64) {
        let (Some(lo), Some(hi)) = (
            crate::gait::quantile(&v, 0.02),
            crate::gait::quantile(&v, 0.98),
        ) else {
            return (0.1, 10.0);
        };
        let (lo, hi) = if hi > lo * 1.01 {
            (lo, hi)
        } else {
            (lo / 2.0, hi * 2.0)
        };
        (lo / 1.5, hi * 1.5)
    };
    let all = || {
        d.likelihood
            .iter()
            .chain(&d.paper)
            .chain(d.groups.iter().map(|g| &g.1))
    };
    let (x0, x1) = range(all().map(|p| p.gamma).collect());
    let (y0, y1) = range(all().map(|p| p.y).collect());
    let clamp = |p: (f64, f64)| -> ((f64, f64), bool) {
        let c = (p.0.clamp(x0, x1), p.1.clamp(y0, y1));
        (c, c != p)
    };
    let median_point = |v: &[GaitPoint]| -> Option<(f64, f64)> {
        let g: Vec<f64> = v.iter().map(|p| p.gamma).collect();
        let y: Vec<f64> = v.iter().map(|p| p.y).collect();
        Some((median(&g)?, median(&y)?))
    };
    let clamped = all().filter(|p| clamp((p.gamma, p.y)).1).count();
    render_png(path, (1000, 760), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("Gait point (gamma, R) of every track", (FONT, 22))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(LogAxis { lo: x0, hi: x1 }, LogAxis { lo: y0, hi: y1 })
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_labels(12)
            .y_labels(12)
            .x_desc("chirality number gamma = alpha / (2 pi lambda)")
            .y_desc(d.y_label)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(plot_err)?;
        let style = |p: (f64, f64), c: RGBColor| {
            let (q, out) = clamp(p);
            (q, if out { c.stroke_width(1) } else { c.filled() })
        };
        let c0 = worm_color(0);
        if !d.likelihood.is_empty() {
            // Intervals first, under the points.
            let grey = c0.mix(0.45);
            chart
                .draw_series(d.likelihood.iter().flat_map(|p| {
                    let mut v = Vec::new();
                    if let Some((a, b)) = p.gamma_ci {
                        v.push(PathElement::new(
                            vec![
                                (a.clamp(x0, x1), p.y.clamp(y0, y1)),
                                (b.clamp(x0, x1), p.y.clamp(y0, y1)),
                            ],
                            grey.stroke_width(1),
                        ));
                    }
                    if let Some((a, b)) = p.y_ci {
                        v.push(PathElement::new(
                            vec![
                                (p.gamma.clamp(x0, x1), a.clamp(y0, y1)),
                                (p.gamma.clamp(x0, x1), b.clamp(y0, y1)),
                            ],
                            grey.stroke_width(1),
                        ));
                    }
                    v
                }))
                .map_err(plot_err)?
                .label("likelihood 95 % intervals")
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(1))
                });
            chart
                .draw_series(d.likelihood.iter().map(|p| {
                    let (q, st) = style((p.gamma, p.y), c0);
                    Circle::new(q, 5, st)
                }))
                .map_err(plot_err)?
                .label("likelihood, per track")
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, c0.filled()));
        }
        let c1 = worm_color(1);
        if !d.paper.is_empty() {
            chart
                .draw_series(d.paper.iter().map(|p| {
                    let (q, st) = style((p.gamma, p.y), c1);
                    TriangleMarker::new(q, 6, st)
                }))
                .map_err(plot_err)?
                .label("paper recipe, per track (no intervals)")
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, c1.filled()));
        }
        if let Some(m) = median_point(&d.likelihood) {
            chart
                .draw_series([
                    Circle::new(m, 11, c0.filled()),
                    Circle::new(m, 11, BLACK.stroke_width(2)),
                ])
                .map_err(plot_err)?
                .label("likelihood median")
                .legend(move |(x, y)| Circle::new((x + 10, y), 7, BLACK.stroke_width(2)));
        }
        if let Some(m) = median_point(&d.paper) {
            chart
                .draw_series([
                    TriangleMarker::new(m, 14, BLACK.filled()),
                    TriangleMarker::new(m, 10, c1.filled()),
                ])
                .map_err(plot_err)?
                .label("paper recipe median")
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 8, BLACK.filled()));
        }
        if !d.groups.is_empty() {
            // Pooled group fits: outlined diamonds with their intervals and names.
            let cg = RGBColor(44, 160, 44);
            let diamond = |q: (f64, f64), r: i32, st: ShapeStyle| {
                EmptyElement::at(q) + Polygon::new(vec![(0, -r), (r, 0), (0, r), (-r, 0)], st)
            };
            chart
                .draw_series(d.groups.iter().flat_map(|(_, p)| {
                    let mut v = Vec::new();
                    let (gx, gy) = (p.gamma.clamp(x0, x1), p.y.clamp(y0, y1));
                    if let Some((a, b)) = p.gamma_ci {
                        v.push(PathElement::new(
                            vec![(a.clamp(x0, x1), gy), (b.clamp(x0, x1), gy)],
                            cg.stroke_width(2),
                        ));
                    }
                    if let Some((a, b)) = p.y_ci {
                        v.push(PathElement::new(
                            vec![(gx, a.clamp(y0, y1)), (gx, b.clamp(y0, y1))],
                            cg.stroke_width(2),
                        ));
                    }
                    v
                }))
                .map_err(plot_err)?;
            chart
                .draw_series(d.groups.iter().map(|(_, p)| {
                    let (q, _) = clamp((p.gamma, p.y));
                    diamond(q, 12, BLACK.filled())
                }))
                .map_err(plot_err)?
                .label("pooled fit of a group (--group-by), 95 % intervals")
                .legend(move |(x, y)| {
                    EmptyElement::at((x + 10, y))
                        + Polygon::new(vec![(0, -6), (6, 0), (0, 6), (-6, 0)], cg.filled())
                });
            chart
                .draw_series(d.groups.iter().map(|(name, p)| {
                    let (q, _) = clamp((p.gamma, p.y));
                    diamond(q, 9, cg.filled())
                        + Text::new(name.clone(), (14, -6), (FONT, 14).into_font())
                }))
                .map_err(plot_err)?;
        }
        if clamped > 0 {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(plot_err)?
                .label(format!(
                    "hollow on the edge: {clamped} point(s) outside the 2-98 % range, clamped"
                ))
                .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(1)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .draw()
            .map_err(plot_err)?;
        Ok(())
    })
}
