//! Worm-head tracks to gait parameters (main text Fig. 3A-D and eq. 2; supplement
//! "2D Worm head trajectories" and "Estimation of model parameters from data").
//!
//! A head track is reduced to a turning rate alpha, a rate lambda at which the turning
//! direction switches and a speed v, hence the chirality number gamma = alpha /
//! (2 pi lambda) and, given the tangle spacing l, the loop number R = v / (alpha l).
//!
//! - [`tracks`] reads TrackMate CSV / XML and plain `track,t,x,y` files onto a uniform
//!   frame grid in mm and s, splitting tracks at missing frames;
//! - [`paper`] is the supplement's recipe (low-pass, central differences, RMS rates,
//!   sign counting), with the zero-phase filter in [`filter`];
//! - [`likelihood`] fits the switching model itself by maximum likelihood (a two-state
//!   HMM over heading increments), with confidence intervals;
//! - [`synth`] draws tracks from the model for tests and for users;
//! - [`report`] writes gait.json, gait.csv and the figures.
//!
//! Tracks are fitted in parallel with rayon; every per-track computation is
//! deterministic and independent of the others, so results do not depend on the thread
//! count.

pub mod figure_data;
pub mod filter;
pub mod likelihood;
pub mod paper;
pub mod report;
pub mod synth;
pub mod tracks;

use rayon::prelude::*;
use std::f64::consts::TAU;
use tracks::{Track, TrackSet};

/// Which estimators to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Methods {
    pub paper: bool,
    pub likelihood: bool,
}

impl Methods {
    pub const BOTH: Methods = Methods {
        paper: true,
        likelihood: true,
    };
    /// Parse `paper`, `likelihood` or `both`.
    pub fn parse(s: &str) -> Option<Methods> {
        match s.trim().to_ascii_lowercase().as_str() {
            "paper" => Some(Methods {
                paper: true,
                likelihood: false,
            }),
            "likelihood" | "ml" => Some(Methods {
                paper: false,
                likelihood: true,
            }),
            "both" => Some(Methods::BOTH),
            _ => None,
        }
    }
}

/// Options of a gait fit.
#[derive(Debug, Clone)]
pub struct FitOptions {
    pub methods: Methods,
    /// Cut-off period of the paper's low-pass filter, s. `None`: the paper's choice for
    /// the nearer regime (15 ms when dt < 10 ms, else 1.5 s).
    pub cutoff: Option<f64>,
    /// Tangle spacing l, mm, for the loop number R = v / (alpha l). Hook for a value
    /// measured on a reconstruction (`--tangle`): set it before fitting.
    pub ell: Option<f64>,
    /// Segments shorter than this many frames are not used.
    pub min_frames: usize,
    pub likelihood: likelihood::LikelihoodOptions,
    /// Low-pass of the paper's recipe: MATLAB `lowpass`'s Kaiser FIR (default) or the
    /// squared Butterworth used before it.
    pub filter: filter::Filter,
    /// Cut-off multipliers for the robustness scan of the paper's recipe (empty: none).
    pub cutoff_scan: Vec<f64>,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            methods: Methods::BOTH,
            cutoff: None,
            ell: None,
            min_frames: 20,
            likelihood: Default::default(),
            filter: filter::Filter::default(),
            cutoff_scan: vec![1.0 / 3.0, 0.5, 1.0 / 1.5, 1.0, 1.5, 2.0, 3.0],
        }
    }
}

/// The cut-off the fit uses for frame interval `dt`.
pub fn default_cutoff(dt: f64) -> f64 {
    if dt < 0.01 {
        0.015
    } else {
        1.5
    }
}

/// Parse a duration such as `15ms`, `1.5s`, `1.5` (seconds), `250us`, `2min`.
pub fn parse_duration(s: &str) -> Option<f64> {
    let t = s.trim().to_ascii_lowercase();
    let split = t
        .find(|c: char| c.is_ascii_alphabetic() || c == 'µ')
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let v: f64 = num.trim().parse().ok()?;
    let scale = match unit.trim() {
        "" | "s" | "sec" => 1.0,
        "ms" => 1e-3,
        "us" | "µs" => 1e-6,
        "min" => 60.0,
        _ => return None,
    };
    let r = v * scale;
    (r.is_finite() && r > 0.0).then_some(r)
}

/// One estimator's numbers for one track, in mm, s and rad.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub alpha: f64,
    pub lambda: f64,
    pub speed: f64,
    /// alpha / (2 pi lambda); `None` when no switch was seen (lambda = 0).
    pub gamma: Option<f64>,
    /// v / (alpha l), when l is known.
    pub loop_number: Option<f64>,
}

impl Estimate {
    /// All numbers finite and the rates positive (a stationary or straight track is not).
    pub fn is_usable(&self) -> bool {
        self.alpha.is_finite()
            && self.alpha > 0.0
            && self.lambda.is_finite()
            && self.lambda > 0.0
            && self.speed.is_finite()
            && self.gamma.is_some_and(f64::is_finite)
            && self.loop_number.map_or(true, f64::is_finite)
    }

