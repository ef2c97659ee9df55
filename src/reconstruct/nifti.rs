//! NIfTI-1 and NIfTI-2 label volumes, read straight into per-label voxel lists.
//!
//! A segmented ultrasound volume is mostly background: a 300 x 280 x 140 volume of
//! 12 M voxels holds ~60 k worm voxels. The reader therefore keeps only the foreground
//! voxel indices grouped by label; everything downstream costs O(foreground). The
//! full-size buffers are the decompressed file and, for NIfTI-1, its typed copy in the
//! file's own datatype (never wider than the file).
//!
//! NIfTI-1 (`.nii`, `.nii.gz`, and `.hdr` + `.img` / `.img.gz` pairs) is read with the
//! `nifti` crate: its header parser (byte order from `dim[0]`, as the standard says)
//! and its byte-swapping typed conversion of the voxel data. Around it this module
//! keeps what the crate does not do the way a hostile or unusual file needs:
//!
//! - sizes first. The crate reserves its voxel buffer from `dim` and `bitpix` before
//!   reading a byte, so a corrupt header asks for exabytes, and it sizes the buffer
//!   from `bitpix` while converting by `datatype` (a mismatch of the two is common in
//!   hand-edited files). Here every size is computed from `datatype` with checked
//!   arithmetic and compared with the file length, or for gzip with the most those
//!   compressed bytes can inflate to, before anything is allocated; the stream is then
//!   read with that cap, and the crate gets exactly the bytes it will convert.
//! - gzip by content: the crate decides by the name ending in `.gz`, and `.nii` files
//!   that are gzipped (and the reverse) are common.
//! - the voxel-to-world affine. The crate's `affine()` sits behind a feature that pulls
//!   in a second nalgebra, takes negative (invalid) form codes as valid, and panics on
//!   a negative pixdim or a qfac other than +-1.
//! - errors that name the header field and the fix rather than "invalid format".
//!
//! NIfTI-2 keeps its own header parser and byte scan below: the crate (0.18) reads
//! NIfTI-1 only, and its header and volume types hold 16-bit dimensions, too small for
//! a NIfTI-2 grid. Both byte orders, 3D and 4D with one time point, integer and real
//! datatypes, and `scl_slope` / `scl_inter` scaling are read the same way in both.
//!
//! Voxel to world follows the NIfTI standard's precedence: the sform (method 3) when
//! `sform_code > 0`, else the qform quaternion (method 2) when `qform_code > 0`, else
//! the pixdim scaling (method 1). Lengths are converted to millimetres from
//! `xyzt_units`; files tanglekit writes in other units (the authors' simulation units)
//! record them in `descrip` as `tanglekit units=NAME`.

use crate::error::{Error, Result};
use nalgebra::{Matrix3, Matrix4, Vector3};
use nifti::NiftiType;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

/// A label volume reduced to its foreground: voxel indices per label and the affine
/// that places voxel centres in the world.
#[derive(Debug, Clone)]
pub struct LabelVolume {
    pub path: PathBuf,
    /// Grid size (i, j, k).
    pub dims: [usize; 3],
    /// Voxel index (i, j, k, 1) to world coordinates in `units`.
    pub affine: Matrix4<f64>,
    /// Length unit of the world coordinates ("mm" unless the file says otherwise).
    pub units: String,
    /// Foreground voxels (i, j, k) per label value, in file order.
    pub labels: BTreeMap<i64, Vec<[u32; 3]>>,
    /// Which of sform / qform / pixdim gave the affine.
    pub transform_source: String,
    /// Things the user should know (binary mask split, units assumed, ...).
    pub warnings: Vec<String>,
    /// The volume held one nonzero value: a binary mask (foreground / background),
    /// whose worms [`super::reconstruct_labels`] separates; `labels` then holds its
    /// 26-connected components.
    pub binary_mask: bool,
}

impl LabelVolume {
    /// World position of the centre of voxel (i, j, k).
    pub(crate) fn world(&self, v: [u32; 3]) -> Vector3<f64> {
        let a = &self.affine;
        let (i, j, k) = (v[0] as f64, v[1] as f64, v[2] as f64);
        Vector3::new(
            a[(0, 0)] * i + a[(0, 1)] * j + a[(0, 2)] * k + a[(0, 3)],
            a[(1, 0)] * i + a[(1, 1)] * j + a[(1, 2)] * k + a[(1, 3)],
            a[(2, 0)] * i + a[(2, 1)] * j + a[(2, 2)] * k + a[(2, 3)],
        )
    }

    /// World length of one step along each grid axis (the voxel spacing).
    pub(crate) fn spacing(&self) -> [f64; 3] {
        let a = &self.affine;
        [0, 1, 2].map(|c| Vector3::new(a[(0, c)], a[(1, c)], a[(2, c)]).norm())
    }

    pub fn n_foreground(&self) -> usize {
        self.labels.values().map(|v| v.len()).sum()
    }
}

/// NIfTI datatype codes this reader accepts (integer and real scalars).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dtype {
    U8,
    I8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Dtype {
    fn from_code(code: i64) -> Option<Dtype> {
        Some(match code {
            2 => Dtype::U8,
            4 => Dtype::I16,
            8 => Dtype::I32,
            16 => Dtype::F32,
            64 => Dtype::F64,
            256 => Dtype::I8,
            512 => Dtype::U16,
            768 => Dtype::U32,
            1024 => Dtype::I64,
            1280 => Dtype::U64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Dtype::U8 | Dtype::I8 => 1,
            Dtype::I16 | Dtype::U16 => 2,
            Dtype::I32 | Dtype::U32 | Dtype::F32 => 4,
            Dtype::I64 | Dtype::U64 | Dtype::F64 => 8,
        }
    }
    fn is_float(self) -> bool {
        matches!(self, Dtype::F32 | Dtype::F64)
    }
    fn nifti_type(self) -> NiftiType {
        match self {
            Dtype::U8 => NiftiType::Uint8,
            Dtype::I8 => NiftiType::Int8,
            Dtype::I16 => NiftiType::Int16,
            Dtype::U16 => NiftiType::Uint16,
            Dtype::I32 => NiftiType::Int32,
            Dtype::U32 => NiftiType::Uint32,
            Dtype::I64 => NiftiType::Int64,
            Dtype::U64 => NiftiType::Uint64,
            Dtype::F32 => NiftiType::Float32,
            Dtype::F64 => NiftiType::Float64,
        }
    }
}

/// The header fields the reader needs, in NIfTI-2 widths, from either version.
struct Header {
    dims: Vec<i64>,
    dtype_code: i64,
    pixdim: [f64; 8],
    vox_offset: u64,
    scl_slope: f64,
    scl_inter: f64,
    xyzt_units: i64,
    qform_code: i64,
    sform_code: i64,
    quatern: [f64; 3],
    qoffset: [f64; 3],
    srow: [[f64; 4]; 3],
    descrip: String,
    header_size: usize,
    little: bool,
    /// NIfTI-1 only: the crate's header, which converts the voxel data.
    v1: Option<nifti::NiftiHeader>,
    /// Magic "ni1": the voxels are in a separate `.img` file.
    pair: bool,
}

struct Bytes<'a> {
    b: &'a [u8],
    little: bool,
}

