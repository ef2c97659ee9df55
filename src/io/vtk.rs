//! VTK export of tangles for ParaView: legacy polydata (`.vtk`), XML polydata (`.vtp`) and
//! ParaView collections (`.pvd`) for time series.
//!
//! Design:
//! - One polyline cell per worm, points in worm order, so ParaView's "Tube" filter
//!   draws each worm as a tube and colouring by a point array shows a field along it.
//! - Every file carries `worm_id` (the worm's [`Worm::id`]) as point data and as cell data,
//!   so "Threshold" on `worm_id` isolates a worm. When every worm has a source label that
//!   fits a 32-bit integer, `worm_label` is written as cell data too.
//! - Caller arrays (`strain`, `chirality`, ...) are per-point scalars given per worm,
//!   `point_data[k].1[w][i]` for point `i` of worm `w`. They are checked before anything
//!   is written: one value per point, finite (NaN never reaches a file, the error names
//!   array, worm and point), names without whitespace.
//! - In legacy files `worm_id` is the active `SCALARS` array and every other array sits
//!   in a `FIELD` block: VTK's legacy reader keeps only the first `SCALARS` of a section
//!   unless told otherwise, but always reads every `FIELD` array.
//! - Files are ASCII with shortest round-trip number formatting: exact values, readable
//!   by eye and by any tool, and at 10 000 worms x 40 points still only ~20 MB.
//! - ParaView's `.pvd` reader only opens XML VTK files, never legacy `.vtk`, so time
//!   series are written as `.vtp` frames ([`write_vtp`]) listed by [`write_pvd`], which
//!   refuses to list a legacy file.
//! - The legacy title line records units and worm radius, so [`read_vtk`] can turn a
//!   file written here back into a [`Tangle`] (`tanglekit convert out.vtk back.json`).

use crate::error::{Error, Result};
use crate::tangle::{Tangle, Worm, P3};
use std::fmt::Write as _;
use std::path::Path;

/// Per-point scalar arrays, one `Vec` per worm in tangle order.
pub(crate) type PointData<'a> = [(&'a str, &'a [Vec<f64>])];

/// Names the writer uses itself; caller arrays may not reuse them.
const RESERVED: [&str; 2] = ["worm_id", "worm_label"];

/// Check caller arrays against the tangle before any byte is written.
fn check_point_data(path: &Path, tangle: &Tangle, point_data: &PointData) -> Result<()> {
    for (ai, (name, per_worm)) in point_data.iter().enumerate() {
        let name_ok = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'));
        if !name_ok {
            return Err(Error::bad_input(
                path,
                format!("point array {ai}"),
                format!("array name '{name}' is not usable in VTK"),
                "use letters, digits, '_', '-' or '.' only",
            ));
        }
        if RESERVED.contains(name) || point_data[..ai].iter().any(|(n, _)| n == name) {
            return Err(Error::bad_input(
                path,
                format!("point array '{name}'"),
                "array name is used twice (worm_id and worm_label are written by tanglekit)",
                "give every array its own name",
            ));
        }
        if per_worm.len() != tangle.n_worms() {
            return Err(Error::bad_input(
                path,
                format!("point array '{name}'"),
                format!(
                    "has values for {} worms, the tangle has {}",
                    per_worm.len(),
                    tangle.n_worms()
                ),
                "pass one Vec of values per worm",
            ));
        }
        for (wi, (worm, vals)) in tangle.worms().iter().zip(per_worm.iter()).enumerate() {
            if vals.len() != worm.points.len() {
                return Err(Error::bad_input(
                    path,
                    format!("point array '{name}', worm {} (index {wi})", worm.id),
                    format!("has {} values for {} points", vals.len(), worm.points.len()),
                    "pass one value per centreline point",
                ));
            }
            if let Some(pi) = vals.iter().position(|v| !v.is_finite()) {
                return Err(Error::bad_input(
                    path,
                    format!(
                        "point array '{name}', worm {} (index {wi}), point {pi}",
                        worm.id
                    ),
                    format!("value {} is not finite", vals[pi]),
                    "fill undefined values (e.g. curve ends) before export",
                ));
            }
        }
    }
    Ok(())
}

