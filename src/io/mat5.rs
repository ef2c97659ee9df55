//! A reader for the numeric arrays of level-5 MAT-files (MATLAB `save -v6` / `-v7`).
//!
//! The `matfile` crate was used before and is not any more: it maps the int32 class to
//! uint32 storage (so a valid file whose W0 MATLAB saved as int32 failed to parse with a
//! parser-internal message), and it trusts the sizes in the tags. This reader is small
//! because the authors' files need little: real numeric matrices, possibly compressed,
//! with MATLAB's storage narrowing (an integer-valued double array may be stored as
//! miUINT8 or miINT16 and is widened back here). Everything else (cells, structs,
//! strings, sparse) is listed by name and class so the caller can say what it found.
//!
//! Every size read from the file is checked against the bytes that remain before it
//! is used to slice or allocate, and a compressed element is inflated with a cap of
//! [`INFLATE_RATIO`] times its compressed size (zlib cannot do better than ~1032:1), so
//! a hostile file costs at most a small multiple of its own size.

use std::io::Read;

/// Upper bound on the ratio of inflated to compressed bytes (zlib's own limit is 1032).
pub const INFLATE_RATIO: usize = 1100;

/// One variable of the file.
#[derive(Debug, Clone)]
pub struct Variable {
    pub name: String,
    /// MATLAB's class name ("double", "int32", "cell", ...).
    pub class: &'static str,
    /// MATLAB dimensions, first index fastest.
    pub dims: Vec<usize>,
    /// Real part in column-major order, widened to f64; `None` for non-numeric classes.
    pub real: Option<Vec<f64>>,
    pub complex: bool,
}

/// What went wrong, with the byte offset where it did; the caller adds the file name.
#[derive(Debug, Clone, PartialEq)]
pub struct ParseError {
    pub offset: usize,
    pub what: String,
}

type R<T> = std::result::Result<T, ParseError>;

fn err<T>(offset: usize, what: impl Into<String>) -> R<T> {
    Err(ParseError {
        offset,
        what: what.into(),
    })
}

/// Which MAT-file family the bytes look like, decided from the header alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// Level 5 (v5, v6, v7): what this module reads.
    Level5,
    /// v7.3: an HDF5 file with a MATLAB text header.
    Hdf5,
    /// Level 4: no text header, a 20-byte matrix header first.
    Level4,
    Unknown,
}

pub fn family(bytes: &[u8]) -> Family {
    if bytes.len() >= 520
        && bytes.starts_with(b"MATLAB 7.3")
        && &bytes[512..520] == b"\x89HDF\r\n\x1a\n"
    {
        return Family::Hdf5;
    }
    if bytes.starts_with(b"\x89HDF\r\n\x1a\n") {
        return Family::Hdf5;
    }
    if bytes.len() >= 128 && (&bytes[126..128] == b"IM" || &bytes[126..128] == b"MI") {
        return Family::Level5;
    }
    // Level 4: MOPT type word M*1000 + O*100 + P*10 + T, with M (byte order) 0..4, O = 0,
    // P (precision) 0..5, T (text/sparse) 0..2, then rows, cols, imagf, name length.
    if bytes.len() >= 20 {
        for le in [true, false] {
            let w = |i: usize| {
                let b = [bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]];
                if le {
                    u32::from_le_bytes(b)
                } else {
                    u32::from_be_bytes(b)
                }
            };
            let t = w(0);
            let (m, o, p, tt) = (t / 1000, (t / 100) % 10, (t / 10) % 10, t % 10);
            if t < 5000
                && m <= 4
                && o == 0
                && p <= 5
                && tt <= 2
                && w(12) <= 1
                && (1..=64).contains(&w(16))
            {
                return Family::Level4;
            }
        }
    }
    Family::Unknown
}

struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
    /// Offset of `b[0]` in the file, for messages (inside an inflated element it is the
    /// element's own offset).
    base: usize,
    le: bool,
}

