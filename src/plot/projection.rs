//! The one tangle-projection renderer: orthographic views of a tangle, worms drawn as
//! tubes of their radius far-to-near, with the scene's floor, container wall and worm
//! heads, and optionally the voxels of a segmented volume underneath. `analyze`
//! (fields on the tangle), `generate` (the packing check), `reconstruct` (voxels and
//! centrelines), `simulate` (start and end snapshots, GIF frames) all draw through it.
//!
//! Every view has equal scales on its two axes and all views of a figure share one
//! scale (pixels per length unit), so a flat tangle looks flat: the panels are sized
//! to the data, side by side or stacked, whichever shows it larger. A panel is never
//! thinner than [`MIN_PANEL`] pixels; its range is widened (not stretched) to fill it.

use super::axis::LinAxis;
use super::{
    distinct_color, diverging, lighten, plot_err, render_png, sequential, thick_polyline, FONT,
};
use crate::error::Result;
use crate::tangle::Tangle;
use crate::P3;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Smallest plot-area side of a panel, in pixels.
pub const MIN_PANEL: f64 = 140.0;

/// An orthographic view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum View {
    /// x right, y up, looking down (nearer = larger z).
    Top,
    /// x right, z up, looking along +y (nearer = smaller y).
    Side,
    /// y right, z up, looking along -x (nearer = larger x).
    End,
}

impl View {
    /// (horizontal axis, vertical axis) as coordinate indices.
    pub(crate) fn axes(self) -> (usize, usize) {
        match self {
            View::Top => (0, 1),
            View::Side => (0, 2),
            View::End => (1, 2),
        }
    }
    /// Larger is nearer the viewer.
    pub(crate) fn depth(self, p: &P3) -> f64 {
        match self {
            View::Top => p.z,
            View::Side => -p.y,
            View::End => p.x,
        }
    }
    pub(crate) fn name(self) -> &'static str {
        match self {
            View::Top => "top view (x-y)",
            View::Side => "side view (x-z)",
            View::End => "end view (y-z)",
        }
    }
}

const AXIS_NAMES: [&str; 3] = ["x", "y", "z"];

/// An axis-aligned box in data units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Bounds {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

impl Bounds {
    /// The box of the finite points, `None` when there are none.
    pub(crate) fn of_points<'a>(points: impl Iterator<Item = &'a P3>) -> Option<Bounds> {
        let mut b = Bounds {
            lo: [f64::INFINITY; 3],
            hi: [f64::NEG_INFINITY; 3],
        };
        let mut any = false;
        for p in points {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                continue;
            }
            any = true;
            for k in 0..3 {
                b.lo[k] = b.lo[k].min(p[k]);
                b.hi[k] = b.hi[k].max(p[k]);
            }
        }
        any.then_some(b)
    }
    pub(crate) fn of_tangle(t: &Tangle) -> Option<Bounds> {
        Bounds::of_points(t.worms().iter().flat_map(|w| w.points.iter()))
    }
    pub(crate) fn union(&self, o: &Bounds) -> Bounds {
        let mut b = *self;
        for k in 0..3 {
            b.lo[k] = b.lo[k].min(o.lo[k]);
            b.hi[k] = b.hi[k].max(o.hi[k]);
        }
        b
    }
    /// Grown by `pad` on every side.
    pub(crate) fn padded(&self, pad: f64) -> Bounds {
        Bounds {
            lo: self.lo.map(|v| v - pad),
            hi: self.hi.map(|v| v + pad),
        }
    }
    /// With the plane `z = floor` inside (and nothing below it shown).
    pub(crate) fn with_floor(&self, floor: f64) -> Bounds {
        let mut b = *self;
        b.lo[2] = floor;
        b.hi[2] = b.hi[2].max(floor);
        b
    }
    /// With the container cylinder of radius `r` about the z axis inside, in x and y.
    pub(crate) fn with_wall(&self, r: f64) -> Bounds {
        let mut b = *self;
        for k in 0..2 {
            b.lo[k] = b.lo[k].min(-r);
            b.hi[k] = b.hi[k].max(r);
        }
        b
    }
    /// Largest distance of the box from the z axis in x or y.
    pub(crate) fn reach_xy(&self) -> f64 {
        [self.lo[0], self.hi[0], self.lo[1], self.hi[1]]
            .iter()
            .fold(0.0, |m: f64, v| m.max(v.abs()))
    }
    fn span(&self, k: usize) -> f64 {
        (self.hi[k] - self.lo[k]).max(1e-9)
    }
}

