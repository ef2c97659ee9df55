//! Maximum-likelihood fit of the two-state switching model (supplement eq. SDE2) to a
//! track, with the noise in the model rather than filtered away.
//!
//! ## Observations
//! The heading is sampled by short chords: chord j runs from frame j M to j M + c
//! (c = M / 8, at least one frame), its direction phi_j; the increments
//! u_j = wrap(phi_{j+1} - phi_j) are spaced Delta = M dt apart. Under SDE2 plus
//! localisation noise sigma,
//!
//!   u_j = alpha * (integral of the turning sign over the increment) + e_j,
//!   var e_j = 2 D_R dt (M - c/3) + 4 sigma^2 / (c v dt)^2,
//!
//! where the first noise term is rotational diffusion seen through chord averages and
//! the second the localisation error of two independent chords (no shared frames).
//! Chords are short against the spacing so neighbouring increments share almost no
//! rotational noise (correlation (c/6)/(M - c/3) < 0.03): a white-noise model of e_j is
//! then nearly exact, which matters because correlated noise is what an HMM mistakes
//! for switching. [`choose_sampling`] picks M from rough rates (lambda Delta ~ 0.08,
//! drift per increment at least half the noise's sd, at most 0.5 rad).
//!
//! ## Model and fit
//! The turning direction s_j = +-1 at each chord is a two-state Markov chain flipping
//! with probability q = (1 - exp(-2 lambda Delta)) / 2 between chords (an odd number of
//! Poisson switches). The increment between chords j and j+1 is emitted by the pair
//! (s_j, s_{j+1}): N(s alpha Delta, tau^2) when they agree, N(0, tau^2 + (alpha
//! Delta)^2 / 3) when a switch falls between them (its mean is then uniform on
//! [-alpha Delta, alpha Delta]). Emitting from pairs is what keeps alpha unbiased: a
//! per-chord emission would average the part-turned increments into alpha and shrink it.
//! The parameters (alpha Delta, lambda, tau^2) are fitted by generalised EM
//! (Baum-Welch with closed-form updates from the non-switching increments, two starts),
//! then Newton steps on the exact log-likelihood finish the maximisation; segments of a
//! track (split at missing frames) are independent chains with shared parameters.
//! Noise-free tracks get a variance floor of (alpha Delta c / M)^2 / 3, the error a
//! switch inside a chord causes, so exactness does not turn into extra switches.
//!
//! Intervals (95 %) come from the observed information (numerical Hessian of the exact
//! HMM log-likelihood) by the delta method on the log scale (alpha, lambda, gamma and v
//! are positive, and their intervals stay so: x exp(+-1.96 se(ln x))); gamma's uses the
//! alpha-lambda covariance.
//! They ignore the small residual noise correlation and are slightly optimistic.
//! D_R is reported from tau^2 after removing the localisation share.
//!
//! ## Speed
//! Mean squared chords over L = 1..4 frames follow E|d_L|^2 = 4 sigma^2 + 4 D_T L dt +
//! (v L dt)^2 (1 - D_R L dt / 3 - (alpha L dt)^2 / 12), so a least-squares fit of
//! c + b L + a L^2 (1 - ...) gives v = sqrt(a) / dt free of localisation noise (c =
//! 4 sigma^2, which also yields sigma) and of translational diffusion (b). Its standard
//! error comes from the spread of the same fit over eight consecutive parts of a track.
//! A chord fit reported as the result then has sigma, D_R and v iterated to agree, with
//! the exact shortening (the first regression's sigma is 0 at a noise of 3 % of a
//! step); pooled fits ([`fit_pooled`]), whose narrow intervals expose biases a single
//! track hides, also take v's interval from a jackknife over the tracks.
//!
//! ## Accuracy (tests and BENCHMARKS.md)
//! Over the paper's two regimes, D_R / alpha = 0 .. 0.4 and localisation noise of 3 %
//! of a frame's step, median errors over tracks are a few per cent in alpha and v and
//! within 15 % in gamma, provided tracks are long enough for the noise level: ~150 rad
//! of turning at D_R / alpha <= 0.1, ~400 rad at 0.4 (with 100 rad the medians of 20
//! tracks can be 20-30 % off in gamma at D_R / alpha = 0.4: switches then hide in the
//! noise and each track's lambda is uncertain by ~50 %).

use super::paper::wrap;
use super::tracks::Segment;

/// Which likelihood is maximised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LikelihoodModel {
    /// The two-state HMM on chord-heading increments (this module): fast, exact for
    /// noise-free tracks, biased once the localisation noise is a sizeable part of a
    /// frame's step.
    Chords,
    /// The state-space likelihood on the positions with localisation noise sigma
    /// fitted ([`super::kalman`]), started from the chord fit.
    StateSpace,
    /// Per fit: `StateSpace` when the localisation noise estimated from the positions
    /// ([`super::kalman::localisation_noise_estimate`]) is at least
    /// [`super::kalman::AUTO_NOISE_STEP_FRACTION`] of a frame's step, else `Chords`
    /// (each wins on its side of that line, BENCHMARKS.md; the state-space fit fails
    /// on noise-free tracks at 1067 frames/s). If the state-space fit fails, the chord
    /// fit is kept. The fit's `model` names the likelihood used.
    #[default]
    Auto,
}

impl LikelihoodModel {
    /// Parse `chords`, `state-space` (also `kalman`) or `auto`.
    pub fn parse(s: &str) -> Option<LikelihoodModel> {
        match s.trim().to_ascii_lowercase().as_str() {
            "chords" | "hmm" => Some(LikelihoodModel::Chords),
            "state-space" | "state_space" | "kalman" => Some(LikelihoodModel::StateSpace),
            "auto" => Some(LikelihoodModel::Auto),
            _ => None,
        }
    }

    /// The name gait.json gives it.
    pub fn name(self) -> &'static str {
        match self {
            LikelihoodModel::Chords => "chords",
            LikelihoodModel::StateSpace => "state_space",
            LikelihoodModel::Auto => "auto",
        }
    }
}

/// Options of the likelihood fit.
#[derive(Debug, Clone, Copy)]
pub struct LikelihoodOptions {
    /// Chord-increment HMM or state-space likelihood on the positions.
    pub model: LikelihoodModel,
    /// Heading spacing in frames (chords an eighth as long); `None` picks it from the
    /// data (see [`choose_sampling`]).
    pub block: Option<usize>,
    pub max_iter: usize,
    /// Stop EM when the log-likelihood gains less than this per increment; Newton
    /// steps on the exact likelihood then finish the maximisation.
    pub tol: f64,
}

impl Default for LikelihoodOptions {
    fn default() -> Self {
        LikelihoodOptions {
            model: LikelihoodModel::default(),
            block: None,
            max_iter: 25,
            tol: 1e-5,
        }
    }
}

/// Result of the likelihood fit of one track. Intervals are 95 %.
#[derive(Debug, Clone, PartialEq)]
pub struct LikelihoodFit {
    /// Turning rate alpha, rad/s.
    pub alpha: f64,
    pub alpha_ci: Option<(f64, f64)>,
    /// Switching rate lambda, 1/s.
    pub lambda: f64,
    pub lambda_ci: Option<(f64, f64)>,
    /// Speed v, mm/s.
    pub speed: f64,
    pub speed_ci: Option<(f64, f64)>,
    /// gamma = alpha / (2 pi lambda) and its interval (delta method on log gamma).
    pub gamma: f64,
    pub gamma_ci: Option<(f64, f64)>,
    /// Relative standard errors, used to propagate into R = v / (alpha l).
    pub rel_se_alpha: Option<f64>,
    pub rel_se_speed: Option<f64>,
    /// Rotational diffusivity D_R, rad^2/s, when it can be separated from the
    /// localisation noise (omitted when the residual variance is all localisation).
    pub rot_noise: Option<f64>,
    /// Its 95 % interval (state-space model only, when D_R is off its floor).
    pub rot_noise_ci: Option<(f64, f64)>,
    /// Localisation noise sigma per coordinate, mm.
    pub pos_noise: f64,
    /// Its 95 % interval (state-space model only, when sigma is off its floor).
    pub pos_noise_ci: Option<(f64, f64)>,
    /// Which likelihood gave the fit.
    pub model: LikelihoodModel,
    /// Heading sampling used: chords of `chord` frames every `spacing` frames.
    pub chord: usize,
    pub spacing: usize,
    pub log_likelihood: f64,
    pub iterations: usize,
    pub converged: bool,
    pub n_increments: usize,
    /// P(s = +1 | data) at each sampled chord, per segment used; chord j of a segment
    /// starts at frame j * spacing of that segment.
    pub state_prob: Vec<Vec<f64>>,
    /// Lag scale k of the speed regression (chords of k..4k frames): 1 unless the head
    /// moves less than the localisation noise in a few frames.
    pub speed_lag_frames: usize,
    pub goodness_of_fit: GoodnessOfFit,
    /// How the intervals were obtained, and why any is absent.
    pub intervals: super::kalman::Intervals,
    /// Why `model` is not the one the options asked for, or a caution about the
    /// model's result (the state-space fit without resolved rotational diffusion).
    pub model_note: Option<String>,
}