impl Bytes<'_> {
    fn raw<const N: usize>(&self, at: usize) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(&self.b[at..at + N]);
        if !self.little {
            a.reverse();
        }
        a
    }
    fn i16(&self, at: usize) -> i64 {
        i16::from_le_bytes(self.raw(at)) as i64
    }
    fn i32(&self, at: usize) -> i64 {
        i32::from_le_bytes(self.raw(at)) as i64
    }
    fn i64(&self, at: usize) -> i64 {
        i64::from_le_bytes(self.raw(at))
    }
    fn f64(&self, at: usize) -> f64 {
        f64::from_le_bytes(self.raw(at))
    }
}

/// Text of a fixed-width, NUL-padded header field.
fn header_text(s: &[u8]) -> String {
    let end = s.iter().position(|&c| c == 0).unwrap_or(s.len());
    String::from_utf8_lossy(&s[..end]).trim().to_string()
}

/// Parse the header at the start of `b` (at most the first 540 bytes of the file).
fn parse_header(path: &Path, b: &[u8]) -> Result<Header> {
    let bad = |place: &str, problem: String, fix: &str| Error::bad_input(path, place, problem, fix);
    if b.len() < 348 {
        return Err(bad(
            "header",
            format!(
                "file holds {} bytes, a NIfTI header needs at least 348",
                b.len()
            ),
            "the file is truncated or not a NIfTI volume",
        ));
    }
    let le = i32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let be = i32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    let (version, little) = match (le, be) {
        (348, _) => (1, true),
        (_, 348) => (1, false),
        (540, _) => (2, true),
        (_, 540) => (2, false),
        _ => {
            return Err(bad(
                "header (sizeof_hdr)",
                format!("first 4 bytes read {le}, expected 348 (NIfTI-1) or 540 (NIfTI-2)"),
                "this is not a NIfTI file; convert the segmentation to .nii or .nii.gz",
            ))
        }
    };
    let r = Bytes { b, little };
    if version == 1 {
        let magic = &b[344..348];
        if magic != b"n+1\0" && magic != b"ni1\0" {
            return Err(bad(
                "header (magic, byte 344)",
                format!(
                    "magic is {:?}, expected \"n+1\" (or \"ni1\" for a .hdr/.img pair)",
                    String::from_utf8_lossy(magic)
                ),
                "the file is not NIfTI-1 (an ANALYZE 7.5 .hdr/.img pair is not supported)",
            ));
        }
        // The crate takes the byte order from dim[0] (1..7 when read the right way
        // round), this reader from sizeof_hdr; a header where they disagree is corrupt.
        let dim0 = r.i16(40);
        if !(1..=7).contains(&dim0) {
            return Err(bad(
                "header (dim[0])",
                format!("dim[0] = {dim0}, must be 1..7"),
                "the header is corrupt",
            ));
        }
        let h = nifti::NiftiHeader::from_reader(&b[..348]).map_err(|e| {
            bad(
                "header",
                format!("the NIfTI-1 header does not parse: {e}"),
                "the header is corrupt; export the segmentation again",
            )
        })?;
        let srow = [h.srow_x, h.srow_y, h.srow_z].map(|row| row.map(|v| v as f64));
        return Ok(Header {
            dims: h.dim.iter().map(|&d| d as i16 as i64).collect(),
            dtype_code: h.datatype as i64,
            pixdim: h.pixdim.map(|v| v as f64),
            vox_offset: h.vox_offset.max(0.0) as u64,
            scl_slope: h.scl_slope as f64,
            scl_inter: h.scl_inter as f64,
            xyzt_units: h.xyzt_units as i64,
            qform_code: h.qform_code as i64,
            sform_code: h.sform_code as i64,
            quatern: [h.quatern_b, h.quatern_c, h.quatern_d].map(|v| v as f64),
            qoffset: [h.quatern_x, h.quatern_y, h.quatern_z].map(|v| v as f64),
            srow,
            descrip: header_text(&h.descrip),
            header_size: 348,
            little,
            pair: &h.magic == b"ni1\0",
            v1: Some(h),
        });
    }
    if b.len() < 540 {
        return Err(bad(
            "header",
            format!("file holds {} bytes, a NIfTI-2 header needs 540", b.len()),
            "the file is truncated",
        ));
    }
    if &b[4..8] != b"n+2\0" {
        return Err(bad(
            "header (magic, byte 4)",
            format!(
                "magic is {:?}, expected \"n+2\"",
                String::from_utf8_lossy(&b[4..8])
            ),
            "convert the segmentation to a single-file .nii or .nii.gz",
        ));
    }
    let dims = (0..8).map(|i| r.i64(16 + 8 * i)).collect();
    let mut pixdim = [0.0; 8];
    for (i, p) in pixdim.iter_mut().enumerate() {
        *p = r.f64(104 + 8 * i);
    }
    let mut srow = [[0.0; 4]; 3];
    for (row, s) in srow.iter_mut().enumerate() {
        for (c, v) in s.iter_mut().enumerate() {
            *v = r.f64(400 + 32 * row + 8 * c);
        }
    }
    Ok(Header {
        dims,
        dtype_code: r.i16(12),
        pixdim,
        vox_offset: r.i64(168).max(0) as u64,
        scl_slope: r.f64(176),
        scl_inter: r.f64(184),
        xyzt_units: r.i32(500),
        qform_code: r.i32(344),
        sform_code: r.i32(348),
        quatern: [r.f64(352), r.f64(360), r.f64(368)],
        qoffset: [r.f64(376), r.f64(384), r.f64(392)],
        srow,
        descrip: header_text(&b[240..320]),
        header_size: 540,
        little,
        v1: None,
        pair: false,
    })
}

/// Deflate emits at most 258 bytes per 2 bits (a length-258 match), so a gzip stream
/// of n bytes inflates to less than 1032 n: the most a header may promise for it.
const GZ_MAX_RATIO: u64 = 1032;

/// A file opened for reading, gunzipped when it starts with the gzip magic.
struct Opened {
    path: PathBuf,
    len: u64,
    gz: bool,
    reader: Box<dyn Read>,
}

impl Opened {
    fn open(path: &Path) -> Result<Opened> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        let mut buf = BufReader::new(file);
        let head = buf.fill_buf().map_err(|e| Error::io(path, e))?;
        let gz = head.len() >= 2 && head[0] == 0x1f && head[1] == 0x8b;
        let reader: Box<dyn Read> = if gz {
            Box::new(flate2::bufread::MultiGzDecoder::new(buf))
        } else {
            Box::new(buf)
        };
        Ok(Opened {
            path: path.to_path_buf(),
            len,
            gz,
            reader,
        })
    }

    /// The most bytes this file can yield (its length, or the gzip bound).
    fn capacity(&self) -> u64 {
        if self.gz {
            self.len.saturating_mul(GZ_MAX_RATIO)
        } else {
            self.len
        }
    }

    /// Append up to `n` more bytes to `out`; fewer only at the end of the stream.
    fn read_up_to(&mut self, n: u64, out: &mut Vec<u8>) -> Result<()> {
        if !self.gz {
            // n was checked against the file length, so this reservation is justified.
            out.reserve_exact(n.min(self.len) as usize);
        }
        let before = out.len();
        (&mut self.reader).take(n).read_to_end(out).map_err(|e| {
            if self.gz {
                Error::bad_input(
                    &self.path,
                    "gzip stream",
                    format!(
                        "decompression failed after {} bytes: {e}",
                        out.len().saturating_sub(before)
                    ),
                    "the .nii.gz is truncated or corrupt; export it again",
                )
            } else {
                Error::io(&self.path, e)
            }
        })?;
        Ok(())
    }
}

