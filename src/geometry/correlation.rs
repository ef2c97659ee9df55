//! Spatial correlation of a field over a tangle, rho_C(f(x), f(y)) against |x - y|
//! (main text Fig. 1H,I), and the decorrelation distance that gives h_eff.
//!
//! # Definition
//!
//! Point pairs `(x, y)` of the tangle (the points the field is sampled at, over all
//! worms) are binned by distance into bins `[k w, (k+1) w)`, `k = 0 .. ceil(max / w)`.
//! In each bin `rho_C` is the Pearson correlation coefficient of `f(x)` and `f(y)` over
//! the pairs. A pair is unordered, so it enters the Pearson sums in both orders,
//! `(f(x), f(y))` and `(f(y), f(x))`: the coefficient then does not depend on which
//! point is called x (both marginals are the same) and `pairs` counts each unordered
//! pair once. Every bin is also split into intra-worm pairs (both points on one worm)
//! and inter-worm pairs; the paper's observation is that the curve is intra-worm at
//! small distances and decorrelates once inter-worm pairs dominate.
//!
//! # Which pairs count
//!
//! A point is never paired with itself (the only trivially perfect correlation). By
//! default every other pair counts, as in the paper, where the small-distance part of
//! the curve is intra-worm. Intra-worm pairs closer than
//! [`CorrelationOptions::min_arc_separation`] in arc length along their worm are
//! dropped when that is positive: the curvature estimator at a vertex uses its two
//! neighbours and torsion and chirality use two on each side, so two points within
//! about four spacings share input points and are correlated by construction. Setting
//! `min_arc_separation` to four point spacings removes that estimator overlap and
//! leaves only correlation carried by the worm's shape.
//!
//! A bin's coefficient is `None` when it has fewer than two pairs or the field has no
//! variance over its pairs (a constant field), never NaN.
//!
//! # Cost and determinism
//!
//! Pairs come from a [`CellGrid`] of cell size `max / 2` with fixed-radius queries, so
//! the work is proportional to the number of pairs within `max`, not to N^2. The sums
//! are reduced in one canonical order independent of thread count: for each point `i`
//! in order, its pairs `(i, j)` with `j > i` in ascending `j` are summed into a row,
//! and rows are added to the totals in ascending `i`. Rows are computed in parallel in
//! fixed blocks and merged in order, so the result is bitwise identical for any number
//! of threads and to [`spatial_correlations_brute_force`], which visits all pairs.
//! Field values are centred on their global mean before summing to avoid cancellation.
//!
//! # Decorrelation distance and h_eff
//!
//! [`decorrelation_distance`] is the first distance at which rho_C falls below a
//! threshold, interpolated linearly between bin centres. The paper reads rho ~ 0 beyond
//! |x - y| ~ 2.5 h as an effective radius h_eff = 1.25 h: two tubes of radius h_eff
//! touch when their centrelines are 2 h_eff apart, so [`effective_radius`] is half the
//! decorrelation distance.

use super::curve::cumulative_arc_length;
use super::grid::CellGrid;
use crate::error::{Error, Result};
use crate::P3;
use rayon::prelude::*;
use serde::Serialize;

/// Threshold for [`decorrelation_distance`] when the caller has no better choice:
/// below 0.1 a Pearson coefficient is conventionally "negligible".
pub const DEFAULT_DECORRELATION_THRESHOLD: f64 = 0.1;

/// Binning and pair selection for [`spatial_correlations`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CorrelationOptions {
    /// Bin width w (length units).
    pub bin_width: f64,
    /// Largest distance considered; rounded up to a whole number of bins.
    pub max_distance: f64,
    /// Intra-worm pairs closer than this in arc length are dropped (0 keeps them all).
    pub min_arc_separation: f64,
}

