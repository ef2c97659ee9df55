//! One label's voxels to one centreline.
//!
//! # Why a plain diffusion map fails, and what this does instead
//!
//! A diffusion coordinate orders a point cloud along its longest direction as long
//! as the k-NN graph is a tube. Where a worm coils back and touches itself, voxels of
//! the two passes are grid neighbours, the graph acquires a short cut through the
//! contact, the graph is no longer a line but a loop or a "P", and the coordinate
//! folds: two distant parts of the worm get the same value and the centreline jumps.
//!
//! The short cuts all run through the tube *surface*: voxels at a contact are close
//! to the background on both sides. The map is therefore computed on the tube's
//! **core**: voxels whose distance to the background (an exact Euclidean distance
//! transform, computed from a k-d tree of the label's background shell) exceeds
//! `core_fraction` x h. For two passes whose centrelines are d apart the cores are
//! about d - 2 (1 - core_fraction) h apart; with the default 0.65 that is >= 0.9 h
//! for the d >= 2.16 h self-contacts found in the authors' tangled cluster, larger
//! than the graph's connection radius (0.75 h), so the contact edge never exists.
//! The core of a smooth tube stays one connected thread. Where the core does break
//! (a pinched segmentation) the pieces are ordered separately and chained by their
//! nearest ends, so a break costs nothing.
//!
//! The core is coarse-grained twice: into landmarks (centroids of grid cells of
//! `landmark_spacing` x h), whose Gaussian k-NN graph decides connectivity, and then
//! into clusters of `cluster_size` x h grown along that graph's edges, so the coarse
//! graph keeps exactly the fine graph's topology (its cut contacts included) with a
//! few hundred nodes per worm and a graph diameter of ~L / h hops. The diffusion map
//! (alpha = 1, Lanczos, [`super::diffmap`]) runs on the clusters; its first
//! non-trivial coordinate orders them into a first polyline. The eigen-gap ratio
//! (1 - lambda_2) / (1 - lambda_1) is ~4 for a tube and ~1 for a loop or a symmetric
//! branch, and is reported.
//!
//! That polyline is then refined with **all** voxels as a principal curve (Hastie
//! and Stuetzle 1989): each voxel is projected onto the nearest point of the current
//! curve, voxels are binned by arc length and each bin's centroid becomes a curve
//! point, `iterations` times. Nearest-point assignment sends the voxels of touching
//! passes to their own pass, which a slab of the diffusion coordinate cannot. The
//! background shell enters the centroids with weight 1/2 (the boundary then sits
//! halfway between inside and outside voxel centres). The centroids are smoothed
//! along the curve (Gaussian, `smooth` x h) and two biases linear in the curvature
//! vector kappa are removed: slabs of a bent tube are thinner on the inside, which
//! moves the centroid M kappa outward (M the slab's second moment, h^2/4 for a round
//! tube), and smoothing moves the curve smooth^2 kappa / 2 inward; kappa is measured
//! over a 1.5 h baseline so that the correction does not amplify bin noise. At each
//! end the last h of centroids is dropped (a slab through a blunt end face is biased
//! sideways by any tilt of the curve, a feedback that curls the ends) and the curve
//! is continued straight along its end tangent by the length the end's voxel count
//! implies (voxels beyond the last centroid / voxels per unit length next to it), so
//! the worm is neither shortened nor overshoots.
//!
//! **Anisotropic voxels** (one spacing over 1.5 x the smallest, e.g. the coarse
//! elevational step of ultrasound, h/3 x h/3 x h). A tube cross-section is then cut
//! by only two or three slices, and the centroid of the voxel centres in a bin moves
//! with the slice phase by up to half a slice; bins must also be a slice thick for
//! the centroid not to staircase, which rounds tight bends. Each bin's centre is
//! therefore taken from the tube's shape instead: the boundary crossings along the
//! fine axes (midpoints of inside/outside voxel pairs, within half a fine voxel of
//! the surface) are projected onto the plane normal to the curve and a circle is
//! fitted to them (algebraic least squares). Each slice's chord across the tube is
//! measured at the fine resolution and the chords' lengths pin the height of the
//! centre between slices, which an average of occupied voxels cannot see. The fit
//! needs no bin to span a slice, so bins shrink to 0.8 of the coarse spacing (and
//! at least 2.2 fine ones); its centre needs no slab-thinning correction (the
//! circle is the same on the inside and the outside of a bend). A fit counts only
//! where the crossings pin a circle of plausible radius (spread both ways, no gap
//! over 150 degrees round it); a pass whose bins are not 70 % pinned uses the
//! centroids throughout (a worm lying in a slice plane with a slice through its
//! axis, where the centroid is unbiased), because mixing the two along a worm
//! zigzags. The end pieces' lengths count each voxel by the part of its extent along
//! the end tangent that lies in the window (a coarse slice is otherwise all in or all
//! out, and a worm running along the coarse axis gained or lost a slice at each end).
//! Where the slice phase is steady (a worm along a grid axis) the circle through
//! crossing midpoints is still off by up to a quarter slice along the coarse axis;
//! the final curve is therefore moved across itself to the mean of the tube offsets
//! its voxels allow (module `subvoxel`; coarse y on the authors' straight worms
//! 0.22 h -> 0.19 h), except on labels that are no
//! tube about the curve (the merged passes below).
//! Self-contacts across the coarse axis whose gap is thinner than a slice (no
//! background voxel separates the passes in 3-D; BENCHMARKS.md, "Any coarse axis")
//! make the fit zigzag through the merged solid; its voxels then lie farther from
//! the curve than a tube's lie from its axis (rms ratio over 1.1), and such a label
//! is refitted by the forward model (module `forward`: axis points lifted out of
//! the slices, which still see the passes apart), kept where the refit predicts the
//! voxels better and the label is then a tube about it. Where it is not, and at
//! coarse spacings of 0.8-0.9 of the radius (where the diffusion-map ordering
//! already fails), the label is flagged rather than passed off: a warning, a
//! confidence below 1 and the length its volume implies. On every anisotropic grid
//! the final curve then gets the forward check (module `forward`): a window of
//! about 4 R that mispredicts more voxels than a clean tube with its axis 0.2 R off
//! flags the label (a kept refit stays at confidence 0.5, any other label falls
//! from 1 at that misfit to 0 at twice it); a refit that passes keeps full
//! confidence. reconstruct.json carries the check and the refit per worm
//! (`forward`).
//!
//! **No preferred axis.** Nothing in the fit is laid along the world axes or taken
//! in the index order of the voxels where the order decides anything: landmark cells
//! follow the voxel frame, landmarks are ordered along their own principal axis, tied
//! k-NN neighbours are all kept, and eigenvector signs come from the data. A tangle
//! with the coarse step along x and the same tangle turned so that the step is along
//! z then give the same centrelines (to round-off on most worms; BENCHMARKS.md), so a
//! difference between coarse axes is the tangle's shape, not the method.
//!
//! Measured (BENCHMARKS.md): on volumes voxelized at h/3 from the authors' tangled
//! 21-worm cluster and from generated tangles with hairpins, touching coils and
//! wound pairs, every worm comes back within 0.1 h RMS and 3 % length (at
//! h/3 x h/3 x h: within 0.2 h and 2.7 %); with the core
//! switched off (`core_fraction` 0, a plain diffusion map) the coil and the six
//! self-touching worms of the cluster fail (0.6-1.4 h).

use super::diffmap::{diffusion_coordinate, knn_kernel};
use super::nifti::{connected_components, VoxelHash};
use crate::error::Result;
use crate::geometry::curve::{cumulative_arc_length, polyline_length};
use crate::tangle::P3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Matrix4};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashSet};

/// Settings of the centreline fit; lengths in units of the worm radius h.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CentrelineOptions {
    /// Worm radius h in world units; estimated per label from the distance transform
    /// when `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worm_radius: Option<f64>,
    /// Neighbours per landmark in the kernel graph.
    pub k: usize,
    /// Gaussian kernel width sigma / h.
    pub kernel_width: f64,
    /// Landmark grid cell / h.
    pub landmark_spacing: f64,
    /// Core: voxels deeper than this fraction of h inside the label.
    pub core_fraction: f64,
    /// Arc-length bin of the principal-curve refinement / h.
    pub bin_width: f64,
    /// Spacing of the output centreline points / h.
    pub spacing: f64,
    /// Principal-curve refinement passes.
    pub iterations: usize,
    /// Weight of the background shell voxels in the cross-section centroids (1/2 puts
    /// the boundary halfway between inside and outside voxel centres; 0 ignores them).
    pub shell_weight: f64,
    /// Gaussian smoothing of the curve along its length (sigma / h); its bias on
    /// bends is corrected with the curvature.
    pub smooth: f64,
    /// Labels with fewer voxels are skipped.
    pub min_voxels: usize,
    /// 26-connected islands smaller than this fraction of the largest are removed.
    pub island_fraction: f64,
    /// Core pieces whose ends are closer than this (/ h) are chained.
    pub join_gap: f64,
    /// Landmark clusters of the coarse graph the eigen-solve runs on, / h.
    pub cluster_size: f64,
    /// Lanczos steps at most.
    pub max_lanczos: usize,
}

