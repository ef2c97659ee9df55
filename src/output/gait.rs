//! The files of `fit-gait`: `gait.json` ([`GaitReport`]), `gait.csv` and, with the
//! `plot` feature, `tracks.png`, `theta.png`, `cutoff.png` and `scatter.png` (data
//! from [`crate::gait::figure_data`], drawn by `crate::plot::gait`).

use crate::error::Result;
use crate::gait::report::{GaitReport, GroupReport, Grouping};
use crate::gait::tracks::TrackSet;
use crate::gait::{Estimate, FitOptions, GroupFit, TrackFit};
use std::path::Path;

/// Write gait.json, gait.csv and (with `plot`) the figures into `dir`; returns the report.
pub fn write_report(
    dir: &Path,
    set: &TrackSet,
    fits: &[TrackFit],
    opts: &FitOptions,
) -> Result<GaitReport> {
    write_report_grouped(dir, set, fits, opts, &Grouping::default())
}

/// [`write_report`] with pooled fits: `groups` in gait.json, `group` on each track,
/// group rows in gait.csv and the groups' points on scatter.png.
pub fn write_report_grouped(
    dir: &Path,
    set: &TrackSet,
    fits: &[TrackFit],
    opts: &FitOptions,
    grouping: &Grouping,
) -> Result<GaitReport> {
    crate::io::ensure_dir(dir)?;
    let mut report = GaitReport::new(set, fits, opts);
    for (i, t) in report.tracks.iter_mut().enumerate() {
        t.group = grouping.track_groups.get(i).cloned().flatten();
        t.file = grouping.track_files.get(i).cloned().flatten();
    }
    report.groups = grouping.groups.iter().map(GroupReport::new).collect();
    crate::io::report::write_report(&dir.join("gait.json"), &report)?;
    write_csv_grouped(
        &dir.join("gait.csv"),
        fits,
        &grouping.groups,
        &grouping.track_groups,
    )?;
    #[cfg(feature = "plot")]
    write_figures_grouped(
        dir,
        set,
        fits,
        &grouping.groups,
        &grouping.track_files,
        opts,
    )?;
    Ok(report)
}

#[cfg(feature = "plot")]
/// Draw `tracks.png`, `theta.png`, `cutoff.png` (with the paper recipe and a scan) and
/// `scatter.png` into `dir` ([`crate::plot::gait`], data from
/// [`crate::gait::figure_data`]).
pub fn write_figures(
    dir: &Path,
    set: &TrackSet,
    fits: &[TrackFit],
    opts: &FitOptions,
) -> Result<()> {
    write_figures_grouped(dir, set, fits, &[], &[], opts)
}

#[cfg(feature = "plot")]
/// [`write_figures`] with the pooled fits of `groups` on `scatter.png`, and tracks
/// named by `files` (each track's file when several were read) in the track figures.
pub(crate) fn write_figures_grouped(
    dir: &Path,
    set: &TrackSet,
    fits: &[TrackFit],
    groups: &[GroupFit],
    files: &[Option<String>],
    opts: &FitOptions,
) -> Result<()> {
    use crate::gait::figure_data as fd;
    let (panels, fitted) = fd::track_panels(set, fits, files, opts);
    crate::plot::gait::tracks(&dir.join("tracks.png"), &panels, fitted)?;
    crate::plot::gait::theta(
        &dir.join("theta.png"),
        &fd::theta_series(set, fits, files, opts),
    )?;
    if opts.methods.paper && !opts.cutoff_scan.is_empty() {
        crate::plot::gait::cutoff(
            &dir.join("cutoff.png"),
            &fd::cutoff_figure(fits, opts, set.dt),
        )?;
    }
    let mut scatter = fd::scatter_data(fits, opts);
    scatter.groups = fd::group_points(groups, opts);
    crate::plot::gait::scatter(&dir.join("scatter.png"), &scatter)
}

/// `gait.csv`: one row per track and method.
pub fn write_csv(path: &Path, fits: &[TrackFit]) -> Result<()> {
    write_csv_grouped(path, fits, &[], &[])
}

