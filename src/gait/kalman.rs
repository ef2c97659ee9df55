//! State-space likelihood of the switching model on the positions themselves, for
//! tracks with localisation noise (issue 10 item 3).
//!
//! ## Model
//! The supplement's head model (eq. SDE2) sampled every frame dt: the head moves at
//! speed v along its heading theta, which turns at s alpha (s = +-1, flipping at rate
//! lambda) and diffuses with D_R; each recorded position is the true one plus
//! independent Gaussian noise of sd sigma per coordinate. Over one frame, with the
//! heading at mid-frame phi = theta + s alpha dt / 2 + w1,
//!
//!   x' = x + A cos phi,  y' = y + A sin phi,  theta' = theta + s alpha dt + 3 w1 / 2 + w2,
//!
//! A = v dt sin(alpha dt / 2) / (alpha dt / 2) (the chord of the arc turned in a
//! frame). phi is the direction of the frame's chord: its diffusive part w1 is the
//! frame's mean of the rotational Brownian path B (variance 2 D_R dt / 3), and the
//! heading's increment B(dt) is 3 w1 / 2 (its regression on the mean, covariance
//! D_R dt) plus an independent w2 of variance D_R dt / 2. Taking phi as the heading at
//! mid-frame instead (w1 of variance D_R dt, no shared part) makes successive chord
//! directions white where they are positively correlated (lag-1 covariance D_R dt /
//! 3), which the fit on noise-free tracks turned into turning and fast switching
//! (alpha +70 %, gamma -85 % at D_R / alpha = 0.1, 30 frames/s).
//! The turning sign is a two-state Markov chain flipping with probability
//! q = (1 - exp(-2 lambda dt)) / 2 between frames (an odd number of Poisson switches);
//! a switch inside a frame is moved to its end, which shifts that frame's heading by
//! at most alpha dt / 2.
//!
//! ## Filter: why this design
//! The chord-increment HMM ([`super::likelihood`]) turns positions into heading
//! increments first; with sigma a third of a frame's step each one-frame heading
//! carries ~0.5 rad of error, neighbouring increments share it (lag-1 correlation
//! -1/2) and the white-noise HMM reads it as switching. Here the positions are the
//! observations, so the localisation noise is where the model has it and nothing is
//! correlated that the model does not know about.
//!
//! The hidden state is (x, y, theta) and the sign s. It is filtered by an interacting
//! multiple model filter (IMM: one Gaussian per sign, mixed through the two-state
//! chain every frame, weights updated by each Gaussian's predictive likelihood), which
//! is the exact forward algorithm of the sign chain except that each sign's posterior
//! is collapsed to one Gaussian every frame. Each Gaussian is propagated by exact
//! moment matching rather than linearisation: for phi ~ N(m, P),
//! E cos phi = exp(-P/2) cos m, E cos^2 phi, E sin phi cos phi likewise in closed form,
//! and Cov(x, cos phi) = -Cov(x, phi) E sin phi (Stein's lemma), so the predicted mean
//! and covariance of (x', y', theta') are those of the model given a Gaussian state,
//! with no Jacobian error (an extended Kalman filter would place the head a factor
//! exp(-P/2) too far along its heading when the heading is uncertain, biasing v up).
//! The update is linear (positions are observed directly), hence exact. A particle
//! filter would remove the Gaussian collapse but make the likelihood random and
//! non-smooth in the parameters; the IMM likelihood is deterministic and smooth,
//! which Newton's method and the observed information need.
//!
//! ## Filter: merging or pruning (tracks without rotational noise)
//! Each frame the IMM merges into the dominant sign's Gaussian the branch that
//! switched away and back (weight about q^2, heading several alpha dt off): moment
//! matching shifts its heading toward the other sign by weight x distance, always the
//! same way within a run. With rotational diffusion the heading's own spread absorbs
//! that; with D_R at its floor it does not, and the plain filter's likelihood peaked at
//! an eighth of the true lambda (gamma 3-5 times too high; BENCHMARKS.md). A run-length
//! (fixed-lag) filter that keeps hypotheses apart by the frames since their last
//! switch, up to K, and merges only older ones (the test module `reduction`; K + 1
//! times the cost) peaks at the truth at K = 16 (at K = 4 still at half of it at
//! sigma = step / 3), so the collapse is the defect, and merging late enough is too
//! dear. [`KalmanOptions::prune_hypotheses`] instead reduces each two-component
//! mixture by choosing softly between merging and pruning (`reduce`: Runnalls' bound
//! on the merge's discrimination against the pruning's -ln(1 - w)), and gives the
//! branch that switches in a frame the spread of the switch's place in it ((alpha
//! dt)^2 / 3 on the heading; without it the pruned filter loses track at switches when
//! sigma is small: its likelihood fell 150-500 below the plain one at sigma = step /
//! 20, erratically in lambda).
//! Its lambda scan peaks where the run-length filter's does, 16-55 log-units below it
//! on 120 s tracks (the test). Tried and dropped: GPB2 (merging after the update) alone
//! peaked at 2 and 1/4 of lambda; the switch's mean heading offset besides its spread
//! raised the likelihood at a third of a step and lowered it at a twentieth.
//!
//! It is not the default: with D_R / alpha = 0.1 the pruned fit, like the run-length
//! filter at K = 16 (6 tracks each, per track within 3 points of each other), gives
//! gamma 5-7 points lower than the plain IMM at sigma = step / 3, and the noise floor
//! then fails (seeds 1-3: gamma down to -16 and -23 %, coverage 245 of 288): the plain
//! filter's collapse error was offsetting a lambda bias of the model that remains
//! unexplained. So [`fit_state_space_refit_at_floor`] fits the plain filter and refits
//! with pruning only where D_R comes out at its floor, which is where the plain
//! filter is known to fail.
//!
//! ## The noise-free limit: a radial model error
//! The fit used to fail on exactly recorded positions (sigma = 0: alpha +62 %, gamma
//! -80 %, lambda 10-30 times too high, at D_R / alpha = 0.1, 30 frames/s), and it did
//! so on tracks drawn from this module's own chord model as well (switches at frame
//! ends, chord directions and lengths exactly as above: alpha +60 %, lambda x 14), so
//! the cause is the filter's Gaussian form, not the chord model, the within-frame
//! switches or the synthetic tracks. The displacement of a frame lies on a circle: its
//! component along the predicted chord direction (radial) is A cos(phi - m), a
//! deterministic function of the across (lateral) one, and skewed (it never exceeds
//! A). A Gaussian of the same mean and covariance treats it as independent evidence on
//! the heading's spread P (its variance A^2 P^2 / 2 is what sigma = 0 leaves), and the
//! likelihood rose by about 0.1 a frame (400-600 per 120 s track) by fast switching,
//! which changes P. The frame-displacement covariance does not degenerate (the radial
//! variance stays positive through P) and sigma goes to its floor as it should; the
//! exact first and second moments of the displacement are those the filter uses to
//! first order in D_R dt (the lag-1 covariance of chord directions, D_R dt / 3, is
//! matched exactly).
//!
//! The filter therefore adds a radial model-error variance (0.5 v dt)^2 along each
//! sign's predicted chord direction: the radial component then carries the speed (its
//! mean) and little else, and the heading is learnt from the lateral one, where the
//! Gaussian form is accurate (sin(phi - m) ~ phi - m at the spreads met). On the
//! filter's own model at sigma = 0 this gives alpha +2 %, lambda -4 % (8 tracks of
//! 120 s, the unit test below); on `synth` tracks, the table in BENCHMARKS.md. On
//! `synth` tracks at gamma 0.68 (12 of 120 s, medians), radial sds of 0.05, 0.15, 0.5
//! and 1 step gave lambda +34, +18, +15 and +19 % at sigma = 0, and none, 0.15, 0.4,
//! 0.5 and 1 step gave +27, +23, +17, +19 and +17 % at sigma = step / 3: the radial
//! channel biased the noisy fits too, and 0.5 sits on the plateau. The price is that
//! sigma is then learnt from the lateral component alone (-10 % at a third of a step,
//! was -0.4 %). What remains of lambda's bias at gamma 0.68 (+15 to +19 % on `synth`
//! tracks; +8 % on the filter's own model at sigma = step / 3 without the floor, not
//! re-measured with it) is not explained.
//!
//! An exact alternative, measured but not the default
//! ([`KalmanOptions::exact_frame_update`], 2026-12-17): given the chord direction phi
//! a frame is linear-Gaussian (the position before it and the heading after it are
//! jointly Gaussian with phi, the chord A u(phi) is fixed, the observation adds the
//! localisation noise and the chord length's spread along u(phi)), so p(z) and the
//! posterior are a one-dimensional integral over phi of Kalman updates;
//! `chord_update` does it by 7-point Gauss-Hermite about the mode of phi's posterior
//! (a fixed `MODE_ITER` Gauss-Newton steps, so the likelihood stays smooth) and
//! moment-matches the nodes' posteriors; it matches importance sampling of one frame
//! (test `chord_update_matches_importance_sampling`). At sigma = step / 3 with pruning
//! it confirms the radial model error as the cause of the floor point's biases: sigma
//! -0.2 to -0.8 % (was -10 to -11 %), gamma -12.7 to +0.9 % (the pruned filter was
//! -23 to -5 %), coverage 263 of 288 over seeds 1-3 (245 pruned, 257 plain before),
//! v at 480 s +5e-4 (was -8.4e-4; its intervals cover 9-10 of 12, were 4-7). But on
//! noise-free tracks of the own model (the test below) it fits fast switching: alpha
//! +114 %, lambda x 106 (not diagnosed; not the quadrature: `chord_update` matches a
//! brute-force integral over phi at sigma 1e-4 step, test
//! `chord_update_matches_the_integral_at_small_noise`, and the fit still fails), and it
//! costs about 5.6 times the Gaussian update. BENCHMARKS.md has the tables.
//!
//! ## Fit
//! (ln alpha, ln lambda, ln v, ln D_R, ln sigma) maximise the filter's log-likelihood,
//! summed over a track's segments (pooled fits sum over tracks), by damped Newton
//! steps on central-difference derivatives, started from the chord-increment fit with
//! a scan over alpha (that fit's alpha is too low under heavy noise) and lambda.
//! Every rate is fitted on the log scale, so the 95 % intervals, x exp(+-1.96 se(ln
//! x)), stay positive; gamma's uses the alpha-lambda covariance. D_R and sigma have
//! floors (D_R dt >= 1e-8 rad^2, sigma >= 1e-4 of a frame's step); at a floor no
//! interval is given. The heading of each segment starts
//! from the chord to the first position at least five noise sds away, and the
//! likelihood counts the positions after it (a fixed set, the same for all
//! parameters). Translational diffusion D_T is not in this model.
//! Newton starts from the best of the chord fit (with alpha scaled by 0.7-5 and lambda
//! by 0.5-2) and a coarse grid (alpha dt 0.01-0.16 rad, gamma 1/4-1, D_R / alpha
//! 0.05-0.8): under heavy noise the chord fit's alpha can be near zero and Newton
//! then stays in the no-turning basin. It still did from starts whose speed fits only
//! with the turning taken up by rotational diffusion (those beat every grid point, which
//! keeps the start's v): 9 of 216 noisy floor fits over seeds 1-3, alpha 2e-5 to 3e-3
//! for a true 2, most of them with information intervals and no word (BENCHMARKS.md,
//! "The state-space fit's no-turning basin"). So a fit turning less than a loop (or
//! under 0.01 rad a frame) is run again from the grid's best point, and the higher
//! maximum is kept if its turning sign persists (at most a quarter of frames flipping:
//! faster flipping is rotational diffusion in another form); `model_note` says which
//! happened.
//!
//! ## Intervals
//! The filter's likelihood is an approximation (Gaussian collapse, the radial model
//! error), so the observed information alone can be too optimistic, as it was before
//! the radial model error (alpha's intervals covered 5-6 of 12 floor tracks). Each
//! variance is the larger of the model-based one ((-H)^-1) and the robust (sandwich)
//! one, H^-1 J H^-1 with J the Newey-West long-run covariance of the per-frame scores
//! (Bartlett weights over 30 frames, about a switching time at the floor's rates), so
//! neither a misspecified likelihood nor a noisy J narrows an interval. On the floor
//! tracks the two agree closely (one coverage count of 96 changed).
//!
//! Where the information is not negative definite (or gives no positive variance for
//! a parameter), each interval is a profile-likelihood one: the values of the
//! parameter's log where twice the log-likelihood, maximised over the other
//! parameters (the same Newton iteration, started from the neighbouring profile
//! point), falls 3.84 below the maximum; found by outward steps, then regula falsi
//! on the signed root of the drop, each end searched to a factor e^6 of the estimate
//! and otherwise reported unbounded (no interval, and `intervals.note` says which
//! end). gamma's profile holds ln alpha - ln lambda; each of its points starts from
//! the better of its neighbour's maximiser and that point with alpha held (lambda
//! moved by the step), since a track can pin alpha hundreds of times more tightly
//! than lambda and Newton stalled on that ridge (`profile_point`). On the noise-floor tracks the
//! information failed only where Newton had stopped short of the maximum (a saddle
//! or ridge: 10 of 216 fits at sigma >= 0.1 step, the fit reporting convergence):
//! the first profile points then lie far above the fit (540 log-likelihood units on
//! the test's track), so a profile point more than 0.05 above it restarts the fit
//! from there (at most 3 times), and the intervals are then the information's
//! again. Profile intervals for every parameter (`KalmanOptions::profile_all`) agree
//! with the information's to a few per cent of their width on a floor track but cost
//! about 17 times the fit (BENCHMARKS.md), so they are the fallback only.
//! The searches have budgets in likelihood evaluations, not time, so results stay
//! deterministic ([`PROFILE_END_BUDGET`] an end, [`PROFILE_FIT_BUDGET`] over all of a
//! fit's profiles and restarts; [`KalmanOptions`]): a parameter the track hardly
//! informs (alpha near 0 on a fit stuck in the no-turning basin) has a flat profile,
//! cheap points but many of them, and an end past its budget is reported missing
//! with a note saying which budget ran out.
//! [`Intervals`] records which method gave them, why any is missing, and the
//! evaluations the profiles took.
//!
//! The refit with the sign hypotheses pruned, where D_R sits at its floor
//! ([`fit_state_space_refit_at_floor`]), reports no lambda or gamma interval: there
//! the likelihood's own lambda is off-centre and scatters twice as far as either
//! variance says, which neither a longer score window (HAC_LAG up to 960 frames)
//! nor the profile likelihood (over D_R >= its floor or with D_R held) corrected
//! (that function's doc; BENCHMARKS.md). With D_R held at the floor the information
//! of the others is the right one in principle: at a boundary, the estimate's
//! conditional law where D_R lands on it is that of the fit with D_R fixed (the
//! projection of the unconstrained normal limit); measured, freeing D_R in the
//! profile moved twice the drop at the true lambda by more than 0.8 on 2 of 71 tracks
//! and its coverage by one (19 against 18 of 35 at gamma 0.68, 29 of 36 at 0.36).
//!
//! ## Accuracy (BENCHMARKS.md, "localisation noise")
//! At 30 frames/s, D_R / alpha = 0.1, 12 tracks of 120 s and sigma from 0 to a third
//! of a frame's step: alpha -0.4 to +4.8 %, gamma -6 to -12 %, v within 0.1 %, sigma
//! -4 to -10 %; the 95 % intervals of alpha, lambda, gamma and v cover the truth in 86
//! of 96 cases at sigma = step / 3 (seed 1; 257 of 288, 89 %, over seeds 1-3; 82 and
//! 250 before the restart from a profile point). On the noise-free
//! recovery tracks (100 rad, 1067 and 30 frames/s) it is worse than the chord HMM: it
//! stays at its start without rotational noise and is off by up to +98 % in lambda
//! with it. Hence the default `auto` ([`auto_prefers_state_space`]): this fit only
//! where the positions' own noise estimate reaches [`AUTO_NOISE_STEP_FRACTION`] of a
//! frame's step.

// Small fixed-size matrix algebra reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use super::likelihood::{GoodnessOfFit, LikelihoodFailure, LikelihoodFit};
use super::tracks::Segment;
use nalgebra::{SMatrix, SVector};

const NP: usize = 5;
type Vec5 = SVector<f64, NP>;
type Mat5 = SMatrix<f64, NP, NP>;

/// Standard deviation of the radial model error, as a fraction of a frame's step v dt
/// (module doc, "The noise-free limit").
const RADIAL_MODEL_SD: f64 = 0.5;

/// Model parameters on their natural scale.
#[derive(Debug, Clone, Copy)]
struct Params {
    alpha: f64,
    lambda: f64,
    speed: f64,
    rot: f64,
    sigma: f64,
}

impl Params {
    fn from_log(p: &Vec5) -> Params {
        Params {
            alpha: p[0].exp(),
            lambda: p[1].exp(),
            speed: p[2].exp(),
            rot: p[3].exp(),
            sigma: p[4].exp(),
        }
    }
}

/// One sign's Gaussian: mean (x, y, theta) and covariance.
#[derive(Debug, Clone, Copy)]
struct Gauss {
    m: [f64; 3],
    p: [[f64; 3]; 3],
}

/// Per-frame output of a filter pass, for the goodness of fit and the state plot.
#[derive(Default)]
struct Trace {
    /// P(s = +1 | positions up to the frame), per segment, per frame.
    prob: Vec<Vec<f64>>,
    /// Predictive transform of the innovation across the predicted heading.
    pit: Vec<f64>,
    /// Each frame's log predictive density, per segment (for the robust covariance).
    terms: Vec<Vec<f64>>,
}