impl CentrelineOptions {
    /// Refuse settings the fit is not defined for, before the volume is read (a large
    /// volume takes a while); each message names the option as the CLI flag and as the
    /// field.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(crate::error::Error::Invalid(m));
        for (flag, field, v) in [
            ("--kernel-width", "kernel_width", self.kernel_width),
            (
                "--landmark-spacing",
                "landmark_spacing",
                self.landmark_spacing,
            ),
            ("--bin-width", "bin_width", self.bin_width),
            ("--spacing", "spacing", self.spacing),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{flag} ({field}) {v} must be a positive number"));
            }
        }
        if !(0.0..1.0).contains(&self.core_fraction) {
            return bad(format!(
                "--core-fraction (core_fraction) {} must lie in [0, 1)",
                self.core_fraction
            ));
        }
        if self.k < 2 {
            return bad(format!("--k (k) {} must be at least 2", self.k));
        }
        Ok(())
    }
}

impl Default for CentrelineOptions {
    fn default() -> Self {
        CentrelineOptions {
            worm_radius: None,
            k: 12,
            kernel_width: 0.6,
            landmark_spacing: 0.35,
            core_fraction: 0.65,
            bin_width: 0.6,
            spacing: 0.5,
            iterations: 4,
            smooth: 0.8,
            shell_weight: 0.5,
            min_voxels: 30,
            island_fraction: 0.05,
            join_gap: 3.0,
            cluster_size: 0.8,
            max_lanczos: 400,
        }
    }
}

/// Per-label results a user checks before trusting a centreline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelDiagnostics {
    pub label: i64,
    pub n_voxels: usize,
    /// Voxels removed as small 26-connected islands.
    pub island_voxels_removed: usize,
    /// Background voxels in cavities the label encloses (pinholes, and holes of
    /// several voxels up to a ball of radius h), taken as the worm's.
    #[serde(default)]
    pub pinholes_filled: usize,
    pub n_core_voxels: usize,
    /// Core depth used (/ h): the setting, or lower where coarse voxels fragment it.
    pub core_fraction_used: f64,
    pub n_landmarks: usize,
    /// Clusters of landmarks in the largest piece (the nodes of the eigen-solve).
    pub n_clusters: usize,
    /// Connected pieces of the core graph, and how many were chained into the worm.
    pub core_pieces: usize,
    pub pieces_chained: usize,
    /// Worm radius used for the thresholds (given, or from the distance transform).
    pub radius_used: f64,
    /// sqrt(voxel volume / (pi length)): the radius of a tube with this volume.
    pub radius_from_volume: f64,
    pub length: f64,
    /// The length a tube of radius `radius_used` with this label's volume has,
    /// V / (pi h^2): where passes of a worm merge in the volume the centreline can
    /// zigzag through the merged part and come out longer, the volume does not.
    #[serde(default)]
    pub length_from_volume: f64,
    pub n_points: usize,
    /// RMS distance of the label's voxels to the centreline (h / sqrt 2 for a solid tube).
    pub rms_voxel_distance: f64,
    /// rms_voxel_distance / (radius_from_volume / sqrt 2): about 1 for a clean tube.
    pub rms_ratio: f64,
    /// Fraction of voxels farther than 1.5 h from the centreline.
    pub far_voxel_fraction: f64,
    /// Markov eigenvalues of the largest core piece: lambda_1 (the coordinate) and lambda_2.
    pub lambda1: f64,
    pub lambda2: f64,
    /// (1 - lambda_2) / (1 - lambda_1): ~4 for a clean tube, ~1 for a loop or branch.
    pub eigen_gap_ratio: f64,
    pub lanczos_steps: usize,
    /// Ends of the centreline ("start", "end") where the label touches the volume's
    /// outer face: the worm runs on outside, and its length is a lower bound.
    pub cut_ends: Vec<String>,
    /// Which piece of its label this worm is (0 = largest) when the volume's edge cuts
    /// the label apart (a worm that leaves the volume and comes back); else `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub piece: Option<usize>,
    /// Which of the worms its label (or binary component) was separated into this
    /// is, in the separation's order; `None` when it was fitted whole. Without it two
    /// worms split from one label would share label and piece, and a reader could not
    /// tell which one `gap_joins` or `joined_from` means.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strand: Option<usize>,
    /// Core pieces of this label that the fit chained into the worm (ends within
    /// `join_gap` h), one entry per bridge: a gap in the segmentation is bridged
    /// here silently unless it is listed, since it never reaches `gap_joins`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub chained_gaps: Vec<super::join::ChainedGap>,
    /// Binary masks: the connected component of the mask this worm was separated
    /// from (index in the report's `components`); `None` for a labelled volume.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub component: Option<usize>,
    /// Binary masks: the junctions (ids in the report's `junctions`) its path passed
    /// through, where the separation chose which way it goes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub junctions: Vec<usize>,
    /// Confidence in [0, 1] that this is one whole worm, traced right. Binary masks:
    /// the fraction of its voxels within 1.5 h of the centreline times the cosine of
    /// the sharpest turn it took at a gap or join (1 for a worm that needed neither).
    /// Any worm whose voxels lie over 1.1 x as far from the centreline as a tube's
    /// (passes merged in the volume, [`fit_label`]) also gets a factor falling from 1
    /// there to 0 at 1.3, and on anisotropic grids one whose forward check fails
    /// (`forward`) a factor from 1 at the clean tube's misfit to 0 at twice it, or
    /// 0.5 for a kept refit (the smallest applies); a labelled worm without any of
    /// these has `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f64>,
    /// A worm joined across segmentation gaps (`--join-gaps`): the pieces it was
    /// made of, in order along it; empty for a worm fitted in one piece.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joined_from: Vec<super::join::JoinedPiece>,
    /// Anisotropic grids: the forward model's check of the final curve, and the
    /// merged-pass refit where it ran (module `forward`); `None` on isotropic grids.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub forward: Option<super::forward::ForwardCheck>,
    pub warnings: Vec<String>,
}

/// Where voxel centres sit in the world.
#[derive(Debug, Clone)]
pub struct Grid {
    pub affine: Matrix4<f64>,
}

impl Grid {
    pub(crate) fn world(&self, i: f64, j: f64, k: f64) -> P3 {
        let a = &self.affine;
        P3::new(
            a[(0, 0)] * i + a[(0, 1)] * j + a[(0, 2)] * k + a[(0, 3)],
            a[(1, 0)] * i + a[(1, 1)] * j + a[(1, 2)] * k + a[(1, 3)],
            a[(2, 0)] * i + a[(2, 1)] * j + a[(2, 2)] * k + a[(2, 3)],
        )
    }
    pub(crate) fn spacing(&self) -> [f64; 3] {
        let a = &self.affine;
        [0, 1, 2].map(|c| P3::new(a[(0, c)], a[(1, c)], a[(2, c)]).norm())
    }
    pub(crate) fn voxel_volume(&self) -> f64 {
        let m: Matrix3<f64> = self.affine.fixed_view::<3, 3>(0, 0).into();
        m.determinant().abs()
    }
}

/// A fitted label: the centreline, or `None` with the reason in the diagnostics.
#[derive(Debug, Clone)]
pub struct LabelFit {
    pub points: Option<Vec<P3>>,
    pub diag: LabelDiagnostics,
    /// When core pieces of 2 h or more were left unchained: the chain the fit kept,
    /// then each such piece (core polylines, world units), so that the caller can
    /// fit them as worms of their own instead of dropping them (a gap in the label
    /// wider than the chaining reach, which `--join-gaps` may then bridge). Empty
    /// otherwise.
    pub unchained: Vec<Vec<P3>>,
}

/// Exact Euclidean distance transform of a voxel set, with the background it was
/// measured to. Both the fit and the separation need the depth of every voxel (the
/// tube core, the radius estimate), and the fit also needs the shell itself (its
/// voxels enter the cross-section centroids) and the set (boundary crossings), so
/// one function computes all three and no caller recomputes them.
pub struct DistanceTransform {
    /// Depth of each voxel (in the order given): the world distance from its centre
    /// to the nearest centre of the background shell. Distances are taken between
    /// world positions, so anisotropic and oblique grids get their true spacing.
    pub depth: Vec<f64>,
    /// The background voxels that are 6-neighbours of the set (indices may be -1 or
    /// past the volume), sorted, and their world positions.
    pub shell: Vec<[i64; 3]>,
    pub shell_world: Vec<[f64; 3]>,
    /// The voxels as a set, for neighbour look-ups.
    pub set: HashSet<[u32; 3], VoxelHash>,
}

