//! Benchmarks of the topology module: segment-pair linking throughput, pair table and contact
//! summary on dense random tangles of 1 000 to 10 000 worms, and speed against error of the
//! polyline linking number of smooth open curves.
//!
//! Run: `nice cargo run --release --example topology_bench [-- --quick]`

use rand::Rng;
use std::time::Instant;
use tanglekit::topology::curves::{helix, helix_axis_linking};
use tanglekit::topology::{self, PairTableOptions};
use tanglekit::{Tangle, Worm, P3};

/// Wall and thread-CPU seconds per call of `f`, repeated until `min_secs` of wall time.
fn time_it<T>(min_secs: f64, mut f: impl FnMut() -> T) -> (f64, f64, T) {
    let mut reps = 0usize;
    let start = Instant::now();
    let c0 = thread_cpu();
    loop {
        let out = f();
        reps += 1;
        let el = start.elapsed().as_secs_f64();
        if el >= min_secs {
            let cpu = thread_cpu() - c0;
            return (el / reps as f64, cpu / reps as f64, out);
        }
    }
}

fn random_curve(rng: &mut impl Rng, n: usize, spread: f64) -> Vec<P3> {
    let mut x = P3::zeros();
    let mut d = P3::x();
    (0..n)
        .map(|_| {
            let kick = P3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            d = (d + spread * kick).normalize();
            x += 0.6 * d;
            x
        })
        .collect()
}

/// Dense random tangle: `n` persistent walks of `points` points spaced 2h = 0.6 (h = 0.3) in a
/// cube at tube volume fraction `phi`, grown one after another with excluded volume. Each step
/// tries up to 60 headings, turning harder each time, for one whose new point and new segment midpoint stay at least 2h
/// from every stored point and midpoint of other worms (and of its own worm beyond its last
/// two segments), reflecting at the walls; when none fits, the roomiest is taken. Neighbouring
/// worms then sit about 0.6-0.75 apart, as in the authors' tangles.
fn dense_tangle(seed: u64, n: usize, points: usize, phi: f64) -> Tangle {
    type Grid = std::collections::HashMap<(i64, i64, i64), Vec<(u32, u32, P3)>>;
    let h = 0.3;
    let step = 2.0 * h;
    let worm_volume = std::f64::consts::PI * h * h * step * (points - 1) as f64;
    let side = (n as f64 * worm_volume / phi).cbrt();
    let cell = step;
    let key = |p: &P3| {
        (
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        )
    };
    // Smallest distance from p to stored samples, ignoring worm w's samples with index >= k - 3
    // (samples are numbered 2 per point: point k -> 2k, midpoint before it -> 2k - 1).
    let clearance = |grid: &Grid, p: &P3, w: u32, k: u32| -> f64 {
        let (cx, cy, cz) = key(p);
        let mut best = f64::INFINITY;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(l) = grid.get(&(cx + dx, cy + dy, cz + dz)) {
                        for &(ow, ok, q) in l {
                            if ow == w && ok + 4 >= k {
                                continue;
                            }
                            best = best.min((q - p).norm());
                        }
                    }
                }
            }
        }
        best
    };
    let mut grid: Grid = Default::default();
    let mut worms = Vec::with_capacity(n);
    let mut rng = tanglekit::util::rng_for(seed, 0);
    let inside = |p: &P3| (0..3).all(|a| p[a] >= h && p[a] <= side - h);
    let unit = |rng: &mut rand_chacha::ChaCha8Rng| {
        P3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        )
    };
    for w in 0..n as u32 {
        let mut x = P3::zeros();
        for _ in 0..100 {
            x = P3::new(
                rng.gen_range(h..side - h),
                rng.gen_range(h..side - h),
                rng.gen_range(h..side - h),
            );
            if clearance(&grid, &x, u32::MAX, 0) >= step {
                break;
            }
        }
        let mut d = unit(&mut rng).normalize();
        let mut pts = vec![x];
        grid.entry(key(&x)).or_default().push((w, 0, x));
        for k in 1..points as u32 {
            let mut best: Option<(f64, P3, P3)> = None;
            for attempt in 0..60 {
                // Turn harder the longer the worm is blocked.
                let kick = 0.5 + 0.05 * attempt as f64;
                let nd = (d + kick * unit(&mut rng)).normalize();
                let y = x + step * nd;
                if !inside(&y) {
                    continue;
                }
                let mid = 0.5 * (x + y);
                let c = clearance(&grid, &y, w, 2 * k).min(clearance(&grid, &mid, w, 2 * k - 1));
                if best.as_ref().map_or(true, |b| c > b.0) {
                    best = Some((c, y, nd));
                }
                if c >= step {
                    break;
                }
            }
            let (y, nd) = match best {
                Some((_, y, nd)) => (y, nd),
                None => (x - step * d, -d), // boxed in by the walls: turn back
            };
            let mid = 0.5 * (x + y);
            grid.entry(key(&mid)).or_default().push((w, 2 * k - 1, mid));
            grid.entry(key(&y)).or_default().push((w, 2 * k, y));
            x = y;
            d = nd;
            pts.push(x);
        }
        worms.push(Worm::new(w as usize, pts));
    }
    Tangle::new(worms, Some(h), "sim").unwrap()
}

