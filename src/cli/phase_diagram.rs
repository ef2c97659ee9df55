//! `tanglekit phase-diagram`: T over a (gamma, R) grid, its CSV, JSON and figures.

use super::tangling_index::ModelArgs;
use std::path::PathBuf;
use tanglekit::meanfield::phase::{self, Axis, Overlay, TrajectoryPanel};

#[derive(Debug, clap::Args)]
pub struct Args {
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
        let (o, skipped) = phase::read_gait_overlays(g)?;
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
    d.write_csv(&args.out.join("phase.csv"))?;
    let title = format!(
        "Tangling index T, D_R/alpha = {}, r/l = {:.3}, L/l = {}, {}",
        base.noise,
        base.contact,
        base.length,
        set.describe
            .get("lattice")
            .and_then(|v| v.as_str())
            .unwrap_or("")
    );
    tanglekit::plot::phase::diagram(&args.out.join("phase.png"), &d, &overlays, &title)?;
    let mut trajectory_scores = Vec::new();
    if args.trajectories {
        let picks: Vec<(String, f64, f64)> = if overlays.is_empty() {
            let g = &d.gamma;
            let r = &d.loop_number;
            let mid = r[r.len() / 2];
            vec![
                ("low gamma".into(), g[g.len() / 5], mid),
                ("mid gamma".into(), g[g.len() / 2], mid),
                ("high gamma".into(), g[(4 * g.len()) / 5], mid),
            ]
        } else {
            overlays
                .iter()
                .take(6)
                .map(|o| (o.label.clone(), o.gamma, o.loop_number))
                .collect()
        };
        let panels: Vec<TrajectoryPanel> = picks
            .iter()
            .map(|(label, g, r)| TrajectoryPanel {
                label: label.clone(),
                settings: args.model.settings(*g, *r),
            })
            .collect();
        for p in &panels {
            p.settings.validate()?;
        }
        let trajs = phase::sample_trajectories(&panels, &set.obstacles, args.model.seed);
        tanglekit::plot::phase::trajectories(
            &args.out.join("trajectories.png"),
            &panels,
            &trajs,
            &set.obstacles,
            overlays.len().saturating_sub(panels.len()),
        )?;
        let scores: Vec<usize> = trajs.iter().map(|t| t.score).collect();
        for (p, s) in panels.iter().zip(scores) {
            trajectory_scores.push(serde_json::json!({
                "label": p.label, "gamma": p.settings.gamma,
                "loop_number": p.settings.loop_number, "score": s}));
        }
    }
    let above = d.cells.iter().filter(|c| c.mean > phase::T_STAR).count();
    let tmax = d
        .cells
        .iter()
        .map(|c| c.mean)
        .fold(f64::NEG_INFINITY, f64::max);
    let tmin = d.cells.iter().map(|c| c.mean).fold(f64::INFINITY, f64::min);
    let semax = d.cells.iter().map(|c| c.stderr).fold(0.0, f64::max);
    let mut settings = serde_json::json!({
        "gamma": ga, "loop_number": ra, "noise": base.noise, "contact": base.contact,
        "length": base.length, "step": base.step, "samples": args.samples,
        "seed": args.model.seed, "critical_index": phase::T_STAR,
        "cell_streams": "cell k = j * n_gamma + i draws from rng_for(seed, k)",
    });
    if let Some(m) = settings.as_object_mut() {
        m.extend(set.describe.clone());
    }
    let summary = serde_json::json!({
        "settings": settings,
        "cells": d.cells.len(),
        "cells_above_critical": above,
        "tangling_index_min": tmin,
        "tangling_index_max": tmax,
        "stderr_max": semax,
        "seconds": seconds,
        "overlays": overlays,
        "tracks_skipped": skipped_tracks,
        "trajectories": trajectory_scores,
        "files": ["phase.csv", "phase.png"],
    });
    tanglekit::io::write_json(&args.out.join("phase.json"), &summary)?;
    println!(
        "{} cells ({} above T* = 2), T from {tmin:.2} to {tmax:.2}, {seconds:.1} s; wrote {}",
        d.cells.len(),
        above,
        args.out.display()
    );
    Ok(())
}
