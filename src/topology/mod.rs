//! Topology of sets of open curves (main text eq. 1, supplement "Link", "Contact link").
//!
//! The design follows the cost structure of a tangle analysis:
//!
//! 1. [`linking`]: the Gauss linking integral of two polylines, exact per segment pair (the
//!    solid angle of a parallelogram, one `atan2` per pair), so there is no quadrature error
//!    and no resolution parameter; the only approximation is the polyline itself.
//! 2. [`distance`]: exact segment-segment and polyline minimum distances, which decide contact.
//! 3. [`pairs`]: the [`PairTable`], built once per tangle for the largest contact radius of
//!    interest. A cell grid over segments finds the worm pairs closer than `2 r_max`, with
//!    work proportional to the number of close segment pairs; only those pairs get a linking
//!    number. Optionally every pair is computed, for dense matrices of small tangles.
//! 4. [`contact`]: contact link cLk, tangle graph, T_c and `<d>` at any radius up to `r_max`, a
//!    radius sweep (Fig. 2F) and dense matrices, all read from the one pair table.
//!
//! Their CSV forms (sparse pair list, dense matrices, sweep) are written by
//! [`crate::output::topology`], so this module only computes.
//!
//! [`curves`] holds the analytic controls (torus links, Whitehead link, helix about an axis)
//! used by the tests and benchmarks.
//!
//! A typical analysis:
//! ```
//! use tanglekit::topology::{self, PairTableOptions};
//! # use tanglekit::{Tangle, Worm, P3};
//! # let [a, b] = topology::curves::hopf_link(64);
//! # let tangle = Tangle::new(vec![Worm::new(0, a), Worm::new(1, b)], Some(1.0), "sim")?;
//! let h = tangle.worm_radius().unwrap();
//! let r = topology::DEFAULT_CONTACT_FACTOR * h;
//! let radii = topology::radius_range(h, 2.0 * h, 11);
//! let table = topology::pair_table(&tangle, 2.0 * h, PairTableOptions::default())?;
//! let summary = topology::contact_summary(&table, r)?;
//! let sweep = topology::radius_sweep(&table, &radii)?;
//! // Two worms forming a Hopf link: T_c = (1/N) (C_01 + C_10) = 1.
//! assert!((summary.total_contact_link_per_worm - 1.0).abs() < 1e-9);
//! assert_eq!(summary.edges.len(), 1);
//! assert_eq!(sweep.len(), 11);
//! # Ok::<(), tanglekit::Error>(())
//! ```

pub mod cluster;
pub mod contact;
pub mod curves;
/// The distance queries live in [`crate::geometry::distance`]; this path is kept so
/// code written against `topology::distance` still builds.
pub use crate::geometry::distance;
pub mod linking;
pub mod pairs;

pub use cluster::{largest_cluster, ClusterReport};
pub use contact::{
    adjacency_matrix, contact_link, contact_link_matrix, contact_matrix, contact_summary,
    linking_matrix, min_distance_matrix, radius_range, radius_sweep, ContactSummary, SweepPoint,
};
pub use distance::{min_distance, segment_segment_distance};
pub use linking::{linking_number, segment_pair_linking};
pub use pairs::{pair_table, PairRecord, PairTable, PairTableOptions};

/// Default tube radius in units of the worm radius: contact radius r = h_eff = 1.25 h, the
/// effective contact radius of the authors' simulations (supplement "Simulation parameters")
/// and the decorrelation distance of the strain field.
pub const DEFAULT_CONTACT_FACTOR: f64 = 1.25;
