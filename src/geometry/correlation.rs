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
//! Pairs come from a [`CellGrid`] with cells slightly wider than the largest distance:
//! every counted pair lies in one cell or in two adjacent cells, and each unordered
//! pair of adjacent cells is visited once (the cell itself plus 13 "forward"
//! neighbours), so the work is proportional to the number of pairs within the largest
//! distance, not to N^2, and no pair is looked at twice.
//!
//! To make the result independent of traversal order and thread count, each field is
//! centred on its mean and quantised to 31-bit integers of its largest |centred value|
//! before summing, and the Pearson sums are accumulated exactly in 128-bit integers
//! (integer addition is associative). The quantisation changes a value by at most
//! 2^-31 of the field's range, about 1e-9 in a coefficient, far below the sampling
//! noise of any bin; in exchange the cell-grid result is bitwise equal to
//! [`spatial_correlations_brute_force`] and to itself on any number of threads.
//!
//! # Decorrelation distance and h_eff
//!
//! The paper reads rho ~ 0 beyond |x - y| ~ 2.5 h as an effective radius h_eff =
//! 1.25 h: two tubes of radius h_eff touch when their centrelines are 2 h_eff apart,
//! so h_eff is half the distance at which the field decorrelates.
//!
//! That distance is read from a smooth curve, not from where the binned points first
//! dip below the threshold ([`fit_decorrelation`]). Bins with fewer than
//! [`DEFAULT_MIN_PAIRS`] pairs are left out, and the rest are fitted, weighted by
//! their pair counts, with rho(d) = exp(-(d / xi)^2), which is 1 at d = 0 (a field is
//! perfectly correlated with itself) and smooth there; the decorrelation distance is
//! where the fitted curve meets the threshold, d* = xi sqrt(ln(1 / threshold)). The
//! first-crossing reading ([`decorrelation_distance`]) depends on the point spacing:
//! worms sampled every 2h have intra-worm pairs only near multiples of 2h, so
//! alternate bins are nearly empty, a bin of a few pairs can decide it, and on the
//! authors' tangled cluster it moved from 1.16 h to 1.56 h between the points as
//! given and the same worms resampled at h/2. The fit gives 1.67 h and 1.64 h.
//!
//! The fit says when it cannot be estimated (fewer than three bins with enough pairs,
//! fewer than two of them above the threshold before d*, i.e. the decorrelation
//! happens within the point spacing, or fewer than two beyond it, i.e. not within the
//! range), rather than returning a number the data do not support.

use super::curve::cumulative_arc_length;
use super::grid::CellGrid;
use crate::error::{Error, Result};
use crate::P3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Threshold for [`decorrelation_distance`] when the caller has no better choice:
/// below 0.1 a Pearson coefficient is conventionally "negligible".
pub(crate) const DEFAULT_DECORRELATION_THRESHOLD: f64 = 0.1;

/// Binning and pair selection for [`spatial_correlations`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Series {
    #[default]
    All,
    Intra,
    Inter,
}

impl CorrelationBin {
    pub(crate) fn series(&self, s: Series) -> Option<f64> {
        match s {
            Series::All => self.correlation,
            Series::Intra => self.intra_correlation,
            Series::Inter => self.inter_correlation,
        }
    }
}

/// Values are quantised to this many bits of the field's largest |centred value|.
const QUANT_BITS: i32 = 30;

/// Flattened input shared by the indexed and the brute-force versions.
struct Prepared {
    points: Vec<P3>,
    worm: Vec<u32>,
    arc: Vec<f64>,
    /// `q[f][i]`: field `f` at point `i`, centred and quantised (`|q| <= 2^30`).
    q: Vec<Vec<i64>>,
    n_bins: usize,
    r_max: f64,
    bin_width: f64,
    min_arc: f64,
}

/// Per field and slot: sum over both orders of x and of x^2, and sum of x y.
const SUMS: usize = 3;

