//! Versioned result files: `analysis.json`, `reconstruct.json`, `gait.json`,
//! `phase.json`, `summary.json`, `ensemble.json` and the others a stage writes.
//!
//! Each file is one typed struct ([`Report`]) that its writer fills and every reader
//! parses, so the two cannot drift apart unnoticed as they could when one side built a
//! `serde_json::Value` by hand and the other looked keys up by string. Every file
//! starts with two fields the struct does not carry:
//!
//! - `"schema"`: which report this is (`"tanglekit.gait"`), so that a `gait.json`
//!   from `simulate` handed to a reader of `fit-gait`'s is refused by name instead of
//!   failing on some missing key;
//! - `"version"`: the layout's version, an integer. It changes when a field is renamed,
//!   removed or changes meaning (not when an optional one is added), and a reader
//!   accepts only the version it was written for, saying what it found otherwise.
//!
//! They are stamped on here, in [`to_value`], rather than stored in each struct, so
//! that no writer can forget or misspell them and no struct built in memory carries a
//! stale one.

use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A result file with a fixed schema name and layout version.
pub trait Report: Serialize + DeserializeOwned {
    /// The `"schema"` field, `tanglekit.STAGE`.
    const SCHEMA: &'static str;
    /// The `"version"` field: the layout this build writes and reads.
    const VERSION: u64;
    /// The command that writes the file, named in the fix of a refused one.
    const WRITTEN_BY: &'static str;
}

/// `report` as a JSON object with `"schema"` and `"version"` stamped on. Errors if the
/// struct does not serialize to an object or already has either field (a programming
/// error, caught by every report's round-trip test).
pub fn to_value<R: Report>(report: &R) -> Result<serde_json::Value> {
    let mut v = serde_json::to_value(report)
        .map_err(|e| Error::Invalid(format!("{}: cannot serialize: {e}", R::SCHEMA)))?;
    let serde_json::Value::Object(m) = &mut v else {
        return Err(Error::Invalid(format!(
            "{}: a report must serialize to a JSON object",
            R::SCHEMA
        )));
    };
    for key in ["schema", "version"] {
        if m.contains_key(key) {
            return Err(Error::Invalid(format!(
                "{}: the report struct has its own '{key}' field, which the file header owns",
                R::SCHEMA
            )));
        }
    }
    m.insert("schema".into(), R::SCHEMA.into());
    m.insert("version".into(), R::VERSION.into());
    Ok(v)
}

/// Write `report` to `path` with its header, atomically, refusing non-finite numbers
/// (see [`super::write_json`]).
pub fn write_report<R: Report>(path: &Path, report: &R) -> Result<()> {
    super::write_json(path, &to_value(report)?)
}

/// Read a report written by [`write_report`], checking its schema and version first.
pub fn read_report<R: Report>(path: &Path) -> Result<R> {
    from_slice(path, &super::read_bytes(path)?)
}

/// The two header fields, read before the body so that a file of another kind or
/// version is refused for that, not for whichever of its fields happens to differ.
#[derive(Deserialize)]
struct Header {
    #[serde(default)]
    schema: Option<serde_json::Value>,
    #[serde(default)]
    version: Option<serde_json::Value>,
}

