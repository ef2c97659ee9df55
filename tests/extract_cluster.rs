//! `extract-cluster`: the largest connected component of the contact graph.
// Helpers and imports shared with the tests that run the binary (feature `cli`).
#![cfg_attr(not(feature = "cli"), allow(unused))]

mod common;
use common::scratch;
use tanglekit::{Tangle, Worm, P3};

/// Six straight parallel worms (length 10, h = 0.25) in the plane z = 1, at
/// y = 10, 0, 20, 0.5, 10.5, 1.0: worms 1-3-5 form a chain (0.5 apart, 1 and 5 only
/// through 3), 0-4 a pair, 2 is alone.
fn six_worms() -> Tangle {
    let ys = [10.0, 0.0, 20.0, 0.5, 10.5, 1.0];
    let worms = ys
        .iter()
        .enumerate()
        .map(|(i, &y)| {
            let pts = (0..21).map(|k| P3::new(0.5 * k as f64, y, 1.0)).collect();
            Worm::new(10 * i, pts)
        })
        .collect();
    Tangle::new(worms, Some(0.25), "mm").unwrap()
}

#[test]
fn the_largest_cluster_is_the_chain_of_touching_worms() {
    let t = six_worms();
    // Default radius 1.25 h: touching below 2r = 0.625, so 0.5 apart touch, 1.0 not.
    let (c, rep) = tanglekit::topology::largest_cluster(&t, 1.25 * 0.25).unwrap();
    assert_eq!(rep.kept, [1, 3, 5]);
    assert_eq!(rep.cluster_sizes, [3, 2, 1]);
    assert_eq!(rep.n_clusters, 3);
    let ids: Vec<usize> = c.worms().iter().map(|w| w.id).collect();
    assert_eq!(ids, [10, 30, 50]);
    assert_eq!(c.worms()[2].points, t.worms()[5].points);
    assert_eq!(c.worm_radius(), Some(0.25));
    assert_eq!(c.provenance["largest_cluster"]["worms_kept"], 3);
    // Below 0.25 nothing touches: six singletons, the tie goes to worm 0.
    let (c, rep) = tanglekit::topology::largest_cluster(&t, 0.24).unwrap();
    assert_eq!((rep.kept.clone(), rep.n_clusters), (vec![0], 6));
    assert_eq!(c.worms().len(), 1);
}

#[cfg(feature = "cli")]
#[test]
fn the_cli_writes_a_cluster_that_simulate_starts_from() {
    let dir = scratch("extract-cluster");
    let input = dir.join("six.json");
    tanglekit::io::save_tangle(&six_worms(), &input).unwrap();
    let bin = env!("CARGO_BIN_EXE_tanglekit");
    let out = dir.join("cluster.json");
    let o = std::process::Command::new(bin)
        .arg("extract-cluster")
        .arg(&input)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.starts_with("3 of 6 worms in the largest of 3 clusters"),
        "{s}"
    );
    let c = tanglekit::io::load_tangle(&out, &Default::default()).unwrap();
    assert_eq!(c.n_worms(), 3);
    // 2r = 9.2 joins the pair at y = 10, 10.5 to the chain (9 from y = 1) but not the
    // worm at y = 20 (9.5 away).
    let o = std::process::Command::new(bin)
        .arg("extract-cluster")
        .arg(&input)
        .arg("--out")
        .arg(dir.join("wide.json"))
        .args(["--contact-radius", "4.6"])
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.starts_with("5 of 6 worms in the largest of 2 clusters"),
        "{s}"
    );
    let sim = dir.join("sim");
    let o = std::process::Command::new(bin)
        .arg("simulate")
        .arg("--from-tangle")
        .arg(&out)
        .arg("--out")
        .arg(&sim)
        .args([
            "--steps",
            "20",
            "--frames",
            "1",
            "--no-images",
            "--no-frame-files",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sim.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["worms"], 3);
    // No radius in the file and none given: the error says what to pass.
    let csv = dir.join("six.csv");
    std::fs::write(
        &csv,
        "worm,x,y,z\n0,0,0,1\n0,1,0,1\n0,2,0,1\n1,0,0.5,1\n1,1,0.5,1\n1,2,0.5,1\n",
    )
    .unwrap();
    let o = std::process::Command::new(bin)
        .arg("extract-cluster")
        .arg(&csv)
        .arg("--out")
        .arg(dir.join("x.json"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("six.csv") && e.contains("--contact-radius"),
        "{e}"
    );
}
