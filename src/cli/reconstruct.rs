//! `tanglekit reconstruct VOLUME --out DIR`: centrelines from a segmented volume.

use std::path::PathBuf;
use tanglekit::analysis::{self, AnalyzeOptions};
use tanglekit::reconstruct::{self, CentrelineOptions, ReconstructOptions};

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Label volume (.nii, .nii.gz, or a .hdr/.img pair; one integer label per worm, 0 =
    /// background)
    pub volume: PathBuf,
    /// Output directory: tangle.json, reconstruct.json, reconstruction.png, and
    /// everything `analyze` writes for the reconstructed tangle
    #[arg(long)]
    pub out: PathBuf,
    /// Tube radius r for the analysis's contacts (default h_eff = 1.25 h)
    #[arg(long)]
    pub contact_radius: Option<f64>,
    /// Write only the centrelines and diagnostics, not the analysis
    #[arg(long)]
    pub no_analysis: bool,
    /// Worm radius h in the volume's length unit (default: estimated per label)
    #[arg(long)]
    pub worm_radius: Option<f64>,
    /// Neighbours per landmark in the diffusion-map kernel graph
    #[arg(long, default_value_t = 12)]
    pub k: usize,
    /// Gaussian kernel width sigma, in units of h
    #[arg(long, default_value_t = 0.6)]
    pub kernel_width: f64,
    /// Landmark grid cell, in units of h (smaller = more landmarks)
    #[arg(long, default_value_t = 0.35)]
    pub landmark_spacing: f64,
    /// Tube core: voxels deeper than this fraction of h (cuts self-contacts)
    #[arg(long, default_value_t = 0.65)]
    pub core_fraction: f64,
    /// Arc-length bin of the principal-curve refinement, in units of h
    #[arg(long, default_value_t = 0.6)]
    pub bin_width: f64,
    /// Spacing of the output centreline points, in units of h
    #[arg(long, default_value_t = 0.5)]
    pub spacing: f64,
    /// Principal-curve refinement passes
    #[arg(long, default_value_t = 4)]
    pub iterations: usize,
    /// Labels with fewer voxels are skipped (with a warning)
    #[arg(long, default_value_t = 30)]
    pub min_voxels: usize,
    /// Take every nonzero voxel as foreground of a binary mask and separate the worms
    /// (a volume with a single nonzero value is taken as a mask without it)
    #[arg(long)]
    pub binary: bool,
    /// How many worms you expect (optional; only checked, with a warning if it differs)
    #[arg(long)]
    pub worms: Option<usize>,
    /// Fit each label as one worm, without checking whether it holds several
    #[arg(long)]
    pub no_split_labels: bool,
    /// Join worms the segmentation broke (one worm split across two labels, or cut by
    /// a gap up to 2 h) when their ends face each other with continuous tangents;
    /// without it such ends are only reported, with a warning
    #[arg(long)]
    pub join_gaps: bool,
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    let opts = ReconstructOptions {
        centreline: CentrelineOptions {
            worm_radius: a.worm_radius,
            k: a.k,
            kernel_width: a.kernel_width,
            landmark_spacing: a.landmark_spacing,
            core_fraction: a.core_fraction,
            bin_width: a.bin_width,
            spacing: a.spacing,
            iterations: a.iterations,
            min_voxels: a.min_voxels,
            ..Default::default()
        },
        binary: a.binary,
        split_labels: !a.no_split_labels,
        expected_worms: a.worms,
        join_gaps: a.join_gaps,
        progress: true,
        ..Default::default()
    };
    opts.centreline.validate()?;
    let vol = reconstruct::read_labels(&a.volume)?;
    let (tangle, diag) = reconstruct::reconstruct_labels(&vol, &opts)?;
    tanglekit::output::reconstruct::write_outputs(&a.out, &vol, &tangle, &diag)?;
    for w in &diag.warnings {
        eprintln!("warning: {w}");
    }
    if !a.no_analysis && tangle.n_worms() > 0 {
        let opts = AnalyzeOptions {
            contact_radius: a.contact_radius,
            ..AnalyzeOptions::default()
        };
        let an = analysis::analyze(&tangle, &opts)?;
        tanglekit::output::analysis::write_outputs(&an, &tangle, &a.out)?;
        print!("{}", analysis::report::summary_text(&an, &tangle));
    }
    println!(
        "{} worms from {} labels (worm radius {:.4} {}, {}); wrote {}",
        diag.n_worms,
        diag.n_labels,
        diag.worm_radius,
        diag.units,
        diag.worm_radius_source,
        a.out.display()
    );
    Ok(())
}
