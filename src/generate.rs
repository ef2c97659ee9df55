//! Random tangles of persistent-walk worms packed in a box, for tests, benchmarks and
//! control experiments.
//!
//! What is generated:
//! - `n_worms` worms of centreline length `length`, each `n = round(L / 2h) + 1` points
//!   (at least 3) at equal spacing `b = L / (n - 1)`, i.e. about 2h as in the paper's rods.
//! - Tangents follow a discrete worm-like chain: each step direction is drawn from a
//!   von Mises-Fisher distribution around the previous one with the concentration kappa
//!   for which the mean cosine is `coth(kappa) - 1/kappa = exp(-b / P)`, so that in free
//!   space `<t_i . t_{i+k}> = exp(-k b / P)` for persistence length `P`.
//! - **Density** is the volume fraction of the worm tubes, `phi = N pi h^2 L / V`, and
//!   fixes the cubic box volume `V = side^3`. Every centreline point lies at least h
//!   from the box faces, so the tubes lie inside the box.
//! - **No interpenetration** beyond a tolerance `tol`, with `d_min = 2h (1 - tol)`:
//!   (1) the exact segment-segment distance between segments of different worms is at
//!   least `d_min`; (2) within a worm, segments that share no point are at least `d_min`
//!   apart; (3) points two apart along a worm are at least `d_min` apart (no hairpin
//!   sharper than the tube allows). [`check_no_overlap`] verifies exactly this by brute
//!   force.
//!
//! How: random sequential growth. Worms are placed one after another; each starts at a
//! uniform random point with a uniform random heading and grows point by point. A
//! candidate step is accepted when it stays in the box and its segment keeps `d_min` from
//! every segment found in a uniform cell grid (cell side `d_min + b`, indexed by segment
//! midpoints, so the 27 cells around a midpoint hold every segment that can come that
//! close). Work per step is therefore constant and 10 000 worms of 40 points take a few
//! seconds. When a step is blocked (a wall or another worm), the turning distribution
//! widens with each rejected try (kappa halves every 3 tries), so `P` is the free-space
//! persistence and crowding shortens it, as it would for real worms. A worm that stays
//! stuck backs up a few points; after a bounded number of back-ups it is abandoned and
//! started elsewhere; after `max_worm_attempts` abandoned starts the request is refused
//! as too dense, with a message saying so.
//!
//! The packing grid is this module's own dense array rather than the crate's
//! [`CellGrid`]: it is filled and emptied segment by segment while worms grow and back
//! up (insertions undone in LIFO order), which a grid built once from a fixed point set
//! cannot do. The finished tangle's clearances ([`closest_approach`], [`point_clearance`])
//! use [`CellGrid`] over segment midpoints.
//!
//! Determinism: worm k draws from its own stream `util::rng_for(seed, k)`, so one seed
//! gives one tangle, byte for byte.

use crate::error::{Error, Result};
use crate::geometry::distance::segment_segment_distance_sq;
use crate::geometry::grid::CellGrid;
use crate::tangle::{Tangle, Worm, P3};
use rand::Rng;

/// What to generate. Lengths are in `units`.
#[derive(Debug, Clone)]
pub struct GenerateParams {
    pub n_worms: usize,
    /// Centreline length L of every worm.
    pub length: f64,
    /// Worm (tube) radius h; point spacing is about 2h.
    pub worm_radius: f64,
    /// Volume fraction of worm tubes, `N pi h^2 L / V`, in (0, 0.9).
    pub volume_fraction: f64,
    /// Free-space tangent persistence length P (`f64::INFINITY` for straight rods).
    pub persistence_length: f64,
    /// Allowed interpenetration as a fraction of the tube diameter 2h, in [0, 1).
    pub tolerance: f64,
    pub seed: u64,
    /// Fresh starts allowed per worm before the request is refused as too dense.
    pub max_worm_attempts: usize,
    /// Length unit written into the tangle ("mm" by default).
    pub units: String,
    /// Show a progress bar on stderr (hidden anyway when stderr is not a terminal).
    pub progress: bool,
}

