//! MATLAB level-5 files: never panic, and never allocate past the input's size times
//! the inflate bound (the reader checks every size against what remains).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = tanglekit::io::mat5::family(data);
    let _ = tanglekit::io::mat5::parse(data);
});
