//! The voxelizer's rule run forwards: which voxels a tube about a curve occupies,
//! and a path through a label found by it.
//!
//! # Why
//!
//! Where two passes of a worm touch across a coarse axis (0.2 h of background between
//! them, slices h thick) the label's voxels merge into one solid in 3-D, the core of
//! [`super::centreline`] does not separate them, and its fit zigzags through the
//! solid (BENCHMARKS.md, "Passes merged in the volume"). The slices still see the
//! passes apart: they are stacked across the slices, not side by side in them. The
//! forward model says which path the voxels support: a voxel is the worm's iff its
//! centre lies within R of the centreline (and not beyond a blunt end), and a curve
//! that mispredicts fewer of the label's voxels, inside and out, explains them
//! better whatever its shape. Measured at h x h/3 x h/3 with R = h: the true
//! centreline of worm 4 of 21_worms_tangled_IC mispredicts 0 of its 2278 voxels,
//! the zigzag 0.57 of them; the touching coil 0.04 against 0.39.
//!
//! # What
//!
//! [`refine_merged`] lifts axis points out of each slice (the ridge of the slice's
//! own distance transform; its depth gives the axis' height off the slice up to a
//! sign, [`lift_ridges`]), keeps those the next slice confirms ([`supported`]),
//! orders them into a curve ([`order_points`]) and moves that curve, and the
//! radius, to predict the voxels ([`fit_tube`]); the curve that mispredicts fewest
//! wins if it beats the zigzag. Only labels the fit flags as merged (rms ratio over
//! 1.1 on an anisotropic grid) come here, so every other label's curve is untouched.
//!
//! # Is the path right? The forward check
//!
//! A refit that beats the zigzag is not thereby right: on held-out coils 8 of 14
//! accepted refits were 0.16-0.39 h off at rms ratios the right ones nearly share
//! (BENCHMARKS.md, "Held-out shapes"). Every anisotropic label's final curve is
//! therefore checked against the voxels window by window ([`misfit_windows`], about
//! 4 R each, at the radius that fits best, [`best_radius`]): a window that
//! mispredicts more voxels than a clean straight tube of that radius, at that
//! orientation to the coarse axis and on the same voxel frame, mispredicts with
//! its axis moved by the floor's 0.2 R ([`clean_tube_misfit`], simulated, 16 lattice
//! phases x 8 directions; 0.25 of the label's voxels on the grids measured, the
//! discs' symmetric difference) says the path is off by more than the floor there.
//! The threshold is the voxel geometry's, chosen before the held-out runs were
//! scored. It cannot see a wrong path the forward model explains as well as the
//! right one (a wiggle inside a merged solid), and it flags some right worms whose
//! error is near the floor; the numbers are in BENCHMARKS.md. Agreement among the
//! lift radii was measured and does not separate: right refits' starts also end
//! 0.4-0.6 R apart, so it is reported ([`RefitTry::distance_to_chosen`]), not used.

use super::centreline::{Grid, Projector};
use super::nifti::VoxelHash;
use crate::geometry::curve::polyline_length;
use crate::tangle::P3;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// The voxels a forward model is scored on: the label's own (inside) and the
/// background near them (outside), world centres and grid indices.
pub struct Candidates {
    pub pts: Vec<P3>,
    pub inside: Vec<bool>,
    pub index: Vec<[i64; 3]>,
}

/// The label's voxels and every voxel not in it whose centre is within `pad` (world
/// units) of one of them, per axis in index steps (an ellipsoid in index space on an
/// oblique grid; generous enough, since a tube of radius R about a curve inside the
/// label reaches at most R past it). Sorted by index, so that sums over them do not
/// depend on a hash order.
pub fn candidates(voxels: &[[u32; 3]], grid: &Grid, pad: f64) -> Candidates {
    let sp = grid.spacing();
    let set: HashSet<[u32; 3], VoxelHash> = voxels.iter().copied().collect();
    let reach = sp.map(|s| (pad / s).floor() as i64);
    let mut offsets = Vec::new();
    for a in -reach[0]..=reach[0] {
        for b in -reach[1]..=reach[1] {
            for c in -reach[2]..=reach[2] {
                let d2 = (a as f64 * sp[0]).powi(2)
                    + (b as f64 * sp[1]).powi(2)
                    + (c as f64 * sp[2]).powi(2);
                if d2 <= pad * pad && (a, b, c) != (0, 0, 0) {
                    offsets.push([a, b, c]);
                }
            }
        }
    }
    let mut out: HashSet<[i64; 3], VoxelHash> = HashSet::default();
    for v in voxels {
        let vi = [v[0] as i64, v[1] as i64, v[2] as i64];
        for o in &offsets {
            let n = [vi[0] + o[0], vi[1] + o[1], vi[2] + o[2]];
            let in_set = n.iter().all(|&c| c >= 0 && c <= u32::MAX as i64)
                && set.contains(&[n[0] as u32, n[1] as u32, n[2] as u32]);
            if !in_set {
                out.insert(n);
            }
        }
    }
    let mut all: Vec<([i64; 3], bool)> = voxels
        .iter()
        .map(|v| ([v[0] as i64, v[1] as i64, v[2] as i64], true))
        .chain(out.into_iter().map(|n| (n, false)))
        .collect();
    all.sort_unstable();
    Candidates {
        pts: all
            .iter()
            .map(|(n, _)| grid.world(n[0] as f64, n[1] as f64, n[2] as f64))
            .collect(),
        inside: all.iter().map(|x| x.1).collect(),
        index: all.iter().map(|x| x.0).collect(),
    }
}

