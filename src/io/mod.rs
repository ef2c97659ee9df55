//! Reading and writing tangles and results.
//!
//! Formats are chosen by file extension so that the CLI never needs a `--format`
//! flag. Every writer goes through [`write_atomic`]: output appears under its final
//! name only once it is complete, so an interrupted run never leaves a file that
//! looks finished.

pub mod csv;
pub mod json;
pub mod mat;
pub mod mat5;
pub mod report;
pub mod vtk;

use crate::error::{Error, Result};
use crate::tangle::Tangle;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Options that apply when turning a file into a [`Tangle`].
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// Overrides (or supplies) the worm radius h.
    pub worm_radius: Option<f64>,
    /// For trajectory files (`.mat` with `W`, 3N x n x T): which frame to take.
    pub frame: Option<usize>,
}

/// File formats tanglekit knows by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    TangleJson,
    Csv,
    Mat,
    Vtk,
    /// XML VTK polydata: written (for `.pvd` time series), not read.
    Vtp,
}

impl Format {
    pub(crate) fn from_path(path: &Path) -> Result<Format> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "json" => Ok(Format::TangleJson),
            "csv" => Ok(Format::Csv),
            "mat" => Ok(Format::Mat),
            "vtk" => Ok(Format::Vtk),
            "vtp" => Ok(Format::Vtp),
            _ if is_volume(path) => Err(Error::bad_input(
                path,
                "file name",
                "a NIfTI volume, not a tangle of centrelines",
                "turn a segmented volume into a tangle with `tanglekit reconstruct VOLUME --out DIR` (its DIR/tangle.json is the tangle)",
            )),
            _ => Err(Error::bad_input(
                path,
                "file name",
                format!("unknown tangle format '.{ext}'"),
                "use .json (tanglekit tangle), .csv (worm,x,y,z), .mat (W0 = 3N x n) .vtk (polydata) or .vtp (XML polydata, output only)",
            )),
        }
    }
}

/// Whether `path` names a NIfTI volume (`.nii`, `.nii.gz`, `.hdr`, `.img`), which the
/// tangle readers are often handed by mistake.
pub(crate) fn is_volume(path: &Path) -> bool {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    [".nii", ".nii.gz", ".hdr", ".img", ".hdr.gz", ".img.gz"]
        .iter()
        .any(|e| name.ends_with(e))
}

/// Load a tangle from any supported format and apply the options (the tangle is valid by
/// construction; an override radius is checked like the file's).
pub fn load_tangle(path: &Path, opts: &LoadOptions) -> Result<Tangle> {
    let format = Format::from_path(path)?;
    if opts.frame.is_some() && format != Format::Mat {
        return Err(Error::bad_input(
            path,
            "--frame",
            "only trajectory files (.mat with W, 3N x n x T) have frames",
            "drop --frame",
        ));
    }
    let mut tangle = match format {
        Format::TangleJson => json::read_tangle(path)?,
        Format::Mat => mat::read_tangle(path, opts.frame)?,
        Format::Vtk => vtk::read_vtk(path)?,
        Format::Vtp => {
            return Err(Error::bad_input(
                path,
                "file name",
                ".vtp files are written for ParaView but not read back",
                "read the tangle from .json, .csv, .mat or legacy .vtk",
            ))
        }
        Format::Csv => csv::read_tangle(path)?,
    };
    if let Some(h) = opts.worm_radius {
        tangle
            .set_worm_radius(Some(h))
            .map_err(|e| e.in_file(path))?;
    }
    tangle
        .provenance
        .entry("source_file")
        .or_insert_with(|| serde_json::Value::String(path.display().to_string()));
    Ok(tangle)
}

/// Fail early, before any work, when `path` does not name a format tangles can be saved in.
pub fn check_writable_format(path: &Path) -> Result<Format> {
    Format::from_path(path)
}

/// Save a tangle in the format its extension names.
pub fn save_tangle(tangle: &Tangle, path: &Path) -> Result<()> {
    match check_writable_format(path)? {
        Format::TangleJson => json::write_tangle(tangle, path),
        Format::Vtk => vtk::write_vtk(path, tangle, &[]),
        Format::Vtp => vtk::write_vtp(path, tangle, &[]),
        Format::Csv => csv::write_tangle(tangle, path),
        Format::Mat => mat::write_tangle(tangle, path),
    }
}

