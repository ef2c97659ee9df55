//! Animated top view of a run (`run.gif`).
//!
//! Each saved frame is drawn by plotters into an RGB buffer (worms coloured by worm,
//! heads marked, container circle, time and T_c in the caption) and appended to a GIF
//! that is streamed to a temporary file and renamed into place only when complete.
//! Drawing ([`draw_top_view`]) is apart from encoding ([`GifWriter`]) so that a run
//! with checkpoints can keep its drawn frames and a resumed run replay them.

use super::params::Params;
use super::rod::RodSystem;
use crate::error::{Error, Result};
use crate::plot::{plot_err, worm_color, FONT};
use image::codecs::gif::{GifEncoder, Repeat};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Pixel size of a GIF frame.
pub const SIZE: (u32, u32) = (480, 480);

/// A GIF being written frame by frame.
pub struct GifWriter {
    path: PathBuf,
    tmp: PathBuf,
    enc: Option<GifEncoder<std::io::BufWriter<std::fs::File>>>,
    extent: Option<f64>,
}

impl GifWriter {
    pub fn create(path: &Path) -> Result<Self> {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = path.with_file_name(format!(".{name}.partial-{}", std::process::id()));
        let f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        let mut enc = GifEncoder::new_with_speed(std::io::BufWriter::new(f), 20);
        enc.set_repeat(Repeat::Infinite)
            .map_err(|e| Error::Invalid(format!("gif: {e}")))?;
        Ok(GifWriter {
            path: path.to_path_buf(),
            tmp,
            enc: Some(enc),
            extent: None,
        })
    }

    /// Draw the current state and append it.
    pub fn add(&mut self, sys: &RodSystem, p: &Params, tc: f64) -> Result<()> {
        // Fixed extent over the run, taken from the first frame drawn.
        let ext = *self.extent.get_or_insert_with(|| extent(sys, p));
        let rgb = draw_top_view(sys, p, tc, ext)?;
        self.add_rgb(&rgb)
    }

    /// The extent fixed by the first frame, kept in checkpoints so that a resumed run
    /// draws its frames on the same axes.
    pub fn extent(&self) -> Option<f64> {
        self.extent
    }

    /// Use `ext` for every frame (a resumed run's extent, from its checkpoint).
    pub fn set_extent(&mut self, ext: f64) {
        self.extent = Some(ext);
    }

    /// Append an already drawn frame (RGB, [`SIZE`]), such as one replayed from a
    /// checkpoint's frame cache: the GIF then comes out as if drawn in one go.
    pub fn add_rgb(&mut self, rgb: &[u8]) -> Result<()> {
        if rgb.len() != (SIZE.0 * SIZE.1 * 3) as usize {
            return Err(Error::Invalid(format!(
                "{}: gif frame of {} bytes, expected {}",
                self.path.display(),
                rgb.len(),
                SIZE.0 * SIZE.1 * 3
            )));
        }
        let rgba: Vec<u8> = rgb
            .chunks(3)
            .flat_map(|c| [c[0], c[1], c[2], 255])
            .collect();
        let img = image::RgbaImage::from_raw(SIZE.0, SIZE.1, rgba)
            .ok_or_else(|| Error::Invalid("gif frame buffer".into()))?;
        let frame = image::Frame::from_parts(img, 0, 0, image::Delay::from_numer_denom_ms(80, 1));
        if let Some(enc) = self.enc.as_mut() {
            enc.encode_frame(frame)
                .map_err(|e| Error::Invalid(format!("{}: gif: {e}", self.path.display())))?;
        }
        Ok(())
    }

    /// Flush and move the GIF into place.
    pub fn finish(mut self) -> Result<()> {
        if let Some(enc) = self.enc.take() {
            drop(enc);
        }
        std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))
    }
}

impl Drop for GifWriter {
    fn drop(&mut self) {
        if self.enc.is_some() {
            self.enc = None;
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Half-width of the drawn square: the container, or the first frame's reach with room
/// (fixed over a run so that the worms move on still axes).
pub fn extent(sys: &RodSystem, p: &Params) -> f64 {
    p.wall_radius.unwrap_or_else(|| {
        1.3 * sys
            .x
            .iter()
            .map(|q| q.x.abs().max(q.y.abs()))
            .fold(0.0, f64::max)
            + 2.0 * p.h
    })
}

/// The top view of one frame as an RGB buffer of [`SIZE`] pixels.
pub fn draw_top_view(sys: &RodSystem, p: &Params, tc: f64, ext: f64) -> Result<Vec<u8>> {
    crate::plot::ensure_font();
    let mut buf = vec![255u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let caption = format!("t = {:.3}   T_c = {:.2}", sys.time, tc);
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, (FONT, 18))
            .margin(8)
            .build_cartesian_2d(-ext..ext, -ext..ext)
            .map_err(plot_err)?;
        if let Some(r) = p.wall_radius {
            let circle: Vec<(f64, f64)> = (0..=128)
                .map(|k| {
                    let a = k as f64 / 128.0 * std::f64::consts::TAU;
                    (r * a.cos(), r * a.sin())
                })
                .collect();
            chart
                .draw_series(std::iter::once(PathElement::new(circle, BLACK.mix(0.4))))
                .map_err(plot_err)?;
        }
        let px = (SIZE.0 as f64 / (2.0 * ext) * 2.0 * p.h).clamp(1.0, 8.0) as u32;
        for (i, rod) in sys.rods.iter().enumerate() {
            let c = worm_color(i);
            let pts: Vec<(f64, f64)> = sys.x[rod.vertices()].iter().map(|q| (q.x, q.y)).collect();
            chart
                .draw_series(std::iter::once(PathElement::new(pts, c.stroke_width(px))))
                .map_err(plot_err)?;
            let hd = sys.x[rod.v0 + rod.head];
            chart
                .draw_series(std::iter::once(Circle::new(
                    (hd.x, hd.y),
                    px + 2,
                    BLACK.filled(),
                )))
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(buf)
}
