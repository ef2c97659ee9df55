//! `tanglekit simulate`: active elastic rods started from a tangle.

use std::path::PathBuf;
use tanglekit::sim::params::{ContactLaw, FrictionPairs, HeadEnd, Params, WallMode};
use tanglekit::sim::{run, scene};

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Start from this tangle (.json, .csv, .mat, .vtk)
    #[arg(long, required_unless_present = "resume")]
    pub from_tangle: Option<PathBuf>,
    /// Worm radius h of the input in its units (needed for .csv/.vtk without one; .mat in simulation units defaults to 0.3)
    #[arg(long)]
    pub worm_radius: Option<f64>,
    /// Frame of a trajectory .mat (W), 0-based
    #[arg(long)]
    pub frame: Option<usize>,
    /// Output directory (with --resume: default the resumed directory itself)
    #[arg(long, required_unless_present = "resume")]
    pub out: Option<PathBuf>,
    /// Parameter preset: tangling (default), untangling (the authors' simulation-unit sets) or paper (SI: mm, g, s)
    #[arg(long)]
    pub preset: Option<String>,
    /// TOML or JSON file overriding any parameter by name
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Number of steps (with --resume: the new total, to extend a run) [default: the
    /// preset's: tangling 40000, untangling 80000, paper 240000]
    #[arg(long)]
    pub steps: Option<u64>,
    /// Number of saved frames, plus the initial one [default: the preset's, 200]
    #[arg(long)]
    pub frames: Option<u64>,
    /// Random seed [default: the preset's, 1]
    #[arg(long)]
    pub seed: Option<u64>,
    /// Time step [default: the preset's: tangling 1e-4, untangling and paper 5e-5]
    #[arg(long)]
    pub dt: Option<f64>,
    /// Which end of each worm is the head
    #[arg(long, value_enum)]
    pub head: Option<HeadArg>,
    /// Contact force law: supplement (default; link-link and vertex-vertex, every crossing
    /// repels alike), authors (their worm_simulator.m: link-link only, weighted by
    /// |e_i . e_j|) or authors-fast (their worm_simulator_fast.m: authors plus a
    /// vertex-vertex term weighted by |d_a . d_b|)
    #[arg(long, value_enum)]
    pub contact_law: Option<ContactLawArg>,
    /// Contact friction on vertex pairs (default, as the authors' code) or on link
    /// pairs (this tool's earlier default; about half the friction)
    #[arg(long, value_enum)]
    pub friction_pairs: Option<FrictionPairsArg>,
    /// Keep the input's coordinates instead of rescaling its worm radius to the preset's h
    #[arg(long)]
    pub no_rescale: bool,
    /// Container radius (default: the file's diskR, else sized to fit)
    #[arg(long, conflicts_with = "no_wall")]
    pub wall_radius: Option<f64>,
    /// No container wall
    #[arg(long)]
    pub no_wall: bool,
    /// Write a checkpoint every N steps and at the end (DIR/checkpoint/state.json)
    #[arg(long)]
    pub checkpoint_every: Option<u64>,
    /// Continue the run whose checkpoint is in DIR, bit for bit, in DIR or into --out;
    /// --steps (the new total) may extend a finished run
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Skip PNG snapshots, T_c plot and GIF
    #[arg(long)]
    pub no_images: bool,
    /// Skip per-frame VTK/JSON files
    #[arg(long)]
    pub no_frame_files: bool,
    /// Test hook: after step N (its frame and checkpoint written) print "paused after
    /// step N" on stderr and wait to be killed
    #[arg(long, hide = true)]
    pub pause_after_step: Option<u64>,
}