/// See [`DistanceTransform`]: a k-d tree of the shell answers each voxel's nearest
/// background, which is exact (not a chamfer approximation) on any affine grid.
pub fn distance_transform(voxels: &[[u32; 3]], grid: &Grid) -> DistanceTransform {
    let set: HashSet<[u32; 3], VoxelHash> = voxels.iter().copied().collect();
    let mut shell: HashSet<[i64; 3], VoxelHash> = HashSet::default();
    for v in voxels {
        let vi = [v[0] as i64, v[1] as i64, v[2] as i64];
        for (ax, dlt) in [(0, -1), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1)] {
            let mut n = vi;
            n[ax] += dlt;
            let inside = n.iter().all(|&c| c >= 0 && c <= u32::MAX as i64)
                && set.contains(&[n[0] as u32, n[1] as u32, n[2] as u32]);
            if !inside {
                shell.insert(n);
            }
        }
    }
    let mut shell_v: Vec<[i64; 3]> = shell.into_iter().collect();
    shell_v.sort_unstable();
    let shell_w: Vec<[f64; 3]> = shell_v
        .iter()
        .map(|n| {
            let p = grid.world(n[0] as f64, n[1] as f64, n[2] as f64);
            [p.x, p.y, p.z]
        })
        .collect();
    let stree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&shell_w);
    let depth = voxels
        .iter()
        .map(|v| {
            let p = grid.world(v[0] as f64, v[1] as f64, v[2] as f64);
            stree
                .nearest_one::<SquaredEuclidean>(&[p.x, p.y, p.z])
                .distance
                .sqrt()
        })
        .collect();
    DistanceTransform {
        depth,
        shell: shell_v,
        shell_world: shell_w,
        set,
    }
}

/// Resample a polyline at uniform arc-length spacing close to `step` (ends kept).
///
/// Kept apart from [`crate::geometry::curve::resample_uniform`] on purpose: the
/// principal curve's chains may hold coincident centroids and may be a single
/// segment long, which this takes (returning the line, or one segment) where
/// `resample_uniform` rejects them; and its targets `i * (L / n)` and in-segment
/// fractions over the segment's own length differ from `resample_count`'s in the last
/// bits, so swapping it would move every reconstructed point by rounding.
pub(crate) fn resample(line: &[P3], step: f64) -> Vec<P3> {
    let l = polyline_length(line);
    if line.len() < 2 || l <= 0.0 {
        return line.to_vec();
    }
    let n = ((l / step).round() as usize).max(1);
    let ds = l / n as f64;
    let mut out = Vec::with_capacity(n + 1);
    out.push(line[0]);
    let (mut seg, mut acc) = (0usize, 0.0);
    for i in 1..n {
        let target = i as f64 * ds;
        while seg + 1 < line.len() - 1 && acc + (line[seg + 1] - line[seg]).norm() < target {
            acc += (line[seg + 1] - line[seg]).norm();
            seg += 1;
        }
        let sl = (line[seg + 1] - line[seg]).norm().max(1e-300);
        let t = ((target - acc) / sl).clamp(0.0, 1.0);
        out.push(line[seg] + (line[seg + 1] - line[seg]) * t);
    }
    out.push(*line.last().expect("nonempty"));
    out
}

/// Projection of points onto a polyline through a k-d tree of dense samples:
/// (arc length, distance). Arc length is extrapolated beyond the two ends along
/// the end segments, so the cloud's tips are seen.
pub(super) struct Projector {
    line: Vec<P3>,
    pub(super) cum: Vec<f64>,
    tree: ImmutableKdTree<f64, 3>,
    sample_seg: Vec<usize>,
}

impl Projector {
    pub(super) fn new(line: &[P3], ds: f64) -> Projector {
        let cum = cumulative_arc_length(line);
        let mut samples = Vec::new();
        let mut sample_seg = Vec::new();
        for (s, w) in line.windows(2).enumerate() {
            let n = (((w[1] - w[0]).norm() / ds).ceil() as usize).max(1);
            for i in 0..=n {
                let p = w[0] + (w[1] - w[0]) * (i as f64 / n as f64);
                samples.push([p.x, p.y, p.z]);
                sample_seg.push(s);
            }
        }
        Projector {
            line: line.to_vec(),
            cum,
            tree: ImmutableKdTree::new_from_slice(&samples),
            sample_seg,
        }
    }

    /// Unit tangent of the polyline at arc length s (clamped to the ends).
    fn tangent(&self, s: f64) -> P3 {
        let nseg = self.line.len() - 1;
        let i = self
            .cum
            .partition_point(|&c| c <= s)
            .saturating_sub(1)
            .min(nseg - 1);
        let d = self.line[i + 1] - self.line[i];
        let n = d.norm();
        if n > 0.0 {
            d / n
        } else {
            P3::new(1.0, 0.0, 0.0)
        }
    }

    /// (arc length, foot point) of the nearest point, clamped to the curve (unlike
    /// [`Projector::project`], which extrapolates past the ends).
    pub(super) fn foot(&self, p: &P3) -> (f64, P3) {
        let nb = self.tree.nearest_one::<SquaredEuclidean>(&[p.x, p.y, p.z]);
        let s0 = self.sample_seg[nb.item as usize];
        let nseg = self.line.len() - 1;
        let (lo, hi) = (s0.saturating_sub(2), (s0 + 2).min(nseg - 1));
        let mut best = (f64::INFINITY, 0.0, self.line[s0]);
        for s in lo..=hi {
            let (a, b) = (self.line[s], self.line[s + 1]);
            let ab = b - a;
            let l2 = ab.norm_squared().max(1e-300);
            let t = ((p - a).dot(&ab) / l2).clamp(0.0, 1.0);
            let f = a + ab * t;
            let d = (p - f).norm_squared();
            if d < best.0 {
                best = (d, self.cum[s] + t * l2.sqrt(), f);
            }
        }
        (best.1, best.2)
    }

    pub(super) fn project(&self, p: &P3) -> (f64, f64) {
        let nb = self.tree.nearest_one::<SquaredEuclidean>(&[p.x, p.y, p.z]);
        let s0 = self.sample_seg[nb.item as usize];
        let nseg = self.line.len() - 1;
        let (lo, hi) = (s0.saturating_sub(2), (s0 + 2).min(nseg - 1));
        let mut best = (f64::INFINITY, 0.0);
        for s in lo..=hi {
            let (a, b) = (self.line[s], self.line[s + 1]);
            let ab = b - a;
            let l2 = ab.norm_squared().max(1e-300);
            let raw = (p - a).dot(&ab) / l2;
            let t = raw.clamp(0.0, 1.0);
            let d = (p - (a + ab * t)).norm();
            if d < best.0 {
                let tt = if (s == 0 && raw < 0.0) || (s + 1 == nseg && raw > 1.0) {
                    raw
                } else {
                    t
                };
                best = (d, self.cum[s] + tt * l2.sqrt());
            }
        }
        (best.1, best.0)
    }
}

/// Centre of the circle through boundary points `q` seen along the tube axis `t`
/// (points projected onto the plane normal to `t`, algebraic least-squares circle),
/// placed in the plane through `c`. `None` unless the points pin a circle of
/// plausible radius (`r_lo..r_hi`): spread both ways across the axis and with no
/// angular gap over 150 degrees round the fitted centre (points on less than a
/// half circle leave its centre free to slide).
fn circle_fit(q: &[P3], c: &P3, t: &P3, r_lo: f64, r_hi: f64) -> Option<P3> {
    if q.len() < 6 {
        return None;
    }
    let a = if t.x.abs() < 0.9 {
        P3::new(1.0, 0.0, 0.0)
    } else {
        P3::new(0.0, 1.0, 0.0)
    };
    let e1 = (a - t * a.dot(t)).normalize();
    let e2 = t.cross(&e1);
    let xy: Vec<(f64, f64)> = q
        .iter()
        .map(|p| {
            let d = p - c;
            (d.dot(&e1), d.dot(&e2))
        })
        .collect();
    // |q - m|^2 = R^2 is linear in (2 m_x, 2 m_y, R^2 - |m|^2) (Kasa's fit).
    let mut m = Matrix3::<f64>::zeros();
    let mut r = P3::zeros();
    for &(x, y) in &xy {
        let v = P3::new(x, y, 1.0);
        m += v * v.transpose();
        r += v * (x * x + y * y);
    }
    let n = xy.len() as f64;
    // Spread of the points about their mean, both ways.
    let (mx, my) = (m[(0, 2)] / n, m[(1, 2)] / n);
    let (sxx, sxy, syy) = (
        m[(0, 0)] / n - mx * mx,
        m[(0, 1)] / n - mx * my,
        m[(1, 1)] / n - my * my,
    );
    let smin = 0.5 * (sxx + syy - ((sxx - syy).powi(2) + 4.0 * sxy * sxy).sqrt());
    if smin.is_nan() || smin <= (0.15 * r_lo).powi(2) {
        return None;
    }
    let sol = m.try_inverse()? * r;
    let (cx, cy) = (0.5 * sol.x, 0.5 * sol.y);
    let rad2 = sol.z + cx * cx + cy * cy;
    if !(rad2 > r_lo * r_lo && rad2 < r_hi * r_hi) {
        return None;
    }
    let mut ang: Vec<f64> = xy.iter().map(|&(x, y)| (y - cy).atan2(x - cx)).collect();
    ang.sort_by(|a, b| a.total_cmp(b));
    let mut gap = ang[0] + std::f64::consts::TAU - ang[ang.len() - 1];
    for w in ang.windows(2) {
        gap = gap.max(w[1] - w[0]);
    }
    if gap > 150f64.to_radians() {
        return None;
    }
    Some(c + e1 * cx + e2 * cy)
}

