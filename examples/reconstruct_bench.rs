//! Reconstruction round trip and speed: `cargo run --release --example reconstruct_bench -- [MODE]`.
//!
//! Modes: `roundtrip` (every reference tangle and the generated ones, isotropic h/3
//! and anisotropic h/3 x h/3 x h voxels, per-worm scores), `speed` (the 8-worm volume
//! end to end: voxelize -> NIfTI -> read -> reconstruct), `sweep` (error and time
//! against voxel size, k, kernel width and landmark spacing), `aniso` (worst worm per
//! tangle against the coarse spacing, 0.6 h to h along z, and with the coarse axis x),
//! `axes` (coarse step along x, y, z and an oblique grid), `perm` (coarse x against the
//! tangle turned so that x becomes z, coarse z: per-worm distance between the fits) and
//! `rot` (the bundled example under an affine turned by pi/2 and by 40 degrees),
//! `merged` (the forward model on labels whose passes merged at coarse x) and
//! `heldout` (shapes the merged-pass refit's settings were not chosen on, at coarse x)
//! and `heldout2` (a second such set, made before the refit's acceptance rule was
//! chosen and kept out of choosing it).

use std::path::{Path, PathBuf};
use std::time::Instant;
use tanglekit::io::{load_tangle, LoadOptions};
use tanglekit::reconstruct::{self, synth, CentrelineOptions, ReconstructOptions, VoxelizeOptions};
use tanglekit::Tangle;

const H: f64 = 0.3;

fn reference(name: &str) -> Tangle {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/reference")
        .join(name);
    load_tangle(
        &p,
        &LoadOptions {
            worm_radius: Some(H),
            frame: None,
        },
    )
    .expect("reference tangle")
}

struct Run {
    worst_rms: f64,
    worst_len: f64,
    worst_cov: f64,
    n_rec: usize,
    n_true: usize,
    secs: f64,
    dims: [usize; 3],
}

fn round_trip(t: &Tangle, vs: [f64; 3], c: &CentrelineOptions, tmp: &Path, verbose: bool) -> Run {
    round_trip_axes(t, vs, None, c, tmp, verbose)
}

/// An oblique grid: rotated 30 degrees about (1, 2, 3) and sheared (k leans 0.2 along i).
fn oblique_axes() -> nalgebra::Matrix3<f64> {
    let r = nalgebra::Rotation3::from_axis_angle(
        &nalgebra::Unit::new_normalize(nalgebra::Vector3::new(1.0, 2.0, 3.0)),
        30f64.to_radians(),
    );
    let shear = nalgebra::Matrix3::new(1.0, 0.0, 0.2, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    r.matrix() * shear
}

fn round_trip_axes(
    t: &Tangle,
    vs: [f64; 3],
    axes: Option<nalgebra::Matrix3<f64>>,
    c: &CentrelineOptions,
    tmp: &Path,
    verbose: bool,
) -> Run {
    let v = reconstruct::voxelize(
        t,
        &VoxelizeOptions {
            voxel_size: vs,
            axes,
            ..Default::default()
        },
    )
    .unwrap();
    let path = tmp.join("vol.nii.gz");
    v.write(&path).unwrap();
    let t0 = Instant::now();
    let (rec, diag) = reconstruct::reconstruct_volume(
        &path,
        &ReconstructOptions {
            centreline: c.clone(),
            progress: false,
            ..Default::default()
        },
    )
    .unwrap();
    let secs = t0.elapsed().as_secs_f64();
    let scores = reconstruct::score_round_trip(&rec, t, H);
    let mut r = Run {
        worst_rms: 0.0,
        worst_len: 0.0,
        worst_cov: 1.0,
        n_rec: scores.len(),
        n_true: t.n_worms(),
        secs,
        dims: v.dims,
    };
    for s in &scores {
        let rms = s.m.rms_rec_to_true.max(s.m.rms_true_to_rec);
        r.worst_rms = r.worst_rms.max(rms);
        r.worst_len = r.worst_len.max(s.m.length_error.abs());
        r.worst_cov = r.worst_cov.min(s.m.coverage);
        if verbose {
            let d = diag.labels.iter().find(|d| d.label == s.label).unwrap();
            let (dir, off) = mean_offset(&rec, t, s.label);
            println!(
                "    direction ({:+.3}, {:+.3}, {:+.3}), mean offset rec - true ({:+.3}, {:+.3}, {:+.3}) h",
                dir.x, dir.y, dir.z, off.x / H, off.y / H, off.z / H
            );
            println!(
                "  worm {:2}: rms {:.3} h (rec->true {:.3}, true->rec {:.3}), max {:.2} h, length error {:+.2} %, coverage {:.1} %, voxel rms/(h/sqrt2) {:.2}, gap ratio {:.2}, pieces {}/{}{}",
                s.worm, rms, s.m.rms_rec_to_true, s.m.rms_true_to_rec, s.m.hausdorff, 100.0 * s.m.length_error, 100.0 * s.m.coverage,
                d.rms_ratio, d.eigen_gap_ratio, d.pieces_chained, d.core_pieces,
                if d.warnings.is_empty() { String::new() } else { format!(" WARN {}", d.warnings.join("; ")) }
            );
        }
    }
    r
}

/// The true worm's end-to-end direction and the mean of (fitted point - nearest true
/// point) over the fitted points: a fit pinned to the wrong slice phase shows as a
/// steady offset, noise as none.
fn mean_offset(
    rec: &Tangle,
    truth: &Tangle,
    label: i64,
) -> (tanglekit::tangle::P3, tanglekit::tangle::P3) {
    use tanglekit::tangle::P3;
    let w = rec.worms().iter().find(|w| w.label == Some(label)).unwrap();
    let t = &truth.worms()[(label - 1) as usize].points;
    let dense: Vec<P3> = t
        .windows(2)
        .flat_map(|s| (0..50).map(move |i| s[0] + (s[1] - s[0]) * (i as f64 / 50.0)))
        .collect();
    let mut acc = P3::zeros();
    for p in &w.points {
        let q = dense
            .iter()
            .min_by(|a, b| (*a - p).norm().total_cmp(&(*b - p).norm()))
            .unwrap();
        acc += p - q;
    }
    let dir = (t[t.len() - 1] - t[0]).normalize();
    (dir, acc / w.points.len() as f64)
}

/// Largest point distance between two polylines of the same length, either way round
/// (a worm has no preferred direction); NaN when the point counts differ.
fn same_curve(a: &[tanglekit::tangle::P3], b: &[tanglekit::tangle::P3]) -> f64 {
    if a.len() != b.len() {
        return f64::NAN;
    }
    let fwd = a
        .iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max);
    let rev = a
        .iter()
        .zip(b.iter().rev())
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max);
    fwd.min(rev)
}

