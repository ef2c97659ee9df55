//! The picture outputs of a run: `snapshot_start.png`, `snapshot_end.png`,
//! `contact_link.png` ([`Snapshots`]) and `run.gif` ([`Gif`]), drawn by
//! [`crate::plot::sim`] through [`super::render`].

use super::frame_name;
use super::render::{self, GifWriter};
use crate::error::{Error, Result};
use crate::sim::observe::{restore, Flow, FrameView, Observer, RunEnd, RunStart};
use crate::sim::run::RunStatus;
use crate::tangle::Tangle;
use std::path::PathBuf;

/// `snapshot_start.png` (top and side views at frame 0), `snapshot_end.png` (the final
/// state) and `contact_link.png` (T_c over time). The start is drawn at frame 0 on its
/// own range, and redrawn at the end on the range it shares with the end state; its
/// points travel in the checkpoint so that a resumed run redraws it alike.
#[derive(Default)]
pub struct Snapshots {
    out: PathBuf,
    start: Option<(Tangle, Vec<usize>)>,
}

const SNAPSHOT_STATE: &str = "snapshots";

fn start_title(n: usize) -> String {
    format!("start (t = 0, {n} worms)")
}

impl Observer for Snapshots {
    fn name(&self) -> &str {
        SNAPSHOT_STATE
    }
    fn start(&mut self, run: &RunStart) -> Result<()> {
        self.out = run.out.to_path_buf();
        if run.rows.is_empty() {
            return Ok(());
        }
        restore(
            run,
            &["snapshot_start.png".to_string()],
            "resume into the directory of the interrupted run, or pass --no-images (images = false in a plan)",
        )?;
        if let Some((_, ck)) = run.resume {
            if let Some(v) = ck.observers.get(SNAPSHOT_STATE) {
                let points: Vec<Vec<[f64; 3]>> =
                    serde_json::from_value(v["start"].clone()).unwrap_or_default();
                let heads: Vec<usize> =
                    serde_json::from_value(v["heads"].clone()).unwrap_or_default();
                let units = v["units"].as_str().unwrap_or("sim").to_string();
                let ids: Vec<usize> = serde_json::from_value(v["ids"].clone()).unwrap_or_default();
                if !points.is_empty() && heads.len() == points.len() {
                    let worms = points
                        .into_iter()
                        .enumerate()
                        .map(|(k, w)| {
                            crate::tangle::Worm::new(
                                ids.get(k).copied().unwrap_or(k),
                                w.into_iter()
                                    .map(|p| crate::P3::new(p[0], p[1], p[2]))
                                    .collect(),
                            )
                        })
                        .collect();
                    self.start = Some((Tangle::new(worms, Some(run.params.h), units)?, heads));
                }
            }
        }
        Ok(())
    }
    fn frame(&mut self, f: &FrameView) -> Result<Flow> {
        if f.index != 0 {
            return Ok(Flow::Continue);
        }
        let heads = render::heads(f.sys);
        let frame = crate::plot::sim::Frame {
            tangle: f.tangle,
            heads: &heads,
            title: start_title(f.sys.rods.len()),
        };
        crate::plot::sim::snapshots(
            &[&self.out.join("snapshot_start.png")],
            &[frame],
            &render::container(f.params),
        )?;
        self.start = Some((f.tangle.clone(), heads));
        Ok(Flow::Continue)
    }
    fn state(&self) -> Option<serde_json::Value> {
        let (t, heads) = self.start.as_ref()?;
        let points: Vec<Vec<[f64; 3]>> = t
            .worms()
            .iter()
            .map(|w| w.points.iter().map(|p| [p.x, p.y, p.z]).collect())
            .collect();
        let ids: Vec<usize> = t.worms().iter().map(|w| w.id).collect();
        Some(serde_json::json!({
            "start": points,
            "heads": heads,
            "ids": ids,
            "units": t.units().to_string(),
        }))
    }
    fn outputs(&self, _: &RunStatus) -> Vec<String> {
        ["snapshot_start.png", "snapshot_end.png", "contact_link.png"]
            .map(String::from)
            .to_vec()
    }
    fn finish(&mut self, end: &RunEnd) -> Result<()> {
        let heads = render::heads(end.sys);
        let unit = crate::plot::sim::time_unit(&end.tangle.units().to_string());
        let end_frame = crate::plot::sim::Frame {
            tangle: end.tangle,
            heads: &heads,
            title: format!(
                "t = {} {unit} (step {})",
                crate::plot::short_number(end.sys.time),
                end.sys.step
            ),
        };
        let c = render::container(end.params);
        match &self.start {
            Some((t, h)) => {
                let start_frame = crate::plot::sim::Frame {
                    tangle: t,
                    heads: h,
                    title: start_title(t.n_worms()),
                };
                crate::plot::sim::snapshots(
                    &[
                        &end.out.join("snapshot_start.png"),
                        &end.out.join("snapshot_end.png"),
                    ],
                    &[start_frame, end_frame],
                    &c,
                )?;
            }
            None => {
                crate::plot::sim::snapshots(&[&end.out.join("snapshot_end.png")], &[end_frame], &c)?
            }
        }
        let series: Vec<(f64, f64)> = end
            .rows
            .iter()
            .map(|r| (r.time, r.total_contact_link_per_worm))
            .collect();
        crate::plot::sim::contact_link_over_time(
            &end.out.join("contact_link.png"),
            &series,
            end.contact_radius,
            end.params.h,
            &end.tangle.units().to_string(),
        )
    }
}

