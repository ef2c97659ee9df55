//! Every figure tanglekit draws, one module per figure family, and their shared look.
//!
//! Compute modules hand typed results to the functions here; nothing outside `plot`
//! draws. Plots are drawn by plotters into an in-memory RGB buffer and then encoded to
//! PNG through [`crate::io::write_atomic`], so a figure appears only when complete.
//! Text uses the bundled DejaVu Sans (Bitstream Vera licence, `assets/fonts/`),
//! registered once with plotters' `ab_glyph` backend: no system font library is needed.
//!
//! Conventions: every axis says its quantity and unit; index axes tick on integers
//! ([`axis::LinAxis::integers`]); tick labels carry no "2.0" or "-0.0"
//! ([`axis::tick_label`]); discrete data get discrete colours with a legend, continuous
//! data a colour bar; lines keep their width whatever their slope ([`ThickPath`]).
//!
//! - [`projection`]: the one tangle-projection renderer (top, side and end views, tubes
//!   of radius h, floor, wall, heads, voxels), used by [`analysis`], [`generate`],
//!   [`reconstruct`] and [`sim`];
//! - [`matrix`], [`graph`], [`correlation`]: the pair matrices, the tangle graph and the
//!   correlation curves of `analyze`;
//! - [`gait`], [`phase`], [`ensemble`]: fit-gait, the mean-field diagram, ensembles.

pub mod analysis;
pub mod axis;
pub mod correlation;
pub mod ensemble;
pub mod gait;
pub mod generate;
pub mod graph;
pub mod matrix;
pub mod phase;
pub mod projection;
pub mod reconstruct;
pub mod sim;

use crate::error::{Error, Result};
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// Font family name every figure uses.
pub(crate) const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Make the bundled font available to plotters (idempotent, thread-safe).
pub(crate) fn ensure_font() {
    REGISTER.call_once(|| {
        // The bytes are a valid TTF shipped with the crate; failure would be a build bug.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, FONT_BYTES);
    });
}

/// Standard figure size in pixels.
pub const SIZE: (u32, u32) = (900, 700);

