//! The Gauss linking integral of polylines, evaluated exactly segment pair by segment pair.
//!
//! For straight segments `p(s) = p0 + s a` and `q(t) = q0 + t b` (s, t in [0, 1]) the Gauss
//! integrand of the supplement ("Link"),
//! `(p - q) . (p' x q') / |p - q|^3 = (p0 - q0) . (a x b) / |p - q|^3`,
//! has a numerator that does not depend on (s, t). The difference vector `p(s) - q(t)` sweeps
//! the planar parallelogram with corners `p0-q0, p1-q0, p1-q1, p0-q1`, and the double integral
//! is the solid angle that parallelogram subtends at the origin, with the sign of
//! `(p0 - q0) . (a x b)` (Banchoff 1976; Klenin & Langowski 2000 give the same quantity as a sum
//! of four arcsines). We evaluate that solid angle by splitting the parallelogram into two
//! triangles and using the Van Oosterom-Strackee formula for each,
//! `tan(Omega/2) = v1.(v2 x v3) / (|v1||v2||v3| + (v1.v2)|v3| + (v1.v3)|v2| + (v2.v3)|v1|)`.
//! Both triangles share the same triple product, and because the whole parallelogram lies in
//! the open half space `d . (a x b) > 0` its solid angle is below 2 pi, so the two half angles
//! can be added as the argument of one complex product: one `atan2` per segment pair, no
//! quadrature and no loss of accuracy near the curves (the formula is exact for any distance).
//!
//! The result is `Lk = -(Omega_1 + Omega_2) / (4 pi)` with the signed Van Oosterom angles
//! (whose sign is that of `v1.(v2 x v3) = -(p0 - q0).(a x b)`).
//!
//! Degenerate pairs: when the segments are coplanar (which includes parallel, collinear,
//! intersecting and zero-length segments) the integrand vanishes identically away from a
//! possible touching point, so the contribution is defined as exactly 0. Numerically a pair is
//! treated as coplanar when `|(p0-q0).(a x b)| <= COPLANAR_TOL * |a| |b| (|p0-q0| + |a| + |b|)`,
//! i.e. when the two segments pass within about `1e-12` of their own size of a common plane.
//! Nearly touching but not coplanar pairs keep their exact value, which tends to +-1/2 times
//! the fraction of the plane covered as the gap closes (a crossing change moves Lk by 1):
//! finite, never NaN.
//!
//! Lengths must lie between about 1e-90 and 1e90 (products of three lengths must be normal
//! doubles); the result is scale invariant within that range and finite (0) outside it.
//!
//! Closed curves are passed as polylines whose last point repeats the first; for them the sum
//! is an integer up to rounding (about 1e-13 for a few thousand segment pairs).

use crate::tangle::P3;
use std::f64::consts::PI;

/// Relative size of the triple product below which a segment pair counts as coplanar.
pub(crate) const COPLANAR_TOL: f64 = 1e-12;

/// Gauss-integral contribution of segment `p0 -> p1` against segment `q0 -> q1`.
///
/// `(1/4pi) int int (p - q).(dp x dq) / |p - q|^3`, exactly, in closed form. It is
/// antisymmetric under reversing either segment and symmetric under swapping the two
/// segments. Coplanar pairs (parallel, collinear, intersecting, zero length) give 0; see the
/// module documentation for the tolerance.
#[inline]
pub fn segment_pair_linking(p0: &P3, p1: &P3, q0: &P3, q1: &P3) -> f64 {
    let v1 = p0 - q0;
    let v2 = p1 - q0;
    let v3 = p1 - q1;
    let v4 = p0 - q1;
    let a = p1 - p0;
    let b = q1 - q0;
    let l1 = v1.norm();
    let l2 = v2.norm();
    let l3 = v3.norm();
    let l4 = v4.norm();
    let t = v1.dot(&a.cross(&b));
    let scale = a.norm() * b.norm() * (l1 + a.norm() + b.norm());
    quad_angle(
        t,
        scale,
        [l1, l2, l3, l4],
        [1.0 / l1, 1.0 / l2, 1.0 / l3, 1.0 / l4],
        v1.dot(&v2),
        v1.dot(&v3),
        v2.dot(&v3),
        v1.dot(&v4),
        v3.dot(&v4),
    )
}

