//! Winding numbers of open polylines about points, and exact point-segment distance.
//!
//! The winding number of a path x(t) about p is W_p = (1 / 2 pi) times the continuous
//! change of arg(x(t) - p) (supplement, "Mean-field tangling model"). For a polyline
//! each straight segment turns the direction to p by less than pi, so the exact value
//! is the sum over segments of `atan2(cross, dot)` of consecutive relative vectors:
//! [`winding_number`], with no branch cut and no loss of accuracy when the path
//! passes close to p (only a path *through* p is undefined).
//!
//! The tangling index needs W_p for every obstacle a path touches, and a path has
//! thousands of segments, so [`ChunkedPath`] computes the same number faster. The
//! continuous angle equals the principal angle of the end minus that of the start
//! plus 2 pi times the net number of anticlockwise crossings of the branch-cut ray
//! {p + s (-1, 0), s > 0} (the crossing rule of Sunday's point-in-polygon test, with
//! the same "y >= p_y is above" convention as `atan2`, so both agree exactly).
//! Crossings are counted chunk by chunk over bounding boxes: a chunk entirely above,
//! below or to the right of p cannot cross the ray, and one entirely to its left
//! crosses it a net `above(start) - above(end)` times; only chunks whose box contains
//! p are scanned segment by segment. Tests check it against [`winding_number`].

use std::f64::consts::PI;

/// [xmin, xmax, ymin, ymax] of `points`; infinite (empty) for no points.
pub(crate) fn bounds(points: &[[f64; 2]]) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    for q in points {
        b[0] = b[0].min(q[0]);
        b[1] = b[1].max(q[0]);
        b[2] = b[2].min(q[1]);
        b[3] = b[3].max(q[1]);
    }
    b
}

