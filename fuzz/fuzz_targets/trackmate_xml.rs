//! TrackMate XML, session files and track exports: never panic, linear time.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let _ = tanglekit::gait::tracks::parse_trackmate_xml(
        data,
        Path::new("fuzz.xml"),
        &Default::default(),
    );
});