    fn new(alpha: f64, lambda: f64, speed: f64, ell: Option<f64>) -> Estimate {
        let gamma = (lambda > 0.0).then(|| crate::numbers::chirality_number(alpha, lambda));
        let loop_number = ell
            .filter(|l| *l > 0.0 && alpha > 0.0)
            .map(|l| crate::numbers::loop_number(speed, alpha, l));
        Estimate {
            alpha,
            lambda,
            speed,
            gamma,
            loop_number,
        }
    }
}

/// Everything fitted on one track.
#[derive(Debug, Clone)]
pub struct TrackFit {
    pub track_id: i64,
    pub n_spots: usize,
    pub duration: f64,
    pub paper: Option<(Estimate, paper::PaperFit)>,
    pub likelihood: Option<(Estimate, likelihood::LikelihoodFit)>,
    /// Paper recipe at `cutoff * multiplier` for each scan multiplier: (multiplier, estimate).
    pub cutoff_scan: Vec<(f64, Estimate)>,
    pub warnings: Vec<String>,
}

/// Fit one track with the chosen methods.
pub fn fit_track(track: &Track, dt: f64, opts: &FitOptions) -> TrackFit {
    let mut warnings = track.warnings.clone();
    let cutoff = opts.cutoff.unwrap_or_else(|| default_cutoff(dt));
    let mut out = TrackFit {
        track_id: track.id,
        n_spots: track.n_spots,
        duration: track.duration,
        paper: None,
        likelihood: None,
        cutoff_scan: Vec::new(),
        warnings: Vec::new(),
    };
    let segs: Vec<tracks::Segment> = if track.usable {
        let (keep, drop): (Vec<_>, Vec<_>) = track
            .segments
            .iter()
            .cloned()
            .partition(|s| s.len() >= opts.min_frames);
        if !drop.is_empty() && !keep.is_empty() {
            warnings.push(format!(
                "{} segments shorter than {} frames not used",
                drop.len(),
                opts.min_frames
            ));
        }
        keep
    } else {
        Vec::new()
    };
    if track.usable && segs.is_empty() {
        warnings.push(format!(
            "too short to fit: no run of at least {} consecutive frames",
            opts.min_frames
        ));
    }
    if !segs.is_empty() {
        // First to last spot, as a track's `duration` in gait.json is measured.
        let longest = segs
            .iter()
            .map(|s| s.len())
            .max()
            .unwrap_or(1)
            .saturating_sub(1) as f64
            * dt;
        if opts.methods.paper {
            if longest < 2.0 * cutoff {
                warnings.push(format!(
                    "paper: longest run {longest:.3} s is shorter than two cut-off periods ({cutoff} s); its estimate is dominated by the filter's edges"
                ));
            }
            if filter::cutoff_above_nyquist(dt, cutoff) {
                warnings.push(format!(
                    "paper: the cut-off frequency 1/{cutoff} s = {:.4} Hz lies above the Nyquist frequency {:.4} Hz of the frame interval {dt} s; the low-pass removes nothing (give a longer --cutoff)",
                    1.0 / cutoff,
                    0.5 / dt
                ));
            }
            match paper::fit_paper(&segs, dt, cutoff, opts.filter) {
                Some(p) => {
                    let e = Estimate::new(p.alpha, p.lambda, p.speed, opts.ell);
                    let finite = [e.alpha, e.lambda, e.speed].iter().all(|v| v.is_finite())
                        && e.gamma.map_or(true, f64::is_finite);
                    if !(finite && e.alpha > 0.0) {
                        warnings
                            .push("paper: the track does not move or turn; not reported".into());
                    } else {
                        if e.gamma.is_none() {
                            warnings.push(
                                "paper: theta' never changes sign, lambda = 0 and gamma undefined"
                                    .into(),
                            );
                        }
                        out.paper = Some((e, p));
                    }
                }
                None => warnings.push("paper: too few frames".into()),
            }
            for &mult in &opts.cutoff_scan {
                if let Some(p) = paper::fit_paper(&segs, dt, cutoff * mult, opts.filter)
                    .filter(|p| p.alpha.is_finite() && p.alpha > 0.0 && p.speed.is_finite())
                {
                    out.cutoff_scan
                        .push((mult, Estimate::new(p.alpha, p.lambda, p.speed, opts.ell)));
                }
            }
        }
        if opts.methods.likelihood {
            match likelihood::fit_likelihood(&segs, dt, &opts.likelihood) {
                Some(l) => {
                    if !l.converged {
                        warnings.push(format!(
                            "likelihood: no stationary maximum found after {} EM iterations and Newton steps; estimates are approximate",
                            l.iterations
                        ));
                    }
                    if l.alpha_ci.is_none() {
                        warnings.push(
                            "likelihood: information matrix not positive definite, no intervals"
                                .into(),
                        );
                    }
                    let e = Estimate::new(l.alpha, l.lambda, l.speed, opts.ell);
                    let time: f64 = segs
                        .iter()
                        .map(|s| s.len().saturating_sub(1) as f64)
                        .sum::<f64>()
                        * dt;
                    if let Some(why) = model_rejected(&l, time) {
                        warnings.push(format!("likelihood: model rejected: {why}; not reported"));
                    } else if e.is_usable() {
                        out.likelihood = Some((e, l));
                    } else {
                        warnings.push(format!(
                            "likelihood: no turning found (alpha = {:.3e}, lambda = {:.3e}); not reported",
                            l.alpha, l.lambda
                        ));
                    }
                }
                None => {
                    let frames: usize = segs.iter().map(|s| s.len()).sum();
                    let path: f64 = segs
                        .iter()
                        .map(|s| {
                            (1..s.len())
                                .map(|i| (s.x[i] - s.x[i - 1]).hypot(s.y[i] - s.y[i - 1]))
                                .sum::<f64>()
                        })
                        .sum();
                    warnings.push(format!(
                        "likelihood: too few increments or no directed motion ({frames} frames in {} runs, {path:.4} mm of path): the squared displacement over 1-4 frames does not grow as a moving head's does",
                        segs.len()
                    ))
                }
            }
        }
    }
    out.warnings = warnings;
    out
}

