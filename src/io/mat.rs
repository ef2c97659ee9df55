//! MATLAB v5 MAT-files as published with the paper's simulation code.
//!
//! `W0` is 3N x n: rows 3k..3k+2 (0-based) are x, y, z of worm k, columns are points.
//! A trajectory `W` is 3N x n x T; `frame` picks one time point (default: the last).
//! `diskR`, the radius of the authors' cylindrical container, goes into provenance.
//! Lengths are the authors' simulation units, where the worm radius is h = 0.3; the
//! file does not store h, so the reader leaves it unset unless the caller supplies it.
//!
//! Writing ([`write_tangle`], [`write_arrays`]) produces uncompressed level-5 files of
//! real double arrays in the same layout, so generated or converted tangles (and
//! simulated trajectories `W`) can go back to the authors' MATLAB code.

use crate::error::{Error, Result};
use crate::io::mat5;
use crate::tangle::{Tangle, Worm, P3};
use std::path::Path;

/// Read `W0` (or frame `frame` of `W`) from a MAT-file.
pub(crate) fn read_tangle(path: &Path, frame: Option<usize>) -> Result<Tangle> {
    let bytes = crate::io::read_bytes(path)?;
    match mat5::family(&bytes) {
        mat5::Family::Level5 => {}
        mat5::Family::Hdf5 => {
            return Err(Error::bad_input(
                path,
                "header",
                "a MATLAB v7.3 (HDF5) file, which tanglekit does not read",
                "in MATLAB, load it and save it again with save(FILE, 'W0', 'diskR', '-v7')",
            ))
        }
        mat5::Family::Level4 => {
            return Err(Error::bad_input(
                path,
                "header",
                "a MATLAB level-4 (v4) file, which tanglekit does not read",
                "in MATLAB, load it and save it again with save(FILE, 'W0', 'diskR', '-v7')",
            ))
        }
        mat5::Family::Unknown => {
            return Err(Error::bad_input(
                path,
                "header",
                "not a MATLAB MAT-file (no level-5 header: bytes 126-127 are not 'IM' or 'MI')",
                "give a file written by MATLAB's save(FILE, 'W0', '-v7'), or use .json/.csv",
            ))
        }
    }
    let vars = mat5::parse(&bytes).map_err(|e| {
        Error::bad_input(
            path,
            format!("byte {}", e.offset),
            format!("damaged MAT-file: {}", e.what),
            "save the file again from MATLAB with save(FILE, 'W0', '-v7')",
        )
    })?;
    let find = |n: &str| vars.iter().find(|v| v.name == n);
    let (name, arr) = match (find("W"), find("W0"), frame) {
        (Some(w), _, Some(_)) => ("W", w),
        (_, Some(w0), None) => ("W0", w0),
        (Some(w), None, None) => ("W", w),
        (None, Some(_), Some(_)) => {
            return Err(Error::bad_input(
                path,
                "variable W",
                "--frame was given but the file has no trajectory W (only W0)",
                "drop --frame",
            ))
        }
        (None, None, _) => {
            let names: Vec<_> = vars
                .iter()
                .map(|v| format!("{} ({})", v.name, v.class))
                .collect();
            return Err(Error::bad_input(
                path,
                "variables",
                format!("neither W0 nor W found (file has: {})", names.join(", ")),
                "the file must hold W0 (3N x n) or W (3N x n x T)",
            ));
        }
    };
    let size = arr.dims.clone();
    let data = match (&arr.real, arr.complex) {
        (Some(d), false) => d,
        _ => {
            return Err(Error::bad_input(
                path,
                format!("variable {name}"),
                format!(
                    "is a {}{} array, not real numbers",
                    if arr.complex { "complex " } else { "" },
                    arr.class
                ),
                "store the coordinates as a real double matrix",
            ))
        }
    };
    let rows = size[0];
    let cols = *size.get(1).unwrap_or(&1);
    let frames: usize = size.iter().skip(2).product::<usize>().max(1);
    if rows == 0 || rows % 3 != 0 || cols < 3 || size.len() > 3 {
        let hint = if cols % 3 == 0 && rows >= 3 && size.len() <= 3 {
            format!(
                "it looks transposed ({cols} columns would be {} worms of {rows} points): \
                 save {name} = {name}.' instead",
                cols / 3
            )
        } else {
            "rows 3k..3k+2 must hold x, y, z of worm k, one column per point".to_string()
        };
        return Err(Error::bad_input(
            path,
            format!("variable {name}"),
            format!("has shape {size:?}; expected 3N x n with n >= 3 (or 3N x n x T)"),
            hint,
        ));
    }
    let f = match frame {
        Some(f) if f >= frames => {
            return Err(Error::bad_input(
                path,
                format!("variable {name}"),
                format!("frame {f} requested but the trajectory has {frames} frames (0-based)"),
                format!("use --frame between 0 and {}", frames - 1),
            ))
        }
        Some(f) => f,
        None => frames - 1,
    };
    let at = |r: usize, c: usize| data[r + rows * c + rows * cols * f];
    let worms_of = |rows: usize, cols: usize, at: &dyn Fn(usize, usize) -> f64| -> Vec<Worm> {
        (0..rows / 3)
            .map(|k| Worm {
                id: k,
                label: None,
                points: (0..cols)
                    .map(|c| P3::new(at(3 * k, c), at(3 * k + 1, c), at(3 * k + 2, c)))
                    .collect(),
                cut_ends: Default::default(),
            })
            .collect()
    };
    let worms = worms_of(rows, cols, &at);
    if cols % 3 == 0 && rows >= 3 {
        // Both readings are possible shapes. The authors' worms have nearly equal point
        // spacing (0.58-0.61), and a transposed array read as given strings together
        // coordinates of different points, so its spacing scatters widely.
        let as_given = spacing_spread(&worms);
        let flipped = spacing_spread(&worms_of(cols, rows, &|r, c| at(c, r)));
        if as_given > 0.3 && flipped < 0.25 * as_given {
            return Err(Error::bad_input(
                path,
                format!("variable {name}"),
                format!(
                    "{name} looks transposed: read as {rows} x {cols} ({} worms of {cols} points) \
                     its point spacing varies by {:.0} %, read as {cols} x {rows} ({} worms of \
                     {rows} points) by {:.0} %",
                    rows / 3,
                    100.0 * as_given,
                    cols / 3,
                    100.0 * flipped
                ),
                format!("save {name} = {name}.' (3N x n: rows x, y, z of each worm)"),
            ));
        }
    }
    let mut tangle = Tangle::new(worms, None, "sim").map_err(|e| e.in_file(path))?;
    tangle.provenance.insert("mat_variable".into(), name.into());
    if name == "W" {
        tangle.provenance.insert("frame".into(), f.into());
    }
    if let Some(d) = find("diskR") {
        match d.real.as_deref() {
            Some([r]) if r.is_finite() && *r > 0.0 => {
                tangle.provenance.insert("diskR".into(), (*r).into());
            }
            _ => {
                return Err(Error::bad_input(
                    path,
                    "variable diskR",
                    format!(
                        "the container radius must be one positive number, found {} {:?}{}",
                        d.class,
                        d.dims,
                        d.real
                            .as_deref()
                            .filter(|v| v.len() == 1)
                            .map(|v| format!(" = {}", v[0]))
                            .unwrap_or_default()
                    ),
                    "set diskR to the cylinder radius (simulation units) or remove it",
                ))
            }
        }
    }
    Ok(tangle)
}

