//! Segmented volumes to centrelines (supplement "Worm Ultrasound methods").
//!
//! The paper's tangles were imaged by 3D ultrasound, segmented by hand into one label
//! per worm, and each worm's voxels reduced to a centreline "using the diffusion maps
//! algorithm" (Figs. 1B,C and S1). This module is that step:
//!
//! - [`nifti`] reads a NIfTI-1/2 label volume (NIfTI-1 through the `nifti` crate, sizes
//!   checked against the file first) straight into per-label voxel lists with its
//!   voxel-to-world affine, and writes label volumes;
//! - [`centreline`] fits one label: distance transform, tube core, landmarks, a
//!   diffusion map (Gaussian kernel on a k-NN graph, alpha = 1, Lanczos, [`diffmap`])
//!   to order them, then a principal-curve refinement with all voxels. Its module
//!   docs explain why this survives worms that touch themselves, where a plain
//!   diffusion coordinate folds;
//! - [`mod@voxelize`] turns a tangle back into a label volume, the control experiment;
//! - [`metrics`] scores a reconstruction against a known centreline;
//! - [`synth`] builds test tangles with the hard cases (hairpins, coils, worms wound
//!   round each other).
//!
//! [`reconstruct_volume`] runs the whole thing; labels are fitted in parallel and the
//! result does not depend on the thread count (no random numbers are drawn). Worms cut
//! by the volume's edge are not extrapolated: the ends where a label touches the outer
//! face are reported (`cut_ends`), and a label the edge cuts into pieces (a worm that
//! leaves and comes back) is fitted piece by piece, since chaining the pieces across
//! the outside would invent a path nobody imaged.

pub mod centreline;
pub mod diffmap;
pub mod metrics;
pub mod nifti;
pub mod synth;
pub mod voxelize;

pub use centreline::{CentrelineOptions, LabelDiagnostics};
pub use nifti::{read_labels, LabelVolume};
pub use voxelize::{voxelize, VoxelizeOptions, Voxelized};

use crate::error::{Error, Result};
use crate::tangle::{Tangle, Worm, P3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::path::Path;

/// Options of [`reconstruct_volume`].
#[derive(Debug, Clone, Default, Serialize)]
pub struct ReconstructOptions {
    pub centreline: CentrelineOptions,
    /// Show a progress bar over labels (stderr, hidden off-terminal).
    #[serde(skip)]
    pub progress: bool,
}

/// A label that produced no worm, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedLabel {
    pub label: i64,
    pub n_voxels: usize,
    pub reason: String,
}

/// Everything `reconstruct.json` records: written by `reconstruct` (and as the report
/// of the Python package's `reconstruct`), read back with [`read_reconstruct_report`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    pub file: String,
    pub dims: [usize; 3],
    pub voxel_spacing: [f64; 3],
    pub transform_source: String,
    /// The 4 x 4 voxel-index-to-world matrix used (rows; world in `units`), so a
    /// centreline can be mapped back onto the volume without re-reading its header.
    pub voxel_to_world: [[f64; 4]; 4],
    pub units: String,
    pub n_labels: usize,
    pub n_worms: usize,
    /// Worm radius written to the tangle, and whether it was given or estimated
    /// (median over labels of sqrt(volume / (pi length))).
    pub worm_radius: f64,
    pub worm_radius_source: String,
    pub settings: CentrelineOptions,
    pub warnings: Vec<String>,
    pub skipped: Vec<SkippedLabel>,
    pub labels: Vec<LabelDiagnostics>,
}

impl crate::io::report::Report for Diagnostics {
    const SCHEMA: &'static str = "tanglekit.reconstruct";
    const VERSION: u64 = 1;
    const WRITTEN_BY: &'static str = "tanglekit reconstruct";
}

/// Read a `reconstruct.json`, checking its schema and version.
pub fn read_reconstruct_report(path: &Path) -> Result<Diagnostics> {
    crate::io::report::read_report(path)
}

/// Read a NIfTI label volume and reconstruct one centreline per label.
pub fn reconstruct_volume(path: &Path, opts: &ReconstructOptions) -> Result<(Tangle, Diagnostics)> {
    let vol = read_labels(path)?;
    reconstruct_labels(&vol, opts)
}

/// One centreline to fit: label, its voxels, and which edge-cut piece (if any).
type FitJob<'a> = (i64, Cow<'a, [[u32; 3]]>, Option<usize>);

