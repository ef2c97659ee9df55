//! The gait report: `gait.json` (per-track estimates of both methods, summaries, the
//! cut-off scan), `gait.csv` (one row per track and method) and four figures.
//!
//! `gait.json` is [`GaitReport`], which `fit-gait` writes and `phase-diagram --gaits`,
//! the CLI's summary line and the Python package read. It never holds `null`: a
//! quantity that does not exist or is not finite for a track (gamma with no observed
//! switch, R without l, an interval the information matrix cannot give) is left out
//! (an `Option` that is `None`), and its absence is explained in the track's
//! `warnings`.

use super::tracks::TrackSet;
use super::{median, quantile, Estimate, FitOptions, GroupFit, Status, TrackFit, Verdict};
use crate::error::Result;
use crate::io::report::Report;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The cut-off multipliers spanning the "3x range around the chosen one" of the
/// robustness claim: 1/sqrt(3) .. sqrt(3).
pub const ROBUST_RANGE: (f64, f64) = (0.577, 1.733);

/// The `format` tag gait.json carried before it had a `schema`; still written so that
/// scripts matching on it keep working.
pub const GAIT_FORMAT: &str = "tanglekit-gait";

/// `x` if it is a finite number: what the report holds, since JSON has no NaN.
fn finite(x: Option<f64>) -> Option<f64> {
    x.filter(|x| x.is_finite())
}

fn finite_ci(c: Option<(f64, f64)>) -> Option<[f64; 2]> {
    c.filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| [a, b])
}

/// `gait.json`: everything `fit-gait` found, with the settings it used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GaitReport {
    /// Always [`GAIT_FORMAT`].
    pub format: String,
    /// The track file, as given.
    pub source: String,
    pub units: GaitUnits,
    /// Seconds between frames, and whether it was given or inferred from the times.
    pub frame_interval: f64,
    pub frame_interval_source: String,
    /// Cut-off period of the paper's low-pass filter (s), given or the default.
    pub cutoff: f64,
    pub cutoff_source: String,
    /// The low-pass filter of the paper's recipe; absent without that method.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter: Option<FilterReport>,
    /// Tangle spacing l (mm) for R = v / (alpha l), when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ell: Option<f64>,
    pub n_tracks_read: usize,
    pub n_spots_read: usize,
    /// Warnings about the file as a whole (each track has its own).
    pub warnings: Vec<String>,
    pub tracks: Vec<TrackReport>,
    pub summary: GaitSummary,
    /// Medians over tracks of the paper's estimates at each cut-off multiplier; absent
    /// without the paper's method or with an empty scan.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cutoff_scan: Option<Vec<CutoffScanRow>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cutoff_robustness: Option<CutoffRobustness>,
    /// Pooled fits (`--group-by`): one joint likelihood fit over the tracks of each
    /// group; absent without grouping.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub groups: Vec<GroupReport>,
}

/// The verdict of one estimator on one track or group: `status` (`fitted`,
/// `model_rejected`, `too_short`, `not_moving`, `unusable`), for a rejection its kind
/// (`no_turning`, `no_switching`, `misfit`), the reason in words and the numbers
/// behind it by name (for the likelihood: alpha, lambda, speed, the turning and the
/// expected switches over the fitted time, and the goodness of fit, `ks_distance`,
/// `ks_p_value`, `pit_lag1_correlation`, `log_lr_no_turning`; see
/// [`crate::gait::likelihood::GoodnessOfFit`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerdictReport {
    /// `likelihood` or `paper`.
    pub method: String,
    pub status: Status,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rejection: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    pub numbers: std::collections::BTreeMap<String, f64>,
}

impl VerdictReport {
    fn new(method: &str, v: &Verdict) -> Self {
        VerdictReport {
            method: method.into(),
            status: v.status,
            rejection: v.rejection.map(str::to_string),
            reason: v.reason.clone(),
            numbers: v
                .numbers
                .iter()
                .filter(|(_, x)| x.is_finite())
                .cloned()
                .collect(),
        }
    }
}

/// A stretch where the head stood still, cut out before the likelihood fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StallReport {
    pub start_frame: i64,
    pub frames: usize,
    pub moved_mm: f64,
    pub expected_mm: f64,
}