/// Options that define the scene or its parameters, which a resumed run takes from
/// its checkpoint.
fn scene_options(a: &Args) -> Vec<&'static str> {
    let mut v = Vec::new();
    let flags: [(&'static str, bool); 14] = [
        ("--from-tangle", a.from_tangle.is_some()),
        ("--worm-radius", a.worm_radius.is_some()),
        ("--frame", a.frame.is_some()),
        ("--preset", a.preset.is_some()),
        ("--params", a.params.is_some()),
        ("--frames", a.frames.is_some()),
        ("--seed", a.seed.is_some()),
        ("--dt", a.dt.is_some()),
        ("--head", a.head.is_some()),
        ("--contact-law", a.contact_law.is_some()),
        ("--friction-pairs", a.friction_pairs.is_some()),
        ("--no-rescale", a.no_rescale),
        ("--wall-radius", a.wall_radius.is_some()),
        ("--no-wall", a.no_wall),
    ];
    for (name, given) in flags {
        if given {
            v.push(name);
        }
    }
    v
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum HeadArg {
    First,
    Last,
    Random,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum ContactLawArg {
    Supplement,
    Authors,
    AuthorsFast,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum FrictionPairsArg {
    Vertices,
    Links,
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    if a.steps == Some(0) {
        anyhow::bail!("--steps 0: a run needs at least one step; give --steps N with N >= 1");
    }
    if a.checkpoint_every == Some(0) {
        anyhow::bail!(
            "--checkpoint-every 0: give N >= 1, or leave the option out for no checkpoints"
        );
    }
    if let Some(dir) = &a.resume {
        let given = scene_options(a);
        if !given.is_empty() {
            anyhow::bail!(
                "--resume {} continues that run with the scene and parameters in its checkpoint, so {} cannot be combined with it; drop {} to resume (only --steps, --out, --checkpoint-every, --no-images and --no-frame-files apply), or drop --resume to start a new run",
                dir.display(),
                given.join(", "),
                if given.len() == 1 { "it" } else { "them" }
            );
        }
    }
    let mut pause = a.pause_after_step.map(tanglekit::sim::observe::PauseAfter);
    let mut extra: Vec<&mut dyn run::Observer> = Vec::new();
    if let Some(p) = pause.as_mut() {
        extra.push(p);
    }
    let out = a
        .out
        .clone()
        .or_else(|| a.resume.clone())
        .expect("clap requires --out without --resume");
    let opts = tanglekit::output::sim::RunOptions {
        out: out.clone(),
        checkpoint_every: a.checkpoint_every,
        images: !a.no_images,
        frame_files: !a.no_frame_files,
        progress: true,
    };
    let summary = if let Some(dir) = &a.resume {
        let mut ck = run::read_checkpoint(dir)?;
        if let Some(s) = a.steps {
            ck.extend_to(s)?;
        }
        tanglekit::output::sim::continue_run(ck, &opts, &mut extra)?
    } else {
        let file = a.from_tangle.as_ref().expect("clap requires --from-tangle");
        let lo = tanglekit::io::LoadOptions {
            worm_radius: a.worm_radius,
            frame: a.frame,
        };
        let tangle = tanglekit::io::load_tangle(file, &lo)?;
        let mut p = Params::preset(a.preset.as_deref().unwrap_or("tangling"))?;
        if let Some(f) = &a.params {
            p = p.apply_file(f)?;
        }
        if let Some(h) = a.head {
            p.head = match h {
                HeadArg::First => HeadEnd::First,
                HeadArg::Last => HeadEnd::Last,
                HeadArg::Random => HeadEnd::Random,
            };
        }
        if let Some(c) = a.contact_law {
            p.contact_law = match c {
                ContactLawArg::Supplement => ContactLaw::Supplement,
                ContactLawArg::Authors => ContactLaw::Authors,
                ContactLawArg::AuthorsFast => ContactLaw::AuthorsFast,
            };
        }
        if let Some(f) = a.friction_pairs {
            p.friction_pairs = match f {
                FrictionPairsArg::Vertices => FrictionPairs::Vertices,
                FrictionPairsArg::Links => FrictionPairs::Links,
            };
        }
        if let Some(r) = a.wall_radius {
            p.wall_radius = Some(r);
        }
        if a.no_wall {
            p.wall = WallMode::None;
        }
        let overrides = scene::Overrides {
            steps: a.steps,
            frames: a.frames,
            seed: a.seed,
            dt: a.dt,
        };
        let seed_opts = scene::SeedOptions {
            rescale: !a.no_rescale,
            ..Default::default()
        };
        let scene::Prepared {
            system: sys,
            params: p,
            report: rep,
            units,
        } = scene::prepare(&tangle, &p, &overrides, &seed_opts)?;
        eprintln!(
            "simulate: {} worms, {} vertices (resampled from {}), scale {:.4}, wall {} {}, initial overlap {:.3} -> {:.3}",
            sys.rods.len(),
            sys.n_vertices(),
            rep.points_in,
            rep.scale,
            rep.wall_source,
            rep.wall_radius.map(|r| format!("{r:.3}")).unwrap_or_default(),
            rep.max_overlap_before,
            rep.max_overlap_after
        );
        tanglekit::output::sim::run_to_dir(sys, &p, Some(&rep), &units, &opts, &mut extra)?
    };
    println!(
        "{} steps, {} vertices, {:.1} s, {:.3e} vertex-steps/s, T_c {:.3} -> {:.3} (r = {:.3}); outputs in {}",
        summary.steps,
        summary.vertices,
        summary.wall_seconds,
        summary.vertex_steps_per_second,
        summary.initial_total_contact_link_per_worm,
        summary.final_total_contact_link_per_worm,
        summary.contact_radius,
        out.display()
    );
    Ok(())
}
