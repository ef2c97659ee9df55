//! The mean-field tangling model (main text eq. 2-3 and Fig. 4; supplement "Mean-field
//! tangling model", "Analysis of tangling index", "Mean-field trajectories").
//!
//! A worm head moves in a plane by the switching-chirality SDE and winds round a
//! fixed set of obstacles standing for the other worms. The tangling index
//! T(gamma, R; D_R/alpha, r/l, L/l) is the mean number of obstacles a head winds round
//! more than once while touching them; T* = 2 separates gaits that build a connected
//! tangle from ones that do not.
//!
//! - [`sde`]: the dimensionless SDE with exact switching times and an exact-arc step,
//!   and the rotation index E[I_R^2] with its closed form (the integrator's check);
//! - [`winding`]: exact winding numbers of polylines (atan2 sums, and a chunked
//!   crossing count for many points) and point-segment distance;
//! - [`obstacles`]: square and triangular lattices enumerated from indices, and
//!   amorphous point sets (a tangle's cross-section) in a bucket grid;
//! - [`tangling`]: per-trajectory contact windings and the estimate of T;
//! - [`phase`]: T over a (gamma, R) grid in parallel, its CSV/JSON and the figures.
//!
//! Units throughout: time in turns (alpha t), length in obstacle spacings (x / l).
//!
//! The integrator's check, as a user can rerun it: the mean squared rotation index
//! E[I_R^2] of the switching-chirality heading has a closed form (supplement,
//! "Mean-field trajectories"), and the Monte Carlo of the very heading integrator
//! the tangling index uses must agree with it.
//!
//! ```
//! use tanglekit::meanfield::{self, sde};
//! let (gamma, noise, t) = (0.5, 0.1, 20.0);
//! let exact = meanfield::rotation_index_sq(gamma, noise, t);
//! let (mc, se) = meanfield::rotation_index_sq_mc(gamma, noise, &[t], 4000, sde::DEFAULT_STEP, 7)[0];
//! assert!((mc - exact).abs() < 4.0 * se, "{mc} +- {se} against {exact}");
//! ```

pub mod obstacles;
pub mod phase;
pub mod sde;
pub mod tangling;
pub mod winding;

pub use obstacles::{Lattice, ObstacleSource, Obstacles, PointSet, Spacing};
pub use sde::{
    rotation_index_sq, rotation_index_sq_mc, rotation_index_sq_windows, Gait, DEFAULT_STEP,
};
pub use tangling::{
    path_contacts, tangling_index, tangling_index_parallel, trajectory, ContactWinding, Estimate,
    Settings, Trajectory,
};
pub use winding::{winding_number, ChunkedPath};
