//! Tangles as CSV: one row per centreline point, header `worm,x,y,z`.
//!
//! ```text
//! worm,x,y,z
//! 3,0.0,0.0,0.0
//! 3,0.5,0.0,0.0
//! ...
//! ```
//! - The header is required; its columns may come in any order and extra columns are
//!   ignored, so spreadsheets with a `time` or `note` column still load.
//! - `worm` is an integer naming the worm; it becomes the worm's `label`, and its `id`
//!   when every value is non-negative (otherwise ids number the worms 0, 1, ... in order
//!   of first appearance). Worms come out in order of first appearance.
//! - A worm's rows are its points in order along it. Rows of different worms may be
//!   interleaved; each worm keeps its own rows' order.
//! - Units and worm radius go in comment lines before the header, which the writer
//!   always writes and the reader reads:
//!   ```text
//!   # units: mm
//!   # worm_radius: 0.1
//!   worm,x,y,z
//!   ```
//!   Without them the units are `unspecified` and the radius unset (`--worm-radius`):
//!   a plain CSV says nothing about either, and guessing mm would let simulation
//!   coordinates pass a millimetre check later. Other `#` lines are ignored.
//!
//! Errors name the file, the line and the worm: a missing column, a non-numeric or
//! non-finite value, a worm with fewer than 3 points and a repeated consecutive point.
//! The writer uses labels as `worm` values when every worm has a distinct one, ids
//! otherwise, and prints coordinates in shortest round-trip form (exact).

use crate::error::{Error, Result};
use crate::tangle::{Tangle, Worm, P3};
use std::collections::HashMap;
use std::path::Path;

const FIX: &str = "each row must be worm,x,y,z with an integer worm and finite numbers";

