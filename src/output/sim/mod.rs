//! The files of a simulation run, written by observers of the runner
//! ([`crate::sim::run`]), one per output:
//!
//! - `contact_link.csv` ([`ContactCsv`]);
//! - `frames/frame_NNNN.vtp`, `.json` and `frames.pvd` ([`FrameFiles`]);
//! - `final.json`, or `last_good.json` after a blow-up ([`FinalState`]);
//! - with the `plot` feature, `snapshot_start.png`, `snapshot_end.png`,
//!   `contact_link.png` (`images::Snapshots`) and `run.gif` (`images::Gif`);
//! - the progress bar ([`Progress`]).
//!
//! [`run_to_dir`] and [`continue_run`] are the runner with these writers attached,
//! as `simulate` and `ensemble` use it; the runner itself writes only what it needs to
//! resume exactly (`checkpoint/state.json`) and the `summary.json` that marks a
//! complete run. Every file is written atomically (temporary name, then rename).

#[cfg(feature = "plot")]
pub mod images;
#[cfg(feature = "plot")]
pub mod render;

use crate::error::Result;
use crate::sim::observe::{
    remove_if_present, restore, Flow, FrameView, Observer, RunEnd, RunStart,
};
use crate::sim::params::Params;
use crate::sim::rod::RodSystem;
use crate::sim::run::{self, Checkpoint, ContactRow, RunConfig, RunStatus, Summary};
use crate::sim::scene::SeedReport;
use std::path::{Path, PathBuf};

/// Which outputs a run writes, and where.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out: PathBuf,
    /// Write `checkpoint/state.json` every N steps (and at the end); `None` on a
    /// resume keeps the interval of the checkpoint resumed from.
    pub checkpoint_every: Option<u64>,
    /// PNG snapshots, T_c plot and GIF (needs the `plot` feature).
    pub images: bool,
    /// VTK and JSON frames.
    pub frame_files: bool,
    pub progress: bool,
}

impl RunOptions {
    fn config(&self) -> RunConfig {
        RunConfig {
            out: self.out.clone(),
            checkpoint_every: self.checkpoint_every,
        }
    }
}

/// The writers `opts` asks for, in the order their outputs are listed in
/// `summary.json`.
pub(crate) fn writers(opts: &RunOptions) -> Result<Vec<Box<dyn Observer>>> {
    let mut w: Vec<Box<dyn Observer>> = vec![Box::new(ContactCsv)];
    if opts.frame_files {
        w.push(Box::<FrameFiles>::default());
    }
    w.push(Box::<FinalState>::default());
    if opts.images {
        #[cfg(feature = "plot")]
        {
            w.push(Box::<images::Snapshots>::default());
            w.push(Box::<images::Gif>::default());
        }
        #[cfg(not(feature = "plot"))]
        return Err(crate::error::Error::Invalid(
            "images were asked for, but this tanglekit was built without the `plot` feature; pass --no-images (images = false in a plan, images=False in Python), or build with the default features".into(),
        ));
    }
    if opts.progress {
        w.push(Box::<Progress>::default());
    }
    Ok(w)
}

fn with_writers<T>(
    opts: &RunOptions,
    observers: &mut [&mut dyn Observer],
    f: impl FnOnce(&RunConfig, &mut [&mut dyn Observer]) -> Result<T>,
) -> Result<T> {
    let mut builtin = writers(opts)?;
    let mut all: Vec<&mut dyn Observer> = builtin
        .iter_mut()
        .map(|b| b.as_mut() as &mut dyn Observer)
        .chain(observers.iter_mut().map(|o| &mut **o as &mut dyn Observer))
        .collect();
    f(&opts.config(), &mut all)
}

/// Simulate a scene already built (see [`crate::sim::scene::from_tangle`]) and write
/// every output `opts` asks for; `observers` see the run after the writers.
pub fn run_to_dir(
    sys: RodSystem,
    params: &Params,
    seed_report: Option<&SeedReport>,
    units: &str,
    opts: &RunOptions,
    observers: &mut [&mut dyn Observer],
) -> Result<Summary> {
    with_writers(opts, observers, |cfg, all| {
        run::start(sys, params, seed_report, units, cfg, all)
    })
}

/// Continue (or extend) a run from a checkpoint with the writers of `opts`.
pub fn continue_run(
    ck: Checkpoint,
    opts: &RunOptions,
    observers: &mut [&mut dyn Observer],
) -> Result<Summary> {
    with_writers(opts, observers, |cfg, all| run::resume(ck, cfg, all))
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
pub(crate) fn write_contact_csv(path: &Path, rows: &[ContactRow]) -> Result<()> {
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

pub(crate) fn frame_name(k: usize) -> String {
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
            "resume into the directory that holds the earlier frames, or pass --no-frame-files (frame_files = false in a plan)",
        )
    }
    fn frame(&mut self, f: &FrameView) -> Result<Flow> {
        let n = frame_name(f.index);
        crate::io::vtk::write_vtp(&self.dir.join(format!("{n}.vtp")), f.tangle, &[])?;
        crate::io::save_tangle(f.tangle, &self.dir.join(format!("{n}.json")))?;
        Ok(Flow::Continue)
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
        RunStatus::Finished | RunStatus::Stopped => "final.json",
        RunStatus::Diverged { .. } => "last_good.json",
    }
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
#[derive(Default)]
pub struct Progress {
    bar: Option<crate::util::Progress>,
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
