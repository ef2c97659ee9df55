//! `tanglekit convert IN OUT`: any readable tangle format to any writable one.

use super::TangleInput;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    #[command(flatten)]
    pub input: TangleInput,
    /// Output tangle: .json, .csv, .vtk, .vtp or .mat (W0, equal point counts), by extension
    pub out: PathBuf,
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    // Refuse an unwritable output name before reading anything.
    tanglekit::io::check_writable_format(&a.out)?;
    let t = a.input.load()?;
    tanglekit::io::save_tangle(&t, &a.out)?;
    println!(
        "wrote {}: {} worms, {} points, units {}, worm radius {}",
        a.out.display(),
        t.n_worms(),
        t.n_points(),
        t.units(),
        t.worm_radius()
            .map(|h| h.to_string())
            .unwrap_or_else(|| "not set".into())
    );
    Ok(())
}
