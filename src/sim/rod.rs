//! The rod system: plain arrays of vertex and edge state for all worms.
//!
//! Every worm is a discrete elastic rod (Bergou et al. 2008): vertices x_i with
//! velocities v_i, edges e_j = x_{j+1} - x_j carrying a material angle theta_j and its
//! rate omega_j, measured from a reference director u_j that is carried along by
//! parallel transport in time whenever the edge turns. All worms share flat arrays
//! (vertex `k` of rod `r` is `x[rods[r].v0 + k]`, edge `k` is `theta[rods[r].e0 + k]`),
//! so the force loops are simple slices and a rod's band of the damping matrix is
//! contiguous. The reference twist between neighbouring edges is stored and updated
//! incrementally, which keeps it continuous however far the frames wind.

use crate::tangle::P3;
use serde::{Deserialize, Serialize};

/// Where one worm lives in the flat arrays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rod {
    /// Index of the first vertex.
    pub v0: usize,
    /// Number of vertices (edges = n - 1).
    pub n: usize,
    /// Index of the first edge.
    pub e0: usize,
    /// Worm id in the source tangle.
    pub worm_id: usize,
    /// Local index (0 or n - 1) of the vertex carrying the head force.
    pub head: usize,
}

impl Rod {
    pub(crate) fn vertices(&self) -> std::ops::Range<usize> {
        self.v0..self.v0 + self.n
    }
    pub(crate) fn edges(&self) -> std::ops::Range<usize> {
        self.e0..self.e0 + self.n - 1
    }
}

/// Cut a per-vertex and a per-edge array of the whole system into one slice per rod, so
/// that the rods can be worked on in parallel.
pub(crate) fn split_per_rod<'a, V, E>(
    rods: &[Rod],
    mut verts: &'a mut [V],
    mut edges: &'a mut [E],
) -> (Vec<&'a mut [V]>, Vec<&'a mut [E]>) {
    let mut vs = Vec::with_capacity(rods.len());
    let mut es = Vec::with_capacity(rods.len());
    for rod in rods {
        let (a, b) = std::mem::take(&mut verts).split_at_mut(rod.n);
        vs.push(a);
        verts = b;
        let (c, d) = std::mem::take(&mut edges).split_at_mut(rod.n - 1);
        es.push(c);
        edges = d;
    }
    (vs, es)
}

/// Complete dynamical state plus the rest geometry and masses derived from it.
#[derive(Debug, Clone, PartialEq)]
pub struct RodSystem {
    pub rods: Vec<Rod>,
    /// Vertex positions.
    pub x: Vec<P3>,
    /// Vertex velocities.
    pub v: Vec<P3>,
    /// Material angle of each edge relative to its reference director.
    pub theta: Vec<f64>,
    /// d theta / dt of each edge (the twist rate omega_3 relative to the reference frame).
    pub omega: Vec<f64>,
    /// Reference director of each edge, unit and perpendicular to the edge.
    pub u_ref: Vec<P3>,
    /// Unit tangent each u_ref was last transported to.
    pub t_ref: Vec<P3>,
    /// Reference twist at every vertex (zero at rod ends).
    pub ref_twist: Vec<f64>,
    /// Rest length of every edge.
    pub rest_len: Vec<f64>,
    /// Rest Voronoi length of every vertex (half the adjacent rest edges).
    pub voronoi: Vec<f64>,
    /// Lumped mass rho A (Voronoi length) of every vertex.
    pub mass: Vec<f64>,
    /// Rotational inertia rho I_3 (rest length) of every edge.
    pub edge_inertia: Vec<f64>,
    /// Completed steps.
    pub step: u64,
    /// Simulated time.
    pub time: f64,
}