impl CorrelationOptions {
    /// Bins of h/4 out to 10 h, every distinct pair kept: resolves the paper's
    /// decorrelation at ~2.5 h with ten bins before it.
    pub fn for_worm_radius(h: f64) -> Self {
        CorrelationOptions {
            bin_width: 0.25 * h,
            max_distance: 10.0 * h,
            min_arc_separation: 0.0,
        }
    }

    fn n_bins(&self) -> usize {
        (self.max_distance / self.bin_width - 1e-9).ceil().max(1.0) as usize
    }

    fn validate(&self) -> Result<()> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if !ok(self.bin_width) || !ok(self.max_distance) {
            return Err(Error::Invalid(format!(
                "correlation bin width and maximum distance must be positive, got {} and {}",
                self.bin_width, self.max_distance
            )));
        }
        if !(self.min_arc_separation.is_finite() && self.min_arc_separation >= 0.0) {
            return Err(Error::Invalid(format!(
                "minimum arc separation must be >= 0, got {}",
                self.min_arc_separation
            )));
        }
        if self.max_distance / self.bin_width > 1e6 {
            return Err(Error::Invalid(format!(
                "{} bins requested; use a wider bin or a smaller maximum distance",
                self.max_distance / self.bin_width
            )));
        }
        Ok(())
    }
}

/// One distance bin of a correlation curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CorrelationBin {
    /// Bin centre.
    pub distance: f64,
    /// Bin edges `[lo, hi)`.
    pub lo: f64,
    pub hi: f64,
    /// Pearson coefficient over all pairs in the bin.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub correlation: Option<f64>,
    /// Unordered pairs in the bin.
    pub pairs: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub intra_correlation: Option<f64>,
    pub intra_pairs: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inter_correlation: Option<f64>,
    pub inter_pairs: u64,
}

/// Which pairs a decorrelation distance is read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Series {
    All,
    Intra,
    Inter,
}

impl CorrelationBin {
    pub fn series(&self, s: Series) -> Option<f64> {
        match s {
            Series::All => self.correlation,
            Series::Intra => self.intra_correlation,
            Series::Inter => self.inter_correlation,
        }
    }
}

/// Flattened input shared by the indexed and the brute-force versions.
struct Flat<'a> {
    points: Vec<P3>,
    worm: Vec<u32>,
    arc: Vec<f64>,
    /// `values[f][i]`, centred on the field's mean.
    values: Vec<Vec<f64>>,
    opts: &'a CorrelationOptions,
    n_bins: usize,
    r_max: f64,
}

/// Per-(bin, class) slot: pair count and, per field, sum over both orders of x, x^2
/// and sum of x y.
const SUMS: usize = 3;