/// Reconstruct centrelines from an already read label volume.
pub fn reconstruct_labels(
    vol: &LabelVolume,
    opts: &ReconstructOptions,
) -> Result<(Tangle, Diagnostics)> {
    if let Some(h) = opts.centreline.worm_radius {
        if !(h.is_finite() && h > 0.0) {
            return Err(Error::Invalid(format!(
                "--worm-radius {h} must be a positive number"
            )));
        }
    }
    let grid = centreline::Grid { affine: vol.affine };
    // A label the volume's edge splits is fitted piece by piece.
    let mut jobs: Vec<FitJob> = Vec::new();
    let mut warnings = vol.warnings.clone();
    for (&lab, vox) in &vol.labels {
        let pieces = edge_pieces(vol, vox, opts.centreline.min_voxels);
        if pieces.len() >= 2 {
            warnings.push(format!(
                "label {lab} leaves the volume and comes back: its {} pieces inside are fitted as {} worms (piece in labels)",
                pieces.len(),
                pieces.len()
            ));
            for (k, p) in pieces.into_iter().enumerate() {
                jobs.push((lab, Cow::Owned(p), Some(k)));
            }
        } else {
            jobs.push((lab, Cow::Borrowed(vox.as_slice()), None));
        }
    }
    let pb = if opts.progress {
        crate::util::progress(jobs.len() as u64, "labels")
    } else {
        indicatif::ProgressBar::hidden()
    };
    let fits: Vec<Result<centreline::LabelFit>> = jobs
        .par_iter()
        .map(|(lab, vox, _)| {
            let r = centreline::fit_label(*lab, vox, &grid, &opts.centreline);
            pb.inc(1);
            r
        })
        .collect();
    pb.finish_and_clear();
    let mut worms = Vec::new();
    let mut diags = Vec::new();
    let mut skipped = Vec::new();
    for (f, (_, vox, piece)) in fits.into_iter().zip(&jobs) {
        let mut f = f.map_err(|e| match e {
            Error::Numerical(m) => Error::Numerical(format!("{}: {m}", vol.path.display())),
            other => other,
        })?;
        warnings.extend(f.diag.warnings.iter().cloned());
        match f.points {
            Some(points) => {
                f.diag.cut_ends = cut_ends(vol, vox, &points, f.diag.radius_used);
                f.diag.piece = *piece;
                let mut w = Worm::new(worms.len(), points);
                w.label = Some(f.diag.label);
                w.cut_ends = crate::CutEnds {
                    start: f.diag.cut_ends.iter().any(|c| c == "start"),
                    end: f.diag.cut_ends.iter().any(|c| c == "end"),
                };
                worms.push(w);
                diags.push(f.diag);
            }
            None => skipped.push(SkippedLabel {
                label: f.diag.label,
                n_voxels: f.diag.n_voxels,
                reason: f.diag.warnings.join("; "),
            }),
        }
    }
    if worms.is_empty() {
        return Err(Error::bad_input(
            &vol.path,
            "labels",
            format!(
                "none of the {} labels could be fitted: {}",
                vol.labels.len(),
                first_warnings(&warnings, 5)
            ),
            "check the segmentation (one label per worm, several voxels across)",
        ));
    }
    let n_cut = diags.iter().filter(|d| !d.cut_ends.is_empty()).count();
    if n_cut > 0 {
        warnings.push(format!(
            "{n_cut} of {} worms touch the volume's outer face at an end (cut_ends in labels): they run on outside the volume, so their lengths are lower bounds",
            diags.len()
        ));
    }
    let (radius, source) = match opts.centreline.worm_radius {
        Some(h) => (h, "given".to_string()),
        None => {
            let mut r: Vec<f64> = diags.iter().map(|d| d.radius_from_volume).collect();
            r.sort_by(|a, b| a.total_cmp(b));
            (
                r[r.len() / 2],
                "estimated: median over labels of sqrt(voxel volume / (pi length))".to_string(),
            )
        }
    };
    let mut tangle =
        Tangle::new(worms, Some(radius), vol.units.clone()).map_err(|e| e.in_file(&vol.path))?;
    tangle
        .provenance
        .insert("source_file".into(), vol.path.display().to_string().into());
    tangle.provenance.insert(
        "reconstructed_by".into(),
        "tanglekit reconstruct (diffusion map + principal curve)".into(),
    );
    let diagnostics = Diagnostics {
        file: vol.path.display().to_string(),
        dims: vol.dims,
        voxel_spacing: vol.spacing(),
        transform_source: vol.transform_source.clone(),
        voxel_to_world: [0, 1, 2, 3].map(|r| [0, 1, 2, 3].map(|c| vol.affine[(r, c)])),
        units: vol.units.clone(),
        n_labels: vol.labels.len(),
        n_worms: tangle.n_worms(),
        worm_radius: radius,
        worm_radius_source: source,
        settings: opts.centreline.clone(),
        warnings,
        skipped,
        labels: diags,
    };
    Ok((tangle, diagnostics))
}

/// Whether voxel `v` lies in the volume's outermost layer (axes of 1 or 2 voxels have
/// no inside, so they do not count).
fn on_face(vol: &LabelVolume, v: &[u32; 3]) -> bool {
    (0..3).any(|a| vol.dims[a] > 2 && (v[a] == 0 || v[a] as usize + 1 == vol.dims[a]))
}

