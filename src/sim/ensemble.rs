//! Ensembles of simulations: one plan, many members (gait sweeps, seeds, starts),
//! run on one machine in parallel or spread over a SLURM job array, and merged into
//! one table.
//!
//! A plan is a TOML file:
//!
//! ```toml
//! [base]                      # any `simulate` input; paths relative to the plan
//! from_tangle = "start.json"
//! preset = "tangling"
//! steps = 20000
//! frames = 20
//! params = { q = 1e4 }        # params-file keys
//!
//! [vary]                      # key -> values; members are the Cartesian product
//! alpha = [20.0, 40.0]
//! seed = [1, 2, 3]
//! ```
//!
//! or, instead of `[vary]`, an explicit list of `[[member]]` tables of the same keys.
//! The varied keys are sorted by name and the product runs like nested loops in that
//! order (the first key slowest, the last fastest), so a member's index, and with it
//! its ID (`0004-alpha40-seed2`), depends only on the plan, never on how it is run.
//!
//! Each member is a complete `simulate` output in `DIR/members/ID/`, plus its head
//! tracks and the gait fitted on them ([`super::heads`]). It is written in
//! `DIR/partial/ID/` with checkpoints and renamed into place when finished, so a
//! directory under `members/` is always complete; a rerun skips those and resumes the
//! partial ones from their checkpoints, bit for bit. Members run on `jobs` worker
//! threads, each with a one-thread rayon pool: the simulator is bit-identical for any
//! thread count, so the outputs do not depend on `jobs` or on the sharding. When every
//! member is there, [`merge`] writes `ensemble.csv`, `ensemble.json` and
//! `ensemble_tc.png`, which are then identical whatever the sharding.

use super::params::Params;
use super::run::{self, ContactRow};
use super::scene;
use crate::error::{Error, Result};
use crate::output::sim::RunOptions;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// `format` of `ensemble.json` and `plan.json`.
pub const ENSEMBLE_FORMAT: &str = "tanglekit-ensemble-1";

/// T_c above which a member counts as tangled (the mean-field boundary T = 2).
pub const TANGLED_TC: f64 = 2.0;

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

    pub fn contains(&self, index: usize) -> bool {
        index % self.n == self.k
    }
}

/// How a member of this process's shard was handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MemberOutcome {
    /// Already complete under `members/`.
    Skipped,
    /// Started from the beginning.
    Ran,
    /// Continued from a checkpoint in `partial/`.
    Resumed,
}

/// What [`run()`] did.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// (member ID, outcome), in plan order.
    pub members: Vec<(String, MemberOutcome)>,
    /// Members that diverged (complete, with `"status": "diverged"`).
    pub diverged: Vec<String>,
    /// Whether every member of the plan (all shards) is complete and merged.
    pub merged: bool,
}

/// Options of [`run()`].
#[derive(Debug, Clone)]
pub struct EnsembleOptions {
    pub out: PathBuf,
    pub shard: Shard,
    /// Members run at once, each on one thread.
    pub jobs: usize,
    /// One line on stderr per member done.
    pub progress: bool,
    /// Test hook: after step N of each member (its checkpoint written) print "paused
    /// after step N" on stderr and wait to be killed, a deterministic stand-in for a
    /// job killed at that point.
    pub pause_after_step: Option<u64>,
}

struct Pause(u64);

impl super::observe::Observer for Pause {
    fn after_step(&mut self, sys: &super::rod::RodSystem) -> Result<()> {
        if sys.step == self.0 {
            use std::io::Write;
            let mut e = std::io::stderr();
            let _ = writeln!(e, "paused after step {}", self.0);
            let _ = e.flush();
            loop {
                std::thread::park();
            }
        }
        Ok(())
    }
}

fn member_dir(out: &Path, m: &Member) -> PathBuf {
    out.join("members").join(&m.id)
}
fn partial_dir(out: &Path, m: &Member) -> PathBuf {
    out.join("partial").join(&m.id)
}