/// Mispredictions of the tube of radius `r` about a curve: label voxels it leaves
/// out, and background voxels it takes in, with the number of label voxels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Misfit {
    pub missed: usize,
    pub extra: usize,
    pub n_inside: usize,
}

impl Misfit {
    /// (missed + extra) / label voxels: 0 for the curve the voxels were drawn from.
    pub fn fraction(&self) -> f64 {
        (self.missed + self.extra) as f64 / self.n_inside.max(1) as f64
    }
}

/// Whether each candidate lies in the tube of radius `r` about `curve` by the
/// voxelizer's rule: centre within `r` of the curve, not beyond a blunt end.
pub fn predicted(curve: &[P3], c: &Candidates, r: f64) -> Vec<bool> {
    if curve.len() < 2 || polyline_length(curve) <= 0.0 {
        return vec![false; c.pts.len()];
    }
    let proj = Projector::new(curve, 0.05 * r);
    let total = *proj.cum.last().expect("nonempty");
    c.pts
        .iter()
        .map(|p| {
            let (s, d) = proj.project(p);
            d <= r && (0.0..=total).contains(&s)
        })
        .collect()
}

/// See [`Misfit`]: the forward model of `curve` at radius `r` against the label.
pub fn misfit(curve: &[P3], c: &Candidates, r: f64) -> Misfit {
    let pred = predicted(curve, c, r);
    let mut m = Misfit {
        missed: 0,
        extra: 0,
        n_inside: 0,
    };
    for (&p, &i) in pred.iter().zip(&c.inside) {
        m.n_inside += i as usize;
        match (i, p) {
            (true, false) => m.missed += 1,
            (false, true) => m.extra += 1,
            _ => {}
        }
    }
    m
}

/// Nearest point of a polyline to many points: a k-d tree of samples, then the
/// segments next to the nearest sample.
struct Nearest {
    tree: kiddo::ImmutableKdTree<f64, 3>,
    seg: Vec<usize>,
}

impl Nearest {
    fn new(line: &[P3], ds: f64) -> Nearest {
        let mut samples = Vec::new();
        let mut seg = Vec::new();
        for (s, w) in line.windows(2).enumerate() {
            let n = (((w[1] - w[0]).norm() / ds).ceil() as usize).max(1);
            for i in 0..=n {
                let p = w[0] + (w[1] - w[0]) * (i as f64 / n as f64);
                samples.push([p.x, p.y, p.z]);
                seg.push(s);
            }
        }
        Nearest {
            tree: kiddo::ImmutableKdTree::new_from_slice(&samples),
            seg,
        }
    }

    /// (segment, unclamped fraction along it, distance to the clamped foot).
    fn query(&self, line: &[P3], p: &P3) -> (usize, f64, f64) {
        let nb = self
            .tree
            .nearest_one::<kiddo::SquaredEuclidean>(&[p.x, p.y, p.z]);
        let s0 = self.seg[nb.item as usize];
        let nseg = line.len() - 1;
        let (lo, hi) = (s0.saturating_sub(2), (s0 + 2).min(nseg - 1));
        let mut best = (0, 0.0, f64::INFINITY);
        for s in lo..=hi {
            let (a, b) = (line[s], line[s + 1]);
            let ab = b - a;
            let l2 = ab.norm_squared().max(1e-300);
            let raw = (p - a).dot(&ab) / l2;
            let d = (p - (a + ab * raw.clamp(0.0, 1.0))).norm();
            if d < best.2 {
                best = (s, raw, d);
            }
        }
        best
    }
}

/// A curve and radius fitted to the forward model, with its misfit.
#[derive(Debug, Clone)]
pub struct TubeFit {
    pub curve: Vec<P3>,
    pub radius: f64,
    pub misfit: Misfit,
}