impl Default for GenerateParams {
    fn default() -> Self {
        GenerateParams {
            n_worms: 20,
            length: 25.0,
            worm_radius: 0.25,
            volume_fraction: 0.1,
            persistence_length: 5.0,
            tolerance: 0.05,
            seed: 1,
            max_worm_attempts: 60,
            units: "mm".into(),
            progress: false,
        }
    }
}

impl GenerateParams {
    /// Points per worm: `round(L / 2h) + 1`, at least 3.
    pub fn points_per_worm(&self) -> usize {
        ((self.length / (2.0 * self.worm_radius)).round() as usize + 1).max(3)
    }

    /// Point spacing `L / (n - 1)`.
    pub fn spacing(&self) -> f64 {
        self.length / (self.points_per_worm() - 1) as f64
    }

    /// Side of the cubic box giving the requested volume fraction.
    pub fn box_side(&self) -> f64 {
        let tubes =
            self.n_worms as f64 * std::f64::consts::PI * self.worm_radius.powi(2) * self.length;
        (tubes / self.volume_fraction).cbrt()
    }

    /// Minimum allowed centreline distance `2h (1 - tol)`.
    pub fn min_distance(&self) -> f64 {
        2.0 * self.worm_radius * (1.0 - self.tolerance)
    }

    fn check(&self) -> Result<()> {
        let bad = |what: &str, fix: &str| Err(Error::Invalid(format!("generate: {what} ({fix})")));
        if self.n_worms == 0 {
            return bad(
                "--worms (n_worms) must be at least 1",
                "ask for one or more worms",
            );
        }
        if !(self.worm_radius.is_finite() && self.worm_radius > 0.0) {
            return bad(
                &format!("worm radius {} is not positive", self.worm_radius),
                "give a worm radius H > 0 (--worm-radius, or worm_radius in the options)",
            );
        }
        if !(self.length.is_finite() && self.length >= 4.0 * self.worm_radius) {
            return bad(
                &format!(
                    "worm length {} is shorter than 4h = {}",
                    self.length,
                    4.0 * self.worm_radius
                ),
                "a worm needs at least 3 points at spacing 2h",
            );
        }
        if !(self.volume_fraction.is_finite() && self.volume_fraction > 0.0) {
            return bad(
                &format!("density {} is not positive", self.volume_fraction),
                "give the density as a volume fraction (--density, or volume_fraction), e.g. 0.1",
            );
        }
        if self.volume_fraction >= 0.9 {
            return bad(
                &format!(
                    "density {} is at or above the close packing of parallel tubes (pi/(2 sqrt 3) = 0.907)",
                    self.volume_fraction
                ),
                "random worms jam far below that; use a density (--density, or volume_fraction) of 0.3 or less",
            );
        }
        if self.persistence_length.is_nan() || self.persistence_length <= 0.0 {
            return bad(
                &format!(
                    "persistence length {} is not positive",
                    self.persistence_length
                ),
                "give a persistence length P > 0 (--persistence, or persistence_length), inf for straight rods",
            );
        }
        if !(0.0..1.0).contains(&self.tolerance) {
            return bad(
                &format!("tolerance {} is outside [0, 1)", self.tolerance),
                "tolerance is a fraction of the tube diameter, e.g. 0.05",
            );
        }
        if self.box_side() <= 2.0 * self.worm_radius + self.spacing() {
            return bad(
                &format!(
                    "box side {:.4} leaves no room for a segment",
                    self.box_side()
                ),
                "lower the density (--density, or volume_fraction) or add worms",
            );
        }
        Ok(())
    }
}

/// Concentration kappa of the von Mises-Fisher turn with mean cosine `m`
/// (the Langevin function `coth k - 1/k = m`), found by bisection on log kappa.
fn kappa_for_mean_cos(m: f64) -> f64 {
    if m <= 1e-9 {
        return 0.0;
    }
    if m >= 1.0 - 1e-9 {
        return 1e9;
    }
    let langevin = |k: f64| {
        if k < 1e-3 {
            k / 3.0 - k.powi(3) / 45.0
        } else {
            1.0 / k.tanh() - 1.0 / k
        }
    };
    let (mut lo, mut hi) = (-20.0f64, 25.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if langevin(mid.exp()) < m {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)).exp()
}