/// The predictive moments of the next frame under sign `s` (exact for a Gaussian state
/// and the chord model of the module doc); `dr_dt` = D_R dt, `len_var` the variance of
/// the chord's length along the mean chord direction.
fn predict(g: &Gauss, s: f64, a_len: f64, half_turn: f64, dr_dt: f64, len_var: f64) -> Gauss {
    let [mx, my, mt] = g.m;
    let p = &g.p;
    let mphi = mt + s * half_turn;
    let pphi = p[2][2] + 2.0 * dr_dt / 3.0;
    // Cov(theta', phi) = P_tt + (3/2) var w1.
    let ctp = p[2][2] + dr_dt;
    let e1 = (-0.5 * pphi).exp();
    let (sn, cs) = mphi.sin_cos();
    let (c, sv) = (e1 * cs, e1 * sn);
    let e = (-pphi).exp();
    let one_m_e = -(-pphi).exp_m1();
    let (s2, c2) = (2.0 * mphi).sin_cos();
    let vcc = 0.5 * one_m_e * (1.0 - c2 * e);
    let vss = 0.5 * one_m_e * (1.0 + c2 * e);
    let vcs = -0.5 * s2 * e * one_m_e;
    let (pxf, pyf) = (p[0][2], p[1][2]);
    let a = a_len;
    let mut q = [[0.0; 3]; 3];
    q[0][0] = p[0][0] + a * a * vcc - 2.0 * a * pxf * sv;
    q[1][1] = p[1][1] + a * a * vss + 2.0 * a * pyf * c;
    q[0][1] = p[0][1] + a * pxf * c - a * pyf * sv + a * a * vcs;
    q[0][2] = pxf - a * ctp * sv;
    q[1][2] = pyf + a * ctp * c;
    q[2][2] = p[2][2] + 2.0 * dr_dt;
    q[0][0] += len_var * cs * cs;
    q[1][1] += len_var * sn * sn;
    q[0][1] += len_var * cs * sn;
    q[1][0] = q[0][1];
    q[2][0] = q[0][2];
    q[2][1] = q[1][2];
    Gauss {
        m: [mx + a * c, my + a * sv, mt + 2.0 * s * half_turn],
        p: q,
    }
}

/// Kalman update by the position (x, y) with noise covariance `r` (xx, xy, yy); returns the updated
/// Gaussian and the log predictive density of the observation.
fn update(g: &Gauss, z: [f64; 2], r: [f64; 3]) -> (Gauss, f64) {
    let p = &g.p;
    let (s00, s01, s11) = (p[0][0] + r[0], p[0][1] + r[1], p[1][1] + r[2]);
    let det = (s00 * s11 - s01 * s01).max(1e-300);
    let (i00, i01, i11) = (s11 / det, -s01 / det, s00 / det);
    let nu = [z[0] - g.m[0], z[1] - g.m[1]];
    let maha = nu[0] * (i00 * nu[0] + i01 * nu[1]) + nu[1] * (i01 * nu[0] + i11 * nu[1]);
    let ll = -(std::f64::consts::TAU).ln() - 0.5 * det.ln() - 0.5 * maha;
    // K = P[:, 0..2] S^-1
    let mut k = [[0.0; 2]; 3];
    for (i, ki) in k.iter_mut().enumerate() {
        ki[0] = p[i][0] * i00 + p[i][1] * i01;
        ki[1] = p[i][0] * i01 + p[i][1] * i11;
    }
    let mut out = *g;
    for i in 0..3 {
        out.m[i] += k[i][0] * nu[0] + k[i][1] * nu[1];
        for j in 0..3 {
            out.p[i][j] = p[i][j] - (k[i][0] * p[0][j] + k[i][1] * p[1][j]);
        }
    }
    for i in 0..3 {
        for j in 0..i {
            let v = 0.5 * (out.p[i][j] + out.p[j][i]);
            out.p[i][j] = v;
            out.p[j][i] = v;
        }
    }
    (out, ll)
}

/// Gauss-Hermite abscissae (non-negative half) and weights of the 7-point rule for the
/// weight exp(-t^2), for `chord_update`'s integral over the chord direction.
const GH_T: [f64; 4] = [
    0.0,
    0.816_287_882_858_964_7,
    1.673_551_628_767_471_4,
    2.651_961_356_835_233_5,
];
const GH_W: [f64; 4] = [
    0.810_264_617_556_807_3,
    0.425_607_252_610_127_8,
    0.054_515_582_819_127_03,
    0.000_971_781_245_099_519_2,
];

/// Gauss-Newton iterations for the mode of the chord direction's posterior (fixed, so
/// that the likelihood stays smooth in the parameters; each contracts the error by
/// about |1 - |z - x| / A|, so six leave under 1e-3 of its width at a third of a
/// step and machine precision without noise).
const MODE_ITER: usize = 6;

/// One frame's prediction and update together under sign `s`, for the state `g` before
/// the frame (module doc, "The noise-free limit", and
/// [`KalmanOptions::exact_frame_update`]): given the chord direction phi
/// the frame is linear-Gaussian, so the predictive density of the position `z` and the
/// posterior are a one-dimensional integral over phi, done by 7-point Gauss-Hermite
/// about the mode of phi's posterior. Returns the posterior Gaussian (moment-matched
/// over the nodes) and ln p(z).
#[allow(clippy::too_many_arguments)]
fn chord_update(
    g: &Gauss,
    s: f64,
    z: [f64; 2],
    a: f64,
    half_turn: f64,
    dr_dt: f64,
    len_var: f64,
    r: f64,
) -> (Gauss, f64) {
    let p = &g.p;
    let mphi = g.m[2] + s * half_turn;
    let pphi = (p[2][2] + 2.0 * dr_dt / 3.0).max(1e-300);
    // (x, y, theta') given phi: mean m0 + k (phi - mphi), covariance cc.
    let c = [p[0][2], p[1][2], p[2][2] + dr_dt];
    let k = [c[0] / pphi, c[1] / pphi, c[2] / pphi];
    let m0 = [g.m[0], g.m[1], g.m[2] + 2.0 * s * half_turn];
    let mut cc = [[0.0; 3]; 3];
    for i in 0..2 {
        for j in 0..2 {
            cc[i][j] = p[i][j] - c[i] * c[j] / pphi;
        }
        // p_i2 - p_i2 (p22 + D_R dt) / pphi, without the cancellation.
        cc[i][2] = -p[i][2] * dr_dt / (3.0 * pphi);
        cc[2][i] = cc[i][2];
    }
    // p22 + 2 D_R dt - (p22 + D_R dt)^2 / pphi, likewise.
    cc[2][2] = (2.0 * p[2][2] * dr_dt + dr_dt * dr_dt) / (3.0 * pphi);
    // The position's covariance given phi, plus localisation noise and the chord
    // length's spread along phi.
    let s_of = |sn: f64, cs: f64| {
        [
            cc[0][0] + r + len_var * cs * cs,
            cc[0][1] + len_var * cs * sn,
            cc[1][1] + r + len_var * sn * sn,
        ]
    };
    let inv2 = |sm: [f64; 3]| {
        let det = (sm[0] * sm[2] - sm[1] * sm[1]).max(1e-300);
        ([sm[2] / det, -sm[1] / det, sm[0] / det], det)
    };
    // Mode of phi's posterior by Gauss-Newton, the covariance taken at each iterate's
    // chord direction (held at the mean chord instead, a position off the mean chord
    // and off the chord's length by more than its spread put the mode many posterior
    // widths off when the localisation noise is small: test
    // `chord_update_matches_the_integral_at_small_noise`).
    let gn = |d: f64| {
        let (sn, cs) = (mphi + d).sin_cos();
        let (si, _) = inv2(s_of(sn, cs));
        let quad = |u: [f64; 2], v: [f64; 2]| {
            u[0] * (si[0] * v[0] + si[1] * v[1]) + u[1] * (si[1] * v[0] + si[2] * v[1])
        };
        let e = [
            z[0] - m0[0] - k[0] * d - a * cs,
            z[1] - m0[1] - k[1] * d - a * sn,
        ];
        // de/dd = -j
        let j = [k[0] - a * sn, k[1] + a * cs];
        (d / pphi - quad(j, e), 1.0 / pphi + quad(j, j))
    };
    let mut d = 0.0;
    for _ in 0..MODE_ITER {
        let (grad, h) = gn(d);
        d = (d - grad / h).clamp(-std::f64::consts::PI, std::f64::consts::PI);
    }
    let width = std::f64::consts::SQRT_2 / gn(d).1.sqrt();
    let ln_tau = std::f64::consts::TAU.ln();
    let mut lw = [0.0; 7];
    let mut mean = [[0.0; 3]; 7];
    let mut cov = [[[0.0; 3]; 3]; 7];
    for n in 0..7 {
        let (t, w) = match n {
            0..=2 => (-GH_T[3 - n], GH_W[3 - n]),
            _ => (GH_T[n - 3], GH_W[n - 3]),
        };
        let dn = d + width * t;
        let (sn, cs) = (mphi + dn).sin_cos();
        let mc = [m0[0] + k[0] * dn, m0[1] + k[1] * dn, m0[2] + k[2] * dn];
        let (i, det) = inv2(s_of(sn, cs));
        let nu = [z[0] - mc[0] - a * cs, z[1] - mc[1] - a * sn];
        let maha = nu[0] * (i[0] * nu[0] + i[1] * nu[1]) + nu[1] * (i[1] * nu[0] + i[2] * nu[1]);
        let prior = -0.5 * dn * dn / pphi - 0.5 * (ln_tau + pphi.ln());
        lw[n] = w.ln() + t * t + prior - ln_tau - 0.5 * det.ln() - 0.5 * maha;
        // Kalman update of (x', y', theta') given phi (the chord added to the position,
        // its length's spread to the position's covariance).
        let mut pc = cc;
        pc[0][0] += len_var * cs * cs;
        pc[0][1] += len_var * cs * sn;
        pc[1][0] = pc[0][1];
        pc[1][1] += len_var * sn * sn;
        let mp = [mc[0] + a * cs, mc[1] + a * sn, mc[2]];
        for row in 0..3 {
            let k0 = pc[row][0] * i[0] + pc[row][1] * i[1];
            let k1 = pc[row][0] * i[1] + pc[row][1] * i[2];
            mean[n][row] = mp[row] + k0 * nu[0] + k1 * nu[1];
            for col in 0..3 {
                cov[n][row][col] = pc[row][col] - (k0 * pc[0][col] + k1 * pc[1][col]);
            }
        }
    }
    let lmax = lw.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let wsum: f64 = lw.iter().map(|l| (l - lmax).exp()).sum();
    let ll = width.ln() + lmax + wsum.ln();
    let mut out = Gauss {
        m: [0.0; 3],
        p: [[0.0; 3]; 3],
    };
    let om = lw.map(|l| (l - lmax).exp() / wsum);
    for n in 0..7 {
        for row in 0..3 {
            out.m[row] += om[n] * mean[n][row];
        }
    }
    for n in 0..7 {
        let dm = [
            mean[n][0] - out.m[0],
            mean[n][1] - out.m[1],
            mean[n][2] - out.m[2],
        ];
        for row in 0..3 {
            for col in 0..3 {
                out.p[row][col] += om[n] * (cov[n][row][col] + dm[row] * dm[col]);
            }
        }
    }
    for row in 0..3 {
        for col in 0..row {
            let v = 0.5 * (out.p[row][col] + out.p[col][row]);
            out.p[row][col] = v;
            out.p[col][row] = v;
        }
    }
    (out, ll)
}

/// Moment-matched mixture of two Gaussians with weights w (summing to 1).
fn mix(a: &Gauss, b: &Gauss, wa: f64) -> Gauss {
    let wb = 1.0 - wa;
    let mut out = Gauss {
        m: [0.0; 3],
        p: [[0.0; 3]; 3],
    };
    for i in 0..3 {
        out.m[i] = wa * a.m[i] + wb * b.m[i];
    }
    let da: Vec<f64> = (0..3).map(|i| a.m[i] - out.m[i]).collect();
    let db: Vec<f64> = (0..3).map(|i| b.m[i] - out.m[i]).collect();
    for i in 0..3 {
        for j in 0..3 {
            out.p[i][j] = wa * (a.p[i][j] + da[i] * da[j]) + wb * (b.p[i][j] + db[i] * db[j]);
        }
    }
    out
}

/// ln det of a 3 x 3 covariance (floored, so a degenerate one gives a large negative
/// number rather than NaN).
fn logdet3(p: &[[f64; 3]; 3]) -> f64 {
    let d = p[0][0] * (p[1][1] * p[2][2] - p[1][2] * p[2][1])
        - p[0][1] * (p[1][0] * p[2][2] - p[1][2] * p[2][0])
        + p[0][2] * (p[1][0] * p[2][1] - p[1][1] * p[2][0]);
    d.max(1e-300).ln()
}

/// The IMM's one-Gaussian reduction of a two-component mixture (weights `wa`, 1 -
/// `wa`), choosing softly between merging the two and pruning one (module doc,
/// "Filter: merging or pruning"). Merging costs at most Runnalls' bound
/// B = (ln det P_merged - wa ln det P_a - wb ln det P_b) / 2 in discrimination,
/// pruning a component of weight w costs -ln(1 - w); each component's weight is
/// scaled by 1 / (1 + B / prune cost), so a component is kept in the merge when it is
/// cheap to merge (close to the other, or heavy) and dropped when the merge would
/// cost more than dropping it. Smooth in the parameters (no hard threshold), and the
/// moment-matched merge where the two are close.
fn reduce(a: &Gauss, b: &Gauss, wa: f64) -> Gauss {
    let wb = 1.0 - wa;
    if wa <= 0.0 || wb <= 0.0 {
        return mix(a, b, wa);
    }
    let merged = mix(a, b, wa);
    let cost = 0.5 * (logdet3(&merged.p) - wa * logdet3(&a.p) - wb * logdet3(&b.p));
    if cost.is_nan() || cost <= 0.0 {
        return merged;
    }
    // -ln(1 - w), accurate for the tiny weights of a double switch.
    let keep = |w: f64| 1.0 / (1.0 + cost / -(-w).ln_1p());
    let (xa, xb) = (wa * keep(wa), wb * keep(wb));
    mix(a, b, xa / (xa + xb))
}

/// Where the likelihood of a segment starts: the first frame at least `min_dist` from
/// the first position (its chord gives the starting heading), or `None` if the segment
/// has fewer than 8 frames after it.
fn start_frame(s: &Segment, min_dist: f64) -> Option<usize> {
    let n = s.len();
    let cap = n.min(64);
    let mut k = (1..cap).find(|&i| (s.x[i] - s.x[0]).hypot(s.y[i] - s.y[0]) >= min_dist)?;
    k = k.max(1);
    (n > k + 8).then_some(k)
}

/// The data of a fit: segments, frame interval and each segment's start frame.
struct Data<'a> {
    segs: Vec<(&'a Segment, usize)>,
    dt: f64,
    n_obs: usize,
    /// [`KalmanOptions::prune_hypotheses`].
    prune: bool,
    /// [`KalmanOptions::exact_frame_update`].
    exact: bool,
}

/// One frame of the model at given parameters, shared by the filter and the test-only
/// run-length filter so both see exactly the same chord, start and noise.
struct FrameModel {
    ad: f64,
    dr_dt: f64,
    a_len: f64,
    len_var: f64,
    half_turn: f64,
    switch_var: f64,
    q: f64,
    r: f64,
    lon_extra: f64,
    exact: bool,
}

impl FrameModel {
    fn new(d: &Data, par: &Params) -> FrameModel {
        let dt = d.dt;
        let ad = par.alpha * dt;
        let dr_dt = par.rot * dt;
        // The chord is shortened by the heading's wander about its mean within the frame
        // (E int (B - mean B)^2 = D_R dt / 3 over the frame, so cos averages to
        // 1 - D_R dt / 6), and its length fluctuates by about as much again.
        let a_len = par.speed
            * dt
            * if ad.abs() > 1e-12 {
                (0.5 * ad).sin() / (0.5 * ad)
            } else {
                1.0
            }
            * (1.0 - dr_dt / 6.0);
        FrameModel {
            ad,
            dr_dt,
            a_len,
            len_var: 2.0 * (a_len * dr_dt / 6.0).powi(2),
            half_turn: 0.5 * ad,
            // A switch at a uniform place u in the frame, moved to its end, leaves the
            // frame's end heading off by 2 alpha u: a spread of (alpha dt)^2 / 3 about
            // its middle.
            switch_var: if d.prune { ad * ad / 3.0 } else { 0.0 },
            q: 0.5 * (1.0 - (-2.0 * par.lambda * dt).exp()),
            r: par.sigma * par.sigma,
            lon_extra: (RADIAL_MODEL_SD * par.speed * dt).powi(2),
            exact: d.exact,
        }
    }

    /// The state at frame `k0` of segment `s`: its observed position, and the heading
    /// of the chord from the first position, with the sd of the chord's two ends'
    /// localisation plus the turning and diffusion within it.
    fn start(&self, s: &Segment, k0: usize) -> Gauss {
        let th0 = (s.y[k0] - s.y[0]).atan2(s.x[k0] - s.x[0]);
        let chord = (s.y[k0] - s.y[0]).hypot(s.x[k0] - s.x[0]).max(1e-300);
        let turned = self.ad * k0 as f64;
        let r = self.r;
        let pth = 2.0 * r / (chord * chord) + turned * turned / 3.0 + 2.0 * self.dr_dt * k0 as f64;
        Gauss {
            m: [s.x[k0], s.y[k0], th0],
            p: [[r, 0.0, 0.0], [0.0, r, 0.0], [0.0, 0.0, pth.max(1e-6)]],
        }
    }

    /// [`predict`] under sign `s` with this frame's chord.
    fn predict(&self, g: &Gauss, s: f64) -> Gauss {
        predict(g, s, self.a_len, self.half_turn, self.dr_dt, self.len_var)
    }

