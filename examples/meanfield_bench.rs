//! Benchmark of the mean-field phase diagram: a 41 x 41 diagram at 400 samples a cell
//! (paper settings, square lattice), the same diagram on the triangular lattice and
//! their largest difference.
//!
//! `nice cargo run --release --example meanfield_bench [-- SAMPLES]`

use std::time::Instant;
use tanglekit::meanfield::phase::{compute, Axis};
use tanglekit::meanfield::{Lattice, Obstacles, Settings};

/// CPU seconds used by this process so far (user + system, Linux), if readable.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn main() -> anyhow::Result<()> {
    let samples: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(400);
    let ga = Axis::parse("0.05:5:41", true, "gamma")?;
    let ra = Axis::parse("0.2:10:41", true, "R")?;
    let base = Settings::paper(1.0, 1.0);
    println!(
        "threads {}, grid gamma 0.05..5 x R 0.2..10 (41 x 41, log), {samples} samples a cell, step {}",
        rayon::current_num_threads(),
        base.step
    );
    let mut diagrams = Vec::new();
    // Triangular at spacing 1, and at the square lattice's density (spacing
    // sqrt(2 / sqrt 3) = 1.0746, one obstacle per unit area).
    let dense = (2.0 / 3f64.sqrt()).sqrt();
    for (name, obs) in [
        ("square", Obstacles::Lattice(Lattice::Square)),
        ("triangular", Obstacles::Lattice(Lattice::Triangular)),
        (
            "tri, equal density",
            Obstacles::Scaled(Lattice::Triangular, dense),
        ),
    ] {
        let t0 = Instant::now();
        let c0 = cpu_seconds().unwrap_or(f64::NAN);
        let d = compute(ga, ra, &base, &obs, samples, 1)?;
        let secs = t0.elapsed().as_secs_f64();
        let cpu = cpu_seconds().unwrap_or(f64::NAN) - c0;
        let above = d.cells.iter().filter(|c| c.mean > 2.0).count();
        let semax = d.cells.iter().map(|c| c.stderr).fold(0.0, f64::max);
        let tmax = d.cells.iter().map(|c| c.mean).fold(0.0, f64::max);
        println!(
            "{name:>18}: {secs:.1} s wall, {cpu:.1} s CPU, {above} of {} cells above T* = 2, T max {tmax:.2}, stderr max {semax:.3}",
            d.cells.len()
        );
        diagrams.push(d);
    }
    for (k, label) in [(1, "triangular"), (2, "triangular at equal density")] {
        let diff = diagrams[0].difference(&diagrams[k])?;
        println!(
        "square vs {label}: max |dT| = {:.3} at gamma {:.3}, R {:.3} (combined stderr {:.3}); mean |dT| {:.3}; {} cells change side of T*",
        diff.max_abs, diff.gamma, diff.loop_number, diff.stderr, diff.mean_abs, diff.side_changes
    );
    }
    Ok(())
}
