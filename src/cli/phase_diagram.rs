//! `tanglekit phase-diagram`: T over a (gamma, R) grid, its CSV, JSON and figures.

use super::tangling_index::ModelArgs;
use std::path::PathBuf;
use tanglekit::meanfield::phase::{
    self, Axis, Overlay, PhaseReport, TrajectoryPanel, TrajectoryScore,
};
use tanglekit::output::phase::TrajectoryFigure;

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Chirality numbers START:STOP:COUNT (geometric unless --linear)
    #[arg(long, default_value = "0.05:5:41")]
    pub gamma: String,
    /// Loop numbers START:STOP:COUNT (geometric unless --linear)
    #[arg(long, default_value = "0.2:10:41")]
    pub loop_number: String,
    /// Trajectories per cell
    #[arg(long, default_value_t = 400)]
    pub samples: usize,
    /// Linear axes and grid (default: logarithmic, as in the paper's Fig. 4C)
    #[arg(long)]
    pub linear: bool,
    /// Overlay fitted gaits from a fit-gait JSON (tracks[].likelihood or tracks[].paper)
    #[arg(long)]
    pub gaits: Option<PathBuf>,
    /// Overlay labelled points from CSV label,gamma,loop_number[,outcome]
    #[arg(long)]
    pub points: Option<PathBuf>,
    /// Also draw trajectories.png: a sample path at each overlay point (or three grid
    /// points), obstacles coloured by contact winding
    #[arg(long)]
    pub trajectories: bool,
    /// Output directory
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let log = !args.linear;
    let ga = Axis::parse(&args.gamma, log, "--gamma")?;
    let ra = Axis::parse(&args.loop_number, log, "--loop-number")?;
    let set = args.model.obstacle_set()?;
    let mut overlays: Vec<Overlay> = Vec::new();
    let mut skipped_tracks = 0;
    if let Some(p) = &args.points {
        overlays.extend(phase::read_point_overlays(p)?);
    }
    if let Some(g) = &args.gaits {
        let (o, skipped) = tanglekit::output::phase::read_gait_overlays(g)?;
        if skipped > 0 {
            eprintln!(
                "{}: {skipped} track(s) without likelihood or paper gamma and loop_number skipped",
                g.display()
            );
        }
        skipped_tracks = skipped;
        overlays.extend(o);
    }
    tanglekit::io::ensure_dir(&args.out)?;
    let base = args.model.settings(1.0, 1.0);
    let started = std::time::Instant::now();
    let d = phase::compute(ga, ra, &base, &set.obstacles, args.samples, args.model.seed)?;
    let seconds = started.elapsed().as_secs_f64();
    let title = format!(
        "Tangling index T, D_R/alpha = {}, r/l = {:.3}, L/l = {}, {}",
        base.noise, base.contact, base.length, set.describe.lattice
    );
    let mut trajectory_scores = Vec::new();
    let mut panels: Vec<TrajectoryPanel> = Vec::new();
    let mut trajs = Vec::new();
    if args.trajectories {
        panels = phase::trajectory_points(&d, &overlays)
            .into_iter()
            .map(|(label, g, r)| TrajectoryPanel {
                label,
                settings: args.model.settings(g, r),
            })
            .collect();
        for p in &panels {
            p.settings.validate()?;
        }
        trajs = phase::sample_trajectories(&panels, &set.obstacles, args.model.seed);
        let scores: Vec<usize> = trajs.iter().map(|t| t.score).collect();
        for (p, score) in panels.iter().zip(scores) {
            trajectory_scores.push(TrajectoryScore {
                label: p.label.clone(),
                gamma: p.settings.gamma,
                loop_number: p.settings.loop_number,
                score,
            });
        }
    }
    let figure = TrajectoryFigure {
        panels: &panels,
        trajectories: &trajs,
        obstacles: &set.obstacles,
        omitted: overlays.len().saturating_sub(panels.len()),
    };
    let report = PhaseReport::new(
        &d,
        &base,
        args.samples,
        args.model.seed,
        set.describe.clone(),
        seconds,
        overlays.clone(),
        skipped_tracks,
        trajectory_scores,
    );
    tanglekit::output::phase::write_outputs(
        &args.out,
        &d,
        &overlays,
        &title,
        args.trajectories.then_some(&figure),
        &report,
    )?;
    println!(
        "{} cells ({} above T* = 2), T from {:.2} to {:.2}, {seconds:.1} s; wrote {}",
        report.cells,
        report.cells_above_critical,
        report.tangling_index_min,
        report.tangling_index_max,
        args.out.display()
    );
    Ok(())
}