/// `gait.csv` with pooled fits: when there are groups, a last column `group` (the
/// track's group) and one row per group with method `pooled`, an empty `track_id`, the
/// group's spots and fitted time (s) as `n_spots` and `duration`, and its verdict's
/// reason in `warnings`. Without groups the file is as [`write_csv`] writes it.
pub(crate) fn write_csv_grouped(
    path: &Path,
    fits: &[TrackFit],
    groups: &[GroupFit],
    track_groups: &[Option<String>],
) -> Result<()> {
    let grouped = !groups.is_empty();
    crate::io::write_atomic(path, |w| {
        write!(w, "track_id,method,n_spots,duration,alpha,alpha_lo,alpha_hi,lambda,lambda_lo,lambda_hi,speed,speed_lo,speed_hi,gamma,gamma_lo,gamma_hi,loop_number,warnings")?;
        writeln!(w, "{}", if grouped { ",group" } else { "" })?;
        let o = |v: Option<f64>| {
            v.filter(|x| x.is_finite())
                .map(|x| format!("{x:.6}"))
                .unwrap_or_default()
        };
        let lo = |c: Option<(f64, f64)>| o(c.map(|c| c.0));
        let hi = |c: Option<(f64, f64)>| o(c.map(|c| c.1));
        let quote = |s: &str| format!("\"{}\"", s.replace('"', "'"));
        let like_cols = |e: &Estimate, l: &crate::gait::likelihood::LikelihoodFit| {
            format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                o(Some(e.alpha)),
                lo(l.alpha_ci),
                hi(l.alpha_ci),
                o(Some(e.lambda)),
                lo(l.lambda_ci),
                hi(l.lambda_ci),
                o(Some(e.speed)),
                lo(l.speed_ci),
                hi(l.speed_ci),
                o(e.gamma),
                lo(l.gamma_ci),
                hi(l.gamma_ci),
                o(e.loop_number),
            )
        };
        for (i, f) in fits.iter().enumerate() {
            let warn = f.warnings.join("; ").replace('"', "'");
            let g = if grouped {
                format!(
                    ",{}",
                    quote(
                        track_groups
                            .get(i)
                            .cloned()
                            .flatten()
                            .as_deref()
                            .unwrap_or("")
                    )
                )
            } else {
                String::new()
            };
            if let Some((e, _)) = &f.paper {
                writeln!(
                    w,
                    "{},paper,{},{},{},,,{},,,{},,,{},,,{},\"{}\"{g}",
                    f.track_id,
                    f.n_spots,
                    f.duration,
                    o(Some(e.alpha)),
                    o(Some(e.lambda)),
                    o(Some(e.speed)),
                    o(e.gamma),
                    o(e.loop_number),
                    warn
                )?;
            }
            if let Some((e, l)) = &f.likelihood {
                writeln!(
                    w,
                    "{},likelihood,{},{},{},\"{}\"{g}",
                    f.track_id,
                    f.n_spots,
                    f.duration,
                    like_cols(e, l),
                    warn
                )?;
            }
            if f.paper.is_none() && f.likelihood.is_none() {
                writeln!(
                    w,
                    "{},none,{},{},,,,,,,,,,,,,,\"{}\"{g}",
                    f.track_id, f.n_spots, f.duration, warn
                )?;
            }
        }
        for g in groups {
            let time = g
                .verdict
                .numbers
                .iter()
                .find(|(k, _)| k == "fitted_time_s")
                .map(|p| p.1);
            let cols = match &g.likelihood {
                Some((e, l)) => like_cols(e, l),
                None => ",,,,,,,,,,,,".into(),
            };
            writeln!(
                w,
                ",pooled,{},{},{cols},{},{}",
                g.n_spots,
                o(time),
                quote(g.verdict.reason.as_deref().unwrap_or("")),
                quote(&g.group)
            )?;
        }
        Ok(())
    })
}
