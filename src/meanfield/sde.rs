//! The dimensionless head SDE (supplement eq. "SDEnondim") and its rotation index.
//!
//! In units where time is measured in turns (t~ = alpha t) and length in obstacle
//! spacings (x~ = x / l),
//!
//! ```text
//! dx/dt = R n_theta,      dtheta = (-1)^S(t) dt + sqrt(2 D) dW,
//! ```
//!
//! with R = v / (alpha l) the loop number, D = D_R / alpha the dimensionless rotational
//! noise and S a Poisson process of rate 1 / (2 pi gamma) started from a fair coin
//! (`S_0 ~ Ber(1/2)`), so the process is stationary from t = 0.
//!
//! # Integration scheme and its accuracy setting
//! Switching times are drawn exactly (exponential waiting times) and every step ends
//! at a switch if one falls inside it, so within a step the drift has one sign. The
//! heading is then sampled *exactly* at the step ends: its increment is
//! `s dt + sqrt(2 D dt) Z`. Between the two ends the heading is taken as linear, and
//! the position is advanced by the exact integral of `R n_theta` along that linear
//! heading, `R dt e^{i theta_mid} sinc(dtheta / 2)`, i.e. a circular arc. Without noise
//! this is the exact trajectory at any step; with noise the only approximation is the
//! linear heading inside a step, whose effect on the tangling index is measured in
//! `BENCHMARKS.md` (step-size error against step). The step `dt` (in turns) is the one
//! accuracy setting; the default [`DEFAULT_STEP`] keeps that error below the
//! statistical error of a 400-sample estimate.

use rand::Rng;
use rand_distr::{Distribution, Exp1, StandardNormal};
use std::f64::consts::PI;

/// Default integration step in dimensionless time (radians of turning).
pub const DEFAULT_STEP: f64 = 0.05;

/// The three dynamical dimensionless numbers of the head SDE.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// Chirality number gamma = alpha / (2 pi lambda): loops per chirality switch.
    pub gamma: f64,
    /// Loop number R = v / (alpha l): loop radius in obstacle spacings.
    pub loop_number: f64,
    /// Rotational noise D_R / alpha.
    pub noise: f64,
}

/// Heading dynamics with exact switching times: the part of the SDE that does not
/// depend on the loop number.
#[derive(Debug, Clone)]
pub(crate) struct Heading {
    /// Current dimensionless time.
    pub t: f64,
    /// Current heading theta (radians, not wrapped).
    pub theta: f64,
    /// Current turning direction (-1)^S, +1 anticlockwise.
    pub sign: f64,
    next_switch: f64,
    mean_wait: f64,
    sigma: f64,
}

impl Heading {
    /// Start at time 0 with heading `theta0`, a fair-coin turning direction and the
    /// first switch an exponential waiting time away.
    pub(crate) fn new<R: Rng + ?Sized>(
        gamma: f64,
        noise: f64,
        theta0: f64,
        rng: &mut R,
    ) -> Heading {
        let mean_wait = 2.0 * PI * gamma;
        let sign = if rng.gen::<bool>() { 1.0 } else { -1.0 };
        let w: f64 = Exp1.sample(rng);
        Heading {
            t: 0.0,
            theta: theta0,
            sign,
            next_switch: w * mean_wait,
            mean_wait,
            sigma: (2.0 * noise).sqrt(),
        }
    }

    /// Advance by at most `h`, never past `t_stop` or the next switch. Returns the
    /// time step taken and the heading at its start; `self.theta` is the heading at
    /// its end, sampled exactly.
    #[inline]
    pub(crate) fn advance<R: Rng + ?Sized>(
        &mut self,
        h: f64,
        t_stop: f64,
        rng: &mut R,
    ) -> (f64, f64) {
        let t_end = (self.t + h).min(t_stop).min(self.next_switch);
        let dt = t_end - self.t;
        let theta0 = self.theta;
        let mut dtheta = self.sign * dt;
        if self.sigma > 0.0 {
            let z: f64 = StandardNormal.sample(rng);
            dtheta += self.sigma * dt.sqrt() * z;
        }
        self.theta += dtheta;
        self.t = t_end;
        if t_end >= self.next_switch {
            self.sign = -self.sign;
            let w: f64 = Exp1.sample(rng);
            self.next_switch += w * self.mean_wait;
        }
        (dt, theta0)
    }
}

