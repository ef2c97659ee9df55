//! Tangle to label volume: the control experiment for [`super::reconstruct_volume`].
//!
//! Each worm becomes the set of voxel centres within h of its centreline (a tube of
//! radius h, blunt at the two ends: a voxel beyond the end face of the first or last
//! segment is not part of the worm, so the body ends where the centreline ends, as
//! for a worm measured tip to tip). Where tubes of two worms overlap, a voxel goes to
//! the worm whose centreline is nearer; ties go to the lower worm index. Work is
//! proportional to the tube volume (each segment scans only its own bounding box), and
//! the voxels are kept in a sparse map until the final label buffer is filled.

use crate::error::{Error, Result};
use crate::tangle::{Tangle, P3};
use nalgebra::{Matrix3, Matrix4};
use rayon::prelude::*;
use std::collections::HashMap;

/// How to turn a tangle into voxels.
#[derive(Debug, Clone)]
pub struct VoxelizeOptions {
    /// Voxel size along x, y, z in the tangle's units.
    pub voxel_size: [f64; 3],
    /// Tube radius; the tangle's worm radius when `None`.
    pub radius: Option<f64>,
    /// Boundary roughness: each voxel's inclusion radius is h (1 + noise g) with g a
    /// standard normal drawn per voxel and worm from `seed`.
    pub noise: f64,
    pub seed: u64,
    /// Empty border around the tubes, in voxels.
    pub margin: usize,
    /// Write one value (1) for every worm: a binary foreground mask, as a threshold or
    /// a quick brush gives, instead of one label per worm.
    pub binary: bool,
    /// Fraction of boundary voxels (foreground with a background 6-neighbour, or
    /// background with a foreground one) flipped at random: rough surfaces.
    pub roughness: f64,
    /// Fraction of interior voxels (all six neighbours foreground) cleared: pinholes.
    pub holes: f64,
    /// Fraction of background voxels set at random: speckle islands outside the worms
    /// (in a labelled volume each takes the label of a worm drawn at random).
    pub speckle: f64,
    /// Partial volume: the foreground indicator blurred by a Gaussian of this sigma
    /// (in voxels, along each axis) and thresholded at 1/2, as a mask thresholded
    /// from a blurred image is; 0 = off.
    pub blur: f64,
    /// Oblique grids: the world directions of the voxel index axes i, j, k (the
    /// columns; each is normalised, so `voxel_size` stays the step along it). Any
    /// rotation or shear, as a scanner's sform has; `None` = along x, y, z.
    pub axes: Option<Matrix3<f64>>,
    /// Segmentation errors along a worm: a worm cut in two, its second half under a
    /// label of its own or with a gap cut out of it ([`Cut`]).
    pub cuts: Vec<Cut>,
}

/// A worm cut in two at mid-length, as a segmentation breaks one: the length `gap`
/// (tangle units, 0 = just cut) is removed around the midpoint, both pieces ending
/// blunt; with `new_label` the second piece gets a label of its own (numbered after
/// the worms, in the order of the cuts), else it keeps the worm's.
#[derive(Debug, Clone, PartialEq)]
pub struct Cut {
    pub worm: usize,
    pub gap: f64,
    pub new_label: bool,
}

impl Default for VoxelizeOptions {
    fn default() -> Self {
        VoxelizeOptions {
            voxel_size: [0.1; 3],
            radius: None,
            noise: 0.0,
            seed: 0,
            margin: 2,
            binary: false,
            roughness: 0.0,
            holes: 0.0,
            speckle: 0.0,
            blur: 0.0,
            axes: None,
            cuts: Vec::new(),
        }
    }
}

