//! tanglekit: geometry, topology and dynamics of tangled active filaments.
//!
//! The pipeline follows Patil, Tuazon et al., "Ultrafast reversible self-assembly of
//! living tangled matter". A segmented ultrasound volume becomes one centreline per
//! worm ([`reconstruct`]); a set of centrelines, a [`Tangle`], is measured by its
//! bending strain and chirality fields ([`geometry`]) and by linking numbers, contact
//! and the tangle graph ([`topology`]); worm-head tracks give the gait parameters
//! alpha, lambda, v and hence the chirality number gamma and loop number R ([`gait`]);
//! the mean-field model turns (gamma, R) into a tangling index T ([`meanfield`]); and a
//! rod simulator evolves a tangle under the worms' own activity ([`sim`]). Above the
//! stages, [`ensemble`] runs many simulations from one plan and places them on the
//! mean-field phase diagram by the gaits measured on their heads. Every stage
//! takes and returns plain data, reads and writes through [`io`] and draws through
//! [`plot`]; the `tanglekit` binary is a thin layer of argument parsing over these.

pub mod analysis;
pub mod ensemble;
pub mod error;
pub mod gait;
pub mod generate;
pub mod geometry;
pub mod io;
pub mod meanfield;
pub mod numbers;
pub mod plot;
pub mod reconstruct;
pub mod sim;
pub mod tangle;
pub mod topology;
pub mod util;

pub use error::{Error, Result};
pub use tangle::{CutEnds, Tangle, Units, Worm, P3};