/// Parse CSV text; `path` names the source in errors.
pub fn parse_tangle(text: &str, path: &Path) -> Result<Tangle> {
    let mut units = crate::Units::Unspecified;
    let mut radius = None;
    for (k, line) in text.lines().enumerate() {
        let Some(c) = line.trim_start_matches('\u{feff}').strip_prefix('#') else {
            break;
        };
        let Some((key, value)) = c.split_once(':') else {
            continue;
        };
        match key.trim() {
            "units" => units = crate::Units::from(value),
            "worm_radius" => {
                let v = value.trim();
                let h: f64 = v.parse().ok().filter(|h: &f64| h.is_finite() && *h > 0.0).ok_or_else(|| {
                    Error::bad_input(
                        path,
                        format!("line {}, comment worm_radius", k + 1),
                        format!("'{v}' is not a positive number"),
                        "write '# worm_radius: H' with H > 0, or remove the line and give the worm radius (--worm-radius H, or worm_radius= in Python)",
                    )
                })?;
                radius = Some(h);
            }
            _ => {}
        }
    }
    let mut rdr = ::csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .has_headers(true)
        .trim(::csv::Trim::All)
        .flexible(false)
        .from_reader(text.as_bytes());
    let header = rdr
        .headers()
        .map_err(|e| csv_err(path, &e))?
        .iter()
        .map(|h| h.trim_start_matches('\u{feff}').to_ascii_lowercase())
        .collect::<Vec<_>>();
    if header.iter().all(|h| h.is_empty()) {
        return Err(Error::bad_input(
            path,
            "line 1",
            "the file is empty or has no header",
            "the first line must be the header worm,x,y,z",
        ));
    }
    let col = |name: &str| -> Result<usize> {
        header.iter().position(|h| h == name).ok_or_else(|| {
            Error::bad_input(
                path,
                "line 1 (header)",
                format!("no '{name}' column (header is: {})", header.join(",")),
                "the first line must name the columns worm,x,y,z",
            )
        })
    };
    let (cw, cx, cy, cz) = (col("worm")?, col("x")?, col("y")?, col("z")?);

    // per worm: value, points, line number of each point
    let mut order: Vec<(i64, Vec<P3>, Vec<u64>)> = Vec::new();
    let mut index: HashMap<i64, usize> = HashMap::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| csv_err(path, &e))?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        let field = |c: usize| rec.get(c).unwrap_or("");
        let wtext = field(cw);
        let w: i64 = wtext.parse().map_err(|_| {
            Error::bad_input(
                path,
                format!("line {line}, column worm"),
                format!("'{wtext}' is not an integer worm number"),
                FIX,
            )
        })?;
        let k = *index.entry(w).or_insert_with(|| {
            order.push((w, Vec::new(), Vec::new()));
            order.len() - 1
        });
        let mut xyz = [0.0; 3];
        for (slot, (c, name)) in xyz.iter_mut().zip([(cx, "x"), (cy, "y"), (cz, "z")]) {
            let t = field(c);
            let v: f64 = t.parse().map_err(|_| {
                Error::bad_input(
                    path,
                    format!(
                        "line {line}, worm {w}, point {}, column {name}",
                        order[k].1.len()
                    ),
                    format!("'{t}' is not a number"),
                    FIX,
                )
            })?;
            if !v.is_finite() {
                return Err(Error::bad_input(
                    path,
                    format!(
                        "line {line}, worm {w}, point {}, column {name}",
                        order[k].1.len()
                    ),
                    format!("value '{t}' is not finite"),
                    "remove or interpolate the missing point",
                ));
            }
            *slot = v;
        }
        order[k].1.push(P3::new(xyz[0], xyz[1], xyz[2]));
        order[k].2.push(line);
    }
    if order.is_empty() {
        return Err(Error::bad_input(
            path,
            "line 2",
            "the header is there but no rows follow",
            "add one row per centreline point",
        ));
    }
    for (w, pts, lines) in &order {
        if pts.len() < 3 {
            return Err(Error::bad_input(
                path,
                format!("line {}, worm {w}", lines[0]),
                format!("worm {w} has {} points, at least 3 are needed", pts.len()),
                "remove the worm or supply a longer centreline",
            ));
        }
        let scale: f64 = pts.windows(2).map(|s| (s[1] - s[0]).norm()).sum();
        for (i, s) in pts.windows(2).enumerate() {
            if (s[1] - s[0]).norm() <= 1e-12 * scale.max(f64::MIN_POSITIVE) {
                return Err(Error::bad_input(
                    path,
                    format!(
                        "lines {} and {}, worm {w}, points {i} and {}",
                        lines[i],
                        lines[i + 1],
                        i + 1
                    ),
                    "repeated point (zero-length segment)",
                    "remove the duplicate row",
                ));
            }
        }
    }
    let ids_from_values = order.iter().all(|(w, _, _)| *w >= 0);
    let worms = order
        .into_iter()
        .enumerate()
        .map(|(k, (w, points, _))| Worm {
            id: if ids_from_values { w as usize } else { k },
            label: Some(w),
            points,
            cut_ends: Default::default(),
        })
        .collect();
    Tangle::new(worms, radius, units).map_err(|e| e.in_file(path))
}

fn csv_err(path: &Path, e: &::csv::Error) -> Error {
    let place = e
        .position()
        .map(|p| format!("line {}", p.line()))
        .unwrap_or_else(|| "somewhere".into());
    Error::bad_input(path, place, format!("not readable as CSV: {e}"), FIX)
}

pub(crate) fn read_tangle(path: &Path) -> Result<Tangle> {
    let text = crate::io::read_text(path, "save the CSV as UTF-8")?;
    parse_tangle(&text, path)
}

/// The CSV text of a tangle (see the module docs for the `worm` values).
pub(crate) fn to_csv_string(tangle: &Tangle) -> String {
    let labels: Option<Vec<i64>> = tangle.worms().iter().map(|w| w.label).collect();
    let use_labels = labels.as_ref().is_some_and(|l| {
        let mut s = l.clone();
        s.sort_unstable();
        s.windows(2).all(|p| p[0] != p[1])
    });
    let mut s = String::with_capacity(tangle.n_points() * 40 + 16);
    s.push_str(&format!("# units: {}\n", tangle.units()));
    if let Some(h) = tangle.worm_radius() {
        s.push_str(&format!("# worm_radius: {h}\n"));
    }
    s.push_str("worm,x,y,z\n");
    for w in tangle.worms() {
        let name = if use_labels {
            w.label.unwrap_or(w.id as i64).to_string()
        } else {
            w.id.to_string()
        };
        for p in &w.points {
            s.push_str(&format!("{name},{},{},{}\n", p.x, p.y, p.z));
        }
    }
    s
}