/// Unit vector drawn from the von Mises-Fisher distribution on the sphere around unit
/// `mu` with concentration `kappa` (exact inverse-CDF for the cosine, uniform azimuth).
fn sample_vmf<R: Rng>(rng: &mut R, mu: &P3, kappa: f64) -> P3 {
    let u: f64 = 1.0 - rng.gen::<f64>(); // (0, 1]
    let w = if kappa < 1e-8 {
        2.0 * u - 1.0
    } else {
        (1.0 + (u + (1.0 - u) * (-2.0 * kappa).exp()).ln() / kappa).clamp(-1.0, 1.0)
    };
    let phi = rng.gen::<f64>() * std::f64::consts::TAU;
    let s = (1.0 - w * w).max(0.0).sqrt();
    let (e1, e2) = orthonormal_pair(mu);
    (mu * w + (e1 * phi.cos() + e2 * phi.sin()) * s).normalize()
}

fn orthonormal_pair(n: &P3) -> (P3, P3) {
    let a = if n.x.abs() < 0.9 {
        P3::new(1.0, 0.0, 0.0)
    } else {
        P3::new(0.0, 1.0, 0.0)
    };
    let e1 = n.cross(&a).normalize();
    let e2 = n.cross(&e1);
    (e1, e2)
}

fn uniform_direction<R: Rng>(rng: &mut R) -> P3 {
    sample_vmf(rng, &P3::new(0.0, 0.0, 1.0), 0.0)
}

/// Uniform grid of segment ids keyed by segment midpoint.
struct Grid {
    cell: f64,
    dims: [usize; 3],
    cells: Vec<Vec<u32>>,
}

impl Grid {
    /// Cells at least `cell` wide, but no more than about 8 per segment to be placed, so
    /// a dilute request (a huge box) does not allocate a huge empty grid.
    fn new(side: f64, cell: f64, segments: usize) -> Grid {
        let cap = ((8 * segments).max(1000) as f64).cbrt().floor() as usize;
        let n = ((side / cell).floor() as usize).clamp(1, cap.max(1));
        let cell = side / n as f64;
        Grid {
            cell,
            dims: [n, n, n],
            cells: vec![Vec::new(); n * n * n],
        }
    }
    fn coord(&self, x: f64, k: usize) -> usize {
        ((x / self.cell).floor().max(0.0) as usize).min(self.dims[k] - 1)
    }
    fn index(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }
    fn cell_of(&self, p: &P3) -> [usize; 3] {
        [self.coord(p.x, 0), self.coord(p.y, 1), self.coord(p.z, 2)]
    }
    fn insert(&mut self, mid: &P3, id: u32) {
        let i = self.index(self.cell_of(mid));
        self.cells[i].push(id);
    }
    /// Remove the most recent insertion at `mid` (insertions are undone in LIFO order).
    fn pop(&mut self, mid: &P3, id: u32) {
        let i = self.index(self.cell_of(mid));
        let last = self.cells[i].pop();
        debug_assert_eq!(last, Some(id));
    }
}

/// All placed segments, with owner worm and index along it.
struct Segments {
    ends: Vec<[P3; 2]>,
    worm: Vec<u32>,
    seg: Vec<u32>,
}

struct Packer<'a> {
    p: &'a GenerateParams,
    side: f64,
    b: f64,
    dmin2: f64,
    reach2: f64,
    grid: Grid,
    segs: Segments,
}