    /// The frame's prediction and update under sign `s` by the position `z`: the
    /// Gaussian one with the radial model error, or `chord_update`
    /// ([`KalmanOptions::exact_frame_update`]).
    fn step(&self, g: &Gauss, s: f64, z: [f64; 2]) -> (Gauss, f64) {
        if self.exact {
            chord_update(
                g,
                s,
                z,
                self.a_len,
                self.half_turn,
                self.dr_dt,
                self.len_var,
                self.r,
            )
        } else {
            let pr = self.predict(g, s);
            update(&pr, z, self.obs_cov(&pr, s))
        }
    }

    /// The observation covariance of a position predicted under sign `s`: the
    /// localisation noise plus the radial model error along that sign's predicted chord
    /// direction.
    fn obs_cov(&self, pr: &Gauss, s: f64) -> [f64; 3] {
        let (sn, cs) = (pr.m[2] - s * self.half_turn).sin_cos();
        let (r, l) = (self.r, self.lon_extra);
        [r + l * cs * cs, l * cs * sn, r + l * sn * sn]
    }
}

/// The IMM log-likelihood of all segments at `par`.
fn loglik(d: &Data, par: &Params, mut trace: Option<&mut Trace>) -> f64 {
    let fm = FrameModel::new(d, par);
    let (q, r, switch_var) = (fm.q, fm.r, fm.switch_var);
    let reduce = if d.prune { reduce } else { mix };
    let mut total = 0.0;
    for &(s, k0) in &d.segs {
        let g0 = fm.start(s, k0);
        let mut g = [g0, g0];
        let mut mu = [0.5, 0.5];
        let mut probs = Vec::new();
        let mut terms = Vec::new();
        if trace.is_some() {
            probs.resize(k0 + 1, 0.5);
        }
        for i in k0 + 1..s.len() {
            // Mixing: target j gets from i with prob pi_ij mu_i.
            let c = [(1.0 - q) * mu[0] + q * mu[1], q * mu[0] + (1.0 - q) * mu[1]];
            // The branch that switches sign in this frame carries the spread of the
            // switch's unknown place in the frame (module doc).
            let switched = |g: &Gauss| {
                let mut out = *g;
                out.p[2][2] += switch_var;
                out
            };
            let m0 = reduce(
                &g[0],
                &switched(&g[1]),
                ((1.0 - q) * mu[0] / c[0].max(1e-300)).clamp(0.0, 1.0),
            );
            let m1 = reduce(
                &switched(&g[0]),
                &g[1],
                (q * mu[0] / c[1].max(1e-300)).clamp(0.0, 1.0),
            );
            let z = [s.x[i], s.y[i]];
            if let Some(t) = trace.as_deref_mut() {
                let pr = [fm.predict(&m0, 1.0), fm.predict(&m1, -1.0)];
                t.pit.push(cross_pit(&pr, c, z, r));
            }
            let (u0, l0) = fm.step(&m0, 1.0, z);
            let (u1, l1) = fm.step(&m1, -1.0, z);
            let lm = l0.max(l1);
            let w0 = c[0] * (l0 - lm).exp();
            let w1 = c[1] * (l1 - lm).exp();
            total += lm + (w0 + w1).ln();
            mu = [w0 / (w0 + w1), w1 / (w0 + w1)];
            g = [u0, u1];
            if trace.is_some() {
                probs.push(mu[0]);
                terms.push(lm + (w0 + w1).ln());
            }
        }
        if let Some(t) = trace.as_deref_mut() {
            t.prob.push(probs);
            t.terms.push(terms);
        }
    }
    if total.is_finite() {
        total
    } else {
        f64::NEG_INFINITY
    }
}

/// Predictive transform of the position's component across the (mixed) predicted
/// heading: a two-component normal mixture CDF, uniform under the model.
fn cross_pit(pr: &[Gauss; 2], c: [f64; 2], z: [f64; 2], r: f64) -> f64 {
    let th = c[0] * pr[0].m[2] + c[1] * pr[1].m[2];
    let (sn, cs) = th.sin_cos();
    let n = [-sn, cs];
    let mut f = 0.0;
    for (g, w) in pr.iter().zip(c) {
        let mean = n[0] * g.m[0] + n[1] * g.m[1];
        let var =
            n[0] * n[0] * g.p[0][0] + 2.0 * n[0] * n[1] * g.p[0][1] + n[1] * n[1] * g.p[1][1] + r;
        let y = n[0] * z[0] + n[1] * z[1];
        f += w * super::likelihood::norm_cdf((y - mean) / var.max(1e-300).sqrt());
    }
    f.clamp(0.0, 1.0)
}

/// Gradient and Hessian by central differences with step `h` on every (log) parameter;
/// `fixed` parameters get zero gradient and a unit (negative) curvature.
fn grad_hess(
    f: &dyn Fn(&Vec5) -> f64,
    p: &Vec5,
    f0: f64,
    h: f64,
    fixed: &[bool; NP],
) -> (Vec5, Mat5) {
    let mut g = Vec5::zeros();
    let mut hs = Mat5::zeros();
    let mut fp = [0.0; NP];
    let mut fm = [0.0; NP];
    for i in 0..NP {
        if fixed[i] {
            hs[(i, i)] = -1.0;
            continue;
        }
        let mut a = *p;
        a[i] += h;
        fp[i] = f(&a);
        a[i] -= 2.0 * h;
        fm[i] = f(&a);
        g[i] = (fp[i] - fm[i]) / (2.0 * h);
        hs[(i, i)] = (fp[i] - 2.0 * f0 + fm[i]) / (h * h);
    }
    for i in 0..NP {
        for j in 0..i {
            if fixed[i] || fixed[j] {
                continue;
            }
            let mut a = *p;
            a[i] += h;
            a[j] += h;
            let fpp = f(&a);
            a[i] -= 2.0 * h;
            a[j] -= 2.0 * h;
            let fmm = f(&a);
            // (f++ + f-- - f+i - f-i - f+j - f-j + 2 f0) / (2 h^2)
            let v = (fpp + fmm - fp[i] - fm[i] - fp[j] - fm[j] + 2.0 * f0) / (2.0 * h * h);
            hs[(i, j)] = v;
            hs[(j, i)] = v;
        }
    }
    (g, hs)
}

/// Damped Newton maximisation of `f` from `p` (log-likelihood `ll` there) over the
/// coordinates not `pinned`, with floors `lo`: a coordinate at its floor is held
/// there unless the likelihood rises inward. Returns the maximum, its log-likelihood,
/// the iterations and whether it converged. Shared by the fit and its profiles
/// (which pin the profiled coordinate and start from a neighbouring profile point).
fn maximise(
    f: &dyn Fn(&Vec5) -> f64,
    mut p: Vec5,
    mut ll: f64,
    lo: &Vec5,
    pinned: &[bool; NP],
    max_iter: usize,
    h: f64,
) -> (Vec5, f64, usize, bool) {
    let clamp_lo = |mut p: Vec5| {
        for i in 0..NP {
            p[i] = p[i].max(lo[i]);
        }
        p
    };
    let mut iters = 0;
    let mut converged = false;
    let mut damping = 1e-3;
    let mut fixed = [false; NP];
    for it in 0..max_iter {
        iters = it + 1;
        for i in 0..NP {
            fixed[i] = pinned[i] || p[i] <= lo[i] + 1e-9;
        }
        let (g, hs) = grad_hess(f, &p, ll, h, &fixed);
        // Free a parameter at its floor when the likelihood rises inward.
        for i in 0..NP {
            if fixed[i] && !pinned[i] {
                let mut a = p;
                a[i] += h;
                if f(&a) > ll {
                    fixed[i] = false;
                }
            }
        }
        let (g, hs) = if fixed.iter().any(|&x| !x)
            && fixed
                .iter()
                .zip(0..NP)
                .any(|(&x, i)| !x && p[i] <= lo[i] + 1e-9)
        {
            grad_hess(f, &p, ll, h, &fixed)
        } else {
            (g, hs)
        };
        let neg = -hs;
        let mut improved = false;
        let mut decrement = f64::INFINITY;
        for _ in 0..12 {
            let mut m = neg;
            let scale = (0..NP).map(|i| neg[(i, i)].abs()).fold(1e-12, f64::max);
            for i in 0..NP {
                m[(i, i)] += damping * scale;
            }
            let Some(ch) = m.cholesky() else {
                damping = (damping * 10.0).max(1e-6);
                continue;
            };
            let mut step = ch.solve(&g);
            for i in 0..NP {
                if fixed[i] {
                    step[i] = 0.0;
                }
                step[i] = step[i].clamp(-1.0, 1.0);
            }
            decrement = 0.5 * g.dot(&step);
            let cand = clamp_lo(p + step);
            let lc = f(&cand);
            if lc > ll {
                p = cand;
                let gain = lc - ll;
                ll = lc;
                improved = true;
                damping = (damping * 0.3).max(1e-9);
                if gain < 1e-6 {
                    decrement = 0.0;
                }
                break;
            }
            damping = (damping * 10.0).max(1e-6);
        }
        if !improved || decrement < 1e-5 {
            converged = decrement < 1e-3 || !improved && g.norm() < 1e-2;
            break;
        }
    }
    (p, ll, iters, converged)
}

/// How a fit's 95 % intervals were obtained, for the report (gait.json
/// `interval_method`, `interval_note`): an absent interval always has a reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IntervalMethod {
    /// The observed information at the maximum (and, for the state-space fit, the
    /// wider of it and the robust sandwich variance).
    #[default]
    Information,
    /// Profile likelihood: the parameter's values where twice the log-likelihood
    /// maximised over the others falls 3.84 (chi-squared, 1 df, 95 %) below the
    /// maximum. Used where the information is not negative definite.
    Profile,
    /// No interval for alpha, lambda or gamma.
    None,
}

impl IntervalMethod {
    /// The name gait.json gives it.
    pub fn name(self) -> &'static str {
        match self {
            IntervalMethod::Information => "information",
            IntervalMethod::Profile => "profile",
            IntervalMethod::None => "none",
        }
    }
}

/// The method of a fit's intervals and, whenever an interval is absent or not from
/// the information, why.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Intervals {
    pub method: IntervalMethod,
    pub note: Option<String>,
    /// Likelihood evaluations spent by profile-likelihood searches (restarts' ones
    /// included, the restarted fits' own Newton iterations not); 0 where the
    /// information gave every interval. At most the fit's profile budget
    /// ([`KalmanOptions::profile_fit_budget`]) plus one profile point
    /// ([`PROFILE_POINT_MAX_EVALS`]).
    pub profile_evaluations: usize,
}

impl Intervals {
    /// Intervals from the observed information, or none (with the reason) when it was
    /// not negative definite.
    pub fn information(ok: bool) -> Intervals {
        if ok {
            Intervals::default()
        } else {
            Intervals {
                method: IntervalMethod::None,
                note: Some(
                    "the observed information is not negative definite at the maximum; no profile-likelihood interval for this model"
                        .into(),
                ),
                profile_evaluations: 0,
            }
        }
    }
}

/// chi-squared quantile (1 degree of freedom, 95 %): the profile interval's drop in
/// twice the log-likelihood.
const PROFILE_CRIT: f64 = 3.841_458_820_694_124;

/// How far from the estimate (on the log scale) a profile searches for its ends:
/// beyond a factor e^6 (~400) an end is reported unbounded.
const PROFILE_CAP: f64 = 6.0;

/// A profile point this far (log-likelihood units) above the fit's maximum restarts
/// the fit from it: the fit had stopped at a saddle or on a ridge, which is where the
/// information is not negative definite (on the noise-floor tracks, by hundreds).
const PROFILE_RESTART_GAIN: f64 = 0.05;

/// Restarts of the fit from a higher profile point, at most.
const MAX_RESTARTS: usize = 3;

/// Newton iterations of one profile point, at most.
const PROFILE_POINT_ITER: usize = 20;

/// Likelihood evaluations one profile point can take, at most: per Newton iteration
/// a central-difference gradient and Hessian (2 n on the diagonal, 2 a pair: n^2 + n
/// for n = 5 parameters; twice when a parameter leaves its floor), n floor probes and
/// 12 damped trial steps, plus the starting value. Budgets are checked before each
/// point, so this is how far a search can overrun one.
pub const PROFILE_POINT_MAX_EVALS: usize = 1 + PROFILE_POINT_ITER * (2 * (NP * NP + NP) + NP + 12);

/// Likelihood evaluations one end of one profile interval may spend before it is
/// given up (no interval, and the note says so): a count, not a time, so the outcome
/// does not depend on the machine's load or the thread count. On the floor tracks of
/// the `profile` tests an end that converges took 213-826 (gamma's the most), so
/// this leaves a margin of over 3.
pub const PROFILE_END_BUDGET: usize = 3_000;

/// Likelihood evaluations all of one fit's profile searches (every target, end and
/// restart) may spend together: profile intervals for all six targets
/// (`KalmanOptions::profile_all`) took 5597 on a 60 s floor track.
pub const PROFILE_FIT_BUDGET: usize = 20_000;

/// What a profile interval is for: a log parameter, or ln gamma = ln alpha - ln lambda
/// - ln 2 pi (profiled in the coordinates (ln alpha - ln lambda, ln lambda, ...)).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Target {
    Coord(usize),
    LogGamma,
}

impl Target {
    fn p_of(self, q: &Vec5) -> Vec5 {
        let mut p = *q;
        if self == Target::LogGamma {
            p[0] = q[0] + q[1];
        }
        p
    }
    fn q_of(self, p: &Vec5) -> Vec5 {
        let mut q = *p;
        if self == Target::LogGamma {
            q[0] = p[0] - p[1];
        }
        q
    }
    /// The pinned coordinate of q.
    fn index(self) -> usize {
        match self {
            Target::Coord(i) => i,
            Target::LogGamma => 0,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Target::Coord(0) => "alpha",
            Target::Coord(1) => "lambda",
            Target::Coord(2) => "v",
            Target::Coord(3) => "D_R",
            Target::Coord(_) => "sigma",
            Target::LogGamma => "gamma",
        }
    }
}

/// Whether gamma's interval is narrower than alpha's and lambda's allow. ln gamma = ln
/// alpha - ln lambda - ln 2 pi, and the sd of a difference is at least the difference
/// of the sds (Cauchy-Schwarz), so gamma's log-width cannot be much below the gap
/// between lambda's and alpha's. A profile narrower than that did not maximise over
/// the other parameters: seen on a fit stopped off its maximum with D_R at its floor
/// (gamma's profile as narrow as alpha's, 0.0007 on the log scale, with lambda's
/// 0.70; since then that refit reports no gamma interval at all, so the guard's check is
/// the unit test `tests::gamma_interval_guard_uses_the_gap_of_alpha_and_lambda`). Half the gap is the limit, so that a profile's
/// asymmetry alone cannot trip it.
fn gamma_interval_contradicts(
    alpha: Option<(f64, f64)>,
    lambda: Option<(f64, f64)>,
    gamma: Option<(f64, f64)>,
) -> bool {
    let w = |c: (f64, f64)| (c.1 / c.0).ln();
    match (alpha, lambda, gamma) {
        (Some(a), Some(l), Some(g)) => w(g) < 0.5 * (w(l) - w(a)).abs(),
        _ => false,
    }
}

/// Likelihood evaluations the profile searches may spend: per end and for the whole
/// fit ([`KalmanOptions`]).
#[derive(Debug, Clone, Copy)]
struct Budget {
    end: usize,
    fit: usize,
}

/// One end of a profile interval, as t - t_hat on the log scale.
#[derive(Debug, Clone, Copy, PartialEq)]
enum End {
    At(f64),
    /// 2 (l_max - l_profile) stayed below 3.84 out to [`PROFILE_CAP`].
    Unbounded,
    /// The search spent its budget first: which budget, its size, and how far out
    /// (|t - t_hat|) it had got.
    OutOfBudget {
        fit_wide: bool,
        budget: usize,
        reached: f64,
    },
}

/// The profile log-likelihood at t (the target's log value) maximised over the other
/// coordinates from `warm` (q coordinates); returns the maximiser and its value.
fn profile_point(
    f: &dyn Fn(&Vec5) -> f64,
    lo: &Vec5,
    target: Target,
    t: f64,
    warm: &Vec5,
    h: f64,
) -> (Vec5, f64) {
    let g = |q: &Vec5| f(&target.p_of(q));
    let k = target.index();
    let mut q = *warm;
    q[k] = t;
    let mut pinned = [false; NP];
    pinned[k] = true;
    let mut l0 = g(&q);
    if target == Target::LogGamma {
        // Moving t with ln lambda held moves alpha, which a track pins far more
        // tightly (0.02 % on the D_R floor tracks, against lambda's 13 %); from there
        // Newton stalled on the ridge (twice the drop at the true gamma 370-28 000
        // after one iteration, where lambda's own profile gave 0-20). Holding alpha
        // (moving ln lambda by the step instead) starts on the ridge.
        let mut qa = *warm;
        qa[k] = t;
        qa[1] = warm[0] + warm[1] - t;
        let la = g(&qa);
        if la > l0 || !l0.is_finite() && la.is_finite() {
            (q, l0) = (qa, la);
        }
    }
    let (q, l, _, _) = maximise(&g, q, l0, lo, &pinned, PROFILE_POINT_ITER, h);
    (q, l)
}