/// A track left out of a pooled fit, and why (its own likelihood verdict).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExcludedTrack {
    pub track_id: i64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    pub status: Status,
    pub reason: String,
}

/// One group's pooled fit: the switching model fitted jointly to all its tracks
/// (shared alpha, lambda, v, D_R and sigma; the log-likelihood is the sum of the
/// tracks'), with 95 % intervals from the joint information.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupReport {
    /// What the tracks were grouped by: a column name, or `file`.
    pub by: String,
    /// The group's value of that column, or the file.
    pub group: String,
    /// Tracks pooled (ids as in `tracks[]`), the files they come from, their spots.
    pub track_ids: Vec<i64>,
    pub files: Vec<String>,
    pub n_tracks: usize,
    pub n_spots: usize,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub excluded: Vec<ExcludedTrack>,
    pub verdict: VerdictReport,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub likelihood: Option<LikelihoodTrackReport>,
}

impl GroupReport {
    /// (gamma, R) of the pooled fit when both are positive.
    pub fn gamma_and_loop_number(&self) -> Option<(f64, f64)> {
        let e = &self.likelihood.as_ref()?.estimate;
        Some((e.gamma?, e.loop_number?)).filter(|&(g, r)| g > 0.0 && r > 0.0)
    }

    pub fn new(g: &GroupFit) -> Self {
        GroupReport {
            by: g.by.clone(),
            group: g.group.clone(),
            track_ids: g.track_ids.clone(),
            files: g.files.clone(),
            n_tracks: g.track_ids.len(),
            n_spots: g.n_spots,
            excluded: g
                .excluded
                .iter()
                .map(|(id, file, st, why)| ExcludedTrack {
                    track_id: *id,
                    file: file.clone(),
                    status: *st,
                    reason: why.clone(),
                })
                .collect(),
            verdict: VerdictReport::new("likelihood", &g.verdict),
            likelihood: g.likelihood.as_ref().map(|(e, l)| likelihood_report(e, l)),
        }
    }
}

impl Report for GaitReport {
    const SCHEMA: &'static str = "tanglekit.gait";
    const VERSION: u64 = 1;
    const WRITTEN_BY: &'static str = "tanglekit fit-gait";
}

/// Units of the numbers in a [`GaitReport`] (fixed: tracks are converted to mm and s
/// when read).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GaitUnits {
    pub length: String,
    pub time: String,
    pub alpha: String,
    pub lambda: String,
    pub speed: String,
    pub rot_noise: String,
    pub pos_noise: String,
}

impl Default for GaitUnits {
    fn default() -> Self {
        let s = |x: &str| x.to_string();
        GaitUnits {
            length: s("mm"),
            time: s("s"),
            alpha: s("rad/s"),
            lambda: s("1/s"),
            speed: s("mm/s"),
            rot_noise: s("rad^2/s"),
            pos_noise: s("mm"),
        }
    }
}

/// The paper's low-pass filter as designed for this frame rate and cut-off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FilterReport {
    /// `fir` or `butterworth`.
    pub kind: String,
    /// FIR: pass and stop edges (Hz), order, Kaiser beta, steepness and stop-band
    /// attenuation, as MATLAB's `lowpass` designs them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pass_edge_hz: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_edge_hz: Option<f64>,
    /// FIR order N (taps - 1), or the Butterworth order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub order: Option<i64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kaiser_beta: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steepness: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopband_attenuation_db: Option<f64>,
    /// Butterworth: -6 dB frequency (Hz).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cutoff_hz: Option<f64>,
    /// Why there is no design (a cut-off above Nyquist: not filtered).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// The five gait numbers of one method on one track; each absent when undefined or
/// not finite.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EstimateReport {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// alpha / (2 pi lambda); absent when no switch was seen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f64>,
    /// R = v / (alpha l); absent without l.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loop_number: Option<f64>,
}

impl From<&Estimate> for EstimateReport {
    fn from(e: &Estimate) -> Self {
        EstimateReport {
            alpha: finite(Some(e.alpha)),
            lambda: finite(Some(e.lambda)),
            speed: finite(Some(e.speed)),
            gamma: finite(e.gamma),
            loop_number: finite(e.loop_number),
        }
    }
}