/// Move `init` (and the radius, from `r0`) to where the tube about it predicts the
/// label's voxels (`c`): every label voxel within R, every other voxel beyond R
/// unless past a blunt end. The score is the squared violation (a soft hinge, so
/// that a step can see how far a voxel is from being right); each point moves by
/// the mean violation of the voxels whose foot lies next to it, which keeps steps a
/// fraction of a voxel whatever the point's share of voxels. Two priors keep the
/// polyline a worm: bending (a bi-Laplacian step) and the segment lengths pulled to
/// the length a tube of radius R with this volume has, V / (pi R^2), which is what
/// the merged solid still gives when the path through it is in doubt.
/// `voxel_volume` is the volume of one voxel; `spacing` the point spacing.
pub fn fit_tube(
    init: &[P3],
    c: &Candidates,
    r0: f64,
    voxel_volume: f64,
    spacing: f64,
    iterations: usize,
) -> TubeFit {
    let n_in = c.inside.iter().filter(|&&i| i).count();
    let vol = n_in as f64 * voxel_volume;
    let mut r = r0;
    let l0 = polyline_length(init);
    let n = ((l0 / spacing).round() as usize).max(4);
    let mut x = super::centreline::resample(init, l0 / n as f64);
    let np = x.len();
    for _ in 0..iterations {
        let near = Nearest::new(&x, 0.1 * r);
        let mut num = vec![P3::zeros(); np];
        let mut den = vec![0.0; np];
        let (mut r_num, mut r_den) = (0.0, 0.0);
        for (p, &inside) in c.pts.iter().zip(&c.inside) {
            let (s, raw, d) = near.query(&x, p);
            let past_end = (s == 0 && raw < 0.0) || (s + 2 == np && raw > 1.0);
            let t = raw.clamp(0.0, 1.0);
            let foot = x[s] + (x[s + 1] - x[s]) * t;
            if d > 1.5 * r && !inside {
                continue;
            }
            let dir = if d > 0.0 { (p - foot) / d } else { P3::zeros() };
            let delta = if inside && d > r {
                r_num += d - r;
                dir * (d - r)
            } else if !inside && d < r && !past_end {
                r_num -= r - d;
                -dir * (r - d)
            } else {
                P3::zeros()
            };
            r_den += 1.0;
            num[s] += delta * (1.0 - t);
            den[s] += 1.0 - t;
            num[s + 1] += delta * t;
            den[s + 1] += t;
        }
        for k in 0..np {
            if den[k] > 0.0 {
                x[k] += num[k] * (0.7 / den[k]);
            }
        }
        if r_den > 0.0 {
            r = (r + 0.5 * r_num / r_den).clamp(0.75 * r0, 1.4 * r0);
        }
        // Bending: a bi-Laplacian step (stable below 1/16), the ends free.
        let mut b = vec![P3::zeros(); np];
        for k in 2..np.saturating_sub(2) {
            b[k] = x[k - 2] - x[k - 1] * 4.0 + x[k] * 6.0 - x[k + 1] * 4.0 + x[k + 2];
        }
        for k in 0..np {
            x[k] -= b[k] * 0.03;
        }
        // Length: each segment pulled to the length a tube of radius r with this
        // volume has, shared out evenly.
        let ell = vol / (std::f64::consts::PI * r * r) / (np - 1) as f64;
        for k in 0..np - 1 {
            let u = x[k + 1] - x[k];
            let l = u.norm();
            if l > 0.0 {
                let corr = u * (0.25 * (l - ell) / l);
                x[k] += corr;
                x[k + 1] -= corr;
            }
        }
    }
    let misfit = misfit(&x, c, r);
    TubeFit {
        curve: x,
        radius: r,
        misfit,
    }
}

/// The grid's coarse index axis (the first of the largest spacing).
pub(crate) fn coarse_axis(grid: &Grid) -> usize {
    let sp = grid.spacing();
    (0..3).fold(0, |b, a| if sp[a] > sp[b] { a } else { b })
}

/// Axis points lifted out of the slices of a coarse grid. Within one slice (a plane
/// of fine voxels) a tube of radius `r` whose axis passes at height dz off the
/// plane leaves a band of half-width sqrt(r^2 - dz^2) about the axis' shadow, so
/// each ridge voxel of the slice's own distance transform (deepest among its
/// in-slice neighbours, half-width w = depth less half a fine voxel) puts the axis
/// at dz = +-sqrt(r^2 - w^2) above or below it. Both are returned, with the slice
/// index; where passes merge in 3-D the slices still see them apart (they are
/// stacked across the slices, not side by side in them), and the right sign of
/// each pair lands on a curve that the neighbouring slices confirm while the wrong
/// one lands on a mirror image that differs from slice to slice ([`supported`]).
pub fn lift_ridges(voxels: &[[u32; 3]], grid: &Grid, r: f64) -> (Vec<(P3, i64)>, Vec<P3>) {
    let sp = grid.spacing();
    let c = coarse_axis(grid);
    let (f1, f2) = ((c + 1) % 3, (c + 2) % 3);
    let a_min = sp[f1].min(sp[f2]);
    let set: HashSet<[u32; 3], VoxelHash> = voxels.iter().copied().collect();
    let col = |k: usize| {
        let a = &grid.affine;
        P3::new(a[(0, k)], a[(1, k)], a[(2, k)])
    };
    let normal = col(f1).cross(&col(f2)).normalize();
    // In-slice offsets by world distance, up to 1.5 r.
    let reach = [f1, f2].map(|a| (1.5 * r / sp[a]).ceil() as i64);
    let mut offs: Vec<(f64, i64, i64)> = Vec::new();
    for a in -reach[0]..=reach[0] {
        for b in -reach[1]..=reach[1] {
            if (a, b) != (0, 0) {
                offs.push(((col(f1) * a as f64 + col(f2) * b as f64).norm(), a, b));
            }
        }
    }
    offs.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    let at = |v: &[u32; 3], a: i64, b: i64| -> Option<[u32; 3]> {
        let mut n = [v[0] as i64, v[1] as i64, v[2] as i64];
        n[f1] += a;
        n[f2] += b;
        n.iter()
            .all(|&x| x >= 0 && x <= u32::MAX as i64)
            .then(|| [n[0] as u32, n[1] as u32, n[2] as u32])
    };
    let depth_of = |v: &[u32; 3]| -> f64 {
        for &(d, a, b) in &offs {
            if !at(v, a, b).is_some_and(|n| set.contains(&n)) {
                return d;
            }
        }
        offs.last().map_or(0.0, |o| o.0)
    };
    let mut sorted = voxels.to_vec();
    sorted.sort_unstable();
    let depth: std::collections::HashMap<[u32; 3], f64> =
        sorted.iter().map(|v| (*v, depth_of(v))).collect();
    let (mut out, mut centres) = (Vec::new(), Vec::new());
    for v in &sorted {
        let d = depth[v];
        let ridge = [
            (-1, -1),
            (-1, 0),
            (-1, 1),
            (0, -1),
            (0, 1),
            (1, -1),
            (1, 0),
            (1, 1),
        ]
        .iter()
        .all(|&(a, b)| {
            at(v, a, b)
                .and_then(|n| depth.get(&n))
                .map_or(true, |&e| e <= d)
        });
        if !ridge {
            continue;
        }
        let w = (d - 0.5 * a_min).max(0.0);
        let dz = (r * r - w * w).max(0.0).sqrt();
        let p = grid.world(v[0] as f64, v[1] as f64, v[2] as f64);
        out.push((p + normal * dz, v[c] as i64));
        centres.push(p);
        if dz > 0.0 {
            out.push((p - normal * dz, v[c] as i64));
            centres.push(p);
        }
    }
    (out, centres)
}

