//! One shared look for every figure tanglekit draws.
//!
//! Plots are drawn by plotters into an in-memory RGB buffer and then encoded to PNG
//! through [`crate::io::write_atomic`], so a figure appears only when complete. Text
//! uses the bundled DejaVu Sans (Bitstream Vera licence, `assets/fonts/`), registered
//! once with plotters' `ab_glyph` backend: no system font library is needed.

pub mod ensemble;
pub mod figures;

use crate::error::{Error, Result};
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// Font family name every figure uses.
pub const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Make the bundled font available to plotters (idempotent, thread-safe).
pub fn ensure_font() {
    REGISTER.call_once(|| {
        // The bytes are a valid TTF shipped with the crate; failure would be a build bug.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, FONT_BYTES);
    });
}

/// Standard figure size in pixels.
pub const SIZE: (u32, u32) = (900, 700);

/// Worm colours: a qualitative palette that stays distinguishable for ~10 worms and
/// cycles beyond.
pub fn worm_color(i: usize) -> RGBColor {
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

/// Map t in [0, 1] to a perceptually ordered colour (viridis), clamping outside.
pub fn sequential(t: f64) -> RGBColor {
    use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    ViridisRGB.get_color(t as f32)
}

/// Map t in [-1, 1] to a diverging blue-white-red colour (for signed fields).
pub fn diverging(t: f64) -> RGBColor {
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
pub fn render_png<F>(path: &Path, size: (u32, u32), draw: F) -> Result<()>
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
pub fn plot_err<E: std::fmt::Debug>(e: E) -> Error {
    Error::Invalid(format!("plotting failed: {e:?}"))
}

/// A line chart of several labelled series (x, y) with axis labels: the workhorse
/// for curves against radius, distance, time or cut-off.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<()> {
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|(_, s)| s.iter().copied())
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    let (x0, x1) = padded_range(pts.iter().map(|p| p.0));
    let (y0, y1) = padded_range(pts.iter().map(|p| p.1));
    render_png(path, SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 24))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .draw()
            .map_err(plot_err)?;
        for (k, (name, s)) in series.iter().enumerate() {
            let c = worm_color(k);
            let clean: Vec<_> = s
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(clean.clone(), c.stroke_width(2)))
                .map_err(plot_err)?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart
                .draw_series(clean.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(plot_err)?;
        }
        if series.len() > 1 {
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

/// Range of finite values with 5 % padding; a sensible unit range when degenerate.
pub fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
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
pub fn short_number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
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
    }
}
