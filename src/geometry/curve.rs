//! Differential geometry of one discrete centreline: arc length, resampling, curvature
//! kappa, torsion tau, bending strain kappa h and chirality chi = kappa^2 tau
//! (supplement "Chirality").
//!
//! # Estimators
//!
//! A centreline is a polyline `p_0 .. p_{n-1}` with edges `e_k = p_{k+1} - p_k` of length
//! `l_k` and unit tangents `t_k = e_k / l_k`, each tangent sitting at its edge midpoint
//! `m_k = s_k + l_k / 2` in arc length.
//!
//! * **Curvature** at an interior vertex is the Menger curvature, the inverse radius of
//!   the circle through `p_{i-1}, p_i, p_{i+1}`:
//!   `kappa_i = 2 |e_{i-1} x e_i| / (l_{i-1} l_i |p_{i+1} - p_{i-1}|)`.
//!   It is exact for points on a circle at any spacing and converges at second order
//!   in the spacing on smooth curves (tested with +-30 % jitter in the spacing). The two end vertices copy their neighbour.
//! * **Chirality** uses the supplement's tangent triple-product form
//!   `t(s) . (t(s+a) x t(s-b)) = chi a b (a+b) / 2` with the three edge tangents
//!   `t_{k-1}, t_k, t_{k+1}` at their midpoints, so `a = (l_k + l_{k+1}) / 2` and
//!   `b = (l_{k-1} + l_k) / 2`. A chord tangent is `t + l^2/24 t''` at its midpoint,
//!   and on unequal edges that bias enters the triple product at the same order as chi,
//!   so the divisor is `a b (a+b)/2 + b c_{k+1} + a c_{k-1} - (a+b) c_k` with
//!   `c_j = l_j^2 / 24` (identical to the supplement's on uniform edges; without it a
//!   +-30 % jitter in the spacing leaves an O(1) error that never converges). It is
//!   defined on edges `1 ..= n-3`; it is zero on
//!   planar stretches by construction (coplanar tangents have zero triple product),
//!   never needs a division by a small curvature and therefore stays finite on
//!   straight stretches.
//! * **Torsion** is the discrete Frenet dihedral angle: binormals
//!   `b_i = e_{i-1} x e_i / |.|` at the interior vertices, and on edge `k` the signed
//!   angle `phi_k` from `b_k` to `b_{k+1}` about `t_k`, divided by the mean of the three
//!   edges `(l_{k-1} + l_k + l_{k+1}) / 3` that the two binormals use (the plane through
//!   three unequally spaced points tilts by `tau (l_back - l_fwd) / 3`; dividing by `l_k`
//!   alone gives an O(1) error on non-uniform sampling). Two choices
//!   keep it finite and meaningful: where the curve is straight at a vertex (turning
//!   angle with `sin < 1e-9`) the binormal is undefined and the torsion on both adjacent
//!   edges is set to 0 (the limit tau -> 0 as kappa -> 0 that chi = kappa^2 tau
//!   needs); and binormals are compared as lines, `phi` wrapped into `[-pi/2, pi/2]`, so
//!   the binormal flip at an inflection of a planar curve gives tau = 0, not pi / l.
//!   A true dihedral turn above pi/2 per edge means the curve is under-sampled for
//!   torsion anyway. The sine of the dihedral angle is computed as the same triple
//!   product of three tangents that chirality uses, and triple products below
//!   [`TRIPLE_ROUNDING`] count as 0, so a planar curve has tau = chi = 0 exactly rather
//!   than rounding noise (which a correlation coefficient would happily normalise).
//!
//! Edge quantities (tau, chi) are carried to the vertices by linear interpolation in arc
//! length between the two adjacent edge midpoints; vertices next to an end, where only
//! one neighbouring edge value exists, take that value. Curves of three points have no
//! torsion information (three points are always coplanar) and get tau = chi = 0.
//!
//! Sign convention: a right-handed helix `(a cos t, a sin t, c t)` with `c > 0` has
//! tau > 0 and chi > 0 (Frenet equations as in the supplement, `b' = -tau n`).