/// Coefficient of variation of the segment lengths over all worms: about 0.01 for the
/// authors' files, of order 1 for an array read with rows and columns swapped.
fn spacing_spread(worms: &[Worm]) -> f64 {
    let d: Vec<f64> = worms
        .iter()
        .flat_map(|w| w.points.windows(2).map(|s| (s[1] - s[0]).norm()))
        .collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    if mean.is_nan() || mean <= 0.0 {
        return f64::INFINITY;
    }
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    var.sqrt() / mean
}

/// The authors' container radius, if the tangle came from one of their files.
pub fn disk_radius(tangle: &Tangle) -> Option<f64> {
    tangle.container_radius()
}

/// One real double array for [`write_arrays`]: `dims` in MATLAB order, `data` in
/// column-major (first index fastest) order, as MATLAB stores it.
#[derive(Debug, Clone)]
pub struct MatArray<'a> {
    pub name: &'a str,
    pub dims: Vec<usize>,
    pub data: &'a [f64],
}

fn push_tag(out: &mut Vec<u8>, ty: u32, n: usize) {
    out.extend_from_slice(&ty.to_le_bytes());
    out.extend_from_slice(&(n as u32).to_le_bytes());
}

fn pad8(out: &mut Vec<u8>) {
    while out.len() % 8 != 0 {
        out.push(0);
    }
}

