//! Mutation fuzzing of the byte-level volume and VTK readers (issue 13, item 2): small
//! valid files written by the project's own writers, truncated at every byte offset,
//! bit-flipped by a seeded RNG, and given huge dimensions, offsets and counts. Every
//! read must return (an error or a volume), never panic, and never ask the allocator
//! for more than the input can justify; a reader that does not hang is one that returns.
//!
//! Allocation is watched by a global allocator that records, per thread, the largest
//! single request: a reservation sized from a hostile header is one huge request, which
//! this catches even when the allocation fails and the reader handles the failure.

mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use tanglekit::io::{load_tangle, LoadOptions};
use tanglekit::reconstruct::{self, read_labels, VoxelizeOptions};
use tanglekit::tangle::{Tangle, Worm, P3};

struct Watching;

thread_local! {
    static BIGGEST: Cell<usize> = const { Cell::new(0) };
}

fn note(n: usize) {
    let _ = BIGGEST.try_with(|b| {
        if n > b.get() {
            b.set(n)
        }
    });
}

unsafe impl GlobalAlloc for Watching {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note(l.size());
        System.alloc(l)
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        note(l.size());
        System.alloc_zeroed(l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        note(new);
        System.realloc(p, l, new)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
}

#[global_allocator]
static WATCHING: Watching = Watching;

/// Largest allocation a read of `len` input bytes may make: the decompressed size
/// (gzip inflates at most 1032-fold) times a constant for the per-voxel lists, plus
/// a fixed allowance for paths, messages and buffers.
fn allowed(len: usize, gz: bool) -> usize {
    let bytes = if gz { len * 1032 } else { len };
    32 * bytes + (1 << 20)
}

/// Outcome of one read: Ok, or the error text.
type Outcome = std::result::Result<(), String>;

/// Write `bytes` to `path`, run `read` on it, and check it neither panicked nor made
/// an allocation beyond [`allowed`]. `what` says which mutation, for the failure.
fn survive(
    path: &Path,
    bytes: &[u8],
    gz: bool,
    what: &str,
    read: &dyn Fn(&Path) -> Outcome,
) -> Outcome {
    std::fs::write(path, bytes).unwrap();
    BIGGEST.with(|b| b.set(0));
    let r = catch_unwind(AssertUnwindSafe(|| read(path)));
    let biggest = BIGGEST.with(|b| b.get());
    let Ok(outcome) = r else {
        panic!("{what}: the reader panicked")
    };
    let limit = allowed(bytes.len(), gz);
    assert!(
        biggest <= limit,
        "{what}: one allocation of {biggest} bytes for {} input bytes (limit {limit})",
        bytes.len()
    );
    outcome
}

fn nifti_read(p: &Path) -> Outcome {
    read_labels(p).map(|_| ()).map_err(|e| e.to_string())
}

fn vtk_read(p: &Path) -> Outcome {
    load_tangle(p, &LoadOptions::default())
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// Two short worms, voxelized coarsely: a valid label volume of about 1.4 KB.
fn small_tangle() -> Tangle {
    let a = vec![
        P3::new(0.0, 0.0, 0.0),
        P3::new(0.5, 0.2, 0.1),
        P3::new(1.0, 0.1, 0.3),
    ];
    let b = vec![
        P3::new(0.1, 0.8, 0.2),
        P3::new(0.6, 0.9, 0.0),
        P3::new(1.1, 0.7, 0.1),
    ];
    Tangle::new(vec![Worm::new(0, a), Worm::new(1, b)], Some(0.25), "mm").unwrap()
}

fn small_nifti1(dir: &Path, name: &str) -> Vec<u8> {
    let v = reconstruct::voxelize(
        &small_tangle(),
        &VoxelizeOptions {
            voxel_size: [0.12, 0.12, 0.15],
            margin: 0,
            ..Default::default()
        },
    )
    .unwrap();
    let p = dir.join(name);
    v.write(&p).unwrap();
    std::fs::read(p).unwrap()
}

/// The same volume as NIfTI-2 (540-byte header, 4-byte extension flag, data at 544),
/// built field by field from the little-endian NIfTI-1 file [`small_nifti1`] writes.
fn to_nifti2(v1: &[u8]) -> Vec<u8> {
    let i16_at = |at: usize| i16::from_le_bytes([v1[at], v1[at + 1]]);
    let f32_at = |at: usize| f32::from_le_bytes(v1[at..at + 4].try_into().unwrap()) as f64;
    let mut b = vec![0u8; 544];
    let mut put = |at: usize, bytes: &[u8]| b[at..at + bytes.len()].copy_from_slice(bytes);
    put(0, &540i32.to_le_bytes());
    put(4, b"n+2\0\r\n\x1a\n");
    put(12, &i16_at(70).to_le_bytes());
    put(14, &i16_at(72).to_le_bytes());
    for i in 0..8 {
        put(16 + 8 * i, &(i16_at(40 + 2 * i) as i64).to_le_bytes());
        put(104 + 8 * i, &f32_at(76 + 4 * i).to_le_bytes());
    }
    put(168, &544i64.to_le_bytes());
    put(176, &f32_at(112).to_le_bytes());
    put(184, &f32_at(116).to_le_bytes());
    put(240, &v1[148..228]);
    put(344, &(i16_at(252) as i32).to_le_bytes());
    put(348, &(i16_at(254) as i32).to_le_bytes());
    for i in 0..6 {
        put(352 + 8 * i, &f32_at(256 + 4 * i).to_le_bytes());
    }
    for i in 0..12 {
        put(400 + 8 * i, &f32_at(280 + 4 * i).to_le_bytes());
    }
    put(500, &(v1[123] as i32).to_le_bytes());
    b.extend_from_slice(&v1[352..]);
    b
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    std::io::Write::write_all(&mut e, bytes).unwrap();
    e.finish().unwrap()
}

/// Every prefix of `bytes`, then `flips` random 1-3 bit flips (most in the first
/// `header` bytes, where one bit changes the meaning of everything after it).
fn truncate_and_flip(
    path: &Path,
    bytes: &[u8],
    gz: bool,
    header: usize,
    flips: usize,
    seed: u64,
    read: &dyn Fn(&Path) -> Outcome,
) -> usize {
    let mut ok = 0;
    for cut in 0..bytes.len() {
        let what = format!("{} cut at {cut}", path.display());
        let _ = survive(path, &bytes[..cut], gz, &what, read);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for n in 0..flips {
        let mut b = bytes.to_vec();
        let mut flipped = Vec::new();
        for _ in 0..rng.gen_range(1..=3) {
            let at = if rng.gen_bool(0.7) {
                rng.gen_range(0..header.min(b.len()))
            } else {
                rng.gen_range(0..b.len())
            };
            let bit = rng.gen_range(0..8);
            b[at] ^= 1 << bit;
            flipped.push((at, bit));
        }
        let what = format!("{} flip {n}: (byte, bit) {flipped:?}", path.display());
        if survive(path, &b, gz, &what, read).is_ok() {
            ok += 1;
        }
    }
    ok
}

#[test]
fn nifti_truncations_and_bit_flips() {
    let dir = common::scratch("fuzz-nifti");
    let v1 = small_nifti1(&dir, "base.nii");
    assert!(v1.len() > 800 && v1.len() < 4000, "{} bytes", v1.len());
    let v2 = to_nifti2(&v1);
    // The fuzzed files are valid to start with, and NIfTI-2 reads as NIfTI-1 does.
    let base = read_labels(&dir.join("base.nii")).unwrap();
    assert_eq!(base.labels.len(), 2);
    std::fs::write(dir.join("base2.nii"), &v2).unwrap();
    let two = read_labels(&dir.join("base2.nii")).unwrap();
    assert_eq!((two.labels, two.affine), (base.labels, base.affine));

    let read = &nifti_read;
    // Flipped files that still read are mostly data flips and harmless header fields.
    let ok1 = truncate_and_flip(&dir.join("f1.nii"), &v1, false, 352, 1500, 1, read);
    let ok2 = truncate_and_flip(&dir.join("f2.nii"), &v2, false, 544, 1500, 2, read);
    assert!(ok1 > 100 && ok2 > 100, "{ok1} {ok2}");
    for (name, raw) in [("f1.nii.gz", &v1), ("f2.nii.gz", &v2)] {
        let z = gzip(raw);
        truncate_and_flip(&dir.join(name), &z, true, z.len(), 300, 3, read);
    }
    // A .hdr/.img pair: every truncation of either half.
    let mut hdr = v1[..348].to_vec();
    hdr[344..348].copy_from_slice(b"ni1\0");
    hdr[108..112].copy_from_slice(&0f32.to_le_bytes());
    std::fs::write(dir.join("pair.img"), &v1[352..]).unwrap();
    truncate_and_flip(&dir.join("pair.hdr"), &hdr, false, 348, 500, 4, read);
    std::fs::write(dir.join("pair.hdr"), &hdr).unwrap();
    assert!(read_labels(&dir.join("pair.hdr")).is_ok());
    truncate_and_flip(&dir.join("pair.img"), &v1[352..], false, 0, 0, 5, read);
}

/// Header fields set to extreme values, one at a time: each read errors or succeeds.
#[test]
fn nifti_huge_dims_offsets_and_bitpix() {
    let dir = common::scratch("fuzz-nifti-huge");
    let v1 = small_nifti1(&dir, "base.nii");
    let v2 = to_nifti2(&v1);
    let p = dir.join("huge.nii");
    let mut n_err = 0;
    let mut check = |b: &[u8], what: String| {
        if survive(&p, b, false, &what, &nifti_read).is_err() {
            n_err += 1;
        }
    };
    let i16s = [0i16, -1, 1, 8, i16::MIN, i16::MAX, 16, 2304, 1536, 32, 128];
    let f32s = [
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MAX,
        -1.0,
        1e30,
        353.5,
        v1.len() as f32,
        0.0,
    ];
    // NIfTI-1: dim[0..8], datatype, bitpix (i16); pixdim, vox_offset, scl (f32);
    // qform/sform codes; quaternion and srow.
    let shorts: Vec<usize> = (0..8)
        .map(|i| 40 + 2 * i)
        .chain([70, 72, 252, 254])
        .collect();
    for &at in &shorts {
        for v in i16s {
            let mut b = v1.clone();
            b[at..at + 2].copy_from_slice(&v.to_le_bytes());
            check(&b, format!("NIfTI-1 i16 at {at} = {v}"));
        }
    }
    let floats: Vec<usize> = (76..124)
        .step_by(4)
        .filter(|&a| a != 120)
        .chain((256..328).step_by(4))
        .collect();
    for &at in &floats {
        for v in f32s {
            let mut b = v1.clone();
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            check(&b, format!("NIfTI-1 f32 at {at} = {v}"));
        }
    }
    // Every axis at the NIfTI-1 maximum: 2^45 voxels promised by a 1.4 KB file.
    let mut b = v1.clone();
    for i in 1..4 {
        b[40 + 2 * i..42 + 2 * i].copy_from_slice(&i16::MAX.to_le_bytes());
    }
    std::fs::write(&p, &b).unwrap();
    let e = nifti_read(&p).unwrap_err();
    assert!(e.contains("header promises 35181150961663 voxels"), "{e}");
    // NIfTI-2: dims, datatype/bitpix, vox_offset, slope, form codes.
    let i64s = [
        0i64,
        -1,
        1,
        8,
        i64::MIN,
        i64::MAX,
        1 << 31,
        1 << 32,
        1 << 62,
        v2.len() as i64,
    ];
    let longs: Vec<usize> = (0..8).map(|i| 16 + 8 * i).chain([168]).collect();
    for &at in &longs {
        for v in i64s {
            let mut b = v2.clone();
            b[at..at + 8].copy_from_slice(&v.to_le_bytes());
            check(&b, format!("NIfTI-2 i64 at {at} = {v}"));
        }
    }
    for at in [12usize, 14] {
        for v in i16s {
            let mut b = v2.clone();
            b[at..at + 2].copy_from_slice(&v.to_le_bytes());
            check(&b, format!("NIfTI-2 i16 at {at} = {v}"));
        }
    }
    for at in [176usize, 184, 104, 112, 352, 376, 400, 432, 464] {
        for v in f32s {
            let mut b = v2.clone();
            b[at..at + 8].copy_from_slice(&(v as f64).to_le_bytes());
            check(&b, format!("NIfTI-2 f64 at {at} = {v}"));
        }
    }
    for at in [344usize, 348, 500] {
        for v in [i32::MIN, -1, 0, 1, 4, i32::MAX] {
            let mut b = v2.clone();
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            check(&b, format!("NIfTI-2 i32 at {at} = {v}"));
        }
    }
    // A gzip file whose header promises far more than 1032x its size inflates to.
    let mut b = v1.clone();
    b[42..44].copy_from_slice(&i16::MAX.to_le_bytes());
    b[44..46].copy_from_slice(&i16::MAX.to_le_bytes());
    let z = gzip(&b);
    let pz = dir.join("huge.nii.gz");
    let e = survive(&pz, &z, true, "gzip, huge dims", &nifti_read).unwrap_err();
    assert!(
        e.contains("a gzip file of") && e.contains("inflates to at most"),
        "{e}"
    );
    assert!(n_err > 100, "{n_err}");
}

fn small_vtk(dir: &Path) -> Vec<u8> {
    let t = small_tangle();
    let strain: Vec<Vec<f64>> = t
        .worms()
        .iter()
        .map(|w| (0..w.points.len()).map(|i| 0.1 * i as f64).collect())
        .collect();
    let p = dir.join("base.vtk");
    tanglekit::io::vtk::write_vtk(&p, &t, &[("strain", &strain)]).unwrap();
    std::fs::read(p).unwrap()
}

#[test]
fn vtk_truncations_bit_flips_and_huge_counts() {
    let dir = common::scratch("fuzz-vtk");
    let base = small_vtk(&dir);
    let back = load_tangle(&dir.join("base.vtk"), &LoadOptions::default()).unwrap();
    assert_eq!(back.n_worms(), 2);
    let p = dir.join("f.vtk");
    let ok = truncate_and_flip(&p, &base, false, base.len(), 1500, 6, &vtk_read);
    assert!(ok > 100, "{ok}");
    let text = String::from_utf8(base.clone()).unwrap();
    let huge = [
        "99999999999999999",
        "18446744073709551615",
        "4294967296",
        "0",
    ];
    // Every count the parser reads, replaced in turn by each huge value.
    let counts = [
        ("POINTS 6", "POINTS {}"),
        ("LINES 2 8", "LINES {} 8"),
        ("LINES 2 8", "LINES 2 {}"),
        ("\n3 0 1 2", "\n{} 0 1 2"),
        ("CELL_DATA 2", "CELL_DATA {}"),
        ("POINT_DATA 6", "POINT_DATA {}"),
        ("FieldData 1", "FieldData {}"),
        ("strain 1 6", "strain {} 6"),
        ("strain 1 6", "strain 1 {}"),
        ("worm_id int 1", "worm_id int {}"),
    ];
    for (from, to) in counts {
        assert!(text.contains(from), "{from:?} not in the file:\n{text}");
        for h in huge {
            let bad = text.replacen(from, &to.replace("{}", h), 1);
            let what = format!("{from:?} -> {to:?} with {h}");
            let _ = survive(&p, bad.as_bytes(), false, &what, &vtk_read);
        }
    }
    // A cell array shorter than the lines (LINES after CELL_DATA) is an error, not a panic.
    let bad = text.replacen("POINT_DATA 6", "LINES 1 2 1 0\nPOINT_DATA 6", 1);
    let e = survive(
        &p,
        bad.as_bytes(),
        false,
        "LINES after CELL_DATA",
        &vtk_read,
    )
    .unwrap_err();
    assert!(
        e.contains("CELL_DATA worm_id") && e.contains("2 values for 3"),
        "{e}"
    );
    // XML polydata is written, never read back: a clear error.
    std::fs::write(dir.join("t.vtp"), "<VTKFile").unwrap();
    let e = vtk_read(&dir.join("t.vtp")).unwrap_err();
    assert!(e.contains("not read back"), "{e}");
}
