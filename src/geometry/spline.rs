//! Interpolating cubic spline through a centreline, for resampling without corrupting
//! curvature.
//!
//! Resampling along the polyline itself ([`super::curve::resample_uniform`]) puts the new
//! points on chords; re-measuring curvature at a spacing comparable to the original then
//! sees the old vertices as kinks (a helix sampled at 0.035 and resampled at 0.05 gets a
//! 12 % curvature error). A C2 cubic through the original points, parametrised by chord
//! length with not-a-knot ends (no artificial zero curvature at the ends, unlike a
//! natural spline), keeps curvature continuous, so resampled fields converge to the
//! curve's. New points lie exactly on the spline; their arc-length positions come from
//! a 32-fold dense sampling of it, so spacings are uniform to about `(kappa dl)^2 / 24`
//! with `dl` the dense step, far below the estimators' own error.

use super::curve::cumulative_arc_length;
use crate::error::{Error, Result};
use crate::P3;

/// Dense samples per original segment used to measure arc length along the spline.
const DENSE: usize = 32;

/// A C2 interpolating cubic in chord-length parameter `u` through the points.
#[derive(Debug, Clone)]
pub(crate) struct CubicSpline3 {
    u: Vec<f64>,
    p: Vec<P3>,
    /// Second derivatives d^2 p / du^2 at the knots.
    m: Vec<P3>,
}

/// Solve a tridiagonal system in place (Thomas algorithm); `a` sub-, `b` main and `c`
/// super-diagonal. The systems here are diagonally dominant, so no pivoting is needed.
fn thomas(a: &[f64], b: &[f64], c: &[f64], d: &mut [P3]) {
    let n = b.len();
    let mut cp = vec![0.0; n];
    let mut bp = b[0];
    cp[0] = c[0] / bp;
    d[0] /= bp;
    for i in 1..n {
        bp = b[i] - a[i] * cp[i - 1];
        cp[i] = if i + 1 < n { c[i] / bp } else { 0.0 };
        let prev = d[i - 1];
        d[i] = (d[i] - prev * a[i]) / bp;
    }
    for i in (0..n - 1).rev() {
        let next = d[i + 1];
        d[i] -= next * cp[i];
    }
}

impl CubicSpline3 {
    /// Spline through `points` (at least 2, finite, no repeated consecutive points).
    pub(crate) fn new(points: &[P3]) -> Result<Self> {
        let n = points.len();
        if n < 2 {
            return Err(Error::Invalid(format!(
                "a spline needs at least 2 points, got {n}"
            )));
        }
        let u = cumulative_arc_length(points);
        let h: Vec<f64> = u.windows(2).map(|w| w[1] - w[0]).collect();
        if let Some(i) = h.iter().position(|x| !(*x > 0.0 && x.is_finite())) {
            return Err(Error::Invalid(format!(
                "points {i} and {} coincide or are not finite; a spline cannot pass through them",
                i + 1
            )));
        }
        let slope = |i: usize| (points[i + 1] - points[i]) / h[i];
        let mut m = vec![P3::zeros(); n];
        match n {
            2 => {}
            3 => {
                // Not-a-knot on three points: one parabola, constant second derivative.
                let r = (slope(1) - slope(0)) * 6.0;
                let c = r / (3.0 * (h[0] + h[1]));
                m.fill(c);
            }
            _ => {
                // Unknowns M_1 .. M_{n-2}; M_0 and M_{n-1} eliminated by not-a-knot
                // (continuous third derivative at u_1 and u_{n-2}).
                let k = n - 2;
                let mut a = vec![0.0; k];
                let mut b = vec![0.0; k];
                let mut c = vec![0.0; k];
                let mut d: Vec<P3> = (1..n - 1)
                    .map(|i| (slope(i) - slope(i - 1)) * 6.0)
                    .collect();
                for r in 0..k {
                    let i = r + 1;
                    a[r] = h[i - 1];
                    b[r] = 2.0 * (h[i - 1] + h[i]);
                    c[r] = h[i];
                }
                let (h0, h1) = (h[0], h[1]);
                b[0] = 3.0 * h0 + 2.0 * h1 + h0 * h0 / h1;
                c[0] = h1 - h0 * h0 / h1;
                a[0] = 0.0;
                let (hl, hm) = (h[n - 2], h[n - 3]);
                // n >= 4, so k >= 2 and the two end rows are distinct.
                b[k - 1] = 3.0 * hl + 2.0 * hm + hl * hl / hm;
                a[k - 1] = hm - hl * hl / hm;
                c[k - 1] = 0.0;
                thomas(&a, &b, &c, &mut d);
                m[1..n - 1].copy_from_slice(&d);
                m[0] = m[1] * (1.0 + h0 / h1) - m[2] * (h0 / h1);
                m[n - 1] = m[n - 2] * (1.0 + hl / hm) - m[n - 3] * (hl / hm);
            }
        }
        Ok(CubicSpline3 {
            u,
            p: points.to_vec(),
            m,
        })
    }