/// How well the fitted switching model describes the increments it was fitted to.
///
/// Each increment's one-step predictive distribution given the earlier ones (the
/// forward filter's mixture of N(+-alpha Delta, tau^2) and the switching term) is
/// evaluated at the increment: under the model these probability integral transforms
/// (PIT) are independent and uniform on (0, 1). Their Kolmogorov-Smirnov distance from
/// uniform says how far the increments are from the model's shape, the share in the
/// outer tails whether some are nearly impossible under it, their
/// lag-1 correlation whether neighbouring increments share noise, which the model
/// ignores. `log_lr_no_turning` compares with the same increments as pure rotational
/// noise (alpha = 0): the evidence for persistent turning, in log-likelihood units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoodnessOfFit {
    pub n: usize,
    pub ks_distance: f64,
    /// Asymptotic Kolmogorov p-value of `ks_distance` (ignores that the parameters were
    /// fitted, so it is conservative: too large).
    pub ks_p_value: f64,
    pub pit_lag1_correlation: f64,
    pub log_lr_no_turning: f64,
    /// The noise variance sits at its floor (a noise-free track): the transforms then
    /// pile up at 1/2 and a large distance says the model is too wide, not wrong.
    pub noise_at_floor: bool,
    /// Share of transforms in the outer tails (below 0.005 or above 0.995; 1 % under
    /// the model), and its excess over 1 % in binomial standard errors: increments
    /// the model calls nearly impossible (jumps, a swapped identity, headings at
    /// random). One-sided, unlike the distance: a model wider than the data (noise-free
    /// or simulated heads, whose transforms pile up at 1/2) is not a misfit.
    pub tail_fraction: f64,
    pub tail_excess_z: f64,
}

/// Chord headings sampled every `spacing` frames, each chord `chord` frames long, and
/// their increments, per segment.
fn increments(segments: &[Segment], chord: usize, spacing: usize) -> Vec<Vec<f64>> {
    // One (possibly empty) chain per segment, so posteriors line up with segments.
    segments
        .iter()
        .map(|s| {
            if s.len() < chord + 1 {
                return Vec::new();
            }
            let nb = (s.len() - 1 - chord) / spacing + 1;
            if nb < 3 {
                return Vec::new();
            }
            let phi: Vec<f64> = (0..nb)
                .map(|j| {
                    let (a, b) = (j * spacing, j * spacing + chord);
                    (s.y[b] - s.y[a]).atan2(s.x[b] - s.x[a])
                })
                .collect();
            phi.windows(2).map(|w| wrap(w[1] - w[0])).collect()
        })
        .collect()
}

/// Mean squared chord over L = k, 2k, 3k, 4k frames and least-squares c + b L + a L^2
/// (L counted in units of k frames). Returns (a, c, m4) in mm^2: a per (k frames)^2,
/// m4 the mean squared chord at 4k frames. `shorten` takes the lag in frames.
fn chord_fit(
    segments: &[Segment],
    range: std::ops::Range<f64>,
    k: usize,
    shorten: &dyn Fn(f64) -> f64,
) -> Option<(f64, f64, f64)> {
    let (m2, cnt) = chord_sums(segments, range, k);
    chord_solve(&m2, &cnt, k, shorten)
}

/// Lags of the speed regression, in units of k frames.
const LAGS: usize = 4;

/// Sums of squared chords over L = k..4k frames and their counts, over the part
/// `range` (fractions of each segment's length) of `segments`. Sums, not means, so
/// that pooled fits can add and remove tracks (the jackknife of [`fit_pooled`]).
fn chord_sums(
    segments: &[Segment],
    range: std::ops::Range<f64>,
    k: usize,
) -> ([f64; LAGS], [usize; LAGS]) {
    let mut m2 = [0.0f64; LAGS];
    let mut cnt = [0usize; LAGS];
    for s in segments {
        let n = s.len();
        let i0 = (range.start * n as f64) as usize;
        let i1 = (range.end * n as f64) as usize;
        for l in 1..=LAGS {
            let lk = l * k;
            for i in i0..i1.min(n.saturating_sub(lk)) {
                let dx = s.x[i + lk] - s.x[i];
                let dy = s.y[i + lk] - s.y[i];
                m2[l - 1] += dx * dx + dy * dy;
                cnt[l - 1] += 1;
            }
        }
    }
    (m2, cnt)
}

/// The least-squares fit of [`chord_fit`] from [`chord_sums`].
fn chord_solve(
    m2: &[f64; LAGS],
    cnt: &[usize; LAGS],
    k: usize,
    shorten: &dyn Fn(f64) -> f64,
) -> Option<(f64, f64, f64)> {
    if cnt.contains(&0) {
        return None;
    }
    // Normal equations for y = c + b L + a L^2 over L = 1..4.
    let mut ata = [[0.0f64; 3]; 3];
    let mut aty = [0.0f64; 3];
    for l in 1..=LAGS {
        let y = m2[l - 1] / cnt[l - 1] as f64;
        let lf = l as f64;
        let row = [1.0, lf, lf * lf * shorten(lf * k as f64)];
        for r in 0..3 {
            aty[r] += row[r] * y;
            for c in 0..3 {
                ata[r][c] += row[r] * row[c];
            }
        }
    }
    let sol = solve3(ata, aty)?;
    Some((sol[2], sol[0], m2[LAGS - 1] / cnt[LAGS - 1] as f64))
}

fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let m = nalgebra::Matrix3::from_fn(|r, c| a[r][c]);
    let v = nalgebra::Vector3::from_column_slice(&b);
    let x = m.lu().solve(&v)?;
    Some([x[0], x[1], x[2]])
}

/// Speed v (mm/s), its standard error, the localisation noise sigma (mm) and the lag
/// scale k (frames) the chord regression used.
/// `turning = Some((D_R, alpha))` removes the shortening of an L-frame chord by the
/// heading's wandering, E cos(theta(t+s) - theta(t)) ~ 1 - D_R s - alpha^2 s^2 / 2,
/// i.e. a factor 1 - D_R T / 3 - (alpha T)^2 / 12 on (v T)^2 with T = L dt.
///
/// The regression is first tried on lags of 1-4 frames and accepted when its ballistic
/// part a (4 k)^2 is at least half the mean squared chord at 4k frames (a crawling
/// head's is near all of it). Otherwise (a slow head filmed fast: the displacement over
/// a few frames is below the localisation noise, or pixel-rounded positions) it is
/// retried on lags of k..4k frames for k = 2, 4, 8, ... while 8k frames fit ten times
/// into the track: a diffusing (Brownian) head's chords grow linearly at every scale
/// and it is refused rather than given a small speed.
fn fit_speed(
    segments: &[Segment],
    dt: f64,
    turning: Option<(f64, f64)>,
    k_first: usize,
) -> std::result::Result<(f64, Option<f64>, f64, usize), SpeedFailure> {
    let (dr, al) = turning.unwrap_or((0.0, 0.0));
    fit_speed_with(segments, dt, &shortening(dt, dr, al), k_first)
}

/// [`fit_speed`] with the chord shortening given (a function of the lag in frames).
fn fit_speed_with(
    segments: &[Segment],
    dt: f64,
    shorten: &dyn Fn(f64) -> f64,
    k_first: usize,
) -> std::result::Result<(f64, Option<f64>, f64, usize), SpeedFailure> {
    let frames: usize = segments.iter().map(|s| s.len()).sum();
    let mut k = k_first.max(1);
    let (a, c, k) = loop {
        let Some((a, c, m4)) = chord_fit(segments, 0.0..1.0, k, shorten) else {
            return Err(SpeedFailure::TooFewFrames);
        };
        let ballistic_share = (16.0 * a * shorten(4.0 * k as f64) / m4).max(-99.0);
        if a > 0.0 && ballistic_share >= 0.5 {
            break (a, c, k);
        }
        // The next scale's longest chords (8k frames) must fit ten times into the
        // frames: fewer independent chords and the regression is noise.
        if 80 * k > frames {
            return Err(SpeedFailure::NoDirectedMotion {
                max_lag_frames: 4 * k,
                ballistic_share: if m4 > 0.0 { ballistic_share } else { 0.0 },
                msd_at_max_lag: m4,
            });
        }
        k *= 2;
    };
    let v = a.sqrt() / (k as f64 * dt);
    let parts: Vec<f64> = (0..8)
        .filter_map(|p| {
            chord_fit(segments, p as f64 / 8.0..(p + 1) as f64 / 8.0, k, shorten)
                .filter(|(a, ..)| *a > 0.0)
                .map(|(a, ..)| a.sqrt() / (k as f64 * dt))
        })
        .collect();
    let se = (parts.len() >= 4).then(|| {
        let mean = parts.iter().sum::<f64>() / parts.len() as f64;
        let var = parts.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / (parts.len() - 1) as f64;
        (var / parts.len() as f64).sqrt()
    });
    Ok((v, se, (c.max(0.0) / 4.0).sqrt(), k))
}

