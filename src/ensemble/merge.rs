//! Merging a complete ensemble into `ensemble.csv`, `ensemble.json` and its figures.

use super::heads::read_run_gait;
use super::plan::{member_dir, read_plan_json};
use super::{ENSEMBLE_FORMAT, TANGLED_TC};
use crate::error::{Error, Result};
use crate::sim::run::{self, ContactRow};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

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
        let g = read_run_gait(&d.join("gait.json")).map_err(rerun)?;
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