impl<'a> Cursor<'a> {
    fn at(&self) -> usize {
        self.base + self.pos
    }
    fn remaining(&self) -> usize {
        self.b.len() - self.pos
    }
    fn u32(&mut self) -> R<u32> {
        if self.remaining() < 4 {
            return err(self.at(), "file ends inside a tag");
        }
        let s = [
            self.b[self.pos],
            self.b[self.pos + 1],
            self.b[self.pos + 2],
            self.b[self.pos + 3],
        ];
        self.pos += 4;
        Ok(if self.le {
            u32::from_le_bytes(s)
        } else {
            u32::from_be_bytes(s)
        })
    }
    fn take(&mut self, n: usize) -> R<&'a [u8]> {
        if n > self.remaining() {
            return err(
                self.at(),
                format!(
                    "an element claims {n} bytes but only {} remain",
                    self.remaining()
                ),
            );
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn skip_pad(&mut self) {
        let pad = (8 - self.pos % 8) % 8;
        self.pos = (self.pos + pad).min(self.b.len());
    }
    /// A data element: (type, payload). Handles the small-element form, where the byte
    /// count sits in the upper half of the first word and the payload in the second.
    fn element(&mut self) -> R<(u32, &'a [u8])> {
        let start = self.at();
        let w = self.u32()?;
        if w >> 16 != 0 {
            let (ty, n) = (w & 0xffff, (w >> 16) as usize);
            if n > 4 {
                return err(start, format!("small element claims {n} bytes (at most 4)"));
            }
            let payload = self.take(4)?;
            return Ok((ty, &payload[..n]));
        }
        let n = self.u32()? as usize;
        let payload = self.take(n)?;
        if w != MI_COMPRESSED {
            self.skip_pad();
        }
        Ok((w, payload))
    }
}

/// Data-element types of the level-5 format (shared with the writer in `mat`).
pub(crate) const MI_INT8: u32 = 1;
pub(crate) const MI_UINT8: u32 = 2;
pub(crate) const MI_INT16: u32 = 3;
pub(crate) const MI_UINT16: u32 = 4;
pub(crate) const MI_INT32: u32 = 5;
pub(crate) const MI_UINT32: u32 = 6;
pub(crate) const MI_SINGLE: u32 = 7;
pub(crate) const MI_DOUBLE: u32 = 9;
pub(crate) const MI_INT64: u32 = 12;
pub(crate) const MI_UINT64: u32 = 13;
pub(crate) const MI_MATRIX: u32 = 14;
pub(crate) const MI_COMPRESSED: u32 = 15;

fn class_name(c: u8) -> &'static str {
    match c {
        1 => "cell",
        2 => "struct",
        3 => "object",
        4 => "char",
        5 => "sparse",
        6 => "double",
        7 => "single",
        8 => "int8",
        9 => "uint8",
        10 => "int16",
        11 => "uint16",
        12 => "int32",
        13 => "uint32",
        14 => "int64",
        15 => "uint64",
        _ => "unknown",
    }
}

/// Widen numeric storage of type `ty` to f64.
fn widen(ty: u32, bytes: &[u8], le: bool, at: usize) -> R<Vec<f64>> {
    macro_rules! conv {
        ($t:ty, $n:expr) => {{
            if bytes.len() % $n != 0 {
                return err(
                    at,
                    format!(
                        "{} bytes of data is not a whole number of values",
                        bytes.len()
                    ),
                );
            }
            bytes
                .chunks_exact($n)
                .map(|c| {
                    let a: [u8; $n] = c.try_into().unwrap();
                    (if le {
                        <$t>::from_le_bytes(a)
                    } else {
                        <$t>::from_be_bytes(a)
                    }) as f64
                })
                .collect()
        }};
    }
    Ok(match ty {
        MI_INT8 => bytes.iter().map(|&b| b as i8 as f64).collect(),
        MI_UINT8 => bytes.iter().map(|&b| b as f64).collect(),
        MI_INT16 => conv!(i16, 2),
        MI_UINT16 => conv!(u16, 2),
        MI_INT32 => conv!(i32, 4),
        MI_UINT32 => conv!(u32, 4),
        MI_SINGLE => conv!(f32, 4),
        MI_DOUBLE => conv!(f64, 8),
        MI_INT64 => conv!(i64, 8),
        MI_UINT64 => conv!(u64, 8),
        _ => return err(at, format!("numeric data of unknown storage type {ty}")),
    })
}

