//! Benchmark of the whole `analyze` pipeline on generated dense tangles, stage by stage.
//!
//! `nice cargo run --release --example analyze_bench [-- 1000 3000 10000]`
//!
//! Tangles: worms of 40 points at spacing 2h (h = 0.25 mm, L = 19.5 mm), persistence
//! 3 mm, tube volume fraction 0.25, seed 1. Reports wall and process CPU time per stage
//! (CPU from getrusage via /proc/self/stat, so a loaded machine can be read fairly).

use std::time::Instant;
use tanglekit::analysis::{self, AnalyzeOptions};
use tanglekit::generate::{random_tangle, GenerateParams};

/// User + system CPU seconds of this process so far.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    // Fields after the command name: utime is the 12th, stime the 13th (0-based 11, 12).
    (ticks(11) + ticks(12)) / 100.0
}

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![1000, 3000, 10000]
    } else {
        sizes
    };
    println!("| worms | points | contacts | edges | T_c | generate wall / CPU (s) | analyze wall / CPU (s) | write outputs wall (s) |");
    println!("|---|---|---|---|---|---|---|---|");
    for n in sizes {
        let p = GenerateParams {
            n_worms: n,
            length: 19.5,
            worm_radius: 0.25,
            volume_fraction: 0.25,
            persistence_length: 3.0,
            seed: 1,
            ..GenerateParams::default()
        };
        let (t0, c0) = (Instant::now(), cpu_seconds());
        let tangle = random_tangle(&p).expect("generate");
        let (gen_wall, gen_cpu) = (t0.elapsed().as_secs_f64(), cpu_seconds() - c0);
        let (t1, c1) = (Instant::now(), cpu_seconds());
        let a = analysis::analyze(&tangle, &AnalyzeOptions::default()).expect("analyze");
        let (an_wall, an_cpu) = (t1.elapsed().as_secs_f64(), cpu_seconds() - c1);
        let dir = std::env::temp_dir().join(format!("tk-analyze-bench-{n}"));
        let t2 = Instant::now();
        tanglekit::output::analysis::write_outputs(&a, &tangle, &dir).expect("write");
        let out_wall = t2.elapsed().as_secs_f64();
        let _ = std::fs::remove_dir_all(&dir);
        println!(
            "| {n} | {} | {} | {} | {:.3} | {gen_wall:.2} / {gen_cpu:.2} | {an_wall:.2} / {an_cpu:.2} | {out_wall:.2} |",
            tangle.n_points(),
            a.contact.contacts.len(),
            a.contact.edges.len(),
            a.contact.total_contact_link_per_worm
        );
    }
}
