//! The supplement's recipe ("Estimation of model parameters from data"), as written:
//!
//! 1. low-pass x(t) and y(t) (zero phase, cut-off given as a period, [`super::filter`]:
//!    the authors' Kaiser-window FIR by default, a Butterworth on request);
//! 2. velocity by central differences, v_i = (x_{i+1} - x_{i-1}) / (2 dt);
//! 3. theta_i = arg v_i, unwrapped, then low-passed by the same filter;
//! 4. alpha = RMS of (theta_{i+1} - theta_i) / dt (the supplement), with the main text's
//!    <|theta'|> reported as `alpha_mean_abs`; v = RMS speed;
//! 5. lambda = number of sign changes of theta' per unit time (the main text: "the rate
//!    at which theta' changes sign"), which the supplement leaves implicit.
//!
//! The recipe trusts the filter to remove all noise. Rotational noise below the
//! cut-off survives it: theta' then changes sign spuriously, lambda comes out too high
//! and gamma too low, and alpha picks up the noise's RMS. `likelihood` models the noise
//! instead; the comparison is in the gait report.

use super::filter::Filter;
use super::tracks::Segment;

/// Result of the paper's recipe on one track (all segments pooled).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperFit {
    /// RMS turning rate, rad/s (supplement).
    pub alpha: f64,
    /// Mean |theta'|, rad/s (main text's definition).
    pub alpha_mean_abs: f64,
    /// Sign changes of theta' per second.
    pub lambda: f64,
    /// RMS speed, mm/s.
    pub speed: f64,
    pub n_sign_changes: usize,
    /// Time over which theta' was evaluated, s.
    pub time_used: f64,
}

/// Smoothed heading and turning rate of one segment (for plots as well as the fit).
#[derive(Debug, Clone)]
pub struct SmoothedSegment {
    /// Heading theta~ at frames 1..n-1 of the segment (unwrapped, low-passed).
    pub theta: Vec<f64>,
    /// theta' between consecutive entries of `theta`, rad/s.
    pub omega: Vec<f64>,
    /// Smoothed positions, all frames.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// Smoothed speed at frames 1..n-1.
    pub speed: Vec<f64>,
}

/// Steps 1-3 of the recipe for one segment; `None` if it has fewer than 4 frames.
pub(crate) fn smooth_segment(
    seg: &Segment,
    dt: f64,
    cutoff: f64,
    filter: Filter,
) -> Option<SmoothedSegment> {
    let n = seg.len();
    if n < 4 {
        return None;
    }
    let xs = filter.apply(&seg.x, dt, cutoff);
    let ys = filter.apply(&seg.y, dt, cutoff);
    let mut theta = Vec::with_capacity(n - 2);
    let mut speed = Vec::with_capacity(n - 2);
    let mut prev = f64::NAN;
    for i in 1..n - 1 {
        let vx = (xs[i + 1] - xs[i - 1]) / (2.0 * dt);
        let vy = (ys[i + 1] - ys[i - 1]) / (2.0 * dt);
        speed.push(vx.hypot(vy));
        let a = vy.atan2(vx);
        let th = if prev.is_nan() {
            a
        } else {
            prev + wrap(a - prev)
        };
        theta.push(th);
        prev = th;
    }
    let theta = filter.apply(&theta, dt, cutoff);
    let omega = theta.windows(2).map(|w| (w[1] - w[0]) / dt).collect();
    Some(SmoothedSegment {
        theta,
        omega,
        x: xs,
        y: ys,
        speed,
    })
}

/// Wrap an angle into (-pi, pi].
pub(crate) fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut b = a % TAU;
    if b > PI {
        b -= TAU;
    } else if b <= -PI {
        b += TAU;
    }
    b
}

/// The recipe on all segments of a track; `None` if no segment is long enough.
pub fn fit_paper(segments: &[Segment], dt: f64, cutoff: f64, filter: Filter) -> Option<PaperFit> {
    let smoothed: Vec<SmoothedSegment> = segments
        .iter()
        .filter_map(|s| smooth_segment(s, dt, cutoff, filter))
        .collect();
    fit_smoothed(&smoothed, dt)
}

/// Steps 4-5 on already smoothed segments.
pub(crate) fn fit_smoothed(smoothed: &[SmoothedSegment], dt: f64) -> Option<PaperFit> {
    let (mut n_w, mut s2, mut s1, mut changes) = (0usize, 0.0, 0.0, 0usize);
    let (mut n_v, mut v2) = (0usize, 0.0);
    for s in smoothed {
        for w in &s.omega {
            s2 += w * w;
            s1 += w.abs();
        }
        n_w += s.omega.len();
        changes += s
            .omega
            .windows(2)
            .filter(|p| (p[0] > 0.0) != (p[1] > 0.0))
            .count();
        v2 += s.speed.iter().map(|v| v * v).sum::<f64>();
        n_v += s.speed.len();
    }
    if n_w < 2 {
        return None;
    }
    let time_used = n_w as f64 * dt;
    Some(PaperFit {
        alpha: (s2 / n_w as f64).sqrt(),
        alpha_mean_abs: s1 / n_w as f64,
        lambda: changes as f64 / time_used,
        speed: (v2 / n_v as f64).sqrt(),
        n_sign_changes: changes,
        time_used,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_gives_its_turning_rate_speed_and_no_switch() {
        // Noise-free circle: alpha = 2 rad/s, v = 3 mm/s, no sign change.
        let dt = 0.01;
        let (alpha, v) = (2.0, 3.0);
        let r = v / alpha;
        let n = 3000;
        let seg = Segment {
            start_frame: 0,
            x: (0..n).map(|i| r * (alpha * i as f64 * dt).cos()).collect(),
            y: (0..n).map(|i| r * (alpha * i as f64 * dt).sin()).collect(),
        };
        for filter in [Filter::Fir, Filter::Butterworth] {
            let f = fit_paper(std::slice::from_ref(&seg), dt, 0.3, filter).unwrap();
            // The filter's edges (odd reflection of a circle is not a circle) cost ~0.1 %.
            assert!((f.alpha - alpha).abs() < 3e-3 * alpha, "{filter:?} {f:?}");
            assert!((f.alpha_mean_abs - alpha).abs() < 3e-3 * alpha);
            assert!((f.speed - v).abs() < 3e-3 * v, "{filter:?} {f:?}");
            assert_eq!(f.n_sign_changes, 0);
        }
    }

    #[test]
    fn wrap_is_into_minus_pi_pi() {
        assert!((wrap(3.5 * std::f64::consts::PI) + 0.5 * std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap(-0.2) + 0.2).abs() < 1e-15);
    }
}
