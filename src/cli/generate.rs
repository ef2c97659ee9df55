//! `tanglekit generate`: a random tangle of persistent-walk worms packed in a box.

use std::path::PathBuf;
use tanglekit::generate::{random_tangle, GenerateParams};

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Number of worms N
    #[arg(long, default_value_t = 20)]
    pub worms: usize,
    /// Centreline length L of each worm (points at spacing ~2h: round(L/2h)+1 points)
    #[arg(long, default_value_t = 25.0)]
    pub length: f64,
    /// Volume fraction of worm tubes, N pi h^2 L / box volume (sets the cubic box)
    #[arg(long, default_value_t = 0.1)]
    pub density: f64,
    /// Worm radius h
    #[arg(long, default_value_t = 0.25)]
    pub worm_radius: f64,
    /// Free-space tangent persistence length P (`inf` for straight rods)
    #[arg(long, default_value_t = 5.0)]
    pub persistence: f64,
    /// Allowed interpenetration as a fraction of the tube diameter: centrelines stay >= 2h(1-tol) apart
    #[arg(long, default_value_t = 0.05)]
    pub tolerance: f64,
    /// Random seed (one seed, one tangle)
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Fresh starts per worm before the request is refused as too dense
    #[arg(long, default_value_t = 60)]
    pub max_attempts: usize,
    /// Length unit of all lengths given here
    #[arg(long, default_value = "mm")]
    pub units: String,
    /// PNG of the tangle (top and side views, closest-approach histogram); default OUT with .png
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Do not draw the PNG
    #[arg(long)]
    pub no_plot: bool,
    /// Output tangle: .json, .csv, .vtk, .vtp or .mat (W0, equal point counts), by extension
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    let params = GenerateParams {
        n_worms: a.worms,
        length: a.length,
        worm_radius: a.worm_radius,
        volume_fraction: a.density,
        persistence_length: a.persistence,
        tolerance: a.tolerance,
        seed: a.seed,
        max_worm_attempts: a.max_attempts,
        units: a.units.clone(),
        progress: true,
    };
    // Check the output name before spending time on the packing.
    tanglekit::io::check_writable_format(&a.out)?;
    let t = random_tangle(&params)?;
    tanglekit::io::save_tangle(&t, &a.out)?;
    let touching = t.provenance["generator"]["worms_within_2.5h_of_another"].clone();
    println!(
        "wrote {}: {} worms x {} points (spacing {:.4} {u}), box side {:.4} {u}, volume fraction {}, {touching} worms within 2.5h of another",
        a.out.display(),
        t.n_worms(),
        params.points_per_worm(),
        params.spacing(),
        params.box_side(),
        params.volume_fraction,
        u = params.units,
    );
    if !a.no_plot {
        let png = a
            .plot
            .clone()
            .unwrap_or_else(|| a.out.with_extension("png"));
        let title = format!(
            "{} worms, L = {} {u}, h = {} {u}, volume fraction {}, P = {} {u}, seed {}",
            params.n_worms,
            params.length,
            params.worm_radius,
            params.volume_fraction,
            params.persistence_length,
            params.seed,
            u = params.units
        );
        tanglekit::output::generate::plot_tangle_views(&png, &t, &title, params.min_distance())?;
        println!("wrote {}", png.display());
    }
    Ok(())
}
