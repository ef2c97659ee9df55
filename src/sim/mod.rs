//! Active Kirchhoff filaments: the rod simulator of the supplement ("Elastic model",
//! "3D Worm head dynamics", "Tangling and untangling simulations", "Simulation
//! parameters").
//!
//! The design follows PyElastica: plain data and explicit steps, one piece per physical
//! ingredient, composed by a time stepper.
//!
//! - [`params`]: every number of the model and the numerics, with the presets
//!   `tangling`, `untangling` (the authors' simulation-unit sets) and `paper` (SI);
//!   params files override any field; runs record all of them.
//! - [`rod`]: the rod system, flat arrays of vertex positions/velocities and edge twist
//!   angles, reference frames carried by parallel transport in time (Bergou et al. 2008).
//! - [`elastic`]: stretching, bending (curvature binormal) and twisting forces as exact
//!   gradients of the discrete energies.
//! - [`contact`]: the supplement's contact potential between link midpoints and between
//!   vertices (default), or the alignment-weighted link-link law of the authors'
//!   released code (`contact_law = "authors"`); candidates from a cell-list Verlet
//!   list; friction pairs.
//! - [`damping`]: drag, internal viscosity and friction, one implicit solve, tridiagonal
//!   per rod.
//! - [`activity`]: the head force q n_theta with telegraph turning, rotational and force
//!   noise; thermal force and torque noise. Counter-based random streams.
//! - [`integrator`]: velocity Verlet with sub-cycled contact (r-RESPA) and implicit
//!   dissipation; floor and container wall; blow-up detection.
//! - [`scene`]: seeding from any tangle (resample, rescale, lift, container, overlap
//!   relaxation) and generated benchmark scenes.
//! - [`run`]: the frame loop with observers, `contact_link.csv`, VTK/JSON frames,
//!   PNG/GIF, `summary.json`, checkpoints and exact resume; [`render`] draws the GIF.
//!
//! Units are those of the scene (the authors' simulation units for their `.mat` files,
//! mm-g-s for the `paper` preset). Determinism: rods are processed in parallel only
//! where each rod's result is independent of the others, pair sums run in a fixed
//! sorted order, and random numbers come from per-(step, rod) streams, so a run is
//! bit-identical for any thread count and across checkpoint/resume.

pub mod activity;
pub mod contact;
pub mod damping;
pub mod elastic;
pub mod integrator;
pub mod params;
pub mod render;
pub mod rod;
pub mod run;
pub mod scene;