/// Both ends of the 95 % profile interval of `target` about the maximum `p_hat`
/// (log-likelihood `l_hat`): outward steps from the estimate (the first
/// `first_step` on the log scale, then 1.6 times longer each) until twice the drop
/// reaches 3.84, then Illinois regula falsi on the signed root of the drop, which is
/// linear in t where the profile is quadratic, to |drop - 3.84| < 0.01. Each point
/// starts from its neighbour's maximiser. Also returns the highest profile value
/// met (above `l_hat` means the fit had not reached the maximum). With `restart`,
/// a profile point more than [`PROFILE_RESTART_GAIN`] above `l_hat` ends the search
/// and is returned as `Err` (log parameters and log-likelihood), to restart the fit
/// from.
///
/// Budgets: `spent` counts the fit's profile evaluations (this search adds its
/// own); before each profile point, an end that has spent `budget.end`, or a fit
/// whose `spent` has reached `budget.fit`, stops as [`End::OutOfBudget`]. A flat profile (a parameter the track does not inform) is
/// the case that needs it: each of its points is cheap but the search is long.
#[allow(clippy::too_many_arguments)]
fn profile_interval(
    f: &dyn Fn(&Vec5) -> f64,
    lo: &Vec5,
    p_hat: &Vec5,
    l_hat: f64,
    target: Target,
    first_step: f64,
    h: f64,
    restart: bool,
    spent: &std::cell::Cell<usize>,
    budget: Budget,
) -> Result<([End; 2], f64), (Vec5, f64)> {
    let f = |p: &Vec5| {
        spent.set(spent.get() + 1);
        f(p)
    };
    let f = &f;
    let q_hat = target.q_of(p_hat);
    let k = target.index();
    let t_hat = q_hat[k];
    let root = |l: f64| (2.0 * (l_hat - l)).max(0.0).sqrt();
    let want = PROFILE_CRIT.sqrt();
    let mut l_best = l_hat;
    let mut ends = [End::Unbounded; 2];
    for (side, end) in [-1.0f64, 1.0].into_iter().zip(ends.iter_mut()) {
        let end_start = spent.get();
        // Before each point: the end's or the fit's budget spent, or neither.
        let out_of_budget = |reached: f64| {
            if spent.get() >= budget.fit {
                Some(End::OutOfBudget {
                    fit_wide: true,
                    budget: budget.fit,
                    reached,
                })
            } else if spent.get() - end_start >= budget.end {
                Some(End::OutOfBudget {
                    fit_wide: false,
                    budget: budget.end,
                    reached,
                })
            } else {
                None
            }
        };
        let (mut t_in, mut q_in, mut r_in) = (t_hat, q_hat, 0.0);
        // The distance out is kept as its own number: recomputed as |t - t_hat| it
        // can round to just below PROFILE_CAP at the cap, and the search then
        // re-evaluated the same point for ever (seed 1's floor track 6, alpha's
        // lower end).
        let mut d_in = 0.0;
        let mut step = first_step.clamp(0.02, 1.5);
        let mut bracket = None;
        let mut stopped = None;
        while d_in < PROFILE_CAP {
            let d = (d_in + step).min(PROFILE_CAP);
            if let Some(e) = out_of_budget(d_in) {
                stopped = Some(e);
                break;
            }
            let t = t_hat + side * d;
            let (q, l) = profile_point(f, lo, target, t, &q_in, h);
            if restart && l > l_hat + PROFILE_RESTART_GAIN {
                return Err((target.p_of(&q), l));
            }
            l_best = l_best.max(l);
            let r = root(l);
            if !l.is_finite() || r >= want {
                bracket = Some((t, q, if l.is_finite() { r } else { f64::INFINITY }));
                break;
            }
            (t_in, q_in, r_in, d_in) = (t, q, r, d);
            step *= 1.6;
        }
        if let Some(e) = stopped {
            *end = e;
            continue;
        }
        let Some((mut t_out, mut q_out, mut r_out)) = bracket else {
            continue;
        };
        let mut t_best = if (r_out - want).abs() < (r_in - want).abs() {
            t_out
        } else {
            t_in
        };
        let (mut keep_in, mut keep_out) = (0, 0);
        for _ in 0..14 {
            if (t_out - t_in).abs() < 1e-5 {
                break;
            }
            // Illinois: halve the weight of an end kept twice running.
            let (wi, wo) = (
                (r_in - want) * 0.5f64.powi(keep_in.max(1) - 1),
                (r_out - want) * 0.5f64.powi(keep_out.max(1) - 1),
            );
            let frac = if r_out.is_finite() {
                (wi / (wi - wo)).clamp(0.02, 0.98)
            } else {
                0.5
            };
            let t = t_in + frac * (t_out - t_in);
            if let Some(e) = out_of_budget((t_in - t_hat).abs()) {
                stopped = Some(e);
                break;
            }
            let warm = if frac < 0.5 { q_in } else { q_out };
            let (q, l) = profile_point(f, lo, target, t, &warm, h);
            if restart && l > l_hat + PROFILE_RESTART_GAIN {
                return Err((target.p_of(&q), l));
            }
            l_best = l_best.max(l);
            let r = if l.is_finite() {
                root(l)
            } else {
                f64::INFINITY
            };
            t_best = t;
            if (r * r - PROFILE_CRIT).abs() < 0.01 {
                break;
            }
            if r < want {
                (t_in, q_in, r_in) = (t, q, r);
                keep_in = 0;
                keep_out += 1;
            } else {
                (t_out, q_out, r_out) = (t, q, r);
                keep_out = 0;
                keep_in += 1;
            }
        }
        *end = stopped.unwrap_or(End::At(t_best - t_hat));
    }
    Ok((ends, l_best))
}

/// Options of the state-space fit.
#[derive(Debug, Clone, Copy)]
pub struct KalmanOptions {
    /// Newton iterations at most.
    pub max_iter: usize,
    /// Profile-likelihood intervals for every parameter, not only where the observed
    /// information fails (about 3 times the fit's cost; BENCHMARKS.md).
    pub profile_all: bool,
    /// Likelihood evaluations one end of a profile interval may take before it is
    /// reported missing ([`PROFILE_END_BUDGET`] by default).
    pub profile_end_budget: usize,
    /// Likelihood evaluations all of a fit's profile searches may take together
    /// ([`PROFILE_FIT_BUDGET`] by default).
    pub profile_fit_budget: usize,
    /// Restart a fit that turns less than a loop from the coarse grid's best turning
    /// start (`leave_no_turning_basin`; on by default). Off only to exercise what
    /// the profile fallback does with such a fit.
    pub no_turning_restart: bool,
    /// Reduce the sign hypotheses by merging or pruning (`reduce`; module doc,
    /// "Filter: merging or pruning") and give a switching branch the spread of the
    /// switch's place in the frame, instead of always merging. Off by default: it is
    /// the more accurate likelihood (it follows a run-length filter that keeps the
    /// hypotheses apart) and right without rotational noise, but with rotational noise
    /// it lowers gamma by 5-7 points at sigma = step / 3 and the noise floor then
    /// fails (BENCHMARKS.md).
    pub prune_hypotheses: bool,
    /// Predict and update each frame exactly in the chord direction (`chord_update`:
    /// given the chord direction the frame is linear-Gaussian, integrated over it by
    /// Gauss-Hermite) instead of the Gaussian update with the radial model error.
    /// Off by default and not wired into fit-gait: at sigma = step / 3 it removes
    /// sigma's -10 % bias and, with pruning, meets the noise floor on seeds 1-3 (263 of
    /// 288), but on noise-free tracks of this module's own model it fits fast
    /// switching (alpha +114 %, lambda x 106; BENCHMARKS.md), and it costs about 5.6
    /// times the Gaussian update.
    pub exact_frame_update: bool,
}

impl Default for KalmanOptions {
    fn default() -> Self {
        KalmanOptions {
            max_iter: 40,
            profile_all: false,
            profile_end_budget: PROFILE_END_BUDGET,
            profile_fit_budget: PROFILE_FIT_BUDGET,
            no_turning_restart: true,
            prune_hypotheses: false,
            exact_frame_update: false,
        }
    }
}

/// The data and floors of a state-space fit started from `start`: which frames of
/// each segment the likelihood counts (fixed by the start, the same for all
/// parameters) and the floors of the log parameters.
fn prepare<'a>(
    segments: &'a [Segment],
    dt: f64,
    start: &LikelihoodFit,
) -> std::result::Result<(Data<'a>, Vec5), LikelihoodFailure> {
    let frames: usize = segments.iter().map(|s| s.len()).sum();
    let step0 = (start.speed * dt).max(1e-300);
    let sigma0 = start.pos_noise.max(0.02 * step0);
    let min_dist = (5.0 * sigma0).max(step0);
    let segs: Vec<(&Segment, usize)> = segments
        .iter()
        .filter_map(|s| start_frame(s, min_dist).map(|k| (s, k)))
        .collect();
    let n_obs: usize = segs.iter().map(|(s, k)| s.len() - k - 1).sum();
    if n_obs < 16 {
        return Err(LikelihoodFailure::TooFewIncrements {
            increments: n_obs,
            needed: 16,
            spacing: 1,
            frames,
        });
    }
    let lo = Vec5::from([
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
        (1e-8 / dt).ln(),
        (1e-4 * step0).ln(),
    ]);
    Ok((
        Data {
            segs,
            dt,
            n_obs,
            prune: false,
            exact: false,
        },
        lo,
    ))
}

/// The log-likelihood at the log parameters `p`, minus infinity below a floor.
fn objective(d: &Data, lo: &Vec5, p: &Vec5) -> f64 {
    if (0..NP).any(|i| p[i] < lo[i] - 1e-12) || p.iter().any(|v| !v.is_finite()) {
        return f64::NEG_INFINITY;
    }
    loglik(d, &Params::from_log(p), None)
}

/// Fit the switching model with localisation noise to `segments` (frame interval `dt`),
/// starting from the chord-increment fit `start` (its speed, sigma and rates; from
/// [`super::likelihood::fit_likelihood`] with [`super::likelihood::LikelihoodModel::Chords`]).
pub fn fit_state_space(
    segments: &[Segment],
    dt: f64,
    start: &LikelihoodFit,
    opts: &KalmanOptions,
) -> std::result::Result<LikelihoodFit, LikelihoodFailure> {
    let frames: usize = segments.iter().map(|s| s.len()).sum();
    let (mut data, lo) = prepare(segments, dt, start)?;
    data.prune = opts.prune_hypotheses;
    data.exact = opts.exact_frame_update;
    let step0 = (start.speed * dt).max(1e-300);
    let sigma0 = start.pos_noise.max(0.02 * step0);
    let f = |p: &Vec5| objective(&data, &lo, p);
    let clamp_lo = |mut p: Vec5| {
        for i in 0..NP {
            p[i] = p[i].max(lo[i]);
        }
        p
    };
    let alpha0 = start.alpha.max(1e-3 / dt / 1e3).max(1e-6);
    let lambda0 = start.lambda.clamp(1e-4 / (frames as f64 * dt), 0.2 / dt);
    let rot0 = start.rot_noise.unwrap_or(0.1 * alpha0).max(1e-3 * alpha0);
    let mut p = clamp_lo(Vec5::from([
        alpha0.ln(),
        lambda0.ln(),
        start.speed.max(1e-300).ln(),
        rot0.ln(),
        sigma0.ln(),
    ]));
    let mut best = f(&p);
    // A coarse grid first: under heavy noise the chord fit can put alpha near zero,
    // and multiples of that start stay in the no-turning basin (one floor track in
    // twelve did).
    let grid_base = p;
    let (grid_best, grid_ll) = coarse_grid(&f, &grid_base, &lo, dt);
    if grid_ll > best {
        (best, p) = (grid_ll, grid_best);
    }
    // Scan alpha (the chord fit's is low under heavy noise), then lambda.
    for (i, factors) in [
        (0usize, &[0.7, 1.5, 2.25, 3.4, 5.0][..]),
        (1, &[0.5, 2.0][..]),
    ] {
        let base = p;
        for &k in factors {
            let mut c = base;
            c[i] += f64::ln(k);
            let v = f(&c);
            if v > best {
                best = v;
                p = c;
            }
        }
    }
    let h = 2e-3;
    let (mut p, mut ll, mut iters, mut converged) =
        maximise(&f, p, best, &lo, &[false; NP], opts.max_iter, h);
    let mut restarts = 0;
    let mut restart_notes: Vec<String> = Vec::new();
    let basin_note = opts
        .no_turning_restart
        .then(|| {
            leave_no_turning_basin(
                &f,
                (&mut p, &mut ll, &mut iters, &mut converged),
                (grid_best, grid_ll),
                &lo,
                dt,
                data.n_obs,
                opts.max_iter,
            )
        })
        .flatten();
    // Every profile search's evaluations, over restarts too (the fit-wide budget).
    let spent = std::cell::Cell::new(0usize);
    let (
        fixed,
        par,
        gamma,
        [alpha_ci, lambda_ci, speed_ci, gamma_ci, rot_noise_ci, pos_noise_ci],
        rel_se_alpha,
        rel_se_speed,
        intervals,
    ) = loop {
        let mut fixed = [false; NP];
        for i in 0..NP {
            fixed[i] = p[i] <= lo[i] + 1e-9;
        }
        let (g, hs) = grad_hess(&f, &p, ll, h, &fixed);
        let cov_model = (-hs)
            .try_inverse()
            .filter(|c| (0..NP).all(|i| c[(i, i)] > 0.0 && c[(i, i)].is_finite()));
        // The wider of the model-based and the robust covariance (module doc, "Intervals").
        let cov = cov_model.map(|cm| {
            let cr = cm * robust_meat(&data, &p, h, &fixed) * cm;
            let mut c = cm;
            let d = |m: &Mat5, i: usize, j: usize| m[(i, i)] + m[(j, j)] - 2.0 * m[(i, j)];
            for i in 0..NP {
                c[(i, i)] = cm[(i, i)].max(cr[(i, i)]);
            }
            // Keep the widened log gamma variance: scale the alpha-lambda covariance.
            let want = d(&cm, 0, 1).max(d(&cr, 0, 1));
            c[(0, 1)] = 0.5 * (c[(0, 0)] + c[(1, 1)] - want);
            c[(1, 0)] = c[(0, 1)];
            c
        });
        if !converged {
            converged = (-hs)
                .cholesky()
                .is_some_and(|ch| 0.5 * g.dot(&ch.solve(&g)) < 1e-3);
        }
        let par = Params::from_log(&p);
        let gamma = crate::numbers::chirality_number(par.alpha, par.lambda);
        let z = 1.959964;
        let ci = |est: f64, var: f64| {
            let s = var.sqrt();
            (var > 0.0 && s.is_finite()).then(|| (est * (-z * s).exp(), est * (z * s).exp()))
        };
        let se = |i: usize| cov.as_ref().filter(|_| !fixed[i]).map(|c| c[(i, i)]);
        let mut alpha_ci = se(0).and_then(|v| ci(par.alpha, v));
        let mut lambda_ci = se(1).and_then(|v| ci(par.lambda, v));
        let mut speed_ci = se(2).and_then(|v| ci(par.speed, v));
        let mut rot_noise_ci = se(3).and_then(|v| ci(par.rot, v));
        let mut pos_noise_ci = se(4).and_then(|v| ci(par.sigma, v));
        let mut gamma_ci = cov
            .as_ref()
            .and_then(|c| ci(gamma, c[(0, 0)] + c[(1, 1)] - 2.0 * c[(0, 1)]));
        let mut rel_se_alpha = se(0).map(f64::sqrt);
        let mut rel_se_speed = se(2).map(f64::sqrt);
        let mut notes = restart_notes.clone();
        let mut method = IntervalMethod::Information;
        let mut restart = None;
        // Profile intervals where the information gave none (module doc, "Intervals").
        let missing = [
            alpha_ci.is_none(),
            lambda_ci.is_none(),
            speed_ci.is_none(),
            gamma_ci.is_none(),
            rot_noise_ci.is_none() && !fixed[3],
            pos_noise_ci.is_none() && !fixed[4],
        ];
        if opts.profile_all || missing.iter().any(|&m| m) {
            method = IntervalMethod::Profile;
            notes.push(if opts.profile_all {
                "profile-likelihood intervals (asked for)".to_string()
            } else {
                "profile-likelihood intervals: the observed information is not negative definite at the maximum".to_string()
            });
            let targets = [
                (Target::Coord(0), par.alpha, &mut alpha_ci),
                (Target::Coord(1), par.lambda, &mut lambda_ci),
                (Target::Coord(2), par.speed, &mut speed_ci),
                (Target::LogGamma, gamma, &mut gamma_ci),
                (Target::Coord(3), par.rot, &mut rot_noise_ci),
                (Target::Coord(4), par.sigma, &mut pos_noise_ci),
            ];
            let mut l_best = ll;
            let mut log_width = [None; 6];
            // Targets (or ends) left without an interval by the fit-wide budget.
            let mut fit_budget_out: Vec<String> = Vec::new();
            for (j, (target, est, out)) in targets.into_iter().enumerate() {
                if !(opts.profile_all || missing[j]) || j >= 4 && fixed[j - 1] {
                    continue;
                }
                // First step: the conditional sd where the curvature is negative.
                let k = target.index();
                let hq = if target == Target::LogGamma {
                    hs[(0, 0)] + hs[(1, 1)] + 2.0 * hs[(0, 1)]
                } else {
                    hs[(k, k)]
                };
                let step = if hq < 0.0 { 1.96 / (-hq).sqrt() } else { 0.25 };
                let (ends, lb) = match profile_interval(
                    &f,
                    &lo,
                    &p,
                    ll,
                    target,
                    step,
                    h,
                    restarts < MAX_RESTARTS,
                    &spent,
                    Budget {
                        end: opts.profile_end_budget,
                        fit: opts.profile_fit_budget,
                    },
                ) {
                    Ok(r) => r,
                    Err(better) => {
                        restart = Some(better);
                        break;
                    }
                };
                l_best = l_best.max(lb);
                match ends {
                    [End::At(a), End::At(b)] => {
                        *out = Some((est * a.exp(), est * b.exp()));
                        log_width[j] = Some(b - a);
                    }
                    _ => {
                        *out = None;
                        let unbounded: Vec<&str> = ["the lower end", "the upper end"]
                            .into_iter()
                            .zip(ends)
                            .filter(|(_, e)| *e == End::Unbounded)
                            .map(|(w, _)| w)
                            .collect();
                        if !unbounded.is_empty() {
                            let which = if unbounded.len() == 2 {
                                "either end"
                            } else {
                                unbounded[0]
                            };
                            notes.push(format!(
                                "no {} interval: the profile likelihood does not fall by 1.92 at {which} within a factor {:.0} of the estimate",
                                target.name(),
                                PROFILE_CAP.exp()
                            ));
                        }
                        let mut fit_wide_ends = Vec::new();
                        for (which, e) in ["lower", "upper"].into_iter().zip(ends) {
                            match e {
                                End::OutOfBudget {
                                    fit_wide: false,
                                    budget,
                                    reached,
                                } => notes.push(format!(
                                    "no {} interval: the profile search for its {which} end ran out of its budget of {budget} likelihood evaluations an end, a factor {:.3} from the estimate",
                                    target.name(),
                                    reached.exp()
                                )),
                                End::OutOfBudget { fit_wide: true, .. } => {
                                    fit_wide_ends.push(which)
                                }
                                _ => {}
                            }
                        }
                        match fit_wide_ends[..] {
                            [] => {}
                            [which] => {
                                fit_budget_out.push(format!("{}'s {which} end", target.name()))
                            }
                            _ => fit_budget_out.push(target.name().to_string()),
                        }
                    }
                }
            }
            if !fit_budget_out.is_empty() {
                notes.push(format!(
                    "no interval for {}: the profile searches ran out of the fit's budget of {} likelihood evaluations",
                    fit_budget_out.join(", "),
                    opts.profile_fit_budget
                ));
            }
            // The loop number's interval propagates relative errors: the profile's
            // half-width on the log scale over 1.96.
            if let Some(w) = log_width[0] {
                rel_se_alpha = Some(w / (2.0 * z));
            }
            if let Some(w) = log_width[2] {
                rel_se_speed = Some(w / (2.0 * z));
            }
            if let Some((pb, lb)) = restart {
                let (p1, l1, it1, c1) = maximise(&f, pb, lb, &lo, &[false; NP], opts.max_iter, h);
                restarts += 1;
                restart_notes.push(format!(
                    "the fit stopped where the information is not negative definite; restarted from a profile point, the log-likelihood rose by {:.2}",
                    l1 - ll
                ));
                (p, ll, iters, converged) = (p1, l1, iters + it1, c1);
                continue;
            }
            if l_best > ll + 0.05 {
                notes.push(format!(
                    "the profile met a log-likelihood {:.2} above the fit's: the fit may not be at the maximum",
                    l_best - ll
                ));
            }
            if gamma_interval_contradicts(alpha_ci, lambda_ci, gamma_ci) {
                gamma_ci = None;
                notes.push("no gamma interval: its profile came out narrower than alpha's and lambda's intervals allow (ln gamma = ln alpha - ln lambda), so the profile's maximisation over the other parameters failed".into());
            }
            if alpha_ci.is_none() || lambda_ci.is_none() || gamma_ci.is_none() {
                method = IntervalMethod::None;
            }
        }
        if fixed[3] {
            notes.push("D_R at its floor (1e-8 rad^2 a frame): no D_R interval".into());
        }
        if fixed[4] {
            notes.push("sigma at its floor (1e-4 of a frame's step): no sigma interval".into());
        }
        let intervals = Intervals {
            method,
            note: (!notes.is_empty()).then(|| notes.join("; ")),
            profile_evaluations: spent.get(),
        };
        break (
            fixed,
            par,
            gamma,
            [
                alpha_ci,
                lambda_ci,
                speed_ci,
                gamma_ci,
                rot_noise_ci,
                pos_noise_ci,
            ],
            rel_se_alpha,
            rel_se_speed,
            intervals,
        );
    };
    let mut trace = Trace::default();
    loglik(&data, &par, Some(&mut trace));
    // Evidence for turning: the best alpha -> 0 fit (others re-fitted by a short
    // coordinate search) against this one.
    let ll0 = no_turning_loglik(&f, p, h);
    let goodness_of_fit = gof(&trace.pit, ll - ll0);
    // State probabilities line up with each input segment (empty for unused ones).
    let mut state_prob = Vec::with_capacity(segments.len());
    let mut it = trace.prob.into_iter();
    let mut used = data
        .segs
        .iter()
        .map(|(s, _)| *s as *const Segment)
        .peekable();
    for s in segments {
        if used.peek() == Some(&(s as *const Segment)) {
            used.next();
            state_prob.push(it.next().unwrap_or_default());
        } else {
            state_prob.push(Vec::new());
        }
    }
    Ok(LikelihoodFit {
        alpha: par.alpha,
        alpha_ci,
        lambda: par.lambda,
        lambda_ci,
        speed: par.speed,
        speed_ci,
        gamma,
        gamma_ci,
        rel_se_alpha,
        rel_se_speed,
        rot_noise: (!fixed[3]).then_some(par.rot),
        rot_noise_ci,
        pos_noise: par.sigma,
        pos_noise_ci,
        model: super::likelihood::LikelihoodModel::StateSpace,
        chord: 1,
        spacing: 1,
        log_likelihood: ll,
        iterations: iters,
        converged,
        n_increments: data.n_obs,
        state_prob,
        speed_lag_frames: 1,
        goodness_of_fit,
        intervals,
        model_note: basin_note,
    })
}