/// Parse the bytes of `path` (named in errors) as report `R`; see [`read_report`].
pub(crate) fn from_slice<R: Report>(path: &Path, bytes: &[u8]) -> Result<R> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    let rewrite = format!(
        "rerun `{}` with this tanglekit to write it anew",
        R::WRITTEN_BY
    );
    let at = |e: &serde_json::Error| format!("line {}, column {}", e.line(), e.column());
    // serde reads a struct from an array too, so an array must be refused first.
    if bytes.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(Error::bad_input(
            path,
            "start",
            format!("{name} is not a JSON object"),
            format!("pass the file `{}` writes", R::WRITTEN_BY),
        ));
    }
    let header: Header = serde_json::from_slice(bytes).map_err(|e| {
        Error::bad_input(
            path,
            at(&e),
            format!("{name} is not valid JSON ({e})"),
            format!("pass the file `{}` writes", R::WRITTEN_BY),
        )
    })?;
    match header.schema {
        Some(serde_json::Value::String(s)) if s == R::SCHEMA => {}
        Some(serde_json::Value::String(s)) => {
            return Err(Error::bad_input(
                path,
                "schema",
                format!("{name} is a '{s}' report; this reader takes '{}'", R::SCHEMA),
                format!("pass the file `{}` writes", R::WRITTEN_BY),
            ))
        }
        Some(other) => {
            return Err(Error::bad_input(
                path,
                "schema",
                format!("{name} has schema {other}, not a name such as '{}'", R::SCHEMA),
                format!("pass the file `{}` writes", R::WRITTEN_BY),
            ))
        }
        None => {
            return Err(Error::bad_input(
                path,
                "schema",
                format!(
                    "{name} has no \"schema\" field: it was written by a tanglekit older than versioned reports, or is not a '{}' report",
                    R::SCHEMA
                ),
                rewrite,
            ))
        }
    }
    let version = match header.version {
        Some(serde_json::Value::Number(n)) if n.as_u64().is_some() => n.as_u64().unwrap_or(0),
        Some(other) => {
            return Err(Error::bad_input(
                path,
                "version",
                format!("{name} has version {other}, not a whole number"),
                rewrite,
            ))
        }
        None => {
            return Err(Error::bad_input(
                path,
                "version",
                format!("{name} has no \"version\" field"),
                rewrite,
            ))
        }
    };
    if version != R::VERSION {
        let fix = if version > R::VERSION {
            format!("read it with the newer tanglekit that wrote it, or {rewrite}")
        } else {
            rewrite
        };
        return Err(Error::bad_input(
            path,
            "version",
            format!(
                "{name} has version {version}; this tanglekit reads version {}",
                R::VERSION
            ),
            fix,
        ));
    }
    serde_json::from_slice(bytes).map_err(|e| {
        Error::bad_input(
            path,
            at(&e),
            format!(
                "{name} does not match {} version {}: {e}",
                R::SCHEMA,
                R::VERSION
            ),
            format!(
                "the file was edited or cut short: rerun `{}`",
                R::WRITTEN_BY
            ),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Demo {
        n: usize,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        x: Option<f64>,
    }
    impl Report for Demo {
        const SCHEMA: &'static str = "tanglekit.demo";
        const VERSION: u64 = 1;
        const WRITTEN_BY: &'static str = "tanglekit demo";
    }

    #[derive(Debug, Serialize, Deserialize)]
    struct Bad {
        version: u32,
    }
    impl Report for Bad {
        const SCHEMA: &'static str = "tanglekit.bad";
        const VERSION: u64 = 1;
        const WRITTEN_BY: &'static str = "tanglekit bad";
    }

    fn err(text: &str) -> String {
        from_slice::<Demo>(Path::new("out/demo.json"), text.as_bytes())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn header_is_stamped_and_checked() {
        let d = Demo {
            n: 3,
            x: Some(0.1 + 0.2),
        };
        let v = to_value(&d).unwrap();
        assert_eq!(v["schema"], "tanglekit.demo");
        assert_eq!(v["version"], 1);
        let text = serde_json::to_string(&v).unwrap();
        let back: Demo = from_slice(Path::new("demo.json"), text.as_bytes()).unwrap();
        assert_eq!(back, d);

        let e = err(r#"{"schema": "tanglekit.demo", "version": 3, "n": 1}"#);
        assert!(
            e.contains("out/demo.json")
                && e.contains("demo.json has version 3; this tanglekit reads version 1")
                && e.contains("newer tanglekit"),
            "{e}"
        );
        let e = err(r#"{"schema": "tanglekit.demo", "version": 0, "n": 1}"#);
        assert!(
            e.contains("version 0") && e.contains("tanglekit demo"),
            "{e}"
        );
        let e = err(r#"{"n": 1}"#);
        assert!(
            e.contains("no \"schema\" field") && e.contains("older"),
            "{e}"
        );
        let e = err(r#"{"schema": "tanglekit.demo", "n": 1}"#);
        assert!(e.contains("no \"version\" field"), "{e}");
        let e = err(r#"{"schema": "tanglekit.demo", "version": "1", "n": 1}"#);
        assert!(e.contains("not a whole number"), "{e}");
        let e = err(r#"{"schema": "tanglekit.other", "version": 1, "n": 1}"#);
        assert!(
            e.contains("'tanglekit.other' report; this reader takes 'tanglekit.demo'"),
            "{e}"
        );
        let e = err(r#"{"schema": "tanglekit.demo", "version": 1}"#);
        assert!(
            e.contains("missing field `n`") && e.contains("line 1"),
            "{e}"
        );
        let e = err(r#"{"schema": "tanglekit.demo", "version": 1, "n": -1"#);
        assert!(e.contains("not valid JSON"), "{e}");
        for text in ["[1, 2]", "", "  3"] {
            let e = err(text);
            assert!(e.contains("not a JSON object"), "{text:?}: {e}");
        }
    }

    #[test]
    fn a_struct_with_its_own_version_field_is_refused() {
        let e = to_value(&Bad { version: 2 }).unwrap_err().to_string();
        assert!(e.contains("'version'"), "{e}");
    }

    #[test]
    fn writer_refuses_nan_and_reader_reads_back() {
        let dir = std::env::temp_dir().join(format!("tk-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("demo.json");
        let e = write_report(
            &p,
            &Demo {
                n: 1,
                x: Some(f64::NAN),
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains(".x"), "{e}");
        assert!(!p.exists());
        let d = Demo { n: 2, x: None };
        write_report(&p, &d).unwrap();
        assert_eq!(read_report::<Demo>(&p).unwrap(), d);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
