//! `tanglekit tangling-index`: T at one gait, printed as JSON.

use std::path::PathBuf;
use tanglekit::meanfield::{self, Lattice, ObstacleSource, Obstacles, Settings, Spacing};

/// A number, or a fraction `A/B` written as the paper writes its thresholds (r/l = 1/3),
/// so that the default is exactly one third and `--help` shows it as such.
fn parse_fraction(s: &str) -> Result<f64, String> {
    let bad = || format!("'{s}' is not a number or a fraction A/B");
    let v = match s.split_once('/') {
        Some((a, b)) => {
            let a: f64 = a.trim().parse().map_err(|_| bad())?;
            let b: f64 = b.trim().parse().map_err(|_| bad())?;
            a / b
        }
        None => s.trim().parse().map_err(|_| bad())?,
    };
    if v.is_finite() {
        Ok(v)
    } else {
        Err(bad())
    }
}

/// Model options shared by `tangling-index` and `phase-diagram`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct ModelArgs {
    /// Rotational noise D_R / alpha
    #[arg(long, default_value_t = 0.4)]
    pub noise: f64,
    /// Contact threshold r / l, a number or a fraction such as 1/3
    #[arg(long, default_value = "1/3", value_parser = parse_fraction)]
    pub contact: f64,
    /// Worm length L / l (the run lasts (L/l) / R turns)
    #[arg(long, default_value_t = 25.0)]
    pub length: f64,
    /// Obstacle lattice: square or triangular (ignored with --obstacles)
    #[arg(long, default_value = "square")]
    pub lattice: Lattice,
    /// Integration step in turns (dimensionless time alpha dt); smaller is more accurate
    #[arg(long, default_value_t = meanfield::DEFAULT_STEP)]
    pub step: f64,
    /// Random seed
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Amorphous obstacles: the crossings of a tangle's worms with a plane (needs --plane)
    #[arg(long)]
    pub obstacles: Option<PathBuf>,
    /// Plane for --obstacles, as z=VALUE in the tangle's units
    #[arg(long)]
    pub plane: Option<String>,
    /// Spacing l for --obstacles in the tangle's units; default the mean
    /// nearest-neighbour distance of the crossing points
    #[arg(long)]
    pub spacing: Option<f64>,
    /// Frame of a trajectory .mat given to --obstacles (0-based; default the last)
    #[arg(long)]
    pub frame: Option<usize>,
}

/// The obstacle set and where it came from.
pub(crate) struct ObstacleSet {
    pub obstacles: Obstacles,
    pub describe: ObstacleSource,
}

impl ModelArgs {
    pub(crate) fn settings(&self, gamma: f64, loop_number: f64) -> Settings {
        Settings {
            gamma,
            loop_number,
            noise: self.noise,
            contact: self.contact,
            length: self.length,
            step: self.step,
        }
    }

    pub(crate) fn obstacle_set(&self) -> anyhow::Result<ObstacleSet> {
        let Some(file) = &self.obstacles else {
            if self.plane.is_some() {
                anyhow::bail!("--plane needs --obstacles TANGLE (a tangle file to cut)");
            }
            return Ok(ObstacleSet {
                obstacles: Obstacles::Lattice(self.lattice),
                describe: ObstacleSource::lattice(self.lattice),
            });
        };
        let plane = self.plane.as_deref().ok_or_else(|| {
            anyhow::anyhow!("--obstacles needs --plane z=VALUE (the cross-section height)")
        })?;
        let z: f64 = plane
            .strip_prefix("z=")
            .and_then(|v| v.trim().parse().ok())
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| {
                anyhow::anyhow!("--plane '{plane}': write z=VALUE, e.g. --plane z=2.5")
            })?;
        let spacing = self.spacing.map_or(Spacing::MeanNearest, Spacing::Fixed);
        spacing.check()?;
        let tangle = tanglekit::io::load_tangle(
            file,
            &tanglekit::io::LoadOptions {
                worm_radius: None,
                frame: self.frame,
            },
        )?;
        let (obstacles, describe) =
            meanfield::obstacles::section_obstacle_set(&tangle, file, z, spacing)?;
        Ok(ObstacleSet {
            obstacles,
            describe,
        })
    }
}

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Chirality number gamma = alpha / (2 pi lambda)
    #[arg(long, allow_negative_numbers = true)]
    pub gamma: f64,
    /// Loop number R = v / (alpha l)
    #[arg(long, allow_negative_numbers = true)]
    pub loop_number: f64,
    /// Trajectories to average
    #[arg(long, default_value_t = 2000)]
    pub samples: usize,
    #[command(flatten)]
    pub model: ModelArgs,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let s = args.model.settings(args.gamma, args.loop_number);
    s.validate()?;
    if args.samples < 2 {
        anyhow::bail!("--samples must be at least 2 to give a standard error");
    }
    let set = args.model.obstacle_set()?;
    let e = meanfield::tangling_index_parallel(&s, &set.obstacles, args.samples, args.model.seed);
    if !(e.mean.is_finite() && e.stderr.is_finite()) {
        anyhow::bail!("numerical failure: T = {} +- {}", e.mean, e.stderr);
    }
    let mut out = serde_json::json!({
        "gamma": s.gamma,
        "loop_number": s.loop_number,
        "noise": s.noise,
        "contact": s.contact,
        "length": s.length,
        "samples": e.samples,
        "tangling_index": e.mean,
        "stderr": e.stderr,
        "tangled": e.mean > meanfield::phase::T_STAR,
        "step": s.step,
        "seed": args.model.seed,
    });
    if let (Some(m), serde_json::Value::Object(d)) =
        (out.as_object_mut(), serde_json::to_value(&set.describe)?)
    {
        m.extend(d);
    }
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