/// The other half of a `.hdr` / `.img` pair: `stem.<ext>` or `stem.<ext>.gz`, whichever
/// exists, for `path` = `stem.<any>[.gz]`.
fn pair_file(path: &Path, ext: &str) -> (Option<PathBuf>, [PathBuf; 2]) {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let base = name.strip_suffix(".gz").unwrap_or(&name);
    let stem = base.rsplit_once('.').map_or(base, |(s, _)| s);
    let plain = path.with_file_name(format!("{stem}.{ext}"));
    let gz = path.with_file_name(format!("{stem}.{ext}.gz"));
    let found = [&plain, &gz].into_iter().find(|p| p.is_file()).cloned();
    (found, [plain, gz])
}

fn ends_with_ci(path: &Path, suffix: &str) -> bool {
    path.file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase().ends_with(suffix))
        .unwrap_or(false)
}

/// Length-unit factor to millimetres and unit name from `xyzt_units` and `descrip`.
fn units_of(h: &Header, warnings: &mut Vec<String>) -> (f64, String) {
    if let Some(rest) = h.descrip.split("tanglekit units=").nth(1) {
        let name = rest.split_whitespace().next().unwrap_or("").to_string();
        if !name.is_empty() && name != "mm" {
            return (1.0, name);
        }
    }
    match h.xyzt_units & 7 {
        1 => (1000.0, "mm".into()),
        2 => (1.0, "mm".into()),
        3 => (1e-3, "mm".into()),
        _ => {
            warnings.push(
                "xyzt_units does not give a length unit; voxel sizes are taken as millimetres"
                    .into(),
            );
            (1.0, "mm".into())
        }
    }
}

/// The voxel-to-world affine by the standard's precedence (sform, qform, pixdim).
fn affine_of(h: &Header) -> (Matrix4<f64>, String) {
    let finite = |m: &Matrix4<f64>| m.iter().all(|v| v.is_finite());
    if h.sform_code > 0 {
        let mut m = Matrix4::identity();
        for r in 0..3 {
            for c in 0..4 {
                m[(r, c)] = h.srow[r][c];
            }
        }
        let lin: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into();
        if finite(&m) && lin.determinant().abs() > 0.0 {
            return (m, "sform".into());
        }
    }
    let pix = |i: usize| {
        let p = h.pixdim[i].abs();
        if p.is_finite() && p > 0.0 {
            p
        } else {
            1.0
        }
    };
    if h.qform_code > 0 {
        let [b, c, d] = h.quatern;
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let rot = Matrix3::new(
            a * a + b * b - c * c - d * d,
            2.0 * (b * c - a * d),
            2.0 * (b * d + a * c),
            2.0 * (b * c + a * d),
            a * a + c * c - b * b - d * d,
            2.0 * (c * d - a * b),
            2.0 * (b * d - a * c),
            2.0 * (c * d + a * b),
            a * a + d * d - c * c - b * b,
        );
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let scale = Matrix3::from_diagonal(&Vector3::new(pix(1), pix(2), qfac * pix(3)));
        let lin = rot * scale;
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&lin);
        for r in 0..3 {
            m[(r, 3)] = h.qoffset[r];
        }
        if finite(&m) {
            return (m, "qform".into());
        }
    }
    let mut m = Matrix4::identity();
    for i in 0..3 {
        m[(i, i)] = pix(i + 1);
    }
    (m, "pixdim".into())
}

/// More distinct nonzero values than this and the volume is taken for an intensity
/// image: a tangle has tens of worms, an image thousands of grey levels.
pub(crate) const MAX_LABELS: usize = 1000;

/// Collects foreground voxels per label while the data is scanned, checking each value.
struct LabelScan<'a> {
    path: &'a Path,
    nx: usize,
    ny: usize,
    slope: f64,
    inter: f64,
    /// The datatype is real or the data scaled: a non-integer is then an intensity.
    intensity_hint: bool,
    labels: BTreeMap<i64, Vec<[u32; 3]>>,
    /// Distinct values beyond [`MAX_LABELS`], counted but given no voxels.
    extra: BTreeSet<i64>,
}

impl LabelScan<'_> {
    fn push(&mut self, idx: usize, raw: f64) -> Result<()> {
        // Fast path: most voxels are zero background.
        if raw == 0.0 && self.inter == 0.0 {
            return Ok(());
        }
        let value = raw * self.slope + self.inter;
        let (nx, ny) = (self.nx, self.ny);
        let (i, j, k) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
        if !value.is_finite() {
            return Err(Error::bad_input(
                self.path,
                format!("voxel ({i}, {j}, {k})"),
                format!("value is {value}"),
                "replace NaN/inf voxels by 0 (background) or a label",
            ));
        }
        if value.fract() != 0.0 || value.abs() > 9.0e15 {
            return Err(Error::bad_input(
                self.path,
                format!("voxel ({i}, {j}, {k})"),
                format!(
                    "value {value} is not an integer label{}",
                    if self.intensity_hint {
                        " (this looks like an intensity image, not a segmentation)"
                    } else {
                        ""
                    }
                ),
                "pass the segmentation (one integer label per worm, 0 = background)",
            ));
        }
        let lab = value as i64;
        if lab == 0 {
            return Ok(());
        }
        if self.labels.len() >= MAX_LABELS && !self.labels.contains_key(&lab) {
            self.extra.insert(lab);
            return Ok(());
        }
        if self.extra.is_empty() {
            self.labels
                .entry(lab)
                .or_default()
                .push([i as u32, j as u32, k as u32]);
        }
        Ok(())
    }

    /// The labels, or the "intensity image" error when there are too many to be worms.
    fn finish(self) -> Result<BTreeMap<i64, Vec<[u32; 3]>>> {
        if self.extra.is_empty() {
            return Ok(self.labels);
        }
        let n = self.labels.len() + self.extra.len();
        let lo = self.labels.keys().chain(self.extra.iter()).min();
        let hi = self.labels.keys().chain(self.extra.iter()).max();
        Err(Error::bad_input(
            self.path,
            "voxel data",
            format!(
                "{n} distinct nonzero values (from {} to {}; more than {MAX_LABELS}): this looks like an intensity image, not labels",
                lo.copied().unwrap_or(0),
                hi.copied().unwrap_or(0)
            ),
            "pass the segmentation (one integer label per worm, 0 = background), or threshold \
             the image into a mask with one nonzero value (e.g. fslmaths IN -thr T -bin \
             mask.nii.gz), which is split into worms by connectivity",
        ))
    }
}

