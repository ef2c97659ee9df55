//! A binary mask's connected component to one voxel set per worm.
//!
//! # Why ridges, tracking and a nearest-track split
//!
//! In a binary segmentation, worms that touch are one connected blob. Worms are
//! solid tubes of radius h and cannot pass through each other, so even where two of
//! them press together their centrelines stay about 2 h apart (a contact force may
//! squeeze that a little). Their union is then thinnest exactly at the contact: in a
//! cross-section it is two discs joined by a narrow neck, and the Euclidean distance
//! to the background (the distance transform, DT) has two ridges, one per worm, with
//! a saddle of depth about sqrt(h^2 - d^2 / 4) between them. Keeping the voxels
//! deeper than `core_fraction` x h (the tube *core*, as the labelled fit does)
//! therefore cuts parallel contacts, a worm touching itself and crossings of worms
//! lying on top of each other into separate threads, one per worm, for any
//! d > 2 sqrt(1 - core_fraction^2) h (1.5 h at the default 0.65).
//!
//! Where the threads do merge (worms squeezed closer than that at a crossing, or
//! running into each other) or break (a pinched or noisy segmentation, coarse
//! voxels), the blob must be walked, not thresholded: each worm is **traced** along
//! its core from a seed, step by step (h / 2), each new point being the DT-weighted
//! centroid of the core voxels in a thin slab ahead, perpendicular to the current
//! direction and within 0.7 h of its axis. The slab sees only this worm's core (the
//! other worm's core at a contact or crossing lies >= 1.1 h off-axis), so an X
//! junction is passed straight through (the smallest turning angle), a parallel
//! contact does not pull the trace across, and the direction changes only as fast as
//! a worm can bend (a step turning more than 70 degrees is refused). Where the core
//! ahead is missing the trace looks further (h, 1.5 h, 2 h) and jumps a gap only onto
//! core that runs the same way (local principal axis within 45 degrees), so a worm's
//! tip never jumps onto the side of a worm it abuts, and only where the core really
//! ends: core beside the trace (over 0.5 h off its heading, within 1.5 h, not behind)
//! is the worm bending on more sharply than a step may, and the trace stops there to
//! be chained to the rest of the bend, instead of jumping straight on onto whatever
//! core lies ahead. (A worm of the bundled example hooks at its tip beside another's
//! tip, 2 h away; the jump went onto that worm and one trace ran through both: 17
//! worms for 16, BENCHMARKS.md.) A trace stops where no core
//! lies ahead, where it closes on itself, or where it runs onto an earlier trace for
//! 2 h (it is then that worm's end, seen from a seed left over).
//!
//! Seeds are the deepest core voxels not yet within 0.9 h of a trace, first only
//! those whose neighbourhood is a tube (elongated: first principal variance >= 4 x
//! the second), so that traces do not start in the middle of a junction. Traces that
//! stopped at a gap or sharp turn are chained end to end when their ends are within
//! `join_gap` h and their tangents agree (each turning angle under 60 degrees,
//! smallest total cost first, no cycles); ends within 1.5 h are the same tube (two
//! worms' trace ends lie at least 2 (1 - core_fraction) h apart even tip to tip, and
//! in practice more) and are chained unless the path would reverse (over 135 degrees). Traces shorter than `min_length` h are
//! debris (speckle, junction remnants) and are dropped.
//!
//! Every voxel of the component then goes to its nearest trace (within 2 h), which
//! splits touching worms at the mid-surface between their axes, exactly as
//! [`super::voxelize()`] splits overlapping tubes, and each voxel set is fitted by the
//! labelled path ([`super::centreline::fit_label`]). Nothing is random and every
//! order is fixed (index tie-breaks), so the result is deterministic. All
//! neighbourhood queries go through k-d trees: the work is proportional to the
//! number of voxels, never to all pairs.

pub use super::centreline::distance_transform;
use super::centreline::Grid;
use super::nifti::VoxelHash;
use crate::geometry::curve::polyline_length;
use crate::tangle::P3;
use crate::util::UnionFind;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// Settings of the separation; lengths in units of the worm radius h.
#[derive(Debug, Clone)]
pub struct SeparateOptions {
    /// Worm radius in world units; estimated from the distance transform when `None`.
    pub worm_radius: Option<f64>,
    /// Core: voxels deeper than this fraction of h.
    pub core_fraction: f64,
    /// Traces whose ends are within this distance (/ h) and agree in direction are chained.
    pub join_gap: f64,
    /// Traces shorter than this (/ h) are dropped as debris.
    pub min_length: f64,
}

impl Default for SeparateOptions {
    fn default() -> Self {
        SeparateOptions {
            worm_radius: None,
            core_fraction: 0.65,
            join_gap: 3.0,
            min_length: 2.0,
        }
    }
}

