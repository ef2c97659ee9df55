//! What `analysis.json` holds ([`AnalysisReport`]) and the terminal summary of an
//! [`Analysis`]: typed data shared by the writer (`crate::output::analysis`, which
//! also writes the CSV files, the VTK fields and the figures) and every reader, so
//! that the two cannot drift apart. Large tangles get sparse pair lists instead of
//! N x N matrices, and the JSON says so, so that 10 000 worms do not produce a
//! gigabyte of zeros.

use super::{Analysis, RadiusRange};
use crate::error::Result;
use crate::geometry::correlation::CorrelationBin;
use crate::geometry::correlation::CorrelationOptions;
use crate::geometry::fields::FieldSummary;
use crate::io::report::Report;
use crate::topology::SweepPoint;
use crate::{Tangle, Units};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `analysis.json`: the numbers of an [`Analysis`] that are not in its CSV files
/// (per-point fields are in `tangle_fields.vtk`), written by `analyze`, by
/// `reconstruct` for the tangle it builds, and by the Python package's
/// `Analysis.write`; `Analysis.report()` is the same without the matrices. Lengths
/// are in `units`; keys ending in `_over_h` are in units of the worm radius h.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnalysisReport {
    pub n_worms: usize,
    pub n_points: usize,
    pub units: Units,
    /// h.
    pub worm_radius: f64,
    /// r, the tube radius contacts and T_c are measured at.
    pub contact_radius: f64,
    pub contact_radius_over_h: f64,
    /// T_c at r.
    pub total_contact_link_per_worm: f64,
    /// `<d>` at r.
    pub mean_degree: f64,
    /// Row sums of the contact-link matrix, worm by worm (their mean is T_c).
    pub contact_link_per_worm: Vec<f64>,
    /// Tangle-graph degree of each worm (their mean is `<d>`).
    pub degree: Vec<usize>,
    /// Pairs within 2r.
    pub n_contacts: usize,
    /// (i, j, cLk_ij) with cLk_ij >= 1/2, written as `[i, j, cLk]`.
    pub tangle_graph_edges: Vec<(usize, usize, f64)>,
    /// cLk of every pair with cLk > 0 (the histogram of Fig. 2E).
    pub pair_contact_links: Vec<f64>,
    /// T_c and `<d>` against r (Fig. 2F), over `radius_sweep_range`.
    pub radius_sweep: Vec<SweepPoint>,
    pub radius_sweep_range: RadiusRange,
    pub strain_correlation: Vec<CorrelationBin>,
    pub chirality_correlation: Vec<CorrelationBin>,
    pub correlation_options: CorrelationOptions,
    /// The Pearson coefficient below which a field counts as decorrelated.
    pub decorrelation_threshold: f64,
    pub field_summary: FieldSummary,
    /// The tangle's own record of where it came from.
    pub provenance: serde_json::Map<String, serde_json::Value>,
    /// Signs that the worm radius does not belong to the points, and what was left out.
    pub warnings: Vec<String>,
    /// Tangle spacing l (absent with fewer than two worms or every end cut), the same
    /// from the last ends only, how many cut ends it left out, and l / h.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tangle_spacing: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tangle_spacing_last_end: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tangle_spacing_cut_ends_excluded: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tangle_spacing_over_h: Option<f64>,
    /// Where the smooth curve fitted to the strain correlation meets the threshold
    /// (absent when it cannot be estimated; `warnings` says why), and h_eff = half of
    /// it, also over h.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strain_decorrelation_distance: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_radius_from_strain: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_radius_from_strain_over_h: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chirality_decorrelation_distance: Option<f64>,
    /// Arc-length spacing the fields were computed at, when resampled.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resample_spacing: Option<f64>,
    /// `dense` (N x N matrices below) or `sparse` (the matrices are `pairs.csv`).
    /// The matrices are in the file, not in [`AnalysisReport::new`]'s report.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matrix_format: Option<MatrixFormat>,
    /// Lk_ij of open curves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linking_matrix: Option<Matrix>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_distance_matrix: Option<Matrix>,
    /// cLk_ij at r.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact_link_matrix: Option<Matrix>,
}

impl Report for AnalysisReport {
    const SCHEMA: &'static str = "tanglekit.analysis";
    const VERSION: u64 = 1;
    const WRITTEN_BY: &'static str = "tanglekit analyze";
}

/// How the pair matrices of `analysis.json` are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MatrixFormat {
    /// Every pair computed: N x N rows in the JSON and the matrix CSVs.
    Dense,
    /// Only pairs within reach of the largest contact radius, in `pairs.csv`.
    Sparse,
}

