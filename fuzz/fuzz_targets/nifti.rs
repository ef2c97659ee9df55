//! NIfTI-1/2 label volumes through the file reader (it sniffs gzip from the bytes):
//! never panic, and header sizes are checked against the file before allocation.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = std::env::temp_dir().join(format!("tanglekit-fuzz-nifti-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let p = dir.join("v.nii");
    if std::fs::write(&p, data).is_ok() {
        let _ = tanglekit::reconstruct::nifti::read_labels(&p);
    }
});
