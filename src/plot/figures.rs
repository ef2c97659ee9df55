//! Figures shared by several commands: matrices, histograms, tangle graphs and
//! projected views of a tangle coloured by a field (Fig. 1F,G; Fig. 2C-F).
//!
//! Every function takes plain data, so the same figure serves `analyze`,
//! `reconstruct` and `simulate` without them knowing about each other.

use super::{diverging, padded_range, plot_err, render_png, sequential, worm_color, FONT, SIZE};
use crate::error::Result;
use crate::tangle::Tangle;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// A projected segment: depth for painter's ordering, two 2D ends, colour.
type Segment2 = (f64, (f64, f64), (f64, f64), RGBColor);

/// How values map to colours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scale {
    /// Values in [lo, hi] onto viridis.
    Sequential { lo: f64, hi: f64 },
    /// Values in [-m, m] onto blue-white-red, zero white.
    Diverging { max_abs: f64 },
}

impl Scale {
    pub fn color(&self, v: f64) -> RGBColor {
        match *self {
            Scale::Sequential { lo, hi } => {
                sequential(if hi > lo { (v - lo) / (hi - lo) } else { 0.5 })
            }
            Scale::Diverging { max_abs } => {
                diverging(if max_abs > 0.0 { v / max_abs } else { 0.0 })
            }
        }
    }

    /// A scale covering the finite values, robust to a few outliers: the 2nd to 98th
    /// percentile (sequential) or the 98th percentile of |v| (diverging), so that one
    /// sharp kink in a reconstructed centreline does not wash out the whole picture.
    pub fn robust(values: impl Iterator<Item = f64>, signed: bool) -> Scale {
        let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return if signed {
                Scale::Diverging { max_abs: 1.0 }
            } else {
                Scale::Sequential { lo: 0.0, hi: 1.0 }
            };
        }
        let q = |v: &mut Vec<f64>, p: f64| {
            v.sort_by(|a, b| a.total_cmp(b));
            v[((v.len() - 1) as f64 * p).round() as usize]
        };
        if signed {
            let mut a: Vec<f64> = v.iter().map(|x| x.abs()).collect();
            let m = q(&mut a, 0.98);
            Scale::Diverging {
                max_abs: if m > 0.0 { m } else { 1.0 },
            }
        } else {
            let lo = q(&mut v, 0.02);
            let hi = q(&mut v, 0.98);
            Scale::Sequential {
                lo,
                hi: if hi > lo { hi } else { lo + 1.0 },
            }
        }
    }

    fn range(&self) -> (f64, f64) {
        match *self {
            Scale::Sequential { lo, hi } => (lo, hi),
            Scale::Diverging { max_abs } => (-max_abs, max_abs),
        }
    }
}

/// A vertical colour bar with its label, drawn into `area`.
fn color_bar(area: &Area<'_>, scale: Scale, label: &str) -> Result<()> {
    let (lo, hi) = scale.range();
    let mut chart = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(50)
        .margin_right(10)
        .y_label_area_size(60)
        .caption(label, (FONT, 15))
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .disable_x_axis()
        .y_labels(6)
        .label_style((FONT, 13))
        .draw()
        .map_err(plot_err)?;
    let steps = 100;
    chart
        .draw_series((0..steps).map(|k| {
            let a = lo + (hi - lo) * k as f64 / steps as f64;
            let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
            Rectangle::new([(0.0, a), (1.0, b)], scale.color(0.5 * (a + b)).filled())
        }))
        .map_err(plot_err)?;
    Ok(())
}