/// Write a file under a temporary name beside it, then rename it into place.
pub fn write_atomic<F>(path: &Path, fill: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    let tmp = temp_name(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// Write bytes atomically (see [`write_atomic`]).
pub(crate) fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
}

/// Serialize any value as pretty JSON, atomically. Non-finite floats are refused
/// (serde_json would silently write `null`), so NaN never leaks into an output.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let v = serde_json::to_value(value).map_err(|e| Error::Invalid(e.to_string()))?;
    if let Some(where_) = find_null_float(&v, String::new()) {
        return Err(Error::Numerical(format!(
            "refusing to write {}: value at {where_} is not a finite number",
            path.display()
        )));
    }
    let mut text = serde_json::to_string_pretty(&v).map_err(|e| Error::Invalid(e.to_string()))?;
    text.push('\n');
    write_bytes_atomic(path, text.as_bytes())
}

/// Write a table through the csv crate (fields quoted where they need it), atomically.
/// An empty `header` writes no header line, for plain numeric matrices that
/// `numpy.loadtxt(f, delimiter=",")` or MATLAB `readmatrix` read as they are. Every CSV
/// result of the crate goes through here, so all of them share one quoting and one
/// number format (`{}` of f64: shortest text that reads back to the same value).
pub(crate) fn write_csv(
    path: &Path,
    header: &[&str],
    rows: impl IntoIterator<Item = Vec<String>>,
) -> Result<()> {
    let csv_err = |e: ::csv::Error| Error::io(path, std::io::Error::other(e.to_string()));
    let mut buf = Vec::new();
    {
        let mut w = ::csv::Writer::from_writer(&mut buf);
        if !header.is_empty() {
            w.write_record(header).map_err(csv_err)?;
        }
        for r in rows {
            w.write_record(&r).map_err(csv_err)?;
        }
        w.flush().map_err(|e| Error::io(path, e))?;
    }
    write_bytes_atomic(path, &buf)
}

/// serde_json turns NaN and infinities into `null`. Result files therefore never hold
/// a `null` (optional fields are skipped instead, `skip_serializing_if`), and any
/// `null` found is reported as a leaked non-finite number.
fn find_null_float(v: &serde_json::Value, at: String) -> Option<String> {
    match v {
        serde_json::Value::Null => Some(if at.is_empty() {
            "top level".into()
        } else {
            at
        }),
        serde_json::Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, x)| find_null_float(x, format!("{at}[{i}]"))),
        serde_json::Value::Object(m) => m
            .iter()
            .find_map(|(k, x)| find_null_float(x, format!("{at}.{k}"))),
        _ => None,
    }
}

fn temp_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    path.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

/// Create an output directory (and parents), naming it in the error.
pub fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}

/// Read a whole file, naming it in the error.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Read a whole text file; bytes that are not UTF-8 are refused naming the first bad
/// byte, with the reader's own `fix`.
pub(crate) fn read_text(path: &Path, fix: &str) -> Result<String> {
    String::from_utf8(read_bytes(path)?).map_err(|e| {
        Error::bad_input(
            path,
            format!("byte {}", e.utf8_error().valid_up_to()),
            "file is not UTF-8 text",
            fix,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_leaves_no_partial_file_on_failure() {
        let dir = std::env::temp_dir().join(format!("tk-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("out.txt");
        let r = write_atomic(&target, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("boom"))
        });
        assert!(r.is_err());
        assert!(!target.exists());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        write_bytes_atomic(&target, b"whole").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"whole");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn frame_is_refused_for_single_frame_formats() {
        let e = load_tangle(
            Path::new("t.json"),
            &LoadOptions {
                worm_radius: None,
                frame: Some(1),
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("t.json") && e.contains("--frame"), "{e}");
    }

    #[test]
    fn json_writer_refuses_nan() {
        let dir = std::env::temp_dir().join(format!("tk-nan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("r.json");
        let err = write_json(&target, &serde_json::json!({"a": [1.0, f64::NAN]})).unwrap_err();
        assert!(err.to_string().contains(".a[1]"), "{err}");
        assert!(!target.exists());
        let err = write_json(&target, &vec![f64::INFINITY]).unwrap_err();
        assert!(err.to_string().contains("[0]"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