/// The lifted points ([`lift_ridges`]) that a lifted point of another slice lies
/// within `rho` of: the right sign of a pair is seen again by the next slice, the
/// mirror image mostly not. Points lifted by less than `rho` (a pass crossing the
/// slice steeply, whose ridge is as deep as the tube: both signs agree) are kept
/// as they are, since a steep pass is seen by one slice only.
pub fn supported(lifted: &[(P3, i64)], rho: f64, slice_points: &[P3]) -> Vec<P3> {
    let pts: Vec<[f64; 3]> = lifted.iter().map(|(p, _)| [p.x, p.y, p.z]).collect();
    if pts.is_empty() {
        return Vec::new();
    }
    let tree: kiddo::ImmutableKdTree<f64, 3> = kiddo::ImmutableKdTree::new_from_slice(&pts);
    lifted
        .iter()
        .zip(slice_points)
        .filter(|((p, s), q)| {
            (p - *q).norm() < rho
                || tree
                    .within_unsorted::<kiddo::SquaredEuclidean>(&[p.x, p.y, p.z], rho * rho)
                    .iter()
                    .any(|nb| lifted[nb.item as usize].1 != *s)
        })
        .map(|((p, _), _)| *p)
        .collect()
}

/// A polyline through a cloud of axis points: each 26-connected-like piece of the
/// k-NN graph (reach `reach`) ordered by its diffusion coordinate, the pieces
/// chained by nearest ends within `join`, then a running mean over 7 points.
/// `None` when no piece has 4 points.
pub fn order_points(pts: &[P3], reach: f64, join: f64) -> Option<Vec<P3>> {
    use super::diffmap::{diffusion_coordinate, knn_kernel};
    if pts.len() < 4 {
        return None;
    }
    let g = knn_kernel(pts, 8, 0.5 * reach, reach);
    let (nc, comp) = g.components();
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); nc];
    for (i, &c) in comp.iter().enumerate() {
        members[c].push(i);
    }
    members.retain(|m| m.len() >= 4);
    members.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    let mut pieces: Vec<Vec<P3>> = Vec::new();
    for m in &members {
        let sub = g.subgraph(m);
        let sp: Vec<P3> = m.iter().map(|&i| pts[i]).collect();
        let c: P3 = sp.iter().sum::<P3>() / sp.len() as f64;
        let mut cov = nalgebra::Matrix3::<f64>::zeros();
        for p in &sp {
            cov += (p - c) * (p - c).transpose();
        }
        let e = cov.symmetric_eigen();
        let imax = (0..3)
            .max_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]))
            .expect("3");
        let ax: P3 = e.eigenvectors.column(imax).into();
        let start: Vec<f64> = sp.iter().map(|p| (p - c).dot(&ax)).collect();
        let Ok(dc) = diffusion_coordinate(&sub, &start, 400) else {
            continue;
        };
        let mut order: Vec<usize> = (0..sp.len()).collect();
        order.sort_by(|&a, &b| dc.phi[a].total_cmp(&dc.phi[b]).then(a.cmp(&b)));
        pieces.push(order.iter().map(|&o| sp[o]).collect());
    }
    if pieces.is_empty() {
        return None;
    }
    let mut chain = pieces.remove(0);
    loop {
        let mut best: Option<(f64, usize, bool, bool)> = None;
        for (pi, p) in pieces.iter().enumerate() {
            for (rev, pe) in [(false, p[0]), (true, p[p.len() - 1])] {
                for (at_end, ce) in [(false, chain[0]), (true, chain[chain.len() - 1])] {
                    let d = (pe - ce).norm();
                    if best.map_or(true, |b| d < b.0) {
                        best = Some((d, pi, rev, at_end));
                    }
                }
            }
        }
        match best {
            Some((d, pi, rev, at_end)) if d <= join => {
                let mut p = pieces.remove(pi);
                if at_end {
                    if rev {
                        p.reverse();
                    }
                    chain.extend(p);
                } else {
                    if !rev {
                        p.reverse();
                    }
                    p.extend(chain);
                    chain = p;
                }
            }
            _ => break,
        }
    }
    let n = chain.len();
    let sm: Vec<P3> = (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(3), (i + 3).min(n - 1));
            chain[lo..=hi].iter().sum::<P3>() / (hi - lo + 1) as f64
        })
        .collect();
    Some(sm)
}

