//! `tanglekit voxelize TANGLE --voxel-size S --out vol.nii.gz`: tubes to a label volume.

use super::TangleInput;
use nalgebra::Matrix3;
use std::path::PathBuf;
use tanglekit::reconstruct::voxelize::Cut;
use tanglekit::reconstruct::{voxelize, VoxelizeOptions};

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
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
    /// Oblique grid: the world directions of the voxel axes i, j, k as the columns of
    /// a 3 x 3 matrix, given row by row (9 numbers, e.g. a rotation about z by 30 deg:
    /// 0.866,-0.5,0,0.5,0.866,0,0,0,1); columns are normalised, shears allowed
    #[arg(long)]
    pub axes: Option<String>,
    /// Segmentation error: these worms (0-based, comma-separated) are cut at
    /// mid-length and the second half gets a label of its own (numbered after the
    /// worms); W:G also removes a gap of length G at the cut
    #[arg(long)]
    pub split_labels: Option<String>,
    /// Segmentation error: W:G,... cuts a gap of length G (tangle units) out of the
    /// middle of worm W (0-based), both pieces keeping the worm's label
    #[arg(long)]
    pub gaps: Option<String>,
}

/// `W` or `W:G` items, comma-separated.
fn parse_cuts(flag: &str, s: &str, new_label: bool, need_gap: bool) -> anyhow::Result<Vec<Cut>> {
    s.split(',')
        .map(|item| {
            let mut it = item.trim().splitn(2, ':');
            let w = it.next().unwrap_or("").trim();
            let worm: usize = w.parse().map_err(|e| {
                anyhow::anyhow!("--{flag} '{s}': worm '{w}' is not a 0-based worm index ({e})")
            })?;
            let gap = match it.next() {
                Some(g) => g.trim().parse::<f64>().map_err(|e| {
                    anyhow::anyhow!("--{flag} '{s}': gap '{g}' is not a number ({e}); give W:G")
                })?,
                None if need_gap => {
                    anyhow::bail!("--{flag} '{s}': item '{item}' needs a gap length: give W:G")
                }
                None => 0.0,
            };
            Ok(Cut {
                worm,
                gap,
                new_label,
            })
        })
        .collect()
}

fn parse_axes(s: &str) -> anyhow::Result<Matrix3<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("--axes '{s}': {e} (give 9 numbers, row by row)"))?;
    if v.len() != 9 || v.iter().any(|x| !x.is_finite()) {
        anyhow::bail!(
            "--axes '{s}': give 9 finite numbers, the 3 x 3 matrix row by row (columns = directions of i, j, k)"
        );
    }
    Ok(Matrix3::from_row_slice(&v))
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
    let mut cuts = Vec::new();
    if let Some(s) = &a.split_labels {
        cuts.extend(parse_cuts("split-labels", s, true, false)?);
    }
    if let Some(s) = &a.gaps {
        cuts.extend(parse_cuts("gaps", s, false, true)?);
    }
    let axes = a.axes.as_deref().map(parse_axes).transpose()?;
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
        axes,
        cuts,
        ..Default::default()
    };
    let v = voxelize(&tangle, &opts)?;
    v.write(&a.out)?;
    println!(
        "{} worms ({} labels) -> {}x{}x{} voxels ({} foreground) -> {}",
        tangle.n_worms(),
        v.counts.len(),
        v.dims[0],
        v.dims[1],
        v.dims[2],
        v.counts.iter().sum::<usize>(),
        a.out.display()
    );
    Ok(())
}