/// Record the plan in `DIR/plan.json`, or check that the one there is the same, so
/// that two plans never mix in one directory.
fn record_plan(plan: &Plan, out: &Path) -> Result<()> {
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

fn read_plan_json(path: &Path) -> Result<Plan> {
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

/// Run one member to completion in `partial/ID`, then move it to `members/ID`.
fn run_member(
    plan: &Plan,
    m: &Member,
    out: &Path,
    pause: Option<u64>,
) -> Result<(MemberOutcome, bool)> {
    let done = member_dir(out, m);
    if done.join("summary.json").is_file() {
        return Ok((MemberOutcome::Skipped, false));
    }
    let part = partial_dir(out, m);
    let opts = RunOptions {
        out: part.clone(),
        checkpoint_every: Some(plan.base.checkpoint_every),
        images: plan.base.images,
        frame_files: plan.base.frame_files,
        progress: false,
    };
    let mut heads = super::heads::HeadTracks::default();
    let mut pause = pause.map(Pause);
    let mut observers: Vec<&mut dyn super::observe::Observer> = vec![&mut heads];
    if let Some(p) = pause.as_mut() {
        observers.push(p);
    }
    let resumable = part.join("checkpoint").join("state.json").is_file();
    let (outcome, result) = if resumable {
        let ck = run::read_checkpoint(&part)?;
        (
            MemberOutcome::Resumed,
            crate::output::sim::continue_run(ck, &opts, &mut observers),
        )
    } else {
        if part.exists() {
            std::fs::remove_dir_all(&part).map_err(|e| Error::io(&part, e))?;
        }
        let file = plan
            .member_tangle(m)
            .ok_or_else(|| Error::Invalid(format!("member {}: no start tangle", m.id)))?;
        let tangle = crate::io::load_tangle(
            &file,
            &crate::io::LoadOptions {
                worm_radius: plan.base.worm_radius,
                frame: plan.base.frame,
            },
        )?;
        let p = plan.member_params(m).map_err(|e| {
            Error::bad_input(&plan.source, format!("member {}", m.id), e, "fix the plan")
        })?;
        let seed_opts = scene::SeedOptions {
            rescale: plan.base.rescale,
            ..Default::default()
        };
        let (sys, p, rep) = scene::from_tangle(&tangle, &p, &seed_opts)?;
        let units = scene::output_units(&tangle, &rep, &p);
        (
            MemberOutcome::Ran,
            crate::output::sim::run_to_dir(sys, &p, Some(&rep), &units, &opts, &mut observers),
        )
    };
    // A diverged run is a result (its summary says so), not a failure of the ensemble.
    let diverged = match result {
        Ok(_) => false,
        Err(Error::Numerical(_)) if part.join("summary.json").is_file() => true,
        Err(e) => return Err(e),
    };
    crate::io::ensure_dir(&out.join("members"))?;
    if done.exists() {
        std::fs::remove_dir_all(&done).map_err(|e| Error::io(&done, e))?;
    }
    std::fs::rename(&part, &done).map_err(|e| Error::io(&done, e))?;
    Ok((outcome, diverged))
}

/// (outcome, diverged) of one member, or why it failed.
type MemberResultOrError = Result<(MemberOutcome, bool)>;

/// Run this shard's members of `plan` into `opts.out`; merge when the whole plan is
/// complete.
pub fn run(plan: &Plan, opts: &EnsembleOptions) -> Result<RunReport> {
    record_plan(plan, &opts.out)?;
    let mine: Vec<&Member> = plan
        .members
        .iter()
        .filter(|m| opts.shard.contains(m.index))
        .collect();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<MemberResultOrError>>> =
        Mutex::new((0..mine.len()).map(|_| None).collect());
    let failed = std::sync::atomic::AtomicBool::new(false);
    let jobs = opts.jobs.clamp(1, mine.len().max(1));
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| {
                let pool = match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                    Ok(p) => p,
                    Err(e) => {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        if k < mine.len() {
                            results.lock().unwrap()[k] =
                                Some(Err(Error::Invalid(format!("thread pool: {e}"))));
                        }
                        failed.store(true, Ordering::SeqCst);
                        return;
                    }
                };
                loop {
                    if failed.load(Ordering::SeqCst) {
                        return;
                    }
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    if k >= mine.len() {
                        return;
                    }
                    let m = mine[k];
                    let r = pool.install(|| run_member(plan, m, &opts.out, opts.pause_after_step));
                    if opts.progress {
                        use std::io::Write;
                        let line = match &r {
                            Ok((o, d)) => format!(
                                "ensemble: member {} {}{}",
                                m.id,
                                match o {
                                    MemberOutcome::Skipped => "already complete",
                                    MemberOutcome::Ran => "done",
                                    MemberOutcome::Resumed => "resumed and done",
                                },
                                if *d { " (diverged)" } else { "" }
                            ),
                            Err(e) => format!("ensemble: member {} failed: {e}", m.id),
                        };
                        let _ = writeln!(std::io::stderr(), "{line}");
                    }
                    if r.is_err() {
                        failed.store(true, Ordering::SeqCst);
                    }
                    results.lock().unwrap()[k] = Some(r);
                }
            });
        }
    });
    let mut report = RunReport {
        members: Vec::new(),
        diverged: Vec::new(),
        merged: false,
    };
    for (m, r) in mine.iter().zip(results.into_inner().unwrap()) {
        match r {
            Some(Ok((o, d))) => {
                report.members.push((m.id.clone(), o));
                if d {
                    report.diverged.push(m.id.clone());
                }
            }
            Some(Err(e)) => {
                return Err(Error::Invalid(format!(
                    "ensemble member {} ({}): {e}; rerun the same command to resume",
                    m.id,
                    partial_dir(&opts.out, m).display()
                )))
            }
            None => {}
        }
    }
    // Left only when empty: other shards may still be writing into it.
    let _ = std::fs::remove_dir(opts.out.join("partial"));
    if plan
        .members
        .iter()
        .all(|m| member_dir(&opts.out, m).join("summary.json").is_file())
    {
        merge(&opts.out)?;
        report.merged = true;
    }
    Ok(report)
}