/// Radii the slices are lifted at, as factors of the label's radius estimate (the
/// distance-transform estimate runs low on coarse grids: 0.25 for a tube of 0.3
/// at h x h/3 x h/3), and iterations of each forward fit.
const LIFT_RADII: [f64; 3] = [1.05, 1.15, 1.25];
const FIT_ITERATIONS: usize = 100;

/// The forward model's check of a label's final curve on an anisotropic grid, as
/// reconstruct.json reports it (`forward` per worm): how many voxels the tube about
/// the curve mispredicts, against how many a clean tube with its axis off by the
/// floor's 0.2 R mispredicts on the same grid, and what the merged-pass refit did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForwardCheck {
    /// Mispredicted voxels / label voxels, tube about the final curve at `radius`.
    pub misfit: f64,
    /// The radius (world units) that mispredicts fewest ([`best_radius`]).
    pub radius: f64,
    /// The worst window of about 4 R along the curve ([`misfit_windows`]).
    pub worst_window: f64,
    /// [`clean_tube_misfit_along`] at 0.2 R: what an error of the floor's size costs.
    pub floor_misfit: f64,
    /// The merged-pass refit, where it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refit: Option<RefitRecord>,
}

/// What [`refine_merged`] tried on a label and what was kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefitRecord {
    /// Whether the refitted curve replaced the fit (else the fit and its flag stay).
    pub accepted: bool,
    /// Why it was or was not.
    pub reason: String,
    /// The fewest voxels the fit before the refit (the zigzag) mispredicts.
    pub zigzag_misfit: f64,
    /// The candidate that mispredicts fewest (index into `candidates`), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chosen: Option<usize>,
    pub candidates: Vec<RefitTry>,
}

/// One start of the refit: lift radius (factor of the label's radius estimate;
/// absent = from the zigzag; reconstruct.json holds no nulls), the fitted radius, its misfit, and its RMS distance
/// (both ways, worst, in units of the radius estimate) to the chosen candidate
/// (`None` when none was chosen). Starts that end far apart at similar misfits
/// mean the voxels do not decide the path; measured, that happens on right
/// refits too (0.4-0.6 apart on the held-out pitch-2.3 coil), so it is reported,
/// not used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefitTry {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lift: Option<f64>,
    pub radius: f64,
    pub misfit: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_to_chosen: Option<f64>,
}

/// One start of the refit and where the forward fit took it.
#[derive(Debug, Clone)]
pub struct RefitCandidate {
    /// The lift radius as a factor of the label's radius estimate; `None` for the
    /// start from today's fit (the zigzag).
    pub lift: Option<f64>,
    pub fit: TubeFit,
}

/// Every candidate path [`refine_merged`] tried, and the zigzag's own score.
#[derive(Debug, Clone)]
pub struct Refit {
    pub candidates: Vec<RefitCandidate>,
    /// The fewest voxels (fraction) today's fit mispredicts at any lift radius.
    pub current: f64,
}

impl Refit {
    /// The candidate that mispredicts the fewest voxels, if it beats the zigzag.
    pub fn best(&self) -> Option<&RefitCandidate> {
        self.candidates
            .iter()
            .filter(|c| c.fit.misfit.fraction() < self.current)
            .fold(None, |b: Option<&RefitCandidate>, c| match b {
                Some(b) if b.fit.misfit.fraction() <= c.fit.misfit.fraction() => Some(b),
                _ => Some(c),
            })
    }
}

/// The curves through a label whose passes merged across the coarse axis that the
/// forward model finds: `current` (today's fit) and the curves through the axis
/// points lifted out of the slices at each radius of `LIFT_RADII` x `h0`
/// ([`lift_ridges`], [`supported`], [`order_points`]), each moved by [`fit_tube`].
/// `None` for a degenerate start. The caller decides which, if any, to keep
/// ([`Refit::best`] and its own checks).
pub fn refine_merged(voxels: &[[u32; 3]], grid: &Grid, current: &[P3], h0: f64) -> Option<Refit> {
    if current.len() < 2 || !(h0.is_finite() && h0 > 0.0) {
        return None;
    }
    let r_hi = LIFT_RADII[LIFT_RADII.len() - 1] * h0;
    let c = candidates(voxels, grid, 1.5 * r_hi);
    let vv = grid.voxel_volume();
    let today = LIFT_RADII
        .iter()
        .map(|f| misfit(current, &c, f * h0).fraction())
        .fold(f64::INFINITY, f64::min);
    let mut out = Vec::new();
    let mut consider = |lift: Option<f64>, tf: TubeFit| {
        if tf.curve.iter().all(|p| p.iter().all(|v| v.is_finite())) {
            out.push(RefitCandidate { lift, fit: tf });
        }
    };
    consider(
        None,
        fit_tube(
            current,
            &c,
            LIFT_RADII[1] * h0,
            vv,
            0.5 * h0,
            FIT_ITERATIONS,
        ),
    );
    for f in LIFT_RADII {
        let r = f * h0;
        let (lifted, centres) = lift_ridges(voxels, grid, r);
        let sup = supported(&lifted, 0.55 * r, &centres);
        if let Some(o) = order_points(&sup, 1.5 * h0, 3.0 * h0) {
            if o.len() >= 4 {
                consider(Some(f), fit_tube(&o, &c, r, vv, 0.5 * h0, FIT_ITERATIONS));
            }
        }
    }
    Some(Refit {
        candidates: out,
        current: today,
    })
}