impl Packer<'_> {
    fn inside(&self, q: &P3) -> bool {
        let lo = self.p.worm_radius;
        let hi = self.side - self.p.worm_radius;
        (lo..=hi).contains(&q.x) && (lo..=hi).contains(&q.y) && (lo..=hi).contains(&q.z)
    }

    /// Is segment [a, c] (index `s` along worm `w`; `s = usize::MAX` for a lone start
    /// point) at least d_min from every placed segment except its own neighbour?
    fn clear(&self, a: &P3, c: &P3, w: u32, s: usize) -> bool {
        let mid = (a + c) * 0.5;
        let cc = self.grid.cell_of(&mid);
        let lo = |k: usize| cc[k].saturating_sub(1);
        let hi = |k: usize| (cc[k] + 1).min(self.grid.dims[k] - 1);
        for z in lo(2)..=hi(2) {
            for y in lo(1)..=hi(1) {
                for x in lo(0)..=hi(0) {
                    for &id in &self.grid.cells[self.grid.index([x, y, z])] {
                        let id = id as usize;
                        if self.segs.worm[id] == w && s != usize::MAX {
                            let t = self.segs.seg[id] as usize;
                            if t + 1 >= s {
                                continue; // the adjacent segment shares a point
                            }
                        }
                        let [e0, e1] = &self.segs.ends[id];
                        let m2 = (e0 + e1) * 0.5;
                        if (m2 - mid).norm_squared() > self.reach2 {
                            continue;
                        }
                        if segment_segment_distance_sq(a, c, e0, e1) < self.dmin2 {
                            return false;
                        }
                    }
                }
            }
        }
        true
    }

    fn push_segment(&mut self, a: P3, c: P3, w: u32, s: usize) {
        let id = self.segs.ends.len() as u32;
        self.segs.ends.push([a, c]);
        self.segs.worm.push(w);
        self.segs.seg.push(s as u32);
        self.grid.insert(&((a + c) * 0.5), id);
    }

    fn pop_segment(&mut self) {
        let id = self.segs.ends.len() as u32 - 1;
        let [a, c] = self.segs.ends.pop().expect("segment to pop");
        self.segs.worm.pop();
        self.segs.seg.pop();
        self.grid.pop(&((a + c) * 0.5), id);
    }

    /// Grow worm `w` from its own random stream; on success its segments stay in the
    /// grid. Returns the points and the number of abandoned starts.
    fn grow(&mut self, w: usize, kappa: f64) -> Result<(Vec<P3>, usize)> {
        const TRIES_PER_STEP: usize = 24;
        let n = self.p.points_per_worm();
        let mut rng = crate::util::rng_for(self.p.seed, w as u64);
        let wid = w as u32;
        let lo = self.p.worm_radius;
        let span = self.side - 2.0 * lo;
        for attempt in 0..self.p.max_worm_attempts {
            // a start point clear of everything placed so far
            let mut start = None;
            for _ in 0..200 {
                let q = P3::new(
                    lo + span * rng.gen::<f64>(),
                    lo + span * rng.gen::<f64>(),
                    lo + span * rng.gen::<f64>(),
                );
                if self.clear(&q, &q, wid, usize::MAX) {
                    start = Some(q);
                    break;
                }
            }
            let Some(start) = start else { continue };
            let mut pts = vec![start];
            let mut dirs = vec![uniform_direction(&mut rng)];
            let mut backups = 0usize;
            let max_backups = 4 * n;
            while pts.len() < n {
                let i = pts.len();
                let prev = pts[i - 1];
                let heading = dirs[i - 1];
                let mut placed = false;
                for t in 0..TRIES_PER_STEP {
                    let k = if i == 1 {
                        0.0
                    } else {
                        kappa * 0.5f64.powf(t as f64 / 3.0)
                    };
                    let d = sample_vmf(&mut rng, &heading, k);
                    let q = prev + d * self.b;
                    if !self.inside(&q) {
                        continue;
                    }
                    if i >= 2 && (q - pts[i - 2]).norm_squared() < self.dmin2 {
                        continue;
                    }
                    if !self.clear(&prev, &q, wid, i - 1) {
                        continue;
                    }
                    self.push_segment(prev, q, wid, i - 1);
                    pts.push(q);
                    dirs.push(d);
                    placed = true;
                    break;
                }
                if !placed {
                    backups += 1;
                    if backups > max_backups {
                        break;
                    }
                    // back up a few points and grow again from there
                    let back = (1 + backups % 4).min(pts.len() - 1);
                    for _ in 0..back {
                        pts.pop();
                        dirs.pop();
                        self.pop_segment();
                    }
                }
            }
            if pts.len() == n {
                return Ok((pts, attempt));
            }
            for _ in 1..pts.len() {
                self.pop_segment();
            }
        }
        Err(Error::Invalid(format!(
            "generate: could not place worm {w} of {} without overlap after {} fresh starts \
             at volume fraction {} (box side {:.4} {}); the request is too dense for random \
             sequential packing (lower --density, raise --tolerance, or shorten --persistence)",
            self.p.n_worms,
            self.p.max_worm_attempts,
            self.p.volume_fraction,
            self.side,
            self.p.units
        )))
    }
}