/// An N x N matrix as a heat map (contact, linking, contact link matrices).
pub fn matrix_heatmap(
    path: &Path,
    title: &str,
    matrix: &[Vec<f64>],
    value_label: &str,
    signed: bool,
) -> Result<()> {
    let n = matrix.len();
    let scale = match Scale::robust(matrix.iter().flatten().copied(), signed) {
        // A matrix of small integers reads best on its full range, not percentiles.
        Scale::Sequential { .. } => {
            let hi = matrix
                .iter()
                .flatten()
                .copied()
                .filter(|x| x.is_finite())
                .fold(0.0, f64::max);
            Scale::Sequential {
                lo: 0.0,
                hi: if hi > 0.0 { hi } else { 1.0 },
            }
        }
        s => s,
    };
    render_png(path, (980, 860), |root| {
        let (main, bar) = root.split_horizontally(860);
        let mut chart = ChartBuilder::on(&main)
            .caption(title, (FONT, 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..n as f64, n as f64..0.0)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .x_desc("worm j")
            .y_desc("worm i")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(plot_err)?;
        chart
            .draw_series(matrix.iter().enumerate().flat_map(|(i, row)| {
                row.iter().enumerate().map(move |(j, &v)| {
                    let c = if v.is_finite() {
                        scale.color(v)
                    } else {
                        RGBColor(200, 200, 200)
                    };
                    Rectangle::new(
                        [(j as f64, i as f64), (j as f64 + 1.0, i as f64 + 1.0)],
                        c.filled(),
                    )
                })
            }))
            .map_err(plot_err)?;
        color_bar(&bar, scale, value_label)
    })
}

/// A histogram of `values` with bins of `bin_width` starting at zero (Fig. 2E).
pub fn histogram(
    path: &Path,
    title: &str,
    x_label: &str,
    values: &[f64],
    bin_width: f64,
) -> Result<()> {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let max = finite.iter().copied().fold(0.0, f64::max);
    let nbins = ((max / bin_width).floor() as usize + 1).max(1);
    let mut counts = vec![0usize; nbins];
    for v in &finite {
        counts[((v / bin_width).floor() as usize).min(nbins - 1)] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
    render_png(path, SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 22))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..(nbins as f64 * bin_width), 0.0..top * 1.08)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc("count")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()
            .map_err(plot_err)?;
        chart
            .draw_series(counts.iter().enumerate().map(|(k, &c)| {
                let x0 = k as f64 * bin_width;
                Rectangle::new(
                    [(x0, 0.0), (x0 + bin_width * 0.92, c as f64)],
                    worm_color(0).filled(),
                )
            }))
            .map_err(plot_err)?;
        if finite.is_empty() {
            root.draw(&Text::new(
                "no values",
                (SIZE.0 as i32 / 2 - 40, SIZE.1 as i32 / 2),
                (FONT, 20),
            ))
            .map_err(plot_err)?;
        }
        Ok(())
    })
}

/// The tangle graph: one node per worm at its centroid (top view), an edge per pair
/// with contact link >= 1/2, drawn thicker for larger cLk (Fig. 2D).
pub fn tangle_graph(
    path: &Path,
    title: &str,
    tangle: &Tangle,
    edges: &[(usize, usize, f64)],
) -> Result<()> {
    let centroids: Vec<(f64, f64)> = tangle
        .worms()
        .iter()
        .map(|w| {
            let n = w.points.len().max(1) as f64;
            let s = w.points.iter().fold(crate::P3::zeros(), |a, p| a + p);
            (s.x / n, s.y / n)
        })
        .collect();
    let (x0, x1) = padded_range(centroids.iter().map(|c| c.0));
    let (y0, y1) = padded_range(centroids.iter().map(|c| c.1));
    let big = tangle.n_worms() > 60;
    render_png(path, SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_err)?;
        let unit = format!("x ({})", tangle.units());
        let unit_y = format!("y ({})", tangle.units());
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(unit.as_str())
            .y_desc(unit_y.as_str())
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(plot_err)?;
        chart
            .draw_series(edges.iter().map(|&(i, j, c)| {
                let w = (1.0 + 2.0 * c).min(8.0) as u32;
                PathElement::new(
                    vec![centroids[i], centroids[j]],
                    RGBColor(60, 60, 60).stroke_width(w),
                )
            }))
            .map_err(plot_err)?;
        let r = if big { 3 } else { 9 };
        chart
            .draw_series(
                centroids
                    .iter()
                    .enumerate()
                    .map(|(i, &c)| Circle::new(c, r, worm_color(i).filled())),
            )
            .map_err(plot_err)?;
        if !big {
            // Labels beside the node (not on it), so the node colour stays readable.
            chart
                .draw_series(centroids.iter().enumerate().map(|(i, &c)| {
                    EmptyElement::at(c)
                        + Text::new(
                            tangle.worms()[i].id.to_string(),
                            (r + 3, -r - 8),
                            (FONT, 14),
                        )
                }))
                .map_err(plot_err)?;
        }
        Ok(())
    })
}