/// Held-out shapes for the merged-pass refit (issue 9 item 3): none of them was used
/// to choose its settings. One worm per tangle, radius h, point spacing about h / 4.
mod heldout {
    use super::H;
    use nalgebra::{Rotation3, Unit, Vector3};
    use std::f64::consts::PI;
    use tanglekit::tangle::{Worm, P3};
    use tanglekit::Tangle;

    /// Like the touching coil of `synth::hard_cases`: a 10 h tail along +x, three
    /// helical turns about x (radius `rc`, pitch `pitch`, both in h), a 10 h tail;
    /// then turned by `tilt` degrees about `about` (the coil axis off x).
    pub fn coil(rc: f64, pitch: f64, tilt: f64, about: [f64; 3]) -> Vec<P3> {
        let (rc, pitch) = (rc * H, pitch * H);
        let mut p = Vec::new();
        for i in 0..=40 {
            p.push(P3::new(-10.0 * H + 10.0 * H * i as f64 / 40.0, 0.0, -rc));
        }
        let m = 240;
        for i in 1..=m {
            let a = 2.0 * PI * 3.0 * i as f64 / m as f64;
            p.push(P3::new(pitch * a / (2.0 * PI), rc * a.sin(), -rc * a.cos()));
        }
        let end = *p.last().unwrap();
        for i in 1..=40 {
            p.push(end + P3::new(10.0 * H * i as f64 / 40.0, 0.0, 0.0));
        }
        let rot = Rotation3::from_axis_angle(
            &Unit::new_normalize(Vector3::new(about[0], about[1], about[2])),
            tilt.to_radians(),
        );
        p.iter().map(|q| rot * q).collect()
    }

    /// Two passes `d` h apart across x, running along `dir` (normal to x), 20 h long,
    /// joined by a semicircular U-turn in the plane of x and `dir`.
    pub fn hairpin(d: f64, dir: [f64; 3]) -> Vec<P3> {
        let u = P3::new(dir[0], dir[1], dir[2]).normalize();
        let x = P3::new(1.0, 0.0, 0.0);
        let ds = 0.25 * H;
        let (l, r) = (20.0 * H, 0.5 * d * H);
        let mut p = Vec::new();
        let n = (l / ds) as usize;
        for i in 0..=n {
            p.push(u * (i as f64 * ds));
        }
        let nu = ((PI * r / ds).ceil() as usize).max(8);
        for i in 1..nu {
            let a = PI * i as f64 / nu as f64;
            p.push(u * (l + r * a.sin()) + x * (r - r * a.cos()));
        }
        for i in 0..=n {
            p.push(u * (l - i as f64 * ds) + x * (2.0 * r));
        }
        p
    }

    /// A loose crossing touching itself: pass A along y at x = 0, pass B `d` h
    /// away across x at `angle` degrees to A (turned about x), the two closest
    /// (d h) at their middles, 24 h long each, joined at one end by a cubic
    /// Hermite turn.
    pub fn crossing(d: f64, angle: f64) -> Vec<P3> {
        let ds = 0.25 * H;
        let half = 12.0 * H;
        let a = angle.to_radians();
        let ua = P3::new(0.0, 1.0, 0.0);
        let ub = P3::new(0.0, a.cos(), a.sin());
        let ob = P3::new(d * H, 0.0, 0.0);
        let n = (2.0 * half / ds) as usize;
        let mut p: Vec<P3> = (0..=n).map(|i| ua * (-half + i as f64 * ds)).collect();
        // Turn from A's end (heading +ua) to B's far end (heading -ub).
        let (p0, p1) = (ua * half, ob + ub * half);
        let (m0, m1) = (ua * (8.0 * H), -ub * (8.0 * H));
        let nt = 60;
        for i in 1..nt {
            let t = i as f64 / nt as f64;
            let (t2, t3) = (t * t, t * t * t);
            p.push(
                p0 * (2.0 * t3 - 3.0 * t2 + 1.0)
                    + m0 * (t3 - 2.0 * t2 + t)
                    + p1 * (-2.0 * t3 + 3.0 * t2)
                    + m1 * (t3 - t2),
            );
        }
        p.extend((0..=n).map(|i| ob + ub * (half - i as f64 * ds)));
        p
    }

