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
//! - [`separate`] splits a binary mask's connected blob (worms touching, crossing,
//!   lying side by side) into one voxel set per worm, by tracing the distance
//!   transform's ridge with tangent continuity; each set is then fitted as a label;
//! - [`mod@voxelize`] turns a tangle back into a label volume or binary mask, with
//!   optional segmentation errors, the control experiment;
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
//!
//! A straight tube of known length, voxelized and reconstructed, gives its length back
//! to within a worm radius (the check is the length the tube was drawn with; this one
//! comes back 10.21 for 10, the round end caps adding a little):
//!
//! ```rust
//! use tanglekit::reconstruct::{self, ReconstructOptions, VoxelizeOptions};
//! use tanglekit::tangle::{Tangle, Worm, P3};
//! let line = (0..41).map(|i| P3::new(i as f64 * 0.25, 0.0, 0.0)).collect();
//! let tube = Tangle::new(vec![Worm::new(0, line)], Some(0.5), "sim").unwrap();
//! let opts = VoxelizeOptions { voxel_size: [0.1; 3], ..Default::default() };
//! let vol = reconstruct::voxelize(&tube, &opts).unwrap().to_label_volume("tube.nii.gz");
//! let (rec, _) = reconstruct::reconstruct_labels(&vol, &ReconstructOptions::default()).unwrap();
//! let length = rec.worms()[0].length();
//! assert_eq!(rec.n_worms(), 1);
//! assert!((length - 10.0).abs() < 0.5, "length = {length}"); // within h: the round ends
//! ```

pub mod centreline;
pub mod diffmap;
pub mod forward;
pub mod join;
pub mod metrics;
pub mod nifti;
pub mod separate;
pub(crate) mod subvoxel;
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
use std::collections::BTreeMap;
use std::path::Path;

/// Options of [`reconstruct_volume`].
#[derive(Debug, Clone, Serialize)]
pub struct ReconstructOptions {
    pub centreline: CentrelineOptions,
    /// Treat every nonzero voxel as foreground of one binary mask and separate the
    /// worms (`--binary`); a volume with a single nonzero value is taken as a mask
    /// anyway.
    pub binary: bool,
    /// Labelled volumes: also run the separation on each label, so that a label
    /// holding two worms becomes two worms (reported in its warnings).
    pub split_labels: bool,
    /// How many worms the user expects (`--worms N`): never required, only checked
    /// against what was found, with a warning when they differ.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expected_worms: Option<usize>,
    /// Join worms the segmentation broke (split across labels, or a gap up to
    /// `join_max_gap` h) when their ends face each other ([`join`]); joinable ends
    /// are reported (`gap_joins`) either way.
    pub join_gaps: bool,
    /// Largest gap joined or reported, in units of h.
    pub join_max_gap: f64,
    /// Show a progress bar over labels (stderr, hidden off-terminal).
    #[serde(skip)]
    pub progress: bool,
}

impl Default for ReconstructOptions {
    fn default() -> Self {
        ReconstructOptions {
            centreline: CentrelineOptions::default(),
            binary: false,
            split_labels: true,
            expected_worms: None,
            join_gaps: false,
            join_max_gap: 2.0,
            progress: false,
        }
    }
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
    /// The volume was separated as a binary mask (one nonzero value, or `--binary`).
    #[serde(default)]
    pub binary_mask: bool,
    /// Binary masks (and labels split by the separation): per connected component
    /// (per label), how many worms were found in it.
    #[serde(default)]
    pub components: Vec<ComponentDiagnostics>,
    /// Where the separation chose which way a worm goes (crossings of merged tubes,
    /// gaps jumped, traces chained); worms list the ids they passed through.
    #[serde(default)]
    pub junctions: Vec<separate::Junction>,
    /// Worm ends that look like one worm broken by the segmentation, and whether they
    /// were joined (`--join-gaps`); joined worms list their pieces in `joined_from`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gap_joins: Vec<join::GapJoin>,
}