/// CPU seconds used so far by all threads of this process (Linux schedstat; 0 elsewhere).
fn process_cpu() -> f64 {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return 0.0;
    };
    dir.flatten()
        .filter_map(|e| std::fs::read_to_string(e.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .sum::<f64>()
        * 1e-9
}

/// CPU seconds used so far by the calling thread.
fn thread_cpu() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .unwrap_or(0.0)
        * 1e-9
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let phi: f64 = args
        .iter()
        .position(|a| a == "--phi")
        .and_then(|k| args.get(k + 1)?.parse().ok())
        .unwrap_or(0.14);
    let min_secs = if quick { 0.05 } else { 0.5 };
    println!("rayon threads: {}", rayon::current_num_threads());

    // 1. Segment-pair throughput, one core (linking_number is single threaded).
    println!("\n## Segment-pair linking throughput (one core)");
    let mut rng = tanglekit::util::rng_for(1, 0);
    let a = random_curve(&mut rng, 42, 0.5);
    let b: Vec<P3> = random_curve(&mut rng, 42, 0.5)
        .iter()
        .map(|p| p + P3::new(0.3, 0.7, 0.2))
        .collect();
    let long_a = helix(1.0, 0.05, 0.0, 60.0, 2000);
    let long_b: Vec<P3> = helix(1.0, 0.05, 0.3, 60.3, 2000)
        .iter()
        .map(|p| p + P3::new(0.5, 0.0, 0.0))
        .collect();
    println!("| method | curves | wall ns per segment pair | CPU ns per segment pair | us per curve pair (CPU) |");
    println!("|---|---|---|---|---|");
    for (name, x, y) in [
        ("42 x 42 points", &a, &b),
        ("2001 x 2001 points", &long_a, &long_b),
    ] {
        let pairs = ((x.len() - 1) * (y.len() - 1)) as f64;
        let (w, c, _) = time_it(min_secs, || {
            topology::linking_number(std::hint::black_box(x), std::hint::black_box(y))
        });
        println!(
            "| linking_number (row-sharing loop) | {name} | {:.1} | {:.1} | {:.1} |",
            w / pairs * 1e9,
            c / pairs * 1e9,
            c * 1e6
        );
        let (w, c, _) = time_it(min_secs, || {
            topology::linking::linking_number_naive(
                std::hint::black_box(x),
                std::hint::black_box(y),
            )
        });
        println!(
            "| sum of segment_pair_linking | {name} | {:.1} | {:.1} | {:.1} |",
            w / pairs * 1e9,
            c / pairs * 1e9,
            c * 1e6
        );
    }

    // 2. Pair table + contact summary on dense tangles.
    println!(
        "\n## pair_table (r_max = 1.25 h) + 2 contact summaries + 11-radius sweep, dense random tangles of 40-point worms, volume fraction {phi}"
    );
    let sizes: &[usize] = if quick {
        &[1000, 3000]
    } else {
        &[1000, 3000, 10000]
    };
    println!("| worms | generate (s) | pair_table + summaries wall (s) | CPU (s) | us per worm (wall) | pairs in table | contacts/worm at 1.25h | pairs closer than 2h | T_c at 1.25h | <d> at 1.25h | T_c at h | <d> at h |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for &n in sizes {
        let g0 = Instant::now();
        let t = dense_tangle(42, n, 40, phi);
        let tg = g0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let c0 = process_cpu();
        let table = topology::pair_table(
            &t,
            0.375,
            PairTableOptions {
                all_pairs: false,
                progress: false,
            },
        )
        .unwrap();
        let s = topology::contact_summary(&table, 0.375).unwrap();
        let sh = topology::contact_summary(&table, 0.3).unwrap();
        let sweep =
            topology::radius_sweep(&table, &topology::radius_range(0.3, 0.375, 11)).unwrap();
        let wall = t0.elapsed().as_secs_f64();
        let cpu = process_cpu() - c0;
        assert_eq!(sweep.len(), 11);
        let contacts = s.contact_degree.iter().sum::<usize>() as f64 / n as f64;
        let close = table
            .records
            .iter()
            .filter(|r| r.min_distance < 0.6)
            .count();
        println!(
            "| {n} | {tg:.2} | {wall:.2} | {cpu:.2} | {:.0} | {} | {contacts:.2} | {:.1} % | {:.2} | {:.2} | {:.2} | {:.2} |",
            wall / n as f64 * 1e6,
            table.records.len(),
            100.0 * close as f64 / table.records.len().max(1) as f64,
            s.total_contact_link_per_worm,
            s.mean_degree,
            sh.total_contact_link_per_worm,
            sh.mean_degree,
        );
    }

    // 2b. All pairs for a small tangle (dense matrices).
    println!("\n## pair_table with all_pairs (dense linking and distance matrices)");
    println!("| worms | pairs | wall (s) | CPU (s, both threads) |");
    println!("|---|---|---|---|");
    for n in [100, 300] {
        let t = dense_tangle(7, n, 40, phi);
        let t0 = Instant::now();
        let c0 = process_cpu();
        let table = topology::pair_table(
            &t,
            0.375,
            PairTableOptions {
                all_pairs: true,
                progress: false,
            },
        )
        .unwrap();
        let lk = topology::linking_matrix(&table).unwrap();
        let md = topology::min_distance_matrix(&table).unwrap();
        let wall = t0.elapsed().as_secs_f64();
        let cpu = process_cpu() - c0;
        assert_eq!(lk.nrows(), md.nrows());
        println!("| {n} | {} | {wall:.2} | {cpu:.2} |", table.records.len());
    }

    // 3. Speed against error.
    println!("\n## Linking-number error against polyline resolution (smooth open curves)");
    println!("helix R = 1, pitch 2 pi 0.3, theta in [-1, 7.8], against the axis segment z in [-0.5, 1.5] (exact value analytic);");
    println!("two interlocking open three-quarter circles (reference: Richardson extrapolation of 8192 and 16384 points)");
    let (r, c, t0, t1, z0, len) = (1.0, 0.3, -1.0, 7.8, -0.5, 2.0);
    let exact = helix_axis_linking(r, c, t0, t1, z0, len);
    let axis = vec![P3::new(0.0, 0.0, z0), P3::new(0.0, 0.0, z0 + len)];
    let arc = |n: usize, f: &dyn Fn(f64) -> P3| -> Vec<P3> {
        (0..n).map(|i| f(4.7 * i as f64 / (n - 1) as f64)).collect()
    };
    let arcs = |n: usize| {
        (
            arc(n, &|u| P3::new(u.cos(), u.sin(), 0.0)),
            arc(n, &|u| P3::new(1.0 + (u + 1.0).cos(), 0.0, (u + 1.0).sin())),
        )
    };
    let (x1, y1) = arcs(8192);
    let (x2, y2) = arcs(16384);
    let l1 = topology::linking_number(&x1, &y1);
    let l2 = topology::linking_number(&x2, &y2);
    let arc_ref = (4.0 * l2 - l1) / 3.0;
    println!(
        "helix exact Lk = {exact:.15}; arcs reference Lk = {arc_ref:.15} (|L(16384) - ref| = {:.1e})",
        (l2 - arc_ref).abs()
    );
    println!(
        "| points per curve | helix-axis error | CPU time (us) | arcs error | CPU time (us) |"
    );
    println!("|---|---|---|---|---|");
    for n in [8, 16, 32, 64, 128, 256, 512, 1024] {
        let h = helix(r, c, t0, t1, n - 1);
        let (_, th, lh) = time_it(min_secs / 5.0, || topology::linking_number(&h, &axis));
        let (xa, ya) = arcs(n);
        let (_, ta, la) = time_it(min_secs / 5.0, || topology::linking_number(&xa, &ya));
        println!(
            "| {n} | {:.2e} | {:.2} | {:.2e} | {:.1} |",
            (lh - exact).abs(),
            th * 1e6,
            (la - arc_ref).abs(),
            ta * 1e6
        );
    }
}
