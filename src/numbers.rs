//! The paper's two dimensionless gait numbers, written once.
//!
//! The gait stage estimates them from tracks, the simulator turns a chirality number
//! back into a switching rate, and the mean-field model takes them as its axes; each
//! used to spell the formulas out itself. They sit below all three so that none of
//! those stages has to import another for a one-line formula.
//!
//! Conventions (main text, "Mean-field model"): alpha is the turning rate (rad/s), lambda
//! the rate of switching between clockwise and anticlockwise turning (1/s), v the speed
//! and l the tangle spacing, in the same length unit as v.
//!
//! The one quantile of the crate lives here too: gait summaries, reconstruction radii
//! and frame-interval votes each used to pick an order statistic their own way
//! (nearest rank, lower median, upper median), so the same data gave different
//! medians in different files.

use std::f64::consts::TAU;

/// Chirality number gamma = alpha / (2 pi lambda): the number of loops a worm turns
/// before it switches direction. Infinite when lambda = 0 (it never switches).
pub fn chirality_number(alpha: f64, lambda: f64) -> f64 {
    alpha / (TAU * lambda)
}

/// The switching rate lambda = alpha / (2 pi gamma) that gives chirality number gamma
/// at turning rate alpha (the inverse of [`chirality_number`]).
pub fn switching_rate(alpha: f64, gamma: f64) -> f64 {
    alpha / (TAU * gamma)
}

/// Loop number R = v / (alpha l): the radius of a worm's loops, v / alpha, in tangle
/// spacings l.
pub fn loop_number(speed: f64, alpha: f64, spacing: f64) -> f64 {
    speed / (alpha * spacing)
}

/// The q-quantile of the finite values of `v` by linear interpolation between order
/// statistics: with the n finite values sorted, x\[(n - 1) q\] read between its two
/// neighbours (Hyndman and Fan type 7, R's default, numpy's `linear`). One convention
/// for every median and percentile in the crate, so that a number printed by one stage
/// can be recomputed by another. Non-finite values are dropped (a failed fit must not
/// shift a median); q is clamped to \[0, 1\]. `None` when no finite value is left or q
/// is NaN.
pub fn quantile(v: &[f64], q: f64) -> Option<f64> {
    if q.is_nan() {
        return None;
    }
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(|a, b| a.total_cmp(b));
    let pos = q.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let i = pos.floor() as usize;
    let f = pos - i as f64;
    // Inside a run of equal values the quantile is that value exactly, not its rounding
    // neighbour a (1 - f) + a f: the reconstruction's depth percentile lands in such
    // runs, and its fit must not move by an ulp with the convention's arithmetic.
    Some(if i + 1 < s.len() && s[i + 1] != s[i] {
        s[i] * (1.0 - f) + s[i + 1] * f
    } else {
        s[i]
    })
}

/// The median as [`quantile`] at q = 1/2: the mean of the two middle values when the
/// count of finite values is even.
pub fn median(v: &[f64]) -> Option<f64> {
    quantile(v, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_numbers_invert_and_match_the_papers_gaits() {
        // SI gaits: alpha = 1.2 rad/s with one switch every 2.5 s is gamma = 0.477...
        let g = chirality_number(1.2, 0.4);
        assert!((g - 1.2 / (2.0 * std::f64::consts::PI * 0.4)).abs() < 1e-15);
        assert!((switching_rate(1.2, g) - 0.4).abs() < 1e-15);
        // A loop of radius v/alpha = 0.5 mm in a tangle of spacing 0.25 mm is R = 2.
        assert!((loop_number(0.6, 1.2, 0.25) - 2.0).abs() < 1e-15);
        assert!(chirality_number(1.0, 0.0).is_infinite());
    }

    #[test]
    fn quantile_interpolates_between_order_statistics() {
        // By hand: sorted 1, 2, 3, 4; q = 0.25 sits at position 0.75, between 1 and 2.
        let v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(quantile(&v, 0.25), Some(1.75));
        assert!((quantile(&v, 0.98).unwrap() - 3.94).abs() < 1e-12);
        assert_eq!(median(&v), Some(2.5));
        assert_eq!(quantile(&v, 0.0), Some(1.0));
        assert_eq!(quantile(&v, 1.0), Some(4.0));
        assert_eq!(quantile(&v, 7.0), Some(4.0));
        // Odd count: the middle value; non-finite values do not count.
        assert_eq!(median(&[3.0, f64::NAN, 1.0, 2.0, f64::INFINITY]), Some(2.0));
        assert_eq!(median(&[5.0]), Some(5.0));
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[f64::NAN]), None);
        assert_eq!(quantile(&v, f64::NAN), None);
    }
}