/// (cos u, sin u, sin(u) / u): Taylor polynomials for |u| <= 1/2 (truncation error
/// below 1e-12), libm beyond. Most steps turn by far less than a radian, and the
/// polynomials are several times faster than `sin_cos`.
#[inline]
fn small_rotation(u: f64) -> (f64, f64, f64) {
    if u.abs() <= 0.5 {
        let u2 = u * u;
        let c = 1.0
            - u2 / 2.0
                * (1.0 - u2 / 12.0 * (1.0 - u2 / 30.0 * (1.0 - u2 / 56.0 * (1.0 - u2 / 90.0))));
        let sinc = 1.0
            - u2 / 6.0
                * (1.0 - u2 / 20.0 * (1.0 - u2 / 42.0 * (1.0 - u2 / 72.0 * (1.0 - u2 / 110.0))));
        (c, u * sinc, sinc)
    } else {
        let (s, c) = u.sin_cos();
        (c, s, s / u)
    }
}

/// Simulate a head path from `x0` with heading `theta0` for dimensionless time
/// `duration` with step at most `step`, appending the step-end positions (starting
/// with `x0`) to `out` (cleared first).
///
/// Every step ends exactly at a chirality switch when one falls inside it, so the
/// number of points is about `duration / step` plus the number of switches.
pub(crate) fn simulate_path<R: Rng + ?Sized>(
    gait: &Gait,
    x0: [f64; 2],
    theta0: f64,
    duration: f64,
    step: f64,
    rng: &mut R,
    out: &mut Vec<[f64; 2]>,
) {
    out.clear();
    out.reserve((duration / step) as usize + 8);
    let mut head = Heading::new(gait.gamma, gait.noise, theta0, rng);
    let mut x = x0;
    out.push(x);
    let r = gait.loop_number;
    // The heading as a unit complex number, advanced by exact rotations; it equals
    // e^{i theta} to rounding, and one Newton step a step keeps its modulus at 1.
    let (mut hs, mut hc) = theta0.sin_cos();
    while head.t < duration {
        let (dt, th0) = head.advance(step, duration, rng);
        let half = 0.5 * (head.theta - th0);
        let (c, s, sinc) = small_rotation(half);
        // Midpoint heading e^{i theta_mid}, then the end heading.
        let (mc, ms) = (hc * c - hs * s, hc * s + hs * c);
        let len = r * dt * sinc;
        x[0] += len * mc;
        x[1] += len * ms;
        out.push(x);
        let (ec, es) = (mc * c - ms * s, mc * s + ms * c);
        let k = 0.5 * (3.0 - (ec * ec + es * es));
        hc = ec * k;
        hs = es * k;
    }
}

/// E[I_R^2] in closed form (supplement eq. "rotation_index"): the mean squared
/// rotation index I_R = (theta(t) - theta(0)) / 2 pi after dimensionless time `t`,
///
/// ```text
/// E[I_R^2] = (1 / 2 pi) (D / pi + gamma) t - (gamma^2 / 2) (1 - exp(-t / (pi gamma)))
/// ```
///
/// with D = D_R / alpha. It follows from E[theta^2] = (2 D + 2 pi gamma) t
/// - 2 pi^2 gamma^2 (1 - e^{-2 lambda t}), lambda = 1 / (2 pi gamma) in these units.
pub fn rotation_index_sq(gamma: f64, noise: f64, t: f64) -> f64 {
    let a = (noise / PI + gamma) * t / (2.0 * PI);
    // 1 - exp(-x) without cancellation for small x.
    let b = 0.5 * gamma * gamma * (-(-t / (PI * gamma)).exp_m1());
    a - b
}

