//! Implicit dissipation: skin drag gamma A v, internal viscosity -eta A v'', their
//! twist analogues, and contact friction, in one backward-Euler velocity solve.
//!
//! The drag and viscous terms of one rod form a symmetric tridiagonal matrix (the
//! viscous term is eta A times the rod's graph Laplacian of velocities divided by rest
//! link lengths, which makes the viscous force vanish at the free ends as the boundary
//! conditions F_tot(0) = F_tot(L) = 0 require). Friction couples different worms (a
//! positive semi-definite matrix C: the graph Laplacian of the vertex pairs, or the
//! rank-one link-pair terms, see [`super::contact`]), so it is split: its Gershgorin
//! diagonal bound D (per vertex, the sum of |entries| of its row) is taken implicitly
//! and the rest explicitly,
//!   (M + dt (C_rod + D)) v' = M v + dt (f_fric(v) + D v).
//! Because 0 <= C_fric <= 2 D, every mode's amplification factor lies in (-1, 1]:
//! the split is unconditionally stable however many contacts a vertex has, and modes
//! friction does not act on are untouched. Each rod's system is then solved by the
//! Thomas algorithm in O(n) (the authors solve a dense system, O(N^3)).

use super::contact::{FrictionPair, VertexFrictionPair};
use super::params::{FrictionPairs, Params};
use super::rod::{split_per_rod, Rod, RodSystem};
use crate::tangle::P3;
use rayon::prelude::*;

/// Solve a symmetric tridiagonal system in place: `diag` (n), `off` (n - 1, coupling
/// i and i + 1), right-hand side `rhs` (overwritten by the solution). `work` needs n.
pub(crate) fn thomas<T>(diag: &[f64], off: &[f64], rhs: &mut [T], work: &mut [f64])
where
    T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Sub<Output = T>,
{
    let n = diag.len();
    if n == 0 {
        return;
    }
    // Forward sweep: work holds the modified super-diagonal c'.
    let mut b = diag[0];
    if n > 1 {
        work[0] = off[0] / b;
    }
    rhs[0] = rhs[0] * (1.0 / b);
    for i in 1..n {
        b = diag[i] - off[i - 1] * work[i - 1];
        if i < n - 1 {
            work[i] = off[i] / b;
        }
        rhs[i] = (rhs[i] - rhs[i - 1] * off[i - 1]) * (1.0 / b);
    }
    for i in (0..n - 1).rev() {
        rhs[i] = rhs[i] - rhs[i + 1] * work[i];
    }
}

/// Scratch buffers reused between steps.
#[derive(Debug, Default, Clone)]
pub struct DampingScratch {
    d_fric: Vec<f64>,
    f_fric: Vec<P3>,
    buf: Vec<f64>,
}

#[allow(clippy::too_many_arguments)]
fn solve_rod_translation(
    buf: &mut Vec<f64>,
    rod: &Rod,
    sys_mass: &[f64],
    voronoi: &[f64],
    rest_len: &[f64],
    d_fric: &[f64],
    gamma_a: f64,
    eta_a: f64,
    dt: f64,
    v: &mut [P3],
) {
    let n = rod.n;
    buf.clear();
    buf.resize(3 * n, 0.0);
    let (diag, rest) = buf.split_at_mut(n);
    let (off, work) = rest.split_at_mut(n);
    for (k, d) in diag.iter_mut().enumerate() {
        let i = rod.v0 + k;
        *d = sys_mass[i] + dt * (gamma_a * voronoi[i] + d_fric[i]);
    }
    for k in 0..n - 1 {
        let c = dt * eta_a / rest_len[rod.e0 + k];
        diag[k] += c;
        diag[k + 1] += c;
        off[k] = -c;
    }
    thomas(diag, &off[..n - 1], v, work);
}

#[allow(clippy::too_many_arguments)]
fn solve_rod_twist(
    buf: &mut Vec<f64>,
    rod: &Rod,
    inertia: &[f64],
    rest_len: &[f64],
    voronoi: &[f64],
    gamma_i: f64,
    eta_i: f64,
    dt: f64,
    w: &mut [f64],
) {
    let ne = rod.n - 1;
    buf.clear();
    buf.resize(3 * ne, 0.0);
    let (diag, rest) = buf.split_at_mut(ne);
    let (off, work) = rest.split_at_mut(ne);
    for k in 0..ne {
        let e = rod.e0 + k;
        diag[k] = inertia[e] + dt * gamma_i * rest_len[e];
        w[k] *= inertia[e];
    }
    for k in 0..ne.saturating_sub(1) {
        let c = dt * eta_i / voronoi[rod.v0 + k + 1];
        diag[k] += c;
        diag[k + 1] += c;
        off[k] = -c;
    }
    thomas(diag, &off[..ne - 1], w, work);
}