/// A dense label volume (label = worm index + 1, 0 = background) with its affine.
#[derive(Debug, Clone)]
pub struct Voxelized {
    pub dims: [usize; 3],
    pub affine: Matrix4<f64>,
    pub labels: Vec<u32>,
    pub units: String,
    /// Voxel count per worm.
    pub counts: Vec<usize>,
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal that depends only on (seed, worm, voxel): the volume is the same
/// whatever order or thread computes it.
fn voxel_normal(seed: u64, worm: usize, idx: usize) -> f64 {
    let a = splitmix(seed ^ splitmix(worm as u64 ^ splitmix(idx as u64)));
    let b = splitmix(a);
    let u1 = ((a >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = (b >> 11) as f64 / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A uniform number in [0, 1) that depends only on (seed, stream, voxel).
fn voxel_uniform(seed: u64, stream: u64, idx: usize) -> f64 {
    let a = splitmix(seed ^ splitmix(stream.wrapping_mul(0x9E37) ^ splitmix(idx as u64)));
    (a >> 11) as f64 / (1u64 << 53) as f64
}

/// The segmentation errors of [`VoxelizeOptions`] (blur, roughness, holes, speckle, in
/// that order), each drawn per voxel from the seed so the volume does not depend on
/// the thread count.
fn degrade(labels: &mut [u32], dims: [usize; 3], n_worms: usize, opts: &VoxelizeOptions) {
    let [nx, ny, nz] = dims;
    let at = |i: usize, j: usize, k: usize| i + nx * (j + ny * k);
    let neighbours = |idx: usize| -> [Option<usize>; 6] {
        let (i, j, k) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
        [
            (i > 0).then(|| at(i - 1, j, k)),
            (i + 1 < nx).then(|| at(i + 1, j, k)),
            (j > 0).then(|| at(i, j - 1, k)),
            (j + 1 < ny).then(|| at(i, j + 1, k)),
            (k > 0).then(|| at(i, j, k - 1)),
            (k + 1 < nz).then(|| at(i, j, k + 1)),
        ]
    };
    if opts.blur > 0.0 {
        // Separable Gaussian of the foreground indicator, thresholded at 1/2; a voxel
        // that joins takes the label of a foreground 6-neighbour (the first found).
        let r = (3.0 * opts.blur).ceil() as isize;
        let w: Vec<f64> = (-r..=r)
            .map(|x| (-(x * x) as f64 / (2.0 * opts.blur * opts.blur)).exp())
            .collect();
        let ws: f64 = w.iter().sum();
        let mut f: Vec<f64> = labels.iter().map(|&l| (l > 0) as u8 as f64).collect();
        for (ax, n, stride) in [(0, nx, 1usize), (1, ny, nx), (2, nz, nx * ny)] {
            let _ = ax;
            let src = f.clone();
            f.par_iter_mut().enumerate().for_each(|(idx, out)| {
                let c = (idx / stride) % n;
                let mut acc = 0.0;
                for (o, wk) in (-r..=r).zip(&w) {
                    let q = c as isize + o;
                    if q >= 0 && (q as usize) < n {
                        acc += wk * src[(idx as isize + o * stride as isize) as usize];
                    }
                }
                *out = acc / ws;
            });
        }
        let old = labels.to_vec();
        for idx in 0..labels.len() {
            if f[idx] < 0.5 {
                labels[idx] = 0;
            } else if old[idx] == 0 {
                labels[idx] = neighbours(idx)
                    .iter()
                    .flatten()
                    .map(|&q| old[q])
                    .find(|&l| l > 0)
                    .unwrap_or(0);
            }
        }
    }
    if opts.roughness > 0.0 {
        let old = labels.to_vec();
        for idx in 0..labels.len() {
            let nb = neighbours(idx);
            let fg_nb = nb.iter().flatten().map(|&q| old[q]).find(|&l| l > 0);
            let boundary = if old[idx] > 0 {
                nb.iter().any(|q| q.map_or(true, |q| old[q] == 0))
            } else {
                fg_nb.is_some()
            };
            if boundary && voxel_uniform(opts.seed, 1, idx) < opts.roughness {
                labels[idx] = if old[idx] > 0 { 0 } else { fg_nb.unwrap_or(0) };
            }
        }
    }
    if opts.holes > 0.0 {
        let old = labels.to_vec();
        for idx in 0..labels.len() {
            if old[idx] > 0
                && neighbours(idx)
                    .iter()
                    .all(|q| q.is_some_and(|q| old[q] > 0))
                && voxel_uniform(opts.seed, 2, idx) < opts.holes
            {
                labels[idx] = 0;
            }
        }
    }
    if opts.speckle > 0.0 && n_worms > 0 {
        for (idx, l) in labels.iter_mut().enumerate() {
            if *l == 0 && voxel_uniform(opts.seed, 3, idx) < opts.speckle {
                let pick = (voxel_uniform(opts.seed, 4, idx) * n_worms as f64) as u32;
                *l = pick.min(n_worms as u32 - 1) + 1;
            }
        }
    }
}

/// Voxelize a tangle into tubes of radius h, one label per worm.
pub fn voxelize(tangle: &Tangle, opts: &VoxelizeOptions) -> Result<Voxelized> {
    let h = match opts.radius.or(tangle.worm_radius()) {
        Some(h) if h.is_finite() && h > 0.0 => h,
        _ => return Err(Error::Invalid(
            "voxelize needs the worm radius: give it (--worm-radius H, or worm_radius= in Python)"
                .into(),
        )),
    };
    let vs = opts.voxel_size;
    if vs.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(Error::Invalid(format!(
            "voxel size {vs:?} must be three positive numbers"
        )));
    }
    if !(opts.noise.is_finite() && (0.0..1.0).contains(&opts.noise)) {
        return Err(Error::Invalid(format!(
            "noise {} must lie in [0, 1) (a fraction of the worm radius)",
            opts.noise
        )));
    }
    for (name, v) in [
        ("roughness", opts.roughness),
        ("holes", opts.holes),
        ("speckle", opts.speckle),
    ] {
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return Err(Error::Invalid(format!(
                "--{name} {v} must be a fraction in [0, 1]"
            )));
        }
    }
    if !(opts.blur.is_finite() && (0.0..=20.0).contains(&opts.blur)) {
        return Err(Error::Invalid(format!(
            "--blur {} must be a Gaussian sigma in voxels, in [0, 20]",
            opts.blur
        )));
    }
    // The pieces to draw: each worm, or the pieces of a cut worm, with their labels.
    let n_worms = tangle.worms().len();
    let mut pieces: Vec<(Vec<P3>, u32)> = tangle
        .worms()
        .iter()
        .enumerate()
        .map(|(wi, w)| (w.points.clone(), wi as u32 + 1))
        .collect();
    let mut next_label = n_worms as u32 + 1;
    for c in &opts.cuts {
        let Some(w) = tangle.worms().get(c.worm) else {
            return Err(Error::Invalid(format!(
                "cut of worm {}: the tangle has worms 0..{} (0-based)",
                c.worm,
                n_worms.saturating_sub(1)
            )));
        };
        let len = w.length();
        if !(c.gap.is_finite() && c.gap >= 0.0 && c.gap < 0.5 * len) {
            return Err(Error::Invalid(format!(
                "cut of worm {}: gap {} must be a length in [0, {:.4}) (half the worm)",
                c.worm,
                c.gap,
                0.5 * len
            )));
        }
        let Some(i) = pieces.iter().position(|(_, l)| *l == c.worm as u32 + 1) else {
            continue;
        };
        let (pts, lab) = pieces.remove(i);
        let a = sub_polyline(&pts, 0.0, 0.5 * (len - c.gap));
        let b = sub_polyline(&pts, 0.5 * (len + c.gap), len);
        let lb = if c.new_label {
            next_label += 1;
            next_label - 1
        } else {
            lab
        };
        pieces.insert(i, (b, lb));
        pieces.insert(i, (a, lab));
    }
    let n_labels = next_label as usize - 1;
    let reach = h * (1.0 + 4.0 * opts.noise);
    // Voxel index u to world: origin + m u; m = diag(vs) unless the axes are oblique.
    let m: Matrix3<f64> = match opts.axes {
        None => Matrix3::from_diagonal(&P3::new(vs[0], vs[1], vs[2])),
        Some(ax) => {
            let mut m = ax;
            for (c, &step) in vs.iter().enumerate() {
                let n = ax.column(c).norm();
                if !(n.is_finite() && n > 0.0) {
                    return Err(Error::Invalid(format!(
                        "axes: column {c} {:?} must be a nonzero direction",
                        ax.column(c).as_slice()
                    )));
                }
                m.set_column(c, &(ax.column(c) * (step / n)));
            }
            m
        }
    };
    let oblique = opts.axes.is_some();
    let minv = match m.try_inverse() {
        Some(i)
            if oblique
                && i.iter().all(|v| v.is_finite())
                && m.determinant().abs() > 1e-12 * vs[0] * vs[1] * vs[2] =>
        {
            i
        }
        _ if oblique => {
            return Err(Error::Invalid(
                "axes: the three directions must be independent (not in one plane)".into(),
            ))
        }
        _ => Matrix3::identity(),
    };
    // Index coordinates of a world point (for the axis-aligned grid: world itself, so
    // that grid and volume are what they were before oblique axes existed).
    let to_u = |p: &P3| if oblique { minv * p } else { *p };
    // Extent of the reach sphere along each index axis, in the units of `to_u`.
    let reach_u: [f64; 3] = if oblique {
        [0, 1, 2].map(|a| reach * minv.row(a).norm())
    } else {
        [reach; 3]
    };
    let step: [f64; 3] = if oblique { [1.0; 3] } else { vs };
    let mut lo = P3::repeat(f64::INFINITY);
    let mut hi = P3::repeat(f64::NEG_INFINITY);
    for p in tangle.worms().iter().flat_map(|w| w.points.iter()) {
        let u = to_u(p);
        lo = lo.inf(&u);
        hi = hi.sup(&u);
    }
    let mut dims = [0usize; 3];
    let mut origin = [0.0; 3];
    for a in 0..3 {
        origin[a] = lo[a] - reach_u[a] - opts.margin as f64 * step[a];
        let n = ((hi[a] + reach_u[a] + opts.margin as f64 * step[a] - origin[a]) / step[a]).ceil()
            as usize
            + 1;
        dims[a] = n;
    }
    let total = dims[0] as u128 * dims[1] as u128 * dims[2] as u128;
    if total > 2_000_000_000 {
        return Err(Error::Invalid(format!(
            "volume would be {}x{}x{} voxels; choose a larger --voxel-size",
            dims[0], dims[1], dims[2]
        )));
    }
    let mut affine = Matrix4::identity();
    let origin_w = if oblique {
        m * P3::new(origin[0], origin[1], origin[2])
    } else {
        P3::new(origin[0], origin[1], origin[2])
    };
    for a in 0..3 {
        for c in 0..3 {
            affine[(a, c)] = m[(a, c)];
        }
        affine[(a, 3)] = origin_w[a];
    }
    let idx_of = |i: usize, j: usize, k: usize| i + dims[0] * (j + dims[1] * k);
    let centre = |i: usize, j: usize, k: usize| {
        if oblique {
            origin_w + m * P3::new(i as f64, j as f64, k as f64)
        } else {
            P3::new(
                origin[0] + i as f64 * vs[0],
                origin[1] + j as f64 * vs[1],
                origin[2] + k as f64 * vs[2],
            )
        }
    };
    // Per piece: voxel -> distance to its centreline (blunt ends), within its noisy
    // radius (drawn per voxel and worm, so an uncut worm is what it always was).
    let per_worm: Vec<HashMap<usize, f64>> = pieces
        .par_iter()
        .map(|(pts, lab)| {
            let wi = *lab as usize - 1;
            let nseg = pts.len().saturating_sub(1);
            let mut best: HashMap<usize, f64> = HashMap::new();
            for s in 0..nseg {
                let (a, b) = (pts[s], pts[s + 1]);
                let ab = b - a;
                let l2 = ab.norm_squared();
                let (ua, ub) = (to_u(&a), to_u(&b));
                let mut rng = [[0usize; 2]; 3];
                for ax in 0..3 {
                    let m0 = ua[ax].min(ub[ax]) - reach_u[ax];
                    let m1 = ua[ax].max(ub[ax]) + reach_u[ax];
                    let i0 = ((m0 - origin[ax]) / step[ax]).floor().max(0.0) as usize;
                    let i1 = ((((m1 - origin[ax]) / step[ax]).ceil()).max(0.0) as usize)
                        .min(dims[ax] - 1);
                    rng[ax] = [i0, i1];
                }
                for k in rng[2][0]..=rng[2][1] {
                    for j in rng[1][0]..=rng[1][1] {
                        for i in rng[0][0]..=rng[0][1] {
                            let p = centre(i, j, k);
                            let t = if l2 > 0.0 { (p - a).dot(&ab) / l2 } else { 0.0 };
                            if (s == 0 && t < 0.0) || (s + 1 == nseg && t > 1.0) {
                                continue;
                            }
                            let d = (p - (a + ab * t.clamp(0.0, 1.0))).norm();
                            if d > reach {
                                continue;
                            }
                            let e = best.entry(idx_of(i, j, k)).or_insert(f64::INFINITY);
                            if d < *e {
                                *e = d;
                            }
                        }
                    }
                }
            }
            best.retain(|&idx, d| {
                let r = if opts.noise > 0.0 {
                    h * (1.0 + opts.noise * voxel_normal(opts.seed, wi, idx))
                } else {
                    h
                };
                *d <= r
            });
            best
        })
        .collect();
    let mut owner: HashMap<usize, (f64, u32)> = HashMap::new();
    for (m, (_, lab)) in per_worm.iter().zip(&pieces) {
        for (&idx, &d) in m {
            let e = owner.entry(idx).or_insert((f64::INFINITY, 0));
            if d < e.0 {
                *e = (d, *lab);
            }
        }
    }
    let mut labels = vec![0u32; total as usize];
    for (&idx, &(_, l)) in &owner {
        labels[idx] = l;
    }
    degrade(&mut labels, dims, n_labels, opts);
    if opts.binary {
        for l in labels.iter_mut() {
            *l = (*l > 0) as u32;
        }
    }
    let mut counts = vec![0usize; if opts.binary { 1 } else { n_labels }];
    for &l in &labels {
        if l > 0 {
            counts[l as usize - 1] += 1;
        }
    }
    Ok(Voxelized {
        dims,
        affine,
        labels,
        units: tangle.units().to_string(),
        counts,
    })
}

/// The part of a polyline between arc lengths `s0` and `s1`, end points interpolated.
fn sub_polyline(pts: &[P3], s0: f64, s1: f64) -> Vec<P3> {
    let mut out = Vec::new();
    let mut acc = 0.0;
    for w in pts.windows(2) {
        let l = (w[1] - w[0]).norm();
        let (a, b) = (acc, acc + l);
        if b >= s0 && a <= s1 && l > 0.0 {
            if out.is_empty() {
                out.push(w[0] + (w[1] - w[0]) * ((s0 - a) / l).clamp(0.0, 1.0));
            }
            if b <= s1 {
                out.push(w[1]);
            } else {
                out.push(w[0] + (w[1] - w[0]) * ((s1 - a) / l).clamp(0.0, 1.0));
            }
        }
        acc = b;
        if acc > s1 {
            break;
        }
    }
    out.dedup_by(|a, b| (*a - *b).norm() == 0.0);
    out
}

impl Voxelized {
    /// The volume as [`super::read_labels`] would read it back from a file (named
    /// `name`), without writing one: labels per value, or for a volume with a single
    /// value a binary mask split into its 26-connected components.
    pub fn to_label_volume(&self, name: &str) -> super::LabelVolume {
        use std::collections::BTreeMap;
        let mut labels: BTreeMap<i64, Vec<[u32; 3]>> = BTreeMap::new();
        let [nx, ny, _] = self.dims;
        for (idx, &l) in self.labels.iter().enumerate() {
            if l > 0 {
                let v = [
                    (idx % nx) as u32,
                    ((idx / nx) % ny) as u32,
                    (idx / (nx * ny)) as u32,
                ];
                labels.entry(l as i64).or_default().push(v);
            }
        }
        let binary_mask = labels.len() == 1;
        let mut warnings = Vec::new();
        if binary_mask {
            let voxels = labels.pop_first().map(|x| x.1).unwrap_or_default();
            let comps = super::nifti::connected_components(&voxels);
            if comps.len() > 1 {
                warnings.push(format!(
                    "binary mask: split into {} 26-connected components",
                    comps.len()
                ));
            }
            labels = comps
                .into_iter()
                .enumerate()
                .map(|(c, v)| (c as i64 + 1, v))
                .collect();
        }
        super::LabelVolume {
            path: name.into(),
            dims: self.dims,
            affine: self.affine,
            units: self.units.clone(),
            labels,
            transform_source: "voxelize (in memory)".into(),
            warnings,
            binary_mask,
        }
    }

    /// Write as NIfTI-1 (`.nii` or `.nii.gz`).
    pub fn write(&self, path: &std::path::Path) -> Result<()> {
        super::nifti::write_labels(path, self.dims, &self.affine, &self.units, &self.labels)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tangle::Worm;

    #[test]
    fn straight_tube_has_the_cylinder_volume() {
        let pts: Vec<P3> = (0..=10).map(|i| P3::new(i as f64, 0.13, 0.07)).collect();
        let t = Tangle::new(vec![Worm::new(0, pts)], Some(0.5), "mm").unwrap();
        let v = voxelize(
            &t,
            &VoxelizeOptions {
                voxel_size: [0.05; 3],
                ..Default::default()
            },
        )
        .unwrap();
        let vol = v.counts[0] as f64 * 0.05f64.powi(3);
        let exact = std::f64::consts::PI * 0.25 * 10.0;
        assert!((vol / exact - 1.0).abs() < 0.01, "{vol} vs {exact}");
        // blunt ends: no voxel centre beyond x in [0, 10]
        let n: usize = v.labels.iter().filter(|&&l| l == 1).count();
        assert_eq!(n, v.counts[0]);
        for (idx, &l) in v.labels.iter().enumerate() {
            if l == 1 {
                let i = idx % v.dims[0];
                let x = v.affine[(0, 3)] + i as f64 * 0.05;
                assert!((-1e-9..=10.0 + 1e-9).contains(&x));
            }
        }
    }

    #[test]
    fn overlap_goes_to_nearer_worm_and_noise_is_seeded() {
        let a: Vec<P3> = (0..=4).map(|i| P3::new(i as f64, 0.0, 0.0)).collect();
        let b: Vec<P3> = (0..=4).map(|i| P3::new(i as f64, 0.6, 0.0)).collect();
        let t = Tangle::new(vec![Worm::new(0, a), Worm::new(1, b)], Some(0.5), "mm").unwrap();
        let o = VoxelizeOptions {
            voxel_size: [0.1; 3],
            ..Default::default()
        };
        let v = voxelize(&t, &o).unwrap();
        // Overlapping voxels are counted once, and split at the mid-plane y = 0.3.
        let nonzero = v.labels.iter().filter(|&&l| l > 0).count();
        assert_eq!(v.counts[0] + v.counts[1], nonzero);
        let at = |x: f64, y: f64, z: f64| {
            let idx = |a: usize, c: f64| ((c - v.affine[(a, 3)]) / 0.1).round() as usize;
            v.labels[idx(0, x) + v.dims[0] * (idx(1, y) + v.dims[1] * idx(2, z))]
        };
        assert_eq!(
            (at(2.0, 0.2, 0.0), at(2.0, 0.4, 0.0), at(2.0, 1.2, 0.0)),
            (1, 2, 0)
        );
        let row = v.dims[0] * v.dims[2];
        assert!(v.counts[0].abs_diff(v.counts[1]) <= row, "{:?}", v.counts);
        let noisy = |seed| {
            voxelize(
                &t,
                &VoxelizeOptions {
                    noise: 0.2,
                    seed,
                    ..o.clone()
                },
            )
            .unwrap()
            .labels
        };
        assert_eq!(noisy(3), noisy(3));
        assert_ne!(noisy(3), noisy(4));
    }

    #[test]
    fn segmentation_errors_are_seeded_and_of_the_asked_size() {
        let a: Vec<P3> = (0..=20)
            .map(|i| P3::new(i as f64 * 0.25, 0.0, 0.0))
            .collect();
        let t = Tangle::new(vec![Worm::new(0, a)], Some(0.5), "mm").unwrap();
        let base = VoxelizeOptions {
            voxel_size: [0.1; 3],
            ..Default::default()
        };
        let clean = voxelize(&t, &base).unwrap();
        let with = |o: VoxelizeOptions| voxelize(&t, &o).unwrap().labels;
        let fg = |l: &[u32]| l.iter().filter(|&&x| x > 0).count();
        // Roughness: about F of the boundary layer flipped, the same for the same seed.
        let r = with(VoxelizeOptions {
            roughness: 0.1,
            seed: 1,
            ..base.clone()
        });
        assert_eq!(
            r,
            with(VoxelizeOptions {
                roughness: 0.1,
                seed: 1,
                ..base.clone()
            })
        );
        assert_ne!(
            r,
            with(VoxelizeOptions {
                roughness: 0.1,
                seed: 2,
                ..base.clone()
            })
        );
        let flipped = r.iter().zip(&clean.labels).filter(|(a, b)| a != b).count();
        assert!(flipped > 0 && flipped < clean.counts[0] / 4, "{flipped}");
        // Holes only clear, speckle only sets, binary writes one value.
        let h = with(VoxelizeOptions {
            holes: 0.05,
            ..base.clone()
        });
        assert!(fg(&h) < clean.counts[0]);
        assert!(h.iter().zip(&clean.labels).all(|(a, b)| *a == 0 || a == b));
        let s = with(VoxelizeOptions {
            speckle: 1e-3,
            ..base.clone()
        });
        assert!(fg(&s) > clean.counts[0]);
        let b = voxelize(
            &t,
            &VoxelizeOptions {
                binary: true,
                ..base.clone()
            },
        )
        .unwrap();
        assert_eq!(b.counts, vec![clean.counts[0]]);
        // Blur then threshold at 1/2: a smooth tube keeps about its volume.
        let bl = with(VoxelizeOptions {
            blur: 1.0,
            ..base.clone()
        });
        let rel = fg(&bl) as f64 / clean.counts[0] as f64;
        assert!((0.85..1.1).contains(&rel), "{rel}");
        assert!(voxelize(
            &t,
            &VoxelizeOptions {
                roughness: 1.5,
                ..base
            }
        )
        .is_err());
    }

    #[test]
    fn oblique_axes_keep_the_tube_and_cuts_make_labels_and_gaps() {
        let pts: Vec<P3> = (0..=10).map(|i| P3::new(i as f64, 0.13, 0.07)).collect();
        let t = Tangle::new(vec![Worm::new(0, pts)], Some(0.5), "mm").unwrap();
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let axes = Matrix3::new(c, -s, 0.0, s, c, 0.3, 0.0, 0.0, 1.0);
        let v = voxelize(
            &t,
            &VoxelizeOptions {
                voxel_size: [0.05; 3],
                axes: Some(axes),
                ..Default::default()
            },
        )
        .unwrap();
        // The voxel volume is |det| of the affine's 3 x 3 block; the tube keeps the
        // cylinder's volume, and every voxel centre lies within h of the axis.
        let m: Matrix3<f64> = v.affine.fixed_view::<3, 3>(0, 0).into();
        let vol = v.counts[0] as f64 * m.determinant().abs();
        let exact = std::f64::consts::PI * 0.25 * 10.0;
        assert!((vol / exact - 1.0).abs() < 0.015, "{vol} vs {exact}");
        assert!((m.column(2).norm() - 0.05).abs() < 1e-12);
        let [nx, ny, _] = v.dims;
        for (idx, &l) in v.labels.iter().enumerate() {
            if l == 1 {
                let u = nalgebra::Vector4::new(
                    (idx % nx) as f64,
                    ((idx / nx) % ny) as f64,
                    (idx / (nx * ny)) as f64,
                    1.0,
                );
                let p = v.affine * u;
                let r = ((p.y - 0.13).powi(2) + (p.z - 0.07).powi(2)).sqrt();
                assert!(r <= 0.5 + 1e-9 && p.x >= -1e-9 && p.x <= 10.0 + 1e-9);
            }
        }
        // A cut to a new label, and a gap of 1 (length) within the label.
        let cut = |gap: f64, new_label: bool| {
            voxelize(
                &t,
                &VoxelizeOptions {
                    voxel_size: [0.05; 3],
                    cuts: vec![Cut {
                        worm: 0,
                        gap,
                        new_label,
                    }],
                    ..Default::default()
                },
            )
            .unwrap()
        };
        let whole = cut(0.0, false).counts;
        let split = cut(0.0, true).counts;
        assert_eq!(split.len(), 2);
        assert_eq!(split[0] + split[1], whole[0]);
        assert!(split[0].abs_diff(split[1]) * 50 < whole[0], "{split:?}");
        let gap = cut(1.0, false).counts;
        assert_eq!(gap.len(), 1);
        let removed = (whole[0] - gap[0]) as f64 * 0.05f64.powi(3);
        let want = std::f64::consts::PI * 0.25 * 1.0;
        assert!((removed / want - 1.0).abs() < 0.05, "{removed} vs {want}");
        assert!(voxelize(
            &t,
            &VoxelizeOptions {
                cuts: vec![Cut {
                    worm: 3,
                    gap: 0.0,
                    new_label: true
                }],
                ..Default::default()
            }
        )
        .is_err());
    }
}
