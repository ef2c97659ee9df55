//! Every figure tanglekit draws, from the repository's fixtures and generated data
//! only, into one folder:
//!
//! ```text
//! cargo run --release --example gallery -- OUTDIR
//! ```
//!
//! Each stage runs through the library as its command does and writes its complete
//! output under `OUTDIR/work/STAGE/`; the figures are then copied to
//! `OUTDIR/STAGE_NAME.png` (and `simulate_run.gif`), and four of them, 720 pixels wide,
//! to `OUTDIR/readme/` (the copies in `docs/gallery/` shown in the README). A few
//! seconds on two cores.
//!
//! | stage | input | figures |
//! |---|---|---|
//! | `analyze` | `fixtures/example_tangle.json` as given (h_eff not resolved at 2h spacing) | the nine `analyze` figures |
//! | `analyze_resampled` | the same worms resampled at h/2 | the same, h_eff estimated |
//! | `generate` | 12 persistent worms packed at volume fraction 0.08 | the packing check |
//! | `reconstruct` | `example_tangle.json` voxelised at h/3 | voxels and centrelines |
//! | `fit_gait` | 8 synthetic head tracks (alpha 8.4 rad/s, lambda 0.7 /s) | tracks, theta, cut-off, scatter |
//! | `phase` | a 15 x 15 grid with `fixtures/reference_gaits.csv` | phase diagram, trajectories |
//! | `simulate` | `fixtures/eight_worms_sim.json`, 600 steps | snapshots, T_c(t), GIF |
//! | `ensemble` | `examples/plans/tiny.toml` (6 short members) | T_c(t) of the members |

use std::path::{Path, PathBuf};
use tanglekit::analysis::{self, AnalyzeOptions};
use tanglekit::ensemble;
use tanglekit::gait::{self, synth, tracks, FitOptions};
use tanglekit::meanfield::obstacles::{Lattice, Obstacles};
use tanglekit::meanfield::phase::{self, Axis, TrajectoryPanel};
use tanglekit::meanfield::tangling::Settings;
use tanglekit::reconstruct::{self, CentrelineOptions, ReconstructOptions, VoxelizeOptions};
use tanglekit::sim::{params::Params, scene};

/// The figures shown in the README (small copies in `OUTDIR/readme/`).
const README: [&str; 4] = [
    "analyze_resampled_strain_correlation.png",
    "analyze_tangle_graph.png",
    "phase_phase.png",
    "simulate_snapshot_end.png",
];

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// Copy every PNG (and GIF) of `dir` whose name contains one of `only` (all when
/// empty) to `out/STAGE_NAME`.
fn collect(
    dir: &Path,
    stage: &str,
    only: &[&str],
    out: &Path,
    names: &mut Vec<String>,
) -> tanglekit::Result<()> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| tanglekit::Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            matches!(
                p.extension().and_then(|e| e.to_str()),
                Some("png") | Some("gif")
            )
        })
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            only.is_empty() || only.iter().any(|o| n.contains(o))
        })
        .collect();
    files.sort();
    for f in files {
        let name = format!("{stage}_{}", f.file_name().unwrap().to_string_lossy());
        let to = out.join(&name);
        std::fs::copy(&f, &to).map_err(|e| tanglekit::Error::io(&to, e))?;
        names.push(name);
    }
    Ok(())
}