/// Shortest text that parses back to the same `f64`, in plain notation for ordinary
/// magnitudes and exponent notation otherwise (both read by VTK's `>>` parsing).
/// Every point of the tangle, one `x y z` line each, worm after worm.
fn points_text(out: &mut String, tangle: &Tangle) {
    for w in tangle.worms() {
        for p in &w.points {
            num(out, p.x);
            out.push(' ');
            num(out, p.y);
            out.push(' ');
            num(out, p.z);
            out.push('\n');
        }
    }
}

fn num(out: &mut String, x: f64) {
    let a = x.abs();
    if a == 0.0 || (1e-4..1e7).contains(&a) {
        let _ = write!(out, "{x}");
    } else {
        let _ = write!(out, "{x:e}");
    }
}

/// Worm labels, when every worm has one that fits VTK's 32-bit int.
fn labels_i32(tangle: &Tangle) -> Option<Vec<i32>> {
    tangle
        .worms()
        .iter()
        .map(|w| w.label.and_then(|l| i32::try_from(l).ok()))
        .collect()
}

fn title(tangle: &Tangle) -> String {
    let mut t = format!(
        "tanglekit tangle units={}",
        sanitize_token(tangle.units().name())
    );
    if let Some(h) = tangle.worm_radius() {
        let _ = write!(t, " worm_radius={h:e}");
    }
    let _ = write!(t, " worms={}", tangle.n_worms());
    t
}

fn sanitize_token(s: &str) -> String {
    let t: String = s
        .chars()
        .map(|c| {
            if c.is_whitespace() || c == '=' {
                '_'
            } else {
                c
            }
        })
        .take(64)
        .collect();
    if t.is_empty() {
        "unknown".into()
    } else {
        t
    }
}

/// Legacy ASCII polydata text (VTK file version 4.2, which every ParaView since 5.0
/// and VTK 9 reads).
fn legacy_text(tangle: &Tangle, point_data: &PointData) -> String {
    let np = tangle.n_points();
    let nw = tangle.n_worms();
    let mut s = String::with_capacity(np * 64 + 256);
    s.push_str("# vtk DataFile Version 4.2\n");
    s.push_str(&title(tangle));
    s.push_str("\nASCII\nDATASET POLYDATA\n");
    let _ = writeln!(s, "POINTS {np} double");
    points_text(&mut s, tangle);
    let _ = writeln!(s, "LINES {nw} {}", nw + np);
    let mut base = 0usize;
    for w in tangle.worms() {
        let _ = write!(s, "{}", w.points.len());
        for i in 0..w.points.len() {
            let _ = write!(s, " {}", base + i);
        }
        s.push('\n');
        base += w.points.len();
    }
    let _ = writeln!(s, "CELL_DATA {nw}");
    s.push_str("SCALARS worm_id int 1\nLOOKUP_TABLE default\n");
    for w in tangle.worms() {
        let _ = writeln!(s, "{}", w.id);
    }
    if let Some(labels) = labels_i32(tangle) {
        s.push_str("FIELD FieldData 1\n");
        let _ = writeln!(s, "worm_label 1 {nw} int");
        for l in labels {
            let _ = writeln!(s, "{l}");
        }
    }
    let _ = writeln!(s, "POINT_DATA {np}");
    s.push_str("SCALARS worm_id int 1\nLOOKUP_TABLE default\n");
    for w in tangle.worms() {
        for _ in &w.points {
            let _ = writeln!(s, "{}", w.id);
        }
    }
    if !point_data.is_empty() {
        let _ = writeln!(s, "FIELD FieldData {}", point_data.len());
    }
    for (name, per_worm) in point_data {
        let _ = writeln!(s, "{name} 1 {np} double");
        for vals in per_worm.iter() {
            for &v in vals {
                num(&mut s, v);
                s.push('\n');
            }
        }
    }
    s
}

