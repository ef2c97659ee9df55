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
}
