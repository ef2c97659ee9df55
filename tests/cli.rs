//! The binary: bad input gives a nonzero exit, a message naming the file, and no
//! output file; generate and convert round-trip.
#![cfg(feature = "cli")] // runs the binary; nothing here without it
mod common;

use std::path::Path;
use std::process::Command;

fn tk(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .args(args)
        .output()
        .expect("run tanglekit")
}

fn only_files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn bad_file_fails_cleanly_and_leaves_no_output() {
    let d = common::scratch("cli-bad");
    let bad = d.join("bad.csv");
    std::fs::write(&bad, "worm,x,y,z\n1,0,0,0\n1,0,0,1\n1,0,NaN,2\n").unwrap();
    for out in ["out.json", "out.vtk", "out.csv", "out.mat"] {
        let o = tk(&[
            "convert",
            bad.to_str().unwrap(),
            d.join(out).to_str().unwrap(),
        ]);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("bad.csv") && err.contains("line 4") && err.contains("worm 1"),
            "{err}"
        );
    }
    let o = tk(&["info", bad.to_str().unwrap()]);
    assert!(!o.status.success());
    // unwritable output format is refused before reading
    let good = d.join("good.csv");
    std::fs::write(&good, "worm,x,y,z\n1,0,0,0\n1,0,0,1\n1,0,0.5,2\n").unwrap();
    let o = tk(&[
        "convert",
        good.to_str().unwrap(),
        d.join("out.txt").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains(".txt"));
    // too dense a request fails with a message and writes nothing
    let o = tk(&[
        "generate",
        "--worms",
        "300",
        "--length",
        "10",
        "--density",
        "0.7",
        "--max-attempts",
        "2",
        "--out",
        d.join("dense.json").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("too dense"));
    assert_eq!(
        only_files(&d),
        vec!["bad.csv".to_string(), "good.csv".to_string()]
    );
}

#[test]
fn generate_then_convert_round_trips() {
    let d = common::scratch("cli-gen");
    let j = d.join("g.json");
    let o = tk(&[
        "generate",
        "--worms",
        "12",
        "--length",
        "8",
        "--density",
        "0.15",
        "--worm-radius",
        "0.25",
        "--persistence",
        "3",
        "--seed",
        "11",
        "--out",
        j.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = tanglekit::io::load_tangle(&j, &Default::default()).unwrap();
    assert_eq!(t.n_worms(), 12);
    assert_eq!(t.worm_radius(), Some(0.25));
    assert!(t.worms().iter().all(|w| w.points.len() == 17));
    assert_eq!(tanglekit::generate::check_no_overlap(&t, 0.5 * 0.95), None);
    let png = image::open(d.join("g.png"))
        .expect("generate draws g.png")
        .to_rgb8();
    // Sized to the data: two views of the cubic box and the clearance histogram.
    let (w, h) = png.dimensions();
    assert!(
        (1200..=1700).contains(&w) && (450..=800).contains(&h),
        "{w} x {h}"
    );
    let coloured = png
        .pixels()
        .filter(|p| p.0.iter().max() != p.0.iter().min())
        .count();
    assert!(coloured > 10_000, "only {coloured} coloured pixels");
    // same seed, same bytes
    let j2 = d.join("g2.json");
    let o = tk(&[
        "generate",
        "--worms",
        "12",
        "--length",
        "8",
        "--density",
        "0.15",
        "--worm-radius",
        "0.25",
        "--persistence",
        "3",
        "--seed",
        "11",
        "--out",
        j2.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert_eq!(std::fs::read(&j).unwrap(), std::fs::read(&j2).unwrap());
    // json -> csv -> mat -> vtk -> json keeps every coordinate exactly
    let csv = d.join("g.csv");
    let mat = d.join("g.mat");
    let vtk = d.join("g.vtk");
    let back = d.join("back.json");
    for (a, b) in [(&j, &csv), (&csv, &mat), (&mat, &vtk), (&vtk, &back)] {
        let o = tk(&[
            "convert",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--worm-radius",
            "0.25",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let b = tanglekit::io::load_tangle(&back, &Default::default()).unwrap();
    let pts = |t: &tanglekit::Tangle| {
        t.worms()
            .iter()
            .map(|w| w.points.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(pts(&b), pts(&t));
    assert_eq!(b.worm_radius(), Some(0.25));
    // .vtp is an output format only
    let vtp = d.join("g.vtp");
    let o = tk(&["convert", j.to_str().unwrap(), vtp.to_str().unwrap()]);
    assert!(o.status.success());
    let text = std::fs::read_to_string(&vtp).unwrap();
    assert!(text.contains("NumberOfPoints=\"204\"") && text.contains("NumberOfLines=\"12\""));
    let o = tk(&["info", vtp.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not read back"));
}
