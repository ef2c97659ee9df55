//! Bad input through the command line, as a user meets it: every case must exit with
//! status 1 (never a panic's 101), name the file at fault in one message without parser
//! internals, and leave no output directory that looks complete.
#![cfg(feature = "cli")] // runs the binary; nothing here without it
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use tanglekit::io::mat::{write_arrays, MatArray};

struct Case {
    name: &'static str,
    args: Vec<String>,
    /// The file the message must name (its file name is enough).
    names: String,
    /// Further words the message must hold (the place or the fix).
    says: Vec<&'static str>,
    /// The file whose presence would make the output directory look complete.
    complete_marker: Option<PathBuf>,
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// W0 data for `n_worms` gently curved worms of `n` points 0.6 apart.
fn w0(n_worms: usize, n: usize) -> Vec<f64> {
    let rows = 3 * n_worms;
    let mut d = vec![0.0; rows * n];
    for k in 0..n_worms {
        for c in 0..n {
            let a = 0.05 * c as f64;
            d[3 * k + rows * c] = 12.0 * a.sin();
            d[3 * k + 1 + rows * c] = 12.0 * (1.0 - a.cos()) + 2.0 * k as f64;
            d[3 * k + 2 + rows * c] = 1.0;
        }
    }
    d
}

fn cases(d: &Path) -> Vec<Case> {
    let mut v = Vec::new();
    let out = |n: &str| d.join(format!("out-{n}"));

    // A transposed W0 (8 worms of 42 points stored 42 x 24).
    let good = w0(8, 42);
    let mut flipped = vec![0.0; good.len()];
    for r in 0..24 {
        for c in 0..42 {
            flipped[c + 42 * r] = good[r + 24 * c];
        }
    }
    let tr = d.join("transposed.mat");
    write_arrays(
        &tr,
        &[MatArray {
            name: "W0",
            dims: vec![42, 24],
            data: &flipped,
        }],
    )
    .unwrap();
    v.push(Case {
        name: "transposed W0",
        args: vec![
            "analyze".into(),
            s(&tr),
            "--worm-radius".into(),
            "0.3".into(),
            "--out".into(),
            s(&out("tr")),
        ],
        names: "transposed.mat".into(),
        says: vec!["looks transposed", "W0 = W0.'"],
        complete_marker: Some(out("tr").join("analysis.json")),
    });

    // A negative container radius.
    let disk = d.join("disk.mat");
    let data = w0(2, 10);
    write_arrays(
        &disk,
        &[
            MatArray {
                name: "W0",
                dims: vec![6, 10],
                data: &data,
            },
            MatArray {
                name: "diskR",
                dims: vec![1, 1],
                data: &[-5.0],
            },
        ],
    )
    .unwrap();
    v.push(Case {
        name: "negative diskR",
        args: vec![
            "analyze".into(),
            s(&disk),
            "--worm-radius".into(),
            "0.3".into(),
            "--out".into(),
            s(&out("disk")),
        ],
        names: "disk.mat".into(),
        says: vec!["diskR", "-5"],
        complete_marker: Some(out("disk").join("analysis.json")),
    });

    // Not a MAT-file at all.
    let junk = d.join("junk.mat");
    std::fs::write(
        &junk,
        b"this is a text file, not MATLAB data at all; it is long enough",
    )
    .unwrap();
    v.push(Case {
        name: "junk .mat",
        args: vec!["info".into(), s(&junk)],
        names: "junk.mat".into(),
        says: vec!["not a MATLAB MAT-file", "-v7"],
        complete_marker: None,
    });

    // JSON cut short, and JSON with a negative radius.
    let cut = d.join("cut.json");
    std::fs::write(
        &cut,
        r#"{"format": "tanglekit-tangle", "version": 1, "worms": [{"id": 0, "poi"#,
    )
    .unwrap();
    v.push(Case {
        name: "truncated JSON",
        args: vec!["analyze".into(), s(&cut), "--out".into(), s(&out("cut"))],
        names: "cut.json".into(),
        says: vec!["line 1, column"],
        complete_marker: Some(out("cut").join("analysis.json")),
    });
    let neg = d.join("neg.json");
    std::fs::write(
        &neg,
        r#"{"format": "tanglekit-tangle", "version": 1, "units": "mm", "worm_radius": -1,
            "worms": [{"id": 0, "points": [[0,0,0],[1,0,0],[2,0,1]]}]}"#,
    )
    .unwrap();
    v.push(Case {
        name: "negative radius",
        args: vec!["analyze".into(), s(&neg), "--out".into(), s(&out("neg"))],
        names: "neg.json".into(),
        says: vec!["worm_radius", "-1"],
        complete_marker: Some(out("neg").join("analysis.json")),
    });

    // A CSV with a bad radius comment.
    let csvr = d.join("radius.csv");
    std::fs::write(
        &csvr,
        "# worm_radius: big\nworm,x,y,z\n0,0,0,0\n0,1,0,0\n0,2,0,1\n",
    )
    .unwrap();
    v.push(Case {
        name: "CSV radius comment",
        args: vec!["info".into(), s(&csvr)],
        names: "radius.csv".into(),
        says: vec!["line 1", "worm_radius", "'big'"],
        complete_marker: None,
    });

