//! Running a shard's members: each in `partial/ID` with checkpoints, renamed into
//! `members/ID` when finished; jobs in parallel on one-thread pools.

use super::heads::HeadTracks;
use super::merge::merge;
use super::plan::{member_dir, partial_dir, record_plan, Member, Plan, Shard};
use super::spacing::SpacingTrack;
use crate::error::{Error, Result};
use crate::output::sim::RunOptions;
use crate::sim::observe::Observer;
use crate::sim::run;
use crate::sim::scene;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// How a member of this process's shard was handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MemberOutcome {
    /// Already complete under `members/`.
    Skipped,
    /// Started from the beginning.
    Ran,
    /// Continued from a checkpoint in `partial/`.
    Resumed,
}

/// What [`run()`] did.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// (member ID, outcome), in plan order.
    pub members: Vec<(String, MemberOutcome)>,
    /// Members that diverged (complete, with `"status": "diverged"`).
    pub diverged: Vec<String>,
    /// Whether every member of the plan (all shards) is complete and merged.
    pub merged: bool,
}

/// Options of [`run()`].
#[derive(Debug, Clone)]
pub struct EnsembleOptions {
    pub out: PathBuf,
    pub shard: Shard,
    /// Members run at once, each on one thread.
    pub jobs: usize,
    /// One line on stderr per member done.
    pub progress: bool,
    /// Test hook: after step N of each member (its checkpoint written) print "paused
    /// after step N" on stderr and wait to be killed, a deterministic stand-in for a
    /// job killed at that point.
    pub pause_after_step: Option<u64>,
}

/// Run one member to completion in `partial/ID`, then move it to `members/ID`.
fn run_member(
    plan: &Plan,
    m: &Member,
    out: &Path,
    pause: Option<u64>,
) -> Result<(MemberOutcome, bool)> {
    let done = member_dir(out, m);
    if done.join("summary.json").is_file() {
        return Ok((MemberOutcome::Skipped, false));
    }
    let part = partial_dir(out, m);
    let opts = RunOptions {
        out: part.clone(),
        checkpoint_every: Some(plan.base.checkpoint_every),
        images: plan.base.images,
        frame_files: plan.base.frame_files,
        progress: false,
    };
    let mut heads = HeadTracks::default();
    let mut spacing = SpacingTrack::default();
    let mut pause = pause.map(crate::sim::observe::PauseAfter);
    let mut observers: Vec<&mut dyn Observer> = vec![&mut heads, &mut spacing];
    if let Some(p) = pause.as_mut() {
        observers.push(p);
    }
    let resumable = part.join("checkpoint").join("state.json").is_file();
    let (outcome, result) = if resumable {
        let ck = run::read_checkpoint(&part)?;
        (
            MemberOutcome::Resumed,
            crate::output::sim::continue_run(ck, &opts, &mut observers),
        )
    } else {
        if part.exists() {
            std::fs::remove_dir_all(&part).map_err(|e| Error::io(&part, e))?;
        }
        let file = plan
            .member_tangle(m)
            .ok_or_else(|| Error::Invalid(format!("member {}: no start tangle", m.id)))?;
        let tangle = crate::io::load_tangle(
            &file,
            &crate::io::LoadOptions {
                worm_radius: plan.base.worm_radius,
                frame: plan.base.frame,
            },
        )?;
        let p = plan.member_params(m).map_err(|e| {
            Error::bad_input(&plan.source, format!("member {}", m.id), e, "fix the plan")
        })?;
        let seed_opts = scene::SeedOptions {
            rescale: plan.base.rescale,
            ..Default::default()
        };
        let s = scene::prepare(&tangle, &p, &Default::default(), &seed_opts)?;
        (
            MemberOutcome::Ran,
            crate::output::sim::run_to_dir(
                s.system,
                &s.params,
                Some(&s.report),
                &s.units,
                &opts,
                &mut observers,
            ),
        )
    };
    // A diverged run is a result (its summary says so), not a failure of the ensemble.
    let diverged = match result {
        Ok(_) => false,
        Err(Error::Numerical(_)) if part.join("summary.json").is_file() => true,
        Err(e) => return Err(e),
    };
    crate::io::ensure_dir(&out.join("members"))?;
    if done.exists() {
        std::fs::remove_dir_all(&done).map_err(|e| Error::io(&done, e))?;
    }
    std::fs::rename(&part, &done).map_err(|e| Error::io(&done, e))?;
    Ok((outcome, diverged))
}

/// (outcome, diverged) of one member, or why it failed.
type MemberResultOrError = Result<(MemberOutcome, bool)>;

/// Run this shard's members of `plan` into `opts.out`; merge when the whole plan is
/// complete.
pub fn run(plan: &Plan, opts: &EnsembleOptions) -> Result<RunReport> {
    record_plan(plan, &opts.out)?;
    let mine: Vec<&Member> = plan
        .members
        .iter()
        .filter(|m| opts.shard.contains(m.index))
        .collect();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<MemberResultOrError>>> =
        Mutex::new((0..mine.len()).map(|_| None).collect());
    let failed = std::sync::atomic::AtomicBool::new(false);
    let jobs = opts.jobs.clamp(1, mine.len().max(1));
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| {
                let pool = match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                    Ok(p) => p,
                    Err(e) => {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        if k < mine.len() {
                            results.lock().unwrap()[k] =
                                Some(Err(Error::Invalid(format!("thread pool: {e}"))));
                        }
                        failed.store(true, Ordering::SeqCst);
                        return;
                    }
                };
                loop {
                    if failed.load(Ordering::SeqCst) {
                        return;
                    }
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    if k >= mine.len() {
                        return;
                    }
                    let m = mine[k];
                    let r = pool.install(|| run_member(plan, m, &opts.out, opts.pause_after_step));
                    if opts.progress {
                        use std::io::Write;
                        let line = match &r {
                            Ok((o, d)) => format!(
                                "ensemble: member {} {}{}",
                                m.id,
                                match o {
                                    MemberOutcome::Skipped => "already complete",
                                    MemberOutcome::Ran => "done",
                                    MemberOutcome::Resumed => "resumed and done",
                                },
                                if *d { " (diverged)" } else { "" }
                            ),
                            Err(e) => format!("ensemble: member {} failed: {e}", m.id),
                        };
                        let _ = writeln!(std::io::stderr(), "{line}");
                    }
                    if r.is_err() {
                        failed.store(true, Ordering::SeqCst);
                    }
                    results.lock().unwrap()[k] = Some(r);
                }
            });
        }
    });
    let mut report = RunReport {
        members: Vec::new(),
        diverged: Vec::new(),
        merged: false,
    };
    for (m, r) in mine.iter().zip(results.into_inner().unwrap()) {
        match r {
            Some(Ok((o, d))) => {
                report.members.push((m.id.clone(), o));
                if d {
                    report.diverged.push(m.id.clone());
                }
            }
            Some(Err(e)) => {
                return Err(Error::Invalid(format!(
                    "ensemble member {} ({}): {e}; rerun the same command to resume",
                    m.id,
                    partial_dir(&opts.out, m).display()
                )))
            }
            None => {}
        }
    }
    // Left only when empty: other shards may still be writing into it.
    let _ = std::fs::remove_dir(opts.out.join("partial"));
    if plan
        .members
        .iter()
        .all(|m| member_dir(&opts.out, m).join("summary.json").is_file())
    {
        merge(&opts.out)?;
        report.merged = true;
    }
    Ok(report)
}