/// One pass of the principal curve: bin voxels by arc length on `line`, take
/// centroids, correct the curvature bias, extend to the tips.
#[allow(clippy::too_many_arguments)]
fn principal_pass(
    pts: &[P3],
    wts: &[f64],
    line: &[P3],
    bin: f64,
    accept: f64,
    smooth: f64,
    baseline: f64,
    trim: f64,
    half_voxel: &[f64; 3],
    axis_dirs: &[P3; 3],
    crossings: Option<&[P3]>,
    r_lo: f64,
    r_hi: f64,
) -> Vec<P3> {
    let proj = Projector::new(line, bin / 4.0);
    let sd: Vec<(f64, f64)> = pts.iter().map(|p| proj.project(p)).collect();
    let (mut smin, mut smax) = (f64::INFINITY, f64::NEG_INFINITY);
    for (&(s, d), &w) in sd.iter().zip(wts) {
        if d <= accept && w >= 1.0 {
            smin = smin.min(s);
            smax = smax.max(s);
        }
    }
    if smax.partial_cmp(&smin) != Some(std::cmp::Ordering::Greater) {
        return line.to_vec();
    }
    let nb = (((smax - smin) / bin).round() as usize).max(2);
    let bw = (smax - smin) / nb as f64;
    let mut cnt = vec![0.0; nb];
    let mut sum = vec![P3::zeros(); nb];
    let mut ssum = vec![0.0; nb];
    let mut mom = vec![Matrix3::<f64>::zeros(); nb];
    // Bin of arc length s. On a grid, whole slices of voxels can sit exactly on a bin
    // edge (a worm along a grid axis, bins a whole number of slices), where round-off
    // alone (the axes in another order, a rotated affine) would pick the bin; the edges
    // are therefore moved off the lattice by a millionth of a bin.
    let bin_of = |s: f64| (((s - smin) / bw + 1e-6) as usize).min(nb - 1);
    for ((p, &(s, d)), &w) in pts.iter().zip(&sd).zip(wts) {
        if d > accept || s < smin || s > smax {
            continue;
        }
        let b = bin_of(s);
        cnt[b] += w;
        sum[b] += p * w;
        ssum[b] += s * w;
        mom[b] += p * p.transpose() * w;
    }
    // Anisotropic grids: boundary crossings binned the same way, one circle per bin.
    let mut xb: Vec<Vec<P3>> = vec![Vec::new(); if crossings.is_some() { nb } else { 0 }];
    if let Some(xs) = crossings {
        for q in xs {
            let (s, d) = proj.project(q);
            if d > accept || s < smin || s > smax {
                continue;
            }
            xb[bin_of(s)].push(*q);
        }
    }
    let mut cent = Vec::new();
    let mut cov = Vec::new();
    let mut sc = Vec::new();
    let mut fitted = Vec::new();
    let mut cen0 = Vec::new();
    for b in 0..nb {
        if cnt[b] >= 3.0 {
            let n = cnt[b];
            let c = sum[b] / n;
            let mut centre = c;
            let mut ok = false;
            if crossings.is_some() {
                let t = proj.tangent(ssum[b] / n);
                if let Some(f) = circle_fit(&xb[b], &c, &t, r_lo, r_hi) {
                    // A fit far from the bin's centroid (crossings of a
                    // neighbouring pass, a degenerate arc) is not trusted.
                    if (f - c).norm() < 0.5 * accept {
                        centre = f;
                        ok = true;
                    }
                }
            }
            cent.push(centre);
            cen0.push(c);
            fitted.push(ok);
            cov.push(mom[b] / n - c * c.transpose());
            sc.push(ssum[b] / n);
        }
    }
    if cent.len() < 2 {
        return line.to_vec();
    }
    // Fits and centroids are not mixed along a worm: a centroid is off by up to half
    // a slice where a fit is not, and bins alternating between the two make a zigzag
    // that the iterations and the curvature correction grow (measured: +10 % length
    // on straight grid-aligned worms at voxels h/3 x h/3 x 0.7 h). Unless 70 % of the
    // bins are pinned by a circle, this pass uses the centroids throughout; that is
    // the case of a worm lying in a slice plane with a slice through its axis, whose
    // centroid is unbiased by symmetry and whose crossings span only two directions.
    let nfit = fitted.iter().filter(|&&f| f).count();
    if (nfit as f64) < 0.7 * cent.len() as f64 {
        for i in 0..cent.len() {
            cent[i] = cen0[i];
            fitted[i] = false;
        }
    }
    // Smooth (Gaussian in arc length, width `smooth`), then remove the two biases
    // that are linear in the curvature vector kappa (pointing to the centre of the bend):
    // slabs of a bent tube are thinner on the inside, so the centroid sits M kappa
    // outside the centre, and smoothing pulls the curve smooth^2 kappa / 2 inward.
    // kappa is taken over a baseline of about 1.5 h on the smoothed curve so that
    // bin-to-bin noise is not amplified (a short stencil would make the correction an
    // anti-smoothing filter).
    let m = cent.len();
    let sig = (smooth / bw).max(1e-9);
    let reach = (3.0 * sig).ceil() as usize;
    let sm: Vec<P3> = (0..m)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(reach), (i + reach).min(m - 1));
            let mut acc = P3::zeros();
            let mut wsum = 0.0;
            for (j, c) in cent.iter().enumerate().take(hi + 1).skip(lo) {
                let x = (j as f64 - i as f64) / sig;
                let w = (-0.5 * x * x).exp();
                acc += c * w;
                wsum += w;
            }
            acc / wsum
        })
        .collect();
    // At least two bins either side: with one, bin-to-bin noise of thick bins
    // (anisotropic voxels) enters the curvature and the correction amplifies it.
    let base = ((baseline / bw).round() as usize).max(2);
    let kap: Vec<P3> = (0..m)
        .map(|i| {
            if i < base || i + base >= m {
                return P3::zeros();
            }
            let (a, b, c) = (sm[i - base], sm[i], sm[i + base]);
            // Curvature vector of the circle through a, b, c.
            let (u, v) = (a - b, c - b);
            let w = u.cross(&v);
            let w2 = w.norm_squared();
            if w2 <= 1e-300 {
                return P3::zeros();
            }
            let centre = b + (v * u.norm_squared() - u * v.norm_squared()).cross(&w) / (2.0 * w2);
            let r = centre - b;
            r / r.norm_squared()
        })
        .collect();
    let mut out: Vec<P3> = (0..m)
        .map(|i| {
            let m_kap = if fitted[i] {
                P3::zeros()
            } else {
                cov[i] * kap[i]
            };
            let mut corr = m_kap - kap[i] * (0.5 * smooth * smooth);
            let cap = 0.5 * cov[i].trace().max(0.0).sqrt();
            if corr.norm() > cap {
                corr *= cap / corr.norm();
            }
            sm[i] + corr
        })
        .collect();
    // Tips. A slab near a blunt end, tilted by any small error of the curve, takes
    // more of the end face on one side and pulls the centroid sideways, which tilts
    // the curve further: the last `trim` of centroids is therefore dropped and the
    // curve continued straight along the tangent of the next 1.5 h, by the length
    // the end's voxel count implies.
    let keep: Vec<usize> = (0..m)
        .filter(|&i| sc[i] >= smin + trim && sc[i] <= smax - trim)
        .collect();
    if keep.len() >= 3 {
        out = keep.iter().map(|&i| out[i]).collect();
    }
    // Half a voxel's extent along t: the index axes' world directions `axis_dirs`
    // (not the world axes, which an oblique or rotated affine turns away from them).
    let half_along = |t: &P3| {
        (0..3)
            .map(|a| t.dot(&axis_dirs[a]).abs() * half_voxel[a])
            .sum::<f64>()
    };
    let n = out.len();
    if n >= 2 {
        let reach_pt = |from_end: bool| -> P3 {
            let mut acc = 0.0;
            for j in 1..n {
                let (i0, i1) = if from_end {
                    (n - j, n - 1 - j)
                } else {
                    (j - 1, j)
                };
                acc += (out[i1] - out[i0]).norm();
                if acc >= 1.5 * trim.max(bw) {
                    return out[i1];
                }
            }
            if from_end {
                out[0]
            } else {
                out[n - 1]
            }
        };
        let t0 = (out[0] - reach_pt(false)).normalize();
        let t1 = (out[n - 1] - reach_pt(true)).normalize();
        let s_first = if keep.len() >= 3 { sc[keep[0]] } else { sc[0] };
        let s_last = if keep.len() >= 3 {
            sc[*keep.last().expect("nonempty")]
        } else {
            sc[m - 1]
        };
        // Length of each end piece from its volume: the inside voxels beyond the
        // last kept centroid divided by the voxels per unit length just inside it.
        // Unlike the farthest projection this does not grow when the curve's end
        // is tilted against a blunt end face.
        let span = 2.0 * trim.max(bw);
        let count = |lo: f64, hi: f64| {
            sd.iter()
                .zip(wts)
                .filter(|(&(s, d), &w)| w >= 1.0 && d <= accept && s >= lo && s < hi)
                .count() as f64
        };
        let end_length = |beyond: f64, inside: f64| {
            if inside > 0.0 {
                beyond / (inside / span)
            } else {
                0.0
            }
        };
        // Anisotropic grids: a coarse slice at the window's edge is all in or all
        // out of a count, so the end length jumps by a slice (h at h/3 x h/3 x h)
        // with the slice phase. Each voxel is counted instead by the part of its
        // extent along the end tangent that falls in the window (its partial volume).
        let frac_count = |lo: f64, hi: f64, ha: f64| {
            sd.iter()
                .zip(wts)
                .filter(|(&(_, d), &w)| w >= 1.0 && d <= accept)
                .map(|(&(s, _), _)| ((s + ha).min(hi) - (s - ha).max(lo)).max(0.0) / (2.0 * ha))
                .sum::<f64>()
        };
        let (ext0, ext1) = if crossings.is_some() {
            let (h0, h1) = (half_along(&t0), half_along(&t1));
            (
                end_length(
                    frac_count(f64::NEG_INFINITY, s_first, h0),
                    frac_count(s_first, s_first + span, h0),
                ),
                end_length(
                    frac_count(s_last, f64::INFINITY, h1),
                    frac_count(s_last - span, s_last, h1),
                ),
            )
        } else {
            (
                end_length(
                    count(f64::NEG_INFINITY, s_first),
                    count(s_first, s_first + span),
                ),
                end_length(count(s_last, f64::INFINITY), count(s_last - span, s_last)),
            )
        };
        let _ = (smin, smax);
        if t0.iter().all(|v| v.is_finite()) && ext0 > 0.0 {
            out.insert(0, out[0] + t0 * ext0);
        }
        if t1.iter().all(|v| v.is_finite()) && ext1 > 0.0 {
            let last = out[out.len() - 1];
            out.push(last + t1 * ext1);
        }
    }
    out
}