/// How values map to colours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Scale {
    /// Values in [lo, hi] onto viridis.
    Sequential { lo: f64, hi: f64 },
    /// Values in [-m, m] onto blue-white-red, zero white.
    Diverging { max_abs: f64 },
}

impl Scale {
    pub(crate) fn color(&self, v: f64) -> RGBColor {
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
    pub(crate) fn robust(values: impl Iterator<Item = f64>, signed: bool) -> Scale {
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

    pub(crate) fn range(&self) -> (f64, f64) {
        match *self {
            Scale::Sequential { lo, hi } => (lo, hi),
            Scale::Diverging { max_abs } => (-max_abs, max_abs),
        }
    }
}

/// A vertical colour bar with its label, drawn into `area`.
pub(crate) fn color_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scale: Scale,
    label: &str,
) -> Result<()> {
    let (lo, hi) = scale.range();
    let mut chart = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(50)
        .margin_right(10)
        .y_label_area_size(60)
        .caption(label, (FONT, 15))
        .build_cartesian_2d(0.0..1.0, LinAxis::new(lo, hi))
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

/// What colours the worms.
pub(crate) enum Coloring<'a> {
    /// One distinct colour per worm (no colour repeats below 21 worms).
    ByWorm,
    /// Every worm in one colour (centrelines over voxels).
    Single(RGBColor),
    /// A per-point field (same shape as the worms' point lists) on a scale, with a
    /// colour bar.
    Field {
        values: &'a [Vec<f64>],
        scale: Scale,
        label: &'a str,
    },
}

/// Voxels of a segmented volume, drawn under the centrelines as a depth-shaded
/// projection (the nearest voxel colours each pixel).
pub(crate) struct Voxels<'a> {
    /// Per label: the worm index its colour follows, and its voxel centres.
    pub clouds: &'a [(usize, Vec<P3>)],
    /// Voxel edge lengths along x, y, z.
    pub voxel_size: [f64; 3],
    /// Number of colours to draw from ([`distinct_color`]'s `n`).
    pub n_colors: usize,
}

/// What is drawn.
pub(crate) struct Scene<'a> {
    pub tangle: &'a Tangle,
    pub coloring: Coloring<'a>,
    /// The box shown (at least; panels are widened to [`MIN_PANEL`]).
    pub bounds: Bounds,
    /// Tube radius drawn, in data units (`None`: thin lines).
    pub tube_radius: Option<f64>,
    /// The floor plane z = value (drawn in side and end views).
    pub floor: Option<f64>,
    /// Container cylinder radius about the z axis.
    pub wall: Option<f64>,
    /// Head vertex of each worm (marked with a black dot).
    pub heads: Option<&'a [usize]>,
    pub voxels: Option<Voxels<'a>>,
}

impl<'a> Scene<'a> {
    /// A tangle on its own box (padded by its worm radius), coloured by worm, drawn
    /// as tubes of its radius.
    pub(crate) fn new(tangle: &'a Tangle) -> Self {
        let h = tangle.worm_radius().filter(|h| *h > 0.0);
        let bounds = Bounds::of_tangle(tangle)
            .unwrap_or(Bounds {
                lo: [0.0; 3],
                hi: [1.0; 3],
            })
            .padded(h.unwrap_or(0.0) * 1.5);
        Scene {
            tangle,
            coloring: Coloring::ByWorm,
            bounds,
            tube_radius: h,
            floor: None,
            wall: None,
            heads: None,
            voxels: None,
        }
    }
}

/// Margins of a panel around its plot area, in pixels.
const CAPTION: u32 = 28;
const X_LABELS: u32 = 42;
const Y_LABELS: u32 = 62;
const MARGIN: u32 = 10;
const BAR: u32 = 150;

/// One panel: its view, plot-area size in pixels, and data ranges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Panel {
    pub view: View,
    pub size: (u32, u32),
    pub a: (f64, f64),
    pub b: (f64, f64),
    /// Top-left corner of the whole panel (caption, labels) in the figure.
    pub origin: (u32, u32),
}

