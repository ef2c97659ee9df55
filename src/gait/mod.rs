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
//!
//! Tracks drawn from the model with a known turning rate give it back: the check is the
//! alpha the tracks were drawn with, independent of the fit.
//!
//! ```rust
//! use tanglekit::gait::{self, synth, tracks};
//! let p = synth::SynthParams {
//!     alpha: 1.2, lambda: 0.2, speed: 0.2, rot_noise: 0.0, trans_noise: 0.0,
//!     pos_noise: 0.0, fps: 30.0, duration: 60.0,
//! };
//! let drawn = synth::simulate_tracks(&p, 4, 7);
//! let set = tracks::TrackSet {
//!     source: "synthetic".into(), dt: 1.0 / p.fps, dt_inferred: false, warnings: vec![],
//!     tracks: drawn.iter().enumerate().map(|(k, t)| tracks::Track {
//!         id: k as i64, n_spots: t.x.len(), duration: (t.x.len() - 1) as f64 / p.fps,
//!         segments: vec![tracks::Segment { start_frame: 0, x: t.x.clone(), y: t.y.clone() }],
//!         warnings: vec![], usable: true,
//!     }).collect(),
//! };
//! let fits = gait::fit_trackset(&set, &gait::FitOptions::default());
//! let alphas: Vec<f64> = fits.iter().filter_map(|f| Some(f.likelihood.as_ref()?.0.alpha)).collect();
//! let alpha = gait::median(&alphas).unwrap();
//! assert!((alpha / 1.2 - 1.0).abs() < 0.05, "alpha = {alpha}");
//! ```

pub mod figure_data;
pub mod filter;
pub mod kalman;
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
    pub(crate) const BOTH: Methods = Methods {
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

impl FitOptions {
    /// Refuse a spacing l that would make every loop number R = v / (alpha l) infinite,
    /// negative or NaN, before any track is fitted.
    pub fn validate(&self) -> crate::error::Result<()> {
        if let Some(l) = self.ell {
            if !(l.is_finite() && l > 0.0) {
                return Err(crate::error::Error::Invalid(format!(
                    "--ell (ell) {l}: give the tangle spacing in mm (> 0)"
                )));
            }
        }
        Ok(())
    }
}

/// The cut-off the fit uses for frame interval `dt`.
pub(crate) fn default_cutoff(dt: f64) -> f64 {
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
    pub(crate) fn is_usable(&self) -> bool {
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

/// What became of one estimator on one track: the verdict `gait.json` reports per
/// track, so that a track that was not fitted says why, in numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub status: Status,
    /// Why the model was rejected: `no_turning`, `no_switching` or `misfit`.
    pub rejection: Option<&'static str>,
    /// In words, with the numbers; `None` for a plain fit.
    pub reason: Option<String>,
    /// The numbers behind the verdict, by name (all finite).
    pub numbers: Vec<(String, f64)>,
}

/// The outcome of one estimator on one track.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Estimates reported.
    Fitted,
    /// Fitted, but the switching model does not describe the track (see
    /// [`model_rejected`]); nothing reported as a gait.
    ModelRejected,
    /// Not enough frames (or heading increments) to fit.
    TooShort,
    /// The head does not move ballistically (still, jittering or diffusing).
    NotMoving,
    /// The track could not be read into runs (duplicate frames, ...).
    Unusable,
}

impl Verdict {
    fn new(status: Status, reason: Option<String>, numbers: Vec<(&str, f64)>) -> Verdict {
        Verdict {
            status,
            rejection: None,
            reason,
            numbers: numbers
                .into_iter()
                .filter(|(_, v)| v.is_finite())
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
        }
    }
}

/// A stretch of a track where the head stood still (see [`find_stalls`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stall {
    /// Frame of the track's first spot of the stretch, and its length in frames.
    pub start_frame: i64,
    pub frames: usize,
    /// Net displacement over the stretch (mm) and what the fitted speed would cover.
    pub moved_mm: f64,
    pub expected_mm: f64,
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
    /// Verdicts of the methods run.
    pub paper_verdict: Option<Verdict>,
    pub likelihood_verdict: Option<Verdict>,
    /// Stretches where the head stood still, cut out before the likelihood fit.
    pub stalls: Vec<Stall>,
    /// The segments the likelihood fit used (stalls cut out), for pooled fits.
    pub likelihood_segments: Vec<tracks::Segment>,
}

