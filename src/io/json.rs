//! The tangle JSON format (`"format": "tanglekit-tangle", "version": 1`).
//!
//! ```json
//! {"format": "tanglekit-tangle", "version": 1, "units": "mm", "worm_radius": 0.3,
//!  "worms": [{"id": 0, "label": 3, "points": [[x, y, z], ...]}],
//!  "provenance": {...}}
//! ```
//! `worm_radius`, `label` and `provenance` may be absent (or null).
//!
//! Files written by other tools are read leniently where that is safe and strictly where
//! it matters: bare `NaN` / `Infinity` (as Python's `json` writes them) and `null`
//! coordinates are parsed so the error can name the worm and point instead of a byte
//! offset; points must have exactly three coordinates; worm ids must be distinct.

use crate::error::{Error, Result};
use crate::tangle::{Tangle, Worm, P3};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub(crate) const FORMAT_NAME: &str = "tanglekit-tangle";
pub(crate) const FORMAT_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct WormDoc {
    id: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    label: Option<i64>,
    points: Vec<[f64; 3]>,
    /// `["start"]`, `["end"]` or both: ends cut by the edge of the data; absent when none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    cut_ends: Vec<String>,
}

/// What the reader accepts for a worm: any-length points with nullable coordinates,
/// checked afterwards so errors can name worm and point.
#[derive(Deserialize)]
struct WormIn {
    id: usize,
    #[serde(default)]
    label: Option<i64>,
    points: Vec<Vec<Option<f64>>>,
    #[serde(default)]
    cut_ends: Vec<String>,
}

#[derive(Deserialize)]
struct TangleIn {
    format: String,
    version: u32,
    #[serde(default = "default_units")]
    units: String,
    #[serde(default)]
    worm_radius: Option<f64>,
    worms: Vec<WormIn>,
    #[serde(default)]
    provenance: serde_json::Map<String, serde_json::Value>,
}

/// Replace bare `NaN`, `Infinity` and `-Infinity` tokens outside strings by `null`, so
/// that files from writers that emit them parse and the bad point can be named.
fn null_out_nonfinite(text: &str) -> std::borrow::Cow<'_, str> {
    if !(text.contains("NaN") || text.contains("Infinity")) {
        return std::borrow::Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len());
    let mut in_str = false;
    let mut escaped = false;
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_str {
            out.push(c);
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_str = false;
            }
            rest = &rest[c.len_utf8()..];
            continue;
        }
        if c == '"' {
            in_str = true;
        }
        let tok = ["-Infinity", "Infinity", "NaN"]
            .into_iter()
            .find(|t| rest.starts_with(t));
        if let Some(t) = tok {
            // keep the same length so line/column positions stay meaningful
            out.push_str("null");
            out.push_str(&" ".repeat(t.len().saturating_sub(4)));
            rest = &rest[t.len()..];
        } else {
            out.push(c);
            rest = &rest[c.len_utf8()..];
        }
    }
    std::borrow::Cow::Owned(out)
}

#[derive(Serialize, Deserialize)]
struct TangleDoc {
    format: String,
    version: u32,
    #[serde(default = "default_units")]
    units: String,
    #[serde(default)]
    worm_radius: Option<f64>,
    worms: Vec<WormDoc>,
    #[serde(default)]
    provenance: serde_json::Map<String, serde_json::Value>,
}

/// A document without `units` says nothing about them; guessing "mm" would let
/// simulation coordinates pass a millimetre check downstream.
fn default_units() -> String {
    "unspecified".into()
}

