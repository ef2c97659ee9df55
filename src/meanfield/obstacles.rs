//! Obstacle sets Lambda: square and triangular lattices of unit spacing, and amorphous
//! point sets such as the cross-section of a tangle (main text Fig. 4A).
//!
//! A trajectory only ever asks "which obstacles lie in this small box?", so a lattice
//! enumerates its points in the box from their indices and never holds a list, and a
//! point set answers from a uniform bucket grid of cell size about one spacing. Work per
//! query is proportional to the obstacles returned.
//!
//! All coordinates are in units of the obstacle spacing l. A tangle's cross-section is
//! rescaled by its mean nearest-neighbour distance, which is exactly l for both
//! lattices, unless an explicit spacing is given (e.g. the paper's ultrasound value
//! l = 3h).

use crate::error::{Error, Result};
use crate::tangle::Tangle;
use rand::Rng;
use std::f64::consts::PI;

/// Height of a triangular-lattice row, sqrt(3) / 2.
const TRI_ROW: f64 = 0.866_025_403_784_438_6;

/// floor(x) as an integer without a libm call (x well inside the i64 range).
#[inline]
fn ifloor(x: f64) -> i64 {
    let i = x as i64;
    i - ((x < i as f64) as i64)
}

/// ceil(x) as an integer without a libm call.
#[inline]
fn iceil(x: f64) -> i64 {
    let i = x as i64;
    i + ((x > i as f64) as i64)
}

/// Lattice types of the paper's phase diagrams (supplement Fig. S5A, B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Lattice {
    /// Points (i, j), spacing 1.
    Square,
    /// Points i (1, 0) + j (1/2, sqrt 3 / 2), spacing 1.
    Triangular,
}

impl std::str::FromStr for Lattice {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "square" => Ok(Lattice::Square),
            "triangular" | "triangle" | "hexagonal" => Ok(Lattice::Triangular),
            _ => Err(format!("unknown lattice '{s}': use square or triangular")),
        }
    }
}

impl Lattice {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Lattice::Square => "square",
            Lattice::Triangular => "triangular",
        }
    }
}

/// Where an obstacle set came from, as `phase.json`'s settings and `tangling-index`'s
/// output record it: a lattice by name, or a tangle's cross-section with the file, the
/// plane, the spacing l it was scaled by and how many points it has.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObstacleSource {
    /// `square`, `triangular`, or `amorphous` for a cross-section.
    pub lattice: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obstacles_file: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plane_z: Option<f64>,
    /// Spacing l in the tangle's units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing: Option<f64>,
    /// `given`, or `mean nearest neighbour` of the crossing points.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing_from: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n_obstacles: Option<usize>,
}

impl ObstacleSource {
    /// A lattice of unit spacing.
    pub fn lattice(l: Lattice) -> Self {
        ObstacleSource {
            lattice: l.name().into(),
            obstacles_file: None,
            plane_z: None,
            spacing: None,
            spacing_from: None,
            n_obstacles: None,
        }
    }

    /// The crossings of `file`'s worms with the plane z = `plane_z`, scaled by the
    /// spacing `l` (given, or else their mean nearest-neighbour distance).
    pub fn section(
        file: &std::path::Path,
        plane_z: f64,
        spacing: Spacing,
        l: f64,
        n: usize,
    ) -> Self {
        ObstacleSource {
            lattice: "amorphous".into(),
            obstacles_file: Some(file.display().to_string()),
            plane_z: Some(plane_z),
            spacing: Some(l),
            spacing_from: Some(
                match spacing {
                    Spacing::Fixed(_) => "given",
                    Spacing::MeanNearest => "mean nearest neighbour",
                }
                .into(),
            ),
            n_obstacles: Some(n),
        }
    }
}

/// The points of a unit-spacing lattice in the closed box b, enumerated from their
/// indices.
#[inline]
fn lattice_in_box<F: FnMut(u64, [f64; 2])>(lat: Lattice, b: [f64; 4], mut f: F) {
    let key = |i: i64, j: i64| ((i as i32 as u32 as u64) << 32) | (j as i32 as u32 as u64);
    match lat {
        Lattice::Square => {
            let (i0, i1) = (iceil(b[0]), ifloor(b[1]));
            let (j0, j1) = (iceil(b[2]), ifloor(b[3]));
            for j in j0..=j1 {
                for i in i0..=i1 {
                    f(key(i, j), [i as f64, j as f64]);
                }
            }
        }
        Lattice::Triangular => {
            let (j0, j1) = (iceil(b[2] / TRI_ROW), ifloor(b[3] / TRI_ROW));
            for j in j0..=j1 {
                let shift = 0.5 * j as f64;
                let (i0, i1) = (iceil(b[0] - shift), ifloor(b[1] - shift));
                for i in i0..=i1 {
                    f(key(i, j), [i as f64 + shift, j as f64 * TRI_ROW]);
                }
            }
        }
    }
}

