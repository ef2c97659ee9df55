//! The plan: a TOML file of a `[base]` and a `[vary]` table (or `[[member]]`
//! tables), parsed into members with IDs that depend on the plan only, and the shards
//! that split them between processes.

use super::ENSEMBLE_FORMAT;
use crate::error::{Error, Result};
use crate::sim::params::Params;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Keys of `[base]` besides the params-file keys in `params`.
const BASE_KEYS: [&str; 13] = [
    "from_tangle",
    "worm_radius",
    "frame",
    "preset",
    "params",
    "steps",
    "frames",
    "seed",
    "dt",
    "rescale",
    "checkpoint_every",
    "images",
    "frame_files",
];

/// The `[base]` table: what every member shares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Base {
    /// Start tangle, resolved against the plan's directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_tangle: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worm_radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<usize>,
    pub preset: String,
    /// Params-file keys; `steps`, `frames`, `seed` and `dt` of the base table are
    /// folded in here, as `simulate`'s flags override its params file.
    pub params: serde_json::Map<String, serde_json::Value>,
    /// Rescale the start to the preset's worm radius (`simulate` without `--no-rescale`).
    pub rescale: bool,
    pub checkpoint_every: u64,
    pub images: bool,
    pub frame_files: bool,
}

/// One run of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Member {
    /// Position in the plan's order (the shard key).
    pub index: usize,
    /// Directory name under `members/`: zero-padded index, then each varied key and value.
    pub id: String,
    /// Varied key -> value as written in the plan (paths not resolved), in key order.
    pub values: BTreeMap<String, serde_json::Value>,
}

/// A parsed plan: everything needed to run and merge, stored as `DIR/plan.json` so
/// that `merge` needs only the directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub format: String,
    /// The plan file as given (for messages).
    pub source: PathBuf,
    pub base: Base,
    /// The varied keys, sorted: the columns of `ensemble.csv`.
    pub keys: Vec<String>,
    pub members: Vec<Member>,
}

fn toml_to_json(v: &toml::Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

/// A value as it appears in a member ID: numbers as written (shortest form), a path
/// by its file stem, other text with anything but letters, digits, '.', '_' and '-'
/// replaced by '_'.
fn id_part(key: &str, v: &serde_json::Value) -> String {
    let raw = match v {
        serde_json::Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() => format!("{f}"),
            _ => n.to_string(),
        },
        serde_json::Value::String(s) if key == "from_tangle" => Path::new(s)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| s.clone()),
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Bool(b) => b.to_string(),
        other => other.to_string(),
    };
    let clean: String = raw
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{key}{clean}")
}

fn member_id(index: usize, values: &BTreeMap<String, serde_json::Value>) -> String {
    let mut id = format!("{index:04}");
    for (k, v) in values {
        id.push('-');
        id.push_str(&id_part(k, v));
    }
    id
}

impl Plan {
    /// Read and check a plan file: every member's parameters are applied and checked
    /// and every start file must exist, so that a typo fails now, not hours in.
    pub fn read(path: &Path) -> Result<Plan> {
        // Absolute, so that the start files resolve the same from any working
        // directory (array tasks, reruns from elsewhere).
        let abs = std::fs::canonicalize(path).map_err(|e| Error::io(path, e))?;
        let path = abs.as_path();
        let text = String::from_utf8(crate::io::read_bytes(path)?).map_err(|_| {
            Error::bad_input(path, "whole file", "not UTF-8 text", "save it as UTF-8")
        })?;
        Plan::parse(&text, path)
    }