/// Generate a random tangle as described in the module docs. The box is
/// `[0, side]^3` with `side` from [`GenerateParams::box_side`]; provenance records the
/// parameters, the box and the number of abandoned starts.
pub fn random_tangle(params: &GenerateParams) -> Result<Tangle> {
    params.check()?;
    let side = params.box_side();
    let b = params.spacing();
    let dmin = params.min_distance();
    let kappa = if params.persistence_length.is_infinite() {
        1e9
    } else {
        kappa_for_mean_cos((-b / params.persistence_length).exp())
    };
    let n = params.points_per_worm();
    let mut packer = Packer {
        p: params,
        side,
        b,
        dmin2: dmin * dmin,
        reach2: (dmin + b).powi(2),
        grid: Grid::new(side, dmin + b, params.n_worms * (n - 1)),
        segs: Segments {
            ends: Vec::with_capacity(params.n_worms * (n - 1)),
            worm: Vec::with_capacity(params.n_worms * (n - 1)),
            seg: Vec::with_capacity(params.n_worms * (n - 1)),
        },
    };
    let pb = if params.progress {
        crate::util::progress(params.n_worms as u64, "generating")
    } else {
        crate::util::Progress::hidden()
    };
    let mut worms = Vec::with_capacity(params.n_worms);
    let mut restarts = 0usize;
    for w in 0..params.n_worms {
        let (pts, r) = packer.grow(w, kappa)?;
        restarts += r;
        worms.push(Worm::new(w, pts));
        pb.inc(1);
    }
    pb.finish_and_clear();
    let mut t = Tangle::new(worms, Some(params.worm_radius), params.units.clone())?;
    let h = params.worm_radius;
    let closest = closest_approach(&t, 2.5 * h);
    let in_contact = closest.iter().filter(|d| d.is_some()).count();
    debug_assert!(closest.iter().flatten().all(|&d| d >= dmin * (1.0 - 1e-12)));
    let num = |x: f64| {
        if x.is_finite() {
            serde_json::json!(x)
        } else {
            serde_json::json!(x.to_string())
        }
    };
    t.provenance.insert(
        "generator".into(),
        serde_json::json!({
            "method": "random sequential growth of persistent (von Mises-Fisher) walks in a cubic box",
            "n_worms": params.n_worms,
            "length": params.length,
            "points_per_worm": n,
            "spacing": b,
            "worm_radius": params.worm_radius,
            "volume_fraction": params.volume_fraction,
            "volume_fraction_definition": "N pi h^2 L / box volume",
            "persistence_length": num(params.persistence_length),
            "tolerance": params.tolerance,
            "min_centreline_distance": dmin,
            "box": [[0.0, 0.0, 0.0], [side, side, side]],
            "seed": params.seed,
            "abandoned_starts": restarts,
            "worms_within_2.5h_of_another": in_contact,
        }),
    );
    Ok(t)
}

/// Segments of a tangle indexed by midpoint in the crate's [`CellGrid`], for neighbour
/// queries whose cost follows the number of near pairs rather than N^2.
struct SegmentHash<'a> {
    tangle: &'a Tangle,
    /// Midpoints of segments that can come within the cutoff of a query segment are
    /// within `reach` (cutoff plus the longest segment) of its midpoint.
    reach: f64,
    /// (worm, segment) of every grid point.
    ids: Vec<(u32, u32)>,
    grid: CellGrid,
}

impl<'a> SegmentHash<'a> {
    /// Grid that finds every segment within `cutoff` of a query segment.
    fn new(tangle: &'a Tangle, cutoff: f64) -> Self {
        let longest = tangle
            .worms()
            .iter()
            .flat_map(|w| w.points.windows(2).map(|s| (s[1] - s[0]).norm()))
            .fold(0.0, f64::max);
        let reach = (cutoff + longest).max(f64::MIN_POSITIVE);
        let mut mids = Vec::with_capacity(tangle.n_points());
        let mut ids = Vec::with_capacity(tangle.n_points());
        for (wi, w) in tangle.worms().iter().enumerate() {
            for (si, s) in w.points.windows(2).enumerate() {
                mids.push((s[0] + s[1]) * 0.5);
                ids.push((wi as u32, si as u32));
            }
        }
        SegmentHash {
            tangle,
            reach,
            ids,
            grid: CellGrid::new(&mids, reach),
        }
    }
    /// Squared distance from segment [a, b] to the nearest segment of a worm other than
    /// `skip`, if below `best2`.
    fn nearest_other(&self, a: &P3, b: &P3, skip: usize, mut best2: f64) -> Option<f64> {
        let mid = (a + b) * 0.5;
        let mut found = None;
        self.grid.for_each_within(&mid, self.reach, |k, _| {
            let (wj, sj) = self.ids[k];
            if wj as usize == skip {
                return;
            }
            let o = &self.tangle.worms()[wj as usize].points;
            let (p, q) = (&o[sj as usize], &o[sj as usize + 1]);
            let d = segment_segment_distance_sq(a, b, p, q);
            if d <= best2 {
                best2 = d;
                found = Some(d);
            }
        });
        found
    }
}

