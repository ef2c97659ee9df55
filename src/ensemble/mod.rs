//! Ensembles of simulations: one plan, many members (gait sweeps, seeds, starts),
//! run on one machine in parallel or spread over a SLURM job array, and merged into
//! one table.
//!
//! A plan is a TOML file:
//!
//! ```toml
//! [base]                      # any `simulate` input; paths relative to the plan
//! from_tangle = "start.json"
//! preset = "tangling"
//! steps = 20000
//! frames = 20
//! params = { q = 1e4 }        # params-file keys
//!
//! [vary]                      # key -> values; members are the Cartesian product
//! alpha = [20.0, 40.0]
//! seed = [1, 2, 3]
//! ```
//!
//! or, instead of `[vary]`, an explicit list of `[[member]]` tables of the same keys.
//! The varied keys are sorted by name and the product runs like nested loops in that
//! order (the first key slowest, the last fastest), so a member's index, and with it
//! its ID (`0004-alpha40-seed2`), depends only on the plan, never on how it is run.
//!
//! Each member is a complete `simulate` output in `DIR/members/ID/`, plus its head
//! tracks and the gait fitted on them ([`heads`]). It is written in
//! `DIR/partial/ID/` with checkpoints and renamed into place when finished, so a
//! directory under `members/` is always complete; a rerun skips those and resumes the
//! partial ones from their checkpoints, bit for bit. Members run on `jobs` worker
//! threads, each with a one-thread rayon pool: the simulator is bit-identical for any
//! thread count, so the outputs do not depend on `jobs` or on the sharding. When every
//! member is there, [`merge()`] writes `ensemble.csv`, `ensemble.json` and
//! `ensemble_tc.png`, which are then identical whatever the sharding.
//!
//! # Why above `sim`, `gait` and `meanfield`
//!
//! An ensemble is a workflow, not a stage: it runs the simulator, measures each
//! member's gait on its head tracks with the fit-gait estimators ([`crate::gait`]) and
//! places the members on the mean-field phase diagram ([`crate::meanfield`]). Kept
//! under `sim`, it made the simulator depend on the stages that only read its output;
//! here the simulator knows nothing of them and the ensemble composes all three.
//!
//! - [`plan`]: the plan file, its members and IDs, and shards.
//! - [`run`](mod@run): running a shard's members, with skip and resume.
//! - [`merge`](mod@merge): the merged table, report and figures.
//! - [`heads`]: the head-track recorder and the gait fitted on it.
//! - [`spacing`]: the tangle spacing l at every frame and over the SI's window.

pub mod heads;
pub mod merge;
pub mod plan;
pub mod run;
pub mod spacing;

pub use merge::{merge, read_report, EnsembleReport, MemberResult};
pub use plan::{Base, Member, Plan, Shard};
pub use run::{run, EnsembleOptions, MemberOutcome, RunReport};

/// `format` of `ensemble.json` and `plan.json`.
pub const ENSEMBLE_FORMAT: &str = "tanglekit-ensemble-1";

/// T_c above which a member counts as tangled (the mean-field boundary T = 2).
pub(crate) const TANGLED_TC: f64 = 2.0;
