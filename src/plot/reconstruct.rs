//! The figure of `reconstruct`: the three orthogonal projections of the labelled
//! voxels (each pixel coloured by the label of the voxel nearest the viewer, lighter
//! when deeper) with the fitted centrelines in black on top, all views on one scale
//! and on the data's own range.

use super::projection::{render, Bounds, Coloring, Scene, View, Voxels};
use crate::error::Result;
use crate::tangle::Tangle;
use crate::P3;
use plotters::style::RGBColor;
use std::path::Path;

/// Draw `clouds` (per label: the index of its worm in `tangle`, for the colour, and its
/// voxel centres) with voxels of `voxel_size` (world extent along x, y, z) under the
/// centrelines of `tangle`.
pub fn reconstruction_figure(
    path: &Path,
    tangle: &Tangle,
    clouds: &[(usize, Vec<P3>)],
    voxel_size: [f64; 3],
) -> Result<()> {
    let mut bounds = Bounds::of_points(clouds.iter().flat_map(|c| c.1.iter()));
    if let Some(t) = Bounds::of_tangle(tangle) {
        bounds = Some(bounds.map_or(t, |b| b.union(&t)));
    }
    let pad = voxel_size.iter().fold(0.0f64, |m, v| m.max(*v));
    let bounds = bounds
        .unwrap_or(Bounds {
            lo: [0.0; 3],
            hi: [1.0; 3],
        })
        .padded(pad);
    let n_colors = clouds
        .iter()
        .map(|c| c.0 + 1)
        .max()
        .unwrap_or(0)
        .max(tangle.n_worms());
    let mut scene = Scene::new(tangle);
    scene.bounds = bounds;
    scene.coloring = Coloring::Single(RGBColor(0, 0, 0));
    scene.tube_radius = None;
    scene.voxels = Some(Voxels {
        clouds,
        voxel_size,
        n_colors,
    });
    let n_vox: usize = clouds.iter().map(|c| c.1.len()).sum();
    render(
        path,
        &format!(
            "Reconstruction: {} labels, {} voxels; {} centrelines",
            clouds.len(),
            n_vox,
            tangle.n_worms()
        ),
        &scene,
        &[View::Top, View::Side, View::End],
        (1800, 800),
        &["voxels coloured by label (nearest voxel shown, lighter when deeper), fitted centrelines in black".into()],
    )
}