/// One member's row of the merged ensemble.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MemberResult {
    pub index: usize,
    pub id: String,
    pub values: BTreeMap<String, serde_json::Value>,
    /// `finished` or `diverged`.
    pub status: String,
    /// Steps run (to the last good state, for a diverged member).
    pub steps: u64,
    pub worms: usize,
    /// Contact radius h_eff of the T_c values.
    pub contact_radius: f64,
    pub final_total_contact_link_per_worm: f64,
    pub final_mean_degree: f64,
    pub peak_total_contact_link_per_worm: f64,
    pub peak_step: u64,
    /// Final T_c > 2.
    pub tangled: bool,
    /// Gait measured on the simulated head tracks (medians over worms of the
    /// likelihood estimator, `gait.json`); absent when no track could be fitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_speed: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_gamma: Option<f64>,
    pub worms_fitted: usize,
    /// T_c(t): every saved frame.
    pub contact_link: Vec<ContactRow>,
}

/// `ensemble.json`: every member's outcome, written by the `ensemble run` that
/// finishes the last member or by `ensemble merge`; read back with [`read_report`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnsembleReport {
    pub format: String,
    pub keys: Vec<String>,
    pub tangled_threshold: f64,
    pub n_members: usize,
    pub n_tangled: usize,
    pub n_diverged: usize,
    pub members: Vec<MemberResult>,
}

impl crate::io::report::Report for EnsembleReport {
    const SCHEMA: &'static str = "tanglekit.ensemble";
    const VERSION: u64 = 1;
    const WRITTEN_BY: &'static str = "tanglekit ensemble merge";
}

impl crate::io::report::Report for Plan {
    const SCHEMA: &'static str = "tanglekit.ensemble_plan";
    const VERSION: u64 = 1;
    const WRITTEN_BY: &'static str = "tanglekit ensemble run";
}

/// Read an `ensemble.json`, checking its schema and version.
pub fn read_report(path: &Path) -> Result<EnsembleReport> {
    crate::io::report::read_report(path)
}

fn read_rows(path: &Path) -> Result<Vec<ContactRow>> {
    let mut r = csv::Reader::from_path(path).map_err(|e| {
        Error::bad_input(
            path,
            "file",
            e.to_string(),
            "rerun the member (remove its directory)",
        )
    })?;
    let mut rows = Vec::new();
    for (i, rec) in r.deserialize::<ContactRow>().enumerate() {
        rows.push(rec.map_err(|e| {
            Error::bad_input(
                path,
                format!("row {}", i + 2),
                e.to_string(),
                "rerun the member (remove its directory)",
            )
        })?);
    }
    Ok(rows)
}

