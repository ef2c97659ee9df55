//! Tangle spacing l (supplement "Estimating alpha, lambda, v and l"): the mean distance
//! from a worm end to the nearest point of any other worm.
//!
//! The supplement defines `l = (1/N) sum_i min_{s, j != i} |x_i(L_i) - x_j(s)|` with
//! `x_i(L_i)` the head, and, because heads and tails cannot be told apart in the
//! ultrasound data, uses the two-ended form
//! `l = (1/2N) sum_i [min_{s,j!=i} |x_i(L_i) - x_j(s)| + min_{s,j!=i} |x_i(0) - x_j(s)|]`.
//! [`tangle_spacing`] returns both: `spacing` is the two-ended form (the one to use for
//! reconstructed tangles), `spacing_last_end` the one-ended form with the last point as
//! head (the authors' simulator drives the last point of each worm).
//!
//! `x_j(s)` is the polyline itself, so the minimum is the exact point-to-segment
//! distance over all segments of the other worms, not a distance to the nearest vertex.
//! Candidates come from a [`CellGrid`] over vertices: the nearest vertex of another worm
//! at distance `d0` bounds the answer, and any segment nearer than `d0` has an end
//! vertex within `d0 + l_max / 2` (`l_max` the longest segment), so only those vertices'
//! segments are measured. The result equals the all-segments minimum exactly (same
//! distance function, minimum over a superset of the minimiser).

use super::grid::CellGrid;
use crate::error::{Error, Result};
use crate::geometry::distance::point_segment_distance;
use crate::{Tangle, P3};
use rayon::prelude::*;
use serde::Serialize;

/// Which end of a worm a distance belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    /// The first point, `x_i(0)`.
    First,
    /// The last point, `x_i(L_i)` (the driven head in the authors' simulations).
    Last,
}

/// Distance from one worm end to the nearest other worm.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EndDistance {
    /// Index of the worm in `tangle.worms`.
    pub worm: usize,
    pub end: End,
    /// Exact distance to the nearest segment of any other worm.
    pub distance: f64,
    /// The end is a cut by the edge of the data ([`crate::CutEnds`]), not the worm's
    /// end: its distance is listed but left out of both means.
    pub cut: bool,
    /// Index of the worm that segment belongs to.
    pub nearest_worm: usize,
}

/// Tangle spacing l and the per-end distances it averages.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TangleSpacing {
    /// Two-ended l (supplement, heads and tails indistinguishable): mean of `ends`.
    pub spacing: f64,
    /// One-ended l with the last point of each worm taken as its head.
    pub spacing_last_end: f64,
    /// Two entries per worm, in worm order: first end, then last end.
    pub ends: Vec<EndDistance>,
    /// Ends left out of the means because they are cut by the edge of the data.
    pub n_cut_ends_excluded: usize,
}

/// Distance from `q` to the polyline `pts` (at least one point).
fn polyline_distance(q: &P3, pts: &[P3]) -> f64 {
    if pts.len() == 1 {
        return (q - pts[0]).norm();
    }
    pts.windows(2)
        .map(|w| point_segment_distance(q, &w[0], &w[1]))
        .fold(f64::INFINITY, f64::min)
}