    // A volume given where a tangle is read.
    let nii = d.join("scan.nii.gz");
    std::fs::write(&nii, b"not really").unwrap();
    v.push(Case {
        name: "volume as tangle",
        args: vec!["info".into(), s(&nii)],
        names: "scan.nii.gz".into(),
        says: vec!["NIfTI volume", "tanglekit reconstruct"],
        complete_marker: None,
    });

    // A params value of the wrong type names its key.
    let tangle = d.join("ok.json");
    std::fs::write(
        &tangle,
        r#"{"format": "tanglekit-tangle", "version": 1, "units": "sim", "worm_radius": 0.3,
            "worms": [{"id": 0, "points": [[0,0,0.4],[0.6,0,0.4],[1.2,0,0.4],[1.8,0,0.4]]},
                      {"id": 1, "points": [[0,2,0.4],[0.6,2,0.4],[1.2,2,0.4],[1.8,2,0.4]]}]}"#,
    )
    .unwrap();
    let params = d.join("bad.toml");
    std::fs::write(&params, "steps = 10\ne = \"big\"\n").unwrap();
    v.push(Case {
        name: "params type",
        args: vec![
            "simulate".into(),
            "--from-tangle".into(),
            s(&tangle),
            "--params".into(),
            s(&params),
            "--out".into(),
            s(&out("params")),
        ],
        names: "bad.toml".into(),
        says: vec!["key 'e'", "\"big\""],
        complete_marker: Some(out("params").join("summary.json")),
    });
    let syntax = d.join("syntax.toml");
    std::fs::write(&syntax, "steps = = 10\n").unwrap();
    v.push(Case {
        name: "params syntax",
        args: vec![
            "simulate".into(),
            "--from-tangle".into(),
            s(&tangle),
            "--params".into(),
            s(&syntax),
            "--out".into(),
            s(&out("syntax")),
        ],
        names: "syntax.toml".into(),
        says: vec!["TOML"],
        complete_marker: Some(out("syntax").join("summary.json")),
    });

    // Tracks that are not tracks.
    let tracks = d.join("tracks.csv");
    std::fs::write(&tracks, "a,b,c\n1,2,3\n").unwrap();
    v.push(Case {
        name: "tracks without columns",
        args: vec![
            "fit-gait".into(),
            s(&tracks),
            "--out".into(),
            s(&out("gait")),
        ],
        names: "tracks.csv".into(),
        says: vec![],
        complete_marker: Some(out("gait").join("gait.json")),
    });

    // A file that is not there.
    let missing = d.join("missing.json");
    v.push(Case {
        name: "missing file",
        args: vec![
            "analyze".into(),
            s(&missing),
            "--out".into(),
            s(&out("missing")),
        ],
        names: "missing.json".into(),
        says: vec![],
        complete_marker: Some(out("missing").join("analysis.json")),
    });

    // A garbage volume.
    let vol = d.join("garbage.nii");
    std::fs::write(&vol, vec![7u8; 400]).unwrap();
    v.push(Case {
        name: "garbage volume",
        args: vec![
            "reconstruct".into(),
            s(&vol),
            "--out".into(),
            s(&out("rec")),
        ],
        names: "garbage.nii".into(),
        says: vec![],
        complete_marker: Some(out("rec").join("tangle.json")),
    });

    // An ensemble plan with a misspelt parameter: refused before any member runs.
    let plan = d.join("typo_plan.toml");
    let fixture = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/eight_worms_sim.json");
    std::fs::write(
        &plan,
        format!(
            "[base]\nfrom_tangle = {:?}\nsteps = 10\n[vary]\nalhpa = [1.0, 2.0]\n",
            s(&fixture)
        ),
    )
    .unwrap();
    v.push(Case {
        name: "ensemble plan with an unknown key",
        args: vec![
            "ensemble".into(),
            "run".into(),
            s(&plan),
            "--out".into(),
            s(&out("ens")),
        ],
        names: "typo_plan.toml".into(),
        says: vec!["member 0000-alhpa1", "alhpa"],
        complete_marker: Some(out("ens").join("ensemble.csv")),
    });
    v
}

#[test]
fn bad_inputs_fail_cleanly_naming_the_file() {
    let d = common::scratch("cli-bad-input");
    for c in cases(&d) {
        let o = Command::new(env!("CARGO_BIN_EXE_tanglekit"))
            .args(&c.args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(1),
            "{}: exit {:?}: {err}",
            c.name,
            o.status
        );
        assert!(!err.contains("panicked"), "{}: {err}", c.name);
        assert!(
            err.contains(&c.names),
            "{}: message does not name {}: {err}",
            c.name,
            c.names
        );
        for w in &c.says {
            assert!(err.contains(w), "{}: message lacks '{w}': {err}", c.name);
        }
        // No parser internals (Rust debug output of error enums) in what users read.
        for internal in ["ParseError(", "Error {", "kind:", "code: Tag"] {
            assert!(
                !err.contains(internal),
                "{}: internals in message: {err}",
                c.name
            );
        }
        assert!(
            err.lines().count() <= 3,
            "{}: message is {} lines: {err}",
            c.name,
            err.lines().count()
        );
        if let Some(m) = &c.complete_marker {
            assert!(
                !m.exists(),
                "{}: {} exists after a failed run",
                c.name,
                m.display()
            );
        }
    }
}
