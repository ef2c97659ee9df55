//! Reading speed of the TrackMate session XML (File > Save) against the same spots as
//! the TrackMate 7 spots CSV `synth-tracks` writes, through `gait::tracks::read_tracks`
//! (file read, parse, track assembly; no fit). Issue 10 item 2 asks for the XML path at
//! a third of the CSV's spots per second at least, and a 1e6-spot session in a few
//! seconds.
//!
//! The tracks are drawn from `gait::synth` with `seed`, so the files are the same on
//! every run. Each file is read `runs` times after one warm-up read (which also puts it
//! in the page cache); the median wall time gives the spots/s reported.
//!
//! nice cargo run --release --example gait_read_speed -- [tracks] [frames] [runs] [seed] [keep-dir]
//!
//! With `keep-dir` the two files are written there (or reused when present), e.g. for
//! `perf record` on a second process, and not removed. With `runs` 0 the session XML
//! is only read once through `read_tracks`, for the peak memory of that read alone
//! (`/usr/bin/time -v`).
use std::path::PathBuf;
use std::time::Instant;
use tanglekit::gait::{synth, tracks};

/// CPU seconds used by this process so far (user + system, from /proc; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: f64| a.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let count = arg(1, 200.0) as usize;
    let frames = arg(2, 5000.0);
    let runs = arg(3, 5.0).max(0.0) as usize;
    let seed = arg(4, 1.0) as u64;
    let keep = a.get(5).map(PathBuf::from);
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
    let dir = keep.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("tk-gait-read-speed-{}", std::process::id()))
    });
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join(format!("spots-{count}x{frames}-seed{seed}.csv"));
    let xml = dir.join(format!("session-{count}x{frames}-seed{seed}.xml"));
    if !(csv.exists() && xml.exists()) {
        let trs = synth::simulate_tracks(&p, count, seed);
        tanglekit::io::write_atomic(&csv, |w| synth::write_trackmate_csv(w, &trs, fps)).unwrap();
        tanglekit::io::write_atomic(&xml, |w| synth::write_trackmate_session_xml(w, &trs, fps))
            .unwrap();
    }
    if runs == 0 {
        let t = Instant::now();
        let set = tracks::read_tracks(&xml, &Default::default()).unwrap();
        println!(
            "session XML read once: {} spots, {:.3} s",
            set.n_spots(),
            t.elapsed().as_secs_f64()
        );
        return;
    }
    println!(
        "{count} tracks x {} frames, seed {seed}, rayon threads {}, median of {runs} runs after a warm-up",
        frames as usize + 1,
        rayon::current_num_threads()
    );
    println!("| file | size (MB) | spots | read wall (s), min / median / max | spots/s (median) | CPU (s, median) |");
    println!("|---|---|---|---|---|---|");
    let mut rate = Vec::new();
    for (name, path) in [
        ("TrackMate spots CSV, 9 columns", &csv),
        ("TrackMate session XML", &xml),
    ] {
        let size = std::fs::metadata(path).unwrap().len() as f64 / 1e6;
        let n = tracks::read_tracks(path, &Default::default())
            .unwrap()
            .n_spots();
        let (mut wall, mut cpu) = (Vec::new(), Vec::new());
        for _ in 0..runs {
            let c = cpu_seconds();
            let t = Instant::now();
            let set = tracks::read_tracks(path, &Default::default()).unwrap();
            wall.push(t.elapsed().as_secs_f64());
            cpu.push(cpu_seconds() - c);
            assert_eq!(set.n_spots(), n);
            assert_eq!(set.tracks.len(), count);
        }
        let lo = wall.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = wall.iter().copied().fold(0.0, f64::max);
        let (w, c) = (median(wall), median(cpu));
        rate.push(n as f64 / w);
        println!(
            "| {name} | {size:.0} | {n} | {lo:.3} / {w:.3} / {hi:.3} | {:.3e} | {c:.2} |",
            n as f64 / w
        );
    }
    // Where the XML time goes: the parse alone, from bytes already in memory.
    let bytes = std::fs::read(&xml).unwrap();
    let mut wall = Vec::new();
    for _ in 0..runs {
        let t = Instant::now();
        let set = tracks::parse_trackmate_xml(&bytes, &xml, &Default::default()).unwrap();
        wall.push(t.elapsed().as_secs_f64());
        assert_eq!(set.tracks.len(), count);
    }
    println!(
        "session XML parse alone (bytes in memory): {:.3} s median",
        median(wall)
    );
    println!(
        "XML / CSV spots per second: {:.2} (issue 10 item 2 floor: 0.33)",
        rate[1] / rate[0]
    );
    if keep.is_none() {
        std::fs::remove_dir_all(&dir).ok();
    }
}