/// The shared kernel: Lk contribution from the triple product `t = v1.(a x b)`, the corner
/// distances `l`, their reciprocals `il` and the five corner dot products (v1.v2, v1.v3,
/// v2.v3, v1.v4, v3.v4).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn quad_angle(
    t: f64,
    scale: f64,
    [l1, l2, l3, l4]: [f64; 4],
    [il1, il2, il3, il4]: [f64; 4],
    d12: f64,
    d13: f64,
    d23: f64,
    d14: f64,
    d34: f64,
) -> f64 {
    if t.abs() <= COPLANAR_TOL * scale || !t.is_finite() {
        return 0.0;
    }
    // Van Oosterom-Strackee numerators of both triangles equal v1.(v2 x v3) = -t.
    let n = -t;
    let den1 = l1 * l2 * l3 + d12 * l3 + d13 * l2 + d23 * l1;
    let den2 = l1 * l3 * l4 + d13 * l4 + d14 * l3 + d34 * l1;
    // atan2(n, den1) + atan2(n, den2) = arg((den1 + i n)(den2 + i n)); the total half angle
    // lies in (-pi, pi) because the parallelogram sits in an open half space.
    // Each factor is first divided by its triangle's |v1||v2||v3| (a positive factor leaves the
    // argument unchanged), so the product of two cubic quantities cannot under- or overflow.
    let s1 = il1 * il2 * il3;
    let s2 = il1 * il3 * il4;
    let (x1, y1, x2, y2) = (den1 * s1, n * s1, den2 * s2, n * s2);
    let half = (y1 * x2 + x1 * y2).atan2(x1 * x2 - y1 * y2);
    if half.is_finite() {
        -half / (2.0 * PI)
    } else {
        0.0
    }
}

/// Linking number of two polylines: the sum of [`segment_pair_linking`] over all segment pairs.
///
/// Open curves give the real-valued Gauss integral of the supplement (the average signed
/// crossing number over all projection directions, divided by two); closed curves (first point
/// repeated at the end) give the integer linking number. A polyline with fewer than two points
/// has no segments and contributes 0.
///
/// The loop walks the curves row by row, so each corner distance `|a_i - b_j|` and each corner
/// dot product shared between neighbouring segment pairs is computed once: per segment pair
/// there remain one cross product, two dot products and one `atan2` (see BENCHMARKS.md).
pub fn linking_number(a: &[P3], b: &[P3]) -> f64 {
    let n = a.len();
    let m = b.len();
    if n < 2 || m < 2 {
        return 0.0;
    }
    let seg_b: Vec<P3> = b.windows(2).map(|w| w[1] - w[0]).collect();
    let len_b: Vec<f64> = seg_b.iter().map(|v| v.norm()).collect();

    // Row i holds d_ij = a_i - b_j, |d_ij| and the horizontal dots d_ij . d_i(j+1).
    let mut d0: Vec<P3> = b.iter().map(|q| a[0] - q).collect();
    let mut l0: Vec<f64> = d0.iter().map(|v| v.norm()).collect();
    let mut i0: Vec<f64> = l0.iter().map(|l| 1.0 / l).collect();
    let mut h0: Vec<f64> = d0.windows(2).map(|w| w[0].dot(&w[1])).collect();
    let mut d1 = vec![P3::zeros(); m];
    let mut l1 = vec![0.0; m];
    let mut i1 = vec![0.0; m];
    let mut h1 = vec![0.0; m - 1];
    let mut vert = vec![0.0; m];
    let mut total = 0.0;
    for i in 0..n - 1 {
        let p1 = a[i + 1];
        let seg_a = p1 - a[i];
        let len_a = seg_a.norm();
        for j in 0..m {
            let d = p1 - b[j];
            d1[j] = d;
            l1[j] = d.norm();
            i1[j] = 1.0 / l1[j];
            vert[j] = d0[j].dot(&d);
        }
        for j in 0..m - 1 {
            h1[j] = d1[j].dot(&d1[j + 1]);
        }
        let mut row = 0.0;
        for j in 0..m - 1 {
            // Corners: v1 = d0[j], v2 = d1[j], v3 = d1[j+1], v4 = d0[j+1].
            let v1 = d0[j];
            let t = v1.dot(&seg_a.cross(&seg_b[j]));
            let scale = len_a * len_b[j] * (l0[j] + len_a + len_b[j]);
            row += quad_angle(
                t,
                scale,
                [l0[j], l1[j], l1[j + 1], l0[j + 1]],
                [i0[j], i1[j], i1[j + 1], i0[j + 1]],
                vert[j],
                v1.dot(&d1[j + 1]),
                h1[j],
                h0[j],
                vert[j + 1],
            );
        }
        total += row;
        std::mem::swap(&mut d0, &mut d1);
        std::mem::swap(&mut l0, &mut l1);
        std::mem::swap(&mut i0, &mut i1);
        std::mem::swap(&mut h0, &mut h1);
    }
    total
}