/// Turning a frame (rad) of the coarse start grid's lowest alpha.
const GRID_MIN_TURN: f64 = 0.01;

/// The largest chance a frame that the turning sign flips for which turning counts as
/// resolved (a mean run of 4 frames). Where the sign flips on nearly half the frames,
/// the +-alpha dt heading increments are white, the same as rotational diffusion with
/// D_R = alpha^2 dt / 2, and which of the two the filter prefers is not the data's
/// choice: on a track with no turning (D_R 0.2 rad^2/s, sigma a fifth of a step) the
/// turning restart found alpha 2.9 rad/s with the sign flipping on 41 % of frames, 15
/// log-likelihood units above the no-turning fit; the three floor fits it rescued
/// (seed 1) flip on 2-4 % of frames.
const MAX_RESOLVED_FLIP: f64 = 0.25;

/// The best start on a coarse grid around `base` (its v and sigma kept): alpha dt
/// from [`GRID_MIN_TURN`] to 0.16 rad, gamma 1/4 to 1 and D_R / alpha 0.05 to 0.8,
/// every point with turning. Returns the point and its log-likelihood.
fn coarse_grid(f: &dyn Fn(&Vec5) -> f64, base: &Vec5, lo: &Vec5, dt: f64) -> (Vec5, f64) {
    let mut best = (*base, f64::NEG_INFINITY);
    for k in [1.0, 2.0, 4.0, 8.0, 16.0] {
        let a = k * GRID_MIN_TURN / dt;
        for g in [0.25, 0.5, 1.0] {
            for dr in [0.05, 0.2, 0.8] {
                let mut c = *base;
                c[0] = a.ln();
                c[1] = (a / (std::f64::consts::TAU * g)).ln();
                c[3] = (dr * a).ln().max(lo[3]);
                let v = f(&c);
                if v > best.1 {
                    best = (c, v);
                }
            }
        }
    }
    best
}

/// Issue 10 item 4: never a silent alpha near 0. A fit that turns the head less than
/// one loop over its `n_obs` frames, or less a frame than the grid's lowest start,
/// may sit in the no-turning basin, where the heading's turning is taken up by
/// rotational diffusion: a chord start with a wrong speed can score higher there
/// than every turning point of the grid (whose v and sigma are the start's), so
/// Newton never sees the turning maximum. On such a fit Newton is run again from
/// the grid's best point; when that maximum lies higher (by more than
/// [`PROFILE_RESTART_GAIN`]) with a turning sign that persists (at most
/// [`MAX_RESOLVED_FLIP`] flips a frame), it replaces the fit (in place) and the
/// returned note says so; when it does not, the no-turning fit stands (a track that
/// does not turn) and the note says the turning start was tried and where it ended,
/// so the low alpha is a finding, not an accident of the start (the track's verdict
/// is then `model_rejected`'s no turning).
fn leave_no_turning_basin(
    f: &dyn Fn(&Vec5) -> f64,
    (p, ll, iters, converged): (&mut Vec5, &mut f64, &mut usize, &mut bool),
    (grid, grid_ll): (Vec5, f64),
    lo: &Vec5,
    dt: f64,
    n_obs: usize,
    max_iter: usize,
) -> Option<String> {
    let turn = p[0].exp() * dt;
    if turn * n_obs as f64 >= std::f64::consts::TAU && turn >= GRID_MIN_TURN {
        return None;
    }
    let (p1, l1, it1, c1) = maximise(f, grid, grid_ll, lo, &[false; NP], max_iter, 2e-3);
    let (alpha0, alpha1) = (p[0].exp(), p1[0].exp());
    *iters += it1;
    let flip = 0.5 * (1.0 - (-2.0 * p1[1].exp() * dt).exp());
    if l1 > *ll + PROFILE_RESTART_GAIN && flip > MAX_RESOLVED_FLIP {
        return Some(format!(
            "alpha {alpha0:.3e} rad/s turns the head {:.3} rad over the fitted frames; a fit restarted from the coarse grid's best turning start reached alpha {alpha1:.4} rad/s at a log-likelihood {:.2} higher, but with the turning sign flipping on {:.0} % of frames, which is rotational diffusion by another name: the no-turning fit stands",
            alpha0 * dt * n_obs as f64,
            l1 - *ll,
            100.0 * flip
        ));
    }
    if l1 > *ll + PROFILE_RESTART_GAIN {
        let note = format!(
            "the fit stopped in the no-turning basin (alpha {alpha0:.3e} rad/s, D_R {:.3} rad^2/s); restarted from the coarse grid's best turning start, it reached alpha {alpha1:.4} rad/s with a log-likelihood {:.2} higher",
            p[3].exp(),
            l1 - *ll
        );
        (*p, *ll, *converged) = (p1, l1, c1);
        Some(note)
    } else {
        Some(format!(
            "alpha {alpha0:.3e} rad/s turns the head {:.3} rad over the fitted frames; a fit restarted from the coarse grid's best turning start reached alpha {alpha1:.4} rad/s at a log-likelihood {:.2} lower: the no-turning fit stands",
            alpha0 * dt * n_obs as f64,
            *ll - l1
        ))
    }
}

/// Localisation noise below which [`LikelihoodModel::Auto`](super::likelihood::LikelihoodModel::Auto)
/// keeps the chord-increment fit, as a fraction of a frame's step v dt. The chord HMM
/// meets the recovery tables at 3 % of a step and the state-space fit fails there at
/// 1067 frames/s without rotational noise (it collapses to a low lambda there); at a
/// tenth of a step the chord HMM is off by -11 % in alpha and +19 % in gamma for the
/// unweaving gait while the state-space fit is within 1 % and 8 % (BENCHMARKS.md,
/// "localisation noise"). Measured between, at 3, 5, 7 and 10 % over three seeds
/// ("The auto rule's threshold"): the chord HMM is as good or better for the weaving
/// gait throughout, the state-space fit better for the unweaving gait from 5-7 %; no
/// level wins on both, so 0.05 stays, where [`localisation_noise_estimate`]'s own
/// error (about 0.01 step over 3600 frames) does not blur the two. Where the
/// state-space fit resolves no D_R, `auto` may still keep the chord fit
/// (`likelihood::fit_likelihood_checked`).
pub const AUTO_NOISE_STEP_FRACTION: f64 = 0.05;

/// The state-space fit as `auto` and `--likelihood-model state-space` report it: the
/// plain fit ([`fit_state_space`]) where it resolves rotational diffusion, else the fit
/// again with the sign hypotheses pruned ([`KalmanOptions::prune_hypotheses`]).
/// With D_R at its floor the heading is near-deterministic and the plain merge's
/// collapse error is what biased lambda low there (gamma 3-5 times too high); with the
/// pruning the same tracks (D_R = 0, sigma 3-33 % of a step) give gamma within a few
/// per cent (BENCHMARKS.md). Where D_R is resolved the plain fit stays, since the noise
/// floor's gamma is measured on it (the pruned fit is 5-7 points lower there).
///
/// The refit gives no lambda or gamma interval ([`REFIT_AT_FLOOR_INTERVAL_NOTE`]):
/// measured over 3 seeds x 12 tracks a gait at a third of a step (BENCHMARKS.md, "No
/// lambda or gamma interval at the D_R floor"), its ln lambda errors sat off-centre
/// (-0.21 at gamma 0.68, 1.4 of its se) and scattered twice as far as the wider of the
/// information and sandwich variances says (sd 0.32 against an rms se of 0.155), so
/// the intervals covered 21 of 36 (gamma 0.36: 27 of 36). Neither a wider score
/// window nor the profile likelihood repairs that: the sandwich's rms se moved by at
/// most 0.009 with Bartlett windows of 30 to 960 frames (coverage 19-23 of 35), and
/// twice the profile drop at the true lambda exceeded 3.84 on 16 of 35 tracks (7 of
/// 36 at gamma 0.36), with D_R free above its floor or held at it alike. So the error
/// is the pruned likelihood's own (its approximation, the radial model error), not
/// an interval's arithmetic; alpha's and v's intervals are kept.
pub fn fit_state_space_refit_at_floor(
    segments: &[Segment],
    dt: f64,
    start: &LikelihoodFit,
) -> std::result::Result<LikelihoodFit, LikelihoodFailure> {
    let plain = fit_state_space(segments, dt, start, &KalmanOptions::default())?;
    if plain.rot_noise.is_some() {
        return Ok(plain);
    }
    let opts = KalmanOptions {
        prune_hypotheses: true,
        ..Default::default()
    };
    Ok(match fit_state_space(segments, dt, start, &opts) {
        Ok(mut f) => {
            // Keep the fit's own note (a restart out of the no-turning basin).
            f.model_note = Some(match f.model_note.take() {
                Some(n) => format!("{n}; {REFIT_AT_FLOOR_NOTE}"),
                None => REFIT_AT_FLOOR_NOTE.into(),
            });
            f.lambda_ci = None;
            f.gamma_ci = None;
            f.intervals.method = IntervalMethod::None;
            f.intervals.note = Some(match f.intervals.note.take() {
                Some(n) => format!("{REFIT_AT_FLOOR_INTERVAL_NOTE}; {n}"),
                None => REFIT_AT_FLOOR_INTERVAL_NOTE.into(),
            });
            f
        }
        Err(_) => plain,
    })
}

/// Whether `f` is [`fit_state_space_refit_at_floor`]'s pruned refit (its D_R was at
/// the floor even where the refit resolves one).
pub fn is_refit_at_floor(f: &LikelihoodFit) -> bool {
    f.model_note
        .as_deref()
        .is_some_and(|n| n.contains(REFIT_AT_FLOOR_NOTE))
}

/// The `model_note` of a fit from [`fit_state_space_refit_at_floor`]'s pruned refit.
pub const REFIT_AT_FLOOR_NOTE: &str = "state-space fit with D_R at its floor (no rotational diffusion resolved), refitted with the sign hypotheses pruned: no lambda or gamma interval, and lambda may be low (on tracks without rotational noise at a third of a step, gamma 0.68: median gamma +22 % over 36 tracks, per-track scatter about +-30 %; gamma 0.36: +2 %); compare --likelihood-model chords";

/// `intervals.note` of [`fit_state_space_refit_at_floor`]'s pruned refit: why it has
/// no lambda or gamma interval (measured; that function's doc).
pub const REFIT_AT_FLOOR_INTERVAL_NOTE: &str = "no lambda or gamma interval with D_R at its floor: the pruned likelihood's lambda is biased there and scatters about twice as far as its information or sandwich variance says (intervals covered the truth in 21 of 36 tracks without rotational noise at a third of a step)";

/// Localisation noise sigma (sd per coordinate, in the positions' unit) from the
/// autocovariance of the second differences of positions, independent of any fit.
///
/// Why: the chord fit's sigma (the speed regression's intercept) is biased to 0 by the
/// path's curvature below about a fifth of a frame's step, so it cannot choose the
/// likelihood model. With u_i = x_{i+2} - 2 x_{i+1} + x_i (vectors) and c_k the mean of
/// u_i . u_{i+k} over each segment, independent noise contributes 2 sigma^2 to c_2 and
/// nothing to c_3, while the head model's motion contributes nearly the same to both
/// (turning: (alpha dt)^2 A^2 cos(k alpha dt), fourth order in alpha dt apart;
/// rotational noise: nothing beyond lag 1). So sigma^2 = (c_2 - c_3) / 2, clamped at 0.
/// `None` with fewer than 16 usable lags.
pub fn localisation_noise_estimate(segments: &[Segment]) -> Option<f64> {
    let (mut c2, mut c3, mut n2, mut n3) = (0.0, 0.0, 0usize, 0usize);
    for s in segments {
        let n = s.len();
        if n < 6 {
            continue;
        }
        let u: Vec<[f64; 2]> = (0..n - 2)
            .map(|i| {
                [
                    s.x[i + 2] - 2.0 * s.x[i + 1] + s.x[i],
                    s.y[i + 2] - 2.0 * s.y[i + 1] + s.y[i],
                ]
            })
            .filter(|v| v[0].is_finite() && v[1].is_finite())
            .collect();
        for (k, (c, m)) in [(2usize, (&mut c2, &mut n2)), (3, (&mut c3, &mut n3))] {
            for i in 0..u.len().saturating_sub(k) {
                *c += u[i][0] * u[i + k][0] + u[i][1] * u[i + k][1];
                *m += 1;
            }
        }
    }
    if n3 < 16 {
        return None;
    }
    let var = 0.5 * (c2 / n2 as f64 - c3 / n3 as f64);
    Some(var.max(0.0).sqrt())
}

/// Whether `auto` fits `segments` by the state-space likelihood: the noise estimate
/// ([`localisation_noise_estimate`]) at or above [`AUTO_NOISE_STEP_FRACTION`] of the
/// frame step of the chord fit's speed.
pub fn auto_prefers_state_space(segments: &[Segment], dt: f64, chords: &LikelihoodFit) -> bool {
    let step = chords.speed * dt;
    step > 0.0
        && localisation_noise_estimate(segments)
            .is_some_and(|s| s >= AUTO_NOISE_STEP_FRACTION * step)
}