fn check(tangle: &Tangle) -> Result<()> {
    if tangle.worms().len() < 2 {
        return Err(Error::Invalid(format!(
            "tangle spacing needs at least two worms, the tangle has {}",
            tangle.worms().len()
        )));
    }
    for (wi, w) in tangle.worms().iter().enumerate() {
        if w.points.is_empty() {
            return Err(Error::Invalid(format!(
                "worm {} (index {wi}) has no points",
                w.id
            )));
        }
        if let Some((pi, _)) = w
            .points
            .iter()
            .enumerate()
            .find(|(_, p)| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
        {
            return Err(Error::Invalid(format!(
                "worm {} (index {wi}), point {pi}: coordinate is not finite",
                w.id
            )));
        }
    }
    Ok(())
}

/// Tangle spacing l of the supplement, both the two-ended and the one-ended form, with
/// every end's distance; see the module docs. Needs at least two worms.
pub fn tangle_spacing(tangle: &Tangle) -> Result<TangleSpacing> {
    check(tangle)?;
    let mut points = Vec::with_capacity(tangle.n_points());
    let mut owner = Vec::with_capacity(tangle.n_points());
    let mut local = Vec::with_capacity(tangle.n_points());
    let mut l_max: f64 = 0.0;
    for (wi, w) in tangle.worms().iter().enumerate() {
        for (pi, p) in w.points.iter().enumerate() {
            points.push(*p);
            owner.push(wi);
            local.push(pi);
        }
        for s in w.points.windows(2) {
            l_max = l_max.max((s[1] - s[0]).norm());
        }
    }
    let n_points = points.len();
    let mean_len = if l_max > 0.0 {
        let total: f64 = tangle.worms().iter().map(|w| w.length()).sum();
        let segs = n_points - tangle.worms().len();
        total / segs.max(1) as f64
    } else {
        1.0
    };
    let grid = CellGrid::new(&points, mean_len.max(f64::MIN_POSITIVE));
    let queries: Vec<(usize, End)> = (0..tangle.worms().len())
        .flat_map(|wi| [(wi, End::First), (wi, End::Last)])
        .collect();
    let ends: Vec<EndDistance> = queries
        .par_iter()
        .map(|&(wi, end)| {
            let pts = &tangle.worms()[wi].points;
            let q = match end {
                End::First => pts[0],
                End::Last => pts[pts.len() - 1],
            };
            let (_, d0) = grid
                .nearest_where(&q, |i| owner[i] != wi)
                .expect("at least two worms");
            let mut best = (f64::INFINITY, usize::MAX);
            let radius = (d0 + 0.5 * l_max) * (1.0 + 1e-9);
            grid.for_each_within(&q, radius, |i, _| {
                let wj = owner[i];
                if wj == wi {
                    return;
                }
                let other = &tangle.worms()[wj].points;
                let k = local[i];
                let d = if other.len() == 1 {
                    (q - other[0]).norm()
                } else {
                    // The segments on either side of vertex k.
                    let before =
                        (k > 0).then(|| point_segment_distance(&q, &other[k - 1], &other[k]));
                    let after = (k + 1 < other.len())
                        .then(|| point_segment_distance(&q, &other[k], &other[k + 1]));
                    before
                        .unwrap_or(f64::INFINITY)
                        .min(after.unwrap_or(f64::INFINITY))
                };
                if d < best.0 || (d == best.0 && wj < best.1) {
                    best = (d, wj);
                }
            });
            EndDistance {
                worm: wi,
                end,
                distance: best.0,
                nearest_worm: best.1,
                cut: is_cut(tangle, wi, end),
            }
        })
        .collect();
    summarise(ends)
}

/// The tangle spacing l in millimetres, for R = v / (alpha l) with speeds from tracks in
/// mm: dimensionless only if both lengths are. A tangle in another physical unit is
/// converted; one in simulation units, pixels or no stated unit is refused, because no
/// factor to mm follows from the file alone. `source` names the file in errors.
pub fn tangle_spacing_mm(tangle: &Tangle, source: &std::path::Path) -> Result<f64> {
    let Some(f) = tangle.units().to_mm() else {
        return Err(Error::bad_input(
            source,
            "units",
            format!(
                "the tangle is in '{}', which has no known length in mm, but tracks are fitted in mm",
                tangle.units()
            ),
            "convert the tangle to mm (e.g. reconstruct from a calibrated volume) or give l in mm (--ell MM, or ell= in Python)",
        ));
    };
    Ok(tangle_spacing(tangle)?.spacing * f)
}

/// All-segments reference for [`tangle_spacing`]: O(ends x points), for tests and
/// benchmarks only.
pub fn tangle_spacing_brute_force(tangle: &Tangle) -> Result<TangleSpacing> {
    check(tangle)?;
    let mut ends = Vec::with_capacity(2 * tangle.worms().len());
    for (wi, w) in tangle.worms().iter().enumerate() {
        for end in [End::First, End::Last] {
            let q = match end {
                End::First => w.points[0],
                End::Last => w.points[w.points.len() - 1],
            };
            let mut best = (f64::INFINITY, usize::MAX);
            for (wj, o) in tangle.worms().iter().enumerate() {
                if wj != wi {
                    let d = polyline_distance(&q, &o.points);
                    if d < best.0 {
                        best = (d, wj);
                    }
                }
            }
            ends.push(EndDistance {
                worm: wi,
                end,
                distance: best.0,
                nearest_worm: best.1,
                cut: is_cut(tangle, wi, end),
            });
        }
    }
    summarise(ends)
}

/// Mean end distance over all ends and over the last ends only.
fn is_cut(tangle: &Tangle, wi: usize, end: End) -> bool {
    let c = tangle.worms()[wi].cut_ends;
    match end {
        End::First => c.start,
        End::Last => c.end,
    }
}

/// The supplement measures l from worm ends; an end where the worm leaves the volume
/// is not one (the worm goes on, nearer or farther from others), so cut ends are left
/// out, and counted.
fn summarise(ends: Vec<EndDistance>) -> Result<TangleSpacing> {
    let kept: Vec<f64> = ends.iter().filter(|e| !e.cut).map(|e| e.distance).collect();
    if kept.is_empty() {
        return Err(Error::Invalid(format!(
            "tangle spacing: all {} worm ends are cut by the edge of the data, leaving none to measure from",
            ends.len()
        )));
    }
    // The one-ended form keeps uncut last ends; if every last end is cut it falls back
    // to all of them rather than to no number (it is the simulator's head convention,
    // and simulations have no cut ends).
    let last_of = |skip_cut: bool| -> Vec<f64> {
        ends.iter()
            .filter(|e| e.end == End::Last && !(skip_cut && e.cut))
            .map(|e| e.distance)
            .collect()
    };
    let last = match last_of(true) {
        v if v.is_empty() => last_of(false),
        v => v,
    };
    Ok(TangleSpacing {
        spacing: kept.iter().sum::<f64>() / kept.len() as f64,
        spacing_last_end: last.iter().sum::<f64>() / last.len() as f64,
        n_cut_ends_excluded: ends.len() - kept.len(),
        ends,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng_for;
    use crate::Worm;
    use rand::Rng;

    /// Parallel straight worms along x on a 4 x 3 square lattice of spacing `d` in
    /// (y, z), points 1.3 d apart (so the nearest point is inside a segment), and every
    /// other worm shifted by 0.37 d along x. An end beside its lattice neighbours'
    /// interiors is exactly `d` from them; an end overhanging its neighbours (shifted
    /// the other way) is `hypot(d, 0.37 d)` from their end points, nearer than the
    /// diagonal neighbours at `sqrt(2) d`.
    /// Two rods 1 apart and a third whose first point bends away to 7 from the rest:
    /// l = (5 x 1 + 7) / 6 = 2 counting that end, 1 once it is marked as cut by the
    /// edge of the data (as `reconstruct` marks a worm leaving the volume).
    #[test]
    fn cut_ends_are_left_out_of_the_spacing() {
        let rod = |y: f64| -> Vec<P3> { (0..11).map(|i| P3::new(i as f64, y, 0.0)).collect() };
        let mut bent = rod(2.0);
        bent[0] = P3::new(0.0, 8.0, 0.0);
        let mut t = Tangle::new(
            vec![
                Worm::new(0, rod(0.0)),
                Worm::new(1, rod(1.0)),
                Worm::new(2, bent),
            ],
            Some(0.1),
            "mm",
        )
        .unwrap();
        let all = tangle_spacing(&t).unwrap();
        assert!((all.spacing - 2.0).abs() < 1e-12, "{}", all.spacing);
        assert_eq!(all.n_cut_ends_excluded, 0);
        t.set_cut_ends(
            2,
            crate::CutEnds {
                start: true,
                end: false,
            },
        );
        let cut = tangle_spacing(&t).unwrap();
        assert!((cut.spacing - 1.0).abs() < 1e-12, "{}", cut.spacing);
        assert_eq!(cut.n_cut_ends_excluded, 1);
        assert_eq!(cut, tangle_spacing_brute_force(&t).unwrap());
        for i in 0..t.n_worms() {
            t.set_cut_ends(
                i,
                crate::CutEnds {
                    start: true,
                    end: true,
                },
            );
        }
        assert!(tangle_spacing(&t)
            .unwrap_err()
            .to_string()
            .contains("all 6 worm ends"));
    }

    #[test]
    fn parallel_worms_at_known_spacing() {
        let d = 0.9;
        let mut worms = vec![];
        for iy in 0..4 {
            for iz in 0..3 {
                let id = worms.len();
                let x0 = if (iy + iz) % 2 == 0 { 0.0 } else { 0.37 * d };
                let pts: Vec<P3> = (0..15)
                    .map(|k| P3::new(x0 + 1.3 * d * k as f64, iy as f64 * d, iz as f64 * d))
                    .collect();
                worms.push(Worm::new(id, pts));
            }
        }
        let t = Tangle::new(worms, Some(0.3), "sim").unwrap();
        let s = tangle_spacing(&t).unwrap();
        let overhang = d.hypot(0.37 * d);
        for e in &s.ends {
            let (iy, iz) = (e.worm / 3, e.worm % 3);
            let unshifted = (iy + iz) % 2 == 0;
            let want = match (unshifted, e.end) {
                (true, End::First) | (false, End::Last) => overhang,
                _ => d,
            };
            assert!(
                (e.distance - want).abs() < 1e-12,
                "worm {} {:?}: {} vs {want}",
                e.worm,
                e.end,
                e.distance
            );
            // The nearest worm is a lattice neighbour (one step in y or z).
            let (jy, jz) = (e.nearest_worm / 3, e.nearest_worm % 3);
            assert_eq!(iy.abs_diff(jy) + iz.abs_diff(jz), 1);
        }
        assert!((s.spacing - 0.5 * (d + overhang)).abs() < 1e-12);
        assert!((s.spacing_last_end - (6.0 * d + 6.0 * overhang) / 12.0).abs() < 1e-12);
        let bf = tangle_spacing_brute_force(&t).unwrap();
        assert_eq!(s, bf);
    }

    #[test]
    fn random_tangle_matches_brute_force_exactly() {
        let mut rng = rng_for(11, 0);
        let worms: Vec<Worm> = (0..60)
            .map(|id| {
                let mut p = P3::new(
                    rng.gen_range(0.0..8.0),
                    rng.gen_range(0.0..8.0),
                    rng.gen_range(0.0..8.0),
                );
                let mut dir = P3::new(1.0, 0.0, 0.0);
                let pts = (0..30)
                    .map(|_| {
                        let kick = P3::new(
                            rng.gen_range(-0.6..0.6),
                            rng.gen_range(-0.6..0.6),
                            rng.gen_range(-0.6..0.6),
                        );
                        dir = (dir + kick).normalize();
                        // Uneven segment lengths exercise the l_max search bound.
                        p += dir * rng.gen_range(0.1..0.9);
                        p
                    })
                    .collect();
                Worm::new(id, pts)
            })
            .collect();
        let t = Tangle::new(worms, Some(0.3), "sim").unwrap();
        let s = tangle_spacing(&t).unwrap();
        let bf = tangle_spacing_brute_force(&t).unwrap();
        assert_eq!(s, bf);
        assert!(s.spacing > 0.0 && s.spacing < 3.0, "{}", s.spacing);
    }

    #[test]
    fn needs_two_worms() {
        let t = Tangle::new(
            vec![Worm::new(0, vec![P3::zeros(), P3::x(), P3::y()])],
            None,
            "mm",
        )
        .unwrap();
        assert!(tangle_spacing(&t).is_err());
    }
}