/// Principal axis coordinate of a point set (Lanczos start vector).
fn principal_axis_coordinate(pts: &[P3]) -> Vec<f64> {
    let n = pts.len() as f64;
    let c: P3 = pts.iter().sum::<P3>() / n;
    let mut m = Matrix3::zeros();
    for p in pts {
        let d = p - c;
        m += d * d.transpose();
    }
    let e = m.symmetric_eigen();
    let imax = (0..3)
        .max_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]))
        .expect("3");
    let ax: P3 = e.eigenvectors.column(imax).into();
    let mut x: Vec<f64> = pts.iter().map(|p| (p - c).dot(&ax)).collect();
    // The eigenvector's sign is the solver's choice and changes with the order of
    // the coordinates; the third moment fixes it from the points themselves.
    if x.iter().map(|v| v * v * v).sum::<f64>() < 0.0 {
        x.iter_mut().for_each(|v| *v = -*v);
    }
    x
}

/// What [`fit_label`] records when it chains a core piece whose end `b` lies `d`
/// from the chain's end `a`: how much of the straight bridge runs outside the
/// label's voxels (`set`), sampled every half of the finest spacing `a_min`.
/// Coarse voxels break a clean core into beads whose bridges stay inside the label;
/// a gap in the segmentation shows as bridge outside it. The turn is measured on the
/// final centreline ([`turn_at`]): the pieces' own ends are a few cluster centres,
/// whose direction says little (a straight worm cut by h/2 gave 63 degrees).
fn chained_gap(
    a: P3,
    b: P3,
    h0: f64,
    grid: &Grid,
    set: &HashSet<[u32; 3], VoxelHash>,
    a_min: f64,
) -> super::join::ChainedGap {
    let d = (b - a).norm();
    let n = ((d / (0.5 * a_min)).ceil() as usize).max(1);
    let outside = match grid.affine.try_inverse() {
        Some(inv) => (0..n)
            .filter(|&k| {
                let q = a + (b - a) * ((k as f64 + 0.5) / n as f64);
                let v = inv * nalgebra::Vector4::new(q.x, q.y, q.z, 1.0);
                let idx = [v.x, v.y, v.z].map(|c| c.round());
                !(idx.iter().all(|&c| c >= 0.0 && c <= u32::MAX as f64)
                    && set.contains(&idx.map(|c| c as u32)))
            })
            .count(),
        None => 0,
    };
    let (gap_h, outside_h) = if h0 > 0.0 {
        (d / h0, d * outside as f64 / n as f64 / h0)
    } else {
        (0.0, 0.0)
    };
    super::join::ChainedGap {
        gap: d,
        gap_h,
        outside_h,
        angle_deg: f64::NAN,
        core_held: false,
    }
}