/// The factor 1 - D_R T / 3 - (alpha T)^2 / 12 by which heading wander shortens the
/// squared chord (v T)^2 over T = `frames` dt (see [`fit_speed`]).
fn shortening(dt: f64, dr: f64, alpha: f64) -> impl Fn(f64) -> f64 {
    move |frames: f64| {
        let t = frames * dt;
        1.0 - dr * t / 3.0 - (alpha * t).powi(2) / 12.0
    }
}

/// The exact shortening for steady turning at alpha with rotational diffusion D_R:
/// E|d_T|^2 = (v T)^2 f(w), f(w) = 2 Re (w - 1 + e^-w) / w^2, w = (D_R - i alpha) T,
/// whose expansion 1 - D_R T / 3 + (D_R^2 - alpha^2) T^2 / 12 - ... is [`shortening`]
/// to first order in D_R T. Pooled fits use it: the D_R^2 T^2 / 12 term [`shortening`]
/// drops biased v by 1e-4 to 3e-4 at D_R / alpha = 0.4, about a standard error of a
/// pool of 20 tracks. Switching (a sign flip within T) changes f by alpha^2 lambda T^3 / 30,
/// below 1e-4 over the lags used, and is left out.
fn shortening_exact(dt: f64, dr: f64, alpha: f64) -> impl Fn(f64) -> f64 {
    move |frames: f64| {
        let t = frames * dt;
        let (a, b) = (dr * t, alpha * t);
        if a.hypot(b) < 1e-2 {
            // Series 1 - w/3 + w^2/12 - w^3/60 + w^4/360 (the closed form cancels).
            let (mut re, mut im) = (1.0, 0.0);
            let mut acc = 1.0;
            for d in [-3.0, 12.0, -60.0, 360.0] {
                (re, im) = (re * a + im * b, im * a - re * b);
                acc += re / d;
            }
            return acc;
        }
        let e = (-a).exp();
        let (nr, ni) = (a - 1.0 + e * b.cos(), -b + e * b.sin());
        let (w2r, w2i) = (a * a - b * b, -2.0 * a * b);
        let den = (a * a + b * b).powi(2);
        2.0 * (nr * w2r + ni * w2i) / den
    }
}

/// Why the speed regression found no speed.
#[derive(Debug, Clone, Copy, PartialEq)]
enum SpeedFailure {
    /// Segments too short for chords of 4 frames.
    TooFewFrames,
    /// No ballistic term up to chords of `max_lag_frames`: the ballistic part of the
    /// mean squared chord there (`msd_at_max_lag`, mm^2) is `ballistic_share`.
    NoDirectedMotion {
        max_lag_frames: usize,
        ballistic_share: f64,
        msd_at_max_lag: f64,
    },
}

/// Why [`fit_likelihood_checked`] gives no fit, with the numbers a user can check.
#[derive(Debug, Clone, PartialEq)]
pub enum LikelihoodFailure {
    /// Too few frames for the speed regression (chords of 1-4 frames).
    TooFewFrames { frames: usize, runs: usize },
    /// The head does not move ballistically at any lag tried: the mean squared chord
    /// grows linearly (diffusion) or not at all (a still or jittering spot).
    NoDirectedMotion {
        frames: usize,
        runs: usize,
        path_mm: f64,
        net_mm: f64,
        max_lag_frames: usize,
        ballistic_share: f64,
        msd_at_max_lag: f64,
    },
    /// Too few heading increments at the chosen sampling.
    TooFewIncrements {
        increments: usize,
        needed: usize,
        spacing: usize,
        frames: usize,
    },
}

impl LikelihoodFailure {
    /// `too_short` or `not_moving`, the verdict this failure gives a track.
    pub(crate) fn status(&self) -> &'static str {
        match self {
            LikelihoodFailure::NoDirectedMotion { .. } => "not_moving",
            _ => "too_short",
        }
    }

    /// The numbers behind the failure, by name.
    pub(crate) fn numbers(&self) -> Vec<(&'static str, f64)> {
        match *self {
            LikelihoodFailure::TooFewFrames { frames, runs } => {
                vec![("frames", frames as f64), ("runs", runs as f64)]
            }
            LikelihoodFailure::NoDirectedMotion {
                frames,
                runs,
                path_mm,
                net_mm,
                max_lag_frames,
                ballistic_share,
                msd_at_max_lag,
            } => vec![
                ("frames", frames as f64),
                ("runs", runs as f64),
                ("path_mm", path_mm),
                ("net_displacement_mm", net_mm),
                ("max_lag_frames", max_lag_frames as f64),
                ("ballistic_share", ballistic_share),
                ("msd_at_max_lag_mm2", msd_at_max_lag),
            ],
            LikelihoodFailure::TooFewIncrements {
                increments,
                needed,
                spacing,
                frames,
            } => vec![
                ("increments", increments as f64),
                ("increments_needed", needed as f64),
                ("spacing_frames", spacing as f64),
                ("frames", frames as f64),
            ],
        }
    }
}

impl std::fmt::Display for LikelihoodFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            LikelihoodFailure::TooFewFrames { frames, runs } => write!(
                f,
                "too short: {frames} frames in {runs} runs, fewer than the 5 consecutive frames the speed regression needs"
            ),
            LikelihoodFailure::NoDirectedMotion {
                frames,
                runs,
                path_mm,
                net_mm,
                max_lag_frames,
                ballistic_share,
                msd_at_max_lag,
            } => write!(
                f,
                "no directed motion: the mean squared displacement grows without a ballistic (v t)^2 term up to {max_lag_frames} frames (ballistic share {:.0} % of {msd_at_max_lag:.3e} mm^2, a moving head's is near 100 %); {frames} frames in {runs} runs, {path_mm:.4} mm of path frame to frame, {net_mm:.4} mm first to last spot: a diffusing, jittering or still spot, not a crawling head",
                100.0 * ballistic_share.clamp(-9.99, 9.99)
            ),
            LikelihoodFailure::TooFewIncrements {
                increments,
                needed,
                spacing,
                frames,
            } => write!(
                f,
                "too short: {increments} heading increments at a spacing of {spacing} frames ({frames} frames), fewer than the {needed} the two-state fit needs"
            ),
        }
    }
}

/// Fewest heading increments the automatic sampling leaves a track (see
/// [`choose_sampling`]): below about a hundred the two-state fit has too little to tell
/// switching from rotational noise.
pub const MIN_INCREMENTS: usize = 100;

/// Sampling of the heading: chords of `chord` frames every `spacing` frames.
///
/// The spacing Delta = spacing dt keeps lambda Delta near 0.08 (so two switches within
/// one increment are rare, < 0.3 %), but not so short that the drift per increment
/// alpha Delta falls below half the noise's standard deviation (heavy rotational noise
/// would otherwise pass for fast switching), and the drift at most 0.5 rad (no
/// wrapping ambiguity). The chord is an eighth of the spacing (at least a frame), so chords do not share
/// frames (independent localisation errors) and neighbouring increments share little
/// rotational noise (correlation (chord/6) / (spacing - chord/3) < 0.03).
/// `noise_per_frame` is the increment variance per frame of spacing (rad^2).
///
/// `max_spacing` caps the spacing so that a track keeps enough increments to fit: a
/// rough fit that found almost no drift (a short, noisy track) would otherwise ask for
/// a spacing of hundreds of frames through the signal-to-noise bound, leave a dozen
/// increments, and collapse to alpha = 0.
pub fn choose_sampling(
    dt: f64,
    alpha_rough: f64,
    lambda_rough: f64,
    noise_per_frame: f64,
    max_spacing: usize,
) -> (usize, usize) {
    let by_switch = if lambda_rough > 0.0 {
        (0.08 / (lambda_rough * dt)).floor()
    } else {
        f64::INFINITY
    };
    let (by_drift, by_snr) = if alpha_rough > 0.0 {
        let ad = alpha_rough * dt;
        (
            (0.5 / ad).floor(),
            (0.25 * noise_per_frame / (ad * ad)).ceil(),
        )
    } else {
        (f64::INFINITY, 1.0)
    };
    let spacing = by_switch
        .max(by_snr)
        .min(by_drift)
        .min(max_spacing.max(1) as f64)
        .clamp(1.0, 4096.0) as usize;
    let chord = (spacing / 8).max(1);
    (chord, spacing)
}

/// HMM parameters on the increment scale.
#[derive(Debug, Clone, Copy)]
struct Hmm {
    /// Mean increment alpha Delta while turning steadily.
    mu: f64,
    /// Increment noise variance.
    var: f64,
    /// Switch probability per increment.
    q: f64,
}

struct EStep {
    loglik: f64,
    /// Expected sums over non-switching increments: weight, signed u, u^2 residual.
    w_stay: f64,
    su_stay: f64,
    /// Expected squared residual over non-switching increments.
    r2_stay: f64,
    /// Expected number of switches.
    switches: f64,
    /// P(s = +1 | data) at each chord, per chain (only when requested).
    post: Vec<Vec<f64>>,
}