/// A place where the separation had to decide which way a worm goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Junction {
    /// Index in the report's `junctions` (unique over the volume).
    pub id: usize,
    /// Component (index in `components`) it lies in.
    pub component: usize,
    /// "crossing": two traces closer than 1.5 h (tubes merged, the cores may touch);
    /// "gap": a trace jumped a break in the core; "join": two traces chained end to end.
    pub kind: String,
    /// World position (the volume's units).
    pub position: [f64; 3],
    /// Turning angle of the path taken through it, degrees (0 = straight on); for a
    /// crossing the angle between the two worms there.
    pub angle_deg: f64,
}

/// One worm found in a component.
#[derive(Debug, Clone)]
pub struct Strand {
    /// The trace along the core (a first centreline, before fitting).
    pub trace: Vec<P3>,
    /// The component's voxels assigned to this worm.
    pub voxels: Vec<[u32; 3]>,
    /// Junctions it passes through (indices into [`Separation::junctions`]).
    pub junctions: Vec<usize>,
    /// Worst cosine of the turning angles it took at gaps and joins (1 when none).
    pub worst_turn_cos: f64,
}

/// The worms of one component.
#[derive(Debug, Clone)]
pub struct Separation {
    pub strands: Vec<Strand>,
    /// Junctions, `id` numbered from 0 within the component.
    pub junctions: Vec<Junction>,
    pub radius_used: f64,
    pub n_core_voxels: usize,
    /// Voxels farther than 2 h from every trace (debris, speckle): not assigned.
    pub unassigned_voxels: usize,
    pub n_traces_dropped: usize,
    /// Background voxels in cavities the mask encloses, filled before tracing
    /// (`enclosed_holes`; 0 when the mask was traced on its majority-voted copy).
    pub holes_filled: usize,
}

/// The mask after a 3 x 3 x 3 majority vote (a voxel is foreground when at least 14
/// of the 27 voxels around and including it are). On a noisy mask, flipped boundary
/// voxels, pinholes and speckle would otherwise dent the distance transform,
/// fragment the core and start spurious traces. On a clean mask the vote does harm
/// (it erodes the core at tight bends and can fill the neck between touching
/// tubes), so [`separate`] uses it only where it changes more than
/// `ROUGH_SURFACE` of the surface voxels.
///
/// The 27-voxel count is a box sum, taken as three sums of 3 along one axis after the
/// other over hash maps of the occupied voxels and their neighbours (about 12 map
/// updates per voxel instead of 27 x 27 look-ups): the centreline fit calls this on
/// every label (its radius estimate), where the direct count had cost a third of the
/// fit. Counts are integers, so the order of the sums changes nothing.
pub(crate) fn majority_vote(voxels: &[[u32; 3]]) -> Vec<[u32; 3]> {
    type Counts = std::collections::HashMap<[u32; 3], u32, VoxelHash>;
    // Neighbours at index -1 do not exist (a voxel there would have a negative index).
    let spread = |src: &mut dyn Iterator<Item = ([u32; 3], u32)>, ax: usize, cap: usize| {
        let mut out = Counts::with_capacity_and_hasher(cap, Default::default());
        for (v, c) in src {
            for d in 0..3u32 {
                if v[ax] + d >= 1 {
                    let mut n = v;
                    n[ax] = v[ax] + d - 1;
                    *out.entry(n).or_insert(0) += c;
                }
            }
        }
        out
    };
    let n = voxels.len();
    let cx = spread(&mut voxels.iter().map(|&v| (v, 1)), 0, 2 * n);
    let cy = spread(&mut cx.into_iter(), 1, 3 * n);
    let cz = spread(&mut cy.into_iter(), 2, 4 * n);
    let mut out: Vec<[u32; 3]> = cz
        .into_iter()
        .filter(|&(_, c)| c >= 14)
        .map(|(v, _)| v)
        .collect();
    out.sort_unstable();
    out
}

/// Above this fraction of its surface voxels changed by [`majority_vote`], a mask is
/// taken as noisy and traced on the voted copy. Measured at h/3: clean voxelized
/// tangles 0.17-0.26 (the vote shaves the staircase of a smooth surface), 10 %
/// of boundary voxels flipped 0.30-0.37 (BENCHMARKS.md).
const ROUGH_SURFACE: f64 = 0.28;

fn symmetric_difference(a: &[[u32; 3]], b: &[[u32; 3]]) -> usize {
    let sa: HashSet<[u32; 3], VoxelHash> = a.iter().copied().collect();
    let sb: HashSet<[u32; 3], VoxelHash> = b.iter().copied().collect();
    sa.difference(&sb).count() + sb.difference(&sa).count()
}