    /// Parse plan text; `path` names it in errors and anchors relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<Plan> {
        let bad = |place: &str, problem: String, fix: &str| {
            Error::bad_input(path, place.to_string(), problem, fix.to_string())
        };
        let doc: toml::Table = toml::from_str(text).map_err(|e| {
            let place = e
                .span()
                .map(|sp| {
                    let before = &text[..sp.start.min(text.len())];
                    let line = before.matches('\n').count() + 1;
                    format!("TOML line {line}")
                })
                .unwrap_or_else(|| "TOML".into());
            bad(
                &place,
                e.message().replace('\n', "; "),
                "fix the TOML syntax",
            )
        })?;
        for k in doc.keys() {
            if !matches!(k.as_str(), "base" | "vary" | "member") {
                return Err(bad(
                    k,
                    format!("unknown table '{k}'"),
                    "a plan has [base] and either [vary] or [[member]] tables",
                ));
            }
        }
        let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
        let empty = toml::Table::new();
        let base_t = match doc.get("base") {
            None => &empty,
            Some(toml::Value::Table(t)) => t,
            Some(_) => return Err(bad("base", "not a table".into(), "write [base]")),
        };
        for k in base_t.keys() {
            if !BASE_KEYS.contains(&k.as_str()) {
                return Err(bad(
                    &format!("[base] {k}"),
                    format!("unknown key '{k}'"),
                    &format!(
                        "use one of {}; parameters go in params = {{ ... }}",
                        BASE_KEYS.join(", ")
                    ),
                ));
            }
        }
        let get_str = |k: &str| -> Result<Option<String>> {
            match base_t.get(k) {
                None => Ok(None),
                Some(toml::Value::String(s)) => Ok(Some(s.clone())),
                Some(v) => Err(bad(
                    &format!("[base] {k}"),
                    format!("expected text, found {v}"),
                    "quote it",
                )),
            }
        };
        let get_bool = |k: &str, default: bool| -> Result<bool> {
            match base_t.get(k) {
                None => Ok(default),
                Some(toml::Value::Boolean(b)) => Ok(*b),
                Some(v) => Err(bad(
                    &format!("[base] {k}"),
                    format!("expected true or false, found {v}"),
                    "write true or false",
                )),
            }
        };
        let get_uint = |k: &str| -> Result<Option<u64>> {
            match base_t.get(k) {
                None => Ok(None),
                Some(toml::Value::Integer(i)) if *i >= 0 => Ok(Some(*i as u64)),
                Some(v) => Err(bad(
                    &format!("[base] {k}"),
                    format!("expected a whole number >= 0, found {v}"),
                    "write an integer",
                )),
            }
        };
        let worm_radius = match base_t.get("worm_radius") {
            None => None,
            Some(toml::Value::Float(f)) => Some(*f),
            Some(toml::Value::Integer(i)) => Some(*i as f64),
            Some(v) => {
                return Err(bad(
                    "[base] worm_radius",
                    format!("expected a number, found {v}"),
                    "write the worm radius of the start file in its units",
                ))
            }
        };
        let mut params = match base_t.get("params") {
            None => serde_json::Map::new(),
            Some(toml::Value::Table(t)) => match toml_to_json(&toml::Value::Table(t.clone())) {
                serde_json::Value::Object(m) => m,
                _ => serde_json::Map::new(),
            },
            Some(_) => {
                return Err(bad(
                    "[base] params",
                    "not a table".into(),
                    "write params = { key = value, ... } or a [base.params] table",
                ))
            }
        };
        for k in ["steps", "frames", "seed", "dt"] {
            if let Some(v) = base_t.get(k) {
                params.insert(k.into(), toml_to_json(v));
            }
        }
        let preset = get_str("preset")?.unwrap_or_else(|| "tangling".into());
        let from_tangle = get_str("from_tangle")?.map(|s| dir.join(s));
        let mut base = Base {
            from_tangle,
            worm_radius,
            frame: get_uint("frame")?.map(|f| f as usize),
            preset,
            params,
            rescale: get_bool("rescale", true)?,
            checkpoint_every: 0,
            images: get_bool("images", true)?,
            frame_files: get_bool("frame_files", true)?,
        };
        let base_params = base_params(&base).map_err(|e| {
            bad(
                "[base] params",
                e,
                "see the parameter keys in the README (simulate)",
            )
        })?;
        base.checkpoint_every = match get_uint("checkpoint_every")? {
            Some(0) => {
                return Err(bad(
                    "[base] checkpoint_every",
                    "0".into(),
                    "give N >= 1 steps between checkpoints, or leave it out (steps / 20)",
                ))
            }
            Some(n) => n,
            None => base_params.steps.div_ceil(20).max(1),
        };