/// Emission densities of one increment x under (s_j, s_{j+1}) = (+, +), (-, -) and a
/// switch, scaled by exp(-mx) and returned with mx; the log-density is
/// mx + lnorm + ln(e). Shared by [`e_step`] and [`loglik`].
struct Emission {
    mu: f64,
    inv2v: f64,
    inv2x: f64,
    lnorm: f64,
    lnorm_x: f64,
}

impl Emission {
    fn new(h: Hmm) -> Emission {
        let var_x = h.var + h.mu * h.mu / 3.0;
        let lnorm = -0.5 * (std::f64::consts::TAU * h.var).ln();
        Emission {
            mu: h.mu,
            inv2v: 0.5 / h.var,
            inv2x: 0.5 / var_x,
            lnorm,
            lnorm_x: -0.5 * (std::f64::consts::TAU * var_x).ln() - lnorm,
        }
    }

    #[inline]
    fn at(&self, x: f64) -> ([f64; 3], f64) {
        let lp = -(x - self.mu) * (x - self.mu) * self.inv2v;
        let lm = -(x + self.mu) * (x + self.mu) * self.inv2v;
        let lx = -x * x * self.inv2x + self.lnorm_x;
        let mx = lp.max(lm).max(lx);
        ([(lp - mx).exp(), (lm - mx).exp(), (lx - mx).exp()], mx)
    }
}

/// Scaled forward-backward over all chains. The hidden state is the turning direction
/// at each chord; the increment between chords j and j+1 is emitted by the pair
/// (s_j, s_{j+1}): N(s mu, var) when they agree, and N(0, var + mu^2 / 3) when a switch
/// falls between them (the mean of the increment is then uniform on [-mu, mu]).
fn e_step(chains: &[Vec<f64>], h: Hmm, keep: bool) -> EStep {
    let emit = Emission::new(h);
    let (stay, flip) = (1.0 - h.q, h.q);
    let mut out = EStep {
        loglik: 0.0,
        w_stay: 0.0,
        su_stay: 0.0,
        r2_stay: 0.0,
        switches: 0.0,
        post: Vec::new(),
    };
    let mut fwd: Vec<f64> = Vec::new();
    let mut em: Vec<[f64; 3]> = Vec::new();
    for u in chains {
        let n = u.len();
        fwd.clear();
        em.clear();
        // fwd[j] = P(s_j = + | u_0..u_{j-1}) for chords j = 0..=n.
        let mut p = 0.5;
        fwd.push(p);
        for &x in u {
            let (e, mx) = emit.at(x);
            let to_p = p * stay * e[0] + (1.0 - p) * flip * e[2];
            let to_m = p * flip * e[2] + (1.0 - p) * stay * e[1];
            let z = to_p + to_m;
            out.loglik += mx + emit.lnorm + z.ln();
            p = to_p / z;
            fwd.push(p);
            em.push(e);
        }
        let mut post = if keep { vec![0.0; n + 1] } else { Vec::new() };
        if keep {
            post[n] = fwd[n];
        }
        let (mut bp, mut bm) = (1.0f64, 1.0f64);
        for j in (0..n).rev() {
            let e = em[j];
            let fp = fwd[j];
            let fm = 1.0 - fp;
            let pp = fp * stay * e[0] * bp;
            let pm = fp * flip * e[2] * bm;
            let mp = fm * flip * e[2] * bp;
            let mm = fm * stay * e[1] * bm;
            let z = pp + pm + mp + mm;
            let x = u[j];
            out.switches += (pm + mp) / z;
            out.w_stay += (pp + mm) / z;
            out.su_stay += (pp - mm) / z * x;
            out.r2_stay += (pp * (x - h.mu).powi(2) + mm * (x + h.mu).powi(2)) / z;
            if keep {
                post[j] = (pp + pm) / z;
            }
            let nbp = stay * e[0] * bp + flip * e[2] * bm;
            let nbm = flip * e[2] * bp + stay * e[1] * bm;
            let s = nbp + nbm;
            bp = nbp / s;
            bm = nbm / s;
        }
        if keep {
            out.post.push(post);
        }
    }
    out
}

/// Log-likelihood by the forward pass alone (what Newton steps and the information
/// matrix need); the normalisers are multiplied up and their log taken in batches.
fn loglik(chains: &[Vec<f64>], h: Hmm) -> f64 {
    let emit = Emission::new(h);
    let (stay, flip) = (1.0 - h.q, h.q);
    let mut ll = 0.0;
    let mut prod = 1.0f64;
    for u in chains {
        let mut p = 0.5;
        for &x in u {
            let ([ep, em, ex], mx) = emit.at(x);
            let to_p = p * stay * ep + (1.0 - p) * flip * ex;
            let to_m = p * flip * ex + (1.0 - p) * stay * em;
            let z = to_p + to_m;
            ll += mx + emit.lnorm;
            prod *= z;
            if prod < 1e-200 {
                ll += prod.ln();
                prod = 1.0;
            }
            p = to_p / z;
        }
    }
    ll + prod.ln()
}

/// Generalised EM: mu, var and q are re-estimated in closed form from the non-switching
/// increments and the expected switch count (the switching increments' variance also
/// depends on mu, which the update ignores; the likelihood still rises each step in
/// practice and the final point is checked by the information matrix).
fn baum_welch(
    chains: &[Vec<f64>],
    start: Hmm,
    rel_floor: f64,
    opts: &LikelihoodOptions,
) -> (Hmm, f64, usize, bool) {
    let n: usize = chains.iter().map(|c| c.len()).sum();
    let mut h = start;
    let mut last = f64::NEG_INFINITY;
    for it in 1..=opts.max_iter {
        let e = e_step(chains, h, false);
        if (e.loglik - last).abs() < opts.tol * n as f64 {
            return (h, e.loglik, it, true);
        }
        last = e.loglik;
        let w = e.w_stay.max(1e-9);
        let mu = (e.su_stay / w).abs();
        let var = (e.r2_stay / w).max(rel_floor * mu * mu).max(1e-12);
        let q = (e.switches / n as f64).clamp(1e-9, 0.45);
        h = Hmm { mu, var, q };
    }
    let ll = loglik(chains, h);
    (h, ll, opts.max_iter, false)
}

/// EM from two starts (the likelihood can have a spurious fast-switching optimum);
/// keeps the best.
fn fit_chains(
    chains: &[Vec<f64>],
    rel_floor: f64,
    starts: usize,
    opts: &LikelihoodOptions,
) -> Option<(Hmm, f64, usize, bool)> {
    let n: usize = chains.iter().map(|c| c.len()).sum();
    if n < 8 {
        return None;
    }
    let u2 = chains.iter().flatten().map(|x| x * x).sum::<f64>() / n as f64;
    // Rough drift from windows of w increments: E[(sum u)^2] ~ (w mu)^2 + w var.
    let w = 16usize.min(n / 2).max(1);
    let (mut acc, mut cnt) = (0.0, 0.0);
    for c in chains {
        let mut i = 0;
        while i + w <= c.len() {
            let s: f64 = c[i..i + w].iter().sum();
            acc += s * s;
            cnt += 1.0;
            i += w;
        }
    }
    let wf = w as f64;
    let mu0 = if cnt > 0.0 {
        (acc / cnt - wf * u2).max(0.0).sqrt() / wf
    } else {
        0.0
    };
    let mu0 = mu0.max(0.05 * u2.sqrt());
    let mut best: Option<(Hmm, f64, usize, bool)> = None;
    for &(fm, q) in [(1.0, 0.05), (2.0, 0.01)].iter().take(starts.max(1)) {
        let mu = mu0 * fm;
        let start = Hmm {
            mu,
            var: (u2 - mu * mu).max(0.1 * u2),
            q,
        };
        let r = baum_welch(chains, start, rel_floor, opts);
        if best.as_ref().map_or(true, |b| r.1 > b.1) {
            best = Some(r);
        }
    }
    best
}

/// Fit the switching model to a track's segments sampled every `dt` seconds.
/// `None` when the track is too short (fewer than 8 increments) or does not move; see
/// [`fit_likelihood_checked`] for why.
pub fn fit_likelihood(
    segments: &[Segment],
    dt: f64,
    opts: &LikelihoodOptions,
) -> Option<LikelihoodFit> {
    fit_likelihood_checked(segments, dt, opts).ok()
}

/// [`fit_likelihood`], saying why there is no fit. Pooled fits pass the segments of
/// several tracks: they are independent chains with shared parameters, so the
/// log-likelihood maximised is the sum of the tracks' (and the speed regression pools
/// their chords). With [`LikelihoodModel::StateSpace`] the chord fit is the start of
/// the state-space fit.
pub fn fit_likelihood_checked(
    segments: &[Segment],
    dt: f64,
    opts: &LikelihoodOptions,
) -> std::result::Result<LikelihoodFit, LikelihoodFailure> {
    let (chords, tau2) = fit_chords_var(segments, dt, opts)?;
    // The state-space fit starts from the chord fit as it comes; a chord fit reported
    // as the result gets the consistent sigma, D_R and v.
    let settled = |f: LikelihoodFit| settled_track_fit(segments, dt, f, tau2);
    match opts.model {
        LikelihoodModel::Chords => Ok(settled(chords)),
        LikelihoodModel::StateSpace => {
            super::kalman::fit_state_space_refit_at_floor(segments, dt, &chords)
                .map(caution_without_rotational_noise)
        }
        LikelihoodModel::Auto => {
            if super::kalman::auto_prefers_state_space(segments, dt, &chords) {
                match auto_state_space(segments, dt, &chords) {
                    Ok(Some(ss)) => Ok(ss),
                    Ok(None) => {
                        let mut f = settled(chords);
                        f.model_note = Some(AUTO_KEPT_CHORDS.into());
                        Ok(f)
                    }
                    Err(_) => Ok(settled(chords)),
                }
            } else {
                Ok(settled(chords))
            }
        }
    }
}

