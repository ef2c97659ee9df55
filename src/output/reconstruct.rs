//! The files of `reconstruct`: `tangle.json`, `reconstruct.json` (the
//! [`Diagnostics`], through [`crate::io::report`]) and, with the `plot` feature,
//! `reconstruction.png`. The analysis of the reconstructed tangle is written by
//! [`super::analysis`].

use crate::error::Result;
use crate::reconstruct::{Diagnostics, LabelVolume};
use crate::tangle::Tangle;
use std::path::Path;

/// Write the reconstructed `tangle`, its diagnostics and (with `plot`) the figure of
/// `vol` with the fitted centrelines into `dir` (created if needed).
pub fn write_outputs(
    dir: &Path,
    vol: &LabelVolume,
    tangle: &Tangle,
    diag: &Diagnostics,
) -> Result<()> {
    crate::io::ensure_dir(dir)?;
    crate::io::save_tangle(tangle, &dir.join("tangle.json"))?;
    crate::io::report::write_report(&dir.join("reconstruct.json"), diag)?;
    #[cfg(feature = "plot")]
    plot_reconstruction(&dir.join("reconstruction.png"), vol, tangle)?;
    #[cfg(not(feature = "plot"))]
    let _ = vol;
    Ok(())
}

/// Draw the labelled voxels with their fitted centrelines in three orthogonal
/// projections ([`crate::plot::reconstruct::reconstruction_figure`]); above 4 million
/// voxels every k-th is drawn.
#[cfg(feature = "plot")]
pub fn plot_reconstruction(path: &Path, vol: &LabelVolume, tangle: &Tangle) -> Result<()> {
    let total = vol.n_foreground().max(1);
    let stride = total.div_ceil(4_000_000).max(1);
    let clouds: Vec<(usize, Vec<crate::P3>)> = vol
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