/// Where the panels go and the figure's size.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Layout {
    /// Pixels per data unit, the same in every panel and on both axes.
    pub scale: f64,
    pub panels: Vec<Panel>,
    /// Size of the panels' region.
    pub size: (u32, u32),
}

impl Layout {
    /// Lay out `views` of `bounds` within `budget` pixels (the panels' region, labels
    /// included): one row or one column, whichever gives the larger scale.
    pub(crate) fn new(bounds: &Bounds, views: &[View], budget: (u32, u32)) -> Layout {
        let (bw, bh) = (budget.0 as f64, budget.1 as f64);
        let deco_w = (Y_LABELS + 2 * MARGIN) as f64;
        let deco_h = (X_LABELS + CAPTION + 2 * MARGIN) as f64;
        let spans: Vec<(f64, f64)> = views
            .iter()
            .map(|v| {
                let (a, b) = v.axes();
                (bounds.span(a), bounds.span(b))
            })
            .collect();
        let n = views.len() as f64;
        // The scale at which panels laid along one direction fill `room` pixels, panels
        // narrower than MIN_PANEL counting as MIN_PANEL.
        let fit = |lengths: &dyn Fn(&(f64, f64)) -> f64, room: f64| -> f64 {
            let mut s = room / spans.iter().map(lengths).sum::<f64>();
            for _ in 0..4 {
                let (fixed, free): (Vec<f64>, Vec<f64>) =
                    spans.iter().map(lengths).partition(|l| l * s < MIN_PANEL);
                let free_sum: f64 = free.iter().sum();
                if free_sum <= 0.0 {
                    break;
                }
                s = (room - MIN_PANEL * fixed.len() as f64) / free_sum;
            }
            s
        };
        let max_a = spans.iter().map(|s| s.0).fold(0.0, f64::max);
        let max_b = spans.iter().map(|s| s.1).fold(0.0, f64::max);
        let row = fit(&|s| s.0, bw - n * deco_w).min((bh - deco_h) / max_b);
        let col = ((bw - deco_w) / max_a).min(fit(&|s| s.1, bh - n * deco_h));
        let (scale, is_row) = if row >= col || views.len() == 1 {
            (row, true)
        } else {
            (col, false)
        };
        let scale = scale.max(1e-9);
        let mut panels = Vec::new();
        let (mut x, mut y) = (0u32, 0u32);
        let (mut w, mut h) = (0u32, 0u32);
        for (v, (sa, sb)) in views.iter().zip(&spans) {
            let (ia, ib) = v.axes();
            let pw = (sa * scale).max(MIN_PANEL).round();
            let ph = (sb * scale).max(MIN_PANEL).round();
            // Widen a short range about its centre; a z range grows upward from its
            // bottom (the floor stays at the bottom edge).
            let grow = |lo: f64, hi: f64, px: f64, from_bottom: bool| {
                let want = px / scale;
                if from_bottom {
                    (lo, lo + want.max(hi - lo))
                } else {
                    let c = 0.5 * (lo + hi);
                    (c - want / 2.0, c + want / 2.0)
                }
            };
            let a = grow(bounds.lo[ia], bounds.hi[ia], pw, false);
            let b = grow(bounds.lo[ib], bounds.hi[ib], ph, ib == 2);
            let size = (pw as u32, ph as u32);
            let full = (
                size.0 + Y_LABELS + 2 * MARGIN,
                size.1 + X_LABELS + CAPTION + 2 * MARGIN,
            );
            panels.push(Panel {
                view: *v,
                size,
                a,
                b,
                origin: (x, y),
            });
            if is_row {
                x += full.0;
                w = x;
                h = h.max(full.1);
            } else {
                y += full.1;
                h = y;
                w = w.max(full.0);
            }
        }
        Layout {
            scale,
            panels,
            size: (w, h),
        }
    }
}

/// A tube segment in backend pixels, drawn by [`TubeSegment`].
struct Seg {
    depth: f64,
    a: (f64, f64),
    b: (f64, f64),
    color: RGBColor,
}

