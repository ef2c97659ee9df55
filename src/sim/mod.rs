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
//!   released code (`contact_law = "authors"`, and `"authors-fast"` with the fast
//!   script's alignment-weighted vertex term); candidates from a cell-list Verlet
//!   list; friction pairs (vertex pairs by default, or link pairs).
//! - [`damping`]: drag, internal viscosity and friction, one implicit solve, tridiagonal
//!   per rod.
//! - [`activity`]: the head force q n_theta with telegraph turning, rotational and force
//!   noise; thermal force and torque noise. Counter-based random streams.
//! - [`integrator`]: velocity Verlet with sub-cycled contact (r-RESPA) and implicit
//!   dissipation; floor and container wall; blow-up detection.
//! - [`scene`]: seeding from any tangle (resample, rescale, lift, container, overlap
//!   relaxation) and generated benchmark scenes.
//! - [`run`]: the runner: frame schedule, loop, checkpoints, exact resume and
//!   `summary.json`; [`observe`]: the observer trait (PyElastica's callbacks), called
//!   at every saved frame, able to stop the run there. The observers that write
//!   everything else (`contact_link.csv`, VTK/JSON frames, PNG/GIF, restored on
//!   resume) live above the simulator, in `crate::output::sim`.
//!
//! A short run of two straight worms far apart (60 worm radii, far beyond any
//! contact) has no contact link at the start or the end, whatever the worms do in 20
//! steps: T_c = 0 is known without simulating.
//!
//! ```rust
//! use tanglekit::sim::{params::Params, run, scene};
//! use tanglekit::tangle::{Tangle, Worm, P3};
//! let worm = |id, y: f64| Worm::new(id, (0..21).map(|i| P3::new(i as f64 * 0.5, y, 1.0)).collect());
//! let tangle = Tangle::new(vec![worm(0, 0.0), worm(1, 30.0)], Some(0.5), "sim").unwrap();
//! let mut p = Params::tangling();
//! p.steps = 20;
//! p.frames = 2;
//! let (sys, p, _) = scene::from_tangle(&tangle, &p, &Default::default()).unwrap();
//! let dir = std::env::temp_dir().join(format!("tanglekit-doc-sim-{}", std::process::id()));
//! let cfg = run::RunConfig { out: dir.clone(), checkpoint_every: None };
//! let s = run::start(sys, &p, None, "sim", &cfg, &mut []).unwrap();
//! assert_eq!((s.steps, s.worms, s.status.as_str()), (20, 2, "finished"));
//! assert_eq!(s.initial_total_contact_link_per_worm, 0.0);
//! assert_eq!(s.final_total_contact_link_per_worm, 0.0);
//! let _ = std::fs::remove_dir_all(dir);
//! ```
//!
//! # Comparison with the authors' released simulator
//!
//! The authors' MATLAB simulator (`worm_simulator.m`, read for its model, not copied)
//! and this module agree on: the head is the last vertex of each worm (`head = last`);
//! the head force q n + sqrt(2 D_F / dt) N(0, 1) per component with n horizontal; the
//! turning sense flipping with probability 1 - exp(-lambda dt) per step, lambda =
//! alpha / (2 pi gamma); the thermal force of variance 2 D_b ds / dt per component on a
//! vertex of Voronoi length ds and torque of variance 2 D_tw l / dt on an edge, with
//! vertex mass rho A ds; skin drag gamma A ds per vertex and internal viscosity eta A as
//! a rod Laplacian with 1 / l weights; the contact potential V(p) with p0 = 100 and
//! h_eff = 1.25 h between link midpoints, each link's force split half-half onto its two
//! vertices; friction zeta A Theta(p) / |r|^2 between touching pairs, twist friction
//! with 1 / |r|^4; the hard container wall; the parameter values.
//!
//! Where they differ, and what was done:
//!
//! - Contact weight and vertex term: their tangling script weights a link pair by
//!   |e_i . e_j| and has no vertex-vertex term (their fast script adds one weighted by
//!   |d_a . d_b|: `contact_law = "authors-fast"`); ours by default uses the product of line elements and adds
//!   the supplement's vertex-vertex term. Selectable: `contact_law = "authors"`
//!   ([`params::ContactLaw`]); BENCHMARKS.md compares the two (with the link-pair
//!   friction the tangling criterion was met only with the authors' law; with the
//!   default vertex-pair friction it is met with ours too).
//! - Neighbour exclusion: ours skipped pairs up to two links apart on a worm; the
//!   supplement (|sigma - s| > 2 h_eff = 2.5 h, links 2h apart) and their code skip only
//!   the same and adjacent links. Fixed: `exclude_neighbours = 1`. (Their code also
//!   skips the last link of one worm against the first of the next, an artefact of
//!   storing all worms in one array; not reproduced.)
//! - Heading: theirs integrates the unit vector, dn = (+-alpha z x n - D_R n) dt +
//!   sqrt(2 D_R dt) xi_perp; ours integrates the angle, d theta = +-alpha dt +
//!   sqrt(2 D_R) dW. The -D_R n drift is the Ito correction that keeps |n| = 1 for
//!   n = (cos theta, sin theta, 0): the same process, not an extra term.
//! - Initial heading and sense: theirs uniform random angle and sense +1; ours along
//!   the head tangent and a random sense. The supplement specifies neither; the head
//!   turns at alpha = 10 pi /s, so the start is forgotten within ~0.03 of the 4 time
//!   units of a run. Left.
//! - Friction discretisation: theirs applies the law to vertex pairs (a vertex pair
//!   is active when links adjacent to both touch; vertex distances, Voronoi weights);
//!   ours did so on link pairs (midpoint velocities, link weights), which gives half the
//!   friction per unit length for parallel worms touching at 2h. Now selectable,
//!   `friction_pairs = "vertices"` (default, theirs, the closer discretisation of the
//!   supplement's point-pair integral) or `"links"` ([`params::FrictionPairs`];
//!   BENCHMARKS.md compares the two). Twist friction uses link pairs in both codes.
//! - Integrator: theirs velocity Verlet with the damping averaged over the step and
//!   one dense solve; ours velocity Verlet with contact substeps and backward-Euler
//!   dissipation, tridiagonal per rod. Numerical, first order either way.
//! - Floor: theirs soft (a vertex below z = h moves 10 % of the way back each step);
//!   ours hard (z >= h enforced, as the reference README describes it). Left.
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
pub mod observe;
pub mod params;

pub mod rod;
pub mod run;
pub mod scene;