/// The bytes of a level-5 MAT-file (uncompressed, little-endian) holding real double
/// arrays: what MATLAB's `load` and the authors' scripts read.
pub(crate) fn mat_bytes(arrays: &[MatArray]) -> Result<Vec<u8>> {
    use mat5::{MI_DOUBLE, MI_INT32, MI_INT8, MI_MATRIX, MI_UINT32};
    const MX_DOUBLE_CLASS: u32 = 6;
    let mut out = Vec::new();
    let mut text = format!(
        "MATLAB 5.0 MAT-file, written by tanglekit {}",
        env!("CARGO_PKG_VERSION")
    )
    .into_bytes();
    text.resize(116, b' ');
    out.extend_from_slice(&text);
    out.extend_from_slice(&[0u8; 8]); // no subsystem data
    out.extend_from_slice(&0x0100u16.to_le_bytes());
    out.extend_from_slice(b"IM");
    for a in arrays {
        let n: usize = a.dims.iter().product();
        let ok_name = !a.name.is_empty()
            && a.name
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_alphabetic())
            && a.name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok_name || a.dims.len() < 2 || n != a.data.len() {
            return Err(Error::Invalid(format!(
                "MAT array '{}': dims {:?} hold {n} values but {} were given (names: letter then letters, digits, _; at least 2 dims)",
                a.name,
                a.dims,
                a.data.len()
            )));
        }
        let mut body = Vec::new();
        push_tag(&mut body, MI_UINT32, 8);
        body.extend_from_slice(&MX_DOUBLE_CLASS.to_le_bytes());
        body.extend_from_slice(&0u32.to_le_bytes());
        push_tag(&mut body, MI_INT32, 4 * a.dims.len());
        for &d in &a.dims {
            body.extend_from_slice(&(d as i32).to_le_bytes());
        }
        pad8(&mut body);
        push_tag(&mut body, MI_INT8, a.name.len());
        body.extend_from_slice(a.name.as_bytes());
        pad8(&mut body);
        push_tag(&mut body, MI_DOUBLE, 8 * n);
        for &v in a.data {
            body.extend_from_slice(&v.to_le_bytes());
        }
        pad8(&mut body);
        push_tag(&mut out, MI_MATRIX, body.len());
        out.extend_from_slice(&body);
    }
    Ok(out)
}

/// Write real double arrays as a MAT-file, atomically.
pub fn write_arrays(path: &Path, arrays: &[MatArray]) -> Result<()> {
    let bytes = mat_bytes(arrays)?;
    crate::io::write_bytes_atomic(path, &bytes)
}