fn main() -> tanglekit::Result<()> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "out/gallery".to_string()),
    );
    let work = out.join("work");
    tanglekit::io::ensure_dir(&work)?;
    let mut names = Vec::new();
    let stage = |name: &str| -> tanglekit::Result<PathBuf> {
        let d = work.join(name);
        if d.exists() {
            std::fs::remove_dir_all(&d).map_err(|e| tanglekit::Error::io(&d, e))?;
        }
        tanglekit::io::ensure_dir(&d)?;
        Ok(d)
    };

    // analyze, as given and resampled at h/2.
    let example =
        tanglekit::io::load_tangle(&repo("fixtures/example_tangle.json"), &Default::default())?;
    let h = example.worm_radius().expect("the fixture has a radius");
    for (name, resample) in [("analyze", None), ("analyze_resampled", Some(0.5 * h))] {
        let d = stage(name)?;
        let a = analysis::analyze(
            &example,
            &AnalyzeOptions {
                resample_spacing: resample,
                ..Default::default()
            },
        )?;
        tanglekit::output::analysis::write_outputs(&a, &example, &d)?;
        // Resampling changes the fields only: the topology figures would repeat.
        let only: &[&str] = if resample.is_some() {
            &["correlation", "tangle_strain", "tangle_chirality"]
        } else {
            &[]
        };
        collect(&d, name, only, &out, &mut names)?;
    }

    // generate
    let d = stage("generate")?;
    let params = tanglekit::generate::GenerateParams {
        n_worms: 12,
        length: 20.0,
        worm_radius: 0.25,
        volume_fraction: 0.08,
        persistence_length: 5.0,
        seed: 1,
        ..Default::default()
    };
    let t = tanglekit::generate::random_tangle(&params)?;
    tanglekit::output::generate::plot_tangle_views(
        &d.join("packing.png"),
        &t,
        "12 worms, L = 20 mm, h = 0.25 mm, volume fraction 0.08, P = 5 mm, seed 1",
        params.min_distance(),
    )?;
    collect(&d, "generate", &[], &out, &mut names)?;

    // reconstruct: the example tangle voxelised at h/3, then fitted back.
    let d = stage("reconstruct")?;
    let vox = reconstruct::voxelize(
        &example,
        &VoxelizeOptions {
            voxel_size: [h / 3.0; 3],
            radius: Some(h),
            ..Default::default()
        },
    )?;
    let vol_path = d.join("volume.nii.gz");
    vox.write(&vol_path)?;
    let vol = reconstruct::read_labels(&vol_path)?;
    let (rec, _) = reconstruct::reconstruct_labels(
        &vol,
        &ReconstructOptions {
            centreline: CentrelineOptions {
                worm_radius: Some(h),
                ..Default::default()
            },
            progress: false,
            ..Default::default()
        },
    )?;
    tanglekit::output::reconstruct::plot_reconstruction(&d.join("reconstruction.png"), &vol, &rec)?;
    collect(&d, "reconstruct", &[], &out, &mut names)?;

    // fit-gait on synthetic tracks of the purple-triangle gait.
    let d = stage("fit_gait")?;
    let sp = synth::SynthParams {
        alpha: 8.4,
        lambda: 0.7,
        speed: 11.0,
        rot_noise: 0.0,
        trans_noise: 0.0,
        pos_noise: 0.0,
        fps: 30.0,
        duration: 60.0,
    };
    let tr = synth::simulate_tracks(&sp, 8, 1);
    let csv = d.join("tracks.csv");
    tanglekit::io::write_atomic(&csv, |w| synth::write_trackmate_csv(w, &tr, sp.fps))?;
    let set = tracks::read_tracks(&csv, &Default::default())?;
    let opts = FitOptions {
        ell: Some(5.0),
        ..Default::default()
    };
    let fits = gait::fit_trackset(&set, &opts);
    tanglekit::output::gait::write_figures(&d, &set, &fits, &opts)?;
    collect(&d, "fit_gait", &[], &out, &mut names)?;

    // phase diagram with the paper's six simulation gaits, and their trajectories.
    let d = stage("phase")?;
    let ga = Axis::parse("0.05:5:15", true, "--gamma")?;
    let ra = Axis::parse("0.2:10:15", true, "--loop-number")?;
    let base = Settings::paper(1.0, 1.0);
    let obstacles = Obstacles::Lattice(Lattice::Square);
    let diagram = phase::compute(ga, ra, &base, &obstacles, 100, 1)?;
    let points = phase::read_point_overlays(&repo("fixtures/reference_gaits.csv"))?;
    tanglekit::plot::phase::diagram(
        &d.join("phase.png"),
        &diagram,
        &points,
        "Tangling index T, D_R/alpha = 0.4, r/l = 0.333, L/l = 25, square lattice",
    )?;
    let panels: Vec<TrajectoryPanel> = points
        .iter()
        .take(6)
        .map(|o| TrajectoryPanel {
            label: o.label.clone(),
            settings: Settings {
                gamma: o.gamma,
                loop_number: o.loop_number,
                ..base
            },
        })
        .collect();
    let trajs = phase::sample_trajectories(&panels, &obstacles, 1);
    tanglekit::plot::phase::trajectories(
        &d.join("trajectories.png"),
        &panels,
        &trajs,
        &obstacles,
        points.len() - panels.len(),
    )?;
    collect(&d, "phase", &[], &out, &mut names)?;

    // simulate from the 8-worm fixture.
    let d = stage("simulate")?;
    let start =
        tanglekit::io::load_tangle(&repo("fixtures/eight_worms_sim.json"), &Default::default())?;
    let mut p = Params::preset("tangling")?;
    p.steps = 600;
    p.frames = 12;
    p.seed = 2;
    let (sys, p, rep) = scene::from_tangle(&start, &p, &Default::default())?;
    let units = scene::output_units(&start, &rep, &p);
    tanglekit::output::sim::run_to_dir(
        sys,
        &p,
        Some(&rep),
        &units,
        &tanglekit::output::sim::RunOptions {
            out: d.clone(),
            checkpoint_every: None,
            images: true,
            frame_files: false,
            progress: false,
        },
        &mut [],
    )?;
    collect(&d, "simulate", &[], &out, &mut names)?;

    // ensemble: the tiny plan.
    let d = stage("ensemble")?;
    let plan = ensemble::Plan::read(&repo("examples/plans/tiny.toml"))?;
    ensemble::run(
        &plan,
        &ensemble::EnsembleOptions {
            out: d.clone(),
            shard: ensemble::Shard::ALL,
            jobs: 2,
            progress: false,
            pause_after_step: None,
        },
    )?;
    collect(&d, "ensemble", &[], &out, &mut names)?;

    // Small copies for the README.
    let readme = out.join("readme");
    tanglekit::io::ensure_dir(&readme)?;
    for name in README {
        let from = out.join(name);
        let img = image::open(&from)
            .map_err(|e| tanglekit::Error::Invalid(format!("{}: {e}", from.display())))?;
        let w = 720;
        let h = (img.height() as f64 * w as f64 / img.width() as f64).round() as u32;
        let small = img.resize_exact(w, h, image::imageops::FilterType::Triangle);
        let to = readme.join(name);
        small
            .save(&to)
            .map_err(|e| tanglekit::Error::Invalid(format!("{}: {e}", to.display())))?;
    }
    println!("{} figures in {}:", names.len(), out.display());
    for n in &names {
        println!("  {n}");
    }
    Ok(())
}
