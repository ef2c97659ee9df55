//! The packing figure of a generated tangle (`generate --plot`).

use crate::error::Result;
use crate::tangle::Tangle;

/// The packing figure ([`crate::plot::generate::packing_figure`]): top and side views
/// of the worms as tubes of radius h and the distribution over centreline points of
/// the distance to the nearest other worm, in units of h, with the no-overlap bound
/// `min_distance` and the contact distance 2 h_eff = 2.5 h marked.
pub fn plot_tangle_views(
    path: &std::path::Path,
    tangle: &Tangle,
    title: &str,
    min_distance: f64,
) -> Result<()> {
    let h = tangle.worm_radius().unwrap_or(1.0);
    let clearance =
        crate::generate::point_clearance(tangle, crate::plot::generate::CLEARANCE_RANGE_H * h);
    crate::plot::generate::packing_figure(path, tangle, title, &clearance, min_distance)
}
