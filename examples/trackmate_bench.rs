//! Reading speed of the track readers on the same synthetic tracks written four ways:
//! the lean TrackMate 7 spots CSV of `synth-tracks` (9 columns), the spots CSV with
//! every feature the session holds (what TrackMate's spot table export writes),
//! the TrackMate session XML (File > Save layout, with the spot, edge and track
//! features TrackMate writes) and the "Export tracks to XML" layout.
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

/// The spots table as TrackMate 7 exports it with all features: the columns of the
/// session's `<Spot>` attributes, four header rows.
fn write_full_csv(w: &mut dyn Write, trs: &[synth::SynthTrack], fps: f64) -> std::io::Result<()> {
    let cols = "LABEL,ID,TRACK_ID,QUALITY,POSITION_X,POSITION_Y,POSITION_Z,POSITION_T,FRAME,RADIUS,VISIBILITY,MANUAL_SPOT_COLOR,MEAN_INTENSITY_CH1,MEDIAN_INTENSITY_CH1,MIN_INTENSITY_CH1,MAX_INTENSITY_CH1,TOTAL_INTENSITY_CH1,STD_INTENSITY_CH1,CONTRAST_CH1,SNR_CH1,ELLIPSE_MAJOR,ELLIPSE_MINOR,ELLIPSE_THETA,ELLIPSE_ASPECTRATIO,AREA,PERIMETER,CIRCULARITY,SOLIDITY,SHAPE_INDEX";
    writeln!(w, "{cols}")?;
    writeln!(w, "{cols}")?;
    writeln!(w, "{cols}")?;
    writeln!(w, ",,,(quality),(mm),(mm),(mm),(sec),,(mm),,,(counts),(counts),(counts),(counts),(counts),(counts),,,(mm),(mm),(rad),,(mm^2),(mm),,,")?;
    let k = trs.len();
    for (j, tr) in trs.iter().enumerate() {
        for f in 0..tr.x.len() {
            let id = f * k + j;
            writeln!(
                w,
                "ID{id},{id},{j},38.215,{:.9},{:.9},0.0,{:.9},{f},0.05,1,,139.72,141.0,74.0,212.0,31857.0,21.437,0.412,2.874,0.061,0.043,1.208,1.419,0.0078,0.314,0.993,1.0,3.557",
                tr.x[f],
                tr.y[f],
                f as f64 / fps
            )?;
        }
    }
    Ok(())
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
        ("TrackMate spots CSV, 9 columns", dir.join("spots.csv")),
        (
            "TrackMate spots CSV, all 29 features",
            dir.join("spots_full.csv"),
        ),
        ("TrackMate session XML", dir.join("session.xml")),
        ("Export tracks to XML", dir.join("tracks.xml")),
    ];
    tanglekit::io::write_atomic(&files[0].1, |w| synth::write_trackmate_csv(w, &trs, fps)).unwrap();
    tanglekit::io::write_atomic(&files[1].1, |w| write_full_csv(w, &trs, fps)).unwrap();
    tanglekit::io::write_atomic(&files[2].1, |w| {
        synth::write_trackmate_session_xml(w, &trs, fps)
    })
    .unwrap();
    tanglekit::io::write_atomic(&files[3].1, |w| write_simple_xml(w, &trs, fps)).unwrap();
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
