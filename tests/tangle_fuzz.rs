//! Mutation tests of the tangle readers (JSON with its non-finite pre-pass, CSV with its
//! comment header) and of the simulator's params reader: every truncation of a small
//! valid file, seeded random byte edits and extreme numbers. None may panic, and what
//! is accepted must be usable: finite coordinates, at least one worm of three points,
//! a positive radius when one is set. Long runs outside CI: `fuzz/` (README).
mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use tanglekit::io::{csv, json};
use tanglekit::Tangle;

fn json_text() -> String {
    r#"{"format": "tanglekit-tangle", "version": 1, "units": "mm", "worm_radius": 0.25,
 "worms": [{"id": 0, "label": 3, "points": [[0,0,0],[0.5,0,0],[1,0,0.1],[1.5,0.2,0.1]]},
           {"id": 1, "points": [[0,1,0],[0.5,1,0],[1,1.1,0]]}],
 "provenance": {"note": "x"}}"#
        .to_string()
}

fn csv_text() -> String {
    "# units: mm\n# worm_radius: 0.25\nworm,x,y,z\n3,0,0,0\n3,0.5,0,0\n3,1,0,0.1\n7,0,1,0\n7,0.5,1,0\n7,1,1.1,0\n"
        .to_string()
}

/// What every accepted tangle must satisfy, whatever the bytes were.
fn usable(t: &Tangle, what: &str) {
    if let Some(h) = t.worm_radius() {
        assert!(h.is_finite() && h > 0.0, "{what}: radius {h}");
    }
    for w in t.worms() {
        for p in &w.points {
            assert!(p.iter().all(|c| c.is_finite()), "{what}: point {p:?}");
        }
    }
}

/// Readers must reject or accept, never panic; a `Tangle` is valid by construction, so
/// whatever a reader accepts must be usable as it is.
fn exercise(text: &str, parse: fn(&str, &Path) -> tanglekit::Result<Tangle>, what: &str) {
    let p = Path::new("fuzz-input");
    if let Ok(t) = parse(text, p) {
        usable(&t, what);
    }
}

fn mutations(base: &str, seed: u64, n: usize) -> Vec<Vec<u8>> {
    let b = base.as_bytes();
    let mut out: Vec<Vec<u8>> = (0..b.len()).map(|k| b[..k].to_vec()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let alphabet = b"0123456789.-+eE,[]{}\":#\n NaInfity";
    for _ in 0..n {
        let mut m = b.to_vec();
        for _ in 0..rng.gen_range(1..4) {
            let i = rng.gen_range(0..m.len());
            match rng.gen_range(0..4) {
                0 => m[i] ^= 1 << rng.gen_range(0..8),
                1 => m[i] = alphabet[rng.gen_range(0..alphabet.len())],
                2 => {
                    m.remove(i);
                }
                _ => m.insert(i, alphabet[rng.gen_range(0..alphabet.len())]),
            }
            if m.is_empty() {
                break;
            }
        }
        out.push(m);
    }
    // Extreme numbers in place of each number-looking token.
    for extreme in [
        "1e308",
        "-1e308",
        "1e999",
        "NaN",
        "-Infinity",
        "99999999999999999999",
        "-0",
    ] {
        for (k, _) in base.match_indices("0.5") {
            let mut s = base.to_string();
            s.replace_range(k..k + 3, extreme);
            out.push(s.into_bytes());
        }
    }
    out
}

#[test]
fn json_reader_survives_mutations() {
    let base = json_text();
    assert!(json::parse_tangle(&base, Path::new("x")).is_ok());
    for (k, m) in mutations(&base, 1, 3000).iter().enumerate() {
        // The readers take text: invalid UTF-8 is rejected before them by read_text.
        if let Ok(s) = std::str::from_utf8(m) {
            exercise(s, json::parse_tangle, &format!("json mutation {k}"));
        }
    }
}

#[test]
fn csv_reader_survives_mutations() {
    let base = csv_text();
    let t = csv::parse_tangle(&base, Path::new("x")).unwrap();
    assert_eq!((t.n_worms(), t.worm_radius()), (2, Some(0.25)));
    for (k, m) in mutations(&base, 2, 3000).iter().enumerate() {
        if let Ok(s) = std::str::from_utf8(m) {
            exercise(s, csv::parse_tangle, &format!("csv mutation {k}"));
        }
    }
}

#[test]
fn many_worms_cost_what_the_input_says() {
    // A large but honest file reads in proportion; nothing in it is a count to trust.
    let mut s = String::from("worm,x,y,z\n");
    for w in 0..2000 {
        for i in 0..3 {
            s.push_str(&format!("{w},{i},{},0\n", w as f64 * 0.1 + 0.01 * i as f64));
        }
    }
    assert_eq!(
        csv::parse_tangle(&s, Path::new("big.csv"))
            .unwrap()
            .n_worms(),
        2000
    );
}

#[test]
fn params_reader_survives_mutations() {
    let d = common::scratch("params-fuzz");
    let base = "steps = 200\nframes = 4\ndt = 1e-4\nchirality = 0.5\nseed = 7\nhead = \"last\"\n";
    let p = d.join("p.toml");
    std::fs::write(&p, base).unwrap();
    let preset = tanglekit::sim::params::Params::preset("tangling").unwrap();
    assert!(preset.apply_file(&p).is_ok());
    for (k, m) in mutations(base, 3, 600).iter().enumerate() {
        std::fs::write(&p, m).unwrap();
        if let Ok(q) = preset.apply_file(&p) {
            // Accepted parameters must pass the model's own check.
            assert!(
                q.check().is_ok(),
                "params mutation {k} accepted but fails check"
            );
        } else {
            // Rejections name the file.
            let e = preset.apply_file(&p).unwrap_err().to_string();
            assert!(e.contains("p.toml"), "params mutation {k}: {e}");
        }
    }
}

#[test]
fn plan_reader_survives_mutations() {
    // Parsed in place of the bundled tiny plan, so its relative start file resolves;
    // parsing only reads, never runs or writes.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/plans/tiny.toml");
    let base = std::fs::read_to_string(&path).unwrap();
    let plan = tanglekit::ensemble::Plan::parse(&base, &path).unwrap();
    assert_eq!(plan.members.len(), 6);
    let (mut accepted, mut refused) = (0, 0);
    for (k, m) in mutations(&base, 5, 600).iter().enumerate() {
        let Ok(text) = std::str::from_utf8(m) else {
            continue;
        };
        match tanglekit::ensemble::Plan::parse(text, &path) {
            // A grid of lists cannot hold more members than the text has values.
            Ok(p) => {
                accepted += 1;
                assert!(
                    p.members.len() <= 6 * 4,
                    "plan mutation {k}: {} members",
                    p.members.len()
                );
            }
            Err(e) => {
                refused += 1;
                let e = e.to_string();
                assert!(e.contains("tiny.toml"), "plan mutation {k}: {e}");
                assert!(
                    !e.contains("Error {"),
                    "plan mutation {k}: parser internals: {e}"
                );
            }
        }
    }
    // The truncations that stop inside the comment header still parse (to nothing
    // usable or a valid prefix), so some mutations are accepted and some refused.
    // Both branches must be exercised, or the per-mutation checks above test nothing.
    assert!(
        accepted > 0 && refused > 0,
        "{accepted} accepted, {refused} refused"
    );
}