/// For each worm, the exact minimum centreline distance to any other worm, when some
/// other worm comes within `cutoff` (`None` otherwise).
pub fn closest_approach(tangle: &Tangle, cutoff: f64) -> Vec<Option<f64>> {
    let g = SegmentHash::new(tangle, cutoff);
    tangle
        .worms()
        .iter()
        .enumerate()
        .map(|(wi, w)| {
            let mut best: Option<f64> = None;
            for s in w.points.windows(2) {
                let b2 = best.unwrap_or(cutoff * cutoff);
                if let Some(d) = g.nearest_other(&s[0], &s[1], wi, b2) {
                    best = Some(d);
                }
            }
            best.map(f64::sqrt)
        })
        .collect()
}

/// For every centreline point, its exact distance to the nearest other worm's
/// centreline, when below `cutoff` (`None` otherwise); flattened in worm order.
pub fn point_clearance(tangle: &Tangle, cutoff: f64) -> Vec<Option<f64>> {
    let g = SegmentHash::new(tangle, cutoff);
    tangle
        .worms()
        .iter()
        .enumerate()
        .flat_map(|(wi, w)| {
            let g = &g;
            w.points
                .iter()
                .map(move |p| g.nearest_other(p, p, wi, cutoff * cutoff).map(f64::sqrt))
        })
        .collect()
}

