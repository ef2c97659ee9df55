//! Diffusion maps on a sparse k-nearest-neighbour graph, solved by Lanczos.
//!
//! Kernel: w_ij = exp(-(d_ij / sigma)^2) on the k nearest neighbours of each point
//! within `r_max` (symmetrised by union), plus the self-weight 1. Density
//! normalisation with alpha = 1 (Coifman and Lafon 2006): w~_ij = w_ij / (q_i q_j) with
//! q_i = sum_j w_ij, so the limit operator is the Laplace-Beltrami operator of the
//! point set whatever its sampling density. The Markov matrix P = D~^-1 W~ is similar
//! to the symmetric S = D~^-1/2 W~ D~^-1/2, whose top eigenvector psi_0 = sqrt(d~) is
//! known; the first non-trivial eigenvector is the top eigenvector of S restricted
//! to the complement of psi_0, found by Lanczos with full reorthogonalisation (the
//! gap 1 - lambda_1 of a long tube is tiny, ~ (sigma pi / L)^2, which plain power
//! iteration would need thousands of steps to resolve). Storage is O(n k + n m) for
//! m Lanczos steps; no dense n x n matrix is ever formed.

use crate::error::{Error, Result};
use crate::tangle::P3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::num::NonZero;

/// Symmetric sparse matrix in compressed rows.
#[derive(Debug, Clone)]
pub(crate) struct Csr {
    pub n: usize,
    pub start: Vec<usize>,
    pub col: Vec<usize>,
    pub val: Vec<f64>,
}

impl Csr {
    pub(crate) fn mul(&self, x: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate().take(self.n) {
            let mut s = 0.0;
            for e in self.start[i]..self.start[i + 1] {
                s += self.val[e] * x[self.col[e]];
            }
            *yi = s;
        }
    }

    /// Connected components (by the stored edges), as a component id per row,
    /// numbered in the order of each component's first row.
    pub(crate) fn components(&self) -> (usize, Vec<usize>) {
        let mut sets = crate::util::UnionFind::new(self.n);
        for u in 0..self.n {
            for &v in &self.col[self.start[u]..self.start[u + 1]] {
                sets.union(u, v);
            }
        }
        let (comp, sizes) = sets.labels();
        (sizes.len(), comp)
    }
}

impl Csr {
    /// The graph restricted to `nodes` (re-indexed in the given order).
    pub(crate) fn subgraph(&self, nodes: &[usize]) -> Csr {
        let mut map = vec![usize::MAX; self.n];
        for (k, &i) in nodes.iter().enumerate() {
            map[i] = k;
        }
        let mut start = vec![0usize];
        let (mut col, mut val) = (Vec::new(), Vec::new());
        for &i in nodes {
            for e in self.start[i]..self.start[i + 1] {
                let j = map[self.col[e]];
                if j != usize::MAX {
                    col.push(j);
                    val.push(self.val[e]);
                }
            }
            start.push(col.len());
        }
        Csr {
            n: nodes.len(),
            start,
            col,
            val,
        }
    }
}

