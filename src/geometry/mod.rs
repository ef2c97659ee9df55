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
//! Typical use (what `tanglekit analyze` does), on a helix wound round a straight worm
//! on its axis, where every number is known: a helix of radius a and pitch 2 pi b has
//! kappa = a / (a^2 + b^2), tau = b / (a^2 + b^2), and every end of either worm is
//! a from the other, so l = a, less the sagitta a (1 - cos(dt / 2)) of the helix's
//! chords for the axis's ends.
//!
//! ```
//! # fn main() -> tanglekit::Result<()> {
//! use tanglekit::geometry::{correlation, fields, spacing};
//! use tanglekit::{Tangle, Worm, P3};
//! let (a, b, h) = (2.0, 0.5, 0.1);
//! let helix = (0..=400).map(|i| 0.05 * i as f64).map(|t| P3::new(a * t.cos(), a * t.sin(), b * t));
//! let axis = (0..=100).map(|i| P3::new(0.0, 0.0, 0.1 * i as f64));
//! let tangle = Tangle::new(
//!     vec![Worm::new(0, helix.collect()), Worm::new(1, axis.collect())],
//!     Some(h),
//!     "mm",
//! )?;
//! let f = fields::tangle_fields(&tangle, h, None)?;
//! let (kappa, tau) = (a / (a * a + b * b), b / (a * a + b * b));
//! assert!((f.curvature[0][200] - kappa).abs() < 1e-3 * kappa);
//! assert!((f.torsion[0][200] - tau).abs() < 1e-3 * tau);
//! assert!((f.strain[0][200] - kappa * h).abs() < 1e-3 * kappa * h);
//! assert!(f.curvature[1].iter().all(|k| k.abs() < 1e-9));
//! let l = spacing::tangle_spacing(&tangle)?.spacing;
//! assert!(l <= a && a - l <= a * (1.0 - (0.05f64 / 2.0).cos()) + 1e-12, "{l}");
//! let c = f.correlations(&correlation::CorrelationOptions::for_worm_radius(h))?;
//! assert!(!c.strain.is_empty());
//! # Ok(()) }
//! ```

pub mod correlation;
pub mod curve;
pub mod distance;
pub mod fields;
pub mod grid;
pub mod spacing;
pub mod spline;