/// Draw the panels of `layout` for `scene` into `area` (whose top-left is the
/// layout's origin).
pub(crate) fn draw_panels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scene: &Scene<'_>,
    layout: &Layout,
) -> Result<()> {
    let units = scene.tangle.units().to_string();
    let n = scene.tangle.n_worms();
    for panel in &layout.panels {
        let full = (
            panel.size.0 + Y_LABELS + 2 * MARGIN,
            panel.size.1 + X_LABELS + CAPTION + 2 * MARGIN,
        );
        let sub = area.clone().shrink(
            (panel.origin.0 as i32, panel.origin.1 as i32),
            (full.0, full.1),
        );
        let (cap, body) = sub.split_vertically(CAPTION);
        cap.draw(&Text::new(
            panel.view.name(),
            (Y_LABELS as i32 + MARGIN as i32, 6),
            (FONT, 17),
        ))
        .map_err(plot_err)?;
        let (ia, ib) = panel.view.axes();
        let mut chart = ChartBuilder::on(&body)
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(
                LinAxis::new(panel.a.0, panel.a.1),
                LinAxis::new(panel.b.0, panel.b.1),
            )
            .map_err(plot_err)?;
        let xl = format!("{} ({units})", AXIS_NAMES[ia]);
        let yl = format!("{} ({units})", AXIS_NAMES[ib]);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(((panel.size.0 / 70) as usize).max(3))
            .y_labels(((panel.size.1 / 50) as usize).max(3))
            .x_desc(xl.as_str())
            .y_desc(yl.as_str())
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()
            .map_err(plot_err)?;
        // The wall: a circle in the top view, its two sides in the others.
        if let Some(r) = scene.wall {
            let grey = RGBColor(120, 120, 120);
            if panel.view == View::Top {
                let circle: Vec<(f64, f64)> = (0..=256)
                    .map(|k| {
                        let t = k as f64 / 256.0 * std::f64::consts::TAU;
                        (r * t.cos(), r * t.sin())
                    })
                    .collect();
                chart
                    .draw_series(DashedLineSeries::new(circle, 10, 6, grey.stroke_width(2)))
                    .map_err(plot_err)?;
            } else {
                for x in [-r, r] {
                    if x >= panel.a.0.min(panel.a.1) && x <= panel.a.0.max(panel.a.1) {
                        chart
                            .draw_series(DashedLineSeries::new(
                                vec![(x, panel.b.0), (x, panel.b.1)],
                                10,
                                6,
                                grey.stroke_width(2),
                            ))
                            .map_err(plot_err)?;
                    }
                }
            }
        }
        let px = |p: &P3| chart.backend_coord(&(p[ia], p[ib]));
        let to_f = |c: (i32, i32)| (c.0 as f64, c.1 as f64);
        let plot = chart.plotting_area();
        let base = plot.get_base_pixel();
        let (pw, ph) = plot.dim_in_pixel();
        let inside = |c: (i32, i32)| {
            c.0 >= base.0 && c.1 >= base.1 && c.0 < base.0 + pw as i32 && c.1 < base.1 + ph as i32
        };
        let root = plot.strip_coord_spec();
        let rel = |c: (i32, i32)| (c.0 - base.0, c.1 - base.1);

        // The floor: a grey band below z = floor in views with z vertical.
        if let (Some(f), 2) = (scene.floor, ib) {
            let y = chart.backend_coord(&(panel.a.0, f)).1;
            let y_rel = (y - base.1).clamp(0, ph as i32);
            root.draw(&Rectangle::new(
                [(0, y_rel), (pw as i32, ph as i32)],
                RGBColor(225, 225, 225).filled(),
            ))
            .map_err(plot_err)?;
            root.draw(&PathElement::new(
                vec![(0, y_rel), (pw as i32, y_rel)],
                RGBColor(110, 110, 110).stroke_width(2),
            ))
            .map_err(plot_err)?;
            root.draw(&Text::new(
                format!("floor z = {}", super::axis::tick_label(f)),
                (pw as i32 / 4, (y_rel - 18).max(2)),
                (FONT, 13).into_font().color(&RGBColor(90, 90, 90)),
            ))
            .map_err(plot_err)?;
        }
        // Voxels: each pixel shows the voxel nearest the viewer, lighter when far.
        if let Some(v) = &scene.voxels {
            let mut depth = vec![f64::NEG_INFINITY; (pw * ph) as usize];
            let mut color = vec![None::<(usize, f64)>; (pw * ph) as usize];
            let (mut dmin, mut dmax) = (f64::INFINITY, f64::NEG_INFINITY);
            let foot = (
                (v.voxel_size[ia] * layout.scale).max(1.0),
                (v.voxel_size[ib] * layout.scale).max(1.0),
            );
            for (wi, cloud) in v.clouds {
                for q in cloud {
                    let d = panel.view.depth(q);
                    dmin = dmin.min(d);
                    dmax = dmax.max(d);
                    let c = rel(px(q));
                    let x0 = (c.0 as f64 - foot.0 / 2.0).round() as i64;
                    let y0 = (c.1 as f64 - foot.1 / 2.0).round() as i64;
                    let (x1, y1) = (x0 + foot.0.round() as i64, y0 + foot.1.round() as i64);
                    for yy in y0.max(0)..y1.min(ph as i64) {
                        for xx in x0.max(0)..x1.min(pw as i64) {
                            let k = (yy as u32 * pw + xx as u32) as usize;
                            if d > depth[k] {
                                depth[k] = d;
                                color[k] = Some((*wi, d));
                            }
                        }
                    }
                }
            }
            let span = (dmax - dmin).max(1e-12);
            for (k, c) in color.iter().enumerate() {
                if let Some((wi, d)) = c {
                    let near = (d - dmin) / span;
                    let col = lighten(distinct_color(*wi, v.n_colors), 0.2 + 0.5 * (1.0 - near));
                    root.draw_pixel(((k as u32 % pw) as i32, (k as u32 / pw) as i32), &col)
                        .map_err(plot_err)?;
                }
            }
        }
        // Worms, segment by segment from far to near.
        let width = scene
            .tube_radius
            .map(|r| (2.0 * r * layout.scale).max(1.5))
            .unwrap_or(1.5);
        let mut segs: Vec<Seg> = Vec::with_capacity(scene.tangle.n_points());
        for (wi, w) in scene.tangle.worms().iter().enumerate() {
            for (si, s) in w.points.windows(2).enumerate() {
                let color = match &scene.coloring {
                    Coloring::ByWorm => distinct_color(wi, n),
                    Coloring::Single(c) => *c,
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
                segs.push(Seg {
                    depth: panel.view.depth(&s[0]) + panel.view.depth(&s[1]),
                    a: to_f(rel(px(&s[0]))),
                    b: to_f(rel(px(&s[1]))),
                    color,
                });
            }
        }
        segs.sort_by(|p, q| p.depth.total_cmp(&q.depth));
        root.draw(&TubeSegments { segs: &segs, width })
            .map_err(plot_err)?;
        // Heads on top.
        if let Some(heads) = scene.heads {
            let r = ((0.6 * width / 2.0).round() as i32).clamp(3, 6);
            for (w, &h) in scene.tangle.worms().iter().zip(heads) {
                if let Some(p) = w.points.get(h) {
                    let c = px(p);
                    if inside(c) {
                        root.draw(&Circle::new(rel(c), r, BLACK.filled()))
                            .map_err(plot_err)?;
                        root.draw(&Circle::new(rel(c), r, WHITE.stroke_width(1)))
                            .map_err(plot_err)?;
                    }
                }
            }
        }
    }
    Ok(())
}

/// All tube segments of a panel as one element, in plot-area pixels.
struct TubeSegments<'s> {
    segs: &'s [Seg],
    width: f64,
}