/// Background voxels in the cavities the set encloses: 6-connected background
/// pockets that cannot reach the outside of the set's bounding box, of at most the
/// volume of a ball of radius h (world units; `worm_radius`, or when `None` the
/// tube radius 3 V / A the set's volume and exposed voxel faces imply, which the
/// staircase of a voxel surface makes about right for a tube and which holes only
/// lower). A tube's own surface never encloses background, so every such pocket is
/// a segmentation hole; left in, each is a zero of the distance transform inside the
/// worm, which dents or breaks its core (a pinhole of one voxel as much as a
/// cluster of several). The bound keeps anything a worm could really wrap round
/// (a loop's hole is open to the outside anyway) from being filled. Returns the
/// voxels (sorted) and the number of cavities.
pub(crate) fn enclosed_holes(
    voxels: &[[u32; 3]],
    grid: &Grid,
    worm_radius: Option<f64>,
) -> (Vec<[u32; 3]>, usize) {
    if voxels.is_empty() {
        return (Vec::new(), 0);
    }
    let set: HashSet<[u32; 3], VoxelHash> = voxels.iter().copied().collect();
    let sp = grid.spacing();
    let face = [sp[1] * sp[2], sp[0] * sp[2], sp[0] * sp[1]];
    let mut area = 0.0;
    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    for v in voxels {
        for a in 0..3 {
            lo[a] = lo[a].min(v[a] as i64 - 1);
            hi[a] = hi[a].max(v[a] as i64 + 1);
        }
        for k in 0..6 {
            let mut n = [v[0] as i64, v[1] as i64, v[2] as i64];
            n[k / 2] += if k % 2 == 0 { -1 } else { 1 };
            if n.iter().any(|&c| c < 0 || c > u32::MAX as i64)
                || !set.contains(&[n[0] as u32, n[1] as u32, n[2] as u32])
            {
                area += face[k / 2];
            }
        }
    }
    let volume = voxels.len() as f64 * grid.voxel_volume();
    let h = worm_radius.unwrap_or(if area > 0.0 { 3.0 * volume / area } else { 0.0 });
    let ball = 4.0 / 3.0 * std::f64::consts::PI * h.powi(3);
    let max_voxels = (ball / grid.voxel_volume()).floor();
    if max_voxels.is_nan() || max_voxels < 1.0 {
        return (Vec::new(), 0);
    }
    let max_voxels = max_voxels as usize;
    let inside = |n: &[i64; 3]| {
        n.iter().all(|&c| (0..=u32::MAX as i64).contains(&c))
            && set.contains(&[n[0] as u32, n[1] as u32, n[2] as u32])
    };
    // Background voxels already settled: reaching one that is outside (the box's
    // margin, or a pocket too big) settles a flood as outside at once, so the work
    // stays near the surface.
    let mut outside: HashSet<[i64; 3], VoxelHash> = HashSet::default();
    let mut filled: HashSet<[i64; 3], VoxelHash> = HashSet::default();
    let mut holes: Vec<[u32; 3]> = Vec::new();
    let mut n_cavities = 0;
    for v in voxels {
        for k in 0..6 {
            let mut c = [v[0] as i64, v[1] as i64, v[2] as i64];
            c[k / 2] += if k % 2 == 0 { -1 } else { 1 };
            if inside(&c) || outside.contains(&c) || filled.contains(&c) {
                continue;
            }
            let mut seen: Vec<[i64; 3]> = vec![c];
            let mut member: HashSet<[i64; 3], VoxelHash> = HashSet::default();
            member.insert(c);
            let mut head = 0;
            let mut escaped = false;
            while head < seen.len() {
                let q = seen[head];
                head += 1;
                if (0..3).any(|a| q[a] <= lo[a] || q[a] >= hi[a]) || seen.len() > max_voxels {
                    escaped = true;
                    break;
                }
                for j in 0..6 {
                    let mut m = q;
                    m[j / 2] += if j % 2 == 0 { -1 } else { 1 };
                    if inside(&m) || member.contains(&m) {
                        continue;
                    }
                    if outside.contains(&m) {
                        escaped = true;
                        break;
                    }
                    member.insert(m);
                    seen.push(m);
                }
                if escaped {
                    break;
                }
            }
            if escaped {
                outside.extend(seen);
            } else {
                n_cavities += 1;
                holes.extend(seen.iter().map(|q| q.map(|x| x as u32)));
                filled.extend(seen);
            }
        }
    }
    holes.sort_unstable();
    (holes, n_cavities)
}