/// Exact Euclidean distance from point `p` to the segment `a`-`b`.
#[inline]
pub(crate) fn segment_point_distance(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (px, py) = (p[0] - a[0], p[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let s = if len2 > 0.0 {
        ((px * dx + py * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (ex, ey) = (px - s * dx, py - s * dy);
    (ex * ex + ey * ey).sqrt()
}

/// Minimum distance from `p` to the polyline `path` (infinite for an empty path).
pub fn min_distance(path: &[[f64; 2]], p: [f64; 2]) -> f64 {
    match path.len() {
        0 => f64::INFINITY,
        1 => ((path[0][0] - p[0]).powi(2) + (path[0][1] - p[1]).powi(2)).sqrt(),
        _ => path
            .windows(2)
            .map(|w| segment_point_distance(w[0], w[1], p))
            .fold(f64::INFINITY, f64::min),
    }
}

/// Winding number of the polyline `path` about `p`: the sum of the exact signed
/// angles `atan2(a x b, a . b)` between consecutive relative vectors, over 2 pi.
/// Positive for anticlockwise winding.
pub fn winding_number(path: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let mut total = 0.0;
    for w in path.windows(2) {
        let (ax, ay) = (w[0][0] - p[0], w[0][1] - p[1]);
        let (bx, by) = (w[1][0] - p[0], w[1][1] - p[1]);
        total += (ax * by - ay * bx).atan2(ax * bx + ay * by);
    }
    total / (2.0 * PI)
}

/// Net anticlockwise crossings of the ray left of `p` by segments `i..j` of `path`
/// (segment k joins points k and k+1).
#[inline]
fn crossings(path: &[[f64; 2]], i: usize, j: usize, p: [f64; 2]) -> i64 {
    let mut n = 0i64;
    let mut a = path[i];
    let mut a_above = a[1] - p[1] >= 0.0;
    for b in &path[i + 1..=j] {
        let b_above = b[1] - p[1] >= 0.0;
        if a_above != b_above {
            let cross = (a[0] - p[0]) * (b[1] - p[1]) - (a[1] - p[1]) * (b[0] - p[0]);
            if a_above && cross > 0.0 {
                n += 1;
            } else if !a_above && cross < 0.0 {
                n -= 1;
            }
        }
        a = *b;
        a_above = b_above;
    }
    n
}

/// A polyline with per-chunk bounding boxes, for fast exact winding numbers about
/// many points.
#[derive(Debug, Clone, Default)]
pub struct ChunkedPath {
    chunk: usize,
    /// Per chunk: first point index, last point index, [xmin, xmax, ymin, ymax].
    boxes: Vec<(usize, usize, [f64; 4])>,
}

impl ChunkedPath {
    /// Index `path` in chunks of about sqrt(n) segments (at least 8).
    pub(crate) fn new(path: &[[f64; 2]]) -> ChunkedPath {
        let mut c = ChunkedPath::default();
        c.rebuild(path);
        c
    }

    /// Re-index a new path, reusing the allocation.
    pub(crate) fn rebuild(&mut self, path: &[[f64; 2]]) {
        self.boxes.clear();
        let n = path.len();
        if n < 2 {
            return;
        }
        self.chunk = ((n as f64).sqrt() as usize).max(8);
        let mut s = 0;
        while s < n - 1 {
            let e = (s + self.chunk).min(n - 1);
            self.boxes.push((s, e, bounds(&path[s..=e])));
            s = e;
        }
    }

    /// Winding number of `path` (the one indexed) about `p`; equal to
    /// [`winding_number`] up to rounding.
    pub fn winding_number(&self, path: &[[f64; 2]], p: [f64; 2]) -> f64 {
        if path.len() < 2 {
            return 0.0;
        }
        let mut n = 0i64;
        for &(s, e, b) in &self.boxes {
            if b[2] - p[1] >= 0.0 || b[3] - p[1] < 0.0 || b[0] > p[0] {
                continue; // all above, all below or all right of p: no crossing
            }
            if b[1] < p[0] {
                let above = |q: [f64; 2]| (q[1] - p[1] >= 0.0) as i64;
                n += above(path[s]) - above(path[e]);
            } else {
                n += crossings(path, s, e, p);
            }
        }
        let a = path[0];
        let z = path[path.len() - 1];
        let ang = |q: [f64; 2]| (q[1] - p[1]).atan2(q[0] - p[0]);
        (ang(z) - ang(a)) / (2.0 * PI) + n as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn circle(c: [f64; 2], r: f64, turns: f64, n: usize, phase: f64) -> Vec<[f64; 2]> {
        (0..=n)
            .map(|k| {
                let a = phase + 2.0 * PI * turns * k as f64 / n as f64;
                [c[0] + r * a.cos(), c[1] + r * a.sin()]
            })
            .collect()
    }

    #[test]
    fn closed_circle_winds_exactly_once() {
        let path = circle([0.3, -0.2], 1.0, 1.0, 64, 0.4);
        let w = winding_number(&path, [0.3, -0.2]);
        assert!((w - 1.0).abs() < 1e-12, "{w}");
        // Off-centre but inside: still exactly 1; outside: exactly 0.
        assert!((winding_number(&path, [0.9, 0.1]) - 1.0).abs() < 1e-12);
        assert!(winding_number(&path, [1.5, 0.0]).abs() < 1e-12);
        let cp = ChunkedPath::new(&path);
        assert!((cp.winding_number(&path, [0.9, 0.1]) - 1.0).abs() < 1e-12);
        assert!(cp.winding_number(&path, [1.5, 0.0]).abs() < 1e-12);
        // Clockwise, three turns.
        let mut cw = circle([0.0, 0.0], 0.5, 3.0, 300, 0.0);
        cw.iter_mut().for_each(|q| q[1] = -q[1]);
        assert!((winding_number(&cw, [0.1, 0.0]) + 3.0).abs() < 1e-12);
        assert!((ChunkedPath::new(&cw).winding_number(&cw, [0.1, 0.0]) + 3.0).abs() < 1e-12);
    }

    #[test]
    fn straight_pass_matches_the_supplement_formula() {
        // x(t) = (eps, t - L/2): W = (1/pi) arctan(L / (2 eps)), for eps down to 1e-9.
        let l = 25.0;
        for &eps in &[0.5, 0.01, 1e-6, 1e-9] {
            let path: Vec<[f64; 2]> = (0..=100)
                .map(|k| [eps, -l / 2.0 + l * k as f64 / 100.0])
                .collect();
            let want = (l / (2.0 * eps)).atan() / PI;
            let w = winding_number(&path, [0.0, 0.0]);
            let wc = ChunkedPath::new(&path).winding_number(&path, [0.0, 0.0]);
            assert!((w - want).abs() < 1e-12, "eps {eps}: {w} vs {want}");
            assert!((wc - want).abs() < 1e-12, "eps {eps}: {wc} vs {want}");
            assert!(w < 0.5 && w > 0.0);
        }
    }

    #[test]
    fn figure_eight_winds_plus_and_minus_one() {
        // Lemniscate-like: anticlockwise loop round (-1, 0), clockwise round (1, 0).
        let mut path = circle([-1.0, 0.0], 1.0, 1.0, 200, 0.0);
        let right: Vec<[f64; 2]> = circle([1.0, 0.0], 1.0, 1.0, 200, PI)
            .into_iter()
            .map(|q| [q[0], -q[1]])
            .collect();
        path.extend(right.into_iter().skip(1));
        let cp = ChunkedPath::new(&path);
        for (p, want) in [([-1.0, 0.1], 1.0), ([1.0, -0.1], -1.0), ([0.0, 2.0], 0.0)] {
            let w = winding_number(&path, p);
            assert!((w - want).abs() < 1e-12, "{p:?}: {w}");
            assert!((cp.winding_number(&path, p) - want).abs() < 1e-12);
        }
    }

    #[test]
    fn chunked_equals_brute_force_on_random_walks() {
        let mut rng = crate::util::rng_for(11, 0);
        for trial in 0..40 {
            let n = 10 + trial * 37;
            let mut path = vec![[0.0, 0.0]];
            let mut th: f64 = 0.0;
            for _ in 0..n {
                th += rng.gen_range(-0.8..1.0);
                let q = *path.last().unwrap();
                path.push([q[0] + 0.2 * th.cos(), q[1] + 0.2 * th.sin()]);
            }
            let cp = ChunkedPath::new(&path);
            for _ in 0..50 {
                // Include points on the lattice rows through path vertices' y values.
                let mut p = [rng.gen_range(-3.0..3.0), rng.gen_range(-3.0..3.0)];
                if rng.gen_bool(0.2) {
                    p[1] = path[rng.gen_range(0..path.len())][1];
                }
                let a = winding_number(&path, p);
                let b = cp.winding_number(&path, p);
                assert!((a - b).abs() < 1e-9, "trial {trial} p {p:?}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn segment_distance_is_exact() {
        let a = [0.0, 0.0];
        let b = [2.0, 0.0];
        assert!((segment_point_distance(a, b, [1.0, 0.5]) - 0.5).abs() < 1e-15);
        assert!((segment_point_distance(a, b, [3.0, 0.0]) - 1.0).abs() < 1e-15);
        assert!((segment_point_distance(a, b, [-3.0, 4.0]) - 5.0).abs() < 1e-15);
        assert!((segment_point_distance(a, a, [3.0, 4.0]) - 5.0).abs() < 1e-15);
        // The vertices of a coarse polyline can all be far while a segment passes close.
        let path = [[-1.0, 0.1], [1.0, 0.1]];
        assert!((min_distance(&path, [0.0, 0.0]) - 0.1).abs() < 1e-15);
    }
}