/// Series colours: a qualitative palette (Tableau 10) that cycles after 10; for more
/// categories than that use [`distinct_color`].
pub(crate) fn worm_color(i: usize) -> RGBColor {
    const PALETTE: [RGBColor; 10] = [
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
    PALETTE[i % PALETTE.len()]
}

/// Colour `i` of `n` categories, none repeated: Tableau 10 up to 10, Tableau 20 up to
/// 20, beyond that hues spaced by the golden angle at three alternating lightnesses
/// (neighbouring indices differ in hue and lightness).
pub(crate) fn distinct_color(i: usize, n: usize) -> RGBColor {
    const TAB20: [RGBColor; 20] = [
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
        RGBColor(174, 199, 232),
        RGBColor(255, 187, 120),
        RGBColor(152, 223, 138),
        RGBColor(255, 152, 150),
        RGBColor(197, 176, 213),
        RGBColor(196, 156, 148),
        RGBColor(247, 182, 210),
        RGBColor(199, 199, 199),
        RGBColor(219, 219, 141),
        RGBColor(158, 218, 229),
    ];
    if n <= 20 {
        return TAB20[i % 20];
    }
    let hue = (i as f64 * 137.507_764) % 360.0;
    let light = [0.45, 0.62, 0.32][i % 3];
    hsl(hue, 0.7, light)
}

/// An RGB colour from hue (degrees), saturation and lightness in [0, 1].
pub(crate) fn hsl(h: f64, s: f64, l: f64) -> RGBColor {
    let c = (1.0 - (2.0 * l - 1.0).abs()) * s;
    let hp = (h.rem_euclid(360.0)) / 60.0;
    let x = c * (1.0 - (hp % 2.0 - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = l - c / 2.0;
    let to = |v: f64| ((v + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    RGBColor(to(r), to(g), to(b))
}

/// `c` mixed with white: `amount` 0 keeps it, 1 gives white.
pub(crate) fn lighten(c: RGBColor, amount: f64) -> RGBColor {
    let f = |v: u8| (v as f64 + (255.0 - v as f64) * amount).round() as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// `c` darkened toward black by `amount` in [0, 1].
pub fn darken(c: RGBColor, amount: f64) -> RGBColor {
    let f = |v: u8| (v as f64 * (1.0 - amount)).round() as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// Map t in [0, 1] to a perceptually ordered colour (viridis), clamping outside.
pub(crate) fn sequential(t: f64) -> RGBColor {
    use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    ViridisRGB.get_color(t as f32)
}

/// Map t in [-1, 1] to a diverging blue-white-red colour (for signed fields).
pub(crate) fn diverging(t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let lerp = |a: f64, b: f64, s: f64| (a + (b - a) * s).round() as u8;
    if t < 0.0 {
        let s = -t;
        RGBColor(
            lerp(247.0, 33.0, s),
            lerp(247.0, 102.0, s),
            lerp(247.0, 172.0, s),
        )
    } else {
        RGBColor(
            lerp(247.0, 178.0, t),
            lerp(247.0, 24.0, t),
            lerp(247.0, 43.0, t),
        )
    }
}

/// Draw a figure of `size` pixels with `draw` and save it as a PNG at `path`.
pub(crate) fn render_png<F>(path: &Path, size: (u32, u32), draw: F) -> Result<()>
where
    F: FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<()>,
{
    ensure_font();
    let (w, h) = size;
    let mut buf = vec![255u8; (w as usize) * (h as usize) * 3];
    {
        let backend = BitMapBackend::with_buffer(&mut buf, (w, h));
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw(&root)?;
        root.present().map_err(plot_err)?;
    }
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| Error::Invalid("plot buffer has the wrong size".into()))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| Error::Invalid(format!("PNG encoding failed: {e}")))?;
    crate::io::write_bytes_atomic(path, &png)
}

/// Convert any plotters drawing error into ours.
pub(crate) fn plot_err<E: std::fmt::Debug>(e: E) -> Error {
    Error::Invalid(format!("plotting failed: {e:?}"))
}

/// A polyline of constant width in pixels whatever its slope, with round joints and
/// ends: plotters' own wide paths thin out on steep segments. Points are in the
/// chart's coordinates.
pub struct ThickPath {
    points: Vec<(f64, f64)>,
    width: f64,
    color: RGBAColor,
}

impl ThickPath {
    pub(crate) fn new(points: Vec<(f64, f64)>, width: f64, color: impl Into<RGBAColor>) -> Self {
        ThickPath {
            points,
            width,
            color: color.into(),
        }
    }
}

impl<'a> plotters::element::PointCollection<'a, (f64, f64)> for &'a ThickPath {
    type Point = &'a (f64, f64);
    type IntoIter = &'a [(f64, f64)];
    fn point_iter(self) -> Self::IntoIter {
        &self.points
    }
}

impl<DB: DrawingBackend> plotters::element::Drawable<DB> for ThickPath {
    fn draw<I: Iterator<Item = (i32, i32)>>(
        &self,
        pos: I,
        backend: &mut DB,
        _: (u32, u32),
    ) -> std::result::Result<(), plotters_backend::DrawingErrorKind<DB::ErrorType>> {
        let pts: Vec<(i32, i32)> = pos.collect();
        thick_polyline(backend, &pts, self.width, self.color)
    }
}

/// Draw `pts` (backend pixels) as a polyline `width` pixels wide (see [`ThickPath`]).
pub(crate) fn thick_polyline<DB: DrawingBackend>(
    backend: &mut DB,
    pts: &[(i32, i32)],
    width: f64,
    color: impl Into<RGBAColor>,
) -> std::result::Result<(), plotters_backend::DrawingErrorKind<DB::ErrorType>> {
    let style = color.into().filled();
    if width <= 1.5 {
        for w in pts.windows(2) {
            backend.draw_line(w[0], w[1], &style)?;
        }
        return Ok(());
    }
    let half = width / 2.0;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = ((b.0 - a.0) as f64, (b.1 - a.1) as f64);
        let len = (dx * dx + dy * dy).sqrt();
        if len < 0.5 {
            continue;
        }
        let (nx, ny) = (-dy / len * half, dx / len * half);
        let q = |p: (i32, i32), s: f64| {
            (
                (p.0 as f64 + s * nx).round() as i32,
                (p.1 as f64 + s * ny).round() as i32,
            )
        };
        backend.fill_polygon([q(a, 1.0), q(b, 1.0), q(b, -1.0), q(a, -1.0)], &style)?;
    }
    // Round joints, except for translucent lines, where overlaps would show darker.
    if style.color.alpha() >= 1.0 {
        let r = (half - 0.5).max(0.5).round() as u32;
        for p in pts {
            backend.draw_circle(*p, r, &style, true)?;
        }
    }
    Ok(())
}

/// How [`line_chart`] draws a series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Marks {
    /// A line with small dots at the data points.
    LineAndDots,
    /// A line only.
    Line,
}

/// A line chart of several labelled series (x, y) with axis labels: the workhorse
/// for curves against radius, distance, time or cut-off. Axes are linear with plain
/// tick labels; every line has the same width.
pub(crate) fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<()> {
    line_chart_with(
        path,
        title,
        x_label,
        y_label,
        series,
        Marks::LineAndDots,
        &[],
    )
}

/// [`line_chart`] with a choice of marks and horizontal reference lines
/// `(y, label)` drawn dashed.
pub(crate) fn line_chart_with(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
    marks: Marks,
    hlines: &[(f64, String)],
) -> Result<()> {
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|(_, s)| s.iter().copied())
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    let (x0, x1) = padded_range(pts.iter().map(|p| p.0));
    let (y0, y1) = padded_range(pts.iter().map(|p| p.1).chain(hlines.iter().map(|h| h.0)));
    render_png(path, SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 24))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(axis::LinAxis::new(x0, x1), axis::LinAxis::new(y0, y1))
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(plot_err)?;
        for (y, name) in hlines {
            let name = name.clone();
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x0, *y), (x1, *y)],
                    8,
                    6,
                    BLACK.stroke_width(1),
                ))
                .map_err(plot_err)?
                .label(name)
                .legend(|(x, y)| {
                    plotters::element::DashedPathElement::new(
                        vec![(x, y), (x + 20, y)],
                        5,
                        4,
                        BLACK.stroke_width(1),
                    )
                });
        }
        for (k, (name, s)) in series.iter().enumerate() {
            let c = worm_color(k);
            let clean: Vec<_> = s
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            chart
                .draw_series([ThickPath::new(clean.clone(), 2.0, c)])
                .map_err(plot_err)?
                .label(name.clone())
                .legend(move |(x, y)| legend_line((x, y), c));
            if marks == Marks::LineAndDots {
                chart
                    .draw_series(clean.iter().map(|&p| Circle::new(p, 3, c.filled())))
                    .map_err(plot_err)?;
            }
        }
        if series.len() + hlines.len() > 1 {
            chart
                .configure_series_labels()
                .label_font((FONT, 16))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(plot_err)?;
        }
        Ok(())
    })
}