/// One connected component of a binary mask (or one label, when labels are split):
/// what the separation found in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComponentDiagnostics {
    /// Index in `components`; worms name it in their `component`.
    pub component: usize,
    /// The label it came from (for a binary mask, the component's number 1..n).
    pub label: i64,
    pub n_voxels: usize,
    /// Worms in the result with voxels from it: after `--join-gaps`, a worm joined
    /// from several of its pieces counts once, and one joined across components
    /// counts once in each.
    pub n_worms: usize,
    /// Core traces found, and how many were dropped as debris (under 2 h).
    pub n_traces_dropped: usize,
    pub n_core_voxels: usize,
    pub n_junctions: usize,
    /// Voxels farther than 2 h from every trace, left out of every worm.
    pub unassigned_voxels: usize,
    /// Worm radius the separation used (given, or from the distance transform).
    pub radius_used: f64,
    /// Background voxels in cavities the component encloses (pinholes and holes of
    /// several voxels, up to a ball of radius h), filled before tracing; 0 when a
    /// noisy mask was traced on its majority-voted copy, which fills them itself.
    #[serde(default)]
    pub holes_filled: usize,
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

/// One centreline to fit: label, its voxels, which edge-cut piece (if any), and for a
/// worm separated from a blob its component, junctions and sharpest turn (cosine).
struct FitJob<'a> {
    label: i64,
    voxels: Cow<'a, [[u32; 3]]>,
    piece: Option<usize>,
    /// Which worm of its label's (component's) separation, when it split.
    strand: Option<usize>,
    component: Option<usize>,
    junctions: Vec<usize>,
    turn_cos: f64,
}

