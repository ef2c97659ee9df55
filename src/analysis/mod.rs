//! The full analysis of one tangle (main text Figs. 1-2): fields, their correlation,
//! topology at one contact radius and over a sweep, and the tangle spacing.
//!
//! [`analyze`] computes, `crate::output::analysis::write_outputs` writes; both are library functions
//! so that `reconstruct` and `simulate` produce the same report as `analyze` without
//! going through the CLI. One [`PairTable`] (built for the largest radius asked for)
//! serves the chosen radius and every radius of the sweep, so a sweep costs no extra
//! linking numbers.

pub mod report;

use crate::error::{Error, Result};
use crate::geometry::correlation::{
    self, CorrelationOptions, DecorrelationFit, Series, DEFAULT_DECORRELATION_THRESHOLD,
    DEFAULT_MIN_PAIRS,
};
use crate::geometry::fields::{tangle_fields, FieldCorrelations, FieldSummary, TangleFields};
use crate::geometry::spacing::{tangle_spacing, TangleSpacing};
use crate::topology::{self, ContactSummary, PairTable, PairTableOptions, SweepPoint};
use crate::Tangle;

/// Tangles up to this many worms get dense N x N matrices (all pairs computed); above
/// it only pairs within the largest contact radius are kept, as sparse lists.
pub const DEFAULT_DENSE_LIMIT: usize = 300;

/// A range of contact radii `START:STOP:COUNT` (inclusive ends).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RadiusRange {
    pub start: f64,
    pub stop: f64,
    pub count: usize,
}

impl RadiusRange {
    /// The default sweep, 0.5 h to 2.5 h in steps of h/20: wide enough to show the
    /// sharp rise of T_c between r = h and 1.25 h that the reference tangles have.
    pub fn default_for(h: f64) -> Self {
        RadiusRange {
            start: 0.5 * h,
            stop: 2.5 * h,
            count: 41,
        }
    }

    /// Parse `START:STOP:COUNT`.
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        let parts: Vec<&str> = s.split(':').collect();
        let bad = || format!("'{s}' is not START:STOP:COUNT (e.g. 0.15:0.75:41)");
        if parts.len() != 3 {
            return Err(bad());
        }
        let start: f64 = parts[0].trim().parse().map_err(|_| bad())?;
        let stop: f64 = parts[1].trim().parse().map_err(|_| bad())?;
        let count: usize = parts[2].trim().parse().map_err(|_| bad())?;
        let r = RadiusRange { start, stop, count };
        r.check().map_err(|e| format!("'{s}': {e}"))?;
        Ok(r)
    }

    fn check(&self) -> std::result::Result<(), String> {
        if !(self.start.is_finite()
            && self.stop.is_finite()
            && self.start >= 0.0
            && self.stop >= self.start)
        {
            return Err("radii must be finite with 0 <= START <= STOP".into());
        }
        if self.count == 0 || self.count > 100_000 {
            return Err("COUNT must be between 1 and 100000".into());
        }
        Ok(())
    }

    pub(crate) fn radii(&self) -> Vec<f64> {
        topology::radius_range(self.start, self.stop, self.count)
    }
}

/// Settings of [`analyze`]; `Default` gives the paper's conventions.
#[derive(Debug, Clone, PartialEq)]
pub struct AnalyzeOptions {
    /// Tube radius r for contact; default h_eff = 1.25 h.
    pub contact_radius: Option<f64>,
    /// Radii for T_c(r) and `<d>(r)`; default [`RadiusRange::default_for`].
    pub sweep: Option<RadiusRange>,
    /// Dense matrices up to this many worms.
    pub dense_limit: usize,
    /// Correlation binning; default [`CorrelationOptions::for_worm_radius`].
    pub correlation: Option<CorrelationOptions>,
    /// Resample centrelines at this arc-length spacing before computing fields.
    pub resample_spacing: Option<f64>,
    /// Threshold for the decorrelation distance of the strain field.
    pub decorrelation_threshold: f64,
    /// Correlation bins with fewer pairs are left out of the h_eff fit (and drawn
    /// hollow).
    pub min_bin_pairs: u64,
}