/// Why `auto` reports the chord fit although its noise rule chose the state-space
/// likelihood: that fit put D_R at its floor.
///
/// Measured (BENCHMARKS.md, "Without rotational noise"): the plain filter's collapse of
/// the sign hypotheses biased lambda low there (gamma 3-5 times too high); the fit is
/// now redone with the hypotheses pruned ([`super::kalman::fit_state_space_refit_at_floor`]),
/// but that refit's lambda is itself biased and scatters twice as far as its variance
/// says, so it reports no lambda or gamma interval (over 36 tracks a gait its intervals
/// had covered 16-31 of 36 at 5-10 % of a step; gamma +14 / +26 % at gamma 0.68), where
/// the chord fit's cover in 12 of 12 with gamma within 10 % (+19.6 % for gamma 0.36 at a
/// tenth). So below [`CHORDS_WITHOUT_ROTATION_NOISE_LIMIT`] the chord fit is reported.
const AUTO_KEPT_CHORDS: &str = "auto: the state-space fit resolved no rotational diffusion (D_R at its floor), where its refit has no lambda or gamma interval and its lambda may be biased; the chord-increment fit is reported";

/// Localisation noise (as a share of a frame's step) up to which the chord fit is kept
/// where the state-space fit resolves no D_R. Measured without rotational noise
/// (BENCHMARKS.md): at a tenth of a step the chord fit's gamma is +1 / +20 % (the two
/// gaits), at a third its alpha is -84 / -90 %, so beyond this the state-space fit
/// (refitted with the hypotheses pruned: alpha and v right, gamma +22 / +2 % over 36
/// tracks, no lambda or gamma interval) is reported with its caution instead.
const CHORDS_WITHOUT_ROTATION_NOISE_LIMIT: f64 = 0.15;

/// What `auto` reports once its noise rule chose the state-space likelihood (per track
/// and pooled alike): the plain state-space fit where it resolves D_R; where D_R sits
/// at its floor, `None` (the chord fit, with [`AUTO_KEPT_CHORDS`]) while the positions'
/// noise estimate is below [`CHORDS_WITHOUT_ROTATION_NOISE_LIMIT`] of the chord fit's
/// frame step, else the pruned refit of
/// [`super::kalman::fit_state_space_refit_at_floor`] with its caution.
///
/// The noise is checked before any fit because the refit (seconds a track, a pooled
/// fit's several) would be thrown away below the limit: there only the plain fit runs,
/// to learn whether D_R is resolved. An error is the plain fit's (the caller then falls
/// back to the chord fit).
fn auto_state_space(
    segments: &[Segment],
    dt: f64,
    chords: &LikelihoodFit,
) -> std::result::Result<Option<LikelihoodFit>, LikelihoodFailure> {
    let step = chords.speed * dt;
    let chords_hold = super::kalman::localisation_noise_estimate(segments)
        .is_some_and(|s| step > 0.0 && s < CHORDS_WITHOUT_ROTATION_NOISE_LIMIT * step);
    if chords_hold {
        let plain = super::kalman::fit_state_space(
            segments,
            dt,
            chords,
            &super::kalman::KalmanOptions::default(),
        )?;
        return Ok(plain.rot_noise.is_some().then_some(plain));
    }
    super::kalman::fit_state_space_refit_at_floor(segments, dt, chords)
        .map(|ss| Some(caution_without_rotational_noise(ss)))
}

/// A state-space fit with D_R at its floor carries the caution of [`AUTO_KEPT_CHORDS`].
fn caution_without_rotational_noise(mut f: LikelihoodFit) -> LikelihoodFit {
    if f.model == LikelihoodModel::StateSpace
        && f.rot_noise.is_none()
        && !super::kalman::is_refit_at_floor(&f)
    {
        let caution = "state-space fit with D_R at its floor (no rotational diffusion resolved): its switching rate, and so gamma, is unreliable there (gamma 3-5 times too high on tracks without rotational noise); compare --likelihood-model chords";
        // Keep the fit's own note (a restart out of the no-turning basin).
        f.model_note = Some(match f.model_note.take() {
            Some(n) => format!("{n}; {caution}"),
            None => caution.into(),
        });
    }
    f
}

/// The pooled fit of several tracks (each given as its segments): the chord HMM of
/// [`fit_likelihood_checked`] over all their segments with shared parameters, then two
/// things a pool needs because its intervals are narrow enough for small biases to
/// matter:
///
/// * sigma, D_R and v are made consistent with one another (`settle_noise`, as for a
///   single track's chord fit): without it v was biased up by 3e-4 to 5e-4, several
///   times a pool's standard error.
/// * v's interval is a delete-one-track jackknife (Student t quantile with tracks - 1
///   degrees of freedom) when at least 8 tracks contribute: tracks are the independent
///   units of a pool, and the left-out track also leaves the D_R and alpha that
///   correct the chords. Fewer tracks keep the spread over eight parts of the frames,
///   with the t quantile of 7 degrees of freedom.
///
/// alpha, lambda and gamma and their intervals are those of the joint HMM (their
/// intervals from its information cover the truth 93-94 % of the time over the pooled
/// table, BENCHMARKS.md). With [`LikelihoodModel::StateSpace`], or `Auto` when its
/// noise rule picks the state-space model for the pooled segments, this is the
/// state-space fit on all the segments (`Auto` falls back to the pooled chord fit if
/// that fails, as per track).
pub fn fit_pooled(
    tracks: &[&[Segment]],
    dt: f64,
    opts: &LikelihoodOptions,
) -> std::result::Result<LikelihoodFit, LikelihoodFailure> {
    let segs: Vec<Segment> = tracks.iter().flat_map(|t| t.iter().cloned()).collect();
    // `auto` decides on the pooled segments as a whole; when it keeps the chord model,
    // the pool still gets the consistent sigma/D_R/v and the jackknife below, which a
    // plain `fit_likelihood_checked` would skip.
    // The chord HMM over the pool runs once: it is the start of a state-space fit, the
    // input of the auto rule and the pooled chord fit itself.
    let (mut fit, tau2) = fit_chords_var(&segs, dt, opts)?;
    if opts.model == LikelihoodModel::StateSpace {
        return super::kalman::fit_state_space_refit_at_floor(&segs, dt, &fit)
            .map(caution_without_rotational_noise);
    }
    if opts.model == LikelihoodModel::Auto
        && super::kalman::auto_prefers_state_space(&segs, dt, &fit)
    {
        match auto_state_space(&segs, dt, &fit) {
            Ok(Some(ss)) => return Ok(ss),
            Ok(None) => fit.model_note = Some(AUTO_KEPT_CHORDS.into()),
            Err(_) => {}
        }
    }
    let (c, m) = (fit.chord as f64, fit.spacing as f64);
    let (sigma, speed, k, se_parts, rot) = settle_noise(&segs, dt, &fit, tau2);
    // Delete-one-track jackknife of the whole chain: each track's chord sums leave the
    // regression, and its share of the HMM's stay-increment sums leaves tau^2 and
    // alpha (posteriors held at the pooled fit: the one-step jackknife), so that the
    // D_R and alpha the shortening uses vary with the left-out track as they do from
    // draw to draw. Holding them fixed understated v's error at D_R / alpha = 0.4;
    // adding their errors as independent overstated it (100 % coverage), since the
    // heading wander that raises tau^2 in a draw also shortens its chords.
    let pos_var = 4.0 * sigma * sigma / (c * speed * dt).powi(2);
    let rot_of_var = |var: f64| (var - pos_var) / (2.0 * dt * (m - c / 3.0));
    let delta = fit.spacing as f64 * dt;
    let h = Hmm {
        mu: fit.alpha * delta,
        var: tau2,
        q: 0.5 * (1.0 - (-2.0 * fit.lambda * delta).exp()),
    };
    let parts: Vec<_> = tracks
        .iter()
        .map(|t| {
            let e = e_step(&increments(t, fit.chord, fit.spacing), h, false);
            (chord_sums(t, 0.0..1.0, k), [e.w_stay, e.su_stay, e.r2_stay])
        })
        .filter(|((_, cnt), _)| cnt.iter().any(|&n| n > 0))
        .collect();
    let mut total = ([0.0f64; LAGS], [0usize; LAGS], [0.0f64; 3]);
    for ((m2, cnt), e) in &parts {
        for l in 0..LAGS {
            total.0[l] += m2[l];
            total.1[l] += cnt[l];
        }
        for (t, x) in total.2.iter_mut().zip(e) {
            *t += x;
        }
    }
    let [w, su, r2] = total.2;
    let loo: Vec<f64> = parts
        .iter()
        .filter_map(|((m2, cnt), e)| {
            let m2: [f64; LAGS] = std::array::from_fn(|l| total.0[l] - m2[l]);
            let cnt: [usize; LAGS] = std::array::from_fn(|l| total.1[l] - cnt[l]);
            let wl = w - e[0];
            if wl <= 0.0 || w <= 0.0 {
                return None;
            }
            let mu = h.mu + ((su - e[1]).abs() / wl - su.abs() / w);
            let var = tau2 + ((r2 - e[2]) / wl - r2 / w);
            let shorten = shortening_exact(dt, rot_of_var(var).max(0.0), mu / delta);
            let (a, ..) = chord_solve(&m2, &cnt, k, &shorten)?;
            (a > 0.0).then(|| a.sqrt() / (k as f64 * dt))
        })
        .collect();
    let (se, dof) = if loo.len() >= 8 && loo.len() == parts.len() {
        let n = loo.len() as f64;
        let mean = loo.iter().sum::<f64>() / n;
        let var = loo.iter().map(|x| (x - mean).powi(2)).sum::<f64>() * (n - 1.0) / n;
        (Some(var.sqrt()), n - 1.0)
    } else {
        (se_parts, 7.0)
    };
    apply_settled(&mut fit, (sigma, speed, k, se, rot), t_quantile_975(dof));
    Ok(fit)
}