    /// Total chord-length parameter range `[0, u_max]`.
    pub(crate) fn u_max(&self) -> f64 {
        *self.u.last().expect("at least two knots")
    }

    /// Position at parameter `t` in segment `i` (`u_i <= t <= u_{i+1}`).
    fn eval_in(&self, i: usize, t: f64) -> P3 {
        let h = self.u[i + 1] - self.u[i];
        let a = (self.u[i + 1] - t) / h;
        let b = (t - self.u[i]) / h;
        self.p[i] * a
            + self.p[i + 1] * b
            + (self.m[i] * (a * a * a - a) + self.m[i + 1] * (b * b * b - b)) * (h * h / 6.0)
    }

    /// Position at chord-length parameter `t`, clamped to the knot range.
    pub(crate) fn eval(&self, t: f64) -> P3 {
        let t = t.clamp(0.0, self.u_max());
        let i = match self.u.binary_search_by(|x| x.total_cmp(&t)) {
            Ok(i) => i.min(self.u.len() - 2),
            Err(i) => (i.max(1) - 1).min(self.u.len() - 2),
        };
        self.eval_in(i, t)
    }

    /// `n >= 2` points equally spaced in arc length along the spline, ends exact.
    pub(crate) fn resample_count(&self, n: usize) -> Result<Vec<P3>> {
        if n < 2 {
            return Err(Error::Invalid(format!(
                "resampling needs at least 2 output points, got {n}"
            )));
        }
        // Dense table of (parameter, arc length).
        let segs = self.u.len() - 1;
        let mut par = Vec::with_capacity(segs * DENSE + 1);
        let mut arc = Vec::with_capacity(segs * DENSE + 1);
        let mut prev = self.p[0];
        par.push(0.0);
        arc.push(0.0);
        let mut s = 0.0;
        for i in 0..segs {
            for q in 1..=DENSE {
                let t = self.u[i] + (self.u[i + 1] - self.u[i]) * q as f64 / DENSE as f64;
                let x = if q == DENSE {
                    self.p[i + 1]
                } else {
                    self.eval_in(i, t)
                };
                s += (x - prev).norm();
                prev = x;
                par.push(t);
                arc.push(s);
            }
        }
        let total = s;
        let mut out = Vec::with_capacity(n);
        let mut j = 0usize;
        for k in 0..n {
            let target = total * k as f64 / (n - 1) as f64;
            while j + 2 < arc.len() && arc[j + 1] < target {
                j += 1;
            }
            let w = ((target - arc[j]) / (arc[j + 1] - arc[j])).clamp(0.0, 1.0);
            out.push(self.eval(par[j] + w * (par[j + 1] - par[j])));
        }
        out[0] = self.p[0];
        out[n - 1] = self.p[self.p.len() - 1];
        Ok(out)
    }

    /// Arc length of the spline (dense-sampled, see module docs).
    pub(crate) fn length(&self) -> f64 {
        let mut s = 0.0;
        let mut prev = self.p[0];
        for i in 0..self.u.len() - 1 {
            for q in 1..=DENSE {
                let t = self.u[i] + (self.u[i + 1] - self.u[i]) * q as f64 / DENSE as f64;
                let x = self.eval_in(i, t);
                s += (x - prev).norm();
                prev = x;
            }
        }
        s
    }
}

