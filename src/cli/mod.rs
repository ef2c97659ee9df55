//! Command-line glue: one file per subcommand, argument parsing and file plumbing
//! only. Anything that computes lives in the library.

pub mod analyze;
pub mod convert;
pub mod ensemble;
pub mod extract_cluster;
pub mod fit_gait;
pub mod generate;
pub mod info;
pub mod phase_diagram;
pub mod reconstruct;
pub mod simulate;
pub mod synth_tracks;
pub mod tangling_index;
pub mod voxelize;

use std::path::PathBuf;

/// Options every command that reads a tangle accepts.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct TangleInput {
    /// Tangle file: .json (tanglekit), .csv (worm,x,y,z), .mat (the authors' W0 / W) or .vtk (legacy polydata)
    pub file: PathBuf,
    /// Worm radius h in the file's units (overrides the file; needed when the file has none: .mat, .csv without '# worm_radius')
    #[arg(long)]
    pub worm_radius: Option<f64>,
    /// Frame of a trajectory file (.mat with W, 3N x n x T), 0-based; default the last
    #[arg(long)]
    pub frame: Option<usize>,
}

impl TangleInput {
    pub(crate) fn load(&self) -> anyhow::Result<tanglekit::Tangle> {
        let opts = tanglekit::io::LoadOptions {
            worm_radius: self.worm_radius,
            frame: self.frame,
        };
        Ok(tanglekit::io::load_tangle(&self.file, &opts)?)
    }
}
