//! `tanglekit analyze FILE --out DIR`: the whole geometric and topological report.

use super::TangleInput;
use std::path::PathBuf;
use tanglekit::analysis::{self, AnalyzeOptions, RadiusRange};
use tanglekit::geometry::correlation::CorrelationOptions;

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    #[command(flatten)]
    pub input: TangleInput,
    /// Output directory (created if needed)
    #[arg(long)]
    pub out: PathBuf,
    /// Tube radius r for contact (default h_eff = 1.25 h)
    #[arg(long)]
    pub contact_radius: Option<f64>,
    /// Radii for T_c(r), as START:STOP:COUNT (default 0.5h:2.5h:41)
    #[arg(long, value_parser = RadiusRange::parse)]
    pub radius_sweep: Option<RadiusRange>,
    /// Dense N x N matrices up to this many worms; sparse pair lists above
    #[arg(long, default_value_t = analysis::DEFAULT_DENSE_LIMIT)]
    pub dense_limit: usize,
    /// Correlation bin width (default h/4)
    #[arg(long)]
    pub correlation_bin: Option<f64>,
    /// Largest distance of the correlation curves (default 10 h)
    #[arg(long)]
    pub correlation_max: Option<f64>,
    /// Drop same-worm point pairs closer than this along the worm from the correlation
    #[arg(long, default_value_t = 0.0)]
    pub min_arc_separation: f64,
    /// Correlation bins with fewer point pairs are left out of the h_eff fit and drawn
    /// hollow
    #[arg(long, default_value_t = tanglekit::geometry::correlation::DEFAULT_MIN_PAIRS)]
    pub min_bin_pairs: u64,
    /// Resample centrelines at this spacing before computing strain and chirality
    #[arg(long)]
    pub resample: Option<f64>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let tangle = args.input.load()?;
    let h = tangle.require_radius(&args.input.file)?;
    let mut corr = CorrelationOptions::for_worm_radius(h);
    if let Some(b) = args.correlation_bin {
        corr.bin_width = b;
    }
    if let Some(m) = args.correlation_max {
        corr.max_distance = m;
    }
    corr.min_arc_separation = args.min_arc_separation;
    let opts = AnalyzeOptions {
        contact_radius: args.contact_radius,
        sweep: args.radius_sweep,
        dense_limit: args.dense_limit,
        correlation: Some(corr),
        resample_spacing: args.resample,
        min_bin_pairs: args.min_bin_pairs,
        ..AnalyzeOptions::default()
    };
    let a = analysis::analyze(&tangle, &opts)?;
    for w in &a.warnings {
        eprintln!("warning: {}: {w}", args.input.file.display());
    }
    let files = tanglekit::output::analysis::write_outputs(&a, &tangle, &args.out)?;
    print!("{}", analysis::report::summary_text(&a, &tangle));
    println!("wrote {} files to {}", files.len(), args.out.display());
    Ok(())
}
