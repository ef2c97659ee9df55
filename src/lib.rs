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
//! mean-field phase diagram by the gaits measured on their heads.
//!
//! Layers, each using only those before it: [`geometry`] and [`topology`]; the stages
//! [`analysis`], [`reconstruct`], [`gait`], [`meanfield`], [`sim`] (and [`generate`]),
//! which take and return plain typed data, read input through [`io`] and never draw;
//! [`ensemble`], a workflow over sim, gait and meanfield; `plot` (the figures, behind
//! the `plot` feature) and [`output`], which writes each stage's files (JSON through the typed reports of [`io::report`], CSV, VTK, and
//! PNG/GIF through `plot`); and the `tanglekit` binary (`src/cli/`, behind the `cli`
//! feature), argument parsing that calls [`output`]. The simulator's file writers
//! are observers of its run loop ([`sim::observe`]), so a caller can watch or stop a
//! run without writing anything.
//!
//! Cargo features (all on by default): `plot` (plotters, image), `progress`
//! (indicatif progress bars; without it [`util::Progress`] does nothing) and `cli`
//! (clap, and both others). `cargo build --lib --no-default-features` builds the
//! stages and their JSON, CSV and VTK outputs without any of these crates.

pub mod analysis;
pub mod ensemble;
pub mod error;
pub mod gait;
pub mod generate;
pub mod geometry;
pub mod io;
pub mod meanfield;
pub mod numbers;
pub mod output;
#[cfg(feature = "plot")]
pub mod plot;
pub mod reconstruct;
pub mod sim;
pub mod tangle;
pub mod topology;
pub mod util;

pub use error::{Error, Result};
pub use tangle::{CutEnds, Tangle, Units, Worm, P3};