impl Default for AnalyzeOptions {
    fn default() -> Self {
        AnalyzeOptions {
            contact_radius: None,
            sweep: None,
            dense_limit: DEFAULT_DENSE_LIMIT,
            correlation: None,
            resample_spacing: None,
            decorrelation_threshold: DEFAULT_DECORRELATION_THRESHOLD,
            min_bin_pairs: DEFAULT_MIN_PAIRS,
        }
    }
}

/// Everything [`analyze`] found, in memory.
#[derive(Debug, Clone)]
pub struct Analysis {
    pub worm_radius: f64,
    pub contact_radius: f64,
    pub sweep_range: RadiusRange,
    pub table: PairTable,
    pub contact: ContactSummary,
    pub sweep: Vec<SweepPoint>,
    pub fields: TangleFields,
    pub field_summary: FieldSummary,
    pub correlations: FieldCorrelations,
    pub correlation_options: CorrelationOptions,
    /// Distance at which the smooth curve fitted to the strain correlation meets the
    /// threshold ([`Analysis::strain_fit`]); h_eff is half of it.
    pub strain_decorrelation_distance: Option<f64>,
    /// Distance at which the binned chirality correlation first drops below the
    /// threshold (the first-crossing reading,
    /// [`correlation::decorrelation_distance`]).
    pub chirality_decorrelation_distance: Option<f64>,
    /// The fits to the all-pairs strain and chirality correlations
    /// ([`correlation::fit_decorrelation`]).
    pub strain_fit: DecorrelationFit,
    pub chirality_fit: DecorrelationFit,
    pub spacing: Option<TangleSpacing>,
    pub decorrelation_threshold: f64,
    /// Signs that the worm radius does not belong to these points (see
    /// [`radius_warnings`]); the numbers are still computed, the user decides.
    pub warnings: Vec<String>,
}

impl Analysis {
    /// Whether N x N matrices were computed (all pairs) or only contact candidates.
    pub fn dense(&self) -> bool {
        self.table.all_pairs
    }

    /// `tangle` with the points the fields were computed on (the resampled ones when
    /// resampling was asked), so that figures and VTK pair each value with its point.
    pub(crate) fn fields_tangle(&self, tangle: &Tangle) -> Result<Tangle> {
        let worms = tangle
            .worms()
            .iter()
            .zip(&self.fields.points)
            .map(|(w, pts)| crate::Worm {
                points: pts.clone(),
                ..w.clone()
            })
            .collect();
        Ok(tangle.clone().with_worms(worms)?)
    }
}