/// A legend swatch: a 2 px line 20 px long starting at the legend point.
pub(crate) fn legend_line(at: (i32, i32), c: RGBColor) -> PathElement<(i32, i32)> {
    PathElement::new(vec![at, (at.0 + 20, at.1)], c.stroke_width(2))
}

/// A histogram of `values` with bins of `bin_width` starting at zero (Fig. 2E), counts
/// on an integer axis.
pub(crate) fn histogram(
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
            .build_cartesian_2d(
                axis::LinAxis::new(0.0, nbins as f64 * bin_width),
                axis::LinAxis::integers(0.0, top * 1.08),
            )
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc("count")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.08))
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

/// Draw `text` in a white box with a thin border at pixel `(x, y)` (top left) of
/// `area`: notes inside a figure (what is hollow, what was left out).
pub(crate) fn note_box<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    lines: &[String],
    at: (i32, i32),
    size: u32,
) -> Result<()> {
    if lines.is_empty() {
        return Ok(());
    }
    let font = (FONT, size).into_font();
    let w = lines
        .iter()
        .map(|l| {
            area.estimate_text_size(l, &TextStyle::from(font.clone()))
                .map(|s| s.0)
                .unwrap_or(0)
        })
        .max()
        .unwrap_or(0) as i32;
    let lh = size as i32 + 4;
    let h = lh * lines.len() as i32 + 6;
    area.draw(&Rectangle::new(
        [at, (at.0 + w + 12, at.1 + h)],
        WHITE.mix(0.9).filled(),
    ))
    .map_err(plot_err)?;
    area.draw(&Rectangle::new(
        [at, (at.0 + w + 12, at.1 + h)],
        BLACK.mix(0.5).stroke_width(1),
    ))
    .map_err(plot_err)?;
    for (k, l) in lines.iter().enumerate() {
        area.draw(&Text::new(
            l.clone(),
            (at.0 + 6, at.1 + 4 + k as i32 * lh),
            font.clone(),
        ))
        .map_err(plot_err)?;
    }
    Ok(())
}

/// Range of finite values with 5 % padding; a sensible unit range when degenerate.
pub(crate) fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + lo.abs()) {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_chart_writes_a_png_with_text() {
        let dir = std::env::temp_dir().join(format!("tk-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("c.png");
        let s = vec![(
            "a".to_string(),
            (0..10).map(|i| (i as f64, (i * i) as f64)).collect(),
        )];
        line_chart(&p, "Title", "x", "y", &s).unwrap();
        let img = image::open(&p).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), SIZE);
        // Some pixels must be dark (axes, text), most light (background).
        let dark = img
            .pixels()
            .filter(|px| px.0.iter().all(|&c| c < 80))
            .count();
        assert!(dark > 500, "only {dark} dark pixels: nothing drawn?");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn padded_range_handles_degenerate_input() {
        assert_eq!(padded_range([].into_iter()), (0.0, 1.0));
        assert_eq!(padded_range([2.0, 2.0].into_iter()), (1.5, 2.5));
        let (a, b) = padded_range([0.0, 10.0, f64::NAN].into_iter());
        assert!((a + 0.5).abs() < 1e-12 && (b - 10.5).abs() < 1e-12);
    }
}

/// Axis label with two significant digits and no trailing zeros, for log axes whose
/// ticks span decades (0.02, 0.5, 3, 40, 1.5e3).
pub(crate) fn short_number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if (1e4..1e7).contains(&a) {
        return format!("{}", v.round() as i64);
    }
    if !(1e-3..1e4).contains(&a) {
        return format!("{v:.1e}");
    }
    let digits = (1 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod short_number_tests {
    use super::short_number;

    #[test]
    fn two_significant_digits_without_trailing_zeros() {
        assert_eq!(short_number(0.02), "0.02");
        assert_eq!(short_number(0.5), "0.5");
        assert_eq!(short_number(0.126), "0.13");
        assert_eq!(short_number(3.0), "3");
        assert_eq!(short_number(2.5), "2.5");
        assert_eq!(short_number(40.0), "40");
        assert_eq!(short_number(1500.0), "1500");
        assert_eq!(short_number(2e-5), "2.0e-5");
        assert_eq!(short_number(10000.0), "10000");
    }
}