/// Parse tangle JSON from text; `path` only names the source in errors.
pub fn parse_tangle(text: &str, path: &Path) -> Result<Tangle> {
    let cleaned = null_out_nonfinite(text);
    let doc: TangleIn = serde_json::from_str(&cleaned).map_err(|e| {
        Error::bad_input(
            path,
            format!("line {}, column {}", e.line(), e.column()),
            format!("not valid tangle JSON: {e}"),
            "see the README section 'Tangle JSON' for the expected layout",
        )
    })?;
    if doc.format != FORMAT_NAME {
        return Err(Error::bad_input(
            path,
            "\"format\"",
            format!("format is '{}', expected '{FORMAT_NAME}'", doc.format),
            "is this a tanglekit tangle file? results files (analysis.json) are not tangles",
        ));
    }
    if doc.version != FORMAT_VERSION {
        return Err(Error::bad_input(
            path,
            "\"version\"",
            format!("version {} is not supported", doc.version),
            format!("this tanglekit reads version {FORMAT_VERSION}"),
        ));
    }
    let mut worms = Vec::with_capacity(doc.worms.len());
    let mut seen = std::collections::HashMap::new();
    for (wi, w) in doc.worms.into_iter().enumerate() {
        if let Some(first) = seen.insert(w.id, wi) {
            return Err(Error::bad_input(
                path,
                format!("worms[{wi}]"),
                format!("worm id {} is used again (first by worms[{first}])", w.id),
                "give every worm its own id",
            ));
        }
        let mut points = Vec::with_capacity(w.points.len());
        for (pi, p) in w.points.iter().enumerate() {
            let place = format!("worm {} (worms[{wi}]), point {pi}", w.id);
            if p.len() != 3 {
                return Err(Error::bad_input(
                    path,
                    place,
                    format!("point has {} coordinates, expected 3", p.len()),
                    "write every point as [x, y, z]",
                ));
            }
            match (p[0], p[1], p[2]) {
                (Some(x), Some(y), Some(z)) => points.push(P3::new(x, y, z)),
                _ => {
                    return Err(Error::bad_input(
                        path,
                        place,
                        "coordinate is NaN, infinite or null",
                        "remove or interpolate the missing point",
                    ))
                }
            }
        }
        let mut cut_ends = crate::CutEnds::default();
        for c in &w.cut_ends {
            match c.as_str() {
                "start" => cut_ends.start = true,
                "end" => cut_ends.end = true,
                other => {
                    return Err(Error::bad_input(
                        path,
                        format!("worm {} (index {wi}), cut_ends", w.id),
                        format!("'{other}' is not an end"),
                        "list the cut ends as \"start\" and/or \"end\"",
                    ))
                }
            }
        }
        worms.push(Worm {
            id: w.id,
            label: w.label,
            points,
            cut_ends,
        });
    }
    Ok(Tangle::new(worms, doc.worm_radius, doc.units)
        .map_err(|e| e.in_file(path))?
        .with_provenance(doc.provenance))
}

pub fn read_tangle(path: &Path) -> Result<Tangle> {
    let text = crate::io::read_text(path, "tangle JSON must be a text file")?;
    parse_tangle(&text, path)
}

pub fn to_json_string(tangle: &Tangle) -> Result<String> {
    let doc = TangleDoc {
        format: FORMAT_NAME.into(),
        version: FORMAT_VERSION,
        units: tangle.units().to_string(),
        worm_radius: tangle.worm_radius(),
        worms: tangle
            .worms()
            .iter()
            .map(|w| WormDoc {
                id: w.id,
                label: w.label,
                points: w.points.iter().map(|p| [p.x, p.y, p.z]).collect(),
                cut_ends: [(w.cut_ends.start, "start"), (w.cut_ends.end, "end")]
                    .iter()
                    .filter(|(c, _)| *c)
                    .map(|(_, n)| n.to_string())
                    .collect(),
            })
            .collect(),
        provenance: tangle.provenance.clone(),
    };
    let mut s = serde_json::to_string(&doc).map_err(|e| Error::Invalid(e.to_string()))?;
    s.push('\n');
    Ok(s)
}

