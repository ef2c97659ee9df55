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
//! [`Observer::frame`] returns a [`Flow`]: an observer that answers [`Flow::Stop`]
//! ends the run after that frame (every observer still sees it), as PyElastica's
//! callbacks and a Python `simulate(..., callback=...)` need.
//!
//! The file writers are observers too, but they live above the simulator, in
//! `crate::output::sim` (`contact_link.csv`, frames, `final.json`, snapshots, GIF,
//! progress bar): the simulator steps and hands out frames, and never draws. The
//! helpers here ([`restore`], [`copy_output`], [`remove_if_present`]) serve any
//! observer that writes per-frame files and must restore them on resume.

use super::params::Params;
use super::rod::RodSystem;
use super::run::{Checkpoint, ContactRow, RunStatus};
use crate::error::{Error, Result};
use crate::tangle::Tangle;
use std::path::Path;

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
    pub(crate) fn copy_from(&self) -> Option<&Path> {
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

/// What an observer asks of the run after seeing a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Flow {
    /// Go on stepping.
    #[default]
    Continue,
    /// End the run after this frame: it is the run's last, its summary says
    /// `stopped`, and (with checkpoints) the run can be resumed from there.
    Stop,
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
    /// Called at every saved frame; [`Flow::Stop`] ends the run after it.
    fn frame(&mut self, _f: &FrameView) -> Result<Flow> {
        Ok(Flow::Continue)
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
pub(crate) fn same_dir(a: &Path, b: &Path) -> bool {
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
pub(crate) fn require_output(out: &Path, name: &str, fix: &str) -> Result<()> {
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
pub fn restore(run: &RunStart, names: &[String], fix: &str) -> Result<()> {
    for n in names {
        match run.copy_from() {
            Some(from) => copy_output(from, run.out, n, fix)?,
            None => require_output(run.out, n, fix)?,
        }
    }
    Ok(())
}

/// Remove a file if it exists, naming it when that fails.
pub fn remove_if_present(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(path, e)),
        _ => Ok(()),
    }
}

/// Parks the run's thread forever after step N, so that a test can kill the process
/// exactly there: a deterministic stand-in for a crash at that point (the hidden
/// `--pause-after-step` of `simulate` and `ensemble run`). It says so on stderr first,
/// which is what the test waits for.
pub struct PauseAfter(pub u64);

impl Observer for PauseAfter {
    fn after_step(&mut self, sys: &RodSystem) -> Result<()> {
        if sys.step == self.0 {
            use std::io::Write;
            let mut e = std::io::stderr();
            let _ = writeln!(e, "paused after step {}", self.0);
            let _ = e.flush();
            loop {
                std::thread::park();
            }
        }
        Ok(())
    }
}