/// Each voxel to the nearest of `lines` (within `reach`), as [`separate`] hands a
/// component's voxels to its traces: the voxel sets in the order of the lines, and
/// how many voxels were farther than `reach` from every line.
pub(crate) fn assign_to_lines(
    voxels: &[[u32; 3]],
    grid: &Grid,
    lines: &[Vec<P3>],
    step: f64,
    reach: f64,
) -> (Vec<Vec<[u32; 3]>>, usize) {
    let index = TraceIndex::new(lines, step);
    let mut out: Vec<Vec<[u32; 3]>> = vec![Vec::new(); lines.len()];
    let mut unassigned = 0;
    for v in voxels {
        let p = grid.world(v[0] as f64, v[1] as f64, v[2] as f64);
        match index.nearest(&p) {
            Some((d, s)) if d <= reach => out[s].push(*v),
            _ => unassigned += 1,
        }
    }
    (out, unassigned)
}

/// Voxels with a background 6-neighbour.
fn surface_count(voxels: &[[u32; 3]]) -> usize {
    let set: HashSet<[u32; 3], VoxelHash> = voxels.iter().copied().collect();
    voxels
        .iter()
        .filter(|v| {
            (0..6).any(|k| {
                let mut n = [v[0] as i64, v[1] as i64, v[2] as i64];
                n[k / 2] += if k % 2 == 0 { -1 } else { 1 };
                n.iter().any(|&c| c < 0) || !set.contains(&[n[0] as u32, n[1] as u32, n[2] as u32])
            })
        })
        .count()
}

/// The core voxels with a k-d tree over them.
struct Core {
    pos: Vec<P3>,
    w: Vec<f64>,
    tree: ImmutableKdTree<f64, 3>,
}

impl Core {
    /// Core indices within `r` of `c`, in index order (sums are then reproducible).
    fn gather(&self, c: &P3, r: f64) -> Vec<usize> {
        let mut v: Vec<usize> = self
            .tree
            .within_unsorted::<SquaredEuclidean>(&[c.x, c.y, c.z], r * r)
            .into_iter()
            .map(|n| n.item as usize)
            .collect();
        v.sort_unstable();
        v
    }

    /// Principal axis of the core within `r` of `c`, the ratio of the first to the
    /// second principal variance, and the count.
    fn local_axis(&self, c: &P3, r: f64) -> (P3, f64, usize) {
        let ids = self.gather(c, r);
        if ids.len() < 3 {
            return (P3::new(1.0, 0.0, 0.0), 1.0, ids.len());
        }
        let m: P3 = ids.iter().map(|&i| self.pos[i]).sum::<P3>() / ids.len() as f64;
        let mut cov = Matrix3::zeros();
        for &i in &ids {
            let d = self.pos[i] - m;
            cov += d * d.transpose();
        }
        let e = cov.symmetric_eigen();
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
        let ax: P3 = e.eigenvectors.column(order[0]).into();
        let ratio = e.eigenvalues[order[0]] / e.eigenvalues[order[1]].max(1e-300);
        (ax, ratio, ids.len())
    }

    /// Whether core lies beside a trace at `p` heading `d` (not behind it, not in the
    /// slab [`Core::advance`] looks along, within 1.5 h): at least 3 core voxels over
    /// 0.5 h off the heading line and at most 0.2 h behind `p`. The trace's own core
    /// is a thread about (1 - core_fraction) h thick around its axis and lies behind
    /// it; another worm's core lies at least 1.5 h off (the core of worms closer than
    /// that merges and is passed through, never jumped). So core there means the
    /// worm itself bends on, too sharply for a step, and a jump straight ahead would
    /// land on a neighbour (a worm hooking at its tip beside another's tip did).
    fn turns_beside(&self, p: &P3, d: &P3, h: f64) -> bool {
        self.gather(p, 1.5 * h)
            .into_iter()
            .filter(|&i| {
                let q = self.pos[i] - p;
                let along = q.dot(d);
                along >= -0.2 * h && (q - d * along).norm() > 0.5 * h
            })
            .nth(2)
            .is_some()
    }

    /// The next point of a trace at `p` heading `d`, and how far it looked (/ h).
    fn advance(&self, p: &P3, d: &P3, h: f64) -> Option<(P3, f64)> {
        for look in [0.5, 1.0, 1.5, 2.0] {
            let pred = p + d * (look * h);
            let mut s = P3::zeros();
            let mut ws = 0.0;
            let mut n = 0;
            for i in self.gather(&pred, 0.8 * h) {
                let q = self.pos[i] - pred;
                let along = q.dot(d);
                if along.abs() > 0.3 * h || (q - d * along).norm() > 0.7 * h {
                    continue;
                }
                s += self.pos[i] * self.w[i];
                ws += self.w[i];
                n += 1;
            }
            if n < 2 || ws <= 0.0 {
                continue;
            }
            let c = s / ws;
            let step = c - p;
            if step.norm() < 0.2 * h || step.normalize().dot(d) < 0.34 {
                continue;
            }
            if look > 0.75 {
                let (ax, _, m) = self.local_axis(&c, h);
                if m < 3 || ax.dot(d).abs() < 0.7 {
                    continue;
                }
            }
            return Some((c, look));
        }
        None
    }
}