/// One pair matrix of `analysis.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Matrix {
    /// Rows of the N x N matrix.
    Dense(Vec<Vec<f64>>),
    /// Where the pairs are instead.
    Sparse(SparsePairs),
}

/// The pair list that stands for the matrices of a large tangle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SparsePairs {
    /// `sparse`.
    pub format: String,
    /// `pairs.csv`, beside `analysis.json`.
    pub file: String,
    pub columns: Vec<String>,
    /// Rows of the file.
    pub pairs: usize,
    pub note: String,
}

impl AnalysisReport {
    /// The report of `a` on `tangle`, without the matrices (which
    /// `crate::output::analysis::write_outputs` adds to the file).
    pub fn new(a: &Analysis, tangle: &Tangle) -> Self {
        let h = a.worm_radius;
        let spacing = a.spacing.as_ref();
        let strain_d = a.strain_decorrelation_distance;
        AnalysisReport {
            n_worms: tangle.n_worms(),
            n_points: tangle.n_points(),
            units: tangle.units().clone(),
            worm_radius: h,
            contact_radius: a.contact_radius,
            contact_radius_over_h: a.contact_radius / h,
            total_contact_link_per_worm: a.contact.total_contact_link_per_worm,
            mean_degree: a.contact.mean_degree,
            contact_link_per_worm: a.contact.contact_link_per_worm.clone(),
            degree: a.contact.degree.clone(),
            n_contacts: a.contact.contacts.len(),
            tangle_graph_edges: a.contact.edges.clone(),
            pair_contact_links: a.contact.pair_contact_links.clone(),
            radius_sweep: a.sweep.clone(),
            radius_sweep_range: a.sweep_range,
            strain_correlation: a.correlations.strain.clone(),
            chirality_correlation: a.correlations.chirality.clone(),
            correlation_options: a.correlation_options,
            decorrelation_threshold: a.decorrelation_threshold,
            field_summary: a.field_summary.clone(),
            provenance: tangle.provenance.clone(),
            warnings: a.warnings.clone(),
            tangle_spacing: spacing.map(|s| s.spacing),
            tangle_spacing_last_end: spacing.map(|s| s.spacing_last_end),
            tangle_spacing_cut_ends_excluded: spacing.map(|s| s.n_cut_ends_excluded),
            tangle_spacing_over_h: spacing.map(|s| s.spacing / h),
            strain_decorrelation_distance: strain_d,
            // h_eff is half the distance at which two tubes' strains decorrelate.
            effective_radius_from_strain: strain_d.map(|d| d / 2.0),
            effective_radius_from_strain_over_h: strain_d.map(|d| d / 2.0 / h),
            chirality_decorrelation_distance: a.chirality_decorrelation_distance,
            resample_spacing: a.fields.resample_spacing,
            matrix_format: None,
            linking_matrix: None,
            min_distance_matrix: None,
            contact_link_matrix: None,
        }
    }
}

/// Read an `analysis.json`, checking its schema and version.
pub fn read_analysis_report(path: &Path) -> Result<AnalysisReport> {
    crate::io::report::read_report(path)
}

/// A short human summary for the terminal.
pub fn summary_text(a: &Analysis, tangle: &Tangle) -> String {
    let u = &tangle.units();
    let mut s = format!(
        "{} worms, {} points, h = {} {u}\ncontact radius r = {:.4} {u} ({:.2} h): T_c = {:.3}, <d> = {:.3}, {} pairs in contact, {} tangle-graph edges\n",
        tangle.n_worms(),
        tangle.n_points(),
        a.worm_radius,
        a.contact_radius,
        a.contact_radius / a.worm_radius,
        a.contact.total_contact_link_per_worm,
        a.contact.mean_degree,
        a.contact.contacts.len(),
        a.contact.edges.len(),
    );
    if let Some(sp) = &a.spacing {
        s += &format!(
            "tangle spacing l = {:.4} {u} ({:.2} h)\n",
            sp.spacing,
            sp.spacing / a.worm_radius
        );
    }
    match a.strain_decorrelation_distance {
        Some(d) => {
            s += &format!(
                "strain decorrelates (fitted rho < {}) at {:.4} {u}: h_eff ~ {:.2} h\n",
                a.decorrelation_threshold,
                d,
                d / 2.0 / a.worm_radius
            )
        }
        None => {
            s += &format!(
                "h_eff not estimated from the strain correlation: {}\n",
                a.strain_fit.not_estimated.as_deref().unwrap_or("no fit")
            )
        }
    }
    s
}