impl Prepared {
    fn new(points: &[Vec<P3>], fields: &[&[Vec<f64>]], opts: &CorrelationOptions) -> Result<Self> {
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
        let mut prep = Prepared {
            points: Vec::with_capacity(n),
            worm: Vec::with_capacity(n),
            arc: Vec::with_capacity(n),
            q: Vec::with_capacity(fields.len()),
            n_bins: opts.n_bins(),
            r_max: opts.n_bins() as f64 * opts.bin_width,
            bin_width: opts.bin_width,
            min_arc: opts.min_arc_separation,
        };
        for (wi, w) in points.iter().enumerate() {
            for (pi, p) in w.iter().enumerate() {
                if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                    return Err(Error::Invalid(format!(
                        "worm index {wi}, point {pi}: coordinate is not finite"
                    )));
                }
            }
            prep.points.extend_from_slice(w);
            prep.worm.extend(std::iter::repeat(wi as u32).take(w.len()));
            prep.arc.extend(cumulative_arc_length(w));
        }
        for (f, field) in fields.iter().enumerate() {
            if field.len() != points.len() {
                return Err(Error::Invalid(format!(
                    "field {f} has {} worms, the points have {}",
                    field.len(),
                    points.len()
                )));
            }
            let mut values = Vec::with_capacity(n);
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
                values.extend_from_slice(vals);
            }
            let mean = values.iter().sum::<f64>() / n.max(1) as f64;
            let max = values.iter().map(|v| (v - mean).abs()).fold(0.0, f64::max);
            let unit = 2f64.powi(QUANT_BITS);
            let scale = if max > 0.0 { max / unit } else { 1.0 };
            prep.q.push(
                values
                    .iter()
                    .map(|v| ((v - mean) / scale).round() as i64)
                    .collect(),
            );
        }
        Ok(prep)
    }

    fn n_fields(&self) -> usize {
        self.q.len()
    }

    /// Slot `2 bin + (0 intra | 1 inter)` of the pair (i, j), or None if it does not
    /// count. Symmetric in i and j, so every traversal classifies a pair the same way.
    #[inline]
    fn slot(&self, i: usize, j: usize) -> Option<usize> {
        let d = (self.points[i] - self.points[j]).norm_squared().sqrt();
        if d >= self.r_max || d.is_nan() {
            return None;
        }
        let k = (d / self.bin_width) as usize;
        if k >= self.n_bins {
            return None;
        }
        let intra = self.worm[i] == self.worm[j];
        if intra && self.min_arc > 0.0 && (self.arc[j] - self.arc[i]).abs() < self.min_arc {
            return None;
        }
        Some(2 * k + usize::from(!intra))
    }

    /// Put the per-point arrays in the order of `perm` (new position -> old index).
    fn permuted(&self, perm: &[u32]) -> Prepared {
        let pick_f = |v: &[f64]| perm.iter().map(|&i| v[i as usize]).collect::<Vec<_>>();
        Prepared {
            points: perm.iter().map(|&i| self.points[i as usize]).collect(),
            worm: perm.iter().map(|&i| self.worm[i as usize]).collect(),
            arc: pick_f(&self.arc),
            q: self
                .q
                .iter()
                .map(|v| perm.iter().map(|&i| v[i as usize]).collect())
                .collect(),
            n_bins: self.n_bins,
            r_max: self.r_max,
            bin_width: self.bin_width,
            min_arc: self.min_arc,
        }
    }
}

/// Exact integer sums per slot. Integer addition is associative, so any traversal and
/// any split over threads gives the same totals.
#[derive(Clone)]
struct Totals {
    counts: Vec<u64>,
    sums: Vec<i128>,
    nf: usize,
}

impl Totals {
    fn new(prep: &Prepared) -> Self {
        let slots = 2 * prep.n_bins;
        Totals {
            counts: vec![0; slots],
            sums: vec![0; slots * prep.n_fields() * SUMS],
            nf: prep.n_fields(),
        }
    }

    #[inline]
    fn add_pair(&mut self, prep: &Prepared, i: usize, j: usize) {
        let Some(s) = prep.slot(i, j) else { return };
        self.counts[s] += 1;
        let base = s * self.nf * SUMS;
        for f in 0..self.nf {
            let (x, y) = (prep.q[f][i] as i128, prep.q[f][j] as i128);
            let acc = &mut self.sums[base + f * SUMS..base + (f + 1) * SUMS];
            acc[0] += x + y;
            acc[1] += x * x + y * y;
            acc[2] += x * y;
        }
    }

    fn merge(mut self, other: Totals) -> Totals {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        for (a, b) in self.sums.iter_mut().zip(&other.sums) {
            *a += b;
        }
        self
    }