    /// Closest approach (h) between points of the worm more than 8 h apart along it.
    pub fn closest(p: &[P3]) -> f64 {
        let mut arc = vec![0.0];
        for w in p.windows(2) {
            arc.push(arc.last().unwrap() + (w[1] - w[0]).norm());
        }
        let mut best = f64::INFINITY;
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                if arc[j] - arc[i] > 8.0 * H {
                    best = best.min((p[i] - p[j]).norm());
                }
            }
        }
        best / H
    }

    /// A second held-out set (`heldout2`), made before the refit's acceptance rule
    /// was chosen and not used to choose it: other coil radii, pitches and tilts,
    /// hairpins along other directions, crossings at other gaps and angles (run at
    /// other slice phases: 0.1, 0.4, 0.6, 0.9 h).
    pub fn cases2(shift: f64) -> Vec<(String, Tangle)> {
        let x = [1.0, 0.0, 0.0];
        let mut v: Vec<(String, Vec<P3>)> = Vec::new();
        for (rc, pitch) in [
            (1.45, 2.15),
            (1.8, 2.4),
            (1.6, 2.6),
            (2.2, 2.25),
            (1.7, 2.1),
        ] {
            v.push((
                format!("coil r {rc} h, pitch {pitch} h"),
                coil(rc, pitch, 0.0, x),
            ));
        }
        v.push((
            "coil r 1.6 h, pitch 2.3 h, axis 15 deg off x (about y)".into(),
            coil(1.6, 2.3, 15.0, [0.0, 1.0, 0.0]),
        ));
        v.push((
            "coil r 1.5 h, pitch 2.2 h, axis 40 deg off x (about z)".into(),
            coil(1.5, 2.2, 40.0, [0.0, 0.0, 1.0]),
        ));
        v.push((
            "coil r 1.8 h, pitch 2.25 h, axis 25 deg off x (about (0, 1, -1))".into(),
            coil(1.8, 2.25, 25.0, [0.0, 1.0, -1.0]),
        ));
        v.push((
            "hairpin 2.05 h across x, passes along y".into(),
            hairpin(2.05, [0.0, 1.0, 0.0]),
        ));
        v.push((
            "hairpin 2.15 h across x, passes along (0, 1, 0.5)".into(),
            hairpin(2.15, [0.0, 1.0, 0.5]),
        ));
        v.push((
            "hairpin 2.3 h across x, passes along z".into(),
            hairpin(2.3, [0.0, 0.0, 1.0]),
        ));
        v.push((
            "crossing 2.2 h across x at 15 deg".into(),
            crossing(2.2, 15.0),
        ));
        v.push((
            "crossing 2.0 h across x at 30 deg".into(),
            crossing(2.0, 30.0),
        ));
        with_companion(v, shift)
    }

    /// `shift` (h): the companion starts that much lower in x, which moves the grid
    /// origin (it follows the lower bound) and so the slice phase against the shape.
    pub fn cases(shift: f64) -> Vec<(String, Tangle)> {
        let x = [1.0, 0.0, 0.0];
        let mut v: Vec<(String, Vec<P3>)> = Vec::new();
        for pitch in [2.05, 2.3, 2.5] {
            v.push((
                format!("coil r 1.6 h, pitch {pitch} h"),
                coil(1.6, pitch, 0.0, x),
            ));
        }
        for rc in [1.3, 2.0] {
            v.push((format!("coil r {rc} h, pitch 2.2 h"), coil(rc, 2.2, 0.0, x)));
        }
        v.push((
            "coil r 1.6 h, pitch 2.2 h, axis 20 deg off x (about z)".into(),
            coil(1.6, 2.2, 20.0, [0.0, 0.0, 1.0]),
        ));
        v.push((
            "coil r 1.6 h, pitch 2.2 h, axis 30 deg off x (about y+z)".into(),
            coil(1.6, 2.2, 30.0, [0.0, 1.0, 1.0]),
        ));
        for d in [2.1, 2.25, 2.4] {
            v.push((
                format!("hairpin {d} h across x, passes along y"),
                hairpin(d, [0.0, 1.0, 0.0]),
            ));
        }
        v.push((
            "hairpin 2.2 h across x, passes along (0, 1, 1)".into(),
            hairpin(2.2, [0.0, 1.0, 1.0]),
        ));
        for ang in [10.0, 20.0] {
            v.push((
                format!("crossing 2.1 h across x at {ang} deg"),
                crossing(2.1, ang),
            ));
        }
        with_companion(v, shift)
    }

    /// A volume with one nonzero value is read as a binary mask, so each case
    /// gets a companion: a straight worm 6 h below the shape, along x over its
    /// extent (label 2; the case is label 1).
    fn with_companion(v: Vec<(String, Vec<P3>)>, shift: f64) -> Vec<(String, Tangle)> {
        v.into_iter()
            .map(|(n, p)| {
                let lo = p.iter().fold(P3::repeat(f64::INFINITY), |a, q| a.inf(q));
                let hi = p
                    .iter()
                    .fold(P3::repeat(f64::NEG_INFINITY), |a, q| a.sup(q));
                let (x0, span) = (lo.x - shift * H, (hi.x - lo.x + shift * H).max(10.0 * H));
                let m = (span / (0.25 * H)).ceil() as usize;
                let comp: Vec<P3> = (0..=m)
                    .map(|i| {
                        let x = x0 + span * i as f64 / m as f64;
                        P3::new(x, 0.5 * (lo.y + hi.y), lo.z - 6.0 * H)
                    })
                    .collect();
                let worms = vec![Worm::new(0, p), Worm::new(1, comp)];
                let mut t = Tangle::new(worms, Some(H), "mm").unwrap();
                t.provenance.insert(
                    "generator".into(),
                    format!("reconstruct_bench heldout: {n}").into(),
                );
                (n, t)
            })
            .collect()
    }
}