/// Turn of centreline `line` at its point nearest `m`: the angle between the chords
/// `base` of arc length behind and ahead of it (0 = straight), degrees.
fn turn_at(line: &[P3], m: P3, base: f64) -> f64 {
    let Some(i) = (0..line.len()).min_by(|&a, &b| {
        (line[a] - m)
            .norm_squared()
            .total_cmp(&(line[b] - m).norm_squared())
    }) else {
        return f64::NAN;
    };
    let walk = |step: isize| {
        let (mut j, mut acc) = (i as isize, 0.0);
        while acc < base {
            let k = j + step;
            if k < 0 || k as usize >= line.len() {
                break;
            }
            acc += (line[k as usize] - line[j as usize]).norm();
            j = k;
        }
        line[j as usize]
    };
    let (u, v) = (line[i] - walk(-1), walk(1) - line[i]);
    if u.norm() == 0.0 || v.norm() == 0.0 {
        return f64::NAN;
    }
    (u.dot(&v) / (u.norm() * v.norm()))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// Confidence of a label whose merged passes were refitted by the forward model and
/// whose forward check fails: the refit beats the zigzag on the reference labels
/// but was wrong on about half of the held-out shapes it accepts (BENCHMARKS.md), so
/// without the check's support it is reported as a guess, not a resolved worm.
const REFIT_CONFIDENCE: f64 = 0.5;

/// Fit the centreline of one label.
pub fn fit_label(
    label: i64,
    voxels: &[[u32; 3]],
    grid: &Grid,
    opts: &CentrelineOptions,
) -> Result<LabelFit> {
    let mut diag = LabelDiagnostics {
        label,
        n_voxels: voxels.len(),
        island_voxels_removed: 0,
        pinholes_filled: 0,
        n_core_voxels: 0,
        core_fraction_used: 0.0,
        n_landmarks: 0,
        n_clusters: 0,
        core_pieces: 0,
        pieces_chained: 0,
        radius_used: 0.0,
        radius_from_volume: 0.0,
        length: 0.0,
        length_from_volume: 0.0,
        n_points: 0,
        rms_voxel_distance: 0.0,
        rms_ratio: 0.0,
        far_voxel_fraction: 0.0,
        lambda1: 0.0,
        lambda2: 0.0,
        eigen_gap_ratio: 0.0,
        lanczos_steps: 0,
        cut_ends: Vec::new(),
        piece: None,
        strand: None,
        chained_gaps: Vec::new(),
        component: None,
        junctions: Vec::new(),
        confidence: None,
        joined_from: Vec::new(),
        forward: None,
        warnings: Vec::new(),
    };
    let skip = |mut diag: LabelDiagnostics, why: String| {
        diag.warnings.push(why);
        Ok(LabelFit {
            points: None,
            diag,
            unchained: Vec::new(),
        })
    };
    if voxels.len() < opts.min_voxels {
        return skip(
            diag,
            format!(
                "label {label}: only {} voxels (< {}), skipped",
                voxels.len(),
                opts.min_voxels
            ),
        );
    }
    // Islands.
    let comps = connected_components(voxels);
    let big = comps[0].len();
    let mut kept: Vec<[u32; 3]> = Vec::with_capacity(voxels.len());
    for c in &comps {
        if c.len() as f64 >= opts.island_fraction * big as f64 {
            kept.extend_from_slice(c);
        } else {
            diag.island_voxels_removed += c.len();
        }
    }
    // Holes the label encloses (pinholes, and cavities up to a ball of radius h) are
    // the worm's: a clean tube has none, and each would be a zero of the distance
    // transform inside it.
    let (holes, _) = super::separate::enclosed_holes(&kept, grid, opts.worm_radius);
    diag.pinholes_filled = holes.len();
    kept.extend(holes);
    let pts: Vec<P3> = kept
        .iter()
        .map(|v| grid.world(v[0] as f64, v[1] as f64, v[2] as f64))
        .collect();
    // Exact EDT to the label's 6-neighbour background shell.
    let DistanceTransform {
        depth: dt,
        shell_world: shell_w,
        set,
        ..
    } = distance_transform(&kept, grid);
    let sp = grid.spacing();
    let a_min = sp.iter().cloned().fold(f64::INFINITY, f64::min);
    let a_max = sp.iter().cloned().fold(0.0, f64::max);
    let h0 = match opts.worm_radius {
        Some(h) => h,
        None => {
            // The deepest voxels' depth (98th percentile, less half a voxel) is the
            // radius of a clean tube, but a rough surface only lowers it: each boundary
            // voxel flipped out is a dent that brings the nearest background a voxel
            // closer to the axis, while one flipped in pushes nothing out. At 10 %
            // flipped every axis voxel has a dent within reach, h came out 15-25 %
            // low, and the core, bins and smoothing scaled by it made a wiggling curve
            // (voxels h/4: lengths +6-15 %, 0.2 h RMS; BENCHMARKS.md). The same
            // estimate on a 3 x 3 x 3 majority vote of the voxels, which removes
            // single-voxel flips, gives the clean value back; on a clean tube the
            // vote only shaves the staircase, so the larger of the two is kept and a
            // clean label's radius is unchanged.
            let h_of = |d: &[f64]| {
                (crate::numbers::quantile(d, 0.98).unwrap_or(0.0) - 0.5 * a_min).max(a_min)
            };
            let voted = super::separate::majority_vote(&kept);
            let h_voted = if voted.is_empty() {
                0.0
            } else {
                h_of(&distance_transform(&voted, grid).depth)
            };

            h_of(&dt).max(h_voted)
        }
    };
    diag.radius_used = h0;
    // Core, landmarks.
    // Coarse voxels (h/2 and up) break a deep core into beads; lower the depth
    // (down to 0.35 h) until the core falls into at most 3 pieces of 3+ voxels.
    let mut fraction = opts.core_fraction;
    let core = loop {
        let thr = fraction * h0 + 0.5 * a_min;
        let core: Vec<usize> = (0..pts.len()).filter(|&i| dt[i] >= thr).collect();
        let core_vox: Vec<[u32; 3]> = core.iter().map(|&i| kept[i]).collect();
        let pieces = connected_components(&core_vox)
            .iter()
            .filter(|c| c.len() >= 3)
            .count();
        if pieces <= 3 || fraction <= 0.35 || fraction - 0.15 < 0.0 {
            break core;
        }
        fraction = (fraction - 0.15).max(0.35);
    };
    diag.core_fraction_used = fraction;
    diag.n_core_voxels = core.len();
    // Landmark cells are laid out in the voxel frame (cell edges at multiples of
    // `cell` along each index axis, in world length), not along the world axes: the
    // same voxels under a rotated or sheared affine then fall into the same cells,
    // and the fit rotates with the affine instead of changing (a world-aligned grid
    // cut the same worm differently once the affine turned, which moved lengths by
    // up to 2 % at h/2.5).
    let cell = opts.landmark_spacing * h0;
    let mut cells: BTreeMap<[i64; 3], (P3, usize)> = BTreeMap::new();
    for &i in &core {
        let p = pts[i];
        let v = kept[i];
        let key = [0, 1, 2].map(|a| (v[a] as f64 * sp[a] / cell).floor() as i64);
        let e = cells.entry(key).or_insert((P3::zeros(), 0));
        e.0 += p;
        e.1 += 1;
    }
    let lm0: Vec<P3> = cells.values().map(|(s, n)| s / *n as f64).collect();
    // The landmarks are put in an order of their own (along their principal axis)
    // rather than the cells' index order: the graph coarsening below grows clusters
    // greedily in this order, and an order that follows the index axes would make
    // the fit of a volume depend on which index axis is which (measured: a tangle
    // with coarse x and the same tangle permuted to coarse z differed by up to
    // 0.37 h on a worm; in this order they agree to round-off).
    let ax0 = principal_axis_coordinate(&lm0);
    let mut lorder: Vec<usize> = (0..lm0.len()).collect();
    // Quantised, so that landmarks level along the axis (a grid's symmetries make
    // many) keep their cell order instead of being swapped by round-off.
    let quantum = 1e-9 * cell;
    let akey: Vec<i64> = ax0.iter().map(|a| (a / quantum).round() as i64).collect();
    lorder.sort_by(|&a, &b| akey[a].cmp(&akey[b]).then(a.cmp(&b)));
    let cvals: Vec<(P3, usize)> = cells.values().copied().collect();
    let lm: Vec<P3> = lorder.iter().map(|&o| lm0[o]).collect();
    let lw: Vec<f64> = lorder.iter().map(|&o| cvals[o].1 as f64).collect();
    diag.n_landmarks = lm.len();
    if lm.len() < 5 {
        return skip(
            diag,
            format!(
                "label {label}: {} voxels but no tube core (only {} landmarks): too small or too thin to fit, skipped",
                voxels.len(),
                lm.len()
            ),
        );
    }
    // Connect at least the grid's own 26-neighbours (the voxel diagonal), so the
    // landmark graph is never more fragmented than the core voxels themselves.
    let diag_len = (sp[0] * sp[0] + sp[1] * sp[1] + sp[2] * sp[2]).sqrt();
    let r_conn = (0.75 * h0).max(1.05 * diag_len).max(1.8 * cell);
    let sigma = opts.kernel_width * h0;
    let full = knn_kernel(&lm, opts.k, sigma, r_conn);
    let (nc, comp) = full.components();
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); nc];
    for (i, &c) in comp.iter().enumerate() {
        members[c].push(i);
    }
    // Fragments of a few landmarks still carry the worm (coarse voxels break the
    // core); they are ordered along their axis and chained below.
    members.retain(|m| m.len() >= 2);
    members.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    diag.core_pieces = members.len();
    if members.is_empty() {
        return skip(
            diag,
            format!("label {label}: core too fragmented to fit, skipped"),
        );
    }
    // Coarse-grain the landmark graph (clusters of `cluster_size` h grown along its
    // edges) and order each piece by the diffusion coordinate of its clusters.
    let (cl, cen, cw, coarse) = super::diffmap::coarsen(
        &lm,
        &lw,
        &full,
        opts.cluster_size * h0,
        sigma.max(opts.cluster_size * h0),
    );
    let mut pieces: Vec<Vec<P3>> = Vec::new();
    for (pi, mem) in members.iter().enumerate() {
        let mut nodes: Vec<usize> = mem.iter().map(|&i| cl[i]).collect();
        nodes.sort_unstable();
        nodes.dedup();
        let sub_pts: Vec<P3> = nodes.iter().map(|&c| cen[c]).collect();
        if nodes.len() < 4 {
            // Too small for a spectrum: order along the principal axis.
            let pts_l: Vec<P3> = mem.iter().map(|&i| lm[i]).collect();
            let ax = principal_axis_coordinate(&pts_l);
            let mut order: Vec<usize> = (0..pts_l.len()).collect();
            order.sort_by(|&a, &b| ax[a].total_cmp(&ax[b]).then(a.cmp(&b)));
            let poly: Vec<P3> = order.iter().map(|&o| pts_l[o]).collect();
            if poly.len() >= 2 && pieces.is_empty() && pi == 0 {
                diag.n_clusters = nodes.len();
            }
            if poly.len() >= 2 {
                pieces.push(poly);
            }
            continue;
        }
        let sub = coarse.subgraph(&nodes);
        // The axis coordinate plus a little of its square: a mirror-symmetric cloud
        // would otherwise keep the symmetric modes out of the Krylov space and the
        // reported lambda_2 would be the third mode.
        let ax = principal_axis_coordinate(&sub_pts);
        let scale = ax.iter().fold(0.0f64, |m, a| m.max(a.abs())).max(1e-300);
        let start: Vec<f64> = ax.iter().map(|a| a + 0.2 * a * a / scale).collect();
        let mut dc = diffusion_coordinate(&sub, &start, opts.max_lanczos)?;
        // The eigenvector's sign is arbitrary too: orient it with the start vector.
        if dc.phi.iter().zip(&ax).map(|(p, a)| p * a).sum::<f64>() < 0.0 {
            dc.phi.iter_mut().for_each(|p| *p = -*p);
        }
        if pi == 0 {
            diag.lambda1 = dc.lambda1;
            diag.lambda2 = dc.lambda2;
            diag.eigen_gap_ratio = dc.gap_ratio();
            diag.lanczos_steps = dc.lanczos_steps;
            diag.n_clusters = nodes.len();
        }
        let mut order: Vec<usize> = (0..nodes.len()).collect();
        order.sort_by(|&a, &b| dc.phi[a].total_cmp(&dc.phi[b]).then(a.cmp(&b)));
        let _ = &cw;
        let poly: Vec<P3> = order.iter().map(|&o| sub_pts[o]).collect();
        if poly.len() >= 2 {
            pieces.push(poly);
        }
    }
    if pieces.is_empty() {
        return skip(diag, format!("label {label}: no orderable core, skipped"));
    }
    // Chain pieces by nearest ends.
    let mut chain = pieces.remove(0);
    let mut bridges: Vec<P3> = Vec::new();
    diag.pieces_chained = 1;
    loop {
        let mut best: Option<(f64, usize, bool, bool)> = None;
        for (pi, p) in pieces.iter().enumerate() {
            for (rev_piece, pe) in [(false, p[0]), (true, *p.last().expect("nonempty"))] {
                for (at_end, ce) in [(false, chain[0]), (true, *chain.last().expect("nonempty"))] {
                    let d = (pe - ce).norm();
                    if best.map_or(true, |b| d < b.0) {
                        best = Some((d, pi, rev_piece, at_end));
                    }
                }
            }
        }
        match best {
            Some((d, pi, rev_piece, at_end)) if d <= opts.join_gap * h0 => {
                let mut p = pieces.remove(pi);
                let ce = if at_end {
                    chain[chain.len() - 1]
                } else {
                    chain[0]
                };
                let pe = if rev_piece { p[p.len() - 1] } else { p[0] };
                diag.chained_gaps
                    .push(chained_gap(ce, pe, h0, grid, &set, a_min));
                bridges.push((ce + pe) * 0.5);
                // p starts at the end nearest the chain when appended at the chain's end.
                if at_end {
                    if rev_piece {
                        p.reverse();
                    }
                    chain.extend(p);
                } else {
                    if !rev_piece {
                        p.reverse();
                    }
                    p.extend(chain);
                    chain = p;
                }
                diag.pieces_chained += 1;
            }
            _ => break,
        }
    }
    let mut unchained: Vec<Vec<P3>> = Vec::new();
    if !pieces.is_empty() {
        let lens: Vec<String> = pieces
            .iter()
            .map(|p| format!("{:.3}", polyline_length(p)))
            .collect();
        // The chain grows from the piece with the most landmarks, which need not be
        // the longest: say which one was kept.
        diag.warnings.push(format!(
            "label {label}: {} core piece(s) of length {} could not be chained to the worm (ends over {} h apart): two worms, a branch or a gap in one label? The chain kept is {:.3} long",
            pieces.len(),
            lens.join(", "),
            opts.join_gap,
            polyline_length(&chain)
        ));
        let long: Vec<Vec<P3>> = pieces
            .iter()
            .filter(|p| polyline_length(p) >= 2.0 * h0)
            .cloned()
            .collect();
        if !long.is_empty() {
            unchained.push(chain.clone());
            unchained.extend(long);
        }
    }
    // Principal-curve refinement with all voxels.
    // A bin of voxel centroids must hold at least one voxel layer whatever the
    // worm's direction, or coarse slices would turn into a staircase: 1.1 x the
    // largest spacing. On anisotropic grids (a spacing over 1.5 x the smallest) each
    // bin's centre comes instead from a circle fitted to the boundary crossings
    // along the fine axes (below, [`circle_fit`]), which do not staircase, and the
    // bin can be thinner, so that tight bends are not rounded: 0.8 x the coarse
    // spacing, and at least 2.2 fine spacings (two rows of crossings, or bins
    // alternate between one and two rows and between fitted and not). Measured on
    // h/3 x h/3 x h (BENCHMARKS.md): floors of 0.8-0.9 keep every worm of every
    // test tangle within 0.2 h; 0.6-0.75 lets flat, grid-aligned worms drift by
    // 5 % in length; 1.1 and up rounds the generated tangles' bends (0.25-0.36 h).
    // Without the 2.2 fine spacings, h/3 x h/3 x 0.6 h gave 0.30 h (with: 0.12 h).
    let anisotropic = a_max > 1.5 * a_min;
    let bin = (opts.bin_width * h0).max(if anisotropic {
        (0.8 * a_max).max(2.2 * a_min)
    } else {
        1.1 * a_max
    });
    // Boundary crossings: midpoints between an inside voxel and its outside
    // neighbour along a fine axis, each within half a fine voxel of the surface.
    // Crossings along the coarse axis (up to half a slice off) are left out.
    let mut crossings: Vec<P3> = Vec::new();
    if anisotropic {
        for v in &kept {
            for (ax, dlt) in [(0usize, -1i64), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1)] {
                if sp[ax] > 1.5 * a_min {
                    continue;
                }
                let mut n = [v[0] as i64, v[1] as i64, v[2] as i64];
                n[ax] += dlt;
                let inside = n.iter().all(|&c| c >= 0 && c <= u32::MAX as i64)
                    && set.contains(&[n[0] as u32, n[1] as u32, n[2] as u32]);
                if !inside {
                    let mut f = [v[0] as f64, v[1] as f64, v[2] as f64];
                    f[ax] += 0.5 * dlt as f64;
                    crossings.push(grid.world(f[0], f[1], f[2]));
                }
            }
        }
    }
    let half_voxel = [0.5 * sp[0], 0.5 * sp[1], 0.5 * sp[2]];
    let axis_dirs = [0, 1, 2].map(|c| {
        let a = &grid.affine;
        P3::new(a[(0, c)], a[(1, c)], a[(2, c)]) / sp[c]
    });
    // Voxel centres sample the worm's indicator function; counting the background
    // shell with weight 1/2 puts the boundary halfway between inside and outside
    // samples (the trapezoid rule), which removes most of the centroid bias of
    // coarse slices (voxels h thick along z).
    let mut all_pts = pts.clone();
    all_pts.extend(shell_w.iter().map(|q| P3::new(q[0], q[1], q[2])));
    let mut wts = vec![1.0; pts.len()];
    wts.resize(all_pts.len(), opts.shell_weight);
    let mut line = resample(&chain, bin);
    for _ in 0..opts.iterations.max(1) {
        // Voxels farther than 2 h from the current curve are not this pass's (stray
        // islands, a second worm); nearest-point assignment already separates passes
        // that touch.
        let accept = 2.0 * h0;
        let next = principal_pass(
            &all_pts,
            &wts,
            &line,
            bin,
            accept,
            opts.smooth * h0,
            1.5 * h0,
            h0,
            &half_voxel,
            &axis_dirs,
            if anisotropic { Some(&crossings) } else { None },
            0.6 * h0,
            1.8 * h0,
        );
        line = resample(&next, bin);
    }
    let mut out = resample(&line, opts.spacing * h0);
    let mut refitted = false;
    let mut refit_record: Option<super::forward::RefitRecord> = None;
    // Anisotropic grids: the crossings' circle leaves the centre off by up to a
    // quarter slice along the coarse axis where the slice phase is steady (a worm
    // along a grid axis); the voxels themselves pin it closer ([`super::subvoxel`]).
    // Isotropic volumes do not take this path and keep their output bit for bit.
    if anisotropic {
        let shell_pts: Vec<P3> = shell_w.iter().map(|q| P3::new(q[0], q[1], q[2])).collect();
        // The label's radius from its volume and the curve's length, and whether its
        // voxels lie about the curve as a round tube's do (the rms ratio of the
        // diagnostics below at most 1.1).
        let tube_about = |curve: &[P3]| {
            let len = polyline_length(curve);
            let r = (pts.len() as f64 * grid.voxel_volume() / (std::f64::consts::PI * len)).sqrt();
            let proj = Projector::new(curve, 0.25 * h0);
            let ms = pts.iter().map(|p| proj.project(p).1.powi(2)).sum::<f64>() / pts.len() as f64;
            (
                r,
                r.is_finite() && r > 0.0 && ms.sqrt() / (r / std::f64::consts::SQRT_2) <= 1.1,
            )
        };
        let (r, tube) = tube_about(&out);
        // Only where the label is one round tube about the curve: passes merged in
        // the volume (the rms test below, before it is run on the final curve) are
        // no tube, and moving the zigzag through them across itself lengthened the
        // touching coil at coarse x from +26 % to +35 %.
        if tube {
            // The coarse index axis and the next.
            let c = super::forward::coarse_axis(grid);
            let frame = [axis_dirs[c], axis_dirs[(c + 1) % 3]];
            out =
                super::subvoxel::refine_across(&out, &pts, &shell_pts, r, opts.smooth * h0, frame);
        } else if let Some(rf) = super::forward::refine_merged(&kept, grid, &out, h0) {
            // Passes merged across the coarse axis: the slices still see them apart,
            // and a path that predicts the voxels better than the zigzag (module
            // `forward`) replaces it where the label is then one tube about it.
            let best = rf.best().map(|b| b.fit.curve.clone());
            let chosen = rf
                .best()
                .and_then(|b| rf.candidates.iter().position(|c| std::ptr::eq(c, b)));
            let tries = rf
                .candidates
                .iter()
                .map(|c| super::forward::RefitTry {
                    lift: c.lift,
                    radius: c.fit.radius,
                    misfit: c.fit.misfit.fraction(),
                    distance_to_chosen: best.as_ref().map(|b| {
                        let m = super::metrics::compare_curves(&c.fit.curve, b, 0.25 * h0, h0);
                        m.rms_rec_to_true.max(m.rms_true_to_rec) / h0
                    }),
                })
                .collect();
            let mut rec = super::forward::RefitRecord {
                accepted: false,
                reason: "no candidate mispredicts fewer voxels than the fit before it".into(),
                zigzag_misfit: rf.current,
                chosen,
                candidates: tries,
            };
            if let Some(b) = best {
                let cand = resample(&b, opts.spacing * h0);
                if tube_about(&cand).1 {
                    out = cand;
                    refitted = true;
                    rec.accepted = true;
                    rec.reason = "accepted".into();
                } else {
                    rec.reason =
                        "the label is no tube about the refitted curve (rms ratio over 1.1)".into();
                }
            }
            refit_record = Some(rec);
        }
    }
    // Diagnostics on the final curve.
    if anisotropic {
        let c = super::forward::candidates(&kept, grid, 1.5 * 1.4 * h0);
        let (r, m) = super::forward::best_radius(&out, &c, h0);
        let wins = super::forward::misfit_windows(&out, &c, r, 4.0 * r, 20);
        let worst = wins.into_iter().fold(0.0, f64::max);
        let floor_misfit = super::forward::clean_tube_misfit_along(grid, &out, r, 0.2 * r);
        diag.forward = floor_misfit
            .is_finite()
            .then(|| super::forward::ForwardCheck {
                misfit: m.fraction(),
                radius: r,
                worst_window: worst,
                floor_misfit,
                refit: refit_record.take(),
            });
    }
    // Whether the voxels show the path wrong somewhere: a window of about 4 R along
    // the worm where the tube about the curve mispredicts more voxels than a clean
    // tube with its axis off by the floor's 0.2 R does on this grid
    // ([`super::forward::clean_tube_misfit_along`]). The threshold is the voxel
    // geometry's, not a shape's; a path through merged passes can still be wrong
    // at fewer mispredictions than that (the forward model cannot see a wiggle
    // inside the merged solid), so this catches a part, not all.
    let excess = diag
        .forward
        .as_ref()
        .map(|f| (f.worst_window, f.floor_misfit))
        .filter(|(w, fl)| fl.is_finite() && w > fl);
    // A refitted label stays uncertain unless that check clears it: on held-out
    // shapes (BENCHMARKS.md, "Held-out shapes") 8 of the 14 accepted refits were
    // wrong at rms ratios (1.06-1.10) that the right ones (1.01-1.02) do not
    // clearly separate, and every one of the 8 had a window over the clean tube's.
    if refitted {
        if let Some((w, fl)) = excess {
            diag.confidence = Some(REFIT_CONFIDENCE);
            diag.warnings.push(format!(
                "label {label}: passes of the worm merged in the volume across the coarse axis; its path was refitted to the voxels the slices still see apart (module `forward`), but over a stretch of about 4 R its tube mispredicts {:.0} % of the voxels, more than the {:.0} % a clean tube with its axis 0.2 R off does on this grid, so the path and length are uncertain here (confidence {REFIT_CONFIDENCE:.2})",
                100.0 * w,
                100.0 * fl
            ));
        }
    } else if let Some((w, fl)) = excess {
        // Not flagged by the rms ratio below (a path can take a wrong turn inside a
        // tube-shaped label, e.g. a coil tilted against the coarse axis), but the
        // voxels say the path is off by more than the floor somewhere: confidence 1
        // at the clean tube's misfit, 0 at twice it.
        let conf = ((2.0 * fl - w) / fl).clamp(0.0, 1.0);
        diag.confidence = Some(diag.confidence.map_or(conf, |c: f64| c.min(conf)));
        diag.warnings.push(format!(
            "label {label}: over a stretch of about 4 R its tube mispredicts {:.0} % of the voxels, more than the {:.0} % a clean tube with its axis 0.2 R off does on this grid: the path may be wrong there (passes closer than a slice across the coarse axis?), so it is uncertain (confidence {conf:.2})",
            100.0 * w,
            100.0 * fl
        ));
    }
    let proj = Projector::new(&out, 0.25 * h0);
    let dists: Vec<f64> = pts.iter().map(|p| proj.project(p).1).collect();
    let len = polyline_length(&out);
    let vol = pts.len() as f64 * grid.voxel_volume();
    diag.length = len;
    diag.n_points = out.len();
    diag.radius_from_volume = (vol / (std::f64::consts::PI * len)).sqrt();
    diag.rms_voxel_distance =
        (dists.iter().map(|d| d * d).sum::<f64>() / dists.len() as f64).sqrt();
    diag.rms_ratio = diag.rms_voxel_distance / (diag.radius_from_volume / std::f64::consts::SQRT_2);
    // "Far" is judged against the larger of the two radius estimates: a rough
    // (noisy) boundary lowers the distance-transform estimate, not the volume one.
    let h_far = h0.max(diag.radius_from_volume);
    diag.far_voxel_fraction =
        dists.iter().filter(|&&d| d > 1.5 * h_far).count() as f64 / dists.len() as f64;
    if diag.far_voxel_fraction > 0.05 {
        diag.warnings.push(format!(
            "label {label}: {:.0} % of voxels lie farther than 1.5 h from the centreline: two worms or a branch in one label?",
            100.0 * diag.far_voxel_fraction
        ));
    }
    diag.length_from_volume = vol / (std::f64::consts::PI * h0 * h0);
    // Passes of a worm that touch across the coarse axis with less than a slice of
    // background between them merge in the volume: no voxel tells them apart, and
    // the fit zigzags through the merged solid (BENCHMARKS.md, "Any coarse axis").
    // Its voxels then lie farther from the curve than a tube's do (rms_ratio about 1
    // for every clean worm measured, 1.2-1.4 for the merged ones) and the curve
    // comes out longer than its volume implies. The curve is kept, but says so:
    // a warning with both lengths, and a confidence falling from 1 at a ratio of
    // 1.1 to 0 at 1.3.
    if diag.rms_ratio > 1.1 {
        let conf = ((1.3 - diag.rms_ratio) / 0.2).clamp(0.0, 1.0);
        diag.confidence = Some(diag.confidence.map_or(conf, |c: f64| c.min(conf)));
        diag.warnings.push(format!(
            "label {label}: the voxels lie {:.2} x as far from the centreline as in a tube (about 1 when clean), and its length {len:.3} is {:+.0} % of the {:.3} its volume implies at radius {h0:.3}: passes of the worm that touch may have merged in the volume (a contact thinner than a slice along a coarse axis cannot be seen), so the path and length are uncertain here (confidence {:.2})",
            diag.rms_ratio,
            100.0 * (len / diag.length_from_volume - 1.0),
            diag.length_from_volume,
            diag.confidence.unwrap_or(0.0)
        ));
    }
    if len < 4.0 * h0 {
        diag.warnings.push(format!(
            "label {label}: blob too short to have a direction (length {len:.3} < 4 h = {:.3})",
            4.0 * h0
        ));
    }
    let ends = (out[0] - out[out.len() - 1]).norm();
    if len > 8.0 * h0 && ends < 2.5 * h0 {
        diag.warnings.push(format!(
            "label {label}: the ends are {ends:.3} apart for a length of {len:.3}: closed loop?"
        ));
    } else if diag.core_pieces == 1 && diag.eigen_gap_ratio < 1.8 && len > 8.0 * h0 {
        diag.warnings.push(format!(
            "label {label}: diffusion eigen-gap ratio {:.2} (a tube gives ~4): closed loop or branch?",
            diag.eigen_gap_ratio
        ));
    }
    for (g, &m) in diag.chained_gaps.iter_mut().zip(&bridges) {
        g.angle_deg = turn_at(&out, m, 1.5 * h0);
        // Coarse voxels break a clean core into beads whose bridges stay inside the
        // label; a bridge that leaves the voxels for more than a voxel crosses a
        // gap in the segmentation.
        if g.outside_h * h0 > a_max {
            diag.warnings.push(format!(
                "label {label}: the fit chained two pieces of the worm across a break in the label's voxels ({:.2} h of the bridge outside them, the cores {:.2} h apart, the centreline turning {:.0} deg there): a gap in the segmentation, or two worms end to end? See chained_gaps in labels",
                g.outside_h, g.gap_h, g.angle_deg
            ));
        }
    }
    // A gap narrower than the landmark graph's reach leaves the core in one piece
    // and is bridged without a chaining step: it shows only as a stretch of the
    // fitted centreline outside the voxels, which no clean tube has.
    for (mid, run) in super::join::voxel_breaks(&out, grid, &set, a_min) {
        let known = diag
            .chained_gaps
            .iter()
            .zip(&bridges)
            .any(|(g, b)| (b - mid).norm() <= 0.5 * g.gap + h0);
        if known {
            continue;
        }
        let angle = turn_at(&out, mid, 1.5 * h0);
        diag.chained_gaps.push(super::join::ChainedGap {
            gap: run,
            gap_h: run / h0,
            outside_h: run / h0,
            angle_deg: angle,
            core_held: true,
        });
        diag.warnings.push(format!(
            "label {label}: the centreline runs {:.3} ({:.2} h) outside the label's voxels where the core held together (a gap in the segmentation narrower than the core's reach), bridged straight on (turning {angle:.0} deg): see chained_gaps in labels",
            run,
            run / h0
        ));
    }
    Ok(LabelFit {
        points: Some(out),
        diag,
        unchained,
    })
}