/// Densely sampled traces with their owner, for nearest-trace queries.
struct TraceIndex {
    owner: Vec<usize>,
    tree: Option<ImmutableKdTree<f64, 3>>,
}

impl TraceIndex {
    fn new(traces: &[Vec<P3>], step: f64) -> TraceIndex {
        let mut pts = Vec::new();
        let mut owner = Vec::new();
        for (t, tr) in traces.iter().enumerate() {
            for p in super::metrics::densify(tr, step) {
                pts.push([p.x, p.y, p.z]);
                owner.push(t);
            }
        }
        let tree = (!pts.is_empty()).then(|| ImmutableKdTree::new_from_slice(&pts));
        TraceIndex { owner, tree }
    }
    /// (distance, trace) of the nearest trace point.
    fn nearest(&self, p: &P3) -> Option<(f64, usize)> {
        let t = self.tree.as_ref()?;
        let nb = t.nearest_one::<SquaredEuclidean>(&[p.x, p.y, p.z]);
        Some((nb.distance.sqrt(), self.owner[nb.item as usize]))
    }
}

/// A trace with the indices of the points reached by a jump over a gap.
struct Trace {
    pts: Vec<P3>,
    gaps: Vec<usize>,
}

/// A chain of traces: its points, the events along it (position, kind, angle in
/// degrees) and the cosine of its sharpest turn.
type Chain = (Vec<P3>, Vec<(P3, String, f64)>, f64);

/// Trace one way from `seed` heading `d0`.
fn trace_one_way(core: &Core, seed: P3, d0: P3, h: f64, earlier: &TraceIndex) -> Trace {
    let mut pts = vec![seed];
    let mut arc = vec![0.0];
    let mut gaps = Vec::new();
    let mut d = d0;
    let mut near_from: Option<usize> = None;
    let max_steps = 4 * core.pos.len() + 10;
    for _ in 0..max_steps {
        let p = *pts.last().expect("nonempty");
        let Some((c, look)) = core.advance(&p, &d, h) else {
            break;
        };
        let a_now = arc.last().expect("nonempty") + (c - p).norm();
        // Closed on itself (a loop, or back along its own core).
        if pts
            .iter()
            .zip(&arc)
            .any(|(q, a)| a_now - a > 4.0 * h && (q - c).norm() < 0.6 * h)
        {
            break;
        }
        // Running onto an earlier trace: that worm's end seen from a leftover seed.
        if earlier.nearest(&c).is_some_and(|(dd, _)| dd < 0.6 * h) {
            let from = *near_from.get_or_insert(pts.len());
            if pts.len() - from >= 4 {
                pts.truncate(from);
                gaps.retain(|&g| g < from);
                break;
            }
        } else {
            near_from = None;
        }
        if look > 0.75 {
            // A gap is only where the core ends: core beside the trace here is the
            // worm turning more sharply than a step may, and the core straight
            // ahead past it someone else's (see [`Core::turns_beside`]).
            if core.turns_beside(&p, &d, h) {
                break;
            }
            gaps.push(pts.len());
        }
        pts.push(c);
        arc.push(a_now);
        let base = pts[pts.len().saturating_sub(3)];
        let nd = c - base;
        if nd.norm() > 0.0 {
            d = nd.normalize();
        }
    }
    if let Some(from) = near_from {
        // Stopped (no core ahead) while on an earlier trace: drop the overlap.
        if from >= 1 && pts.len() > from {
            pts.truncate(from);
            gaps.retain(|&g| g < from);
        }
    }
    Trace { pts, gaps }
}

/// Outward unit tangent at one end of a trace, over about `base` of arc.
fn end_tangent(t: &[P3], at_end: bool, base: f64) -> P3 {
    let n = t.len();
    let (e, mut i, step): (usize, usize, isize) = if at_end {
        (n - 1, n - 1, -1)
    } else {
        (0, 0, 1)
    };
    let mut acc = 0.0;
    while acc < base {
        let j = i as isize + step;
        if j < 0 || j as usize >= n {
            break;
        }
        acc += (t[j as usize] - t[i]).norm();
        i = j as usize;
    }
    let v = t[e] - t[i];
    if v.norm() > 0.0 {
        v.normalize()
    } else {
        P3::new(1.0, 0.0, 0.0)
    }
}

