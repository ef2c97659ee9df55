//! Benchmark of the geometry stage on dense random tangles: strain and chirality fields,
//! their spatial correlation (cell-grid pairs against all pairs), and the tangle spacing.
//!
//! Usage: `cargo run --release --example geometry_bench [-- WORMS ...]`
//! (default 1000 10000). Prints a Markdown table for BENCHMARKS.md.

use rand::Rng;
use std::time::Instant;
use tanglekit::generate::GenerateParams;
use tanglekit::geometry::correlation::{spatial_correlations_brute_force, CorrelationOptions};
use tanglekit::geometry::fields::tangle_fields;
use tanglekit::geometry::spacing::tangle_spacing;
use tanglekit::util::rng_for;
use tanglekit::{Tangle, P3};

const H: f64 = 0.3;
const POINTS: usize = 40;
const STEP: f64 = 2.0 * H;
/// Worm volume fraction of the box (tube volume pi h^2 L per worm).
const PACKING: f64 = 0.15;

/// Non-overlapping persistent worms from the library generator (`generate::random_tangle`,
/// tubes at least 2h (1 - 0.05) apart) at the benchmark's packing fraction. Persistence
/// 14 (about 47 h) is that of the turning kicks of about 0.29 rad a step the benchmark's
/// own walks used before.
fn random_tangle(n: usize, seed: u64) -> Tangle {
    tanglekit::generate::random_tangle(&GenerateParams {
        n_worms: n,
        length: STEP * (POINTS - 1) as f64,
        worm_radius: H,
        volume_fraction: PACKING,
        persistence_length: 14.0,
        tolerance: 0.05,
        seed,
        units: "sim".into(),
        ..Default::default()
    })
    .expect("packing fraction 0.15 is well below jamming")
}

fn secs(t: Instant) -> f64 {
    t.elapsed().as_secs_f64()
}

/// CPU seconds used by this process so far (all threads; Linux `/proc`, else 0). The
/// machine is shared, so CPU time is the fairer measure of the work done.
fn cpu() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
            Some(ticks / 100.0)
        })
        .unwrap_or(0.0)
}

/// Estimator error on a helix (a = 1, c = 0.4) against points per turn, uniform and
/// with +-30 % jitter in the spacing, and after spline resampling of coarse input at
/// half the input spacing: the speed-against-error side of the geometry stage.
fn accuracy_table() {
    let (a, c) = (1.0f64, 0.4f64);
    let kappa = a / (a * a + c * c);
    let tau = c / (a * a + c * c);
    let chi = kappa * kappa * tau;
    let helix = |n: usize, jitter: f64, seed: u64| -> Vec<P3> {
        let mut rng = rng_for(seed, n as u64);
        let dt = 2.0 * std::f64::consts::PI / n as f64;
        (0..=3 * n)
            .map(|k| {
                let j = if k == 0 || k == 3 * n {
                    0.0
                } else {
                    rng.gen_range(-jitter..=jitter)
                };
                let t = (k as f64 + j) * dt;
                P3::new(a * t.cos(), a * t.sin(), c * t)
            })
            .collect()
    };
    let rel = |v: &[f64], want: f64| {
        v[4..v.len() - 4]
            .iter()
            .map(|x| (x - want).abs() / want)
            .fold(0.0, f64::max)
    };
    println!("| points / turn | kappa ds | input | max rel. error kappa | tau | chi |");
    println!("|---|---|---|---|---|---|");
    for n in [6usize, 12, 24, 48, 96] {
        let ds = 2.0 * std::f64::consts::PI * (a * a + c * c).sqrt() / n as f64;
        for (label, pts) in [
            ("uniform", helix(n, 0.0, 1)),
            ("+-30 % jitter", helix(n, 0.3, 1)),
        ] {
            let g = tanglekit::geometry::curve::curve_geometry(&pts).unwrap();
            println!(
                "| {n} | {:.2} | {label} | {:.1e} | {:.1e} | {:.1e} |",
                kappa * ds,
                rel(&g.curvature, kappa),
                rel(&g.torsion, tau),
                rel(&g.chirality, chi)
            );
        }
        let pts = helix(n, 0.0, 1);
        let r = tanglekit::geometry::spline::resample_spline_uniform(&pts, ds / 2.0).unwrap();
        let g = tanglekit::geometry::curve::curve_geometry(&r).unwrap();
        println!(
            "| {n} | {:.2} | uniform, spline-resampled at ds/2 | {:.1e} | {:.1e} | {:.1e} |",
            kappa * ds,
            rel(&g.curvature, kappa),
            rel(&g.torsion, tau),
            rel(&g.chirality, chi)
        );
    }
}

fn main() {
    accuracy_table();
    println!();
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("worm counts"))
        .collect();
    let sizes = if sizes.is_empty() {
        vec![1000, 10000]
    } else {
        sizes
    };
    let opts = CorrelationOptions::for_worm_radius(H);
    println!(
        "threads: {}, correlation bins {} to {} (h = {H}), packing {PACKING}",
        rayon::current_num_threads(),
        opts.bin_width,
        opts.max_distance
    );
    println!(
        "| worms | points | resample | fields (s) | correlation, 2 fields: wall (s) | CPU (s) | pairs | CPU ns / pair | all-pairs wall (s) | spacing (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for &n in &sizes {
        let t = random_tangle(n, 2024);
        for resample in [None, Some(H)] {
            let t0 = Instant::now();
            let f = tangle_fields(&t, H, resample).unwrap();
            let t_fields = secs(t0);
            let (t0, c0) = (Instant::now(), cpu());
            let c = f.correlations(&opts).unwrap();
            let (t_corr, c_corr) = (secs(t0), cpu() - c0);
            let pairs: u64 = c.strain.iter().map(|b| b.pairs).sum();
            // All pairs only where it finishes in reasonable time.
            let brute = if f.n_points() <= 50_000 {
                let t0 = Instant::now();
                let slow =
                    spatial_correlations_brute_force(&f.points, &[&f.strain, &f.chirality], &opts)
                        .unwrap();
                let dt = secs(t0);
                assert_eq!(slow[0], c.strain);
                assert_eq!(slow[1], c.chirality);
                format!("{dt:.2}")
            } else {
                "-".to_string()
            };
            let t0 = Instant::now();
            let s = tangle_spacing(&t).unwrap();
            let t_spacing = secs(t0);
            println!(
                "| {n} | {} | {} | {t_fields:.3} | {t_corr:.3} | {c_corr:.2} | {pairs} | {:.0} | {brute} | {t_spacing:.3} |",
                f.n_points(),
                resample.map_or("none".to_string(), |r| format!("{r} (h)")),
                1e9 * c_corr / pairs.max(1) as f64,
            );
            eprintln!("  (n = {n}: l = {:.3} = {:.2} h)", s.spacing, s.spacing / H);
        }
    }
}