fn matrix(payload: &[u8], base: usize, le: bool) -> R<Variable> {
    let mut c = Cursor {
        b: payload,
        pos: 0,
        base,
        le,
    };
    let (ty, flags) = c.element()?;
    if ty != MI_UINT32 || flags.len() != 8 {
        return err(base, "matrix without its array-flags subelement");
    }
    let f0 = if le {
        u32::from_le_bytes(flags[..4].try_into().unwrap())
    } else {
        u32::from_be_bytes(flags[..4].try_into().unwrap())
    };
    let class = (f0 & 0xff) as u8;
    let complex = f0 & 0x0800 != 0;
    let at = c.at();
    let (ty, dims_b) = c.element()?;
    if ty != MI_INT32 || dims_b.is_empty() || dims_b.len() % 4 != 0 {
        return err(at, "matrix without its dimensions subelement");
    }
    let dims: Vec<usize> = widen(MI_INT32, dims_b, le, at)?
        .into_iter()
        .map(|d| d.max(0.0) as usize)
        .collect();
    let at = c.at();
    let (ty, name_b) = c.element()?;
    if ty != MI_INT8 && ty != MI_UINT8 {
        return err(at, "matrix without its name subelement");
    }
    let name = String::from_utf8_lossy(name_b).into_owned();
    let numeric = (6..=15).contains(&class);
    let mut v = Variable {
        name,
        class: class_name(class),
        dims,
        real: None,
        complex,
    };
    if numeric {
        let count = v
            .dims
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .ok_or(ParseError {
                offset: at,
                what: format!("dimensions {:?} overflow", v.dims),
            })?;
        let at = c.at();
        let (ty, data) = c.element()?;
        let real = widen(ty, data, le, at)?;
        if real.len() != count {
            return err(
                at,
                format!(
                    "variable '{}' has dimensions {:?} ({count} values) but holds {} values",
                    v.name,
                    v.dims,
                    real.len()
                ),
            );
        }
        v.real = Some(real);
    }
    Ok(v)
}

/// Every variable of a level-5 file, in file order.
pub fn parse(bytes: &[u8]) -> R<Vec<Variable>> {
    if bytes.len() < 128 {
        return err(
            0,
            format!("{} bytes is shorter than the 128-byte header", bytes.len()),
        );
    }
    let le = match &bytes[126..128] {
        b"IM" => true,
        b"MI" => false,
        _ => return err(126, "no endian indicator ('IM' or 'MI') at bytes 126-127"),
    };
    let mut c = Cursor {
        b: bytes,
        pos: 128,
        base: 0,
        le,
    };
    let mut out = Vec::new();
    while c.remaining() > 0 {
        let at = c.at();
        if c.remaining() < 8 {
            // MATLAB pads the end of some files; fewer than a tag's bytes cannot be data.
            break;
        }
        let (ty, payload) = c.element()?;
        match ty {
            MI_MATRIX => out.push(matrix(payload, at + 8, le)?),
            MI_COMPRESSED => {
                let cap = payload.len().saturating_mul(INFLATE_RATIO);
                let mut inflated = Vec::new();
                flate2::read::ZlibDecoder::new(payload)
                    .take(cap as u64 + 1)
                    .read_to_end(&mut inflated)
                    .map_err(|e| ParseError {
                        offset: at,
                        what: format!("compressed element does not inflate ({e})"),
                    })?;
                if inflated.len() > cap {
                    return err(
                        at,
                        "compressed element inflates beyond any real MATLAB data",
                    );
                }
                let mut inner = Cursor {
                    b: &inflated,
                    pos: 0,
                    base: at,
                    le,
                };
                let (ity, ipayload) = inner.element()?;
                if ity == MI_MATRIX {
                    out.push(matrix(ipayload, at, le)?);
                }
            }
            _ => {} // other top-level elements carry no variables we read
        }
    }
    Ok(out)
}