impl<'a> Flat<'a> {
    fn new(
        points: &[Vec<P3>],
        fields: &[&[Vec<f64>]],
        opts: &'a CorrelationOptions,
    ) -> Result<Self> {
        opts.validate()?;
        if fields.is_empty() {
            return Err(Error::Invalid("no field to correlate".into()));
        }
        let n: usize = points.iter().map(|w| w.len()).sum();
        if n >= u32::MAX as usize {
            return Err(Error::Invalid(format!(
                "{n} points are too many to correlate"
            )));
        }
        let mut flat = Flat {
            points: Vec::with_capacity(n),
            worm: Vec::with_capacity(n),
            arc: Vec::with_capacity(n),
            values: vec![Vec::with_capacity(n); fields.len()],
            opts,
            n_bins: opts.n_bins(),
            r_max: opts.n_bins() as f64 * opts.bin_width,
        };
        for (wi, w) in points.iter().enumerate() {
            for (pi, p) in w.iter().enumerate() {
                if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                    return Err(Error::Invalid(format!(
                        "worm index {wi}, point {pi}: coordinate is not finite"
                    )));
                }
            }
            flat.points.extend_from_slice(w);
            flat.worm.extend(std::iter::repeat(wi as u32).take(w.len()));
            flat.arc.extend(cumulative_arc_length(w));
        }
        for (f, field) in fields.iter().enumerate() {
            if field.len() != points.len() {
                return Err(Error::Invalid(format!(
                    "field {f} has {} worms, the points have {}",
                    field.len(),
                    points.len()
                )));
            }
            for (wi, (vals, pts)) in field.iter().zip(points).enumerate() {
                if vals.len() != pts.len() {
                    return Err(Error::Invalid(format!(
                        "field {f}, worm index {wi}: {} values for {} points",
                        vals.len(),
                        pts.len()
                    )));
                }
                if let Some(pi) = vals.iter().position(|v| !v.is_finite()) {
                    return Err(Error::Invalid(format!(
                        "field {f}, worm index {wi}, point {pi}: value is not finite"
                    )));
                }
                flat.values[f].extend_from_slice(vals);
            }
            let mean = flat.values[f].iter().sum::<f64>() / n.max(1) as f64;
            for v in &mut flat.values[f] {
                *v -= mean;
            }
        }
        Ok(flat)
    }

    fn n_fields(&self) -> usize {
        self.values.len()
    }

    /// Slot of pair (i, j), i < j, or None if it does not count.
    #[inline]
    fn slot(&self, i: usize, j: usize) -> Option<usize> {
        let d = (self.points[i] - self.points[j]).norm_squared().sqrt();
        if d >= self.r_max || d.is_nan() {
            return None;
        }
        let k = (d / self.opts.bin_width) as usize;
        if k >= self.n_bins {
            return None;
        }
        let intra = self.worm[i] == self.worm[j];
        if intra
            && self.opts.min_arc_separation > 0.0
            && (self.arc[j] - self.arc[i]).abs() < self.opts.min_arc_separation
        {
            return None;
        }
        Some(2 * k + usize::from(!intra))
    }

    /// Row of point i over candidate partners `js` (ascending, all > i): the touched
    /// slots in ascending order with their count and sums, summed in `js` order.
    fn row(&self, i: usize, js: impl Iterator<Item = usize>, scratch: &mut RowScratch) -> Row {
        let nf = self.n_fields();
        scratch.touched.clear();
        for j in js {
            let Some(s) = self.slot(i, j) else { continue };
            if scratch.counts[s] == 0 {
                scratch.touched.push(s);
            }
            scratch.counts[s] += 1;
            let base = s * nf * SUMS;
            for f in 0..nf {
                let (x, y) = (self.values[f][i], self.values[f][j]);
                let acc = &mut scratch.sums[base + f * SUMS..base + (f + 1) * SUMS];
                acc[0] += x + y;
                acc[1] += x * x + y * y;
                acc[2] += x * y;
            }
        }
        scratch.touched.sort_unstable();
        let mut row = Row {
            slots: Vec::with_capacity(scratch.touched.len()),
            sums: Vec::with_capacity(scratch.touched.len() * nf * SUMS),
        };
        for &s in &scratch.touched {
            row.slots.push((s as u32, scratch.counts[s]));
            let base = s * nf * SUMS;
            row.sums
                .extend_from_slice(&scratch.sums[base..base + nf * SUMS]);
            scratch.counts[s] = 0;
            scratch.sums[base..base + nf * SUMS].fill(0.0);
        }
        row
    }

    fn scratch(&self) -> RowScratch {
        let slots = 2 * self.n_bins;
        RowScratch {
            counts: vec![0; slots],
            sums: vec![0.0; slots * self.n_fields() * SUMS],
            touched: vec![],
        }
    }
}

struct RowScratch {
    counts: Vec<u64>,
    sums: Vec<f64>,
    touched: Vec<usize>,
}

struct Row {
    slots: Vec<(u32, u64)>,
    sums: Vec<f64>,
}

struct Totals {
    counts: Vec<u64>,
    sums: Vec<f64>,
    nf: usize,
}

impl Totals {
    fn new(flat: &Flat) -> Self {
        let slots = 2 * flat.n_bins;
        Totals {
            counts: vec![0; slots],
            sums: vec![0.0; slots * flat.n_fields() * SUMS],
            nf: flat.n_fields(),
        }
    }