fn value_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Merge the members in `dir` into `ensemble.csv`, `ensemble.json` and
/// `ensemble_tc.png`. Errors, naming them, when members are missing.
pub fn merge(dir: &Path) -> Result<EnsembleReport> {
    let plan = read_plan_json(&dir.join("plan.json"))?;
    let missing: Vec<&str> = plan
        .members
        .iter()
        .filter(|m| !member_dir(dir, m).join("summary.json").is_file())
        .map(|m| m.id.as_str())
        .collect();
    if !missing.is_empty() {
        let shown: Vec<&str> = missing.iter().copied().take(5).collect();
        return Err(Error::bad_input(
            dir.join("members"),
            "members",
            format!(
                "{} of {} members not finished ({}{})",
                missing.len(),
                plan.members.len(),
                shown.join(", "),
                if missing.len() > 5 { ", ..." } else { "" }
            ),
            format!(
                "run `tanglekit ensemble run {} --out {}` (every shard) first",
                plan.source.display(),
                dir.display()
            ),
        ));
    }
    let mut members = Vec::new();
    for m in &plan.members {
        let d = member_dir(dir, m);
        let rerun = |e: Error| e.with_fix("rerun the member (remove its directory)");
        let s = run::read_summary(&d.join("summary.json")).map_err(rerun)?;
        let rows = read_rows(&d.join("contact_link.csv"))?;
        let g = super::heads::read_run_gait(&d.join("gait.json")).map_err(rerun)?;
        let (peak, peak_step) = rows.iter().fold((f64::NEG_INFINITY, 0), |acc, r| {
            if r.total_contact_link_per_worm > acc.0 {
                (r.total_contact_link_per_worm, r.step)
            } else {
                acc
            }
        });
        members.push(MemberResult {
            index: m.index,
            id: m.id.clone(),
            values: m.values.clone(),
            status: s.status,
            steps: s.steps,
            worms: s.worms,
            contact_radius: s.contact_radius,
            final_total_contact_link_per_worm: s.final_total_contact_link_per_worm,
            final_mean_degree: s.final_mean_degree,
            peak_total_contact_link_per_worm: if peak.is_finite() { peak } else { 0.0 },
            peak_step,
            tangled: s.final_total_contact_link_per_worm > TANGLED_TC,
            measured_alpha: g.median_alpha,
            measured_lambda: g.median_lambda,
            measured_speed: g.median_speed,
            measured_gamma: g.median_gamma,
            worms_fitted: g.worms_fitted,
            contact_link: rows,
        });
    }
    let report = EnsembleReport {
        format: ENSEMBLE_FORMAT.into(),
        keys: plan.keys.clone(),
        tangled_threshold: TANGLED_TC,
        n_members: members.len(),
        n_tangled: members.iter().filter(|m| m.tangled).count(),
        n_diverged: members.iter().filter(|m| m.status == "diverged").count(),
        members,
    };
    write_csv(&dir.join("ensemble.csv"), &report)?;
    crate::io::report::write_report(&dir.join("ensemble.json"), &report)?;
    #[cfg(feature = "plot")]
    crate::plot::ensemble::contact_link_by_group(&dir.join("ensemble_tc.png"), &report)?;
    Ok(report)
}

fn write_csv(path: &Path, rep: &EnsembleReport) -> Result<()> {
    let mut header: Vec<String> = vec!["index".into(), "id".into()];
    header.extend(rep.keys.iter().cloned());
    for h in [
        "status",
        "steps",
        "worms",
        "contact_radius",
        "final_total_contact_link_per_worm",
        "final_mean_degree",
        "peak_total_contact_link_per_worm",
        "peak_step",
        "tangled",
        "measured_alpha",
        "measured_lambda",
        "measured_speed",
        "measured_gamma",
        "worms_fitted",
    ] {
        header.push(h.into());
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    let io = |e: csv::Error| Error::Invalid(format!("{}: {e}", path.display()));
    w.write_record(&header).map_err(io)?;
    for m in &rep.members {
        let mut rec: Vec<String> = vec![m.index.to_string(), m.id.clone()];
        for k in &rep.keys {
            rec.push(m.values.get(k).map(value_text).unwrap_or_default());
        }
        rec.extend([
            m.status.clone(),
            m.steps.to_string(),
            m.worms.to_string(),
            format!("{}", m.contact_radius),
            format!("{}", m.final_total_contact_link_per_worm),
            format!("{}", m.final_mean_degree),
            format!("{}", m.peak_total_contact_link_per_worm),
            m.peak_step.to_string(),
            m.tangled.to_string(),
        ]);
        for v in [
            m.measured_alpha,
            m.measured_lambda,
            m.measured_speed,
            m.measured_gamma,
        ] {
            rec.push(v.map(|v| format!("{v}")).unwrap_or_default());
        }
        rec.push(m.worms_fitted.to_string());
        w.write_record(&rec).map_err(io)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
    crate::io::write_bytes_atomic(path, &bytes)
}

impl MemberResult {
    /// The member's varied values other than the seed, as `key=value, ...`: members
    /// that differ only in their seed are replicates of one condition.
    pub fn group_label(&self) -> String {
        let parts: Vec<String> = self
            .values
            .iter()
            .filter(|(k, _)| k.as_str() != "seed")
            .map(|(k, v)| format!("{k}={}", value_text(v)))
            .collect();
        if parts.is_empty() {
            "all members".into()
        } else {
            parts.join(", ")
        }
    }
}