        let sets: Vec<BTreeMap<String, serde_json::Value>> =
            match (doc.get("vary"), doc.get("member")) {
                (Some(_), Some(_)) => {
                    return Err(bad(
                        "[vary] and [[member]]",
                        "both given".into(),
                        "give either a [vary] table (Cartesian product) or a [[member]] list",
                    ))
                }
                (Some(toml::Value::Table(t)), None) => {
                    let mut axes: Vec<(String, Vec<serde_json::Value>)> = Vec::new();
                    for (k, v) in t {
                        match v {
                            toml::Value::Array(a) if !a.is_empty() => {
                                axes.push((k.clone(), a.iter().map(toml_to_json).collect()))
                            }
                            _ => {
                                return Err(bad(
                                    &format!("[vary] {k}"),
                                    format!("expected a non-empty list of values, found {v}"),
                                    &format!("write {k} = [value, value, ...]"),
                                ))
                            }
                        }
                    }
                    let total: usize = axes.iter().map(|(_, v)| v.len()).product();
                    (0..total)
                        .map(|mut n| {
                            let mut m = BTreeMap::new();
                            for (k, vals) in axes.iter().rev() {
                                m.insert(k.clone(), vals[n % vals.len()].clone());
                                n /= vals.len();
                            }
                            m
                        })
                        .collect()
                }
                (None, Some(toml::Value::Array(list))) => list
                    .iter()
                    .enumerate()
                    .map(|(i, v)| match v {
                        toml::Value::Table(t) => Ok(t
                            .iter()
                            .map(|(k, v)| (k.clone(), toml_to_json(v)))
                            .collect()),
                        _ => Err(bad(
                            &format!("[[member]] {}", i + 1),
                            "not a table".into(),
                            "write each member as a [[member]] table",
                        )),
                    })
                    .collect::<Result<_>>()?,
                (None, None) => vec![BTreeMap::new()],
                _ => {
                    return Err(bad(
                        "[vary]",
                        "not a table".into(),
                        "write [vary] with key = [values] lines, or [[member]] tables",
                    ))
                }
            };
        let mut keys: Vec<String> = sets.iter().flat_map(|s| s.keys().cloned()).collect();
        keys.sort();
        keys.dedup();
        let members: Vec<Member> = sets
            .into_iter()
            .enumerate()
            .map(|(index, values)| Member {
                index,
                id: member_id(index, &values),
                values,
            })
            .collect();
        let plan = Plan {
            format: ENSEMBLE_FORMAT.into(),
            source: path.to_path_buf(),
            base,
            keys,
            members,
        };
        for m in &plan.members {
            let place = format!("member {}", m.id);
            plan.member_params(m).map_err(|e| {
                bad(
                    &place,
                    e,
                    "vary params-file keys (alpha, q, chirality, zeta, seed, ...) or from_tangle",
                )
            })?;
            match plan.member_tangle(m) {
                None => {
                    return Err(bad(
                        &place,
                        "no start tangle".into(),
                        "set from_tangle in [base] or vary it",
                    ))
                }
                Some(f) if !f.is_file() => {
                    return Err(bad(
                        &place,
                        format!("start tangle {} does not exist", f.display()),
                        "give from_tangle relative to the plan file",
                    ))
                }
                Some(_) => {}
            }
        }
        Ok(plan)
    }

    /// The start tangle of member `m`, resolved against the plan's directory.
    pub fn member_tangle(&self, m: &Member) -> Option<PathBuf> {
        match m.values.get("from_tangle") {
            Some(serde_json::Value::String(s)) => {
                Some(self.source.parent().unwrap_or(Path::new("")).join(s))
            }
            _ => self.base.from_tangle.clone(),
        }
    }

    /// The parameters of member `m`: the preset, the base params, then its values.
    pub fn member_params(&self, m: &Member) -> std::result::Result<Params, String> {
        let mut over = serde_json::Map::new();
        for (k, v) in &m.values {
            if k != "from_tangle" {
                over.insert(k.clone(), v.clone());
            }
        }
        base_params(&self.base)?.apply_value(&serde_json::Value::Object(over))
    }
}

fn base_params(b: &Base) -> std::result::Result<Params, String> {
    Params::preset(&b.preset)
        .map_err(|e| e.to_string())?
        .apply_value(&serde_json::Value::Object(b.params.clone()))
}