/// Checked geometry of a header: grid size, datatype, and voxel count.
fn geometry(path: &Path, h: &Header) -> Result<([usize; 3], Dtype, u64)> {
    let nd = h.dims[0];
    if !(1..=7).contains(&nd) {
        return Err(Error::bad_input(
            path,
            "header (dim[0])",
            format!("dim[0] = {nd}, must be 1..7"),
            "the header is corrupt",
        ));
    }
    let nd = nd as usize;
    let mut dims = [1usize; 3];
    let mut n: u64 = 1;
    for (i, &d) in h.dims[1..=nd].iter().enumerate() {
        if d < 1 {
            return Err(Error::bad_input(
                path,
                format!("header (dim[{}])", i + 1),
                format!("dimension {} has size {d}", i + 1),
                "the header is corrupt",
            ));
        }
        if i >= 3 && d != 1 {
            return Err(Error::bad_input(
                path,
                format!("header (dim[{}])", i + 1),
                format!(
                    "dimension {} has {d} entries; only one time point is supported",
                    i + 1
                ),
                "extract a single 3D volume (e.g. fslroi vol out 0 1)",
            ));
        }
        if d > u32::MAX as i64 {
            return Err(Error::bad_input(
                path,
                format!("header (dim[{}])", i + 1),
                format!("dimension {} has size {d}, more than 2^32 - 1", i + 1),
                "the header is corrupt, or crop the volume",
            ));
        }
        if i < 3 {
            dims[i] = d as usize;
        }
        n = n.checked_mul(d as u64).ok_or_else(|| {
            Error::bad_input(
                path,
                "header (dim)",
                format!(
                    "dimensions {:?} multiply to more than 2^64 voxels",
                    &h.dims[1..=nd]
                ),
                "the header is corrupt",
            )
        })?;
    }
    let dtype = Dtype::from_code(h.dtype_code).ok_or_else(|| {
        Error::bad_input(
            path,
            "header (datatype)",
            format!(
                "datatype code {} is not a scalar integer or real type",
                h.dtype_code
            ),
            "save the segmentation as integer labels (uint8, int16, int32) or float32",
        )
    })?;
    Ok((dims, dtype, n))
}

/// Read a NIfTI label volume into per-label voxel lists.
///
/// Integer datatypes and floats holding integral values are labels (0 = background).
/// A volume whose only nonzero value is a single label is taken as a binary mask and
/// split into 26-connected components, with a warning because touching worms then
/// merge into one component. For a `.hdr` / `.img` pair either file may be given.
pub fn read_labels(path: &Path) -> Result<LabelVolume> {
    let given_img = ends_with_ci(path, ".img") || ends_with_ci(path, ".img.gz");
    let hdr_path = if given_img {
        match pair_file(path, "hdr") {
            (Some(p), _) => p,
            (None, [a, b]) => {
                return Err(Error::bad_input(
                    path,
                    "file name",
                    format!(
                        "this is the image half of a .hdr/.img pair, and neither {} nor {} exists",
                        a.display(),
                        b.display()
                    ),
                    "put the .hdr beside the .img with the same name, or pass a .nii",
                ))
            }
        }
    } else {
        path.to_path_buf()
    };
    let mut src = Opened::open(&hdr_path)?;
    let mut bytes = Vec::with_capacity(540);
    src.read_up_to(540, &mut bytes)?;
    let h = parse_header(&hdr_path, &bytes)?;
    let (dims, dtype, n) = geometry(&hdr_path, &h)?;
    let sz = dtype.size() as u64;
    // Where the voxel data lives and where it starts in that stream.
    let start = if h.pair {
        bytes.clear();
        src = match pair_file(&hdr_path, "img") {
            (Some(p), _) => Opened::open(&p)?,
            (None, [a, b]) => {
                return Err(Error::bad_input(
                    &hdr_path,
                    "header (magic \"ni1\")",
                    format!(
                        "this header keeps its voxels in a separate .img file, and neither {} nor {} exists",
                        a.display(),
                        b.display()
                    ),
                    "put the .img beside the .hdr with the same name",
                ))
            }
        };
        h.vox_offset
    } else {
        h.vox_offset.max(h.header_size as u64)
    };
    let data_bytes = n.checked_mul(sz);
    let need = data_bytes.and_then(|d| d.checked_add(start));
    let data_path = src.path.clone();
    let promise = |held: String| {
        format!(
            "header promises {n} voxels of {sz} bytes from offset {start} ({} bytes), {held}",
            need.map_or("more than 2^64".to_string(), |v| v.to_string())
        )
    };
    let need = match need {
        Some(v) if v <= src.capacity() => v,
        _ => {
            let held = if src.gz {
                format!(
                    "a gzip file of {} bytes inflates to at most {}",
                    src.len,
                    src.capacity()
                )
            } else {
                format!("file holds {}", src.len)
            };
            return Err(Error::bad_input(
                &data_path,
                "voxel data (header dim, datatype, vox_offset)",
                promise(held),
                "the file is truncated or its header is corrupt; export it again",
            ));
        }
    };
    let have = bytes.len() as u64;
    if need > have {
        src.read_up_to(need - have, &mut bytes)?;
    }
    if (bytes.len() as u64) < need {
        return Err(Error::bad_input(
            &data_path,
            "voxel data",
            promise(format!(
                "{}file holds {}",
                if src.gz { "decompressed " } else { "" },
                bytes.len()
            )),
            "the file is truncated; export it again",
        ));
    }
    drop(src);
    // Both fit in usize: `need` bytes are in memory.
    let (start, need) = (start as usize, need as usize);

    let mut warnings = Vec::new();
    let (to_mm, units) = units_of(&h, &mut warnings);
    let (mut affine, transform_source) = affine_of(&h);
    for r in 0..3 {
        for c in 0..4 {
            affine[(r, c)] *= to_mm;
        }
    }
    let scaled =
        h.scl_slope != 0.0 && h.scl_slope.is_finite() && (h.scl_slope != 1.0 || h.scl_inter != 0.0);
    let (slope, inter) = if scaled {
        (
            h.scl_slope,
            if h.scl_inter.is_finite() {
                h.scl_inter
            } else {
                0.0
            },
        )
    } else {
        (1.0, 0.0)
    };
    let mut scan = LabelScan {
        path,
        nx: dims[0],
        ny: dims[1],
        slope,
        inter,
        intensity_hint: dtype.is_float() || scaled,
        labels: BTreeMap::new(),
        extra: BTreeSet::new(),
    };
    match &h.v1 {
        Some(v1) => {
            bytes.truncate(need);
            bytes.drain(..start);
            scan_nifti1(&data_path, v1, dtype, bytes, &mut scan)?;
        }
        None => scan_raw(&bytes[start..need], dtype, h.little, &mut scan)?,
    }
    let mut labels = scan.finish()?;
    if labels.is_empty() {
        return Err(Error::bad_input(
            path,
            "voxel data",
            format!(
                "all {n} voxels are background (0) ({}x{}x{})",
                dims[0], dims[1], dims[2]
            ),
            "check that this is the segmentation and not an empty mask",
        ));
    }
    let binary_mask = labels.len() == 1;
    if binary_mask {
        let (&lab, _) = labels.iter().next().expect("one label");
        let voxels = labels.remove(&lab).expect("one label");
        let comps = connected_components(&voxels);
        if comps.len() > 1 {
            warnings.push(format!(
                "binary mask (only label {lab}): split into {} 26-connected components labelled 1..{}; worms that touch merge into one component",
                comps.len(),
                comps.len()
            ));
            for (c, comp) in comps.into_iter().enumerate() {
                labels.insert(c as i64 + 1, comp);
            }
        } else {
            labels.insert(lab, voxels);
        }
    }
    Ok(LabelVolume {
        path: path.to_path_buf(),
        dims,
        affine,
        units,
        labels,
        transform_source,
        warnings,
        binary_mask,
    })
}