/// Write a tangle as legacy ASCII VTK polydata: one polyline per worm, `worm_id` as point
/// and cell data, and the caller's per-point scalars (e.g. `("strain", &eps)`).
///
/// Every array is checked against the tangle first; nothing is written on error.
pub fn write_vtk(path: &Path, tangle: &Tangle, point_data: &PointData) -> Result<()> {
    write_checked(path, tangle, point_data, legacy_text)
}

/// Validate the tangle and the arrays, then write `render`'s text atomically: both VTK
/// writers refuse the same inputs the same way.
fn write_checked(
    path: &Path,
    tangle: &Tangle,
    point_data: &PointData,
    render: fn(&Tangle, &PointData) -> String,
) -> Result<()> {
    check_point_data(path, tangle, point_data)?;
    crate::io::write_bytes_atomic(path, render(tangle, point_data).as_bytes())
}

fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c => o.push(c),
        }
    }
    o
}

fn xml_text(tangle: &Tangle, point_data: &PointData) -> String {
    let np = tangle.n_points();
    let nw = tangle.n_worms();
    let mut s = String::with_capacity(np * 64 + 1024);
    s.push_str("<?xml version=\"1.0\"?>\n");
    let _ = writeln!(s, "<!-- {} -->", xml_escape(&title(tangle)));
    s.push_str("<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n");
    s.push_str("  <PolyData>\n");
    let _ = writeln!(
        s,
        "    <Piece NumberOfPoints=\"{np}\" NumberOfVerts=\"0\" NumberOfLines=\"{nw}\" \
         NumberOfStrips=\"0\" NumberOfPolys=\"0\">"
    );
    s.push_str("      <PointData Scalars=\"worm_id\">\n");
    s.push_str("        <DataArray type=\"Int32\" Name=\"worm_id\" format=\"ascii\">\n");
    for w in tangle.worms() {
        for _ in &w.points {
            let _ = write!(s, "{} ", w.id);
        }
    }
    s.push_str("\n        </DataArray>\n");
    for (name, per_worm) in point_data {
        let _ = writeln!(
            s,
            "        <DataArray type=\"Float64\" Name=\"{name}\" format=\"ascii\">"
        );
        for vals in per_worm.iter() {
            for &v in vals {
                num(&mut s, v);
                s.push(' ');
            }
        }
        s.push_str("\n        </DataArray>\n");
    }
    s.push_str("      </PointData>\n      <CellData Scalars=\"worm_id\">\n");
    s.push_str("        <DataArray type=\"Int32\" Name=\"worm_id\" format=\"ascii\">\n");
    for w in tangle.worms() {
        let _ = write!(s, "{} ", w.id);
    }
    s.push_str("\n        </DataArray>\n");
    if let Some(labels) = labels_i32(tangle) {
        s.push_str("        <DataArray type=\"Int32\" Name=\"worm_label\" format=\"ascii\">\n");
        for l in labels {
            let _ = write!(s, "{l} ");
        }
        s.push_str("\n        </DataArray>\n");
    }
    s.push_str("      </CellData>\n      <Points>\n");
    s.push_str(
        "        <DataArray type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" format=\"ascii\">\n",
    );
    points_text(&mut s, tangle);
    s.push_str("        </DataArray>\n      </Points>\n      <Lines>\n");
    s.push_str("        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    for i in 0..np {
        let _ = write!(s, "{i} ");
    }
    s.push_str("\n        </DataArray>\n");
    s.push_str("        <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
    let mut end = 0usize;
    for w in tangle.worms() {
        end += w.points.len();
        let _ = write!(s, "{end} ");
    }
    s.push_str("\n        </DataArray>\n      </Lines>\n");
    s.push_str("    </Piece>\n  </PolyData>\n</VTKFile>\n");
    s
}

/// Write the same content as [`write_vtk`] as XML polydata (`.vtp`, ASCII), the form a
/// ParaView `.pvd` time series can reference.
pub fn write_vtp(path: &Path, tangle: &Tangle, point_data: &PointData) -> Result<()> {
    write_checked(path, tangle, point_data, xml_text)
}

/// Extensions of XML VTK data files, the only ones ParaView's collection reader opens.
const XML_VTK_EXT: [&str; 6] = ["vtp", "vtu", "vti", "vtr", "vts", "vtm"];

/// Write a ParaView collection (`.pvd`) listing `(time, file)` frames, `file` relative to
/// the `.pvd`'s directory. Times must be finite and increasing; files must be XML VTK
/// (`.vtp` from [`write_vtp`]) because ParaView cannot open legacy `.vtk` from a `.pvd`.
pub fn write_pvd(path: &Path, frames: &[(f64, &str)]) -> Result<()> {
    for (k, (t, f)) in frames.iter().enumerate() {
        let place = format!("frame {k} ({f})");
        if !t.is_finite() {
            return Err(Error::bad_input(
                path,
                place,
                format!("time {t} is not finite"),
                "give every frame a finite time",
            ));
        }
        if k > 0 && *t <= frames[k - 1].0 {
            return Err(Error::bad_input(
                path,
                place,
                format!("time {t} does not increase (previous {})", frames[k - 1].0),
                "list frames in increasing time",
            ));
        }
        let ext = Path::new(f)
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .unwrap_or_default();
        if !XML_VTK_EXT.contains(&ext.as_str()) {
            return Err(Error::bad_input(
                path,
                place,
                format!("'{f}' is not an XML VTK file; ParaView's .pvd reader cannot open it"),
                "write the frames with io::vtk::write_vtp (.vtp)",
            ));
        }
    }
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n");
    s.push_str("<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n");
    s.push_str("  <Collection>\n");
    for (t, f) in frames {
        let mut ts = String::new();
        num(&mut ts, *t);
        let _ = writeln!(
            s,
            "    <DataSet timestep=\"{ts}\" group=\"\" part=\"0\" file=\"{}\"/>",
            xml_escape(f)
        );
    }
    s.push_str("  </Collection>\n</VTKFile>\n");
    crate::io::write_bytes_atomic(path, s.as_bytes())
}

/// Legacy ASCII polydata as parsed by [`parse_vtk`]: points, polylines (point indices)
/// and named scalar arrays.
#[derive(Debug, Clone, Default)]
pub struct VtkPolyData {
    pub title: String,
    pub points: Vec<P3>,
    pub lines: Vec<Vec<usize>>,
    /// `(name, values)` for each `SCALARS` or scalar `FIELD` array under `POINT_DATA`.
    pub point_arrays: Vec<(String, Vec<f64>)>,
    /// `(name, values)` for each `SCALARS` or scalar `FIELD` array under `CELL_DATA`.
    pub cell_arrays: Vec<(String, Vec<f64>)>,
}

impl VtkPolyData {
    pub fn point_array(&self, name: &str) -> Option<&[f64]> {
        self.point_arrays
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }
    pub(crate) fn cell_array(&self, name: &str) -> Option<&[f64]> {
        self.cell_arrays
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }
}

/// Tokens with their 1-based line numbers, so parse errors can name the line.
struct Tokens<'a> {
    items: Vec<(usize, &'a str)>,
    at: usize,
    path: &'a Path,
}

impl<'a> Tokens<'a> {
    fn next(&mut self, what: &str) -> Result<(usize, &'a str)> {
        let t = self.items.get(self.at).copied().ok_or_else(|| {
            Error::bad_input(
                self.path,
                "end of file",
                format!("file ends where {what} was expected"),
                "the file is truncated; write it again",
            )
        })?;
        self.at += 1;
        Ok(t)
    }
    /// Tokens left: the most values a count in the file can still be backed by, so
    /// a huge count never sizes an allocation.
    fn remaining(&self) -> usize {
        self.items.len() - self.at.min(self.items.len())
    }
    fn peek(&self) -> Option<&'a str> {
        self.items.get(self.at).map(|t| t.1)
    }
    fn number<T: std::str::FromStr>(&mut self, what: &str) -> Result<T> {
        let (line, tok) = self.next(what)?;
        tok.parse::<T>().map_err(|_| {
            Error::bad_input(
                self.path,
                format!("line {line}"),
                format!("'{tok}' is not a valid {what}"),
                "the file is not ASCII VTK polydata as tanglekit writes it",
            )
        })
    }
    fn keyword(&mut self, want: &str) -> Result<usize> {
        let (line, tok) = self.next(want)?;
        if !tok.eq_ignore_ascii_case(want) {
            return Err(Error::bad_input(
                self.path,
                format!("line {line}"),
                format!("expected '{want}', found '{tok}'"),
                "the file is not ASCII VTK polydata as tanglekit writes it",
            ));
        }
        Ok(line)
    }
}

