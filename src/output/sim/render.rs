//! Animated top view of a run (`run.gif`).
//!
//! Each saved frame is drawn by [`crate::plot::sim::top_view_frame`] into an RGB
//! buffer (worms coloured by worm, heads marked, container circle, time and T_c in the
//! caption) and appended to a GIF that is streamed to a temporary file and renamed
//! into place only when complete. Drawing ([`draw_top_view`]) is apart from encoding
//! ([`GifWriter`]) so that a run with checkpoints can keep its drawn frames and a
//! resumed run replay them.

use crate::error::{Error, Result};
use crate::sim::params::Params;
use crate::sim::rod::RodSystem;
use crate::tangle::Tangle;
use image::codecs::gif::{GifEncoder, Repeat};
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
    pub(crate) fn create(path: &Path) -> Result<Self> {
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

    /// The extent fixed by the first frame, kept in checkpoints so that a resumed run
    /// draws its frames on the same axes.
    pub(crate) fn extent(&self) -> Option<f64> {
        self.extent
    }

    /// Use `ext` for every frame (a resumed run's extent, from its checkpoint).
    pub(crate) fn set_extent(&mut self, ext: f64) {
        self.extent = Some(ext);
    }

    /// Append an already drawn frame (RGB, [`SIZE`]), such as one replayed from a
    /// checkpoint's frame cache: the GIF then comes out as if drawn in one go.
    pub(crate) fn add_rgb(&mut self, rgb: &[u8]) -> Result<()> {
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
    pub(crate) fn finish(mut self) -> Result<()> {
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
pub(crate) fn extent(sys: &RodSystem, p: &Params) -> f64 {
    p.wall_radius.unwrap_or_else(|| {
        1.3 * sys
            .x
            .iter()
            .map(|q| q.x.abs().max(q.y.abs()))
            .fold(0.0, f64::max)
            + 2.0 * p.h
    })
}

/// Head vertex (index within its worm) of every rod, in worm order.
pub(crate) fn heads(sys: &RodSystem) -> Vec<usize> {
    sys.rods.iter().map(|r| r.head).collect()
}

/// The floor, wall and worm radius of a run's scene.
pub(crate) fn container(p: &Params) -> crate::plot::sim::Container {
    crate::plot::sim::Container {
        floor: p.floor,
        wall_radius: p.wall_radius,
        h: p.h,
    }
}

/// The top view of one frame (`tangle`, the state of `sys`) as an RGB buffer of
/// [`SIZE`] pixels, on the square `-ext..ext`.
pub fn draw_top_view(
    tangle: &Tangle,
    sys: &RodSystem,
    p: &Params,
    tc: f64,
    ext: f64,
) -> Result<Vec<u8>> {
    let heads = heads(sys);
    let frame = crate::plot::sim::Frame {
        tangle,
        heads: &heads,
        title: format!(
            "t = {:.3} {}   T_c = {:.2}",
            sys.time,
            crate::plot::sim::time_unit(&tangle.units().to_string()),
            tc
        ),
    };
    crate::plot::sim::top_view_frame(&frame, &container(p), ext, SIZE)
}
