//! The spatial correlation of a field against pair distance (Fig. 1H,I), with what
//! the decorrelation distance and h_eff are read from.
//!
//! Top: rho_C of all pairs, same-worm pairs and different-worm pairs per distance bin.
//! Bins with at least the minimum pair count are filled and joined; bins below it are
//! hollow and not joined (they are left out of the fit). The fitted curve, the
//! threshold and the decorrelation distance d* = 2 h_eff are drawn, or a note says why
//! h_eff could not be estimated. Bottom: the pair count of every bin and series on a
//! log axis, with the minimum marked.

use super::axis::{LinAxis, LogAxis};
use super::{legend_line, plot_err, render_png, worm_color, ThickPath, FONT};
use crate::error::Result;
use crate::geometry::correlation::{CorrelationBin, DecorrelationFit, Series};
use plotters::prelude::*;
use std::path::Path;

const SERIES: [(Series, &str); 3] = [
    (Series::All, "all pairs"),
    (Series::Intra, "same worm"),
    (Series::Inter, "different worms"),
];

/// What the decorrelation distance of a figure stands for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Reading {
    /// The strain: d* = 2 h_eff.
    EffectiveRadius,
    /// Another field: d* from the fit, and the first crossing the report gives (the
    /// chirality's `chirality_decorrelation_distance`), drawn dotted.
    FirstCrossing(Option<f64>),
}

