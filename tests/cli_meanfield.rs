//! The tangling-index and phase-diagram commands end to end.
#![cfg(feature = "cli")] // runs the binary; nothing here without it

mod common;

use std::process::Command;

fn tanglekit(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .args(args)
        .output()
        .expect("run tanglekit")
}

#[test]
fn tangling_index_prints_the_listed_keys() {
    let args = [
        "tangling-index",
        "--gamma",
        "1.91",
        "--loop-number",
        "2.62",
        "--samples",
        "300",
        "--seed",
        "4",
        "--lattice",
        "triangular",
    ];
    let out = tanglekit(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "gamma",
        "loop_number",
        "noise",
        "contact",
        "length",
        "lattice",
        "samples",
        "tangling_index",
        "stderr",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["lattice"], "triangular");
    assert_eq!(v["samples"], 300);
    let t = v["tangling_index"].as_f64().unwrap();
    let se = v["stderr"].as_f64().unwrap();
    assert!(t > 2.0 && se > 0.0 && se < 0.3, "{v}");
    // Same seed, same answer.
    let again = tanglekit(&args);
    assert_eq!(out.stdout, again.stdout);
    // Invalid parameters fail cleanly.
    let bad = tanglekit(&["tangling-index", "--gamma", "-1", "--loop-number", "1"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--gamma"));
}

#[test]
fn phase_diagram_writes_csv_json_and_figures() {
    let dir = common::scratch("phase");
    let points = dir.join("points.csv");
    std::fs::write(
        &points,
        "label,gamma,loop_number,outcome\nA,1.9,2.6,tangled\nB,0.2,1.1,untangled\n",
    )
    .unwrap();
    // The gaits come from the real writer: two synthetic tracks fitted with l, so that
    // both have a loop number, and one of 10 frames that is too short to fit.
    let tracks = dir.join("tracks.csv");
    let synth = tanglekit(&[
        "synth-tracks",
        "--alpha",
        "0.8",
        "--lambda",
        "0.19",
        "--speed",
        "3",
        "--fps",
        "30",
        "--duration",
        "40",
        "--count",
        "2",
        "--seed",
        "3",
        "--out",
        tracks.to_str().unwrap(),
    ]);
    assert!(synth.status.success());
    // As plain track,t,x,y (TrackMate's CSV has four header rows), plus the short one.
    let tm = std::fs::read_to_string(&tracks).unwrap();
    let cols: Vec<&str> = tm.lines().next().unwrap().split(',').collect();
    let at = |name: &str| cols.iter().position(|c| *c == name).unwrap();
    let (id, t, x, y) = (
        at("TRACK_ID"),
        at("POSITION_T"),
        at("POSITION_X"),
        at("POSITION_Y"),
    );
    let mut text = String::from("track,t,x,y\n");
    for l in tm.lines().skip(4) {
        let f: Vec<&str> = l.split(',').collect();
        text.push_str(&format!("{},{},{},{}\n", f[id], f[t], f[x], f[y]));
    }
    for k in 0..10 {
        text.push_str(&format!("7,{},{},0\n", k as f64 / 30.0, 0.1 * k as f64));
    }
    std::fs::write(&tracks, text).unwrap();
    let fitted = dir.join("fit");
    let fit = tanglekit(&[
        "fit-gait",
        tracks.to_str().unwrap(),
        "--ell",
        "1.5",
        "--cutoff",
        "1.5s",
        "--out",
        fitted.to_str().unwrap(),
    ]);
    assert!(
        fit.status.success(),
        "{}",
        String::from_utf8_lossy(&fit.stderr)
    );
    let gaits = fitted.join("gait.json");
    let out_dir = dir.join("out");
    let o = out_dir.to_str().unwrap();
    let out = tanglekit(&[
        "phase-diagram",
        "--gamma",
        "0.1:3:5",
        "--loop-number",
        "0.5:5:4",
        "--samples",
        "30",
        "--step",
        "0.1",
        "--points",
        points.to_str().unwrap(),
        "--gaits",
        gaits.to_str().unwrap(),
        "--trajectories",
        "--out",
        o,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(out_dir.join("phase.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "gamma,loop_number,tangling_index,stderr");
    assert_eq!(lines.len(), 1 + 20);
    for l in &lines[1..] {
        let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        assert!(f.len() == 4 && f[2] >= 0.0 && f[3] >= 0.0);
    }
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("phase.json")).unwrap()).unwrap();
    assert_eq!(j["settings"]["samples"], 30);
    assert_eq!(j["cells"], 20);
    assert_eq!(j["tracks_skipped"], 1);
    assert_eq!(j["overlays"].as_array().unwrap().len(), 4);
    // The typed reader takes what the CLI wrote, and gives it back unchanged.
    let r = tanglekit::meanfield::phase::read_phase_report(&out_dir.join("phase.json")).unwrap();
    assert_eq!(r.cells, 20);
    assert_eq!(
        (r.settings.samples, r.settings.obstacles.lattice.as_str()),
        (30, "square")
    );
    let labels: Vec<&str> = r.overlays.iter().map(|o| o.label.as_str()).collect();
    assert_eq!(labels, ["A", "B", "track 0", "track 1"]);
    assert_eq!(r.trajectories.len(), 4);
    let again = dir.join("again.json");
    tanglekit::io::report::write_report(&again, &r).unwrap();
    assert_eq!(
        tanglekit::meanfield::phase::read_phase_report(&again).unwrap(),
        r
    );
    for png in ["phase.png", "trajectories.png"] {
        let img = image::open(out_dir.join(png)).unwrap().to_rgb8();
        let coloured = img
            .pixels()
            .filter(|p| p.0.iter().max().unwrap() - p.0.iter().min().unwrap() > 60)
            .count();
        assert!(coloured > 5000, "{png}: {coloured} coloured pixels");
    }
    // Same run, same CSV (cells have their own random streams); with --linear the
    // axes are evenly spaced.
    let grid = [
        "phase-diagram",
        "--gamma",
        "0.1:3:5",
        "--loop-number",
        "0.5:5:4",
        "--samples",
        "30",
        "--step",
        "0.1",
    ];
    let out_same = dir.join("out_same");
    let same = tanglekit(&[&grid[..], &["--out", out_same.to_str().unwrap()]].concat());
    assert!(same.status.success());
    assert_eq!(
        std::fs::read_to_string(out_same.join("phase.csv")).unwrap(),
        csv
    );
    let out2 = dir.join("out2");
    let again = tanglekit(&[&grid[..], &["--linear", "--out", out2.to_str().unwrap()]].concat());
    assert!(again.status.success());
    assert!(out2.join("phase.png").exists());
    let lin = std::fs::read_to_string(out2.join("phase.csv")).unwrap();
    let axes: Vec<&str> = lin
        .lines()
        .skip(1)
        .map(|l| l.rsplitn(3, ',').nth(2).unwrap())
        .collect();
    assert_eq!(
        &axes[..5],
        ["0.1,0.5", "0.825,0.5", "1.55,0.5", "2.275,0.5", "3,0.5"]
    );
    assert_eq!(axes[5], "0.1,2");

    // A bad points file fails with file and line named, and writes nothing.
    std::fs::write(&points, "A,1.9,abc\n").unwrap();
    let out3 = dir.join("out3");
    let bad = tanglekit(&[
        "phase-diagram",
        "--gamma",
        "0.1:3:5",
        "--loop-number",
        "0.5:5:4",
        "--points",
        points.to_str().unwrap(),
        "--out",
        out3.to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    let msg = String::from_utf8_lossy(&bad.stderr);
    assert!(
        msg.contains("points.csv") && msg.contains("line 1"),
        "{msg}"
    );
    assert!(!out3.join("phase.csv").exists());
    let bad = tanglekit(&[
        "phase-diagram",
        "--gamma",
        "3:1:5",
        "--out",
        out3.to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("START:STOP:COUNT"));
}
