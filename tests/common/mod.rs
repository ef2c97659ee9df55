//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// Path of a file in `../shared/reference/` (beside the repository, as in CI).
pub fn reference(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/reference")
        .join(name);
    assert!(
        p.exists(),
        "reference file {} missing: ../shared must sit beside the repository",
        p.display()
    );
    p
}

/// One of the authors' reference tangles (`../shared/reference/NAME`), loaded with
/// worm radius `h`.
pub fn reference_tangle(name: &str, h: f64) -> tanglekit::Tangle {
    tanglekit::io::load_tangle(
        &reference(name),
        &tanglekit::io::LoadOptions {
            worm_radius: Some(h),
            frame: None,
        },
    )
    .unwrap()
}

/// A fresh, empty scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tanglekit-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
