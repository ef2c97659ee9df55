//! Building a simulation from a tangle: resampling, rescaling, lifting, container,
//! head ends and the removal of initial overlaps.
//!
//! - Resampling: each worm is re-cut at equal arc-length steps as close as possible
//!   to `spacing` h (2h, the authors' advice), so rest lengths are uniform and the
//!   contact radii (h_eff = 1.25 h between link midpoints) fit the discretisation.
//! - Rescaling: coordinates are multiplied by h_params / h_tangle so the worms are as
//!   thick relative to their length and spacing as in the source; the container radius
//!   scales with them. `rescale = false` keeps coordinates as they are.
//!   The authors' `.mat` files carry no radius; in their simulation units (`units =
//!   "sim"`) h = 0.3 is assumed, otherwise the radius must be given.
//! - Floor: if any point sits lower than 1.05 h the whole tangle is lifted.
//! - Container: explicit `wall_radius`, else the file's `diskR` (rescaled), else a
//!   cylinder about the tangle's xy centroid with room for half a worm length around
//!   the outermost point (the tangle is re-centred on the axis); `wall = none` drops it.
//! - Overlaps: reconstructed tangles often interpenetrate (p close to 1 gives forces a
//!   step cannot absorb). A position-based relaxation pushes overlapping link
//!   midpoints and vertices apart to p <= `p_tol` while restoring link lengths, before
//!   the dynamics starts. Rest lengths are the relaxed ones (worms are stress-free
//!   straight rods, any curvature of the start costs bending energy as it should).

use super::activity::assign_heads;
use super::contact::{laws, ContactList, RodTopology};
use super::params::{Params, WallMode};
use super::rod::RodSystem;
use crate::error::{Error, Result};
use crate::tangle::{Tangle, Worm, P3};
use crate::util::rng_for;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// What seeding did, for the run record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedReport {
    pub source_worm_radius: f64,
    pub scale: f64,
    pub points_in: usize,
    pub points_out: usize,
    pub lift: f64,
    pub shift_xy: [f64; 2],
    /// "params", "file diskR", "fitted" or "none".
    pub wall_source: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_radius: Option<f64>,
    pub max_overlap_before: f64,
    pub max_overlap_after: f64,
    pub relax_iterations: usize,
}

/// Options of [`from_tangle`].
#[derive(Debug, Clone)]
pub struct SeedOptions {
    pub rescale: bool,
    /// Largest overlap p allowed at the start.
    pub p_tol: f64,
    pub max_relax_iterations: usize,
}

impl Default for SeedOptions {
    fn default() -> Self {
        SeedOptions {
            rescale: true,
            p_tol: 0.05,
            max_relax_iterations: 2000,
        }
    }
}

/// Largest overlap p over all link-link and vertex-vertex pairs.
pub(crate) fn max_overlap(
    sys: &RodSystem,
    topo: &RodTopology,
    list: &ContactList,
    p: &Params,
) -> f64 {
    let (ll, vv) = laws(p);
    let mut m: f64 = 0.0;
    for &(i, j) in &list.links {
        let d = topo.link_pair(sys, i, j).2.norm();
        m = m.max(1.0 - d / ll.reach);
    }
    for &(a, b) in &list.verts {
        let d = (sys.x[a as usize] - sys.x[b as usize]).norm();
        m = m.max(1.0 - d / vv.reach);
    }
    m.max(0.0)
}