impl<'a> FitJob<'a> {
    fn plain(label: i64, voxels: Cow<'a, [[u32; 3]]>, piece: Option<usize>) -> FitJob<'a> {
        FitJob {
            label,
            voxels,
            piece,
            strand: None,
            component: None,
            junctions: Vec::new(),
            turn_cos: 1.0,
        }
    }
}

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
    let binary = opts.binary || vol.binary_mask;
    let mut warnings = vol.warnings.clone();
    // A binary mask (or, with --binary, any volume) is one foreground: its
    // 26-connected components are what the separation works on.
    let merged: BTreeMap<i64, Vec<[u32; 3]>>;
    let units: &BTreeMap<i64, Vec<[u32; 3]>> = if opts.binary && vol.labels.len() > 1 {
        let mut all: Vec<[u32; 3]> = vol.labels.values().flatten().copied().collect();
        all.sort_unstable();
        all.dedup();
        merged = self::nifti::connected_components(&all)
            .into_iter()
            .enumerate()
            .map(|(c, v)| (c as i64 + 1, v))
            .collect();
        warnings.push(format!(
            "--binary: the {} labels were merged into one foreground of {} 26-connected components, and the worms separated",
            vol.labels.len(),
            merged.len()
        ));
        &merged
    } else {
        &vol.labels
    };
    let sep_opts = separate::SeparateOptions {
        worm_radius: opts.centreline.worm_radius,
        core_fraction: opts.centreline.core_fraction,
        join_gap: opts.centreline.join_gap,
        ..Default::default()
    };
    let units_v: Vec<(&i64, &Vec<[u32; 3]>)> = units.iter().collect();
    let seps: Vec<Option<separate::Separation>> = units_v
        .par_iter()
        .enumerate()
        .map(|(ci, (_, vox))| {
            (binary && vox.len() >= opts.centreline.min_voxels)
                .then(|| separate::separate(vox, &grid, ci, &sep_opts))
        })
        .collect();
    // A label the volume's edge splits is fitted piece by piece.
    let mut jobs: Vec<FitJob> = Vec::new();
    let mut components: Vec<ComponentDiagnostics> = Vec::new();
    let mut junctions: Vec<separate::Junction> = Vec::new();
    for ((&lab, vox), sep) in units_v.into_iter().zip(seps) {
        if let Some(sep) = sep {
            let ci = components.len();
            let offset = junctions.len();
            components.push(ComponentDiagnostics {
                component: ci,
                label: lab,
                n_voxels: vox.len(),
                n_worms: 0,
                n_traces_dropped: sep.n_traces_dropped,
                n_core_voxels: sep.n_core_voxels,
                n_junctions: sep.junctions.len(),
                unassigned_voxels: sep.unassigned_voxels,
                radius_used: sep.radius_used,
                holes_filled: sep.holes_filled,
            });
            junctions.extend(sep.junctions.into_iter().map(|mut j| {
                j.id += offset;
                j.component = ci;
                j
            }));
            if sep.strands.len() >= 2 {
                for (k, st) in sep.strands.into_iter().enumerate() {
                    jobs.push(FitJob {
                        label: lab,
                        voxels: Cow::Owned(st.voxels),
                        piece: None,
                        strand: Some(k),
                        component: Some(ci),
                        junctions: st.junctions.iter().map(|j| j + offset).collect(),
                        turn_cos: st.worst_turn_cos,
                    });
                }
                continue;
            }
            // One worm (or none found): the label's own voxels, as a label.
            let before = jobs.len();
            push_label_jobs(vol, lab, vox, opts, &mut jobs, &mut warnings);
            for j in &mut jobs[before..] {
                j.component = Some(ci);
                if let Some(st) = sep.strands.first() {
                    j.junctions = st.junctions.iter().map(|x| x + offset).collect();
                    j.turn_cos = st.worst_turn_cos;
                }
            }
        } else {
            push_label_jobs(vol, lab, vox, opts, &mut jobs, &mut warnings);
        }
    }
    let pb = if opts.progress {
        crate::util::progress(jobs.len() as u64, "labels")
    } else {
        crate::util::Progress::hidden()
    };
    let fits: Vec<Result<centreline::LabelFit>> = jobs
        .par_iter()
        .map(|j| {
            let r = centreline::fit_label(j.label, &j.voxels, &grid, &opts.centreline);
            pb.inc(1);
            r
        })
        .collect();
    pb.finish_and_clear();
    // Labelled volumes: a label whose fit says "two worms or a branch" (voxels far
    // from the centreline, or core pieces left unchained) is separated as a binary
    // blob would be, and split when that finds two or more worms. Clean labels are
    // never touched, so the labelled accuracy is what it was.
    let mut fits: Vec<Option<Result<centreline::LabelFit>>> = fits.into_iter().map(Some).collect();
    if !binary && opts.split_labels {
        let suspects: Vec<usize> = (0..jobs.len())
            .filter(|&i| {
                jobs[i].piece.is_none()
                    && matches!(&fits[i], Some(Ok(f)) if f.points.is_some()
                        && (f.diag.far_voxel_fraction > 0.05 || f.diag.core_pieces > f.diag.pieces_chained))
            })
            .collect();
        let mut splits: BTreeMap<usize, separate::Separation> = suspects
            .par_iter()
            .map(|&i| (i, separate::separate(&jobs[i].voxels, &grid, 0, &sep_opts)))
            .filter(|(_, s)| s.strands.len() >= 2)
            .collect();
        if !splits.is_empty() {
            let old_jobs = std::mem::take(&mut jobs);
            let old_fits = std::mem::take(&mut fits);
            for (i, (job, fit)) in old_jobs.into_iter().zip(old_fits).enumerate() {
                let Some(sep) = splits.remove(&i) else {
                    jobs.push(job);
                    fits.push(fit);
                    continue;
                };
                let ci = components.len();
                let offset = junctions.len();
                warnings.push(format!(
                    "label {} holds {} worms (touching, crossing or side by side): they were separated and fitted one by one (component {ci} in components)",
                    job.label,
                    sep.strands.len()
                ));
                components.push(ComponentDiagnostics {
                    component: ci,
                    label: job.label,
                    n_voxels: job.voxels.len(),
                    n_worms: 0,
                    n_traces_dropped: sep.n_traces_dropped,
                    n_core_voxels: sep.n_core_voxels,
                    n_junctions: sep.junctions.len(),
                    unassigned_voxels: sep.unassigned_voxels,
                    radius_used: sep.radius_used,
                    holes_filled: sep.holes_filled,
                });
                junctions.extend(sep.junctions.into_iter().map(|mut j| {
                    j.id += offset;
                    j.component = ci;
                    j
                }));
                for (k, st) in sep.strands.into_iter().enumerate() {
                    jobs.push(FitJob {
                        label: job.label,
                        voxels: Cow::Owned(st.voxels),
                        piece: None,
                        strand: Some(k),
                        component: Some(ci),
                        junctions: st.junctions.iter().map(|j| j + offset).collect(),
                        turn_cos: st.worst_turn_cos,
                    });
                    fits.push(None);
                }
            }
            let redo: Vec<(usize, Result<centreline::LabelFit>)> = (0..jobs.len())
                .into_par_iter()
                .filter(|&i| fits[i].is_none())
                .map(|i| {
                    let j = &jobs[i];
                    (
                        i,
                        centreline::fit_label(j.label, &j.voxels, &grid, &opts.centreline),
                    )
                })
                .collect();
            for (i, r) in redo {
                fits[i] = Some(r);
            }
        }
        split_unchained_pieces(
            &grid,
            opts,
            &mut jobs,
            &mut fits,
            &mut components,
            &mut warnings,
        );
    }
    let fits: Vec<Result<centreline::LabelFit>> = fits
        .into_iter()
        .map(|f| f.expect("every job fitted"))
        .collect();
    let mut worms = Vec::new();
    let mut diags = Vec::new();
    let mut skipped = Vec::new();
    for (f, job) in fits.into_iter().zip(&jobs) {
        let (vox, piece) = (&job.voxels, &job.piece);
        let mut f = f.map_err(|e| match e {
            Error::Numerical(m) => Error::Numerical(format!("{}: {m}", vol.path.display())),
            other => other,
        })?;
        warnings.extend(f.diag.warnings.iter().cloned());
        match f.points {
            Some(points) => {
                f.diag.cut_ends = cut_ends(vol, vox, &points, f.diag.radius_used);
                f.diag.piece = *piece;
                f.diag.strand = job.strand;
                f.diag.component = job.component;
                f.diag.junctions = job.junctions.clone();
                let mut w = Worm::new(worms.len(), points);
                w.label = Some(f.diag.label);
                if job.component.is_some() {
                    // The fit's own confidence (passes merged in the volume) stays in.
                    f.diag.confidence = Some(
                        f.diag.confidence.unwrap_or(1.0)
                            * (1.0 - f.diag.far_voxel_fraction)
                            * job.turn_cos.max(0.0),
                    );
                    if binary {
                        // Many worms share a component's label: the label names none.
                        w.label = None;
                    }
                }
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
    let sp = vol.spacing();
    let (worms, diags, gap_joins) = join::join_gaps(
        worms,
        diags,
        opts.join_gaps,
        opts.join_max_gap,
        sp[0].max(sp[1]).max(sp[2]),
        grid.voxel_volume(),
    );
    // Counted after joining: a worm joined from pieces of several components
    // counts once in each, so no component counts the pieces of one worm twice.
    for d in &diags {
        let mut from: Vec<usize> = if d.joined_from.is_empty() {
            d.component.into_iter().collect()
        } else {
            d.joined_from.iter().filter_map(|p| p.component).collect()
        };
        from.sort_unstable();
        from.dedup();
        for c in from {
            components[c].n_worms += 1;
        }
    }
    for g in gap_joins.iter().filter(|g| !g.joined) {
        warnings.push(format!(
            "{} ({}) and {} ({}) look like one worm broken by the segmentation: ends {:.3} ({:.2} h) apart, facing, tangents {:.0} deg apart; pass --join-gaps to join them (gap_joins in reconstruct.json)",
            g.a.name(), g.a.end, g.b.name(), g.b.end, g.gap, g.gap_h, g.angle_deg
        ));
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
            let r: Vec<f64> = diags.iter().map(|d| d.radius_from_volume).collect();
            (
                crate::numbers::median(&r).unwrap_or(f64::NAN),
                "estimated: median over labels of sqrt(voxel volume / (pi length))".to_string(),
            )
        }
    };
    if let Some(n) = opts.expected_worms {
        if n != worms.len() {
            warnings.push(format!(
                "--worms {n} was given but {} worms were found: check the components' worm counts and the junctions in reconstruct.json",
                worms.len()
            ));
        }
    }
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
        binary_mask: binary,
        components,
        junctions,
        gap_joins,
    };
    Ok((tangle, diagnostics))
}

/// A label whose core fell into pieces the fit could not chain (a gap in it wider
/// than the chaining reach) and that the separation did not split either (its
/// tracing may jump the same gap): its voxels go to the nearest of the pieces and
/// each is fitted as a worm of its own, instead of one being kept and the rest
/// dropped. Whether they are one worm broken by a gap is then [`join`]'s to say,
/// the same as for a label the separation parts (`gap_joins`, `--join-gaps`).
fn split_unchained_pieces<'a>(
    grid: &centreline::Grid,
    opts: &ReconstructOptions,
    jobs: &mut Vec<FitJob<'a>>,
    fits: &mut Vec<Option<Result<centreline::LabelFit>>>,
    components: &mut Vec<ComponentDiagnostics>,
    warnings: &mut Vec<String>,
) {
    // Per job split: the voxel sets, and the voxels near none of the pieces.
    type Parts = (Vec<Vec<[u32; 3]>>, usize);
    let mut parts: BTreeMap<usize, Parts> = (0..jobs.len())
        .into_par_iter()
        .filter_map(|i| {
            let Some(Ok(f)) = &fits[i] else { return None };
            if jobs[i].strand.is_some() || f.unchained.len() < 2 {
                return None;
            }
            let h = f.diag.radius_used;
            let (sets, unassigned) =
                separate::assign_to_lines(&jobs[i].voxels, grid, &f.unchained, 0.25 * h, 2.0 * h);
            let sets: Vec<Vec<[u32; 3]>> = sets
                .into_iter()
                .filter(|s| s.len() >= opts.centreline.min_voxels)
                .collect();
            (sets.len() >= 2).then_some((i, (sets, unassigned)))
        })
        .collect();
    if parts.is_empty() {
        return;
    }
    let old_jobs = std::mem::take(jobs);
    let old_fits = std::mem::take(fits);
    for (i, (job, fit)) in old_jobs.into_iter().zip(old_fits).enumerate() {
        let Some((sets, unassigned)) = parts.remove(&i) else {
            jobs.push(job);
            fits.push(fit);
            continue;
        };
        let Some(Ok(f)) = fit else {
            unreachable!("only fitted labels are split")
        };
        let ci = components.len();
        let lens: Vec<String> = f
            .unchained
            .iter()
            .map(|p| format!("{:.3}", crate::geometry::curve::polyline_length(p)))
            .collect();
        warnings.push(format!(
            "label {}: its core broke into pieces the fit could not chain (core lengths {}): fitted as {} worms (strand in labels, component {ci}) rather than keeping one; gap_joins says whether they are one worm broken by a gap",
            job.label,
            lens.join(", "),
            sets.len()
        ));
        components.push(ComponentDiagnostics {
            component: ci,
            label: job.label,
            n_voxels: job.voxels.len(),
            n_worms: 0,
            n_traces_dropped: 0,
            n_core_voxels: f.diag.n_core_voxels,
            n_junctions: 0,
            unassigned_voxels: unassigned,
            radius_used: f.diag.radius_used,
            holes_filled: f.diag.pinholes_filled,
        });
        for (k, v) in sets.into_iter().enumerate() {
            jobs.push(FitJob {
                label: job.label,
                voxels: Cow::Owned(v),
                piece: job.piece,
                strand: Some(k),
                component: Some(ci),
                junctions: Vec::new(),
                turn_cos: 1.0,
            });
            fits.push(None);
        }
    }
    let redo: Vec<(usize, Result<centreline::LabelFit>)> = (0..jobs.len())
        .into_par_iter()
        .filter(|&i| fits[i].is_none())
        .map(|i| {
            let j = &jobs[i];
            (
                i,
                centreline::fit_label(j.label, &j.voxels, grid, &opts.centreline),
            )
        })
        .collect();
    for (i, r) in redo {
        fits[i] = Some(r);
    }
}

/// The fit jobs of one label: the whole label, or its pieces when the volume's edge
/// cuts it apart.
fn push_label_jobs<'a>(
    vol: &LabelVolume,
    lab: i64,
    vox: &'a [[u32; 3]],
    opts: &ReconstructOptions,
    jobs: &mut Vec<FitJob<'a>>,
    warnings: &mut Vec<String>,
) {
    let pieces = edge_pieces(vol, vox, opts.centreline.min_voxels);
    if pieces.len() >= 2 {
        warnings.push(format!(
            "label {lab} leaves the volume and comes back: its {} pieces inside are fitted as {} worms (piece in labels)",
            pieces.len(),
            pieces.len()
        ));
        for (k, p) in pieces.into_iter().enumerate() {
            jobs.push(FitJob::plain(lab, Cow::Owned(p), Some(k)));
        }
    } else {
        jobs.push(FitJob::plain(lab, Cow::Borrowed(vox), None));
    }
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