/// Stretches where a head stands still: windows of w frames whose net displacement is
/// below a quarter of what the speed v covers in w frames, over at least
/// `min_frames` frames (and two windows) in a row. w is the fewest frames (at least 4)
/// in which the head crawls six localisation sigmas, so that noise alone moves a still
/// head by less than a quarter of the expected displacement (sd sqrt 2 sigma < v w dt /
/// 4), capped at half a radian of turning (1 / (2 alpha dt)) so that a crawling head's
/// chord stays within 1 % of its path. The model has the head crawl at a constant
/// speed; while it stands, the chord headings are localisation noise and jump at
/// random, which the fit would take for turning and switching and the speed for a
/// slower crawl.
pub fn find_stalls(
    segs: &[tracks::Segment],
    dt: f64,
    alpha: f64,
    speed: f64,
    sigma: f64,
    min_frames: usize,
) -> Vec<Stall> {
    let step = speed * dt;
    let by_noise = if step > 0.0 {
        (6.0 * sigma / step).ceil()
    } else {
        f64::INFINITY
    };
    let cap = if alpha > 0.0 && alpha.is_finite() {
        (0.5 / (alpha * dt)).floor()
    } else {
        f64::INFINITY
    };
    let w = by_noise.min(cap).clamp(4.0, 1e5) as usize;
    let expected = speed * w as f64 * dt;
    let mut out = Vec::new();
    if !(expected.is_finite() && expected > 0.0) {
        return out;
    }
    for s in segs {
        let nw = s.len().saturating_sub(1) / w;
        let still: Vec<bool> = (0..nw)
            .map(|j| {
                let (a, b) = (j * w, (j + 1) * w);
                (s.x[b] - s.x[a]).hypot(s.y[b] - s.y[a]) < 0.25 * expected
            })
            .collect();
        let mut j = 0;
        while j < nw {
            if !still[j] {
                j += 1;
                continue;
            }
            let j0 = j;
            while j < nw && still[j] {
                j += 1;
            }
            if j - j0 >= 2 && (j - j0) * w >= min_frames {
                let (a, b) = (j0 * w, j * w);
                out.push(Stall {
                    start_frame: s.start_frame + a as i64,
                    frames: b - a + 1,
                    moved_mm: (s.x[b] - s.x[a]).hypot(s.y[b] - s.y[a]),
                    expected_mm: expected * (j - j0) as f64,
                });
            }
        }
    }
    out
}

/// `segs` with the frames of `stalls` removed (each stall splits its segment).
fn cut_stalls(segs: &[tracks::Segment], stalls: &[Stall]) -> Vec<tracks::Segment> {
    let mut out = Vec::new();
    for s in segs {
        let end = s.start_frame + s.len() as i64;
        let mut from = s.start_frame;
        let mut inside: Vec<&Stall> = stalls
            .iter()
            .filter(|st| st.start_frame >= s.start_frame && st.start_frame < end)
            .collect();
        inside.sort_by_key(|st| st.start_frame);
        let mut push = |a: i64, b: i64| {
            if b > a {
                let (i, j) = ((a - s.start_frame) as usize, (b - s.start_frame) as usize);
                out.push(tracks::Segment {
                    start_frame: a,
                    x: s.x[i..j].to_vec(),
                    y: s.y[i..j].to_vec(),
                });
            }
        };
        for st in inside {
            // The stall's end frames belong to the stretch: the head leaves it there.
            push(from, st.start_frame + 1);
            from = st.start_frame + st.frames as i64 - 1;
        }
        push(from, end);
    }
    out
}