use crate::error::{Error, Result};
use crate::P3;

/// Below this sine of the turning angle a vertex counts as straight: its binormal is
/// undefined and the torsion on the adjacent edges is 0.
pub(crate) const STRAIGHT_SIN: f64 = 1e-9;

/// Triple products of unit tangents below this (64 machine epsilons) are rounding
/// noise and count as 0. A real chirality reaches it only at about 1e5 points per
/// radian of turning, far finer than any centreline is sampled.
pub const TRIPLE_ROUNDING: f64 = 64.0 * f64::EPSILON;

/// Curvature, torsion and chirality at every vertex of one centreline, plus its arc
/// length. All vectors have one entry per input point.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveGeometry {
    /// Arc length from the first point, `s_0 = 0`.
    pub arc_length: Vec<f64>,
    /// Curvature kappa (1/length), Menger estimator.
    pub curvature: Vec<f64>,
    /// Torsion tau (1/length), discrete Frenet dihedral estimator.
    pub torsion: Vec<f64>,
    /// Chirality chi = kappa^2 tau (1/length^3), tangent triple-product estimator.
    pub chirality: Vec<f64>,
}

/// Length of the polyline through `points` (0 for fewer than two). The one place the
/// crate sums edge lengths, so that a worm's length, the resampling count and the
/// reconstruction's diagnostics agree to the last bit.
pub(crate) fn polyline_length(points: &[P3]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Arc length `s_k` at every point of the polyline, `s_0 = 0`, `s_{n-1}` = length.
pub(crate) fn cumulative_arc_length(points: &[P3]) -> Vec<f64> {
    let mut s = Vec::with_capacity(points.len());
    let mut acc = 0.0;
    if !points.is_empty() {
        s.push(0.0);
    }
    for w in points.windows(2) {
        acc += (w[1] - w[0]).norm();
        s.push(acc);
    }
    s
}

/// Reject curves on which tangents are undefined, naming the offending point.
fn check_curve(points: &[P3], min_points: usize) -> Result<()> {
    if points.len() < min_points {
        return Err(Error::Invalid(format!(
            "a curve needs at least {min_points} points, got {}",
            points.len()
        )));
    }
    for (i, p) in points.iter().enumerate() {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err(Error::Invalid(format!(
                "point {i} of a curve is not finite: ({}, {}, {})",
                p.x, p.y, p.z
            )));
        }
    }
    let length = polyline_length(points);
    for (i, w) in points.windows(2).enumerate() {
        if (w[1] - w[0]).norm() <= 1e-12 * length.max(f64::MIN_POSITIVE) {
            return Err(Error::Invalid(format!(
                "points {i} and {} of a curve coincide (zero-length segment); remove the duplicate",
                i + 1
            )));
        }
    }
    Ok(())
}

/// The points at arc lengths `targets` (ascending, within `[0, L]`), exactly on the
/// polyline (linear interpolation inside the segment that contains each target).
fn points_at(points: &[P3], s: &[f64], targets: &[f64]) -> Vec<P3> {
    let mut out = Vec::with_capacity(targets.len());
    let mut k = 0usize;
    let last = points.len() - 1;
    for &t in targets {
        while k + 1 < last && s[k + 1] < t {
            k += 1;
        }
        let len = s[k + 1] - s[k];
        let u = ((t - s[k]) / len).clamp(0.0, 1.0);
        out.push(points[k] + (points[k + 1] - points[k]) * u);
    }
    out
}

