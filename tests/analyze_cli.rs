//! End-to-end checks of `tanglekit analyze` on the authors' tangle.
#![cfg(feature = "cli")] // runs the binary; nothing here without it
mod common;

use serde_json::Value;
use std::process::Command;

fn analyze(args: &[&str], out: &std::path::Path) -> Value {
    let st = Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .arg("analyze")
        .arg(common::reference("21_worms_tangled_IC.mat"))
        .args(["--worm-radius", "0.3", "--out"])
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    serde_json::from_slice(&std::fs::read(out.join("analysis.json")).unwrap()).unwrap()
}

#[test]
fn analyze_reports_the_reference_figures_dense_and_sparse() {
    needs_reference!("analyze_reports_the_reference_figures_dense_and_sparse");
    let dense_dir = common::scratch("analyze-dense");
    let v = analyze(&["--radius-sweep", "0.3:0.375:2"], &dense_dir);
    for key in [
        "n_worms",
        "worm_radius",
        "contact_radius",
        "linking_matrix",
        "min_distance_matrix",
        "contact_link_matrix",
        "total_contact_link_per_worm",
        "mean_degree",
        "tangle_graph_edges",
        "tangle_spacing",
        "radius_sweep",
        "strain_correlation",
        "chirality_correlation",
    ] {
        assert!(v.get(key).is_some(), "analysis.json lacks {key}");
    }
    assert_eq!(v["n_worms"], 21);
    assert!((v["contact_radius"].as_f64().unwrap() - 0.375).abs() < 1e-12);
    // ../shared/reference/README.md: T_c 5.81, <d> 5.14 at r = 1.25 h; 0.58, 0.57 at r = h.
    let tc = v["total_contact_link_per_worm"].as_f64().unwrap();
    let d = v["mean_degree"].as_f64().unwrap();
    assert!(
        (tc - 5.81).abs() < 0.005 && (d - 5.14).abs() < 0.005,
        "T_c {tc}, <d> {d}"
    );
    let sweep = v["radius_sweep"].as_array().unwrap();
    let at_h = &sweep[0];
    assert!((at_h["contact_radius"].as_f64().unwrap() - 0.3).abs() < 1e-12);
    assert!((at_h["total_contact_link_per_worm"].as_f64().unwrap() - 0.58).abs() < 0.005);
    assert!((at_h["mean_degree"].as_f64().unwrap() - 0.57).abs() < 0.005);
    // Dense matrices are symmetric N x N, and cLk = |Lk| exactly where in contact.
    let lk = v["linking_matrix"].as_array().unwrap();
    let clk = v["contact_link_matrix"].as_array().unwrap();
    let dist = v["min_distance_matrix"].as_array().unwrap();
    assert_eq!(lk.len(), 21);
    let mut sum = 0.0;
    for i in 0..21 {
        for j in 0..21 {
            let (l, c, m) = (
                lk[i][j].as_f64().unwrap(),
                clk[i][j].as_f64().unwrap(),
                dist[i][j].as_f64().unwrap(),
            );
            assert_eq!(l, lk[j][i].as_f64().unwrap());
            let want = if i != j && m < 0.75 { l.abs() } else { 0.0 };
            assert_eq!(c, want, "pair {i},{j}");
            sum += c;
        }
    }
    assert!((sum / 21.0 - tc).abs() < 1e-12);
    for f in [
        "contact_matrix.png",
        "contact_link_matrix.png",
        "tangle_graph.png",
        "contact_link_vs_radius.png",
        "contact_link_histogram.png",
        "strain_correlation.png",
        "chirality_correlation.png",
        "tangle_strain.png",
        "tangle_chirality.png",
        "radius_sweep.csv",
        "linking_matrix.csv",
        "tangle_fields.vtk",
    ] {
        assert!(dense_dir.join(f).exists(), "{f} missing");
    }

    // Forcing the sparse path must give the same numbers and a pair list instead.
    let sparse_dir = common::scratch("analyze-sparse");
    let s = analyze(
        &["--radius-sweep", "0.3:0.375:2", "--dense-limit", "5"],
        &sparse_dir,
    );
    assert_eq!(s["linking_matrix"]["format"], "sparse");
    assert_eq!(
        s["total_contact_link_per_worm"],
        v["total_contact_link_per_worm"]
    );
    assert_eq!(s["radius_sweep"], v["radius_sweep"]);
    let pairs = std::fs::read_to_string(sparse_dir.join("pairs.csv")).unwrap();
    assert_eq!(
        pairs.lines().count() - 1,
        s["linking_matrix"]["pairs"].as_u64().unwrap() as usize
    );
    assert!(!sparse_dir.join("linking_matrix.csv").exists());
}

#[test]
fn analyze_without_radius_names_the_fix() {
    needs_reference!("analyze_without_radius_names_the_fix");
    let out = common::scratch("analyze-noradius");
    let st = Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .arg("analyze")
        .arg(common::reference("8_worms.mat"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!st.status.success());
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(
        err.contains("8_worms.mat") && err.contains("--worm-radius"),
        "{err}"
    );
    assert!(!out.join("analysis.json").exists());
}