/// Rotate `u` by the rotation taking unit vector `t1` to unit vector `t2` about their
/// common normal (parallel transport). Antiparallel tangents have no unique transport;
/// they cannot occur between consecutive steps of a stable run, so `u` is then just
/// re-projected.
pub(crate) fn parallel_transport(u: &P3, t1: &P3, t2: &P3) -> P3 {
    let b = t1.cross(t2);
    let c = t1.dot(t2);
    if c <= -1.0 + 1e-12 {
        return orthonormalize(u, t2);
    }
    let out = u + b.cross(u) + (b * b.dot(u) - u * b.norm_squared()) / (1.0 + c);
    orthonormalize(&out, t2)
}

/// Parallel transport without re-normalisation (for angles only; exact up to rounding
/// for unit tangents and a director perpendicular to `t1`).
#[inline]
fn transport_raw(u: &P3, t1: &P3, t2: &P3) -> P3 {
    let b = t1.cross(t2);
    let c = t1.dot(t2);
    if c <= -1.0 + 1e-12 {
        return orthonormalize(u, t2);
    }
    u + b.cross(u) + (b * b.dot(u) - u * b.norm_squared()) / (1.0 + c)
}

/// Component of `u` perpendicular to unit `t`, normalised (any perpendicular if
/// degenerate).
pub(crate) fn orthonormalize(u: &P3, t: &P3) -> P3 {
    let w = u - t * t.dot(u);
    let n = w.norm();
    if n > 1e-12 {
        w / n
    } else {
        any_perpendicular(t)
    }
}

/// A unit vector perpendicular to unit `t`.
pub(crate) fn any_perpendicular(t: &P3) -> P3 {
    let a = if t.x.abs() < 0.9 { P3::x() } else { P3::y() };
    let w = a - t * t.dot(&a);
    w / w.norm()
}

/// Signed angle from `a` to `b` about unit axis `t` (both perpendicular to `t`).
pub(crate) fn signed_angle(a: &P3, b: &P3, t: &P3) -> f64 {
    a.cross(b).dot(t).atan2(a.dot(b))
}

impl RodSystem {
    /// Rods at rest in the given shapes: the given geometry is the stress-free length
    /// of each edge (worms are naturally straight, so curvature costs energy but stretch
    /// does not), zero velocity, zero material angle.
    pub fn from_polylines(worms: &[(usize, Vec<P3>)], rho: f64, area: f64, i3: f64) -> Self {
        let mut rods = Vec::with_capacity(worms.len());
        let mut x = Vec::new();
        let mut rest_len = Vec::new();
        let mut voronoi = Vec::new();
        let mut u_ref = Vec::new();
        let mut t_ref = Vec::new();
        for (id, pts) in worms {
            let n = pts.len();
            let v0 = x.len();
            let e0 = rest_len.len();
            x.extend_from_slice(pts);
            let mut prev_u: Option<(P3, P3)> = None;
            for k in 0..n - 1 {
                let e = pts[k + 1] - pts[k];
                rest_len.push(e.norm());
                let t = e / e.norm();
                // Space-parallel-transported reference frame: zero reference twist at start.
                let u = match prev_u {
                    None => any_perpendicular(&t),
                    Some((pu, pt)) => parallel_transport(&pu, &pt, &t),
                };
                prev_u = Some((u, t));
                u_ref.push(u);
                t_ref.push(t);
            }
            for k in 0..n {
                let left = if k > 0 { rest_len[e0 + k - 1] } else { 0.0 };
                let right = if k + 1 < n { rest_len[e0 + k] } else { 0.0 };
                voronoi.push(0.5 * (left + right));
            }
            rods.push(Rod {
                v0,
                n,
                e0,
                worm_id: *id,
                head: n - 1,
            });
        }
        let nv = x.len();
        let ne = rest_len.len();
        let mass = voronoi.iter().map(|l| rho * area * l).collect();
        let edge_inertia = rest_len.iter().map(|l| rho * i3 * l).collect();
        let mut sys = RodSystem {
            rods,
            v: vec![P3::zeros(); nv],
            x,
            theta: vec![0.0; ne],
            omega: vec![0.0; ne],
            u_ref,
            t_ref,
            ref_twist: vec![0.0; nv],
            rest_len,
            voronoi,
            mass,
            edge_inertia,
            step: 0,
            time: 0.0,
        };
        sys.update_frames();
        sys
    }