/// A hand-built v5 file: one matrix of class `class` stored as `ty` with `data`.
#[cfg(test)]
pub(crate) fn test_file(class: u32, ty: u32, dims: &[i32], name: &str, data: &[u8]) -> Vec<u8> {
    let mut out = vec![b' '; 116];
    out.extend_from_slice(&[0u8; 8]);
    out.extend_from_slice(&0x0100u16.to_le_bytes());
    out.extend_from_slice(b"IM");
    let mut body = Vec::new();
    let tag = |b: &mut Vec<u8>, t: u32, n: usize| {
        b.extend_from_slice(&t.to_le_bytes());
        b.extend_from_slice(&(n as u32).to_le_bytes());
    };
    let pad = |b: &mut Vec<u8>| {
        while b.len() % 8 != 0 {
            b.push(0)
        }
    };
    tag(&mut body, MI_UINT32, 8);
    body.extend_from_slice(&class.to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes());
    tag(&mut body, MI_INT32, 4 * dims.len());
    for d in dims {
        body.extend_from_slice(&d.to_le_bytes());
    }
    pad(&mut body);
    tag(&mut body, MI_INT8, name.len());
    body.extend_from_slice(name.as_bytes());
    pad(&mut body);
    tag(&mut body, ty, data.len());
    body.extend_from_slice(data);
    pad(&mut body);
    tag(&mut out, MI_MATRIX, body.len());
    out.extend_from_slice(&body);
    out
}

#[cfg(test)]
mod tests {
    use super::test_file as file;
    use super::*;

    #[test]
    fn int32_class_and_narrowed_doubles_read_as_numbers() {
        let vals: [i32; 6] = [1, -2, 3, 40000, -5, 6];
        let data: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
        let v = &parse(&file(12, MI_INT32, &[2, 3], "W0", &data)).unwrap()[0];
        assert_eq!(v.class, "int32");
        assert_eq!(
            v.real.as_deref().unwrap(),
            &[1.0, -2.0, 3.0, 40000.0, -5.0, 6.0]
        );
        // A double array that MATLAB narrowed to int16 storage.
        let data: Vec<u8> = [7i16, -8, 9, 10]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let v = &parse(&file(6, MI_INT16, &[1, 4], "x", &data)).unwrap()[0];
        assert_eq!(
            (v.class, v.real.as_deref().unwrap()),
            ("double", &[7.0, -8.0, 9.0, 10.0][..])
        );
    }

    #[test]
    fn value_count_must_match_the_dimensions() {
        let data: Vec<u8> = [1.0f64, 2.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let e = parse(&file(6, MI_DOUBLE, &[3, 3], "W0", &data)).unwrap_err();
        assert!(
            e.what.contains("9 values") && e.what.contains("holds 2"),
            "{e:?}"
        );
    }

    #[test]
    fn every_truncation_is_an_error_not_a_panic() {
        let data: Vec<u8> = (0..12).flat_map(|v| (v as f64).to_le_bytes()).collect();
        let f = file(6, MI_DOUBLE, &[3, 4], "W0", &data);
        assert!(parse(&f).is_ok());
        for n in 0..f.len() {
            let r = parse(&f[..n]);
            // The only cut that still parses is right after the header (no variables).
            assert!(
                r.is_err() || r.as_ref().unwrap().is_empty(),
                "cut at {n}: {r:?}"
            );
        }
    }

    #[test]
    fn families_are_told_apart() {
        let mut h73 = b"MATLAB 7.3 MAT-file, Platform: GLNXA64".to_vec();
        h73.resize(512, b' ');
        h73.extend_from_slice(b"\x89HDF\r\n\x1a\n");
        assert_eq!(family(&h73), Family::Hdf5);
        let data: Vec<u8> = (0..3).flat_map(|v| (v as f64).to_le_bytes()).collect();
        assert_eq!(
            family(&file(6, MI_DOUBLE, &[1, 3], "x", &data)),
            Family::Level5
        );
        // v4: type 0 (little-endian double full), 3 x 1, real, name "x\0"
        let mut v4 = Vec::new();
        for w in [0u32, 3, 1, 0, 2] {
            v4.extend_from_slice(&w.to_le_bytes());
        }
        v4.extend_from_slice(b"x\0");
        v4.extend_from_slice(&data);
        assert_eq!(family(&v4), Family::Level4);
        assert_eq!(
            family(b"hello world, not a mat file at all........"),
            Family::Unknown
        );
    }
}