fn path_length(segs: &[tracks::Segment]) -> f64 {
    segs.iter()
        .map(|s| {
            (1..s.len())
                .map(|i| (s.x[i] - s.x[i - 1]).hypot(s.y[i] - s.y[i - 1]))
                .sum::<f64>()
        })
        .sum()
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
        paper_verdict: None,
        likelihood_verdict: None,
        stalls: Vec::new(),
        likelihood_segments: Vec::new(),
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
        let v = Verdict::new(
            Status::Unusable,
            Some("the track could not be read into runs of frames (see its warnings)".into()),
            vec![("n_spots", track.n_spots as f64)],
        );
        if opts.methods.paper {
            out.paper_verdict = Some(v.clone());
        }
        if opts.methods.likelihood {
            out.likelihood_verdict = Some(v);
        }
        Vec::new()
    };
    if track.usable && segs.is_empty() {
        let longest = track.segments.iter().map(|s| s.len()).max().unwrap_or(0);
        let why = format!(
            "too short to fit: no run of at least {} consecutive frames (longest {longest})",
            opts.min_frames
        );
        warnings.push(why.clone());
        let v = Verdict::new(
            Status::TooShort,
            Some(why),
            vec![
                ("longest_run_frames", longest as f64),
                ("min_frames", opts.min_frames as f64),
                ("runs", track.segments.len() as f64),
            ],
        );
        if opts.methods.paper {
            out.paper_verdict = Some(v.clone());
        }
        if opts.methods.likelihood {
            out.likelihood_verdict = Some(v);
        }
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
            let frames: usize = segs.iter().map(|s| s.len()).sum();
            match paper::fit_paper(&segs, dt, cutoff, opts.filter) {
                Some(p) => {
                    let e = Estimate::new(p.alpha, p.lambda, p.speed, opts.ell);
                    let finite = [e.alpha, e.lambda, e.speed].iter().all(|v| v.is_finite())
                        && e.gamma.map_or(true, f64::is_finite);
                    if !(finite && e.alpha > 0.0) {
                        let why = format!(
                            "paper: the track does not move or turn (RMS theta' = {:.3e} rad/s, RMS speed = {:.3e} mm/s over {frames} frames); not reported",
                            p.alpha, p.speed
                        );
                        warnings.push(why.clone());
                        out.paper_verdict = Some(Verdict::new(
                            Status::NotMoving,
                            Some(why),
                            vec![
                                ("alpha", p.alpha),
                                ("speed", p.speed),
                                ("frames", frames as f64),
                            ],
                        ));
                    } else {
                        let mut reason = None;
                        if e.gamma.is_none() {
                            let why =
                                "paper: theta' never changes sign, lambda = 0 and gamma undefined"
                                    .to_string();
                            warnings.push(why.clone());
                            reason = Some(why);
                        }
                        out.paper_verdict = Some(Verdict::new(
                            Status::Fitted,
                            reason,
                            vec![("n_sign_changes", p.n_sign_changes as f64)],
                        ));
                        out.paper = Some((e, p));
                    }
                }
                None => {
                    let why = format!("paper: too few frames ({frames} in {} runs)", segs.len());
                    warnings.push(why.clone());
                    out.paper_verdict = Some(Verdict::new(
                        Status::TooShort,
                        Some(why),
                        vec![("frames", frames as f64)],
                    ));
                }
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
            let mut used = segs.clone();
            let mut result = likelihood::fit_likelihood_checked(&used, dt, &opts.likelihood);
            // Stalls: found with the first fit's rates, cut out, fitted again.
            if let Ok(l) = &result {
                let stalls = find_stalls(&used, dt, l.alpha, l.speed, l.pos_noise, opts.min_frames);
                if !stalls.is_empty() {
                    let cut = cut_stalls(&used, &stalls);
                    let cut: Vec<_> = cut
                        .into_iter()
                        .filter(|s| s.len() >= opts.min_frames)
                        .collect();
                    let frames: usize = stalls.iter().map(|s| s.frames).sum();
                    let longest = stalls.iter().max_by_key(|s| s.frames).copied();
                    if let Some(st) = longest {
                        warnings.push(format!(
                            "likelihood: the head stood still in {} stretches, {frames} frames ({:.1} s) in all, cut out before fitting (longest: {} frames from frame {}, moved {:.4} mm where the fitted speed {:.4} mm/s covers {:.4} mm)",
                            stalls.len(),
                            frames as f64 * dt,
                            st.frames,
                            st.start_frame,
                            st.moved_mm,
                            l.speed,
                            st.expected_mm
                        ));
                    }
                    out.stalls = stalls;
                    used = cut;
                    result = likelihood::fit_likelihood_checked(&used, dt, &opts.likelihood);
                }
            }
            let (verdict, fit) = likelihood_verdict(result, &used, dt, opts.ell);
            if let Some(r) = &verdict.reason {
                warnings.push(format!("likelihood: {r}"));
            }
            if let Some(l) = &fit {
                if !l.converged {
                    warnings.push(format!(
                        "likelihood: no stationary maximum found after {} EM iterations and Newton steps; estimates are approximate",
                        l.iterations
                    ));
                }
                if let Some(n) = &l.model_note {
                    warnings.push(format!("likelihood: {n}"));
                }
                // gait.csv carries no interval_method column: its warnings say it.
                if l.intervals.method != kalman::IntervalMethod::Information {
                    warnings.push(format!(
                        "likelihood: intervals {}: {}",
                        l.intervals.method.name(),
                        l.intervals.note.as_deref().unwrap_or("no reason recorded")
                    ));
                }
                out.likelihood = Some((
                    Estimate::new(l.alpha, l.lambda, l.speed, opts.ell),
                    l.clone(),
                ));
            }
            out.likelihood_verdict = Some(verdict);
            out.likelihood_segments = used;
        }
    }
    out.warnings = warnings;
    out
}

