//! Worms the segmentation broke: one worm split across two labels, or cut by a gap.
//!
//! A hand or threshold segmentation breaks a worm where the image is faint: the two
//! pieces come back as two short worms whose ends face each other across a gap of
//! up to a couple of worm radii. Nothing in the voxels says for certain that they
//! are one worm (two worms can end nose to nose), so pieces are only joined when the
//! user asks (`--join-gaps`); either way every pair that looks joinable is reported
//! (`gap_joins` in reconstruct.json), and without `--join-gaps` a warning says so.
//!
//! Two fitted ends look joinable when (h the larger of the two fits' radii):
//! - neither is cut by the volume's edge (an end there runs on outside, it is not a
//!   break);
//! - they are at most `max_gap` h plus one voxel apart (the fitted end sits within
//!   about a voxel of the end face);
//! - their tangents are continuous: each end's outward tangent (over the last
//!   1.5 h) points within 45 degrees of the reverse of the other's; within 90
//!   degrees for two pieces of one label (split by the separation, or fitted apart
//!   when the fit could not chain them), which the segmentation already calls one
//!   worm. A gap on a bend needs that: the two tangents are 1.5 h each side of the
//!   gap, and a generated worm turning at its usual rate (curvature 1/(4 h) RMS)
//!   came back 63 degrees off across a gap of h;
//! - they face each other: beyond h/2 apart, the step from one end to the other
//!   lies within 45 degrees of both outward tangents. Nearer than h/2 the step's
//!   direction is noise and only the tangents count.
//!
//! Candidates are taken best first (gap / h plus angle / 45 degrees, ties by worm
//! index), each end at most once and never closing a loop, so the result does not
//! depend on thread count or on the order of the labels beyond their numbering.

use super::centreline::LabelDiagnostics;
use crate::tangle::{CutEnds, Worm, P3};
use serde::{Deserialize, Serialize};

/// One end of a fitted worm before joining.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PieceEnd {
    /// The label the piece was fitted from, and which piece of it (edge-cut or
    /// separated pieces; `None` for a whole label).
    pub label: i64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub piece: Option<usize>,
    /// Which worm of its label's separation (`strand` in labels), when it split.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strand: Option<usize>,
    /// "start" or "end" of the piece's centreline as fitted.
    pub end: String,
}

impl PieceEnd {
    /// How warnings name the piece, so that two worms of one label differ.
    pub fn name(&self) -> String {
        piece_name(self.label, self.piece, self.strand)
    }
}

fn piece_name(label: i64, piece: Option<usize>, strand: Option<usize>) -> String {
    let mut s = format!("label {label}");
    if let Some(k) = piece {
        s.push_str(&format!(" piece {k}"));
    }
    if let Some(k) = strand {
        s.push_str(&format!(" worm {k}"));
    }
    s
}

/// Two ends that look like one worm broken by the segmentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GapJoin {
    pub a: PieceEnd,
    pub b: PieceEnd,
    /// Distance between the two fitted ends, in world units and in h.
    pub gap: f64,
    pub gap_h: f64,
    /// Angle between one end's outward tangent and the reverse of the other's
    /// (0 = a straight continuation), degrees.
    pub angle_deg: f64,
    /// Joined into one worm (`--join-gaps`), or only reported.
    pub joined: bool,
}

/// A piece a joined worm was made of, in order along it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JoinedPiece {
    pub label: i64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub piece: Option<usize>,
    /// Which worm of its label's separation, when it split.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strand: Option<usize>,
    /// The component it came from (binary masks, split labels), which the
    /// components' `n_worms` count the joined worm in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub component: Option<usize>,
    /// Run backwards relative to its own fit.
    pub reversed: bool,
    pub n_voxels: usize,
    pub length: f64,
}

/// Two core pieces of one label that the fit chained into one worm (within its
/// `join_gap`, [`super::CentrelineOptions`]), or a stretch of its centreline
/// outside the voxels where the core held (`core_held`): a segmentation gap inside
/// a label is bridged there, not here, so it is reported in the label's
/// `chained_gaps`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChainedGap {
    /// Distance between the two pieces' ends, in world units and in h. The core
    /// stops short of a tube's end face by about its depth (`core_fraction_used`
    /// h), so this exceeds the gap in the voxels by about twice that.
    pub gap: f64,
    pub gap_h: f64,
    /// Length of the straight bridge that lies outside the label's voxels, in h: 0
    /// where coarse voxels only broke the core into beads, about the gap's width
    /// where the segmentation has one. Over one voxel warns.
    pub outside_h: f64,
    /// How far the fitted centreline turns across the bridge: the angle between
    /// its chords 1.5 h behind and ahead of the point nearest the bridge's middle
    /// (0 = straight on), degrees.
    pub angle_deg: f64,
    /// The core did not break here: a gap narrower than the landmark graph's reach
    /// (about h/2 and less), found as a stretch of the fitted centreline outside the
    /// label's voxels. `gap` and `outside_h` are then that stretch's length.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub core_held: bool,
}