/// The pieces of a label that the volume's edge cuts apart: its 26-connected
/// components of at least `min_voxels`, when there are two or more and every one of
/// them touches the outer face, largest first. A worm that leaves the volume and comes
/// back is such a label; fitted as one, its pieces would be chained across the
/// outside (or all but one dropped). Empty when the label is not split that way,
/// including a label split inside the volume, which is a segmentation matter.
fn edge_pieces(vol: &LabelVolume, voxels: &[[u32; 3]], min_voxels: usize) -> Vec<Vec<[u32; 3]>> {
    if !voxels.iter().any(|v| on_face(vol, v)) {
        return Vec::new();
    }
    let big: Vec<Vec<[u32; 3]>> = self::nifti::connected_components(voxels)
        .into_iter()
        .filter(|c| c.len() >= min_voxels.max(1))
        .collect();
    if big.len() >= 2 && big.iter().all(|c| c.iter().any(|v| on_face(vol, v))) {
        big
    } else {
        Vec::new()
    }
}

/// Which ends of a fitted centreline are cut by the edge of the volume: an end is cut
/// when the label has voxels in the volume's outermost layer within h plus one voxel
/// of it. The segmentation cannot say whether such a worm ends there or runs on, so
/// it is reported rather than guessed; an end inside the volume is a real tip.
fn cut_ends(vol: &LabelVolume, voxels: &[[u32; 3]], line: &[P3], h: f64) -> Vec<String> {
    let (Some(first), Some(last)) = (line.first(), line.last()) else {
        return Vec::new();
    };
    let sp = vol.spacing();
    let reach = h + sp[0].max(sp[1]).max(sp[2]);
    let face: Vec<P3> = voxels
        .iter()
        .filter(|v| on_face(vol, v))
        .map(|v| vol.world(*v))
        .collect();
    let touches = |p: &P3| face.iter().any(|q| (q - p).norm() <= reach);
    let mut out = Vec::new();
    if touches(first) {
        out.push("start".to_string());
    }
    if touches(last) {
        out.push("end".to_string());
    }
    out
}

/// The first `n` warnings joined, and how many more there are: one line a user can read
/// even when every one of thousands of labels failed.
fn first_warnings(warnings: &[String], n: usize) -> String {
    let mut s = warnings[..warnings.len().min(n)].join("; ");
    if warnings.len() > n {
        s.push_str(&format!("; ... and {} more warnings", warnings.len() - n));
    }
    s
}

/// Round-trip score of one worm: its reconstruction against the truth.
#[derive(Debug, Clone, Serialize)]
pub struct WormScore {
    pub worm: usize,
    pub label: i64,
    #[serde(flatten)]
    pub m: metrics::CurveMatch,
}

/// Score a reconstruction of a voxelized tangle (labels = worm index + 1), lengths in
/// units of the worm radius `h` for rms and hausdorff. Worms with no reconstruction
/// are missing from the result (so callers can count them).
pub fn score_round_trip(rec: &Tangle, truth: &Tangle, h: f64) -> Vec<WormScore> {
    let mut out = Vec::new();
    for w in rec.worms() {
        let Some(lab) = w.label else { continue };
        let Some(t) = truth.worms().get((lab - 1) as usize) else {
            continue;
        };
        let mut m = metrics::compare_curves(&w.points, &t.points, 0.05 * h, h);
        m.rms_rec_to_true /= h;
        m.rms_true_to_rec /= h;
        m.hausdorff /= h;
        out.push(WormScore {
            worm: (lab - 1) as usize,
            label: lab,
            m,
        });
    }
    out
}

/// Draw the labelled voxels with their fitted centrelines in three orthogonal
/// projections ([`crate::plot::reconstruct::reconstruction_figure`]); above 4 million
/// voxels every k-th is drawn.
pub fn plot_reconstruction(path: &Path, vol: &LabelVolume, tangle: &Tangle) -> Result<()> {
    let total = vol.n_foreground().max(1);
    let stride = total.div_ceil(4_000_000).max(1);
    let clouds: Vec<(usize, Vec<P3>)> = vol
        .labels
        .iter()
        .enumerate()
        .map(|(i, (lab, vox))| {
            let wi = tangle
                .worms()
                .iter()
                .position(|w| w.label == Some(*lab))
                .unwrap_or(i);
            (
                wi,
                vox.iter().step_by(stride).map(|v| vol.world(*v)).collect(),
            )
        })
        .collect();
    // World extent of one voxel along x, y and z.
    let a = &vol.affine;
    let size = [0, 1, 2].map(|w| (0..3).map(|c| a[(w, c)].abs()).sum::<f64>());
    crate::plot::reconstruct::reconstruction_figure(path, tangle, &clouds, size)
}