/// The verdict on a likelihood fit of `segs` (one track's, or a group's pooled), and
/// the fit when it is reported. A rejected fit's numbers (alpha, lambda, the
/// goodness of fit) are in the verdict's `numbers`.
pub(crate) fn likelihood_verdict(
    result: std::result::Result<likelihood::LikelihoodFit, likelihood::LikelihoodFailure>,
    segs: &[tracks::Segment],
    dt: f64,
    ell: Option<f64>,
) -> (Verdict, Option<likelihood::LikelihoodFit>) {
    let l = match result {
        Ok(l) => l,
        Err(e) => {
            let status = if e.status() == "not_moving" {
                Status::NotMoving
            } else {
                Status::TooShort
            };
            let mut v = Verdict::new(status, Some(e.to_string()), e.numbers());
            if segs.is_empty() {
                v.numbers.push(("path_mm".into(), 0.0));
            }
            return (v, None);
        }
    };
    let time: f64 = segs
        .iter()
        .map(|s| s.len().saturating_sub(1) as f64)
        .sum::<f64>()
        * dt;
    let g = l.goodness_of_fit;
    let mut numbers = vec![
        ("alpha", l.alpha),
        ("lambda", l.lambda),
        ("speed", l.speed),
        ("fitted_time_s", time),
        ("turned_rad", l.alpha * time),
        ("expected_switches", l.lambda * time),
        ("ks_distance", g.ks_distance),
        ("ks_p_value", g.ks_p_value),
        ("pit_lag1_correlation", g.pit_lag1_correlation),
        ("log_lr_no_turning", g.log_lr_no_turning),
        ("tail_fraction", g.tail_fraction),
        ("tail_excess_z", g.tail_excess_z),
        ("n_increments", g.n as f64),
        ("path_mm", path_length(segs)),
    ];
    if let Some(r) = l.rel_se_alpha {
        numbers.push(("rel_se_alpha", r));
    }
    let e = Estimate::new(l.alpha, l.lambda, l.speed, ell);
    if let Some((kind, why)) = model_rejected(&l, time) {
        let mut v = Verdict::new(
            Status::ModelRejected,
            Some(format!("model rejected: {why}; not reported")),
            numbers,
        );
        v.rejection = Some(kind);
        return (v, None);
    }
    if !e.is_usable() {
        let mut v = Verdict::new(
            Status::ModelRejected,
            Some(format!(
                "no turning found (alpha = {:.3e}, lambda = {:.3e}); not reported",
                l.alpha, l.lambda
            )),
            numbers,
        );
        v.rejection = Some("no_turning");
        return (v, None);
    }
    (Verdict::new(Status::Fitted, None, numbers), Some(l))
}