/// Position-based removal of overlaps; returns (iterations, final max overlap).
pub(crate) fn relax_overlaps(
    sys: &mut RodSystem,
    p: &Params,
    p_tol: f64,
    max_iter: usize,
) -> (usize, f64) {
    let topo = RodTopology::new(sys);
    let mut list = ContactList::default();
    let (ll, vv) = laws(p);
    let mut q = p.clone();
    q.skin = p.skin.max(0.5);
    let mut corr = vec![P3::zeros(); sys.n_vertices()];
    let mut it = 0;
    loop {
        if list.needs_rebuild(sys, 0.0) {
            list.build(sys, &topo, &q);
        }
        let m = max_overlap(sys, &topo, &list, p);
        if m <= p_tol || it >= max_iter {
            return (it, m);
        }
        it += 1;
        corr.iter_mut().for_each(|c| *c = P3::zeros());
        // Aim a little beyond the tolerance so the loop ends.
        let tl = ll.reach * (1.0 - 0.5 * p_tol);
        let tv = vv.reach * (1.0 - 0.5 * p_tol);
        for &(i, j) in &list.links {
            let (a, c, r) = topo.link_pair(sys, i, j);
            let d = r.norm();
            if d < tl {
                let n = if d > 1e-9 { r / d } else { P3::z() };
                let g = n * (0.25 * (tl - d));
                corr[a] += g;
                corr[a + 1] += g;
                corr[c] -= g;
                corr[c + 1] -= g;
            }
        }
        for &(a, b) in &list.verts {
            let (a, b) = (a as usize, b as usize);
            let r = sys.x[a] - sys.x[b];
            let d = r.norm();
            if d < tv {
                let n = if d > 1e-9 { r / d } else { P3::z() };
                let g = n * (0.25 * (tv - d));
                corr[a] += g;
                corr[b] -= g;
            }
        }
        let cap = 0.1 * p.h;
        for (x, c) in sys.x.iter_mut().zip(&corr) {
            let n = c.norm();
            *x += if n > cap { c * (cap / n) } else { *c };
        }
        // Restore link lengths (a few Gauss-Seidel sweeps) and the boundaries.
        for _ in 0..4 {
            for rod in &sys.rods {
                for k in 0..rod.n - 1 {
                    let (i, e) = (rod.v0 + k, rod.e0 + k);
                    let d = sys.x[i + 1] - sys.x[i];
                    let l = d.norm();
                    let fix = d * (0.5 * (l - sys.rest_len[e]) / l);
                    sys.x[i] += fix;
                    sys.x[i + 1] -= fix;
                }
            }
        }
        for x in sys.x.iter_mut() {
            if p.floor && x.z < p.h {
                x.z = p.h;
            }
            if let Some(r) = p.wall_radius {
                let rho = x.x.hypot(x.y);
                if rho > r - p.h {
                    x.x *= (r - p.h) / rho;
                    x.y *= (r - p.h) / rho;
                }
            }
        }
    }
}

/// Units of a run's coordinates: rescaled ones are in the preset's (mm for `paper`,
/// the authors' simulation units otherwise), unscaled ones keep the input's.
pub fn output_units(tangle: &Tangle, rep: &SeedReport, params: &Params) -> String {
    if rep.scale == 1.0 {
        tangle.units().to_string()
    } else if params.preset == "paper" {
        crate::Units::Mm.to_string()
    } else {
        crate::Units::Sim.to_string()
    }
}