/// Stretches of centreline `line` whose points fall outside the voxel set `set`
/// between two stretches inside it (sampled every quarter of the finest spacing
/// `a_min`; a voxel holds a point when it is the nearest voxel centre): each
/// stretch's middle and length, when at least `a_min` / 2 long. The ends are left
/// out, since a fitted end may sit just past the last voxel centre. A tube's
/// centreline lies a radius deep in its voxels, so a stretch outside is a gap in
/// the segmentation, however the fit came to bridge it.
pub(crate) fn voxel_breaks(
    line: &[P3],
    grid: &super::centreline::Grid,
    set: &std::collections::HashSet<[u32; 3], super::nifti::VoxelHash>,
    a_min: f64,
) -> Vec<(P3, f64)> {
    let Some(inv) = grid.affine.try_inverse() else {
        return Vec::new();
    };
    let held = |q: &P3| {
        let v = inv * nalgebra::Vector4::new(q.x, q.y, q.z, 1.0);
        let idx = [v.x, v.y, v.z].map(|c| c.round());
        idx.iter().all(|&c| c >= 0.0 && c <= u32::MAX as f64)
            && set.contains(&idx.map(|c| c as u32))
    };
    let step = 0.25 * a_min;
    let mut out = Vec::new();
    // (arc length, point) where the current stretch outside began, once the line
    // has been inside.
    let mut been_inside = false;
    let mut run: Option<(f64, P3)> = None;
    let mut arc = 0.0;
    for w in line.windows(2) {
        let seg = w[1] - w[0];
        let l = seg.norm();
        let n = ((l / step).ceil() as usize).max(1);
        for k in 0..n {
            let t = k as f64 / n as f64;
            let q = w[0] + seg * t;
            let s = arc + l * t;
            if held(&q) {
                if let Some((s0, q0)) = run.take() {
                    if s - s0 >= 0.5 * a_min {
                        out.push(((q0 + q) * 0.5, s - s0));
                    }
                }
                been_inside = true;
            } else if been_inside && run.is_none() {
                run = Some((s, q));
            }
        }
        arc += l;
    }
    out
}

/// Outward unit tangent at one end, over the last `base` of arc length.
fn outward_tangent(p: &[P3], at_end: bool, base: f64) -> Option<P3> {
    let n = p.len();
    if n < 2 {
        return None;
    }
    let tip = if at_end { p[n - 1] } else { p[0] };
    let mut acc = 0.0;
    let mut far = tip;
    for j in 1..n {
        let (a, b) = if at_end {
            (p[n - j], p[n - 1 - j])
        } else {
            (p[j - 1], p[j])
        };
        acc += (b - a).norm();
        far = b;
        if acc >= base {
            break;
        }
    }
    let t = tip - far;
    let l = t.norm();
    (l > 0.0 && l.is_finite()).then(|| t / l)
}