/// Parse legacy ASCII polydata with `POINTS`, `LINES` and `SCALARS`/`FIELD` point/cell data
/// (the subset [`write_vtk`] writes; also what most tools export for curves).
pub fn parse_vtk(text: &str, path: &Path) -> Result<VtkPolyData> {
    let mut lines = text.lines();
    let head = lines.next().unwrap_or("");
    if !head.starts_with("# vtk DataFile") {
        return Err(Error::bad_input(
            path,
            "line 1",
            "missing the '# vtk DataFile Version' header",
            "this is not a legacy VTK file",
        ));
    }
    let title = lines.next().unwrap_or("").to_string();
    let mut items = Vec::new();
    for (i, l) in text.lines().enumerate().skip(2) {
        for tok in l.split_whitespace() {
            items.push((i + 1, tok));
        }
    }
    let mut tk = Tokens { items, at: 0, path };
    let (line, fmt) = tk.next("ASCII")?;
    if !fmt.eq_ignore_ascii_case("ASCII") {
        return Err(Error::bad_input(
            path,
            format!("line {line}"),
            format!("data format is '{fmt}'; only ASCII legacy VTK is read"),
            "save the file as ASCII (or as tangle JSON)",
        ));
    }
    tk.keyword("DATASET")?;
    let (line, kind) = tk.next("POLYDATA")?;
    if !kind.eq_ignore_ascii_case("POLYDATA") {
        return Err(Error::bad_input(
            path,
            format!("line {line}"),
            format!("dataset is '{kind}', not POLYDATA"),
            "export the curves as polydata with one polyline per worm",
        ));
    }
    let mut out = VtkPolyData {
        title,
        ..Default::default()
    };
    // 0 = none, 1 = point data, 2 = cell data
    let mut section = 0;
    while let Some(tok) = tk.peek() {
        let (line, tok) = tk.next(tok)?;
        match tok.to_ascii_uppercase().as_str() {
            "POINTS" => {
                let n: usize = tk.number("point count")?;
                tk.next("point type")?;
                out.points.reserve(n.min(tk.remaining() / 3));
                for _ in 0..n {
                    let x = tk.number("coordinate")?;
                    let y = tk.number("coordinate")?;
                    let z = tk.number("coordinate")?;
                    out.points.push(P3::new(x, y, z));
                }
            }
            "LINES" => {
                let n: usize = tk.number("line count")?;
                let _size: usize = tk.number("line list size")?;
                for _ in 0..n {
                    let k: usize = tk.number("point count of a line")?;
                    let mut ids = Vec::with_capacity(k.min(tk.remaining()));
                    for _ in 0..k {
                        let id: usize = tk.number("point index")?;
                        if id >= out.points.len() {
                            return Err(Error::bad_input(
                                path,
                                format!("LINES, line {}", out.lines.len()),
                                format!("point index {id} out of range"),
                                "the file is inconsistent; write it again",
                            ));
                        }
                        ids.push(id);
                    }
                    out.lines.push(ids);
                }
            }
            "POINT_DATA" => {
                let _: usize = tk.number("point count")?;
                section = 1;
            }
            "CELL_DATA" => {
                let _: usize = tk.number("cell count")?;
                section = 2;
            }
            "SCALARS" => {
                let (_, name) = tk.next("array name")?;
                tk.next("array type")?;
                // optional component count, then LOOKUP_TABLE name
                if tk.peek().is_some_and(|t| t.parse::<usize>().is_ok()) {
                    let c: usize = tk.number("component count")?;
                    if c != 1 {
                        return Err(Error::bad_input(
                            path,
                            format!("line {line}"),
                            format!("array '{name}' has {c} components; only scalars are read"),
                            "store one value per point",
                        ));
                    }
                }
                tk.keyword("LOOKUP_TABLE")?;
                tk.next("lookup table name")?;
                let n = match section {
                    1 => out.points.len(),
                    2 => out.lines.len(),
                    _ => {
                        return Err(Error::bad_input(
                            path,
                            format!("line {line}"),
                            "SCALARS before POINT_DATA or CELL_DATA",
                            "the file is not valid legacy VTK",
                        ))
                    }
                };
                let mut vals = Vec::with_capacity(n);
                for _ in 0..n {
                    vals.push(tk.number::<f64>("scalar value")?);
                }
                if section == 1 {
                    out.point_arrays.push((name.to_string(), vals));
                } else {
                    out.cell_arrays.push((name.to_string(), vals));
                }
            }
            "FIELD" => {
                tk.next("field name")?;
                let k: usize = tk.number("field array count")?;
                for _ in 0..k {
                    let (_, name) = tk.next("array name")?;
                    let c: usize = tk.number("component count")?;
                    let n: usize = tk.number("tuple count")?;
                    tk.next("array type")?;
                    let total = n.checked_mul(c).ok_or_else(|| {
                        Error::bad_input(
                            path,
                            format!("line {line}, FIELD array '{name}'"),
                            format!("{c} components x {n} tuples overflows"),
                            "the file is corrupt; write it again",
                        )
                    })?;
                    let mut vals = Vec::with_capacity(total.min(tk.remaining()));
                    for _ in 0..total {
                        vals.push(tk.number::<f64>("field value")?);
                    }
                    if c != 1 {
                        continue; // only scalar arrays are kept
                    }
                    match section {
                        1 => out.point_arrays.push((name.to_string(), vals)),
                        2 => out.cell_arrays.push((name.to_string(), vals)),
                        _ => {}
                    }
                }
            }
            other => {
                return Err(Error::bad_input(
                    path,
                    format!("line {line}"),
                    format!("unsupported VTK section '{other}'"),
                    "only POINTS, LINES, SCALARS and FIELD point/cell data are read",
                ))
            }
        }
    }
    Ok(out)
}