/// The first violation of the no-interpenetration rule of the module docs, found by
/// brute force over all segment pairs (for tests and for checking other tools' output).
pub fn check_no_overlap(tangle: &Tangle, dmin: f64) -> Option<String> {
    let d2 = dmin * dmin;
    for (wi, a) in tangle.worms().iter().enumerate() {
        for (i, p) in a.points.windows(3).enumerate() {
            if (p[2] - p[0]).norm_squared() < d2 {
                return Some(format!(
                    "worm {wi}: points {i} and {} are {} apart",
                    i + 2,
                    (p[2] - p[0]).norm()
                ));
            }
        }
        for (wj, bw) in tangle.worms().iter().enumerate().skip(wi) {
            for (i, s) in a.points.windows(2).enumerate() {
                for (j, u) in bw.points.windows(2).enumerate() {
                    if wi == wj && j < i + 2 {
                        continue;
                    }
                    let d = segment_segment_distance_sq(&s[0], &s[1], &u[0], &u[1]);
                    if d < d2 {
                        return Some(format!(
                            "worm {wi} segment {i} and worm {wj} segment {j} are {} apart (< {dmin})",
                            d.sqrt()
                        ));
                    }
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(n: usize, phi: f64, seed: u64) -> GenerateParams {
        GenerateParams {
            n_worms: n,
            length: 10.0,
            worm_radius: 0.25,
            volume_fraction: phi,
            persistence_length: 3.0,
            seed,
            ..Default::default()
        }
    }

    #[test]
    fn kappa_gives_the_requested_mean_cosine() {
        for m in [0.01, 0.3, 0.8, 0.95, 0.999] {
            let k = kappa_for_mean_cos(m);
            let l = 1.0 / k.tanh() - 1.0 / k;
            assert!((l - m).abs() < 1e-9, "m {m}: kappa {k} gives {l}");
        }
        // sampled mean cosine matches too
        let mut rng = crate::util::rng_for(1, 0);
        let mu = P3::new(0.0, 0.6, 0.8);
        let k = kappa_for_mean_cos(0.8);
        let n = 20000;
        let mean: f64 = (0..n)
            .map(|_| sample_vmf(&mut rng, &mu, k).dot(&mu))
            .sum::<f64>()
            / n as f64;
        assert!((mean - 0.8).abs() < 0.01, "{mean}");
    }

    #[test]
    fn no_overlap_lengths_and_spacing() {
        for (phi, seed) in [(0.05, 1), (0.2, 2), (0.3, 3)] {
            let p = params(40, phi, seed);
            let t = random_tangle(&p).unwrap();
            assert_eq!(t.n_worms(), 40);
            let n = p.points_per_worm();
            assert_eq!(n, 21);
            let side = p.box_side();
            for w in t.worms() {
                assert_eq!(w.points.len(), n);
                assert!((w.length() - 10.0).abs() < 1e-9, "length {}", w.length());
                for s in w.points.windows(2) {
                    assert!(((s[1] - s[0]).norm() - 0.5).abs() < 1e-9);
                }
                for q in &w.points {
                    for c in [q.x, q.y, q.z] {
                        assert!((0.25 - 1e-12..=side - 0.25 + 1e-12).contains(&c));
                    }
                }
            }
            if let Some(v) = check_no_overlap(&t, p.min_distance()) {
                panic!("phi {phi}: {v}");
            }
            // and the achieved volume fraction is the requested one
            let vf = 40.0 * std::f64::consts::PI * 0.0625 * 10.0 / side.powi(3);
            assert!((vf - phi).abs() < 1e-12);
        }
    }

    #[test]
    fn dense_packing_has_near_contacts() {
        // at phi = 0.3 many segment pairs of different worms sit within 2.5 h
        let p = params(40, 0.3, 9);
        let t = random_tangle(&p).unwrap();
        let mut close = 0;
        for (i, a) in t.worms().iter().enumerate() {
            for bw in &t.worms()[i + 1..] {
                let near = a.points.windows(2).any(|s| {
                    bw.points.windows(2).any(|u| {
                        segment_segment_distance_sq(&s[0], &s[1], &u[0], &u[1])
                            < (2.5f64 * 0.25).powi(2)
                    })
                });
                close += near as usize;
            }
        }
        assert!(close > 20, "only {close} worm pairs in contact");
    }

    #[test]
    fn deterministic_for_a_seed_and_different_across_seeds() {
        let a = random_tangle(&params(15, 0.2, 42)).unwrap();
        let b = random_tangle(&params(15, 0.2, 42)).unwrap();
        let c = random_tangle(&params(15, 0.2, 43)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a.worms(), c.worms());
        let d = a.worms()[0].points[0] - c.worms()[0].points[0];
        assert!(d.norm() > 1e-6);
    }

    #[test]
    fn free_space_persistence_is_the_requested_one() {
        // dilute: the tangent correlation at lag k is exp(-k b / P)
        let mut p = params(300, 0.0005, 7);
        p.length = 20.0;
        p.persistence_length = 4.0;
        let t = random_tangle(&p).unwrap();
        let b = p.spacing();
        for lag in [1usize, 4, 8] {
            let mut sum = 0.0;
            let mut cnt = 0.0;
            for w in t.worms() {
                let tan: Vec<P3> = w
                    .points
                    .windows(2)
                    .map(|s| (s[1] - s[0]).normalize())
                    .collect();
                for i in 0..tan.len() - lag {
                    sum += tan[i].dot(&tan[i + lag]);
                    cnt += 1.0;
                }
            }
            let got = sum / cnt;
            let want = (-(lag as f64) * b / 4.0).exp();
            assert!((got - want).abs() < 0.03, "lag {lag}: {got} vs {want}");
        }
    }

    #[test]
    fn brute_force_checker_catches_each_kind_of_overlap() {
        let line = |y: f64, z: f64| {
            (0..5)
                .map(|i| P3::new(i as f64 * 0.5, y, z))
                .collect::<Vec<_>>()
        };
        let ok = Tangle::new(
            vec![Worm::new(0, line(0.0, 0.0)), Worm::new(1, line(0.5, 0.0))],
            Some(0.25),
            "mm",
        )
        .unwrap();
        assert_eq!(check_no_overlap(&ok, 0.5), None);
        // two worms crossing between their points: point distances are large, segments touch
        let cross = vec![
            P3::new(1.25, -1.5, 0.1),
            P3::new(1.25, -0.45, 0.1),
            P3::new(1.25, 0.45, 0.1),
            P3::new(1.25, 1.5, 0.1),
        ];
        let t = Tangle::new(
            vec![Worm::new(0, line(0.0, 0.0)), Worm::new(1, cross)],
            Some(0.25),
            "mm",
        )
        .unwrap();
        let v = check_no_overlap(&t, 0.45).unwrap();
        assert!(v.contains("and worm 1 segment 1 "), "{v}");
        let nearest_point = t.worms()[0]
            .points
            .iter()
            .flat_map(|p| t.worms()[1].points.iter().map(move |q| (p - q).norm()))
            .fold(f64::INFINITY, f64::min);
        assert!(nearest_point > 0.45, "{nearest_point}");
        // a hairpin: points two apart too close
        let pin = vec![
            P3::new(0.0, 0.0, 0.0),
            P3::new(0.5, 0.0, 0.0),
            P3::new(0.1, 0.1, 0.0),
            P3::new(0.1, 1.0, 0.0),
        ];
        let v = check_no_overlap(
            &Tangle::new(vec![Worm::new(0, pin)], Some(0.25), "mm").unwrap(),
            0.45,
        )
        .unwrap();
        assert!(v.contains("points 0 and 2"), "{v}");
        // a worm folding back onto itself (segments 0 and 3 overlap)
        let fold = vec![
            P3::new(0.0, 0.0, 0.0),
            P3::new(0.5, 0.0, 0.0),
            P3::new(0.5, 0.5, 0.0),
            P3::new(0.0, 0.5, 0.0),
            P3::new(0.2, 0.1, 0.0),
        ];
        let v = check_no_overlap(
            &Tangle::new(vec![Worm::new(0, fold)], Some(0.25), "mm").unwrap(),
            0.45,
        )
        .unwrap();
        assert!(v.contains("worm 0 segment 0 and worm 0 segment 3"), "{v}");
    }

    #[test]
    fn closest_approach_matches_brute_force() {
        let t = random_tangle(&params(30, 0.2, 4)).unwrap();
        let fast = closest_approach(&t, 1.5);
        let mut touching = 0;
        for (i, a) in t.worms().iter().enumerate() {
            let mut best = f64::INFINITY;
            for (j, b) in t.worms().iter().enumerate() {
                if i == j {
                    continue;
                }
                for s in a.points.windows(2) {
                    for u in b.points.windows(2) {
                        best = best
                            .min(segment_segment_distance_sq(&s[0], &s[1], &u[0], &u[1]).sqrt());
                    }
                }
            }
            match fast[i] {
                Some(d) => {
                    assert!((d - best).abs() < 1e-12, "worm {i}: {d} vs {best}");
                    touching += 1;
                }
                None => assert!(best > 1.5, "worm {i}: missed {best}"),
            }
        }
        assert!(touching > 20);
        // per-point clearance against brute force point-to-segment distances
        let clear = point_clearance(&t, 1.0);
        let mut k = 0;
        for (i, a) in t.worms().iter().enumerate() {
            for p in &a.points {
                let best = t
                    .worms()
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .flat_map(|(_, b)| b.points.windows(2))
                    .map(|u| segment_segment_distance_sq(p, p, &u[0], &u[1]).sqrt())
                    .fold(f64::INFINITY, f64::min);
                match clear[k] {
                    Some(d) => assert!((d - best).abs() < 1e-12),
                    None => assert!(best > 1.0),
                }
                k += 1;
            }
        }
    }

    #[test]
    fn impossible_requests_are_refused_clearly() {
        let e = random_tangle(&params(10, 0.95, 1)).unwrap_err().to_string();
        assert!(e.contains("close packing"), "{e}");
        let mut p = params(200, 0.7, 1);
        p.max_worm_attempts = 3;
        let e = random_tangle(&p).unwrap_err().to_string();
        assert!(e.contains("too dense") && e.contains("--density"), "{e}");
        let mut p = params(3, 0.1, 1);
        p.worm_radius = -1.0;
        assert!(random_tangle(&p).is_err());
    }
}
