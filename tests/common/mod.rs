//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::io::Write;
use std::path::PathBuf;

/// The authors' reference directory, `../shared/reference` beside the repository.
fn reference_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/reference")
}

/// Whether the authors' reference tangles are there for the test `test`.
///
/// A clone of the repository alone has no `../shared`; the tests that need the authors'
/// files then skip themselves, and say so on the terminal. The line goes straight to the
/// stderr handle because the harness captures `eprintln!` of passing tests, and a skip
/// that nobody sees is a pass that never happened. `.ci/run` sets
/// `TANGLEKIT_REQUIRE_REFERENCE=1`, which turns a skip into a failure, so CI cannot go
/// green without running them.
pub fn have_reference(test: &str) -> bool {
    if reference_dir().join("README.md").exists() {
        return true;
    }
    if std::env::var_os("TANGLEKIT_REQUIRE_REFERENCE").is_some_and(|v| v == "1") {
        panic!(
            "{test}: ../shared/reference is missing and TANGLEKIT_REQUIRE_REFERENCE=1 \
             forbids skipping; put ../shared beside the repository"
        );
    }
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED {test}: needs the authors' files in ../shared/reference (not present)"
    );
    false
}

/// Return from the calling test, reporting it skipped, when `../shared/reference` is
/// missing (see [`have_reference`]).
#[macro_export]
macro_rules! needs_reference {
    ($name:expr) => {
        if !common::have_reference($name) {
            return;
        }
    };
}

/// Path of a file in `../shared/reference/`. Call [`needs_reference!`] first: this
/// panics when the file is missing.
pub fn reference(name: &str) -> PathBuf {
    let p = reference_dir().join(name);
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