/// One track of `gait.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackReport {
    pub track_id: i64,
    pub n_spots: usize,
    /// First to last spot (s).
    pub duration: f64,
    /// Whether either method gave an estimate.
    pub fitted: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper: Option<PaperTrackReport>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub likelihood: Option<LikelihoodTrackReport>,
    pub warnings: Vec<String>,
    /// What became of the track: the likelihood's verdict when that method ran, else
    /// the paper's (see [`VerdictReport`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verdict: Option<VerdictReport>,
    /// The paper recipe's verdict, when both methods ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper_verdict: Option<VerdictReport>,
    /// Stretches where the head stood still, cut out before the likelihood fit.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stalls: Vec<StallReport>,
    /// The track's group (`--group-by`), and its file when several were given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
}

/// The paper's recipe on one track.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PaperTrackReport {
    #[serde(flatten)]
    pub estimate: EstimateReport,
    /// Mean |theta'| (rad/s), the main text's definition of alpha.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha_mean_abs: Option<f64>,
    pub n_sign_changes: usize,
    /// The cut-off period used (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cutoff: Option<f64>,
}

/// The likelihood fit on one track, with 95% intervals where the information matrix
/// gives them.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LikelihoodTrackReport {
    #[serde(flatten)]
    pub estimate: EstimateReport,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha_ci: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda_ci: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_ci: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma_ci: Option<[f64; 2]>,
    /// From the relative errors of alpha and v (R = v / (alpha l), l exact).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loop_number_ci: Option<[f64; 2]>,
    /// D_R (rad^2/s), absent when the residual variance is all localisation noise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rot_noise: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pos_noise: Option<f64>,
    /// 95 % intervals of D_R and sigma (state-space likelihood, off their floors).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rot_noise_ci: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pos_noise_ci: Option<[f64; 2]>,
    /// How the intervals were obtained: `information` (observed information),
    /// `profile` (profile likelihood, where the information was not negative
    /// definite) or `none` (no alpha, lambda or gamma interval); absent in files
    /// written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval_method: Option<String>,
    /// Why an interval is absent or not from the information.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval_note: Option<String>,
    /// Why `model` is not the one asked for (`auto` keeping the chord fit), or a
    /// caution about the state-space fit's result.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_note: Option<String>,
    /// The likelihood maximised: `chords` (heading-increment HMM) or `state_space`
    /// (positions with localisation noise); absent in files written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// Heading chords of `chord_frames` frames every `spacing_frames` frames.
    pub chord_frames: usize,
    pub spacing_frames: usize,
    pub n_increments: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_likelihood: Option<f64>,
    pub iterations: usize,
    pub converged: bool,
    /// Lag scale k of the speed regression (chords of k..4k frames), when not 1: the
    /// head moved less than the localisation noise in a few frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_lag_frames: Option<usize>,
    /// How well the fitted model describes the increments (see
    /// [`crate::gait::likelihood::GoodnessOfFit`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goodness_of_fit: Option<GoodnessOfFitReport>,
}

/// [`crate::gait::likelihood::GoodnessOfFit`] as gait.json holds it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GoodnessOfFitReport {
    pub n_increments: usize,
    pub ks_distance: f64,
    pub ks_p_value: f64,
    pub pit_lag1_correlation: f64,
    pub log_lr_no_turning: f64,
    /// A noise-free track: the variance at its floor, the distance not a misfit.
    pub noise_at_floor: bool,
    /// Share of predictive transforms outside 0.005-0.995 (1 % under the model) and its
    /// excess in binomial standard errors: the misfit criterion.
    pub tail_fraction: f64,
    pub tail_excess_z: f64,
}