    /// Rods at rest with the masses and inertias of `p` (see [`Self::from_polylines`]).
    pub fn with_params(worms: &[(usize, Vec<P3>)], p: &super::params::Params) -> Self {
        Self::from_polylines(worms, p.rho, p.area(), p.inertia_j())
    }

    pub fn n_vertices(&self) -> usize {
        self.x.len()
    }
    pub(crate) fn n_edges(&self) -> usize {
        self.rest_len.len()
    }

    /// Carry every reference director to its edge's current tangent (parallel
    /// transport in time) and update the reference twist continuously: the new value
    /// is the branch of the angle nearest the old one.
    pub fn update_frames(&mut self) {
        for rod in &self.rods {
            for k in 0..rod.n - 1 {
                let e = rod.e0 + k;
                let i = rod.v0 + k;
                let d = self.x[i + 1] - self.x[i];
                let t = d / d.norm();
                self.u_ref[e] = parallel_transport(&self.u_ref[e], &self.t_ref[e], &t);
                self.t_ref[e] = t;
            }
            for k in 1..rod.n - 1 {
                let e = rod.e0 + k;
                let moved = transport_raw(&self.u_ref[e - 1], &self.t_ref[e - 1], &self.t_ref[e]);
                let a = signed_angle(&moved, &self.u_ref[e], &self.t_ref[e]);
                let old = self.ref_twist[rod.v0 + k];
                let tau = std::f64::consts::TAU;
                self.ref_twist[rod.v0 + k] = a + tau * ((old - a) / tau).round();
            }
        }
    }

    /// Vertex index -> rod index, for rods laid out in order.
    pub fn rod_of_vertex(&self) -> Vec<u32> {
        let mut out = vec![0u32; self.n_vertices()];
        for (r, rod) in self.rods.iter().enumerate() {
            out[rod.vertices()].fill(r as u32);
        }
        out
    }

    /// Kinetic energy of translation and twist.
    pub(crate) fn kinetic_energy(&self) -> f64 {
        let t: f64 = self
            .v
            .iter()
            .zip(&self.mass)
            .map(|(v, m)| 0.5 * m * v.norm_squared())
            .sum();
        let r: f64 = self
            .omega
            .iter()
            .zip(&self.edge_inertia)
            .map(|(w, i)| 0.5 * i * w * w)
            .sum();
        t + r
    }

    /// Worm centrelines of the current state, in rod order.
    pub(crate) fn polylines(&self) -> Vec<(usize, Vec<P3>)> {
        self.rods
            .iter()
            .map(|r| (r.worm_id, self.x[r.vertices()].to_vec()))
            .collect()
    }

    /// Twist density m_i / l_i at every interior vertex of rod `r`.
    pub fn twist_density(&self, r: usize) -> Vec<f64> {
        let rod = &self.rods[r];
        (1..rod.n - 1)
            .map(|k| {
                let e = rod.e0 + k;
                (self.theta[e] - self.theta[e - 1] + self.ref_twist[rod.v0 + k])
                    / self.voronoi[rod.v0 + k]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transport_keeps_director_perpendicular_and_unit() {
        let t1 = P3::new(1.0, 0.2, -0.3).normalize();
        let t2 = P3::new(0.1, 1.0, 0.4).normalize();
        let u = any_perpendicular(&t1);
        let w = parallel_transport(&u, &t1, &t2);
        assert!(w.dot(&t2).abs() < 1e-12);
        assert!((w.norm() - 1.0).abs() < 1e-12);
        // Transport back returns the original director.
        let back = parallel_transport(&w, &t2, &t1);
        assert!((back - u).norm() < 1e-12);
        // A vector along the common normal does not move.
        let b = t1.cross(&t2).normalize();
        assert!((parallel_transport(&b, &t1, &t2) - b).norm() < 1e-12);
    }
}