/// Draw `bins` of a field's correlation (distances in units of length, shown over
/// `h`), with `fit` to the all-pairs series (module docs).
pub(crate) fn correlation_figure(
    path: &Path,
    title: &str,
    bins: &[CorrelationBin],
    fit: &DecorrelationFit,
    reading: Reading,
    h: f64,
    units: &str,
) -> Result<()> {
    let min = fit.min_pairs.max(1);
    let x_hi = bins.last().map(|b| b.hi / h).unwrap_or(10.0);
    let rhos = bins
        .iter()
        .flat_map(|b| SERIES.iter().filter_map(move |(s, _)| b.series(*s)));
    let y_lo = rhos.fold(-0.1f64, f64::min) - 0.05;
    let y_hi = 1.05;
    let max_pairs = bins.iter().map(|b| b.pairs).max().unwrap_or(1).max(10) as f64;
    let d_star = fit.distance;
    render_png(path, (1000, 860), |root| {
        let (top, bottom) = root.split_vertically(590);
        let mut chart = ChartBuilder::on(&top)
            .caption(title, (FONT, 22))
            .margin(15)
            .margin_bottom(0)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(LinAxis::new(0.0, x_hi), LinAxis::new(y_lo, y_hi))
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(format!(
                "pair distance |x - y| / h   (h = {} {units})",
                super::short_number(h)
            ))
            .y_desc("Pearson correlation rho_C")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(plot_err)?;
        // Threshold and zero.
        chart
            .draw_series([PathElement::new(
                vec![(0.0, 0.0), (x_hi, 0.0)],
                BLACK.mix(0.3).stroke_width(1),
            )])
            .map_err(plot_err)?;
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, fit.threshold), (x_hi, fit.threshold)],
                4,
                4,
                BLACK.stroke_width(1),
            ))
            .map_err(plot_err)?
            .label(format!("threshold rho = {}", fit.threshold))
            .legend(|(x, y)| {
                plotters::element::DashedPathElement::new(
                    vec![(x, y), (x + 20, y)],
                    4,
                    4,
                    BLACK.stroke_width(1),
                )
            });
        for (k, (s, name)) in SERIES.iter().enumerate() {
            let c = worm_color(k);
            let pts: Vec<(f64, f64, bool)> = bins
                .iter()
                .filter_map(|b| Some((b.distance / h, b.series(*s)?, b.pairs_of(*s) >= min)))
                .collect();
            let kept: Vec<(f64, f64)> = pts.iter().filter(|p| p.2).map(|p| (p.0, p.1)).collect();
            chart
                .draw_series([ThickPath::new(kept.clone(), 2.0, c)])
                .map_err(plot_err)?
                .label(*name)
                .legend(move |(x, y)| legend_line((x, y), c));
            chart
                .draw_series(kept.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(plot_err)?;
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| !p.2)
                        .map(|p| Circle::new((p.0, p.1), 4, c.stroke_width(1))),
                )
                .map_err(plot_err)?;
        }
        // Legend entry for hollow bins.
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(plot_err)?
            .label(format!("hollow: fewer than {min} pairs (not fitted)"))
            .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.stroke_width(1)));
        if let Some(xi) = fit.scale {
            let curve: Vec<(f64, f64)> = (0..=300)
                .map(|k| {
                    let d = x_hi * h * k as f64 / 300.0;
                    (d / h, (-(d / xi).powi(2)).exp())
                })
                .collect();
            chart
                .draw_series(DashedLineSeries::new(curve, 10, 5, BLACK.stroke_width(2)))
                .map_err(plot_err)?
                .label(if d_star.is_some() {
                    format!("fit to all pairs: exp(-(d / xi)^2), xi = {:.2} h", xi / h)
                } else {
                    format!("fit, xi = {:.2} h (not used: see the note)", xi / h)
                })
                .legend(|(x, y)| {
                    plotters::element::DashedPathElement::new(
                        vec![(x, y), (x + 22, y)],
                        8,
                        4,
                        BLACK.stroke_width(2),
                    )
                });
        }
        let red = RGBColor(200, 30, 30);
        if let Some(d) = d_star {
            chart
                .draw_series([ThickPath::new(vec![(d / h, y_lo), (d / h, y_hi)], 2.0, red)])
                .map_err(plot_err)?
                .label(match reading {
                    Reading::EffectiveRadius => {
                        format!("d* = {:.2} h: h_eff = d* / 2 = {:.2} h", d / h, d / 2.0 / h)
                    }
                    Reading::FirstCrossing(_) => {
                        format!("fitted curve meets the threshold at d* = {:.2} h", d / h)
                    }
                })
                .legend(move |(x, y)| legend_line((x, y), red));
        }
        if let Reading::FirstCrossing(Some(d)) = reading {
            let grey = RGBColor(90, 90, 90);
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(d / h, y_lo), (d / h, y_hi)],
                    2,
                    3,
                    grey.stroke_width(2),
                ))
                .map_err(plot_err)?
                .label(format!(
                    "first bin below the threshold, {:.2} h (the report's value)",
                    d / h
                ))
                .legend(move |(x, y)| {
                    plotters::element::DashedPathElement::new(
                        vec![(x, y), (x + 20, y)],
                        2,
                        3,
                        grey.stroke_width(2),
                    )
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .draw()
            .map_err(plot_err)?;
        if let Some(why) = &fit.not_estimated {
            let what = match reading {
                Reading::EffectiveRadius => "h_eff",
                Reading::FirstCrossing(_) => "d*",
            };
            let lines = wrap(&format!("{what} not estimated: {why}"), 60);
            let (tw, _) = top.dim_in_pixel();
            super::note_box(&top, &lines, (tw as i32 - 500, 230), 14)?;
        }

        // Pair counts.
        let mut counts = ChartBuilder::on(&bottom)
            .caption(
                format!("Pairs per distance bin (log scale; dashed: the minimum of {min})"),
                (FONT, 15),
            )
            .margin(15)
            .margin_top(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(
                LinAxis::new(0.0, x_hi),
                LogAxis {
                    lo: 1.0,
                    hi: max_pairs * 1.5,
                },
            )
            .map_err(plot_err)?;
        counts
            .configure_mesh()
            .x_desc("pair distance |x - y| / h")
            .y_desc("pairs per bin")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .y_labels(6)
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(plot_err)?;
        for (k, (s, _)) in SERIES.iter().enumerate() {
            let c = worm_color(k);
            counts
                .draw_series(bins.iter().filter(|b| b.pairs_of(*s) > 0).map(|b| {
                    let w = (b.hi - b.lo) / h;
                    let x0 = b.lo / h + w * (0.1 + 0.27 * k as f64);
                    Rectangle::new(
                        [(x0, 1.0), (x0 + 0.25 * w, b.pairs_of(*s) as f64)],
                        c.filled(),
                    )
                }))
                .map_err(plot_err)?;
        }
        counts
            .draw_series(DashedLineSeries::new(
                vec![(0.0, min as f64), (x_hi, min as f64)],
                6,
                4,
                BLACK.stroke_width(1),
            ))
            .map_err(plot_err)?;
        Ok(())
    })
}

/// Split `s` into lines of at most `width` characters at spaces.
pub(crate) fn wrap(s: &str, width: usize) -> Vec<String> {
    let mut out = Vec::new();
    let mut line = String::new();
    for word in s.split_whitespace() {
        if !line.is_empty() && line.len() + 1 + word.len() > width {
            out.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        out.push(line);
    }
    out
}