/// Separate one connected component (voxel indices) into worms.
pub fn separate(
    voxels: &[[u32; 3]],
    grid: &Grid,
    component: usize,
    opts: &SeparateOptions,
) -> Separation {
    // A noisy mask's core is traced on a majority-voted copy (see [`majority_vote`]);
    // the voxels handed out to the worms are the mask's own.
    let voted = majority_vote(voxels);
    let changed = voted
        .len()
        .abs_diff(voxels.len())
        .max(symmetric_difference(voxels, &voted));
    let surface = surface_count(voxels).max(1);
    let rough = changed as f64 / surface as f64;
    if std::env::var_os("TANGLEKIT_DEBUG_SEPARATE").is_some() {
        eprintln!("component {component}: majority vote changes {changed} voxels of a {surface}-voxel surface ({rough:.3})");
    }
    // Holes the mask encloses are the worms' (see [`enclosed_holes`]); the voted
    // copy has them filled already, or nearly.
    let (smooth, holes_filled) = if rough > ROUGH_SURFACE {
        (voted, 0)
    } else {
        let mut v = voxels.to_vec();
        let (holes, _) = enclosed_holes(voxels, grid, opts.worm_radius);
        let n = holes.len();
        v.extend(holes);
        (v, n)
    };
    let pts: Vec<P3> = voxels
        .iter()
        .map(|v| grid.world(v[0] as f64, v[1] as f64, v[2] as f64))
        .collect();
    let spts: Vec<P3> = smooth
        .iter()
        .map(|v| grid.world(v[0] as f64, v[1] as f64, v[2] as f64))
        .collect();
    let dt = distance_transform(&smooth, grid).depth;
    let sp = grid.spacing();
    let a_min = sp.iter().cloned().fold(f64::INFINITY, f64::min);
    let h = match opts.worm_radius {
        Some(h) => h,
        None => (crate::numbers::quantile(&dt, 0.98).unwrap_or(0.0) - 0.5 * a_min).max(a_min),
    };
    let thr = opts.core_fraction * h + 0.5 * a_min;
    let core_idx: Vec<usize> = (0..spts.len()).filter(|&i| dt[i] >= thr).collect();
    let core_pos: Vec<P3> = core_idx.iter().map(|&i| spts[i]).collect();
    let core_w: Vec<f64> = core_idx.iter().map(|&i| dt[i]).collect();
    let empty = |n_core| Separation {
        strands: Vec::new(),
        junctions: Vec::new(),
        radius_used: h,
        n_core_voxels: n_core,
        unassigned_voxels: voxels.len(),
        n_traces_dropped: 0,
        holes_filled,
    };
    if core_pos.len() < 3 {
        return empty(core_pos.len());
    }
    let flat: Vec<[f64; 3]> = core_pos.iter().map(|p| [p.x, p.y, p.z]).collect();
    let core = Core {
        tree: ImmutableKdTree::new_from_slice(&flat),
        pos: core_pos,
        w: core_w,
    };
    // Seeds: deepest first.
    let mut order: Vec<usize> = (0..core.pos.len()).collect();
    order.sort_by(|&a, &b| core.w[b].total_cmp(&core.w[a]).then(a.cmp(&b)));
    let mut claimed = vec![false; core.pos.len()];
    let mut traces: Vec<Trace> = Vec::new();
    let mut dropped = 0usize;
    for pass in 0..2 {
        for &s in &order {
            if claimed[s] {
                continue;
            }
            let seed = core.pos[s];
            let (ax, ratio, m) = core.local_axis(&seed, 1.5 * h);
            if pass == 0 && (m < 5 || ratio < 4.0) {
                continue;
            }
            let kept: Vec<Vec<P3>> = traces.iter().map(|t| t.pts.clone()).collect();
            let index = TraceIndex::new(&kept, 0.25 * h);
            let fwd = trace_one_way(&core, seed, ax, h, &index);
            let bwd = trace_one_way(&core, seed, -ax, h, &index);
            let nb = bwd.pts.len();
            let mut p: Vec<P3> = bwd.pts.iter().rev().copied().collect();
            let mut gaps: Vec<usize> = bwd.gaps.iter().map(|&g| nb - 1 - g).collect();
            gaps.extend(fwd.gaps.iter().map(|&g| nb - 1 + g));
            p.extend(fwd.pts.iter().skip(1).copied());
            // Claim the core along it (a lone seed claims its neighbourhood).
            for q in super::metrics::densify(&p, 0.25 * h) {
                for i in core.gather(&q, 0.9 * h) {
                    claimed[i] = true;
                }
            }
            claimed[s] = true;
            if p.len() >= 2 {
                traces.push(Trace { pts: p, gaps });
            } else {
                dropped += 1;
            }
        }
    }
    // Chain traces end to end across breaks, best (shortest, straightest) first.
    let mut junctions: Vec<Junction> = Vec::new();
    let mut cands: Vec<(f64, usize, bool, usize, bool, f64)> = Vec::new();
    let tangents: Vec<[P3; 2]> = traces
        .iter()
        .map(|t| [end_tangent(&t.pts, false, h), end_tangent(&t.pts, true, h)])
        .collect();
    for a in 0..traces.len() {
        for b in a + 1..traces.len() {
            for ea in [false, true] {
                for eb in [false, true] {
                    let pa = if ea {
                        *traces[a].pts.last().expect("nonempty")
                    } else {
                        traces[a].pts[0]
                    };
                    let pb = if eb {
                        *traces[b].pts.last().expect("nonempty")
                    } else {
                        traces[b].pts[0]
                    };
                    let v = pb - pa;
                    let dist = v.norm();
                    if dist > opts.join_gap * h {
                        continue;
                    }
                    let ta = tangents[a][ea as usize];
                    let tb = tangents[b][eb as usize];
                    let turn = ta.dot(&(-tb));
                    // Ends within h of each other are the same tube (a trace stopped at
                    // a kink or where it met the earlier trace): only a reversal is
                    // refused. Farther apart, the gap must continue both ends.
                    let (ca, cb, min_turn) = if dist > 1.5 * h {
                        (ta.dot(&(v / dist)), tb.dot(&(-v / dist)), 0.5)
                    } else {
                        (1.0, 1.0, -0.7)
                    };
                    if turn < min_turn || ca < 0.5 || cb < 0.5 {
                        continue;
                    }
                    let cost = dist / h + 2.0 * (1.0 - turn) + (1.0 - ca) + (1.0 - cb);
                    cands.push((cost, a, ea, b, eb, turn.min(ca).min(cb)));
                }
            }
        }
    }
    cands.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.3).cmp(&(y.1, y.3))));
    // Union-find over traces; an end joins at most once.
    let mut sets = UnionFind::new(traces.len());
    let mut end_used = vec![[false; 2]; traces.len()];
    let mut links: Vec<(usize, bool, usize, bool, f64)> = Vec::new();
    for &(_, a, ea, b, eb, cos) in &cands {
        if end_used[a][ea as usize] || end_used[b][eb as usize] {
            continue;
        }
        if !sets.union(a, b) {
            continue;
        }
        end_used[a][ea as usize] = true;
        end_used[b][eb as usize] = true;
        links.push((a, ea, b, eb, cos));
    }
    // Walk each chain from a free end.
    let mut next: Vec<[Option<(usize, bool, f64)>; 2]> = vec![[None, None]; traces.len()];
    for &(a, ea, b, eb, cos) in &links {
        next[a][ea as usize] = Some((b, eb, cos));
        next[b][eb as usize] = Some((a, ea, cos));
    }
    let mut visited = vec![false; traces.len()];
    let mut chains: Vec<Chain> = Vec::new();
    for start in 0..traces.len() {
        if visited[start] || (next[start][0].is_some() && next[start][1].is_some()) {
            continue;
        }
        // Enter at the free end, leave by the linked one (forward unless the start end is linked).
        let mut cur = start;
        let mut out_end = next[start][0].is_none();
        let mut line: Vec<P3> = Vec::new();
        let mut events: Vec<(P3, String, f64)> = Vec::new();
        let mut worst = 1.0f64;
        loop {
            visited[cur] = true;
            let mut seg = traces[cur].pts.clone();
            let mut g: Vec<usize> = traces[cur].gaps.clone();
            if !out_end {
                seg.reverse();
                g = g.iter().map(|&x| seg.len() - 1 - x).collect();
            }
            for &gi in &g {
                if gi < 2 || gi + 2 > seg.len() {
                    continue;
                }
                let tin = end_tangent(&seg[..gi], true, h);
                let tout = -end_tangent(&seg[gi..], false, h);
                let c = tin.dot(&tout).clamp(-1.0, 1.0);
                worst = worst.min(c);
                events.push((
                    (seg[gi - 1] + seg[gi]) / 2.0,
                    "gap".into(),
                    c.acos().to_degrees(),
                ));
            }
            line.extend(seg);
            match next[cur][out_end as usize] {
                Some((b, eb, cos)) if !visited[b] => {
                    let pb = if eb {
                        *traces[b].pts.last().expect("nonempty")
                    } else {
                        traces[b].pts[0]
                    };
                    let p_last = *line.last().expect("nonempty");
                    let turn = tangents[cur][out_end as usize]
                        .dot(&(-tangents[b][eb as usize]))
                        .clamp(-1.0, 1.0);
                    events.push(((p_last + pb) / 2.0, "join".into(), turn.acos().to_degrees()));
                    worst = worst.min(cos);
                    cur = b;
                    out_end = !eb;
                }
                _ => break,
            }
        }
        let fixed = events;
        chains.push((line, fixed, worst));
    }
    // Debris out; crossings between the kept chains.
    let (kept, short): (Vec<_>, Vec<_>) = chains
        .into_iter()
        .partition(|(l, _, _)| polyline_length(l) >= opts.min_length * h);
    dropped += short.len();
    // A chain lying mostly (over half its length) within h of a longer one is a spur
    // traced along that worm's end from a leftover seed, not a worm: a real worm
    // crossing or touching another comes that close only over a few h.
    let mut kept = kept;
    kept.sort_by(|a, b| polyline_length(&b.0).total_cmp(&polyline_length(&a.0)));
    let mut accepted: Vec<Chain> = Vec::new();
    for c in kept {
        let idx = TraceIndex::new(
            &accepted.iter().map(|a| a.0.clone()).collect::<Vec<_>>(),
            0.25 * h,
        );
        let dense = super::metrics::densify(&c.0, 0.25 * h);
        let near = dense
            .iter()
            .filter(|p| idx.nearest(p).is_some_and(|(d, _)| d < h))
            .count();
        if 2 * near > dense.len() {
            dropped += 1;
        } else {
            accepted.push(c);
        }
    }
    let kept = accepted;
    let lines: Vec<Vec<P3>> = kept.iter().map(|c| c.0.clone()).collect();
    let mut strand_junctions: Vec<Vec<usize>> = vec![Vec::new(); kept.len()];
    for (si, (_, events, _)) in kept.iter().enumerate() {
        for (p, kind, ang) in events {
            strand_junctions[si].push(junctions.len());
            junctions.push(Junction {
                id: junctions.len(),
                component,
                kind: kind.clone(),
                position: [p.x, p.y, p.z],
                angle_deg: *ang,
            });
        }
    }
    let index = TraceIndex::new(&lines, 0.25 * h);
    for a in 0..lines.len() {
        // Runs of points of a within 1.5 h of another chain b > a: one crossing per run.
        let dense = super::metrics::densify(&lines[a], 0.25 * h);
        let others: Vec<Vec<P3>> = lines
            .iter()
            .enumerate()
            .map(|(b, l)| if b > a { l.clone() } else { Vec::new() })
            .collect();
        let oi = TraceIndex::new(&others, 0.25 * h);
        let mut run: Option<(f64, usize, usize)> = None; // (closest, index, other)
        let flush = |run: &mut Option<(f64, usize, usize)>,
                     junctions: &mut Vec<Junction>,
                     sj: &mut Vec<Vec<usize>>| {
            if let Some((_, i, b)) = run.take() {
                let p = dense[i];
                let ta = end_tangent(
                    &dense[i.saturating_sub(4)..(i + 5).min(dense.len())],
                    true,
                    h,
                );
                let bd = super::metrics::densify(&lines[b], 0.25 * h);
                let j = (0..bd.len())
                    .min_by(|&x, &y| (bd[x] - p).norm().total_cmp(&(bd[y] - p).norm()))
                    .unwrap_or(0);
                let tb = end_tangent(&bd[j.saturating_sub(4)..(j + 5).min(bd.len())], true, h);
                let ang = ta.dot(&tb).abs().clamp(0.0, 1.0).acos().to_degrees();
                let id = junctions.len();
                junctions.push(Junction {
                    id,
                    component,
                    kind: "crossing".into(),
                    position: [p.x, p.y, p.z],
                    angle_deg: ang,
                });
                sj[a].push(id);
                sj[b].push(id);
            }
        };
        for (i, p) in dense.iter().enumerate() {
            match oi.nearest(p) {
                Some((d, b)) if d < 1.5 * h => match &mut run {
                    Some(r) if r.2 == b => {
                        if d < r.0 {
                            *r = (d, i, b);
                        }
                    }
                    _ => {
                        flush(&mut run, &mut junctions, &mut strand_junctions);
                        run = Some((d, i, b));
                    }
                },
                _ => flush(&mut run, &mut junctions, &mut strand_junctions),
            }
        }
        flush(&mut run, &mut junctions, &mut strand_junctions);
    }
    // Every voxel to its nearest chain.
    let mut assigned: Vec<Vec<[u32; 3]>> = vec![Vec::new(); lines.len()];
    let mut unassigned = 0;
    for (v, p) in voxels.iter().zip(&pts) {
        match index.nearest(p) {
            Some((d, s)) if d <= 2.0 * h => assigned[s].push(*v),
            _ => unassigned += 1,
        }
    }
    let strands = kept
        .into_iter()
        .zip(assigned)
        .zip(strand_junctions)
        .map(|(((trace, _, worst), vox), mut j)| {
            j.sort_unstable();
            j.dedup();
            Strand {
                trace,
                voxels: vox,
                junctions: j,
                worst_turn_cos: worst,
            }
        })
        .collect();
    Separation {
        strands,
        junctions,
        radius_used: h,
        n_core_voxels: core.pos.len(),
        unassigned_voxels: unassigned,
        n_traces_dropped: dropped,
        holes_filled,
    }
}