/// sigma, D_R and v of a chord fit made consistent with one another: the first speed
/// regression ignores the heading's wander and so misreads the localisation intercept
/// (sigma 0 at a noise of 3 % of a frame's step), D_R then keeps the localisation
/// share of tau^2 and over-corrects the chords' shortening, which biases v up. Here
/// D_R = (tau^2 - 4 sigma^2 / (c v dt)^2) / (2 dt (M - c/3)) and the regression with
/// the exact shortening at that D_R are iterated until sigma settles (at most eight
/// rounds). Returns (sigma, v, lag scale, v's standard error from eight parts, D_R).
fn settle_noise(
    segs: &[Segment],
    dt: f64,
    fit: &LikelihoodFit,
    tau2: f64,
) -> (f64, f64, usize, Option<f64>, f64) {
    let (c, m) = (fit.chord as f64, fit.spacing as f64);
    let rot_of = |sigma: f64, speed: f64| {
        let pos_var = 4.0 * sigma * sigma / (c * speed * dt).powi(2);
        (tau2 - pos_var) / (2.0 * dt * (m - c / 3.0))
    };
    let (mut sigma, mut speed, mut k) = (fit.pos_noise, fit.speed, fit.speed_lag_frames);
    let mut se_parts = fit.rel_se_speed.map(|r| r * speed);
    let mut rot = rot_of(sigma, speed);
    for _ in 0..8 {
        let exact = shortening_exact(dt, rot.max(0.0), fit.alpha);
        let Ok((v, se, s, kk)) = fit_speed_with(segs, dt, &exact, k) else {
            break;
        };
        let settled = (s - sigma).abs() <= 1e-4 * s.max(sigma) || s.max(sigma) == 0.0;
        (sigma, speed, k, se_parts) = (s, v, kk, se);
        rot = rot_of(sigma, speed);
        if settled {
            break;
        }
    }
    (sigma, speed, k, se_parts, rot)
}

/// A per-track chord fit with [`settle_noise`]'s sigma, D_R and v (the interval of v
/// from the eight parts, as before).
fn settled_track_fit(
    segs: &[Segment],
    dt: f64,
    mut fit: LikelihoodFit,
    tau2: f64,
) -> LikelihoodFit {
    let settled = settle_noise(segs, dt, &fit, tau2);
    apply_settled(&mut fit, settled, 1.959964);
    fit
}

/// Writes [`settle_noise`]'s (sigma, v, lag, se of v, D_R) into `fit`, v's interval
/// at the quantile `q` on the log scale (a t quantile for the pooled jackknife, the
/// normal one per track).
fn apply_settled(
    fit: &mut LikelihoodFit,
    (sigma, speed, k, se, rot): (f64, f64, usize, Option<f64>, f64),
    q: f64,
) {
    fit.speed = speed;
    fit.rel_se_speed = se.map(|s| s / speed);
    fit.speed_ci = fit
        .rel_se_speed
        .map(|r| (speed * (-q * r).exp(), speed * (q * r).exp()));
    fit.pos_noise = sigma;
    fit.rot_noise = (rot > 0.0).then_some(rot);
    fit.speed_lag_frames = k;
}

/// The 97.5 % quantile of Student's t with `nu` degrees of freedom (Cornish-Fisher
/// expansion about the normal quantile; within 4e-3 of the exact value from 5 degrees
/// of freedom up, 0.02 low at 3): the two-sided 95 % factor for a standard error
/// estimated from few units (pooled fits use 7 or more degrees of freedom).
pub(crate) fn t_quantile_975(nu: f64) -> f64 {
    let z: f64 = 1.959964;
    let (z3, z5, z7) = (z.powi(3), z.powi(5), z.powi(7));
    z + (z3 + z) / (4.0 * nu)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * nu * nu)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * nu.powi(3))
}

/// The HMM of the parameters (mu, ln lambda, ln var) at spacing `delta` seconds.
fn hmm_of(p: [f64; 3], delta: f64) -> Hmm {
    Hmm {
        mu: p[0],
        var: p[2].exp(),
        q: 0.5 * (1.0 - (-2.0 * p[1].exp() * delta).exp()),
    }
}

/// Newton steps on the exact log-likelihood from the EM result `h` (log-likelihood
/// `ll`), with backtracking that keeps mu positive and the variance on its floor;
/// returns (mu, ln lambda, ln var) and the log-likelihood there.
fn polish(chains: &[Vec<f64>], h: Hmm, ll: f64, delta: f64, rel_floor: f64) -> ([f64; 3], f64) {
    let n: usize = chains.iter().map(|c| c.len()).sum();
    let f = |p: [f64; 3]| loglik(chains, hmm_of(p, delta));
    let lam0 = -(1.0 - 2.0 * h.q).ln() / (2.0 * delta);
    let mut params = [h.mu, lam0.ln(), h.var.ln()];
    let mut ll = ll;
    for _ in 0..6 {
        let ll_before = ll;
        let (g, hs) = grad_hess(&f, params, ll);
        let Some(step) = (-hs).lu().solve(&g) else {
            break;
        };
        let mut t = 1.0;
        let mut improved = false;
        for _ in 0..6 {
            let cand = [
                params[0] + t * step[0],
                params[1] + t * step[1],
                params[2] + t * step[2],
            ];
            let floor_ok = cand[2].exp() >= rel_floor * cand[0] * cand[0];
            if cand[0] > 0.0 && floor_ok {
                let lc = f(cand);
                if lc > ll {
                    params = cand;
                    ll = lc;
                    improved = true;
                    break;
                }
            }
            t *= 0.5;
        }
        if !improved || ll - ll_before < 1e-8 * n as f64 {
            break;
        }
    }
    (params, ll)
}

/// The two-state switching model fitted to heading increments given directly (for
/// instance the true heading of a simulation, or a heading read from body shape),
/// spaced `delta` seconds apart, one chain per run: the HMM, EM and Newton steps of the
/// chord fit without the chords. The information-bound measurements of the pooled fit
/// (BENCHMARKS.md, issue 10 item 5) use it on the simulated heading at every frame,
/// where the HMM is the exact likelihood up to a second switch inside a frame.
/// `None` with fewer than 8 increments.
pub fn fit_heading_increments(
    chains: &[Vec<f64>],
    delta: f64,
    opts: &LikelihoodOptions,
) -> Option<HeadingIncrementFit> {
    let (h, ll, ..) = fit_chains(chains, 0.0, 2, opts)?;
    let (p, ll) = polish(chains, h, ll, delta, 0.0);
    Some(HeadingIncrementFit {
        alpha: p[0] / delta,
        lambda: p[1].exp(),
        noise_var: p[2].exp(),
        log_likelihood: ll,
    })
}

/// [`fit_heading_increments`]' result: turning rate alpha (rad/s), switching rate
/// lambda (1/s), the increment noise variance (rad^2; 2 D_R delta for a noise-free
/// heading) and the maximised log-likelihood.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingIncrementFit {
    pub alpha: f64,
    pub lambda: f64,
    pub noise_var: f64,
    pub log_likelihood: f64,
}