/// The radius among 0.8-1.4 x `h0` (steps of 0.05 h0) at which the tube about
/// `curve` mispredicts the fewest of the label's voxels, and that misfit: the
/// distance-transform estimate runs low on coarse grids, and a misfit at the wrong
/// radius says more about the radius than about the path.
pub fn best_radius(curve: &[P3], c: &Candidates, h0: f64) -> (f64, Misfit) {
    // One projection serves every radius (the sampling is fine enough for the
    // smallest).
    let feet = project_all(curve, c, 0.04 * h0);
    (0..=12)
        .map(|k| {
            let r = (0.8 + 0.05 * k as f64) * h0;
            let mut m = Misfit {
                missed: 0,
                extra: 0,
                n_inside: 0,
            };
            if let Some((feet, total)) = &feet {
                for (&(s, d), &i) in feet.iter().zip(&c.inside) {
                    let p = d <= r && (0.0..=*total).contains(&s);
                    m.n_inside += i as usize;
                    m.missed += (i && !p) as usize;
                    m.extra += (!i && p) as usize;
                }
            } else {
                m.n_inside = c.inside.iter().filter(|&&i| i).count();
                m.missed = m.n_inside;
            }
            (r, m)
        })
        .fold(None, |b: Option<(f64, Misfit)>, x| match b {
            Some(b) if b.1.fraction() <= x.1.fraction() => Some(b),
            _ => Some(x),
        })
        .expect("13 radii")
}

/// (arc length, distance) of every candidate on `curve`, and the curve's length;
/// `None` for a degenerate curve.
fn project_all(curve: &[P3], c: &Candidates, ds: f64) -> Option<(Vec<(f64, f64)>, f64)> {
    if curve.len() < 2 || polyline_length(curve) <= 0.0 {
        return None;
    }
    let proj = Projector::new(curve, ds);
    let total = *proj.cum.last().expect("nonempty");
    Some((c.pts.iter().map(|p| proj.project(p)).collect(), total))
}

/// Mispredicted fraction in windows of `window` (world units) along `curve`, each
/// candidate voxel counted at its foot on the curve: a curve wrong over one turn of
/// a coil and right elsewhere is diluted in the whole label's fraction, not in its
/// windows. Windows with fewer than `min_inside` label voxels are left out.
pub fn misfit_windows(
    curve: &[P3],
    c: &Candidates,
    r: f64,
    window: f64,
    min_inside: usize,
) -> Vec<f64> {
    let Some((feet, total)) = project_all(curve, c, 0.05 * r) else {
        return Vec::new();
    };
    let nw = ((total / window).round() as usize).max(1);
    let (mut bad, mut ins) = (vec![0usize; nw], vec![0usize; nw]);
    for (&(s, d), &inside) in feet.iter().zip(&c.inside) {
        let pred = d <= r && (0.0..=total).contains(&s);
        if !inside && d > 1.5 * r {
            continue;
        }
        let w = ((s / total * nw as f64).floor().max(0.0) as usize).min(nw - 1);
        ins[w] += inside as usize;
        bad[w] += (pred != inside) as usize;
    }
    bad.iter()
        .zip(&ins)
        .filter(|(_, &i)| i >= min_inside)
        .map(|(&b, &i)| b as f64 / i as f64)
        .collect()
}