/// Why a likelihood fit does not describe a track with the switching model, as a kind
/// (`no_turning`, `no_switching`, `misfit`) and words with the numbers, or `None` when
/// it does. The fit always returns some alpha and lambda; on a track the model does not
/// fit they are meaningless rather than small:
/// - alpha t < 2 pi over the fitted time t: less than one loop, no turning to speak of
///   (a straight run; the information matrix is then often singular, so no interval);
/// - alpha within two standard errors of 0 (relative se of alpha > 0.5): no persistent
///   turning (Brownian motion, a noisy straight run);
/// - fewer than one switch expected over the fitted time (lambda t < 1): no switching
///   seen, so lambda and gamma are not determined (a straight run or a steady circle);
/// - more than 5 % of the increments' one-step predictive transforms fall in the outer
///   1 % tails, at least 5 binomial standard errors above the 1 % the model expects
///   (see [`likelihood::GoodnessOfFit`]): increments the model calls nearly impossible
///   (jumps, swapped identities). One-sided on purpose: the Kolmogorov-Smirnov
///   distance, reported beside it, is also large when the model is wider than the data
///   (noise-free and simulated heads reach 0.2-0.55 at p < 1e-6 with nothing wrong),
///   and on model tracks with heavy localisation noise the chord approximation alone
///   gives distances up to 0.2 (BENCHMARKS.md).
pub fn model_rejected(l: &likelihood::LikelihoodFit, time: f64) -> Option<(&'static str, String)> {
    if l.alpha * time < TAU {
        return Some(("no_turning", format!(
            "alpha = {:.3e} rad/s turns the head {:.3} rad over the {time:.1} s fitted, less than one loop: no persistent turning",
            l.alpha,
            l.alpha * time
        )));
    }
    if let Some(r) = l.rel_se_alpha.filter(|r| *r > 0.5) {
        return Some(("no_turning", format!(
            "alpha = {:.3e} rad/s is within two standard errors of 0 (relative se {r:.2}): no persistent turning",
            l.alpha
        )));
    }
    if l.lambda * time < 1.0 {
        return Some(("no_switching", format!(
            "lambda = {:.3e} /s gives {:.2} expected switches over the {time:.1} s fitted: no switching seen, gamma undetermined",
            l.lambda,
            l.lambda * time
        )));
    }
    let g = l.goodness_of_fit;
    if g.tail_fraction > 0.05 && g.tail_excess_z > 5.0 {
        return Some(("misfit", format!(
            "{:.1} % of the {} heading increments are ones the fitted model calls nearly impossible (predictive transform outside 0.005-0.995, 1 % expected; {:.1} standard errors over; Kolmogorov-Smirnov distance {:.3}, p = {:.1e})",
            100.0 * g.tail_fraction, g.n, g.tail_excess_z, g.ks_distance, g.ks_p_value
        )));
    }
    None
}

/// Members of a pooled fit: index into the fits, and the track's file when several
/// files were given.
pub type Members = Vec<(usize, Option<String>)>;

/// One group's pooled likelihood fit (see [`fit_group`]).
#[derive(Debug, Clone)]
pub struct GroupFit {
    /// A column name, or `file`.
    pub by: String,
    pub group: String,
    /// Tracks pooled and the files they come from (in order, without repeats).
    pub track_ids: Vec<i64>,
    pub files: Vec<String>,
    pub n_spots: usize,
    /// Tracks left out: id, file (when several), their verdict and why.
    pub excluded: Vec<(i64, Option<String>, Status, String)>,
    pub verdict: Verdict,
    pub likelihood: Option<(Estimate, likelihood::LikelihoodFit)>,
}

/// Whether a track's own likelihood verdict lets it into a pooled fit, and if not, why.
/// Tracks the model does not describe stay out (a still or diffusing head, a misfit,
/// a straight run: less than one loop of turning), so that one such track does not
/// bias a group; tracks that only lack the data to be fitted alone (too few
/// increments, no switch seen, alpha within two standard errors of 0 on a short track)
/// are what pooling is for and go in.
fn pool_exclusion(f: &TrackFit) -> Option<(Status, String)> {
    let v = f.likelihood_verdict.as_ref()?;
    let why = || v.reason.clone().unwrap_or_default();
    if f.likelihood_segments.is_empty() {
        return Some((v.status, why()));
    }
    match v.status {
        Status::Fitted | Status::TooShort => None,
        Status::NotMoving | Status::Unusable => Some((v.status, why())),
        Status::ModelRejected => {
            let turned = v
                .numbers
                .iter()
                .find(|(k, _)| k == "turned_rad")
                .map(|p| p.1);
            let straight = v.rejection == Some("no_turning") && turned.is_some_and(|t| t < TAU);
            (v.rejection == Some("misfit") || straight).then(|| (v.status, why()))
        }
    }
}

