//! The files of `fit-gait`: `gait.json` ([`GaitReport`]), `gait.csv` and, with the
//! `plot` feature, `tracks.png`, `theta.png`, `cutoff.png` and `scatter.png` (data
//! from [`crate::gait::figure_data`], drawn by [`crate::plot::gait`]).

use crate::error::Result;
use crate::gait::report::{GaitReport, GroupReport, Grouping};
use crate::gait::tracks::TrackSet;
use crate::gait::{FitOptions, TrackFit};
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
    crate::gait::report::write_csv_grouped(
        &dir.join("gait.csv"),
        fits,
        &grouping.groups,
        &grouping.track_groups,
    )?;
    #[cfg(feature = "plot")]
    write_figures_grouped(dir, set, fits, &grouping.groups, opts)?;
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
    write_figures_grouped(dir, set, fits, &[], opts)
}

#[cfg(feature = "plot")]
/// [`write_figures`] with the pooled fits of `groups` on `scatter.png`.
pub fn write_figures_grouped(
    dir: &Path,
    set: &TrackSet,
    fits: &[TrackFit],
    groups: &[crate::gait::GroupFit],
    opts: &FitOptions,
) -> Result<()> {
    use crate::gait::figure_data as fd;
    let (panels, fitted) = fd::track_panels(set, fits, opts);
    crate::plot::gait::tracks(&dir.join("tracks.png"), &panels, fitted)?;
    crate::plot::gait::theta(&dir.join("theta.png"), &fd::theta_series(set, fits, opts))?;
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
