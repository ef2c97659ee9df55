//! Benchmark: random tangle generation (10 000 worms x 40 points must take seconds) and
//! the tangle file formats on the result.
//!
//! `nice cargo run --release --example formats_bench`
use std::time::Instant;
use tanglekit::generate::{random_tangle, GenerateParams};

/// CPU seconds used by this process so far (user + system, from /proc; the machine is
/// shared, so CPU time is the fairer measure of the work done).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    println!("| worms | points | volume fraction | generate wall (s, median of 3) | CPU (s, median) | abandoned starts |");
    println!("|---|---|---|---|---|---|");
    let mut big = None;
    for phi in [0.2, 0.3] {
        for n in [1000usize, 3000, 10000] {
            let p = GenerateParams {
                n_worms: n,
                length: 19.5, // 40 points at 2h = 0.5
                worm_radius: 0.25,
                volume_fraction: phi,
                persistence_length: 5.0,
                seed: 1,
                ..Default::default()
            };
            let mut times = vec![];
            let mut cpu = vec![];
            let mut t = None;
            for _ in 0..3 {
                let s = Instant::now();
                let c = cpu_seconds();
                t = Some(random_tangle(&p)?);
                times.push(s.elapsed().as_secs_f64());
                cpu.push(cpu_seconds() - c);
            }
            let t = t.unwrap();
            println!(
                "| {n} | {} | {phi} | {:.2} | {:.2} | {} |",
                t.n_points(),
                median(times),
                median(cpu),
                t.provenance["generator"]["abandoned_starts"]
            );
            if n == 10000 && phi == 0.3 {
                big = Some(t);
            }
        }
    }
    let t = big.unwrap();
    let dir = std::env::temp_dir().join(format!("tk-formats-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    println!("\n| format (10 000 x 40 tangle) | size (MB) | write (s) | read (s) |");
    println!("|---|---|---|---|");
    for ext in ["json", "csv", "vtk", "mat"] {
        let path = dir.join(format!("t.{ext}"));
        let s = Instant::now();
        tanglekit::io::save_tangle(&t, &path)?;
        let w = s.elapsed().as_secs_f64();
        let s = Instant::now();
        let back = tanglekit::io::load_tangle(
            &path,
            &tanglekit::io::LoadOptions {
                worm_radius: Some(0.25),
                frame: None,
            },
        )?;
        let r = s.elapsed().as_secs_f64();
        assert_eq!(back.n_points(), t.n_points());
        let mb = std::fs::metadata(&path)?.len() as f64 / 1e6;
        println!("| .{ext} | {mb:.1} | {w:.2} | {r:.2} |");
    }
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}