/// The pooled fit of the tracks `members` (indices into `fits`, each with the file it
/// comes from when several were given): one likelihood over the segments of all of
/// them with shared alpha, lambda, v, D_R and sigma, i.e. the sum of the tracks'
/// log-likelihoods maximised jointly (not an average of per-track estimates). Its
/// intervals come from the joint information. Tracks the model does not describe are
/// left out (still, diffusing, misfit or straight-run tracks; those that are only too short go in) and listed.
pub fn fit_group(
    by: &str,
    group: &str,
    members: &[(usize, Option<String>)],
    fits: &[TrackFit],
    dt: f64,
    opts: &FitOptions,
) -> GroupFit {
    let mut segs = Vec::new();
    let mut out = GroupFit {
        by: by.into(),
        group: group.into(),
        track_ids: Vec::new(),
        files: Vec::new(),
        n_spots: 0,
        excluded: Vec::new(),
        verdict: Verdict::new(Status::TooShort, None, vec![]),
        likelihood: None,
    };
    for (i, file) in members {
        let f = &fits[*i];
        if let Some((st, why)) = pool_exclusion(f) {
            out.excluded.push((f.track_id, file.clone(), st, why));
            continue;
        }
        out.track_ids.push(f.track_id);
        if let Some(file) = file {
            if !out.files.contains(file) {
                out.files.push(file.clone());
            }
        }
        out.n_spots += f.n_spots;
        segs.extend(f.likelihood_segments.iter().cloned());
    }
    if segs.is_empty() {
        out.verdict = Verdict::new(
            Status::TooShort,
            Some(format!(
                "no track of the group can be pooled ({} left out, see `excluded`)",
                out.excluded.len()
            )),
            vec![("tracks_excluded", out.excluded.len() as f64)],
        );
        return out;
    }
    let per_track: Vec<&[tracks::Segment]> = members
        .iter()
        .filter(|(i, _)| pool_exclusion(&fits[*i]).is_none())
        .map(|(i, _)| fits[*i].likelihood_segments.as_slice())
        .collect();
    let result = likelihood::fit_pooled(&per_track, dt, &opts.likelihood);
    let (mut verdict, fit) = likelihood_verdict(result, &segs, dt, opts.ell);
    verdict
        .numbers
        .push(("tracks_pooled".into(), out.track_ids.len() as f64));
    out.verdict = verdict;
    out.likelihood = fit.map(|l| (Estimate::new(l.alpha, l.lambda, l.speed, opts.ell), l));
    out
}

/// Groups from each track's label (`None`: in no group), in order of first
/// appearance; `files` gives each track's file when several were read.
pub fn groups_from_labels(
    labels: &[Option<String>],
    files: &[Option<String>],
) -> Vec<(String, Members)> {
    let mut order: Vec<(String, Members)> = Vec::new();
    for (i, l) in labels.iter().enumerate() {
        let Some(l) = l else { continue };
        let m = (i, files.get(i).cloned().flatten());
        match order.iter_mut().find(|(g, _)| g == l) {
            Some((_, v)) => v.push(m),
            None => order.push((l.clone(), vec![m])),
        }
    }
    order
}

/// Pooled fits of `groups` (name, members), in parallel, order kept.
pub fn fit_groups(
    by: &str,
    groups: &[(String, Members)],
    fits: &[TrackFit],
    dt: f64,
    opts: &FitOptions,
) -> Vec<GroupFit> {
    groups
        .par_iter()
        .map(|(g, m)| fit_group(by, g, m, fits, dt, opts))
        .collect()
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

/// The crate's one median and quantile (linear interpolation, type 7), kept under
/// their old names here because the gait stage is where they were first needed.
pub use crate::numbers::{median, quantile};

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