/// The likelihood part of a track's or a group's report.
fn likelihood_report(
    e: &Estimate,
    l: &crate::gait::likelihood::LikelihoodFit,
) -> LikelihoodTrackReport {
    let loop_number_ci = match (e.loop_number, l.rel_se_alpha, l.rel_se_speed) {
        (Some(r), Some(sa), Some(sv)) => {
            let s = (sa * sa + sv * sv).sqrt();
            finite_ci(Some((r * (-1.96 * s).exp(), r * (1.96 * s).exp())))
        }
        _ => None,
    };
    let g = l.goodness_of_fit;
    LikelihoodTrackReport {
        estimate: e.into(),
        alpha_ci: finite_ci(l.alpha_ci),
        lambda_ci: finite_ci(l.lambda_ci),
        speed_ci: finite_ci(l.speed_ci),
        gamma_ci: finite_ci(l.gamma_ci),
        loop_number_ci,
        rot_noise: finite(l.rot_noise),
        pos_noise: finite(Some(l.pos_noise)),
        rot_noise_ci: finite_ci(l.rot_noise_ci),
        pos_noise_ci: finite_ci(l.pos_noise_ci),
        interval_method: Some(l.intervals.method.name().to_string()),
        interval_note: l.intervals.note.clone(),
        model_note: l.model_note.clone(),
        model: Some(l.model.name().to_string()),
        chord_frames: l.chord,
        spacing_frames: l.spacing,
        n_increments: l.n_increments,
        log_likelihood: finite(Some(l.log_likelihood)),
        iterations: l.iterations,
        converged: l.converged,
        speed_lag_frames: (l.speed_lag_frames != 1).then_some(l.speed_lag_frames),
        goodness_of_fit: [
            g.ks_distance,
            g.ks_p_value,
            g.pit_lag1_correlation,
            g.log_lr_no_turning,
            g.tail_fraction,
            g.tail_excess_z,
        ]
        .iter()
        .all(|x| x.is_finite())
        .then_some(GoodnessOfFitReport {
            n_increments: g.n,
            ks_distance: g.ks_distance,
            ks_p_value: g.ks_p_value,
            pit_lag1_correlation: g.pit_lag1_correlation,
            log_lr_no_turning: g.log_lr_no_turning,
            noise_at_floor: g.noise_at_floor,
            tail_fraction: g.tail_fraction,
            tail_excess_z: g.tail_excess_z,
        }),
    }
}

impl TrackReport {
    /// The report of one fitted track; `cutoff` is the paper recipe's period.
    pub(crate) fn new(f: &TrackFit, cutoff: f64) -> Self {
        TrackReport {
            track_id: f.track_id,
            n_spots: f.n_spots,
            duration: f.duration,
            fitted: f.paper.is_some() || f.likelihood.is_some(),
            paper: f.paper.as_ref().map(|(e, p)| PaperTrackReport {
                estimate: e.into(),
                alpha_mean_abs: finite(Some(p.alpha_mean_abs)),
                n_sign_changes: p.n_sign_changes,
                cutoff: finite(Some(cutoff)),
            }),
            likelihood: f.likelihood.as_ref().map(|(e, l)| likelihood_report(e, l)),
            verdict: f
                .likelihood_verdict
                .as_ref()
                .map(|v| VerdictReport::new("likelihood", v))
                .or_else(|| {
                    f.paper_verdict
                        .as_ref()
                        .map(|v| VerdictReport::new("paper", v))
                }),
            paper_verdict: f
                .likelihood_verdict
                .as_ref()
                .and(f.paper_verdict.as_ref())
                .map(|v| VerdictReport::new("paper", v)),
            stalls: f
                .stalls
                .iter()
                .map(|s| StallReport {
                    start_frame: s.start_frame,
                    frames: s.frames,
                    moved_mm: s.moved_mm,
                    expected_mm: s.expected_mm,
                })
                .collect(),
            group: None,
            file: None,
            warnings: f.warnings.clone(),
        }
    }

    /// (gamma, R) of the likelihood fit when it has both and both are positive, else
    /// of the paper's recipe: the point a track stands for on the phase diagram (whose
    /// axes are logarithmic).
    pub fn gamma_and_loop_number(&self) -> Option<(f64, f64)> {
        let pick = |e: &EstimateReport| {
            Some((e.gamma?, e.loop_number?)).filter(|&(g, r)| g > 0.0 && r > 0.0)
        };
        self.likelihood
            .as_ref()
            .and_then(|l| pick(&l.estimate))
            .or_else(|| self.paper.as_ref().and_then(|p| pick(&p.estimate)))
    }
}

