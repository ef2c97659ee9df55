//! The figure of `generate`: top and side views of the packed worms (tubes of radius
//! h) and the distribution over centreline points of the distance to the nearest
//! other worm, with the no-overlap bound and the contact distance marked: the picture
//! to check that a tangle is packed as intended.

use super::axis::LinAxis;
use super::projection::{draw_panels, Layout, Scene, View};
use super::{plot_err, render_png, worm_color, FONT};
use crate::error::Result;
use crate::tangle::Tangle;
use plotters::prelude::*;
use std::path::Path;

/// Distances beyond this many h are not binned (counted as "beyond").
pub const CLEARANCE_RANGE_H: f64 = 6.0;

/// Draw the packing figure of `tangle`. `clearance` holds, for every centreline point
/// in worm order, the distance to the nearest other worm when below
/// [`CLEARANCE_RANGE_H`] h; `min_distance` is the no-overlap bound.
pub fn packing_figure(
    path: &Path,
    tangle: &Tangle,
    title: &str,
    clearance: &[Option<f64>],
    min_distance: f64,
) -> Result<()> {
    let h = tangle.worm_radius().unwrap_or(1.0);
    let scene = Scene::new(tangle);
    let layout = Layout::new(&scene.bounds, &[View::Top, View::Side], (1100, 620));
    let hist_w = 520u32;
    let (w, hgt) = (layout.size.0 + hist_w + 20, layout.size.1.max(480) + 70);
    render_png(path, (w, hgt), |root| {
        let (head, body) = root.split_vertically(40);
        head.draw(&Text::new(title.to_string(), (12, 8), (FONT, 20)))
            .map_err(plot_err)?;
        let (views, hist) = body.split_horizontally(layout.size.0 + 10);
        draw_panels(&views, &scene, &layout)?;
        let vals: Vec<f64> = clearance.iter().flatten().map(|d| d / h).collect();
        let far = clearance.iter().filter(|d| d.is_none()).count();
        let (lo, hi) = (0.0, CLEARANCE_RANGE_H);
        let bins = 48usize;
        let mut counts = vec![0usize; bins];
        for v in &vals {
            let b = (((v - lo) / (hi - lo)) * bins as f64).floor();
            counts[(b.max(0.0) as usize).min(bins - 1)] += 1;
        }
        let total = clearance.len().max(1) as f64;
        let ymax = counts.iter().copied().max().unwrap_or(1).max(1) as f64 / total * 1.25;
        let hist = hist.clone().shrink((0, 0), (hist_w, 480));
        let mut chart = ChartBuilder::on(&hist)
            .caption(
                format!(
                    "distance to the nearest other worm ({:.0} % of points beyond {}h)",
                    100.0 * far as f64 / total,
                    CLEARANCE_RANGE_H
                ),
                (FONT, 15),
            )
            .margin(10)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(LinAxis::new(lo, hi), LinAxis::new(0.0, ymax))
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("centreline distance to the nearest other worm / h")
            .y_desc("fraction of centreline points")
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .draw()
            .map_err(plot_err)?;
        let bw = (hi - lo) / bins as f64;
        chart
            .draw_series(counts.iter().enumerate().map(|(i, &c)| {
                let xa = lo + i as f64 * bw;
                Rectangle::new(
                    [(xa, 0.0), (xa + bw * 0.9, c as f64 / total)],
                    worm_color(0).filled(),
                )
            }))
            .map_err(plot_err)?;
        for (x, label, color) in [
            (min_distance / h, "no-overlap bound 2h(1 - tol)", RED),
            (2.5, "contact at 2 h_eff = 2.5h", BLACK),
        ] {
            chart
                .draw_series([super::ThickPath::new(vec![(x, 0.0), (x, ymax)], 2.0, color)])
                .map_err(plot_err)?
                .label(label)
                .legend(move |(a, b)| super::legend_line((a, b), color));
        }
        chart
            .configure_series_labels()
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(plot_err)?;
        Ok(())
    })
}