/// NIfTI-1 voxel data through the crate's typed conversion (byte order from the header).
fn scan_nifti1(
    path: &Path,
    h: &nifti::NiftiHeader,
    dtype: Dtype,
    data: Vec<u8>,
    scan: &mut LabelScan,
) -> Result<()> {
    let vol = nifti::InMemNiftiVolume::from_raw_fields(
        h.dim,
        dtype.nifti_type(),
        h.scl_slope,
        h.scl_inter,
        data,
        h.endianness,
    )
    .map_err(|e| convert_err(path, e))?;
    match dtype {
        Dtype::U8 => each(vol, scan, |v: u8| v as f64),
        Dtype::I8 => each(vol, scan, |v: i8| v as f64),
        Dtype::I16 => each(vol, scan, |v: i16| v as f64),
        Dtype::U16 => each(vol, scan, |v: u16| v as f64),
        Dtype::I32 => each(vol, scan, |v: i32| v as f64),
        Dtype::U32 => each(vol, scan, |v: u32| v as f64),
        Dtype::I64 => each(vol, scan, |v: i64| v as f64),
        Dtype::U64 => each(vol, scan, |v: u64| v as f64),
        Dtype::F32 => each(vol, scan, |v: f32| v as f64),
        Dtype::F64 => each(vol, scan, |v: f64| v),
    }
}

fn convert_err(path: &Path, e: nifti::NiftiError) -> Error {
    Error::bad_input(
        path,
        "voxel data",
        format!("the nifti crate cannot convert the voxels: {e}"),
        "export the segmentation again as integer labels",
    )
}

/// Feed the crate's typed values of one datatype to the scan.
fn each<T: nifti::DataElement>(
    vol: nifti::InMemNiftiVolume,
    scan: &mut LabelScan,
    to_f64: impl Fn(T) -> f64,
) -> Result<()> {
    let values = vol
        .into_nifti_typed_data::<T>()
        .map_err(|e| convert_err(scan.path, e))?;
    for (idx, v) in values.into_iter().enumerate() {
        scan.push(idx, to_f64(v))?;
    }
    Ok(())
}

/// NIfTI-2 voxel data, decoded here (the crate reads NIfTI-1 only).
fn scan_raw(data: &[u8], dtype: Dtype, little: bool, scan: &mut LabelScan) -> Result<()> {
    let sz = dtype.size();
    let rd = |c: &[u8]| -> [u8; 8] {
        let mut a = [0u8; 8];
        if little {
            a[..sz].copy_from_slice(c);
        } else {
            for (t, s) in a[..sz].iter_mut().zip(c.iter().rev()) {
                *t = *s;
            }
        }
        a
    };
    for (idx, chunk) in data.chunks_exact(sz).enumerate() {
        let a = rd(chunk);
        let value: f64 = match dtype {
            Dtype::U8 => a[0] as f64,
            Dtype::I8 => a[0] as i8 as f64,
            Dtype::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            Dtype::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            Dtype::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Dtype::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Dtype::I64 => i64::from_le_bytes(a) as f64,
            Dtype::U64 => u64::from_le_bytes(a) as f64,
            Dtype::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Dtype::F64 => f64::from_le_bytes(a),
        };
        scan.push(idx, value)?;
    }
    Ok(())
}

/// A multiply-xorshift hasher for voxel keys: the std SipHash is DoS-resistant,
/// which voxel indices do not need, and several times slower.
#[derive(Default, Clone, Copy)]
pub struct VoxelHasher(u64);