/// `n` points equally spaced in arc length along the polyline, first and last point
/// kept exactly. Points lie on the input polyline, so corners between samples are cut;
/// resample from a finely sampled curve, not a coarse one, when this matters.
pub(crate) fn resample_count(points: &[P3], n: usize) -> Result<Vec<P3>> {
    check_curve(points, 2)?;
    if n < 2 {
        return Err(Error::Invalid(format!(
            "resampling needs at least 2 output points, got {n}"
        )));
    }
    let s = cumulative_arc_length(points);
    let length = *s.last().expect("at least two points");
    let targets: Vec<f64> = (0..n).map(|k| length * k as f64 / (n - 1) as f64).collect();
    let mut out = points_at(points, &s, &targets);
    out[0] = points[0];
    out[n - 1] = points[points.len() - 1];
    Ok(out)
}

/// Resample at (nearly) uniform arc-length `spacing`, ends kept. The number of
/// segments is `round(L / spacing)` (at least 2, so curvature stays defined), and the
/// actual spacing is `L` divided by that count, so it differs from the request by at
/// most a factor `1 +- 1/(2m)` for `m` segments.
pub fn resample_uniform(points: &[P3], spacing: f64) -> Result<Vec<P3>> {
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(Error::Invalid(format!(
            "resampling spacing must be a positive number, got {spacing}"
        )));
    }
    check_curve(points, 2)?;
    let length = polyline_length(points);
    let segments = (length / spacing).round().max(2.0);
    if segments > 1e8 {
        return Err(Error::Invalid(format!(
            "resampling a curve of length {length} at spacing {spacing} would need {segments} points"
        )));
    }
    resample_count(points, segments as usize + 1)
}

/// Menger curvature at every vertex (ends copy their neighbour); see the module docs.
pub fn curvature(points: &[P3]) -> Result<Vec<f64>> {
    check_curve(points, 2)?;
    Ok(curvature_unchecked(points))
}

fn curvature_unchecked(points: &[P3]) -> Vec<f64> {
    let n = points.len();
    let mut kappa = vec![0.0; n];
    if n < 3 {
        return kappa;
    }
    for i in 1..n - 1 {
        let a = points[i] - points[i - 1];
        let b = points[i + 1] - points[i];
        let (la, lb) = (a.norm(), b.norm());
        let chord = (points[i + 1] - points[i - 1]).norm();
        kappa[i] = if chord > 1e-12 * (la + lb) {
            2.0 * a.cross(&b).norm() / (la * lb * chord)
        } else {
            // An exact reversal: the circle degenerates; this is the limit for equal
            // edges (2 / l) and stays finite.
            4.0 / (la + lb)
        };
    }
    kappa[0] = kappa[1];
    kappa[n - 1] = kappa[n - 2];
    kappa
}

/// Carry values defined on edges `1 ..= n-3` (given as `edge[k]` for all edges, unused
/// entries ignored) to the vertices; see the module docs.
fn edges_to_vertices(edge: &[f64], lengths: &[f64], n: usize) -> Vec<f64> {
    let mut v = vec![0.0; n];
    if n < 4 {
        return v;
    }
    let (first, last) = (1usize, n - 3);
    for (i, vi) in v.iter_mut().enumerate() {
        *vi = if i <= first {
            edge[first]
        } else if i > last {
            edge[last]
        } else {
            // vertex i lies between edge midpoints m_{i-1} and m_i.
            let w = lengths[i - 1] / (lengths[i - 1] + lengths[i]);
            (1.0 - w) * edge[i - 1] + w * edge[i]
        };
    }
    v
}