/// The translational friction force at the current velocities, f = -C v, into `f`
/// (one entry per vertex), and the Gershgorin bound D of C (the sum of |entries| of
/// each row) into `d`; both are cleared first. Links (`friction_pairs = "links"`): a
/// pair with coefficient c acts with c (v_mid,i - v_mid,j) on link i, half on each of
/// its vertices. Vertices (`"vertices"`): a graph Laplacian, -w (v_a - v_b) on a and
/// the opposite on b. Pairs are summed in the order given (sorted), so the result is
/// deterministic.
pub fn friction_forces(
    sys: &RodSystem,
    p: &Params,
    fric: &[FrictionPair],
    vfric: &[VertexFrictionPair],
    f: &mut Vec<P3>,
    d: &mut Vec<f64>,
) {
    let nv = sys.n_vertices();
    d.clear();
    d.resize(nv, 0.0);
    f.clear();
    f.resize(nv, P3::zeros());
    match p.friction_pairs {
        FrictionPairs::Links => {
            for fp in fric {
                let (a, c) = (fp.a, fp.c);
                let dv = 0.5 * (sys.v[a] + sys.v[a + 1] - sys.v[c] - sys.v[c + 1]);
                let g = dv * (0.5 * fp.coef);
                f[a] -= g;
                f[a + 1] -= g;
                f[c] += g;
                f[c + 1] += g;
                for v in [a, a + 1, c, c + 1] {
                    d[v] += fp.coef;
                }
            }
        }
        FrictionPairs::Vertices => {
            // The row of a has |entries| w (diagonal) + w (off-diagonal).
            for fp in vfric {
                let g = (sys.v[fp.a] - sys.v[fp.b]) * fp.coef;
                f[fp.a] -= g;
                f[fp.b] += g;
                d[fp.a] += 2.0 * fp.coef;
                d[fp.b] += 2.0 * fp.coef;
            }
        }
    }
}

/// Apply drag, internal viscosity and friction implicitly over one step `dt`. The
/// translational friction comes from the touching link pairs `fric` under
/// `friction_pairs = "links"` and from the vertex pairs `vfric` under `"vertices"`
/// (the other slice is ignored).
pub fn apply(
    sys: &mut RodSystem,
    p: &Params,
    fric: &[FrictionPair],
    vfric: &[VertexFrictionPair],
    dt: f64,
    s: &mut DampingScratch,
) {
    let nv = sys.n_vertices();
    let gamma_a = p.gamma_d * p.area();
    let eta_a = p.eta * p.area();
    let gamma_i = p.gamma_d * p.inertia_j();
    let eta_i = p.eta * p.inertia_j();
    friction_forces(sys, p, fric, vfric, &mut s.f_fric, &mut s.d_fric);
    // Right-hand side M v + dt (f_fric + D v).
    for i in 0..nv {
        sys.v[i] = sys.v[i] * sys.mass[i] + (s.f_fric[i] + sys.v[i] * s.d_fric[i]) * dt;
    }
    let RodSystem {
        rods,
        v,
        omega,
        mass,
        voronoi,
        rest_len,
        edge_inertia,
        ..
    } = sys;
    let (mut vs, mut ws) = split_per_rod(rods, v, omega);
    let d_fric = &s.d_fric;
    let work = |buf: &mut Vec<f64>, ((rod, vv), ww): ((&Rod, &mut &mut [P3]), &mut &mut [f64])| {
        solve_rod_translation(
            buf, rod, mass, voronoi, rest_len, d_fric, gamma_a, eta_a, dt, vv,
        );
        solve_rod_twist(
            buf,
            rod,
            edge_inertia,
            rest_len,
            voronoi,
            gamma_i,
            eta_i,
            dt,
            ww,
        );
    };
    if nv >= 4096 {
        rods.par_iter()
            .zip(vs.par_iter_mut())
            .zip(ws.par_iter_mut())
            .for_each_init(Vec::new, work);
    } else {
        let mut buf = std::mem::take(&mut s.buf);
        rods.iter()
            .zip(vs.iter_mut())
            .zip(ws.iter_mut())
            .for_each(|item| work(&mut buf, item));
        s.buf = buf;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thomas_solves_a_tridiagonal_system() {
        let diag = [4.0, 5.0, 6.0, 7.0];
        let off = [-1.0, -2.0, -0.5];
        let x = [1.0, -2.0, 3.0, 0.5];
        let mut rhs = [0.0; 4];
        for i in 0..4 {
            rhs[i] = diag[i] * x[i];
            if i > 0 {
                rhs[i] += off[i - 1] * x[i - 1];
            }
            if i < 3 {
                rhs[i] += off[i] * x[i + 1];
            }
        }
        let mut work = [0.0; 4];
        thomas(&diag, &off, &mut rhs, &mut work);
        for i in 0..4 {
            assert!((rhs[i] - x[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn drag_alone_decays_a_uniform_velocity_as_backward_euler() {
        let pts: Vec<P3> = (0..6).map(|i| P3::new(i as f64 * 0.6, 0.0, 1.0)).collect();
        let p = Params::tangling();
        let mut sys = RodSystem::from_polylines(&[(0, pts)], p.rho, p.area(), p.inertia_j());
        for v in sys.v.iter_mut() {
            *v = P3::new(1.0, -2.0, 0.5);
        }
        let dt = 1e-3;
        let mut s = DampingScratch::default();
        apply(&mut sys, &p, &[], &[], dt, &mut s);
        // Uniform motion: the viscous Laplacian vanishes, drag gives v / (1 + dt gamma / rho).
        let factor = 1.0 / (1.0 + dt * p.gamma_d / p.rho);
        for v in &sys.v {
            assert!((v - P3::new(1.0, -2.0, 0.5) * factor).norm() < 1e-12);
        }
    }
}
