//! The pair table: linking number and exact minimum distance of every worm pair that can be in
//! contact, computed once and shared by every contact radius of a sweep.
//!
//! Candidate pairs come from the crate's cell grid ([`crate::geometry::grid::CellGrid`], the
//! one also used for point correlations) over segment midpoints. With cutoff `D = 2 r_max`
//! and longest segment `L`, two segments closer than `D` have midpoints closer than `D + L`,
//! so with cells of side `D + L` every such segment pair sits in the same or an adjacent cell
//! (27 cells). Each worm looks only at segments of higher-numbered worms near its own,
//! rejects by bounding spheres, and takes exact segment-segment distances for the rest.
//! The work is proportional to the number of close segment pairs, not to N^2; the linking
//! number (all segment pairs of a worm pair, closed form) is then computed only for worm pairs
//! whose exact minimum distance is below `D`.
//!
//! Worms are processed in parallel with rayon; every item writes its own output slot and the
//! results are concatenated in worm order, so the table is identical for any thread count.

use crate::error::{Error, Result};
use crate::geometry::distance::{min_distance, segment_segment_distance};
use crate::geometry::grid::CellGrid;
use crate::tangle::{Tangle, P3};
use crate::topology::linking::linking_number;
use rayon::prelude::*;

/// Worm count above which [`pair_table`] shows progress bars (when enabled).
pub const PROGRESS_MIN_WORMS: usize = 500;

/// How [`pair_table`] chooses its pairs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairTableOptions {
    /// Compute every pair i < j exactly (linking and minimum distance), not only the close
    /// ones. Costs N^2 / 2 linking numbers: meant for small tangles (a few hundred worms),
    /// where the dense linking and distance matrices are wanted.
    pub all_pairs: bool,
    /// Show progress bars on stderr for tangles of more than [`PROGRESS_MIN_WORMS`] worms.
    pub progress: bool,
}

impl Default for PairTableOptions {
    fn default() -> Self {
        PairTableOptions {
            all_pairs: false,
            progress: true,
        }
    }
}

impl PairTableOptions {
    /// All pairs for tangles of at most `dense_limit` worms, contact candidates above.
    pub(crate) fn auto(n_worms: usize, dense_limit: usize) -> Self {
        PairTableOptions {
            all_pairs: n_worms <= dense_limit,
            progress: true,
        }
    }
}

/// Linking number and minimum centreline distance of worms `i < j` (indices into
/// `tangle.worms`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PairRecord {
    pub i: usize,
    pub j: usize,
    /// Gauss linking integral Lk(gamma_i, gamma_j) of the two open centrelines, signed, in the
    /// worms' point order.
    pub linking: f64,
    /// Exact minimum distance between the two centreline polylines.
    pub min_distance: f64,
}

/// All worm pairs that can touch at any contact radius up to `max_contact_radius`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PairTable {
    pub n_worms: usize,
    /// Largest contact radius r the table is complete for: every pair with minimum distance
    /// below `2 * max_contact_radius` is present (all pairs when `all_pairs`).
    pub max_contact_radius: f64,
    /// Whether `records` holds every pair i < j.
    pub all_pairs: bool,
    /// Sorted by (i, j).
    pub records: Vec<PairRecord>,
}

impl PairTable {
    /// The record of pair (i, j) in either order, if the table holds it.
    pub fn get(&self, i: usize, j: usize) -> Option<&PairRecord> {
        let (i, j) = if i < j { (i, j) } else { (j, i) };
        self.records
            .binary_search_by(|r| (r.i, r.j).cmp(&(i, j)))
            .ok()
            .map(|k| &self.records[k])
    }

    /// Whether contact at radius `r` can be decided from this table.
    pub(crate) fn covers(&self, r: f64) -> bool {
        self.all_pairs || r <= self.max_contact_radius
    }
}

