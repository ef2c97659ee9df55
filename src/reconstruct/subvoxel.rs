//! Sub-voxel position of a fitted centreline across a coarse grid axis.
//!
//! # Why
//!
//! On anisotropic grids (h/3 x h/3 x h) a worm lying across the coarse axis is cut by
//! only two or three slices, and where it runs along a grid axis the slice phase is
//! the same all along it, so no averaging along the worm removes a bias. The circle
//! fitted to boundary crossings ([`super::centreline`]) takes each crossing as the
//! midpoint of an inside/outside pair, and the chord half-width sqrt(h^2 - d^2) it
//! then implies for a slice at offset d from the axis is flat near d = 0: an error
//! of a sixth of a fine voxel in a chord moves the fitted centre by up to a quarter
//! of a slice (measured 0.22 h on the authors' straight starting worms with the
//! coarse step along y, whose error is a steady offset along the coarse axis).
//!
//! # What
//!
//! Every voxel (inside the label, or its background shell) is a constraint on where
//! a tube of radius R can lie: inside voxel centres within R of the axis, shell
//! voxel centres beyond it (the voxelizer's rule and a segmentation's). For each
//! point of the fitted curve the voxels in a window of +-R/2 along the curve are
//! taken in the curve's own frame (each relative to its foot point on the curve, so
//! bends cost nothing at first order), and every axis offset delta in the normal
//! plane on a grid of R/20 is scored by the mean squared violation of those
//! constraints. The estimate is the centroid of the offsets that satisfy them
//! (a soft minimum, temperature `TAU` R^2 per voxel): of all the axis positions the
//! voxels allow, the mean, which is the least-squares choice when every allowed
//! position is equally likely. A single midpoint rule cannot do this because the
//! allowed set is not centred on the midpoints. The offsets are then smoothed along
//! arc length (the fit's own smoothing width) and added in the plane normal to the
//! curve, so the length is not touched.
//!
//! The work is done in world coordinates on world voxel positions, which is the
//! voxel index space mapped through the affine: any sform, sheared or rotated, is
//! taken as it is.

use super::centreline::Projector;
use crate::tangle::P3;

/// Soft-minimum temperature, as a mean squared violation per voxel in units of R^2.
/// A 2-D model (a disc of radius R on a grid R x R/3, uniform random phase) gives
/// the smallest worst-case error, 0.13 R, near this value; the centroid of the
/// exactly consistent offsets (temperature 0) is noisier on a 20-step grid.
const TAU: f64 = 5e-4;
/// Half-width of the offset search, / R: the fitted curve is within a slice's half
/// of the truth on the grids this is for.
const SEARCH: f64 = 0.5;
/// Offset grid steps per side (SEARCH / STEPS = 0.05 R).
const STEPS: i32 = 10;
/// Radii tried, as factors of the volume estimate.
const RADII: [f64; 9] = [0.88, 0.91, 0.94, 0.97, 1.0, 1.03, 1.06, 1.09, 1.12];

/// One voxel seen from the curve: arc length of its foot, offset from the foot,
/// inside (true) or shell.
struct Seen {
    s: f64,
    v: P3,
    inside: bool,
}

/// A point's normal-plane basis and the voxels of its window in it (coordinates
/// along the basis, inside or shell).
type Window = (P3, P3, Vec<(f64, f64, bool)>);

/// Two unit vectors spanning the plane normal to the unit vector `t`, the first
/// along `u` (made normal to `t`), or along `v` where `u` lies nearly along `t`.
/// Taken from the voxel frame, not the world axes, so that the offset grid turns
/// with the grid: the same voxels under a permuted or rotated affine give the same
/// offsets (`coarse_x_equals_coarse_z_on_the_tangle_rotated_to_match`).
fn normal_basis(t: &P3, u: &P3, v: &P3) -> (P3, P3) {
    let a = if u.cross(t).norm() > 0.3 { u } else { v };
    let e1 = (a - t * a.dot(t)).normalize();
    (e1, t.cross(&e1))
}

