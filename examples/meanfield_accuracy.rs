//! Speed against error for the tangling index: statistical error against samples,
//! step-size error against the integration step (with the time for each), and the
//! six reference gait points at high sample counts.
//!
//! `nice cargo run --release --example meanfield_accuracy`

use std::time::Instant;
use tanglekit::meanfield::{tangling_index_parallel, Lattice, Obstacles, Settings};

fn main() {
    let obs = Obstacles::Lattice(Lattice::Square);
    println!("threads {}", rayon::current_num_threads());

    println!(
        "\n## Six reference gaits (paper settings, square lattice, step 0.05, 20 000 samples)"
    );
    println!("| marker | gamma | R | outcome | T | stderr | (T - 2) / stderr | reference MC |");
    println!("|---|---|---|---|---|---|---|---|");
    let gaits = [
        ("purple triangle", 1.91, 2.62, "tangled", 2.9),
        ("green triangle", 0.21, 1.42, "untangled", 1.6),
        ("purple square", 1.91, 3.46, "tangled", 2.6),
        ("green square", 0.12, 3.66, "untangled", 0.8),
        ("purple diamond", 1.99, 1.09, "tangled", 2.9),
        ("green diamond", 0.20, 1.09, "untangled", 1.8),
    ];
    for (k, (label, g, r, outcome, reference)) in gaits.iter().enumerate() {
        let e = tangling_index_parallel(&Settings::paper(*g, *r), &obs, 20_000, 1000 + k as u64);
        println!(
            "| {label} | {g} | {r} | {outcome} | {:.3} | {:.3} | {:+.1} | {reference} |",
            e.mean,
            e.stderr,
            (e.mean - 2.0) / e.stderr
        );
    }

    for (label, g, r) in [
        ("green diamond", 0.20, 1.09),
        ("purple triangle", 1.91, 2.62),
    ] {
        println!("\n## Step-size error at {label} (gamma {g}, R {r}), 40 000 samples each");
        println!("| step (turns) | T | stderr | T - T(step 0.00625) | us per trajectory |");
        println!("|---|---|---|---|---|");
        let steps = [0.4, 0.2, 0.1, 0.05, 0.025, 0.0125, 0.00625];
        let n = 40_000;
        let mut rows = Vec::new();
        for (k, &dt) in steps.iter().enumerate() {
            let s = Settings {
                step: dt,
                ..Settings::paper(g, r)
            };
            let t0 = Instant::now();
            let e = tangling_index_parallel(&s, &obs, n, 77 + k as u64);
            let us = t0.elapsed().as_secs_f64() * 1e6 / n as f64;
            rows.push((dt, e, us));
        }
        let finest = rows.last().unwrap().1.mean;
        for (dt, e, us) in rows {
            println!(
                "| {dt} | {:.3} | {:.3} | {:+.3} | {us:.1} |",
                e.mean,
                e.stderr,
                e.mean - finest
            );
        }
    }

    println!("\n## Statistical error against samples (green diamond, step 0.05)");
    println!("| samples | T | stderr | ms |");
    println!("|---|---|---|---|");
    for &n in &[100, 400, 1600, 6400, 25600] {
        let t0 = Instant::now();
        let e = tangling_index_parallel(&Settings::paper(0.20, 1.09), &obs, n, 5);
        println!(
            "| {n} | {:.3} | {:.3} | {:.0} |",
            e.mean,
            e.stderr,
            t0.elapsed().as_secs_f64() * 1e3
        );
    }
}