/// An amorphous obstacle set with a bucket grid for box queries.
#[derive(Debug, Clone)]
pub struct PointSet {
    points: Vec<[f64; 2]>,
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    /// CSR layout: bucket b holds `items[start[b]..start[b + 1]]`.
    start: Vec<u32>,
    items: Vec<u32>,
    bbox: [f64; 4],
}

impl PointSet {
    /// Index `points` (at least one, all finite) in buckets of side `cell`.
    pub(crate) fn new(points: Vec<[f64; 2]>, cell: f64) -> Result<PointSet> {
        if points.is_empty() {
            return Err(Error::Invalid(
                "an obstacle set needs at least one point".into(),
            ));
        }
        if points
            .iter()
            .any(|p| !p[0].is_finite() || !p[1].is_finite())
        {
            return Err(Error::Numerical(
                "obstacle coordinates must be finite".into(),
            ));
        }
        let bbox = super::winding::bounds(&points);
        let cell = if cell > 0.0 && cell.is_finite() {
            cell
        } else {
            1.0
        };
        // At most a few buckets per point, however far apart outliers lie.
        let (w, h) = (bbox[1] - bbox[0], bbox[3] - bbox[2]);
        let cap = 4.0 * points.len() as f64 + 16.0;
        let cell = cell.max((w * h / cap).sqrt()).max(w.max(h) / cap);
        let nx = (((bbox[1] - bbox[0]) / cell) as usize + 1).min(1 << 14);
        let ny = (((bbox[3] - bbox[2]) / cell) as usize + 1).min(1 << 14);
        let cell = cell
            .max((bbox[1] - bbox[0]) / nx as f64)
            .max((bbox[3] - bbox[2]) / ny as f64);
        let origin = [bbox[0], bbox[2]];
        let bucket = |p: &[f64; 2]| {
            let ix = (((p[0] - origin[0]) / cell) as usize).min(nx - 1);
            let iy = (((p[1] - origin[1]) / cell) as usize).min(ny - 1);
            iy * nx + ix
        };
        let mut count = vec![0u32; nx * ny + 1];
        for p in &points {
            count[bucket(p) + 1] += 1;
        }
        for b in 0..nx * ny {
            count[b + 1] += count[b];
        }
        let start = count.clone();
        let mut fill = count;
        let mut items = vec![0u32; points.len()];
        for (k, p) in points.iter().enumerate() {
            let b = bucket(p);
            items[fill[b] as usize] = k as u32;
            fill[b] += 1;
        }
        Ok(PointSet {
            points,
            origin,
            cell,
            nx,
            ny,
            start,
            items,
            bbox,
        })
    }

    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// [xmin, xmax, ymin, ymax] of the points.
    pub(crate) fn bbox(&self) -> [f64; 4] {
        self.bbox
    }

    fn for_each_in_box<F: FnMut(u64, [f64; 2])>(&self, b: [f64; 4], mut f: F) {
        if b[1] < self.bbox[0] || b[0] > self.bbox[1] || b[3] < self.bbox[2] || b[2] > self.bbox[3]
        {
            return;
        }
        let ix = |x: f64| (((x - self.origin[0]) / self.cell).max(0.0) as usize).min(self.nx - 1);
        let iy = |y: f64| (((y - self.origin[1]) / self.cell).max(0.0) as usize).min(self.ny - 1);
        for by in iy(b[2])..=iy(b[3]) {
            for bx in ix(b[0])..=ix(b[1]) {
                let k = by * self.nx + bx;
                for &it in &self.items[self.start[k] as usize..self.start[k + 1] as usize] {
                    let p = self.points[it as usize];
                    if p[0] >= b[0] && p[0] <= b[1] && p[1] >= b[2] && p[1] <= b[3] {
                        f(it as u64, p);
                    }
                }
            }
        }
    }

