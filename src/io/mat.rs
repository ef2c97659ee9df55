//! MATLAB v5 MAT-files as published with the paper's simulation code.
//!
//! `W0` is 3N x n: rows 3k..3k+2 (0-based) are x, y, z of worm k, columns are points.
//! A trajectory `W` is 3N x n x T; `frame` picks one time point (default: the last).
//! `diskR`, the radius of the authors' cylindrical container, goes into provenance.
//! Lengths are the authors' simulation units, where the worm radius is h = 0.3; the
//! file does not store h, so the reader leaves it unset unless the caller supplies it.

use crate::error::{Error, Result};
use crate::tangle::{Tangle, Worm, P3};
use std::path::Path;

fn as_f64(data: &matfile::NumericData) -> Option<Vec<f64>> {
    use matfile::NumericData as N;
    Some(match data {
        N::Double { real, .. } => real.clone(),
        N::Single { real, .. } => real.iter().map(|&x| x as f64).collect(),
        N::Int32 { real, .. } => real.iter().map(|&x| x as f64).collect(),
        N::Int16 { real, .. } => real.iter().map(|&x| x as f64).collect(),
        N::UInt8 { real, .. } => real.iter().map(|&x| x as f64).collect(),
        _ => return None,
    })
}

/// Read `W0` (or frame `frame` of `W`) from a MAT-file.
pub fn read_tangle(path: &Path, frame: Option<usize>) -> Result<Tangle> {
    let bytes = crate::io::read_bytes(path)?;
    let mat = matfile::MatFile::parse(bytes.as_slice()).map_err(|e| {
        Error::bad_input(
            path,
            "header",
            format!("not a readable MATLAB v5 file: {e:?}"),
            "save it from MATLAB with save(..., '-v7') (v7.3/HDF5 files are not supported)",
        )
    })?;
    let (name, arr) = match (mat.find_by_name("W"), mat.find_by_name("W0"), frame) {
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
            let names: Vec<_> = mat.arrays().iter().map(|a| a.name().to_string()).collect();
            return Err(Error::bad_input(
                path,
                "variables",
                format!("neither W0 nor W found (file has: {})", names.join(", ")),
                "the file must hold W0 (3N x n) or W (3N x n x T)",
            ));
        }
    };
    let size = arr.size().clone();
    let data = as_f64(arr.data()).ok_or_else(|| {
        Error::bad_input(
            path,
            format!("variable {name}"),
            "not a real numeric array",
            "store the coordinates as doubles",
        )
    })?;
    let rows = size[0];
    let cols = *size.get(1).unwrap_or(&1);
    let frames: usize = size.iter().skip(2).product::<usize>().max(1);
    if rows == 0 || rows % 3 != 0 || cols < 3 || size.len() > 3 {
        return Err(Error::bad_input(
            path,
            format!("variable {name}"),
            format!("has shape {size:?}; expected 3N x n with n >= 3 (or 3N x n x T)"),
            "rows 3k..3k+2 must hold x, y, z of worm k, one column per point",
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
    let n_worms = rows / 3;
    let at = |r: usize, c: usize| data[r + rows * c + rows * cols * f];
    let worms = (0..n_worms)
        .map(|k| Worm {
            id: k,
            label: None,
            points: (0..cols)
                .map(|c| P3::new(at(3 * k, c), at(3 * k + 1, c), at(3 * k + 2, c)))
                .collect(),
        })
        .collect();
    let mut tangle = Tangle::new(worms, None, "sim");
    tangle.provenance.insert("mat_variable".into(), name.into());
    if name == "W" {
        tangle.provenance.insert("frame".into(), f.into());
    }
    if let Some(d) = mat.find_by_name("diskR").and_then(|a| as_f64(a.data())) {
        if let Some(&r) = d.first() {
            tangle.provenance.insert("diskR".into(), r.into());
        }
    }
    Ok(tangle)
}

/// The authors' container radius, if the tangle came from one of their files.
pub fn disk_radius(tangle: &Tangle) -> Option<f64> {
    tangle.provenance.get("diskR").and_then(|v| v.as_f64())
}