fn angle_deg(a: &P3, b: &P3) -> f64 {
    a.dot(b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// (score, worm a, end a is its end, worm b, end b is its end, gap, h, angle).
type Candidate = (f64, usize, bool, usize, bool, f64, f64, f64);

/// Find the joinable ends among fitted worms (`worms[i]` fitted with `diags[i]`)
/// and, when `join`, join them. `voxel` is the largest voxel spacing (the slack on
/// the gap), `voxel_volume` the volume of one voxel (for the joined worm's radius
/// from volume), `max_gap` in units of h. Returns the worms and diagnostics after
/// joining (unchanged when not joining) and every joinable pair.
pub(crate) fn join_gaps(
    worms: Vec<Worm>,
    diags: Vec<LabelDiagnostics>,
    join: bool,
    max_gap: f64,
    voxel: f64,
    voxel_volume: f64,
) -> (Vec<Worm>, Vec<LabelDiagnostics>, Vec<GapJoin>) {
    let n = worms.len();
    let cos45 = 45f64.to_radians().cos();
    let mut cand: Vec<Candidate> = Vec::new();
    let tangents: Vec<[Option<P3>; 2]> = worms
        .iter()
        .zip(&diags)
        .map(|(w, d)| {
            let base = 1.5 * d.radius_used;
            [
                outward_tangent(&w.points, false, base),
                outward_tangent(&w.points, true, base),
            ]
        })
        .collect();
    let cut = |i: usize, at_end: bool| {
        let c: &CutEnds = &worms[i].cut_ends;
        if at_end {
            c.end
        } else {
            c.start
        }
    };
    let tip = |i: usize, at_end: bool| {
        let p = &worms[i].points;
        if at_end {
            p[p.len() - 1]
        } else {
            p[0]
        }
    };
    for i in 0..n {
        for j in i + 1..n {
            let hr = |d: &LabelDiagnostics| d.radius_used.max(d.radius_from_volume);
            let h = hr(&diags[i]).max(hr(&diags[j]));
            for ei in [false, true] {
                for ej in [false, true] {
                    if cut(i, ei) || cut(j, ej) {
                        continue;
                    }
                    let (Some(ti), Some(tj)) = (tangents[i][ei as usize], tangents[j][ej as usize])
                    else {
                        continue;
                    };
                    let g = tip(j, ej) - tip(i, ei);
                    let d = g.norm();
                    if d.is_nan() || d > max_gap * h + voxel {
                        continue;
                    }
                    let one_label =
                        diags[i].label == diags[j].label && diags[i].piece == diags[j].piece;
                    if ti.dot(&-tj) < if one_label { 0.0 } else { cos45 } {
                        continue;
                    }
                    if d > 0.5 * h && (ti.dot(&g) < cos45 * d || (-tj).dot(&g) < cos45 * d) {
                        continue;
                    }
                    let ang = angle_deg(&ti, &-tj);
                    cand.push((d / h + ang / 45.0, i, ei, j, ej, d, h, ang));
                }
            }
        }
    }
    cand.sort_by(|a, b| {
        a.0.total_cmp(&b.0)
            .then(a.1.cmp(&b.1))
            .then(a.3.cmp(&b.3))
            .then(a.2.cmp(&b.2))
            .then(a.4.cmp(&b.4))
    });
    let mut used = vec![[false; 2]; n];
    // Joined pieces so far, so that no join closes a loop.
    let mut sets = crate::util::UnionFind::new(n);
    let mut partner: Vec<[Option<(usize, bool)>; 2]> = vec![[None; 2]; n];
    let mut report = Vec::new();
    let end_name = |e: bool| if e { "end" } else { "start" }.to_string();
    for &(_, i, ei, j, ej, d, h, ang) in &cand {
        if used[i][ei as usize] || used[j][ej as usize] {
            continue;
        }
        if !sets.union(i, j) {
            continue;
        }
        used[i][ei as usize] = true;
        used[j][ej as usize] = true;
        partner[i][ei as usize] = Some((j, ej));
        partner[j][ej as usize] = Some((i, ei));
        report.push(GapJoin {
            a: PieceEnd {
                label: diags[i].label,
                piece: diags[i].piece,
                strand: diags[i].strand,
                end: end_name(ei),
            },
            b: PieceEnd {
                label: diags[j].label,
                piece: diags[j].piece,
                strand: diags[j].strand,
                end: end_name(ej),
            },
            gap: d,
            gap_h: d / h,
            angle_deg: ang,
            joined: join,
        });
    }
    if !join || report.is_empty() {
        return (worms, diags, report);
    }
    // Chains: start at a worm whose start or end has no partner (there is one in
    // every chain, since loops were refused), walk along the partners.
    let mut seen = vec![false; n];
    let mut out_w = Vec::new();
    let mut out_d = Vec::new();
    for s in 0..n {
        if seen[s] {
            continue;
        }
        let free_start = partner[s][0].is_none();
        let free_end = partner[s][1].is_none();
        if !free_start && !free_end {
            continue;
        }
        // Orient the first piece so that its joined end (if any) is at its end.
        let mut chain: Vec<(usize, bool)> = vec![(s, !free_start)];
        seen[s] = true;
        loop {
            let (cur, rev) = *chain.last().expect("nonempty");
            let out_end = !rev; // the end we leave by: "end" unless reversed
            match partner[cur][out_end as usize] {
                Some((nx, nx_end)) if !seen[nx] => {
                    seen[nx] = true;
                    // Entering at its start keeps it forward; at its end, reversed.
                    chain.push((nx, nx_end));
                }
                _ => break,
            }
        }
        if chain.len() == 1 {
            out_w.push(worms[s].clone());
            out_d.push(diags[s].clone());
            continue;
        }
        let mut pts: Vec<P3> = Vec::new();
        let mut pieces = Vec::new();
        for &(k, rev) in &chain {
            let mut p = worms[k].points.clone();
            if rev {
                p.reverse();
            }
            if let Some(&last) = pts.last() {
                let h = diags[k].radius_used;
                // Ends nearer than h/2 overlap: one point halfway between them
                // instead of a step back and forth.
                if (p[0] - last).norm() < 0.5 * h && pts.len() >= 2 && p.len() >= 2 {
                    pts.pop();
                    let mid = (last + p[0]) * 0.5;
                    p[0] = mid;
                }
            }
            pts.extend(p);
            pieces.push(JoinedPiece {
                label: diags[k].label,
                piece: diags[k].piece,
                strand: diags[k].strand,
                component: diags[k].component,
                reversed: rev,
                n_voxels: diags[k].n_voxels,
                length: diags[k].length,
            });
        }
        let (first, last) = (chain[0], *chain.last().expect("nonempty"));
        let outer = |(k, rev): (usize, bool), at_far: bool| {
            // The chain's start is the first piece's start (its end when reversed);
            // the chain's end is the last piece's end (its start when reversed).
            let c = &worms[k].cut_ends;
            if at_far != rev {
                c.end
            } else {
                c.start
            }
        };
        let mut d = diags[chain[0].0].clone();
        let members: Vec<&LabelDiagnostics> = chain.iter().map(|&(k, _)| &diags[k]).collect();
        let nv: usize = members.iter().map(|m| m.n_voxels).sum();
        let len = crate::geometry::curve::polyline_length(&pts);
        let wsum = |f: &dyn Fn(&LabelDiagnostics) -> f64| {
            members
                .iter()
                .map(|m| f(m) * m.n_voxels as f64)
                .sum::<f64>()
                / nv.max(1) as f64
        };
        d.n_voxels = nv;
        d.island_voxels_removed = members.iter().map(|m| m.island_voxels_removed).sum();
        d.pinholes_filled = members.iter().map(|m| m.pinholes_filled).sum();
        d.n_core_voxels = members.iter().map(|m| m.n_core_voxels).sum();
        d.length = len;
        d.n_points = pts.len();
        d.rms_voxel_distance = wsum(&|m| m.rms_voxel_distance.powi(2)).sqrt();
        d.far_voxel_fraction = wsum(&|m| m.far_voxel_fraction);
        d.radius_from_volume = if len > 0.0 {
            (nv as f64 * voxel_volume / (std::f64::consts::PI * len)).sqrt()
        } else {
            0.0
        };
        d.rms_ratio = if d.radius_from_volume > 0.0 {
            d.rms_voxel_distance / (d.radius_from_volume / std::f64::consts::SQRT_2)
        } else {
            0.0
        };
        let cut_start = outer(first, false);
        let cut_end = outer(last, true);
        d.cut_ends = [("start", cut_start), ("end", cut_end)]
            .iter()
            .filter(|x| x.1)
            .map(|x| x.0.to_string())
            .collect();
        d.warnings = members.iter().flat_map(|m| m.warnings.clone()).collect();
        let names: Vec<String> = pieces
            .iter()
            .map(|p| piece_name(p.label, p.piece, p.strand))
            .collect();
        d.warnings.push(format!(
            "{} joined across segmentation gaps (--join-gaps)",
            names.join(" + ")
        ));
        d.joined_from = pieces;
        let mut w = Worm::new(out_w.len(), pts);
        w.label = worms[first.0].label;
        w.cut_ends = CutEnds {
            start: cut_start,
            end: cut_end,
        };
        out_w.push(w);
        out_d.push(d);
    }
    for (k, w) in out_w.iter_mut().enumerate() {
        w.id = k;
    }
    (out_w, out_d, report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix4;

    /// A straight line through a row of voxels with two missing: one break, two
    /// voxels long, at its middle; the line's own overhang past both ends of the row
    /// is no break, and an intact row has none.
    #[test]
    fn voxel_breaks_finds_a_gap_between_voxels_not_the_ends() {
        let a = 0.1;
        let grid = super::super::centreline::Grid {
            affine: Matrix4::new(
                a, 0.0, 0.0, 0.0, 0.0, a, 0.0, 0.0, 0.0, 0.0, a, 0.0, 0.0, 0.0, 0.0, 1.0,
            ),
        };
        let row = |skip: &[u32]| {
            (0..20u32)
                .filter(|i| !skip.contains(i))
                .map(|i| [i, 3, 3])
                .collect::<std::collections::HashSet<_, super::super::nifti::VoxelHash>>()
        };
        let line: Vec<P3> = (0..27)
            .map(|k| P3::new(-0.3 + 0.1 * k as f64, 0.3, 0.3))
            .collect();
        let b = voxel_breaks(&line, &grid, &row(&[8, 9]), a);
        assert_eq!(b.len(), 1, "{b:?}");
        // Points round to the missing voxels from 7.5 a to 9.5 a: 2 a.
        assert!((b[0].1 - 2.0 * a).abs() < 0.3 * a, "{b:?}");
        assert!((b[0].0.x - 0.85).abs() < 0.05, "{b:?}");
        assert!(voxel_breaks(&line, &grid, &row(&[]), a).is_empty());
    }
}