/// Monte Carlo E[I_R^2] at each of `times` (ascending) from `samples` runs of the
/// same heading integrator the tangling index uses, with step `step`. Returns
/// (mean, standard error) per time. Sample `i` draws from `rng_for(seed, i)`.
pub fn rotation_index_sq_mc(
    gamma: f64,
    noise: f64,
    times: &[f64],
    samples: usize,
    step: f64,
    seed: u64,
) -> Vec<(f64, f64)> {
    use rayon::prelude::*;
    let per_sample: Vec<Vec<f64>> = (0..samples)
        .into_par_iter()
        .map(|i| {
            let mut rng = crate::util::rng_for(seed, i as u64);
            let mut head = Heading::new(gamma, noise, 0.0, &mut rng);
            times
                .iter()
                .map(|&t| {
                    while head.t < t {
                        head.advance(step, t, &mut rng);
                    }
                    let ir = head.theta / (2.0 * PI);
                    ir * ir
                })
                .collect()
        })
        .collect();
    (0..times.len())
        .map(|k| {
            let v: Vec<f64> = per_sample.iter().map(|s| s[k]).collect();
            mean_stderr(&v)
        })
        .collect()
}

/// E[I_R^2] at each of `times` from `runs` runs, each averaged over the windows
/// `(origins, spacing)`: `origins` windows starting at t0 = 0, d, 2d, ... (d = `spacing`): I_R = (theta(t0 + t) - theta(t0)) / 2 pi.
///
/// The turning direction starts from its stationary (fair-coin) law and the noise
/// has stationary increments, so every window is an unbiased sample of E[I_R^2]; the
/// average over windows of one run has a smaller variance than a single window,
/// which lets 10 000 runs pin the mean down to well under 1 %. Run `i` draws from
/// `rng_for(seed, i)`. Returns (mean, standard error over runs) per time.
pub fn rotation_index_sq_windows(
    gamma: f64,
    noise: f64,
    times: &[f64],
    runs: usize,
    (origins, spacing): (usize, f64),
    step: f64,
    seed: u64,
) -> Vec<(f64, f64)> {
    use rayon::prelude::*;
    let origins = origins.max(1);
    // Every time at which theta is needed, sorted, with each (origin, time) pair's slot.
    let mut need: Vec<f64> = Vec::new();
    for k in 0..origins {
        let o = k as f64 * spacing;
        need.push(o);
        need.extend(times.iter().map(|t| o + t));
    }
    need.sort_by(|a, b| a.total_cmp(b));
    need.dedup();
    let slot = |t: f64| need.partition_point(|&x| x < t);
    let slots: Vec<(usize, Vec<usize>)> = (0..origins)
        .map(|k| {
            let o = k as f64 * spacing;
            (slot(o), times.iter().map(|t| slot(o + t)).collect())
        })
        .collect();
    let per_run: Vec<Vec<f64>> = (0..runs)
        .into_par_iter()
        .map(|i| {
            let mut rng = crate::util::rng_for(seed, i as u64);
            let mut head = Heading::new(gamma, noise, 0.0, &mut rng);
            let theta: Vec<f64> = need
                .iter()
                .map(|&t| {
                    while head.t < t {
                        head.advance(step, t, &mut rng);
                    }
                    head.theta
                })
                .collect();
            (0..times.len())
                .map(|j| {
                    slots
                        .iter()
                        .map(|(o, ts)| ((theta[ts[j]] - theta[*o]) / (2.0 * PI)).powi(2))
                        .sum::<f64>()
                        / origins as f64
                })
                .collect()
        })
        .collect();
    (0..times.len())
        .map(|j| {
            let v: Vec<f64> = per_run.iter().map(|s| s[j]).collect();
            mean_stderr(&v)
        })
        .collect()
}