/// Observed information (minus the Hessian of the exact HMM log-likelihood, by central
/// differences) of heading increments spaced `delta` s apart at (alpha, lambda,
/// noise_var), in the log parameters (ln alpha, ln lambda, ln noise_var). Its mean over
/// draws at the true parameters is the Fisher information, whose inverse bounds the
/// covariance of any unbiased estimator (Cramer-Rao); the variance bound of
/// ln gamma = ln alpha - ln lambda is then C_00 + C_11 - 2 C_01. Log parameters make
/// the bound directly comparable with the scatter of ln(estimate / truth).
pub fn heading_increment_information(
    chains: &[Vec<f64>],
    delta: f64,
    alpha: f64,
    lambda: f64,
    noise_var: f64,
) -> [[f64; 3]; 3] {
    let f = |p: [f64; 3]| loglik(chains, hmm_of(p, delta));
    let mu = alpha * delta;
    let p = [mu, lambda.ln(), noise_var.ln()];
    let (g, h) = grad_hess(&f, p, f(p));
    // d/d ln mu = mu d/d mu, so d^2/d(ln mu)^2 = mu^2 f'' + mu f'.
    let scale = [mu, 1.0, 1.0];
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = -h[(i, j)] * scale[i] * scale[j];
        }
    }
    out[0][0] -= mu * g[0];
    out
}

/// The chord-increment HMM fit and the fitted increment noise variance tau^2 (rad^2),
/// which [`settle_noise`] splits again into rotational and localisation shares.
pub(crate) fn fit_chords_var(
    segments: &[Segment],
    dt: f64,
    opts: &LikelihoodOptions,
) -> std::result::Result<(LikelihoodFit, f64), LikelihoodFailure> {
    let frames: usize = segments.iter().map(|s| s.len()).sum();
    let runs = segments.len();
    let (speed0, _, sigma, lag_scale) = match fit_speed(segments, dt, None, 1) {
        Ok(v) => v,
        Err(SpeedFailure::TooFewFrames) => {
            return Err(LikelihoodFailure::TooFewFrames { frames, runs })
        }
        Err(SpeedFailure::NoDirectedMotion {
            max_lag_frames,
            ballistic_share,
            msd_at_max_lag,
        }) => {
            let path_mm = segments
                .iter()
                .map(|s| {
                    (1..s.len())
                        .map(|i| (s.x[i] - s.x[i - 1]).hypot(s.y[i] - s.y[i - 1]))
                        .sum::<f64>()
                })
                .sum();
            let net_mm = match (segments.first(), segments.last()) {
                (Some(a), Some(b)) if !a.is_empty() && !b.is_empty() => {
                    (b.x[b.len() - 1] - a.x[0]).hypot(b.y[b.len() - 1] - a.y[0])
                }
                _ => 0.0,
            };
            return Err(LikelihoodFailure::NoDirectedMotion {
                frames,
                runs,
                path_mm,
                net_mm,
                max_lag_frames,
                ballistic_share,
                msd_at_max_lag,
            });
        }
    };
    let (chord, spacing) = match opts.block {
        Some(m) => ((m / 8).max(1), m.max(1)),
        None => {
            // Rough rates at an 8-frame spacing, then re-chosen from the rates found
            // until the choice settles (at most three passes): a short first spacing
            // lets heavy rotational noise pass for fast switching.
            let frames: usize = segments.iter().map(|s| s.len()).sum();
            let max_spacing = frames / (MIN_INCREMENTS + 1);
            let mut cur = (2usize, 8usize);
            for _ in 0..3 {
                let chains = increments(segments, cur.0, cur.1);
                let rough = LikelihoodOptions {
                    max_iter: 15,
                    tol: 1e-4,
                    ..*opts
                };
                let Some((h, ..)) = fit_chains(&chains, 1.0 / 48.0, 1, &rough) else {
                    break;
                };
                let d = cur.1 as f64 * dt;
                let lam = -(1.0 - 2.0 * h.q).ln() / (2.0 * d);
                let next = choose_sampling(dt, h.mu / d, lam, h.var / cur.1 as f64, max_spacing);
                if next == cur {
                    break;
                }
                cur = next;
            }
            cur
        }
    };
    let delta = spacing as f64 * dt;
    let chains = increments(segments, chord, spacing);
    let n: usize = chains.iter().map(|c| c.len()).sum();
    let too_few = LikelihoodFailure::TooFewIncrements {
        increments: n,
        needed: 8,
        spacing,
        frames,
    };
    if n < 8 {
        return Err(too_few);
    }
    // A switch inside a chord shifts a neighbouring increment's mean by up to
    // mu * chord / spacing; the noise variance is floored at that uniform error's
    // variance so noise-free tracks do not explain it by extra switches.
    let rel_floor = (chord as f64 / spacing as f64).powi(2) / 3.0;
    let Some((h, ll, iters, _)) = fit_chains(&chains, rel_floor, 2, opts) else {
        return Err(too_few);
    };
    // Polish to the exact maximum (the EM update ignores the switching increments'
    // dependence on mu) by Newton steps in (mu, ln lambda, ln var).
    let to_hmm = |p: [f64; 3]| hmm_of(p, delta);
    let f = |p: [f64; 3]| loglik(&chains, to_hmm(p));
    let (params, ll) = polish(&chains, h, ll, delta, rel_floor);
    let h = to_hmm(params);
    let lambda = params[1].exp();
    let alpha = h.mu / delta;
    let gamma = crate::numbers::chirality_number(alpha, lambda);
    // Rotational noise: remove the localisation share of tau^2 (chords of `chord`
    // frames, independent ends), divide by the rotational kernel's weight.
    let step = speed0 * dt;
    let pos_var = 4.0 * sigma * sigma / (chord as f64 * step).powi(2);
    let rot = (h.var - pos_var) / (2.0 * dt * (spacing as f64 - chord as f64 / 3.0));
    let rot_noise = (rot > 0.0).then_some(rot);
    // Speed again, with the heading-diffusion shortening of chords removed.
    let Ok((speed, speed_se, _, _)) = fit_speed(
        segments,
        dt,
        Some((rot_noise.unwrap_or(0.0), alpha)),
        lag_scale,
    ) else {
        return Err(LikelihoodFailure::TooFewFrames { frames, runs });
    };
    // Observed information in (mu, ln lambda, ln var); converged when the Newton
    // decrement g' (-H)^-1 g / 2 is below 1e-3 (log-likelihood units).
    let (grad, hess) = grad_hess(&f, params, ll);
    let converged = (-hess)
        .lu()
        .solve(&grad)
        .is_some_and(|d| 0.5 * grad.dot(&d) < 1e-3);
    let cov = (-hess)
        .try_inverse()
        .filter(|c| (0..3).all(|i| c[(i, i)] > 0.0));
    let z = 1.959964;
    let (mut alpha_ci, mut lambda_ci, mut gamma_ci, mut rel_se_alpha) = (None, None, None, None);
    if let Some(c) = cov {
        let rel_a = c[(0, 0)].sqrt() / h.mu;
        let se_ll = c[(1, 1)].sqrt();
        // On the log scale, like lambda's and gamma's: a rate's interval stays positive
        // however uncertain it is (the symmetric alpha (1 +- z rel_a) could start below
        // zero on short noisy tracks).
        alpha_ci = Some((alpha * (-z * rel_a).exp(), alpha * (z * rel_a).exp()));
        lambda_ci = Some((lambda * (-z * se_ll).exp(), lambda * (z * se_ll).exp()));
        let var_lg = rel_a * rel_a + se_ll * se_ll - 2.0 * c[(0, 1)] / h.mu;
        if var_lg > 0.0 {
            let s = var_lg.sqrt();
            gamma_ci = Some((gamma * (-z * s).exp(), gamma * (z * s).exp()));
        }
        rel_se_alpha = Some(rel_a);
    }
    let speed_ci = speed_se.map(|se| {
        let r = se / speed;
        (speed * (-z * r).exp(), speed * (z * r).exp())
    });
    let state = e_step(&chains, h, true).post;
    let goodness_of_fit = goodness_of_fit(&chains, h, ll, rel_floor);
    let fit = LikelihoodFit {
        alpha,
        alpha_ci,
        lambda,
        lambda_ci,
        speed,
        speed_ci,
        gamma,
        gamma_ci,
        rel_se_alpha,
        rel_se_speed: speed_se.map(|s| s / speed),
        rot_noise,
        rot_noise_ci: None,
        pos_noise: sigma,
        pos_noise_ci: None,
        model: LikelihoodModel::Chords,
        chord,
        spacing,
        log_likelihood: ll,
        iterations: iters,
        converged,
        n_increments: n,
        state_prob: state,
        speed_lag_frames: lag_scale,
        goodness_of_fit,
        intervals: super::kalman::Intervals::information(alpha_ci.is_some()),
        model_note: None,
    };
    Ok((fit, h.var))
}