/// Resample `points` at (nearly) uniform arc-length `spacing` along the interpolating
/// spline, ends kept; the segment count is `round(L / spacing)`, at least 2, with `L`
/// the spline's length.
pub fn resample_spline_uniform(points: &[P3], spacing: f64) -> Result<Vec<P3>> {
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(Error::Invalid(format!(
            "resampling spacing must be a positive number, got {spacing}"
        )));
    }
    let spline = CubicSpline3::new(points)?;
    let segments = (spline.length() / spacing).round().max(2.0);
    if segments > 1e8 {
        return Err(Error::Invalid(format!(
            "resampling at spacing {spacing} would need {segments} points"
        )));
    }
    spline.resample_count(segments as usize + 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::curve::curve_geometry;
    use std::f64::consts::PI;

    fn helix(a: f64, c: f64, n: usize) -> Vec<P3> {
        (0..n)
            .map(|k| {
                let t = 4.0 * PI * k as f64 / (n - 1) as f64;
                P3::new(a * t.cos(), a * t.sin(), c * t)
            })
            .collect()
    }

    #[test]
    fn interpolates_and_reproduces_cubics_exactly() {
        // A cubic space curve sampled at uneven parameters is not a cubic in chord
        // length, but a straight line at uneven spacing is, and must come back exactly.
        let pts: Vec<P3> = [0.0, 0.3, 1.1, 1.5, 2.6, 3.0]
            .iter()
            .map(|&x| P3::new(1.0, 2.0, -1.0) * x)
            .collect();
        let sp = CubicSpline3::new(&pts).unwrap();
        for q in 0..50 {
            let t = sp.u_max() * q as f64 / 49.0;
            let want = P3::new(1.0, 2.0, -1.0).normalize() * t;
            assert!((sp.eval(t) - want).norm() < 1e-12);
        }
        let h = helix(1.0, 0.3, 30);
        let sp = CubicSpline3::new(&h).unwrap();
        let u = cumulative_arc_length(&h);
        for (p, t) in h.iter().zip(&u) {
            assert!((sp.eval(*t) - p).norm() < 1e-12);
        }
    }

    #[test]
    fn resampled_helix_keeps_curvature_where_the_polyline_does_not() {
        let (a, c) = (1.0, 0.5);
        let kappa = a / (a * a + c * c);
        let chi = kappa * kappa * c / (a * a + c * c);
        // Coarse input like the authors' data: about 12 points per turn.
        let coarse = helix(a, c, 25);
        let spacing = 0.23;
        let smooth = resample_spline_uniform(&coarse, spacing).unwrap();
        let s = cumulative_arc_length(&smooth);
        let steps: Vec<f64> = s.windows(2).map(|w| w[1] - w[0]).collect();
        let mean = steps.iter().sum::<f64>() / steps.len() as f64;
        // Equal arc steps along the spline; chords are shorter by (kappa ds)^2 / 24
        // (here 1.4e-3), which varies slightly with the spline's curvature.
        assert!(
            steps.iter().all(|d| (d / mean - 1.0).abs() < 6e-4),
            "{steps:?}"
        );
        assert!((mean / spacing - 1.0).abs() < 0.01);
        let g = curve_geometry(&smooth).unwrap();
        let poly = crate::geometry::curve::resample_uniform(&coarse, spacing).unwrap();
        let gp = curve_geometry(&poly).unwrap();
        let err = |v: &[f64], w: f64| {
            v[3..v.len() - 3]
                .iter()
                .map(|x| (x - w).abs() / w)
                .fold(0.0, f64::max)
        };
        let (es, ep) = (err(&g.curvature, kappa), err(&gp.curvature, kappa));
        // Measured: direct 0.5 %, spline 3 %, polyline 143 % (old vertices become kinks).
        assert!(es < 0.04, "spline curvature error {es}");
        assert!(ep > 10.0 * es, "polyline {ep} vs spline {es}");
        assert!(err(&g.chirality, chi) < 0.05, "{}", err(&g.chirality, chi));
        // The spline's error falls at least fourfold when the input is twice as fine.
        let finer = resample_spline_uniform(&helix(a, c, 49), spacing).unwrap();
        let e2 = err(&curve_geometry(&finer).unwrap().curvature, kappa);
        assert!(e2 < es / 4.0, "{e2} vs {es}");
    }

    #[test]
    fn short_curves_and_bad_input() {
        for n in [2, 3, 4, 5] {
            let pts = helix(1.0, 0.2, n);
            let r = resample_spline_uniform(&pts, 0.1).unwrap();
            assert_eq!(r[0], pts[0]);
            assert_eq!(*r.last().unwrap(), pts[n - 1]);
            assert!(r.iter().all(|p| p.x.is_finite()));
        }
        assert!(CubicSpline3::new(&[P3::zeros(), P3::zeros()]).is_err());
        assert!(resample_spline_uniform(&helix(1.0, 0.2, 5), f64::NAN).is_err());
    }
}