/// Sample mean and its standard error (sample standard deviation / sqrt(n)).
pub(crate) fn mean_stderr(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let mean = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (mean, 0.0);
    }
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng_for;

    #[test]
    fn small_rotation_matches_libm() {
        for k in -200..=200 {
            let u = k as f64 * 0.005;
            let (c, s, sinc) = small_rotation(u);
            assert!((c - u.cos()).abs() < 1e-12, "{u}");
            assert!((s - u.sin()).abs() < 1e-12, "{u}");
            let want = if u == 0.0 { 1.0 } else { u.sin() / u };
            assert!((sinc - want).abs() < 1e-12, "{u}");
        }
    }

    #[test]
    fn closed_form_matches_its_derivation() {
        // d/dt E[theta^2] = 2 D + (alpha^2 / lambda)(1 - e^{-2 lambda t}) in units alpha = 1.
        for &(g, d) in &[(0.1, 0.0), (0.5, 0.4), (2.0, 0.4)] {
            let lam = 1.0 / (2.0 * PI * g);
            for &t in &[0.3, 2.0, 17.0] {
                let e = 1e-5;
                let deriv = (rotation_index_sq(g, d, t + e) - rotation_index_sq(g, d, t - e))
                    / (2.0 * e)
                    * 4.0
                    * PI
                    * PI;
                let want = 2.0 * d + (1.0 - (-2.0 * lam * t).exp()) / lam;
                assert!(
                    (deriv - want).abs() < 1e-6 * want.max(1.0),
                    "{deriv} {want}"
                );
            }
            assert!(rotation_index_sq(g, d, 0.0).abs() < 1e-15);
        }
        // Without noise and switches (gamma -> inf) theta = t: E[I_R^2] = (t / 2 pi)^2.
        let t = 3.0;
        let big = rotation_index_sq(1e6, 0.0, t);
        assert!((big - (t / (2.0 * PI)).powi(2)).abs() < 1e-6, "{big}");
    }

    #[test]
    fn noise_free_path_without_switches_is_an_exact_circle() {
        // gamma huge: no switch within the run; the path is a circle of radius R.
        let gait = Gait {
            gamma: 1e9,
            loop_number: 0.7,
            noise: 0.0,
        };
        let mut rng = rng_for(3, 0);
        let mut path = Vec::new();
        simulate_path(&gait, [0.0, 0.0], 0.0, 2.0 * PI, 0.3, &mut rng, &mut path);
        let last = path.last().unwrap();
        assert!(last[0].abs() < 1e-12 && last[1].abs() < 1e-12, "{last:?}");
        // All points lie on the circle of radius R about (0, +-R).
        let cy = if path[path.len() / 4][1] > 0.0 {
            0.7
        } else {
            -0.7
        };
        for p in &path {
            let r = (p[0].powi(2) + (p[1] - cy).powi(2)).sqrt();
            assert!((r - 0.7).abs() < 1e-12, "{r}");
        }
    }

    #[test]
    fn switching_times_are_exponential_with_the_right_rate() {
        // Count switches over a long run: mean rate must be 1 / (2 pi gamma).
        let gamma = 0.3;
        let mut rng = rng_for(5, 1);
        let mut h = Heading::new(gamma, 0.0, 0.0, &mut rng);
        let mut switches = 0u64;
        let t_end = 20_000.0;
        let mut s = h.sign;
        while h.t < t_end {
            h.advance(1.0, t_end, &mut rng);
            if h.sign != s {
                switches += 1;
                s = h.sign;
            }
        }
        let expect = t_end / (2.0 * PI * gamma);
        let z = (switches as f64 - expect) / expect.sqrt();
        assert!(z.abs() < 4.0, "{switches} switches, expected {expect}");
    }
}
