//! What the fit-gait figures show, computed here and drawn by `crate::plot::gait`:
//! per-frame turning directions of the longest tracks, their headings against alpha t,
//! the recipe's medians against cut-off and the (gamma, R) point of every track with
//! its interval.

use super::likelihood::LikelihoodFit;
use super::report::{cutoff_scan, max_rel_change, ROBUST_RANGE};
use super::tracks::TrackSet;
use super::{median, paper, Estimate, FitOptions, TrackFit};

/// Per segment: x, y, smoothed theta and whether the head turns left, frame by frame.
pub type SegmentDirections = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<bool>);

/// Which estimate a figure quotes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Likelihood,
    Paper,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Likelihood => "likelihood",
            Method::Paper => "paper recipe",
        }
    }
}

/// The estimate figures quote for a track: the likelihood's when there is one, else
/// the paper recipe's.
pub fn quoted(f: &TrackFit) -> Option<(&Estimate, Method)> {
    f.likelihood
        .as_ref()
        .map(|l| (&l.0, Method::Likelihood))
        .or_else(|| f.paper.as_ref().map(|p| (&p.0, Method::Paper)))
}

/// Per-frame turning direction of a track: the likelihood posterior when available
/// (P(left) > 1/2), else the sign of the paper's smoothed theta'. Returns, per used
/// segment, (x, y, theta, left?) at each frame with a theta.
pub fn directions(
    set: &TrackSet,
    f: &TrackFit,
    opts: &FitOptions,
    cutoff: f64,
) -> Vec<SegmentDirections> {
    let Some(track) = set.tracks.iter().find(|t| t.id == f.track_id) else {
        return Vec::new();
    };
    let segs: Vec<_> = track
        .segments
        .iter()
        .filter(|s| s.len() >= opts.min_frames)
        .collect();
    let mut out = Vec::new();
    for (k, s) in segs.iter().enumerate() {
        let Some(sm) = paper::smooth_segment(s, set.dt, cutoff, opts.filter) else {
            continue;
        };
        // theta[i] belongs to frame i + 1.
        let n = sm.theta.len();
        let mut left = Vec::with_capacity(n);
        for i in 0..n {
            let frame = i + 1;
            let l = match &f.likelihood {
                Some((_, lf)) if lf.state_prob.get(k).is_some_and(|p| !p.is_empty()) => {
                    let p = &lf.state_prob[k];
                    let j = ((frame as f64 / lf.spacing as f64).round() as usize).min(p.len() - 1);
                    p[j] > 0.5
                }
                _ => sm
                    .omega
                    .get(i.min(sm.omega.len().saturating_sub(1)))
                    .is_some_and(|w| *w > 0.0),
            };
            left.push(l);
        }
        out.push((
            s.x[1..1 + n].to_vec(),
            s.y[1..1 + n].to_vec(),
            sm.theta,
            left,
        ));
    }
    out
}

/// Tracks to show in the per-track figures: the longest fitted ones, at most `k`.
pub fn shown(fits: &[TrackFit], k: usize) -> Vec<&TrackFit> {
    let mut v: Vec<&TrackFit> = fits
        .iter()
        .filter(|f| f.paper.is_some() || f.likelihood.is_some())
        .collect();
    v.sort_by(|a, b| b.n_spots.cmp(&a.n_spots).then(a.track_id.cmp(&b.track_id)));
    v.truncate(k);
    v
}

/// How many tracks the per-track figures show.
pub const SHOWN_TRACKS: usize = 6;

/// One panel of `tracks.png`.
#[derive(Debug, Clone)]
pub struct TrackPanel {
    pub track_id: i64,
    /// gamma and the estimate it comes from.
    pub gamma: Option<(f64, Method)>,
    pub segments: Vec<SegmentDirections>,
}

/// The panels of `tracks.png`: the [`SHOWN_TRACKS`] longest fitted tracks, and how
/// many fitted tracks there are.
pub fn track_panels(
    set: &TrackSet,
    fits: &[TrackFit],
    opts: &FitOptions,
) -> (Vec<TrackPanel>, usize) {
    let cutoff = opts.cutoff.unwrap_or_else(|| super::default_cutoff(set.dt));
    let fitted = fits
        .iter()
        .filter(|f| f.paper.is_some() || f.likelihood.is_some())
        .count();
    let panels = shown(fits, SHOWN_TRACKS)
        .into_iter()
        .map(|f| TrackPanel {
            track_id: f.track_id,
            gamma: quoted(f).and_then(|(e, m)| Some((e.gamma?, m))),
            segments: directions(set, f, opts, cutoff),
        })
        .collect();
    (panels, fitted)
}

