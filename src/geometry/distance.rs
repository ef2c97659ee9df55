//! Exact minimum distance between points, segments and polylines: the one implementation
//! of these primitives in the crate (the generator, the pair table, the linking-number
//! checks and the tangle spacing all call it).
//!
//! The squared distance `|p0 + s a - q0 - t b|^2` is a convex quadratic on the unit square, so
//! its minimum is either the interior stationary point or lies on the boundary, where it is
//! one of the four endpoint-to-segment distances. We evaluate the (clamped) stationary point and
//! the four boundary candidates and keep the smallest *achieved* distance: each candidate is the
//! distance between two actual points of the segments, so the result can never undershoot the
//! true minimum, and near-parallel or zero-length segments (where the stationary point is
//! ill-conditioned or undefined) are covered exactly by the boundary candidates.
//!
//! Candidates are compared as squared distances and the square root is taken once; since
//! the rounded square root is monotone, the distance is the same, bit for bit, as the
//! minimum of the candidates' distances. Hot loops that only compare against a threshold
//! (the generator's no-overlap test) use the `_sq` forms and skip the root entirely.

use crate::tangle::P3;

/// Squared distance from point `x` to segment `p0 -> p1` (a point when the segment has
/// zero length).
#[inline]
pub(crate) fn point_segment_distance_sq(x: &P3, p0: &P3, p1: &P3) -> f64 {
    let a = p1 - p0;
    let aa = a.norm_squared();
    let s = if aa > 0.0 {
        ((x - p0).dot(&a) / aa).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p0 + s * a - x).norm_squared()
}

/// Distance from point `x` to segment `p0 -> p1` (a point when the segment has zero length).
#[inline]
pub(crate) fn point_segment_distance(x: &P3, p0: &P3, p1: &P3) -> f64 {
    point_segment_distance_sq(x, p0, p1).sqrt()
}

/// Closest points `(s, t)` on `p0 + s (p1 - p0)` and `q0 + t (q1 - q0)` and their squared
/// distance.
///
/// Parallel, collinear, intersecting and zero-length segments are handled; when the closest
/// pair is not unique one of them is returned.
pub(crate) fn segment_segment_closest_sq(p0: &P3, p1: &P3, q0: &P3, q1: &P3) -> (f64, f64, f64) {
    let a = p1 - p0;
    let b = q1 - q0;
    let c = p0 - q0;
    let aa = a.norm_squared();
    let bb = b.norm_squared();
    let ab = a.dot(&b);
    let ac = a.dot(&c);
    let bc = b.dot(&c);
    let at = |s: f64, t: f64| (c + s * a - t * b).norm_squared();
    let mut best = (0.0, 0.0, at(0.0, 0.0));
    let mut consider = |s: f64, t: f64| {
        let d2 = at(s, t);
        if d2 < best.2 {
            best = (s, t, d2);
        }
    };
    // Interior stationary point (only when the segments are not parallel).
    let det = aa * bb - ab * ab;
    if det > 1e-14 * aa * bb && det > 0.0 {
        let s = ((ab * bc - bb * ac) / det).clamp(0.0, 1.0);
        let t = ((aa * bc - ab * ac) / det).clamp(0.0, 1.0);
        consider(s, t);
    }
    // Boundary: each endpoint against the other segment.
    let proj = |num: f64, den: f64| {
        if den > 0.0 {
            (num / den).clamp(0.0, 1.0)
        } else {
            0.0
        }
    };
    // s = 0: minimise |c - t b| -> t = c.b / b.b ; s = 1: |c + a - t b| -> t = (c + a).b / b.b
    consider(0.0, proj(bc, bb));
    consider(1.0, proj(bc + ab, bb));
    // t = 0: |c + s a| -> s = -c.a / a.a ; t = 1: |c - b + s a| -> s = (b - c).a / a.a
    consider(proj(-ac, aa), 0.0);
    consider(proj(ab - ac, aa), 1.0);
    best
}