pub fn write_tangle(tangle: &Tangle, path: &Path) -> Result<()> {
    let text = to_json_string(tangle)?;
    crate::io::write_bytes_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_preserves_everything() {
        let mut t = Tangle::new(
            vec![
                Worm {
                    id: 0,
                    label: Some(7),
                    points: vec![
                        P3::new(0.0, 0.0, 0.0),
                        P3::new(1.0, 0.5, 0.0),
                        P3::new(2.0, 0.0, 0.25),
                    ],
                    cut_ends: crate::CutEnds {
                        start: false,
                        end: true,
                    },
                },
                Worm::new(
                    1,
                    vec![
                        P3::new(0.1, 1.0, 0.0),
                        P3::new(1.0, 1.0, 1.0 / 3.0),
                        P3::new(2.0, 1.0, 0.0),
                    ],
                ),
            ],
            Some(0.3),
            "mm",
        )
        .unwrap();
        t.provenance
            .insert("note".into(), serde_json::json!("test"));
        let text = to_json_string(&t).unwrap();
        let back = parse_tangle(&text, Path::new("x.json")).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn arbitrary_doubles_round_trip_exactly() {
        // needs serde_json's float_roundtrip parsing; the default parser can be 1 ulp off
        use rand::Rng;
        let mut rng = crate::util::rng_for(3, 0);
        let pts: Vec<P3> = (0..2000)
            .map(|i| {
                let s = 10f64.powi(i % 9 - 4);
                P3::new(
                    rng.gen::<f64>() * s,
                    -rng.gen::<f64>() * s,
                    rng.gen::<f64>(),
                )
            })
            .collect();
        let t = Tangle::new(vec![Worm::new(0, pts)], Some(0.1 + 0.2), "mm").unwrap();
        let back = parse_tangle(&to_json_string(&t).unwrap(), Path::new("r.json")).unwrap();
        assert!(back.worms()[0].points == t.worms()[0].points);
        assert_eq!(back.worm_radius(), Some(0.1 + 0.2));
    }

    #[test]
    fn bad_points_are_named_by_worm_and_point() {
        let head = r#"{"format": "tanglekit-tangle", "version": 1, "worms": ["#;
        let e = |worms: &str| {
            parse_tangle(&format!("{head}{worms}]}}"), Path::new("b.json"))
                .unwrap_err()
                .to_string()
        };
        let msg = e(r#"{"id": 0, "points": [[0,0,0],[1,0,0],[2,0,0]]},
                      {"id": 5, "points": [[0,1,0],[1,NaN,0],[2,1,0]]}"#);
        assert!(
            msg.contains("b.json") && msg.contains("worm 5") && msg.contains("point 1"),
            "{msg}"
        );
        let msg = e(r#"{"id": 2, "points": [[0,0,0],[1,0,-Infinity],[2,0,0]]}"#);
        assert!(msg.contains("worm 2") && msg.contains("point 1"), "{msg}");
        let msg = e(r#"{"id": 3, "points": [[0,0,0],[1,0],[2,0,0]]}"#);
        assert!(
            msg.contains("worm 3") && msg.contains("2 coordinates"),
            "{msg}"
        );
        let msg = e(r#"{"id": 1, "points": [[0,0,0],[1,0,0]]}, {"id": 1, "points": []}"#);
        assert!(msg.contains("worms[1]") && msg.contains("id 1"), "{msg}");
        // a NaN inside a string is not a number and is left alone
        let ok = parse_tangle(
            r#"{"format": "tanglekit-tangle", "version": 1, "provenance": {"note": "NaN \" Infinity"}, "worms": [{"id": 0, "points": [[0,0,0],[1,0,0],[1,1,0]]}]}"#,
            Path::new("ok.json"),
        )
        .unwrap();
        assert_eq!(ok.provenance["note"], "NaN \" Infinity");
    }

    #[test]
    fn wrong_format_is_named() {
        let err = parse_tangle(
            r#"{"format": "other", "version": 1, "worms": []}"#,
            Path::new("bad.json"),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("bad.json") && err.contains("other"), "{err}");
        let err = parse_tangle("{\"format\": ", Path::new("cut.json"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("cut.json") && err.contains("line 1"), "{err}");
    }
}
