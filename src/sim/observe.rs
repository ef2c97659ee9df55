//! Observers of a simulation run (PyElastica's callbacks): everything a run writes,
//! kept apart from the stepping in [`super::run`].
//!
//! The runner owns the loop and calls, in order, [`Observer::start`] once (with the
//! checkpoint it resumes from, if any), [`Observer::frame`] at every saved frame,
//! [`Observer::after_step`] after every step (once the step's frame and checkpoint are
//! written) and [`Observer::finish`] once with the final state. A resumed run must
//! leave the same files as an uninterrupted one, so each observer that writes
//! per-frame files also restores, in `start`, what the interrupted run wrote before its
//! checkpoint: copied from the checkpoint's directory when the run continues
//! elsewhere, checked in place otherwise. State an observer cannot rebuild from its
//! files goes into the checkpoint through [`Observer::state`].
//!
//! Built-in observers, one per output: [`ContactCsv`] (`contact_link.csv`),
//! [`FrameFiles`] (`frames/frame_NNNN.vtp`, `.json`, `frames.pvd`), [`FinalState`]
//! (`final.json` or `last_good.json`), [`Snapshots`] (`snapshot_start.png`,
//! `snapshot_end.png`, `contact_link.png`), [`Gif`] (`run.gif`) and [`Progress`]. Every
//! file is written atomically (temporary name, then rename).

use super::params::Params;
use super::render::{self, GifWriter};
use super::rod::RodSystem;
use super::run::{Checkpoint, ContactRow, RunStatus};
use crate::error::{Error, Result};
use crate::tangle::Tangle;
use std::path::{Path, PathBuf};

/// The run as it starts (fresh or resumed).
pub struct RunStart<'a> {
    pub out: &'a Path,
    pub params: &'a Params,
    /// Steps of every frame of the run, the frame index being the position.
    pub schedule: &'a [u64],
    /// Frames saved before this start (empty for a fresh run): `rows[k]` is frame `k`.
    pub rows: &'a [ContactRow],
    /// The state the run starts from.
    pub sys: &'a RodSystem,
    /// The checkpoint resumed from, and the directory it was read from.
    pub resume: Option<(&'a Path, &'a Checkpoint)>,
    /// Whether this run writes checkpoints (observers then keep what a resume needs).
    pub checkpointing: bool,
}

impl RunStart<'_> {
    /// Directory of the checkpoint resumed from when it is not the output directory:
    /// the earlier outputs must then be copied over.
    pub fn copy_from(&self) -> Option<&Path> {
        let (from, _) = self.resume?;
        if same_dir(from, self.out) {
            None
        } else {
            Some(from)
        }
    }
}

/// A saved frame.
pub struct FrameView<'a> {
    /// Position in the frame schedule (the NNNN of `frame_NNNN`).
    pub index: usize,
    pub sys: &'a RodSystem,
    pub params: &'a Params,
    pub tangle: &'a Tangle,
    pub contact: ContactRow,
}

/// The run as it ends.
pub struct RunEnd<'a> {
    pub out: &'a Path,
    /// The final state; on a blow-up, the last good one.
    pub sys: &'a RodSystem,
    pub params: &'a Params,
    pub tangle: &'a Tangle,
    /// Every saved frame of the run, resumed parts included.
    pub rows: &'a [ContactRow],
    pub status: &'a RunStatus,
    /// Contact radius of `rows` (h_eff).
    pub contact_radius: f64,
}

/// Something that looks at a run. Every method has a do-nothing default.
pub trait Observer {
    /// Key of this observer's entry in the checkpoint ([`Observer::state`]).
    fn name(&self) -> &str {
        ""
    }
    fn start(&mut self, _run: &RunStart) -> Result<()> {
        Ok(())
    }
    fn frame(&mut self, _f: &FrameView) -> Result<()> {
        Ok(())
    }
    fn after_step(&mut self, _sys: &RodSystem) -> Result<()> {
        Ok(())
    }
    /// What a resumed run needs and cannot read back from the files, saved in every
    /// checkpoint under [`Observer::name`].
    fn state(&self) -> Option<serde_json::Value> {
        None
    }
    /// Files and folders this observer leaves in the output directory (listed in
    /// `summary.json`).
    fn outputs(&self, _status: &RunStatus) -> Vec<String> {
        Vec::new()
    }
    fn finish(&mut self, _end: &RunEnd) -> Result<()> {
        Ok(())
    }
}

