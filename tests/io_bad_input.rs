//! Every reader rejects bad files with an error naming the file and the worm and point
//! (or line) at fault, through the public `load_tangle` entry point.
mod common;

use std::path::Path;
use tanglekit::io::mat::{write_arrays, MatArray};
use tanglekit::io::{load_tangle, LoadOptions};

fn load_err(path: &Path) -> String {
    load_tangle(path, &LoadOptions::default())
        .expect_err("bad file must not load")
        .to_string()
}

fn expect(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "error lacks '{p}': {msg}");
    }
}

const HEAD: &str = r#"{"format": "tanglekit-tangle", "version": 1, "units": "mm", "worm_radius": 0.25, "worms": ["#;

fn json_file(dir: &Path, name: &str, worms: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, format!("{HEAD}{worms}]}}")).unwrap();
    p
}

const GOOD: &str = r#"{"id": 0, "points": [[0,0,0],[0.5,0,0],[1,0,0.1]]}"#;

#[test]
fn json_bad_inputs() {
    let d = common::scratch("json-bad");
    let p = d.join("cut.json");
    std::fs::write(&p, &format!("{HEAD}{GOOD}")[..60]).unwrap();
    expect(&load_err(&p), &["cut.json", "line 1, column"]);

    let p = json_file(
        &d,
        "nan.json",
        &format!(r#"{GOOD}, {{"id": 4, "points": [[0,1,0],[0.5,1,0],[1,NaN,0]]}}"#),
    );
    expect(&load_err(&p), &["nan.json", "worm 4", "point 2"]);

    let p = json_file(
        &d,
        "null.json",
        &format!(r#"{GOOD}, {{"id": 4, "points": [[0,1,0],[0.5,null,0],[1,1,0]]}}"#),
    );
    expect(&load_err(&p), &["null.json", "worm 4", "point 1"]);

    let p = json_file(
        &d,
        "two.json",
        &format!(r#"{GOOD}, {{"id": 8, "points": [[0,1,0],[0.5,1,0]]}}"#),
    );
    expect(&load_err(&p), &["two.json", "worm 8", "2 points"]);

    let p = json_file(
        &d,
        "rep.json",
        &format!(r#"{GOOD}, {{"id": 3, "points": [[0,1,0],[0.5,1,0],[0.5,1,0],[1,1,0]]}}"#),
    );
    expect(
        &load_err(&p),
        &["rep.json", "worm 3", "points 1 and 2", "repeated"],
    );

    let p = json_file(&d, "empty.json", "");
    expect(&load_err(&p), &["empty.json", "no worms"]);

    let p = d.join("radius.json");
    std::fs::write(&p, format!(r#"{{"format": "tanglekit-tangle", "version": 1, "worm_radius": -1, "worms": [{GOOD}]}}"#)).unwrap();
    expect(&load_err(&p), &["radius.json", "worm_radius"]);
}

#[test]
fn csv_bad_inputs() {
    let d = common::scratch("csv-bad");
    let cases: [(&str, &str, &[&str]); 5] = [
        (
            "col.csv",
            "worm,x,z\n1,0,0\n",
            &["col.csv", "'y'", "header"],
        ),
        (
            "num.csv",
            "worm,x,y,z\n2,0,0,0\n2,0,0,1\n2,0,oops,2\n",
            &["num.csv", "line 4", "worm 2", "point 2", "oops"],
        ),
        (
            "nan.csv",
            "worm,x,y,z\n2,0,0,0\n2,nan,0,1\n2,0,0,2\n",
            &["nan.csv", "line 3", "worm 2", "point 1"],
        ),
        (
            "two.csv",
            "worm,x,y,z\n1,0,0,0\n1,0,0,1\n1,0,0,2\n9,0,1,0\n9,0,1,1\n",
            &["two.csv", "worm 9", "2 points"],
        ),
        (
            "rep.csv",
            "worm,x,y,z\n1,0,0,0\n1,0,0,1\n1,0,0,1\n",
            &["rep.csv", "worm 1", "points 1 and 2"],
        ),
    ];
    for (name, text, parts) in cases {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        expect(&load_err(&p), parts);
    }
}

#[test]
fn mat_bad_inputs() {
    let d = common::scratch("mat-bad");
    let w = |name: &str, var: &str, dims: Vec<usize>, data: Vec<f64>| {
        let p = d.join(name);
        write_arrays(
            &p,
            &[MatArray {
                name: var,
                dims,
                data: &data,
            }],
        )
        .unwrap();
        p
    };
    // 4 rows is not 3N
    let p = w(
        "rows.mat",
        "W0",
        vec![4, 5],
        (0..20).map(|i| i as f64).collect(),
    );
    expect(&load_err(&p), &["rows.mat", "W0", "[4, 5]", "3N x n"]);
    // 2 points per worm
    let p = w(
        "cols.mat",
        "W0",
        vec![3, 2],
        vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
    );
    expect(&load_err(&p), &["cols.mat", "W0", "3N x n"]);
    // no W0 or W
    let p = w("name.mat", "X", vec![3, 3], vec![0.0; 9]);
    expect(&load_err(&p), &["name.mat", "neither W0 nor W", "X"]);
    // NaN at worm 1, point 2 (rows 3..5, column 2)
    let (rows, n) = (6, 4);
    let mut data: Vec<f64> = (0..rows * n)
        .map(|i| (i % rows) as f64 + (i / rows) as f64 * 0.5)
        .collect();
    data[4 + rows * 2] = f64::NAN;
    let p = w("nan.mat", "W0", vec![rows, n], data.clone());
    expect(
        &load_err(&p),
        &["nan.mat", "worm 1", "point 2", "not finite"],
    );
    // repeated point: worm 0, points 1 and 2 equal
    let mut rep: Vec<f64> = (0..rows * n)
        .map(|i| (i % rows) as f64 + (i / rows) as f64 * 0.5)
        .collect();
    for r in 0..3 {
        rep[r + rows * 2] = rep[r + rows];
    }
    let p = w("rep.mat", "W0", vec![rows, n], rep);
    expect(
        &load_err(&p),
        &["rep.mat", "worm 0", "points 1 and 2", "repeated"],
    );
    // frame out of range of a 3-frame trajectory
    let p = w(
        "traj.mat",
        "W",
        vec![3, 3, 3],
        (0..27).map(|i| i as f64).collect(),
    );
    let e = load_tangle(
        &p,
        &LoadOptions {
            worm_radius: None,
            frame: Some(3),
        },
    )
    .unwrap_err()
    .to_string();
    expect(&e, &["traj.mat", "frame 3", "3 frames"]);
    // not a MAT file at all
    let p = d.join("junk.mat");
    std::fs::write(&p, b"hello").unwrap();
    expect(&load_err(&p), &["junk.mat", "MATLAB"]);
}

#[test]
fn vtk_bad_inputs() {
    let d = common::scratch("vtk-bad");
    let p = d.join("bin.vtk");
    std::fs::write(
        &p,
        "# vtk DataFile Version 3.0\nx\nBINARY\nDATASET POLYDATA\n",
    )
    .unwrap();
    expect(&load_err(&p), &["bin.vtk", "ASCII"]);
    let p = d.join("two.vtk");
    std::fs::write(&p, "# vtk DataFile Version 4.2\nx\nASCII\nDATASET POLYDATA\nPOINTS 2 double\n0 0 0\n1 0 0\nLINES 1 3\n2 0 1\n").unwrap();
    expect(&load_err(&p), &["two.vtk", "worm 0", "2 points"]);
    let p = d.join("range.vtk");
    std::fs::write(&p, "# vtk DataFile Version 4.2\nx\nASCII\nDATASET POLYDATA\nPOINTS 2 double\n0 0 0\n1 0 0\nLINES 1 4\n3 0 1 5\n").unwrap();
    expect(&load_err(&p), &["range.vtk", "point index 5"]);
}

#[test]
fn unknown_extension_is_named() {
    expect(&load_err(Path::new("tangle.xyz")), &["tangle.xyz", ".xyz"]);
}