/// Closest points `(s, t)` on `p0 + s (p1 - p0)` and `q0 + t (q1 - q0)` and their distance.
///
/// Parallel, collinear, intersecting and zero-length segments are handled; when the closest
/// pair is not unique one of them is returned.
pub fn segment_segment_closest(p0: &P3, p1: &P3, q0: &P3, q1: &P3) -> (f64, f64, f64) {
    let (s, t, d2) = segment_segment_closest_sq(p0, p1, q0, q1);
    (s, t, d2.sqrt())
}

/// Exact squared minimum distance between segment `p0 -> p1` and segment `q0 -> q1`.
#[inline]
pub(crate) fn segment_segment_distance_sq(p0: &P3, p1: &P3, q0: &P3, q1: &P3) -> f64 {
    segment_segment_closest_sq(p0, p1, q0, q1).2
}

/// Exact minimum distance between segment `p0 -> p1` and segment `q0 -> q1`.
#[inline]
pub fn segment_segment_distance(p0: &P3, p1: &P3, q0: &P3, q1: &P3) -> f64 {
    segment_segment_distance_sq(p0, p1, q0, q1).sqrt()
}

/// Exact minimum distance between two polylines (a single point counts as a degenerate
/// polyline). Returns `f64::INFINITY` when either polyline is empty.
///
/// Every segment pair is considered, but most are dismissed by a bounding-sphere test against
/// the best distance so far (seeded with the closest vertex pair), so only the few pairs near
/// the closest approach get the exact segment-segment computation. Used for all-pairs tables
/// of small tangles; [`crate::topology::pairs::pair_table`] finds close segment pairs of large
/// tangles through a cell grid instead.
pub fn min_distance(a: &[P3], b: &[P3]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::INFINITY;
    }
    let segs = |c: &[P3]| -> Vec<(P3, P3, P3, f64)> {
        let one = |p0: P3, p1: P3| (p0, p1, 0.5 * (p0 + p1), 0.5 * (p1 - p0).norm());
        if c.len() == 1 {
            vec![one(c[0], c[0])]
        } else {
            c.windows(2).map(|w| one(w[0], w[1])).collect()
        }
    };
    let sa = segs(a);
    let sb = segs(b);
    let mut best2 = f64::INFINITY;
    for p in a {
        for q in b {
            best2 = best2.min((p - q).norm_squared());
        }
    }
    let mut best = best2.sqrt();
    for (p0, p1, mp, hp) in &sa {
        for (q0, q1, mq, hq) in &sb {
            // The segments lie within their bounding spheres: skip pairs that cannot improve.
            let reach = best + hp + hq;
            if (mp - mq).norm_squared() >= reach * reach {
                continue;
            }
            best = best.min(segment_segment_distance(p0, p1, q0, q1));
        }
    }
    best
}