/// Frames of score autocovariance kept by the robust covariance (Bartlett weights).
const HAC_LAG: usize = 30;

/// The middle of the robust (sandwich) covariance: the long-run covariance of the
/// per-frame scores, J = sum over lags |l| <= L of (1 - |l| / (L + 1)) Gamma_l
/// (Newey-West), per segment, from central differences of each frame's log
/// predictive density.
fn robust_meat(d: &Data, p: &Vec5, h: f64, fixed: &[bool; NP]) -> Mat5 {
    let terms_at = |q: &Vec5| {
        let mut t = Trace::default();
        loglik(d, &Params::from_log(q), Some(&mut t));
        t.terms
    };
    let mut scores: Vec<Option<Vec<Vec<f64>>>> = Vec::with_capacity(NP);
    for i in 0..NP {
        if fixed[i] {
            scores.push(None);
            continue;
        }
        let (mut a, mut b) = (*p, *p);
        a[i] += h;
        b[i] -= h;
        let (ta, tb) = (terms_at(&a), terms_at(&b));
        scores.push(Some(
            ta.iter()
                .zip(&tb)
                .map(|(x, y)| x.iter().zip(y).map(|(u, v)| (u - v) / (2.0 * h)).collect())
                .collect(),
        ));
    }
    let mut j = Mat5::zeros();
    let n_seg = d.segs.len();
    for seg in 0..n_seg {
        let sc = |i: usize, t: usize| scores[i].as_ref().map_or(0.0, |s| s[seg][t]);
        let n = scores.iter().flatten().next().map_or(0, |s| s[seg].len());
        for lag in 0..=HAC_LAG.min(n.saturating_sub(1)) {
            let w = 1.0 - lag as f64 / (HAC_LAG + 1) as f64;
            for a in 0..NP {
                for b in 0..NP {
                    let mut acc = 0.0;
                    for t in lag..n {
                        acc += sc(a, t) * sc(b, t - lag);
                    }
                    if lag == 0 {
                        j[(a, b)] += acc;
                    } else {
                        j[(a, b)] += w * acc;
                        j[(b, a)] += w * acc;
                    }
                }
            }
        }
    }
    j
}

/// Log-likelihood with alpha pinned near 0 (1e-6 of the fitted), maximised over
/// v, D_R and sigma by a few coordinate-wise parabolic steps from the fitted values.
fn no_turning_loglik(f: &dyn Fn(&Vec5) -> f64, fitted: Vec5, h: f64) -> f64 {
    let mut p = fitted;
    p[0] += (1e-6f64).ln();
    let mut best = f(&p);
    for _ in 0..3 {
        for i in [3usize, 2, 4] {
            // Try wide moves first (D_R must absorb the turning), then a parabola.
            for k in [2.0f64, -2.0, 1.0, -1.0, 0.5, -0.5] {
                let mut c = p;
                c[i] += k;
                let v = f(&c);
                if v > best {
                    best = v;
                    p = c;
                }
            }
            let mut a = p;
            a[i] += h * 50.0;
            let fp = f(&a);
            a[i] -= h * 100.0;
            let fm = f(&a);
            let curv = fp - 2.0 * best + fm;
            if curv < 0.0 {
                let mut c = p;
                c[i] -= 0.5 * (fp - fm) / curv * h * 50.0;
                let v = f(&c);
                if v > best {
                    best = v;
                    p = c;
                }
            }
        }
    }
    best
}