/// One track of `theta.png`: heading from its start against alpha t, on its longest
/// segment.
#[derive(Debug, Clone)]
pub struct ThetaSeries {
    pub track_id: i64,
    /// alpha used for the time axis and the estimate it comes from.
    pub alpha: (f64, Method),
    pub gamma: Option<f64>,
    /// (alpha t, theta - theta(0)).
    pub points: Vec<(f64, f64)>,
}

pub fn theta_series(set: &TrackSet, fits: &[TrackFit], opts: &FitOptions) -> Vec<ThetaSeries> {
    let cutoff = opts.cutoff.unwrap_or_else(|| super::default_cutoff(set.dt));
    let mut out = Vec::new();
    for f in shown(fits, SHOWN_TRACKS) {
        let Some((e, m)) = quoted(f) else { continue };
        let alpha = e.alpha;
        let dirs = directions(set, f, opts, cutoff);
        if let Some((_, _, th, _)) = dirs.into_iter().max_by_key(|d| d.2.len()) {
            let t0 = th[0];
            let points = th
                .iter()
                .enumerate()
                .map(|(i, t)| (alpha * i as f64 * set.dt, t - t0))
                .collect();
            out.push(ThetaSeries {
                track_id: f.track_id,
                alpha: (alpha, m),
                gamma: e.gamma,
                points,
            });
        }
    }
    out
}

/// One panel of `cutoff.png`.
pub struct CutoffPanel {
    pub name: &'static str,
    /// (cut-off period, median over tracks).
    pub points: Vec<(f64, f64)>,
    /// The likelihood median (no cut-off), when there is one.
    pub reference: Option<f64>,
}

/// Everything `cutoff.png` shows.
pub struct CutoffFigure {
    pub cutoff: f64,
    /// The shaded range of cut-offs.
    pub range: (f64, f64),
    pub panels: [CutoffPanel; 2],
    pub note: String,
}

pub fn cutoff_figure(fits: &[TrackFit], opts: &FitOptions, dt: f64) -> CutoffFigure {
    let cutoff = opts.cutoff.unwrap_or_else(|| super::default_cutoff(dt));
    let rows = cutoff_scan(fits, cutoff, &opts.cutoff_scan);
    let has_ell = opts.ell.is_some();
    let like_g = median(
        &fits
            .iter()
            .filter_map(|f| f.likelihood.as_ref()?.0.gamma)
            .collect::<Vec<_>>(),
    );
    let like_r = median(
        &fits
            .iter()
            .filter_map(|f| {
                let e = &f.likelihood.as_ref()?.0;
                if has_ell {
                    e.loop_number
                } else {
                    Some(e.speed / e.alpha)
                }
            })
            .collect::<Vec<_>>(),
    );
    let second = |r: &super::report::ScanRow| {
        if has_ell {
            r.median_loop_number
        } else {
            r.median_loop_size
        }
    };
    let vg = max_rel_change(&rows, |r| r.median_gamma);
    let vr = max_rel_change(&rows, second);
    let pct = |v: Option<f64>| {
        v.map(|v| format!("{:.0} %", 100.0 * v))
            .unwrap_or("-".into())
    };
    let note = format!(
        "Over the shaded 3x range the recipe's median gamma changes by up to {}, {} by up to {}. Large changes mean noise below the cut-off: theta' then changes sign spuriously and lambda follows the cut-off.",
        pct(vg),
        if has_ell { "R" } else { "v / alpha" },
        pct(vr)
    );
    let pts = |get: &dyn Fn(&super::report::ScanRow) -> Option<f64>| -> Vec<(f64, f64)> {
        rows.iter()
            .filter_map(|r| Some((r.cutoff, get(r)?)))
            .collect()
    };
    CutoffFigure {
        cutoff,
        range: (cutoff * ROBUST_RANGE.0, cutoff * ROBUST_RANGE.1),
        panels: [
            CutoffPanel {
                name: "chirality number gamma",
                points: pts(&|r| r.median_gamma),
                reference: like_g,
            },
            CutoffPanel {
                name: if has_ell {
                    "loop number R = v / (alpha l)"
                } else {
                    "loop size v / alpha (mm)"
                },
                points: pts(&second),
                reference: like_r,
            },
        ],
        note,
    }
}