    /// Distance from point `k` to its nearest other point (infinite if alone).
    fn nearest_distance(&self, k: usize) -> f64 {
        let p = self.points[k];
        let mut best = f64::INFINITY;
        let mut reach = self.cell;
        loop {
            self.for_each_in_box(
                [p[0] - reach, p[0] + reach, p[1] - reach, p[1] + reach],
                |j, q| {
                    if j as usize != k {
                        best = best.min(((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt());
                    }
                },
            );
            // Everything within `reach` has been seen.
            if best <= reach || reach > 2.0 * (self.nx.max(self.ny) as f64 + 1.0) * self.cell {
                return best;
            }
            reach *= 2.0;
        }
    }

    /// Mean nearest-neighbour distance (needs at least two points).
    pub(crate) fn mean_nearest_distance(&self) -> Option<f64> {
        if self.points.len() < 2 {
            return None;
        }
        let s: f64 = (0..self.points.len())
            .map(|k| self.nearest_distance(k))
            .sum();
        Some(s / self.points.len() as f64)
    }
}

/// The obstacle set a trajectory winds around.
#[derive(Debug, Clone)]
pub enum Obstacles {
    /// A lattice of spacing 1.
    Lattice(Lattice),
    /// A lattice of another spacing (e.g. a triangular lattice with the square
    /// lattice's density, spacing sqrt(2 / sqrt 3)).
    Scaled(Lattice, f64),
    Points(PointSet),
}

impl Obstacles {
    /// Call `f(key, position)` for every obstacle in the closed box
    /// [xmin, xmax] x [ymin, ymax]; `key` identifies the obstacle uniquely.
    #[inline]
    pub(crate) fn for_each_in_box<F: FnMut(u64, [f64; 2])>(&self, b: [f64; 4], mut f: F) {
        match self {
            Obstacles::Lattice(lat) => lattice_in_box(*lat, b, f),
            Obstacles::Scaled(lat, a) => {
                let inv = 1.0 / a;
                lattice_in_box(
                    *lat,
                    [b[0] * inv, b[1] * inv, b[2] * inv, b[3] * inv],
                    |k, p| f(k, [p[0] * a, p[1] * a]),
                )
            }
            Obstacles::Points(ps) => ps.for_each_in_box(b, f),
        }
    }

    /// A random start: uniform in a unit cell of a lattice (the square, or the
    /// rhombus spanned by the two lattice vectors), uniform in the bounding box of a
    /// point set.
    pub(crate) fn sample_start<R: Rng + ?Sized>(&self, rng: &mut R) -> [f64; 2] {
        match self {
            Obstacles::Lattice(Lattice::Square) => [rng.gen::<f64>(), rng.gen::<f64>()],
            Obstacles::Lattice(Lattice::Triangular) => {
                let (u, v) = (rng.gen::<f64>(), rng.gen::<f64>());
                [u + 0.5 * v, v * TRI_ROW]
            }
            Obstacles::Scaled(lat, a) => {
                let p = Obstacles::Lattice(*lat).sample_start(rng);
                [p[0] * a, p[1] * a]
            }
            Obstacles::Points(ps) => {
                let b = ps.bbox;
                [rng.gen_range(b[0]..=b[1]), rng.gen_range(b[2]..=b[3])]
            }
        }
    }

    /// Short description for results files.
    pub fn describe(&self) -> String {
        match self {
            Obstacles::Lattice(l) => l.name().to_string(),
            Obstacles::Scaled(l, a) => format!("{} (spacing {a})", l.name()),
            Obstacles::Points(ps) => format!("points ({})", ps.points.len()),
        }
    }
}

/// Uniform random heading in [0, 2 pi).
pub(crate) fn sample_heading<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    rng.gen::<f64>() * 2.0 * PI
}

/// Points where worm centrelines cross the plane z = `z` (x, y), one per crossing
/// segment, by linear interpolation along the segment. A segment counts when its
/// ends lie on opposite sides, with an end exactly on the plane counted once
/// (half-open rule), so a worm touching the plane at a vertex is not doubled.
pub fn plane_section(tangle: &Tangle, z: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    for w in tangle.worms() {
        for s in w.points.windows(2) {
            let (a, b) = (s[0], s[1]);
            let (da, db) = (a.z - z, b.z - z);
            if (da < 0.0) != (db < 0.0) {
                let t = da / (da - db);
                out.push([a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)]);
            }
        }
    }
    out
}

/// How a tangle's cross-section is scaled to obstacle-spacing units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Spacing {
    /// l = the mean nearest-neighbour distance of the section points.
    MeanNearest,
    /// l given in the tangle's units.
    Fixed(f64),
}

impl Spacing {
    /// Refuse a given spacing that cannot scale the section (zero, negative, not a
    /// number) before the tangle is read.
    pub fn check(self) -> Result<()> {
        match self {
            Spacing::Fixed(l) if !(l.is_finite() && l > 0.0) => Err(Error::Invalid(format!(
                "--spacing (spacing) must be a positive length, got {l}"
            ))),
            _ => Ok(()),
        }
    }
}