/// Curvature, torsion and chirality of one centreline with the estimators of the module
/// docs. Errors on fewer than 2 points, non-finite points or repeated points.
pub fn curve_geometry(points: &[P3]) -> Result<CurveGeometry> {
    check_curve(points, 2)?;
    let n = points.len();
    let arc_length = cumulative_arc_length(points);
    let curvature = curvature_unchecked(points);
    if n < 4 {
        return Ok(CurveGeometry {
            arc_length,
            curvature,
            torsion: vec![0.0; n],
            chirality: vec![0.0; n],
        });
    }
    let edges: Vec<P3> = points.windows(2).map(|w| w[1] - w[0]).collect();
    let lengths: Vec<f64> = edges.iter().map(|e| e.norm()).collect();
    let tangents: Vec<P3> = edges.iter().zip(&lengths).map(|(e, l)| e / *l).collect();
    // Unnormalised binormals c_i = t_{i-1} x t_i (|c_i| = sin of the turning angle).
    let cross: Vec<P3> = (1..n - 1)
        .map(|i| tangents[i - 1].cross(&tangents[i]))
        .collect();
    let n_edges = n - 1;
    let mut tau_e = vec![0.0; n_edges];
    let mut chi_e = vec![0.0; n_edges];
    for k in 1..=n - 3 {
        // t_{k-1} . (t_k x t_{k+1}); below rounding level for unit vectors it is
        // taken as exactly 0, so planar curves give tau = chi = 0, not 1e-16 noise
        // that a correlation would treat as signal.
        let mut triple = tangents[k - 1].dot(&tangents[k].cross(&tangents[k + 1]));
        if triple.abs() < TRIPLE_ROUNDING {
            triple = 0.0;
        }
        let (c0, c1) = (cross[k - 1], cross[k]);
        if c0.norm() > STRAIGHT_SIN && c1.norm() > STRAIGHT_SIN {
            // (c0 x c1) . t_k = triple, so this is the signed dihedral angle from
            // b_k to b_{k+1} about t_k.
            let mut phi = triple.atan2(c0.dot(&c1));
            if phi > std::f64::consts::FRAC_PI_2 {
                phi -= std::f64::consts::PI;
            } else if phi < -std::f64::consts::FRAC_PI_2 {
                phi += std::f64::consts::PI;
            }
            // The plane through three unequally spaced points tilts its normal about t
            // by tau (l_back - l_fwd) / 3; over one edge the tilts add up so that phi
            // spans the mean of the three edges involved, not l_k alone.
            tau_e[k] = 3.0 * phi / (lengths[k - 1] + lengths[k] + lengths[k + 1]);
        }
        let (lm, l0, lp) = (lengths[k - 1], lengths[k], lengths[k + 1]);
        let a = 0.5 * (l0 + lp);
        let b = 0.5 * (lm + l0);
        // A chord tangent is t + l^2/24 t'' at its midpoint; on unequal edges these
        // biases enter the triple product at the same order as chi itself, so they
        // are added to the supplement's a b (a+b) / 2 (they cancel on uniform edges).
        let c = |l: f64| l * l / 24.0;
        let denom = a * b * (a + b) / 2.0 + b * c(lp) + a * c(lm) - (a + b) * c(l0);
        // t_k . (t_{k+1} x t_{k-1}) is the same cyclic triple product as above.
        chi_e[k] = triple / denom;
    }
    Ok(CurveGeometry {
        arc_length,
        curvature,
        torsion: edges_to_vertices(&tau_e, &lengths, n),
        chirality: edges_to_vertices(&chi_e, &lengths, n),
    })
}

/// Torsion tau at every vertex (discrete Frenet dihedral estimator, 0 where straight).
pub fn torsion(points: &[P3]) -> Result<Vec<f64>> {
    Ok(curve_geometry(points)?.torsion)
}

/// Bending strain epsilon = kappa h of a rod of radius `h` (supplement: a cylindrical
/// fibre of radius h whose centreline has curvature kappa has bending strain kappa h).
pub fn bending_strain(points: &[P3], h: f64) -> Result<Vec<f64>> {
    if !(h.is_finite() && h > 0.0) {
        return Err(Error::Invalid(format!(
            "worm radius h must be a positive number, got {h}"
        )));
    }
    Ok(curvature(points)?.into_iter().map(|k| k * h).collect())
}