impl<'a, 's> plotters::element::PointCollection<'a, (i32, i32)> for &'a TubeSegments<'s> {
    type Point = (i32, i32);
    type IntoIter = std::iter::Once<(i32, i32)>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::once((0, 0))
    }
}

impl<DB: DrawingBackend> plotters::element::Drawable<DB> for TubeSegments<'_> {
    fn draw<I: Iterator<Item = (i32, i32)>>(
        &self,
        mut pos: I,
        backend: &mut DB,
        _: (u32, u32),
    ) -> std::result::Result<(), plotters_backend::DrawingErrorKind<DB::ErrorType>> {
        let o = pos.next().unwrap_or((0, 0));
        let at = |p: (f64, f64)| ((p.0.round() as i32) + o.0, (p.1.round() as i32) + o.1);
        for s in self.segs {
            let (a, b) = (at(s.a), at(s.b));
            thick_polyline(backend, &[a, b], self.width, s.color)?;
        }
        Ok(())
    }
}

/// Figure size for `layout` with a title line and, when `bar`, a colour bar.
fn figure_size(layout: &Layout, bar: bool) -> (u32, u32) {
    let w = layout.size.0 + if bar { BAR } else { 0 } + 10;
    let h = layout.size.1 + 40;
    (w.max(320), h.max(200))
}