    fn add(&mut self, row: &Row) {
        let w = self.nf * SUMS;
        for (r, &(s, c)) in row.slots.iter().enumerate() {
            let s = s as usize;
            self.counts[s] += c;
            for (t, v) in self.sums[s * w..(s + 1) * w]
                .iter_mut()
                .zip(&row.sums[r * w..(r + 1) * w])
            {
                *t += v;
            }
        }
    }

    fn pearson(&self, slots: &[usize], f: usize) -> (u64, Option<f64>) {
        let w = self.nf * SUMS;
        let mut pairs = 0u64;
        let mut acc = [0.0f64; SUMS];
        for &s in slots {
            pairs += self.counts[s];
            let base = s * w + f * SUMS;
            for (a, v) in acc.iter_mut().zip(&self.sums[base..base + SUMS]) {
                *a += v;
            }
        }
        if pairs < 2 {
            return (pairs, None);
        }
        let n = 2.0 * pairs as f64;
        let mean = acc[0] / n;
        let second = acc[1] / n;
        let var = second - mean * mean;
        let cov = 2.0 * acc[2] / n - mean * mean;
        if var <= 1e-12 * second || !var.is_finite() {
            return (pairs, None);
        }
        (pairs, Some((cov / var).clamp(-1.0, 1.0)))
    }

    fn bins(&self, flat: &Flat) -> Vec<Vec<CorrelationBin>> {
        let width = flat.opts.bin_width;
        (0..flat.n_fields())
            .map(|f| {
                (0..flat.n_bins)
                    .map(|k| {
                        let (intra_pairs, intra) = self.pearson(&[2 * k], f);
                        let (inter_pairs, inter) = self.pearson(&[2 * k + 1], f);
                        let (pairs, all) = self.pearson(&[2 * k, 2 * k + 1], f);
                        CorrelationBin {
                            distance: (k as f64 + 0.5) * width,
                            lo: k as f64 * width,
                            hi: (k + 1) as f64 * width,
                            correlation: all,
                            pairs,
                            intra_correlation: intra,
                            intra_pairs,
                            inter_correlation: inter,
                            inter_pairs,
                        }
                    })
                    .collect()
            })
            .collect()
    }
}

/// Rows are computed in parallel this many points at a time and merged in order.
const BLOCK: usize = 2048;

/// Correlation curves of several fields over the same points, from one neighbour
/// search. `points[w]` are worm `w`'s points; `fields[f][w][i]` is field `f` at point
/// `i` of worm `w`. Returns one curve per field. See the module docs for the
/// definition, pair selection and determinism.
pub fn spatial_correlations(
    points: &[Vec<P3>],
    fields: &[&[Vec<f64>]],
    opts: &CorrelationOptions,
) -> Result<Vec<Vec<CorrelationBin>>> {
    let flat = Flat::new(points, fields, opts)?;
    let n = flat.points.len();
    let grid = CellGrid::new(&flat.points, flat.r_max / 2.0);
    // Pad the query so that no pair the exact test accepts is missed by rounding.
    let r_query = flat.r_max * (1.0 + 1e-9);
    let mut totals = Totals::new(&flat);
    let progress = crate::util::progress(n as u64, "correlation");
    for block in (0..n).step_by(BLOCK) {
        let end = (block + BLOCK).min(n);
        let rows: Vec<Row> = (block..end)
            .into_par_iter()
            .map_init(
                || (flat.scratch(), Vec::<usize>::new()),
                |(scratch, js), i| {
                    js.clear();
                    grid.for_each_within(&flat.points[i], r_query, |j, _| {
                        if j > i {
                            js.push(j);
                        }
                    });
                    js.sort_unstable();
                    flat.row(i, js.iter().copied(), scratch)
                },
            )
            .collect();
        for r in &rows {
            totals.add(r);
        }
        progress.inc((end - block) as u64);
    }
    progress.finish_and_clear();
    Ok(totals.bins(&flat))
}