/// Chirality chi = kappa^2 tau = t . (t' x t'') from the tangent triple-product form of
/// the supplement (module docs). Units 1/length^3.
pub fn chirality(points: &[P3]) -> Result<Vec<f64>> {
    Ok(curve_geometry(points)?.chirality)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng_for;
    use rand::Rng;
    use std::f64::consts::PI;

    fn helix(a: f64, c: f64, turns: f64, n: usize) -> Vec<P3> {
        (0..n)
            .map(|k| {
                let t = 2.0 * PI * turns * k as f64 / (n - 1) as f64;
                P3::new(a * t.cos(), a * t.sin(), c * t)
            })
            .collect()
    }

    fn max_interior_err(v: &[f64], want: f64, skip: usize) -> f64 {
        v[skip..v.len() - skip]
            .iter()
            .map(|x| (x - want).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn arc_length_and_resampling_are_exact_along_the_polyline() {
        let pts = vec![
            P3::new(0.0, 0.0, 0.0),
            P3::new(3.0, 0.0, 0.0),
            P3::new(3.0, 4.0, 0.0),
        ];
        assert_eq!(cumulative_arc_length(&pts), vec![0.0, 3.0, 7.0]);
        let r = resample_count(&pts, 8).unwrap();
        assert_eq!(r.len(), 8);
        assert_eq!(r[0], pts[0]);
        assert_eq!(r[7], pts[2]);
        // 7 segments of length 1: the 4th point is exactly at the corner.
        assert!((r[3] - P3::new(3.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((r[5] - P3::new(3.0, 2.0, 0.0)).norm() < 1e-12);
        let u = resample_uniform(&pts, 0.5).unwrap();
        assert_eq!(u.len(), 15);
        let s = cumulative_arc_length(&u);
        assert!((s[14] - 7.0).abs() < 1e-12);
        for w in s.windows(2) {
            assert!((w[1] - w[0] - 0.5).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_curves_are_errors_not_nan() {
        let dup = vec![P3::zeros(), P3::zeros(), P3::new(1.0, 0.0, 0.0)];
        let e = curve_geometry(&dup).unwrap_err().to_string();
        assert!(e.contains("points 0 and 1"), "{e}");
        let nan = vec![P3::zeros(), P3::new(f64::NAN, 0.0, 0.0)];
        assert!(curvature(&nan).is_err());
        assert!(resample_uniform(&[P3::zeros(), P3::x()], 0.0).is_err());
        assert!(resample_count(&[P3::zeros(), P3::x()], 1).is_err());
        assert!(bending_strain(&[P3::zeros(), P3::x()], -1.0).is_err());
    }

    #[test]
    fn circle_has_exact_curvature_and_zero_torsion_at_any_spacing() {
        let r = 2.5;
        let mut rng = rng_for(1, 0);
        // Non-uniform angles around most of a tilted circle.
        let mut t = 0.0;
        let angles: Vec<f64> = (0..60)
            .map(|_| {
                t += rng.gen_range(0.02..0.2);
                t
            })
            .collect();
        let (u, v) = (P3::new(1.0, 0.0, 1.0).normalize(), P3::new(0.0, 1.0, 0.0));
        let pts: Vec<P3> = angles
            .iter()
            .map(|t| P3::new(1.0, -2.0, 3.0) + (u * t.cos() + v * t.sin()) * r)
            .collect();
        let g = curve_geometry(&pts).unwrap();
        assert!(max_interior_err(&g.curvature, 1.0 / r, 0) < 1e-9);
        assert!(g.torsion.iter().all(|t| t.abs() < 1e-10), "{:?}", g.torsion);
        assert!(g.chirality.iter().all(|c| c.abs() < 1e-10));
    }

    #[test]
    fn straight_line_is_all_zero_and_finite() {
        let pts: Vec<P3> = (0..20)
            .map(|k| P3::new(1.0, 2.0, 3.0) * (k as f64 * 0.3 + (k * k) as f64 * 0.01))
            .collect();
        let g = curve_geometry(&pts).unwrap();
        for v in [&g.curvature, &g.torsion, &g.chirality] {
            assert!(v.iter().all(|x| x.is_finite() && x.abs() < 1e-12), "{v:?}");
        }
        // A straight stretch inside a curved curve: torsion 0 there, finite everywhere.
        let mut pts: Vec<P3> = (0..10).map(|k| P3::new(k as f64, 0.0, 0.0)).collect();
        pts.extend(
            helix(1.0, 0.3, 1.0, 30)
                .iter()
                .map(|p| p + P3::new(10.0, -1.0, 0.0)),
        );
        let g = curve_geometry(&pts).unwrap();
        assert!(g.torsion.iter().chain(&g.chirality).all(|x| x.is_finite()));
        assert!(g.torsion[..7].iter().all(|x| *x == 0.0));
    }

    #[test]
    fn planar_curve_with_inflections_has_zero_torsion() {
        let pts: Vec<P3> = (0..200)
            .map(|k| {
                let x = k as f64 * 0.05;
                P3::new(x, (1.3 * x).sin(), 0.0)
            })
            .collect();
        let g = curve_geometry(&pts).unwrap();
        assert!(g.torsion.iter().all(|t| *t == 0.0));
        assert!(g.chirality.iter().all(|t| *t == 0.0));
        // Signed planar curvature |y''| / (1 + y'^2)^{3/2} at x = pi / 2.6 (crest).
        let i = (PI / 2.6 / 0.05).round() as usize;
        let x = i as f64 * 0.05;
        let want = 1.69 * (1.3 * x).sin().abs() / (1.0 + (1.3 * (1.3 * x).cos()).powi(2)).powf(1.5);
        // Second-order discretisation error at step 0.05: well below 0.5 %.
        assert!(
            (g.curvature[i] / want - 1.0).abs() < 5e-3,
            "{} {want}",
            g.curvature[i]
        );
        // The same curve in a tilted, shifted plane: rounding in the coordinates must
        // not turn into torsion or chirality.
        let (u, v) = (
            P3::new(0.6, 0.0, 0.8),
            P3::new(0.0, 1.0, 0.0).cross(&P3::new(0.6, 0.0, 0.8)),
        );
        let tilted: Vec<P3> = pts
            .iter()
            .map(|p| P3::new(3.1, -7.2, 11.0) + u * p.x + v * p.y)
            .collect();
        let t = curve_geometry(&tilted).unwrap();
        assert!(t.torsion.iter().chain(&t.chirality).all(|x| *x == 0.0));
        for (a, b) in t.curvature.iter().zip(&g.curvature) {
            assert!((a - b).abs() < 1e-9);
        }
    }

    #[test]
    fn helix_curvature_torsion_chirality_and_handedness() {
        let (a, c) = (1.0, 0.4);
        let kappa = a / (a * a + c * c);
        let tau = c / (a * a + c * c);
        let pts = helix(a, c, 3.0, 601);
        let g = curve_geometry(&pts).unwrap();
        assert!(max_interior_err(&g.curvature, kappa, 0) < 1e-3 * kappa);
        assert!(max_interior_err(&g.torsion, tau, 0) < 1e-3 * tau);
        assert!(
            max_interior_err(&g.chirality, kappa * kappa * tau, 0) < 1e-3 * kappa * kappa * tau
        );
        // Left-handed mirror image: same curvature, torsion and chirality flip sign.
        let mirror: Vec<P3> = pts.iter().map(|p| P3::new(p.x, -p.y, p.z)).collect();
        let m = curve_geometry(&mirror).unwrap();
        for i in 0..pts.len() {
            assert!((m.curvature[i] - g.curvature[i]).abs() < 1e-12);
            assert!((m.torsion[i] + g.torsion[i]).abs() < 1e-12);
            assert!((m.chirality[i] + g.chirality[i]).abs() < 1e-12);
        }
        assert!(g.chirality.iter().all(|x| *x > 0.0));
        // Reversing the direction of travel changes neither kappa, tau nor chi.
        let rev: Vec<P3> = pts.iter().rev().copied().collect();
        let r = curve_geometry(&rev).unwrap();
        assert!(
            max_interior_err(&r.chirality, kappa * kappa * tau, 0) < 1e-3 * kappa * kappa * tau
        );
        assert!(max_interior_err(&r.torsion, tau, 0) < 1e-3 * tau);
    }

    #[test]
    fn helix_estimators_converge_at_second_order_under_refinement() {
        let (a, c) = (0.8, 0.5);
        let kappa = a / (a * a + c * c);
        let tau = c / (a * a + c * c);
        let chi = kappa * kappa * tau;
        let mut prev: Option<[f64; 3]> = None;
        for n in [21, 41, 81, 161] {
            let g = curve_geometry(&helix(a, c, 1.0, n)).unwrap();
            let err = [
                max_interior_err(&g.curvature, kappa, 0),
                max_interior_err(&g.torsion, tau, 0),
                max_interior_err(&g.chirality, chi, 0),
            ];
            if let Some(p) = prev {
                for q in 0..3 {
                    let order = (p[q] / err[q]).log2();
                    assert!(order > 1.8, "estimator {q}: order {order} at n = {n}");
                }
            }
            prev = Some(err);
        }
    }

    #[test]
    fn non_uniform_spacing_still_converges() {
        let (a, c) = (1.0, 0.3);
        let kappa = a / (a * a + c * c);
        let tau = c / (a * a + c * c);
        let chi = kappa * kappa * tau;
        let mut errs = vec![];
        for n in [40usize, 80, 160, 320] {
            let mut rng = rng_for(5, n as u64);
            // Parameters jittered by up to 30 % of the mean step.
            let dt = 2.0 * PI / n as f64;
            let pts: Vec<P3> = (0..=n)
                .map(|k| {
                    let j = if k == 0 || k == n {
                        0.0
                    } else {
                        rng.gen_range(-0.3..0.3)
                    };
                    let t = (k as f64 + j) * dt;
                    P3::new(a * t.cos(), a * t.sin(), c * t)
                })
                .collect();
            let g = curve_geometry(&pts).unwrap();
            errs.push([
                max_interior_err(&g.curvature, kappa, 0),
                max_interior_err(&g.torsion, tau, 0),
                max_interior_err(&g.chirality, chi, 0),
            ]);
        }
        for q in 0..3 {
            // Second order even with +-30 % jitter in the spacing (the naive
            // dihedral / l and a b (a+b) / 2 forms stall at O(1) errors here).
            let order = (errs[0][q] / errs[3][q]).log2() / 3.0;
            assert!(order > 1.8, "estimator {q}: order {order}, errors {errs:?}");
        }
        assert!(
            errs[3][1] < 1e-4 * tau && errs[3][2] < 1e-4 * chi,
            "{errs:?}"
        );
    }

    #[test]
    fn ends_and_short_curves_stay_finite() {
        let pts = helix(1.0, 0.5, 0.5, 5);
        let g = curve_geometry(&pts).unwrap();
        assert!(g
            .curvature
            .iter()
            .chain(&g.torsion)
            .chain(&g.chirality)
            .all(|x| x.is_finite()));
        assert_eq!(g.curvature[0], g.curvature[1]);
        assert_eq!(g.chirality[0], g.chirality[1]);
        let three = &pts[..3];
        let g3 = curve_geometry(three).unwrap();
        assert!(g3.curvature[1] > 0.0);
        assert_eq!(g3.torsion, vec![0.0; 3]);
        let strain = bending_strain(three, 0.3).unwrap();
        assert!((strain[1] - 0.3 * g3.curvature[1]).abs() < 1e-15);
    }
}