/// Statistics over tracks of one quantity of one method: mean, median, sample sd
/// (two tracks or more) and quartiles, each absent when no track has the quantity.
/// The file holds them as flat keys `mean_gamma`, `median_gamma`, ... of a
/// [`MethodSummary`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Stats {
    mean: Option<f64>,
    median: Option<f64>,
    sd: Option<f64>,
    q25: Option<f64>,
    q75: Option<f64>,
}

impl Stats {
    /// Over the finite values of `v`.
    fn of(v: &[f64]) -> Stats {
        let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Stats::default();
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.len() >= 2)
            .then(|| (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
        Stats {
            mean: finite(Some(mean)),
            median: finite(median(&v)),
            sd: finite(sd),
            q25: finite(quantile(&v, 0.25)),
            q75: finite(quantile(&v, 0.75)),
        }
    }
}

/// Summary of one method over the tracks it fitted: counts, then `mean_X`,
/// `median_X`, `sd_X` (two tracks or more), `q25_X` and `q75_X` for X in gamma,
/// loop_number, alpha, lambda and speed, each absent when no track has X.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MethodSummary {
    pub n_tracks: usize,
    pub n_tracks_with_gamma: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_gamma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_gamma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd_gamma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q25_gamma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q75_gamma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_loop_number: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_loop_number: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd_loop_number: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q25_loop_number: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q75_loop_number: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q25_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q75_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q25_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q75_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_speed: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_speed: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd_speed: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q25_speed: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q75_speed: Option<f64>,
}

impl MethodSummary {
    /// Counts and statistics over the estimates of one method.
    pub(crate) fn new(ests: &[&Estimate]) -> Self {
        let g: Vec<f64> = ests.iter().filter_map(|e| e.gamma).collect();
        let r: Vec<f64> = ests.iter().filter_map(|e| e.loop_number).collect();
        let of =
            |f: fn(&Estimate) -> f64| Stats::of(&ests.iter().map(|e| f(e)).collect::<Vec<_>>());
        let (gs, rs) = (Stats::of(&g), Stats::of(&r));
        let (a, l, v) = (of(|e| e.alpha), of(|e| e.lambda), of(|e| e.speed));
        MethodSummary {
            n_tracks: ests.len(),
            n_tracks_with_gamma: g.len(),
            mean_gamma: gs.mean,
            median_gamma: gs.median,
            sd_gamma: gs.sd,
            q25_gamma: gs.q25,
            q75_gamma: gs.q75,
            mean_loop_number: rs.mean,
            median_loop_number: rs.median,
            sd_loop_number: rs.sd,
            q25_loop_number: rs.q25,
            q75_loop_number: rs.q75,
            mean_alpha: a.mean,
            median_alpha: a.median,
            sd_alpha: a.sd,
            q25_alpha: a.q25,
            q75_alpha: a.q75,
            mean_lambda: l.mean,
            median_lambda: l.median,
            sd_lambda: l.sd,
            q25_lambda: l.q25,
            q75_lambda: l.q75,
            mean_speed: v.mean,
            median_speed: v.median,
            sd_speed: v.sd,
            q25_speed: v.q25,
            q75_speed: v.q75,
        }
    }
}

/// `summary` of `gait.json`: each method run, and with both how far apart they are.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GaitSummary {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper: Option<MethodSummary>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub likelihood: Option<MethodSummary>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper_over_likelihood: Option<MethodComparison>,
}

/// Medians over tracks fitted by both methods of paper / likelihood, per quantity.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MethodComparison {
    pub n_tracks: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_ratio_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_ratio_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_ratio_speed: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_ratio_gamma: Option<f64>,
}

/// One row of the cut-off scan: medians over tracks of the paper's estimates.
#[derive(Debug, Clone)]
pub struct ScanRow {
    pub multiplier: f64,
    pub cutoff: f64,
    pub median_gamma: Option<f64>,
    pub median_loop_number: Option<f64>,
    pub median_alpha: Option<f64>,
    pub median_lambda: Option<f64>,
    pub median_speed: Option<f64>,
    /// Median of v / alpha (mm), the loop size, plotted when l is unknown.
    pub median_loop_size: Option<f64>,
}