/// Draw `scene` in `views` into a PNG at `path` with `title` on top; the figure is
/// sized to the data within `budget` pixels for the panels. `notes` are lines of text
/// under the title (what is drawn, what is outside the view).
pub(crate) fn render(
    path: &Path,
    title: &str,
    scene: &Scene<'_>,
    views: &[View],
    budget: (u32, u32),
    notes: &[String],
) -> Result<()> {
    let layout = Layout::new(&scene.bounds, views, budget);
    let bar = matches!(scene.coloring, Coloring::Field { .. });
    let note_h = if notes.is_empty() {
        0
    } else {
        18 * notes.len() as u32 + 4
    };
    let (w, h) = figure_size(&layout, bar);
    render_png(path, (w, h + note_h), |root| {
        let (head, body) = root.split_vertically(40 + note_h);
        head.draw(&Text::new(title.to_string(), (12, 8), (FONT, 22)))
            .map_err(plot_err)?;
        for (k, l) in notes.iter().enumerate() {
            head.draw(&Text::new(
                l.clone(),
                (14, 38 + 18 * k as i32),
                (FONT, 14).into_font().color(&RGBColor(60, 60, 60)),
            ))
            .map_err(plot_err)?;
        }
        let (panels, right) = body.split_horizontally(layout.size.0 + 10);
        draw_panels(&panels, scene, &layout)?;
        if let Coloring::Field { scale, label, .. } = &scene.coloring {
            let (_, bh) = right.dim_in_pixel();
            let bar_area = right.clone().shrink((0, 0), (BAR, bh.min(600)));
            color_bar(&bar_area, *scale, label)?;
        }
        Ok(())
    })
}

/// Top (x-y) and side (x-z) views of a tangle on its own box, coloured by worm or by
/// a per-point field (the figures of `analyze`).
pub(crate) fn tangle_views(
    path: &Path,
    title: &str,
    tangle: &Tangle,
    coloring: Coloring<'_>,
) -> Result<()> {
    let mut scene = Scene::new(tangle);
    scene.coloring = coloring;
    render(
        path,
        title,
        &scene,
        &[View::Top, View::Side],
        (1500, 820),
        &[],
    )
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
    fn layout_keeps_one_scale_and_puts_a_flat_tangle_in_a_column() {
        // 40 wide, 10 deep, 2 high: stacked views show it larger than side by side.
        let flat = Bounds {
            lo: [-20.0, -5.0, 0.0],
            hi: [20.0, 5.0, 2.0],
        };
        let l = Layout::new(&flat, &[View::Top, View::Side], (1500, 900));
        assert_eq!(l.panels[0].origin.0, l.panels[1].origin.0, "{l:?}");
        let p = &l.panels;
        // Equal scales: pixels per unit alike on both axes of every panel.
        for q in p {
            let sa = q.size.0 as f64 / (q.a.1 - q.a.0);
            let sb = q.size.1 as f64 / (q.b.1 - q.b.0);
            assert!((sa - l.scale).abs() < 1e-6 * l.scale && (sb - l.scale).abs() < 1e-6 * l.scale);
        }
        // The 2-high side view is widened to the minimum height from z = 0 up.
        assert_eq!(p[1].size.1 as f64, MIN_PANEL);
        assert_eq!(p[1].b.0, 0.0);
        assert!(l.size.0 <= 1500 && l.size.1 <= 900, "{:?}", l.size);
        // A cube goes side by side.
        let cube = Bounds {
            lo: [0.0; 3],
            hi: [8.0; 3],
        };
        let c = Layout::new(&cube, &[View::Top, View::Side], (1500, 900));
        assert_eq!(c.panels[0].origin.1, c.panels[1].origin.1);
    }

    #[test]
    fn field_views_render_with_colour() {
        let dir = std::env::temp_dir().join(format!("tk-proj-{}", std::process::id()));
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
            Coloring::Field {
                values: &field,
                scale,
                label: "chi",
            },
        )
        .unwrap();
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