/// All segment pairs, no pruning: the reference for [`min_distance`].
pub fn min_distance_naive(a: &[P3], b: &[P3]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::INFINITY;
    }
    let segs = |c: &[P3]| -> Vec<(P3, P3)> {
        if c.len() == 1 {
            vec![(c[0], c[0])]
        } else {
            c.windows(2).map(|w| (w[0], w[1])).collect()
        }
    };
    let mut best = f64::INFINITY;
    for (p0, p1) in &segs(a) {
        for (q0, q1) in &segs(b) {
            best = best.min(segment_segment_distance(p0, p1, q0, q1));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn p(x: f64, y: f64, z: f64) -> P3 {
        P3::new(x, y, z)
    }

    /// Dense sampling of the first segment, exact point-segment distance to the second: an
    /// upper bound that converges to the true minimum.
    fn brute(p0: &P3, p1: &P3, q0: &P3, q1: &P3) -> f64 {
        let n = 400;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let s = i as f64 / n as f64;
            let x = p0 + s * (p1 - p0);
            // exact inner minimisation over t is point-segment distance (checked separately)
            best = best.min(point_segment_distance(&x, q0, q1));
        }
        best
    }

    fn brute_point(x: &P3, p0: &P3, p1: &P3) -> f64 {
        (0..=20000)
            .map(|i| (p0 + (i as f64 / 20000.0) * (p1 - p0) - x).norm())
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn point_segment_matches_sampling() {
        let mut rng = crate::util::rng_for(3, 0);
        for _ in 0..50 {
            let mut r = || {
                p(
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                )
            };
            let (x, p0, p1) = (r(), r(), r());
            let exact = point_segment_distance(&x, &p0, &p1);
            let b = brute_point(&x, &p0, &p1);
            assert!(exact <= b + 1e-15 && b - exact < 1e-6, "{exact} {b}");
        }
    }

    #[test]
    fn segment_distance_matches_dense_sampling() {
        let mut rng = crate::util::rng_for(4, 0);
        for k in 0..300 {
            let mut r = || {
                p(
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                )
            };
            let (p0, p1, q0, mut q1) = (r(), r(), r(), r());
            if k % 3 == 0 {
                // nearly parallel
                q1 = q0 + (p1 - p0) * 0.7 + p(1e-9, 0.0, 0.0);
            }
            let exact = segment_segment_distance(&p0, &p1, &q0, &q1);
            let b = brute(&p0, &p1, &q0, &q1);
            // 400 samples in s with exact inner minimisation: error below |a| / 800 (convexity).
            assert!(exact <= b + 1e-12, "exact {exact} above sampled {b}");
            assert!(b - exact < 5e-3, "exact {exact} sampled {b}");
        }
    }

    #[test]
    fn degenerate_segments() {
        let o = p(0., 0., 0.);
        let x = p(1., 0., 0.);
        // intersecting
        assert!(
            segment_segment_distance(&p(-1., 0., 0.), &x, &p(0., -1., 0.), &p(0., 1., 0.)) < 1e-15
        );
        // parallel offset
        assert!(
            (segment_segment_distance(&o, &x, &p(0.5, 1., 0.), &p(3., 1., 0.)) - 1.0).abs() < 1e-15
        );
        // collinear disjoint
        assert!(
            (segment_segment_distance(&o, &x, &p(3., 0., 0.), &p(2., 0., 0.)) - 1.0).abs() < 1e-15
        );
        // collinear overlapping
        assert_eq!(
            segment_segment_distance(&o, &x, &p(0.5, 0., 0.), &p(2., 0., 0.)),
            0.0
        );
        // zero-length against segment and against point
        assert!(
            (segment_segment_distance(&p(0.5, 2., 0.), &p(0.5, 2., 0.), &o, &x) - 2.0).abs()
                < 1e-15
        );
        assert!(
            (segment_segment_distance(&o, &o, &p(0., 3., 4.), &p(0., 3., 4.)) - 5.0).abs() < 1e-15
        );
        // skew, closest points interior
        let (s, t, d) =
            segment_segment_closest(&p(-1., 0., 0.), &x, &p(0.5, -1., 2.), &p(0.5, 1., 2.));
        assert!((d - 2.0).abs() < 1e-15 && (s - 0.75).abs() < 1e-15 && (t - 0.5).abs() < 1e-15);
    }

    #[test]
    fn polyline_min_distance() {
        let a = vec![p(0., 0., 0.), p(1., 0., 0.), p(2., 1., 0.)];
        let b = vec![p(2., 0., 0.), p(3., -1., 0.)];
        // point (2,0,0) to segment (1,0,0)-(2,1,0): distance sqrt(2)/2
        assert!((min_distance(&a, &b) - 0.5f64.sqrt()).abs() < 1e-15);
        assert!((min_distance(&a, &[p(0., 0., 2.)]) - 2.0).abs() < 1e-15);
        assert_eq!(min_distance(&a, &[]), f64::INFINITY);
    }

    #[test]
    fn pruned_polyline_distance_equals_all_segment_pairs() {
        let mut rng = crate::util::rng_for(6, 0);
        for k in 0..200 {
            let n = rng.gen_range(1..25);
            let m = rng.gen_range(1..25);
            let spread = if k % 2 == 0 { 1.0 } else { 5.0 };
            let mut walk = |n: usize| -> Vec<P3> {
                let mut x = p(
                    rng.gen_range(-spread..spread),
                    rng.gen_range(-spread..spread),
                    0.0,
                );
                (0..n)
                    .map(|_| {
                        x += p(
                            rng.gen_range(-0.5..0.5),
                            rng.gen_range(-0.5..0.5),
                            rng.gen_range(-0.5..0.5),
                        );
                        x
                    })
                    .collect()
            };
            let (a, b) = (walk(n), walk(m));
            // Equal up to rounding (a vertex pair's distance may be computed either way).
            let (fast, slow) = (min_distance(&a, &b), min_distance_naive(&a, &b));
            assert!(
                (fast - slow).abs() <= 4.0 * f64::EPSILON * slow.max(1e-300),
                "{fast} {slow}"
            );
        }
    }

    /// Formerly the tangle spacing's own point-segment test (exact cases).
    #[test]
    fn point_segment_distance_cases() {
        let (a, b) = (P3::new(0.0, 0.0, 0.0), P3::new(2.0, 0.0, 0.0));
        assert_eq!(point_segment_distance(&P3::new(1.0, 3.0, 4.0), &a, &b), 5.0);
        assert_eq!(
            point_segment_distance(&P3::new(-3.0, 4.0, 0.0), &a, &b),
            5.0
        );
        assert_eq!(point_segment_distance(&P3::new(5.0, 0.0, 4.0), &a, &b), 5.0);
        assert_eq!(
            point_segment_distance(&P3::new(1.0, 1.0, 0.0), &a, &a),
            2f64.sqrt()
        );
    }

    /// Formerly the generator's own segment distance test, kept for its parallel,
    /// collinear, degenerate and crossing cases on the squared form.
    #[test]
    fn squared_distance_matches_dense_sampling_and_special_cases() {
        let mut rng = crate::util::rng_for(5, 0);
        let mut rp = || P3::new(rng.gen(), rng.gen(), rng.gen()) * 2.0 - P3::new(1.0, 1.0, 1.0);
        let mut cases = vec![];
        for _ in 0..300 {
            cases.push((rp(), rp(), rp(), rp()));
        }
        // parallel, collinear, degenerate and crossing cases
        let o = P3::zeros();
        let x = P3::new(1.0, 0.0, 0.0);
        cases.push((o, x, P3::new(0.5, 1.0, 0.0), P3::new(1.5, 1.0, 0.0)));
        cases.push((o, x, P3::new(2.0, 0.0, 0.0), P3::new(3.0, 0.0, 0.0)));
        cases.push((o, o, P3::new(0.5, 0.3, 0.0), P3::new(0.5, 0.3, 0.0)));
        cases.push((o, x, P3::new(0.5, 0.3, 0.0), P3::new(0.5, 0.3, 0.0)));
        cases.push((o, x, P3::new(0.5, -1.0, 0.2), P3::new(0.5, 1.0, 0.2)));
        for (a, b, c, d) in cases {
            let exact = segment_segment_distance_sq(&a, &b, &c, &d).sqrt();
            let m = 400;
            let mut best = f64::INFINITY;
            for i in 0..=m {
                let p = a + (b - a) * (i as f64 / m as f64);
                // exact point-segment distance for the inner loop
                let e = d - c;
                let t = if e.norm_squared() > 0.0 {
                    ((p - c).dot(&e) / e.norm_squared()).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                best = best.min((p - (c + e * t)).norm());
            }
            assert!(exact <= best + 1e-12, "{exact} > sampled {best}");
            assert!(best - exact < 2.0 / m as f64, "{exact} vs sampled {best}");
        }
        assert!(
            (segment_segment_distance_sq(
                &o,
                &x,
                &P3::new(0.5, -1.0, 0.2),
                &P3::new(0.5, 1.0, 0.2)
            ) - 0.04)
                .abs()
                < 1e-15
        );
    }
}