/// Reference evaluation of the same sum with [`segment_pair_linking`] on every pair, kept for
/// tests and benchmarks of the row-sharing loop in [`linking_number`].
pub fn linking_number_naive(a: &[P3], b: &[P3]) -> f64 {
    let mut total = 0.0;
    for sa in a.windows(2) {
        for sb in b.windows(2) {
            total += segment_pair_linking(&sa[0], &sa[1], &sb[0], &sb[1]);
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn p(x: f64, y: f64, z: f64) -> P3 {
        P3::new(x, y, z)
    }

    /// Gauss-Legendre nodes and weights on [0, 1] by Newton iteration on P_n.
    fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let mut x = (PI * (k as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 0.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for l in 2..=n {
                    let p2 = ((2 * l - 1) as f64 * x * p1 - (l - 1) as f64 * p0) / l as f64;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-15 {
                    break;
                }
            }
            let w = 2.0 / ((1.0 - x * x) * dp * dp);
            out.push((0.5 * (x + 1.0), 0.5 * w));
        }
        out
    }

    /// Direct tensor Gauss-Legendre quadrature of the Gauss integrand over two segments.
    fn quadrature(p0: &P3, p1: &P3, q0: &P3, q1: &P3, n: usize) -> f64 {
        let gl = gauss_legendre(n);
        let a = p1 - p0;
        let b = q1 - q0;
        let num = (p0 - q0).dot(&a.cross(&b));
        let mut s = 0.0;
        for &(u, wu) in &gl {
            for &(v, wv) in &gl {
                let d = (p0 + u * a) - (q0 + v * b);
                s += wu * wv * num / d.norm().powi(3);
            }
        }
        s / (4.0 * PI)
    }

    #[test]
    fn closed_form_matches_quadrature_on_random_well_separated_pairs() {
        let mut rng = crate::util::rng_for(11, 0);
        let mut checked = 0;
        while checked < 200 {
            let r = |rng: &mut rand_chacha::ChaCha8Rng| {
                p(
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                )
            };
            let (p0, p1, q0, q1) = (r(&mut rng), r(&mut rng), r(&mut rng), r(&mut rng));
            // Quadrature is only trustworthy when the segments are not close.
            let dist = crate::geometry::distance::segment_segment_distance(&p0, &p1, &q0, &q1);
            let size = (p1 - p0).norm().max((q1 - q0).norm());
            if dist < 0.3 * size {
                continue;
            }
            let exact = segment_pair_linking(&p0, &p1, &q0, &q1);
            let quad = quadrature(&p0, &p1, &q0, &q1, 60);
            assert!(
                (exact - quad).abs() < 1e-10,
                "exact {exact} vs quadrature {quad}"
            );
            checked += 1;
        }
    }

    #[test]
    fn symmetries_of_a_segment_pair() {
        let (p0, p1, q0, q1) = (
            p(0., 0., 0.),
            p(1., 0.2, 0.),
            p(0.3, -1., 0.5),
            p(0.4, 1., 0.7),
        );
        let v = segment_pair_linking(&p0, &p1, &q0, &q1);
        assert!(v.abs() > 0.05, "{v}");
        assert!((segment_pair_linking(&p1, &p0, &q0, &q1) + v).abs() < 1e-15);
        assert!((segment_pair_linking(&p0, &p1, &q1, &q0) + v).abs() < 1e-15);
        assert!((segment_pair_linking(&q0, &q1, &p0, &p1) - v).abs() < 1e-15);
        // Translation and a common scale leave the solid angle unchanged.
        let s = p(3.0, -7.0, 2.0);
        let w = segment_pair_linking(
            &(2.0 * p0 + s),
            &(2.0 * p1 + s),
            &(2.0 * q0 + s),
            &(2.0 * q1 + s),
        );
        assert!((w - v).abs() < 1e-14);
    }

    #[test]
    fn two_infinite_crossing_lines_give_one_half() {
        // Long perpendicular segments at unit distance: solid angle -> 2 pi, so |Lk| -> 1/2,
        // with error ~ distance / length.
        let l = 1e6;
        let v = segment_pair_linking(&p(-l, 0., 0.), &p(l, 0., 0.), &p(0., -l, 1.), &p(0., l, 1.));
        assert!((v.abs() - 0.5).abs() < 1e-5, "{v}");
        // The Gauss integrand sign: (p - q).(a x b) with p - q = -e_z, a x b = +e_z -> negative.
        assert!(v < 0.0);
    }

    #[test]
    fn hard_cases_are_finite_and_documented() {
        let o = p(0., 0., 0.);
        let x = p(1., 0., 0.);
        let cases: Vec<([P3; 4], Option<f64>)> = vec![
            // intersecting at interior points (coplanar): 0
            (
                [p(-1., 0., 0.), x, p(0., -1., 0.), p(0., 1., 0.)],
                Some(0.0),
            ),
            // touching at an endpoint: 0
            ([o, x, x, p(1., 1., 0.)], Some(0.0)),
            // collinear overlapping and collinear disjoint: 0
            ([o, x, p(0.5, 0., 0.), p(2., 0., 0.)], Some(0.0)),
            ([o, x, p(2., 0., 0.), p(3., 0., 0.)], Some(0.0)),
            // parallel, offset: 0
            ([o, x, p(0., 1., 1.), p(1., 1., 1.)], Some(0.0)),
            // anti-parallel, overlapping in projection: 0
            ([o, x, p(1., 0., 1e-9), p(0., 0., 1e-9)], Some(0.0)),
            // zero-length segments: 0
            ([o, o, p(0., -1., 1.), p(0., 1., 1.)], Some(0.0)),
            ([o, x, p(0.5, 0., 1.), p(0.5, 0., 1.)], Some(0.0)),
            ([o, o, o, o], Some(0.0)),
            // nearly touching crossing: finite, tends to the 1/2-plane fraction
            ([p(-1., 0., 0.), x, p(0., -1., 1e-9), p(0., 1., 1e-9)], None),
            (
                [p(-1., 0., 0.), x, p(0., -1., -1e-300), p(0., 1., -1e-300)],
                None,
            ),
            // nearly parallel, nearly touching
            ([o, x, p(0., 1e-9, 1e-9), p(1., -1e-9, 1e-9)], None),
        ];
        for ([p0, p1, q0, q1], want) in cases {
            let v = segment_pair_linking(&p0, &p1, &q0, &q1);
            assert!(v.is_finite(), "{p0:?} {p1:?} {q0:?} {q1:?}: {v}");
            assert!(v.abs() <= 0.5 + 1e-12, "{v}");
            if let Some(w) = want {
                assert_eq!(v, w, "{p0:?} {p1:?} {q0:?} {q1:?}");
            }
        }
        // Scale invariance over the documented range of lengths (1e-90 .. 1e90).
        let base = [
            p(-1., 0.1, 0.),
            p(1., 0., 0.2),
            p(0.2, -1., 0.3),
            p(0., 1., 0.35),
        ];
        let v = segment_pair_linking(&base[0], &base[1], &base[2], &base[3]);
        assert!(v.abs() > 0.2, "{v}");
        for scale in [1e-90, 1e-30, 1e30, 1e90] {
            let [p0, p1, q0, q1] = base.map(|x| x * scale);
            let w = segment_pair_linking(&p0, &p1, &q0, &q1);
            assert!((w - v).abs() < 1e-12, "scale {scale}: {w} vs {v}");
        }
        // Beyond it the products overflow; the result is still finite (0).
        let w = segment_pair_linking(
            &(base[0] * 1e150),
            &(base[1] * 1e150),
            &(base[2] * 1e150),
            &(base[3] * 1e150),
        );
        assert!(w.is_finite());
        // Two length-2 segments crossing at their midpoints with a gap of 1e-9: the difference
        // vectors sweep a 2 x 2 square 1e-9 from the origin, which subtends almost a hemisphere
        // (2 pi), so |Lk| is just below 1/2, with the sign of the same crossing seen from afar.
        let near = segment_pair_linking(&p(-1., 0., 0.), &x, &p(0., -1., 1e-9), &p(0., 1., 1e-9));
        let exact_far = quadrature(&p(-1., 0., 0.), &x, &p(0., -1., 1.0), &p(0., 1., 1.0), 60);
        assert!(near.abs() > 0.49 && near.abs() < 0.5, "{near}");
        assert!(near.signum() == exact_far.signum());
    }

    #[test]
    fn row_sharing_loop_equals_pairwise_sum() {
        let mut rng = crate::util::rng_for(5, 1);
        for _ in 0..20 {
            let n = rng.gen_range(2..30);
            let m = rng.gen_range(2..30);
            let mk = |k: usize, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<P3> {
                (0..k)
                    .map(|_| {
                        p(
                            rng.gen_range(-2.0..2.0),
                            rng.gen_range(-2.0..2.0),
                            rng.gen_range(-2.0..2.0),
                        )
                    })
                    .collect()
            };
            let a = mk(n, &mut rng);
            let b = mk(m, &mut rng);
            let fast = linking_number(&a, &b);
            let slow = linking_number_naive(&a, &b);
            assert!((fast - slow).abs() < 1e-12, "{fast} vs {slow}");
        }
        assert_eq!(
            linking_number(&[p(0., 0., 0.)], &[p(1., 0., 0.), p(2., 0., 0.)]),
            0.0
        );
        // Repeated points (zero-length segments) add nothing.
        let [a, b] = crate::topology::curves::torus_link(2, 50, 2.0, 0.7);
        let mut a2 = a.clone();
        a2.insert(10, a[10]);
        a2.insert(30, a[29]);
        let lk = linking_number(&a, &b);
        assert!((lk.abs() - 2.0).abs() < 1e-9);
        assert!((linking_number(&a2, &b) - lk).abs() < 1e-12);
        assert!((linking_number(&b, &a2) - lk).abs() < 1e-12);
    }
}
