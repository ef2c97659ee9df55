//! `fit-gait --tangle` must use the tangle's two-ended spacing l for R = v / (alpha l).
#![cfg(feature = "cli")] // runs the binary; nothing here without it
mod common;

use std::process::Command;

fn run(args: &[&str]) -> std::process::Output {
    let o = Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{:?}: {}",
        args,
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

#[test]
fn loop_number_from_a_tangle_equals_loop_number_from_its_spacing() {
    needs_reference!("loop_number_from_a_tangle_equals_loop_number_from_its_spacing");
    let dir = common::scratch("gait-tangle");
    let tracks = dir.join("tracks.csv");
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/example_tangle.json");
    run(&[
        "synth-tracks",
        "--alpha",
        "20",
        "--lambda",
        "4.7",
        "--speed",
        "10",
        "--fps",
        "500",
        "--duration",
        "2",
        "--count",
        "3",
        "--seed",
        "5",
        "--out",
        tracks.to_str().unwrap(),
    ]);
    let t = tanglekit::io::load_tangle(fixture.as_ref(), &Default::default()).unwrap();
    let l = tanglekit::geometry::spacing::tangle_spacing(&t)
        .unwrap()
        .spacing;
    let a = dir.join("a");
    let b = dir.join("b");
    run(&[
        "fit-gait",
        tracks.to_str().unwrap(),
        "--tangle",
        fixture,
        "--out",
        a.to_str().unwrap(),
    ]);
    run(&[
        "fit-gait",
        tracks.to_str().unwrap(),
        "--ell",
        &format!("{l:.17e}"),
        "--out",
        b.to_str().unwrap(),
    ]);
    let ja: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("gait.json")).unwrap()).unwrap();
    let jb: serde_json::Value =
        serde_json::from_slice(&std::fs::read(b.join("gait.json")).unwrap()).unwrap();
    let tracks_a = ja["tracks"].as_array().unwrap();
    assert_eq!(tracks_a.len(), 3);
    for (ta, tb) in tracks_a.iter().zip(jb["tracks"].as_array().unwrap()) {
        for m in ["paper", "likelihood"] {
            let (ra, rb) = (
                ta[m]["loop_number"].as_f64().unwrap(),
                tb[m]["loop_number"].as_f64().unwrap(),
            );
            assert!((ra - rb).abs() <= 1e-12 * rb.abs(), "{m}: {ra} vs {rb}");
            // And R really is v / (alpha l).
            let (v, al) = (
                ta[m]["speed"].as_f64().unwrap(),
                ta[m]["alpha"].as_f64().unwrap(),
            );
            assert!(
                (ra - v / (al * l)).abs() <= 1e-9 * ra.abs(),
                "{m}: R {ra} vs {}",
                v / (al * l)
            );
        }
    }
    // A tangle not in mm is refused with the fix named.
    let sim = common::reference("8_worms.mat");
    let o = Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .args([
            "fit-gait",
            tracks.to_str().unwrap(),
            "--tangle",
            sim.to_str().unwrap(),
            "--out",
            dir.join("c").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--ell"));
}
