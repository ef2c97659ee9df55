//! Tangle CSV (worm,x,y,z with its `#` units/radius header): never panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let p = Path::new("fuzz.csv");
        if let Ok(t) = tanglekit::io::csv::parse_tangle(text, p) {
            if let Some(h) = t.worm_radius() {
                assert!(h.is_finite() && h > 0.0);
            }
        }
    }
});
