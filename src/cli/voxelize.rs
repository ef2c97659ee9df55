//! `tanglekit voxelize TANGLE --voxel-size S --out vol.nii.gz`: tubes to a label volume.

use super::TangleInput;
use std::path::PathBuf;
use tanglekit::reconstruct::{voxelize, VoxelizeOptions};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: TangleInput,
    /// Voxel size: one value, or x,y,z (e.g. 0.1,0.1,0.3), in the tangle's units
    #[arg(long)]
    pub voxel_size: String,
    /// Output volume (.nii or .nii.gz)
    #[arg(long)]
    pub out: PathBuf,
    /// Boundary roughness as a fraction of h (per-voxel Gaussian jitter of the radius)
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Seed of the noise, roughness, holes and speckle
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write a binary mask (every worm 1) instead of one label per worm
    #[arg(long)]
    pub binary: bool,
    /// Fraction of boundary voxels flipped at random (rough surfaces), in [0, 1]
    #[arg(long, default_value_t = 0.0)]
    pub roughness: f64,
    /// Fraction of interior voxels cleared at random (pinholes), in [0, 1]
    #[arg(long, default_value_t = 0.0)]
    pub holes: f64,
    /// Fraction of background voxels set at random (speckle islands), in [0, 1]
    #[arg(long, default_value_t = 0.0)]
    pub speckle: f64,
    /// Partial volume: blur the tubes by a Gaussian of this sigma (voxels) and threshold at 1/2
    #[arg(long, default_value_t = 0.0)]
    pub blur: f64,
}

fn parse_size(s: &str) -> anyhow::Result<[f64; 3]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("--voxel-size '{s}': {e} (give S or SX,SY,SZ)"))?;
    match v.as_slice() {
        [a] => Ok([*a; 3]),
        [a, b, c] => Ok([*a, *b, *c]),
        _ => anyhow::bail!("--voxel-size '{s}' must be one number or three (SX,SY,SZ)"),
    }
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    let name = a.out.to_string_lossy().to_ascii_lowercase();
    if !(name.ends_with(".nii") || name.ends_with(".nii.gz")) {
        anyhow::bail!(
            "--out {}: the volume name must end in .nii or .nii.gz",
            a.out.display()
        );
    }
    let tangle = a.input.load()?;
    let opts = VoxelizeOptions {
        voxel_size: parse_size(&a.voxel_size)?,
        radius: tangle.worm_radius(),
        noise: a.noise,
        seed: a.seed,
        binary: a.binary,
        roughness: a.roughness,
        holes: a.holes,
        speckle: a.speckle,
        blur: a.blur,
        ..Default::default()
    };
    let v = voxelize(&tangle, &opts)?;
    v.write(&a.out)?;
    println!(
        "{} worms -> {}x{}x{} voxels ({} foreground) -> {}",
        tangle.n_worms(),
        v.dims[0],
        v.dims[1],
        v.dims[2],
        v.counts.iter().sum::<usize>(),
        a.out.display()
    );
    Ok(())
}
