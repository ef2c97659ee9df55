//! Writing each stage's files: the layer between the computing stages and the
//! command line.
//!
//! The stages ([`crate::geometry`], [`crate::topology`], [`crate::analysis`],
//! [`crate::reconstruct`], [`crate::gait`], [`crate::meanfield`], [`crate::sim`])
//! compute and return plain typed data and never draw; this module turns their
//! results into the files a command leaves behind (JSON through the typed reports of
//! [`crate::io::report`], CSV, VTK and, with the `plot` feature, PNG and GIF through
//! `crate::plot`). It is called `output` rather than `report` because
//! [`crate::io::report`] already names the typed JSON documents, and what lives here
//! is the writing of all of a stage's outputs, of which the report is one. Keeping it
//! above the stages lets the library be built without the figure crates
//! (`--no-default-features`), lets a stage combine the results of two others (the
//! phase diagram's gait overlay reads a fit-gait report) without either importing the
//! other, and leaves the CLI (`src/cli/`) to parse arguments and call one function
//! here per output set.

pub mod analysis;
pub mod gait;
#[cfg(feature = "plot")]
pub mod generate;
pub mod phase;
pub mod reconstruct;
pub mod sim;
pub mod topology;