/// Build the rod system a tangle describes. Returns the system, the parameters with
/// the container radius filled in, and what was done.
pub fn from_tangle(
    tangle: &Tangle,
    params: &Params,
    opts: &SeedOptions,
) -> Result<(RodSystem, Params, SeedReport)> {
    params.check()?;
    let src_h = match tangle.worm_radius() {
        Some(h) => h,
        None => match tangle.units().implied_worm_radius() {
            Some(h) => h,
            None => {
                return Err(Error::Invalid(format!(
                    "the tangle (units {}) has no worm radius: give it (--worm-radius H, or worm_radius= when reading it in Python) so it can be rescaled to the simulation's h, or keep its coordinates (--no-rescale, or rescale=False)",
                    tangle.units()
                )))
            }
        },
    };
    if !opts.rescale && (src_h - params.h).abs() > 1e-9 * params.h.max(src_h) {
        // Keeping the coordinates but swapping the radius would silently turn touching
        // worms into overlapping (or separated) ones and "relax" the difference away.
        return Err(Error::Invalid(format!(
            "--no-rescale (rescale=False in Python) keeps the tangle's coordinates, but its worm radius h = {src_h} ({}) differs from the simulation's h = {} (preset '{}'): drop it to rescale the tangle to h = {}, set h = {src_h} in the parameters (a --params file, or params= in Python) to simulate at the tangle's radius, or give the right worm radius (--worm-radius, or worm_radius=) if the file's is wrong",
            tangle.units(), params.h, params.preset, params.h
        )));
    }
    let scale = if opts.rescale { params.h / src_h } else { 1.0 };
    let mut worms: Vec<(usize, Vec<P3>)> = Vec::with_capacity(tangle.n_worms());
    for w in tangle.worms() {
        let pts: Vec<P3> = w.points.iter().map(|p| p * scale).collect();
        let len: f64 = pts.windows(2).map(|s| (s[1] - s[0]).norm()).sum();
        let n_seg = ((len / (params.spacing * params.h)).round() as usize).max(2);
        worms.push((
            w.id,
            crate::geometry::curve::resample_count(&pts, n_seg + 1)?,
        ));
    }
    let mut p = params.clone();
    let file_r = tangle.container_radius().map(|r| r * scale);
    let mut shift = [0.0, 0.0];
    let wall_source;
    match (p.wall, p.wall_radius, file_r) {
        (WallMode::None, _, _) => {
            p.wall_radius = None;
            wall_source = "none";
        }
        (_, Some(_), _) => wall_source = "params",
        (_, None, Some(r)) => {
            p.wall_radius = Some(r);
            wall_source = "file diskR";
        }
        (_, None, None) => {
            let n: f64 = worms.iter().map(|w| w.1.len() as f64).sum();
            let cx = worms
                .iter()
                .flat_map(|w| w.1.iter())
                .map(|q| q.x)
                .sum::<f64>()
                / n;
            let cy = worms
                .iter()
                .flat_map(|w| w.1.iter())
                .map(|q| q.y)
                .sum::<f64>()
                / n;
            shift = [-cx, -cy];
            for w in worms.iter_mut() {
                for q in w.1.iter_mut() {
                    q.x -= cx;
                    q.y -= cy;
                }
            }
            let rmax = worms
                .iter()
                .flat_map(|w| w.1.iter())
                .map(|q| q.x.hypot(q.y))
                .fold(0.0, f64::max);
            let mean_len = worms
                .iter()
                .map(|w| w.1.windows(2).map(|s| (s[1] - s[0]).norm()).sum::<f64>())
                .sum::<f64>()
                / worms.len() as f64;
            p.wall_radius = Some(rmax + 0.5 * mean_len + 2.0 * p.h);
            wall_source = "fitted";
        }
    }
    if let Some(r) = p.wall_radius {
        // Pull any point outside the wall in (a file's diskR may be tight after resampling).
        for w in worms.iter_mut() {
            for q in w.1.iter_mut() {
                let rho = q.x.hypot(q.y);
                if rho > r - 1.05 * p.h {
                    q.x *= (r - 1.05 * p.h) / rho;
                    q.y *= (r - 1.05 * p.h) / rho;
                }
            }
        }
    }
    let zmin = worms
        .iter()
        .flat_map(|w| w.1.iter())
        .map(|q| q.z)
        .fold(f64::INFINITY, f64::min);
    let lift = if p.floor && zmin < 1.05 * p.h {
        1.05 * p.h - zmin
    } else {
        0.0
    };
    for w in worms.iter_mut() {
        for q in w.1.iter_mut() {
            q.z += lift;
        }
    }
    let mut sys = RodSystem::with_params(&worms, &p);
    let topo = RodTopology::new(&sys);
    let mut list = ContactList::default();
    list.build(&sys, &topo, &p);
    let before = max_overlap(&sys, &topo, &list, &p);
    let (iters, after) = relax_overlaps(&mut sys, &p, opts.p_tol, opts.max_relax_iterations);
    if after > 0.5 {
        return Err(Error::Numerical(format!(
            "could not separate overlapping worms: largest overlap p = {after:.2} after {iters} relaxation iterations (the tangle may have worms passing through each other)"
        )));
    }
    // Stress-free at the relaxed shape (straight rest curvature, relaxed lengths).
    let mut sys = RodSystem::with_params(&sys.polylines(), &p);
    assign_heads(&mut sys, p.head, p.seed);
    let report = SeedReport {
        source_worm_radius: src_h,
        scale,
        points_in: tangle.n_points(),
        points_out: sys.n_vertices(),
        lift,
        shift_xy: shift,
        wall_source: wall_source.into(),
        wall_radius: p.wall_radius,
        max_overlap_before: before,
        max_overlap_after: after,
        relax_iterations: iters,
    };
    Ok((sys, p, report))
}