/// What a clean tube mispredicts on this grid when its axis is `delta` off: a
/// straight tube of radius `r` at `angle` (radians) to the coarse index axis,
/// voxelized on the grid's own voxel frame by the forward rule, scored against its
/// axis moved by `delta` across itself; the mean over 8 directions of the move and
/// 16 lattice phases, over the middle half of a tube 8 r long (no ends). This is
/// the voxel geometry's own scale for "how many voxels does an error of `delta`
/// cost", with no worm shape in it: with `delta` the floor's 0.2 h, a path that
/// mispredicts more than this is not shown by the voxels to be within the floor.
pub fn clean_tube_misfit(grid: &Grid, angle: f64, r: f64, delta: f64) -> f64 {
    let lin: nalgebra::Matrix3<f64> = grid.affine.fixed_view::<3, 3>(0, 0).into();
    let Some(inv) = lin.try_inverse() else {
        return f64::NAN;
    };
    let ca = coarse_axis(grid);
    let col = |k: usize| P3::new(lin[(0, k)], lin[(1, k)], lin[(2, k)]);
    let e0 = col(ca).normalize();
    let f = col((ca + 1) % 3);
    let e1 = (f - e0 * f.dot(&e0)).normalize();
    let e2 = e0.cross(&e1);
    let t = e0 * angle.cos() + e1 * angle.sin();
    let n1 = (e1 * angle.cos() - e0 * angle.sin()).normalize();
    let n2 = t.cross(&n1);
    let half = 4.0 * r;
    // Index ranges covering the box |x . t| <= half, |x . n| <= r + delta.
    let ext = r + delta + 1e-9;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for sa in [-1.0, 1.0] {
        for sb in [-1.0, 1.0] {
            for sc in [-1.0, 1.0] {
                let p = t * (sa * half) + n1 * (sb * ext) + n2 * (sc * ext);
                let q = inv * p;
                for k in 0..3 {
                    lo[k] = lo[k].min(q[k]);
                    hi[k] = hi[k].max(q[k]);
                }
            }
        }
    }
    let _ = e2;
    let (mut bad, mut inside) = (0usize, 0usize);
    for ph in 0..16 {
        let o = P3::new(
            (ph % 4) as f64 * 0.25 + 0.13,
            (ph / 4) as f64 * 0.25 + 0.07,
            ((ph * 3) % 4) as f64 * 0.25 + 0.19,
        );
        for dk in 0..8 {
            let a = std::f64::consts::PI * dk as f64 / 4.0;
            let m = (n1 * a.cos() + n2 * a.sin()) * delta;
            for i in (lo[0].floor() as i64 - 1)..=(hi[0].ceil() as i64 + 1) {
                for j in (lo[1].floor() as i64 - 1)..=(hi[1].ceil() as i64 + 1) {
                    for k in (lo[2].floor() as i64 - 1)..=(hi[2].ceil() as i64 + 1) {
                        let p = lin * (P3::new(i as f64, j as f64, k as f64) + o);
                        let s = p.dot(&t);
                        if s.abs() > 0.5 * half {
                            continue;
                        }
                        let d_true = (p - t * s).norm();
                        let q = p - m;
                        let d_moved = (q - t * q.dot(&t)).norm();
                        let is_in = d_true <= r;
                        inside += is_in as usize;
                        bad += (is_in != (d_moved <= r)) as usize;
                    }
                }
            }
        }
    }
    bad as f64 / inside.max(1) as f64
}