/// Analyse `tangle`, whose worm radius must be set (see [`Tangle::require_radius`]).
pub fn analyze(tangle: &Tangle, opts: &AnalyzeOptions) -> Result<Analysis> {
    let h = tangle
        .worm_radius()
        .filter(|h| h.is_finite() && *h > 0.0)
        .ok_or_else(|| {
            Error::Invalid("the tangle has no worm radius: give it (--worm-radius H, or worm_radius= in Python)".into())
        })?;
    let r = opts
        .contact_radius
        .unwrap_or(topology::DEFAULT_CONTACT_FACTOR * h);
    if !(r.is_finite() && r > 0.0) {
        return Err(Error::Invalid(format!(
            "contact radius {r} must be a positive number"
        )));
    }
    let sweep_range = opts.sweep.unwrap_or_else(|| RadiusRange::default_for(h));
    sweep_range.check().map_err(Error::Invalid)?;
    let r_max = r.max(sweep_range.stop);
    let table = topology::pair_table(
        tangle,
        r_max,
        PairTableOptions::auto(tangle.n_worms(), opts.dense_limit),
    )?;
    let contact = topology::contact_summary(&table, r)?;
    let sweep = topology::radius_sweep(&table, &sweep_range.radii())?;

    let fields = tangle_fields(tangle, h, opts.resample_spacing)?;
    let correlation_options = opts
        .correlation
        .unwrap_or_else(|| CorrelationOptions::for_worm_radius(h));
    let correlations = fields.correlations(&correlation_options)?;
    let threshold = opts.decorrelation_threshold;
    let fit =
        |bins| correlation::fit_decorrelation(bins, threshold, opts.min_bin_pairs, Series::All);
    let strain_fit = fit(&correlations.strain);
    let chirality_fit = fit(&correlations.chirality);
    let strain_decorrelation_distance = strain_fit.distance;
    let chirality_decorrelation_distance =
        correlation::decorrelation_distance(&correlations.chirality, threshold);
    // The spacing needs another worm to measure to; a single worm simply has none.
    let all_cut = tangle
        .worms()
        .iter()
        .all(|w| w.cut_ends.start && w.cut_ends.end);
    let spacing = if tangle.n_worms() >= 2 && !all_cut {
        Some(tangle_spacing(tangle)?)
    } else {
        None
    };
    let mut warnings = radius_warnings(tangle, &table, h);
    if let Some(why) = &strain_fit.not_estimated {
        warnings.push(format!(
            "h_eff (from the strain correlation) not estimated: {why}"
        ));
    }
    if let Some(s) = &spacing {
        if s.n_cut_ends_excluded > 0 {
            warnings.push(format!(
                "tangle spacing l leaves out {} of {} worm ends that are cut by the edge of the data",
                s.n_cut_ends_excluded,
                s.ends.len()
            ));
        }
    } else if all_cut && tangle.n_worms() >= 2 {
        warnings.push("every worm end is cut by the edge of the data: no tangle spacing l".into());
    }
    Ok(Analysis {
        warnings,
        worm_radius: h,
        contact_radius: r,
        sweep_range,
        field_summary: fields.summary(),
        table,
        contact,
        sweep,
        fields,
        correlations,
        correlation_options,
        strain_decorrelation_distance,
        chirality_decorrelation_distance,
        strain_fit,
        chirality_fit,
        spacing,
        decorrelation_threshold: threshold,
    })
}

/// Worm tubes do not pass through each other, and a worm is many radii long (blackworms
/// about 40 diameters). A radius under which most worms are only a few radii long, or
/// most worm pairs interpenetrate by more than a radius (centrelines closer than h), is
/// almost always a radius in other units than the points (a worm_radius of 5 for points
/// 0.5 apart). Both are cheap to see and ruin every contact count, so they are said.
pub fn radius_warnings(tangle: &Tangle, table: &PairTable, h: f64) -> Vec<String> {
    let mut out = Vec::new();
    let lengths: Vec<f64> = tangle.worms().iter().map(|w| w.length() / h).collect();
    if let Some(m) = crate::numbers::median(&lengths) {
        if m < 4.0 {
            out.push(format!(
                "the median worm is only {m:.2} worm radii long (h = {h} {}): is the radius in the units of the points?",
                tangle.units()
            ));
        }
    }
    let n = tangle.n_worms();
    let pairs = n * n.saturating_sub(1) / 2;
    if pairs >= 3 {
        let deep = table.records.iter().filter(|r| r.min_distance < h).count();
        if 2 * deep > pairs {
            out.push(format!(
                "{deep} of {pairs} worm pairs come closer than one worm radius (h = {h} {}): worms would pass through each other; is the radius too large?",
                tangle.units()
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radius_range_parses_and_rejects() {
        let r = RadiusRange::parse("0.1:0.5:5").unwrap();
        let radii = r.radii();
        assert_eq!(radii.len(), 5);
        for (got, want) in radii.iter().zip([0.1, 0.2, 0.3, 0.4, 0.5]) {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
        assert!(RadiusRange::parse("0.5:0.1:5").is_err());
        assert!(RadiusRange::parse("0.1:0.5").is_err());
        assert!(RadiusRange::parse("a:0.5:3").is_err());
        assert!(RadiusRange::parse("0.1:0.5:0").is_err());
    }
}
