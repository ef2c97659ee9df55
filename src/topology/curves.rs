//! Curves with known linking numbers: controls for tests, benchmarks and users.
//!
//! Closed curves are returned as polylines whose last point repeats the first, the convention
//! of [`crate::topology::linking::linking_number`].

use crate::tangle::P3;
use std::f64::consts::PI;

/// The two components of the (2, 2k) torus link, `n` segments each, on a torus with core
/// radius `big_r` and tube radius `small_r` (`small_r < big_r`).
///
/// Component c winds once along the core and k times around it, `theta = s`,
/// `psi = k s + c pi`; the two components are parallel (1, k) curves, so |Lk| = k. k = 1 is
/// the Hopf link.
pub fn torus_link(k: u32, n: usize, big_r: f64, small_r: f64) -> [Vec<P3>; 2] {
    let comp = |c: f64| -> Vec<P3> {
        (0..=n)
            .map(|i| {
                let s = 2.0 * PI * (i % n) as f64 / n as f64;
                let psi = k as f64 * s + c * PI;
                let rho = big_r + small_r * psi.cos();
                P3::new(rho * s.cos(), rho * s.sin(), small_r * psi.sin())
            })
            .collect()
    };
    [comp(0.0), comp(1.0)]
}

/// The Hopf link (|Lk| = 1) as two round circles of radius 1, each through the other's centre.
pub fn hopf_link(n: usize) -> [Vec<P3>; 2] {
    let circle = |f: &dyn Fn(f64, f64) -> P3| -> Vec<P3> {
        (0..=n)
            .map(|i| {
                let u = 2.0 * PI * (i % n) as f64 / n as f64;
                f(u.cos(), u.sin())
            })
            .collect()
    };
    [
        circle(&|c, s| P3::new(c, s, 0.0)),
        circle(&|c, s| P3::new(1.0 + c, 0.0, s)),
    ]
}

/// The Whitehead link (Lk = 0 although the components cannot be separated), `n` segments per
/// component.
///
/// Component 0 is a figure-eight `(2 sin t, sin 2t, 0.3 cos t)` whose self-crossing at the
/// origin is resolved in z; its two lobes are traversed in opposite senses. Component 1 is a
/// saddle-shaped ring `(1.2 cos u, 1.5 sin u, -sin 2u)` that passes downwards through both
/// lobes (at x = +-1.2) and comes back up outside the figure-eight (at y = +-1.5), so it links
/// each lobe once with opposite signs: the classic five-crossing Whitehead diagram.
pub fn whitehead_link(n: usize) -> [Vec<P3>; 2] {
    let c0 = (0..=n)
        .map(|i| {
            let t = 2.0 * PI * (i % n) as f64 / n as f64;
            P3::new(2.0 * t.sin(), (2.0 * t).sin(), 0.3 * t.cos())
        })
        .collect();
    let c1 = (0..=n)
        .map(|i| {
            let u = 2.0 * PI * (i % n) as f64 / n as f64;
            P3::new(1.2 * u.cos(), 1.5 * u.sin(), -(2.0 * u).sin())
        })
        .collect();
    [c0, c1]
}

/// An open circular helix of radius `radius` and pitch `2 pi c` around the z axis, from angle
/// `theta0` to `theta1`, as `n` segments.
pub fn helix(radius: f64, c: f64, theta0: f64, theta1: f64, n: usize) -> Vec<P3> {
    (0..=n)
        .map(|i| {
            let th = theta0 + (theta1 - theta0) * i as f64 / n as f64;
            P3::new(radius * th.cos(), radius * th.sin(), c * th)
        })
        .collect()
}

/// Exact Gauss integral of the smooth helix [`helix`]`(radius, c, theta0, theta1)` against the
/// straight segment from `(0, 0, z0)` to `(0, 0, z0 + len)` (in that order).
///
/// For an axis segment the inner integral is elementary and, with `u = c theta - z0`, the
/// outer one too:
/// `Lk = [sqrt(R^2 + u^2) - sqrt(R^2 + (len - u)^2)]_{theta0}^{theta1} / (4 pi c)`,
/// which tends to the number of turns for an infinitely long axis. `c` must be non-zero.
pub fn helix_axis_linking(radius: f64, c: f64, theta0: f64, theta1: f64, z0: f64, len: f64) -> f64 {
    let f = |th: f64| {
        let u = c * th - z0;
        (radius * radius + u * u).sqrt() - (radius * radius + (len - u) * (len - u)).sqrt()
    };
    (f(theta1) - f(theta0)) / (4.0 * PI * c)
}

/// Reverse a polyline's orientation.
pub fn reversed(c: &[P3]) -> Vec<P3> {
    c.iter().rev().copied().collect()
}
