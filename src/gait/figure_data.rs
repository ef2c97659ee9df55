//! What the fit-gait figures show, computed here and drawn by `crate::plot::gait`:
//! per-frame turning directions of the longest tracks, their headings against alpha t,
//! the recipe's medians against cut-off and the (gamma, R) point of every track with
//! its interval.

use super::likelihood::LikelihoodFit;
use super::report::{cutoff_scan, max_rel_change, ROBUST_RANGE};
use super::tracks::{Track, TrackSet};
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
///
/// `track` is the track `f` was fitted on, found by position rather than by id:
/// ids repeat when several files are read into one set.
pub fn directions(
    track: &Track,
    dt: f64,
    f: &TrackFit,
    opts: &FitOptions,
    cutoff: f64,
) -> Vec<SegmentDirections> {
    let segs: Vec<_> = track
        .segments
        .iter()
        .filter(|s| s.len() >= opts.min_frames)
        .collect();
    let mut out = Vec::new();
    for (k, s) in segs.iter().enumerate() {
        let Some(sm) = paper::smooth_segment(s, dt, cutoff, opts.filter) else {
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

/// Tracks to show in the per-track figures: the indices (into the fits, which are in
/// the track set's order) of the longest fitted ones, at most `k`.
pub fn shown(fits: &[TrackFit], k: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (0..fits.len())
        .filter(|&i| fits[i].paper.is_some() || fits[i].likelihood.is_some())
        .collect();
    v.sort_by(|&a, &b| {
        let (a, b) = (&fits[a], &fits[b]);
        b.n_spots.cmp(&a.n_spots).then(a.track_id.cmp(&b.track_id))
    });
    v.truncate(k);
    v
}

/// How a figure names track `i`: "track 7", or "a.csv track 7" when the set was read
/// from several files (`files[i]` is then the track's file), since ids repeat across
/// files.
pub fn track_label(fits: &[TrackFit], files: &[Option<String>], i: usize) -> String {
    match files.get(i).and_then(|f| f.as_deref()) {
        Some(f) => {
            let stem = std::path::Path::new(f)
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| f.to_string());
            format!("{stem} track {}", fits[i].track_id)
        }
        None => format!("track {}", fits[i].track_id),
    }
}

/// How many tracks the per-track figures show.
pub const SHOWN_TRACKS: usize = 6;

/// One panel of `tracks.png`.
#[derive(Debug, Clone)]
pub struct TrackPanel {
    pub track_id: i64,
    /// The panel's name for the track ([`track_label`]).
    pub label: String,
    /// gamma and the estimate it comes from.
    pub gamma: Option<(f64, Method)>,
    pub segments: Vec<SegmentDirections>,
}

/// The panels of `tracks.png`: the [`SHOWN_TRACKS`] longest fitted tracks, and how
/// many fitted tracks there are. `files` is the file of each track when several
/// were read (empty otherwise).
pub fn track_panels(
    set: &TrackSet,
    fits: &[TrackFit],
    files: &[Option<String>],
    opts: &FitOptions,
) -> (Vec<TrackPanel>, usize) {
    let cutoff = opts.cutoff.unwrap_or_else(|| super::default_cutoff(set.dt));
    let fitted = fits
        .iter()
        .filter(|f| f.paper.is_some() || f.likelihood.is_some())
        .count();
    let panels = shown(fits, SHOWN_TRACKS)
        .into_iter()
        .map(|i| {
            let f = &fits[i];
            TrackPanel {
                track_id: f.track_id,
                label: track_label(fits, files, i),
                gamma: quoted(f).and_then(|(e, m)| Some((e.gamma?, m))),
                segments: directions(&set.tracks[i], set.dt, f, opts, cutoff),
            }
        })
        .collect();
    (panels, fitted)
}

/// One track of `theta.png`: heading from its start against alpha t, on its longest
/// segment.
#[derive(Debug, Clone)]
pub struct ThetaSeries {
    pub track_id: i64,
    /// The legend's name for the track ([`track_label`]).
    pub label: String,
    /// alpha used for the time axis and the estimate it comes from.
    pub alpha: (f64, Method),
    pub gamma: Option<f64>,
    /// (alpha t, theta - theta(0)).
    pub points: Vec<(f64, f64)>,
}

/// `files` as in [`track_panels`].
pub fn theta_series(
    set: &TrackSet,
    fits: &[TrackFit],
    files: &[Option<String>],
    opts: &FitOptions,
) -> Vec<ThetaSeries> {
    let cutoff = opts.cutoff.unwrap_or_else(|| super::default_cutoff(set.dt));
    let mut out = Vec::new();
    for i in shown(fits, SHOWN_TRACKS) {
        let f = &fits[i];
        let Some((e, m)) = quoted(f) else { continue };
        let alpha = e.alpha;
        let dirs = directions(&set.tracks[i], set.dt, f, opts, cutoff);
        if let Some((_, _, th, _)) = dirs.into_iter().max_by_key(|d| d.2.len()) {
            let t0 = th[0];
            let points = th
                .iter()
                .enumerate()
                .map(|(i, t)| (alpha * i as f64 * set.dt, t - t0))
                .collect();
            out.push(ThetaSeries {
                track_id: f.track_id,
                label: track_label(fits, files, i),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::synth::{simulate_track, SynthParams};
    use crate::gait::tracks::{Segment, Track};
    use crate::gait::Methods;

    fn track(seed: u64, seconds: f64) -> Track {
        let p = SynthParams {
            alpha: 2.0,
            lambda: 0.5,
            speed: 1.0,
            rot_noise: 0.0,
            trans_noise: 0.0,
            pos_noise: 0.0,
            fps: 30.0,
            duration: seconds,
        };
        let s = simulate_track(&p, seed, 0);
        Track {
            id: 1,
            n_spots: s.x.len(),
            duration: seconds,
            segments: vec![Segment {
                start_frame: 0,
                x: s.x,
                y: s.y,
            }],
            warnings: Vec::new(),
            usable: true,
        }
    }

    /// Two files whose tracks share id 1: each panel must draw the track it was fitted
    /// on (looked up by id, both panels showed the first file's track) and say which
    /// file it comes from.
    #[test]
    fn panels_follow_tracks_when_ids_repeat_across_files() {
        let set = TrackSet {
            source: "a.csv, b.csv".into(),
            dt: 1.0 / 30.0,
            dt_inferred: false,
            tracks: vec![track(1, 20.0), track(2, 30.0)],
            warnings: Vec::new(),
        };
        let opts = FitOptions {
            methods: Methods {
                paper: true,
                likelihood: false,
            },
            ..Default::default()
        };
        let fits = crate::gait::fit_trackset(&set, &opts);
        let files = [Some("dir/a.csv".to_string()), Some("dir/b.csv".to_string())];
        let (panels, fitted) = track_panels(&set, &fits, &files, &opts);
        assert_eq!(fitted, 2);
        assert_eq!(panels.len(), 2);
        // Longest first: the second file's track.
        assert_eq!(panels[0].label, "b.csv track 1");
        assert_eq!(panels[1].label, "a.csv track 1");
        for (panel, t) in panels.iter().zip([&set.tracks[1], &set.tracks[0]]) {
            let x = &panel.segments[0].0;
            assert_eq!(x[..], t.segments[0].x[1..1 + x.len()]);
        }
        // One file: the label is the id alone, as before.
        let (one, _) = track_panels(&set, &fits, &[], &opts);
        assert_eq!(one[0].label, "track 1");
        let theta = theta_series(&set, &fits, &files, &opts);
        assert_eq!(theta[0].label, "b.csv track 1");
    }
}