/// Why a likelihood fit does not describe a track with the switching model, with the
/// numbers, or `None` when it does. The fit always returns some alpha and lambda; on a
/// track the model does not fit they are meaningless rather than small:
/// - alpha t < 2 pi over the fitted time t: less than one loop, no turning to speak of
///   (a straight run; the information matrix is then often singular, so no interval);
/// - alpha within two standard errors of 0 (relative se of alpha > 0.5): no persistent
///   turning (Brownian motion, a noisy straight run);
/// - fewer than one switch expected over the fitted time (lambda t < 1): no switching
///   seen, so lambda and gamma are not determined (a straight run or a steady circle).
pub fn model_rejected(l: &likelihood::LikelihoodFit, time: f64) -> Option<String> {
    if l.alpha * time < TAU {
        return Some(format!(
            "alpha = {:.3e} rad/s turns the head {:.3} rad over the {time:.1} s fitted, less than one loop: no persistent turning",
            l.alpha,
            l.alpha * time
        ));
    }
    if let Some(r) = l.rel_se_alpha.filter(|r| *r > 0.5) {
        return Some(format!(
            "alpha = {:.3e} rad/s is within two standard errors of 0 (relative se {r:.2}): no persistent turning",
            l.alpha
        ));
    }
    if l.lambda * time < 1.0 {
        return Some(format!(
            "lambda = {:.3e} /s gives {:.2} expected switches over the {time:.1} s fitted: no switching seen, gamma undetermined",
            l.lambda,
            l.lambda * time
        ));
    }
    None
}

/// Fit every track of a set in parallel (order preserved), with a progress bar.
pub fn fit_trackset(set: &TrackSet, opts: &FitOptions) -> Vec<TrackFit> {
    let pb = crate::util::progress(set.tracks.len() as u64, "fitting");
    let out: Vec<TrackFit> = set
        .tracks
        .par_iter()
        .map(|t| {
            let r = fit_track(t, set.dt, opts);
            pb.inc(1);
            r
        })
        .collect();
    pb.finish_and_clear();
    out
}

/// Median of finite values (None when empty).
pub fn median(v: &[f64]) -> Option<f64> {
    quantile(v, 0.5)
}

/// Linear-interpolated quantile of finite values.
pub fn quantile(v: &[f64], q: f64) -> Option<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(|a, b| a.total_cmp(b));
    let pos = q.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let i = pos.floor() as usize;
    let f = pos - i as f64;
    Some(if i + 1 < s.len() {
        s[i] * (1.0 - f) + s[i + 1] * f
    } else {
        s[i]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_with_units() {
        assert_eq!(parse_duration("15ms"), Some(0.015));
        assert_eq!(parse_duration("1.5s"), Some(1.5));
        assert_eq!(parse_duration(" 2 "), Some(2.0));
        assert_eq!(parse_duration("250us"), Some(250e-6));
        assert_eq!(parse_duration("1min"), Some(60.0));
        assert_eq!(parse_duration("-1s"), None);
        assert_eq!(parse_duration("fast"), None);
        assert_eq!(parse_duration("3 furlongs"), None);
    }

    #[test]
    fn gamma_and_loop_number_follow_their_definitions() {
        let e = Estimate::new(30.0, 10.0, 90.0, Some(1.5));
        assert!((e.gamma.unwrap() - 30.0 / (TAU * 10.0)).abs() < 1e-12);
        assert!((e.loop_number.unwrap() - 90.0 / (30.0 * 1.5)).abs() < 1e-12);
        let e = Estimate::new(30.0, 0.0, 90.0, None);
        assert!(e.gamma.is_none() && e.loop_number.is_none() && !e.is_usable());
        assert_eq!(Methods::parse("Both"), Some(Methods::BOTH));
        assert_eq!(Methods::parse("nope"), None);
        assert!((quantile(&[1.0, 2.0, 3.0, f64::NAN], 0.5).unwrap() - 2.0).abs() < 1e-12);
    }
}