/// A track's (gamma, R) with 95 % intervals when the method gives them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitPoint {
    pub gamma: f64,
    pub y: f64,
    pub gamma_ci: Option<(f64, f64)>,
    pub y_ci: Option<(f64, f64)>,
}

/// Everything `scatter.png` shows.
pub struct ScatterData {
    pub likelihood: Vec<GaitPoint>,
    pub paper: Vec<GaitPoint>,
    /// Pooled fits of groups (`fit-gait --group-by`), with the group's name.
    pub groups: Vec<(String, GaitPoint)>,
    /// Vertical axis: R (with l) or the loop size v / alpha in mm.
    pub y_label: &'static str,
}

/// The 95 % interval of R = v / (alpha l) from the likelihood's relative standard
/// errors of alpha and v (log scale), as in gait.json's `loop_number_ci`.
pub fn loop_number_ci(e: &Estimate, l: &LikelihoodFit) -> Option<(f64, f64)> {
    let (r, sa, sv) = (e.loop_number?, l.rel_se_alpha?, l.rel_se_speed?);
    let s = (sa * sa + sv * sv).sqrt();
    Some((r * (-1.96 * s).exp(), r * (1.96 * s).exp()))
}

/// The (gamma, R or v / alpha) point of each pooled group fit, with its intervals.
pub fn group_points(
    groups: &[crate::gait::GroupFit],
    opts: &FitOptions,
) -> Vec<(String, GaitPoint)> {
    groups
        .iter()
        .filter_map(|g| {
            let (e, l) = g.likelihood.as_ref()?;
            let (sa, sv) = (l.rel_se_alpha, l.rel_se_speed);
            let (y, y_ci) = if opts.ell.is_some() {
                (e.loop_number?, loop_number_ci(e, l))
            } else {
                let y = e.speed / e.alpha;
                let ci = sa.zip(sv).map(|(sa, sv)| {
                    let s = (sa * sa + sv * sv).sqrt();
                    (y * (-1.96 * s).exp(), y * (1.96 * s).exp())
                });
                (y, ci)
            };
            let p = GaitPoint {
                gamma: e.gamma?,
                y,
                gamma_ci: l.gamma_ci,
                y_ci,
            };
            (p.gamma.is_finite() && p.y.is_finite() && p.gamma > 0.0 && p.y > 0.0)
                .then(|| (g.group.clone(), p))
        })
        .collect()
}

pub fn scatter_data(fits: &[TrackFit], opts: &FitOptions) -> ScatterData {
    let has_ell = opts.ell.is_some();
    let y_of = |e: &Estimate| {
        if has_ell {
            e.loop_number
        } else {
            Some(e.speed / e.alpha)
        }
    };
    let ok = |p: &GaitPoint| p.gamma.is_finite() && p.y.is_finite() && p.gamma > 0.0 && p.y > 0.0;
    let likelihood = fits
        .iter()
        .filter_map(|f| {
            let (e, l) = f.likelihood.as_ref()?;
            let y_ci = if has_ell {
                loop_number_ci(e, l)
            } else {
                // v / alpha: the same log-scale combination of the two errors.
                let (sa, sv) = (l.rel_se_alpha?, l.rel_se_speed?);
                let s = (sa * sa + sv * sv).sqrt();
                let y = e.speed / e.alpha;
                Some((y * (-1.96 * s).exp(), y * (1.96 * s).exp()))
            };
            Some(GaitPoint {
                gamma: e.gamma?,
                y: y_of(e)?,
                gamma_ci: l.gamma_ci,
                y_ci,
            })
        })
        .filter(ok)
        .collect();
    let paper = fits
        .iter()
        .filter_map(|f| {
            let e = &f.paper.as_ref()?.0;
            Some(GaitPoint {
                gamma: e.gamma?,
                y: y_of(e)?,
                gamma_ci: None,
                y_ci: None,
            })
        })
        .filter(ok)
        .collect();
    ScatterData {
        likelihood,
        paper,
        groups: Vec::new(),
        y_label: if has_ell {
            "loop number R = v / (alpha l)"
        } else {
            "loop size v / alpha (mm)"
        },
    }
}
