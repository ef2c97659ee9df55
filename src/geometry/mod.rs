//! Geometry of centrelines and of fields over a tangle (main text Fig. 1F-I, supplement
//! "Chirality" and the definition of the tangle spacing l).
//!
//! The stage is layered so that each piece can be checked on its own:
//!
//! * [`curve`]: one centreline. Arc length, resampling exactly along the polyline,
//!   and the discrete estimators of curvature kappa (Menger), torsion tau (Frenet
//!   dihedral angle) and chirality chi = kappa^2 tau (the supplement's tangent
//!   triple-product form), all finite on straight and planar stretches and at the ends,
//!   and second-order accurate also on unevenly spaced points. Bending strain is
//!   epsilon = kappa h.
//! * [`spline`]: a not-a-knot cubic through a centreline, for resampling without
//!   turning the old vertices into kinks (polyline resampling does, badly).
//! * [`fields`]: strain and chirality of every worm of a [`crate::Tangle`], optionally
//!   after uniform resampling, with the positions they live on.
//! * [`correlation`]: rho_C(f(x), f(y)) against |x - y|, Pearson over point pairs in
//!   distance bins, split intra- vs inter-worm, pairs from a cell grid, summed in a
//!   canonical order so results do not depend on thread count; the decorrelation
//!   distance and h_eff = half of it.
//! * [`spacing`]: the tangle spacing l, the mean distance from each worm end (both ends)
//!   to the nearest other worm, exact point-to-segment.
//! * [`grid`]: the uniform cell grid behind the last two.
//! * [`distance`]: exact point-segment, segment-segment and polyline distances: geometry
//!   queries, kept here below topology (as parry keeps them in `query::distance`) so
//!   that topology, reconstruction, the generator and the simulator all stand on them
//!   and nothing in geometry looks up to topology.
//!
//! Typical use (what `tanglekit analyze` does):
//!
//! ```no_run
//! # fn main() -> tanglekit::Result<()> {
//! use tanglekit::geometry::{correlation, fields, spacing};
//! # let tangle: tanglekit::Tangle = unimplemented!();
//! let h = tangle.worm_radius().unwrap_or(0.3);
//! let f = fields::tangle_fields(&tangle, h, Some(h / 2.0))?;
//! let c = f.correlations(&correlation::CorrelationOptions::for_worm_radius(h))?;
//! let d = correlation::decorrelation_distance(&c.strain, correlation::DEFAULT_DECORRELATION_THRESHOLD);
//! let l = spacing::tangle_spacing(&tangle)?.spacing;
//! # Ok(()) }
//! ```

pub mod correlation;
pub mod curve;
pub mod distance;
pub mod fields;
pub mod grid;
pub mod spacing;
pub mod spline;