/// The obstacles of a tangle's cross-section at z = `z` together with the record of
/// where they came from (file, plane, spacing and its origin, count), as
/// `tangling-index` and `phase-diagram` report them; `path` names the file in errors
/// and in the record.
pub fn section_obstacle_set(
    tangle: &Tangle,
    path: &std::path::Path,
    z: f64,
    spacing: Spacing,
) -> Result<(Obstacles, ObstacleSource)> {
    spacing.check()?;
    let (ps, l) = section_obstacles(tangle, path, z, spacing)?;
    let source = ObstacleSource::section(path, z, spacing, l, ps.points().len());
    Ok((Obstacles::Points(ps), source))
}

/// The amorphous obstacle set of a tangle's cross-section at z = `z`, rescaled so the
/// spacing is 1. Returns the set and the spacing l used (tangle units).
pub fn section_obstacles(
    tangle: &Tangle,
    path: &std::path::Path,
    z: f64,
    spacing: Spacing,
) -> Result<(PointSet, f64)> {
    let pts = plane_section(tangle, z);
    let (zmin, zmax) = tangle
        .worms()
        .iter()
        .flat_map(|w| w.points.iter().map(|p| p.z))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if pts.len() < 2 {
        return Err(Error::bad_input(
            path,
            format!("plane z = {z}"),
            format!("only {} worm crossing(s) of the plane", pts.len()),
            format!("choose a plane within the tangle, z between {zmin:.3} and {zmax:.3}"),
        ));
    }
    let raw = PointSet::new(pts.clone(), 1.0)?;
    let l = match spacing {
        Spacing::Fixed(l) => l,
        Spacing::MeanNearest => {
            let b = raw.bbox();
            let cell = ((b[1] - b[0]) * (b[3] - b[2]) / pts.len() as f64).sqrt();
            let grid = PointSet::new(pts.clone(), cell)?;
            grid.mean_nearest_distance().unwrap_or(f64::NAN)
        }
    };
    if !(l.is_finite() && l > 0.0) {
        return Err(Error::bad_input(
            path,
            format!("plane z = {z}"),
            "the crossing points coincide, so their spacing is zero",
            "choose another plane or pass an explicit spacing",
        ));
    }
    let scaled: Vec<[f64; 2]> = pts.iter().map(|p| [p[0] / l, p[1] / l]).collect();
    Ok((PointSet::new(scaled, 1.0)?, l))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tangle::{Worm, P3};

    #[test]
    fn integer_floor_and_ceil() {
        for &x in &[-2.5, -2.0, -0.1, 0.0, 0.3, 1.0, 7.9, -1e9 - 0.5] {
            assert_eq!(ifloor(x), x.floor() as i64, "{x}");
            assert_eq!(iceil(x), x.ceil() as i64, "{x}");
        }
    }

    #[test]
    fn lattice_box_queries_match_brute_force() {
        for lat in [Lattice::Square, Lattice::Triangular] {
            let obs = Obstacles::Lattice(lat);
            let all: Vec<[f64; 2]> = {
                let mut v = Vec::new();
                obs.for_each_in_box([-20.0, 20.0, -20.0, 20.0], |_, p| v.push(p));
                v
            };
            let b = [-1.3, 2.7, 0.2, 3.9];
            let mut got = Vec::new();
            obs.for_each_in_box(b, |k, p| got.push((k, p)));
            let want = all
                .iter()
                .filter(|p| p[0] >= b[0] && p[0] <= b[1] && p[1] >= b[2] && p[1] <= b[3])
                .count();
            assert_eq!(got.len(), want, "{lat:?}");
            let mut keys: Vec<u64> = got.iter().map(|g| g.0).collect();
            keys.sort();
            keys.dedup();
            assert_eq!(keys.len(), got.len());
            // A scaled lattice is the unit lattice with every coordinate scaled.
            let scaled = Obstacles::Scaled(lat, 1.7);
            let mut sc = Vec::new();
            scaled.for_each_in_box([-1.3 * 1.7, 2.7 * 1.7, 0.2 * 1.7, 3.9 * 1.7], |k, p| {
                sc.push((k, p))
            });
            assert_eq!(sc.len(), got.len());
            for ((k1, p1), (k2, p2)) in sc.iter().zip(&got) {
                assert_eq!(k1, k2);
                assert!((p1[0] - 1.7 * p2[0]).abs() < 1e-12 && (p1[1] - 1.7 * p2[1]).abs() < 1e-12);
            }
            // Every lattice point has its nearest neighbours at distance exactly 1.
            let ps = PointSet::new(all.clone(), 1.0).unwrap();
            let interior: Vec<usize> = (0..all.len())
                .filter(|&k| all[k][0].abs() < 15.0 && all[k][1].abs() < 15.0)
                .collect();
            for k in interior {
                assert!((ps.nearest_distance(k) - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn far_outliers_do_not_blow_up_the_grid() {
        let ps = PointSet::new(vec![[0.0, 0.0], [0.5, 0.0], [1e7, 1e7]], 1.0).unwrap();
        assert!(ps.start.len() < 100, "{} buckets", ps.start.len());
        assert!((ps.nearest_distance(0) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn point_set_box_query_matches_brute_force() {
        use rand::Rng;
        let mut rng = crate::util::rng_for(1, 2);
        let pts: Vec<[f64; 2]> = (0..500)
            .map(|_| [rng.gen_range(-7.0..9.0), rng.gen_range(0.0..4.0)])
            .collect();
        let ps = Obstacles::Points(PointSet::new(pts.clone(), 0.7).unwrap());
        for _ in 0..100 {
            let x = rng.gen_range(-9.0..10.0);
            let y = rng.gen_range(-1.0..5.0);
            let b = [
                x,
                x + rng.gen_range(0.0..3.0),
                y,
                y + rng.gen_range(0.0..2.0),
            ];
            let mut got = 0;
            ps.for_each_in_box(b, |_, _| got += 1);
            let want = pts
                .iter()
                .filter(|p| p[0] >= b[0] && p[0] <= b[1] && p[1] >= b[2] && p[1] <= b[3])
                .count();
            assert_eq!(got, want);
        }
    }

    #[test]
    fn plane_section_finds_each_crossing_once() {
        // A vertical worm crosses z = 1 once; a helix of 3 turns about the z axis
        // tilted so it crosses z = 0.5 exactly at a vertex is counted once.
        let w0 = Worm {
            id: 0,
            label: None,
            points: (0..5).map(|k| P3::new(2.0, 3.0, k as f64 * 0.5)).collect(),
            cut_ends: Default::default(),
        };
        let w1 = Worm {
            id: 1,
            label: None,
            // Straight, so the middle point (needed for a valid worm) moves nothing.
            points: vec![
                P3::new(0.0, 0.0, 0.0),
                P3::new(0.5, 0.0, 1.0),
                P3::new(1.0, 0.0, 2.0),
            ],
            cut_ends: Default::default(),
        };
        let t = Tangle::new(vec![w0, w1], Some(0.1), "mm").unwrap();
        let s = plane_section(&t, 1.0);
        assert_eq!(s.len(), 2, "{s:?}");
        assert!((s[0][0] - 2.0).abs() < 1e-12 && (s[0][1] - 3.0).abs() < 1e-12);
        assert!((s[1][0] - 0.5).abs() < 1e-12);
        assert_eq!(plane_section(&t, 5.0).len(), 0);
    }

    #[test]
    fn section_obstacle_set_records_its_source() {
        // Three vertical worms on a right triangle with legs 3 and 4 (mm): the mean
        // nearest-neighbour distance is (3 + 3 + 4) / 3.
        let worm = |id: usize, x: f64, y: f64| Worm {
            id,
            label: None,
            points: (0..5).map(|k| P3::new(x, y, k as f64 * 0.5)).collect(),
            cut_ends: Default::default(),
        };
        let t = Tangle::new(
            vec![worm(0, 0.0, 0.0), worm(1, 3.0, 0.0), worm(2, 0.0, 4.0)],
            Some(0.1),
            "mm",
        )
        .unwrap();
        let path = std::path::Path::new("t.json");
        let (o, src) = section_obstacle_set(&t, path, 1.0, Spacing::MeanNearest).unwrap();
        let l = 10.0 / 3.0;
        assert!((src.spacing.unwrap() - l).abs() < 1e-12, "{src:?}");
        assert_eq!(src.n_obstacles, Some(3));
        assert_eq!(src.plane_z, Some(1.0));
        assert_eq!(src.lattice, "amorphous");
        assert_eq!(src.spacing_from.as_deref(), Some("mean nearest neighbour"));
        let Obstacles::Points(ps) = o else {
            panic!("a section gives points")
        };
        // Scaled to unit spacing: the leg of 4 mm becomes 4 / l.
        assert!(ps.points().iter().any(|p| (p[1] - 4.0 / l).abs() < 1e-12));
        let (_, src) = section_obstacle_set(&t, path, 1.0, Spacing::Fixed(2.0)).unwrap();
        assert_eq!(src.spacing, Some(2.0));
        assert_eq!(src.spacing_from.as_deref(), Some("given"));
        let e = section_obstacle_set(&t, path, 1.0, Spacing::Fixed(-1.0)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "--spacing (spacing) must be a positive length, got -1"
        );
    }
}
