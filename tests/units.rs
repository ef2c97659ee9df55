//! Units and worm radius travel with the data through every format, no conversion
//! invents a unit, and a radius that cannot belong to the points is said.
// Helpers and imports shared with the tests that run the binary (feature `cli`).
#![cfg_attr(not(feature = "cli"), allow(unused))]
mod common;

use std::process::Command;
use tanglekit::io::{load_tangle, save_tangle, LoadOptions};
use tanglekit::{Tangle, Units, Worm, P3};

#[cfg(feature = "cli")]
fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tanglekit"))
}

/// Two gently bent worms 2.2 h apart (touching at r = 1.25 h), `n` points 2h apart.
fn pair(h: f64, units: Units) -> Tangle {
    let worm = |k: usize| {
        Worm::new(
            k,
            (0..20)
                .map(|i| {
                    let s = 2.0 * h * i as f64;
                    P3::new(s, 2.2 * h * k as f64 + 0.1 * h * (s / (5.0 * h)).sin(), h)
                })
                .collect(),
        )
    };
    Tangle::new(vec![worm(0), worm(1), worm(2)], Some(h), units).unwrap()
}

#[test]
fn every_format_keeps_units_and_radius() {
    let d = common::scratch("units-formats");
    for units in [Units::Mm, Units::Um, Units::Sim, Units::Px] {
        let t = pair(0.3, units.clone());
        for ext in ["json", "csv", "vtk"] {
            let p = d.join(format!("t-{units}.{ext}"));
            save_tangle(&t, &p).unwrap();
            let back = load_tangle(&p, &LoadOptions::default()).unwrap();
            assert_eq!(*back.units(), units, "{ext}");
            assert_eq!(back.worm_radius(), Some(0.3), "{ext} {units}");
        }
        // .mat stores neither, as the authors' files: it reads as simulation units
        // without a radius, which is what those files are.
        let p = d.join(format!("t-{units}.mat"));
        save_tangle(&t, &p).unwrap();
        let back = load_tangle(&p, &LoadOptions::default()).unwrap();
        assert_eq!((back.units(), back.worm_radius()), (&Units::Sim, None));
    }
}

#[test]
fn a_plain_csv_has_no_unit_and_fit_gait_refuses_to_guess() {
    let d = common::scratch("units-plain-csv");
    let p = d.join("plain.csv");
    let mut s = String::from("worm,x,y,z\n");
    for k in 0..3 {
        for i in 0..10 {
            s.push_str(&format!("{k},{},{},0.3\n", 0.6 * i as f64, 0.7 * k as f64));
        }
    }
    std::fs::write(&p, s).unwrap();
    let t = load_tangle(&p, &LoadOptions::default()).unwrap();
    assert_eq!(
        (t.units().clone(), t.worm_radius()),
        (Units::Unspecified, None)
    );
    let e = tanglekit::geometry::spacing::tangle_spacing_mm(&t, &p)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("plain.csv") && e.contains("unspecified") && e.contains("--ell"),
        "{e}"
    );
    // The same points in um give l in mm, converted (not refused): the two-ended l of
    // three parallel rods 0.7 apart is 0.7 (each end's nearest other worm).
    let mut um = t.clone();
    um.set_units(Units::Um);
    let l = tanglekit::geometry::spacing::tangle_spacing_mm(&um, &p).unwrap();
    assert!((l - 0.7e-3).abs() < 1e-9, "{l}");
}

#[cfg(feature = "cli")]
#[test]
fn converting_simulation_units_to_csv_keeps_them() {
    // The case: convert 8_worms.mat w.csv, then info w.csv said mm.
    let d = common::scratch("units-convert");
    let mat = d.join("w.mat");
    save_tangle(&pair(0.3, Units::Sim), &mat).unwrap();
    let csv = d.join("w.csv");
    let out = bin().arg("convert").arg(&mat).arg(&csv).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info = bin().arg("info").arg(&csv).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v["units"], "sim", "{v}");
    let fit = bin()
        .args(["fit-gait", "tracks-not-needed.csv", "--tangle"])
        .arg(&csv)
        .arg("--out")
        .arg(d.join("gait"))
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&fit.stderr);
    assert!(!fit.status.success());
    assert!(
        e.contains("w.csv") && e.contains("'sim'") && e.contains("--ell"),
        "{e}"
    );
}

#[test]
fn a_radius_in_other_units_than_the_points_is_a_warning() {
    // Points 2 x 0.03 apart with a radius of 0.3: each worm is under 4 radii long and
    // the worms, 0.066 apart, interpenetrate.
    let t = pair(0.03, Units::Mm);
    let mut wrong = t.clone();
    wrong.set_worm_radius(Some(0.3)).unwrap();
    let ok = tanglekit::analysis::analyze(&t, &Default::default()).unwrap();
    assert!(ok.warnings.is_empty(), "{:?}", ok.warnings);
    let bad = tanglekit::analysis::analyze(&wrong, &Default::default()).unwrap();
    assert_eq!(bad.warnings.len(), 2, "{:?}", bad.warnings);
    assert!(bad.warnings[0].contains("radii long"), "{:?}", bad.warnings);
    assert!(
        bad.warnings[1].contains("3 of 3 worm pairs"),
        "{:?}",
        bad.warnings
    );
}

#[cfg(feature = "cli")]
#[test]
fn no_rescale_with_a_different_radius_is_an_error() {
    let d = common::scratch("units-norescale");
    let p = d.join("h01.json");
    save_tangle(&pair(0.1, Units::Mm), &p).unwrap();
    let out = bin()
        .args(["simulate", "--no-rescale", "--steps", "10", "--from-tangle"])
        .arg(&p)
        .arg("--out")
        .arg(d.join("run"))
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        e.contains("h = 0.1") && e.contains("h = 0.3") && e.contains("--no-rescale"),
        "{e}"
    );
    // At the preset's radius the same flag is fine.
    let p3 = d.join("h03.json");
    save_tangle(&pair(0.3, Units::Sim), &p3).unwrap();
    let ok = bin()
        .args([
            "simulate",
            "--no-rescale",
            "--no-images",
            "--steps",
            "10",
            "--frames",
            "1",
        ])
        .arg("--from-tangle")
        .arg(&p3)
        .arg("--out")
        .arg(d.join("run3"))
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
}

#[test]
fn unit_names_read_as_written_in_files() {
    for (s, u) in [
        ("mm", Units::Mm),
        (" MM ", Units::Mm),
        ("micron", Units::Um),
        ("µm", Units::Um),
        ("sim", Units::Sim),
        ("pixel", Units::Px),
        ("", Units::Unspecified),
        ("furlong", Units::Other("furlong".into())),
    ] {
        assert_eq!(Units::from(s), u, "{s:?}");
        // and the written name reads back as the same unit
        assert_eq!(Units::from(u.name()), u);
    }
    assert_eq!(Units::Sim.implied_worm_radius(), Some(0.3));
    assert_eq!(Units::Mm.implied_worm_radius(), None);
    assert_eq!(Units::Um.to_mm(), Some(1e-3));
}