/// A [`ScanRow`] as `gait.json` holds it (without the loop size, which only the
/// figure uses).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CutoffScanRow {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub multiplier: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cutoff: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_gamma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_loop_number: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_speed: Option<f64>,
}

impl From<&ScanRow> for CutoffScanRow {
    fn from(r: &ScanRow) -> Self {
        CutoffScanRow {
            multiplier: finite(Some(r.multiplier)),
            cutoff: finite(Some(r.cutoff)),
            median_gamma: finite(r.median_gamma),
            median_loop_number: finite(r.median_loop_number),
            median_alpha: finite(r.median_alpha),
            median_lambda: finite(r.median_lambda),
            median_speed: finite(r.median_speed),
        }
    }
}

/// How much the scanned medians move within [`ROBUST_RANGE`] of the chosen cut-off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CutoffRobustness {
    /// [`ROBUST_RANGE`].
    pub range: [f64; 2],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rel_change_gamma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rel_change_loop_number: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rel_change_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rel_change_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rel_change_speed: Option<f64>,
}

/// Medians over tracks of the paper's estimates at each cut-off multiplier.
pub fn cutoff_scan(fits: &[TrackFit], cutoff: f64, mults: &[f64]) -> Vec<ScanRow> {
    mults
        .iter()
        .map(|&m| {
            let es: Vec<&Estimate> = fits
                .iter()
                .filter_map(|f| {
                    f.cutoff_scan
                        .iter()
                        .find(|(k, _)| (*k - m).abs() < 1e-12)
                        .map(|(_, e)| e)
                })
                .collect();
            let col = |g: &dyn Fn(&Estimate) -> Option<f64>| {
                median(&es.iter().filter_map(|e| g(e)).collect::<Vec<_>>())
            };
            ScanRow {
                multiplier: m,
                cutoff: cutoff * m,
                median_gamma: col(&|e| e.gamma),
                median_loop_number: col(&|e| e.loop_number),
                median_alpha: col(&|e| Some(e.alpha)),
                median_lambda: col(&|e| Some(e.lambda)),
                median_speed: col(&|e| Some(e.speed)),
                median_loop_size: col(&|e| Some(e.speed / e.alpha)),
            }
        })
        .collect()
}

/// Largest relative change of a scanned median within [`ROBUST_RANGE`], relative to
/// its value at the chosen cut-off (multiplier 1).
pub fn max_rel_change(rows: &[ScanRow], get: impl Fn(&ScanRow) -> Option<f64>) -> Option<f64> {
    let base = rows
        .iter()
        .find(|r| (r.multiplier - 1.0).abs() < 1e-9)
        .and_then(&get)?;
    rows.iter()
        .filter(|r| r.multiplier >= ROBUST_RANGE.0 && r.multiplier <= ROBUST_RANGE.1)
        .filter_map(&get)
        .map(|v| (v / base - 1.0).abs())
        .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))))
}

/// The filter of the paper's recipe as `gait.json` describes it.
fn filter_report(opts: &FitOptions, dt: f64, cutoff: f64) -> FilterReport {
    use super::filter::{self, Filter};
    let mut f = FilterReport {
        kind: opts.filter.name().into(),
        pass_edge_hz: None,
        stop_edge_hz: None,
        order: None,
        kaiser_beta: None,
        steepness: None,
        stopband_attenuation_db: None,
        cutoff_hz: None,
        note: None,
    };
    match opts.filter {
        Filter::Fir => match filter::FirDesign::new(dt, cutoff) {
            Some(d) => {
                f.pass_edge_hz = Some(d.pass_edge);
                f.stop_edge_hz = Some(d.stop_edge);
                f.order = Some(d.order as i64);
                f.kaiser_beta = Some(d.beta);
                f.steepness = Some(filter::STEEPNESS);
                f.stopband_attenuation_db = Some(filter::STOPBAND_DB);
            }
            None => f.note = Some("cut-off above Nyquist: not filtered".into()),
        },
        Filter::Butterworth => {
            f.cutoff_hz = Some(1.0 / cutoff);
            f.order = Some(filter::ORDER as i64);
        }
    }
    f
}

