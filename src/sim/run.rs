//! Running a simulation: the frame schedule, the loop, checkpoints and resume.
//!
//! The runner owns the loop: `Stepper::step` advances the state; at every saved frame
//! it measures T_c and hands the frame to the observers ([`super::observe`]), any of
//! which may end the run there ([`Flow::Stop`]); at every `checkpoint_every` steps it
//! writes a checkpoint, and at the end it hands the final state to the observers and
//! writes `summary.json` last, so that a `summary.json` means the run's outputs are
//! complete. The runner itself writes only the checkpoint and the summary (what an
//! exact resume and a complete run need); every other file is written by observers
//! in `crate::output::sim`, which [`start`] and [`resume`] take like any other. With
//! those writers attached (`crate::output::sim::run_to_dir`) a run leaves (all
//! written atomically):
//!
//! - `contact_link.csv`: `step,time,total_contact_link_per_worm,mean_degree` at the
//!   contact radius h_eff = `heff_link` h (the supplement measures simulated tangles at
//!   h_eff), from [`crate::topology::pair_table`] / [`crate::topology::contact_summary`];
//! - `frames/frame_NNNN.vtp` with `frames.pvd` (ParaView), `frames/frame_NNNN.json`
//!   (tangle JSON), `final.json`;
//! - `snapshot_start.png`, `snapshot_end.png` (top and side views), `contact_link.png`
//!   (T_c(t)), `run.gif` (top view, one GIF frame per saved frame);
//! - `summary.json`: steps, vertices, wall time, vertex-steps per second, final T_c,
//!   every parameter, the seeding report, stepper statistics and `status`
//!   (`finished`, `stopped` by an observer, or `diverged` with the step and the last
//!   good frame);
//! - with `checkpoint_every`, `checkpoint/state.json` every N steps and at the end: the
//!   complete state (exact shortest round-trip floats), the frame schedule, the rows
//!   of `contact_link.csv` so far, the statistics and what the observers need, from
//!   which a resumed run continues bit for bit and leaves the same files as an
//!   uninterrupted one (into the same directory or another; the earlier frames are
//!   copied). A finished run can be extended ([`Checkpoint::extend_to`]).
//!
//! On a blow-up the last good frame is kept as `last_good.json` (and as a checkpoint),
//! the outputs so far are written, and the error is returned.