/// What a caller sets over a preset's run length, sampling, seed and time step (the
/// CLI's `--steps`, `--frames`, `--seed`, `--dt`; Python's `steps=`, `frames=`,
/// `seed=`, `dt=`), applied after any parameter file, so that the flag wins over the
/// file as a user expects.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Overrides {
    pub steps: Option<u64>,
    pub frames: Option<u64>,
    pub seed: Option<u64>,
    pub dt: Option<f64>,
}

impl Overrides {
    /// Set the given fields of `p`, leaving the others as the preset or file has them.
    pub(crate) fn apply(&self, p: &mut Params) {
        if let Some(v) = self.steps {
            p.steps = v;
        }
        if let Some(v) = self.frames {
            p.frames = v;
        }
        if let Some(v) = self.seed {
            p.seed = v;
        }
        if let Some(v) = self.dt {
            p.dt = v;
        }
    }
}

/// A scene ready to run: what [`prepare`] returns.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub system: RodSystem,
    /// The parameters with the overrides and the container radius filled in.
    pub params: Params,
    pub report: SeedReport,
    /// Units of the run's coordinates ([`output_units`]).
    pub units: String,
}

/// A tangle and its parameters made into a scene: the overrides applied, the
/// parameters checked, the rods built ([`from_tangle`]) and the output units chosen.
/// The CLI's `simulate`, Python's `simulate` and the ensemble's members all start
/// here, so that the same inputs give the same run whichever door they came in by.
pub fn prepare(
    tangle: &Tangle,
    params: &Params,
    overrides: &Overrides,
    opts: &SeedOptions,
) -> Result<Prepared> {
    let mut p = params.clone();
    overrides.apply(&mut p);
    p.check()?;
    let (system, params, report) = from_tangle(tangle, &p, opts)?;
    let units = output_units(tangle, &report, &params);
    Ok(Prepared {
        system,
        params,
        report,
        units,
    })
}

/// The current state as a tangle (simulation units, the run's h).
pub fn to_tangle(sys: &RodSystem, p: &Params, units: &str) -> Result<Tangle> {
    let worms = sys
        .rods
        .iter()
        .map(|r| Worm::new(r.worm_id, sys.x[r.vertices()].to_vec()))
        .collect();
    let mut t = Tangle::new(worms, Some(p.h), units)?;
    t.provenance
        .insert("simulated_time".into(), sys.time.into());
    t.provenance.insert("step".into(), sys.step.into());
    if let Some(r) = p.wall_radius {
        t.provenance.insert("diskR".into(), r.into());
    }
    Ok(t)
}

