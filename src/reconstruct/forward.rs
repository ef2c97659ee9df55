//! The voxelizer's rule run forwards: which voxels a tube about a curve occupies.
//!
//! # Why
//!
//! Where two passes of a worm touch across a coarse axis the label's voxels merge
//! into one solid and the centreline fit ([`super::centreline`]) can only say so
//! (BENCHMARKS.md, "Passes merged in the volume"). Whether the voxels still hold the
//! path is a question about the forward model: a voxel is the worm's iff its centre
//! lies within R of the centreline (and not beyond a blunt end). A candidate curve
//! that predicts the label's voxels, inside and out, better than another is the
//! better explanation of the data, whatever its shape; this module counts those
//! mispredictions so the two can be compared.

use super::centreline::{Grid, Projector};
use super::nifti::VoxelHash;
use crate::geometry::curve::polyline_length;
use crate::tangle::P3;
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
