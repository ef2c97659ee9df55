//! The tangle JSON format (`"format": "tanglekit-tangle", "version": 1`).
//!
//! ```json
//! {"format": "tanglekit-tangle", "version": 1, "units": "mm", "worm_radius": 0.3,
//!  "worms": [{"id": 0, "label": 3, "points": [[x, y, z], ...]}],
//!  "provenance": {...}}
//! ```
//! `worm_radius`, `label` and `provenance` may be absent (or null).

use crate::error::{Error, Result};
use crate::tangle::{Tangle, Worm, P3};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const FORMAT_NAME: &str = "tanglekit-tangle";
pub const FORMAT_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct WormDoc {
    id: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    label: Option<i64>,
    points: Vec<[f64; 3]>,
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

fn default_units() -> String {
    "mm".into()
}

/// Parse tangle JSON from text; `path` only names the source in errors.
pub fn parse_tangle(text: &str, path: &Path) -> Result<Tangle> {
    let doc: TangleDoc = serde_json::from_str(text).map_err(|e| {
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
    let worms = doc
        .worms
        .into_iter()
        .map(|w| Worm {
            id: w.id,
            label: w.label,
            points: w.points.iter().map(|p| P3::new(p[0], p[1], p[2])).collect(),
        })
        .collect();
    Ok(Tangle {
        worms,
        worm_radius: doc.worm_radius,
        units: doc.units,
        provenance: doc.provenance,
    })
}

pub fn read_tangle(path: &Path) -> Result<Tangle> {
    let bytes = crate::io::read_bytes(path)?;
    let text = String::from_utf8(bytes).map_err(|e| {
        Error::bad_input(
            path,
            format!("byte {}", e.utf8_error().valid_up_to()),
            "file is not UTF-8 text",
            "tangle JSON must be a text file",
        )
    })?;
    parse_tangle(&text, path)
}

pub fn to_json_string(tangle: &Tangle) -> Result<String> {
    let doc = TangleDoc {
        format: FORMAT_NAME.into(),
        version: FORMAT_VERSION,
        units: tangle.units.clone(),
        worm_radius: tangle.worm_radius,
        worms: tangle
            .worms
            .iter()
            .map(|w| WormDoc {
                id: w.id,
                label: w.label,
                points: w.points.iter().map(|p| [p.x, p.y, p.z]).collect(),
            })
            .collect(),
        provenance: tangle.provenance.clone(),
    };
    let mut s = serde_json::to_string(&doc).map_err(|e| Error::Invalid(e.to_string()))?;
    s.push('\n');
    Ok(s)
}

pub fn write_tangle(tangle: &Tangle, path: &Path) -> Result<()> {
    tangle.validate(path)?;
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
        );
        t.provenance
            .insert("note".into(), serde_json::json!("test"));
        let text = to_json_string(&t).unwrap();
        let back = parse_tangle(&text, Path::new("x.json")).unwrap();
        assert_eq!(back, t);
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
