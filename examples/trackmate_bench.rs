//! Reading speed of the track readers on the same synthetic tracks written three ways:
//! TrackMate 7 spots CSV, TrackMate session XML (File > Save layout, with the spot,
//! edge and track features TrackMate writes) and the "Export tracks to XML" layout.
//! Only `read_tracks` is timed (file read, parse, assembly), median of `runs`.
//!
//! nice cargo run --release --example trackmate_bench -- [tracks] [frames] [runs]
use std::io::Write;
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

/// The "Export tracks to XML" layout of the same tracks.
fn write_simple_xml(w: &mut dyn Write, trs: &[synth::SynthTrack], fps: f64) -> std::io::Result<()> {
    writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#)?;
    writeln!(
        w,
        r#"<Tracks nTracks="{}" spaceUnits="mm" frameInterval="{}" timeUnits="sec" generationDateTime="synthetic" from="TrackMate v7.11.1">"#,
        trs.len(),
        1.0 / fps
    )?;
    for tr in trs {
        writeln!(w, r#"  <particle nSpots="{}">"#, tr.x.len())?;
        for f in 0..tr.x.len() {
            writeln!(
                w,
                r#"    <detection t="{f}" x="{:.9}" y="{:.9}" z="0.0" />"#,
                tr.x[f], tr.y[f]
            )?;
        }
        writeln!(w, "  </particle>")?;
    }
    writeln!(w, "</Tracks>")
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let count: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let frames: f64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(5000.0);
    let runs: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(5);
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
    let trs = synth::simulate_tracks(&p, count, 1);
    let dir = std::env::temp_dir().join(format!("tk-trackmate-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let files = [
        ("TrackMate spots CSV", dir.join("spots.csv")),
        ("TrackMate session XML", dir.join("session.xml")),
        ("Export tracks to XML", dir.join("tracks.xml")),
    ];
    tanglekit::io::write_atomic(&files[0].1, |w| synth::write_trackmate_csv(w, &trs, fps)).unwrap();
    tanglekit::io::write_atomic(&files[1].1, |w| {
        synth::write_trackmate_session_xml(w, &trs, fps)
    })
    .unwrap();
    tanglekit::io::write_atomic(&files[2].1, |w| write_simple_xml(w, &trs, fps)).unwrap();
    drop(trs);
    println!(
        "{count} tracks x {} frames, rayon threads {}, median of {runs} runs",
        frames as usize + 1,
        rayon::current_num_threads()
    );
    println!(
        "| file | size (MB) | spots | read wall (s) | spots/s (wall) | MB/s (wall) | CPU (s) |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (name, path) in &files {
        let size = std::fs::metadata(path).unwrap().len() as f64 / 1e6;
        let (mut wall, mut cpu) = (Vec::new(), Vec::new());
        let mut n = 0;
        for _ in 0..runs {
            let c = cpu_seconds();
            let t = Instant::now();
            let set = tracks::read_tracks(path, &Default::default()).unwrap();
            wall.push(t.elapsed().as_secs_f64());
            cpu.push(cpu_seconds() - c);
            n = set.n_spots();
            assert_eq!(set.tracks.len(), count);
        }
        let (w, c) = (median(wall), median(cpu));
        println!(
            "| {name} | {size:.0} | {n} | {w:.3} | {:.2e} | {:.0} | {c:.2} |",
            n as f64 / w,
            size / w
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