/// Whether two paths name the same directory (an in-place resume).
pub fn same_dir(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

/// Copy `name` (relative) from directory `from` into `out`, atomically. A missing
/// source is an error naming it: the resumed outputs would be incomplete without it.
pub fn copy_output(from: &Path, out: &Path, name: &str, fix: &str) -> Result<()> {
    let src = from.join(name);
    if !src.is_file() {
        return Err(Error::bad_input(
            &src,
            "resume",
            "an output written before the checkpoint is missing, so the resumed outputs would be incomplete",
            fix,
        ));
    }
    let bytes = crate::io::read_bytes(&src)?;
    crate::io::write_bytes_atomic(&out.join(name), &bytes)
}

/// Fail when an in-place resume finds an earlier output gone.
fn require_output(out: &Path, name: &str, fix: &str) -> Result<()> {
    let p = out.join(name);
    if p.is_file() {
        Ok(())
    } else {
        Err(Error::bad_input(
            &p,
            "resume",
            "an output written before the checkpoint is missing, so the resumed outputs would be incomplete",
            fix,
        ))
    }
}

/// Restore `names` of an earlier part of the run: copied from the checkpoint's
/// directory, or checked in place.
fn restore(run: &RunStart, names: &[String], fix: &str) -> Result<()> {
    for n in names {
        match run.copy_from() {
            Some(from) => copy_output(from, run.out, n, fix)?,
            None => require_output(run.out, n, fix)?,
        }
    }
    Ok(())
}

/// `contact_link.csv`: one row per saved frame, `step,time,total_contact_link_per_worm,mean_degree`.
/// The rows travel in the checkpoint, so nothing needs restoring.
#[derive(Default)]
pub struct ContactCsv;

impl Observer for ContactCsv {
    fn outputs(&self, _: &RunStatus) -> Vec<String> {
        vec!["contact_link.csv".into()]
    }
    fn finish(&mut self, end: &RunEnd) -> Result<()> {
        write_contact_csv(&end.out.join("contact_link.csv"), end.rows)
    }
}

/// Write `contact_link.csv` (shortest round-trip floats).
pub fn write_contact_csv(path: &Path, rows: &[ContactRow]) -> Result<()> {
    crate::io::write_atomic(path, |w| {
        writeln!(w, "step,time,total_contact_link_per_worm,mean_degree")?;
        for r in rows {
            writeln!(
                w,
                "{},{},{},{}",
                r.step, r.time, r.total_contact_link_per_worm, r.mean_degree
            )?;
        }
        Ok(())
    })
}

/// `frames/frame_NNNN.vtp` and `.json` at every saved frame, and `frames.pvd` (the
/// ParaView time series) at the end, listing every frame of the run.
#[derive(Default)]
pub struct FrameFiles {
    dir: PathBuf,
}

fn frame_name(k: usize) -> String {
    format!("frame_{k:04}")
}

impl Observer for FrameFiles {
    fn start(&mut self, run: &RunStart) -> Result<()> {
        self.dir = run.out.join("frames");
        crate::io::ensure_dir(&self.dir)?;
        let names: Vec<String> = (0..run.rows.len())
            .flat_map(|k| {
                let n = frame_name(k);
                [format!("frames/{n}.vtp"), format!("frames/{n}.json")]
            })
            .collect();
        restore(
            run,
            &names,
            "resume into the directory that holds the earlier frames, or pass --no-frame-files",
        )
    }
    fn frame(&mut self, f: &FrameView) -> Result<()> {
        let n = frame_name(f.index);
        crate::io::vtk::write_vtp(&self.dir.join(format!("{n}.vtp")), f.tangle, &[])?;
        crate::io::save_tangle(f.tangle, &self.dir.join(format!("{n}.json")))
    }
    fn outputs(&self, _: &RunStatus) -> Vec<String> {
        vec!["frames.pvd".into(), "frames/".into()]
    }
    fn finish(&mut self, end: &RunEnd) -> Result<()> {
        let files: Vec<(f64, String)> = end
            .rows
            .iter()
            .enumerate()
            .map(|(k, r)| (r.time, format!("frames/{}.vtp", frame_name(k))))
            .collect();
        let list: Vec<(f64, &str)> = files.iter().map(|(t, f)| (*t, f.as_str())).collect();
        crate::io::vtk::write_pvd(&end.out.join("frames.pvd"), &list)
    }
}

/// `final.json` at the end of a finished run; `last_good.json` (the last good frame)
/// after a blow-up. An extended run in the same directory removes the earlier end
/// state once it steps past it, and the end file that does not apply at the end, so
/// that no stale end state is left behind.
#[derive(Default)]
pub struct FinalState {
    out: PathBuf,
    stepped: bool,
}

const END_FILES: [&str; 2] = ["final.json", "last_good.json"];

impl Observer for FinalState {
    fn start(&mut self, run: &RunStart) -> Result<()> {
        self.out = run.out.to_path_buf();
        Ok(())
    }
    fn after_step(&mut self, _sys: &RodSystem) -> Result<()> {
        if !self.stepped {
            self.stepped = true;
            for n in END_FILES {
                remove_if_present(&self.out.join(n))?;
            }
        }
        Ok(())
    }
    fn outputs(&self, status: &RunStatus) -> Vec<String> {
        vec![end_file(status).into()]
    }
    fn finish(&mut self, end: &RunEnd) -> Result<()> {
        let file = end_file(end.status);
        crate::io::save_tangle(end.tangle, &end.out.join(file))?;
        for n in END_FILES.into_iter().filter(|&n| n != file) {
            remove_if_present(&end.out.join(n))?;
        }
        Ok(())
    }
}

fn end_file(status: &RunStatus) -> &'static str {
    match status {
        RunStatus::Finished => "final.json",
        RunStatus::Diverged { .. } => "last_good.json",
    }
}

/// Remove a file if it exists, naming it when that fails.
pub fn remove_if_present(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(path, e)),
        _ => Ok(()),
    }
}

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
            "resume into the directory of the interrupted run, or pass --no-images",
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
    fn frame(&mut self, f: &FrameView) -> Result<()> {
        if f.index != 0 {
            return Ok(());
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
        Ok(())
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
                "resume with --no-images (the interrupted run drew no GIF frames to continue from)";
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
    fn frame(&mut self, f: &FrameView) -> Result<()> {
        let Some(w) = self.writer.as_mut() else {
            return Ok(());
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
        w.add_rgb(&rgb)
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

/// A progress bar on stderr (hidden when stderr is not a terminal).
#[derive(Default)]
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
}

impl Observer for Progress {
    fn start(&mut self, run: &RunStart) -> Result<()> {
        let left = run.params.steps.saturating_sub(run.sys.step);
        self.bar = Some(crate::util::progress(left, "simulate"));
        Ok(())
    }
    fn after_step(&mut self, _sys: &RodSystem) -> Result<()> {
        if let Some(b) = &self.bar {
            b.inc(1);
        }
        Ok(())
    }
    fn finish(&mut self, _end: &RunEnd) -> Result<()> {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
        Ok(())
    }
}