impl GaitReport {
    /// The report of `fits`, fitted from `set` with `opts`.
    pub fn new(set: &TrackSet, fits: &[TrackFit], opts: &FitOptions) -> Self {
        let cutoff = opts.cutoff.unwrap_or_else(|| super::default_cutoff(set.dt));
        let pe: Vec<&Estimate> = fits
            .iter()
            .filter_map(|f| f.paper.as_ref().map(|p| &p.0))
            .collect();
        let le: Vec<&Estimate> = fits
            .iter()
            .filter_map(|f| f.likelihood.as_ref().map(|p| &p.0))
            .collect();
        let both = opts.methods.paper && opts.methods.likelihood;
        let paper_over_likelihood = both.then(|| {
            // How far the paper's recipe is from the likelihood fit, track by track.
            let pairs: Vec<(&Estimate, &Estimate)> = fits
                .iter()
                .filter_map(|f| Some((&f.paper.as_ref()?.0, &f.likelihood.as_ref()?.0)))
                .collect();
            let ratio = |g: fn(&Estimate) -> Option<f64>| {
                let r: Vec<f64> = pairs
                    .iter()
                    .filter_map(|(p, l)| Some(g(p)? / g(l)?))
                    .collect();
                finite(median(&r))
            };
            MethodComparison {
                n_tracks: pairs.len(),
                median_ratio_alpha: ratio(|e| Some(e.alpha)),
                median_ratio_lambda: ratio(|e| Some(e.lambda)),
                median_ratio_speed: ratio(|e| Some(e.speed)),
                median_ratio_gamma: ratio(|e| e.gamma),
            }
        });
        let scan = (opts.methods.paper && !opts.cutoff_scan.is_empty())
            .then(|| cutoff_scan(fits, cutoff, &opts.cutoff_scan));
        let cutoff_robustness = scan.as_ref().map(|rows| {
            let change = |g: fn(&ScanRow) -> Option<f64>| finite(max_rel_change(rows, g));
            CutoffRobustness {
                range: [ROBUST_RANGE.0, ROBUST_RANGE.1],
                max_rel_change_gamma: change(|r| r.median_gamma),
                max_rel_change_loop_number: change(|r| r.median_loop_number),
                max_rel_change_alpha: change(|r| r.median_alpha),
                max_rel_change_lambda: change(|r| r.median_lambda),
                max_rel_change_speed: change(|r| r.median_speed),
            }
        });
        GaitReport {
            format: GAIT_FORMAT.into(),
            source: set.source.display().to_string(),
            units: GaitUnits::default(),
            frame_interval: set.dt,
            frame_interval_source: if set.dt_inferred {
                "inferred from the times"
            } else {
                "given"
            }
            .into(),
            cutoff,
            cutoff_source: if opts.cutoff.is_some() {
                "given"
            } else {
                "default for the frame rate"
            }
            .into(),
            filter: opts
                .methods
                .paper
                .then(|| filter_report(opts, set.dt, cutoff)),
            ell: opts.ell,
            n_tracks_read: set.tracks.len(),
            n_spots_read: set.n_spots(),
            warnings: set.warnings.clone(),
            tracks: fits.iter().map(|f| TrackReport::new(f, cutoff)).collect(),
            summary: GaitSummary {
                paper: opts.methods.paper.then(|| MethodSummary::new(&pe)),
                likelihood: opts.methods.likelihood.then(|| MethodSummary::new(&le)),
                paper_over_likelihood,
            },
            cutoff_scan: scan.map(|rows| rows.iter().map(CutoffScanRow::from).collect()),
            cutoff_robustness,
            groups: Vec::new(),
        }
    }
}

/// Read a `gait.json` written by `fit-gait`, checking its schema and version.
pub fn read_gait_report(path: &Path) -> Result<GaitReport> {
    crate::io::report::read_report(path)
}

/// Pooled fits and track labels for `crate::output::gait::write_report_grouped`: per track (in the order
/// of the fits) its group and file, and the groups' fits.
#[derive(Debug, Clone, Default)]
pub struct Grouping {
    pub track_groups: Vec<Option<String>>,
    pub track_files: Vec<Option<String>>,
    pub groups: Vec<GroupFit>,
}