    fn pearson(&self, slots: &[usize], f: usize) -> (u64, Option<f64>) {
        let w = self.nf * SUMS;
        let mut pairs = 0u64;
        let mut acc = [0i128; SUMS];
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
        // In quantum units: the coefficient does not depend on the scale.
        let n = 2.0 * pairs as f64;
        let mean = acc[0] as f64 / n;
        let second = acc[1] as f64 / n;
        let var = second - mean * mean;
        let cov = 2.0 * acc[2] as f64 / n - mean * mean;
        if var <= 1e-12 * second || !var.is_finite() {
            return (pairs, None);
        }
        (pairs, Some((cov / var).clamp(-1.0, 1.0)))
    }

    fn bins(&self, prep: &Prepared) -> Vec<Vec<CorrelationBin>> {
        let width = prep.bin_width;
        (0..prep.n_fields())
            .map(|f| {
                (0..prep.n_bins)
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

/// The 13 neighbour offsets after (0, 0, 0) in lexicographic order: with the cell
/// itself they visit every unordered pair of neighbouring cells exactly once.
fn half_shell() -> Vec<(i64, i64, i64)> {
    let mut v = vec![];
    for dx in -1..=1 {
        for dy in -1..=1 {
            for dz in -1..=1 {
                if (dx, dy, dz) > (0, 0, 0) {
                    v.push((dx, dy, dz));
                }
            }
        }
    }
    v
}

/// Correlation curves of several fields over the same points, from one neighbour
/// search. `points[w]` are worm `w`'s points; `fields[f][w][i]` is field `f` at point
/// `i` of worm `w`. Returns one curve per field. See the module docs for the
/// definition, pair selection and determinism.
pub fn spatial_correlations(
    points: &[Vec<P3>],
    fields: &[&[Vec<f64>]],
    opts: &CorrelationOptions,
) -> Result<Vec<Vec<CorrelationBin>>> {
    let prep = Prepared::new(points, fields, opts)?;
    // Cells a little wider than r_max: every pair closer than r_max is then in the same
    // or an adjacent cell, with a margin far above rounding in the cell keys.
    let grid = CellGrid::new(&prep.points, prep.r_max * (1.0 + 1e-9));
    let sorted = prep.permuted(grid.sorted_indices());
    let shell = half_shell();
    let progress = crate::util::progress(grid.n_cells() as u64, "correlation");
    let totals = (0..grid.n_cells())
        .into_par_iter()
        .fold(
            || Totals::new(&sorted),
            |mut acc, c| {
                let own = grid.cell_positions(c);
                for a in own.clone() {
                    for b in a + 1..own.end {
                        acc.add_pair(&sorted, a, b);
                    }
                }
                let k = grid.cell_key(c);
                for &(dx, dy, dz) in &shell {
                    if let Some(nb) = grid.find_cell((k.0 + dx, k.1 + dy, k.2 + dz)) {
                        let other = grid.cell_positions(nb);
                        for a in own.clone() {
                            for b in other.clone() {
                                acc.add_pair(&sorted, a, b);
                            }
                        }
                    }
                }
                progress.inc(1);
                acc
            },
        )
        .reduce(|| Totals::new(&sorted), Totals::merge);
    progress.finish_and_clear();
    Ok(totals.bins(&sorted))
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
/// and benchmarks. Same pair rule and exact integer sums, so results are bitwise equal.
pub fn spatial_correlations_brute_force(
    points: &[Vec<P3>],
    fields: &[&[Vec<f64>]],
    opts: &CorrelationOptions,
) -> Result<Vec<Vec<CorrelationBin>>> {
    let prep = Prepared::new(points, fields, opts)?;
    let n = prep.points.len();
    let mut totals = Totals::new(&prep);
    for i in 0..n {
        for j in i + 1..n {
            totals.add_pair(&prep, i, j);
        }
    }
    Ok(totals.bins(&prep))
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

/// h_eff = half the fitted decorrelation distance of the all-pairs curve, with bins of
/// fewer than [`DEFAULT_MIN_PAIRS`] pairs left out ([`fit_decorrelation`]; paper: about
/// 1.25 h). `None` when the fit cannot be estimated.
pub fn effective_radius(bins: &[CorrelationBin], threshold: f64) -> Option<f64> {
    fit_decorrelation(bins, threshold, DEFAULT_MIN_PAIRS, Series::All)
        .distance
        .map(|d| d / 2.0)
}

/// Bins with fewer pairs than this are left out of [`fit_decorrelation`] (and drawn
/// hollow): the standard error of a Pearson coefficient over n pairs is about
/// 1 / sqrt(n), 0.14 at 50 pairs, and the pairs of one bin are not independent.
pub const DEFAULT_MIN_PAIRS: u64 = 50;

/// The smooth curve rho(d) = exp(-(d / xi)^2) fitted to a correlation series, and the
/// decorrelation distance read from it (module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DecorrelationFit {
    /// Which series was fitted.
    #[serde(skip)]
    pub series: Series,
    pub threshold: f64,
    /// Bins with fewer pairs were left out.
    pub min_pairs: u64,
    /// Bins with a coefficient and at least `min_pairs` pairs: the fitted data.
    pub bins_used: usize,
    /// Fitted length xi (same units as the distances).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// Pair-weighted RMS difference between the used bins and the fitted curve.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_residual: Option<f64>,
    /// Where the fitted curve meets the threshold, d* = xi sqrt(ln(1 / threshold));
    /// `None` when it cannot be estimated (then `not_estimated` says why).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distance: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub not_estimated: Option<String>,
}

impl DecorrelationFit {
    /// The fitted curve at distance `d` (None without a fit).
    pub fn curve(&self, d: f64) -> Option<f64> {
        self.scale.map(|xi| (-(d / xi).powi(2)).exp())
    }
}

impl CorrelationBin {
    /// Pairs behind the chosen series' coefficient.
    pub(crate) fn pairs_of(&self, s: Series) -> u64 {
        match s {
            Series::All => self.pairs,
            Series::Intra => self.intra_pairs,
            Series::Inter => self.inter_pairs,
        }
    }
}

/// Fit rho(d) = exp(-(d / xi)^2) to the bins of `series` that have a coefficient and at
/// least `min_pairs` pairs, by least squares weighted by pair count, and read the
/// decorrelation distance where the curve meets `threshold` (module docs). The fit is
/// a log-spaced scan of xi from a quarter of the bin width to four times the largest
/// distance, refined by golden-section search, so it is deterministic.
pub fn fit_decorrelation(
    bins: &[CorrelationBin],
    threshold: f64,
    min_pairs: u64,
    series: Series,
) -> DecorrelationFit {
    let used: Vec<(f64, f64, f64)> = bins
        .iter()
        .filter(|b| b.pairs_of(series) >= min_pairs.max(1))
        .filter_map(|b| {
            let r = b.series(series)?;
            Some((b.distance, r, b.pairs_of(series) as f64))
        })
        .collect();
    let mut fit = DecorrelationFit {
        series,
        threshold,
        min_pairs,
        bins_used: used.len(),
        scale: None,
        rms_residual: None,
        distance: None,
        not_estimated: None,
    };
    let fail = |mut f: DecorrelationFit, why: String| {
        f.not_estimated = Some(why);
        f
    };
    if !(threshold > 0.0 && threshold < 1.0) {
        return fail(
            fit,
            format!("the threshold {threshold} is not between 0 and 1"),
        );
    }
    if used.len() < 3 {
        return fail(
            fit,
            format!(
                "only {} distance bins have at least {min_pairs} pairs (3 needed)",
                used.len()
            ),
        );
    }
    let width = bins
        .first()
        .map(|b| b.hi - b.lo)
        .filter(|w| *w > 0.0)
        .unwrap_or(1.0);
    let d_max = bins.last().map(|b| b.hi).unwrap_or(1.0).max(width);
    let cost = |xi: f64| -> f64 {
        used.iter()
            .map(|&(d, r, n)| n * (r - (-(d / xi).powi(2)).exp()).powi(2))
            .sum()
    };
    // Scan ln xi, then refine the best grid cell by golden-section search.
    let (lo, hi) = ((0.25 * width).ln(), (4.0 * d_max).ln());
    const GRID: usize = 400;
    let at = |k: usize| (lo + (hi - lo) * k as f64 / GRID as f64).exp();
    let mut best = 0;
    let mut best_cost = f64::INFINITY;
    for k in 0..=GRID {
        let c = cost(at(k));
        if c < best_cost {
            best_cost = c;
            best = k;
        }
    }
    if best == 0 || best == GRID {
        return fail(
            fit,
            "the fitted decorrelation length runs to the edge of the search range".into(),
        );
    }
    let (mut a, mut b) = (at(best - 1).ln(), at(best + 1).ln());
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let (x1, x2) = (b - g * (b - a), a + g * (b - a));
        if cost(x1.exp()) <= cost(x2.exp()) {
            b = x2;
        } else {
            a = x1;
        }
    }
    let xi = (0.5 * (a + b)).exp();
    let total: f64 = used.iter().map(|u| u.2).sum();
    fit.scale = Some(xi);
    fit.rms_residual = Some((cost(xi) / total).sqrt());
    let d_star = xi * (1.0 / threshold).ln().sqrt();
    let above = used
        .iter()
        .filter(|u| u.0 < d_star && u.1 >= threshold)
        .count();
    let beyond = used.iter().filter(|u| u.0 > d_star).count();
    if above < 2 {
        return fail(
            fit,
            format!(
                "not resolved: {above} bin(s) with at least {min_pairs} pairs lie above rho = {threshold} before the fitted crossing at {d_star:.4} (2 needed); the field decorrelates within about one point spacing"
            ),
        );
    }
    if beyond < 2 {
        return fail(
            fit,
            format!(
                "the fitted curve meets rho = {threshold} at {d_star:.4}, with {beyond} bin(s) of at least {min_pairs} pairs beyond it (2 needed): widen the correlation range"
            ),
        );
    }
    fit.distance = Some(d_star);
    fit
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

    /// Textbook two-column Pearson in f64 over an explicit pair list, both orders.
    #[test]
    fn quantised_sums_match_a_floating_point_pearson() {
        let pts = random_worms(30, 20, 5.0, 0.6, 9);
        let f = random_field(&pts, 10);
        let opts = CorrelationOptions {
            bin_width: 0.5,
            max_distance: 2.0,
            min_arc_separation: 0.0,
        };
        let bins = spatial_correlation(&pts, &f, &opts).unwrap();
        let flat_p: Vec<P3> = pts.iter().flatten().copied().collect();
        let flat_f: Vec<f64> = f.iter().flatten().copied().collect();
        for b in &bins {
            let (mut xs, mut ys) = (vec![], vec![]);
            for i in 0..flat_p.len() {
                for j in i + 1..flat_p.len() {
                    let d = (flat_p[i] - flat_p[j]).norm();
                    if d >= b.lo && d < b.hi {
                        xs.extend([flat_f[i], flat_f[j]]);
                        ys.extend([flat_f[j], flat_f[i]]);
                    }
                }
            }
            let n = xs.len() as f64;
            let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
            let cov: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
            let vx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
            let vy: f64 = ys.iter().map(|y| (y - my).powi(2)).sum();
            let want = cov / (vx * vy).sqrt();
            assert_eq!(b.pairs as usize, xs.len() / 2);
            let got = b.correlation.unwrap();
            assert!((got - want).abs() < 1e-8, "{got} vs {want}");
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
        // Inter series 0.45, 0.25, -, 0, 0.1: crosses 0.3 between 0.5 and 1.5.
        let d = decorrelation_distance_of(&bins, 0.3, Series::Inter).unwrap();
        assert!((d - (0.5 + 0.15 / 0.2)).abs() < 1e-12);
        assert_eq!(decorrelation_distance(&bins, -0.5), None);
        assert_eq!(decorrelation_distance(&bins, 0.95), Some(0.5));
        assert_eq!(decorrelation_distance_of(&bins, 0.1, Series::Intra), None);
    }

    /// Bins of width `w` out to `max` holding exp(-(d / xi)^2) plus `noise(k)`, with
    /// `pairs(k)` pairs each.
    fn gaussian_bins(
        xi: f64,
        w: f64,
        max: f64,
        pairs: impl Fn(usize) -> u64,
        noise: impl Fn(usize) -> f64,
    ) -> Vec<CorrelationBin> {
        let n = (max / w).round() as usize;
        (0..n)
            .map(|k| {
                let d = (k as f64 + 0.5) * w;
                let p = pairs(k);
                CorrelationBin {
                    distance: d,
                    lo: k as f64 * w,
                    hi: (k + 1) as f64 * w,
                    correlation: (p >= 2).then(|| (-(d / xi).powi(2)).exp() + noise(k)),
                    pairs: p,
                    intra_correlation: None,
                    intra_pairs: 0,
                    inter_correlation: None,
                    inter_pairs: 0,
                }
            })
            .collect()
    }

    #[test]
    fn fit_recovers_the_length_of_a_gaussian_correlation() {
        let xi = 0.65;
        let d_star = xi * (10f64).ln().sqrt();
        let exact = gaussian_bins(xi, 0.075, 3.0, |_| 500, |_| 0.0);
        let f = fit_decorrelation(&exact, 0.1, DEFAULT_MIN_PAIRS, Series::All);
        assert_eq!(f.bins_used, 40);
        assert!((f.scale.unwrap() - xi).abs() < 1e-6, "{f:?}");
        assert!((f.distance.unwrap() - d_star).abs() < 1e-5, "{f:?}");
        assert!(f.rms_residual.unwrap() < 1e-6);
        assert!((f.curve(d_star).unwrap() - 0.1).abs() < 1e-9);
        assert!((effective_radius(&exact, 0.1).unwrap() - d_star / 2.0).abs() < 1e-5);
        // Noise of +-0.05 moves d* by little.
        let noisy = gaussian_bins(
            xi,
            0.075,
            3.0,
            |_| 500,
            |k| if k % 2 == 0 { 0.05 } else { -0.05 },
        );
        let g = fit_decorrelation(&noisy, 0.1, DEFAULT_MIN_PAIRS, Series::All);
        assert!((g.distance.unwrap() - d_star).abs() < 0.03, "{g:?}");
    }

    #[test]
    fn bins_below_the_pair_minimum_do_not_move_the_fit() {
        // Points 2h apart: every other bin holds a handful of pairs with wild values,
        // as the same-worm curve of a tangle sampled at 2h does.
        let xi = 0.6;
        let clean = gaussian_bins(
            xi,
            0.075,
            3.0,
            |k| if k % 2 == 0 { 400 } else { 0 },
            |_| 0.0,
        );
        let wild = gaussian_bins(
            xi,
            0.075,
            3.0,
            |k| if k % 2 == 0 { 400 } else { 6 },
            |k| {
                if k % 4 == 1 {
                    -0.8
                } else if k % 2 == 1 {
                    0.8
                } else {
                    0.0
                }
            },
        );
        let a = fit_decorrelation(&clean, 0.1, DEFAULT_MIN_PAIRS, Series::All);
        let b = fit_decorrelation(&wild, 0.1, DEFAULT_MIN_PAIRS, Series::All);
        assert_eq!(a, b);
        assert!((a.scale.unwrap() - xi).abs() < 1e-6);
        assert_eq!(a.bins_used, 20);
        // With no minimum they are fitted too, at the small weight of their counts.
        let c = fit_decorrelation(&wild, 0.1, 1, Series::All);
        assert_eq!(c.bins_used, 40);
        assert!((c.scale.unwrap() - xi).abs() < 1e-3, "{c:?}");
        // The first-crossing reading is decided by a 6-pair bin pushed down by 0.8:
        // under half the true d* = 0.91.
        let first = decorrelation_distance(&wild, 0.1).unwrap();
        assert!(first < 0.45, "{first}");
        assert!((a.distance.unwrap() - 0.6 * 10f64.ln().sqrt()).abs() < 1e-5);
    }

    #[test]
    fn fit_says_when_it_cannot_be_estimated() {
        // Too few bins with enough pairs.
        let few = gaussian_bins(0.6, 0.075, 3.0, |k| if k < 2 { 100 } else { 10 }, |_| 0.0);
        let f = fit_decorrelation(&few, 0.1, 50, Series::All);
        assert_eq!((f.distance, f.bins_used), (None, 2));
        assert!(f.not_estimated.unwrap().contains("only 2 distance bins"));
        // Decorrelated within the first populated bin: nothing resolves the fall.
        let fast = gaussian_bins(0.3, 0.075, 3.0, |k| if k >= 6 { 100 } else { 0 }, |_| 0.0);
        let f = fit_decorrelation(&fast, 0.1, 50, Series::All);
        assert_eq!(f.distance, None);
        assert!(f.not_estimated.unwrap().contains("not resolved"));
        // Still correlated at the end of the range.
        let slow = gaussian_bins(5.0, 0.075, 3.0, |_| 100, |_| 0.0);
        let f = fit_decorrelation(&slow, 0.1, 50, Series::All);
        assert_eq!(f.distance, None);
        assert!(f.not_estimated.unwrap().contains("beyond it"));
        // Intra-worm series without pairs; a threshold out of range.
        let f = fit_decorrelation(&slow, 0.1, 50, Series::Intra);
        assert_eq!((f.distance, f.bins_used), (None, 0));
        assert!(fit_decorrelation(&slow, 1.5, 50, Series::All)
            .not_estimated
            .unwrap()
            .contains("threshold"));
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