fn main() {
    let mode = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "roundtrip".into());
    let tmp = std::env::temp_dir().join(format!("tk-recbench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let c = CentrelineOptions::default();
    let cases: Vec<(String, Tangle)> = vec![
        ("8_worms.mat".into(), reference("8_worms.mat")),
        ("30_worms.mat".into(), reference("30_worms.mat")),
        (
            "21_worms_tangled_IC.mat".into(),
            reference("21_worms_tangled_IC.mat"),
        ),
        ("synth::hard_cases".into(), synth::hard_cases(H).unwrap()),
        (
            "synth::random_tangle(1, 8 worms, 80 h).unwrap()".into(),
            synth::random_tangle(1, 8, 80.0 * H, H).unwrap(),
        ),
        (
            "synth::random_tangle(2, 8 worms, 80 h).unwrap()".into(),
            synth::random_tangle(2, 8, 80.0 * H, H).unwrap(),
        ),
    ];
    match mode.as_str() {
        "roundtrip" => {
            let only = std::env::args().nth(2);
            for (name, t) in &cases {
                if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
                    continue;
                }
                for (vname, vs) in [
                    ("h/3", [H / 3.0; 3]),
                    ("h/3 x h/3 x h", [H / 3.0, H / 3.0, H]),
                ] {
                    println!("{name}, voxels {vname}:");
                    let r = round_trip(t, vs, &c, &tmp, true);
                    println!(
                        "  => {}/{} worms, worst rms {:.3} h, worst |length error| {:.2} %, worst coverage {:.1} %, reconstruct {:.3} s ({}x{}x{})",
                        r.n_rec, r.n_true, r.worst_rms, 100.0 * r.worst_len, 100.0 * r.worst_cov, r.secs, r.dims[0], r.dims[1], r.dims[2]
                    );
                }
            }
        }
        "aniso" => {
            // The coarse spacing swept (z), and the coarse axis moved to x.
            println!("| voxels | tangle | worms back | worst RMS (h) | worst length error | worst coverage |");
            println!("|---|---|---|---|---|---|");
            let mut shapes: Vec<(String, [f64; 3])> = [0.6, 0.7, 0.8, 0.9, 1.0]
                .iter()
                .map(|&f| (format!("h/3 x h/3 x {f} h"), [H / 3.0, H / 3.0, f * H]))
                .collect();
            shapes.push(("h x h/3 x h/3".into(), [H, H / 3.0, H / 3.0]));
            for (vname, vs) in &shapes {
                for (name, t) in &cases {
                    let r = round_trip(t, *vs, &c, &tmp, false);
                    println!(
                        "| {vname} | {name} | {}/{} | {:.3} | {:.2} % | {:.1} % |",
                        r.n_rec,
                        r.n_true,
                        r.worst_rms,
                        100.0 * r.worst_len,
                        100.0 * r.worst_cov
                    );
                }
            }
        }
        "axes" => {
            // The coarse step along x, y or z, and an oblique (rotated, sheared) grid.
            let only = std::env::args().nth(2);
            let verbose = std::env::args().nth(3).is_some();
            println!("| voxels | tangle | worms back | worst RMS (h) | worst length error | worst coverage |");
            println!("|---|---|---|---|---|---|");
            let (f, g) = (H / 3.0, H);
            type Shape = (&'static str, [f64; 3], Option<nalgebra::Matrix3<f64>>);
            let shapes: Vec<Shape> = vec![
                ("h x h/3 x h/3 (coarse x)", [g, f, f], None),
                ("h/3 x h x h/3 (coarse y)", [f, g, f], None),
                ("h/3 x h/3 x h (coarse z)", [f, f, g], None),
                ("h/3 x h/3 x h, oblique", [f, f, g], Some(oblique_axes())),
            ];
            for (vname, vs, axes) in &shapes {
                if only.as_ref().is_some_and(|o| !vname.contains(o.as_str())) {
                    continue;
                }
                for (name, t) in &cases {
                    let r = round_trip_axes(t, *vs, *axes, &c, &tmp, verbose);
                    println!(
                        "| {vname} | {name} | {}/{} | {:.3} | {:.2} % | {:.1} % |",
                        r.n_rec,
                        r.n_true,
                        r.worst_rms,
                        100.0 * r.worst_len,
                        100.0 * r.worst_cov
                    );
                }
            }
        }
        "perm" => {
            // Coarse x on a tangle against coarse z on the same tangle with its axes
            // permuted cyclically, (x, y, z) -> (y, z, x): the two volumes are the same
            // array read in another index order, so a fit with no axis preference gives
            // the same centrelines (permuted) to round-off.
            let only = std::env::args().nth(2);
            let (f, g) = (H / 3.0, H);
            for (name, t) in &cases {
                if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
                    continue;
                }
                let perm = |p: tanglekit::tangle::P3| tanglekit::tangle::P3::new(p.y, p.z, p.x);
                let tp = t.map_points(perm).unwrap();
                let fit = |t: &Tangle, vs: [f64; 3]| {
                    let v = reconstruct::voxelize(
                        t,
                        &VoxelizeOptions {
                            voxel_size: vs,
                            ..Default::default()
                        },
                    )
                    .unwrap();
                    let vol = v.to_label_volume("perm.nii.gz");
                    reconstruct::reconstruct_labels(&vol, &ReconstructOptions::default())
                        .unwrap()
                        .0
                };
                let a = fit(t, [g, f, f]);
                let b = fit(&tp, [f, f, g]);
                let sa = reconstruct::score_round_trip(&a, t, H);
                let sb = reconstruct::score_round_trip(&b, &tp, H);
                println!("{name}:");
                for (wa, wb) in a.worms().iter().zip(b.worms()) {
                    let pa: Vec<_> = wa.points.iter().map(|&p| perm(p)).collect();
                    let dmax = same_curve(&pa, &wb.points);
                    let s1 = sa.iter().find(|s| Some(s.label) == wa.label).unwrap();
                    let s2 = sb.iter().find(|s| Some(s.label) == wb.label).unwrap();
                    println!(
                        "  label {:?}/{:?}: points {}/{}, max distance {:.3e}; coarse x rms {:.3} h len {:+.2} %, permuted coarse z rms {:.3} h len {:+.2} %",
                        wa.label,
                        wb.label,
                        pa.len(),
                        wb.points.len(),
                        dmax,
                        s1.m.rms_rec_to_true.max(s1.m.rms_true_to_rec),
                        100.0 * s1.m.length_error,
                        s2.m.rms_rec_to_true.max(s2.m.rms_true_to_rec),
                        100.0 * s2.m.length_error
                    );
                }
            }
        }
        "rot" => {
            // The same voxels under a rotated affine: the bundled example (h 0.25) at
            // isotropic voxels, affine turned by pi/2 about z and by 40 degrees about
            // (1, 1, 1); each centreline compared with the rotated original fit.
            let ex = load_tangle(
                &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/example_tangle.json"),
                &LoadOptions::default(),
            )
            .unwrap();
            let h = ex.worm_radius().unwrap();
            for div in [3.0, 2.5] {
                let v = reconstruct::voxelize(
                    &ex,
                    &VoxelizeOptions {
                        voxel_size: [h / div; 3],
                        ..Default::default()
                    },
                )
                .unwrap();
                let vol = v.to_label_volume("rot.nii.gz");
                let opts = ReconstructOptions::default();
                let (a, _) = reconstruct::reconstruct_labels(&vol, &opts).unwrap();
                let sa = reconstruct::score_round_trip(&a, &ex, h);
                let worst = sa.iter().fold((0.0f64, 0.0f64), |w, s| {
                    (
                        w.0.max(s.m.rms_rec_to_true.max(s.m.rms_true_to_rec)),
                        w.1.max(s.m.length_error.abs()),
                    )
                });
                println!(
                    "example, voxel h/{div}: worst rms {:.3} h, worst |length error| {:.2} %",
                    worst.0,
                    100.0 * worst.1
                );
                let rots = [
                    (
                        "pi/2 about z",
                        nalgebra::Rotation3::from_axis_angle(
                            &nalgebra::Vector3::z_axis(),
                            std::f64::consts::FRAC_PI_2,
                        ),
                    ),
                    (
                        "40 deg about (1,1,1)",
                        nalgebra::Rotation3::from_axis_angle(
                            &nalgebra::Unit::new_normalize(nalgebra::Vector3::new(1.0, 1.0, 1.0)),
                            40f64.to_radians(),
                        ),
                    ),
                ];
                for (rname, r) in rots {
                    let mut vr = vol.clone();
                    let mut r4 = nalgebra::Matrix4::identity();
                    r4.fixed_view_mut::<3, 3>(0, 0).copy_from(r.matrix());
                    vr.affine = r4 * vol.affine;
                    let (b, _) = reconstruct::reconstruct_labels(&vr, &opts).unwrap();
                    let (mut dl, mut dd) = (0.0f64, 0.0f64);
                    for (wa, wb) in a.worms().iter().zip(b.worms()) {
                        let pa: Vec<_> = wa.points.iter().map(|p| r * p).collect();
                        dl = dl.max((wb.length() / wa.length() - 1.0).abs());
                        dd = dd.max(same_curve(&pa, &wb.points));
                    }
                    println!(
                        "  affine rotated {rname}: largest length change {:.2e}, largest point distance {:.2e} (h {h})",
                        dl, dd
                    );
                }
            }
        }
        "speed" => {
            // 8 worms of 80 h spread over a 28 x 28 x 28 h box: about 300 x 280 x 140
            // voxels of h/3 once the worms' extent sets the grid.
            let big = synth::random_tangle_in(7, 8, 80.0 * H, H, Some(28.0 * 3.0 * H)).unwrap();
            let t = &big;
            let v = reconstruct::voxelize(
                t,
                &VoxelizeOptions {
                    voxel_size: [H / 3.0; 3],
                    ..Default::default()
                },
            )
            .unwrap();
            let path = tmp.join("speed.nii.gz");
            v.write(&path).unwrap();
            // Keep a copy for timing the command end to end.
            let keep = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-8worms");
            std::fs::create_dir_all(&keep).unwrap();
            v.write(&keep.join("vol.nii.gz")).unwrap();
            tanglekit::io::save_tangle(t, &keep.join("truth.json")).unwrap();
            println!(
                "volume {}x{}x{}, {} foreground voxels",
                v.dims[0],
                v.dims[1],
                v.dims[2],
                v.counts.iter().sum::<usize>()
            );
            let mut times = Vec::new();
            for _ in 0..5 {
                let t0 = Instant::now();
                let vol = reconstruct::read_labels(&path).unwrap();
                let t1 = Instant::now();
                let (rec, _d) = reconstruct::reconstruct_labels(
                    &vol,
                    &ReconstructOptions {
                        centreline: c.clone(),
                        progress: false,
                        ..Default::default()
                    },
                )
                .unwrap();
                let t2 = Instant::now();
                times.push(((t1 - t0).as_secs_f64(), (t2 - t1).as_secs_f64()));
                assert_eq!(rec.n_worms(), 8);
            }
            times.sort_by(|a, b| (a.0 + a.1).total_cmp(&(b.0 + b.1)));
            let m = times[2];
            println!(
                "median of 5: read {:.3} s + reconstruct {:.3} s = {:.3} s",
                m.0,
                m.1,
                m.0 + m.1
            );
        }
        "sweep" => {
            let t = &cases[4].1;
            println!("| setting | worst rms (h) | worst length error | worst coverage | reconstruct (s) |");
            println!("|---|---|---|---|---|");
            let row = |label: String, vs: [f64; 3], c: CentrelineOptions| {
                let r = round_trip(t, vs, &c, &tmp, false);
                println!(
                    "| {label} | {:.3} | {:.2} % | {:.1} % | {:.3} |",
                    r.worst_rms,
                    100.0 * r.worst_len,
                    100.0 * r.worst_cov,
                    r.secs
                );
            };
            let only_voxels = std::env::args().nth(2).is_some_and(|a| a == "voxels");
            for f in [2.0, 2.5, 3.0, 4.0, 5.0] {
                row(format!("voxel h/{f}"), [H / f; 3], c.clone());
            }
            if only_voxels {
                return;
            }
            for k in [6, 12, 24] {
                row(
                    format!("k = {k}"),
                    [H / 3.0; 3],
                    CentrelineOptions { k, ..c.clone() },
                );
            }
            for w in [0.3, 0.6, 1.2] {
                row(
                    format!("kernel width {w} h"),
                    [H / 3.0; 3],
                    CentrelineOptions {
                        kernel_width: w,
                        ..c.clone()
                    },
                );
            }
            for l in [0.25, 0.35, 0.5, 0.7] {
                row(
                    format!("landmark spacing {l} h"),
                    [H / 3.0; 3],
                    CentrelineOptions {
                        landmark_spacing: l,
                        ..c.clone()
                    },
                );
            }
        }
        "naive" => {
            // The core cut switched off: every voxel is core, as in a plain diffusion map.
            let c0 = CentrelineOptions {
                core_fraction: 0.0,
                cluster_size: 2.0,
                ..c.clone()
            };
            for (name, t) in &cases[2..5] {
                println!("{name}, voxels h/3, core_fraction 0:");
                let r = round_trip(t, [H / 3.0; 3], &c0, &tmp, true);
                println!(
                    "  => {}/{} worms, worst rms {:.3} h, worst coverage {:.1} %",
                    r.n_rec,
                    r.n_true,
                    r.worst_rms,
                    100.0 * r.worst_cov
                );
            }
        }
        "merged" => {
            // Passes merged across the coarse x axis: the forward model (a voxel is
            // the worm's iff its centre lies within R of the curve) of the true
            // centreline against the fit, on labels flagged (rms ratio > 1.1) or
            // over 0.1 h from the truth, with ASCII y-z slices through the part
            // worst predicted. `merged [FILTER]` (tangle name). Before the refit
            // (commit 4d09b3d) this showed the zigzag; now it shows the refit.
            use reconstruct::forward;
            let only = std::env::args().nth(2);
            let (f, g) = (H / 3.0, H);
            for (name, t) in &cases {
                if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
                    continue;
                }
                let v = reconstruct::voxelize(
                    t,
                    &VoxelizeOptions {
                        voxel_size: [g, f, f],
                        ..Default::default()
                    },
                )
                .unwrap();
                let path = tmp.join("merged.nii.gz");
                v.write(&path).unwrap();
                let vol = reconstruct::read_labels(&path).unwrap();
                let (rec, diag) =
                    reconstruct::reconstruct_labels(&vol, &ReconstructOptions::default()).unwrap();
                let grid = reconstruct::centreline::Grid { affine: vol.affine };
                let scores = reconstruct::score_round_trip(&rec, t, H);
                for d in &diag.labels {
                    let s = scores.iter().find(|s| s.label == d.label).unwrap();
                    let rms = s.m.rms_rec_to_true.max(s.m.rms_true_to_rec);
                    if d.rms_ratio <= 1.1 && rms < 0.1 {
                        continue;
                    }
                    let w = rec.worms().iter().find(|w| w.label == Some(d.label)).unwrap();
                    let truth = &t.worms()[(d.label - 1) as usize].points;
                    let cands = forward::candidates(&vol.labels[&d.label], &grid, 1.2 * H);
                    println!(
                        "{name} label {} (worm {}): rms {rms:.3} h, length {:+.2} %, rms ratio {:.3}, confidence {:?}, radius used {:.4} (true {H}), length {:.3} / from volume {:.3} / true {:.3}",
                        d.label, s.worm, 100.0 * s.m.length_error, d.rms_ratio, d.confidence,
                        d.radius_used, d.length, d.length_from_volume,
                        t.worms()[(d.label - 1) as usize].length()
                    );
                    for (rname, r) in [("label's radius", d.radius_used), ("true radius", H)] {
                        let mt = forward::misfit(truth, &cands, r);
                        let mf = forward::misfit(&w.points, &cands, r);
                        println!(
                            "  forward model at the {rname} {r:.4}: truth missed {} extra {} = {:.4} of {} label voxels; fit missed {} extra {} = {:.4}",
                            mt.missed, mt.extra, mt.fraction(), mt.n_inside, mf.missed, mf.extra, mf.fraction()
                        );
                    }
                    // Slices (coarse index i) where the fit is farthest from the truth.
                    let pt = forward::predicted(truth, &cands, d.radius_used);
                    let pf = forward::predicted(&w.points, &cands, d.radius_used);
                    let mut per_slice: std::collections::BTreeMap<i64, (usize, usize)> =
                        Default::default();
                    for k in 0..cands.pts.len() {
                        let e = per_slice.entry(cands.index[k][0]).or_default();
                        e.0 += (pt[k] != cands.inside[k]) as usize;
                        e.1 += (pf[k] != cands.inside[k]) as usize;
                    }
                    let mut worst: Vec<(i64, (usize, usize))> =
                        per_slice.iter().map(|(a, b)| (*a, *b)).collect();
                    worst.sort_by(|a, b| b.1 .1.cmp(&a.1 .1).then(a.0.cmp(&b.0)));
                    let mut show: Vec<i64> = worst.iter().take(3).map(|x| x.0).collect();
                    show.sort_unstable();
                    println!(
                        "  slices (i: truth / fit mispredicted): {}",
                        per_slice
                            .iter()
                            .filter(|x| x.1 .1 > 0 || x.1 .0 > 0)
                            .map(|(i, (a, b))| format!("{i}:{a}/{b}"))
                            .collect::<Vec<_>>()
                            .join(" ")
                    );
                    for i in show {
                        let ks: Vec<usize> =
                            (0..cands.pts.len()).filter(|&k| cands.index[k][0] == i).collect();
                        let (j0, j1) = ks.iter().fold((i64::MAX, i64::MIN), |m, &k| {
                            (m.0.min(cands.index[k][1]), m.1.max(cands.index[k][1]))
                        });
                        let (k0, k1) = ks.iter().fold((i64::MAX, i64::MIN), |m, &k| {
                            (m.0.min(cands.index[k][2]), m.1.max(cands.index[k][2]))
                        });
                        let at: std::collections::HashMap<(i64, i64), usize> = ks
                            .iter()
                            .map(|&k| ((cands.index[k][1], cands.index[k][2]), k))
                            .collect();
                        println!(
                            "  slice i = {i} (x = {:.3}): left the truth's prediction, right the fit's; '#' label and predicted, 'o' label missed, '+' predicted not label, '.' neither",
                            cands.pts[ks[0]].x
                        );
                        for kk in (k0..=k1).rev() {
                            let row = |pred: &[bool]| -> String {
                                (j0..=j1)
                                    .map(|j| match at.get(&(j, kk)) {
                                        Some(&k) => match (cands.inside[k], pred[k]) {
                                            (true, true) => '#',
                                            (true, false) => 'o',
                                            (false, true) => '+',
                                            (false, false) => '.',
                                        },
                                        None => ' ',
                                    })
                                    .collect()
                            };
                            println!("    {}   {}", row(&pt), row(&pf));
                        }
                    }
                }
            }
        }
        "heldout" | "heldout2" => {
            // Held-out shapes for the merged-pass refit, voxelized at coarse x (h x h/3
            // x h/3) as in `axes` and read back from a .nii.gz. `heldout [FILTER
            // [SHIFT]]`: SHIFT (h, default 0) moves the slice phase; "" = every case.
            let only = std::env::args().nth(2).filter(|o| !o.is_empty());
            let shift: f64 = std::env::args().nth(3).map_or(0.0, |a| a.parse().unwrap());
            println!("| case | closest approach (h) | pieces back | worst RMS (h) | length error | rms ratio | confidence | warnings | companion RMS (h) |");
            println!("|---|---|---|---|---|---|---|---|---|");
            let cases = if mode == "heldout" {
                heldout::cases(shift)
            } else {
                heldout::cases2(shift)
            };
            for (name, t) in cases {
                if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
                    continue;
                }
                let v = reconstruct::voxelize(
                    &t,
                    &VoxelizeOptions {
                        voxel_size: [H, H / 3.0, H / 3.0],
                        ..Default::default()
                    },
                )
                .unwrap();
                let path = tmp.join("heldout.nii.gz");
                v.write(&path).unwrap();
                let (rec, diag) = reconstruct::reconstruct_volume(
                    &path,
                    &ReconstructOptions {
                        centreline: c.clone(),
                        progress: false,
                        ..Default::default()
                    },
                )
                .unwrap();
                let scores = reconstruct::score_round_trip(&rec, &t, H);
                // Worst over the reconstructions of the case worm (label 1); more than
                // one means it came back in pieces.
                let (mut rms, mut len) = (f64::NAN, f64::NAN);
                for s in scores.iter().filter(|s| s.label == 1) {
                    let r = s.m.rms_rec_to_true.max(s.m.rms_true_to_rec);
                    if rms.is_nan() || r > rms {
                        rms = r;
                    }
                    if len.is_nan() || s.m.length_error.abs() > len.abs() {
                        len = s.m.length_error;
                    }
                }
                let comp = scores
                    .iter()
                    .filter(|s| s.label == 2)
                    .map(|s| s.m.rms_rec_to_true.max(s.m.rms_true_to_rec))
                    .fold(f64::NAN, f64::max);
                let mine: Vec<_> = diag.labels.iter().filter(|d| d.label == 1).collect();
                let ratio = mine
                    .iter()
                    .map(|d| format!("{:.3}", d.rms_ratio))
                    .collect::<Vec<_>>()
                    .join(", ");
                let conf = mine
                    .iter()
                    .map(|d| {
                        let c = d.confidence.map_or("-".into(), |c| format!("{c:.2}"));
                        match (d.strand, d.piece) {
                            (None, None) => c,
                            (s, p) => format!("{c} (strand {s:?}, piece {p:?})"),
                        }
                    })
                    .collect::<Vec<_>>()
                    .join(", ");
                // The volume's own warnings about label 1 (a label split into strands
                // is reported there), then the label's.
                let warns = diag
                    .warnings
                    .iter()
                    .filter(|w| w.starts_with("label 1 "))
                    .chain(mine.iter().flat_map(|d| d.warnings.iter()))
                    .map(|w| w.chars().take(70).collect::<String>())
                    .collect::<Vec<_>>()
                    .join(" / ");
                let fwd = mine
                    .iter()
                    .map(|d| match &d.forward {
                        None => "-".to_string(),
                        Some(f) => {
                            let mut s = format!(
                                "misfit {:.3} at R {:.3} h, window {:.3}, clean tube 0.2 R off {:.3}",
                                f.misfit,
                                f.radius / H,
                                f.worst_window,
                                f.floor_misfit
                            );
                            if let Some(r) = &f.refit {
                                s += &format!(
                                    "; refit {} (zigzag {:.3}; tries {})",
                                    if r.accepted { "accepted" } else { "rejected" },
                                    r.zigzag_misfit,
                                    r.candidates
                                        .iter()
                                        .map(|c| format!(
                                            "{}: {:.3} R {:.2} d {:.2}",
                                            c.lift.map_or("zz".into(), |l| format!("{l:.2}")),
                                            c.misfit,
                                            c.radius / H,
                                            c.distance_to_chosen.unwrap_or(f64::NAN)
                                        ))
                                        .collect::<Vec<_>>()
                                        .join(", ")
                                );
                            }
                            s
                        }
                    })
                    .collect::<Vec<_>>()
                    .join(" // ");
                println!(
                    "| {name} | {:.2} | {} | {rms:.3} | {:+.2} % | {ratio} | {conf} | {} | {comp:.3} | {fwd} |",
                    heldout::closest(&t.worms()[0].points),
                    mine.len(),
                    100.0 * len,
                    if warns.is_empty() { "none" } else { &warns }
                );
            }
        }
        other => panic!(
            "unknown mode {other}: roundtrip | aniso | axes | perm | rot | speed | sweep | naive | merged | heldout | heldout2"
        ),
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