/// Standard normal CDF, from erfc (Numerical Recipes' Chebyshev fit, relative error
/// below 1.2e-7, ample for a goodness-of-fit statistic).
pub(crate) fn norm_cdf(x: f64) -> f64 {
    let z = (x / std::f64::consts::SQRT_2).abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.26551223
            + t * (1.00002368
                + t * (0.37409196
                    + t * (0.09678418
                        + t * (-0.18628806
                            + t * (0.27886807
                                + t * (-1.13520398
                                    + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))))
            .exp();
    if x >= 0.0 {
        1.0 - 0.5 * r
    } else {
        0.5 * r
    }
}

/// Kolmogorov's asymptotic tail probability P(D > d) for `n` samples (with Stephens'
/// small-sample correction).
pub(crate) fn ks_p_value(d: f64, n: usize) -> f64 {
    let sn = (n as f64).sqrt();
    let lam = (sn + 0.12 + 0.11 / sn) * d;
    if lam < 0.2 {
        return 1.0;
    }
    let mut sum = 0.0;
    for k in 1..=100 {
        let kf = k as f64;
        let term = (-2.0 * kf * kf * lam * lam).exp();
        sum += if k % 2 == 1 { term } else { -term };
        if term < 1e-12 {
            break;
        }
    }
    (2.0 * sum).clamp(0.0, 1.0)
}

/// The [`GoodnessOfFit`] of `h` (log-likelihood `ll`) on `chains`.
fn goodness_of_fit(chains: &[Vec<f64>], h: Hmm, ll: f64, rel_floor: f64) -> GoodnessOfFit {
    let sd = h.var.sqrt();
    let sdx = (h.var + h.mu * h.mu / 3.0).sqrt();
    let emit = Emission::new(h);
    let (stay, flip) = (1.0 - h.q, h.q);
    let mut pit: Vec<f64> = Vec::new();
    let mut lag1 = (0.0, 0usize);
    for u in chains {
        let mut p = 0.5;
        let mut prev: Option<f64> = None;
        for &x in u {
            let f = stay * (p * norm_cdf((x - h.mu) / sd) + (1.0 - p) * norm_cdf((x + h.mu) / sd))
                + flip * norm_cdf(x / sdx);
            let f = f.clamp(0.0, 1.0);
            if let Some(g) = prev {
                lag1.0 += (f - 0.5) * (g - 0.5);
                lag1.1 += 1;
            }
            prev = Some(f);
            pit.push(f);
            let (e, _) = emit.at(x);
            let to_p = p * stay * e[0] + (1.0 - p) * flip * e[2];
            let to_m = p * flip * e[2] + (1.0 - p) * stay * e[1];
            p = to_p / (to_p + to_m);
        }
    }
    let n = pit.len();
    let tails = pit
        .iter()
        .filter(|&&f| !(0.005..=0.995).contains(&f))
        .count();
    let tail_fraction = tails as f64 / (n.max(1)) as f64;
    let tail_excess_z = (tail_fraction - 0.01) / (0.01 * 0.99 / (n.max(1)) as f64).sqrt();
    pit.sort_by(|a, b| a.total_cmp(b));
    let nf = n as f64;
    let ks = pit
        .iter()
        .enumerate()
        .map(|(i, &f)| ((i + 1) as f64 / nf - f).max(f - i as f64 / nf))
        .fold(0.0, f64::max);
    // Uniform PITs have variance 1/12.
    let r1 = if lag1.1 > 0 {
        lag1.0 / lag1.1 as f64 * 12.0
    } else {
        0.0
    };
    let u2 = chains.iter().flatten().map(|x| x * x).sum::<f64>() / nf.max(1.0);
    let ll0 = -0.5 * nf * ((std::f64::consts::TAU * u2.max(1e-300)).ln() + 1.0);
    GoodnessOfFit {
        n,
        ks_distance: ks,
        ks_p_value: ks_p_value(ks, n),
        pit_lag1_correlation: r1,
        log_lr_no_turning: ll - ll0,
        noise_at_floor: h.var <= 1.5 * rel_floor * h.mu * h.mu,
        tail_fraction,
        tail_excess_z,
    }
}

/// Gradient and Hessian of `f` at `p` by central differences (relative step 1e-3 on mu,
/// absolute 1e-3 on the log parameters); `f0 = f(p)`.
fn grad_hess(
    f: &dyn Fn([f64; 3]) -> f64,
    p: [f64; 3],
    f0: f64,
) -> (nalgebra::Vector3<f64>, nalgebra::Matrix3<f64>) {
    let steps = [1e-3 * p[0].abs().max(1e-9), 1e-3, 1e-3];
    let mut g = nalgebra::Vector3::zeros();
    let mut hess = nalgebra::Matrix3::<f64>::zeros();
    for i in 0..3 {
        let mut pp = p;
        let mut pm = p;
        pp[i] += steps[i];
        pm[i] -= steps[i];
        let (fp, fm) = (f(pp), f(pm));
        g[i] = (fp - fm) / (2.0 * steps[i]);
        hess[(i, i)] = (fp - 2.0 * f0 + fm) / (steps[i] * steps[i]);
        for j in 0..i {
            let mut acc = 0.0;
            for (si, sj, sg) in [
                (1.0, 1.0, 1.0),
                (1.0, -1.0, -1.0),
                (-1.0, 1.0, -1.0),
                (-1.0, -1.0, 1.0),
            ] {
                let mut q = p;
                q[i] += si * steps[i];
                q[j] += sj * steps[j];
                acc += sg * f(q);
            }
            let v = acc / (4.0 * steps[i] * steps[j]);
            hess[(i, j)] = v;
            hess[(j, i)] = v;
        }
    }
    (g, hess)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact chord shortening against the double integral it stands for,
    /// (2 / T^2) int_0^T (T - u) e^(-D_R u) cos(alpha u) du, by Simpson's rule, on both
    /// sides of the switch between the series and the closed form.
    #[test]
    fn exact_shortening_is_the_chord_integral() {
        for (dr, alpha, frames) in [
            (12.0, 30.0, 4.0),
            (12.0, 30.0, 1.0),
            (0.32, 0.8, 4.0),
            (3.0, 0.5, 0.1),
            (50.0, 200.0, 8.0),
        ] {
            let dt = 1.0 / 1067.0;
            let t = frames * dt;
            let n = 2000;
            let h = t / n as f64;
            let g = |u: f64| (t - u) * (-dr * u).exp() * (alpha * u).cos();
            let mut acc = g(0.0) + g(t);
            for i in 1..n {
                acc += g(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
            }
            let want = 2.0 / (t * t) * acc * h / 3.0;
            let got = shortening_exact(dt, dr, alpha)(frames);
            assert!(
                (got - want).abs() < 1e-12,
                "{dr} {alpha} {frames}: {got} {want}"
            );
            // To first order in D_R T (and second in alpha T) it is the per-track one.
            if alpha * t < 0.2 {
                let first = shortening(dt, dr, alpha)(frames);
                assert!((got - first).abs() < (dr * t).powi(2) / 10.0 + 1e-9);
            }
        }
    }

    /// Without switching (lambda ~ 0) and with the sign plain from the data (a chain's
    /// summed drift is 30 of its noise sd's), the HMM is a Gaussian of mean mu and variance v, whose
    /// observed information in ln mu and ln v is exact: mu^2 n / v - mu sum(x - mu) / v
    /// and sum (x - mu)^2 / (2 v), with cross term mu sum(x - mu) / v.
    #[test]
    fn increment_information_is_the_gaussian_one_without_switching() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mu, var, delta): (f64, f64, f64) = (0.3, 0.04, 0.01);
        let chains: Vec<Vec<f64>> = (0..5)
            .map(|_| {
                (0..400)
                    .map(|_| {
                        let z: f64 = StandardNormal.sample(&mut rng);
                        mu + var.sqrt() * z
                    })
                    .collect()
            })
            .collect();
        let x: Vec<f64> = chains.iter().flatten().copied().collect();
        let n = x.len() as f64;
        let s1: f64 = x.iter().map(|x| x - mu).sum();
        let s2: f64 = x.iter().map(|x| (x - mu).powi(2)).sum();
        let want = [
            mu * mu * n / var - mu * s1 / var,
            s2 / (2.0 * var),
            mu * s1 / var,
        ];
        let got = heading_increment_information(&chains, delta, mu / delta, 1e-9, var);
        for (k, (g, w)) in [got[0][0], got[2][2], got[0][2]]
            .iter()
            .zip(want)
            .enumerate()
        {
            assert!((g - w).abs() < 2e-3 * want[0], "entry {k}: {g} against {w}");
        }
        // The fit on the same increments finds the Gaussian's own estimates.
        let f = fit_heading_increments(&chains, delta, &Default::default()).unwrap();
        let mean = x.iter().sum::<f64>() / n;
        let v = x.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!((f.alpha * delta / mean - 1.0).abs() < 1e-3, "{f:?}");
        assert!((f.noise_var / v - 1.0).abs() < 1e-2, "{f:?}");
    }

    /// Student's t 97.5 % quantiles from the tables.
    #[test]
    fn t_quantiles_match_the_tables() {
        for (nu, want, tol) in [
            (3.0, 3.182, 0.025),
            (5.0, 2.571, 4e-3),
            (7.0, 2.365, 1.5e-3),
            (19.0, 2.093, 1e-3),
            (100.0, 1.984, 1e-3),
            (1e9, 1.960, 1e-3),
        ] {
            let got = t_quantile_975(nu);
            assert!((got - want).abs() < tol, "nu {nu}: {got} against {want}");
        }
    }
}