/// Length-weighted mean of [`clean_tube_misfit`] over the directions of `curve`'s
/// segments against the coarse axis (tabulated every 15 degrees, interpolated).
pub fn clean_tube_misfit_along(grid: &Grid, curve: &[P3], r: f64, delta: f64) -> f64 {
    let ca = coarse_axis(grid);
    let a = &grid.affine;
    let e0 = P3::new(a[(0, ca)], a[(1, ca)], a[(2, ca)]).normalize();
    let table: Vec<f64> = (0..=6)
        .map(|k| clean_tube_misfit(grid, (15.0 * k as f64).to_radians(), r, delta))
        .collect();
    let (mut num, mut den) = (0.0, 0.0);
    for w in curve.windows(2) {
        let d = w[1] - w[0];
        let l = d.norm();
        if l <= 0.0 {
            continue;
        }
        let deg = (d.dot(&e0).abs() / l).clamp(0.0, 1.0).acos().to_degrees();
        let x = (deg / 15.0).min(6.0);
        let k = (x.floor() as usize).min(5);
        let fr = x - k as f64;
        num += l * (table[k] * (1.0 - fr) + table[k + 1] * fr);
        den += l;
    }
    if den > 0.0 {
        num / den
    } else {
        f64::NAN
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix4;

    /// A hairpin lying across the coarse axis: two straight passes along y, 2.2 h
    /// apart along x (the coarse axis, slices h thick), joined by a half turn.
    /// Voxelized here by brute force against the analytic curve (centre within h of
    /// one of the passes or the turn), so the forward model is checked against an
    /// independent rule: the true curve must predict every voxel, the zigzag that
    /// crosses between the passes and the straight midline must not, and the refit
    /// started from the zigzag must come back to the passes.
    #[test]
    fn the_true_pair_of_passes_predicts_the_voxels_and_the_zigzag_does_not() {
        let h = 0.3;
        let (cx, f) = (h, h / 3.0);
        let (sep, len) = (2.2 * h, 12.0 * h);
        let rt = 0.5 * sep;
        // Distance to the hairpin: passes x = 0 and x = sep for y in [0, len], a
        // semicircle of radius sep / 2 about (sep / 2, len) beyond y = len.
        let dist = |p: &P3| -> f64 {
            let q = P3::new(p.x - rt, p.y - len, p.z);
            if q.y > 0.0 {
                let rho = (q.x * q.x + q.y * q.y).sqrt();
                ((rho - rt).powi(2) + q.z * q.z).sqrt()
            } else if p.y >= 0.0 {
                let a = (p.x * p.x + p.z * p.z).sqrt();
                let b = ((p.x - sep).powi(2) + p.z * p.z).sqrt();
                a.min(b)
            } else {
                f64::INFINITY
            }
        };
        let mut affine = Matrix4::identity();
        affine[(0, 0)] = cx;
        affine[(1, 1)] = f;
        affine[(2, 2)] = f;
        // Origin off the lattice of the curve: the slices cut the passes at phase 0.3.
        affine[(0, 3)] = -3.0 * cx + 0.3 * cx;
        affine[(1, 3)] = -3.0 * f + 0.013;
        affine[(2, 3)] = -6.0 * f + 0.007;
        let grid = Grid { affine };
        let mut voxels = Vec::new();
        for i in 0..9u32 {
            for j in 0..(len / f) as u32 + 20 {
                for k in 0..13u32 {
                    if dist(&grid.world(i as f64, j as f64, k as f64)) <= h {
                        voxels.push([i, j, k]);
                    }
                }
            }
        }
        let c = candidates(&voxels, &grid, 1.5 * h);
        let mut truth: Vec<P3> = (0..=48)
            .map(|s| P3::new(0.0, len * s as f64 / 48.0, 0.0))
            .collect();
        for s in 1..24 {
            let a = std::f64::consts::PI * s as f64 / 24.0;
            truth.push(P3::new(rt - rt * a.cos(), len + rt * a.sin(), 0.0));
        }
        truth.extend((0..=48).map(|s| P3::new(sep, len * (48 - s) as f64 / 48.0, 0.0)));
        // A zigzag through the merged solid: across from pass to pass every 2 h.
        let zigzag: Vec<P3> = (0..=12)
            .map(|s| {
                P3::new(
                    if s % 2 == 0 { 0.0 } else { sep },
                    len * s as f64 / 12.0,
                    0.0,
                )
            })
            .collect();
        let midline = vec![P3::new(rt, 0.0, 0.0), P3::new(rt, len + rt, 0.0)];
        let mt = misfit(&truth, &c, h);
        let mz = misfit(&zigzag, &c, h);
        let mm = misfit(&midline, &c, h);
        // The polyline of the half turn is 0.4 % inside the circle: a few voxels.
        assert!(mt.fraction() < 0.01, "truth {mt:?}");
        assert!(mz.fraction() > 0.3, "zigzag {mz:?}");
        assert!(mm.fraction() > 0.3, "midline {mm:?}");
        // The refit from the zigzag, with the radius estimate 17 % low as the
        // distance transform gives it on this grid (0.25 for 0.3).
        let tf = refine_merged(&voxels, &grid, &zigzag, 0.25)
            .and_then(|r| r.best().map(|b| b.fit.clone()))
            .expect("a better path");
        let m = super::super::metrics::compare_curves(&tf.curve, &truth, 0.05 * h, h);
        let rms = m.rms_rec_to_true.max(m.rms_true_to_rec) / h;
        println!(
            "truth {:.4}, zigzag {:.4}, midline {:.4}; refit {:.4} at R {:.4}: rms {rms:.3} h, length {:+.2} %",
            mt.fraction(),
            mz.fraction(),
            mm.fraction(),
            tf.misfit.fraction(),
            tf.radius,
            100.0 * m.length_error
        );
        assert!(
            rms < 0.2 && m.length_error.abs() < 0.05,
            "rms {rms} h, {m:?}"
        );
    }

    /// The clean-tube scale against the analytic case: on a grid fine across the
    /// tube (R / 10) with the tube along the coarse axis, the voxels sample the
    /// cross-section, and a disc of radius R moved by d leaves the symmetric
    /// difference 2 (pi R^2 - lens), lens = 2 R^2 acos(d / 2R) - (d / 2) sqrt(4 R^2 -
    /// d^2): 0.2542 of the disc at d = 0.2 R, 0.0637 at 0.05 R. Unmoved it is 0.
    #[test]
    fn a_clean_tube_moved_by_d_mispredicts_the_discs_symmetric_difference() {
        let r = 0.3;
        let mut affine = Matrix4::identity();
        affine[(0, 0)] = r / 10.0;
        affine[(1, 1)] = r / 10.0;
        affine[(2, 2)] = r;
        let grid = Grid { affine };
        let exact = |d: f64| {
            let lens =
                2.0 * r * r * (d / (2.0 * r)).acos() - 0.5 * d * (4.0 * r * r - d * d).sqrt();
            2.0 * (std::f64::consts::PI * r * r - lens) / (std::f64::consts::PI * r * r)
        };
        for f in [0.05, 0.2] {
            let m = clean_tube_misfit(&grid, 0.0, r, f * r);
            println!("d {f} R: {m:.4} against {:.4}", exact(f * r));
            assert!(
                (m / exact(f * r) - 1.0).abs() < 0.05,
                "{f}: {m} against {}",
                exact(f * r)
            );
        }
        assert_eq!(clean_tube_misfit(&grid, 0.0, r, 0.0), 0.0);
        // The same tube across the coarse axis sees the cross-section through
        // slices R apart: a different number, still near the disc's.
        let across = clean_tube_misfit(&grid, std::f64::consts::FRAC_PI_2, r, 0.2 * r);
        assert!((across / exact(0.2 * r) - 1.0).abs() < 0.3, "{across}");
    }
}
