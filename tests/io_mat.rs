mod common;

use tanglekit::io::{load_tangle, mat, LoadOptions};

#[test]
fn reads_the_authors_mat_files_with_their_shapes() {
    needs_reference!("reads_the_authors_mat_files_with_their_shapes");
    for (name, n_worms, disk) in [
        ("8_worms.mat", 8, 21.0),
        ("30_worms.mat", 30, 35.0),
        ("21_worms_tangled_IC.mat", 21, 135.0),
    ] {
        let t = common::reference_tangle(name, 0.3);
        assert_eq!(t.n_worms(), n_worms, "{name}");
        assert!(t.worms().iter().all(|w| w.points.len() == 42), "{name}");
        assert_eq!(mat::disk_radius(&t), Some(disk), "{name}");
        // README: points about 2h apart, every point above the floor z > h.
        for w in t.worms() {
            for s in w.points.windows(2) {
                let d = (s[1] - s[0]).norm();
                assert!((0.5..0.7).contains(&d), "{name}: spacing {d}");
            }
            assert!(
                w.points.iter().all(|p| p.z > 0.3 - 1e-9),
                "{name}: point below the floor"
            );
        }
    }
}

#[test]
fn frame_without_trajectory_is_a_clear_error() {
    needs_reference!("frame_without_trajectory_is_a_clear_error");
    let e = load_tangle(
        &common::reference("8_worms.mat"),
        &LoadOptions {
            worm_radius: Some(0.3),
            frame: Some(2),
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("8_worms.mat") && e.contains("--frame"), "{e}");
}