use super::activity::Activity;
use super::integrator::Stepper;
use super::observe::{self, FrameView, RunEnd, RunStart};
pub use super::observe::{Flow, Observer};
use super::params::Params;
use super::rod::{Rod, RodSystem};
use super::scene::{self, SeedReport};
use crate::error::{Error, Result};
use crate::tangle::{Tangle, P3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One row of `contact_link.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactRow {
    pub step: u64,
    pub time: f64,
    pub total_contact_link_per_worm: f64,
    pub mean_degree: f64,
}

/// Total contact link per worm and mean degree of `tangle` at tube radius `r`.
pub fn contact_link_at(tangle: &Tangle, r: f64) -> Result<(f64, f64)> {
    let table =
        crate::topology::pair_table(tangle, r, crate::topology::PairTableOptions::default())?;
    let s = crate::topology::contact_summary(&table, r)?;
    Ok((s.total_contact_link_per_worm, s.mean_degree))
}

/// Where a run keeps its checkpoint and summary, and how often it checkpoints.
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub out: PathBuf,
    /// Write `checkpoint/state.json` every N steps (and at the end); `None` on a
    /// resume keeps the interval of the checkpoint resumed from.
    pub checkpoint_every: Option<u64>,
}

/// Everything needed to continue a run exactly.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    pub format: String,
    pub params: Params,
    pub rods: Vec<Rod>,
    pub x: Vec<[f64; 3]>,
    pub v: Vec<[f64; 3]>,
    pub theta: Vec<f64>,
    pub omega: Vec<f64>,
    pub u_ref: Vec<[f64; 3]>,
    pub t_ref: Vec<[f64; 3]>,
    pub ref_twist: Vec<f64>,
    pub rest_len: Vec<f64>,
    pub step: u64,
    pub activity: Activity,
    /// Every saved frame so far: `rows[k]` is frame `k`, all at or before `step`.
    pub rows: Vec<ContactRow>,
    /// Steps of every frame of the run (empty in format 1: from `params`).
    #[serde(default)]
    pub schedule: Vec<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint_every: Option<u64>,
    /// Stepper statistics accumulated up to `step`, so that `summary.json` of a
    /// resumed run counts the whole run.
    #[serde(default)]
    pub stats: RunStats,
    /// (step, energy) of the stepper's blow-up check, so that a resumed run stops
    /// where the original would (absent in format 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy_ref: Option<(u64, f64)>,
    /// What the observers need to continue ([`Observer::state`]), by name.
    #[serde(default)]
    pub observers: BTreeMap<String, serde_json::Value>,
    pub seed_report: serde_json::Value,
    pub wall_seconds: f64,
    pub units: String,
    /// The directory this checkpoint was read from ([`read_checkpoint`]): a run
    /// resumed into another directory copies the earlier outputs from there.
    #[serde(skip)]
    pub source: Option<PathBuf>,
}

/// Stepper statistics of a run, carried across checkpoints.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RunStats {
    pub steps: u64,
    pub substeps: u64,
    pub max_substeps: u32,
    pub list_builds: u64,
    pub max_overlap_seen: f64,
    /// Steps timed and their wall time (the only non-deterministic entry).
    pub timed_steps: u64,
    pub step_seconds: f64,
}

fn a3(v: &[P3]) -> Vec<[f64; 3]> {
    v.iter().map(|p| [p.x, p.y, p.z]).collect()
}
fn p3(v: &[[f64; 3]]) -> Vec<P3> {
    v.iter().map(|a| P3::new(a[0], a[1], a[2])).collect()
}

/// The `format` of every checkpoint this version writes. Format 1 (no schedule, no
/// statistics) is still read.
const CHECKPOINT_FORMAT: &str = "tanglekit-sim-checkpoint-2";
const CHECKPOINT_FORMATS_READ: [&str; 2] = ["tanglekit-sim-checkpoint-1", CHECKPOINT_FORMAT];

impl Checkpoint {
    /// The full state of `sys` and `act`; the run's bookkeeping is that of `base`
    /// (the caller fills in rows, statistics and timing).
    fn capture(sys: &RodSystem, act: &Activity, base: &Checkpoint) -> Checkpoint {
        Checkpoint {
            format: CHECKPOINT_FORMAT.into(),
            params: base.params.clone(),
            rods: sys.rods.clone(),
            x: a3(&sys.x),
            v: a3(&sys.v),
            theta: sys.theta.clone(),
            omega: sys.omega.clone(),
            u_ref: a3(&sys.u_ref),
            t_ref: a3(&sys.t_ref),
            ref_twist: sys.ref_twist.clone(),
            rest_len: sys.rest_len.clone(),
            step: sys.step,
            activity: act.clone(),
            rows: base.rows.clone(),
            schedule: base.schedule.clone(),
            checkpoint_every: base.checkpoint_every,
            stats: base.stats,
            energy_ref: base.energy_ref,
            observers: base.observers.clone(),
            seed_report: base.seed_report.clone(),
            wall_seconds: base.wall_seconds,
            units: base.units.clone(),
            source: None,
        }
    }

    /// The frame schedule, computed from the parameters when the checkpoint has none.
    pub(crate) fn schedule(&self) -> Vec<u64> {
        if self.schedule.is_empty() {
            frame_steps(self.params.steps, self.params.frames)
        } else {
            self.schedule.clone()
        }
    }

    /// Set the run's length to `steps` in total. Frames already planned up to the
    /// old end are kept, so that an extended run keeps every frame it had (names
    /// included); the extension gets frames at the run's mean frame spacing, so that
    /// extending a 200-step, 2-frame run to 300 steps plans the frames of a
    /// 300-step, 3-frame run. `params.frames` becomes the new count.
    pub fn extend_to(&mut self, steps: u64) -> Result<()> {
        if steps == 0 {
            return Err(zero_steps());
        }
        if steps < self.step {
            return Err(Error::Invalid(format!(
                "the checkpoint is at step {}, past steps = {steps}; give at least {} steps (the total, not the steps to add)",
                self.step, self.step
            )));
        }
        let mut sched = self.schedule();
        let end = sched.last().copied().unwrap_or(0);
        if steps > end {
            let tail = steps - end;
            let n = if end == 0 {
                self.params.frames
            } else {
                let per = (sched.len() - 1) as f64 / end as f64;
                ((tail as f64 * per).round() as u64).max(1)
            };
            sched.extend(frame_steps(tail, n).into_iter().skip(1).map(|s| s + end));
            self.params.frames = (sched.len() - 1) as u64;
        } else if steps < end {
            sched.retain(|&s| s <= steps);
            if sched.last() != Some(&steps) {
                sched.push(steps);
            }
            self.params.frames = (sched.len() - 1) as u64;
        }
        self.params.steps = steps;
        self.schedule = sched;
        Ok(())
    }

    pub(crate) fn system(&self) -> RodSystem {
        let worms: Vec<(usize, Vec<P3>)> = self
            .rods
            .iter()
            .map(|r| (r.worm_id, p3(&self.x[r.v0..r.v0 + r.n])))
            .collect();
        let mut sys = RodSystem::with_params(&worms, &self.params);
        sys.rods = self.rods.clone();
        sys.v = p3(&self.v);
        sys.theta = self.theta.clone();
        sys.omega = self.omega.clone();
        sys.u_ref = p3(&self.u_ref);
        sys.t_ref = p3(&self.t_ref);
        sys.ref_twist = self.ref_twist.clone();
        sys.rest_len = self.rest_len.clone();
        // Masses and Voronoi lengths follow from the rest lengths.
        let fresh = RodSystem::from_rest(&sys, &self.params);
        sys.voronoi = fresh.0;
        sys.mass = fresh.1;
        sys.edge_inertia = fresh.2;
        sys.step = self.step;
        sys.time = self.step as f64 * self.params.dt;
        sys
    }
}

impl RodSystem {
    /// Voronoi lengths, masses and edge inertias from the rest lengths.
    pub(crate) fn from_rest(sys: &RodSystem, p: &Params) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut vor = vec![0.0; sys.n_vertices()];
        for rod in &sys.rods {
            for k in 0..rod.n - 1 {
                let l = sys.rest_len[rod.e0 + k];
                vor[rod.v0 + k] += 0.5 * l;
                vor[rod.v0 + k + 1] += 0.5 * l;
            }
        }
        let mass = vor.iter().map(|l| p.rho * p.area() * l).collect();
        let ei = sys
            .rest_len
            .iter()
            .map(|l| p.rho * p.inertia_j() * l)
            .collect();
        (vor, mass, ei)
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum RunStatus {
    Finished,
    /// An observer ended the run early ([`Flow::Stop`]) at a saved frame.
    Stopped,
    Diverged(Divergence),
}

/// Where a run blew up and what was kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Divergence {
    /// The step that failed (the `step N` of the error).
    pub diverged_at_step: u64,
    /// Step of the state kept as `last_good.json`.
    pub last_good_step: u64,
    /// Its frame index, when it is a saved frame (it is unless the run resumed from a
    /// checkpoint between frames and failed before the next one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_good_frame: Option<usize>,
    pub last_good_file: String,
    pub error: String,
}

/// Result of a run, and its `summary.json` (written last: a run directory with one is
/// complete). Read back by `ensemble merge` through [`read_summary`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub steps: u64,
    pub vertices: usize,
    pub worms: usize,
    pub wall_seconds: f64,
    pub vertex_steps_per_second: f64,
    pub initial_total_contact_link_per_worm: f64,
    pub final_total_contact_link_per_worm: f64,
    pub final_mean_degree: f64,
    pub contact_radius: f64,
    pub simulated_time: f64,
    pub mean_substeps: f64,
    pub max_substeps: u32,
    pub contact_list_builds: u64,
    pub max_overlap_seen: f64,
    pub threads: usize,
    pub resumed_from_step: u64,
    pub parameters: Params,
    /// How the start tangle was fitted into the simulation (absent for a scene not
    /// seeded from a tangle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeding: Option<SeedReport>,
    pub outputs: Vec<String>,
    /// `finished`, `stopped` (by an observer) or `diverged`.
    pub status: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub divergence: Option<Divergence>,
}

impl crate::io::report::Report for Summary {
    const SCHEMA: &'static str = "tanglekit.simulate";
    const VERSION: u64 = 1;
    const WRITTEN_BY: &'static str = "tanglekit simulate";
}

/// Read the `summary.json` of a run, checking its schema and version.
pub fn read_summary(path: &Path) -> Result<Summary> {
    crate::io::report::read_report(path)
}

fn frame_steps(steps: u64, frames: u64) -> Vec<u64> {
    let f = frames.max(1);
    let mut out: Vec<u64> = (0..=f)
        .map(|k| (k as u128 * steps as u128 / f as u128) as u64)
        .collect();
    out.dedup();
    out
}

fn zero_steps() -> Error {
    Error::Invalid(
        "steps = 0: a run needs at least one step; give steps >= 1 (--steps or the params file)"
            .into(),
    )
}

/// Simulate a scene already built (see [`scene::from_tangle`]), handing every saved
/// frame to `observers` (which write whatever files the caller wants).
pub fn start(
    sys: RodSystem,
    params: &Params,
    seed_report: Option<&SeedReport>,
    units: &str,
    opts: &RunConfig,
    observers: &mut [&mut dyn Observer],
) -> Result<Summary> {
    let act = Activity::new(&sys, params.seed);
    let base = Checkpoint {
        format: CHECKPOINT_FORMAT.into(),
        params: params.clone(),
        rods: Vec::new(),
        x: Vec::new(),
        v: Vec::new(),
        theta: Vec::new(),
        omega: Vec::new(),
        u_ref: Vec::new(),
        t_ref: Vec::new(),
        ref_twist: Vec::new(),
        rest_len: Vec::new(),
        step: 0,
        activity: act.clone(),
        rows: Vec::new(),
        schedule: Vec::new(),
        checkpoint_every: None,
        stats: RunStats::default(),
        energy_ref: None,
        observers: BTreeMap::new(),
        seed_report: seed_report
            .map(|r| serde_json::to_value(r).unwrap_or_default())
            .unwrap_or_default(),
        wall_seconds: 0.0,
        units: units.into(),
        source: None,
    };
    let mut ck = Checkpoint::capture(&sys, &act, &base);
    ck.step = 0;
    resume(ck, opts, observers)
}

/// Read the checkpoint a run with `checkpoint_every` left in `dir`.
pub fn read_checkpoint(dir: &Path) -> Result<Checkpoint> {
    let path = dir.join("checkpoint").join("state.json");
    if !path.is_file() {
        let problem = if dir.is_dir() {
            "no checkpoint to resume from: the run was started without --checkpoint-every, or stopped before its first checkpoint"
        } else {
            "no checkpoint to resume from: the directory does not exist"
        };
        return Err(Error::bad_input(
            &path,
            "resume",
            problem,
            "resume from the output directory of a run with --checkpoint-every N, or start the run again with --from-tangle",
        ));
    }
    let bytes = crate::io::read_bytes(&path)?;
    let mut ck: Checkpoint = serde_json::from_slice(&bytes).map_err(|e| {
        Error::bad_input(
            &path,
            format!("line {}", e.line()),
            e.to_string(),
            "resume from a directory written by `simulate --checkpoint-every`",
        )
    })?;
    if !CHECKPOINT_FORMATS_READ.contains(&ck.format.as_str()) {
        return Err(Error::bad_input(
            &path,
            "format",
            format!("unknown checkpoint format '{}'", ck.format),
            "resume with the tanglekit version that wrote it",
        ));
    }
    ck.source = Some(dir.to_path_buf());
    Ok(ck)
}

/// Remove temporary files (`.NAME.partial-PID`) that a killed run left behind, so
/// that nothing half-written lingers beside the complete outputs.
fn remove_partials(out: &Path) -> Result<()> {
    for d in [
        out.to_path_buf(),
        out.join("frames"),
        out.join("checkpoint"),
        out.join("checkpoint").join("gif"),
    ] {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') && name.contains(".partial-") {
                observe::remove_if_present(&e.path())?;
            }
        }
    }
    Ok(())
}

/// Continue (or start) a run from a checkpoint. `ck.params.steps` may have been
/// raised to extend the run ([`Checkpoint::extend_to`] is applied to it).
pub fn resume(
    mut ck: Checkpoint,
    opts: &RunConfig,
    observers: &mut [&mut dyn Observer],
) -> Result<Summary> {
    ck.extend_to(ck.params.steps)?;
    // Read now, so that a checkpoint whose seeding record cannot be read fails before
    // the run rather than at its summary.
    let seeding: Option<SeedReport> = match &ck.seed_report {
        serde_json::Value::Null => None,
        v => Some(serde_json::from_value(v.clone()).map_err(|e| {
            Error::Invalid(format!(
                "checkpoint at step {}: its seeding record is unreadable ({e}); resume with the tanglekit version that wrote it",
                ck.step
            ))
        })?),
    };
    let every = opts
        .checkpoint_every
        .or(ck.checkpoint_every)
        .filter(|&n| n > 0);
    ck.checkpoint_every = every;
    let p = ck.params.clone();
    let schedule = ck.schedule.clone();
    let resuming = !ck.rows.is_empty();
    if ck.rows.len() > schedule.len()
        || ck.rows.iter().zip(&schedule).any(|(r, &s)| r.step != s)
        || ck.rows.last().is_some_and(|r| r.step > ck.step)
    {
        return Err(Error::Invalid(format!(
            "checkpoint at step {}: its contact_link rows do not match its frame schedule; resume with the tanglekit version that wrote it",
            ck.step
        )));
    }
    let out = &opts.out;
    crate::io::ensure_dir(out)?;
    remove_partials(out)?;

    let mut sys = ck.system();
    let mut act = ck.activity.clone();
    let mut stepper = Stepper::new(&sys, &p)?;
    stepper.rebuild_contacts_next();
    if let Some(r) = ck.energy_ref {
        stepper.set_energy_reference(r);
    }
    // The contact list built by `Stepper::new` was already counted before the
    // checkpoint (the original run rebuilt at the next step, as this one will).
    let builds_at_start = if resuming {
        stepper.stats.list_builds
    } else {
        0
    };
    let before = ck.stats;
    let stats_now = |st: &Stepper, timed: u64, secs: f64| RunStats {
        steps: before.steps + st.stats.steps,
        substeps: before.substeps + st.stats.substeps,
        max_substeps: before.max_substeps.max(st.stats.max_substeps),
        list_builds: before.list_builds + (st.stats.list_builds - builds_at_start),
        max_overlap_seen: before.max_overlap_seen.max(st.stats.max_p_seen),
        timed_steps: before.timed_steps + timed,
        step_seconds: before.step_seconds + secs,
    };
    let resumed_from = ck.step;
    let r_contact = p.heff_link * p.h;

    let all: &mut [&mut dyn Observer] = observers;

    let source = ck.source.clone().unwrap_or_else(|| out.clone());
    {
        let start = RunStart {
            out,
            params: &p,
            schedule: &schedule,
            rows: &ck.rows,
            sys: &sys,
            resume: resuming.then_some((source.as_path(), &ck)),
            checkpointing: every.is_some(),
        };
        for o in all.iter_mut() {
            o.start(&start)?;
        }
    }
    // Until the new summary.json is written, none may claim the run complete (removed
    // only now, so that a resume refused above leaves the directory as it was).
    observe::remove_if_present(&out.join("summary.json"))?;

    let t0 = std::time::Instant::now();
    let wall_before = ck.wall_seconds;
    let mut rows = ck.rows.clone();
    let save_frame = |k: usize,
                      sys: &RodSystem,
                      rows: &mut Vec<ContactRow>,
                      all: &mut [&mut dyn Observer]|
     -> Result<bool> {
        let tangle = scene::to_tangle(sys, &p, &ck.units)?;
        let (tc, deg) = contact_link_at(&tangle, r_contact)?;
        let row = ContactRow {
            step: sys.step,
            time: sys.time,
            total_contact_link_per_worm: tc,
            mean_degree: deg,
        };
        rows.push(row);
        let view = FrameView {
            index: k,
            sys,
            params: &p,
            tangle: &tangle,
            contact: row,
        };
        // Every observer sees the frame, even after one has asked to stop.
        let mut stop = false;
        for o in all.iter_mut() {
            stop |= o.frame(&view)? == Flow::Stop;
        }
        Ok(stop)
    };
    let write_ck = |sys: &RodSystem,
                    act: &Activity,
                    energy_ref: (u64, f64),
                    rows: &[ContactRow],
                    stats: RunStats,
                    all: &[&mut dyn Observer],
                    wall: f64|
     -> Result<()> {
        let mut c = Checkpoint::capture(sys, act, &ck);
        c.rows = rows.to_vec();
        c.stats = stats;
        c.energy_ref = Some(energy_ref);
        c.wall_seconds = wall;
        c.observers = all
            .iter()
            .filter_map(|o| o.state().map(|v| (o.name().to_string(), v)))
            .collect();
        let d = out.join("checkpoint");
        crate::io::ensure_dir(&d)?;
        crate::io::write_json(&d.join("state.json"), &c)
    };

    let mut next = rows.len();
    let mut stopped = false;
    if next < schedule.len() && schedule[next] == sys.step {
        stopped = save_frame(next, &sys, &mut rows, all)?;
        next += 1;
    }
    let frame_at = |rows: &[ContactRow], step: u64| {
        rows.last()
            .filter(|r| r.step == step)
            .map(|_| rows.len() - 1)
    };
    let mut last_good = sys.clone();
    let mut last_good_act = act.clone();
    let mut last_good_eref = stepper.energy_reference();
    let mut last_good_frame = frame_at(&rows, sys.step);
    // A run resumed elsewhere needs its own checkpoint, even with no step left to do.
    let mut last_checkpoint = (resuming && observe::same_dir(&source, out)).then_some(sys.step);
    let mut timed_steps: u64 = 0;
    let mut step_seconds = 0.0;
    let mut failure: Option<(u64, Error)> = None;
    while !stopped && sys.step < p.steps {
        let at = sys.step;
        let ts = std::time::Instant::now();
        if let Err(e) = stepper.step(&mut sys, &mut act) {
            failure = Some((at, e));
            break;
        }
        step_seconds += ts.elapsed().as_secs_f64();
        timed_steps += 1;
        if next < schedule.len() && sys.step == schedule[next] {
            stopped = save_frame(next, &sys, &mut rows, all)?;
            last_good = sys.clone();
            last_good_act = act.clone();
            last_good_eref = stepper.energy_reference();
            last_good_frame = Some(next);
            next += 1;
        }
        if every.is_some_and(|n| sys.step % n == 0) {
            stepper.rebuild_contacts_next();
            write_ck(
                &sys,
                &act,
                stepper.energy_reference(),
                &rows,
                stats_now(&stepper, timed_steps, step_seconds),
                all,
                wall_before + t0.elapsed().as_secs_f64(),
            )?;
            last_checkpoint = Some(sys.step);
        }
        for o in all.iter_mut() {
            o.after_step(&sys)?;
        }
    }
    let stats = stats_now(&stepper, timed_steps, step_seconds);
    let wall = wall_before + t0.elapsed().as_secs_f64();
    let status = match &failure {
        None => {
            // A finished run ends on a checkpoint, so that it can be extended.
            if every.is_some() && last_checkpoint != Some(sys.step) {
                write_ck(
                    &sys,
                    &act,
                    stepper.energy_reference(),
                    &rows,
                    stats,
                    all,
                    wall,
                )?;
            }
            if stopped {
                RunStatus::Stopped
            } else {
                RunStatus::Finished
            }
        }
        Some((at, e)) => {
            write_ck(
                &last_good,
                &last_good_act,
                last_good_eref,
                &rows,
                stats,
                all,
                wall,
            )?;
            let e = match e {
                Error::Numerical(m) => m.clone(),
                other => other.to_string(),
            };
            RunStatus::Diverged(Divergence {
                diverged_at_step: *at,
                last_good_step: last_good.step,
                last_good_frame,
                last_good_file: "last_good.json".into(),
                error: e,
            })
        }
    };
    let final_sys = if failure.is_some() { &last_good } else { &sys };
    let final_tangle = scene::to_tangle(final_sys, &p, &ck.units)?;
    let mut outputs: Vec<String> = all.iter().flat_map(|o| o.outputs(&status)).collect();
    // Listed second, where it always was.
    outputs.insert(outputs.len().min(1), "summary.json".into());
    {
        let end = RunEnd {
            out,
            sys: final_sys,
            params: &p,
            tangle: &final_tangle,
            rows: &rows,
            status: &status,
            contact_radius: r_contact,
        };
        for o in all.iter_mut() {
            o.finish(&end)?;
        }
    }
    let (tc0, tcf, degf) = (
        rows.first()
            .map(|r| r.total_contact_link_per_worm)
            .unwrap_or(0.0),
        rows.last()
            .map(|r| r.total_contact_link_per_worm)
            .unwrap_or(0.0),
        rows.last().map(|r| r.mean_degree).unwrap_or(0.0),
    );
    let divergence = match &status {
        RunStatus::Diverged(d) => Some(d.clone()),
        RunStatus::Finished | RunStatus::Stopped => None,
    };
    let summary = Summary {
        steps: final_sys.step,
        vertices: sys.n_vertices(),
        worms: sys.rods.len(),
        wall_seconds: wall,
        vertex_steps_per_second: if stats.step_seconds > 0.0 {
            stats.timed_steps as f64 * sys.n_vertices() as f64 / stats.step_seconds
        } else {
            0.0
        },
        initial_total_contact_link_per_worm: tc0,
        final_total_contact_link_per_worm: tcf,
        final_mean_degree: degf,
        contact_radius: r_contact,
        simulated_time: final_sys.time,
        mean_substeps: if stats.steps > 0 {
            stats.substeps as f64 / stats.steps as f64
        } else {
            0.0
        },
        max_substeps: stats.max_substeps,
        contact_list_builds: stats.list_builds,
        max_overlap_seen: stats.max_overlap_seen,
        threads: rayon::current_num_threads(),
        resumed_from_step: resumed_from,
        parameters: p.clone(),
        seeding,
        outputs,
        status: match status {
            RunStatus::Finished => "finished",
            RunStatus::Stopped => "stopped",
            RunStatus::Diverged(_) => "diverged",
        }
        .into(),
        divergence,
    };
    crate::io::report::write_report(&out.join("summary.json"), &summary)?;
    if let Some((_, e)) = failure {
        let e = match e {
            Error::Numerical(m) => m,
            other => other.to_string(),
        };
        return Err(Error::Numerical(format!(
            "{e}; the last good frame (step {}) is in {}",
            last_good.step,
            out.join("last_good.json").display()
        )));
    }
    Ok(summary)
}