/// Coarse-grain a graph into clusters of graph-connected points within `radius` of
/// a seed, and connect two clusters when any of their points are connected.
///
/// Clusters grow by breadth-first search over the graph's own edges, so a cluster
/// never spans a gap the graph does not bridge: the coarse graph keeps the fine
/// graph's topology (its components, and the contacts that were cut) with a graph
/// diameter several times smaller, which is what makes the eigen-solve cheap.
/// Returns (cluster of each point, weighted centroids, total weights, coarse kernel
/// with Gaussian weights of width `sigma` on the cluster centroids).
pub(crate) fn coarsen(
    points: &[P3],
    weights: &[f64],
    graph: &Csr,
    radius: f64,
    sigma: f64,
) -> (Vec<usize>, Vec<P3>, Vec<f64>, Csr) {
    let n = points.len();
    let mut cl = vec![usize::MAX; n];
    let mut nc = 0;
    let mut queue = std::collections::VecDeque::new();
    for s in 0..n {
        if cl[s] != usize::MAX {
            continue;
        }
        cl[s] = nc;
        queue.push_back(s);
        while let Some(u) = queue.pop_front() {
            for e in graph.start[u]..graph.start[u + 1] {
                let v = graph.col[e];
                if cl[v] == usize::MAX && (points[v] - points[s]).norm() <= radius {
                    cl[v] = nc;
                    queue.push_back(v);
                }
            }
        }
        nc += 1;
    }
    let mut cen = vec![P3::zeros(); nc];
    let mut wt = vec![0.0; nc];
    for i in 0..n {
        cen[cl[i]] += points[i] * weights[i];
        wt[cl[i]] += weights[i];
    }
    for c in 0..nc {
        cen[c] /= wt[c];
    }
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for i in 0..n {
        for e in graph.start[i]..graph.start[i + 1] {
            let (a, b) = (cl[i], cl[graph.col[e]]);
            if a != b {
                pairs.push((a, b));
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    let mut start = vec![0usize; nc + 1];
    for &(a, _) in &pairs {
        start[a + 1] += 1;
    }
    for c in 0..nc {
        start[c + 1] += start[c];
    }
    let val = pairs
        .iter()
        .map(|&(a, b)| (-(cen[a] - cen[b]).norm_squared() / (sigma * sigma)).exp())
        .collect();
    let coarse = Csr {
        n: nc,
        start,
        col: pairs.iter().map(|p| p.1).collect(),
        val,
    };
    (cl, cen, wt, coarse)
}

/// Gaussian kernel on the symmetrised k-NN graph, without self-loops.
pub(crate) fn knn_kernel(points: &[P3], k: usize, sigma: f64, r_max: f64) -> Csr {
    let n = points.len();
    let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coords);
    let kq = NonZero::new((k + 1).min(n.max(1))).expect("k + 1 > 0");
    let r2 = r_max * r_max;
    let mut pairs: Vec<(usize, usize, f64)> = Vec::with_capacity(2 * n * k);
    for (i, q) in coords.iter().enumerate() {
        // Every point as near as the k-th neighbour is taken, not just k of them:
        // landmarks of a voxel grid are often equidistant, and which of several tied
        // neighbours a tree returns changes with round-off (a rotated affine, the
        // axes in another order), which changed the graph and with it the fit.
        let dk = tree
            .nearest_n::<SquaredEuclidean>(q, kq)
            .iter()
            .map(|nb| nb.distance)
            .fold(0.0, f64::max);
        let lim = (dk * (1.0 + 1e-9)).min(r2);
        for nb in tree.within_unsorted::<SquaredEuclidean>(q, lim) {
            let j = nb.item as usize;
            if j != i && nb.distance <= lim {
                let w = (-nb.distance / (sigma * sigma)).exp();
                pairs.push((i, j, w));
                pairs.push((j, i, w));
            }
        }
    }
    pairs.sort_by_key(|a| (a.0, a.1));
    pairs.dedup_by(|a, b| a.0 == b.0 && a.1 == b.1);
    let mut start = vec![0usize; n + 1];
    for &(i, _, _) in &pairs {
        start[i + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    Csr {
        n,
        start,
        col: pairs.iter().map(|p| p.1).collect(),
        val: pairs.iter().map(|p| p.2).collect(),
    }
}

/// The first non-trivial diffusion coordinate of a connected kernel graph.
#[derive(Debug, Clone)]
pub(crate) struct DiffusionCoordinate {
    /// phi_1 at every point (right eigenvector of the Markov matrix), unit RMS.
    pub phi: Vec<f64>,
    /// Eigenvalues of the Markov matrix: lambda_1 (the coordinate) and lambda_2 (next).
    pub lambda1: f64,
    pub lambda2: f64,
    pub lanczos_steps: usize,
}

impl DiffusionCoordinate {
    /// (1 - lambda_2) / (1 - lambda_1): 4 for a 1D chain (rates grow as mode^2), about
    /// 1 when lambda_1 is degenerate (a closed loop, a symmetric branch, two pieces).
    pub(crate) fn gap_ratio(&self) -> f64 {
        let a = (1.0 - self.lambda1).max(1e-300);
        (1.0 - self.lambda2) / a
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// Diffusion coordinate of `kernel` (alpha = 1), Lanczos started from `start`
/// (any vector with a component along the answer; a coordinate along the cloud's
/// principal axis is a good one) for at most `max_steps` steps.
pub(crate) fn diffusion_coordinate(
    kernel: &Csr,
    start: &[f64],
    max_steps: usize,
) -> Result<DiffusionCoordinate> {
    let n = kernel.n;
    if n < 4 {
        return Err(Error::Numerical(format!(
            "diffusion map needs at least 4 points, got {n}"
        )));
    }
    // alpha = 1 normalisation, self-weight 1 included.
    let mut q = vec![1.0; n];
    for (i, qi) in q.iter_mut().enumerate() {
        *qi += kernel.val[kernel.start[i]..kernel.start[i + 1]]
            .iter()
            .sum::<f64>();
    }
    let mut wt = kernel.clone();
    let mut self_w = vec![0.0; n];
    let mut d = vec![0.0; n];
    for i in 0..n {
        self_w[i] = 1.0 / (q[i] * q[i]);
        let mut s = self_w[i];
        for e in wt.start[i]..wt.start[i + 1] {
            wt.val[e] /= q[i] * q[wt.col[e]];
            s += wt.val[e];
        }
        d[i] = s;
    }
    let sd: Vec<f64> = d.iter().map(|x| x.sqrt()).collect();
    let mut s_mat = wt;
    let mut s_diag = vec![0.0; n];
    for i in 0..n {
        s_diag[i] = self_w[i] / d[i];
        for e in s_mat.start[i]..s_mat.start[i + 1] {
            s_mat.val[e] /= sd[i] * sd[s_mat.col[e]];
        }
    }
    let apply = |x: &[f64], y: &mut [f64]| {
        s_mat.mul(x, y);
        for i in 0..n {
            y[i] += s_diag[i] * x[i];
        }
    };
    let norm0 = dot(&sd, &sd).sqrt();
    let psi0: Vec<f64> = sd.iter().map(|x| x / norm0).collect();

    let m_max = max_steps.min(n - 1).max(2);
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(m_max);
    let mut v: Vec<f64> = start.iter().zip(&sd).map(|(s, r)| s * r).collect();
    let orth = |w: &mut Vec<f64>, basis: &[Vec<f64>]| {
        for _ in 0..2 {
            let c = dot(w, &psi0);
            axpy(w, -c, &psi0);
            for b in basis {
                let c = dot(w, b);
                axpy(w, -c, b);
            }
        }
    };
    orth(&mut v, &basis);
    let nv = dot(&v, &v).sqrt();
    if !(nv.is_finite() && nv > 1e-12) {
        // Degenerate start: fall back to a deterministic ramp over the indices.
        v = (0..n).map(|i| i as f64 / n as f64 - 0.5).collect();
        orth(&mut v, &basis);
    }
    let nv = dot(&v, &v).sqrt();
    v.iter_mut().for_each(|x| *x /= nv);
    let mut alpha: Vec<f64> = Vec::new();
    let mut beta: Vec<f64> = Vec::new();
    let mut w = vec![0.0; n];
    let mut result: Option<(f64, f64, Vec<f64>)> = None;
    for j in 0..m_max {
        apply(&v, &mut w);
        let a = dot(&w, &v);
        alpha.push(a);
        basis.push(std::mem::take(&mut v));
        let mut r = w.clone();
        orth(&mut r, &basis);
        let b = dot(&r, &r).sqrt();
        let m = alpha.len();
        // Ritz checks on a geometric schedule (8, 12, 16, 24, 32, ...): the dense
        // tridiagonal solve is O(m^3), so checking every few steps would dominate.
        let geometric = {
            let p = m.next_power_of_two();
            m >= 8 && (m == p || 2 * m == p + p / 2)
        };
        let check = m >= 2 && (geometric || j + 1 == m_max || b < 1e-12);
        if check {
            let mut t = nalgebra::DMatrix::<f64>::zeros(m, m);
            for i in 0..m {
                t[(i, i)] = alpha[i];
                if i + 1 < m {
                    t[(i, i + 1)] = beta[i];
                    t[(i + 1, i)] = beta[i];
                }
            }
            let eig = t.symmetric_eigen();
            let mut order: Vec<usize> = (0..m).collect();
            order.sort_by(|&x, &y| eig.eigenvalues[y].total_cmp(&eig.eigenvalues[x]));
            let (i1, i2) = (order[0], order[1]);
            let resid = b * eig.eigenvectors[(m - 1, i1)].abs();
            let resid2 = b * eig.eigenvectors[(m - 1, i2)].abs();
            let gap = (eig.eigenvalues[i1] - eig.eigenvalues[i2]).abs();
            if resid < 1e-10
                || (resid < 1e-2 * gap && resid2 < 1e-2 * (1.0 - eig.eigenvalues[i2]).abs())
                || b < 1e-12
                || j + 1 == m_max
            {
                let mut x = vec![0.0; n];
                for (k, bv) in basis.iter().enumerate() {
                    axpy(&mut x, eig.eigenvectors[(k, i1)], bv);
                }
                result = Some((eig.eigenvalues[i1], eig.eigenvalues[i2], x));
                break;
            }
        }
        beta.push(b);
        v = r.into_iter().map(|x| x / b).collect();
    }
    let (l1, l2, x) =
        result.ok_or_else(|| Error::Numerical("Lanczos produced no Ritz pair".into()))?;
    let mut phi: Vec<f64> = x.iter().zip(&sd).map(|(a, s)| a / s).collect();
    let rms = (dot(&phi, &phi) / n as f64).sqrt();
    if !(rms.is_finite() && rms > 0.0) {
        return Err(Error::Numerical(
            "diffusion coordinate is zero or not finite".into(),
        ));
    }
    phi.iter_mut().for_each(|p| *p /= rms);
    Ok(DiffusionCoordinate {
        phi,
        lambda1: l1,
        lambda2: l2,
        lanczos_steps: basis.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on a helix-free straight chain with uneven sampling density: with
    /// alpha = 1 the coordinate is cos(pi s / L) whatever the density, and the
    /// eigenvalues match a dense eigensolve of the same Markov matrix.
    #[test]
    fn chain_coordinate_is_cosine_and_matches_dense_solve() {
        let n = 120;
        let l = 30.0;
        let pts: Vec<P3> = (0..n)
            .map(|i| {
                let u = i as f64 / (n - 1) as f64;
                // denser near one end (spacing varies by a factor 2.2)
                P3::new(l * (u + 0.6 * u * u) / 1.6, 0.0, 0.0)
            })
            .collect();
        let k = knn_kernel(&pts, 30, 1.5, 10.0);
        let start: Vec<f64> = pts.iter().map(|p| p.x).collect();
        let dc = diffusion_coordinate(&k, &start, 200).unwrap();
        // Dense reference: build P and its eigenvalues.
        let mut wm = nalgebra::DMatrix::<f64>::identity(n, n);
        for i in 0..n {
            for e in k.start[i]..k.start[i + 1] {
                wm[(i, k.col[e])] = k.val[e];
            }
        }
        let q: Vec<f64> = (0..n).map(|i| wm.row(i).sum()).collect();
        for i in 0..n {
            for j in 0..n {
                wm[(i, j)] /= q[i] * q[j];
            }
        }
        let d: Vec<f64> = (0..n).map(|i| wm.row(i).sum()).collect();
        for i in 0..n {
            for j in 0..n {
                wm[(i, j)] /= (d[i] * d[j]).sqrt();
            }
        }
        let mut ev: Vec<f64> = wm.symmetric_eigen().eigenvalues.iter().copied().collect();
        ev.sort_by(|a, b| b.total_cmp(a));
        assert!((ev[0] - 1.0).abs() < 1e-10);
        assert!(
            (dc.lambda1 - ev[1]).abs() < 1e-7,
            "{} vs {}",
            dc.lambda1,
            ev[1]
        );
        assert!(
            (dc.lambda2 - ev[2]).abs() < 1e-6,
            "{} vs {}",
            dc.lambda2,
            ev[2]
        );
        // Monotone along the chain and close to a cosine of arc length.
        let sign = if dc.phi[0] > 0.0 { 1.0 } else { -1.0 };
        let mut worst: f64 = 0.0;
        for (p, f) in pts.iter().zip(&dc.phi) {
            let c = (std::f64::consts::PI * p.x / l).cos() * std::f64::consts::SQRT_2;
            worst = worst.max((sign * f - c).abs());
        }
        assert!(worst < 0.12, "deviation from cosine {worst}");
        assert!(dc.phi.windows(2).all(|w| sign * (w[1] - w[0]) < 0.0));
        assert!(
            dc.gap_ratio() > 3.0 && dc.gap_ratio() < 4.5,
            "{}",
            dc.gap_ratio()
        );
    }

    #[test]
    fn closed_loop_has_nearly_degenerate_gap() {
        let n = 200;
        let pts: Vec<P3> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                // slightly elliptical: an exact circle has an exactly degenerate
                // pair, of which single-vector Lanczos can only ever see one
                P3::new(10.0 * a.cos(), 9.7 * a.sin(), 0.0)
            })
            .collect();
        let k = knn_kernel(&pts, 8, 0.6, 3.0);
        let start: Vec<f64> = pts.iter().map(|p| p.x + 0.3 * p.y).collect();
        let dc = diffusion_coordinate(&k, &start, 200).unwrap();
        assert!(dc.gap_ratio() < 1.3, "{}", dc.gap_ratio());
        let (nc, _) = k.components();
        assert_eq!(nc, 1);
    }
}