/// [`GoodnessOfFit`] from the per-frame predictive transforms.
fn gof(pit: &[f64], log_lr: f64) -> GoodnessOfFit {
    let n = pit.len();
    let nf = n.max(1) as f64;
    let mut lag = 0.0;
    for w in pit.windows(2) {
        lag += (w[0] - 0.5) * (w[1] - 0.5);
    }
    let r1 = if n > 1 {
        lag / (n - 1) as f64 * 12.0
    } else {
        0.0
    };
    let tails = pit
        .iter()
        .filter(|&&f| !(0.005..=0.995).contains(&f))
        .count();
    let tail_fraction = tails as f64 / nf;
    let tail_excess_z = (tail_fraction - 0.01) / (0.01 * 0.99 / nf).sqrt();
    let mut s = pit.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let ks = s
        .iter()
        .enumerate()
        .map(|(i, &f)| ((i + 1) as f64 / nf - f).max(f - i as f64 / nf))
        .fold(0.0, f64::max);
    GoodnessOfFit {
        n,
        ks_distance: ks,
        ks_p_value: super::likelihood::ks_p_value(ks, n),
        pit_lag1_correlation: r1,
        log_lr_no_turning: log_lr,
        noise_at_floor: false,
        tail_fraction,
        tail_excess_z,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// gamma's log-width against half the gap between lambda's and alpha's: the case
    /// that was seen (gamma as narrow as alpha, 0.0007 against lambda's 0.70) trips it,
    /// an interval as wide as the gap does not, and a missing interval never does.
    #[test]
    fn gamma_interval_guard_uses_the_gap_of_alpha_and_lambda() {
        let ci = |w: f64| Some(((-w / 2.0).exp(), (w / 2.0).exp()));
        let (a, l) = (ci(0.0007), ci(0.70));
        assert!(gamma_interval_contradicts(a, l, ci(0.0007)));
        assert!(gamma_interval_contradicts(a, l, ci(0.30)));
        assert!(!gamma_interval_contradicts(a, l, ci(0.40)));
        assert!(!gamma_interval_contradicts(a, l, ci(0.70)));
        assert!(!gamma_interval_contradicts(a, None, ci(0.0007)));
    }

    /// The moment-matched prediction against brute-force sampling of the same step.
    #[test]
    fn prediction_moments_match_monte_carlo() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let g = Gauss {
            m: [0.3, -0.2, 0.7],
            p: [
                [0.01, 0.002, 0.004],
                [0.002, 0.02, -0.003],
                [0.004, -0.003, 0.3],
            ],
        };
        let (a, ht, drdt) = (0.5, 0.05, 0.03);
        let pr = predict(&g, 1.0, a, ht, drdt, 0.0);
        let l = nalgebra::Matrix3::from_fn(|i, j| g.p[i][j])
            .cholesky()
            .unwrap()
            .l();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = 400_000;
        let mut sum = [0.0; 3];
        let mut sq = [[0.0; 3]; 3];
        for _ in 0..n {
            let e = nalgebra::Vector3::from_fn(|_, _| StandardNormal.sample(&mut rng));
            let x = nalgebra::Vector3::from(g.m) + l * e;
            let e1: f64 = StandardNormal.sample(&mut rng);
            let e2: f64 = StandardNormal.sample(&mut rng);
            let w1 = (2.0 * drdt / 3.0).sqrt() * e1;
            let w2 = (0.5 * drdt).sqrt() * e2;
            let phi = x[2] + ht + w1;
            let out = [
                x[0] + a * phi.cos(),
                x[1] + a * phi.sin(),
                x[2] + 2.0 * ht + 1.5 * w1 + w2,
            ];
            for i in 0..3 {
                sum[i] += out[i];
                for j in 0..3 {
                    sq[i][j] += out[i] * out[j];
                }
            }
        }
        for i in 0..3 {
            let mi = sum[i] / n as f64;
            assert!((mi - pr.m[i]).abs() < 3e-3, "mean {i}: {mi} vs {}", pr.m[i]);
            for j in 0..3 {
                let c = sq[i][j] / n as f64 - mi * sum[j] / n as f64;
                assert!(
                    (c - pr.p[i][j]).abs() < 3e-3,
                    "cov {i}{j}: {c} vs {}",
                    pr.p[i][j]
                );
            }
        }
    }
    /// The frame's update against importance sampling of the same frame (the prior
    /// state, the chord's direction and length drawn as in the module doc, weighted by
    /// the localisation noise's density at the observed position): ln p(z) and the
    /// posterior mean and covariance, at a third and a tenth of a step of noise and with
    /// the position off the predicted chord by a third of a radian.
    #[test]
    fn chord_update_matches_importance_sampling() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let g = Gauss {
            m: [0.3, -0.2, 0.7],
            p: [
                [0.002, 0.0005, 0.004],
                [0.0005, 0.003, -0.003],
                [0.004, -0.003, 0.12],
            ],
        };
        let (a, ht, drdt, len_var) = (0.5, 0.04, 0.01, 1e-4);
        let l = nalgebra::Matrix3::from_fn(|i, j| g.p[i][j])
            .cholesky()
            .unwrap()
            .l();
        for (frac, off) in [(1.0 / 3.0, 0.0), (0.1, 0.35), (0.1, -0.2)] {
            let r: f64 = (frac * a) * (frac * a);
            let phi_z = g.m[2] + ht + off;
            let z = [g.m[0] + a * phi_z.cos() + 0.01, g.m[1] + a * phi_z.sin()];
            let (post, ll) = chord_update(&g, 1.0, z, a, ht, drdt, len_var, r);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
            let n = 400_000;
            let (mut sw, mut sw2) = (0.0, 0.0);
            let mut sum = [0.0; 3];
            let mut sq = [[0.0; 3]; 3];
            for _ in 0..n {
                let e = nalgebra::Vector3::from_fn(|_, _| StandardNormal.sample(&mut rng));
                let x = nalgebra::Vector3::from(g.m) + l * e;
                let e1: f64 = StandardNormal.sample(&mut rng);
                let e2: f64 = StandardNormal.sample(&mut rng);
                let e3: f64 = StandardNormal.sample(&mut rng);
                let w1 = (2.0 * drdt / 3.0).sqrt() * e1;
                let phi = x[2] + ht + w1;
                let len = a + len_var.sqrt() * e3;
                let out = [
                    x[0] + len * phi.cos(),
                    x[1] + len * phi.sin(),
                    x[2] + 2.0 * ht + 1.5 * w1 + (0.5 * drdt).sqrt() * e2,
                ];
                let d2 = (z[0] - out[0]).powi(2) + (z[1] - out[1]).powi(2);
                let w = (-0.5 * d2 / r).exp() / (std::f64::consts::TAU * r);
                sw += w;
                sw2 += w * w;
                for i in 0..3 {
                    sum[i] += w * out[i];
                    for j in 0..3 {
                        sq[i][j] += w * out[i] * out[j];
                    }
                }
            }
            let ess = sw * sw / sw2;
            let ll_mc = (sw / n as f64).ln();
            assert!(ess > 2000.0, "effective samples {ess}");
            assert!(
                (ll - ll_mc).abs() < 4.0 / ess.sqrt(),
                "ln p(z) {ll} vs {ll_mc} (sigma {frac}, off {off})"
            );
            for i in 0..3 {
                let mi = sum[i] / sw;
                let sd = post.p[i][i].sqrt();
                assert!(
                    (mi - post.m[i]).abs() < 0.05 * sd,
                    "mean {i}: {mi} vs {} (sd {sd}, sigma {frac}, off {off})",
                    post.m[i]
                );
                for j in 0..3 {
                    let cij = sq[i][j] / sw - mi * sum[j] / sw;
                    let scale = (post.p[i][i] * post.p[j][j]).sqrt();
                    assert!(
                        (cij - post.p[i][j]).abs() < 0.05 * scale,
                        "cov {i}{j}: {cij} vs {} (sigma {frac}, off {off})",
                        post.p[i][j]
                    );
                }
            }
        }
    }

    /// One frame given the chord direction phi (independent of `chord_update`'s code):
    /// ln of the prior density of phi times the observation's density, and the
    /// posterior mean and covariance of (x', y', theta') given phi.
    #[allow(clippy::too_many_arguments)]
    fn given_phi(
        g: &Gauss,
        s: f64,
        z: [f64; 2],
        a: f64,
        ht: f64,
        drdt: f64,
        len_var: f64,
        r: f64,
        phi: f64,
    ) -> (f64, [f64; 3], nalgebra::Matrix3<f64>) {
        use nalgebra::{Matrix2, Matrix3, Vector3};
        let mphi = g.m[2] + s * ht;
        // Joint of (x, y, theta, w1, w2); phi = theta + s ht + w1,
        // theta' = theta + 2 s ht + 1.5 w1 + w2.
        let mut jm = nalgebra::SMatrix::<f64, 5, 5>::zeros();
        for i in 0..3 {
            for j in 0..3 {
                jm[(i, j)] = g.p[i][j];
            }
        }
        jm[(3, 3)] = 2.0 * drdt / 3.0;
        jm[(4, 4)] = 0.5 * drdt;
        // Linear map to (x, y, theta', phi).
        let mut t = nalgebra::SMatrix::<f64, 4, 5>::zeros();
        t[(0, 0)] = 1.0;
        t[(1, 1)] = 1.0;
        t[(2, 2)] = 1.0;
        t[(2, 3)] = 1.5;
        t[(2, 4)] = 1.0;
        t[(3, 2)] = 1.0;
        t[(3, 3)] = 1.0;
        let c4 = t * jm * t.transpose();
        let m4 = [g.m[0], g.m[1], g.m[2] + 2.0 * s * ht, mphi];
        let pphi = c4[(3, 3)];
        let d = phi - mphi;
        let mut mean = Vector3::zeros();
        let mut cov = Matrix3::zeros();
        for i in 0..3 {
            mean[i] = m4[i] + c4[(i, 3)] / pphi * d;
            for j in 0..3 {
                cov[(i, j)] = c4[(i, j)] - c4[(i, 3)] * c4[(j, 3)] / pphi;
            }
        }
        let u = [phi.cos(), phi.sin()];
        mean[0] += a * u[0];
        mean[1] += a * u[1];
        for i in 0..2 {
            for j in 0..2 {
                cov[(i, j)] += len_var * u[i] * u[j];
            }
        }
        let sm = Matrix2::new(cov[(0, 0)] + r, cov[(0, 1)], cov[(1, 0)], cov[(1, 1)] + r);
        let si = sm.try_inverse().unwrap();
        let nu = nalgebra::Vector2::new(z[0] - mean[0], z[1] - mean[1]);
        let tau = std::f64::consts::TAU;
        let lw = -0.5 * d * d / pphi
            - 0.5 * (tau * pphi).ln()
            - tau.ln()
            - 0.5 * sm.determinant().ln()
            - 0.5 * (nu.transpose() * si * nu)[0];
        let pc = cov.fixed_view::<3, 2>(0, 0).into_owned();
        let kg = pc * si;
        let pm = mean + kg * nu;
        let pcov = cov - kg * pc.transpose();
        (lw, [pm[0], pm[1], pm[2]], pcov)
    }

    /// ln p(z), posterior mean and covariance by the trapezoid rule on a grid over phi,
    /// zoomed onto the integrand's support (log-integrand within 60 of its maximum).
    #[allow(clippy::too_many_arguments)]
    fn brute_force(
        g: &Gauss,
        s: f64,
        z: [f64; 2],
        a: f64,
        ht: f64,
        drdt: f64,
        len_var: f64,
        r: f64,
    ) -> (f64, [f64; 3], nalgebra::Matrix3<f64>) {
        let f = |phi: f64| given_phi(g, s, z, a, ht, drdt, len_var, r, phi);
        let mphi = g.m[2] + s * ht;
        let (mut lo, mut hi) = (mphi - std::f64::consts::PI, mphi + std::f64::consts::PI);
        let n = 20_001;
        for _ in 0..8 {
            let h = (hi - lo) / (n - 1) as f64;
            let lws: Vec<f64> = (0..n).map(|i| f(lo + h * i as f64).0).collect();
            let lmax = lws.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let first = lws.iter().position(|&l| l > lmax - 60.0).unwrap();
            let last = lws.iter().rposition(|&l| l > lmax - 60.0).unwrap();
            let (nlo, nhi) = (lo + h * (first as f64 - 1.0), lo + h * (last as f64 + 1.0));
            lo = nlo.max(lo);
            hi = nhi.min(hi);
        }
        let h = (hi - lo) / (n - 1) as f64;
        let pts: Vec<_> = (0..n).map(|i| f(lo + h * i as f64)).collect();
        let lmax = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = pts.iter().map(|p| (p.0 - lmax).exp()).collect();
        let sw: f64 = w.iter().sum();
        let mut m = [0.0; 3];
        for (wi, p) in w.iter().zip(&pts) {
            for k in 0..3 {
                m[k] += wi * p.1[k] / sw;
            }
        }
        let mut c = nalgebra::Matrix3::zeros();
        for (wi, p) in w.iter().zip(&pts) {
            let dm = nalgebra::Vector3::new(p.1[0] - m[0], p.1[1] - m[1], p.1[2] - m[2]);
            c += (p.2 + dm * dm.transpose()) * (wi / sw);
        }
        (lmax + (sw * h).ln(), m, c)
    }

    /// `chord_update` against the brute-force integral over phi at the noise-free
    /// filter's scales (step 1, alpha dt 1/15, D_R dt 1/150, the chord length's spread
    /// of the module's `FrameModel`, about 1.1e-3 step), sigma 1e-4, 1e-2 and 1/3 of a
    /// step, the position on and off the predicted chord and off the chord's length.
    /// With the Gauss-Newton covariance held at the mean chord's direction, ln p(z) was
    /// 6.04 nats low at sigma 1e-4, off -0.1 rad, length +1 % (-19.934 vs -13.896; the
    /// heading's mean off by 3.1e-3 rad) and 5.4e-4 low at off 0.1, length +0.3 %.
    #[test]
    fn chord_update_matches_the_integral_at_small_noise() {
        let (a, ht, drdt) = (1.0, 1.0 / 30.0, 1.0 / 150.0);
        let len_var = 2.0 * (a * drdt / 6.0f64).powi(2);
        for frac in [1e-4, 1e-2, 1.0 / 3.0] {
            let r: f64 = (frac * a) * (frac * a);
            let g = Gauss {
                m: [0.3, -0.2, 0.7],
                p: [
                    [r, 0.0, 0.1 * r.sqrt() * 0.05],
                    [0.0, r, -0.05 * r.sqrt() * 0.05],
                    [0.1 * r.sqrt() * 0.05, -0.05 * r.sqrt() * 0.05, 0.0025],
                ],
            };
            for (off, dl) in [
                (0.0, 0.0),
                (0.05, 0.0),
                (-0.1, 0.0),
                (0.2, 0.0),
                (0.05, 1e-3),
                (0.1, 3e-3),
                (-0.1, 1e-2),
                (0.0, 1e-2),
            ] {
                let phi_z = g.m[2] + ht + off;
                let z = [
                    g.m[0] + a * (1.0 + dl) * phi_z.cos() + 0.5 * frac * a,
                    g.m[1] + a * (1.0 + dl) * phi_z.sin(),
                ];
                let (post, ll) = chord_update(&g, 1.0, z, a, ht, drdt, len_var, r);
                let (ll_b, m_b, c_b) = brute_force(&g, 1.0, z, a, ht, drdt, len_var, r);
                let what = format!("sigma {frac:e} step, off {off} rad, length +{dl}");
                assert!((ll - ll_b).abs() < 1e-5, "ln p(z) {ll} vs {ll_b} ({what})");
                for i in 0..3 {
                    let sd = c_b[(i, i)].sqrt();
                    assert!(
                        (post.m[i] - m_b[i]).abs() < 1e-3 * sd,
                        "mean {i}: {} vs {} (sd {sd}, {what})",
                        post.m[i],
                        m_b[i]
                    );
                    for j in 0..3 {
                        let scale = (c_b[(i, i)] * c_b[(j, j)]).sqrt();
                        assert!(
                            (post.p[i][j] - c_b[(i, j)]).abs() < 1e-3 * scale,
                            "cov {i}{j}: {} vs {} ({what})",
                            post.p[i][j],
                            c_b[(i, j)]
                        );
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod noise_estimate {
    use super::*;
    use crate::gait::synth::{simulate_tracks, SynthParams};

    fn estimate(alpha: f64, rot: f64, frac: f64, fps: f64, dur: f64) -> Vec<f64> {
        let speed = 1.0;
        let p = SynthParams {
            alpha,
            lambda: crate::numbers::switching_rate(alpha.max(1e-9), 0.5),
            speed,
            rot_noise: rot,
            trans_noise: 0.0,
            pos_noise: frac * speed / fps,
            fps,
            duration: dur,
        };
        simulate_tracks(&p, 4, 7)
            .iter()
            .map(|t| {
                let seg = [Segment {
                    start_frame: 0,
                    x: t.x.clone(),
                    y: t.y.clone(),
                }];
                localisation_noise_estimate(&seg).unwrap() / (speed / fps)
            })
            .collect()
    }

    /// Analytic case: a straight run at constant speed, where the second differences
    /// are noise only (sigma^2 = (c_2 - c_3) / 2 exactly in expectation); and the
    /// switching head model with rotational noise at the noise floor's point.
    #[test]
    fn noise_estimate_recovers_sigma() {
        // Over 60 000 frames of pure noise the estimate's sd is about 2 % (the sd of
        // c_2 - c_3 is 0.22 sigma^2 / sqrt(frames / 1000)).
        let straight = estimate(1e-9, 0.0, 0.2, 30.0, 2000.0);
        let floor = estimate(2.0, 0.2, 1.0 / 3.0, 30.0, 120.0);
        let free: Vec<f64> = estimate(2.0, 0.4, 0.0, 30.0, 120.0)
            .into_iter()
            .chain(estimate(30.0, 12.0, 0.0, 1067.0, 3.0))
            .collect();
        let low = estimate(30.0, 12.0, 0.03, 1067.0, 3.0);
        let tenth = estimate(2.0, 0.2, 0.1, 30.0, 120.0);
        eprintln!("{straight:?} {floor:?} {free:?} {low:?} {tenth:?}");
        for e in straight {
            assert!((e / 0.2 - 1.0).abs() < 0.08, "straight run: {e} for 0.2");
        }
        for e in floor {
            assert!((e * 3.0 - 1.0).abs() < 0.25, "floor point: {e} for 1/3");
        }
        // Noise-free tracks, both regimes' frame rates: well below the auto threshold.
        for e in free {
            assert!(e < 0.5 * AUTO_NOISE_STEP_FRACTION, "noise-free: {e}");
        }
        // 3 % of a step (the recovery tables' noise) stays below it, a tenth above.
        for e in low {
            assert!(
                e < AUTO_NOISE_STEP_FRACTION && (e / 0.03 - 1.0).abs() < 0.4,
                "{e}"
            );
        }
        for e in tenth {
            assert!(
                e > AUTO_NOISE_STEP_FRACTION && (e / 0.1 - 1.0).abs() < 0.25,
                "{e}"
            );
        }
    }
}

#[cfg(test)]
mod noise_free {
    use super::*;
    use crate::gait::synth::{SynthParams, SynthTrack};

    /// Positions drawn from this module's own chord model (switches at frame ends, the
    /// chord direction's and the heading's noise as in the module doc), so that a fit
    /// error is the filter's and not a mismatch of models.
    fn own_model_track(p: &SynthParams, k: u64) -> SynthTrack {
        use rand::Rng;
        use rand_distr::StandardNormal;
        let mut rng = crate::util::rng_for(77, k);
        let dt = 1.0 / p.fps;
        let n = (p.duration * p.fps) as usize + 1;
        let q = 0.5 * (1.0 - (-2.0 * p.lambda * dt).exp());
        let ad = p.alpha * dt;
        let dr = p.rot_noise * dt;
        let a = p.speed * dt * (0.5 * ad).sin() / (0.5 * ad) * (1.0 - dr / 6.0);
        let (mut th, mut s, mut x, mut y) = (0.3f64, 1.0, 0.0f64, 0.0f64);
        let mut tr = SynthTrack {
            x: vec![],
            y: vec![],
            theta: vec![],
            sign: vec![],
            n_switches: 0,
        };
        for _ in 0..n {
            let ex: f64 = rng.sample(StandardNormal);
            let ey: f64 = rng.sample(StandardNormal);
            tr.x.push(x + p.pos_noise * ex);
            tr.y.push(y + p.pos_noise * ey);
            let w1 = (2.0 * dr / 3.0).sqrt() * rng.sample::<f64, _>(StandardNormal);
            let w2 = (0.5 * dr).sqrt() * rng.sample::<f64, _>(StandardNormal);
            let phi = th + s * ad / 2.0 + w1;
            x += a * phi.cos();
            y += a * phi.sin();
            th += s * ad + 1.5 * w1 + w2;
            if rng.gen::<f64>() < q {
                s = -s;
            }
        }
        tr
    }

    /// Median relative errors of alpha and lambda of the state-space fit (options
    /// `opts`, started from the chord fit) on `count` noise-free tracks of `duration`
    /// s from the filter's own model (gamma 0.68, D_R / alpha = 0.1, 30 frames/s);
    /// each track's errors and sigma are printed.
    fn own_model_median_errors(duration: f64, count: u64, opts: &KalmanOptions) -> (f64, f64) {
        let (alpha, gamma, fps) = (2.0, 0.68, 30.0);
        let lambda = crate::numbers::switching_rate(alpha, gamma);
        let p = SynthParams {
            alpha,
            lambda,
            speed: 1.0,
            rot_noise: 0.1 * alpha,
            trans_noise: 0.0,
            pos_noise: 0.0,
            fps,
            duration,
        };
        let dt = 1.0 / fps;
        let chords = super::super::likelihood::LikelihoodOptions {
            model: super::super::likelihood::LikelihoodModel::Chords,
            ..Default::default()
        };
        let (mut ra, mut rl) = (vec![], vec![]);
        for k in 0..count {
            let tr = own_model_track(&p, k);
            let segs = [Segment {
                start_frame: 0,
                x: tr.x,
                y: tr.y,
            }];
            let start = super::super::likelihood::fit_likelihood(&segs, dt, &chords).unwrap();
            let f = fit_state_space(&segs, dt, &start, opts).unwrap();
            eprintln!(
                "track {k}: alpha {:+.3} lambda {:+.3} sigma {:.2e}",
                f.alpha / alpha - 1.0,
                f.lambda / lambda - 1.0,
                f.pos_noise
            );
            ra.push(f.alpha / alpha - 1.0);
            rl.push(f.lambda / lambda - 1.0);
        }
        let (a, l) = (
            crate::numbers::median(&ra).unwrap(),
            crate::numbers::median(&rl).unwrap(),
        );
        eprintln!("median alpha {a:+.3} lambda {l:+.3}");
        (a, l)
    }

    /// Exactly recorded positions from the filter's own model (module doc, "The
    /// noise-free limit"): without the radial model error the median alpha was +60 %
    /// and lambda about 15 times the truth on these tracks; with it, measured +2.1 %
    /// and -3.8 % (8 tracks of 120 s, D_R / alpha = 0.1, gamma 0.68, 30 frames/s).
    #[test]
    fn noise_free_positions_of_the_filters_own_model_are_fitted() {
        let (a, l) = own_model_median_errors(120.0, 8, &Default::default());
        assert!(a.abs() < 0.08, "alpha {a}");
        assert!(l.abs() < 0.2, "lambda {l}");
    }

    /// The same with [`KalmanOptions::exact_frame_update`] and pruning on, on 3 tracks
    /// of 40 s (a check, not a bound: ignored, run with `--ignored`; it prints the
    /// median errors, BENCHMARKS.md has the numbers measured).
    #[test]
    #[ignore]
    fn noise_free_tracks_with_the_exact_frame_update() {
        let opts = KalmanOptions {
            exact_frame_update: true,
            prune_hypotheses: true,
            ..Default::default()
        };
        own_model_median_errors(40.0, 3, &opts);
    }
}

#[cfg(test)]
mod profile {
    use super::*;
    use crate::gait::likelihood::{fit_likelihood, LikelihoodModel, LikelihoodOptions};
    use crate::gait::synth::{simulate_tracks, SynthParams};

    /// Track `k` of the noise-floor example's draw (seed, gait gamma, noise in steps),
    /// of `duration` s, with its chord fit.
    fn floor_track(seed: u64, gamma: f64, frac: f64, k: usize, duration: f64) -> Vec<Segment> {
        let p = SynthParams {
            alpha: 2.0,
            lambda: crate::numbers::switching_rate(2.0, gamma),
            speed: 1.0,
            rot_noise: 0.2,
            trans_noise: 0.0,
            pos_noise: frac / 30.0,
            fps: 30.0,
            duration,
        };
        let t = simulate_tracks(&p, k + 1, seed).swap_remove(k);
        vec![Segment {
            start_frame: 0,
            x: t.x,
            y: t.y,
        }]
    }

    fn chords(segs: &[Segment]) -> LikelihoodFit {
        let o = LikelihoodOptions {
            model: LikelihoodModel::Chords,
            ..Default::default()
        };
        fit_likelihood(segs, 1.0 / 30.0, &o).unwrap()
    }

    /// The noise-floor example's seed 1, gamma 0.68, sigma = step / 10, track 3: Newton
    /// stopped where the information is not negative definite (D_R 0.41 for 0.2,
    /// sigma 0.61 of the truth, no alpha, lambda or gamma interval, silently). The
    /// D_R profile's first points lie 540 above that; restarted from one, the fit
    /// has information intervals and the noise where it belongs.
    #[test]
    fn a_fit_stopped_off_the_maximum_is_restarted_from_its_profile() {
        let segs = floor_track(1, 0.68, 0.1, 3, 120.0);
        // Started as it was then, from a chord fit whose sigma is 0 (the chord fit
        // now settles sigma, D_R and v first, which avoids this saddle on this track;
        // the restart is what catches the ones it does not).
        let mut start = chords(&segs);
        start.pos_noise = 0.0;
        let f = fit_state_space(&segs, 1.0 / 30.0, &start, &Default::default()).unwrap();
        let note = f.intervals.note.clone().unwrap_or_default();
        assert!(note.contains("restarted"), "{note}");
        assert_eq!(f.intervals.method, IntervalMethod::Information);
        let sigma = 0.1 / 30.0;
        assert!(
            (f.pos_noise / sigma - 1.0).abs() < 0.1,
            "sigma {}",
            f.pos_noise
        );
        let rot = f.rot_noise.unwrap();
        assert!((rot / 0.2 - 1.0).abs() < 0.2, "D_R {rot}");
        for (ci, est) in [
            (f.alpha_ci, f.alpha),
            (f.lambda_ci, f.lambda),
            (f.gamma_ci, f.gamma),
        ] {
            let (a, b) = ci.expect("an interval after the restart");
            assert!(a < est && est < b);
        }
    }

    /// gamma's profile point is a maximum over the other parameters: on a track without
    /// rotational noise (alpha pinned to 0.02 %), its log-likelihood is at least that
    /// of the point with alpha and everything else held at the fit and lambda moved to
    /// give the pinned gamma (a feasible point, so a lower bound). From the plain warm
    /// start (ln lambda held, alpha moved) Newton stalled thousands below it.
    #[test]
    fn gamma_profile_points_lie_above_the_alpha_held_point() {
        let dt = 1.0 / 30.0;
        let p = SynthParams {
            alpha: 2.0,
            lambda: crate::numbers::switching_rate(2.0, 0.68),
            speed: 1.0,
            rot_noise: 0.0,
            trans_noise: 0.0,
            pos_noise: 1.0 / 90.0,
            fps: 30.0,
            duration: 60.0,
        };
        let t = simulate_tracks(&p, 1, 2).swap_remove(0);
        let segs = vec![Segment {
            start_frame: 0,
            x: t.x,
            y: t.y,
        }];
        let start = chords(&segs);
        let opts = KalmanOptions {
            prune_hypotheses: true,
            ..Default::default()
        };
        let fit = fit_state_space(&segs, dt, &start, &opts).unwrap();
        let (mut data, lo) = prepare(&segs, dt, &start).unwrap();
        data.prune = true;
        let f = |p: &Vec5| objective(&data, &lo, p);
        let p_hat = Vec5::from([
            fit.alpha.ln(),
            fit.lambda.ln(),
            fit.speed.ln(),
            fit.rot_noise.unwrap_or(lo[3].exp()).ln().max(lo[3]),
            fit.pos_noise.ln(),
        ]);
        let l_hat = f(&p_hat);
        let q_hat = Target::LogGamma.q_of(&p_hat);
        for d in [-0.3, 0.3] {
            let t = q_hat[0] + d;
            let (_, l) = profile_point(&f, &lo, Target::LogGamma, t, &q_hat, 2e-3);
            let mut held = p_hat;
            held[1] = p_hat[0] - t;
            let l_held = f(&held);
            // What the profile point was before it tried the alpha-held start.
            let g = |q: &Vec5| f(&Target::LogGamma.p_of(q));
            let mut q0 = q_hat;
            q0[0] = t;
            let mut pinned = [false; NP];
            pinned[0] = true;
            let (_, l_plain, _, _) =
                maximise(&g, q0, g(&q0), &lo, &pinned, PROFILE_POINT_ITER, 2e-3);
            eprintln!("shift {d}: max {l_hat:.2}, alpha held {l_held:.2}, profile {l:.2}, from the ln-lambda-held start {l_plain:.2}");
            assert!(l_held < l_hat, "{l_held} {l_hat}");
            assert!(
                l >= l_held - 1e-6,
                "shift {d}: profile {l}, alpha held {l_held}, max {l_hat}"
            );
        }
    }

    /// Profile intervals on a well-behaved track (the floor point, sigma = step / 3,
    /// 60 s): each end, re-evaluated by a fresh maximisation from the estimate (not
    /// the search's warm starts), lies 3.84 below the maximum in twice the
    /// log-likelihood; and the profile and information intervals agree to 20 % of
    /// the information interval's width (the likelihood is nearly quadratic here).
    #[test]
    fn profile_intervals_meet_the_criterion_and_match_the_information() {
        let dt = 1.0 / 30.0;
        let segs = floor_track(1, 0.68, 1.0 / 3.0, 0, 60.0);
        let start = chords(&segs);
        let info = fit_state_space(&segs, dt, &start, &Default::default()).unwrap();
        let opts = KalmanOptions {
            profile_all: true,
            ..Default::default()
        };
        let prof = fit_state_space(&segs, dt, &start, &opts).unwrap();
        eprintln!(
            "profile intervals for every parameter: {} evaluations",
            prof.intervals.profile_evaluations
        );
        assert_eq!(prof.intervals.method, IntervalMethod::Profile);
        assert_eq!(prof.alpha, info.alpha);
        let (data, lo) = prepare(&segs, dt, &start).unwrap();
        let f = |p: &Vec5| objective(&data, &lo, p);
        let p_hat = Vec5::from([
            prof.alpha.ln(),
            prof.lambda.ln(),
            prof.speed.ln(),
            prof.rot_noise.unwrap().ln(),
            prof.pos_noise.ln(),
        ]);
        let l_hat = f(&p_hat);
        assert!((l_hat - prof.log_likelihood).abs() < 1e-6);
        let cases = [
            (Target::Coord(0), prof.alpha, prof.alpha_ci, info.alpha_ci),
            (
                Target::Coord(1),
                prof.lambda,
                prof.lambda_ci,
                info.lambda_ci,
            ),
            (Target::Coord(2), prof.speed, prof.speed_ci, info.speed_ci),
            (Target::LogGamma, prof.gamma, prof.gamma_ci, info.gamma_ci),
        ];
        for (target, est, pci, ici) in cases {
            let (a, b) = pci.expect("profile interval");
            let (ia, ib) = ici.expect("information interval");
            eprintln!(
                "{}: profile {a:.5}-{b:.5}, information {ia:.5}-{ib:.5}",
                target.name()
            );
            assert!(a < est && est < b, "{}", target.name());
            let w = ib - ia;
            assert!(
                (a - ia).abs() < 0.2 * w && (b - ib).abs() < 0.2 * w,
                "{}",
                target.name()
            );
            let q_hat = target.q_of(&p_hat);
            let t_hat = q_hat[target.index()];
            for end in [a, b] {
                let t = t_hat + (end / est).ln();
                let (_, l) = profile_point(&f, &lo, target, t, &q_hat, 2e-3);
                let drop = 2.0 * (l_hat - l);
                assert!(
                    (drop - PROFILE_CRIT).abs() < 0.05,
                    "{}: {drop}",
                    target.name()
                );
            }
        }
    }

    /// The example's raw state-space start on a track: the chord fit as `auto` hands
    /// it over (not settled).
    fn raw_start(segs: &[Segment]) -> LikelihoodFit {
        let o = LikelihoodOptions::default();
        crate::gait::likelihood::fit_chords_var(segs, 1.0 / 30.0, &o)
            .unwrap()
            .0
    }

    /// Analytic case: a log-likelihood that does not depend on the profiled
    /// coordinate (a quadratic in the others) has a flat profile, so both ends are
    /// unbounded, and the search must stop at the cap. At this estimate, t_hat - 6 -
    /// t_hat rounds to just below 6, which made the outward search re-evaluate the
    /// same point for ever (the track of the last test).
    #[test]
    fn a_flat_profile_ends_unbounded_at_the_cap() {
        let t_hat = -5.854_830_608_781_683_5;
        assert!(((t_hat - PROFILE_CAP) - t_hat).abs() < PROFILE_CAP);
        let centre = Vec5::from([t_hat, 0.3, -0.2, 1.0, -4.0]);
        let f = |p: &Vec5| -(1..NP).map(|i| (p[i] - centre[i]).powi(2)).sum::<f64>();
        let lo = Vec5::from_element(f64::NEG_INFINITY);
        let spent = std::cell::Cell::new(0);
        let budget = Budget {
            end: PROFILE_END_BUDGET,
            fit: PROFILE_FIT_BUDGET,
        };
        let (ends, l_best) = profile_interval(
            &f,
            &lo,
            &centre,
            0.0,
            Target::Coord(0),
            0.02,
            2e-3,
            true,
            &spent,
            budget,
        )
        .unwrap();
        assert_eq!(ends, [End::Unbounded, End::Unbounded]);
        assert!(l_best.abs() < 1e-9);
        // 12 outward points an end (0.02 growing by 1.6 reaches 6 at the 12th).
        assert!(
            spent.get() <= 2 * 12 * PROFILE_POINT_MAX_EVALS,
            "{}",
            spent.get()
        );
        assert!(spent.get() >= 2 * 12, "{}", spent.get());
    }

    /// Analytic case: for a Gaussian log-likelihood (correlated, so the other
    /// coordinates move along the profile) the profile interval is the estimate
    /// +- 1.96 sd of the marginal; and a budget smaller than the search stops it
    /// with the evaluations spent bounded by the budget plus one point.
    #[test]
    fn a_quadratic_profile_ends_at_the_marginal_sd_and_budgets_stop_it() {
        let centre = Vec5::from([0.5, -1.0, 0.0, 2.0, -3.0]);
        // Precision matrix: diagonal 4, 1, 1, 1, 1 with a 0.5 coupling of 0 and 1.
        let mut prec = Mat5::identity();
        prec[(0, 0)] = 4.0;
        prec[(0, 1)] = 0.5;
        prec[(1, 0)] = 0.5;
        let f = |p: &Vec5| {
            let d = p - centre;
            -0.5 * d.dot(&(prec * d))
        };
        let sd0 = prec.try_inverse().unwrap()[(0, 0)].sqrt();
        let lo = Vec5::from_element(f64::NEG_INFINITY);
        let run = |end: usize, fit: usize| {
            let spent = std::cell::Cell::new(0);
            let r = profile_interval(
                &f,
                &lo,
                &centre,
                0.0,
                Target::Coord(0),
                0.1,
                2e-3,
                true,
                &spent,
                Budget { end, fit },
            )
            .unwrap();
            (r.0, spent.get())
        };
        let (ends, spent) = run(PROFILE_END_BUDGET, PROFILE_FIT_BUDGET);
        let want = 1.959_964 * sd0;
        match ends {
            [End::At(a), End::At(b)] => {
                assert!((a + want).abs() < 2e-3 * want, "{a} against -{want}");
                assert!((b - want).abs() < 2e-3 * want, "{b} against {want}");
            }
            e => panic!("{e:?}"),
        }
        assert!(spent < PROFILE_END_BUDGET, "{spent}");
        // An end budget of one evaluation: each end stops after its first point.
        let (ends, spent1) = run(1, PROFILE_FIT_BUDGET);
        for e in ends {
            assert!(
                matches!(
                    e,
                    End::OutOfBudget {
                        fit_wide: false,
                        budget: 1,
                        ..
                    }
                ),
                "{e:?}"
            );
        }
        assert!(spent1 <= 2 * PROFILE_POINT_MAX_EVALS, "{spent1}");
        // A fit budget of one evaluation: the second end never starts.
        let (ends, spent2) = run(PROFILE_END_BUDGET, 1);
        assert!(
            matches!(ends[1], End::OutOfBudget { fit_wide: true, reached, .. } if reached == 0.0),
            "{ends:?}"
        );
        assert!(spent2 <= 1 + PROFILE_POINT_MAX_EVALS, "{spent2}");
    }

    /// Seed 1's floor track 6 (gamma 0.68, sigma = step / 3, 120 s: index 6 of
    /// `simulate_tracks(.., 12, 1)` as the noise-floor example draws it): from its raw
    /// chord start (alpha 6e-4) Newton stops where the information is not negative
    /// definite, near alpha 0.003; alpha's lower profile end is flat to the cap and
    /// the search then ran for ever (`gait_noise_floor 12 1 auto floor` did not finish
    /// in 25 min). Now the lower end is unbounded, the upper end meets a higher point
    /// and the fit restarts from it; and with a budget too small for that it stops
    /// with no interval and says so.
    #[test]
    fn a_flat_profile_end_on_a_floor_track_stops_within_its_budget() {
        let dt = 1.0 / 30.0;
        let p = SynthParams {
            alpha: 2.0,
            lambda: crate::numbers::switching_rate(2.0, 0.68),
            speed: 1.0,
            rot_noise: 0.2,
            trans_noise: 0.0,
            pos_noise: 1.0 / 3.0 / 30.0,
            fps: 30.0,
            duration: 120.0,
        };
        let t = simulate_tracks(&p, 12, 1).swap_remove(6);
        let segs = vec![Segment {
            start_frame: 0,
            x: t.x,
            y: t.y,
        }];
        let start = raw_start(&segs);
        assert!(start.alpha < 0.01, "chord start alpha {}", start.alpha);
        // Without the restart out of the no-turning basin (which now catches this
        // fit first: `leave_no_turning_basin`), the profile fallback's path.
        let no_basin = KalmanOptions {
            no_turning_restart: false,
            ..Default::default()
        };
        let f = fit_state_space(&segs, dt, &start, &no_basin).unwrap();
        let note = f.intervals.note.clone().unwrap_or_default();
        eprintln!("{note}; {} evaluations", f.intervals.profile_evaluations);
        assert!(note.contains("restarted"), "{note}");
        assert_eq!(f.intervals.method, IntervalMethod::Information, "{note}");
        assert!(f.intervals.profile_evaluations > 0);
        assert!(
            f.intervals.profile_evaluations <= PROFILE_END_BUDGET,
            "{}",
            f.intervals.profile_evaluations
        );
        assert!((f.alpha / 2.0 - 1.0).abs() < 0.1, "alpha {}", f.alpha);
        // The restarted maximum's alpha profile: both ends 3.84 below it, each
        // re-evaluated by a fresh maximisation from the estimate.
        let (data, lo) = prepare(&segs, dt, &start).unwrap();
        let obj = |q: &Vec5| objective(&data, &lo, q);
        let p_hat = Vec5::from([
            f.alpha.ln(),
            f.lambda.ln(),
            f.speed.ln(),
            f.rot_noise.unwrap().ln(),
            f.pos_noise.ln(),
        ]);
        let l_hat = obj(&p_hat);
        let spent = std::cell::Cell::new(0);
        let budget = Budget {
            end: PROFILE_END_BUDGET,
            fit: PROFILE_FIT_BUDGET,
        };
        let se = f.rel_se_alpha.unwrap();
        let (ends, _) = profile_interval(
            &obj,
            &lo,
            &p_hat,
            l_hat,
            Target::Coord(0),
            1.96 * se,
            2e-3,
            false,
            &spent,
            budget,
        )
        .unwrap();
        eprintln!("alpha profile {ends:?}: {} evaluations", spent.get());
        assert!(spent.get() <= 2 * PROFILE_END_BUDGET, "{}", spent.get());
        for e in ends {
            let End::At(d) = e else {
                panic!("{e:?}");
            };
            let (_, l) = profile_point(&obj, &lo, Target::Coord(0), p_hat[0] + d, &p_hat, 2e-3);
            let drop = 2.0 * (l_hat - l);
            assert!((drop - PROFILE_CRIT).abs() < 0.05, "{drop}");
        }
        // A budget of 50 evaluations an end, 120 for the fit: no restart, no alpha,
        // lambda or gamma interval, and the note says which budget ran out.
        let opts = KalmanOptions {
            profile_end_budget: 50,
            profile_fit_budget: 120,
            ..no_basin
        };
        let g = fit_state_space(&segs, dt, &start, &opts).unwrap();
        let note = g.intervals.note.clone().unwrap_or_default();
        eprintln!("{note}; {} evaluations", g.intervals.profile_evaluations);
        assert_eq!(g.intervals.method, IntervalMethod::None, "{note}");
        assert!(note.contains("ran out of its budget"), "{note}");
        assert!(g.alpha_ci.is_none() && g.lambda_ci.is_none() && g.gamma_ci.is_none());
        assert!(
            g.intervals.profile_evaluations <= 120 + PROFILE_POINT_MAX_EVALS,
            "{}",
            g.intervals.profile_evaluations
        );
    }
}

/// The filter's reduction of the sign hypotheses against a run-length (fixed-lag)
/// filter that keeps each sign's hypotheses apart by the frames since their last
/// switch, up to `K`, merging (by moments) only those older than that: the exact
/// forward algorithm of the sign chain as K grows, at K + 1 times the cost.
#[cfg(test)]
mod reduction {
    use super::*;
    use crate::gait::synth::{simulate_tracks, SynthParams};

    fn merge_n(parts: &[(f64, Gauss)]) -> (f64, Gauss) {
        let w: f64 = parts.iter().map(|p| p.0).sum();
        if w <= 0.0 {
            return (0.0, parts[0].1);
        }
        let mut out = Gauss {
            m: [0.0; 3],
            p: [[0.0; 3]; 3],
        };
        for (pw, g) in parts {
            for i in 0..3 {
                out.m[i] += pw / w * g.m[i];
            }
        }
        for (pw, g) in parts {
            let d: Vec<f64> = (0..3).map(|i| g.m[i] - out.m[i]).collect();
            for i in 0..3 {
                for j in 0..3 {
                    out.p[i][j] += pw / w * (g.p[i][j] + d[i] * d[j]);
                }
            }
        }
        (w, out)
    }

    /// The run-length filter's log-likelihood; the model as in [`loglik`] (start,
    /// chord, radial model error and switch spread the same).
    fn run_length_loglik(d: &Data, par: &Params, k: usize) -> f64 {
        let fm = FrameModel::new(d, par);
        let (q, switch_var) = (fm.q, fm.switch_var);
        let na = k + 1;
        let sg = [1.0, -1.0];
        let mut total = 0.0;
        for &(s, k0) in &d.segs {
            let g0 = fm.start(s, k0);
            // Both signs start as old hypotheses (age k), as the filter's two Gaussians.
            let mut g = vec![g0; 2 * na];
            let mut w = vec![0.0; 2 * na];
            w[k] = 0.5;
            w[na + k] = 0.5;
            for i in k0 + 1..s.len() {
                let z = [s.x[i], s.y[i]];
                let mut ng = g.clone();
                let mut nw = vec![0.0; 2 * na];
                for sp in 0..2 {
                    let other = 1 - sp;
                    let mut parts: Vec<(f64, Gauss)> = (0..na)
                        .map(|a| {
                            let mut c = g[other * na + a];
                            c.p[2][2] += switch_var;
                            (q * w[other * na + a], c)
                        })
                        .collect();
                    if k == 0 {
                        parts.push(((1.0 - q) * w[sp * na], g[sp * na]));
                    }
                    (nw[sp * na], ng[sp * na]) = merge_n(&parts);
                    for ap in 1..na {
                        let mut parts =
                            vec![((1.0 - q) * w[sp * na + ap - 1], g[sp * na + ap - 1])];
                        if ap == k {
                            parts.push(((1.0 - q) * w[sp * na + k], g[sp * na + k]));
                        }
                        (nw[sp * na + ap], ng[sp * na + ap]) = merge_n(&parts);
                    }
                }
                let mut ls = vec![0.0; 2 * na];
                for sp in 0..2 {
                    for a in 0..na {
                        let j = sp * na + a;
                        (ng[j], ls[j]) = fm.step(&ng[j], sg[sp], z);
                    }
                }
                let lm = ls.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let mut tot = 0.0;
                for j in 0..2 * na {
                    nw[j] *= (ls[j] - lm).exp();
                    tot += nw[j];
                }
                total += lm + tot.ln();
                for v in nw.iter_mut() {
                    *v /= tot;
                }
                (g, w) = (ng, nw);
            }
        }
        total
    }

    /// The log-likelihood at lambda x 1/4, 1/2, 1, 2 (the rest at the truth) by the
    /// filter and by the run-length filter with K = 16, on one 120 s track.
    fn scans(rot: f64, frac: f64) -> ([f64; 4], [f64; 4]) {
        let (alpha, speed, fps) = (2.0, 1.0, 30.0);
        let dt = 1.0 / fps;
        let lambda = crate::numbers::switching_rate(alpha, 0.68);
        let p = SynthParams {
            alpha,
            lambda,
            speed,
            rot_noise: rot,
            trans_noise: 0.0,
            pos_noise: frac * speed * dt,
            fps,
            duration: 120.0,
        };
        let t = simulate_tracks(&p, 1, 1).remove(0);
        let seg = [Segment {
            start_frame: 0,
            x: t.x,
            y: t.y,
        }];
        let min_dist = (5.0 * frac * speed * dt).max(speed * dt);
        let segs: Vec<(&Segment, usize)> = seg
            .iter()
            .filter_map(|s| start_frame(s, min_dist).map(|k| (s, k)))
            .collect();
        let d = Data {
            segs,
            dt,
            n_obs: 0,
            prune: true,
            exact: false,
        };
        let mut imm = [0.0; 4];
        let mut rl = [0.0; 4];
        for (j, f) in [0.25, 0.5, 1.0, 2.0].into_iter().enumerate() {
            let par = Params {
                alpha,
                lambda: lambda * f,
                speed,
                rot: rot.max(1e-8 / dt),
                sigma: frac * speed * dt,
            };
            imm[j] = loglik(&d, &par, None);
            rl[j] = run_length_loglik(&d, &par, 16);
        }
        (imm, rl)
    }

    fn argmax(v: &[f64; 4]) -> usize {
        (0..4).max_by(|&a, &b| v[a].total_cmp(&v[b])).unwrap()
    }

    /// At K = 0 the run-length filter is the IMM with plain merges: its bookkeeping
    /// checked against the filter's.
    #[test]
    fn the_run_length_filter_at_lag_zero_is_the_plain_imm() {
        let (alpha, fps) = (2.0, 30.0);
        let p = SynthParams {
            alpha,
            lambda: 0.5,
            speed: 1.0,
            rot_noise: 0.2,
            trans_noise: 0.0,
            pos_noise: 0.1 / fps,
            fps,
            duration: 20.0,
        };
        let t = simulate_tracks(&p, 1, 2).remove(0);
        let seg = [Segment {
            start_frame: 0,
            x: t.x,
            y: t.y,
        }];
        let segs: Vec<(&Segment, usize)> = seg
            .iter()
            .filter_map(|s| start_frame(s, 1.0 / fps).map(|k| (s, k)))
            .collect();
        let d = Data {
            segs,
            dt: 1.0 / fps,
            n_obs: 0,
            prune: false,
            exact: false,
        };
        let par = Params {
            alpha,
            lambda: 0.5,
            speed: 1.0,
            rot: 0.2,
            sigma: 0.1 / fps,
        };
        let imm = loglik(&d, &par, None);
        let l0 = run_length_loglik(&d, &par, 0);
        assert!(
            imm.is_finite() && (imm - l0).abs() < 1e-6 * imm.abs(),
            "imm {imm} lag 0 {l0}"
        );
    }

    /// Without rotational noise the plain IMM's likelihood peaked at an eighth of the
    /// true lambda (BENCHMARKS.md); the filter now peaks where the run-length filter
    /// does (at the truth) and is within a few log-units of it a frame's worth.
    #[test]
    fn the_reduction_follows_the_run_length_filter() {
        for (rot, frac) in [(0.0, 0.05), (0.0, 1.0 / 3.0), (0.2, 1.0 / 3.0)] {
            let (imm, rl) = scans(rot, frac);
            assert_eq!(argmax(&rl), 2, "reference {rl:?} (D_R {rot}, sigma {frac})");
            assert_eq!(
                argmax(&imm),
                2,
                "filter {imm:?} against {rl:?} (D_R {rot}, sigma {frac})"
            );
            // About 3600 frames: the reference is higher (less collapsed), by at most
            // 0.02 a frame (measured: 16 to 55).
            for j in 0..4 {
                assert!(
                    rl[j] - imm[j] > -5.0 && rl[j] - imm[j] < 72.0,
                    "filter {imm:?} against {rl:?} (D_R {rot}, sigma {frac})"
                );
            }
        }
    }
}