#[cfg(test)]
mod tests {
    use super::super::separate::majority_vote;
    use std::collections::HashSet;

    /// The box-sum vote against the count done voxel by voxel, on a random blob that
    /// touches index 0 (where neighbours at -1 must not exist).
    #[test]
    fn majority_vote_is_the_27_voxel_count() {
        let mut x: u64 = 12345;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 33) as u32
        };
        let mut vox: Vec<[u32; 3]> = Vec::new();
        for i in 0..9u32 {
            for j in 0..7u32 {
                for k in 0..6u32 {
                    if next() % 100 < 60 {
                        vox.push([i, j, k]);
                    }
                }
            }
        }
        let set: HashSet<[u32; 3]> = vox.iter().copied().collect();
        let mut want: Vec<[u32; 3]> = Vec::new();
        for i in 0..11u32 {
            for j in 0..9u32 {
                for k in 0..8u32 {
                    let mut n = 0;
                    for d in 0..27u32 {
                        let o = [d % 3, (d / 3) % 3, d / 9];
                        let c = [i, j, k];
                        if (0..3).all(|a| c[a] + o[a] >= 1)
                            && set.contains(&[0, 1, 2].map(|a| c[a] + o[a] - 1))
                        {
                            n += 1;
                        }
                    }
                    if n >= 14 {
                        want.push([i, j, k]);
                    }
                }
            }
        }
        want.sort_unstable();
        assert!(want.len() > 50 && want.len() < 400, "{}", want.len());
        assert_eq!(majority_vote(&vox), want);
    }
}