/// Build the pair table of `tangle` for contact radii up to `max_contact_radius`.
///
/// With `opts.all_pairs` every pair i < j is computed; otherwise only pairs whose exact minimum
/// distance is below `2 * max_contact_radius`, found through the cell grid. Errors when the
/// radius is not a finite non-negative number, or a worm has fewer than 2 points or a
/// non-finite coordinate (tangles from [`crate::io::load_tangle`] are already validated).
pub fn pair_table(
    tangle: &Tangle,
    max_contact_radius: f64,
    opts: PairTableOptions,
) -> Result<PairTable> {
    if !(max_contact_radius.is_finite() && max_contact_radius >= 0.0) {
        return Err(Error::Invalid(format!(
            "contact radius {max_contact_radius} is not a finite non-negative number"
        )));
    }
    for (k, w) in tangle.worms().iter().enumerate() {
        if w.points.len() < 2 {
            return Err(Error::Invalid(format!(
                "worm {} (index {k}) has {} point(s); a centreline needs at least 2",
                w.id,
                w.points.len()
            )));
        }
        if let Some(p) = w
            .points
            .iter()
            .position(|p| !p.iter().all(|c| c.is_finite()))
        {
            return Err(Error::Invalid(format!(
                "worm {} (index {k}), point {p}: coordinate is not finite",
                w.id
            )));
        }
    }
    let n = tangle.n_worms();
    let show = opts.progress && n > PROGRESS_MIN_WORMS;
    let cutoff = 2.0 * max_contact_radius;
    let curves: Vec<&[P3]> = tangle.worms().iter().map(|w| w.points.as_slice()).collect();

    let pairs: Vec<(usize, usize, f64)> = if opts.all_pairs {
        let bar = show.then(|| crate::util::progress(n as u64, "distances"));
        let rows: Vec<Vec<(usize, usize, f64)>> = (0..n)
            .into_par_iter()
            .map(|i| {
                let row = (i + 1..n)
                    .map(|j| (i, j, min_distance(curves[i], curves[j])))
                    .collect();
                if let Some(b) = &bar {
                    b.inc(1);
                }
                row
            })
            .collect();
        if let Some(b) = bar {
            b.finish_and_clear();
        }
        rows.into_iter().flatten().collect()
    } else {
        close_pairs(&curves, cutoff, show)
    };

    let bar = show.then(|| crate::util::progress(pairs.len() as u64, "linking"));
    let records: Vec<PairRecord> = pairs
        .par_iter()
        .map(|&(i, j, d)| {
            let lk = linking_number(curves[i], curves[j]);
            if let Some(b) = &bar {
                b.inc(1);
            }
            PairRecord {
                i,
                j,
                linking: lk,
                min_distance: d,
            }
        })
        .collect();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(PairTable {
        n_worms: n,
        max_contact_radius,
        all_pairs: opts.all_pairs,
        records,
    })
}

/// One segment in the grid.
struct Seg {
    worm: u32,
    p0: P3,
    p1: P3,
    mid: P3,
    half: f64,
}

/// Worm pairs (i < j, sorted) whose exact minimum distance is below `cutoff`, with that
/// distance.
fn close_pairs(curves: &[&[P3]], cutoff: f64, show: bool) -> Vec<(usize, usize, f64)> {
    let mut segs: Vec<Seg> = Vec::new();
    let mut first_seg = Vec::with_capacity(curves.len() + 1);
    for (w, c) in curves.iter().enumerate() {
        first_seg.push(segs.len());
        let mut push = |p0: P3, p1: P3| {
            segs.push(Seg {
                worm: w as u32,
                p0,
                p1,
                mid: 0.5 * (p0 + p1),
                half: 0.5 * (p1 - p0).norm(),
            })
        };
        if c.len() == 1 {
            push(c[0], c[0]);
        }
        for s in c.windows(2) {
            push(s[0], s[1]);
        }
    }
    first_seg.push(segs.len());
    if segs.is_empty() {
        return Vec::new();
    }
    let max_half = segs.iter().map(|s| s.half).fold(0.0, f64::max);
    // Cells of side `cutoff + longest` put every candidate within the 27 cells around a
    // midpoint; the grid's fixed-radius query is exact for any cell size, so the size only
    // sets the work (kept sane for very sparse tangles by the extent bound).
    let (lo, hi) = segs.iter().fold(
        (P3::repeat(f64::INFINITY), P3::repeat(f64::NEG_INFINITY)),
        |(lo, hi), s| (lo.inf(&s.mid), hi.sup(&s.mid)),
    );
    let cell = (cutoff + 2.0 * max_half)
        .max((hi - lo).max() / 1e6)
        .max(f64::MIN_POSITIVE);
    let mids: Vec<P3> = segs.iter().map(|s| s.mid).collect();
    let grid = CellGrid::new(&mids, cell);

    let bar = show.then(|| crate::util::progress(curves.len() as u64, "contacts"));
    let rows: Vec<Vec<(usize, usize, f64)>> = (0..curves.len())
        .into_par_iter()
        .map(|i| {
            let mut hits: Vec<(u32, f64)> = Vec::new();
            for s in &segs[first_seg[i]..first_seg[i + 1]] {
                // Midpoints of segments that can come within `cutoff` lie within
                // `cutoff + s.half + t.half <= cutoff + s.half + max_half`.
                grid.for_each_within(&s.mid, cutoff + s.half + max_half, |k, d2| {
                    let t = &segs[k];
                    if t.worm as usize <= i {
                        return;
                    }
                    let reach = cutoff + s.half + t.half;
                    if d2 >= reach * reach {
                        return;
                    }
                    let d = segment_segment_distance(&s.p0, &s.p1, &t.p0, &t.p1);
                    if d < cutoff {
                        hits.push((t.worm, d));
                    }
                });
            }
            hits.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
            hits.dedup_by_key(|h| h.0);
            if let Some(b) = &bar {
                b.inc(1);
            }
            hits.into_iter().map(|(j, d)| (i, j as usize, d)).collect()
        })
        .collect();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    rows.into_iter().flatten().collect()
}