/// One field's correlation curve; see [`spatial_correlations`].
pub fn spatial_correlation(
    points: &[Vec<P3>],
    field: &[Vec<f64>],
    opts: &CorrelationOptions,
) -> Result<Vec<CorrelationBin>> {
    Ok(spatial_correlations(points, &[field], opts)?
        .pop()
        .expect("one field"))
}

/// All-pairs reference for [`spatial_correlations`] (O(N^2), single thread), for tests
/// and benchmarks. Same pair rule and summation order, so results are bitwise equal.
pub fn spatial_correlations_brute_force(
    points: &[Vec<P3>],
    fields: &[&[Vec<f64>]],
    opts: &CorrelationOptions,
) -> Result<Vec<Vec<CorrelationBin>>> {
    let flat = Flat::new(points, fields, opts)?;
    let n = flat.points.len();
    let mut totals = Totals::new(&flat);
    let mut scratch = flat.scratch();
    for i in 0..n {
        let row = flat.row(i, i + 1..n, &mut scratch);
        totals.add(&row);
    }
    Ok(totals.bins(&flat))
}

/// First distance at which the chosen series falls below `threshold`, interpolated
/// linearly between the centres of the last bin at or above it and the first bin below
/// it. Bins without a coefficient are skipped. If the first bin with a coefficient is
/// already below, its centre is returned (the curve starts decorrelated). `None` if the
/// series never falls below `threshold` within the bins.
pub fn decorrelation_distance_of(
    bins: &[CorrelationBin],
    threshold: f64,
    series: Series,
) -> Option<f64> {
    let mut prev: Option<(f64, f64)> = None;
    for b in bins {
        let Some(rho) = b.series(series) else {
            continue;
        };
        if rho < threshold {
            return Some(match prev {
                Some((d0, r0)) => d0 + (r0 - threshold) / (r0 - rho) * (b.distance - d0),
                None => b.distance,
            });
        }
        prev = Some((b.distance, rho));
    }
    None
}

/// [`decorrelation_distance_of`] on the all-pairs curve.
pub fn decorrelation_distance(bins: &[CorrelationBin], threshold: f64) -> Option<f64> {
    decorrelation_distance_of(bins, threshold, Series::All)
}