/// A loose random scene of `n_worms` worms of `n_points` points at spacing 2h, lying
/// in up to three layers above the floor inside a disk whose area per worm matches the
/// authors' 30-worm scene (diskR = 35 for 30 worms), none closer than 3h to another.
pub fn generated_tangle(n_worms: usize, n_points: usize, h: f64, seed: u64) -> Result<Tangle> {
    let l = 2.0 * h;
    let disk = 35.0 * (h / 0.3) * (n_worms as f64 / 30.0).sqrt();
    let mut rng = rng_for(seed, 0x5ce);
    let cell = 3.0 * h;
    let mut grid: std::collections::HashMap<(i64, i64, i64), Vec<P3>> = Default::default();
    let key = |q: &P3| {
        (
            (q.x / cell).floor() as i64,
            (q.y / cell).floor() as i64,
            (q.z / cell).floor() as i64,
        )
    };
    let mut worms = Vec::new();
    let mut attempts = 0;
    while worms.len() < n_worms && attempts < 200 * n_worms {
        attempts += 1;
        let r = disk * 0.85 * rng.gen::<f64>().sqrt();
        let a = rng.gen::<f64>() * std::f64::consts::TAU;
        let z = 1.2 * h + 3.0 * h * rng.gen_range(0..3) as f64;
        let mut heading = rng.gen::<f64>() * std::f64::consts::TAU;
        let curl = (rng.gen::<f64>() - 0.5) * 0.2;
        let mut q = P3::new(r * a.cos(), r * a.sin(), z);
        let mut pts = Vec::with_capacity(n_points);
        for _ in 0..n_points {
            pts.push(q);
            heading += curl;
            q += P3::new(heading.cos(), heading.sin(), 0.0) * l;
        }
        let inside = pts.iter().all(|q| q.x.hypot(q.y) < disk - 2.0 * h);
        let clear = inside
            && pts.iter().all(|q| {
                let (i, j, k) = key(q);
                (-1..=1).all(|di| {
                    (-1..=1).all(|dj| {
                        (-1..=1).all(|dk| {
                            grid.get(&(i + di, j + dj, k + dk))
                                .map_or(true, |v| v.iter().all(|o| (o - q).norm() >= 3.0 * h))
                        })
                    })
                })
            });
        if clear {
            for q in &pts {
                grid.entry(key(q)).or_default().push(*q);
            }
            worms.push(Worm::new(worms.len(), pts));
        }
    }
    let mut t = Tangle::new(worms, Some(h), "sim")?;
    t.provenance.insert("diskR".into(), disk.into());
    t.provenance.insert(
        "generated".into(),
        format!("{n_worms} random worms, seed {seed}").into(),
    );
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_worms_are_separated_before_the_run() {
        // Two worms crossing through each other at the same height.
        let a: Vec<P3> = (0..15)
            .map(|i| P3::new(i as f64 * 0.6 - 4.2, 0.0, 1.0))
            .collect();
        let b: Vec<P3> = (0..15)
            .map(|i| P3::new(0.1, i as f64 * 0.6 - 4.2, 1.05))
            .collect();
        let t = Tangle::new(vec![Worm::new(0, a), Worm::new(1, b)], Some(0.3), "sim").unwrap();
        let p = Params::tangling();
        let (sys, p2, rep) = from_tangle(&t, &p, &SeedOptions::default()).unwrap();
        assert!(rep.max_overlap_before > 0.5, "{}", rep.max_overlap_before);
        assert!(rep.max_overlap_after <= 0.05);
        assert_eq!(rep.wall_source, "fitted");
        assert!(p2.wall_radius.unwrap() > 4.2);
        // Link lengths were kept.
        for (e, l) in sys.rest_len.iter().enumerate() {
            assert!((l - 0.6).abs() < 0.03, "edge {e} length {l}");
        }
    }

    #[test]
    fn prepare_applies_the_overrides_over_the_parameters() {
        let worm = |id, y: f64| {
            Worm::new(
                id,
                (0..21).map(|i| P3::new(i as f64 * 0.5, y, 1.0)).collect(),
            )
        };
        // Radius 0.5 against the preset's 0.3: rescaled by 0.6, so in simulation units.
        let t = Tangle::new(vec![worm(0, 0.0), worm(1, 30.0)], Some(0.5), "mm").unwrap();
        let p = Params::tangling();
        let o = Overrides {
            steps: Some(7),
            frames: Some(3),
            seed: Some(11),
            dt: Some(2e-5),
        };
        let s = prepare(&t, &p, &o, &SeedOptions::default()).unwrap();
        assert_eq!((s.params.steps, s.params.frames, s.params.seed), (7, 3, 11));
        assert_eq!(s.params.dt, 2e-5);
        assert_eq!(s.units, "sim");
        assert!((s.report.scale - 0.6).abs() < 1e-12, "{}", s.report.scale);
        assert_eq!(s.system.rods.len(), 2);
        // No override: the preset's values, as from_tangle alone gives them.
        let s = prepare(&t, &p, &Overrides::default(), &SeedOptions::default()).unwrap();
        assert_eq!((s.params.steps, s.params.dt), (p.steps, p.dt));
        // A bad override is refused by name before anything is built.
        let bad = Overrides {
            dt: Some(-1.0),
            ..Default::default()
        };
        let e = prepare(&t, &p, &bad, &SeedOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("dt = -1"), "{e}");
    }
}
