//! Tangle JSON (with its non-finite-token pre-pass): never panic; what is accepted
//! (a `Tangle` is valid by construction) has finite coordinates.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let p = Path::new("fuzz.json");
        if let Ok(t) = tanglekit::io::json::parse_tangle(text, p) {
            assert!(t
                .worms()
                .iter()
                .flat_map(|w| &w.points)
                .all(|q| q.iter().all(|c| c.is_finite())));
        }
    }
});
