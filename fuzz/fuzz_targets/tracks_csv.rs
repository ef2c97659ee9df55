//! Track tables (TrackMate spot CSV or track,t,x,y; comma, semicolon or tab): never panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let _ = tanglekit::gait::tracks::parse_tracks_csv(data, Path::new("fuzz.csv"), &Default::default());
});