impl std::hash::Hasher for VoxelHasher {
    fn finish(&self) -> u64 {
        let mut z = self.0;
        z = (z ^ (z >> 31)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        z ^ (z >> 29)
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ b as u64).wrapping_mul(0x100_0000_01B3);
        }
    }
    fn write_u32(&mut self, i: u32) {
        self.0 = (self.0.rotate_left(21) ^ i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_i64(&mut self, i: i64) {
        self.0 = (self.0.rotate_left(21) ^ i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_usize(&mut self, i: usize) {
        self.0 = (self.0.rotate_left(21) ^ i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

/// Build-hasher for [`VoxelHasher`].
pub type VoxelHash = std::hash::BuildHasherDefault<VoxelHasher>;

/// 26-connected components of a voxel set, largest first (ties by first voxel).
///
/// A depth-first search rather than the crate's union-find (`util::UnionFind`) on purpose: each
/// component's voxels come out in search order, and the centreline fit and the
/// separation consume them in that order (floating-point sums, landmark and tie
/// choices), so labelling by union-find and regrouping in index order would reorder
/// the voxels and could move the reconstruction.
pub fn connected_components(voxels: &[[u32; 3]]) -> Vec<Vec<[u32; 3]>> {
    use std::collections::HashMap;
    let index: HashMap<[u32; 3], usize, VoxelHash> =
        voxels.iter().enumerate().map(|(i, v)| (*v, i)).collect();
    let mut comp = vec![usize::MAX; voxels.len()];
    let mut out: Vec<Vec<[u32; 3]>> = Vec::new();
    let mut stack = Vec::new();
    for s in 0..voxels.len() {
        if comp[s] != usize::MAX {
            continue;
        }
        let c = out.len();
        comp[s] = c;
        stack.push(s);
        let mut members = Vec::new();
        while let Some(u) = stack.pop() {
            members.push(voxels[u]);
            let [i, j, k] = voxels[u];
            for di in -1i64..=1 {
                for dj in -1i64..=1 {
                    for dk in -1i64..=1 {
                        let (a, b, cc) = (i as i64 + di, j as i64 + dj, k as i64 + dk);
                        if a < 0 || b < 0 || cc < 0 {
                            continue;
                        }
                        if let Some(&w) = index.get(&[a as u32, b as u32, cc as u32]) {
                            if comp[w] == usize::MAX {
                                comp[w] = c;
                                stack.push(w);
                            }
                        }
                    }
                }
            }
        }
        out.push(members);
    }
    out.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    out
}

/// Label datatype chosen by [`write_labels`].
fn label_dtype(max_label: i64) -> (i16, i16, usize) {
    if max_label <= 255 {
        (2, 8, 1)
    } else if max_label <= i16::MAX as i64 {
        (4, 16, 2)
    } else {
        (8, 32, 4)
    }
}

/// Write a 3D label volume as NIfTI-1 (`.nii`, or gzipped when the name ends in `.gz`).
///
/// `labels` is in NIfTI order (i fastest). The affine goes into the sform (code 2,
/// aligned) and, when it is a pure scaling plus offset, into the qform too. Units are
/// written as millimetres in `xyzt_units` when `units` is "mm"; any other unit is
/// recorded in `descrip` so tanglekit reads the same numbers back.
pub fn write_labels(
    path: &Path,
    dims: [usize; 3],
    affine: &Matrix4<f64>,
    units: &str,
    labels: &[u32],
) -> Result<()> {
    if labels.len() != dims[0] * dims[1] * dims[2] {
        return Err(Error::Invalid(format!(
            "label buffer holds {} voxels, dims {:?} need {}",
            labels.len(),
            dims,
            dims[0] * dims[1] * dims[2]
        )));
    }
    if dims.iter().any(|&d| d > i16::MAX as usize) {
        return Err(Error::Invalid(format!(
            "volume {dims:?} is too large for NIfTI-1 (max 32767 per axis); use larger voxels"
        )));
    }
    let max_label = labels.iter().copied().max().unwrap_or(0) as i64;
    let (code, bitpix, size) = label_dtype(max_label);
    let mut hdr = vec![0u8; 352];
    let put_i16 =
        |h: &mut Vec<u8>, at: usize, v: i16| h[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let put_f32 = |h: &mut Vec<u8>, at: usize, v: f64| {
        h[at..at + 4].copy_from_slice(&(v as f32).to_le_bytes())
    };
    hdr[0..4].copy_from_slice(&348i32.to_le_bytes());
    put_i16(&mut hdr, 40, 3);
    for (i, &d) in dims.iter().enumerate() {
        put_i16(&mut hdr, 42 + 2 * i, d as i16);
    }
    for i in 3..7 {
        put_i16(&mut hdr, 42 + 2 * i, 1);
    }
    put_i16(&mut hdr, 70, code);
    put_i16(&mut hdr, 72, bitpix);
    let col = |c: usize| Vector3::new(affine[(0, c)], affine[(1, c)], affine[(2, c)]);
    put_f32(&mut hdr, 76, 1.0);
    for c in 0..3 {
        put_f32(&mut hdr, 80 + 4 * c, col(c).norm());
    }
    put_f32(&mut hdr, 108, 352.0);
    put_f32(&mut hdr, 112, 1.0);
    hdr[123] = if units == "mm" { 2 } else { 0 };
    let descrip = if units == "mm" {
        "tanglekit voxelize".to_string()
    } else {
        format!("tanglekit units={units}")
    };
    let db = descrip.as_bytes();
    hdr[148..148 + db.len().min(79)].copy_from_slice(&db[..db.len().min(79)]);
    let diagonal = (0..3).all(|r| (0..3).all(|c| r == c || affine[(r, c)] == 0.0))
        && (0..3).all(|i| affine[(i, i)] > 0.0);
    if diagonal {
        put_i16(&mut hdr, 252, 2);
        for r in 0..3 {
            put_f32(&mut hdr, 268 + 4 * r, affine[(r, 3)]);
        }
    }
    put_i16(&mut hdr, 254, 2);
    for r in 0..3 {
        for c in 0..4 {
            put_f32(&mut hdr, 280 + 16 * r + 4 * c, affine[(r, c)]);
        }
    }
    hdr[344..348].copy_from_slice(b"n+1\0");
    let gz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    crate::io::write_atomic(path, |w| {
        let body = |w: &mut dyn std::io::Write| -> std::io::Result<()> {
            w.write_all(&hdr)?;
            let mut buf = Vec::with_capacity(1 << 16);
            for chunk in labels.chunks(1 << 14) {
                buf.clear();
                for &l in chunk {
                    match size {
                        1 => buf.push(l as u8),
                        2 => buf.extend_from_slice(&(l as i16).to_le_bytes()),
                        _ => buf.extend_from_slice(&(l as i32).to_le_bytes()),
                    }
                }
                w.write_all(&buf)?;
            }
            Ok(())
        };
        if gz {
            let mut enc = flate2::write::GzEncoder::new(w, flate2::Compression::fast());
            body(&mut enc)?;
            enc.finish()?;
            Ok(())
        } else {
            body(w)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tk-nifti-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join(name)
    }

    fn small_volume() -> (Matrix4<f64>, [usize; 3], Vec<u32>) {
        let dims = [5, 4, 3];
        let mut v = vec![0u32; 60];
        v[1 + 5 * 2 + 20] = 3; // (1,2,1)
        v[4 + 5 * 3 + 20 * 2] = 7; // (4,3,2)
        v[0] = 3;
        let mut a = Matrix4::identity();
        a[(0, 0)] = 0.1;
        a[(1, 1)] = 0.2;
        a[(2, 2)] = 0.5;
        a[(0, 3)] = -1.0;
        a[(2, 3)] = 2.0;
        (a, dims, v)
    }

    #[test]
    fn write_then_read_round_trips_labels_affine_units() {
        let (a, dims, v) = small_volume();
        for name in ["a.nii", "a.nii.gz"] {
            let p = tmp(name);
            write_labels(&p, dims, &a, "mm", &v).unwrap();
            let vol = read_labels(&p).unwrap();
            assert_eq!(vol.dims, dims);
            assert_eq!(vol.transform_source, "sform");
            assert_eq!(vol.units, "mm");
            assert_eq!(vol.labels.len(), 2);
            assert_eq!(vol.labels[&3], vec![[0, 0, 0], [1, 2, 1]]);
            let w = vol.world([4, 3, 2]);
            assert!((w - Vector3::new(-0.6, 0.6, 3.0)).norm() < 1e-6, "{w:?}");
            assert!(vol.warnings.is_empty(), "{:?}", vol.warnings);
        }
        let p = tmp("sim.nii");
        write_labels(&p, dims, &a, "sim", &v).unwrap();
        assert_eq!(read_labels(&p).unwrap().units, "sim");
    }

    /// Patch header bytes of a written file to exercise the other header paths.
    fn patched(name: &str, patch: impl Fn(&mut Vec<u8>)) -> PathBuf {
        let (a, dims, v) = small_volume();
        let p = tmp(name);
        write_labels(&p, dims, &a, "mm", &v).unwrap();
        let mut b = std::fs::read(&p).unwrap();
        patch(&mut b);
        std::fs::write(&p, &b).unwrap();
        p
    }

    #[test]
    fn qform_pixdim_and_unit_conversion() {
        // sform off, qform on: a 90 degree rotation about z (b=c=0, d=sin 45).
        let p = patched("q.nii", |b| {
            b[254..256].copy_from_slice(&0i16.to_le_bytes());
            let s = std::f32::consts::FRAC_1_SQRT_2;
            b[264..268].copy_from_slice(&s.to_le_bytes());
            b[123] = 3; // micrometres
        });
        let vol = read_labels(&p).unwrap();
        assert_eq!(vol.transform_source, "qform");
        // voxel (1,0,0) -> x step 0.1 rotated onto +y, in um -> mm 1e-3.
        let d = vol.world([1, 0, 0]) - vol.world([0, 0, 0]);
        assert!((d - Vector3::new(0.0, 0.1e-3, 0.0)).norm() < 1e-9, "{d:?}");
        let p = patched("p.nii", |b| {
            b[252..256].fill(0);
            b[123] = 1; // metres
        });
        let vol = read_labels(&p).unwrap();
        assert_eq!(vol.transform_source, "pixdim");
        assert!((vol.spacing()[2] - 500.0).abs() < 1e-6);
    }

    #[test]
    fn bad_files_give_clear_errors() {
        let p = patched("magic.nii", |b| b[344] = b'x');
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(e.contains("magic"), "{e}");
        let p = patched("trunc.nii", |b| b.truncate(352 + 30));
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        let p = patched("dtype.nii", |b| {
            b[70..72].copy_from_slice(&32i16.to_le_bytes())
        });
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(e.contains("datatype code 32"), "{e}");
        let p = patched("empty.nii", |b| b[352..].fill(0));
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(e.contains("background"), "{e}");
        // float32 with a NaN voxel and with a non-integral one
        let p = patched("nan.nii", |b| {
            b[70..72].copy_from_slice(&16i16.to_le_bytes());
            b[72..74].copy_from_slice(&32i16.to_le_bytes());
            let mut data = vec![0u8; 240];
            data[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
            b.truncate(352);
            b.extend_from_slice(&data);
        });
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(e.contains("voxel (1, 0, 0)") && e.contains("NaN"), "{e}");
        let p = patched("frac.nii", |b| {
            b[70..72].copy_from_slice(&16i16.to_le_bytes());
            let mut data = vec![0u8; 240];
            data[8..12].copy_from_slice(&2.5f32.to_le_bytes());
            data[12..16].copy_from_slice(&4.0f32.to_le_bytes());
            b.truncate(352);
            b.extend_from_slice(&data);
        });
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(e.contains("not an integer label"), "{e}");
        let p = tmp("junk.nii.gz");
        std::fs::write(&p, [0x1f, 0x8b, 8, 0, 1, 2, 3]).unwrap();
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(e.contains("gzip"), "{e}");
    }

    #[test]
    fn integral_float_labels_and_big_endian_are_read() {
        let p = patched("f.nii", |b| {
            b[70..72].copy_from_slice(&16i16.to_le_bytes());
            let mut data = vec![0u8; 240];
            data[8..12].copy_from_slice(&4.0f32.to_le_bytes());
            b.truncate(352);
            b.extend_from_slice(&data);
        });
        let vol = read_labels(&p).unwrap();
        assert_eq!(vol.labels.keys().copied().collect::<Vec<_>>(), vec![4]);
        // Byte-swap every header field we use and the data of a uint8 file: the
        // uint8 data needs no swap, so swapping sizeof_hdr and the fields suffices.
        let (a, dims, v) = small_volume();
        let q = tmp("be.nii");
        write_labels(&q, dims, &a, "mm", &v).unwrap();
        let mut b = std::fs::read(&q).unwrap();
        let swap = |b: &mut Vec<u8>, at: usize, n: usize| b[at..at + n].reverse();
        swap(&mut b, 0, 4);
        for i in 0..8 {
            swap(&mut b, 40 + 2 * i, 2);
            swap(&mut b, 76 + 4 * i, 4);
        }
        for at in [70, 72, 252, 254] {
            swap(&mut b, at, 2);
        }
        for at in [108, 112, 116, 256, 260, 264, 268, 272, 276] {
            swap(&mut b, at, 4);
        }
        for i in 0..12 {
            swap(&mut b, 280 + 4 * i, 4);
        }
        std::fs::write(&q, &b).unwrap();
        let vol = read_labels(&q).unwrap();
        assert_eq!(vol.labels[&7], vec![[4, 3, 2]]);
        assert!((vol.world([4, 3, 2]) - Vector3::new(-0.6, 0.6, 3.0)).norm() < 1e-6);
    }

    /// Byte-swap every NIfTI-1 header field the reader uses, and the voxels (of
    /// `size` bytes each) after byte 352, turning a little-endian file big-endian.
    fn to_big_endian(b: &mut [u8], size: usize) {
        let swap = |b: &mut [u8], at: usize, n: usize| b[at..at + n].reverse();
        swap(b, 0, 4);
        for i in 0..8 {
            swap(b, 40 + 2 * i, 2);
            swap(b, 76 + 4 * i, 4);
        }
        for at in [70, 72, 252, 254] {
            swap(b, at, 2);
        }
        for at in [108, 112, 116, 256, 260, 264, 268, 272, 276] {
            swap(b, at, 4);
        }
        for i in 0..12 {
            swap(b, 280 + 4 * i, 4);
        }
        for v in b[352..].chunks_exact_mut(size) {
            v.reverse();
        }
    }

    #[test]
    fn big_endian_int16_4d_with_one_time_point_and_scl_slope() {
        let (a, dims, mut v) = small_volume();
        v[0] = 300; // forces int16
        let p = tmp("be16.nii");
        write_labels(&p, dims, &a, "mm", &v).unwrap();
        let mut b = std::fs::read(&p).unwrap();
        assert_eq!(i16::from_le_bytes([b[70], b[71]]), 4);
        b[40..42].copy_from_slice(&4i16.to_le_bytes()); // dim[0] = 4, dim[4] = 1
        b[112..116].copy_from_slice(&2.0f32.to_le_bytes()); // scl_slope
        to_big_endian(&mut b, 2);
        std::fs::write(&p, &b).unwrap();
        let vol = read_labels(&p).unwrap();
        assert_eq!(vol.dims, dims);
        let got: Vec<(i64, Vec<[u32; 3]>)> = vol.labels.into_iter().collect();
        assert_eq!(
            got,
            vec![
                (6, vec![[1, 2, 1]]),
                (14, vec![[4, 3, 2]]),
                (600, vec![[0, 0, 0]])
            ]
        );
        // Two time points are refused, naming the field.
        b[48..50].copy_from_slice(&2i16.to_be_bytes());
        std::fs::write(&p, &b).unwrap();
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(e.contains("dim[4]") && e.contains("one time point"), "{e}");
    }

    #[test]
    fn hdr_img_pairs_are_read_from_either_half() {
        let (a, dims, v) = small_volume();
        let p = tmp("whole.nii");
        write_labels(&p, dims, &a, "mm", &v).unwrap();
        let whole = read_labels(&p).unwrap();
        let b = std::fs::read(&p).unwrap();
        let mut hdr = b[..348].to_vec();
        hdr[344..348].copy_from_slice(b"ni1\0");
        hdr[108..112].copy_from_slice(&0f32.to_le_bytes()); // voxels start the .img
        for (stem, gz) in [("pair", false), ("pairgz", true)] {
            std::fs::write(tmp(&format!("{stem}.hdr")), &hdr).unwrap();
            let img = if gz {
                let mut e = flate2::write::GzEncoder::new(Vec::new(), Default::default());
                std::io::Write::write_all(&mut e, &b[352..]).unwrap();
                e.finish().unwrap()
            } else {
                b[352..].to_vec()
            };
            let img_name = format!("{stem}.img{}", if gz { ".gz" } else { "" });
            std::fs::write(tmp(&img_name), &img).unwrap();
            for given in [format!("{stem}.hdr"), img_name] {
                let vol = read_labels(&tmp(&given)).unwrap();
                assert_eq!(vol.labels, whole.labels, "{given}");
                assert_eq!(vol.affine, whole.affine, "{given}");
            }
        }
        std::fs::write(tmp("lonely.hdr"), &hdr).unwrap();
        let e = read_labels(&tmp("lonely.hdr")).unwrap_err().to_string();
        assert!(e.contains("lonely.hdr") && e.contains("lonely.img"), "{e}");
        std::fs::write(tmp("orphan.img"), &b[352..]).unwrap();
        let e = read_labels(&tmp("orphan.img")).unwrap_err().to_string();
        assert!(e.contains("orphan.hdr"), "{e}");
        // The .img holds fewer voxels than the header promises.
        std::fs::write(tmp("short.hdr"), &hdr).unwrap();
        std::fs::write(tmp("short.img"), &b[352..400]).unwrap();
        let e = read_labels(&tmp("short.hdr")).unwrap_err().to_string();
        assert!(
            e.contains("short.img") && e.contains("file holds 48"),
            "{e}"
        );
    }

    #[test]
    fn an_intensity_image_gets_a_short_error() {
        // 40 x 40 x 2 voxels, every one a different integer: grey levels, not labels.
        let dims = [40, 40, 2];
        let v: Vec<u32> = (1..=3200).collect();
        let p = tmp("grey.nii");
        write_labels(&p, dims, &Matrix4::identity(), "mm", &v).unwrap();
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(
            e.contains("3200 distinct nonzero values") && e.contains("from 1 to 3200"),
            "{e}"
        );
        assert!(
            e.contains("intensity image") && e.contains("threshold"),
            "{e}"
        );
        assert!(e.len() < 600, "{} bytes: {e}", e.len());
        // MAX_LABELS distinct labels are still labels.
        let v: Vec<u32> = (0..3200).map(|i| (i % MAX_LABELS as u32) + 1).collect();
        write_labels(&p, dims, &Matrix4::identity(), "mm", &v).unwrap();
        assert_eq!(read_labels(&p).unwrap().labels.len(), MAX_LABELS);
    }

    #[test]
    fn hostile_nifti2_dims_are_an_error_before_any_allocation() {
        // 544 bytes declaring 2 x (2^30 - 1) x (2^30 + 1) int16 voxels: 2^62 - 4 bytes of
        // data after the 544-byte header.
        let mut b = vec![0u8; 544];
        b[0..4].copy_from_slice(&540i32.to_le_bytes());
        b[4..12].copy_from_slice(b"n+2\0\r\n\x1a\n");
        b[12..14].copy_from_slice(&4i16.to_le_bytes());
        for (i, d) in [3i64, 2, (1 << 30) - 1, (1 << 30) + 1, 1, 1, 1, 1]
            .iter()
            .enumerate()
        {
            b[16 + 8 * i..24 + 8 * i].copy_from_slice(&d.to_le_bytes());
        }
        b[168..176].copy_from_slice(&544i64.to_le_bytes());
        let p = tmp("hostile.nii");
        std::fs::write(&p, &b).unwrap();
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(
            e.contains("hostile.nii") && e.contains("(4611686018427388444 bytes)"),
            "{e}"
        );
        assert!(e.contains("file holds 544"), "{e}");
        // Overflowing 2^64: named as such.
        for i in 1..4 {
            b[16 + 8 * i..24 + 8 * i].copy_from_slice(&(u32::MAX as i64).to_le_bytes());
        }
        std::fs::write(&p, &b).unwrap();
        let e = read_labels(&p).unwrap_err().to_string();
        assert!(e.contains("more than 2^64"), "{e}");
    }

    #[test]
    fn nifti2_header_is_read() {
        let mut b = vec![0u8; 544];
        b[0..4].copy_from_slice(&540i32.to_le_bytes());
        b[4..12].copy_from_slice(b"n+2\0\r\n\x1a\n");
        b[12..14].copy_from_slice(&4i16.to_le_bytes()); // int16
        b[14..16].copy_from_slice(&16i16.to_le_bytes());
        for (i, d) in [3i64, 4, 3, 2, 1, 1, 1, 1].iter().enumerate() {
            b[16 + 8 * i..24 + 8 * i].copy_from_slice(&d.to_le_bytes());
        }
        b[168..176].copy_from_slice(&544i64.to_le_bytes());
        b[348..352].copy_from_slice(&1i32.to_le_bytes()); // sform_code
        let srow: [[f64; 4]; 3] = [
            [0.0, 0.5, 0.0, 10.0],
            [0.2, 0.0, 0.0, 0.0],
            [0.0, 0.0, 2.0, -1.0],
        ];
        for (r, row) in srow.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let at = 400 + 32 * r + 8 * c;
                b[at..at + 8].copy_from_slice(&v.to_le_bytes());
            }
        }
        b[500..504].copy_from_slice(&3i32.to_le_bytes()); // micrometres
        let mut data = vec![0i16; 24];
        data[1 + 4 * 2 + 12] = 300; // (1, 2, 1)
        for v in data {
            b.extend_from_slice(&v.to_le_bytes());
        }
        let p = tmp("two.nii");
        std::fs::write(&p, &b).unwrap();
        let vol = read_labels(&p).unwrap();
        assert_eq!(vol.dims, [4, 3, 2]);
        assert_eq!(vol.labels[&300], vec![[1, 2, 1]]);
        let w = vol.world([1, 2, 1]);
        // (0.5 j + 10, 0.2 i, 2 k - 1) um -> mm
        assert!(
            (w - Vector3::new(11.0e-3, 0.2e-3, 1.0e-3)).norm() < 1e-12,
            "{w:?}"
        );
        b.truncate(560);
        std::fs::write(&p, &b).unwrap();
        assert!(read_labels(&p)
            .unwrap_err()
            .to_string()
            .contains("truncated"));
    }

    #[test]
    fn binary_mask_is_split_into_components() {
        let dims = [6, 3, 3];
        let mut v = vec![0u32; 54];
        v[0] = 1;
        v[1 + 6 + 18] = 1; // diagonal neighbour of (0,0,0): same component
        v[5 + 6 * 2 + 18 * 2] = 1;
        let p = tmp("mask.nii");
        write_labels(&p, dims, &Matrix4::identity(), "mm", &v).unwrap();
        let vol = read_labels(&p).unwrap();
        assert_eq!(vol.labels.len(), 2);
        assert_eq!(vol.labels[&1].len(), 2);
        assert_eq!(vol.labels[&2], vec![[5, 2, 2]]);
        assert!(vol.warnings.iter().any(|w| w.contains("26-connected")));
    }
}