/// h_eff = half the decorrelation distance (module docs; paper: about 1.25 h).
pub fn effective_radius(bins: &[CorrelationBin], threshold: f64) -> Option<f64> {
    decorrelation_distance(bins, threshold).map(|d| d / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng_for;
    use rand::Rng;

    /// Persistent random walks in a box: `n` worms of `m` points spaced `step`.
    fn random_worms(n: usize, m: usize, side: f64, step: f64, seed: u64) -> Vec<Vec<P3>> {
        (0..n)
            .map(|w| {
                let mut rng = rng_for(seed, w as u64);
                let mut p = P3::new(
                    rng.gen_range(0.0..side),
                    rng.gen_range(0.0..side),
                    rng.gen_range(0.0..side),
                );
                let mut dir = P3::new(
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                )
                .normalize();
                (0..m)
                    .map(|_| {
                        let q = p;
                        let kick = P3::new(
                            rng.gen_range(-0.5..0.5),
                            rng.gen_range(-0.5..0.5),
                            rng.gen_range(-0.5..0.5),
                        );
                        dir = (dir + kick).normalize();
                        p += dir * step;
                        q
                    })
                    .collect()
            })
            .collect()
    }

    fn random_field(points: &[Vec<P3>], seed: u64) -> Vec<Vec<f64>> {
        let mut rng = rng_for(seed, 99);
        points
            .iter()
            .map(|w| {
                // Smooth along the worm plus noise, so intra-worm pairs correlate.
                let phase: f64 = rng.gen_range(0.0..6.0);
                w.iter()
                    .enumerate()
                    .map(|(i, _)| (0.3 * i as f64 + phase).sin() + rng.gen_range(-0.3..0.3))
                    .collect()
            })
            .collect()
    }

    #[test]
    fn indexed_equals_brute_force_bitwise() {
        let pts = random_worms(40, 25, 6.0, 0.6, 1);
        let f1 = random_field(&pts, 2);
        let f2 = random_field(&pts, 3);
        for min_arc in [0.0, 1.0] {
            let opts = CorrelationOptions {
                bin_width: 0.15,
                max_distance: 2.0,
                min_arc_separation: min_arc,
            };
            let fast = spatial_correlations(&pts, &[&f1, &f2], &opts).unwrap();
            let slow = spatial_correlations_brute_force(&pts, &[&f1, &f2], &opts).unwrap();
            assert_eq!(fast, slow);
            let total: u64 = fast[0].iter().map(|b| b.pairs).sum();
            assert!(total > 5000, "{total}");
            for b in &fast[0] {
                assert_eq!(b.pairs, b.intra_pairs + b.inter_pairs);
                // ceil(2.0 / 0.15) = 14 bins.
                assert!(b.hi <= 14.0 * 0.15 + 1e-12);
            }
            assert_eq!(fast[0].len(), 14);
            // Independent count of the intra-worm pairs the rule should keep: distinct
            // points of one worm, closer than 14 bins, at least min_arc apart along it.
            let mut want_intra = 0u64;
            for w in &pts {
                let s = cumulative_arc_length(w);
                for i in 0..w.len() {
                    for j in i + 1..w.len() {
                        if (w[i] - w[j]).norm() < 14.0 * 0.15 && s[j] - s[i] >= min_arc {
                            want_intra += 1;
                        }
                    }
                }
            }
            let got_intra: u64 = fast[0].iter().map(|b| b.intra_pairs).sum();
            assert_eq!(got_intra, want_intra);
            assert!(want_intra > 100);
        }
    }

    #[test]
    fn thread_count_does_not_change_the_result() {
        let pts = random_worms(120, 30, 8.0, 0.6, 7);
        let f = random_field(&pts, 8);
        let opts = CorrelationOptions::for_worm_radius(0.3);
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| spatial_correlation(&pts, &f, &opts).unwrap())
        };
        assert_eq!(run(1), run(3));
    }

    #[test]
    fn per_worm_constant_field_is_perfectly_correlated_within_worms() {
        let pts = random_worms(60, 20, 5.0, 0.5, 4);
        let mut rng = rng_for(4, 1000);
        let f: Vec<Vec<f64>> = pts
            .iter()
            .map(|w| vec![rng.gen_range(-1.0..1.0); w.len()])
            .collect();
        let bins =
            spatial_correlation(&pts, &f, &CorrelationOptions::for_worm_radius(0.3)).unwrap();
        let mut checked = 0;
        for b in &bins {
            if b.intra_pairs >= 2 {
                let r = b.intra_correlation.unwrap();
                assert!((r - 1.0).abs() < 1e-12, "{r}");
                checked += 1;
            }
            if b.inter_pairs > 2000 {
                // 60 independent worm values: inter-worm coefficient is sampling noise.
                assert!(b.inter_correlation.unwrap().abs() < 0.35, "{b:?}");
            }
        }
        assert!(checked >= 4);
    }

    /// A plane wave cos(k . x + phase) sampled at uniform random points has
    /// rho(r) = <cos(k . d)> over isotropic d of length r = sin(k r) / (k r).
    #[test]
    fn plane_wave_field_has_sinc_correlation() {
        let mut rng = rng_for(21, 0);
        let side = 14.0;
        let pts: Vec<Vec<P3>> = (0..12000)
            .map(|_| {
                vec![P3::new(
                    rng.gen_range(0.0..side),
                    rng.gen_range(0.0..side),
                    rng.gen_range(0.0..side),
                )]
            })
            .collect();
        let k = P3::new(0.6, -1.1, 0.8);
        let kn = k.norm();
        let f: Vec<Vec<f64>> = pts
            .iter()
            .map(|w| vec![(k.dot(&w[0]) + 0.4).cos()])
            .collect();
        let opts = CorrelationOptions {
            bin_width: 0.25,
            max_distance: 5.0,
            min_arc_separation: 0.0,
        };
        let bins = spatial_correlation(&pts, &f, &opts).unwrap();
        let mut worst: f64 = 0.0;
        for b in bins.iter().skip(2) {
            // Exact bin average of sinc(k r) weighted by the r^2 shell volume.
            let m = 200;
            let (mut num, mut den) = (0.0, 0.0);
            for q in 0..m {
                let r = b.lo + (q as f64 + 0.5) / m as f64 * (b.hi - b.lo);
                num += r * r * (kn * r).sin() / (kn * r);
                den += r * r;
            }
            let want = num / den;
            let got = b.correlation.unwrap();
            worst = worst.max((got - want).abs());
            assert_eq!(b.intra_pairs, 0);
        }
        assert!(worst < 0.03, "worst deviation from sinc: {worst}");
        // sinc first crosses 0.1 near k r = 2.86.
        let d = decorrelation_distance(&bins, 0.1).unwrap();
        let want = {
            // Solve sin(x)/x = 0.1 on (2, pi) by bisection.
            let (mut a, mut b) = (2.0f64, std::f64::consts::PI);
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if m.sin() / m > 0.1 {
                    a = m
                } else {
                    b = m
                }
            }
            0.5 * (a + b) / kn
        };
        assert!((d - want).abs() < 0.05, "{d} vs {want}");
    }

    fn bin(d: f64, rho: Option<f64>) -> CorrelationBin {
        CorrelationBin {
            distance: d,
            lo: d - 0.5,
            hi: d + 0.5,
            correlation: rho,
            pairs: 10,
            intra_correlation: None,
            intra_pairs: 0,
            inter_correlation: rho.map(|r| r / 2.0),
            inter_pairs: 10,
        }
    }

    #[test]
    fn decorrelation_distance_interpolates_and_skips_empty_bins() {
        let bins = vec![
            bin(0.5, Some(0.9)),
            bin(1.5, Some(0.5)),
            bin(2.5, None),
            bin(3.5, Some(0.0)),
            bin(4.5, Some(0.2)),
        ];
        // Crosses 0.1 between (1.5, 0.5) and (3.5, 0.0): 1.5 + 0.4/0.5 * 2 = 3.1.
        assert!((decorrelation_distance(&bins, 0.1).unwrap() - 3.1).abs() < 1e-12);
        assert!((effective_radius(&bins, 0.1).unwrap() - 1.55).abs() < 1e-12);
        // Inter series 0.45, 0.25, -, 0, 0.1: crosses 0.3 between 0.5 and 1.5.
        let d = decorrelation_distance_of(&bins, 0.3, Series::Inter).unwrap();
        assert!((d - (0.5 + 0.15 / 0.2)).abs() < 1e-12);
        assert_eq!(decorrelation_distance(&bins, -0.5), None);
        assert_eq!(decorrelation_distance(&bins, 0.95), Some(0.5));
        assert_eq!(decorrelation_distance_of(&bins, 0.1, Series::Intra), None);
    }

    #[test]
    fn bad_input_is_an_error() {
        let pts = random_worms(3, 5, 2.0, 0.5, 1);
        let f = random_field(&pts, 1);
        let mut opts = CorrelationOptions::for_worm_radius(0.3);
        assert!(spatial_correlation(&pts, &f[..2], &opts).is_err());
        let mut g = f.clone();
        g[1][2] = f64::NAN;
        assert!(spatial_correlation(&pts, &g, &opts)
            .unwrap_err()
            .to_string()
            .contains("worm index 1, point 2"));
        opts.bin_width = 0.0;
        assert!(spatial_correlation(&pts, &f, &opts).is_err());
    }
}
