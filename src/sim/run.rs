//! Running a simulation to an output directory: the frame schedule, observers,
//! checkpoints and every output file.
//!
//! The loop is explicit: `Stepper::step` advances the state; at every saved frame
//! the observers see it. Built-in outputs (all written atomically):
//!
//! - `contact_link.csv`: `step,time,total_contact_link_per_worm,mean_degree` at the
//!   contact radius h_eff = `heff_link` h (the supplement measures simulated tangles at
//!   h_eff), from [`crate::topology::pair_table`] / [`crate::topology::contact_summary`];
//! - `frames/frame_NNNN.vtp` with `frames.pvd` (ParaView), `frames/frame_NNNN.json`
//!   (tangle JSON), `final.json`;
//! - `snapshot_start.png`, `snapshot_end.png` (top and side views), `contact_link.png`
//!   (T_c(t)), `run.gif` (top view, one GIF frame per saved frame);
//! - `summary.json`: steps, vertices, wall time, vertex-steps per second, final T_c,
//!   every parameter, the seeding report and stepper statistics;
//! - with `checkpoint_every`, `checkpoint/state.json`: the complete state (exact
//!   shortest round-trip floats) from which `resume` continues bit for bit.
//!
//! On a blow-up the last good frame is kept as `last_good.json` (and as a checkpoint),
//! the outputs so far are written, and the error is returned.

use super::activity::Activity;
use super::integrator::Stepper;
use super::params::Params;
use super::rod::{Rod, RodSystem};
use super::scene::{self, SeedReport};
use crate::error::{Error, Result};
use crate::tangle::{Tangle, P3};
use serde::{Deserialize, Serialize};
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

/// Something that looks at every saved frame.
pub trait Observer {
    fn frame(&mut self, index: usize, sys: &RodSystem, params: &Params) -> Result<()>;
}

/// Options of [`run_to_dir`].
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out: PathBuf,
    pub checkpoint_every: Option<u64>,
    /// PNG snapshots, T_c plot and GIF.
    pub images: bool,
    /// VTK and JSON frames.
    pub frame_files: bool,
    pub progress: bool,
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
    pub rows: Vec<ContactRow>,
    pub frame_times: Vec<(f64, String)>,
    pub seed_report: serde_json::Value,
    pub wall_seconds: f64,
    pub units: String,
}

fn a3(v: &[P3]) -> Vec<[f64; 3]> {
    v.iter().map(|p| [p.x, p.y, p.z]).collect()
}
fn p3(v: &[[f64; 3]]) -> Vec<P3> {
    v.iter().map(|a| P3::new(a[0], a[1], a[2])).collect()
}

/// The `format` of every checkpoint this version writes and reads.
const CHECKPOINT_FORMAT: &str = "tanglekit-sim-checkpoint-1";

impl Checkpoint {
    /// The full state of `sys` and `act`, with the run's bookkeeping.
    #[allow(clippy::too_many_arguments)]
    fn capture(
        sys: &RodSystem,
        act: &Activity,
        params: Params,
        seed_report: serde_json::Value,
        units: String,
        rows: Vec<ContactRow>,
        frame_times: Vec<(f64, String)>,
        wall_seconds: f64,
    ) -> Checkpoint {
        Checkpoint {
            format: CHECKPOINT_FORMAT.into(),
            params,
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
            rows,
            frame_times,
            seed_report,
            wall_seconds,
            units,
        }
    }

