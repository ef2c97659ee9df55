//! Legacy VTK polydata: never panic; counts in the file must not size allocations.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = tanglekit::io::vtk::parse_vtk(text, Path::new("fuzz.vtk"));
    }
});
