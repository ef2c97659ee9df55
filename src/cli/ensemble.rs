//! `tanglekit ensemble`: many simulations from one plan (see `tanglekit::ensemble`).

use std::path::PathBuf;
use tanglekit::ensemble::{self, EnsembleOptions, MemberOutcome, Plan, Shard};

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, clap::Subcommand)]
pub(crate) enum Command {
    /// Run the members of a plan (or this shard's), skipping finished ones and resuming
    /// unfinished ones; merges when the last member is done
    Run(RunArgs),
    /// Write ensemble.csv, ensemble.json, ensemble_tc.png and ensemble_phase.png from a
    /// complete ensemble
    Merge(MergeArgs),
}

#[derive(Debug, clap::Args)]
pub(crate) struct RunArgs {
    /// Plan file (TOML: [base] and [vary] or [[member]] tables)
    pub plan: PathBuf,
    /// Ensemble directory (members/ID/ per member)
    #[arg(long)]
    pub out: PathBuf,
    /// Run only the members whose index is K mod N (default: from SLURM_ARRAY_TASK_ID
    /// and SLURM_ARRAY_TASK_COUNT or _MIN/_MAX when set, else all)
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Members run at once, one thread each (default: the number of cores)
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Test hook: pause each member after step N (checkpoint written) until killed
    #[arg(long, hide = true)]
    pub pause_after_step: Option<u64>,
}

#[derive(Debug, clap::Args)]
pub(crate) struct MergeArgs {
    /// Ensemble directory written by `ensemble run`
    pub dir: PathBuf,
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    match &a.command {
        Command::Run(r) => run_plan(r),
        Command::Merge(m) => {
            let rep = ensemble::merge(&m.dir)?;
            println!(
                "{} members, {} tangled, {} diverged; ensemble.csv, ensemble.json, ensemble_tc.png, ensemble_phase.png in {}",
                rep.n_members,
                rep.n_tangled,
                rep.n_diverged,
                m.dir.display()
            );
            Ok(())
        }
    }
}

fn run_plan(a: &RunArgs) -> anyhow::Result<()> {
    if a.jobs == Some(0) {
        anyhow::bail!("--jobs 0: give at least 1 (members run at once)");
    }
    let plan = Plan::read(&a.plan)?;
    let shard = match &a.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard::from_slurm(|k| std::env::var(k).ok())?.unwrap_or(Shard::ALL),
    };
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let t0 = std::time::Instant::now();
    let rep = ensemble::run(
        &plan,
        &EnsembleOptions {
            out: a.out.clone(),
            shard,
            jobs,
            progress: true,
            pause_after_step: a.pause_after_step,
        },
    )?;
    let count = |o: MemberOutcome| rep.members.iter().filter(|(_, x)| *x == o).count();
    println!(
        "shard {}/{}: {} members ({} run, {} resumed, {} already complete, {} diverged) in {:.1} s on {} jobs; {}",
        shard.k,
        shard.n,
        rep.members.len(),
        count(MemberOutcome::Ran),
        count(MemberOutcome::Resumed),
        count(MemberOutcome::Skipped),
        rep.diverged.len(),
        t0.elapsed().as_secs_f64(),
        jobs,
        if rep.merged {
            format!("all {} members complete, merged into {}", plan.members.len(), a.out.join("ensemble.csv").display())
        } else {
            "other members still to run; `tanglekit ensemble merge` once all are done".to_string()
        }
    );
    Ok(())
}