    pub fn system(&self) -> RodSystem {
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
    pub fn from_rest(sys: &RodSystem, p: &Params) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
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

/// Result of a run.
#[derive(Debug, Clone, Serialize)]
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
    pub seeding: serde_json::Value,
    pub outputs: Vec<String>,
}

fn frame_steps(steps: u64, frames: u64) -> Vec<u64> {
    let f = frames.max(1);
    let mut out: Vec<u64> = (0..=f)
        .map(|k| (k as u128 * steps as u128 / f as u128) as u64)
        .collect();
    out.dedup();
    out
}

/// Simulate a scene already built (see [`scene::from_tangle`]) and write every output.
pub fn run_to_dir(
    sys: RodSystem,
    params: &Params,
    seed_report: Option<&SeedReport>,
    units: &str,
    opts: &RunOptions,
    observers: &mut [&mut dyn Observer],
) -> Result<Summary> {
    let act = Activity::new(&sys, params.seed);
    let seed_report = seed_report
        .map(|r| serde_json::to_value(r).unwrap_or_default())
        .unwrap_or_default();
    let mut ck = Checkpoint::capture(
        &sys,
        &act,
        params.clone(),
        seed_report,
        units.into(),
        Vec::new(),
        Vec::new(),
        0.0,
    );
    ck.step = 0;
    continue_run(ck, opts, observers)
}

/// Read a checkpoint written by a run with `checkpoint_every`.
pub fn read_checkpoint(dir: &Path) -> Result<Checkpoint> {
    let path = dir.join("checkpoint").join("state.json");
    let bytes = crate::io::read_bytes(&path)?;
    let ck: Checkpoint = serde_json::from_slice(&bytes).map_err(|e| {
        Error::bad_input(
            &path,
            format!("line {}", e.line()),
            e.to_string(),
            "resume from a directory written by `simulate --checkpoint-every`",
        )
    })?;
    if ck.format != CHECKPOINT_FORMAT {
        return Err(Error::bad_input(
            &path,
            "format",
            format!("unknown checkpoint format '{}'", ck.format),
            "resume with the tanglekit version that wrote it",
        ));
    }
    Ok(ck)
}

fn write_checkpoint(
    dir: &Path,
    sys: &RodSystem,
    act: &Activity,
    base: &Checkpoint,
    rows: &[ContactRow],
    frames: &[(f64, String)],
    wall: f64,
) -> Result<()> {
    let d = dir.join("checkpoint");
    crate::io::ensure_dir(&d)?;
    let ck = Checkpoint::capture(
        sys,
        act,
        base.params.clone(),
        base.seed_report.clone(),
        base.units.clone(),
        rows.to_vec(),
        frames.to_vec(),
        wall,
    );
    crate::io::write_json(&d.join("state.json"), &ck)
}

fn write_contact_csv(path: &Path, rows: &[ContactRow]) -> Result<()> {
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

/// Continue (or start) a run from a checkpoint.
pub fn continue_run(
    ck: Checkpoint,
    opts: &RunOptions,
    observers: &mut [&mut dyn Observer],
) -> Result<Summary> {
    let p = ck.params.clone();
    let out = &opts.out;
    crate::io::ensure_dir(out)?;
    let frames_dir = out.join("frames");
    if opts.frame_files {
        crate::io::ensure_dir(&frames_dir)?;
    }
    let mut sys = ck.system();
    let mut act = ck.activity.clone();
    let mut stepper = Stepper::new(&sys, &p)?;
    stepper.rebuild_contacts_next();
    let mut rows = ck.rows.clone();
    let mut frame_files = ck.frame_times.clone();
    let resumed_from = ck.step;
    let r_contact = p.heff_link * p.h;
    let schedule = frame_steps(p.steps, p.frames);
    let mut gif = if opts.images {
        Some(super::render::GifWriter::create(&out.join("run.gif"))?)
    } else {
        None
    };
    let t0 = std::time::Instant::now();
    let wall_before = ck.wall_seconds;
    let mut timed_steps: u64 = 0;
    let mut step_seconds = 0.0;
    let save_frame = |k: usize,
                      sys: &RodSystem,
                      rows: &mut Vec<ContactRow>,
                      frame_files: &mut Vec<(f64, String)>,
                      gif: &mut Option<super::render::GifWriter>|
     -> Result<()> {
        let tangle = scene::to_tangle(sys, &p, &ck.units);
        let (tc, deg) = contact_link_at(&tangle, r_contact)?;
        rows.retain(|r| r.step != sys.step);
        rows.push(ContactRow {
            step: sys.step,
            time: sys.time,
            total_contact_link_per_worm: tc,
            mean_degree: deg,
        });
        if opts.frame_files {
            let name = format!("frame_{k:04}");
            crate::io::vtk::write_vtp(&frames_dir.join(format!("{name}.vtp")), &tangle, &[])?;
            crate::io::save_tangle(&tangle, &frames_dir.join(format!("{name}.json")))?;
            frame_files.retain(|f| f.1 != format!("frames/{name}.vtp"));
            frame_files.push((sys.time, format!("frames/{name}.vtp")));
        }
        if let Some(g) = gif.as_mut() {
            g.add(sys, &p, tc)?;
        }
        Ok(())
    };
    let first_frame = schedule
        .iter()
        .position(|&s| s >= sys.step)
        .unwrap_or(schedule.len());
    if resumed_from == 0 {
        save_frame(0, &sys, &mut rows, &mut frame_files, &mut gif)?;
        for o in observers.iter_mut() {
            o.frame(0, &sys, &p)?;
        }
        if opts.images {
            crate::plot::figures::tangle_views(
                &out.join("snapshot_start.png"),
                &format!("start (t = 0, {} worms)", sys.rods.len()),
                &scene::to_tangle(&sys, &p, &ck.units),
                &crate::plot::figures::Coloring::ByWorm,
            )?;
        }
    }
    let pb = if opts.progress {
        crate::util::progress(p.steps - sys.step.min(p.steps), "simulate")
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut last_good = sys.clone();
    let mut last_good_act = act.clone();
    let mut next = first_frame.max(if resumed_from == 0 { 1 } else { 0 });
    let mut failure: Option<Error> = None;
    while sys.step < p.steps {
        let ts = std::time::Instant::now();
        if let Err(e) = stepper.step(&mut sys, &mut act) {
            failure = Some(e);
            break;
        }
        step_seconds += ts.elapsed().as_secs_f64();
        timed_steps += 1;
        pb.inc(1);
        if next < schedule.len() && sys.step == schedule[next] {
            save_frame(next, &sys, &mut rows, &mut frame_files, &mut gif)?;
            for o in observers.iter_mut() {
                o.frame(next, &sys, &p)?;
            }
            last_good = sys.clone();
            last_good_act = act.clone();
            next += 1;
        }
        if let Some(every) = opts.checkpoint_every {
            if every > 0 && sys.step % every == 0 {
                stepper.rebuild_contacts_next();
                write_checkpoint(
                    out,
                    &sys,
                    &act,
                    &ck,
                    &rows,
                    &frame_files,
                    wall_before + t0.elapsed().as_secs_f64(),
                )?;
            }
        }
    }
    pb.finish_and_clear();
    let wall = wall_before + t0.elapsed().as_secs_f64();
    let final_sys = if failure.is_some() { &last_good } else { &sys };
    let final_tangle = scene::to_tangle(final_sys, &p, &ck.units);
    let mut outputs = vec!["contact_link.csv".to_string(), "summary.json".into()];
    write_contact_csv(&out.join("contact_link.csv"), &rows)?;
    if opts.frame_files && !frame_files.is_empty() {
        let list: Vec<(f64, &str)> = frame_files.iter().map(|(t, f)| (*t, f.as_str())).collect();
        crate::io::vtk::write_pvd(&out.join("frames.pvd"), &list)?;
        outputs.push("frames.pvd".into());
        outputs.push("frames/".into());
    }
    if failure.is_some() {
        crate::io::save_tangle(&final_tangle, &out.join("last_good.json"))?;
        outputs.push("last_good.json".into());
    } else {
        crate::io::save_tangle(&final_tangle, &out.join("final.json"))?;
        outputs.push("final.json".into());
    }
    if opts.images {
        crate::plot::figures::tangle_views(
            &out.join("snapshot_end.png"),
            &format!("t = {:.4} (step {})", final_sys.time, final_sys.step),
            &final_tangle,
            &crate::plot::figures::Coloring::ByWorm,
        )?;
        let series: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| (r.time, r.total_contact_link_per_worm))
            .collect();
        crate::plot::line_chart(
            &out.join("contact_link.png"),
            &format!(
                "total contact link per worm at r = h_eff = {:.3}",
                r_contact
            ),
            "time",
            "T_c",
            &[("T_c".to_string(), series)],
        )?;
        outputs.extend(
            [
                "snapshot_start.png",
                "snapshot_end.png",
                "contact_link.png",
                "run.gif",
            ]
            .map(String::from),
        );
        if let Some(g) = gif.take() {
            g.finish()?;
        }
    }
    let steps_done = final_sys.step;
    let (tc0, tcf, degf) = (
        rows.first()
            .map(|r| r.total_contact_link_per_worm)
            .unwrap_or(0.0),
        rows.last()
            .map(|r| r.total_contact_link_per_worm)
            .unwrap_or(0.0),
        rows.last().map(|r| r.mean_degree).unwrap_or(0.0),
    );
    let summary = Summary {
        steps: steps_done,
        vertices: sys.n_vertices(),
        worms: sys.rods.len(),
        wall_seconds: wall,
        vertex_steps_per_second: if step_seconds > 0.0 {
            timed_steps as f64 * sys.n_vertices() as f64 / step_seconds
        } else {
            0.0
        },
        initial_total_contact_link_per_worm: tc0,
        final_total_contact_link_per_worm: tcf,
        final_mean_degree: degf,
        contact_radius: r_contact,
        simulated_time: final_sys.time,
        mean_substeps: if stepper.stats.steps > 0 {
            stepper.stats.substeps as f64 / stepper.stats.steps as f64
        } else {
            0.0
        },
        max_substeps: stepper.stats.max_substeps,
        contact_list_builds: stepper.stats.list_builds,
        max_overlap_seen: stepper.stats.max_p_seen,
        threads: rayon::current_num_threads(),
        resumed_from_step: resumed_from,
        parameters: p.clone(),
        seeding: ck.seed_report.clone(),
        outputs,
    };
    crate::io::write_json(&out.join("summary.json"), &summary)?;
    if let Some(e) = failure {
        write_checkpoint(
            out,
            &last_good,
            &last_good_act,
            &ck,
            &rows,
            &frame_files,
            wall,
        )?;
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