/// Write a tangle in the authors' layout: `W0` (3N x n) and, when the provenance has it,
/// `diskR`. Every worm must have the same number of points (resample first otherwise).
/// The worm radius and units are not stored, as in the authors' files.
pub fn write_tangle(tangle: &Tangle, path: &Path) -> Result<()> {
    let n = tangle.worms()[0].points.len();
    if let Some((k, w)) = tangle
        .worms()
        .iter()
        .enumerate()
        .find(|(_, w)| w.points.len() != n)
    {
        return Err(Error::bad_input(
            path,
            format!("worm {} (index {k})", w.id),
            format!(
                "has {} points but worm {} has {n}; W0 needs the same count for every worm",
                w.points.len(),
                tangle.worms()[0].id
            ),
            "resample the worms to a common number of points, or write .json",
        ));
    }
    let rows = 3 * tangle.n_worms();
    let mut data = vec![0.0; rows * n];
    for (k, w) in tangle.worms().iter().enumerate() {
        for (c, p) in w.points.iter().enumerate() {
            data[3 * k + rows * c] = p.x;
            data[3 * k + 1 + rows * c] = p.y;
            data[3 * k + 2 + rows * c] = p.z;
        }
    }
    let mut arrays = vec![MatArray {
        name: "W0",
        dims: vec![rows, n],
        data: &data,
    }];
    let disk = disk_radius(tangle).map(|r| [r]);
    if let Some(d) = &disk {
        arrays.push(MatArray {
            name: "diskR",
            dims: vec![1, 1],
            data: d,
        });
    }
    write_arrays(path, &arrays)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("tk-mat-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn written_files_read_back_exactly() {
        let worms: Vec<Worm> = (0..3)
            .map(|k| {
                Worm::new(
                    k,
                    (0..5)
                        .map(|i| P3::new(i as f64 * 0.6, k as f64 + 1.0 / 3.0, -(i as f64)))
                        .collect(),
                )
            })
            .collect();
        let mut t = Tangle::new(worms, None, "sim").unwrap();
        t.provenance.insert("diskR".into(), 21.5.into());
        let d = dir("rt");
        let p = d.join("t.mat");
        write_tangle(&t, &p).unwrap();
        let back = read_tangle(&p, None).unwrap();
        assert_eq!(back.worms(), t.worms());
        assert_eq!(disk_radius(&back), Some(21.5));
        // a trajectory W (3N x n x T) and frame selection
        let (rows, n, frames) = (3, 4, 3);
        let data: Vec<f64> = (0..rows * n * frames).map(|i| i as f64).collect();
        let p = d.join("w.mat");
        write_arrays(
            &p,
            &[MatArray {
                name: "W",
                dims: vec![rows, n, frames],
                data: &data,
            }],
        )
        .unwrap();
        let f1 = read_tangle(&p, Some(1)).unwrap();
        // element (r, c, f) sits at r + rows c + rows n f
        assert_eq!(f1.worms()[0].points[2], P3::new(18.0, 19.0, 20.0));
        let last = read_tangle(&p, None).unwrap();
        assert_eq!(last.worms()[0].points[0], P3::new(24.0, 25.0, 26.0));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn unequal_worms_cannot_be_w0() {
        let t = Tangle::new(
            vec![
                Worm::new(0, (0..4).map(|i| P3::new(i as f64, 0.0, 0.0)).collect()),
                Worm::new(7, (0..5).map(|i| P3::new(i as f64, 1.0, 0.0)).collect()),
            ],
            None,
            "sim",
        )
        .unwrap();
        let d = dir("uneq");
        let e = write_tangle(&t, &d.join("x.mat")).unwrap_err().to_string();
        assert!(e.contains("worm 7") && e.contains("5 points"), "{e}");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0);
        std::fs::remove_dir_all(&d).unwrap();
    }

    use crate::io::mat5::test_file;

    /// `n_worms` gently curved worms of `n` points spaced 0.6 apart, as W0 data.
    fn w0(n_worms: usize, n: usize) -> Vec<f64> {
        let rows = 3 * n_worms;
        let mut d = vec![0.0; rows * n];
        for k in 0..n_worms {
            for c in 0..n {
                let a = 0.05 * c as f64;
                d[3 * k + rows * c] = 12.0 * a.sin();
                d[3 * k + 1 + rows * c] = 12.0 * (1.0 - a.cos()) + 2.0 * k as f64;
                d[3 * k + 2 + rows * c] = 1.0 + 0.3 * k as f64;
            }
        }
        d
    }

    #[test]
    fn an_int32_w0_reads_as_numbers() {
        let d = dir("int32");
        let vals: Vec<i32> = (0..12).map(|i| i * 2).collect();
        let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
        let p = d.join("i.mat");
        std::fs::write(&p, test_file(12, 5, &[3, 4], "W0", &bytes)).unwrap();
        let t = read_tangle(&p, None).unwrap();
        assert_eq!(t.worms()[0].points[1], P3::new(6.0, 8.0, 10.0));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_transposed_w0_is_named_with_the_fix() {
        let d = dir("transposed");
        // 8 worms of 42 points stored 42 x 24 (and 21 worms as 42 x 63): both have a row
        // count divisible by 3, so the shape alone cannot tell.
        for n_worms in [8usize, 21] {
            let good = w0(n_worms, 42);
            let rows = 3 * n_worms;
            let mut flipped = vec![0.0; good.len()];
            for r in 0..rows {
                for c in 0..42 {
                    flipped[c + 42 * r] = good[r + rows * c];
                }
            }
            let p = d.join(format!("t{n_worms}.mat"));
            let arr = |data: &[f64], dims: Vec<usize>| {
                write_arrays(
                    &p,
                    &[MatArray {
                        name: "W0",
                        dims,
                        data,
                    }],
                )
                .unwrap();
                read_tangle(&p, None)
            };
            let ok = arr(&good, vec![rows, 42]).unwrap();
            assert_eq!(ok.n_worms(), n_worms);
            let e = arr(&flipped, vec![42, rows]).unwrap_err().to_string();
            assert!(
                e.contains("looks transposed") && e.contains(&format!("{n_worms} worms of 42")),
                "{e}"
            );
            assert!(e.contains("W0 = W0.'"), "{e}");
        }
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_negative_disk_radius_is_an_error() {
        let d = dir("disk");
        let p = d.join("d.mat");
        let data = w0(2, 10);
        write_arrays(
            &p,
            &[
                MatArray {
                    name: "W0",
                    dims: vec![6, 10],
                    data: &data,
                },
                MatArray {
                    name: "diskR",
                    dims: vec![1, 1],
                    data: &[-5.0],
                },
            ],
        )
        .unwrap();
        let e = read_tangle(&p, None).unwrap_err().to_string();
        assert!(
            e.contains("diskR") && e.contains("-5") && e.contains("d.mat"),
            "{e}"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn other_mat_families_are_named_with_the_fix() {
        let d = dir("families");
        let p = d.join("h.mat");
        let mut h73 = b"MATLAB 7.3 MAT-file, Platform: GLNXA64".to_vec();
        h73.resize(512, b' ');
        h73.extend_from_slice(b"\x89HDF\r\n\x1a\n");
        h73.resize(2048, 0);
        std::fs::write(&p, &h73).unwrap();
        let e = read_tangle(&p, None).unwrap_err().to_string();
        assert!(e.contains("v7.3") && e.contains("'-v7'"), "{e}");
        // Every truncation of a valid file is an error (or, cut right after the header,
        // "no W0"), never a panic; so is every single-byte corruption of its tags.
        let good = d.join("g.mat");
        let data = w0(2, 5);
        write_arrays(
            &good,
            &[MatArray {
                name: "W0",
                dims: vec![6, 5],
                data: &data,
            }],
        )
        .unwrap();
        let bytes = std::fs::read(&good).unwrap();
        for n in 0..bytes.len() {
            std::fs::write(&p, &bytes[..n]).unwrap();
            assert!(read_tangle(&p, None).is_err(), "cut at {n}");
        }
        for i in 0..bytes.len() {
            for flip in [0x01u8, 0x80, 0xff] {
                let mut b = bytes.clone();
                b[i] ^= flip;
                std::fs::write(&p, &b).unwrap();
                let _ = read_tangle(&p, None); // must not panic
            }
        }
        std::fs::remove_dir_all(&d).unwrap();
    }
}