/// Which members a process runs: those whose index is `k` mod `n`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl Shard {
    pub const ALL: Shard = Shard { k: 0, n: 1 };

    /// Parse `K/N` (0 <= K < N).
    pub fn parse(s: &str) -> Result<Shard> {
        let err = || {
            Error::Invalid(format!(
                "--shard {s}: expected K/N with 0 <= K < N, e.g. --shard 0/4 for the first of four shards"
            ))
        };
        let (a, b) = s.split_once('/').ok_or_else(err)?;
        let k: usize = a.trim().parse().map_err(|_| err())?;
        let n: usize = b.trim().parse().map_err(|_| err())?;
        if n == 0 || k >= n {
            return Err(err());
        }
        Ok(Shard { k, n })
    }

    /// The shard of a SLURM job-array task, from `SLURM_ARRAY_TASK_ID` and
    /// `SLURM_ARRAY_TASK_COUNT` (or `_MIN` / `_MAX`), read through `var`; `None` outside
    /// an array job. Task IDs need not start at 0 (`--array=1-4`): K counts from `_MIN`.
    pub fn from_slurm(var: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>> {
        if var("SLURM_ARRAY_TASK_ID").is_none() {
            return Ok(None);
        }
        let num = |name: &str| -> Result<Option<usize>> {
            match var(name) {
                None => Ok(None),
                Some(v) => v.trim().parse().map(Some).map_err(|_| {
                    Error::Invalid(format!(
                        "{name}={v} is not a whole number; run inside an sbatch --array job or give --shard K/N"
                    ))
                }),
            }
        };
        let id = num("SLURM_ARRAY_TASK_ID")?.unwrap_or(0);
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let n = match (num("SLURM_ARRAY_TASK_COUNT")?, num("SLURM_ARRAY_TASK_MAX")?) {
            (Some(c), _) => c,
            (None, Some(max)) if max >= min => max - min + 1,
            _ => {
                return Err(Error::Invalid(
                    "SLURM_ARRAY_TASK_ID is set but neither SLURM_ARRAY_TASK_COUNT nor SLURM_ARRAY_TASK_MAX: give --shard K/N".into(),
                ))
            }
        };
        if id < min || id - min >= n {
            return Err(Error::Invalid(format!(
                "SLURM_ARRAY_TASK_ID={id} is outside the array (min {min}, {n} tasks); submit with a contiguous --array=A-B, or give --shard K/N"
            )));
        }
        Ok(Some(Shard { k: id - min, n }))
    }

    pub(crate) fn contains(&self, index: usize) -> bool {
        index % self.n == self.k
    }
}

pub(crate) fn member_dir(out: &Path, m: &Member) -> PathBuf {
    out.join("members").join(&m.id)
}
pub(crate) fn partial_dir(out: &Path, m: &Member) -> PathBuf {
    out.join("partial").join(&m.id)
}

/// Record the plan in `DIR/plan.json`, or check that the one there is the same, so
/// that two plans never mix in one directory.
pub(crate) fn record_plan(plan: &Plan, out: &Path) -> Result<()> {
    crate::io::ensure_dir(out)?;
    let path = out.join("plan.json");
    if path.is_file() {
        let old = read_plan_json(&path)?;
        if old.base != plan.base || old.members != plan.members {
            return Err(Error::bad_input(
                &path,
                "plan",
                format!(
                    "this directory holds the ensemble of another plan ({}), not of {}",
                    old.source.display(),
                    plan.source.display()
                ),
                "give another --out, or remove the directory to start over",
            ));
        }
        return Ok(());
    }
    crate::io::report::write_report(&path, plan)
}

pub(crate) fn read_plan_json(path: &Path) -> Result<Plan> {
    let plan: Plan = crate::io::report::read_report(path)
        .map_err(|e| {
            e.with_fix("use the tanglekit that ran this ensemble, or run it again with this one into a new --out directory")
        })?;
    if plan.format != ENSEMBLE_FORMAT {
        return Err(Error::bad_input(
            path,
            "format",
            format!("unknown ensemble format '{}'", plan.format),
            "merge with the tanglekit version that ran it",
        ));
    }
    Ok(plan)
}

impl crate::io::report::Report for Plan {
    const SCHEMA: &'static str = "tanglekit.ensemble_plan";
    const VERSION: u64 = 1;
    const WRITTEN_BY: &'static str = "tanglekit ensemble run";
}