/// `run.gif`, one top view per saved frame. The encoder streams to a temporary file
/// that cannot be reopened after a kill, so a run with checkpoints also keeps each
/// drawn frame as `checkpoint/gif/frame_NNNN.png` (lossless: the replayed GIF is the
/// same bytes) and its drawing extent in the checkpoint; a resumed run re-encodes the
/// earlier frames from there.
#[derive(Default)]
pub struct Gif {
    writer: Option<GifWriter>,
    cache: Option<PathBuf>,
}

const GIF_STATE: &str = "gif";

fn gif_cache_name(k: usize) -> String {
    format!("checkpoint/gif/{}.png", frame_name(k))
}

impl Observer for Gif {
    fn name(&self) -> &str {
        GIF_STATE
    }
    fn start(&mut self, run: &RunStart) -> Result<()> {
        let mut w = GifWriter::create(&run.out.join("run.gif"))?;
        if run.checkpointing {
            let d = run.out.join("checkpoint").join("gif");
            crate::io::ensure_dir(&d)?;
            self.cache = Some(d);
        }
        if !run.rows.is_empty() {
            let (_, ck) = run
                .resume
                .expect("earlier frames only come from a checkpoint");
            if let Some(ext) = ck
                .observers
                .get(GIF_STATE)
                .and_then(|v| v.get("extent"))
                .and_then(|v| v.as_f64())
            {
                w.set_extent(ext);
            }
            let names: Vec<String> = (0..run.rows.len()).map(gif_cache_name).collect();
            let fix =
                "resume with --no-images (images = false in a plan): the interrupted run drew no GIF frames to continue from";
            let src = run.copy_from().unwrap_or(run.out);
            for n in &names {
                let p = src.join(n);
                if !p.is_file() {
                    return Err(Error::bad_input(
                        &p,
                        "resume",
                        "a GIF frame drawn before the checkpoint is missing, so run.gif would be incomplete",
                        fix,
                    ));
                }
                let img = image::load_from_memory(&crate::io::read_bytes(&p)?)
                    .map_err(|e| Error::bad_input(&p, "PNG", e.to_string(), fix))?
                    .to_rgb8();
                w.add_rgb(img.as_raw())?;
            }
            if self.cache.is_some() && run.copy_from().is_some() {
                restore(run, &names, fix)?;
            }
        }
        self.writer = Some(w);
        Ok(())
    }
    fn frame(&mut self, f: &FrameView) -> Result<Flow> {
        let Some(w) = self.writer.as_mut() else {
            return Ok(Flow::Continue);
        };
        let ext = w
            .extent()
            .unwrap_or_else(|| render::extent(f.sys, f.params));
        w.set_extent(ext);
        let rgb = render::draw_top_view(
            f.tangle,
            f.sys,
            f.params,
            f.contact.total_contact_link_per_worm,
            ext,
        )?;
        if let Some(d) = &self.cache {
            // Fast compression: the cache is read back by the program, not by people,
            // and lossless either way.
            use image::codecs::png::{CompressionType, FilterType, PngEncoder};
            use image::ImageEncoder;
            let mut png = Vec::new();
            PngEncoder::new_with_quality(&mut png, CompressionType::Fast, FilterType::Adaptive)
                .write_image(
                    &rgb,
                    render::SIZE.0,
                    render::SIZE.1,
                    image::ExtendedColorType::Rgb8,
                )
                .map_err(|e| Error::Invalid(format!("PNG encoding failed: {e}")))?;
            crate::io::write_bytes_atomic(&d.join(format!("{}.png", frame_name(f.index))), &png)?;
        }
        w.add_rgb(&rgb)?;
        Ok(Flow::Continue)
    }
    fn state(&self) -> Option<serde_json::Value> {
        let ext = self.writer.as_ref()?.extent()?;
        Some(serde_json::json!({ "extent": ext }))
    }
    fn outputs(&self, _: &RunStatus) -> Vec<String> {
        vec!["run.gif".into()]
    }
    fn finish(&mut self, _end: &RunEnd) -> Result<()> {
        match self.writer.take() {
            Some(w) => w.finish(),
            None => Ok(()),
        }
    }
}