/// For a tube of radius `r` and voxels at in-plane positions `xy` (inside or
/// shell): the soft-minimum centroid of the violation score over the offset grid,
/// and the log of its partition sum (how well, and over how wide a set of offsets,
/// this radius fits, for choosing the radius). `None` without enough voxels on both
/// sides of the surface to pin the offset.
fn best_offset(xy: &[(f64, f64, bool)], r: f64, r0: f64) -> Option<(f64, f64, f64)> {
    let n_in = xy.iter().filter(|q| q.2).count();
    if n_in < 6 || xy.len() - n_in < 6 {
        return None;
    }
    let step = SEARCH * r0 / STEPS as f64;
    let n = xy.len() as f64;
    let mut scores = Vec::with_capacity(((2 * STEPS + 1) * (2 * STEPS + 1)) as usize);
    for a in -STEPS..=STEPS {
        for b in -STEPS..=STEPS {
            let (dx, dy) = (a as f64 * step, b as f64 * step);
            let mut l = 0.0;
            for &(x, y, inside) in xy {
                let d = ((x - dx).powi(2) + (y - dy).powi(2)).sqrt();
                let e = if inside { d - r } else { r - d };
                if e > 0.0 {
                    l += e * e;
                }
            }
            scores.push((dx, dy, l / n));
        }
    }
    let m = scores.iter().map(|s| s.2).fold(f64::INFINITY, f64::min);
    // The grid and the temperature are the middle radius's `r0` for every radius
    // tried, so that the partition sums of different radii compare.
    let tau = TAU * r0 * r0;
    let (mut w, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for &(dx, dy, l) in &scores {
        let e = (-(l - m) / tau).exp();
        w += e;
        sx += e * dx;
        sy += e * dy;
    }
    let log_z = -m / tau + (w * step * step).ln();
    (w > 0.0 && sx.is_finite() && sy.is_finite() && log_z.is_finite())
        .then(|| (sx / w, sy / w, log_z))
}

/// The curve `line` moved across itself to where the voxels put a tube of radius
/// `r` (module doc): `inside` are the label's voxel centres, `shell` its background
/// shell's, both in world coordinates; the offsets are smoothed along arc length
/// with a Gaussian of width `smooth` (world units). `frame` is the grid's coarse
/// index axis and the next one after it (cyclically), as world unit vectors. Points whose window holds too few
/// voxels take the smoothed offset of their neighbours; a curve of fewer than three
/// points, or with nothing to pin, comes back unchanged.
pub(crate) fn refine_across(
    line: &[P3],
    inside: &[P3],
    shell: &[P3],
    r: f64,
    smooth: f64,
    frame: [P3; 2],
) -> Vec<P3> {
    let n = line.len();
    if n < 3 || !(r.is_finite() && r > 0.0) {
        return line.to_vec();
    }
    let foot = Projector::new(line, 0.1 * r);
    let total = *foot.cum.last().expect("nonempty");
    let reach = 1.6 * r;
    let mut seen: Vec<Seen> = Vec::new();
    for (pts, inside_flag) in [(inside, true), (shell, false)] {
        for p in pts {
            let (s, f) = foot.foot(p);
            let v = p - f;
            // Voxels beyond the ends (the end caps) are not round about the axis.
            if s <= 0.0 || s >= total || v.norm() > reach {
                continue;
            }
            seen.push(Seen {
                s,
                v,
                inside: inside_flag,
            });
        }
    }
    seen.sort_by(|a, b| a.s.total_cmp(&b.s));
    let half = 0.5 * r;
    // Each point's window, in its own normal plane.
    let mut windows: Vec<Option<Window>> = Vec::with_capacity(n);
    for i in 0..n {
        let (a, b) = (line[i.saturating_sub(1)], line[(i + 1).min(n - 1)]);
        let t = b - a;
        let tn = t.norm();
        if !(tn.is_finite() && tn > 0.0) {
            windows.push(None);
            continue;
        }
        let t = t / tn;
        let (e1, e2) = normal_basis(&t, &frame[0], &frame[1]);
        let si = foot.cum[i];
        let lo = seen.partition_point(|q| q.s < si - half);
        let hi = seen.partition_point(|q| q.s <= si + half);
        let xy: Vec<(f64, f64, bool)> = seen[lo..hi]
            .iter()
            .map(|q| (q.v.dot(&e1), q.v.dot(&e2), q.inside))
            .collect();
        windows.push(Some((e1, e2, xy)));
    }
    // The radius: a volume estimate is off by a few per cent where the slice phase is
    // steady (the voxel count of a cross-section is quantised), and 5 % of radius moves
    // the offset by up to 0.2 R in a 2-D model. The radius is therefore the one, of
    // RADII about the volume estimate, whose fits over the whole curve have the largest
    // summed log partition sum (fewest violations, then the widest allowed set).
    let mut best: Option<(f64, Vec<Option<P3>>)> = None;
    for f in RADII {
        let rr = r * f;
        let mut score = 0.0;
        let mut offs = Vec::with_capacity(n);
        for w in &windows {
            let o = w.as_ref().and_then(|(e1, e2, xy)| {
                best_offset(xy, rr, r).map(|(x, y, lz)| {
                    score += lz;
                    e1 * x + e2 * y
                })
            });
            offs.push(o);
        }
        let valid = offs.iter().filter(|o| o.is_some()).count() as f64;
        let mean = if valid > 0.0 {
            score / valid
        } else {
            f64::NEG_INFINITY
        };
        if best.as_ref().map_or(true, |b| mean > b.0) {
            best = Some((mean, offs));
        }
    }
    let offsets = best.map(|b| b.1).unwrap_or_default();
    if offsets.is_empty() || offsets.iter().all(|o| o.is_none()) {
        return line.to_vec();
    }
    // Smooth along arc length; points without an estimate get their neighbours'.
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let (mut acc, mut wsum) = (P3::zeros(), 0.0);
        for (j, o) in offsets.iter().enumerate() {
            let Some(o) = o else { continue };
            let x = (foot.cum[j] - foot.cum[i]) / smooth.max(1e-300);
            if x.abs() > 3.0 {
                continue;
            }
            let w = (-0.5 * x * x).exp();
            acc += o * w;
            wsum += w;
        }
        if wsum > 0.0 {
            // Across the curve only: the component along the tangent would move
            // points along the worm and change its length.
            let (a, b) = (line[i.saturating_sub(1)], line[(i + 1).min(n - 1)]);
            let t = (b - a).normalize();
            let d = acc / wsum;
            let d = if t.iter().all(|c| c.is_finite()) {
                d - t * d.dot(&t)
            } else {
                d
            };
            out.push(line[i] + d);
        } else {
            out.push(line[i]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight tube of radius h along x, centred at (y0, z0), voxelized by the
    /// voxel-centre rule on a grid h/3 along x and z and h along y (the coarse step
    /// across the tube): the refinement, started from the grid-aligned guess
    /// y = z = 0, must find the true centre at every slice phase. The truth is known
    /// exactly, and the start is off by up to half a slice.
    #[test]
    fn a_straight_tube_across_the_coarse_axis_is_centred_at_every_phase() {
        let h = 0.3;
        let (fx, cy, fz) = (h / 3.0, h, h / 3.0);
        let mut worst: f64 = 0.0;
        let mut sq = 0.0;
        let mut count = 0.0;
        let mut before: f64 = 0.0;
        for py in 0..8 {
            for pz in 0..3 {
                let y0 = (py as f64 / 8.0 - 0.5) * cy + 0.013;
                let z0 = (pz as f64 / 3.0 - 0.5) * fz + 0.004;
                let inside_at = |i: i64, j: i64, k: i64| {
                    let (x, y, z) = (i as f64 * fx, j as f64 * cy, k as f64 * fz);
                    (0.0..=6.0).contains(&x) && (y - y0).powi(2) + (z - z0).powi(2) < h * h
                };
                let (mut inside, mut shell) = (Vec::new(), Vec::new());
                for i in -3..=63i64 {
                    for j in -3..=3i64 {
                        for k in -8..=8i64 {
                            let p = P3::new(i as f64 * fx, j as f64 * cy, k as f64 * fz);
                            if inside_at(i, j, k) {
                                inside.push(p);
                            } else if [(1, 0, 0), (0, 1, 0), (0, 0, 1)].iter().any(|&(a, b, c)| {
                                inside_at(i + a, j + b, k + c) || inside_at(i - a, j - b, k - c)
                            }) {
                                shell.push(p);
                            }
                        }
                    }
                }
                let line: Vec<P3> = (0..=40)
                    .map(|i| P3::new(i as f64 * 0.15, 0.0, 0.0))
                    .collect();
                let frame = [P3::new(0.0, 1.0, 0.0), P3::new(0.0, 0.0, 1.0)];
                let out = refine_across(&line, &inside, &shell, h, 0.8 * h, frame);
                // Away from the ends (the end caps are left out of the windows).
                let mid = &out[5..36];
                for p in mid {
                    let e = ((p.y - y0).powi(2) + (p.z - z0).powi(2)).sqrt() / h;
                    worst = worst.max(e);
                    sq += e * e;
                    count += 1.0;
                }
                before = before.max((y0 * y0 + z0 * z0).sqrt() / h);
            }
        }
        let rms = (sq / count).sqrt();
        assert!(
            before > 0.45,
            "the phases must test offsets up to half a slice: {before}"
        );
        // Measured 0.178 h worst, 0.089 h RMS over these 24 phases. The bound is
        // not 0.05 h because the voxels do not hold that: along a grid axis every
        // cross-section is the same, and a disc of radius R on an R x R/3 grid
        // leaves a set of centres with the same voxels whose mean is up to 0.13 R
        // from some of its members along the coarse axis alone (a 2-D brute force of
        // that set, 60 random phases).
        assert!(
            worst < 0.2,
            "worst offset error {worst:.3} h (rms {rms:.3} h)"
        );
        assert!(rms < 0.1, "rms offset error {rms:.3} h");
    }
}