pub fn write_tangle(tangle: &Tangle, path: &Path) -> Result<()> {
    crate::io::write_bytes_atomic(path, to_csv_string(tangle).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("t.csv")
    }

    #[test]
    fn round_trip_is_exact_and_keeps_labels() {
        let mut t = Tangle::new(
            vec![
                Worm {
                    id: 0,
                    label: Some(12),
                    points: vec![
                        P3::new(0.1, 0.2, 0.3),
                        P3::new(1.0 / 3.0, -2.0, 1e-17),
                        P3::new(5.0, 6.0, 7e10),
                    ],
                    cut_ends: Default::default(),
                },
                Worm {
                    id: 1,
                    label: Some(4),
                    points: vec![
                        P3::new(0.0, 0.0, 0.0),
                        P3::new(1.0, 0.0, 0.0),
                        P3::new(2.0, 0.0, 0.0),
                        P3::new(3.0, 0.5, 0.0),
                    ],
                    cut_ends: Default::default(),
                },
            ],
            None,
            "mm",
        )
        .unwrap();
        let back = parse_tangle(&to_csv_string(&t), p()).unwrap();
        assert_eq!(back.worms()[0].points, t.worms()[0].points);
        assert_eq!(back.worms()[1].points, t.worms()[1].points);
        assert_eq!(back.worms()[0].label, Some(12));
        assert_eq!(back.worms()[0].id, 12);
        assert_eq!(back.worms()[1].id, 4);
        // without labels the ids are written
        for i in 0..t.n_worms() {
            t.set_label(i, None);
        }
        let back = parse_tangle(&to_csv_string(&t), p()).unwrap();
        assert_eq!(back.worms()[1].label, Some(1));
    }

    #[test]
    fn columns_in_any_order_and_interleaved_rows() {
        let text = "z,note,x,worm,y\n0,a,0,-5,0\n0,b,0,7,1\n0,c,1,-5,0\n0,d,1,7,1\n0,e,2,-5,0\n1,f,2,7,1\n";
        let t = parse_tangle(text, p()).unwrap();
        assert_eq!(t.n_worms(), 2);
        assert_eq!(t.worms()[0].label, Some(-5));
        assert_eq!(t.worms()[0].id, 0, "negative labels: ids by appearance");
        assert_eq!(t.worms()[1].id, 1);
        assert_eq!(t.worms()[1].points[2], P3::new(2.0, 1.0, 1.0));
        assert_eq!(t.worms()[0].points[1], P3::new(1.0, 0.0, 0.0));
    }

    fn err(text: &str) -> String {
        parse_tangle(text, p()).unwrap_err().to_string()
    }

    #[test]
    fn bad_files_name_file_line_and_worm() {
        let e = err("worm,x,y\n1,0,0\n");
        assert!(
            e.contains("t.csv") && e.contains("'z'") && e.contains("header"),
            "{e}"
        );
        let e = err("worm,x,y,z\n1,0,0,0\n1,0,abc,1\n1,0,0,2\n");
        assert!(
            e.contains("line 3")
                && e.contains("worm 1")
                && e.contains("point 1")
                && e.contains("abc"),
            "{e}"
        );
        let e = err("worm,x,y,z\n1,0,0,0\n1,0,0,1\n1,NaN,0,2\n");
        assert!(
            e.contains("line 4")
                && e.contains("worm 1")
                && e.contains("point 2")
                && e.contains("not finite"),
            "{e}"
        );
        let e = err("worm,x,y,z\n1,0,0,0\n1,0,0,1\n1,0,0,2\n2,0,1,0\n2,0,1,1\n");
        assert!(
            e.contains("line 5") && e.contains("worm 2 has 2 points"),
            "{e}"
        );
        let e = err("worm,x,y,z\n1,0,0,0\n1,0,0,1\n1,0,0,1\n1,0,0,2\n");
        assert!(
            e.contains("lines 3 and 4") && e.contains("worm 1") && e.contains("points 1 and 2"),
            "{e}"
        );
        let e = err("worm,x,y,z\n1.5,0,0,0\n");
        assert!(e.contains("line 2") && e.contains("'1.5'"), "{e}");
        let e = err("worm,x,y,z\n1,0,0\n");
        assert!(e.contains("line 2"), "{e}");
        let e = err("");
        assert!(e.contains("header"), "{e}");
        let e = err("worm,x,y,z\n");
        assert!(e.contains("no rows"), "{e}");
    }
}