/// What colours the worms in [`tangle_views`].
pub enum Coloring<'a> {
    /// One colour per worm.
    ByWorm,
    /// A per-point field (same shape as the worms' point lists) on a scale.
    Field {
        values: &'a [Vec<f64>],
        scale: Scale,
        label: &'a str,
    },
}

/// Top (x-y) and side (x-z) views of a tangle, segments drawn far-to-near so that
/// what is in front stays visible, coloured by worm or by a per-point field.
pub fn tangle_views(
    path: &Path,
    title: &str,
    tangle: &Tangle,
    coloring: &Coloring<'_>,
) -> Result<()> {
    let pts = || tangle.worms().iter().flat_map(|w| w.points.iter());
    let (x0, x1) = padded_range(pts().map(|p| p.x));
    let (y0, y1) = padded_range(pts().map(|p| p.y));
    let (z0, z1) = padded_range(pts().map(|p| p.z));
    // Equal aspect: both panels share the widest span.
    let span = (x1 - x0).max(y1 - y0).max(z1 - z0);
    let centre = |a: f64, b: f64| ((a + b - span) / 2.0, (a + b + span) / 2.0);
    let (cx0, cx1) = centre(x0, x1);
    let (cy0, cy1) = centre(y0, y1);
    let (cz0, cz1) = centre(z0, z1);
    // Worms drawn as thick as their tubes (each panel's plot area is about 670 px
    // across the span), so that contacts look like contacts; at least 2 px so that a
    // large tangle stays visible, at most 10 px so that a small one does not turn into
    // blobs.
    let px_per_unit = 670.0 / span.max(1e-9);
    let width_px = (2.0 * tangle.worm_radius().unwrap_or(span / 300.0) * px_per_unit)
        .clamp(2.0, 10.0)
        .round() as u32;
    let has_bar = matches!(coloring, Coloring::Field { .. });
    render_png(path, (1500, 780), |root| {
        let root = root.titled(title, (FONT, 24)).map_err(plot_err)?;
        let (panels, bar) = if has_bar {
            root.split_horizontally(1380)
        } else {
            root.split_horizontally(1500)
        };
        let halves = panels.split_evenly((1, 2));
        for (k, area) in halves.iter().enumerate() {
            // k = 0: top view (x, y; depth z). k = 1: side view (x, z; depth -y).
            let (ylo, yhi, ylab) = if k == 0 {
                (cy0, cy1, "y")
            } else {
                (cz0, cz1, "z")
            };
            let mut chart = ChartBuilder::on(area)
                .caption(if k == 0 { "top view" } else { "side view" }, (FONT, 18))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(55)
                .build_cartesian_2d(cx0..cx1, ylo..yhi)
                .map_err(plot_err)?;
            let xl = format!("x ({})", tangle.units());
            let yl = format!("{ylab} ({})", tangle.units());
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(xl.as_str())
                .y_desc(yl.as_str())
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 15))
                .draw()
                .map_err(plot_err)?;
            let mut segs: Vec<Segment2> = Vec::with_capacity(tangle.n_points());
            for (wi, w) in tangle.worms().iter().enumerate() {
                for (si, s) in w.points.windows(2).enumerate() {
                    let color = match coloring {
                        Coloring::ByWorm => worm_color(wi),
                        Coloring::Field { values, scale, .. } => {
                            let f = &values[wi];
                            let v = 0.5
                                * (f.get(si).copied().unwrap_or(f64::NAN)
                                    + f.get(si + 1).copied().unwrap_or(f64::NAN));
                            if v.is_finite() {
                                scale.color(v)
                            } else {
                                RGBColor(160, 160, 160)
                            }
                        }
                    };
                    let (a, b, depth) = if k == 0 {
                        ((s[0].x, s[0].y), (s[1].x, s[1].y), s[0].z + s[1].z)
                    } else {
                        ((s[0].x, s[0].z), (s[1].x, s[1].z), -(s[0].y + s[1].y))
                    };
                    segs.push((depth, a, b, color));
                }
            }
            segs.sort_by(|p, q| p.0.total_cmp(&q.0));
            // Thick segments are drawn as rectangles; a disc at each end rounds the
            // joints so a bent worm shows no notches.
            let joint = (width_px / 2).max(1);
            for (_, a, b, c) in &segs {
                chart
                    .draw_series([PathElement::new(vec![*a, *b], c.stroke_width(width_px))])
                    .map_err(plot_err)?;
                if width_px > 2 {
                    chart
                        .draw_series([*a, *b].map(|p| Circle::new(p, joint, c.filled())))
                        .map_err(plot_err)?;
                }
            }
        }
        if let Coloring::Field { scale, label, .. } = coloring {
            color_bar(&bar, *scale, label)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Worm, P3};

    fn tiny() -> Tangle {
        let w = |id: usize, y: f64| {
            Worm::new(
                id,
                (0..10)
                    .map(|i| P3::new(i as f64, y, (i as f64 * 0.3).sin()))
                    .collect(),
            )
        };
        Tangle::new(vec![w(0, 0.0), w(1, 1.0)], Some(0.3), "mm").unwrap()
    }

    #[test]
    fn robust_scale_ignores_outliers() {
        let mut v: Vec<f64> = (0..100).map(|i| i as f64 / 100.0).collect();
        v.push(1e6);
        match Scale::robust(v.into_iter(), false) {
            Scale::Sequential { lo, hi } => assert!(lo < 0.05 && hi < 1.01, "{lo} {hi}"),
            _ => panic!("wrong scale kind"),
        }
        match Scale::robust([-2.0, 1.0, f64::NAN].into_iter(), true) {
            Scale::Diverging { max_abs } => assert_eq!(max_abs, 2.0),
            _ => panic!("wrong scale kind"),
        }
        assert_eq!(
            Scale::Diverging { max_abs: 1.0 }.color(0.0),
            RGBColor(247, 247, 247)
        );
    }

    #[test]
    fn figures_render_with_colour() {
        let dir = std::env::temp_dir().join(format!("tk-fig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let t = tiny();
        let field: Vec<Vec<f64>> = t
            .worms()
            .iter()
            .map(|w| (0..w.points.len()).map(|i| i as f64 - 4.0).collect())
            .collect();
        let scale = Scale::robust(field.iter().flatten().copied(), true);
        tangle_views(
            &dir.join("v.png"),
            "views",
            &t,
            &Coloring::Field {
                values: &field,
                scale,
                label: "chi",
            },
        )
        .unwrap();
        tangle_graph(&dir.join("g.png"), "graph", &t, &[(0, 1, 1.0)]).unwrap();
        matrix_heatmap(
            &dir.join("m.png"),
            "m",
            &[vec![0.0, 1.0], vec![1.0, 0.0]],
            "cLk",
            false,
        )
        .unwrap();
        histogram(&dir.join("h.png"), "h", "cLk", &[0.2, 0.7, 0.75], 0.1).unwrap();
        // The field view must contain strongly red and strongly blue pixels.
        let img = image::open(dir.join("v.png")).unwrap().to_rgb8();
        let red = img
            .pixels()
            .filter(|p| p.0[0] > 150 && p.0[1] < 60 && p.0[2] < 80)
            .count();
        let blue = img.pixels().filter(|p| p.0[2] > 140 && p.0[0] < 80).count();
        assert!(red > 50 && blue > 50, "red {red} blue {blue}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