/// Read a legacy ASCII `.vtk` polydata file as a tangle: one worm per polyline; worm ids
/// from the `worm_id` cell array when present; units and worm radius from the title
/// line that [`write_vtk`] writes (otherwise units "unknown", radius unset).
pub fn read_vtk(path: &Path) -> Result<Tangle> {
    let bytes = crate::io::read_bytes(path)?;
    let text = String::from_utf8_lossy(&bytes);
    let pd = parse_vtk(&text, path)?;
    let ids = pd.cell_array("worm_id");
    let labels = pd.cell_array("worm_label");
    // Cell arrays are read with the line count at their CELL_DATA; LINES given after it
    // (or a FIELD array's own tuple count) can leave them short.
    for (name, arr) in [("worm_id", ids), ("worm_label", labels)] {
        if let Some(a) = arr {
            if a.len() != pd.lines.len() {
                return Err(Error::bad_input(
                    path,
                    format!("CELL_DATA {name}"),
                    format!("{} values for {} polylines", a.len(), pd.lines.len()),
                    "give one value per polyline (CELL_DATA after LINES)",
                ));
            }
        }
    }
    let mut worms = Vec::with_capacity(pd.lines.len());
    let mut first_line = std::collections::HashMap::new();
    for (k, line) in pd.lines.iter().enumerate() {
        let id = ids.map(|v| v[k]).unwrap_or(k as f64);
        if !(id >= 0.0 && id.fract() == 0.0) {
            return Err(Error::bad_input(
                path,
                format!("CELL_DATA worm_id, line {k}"),
                format!("worm id {id} is not a non-negative integer"),
                "fix the worm_id array or remove it",
            ));
        }
        if let Some(j) = first_line.insert(id as usize, k) {
            return Err(Error::bad_input(
                path,
                format!("CELL_DATA worm_id, line {k}"),
                format!("worm id {id} is used again (first by line {j})"),
                "give every polyline its own worm_id",
            ));
        }
        worms.push(Worm {
            id: id as usize,
            label: labels.map(|v| v[k] as i64),
            points: line.iter().map(|&i| pd.points[i]).collect(),
            cut_ends: Default::default(),
        });
    }
    let mut units = "unknown".to_string();
    let mut radius = None;
    for tok in pd.title.split_whitespace() {
        if let Some(u) = tok.strip_prefix("units=") {
            units = u.to_string();
        } else if let Some(h) = tok.strip_prefix("worm_radius=") {
            radius = h.parse::<f64>().ok();
        }
    }
    Tangle::new(worms, radius, units).map_err(|e| e.in_file(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tangle() -> Tangle {
        let mut t = Tangle::new(
            vec![
                Worm {
                    id: 4,
                    label: Some(17),
                    points: vec![
                        P3::new(0.0, 0.0, 0.0),
                        P3::new(0.1, 1e-9, -2.5),
                        P3::new(1.0 / 3.0, 2.0, 1e8),
                    ],
                    cut_ends: Default::default(),
                },
                Worm {
                    id: 9,
                    label: Some(-3),
                    points: (0..5)
                        .map(|i| P3::new(i as f64 * 0.6, 1.0, std::f64::consts::PI))
                        .collect(),
                    cut_ends: Default::default(),
                },
            ],
            Some(0.25),
            "mm",
        )
        .unwrap();
        t.provenance.insert("x".into(), 1.into());
        t
    }

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("tk-vtk-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn legacy_round_trips_points_lines_and_arrays() {
        let t = tangle();
        let strain = vec![vec![0.0, 0.5, -1e-12], vec![1.0, 2.0, 3.0, 4.0, 5.5]];
        let chir = vec![vec![7.0, 8.0, 9.0], vec![0.1, 0.2, 0.3, 0.4, 1.0 / 7.0]];
        let d = dir("legacy");
        let p = d.join("t.vtk");
        write_vtk(&p, &t, &[("strain", &strain), ("chirality", &chir)]).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let pd = parse_vtk(&text, &p).unwrap();
        assert_eq!(pd.points.len(), 8);
        assert_eq!(pd.lines, vec![vec![0, 1, 2], vec![3, 4, 5, 6, 7]]);
        let all: Vec<P3> = t.worms().iter().flat_map(|w| w.points.clone()).collect();
        assert_eq!(pd.points, all, "coordinates must round-trip exactly");
        assert_eq!(
            pd.point_array("worm_id").unwrap(),
            &[4.0, 4.0, 4.0, 9.0, 9.0, 9.0, 9.0, 9.0]
        );
        assert_eq!(pd.cell_array("worm_id").unwrap(), &[4.0, 9.0]);
        assert_eq!(pd.cell_array("worm_label").unwrap(), &[17.0, -3.0]);
        let flat = |v: &Vec<Vec<f64>>| v.iter().flatten().copied().collect::<Vec<_>>();
        assert_eq!(pd.point_array("strain").unwrap(), flat(&strain).as_slice());
        assert_eq!(pd.point_array("chirality").unwrap(), flat(&chir).as_slice());
        assert_eq!(pd.point_arrays.len(), 3);
        // back to a tangle: ids, labels, units, radius
        let back = read_vtk(&p).unwrap();
        assert_eq!(back.worms(), t.worms());
        assert_eq!(back.worm_radius(), Some(0.25));
        assert_eq!(*back.units(), crate::Units::Mm);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn nan_and_wrong_lengths_are_refused_before_writing() {
        let t = tangle();
        let d = dir("bad");
        let p = d.join("t.vtk");
        let bad = vec![vec![0.0, f64::NAN, 0.0], vec![0.0; 5]];
        let e = write_vtk(&p, &t, &[("strain", &bad)])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("strain") && e.contains("worm 4") && e.contains("point 1"),
            "{e}"
        );
        let short = vec![vec![0.0; 3], vec![0.0; 4]];
        let e = write_vtk(&p, &t, &[("chirality", &short)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("worm 9") && e.contains("4 values for 5"), "{e}");
        let ok = vec![vec![0.0; 3], vec![0.0; 5]];
        let e = write_vtk(&p, &t, &[("bad name", &ok)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad name"), "{e}");
        let e = write_vtk(&p, &t, &[("worm_id", &ok)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("twice"), "{e}");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0, "nothing written");
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// Numbers inside `<DataArray Name="name" ...>...</DataArray>` of a .vtp file.
    fn vtp_array(text: &str, name: &str) -> Vec<f64> {
        let key = format!("Name=\"{name}\"");
        let start = text.find(&key).unwrap();
        let open = start + text[start..].find('>').unwrap() + 1;
        let close = open + text[open..].find("</DataArray>").unwrap();
        text[open..close]
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect()
    }

    #[test]
    fn vtp_and_pvd_hold_the_same_data() {
        let t = tangle();
        let strain = vec![vec![0.0, 0.5, -1e-12], vec![1.0, 2.0, 3.0, 4.0, 5.5]];
        let d = dir("vtp");
        for k in 0..3 {
            write_vtp(&d.join(format!("f_{k:04}.vtp")), &t, &[("strain", &strain)]).unwrap();
        }
        let text = std::fs::read_to_string(d.join("f_0001.vtp")).unwrap();
        assert!(text.contains("NumberOfPoints=\"8\"") && text.contains("NumberOfLines=\"2\""));
        let pts = vtp_array(&text, "Points");
        assert_eq!(pts.len(), 24);
        assert_eq!(pts[6], 1.0 / 3.0);
        assert_eq!(pts[8], 1e8);
        assert_eq!(vtp_array(&text, "offsets"), vec![3.0, 8.0]);
        assert_eq!(vtp_array(&text, "connectivity").len(), 8);
        assert_eq!(vtp_array(&text, "strain")[2], -1e-12);
        assert_eq!(vtp_array(&text, "worm_id").len(), 8);

        let frames: Vec<(f64, String)> = (0..3)
            .map(|k| (k as f64 * 0.5, format!("f_{k:04}.vtp")))
            .collect();
        let refs: Vec<(f64, &str)> = frames.iter().map(|(t, f)| (*t, f.as_str())).collect();
        let pvd = d.join("series.pvd");
        write_pvd(&pvd, &refs).unwrap();
        let text = std::fs::read_to_string(&pvd).unwrap();
        assert_eq!(text.matches("<DataSet ").count(), 3);
        assert!(text.contains("timestep=\"0.5\"") && text.contains("file=\"f_0002.vtp\""));
        let e = write_pvd(&d.join("bad.pvd"), &[(0.0, "a.vtk")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.vtk") && e.contains("write_vtp"), "{e}");
        let e = write_pvd(&d.join("bad.pvd"), &[(1.0, "a.vtp"), (1.0, "b.vtp")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("frame 1"), "{e}");
        assert!(!d.join("bad.pvd").exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn parse_errors_name_the_line() {
        let p = Path::new("x.vtk");
        let text = "# vtk DataFile Version 4.2\nt\nASCII\nDATASET POLYDATA\nPOINTS 2 double\n0 0 0\n1 zz 0\n";
        let e = parse_vtk(text, p).unwrap_err().to_string();
        assert!(
            e.contains("x.vtk") && e.contains("line 7") && e.contains("zz"),
            "{e}"
        );
        let d = dir("dup");
        let f = d.join("dup.vtk");
        std::fs::write(&f, "# vtk DataFile Version 4.2\nt\nASCII\nDATASET POLYDATA\nPOINTS 6 double\n0 0 0 1 0 0 2 0 1 0 1 0 1 1 0 2 1 1\nLINES 2 8\n3 0 1 2\n3 3 4 5\nCELL_DATA 2\nSCALARS worm_id int 1\nLOOKUP_TABLE default\n4 4\n").unwrap();
        let e = read_vtk(&f).unwrap_err().to_string();
        assert!(
            e.contains("dup.vtk") && e.contains("worm id 4") && e.contains("line 1"),
            "{e}"
        );
        std::fs::remove_dir_all(&d).unwrap();
        let e = parse_vtk("# vtk DataFile Version 4.2\nt\nBINARY\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ASCII"), "{e}");
    }
}
