//! Throughput of parse + fit: writes a TrackMate CSV of synthetic tracks once, then
//! times reading it and fitting every track (rayon over tracks).
//!
//! cargo run --release --example gait_bench -- [tracks] [frames] [method]
use std::time::Instant;

/// CPU seconds used by this process so far (user + system, from /proc; 0 elsewhere), so
/// the throughput per core can be read even when other jobs share the machine.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}
use tanglekit::gait::{self, synth, tracks, FitOptions, Methods};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let count: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let frames: f64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(5000.0);
    let method = a.get(3).cloned().unwrap_or_else(|| "both".into());
    let fps = 1067.0;
    let p = synth::SynthParams {
        alpha: 30.0,
        lambda: 30.0 / (std::f64::consts::TAU * 0.5),
        speed: 50.0,
        rot_noise: 0.2 * 30.0,
        trans_noise: 0.0,
        pos_noise: 0.02 * 50.0 / fps,
        fps,
        duration: frames / fps,
    };
    let path = std::env::temp_dir().join(format!("tk-gait-bench-{count}-{frames}.csv"));
    if !path.exists() {
        let trs = synth::simulate_tracks(&p, count, 1);
        tanglekit::io::write_atomic(&path, |w| synth::write_trackmate_csv(w, &trs, fps)).unwrap();
    }
    let methods = Methods::parse(&method).expect("paper|likelihood|both");
    for scan in [false, true] {
        let opts = FitOptions {
            methods,
            cutoff: Some(0.015),
            cutoff_scan: if scan {
                FitOptions::default().cutoff_scan
            } else {
                vec![]
            },
            ..Default::default()
        };
        let mut times = Vec::new();
        let mut n = 0;
        let c0 = cpu_seconds();
        for _ in 0..3 {
            let t0 = Instant::now();
            let set = tracks::read_tracks(&path, &Default::default()).unwrap();
            let t1 = Instant::now();
            let fits = gait::fit_trackset(&set, &opts);
            let t2 = Instant::now();
            n = set.n_spots();
            assert_eq!(fits.len(), count);
            times.push(((t1 - t0).as_secs_f64(), (t2 - t1).as_secs_f64()));
        }
        let cpu = (cpu_seconds() - c0) / 3.0;
        times.sort_by(|a, b| (a.0 + a.1).total_cmp(&(b.0 + b.1)));
        let (tp, tf) = times[1];
        println!(
            "method {method}, cut-off scan {scan}: {n} spots ({count} tracks x {} frames), threads {}: parse {:.3} s ({:.2e} spots/s), fit {:.3} s ({:.2e} spots/s), total {:.2e} spots/s (median of 3); CPU {:.3} s per run = {:.2e} spots per CPU-second",
            n / count,
            rayon::current_num_threads(),
            tp,
            n as f64 / tp,
            tf,
            n as f64 / tf,
            n as f64 / (tp + tf),
            cpu,
            n as f64 / cpu
        );
    }
}
